//! Tasks a user writes in TOML: an env, optionally their own MJCF, and a perturbation schedule,
//! the same structure the built-in tasks (a)–(m) are. Every value is checked against the env when
//! the file is read, so a bad one is a one-line error naming the field and the file.
//!
//! ```toml
//! env = "cheetah"
//! description = "back shin disabled after two seconds"
//! steps = 1000               # optional: the env's thesis T
//! # mjcf = "my_cheetah.xml"  # optional: same joint, body, geom and actuator names
//! [schedule]
//! schedule = "switch"        # fixed | sampled | switch | resample
//! at = 200
//! before = { kind = "none" }
//! after = { kind = "disabled_joint", joint = 1 }
//! ```

use crate::env::{EnvKind, CHEETAH_ACTUATORS};
use crate::perturb::{Distribution, Perturbation, Schedule, PIER_BLOCKS, TERRAIN_COLUMNS};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A task: a built-in test task or one read from a file.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Task {
    pub env: EnvKind,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Steps of a rollout (default: the env's thesis T).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steps: Option<usize>,
    /// The user's MJCF, relative to the task file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mjcf: Option<PathBuf>,
    pub schedule: Schedule,
}

#[derive(Debug, thiserror::Error)]
#[error("task file {path}: {message}")]
pub struct TaskError {
    pub path: String,
    pub message: String,
}

impl Task {
    /// Reads and checks `path`.
    pub fn load(path: &Path) -> Result<Self, TaskError> {
        let err = |message: String| TaskError {
            path: path.display().to_string(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let mut task: Task = toml::from_str(&text).map_err(|e| err(e.message().to_string()))?;
        check_schedule(task.env, &task.schedule).map_err(err)?;
        if task.steps == Some(0) {
            return Err(err("steps must be positive".into()));
        }
        if let Some(m) = &task.mjcf {
            let full = path.parent().unwrap_or(Path::new(".")).join(m);
            if !full.is_file() {
                return Err(err(format!("mjcf: no file {}", full.display())));
            }
            task.mjcf = Some(full);
        }
        Ok(task)
    }

    /// `env` as built, no perturbation: what a rollout runs when no task is named.
    pub fn unperturbed(env: EnvKind) -> Self {
        Self {
            env,
            description: Some("no perturbation".into()),
            steps: None,
            mjcf: None,
            schedule: Schedule::Fixed(Perturbation::None),
        }
    }

    /// Test task (a)–(m) in the same structure.
    pub fn builtin(id: char) -> Option<Self> {
        crate::suite::test_task(id).map(|t| Self {
            env: t.env,
            description: Some(format!("task ({id}): {}", t.description)),
            steps: Some(t.horizon),
            mjcf: None,
            schedule: t.schedule,
        })
    }

    /// A fresh env of this task (its MJCF if it names one) with the schedule set.
    pub fn env(&self) -> Result<crate::Env, crate::EnvError> {
        let mut env = match &self.mjcf {
            Some(path) => crate::Env::from_path(self.env, path)?,
            None => crate::Env::new(self.env)?,
        };
        env.set_schedule(self.schedule.clone());
        Ok(env)
    }

    /// Steps of a rollout of this task.
    pub fn steps(&self) -> usize {
        self.steps.unwrap_or_else(|| crate::suite::horizon(self.env))
    }

    /// A one-line description for tables and logs.
    pub fn describe(&self) -> String {
        self.description.clone().unwrap_or_else(|| self.schedule.describe())
    }
}

/// Checks every perturbation a schedule can apply against `env`; the message names the field.
pub fn check_schedule(env: EnvKind, schedule: &Schedule) -> Result<(), String> {
    match schedule {
        Schedule::Fixed(p) => check(env, p, "schedule"),
        Schedule::Sampled(d) => check_distribution(env, d, "schedule"),
        Schedule::Switch { at, before, after } => {
            if *at == 0 {
                return Err("schedule.at must be a step after the first (use schedule = \"fixed\")".into());
            }
            check(env, before, "schedule.before")?;
            check(env, after, "schedule.after")
        }
        Schedule::Resample { every, from } => {
            if *every == 0 {
                return Err("schedule.every must be positive".into());
            }
            check_distribution(env, from, "schedule.from")
        }
    }
}

fn wrong_env(env: EnvKind, at: &str, kind: &str, needs: &str) -> String {
    format!("{at}.kind = \"{kind}\" applies to {needs}, not to env {env}")
}

fn check_joint(j: usize, field: &str) -> Result<(), String> {
    if j < CHEETAH_ACTUATORS.len() {
        Ok(())
    } else {
        Err(format!(
            "{field} = {j}: the cheetah's joints are 0–5 ({})",
            CHEETAH_ACTUATORS.join(", ")
        ))
    }
}

fn check_leg(l: usize, field: &str) -> Result<(), String> {
    if l < 4 {
        Ok(())
    } else {
        Err(format!("{field} = {l}: the ant's legs are 0–3"))
    }
}

fn check_range(r: (f64, f64), field: &str, lowest: f64) -> Result<(), String> {
    if r.0.is_finite() && r.1.is_finite() && r.0 >= lowest && r.0 <= r.1 {
        Ok(())
    } else {
        Err(format!("{field} = [{}, {}]: needs {lowest} ≤ low ≤ high", r.0, r.1))
    }
}

/// Checks one perturbation against `env`; `at` is the field it sits in.
pub fn check(env: EnvKind, p: &Perturbation, at: &str) -> Result<(), String> {
    match p {
        Perturbation::None => Ok(()),
        Perturbation::DisabledJoint { joint } => {
            if !env.is_cheetah() {
                return Err(wrong_env(env, at, "disabled_joint", "the cheetah envs"));
            }
            check_joint(*joint, &format!("{at}.joint"))
        }
        Perturbation::ActuatorGains { gains } => {
            if !env.is_cheetah() {
                return Err(wrong_env(env, at, "actuator_gains", "the cheetah envs"));
            }
            if gains.len() != 6 {
                return Err(format!(
                    "{at}.gains has {} values, the cheetah has 6 actuators",
                    gains.len()
                ));
            }
            match gains.iter().position(|g| !(g.is_finite() && *g >= 0.0)) {
                Some(i) => Err(format!("{at}.gains[{i}] = {}: must be a non-negative number", gains[i])),
                None => Ok(()),
            }
        }
        Perturbation::CrippledLeg { leg, .. } => {
            if env != EnvKind::Ant {
                return Err(wrong_env(env, at, "crippled_leg", "ant"));
            }
            check_leg(*leg, &format!("{at}.leg"))
        }
        Perturbation::Terrain(t) => {
            if env != EnvKind::CheetahSlope {
                return Err(wrong_env(env, at, "terrain", "cheetah-slope"));
            }
            if !(t.height.is_finite() && t.height >= 0.0) {
                return Err(format!(
                    "{at}.height = {}: must be a non-negative number of metres",
                    t.height
                ));
            }
            if t.width == 0 {
                return Err(format!("{at}.width must be positive"));
            }
            for (i, &(start, slope)) in t.walls.iter().enumerate() {
                if start + t.width > TERRAIN_COLUMNS {
                    return Err(format!(
                        "{at}.walls[{i}] starts at column {start} with width {}: the height field has {TERRAIN_COLUMNS} columns",
                        t.width
                    ));
                }
                if !slope.is_finite() {
                    return Err(format!("{at}.walls[{i}]: slope {slope} is not a number"));
                }
            }
            Ok(())
        }
        Perturbation::PierBlocks { damping, friction } => {
            if env != EnvKind::CheetahPier {
                return Err(wrong_env(env, at, "pier_blocks", "cheetah-pier"));
            }
            for (name, v) in [("damping", damping), ("friction", friction)] {
                if v.len() != PIER_BLOCKS {
                    return Err(format!(
                        "{at}.{name} has {} values, the pier has {PIER_BLOCKS} blocks",
                        v.len()
                    ));
                }
                if let Some(i) = v.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
                    return Err(format!("{at}.{name}[{i}] = {}: must be a non-negative number", v[i]));
                }
            }
            Ok(())
        }
        Perturbation::ObjectForce { g } => {
            if env != EnvKind::Arm {
                return Err(wrong_env(env, at, "object_force", "arm"));
            }
            if !(g.is_finite() && *g >= 0.0) {
                return Err(format!(
                    "{at}.g = {g}: the force pushes down, g must be a non-negative number"
                ));
            }
            Ok(())
        }
    }
}

fn check_distribution(env: EnvKind, d: &Distribution, at: &str) -> Result<(), String> {
    let empty = |what: &str| format!("{at}.{what} is empty");
    match d {
        Distribution::None => Ok(()),
        Distribution::DisabledJoint { joints } => {
            if !env.is_cheetah() {
                return Err(wrong_env(env, at, "disabled_joint", "the cheetah envs"));
            }
            if joints.is_empty() {
                return Err(empty("joints"));
            }
            joints
                .iter()
                .enumerate()
                .try_for_each(|(i, &j)| check_joint(j, &format!("{at}.joints[{i}]")))
        }
        Distribution::ActuatorGains { gain } => {
            if !env.is_cheetah() {
                return Err(wrong_env(env, at, "actuator_gains", "the cheetah envs"));
            }
            check_range(*gain, &format!("{at}.gain"), 0.0)
        }
        Distribution::CrippledLeg { legs, .. } => {
            if env != EnvKind::Ant {
                return Err(wrong_env(env, at, "crippled_leg", "ant"));
            }
            if legs.is_empty() {
                return Err(empty("legs"));
            }
            legs.iter()
                .enumerate()
                .try_for_each(|(i, &l)| check_leg(l, &format!("{at}.legs[{i}]")))
        }
        Distribution::TrainingTerrain => {
            if env != EnvKind::CheetahSlope {
                return Err(wrong_env(env, at, "training_terrain", "cheetah-slope"));
            }
            Ok(())
        }
        Distribution::PierBlocks { damping, friction } => {
            if env != EnvKind::CheetahPier {
                return Err(wrong_env(env, at, "pier_blocks", "cheetah-pier"));
            }
            check_range(*damping, &format!("{at}.damping"), 0.0)?;
            check_range(*friction, &format!("{at}.friction"), 0.0)
        }
        Distribution::ObjectForce { g } => {
            if env != EnvKind::Arm {
                return Err(wrong_env(env, at, "object_force", "arm"));
            }
            check_range(*g, &format!("{at}.g"), 0.0)
        }
    }
}
