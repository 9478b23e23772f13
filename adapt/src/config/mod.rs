//! Run configuration: the resolved [`Config`] every run takes, its validation, and (in
//! [`resolve`]) the one pipeline that makes it from a TOML preset (`adapt/presets/`) or a user's
//! file: per-env settings in `[per_env.NAME]` tables and per-rule ones in `[per_rule.RULE]`
//! override the top-level keys for that env or rule, then typed overrides. An unknown key is an
//! error naming it and where it is.

mod keys;
mod resolve;

pub use keys::reference;
pub use resolve::{annotated, Document, Origins, Overrides, PAPER, QUICK, STANDARD};

use dynamics::infer::Precision;
use dynamics::meta::Order;
use envs::EnvKind;
use mpc::PlannerKind;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub env: EnvKind,
    pub seed: u64,
    pub model: ModelConfig,
    pub rule: RuleConfig,
    pub train: TrainConfig,
    pub mpc: MpcConfig,
    pub eval: EvalConfig,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// MLP hidden widths (MB, MB+DE, GBAC).
    pub hidden: Vec<usize>,
    /// LSTM layer widths (RBAC; all equal).
    #[serde(default = "default_lstm")]
    pub lstm: Vec<usize>,
    /// Observation names the model does not take as inputs (it still predicts their change),
    /// e.g. `["com:torso:x"]`: absolute positions that a good policy drives far outside the
    /// range of the training data.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub blind: Vec<String>,
}

fn default_lstm() -> Vec<usize> {
    vec![256, 256]
}

/// How the model adapts online.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RuleKind {
    /// MB: no adaptation.
    Mb,
    /// MB+DE: gradient steps at test time on a model trained without meta-learning.
    De,
    /// GBAC: meta-trained for one-step (or few-step) adaptation.
    Gbac,
    /// RBAC: an LSTM whose hidden state runs over the episode.
    Rbac,
}

names::named!(RuleKind, "rule", {
    Mb => "mb",
    De => "de",
    Gbac => "gbac",
    Rbac => "rbac",
});

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RuleConfig {
    pub kind: RuleKind,
    pub steps: usize,
    pub alpha: f32,
    pub order: Order,
    /// GBAC: learn a step size per parameter entry (the thesis' ψ, Meta-SGD style), starting at α.
    #[serde(default)]
    pub learn_step_sizes: bool,
    /// GBAC: the weight of θ's own one-step loss on each window's past transitions beside the
    /// post-update loss, so that the prior every adaptation starts from is itself accurate (0: the
    /// thesis' objective).
    #[serde(default, skip_serializing_if = "is_default")]
    pub prior_weight: f32,
    /// GBAC: the model reads a learned context vector of this many entries beside (s, a), and the
    /// inner step (size α) changes only that vector (CAVIA, Zintgraf et al. 2019) instead of every
    /// weight; 0: every weight (the thesis).
    #[serde(default, skip_serializing_if = "is_default")]
    pub context: usize,
    /// GBAC and RBAC: score the (adapted) model on predictions rolled this many steps through
    /// each window's future with the recorded actions (a multi-step loss: errors compound as they
    /// do in a plan), averaged over the steps; 0 or 1: one-step predictions (the thesis).
    #[serde(default, skip_serializing_if = "is_default")]
    pub loss_steps: usize,
}

/// Whether a field holds its default (0 for numbers): such fields are left out of written
/// configs and checkpoints, so that files from before the field existed read the same.
pub(crate) fn is_default<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}

/// The task an MB oracle trains on: a test task's letter (`task = "a"`), or a task of the user's
/// written inline as in a task file (`[train.task]` with env, schedule and optional MJCF path).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum TrainTask {
    Builtin(char),
    Custom(Box<envs::Task>),
}

