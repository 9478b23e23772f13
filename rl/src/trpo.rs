//! The vanilla policy gradient and TRPO (Schulman et al. 2015) as the thesis runs it: the
//! natural gradient by conjugate gradient on Fisher-vector products, scaled to the KL step, and a
//! backtracking line search on the surrogate and the KL. The Fisher-vector product is the exact
//! Hessian-vector product of the mean KL at the current parameters (second-order autodiff).

use crate::batch::Samples;
use crate::policy::GaussianMlp;
use crate::RlError;
use dynamics::{grad, Tensor, Var};

/// Parameters as one flat vector, and back.
pub fn flatten(vars: &[Var<f64>]) -> Vec<f64> {
    vars.iter().flat_map(|v| v.value().data().to_vec()).collect()
}

pub fn unflatten(like: &[Var<f64>], flat: &[f64]) -> Vec<Var<f64>> {
    let mut at = 0;
    like.iter()
        .map(|v| {
            let (r, c) = v.shape();
            let t = Tensor::from_vec(flat[at..at + r * c].to_vec(), (r, c));
            at += r * c;
            Var::param(t)
        })
        .collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The surrogate mean(π(a|s) / π_old(a|s) · A).
pub fn surrogate(policy: &GaussianMlp, params: &[Var<f64>], s: &Samples, old_log_prob: &Var<f64>) -> Var<f64> {
    policy
        .log_prob(params, &s.obs, &s.actions)
        .sub(old_log_prob)
        .exp()
        .mul(&s.advantages)
        .mean()
}

/// The Fisher matrix at `params`: the Hessian of a mean KL(π_params ‖ π(θ)) at θ = params. The
/// KL's gradient graph is built once; each product differentiates it again, exactly.
pub struct Fisher {
    params: Vec<Var<f64>>,
    kl_grad: Vec<Var<f64>>,
}

impl Fisher {
    /// The policy's Fisher on `obs`.
    pub fn new(policy: &GaussianMlp, params: &[Var<f64>], obs: &Var<f64>) -> Self {
        let (mean, log_std) = policy.forward(params, obs);
        Self::of(&policy.kl(params, obs, &mean.detach(), &log_std.detach()), params)
    }

    /// The Hessian of `kl` (built at `params`, zero there) with respect to `params`.
    pub fn of(kl: &Var<f64>, params: &[Var<f64>]) -> Self {
        Self {
            params: params.to_vec(),
            kl_grad: grad(kl, params, true),
        }
    }

    /// F v.
    pub fn product(&self, v: &[f64]) -> Vec<f64> {
        let vs = unflatten(&self.params, v);
        let gv = self
            .kl_grad
            .iter()
            .zip(&vs)
            .map(|(g, v)| g.mul(&Var::constant(v.value().clone())).sum())
            .reduce(|a, b| a.add(&b))
            .expect("parameters");
        flatten(&grad(&gv, &self.params, false))
    }
}

/// Solves `F x = g` by `iterations` of conjugate gradient (F symmetric positive semi-definite).
pub fn conjugate_gradient(fvp: impl Fn(&[f64]) -> Vec<f64>, g: &[f64], iterations: usize) -> Vec<f64> {
    let mut x = vec![0.0; g.len()];
    let mut r = g.to_vec();
    let mut p = g.to_vec();
    let mut rr = dot(&r, &r);
    for _ in 0..iterations {
        if rr < 1e-10 {
            break;
        }
        let fp = fvp(&p);
        let alpha = rr / dot(&p, &fp);
        x.iter_mut().zip(&p).for_each(|(x, p)| *x += alpha * p);
        r.iter_mut().zip(&fp).for_each(|(r, f)| *r -= alpha * f);
        let next = dot(&r, &r);
        p = r.iter().zip(&p).map(|(r, p)| r + next / rr * p).collect();
        rr = next;
    }
    x
}

/// TRPO's settings (the thesis: step size 0.05 for the comparison's MF rows, 0.01 in MAML's
/// meta-step).
#[derive(Clone, Copy, Debug)]
pub struct TrpoConfig {
    pub max_kl: f64,
    pub cg_iterations: usize,
    /// Fisher damping: (F + damping·I) keeps conjugate gradient well posed.
    pub damping: f64,
    pub backtracks: usize,
}

impl Default for TrpoConfig {
    fn default() -> Self {
        Self {
            max_kl: 0.01,
            cg_iterations: 10,
            damping: 1e-5,
            backtracks: 15,
        }
    }
}

/// What a TRPO step did.
#[derive(Clone, Debug, PartialEq)]
pub struct StepReport {
    pub surrogate_gain: f64,
    pub kl: f64,
    /// Line-search shrinks taken (0: the full step); `None`: no step was accepted.
    pub backtracks: Option<usize>,
}

/// One TRPO step from `params` on `s`; returns the new parameters (the old ones if the line
/// search accepts nothing).
pub fn trpo_step(
    policy: &GaussianMlp,
    params: &[Var<f64>],
    s: &Samples,
    cfg: &TrpoConfig,
) -> Result<(Vec<Var<f64>>, StepReport), RlError> {
    let old_log_prob = policy.log_prob(params, &s.obs, &s.actions).detach();
    let (old_mean, old_log_std) = {
        let (m, l) = policy.forward(params, &s.obs);
        (m.detach(), l.detach())
    };
    let fisher = Fisher::new(policy, params, &s.obs);
    trust_region_step(
        params,
        |p| surrogate(policy, p, s, &old_log_prob),
        |p| policy.kl(p, &s.obs, &old_mean, &old_log_std),
        |v| fisher.product(v),
        cfg,
    )
}

/// A trust-region step on any objective of the parameters: ascend `surrogate` along the natural
/// gradient (`fisher`: the products of the Hessian of `kl` at `params`, where `kl` is zero),
/// scaled so that the quadratic model of the KL is `max_kl`, and halve it until the surrogate
/// gains and `kl` is within bounds. TRPO is this on one batch; MAML's meta-step, on the
/// post-adaptation batches through the inner step.
pub fn trust_region_step(
    params: &[Var<f64>],
    surrogate: impl Fn(&[Var<f64>]) -> Var<f64>,
    kl: impl Fn(&[Var<f64>]) -> Var<f64>,
    fisher: impl Fn(&[f64]) -> Vec<f64>,
    cfg: &TrpoConfig,
) -> Result<(Vec<Var<f64>>, StepReport), RlError> {
    let before = surrogate(params);
    let g = flatten(&grad(&before, params, false));
    let before = before.item();
    if let Some(i) = g.iter().position(|x| !x.is_finite()) {
        return Err(RlError::Policy(format!(
            "the policy gradient's entry {i} is not finite"
        )));
    }
    let fvp = |v: &[f64]| {
        let mut f = fisher(v);
        f.iter_mut().zip(v).for_each(|(f, v)| *f += cfg.damping * v);
        f
    };
    let x = conjugate_gradient(fvp, &g, cfg.cg_iterations);
    let shs = dot(&x, &fvp(&x));
    let rejected = StepReport {
        surrogate_gain: 0.0,
        kl: 0.0,
        backtracks: None,
    };
    if shs <= 0.0 || !shs.is_finite() {
        return Ok((params.to_vec(), rejected));
    }
    let theta = flatten(params);
    let scale = (2.0 * cfg.max_kl / shs).sqrt();
    for k in 0..cfg.backtracks {
        let frac = 0.5f64.powi(k as i32) * scale;
        let candidate: Vec<f64> = theta.iter().zip(&x).map(|(t, d)| t + frac * d).collect();
        let new = unflatten(params, &candidate);
        let gain = surrogate(&new).item() - before;
        let kl = kl(&new).item();
        if gain > 0.0 && kl <= cfg.max_kl {
            return Ok((
                new,
                StepReport {
                    surrogate_gain: gain,
                    kl,
                    backtracks: Some(k),
                },
            ));
        }
    }
    Ok((params.to_vec(), rejected))
}
