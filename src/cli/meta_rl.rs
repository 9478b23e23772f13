//! `limber meta-rl`: MAML for RL and its baselines, trained and evaluated in one folder.

use super::progress::bars;
use anyhow::Result;
use clap::Args;
use runlib::meta_rl;
use std::path::PathBuf;

#[derive(Args)]
pub struct MetaRlArgs {
    /// The experiment file (configs/experiments/maml-nav.toml).
    #[arg(long)]
    config: PathBuf,
    /// The experiment folder: models, learning curves and results are cached there.
    #[arg(long, default_value = "runs/meta-rl-nav")]
    out: PathBuf,
    /// No progress bars.
    #[arg(long)]
    quiet: bool,
}

/// Trains every (method, training seed) not trained yet (resuming a killed one), evaluates it
/// on the held-out tasks, and prints the returns after each adaptation step.
pub fn run(args: MetaRlArgs) -> Result<()> {
    let study = meta_rl::open(&args.config, &args.out)?;
    study.run(&*bars(args.quiet))?;
    let summary = meta_rl::page::summary(&meta_rl::read_results(&study)?);
    println!(
        "Mean return on {} held-out tasks after each policy-gradient step (95% intervals over training seeds and tasks):\n\n{}",
        study.config.eval.tasks,
        meta_rl::page::markdown(&summary)
    );
    Ok(())
}
