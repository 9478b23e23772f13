//! Learned dynamics as planners see them: `ŝ' = s + denorm(f(norm(s), norm(a)))`, an MLP or an
//! LSTM over frozen weights in f32 or bf16, implementing `mpc::BatchDynamics` with per-thread
//! scratch; and [`Planning`], any of them (or the true model) as one closed loop plans with it.

use crate::data::Batch;
use crate::oracle::{TrueDynamics, TrueWorkspace};
use dynamics::infer::{
    LstmBf16, LstmBf16Scratch, LstmScratch, LstmWeights, MlpBf16, MlpBf16Scratch, MlpScratch, MlpWeights, NoAmx,
    Precision,
};
use dynamics::nn::{Lstm, Mlp, Params};
use dynamics::normalizer::Normalizer;
use mpc::BatchDynamics;
use std::sync::Arc;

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

    /// The same, with the state dimensions `dims` fed to the model as 0 (`Architecture::blind`).
    pub fn blind(mut self, dims: &[usize]) -> Self {
        for &d in dims {
            self.obs_mean[d] = 0.0;
            self.obs_inv_std[d] = 0.0;
        }
        self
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

/// An MLP delta-state model for planning, in f32 or in bf16 on AMX tiles.
pub struct MlpDynamics {
    net: FrozenMlp,
    scaling: Scaling,
    act: usize,
}

enum FrozenMlp {
    F32(MlpWeights<f32>),
    Bf16(MlpBf16),
}

enum MlpScratchOf {
    F32(MlpScratch<f32>),
    Bf16(MlpBf16Scratch),
}

pub struct MlpWorkspace {
    scratch: MlpScratchOf,
    x: Vec<f32>,
}

impl MlpDynamics {
    /// The f32 model.
    pub fn new(mlp: &Mlp, params: &Params<f32>, scaling: Scaling) -> Self {
        Self::with_precision(mlp, params, scaling, Precision::F32).expect("f32 inference runs everywhere")
    }

    /// The model at `precision`; bf16 fails on CPUs without AMX.
    pub fn with_precision(
        mlp: &Mlp,
        params: &Params<f32>,
        scaling: Scaling,
        precision: Precision,
    ) -> Result<Self, NoAmx> {
        let net = match precision {
            Precision::F32 => FrozenMlp::F32(MlpWeights::new(mlp, params)),
            Precision::Bf16 => FrozenMlp::Bf16(MlpBf16::new(mlp, params)?),
        };
        let (inputs, outputs, _) = net.shape();
        let act = inputs - scaling.s();
        assert_eq!(outputs, scaling.s(), "MlpDynamics: the MLP's outputs are not the state");
        Ok(Self { net, scaling, act })
    }
}

impl FrozenMlp {
    /// (inputs, outputs, multiply-adds per row).
    fn shape(&self) -> (usize, usize, usize) {
        match self {
            FrozenMlp::F32(w) => (w.inputs(), w.outputs(), w.macs_per_row()),
            FrozenMlp::Bf16(w) => (w.inputs(), w.outputs(), w.macs_per_row()),
        }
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
        let scratch = match &self.net {
            FrozenMlp::F32(w) => MlpScratchOf::F32(w.scratch(rows)),
            FrozenMlp::Bf16(w) => MlpScratchOf::Bf16(w.scratch(rows)),
        };
        MlpWorkspace {
            scratch,
            x: vec![0.0; rows * (self.scaling.s() + self.act)],
        }
    }

    fn predict(&self, ws: &mut MlpWorkspace, states: &[f32], actions: &[f32], next: &mut [f32]) {
        let rows = states.len() / self.scaling.s();
        let x = &mut ws.x[..rows * (self.scaling.s() + self.act)];
        self.scaling.inputs(states, actions, x);
        match (&self.net, &mut ws.scratch) {
            (FrozenMlp::F32(w), MlpScratchOf::F32(s)) => w.forward_chunk(s, x, next),
            (FrozenMlp::Bf16(w), MlpScratchOf::Bf16(s)) => w.forward_chunk(s, x, next),
            _ => panic!("MlpDynamics::predict: a workspace of the other precision"),
        }
        self.scaling.outputs(states, next);
    }

    fn flops_per_row(&self) -> f64 {
        2.0 * self.net.shape().2 as f64
    }
}

/// An LSTM delta-state model for planning: every candidate starts from the model's current
/// hidden state (RBAC's adaptation: [`after`](Self::after) the newest transitions) and carries
/// its own copy along its sequence.
#[derive(Clone)]
pub struct LstmDynamics {
    net: Arc<FrozenLstm>,
    scaling: Arc<Scaling>,
    act: usize,
    h: Vec<Vec<f32>>,
    c: Vec<Vec<f32>>,
}

enum FrozenLstm {
    F32(LstmWeights<f32>),
    Bf16(LstmBf16),
}

enum LstmScratchOf {
    F32(LstmScratch<f32>),
    Bf16(LstmBf16Scratch),
}

pub struct LstmWorkspace {
    scratch: LstmScratchOf,
    x: Vec<f32>,
}

impl FrozenLstm {
    /// (inputs, outputs, hidden, multiply-adds per row and step).
    fn shape(&self) -> (usize, usize, usize, usize) {
        match self {
            FrozenLstm::F32(w) => (w.inputs(), w.outputs(), w.hidden(), w.macs_per_row()),
            FrozenLstm::Bf16(w) => (w.inputs(), w.outputs(), w.hidden(), w.macs_per_row()),
        }
    }
}

impl LstmDynamics {
    /// The f32 model.
    pub fn new(lstm: &Lstm, params: &Params<f32>, scaling: Scaling) -> Self {
        Self::with_precision(lstm, params, scaling, Precision::F32).expect("f32 inference runs everywhere")
    }

    /// The model at `precision`; bf16 fails on CPUs without AMX.
    pub fn with_precision(
        lstm: &Lstm,
        params: &Params<f32>,
        scaling: Scaling,
        precision: Precision,
    ) -> Result<Self, NoAmx> {
        let net = match precision {
            Precision::F32 => FrozenLstm::F32(LstmWeights::new(lstm, params)),
            Precision::Bf16 => FrozenLstm::Bf16(LstmBf16::new(lstm, params)?),
        };
        let (inputs, outputs, _, _) = net.shape();
        assert_eq!(
            outputs,
            scaling.s(),
            "LstmDynamics: the LSTM's outputs are not the state"
        );
        Ok(Self {
            net: Arc::new(net),
            act: inputs - scaling.s(),
            scaling: Arc::new(scaling),
            h: vec![],
            c: vec![],
        })
    }

    /// This model with the hidden state it reaches reading `window`'s transitions from the zero
    /// state: RBAC's adaptation, as it is trained (M warm-up transitions, then the predictions).
    /// `ws` is any workspace of this model (its first row is used).
    pub fn after(&self, ws: &mut LstmWorkspace, window: &Batch) -> Self {
        // Empty h and c are the zero state.
        let mut model = Self {
            h: vec![],
            c: vec![],
            ..self.clone()
        };
        let (o, a, hidden) = (self.state_dim(), self.act, self.net.shape().2);
        let (mut s, mut u, mut next) = (vec![0.0f32; o], vec![0.0f32; a], vec![0.0f32; o]);
        for i in 0..window.rows(o) {
            s.iter_mut()
                .zip(&window.s[i * o..(i + 1) * o])
                .for_each(|(d, &v)| *d = v as f32);
            u.iter_mut()
                .zip(&window.a[i * a..(i + 1) * a])
                .for_each(|(d, &v)| *d = v as f32);
            model.begin(ws);
            model.predict(ws, &s, &u, &mut next);
            (model.h, model.c) = match &ws.scratch {
                LstmScratchOf::F32(s) => s.row_state(0, hidden),
                LstmScratchOf::Bf16(s) => s.row_state(0, hidden),
            };
        }
        model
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
        let scratch = match &*self.net {
            FrozenLstm::F32(w) => LstmScratchOf::F32(w.scratch(rows)),
            FrozenLstm::Bf16(w) => LstmScratchOf::Bf16(w.scratch(rows)),
        };
        LstmWorkspace {
            scratch,
            x: vec![0.0; rows * (self.scaling.s() + self.act)],
        }
    }

    fn begin(&self, ws: &mut LstmWorkspace) {
        match (&*self.net, &mut ws.scratch) {
            (FrozenLstm::F32(w), LstmScratchOf::F32(s)) => w.reset_chunk(s, &self.h, &self.c),
            (FrozenLstm::Bf16(w), LstmScratchOf::Bf16(s)) => w.reset_chunk(s, &self.h, &self.c),
            _ => panic!("LstmDynamics::begin: a workspace of the other precision"),
        }
    }

    fn predict(&self, ws: &mut LstmWorkspace, states: &[f32], actions: &[f32], next: &mut [f32]) {
        let rows = states.len() / self.scaling.s();
        let x = &mut ws.x[..rows * (self.scaling.s() + self.act)];
        self.scaling.inputs(states, actions, x);
        match (&*self.net, &mut ws.scratch) {
            (FrozenLstm::F32(w), LstmScratchOf::F32(s)) => w.step_chunk(s, x, next),
            (FrozenLstm::Bf16(w), LstmScratchOf::Bf16(s)) => w.step_chunk(s, x, next),
            _ => panic!("LstmDynamics::predict: a workspace of the other precision"),
        }
        self.scaling.outputs(states, next);
    }

    fn flops_per_row(&self) -> f64 {
        2.0 * self.net.shape().3 as f64
    }
}

/// Several MLP models planning as one, PETS-style (Chua et al. 2018): the prediction is the mean
/// of the members' predictions, so a candidate sequence that exploits one member's error gains
/// only a share of it. Each member keeps its own normalizers; planning costs a member's time each.
pub struct MlpEnsemble {
    members: Vec<Arc<MlpDynamics>>,
}

pub struct EnsembleWorkspace {
    members: Vec<MlpWorkspace>,
    next: Vec<f32>,
}

impl MlpEnsemble {
    /// Panics without members or with members of other state or action sizes (the rollout
    /// command checks the checkpoints first).
    pub fn new(members: Vec<Arc<MlpDynamics>>) -> Self {
        let first = members.first().expect("an ensemble needs a member");
        let dims = (first.state_dim(), first.action_dim());
        assert!(
            members.iter().all(|m| (m.state_dim(), m.action_dim()) == dims),
            "MlpEnsemble: members of different state or action sizes"
        );
        Self { members }
    }

    pub fn len(&self) -> usize {
        self.members.len()
    }

    pub fn is_empty(&self) -> bool {
        self.members.is_empty()
    }
}

impl BatchDynamics for MlpEnsemble {
    type Workspace = EnsembleWorkspace;

    fn state_dim(&self) -> usize {
        self.members[0].state_dim()
    }

    fn action_dim(&self) -> usize {
        self.members[0].action_dim()
    }

    fn workspace(&self, rows: usize) -> EnsembleWorkspace {
        EnsembleWorkspace {
            members: self.members.iter().map(|m| m.workspace(rows)).collect(),
            next: vec![0.0; rows * self.state_dim()],
        }
    }

    fn predict(&self, ws: &mut EnsembleWorkspace, states: &[f32], actions: &[f32], next: &mut [f32]) {
        let member_next = &mut ws.next[..next.len()];
        for (i, (m, w)) in self.members.iter().zip(&mut ws.members).enumerate() {
            if i == 0 {
                m.predict(w, states, actions, next);
            } else {
                m.predict(w, states, actions, member_next);
                next.iter_mut().zip(member_next.iter()).for_each(|(n, p)| *n += p);
            }
        }
        let share = 1.0 / self.members.len() as f32;
        next.iter_mut().for_each(|n| *n *= share);
    }

    fn flops_per_row(&self) -> f64 {
        self.members.iter().map(|m| m.flops_per_row()).sum()
    }
}

/// Any planning model, so one closed loop serves MLP (MB, MB+DE, GBAC), LSTM (RBAC) and
/// ensemble runs, and MPC on the true MuJoCo model.
#[derive(Clone)]
pub enum Planning {
    Mlp(Arc<MlpDynamics>),
    Lstm(LstmDynamics),
    Ensemble(Arc<MlpEnsemble>),
    True(Arc<TrueDynamics>),
}

pub enum PlanningWorkspace {
    Mlp(MlpWorkspace),
    Lstm(LstmWorkspace),
    Ensemble(EnsembleWorkspace),
    True(TrueWorkspace),
}

impl Planning {
    /// One model as itself; several MLPs as their [`MlpEnsemble`]. Panics on an LSTM among
    /// several (the rollout command refuses such an ensemble with a message first).
    pub fn ensemble(mut models: Vec<Planning>) -> Planning {
        if models.len() == 1 {
            return models.pop().expect("one model");
        }
        let members = models
            .into_iter()
            .map(|m| match m {
                Planning::Mlp(m) => m,
                _ => panic!("Planning::ensemble: only MLP models form an ensemble"),
            })
            .collect();
        Planning::Ensemble(Arc::new(MlpEnsemble::new(members)))
    }
}

impl BatchDynamics for Planning {
    type Workspace = PlanningWorkspace;

    fn state_dim(&self) -> usize {
        match self {
            Planning::Mlp(m) => m.state_dim(),
            Planning::Lstm(m) => m.state_dim(),
            Planning::Ensemble(m) => m.state_dim(),
            Planning::True(m) => m.state_dim(),
        }
    }

    fn action_dim(&self) -> usize {
        match self {
            Planning::Mlp(m) => m.action_dim(),
            Planning::Lstm(m) => m.action_dim(),
            Planning::Ensemble(m) => m.action_dim(),
            Planning::True(m) => m.action_dim(),
        }
    }

    fn workspace(&self, rows: usize) -> PlanningWorkspace {
        match self {
            Planning::Mlp(m) => PlanningWorkspace::Mlp(m.workspace(rows)),
            Planning::Lstm(m) => PlanningWorkspace::Lstm(m.workspace(rows)),
            Planning::Ensemble(m) => PlanningWorkspace::Ensemble(m.workspace(rows)),
            Planning::True(m) => PlanningWorkspace::True(m.workspace(rows)),
        }
    }

    fn begin(&self, ws: &mut PlanningWorkspace) {
        match (self, ws) {
            (Planning::Lstm(m), PlanningWorkspace::Lstm(w)) => m.begin(w),
            (Planning::True(m), PlanningWorkspace::True(w)) => m.begin(w),
            _ => {}
        }
    }

    fn predict(&self, ws: &mut PlanningWorkspace, states: &[f32], actions: &[f32], next: &mut [f32]) {
        match (self, ws) {
            (Planning::Mlp(m), PlanningWorkspace::Mlp(w)) => m.predict(w, states, actions, next),
            (Planning::Lstm(m), PlanningWorkspace::Lstm(w)) => m.predict(w, states, actions, next),
            (Planning::Ensemble(m), PlanningWorkspace::Ensemble(w)) => m.predict(w, states, actions, next),
            (Planning::True(m), PlanningWorkspace::True(w)) => m.predict(w, states, actions, next),
            _ => panic!("Planning::predict: a workspace of the other model kind"),
        }
    }

    fn flops_per_row(&self) -> f64 {
        match self {
            Planning::Mlp(m) => m.flops_per_row(),
            Planning::Lstm(m) => m.flops_per_row(),
            Planning::Ensemble(m) => m.flops_per_row(),
            Planning::True(m) => m.flops_per_row(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn member(seed: u64) -> Arc<MlpDynamics> {
        let mlp = Mlp::new(5, &[8], 3);
        let params = mlp.init(&mut rand::rngs::StdRng::seed_from_u64(seed));
        Arc::new(MlpDynamics::new(&mlp, &params, Scaling::identity(3, 2)))
    }

    fn predict<D: BatchDynamics>(model: &D, states: &[f32], actions: &[f32]) -> Vec<f32> {
        let mut next = vec![0.0; states.len()];
        model.predict(&mut model.workspace(states.len() / 3), states, actions, &mut next);
        next
    }

    #[test]
    fn an_ensemble_predicts_the_mean_of_its_members() {
        let states: Vec<f32> = (0..12).map(|i| (i as f32 * 0.37).sin()).collect();
        let actions: Vec<f32> = (0..8).map(|i| (i as f32 * 0.91).cos()).collect();
        let members: Vec<_> = (0..3).map(member).collect();
        let alone: Vec<Vec<f32>> = members.iter().map(|m| predict(&**m, &states, &actions)).collect();
        assert_ne!(alone[0], alone[1], "members with other weights predict otherwise");
        let ensemble = Planning::ensemble(members.iter().map(|m| Planning::Mlp(m.clone())).collect());
        assert!(matches!(ensemble, Planning::Ensemble(ref e) if e.len() == 3));
        let mean = predict(&ensemble, &states, &actions);
        for (i, m) in mean.iter().enumerate() {
            let want = alone.iter().map(|p| p[i]).sum::<f32>() / 3.0;
            assert!((m - want).abs() < 1e-6, "entry {i}: {m} against the mean {want}");
        }
        // One model is itself, not an ensemble of one.
        assert!(matches!(
            Planning::ensemble(vec![Planning::Mlp(members[0].clone())]),
            Planning::Mlp(_)
        ));
    }
}
