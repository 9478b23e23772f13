//! `limber rl train`: a model-free policy trained by TRPO on a MuJoCo env, in a run folder with
//! its learning curve, resumable. On the training distribution this is the thesis' "MF" row at
//! the model-based methods' data budget; on one test task, its "MF oracle". Settings default to
//! the thesis' (table B.1.5: KL step 0.05, 50,000 steps per iteration over 50 episodes). It is
//! also what trains `limber eval`'s `mf` and `mf-oracle` rows ([`Trpo`]).

use crate::progress::Bars;
use adapt::eval::{EvalError, Policy, PolicySpec, PolicyTrainer};
use anyhow::{bail, Context, Result};
use envs::{Schedule, Task};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rl::batch::{mean_return, sample, samples};
use rl::mujoco::Mujoco;
use rl::policy::GaussianMlp;
use rl::trpo::{trpo_step, TrpoConfig};
use rl::Env;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// Where a run's policy trains: a test task's perturbations, or the training distribution.
fn schedule(cfg: &PolicySpec) -> Result<Schedule> {
    Ok(match cfg.task {
        None => Schedule::Sampled(envs::suite::training(cfg.env)),
        Some(id) => {
            let task = Task::builtin(id).with_context(|| format!("task {id}: not a test task (a)–(m)"))?;
            if task.env != cfg.env {
                bail!("task ({id}) is a {} task, not {}", task.env, cfg.env);
            }
            task.schedule
        }
    })
}

/// A line of `train.jsonl`: one TRPO iteration.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PolicyLine {
    pub iteration: usize,
    /// Environment steps so far, this iteration's included.
    pub steps: usize,
    pub mean_return: f64,
    pub kl: f64,
    pub backtracks: Option<usize>,
    pub seconds: f64,
}

/// Trains `cfg` into `dir`, resuming from its checkpoint; returns the learning curve.
pub fn train_policy(cfg: &PolicySpec, dir: &Path, bars: &dyn Bars) -> Result<Vec<PolicyLine>> {
    if cfg.batch < cfg.horizon || cfg.steps == 0 {
        bail!(
            "rl train: a batch of {} steps is less than one episode of {}, or no steps",
            cfg.batch,
            cfg.horizon
        );
    }
    let schedule = schedule(cfg)?;
    let saved = dir.join("config.toml");
    let text = toml::to_string(cfg)?;
    if saved.exists() {
        let before: PolicySpec =
            toml::from_str(&std::fs::read_to_string(&saved)?).with_context(|| format!("{}", saved.display()))?;
        if &before != cfg {
            bail!("{} holds a run of another config; give another --out", dir.display());
        }
    } else {
        std::fs::create_dir_all(dir)?;
        std::fs::write(&saved, &text)?;
    }
    let name = cfg.env.to_string();
    let probe = Mujoco::new(cfg.env, schedule.clone(), cfg.horizon, 0)?;
    let policy = GaussianMlp::new(probe.obs_dim(), &cfg.hidden, probe.act_dim());
    let (last, curve) = (dir.join("policy.safetensors"), dir.join("train.jsonl"));
    let (mut params, done) = match last.exists() {
        true => {
            let s = GaussianMlp::load(&last, &name)?;
            (s.params, s.iterations)
        }
        false => (policy.init(&mut StdRng::seed_from_u64(cfg.seed), cfg.log_std), 0),
    };
    let mut lines: Vec<PolicyLine> = crate::curve::resume(&curve, done)?;
    let trpo = TrpoConfig {
        max_kl: cfg.max_kl,
        ..TrpoConfig::default()
    };
    let total = cfg.iterations();
    if done < total {
        adapt::train::record_machine(dir, done)?;
    }
    bars.start(total as u64, &format!("TRPO on {name}"));
    bars.set_position(done as u64);
    for iteration in done..total {
        let clock = Instant::now();
        // Each iteration's episodes and noise come from (seed, iteration): a resumed run is the run.
        let mut rng = StdRng::seed_from_u64((cfg.seed + 1) << 32 | iteration as u64);
        let first_episode = (cfg.seed << 32) + (iteration * cfg.batch.div_ceil(cfg.horizon)) as u64;
        let mut env = Mujoco::new(cfg.env, schedule.clone(), cfg.horizon, first_episode)?;
        // The last iteration takes what is left of the budget (at least one episode).
        let batch = cfg.batch.min(cfg.steps - iteration * cfg.batch).max(cfg.horizon);
        let episodes = sample(&mut env, &policy, &params, batch, &mut rng)?;
        let s = samples(&episodes, cfg.gamma, cfg.lambda)?;
        let (next, report) = trpo_step(&policy, &params, &s, &trpo)?;
        let line = PolicyLine {
            iteration,
            steps: lines.last().map_or(0, |l: &PolicyLine| l.steps) + episodes.len() * cfg.horizon,
            mean_return: mean_return(&episodes),
            kl: report.kl,
            backtracks: report.backtracks,
            seconds: clock.elapsed().as_secs_f64(),
        };
        crate::curve::append(&curve, &line)?;
        params = next;
        let tmp = last.with_extension("tmp");
        policy.save(&params, &name, iteration + 1, &tmp)?;
        std::fs::rename(&tmp, &last)?;
        bars.set_message(&format!("TRPO on {name}: return {:.1}", line.mean_return));
        lines.push(line);
        bars.set_position(iteration as u64 + 1);
    }
    bars.finish();
    Ok(lines)
}

