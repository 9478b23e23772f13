//! `limber fewshot`: the few-shot glyph benchmark (Omniglot's stand-in) and its data.

use super::progress::bars;
use anyhow::Result;
use clap::Subcommand;
use runlib::fewshot;
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum Fewshot {
    /// Trains matching networks, the LRRE memory and MAML on the background classes and scores
    /// them with raw-pixel nearest neighbour on the same N-way K-shot evaluation episodes.
    Eval {
        /// "quick" (minutes on two cores) or "paper" (the papers' scale).
        #[arg(long, default_value = "quick")]
        preset: String,
        /// A TOML file of the preset's fields instead of a preset.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Omniglot's folder layout (images_background/, images_evaluation/) instead of the glyphs.
        #[arg(long)]
        omniglot: Option<PathBuf>,
        /// A run folder: the config and each method's results are kept there, and a killed run
        /// continues.
        #[arg(long)]
        out: Option<PathBuf>,
        /// One JSON line {"rows": [{"method", "ways", "shots", "accuracy", "interval", "episodes"}, …]}.
        #[arg(long)]
        json: bool,
        #[arg(long)]
        quiet: bool,
    },
    /// Writes a preset's generated glyphs in Omniglot's folder layout (PNG, black ink on white).
    Glyphs {
        #[arg(long, default_value = "quick")]
        preset: String,
        /// Image size in pixels (Omniglot's images are 105 × 105).
        #[arg(long, default_value = "105")]
        size: usize,
        #[arg(long, default_value = "runs/glyphs")]
        out: PathBuf,
    },
}

pub fn run(command: Fewshot) -> Result<()> {
    match command {
        Fewshot::Eval {
            preset,
            config,
            omniglot,
            out,
            json,
            quiet,
        } => {
            let cfg = fewshot::config(&preset, config.as_deref(), omniglot)?;
            let rows = fewshot::eval(&cfg, out.as_deref(), &*bars(quiet || json))?;
            if json {
                println!("{}", serde_json::json!({ "rows": rows }));
            } else {
                println!(
                    "Accuracy on the evaluation classes' episodes (mean over episodes, 95% interval):\n\n{}",
                    fewshot::markdown(&rows)
                );
            }
        }
        Fewshot::Glyphs { preset, size, out } => {
            let cfg = fewshot::config(&preset, None, None)?;
            let data = fewshot::write_glyphs(&cfg, size, &out)?;
            println!(
                "{} background and {} evaluation characters, {} renderings each, in {}",
                data.background.len(),
                data.evaluation.len(),
                cfg.glyphs.renderings,
                out.display()
            );
        }
    }
    Ok(())
}
