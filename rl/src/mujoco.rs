//! The MuJoCo envs of `envs` as [`Env`]s: each episode resets with the next seed of a sequence,
//! so that a training run's batches are reproducible, and draws its perturbation from the
//! schedule (the training distribution for the comparison's model-free rows, a test task's for
//! an oracle).

use crate::{Env, RlError};
use envs::{EnvKind, Schedule};

pub struct Mujoco {
    env: envs::Env,
    horizon: usize,
    next_seed: u64,
}

impl Mujoco {
    /// Episodes of `horizon` steps; the first resets with `seed`, each next one with the seed after.
    pub fn new(kind: EnvKind, schedule: Schedule, horizon: usize, seed: u64) -> Result<Self, RlError> {
        let mut env = envs::Env::new(kind)?;
        env.set_schedule(schedule);
        Ok(Self {
            env,
            horizon,
            next_seed: seed,
        })
    }
}

impl Env for Mujoco {
    fn obs_dim(&self) -> usize {
        self.env.obs_dim()
    }

    fn act_dim(&self) -> usize {
        self.env.act_dim()
    }

    fn horizon(&self) -> usize {
        self.horizon
    }

    fn reset(&mut self) -> Result<Vec<f64>, RlError> {
        let seed = self.next_seed;
        self.next_seed += 1;
        Ok(self.env.reset(seed)?)
    }

    fn step(&mut self, action: &[f64]) -> Result<(Vec<f64>, f64), RlError> {
        let s = self.env.step(action)?;
        Ok((s.obs, s.reward))
    }
}
