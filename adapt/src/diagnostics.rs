//! What a gradient-step rule's inner update (GBAC, MB+DE) does to the model, measured on a
//! rollout's transitions: the one-step loss on the M transitions it adapted on (in sample) and on
//! the next K (out of sample), before and after the update, and how far the update moves the
//! parameters relative to their size. A step that lowers the in-sample loss but not the
//! out-of-sample one fits noise; one that moves θ by a tiny fraction changes nothing.

use crate::closed_loop::median;
use crate::config::RuleConfig;
use crate::data::{Batch, Path};
use crate::learner::Learner;
use dynamics::Params;
use serde::Serialize;

/// One step's update, measured (losses in the model's training units).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct InnerStep {
    /// One-step loss of θ* and of the adapted φ on the window adapted on.
    pub in_sample: (f64, f64),
    /// The same on the next K transitions.
    pub out_of_sample: (f64, f64),
    /// ‖φ − θ*‖ / ‖θ*‖ over all parameters.
    pub relative_step: f64,
}

impl InnerStep {
    /// The fraction of the loss the update removed, in and out of sample.
    pub fn drops(&self) -> (f64, f64) {
        let drop = |(before, after): (f64, f64)| (before - after) / before;
        (drop(self.in_sample), drop(self.out_of_sample))
    }
}

/// The medians of [`InnerStep`]'s measures over a rollout's steps.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct InnerStepSummary {
    /// How many steps were measured.
    pub steps: usize,
    pub in_sample_before: f64,
    pub in_sample_after: f64,
    pub out_of_sample_before: f64,
    pub out_of_sample_after: f64,
    /// Median of each step's (before − after) / before.
    pub in_sample_drop: f64,
    pub out_of_sample_drop: f64,
    pub relative_step: f64,
}

fn loss(learner: &Learner, params: &Params<f32>, batch: &Batch) -> f64 {
    learner.loss(&params.vars, &learner.xy(batch)).value().item() as f64
}

fn norm(values: impl Iterator<Item = f32>) -> f64 {
    values.map(|v| (v as f64).powi(2)).sum::<f64>().sqrt()
}

/// The update `rule` makes at step `t` of `path` (on the `m` transitions before t), measured
/// against the `k` transitions from t; `None` where there is no full window or horizon.
pub fn inner_step(
    learner: &Learner,
    rule: &RuleConfig,
    path: &Path,
    t: usize,
    m: usize,
    k: usize,
) -> Option<InnerStep> {
    let (o, a) = (learner.arch.obs, learner.arch.act);
    if t < m || t + k > path.len(a) || m == 0 || k == 0 {
        return None;
    }
    let (window, next) = (path.transitions(t - m, m, o, a), path.transitions(t, k, o, a));
    let phi = learner.adapt(rule, &window);
    let theta = &learner.params;
    let flat = |p: &Params<f32>| {
        p.vars
            .iter()
            .flat_map(|v| v.value().data().to_vec())
            .collect::<Vec<f32>>()
    };
    let (th, ph) = (flat(theta), flat(&phi));
    Some(InnerStep {
        in_sample: (loss(learner, theta, &window), loss(learner, &phi, &window)),
        out_of_sample: (loss(learner, theta, &next), loss(learner, &phi, &next)),
        relative_step: norm(th.iter().zip(&ph).map(|(x, y)| y - x)) / norm(th.iter().copied()),
    })
}

/// [`inner_step`] at every `every`-th step of `path` with a full window and horizon, summarized
/// by medians; `None` for a learner that is not an MLP (RBAC adapts through its state) or a
/// path too short.
pub fn inner_steps(
    learner: &Learner,
    rule: &RuleConfig,
    path: &Path,
    m: usize,
    k: usize,
    every: usize,
) -> Option<InnerStepSummary> {
    if learner.arch.recurrent {
        return None;
    }
    let steps: Vec<InnerStep> = (m..path.len(learner.arch.act))
        .step_by(every.max(1))
        .filter_map(|t| inner_step(learner, rule, path, t, m, k))
        .collect();
    let med = |f: &dyn Fn(&InnerStep) -> f64| median(steps.iter().map(f));
    Some(InnerStepSummary {
        steps: steps.len(),
        in_sample_before: med(&|s| s.in_sample.0)?,
        in_sample_after: med(&|s| s.in_sample.1)?,
        out_of_sample_before: med(&|s| s.out_of_sample.0)?,
        out_of_sample_after: med(&|s| s.out_of_sample.1)?,
        in_sample_drop: med(&|s| s.drops().0)?,
        out_of_sample_drop: med(&|s| s.drops().1)?,
        relative_step: med(&|s| s.relative_step)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::RuleKind;
    use crate::learner::Architecture;
    use dynamics::meta::Order;
    use envs::EnvKind;
    use rand::{Rng, SeedableRng};

    fn rule(kind: RuleKind) -> RuleConfig {
        RuleConfig {
            kind,
            steps: 1,
            alpha: 0.01,
            order: Order::First,
            learn_step_sizes: false,
            prior_weight: 0.0,
            context: 0,
            loss_steps: 0,
        }
    }

    /// An untrained MLP of 3 observations and 2 actions, and a path of 40 random transitions.
    fn fixture() -> (Learner, Path) {
        let arch = Architecture {
            env: EnvKind::Cheetah,
            obs: 3,
            act: 2,
            hidden: vec![16],
            recurrent: false,
            blind: vec![],
            context: 0,
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let learner = Learner::new(arch, rule(RuleKind::Gbac), 1e-3, &mut rng);
        let path = Path {
            obs: (0..41 * 3).map(|_| rng.random_range(-1.0..1.0)).collect(),
            act: (0..40 * 2).map(|_| rng.random_range(-1.0..1.0)).collect(),
        };
        (learner, path)
    }

    #[test]
    fn a_gradient_step_lowers_the_loss_it_is_taken_on_and_mb_changes_nothing() {
        let (learner, path) = fixture();
        let gbac = inner_step(&learner, &rule(RuleKind::Gbac), &path, 20, 16, 8).unwrap();
        assert!(gbac.in_sample.1 < gbac.in_sample.0, "{gbac:?}");
        assert!(gbac.relative_step > 0.0 && gbac.relative_step < 0.1, "{gbac:?}");
        // A step twice as long moves the parameters twice as far.
        let double = RuleConfig {
            alpha: 0.02,
            ..rule(RuleKind::Gbac)
        };
        let twice = inner_step(&learner, &double, &path, 20, 16, 8).unwrap();
        assert!(
            (twice.relative_step / gbac.relative_step - 2.0).abs() < 1e-3,
            "{twice:?}"
        );
        let mb = inner_step(&learner, &rule(RuleKind::Mb), &path, 20, 16, 8).unwrap();
        assert_eq!(
            (mb.in_sample.0, mb.out_of_sample.0),
            (gbac.in_sample.0, gbac.out_of_sample.0)
        );
        assert_eq!(
            (mb.in_sample.1, mb.out_of_sample.1, mb.relative_step),
            (mb.in_sample.0, mb.out_of_sample.0, 0.0)
        );
        // No full window before step 16, no full horizon after step 32.
        assert!(inner_step(&learner, &rule(RuleKind::Gbac), &path, 15, 16, 8).is_none());
        assert!(inner_step(&learner, &rule(RuleKind::Gbac), &path, 33, 16, 8).is_none());
        let summary = inner_steps(&learner, &rule(RuleKind::Gbac), &path, 16, 8, 4).unwrap();
        assert_eq!(summary.steps, 5, "steps 16, 20, 24, 28, 32");
        assert!(summary.in_sample_drop > 0.0);
    }
}
