//! The cross-entropy method with correct elite selection (the top returns, by value), and the
//! iCEM options (Pinneri et al. 2020): colored noise, a decaying population, elites kept from the
//! previous iteration, the mean shifted to the next step, the mean itself tried at the end.

use crate::noise::ColoredNoise;
use crate::rollout::{gather, scatter, Evaluator};
use crate::{BatchDynamics, BatchReward, Plan, Planner};
use rand::rngs::StdRng;
use rand::SeedableRng;

#[derive(Clone, Debug)]
pub struct CemConfig {
    pub population: usize,
    pub horizon: usize,
    pub iterations: usize,
    pub elites: usize,
    /// Smoothing: mean ← α·mean + (1 − α)·elite mean (and the same for std).
    pub alpha: f32,
    pub init_std: f32,
    pub icem: Option<Icem>,
}

impl CemConfig {
    /// Plain CEM: `iterations` rounds of `population` samples, 10% elites.
    pub fn cem(population: usize, horizon: usize, iterations: usize) -> Self {
        Self {
            population,
            horizon,
            iterations,
            elites: (population / 10).max(1),
            alpha: 0.1,
            init_std: 0.5,
            icem: None,
        }
    }

    /// iCEM with its published defaults (β = 0.25 for locomotion, γ = 1.25, 30% elites kept).
    pub fn icem(population: usize, horizon: usize, iterations: usize) -> Self {
        Self {
            icem: Some(Icem::default()),
            ..Self::cem(population, horizon, iterations)
        }
    }

    /// Population of iteration `it` (iCEM shrinks it by γ per iteration, to at least 2 × elites).
    fn population_at(&self, it: usize) -> usize {
        match &self.icem {
            Some(i) => ((self.population as f32 / i.decay.powi(it as i32)) as usize).max(2 * self.elites),
            None => self.population,
        }
    }

    /// Candidate sequences evaluated per plan.
    pub fn budget(&self) -> usize {
        (0..self.iterations).map(|it| self.population_at(it)).sum()
    }
}

#[derive(Clone, Debug)]
pub struct Icem {
    /// Power-law exponent of the noise spectrum (0 = white; high = smooth).
    pub beta: f32,
    /// Population decay per iteration.
    pub decay: f32,
    /// Fraction of elites carried into the next iteration (and, shifted, the next step).
    pub keep_elites: f32,
}

impl Default for Icem {
    fn default() -> Self {
        Self {
            beta: 0.25,
            decay: 1.25,
            keep_elites: 0.3,
        }
    }
}

pub struct Cem<W> {
    pub config: CemConfig,
    a_dim: usize,
    rng: StdRng,
    noise: ColoredNoise,
    mean: Vec<f32>,
    std: Vec<f32>,
    /// Candidates of one iteration, `[h][i][a]` with room for the largest iteration.
    actions: Vec<f32>,
    returns: Vec<f32>,
    order: Vec<usize>,
    /// Elites kept (each H × A) and how many are valid.
    kept: Vec<f32>,
    n_kept: usize,
    best: Vec<f32>,
    best_return: f32,
    eval: Evaluator<W>,
}

impl<W: Send> Cem<W> {
    pub fn new(config: CemConfig, action_dim: usize, seed: u64) -> Self {
        let (h, a) = (config.horizon, action_dim);
        let n_keep = config
            .icem
            .as_ref()
            .map_or(0, |i| (i.keep_elites * config.elites as f32) as usize);
        let most = config.population.max(2 * config.elites) + n_keep + 1;
        Self {
            noise: ColoredNoise::new(h, config.icem.as_ref().map_or(0.0, |i| i.beta)),
            mean: vec![0.0; h * a],
            std: vec![config.init_std; h * a],
            actions: vec![0.0; most * h * a],
            returns: vec![0.0; most],
            order: Vec::with_capacity(most),
            kept: vec![0.0; n_keep * h * a],
            n_kept: 0,
            best: vec![0.0; h * a],
            best_return: f32::NEG_INFINITY,
            eval: Evaluator::default(),
            a_dim: a,
            rng: StdRng::seed_from_u64(seed),
            config,
        }
    }

