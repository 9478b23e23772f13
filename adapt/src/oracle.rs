//! The true dynamics as a planning model: MPC with the real MuJoCo simulation (the thesis'
//! "MPC with the true model" reference row). Each candidate row carries its own f64 physics state
//! in the workspace, loaded from the env's saved state at the start of every rollout, so
//! predictions are the simulator's own, not an f32 round trip.

use envs::{Env, EnvState, TrueModel, TrueSim};
use mpc::BatchDynamics;

pub struct TrueDynamics {
    model: TrueModel,
    start: Vec<f64>,
}

pub struct TrueWorkspace {
    sim: TrueSim,
    physics: Vec<f64>,
    obs: Vec<f64>,
}

impl TrueDynamics {
    /// The env's model as it is now (perturbation included), starting from its current state.
    pub fn new(env: &Env) -> Self {
        let model = TrueModel::new(env);
        Self {
            start: env.save_state().physics().to_vec(),
            model,
        }
    }

    /// Plans start from this state from now on (call after every real step).
    pub fn set_state(&mut self, state: &EnvState) {
        self.start.copy_from_slice(state.physics());
    }
}

impl BatchDynamics for TrueDynamics {
    type Workspace = TrueWorkspace;

    fn state_dim(&self) -> usize {
        self.model.obs_dim()
    }

    fn action_dim(&self) -> usize {
        self.model.act_dim()
    }

    fn workspace(&self, rows: usize) -> TrueWorkspace {
        TrueWorkspace {
            sim: self.model.sim(),
            physics: vec![0.0; rows * self.start.len()],
            obs: vec![0.0; self.model.obs_dim()],
        }
    }

    fn begin(&self, ws: &mut TrueWorkspace) {
        for row in ws.physics.chunks_exact_mut(self.start.len()) {
            row.copy_from_slice(&self.start);
        }
    }

    /// Advances each row's own physics state; `states` are its observations, already known.
    fn predict(&self, ws: &mut TrueWorkspace, _states: &[f32], actions: &[f32], next: &mut [f32]) {
        let (a, o, p) = (self.model.act_dim(), self.model.obs_dim(), self.start.len());
        for (r, (action, out)) in actions.chunks_exact(a).zip(next.chunks_exact_mut(o)).enumerate() {
            self.model
                .step(&mut ws.sim, &mut ws.physics[r * p..(r + 1) * p], action, &mut ws.obs);
            out.iter_mut().zip(&ws.obs).for_each(|(d, &v)| *d = v as f32);
        }
    }
}
