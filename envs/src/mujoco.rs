//! The only module that talks to MuJoCo's physics (through `mujoco-rs`, linked against the library
//! that `scripts/setup.sh` unpacks from the PyPI wheel); `render` beside it talks to its renderer.
//! Everything above them sees names, indices and `f64` slices, so another simulator binding plugs
//! in here alone.

use mujoco_rs::mujoco_c::{_mjtObjBase as ObjBase, mjtIntegrator, mjtJoint, mjtState, mjtWarning};
use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_auxiliary::MjVfs;
use mujoco_rs::wrappers::mj_model::traits::ModelType;
use std::path::Path;
use std::sync::{Arc, Once};

/// The MuJoCo version Limber is built and tested against.
pub const MUJOCO_VERSION: &str = "3.17.0";

/// Errors from loading or stepping a MuJoCo model.
#[derive(Debug, thiserror::Error)]
pub enum MujocoError {
    #[error("MuJoCo could not load {what}: {message}")]
    Load { what: String, message: String },
    #[error("{model} has no {kind} named '{name}'")]
    MissingName {
        model: String,
        kind: &'static str,
        name: String,
    },
    #[error("simulation of {model} diverged at step {step}: MuJoCo warned {warning}")]
    Diverged {
        model: String,
        step: usize,
        warning: &'static str,
    },
}

/// The version string of the linked MuJoCo library (e.g. "3.17.0").
pub fn linked_version() -> String {
    mujoco_rs::mujoco_version().to_string()
}

/// Routes MuJoCo's messages to the `log` crate instead of stdout and `MUJOCO_LOG.TXT`; warnings
/// that matter are read from `mjData.warning` and become errors (see [`Sim::step`]).
fn quiet_logging() {
    static ONCE: Once = Once::new();
    // SAFETY: runs once, before this process loads its first model through this module.
    ONCE.call_once(|| unsafe { mujoco_rs::logging::install_logging_hook() });
}

fn compile(load: impl FnOnce() -> Result<MjModel, MjModelError>, what: &str) -> Result<MjModel, MujocoError> {
    quiet_logging();
    load().map_err(|e| MujocoError::Load {
        what: what.into(),
        message: e.to_string(),
    })
}

/// Compiles an MJCF model given as a string.
pub fn load_xml(xml: &str, what: &str) -> Result<MjModel, MujocoError> {
    compile(|| MjModel::from_xml_string(xml), what)
}

/// Compiles `main` from in-memory files (for the embedded assets and their `<include>`s).
pub fn load_xml_files(main: &str, files: &[(&str, &str)]) -> Result<MjModel, MujocoError> {
    compile(
        || {
            let mut vfs = MjVfs::new();
            for (name, text) in files {
                vfs.add_from_buffer(name, text.as_bytes())?;
            }
            MjModel::from_xml_vfs(main, &vfs)
        },
        main,
    )
}

/// Compiles an MJCF file from disk (its `<include>`s resolve next to it).
pub fn load_xml_path(path: &Path) -> Result<MjModel, MujocoError> {
    let what = path.display().to_string();
    if !path.is_file() {
        return Err(MujocoError::Load {
            what,
            message: "no such file".into(),
        });
    }
    compile(|| MjModel::from_xml(path), &what)
}

/// Kinds of named MuJoCo objects an environment looks up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Obj {
    Body,
    Joint,
    Geom,
    Actuator,
    Hfield,
    Key,
    Camera,
    Site,
}

impl Obj {
    pub(crate) fn raw(self) -> ObjBase {
        match self {
            Obj::Body => ObjBase::mjOBJ_BODY,
            Obj::Joint => ObjBase::mjOBJ_JOINT,
            Obj::Geom => ObjBase::mjOBJ_GEOM,
            Obj::Actuator => ObjBase::mjOBJ_ACTUATOR,
            Obj::Hfield => ObjBase::mjOBJ_HFIELD,
            Obj::Key => ObjBase::mjOBJ_KEY,
            Obj::Camera => ObjBase::mjOBJ_CAMERA,
            Obj::Site => ObjBase::mjOBJ_SITE,
        }
    }

    fn label(self) -> &'static str {
        match self {
            Obj::Body => "body",
            Obj::Joint => "joint",
            Obj::Geom => "geom",
            Obj::Actuator => "actuator",
            Obj::Hfield => "height field",
            Obj::Key => "keyframe",
            Obj::Camera => "camera",
            Obj::Site => "site",
        }
    }
}

