//! The comparison taken apart into jobs: the models to train (one per env, rule and training
//! seed, and an oracle per task) and the rollouts to run, each with its cache file and key.

use super::cache::{self, rollout_key, Outcome, RolloutKey};
use super::policy::{policy_spec, Policy, PolicySpec};
use super::spec::{model_config, EvalError, EvalSpec, Method};
use crate::closed_loop::{random_path, run, Controller, LoopConfig};
use crate::config::{Config, ConfigError, Overrides};
use crate::learner::Learner;
use crate::machine::Machine;
use crate::seeds::Seeds;
use crate::train::{iterations_done, train};
use std::path::{Path, PathBuf};

/// A model the comparison trains: its run folder's name under `models/` and its config.
#[derive(Clone, Debug)]
pub struct ModelJob {
    pub name: String,
    pub config: Config,
    /// A model-free method's policy (trained by a [`PolicyTrainer`]) instead of a dynamics model.
    pub policy: Option<PolicySpec>,
}

impl ModelJob {
    /// Trains the model into `dir` (or loads it, when `dir` holds a finished run of the same
    /// config; a killed training resumes).
    pub fn run(&self, dir: &Path) -> Result<Learner, EvalError> {
        if self.policy.is_some() {
            return Err(EvalError::Spec(format!(
                "model {} is a policy: `limber eval` trains it (not `python -m limber.ray eval` yet)",
                self.name
            )));
        }
        if !self.same_config(dir) {
            let _ = std::fs::remove_dir_all(dir);
        }
        Ok(train(&self.config, dir, true, &mut |_, _| {}, |_| {})?)
    }

    /// Whether `dir` holds this model, finished (e.g. trained apart with `limber train --out`).
    pub fn trained(&self, dir: &Path) -> bool {
        self.policy.is_none()
            && self.same_config(dir)
            && iterations_done(dir).is_some_and(|n| n >= self.config.train.iterations)
    }

    /// Whether the run in `dir` trains with this model's config: the values a model was trained
    /// with, whatever else the stored file says (test-time adaptation changes no model).
    fn same_config(&self, dir: &Path) -> bool {
        let text = self.config.without_test_adaptation().to_toml();
        std::fs::read_to_string(dir.join("config.toml"))
            .ok()
            .and_then(|t| Config::from_toml(&t, "cached config").ok())
            .is_some_and(|stored| stored.without_test_adaptation().to_toml() == text)
    }
}

/// One (task, method, training seed, env seed) rollout of the comparison.
#[derive(Clone, Debug)]
pub struct RolloutJob {
    /// Index into the spec's tasks.
    pub task: usize,
    pub method: Method,
    /// The seed its model trained with (`None`: a method that trains nothing).
    pub train_seed: Option<u64>,
    /// The env seed, `0..seeds`.
    pub seed: u64,
    /// Where its outcome is cached, relative to the eval folder (`rollouts/…`).
    pub file: PathBuf,
    /// What the outcome depends on, stored with it.
    key: RolloutKey,
    /// `key`'s hash, the outcome's cache key.
    hash: String,
    /// The model it runs (`None`: a method that trains nothing).
    pub model: Option<String>,
}

/// A rollout's cache file in the eval folder: `rollouts/TASK-METHOD[-tTRAIN]-SEED.json`, with the
/// model's training seed for a learned method and the loop's seed.
pub fn rollout_file(task: &str, method: Method, train_seed: Option<u64>, loop_seed: u64) -> PathBuf {
    let train = train_seed.map(|s| format!("-t{s}")).unwrap_or_default();
    Path::new("rollouts").join(format!("{task}-{}{train}-{loop_seed}.json", method.name()))
}

/// The comparison taken apart: the models to train and the rollouts to run, each runnable on
/// its own (`limber eval` runs them here, `python -m limber.ray eval` as Ray tasks), and the
/// table assembled from the cached rollouts.
pub struct Plan<'a> {
    pub(super) spec: &'a EvalSpec,
    /// The config of each task's env (its `per_env` settings merged in).
    configs: Vec<Config>,
    /// Every rollout of the table and its cached outcome, if there is one.
    pub(super) rollouts: Vec<(RolloutJob, Option<Outcome>)>,
}

