//! Benchmark workloads, built as the JAX peers (issue 48 moves them into the repository) build theirs: weights
//! N(0, 1/fan-in), zero biases, standard-normal data, f32.

use std::time::Instant;

use dynamics::infer::{MlpInference, NoAmx, Precision};
use dynamics::meta::{meta_gradient, Order, Window};
use dynamics::{Mlp, Params, Tensor, Var};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

fn normal(rng: &mut StdRng, shape: (usize, usize), scale: f32) -> Tensor<f32> {
    Tensor::from_fn(shape, |_, _| {
        let z: f32 = StandardNormal.sample(rng);
        scale * z
    })
}

/// The dynamics MLP `obs + act → hidden → obs` with the peers' initialization.
pub fn peer_mlp(obs: usize, act: usize, hidden: &[usize], rng: &mut StdRng) -> (Mlp, Params<f32>) {
    let mlp = Mlp::new(obs + act, hidden, obs);
    let named = mlp
        .param_shapes()
        .into_iter()
        .map(|(name, shape)| {
            let value = if name.ends_with("weight") {
                normal(rng, shape, 1.0 / (shape.0 as f32).sqrt())
            } else {
                Tensor::zeros(shape)
            };
            (name, value)
        })
        .collect();
    (mlp, Params::new(named))
}

/// The tape-free batched forward of `rows` inputs.
pub struct ModelWorkload {
    pub mlp: Mlp,
    pub inference: MlpInference<f32>,
    pub x: Vec<f32>,
    pub out: Vec<f32>,
}

impl ModelWorkload {
    pub fn new(rows: usize, obs: usize, act: usize, hidden: &[usize]) -> Self {
        let rng = &mut StdRng::seed_from_u64(0);
        let (mlp, params) = peer_mlp(obs, act, hidden, rng);
        let x = normal(rng, (rows, obs + act), 1.0).into_vec();
        Self {
            inference: MlpInference::new(&mlp, &params),
            out: vec![0.0; rows * obs],
            x,
            mlp,
        }
    }

    pub fn run(&mut self) {
        self.inference.forward(&self.x, &mut self.out);
    }

    pub fn flops(&self) -> f64 {
        2.0 * (self.x.len() / self.mlp.inputs) as f64 * self.mlp.macs_per_row() as f64
    }
}

/// One GBAC meta-gradient: per task, φ = θ − α∇MSE(θ; M past), loss MSE(φ; K future).
pub struct MetaGradWorkload {
    pub mlp: Mlp,
    pub theta: Params<f32>,
    pub windows: Vec<Window<f32>>,
    pub order: Order,
    pub alpha: f32,
}

impl MetaGradWorkload {
    pub fn new(tasks: usize, m: usize, k: usize, obs: usize, act: usize, hidden: &[usize], order: Order) -> Self {
        let rng = &mut StdRng::seed_from_u64(0);
        let (mlp, theta) = peer_mlp(obs, act, hidden, rng);
        let mut data = |rows, cols| Var::constant(normal(rng, (rows, cols), 1.0));
        let windows = (0..tasks)
            .map(|_| Window {
                past: (data(m, obs + act), data(m, obs)),
                future: (data(k, obs + act), data(k, obs)),
            })
            .collect();
        Self {
            mlp,
            theta,
            windows,
            order,
            alpha: 0.01,
        }
    }

    pub fn run(&self) -> (Vec<Tensor<f32>>, f32) {
        meta_gradient(&self.theta, &self.windows, 1, self.alpha, self.order, |p, (x, y)| {
            self.mlp.forward(p, x).mse(y)
        })
    }
}

/// Latency percentiles of repeated calls, after warm-up calls.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Timing {
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub min_ms: f64,
}

pub fn time(warmup: usize, repeats: usize, mut f: impl FnMut()) -> Timing {
    for _ in 0..warmup {
        f();
    }
    let mut ms: Vec<f64> = (0..repeats.max(1))
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    ms.sort_by(f64::total_cmp);
    let at = |q: f64| ms[((ms.len() - 1) as f64 * q).round() as usize];
    Timing {
        p50_ms: at(0.5),
        p99_ms: at(0.99),
        min_ms: ms[0],
    }
}

/// `steps` env steps with random actions from one reset, and the same trajectory as a bare
/// `mj_step` loop (the same MuJoCo controls from the same state), so the two differ only by
/// the env wrapper: action checks and rescaling, observations, rewards, warning checks.
pub struct EnvWorkload {
    env: envs::Env,
    start: envs::EnvState,
    actions: Vec<Vec<f64>>,
    ctrls: Vec<f64>,
}

