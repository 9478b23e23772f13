//! `limber rl`: model-free policies trained on the MuJoCo envs.

use super::progress::bars;
use super::{at_least_one, parse_env};
use adapt::eval::PolicySpec;
use anyhow::Result;
use clap::Subcommand;
use envs::EnvKind;
use runlib::policy_run::train_policy;
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum Rl {
    /// TRPO with the thesis' settings (KL step 0.05, 50,000 steps per iteration) into a run
    /// folder with its learning curve; --resume is implicit (a killed run continues).
    Train {
        #[arg(long, value_parser = parse_env, default_value = "cheetah")]
        env: EnvKind,
        /// A test task's letter to train on (the MF oracle); default: the env's training distribution.
        #[arg(long)]
        task: Option<char>,
        /// Environment steps in all (the last iteration takes what is left, in whole episodes).
        #[arg(long, value_parser = at_least_one, default_value = "150000")]
        steps: usize,
        /// Environment steps per iteration.
        #[arg(long, value_parser = at_least_one, default_value = "50000")]
        batch: usize,
        #[arg(long, default_value = "0")]
        seed: u64,
        #[arg(long, default_value = "runs/rl")]
        out: PathBuf,
        #[arg(long)]
        quiet: bool,
    },
}

pub fn run(command: Rl) -> Result<()> {
    match command {
        Rl::Train {
            env,
            task,
            steps,
            batch,
            seed,
            out,
            quiet,
        } => {
            let cfg = PolicySpec {
                batch,
                ..PolicySpec::thesis(env, task, steps, seed)
            };
            let curve = train_policy(&cfg, &out, &*bars(quiet))?;
            if let Some(last) = curve.last() {
                println!(
                    "{} iterations, {} environment steps: mean return {:.1} in the last batch (learning curve: {})",
                    curve.len(),
                    last.steps,
                    last.mean_return,
                    out.join("train.jsonl").display()
                );
            }
        }
    }
    Ok(())
}
