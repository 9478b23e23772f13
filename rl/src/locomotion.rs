//! MAML's locomotion tasks (thesis §4.6.3; rllab's `half_cheetah_env_rand` and
//! `half_cheetah_env_rand_direc`): a MuJoCo env of `envs` rewarded for running at a goal
//! velocity, −|v − goal|, or in a goal direction, ±v, where v is the root's forward velocity, less
//! the same control cost, 0.05 Σ a²; H = 200 in the thesis. A task is a goal.

use crate::{Env, RlError};
use envs::EnvKind;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// What a locomotion task rewards.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Goal {
    /// +1 forward, −1 backward.
    Direction(f64),
    /// The forward velocity to hold.
    Velocity(f64),
}

impl Goal {
    /// The number the oracle observes.
    pub fn value(self) -> f64 {
        match self {
            Goal::Direction(d) | Goal::Velocity(d) => d,
        }
    }
}

/// A locomotion task: an env with a goal; each episode resets with the next seed.
#[derive(Clone)]
pub struct Locomotion {
    env: envs::Env,
    pub goal: Goal,
    horizon: usize,
    next_seed: u64,
    oracle: bool,
}

const CTRL_COST: f64 = 0.05;

impl Locomotion {
    /// Episodes of `horizon` steps; the first resets with `seed`.
    pub fn new(kind: EnvKind, goal: Goal, horizon: usize, seed: u64) -> Result<Self, RlError> {
        Ok(Self {
            env: envs::Env::new(kind)?,
            goal,
            horizon,
            next_seed: seed,
            oracle: false,
        })
    }

    /// Forward or backward, each with probability ½.
    pub fn sample_direction(rng: &mut impl Rng) -> Goal {
        Goal::Direction(if rng.random_bool(0.5) { 1.0 } else { -1.0 })
    }

    /// A velocity uniform in [0, `max`) (the thesis: 2.0 for the cheetah).
    pub fn sample_velocity(rng: &mut impl Rng, max: f64) -> Goal {
        Goal::Velocity(rng.random_range(0.0..max))
    }

    /// The same task with the goal's value appended to each observation.
    pub fn oracle(self) -> Self {
        Self { oracle: true, ..self }
    }

    fn observe(&self, mut obs: Vec<f64>) -> Vec<f64> {
        if self.oracle {
            obs.push(self.goal.value());
        }
        obs
    }
}

impl Env for Locomotion {
    fn obs_dim(&self) -> usize {
        self.env.obs_dim() + usize::from(self.oracle)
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
        let obs = self.env.reset(seed)?;
        Ok(self.observe(obs))
    }

    fn step(&mut self, action: &[f64]) -> Result<(Vec<f64>, f64), RlError> {
        let s = self.env.step(action)?;
        let v = self.env.qvel()[0];
        let ctrl = CTRL_COST * action.iter().map(|a| a.clamp(-1.0, 1.0).powi(2)).sum::<f64>();
        let reward = match self.goal {
            Goal::Direction(d) => d * v - ctrl,
            Goal::Velocity(g) => -(v - g).abs() - ctrl,
        };
        Ok((self.observe(s.obs), reward))
    }

    fn fork(&self, i: usize) -> Self {
        // Side-by-side episodes start from different reset noise.
        Self {
            next_seed: self.next_seed.wrapping_mul(1_000).wrapping_add(i as u64),
            ..self.clone()
        }
    }
}
