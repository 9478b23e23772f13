//! Random shooting, exactly as the thesis (eq. 17): n_A sequences of length H uniform in
//! [-1, 1]^A, the sum of rewards on predicted states, the first action of the best; re-planned
//! every step with no warm start.

use crate::rollout::{argmax, gather, Evaluator};
use crate::{BatchDynamics, BatchReward, Plan, Planner};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

pub struct RandomShooting<W> {
    pub candidates: usize,
    pub horizon: usize,
    a_dim: usize,
    rng: StdRng,
    actions: Vec<f32>,
    returns: Vec<f32>,
    best: Vec<f32>,
    eval: Evaluator<W>,
}

impl<W: Send> RandomShooting<W> {
    pub fn new(candidates: usize, horizon: usize, action_dim: usize, seed: u64) -> Self {
        Self {
            candidates,
            horizon,
            a_dim: action_dim,
            rng: StdRng::seed_from_u64(seed),
            actions: vec![0.0; candidates * horizon * action_dim],
            returns: vec![0.0; candidates],
            best: vec![0.0; horizon * action_dim],
            eval: Evaluator::default(),
        }
    }
}

impl<D: BatchDynamics, R: BatchReward> Planner<D, R> for RandomShooting<D::Workspace> {
    fn plan(&mut self, model: &D, reward: &R, state: &[f32]) -> Plan<'_> {
        for a in self.actions.iter_mut() {
            *a = self.rng.random_range(-1.0..=1.0);
        }
        let dropped = self
            .eval
            .evaluate(model, reward, state, &self.actions, self.horizon, &mut self.returns);
        let predicted_return = match argmax(&self.returns) {
            Some(i) => {
                gather(&self.actions, self.candidates, i, self.a_dim, &mut self.best);
                self.returns[i]
            }
            None => {
                self.best.fill(0.0);
                f32::NEG_INFINITY
            }
        };
        Plan {
            action: &self.best[..self.a_dim],
            sequence: &self.best,
            predicted_return,
            dropped,
            evaluated: self.candidates,
        }
    }

    fn budget(&self) -> usize {
        self.candidates
    }
}
