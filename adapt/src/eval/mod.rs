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
mod policy;
mod spec;
mod table;

pub use cache::{Outcome, RolloutKey};
pub use cells::{aggregate, Aggregate, Cell, Probability};
pub use legacy::migrate;
pub use plan::{ModelJob, Plan, RolloutJob};
pub use policy::{Policy, PolicySpec, PolicyTrainer, MF_ORACLE_STEPS};
pub use spec::{label, EvalError, EvalSpec, EvalTask, Method};
pub use table::{error_markdown, markdown, score_markdown};

use crate::learner::Learner;
use rayon::prelude::*;

/// Runs the comparison here; `progress(message)` is called as models are trained and rollouts
/// finish. Models train in order (training itself is parallel inside), and only those that a
/// missing rollout needs: a table whose rollouts are all cached is rebuilt without any. The
/// model-free rows need `policies` to train their policies.
pub fn evaluate(spec: &EvalSpec, progress: &(dyn Fn(&str) + Sync)) -> Result<Vec<Cell>, EvalError> {
    evaluate_with(spec, progress, None)
}

/// [`evaluate`], with what trains the model-free rows' policies.
pub fn evaluate_with(
    spec: &EvalSpec,
    progress: &(dyn Fn(&str) + Sync),
    policies: Option<&dyn PolicyTrainer>,
) -> Result<Vec<Cell>, EvalError> {
    let plan = spec.plan()?;
    // Learned models plan in the config's arithmetic; MPC on the true model simulates in f64.
    for job in plan
        .missing()
        .iter()
        .filter(|j| j.model.is_some() && !j.method.is_policy())
    {
        plan.config(job.task).check_hardware(spec.document.source())?;
    }
    let mut models: Vec<(String, Learner)> = vec![];
    let mut trained_policies: Vec<(String, Policy)> = vec![];
    let mut waiting: Vec<String> = vec![];
    for job in plan.models()? {
        let dir = plan.model_dir(&job.name);
        if let Some(policy) = &job.policy {
            let trainer = policies.ok_or_else(|| {
                EvalError::Spec(format!(
                    "model {} is a policy and nothing here trains policies",
                    job.name
                ))
            })?;
            if spec.trained_only && !trainer.trained(policy, &dir) {
                waiting.push(job.name);
                continue;
            }
            progress(&format!("policy {}", job.name));
            trained_policies.push((job.name, trainer.train(policy, &dir)?));
            continue;
        }
        if spec.trained_only && !job.trained(&dir) {
            waiting.push(job.name);
            continue;
        }
        progress(&format!("model {}", job.name));
        let learner = job.run(&dir)?;
        models.push((job.name, learner));
    }
    let learner = |name: &String| models.iter().find(|(n, _)| n == name).map(|(_, l)| l);
    let policy = |name: &String| trained_policies.iter().find(|(n, _)| n == name).map(|(_, p)| p);
    let runnable: Vec<&RolloutJob> = plan
        .missing()
        .into_iter()
        .filter(|j| {
            j.model
                .as_ref()
                .is_none_or(|m| learner(m).is_some() || policy(m).is_some())
        })
        .collect();
    let left = plan.missing().len() - runnable.len();
    runnable.par_iter().try_for_each(|job| -> Result<(), EvalError> {
        let text = match job.model.as_ref().and_then(policy) {
            Some(p) => plan.run_policy_rollout(job, p)?,
            None => plan.run_rollout(job, job.model.as_ref().and_then(learner))?,
        };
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