impl TrainTask {
    /// The task with its schedule, built-in or not.
    pub fn task(&self) -> Option<envs::Task> {
        match self {
            TrainTask::Builtin(id) => envs::Task::builtin(*id),
            TrainTask::Custom(t) => Some((**t).clone()),
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub iterations: usize,
    pub random_rollouts: usize,
    pub rollouts: usize,
    pub steps: usize,
    pub epochs: usize,
    pub meta_batch: usize,
    pub m: usize,
    pub k: usize,
    pub lr: f32,
    pub batch: usize,
    /// Every n-th rollout is a validation path, never trained on (0: none). Its losses and
    /// K-step errors are the learning curve's; with `patience`, it stops fitting early.
    #[serde(default)]
    pub validation_every: usize,
    /// Stop a round of fitting after this many epochs without a better validation loss and keep
    /// the best epoch's parameters (0: always run `epochs`).
    #[serde(default)]
    pub patience: usize,
    /// Draw the newest path this many times as often as the oldest when fitting, geometrically
    /// in between: recent iterations' on-policy data weigh more (0 or 1: uniform, the thesis).
    #[serde(default, skip_serializing_if = "is_default")]
    pub recent_weight: f64,
    /// Train on this task instead of the env's training distribution (the MB oracle).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<TrainTask>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcConfig {
    pub candidates: usize,
    pub horizon: usize,
    /// Arithmetic of the planning model: "f32" (default), "bf16" (AMX tiles) or "auto" (bf16
    /// where the CPU has AMX, else f32; decided when a run starts, and the run records which).
    #[serde(default)]
    pub precision: PrecisionSetting,
    /// The sampling planner: "rs" (random shooting, the thesis'), "cem", "icem" or "mppi", all
    /// at a budget of `candidates` sequences per plan.
    #[serde(default)]
    pub planner: PlannerKind,
    /// Refine each plan with the Clarabel QP (kept only where the model's return improves).
    #[serde(default)]
    pub refine: bool,
    /// Jerk-limited commands (rsruckig), in action units per second (s², s³); off when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub filter: Option<FilterConfig>,
}

/// `mpc.precision` as a config says it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PrecisionSetting {
    #[default]
    F32,
    Bf16,
    /// bf16 on AMX tiles where the CPU has them, else f32.
    Auto,
}

impl PrecisionSetting {
    /// The arithmetic a run on this CPU plans in.
    pub fn on_this_cpu(self) -> Precision {
        match self {
            Self::F32 => Precision::F32,
            Self::Bf16 => Precision::Bf16,
            Self::Auto if dynamics::kernels::amx::available() => Precision::Bf16,
            Self::Auto => Precision::F32,
        }
    }
}

impl From<Precision> for PrecisionSetting {
    fn from(p: Precision) -> Self {
        match p {
            Precision::F32 => Self::F32,
            Precision::Bf16 => Self::Bf16,
        }
    }
}

/// `[mpc.filter]`: the same limits for every actuator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FilterConfig {
    pub velocity: f64,
    pub acceleration: f64,
    pub jerk: f64,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalConfig {
    pub steps: usize,
    pub error_horizon: usize,
    /// The planner budget of test rollouts (the thesis tests with more than it trains with);
    /// `mpc.candidates` and `mpc.horizon` when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub candidates: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon: Option<usize>,
    /// GBAC's test-time adaptation: the inner step size and the number of inner steps, instead of
    /// the training rule's `rule.alpha` and `rule.steps` (learned step sizes ignore `alpha`).
    /// MB+DE keeps `rule.alpha` and `rule.steps`, the steps it is defined with.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha: Option<f32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inner_steps: Option<usize>,
}

impl Config {
    /// The config without GBAC's test-time adaptation (`eval.alpha`, `eval.inner_steps`): what
    /// training and the rollouts of other rules depend on.
    pub fn without_test_adaptation(&self) -> Config {
        let mut c = self.clone();
        c.eval.alpha = None;
        c.eval.inner_steps = None;
        c
    }

    /// The config without what GBAC alone uses — its test-time step and its training's
    /// `rule.prior_weight`, `rule.context` and `rule.loss_steps`: what the rollouts of every other rule depend on.
    pub fn without_gbac_settings(&self) -> Config {
        let mut c = self.without_test_adaptation();
        c.rule.prior_weight = 0.0;
        c.rule.context = 0;
        c.rule.loss_steps = 0;
        c
    }

    /// `rule` as test rollouts adapt with it: GBAC with `eval.alpha` and `eval.inner_steps`
    /// where set.
    pub fn test_rule(&self, rule: &RuleConfig) -> RuleConfig {
        if rule.kind != RuleKind::Gbac {
            return rule.clone();
        }
        RuleConfig {
            alpha: self.eval.alpha.unwrap_or(rule.alpha),
            steps: self.eval.inner_steps.unwrap_or(rule.steps),
            ..rule.clone()
        }
    }

    /// Candidates and horizon of a test rollout.
    pub fn test_budget(&self) -> (usize, usize) {
        (
            self.eval.candidates.unwrap_or(self.mpc.candidates),
            self.eval.horizon.unwrap_or(self.mpc.horizon),
        )
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("config {source_name}: {message}")]
    Parse { source_name: String, message: String },
    #[error("unknown preset '{0}' (one of: quick, standard, paper)")]
    Preset(String),
    #[error("config {source_name}: {message}")]
    Invalid { source_name: String, message: String },
}

impl Config {
    /// A preset resolved for its own env and rule ([`Document::preset`]).
    pub fn preset(name: &str) -> Result<Self, ConfigError> {
        Document::preset(name)?.resolve(&Overrides::default())
    }

    /// A TOML config resolved for its own env and rule; `source_name` (a path or preset) goes
    /// into every error. Every `per_env` and `per_rule` table is checked, not only the one in use.
    pub fn from_toml(text: &str, source_name: &str) -> Result<Self, ConfigError> {
        Document::parse(text, source_name)?.resolve(&Overrides::default())
    }

