//! PPO's clipped surrogate (Schulman et al. 2017), the first-order method most users reach for:
//! several epochs of Adam on minibatches of one batch, each step's ratio π/π_old clipped to
//! 1 ± ε so that no step moves far from the policy that sampled the batch. The advantages are
//! the batch's ([`crate::batch::samples`]: GAE over the linear feature baseline), not a learned
//! value function's.

use crate::batch::Samples;
use crate::policy::GaussianMlp;
use crate::RlError;
use dynamics::optim::clip_by_global_norm;
use dynamics::optim::Adam;
use dynamics::{grad, Params, Tensor, Var};
use rand::seq::SliceRandom;
use rand::Rng;

/// PPO's settings; the defaults are Stable-Baselines3's for continuous control.
#[derive(Clone, Copy, Debug)]
pub struct PpoConfig {
    /// ε of the clipped ratio.
    pub clip: f64,
    pub epochs: usize,
    pub minibatch: usize,
    pub lr: f64,
    /// The gradient's global norm is clipped to this.
    pub max_grad_norm: f64,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            clip: 0.2,
            epochs: 10,
            minibatch: 64,
            lr: 3e-4,
            max_grad_norm: 0.5,
        }
    }
}

/// What a PPO update did.
#[derive(Clone, Debug, PartialEq)]
pub struct PpoReport {
    /// The mean KL(π_old ‖ π) on the batch after the update.
    pub kl: f64,
    /// The fraction of the last epoch's samples whose ratio was clipped.
    pub clipped: f64,
}

/// The clipped surrogate mean(min(r A, clip(r, 1 − ε, 1 + ε) A)) on `s`, r = π / π_old, and the
/// fraction of its rows where the clip binds.
pub fn clipped_surrogate(
    policy: &GaussianMlp,
    params: &[Var<f64>],
    s: &Samples,
    old_log_prob: &Var<f64>,
    clip: f64,
) -> (Var<f64>, f64) {
    let ratio = policy.log_prob(params, &s.obs, &s.actions).sub(old_log_prob).exp();
    let plain = ratio.mul(&s.advantages);
    let clipped = ratio.clip(1.0 - clip, 1.0 + clip).mul(&s.advantages);
    // min(a, b) = (a + b − |a − b|) / 2.
    let diff = plain.sub(&clipped);
    let objective = plain.add(&clipped).sub(&diff.abs()).mul_scalar(0.5).mean();
    let binds = diff.value().data().iter().filter(|d| d.abs() > 0.0).count();
    (objective, binds as f64 / s.obs.shape().0 as f64)
}

/// `rows` of `s` (and of the old log-probabilities), as a minibatch.
fn rows(s: &Samples, old: &Var<f64>, rows: &[usize]) -> (Samples, Var<f64>) {
    let pick = |v: &Var<f64>| {
        let (_, cols) = v.shape();
        let data = v.value().data();
        let out: Vec<f64> = rows
            .iter()
            .flat_map(|&r| data[r * cols..(r + 1) * cols].iter().copied())
            .collect();
        Var::constant(Tensor::from_vec(out, (rows.len(), cols)))
    };
    (
        Samples {
            obs: pick(&s.obs),
            actions: pick(&s.actions),
            advantages: pick(&s.advantages),
        },
        pick(old),
    )
}

/// One PPO update of `params` on the batch `s`: `epochs` passes of Adam (`adam`, kept across
/// updates) over shuffled minibatches.
pub fn ppo_update(
    policy: &GaussianMlp,
    params: &[Var<f64>],
    s: &Samples,
    cfg: &PpoConfig,
    adam: &mut Adam<f64>,
    rng: &mut impl Rng,
) -> Result<(Vec<Var<f64>>, PpoReport), RlError> {
    let n = s.obs.shape().0;
    let old_log_prob = policy.log_prob(params, &s.obs, &s.actions).detach();
    let (old_mean, old_log_std) = {
        let _quiet = dynamics::no_grad();
        policy.forward(params, &s.obs)
    };
    let mut current = Params::new(
        params
            .iter()
            .enumerate()
            .map(|(i, p)| (format!("p{i:02}"), p.value().clone()))
            .collect(),
    );
    let mut order: Vec<usize> = (0..n).collect();
    let mut clipped = 0.0;
    for _ in 0..cfg.epochs {
        order.shuffle(rng);
        let (mut binds, mut seen) = (0.0, 0);
        for chunk in order.chunks(cfg.minibatch) {
            let (mb, old) = rows(s, &old_log_prob, chunk);
            let (objective, fraction) = clipped_surrogate(policy, &current.vars, &mb, &old, cfg.clip);
            let mut grads: Vec<Tensor<f64>> = grad(&objective.neg(), &current.vars, false)
                .iter()
                .map(|g| g.value().clone())
                .collect();
            if let Some(i) = grads.iter().flat_map(|g| g.data()).position(|x| !x.is_finite()) {
                return Err(RlError::Policy(format!("PPO: the gradient's entry {i} is not finite")));
            }
            clip_by_global_norm(&mut grads, cfg.max_grad_norm);
            adam.step(&mut current, &grads);
            binds += fraction * chunk.len() as f64;
            seen += chunk.len();
        }
        clipped = binds / seen as f64;
    }
    let kl = {
        let _quiet = dynamics::no_grad();
        policy.kl(&current.vars, &s.obs, &old_mean, &old_log_std).item()
    };
    Ok((current.vars, PpoReport { kl, clipped }))
}
