//! Perturbations as data, the distributions training samples them from, and the schedules that
//! apply them during a rollout (thesis ch. 6.1; reference/grbal.md §3).

use rand::Rng;
use serde::{Deserialize, Serialize};

/// Columns of the slope env's height field (x from −50 to 50 m, 100/499 m apart).
pub const TERRAIN_COLUMNS: usize = 500;
/// Number of pier blocks.
pub const PIER_BLOCKS: usize = 8;

/// A change to the world. Which env accepts which is checked when it is applied.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Perturbation {
    /// The nominal world.
    None,
    /// Cheetah: this action component (0 = bthigh … 5 = ffoot) is zeroed.
    DisabledJoint { joint: usize },
    /// Cheetah: each of the 6 action components (bthigh … ffoot) scaled by its gain (1 nominal,
    /// 0 disabled): weaker or stronger actuators, a change a single model can only average.
    ActuatorGains { gains: Vec<f64> },
    /// Ant: leg 0–3's two actions are zeroed; with `shrink`, its thigh and ankle capsules are
    /// halved and the ankle moved onto the thigh (the thesis' "immobilized and shrunk").
    CrippledLeg { leg: usize, shrink: bool },
    /// Cheetah on the height field: a terrain profile.
    Terrain(Terrain),
    /// Cheetah on the pier: damping and sliding friction of each of the 8 blocks.
    PierBlocks { damping: Vec<f64>, friction: Vec<f64> },
    /// Arm: a downward world-frame force `m_object · g` on the carried object.
    ObjectForce { g: f64 },
}

impl Perturbation {
    /// A short human-readable description, for logs and tables.
    pub fn describe(&self) -> String {
        const JOINTS: [&str; 6] = ["bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot"];
        match self {
            Perturbation::None => "none".into(),
            Perturbation::DisabledJoint { joint } => {
                format!("disabled joint {}", JOINTS.get(*joint).copied().unwrap_or("?"))
            }
            Perturbation::ActuatorGains { gains } => format!("actuator gains [{}]", join(gains, 2)),
            Perturbation::CrippledLeg { leg, shrink } => {
                format!("crippled leg {leg}{}", if *shrink { " (shrunk)" } else { "" })
            }
            Perturbation::Terrain(t) => format!("terrain {} (height {:.2} m)", t.name, t.height),
            Perturbation::PierBlocks { damping, friction } => {
                format!("pier damping [{}] friction [{}]", join(damping, 1), join(friction, 2))
            }
            Perturbation::ObjectForce { g } => format!("object force g = {g:.2}"),
        }
    }
}

fn join(v: &[f64], digits: usize) -> String {
    v.iter().map(|x| format!("{x:.digits$}")).collect::<Vec<_>>().join(" ")
}

/// A height-field profile built as the reference code builds it: walls of per-column slope
/// `slope` and `width` columns starting at `start`, each carrying its end level forward, then
/// min–max normalized and scaled to `height` metres.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Terrain {
    pub name: String,
    /// (start column, per-column slope) of each wall.
    pub walls: Vec<(usize, f64)>,
    pub width: usize,
    pub height: f64,
}

impl Terrain {
    fn test(name: &str, slopes: [f64; 6], height: f64) -> Self {
        let starts = [250, 265, 280, 295, 310, 325];
        Self {
            name: name.into(),
            walls: starts.into_iter().zip(slopes).collect(),
            width: 15,
            height,
        }
    }

    /// Test (d): a gentle upward slope, 1 m over ~18 m (~3°).
    pub fn gentle() -> Self {
        Self::test("gentle", [1.0; 6], 1.0)
    }

    /// Test (f): a steep upward slope, 4 m over ~18 m (~12.5°).
    pub fn steep() -> Self {
        Self::test("steep", [1.0; 6], 4.0)
    }

    /// Test (e): a steep hill, up 0.6 m over 3 m and down again.
    pub fn hill() -> Self {
        Self::test("hill", [1.0, -1.0, 0.0, 0.0, 0.0, 0.0], 0.6)
    }

    /// A basin: down 0.55 m over 3 m and back up.
    pub fn basin() -> Self {
        Self::test("basin", [-1.0, 1.0, 0.0, 0.0, 0.0, 0.0], 0.55)
    }

    /// Training: random gentle up/down ramps. Heights U(0.2, 1); 6 walls of 10 columns at the
    /// reference code's fixed positions 255…305; slopes ±U(0.2, 0.6), the first two upward.
    pub fn training(rng: &mut impl Rng) -> Self {
        let walls = (0..6)
            .map(|i| {
                let sign = if i < 2 || rng.random_bool(0.5) { 1.0 } else { -1.0 };
                (255 + 10 * i, sign * rng.random_range(0.2..0.6))
            })
            .collect();
        Self {
            name: "training".into(),
            walls,
            width: 10,
            height: rng.random_range(0.2..1.0),
        }
    }