    /// Shifts mean (and kept elites) one step ahead, for iCEM's warm start; plain CEM restarts.
    fn warm_start(&mut self) {
        let a = self.a_dim;
        if self.config.icem.is_some() {
            shift(&mut self.mean, a);
            for k in self.kept.chunks_exact_mut(self.config.horizon * a).take(self.n_kept) {
                shift(k, a);
            }
        } else {
            self.mean.fill(0.0);
            self.n_kept = 0;
        }
        self.std.fill(self.config.init_std);
        self.best_return = f32::NEG_INFINITY;
    }
}

/// Drops the first step of an H × A sequence and repeats the last.
fn shift(seq: &mut [f32], a: usize) {
    let n = seq.len();
    seq.copy_within(a.., 0);
    let (head, last) = seq.split_at_mut(n - a);
    last.copy_from_slice(&head[n - 2 * a..n - a]);
}

impl<D: BatchDynamics, R: BatchReward> Planner<D, R> for Cem<D::Workspace> {
    fn plan(&mut self, model: &D, reward: &R, state: &[f32]) -> Plan<'_> {
        let (h, a) = (self.config.horizon, self.a_dim);
        self.warm_start();
        let (mut dropped, mut evaluated) = (0, 0);
        for it in 0..self.config.iterations {
            let sampled = self.config.population_at(it);
            let last = it + 1 == self.config.iterations;
            let n = sampled + self.n_kept + usize::from(last && self.config.icem.is_some());
            let actions = &mut self.actions[..n * h * a];
            for i in 0..sampled {
                for j in 0..a {
                    let start = i * a + j;
                    self.noise.sample(&mut self.rng, &mut actions[start..], n * a);
                }
            }
            for hh in 0..h {
                for i in 0..sampled {
                    for j in 0..a {
                        let x = &mut actions[(hh * n + i) * a + j];
                        *x = (self.mean[hh * a + j] + self.std[hh * a + j] * *x).clamp(-1.0, 1.0);
                    }
                }
            }
            for k in 0..self.n_kept {
                scatter(&self.kept[k * h * a..(k + 1) * h * a], n, sampled + k, a, actions);
            }
            if n > sampled + self.n_kept {
                scatter(&self.mean, n, n - 1, a, actions);
            }
            let returns = &mut self.returns[..n];
            dropped += self.eval.evaluate(model, reward, state, actions, h, returns);
            evaluated += n;
            // Elites: the `elites` largest returns (by value, not by position).
            self.order.clear();
            self.order.extend(0..n);
            let e = self.config.elites.min(n);
            self.order
                .select_nth_unstable_by(e - 1, |&x, &y| returns[y].total_cmp(&returns[x]));
            let elites = &mut self.order[..e];
            elites.sort_unstable_by(|&x, &y| returns[y].total_cmp(&returns[x]));
            if returns[elites[0]] > self.best_return {
                self.best_return = returns[elites[0]];
                gather(actions, n, elites[0], a, &mut self.best);
            }
            let alpha = self.config.alpha;
            for hh in 0..h {
                for j in 0..a {
                    let v = |i: usize| actions[(hh * n + i) * a + j];
                    let m = elites.iter().map(|&i| v(i)).sum::<f32>() / e as f32;
                    let var = elites.iter().map(|&i| (v(i) - m).powi(2)).sum::<f32>() / e as f32;
                    let k = hh * a + j;
                    self.mean[k] = alpha * self.mean[k] + (1.0 - alpha) * m;
                    self.std[k] = alpha * self.std[k] + (1.0 - alpha) * var.sqrt();
                }
            }
            if let Some(icem) = &self.config.icem {
                let keep = ((icem.keep_elites * e as f32) as usize).min(self.kept.len() / (h * a));
                for (kept, &i) in self.kept.chunks_exact_mut(h * a).zip(elites.iter().take(keep)) {
                    gather(actions, n, i, a, kept);
                }
                self.n_kept = keep;
            }
        }
        if !self.best_return.is_finite() {
            self.best.fill(0.0);
        }
        Plan {
            action: &self.best[..a],
            sequence: &self.best,
            predicted_return: self.best_return,
            dropped,
            evaluated,
        }
    }

    fn reset(&mut self) {
        self.mean.fill(0.0);
        self.n_kept = 0;
    }

    /// Sampled candidates per plan (iCEM also re-evaluates its kept elites and the mean;
    /// `Plan::evaluated` counts those too).
    fn budget(&self) -> usize {
        self.config.budget()
    }
}
