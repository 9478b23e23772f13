//! `limber train`: meta-train a model into a run folder.

use super::{parse_env, parse_rule};
use adapt::config::RuleKind;
use anyhow::Result;
use clap::Args;
use envs::EnvKind;
use runlib::run;
use std::path::PathBuf;

#[derive(Args)]
pub struct TrainArgs {
    /// quick (minutes here) or paper (thesis table B.1.5).
    #[arg(long, default_value = "quick")]
    preset: String,
    /// A TOML config instead of a preset (same keys; an unknown key is an error).
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long, value_parser = parse_env)]
    env: Option<EnvKind>,
    /// mb, de, gbac or rbac.
    #[arg(long, value_parser = parse_rule)]
    rule: Option<RuleKind>,
    #[arg(long)]
    seed: Option<u64>,
    /// The run folder (default runs/train-ENV-RULE).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue the run in --out after its last finished iteration.
    #[arg(long)]
    resume: bool,
    /// One JSON line per iteration and a final one; no progress bar.
    #[arg(long)]
    json: bool,
}

pub fn run(args: TrainArgs) -> Result<()> {
    let TrainArgs {
        preset,
        config,
        env,
        rule,
        seed,
        out,
        resume,
        json,
    } = args;
    let cfg = run::train_config(&preset, config.as_deref(), env, rule, seed)?;
    let kind = serde_json::to_value(cfg.rule.kind)?;
    let out =
        out.unwrap_or_else(|| PathBuf::from(format!("runs/train-{}-{}", cfg.env, kind.as_str().unwrap_or("rule"))));
    run::train(&cfg, &out, resume, json, &*super::progress::bars(json))?;
    Ok(())
}
