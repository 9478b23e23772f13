//! `limber train`, `rollout`, `errors` and `demo`: run folders, progress bars, summaries.

use crate::{plots, runlog};
use adapt::closed_loop::{self, LoopConfig, Rollout};
use adapt::config::{Config, RuleConfig, RuleKind};
use adapt::learner::Learner;
use anyhow::{bail, Context, Result};
use dynamics::infer::{NoAmx, Precision};
use dynamics::kernels::amx;
use envs::{suite, Env, EnvKind, Perturbation, Schedule};
use indicatif::{ProgressBar, ProgressStyle};
use mpc::CommandFilter;
use std::path::{Path, PathBuf};

/// The GBAC checkpoint `limber demo` runs, produced by `limber train --preset quick` (README).
const DEMO_CHECKPOINT: &[u8] = include_bytes!("../assets/demo/cheetah_gbac.safetensors");

fn bar() -> ProgressBar {
    let bar = ProgressBar::new(1);
    bar.set_style(ProgressStyle::with_template("{msg:32} {bar:30} {pos}/{len} {elapsed}").expect("valid template"));
    bar
}

fn write(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).with_context(|| format!("write {}", path.display()))
}

/// The config of a training run: a preset or a file, then command-line overrides.
pub fn train_config(
    preset: &str,
    file: Option<&Path>,
    env: Option<EnvKind>,
    rule: Option<RuleKind>,
    seed: Option<u64>,
) -> Result<Config> {
    let mut cfg = match file {
        Some(f) => Config::from_toml(
            &std::fs::read_to_string(f).with_context(|| format!("read {}", f.display()))?,
            &f.display().to_string(),
        )?,
        None => Config::preset(preset)?,
    };
    if let Some(e) = env {
        cfg.env = e;
    }
    if let Some(r) = rule {
        cfg.rule.kind = r;
    }
    if let Some(s) = seed {
        cfg.seed = s;
    }
    Ok(cfg)
}

pub fn train(cfg: &Config, dir: &Path, resume: bool) -> Result<()> {
    let cfg = if resume {
        let f = dir.join("config.toml");
        Config::from_toml(
            &std::fs::read_to_string(&f).with_context(|| format!("--resume: read {}", f.display()))?,
            &f.display().to_string(),
        )?
    } else {
        std::fs::create_dir_all(dir).with_context(|| format!("create {}", dir.display()))?;
        write(&dir.join("config.toml"), &cfg.to_toml())?;
        cfg.clone()
    };
    let bar = bar();
    let mut rows = vec![];
    let clock = std::time::Instant::now();
    adapt::train::train(
        &cfg,
        dir,
        resume,
        &mut |what, done, total| {
            bar.set_message(what.to_string());
            bar.set_length(total);
            bar.set_position(done);
        },
        |r| {
            bar.suspend(|| {
                eprintln!(
                    "iteration {}: {} transitions, mean return {:.1}, loss {:.4}, {:.1} s",
                    r.iteration, r.transitions, r.mean_return, r.loss, r.seconds
                )
            });
            rows.push(r.clone());
        },
    )?;
    bar.finish_and_clear();
    let mut md = format!(
        "# Training run\n\n- env: {}\n- rule: {:?}\n- seed: {}\n- wall time: {:.1} s\n- checkpoint: `{}`\n\n| iteration | rollouts | transitions | mean return | loss | seconds |\n|---|---|---|---|---|---|\n",
        cfg.env,
        cfg.rule.kind,
        cfg.seed,
        clock.elapsed().as_secs_f64(),
        dir.join(adapt::train::CHECKPOINT).display()
    );
    for r in &rows {
        md += &format!(
            "| {} | {} | {} | {:.1} | {:.4} | {:.1} |\n",
            r.iteration, r.rollouts, r.transitions, r.mean_return, r.loss, r.seconds
        );
    }
    write(&dir.join("summary.md"), &md)?;
    println!("trained: {}", dir.join(adapt::train::CHECKPOINT).display());
    Ok(())
}

