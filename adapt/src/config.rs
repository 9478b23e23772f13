//! Run configuration: TOML presets (`configs/quick.toml`, `configs/paper.toml`) and user files.
//! An unknown key is an error naming it and where it is.

use dynamics::infer::Precision;
use dynamics::meta::Order;
use envs::EnvKind;
use serde::{Deserialize, Serialize};

pub const QUICK: &str = include_str!("../../configs/quick.toml");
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
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// MLP hidden widths (MB, MB+DE, GBAC).
    pub hidden: Vec<usize>,
    /// LSTM layer widths (RBAC; all equal).
    #[serde(default = "default_lstm")]
    pub lstm: Vec<usize>,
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
    /// Train on this test task instead of the env's training distribution (the MB oracle).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<char>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcConfig {
    pub candidates: usize,
    pub horizon: usize,
    /// Arithmetic of the planning model: "f32" (default) or "bf16" (AMX tiles).
    #[serde(default)]
    pub precision: Precision,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalConfig {
    pub steps: usize,
    pub error_horizon: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("config {source_name}: {message}")]
    Parse { source_name: String, message: String },
    #[error("unknown preset '{0}' (one of: quick, paper)")]
    Preset(String),
    #[error("config {source_name}: {message}")]
    Invalid { source_name: String, message: String },
}

impl Config {
    pub fn preset(name: &str) -> Result<Self, ConfigError> {
        match name {
            "quick" => Self::from_toml(QUICK, "preset quick"),
            "paper" => Self::from_toml(PAPER, "preset paper"),
            other => Err(ConfigError::Preset(other.into())),
        }
    }

    /// Parses a TOML config; `source_name` (a path or preset) goes into every error.
    pub fn from_toml(text: &str, source_name: &str) -> Result<Self, ConfigError> {
        let config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            source_name: source_name.into(),
            message: e.message().to_string() + &e.span().map(|s| format!(" (at byte {})", s.start)).unwrap_or_default(),
        })?;
        config.validate(source_name)?;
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
        if t.m == 0 || t.k == 0 || t.m + t.k >= t.steps {
            return bad("train.m and train.k must be positive and m + k below train.steps");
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
        if let Some(id) = t.task {
            match envs::suite::test_task(id) {
                Some(task) if task.env == self.env => {}
                Some(task) => {
                    return bad(&format!(
                        "train.task ({id}) is a {} task, the config trains {}",
                        task.env, self.env
                    ))
                }
                None => return bad(&format!("train.task: no test task ({id})")),
            }
        }
        if self.mpc.candidates == 0 || self.mpc.horizon == 0 || self.eval.error_horizon == 0 {
            return bad("mpc.candidates, mpc.horizon and eval.error_horizon must be positive");
        }
        if self.mpc.precision == Precision::Bf16 && !dynamics::kernels::amx::available() {
            return bad(&dynamics::infer::NoAmx
                .to_string()
                .replace("precision bf16", "mpc.precision = \"bf16\""));
        }
        if !(self.rule.alpha.is_finite() && self.rule.alpha > 0.0) && self.rule.kind != RuleKind::Mb {
            return bad("rule.alpha must be a positive number");
        }
        Ok(())
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a config serializes")
    }
}
