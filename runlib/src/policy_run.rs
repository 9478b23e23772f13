//! `limber rl train`: a model-free policy trained by TRPO on a MuJoCo env, in a run folder with
//! its learning curve, resumable. On the training distribution this is the thesis' "MF" row at
//! the model-based methods' data budget; on one test task, its "MF oracle". Settings default to
//! the thesis' (table B.1.5: KL step 0.05, 50,000 steps per iteration over 50 episodes).

use crate::progress::Bars;
use anyhow::{bail, Context, Result};
use envs::{EnvKind, Schedule, Task};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rl::batch::{mean_return, sample, samples};
use rl::mujoco::Mujoco;
use rl::policy::GaussianMlp;
use rl::trpo::{trpo_step, TrpoConfig};
use rl::Env;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;
use std::time::Instant;

/// What a policy run trains: everything that determines it (`config.toml` of its folder).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyRunConfig {
    pub env: EnvKind,
    /// A test task's letter to train on (the MF oracle); none: the env's training distribution.
    pub task: Option<char>,
    /// Environment steps in all (whole iterations: rounded up to a multiple of `batch`).
    pub steps: usize,
    /// Environment steps per TRPO iteration.
    pub batch: usize,
    /// Steps per episode (default: the env's thesis T).
    pub horizon: usize,
    pub hidden: Vec<usize>,
    pub max_kl: f64,
    pub gamma: f64,
    pub lambda: f64,
    pub log_std: f64,
    pub seed: u64,
}

impl PolicyRunConfig {
    /// The thesis' TRPO settings for `env` with a budget of `steps`.
    pub fn thesis(env: EnvKind, task: Option<char>, steps: usize, seed: u64) -> Self {
        Self {
            env,
            task,
            steps,
            batch: 50_000,
            horizon: envs::suite::horizon(env),
            hidden: vec![32, 32],
            max_kl: 0.05,
            gamma: 0.99,
            lambda: 0.97,
            log_std: 0.0,
            seed,
        }
    }

    pub fn iterations(&self) -> usize {
        self.steps.div_ceil(self.batch)
    }

    fn schedule(&self) -> Result<Schedule> {
        Ok(match self.task {
            None => Schedule::Sampled(envs::suite::training(self.env)),
            Some(id) => {
                let task = Task::builtin(id).with_context(|| format!("task {id}: not a test task (a)–(m)"))?;
                if task.env != self.env {
                    bail!("task ({id}) is a {} task, not {}", task.env, self.env);
                }
                task.schedule
            }
        })
    }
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
pub fn train_policy(cfg: &PolicyRunConfig, dir: &Path, bars: &dyn Bars) -> Result<Vec<PolicyLine>> {
    if cfg.batch < cfg.horizon || cfg.steps == 0 {
        bail!(
            "rl train: a batch of {} steps is less than one episode of {}, or no steps",
            cfg.batch,
            cfg.horizon
        );
    }
    let schedule = cfg.schedule()?;
    let saved = dir.join("config.toml");
    let text = toml::to_string(cfg)?;
    if saved.exists() {
        let before: PolicyRunConfig =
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
    let mut lines: Vec<PolicyLine> = match curve.exists() {
        true => std::fs::read_to_string(&curve)?
            .lines()
            .take(done)
            .map(|l| serde_json::from_str(l).with_context(|| format!("{}", curve.display())))
            .collect::<Result<_>>()?,
        false => vec![],
    };
    if lines.len() != done {
        bail!(
            "{}: {} lines, the checkpoint has {done} iterations",
            curve.display(),
            lines.len()
        );
    }
    std::fs::write(
        &curve,
        lines
            .iter()
            .map(|l| serde_json::to_string(l).unwrap() + "\n")
            .collect::<String>(),
    )?;
    let trpo = TrpoConfig {
        max_kl: cfg.max_kl,
        ..TrpoConfig::default()
    };
    let total = cfg.iterations();
    bars.start(total as u64, &format!("TRPO on {name}"));
    bars.set_position(done as u64);
    for iteration in done..total {
        let clock = Instant::now();
        // Each iteration's episodes and noise come from (seed, iteration): a resumed run is the run.
        let mut rng = StdRng::seed_from_u64((cfg.seed + 1) << 32 | iteration as u64);
        let first_episode = (cfg.seed << 32) + (iteration * cfg.batch.div_ceil(cfg.horizon)) as u64;
        let mut env = Mujoco::new(cfg.env, schedule.clone(), cfg.horizon, first_episode)?;
        let episodes = sample(&mut env, &policy, &params, cfg.batch, &mut rng)?;
        let s = samples(&episodes, cfg.gamma, cfg.lambda)?;
        let (next, report) = trpo_step(&policy, &params, &s, &trpo)?;
        let line = PolicyLine {
            iteration,
            steps: (iteration + 1) * episodes.len() * cfg.horizon,
            mean_return: mean_return(&episodes),
            kl: report.kl,
            backtracks: report.backtracks,
            seconds: clock.elapsed().as_secs_f64(),
        };
        let mut f = std::fs::OpenOptions::new().append(true).open(&curve)?;
        writeln!(f, "{}", serde_json::to_string(&line)?)?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::progress::Quiet;

    /// Stops a run after `at` iterations, as a kill would.
    struct KillAt(u64);

    impl Bars for KillAt {
        fn start(&self, _: u64, _: &str) {}
        fn set_message(&self, _: &str) {}
        fn set_length(&self, _: u64) {}
        fn set_position(&self, position: u64) {
            assert!(position < self.0, "killed");
        }
        fn finish(&self) {}
    }

    fn small(task: Option<char>) -> PolicyRunConfig {
        PolicyRunConfig {
            batch: 400,
            horizon: 200,
            hidden: vec![8],
            ..PolicyRunConfig::thesis(EnvKind::Cheetah, task, 1200, 3)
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
    fn bad_runs_are_refused_naming_what() {
        let dir = folder("bad");
        let short = PolicyRunConfig {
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
            &PolicyRunConfig {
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
