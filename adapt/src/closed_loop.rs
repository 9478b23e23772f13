//! The closed loop (Algorithm 8): at every step adapt from θ* on the newest M transitions
//! (including the one just observed), plan with the adapted model, filter, act; record what
//! happened, how long each part took, and the K-step model error before and after adaptation.
//! MPC on the true model runs in the same loop, so filter, records and timing apply to every method.

use crate::config::{Config, FilterConfig, RuleConfig};
use crate::data::{Batch, Path};
use crate::learner::Learner;
use crate::model::{Planning, PlanningWorkspace};
use crate::oracle::TrueDynamics;
use dynamics::infer::Precision;
use envs::{Env, EnvError};
use mpc::{BatchDynamics, CommandFilter, Limits, Planner, PlannerKind, QpConfig};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::collections::VecDeque;
use std::sync::Arc;
use std::time::Instant;

/// Settings of one closed-loop rollout.
#[derive(Clone, Debug, serde::Serialize)]
pub struct LoopConfig {
    pub steps: usize,
    pub candidates: usize,
    pub horizon: usize,
    /// Transitions the update rule adapts on (M).
    pub window: usize,
    /// K of the K-step model error (0: not computed, as in training rollouts).
    pub error_horizon: usize,
    pub seed: u64,
    /// Arithmetic of the planning models (their K-step errors use the same models).
    pub precision: Precision,
    pub planner: PlannerKind,
    /// Refine every plan with the QP.
    pub refine: bool,
    /// Jerk limits of the command filter (none: a pass-through).
    pub filter: Option<FilterConfig>,
}

impl LoopConfig {
    /// A training rollout: `cfg`'s planner at its training budget, window and precision, for
    /// `steps` steps from `seed`, without K-step errors.
    pub fn training(cfg: &Config, steps: usize, seed: u64) -> Self {
        Self {
            steps,
            candidates: cfg.mpc.candidates,
            horizon: cfg.mpc.horizon,
            window: cfg.train.m,
            error_horizon: 0,
            seed,
            precision: cfg.mpc.precision.on_this_cpu(),
            planner: cfg.mpc.planner,
            refine: cfg.mpc.refine,
            filter: cfg.mpc.filter.clone(),
        }
    }

    /// A test rollout: the planner at the test budget (`eval.candidates` × `eval.horizon`), with
    /// K-step errors over `eval.error_horizon`.
    pub fn test(cfg: &Config, steps: usize, seed: u64) -> Self {
        let (candidates, horizon) = cfg.test_budget();
        Self {
            candidates,
            horizon,
            error_horizon: cfg.eval.error_horizon,
            ..Self::training(cfg, steps, seed)
        }
    }

    /// The planner, seeded for this rollout.
    pub fn planner<D: BatchDynamics + 'static, R: mpc::BatchReward + 'static>(
        &self,
        action_dim: usize,
    ) -> Box<dyn Planner<D, R>> {
        let refine = self.refine.then(QpConfig::default);
        self.planner
            .build(self.candidates, self.horizon, action_dim, self.seed, refine)
    }

    /// The command filter at the env's control period (a pass-through without limits).
    pub fn command_filter(&self, action_dim: usize, dt: f64) -> CommandFilter {
        match &self.filter {
            None => CommandFilter::pass_through(action_dim),
            Some(f) => CommandFilter::new(
                action_dim,
                dt,
                Limits::uniform(action_dim, f.velocity, f.acceleration, f.jerk),
            )
            .expect("limits validated with the config"),
        }
    }
}

