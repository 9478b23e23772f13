//! MuJoCo's own renderer, offscreen through EGL (Mesa's software rasterizer where there is no GPU),
//! and the scene's geoms as data for 3-D viewers. Both show a [`Snapshot`] of a rollout on a copy
//! of its env, so the env being controlled is never touched and a rollout can be drawn afterwards.

use crate::env::{Env, EnvError, EnvKind, EnvState};
use crate::mujoco::{MujocoError, Obj};
use crate::perturb::Perturbation;
use crate::reach::{Layout, Reach};
use mujoco_rs::mujoco_c::_mjtGeomBase as GeomType;
use mujoco_rs::prelude::*;
use mujoco_rs::renderer::{MjRenderer, RendererError};

/// The RGB colour (each in [0, 1]) of hue `h` ∈ [0, 1), saturation `s` and value `v`: how the
/// domains colour their targets and objects.
pub fn hsv(h: f32, s: f32, v: f32) -> [f32; 3] {
    let h6 = h * 6.0;
    let f = h6 - h6.floor();
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    match h6.floor() as i32 % 6 {
        0 => [v, t, p],
        1 => [q, v, p],
        2 => [p, v, t],
        3 => [p, q, v],
        4 => [t, p, v],
        _ => [v, p, q],
    }
}

/// The Debian packages that give EGL on Mesa's software rasterizer.
pub const EGL_PACKAGES: &str = "libegl1 libegl-mesa0 libgl1-mesa-dri";

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("rendering needs EGL, which found no usable device ({0}); on Debian: apt-get install {EGL_PACKAGES}")]
    NoEgl(String),
    #[error("render {what}: {message}")]
    Render { what: String, message: String },
    #[error("{env} has no camera named '{name}' (camera: auto, free or a camera of the MJCF)")]
    NoCamera { env: EnvKind, name: String },
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Mujoco(#[from] MujocoError),
}

/// Where the picture is taken from.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub enum Camera {
    /// A side view that follows the torso (cheetah, ant), a fixed view of the reach (arm).
    #[default]
    Auto,
    /// A fixed view of the whole model.
    Free,
    /// A camera of the MJCF, by name.
    Named(String),
}

impl std::str::FromStr for Camera {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "" => return Err("an empty camera name (auto, free or a camera of the MJCF)".into()),
            "auto" => Camera::Auto,
            "free" => Camera::Free,
            name => Camera::Named(name.into()),
        })
    }
}

/// Resolution and camera of a [`Renderer`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RenderOptions {
    pub width: usize,
    pub height: usize,
    pub camera: Camera,
    /// Shadows cost about ten times the frame on Mesa's software rasterizer (docs/guides/training-and-rollouts.md, "Videos");
    /// reflections are always off for the same reason.
    pub shadows: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            width: 320,
            height: 240,
            camera: Camera::Auto,
            shadows: false,
        }
    }
}

/// What a frame shows: the physics state and the perturbation in force.
#[derive(Clone, Debug)]
pub struct Snapshot {
    pub state: EnvState,
    pub perturbation: Perturbation,
}

impl Snapshot {
    pub fn of(env: &Env) -> Self {
        Self {
            state: env.save_state(),
            perturbation: env.perturbation().clone(),
        }
    }
}

/// A copy of an env that is put into a snapshot's state and perturbation on demand.
#[derive(Clone)]
struct Replay {
    env: Env,
}

impl Replay {
    /// Puts the copy into `s`; `Ok(true)` when the perturbation changed (the model was edited).
    fn show(&mut self, s: &Snapshot) -> Result<bool, EnvError> {
        let changed = *self.env.perturbation() != s.perturbation;
        if changed {
            self.env.apply(s.perturbation.clone())?;
        }
        self.env.restore_state(&s.state);
        Ok(changed)
    }
}

/// An offscreen renderer of one env. It holds a GL context, so it is not `Send`: make it on the
/// thread that draws.
pub struct Renderer {
    replay: Replay,
    gl: MjRenderer,
    options: RenderOptions,
}

