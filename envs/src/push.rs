//! The pushing domain of meta-imitation learning (thesis 7.1.6.2, B.2.2; Gym's PusherEnv
//! lineage): the 7-DoF arm pushes one of two objects onto a fixed red target. The thesis' 116
//! meshes and 5,000 textures cannot be had here, so objects are generated: compound primitives
//! of seven shape families (two of them held out for testing), colours from a hue range (a band of
//! hues held out), with size, mass and sliding friction drawn per object. Like [`crate::reach`],
//! the domain knows where the objects are, not which one a task asks for.

use crate::mujoco::{self, MujocoError, Obj, Physics, Sim};
use rand::Rng;
use std::f64::consts::{FRAC_1_SQRT_2, PI};

/// Control steps per episode.
pub const T: usize = 100;
/// Physics steps (0.01 s) per control step.
pub const FRAME_SKIP: usize = 5;
pub const OBJECTS: usize = 2;
pub const ACT_DIM: usize = 7;
/// Joint angles (7), joint speeds (7), the end effector's position (3), then each object's pose
/// (x, y, cos yaw, sin yaw) in the task's order.
pub const OBS_DIM: usize = OBJECTS_AT + 4 * OBJECTS;
pub const OBJECTS_AT: usize = 17;
/// The target disc's centre on the table.
pub const GOAL: [f64; 2] = [0.45, -0.05];
/// The reference code's success test: the target object's centre within this squared distance
/// (m²) of the goal...
pub const SUCCESS_SQ_DIST: f64 = 0.017;
/// ...for at least this many of the episode's steps, not necessarily consecutive.
pub const SUCCESS_STEPS: usize = 10;

const XML: &str = include_str!("../assets/push.xml");
/// The height of the objects' centres: resting on the table (z = −0.325).
const Z: f64 = -0.275;

/// Shape families: each a compound of MuJoCo primitives.
pub const FAMILIES: usize = 7;
/// The families only test tasks use.
pub const HELD_OUT_FAMILIES: [usize; 2] = [5, 6];
/// Hues (of [0, 1)) only test tasks use.
pub const HELD_OUT_HUES: (f64, f64) = (0.55, 0.7);

/// One object: its shape, scale, colour and dynamics.
#[derive(Clone, Debug, PartialEq)]
pub struct Object {
    pub family: usize,
    /// Multiplies the family's base size (about 5 cm across).
    pub scale: f64,
    pub rgb: [f32; 3],
    /// kg
    pub mass: f64,
    /// The slide joints' damping (N s/m): with gravity off it is the sliding friction.
    pub friction: f64,
}

impl Object {
    /// An object for a training task (`test` false) or a test task: the family and the hue from
    /// the split's own, the rest uniform.
    pub fn sample(rng: &mut impl Rng, test: bool) -> Self {
        let family = loop {
            let f = rng.random_range(0..FAMILIES);
            if HELD_OUT_FAMILIES.contains(&f) == test {
                break f;
            }
        };
        let hue = loop {
            let h: f64 = rng.random();
            if (HELD_OUT_HUES.0..HELD_OUT_HUES.1).contains(&h) == test {
                break h;
            }
        };
        Self {
            family,
            scale: rng.random_range(0.8..1.2),
            rgb: crate::render::hsv(hue as f32, rng.random_range(0.5..0.9), rng.random_range(0.6..0.95)),
            mass: rng.random_range(0.2..1.0),
            friction: rng.random_range(0.3..1.0),
        }
    }

