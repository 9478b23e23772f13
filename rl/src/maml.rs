//! MAML for reinforcement learning (thesis §4.6.3 and A.7.2; Finn et al. 2017): a policy whose
//! parameters θ are trained so that one vanilla-policy-gradient step on a few episodes of a new
//! task, θ' = θ + α ∇θ J_task(θ), does well on that task. The meta-step is TRPO on the
//! post-adaptation batches as a function of θ, through the inner step: its gradient needs the
//! inner gradient's derivative (second order) and its Fisher-vector products one order more,
//! which the autodiff core computes exactly (the thesis' code used finite differences here).
//!
//! The baselines of the thesis' Figures 5 and 6 are here too: a policy pretrained by TRPO on all
//! tasks at once ([`multitask_iteration`]), a random initialization, and the goal-aware oracle
//! (the same multi-task TRPO with the task in the observation, see [`crate::nav::Nav::oracle`]).
//! Each is evaluated by [`adaptation_curve`]: the return before and after each of a few
//! policy-gradient steps on a held-out task.

use crate::batch::{mean_return, sample_episodes, samples, Samples};
use crate::policy::GaussianMlp;
use crate::trpo::{flatten, surrogate, trust_region_step, unflatten, Fisher, StepReport, TrpoConfig};
use crate::{Env, RlError};
use dynamics::{grad, Var};
use rand::Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// How the meta-gradient treats the inner step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Order {
    /// Through the inner gradient (MAML).
    #[default]
    Second,
    /// The inner gradient as a constant (first-order MAML): the meta-gradient is the
    /// post-adaptation gradient, taken at θ'.
    First,
}

/// MAML's settings; the defaults are the thesis' for 2D navigation (A.7.2, and cbfinn/maml_rl's
/// `maml_trpo_point.py`).
#[derive(Clone, Copy, Debug)]
pub struct MamlConfig {
    /// α of the inner step (0.1).
    pub inner_lr: f64,
    /// Episodes per task for the inner step and again for the meta-step (20).
    pub episodes: usize,
    pub gamma: f64,
    /// GAE's λ (1: the discounted return minus the baseline, as rllab's default).
    pub lambda: f64,
    /// The meta-step's trust region (KL 0.01).
    pub trpo: TrpoConfig,
    pub order: Order,
}

impl Default for MamlConfig {
    fn default() -> Self {
        Self {
            inner_lr: 0.1,
            episodes: 20,
            gamma: 0.99,
            lambda: 1.0,
            trpo: TrpoConfig::default(),
            order: Order::Second,
        }
    }
}

/// The inner step's objective, mean(log π(a|s) · A): its gradient is REINFORCE's with the
/// batch's advantages.
pub fn vpg_objective(policy: &GaussianMlp, params: &[Var<f64>], s: &Samples) -> Var<f64> {
    policy.log_prob(params, &s.obs, &s.actions).mul(&s.advantages).mean()
}

/// θ + lr ∇θ J(θ) on `s`, as a function of `params` that a meta-gradient can differentiate
/// (exactly with [`Order::Second`], with the inner gradient held constant with [`Order::First`]).
pub fn adapt(policy: &GaussianMlp, params: &[Var<f64>], s: &Samples, lr: f64, order: Order) -> Vec<Var<f64>> {
    let g = grad(&vpg_objective(policy, params, s), params, order == Order::Second);
    params
        .iter()
        .zip(g)
        .map(|(p, g)| match order {
            Order::Second => p.add(&g.mul_scalar(lr)),
            Order::First => p.add(&Var::constant(g.value().map(|x| lr * x))),
        })
        .collect()
}

/// Parameters as fresh leaves (an adapted policy to sample from or to step again).
pub fn leaves(params: &[Var<f64>]) -> Vec<Var<f64>> {
    params.iter().map(|p| Var::param(p.value().clone())).collect()
}

/// The Fisher of the meta-step's KL at the sampling point: per task J F' J, with F' the adapted
/// policy's Fisher on its batch and J = ∂θ'/∂θ = I + α ∇²J_task(θ) (symmetric). That is the KL's
/// exact Hessian there, because the KL's gradient with respect to θ' is zero where it was
/// sampled; it needs two inner Hessian-vector products and one Fisher product per task instead
/// of differentiating the KL three times.
pub struct MetaFisher {
    params: Vec<Var<f64>>,
    /// Per task: the inner gradient at θ (with its graph, for J v) and F'.
    tasks: Vec<(Option<Vec<Var<f64>>>, Fisher)>,
    inner_lr: f64,
}