/// One control step.
#[derive(Clone, Debug)]
pub struct StepRecord {
    pub t: usize,
    pub obs: Vec<f64>,
    pub action: Vec<f64>,
    pub reward: f64,
    pub reward_terms: Vec<(&'static str, f64)>,
    /// K-step normalized error of θ* and of φ_t from s_t (filled in K steps later; `None` for
    /// the last K steps).
    pub pre_error: Option<f64>,
    pub post_error: Option<f64>,
    pub adapt_ms: f64,
    pub plan_ms: f64,
    pub env_ms: f64,
    /// The perturbation that took effect at this step.
    pub event: Option<String>,
    /// Planner candidates whose prediction was not finite.
    pub dropped: usize,
}

pub struct Rollout {
    pub records: Vec<StepRecord>,
    pub path: Path,
    pub total_return: f64,
    pub error_horizon: usize,
}

/// The median (the upper one of an even count), `None` for no values.
pub fn median(v: impl Iterator<Item = f64>) -> Option<f64> {
    let mut v: Vec<f64> = v.collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

impl Rollout {
    pub fn pre_error_median(&self) -> Option<f64> {
        median(self.records.iter().filter_map(|r| r.pre_error))
    }

    pub fn post_error_median(&self) -> Option<f64> {
        median(self.records.iter().filter_map(|r| r.post_error))
    }

    pub fn dropped(&self) -> usize {
        self.records.iter().map(|r| r.dropped).sum()
    }
}

/// The newest `m` transitions of `path` (fewer at the start of a rollout).
fn recent(path: &Path, m: usize, obs: usize, act: usize) -> Batch {
    let t = path.len(act);
    let start = t.saturating_sub(m);
    path.transitions(start, t - start, obs, act)
}

/// mean over dims of ((ŝ_{t+K} − s_{t+K}) / σ_s)², rolling `model` open-loop from s_t with the
/// executed actions.
pub(crate) fn k_step_error(
    model: &Planning,
    ws: &mut PlanningWorkspace,
    path: &Path,
    t: usize,
    k: usize,
    std: &[f64],
) -> f64 {
    model.begin(ws);
    let (o, a) = (model.state_dim(), model.action_dim());
    let mut s: Vec<f32> = path.obs[t * o..(t + 1) * o].iter().map(|&v| v as f32).collect();
    let (mut next, mut act) = (vec![0.0f32; o], vec![0.0f32; a]);
    for i in t..t + k {
        act.iter_mut()
            .zip(&path.act[i * a..(i + 1) * a])
            .for_each(|(d, &v)| *d = v as f32);
        model.predict(ws, &s, &act, &mut next);
        std::mem::swap(&mut s, &mut next);
    }
    let target = &path.obs[(t + k) * o..(t + k + 1) * o];
    s.iter()
        .zip(target)
        .zip(std)
        .map(|((p, y), sd)| ((*p as f64 - y) / sd).powi(2))
        .sum::<f64>()
        / o as f64
}

/// The env's reward as planners take it: a batch of predicted transitions.
pub fn planner_reward(env: &Env) -> impl Fn(&[f32], &[f32], &[f32], &mut [f32]) + Sync {
    let reward = env.reward_fn();
    move |s, a, n, out| reward.batch(s, a, n, out)
}

/// What plans the steps of a closed loop.
#[derive(Clone, Copy)]
pub enum Controller<'a> {
    /// Learned models — one, or an ensemble of MLPs whose predictions are averaged — adapted by
    /// `rule` at every step from θ* on the newest window (the K-step errors are in the first
    /// member's units).
    Learned {
        members: &'a [Learner],
        rule: &'a RuleConfig,
    },
    /// MPC with the true MuJoCo model, the env's own model and state at every step (the thesis'
    /// reference row); it measures no model error.
    TrueModel,
}

/// The learned side of a loop: θ*'s planning model, a workspace for the K-step errors, and
/// the adapted models of the last K steps (each step's error is measured K steps later).
struct Learned<'a> {
    members: &'a [Learner],
    rule: &'a RuleConfig,
    prior: Planning,
    ws: PlanningWorkspace,
    recent: VecDeque<Planning>,
}

impl Learned<'_> {
    /// The model to plan with after adapting on `window`, each member as its update rule says
    /// (MB: θ* itself, shared, no copy; MB+DE, GBAC: gradient steps; RBAC: the LSTM's state run
    /// over the window from zero, as it was trained).
    fn adapted(&mut self, window: &Batch, precision: Precision) -> Planning {
        let mut models = Vec::with_capacity(self.members.len());
        for l in self.members {
            let rule = l.update_rule(self.rule.kind);
            match rule.adapted(l, self.rule, window, precision, &self.prior, &mut self.ws) {
                Some(m) => models.push(m),
                None => return self.prior.clone(),
            }
        }
        Planning::ensemble(models)
    }
}

