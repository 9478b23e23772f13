//! The demonstrator: MPC with the true MuJoCo model and knowledge of the goal (the thesis used
//! iLQG; any planner in `mpc` works here because the model is exact). Demonstrations execute the
//! expert's action plus Gaussian noise and record the expert's clean action, so the states cover
//! small mistakes and the labels say how to recover from them.

use crate::domain::Task;
use envs::mujoco::MujocoError;
use envs::reach::{self, Layout, Reach, ACT_DIM, OBS_DIM, T};
use mpc::{BatchDynamics, PlannerKind, QpConfig};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// How the expert plans and how much noise its demonstrations carry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpertConfig {
    pub planner: PlannerKind,
    /// Candidate sequences per plan.
    pub candidates: usize,
    pub horizon: usize,
    /// Standard deviation of the noise added to executed actions.
    pub noise: f64,
    /// Weight of the squared torque in the expert's cost (smooth, economical demonstrations).
    pub effort: f64,
    /// Refine each plan with the QP (smooth, locally optimal actions instead of the best sample).
    pub refine: bool,
}

impl Default for ExpertConfig {
    fn default() -> Self {
        Self {
            planner: PlannerKind::Icem,
            candidates: 100,
            horizon: 10,
            noise: 0.1,
            effort: 0.05,
            refine: true,
        }
    }
}

/// One rollout in a scene: what the policy saw, the actions it was taught (the expert's) or took
/// (a policy's), and where the fingertip went.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// T × OBS_DIM, row-major.
    pub obs: Vec<f32>,
    /// T × ACT_DIM.
    pub actions: Vec<f32>,
    /// The fingertip after each step (at f32 precision, as files store it).
    pub tips: Vec<[f64; 2]>,
}

/// A point of the plane in the arena turned by `angle` about the shoulder after mirroring it
/// across the x axis if `mirror`.
fn turning(angle: f64, mirror: bool) -> impl Fn(f32, f32) -> (f32, f32) {
    let (c, s) = (angle.cos() as f32, angle.sin() as f32);
    let m = if mirror { -1.0f32 } else { 1.0 };
    move |x, y| (c * x - s * m * y, s * x + c * m * y)
}

/// One observation row in that turned arena (see [`Trajectory::transformed`]); the torques
/// that go with it are the scene's times the mirror's sign alone.
pub fn transform_observation(o: &mut [f32], angle: f64, mirror: bool) {
    let turn = turning(angle, mirror);
    // (cos q0, sin q0) turns like a point; the elbow's sine flips with the mirror.
    let (cq, sq) = turn(o[0], o[1]);
    o[0] = cq;
    o[1] = sq;
    if mirror {
        o[3] = -o[3];
    }
    for p in o[4..].chunks_exact_mut(2) {
        let (x, y) = turn(p[0], p[1]);
        p[0] = x;
        p[1] = y;
    }
}

impl Trajectory {
    /// The same demonstration in the arena turned by `angle` about the shoulder (after
    /// mirroring it across the x axis if `mirror`). Both are exact symmetries of the arm (planar,
    /// no gravity, the shoulder turns freely, every target stays inside the arena), so the result
    /// is a true demonstration of the same task in another scene: training on such copies keeps a
    /// network from memorizing which of its few training scenes wanted which target.
    pub fn transformed(&self, angle: f64, mirror: bool) -> Self {
        let m = if mirror { -1.0f32 } else { 1.0 };
        let turn = turning(angle, mirror);
        let mut obs = self.obs.clone();
        for o in obs.chunks_exact_mut(OBS_DIM) {
            transform_observation(o, angle, mirror);
        }
        let actions = self.actions.iter().map(|a| a * m).collect();
        let tips = self
            .tips
            .iter()
            .map(|p| {
                let (x, y) = turn(p[0] as f32, p[1] as f32);
                [x as f64, y as f64]
            })
            .collect();
        Self { obs, actions, tips }
    }