impl MetaFisher {
    pub fn new(policy: &GaussianMlp, params: &[Var<f64>], batches: &[TaskBatch], cfg: &MamlConfig) -> Self {
        let tasks = batches
            .iter()
            .map(|b| {
                let inner =
                    (cfg.order == Order::Second).then(|| grad(&vpg_objective(policy, params, &b.pre), params, true));
                (inner, Fisher::new(policy, &b.adapted, &b.post.obs))
            })
            .collect();
        Self {
            params: params.to_vec(),
            tasks,
            inner_lr: cfg.inner_lr,
        }
    }

    /// The mean over tasks of J F' J v (the tasks in parallel).
    pub fn product(&self, v: &[f64]) -> Vec<f64> {
        let per_task: Vec<Vec<f64>> = self
            .tasks
            .par_iter()
            .map(|(inner, fisher)| {
                let jacobian = |u: &[f64]| match inner {
                    None => u.to_vec(),
                    Some(g) => {
                        let us = unflatten(&self.params, u);
                        let gu = g
                            .iter()
                            .zip(&us)
                            .map(|(g, u)| g.mul(&Var::constant(u.value().clone())).sum())
                            .reduce(|a, b| a.add(&b))
                            .expect("parameters");
                        let hu = flatten(&grad(&gu, &self.params, false));
                        u.iter().zip(hu).map(|(u, h)| u + self.inner_lr * h).collect()
                    }
                };
                jacobian(&fisher.product(&jacobian(v)))
            })
            .collect();
        let n = self.tasks.len() as f64;
        (0..v.len())
            .map(|i| per_task.iter().map(|p| p[i]).sum::<f64>() / n)
            .collect()
    }
}

/// One task's batches for the meta-step: the episodes of θ (for the inner step) and those of
/// the adapted θ' with θ'’s log-probabilities and distribution as sampled.
pub struct TaskBatch {
    pub pre: Samples,
    pub post: Samples,
    old_log_prob: Var<f64>,
    old_mean: Var<f64>,
    old_log_std: Var<f64>,
    /// θ' as sampled, as leaves.
    adapted: Vec<Var<f64>>,
    pub pre_return: f64,
    pub post_return: f64,
}

impl TaskBatch {
    /// Samples `cfg.episodes` episodes of `task` with `params`, adapts, samples as many again.
    pub fn sample<E: Env + Clone>(
        task: &E,
        policy: &GaussianMlp,
        params: &[Var<f64>],
        cfg: &MamlConfig,
        rng: &mut impl Rng,
    ) -> Result<Self, RlError> {
        let pre_episodes = sample_episodes(task, cfg.episodes, policy, params, rng)?;
        let pre = samples(&pre_episodes, cfg.gamma, cfg.lambda)?;
        let adapted = leaves(&adapt(policy, params, &pre, cfg.inner_lr, Order::First));
        let post_episodes = sample_episodes(task, cfg.episodes, policy, &adapted, rng)?;
        let post = samples(&post_episodes, cfg.gamma, cfg.lambda)?;
        let _quiet = dynamics::no_grad();
        let old_log_prob = policy.log_prob(&adapted, &post.obs, &post.actions);
        let (old_mean, old_log_std) = policy.forward(&adapted, &post.obs);
        Ok(Self {
            pre,
            post,
            old_log_prob,
            old_mean,
            old_log_std,
            adapted,
            pre_return: mean_return(&pre_episodes),
            post_return: mean_return(&post_episodes),
        })
    }
}

/// The meta-objective at `params`: the mean over tasks of the post-adaptation surrogate, each
/// through its task's inner step.
pub fn meta_surrogate(policy: &GaussianMlp, params: &[Var<f64>], batches: &[TaskBatch], cfg: &MamlConfig) -> Var<f64> {
    mean_over(batches, |b| {
        let adapted = adapt(policy, params, &b.pre, cfg.inner_lr, cfg.order);
        surrogate(policy, &adapted, &b.post, &b.old_log_prob)
    })
}

/// The meta-step's constraint: the mean over tasks of KL(θ'_sampled ‖ θ'(params)) on the
/// post-adaptation observations.
pub fn meta_kl(policy: &GaussianMlp, params: &[Var<f64>], batches: &[TaskBatch], cfg: &MamlConfig) -> Var<f64> {
    mean_over(batches, |b| {
        let adapted = adapt(policy, params, &b.pre, cfg.inner_lr, cfg.order);
        policy.kl(&adapted, &b.post.obs, &b.old_mean, &b.old_log_std)
    })
}

fn mean_over<B>(items: &[B], f: impl Fn(&B) -> Var<f64>) -> Var<f64> {
    items
        .iter()
        .map(f)
        .reduce(|a, b| a.add(&b))
        .expect("at least one task")
        .mul_scalar(1.0 / items.len() as f64)
}

