//! MAML sinusoid regression (Finn et al. 2017, §5.1; cbfinn/maml): the seeds' first experiment,
//! and the end-to-end check that the meta-gradient does what it should.
//!
//! Tasks are `y = A·sin(x − φ)` with A ~ U[0.1, 5], φ ~ U[0, π], x ~ U[−5, 5]. Each task gives K
//! points to adapt on (inputa) and K more to measure on (inputb).

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::Serialize;

use crate::meta::{adapt, mean_of, meta_gradient, Order, Window};
use crate::optim::{Adam, Sgd};
use crate::{grad, Mlp, Params, Tensor, Var};

/// How the initial parameters are (meta-)trained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Second-order MAML.
    Maml,
    /// First-order MAML.
    Fomaml,
    /// Reptile: `θ − φ̃` after a few SGD steps per task, fed to Adam as the meta-gradient.
    Reptile,
    /// The baseline: one network trained on all tasks' points, no meta-learning.
    Pretrained,
}

/// The protocol's settings; the defaults are the documented cbfinn/maml run with α = 0.01.
#[derive(Clone, Debug, Serialize)]
pub struct SineConfig {
    pub iterations: usize,
    pub meta_batch: usize,
    pub k: usize,
    pub alpha: f32,
    pub meta_lr: f32,
    pub hidden: Vec<usize>,
    /// Reptile's inner SGD steps per task.
    pub reptile_steps: usize,
    pub test_tasks: usize,
    pub test_steps: usize,
    pub seed: u64,
}

impl Default for SineConfig {
    fn default() -> Self {
        Self {
            iterations: 70_000,
            meta_batch: 25,
            k: 10,
            alpha: 0.01,
            meta_lr: 1e-3,
            hidden: vec![40, 40],
            reptile_steps: 5,
            test_tasks: 600,
            test_steps: 10,
            seed: 0,
        }
    }
}

/// One task's points: (x, y) to adapt on, then (x, y) to measure on, each `K × 1`.
pub struct SineTask {
    pub a: (Var<f32>, Var<f32>),
    pub b: (Var<f32>, Var<f32>),
}

impl SineTask {
    pub fn sample(rng: &mut StdRng, k: usize) -> Self {
        let amplitude = rng.random_range(0.1..5.0f32);
        let phase = rng.random_range(0.0..std::f32::consts::PI);
        let mut points = || {
            let x: Vec<f32> = (0..k).map(|_| rng.random_range(-5.0..5.0)).collect();
            let y = x.iter().map(|x| amplitude * (x - phase).sin()).collect();
            (
                Var::constant(Tensor::from_vec(x, (k, 1))),
                Var::constant(Tensor::from_vec(y, (k, 1))),
            )
        };
        let a = points();
        Self { a, b: points() }
    }

    /// Both halves as one batch (what the pretrained baseline and Reptile train on).
    fn all(&self) -> (Var<f32>, Var<f32>) {
        (
            Var::concat(&[self.a.0.clone(), self.b.0.clone()], crate::Axis::Rows),
            Var::concat(&[self.a.1.clone(), self.b.1.clone()], crate::Axis::Rows),
        )
    }
}

/// Mean and median MSE on inputb before adaptation and after each test step.
#[derive(Clone, Debug, Serialize)]
pub struct SineReport {
    pub method: Method,
    pub mean: Vec<f64>,
    pub median: Vec<f64>,
    /// Half-width of the 95 % interval of the mean after one step (1.96·std/√n).
    pub ci95_step1: f64,
}

pub fn model(config: &SineConfig) -> Mlp {
    Mlp::new(1, &config.hidden, 1)
}

fn mse(mlp: &Mlp, params: &[Var<f32>], (x, y): &(Var<f32>, Var<f32>)) -> Var<f32> {
    mlp.forward(params, x).mse(y)
}