    /// The same demonstration with the targets other than slot `goal` moved to fresh positions,
    /// drawn as a scene's are (apart from the goal and each other). The targets are visual only
    /// and the expert reaches for the goal alone, so the actions stay the expert's: for state
    /// input this is another true demonstration of the task, and a network can no longer tell
    /// its training scenes apart by their shape.
    pub fn with_distractors_moved(&self, goal: usize, rng: &mut impl Rng) -> Self {
        let at = |i: usize| reach::TARGETS_AT + 2 * i;
        let slot = |o: &[f32], i: usize| [o[at(i)] as f64, o[at(i) + 1] as f64];
        let mut drawn = [[0.0; 2]; reach::TARGETS];
        drawn[0] = slot(&self.obs, goal);
        reach::place_targets(rng, &mut drawn, 1);
        let mut obs = self.obs.clone();
        for o in obs.chunks_exact_mut(OBS_DIM) {
            let others = (0..reach::TARGETS).filter(|&i| i != goal);
            for (i, p) in others.zip(&drawn[1..]) {
                o[at(i)] = p[0] as f32;
                o[at(i) + 1] = p[1] as f32;
            }
        }
        Self {
            obs,
            actions: self.actions.clone(),
            tips: self.tips.clone(),
        }
    }

    /// Whether it reached `task`'s target in `layout` (the domain's success test).
    pub fn reached(&self, task: &Task, layout: &Layout) -> bool {
        reach::reached(&self.tips, layout.targets[task.goal])
    }
}

/// The true dynamics for planning: state = joint angles, joint speeds, fingertip (6).
struct TrueReach(Reach);

const STATE_DIM: usize = 6;

impl BatchDynamics for TrueReach {
    type Workspace = Reach;

    fn state_dim(&self) -> usize {
        STATE_DIM
    }

    fn action_dim(&self) -> usize {
        ACT_DIM
    }

    fn workspace(&self, _rows: usize) -> Reach {
        self.0.clone()
    }

    fn predict(&self, sim: &mut Reach, states: &[f32], actions: &[f32], next: &mut [f32]) {
        for ((s, a), n) in states
            .chunks_exact(STATE_DIM)
            .zip(actions.chunks_exact(ACT_DIM))
            .zip(next.chunks_exact_mut(STATE_DIM))
        {
            sim.set_state([s[0], s[1], s[2], s[3]].map(f64::from));
            if sim.step([a[0] as f64, a[1] as f64]).is_err() {
                n.fill(f32::NAN);
                continue;
            }
            write_state(sim, n);
        }
    }
}

fn write_state(sim: &Reach, out: &mut [f32]) {
    let (s, tip) = (sim.state(), sim.tip());
    for (o, v) in out.iter_mut().zip(s.iter().chain(&tip)) {
        *o = *v as f32;
    }
}

/// Runs the expert for one trial of `task` in `layout`, seeded (noise and planner).
pub fn demonstrate(task: &Task, layout: &Layout, config: &ExpertConfig, seed: u64) -> Result<Trajectory, MujocoError> {
    let mut env = Reach::new()?;
    env.reset(layout);
    let model = TrueReach(env.clone());
    let goal = layout.targets[task.goal].map(|x| x as f32);
    let effort = config.effort as f32;
    let reward = move |_s: &[f32], a: &[f32], next: &[f32], out: &mut [f32]| {
        for ((a, n), r) in a
            .chunks_exact(ACT_DIM)
            .zip(next.chunks_exact(STATE_DIM))
            .zip(out.iter_mut())
        {
            let d = (n[4] - goal[0]).hypot(n[5] - goal[1]);
            *r = -d - effort * (a[0] * a[0] + a[1] * a[1]);
        }
    };
    let mut planner = config.planner.build::<TrueReach, _>(
        config.candidates,
        config.horizon,
        ACT_DIM,
        seed,
        config.refine.then(QpConfig::default),
    );
    let mut rng = StdRng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
    let noise = Normal::new(0.0, config.noise.max(0.0)).expect("finite noise");
    let mut out = Trajectory {
        obs: Vec::with_capacity(T * OBS_DIM),
        actions: Vec::with_capacity(T * ACT_DIM),
        tips: Vec::with_capacity(T),
    };
    let mut state = [0.0f32; STATE_DIM];
    for _ in 0..T {
        out.obs.extend(env.observation().map(|x| x as f32));
        write_state(&env, &mut state);
        let action: [f32; ACT_DIM] = planner
            .plan(&model, &reward, &state)
            .action
            .try_into()
            .expect("2 actions");
        out.actions.extend(action);
        env.step(action.map(|a| a as f64 + noise.sample(&mut rng)))?;
        out.tips.push(env.tip().map(|x| x as f32 as f64));
    }
    Ok(out)
}
