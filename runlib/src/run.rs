//! `limber train`, `rollout`, `errors` and `demo`: run folders, progress bars, summaries.

use crate::progress::Bars;
use crate::video::{self, Recording};
use crate::{plots, runlog};
use adapt::closed_loop::{self, LoopConfig, Rollout};
use adapt::config::{Config, Document, Overrides, PrecisionSetting, RuleConfig, RuleKind};
use adapt::learner::{describe, Architecture, Learner};
use adapt::runlock::RunLock;
use anyhow::{bail, Context, Result};
use dynamics::infer::{NoAmx, Precision};
use dynamics::kernels::amx;
use envs::render::{RenderOptions, Scene, Snapshot};
use envs::{Env, EnvKind, Perturbation, Schedule, Task};
use mpc::PlannerKind;
use std::path::{Path, PathBuf};

/// The GBAC checkpoint `limber demo` runs, produced by `limber train --preset standard` (docs/notes/learned-control-at-standard.md).
const DEMO_CHECKPOINT: &[u8] = include_bytes!("../assets/demo/cheetah_gbac.safetensors");

pub(crate) fn write(path: &Path, text: &str) -> Result<()> {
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
    let overrides = Overrides {
        env,
        rule,
        seed,
        ..Overrides::default()
    };
    Ok(Document::preset_or_file(preset, file)?.resolve(&overrides)?)
}

pub fn train(cfg: &Config, dir: &Path, resume: bool, json: bool, bar: &dyn Bars) -> Result<()> {
    let f = dir.join("config.toml");
    // A run killed before it wrote its config has nothing to resume: it starts with the given one.
    let resume = resume && {
        if !f.exists() {
            eprintln!(
                "note: {} holds no run yet; starting one with the given config",
                dir.display()
            );
        }
        f.exists()
    };
    let cfg = if resume {
        Config::from_toml(
            &std::fs::read_to_string(&f).with_context(|| format!("--resume: read {}", f.display()))?,
            &f.display().to_string(),
        )?
    } else {
        // adapt::train writes it, under the run folder's lock.
        cfg.clone()
    };
    // One bar over the whole run: each iteration is 1,000 units, its rollouts the first 800.
    let iterations = cfg.train.iterations as u64;
    bar.start(iterations * 1000, "training");
    let clock = std::time::Instant::now();
    adapt::train::train(
        &cfg,
        dir,
        resume,
        &mut |it, phase| {
            let (message, within) = match phase {
                adapt::train::Phase::Rollout {
                    rollout,
                    rollouts,
                    step,
                    steps,
                } => (
                    format!("iteration {it}: rollout {rollout}/{rollouts}"),
                    (800 * ((rollout - 1) * steps + step) / (rollouts * steps).max(1)) as u64,
                ),
                adapt::train::Phase::Fitting => (format!("iteration {it}: fitting"), 800),
            };
            bar.set_message(&message);
            bar.set_position(it as u64 * 1000 + within);
        },
        |r| {
            bar.set_position((r.iteration as u64 + 1) * 1000);
            let line = if json {
                serde_json::to_string(r).expect("reports serialize")
            } else {
                format!(
                    "iteration {}: {} transitions, mean return {:.1}, loss {:.4}{}, {} epochs, {:.1} s",
                    r.iteration,
                    r.transitions,
                    r.mean_return,
                    r.loss,
                    match (r.validation_loss, r.pre_error, r.post_error) {
                        (Some(v), Some(pre), Some(post)) => format!(
                            ", validation loss {v:.4}, {}-step error {pre:.4} → {post:.4}",
                            r.error_horizon
                        ),
                        _ => String::new(),
                    },
                    r.epochs,
                    r.seconds
                )
            };
            if json {
                println!("{line}");
            } else {
                bar.println(&line);
            }
        },
    )?;
    bar.finish();
    let rows = adapt::train::history(dir)?;
    let opt = |v: Option<f64>| v.map_or("—".into(), |v| format!("{v:.4}"));
    let mut md = format!(
        "# Training run\n\n- env: {}\n- rule: {:?}\n- seed: {}\n- wall time of this invocation: {:.1} s\n- checkpoint: `{}`\n- learning curve: `learning_curve.png` (`.svg`, `.csv`)\n\n| iteration | rollouts | transitions | mean return | loss | validation loss | {k}-step error pre | post | epochs | seconds |\n|---|---|---|---|---|---|---|---|---|---|\n",
        cfg.env,
        cfg.rule.kind,
        cfg.seed,
        clock.elapsed().as_secs_f64(),
        dir.join(adapt::train::CHECKPOINT).display(),
        k = cfg.eval.error_horizon,
    );
    for r in &rows {
        md += &format!(
            "| {} | {} | {} | {:.1} | {:.4} | {} | {} | {} | {} | {:.1} |\n",
            r.iteration,
            r.rollouts,
            r.transitions,
            r.mean_return,
            r.loss,
            opt(r.validation_loss.map(f64::from)),
            opt(r.pre_error),
            opt(r.post_error),
            r.epochs,
            r.seconds
        );
    }
    write(&dir.join("summary.md"), &md)?;
    plots::write_learning_curve(dir, &rows)?;
    let total: f64 = rows.iter().map(|r| r.seconds).sum();
    if json {
        println!(
            "{}",
            serde_json::json!({"checkpoint": dir.join(adapt::train::CHECKPOINT), "iterations": rows.len(), "seconds": total})
        );
    } else {
        println!(
            "trained: {} ({total:.0} s of iterations)",
            dir.join(adapt::train::CHECKPOINT).display()
        );
    }
    Ok(())
}

