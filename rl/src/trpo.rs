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

/// The policy gradient at `params` (the surrogate's gradient there), flat.
pub fn policy_gradient(policy: &GaussianMlp, params: &[Var<f64>], s: &Samples) -> Vec<f64> {
    let old = policy.log_prob(params, &s.obs, &s.actions).detach();
    let g = grad(&surrogate(policy, params, s, &old), params, false);
    flatten(&g)
}

/// The Fisher matrix of the policy at `params` on `obs`: the Hessian of the mean
/// KL(π_params ‖ π) at π = π_params. The KL's gradient graph is built once; each product
/// differentiates it again, exactly.
pub struct Fisher {
    params: Vec<Var<f64>>,
    kl_grad: Vec<Var<f64>>,
}

impl Fisher {
    pub fn new(policy: &GaussianMlp, params: &[Var<f64>], obs: &Var<f64>) -> Self {
        let (mean, log_std) = policy.forward(params, obs);
        let kl = policy.kl(params, obs, &mean.detach(), &log_std.detach());
        Self {
            params: params.to_vec(),
            kl_grad: grad(&kl, params, true),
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
    let g = policy_gradient(policy, params, s);
    if let Some(i) = g.iter().position(|x| !x.is_finite()) {
        return Err(RlError::Policy(format!(
            "the policy gradient's entry {i} is not finite"
        )));
    }
    let fisher = Fisher::new(policy, params, &s.obs);
    let fvp = |v: &[f64]| {
        let mut f = fisher.product(v);
        f.iter_mut().zip(v).for_each(|(f, v)| *f += cfg.damping * v);
        f
    };
    let x = conjugate_gradient(fvp, &g, cfg.cg_iterations);
    let shs = dot(&x, &fvp(&x));
    let theta = flatten(params);
    let before = surrogate(policy, params, s, &old_log_prob).item();
    if shs <= 0.0 || !shs.is_finite() {
        return Ok((
            params.to_vec(),
            StepReport {
                surrogate_gain: 0.0,
                kl: 0.0,
                backtracks: None,
            },
        ));
    }
    let scale = (2.0 * cfg.max_kl / shs).sqrt();
    for k in 0..cfg.backtracks {
        let frac = 0.5f64.powi(k as i32) * scale;
        let candidate: Vec<f64> = theta.iter().zip(&x).map(|(t, d)| t + frac * d).collect();
        let new = unflatten(params, &candidate);
        let _quiet = dynamics::no_grad();
        let gain = surrogate(policy, &new, s, &old_log_prob).item() - before;
        let kl = policy.kl(&new, &s.obs, &old_mean, &old_log_std).item();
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
    Ok((
        params.to_vec(),
        StepReport {
            surrogate_gain: 0.0,
            kl: 0.0,
            backtracks: None,
        },
    ))
}
