//! The learned dynamics model and its training: an MLP on normalized (s, a) predicting the
//! normalized Δs, fitted by plain regression (MB, MB+DE) or by GBAC's meta-objective, adapted
//! online by the update rule, and saved as a safetensors checkpoint with everything needed to
//! resume (normalizers, Adam moments, config).

mod checkpoint;
mod gbac;
mod rbac;
mod rules;

pub use rules::{update_rule, UpdateRule};

use crate::config::{Config, RuleConfig, RuleKind};
use crate::data::{Batch, Dataset, Norms};
use crate::model::{LstmDynamics, MlpDynamics, Planning, Scaling};
use dynamics::checkpoint::CheckpointError;
use dynamics::infer::Precision;
use dynamics::meta::{adapt_from, Order};
use dynamics::optim::{clip_by_global_norm, Adam};
use dynamics::{Lstm, Mlp, Normalizer, Params, Tensor, Var};
use envs::EnvKind;
use rand::Rng;
use std::sync::Arc;

/// What a checkpoint must agree with to be loaded for a run.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Architecture {
    pub env: EnvKind,
    pub obs: usize,
    pub act: usize,
    pub hidden: Vec<usize>,
    /// An LSTM (RBAC) with `hidden.len()` layers of `hidden[0]` units instead of an MLP.
    #[serde(default)]
    pub recurrent: bool,
    /// Observation dimensions the model does not see as inputs (their normalized input is 0);
    /// it still predicts their change. For absolute positions (`model.blind`), which a good
    /// policy drives far outside the range the training data covered.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub blind: Vec<usize>,
    /// Entries of the learned context input (`rule.context`; the MLP's last parameter).
    #[serde(default, skip_serializing_if = "crate::config::is_default")]
    pub context: usize,
}

/// The network: an MLP (MB, MB+DE, GBAC) or an LSTM (RBAC).
pub enum Net {
    Mlp(Mlp),
    Lstm(Lstm),
}

impl Net {
    fn new(arch: &Architecture) -> Self {
        let inputs = arch.obs + arch.act;
        if arch.recurrent {
            Net::Lstm(Lstm::new(inputs, arch.hidden[0], arch.hidden.len(), arch.obs))
        } else {
            Net::Mlp(Mlp::new(inputs, &arch.hidden, arch.obs).with_bias_transform(arch.context))
        }
    }

    fn param_shapes(&self) -> Vec<(String, dynamics::Shape)> {
        match self {
            Net::Mlp(m) => m.param_shapes(),
            Net::Lstm(l) => l.param_shapes(),
        }
    }

    fn init(&self, rng: &mut impl Rng) -> Params<f32> {
        match self {
            Net::Mlp(m) => m.init(rng),
            Net::Lstm(l) => l.init(rng),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("checkpoint {path}: it is for {found}, this run needs {expected}")]
    Mismatch {
        path: String,
        expected: String,
        found: String,
    },
}

pub struct Learner {
    pub arch: Architecture,
    pub net: Net,
    pub params: Params<f32>,
    /// Learned per-parameter inner step sizes ψ (GBAC with `learn_step_sizes`), and their Adam.
    pub psi: Option<(Params<f32>, Adam<f32>)>,
    pub norms: Norms,
    pub adam: Adam<f32>,
    /// The rule the model was trained for (and adapts with by default).
    pub rule: RuleConfig,
}

/// Transitions a validation loss is computed over.
const VALIDATION_ROWS: usize = 4096;

/// What one round of fitting did.
#[derive(Clone, Copy, Debug)]
pub struct FitReport {
    /// Mean training loss of the last epoch (post-update loss for GBAC), normalized units.
    pub loss: f32,
    /// Loss on the validation paths after fitting (the best epoch's with early stopping).
    pub validation: Option<f32>,
    /// Epochs run (fewer than `train.epochs` when early stopping ended the round).
    pub epochs: usize,
}

/// Rows of normalized model inputs and targets.
pub type Xy = (Var<f32>, Var<f32>);

impl Learner {
    pub fn new(arch: Architecture, rule: RuleConfig, lr: f32, rng: &mut impl Rng) -> Self {
        let net = Net::new(&arch);
        let params: Params<f32> = net.init(rng);
        let id = |d| Normalizer::identity(d);
        let learn = rule.kind == RuleKind::Gbac && rule.learn_step_sizes;
        let psi = learn.then(|| (step_sizes(&params, rule.alpha), Adam::new(lr)));
        Self {
            psi,
            norms: Norms {
                obs: id(arch.obs),
                act: id(arch.act),
                delta: id(arch.obs),
            },
            net,
            params,
            adam: Adam::new(lr),
            rule,
            arch,
        }
    }

