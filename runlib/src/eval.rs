//! `limber eval`: the comparison's spec from the command line's arguments, and its table, JSON and
//! charts in the eval folder.

use crate::eval_charts;
use crate::progress::Bars;
use crate::run::write;
use adapt::config::{Document, Overrides};
use adapt::runlock::RunLock;
use anyhow::Result;
use mpc::PlannerKind;
use std::path::PathBuf;

/// What `limber eval` (and `limber.ray`) is asked for, as the command line says it.
pub struct EvalArgs {
    pub preset: String,
    pub config: Option<PathBuf>,
    pub planner: Option<PlannerKind>,
    /// Test task letters (`None`: all, unless task files are given).
    pub tasks: Option<String>,
    pub task_files: Vec<PathBuf>,
    pub methods: Vec<String>,
    pub seeds: usize,
    /// Models per (env, rule), each with its own training seed.
    pub train_seeds: usize,
    /// Train nothing; run what the trained models allow.
    pub trained_only: bool,
    pub seed: Option<u64>,
    pub out: PathBuf,
}

/// The comparison `args` ask for.
pub fn eval_spec(args: &EvalArgs) -> Result<adapt::eval::EvalSpec> {
    let letters = args.tasks.clone().unwrap_or_else(|| {
        if args.task_files.is_empty() {
            "abcdefghijklm".into()
        } else {
            String::new()
        }
    });
    let mut tasks = letters
        .chars()
        .map(adapt::eval::EvalTask::builtin)
        .collect::<Result<Vec<_>, _>>()?;
    for f in &args.task_files {
        tasks.push(adapt::eval::EvalTask::from_file(f)?);
    }
    let methods = args
        .methods
        .iter()
        .map(|m| m.parse::<adapt::eval::Method>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(anyhow::Error::msg)?;
    let document = Document::preset_or_file(&args.preset, args.config.as_deref())?;
    Ok(adapt::eval::EvalSpec {
        document,
        overrides: Overrides {
            seed: args.seed,
            planner: args.planner,
            ..Overrides::default()
        },
        tasks,
        methods,
        seeds: args.seeds,
        train_seeds: args.train_seeds,
        trained_only: args.trained_only,
        dir: args.out.clone(),
    })
}

/// `limber eval --status`: what the eval folder holds of the comparison and what it still
/// needs, running nothing: each model (trained or not) and the rollouts cached per method.
pub fn status(spec: &adapt::eval::EvalSpec) -> Result<String> {
    let plan = spec.plan()?;
    let mut s = format!("{}\n", spec.dir.display());
    for name in plan.model_names() {
        let job = plan.model(name)?.expect("a model of the plan");
        let dir = plan.model_dir(name);
        let trained = match &job.policy {
            Some(policy) => adapt::eval::PolicyTrainer::trained(&crate::policy_run::Trpo, policy, &dir),
            None => job.trained(&dir),
        };
        let state = match (trained, adapt::train::iterations_done(&dir)) {
            (true, _) => "trained".to_string(),
            (false, Some(n)) if dir.join("config.toml").exists() => {
                format!("{n} of {} iterations (or another config)", job.config.train.iterations)
            }
            _ => "not trained".into(),
        };
        s += &format!("model {name}: {state}\n");
    }
    let missing = plan.missing();
    for m in &spec.methods {
        let all = plan.jobs().filter(|j| j.method == *m).count();
        let left = missing.iter().filter(|j| j.method == *m).count();
        s += &format!("rollouts {}: {} of {all} cached\n", m.name(), all - left);
    }
    Ok(s)
}

/// `limber eval`: the table (Markdown and JSON files, stdout), and bar charts per figure group.
pub fn eval(spec: &adapt::eval::EvalSpec, json: bool, bars: &dyn Bars) -> Result<()> {
    let (table, value) = eval_files(spec, bars)?;
    if json {
        println!("{value}");
    } else {
        print!("{table}");
    }
    Ok(())
}

/// Runs the eval (whatever its folder does not hold yet) and writes `eval.md`, `eval.json` and
/// the charts, holding the folder's lock; returns the Markdown table and the JSON rows.
pub fn eval_files(spec: &adapt::eval::EvalSpec, bars: &dyn Bars) -> Result<(String, serde_json::Value)> {
    let _lock = RunLock::acquire(&spec.dir)?;
    eval_files_locked(spec, bars)
}

/// [`eval_files`] for a caller that already holds the folder's lock (the Ray driver).
pub fn eval_files_locked(spec: &adapt::eval::EvalSpec, bars: &dyn Bars) -> Result<(String, serde_json::Value)> {
    let clock = std::time::Instant::now();
    bars.start(0, "eval");
    let progress = |m: &str| bars.println(m);
    let cells = adapt::eval::evaluate_with(spec, &progress, Some(&crate::policy_run::Trpo))?;
    bars.finish();
    let aggregate = adapt::eval::aggregate(&cells);
    let table = adapt::eval::markdown(&cells, &spec.methods);
    let md = page(spec, &cells, aggregate.as_ref())?;
    write(&spec.dir.join("eval.md"), &md)?;
    // The page is the same whenever it is rebuilt from the same rollouts; the time is not on it.
    eprintln!("eval: {:.0} s", clock.elapsed().as_secs_f64());
    let value = serde_json::json!({ "cells": cells, "aggregate": aggregate });
    write(&spec.dir.join("eval.json"), &serde_json::to_string_pretty(&value)?)?;
    for f in eval_charts::write_eval_charts(&spec.dir, &cells, &spec.methods, aggregate.as_ref())? {
        eprintln!("wrote {}", f.display());
    }
    Ok((table, value))
}

/// The command that gives this table.
pub fn command(spec: &adapt::eval::EvalSpec, seed: u64) -> String {
    let letters: String = spec
        .tasks
        .iter()
        .filter(|t| t.file.is_none())
        .map(|t| t.id.as_str())
        .collect();
    let mut tasks = format!("--tasks {letters}");
    for f in spec.tasks.iter().filter_map(|t| t.file.as_ref()) {
        tasks += &format!(" --task-file {}", f.display());
    }
    let methods: Vec<&str> = spec.methods.iter().map(|m| m.name()).collect();
    let source = match spec.document.source() {
        s if s.starts_with("preset ") => format!("--preset {}", &s["preset ".len()..]),
        s => format!("--config {s}"),
    };
    let train = match spec.train_seeds {
        1 => String::new(),
        n => format!(" --train-seeds {n}"),
    };
    format!(
        "limber eval {source} {tasks} --methods {}{train} --seeds {} --seed {seed}",
        methods.join(","),
        spec.seeds
    )
}

/// Whether an interval of P(X > MB) over `runs` training runs says X is better, worse, or cannot
/// tell.
fn verdict(p: &adapt::eval::Probability, runs: usize) -> &'static str {
    if runs < 2 {
        "cannot tell (one training run per method: no interval; --train-seeds N gives one)"
    } else if p.low > 0.5 {
        "better than MB"
    } else if p.high < 0.5 {
        "worse than MB"
    } else {
        "cannot tell"
    }
}