/// The warnings after which a simulation's state is garbage (MuJoCo resets it on a bad qacc).
const FATAL_WARNINGS: [(mjtWarning, &str); 3] = [
    (mjtWarning::mjWARN_BADQPOS, "bad qpos (NaN, inf or huge)"),
    (mjtWarning::mjWARN_BADQVEL, "bad qvel (NaN, inf or huge)"),
    (mjtWarning::mjWARN_BADQACC, "bad qacc (unstable simulation)"),
];

/// The full integration state (time, qpos, qvel, act, warm start, ...), for save/restore.
const STATE: u32 = mjtState::mjSTATE_INTEGRATION as u32;

/// What observations are read from: a [`Sim`] or a [`SharedSim`].
pub trait Physics {
    fn qpos(&self) -> &[f64];
    fn qvel(&self) -> &[f64];
    /// Centre of mass of a body's subtree (world frame).
    fn subtree_com(&self, body: usize) -> [f64; 3];
    /// A body's orientation as a row-major 3×3 matrix.
    fn xmat(&self, body: usize) -> [f64; 9];
}

macro_rules! impl_physics {
    ($t:ty) => {
        impl Physics for $t {
            fn qpos(&self) -> &[f64] {
                self.data.qpos()
            }
            fn qvel(&self) -> &[f64] {
                self.data.qvel()
            }
            fn subtree_com(&self, body: usize) -> [f64; 3] {
                self.data.subtree_com()[body]
            }
            fn xmat(&self, body: usize) -> [f64; 9] {
                self.data.xmat()[body]
            }
        }
    };
}
impl_physics!(Sim);
impl_physics!(SharedSim);

/// One simulation: a model of its own (perturbations edit it) and its data.
pub struct Sim {
    data: MjData<Box<MjModel>>,
    name: String,
}

impl Clone for Sim {
    fn clone(&self) -> Self {
        let mut sim = Sim::new(self.data.model().clone(), &self.name);
        sim.restore(&self.save());
        sim
    }
}

