//! The thesis' comparison as one call: methods × test tasks × seeds. Models are trained (or reused
//! from the cache folder) with one preset per env, the MB oracle on each test task itself; every
//! rollout is seeded, so the same seed gives the same table. Returns are normalized per task as the
//! thesis does: MB oracle = 1, the worst method = 0.

mod cache;
mod legacy;
mod table;

pub use cache::{Outcome, RolloutKey};
pub use legacy::migrate;
pub use table::{ci95, error_markdown, label, markdown};

use crate::closed_loop::{median, run, Controller, LoopConfig};
use crate::config::{Config, ConfigError, Document, Overrides, RuleKind, TrainTask};
use crate::learner::Learner;
use crate::train::{train, TrainError};
use dynamics::infer::Precision;
use envs::suite::{self, Group};
use envs::{EnvError, Task, TaskError};
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// A method of the comparison.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    Mb,
    MbDe,
    Gbac,
    Rbac,
    /// MB trained on the test task itself.
    MbOracle,
    /// MPC with the true MuJoCo model.
    TrueModel,
}

names::named!(Method, "method", {
    Mb => "mb",
    MbDe => "mb-de",
    Gbac => "gbac",
    Rbac => "rbac",
    MbOracle => "mb-oracle",
    TrueModel => "true-model",
});

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Train(#[from] TrainError),
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Task(#[from] TaskError),
    #[error("eval: {0}")]
    Spec(String),
}

/// A row of the comparison: a thesis test task (id = its letter) or a user's task file (id = the
/// file's name without `.toml`; its MB oracle trains on the task written inline in its config).
#[derive(Clone, Debug)]
pub struct EvalTask {
    pub id: String,
    pub task: Task,
    /// The thesis' figure group; `None` for a user's task.
    pub group: Option<Group>,
    /// The task file a user's task was read from.
    pub file: Option<PathBuf>,
}

impl EvalTask {
    pub fn builtin(id: char) -> Result<Self, EvalError> {
        let (task, group) = Task::builtin(id)
            .zip(suite::test_task(id).map(|t| t.group))
            .ok_or_else(|| EvalError::Spec(format!("no test task ({id}); `limber tasks` lists them")))?;
        Ok(Self {
            id: id.to_string(),
            task,
            group: Some(group),
            file: None,
        })
    }

    pub fn from_file(path: &Path) -> Result<Self, EvalError> {
        let id = path.file_stem().unwrap_or_default().to_string_lossy().into_owned();
        if id.chars().count() <= 1 || id.contains(['/', '\\']) {
            return Err(EvalError::Spec(format!(
                "task file {}: its name (without .toml) names the row and must be longer than one letter",
                path.display()
            )));
        }
        Ok(Self {
            id,
            task: Task::load(path)?,
            group: None,
            file: Some(path.to_path_buf()),
        })
    }

    /// "(a)" for a thesis task, the file's name for a user's.
    pub fn label(&self) -> String {
        label(&self.id)
    }

    /// What the MB oracle trains on; a thesis task by its letter, so cached models keep matching.
    fn train_task(&self) -> TrainTask {
        match (self.group, self.id.chars().next()) {
            (Some(_), Some(letter)) => TrainTask::Builtin(letter),
            _ => TrainTask::Custom(Box::new(self.task.clone())),
        }
    }
}

/// One (task, method) cell of the table.
#[derive(Clone, Debug, Serialize)]
pub struct Cell {
    pub task: String,
    pub env: String,
    /// The thesis' figure group (`None`: a user's task).
    pub group: Option<Group>,
    pub method: Method,
    pub returns: Vec<f64>,
    pub mean: f64,
    /// Half-width of the 95% confidence interval of the mean (Student's t over the seeds).
    pub ci95: f64,
    /// Median over seeds of each rollout's median K-step error before and after adaptation.
    pub pre_error: Option<f64>,
    pub post_error: Option<f64>,
    /// (mean − worst method's mean) / (MB oracle's mean − worst), if the oracle ran.
    pub normalized: Option<f64>,
}

pub struct EvalSpec {
    /// The preset or file every model's config is resolved from, for its env and rule.
    pub document: Document,
    /// Set over the document for every model and rollout (seed, planner, ...).
    pub overrides: Overrides,
    pub tasks: Vec<EvalTask>,
    pub methods: Vec<Method>,
    pub seeds: usize,
    /// Where trained models are cached (`models/…`).
    pub dir: PathBuf,
}

fn rule_of(method: Method) -> RuleKind {
    match method {
        Method::Mb | Method::MbDe | Method::MbOracle | Method::TrueModel => RuleKind::Mb,
        Method::Gbac => RuleKind::Gbac,
        Method::Rbac => RuleKind::Rbac,
    }
}

/// The config the model of `method` trains with on `task`: the document resolved for the task's
/// env and the method's rule (and, for the oracle, the task itself); none for the true model.
fn model_config(
    doc: &Document,
    overrides: &Overrides,
    method: Method,
    task: &EvalTask,
) -> Result<Option<Config>, EvalError> {
    if method == Method::TrueModel {
        return Ok(None);
    }
    let overrides = Overrides {
        env: Some(task.task.env),
        rule: Some(rule_of(method)),
        task: (method == Method::MbOracle).then(|| task.train_task()),
        ..overrides.clone()
    };
    Ok(Some(doc.resolve(&overrides)?.for_this_cpu()))
}

/// What determines a rollout of `method` on `task` with the models of `doc` (none: only for the
/// true model): the model's training config, the rule it adapts with at test time, the loop.
fn rollout_key(
    doc: Option<(&Document, &Overrides)>,
    method: Method,
    task: &EvalTask,
    run: LoopConfig,
) -> Result<RolloutKey, EvalError> {
    let model = match doc {
        Some((doc, overrides)) => model_config(doc, overrides, method, task)?,
        None if method == Method::TrueModel => None,
        None => {
            return Err(EvalError::Spec(format!(
                "a rollout of {} needs a config",
                method.name()
            )))
        }
    };
    let rule = model.as_ref().map(|m| {
        let mut rule = m.test_rule(&m.rule);
        if method == Method::MbDe {
            rule.kind = RuleKind::De;
        }
        rule
    });
    let run = match method {
        // MPC on the true model has no window to adapt on, no model error to measure, and
        // simulates in f64 whatever the learned models' arithmetic.
        Method::TrueModel => LoopConfig {
            window: 0,
            error_horizon: 0,
            precision: Precision::F32,
            ..run
        },
        _ => run,
    };
    Ok(RolloutKey {
        method,
        schedule: task.task.schedule.clone(),
        mjcf: task.task.mjcf.clone(),
        model: model.map(|m| m.without_test_adaptation()),
        rule,
        run,
    })
}

/// A model the comparison trains: its run folder's name under `models/` and its config.
#[derive(Clone, Debug)]
pub struct ModelJob {
    pub name: String,
    pub config: Config,
}

impl ModelJob {
    /// Trains the model into `dir` (or loads it, when `dir` holds a finished run of the same
    /// config; a killed training resumes).
    pub fn run(&self, dir: &Path) -> Result<Learner, EvalError> {
        // The values a model was trained with, whatever else the stored file says; test-time
        // adaptation changes no model.
        let text = self.config.without_test_adaptation().to_toml();
        let stale = std::fs::read_to_string(dir.join("config.toml"))
            .ok()
            .and_then(|t| Config::from_toml(&t, "cached config").ok())
            .is_none_or(|stored| stored.without_test_adaptation().to_toml() != text);
        if stale {
            let _ = std::fs::remove_dir_all(dir);
        }
        Ok(train(&self.config, dir, true, &mut |_, _| {}, |_| {})?)
    }
}

/// One (task, method, seed) rollout of the comparison.
#[derive(Clone, Debug)]
pub struct RolloutJob {
    /// Index into the spec's tasks.
    pub task: usize,
    pub method: Method,
    pub seed: u64,
    /// Where its outcome is cached, relative to the eval folder (`rollouts/…`).
    pub file: PathBuf,
    /// What the outcome depends on, stored with it.
    key: RolloutKey,
    /// `key`'s hash, the outcome's cache key.
    hash: String,
    /// The model it runs (`None`: the true model).
    pub model: Option<String>,
}

/// The comparison taken apart: the models to train and the rollouts to run, each runnable on
/// its own (`limber eval` runs them here, `python -m limber.ray eval` as Ray tasks), and the
/// table assembled from the cached rollouts.
pub struct Plan<'a> {
    spec: &'a EvalSpec,
    /// The config of each task's env (its `per_env` settings merged in).
    configs: Vec<Config>,
    /// Every rollout of the table and its cached outcome, if there is one.
    rollouts: Vec<(RolloutJob, Option<Outcome>)>,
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
        if self.methods.is_empty() || self.seeds == 0 || tasks.is_empty() {
            return Err(EvalError::Spec("no tasks, no methods or no seeds".into()));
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
                for seed in 0..self.seeds as u64 {
                    let job = plan.rollout_job(t, method, seed)?;
                    // A finished rollout is kept, so a killed eval (or one run in parts) redoes
                    // nothing.
                    let cached = match read_cache {
                        true => cache::cached(&self.dir.join(&job.file), &job.hash)?,
                        false => None,
                    };
                    plan.rollouts.push((job, cached));
                }
            }
        }
        Ok(plan)
    }
}

