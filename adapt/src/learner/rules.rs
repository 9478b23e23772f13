//! The update rules as types: what each trains on and how it adapts online. MB fits one-step
//! predictions and never adapts; MB+DE is MB's model with gradient steps at test time; GBAC
//! meta-trains θ for those steps; RBAC trains an LSTM on sequences and adapts through its state.
//! [`update_rule`] is the one place a rule's kind is matched.

use super::{Learner, VALIDATION_ROWS};
use crate::config::{Config, RuleConfig, RuleKind};
use crate::data::{Batch, Dataset};
use crate::model::{Planning, PlanningWorkspace};
use dynamics::infer::Precision;
use dynamics::meta::{meta_gradient_from, Window};
use dynamics::optim::clip_by_global_norm;
use rand::{RngCore, SeedableRng};

/// How a model is trained and how it adapts online.
pub trait UpdateRule: Sync {
    /// One pass over the aggregate (`weights`: each transition's draw weight, none: uniform);
    /// returns the mean training loss.
    fn epoch(
        &self,
        learner: &mut Learner,
        data: &Dataset,
        cfg: &Config,
        weights: Option<&[f64]>,
        rng: &mut dyn RngCore,
    ) -> f32;

    /// The loss it trains on, over validation paths, without training on them; the same windows
    /// every call, so epochs and iterations compare.
    fn validation_loss(&self, learner: &Learner, val: &Dataset, cfg: &Config) -> f32;

    /// Whether adapting changes the parameters θ (MB and RBAC never do).
    fn steps_parameters(&self) -> bool {
        false
    }

    /// The planning model after adapting from θ* on the newest transitions `recent`, as `rule`
    /// says; `None`: the prior is the model. `prior` and `ws` are θ*'s planning model and a
    /// workspace of it (RBAC runs its state over `recent` there).
    fn adapted(
        &self,
        learner: &Learner,
        rule: &RuleConfig,
        recent: &Batch,
        precision: Precision,
        prior: &Planning,
        ws: &mut PlanningWorkspace,
    ) -> Option<Planning> {
        let _ = (prior, ws);
        (self.steps_parameters() && !recent.s.is_empty())
            .then(|| learner.planning(&learner.adapt(rule, recent), precision))
    }
}

/// The rule of `kind`.
pub fn update_rule(kind: RuleKind) -> &'static dyn UpdateRule {
    match kind {
        RuleKind::Mb => &MB,
        RuleKind::De => &DYNAMIC_EVAL,
        RuleKind::Gbac => &Gbac,
        RuleKind::Rbac => &Rbac,
    }
}

impl Learner {
    /// The rule this model adapts with when asked for `kind`: an LSTM adapts through its state
    /// whatever the rule (it has no gradient step at test time).
    pub fn update_rule(&self, kind: RuleKind) -> &'static dyn UpdateRule {
        match self.arch.recurrent {
            true => &Rbac,
            false => update_rule(kind),
        }
    }
}

/// The fixed-seed generator of validation windows.
fn validation_rng() -> rand::rngs::StdRng {
    rand::rngs::StdRng::seed_from_u64(0x7a11d)
}

/// One-step regression on batches of transitions: MB (no adaptation) and MB+DE (gradient steps
/// on the newest transitions at test time), which train alike.
pub struct OneStep {
    adapts: bool,
}

pub const MB: OneStep = OneStep { adapts: false };
pub const DYNAMIC_EVAL: OneStep = OneStep { adapts: true };

/// GBAC: the MAML objective over windows of M past and K future transitions.
pub struct Gbac;

/// RBAC: an LSTM trained on windows as sequences, adapted by running its state.
pub struct Rbac;

impl UpdateRule for OneStep {
    fn epoch(
        &self,
        learner: &mut Learner,
        data: &Dataset,
        cfg: &Config,
        weights: Option<&[f64]>,
        mut rng: &mut dyn RngCore,
    ) -> f32 {
        let t = &cfg.train;
        let (mut sum, mut n) = (0.0, 0);
        for _ in 0..(data.transitions() / t.batch).max(1) {
            let xy = learner.xy(&data.sample(t.batch, weights, &mut rng));
            sum += learner.descend(&learner.loss(&learner.params.vars, &xy));
            n += 1;
        }
        sum / n.max(1) as f32
    }

    fn validation_loss(&self, learner: &Learner, val: &Dataset, _: &Config) -> f32 {
        let xy = learner.xy(&val.sample(VALIDATION_ROWS, None, &mut validation_rng()));
        learner.loss(&learner.params.vars, &xy).item()
    }