impl Sim {
    pub fn new(model: MjModel, name: &str) -> Self {
        Self {
            data: MjData::new(Box::new(model)),
            name: name.into(),
        }
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// The id of a named object, or an error naming it.
    pub fn id(&self, obj: Obj, name: &str) -> Result<usize, MujocoError> {
        self.model()
            .name_to_id(obj.raw(), name)
            .ok_or_else(|| MujocoError::MissingName {
                model: self.name.clone(),
                kind: obj.label(),
                name: name.into(),
            })
    }

    pub fn has(&self, obj: Obj, name: &str) -> bool {
        self.model().name_to_id(obj.raw(), name).is_some()
    }

    pub fn nq(&self) -> usize {
        self.model().ffi().nq as usize
    }

    pub fn nv(&self) -> usize {
        self.model().ffi().nv as usize
    }

    pub fn nu(&self) -> usize {
        self.model().ffi().nu as usize
    }

    pub fn timestep(&self) -> f64 {
        self.model().opt().timestep
    }

    /// (qpos address, qvel address, qpos width, qvel width) of a joint.
    pub fn joint_span(&self, joint: usize) -> (usize, usize, usize, usize) {
        let m = self.model();
        let (qa, va) = (m.jnt_qposadr()[joint] as usize, m.jnt_dofadr()[joint] as usize);
        let (nq, nv) = match m.jnt_type()[joint] {
            mjtJoint::mjJNT_FREE => (7, 6),
            mjtJoint::mjJNT_BALL => (4, 3),
            _ => (1, 1),
        };
        (qa, va, nq, nv)
    }

    pub fn ctrl_range(&self, actuator: usize) -> [f64; 2] {
        self.model().actuator_ctrlrange()[actuator]
    }

    pub fn body_mass(&self, body: usize) -> f64 {
        self.model().body_mass()[body]
    }

    /// Resets to the model's defaults, or to keyframe `key`, then computes derived quantities.
    pub fn reset(&mut self, key: Option<usize>) {
        match key {
            Some(k) => self.data.reset_keyframe(k).expect("keyframe id checked by the caller"),
            None => self.data.reset(),
        }
        self.refresh();
    }

    pub fn qpos_mut(&mut self) -> &mut [f64] {
        self.data.qpos_mut()
    }

    pub fn qvel_mut(&mut self) -> &mut [f64] {
        self.data.qvel_mut()
    }

    /// A site's position (world frame), current after a step or [`Sim::refresh`].
    pub fn site_xpos(&self, site: usize) -> [f64; 3] {
        self.data.site_xpos()[site]
    }

    pub fn ctrl(&self) -> &[f64] {
        self.data.ctrl()
    }

    /// Sets the Cartesian force/torque on a body (world frame, at its centre of mass).
    pub fn set_body_force(&mut self, body: usize, wrench: [f64; 6]) {
        self.data.xfrc_applied_mut()[body] = wrench;
    }

    /// After editing the state or the model by hand: observations made current again.
    pub fn refresh(&mut self) {
        settle(&mut self.data);
    }

    /// Writes `ctrl` and runs `frame_skip` physics steps, leaving observations current for the
    /// new state (see [`advance`]). A MuJoCo warning that the state went bad is an error naming
    /// the step; the caller resets.
    pub fn step(&mut self, ctrl: &[f64], frame_skip: usize, step_index: usize) -> Result<(), MujocoError> {
        let before = self.warning_counts();
        advance(&mut self.data, ctrl, frame_skip);
        let after = self.warning_counts();
        if let Some(i) = (0..FATAL_WARNINGS.len()).find(|&i| after[i] > before[i]) {
            return Err(MujocoError::Diverged {
                model: self.name.clone(),
                step: step_index,
                warning: FATAL_WARNINGS[i].1,
            });
        }
        Ok(())
    }

    fn warning_counts(&self) -> [i32; 3] {
        let w = self.data.warning();
        FATAL_WARNINGS.map(|(k, _)| w[k as usize].number)
    }

    /// The integration state, for planning with the true model.
    pub fn save(&self) -> Vec<f64> {
        self.data.state(STATE).into_vec()
    }

    pub fn restore(&mut self, state: &[f64]) {
        self.data.set_state(state, STATE).expect("state saved from this model");
        self.refresh();
    }

    // Model edits for perturbations. Each writes values into arrays of fixed size, which MuJoCo
    // allows at run time; no size, address or topology changes.

    fn model_mut(&mut self) -> &mut MjModel {
        // SAFETY: callers below only overwrite values; every size and address stays the same.
        unsafe { self.data.model_mut() }
    }

    pub fn dof_damping(&self, dof: usize) -> f64 {
        self.model().dof_damping()[dof]
    }

    pub fn set_dof_damping(&mut self, dof: usize, damping: f64) {
        self.model_mut().dof_damping_mut()[dof] = damping;
    }

    pub fn geom_friction(&self, geom: usize) -> [f64; 3] {
        self.model().geom_friction()[geom]
    }

    pub fn set_geom_friction(&mut self, geom: usize, friction: [f64; 3]) {
        self.model_mut().geom_friction_mut()[geom] = friction;
    }

    pub fn geom_size(&self, geom: usize) -> [f64; 3] {
        self.model().geom_size()[geom]
    }

    pub fn set_geom_size(&mut self, geom: usize, size: [f64; 3]) {
        self.model_mut().geom_size_mut()[geom] = size;
    }

    pub fn geom_pos(&self, geom: usize) -> [f64; 3] {
        self.model().geom_pos()[geom]
    }

    pub fn set_geom_pos(&mut self, geom: usize, pos: [f64; 3]) {
        self.model_mut().geom_pos_mut()[geom] = pos;
    }

    pub fn geom_rgba(&self, geom: usize) -> [f32; 4] {
        self.model().geom_rgba()[geom]
    }

    pub fn set_geom_rgba(&mut self, geom: usize, rgba: [f32; 4]) {
        self.model_mut().geom_rgba_mut()[geom] = rgba;
    }

    /// (rows, columns, [x half-extent, y half-extent, z scale, base]) of a height field.
    pub fn hfield_shape(&self, hfield: usize) -> (usize, usize, [f64; 4]) {
        let m = self.model();
        (
            m.hfield_nrow()[hfield] as usize,
            m.hfield_ncol()[hfield] as usize,
            m.hfield_size()[hfield],
        )
    }

    /// Overwrites a height field's elevation data (row-major, values in [0, 1]).
    pub fn set_hfield(&mut self, hfield: usize, data: &[f32]) {
        let (rows, cols, _) = self.hfield_shape(hfield);
        assert_eq!(data.len(), rows * cols, "height field data size");
        let adr = self.model().hfield_adr()[hfield] as usize;
        self.model_mut().hfield_data_mut()[adr..adr + data.len()].copy_from_slice(data);
    }

    /// A bare `mj_step` loop on a copy of this model and state, replaying `ctrls` (steps × nu):
    /// the baseline `limber bench env` compares the env with. Returns the final qpos[0].
    pub fn raw_steps(&self, ctrls: &[f64], frame_skip: usize) -> f64 {
        let mut data = MjData::new(self.model());
        self.data.copy_to(&mut data).expect("same model");
        for ctrl in ctrls.chunks(self.nu()) {
            data.ctrl_mut().copy_from_slice(ctrl);
            for _ in 0..frame_skip {
                data.step();
            }
        }
        data.qpos()[0]
    }

    /// The data (and through it the model) for MuJoCo's renderer in [`crate::render`].
    pub(crate) fn data_mut(&mut self) -> &mut MjData<Box<MjModel>> {
        &mut self.data
    }

    /// Makes the offscreen framebuffer at least `width` × `height`; a visual setting only.
    pub(crate) fn ensure_offscreen(&mut self, width: usize, height: usize) {
        let global = &mut self.model_mut().vis_mut().global;
        global.offwidth = global.offwidth.max(width as i32);
        global.offheight = global.offheight.max(height as i32);
    }

    /// Turns off multisampling of the offscreen buffer: on a software rasterizer its resolve pass
    /// costs more than drawing a small scene.
    pub(crate) fn no_multisampling(&mut self) {
        self.model_mut().vis_mut().quality.offsamples = 0;
    }

    /// Turns off reflections and, with `shadows` false, shadows: the two extra render passes that
    /// cost most on a software rasterizer. Visual settings only.
    pub(crate) fn cheap_visuals(&mut self, shadows: bool) {
        let m = self.model_mut();
        m.mat_reflectance_mut().iter_mut().for_each(|r| *r = 0.0);
        if !shadows {
            m.light_castshadow_mut().iter_mut().for_each(|c| *c = false);
        }
    }

    /// A shared, read-only copy of the current (perturbed) model, for parallel rollouts.
    pub fn shared_model(&self) -> Arc<MjModel> {
        Arc::new(self.model().clone())
    }
}

/// RK4 models integrate with `mj_step` only (`mj_step2` falls back to Euler).
fn is_rk4(model: &MjModel) -> bool {
    model.opt().integrator == mjtIntegrator::mjINT_RK4 as i32
}

/// Makes what observations read (positions, orientations, centres of mass) current for the
/// present state. For Euler and implicit models this is `mj_step1`, the first half of the next
/// step, so [`advance`] costs exactly one `mj_step`; RK4 models get kinematics only.
fn settle<M: ModelType>(data: &mut MjData<M>) {
    if is_rk4(data.model()) {
        data.kinematics();
        data.com_pos();
    } else {
        data.step1();
    }
}

/// One control step: `ctrl`, then `frame_skip` physics steps, leaving observations current.
/// For Euler and implicit models this is dm_control's split stepping, `mj_step2` then `mj_step1`
/// (the trajectory is that of `mj_step`, checked against the Python bindings); it requires
/// [`settle`] after any edit of the state. RK4 models run `mj_step`, then kinematics.
fn advance<M: ModelType>(data: &mut MjData<M>, ctrl: &[f64], frame_skip: usize) {
    data.ctrl_mut().copy_from_slice(ctrl);
    if is_rk4(data.model()) {
        for _ in 0..frame_skip {
            data.step();
        }
        data.kinematics();
        data.com_pos();
    } else {
        for _ in 0..frame_skip {
            data.step2();
            data.step1();
        }
    }
}

/// A simulation over a model shared between threads: one per rayon worker, for rollouts with
/// the true dynamics (the oracle planner). Its model is fixed; perturbations edit a [`Sim`].
pub struct SharedSim {
    data: MjData<Arc<MjModel>>,
    model: Arc<MjModel>,
}

impl SharedSim {
    pub fn new(model: Arc<MjModel>) -> Self {
        Self {
            data: MjData::new(model.clone()),
            model,
        }
    }

    pub fn restore(&mut self, state: &[f64]) {
        self.data.set_state(state, STATE).expect("state saved from this model");
        settle(&mut self.data);
    }

    pub fn save_into(&self, state: &mut [f64]) {
        self.data.read_state_into(STATE, state);
    }

    /// Another simulation over the same shared model.
    pub fn sibling(&self) -> Self {
        Self::new(self.model.clone())
    }

    /// Physics steps with `ctrl`; `false` if MuJoCo reported that the state went bad.
    pub fn step(&mut self, ctrl: &[f64], frame_skip: usize) -> bool {
        let count = |d: &MjData<Arc<MjModel>>| FATAL_WARNINGS.map(|(k, _)| d.warning()[k as usize].number);
        let before = count(&self.data);
        advance(&mut self.data, ctrl, frame_skip);
        count(&self.data) == before
    }
}