/// What a rollout command runs.
pub struct RolloutSpec {
    pub checkpoint: PathBuf,
    pub task: Option<char>,
    pub schedule: Option<Schedule>,
    pub rule: Option<RuleKind>,
    pub seed: u64,
    pub steps: Option<usize>,
    /// Override the checkpoint's `mpc.precision`.
    pub precision: Option<Precision>,
    pub out: PathBuf,
}

pub struct RolloutOutcome {
    pub rollout: Rollout,
    pub files: Vec<PathBuf>,
}

pub fn rollout(spec: &RolloutSpec) -> Result<RolloutOutcome> {
    let (learner, ck) = Learner::load(&spec.checkpoint, None)?;
    let mut cfg: Config = ck.meta("config")?;
    let (env_kind, schedule, label) = match (spec.task, &spec.schedule) {
        (Some(id), _) => {
            let t = suite::test_task(id).with_context(|| format!("no test task ({id}); `limber tasks` lists them"))?;
            (t.env, t.schedule, format!("task ({id}): {}", t.description))
        }
        (None, Some(s)) => (learner.arch.env, s.clone(), s.describe()),
        (None, None) => (
            learner.arch.env,
            Schedule::Fixed(Perturbation::None),
            "no perturbation".into(),
        ),
    };
    if env_kind != learner.arch.env {
        bail!(
            "checkpoint {} is for env {}, the task needs {env_kind}",
            spec.checkpoint.display(),
            learner.arch.env
        );
    }
    let mut env = Env::new(env_kind)?;
    env.set_schedule(schedule);
    let rule = RuleConfig {
        kind: spec.rule.unwrap_or(learner.rule.kind),
        ..learner.rule.clone()
    };
    cfg.mpc.precision = spec.precision.unwrap_or(cfg.mpc.precision);
    let precision = cfg.mpc.precision;
    if precision == Precision::Bf16 && !amx::available() {
        bail!("{}", NoAmx);
    }
    let steps = spec.steps.unwrap_or(cfg.eval.steps);
    let loop_cfg = LoopConfig::new(&cfg, steps, cfg.eval.error_horizon, spec.seed);
    std::fs::create_dir_all(&spec.out).with_context(|| format!("create {}", spec.out.display()))?;
    let bar = bar();
    bar.set_message(format!("rollout ({:?})", rule.kind));
    bar.set_length(loop_cfg.steps as u64);
    let mut filter = CommandFilter::pass_through(env.act_dim());
    let rollout = closed_loop::run(&learner, &rule, &mut env, &loop_cfg, &mut filter, |t| {
        bar.set_position(t as u64 + 1)
    })?;
    bar.finish_and_clear();
    let mcap = spec.out.join("rollout.mcap");
    runlog::write_mcap(&mcap, &rollout, env.observation_layout(), env.dt())?;
    let (rows, events) = runlog::read_errors(&mcap)?;
    let mut files = vec![mcap];
    files.extend(plots::write_error_plots(&spec.out, &rows, &events)?);
    let mean = |f: fn(&closed_loop::StepRecord) -> f64| {
        rollout.records.iter().map(f).sum::<f64>() / rollout.records.len().max(1) as f64
    };
    let md = format!(
        "# Rollout\n\n- checkpoint: `{}`\n- env: {env_kind}, {label}\n- rule: {:?} (α {}, {} step(s), window M = {})\n- seed: {}, steps: {}, planner: random shooting {} × {} in {precision}\n\n| quantity | value |\n|---|---|\n| return | {:.2} |\n| median {k}-step error, pre-update (θ*) | {:.4} |\n| median {k}-step error, post-update (φ_t) | {:.4} |\n| mean adapt / plan / env ms per step | {:.2} / {:.2} / {:.3} |\n| candidates dropped (non-finite predictions) | {} |\n\nFiles: {}\n",
        spec.checkpoint.display(),
        rule.kind,
        rule.alpha,
        rule.steps,
        loop_cfg.window,
        spec.seed,
        loop_cfg.steps,
        loop_cfg.candidates,
        loop_cfg.horizon,
        rollout.total_return,
        rollout.pre_error_median().unwrap_or(f64::NAN),
        rollout.post_error_median().unwrap_or(f64::NAN),
        mean(|r| r.adapt_ms),
        mean(|r| r.plan_ms),
        mean(|r| r.env_ms),
        rollout.dropped(),
        files.iter().map(|f| format!("`{}`", f.file_name().unwrap().to_string_lossy())).collect::<Vec<_>>().join(", "),
        k = loop_cfg.error_horizon,
    );
    let summary = spec.out.join("summary.md");
    write(&summary, &md)?;
    write(&spec.out.join("config.toml"), &cfg.to_toml())?;
    files.push(summary);
    if rollout.dropped() > 0 {
        eprintln!(
            "warning: the planner dropped {} candidates whose predictions were not finite",
            rollout.dropped()
        );
    }
    Ok(RolloutOutcome { rollout, files })
}