    fn steps_parameters(&self) -> bool {
        self.adapts
    }
}

/// A window-based epoch: as many meta-batches of `train.meta_batch` windows (M past, K future
/// transitions) as the aggregate holds, each given to `step`; the mean of its losses.
fn window_epoch(
    data: &Dataset,
    cfg: &Config,
    weights: Option<&[f64]>,
    mut rng: &mut dyn RngCore,
    mut step: impl FnMut(Vec<(Batch, Batch)>) -> f32,
) -> f32 {
    let t = &cfg.train;
    let batches = (data.transitions() / (t.meta_batch * (t.m + t.k))).max(1);
    let mut sum = 0.0;
    for _ in 0..batches {
        let windows = (0..t.meta_batch)
            .filter_map(|_| data.window(t.m, t.k, weights, &mut rng))
            .collect();
        sum += step(windows);
    }
    sum / batches as f32
}

/// The validation paths' windows, the same at every call (a fixed seed).
fn validation_windows(val: &Dataset, cfg: &Config) -> Vec<(Batch, Batch)> {
    let t = &cfg.train;
    let mut rng = validation_rng();
    (0..VALIDATION_ROWS / (t.m + t.k))
        .filter_map(|_| val.window(t.m, t.k, None, &mut rng))
        .collect()
}

impl UpdateRule for Gbac {
    fn epoch(
        &self,
        learner: &mut Learner,
        data: &Dataset,
        cfg: &Config,
        weights: Option<&[f64]>,
        rng: &mut dyn RngCore,
    ) -> f32 {
        window_epoch(data, cfg, weights, rng, |windows| {
            let windows: Vec<Window<f32>> = windows
                .into_iter()
                .map(|(past, future)| Window {
                    past: learner.xy(&past),
                    future: learner.xy(&future),
                })
                .collect();
            if learner.psi.is_some() {
                let (mut g, mut gp, l) = learner.meta_gradient_psi(&windows);
                learner.add_prior_gradient(&mut g, &windows);
                learner.step(&mut g);
                let (psi, adam) = learner.psi.as_mut().expect("checked");
                clip_by_global_norm(&mut gp, 10.0);
                adam.step(psi, &gp);
                l
            } else {
                let rule = &learner.rule;
                let (mut g, l) = meta_gradient_from(
                    &learner.params,
                    learner.first_adapted(rule.kind),
                    &windows,
                    rule.steps,
                    rule.alpha,
                    rule.order,
                    |p, xy| learner.loss(p, xy),
                    |p, xy| learner.future_loss(p, xy),
                );
                learner.add_prior_gradient(&mut g, &windows);
                learner.step(&mut g);
                l
            }
        })
    }

    fn validation_loss(&self, learner: &Learner, val: &Dataset, cfg: &Config) -> f32 {
        use rayon::prelude::*;
        let losses: Vec<f32> = validation_windows(val, cfg)
            .par_iter()
            .map(|(past, future)| {
                let phi = learner.adapt(&learner.rule, past);
                learner.future_loss(&phi.vars, &learner.xy(future)).item()
            })
            .collect();
        losses.iter().sum::<f32>() / losses.len().max(1) as f32
    }

    fn steps_parameters(&self) -> bool {
        true
    }
}

impl UpdateRule for Rbac {
    fn epoch(
        &self,
        learner: &mut Learner,
        data: &Dataset,
        cfg: &Config,
        weights: Option<&[f64]>,
        rng: &mut dyn RngCore,
    ) -> f32 {
        window_epoch(data, cfg, weights, rng, |windows| {
            let (mut g, l) = learner.sequence_gradient(&windows);
            learner.step(&mut g);
            l
        })
    }

    fn validation_loss(&self, learner: &Learner, val: &Dataset, cfg: &Config) -> f32 {
        let windows = validation_windows(val, cfg);
        if windows.is_empty() {
            return f32::NAN;
        }
        learner.sequence_loss(&windows).item()
    }

    /// The LSTM reads the window from the zero state, as it was trained.
    fn adapted(
        &self,
        _: &Learner,
        _: &RuleConfig,
        recent: &Batch,
        _: Precision,
        prior: &Planning,
        ws: &mut PlanningWorkspace,
    ) -> Option<Planning> {
        match (prior, ws) {
            (Planning::Lstm(l), PlanningWorkspace::Lstm(w)) => Some(Planning::Lstm(l.after(w, recent))),
            _ => None,
        }
    }
}