    /// The object's geoms as MJCF (positions in its body's frame), its mass split evenly.
    fn geoms(&self, name: &str) -> String {
        let s = self.scale;
        let parts: Vec<Part> = {
            let up = [1.0, 0.0, 0.0, 0.0];
            let lying = [FRAC_1_SQRT_2, FRAC_1_SQRT_2, 0.0, 0.0];
            match self.family {
                0 => vec![("box", [0.04, 0.04, 0.05], [0.0; 3], up)],
                1 => vec![("cylinder", [0.045, 0.05, 0.0], [0.0; 3], up)],
                2 => vec![("capsule", [0.035, 0.03, 0.0], [0.0; 3], lying)],
                3 => vec![("ellipsoid", [0.055, 0.035, 0.05], [0.0; 3], up)],
                4 => vec![
                    ("box", [0.05, 0.02, 0.05], [0.0; 3], up),
                    ("box", [0.02, 0.03, 0.05], [-0.03, 0.05, 0.0], up),
                ],
                5 => vec![
                    ("cylinder", [0.03, 0.05, 0.0], [-0.035, 0.0, 0.0], up),
                    ("cylinder", [0.03, 0.05, 0.0], [0.035, 0.0, 0.0], up),
                ],
                _ => vec![
                    ("box", [0.055, 0.018, 0.05], [0.0; 3], up),
                    ("box", [0.018, 0.04, 0.05], [0.0, -0.05, 0.0], up),
                ],
            }
        };
        let mass = self.mass / parts.len() as f64;
        let [r, g, b] = self.rgb;
        parts
            .iter()
            .enumerate()
            .map(|(i, (kind, size, pos, quat))| {
                format!(
                    r#"<geom name="{name}_{i}" type="{kind}" size="{} {} {}" pos="{} {} {}" quat="{} {} {} {}" mass="{mass}" rgba="{r} {g} {b} 1" contype="1" conaffinity="1"/>"#,
                    s * size[0],
                    s * size[1],
                    s * size[2],
                    s * pos[0],
                    s * pos[1],
                    pos[2],
                    quat[0],
                    quat[1],
                    quat[2],
                    quat[3]
                )
            })
            .collect::<Vec<_>>()
            .join("\n        ")
    }
}

/// A primitive of an object: MuJoCo's geom type, size, position and orientation (w, x, y, z).
type Part = (&'static str, [f64; 3], [f64; 3], [f64; 4]);

/// One trial's scene: the objects' start poses (x, y, yaw), the arm at rest at zero angles.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    pub poses: [[f64; 3]; OBJECTS],
}

impl Layout {
    /// Gym's pusher region in front of the goal, x ∈ [−0.3, 0] and y ∈ [−0.2, 0.2] from it,
    /// each object at least 0.17 m from the goal and the two 0.12 m apart (rejection-sampled).
    pub fn sample(rng: &mut impl Rng) -> Self {
        let mut poses = [[0.0; 3]; OBJECTS];
        let mut placed = 0;
        while placed < OBJECTS {
            let d = [rng.random_range(-0.3..0.0), rng.random_range(-0.2..0.2)];
            let p = [GOAL[0] + d[0], GOAL[1] + d[1]];
            let apart = poses[..placed].iter().all(|q| (q[0] - p[0]).hypot(q[1] - p[1]) >= 0.12);
            if d[0].hypot(d[1]) >= 0.17 && apart {
                poses[placed] = [p[0], p[1], rng.random_range(-PI..PI)];
                placed += 1;
            }
        }
        Self { poses }
    }
}

/// The reference code's success test on the target object's centre over an episode.
pub fn pushed(centres: &[[f64; 2]]) -> bool {
    let near = |c: &&[f64; 2]| (c[0] - GOAL[0]).powi(2) + (c[1] - GOAL[1]).powi(2) < SUCCESS_SQ_DIST;
    centres.iter().filter(near).count() >= SUCCESS_STEPS
}

/// The arm, the table and a task's two objects in MuJoCo (one model per pair of objects).
#[derive(Clone)]
pub struct Push {
    sim: Sim,
    tip: usize,
    wrist: usize,
    /// Per object, the qpos address of its x slide (y and yaw follow).
    objects: [usize; OBJECTS],
    steps: usize,
}

