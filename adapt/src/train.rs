//! Meta-training (Algorithm 6): iteration 0 collects random-action rollouts, later iterations
//! collect on-policy with MPC over the current model and its update rule, each rollout on a task
//! sampled from the env's training distribution; the aggregate is fitted after each; after each
//! iteration the dataset and then the checkpoint are written atomically, so a killed run resumes
//! after its last finished iteration with nothing lost.

use crate::closed_loop::{random_path, run, LoopConfig};
use crate::config::Config;
use crate::data::{Dataset, Path as DataPath};
use crate::learner::{Architecture, Learner, LearnerError};
use dynamics::checkpoint::{Checkpoint, CheckpointError};
use dynamics::{Params, Tensor};
use envs::{suite, Env, EnvError, Schedule};
use mpc::CommandFilter;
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
}

/// What one finished iteration reports.
#[derive(Clone, Debug, serde::Serialize)]
pub struct IterationReport {
    pub iteration: usize,
    pub rollouts: usize,
    pub transitions: usize,
    /// Mean return of this iteration's rollouts (random actions in iteration 0).
    pub mean_return: f64,
    /// Mean training loss of the last epoch (post-update loss for GBAC), normalized units.
    pub loss: f32,
    pub seconds: f64,
}

/// Progress events for a progress bar: (what, done, total).
pub type Progress<'a> = &'a mut dyn FnMut(&str, u64, u64);

pub fn architecture(cfg: &Config, env: &Env) -> Architecture {
    let recurrent = cfg.rule.kind == crate::config::RuleKind::Rbac;
    Architecture {
        env: cfg.env,
        obs: env.obs_dim(),
        act: env.act_dim(),
        hidden: if recurrent {
            cfg.model.lstm.clone()
        } else {
            cfg.model.hidden.clone()
        },
        recurrent,
    }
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

/// Trains in `dir` (created if needed). With `resume`, continues after the last checkpoint there.
pub fn train(
    cfg: &Config,
    dir: &Path,
    resume: bool,
    progress: Progress,
    mut report: impl FnMut(&IterationReport),
) -> Result<Learner, TrainError> {
    std::fs::create_dir_all(dir).map_err(|source| CheckpointError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut env = Env::new(cfg.env)?;
    let arch = architecture(cfg, &env);
    let ck_path: PathBuf = dir.join(CHECKPOINT);
    let (mut learner, mut data, start) = if resume && ck_path.exists() {
        let (learner, ck) = Learner::load(&ck_path, Some(&arch))?;
        let done: usize = ck.meta("iterations_done")?;
        let paths: usize = ck.meta("paths")?;
        // The data file may hold one iteration more than the checkpoint (a kill in between).
        let data = load_data(&dir.join(DATA), arch.obs, arch.act, paths)?;
        (learner, data, done)
    } else {
        let mut rng = StdRng::seed_from_u64(cfg.seed);
        let learner = Learner::new(arch.clone(), cfg.rule.clone(), cfg.train.lr, &mut rng);
        (learner, Dataset::new(arch.obs, arch.act), 0)
    };
    let t = &cfg.train;
    for it in start..t.iterations {
        let clock = std::time::Instant::now();
        let mut rng = StdRng::seed_from_u64(cfg.seed.wrapping_mul(1_000_003).wrapping_add(it as u64));
        let n = if it == 0 { t.random_rollouts } else { t.rollouts };
        let mut returns = 0.0;
        for r in 0..n {
            let seed = cfg.seed * 1_000_000 + (it * 1000 + r) as u64;
            env.set_schedule(match t.task.and_then(suite::test_task) {
                Some(task) => task.schedule,
                None => Schedule::Sampled(suite::training(cfg.env)),
            });
            let path = if it == 0 {
                let (path, ret) = random_path(&mut env, t.steps, seed)?;
                returns += ret;
                path
            } else {
                let loop_cfg = LoopConfig::new(cfg, t.steps, 0, seed);
                let mut filter = CommandFilter::pass_through(arch.act);
                let rollout = run(&learner, &cfg.rule, &mut env, &loop_cfg, &mut filter, |s| {
                    progress(
                        &format!("iteration {it}: rollout {}/{n}", r + 1),
                        s as u64 + 1,
                        t.steps as u64,
                    )
                })?;
                returns += rollout.total_return;
                rollout.path
            };
            data.push(path);
        }
        progress(&format!("iteration {it}: fitting"), 0, 1);
        let loss = learner.fit(&data, cfg, &mut rng);
        save_data(&data, &dir.join(DATA))?;
        learner.save(
            &ck_path,
            cfg,
            &[
                ("iterations_done", serde_json::json!(it + 1)),
                ("paths", serde_json::json!(data.paths.len())),
            ],
        )?;
        report(&IterationReport {
            iteration: it,
            rollouts: n,
            transitions: data.transitions(),
            mean_return: returns / n.max(1) as f64,
            loss,
            seconds: clock.elapsed().as_secs_f64(),
        });
    }
    Ok(learner)
}
