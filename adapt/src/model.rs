//! Learned dynamics as planners see them: `ŝ' = s + denorm(f(norm(s), norm(a)))`, an MLP or an
//! LSTM over frozen weights, implementing `mpc::BatchDynamics` with per-thread scratch.

use dynamics::infer::{LstmScratch, LstmWeights, MlpScratch, MlpWeights};
use dynamics::nn::{Lstm, Mlp, Params};
use dynamics::normalizer::Normalizer;
use mpc::BatchDynamics;

/// Input and output scaling of a delta-state model, in f32 for the planner's hot loop.
#[derive(Clone, Debug)]
pub struct Scaling {
    obs_mean: Vec<f32>,
    obs_inv_std: Vec<f32>,
    act_mean: Vec<f32>,
    act_inv_std: Vec<f32>,
    delta_mean: Vec<f32>,
    delta_std: Vec<f32>,
}

impl Scaling {
    pub fn new(obs: &Normalizer, act: &Normalizer, delta: &Normalizer) -> Self {
        let f = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<_>>();
        let inv = |v: &[f64]| v.iter().map(|&x| (1.0 / x) as f32).collect::<Vec<_>>();
        Self {
            obs_mean: f(&obs.mean),
            obs_inv_std: inv(&obs.std),
            act_mean: f(&act.mean),
            act_inv_std: inv(&act.std),
            delta_mean: f(&delta.mean),
            delta_std: f(&delta.std),
        }
    }

    /// No scaling: the model maps raw (s, a) to a raw Δs.
    pub fn identity(obs: usize, act: usize) -> Self {
        Self::new(
            &Normalizer::identity(obs),
            &Normalizer::identity(act),
            &Normalizer::identity(obs),
        )
    }

    fn s(&self) -> usize {
        self.obs_mean.len()
    }

    /// Writes `[norm(s), norm(a)]` rows into `x`.
    fn inputs(&self, states: &[f32], actions: &[f32], x: &mut [f32]) {
        let (s, a) = (self.s(), self.act_mean.len());
        for ((row, st), ac) in x
            .chunks_exact_mut(s + a)
            .zip(states.chunks_exact(s))
            .zip(actions.chunks_exact(a))
        {
            for i in 0..s {
                row[i] = (st[i] - self.obs_mean[i]) * self.obs_inv_std[i];
            }
            for j in 0..a {
                row[s + j] = (ac[j] - self.act_mean[j]) * self.act_inv_std[j];
            }
        }
    }

    /// `next = s + Δ·σ + μ` from the model's normalized Δ (in `next` on entry).
    fn outputs(&self, states: &[f32], next: &mut [f32]) {
        let s = self.s();
        for (n, st) in next.chunks_exact_mut(s).zip(states.chunks_exact(s)) {
            for i in 0..s {
                n[i] = st[i] + n[i] * self.delta_std[i] + self.delta_mean[i];
            }
        }
    }
}

/// An MLP delta-state model for planning.
pub struct MlpDynamics {
    weights: MlpWeights<f32>,
    scaling: Scaling,
    act: usize,
}

pub struct MlpWorkspace {
    scratch: MlpScratch<f32>,
    x: Vec<f32>,
}

impl MlpDynamics {
    pub fn new(mlp: &Mlp, params: &Params<f32>, scaling: Scaling) -> Self {
        let weights = MlpWeights::new(mlp, params);
        let act = weights.inputs() - scaling.s() - mlp.bias_transform;
        assert_eq!(
            weights.outputs(),
            scaling.s(),
            "MlpDynamics: the MLP's outputs are not the state"
        );
        Self { weights, scaling, act }
    }
}

impl BatchDynamics for MlpDynamics {
    type Workspace = MlpWorkspace;

    fn state_dim(&self) -> usize {
        self.scaling.s()
    }

    fn action_dim(&self) -> usize {
        self.act
    }

    fn workspace(&self, rows: usize) -> MlpWorkspace {
        MlpWorkspace {
            scratch: self.weights.scratch(rows),
            x: vec![0.0; rows * (self.scaling.s() + self.act)],
        }
    }

    fn predict(&self, ws: &mut MlpWorkspace, states: &[f32], actions: &[f32], next: &mut [f32]) {
        let rows = states.len() / self.scaling.s();
        let x = &mut ws.x[..rows * (self.scaling.s() + self.act)];
        self.scaling.inputs(states, actions, x);
        self.weights.forward_chunk(&mut ws.scratch, x, next);
        self.scaling.outputs(states, next);
    }

    fn flops_per_row(&self) -> f64 {
        2.0 * self.weights.macs_per_row() as f64
    }
}

/// An LSTM delta-state model for planning: every candidate starts from the model's current
/// hidden state (`set_state`, advanced by the agent with each real transition) and carries its
/// own copy along its sequence.
pub struct LstmDynamics {
    weights: LstmWeights<f32>,
    scaling: Scaling,
    act: usize,
    h: Vec<Vec<f32>>,
    c: Vec<Vec<f32>>,
}

pub struct LstmWorkspace {
    scratch: LstmScratch<f32>,
    x: Vec<f32>,
}

impl LstmDynamics {
    pub fn new(lstm: &Lstm, params: &Params<f32>, scaling: Scaling) -> Self {
        let weights = LstmWeights::new(lstm, params);
        let act = weights.inputs() - scaling.s();
        assert_eq!(
            weights.outputs(),
            scaling.s(),
            "LstmDynamics: the LSTM's outputs are not the state"
        );
        Self {
            weights,
            scaling,
            act,
            h: vec![],
            c: vec![],
        }
    }

    /// The hidden state every planned sequence starts from (one vector per layer; empty = zeros).
    pub fn set_state(&mut self, h: Vec<Vec<f32>>, c: Vec<Vec<f32>>) {
        self.h = h;
        self.c = c;
    }
}

impl BatchDynamics for LstmDynamics {
    type Workspace = LstmWorkspace;

    fn state_dim(&self) -> usize {
        self.scaling.s()
    }

    fn action_dim(&self) -> usize {
        self.act
    }

    fn workspace(&self, rows: usize) -> LstmWorkspace {
        LstmWorkspace {
            scratch: self.weights.scratch(rows),
            x: vec![0.0; rows * (self.scaling.s() + self.act)],
        }
    }

    fn begin(&self, ws: &mut LstmWorkspace) {
        self.weights.reset_chunk(&mut ws.scratch, &self.h, &self.c);
    }

    fn predict(&self, ws: &mut LstmWorkspace, states: &[f32], actions: &[f32], next: &mut [f32]) {
        let rows = states.len() / self.scaling.s();
        let x = &mut ws.x[..rows * (self.scaling.s() + self.act)];
        self.scaling.inputs(states, actions, x);
        self.weights.step_chunk(&mut ws.scratch, x, next);
        self.scaling.outputs(states, next);
    }

    fn flops_per_row(&self) -> f64 {
        2.0 * self.weights.macs_per_row() as f64
    }
}