impl EvalSpec {
    /// The plan of the comparison, with what the eval folder already holds.
    pub fn plan(&self) -> Result<Plan<'_>, EvalError> {
        self.plan_reading(true)
    }

    /// The plan without reading the folder (every rollout counted missing): enough to run or
    /// store one job, which would otherwise read every cached rollout each time.
    pub fn jobs_plan(&self) -> Result<Plan<'_>, EvalError> {
        self.plan_reading(false)
    }

    fn plan_reading(&self, read_cache: bool) -> Result<Plan<'_>, EvalError> {
        let tasks = &self.tasks;
        if self.methods.is_empty() || self.seeds == 0 || self.train_seeds == 0 || tasks.is_empty() {
            return Err(EvalError::Spec(
                "no tasks, no methods, no seeds or no training seeds".into(),
            ));
        }
        for (i, t) in tasks.iter().enumerate() {
            if tasks[..i].iter().any(|u| u.id == t.id) {
                return Err(EvalError::Spec(format!("task {} is listed twice", t.label())));
            }
        }
        let configs: Vec<Config> = tasks
            .iter()
            .map(|t| {
                let overrides = Overrides {
                    env: Some(t.task.env),
                    ..self.overrides.clone()
                };
                Ok::<_, ConfigError>(self.document.resolve(&overrides)?.for_this_cpu())
            })
            .collect::<Result<_, _>>()?;
        let mut plan = Plan {
            spec: self,
            configs,
            rollouts: vec![],
        };
        for t in 0..tasks.len() {
            for &method in &self.methods {
                for train_seed in plan.train_seeds(t, method) {
                    for seed in 0..self.seeds as u64 {
                        let job = plan.rollout_job(t, method, train_seed, seed)?;
                        // A finished rollout is kept, so a killed eval (or one run in parts)
                        // redoes nothing.
                        let cached = match read_cache {
                            true => cache::cached(&self.dir.join(&job.file), &job.hash)?,
                            false => None,
                        };
                        plan.rollouts.push((job, cached));
                    }
                }
            }
        }
        Ok(plan)
    }
}

