//! The environments: observations, actions, rewards, resets and perturbations on top of a
//! [`Sim`]. Everything here is addressed by MuJoCo names, so a user's own MJCF with the same joint,
//! body, geom and actuator names works (a missing name is an error that names it).

use crate::mujoco::{self, MujocoError, Obj, Physics, Sim};
use crate::perturb::{Perturbation, Schedule, Terrain, PIER_BLOCKS, TERRAIN_COLUMNS};
use crate::reward::Reward;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution as _, Normal};
use std::path::Path;

pub(crate) use crate::kind::CHEETAH_ACTUATORS;
pub use crate::kind::{EnvKind, ASSETS};
use crate::kind::{ANT_LEG_GEOMS, ARM_JOINTS};
pub(crate) use crate::obs::ObsSpec;

const RED: [f32; 4] = [0.9, 0.1, 0.1, 1.0];

/// Errors from an env.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    #[error(transparent)]
    Mujoco(#[from] MujocoError),
    #[error("{env}: action has {got} entries, expected {expected}")]
    ActionLength { env: EnvKind, expected: usize, got: usize },
    #[error("{env}: action[{index}] is {value}, not a finite number")]
    NonFiniteAction { env: EnvKind, index: usize, value: f64 },
    #[error("{env}: observation[{index}] ({name}) became {value} at step {step}")]
    NonFiniteObservation {
        env: EnvKind,
        index: usize,
        name: String,
        value: f64,
        step: usize,
    },
    #[error("{env}: {perturbation} does not apply to this env")]
    WrongPerturbation { env: EnvKind, perturbation: String },
    #[error("{env}: step() called before reset() (or after the simulation diverged)")]
    NotReset { env: EnvKind },
}

/// Agent actions in [-1, 1] to MuJoCo controls: each component scaled by its actuator's gain (1
/// nominal, 0 disabled), then rescaled to the actuator's control range (`lb + (a + 1)(ub − lb)/2`)
/// and clipped.
#[derive(Clone, Debug)]
pub(crate) struct Controls {
    actuators: Vec<usize>,
    ranges: Vec<[f64; 2]>,
    gains: Vec<f64>,
}

impl Controls {
    pub(crate) fn write(&self, action: &[f64], ctrl: &mut [f64]) {
        for (i, &a) in action.iter().enumerate() {
            let a = match self.gains[i] {
                0.0 => 0.0,
                g => g * a.clamp(-1.0, 1.0),
            };
            let [lb, ub] = self.ranges[i];
            ctrl[self.actuators[i]] = (lb + (a + 1.0) * (ub - lb) / 2.0).clamp(lb, ub);
        }
    }
}

/// A geom's values as loaded: (id, size, pos, rgba, friction).
type GeomValues = (usize, [f64; 3], [f64; 3], [f32; 4], [f64; 3]);

/// Model values a perturbation may change, as loaded, so the next one starts from the nominal world.
#[derive(Clone, Debug)]
struct Nominal {
    geoms: Vec<GeomValues>,
    /// (dof, damping)
    dofs: Vec<(usize, f64)>,
}

/// What one step returns.
#[derive(Clone, Debug)]
pub struct Step {
    pub obs: Vec<f64>,
    pub reward: f64,
    pub info: Info,
}

/// Everything about a step besides the observation and reward.
#[derive(Clone, Debug)]
pub struct Info {
    /// Every reward term by name; they sum to the reward.
    pub reward_terms: Vec<(&'static str, f64)>,
    /// The perturbation that took effect at this step, if one did (schedules).
    pub event: Option<Perturbation>,
}

/// A saved env state (physics and step counter), restored under the current perturbation.
#[derive(Clone, Debug)]
pub struct EnvState {
    physics: Vec<f64>,
    t: usize,
    obs: Vec<f64>,
}

impl EnvState {
    /// MuJoCo's integration state.
    pub fn physics(&self) -> &[f64] {
        &self.physics
    }
}

/// An environment: a MuJoCo model with GrBAL's observations, rewards, resets and perturbations.
#[derive(Clone)]
pub struct Env {
    kind: EnvKind,
    sim: Sim,
    obs: ObsSpec,
    controls: Controls,
    reward: Reward,
    frame_skip: usize,
    init_key: Option<usize>,
    nominal: Nominal,
    schedule: Schedule,
    current: Perturbation,
    rng: StdRng,
    t: usize,
    ctrl: Vec<f64>,
    last_obs: Vec<f64>,
    ready: bool,
}

impl Env {
    /// The env on its embedded model, unperturbed.
    pub fn new(kind: EnvKind) -> Result<Self, EnvError> {
        Self::from_sim(
            kind,
            Sim::new(mujoco::load_xml_files(kind.asset(), &ASSETS)?, kind.asset()),
        )
    }

