//! The planar reaching domain of meta-imitation learning (thesis 7.1.6.1, B.2.1): a torque-driven
//! 2-link arm in a 0.6 × 0.6 m arena with three coloured targets. The domain knows where the
//! targets are, not which one a task asks for: that is the task's (and the demonstrator's) secret,
//! which a policy must infer from a demonstration.

use crate::mujoco::{self, MujocoError, Obj, Sim};
use rand::Rng;
use std::f64::consts::PI;

/// Control steps per episode.
pub const T: usize = 50;
/// Physics steps (0.01 s) per control step.
pub const FRAME_SKIP: usize = 5;
/// Targets per scene.
pub const TARGETS: usize = 3;
/// A trial succeeds if the fingertip comes within this distance (m) of the target...
pub const SUCCESS_RADIUS: f64 = 0.05;
/// ...at some step of the episode's last `SUCCESS_WINDOW` steps (reference code's protocol).
pub const SUCCESS_WINDOW: usize = 10;
/// Joint angles as cosine and sine (4: the shoulder turns freely), fingertip position (2), the
/// targets' positions (2 each).
pub const OBS_DIM: usize = TARGETS_AT + 2 * TARGETS;
/// Where the targets' positions start in an observation (target i at `TARGETS_AT + 2 i`).
pub const TARGETS_AT: usize = 6;
pub const ACT_DIM: usize = 2;
/// Half the arena's side (m).
pub const ARENA_HALF: f64 = 0.3;

const XML: &str = include_str!("../assets/reach.xml");
/// Targets are placed this far from the shoulder (the arm reaches 0.29 m)...
const TARGET_RADII: (f64, f64) = (0.08, 0.25);
/// ...and at least this far from each other, so that reaching one is never reaching another.
const TARGET_SEPARATION: f64 = 0.1;

/// One trial's scene: where the targets are, their colours, and the arm's initial angles.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    pub targets: [[f64; 2]; TARGETS],
    pub colors: [[f32; 3]; TARGETS],
    pub qpos: [f64; 2],
}

impl Layout {
    /// Targets uniform over the reachable annulus (rejection-sampled apart), the shoulder angle
    /// uniform, the elbow in ±2 rad.
    pub fn sample(rng: &mut impl Rng, colors: [[f32; 3]; TARGETS]) -> Self {
        let mut targets = [[0.0; 2]; TARGETS];
        place_targets(rng, &mut targets, 0);
        Self {
            targets,
            colors,
            qpos: [rng.random_range(-PI..PI), rng.random_range(-2.0..2.0)],
        }
    }
}

/// Fills `targets[placed..]` as a scene's targets are drawn: uniform over the reachable annulus,
/// rejection-sampled apart from each other and from the `placed` first ones.
pub fn place_targets(rng: &mut impl Rng, targets: &mut [[f64; 2]; TARGETS], mut placed: usize) {
    while placed < TARGETS {
        let r = rng.random_range(TARGET_RADII.0..TARGET_RADII.1);
        let a = rng.random_range(-PI..PI);
        let p = [r * a.cos(), r * a.sin()];
        if targets[..placed].iter().all(|q| dist(p, *q) >= TARGET_SEPARATION) {
            targets[placed] = p;
            placed += 1;
        }
    }
}

/// Euclidean distance in the plane.
pub fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The success test of the reference code: the minimum distance to `target` over the last
/// [`SUCCESS_WINDOW`] fingertip positions is at most [`SUCCESS_RADIUS`].
pub fn reached(tips: &[[f64; 2]], target: [f64; 2]) -> bool {
    tips[tips.len().saturating_sub(SUCCESS_WINDOW)..]
        .iter()
        .any(|&p| dist(p, target) <= SUCCESS_RADIUS)
}

/// The arm and its arena in MuJoCo.
pub struct Reach {
    sim: Sim,
    tip: usize,
    targets: [usize; TARGETS],
    layout: Layout,
    steps: usize,
}

impl Clone for Reach {
    fn clone(&self) -> Self {
        Self {
            sim: self.sim.clone(),
            tip: self.tip,
            targets: self.targets,
            layout: self.layout.clone(),
            steps: self.steps,
        }
    }
}

