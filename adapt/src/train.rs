//! Meta-training (Algorithm 6): iteration 0 collects random-action rollouts, later iterations
//! collect on-policy with MPC over the current model and its update rule, each rollout on a task
//! sampled from the env's training distribution; the aggregate is fitted after each; after each
//! iteration the dataset and then the checkpoint are written atomically, so a killed run resumes
//! after its last finished iteration with nothing lost.

use crate::closed_loop::{k_step_error, median, random_path, run, Controller, LoopConfig};
use crate::config::Config;
use crate::data::{Dataset, Path as DataPath};
use crate::learner::{Architecture, Learner, LearnerError};
use crate::seeds::Seeds;
use dynamics::checkpoint::{Checkpoint, CheckpointError};
use dynamics::{Params, Tensor};
use envs::{suite, Env, EnvError, Schedule};
use mpc::BatchDynamics;
use rand::rngs::StdRng;
use rand::SeedableRng;
use std::path::{Path, PathBuf};

pub const CHECKPOINT: &str = "checkpoint.safetensors";
pub const DATA: &str = "data.safetensors";

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Learner(#[from] LearnerError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("model.blind: env {env} has no observation '{name}' (its observations: {names})")]
    Blind { env: String, name: String, names: String },
    #[error(transparent)]
    Lock(#[from] crate::runlock::LockError),
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
}

/// What one finished iteration reports.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct IterationReport {
    pub iteration: usize,
    pub rollouts: usize,
    pub transitions: usize,
    /// Mean return of this iteration's rollouts (random actions in iteration 0).
    pub mean_return: f64,
    /// Mean training loss of the last epoch (post-update loss for GBAC), normalized units.
    pub loss: f32,
    /// The same loss on the validation paths (`train.validation_every`), if there are any.
    pub validation_loss: Option<f32>,
    /// Median K-step error (`eval.error_horizon`) on the validation paths before and after
    /// adaptation on the M transitions before each start.
    pub pre_error: Option<f64>,
    pub post_error: Option<f64>,
    /// K of those errors.
    pub error_horizon: usize,
    /// Epochs the fitting ran (fewer than `train.epochs` when it stopped early).
    pub epochs: usize,
    pub seconds: f64,
}

/// Where a training run is, for a progress bar.
#[derive(Clone, Copy, Debug)]
pub enum Phase {
    /// Step `step` (from 1) of `steps` of on-policy rollout `rollout` (from 1) of `rollouts`.
    Rollout {
        rollout: usize,
        rollouts: usize,
        step: usize,
        steps: usize,
    },
    /// Fitting the model on the aggregate.
    Fitting,
}

/// Progress events: (iteration, phase).
pub type Progress<'a> = &'a mut dyn FnMut(usize, Phase);