    /// The env on a user's MJCF file, which must have the same joint, body, geom and actuator names.
    pub fn from_path(kind: EnvKind, path: &Path) -> Result<Self, EnvError> {
        Self::from_sim(
            kind,
            Sim::new(mujoco::load_xml_path(path)?, &path.display().to_string()),
        )
    }

    fn from_sim(kind: EnvKind, sim: Sim) -> Result<Self, EnvError> {
        let obs = ObsSpec::build(kind, &sim)?;
        let actuators = kind
            .actuators()
            .iter()
            .map(|a| sim.id(Obj::Actuator, a))
            .collect::<Result<Vec<_>, _>>()?;
        let ranges = actuators.iter().map(|&a| sim.ctrl_range(a)).collect();
        let controls = Controls {
            gains: vec![1.0; actuators.len()],
            actuators,
            ranges,
        };
        let dt = sim.timestep();
        let reward = match kind {
            EnvKind::Arm => Reward::Distance {
                offset: obs.len() - 3,
                ctrl_cost: 0.005,
            },
            EnvKind::Ant => Reward::Forward {
                x: obs.len() - 3,
                dt,
                ctrl_cost: 0.005,
                alive: 0.05,
            },
            _ => Reward::Forward {
                x: obs.len() - 3,
                dt,
                ctrl_cost: 0.05,
                alive: 0.0,
            },
        };
        let init_key = sim
            .has(Obj::Key, "init")
            .then(|| sim.id(Obj::Key, "init"))
            .transpose()?;
        let nominal = Self::nominal(kind, &sim)?;
        let nu = sim.nu();
        let n_obs = obs.len();
        Ok(Self {
            kind,
            sim,
            obs,
            controls,
            reward,
            frame_skip: 1,
            init_key,
            nominal,
            schedule: Schedule::Fixed(Perturbation::None),
            current: Perturbation::None,
            rng: StdRng::seed_from_u64(0),
            t: 0,
            ctrl: vec![0.0; nu],
            last_obs: vec![0.0; n_obs],
            ready: false,
        })
    }

    /// Looks up (and so checks) every name a perturbation of this env touches.
    fn nominal(kind: EnvKind, sim: &Sim) -> Result<Nominal, MujocoError> {
        let geom_names: Vec<String> = match kind {
            EnvKind::Cheetah | EnvKind::CheetahSlope => CHEETAH_ACTUATORS.map(String::from).to_vec(),
            EnvKind::CheetahPier => (0..PIER_BLOCKS)
                .map(|b| format!("block_{b}"))
                .chain(CHEETAH_ACTUATORS.map(String::from))
                .collect(),
            EnvKind::Ant => ANT_LEG_GEOMS.iter().flatten().map(|g| g.to_string()).collect(),
            EnvKind::Arm => vec!["object".into()],
        };
        let geoms = geom_names
            .iter()
            .map(|g| {
                let id = sim.id(Obj::Geom, g)?;
                Ok((
                    id,
                    sim.geom_size(id),
                    sim.geom_pos(id),
                    sim.geom_rgba(id),
                    sim.geom_friction(id),
                ))
            })
            .collect::<Result<Vec<_>, MujocoError>>()?;
        let dofs = if kind == EnvKind::CheetahPier {
            (0..PIER_BLOCKS)
                .map(|b| {
                    let (_, dof, _, _) = sim.joint_span(sim.id(Obj::Joint, &format!("block_{b}"))?);
                    Ok((dof, sim.dof_damping(dof)))
                })
                .collect::<Result<Vec<_>, MujocoError>>()?
        } else {
            vec![]
        };
        if kind == EnvKind::CheetahSlope {
            let h = sim.id(Obj::Hfield, "terrain")?;
            let (_, cols, _) = sim.hfield_shape(h);
            if cols != TERRAIN_COLUMNS {
                return Err(MujocoError::Load {
                    what: sim.name().into(),
                    message: format!("height field 'terrain' has {cols} columns, expected {TERRAIN_COLUMNS}"),
                });
            }
        }
        Ok(Nominal { geoms, dofs })
    }