    /// Normalized inputs `[norm(s), norm(a)]` and targets `norm(s′ − s)`.
    pub fn xy(&self, b: &Batch) -> Xy {
        let (o, a) = (self.arch.obs, self.arch.act);
        let rows = b.rows(o);
        let n = &self.norms;
        let x = Tensor::from_fn((rows, o + a), |r, c| {
            let v = if self.arch.blind.contains(&c) {
                0.0
            } else if c < o {
                (b.s[r * o + c] - n.obs.mean[c]) / n.obs.std[c]
            } else {
                (b.a[r * a + c - o] - n.act.mean[c - o]) / n.act.std[c - o]
            };
            v as f32
        });
        let y = Tensor::from_fn((rows, o), |r, c| {
            ((b.next[r * o + c] - b.s[r * o + c] - n.delta.mean[c]) / n.delta.std[c]) as f32
        });
        (Var::constant(x), Var::constant(y))
    }

    pub fn loss(&self, params: &[Var<f32>], (x, y): &Xy) -> Var<f32> {
        match &self.net {
            Net::Mlp(m) => m.forward(params, x).mse(y),
            Net::Lstm(_) => panic!("Learner::loss is the MLP's one-step loss; RBAC trains on sequences"),
        }
    }

    /// One round of fitting on the aggregate (Algorithm 6's inner loop), with statistics over
    /// all of it. With validation paths and `train.patience > 0`, stops once the validation loss
    /// has not improved for that many epochs and keeps the parameters of its best epoch.
    pub fn fit(&mut self, data: &Dataset, validation: Option<&Dataset>, cfg: &Config, rng: &mut impl Rng) -> FitReport {
        self.norms = data.norms();
        let t = &cfg.train;
        let mut report = FitReport {
            loss: f32::NAN,
            validation: None,
            epochs: 0,
        };
        // The best epoch so far: its validation loss, θ and ψ.
        type Snapshot = (f32, Vec<Tensor<f32>>, Option<Vec<Tensor<f32>>>);
        let mut best: Option<Snapshot> = None;
        let mut since_best = 0;
        for _ in 0..t.epochs {
            report.loss = self.epoch(data, cfg, rng);
            report.epochs += 1;
            let Some(val) = validation.filter(|_| t.patience > 0) else {
                continue;
            };
            let v = self.validation_loss(val, cfg);
            if best.as_ref().is_none_or(|(b, ..)| v < *b) {
                let psi = self.psi.as_ref().map(|(p, _)| p.values());
                best = Some((v, self.params.values(), psi));
                since_best = 0;
            } else {
                since_best += 1;
                if since_best >= t.patience {
                    break;
                }
            }
        }
        if let Some((_, params, psi)) = best {
            self.params = self.params.with_values(params);
            if let (Some((p, _)), Some(values)) = (self.psi.as_mut(), psi) {
                *p = p.with_values(values);
            }
        }
        report.validation = validation.map(|val| self.validation_loss(val, cfg));
        report
    }

    /// One pass over the aggregate; the mean training loss (post-update loss for GBAC).
    fn epoch(&mut self, data: &Dataset, cfg: &Config, rng: &mut impl Rng) -> f32 {
        let weights = data.recency(cfg.train.recent_weight);
        update_rule(self.rule.kind).epoch(self, data, cfg, weights.as_deref(), rng)
    }

    /// The loss the rule trains on, over validation paths, without training on them: one-step
    /// MSE (MB, MB+DE), post-update loss on M + K windows (GBAC), sequence loss (RBAC).
    pub fn validation_loss(&self, val: &Dataset, cfg: &Config) -> f32 {
        update_rule(self.rule.kind).validation_loss(self, val, cfg)
    }

