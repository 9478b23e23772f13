//! Model-predictive path integral control (Williams et al. 2017): Gaussian perturbations of a
//! nominal sequence, averaged with weights exp(return / λ); the nominal is shifted one step ahead
//! between plans.

use crate::rollout::Evaluator;
use crate::{BatchDynamics, BatchReward, Plan, Planner};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

#[derive(Clone, Debug)]
pub struct MppiConfig {
    pub samples: usize,
    pub horizon: usize,
    /// Updates of the nominal per plan.
    pub iterations: usize,
    /// Temperature λ: lower follows the best samples more greedily.
    pub temperature: f32,
    /// Standard deviation of the action perturbations.
    pub sigma: f32,
}

impl MppiConfig {
    pub fn new(samples: usize, horizon: usize) -> Self {
        Self {
            samples,
            horizon,
            iterations: 1,
            temperature: 1.0,
            sigma: 0.5,
        }
    }
}

pub struct Mppi<W> {
    pub config: MppiConfig,
    a_dim: usize,
    rng: StdRng,
    nominal: Vec<f32>,
    actions: Vec<f32>,
    returns: Vec<f32>,
    nominal_return: [f32; 1],
    eval: Evaluator<W>,
    /// Scores the final nominal alone.
    eval_nominal: Evaluator<W>,
}

impl<W: Send> Mppi<W> {
    pub fn new(config: MppiConfig, action_dim: usize, seed: u64) -> Self {
        let (n, h, a) = (config.samples, config.horizon, action_dim);
        Self {
            nominal: vec![0.0; h * a],
            actions: vec![0.0; n * h * a],
            returns: vec![0.0; n],
            nominal_return: [0.0],
            eval: Evaluator::default(),
            eval_nominal: Evaluator::new(1),
            a_dim: a,
            rng: StdRng::seed_from_u64(seed),
            config,
        }
    }
}

impl<D: BatchDynamics, R: BatchReward> Planner<D, R> for Mppi<D::Workspace> {
    fn plan(&mut self, model: &D, reward: &R, state: &[f32]) -> Plan<'_> {
        let (n, h, a) = (self.config.samples, self.config.horizon, self.a_dim);
        // Warm start: the previous nominal, one step ahead.
        self.nominal.copy_within(a.., 0);
        let mut dropped = 0;
        for _ in 0..self.config.iterations {
            for hh in 0..h {
                for i in 0..n {
                    for j in 0..a {
                        let e: f32 = self.rng.sample(StandardNormal);
                        let u = self.nominal[hh * a + j] + self.config.sigma * e;
                        self.actions[(hh * n + i) * a + j] = u.clamp(-1.0, 1.0);
                    }
                }
            }
            dropped += self
                .eval
                .evaluate(model, reward, state, &self.actions, h, &mut self.returns);
            let top = self.returns.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
            if !top.is_finite() {
                break;
            }
            // Weighted average of the (clipped) samples; dropped candidates weigh 0.
            let lambda = self.config.temperature.max(1e-6);
            let mut total = 0.0;
            for r in self.returns.iter_mut() {
                *r = ((*r - top) / lambda).exp();
                total += *r;
            }
            for hh in 0..h {
                for j in 0..a {
                    let mut u = 0.0;
                    for i in 0..n {
                        u += self.returns[i] * self.actions[(hh * n + i) * a + j];
                    }
                    self.nominal[hh * a + j] = u / total;
                }
            }
        }
        dropped += self
            .eval_nominal
            .evaluate(model, reward, state, &self.nominal, h, &mut self.nominal_return);
        Plan {
            action: &self.nominal[..a],
            sequence: &self.nominal,
            predicted_return: self.nominal_return[0],
            dropped,
            evaluated: n * self.config.iterations + 1,
        }
    }

    fn reset(&mut self) {
        self.nominal.fill(0.0);
    }

    fn budget(&self) -> usize {
        self.config.samples * self.config.iterations
    }
}
