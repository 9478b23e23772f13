//! `limber meta-rl`: MAML for RL against its baselines (thesis §4.6.3, Figure 5) in one
//! experiment folder. Every (method, training seed) trains into `models/<method>-s<seed>/` with
//! its learning curve and resumes where a killed run stopped; the evaluation adapts each model on
//! held-out tasks and writes `results/<method>-s<seed>.json`, one curve per task, which the
//! results page (`limber report`) and its chart are built from ([`page`]).

mod check;
pub mod page;
#[cfg(test)]
mod tests;

use crate::progress::Bars;
use adapt::machine::Machine;
use anyhow::{bail, Context, Result};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rl::locomotion::Locomotion;
use rl::maml::{adaptation_curve, meta_iteration, multitask_iteration, IterationReport, MamlConfig};
use rl::nav::Nav;
use rl::policy::{Activation, GaussianMlp};
use rl::trpo::TrpoConfig;
use rl::{Env, RlError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// An experiment file (`configs/experiments/maml-nav.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// The task family: `nav` (2D navigation), `cheetah-direction` or `cheetah-velocity`.
    pub domain: Domain,
    /// Models per method that differ only in the training seed (0, 1, …).
    pub train_seeds: usize,
    pub methods: Vec<Method>,
    pub policy: PolicyConfig,
    pub train: TrainConfig,
    pub eval: EvalConfig,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyConfig {
    pub hidden: Vec<usize>,
    pub activation: Activation,
    /// The initial log standard deviation of the actions.
    pub log_std: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Meta-iterations (MAML) or TRPO iterations (pretrained, oracle).
    pub iterations: usize,
    /// Tasks per iteration.
    pub meta_batch: usize,
    /// Episodes per task and batch.
    pub episodes: usize,
    /// MAML's inner step size α.
    pub inner_lr: f64,
    /// The TRPO step's KL bound (the meta-step's for MAML).
    pub max_kl: f64,
    pub gamma: f64,
    pub lambda: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalConfig {
    /// Held-out tasks, drawn from `seed`.
    pub tasks: usize,
    pub seed: u64,
    /// Episodes per adaptation step (and for each point of the curve).
    pub episodes: usize,
    /// MAML's step sizes, one per adaptation step (the thesis: 0.1, then 0.05).
    pub maml_lrs: Vec<f64>,
    /// The candidates for the baselines' fixed step size, chosen per model on
    /// `validation_tasks` tasks drawn from the training distribution with `validation_seed`.
    pub baseline_lrs: Vec<f64>,
    pub validation_tasks: usize,
    pub validation_seed: u64,
}

/// A family of tasks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Domain {
    /// A goal position in the unit square (H = 100).
    Nav,
    /// The half-cheetah running forward or backward (H = 200).
    CheetahDirection,
    /// The half-cheetah holding a velocity in [0, 2) (H = 200).
    CheetahVelocity,
}

/// The thesis' horizon of the locomotion tasks.
pub const LOCOMOTION_HORIZON: usize = 200;

impl Domain {
    pub fn name(self) -> &'static str {
        match self {
            Domain::Nav => "nav",
            Domain::CheetahDirection => "cheetah-direction",
            Domain::CheetahVelocity => "cheetah-velocity",
        }
    }

    /// A task drawn from the family (the goal-aware oracle's, with `oracle`).
    fn sample(self, rng: &mut StdRng, oracle: bool) -> Result<Task, RlError> {
        let goal = match self {
            Domain::Nav => {
                let t = Nav::sample(rng);
                return Ok(Task::Nav(if oracle { t.oracle() } else { t }));
            }
            Domain::CheetahDirection => Locomotion::sample_direction(rng),
            Domain::CheetahVelocity => Locomotion::sample_velocity(rng, 2.0),
        };
        let seed = rng.random::<u32>() as u64;
        let t = Locomotion::new(envs::EnvKind::Cheetah, goal, LOCOMOTION_HORIZON, seed)?;
        Ok(Task::Locomotion(Box::new(if oracle { t.oracle() } else { t })))
    }
}

/// A task of any domain, as one env type for the algorithms.
#[derive(Clone)]
enum Task {
    Nav(Nav),
    Locomotion(Box<Locomotion>),
}