impl EnvWorkload {
    pub fn new(kind: envs::EnvKind, steps: usize) -> Result<Self, envs::EnvError> {
        let mut env = envs::Env::new(kind)?;
        env.set_schedule(envs::Schedule::Sampled(envs::suite::training(kind)));
        env.reset(0)?;
        let start = env.save_state();
        let mut rng = StdRng::seed_from_u64(1);
        let actions: Vec<Vec<f64>> = (0..steps)
            .map(|_| {
                (0..env.act_dim())
                    .map(|_| rand::Rng::random_range(&mut rng, -1.0..1.0))
                    .collect()
            })
            .collect();
        let mut ctrls = Vec::with_capacity(steps * env.act_dim());
        for a in &actions {
            env.step(a)?;
            ctrls.extend_from_slice(env.ctrl());
        }
        Ok(Self {
            env,
            start,
            actions,
            ctrls,
        })
    }

    pub fn steps(&self) -> usize {
        self.actions.len()
    }

    /// The env path: every step returns observation, reward and info.
    pub fn run_env(&mut self) -> f64 {
        self.env.restore_state(&self.start);
        let mut total = 0.0;
        for a in &self.actions {
            total += self.env.step(a).expect("the recorded trajectory replays").reward;
        }
        total
    }

    /// The bare loop on the same model.
    pub fn run_raw(&mut self) -> f64 {
        self.env.restore_state(&self.start);
        self.env.raw_steps(&self.ctrls)
    }
}

/// The peers' reward: forward progress s'[0] minus 0.05‖a‖².
pub struct PeerReward {
    obs: usize,
    act: usize,
}

impl mpc::BatchReward for PeerReward {
    fn reward(&self, _s: &[f32], a: &[f32], n: &[f32], out: &mut [f32]) {
        for (r, o) in out.iter_mut().enumerate() {
            let cost: f32 = a[r * self.act..(r + 1) * self.act].iter().map(|x| x * x).sum();
            *o = n[r * self.obs] - 0.05 * cost;
        }
    }
}

/// One MPC plan from a fixed state with a peer-initialized model (`mpc_jax.py`'s work for
/// random shooting), an MLP or an LSTM.
pub struct MpcWorkload<D: mpc::BatchDynamics> {
    model: D,
    planner: Box<dyn mpc::Planner<D, PeerReward>>,
    reward: PeerReward,
    horizon: usize,
}

impl<D: mpc::BatchDynamics + 'static> MpcWorkload<D> {
    pub fn new(model: D, planner: mpc::PlannerKind, candidates: usize, horizon: usize) -> Self {
        let (obs, act) = (model.state_dim(), model.action_dim());
        let planner = planner.build(candidates, horizon, act, 0, None);
        Self {
            model,
            planner,
            reward: PeerReward { obs, act },
            horizon,
        }
    }

    /// One plan; returns the number of candidate sequences evaluated.
    pub fn run(&mut self) -> usize {
        let state = vec![0.0f32; self.reward.obs];
        self.planner.plan(&self.model, &self.reward, &state).evaluated
    }

    /// Model FLOPs of a plan that evaluated `evaluated` sequences.
    pub fn flops(&self, evaluated: usize) -> f64 {
        self.model.flops_per_row() * (evaluated * self.horizon) as f64
    }
}

/// The peers' MLP as a planning model: ŝ' = s + f(s, a), no scaling.
pub fn peer_mlp_dynamics(
    obs: usize,
    act: usize,
    hidden: &[usize],
    precision: Precision,
) -> Result<adapt::model::MlpDynamics, NoAmx> {
    let (mlp, params) = peer_mlp(obs, act, hidden, &mut StdRng::seed_from_u64(0));
    adapt::model::MlpDynamics::with_precision(&mlp, &params, adapt::model::Scaling::identity(obs, act), precision)
}

/// An LSTM planning model (`layers` × `hidden`, Glorot weights), zero initial state.
pub fn lstm_dynamics(
    obs: usize,
    act: usize,
    hidden: usize,
    layers: usize,
    precision: Precision,
) -> Result<adapt::model::LstmDynamics, NoAmx> {
    let lstm = dynamics::Lstm::new(obs + act, hidden, layers, obs);
    let params = lstm.init::<f32>(&mut StdRng::seed_from_u64(0));
    adapt::model::LstmDynamics::with_precision(&lstm, &params, adapt::model::Scaling::identity(obs, act), precision)
}

/// Vision MIL's convolution stack (thesis B.2.1, reaching: 80 × 64 RGB images, three 3 × 3
/// convolutions of 30 filters, stride 2, padding 1, ReLU), forward and the gradient with respect
/// to the images and every filter: the work one meta-gradient does per batch of images.
pub struct ConvWorkload {
    images: dynamics::Var<f32>,
    layers: Vec<(dynamics::Conv2d, dynamics::Var<f32>, dynamics::Var<f32>)>,
}

