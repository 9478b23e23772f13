//! The five worlds of the thesis task suite by name, and the MJCF each one loads.

use serde::{Deserialize, Serialize};

/// The five worlds of the thesis task suite.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EnvKind {
    /// Half-cheetah on a flat floor (disabled joints).
    Cheetah,
    /// Half-cheetah on a height field (slopes).
    CheetahSlope,
    /// Half-cheetah on a pier of 8 floating blocks.
    CheetahPier,
    /// Ant (crippled legs).
    Ant,
    /// 7-DoF arm carrying an object (forces on it).
    Arm,
}

names::named!(EnvKind, "env", {
    Cheetah => "cheetah",
    CheetahSlope => "cheetah-slope",
    CheetahPier => "cheetah-pier",
    Ant => "ant",
    Arm => "arm",
});

impl EnvKind {
    /// The embedded MJCF file (under `envs/assets/`).
    pub fn asset(self) -> &'static str {
        match self {
            EnvKind::Cheetah => "half_cheetah.xml",
            EnvKind::CheetahSlope => "half_cheetah_slope.xml",
            EnvKind::CheetahPier => "half_cheetah_pier.xml",
            EnvKind::Ant => "ant.xml",
            EnvKind::Arm => "arm_7dof.xml",
        }
    }

    pub fn is_cheetah(self) -> bool {
        matches!(self, EnvKind::Cheetah | EnvKind::CheetahSlope | EnvKind::CheetahPier)
    }

    /// Agent actions, in order, by actuator name.
    pub fn actuators(self) -> &'static [&'static str] {
        match self {
            EnvKind::Ant => &ANT_ACTUATORS,
            EnvKind::Arm => &ARM_JOINTS,
            _ => &CHEETAH_ACTUATORS,
        }
    }
}

/// The embedded assets, as files for MuJoCo's virtual file system (they `<include>` each other).
pub const ASSETS: [(&str, &str); 7] = [
    ("cheetah_common.xml", include_str!("../assets/cheetah_common.xml")),
    ("cheetah_body.xml", include_str!("../assets/cheetah_body.xml")),
    ("half_cheetah.xml", include_str!("../assets/half_cheetah.xml")),
    (
        "half_cheetah_slope.xml",
        include_str!("../assets/half_cheetah_slope.xml"),
    ),
    ("half_cheetah_pier.xml", include_str!("../assets/half_cheetah_pier.xml")),
    ("ant.xml", include_str!("../assets/ant.xml")),
    ("arm_7dof.xml", include_str!("../assets/arm_7dof.xml")),
];

pub(crate) const CHEETAH_ACTUATORS: [&str; 6] = ["bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot"];

pub(crate) const ANT_ACTUATORS: [&str; 8] = [
    "hip_4", "ankle_4", "hip_1", "ankle_1", "hip_2", "ankle_2", "hip_3", "ankle_3",
];
pub(crate) const ANT_HINGES: [&str; 8] = [
    "hip_1", "ankle_1", "hip_2", "ankle_2", "hip_3", "ankle_3", "hip_4", "ankle_4",
];
/// Thigh and ankle capsules of ant legs 0–3.
pub(crate) const ANT_LEG_GEOMS: [[&str; 2]; 4] = [
    ["left_leg_geom", "left_ankle_geom"],
    ["right_leg_geom", "right_ankle_geom"],
    ["third_leg_geom", "third_ankle_geom"],
    ["fourth_leg_geom", "fourth_ankle_geom"],
];
pub(crate) const ARM_JOINTS: [&str; 7] = [
    "r_shoulder_pan",
    "r_shoulder_lift",
    "r_upper_arm_roll",
    "r_elbow_flex",
    "r_forearm_roll",
    "r_wrist_flex",
    "r_wrist_roll",
];