/// The model `cfg` trains for `env`; a `model.blind` name the env does not observe is an error.
pub fn architecture(cfg: &Config, env: &Env) -> Result<Architecture, TrainError> {
    let recurrent = cfg.rule.kind == crate::config::RuleKind::Rbac;
    let names = env.observation_layout();
    let blind = cfg
        .model
        .blind
        .iter()
        .map(|b| {
            names.iter().position(|n| n == b).ok_or_else(|| TrainError::Blind {
                env: cfg.env.to_string(),
                name: b.clone(),
                names: names.join(", "),
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Architecture {
        env: cfg.env,
        obs: env.obs_dim(),
        act: env.act_dim(),
        hidden: if recurrent {
            cfg.model.lstm.clone()
        } else {
            cfg.model.hidden.clone()
        },
        recurrent,
        blind,
        context: cfg.rule.context,
    })
}

fn save_data(data: &Dataset, path: &Path) -> Result<(), CheckpointError> {
    let mut named = vec![];
    for (i, p) in data.paths.iter().enumerate() {
        let t = p.len(data.act_dim);
        named.push((
            format!("path{i:05}/obs"),
            Tensor::from_vec(p.obs.clone(), (t + 1, data.obs_dim)),
        ));
        named.push((
            format!("path{i:05}/act"),
            Tensor::from_vec(p.act.clone(), (t, data.act_dim)),
        ));
    }
    Checkpoint::new(&Params::new(named)).save(path)
}

fn load_data(path: &Path, obs: usize, act: usize, paths: usize) -> Result<Dataset, CheckpointError> {
    let ck = Checkpoint::<f64>::load(path)?;
    let mut data = Dataset::new(obs, act);
    for i in 0..paths {
        let get = |k: &str| {
            let name = format!("path{i:05}/{k}");
            ck.tensor(&name).map(|t| t.to_vec()).ok_or(CheckpointError::Missing {
                path: path.to_path_buf(),
                name,
            })
        };
        data.push(DataPath {
            obs: get("obs")?,
            act: get("act")?,
        });
    }
    Ok(data)
}

/// How many iterations the run in `dir` has finished (`None`: no readable checkpoint).
pub fn iterations_done(dir: &Path) -> Option<usize> {
    Checkpoint::<f32>::load(dir.join(CHECKPOINT))
        .ok()?
        .meta("iterations_done")
        .ok()
}

/// The learning curve of a training run: every finished iteration's report, from its checkpoint.
pub fn history(dir: &Path) -> Result<Vec<IterationReport>, TrainError> {
    Ok(Checkpoint::<f32>::load(dir.join(CHECKPOINT))?.meta("history")?)
}

/// Where each invocation of a training ran: one JSON line per start or resume in `ran_on.jsonl`.
pub const RAN_ON: &str = "ran_on.jsonl";

/// Appends this machine and build, from iteration `start` on, to the run folder's [`RAN_ON`].
pub fn record_machine(dir: &Path, start: usize) -> Result<(), TrainError> {
    use std::io::Write;
    let line = serde_json::json!({ "from_iteration": start, "ran_on": crate::machine::Machine::this() });
    let path = dir.join(RAN_ON);
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .and_then(|mut f| writeln!(f, "{line}"))
        .map_err(|source| CheckpointError::Io { path, source })?;
    Ok(())
}

/// Trains in `dir` (created if needed). With `resume`, continues after the last checkpoint there.
pub fn train(
    cfg: &Config,
    dir: &Path,
    resume: bool,
    progress: Progress,
    mut report: impl FnMut(&IterationReport),
) -> Result<Learner, TrainError> {
    // Held until training returns: a second writer of `dir` is refused, naming this process.
    let _lock = crate::runlock::RunLock::acquire(dir)?;
    // "auto" precision is decided now, and the run folder and checkpoint record the choice.
    let cfg = &cfg.for_this_cpu();
    cfg.check_hardware(&dir.join("config.toml").display().to_string())?;
    // An oracle trains on its task's env (a user's MJCF too), everyone else on the built-in one.
    let task = cfg.train.task.as_ref().and_then(|t| t.task());
    let mut env = match &task {
        Some(t) => t.env()?,
        None => Env::new(cfg.env)?,
    };
    let arch = architecture(cfg, &env)?;
    let ck_path: PathBuf = dir.join(CHECKPOINT);
    let (mut learner, mut data, mut history, start) = if resume && ck_path.exists() {
        let (learner, ck) = Learner::load(&ck_path, Some(&arch))?;
        let done: usize = ck.meta("iterations_done")?;
        // A finished run is its checkpoint: the data is not read (a shipped model has none).
        if done >= cfg.train.iterations {
            return Ok(learner);
        }
        let paths: usize = ck.meta("paths")?;
        // The data file may hold one iteration more than the checkpoint (a kill in between).
        let data = load_data(&dir.join(DATA), arch.obs, arch.act, paths)?;
        // Checkpoints written before the learning curve existed have no history.
        let history: Vec<IterationReport> = ck.meta("history").unwrap_or_default();
        (learner, data, history, done)
    } else {
        // A fresh run records the values it trains with; `--resume` and the eval's model cache
        // read them back.
        let config = dir.join("config.toml");
        let tmp = config.with_extension("toml.tmp");
        std::fs::write(&tmp, cfg.to_toml())
            .and_then(|_| std::fs::rename(&tmp, &config))
            .map_err(|source| CheckpointError::Io { path: config, source })?;
        let mut rng = StdRng::seed_from_u64(Seeds(cfg.seed).init());
        let learner = Learner::new(arch.clone(), cfg.rule.clone(), cfg.train.lr, &mut rng);
        (learner, Dataset::new(arch.obs, arch.act), vec![], 0)
    };
    record_machine(dir, start)?;
    let t = &cfg.train;
    for it in start..t.iterations {
        let clock = std::time::Instant::now();
        let mut rng = StdRng::seed_from_u64(Seeds(cfg.seed).iteration(it));
        let n = if it == 0 { t.random_rollouts } else { t.rollouts };
        let mut returns = 0.0;
        for r in 0..n {
            let seed = Seeds(cfg.seed).collection(it, r);
            env.set_schedule(match &task {
                Some(task) => task.schedule.clone(),
                None => Schedule::Sampled(suite::training(cfg.env)),
            });
            let path = if it == 0 {
                let (path, ret) = random_path(&mut env, t.steps, seed)?;
                returns += ret;
                path
            } else {
                let loop_cfg = LoopConfig::training(cfg, t.steps, seed);
                let controller = Controller::Learned {
                    members: std::slice::from_ref(&learner),
                    rule: &cfg.rule,
                };
                let rollout = run(controller, &mut env, &loop_cfg, |s, _| {
                    progress(
                        it,
                        Phase::Rollout {
                            rollout: r + 1,
                            rollouts: n,
                            step: s + 1,
                            steps: t.steps,
                        },
                    )
                })?;
                returns += rollout.total_return;
                rollout.path
            };
            data.push(path);
        }
        progress(it, Phase::Fitting);
        let (fitted, validation) = split_validation(&data, t.validation_every);
        let fit = learner.fit(&fitted, validation.as_ref(), cfg, &mut rng);
        let (pre_error, post_error) = match &validation {
            Some(val) => validation_errors(&learner, val, cfg),
            None => (None, None),
        };
        history.push(IterationReport {
            iteration: it,
            rollouts: n,
            transitions: data.transitions(),
            mean_return: returns / n.max(1) as f64,
            loss: fit.loss,
            validation_loss: fit.validation,
            pre_error,
            post_error,
            error_horizon: cfg.eval.error_horizon,
            epochs: fit.epochs,
            seconds: clock.elapsed().as_secs_f64(),
        });
        save_data(&data, &dir.join(DATA))?;
        learner.save(
            &ck_path,
            cfg,
            &[
                ("iterations_done", serde_json::json!(it + 1)),
                ("paths", serde_json::json!(data.paths.len())),
                ("history", serde_json::to_value(&history).expect("reports serialize")),
            ],
        )?;
        report(history.last().expect("just pushed"));
    }
    Ok(learner)
}

/// The paths fitted and the validation paths (every `every`-th rollout; none when 0, and then
/// the aggregate is fitted as it is, without a copy).
pub fn split_validation(data: &Dataset, every: usize) -> (std::borrow::Cow<'_, Dataset>, Option<Dataset>) {
    if every == 0 {
        return (std::borrow::Cow::Borrowed(data), None);
    }
    let is_validation = |i: usize| i % every == every - 1;
    (
        std::borrow::Cow::Owned(data.subset(|i| !is_validation(i))),
        Some(data.subset(is_validation)),
    )
}

/// The aggregate a run in `dir` has collected so far (its `data.safetensors`, as many paths as
/// its checkpoint's finished iterations hold).
pub fn collected(dir: &Path) -> Result<Dataset, TrainError> {
    let ck = Checkpoint::<f32>::load(dir.join(CHECKPOINT))?;
    let (arch, paths): (Architecture, usize) = (ck.meta("architecture")?, ck.meta("paths")?);
    Ok(load_data(&dir.join(DATA), arch.obs, arch.act, paths)?)
}

/// Median K-step errors of θ* and of the adapted model over starts spread through the
/// validation paths: each start t adapts on transitions t − M … t − 1 (GBAC, MB+DE: a gradient
/// step; RBAC: the hidden state run over them) and rolls K steps from s_t with the recorded actions.
pub fn validation_errors(learner: &Learner, val: &Dataset, cfg: &Config) -> (Option<f64>, Option<f64>) {
    use rayon::prelude::*;
    let (m, k) = (cfg.train.m, cfg.eval.error_horizon);
    let (o, a) = (val.obs_dim, val.act_dim);
    let starts: Vec<(usize, usize)> = (0..val.paths.len())
        .flat_map(|p| {
            let len = val.paths[p].len(a);
            let last = len.saturating_sub(k);
            (m..=last)
                .step_by(((last.saturating_sub(m)) / 8).max(1))
                .map(move |t| (p, t))
        })
        .collect();
    let precision = cfg.mpc.precision.on_this_cpu();
    let prior = learner.planning(&learner.params, precision);
    let std = &learner.norms.obs.std;
    let errors: Vec<(f64, f64)> = starts
        .par_iter()
        .map(|&(p, t)| {
            let path = &val.paths[p];
            let mut ws = prior.workspace(1);
            let pre = k_step_error(&prior, &mut ws, path, t, k, std);
            let window = path.transitions(t - m, m, o, a);
            let adapted = learner
                .update_rule(learner.rule.kind)
                .adapted(learner, &learner.rule, &window, precision, &prior, &mut ws)
                .unwrap_or_else(|| prior.clone());
            (pre, k_step_error(&adapted, &mut ws, path, t, k, std))
        })
        .collect();
    (median(errors.iter().map(|e| e.0)), median(errors.iter().map(|e| e.1)))
}
