//! Learning curves as JSON Lines (`train.jsonl`, a line per iteration) of runs that resume: a
//! resumed run keeps exactly its checkpoint's iterations, and each finished iteration appends one.

use anyhow::{bail, Context, Result};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::io::Write;
use std::path::Path;

/// The first `done` lines of `path` (none if there is no file), written back without the rest:
/// a line written before a kill that saved no checkpoint is dropped, and its iteration redone.
pub fn resume<L: Serialize + DeserializeOwned>(path: &Path, done: usize) -> Result<Vec<L>> {
    let lines: Vec<L> = match path.exists() {
        true => std::fs::read_to_string(path)?
            .lines()
            .take(done)
            .map(|l| serde_json::from_str(l).with_context(|| format!("{}", path.display())))
            .collect::<Result<_>>()?,
        false => vec![],
    };
    if lines.len() != done {
        bail!(
            "{}: {} lines, the checkpoint has {done} iterations",
            path.display(),
            lines.len()
        );
    }
    let text: String = lines
        .iter()
        .map(|l| Ok(serde_json::to_string(l)? + "\n"))
        .collect::<Result<_>>()?;
    std::fs::write(path, text)?;
    Ok(lines)
}

/// Appends one iteration's line.
pub fn append<L: Serialize>(path: &Path, line: &L) -> Result<()> {
    let mut f = std::fs::OpenOptions::new().append(true).create(true).open(path)?;
    writeln!(f, "{}", serde_json::to_string(line)?)?;
    Ok(())
}
