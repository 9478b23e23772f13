//! MuJoCo environments, perturbations and the thesis task suite; knows nothing about learning.
//! Owns: the one module that touches MuJoCo's API (`mujoco`), our MJCF assets, observation
//! layouts, rewards (also batched, on predicted observations) and perturbation schedules.

pub mod mujoco;