    pub(crate) fn validate(&self, source_name: &str) -> Result<(), ConfigError> {
        let bad = |message: &str| {
            Err(ConfigError::Invalid {
                source_name: source_name.into(),
                message: message.into(),
            })
        };
        let t = &self.train;
        let counts = [
            ("train.iterations", t.iterations),
            ("train.rollouts", t.rollouts),
            ("train.steps", t.steps),
            ("train.epochs", t.epochs),
            ("train.meta_batch", t.meta_batch),
            ("train.m", t.m),
            ("train.k", t.k),
            ("train.batch", t.batch),
            ("rule.steps", self.rule.steps),
            ("mpc.candidates", self.mpc.candidates),
            ("mpc.horizon", self.mpc.horizon),
            ("eval.steps", self.eval.steps),
            ("eval.error_horizon", self.eval.error_horizon),
            ("eval.candidates", self.eval.candidates.unwrap_or(1)),
            ("eval.horizon", self.eval.horizon.unwrap_or(1)),
        ];
        if let Some((key, _)) = counts.iter().find(|(_, v)| *v == 0) {
            return bad(&format!("{key} = 0: it must be 1 or more"));
        }
        if !(t.lr.is_finite() && t.lr > 0.0) {
            return bad(&format!("train.lr = {}: it must be a positive number", t.lr));
        }
        if t.m + t.k >= t.steps {
            return bad(&format!(
                "train.m + train.k = {}: it must be below train.steps ({})",
                t.m + t.k,
                t.steps
            ));
        }
        if !(t.recent_weight.is_finite() && t.recent_weight >= 0.0) {
            return bad(&format!(
                "train.recent_weight = {}: it must be a number of at least 0",
                t.recent_weight
            ));
        }
        if t.patience > 0 && t.validation_every < 2 {
            return bad("train.patience needs validation paths: train.validation_every of 2 or more");
        }
        if self.model.hidden.is_empty() || self.model.hidden.contains(&0) {
            return bad("model.hidden must list positive widths");
        }
        if self.model.lstm.is_empty()
            || self.model.lstm.contains(&0)
            || self.model.lstm.iter().any(|&w| w != self.model.lstm[0])
        {
            return bad("model.lstm must list equal positive widths (one per layer)");
        }
        if let Some(task) = &t.task {
            match task.task() {
                Some(task) if task.env == self.env => {
                    if let Err(e) = envs::task::check_schedule(task.env, &task.schedule) {
                        return bad(&format!("train.task: {e}"));
                    }
                }
                Some(task) => {
                    return bad(&format!(
                        "train.task is a {} task ({}), the config trains {}",
                        task.env,
                        task.describe(),
                        self.env
                    ))
                }
                None => return bad(&format!("train.task: no test task ({task:?})")),
            }
        }
        if let Some(f) = &self.mpc.filter {
            if ![f.velocity, f.acceleration, f.jerk]
                .iter()
                .all(|v| v.is_finite() && *v > 0.0)
            {
                return bad("mpc.filter: velocity, acceleration and jerk must be positive numbers");
            }
        }
        if !(self.rule.alpha.is_finite() && self.rule.alpha > 0.0) && self.rule.kind != RuleKind::Mb {
            return bad(&format!(
                "rule.alpha = {}: it must be a positive number",
                self.rule.alpha
            ));
        }
        if !(self.rule.prior_weight.is_finite() && self.rule.prior_weight >= 0.0) {
            return bad(&format!(
                "rule.prior_weight = {}: it must be a number of at least 0",
                self.rule.prior_weight
            ));
        }
        if self.rule.loss_steps > self.train.k {
            return bad(&format!(
                "rule.loss_steps = {}: a window's future holds train.k = {} transitions",
                self.rule.loss_steps, self.train.k
            ));
        }
        if self.rule.context > 0 && self.rule.learn_step_sizes {
            return bad(&format!(
                "rule.context = {}: a context step has one step size, α; it cannot be combined with rule.learn_step_sizes",
                self.rule.context
            ));
        }
        if let Some(a) = self.eval.alpha {
            if !(a.is_finite() && a > 0.0) {
                return bad(&format!("eval.alpha = {a}: it must be a positive number"));
            }
        }
        if self.eval.inner_steps == Some(0) {
            return bad("eval.inner_steps = 0: it must be at least 1");
        }
        Ok(())
    }

    /// This config as a run on this CPU takes it: "auto" precision decided (what a run folder
    /// and a checkpoint record).
    pub fn for_this_cpu(&self) -> Config {
        let mut c = self.clone();
        c.mpc.precision = c.mpc.precision.on_this_cpu().into();
        c
    }

    /// Refuses to plan in bf16 on a CPU without AMX tiles. Checked when a run starts, not when a
    /// file is read, so that configs and cached results of bf16 runs stay readable everywhere.
    pub fn check_hardware(&self, source_name: &str) -> Result<(), ConfigError> {
        if self.mpc.precision == PrecisionSetting::Bf16 && !dynamics::kernels::amx::available() {
            return Err(ConfigError::Invalid {
                source_name: source_name.into(),
                message: dynamics::infer::NoAmx
                    .to_string()
                    .replace("precision bf16", "mpc.precision = \"bf16\""),
            });
        }
        Ok(())
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a config serializes")
    }
}
