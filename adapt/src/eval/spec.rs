//! What a comparison is: its methods, its rows (tasks), the spec of the whole table, and the
//! config each learned method's model trains with.

use crate::config::{Config, ConfigError, Document, Overrides, RuleKind, TrainTask};
use crate::train::TrainError;
use envs::suite::{self, Group};
use envs::{EnvError, Task, TaskError};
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
    /// Model-free: TRPO on the training distribution with the model-based methods' data.
    Mf,
    /// TRPO on the test task itself, with far more data ([`MF_ORACLE_STEPS`]).
    ///
    /// [`MF_ORACLE_STEPS`]: super::policy::MF_ORACLE_STEPS
    MfOracle,
}

impl Method {
    /// Whether its rollouts need a trained model (and so one per training seed).
    pub fn trains(self) -> bool {
        !matches!(self, Method::TrueModel | Method::Random)
    }

    /// Whether its model is a policy (trained by a [`PolicyTrainer`]), not a dynamics model.
    ///
    /// [`PolicyTrainer`]: super::policy::PolicyTrainer
    pub fn is_policy(self) -> bool {
        matches!(self, Method::Mf | Method::MfOracle)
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
    Mf => "mf",
    MfOracle => "mf-oracle",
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

pub(super) fn rule_of(method: Method) -> RuleKind {
    match method {
        Method::Mb
        | Method::MbDe
        | Method::MbOracle
        | Method::TrueModel
        | Method::Random
        | Method::Mf
        | Method::MfOracle => RuleKind::Mb,
        Method::Gbac => RuleKind::Gbac,
        Method::Rbac => RuleKind::Rbac,
    }
}

/// The config the model of `method` trains with on `task`: the document resolved for the task's
/// env and the method's rule (and, for the oracle, the task itself); none for a method that
/// trains nothing. `overrides` carries the training seed.
pub(super) fn model_config(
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

/// A task id as tables show it: "(a)" for a thesis task's letter, a user's task by its name.
pub fn label(id: &str) -> String {
    if id.chars().count() == 1 {
        format!("({id})")
    } else {
        id.to_string()
    }
}