/// What a rollout command runs.
pub struct RolloutSpec {
    pub checkpoint: PathBuf,
    /// More MLP checkpoints of the same env that plan with the checkpoint's model as one ensemble
    /// (their predictions averaged, each adapted by the rule); the checkpoint's config runs it.
    pub ensemble: Vec<PathBuf>,
    /// What to run (default: the checkpoint's env unperturbed).
    pub task: Option<Task>,
    /// The update rules to run on the same seed (one, or several side by side with `--compare`);
    /// empty: the checkpoint's rule.
    pub rules: Vec<RuleKind>,
    pub seed: u64,
    pub steps: Option<usize>,
    /// Override the checkpoint's `mpc.precision`.
    pub precision: Option<Precision>,
    /// Override the checkpoint's `mpc.planner`.
    pub planner: Option<PlannerKind>,
    /// Override the test budget (`eval.candidates`, `eval.horizon`).
    pub budget: (Option<usize>, Option<usize>),
    /// Override the inner step size and steps of the rule at test time (GBAC's `eval.alpha` and
    /// `eval.inner_steps`, else `rule.alpha` and `rule.steps`).
    pub adaptation: (Option<f32>, Option<usize>),
    /// Render `rollout.mp4` (and `/camera` in the log) with these options.
    pub video: Option<RenderOptions>,
    pub out: PathBuf,
}

pub struct RolloutOutcome {
    pub rule: RuleKind,
    pub rollout: Rollout,
    pub files: Vec<PathBuf>,
}

/// What every rollout of one command shares: the model, the resolved config, the task's env.
struct Setup {
    checkpoint: PathBuf,
    /// The checkpoint's model, then the ensemble's other members.
    members: Vec<Learner>,
    cfg: Config,
    env: Env,
    loop_cfg: LoopConfig,
    label: String,
}

fn setup(spec: &RolloutSpec) -> Result<Setup> {
    let (learner, ck) = Learner::load(&spec.checkpoint, None)?;
    let stored: Config = ck.meta("config")?;
    let task = match &spec.task {
        Some(t) => t.clone(),
        None => Task::unperturbed(learner.arch.env),
    };
    if task.env != learner.arch.env {
        bail!(
            "checkpoint {} is for env {}, the task needs {}",
            spec.checkpoint.display(),
            learner.arch.env,
            task.env
        );
    }
    let mut members = vec![learner];
    for path in &spec.ensemble {
        members.push(ensemble_member(path, &members[0].arch)?);
    }
    if members.len() > 1 && members[0].arch.recurrent {
        bail!(
            "checkpoint {}: an LSTM (RBAC) model cannot plan in an ensemble (--ensemble takes MLP models)",
            spec.checkpoint.display()
        );
    }
    let env = task.env()?;
    let precision = match spec.precision {
        Some(Precision::Bf16) if !amx::available() => bail!("{}", NoAmx),
        Some(p) => p,
        // A checkpoint trained with bf16 planning still runs on a CPU without AMX, in f32.
        None if stored.mpc.precision == PrecisionSetting::Bf16 && !amx::available() => {
            eprintln!("note: this CPU has no AMX tiles; planning in f32 instead of the checkpoint's bf16");
            Precision::F32
        }
        None => stored.mpc.precision.on_this_cpu(),
    };
    // The checkpoint's resolved config, re-resolved by the same pipeline with the flags on top;
    // the run folder records the test budget it ran at.
    let (candidates, horizon) = stored.test_budget();
    let cfg = Document::of(&stored, &spec.checkpoint.display().to_string()).resolve(&Overrides {
        precision: Some(precision),
        planner: spec.planner,
        candidates: Some(spec.budget.0.unwrap_or(candidates)),
        horizon: Some(spec.budget.1.unwrap_or(horizon)),
        ..Overrides::default()
    })?;
    let steps = spec.steps.or(task.steps).unwrap_or(cfg.eval.steps);
    if steps <= cfg.eval.error_horizon {
        bail!(
            "{steps} steps: a rollout needs more than eval.error_horizon = {} steps to measure its model error",
            cfg.eval.error_horizon
        );
    }
    let loop_cfg = LoopConfig::test(&cfg, steps, spec.seed);
    Ok(Setup {
        checkpoint: spec.checkpoint.clone(),
        label: format!("{}, {}", task.env, task.describe()),
        members,
        cfg,
        env,
        loop_cfg,
    })
}