impl Reach {
    pub fn new() -> Result<Self, MujocoError> {
        let sim = Sim::new(mujoco::load_xml(XML, "reach.xml")?, "reach.xml");
        let tip = sim.id(Obj::Site, "tip")?;
        let targets = [
            sim.id(Obj::Geom, "target0")?,
            sim.id(Obj::Geom, "target1")?,
            sim.id(Obj::Geom, "target2")?,
        ];
        let layout = Layout {
            targets: [0, 1, 2].map(|g| {
                let p = sim.geom_pos(targets[g]);
                [p[0], p[1]]
            }),
            colors: [0, 1, 2].map(|g| {
                let c = sim.geom_rgba(targets[g]);
                [c[0], c[1], c[2]]
            }),
            qpos: [0.0; 2],
        };
        Ok(Self {
            sim,
            tip,
            targets,
            layout,
            steps: 0,
        })
    }

    /// Starts a trial: targets moved and recoloured, the arm at rest at `layout.qpos`.
    pub fn reset(&mut self, layout: &Layout) {
        self.sim.reset(None);
        for (g, (p, c)) in self.targets.iter().zip(layout.targets.iter().zip(&layout.colors)) {
            let z = self.sim.geom_pos(*g)[2];
            self.sim.set_geom_pos(*g, [p[0], p[1], z]);
            self.sim.set_geom_rgba(*g, [c[0], c[1], c[2], 1.0]);
        }
        self.sim.qpos_mut().copy_from_slice(&layout.qpos);
        self.sim.refresh();
        self.layout = layout.clone();
        self.steps = 0;
    }

    /// One control step with torques in [-1, 1] (clamped).
    pub fn step(&mut self, action: [f64; ACT_DIM]) -> Result<(), MujocoError> {
        let ctrl = action.map(|a| a.clamp(-1.0, 1.0));
        self.sim.step(&ctrl, FRAME_SKIP, self.steps)?;
        self.steps += 1;
        Ok(())
    }

    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    pub fn qpos(&self) -> [f64; 2] {
        let q = mujoco::Physics::qpos(&self.sim);
        [q[0], q[1]]
    }

    pub fn qvel(&self) -> [f64; 2] {
        let v = mujoco::Physics::qvel(&self.sim);
        [v[0], v[1]]
    }

    /// The fingertip's position in the plane.
    pub fn tip(&self) -> [f64; 2] {
        let p = self.sim.site_xpos(self.tip);
        [p[0], p[1]]
    }

    /// What a state-based policy sees: the joint angles (cos, sin of each), the fingertip, then
    /// every target's position in the layout's order.
    pub fn observation(&self) -> [f64; OBS_DIM] {
        let mut o = [0.0; OBS_DIM];
        let [q0, q1] = self.qpos();
        o[..4].copy_from_slice(&[q0.cos(), q0.sin(), q1.cos(), q1.sin()]);
        o[4..6].copy_from_slice(&self.tip());
        for (i, t) in self.layout.targets.iter().enumerate() {
            o[TARGETS_AT + 2 * i..TARGETS_AT + 2 * i + 2].copy_from_slice(t);
        }
        o
    }

    /// Joint angles and speeds: everything the arm's future depends on (for planning experts).
    pub fn state(&self) -> [f64; 4] {
        let (q, v) = (self.qpos(), self.qvel());
        [q[0], q[1], v[0], v[1]]
    }

    /// The simulation, for the renderer.
    pub(crate) fn sim_mut(&mut self) -> &mut Sim {
        &mut self.sim
    }

    /// Puts the arm in `state` (from [`Reach::state`]); the targets stay.
    pub fn set_state(&mut self, state: [f64; 4]) {
        self.sim.qpos_mut().copy_from_slice(&state[..2]);
        self.sim.qvel_mut().copy_from_slice(&state[2..]);
        self.sim.refresh();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn layouts_keep_targets_apart_and_reachable() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(0);
        for _ in 0..200 {
            let l = Layout::sample(&mut rng, [[1.0, 0.0, 0.0]; 3]);
            for i in 0..TARGETS {
                let r = l.targets[i][0].hypot(l.targets[i][1]);
                assert!((TARGET_RADII.0..TARGET_RADII.1).contains(&r));
                for j in 0..i {
                    assert!(dist(l.targets[i], l.targets[j]) >= TARGET_SEPARATION);
                }
            }
        }
    }

    #[test]
    fn success_looks_at_the_last_ten_steps_only() {
        let target = [0.1, 0.0];
        let mut tips = vec![[0.1, 0.0]; 40];
        tips.extend(vec![[0.0, 0.2]; 10]);
        assert!(!reached(&tips, target), "near the target only before the window");
        tips[45] = [0.1, 0.04];
        assert!(reached(&tips, target), "one step of the window within 0.05 m");
    }
}
