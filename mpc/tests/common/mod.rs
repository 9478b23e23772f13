//! Toy models for planner tests.

use mpc::BatchDynamics;

/// x' = x + gain·u (state and action of the same dimension). Optionally NaN when u[0] > `nan_above`.
pub struct Linear {
    pub dim: usize,
    pub gain: f32,
    pub nan_above: f32,
}

impl Linear {
    pub fn new(dim: usize, gain: f32) -> Self {
        Self {
            dim,
            gain,
            nan_above: f32::INFINITY,
        }
    }
}

impl BatchDynamics for Linear {
    type Workspace = ();
    fn state_dim(&self) -> usize {
        self.dim
    }
    fn action_dim(&self) -> usize {
        self.dim
    }
    fn workspace(&self, _rows: usize) {}
    fn predict(&self, _: &mut (), states: &[f32], actions: &[f32], next: &mut [f32]) {
        for ((n, s), a) in next
            .chunks_mut(self.dim)
            .zip(states.chunks(self.dim))
            .zip(actions.chunks(self.dim))
        {
            let bad = a[0] > self.nan_above;
            for i in 0..self.dim {
                n[i] = if bad { f32::NAN } else { s[i] + self.gain * a[i] };
            }
        }
    }
}

/// r = −‖x′ − goal‖²: the best first action moves straight to the goal.
pub fn goal_reward(goal: Vec<f32>) -> impl Fn(&[f32], &[f32], &[f32], &mut [f32]) + Sync {
    move |_s: &[f32], _a: &[f32], next: &[f32], out: &mut [f32]| {
        let d = goal.len();
        for (o, n) in out.iter_mut().zip(next.chunks(d)) {
            *o = -n.iter().zip(&goal).map(|(x, g)| (x - g) * (x - g)).sum::<f32>();
        }
    }
}
