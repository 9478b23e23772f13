//! Rewards computed from observations, so that a planner scores predicted states with exactly
//! the function the env scores real transitions with (reference/grbal.md §2.1).

use serde::Serialize;

/// A reward on (observation, agent action in [-1, 1], next observation).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Reward {
    /// Locomotion: `(next[x] − obs[x]) / dt − ctrl_cost·‖a‖² + alive`, with `x` the index of the
    /// torso centre of mass' x in the observation.
    Forward {
        x: usize,
        dt: f64,
        ctrl_cost: f64,
        alive: f64,
    },
    /// Reaching: `−‖next[offset..offset + 3]‖ − ctrl_cost·‖a‖²`, with those three entries the
    /// object-minus-target vector.
    Distance { offset: usize, ctrl_cost: f64 },
}

impl Reward {
    /// (progress, control, alive) parts; no allocation, shared by every entry point below.
    fn parts<T: Copy + Into<f64>>(&self, obs: &[T], action: &[T], next: &[T]) -> (f64, f64, f64) {
        let ctrl = |c: f64| -c * action.iter().map(|&a| a.into() * a.into()).sum::<f64>();
        match *self {
            Reward::Forward {
                x,
                dt,
                ctrl_cost,
                alive,
            } => ((next[x].into() - obs[x].into()) / dt, ctrl(ctrl_cost), alive),
            Reward::Distance { offset, ctrl_cost } => {
                let d = next[offset..offset + 3]
                    .iter()
                    .map(|&v| v.into() * v.into())
                    .sum::<f64>();
                (-d.sqrt(), ctrl(ctrl_cost), 0.0)
            }
        }
    }

    /// Each term by name (as the env's step info reports them); the reward is their sum.
    pub fn terms<T: Copy + Into<f64>>(&self, obs: &[T], action: &[T], next: &[T]) -> Vec<(&'static str, f64)> {
        let (progress, ctrl, alive) = self.parts(obs, action, next);
        match self {
            Reward::Forward { alive: a, .. } if *a != 0.0 => {
                vec![("forward", progress), ("ctrl", ctrl), ("alive", alive)]
            }
            Reward::Forward { .. } => vec![("forward", progress), ("ctrl", ctrl)],
            Reward::Distance { .. } => vec![("distance", progress), ("ctrl", ctrl)],
        }
    }

    /// The reward of one transition.
    pub fn reward<T: Copy + Into<f64>>(&self, obs: &[T], action: &[T], next: &[T]) -> f64 {
        let (progress, ctrl, alive) = self.parts(obs, action, next);
        progress + ctrl + alive
    }

    /// Rewards of a batch of transitions, row-major (`rows × obs_dim`, `rows × act_dim`), for
    /// planners. Allocation-free.
    pub fn batch(&self, obs: &[f32], actions: &[f32], next: &[f32], out: &mut [f32]) {
        let rows = out.len();
        assert!(
            rows > 0 && obs.len().is_multiple_of(rows) && actions.len().is_multiple_of(rows) && next.len() == obs.len()
        );
        let (od, ad) = (obs.len() / rows, actions.len() / rows);
        for (r, o) in out.iter_mut().enumerate() {
            *o = self.reward(row(obs, r, od), row(actions, r, ad), row(next, r, od)) as f32;
        }
    }
}

fn row(v: &[f32], r: usize, width: usize) -> &[f32] {
    &v[r * width..(r + 1) * width]
}
