//! The eval's rollout cache: one JSON file per (task, method, seed) rollout holding its key, what
//! the key was made from, the outcome and a checksum. The key is the xxh3 hash of a serialized
//! [`RolloutKey`] — exactly what determines the rollout — so a renamed Rust type or a changed
//! `Debug` format invalidates nothing, while any value that changes the rollout does.

use super::policy::{policy_spec, PolicySpec};
use super::spec::{model_config, EvalError, EvalTask, Method};
use crate::closed_loop::LoopConfig;
use crate::config::{Config, Document, Overrides, RuleConfig, RuleKind};
use crate::machine::Machine;
use dynamics::infer::Precision;
use envs::Schedule;
use mpc::PlannerKind;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// What determines one rollout of the comparison.
#[derive(Clone, Debug, Serialize)]
pub struct RolloutKey {
    pub method: Method,
    /// The task's perturbations over time.
    pub schedule: Schedule,
    /// The task's own MJCF file, if not the env's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mjcf: Option<std::path::PathBuf>,
    /// The config its model was trained with, test-time adaptation left out (none: the true
    /// model, which trains nothing).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model: Option<Config>,
    /// The update rule as the rollout adapts with it (none: the true model).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rule: Option<RuleConfig>,
    /// The policy a model-free method runs (none: every other method).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub policy: Option<PolicySpec>,
    /// The closed loop's settings.
    pub run: LoopConfig,
}

impl RolloutKey {
    /// The key: `xxh3:` and 16 hex digits of the hash of the key's JSON.
    pub fn hash(&self) -> String {
        let json = serde_json::to_string(self).expect("a rollout key serializes");
        format!("xxh3:{:016x}", xxhash_rust::xxh3::xxh3_64(json.as_bytes()))
    }
}

/// What determines a rollout of `method` on `task` with the models of `doc` (none: only for a
/// method that trains nothing): the model's training config, the rule it adapts with at test
/// time, the loop.
pub(super) fn rollout_key(
    doc: Option<(&Document, &Overrides)>,
    method: Method,
    task: &EvalTask,
    run: LoopConfig,
) -> Result<RolloutKey, EvalError> {
    let mut model = match doc {
        Some((doc, overrides)) => model_config(doc, overrides, method, task)?,
        None if !method.trains() => None,
        None => {
            return Err(EvalError::Spec(format!(
                "a rollout of {} needs a config",
                method.name()
            )))
        }
    };
    // A policy depends on its own training, not on a dynamics model's or a rule.
    let policy = match (&model, method.is_policy()) {
        (Some(config), true) => Some(policy_spec(method, task, config)?),
        _ => None,
    };
    if policy.is_some() {
        model = None;
    }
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
        // Random actions depend on the task, the length and the seed alone; a policy's, on
        // the policy too.
        Method::Random | Method::Mf | Method::MfOracle => LoopConfig {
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
        policy,
        run,
    })
}

/// What one (task, method, seed) rollout gave.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Outcome {
    #[serde(rename = "ret")]
    pub total_return: f64,
    pub pre: Option<f64>,
    pub post: Option<f64>,
    /// Where it ran (none: a file migrated from before Limber recorded it). Stored beside the
    /// outcome, outside its checksum.
    #[serde(skip)]
    pub ran_on: Option<Machine>,
}

/// A cache file as it is written.
#[derive(Serialize)]
struct FileOut<'a> {
    key: &'a str,
    outcome: &'a Outcome,
    /// The hash of the key and the outcome: a file altered by hand is refused.
    checksum: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    ran_on: Option<&'a Machine>,
    /// What the key was made from, for a person reading the file (not read back).
    rollout: &'a RolloutKey,
}

/// A cache file as it is read.
#[derive(Deserialize)]
struct FileIn {
    key: String,
    outcome: Outcome,
    checksum: String,
    ran_on: Option<Machine>,
}

fn checksum(key: &str, outcome: &Outcome) -> String {
    let value = serde_json::to_string(outcome).expect("an outcome serializes");
    format!(
        "xxh3:{:016x}",
        xxhash_rust::xxh3::xxh3_64(format!("{key}\n{value}").as_bytes())
    )
}

fn corrupt(path: &Path, what: &str) -> EvalError {
    EvalError::Spec(format!(
        "{} {what}: the file is corrupt; delete it to rerun that rollout",
        path.display()
    ))
}

/// The text of a cache file for `outcome` of the rollout `key`.
pub fn file_text(key: &RolloutKey, outcome: &Outcome) -> String {
    let hash = key.hash();
    let file = FileOut {
        checksum: checksum(&hash, outcome),
        key: &hash,
        outcome,
        ran_on: outcome.ran_on.as_ref(),
        rollout: key,
    };
    serde_json::to_string_pretty(&file).expect("a cache file serializes") + "\n"
}

/// The outcome `text` (the file at `path`) holds for the key `hash`; `None` when it holds another
/// rollout's. A file that does not parse or whose checksum does not match is an error naming it.
pub fn parse(path: &Path, text: &str, hash: &str) -> Result<Option<Outcome>, EvalError> {
    if text.contains("\n---\n") {
        return Err(EvalError::Spec(format!(
            "{}: a cache file of a Limber before 2026-12-22 (a text key); `limber eval --migrate-cache {}` rewrites the folder's files",
            path.display(),
            path.parent().and_then(Path::parent).unwrap_or(Path::new(".")).display()
        )));
    }
    let file: FileIn = serde_json::from_str(text).map_err(|e| corrupt(path, &format!("does not parse ({e})")))?;
    if file.checksum != checksum(&file.key, &file.outcome) {
        return Err(corrupt(path, "does not match its checksum"));
    }
    let outcome = Outcome {
        ran_on: file.ran_on,
        ..file.outcome
    };
    Ok((file.key == hash).then_some(outcome))
}

/// The outcome cached at `path` for the key `hash`, if there is one.
pub fn cached(path: &Path, hash: &str) -> Result<Option<Outcome>, EvalError> {
    match std::fs::read_to_string(path) {
        Ok(text) => parse(path, &text, hash),
        Err(_) => Ok(None),
    }
}
