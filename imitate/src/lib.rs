//! Meta-imitation learning (MIL, thesis 7.1): one-shot imitation by MAML with a behavioural-cloning
//! loss, its baselines, and the reaching domain's tasks, experts, demonstrations and evaluation.
//! Policies on `dynamics` (the memory variants' memories on `memory`), the domain on `envs`,
//! experts on `mpc`; knows nothing of `adapt`.

pub mod demos;
pub mod domain;
pub mod eval;
pub mod experiment;
pub mod expert;
pub mod method;
pub mod policy;
pub mod pose;
pub mod recall;
pub mod train;
pub mod vision;