/// Trains the initial parameters with `method`; `progress` is called after every iteration.
pub fn train(config: &SineConfig, method: Method, mut progress: impl FnMut(usize)) -> Params<f32> {
    let mlp = model(config);
    let mut rng = StdRng::seed_from_u64(config.seed);
    let mut theta = mlp.init(&mut rng);
    let mut adam = Adam::new(config.meta_lr);
    for it in 0..config.iterations {
        let tasks: Vec<SineTask> = (0..config.meta_batch)
            .map(|_| SineTask::sample(&mut rng, config.k))
            .collect();
        let mean = match method {
            Method::Maml | Method::Fomaml => {
                let order = if method == Method::Maml {
                    Order::Second
                } else {
                    Order::First
                };
                let windows: Vec<Window<f32>> = tasks.into_iter().map(|t| Window { past: t.a, future: t.b }).collect();
                meta_gradient(&theta, &windows, 1, config.alpha, order, |p, d| mse(&mlp, p, d)).0
            }
            Method::Pretrained => {
                let per_task: Vec<Vec<Tensor<f32>>> = tasks
                    .par_iter()
                    .map(|t| {
                        let g = grad(&mse(&mlp, &theta.vars, &t.all()), &theta.vars, false);
                        g.into_iter().map(|g| g.value().clone()).collect()
                    })
                    .collect();
                mean_of(&per_task)
            }
            Method::Reptile => {
                let per_task: Vec<Vec<Tensor<f32>>> = tasks
                    .par_iter()
                    .map(|t| {
                        let all = t.all();
                        let phi = adapt(&theta.vars, config.reptile_steps, config.alpha, Order::First, |p| {
                            mse(&mlp, p, &all)
                        });
                        theta
                            .vars
                            .iter()
                            .zip(&phi)
                            .map(|(t, p)| t.value().zip(p.value(), |t, p| t - p))
                            .collect()
                    })
                    .collect();
                mean_of(&per_task)
            }
        };
        adam.step(&mut theta, &mean);
        progress(it + 1);
    }
    theta
}

/// Adapts to `config.test_tasks` new tasks (seed 1, as cbfinn/maml's test) with up to
/// `config.test_steps` SGD steps of size `lr` on inputa, measuring MSE on inputb.
pub fn evaluate(config: &SineConfig, method: Method, theta: &Params<f32>, lr: f32) -> SineReport {
    let mlp = model(config);
    let mut rng = StdRng::seed_from_u64(1);
    let tasks: Vec<SineTask> = (0..config.test_tasks)
        .map(|_| SineTask::sample(&mut rng, config.k))
        .collect();
    let curves: Vec<Vec<f64>> = tasks
        .par_iter()
        .map(|task| {
            let mut params = theta.clone();
            let mut curve = vec![mse(&mlp, &params.vars, &task.b).item() as f64];
            for _ in 0..config.test_steps {
                let g: Vec<_> = grad(&mse(&mlp, &params.vars, &task.a), &params.vars, false)
                    .into_iter()
                    .map(|g| g.value().clone())
                    .collect();
                Sgd { lr }.step(&mut params, &g);
                curve.push(mse(&mlp, &params.vars, &task.b).item() as f64);
            }
            curve
        })
        .collect();
    let column = |s: usize| -> Vec<f64> { curves.iter().map(|c| c[s]).collect() };
    let steps = config.test_steps + 1;
    let mean: Vec<f64> = (0..steps)
        .map(|s| column(s).iter().sum::<f64>() / curves.len() as f64)
        .collect();
    let median = (0..steps).map(|s| median(column(s))).collect();
    let step1 = column(1.min(config.test_steps));
    let m1 = mean[1.min(config.test_steps)];
    let std = (step1.iter().map(|x| (x - m1).powi(2)).sum::<f64>() / step1.len() as f64).sqrt();
    SineReport {
        method,
        mean,
        median,
        ci95_step1: 1.96 * std / (step1.len() as f64).sqrt(),
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}
