//! Planners over a batched model and a batched reward; knows neither environments nor networks.
//! Owns: the `BatchDynamics`/`BatchReward`/`Planner` traits, the parallel candidate evaluator,
//! random shooting, CEM/iCEM, MPPI, Clarabel QP refinement and the rsruckig command filter.

pub mod cem;
mod choice;
pub mod filter;
pub mod mppi;
mod noise;
pub mod qp;
pub mod rollout;
pub mod shooting;

/// The thesis' planner budgets (candidate sequences, horizon): the presets' values, and the
/// defaults of every tool that plans without a config (`limber bench`, Python's `Planner`).
pub mod budget {
    /// Training rollouts (thesis B.1: n_A × H = 1000 × 10).
    pub const TRAINING: (usize, usize) = (1000, 10);
    /// Test rollouts (2500 × 15).
    pub const TEST: (usize, usize) = (2500, 15);
}

pub use cem::{Cem, CemConfig, Icem};
pub use choice::PlannerKind;
pub use filter::{CommandFilter, Limits};
pub use mppi::{Mppi, MppiConfig};
pub use qp::{QpConfig, Refined};
pub use rollout::Evaluator;
pub use shooting::RandomShooting;

/// A model that predicts next states for a batch of (state, action) rows. Implementations keep
/// every buffer in a per-thread [`Workspace`](BatchDynamics::Workspace), so planning allocates
/// nothing after warm-up.
pub trait BatchDynamics: Sync {
    /// Per-thread scratch (and, for recurrent models, per-row hidden state).
    type Workspace: Send;

    fn state_dim(&self) -> usize;
    fn action_dim(&self) -> usize;

    /// A workspace for batches of up to `rows` rows (allocates; made once per thread and chunk).
    fn workspace(&self, rows: usize) -> Self::Workspace;

    /// Called before rolling a batch of sequences from the current state: recurrent models load
    /// their current hidden state into every row.
    fn begin(&self, _ws: &mut Self::Workspace) {}

    /// `next` (rows × S) from `states` (rows × S) and `actions` (rows × A), row-major.
    fn predict(&self, ws: &mut Self::Workspace, states: &[f32], actions: &[f32], next: &mut [f32]);

    /// Exact Jacobians of one step, `d_state` (S × S, ∂next_i/∂state_j) and `d_action` (S × A),
    /// if the model has them; `false` makes the caller use central differences of `predict`.
    fn jacobians(
        &self,
        _ws: &mut Self::Workspace,
        _state: &[f32],
        _action: &[f32],
        _d_state: &mut [f32],
        _d_action: &mut [f32],
    ) -> bool {
        false
    }

    /// Floating-point operations per predicted row (for GFLOP/s reports; 0 if unknown).
    fn flops_per_row(&self) -> f64 {
        0.0
    }
}

/// Rewards for a batch of transitions: `out[r] = r(states[r], actions[r], next[r])`.
pub trait BatchReward: Sync {
    fn reward(&self, states: &[f32], actions: &[f32], next: &[f32], out: &mut [f32]);
}

impl<F: Fn(&[f32], &[f32], &[f32], &mut [f32]) + Sync> BatchReward for F {
    fn reward(&self, states: &[f32], actions: &[f32], next: &[f32], out: &mut [f32]) {
        self(states, actions, next, out)
    }
}

/// The result of one plan.
#[derive(Debug)]
pub struct Plan<'a> {
    /// The action to execute now (A), in [-1, 1].
    pub action: &'a [f32],
    /// The planned sequence (H × A) the action starts.
    pub sequence: &'a [f32],
    /// The model's predicted return of `sequence`.
    pub predicted_return: f32,
    /// Candidates whose predicted return was NaN or infinite, dropped from the selection.
    pub dropped: usize,
    /// Candidate sequences the model rolled out.
    pub evaluated: usize,
}

/// Chooses an action from the current state, re-planned at every control step.
pub trait Planner<D: BatchDynamics, R: BatchReward> {
    fn plan(&mut self, model: &D, reward: &R, state: &[f32]) -> Plan<'_>;

    /// Forgets warm starts (a new episode).
    fn reset(&mut self) {}

    /// Model evaluations (candidate sequences) per plan, for equal-budget comparisons.
    fn budget(&self) -> usize;
}

impl<D: BatchDynamics, R: BatchReward, P: Planner<D, R> + ?Sized> Planner<D, R> for Box<P> {
    fn plan(&mut self, model: &D, reward: &R, state: &[f32]) -> Plan<'_> {
        (**self).plan(model, reward, state)
    }

    fn reset(&mut self) {
        (**self).reset()
    }

    fn budget(&self) -> usize {
        (**self).budget()
    }
}
