//! The only module that talks to MuJoCo (through `mujoco-rs`, linked against the library that
//! `scripts/setup.sh` unpacks from the PyPI wheel).

use mujoco_rs::prelude::*;

/// The MuJoCo version Limber is built and tested against.
pub const MUJOCO_VERSION: &str = "3.17.0";

/// Errors from loading or stepping a MuJoCo model.
#[derive(Debug, thiserror::Error)]
pub enum MujocoError {
    #[error("MuJoCo could not load {what}: {message}")]
    Load { what: String, message: String },
}

/// The version string of the linked MuJoCo library (e.g. "3.17.0").
pub fn linked_version() -> String {
    mujoco_rs::mujoco_version().to_string()
}

/// Compiles an MJCF model given as a string.
pub fn load_xml(xml: &str, what: &str) -> Result<MjModel, MujocoError> {
    MjModel::from_xml_string(xml).map_err(|e| MujocoError::Load {
        what: what.into(),
        message: e.to_string(),
    })
}