impl Renderer {
    /// Opens the GL context at once, so a machine without EGL fails before any work is done.
    pub fn new(env: &Env, options: &RenderOptions) -> Result<Self, RenderError> {
        let kind = env.kind();
        let fail = |e: RendererError| match e {
            RendererError::GlutinError(g) => RenderError::NoEgl(g.to_string()),
            other => RenderError::Render {
                what: kind.to_string(),
                message: other.to_string(),
            },
        };
        if options.width == 0 || options.height == 0 {
            return Err(RenderError::Render {
                what: kind.to_string(),
                message: format!("a {}×{} picture", options.width, options.height),
            });
        }
        let mut replay = Replay { env: env.clone() };
        let sim = replay.env.sim_mut();
        sim.ensure_offscreen(options.width, options.height);
        sim.cheap_visuals(options.shadows);
        let camera = match &options.camera {
            Camera::Auto if kind == EnvKind::Arm => {
                // From the front right and above: the reach, the object and the target in view.
                let mut c = MjvCamera::new_free(sim.data_mut().model());
                c.lookat = [0.35, -0.1, -0.25];
                c.distance = 2.0;
                c.azimuth = 225.0;
                c.elevation = -35.0;
                c
            }
            Camera::Auto => {
                // A side view that follows the torso (the ant from higher up: it walks in the plane).
                let torso = sim.id(Obj::Body, "torso")?;
                let mut c = MjvCamera::new_tracking(torso);
                let ant = kind == EnvKind::Ant;
                c.distance = if ant { 5.0 } else { 3.5 };
                c.azimuth = 90.0;
                c.elevation = if ant { -35.0 } else { -10.0 };
                c
            }
            Camera::Free => MjvCamera::new_free(sim.data_mut().model()),
            Camera::Named(name) => {
                if !sim.has(Obj::Camera, name) {
                    return Err(RenderError::NoCamera {
                        env: kind,
                        name: name.clone(),
                    });
                }
                MjvCamera::new_fixed(sim.id(Obj::Camera, name)?)
            }
        };
        let gl = MjRenderer::builder()
            .width(options.width as u32)
            .height(options.height as u32)
            .rgb(true)
            .depth(false)
            .num_visual_user_geom(2)
            .camera(camera)
            .build(sim.data_mut().model())
            .map_err(fail)?;
        Ok(Self {
            replay,
            gl,
            options: options.clone(),
        })
    }

    pub fn options(&self) -> &RenderOptions {
        &self.options
    }

    /// The frame of `s`: RGB, row-major from the top-left, width × height × 3 bytes.
    pub fn render(&mut self, s: &Snapshot) -> Result<&[u8], RenderError> {
        let kind = self.replay.env.kind();
        let fail = |e: RendererError| RenderError::Render {
            what: kind.to_string(),
            message: e.to_string(),
        };
        let edited = self.replay.show(s)?;
        let sim = self.replay.env.sim_mut();
        if edited && sim.has(Obj::Hfield, "terrain") {
            // Height fields live on the GL side and are uploaded again when a terrain changes.
            let h = sim.id(Obj::Hfield, "terrain")?;
            self.gl.update_hfield_from(sim.data_mut().model(), h).map_err(fail)?;
        }
        let data = sim.data_mut();
        let scene = self.gl.user_scene_mut();
        scene.clear_geom();
        if let Perturbation::ObjectForce { g } = s.perturbation {
            // The force on the carried object, as an arrow onto its top (off it for an upward
            // force), 0.15 m per unit of g: below the object it would hide in the gripper.
            let object = data
                .model()
                .name_to_id(Obj::Body.raw(), "object")
                .expect("checked at load");
            let c = data.xipos()[object];
            let (near, far) = ([c[0], c[1], c[2] + 0.04], [c[0], c[1], c[2] + 0.04 + 0.15 * g.abs()]);
            let (from, to) = if g >= 0.0 { (far, near) } else { (near, far) };
            // SAFETY: a fresh user geom keeps the material, texture and object ids create_geom sets
            // to none, which is what a decoration needs.
            unsafe { scene.create_geom(MjtGeom::mjGEOM_ARROW, None, None, None, Some([1.0, 0.6, 0.0, 1.0])) }
                .connect(0.03, from, to);
        }
        self.gl.sync_data(data).map_err(fail)?;
        self.gl.render().map_err(fail)?;
        Ok(self.gl.rgb_flat().expect("RGB rendering is on"))
    }
}

/// A geom's shape, as 3-D viewers draw it. Sizes are MuJoCo's (half-extents and radii).
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    Plane,
    Sphere,
    Capsule,
    Ellipsoid,
    Cylinder,
    Box,
    /// Elevations in [0, 1] (row-major, `rows` × `cols`), scaled by `size[2]` above `-size[3]`;
    /// `size[0..2]` are the x and y half-extents.
    HeightField {
        rows: usize,
        cols: usize,
        size: [f64; 4],
        data: Vec<f32>,
    },
    Mesh,
}

/// One geom of a snapshot's scene, in the world frame.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneGeom {
    pub name: String,
    pub shape: Shape,
    pub size: [f64; 3],
    pub pos: [f64; 3],
    /// Orientation, a row-major 3×3 rotation matrix (MuJoCo's `geom_xmat`).
    pub rot: [f64; 9],
    pub rgba: [f32; 4],
    /// Fixed to the world (the floor, a terrain), so viewers may send it once.
    pub fixed: bool,
}

