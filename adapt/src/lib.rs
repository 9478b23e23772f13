//! Learning to adapt: the glue between `dynamics`, `envs` and `mpc`.
//! Owns: learned models as planners see them, transition datasets and windows, update rules
//! (MB, MB+DE, GBAC, RBAC), meta-training, the closed-loop rollout and model-error diagnostics,
//! the evaluation suite and the one-writer lock of run folders.

pub mod closed_loop;
pub mod config;
pub mod data;
pub mod diagnostics;
pub mod eval;
pub mod learner;
pub mod machine;
pub mod model;
pub mod oracle;
pub mod runlock;
pub mod seeds;
pub mod train;