impl Env for Task {
    fn obs_dim(&self) -> usize {
        match self {
            Task::Nav(t) => t.obs_dim(),
            Task::Locomotion(t) => t.obs_dim(),
        }
    }

    fn act_dim(&self) -> usize {
        match self {
            Task::Nav(t) => t.act_dim(),
            Task::Locomotion(t) => t.act_dim(),
        }
    }

    fn horizon(&self) -> usize {
        match self {
            Task::Nav(t) => t.horizon(),
            Task::Locomotion(t) => t.horizon(),
        }
    }

    fn reset(&mut self) -> Result<Vec<f64>, RlError> {
        match self {
            Task::Nav(t) => t.reset(),
            Task::Locomotion(t) => t.reset(),
        }
    }

    fn step(&mut self, action: &[f64]) -> Result<(Vec<f64>, f64), RlError> {
        match self {
            Task::Nav(t) => t.step(action),
            Task::Locomotion(t) => t.step(action),
        }
    }

    fn fork(&self, i: usize) -> Self {
        match self {
            Task::Nav(t) => Task::Nav(t.fork(i)),
            Task::Locomotion(t) => Task::Locomotion(Box::new(t.fork(i))),
        }
    }
}

/// What is trained and compared.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// MAML: meta-trained for one policy-gradient step.
    Maml,
    /// One policy trained by TRPO on all tasks, then fine-tuned.
    Pretrained,
    /// A randomly initialized policy, fine-tuned.
    Random,
    /// Multi-task TRPO with the goal in the observation; not adapted.
    Oracle,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Maml => "maml",
            Method::Pretrained => "pretrained",
            Method::Random => "random",
            Method::Oracle => "oracle",
        }
    }

    pub fn label(self) -> &'static str {
        match self {
            Method::Maml => "MAML",
            Method::Pretrained => "pretrained + fine-tune",
            Method::Random => "random init + fine-tune",
            Method::Oracle => "oracle (sees the goal)",
        }
    }

    fn trains(self) -> bool {
        self != Method::Random
    }
}

/// An experiment folder with its config.
pub struct Study {
    pub config: Config,
    pub out: PathBuf,
}

/// One model's evaluation: a curve (mean return after 0, 1, … steps) per held-out task.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Curves {
    pub method: Method,
    pub seed: usize,
    /// The step sizes the curve was adapted with.
    pub lrs: Vec<f64>,
    pub curves: Vec<Vec<f64>>,
    pub ran_on: Machine,
}

/// Reads `config` and opens `out` for it: a folder made with another config is refused, so that
/// its models and results are never mixed with another experiment's.
pub fn open(config: &Path, out: &Path) -> Result<Study> {
    let (text, parsed) = read_config(config)?;
    if parsed.train_seeds == 0 || parsed.methods.is_empty() || parsed.eval.maml_lrs.is_empty() {
        bail!(
            "{}: train_seeds, methods and eval.maml_lrs must not be empty",
            config.display()
        );
    }
    let saved = out.join("config.toml");
    if saved.exists() {
        let before: Config =
            toml::from_str(&std::fs::read_to_string(&saved)?).with_context(|| format!("{}", saved.display()))?;
        if before != parsed {
            bail!(
                "{} was made with another config than {}; give another --out",
                out.display(),
                config.display()
            );
        }
    } else {
        std::fs::create_dir_all(out)?;
        std::fs::write(&saved, &text)?;
    }
    Ok(Study {
        config: parsed,
        out: out.to_path_buf(),
    })
}

fn read_config(path: &Path) -> Result<(String, Config)> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let parsed = toml::from_str(&text).with_context(|| format!("{}", path.display()))?;
    Ok((text, parsed))
}

/// A committed folder and its experiment file, read only: the folder must have run that file.
pub fn open_committed(config: &Path, out: &Path) -> Result<Study> {
    let parsed = read_config(config)?.1;
    if read_config(&out.join("config.toml"))?.1 != parsed {
        bail!("{} ran another config than {}", out.display(), config.display());
    }
    Ok(Study {
        config: parsed,
        out: out.to_path_buf(),
    })
}

/// The training-loop line of `train.jsonl`.
#[derive(Serialize, Deserialize)]
struct Line {
    iteration: usize,
    #[serde(flatten)]
    report: IterationReport,
    seconds: f64,
}