impl ConvWorkload {
    pub fn new(images: usize) -> Self {
        use dynamics::Conv2d;
        use rand::Rng;
        let mut rng = StdRng::seed_from_u64(0);
        let mut random = |shape: (usize, usize), scale: f32| {
            Var::param(Tensor::from_fn(shape, |_, _| rng.random_range(-scale..scale)))
        };
        let (mut h, mut w, mut c) = (64, 80, 3);
        let mut layers = vec![];
        for _ in 0..3 {
            let conv = Conv2d {
                height: h,
                width: w,
                channels: c,
                kernel: (3, 3),
                stride: 2,
                padding: 1,
            };
            let scale = (6.0 / (conv.patch() + 30) as f32).sqrt();
            layers.push((conv, random((conv.patch(), 30), scale), random((1, 30), 0.1)));
            (h, w) = conv.out_hw();
            c = 30;
        }
        Self {
            images: random((images, 64 * 80 * 3), 1.0),
            layers,
        }
    }

    /// Multiply-adds ×2 of the forward GEMMs, and twice that for the backward (input and filters).
    pub fn flops(&self) -> f64 {
        let n = self.images.shape().0 as f64;
        self.layers
            .iter()
            .map(|(conv, ..)| {
                let (oh, ow) = conv.out_hw();
                3.0 * 2.0 * n * (oh * ow * conv.patch() * 30) as f64
            })
            .sum()
    }

    pub fn run(&self) {
        let mut x = self.images.clone();
        let mut wrt = vec![self.images.clone()];
        for (conv, w, b) in &self.layers {
            x = conv.forward(&x, w, b).relu();
            wrt.extend([w.clone(), b.clone()]);
        }
        std::hint::black_box(dynamics::grad(&x.sum(), &wrt, false));
    }
}

/// Frames per second of the reaching domain's camera (`envs::render::ReachCamera`, what vision
/// MIL renders its demonstrations and trials with): `frames` frames, each of a new scene and arm
/// pose, after one to set the renderer up.
pub fn reach_frames_per_second(width: usize, height: usize, frames: usize) -> anyhow::Result<f64> {
    use rand::Rng;
    let mut camera = envs::render::ReachCamera::new(width, height)?;
    let mut rng = StdRng::seed_from_u64(0);
    let colors = [[0.9, 0.1, 0.1], [0.1, 0.9, 0.1], [0.1, 0.1, 0.9]];
    let scenes: Vec<(envs::reach::Layout, [f64; 4])> = (0..=frames)
        .map(|_| {
            let angles = [rng.random_range(-3.1..3.1), rng.random_range(-2.5..2.5)];
            (
                envs::reach::Layout::sample(&mut rng, colors),
                [angles[0], angles[1], 0.0, 0.0],
            )
        })
        .collect();
    camera.render(&scenes[0].0, scenes[0].1)?;
    let start = Instant::now();
    for (layout, state) in &scenes[1..] {
        std::hint::black_box(camera.render(layout, *state)?);
    }
    Ok(frames as f64 / start.elapsed().as_secs_f64())
}

/// One meta-step of meta-imitation training (`imitate::train::meta_gradient`): the state
/// preset's network for `method` (`lstm_hidden` units for the LSTM baselines) over `meta_batch`
/// pairs of standard-normal demonstrations of the reaching domain's shape (T × observation,
/// T × action).
pub struct ImitateWorkload {
    network: imitate::policy::Network,
    theta: Vec<Var<f32>>,
    pairs: Vec<(Vec<imitate::policy::Demo>, imitate::policy::Demo)>,
}

impl ImitateWorkload {
    pub fn new(method: imitate::policy::Method, lstm_hidden: usize, meta_batch: usize) -> anyhow::Result<Self> {
        use envs::reach::{ACT_DIM, OBS_DIM, T};
        let mut config = imitate::experiment::ImitateConfig::preset("quick")?.policy;
        config.lstm_hidden = lstm_hidden;
        let network = imitate::policy::Network::new(method, &config);
        let rng = &mut StdRng::seed_from_u64(0);
        let theta = network.init::<f32>(rng).vars;
        let mut demo = || imitate::policy::Demo {
            obs: Var::constant(normal(rng, (T, OBS_DIM), 1.0)),
            actions: Var::constant(normal(rng, (T, ACT_DIM), 1.0)),
            images: None,
        };
        let pairs = (0..meta_batch).map(|_| (vec![demo()], demo())).collect();
        Ok(Self { network, theta, pairs })
    }

    pub fn run(&self) {
        std::hint::black_box(imitate::train::meta_gradient(
            &self.network,
            &self.theta,
            &self.pairs,
            false,
        ));
    }
}