/// Loads one more member of an ensemble: an MLP for the same env, observations and actions as
/// the checkpoint's model `first` (its width, data and normalizers may differ).
fn ensemble_member(path: &Path, first: &Architecture) -> Result<Learner> {
    let (member, _) = Learner::load(path, None)?;
    let a = &member.arch;
    if a.recurrent || (a.env, a.obs, a.act) != (first.env, first.obs, first.act) {
        bail!(
            "--ensemble {}: a member must be an MLP for {} with {} observations and {} actions; it is {}",
            path.display(),
            first.env,
            first.obs,
            first.act,
            describe(a)
        );
    }
    Ok(member)
}

/// One closed-loop rollout with `rule`, and a snapshot every `stride` steps for the scene and
/// the video.
fn record(s: &Setup, rule: &RuleConfig, stride: usize, bar: &dyn Bars) -> Result<(Rollout, Recording)> {
    let mut env = s.env.clone();
    bar.start(s.loop_cfg.steps as u64, &format!("rollout ({:?})", rule.kind));
    let mut frames = vec![];
    let controller = closed_loop::Controller::Learned {
        members: &s.members,
        rule,
    };
    let rollout = closed_loop::run(controller, &mut env, &s.loop_cfg, |t, env| {
        bar.set_position(t as u64 + 1);
        if t % stride == 0 {
            frames.push((t, Snapshot::of(env)));
        }
    })?;
    bar.finish();
    Ok((rollout, Recording { env, frames }))
}

/// Rows of the summary's table on what the rule's inner update did (`adapt::diagnostics`), for a
/// rule that takes gradient steps: measured every 10th step on the window it adapted on and on the
/// next K transitions.
fn inner_step_rows(learner: &Learner, rule: &RuleConfig, rollout: &Rollout, cfg: &LoopConfig) -> String {
    let steps = adapt::learner::update_rule(rule.kind).steps_parameters();
    let Some(d) = steps
        .then(|| adapt::diagnostics::inner_steps(learner, rule, &rollout.path, cfg.window, cfg.error_horizon, 10))
        .flatten()
    else {
        return String::new();
    };
    format!(
        "| inner step: one-step loss on the M transitions it adapted on, θ* → φ (median change per step; {n} steps) | {:.5} → {:.5} ({:+.2}%) |\n| inner step: one-step loss on the next K = {k} transitions, θ* → φ | {:.5} → {:.5} ({:+.2}%) |\n| inner step: ‖φ − θ*‖ / ‖θ*‖ (median) | {:.2e} |\n",
        d.in_sample_before,
        d.in_sample_after,
        -100.0 * d.in_sample_drop,
        d.out_of_sample_before,
        d.out_of_sample_after,
        -100.0 * d.out_of_sample_drop,
        d.relative_step,
        n = d.steps,
        k = cfg.error_horizon,
    )
}

