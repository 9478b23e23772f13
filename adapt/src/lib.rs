//! Learning to adapt: the glue between `dynamics`, `envs` and `mpc`.
//! Owns: transition datasets and windows, update rules (MB, MB+DE, GBAC, RBAC), meta-training,
//! the closed-loop rollout and model-error diagnostics.
