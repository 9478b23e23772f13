//! The comparison's model-free rows (thesis ch. 6, Figures 18–20): "MF", TRPO trained on the
//! env's training distribution with the data the model-based methods used, and "MF oracle",
//! TRPO on the test task itself with far more. This crate knows what such a policy is trained
//! with (its [`PolicySpec`], part of every rollout key) and how a rollout runs it; training it is
//! a [`PolicyTrainer`]'s (the `rl` crate's, through `runlib`).

use super::spec::{EvalError, EvalTask, Method};
use crate::config::Config;
use envs::EnvKind;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The MF oracle's budget of environment steps: 100 of TRPO's iterations of 50,000 (the
/// thesis trained it "until convergence", about a day of real-world experience).
pub const MF_ORACLE_STEPS: usize = 5_000_000;

/// What a model-free policy is trained with: the thesis' TRPO settings (table B.1.5) and its
/// budget. A policy run folder's `config.toml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicySpec {
    pub env: EnvKind,
    /// A test task's letter to train on (the MF oracle); none: the env's training distribution.
    pub task: Option<char>,
    /// Environment steps in all (the last iteration takes what is left, in whole episodes).
    pub steps: usize,
    /// Environment steps per TRPO iteration.
    pub batch: usize,
    /// Steps per episode.
    pub horizon: usize,
    pub hidden: Vec<usize>,
    pub max_kl: f64,
    pub gamma: f64,
    pub lambda: f64,
    pub log_std: f64,
    pub seed: u64,
}

impl PolicySpec {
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

    /// MF at the data budget of the model-based methods trained with `config`: every step of
    /// their training rollouts.
    pub fn at_budget_of(config: &Config, task: Option<char>) -> Self {
        let t = &config.train;
        let rollouts = t.random_rollouts + t.iterations.saturating_sub(1) * t.rollouts;
        Self::thesis(config.env, task, rollouts * t.steps, config.seed)
    }

    pub fn iterations(&self) -> usize {
        self.steps.div_ceil(self.batch)
    }
}

/// The policy a model-free `method` runs on `task`, for models resolved as `config`; an error for
/// an MF oracle on a user's task (its policy trains on a thesis task by letter).
pub(super) fn policy_spec(method: Method, task: &EvalTask, config: &Config) -> Result<PolicySpec, EvalError> {
    match method {
        Method::MfOracle => match task.group.and(task.id.chars().next()) {
            Some(letter) => Ok(PolicySpec::thesis(
                config.env,
                Some(letter),
                MF_ORACLE_STEPS,
                config.seed,
            )),
            None => Err(EvalError::Spec(format!(
                "mf-oracle: task {} is not a thesis test task (its policy trains on one by letter)",
                task.label()
            ))),
        },
        _ => Ok(PolicySpec::at_budget_of(config, None)),
    }
}

/// A trained policy: its mean action for an observation.
pub type Policy = Box<dyn Fn(&[f64]) -> Vec<f64> + Sync>;

/// What trains the model-free rows' policies.
pub trait PolicyTrainer: Sync {
    /// Trains `spec`'s policy in `dir` (or loads it, finished; a killed run resumes).
    fn train(&self, spec: &PolicySpec, dir: &Path) -> Result<Policy, EvalError>;
    /// Whether `dir` holds `spec`'s policy, finished.
    fn trained(&self, spec: &PolicySpec, dir: &Path) -> bool;
}