/// What one training iteration did, a line of a learning curve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IterationReport {
    /// The mean return of the tasks' episodes before adaptation (multi-task TRPO: its only batch).
    pub pre_return: f64,
    /// After the inner step (MAML only).
    pub post_return: Option<f64>,
    pub kl: f64,
    /// Line-search halvings of the accepted step; `None`: no step was accepted.
    pub backtracks: Option<usize>,
}

/// One MAML meta-iteration on `tasks` (the meta-batch).
pub fn meta_iteration<E: Env + Clone>(
    tasks: &[E],
    policy: &GaussianMlp,
    params: &[Var<f64>],
    cfg: &MamlConfig,
    rng: &mut impl Rng,
) -> Result<(Vec<Var<f64>>, IterationReport), RlError> {
    let batches = tasks
        .iter()
        .map(|t| TaskBatch::sample(t, policy, params, cfg, rng))
        .collect::<Result<Vec<_>, _>>()?;
    let fisher = MetaFisher::new(policy, params, &batches, cfg);
    let (next, step) = trust_region_step(
        params,
        |p| meta_surrogate(policy, p, &batches, cfg),
        |p| meta_kl(policy, p, &batches, cfg),
        |v| fisher.product(v),
        &cfg.trpo,
    )?;
    let mean = |f: fn(&TaskBatch) -> f64| batches.iter().map(f).sum::<f64>() / batches.len() as f64;
    Ok((
        next,
        report(mean(|b| b.pre_return), Some(mean(|b| b.post_return)), &step),
    ))
}

fn report(pre_return: f64, post_return: Option<f64>, step: &StepReport) -> IterationReport {
    IterationReport {
        pre_return,
        post_return,
        kl: step.kl,
        backtracks: step.backtracks,
    }
}

/// One TRPO step of a single policy on all of `tasks` at once (`episodes` each; advantages per
/// task): the thesis' "pretrained" baseline, and with the task in the observation its oracle.
pub fn multitask_iteration<E: Env + Clone>(
    tasks: &[E],
    policy: &GaussianMlp,
    params: &[Var<f64>],
    cfg: &MamlConfig,
    rng: &mut impl Rng,
) -> Result<(Vec<Var<f64>>, IterationReport), RlError> {
    let mut returns = 0.0;
    let mut batches = vec![];
    for task in tasks {
        let episodes = sample_episodes(task, cfg.episodes, policy, params, rng)?;
        returns += mean_return(&episodes);
        let s = samples(&episodes, cfg.gamma, cfg.lambda)?;
        let _quiet = dynamics::no_grad();
        let old_log_prob = policy.log_prob(params, &s.obs, &s.actions);
        let (old_mean, old_log_std) = policy.forward(params, &s.obs);
        batches.push((s, old_log_prob, old_mean, old_log_std));
    }
    let fishers: Vec<Fisher> = batches
        .iter()
        .map(|(s, ..)| Fisher::new(policy, params, &s.obs))
        .collect();
    let (next, step) = trust_region_step(
        params,
        |p| mean_over(&batches, |(s, lp, _, _)| surrogate(policy, p, s, lp)),
        |p| mean_over(&batches, |(s, _, m, l)| policy.kl(p, &s.obs, m, l)),
        |v| {
            let mut sum = vec![0.0; v.len()];
            for f in &fishers {
                sum.iter_mut().zip(f.product(v)).for_each(|(s, p)| *s += p);
            }
            sum.iter().map(|s| s / fishers.len() as f64).collect()
        },
        &cfg.trpo,
    )?;
    Ok((next, report(returns / tasks.len() as f64, None, &step)))
}

/// The mean return of `episodes` episodes on `task` before and after each vanilla
/// policy-gradient step of size `lrs[k]` (each step on the episodes just sampled): the curves of
/// the thesis' Figures 5 and 6, `lrs.len() + 1` points.
#[allow(clippy::too_many_arguments)]
pub fn adaptation_curve<E: Env + Clone>(
    task: &E,
    policy: &GaussianMlp,
    params: &[Var<f64>],
    lrs: &[f64],
    episodes: usize,
    gamma: f64,
    lambda: f64,
    rng: &mut impl Rng,
) -> Result<Vec<f64>, RlError> {
    let mut params = leaves(params);
    let mut curve = vec![];
    for k in 0..=lrs.len() {
        let batch = sample_episodes(task, episodes, policy, &params, rng)?;
        curve.push(mean_return(&batch));
        if let Some(&lr) = lrs.get(k) {
            let s = samples(&batch, gamma, lambda)?;
            params = leaves(&adapt(policy, &params, &s, lr, Order::First));
        }
    }
    Ok(curve)
}