    pub fn kind(&self) -> EnvKind {
        self.kind
    }

    pub fn obs_dim(&self) -> usize {
        self.obs.len()
    }

    pub fn act_dim(&self) -> usize {
        self.controls.actuators.len()
    }

    /// Seconds of simulated time per step (physics timestep × frame skip).
    pub fn dt(&self) -> f64 {
        self.sim.timestep() * self.frame_skip as f64
    }

    pub fn frame_skip(&self) -> usize {
        self.frame_skip
    }

    /// A name per observation index, like Gymnasium's `observation_structure`.
    pub fn observation_layout(&self) -> &[String] {
        &self.obs.names
    }

    /// The reward, on observations; planners call [`Reward::batch`] on predicted states.
    pub fn reward_fn(&self) -> Reward {
        self.reward
    }

    /// The perturbation in force now.
    pub fn perturbation(&self) -> &Perturbation {
        &self.current
    }

    /// Steps taken since the last reset.
    pub fn t(&self) -> usize {
        self.t
    }

    /// The schedule used from the next reset on.
    pub fn set_schedule(&mut self, schedule: Schedule) {
        self.schedule = schedule;
    }

    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    /// Starts a rollout: nominal state plus GrBAL's reset noise, the schedule's first
    /// perturbation. The same seed and actions give the identical trajectory.
    pub fn reset(&mut self, seed: u64) -> Result<Vec<f64>, EnvError> {
        self.rng = StdRng::seed_from_u64(seed);
        self.t = 0;
        self.sim.reset(self.init_key);
        let first = self.schedule.at(0, &mut self.rng).unwrap_or(Perturbation::None);
        self.apply(first)?;
        self.add_reset_noise();
        self.sim.refresh();
        self.obs.fill(&self.sim, &mut self.last_obs);
        self.ready = true;
        Ok(self.last_obs.clone())
    }

    fn add_reset_noise(&mut self) {
        if self.kind == EnvKind::Arm {
            // The arm's joints start at exactly 0.5 rad with small velocities; the goal is fixed.
            for v in self.sim.qvel_mut()[..ARM_JOINTS.len()].iter_mut() {
                *v = self.rng.random_range(-0.005..0.005);
            }
            return;
        }
        let (pos, vel) = (Normal::new(0.0, 0.01).unwrap(), Normal::new(0.0, 0.1).unwrap());
        for i in 0..self.sim.nq() {
            let e = pos.sample(&mut self.rng);
            self.sim.qpos_mut()[i] += e;
        }
        for i in 0..self.sim.nv() {
            let e = vel.sample(&mut self.rng);
            self.sim.qvel_mut()[i] += e;
        }
        if let Perturbation::Terrain(t) = &self.current {
            // Start above the terrain under the cheetah (x in [-1.5, 1.5] m).
            let e = t.elevations();
            let col = |x: f64| ((x + 50.0) * (TERRAIN_COLUMNS - 1) as f64 / 100.0).round() as usize;
            let ground = e[col(-1.5)..=col(1.5)].iter().fold(0.0f64, |a, &b| a.max(b));
            let rootz = self
                .sim
                .joint_span(self.sim.id(Obj::Joint, "rootz").expect("checked"))
                .0;
            self.sim.qpos_mut()[rootz] += ground;
        }
    }

