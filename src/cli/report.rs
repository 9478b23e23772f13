//! `limber report`: the results pages, from the committed data alone.

use anyhow::{bail, Result};
use clap::Args;
use runlib::report::{build, splice, PAGES};
use std::path::PathBuf;

#[derive(Args)]
pub struct ReportArgs {
    /// Write the pages here instead of docs/results/ (the README is then left alone).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write nothing; fail, naming each page, if a page there differs from what the data give.
    #[arg(long)]
    check: bool,
}

/// Builds `docs/results/` and the README's headline block from `docs/data/` and the committed
/// runs it names (run from the repository's root); trains and runs nothing.
pub fn run(args: ReportArgs) -> Result<()> {
    let report = build()?;
    let dir = args.out.clone().unwrap_or_else(|| PathBuf::from(PAGES));
    let readme = std::fs::read_to_string("README.md").unwrap_or_default();
    let mut files: Vec<(PathBuf, String)> = report
        .pages
        .iter()
        .map(|(name, text)| (dir.join(name), text.clone()))
        .collect();
    if args.out.is_none() {
        files.push(("README.md".into(), splice(&readme, &report.readme_block, "README.md")?));
    }
    if args.check {
        let stale: Vec<String> = files
            .iter()
            .filter(|(path, text)| std::fs::read_to_string(path).ok().as_ref() != Some(text))
            .map(|(path, _)| path.display().to_string())
            .collect();
        if !stale.is_empty() {
            bail!("differs from what `limber report` writes: {}", stale.join(", "));
        }
        return Ok(());
    }
    std::fs::create_dir_all(&dir)?;
    for (path, text) in &files {
        if std::fs::read_to_string(path).ok().as_ref() != Some(text) {
            std::fs::write(path, text)?;
            println!("wrote {}", path.display());
        }
    }
    Ok(())
}