/// `limber errors RUN`: the plots and CSV from a run folder's `rollout.mcap`.
pub fn errors(run: &Path) -> Result<(f64, f64, Vec<PathBuf>)> {
    let mcap = if run.is_dir() {
        run.join("rollout.mcap")
    } else {
        run.to_path_buf()
    };
    let dir = mcap.parent().unwrap_or(Path::new("."));
    let (rows, events) = runlog::read_errors(&mcap)?;
    let files = plots::write_error_plots(dir, &rows, &events)?;
    let median = |f: fn(&runlog::ErrorRow) -> f64| {
        closed_loop::median(rows.iter().map(f)).with_context(|| format!("{}: no model errors logged", mcap.display()))
    };
    Ok((median(|r| r.pre)?, median(|r| r.post)?, files))
}

/// `limber demo`: the shipped GBAC cheetah, a joint disabled half-way through the rollout.
pub fn demo(out: &Path, seed: u64, precision: Option<Precision>) -> Result<RolloutOutcome> {
    std::fs::create_dir_all(out).with_context(|| format!("create {}", out.display()))?;
    let checkpoint = out.join("checkpoint.safetensors");
    std::fs::write(&checkpoint, DEMO_CHECKPOINT)?;
    let (_, ck) = Learner::load(&checkpoint, None)?;
    let steps = ck.meta::<Config>("config")?.eval.steps;
    rollout(&RolloutSpec {
        checkpoint,
        task: None,
        schedule: Some(Schedule::Switch {
            at: steps / 2,
            before: Perturbation::None,
            after: Perturbation::DisabledJoint { joint: 3 },
        }),
        rule: None,
        seed,
        steps: Some(steps),
        precision,
        out: out.to_path_buf(),
    })
}

/// `limber eval`: the table (Markdown and JSON files, stdout), and bar charts per figure group.
pub fn eval(spec: &adapt::eval::EvalSpec, json: bool) -> Result<()> {
    std::fs::create_dir_all(&spec.dir).with_context(|| format!("create {}", spec.dir.display()))?;
    let clock = std::time::Instant::now();
    let bar = bar();
    bar.set_length(0);
    let progress = |m: &str| bar.suspend(|| eprintln!("{m}"));
    let cells = adapt::eval::evaluate(spec, &progress)?;
    bar.finish_and_clear();
    let table = adapt::eval::markdown(&cells, &spec.methods);
    let tasks: String = spec.tasks.iter().collect();
    let methods: Vec<&str> = spec.methods.iter().map(|m| m.name()).collect();
    let md = format!(
        "# Evaluation\n\nCommand: `limber eval --tasks {tasks} --methods {} --seeds {} --seed {}` ({:.0} s). Each cell: mean return over seeds (normalized: MB oracle = 1, worst method = 0).\n\n{table}",
        methods.join(","),
        spec.seeds,
        spec.config.seed,
        clock.elapsed().as_secs_f64()
    );
    write(&spec.dir.join("eval.md"), &md)?;
    let value = serde_json::to_value(&cells)?;
    write(&spec.dir.join("eval.json"), &serde_json::to_string_pretty(&value)?)?;
    for f in plots::write_eval_charts(&spec.dir, &cells, &spec.methods)? {
        eprintln!("wrote {}", f.display());
    }
    if json {
        println!("{value}");
    } else {
        print!("{table}");
    }
    Ok(())
}