/// A run folder for one rollout: MCAP log (with `/scene`, and `/camera` when there are frames),
/// error plots, summary and the resolved config.
fn write_run(
    dir: &Path,
    s: &Setup,
    rule: &RuleConfig,
    rollout: &Rollout,
    recording: &Recording,
    frames: Vec<(usize, Vec<u8>)>,
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("create {}", dir.display()))?;
    let mut scene = Scene::new(&recording.env);
    let scenes = recording
        .frames
        .iter()
        .map(|(t, snapshot)| Ok((*t, scene.geoms(snapshot)?)))
        .collect::<Result<Vec<_>, envs::EnvError>>()?;
    let mcap = dir.join("rollout.mcap");
    let env = &recording.env;
    runlog::write_mcap(
        &mcap,
        rollout,
        env.observation_layout(),
        env.dt(),
        &runlog::Media { scenes, frames },
    )?;
    let (rows, events) = runlog::read_errors(&mcap)?;
    let mut files = vec![mcap];
    files.extend(plots::write_error_plots(dir, &rows, &events)?);
    let mean = |f: fn(&closed_loop::StepRecord) -> f64| {
        rollout.records.iter().map(f).sum::<f64>() / rollout.records.len().max(1) as f64
    };
    let loop_cfg = &s.loop_cfg;
    let inner = inner_step_rows(&s.members[0], rule, rollout, loop_cfg);
    let md = format!(
        "# Rollout\n\n- checkpoint: `{}`{}\n- env: {}\n- rule: {:?} (α {}, {} step(s), window M = {})\n- seed: {}, steps: {}, planner: {} {} × {} in {}{}\n\n| quantity | value |\n|---|---|\n| return | {:.2} |\n| median {k}-step error, pre-update (θ*) | {:.4} |\n| median {k}-step error, post-update (φ_t) | {:.4} |\n| mean adapt / plan / env ms per step | {:.2} / {:.2} / {:.3} |\n| candidates dropped (non-finite predictions) | {} |\n{inner}\nFiles: {}\n",
        s.checkpoint.display(),
        match s.members.len() {
            1 => String::new(),
            n => format!(" and {} more ensemble members (predictions averaged)", n - 1),
        },
        s.label,
        rule.kind,
        rule.alpha,
        rule.steps,
        loop_cfg.window,
        loop_cfg.seed,
        loop_cfg.steps,
        loop_cfg.planner,
        loop_cfg.candidates,
        loop_cfg.horizon,
        s.loop_cfg.precision,
        if loop_cfg.refine { " with QP refinement" } else { "" },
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
    let summary = dir.join("summary.md");
    write(&summary, &md)?;
    write(&dir.join("config.toml"), &s.cfg.to_toml())?;
    files.push(summary);
    if rollout.dropped() > 0 {
        eprintln!(
            "warning: the planner dropped {} candidates whose predictions were not finite",
            rollout.dropped()
        );
    }
    Ok(files)
}

/// Runs the spec's rules on the same seed. One rule writes its run folder into `out`; several
/// (`--compare`) write `out/RULE/` each. With a video, `out/rollout.mp4` shows the rules side by
/// side; the renderers open before any rollout, so a machine without EGL fails at once.
pub fn rollout(spec: &RolloutSpec, bars: &dyn Bars) -> Result<Vec<RolloutOutcome>> {
    let s = setup(spec)?;
    let rules = rules(&s, spec)?;
    let mut renderers = match &spec.video {
        Some(options) => video::renderers(&vec![&s.env; rules.len()], options)?,
        None => vec![],
    };
    let _lock = RunLock::acquire(&spec.out)?;
    let stride = video::frame_stride(s.env.dt());
    let runs = rules
        .iter()
        .map(|rule| record(&s, rule, stride, bars))
        .collect::<Result<Vec<_>>>()?;
    let mp4 = spec.out.join("rollout.mp4");
    let mut frames = if spec.video.is_some() {
        let panes: Vec<video::Pane> = rules
            .iter()
            .zip(&runs)
            .map(|(rule, (rollout, recording))| video::Pane {
                label: (rules.len() > 1).then(|| rule_label(rule.kind).to_string()),
                recording,
                rollout,
            })
            .collect();
        bars.start(0, "video");
        let frames = video::write(&mp4, &panes, &mut renderers, (s.env.dt(), stride), &mut |done, of| {
            bars.set_length(of as u64);
            bars.set_position(done as u64);
        })?;
        bars.finish();
        frames
    } else {
        vec![vec![]; rules.len()]
    };
    let mut outcomes = vec![];
    for (i, (rule, (rollout, recording))) in rules.iter().zip(runs).enumerate() {
        let dir = if rules.len() == 1 {
            spec.out.clone()
        } else {
            spec.out.join(rule.kind.name())
        };
        let mut files = write_run(&dir, &s, rule, &rollout, &recording, std::mem::take(&mut frames[i]))?;
        if spec.video.is_some() && i == 0 {
            files.insert(0, mp4.clone());
        }
        outcomes.push(RolloutOutcome {
            rule: rule.kind,
            rollout,
            files,
        });
    }
    Ok(outcomes)
}

