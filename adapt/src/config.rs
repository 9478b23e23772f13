//! Run configuration: TOML presets (`configs/quick.toml`, `configs/standard.toml`,
//! `configs/paper.toml`) and user files. Per-env settings sit in `[per_env.NAME]` tables whose
//! keys override the top-level ones for that env. An unknown key is an error naming it and where
//! it is.

use dynamics::infer::Precision;
use dynamics::meta::Order;
use envs::EnvKind;
use mpc::PlannerKind;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

pub const QUICK: &str = include_str!("../../configs/quick.toml");
pub const STANDARD: &str = include_str!("../../configs/standard.toml");
pub const PAPER: &str = include_str!("../../configs/paper.toml");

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
    /// Overrides per env (`[per_env.ant.rule] alpha = 0.001`), merged over the tables above when
    /// the config is resolved for that env. Not written back: a run folder records the values it
    /// ran with.
    #[serde(default, skip_serializing)]
    pub per_env: BTreeMap<String, toml::Table>,
    /// Overrides per update rule (`[per_rule.rbac.train] meta_batch = 64`), merged after the
    /// env's when the config is resolved for that rule. Not written back, as `per_env`.
    #[serde(default, skip_serializing)]
    pub per_rule: BTreeMap<String, toml::Table>,
    /// The document as written, before any `per_env` table was merged (so resolving for another
    /// env starts from the shared values, not from this env's overrides).
    #[serde(skip)]
    base: Option<toml::Table>,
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
    /// Arithmetic of the planning model: "f32" (default), "bf16" (AMX tiles) or, in a file,
    /// "auto" (bf16 where the CPU has AMX, else f32).
    #[serde(default)]
    pub precision: Precision,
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
    pub fn preset(name: &str) -> Result<Self, ConfigError> {
        match name {
            "quick" => Self::from_toml(QUICK, "preset quick"),
            "standard" => Self::from_toml(STANDARD, "preset standard"),
            "paper" => Self::from_toml(PAPER, "preset paper"),
            other => Err(ConfigError::Preset(other.into())),
        }
    }

    /// Parses a TOML config, resolved for its own `env`; `source_name` (a path or preset) goes
    /// into every error. Every `per_env` table is checked, not only the one in use.
    pub fn from_toml(text: &str, source_name: &str) -> Result<Self, ConfigError> {
        let parse_error = |message: String| ConfigError::Parse {
            source_name: source_name.into(),
            message,
        };
        let base: toml::Table = toml::from_str(text).map_err(|e| {
            parse_error(
                e.message().to_string() + &e.span().map(|s| format!(" (at byte {})", s.start)).unwrap_or_default(),
            )
        })?;
        let env: EnvKind = base
            .get("env")
            .cloned()
            .ok_or_else(|| parse_error("missing field `env`".into()))?
            .try_into()
            .map_err(|e: toml::de::Error| parse_error(format!("env: {}", e.message())))?;
        let config = Self::resolve(&base, env, source_name)?;
        for name in config.per_env.keys() {
            let other: EnvKind = name
                .parse()
                .map_err(|e: String| parse_error(format!("per_env.{name}: {e}")))?;
            Self::resolve(&base, other, source_name)?;
        }
        for name in config.per_rule.keys() {
            let mut other = base.clone();
            let rule = other
                .entry("rule")
                .or_insert_with(|| toml::Value::Table(Default::default()));
            if let Some(r) = rule.as_table_mut() {
                r.insert("kind".into(), name.as_str().into());
            }
            Self::resolve(&other, env, source_name)?;
        }
        Ok(config)
    }

    /// This config for `env`: the document's shared values with `per_env.ENV` (and the rule's
    /// `per_rule` table) merged over them.
    pub fn for_env(&self, env: EnvKind, source_name: &str) -> Result<Self, ConfigError> {
        match &self.base {
            Some(base) => Self::resolve(base, env, source_name),
            None => {
                let text = self.to_toml();
                let base: toml::Table = toml::from_str(&text).expect("a serialized config parses");
                Self::resolve(&base, env, source_name)
            }
        }
    }

    /// Sets `dotted` (e.g. `"mpc.planner"`, `"seed"`, `"env"`) in the document and resolves it
    /// again, so a command-line override holds for every env the config is resolved for and
    /// `env` picks up its `per_env` table.
    pub fn set(&mut self, dotted: &str, value: impl Into<toml::Value>, source_name: &str) -> Result<(), ConfigError> {
        let mut base = match self.base.take() {
            Some(b) => b,
            None => toml::from_str(&self.to_toml()).expect("a serialized config parses"),
        };
        let mut keys: Vec<&str> = dotted.split('.').collect();
        let last = keys.pop().expect("a key");
        let mut table = &mut base;
        for k in keys {
            table = table
                .entry(k)
                .or_insert_with(|| toml::Value::Table(Default::default()))
                .as_table_mut()
                .expect("config sections are tables");
        }
        table.insert(last.into(), value.into());
        // The env this config was resolved for, unless the env itself is what changes.
        let env = match (dotted, base.get("env").map(|v| v.clone().try_into::<EnvKind>())) {
            ("env", Some(Ok(env))) => env,
            _ => self.env,
        };
        *self = Self::resolve(&base, env, source_name)?;
        Ok(())
    }

    fn resolve(base: &toml::Table, env: EnvKind, source_name: &str) -> Result<Self, ConfigError> {
        let mut doc = base.clone();
        doc.insert("env".into(), toml::Value::String(env.name().into()));
        let overrides = base
            .get("per_env")
            .and_then(|p| p.get(env.name()))
            .and_then(|t| t.as_table())
            .cloned();
        let mut place = match overrides {
            Some(o) => {
                merge(&mut doc, o);
                format!(" (with per_env.{env})")
            }
            None => String::new(),
        };
        let rule = doc
            .get("rule")
            .and_then(|r| r.get("kind"))
            .and_then(|k| k.as_str())
            .map(str::to_string);
        if let Some(o) = rule
            .as_ref()
            .and_then(|r| base.get("per_rule")?.get(r)?.as_table().cloned())
        {
            merge(&mut doc, o);
            place += &format!(" (with per_rule.{})", rule.unwrap_or_default());
        }
        // "auto": bf16 on AMX tiles where the CPU has them, else f32; the run records which.
        if let Some(mpc) = doc.get_mut("mpc").and_then(|m| m.as_table_mut()) {
            if mpc.get("precision").and_then(|p| p.as_str()) == Some("auto") {
                let chosen = if dynamics::kernels::amx::available() {
                    "bf16"
                } else {
                    "f32"
                };
                mpc.insert("precision".into(), chosen.into());
            }
        }
        let mut config: Config =
            toml::Value::Table(doc)
                .try_into()
                .map_err(|e: toml::de::Error| ConfigError::Parse {
                    source_name: format!("{source_name}{place}"),
                    message: e.message().to_string(),
                })?;
        // GBAC's alone (the multi-step loss GBAC's and RBAC's): no other rule's run depends on
        // it (nor is retrained for it).
        if config.rule.kind != RuleKind::Gbac {
            config.rule.prior_weight = 0.0;
            config.rule.context = 0;
        }
        if !matches!(config.rule.kind, RuleKind::Gbac | RuleKind::Rbac) {
            config.rule.loss_steps = 0;
        }
        config.base = Some(base.clone());
        config.validate(&format!("{source_name}{place}"))?;
        Ok(config)
    }

    fn validate(&self, source_name: &str) -> Result<(), ConfigError> {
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

    /// Refuses to plan in bf16 on a CPU without AMX tiles. Checked when a run starts, not when a
    /// file is read, so that configs and cached results of bf16 runs stay readable everywhere.
    pub fn check_hardware(&self, source_name: &str) -> Result<(), ConfigError> {
        if self.mpc.precision == Precision::Bf16 && !dynamics::kernels::amx::available() {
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

/// Merges `over` into `into`, table by table; other values are replaced.
fn merge(into: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (into.get_mut(&k), v) {
            (Some(toml::Value::Table(a)), toml::Value::Table(b)) => merge(a, b),
            (_, v) => {
                into.insert(k, v);
            }
        }
    }
}