/// Runs one closed-loop rollout on `env` (its schedule already set), from `reset(seed)`, planned
/// by `controller`: at every step the model (adapted, or the true one), a plan, the command
/// filter, the step; the records, timings and (learned models) K-step errors of each. The planner
/// keeps its warm start (iCEM, MPPI) from step to step. `on_step(t, env)` sees the env after each
/// step (progress bars, snapshots for videos).
pub fn run(
    controller: Controller,
    env: &mut Env,
    cfg: &LoopConfig,
    mut on_step: impl FnMut(usize, &Env),
) -> Result<Rollout, EnvError> {
    let (o, a) = (env.obs_dim(), env.act_dim());
    let reward = planner_reward(env);
    let mut planner = cfg.planner(a);
    let mut filter = cfg.command_filter(a, env.dt());
    let mut learned = match controller {
        Controller::Learned { members, rule } => {
            let prior = Planning::ensemble(members.iter().map(|l| l.planning(&l.params, cfg.precision)).collect());
            Some(Learned {
                members,
                rule,
                ws: prior.workspace(1),
                prior,
                recent: VecDeque::with_capacity(cfg.error_horizon + 1),
            })
        }
        Controller::TrueModel => None,
    };
    let k = if learned.is_some() { cfg.error_horizon } else { 0 };
    let mut path = Path {
        obs: env.reset(cfg.seed)?,
        act: vec![],
    };
    filter.reset();
    let mut records: Vec<StepRecord> = Vec::with_capacity(cfg.steps);
    let mut total = 0.0;
    for t in 0..cfg.steps {
        let clock = Instant::now();
        let model = match &mut learned {
            Some(l) => l.adapted(&recent(&path, cfg.window, o, a), cfg.precision),
            // The env's model as it is now (a perturbation included), from its current state.
            None => Planning::True(Arc::new(TrueDynamics::new(env))),
        };
        let adapt_ms = clock.elapsed().as_secs_f64() * 1e3;
        let clock = Instant::now();
        let state: Vec<f32> = path.obs[t * o..(t + 1) * o].iter().map(|&v| v as f32).collect();
        let plan = planner.plan(&model, &reward, &state);
        let dropped = plan.dropped;
        let command = filter.filter(plan.action).expect("actions in [-1, 1]").to_vec();
        let plan_ms = clock.elapsed().as_secs_f64() * 1e3;
        let clock = Instant::now();
        let action: Vec<f64> = command.iter().map(|&v| v as f64).collect();
        let step = env.step(&action)?;
        let env_ms = clock.elapsed().as_secs_f64() * 1e3;
        total += step.reward;
        records.push(StepRecord {
            t,
            obs: path.obs[t * o..(t + 1) * o].to_vec(),
            action: action.clone(),
            reward: step.reward,
            reward_terms: step.info.reward_terms,
            pre_error: None,
            post_error: None,
            adapt_ms,
            plan_ms,
            env_ms,
            event: step.info.event.map(|p| p.describe()),
            dropped,
        });
        path.act.extend(&action);
        path.obs.extend(&step.obs);
        if let Some(l) = learned.as_mut().filter(|_| k > 0) {
            if l.recent.len() == k {
                l.recent.pop_front();
            }
            l.recent.push_back(model);
            if t + 1 >= k {
                let first = t + 1 - k;
                let std = &l.members[0].norms.obs.std;
                records[first].pre_error = Some(k_step_error(&l.prior, &mut l.ws, &path, first, k, std));
                records[first].post_error = Some(k_step_error(&l.recent[0], &mut l.ws, &path, first, k, std));
            }
        }
        on_step(t, env);
    }
    Ok(Rollout {
        records,
        path,
        total_return: total,
        error_horizon: k,
    })
}

/// A rollout of uniformly random actions in [-1, 1] (meta-training's iteration 0), and its return.
pub fn random_path(env: &mut Env, steps: usize, seed: u64) -> Result<(Path, f64), EnvError> {
    let mut rng = StdRng::seed_from_u64(crate::seeds::random_actions(seed));
    let mut path = Path {
        obs: env.reset(seed)?,
        act: vec![],
    };
    let mut total = 0.0;
    for _ in 0..steps {
        let action: Vec<f64> = (0..env.act_dim()).map(|_| rng.random_range(-1.0..=1.0)).collect();
        let step = env.step(&action)?;
        total += step.reward;
        path.act.extend(&action);
        path.obs.extend(&step.obs);
    }
    Ok((path, total))
}