/// `eval.md`: the command, the table, the normalized scores and aggregates, each training run,
/// the model errors, the charts and where it all ran.
pub fn page(
    spec: &adapt::eval::EvalSpec,
    cells: &[adapt::eval::Cell],
    aggregate: Option<&adapt::eval::Aggregate>,
) -> Result<String> {
    let base = spec.document.resolve(&spec.overrides)?;
    let runs = spec.train_seeds > 1;
    let mut md = format!(
        "# Evaluation\n\nGenerated by `{}` (run from the repository's root; it rebuilds this page from the rollouts in this folder without running anything, and runs what is missing). ",
        command(spec, base.seed)
    );
    md += &if runs {
        format!(
            "Each learned cell is {} models that differ only in their training seed, each rolled out on the same {} env seeds. A cell is the mean over training runs of each run's mean return, and [low, high] its 95% interval by a two-level bootstrap: training runs, then env seeds within each run. The training run is the independent unit: these intervals include what another training seed gives. With few runs they are still too narrow (on synthetic data like these, 3 runs' intervals hold the true mean about 83% of the time; `stats` crate tests).",
            spec.train_seeds, spec.seeds
        )
    } else {
        "Each cell: mean return over the env seeds of one trained model ± the half-width of its 95% interval over those seeds; it says nothing about another training seed (`--train-seeds N` trains N).".into()
    };
    md += " In parentheses, the thesis' normalization: MB oracle = 1, worst method = 0.\n\n";
    md += &adapt::eval::markdown(cells, &spec.methods);
    if let Some(agg) = aggregate {
        md += "\n## Normalized scores\n\nRandom actions = 0, MPC on the true model at the same planner budget = 1, per task; [low, high] the same interval mapped. The last row is each method's interquartile mean (IQM) over all (task, training run) scores, with a stratified bootstrap interval (runs resampled within each task).\n\n";
        md += &adapt::eval::score_markdown(cells, &spec.methods, Some(agg));
        if !agg.p_improvement.is_empty() {
            md += "\nProbability of improvement over MB, P(X > MB): the chance that a training run of X scores above one of MB on a task, averaged over the tasks above, with a stratified bootstrap interval. X is better when the interval lies above ½, worse when below. With few runs these intervals are optimistic: when every pair of runs agrees the interval collapses to a point (1.00 [1.00, 1.00] from 3 runs against 3), which says the runs trained are ordered consistently, not that the next one will be; an exact rank test of 3 runs against 3 cannot reach p < 0.05 on one task.\n\n";
            for (m, p) in &agg.p_improvement {
                md += &format!(
                    "- P({m} > mb) = {:.2} [{:.2}, {:.2}]: {}\n",
                    p.p,
                    p.low,
                    p.high,
                    verdict(p, agg.train_runs)
                );
            }
            md += "\nPer task (the same, from that task's training runs alone):\n\n";
            for (task, ps) in &agg.p_improvement_per_task {
                for (m, p) in ps {
                    md += &format!(
                        "- {}: P({m} > mb) = {:.2} [{:.2}, {:.2}]: {}\n",
                        adapt::eval::label(task),
                        p.p,
                        p.low,
                        p.high,
                        verdict(p, agg.train_runs)
                    );
                }
            }
        }
    }
    if runs {
        md += "\n## Each training run\n\nMean return over the env seeds per trained model; the spread between training runs is what one model's table cannot show.\n\n| task | method | training seed | mean | returns over env seeds |\n|---|---|---|---|---|\n";
        for c in cells.iter().filter(|c| c.method.trains()) {
            for (seed, run) in c.train_seeds.iter().zip(c.runs()) {
                let returns: Vec<String> = run.iter().map(|r| format!("{r:.1}")).collect();
                md += &format!(
                    "| {} | {} | {seed} | {:.1} | {} |\n",
                    adapt::eval::label(&c.task),
                    c.method.name(),
                    stats::mean(&run),
                    returns.join(", ")
                );
            }
        }
    }
    let errors = adapt::eval::error_markdown(cells, &spec.methods);
    if !errors.is_empty() {
        md += &format!(
            "\n## Model errors\n\nMedian {}-step model error over the rollouts, pre-update → post-update (✗: not lower after adapting):\n\n{errors}",
            base.eval.error_horizon
        );
    }
    md += "\n## Where it ran\n\n";
    md += &where_it_ran(spec)?;
    Ok(md)
}

