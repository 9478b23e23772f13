//! The thesis' comparison as one call: methods × test tasks × training seeds × env seeds.
//! Models are trained (or reused from the cache folder) with one preset per env, the MB oracle on
//! each test task itself, one model per training seed; every rollout is seeded, so the same seeds
//! give the same table. Each cell reports the mean over training runs with a two-level bootstrap
//! interval, the score normalized between random actions (0) and MPC on the true model (1), and
//! the thesis' normalization (MB oracle = 1, the worst method = 0); [`aggregate`] summarizes
//! across tasks.

mod cache;
mod cells;
mod legacy;
mod plan;
mod table;

pub use cache::{Outcome, RolloutKey};
pub use cells::{aggregate, Aggregate, Cell, Probability};
pub use legacy::migrate;
pub use plan::{ModelJob, Plan, RolloutJob};
pub use table::{ci95, error_markdown, label, markdown, score_markdown};

use crate::closed_loop::LoopConfig;
use crate::config::{Config, ConfigError, Document, Overrides, RuleKind, TrainTask};
use crate::learner::Learner;
use crate::train::TrainError;
use dynamics::infer::Precision;
use envs::suite::{self, Group};
use envs::{EnvError, Task, TaskError};
use mpc::PlannerKind;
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
    /// MPC with the true MuJoCo model: the normalized score's 1.
    TrueModel,
    /// Uniformly random actions: the normalized score's 0.
    Random,
}

impl Method {
    /// Whether its rollouts need a trained model (and so one per training seed).
    pub fn trains(self) -> bool {
        !matches!(self, Method::TrueModel | Method::Random)
    }
}

names::named!(Method, "method", {
    Mb => "mb",
    MbDe => "mb-de",
    Gbac => "gbac",
    Rbac => "rbac",
    MbOracle => "mb-oracle",
    TrueModel => "true-model",
    Random => "random",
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

pub struct EvalSpec {
    /// The preset or file every model's config is resolved from, for its env and rule.
    pub document: Document,
    /// Set over the document for every model and rollout (seed, planner, ...).
    pub overrides: Overrides,
    pub tasks: Vec<EvalTask>,
    pub methods: Vec<Method>,
    /// Env seeds per model: `0..seeds`, offset by the config's seed as [`Seeds::eval_rollout`]
    /// says, the same for every training seed.
    ///
    /// [`Seeds::eval_rollout`]: crate::seeds::Seeds::eval_rollout
    pub seeds: usize,
    /// Models per (env, rule), trained with the config's seed, seed + 1, ….
    pub train_seeds: usize,
    /// Train nothing: run the rollouts whose models `models/` holds finished (a study run in
    /// parts while its models train elsewhere), and name the models the rest wait for.
    pub trained_only: bool,
    /// Where trained models are cached (`models/…`).
    pub dir: PathBuf,
}

fn rule_of(method: Method) -> RuleKind {
    match method {
        Method::Mb | Method::MbDe | Method::MbOracle | Method::TrueModel | Method::Random => RuleKind::Mb,
        Method::Gbac => RuleKind::Gbac,
        Method::Rbac => RuleKind::Rbac,
    }
}

/// The config the model of `method` trains with on `task`: the document resolved for the task's
/// env and the method's rule (and, for the oracle, the task itself); none for a method that
/// trains nothing. `overrides` carries the training seed.
fn model_config(
    doc: &Document,
    overrides: &Overrides,
    method: Method,
    task: &EvalTask,
) -> Result<Option<Config>, EvalError> {
    if !method.trains() {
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

/// What determines a rollout of `method` on `task` with the models of `doc` (none: only for a
/// method that trains nothing): the model's training config, the rule it adapts with at test
/// time, the loop.
fn rollout_key(
    doc: Option<(&Document, &Overrides)>,
    method: Method,
    task: &EvalTask,
    run: LoopConfig,
) -> Result<RolloutKey, EvalError> {
    let model = match doc {
        Some((doc, overrides)) => model_config(doc, overrides, method, task)?,
        None if !method.trains() => None,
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
        // Random actions depend on the task, the length and the seed alone.
        Method::Random => LoopConfig {
            candidates: 0,
            horizon: 0,
            window: 0,
            error_horizon: 0,
            precision: Precision::F32,
            planner: PlannerKind::ALL[0],
            refine: false,
            filter: None,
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

/// Runs the comparison here; `progress(message)` is called as models are trained and rollouts
/// finish. Models train in order (training itself is parallel inside), and only those that a
/// missing rollout needs: a table whose rollouts are all cached is rebuilt without any.
pub fn evaluate(spec: &EvalSpec, progress: &(dyn Fn(&str) + Sync)) -> Result<Vec<Cell>, EvalError> {
    let plan = spec.plan()?;
    // Learned models plan in the config's arithmetic; MPC on the true model simulates in f64.
    for job in plan.missing().iter().filter(|j| j.model.is_some()) {
        plan.config(job.task).check_hardware(spec.document.source())?;
    }
    let mut models: Vec<(String, Learner)> = vec![];
    let mut waiting: Vec<String> = vec![];
    for job in plan.models()? {
        let dir = plan.model_dir(&job.name);
        if spec.trained_only && !job.trained(&dir) {
            waiting.push(job.name);
            continue;
        }
        progress(&format!("model {}", job.name));
        let learner = job.run(&dir)?;
        models.push((job.name, learner));
    }
    let learner = |name: &String| models.iter().find(|(n, _)| n == name).map(|(_, l)| l);
    let runnable: Vec<&RolloutJob> = plan
        .missing()
        .into_iter()
        .filter(|j| j.model.as_ref().is_none_or(|m| learner(m).is_some()))
        .collect();
    let left = plan.missing().len() - runnable.len();
    runnable.par_iter().try_for_each(|job| -> Result<(), EvalError> {
        let text = plan.run_rollout(job, job.model.as_ref().and_then(learner))?;
        progress(&plan.store(job, &text)?);
        Ok(())
    })?;
    if !waiting.is_empty() {
        return Err(EvalError::Spec(format!(
            "{left} rollouts wait for models not trained yet in {}: {} (the other rollouts ran; train them with `limber train --out` or without --trained-only)",
            spec.dir.join("models").display(),
            waiting.join(", ")
        )));
    }
    plan.cells()
}
