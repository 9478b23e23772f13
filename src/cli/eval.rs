//! `limber eval`: the comparison, its status, and the migration of old cache folders.

use super::at_least_one;
use super::progress::Terminal;
use anyhow::Result;
use clap::Args;
use mpc::PlannerKind;
use std::path::PathBuf;

#[derive(Args)]
pub struct EvalArgs {
    /// The preset every model is trained with: quick, standard or paper.
    #[arg(long, default_value = "quick")]
    preset: String,
    /// A TOML config instead of a preset (as `train --config`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// rs, cem, icem or mppi for every rollout (training collection too), instead of the
    /// config's mpc.planner.
    #[arg(long)]
    planner: Option<PlannerKind>,
    /// Test task letters, e.g. abc (default: all, a–m, unless task files are given).
    #[arg(long)]
    tasks: Option<String>,
    /// Tasks of your own (TOML, as for `rollout --task-file`), each a row named by its file;
    /// repeat the flag for several.
    #[arg(long)]
    task_file: Vec<PathBuf>,
    /// Comma-separated: mb, mb-de, gbac, rbac, mb-oracle, true-model, random (with
    /// true-model and random, scores are normalized between them).
    #[arg(
        long,
        default_value = "mb,mb-de,gbac,rbac,mb-oracle,true-model,random",
        value_delimiter = ','
    )]
    methods: Vec<String>,
    /// Env seeds per model (0…S−1, the same for every training seed).
    #[arg(long, value_parser = at_least_one, default_value_t = 3)]
    seeds: usize,
    /// Models per (env, rule), trained with seeds SEED, SEED+1, …; the intervals are then
    /// over training runs.
    #[arg(long, value_parser = at_least_one, default_value_t = 1)]
    train_seeds: usize,
    /// Train nothing: run only the rollouts whose models OUT/models holds finished (e.g.
    /// trained apart with `limber train --out OUT/models/NAME`), and name those still
    /// missing (exit status 1 until none is).
    #[arg(long)]
    trained_only: bool,
    /// Print which models OUT holds trained and how many rollouts it has cached per
    /// method, running nothing.
    #[arg(long)]
    status: bool,
    /// The first training seed, and the offset of the env seeds (SEED·1000 + s).
    #[arg(long)]
    seed: Option<u64>,
    /// The output folder (trained models are cached in OUT/models).
    #[arg(long, default_value = "runs/eval")]
    out: PathBuf,
    /// Print the table as JSON: `cells` (per task and method the mean, its interval, the
    /// normalized scores, every return) and `aggregate` (IQM, P(X > MB)).
    #[arg(long)]
    json: bool,
    /// Rewrite the rollout files of a Limber before 2026-12-22 in this eval folder into
    /// today's hashed keys and names (running nothing), then stop.
    #[arg(long, value_name = "DIR", exclusive = true)]
    migrate_cache: Option<PathBuf>,
}

pub fn run(args: EvalArgs) -> Result<()> {
    let EvalArgs {
        preset,
        config,
        planner,
        tasks,
        task_file,
        methods,
        seeds,
        train_seeds,
        trained_only,
        status,
        seed,
        out,
        json,
        migrate_cache,
    } = args;
    if let Some(dir) = migrate_cache {
        let n = adapt::eval::migrate(&dir)?;
        println!("{}: {n} rollout files rewritten or renamed", dir.display());
        return Ok(());
    }
    let spec = runlib::eval::eval_spec(&runlib::eval::EvalArgs {
        preset,
        config,
        planner,
        tasks,
        task_files: task_file,
        methods,
        seeds,
        train_seeds,
        trained_only,
        seed,
        out,
    })?;
    if status {
        print!("{}", runlib::eval::status(&spec)?);
        return Ok(());
    }
    runlib::eval::eval(&spec, json, &Terminal::new())?;
    Ok(())
}