/// `limber eval`'s trainer of the model-free rows' policies: [`train_policy`] into the eval's
/// `models/` folder, then the policy's mean actions.
pub struct Trpo;

impl PolicyTrainer for Trpo {
    fn train(&self, spec: &PolicySpec, dir: &Path) -> Result<Policy, EvalError> {
        let failed = |e: anyhow::Error| EvalError::Spec(format!("policy {}: {e:#}", dir.display()));
        train_policy(spec, dir, &crate::progress::Quiet).map_err(failed)?;
        let saved =
            GaussianMlp::load(&dir.join("policy.safetensors"), &spec.env.to_string()).map_err(|e| failed(e.into()))?;
        Ok(Box::new(move |obs: &[f64]| {
            saved.policy.mean_action(&saved.params, obs)
        }))
    }

    fn trained(&self, spec: &PolicySpec, dir: &Path) -> bool {
        let same = std::fs::read_to_string(dir.join("config.toml"))
            .ok()
            .and_then(|t| toml::from_str::<PolicySpec>(&t).ok())
            .is_some_and(|s| &s == spec);
        same && GaussianMlp::load(&dir.join("policy.safetensors"), &spec.env.to_string())
            .is_ok_and(|s| s.iterations >= spec.iterations())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::progress::{KillAt, Quiet};

    fn small(task: Option<char>) -> PolicySpec {
        PolicySpec {
            batch: 400,
            horizon: 200,
            hidden: vec![8],
            ..PolicySpec::thesis(envs::EnvKind::Cheetah, task, 1200, 3)
        }
    }

    fn folder(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("limber-rl-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    fn strip_seconds(lines: &[PolicyLine]) -> Vec<String> {
        lines
            .iter()
            .map(|l| {
                serde_json::to_string(&PolicyLine {
                    seconds: 0.0,
                    ..l.clone()
                })
                .unwrap()
            })
            .collect()
    }

    #[test]
    fn a_killed_policy_run_resumes_to_the_same_curve_and_policy() {
        let cfg = small(None);
        let whole = folder("whole");
        let curve = train_policy(&cfg, &whole, &Quiet).unwrap();
        assert_eq!((curve.len(), curve[2].steps), (3, 1200));
        let parts = folder("parts");
        let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| train_policy(&cfg, &parts, &KillAt(2))));
        assert!(killed.is_err());
        let resumed = train_policy(&cfg, &parts, &Quiet).unwrap();
        assert_eq!(strip_seconds(&curve), strip_seconds(&resumed));
        let params = |dir: &std::path::Path| {
            rl::trpo::flatten(
                &GaussianMlp::load(&dir.join("policy.safetensors"), "cheetah")
                    .unwrap()
                    .params,
            )
        };
        assert_eq!(params(&whole), params(&parts));
    }

    #[test]
    fn bad_runs_are_refused_naming_what_and_a_budget_is_kept() {
        let dir = folder("bad");
        let short = PolicySpec {
            batch: 100,
            ..small(None)
        };
        let e = train_policy(&short, &dir, &Quiet).unwrap_err().to_string();
        assert!(
            e.contains("a batch of 100 steps is less than one episode of 200"),
            "{e}"
        );
        let e = train_policy(&small(Some('h')), &dir, &Quiet).unwrap_err().to_string();
        assert!(e.contains("task (h) is a ant task, not cheetah"), "{e}");
        train_policy(
            &PolicySpec {
                steps: 400,
                ..small(None)
            },
            &dir,
            &Quiet,
        )
        .unwrap();
        let e = train_policy(&small(None), &dir, &Quiet).unwrap_err().to_string();
        assert!(e.contains("holds a run of another config"), "{e}");
    }
}