impl Plan<'_> {
    fn loop_cfg(&self, t: usize, seed: u64) -> LoopConfig {
        LoopConfig::test(
            &self.configs[t],
            self.spec.tasks[t].task.steps(),
            self.configs[t].seed * 1000 + seed,
        )
    }

    /// The model a (task, method) cell runs: the oracle trains on the task itself, every other
    /// learned method shares one model per env and rule.
    fn model_job(&self, t: usize, method: Method) -> Result<Option<ModelJob>, EvalError> {
        let task = &self.spec.tasks[t];
        Ok(
            model_config(&self.spec.document, &self.spec.overrides, method, task)?.map(|config| {
                let name = match method {
                    Method::MbOracle => format!("oracle-{}", task.id),
                    _ => format!("{}-{}", task.task.env, config.rule.kind),
                };
                ModelJob { name, config }
            }),
        )
    }

    fn rollout_job(&self, t: usize, method: Method, seed: u64) -> Result<RolloutJob, EvalError> {
        let task = &self.spec.tasks[t];
        let loop_cfg = self.loop_cfg(t, seed);
        let file = Path::new("rollouts").join(format!("{}-{}-{}.json", task.id, method.name(), loop_cfg.seed));
        let key = rollout_key(
            Some((&self.spec.document, &self.spec.overrides)),
            method,
            task,
            loop_cfg,
        )?;
        Ok(RolloutJob {
            task: t,
            method,
            seed,
            file,
            hash: key.hash(),
            key,
            model: self.model_job(t, method)?.map(|m| m.name),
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
            if let Some(m) = self.model_job(job.task, job.method)? {
                if !models.iter().any(|n| n.name == m.name) {
                    models.push(m);
                }
            }
        }
        Ok(models)
    }

    /// The model `name` of this table (needed or not), if it has one.
    pub fn model(&self, name: &str) -> Result<Option<ModelJob>, EvalError> {
        for job in self.jobs() {
            if job.model.as_deref() == Some(name) {
                return self.model_job(job.task, job.method);
            }
        }
        Ok(None)
    }

    /// A model's run folder in the eval folder.
    pub fn model_dir(&self, name: &str) -> PathBuf {
        self.spec.dir.join("models").join(name)
    }

    /// Runs one rollout (with `learner`, the job's model, unless it is the true model's) and
    /// returns what its cache file holds, to be stored with [`Plan::store`].
    pub fn run_rollout(&self, job: &RolloutJob, learner: Option<&Learner>) -> Result<String, EvalError> {
        // The rollout runs from its key: what determines it is what it is cached under.
        let key = &job.key;
        let mut env = self.spec.tasks[job.task].task.env()?;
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
        let o = Outcome {
            total_return: r.total_return,
            pre: r.pre_error_median(),
            post: r.post_error_median(),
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
        Ok(format!(
            "{} {} seed {}: return {:.1}",
            self.spec.tasks[job.task].label(),
            job.method.name(),
            job.key.run.seed,
            o.total_return
        ))
    }

    /// The table, from the eval folder's cached rollouts (an error names the first one missing).
    pub fn cells(&self) -> Result<Vec<Cell>, EvalError> {
        let dir = &self.spec.dir;
        let outcomes: Vec<Outcome> = self
            .rollouts
            .iter()
            .map(|(job, cached)| match cached {
                Some(o) => Ok(o.clone()),
                None => cache::cached(&dir.join(&job.file), &job.hash)?
                    .ok_or_else(|| EvalError::Spec(format!("{} has not run yet", dir.join(&job.file).display()))),
            })
            .collect::<Result<_, _>>()?;
        let mut cells: Vec<Cell> = vec![];
        for (t, task) in self.spec.tasks.iter().enumerate() {
            for &method in &self.spec.methods {
                let os: Vec<&Outcome> = self
                    .rollouts
                    .iter()
                    .zip(&outcomes)
                    .filter(|((j, _), _)| j.task == t && j.method == method)
                    .map(|(_, o)| o)
                    .collect();
                let rs: Vec<f64> = os.iter().map(|o| o.total_return).collect();
                cells.push(Cell {
                    task: task.id.clone(),
                    env: task.task.env.to_string(),
                    group: task.group,
                    method,
                    mean: rs.iter().sum::<f64>() / rs.len() as f64,
                    ci95: ci95(&rs),
                    returns: rs,
                    normalized: None,
                    pre_error: median(os.iter().filter_map(|o| o.pre)),
                    post_error: median(os.iter().filter_map(|o| o.post)),
                });
            }
            let row = &mut cells[t * self.spec.methods.len()..];
            let worst = row.iter().map(|c| c.mean).fold(f64::INFINITY, f64::min);
            if let Some(oracle) = row.iter().find(|c| c.method == Method::MbOracle).map(|c| c.mean) {
                for c in row.iter_mut() {
                    c.normalized = Some(if oracle > worst {
                        (c.mean - worst) / (oracle - worst)
                    } else {
                        1.0
                    });
                }
            }
        }
        Ok(cells)
    }
}

/// Runs the comparison here; `progress(message)` is called as models are trained and rollouts
/// finish. Models train in order (training itself is parallel inside), and only those that a
/// missing rollout needs: a table whose rollouts are all cached is rebuilt without any.
pub fn evaluate(spec: &EvalSpec, progress: &(dyn Fn(&str) + Sync)) -> Result<Vec<Cell>, EvalError> {
    let plan = spec.plan()?;
    // Learned models plan in the config's arithmetic; MPC on the true model simulates in f64.
    for job in plan.missing().iter().filter(|j| j.model.is_some()) {
        plan.configs[job.task].check_hardware(spec.document.source())?;
    }
    let mut models: Vec<(String, Learner)> = vec![];
    for job in plan.models()? {
        progress(&format!("model {}", job.name));
        let learner = job.run(&plan.model_dir(&job.name))?;
        models.push((job.name, learner));
    }
    let learner = |job: &RolloutJob| {
        job.model.as_ref().map(|name| {
            models
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, l)| l)
                .expect("trained above")
        })
    };
    plan.missing().par_iter().try_for_each(|job| -> Result<(), EvalError> {
        let text = plan.run_rollout(job, learner(job))?;
        progress(&plan.store(job, &text)?);
        Ok(())
    })?;
    plan.cells()
}
