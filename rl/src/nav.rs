//! MAML's 2D navigation (thesis ch. 4; Finn et al. 2017, §5.3): a point starts at the origin and
//! moves by its action, clipped to ±0.1 per coordinate; the reward is the negative squared
//! distance to a goal in the unit square [−0.5, 0.5]²; H = 100. A task is a goal. (The thesis'
//! episodes also end within 0.01 of the goal; these run all 100 steps, so that a batch's
//! episodes step side by side: a policy that stays there loses at most 10⁻⁴ per step.)

use crate::{Env, RlError};
use rand::Rng;

pub const HORIZON: usize = 100;
pub const MAX_STEP: f64 = 0.1;

#[derive(Clone, Debug, PartialEq)]
pub struct Nav {
    pub goal: [f64; 2],
    pos: [f64; 2],
    /// The goal is part of the observation (the thesis' oracle).
    oracle: bool,
}

impl Nav {
    pub fn new(goal: [f64; 2]) -> Self {
        Self {
            goal,
            pos: [0.0; 2],
            oracle: false,
        }
    }

    /// The same task with the goal appended to each observation.
    pub fn oracle(self) -> Self {
        Self { oracle: true, ..self }
    }

    fn observe(&self) -> Vec<f64> {
        let mut o = self.pos.to_vec();
        if self.oracle {
            o.extend(self.goal);
        }
        o
    }

    /// A task drawn uniformly from the unit square.
    pub fn sample(rng: &mut impl Rng) -> Self {
        Self::new([rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5)])
    }
}

impl Env for Nav {
    fn obs_dim(&self) -> usize {
        if self.oracle {
            4
        } else {
            2
        }
    }

    fn act_dim(&self) -> usize {
        2
    }

    fn horizon(&self) -> usize {
        HORIZON
    }

    fn reset(&mut self) -> Result<Vec<f64>, RlError> {
        self.pos = [0.0; 2];
        Ok(self.observe())
    }

    fn step(&mut self, action: &[f64]) -> Result<(Vec<f64>, f64), RlError> {
        for (p, a) in self.pos.iter_mut().zip(action) {
            *p += a.clamp(-MAX_STEP, MAX_STEP);
        }
        let d2 = (self.pos[0] - self.goal[0]).powi(2) + (self.pos[1] - self.goal[1]).powi(2);
        Ok((self.observe(), -d2))
    }
}