    /// Advances one control step with an agent action in [-1, 1]^A (values outside are clipped).
    pub fn step(&mut self, action: &[f64]) -> Result<Step, EnvError> {
        let env = self.kind;
        if action.len() != self.act_dim() {
            return Err(EnvError::ActionLength {
                env,
                expected: self.act_dim(),
                got: action.len(),
            });
        }
        if let Some((index, &value)) = action.iter().enumerate().find(|(_, a)| !a.is_finite()) {
            return Err(EnvError::NonFiniteAction { env, index, value });
        }
        if !self.ready {
            return Err(EnvError::NotReset { env });
        }
        let event = match self.t {
            0 => None,
            t => self.schedule.at(t, &mut self.rng),
        };
        if let Some(p) = &event {
            self.apply(p.clone())?;
        }
        self.controls.write(action, &mut self.ctrl);
        if let Err(e) = self.sim.step(&self.ctrl, self.frame_skip, self.t) {
            self.ready = false;
            return Err(e.into());
        }
        let mut obs = vec![0.0; self.obs_dim()];
        self.obs.fill(&self.sim, &mut obs);
        if let Some((index, &value)) = obs.iter().enumerate().find(|(_, o)| !o.is_finite()) {
            self.ready = false;
            return Err(EnvError::NonFiniteObservation {
                env,
                index,
                name: self.obs.names[index].clone(),
                value,
                step: self.t,
            });
        }
        let clipped: Vec<f64> = action.iter().map(|a| a.clamp(-1.0, 1.0)).collect();
        let reward_terms = self.reward.terms(&self.last_obs, &clipped, &obs);
        let reward = reward_terms.iter().map(|(_, v)| v).sum();
        self.last_obs.copy_from_slice(&obs);
        self.t += 1;
        Ok(Step {
            obs,
            reward,
            info: Info { reward_terms, event },
        })
    }

    /// Makes `p` the perturbation in force, starting from the nominal world.
    pub fn apply(&mut self, p: Perturbation) -> Result<(), EnvError> {
        let wrong = || EnvError::WrongPerturbation {
            env: self.kind,
            perturbation: p.describe(),
        };
        let ok = match &p {
            Perturbation::None => true,
            Perturbation::DisabledJoint { joint } => self.kind.is_cheetah() && *joint < CHEETAH_ACTUATORS.len(),
            Perturbation::ActuatorGains { gains } => {
                self.kind.is_cheetah()
                    && gains.len() == CHEETAH_ACTUATORS.len()
                    && gains.iter().all(|g| g.is_finite() && *g >= 0.0)
            }
            Perturbation::CrippledLeg { leg, .. } => self.kind == EnvKind::Ant && *leg < 4,
            Perturbation::Terrain(_) => self.kind == EnvKind::CheetahSlope,
            Perturbation::PierBlocks { damping, friction } => {
                self.kind == EnvKind::CheetahPier && damping.len() == PIER_BLOCKS && friction.len() == PIER_BLOCKS
            }
            Perturbation::ObjectForce { g } => self.kind == EnvKind::Arm && g.is_finite(),
        };
        if !ok {
            return Err(wrong());
        }
        self.restore_nominal();
        let geom = |name: &str| self.sim.id(Obj::Geom, name).expect("checked at load");
        match &p {
            Perturbation::None => {}
            Perturbation::DisabledJoint { joint } => {
                self.controls.gains[*joint] = 0.0;
                let g = geom(CHEETAH_ACTUATORS[*joint]);
                self.sim.set_geom_rgba(g, RED);
            }
            Perturbation::ActuatorGains { gains } => self.controls.gains.clone_from(gains),
            Perturbation::CrippledLeg { leg, shrink } => {
                let first = (2 + 2 * leg) % 8;
                self.controls.gains[first] = 0.0;
                self.controls.gains[first + 1] = 0.0;
                let [thigh, ankle] = ANT_LEG_GEOMS[*leg].map(geom);
                if *shrink {
                    for g in [thigh, ankle] {
                        let s = self.sim.geom_size(g);
                        self.sim.set_geom_size(g, [s[0] / 2.0, s[1] / 2.0, s[2]]);
                    }
                    let p = self.sim.geom_pos(thigh);
                    self.sim.set_geom_pos(ankle, p);
                }
                self.sim.set_geom_rgba(thigh, RED);
                self.sim.set_geom_rgba(ankle, RED);
            }
            Perturbation::Terrain(t) => self.write_terrain(t),
            Perturbation::PierBlocks { damping, friction } => {
                for b in 0..PIER_BLOCKS {
                    let (dof, _) = self.nominal.dofs[b];
                    self.sim.set_dof_damping(dof, damping[b]);
                    let (g, .., f) = self.nominal.geoms[b];
                    self.sim.set_geom_friction(g, [friction[b], f[1], f[2]]);
                }
            }
            Perturbation::ObjectForce { g } => {
                let object = self.sim.id(Obj::Body, "object").expect("checked at load");
                let weight = self.sim.body_mass(object) * g;
                self.sim.set_body_force(object, [0.0, 0.0, -weight, 0.0, 0.0, 0.0]);
            }
        }
        self.sim.refresh();
        self.current = p;
        Ok(())
    }