/// The rules a spec asks for, with the checkpoint's settings, GBAC's test-time adaptation
/// (`eval.alpha`, `eval.inner_steps`) and the command line's `--alpha`, `--inner-steps` (for
/// every rule).
/// MB+DE on a model with a context input is refused without `--alpha`: it steps every weight,
/// and the checkpoint's `rule.alpha` is the context step's (1.0), which breaks the model.
fn rules(s: &Setup, spec: &RolloutSpec) -> Result<Vec<RuleConfig>> {
    let trained = &s.members[0].rule;
    let kinds = match spec.rules.is_empty() {
        true => vec![trained.kind],
        false => spec.rules.clone(),
    };
    kinds
        .into_iter()
        .map(|kind| {
            if kind == RuleKind::De && trained.context > 0 && spec.adaptation.0.is_none() {
                bail!(
                    "checkpoint {}: --rule de steps every weight, and its rule.alpha = {} is the step of its {}-entry context; give --alpha",
                    s.checkpoint.display(),
                    trained.alpha,
                    trained.context
                );
            }
            let rule = s.cfg.test_rule(&RuleConfig {
                kind,
                ..trained.clone()
            });
            Ok(RuleConfig {
                alpha: spec.adaptation.0.unwrap_or(rule.alpha),
                steps: spec.adaptation.1.unwrap_or(rule.steps),
                ..rule
            })
        })
        .collect()
}

/// The spec's rollouts exactly as [`rollout`] runs them, without a run folder (`out` and
/// `video` are not used): what the Python package returns when it is not asked to write one.
pub fn rollout_records(spec: &RolloutSpec, bars: &dyn Bars) -> Result<Vec<(RuleKind, Rollout)>> {
    let s = setup(spec)?;
    rules(&s, spec)?
        .iter()
        .map(|rule| Ok((rule.kind, record(&s, rule, usize::MAX, bars)?.0)))
        .collect()
}

/// A rule as a video pane names it.
fn rule_label(kind: RuleKind) -> &'static str {
    match kind {
        RuleKind::Mb => "MB (no adaptation)",
        RuleKind::De => "MB+DE",
        RuleKind::Gbac => "GBAC",
        RuleKind::Rbac => "RBAC",
    }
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

/// The demo's planner budget (candidates × horizon). Chosen on the validation seeds
/// (docs/notes/learned-control-at-standard.md, row 21): the shipped model returns as much there as at the thesis' test
/// budget 2500 × 15, at a 25th of its cost, so the demo runs in seconds without AMX too.
pub const DEMO_BUDGET: (usize, usize) = (150, 10);

/// `limber demo`: the shipped GBAC cheetah, a joint disabled half-way through the rollout,
/// planned at `budget` (candidates, horizon), with the same model not adapting (MB) beside it on
/// the same seed: `out/mb/` and then `out/gbac/`, and with a video both side by side.
pub fn demo(
    out: &Path,
    seed: u64,
    precision: Option<Precision>,
    planner: Option<PlannerKind>,
    budget: (usize, usize),
    video: Option<RenderOptions>,
    bars: &dyn Bars,
) -> Result<Vec<RolloutOutcome>> {
    std::fs::create_dir_all(out).with_context(|| format!("create {}", out.display()))?;
    let checkpoint = out.join("checkpoint.safetensors");
    std::fs::write(&checkpoint, DEMO_CHECKPOINT)?;
    let (learner, ck) = Learner::load(&checkpoint, None)?;
    let steps = ck.meta::<Config>("config")?.eval.steps;
    rollout(
        &RolloutSpec {
            checkpoint,
            ensemble: vec![],
            task: Some(Task {
                env: EnvKind::Cheetah,
                description: Some("front thigh disabled half-way".into()),
                steps: Some(steps),
                mjcf: None,
                schedule: Schedule::Switch {
                    at: steps / 2,
                    before: Perturbation::None,
                    after: Perturbation::DisabledJoint { joint: 3 },
                },
            }),
            rules: vec![RuleKind::Mb, learner.rule.kind],
            seed,
            steps: Some(steps),
            precision,
            planner,
            budget: (Some(budget.0), Some(budget.1)),
            adaptation: (None, None),
            video,
            out: out.to_path_buf(),
        },
        bars,
    )
}