/// One line per trained model's training invocation and per machine the rollouts ran on, and the
/// configured precision: what the page's numbers depend on beyond the config.
pub fn where_it_ran(spec: &adapt::eval::EvalSpec) -> Result<String> {
    let base = spec.document.resolve(&spec.overrides)?;
    let mut md = String::new();
    let plan = spec.plan()?;
    for name in plan.model_names() {
        // One line per invocation of the training (a resumed one has several).
        let lines = std::fs::read_to_string(plan.model_dir(name).join(adapt::train::RAN_ON)).unwrap_or_default();
        let runs: Vec<String> = lines
            .lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .map(|v| {
                format!(
                    "from iteration {} on {} at commit {}",
                    v["from_iteration"],
                    v["ran_on"]["cpu"].as_str().unwrap_or("?"),
                    v["ran_on"]["limber"].as_str().unwrap_or("?")
                )
            })
            .collect();
        if !runs.is_empty() {
            md += &format!("- model `{name}`: trained {}\n", runs.join("; "));
        }
    }
    for (machine, n) in plan.ran_on()? {
        md += &match machine {
            Some(m) => format!("- {n} rollouts on {} at commit {}\n", m.cpu, m.limber),
            None => format!("- {n} rollouts from before Limber recorded the machine (migrated files)\n"),
        };
    }
    md += &format!(
        "- precision: `{}` as configured (learned models plan in it; the true model simulates in f64)\n",
        serde_json::to_value(base.mpc.precision)?.as_str().unwrap_or("?")
    );
    Ok(md)
}