impl Push {
    /// The scene with `objects`, at their poses in the model (call [`Push::reset`]).
    pub fn new(objects: &[Object; OBJECTS]) -> Result<Self, MujocoError> {
        let bodies: String = objects
            .iter()
            .enumerate()
            .map(|(i, o)| {
                format!(
                    r#"<body name="object{i}" pos="0 0 {Z}">
        <joint name="object{i}_x" type="slide" axis="1 0 0" limited="false" armature="0" damping="{d}"/>
        <joint name="object{i}_y" type="slide" axis="0 1 0" limited="false" armature="0" damping="{d}"/>
        <joint name="object{i}_yaw" type="hinge" axis="0 0 1" limited="false" armature="0" damping="0.01"/>
        {}
    </body>
    "#,
                    o.geoms(&format!("object{i}")),
                    d = o.friction,
                )
            })
            .collect();
        let xml = XML.replace("<!-- objects -->", &bodies);
        let sim = Sim::new(mujoco::load_xml(&xml, "push.xml")?, "push.xml");
        let (tip, wrist) = (sim.id(Obj::Site, "tip")?, sim.id(Obj::Site, "wrist")?);
        let joint = |i: usize| -> Result<usize, MujocoError> {
            let j = sim.id(Obj::Joint, &format!("object{i}_x"))?;
            Ok(sim.joint_span(j).0)
        };
        Ok(Self {
            objects: [joint(0)?, joint(1)?],
            tip,
            wrist,
            sim,
            steps: 0,
        })
    }

    /// Starts a trial: the arm at rest at zero angles, the objects at `layout`'s poses.
    pub fn reset(&mut self, layout: &Layout) {
        self.sim.reset(None);
        for (a, pose) in self.objects.iter().zip(&layout.poses) {
            self.sim.qpos_mut()[*a..*a + 3].copy_from_slice(pose);
        }
        self.sim.refresh();
        self.steps = 0;
    }

    /// One control step with actions in [−1, 1] (clamped; torques of ±2 N m, Gym's).
    pub fn step(&mut self, action: [f64; ACT_DIM]) -> Result<(), MujocoError> {
        let ctrl = action.map(|a| a.clamp(-1.0, 1.0));
        self.sim.step(&ctrl, FRAME_SKIP, self.steps)?;
        self.steps += 1;
        Ok(())
    }

    /// Object `i`'s pose in the plane: x, y, yaw.
    pub fn pose(&self, i: usize) -> [f64; 3] {
        let q = Physics::qpos(&self.sim);
        let a = self.objects[i];
        [q[a], q[a + 1], q[a + 2]]
    }

    /// The end effector (between the fingertips).
    pub fn tip(&self) -> [f64; 3] {
        self.sim.site_xpos(self.tip)
    }

    /// Where the end effector and the wrist (the palm's centre, 0.1 m behind it along the
    /// fingers) would be with the arm's joint angles at `angles`, the scene left as it was
    /// (forward kinematics for a scripted expert's inverse kinematics).
    pub fn hand_at(&mut self, angles: &[f64; ACT_DIM]) -> [[f64; 3]; 2] {
        let saved = self.sim.save();
        self.sim.qpos_mut()[..ACT_DIM].copy_from_slice(angles);
        self.sim.refresh();
        let hand = [self.tip(), self.sim.site_xpos(self.wrist)];
        self.sim.restore(&saved);
        hand
    }

    /// The scene's whole integration state (MuJoCo's: time, positions, speeds, warm start): everything
    /// its future depends on, for planning experts.
    pub fn state(&self) -> Vec<f64> {
        self.sim.save()
    }

    /// Puts the scene in `state` (from [`Push::state`]).
    pub fn set_state(&mut self, state: &[f64]) {
        self.sim.restore(state);
    }

    /// What a state-based policy sees: the arm's joint angles and speeds, the end effector, and
    /// both objects' poses in the order the task gives them.
    pub fn observation(&self) -> [f64; OBS_DIM] {
        let mut o = [0.0; OBS_DIM];
        o[..ACT_DIM].copy_from_slice(&Physics::qpos(&self.sim)[..ACT_DIM]);
        o[ACT_DIM..2 * ACT_DIM].copy_from_slice(&Physics::qvel(&self.sim)[..ACT_DIM]);
        o[2 * ACT_DIM..OBJECTS_AT].copy_from_slice(&self.tip());
        for i in 0..OBJECTS {
            let [x, y, yaw] = self.pose(i);
            o[OBJECTS_AT + 4 * i..OBJECTS_AT + 4 * i + 4].copy_from_slice(&[x, y, yaw.cos(), yaw.sin()]);
        }
        o
    }
}

#[cfg(test)]
mod tests;