    /// Elevation in metres of each of the [`TERRAIN_COLUMNS`] columns.
    pub fn elevations(&self) -> Vec<f64> {
        let mut row = vec![0.0; TERRAIN_COLUMNS];
        for &(start, slope) in &self.walls {
            let end = (start + self.width).min(TERRAIN_COLUMNS);
            for (c, r) in row.iter_mut().enumerate().take(end).skip(start) {
                *r += slope * (c - start + 1) as f64;
            }
            if end > start {
                let level = row[end - 1];
                row[end..].iter_mut().for_each(|r| *r = level);
            }
        }
        let (lo, hi) = row
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &r| (l.min(r), h.max(r)));
        if hi > lo {
            row.iter_mut().for_each(|r| *r = (*r - lo) / (hi - lo) * self.height);
        } else {
            row.iter_mut().for_each(|r| *r = 0.0);
        }
        row
    }
}

/// Where training samples perturbations from (one per rollout, held fixed).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Distribution {
    /// Always the nominal world.
    None,
    /// One of these cheetah joints disabled.
    DisabledJoint { joints: Vec<usize> },
    /// Each cheetah actuator's gain i.i.d. uniform in [low, high].
    ActuatorGains { gain: (f64, f64) },
    /// One of these ant legs crippled.
    CrippledLeg { legs: Vec<usize>, shrink: bool },
    /// [`Terrain::training`].
    TrainingTerrain,
    /// Per-block damping and friction, i.i.d. uniform.
    PierBlocks { damping: (f64, f64), friction: (f64, f64) },
    /// Object force g uniform.
    ObjectForce { g: (f64, f64) },
}

impl Distribution {
    pub fn sample(&self, rng: &mut impl Rng) -> Perturbation {
        let mut pick = |v: &[usize]| v[rng.random_range(0..v.len())];
        match self {
            Distribution::None => Perturbation::None,
            Distribution::DisabledJoint { joints } => Perturbation::DisabledJoint { joint: pick(joints) },
            Distribution::ActuatorGains { gain } => Perturbation::ActuatorGains {
                gains: (0..6).map(|_| rng.random_range(gain.0..=gain.1)).collect(),
            },
            Distribution::CrippledLeg { legs, shrink } => Perturbation::CrippledLeg {
                leg: pick(legs),
                shrink: *shrink,
            },
            Distribution::TrainingTerrain => Perturbation::Terrain(Terrain::training(rng)),
            Distribution::PierBlocks { damping, friction } => Perturbation::PierBlocks {
                damping: (0..PIER_BLOCKS)
                    .map(|_| rng.random_range(damping.0..=damping.1))
                    .collect(),
                friction: (0..PIER_BLOCKS)
                    .map(|_| rng.random_range(friction.0..=friction.1))
                    .collect(),
            },
            Distribution::ObjectForce { g } => Perturbation::ObjectForce {
                g: rng.random_range(g.0..=g.1),
            },
        }
    }
}

/// When a rollout's perturbation is in force. (Tagged "schedule", so that a fixed perturbation's
/// own "kind" tag sits beside it in JSON.)
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "schedule", rename_all = "snake_case")]
pub enum Schedule {
    /// One perturbation for the whole rollout.
    Fixed(Perturbation),
    /// Sampled once at reset, then fixed (a training rollout).
    Sampled(Distribution),
    /// `before` until step `at`, then `after`.
    Switch {
        at: usize,
        before: Perturbation,
        after: Perturbation,
    },
    /// Sampled at reset and again every `every` steps.
    Resample { every: usize, from: Distribution },
}

impl Schedule {
    /// The perturbation to switch to at step `t` (0 = reset), or `None` to keep the current one.
    pub fn at(&self, t: usize, rng: &mut impl Rng) -> Option<Perturbation> {
        match self {
            Schedule::Fixed(p) => (t == 0).then(|| p.clone()),
            Schedule::Sampled(d) => (t == 0).then(|| d.sample(rng)),
            Schedule::Switch { at, before, after } => match t {
                0 => Some(before.clone()),
                t if t == *at => Some(after.clone()),
                _ => None,
            },
            Schedule::Resample { every, from } => t.is_multiple_of(*every.max(&1)).then(|| from.sample(rng)),
        }
    }

    /// A short description, for tables.
    pub fn describe(&self) -> String {
        match self {
            Schedule::Fixed(p) => p.describe(),
            Schedule::Sampled(d) => format!("sampled from {}", serde_json::to_string(d).unwrap_or_default()),
            Schedule::Switch { at, before, after } => {
                format!("{} until step {at}, then {}", before.describe(), after.describe())
            }
            Schedule::Resample { every, from } => {
                format!(
                    "resampled every {every} steps from {}",
                    serde_json::to_string(from).unwrap_or_default()
                )
            }
        }
    }
}
