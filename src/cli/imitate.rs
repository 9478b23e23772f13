//! `limber imitate`: meta-imitation's demonstrations, training and evaluation.

use super::progress::{bars, Terminal};
use anyhow::Result;
use clap::{Args, Subcommand};
use runlib::imitation;
use std::path::PathBuf;

/// Which experiment: a preset or a config file, and its folder.
#[derive(Args)]
pub struct ImitateArgs {
    /// quick (state input, minutes here), standard, or vision (80 × 64 images; give it its own --out).
    #[arg(long, default_value = "quick")]
    preset: String,
    /// A TOML config instead of a preset (the keys of imitate/presets/quick.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// The experiment folder: datasets, checkpoints and results are cached there.
    #[arg(long, default_value = "runs/imitate-reach")]
    out: PathBuf,
}

#[derive(Subcommand)]
pub enum Imitate {
    /// Generate (or reuse) the expert demonstrations of the training and held-out tasks.
    Demos {
        #[command(flatten)]
        args: ImitateArgs,
    },
    /// Meta-train one method on the first --size training tasks (resumes a killed run).
    Train {
        #[command(flatten)]
        args: ImitateArgs,
        /// mil, mil-no-bt, contextual, lstm, lstm-attention, mil-lrre or mil-matching.
        #[arg(long, default_value = "mil")]
        method: imitate::policy::Method,
        /// Meta-training tasks (default: all of the dataset's).
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
        size: Option<u64>,
        /// The training seed (default: the config's train.seed).
        #[arg(long)]
        seed: Option<u64>,
        #[arg(long)]
        quiet: bool,
    },
    /// Success rates on held-out tasks for every method, dataset size and shot count.
    Eval {
        #[command(flatten)]
        args: ImitateArgs,
        /// The domain (only reach so far).
        #[arg(long, default_value = "reach", value_parser = ["reach"])]
        domain: String,
        /// Comma-separated methods instead of the config's.
        #[arg(long, value_delimiter = ',')]
        methods: Option<Vec<imitate::policy::Method>>,
        /// One JSON line with every row; no progress output.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(command: Imitate) -> Result<()> {
    match command {
        Imitate::Demos { args } => imitation::demos(
            &imitation::open(&args.preset, args.config.as_deref(), None, &args.out)?,
            &Terminal::new(),
        )?,
        Imitate::Train {
            args,
            method,
            size,
            seed,
            quiet,
        } => imitation::train(
            &imitation::open(&args.preset, args.config.as_deref(), None, &args.out)?,
            method,
            size.map(|s| s as usize),
            seed,
            &*bars(quiet),
        )?,
        Imitate::Eval {
            args,
            domain: _,
            methods,
            json,
        } => imitation::eval(
            &imitation::open(&args.preset, args.config.as_deref(), methods, &args.out)?,
            json,
            &*bars(json),
        )?,
    }
    Ok(())
}