    fn restore_nominal(&mut self) {
        self.controls.gains.iter_mut().for_each(|g| *g = 1.0);
        for &(g, size, pos, rgba, friction) in &self.nominal.geoms {
            self.sim.set_geom_size(g, size);
            self.sim.set_geom_pos(g, pos);
            self.sim.set_geom_rgba(g, rgba);
            self.sim.set_geom_friction(g, friction);
        }
        for &(dof, damping) in &self.nominal.dofs {
            self.sim.set_dof_damping(dof, damping);
        }
        if self.kind == EnvKind::CheetahSlope {
            self.write_terrain(&Terrain {
                name: "flat".into(),
                walls: vec![],
                width: 0,
                height: 0.0,
            });
        }
        if self.kind == EnvKind::Arm {
            let object = self.sim.id(Obj::Body, "object").expect("checked at load");
            self.sim.set_body_force(object, [0.0; 6]);
        }
    }

    /// The profile tiled over every row; stored as elevation / z-scale so data stays in [0, 1].
    fn write_terrain(&mut self, t: &Terrain) {
        let h = self.sim.id(Obj::Hfield, "terrain").expect("checked at load");
        let (rows, cols, size) = self.sim.hfield_shape(h);
        let profile: Vec<f32> = t.elevations().iter().map(|&e| (e / size[2]) as f32).collect();
        let data: Vec<f32> = (0..rows).flat_map(|_| profile.iter().copied()).collect();
        debug_assert_eq!(data.len(), rows * cols);
        self.sim.set_hfield(h, &data);
    }

    /// The physics state and step counter, for planning with the true model.
    pub fn save_state(&self) -> EnvState {
        EnvState {
            physics: self.sim.save(),
            t: self.t,
            obs: self.last_obs.clone(),
        }
    }

    pub fn restore_state(&mut self, s: &EnvState) {
        self.sim.restore(&s.physics);
        self.t = s.t;
        self.last_obs.copy_from_slice(&s.obs);
        self.ready = true;
    }

    /// The last observation.
    pub fn observation(&self) -> &[f64] {
        &self.last_obs
    }

    /// MuJoCo's position and velocity vectors (for conformance checks and logs).
    pub fn qpos(&self) -> &[f64] {
        Physics::qpos(&self.sim)
    }

    pub fn qvel(&self) -> &[f64] {
        Physics::qvel(&self.sim)
    }

    /// The MuJoCo controls written by the last step.
    pub fn ctrl(&self) -> &[f64] {
        self.sim.ctrl()
    }

    pub(crate) fn sim_mut(&mut self) -> &mut Sim {
        &mut self.sim
    }

    pub(crate) fn parts(&self) -> (&Sim, &ObsSpec, &Controls) {
        (&self.sim, &self.obs, &self.controls)
    }

    /// A bare `mj_step` loop from the current state replaying MuJoCo controls (steps × nu), with
    /// this env's frame skip: the baseline of `limber bench env`.
    pub fn raw_steps(&self, ctrls: &[f64]) -> f64 {
        self.sim.raw_steps(ctrls, self.frame_skip)
    }
}
