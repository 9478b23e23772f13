//! MuJoCo environments, perturbations and the thesis task suite. Knows nothing about learning.
//! `mujoco` is the only module that touches MuJoCo's API; `env` builds GrBAL's worlds on it;
//! `perturb` and `suite` are perturbations, schedules and tasks as data; `rollout` runs the true
//! model in parallel for planners.

pub mod env;
pub mod mujoco;
pub mod perturb;
pub mod reward;
pub mod rollout;
pub mod suite;

pub use env::{Env, EnvError, EnvKind, EnvState, Info, Step};
pub use perturb::{Distribution, Perturbation, Schedule, Terrain};
pub use reward::Reward;
pub use rollout::{TrueModel, TrueSim};