    /// One Adam step on `loss`'s gradient with respect to θ; returns the loss.
    pub(super) fn descend(&mut self, loss: &Var<f32>) -> f32 {
        let mut g: Vec<Tensor<f32>> = dynamics::grad(loss, &self.params.vars, false)
            .into_iter()
            .map(|g| g.value().clone())
            .collect();
        self.step(&mut g);
        loss.item()
    }

    pub(super) fn step(&mut self, grads: &mut [Tensor<f32>]) {
        clip_by_global_norm(grads, 10.0);
        self.adam.step(&mut self.params, grads);
    }

    /// Whether `rule` changes the parameters on `recent` (MB and RBAC never do; nothing does
    /// before the first transition).
    pub fn adapts(rule: &RuleConfig, recent: &Batch) -> bool {
        update_rule(rule.kind).steps_parameters() && !recent.s.is_empty()
    }

    /// φ from θ* on the newest transitions (Algorithm 8): none for MB, `steps` gradient steps of
    /// size α for MB+DE and GBAC.
    pub fn adapt(&self, rule: &RuleConfig, recent: &Batch) -> Params<f32> {
        if !Self::adapts(rule, recent) {
            return self.params.clone();
        }
        let xy = self.xy(recent);
        // First order: the inner gradients are not differentiated again at test time.
        let phi = match &self.psi {
            Some((psi, _)) if rule.kind == RuleKind::Gbac => self.inner_psi(psi, &xy, false),
            _ => adapt_from(
                &self.params.vars,
                self.first_adapted(rule.kind),
                rule.steps,
                rule.alpha,
                Order::First,
                |p| self.loss(p, &xy),
            ),
        };
        self.params.with_values(phi.iter().map(|v| v.value().clone()).collect())
    }

    /// The first parameter `rule`'s inner step changes: GBAC on a model with a context input
    /// changes only the context (the last parameter); every other step changes all of them.
    pub(crate) fn first_adapted(&self, rule: RuleKind) -> usize {
        if rule == RuleKind::Gbac && self.arch.context > 0 {
            self.params.len() - 1
        } else {
            0
        }
    }

    fn scaling(&self) -> Scaling {
        Scaling::new(&self.norms.obs, &self.norms.act, &self.norms.delta).blind(&self.arch.blind)
    }

    /// The planning model for parameters `params` (θ* or an adapted φ) at `precision`; an LSTM
    /// starts from the zero state. Panics on bf16 without AMX, which config validation and the
    /// rollout command rule out.
    pub fn planning(&self, params: &Params<f32>, precision: Precision) -> Planning {
        match &self.net {
            Net::Mlp(m) => Planning::Mlp(Arc::new(
                MlpDynamics::with_precision(m, params, self.scaling(), precision).unwrap_or_else(|e| panic!("{e}")),
            )),
            Net::Lstm(l) => Planning::Lstm(
                LstmDynamics::with_precision(l, params, self.scaling(), precision).unwrap_or_else(|e| panic!("{e}")),
            ),
        }
    }
}

/// ψ initialized to α everywhere.
fn step_sizes(params: &Params<f32>, alpha: f32) -> Params<f32> {
    Params::new(
        params
            .names
            .iter()
            .zip(&params.vars)
            .map(|(n, v)| (n.clone(), Tensor::from_vec(vec![alpha; v.value().len()], v.shape())))
            .collect(),
    )
}

/// An architecture in words, for messages about checkpoints that do not fit.
pub fn describe(a: &Architecture) -> String {
    let blind = if a.blind.is_empty() {
        String::new()
    } else {
        format!(", blind to inputs {:?}", a.blind)
    };
    let context = if a.context > 0 {
        format!(", a {}-entry context", a.context)
    } else {
        String::new()
    };
    format!(
        "env {} with obs {}, act {}, {} hidden {:?}{blind}{context}",
        a.env,
        a.obs,
        a.act,
        if a.recurrent { "LSTM" } else { "MLP" },
        a.hidden
    )
}

#[cfg(test)]
mod tests;