/// The geoms of an env's snapshots, for viewers that draw the scene themselves (Foxglove's 3-D
/// panel). Needs no GL.
#[derive(Clone)]
pub struct Scene {
    replay: Replay,
}

impl Scene {
    pub fn new(env: &Env) -> Self {
        Self {
            replay: Replay { env: env.clone() },
        }
    }

    /// Every visible geom (group 0–2, as MuJoCo's viewer shows by default) in the state `s`.
    pub fn geoms(&mut self, s: &Snapshot) -> Result<Vec<SceneGeom>, EnvError> {
        self.replay.show(s)?;
        let data = self.replay.env.sim_mut().data_mut();
        let m = data.model();
        let mut out = vec![];
        for g in 0..m.ffi().ngeom as usize {
            if m.geom_group()[g] > 2 || m.geom_rgba()[g][3] == 0.0 {
                continue;
            }
            let shape = match m.geom_type()[g] {
                GeomType::mjGEOM_PLANE => Shape::Plane,
                GeomType::mjGEOM_SPHERE => Shape::Sphere,
                GeomType::mjGEOM_CAPSULE => Shape::Capsule,
                GeomType::mjGEOM_ELLIPSOID => Shape::Ellipsoid,
                GeomType::mjGEOM_CYLINDER => Shape::Cylinder,
                GeomType::mjGEOM_BOX => Shape::Box,
                GeomType::mjGEOM_HFIELD => {
                    let h = m.geom_dataid()[g] as usize;
                    let (rows, cols) = (m.hfield_nrow()[h] as usize, m.hfield_ncol()[h] as usize);
                    let adr = m.hfield_adr()[h] as usize;
                    Shape::HeightField {
                        rows,
                        cols,
                        size: m.hfield_size()[h],
                        data: m.hfield_data()[adr..adr + rows * cols].to_vec(),
                    }
                }
                GeomType::mjGEOM_MESH => Shape::Mesh,
                _ => continue,
            };
            // A material's colour shows where the geom keeps MuJoCo's default grey.
            let mat = m.geom_matid()[g];
            let rgba = if mat >= 0 && m.geom_rgba()[g] == [0.5, 0.5, 0.5, 1.0] {
                m.mat_rgba()[mat as usize]
            } else {
                m.geom_rgba()[g]
            };
            out.push(SceneGeom {
                name: m.id_to_name(Obj::Geom.raw(), g).unwrap_or_default().to_string(),
                shape,
                size: m.geom_size()[g],
                pos: data.geom_xpos()[g],
                rot: data.geom_xmat()[g],
                rgba,
                fixed: m.geom_bodyid()[g] == 0,
            });
        }
        Ok(out)
    }
}

/// The reaching domain's camera: the straight-down view (MJCF camera `top`) that vision policies
/// see, at their image size. It draws a copy of the arm, so the arm being controlled is untouched.
pub struct ReachCamera {
    reach: Reach,
    gl: MjRenderer,
}

impl ReachCamera {
    pub fn new(width: usize, height: usize) -> Result<Self, RenderError> {
        let fail = |e: RendererError| match e {
            RendererError::GlutinError(g) => RenderError::NoEgl(g.to_string()),
            other => RenderError::Render {
                what: "reach".into(),
                message: other.to_string(),
            },
        };
        let mut reach = Reach::new()?;
        let sim = reach.sim_mut();
        sim.ensure_offscreen(width, height);
        sim.cheap_visuals(false);
        sim.no_multisampling();
        let camera = MjvCamera::new_fixed(sim.id(Obj::Camera, "top")?);
        let gl = MjRenderer::builder()
            .width(width as u32)
            .height(height as u32)
            .rgb(true)
            .depth(false)
            .camera(camera)
            .build(sim.data_mut().model())
            .map_err(fail)?;
        Ok(Self { reach, gl })
    }

    /// The picture of the arm in `state` (joint angles and speeds) among `layout`'s targets:
    /// RGB, row-major from the top-left, width × height × 3 bytes.
    pub fn render(&mut self, layout: &Layout, state: [f64; 4]) -> Result<&[u8], RenderError> {
        let fail = |e: RendererError| RenderError::Render {
            what: "reach".into(),
            message: e.to_string(),
        };
        if self.reach.layout() != layout {
            self.reach.reset(layout);
        }
        self.reach.set_state(state);
        let data = self.reach.sim_mut().data_mut();
        self.gl.sync_data(data).map_err(fail)?;
        self.gl.render().map_err(fail)?;
        Ok(self.gl.rgb_flat().expect("RGB rendering is on"))
    }
}