impl Plan<'_> {
    /// The resolved config of task `t`'s env.
    pub fn config(&self, t: usize) -> &Config {
        &self.configs[t]
    }

    /// The training seeds of `method`'s models on task `t`: the config's seed and the next ones
    /// (one `None` for a method that trains nothing).
    fn train_seeds(&self, t: usize, method: Method) -> Vec<Option<u64>> {
        match method.trains() {
            true => (0..self.spec.train_seeds as u64)
                .map(|i| Some(self.configs[t].seed + i))
                .collect(),
            false => vec![None],
        }
    }

    /// The overrides a model of training seed `train_seed` resolves with.
    fn overrides(&self, train_seed: Option<u64>) -> Overrides {
        Overrides {
            seed: train_seed.or(self.spec.overrides.seed),
            ..self.spec.overrides.clone()
        }
    }

    /// The model a (task, method, training seed) runs: the oracle trains on the task itself,
    /// every other learned method shares one model per env, rule and training seed.
    fn model_job(&self, t: usize, method: Method, train_seed: Option<u64>) -> Result<Option<ModelJob>, EvalError> {
        let task = &self.spec.tasks[t];
        let config = model_config(&self.spec.document, &self.overrides(train_seed), method, task)?;
        let Some(config) = config else { return Ok(None) };
        let name = match method {
            Method::MbOracle => format!("oracle-{}-s{}", task.id, config.seed),
            Method::Mf => format!("mf-{}-s{}", task.task.env, config.seed),
            Method::MfOracle => format!("mf-oracle-{}-s{}", task.id, config.seed),
            _ => format!("{}-{}-s{}", task.task.env, config.rule.kind, config.seed),
        };
        let policy = match method.is_policy() {
            true => Some(policy_spec(method, task, &config)?),
            false => None,
        };
        Ok(Some(ModelJob { name, config, policy }))
    }

    fn rollout_job(
        &self,
        t: usize,
        method: Method,
        train_seed: Option<u64>,
        seed: u64,
    ) -> Result<RolloutJob, EvalError> {
        let task = &self.spec.tasks[t];
        let config = &self.configs[t];
        let loop_cfg = LoopConfig::test(config, task.task.steps(), Seeds(config.seed).eval_rollout(seed));
        let file = rollout_file(&task.id, method, train_seed, loop_cfg.seed);
        let key = rollout_key(
            Some((&self.spec.document, &self.overrides(train_seed))),
            method,
            task,
            loop_cfg,
        )?;
        Ok(RolloutJob {
            task: t,
            method,
            train_seed,
            seed,
            file,
            hash: key.hash(),
            key,
            model: self.model_job(t, method, train_seed)?.map(|m| m.name),
        })
    }

    /// Every rollout of the table.
    pub fn jobs(&self) -> impl Iterator<Item = &RolloutJob> {
        self.rollouts.iter().map(|(j, _)| j)
    }

    /// The rollouts whose outcome is not cached yet.
    pub fn missing(&self) -> Vec<&RolloutJob> {
        self.rollouts
            .iter()
            .filter(|(_, o)| o.is_none())
            .map(|(j, _)| j)
            .collect()
    }

    /// The models that the missing rollouts need, each once, in table order.
    pub fn models(&self) -> Result<Vec<ModelJob>, EvalError> {
        let mut models: Vec<ModelJob> = vec![];
        for job in self.missing() {
            if let Some(m) = self.model_job(job.task, job.method, job.train_seed)? {
                if !models.iter().any(|n| n.name == m.name) {
                    models.push(m);
                }
            }
        }
        Ok(models)
    }

    /// Every model of the table (needed or not), each once, in table order.
    pub fn model_names(&self) -> Vec<&str> {
        let mut names: Vec<&str> = vec![];
        for name in self.jobs().filter_map(|j| j.model.as_deref()) {
            if !names.contains(&name) {
                names.push(name);
            }
        }
        names
    }

    /// The model `name` of this table (needed or not), if it has one.
    pub fn model(&self, name: &str) -> Result<Option<ModelJob>, EvalError> {
        for job in self.jobs() {
            if job.model.as_deref() == Some(name) {
                return self.model_job(job.task, job.method, job.train_seed);
            }
        }
        Ok(None)
    }

    /// A model's run folder in the eval folder.
    pub fn model_dir(&self, name: &str) -> PathBuf {
        self.spec.dir.join("models").join(name)
    }

    /// Runs one rollout of a model-free method with its `policy` (mean actions, no planning) and
    /// returns what its cache file holds, to be stored with [`Plan::store`].
    pub fn run_policy_rollout(&self, job: &RolloutJob, policy: &Policy) -> Result<String, EvalError> {
        let key = &job.key;
        let mut env = self.spec.tasks[job.task].task.env()?;
        let mut obs = env.reset(key.run.seed)?;
        let mut total_return = 0.0;
        for _ in 0..key.run.steps {
            let step = env.step(&policy(&obs))?;
            total_return += step.reward;
            obs = step.obs;
        }
        let o = Outcome {
            total_return,
            pre: None,
            post: None,
            ran_on: Some(Machine::this()),
        };
        Ok(cache::file_text(key, &o))
    }

    /// Runs one rollout (with `learner`, the job's model, if it has one) and returns what its
    /// cache file holds, to be stored with [`Plan::store`].
    pub fn run_rollout(&self, job: &RolloutJob, learner: Option<&Learner>) -> Result<String, EvalError> {
        // The rollout runs from its key: what determines it is what it is cached under.
        let key = &job.key;
        if job.method.is_policy() {
            return Err(EvalError::Spec(format!(
                "a rollout of {} runs its policy (Plan::run_policy_rollout)",
                job.method.name()
            )));
        }
        let mut env = self.spec.tasks[job.task].task.env()?;
        let o = if job.method == Method::Random {
            let (_, total_return) = random_path(&mut env, key.run.steps, key.run.seed)?;
            Outcome {
                total_return,
                pre: None,
                post: None,
                ran_on: Some(Machine::this()),
            }
        } else {
            let controller = match (&key.rule, learner) {
                (None, _) => Controller::TrueModel,
                (Some(rule), Some(learner)) => Controller::Learned {
                    members: std::slice::from_ref(learner),
                    rule,
                },
                (Some(_), None) => {
                    return Err(EvalError::Spec(format!(
                        "rollout of {} needs its model",
                        job.method.name()
                    )));
                }
            };
            let r = run(controller, &mut env, &key.run, |_, _| {})?;
            Outcome {
                total_return: r.total_return,
                pre: r.pre_error_median(),
                post: r.post_error_median(),
                ran_on: Some(Machine::this()),
            }
        };
        Ok(cache::file_text(key, &o))
    }

    /// Stores a rollout's outcome (the text [`Plan::run_rollout`] returned) in the eval folder,
    /// atomically; a text that is not this job's is refused.
    pub fn store(&self, job: &RolloutJob, text: &str) -> Result<String, EvalError> {
        let path = self.spec.dir.join(&job.file);
        let o = cache::parse(&path, text, &job.hash)?
            .ok_or_else(|| EvalError::Spec(format!("{}: an outcome of another rollout", path.display())))?;
        let io = |e: std::io::Error| EvalError::Spec(format!("write {}: {e}", path.display()));
        std::fs::create_dir_all(path.parent().expect("a file in a folder")).map_err(io)?;
        let tmp = path.with_extension("tmp");
        std::fs::write(&tmp, text).map_err(io)?;
        std::fs::rename(&tmp, &path).map_err(io)?;
        let train = job
            .train_seed
            .map(|s| format!(" (training seed {s})"))
            .unwrap_or_default();
        Ok(format!(
            "{} {}{train} seed {}: return {:.1}",
            self.spec.tasks[job.task].label(),
            job.method.name(),
            job.key.run.seed,
            o.total_return
        ))
    }

    /// The outcomes of the rollouts the eval folder holds, skipping those not run yet.
    pub(super) fn cached_outcomes(&self) -> Result<Vec<Outcome>, EvalError> {
        let dir = &self.spec.dir;
        let mut outcomes = vec![];
        for (job, cached) in &self.rollouts {
            match cached {
                Some(o) => outcomes.push(o.clone()),
                None => outcomes.extend(cache::cached(&dir.join(&job.file), &job.hash)?),
            }
        }
        Ok(outcomes)
    }

    /// Every rollout's outcome, from the eval folder (an error names the first one missing).
    pub(super) fn outcomes(&self) -> Result<Vec<Outcome>, EvalError> {
        let dir = &self.spec.dir;
        self.rollouts
            .iter()
            .map(|(job, cached)| match cached {
                Some(o) => Ok(o.clone()),
                None => cache::cached(&dir.join(&job.file), &job.hash)?
                    .ok_or_else(|| EvalError::Spec(format!("{} has not run yet", dir.join(&job.file).display()))),
            })
            .collect()
    }
}
