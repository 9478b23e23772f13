//! MuJoCo environments, perturbations and the thesis task suite. Knows nothing about learning.
//! `mujoco` is the only module that touches MuJoCo's API; `env` builds GrBAL's worlds on it;
//! `perturb`, `suite` and `task` are perturbations, schedules and tasks as data (`task`: a user's,
//! from TOML); `rollout` runs the true model in parallel for planners; `render` draws snapshots with
//! MuJoCo's renderer (offscreen EGL) and lists their geoms for 3-D viewers; `reach` is the planar
//! reaching domain of meta-imitation.

pub mod env;
mod kind;
pub mod mujoco;
mod obs;
pub mod perturb;
pub mod push;
pub mod reach;
pub mod render;
pub mod reward;
pub mod rollout;
pub mod suite;
pub mod task;

pub use env::{Env, EnvError, EnvKind, EnvState, Info, Step};
pub use perturb::{Distribution, Perturbation, Schedule, Terrain};
pub use reward::Reward;
pub use rollout::{TrueModel, TrueSim};
pub use task::{Task, TaskError};