impl Study {
    fn policy(&self, oracle: bool) -> Result<GaussianMlp> {
        let p = &self.config.policy;
        let task = self.config.domain.sample(&mut StdRng::seed_from_u64(0), oracle)?;
        Ok(GaussianMlp::new(task.obs_dim(), &p.hidden, task.act_dim()).with_activation(p.activation))
    }

    /// The env name a policy checkpoint records.
    fn env(&self) -> &'static str {
        self.config.domain.name()
    }

    fn maml_config(&self) -> MamlConfig {
        let t = &self.config.train;
        MamlConfig {
            inner_lr: t.inner_lr,
            episodes: t.episodes,
            gamma: t.gamma,
            lambda: t.lambda,
            trpo: TrpoConfig {
                max_kl: t.max_kl,
                ..TrpoConfig::default()
            },
            ..MamlConfig::default()
        }
    }

    pub fn model_dir(&self, method: Method, seed: usize) -> PathBuf {
        self.out.join("models").join(format!("{}-s{seed}", method.name()))
    }

    /// The initial parameters of a training seed's models (the random baseline's too).
    fn init(&self, policy: &GaussianMlp, seed: usize) -> Vec<dynamics::Var<f64>> {
        policy.init(&mut StdRng::seed_from_u64(seed as u64), self.config.policy.log_std)
    }

    /// Trains `method` with training seed `seed`, resuming from its last checkpoint; each
    /// iteration draws its tasks and noise from (seed, iteration), so a resumed run is the run.
    pub fn train(&self, method: Method, seed: usize, bars: &dyn Bars) -> Result<()> {
        if !method.trains() {
            return Ok(());
        }
        let dir = self.model_dir(method, seed);
        std::fs::create_dir_all(&dir)?;
        let oracle = method == Method::Oracle;
        let policy = self.policy(oracle)?;
        let (last, best, curve) = (
            dir.join("policy.safetensors"),
            dir.join("best.safetensors"),
            dir.join("train.jsonl"),
        );
        let (mut params, done) = match last.exists() {
            true => {
                let saved = GaussianMlp::load(&last, self.env())?;
                if saved.policy != policy {
                    bail!("{}: another policy than the config's", last.display());
                }
                (saved.params, saved.iterations)
            }
            false => (self.init(&policy, seed), 0),
        };
        let lines: Vec<Line> = crate::curve::resume(&curve, done)?;
        let score = |l: &Line| l.report.post_return.unwrap_or(l.report.pre_return);
        let mut best_score = lines.iter().map(score).fold(f64::NEG_INFINITY, f64::max);
        let cfg = self.maml_config();
        let total = self.config.train.iterations;
        bars.start(total as u64, &format!("{} training seed {seed}", method.label()));
        bars.set_position(done as u64);
        for iteration in done..total {
            let started = Instant::now();
            let mut rng = StdRng::seed_from_u64(((seed as u64 + 1) << 32) | iteration as u64);
            let tasks = (0..self.config.train.meta_batch)
                .map(|_| self.config.domain.sample(&mut rng, oracle))
                .collect::<Result<Vec<_>, _>>()?;
            let (next, report) = match method {
                Method::Maml => meta_iteration(&tasks, &policy, &params, &cfg, &mut rng)?,
                _ => multitask_iteration(&tasks, &policy, &params, &cfg, &mut rng)?,
            };
            let line = Line {
                iteration,
                report,
                seconds: started.elapsed().as_secs_f64(),
            };
            // The returns were those of `params`, before this step: the best is kept as it was.
            if score(&line) > best_score {
                best_score = score(&line);
                save(&policy, &params, self.env(), iteration, &best)?;
            }
            crate::curve::append(&curve, &line)?;
            params = next;
            save(&policy, &params, self.env(), iteration + 1, &last)?;
            bars.set_message(&format!(
                "{} training seed {seed}: return {:.1}{}",
                method.label(),
                line.report.pre_return,
                line.report
                    .post_return
                    .map(|r| format!(" → {r:.1} after its step"))
                    .unwrap_or_default()
            ));
            bars.set_position(iteration as u64 + 1);
        }
        bars.finish();
        Ok(())
    }

    pub fn results_path(&self, method: Method, seed: usize) -> PathBuf {
        self.out.join("results").join(format!("{}-s{seed}.json", method.name()))
    }

    /// Evaluates a trained model (cached in `results/`): its step size (MAML's from the config,
    /// a baseline's chosen on validation tasks), then a curve per held-out task. Every model sees
    /// the same tasks with the same noise.
    pub fn evaluate(&self, method: Method, seed: usize) -> Result<Curves> {
        let path = self.results_path(method, seed);
        if path.exists() {
            return serde_json::from_str(&std::fs::read_to_string(&path)?)
                .with_context(|| format!("{}", path.display()));
        }
        let oracle = method == Method::Oracle;
        let policy = self.policy(oracle)?;
        let params = match method {
            Method::Random => self.init(&policy, seed),
            _ => {
                let best = self.model_dir(method, seed).join("best.safetensors");
                GaussianMlp::load(&best, self.env())
                    .with_context(|| format!("{} s{seed} is not trained yet", method.name()))?
                    .params
            }
        };
        let e = &self.config.eval;
        let steps = e.maml_lrs.len();
        let tasks = |n: usize, seed: u64| -> Result<Vec<Task>> {
            let mut rng = StdRng::seed_from_u64(seed);
            Ok((0..n)
                .map(|_| self.config.domain.sample(&mut rng, oracle))
                .collect::<Result<_, _>>()?)
        };
        let curves = |tasks: &[Task], lrs: &[f64], noise: u64| -> Result<Vec<Vec<f64>>> {
            tasks
                .iter()
                .enumerate()
                .map(|(i, t)| {
                    let mut rng = StdRng::seed_from_u64(noise + 1 + i as u64);
                    let (g, l) = (self.config.train.gamma, self.config.train.lambda);
                    Ok(adaptation_curve(t, &policy, &params, lrs, e.episodes, g, l, &mut rng)?)
                })
                .collect()
        };
        let lrs = match method {
            Method::Maml => e.maml_lrs.clone(),
            Method::Oracle => vec![0.0; steps],
            Method::Pretrained | Method::Random => {
                let validation = tasks(e.validation_tasks, e.validation_seed)?;
                let mut best = (f64::NEG_INFINITY, e.baseline_lrs[0]);
                for &lr in &e.baseline_lrs {
                    let c = curves(&validation, &vec![lr; steps], e.validation_seed)?;
                    let after: f64 = c.iter().map(|c| c[1..].iter().sum::<f64>()).sum();
                    if after > best.0 {
                        best = (after, lr);
                    }
                }
                vec![best.1; steps]
            }
        };
        let result = Curves {
            method,
            seed,
            curves: curves(&tasks(e.tasks, e.seed)?, &lrs, e.seed)?,
            lrs,
            ran_on: Machine::this(),
        };
        std::fs::create_dir_all(path.parent().expect("results/"))?;
        std::fs::write(&path, serde_json::to_string_pretty(&result)? + "\n")?;
        Ok(result)
    }

    /// Trains what is missing, then evaluates every (method, training seed).
    pub fn run(&self, bars: &dyn Bars) -> Result<Vec<Curves>> {
        let mut all = vec![];
        for seed in 0..self.config.train_seeds {
            for &m in &self.config.methods {
                self.train(m, seed, bars)?;
                all.push(self.evaluate(m, seed)?);
            }
        }
        Ok(all)
    }
}

fn save(policy: &GaussianMlp, params: &[dynamics::Var<f64>], env: &str, iterations: usize, path: &Path) -> Result<()> {
    // Written beside and renamed, so a kill never leaves half a checkpoint.
    let tmp = path.with_extension("tmp");
    policy.save(params, env, iterations, &tmp)?;
    std::fs::rename(&tmp, path)?;
    Ok(())
}

/// The results of a folder, in the config's order of seeds and methods; `None` for a model
/// not evaluated yet.
pub fn read_results(study: &Study) -> Result<Vec<(Method, Vec<Option<Curves>>)>> {
    study
        .config
        .methods
        .iter()
        .map(|&m| {
            let seeds = (0..study.config.train_seeds)
                .map(|s| {
                    let path = study.results_path(m, s);
                    match path.exists() {
                        false => Ok(None),
                        true => Ok(Some(
                            serde_json::from_str(&std::fs::read_to_string(&path)?)
                                .with_context(|| format!("{}", path.display()))?,
                        )),
                    }
                })
                .collect::<Result<Vec<_>>>()?;
            Ok((m, seeds))
        })
        .collect()
}
