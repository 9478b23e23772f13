//! Model-free learning on the same autodiff core as the dynamics models (issue 49): Gaussian MLP
//! policies ([`policy`]), batches of episodes with GAE advantages over a linear feature baseline
//! ([`batch`]), the vanilla policy gradient and TRPO ([`trpo`]), whose Fisher-vector products
//! are exact Hessian-vector products of the mean KL (no finite differences, unlike the thesis'
//! reference code), PPO's clipped surrogate ([`ppo`]), and MAML for RL with its baselines ([`maml`]). The environments are anything
//! that implements [`Env`]: [`nav`] is MAML's 2D navigation, [`locomotion`] its goal-velocity
//! and goal-direction tasks, [`mujoco`] the MuJoCo envs of `envs` with their perturbations. Knows nothing of `adapt` or `imitate`.

pub mod batch;
pub mod locomotion;
pub mod maml;
pub mod mujoco;
pub mod nav;
pub mod policy;
pub mod ppo;
pub mod trpo;

#[cfg(test)]
mod tests;

/// An episodic environment with continuous actions.
pub trait Env {
    fn obs_dim(&self) -> usize;
    fn act_dim(&self) -> usize;
    /// The episode's length.
    fn horizon(&self) -> usize;
    /// Starts an episode; returns the first observation.
    fn reset(&mut self) -> Result<Vec<f64>, RlError>;
    /// Applies `action`; returns the next observation and the reward.
    fn step(&mut self, action: &[f64]) -> Result<(Vec<f64>, f64), RlError>;
    /// The env of the `i`-th of a batch's side-by-side episodes: a copy (an env with reset noise
    /// gives each its own seed).
    fn fork(&self, i: usize) -> Self
    where
        Self: Clone,
    {
        let _ = i;
        self.clone()
    }
}

/// What can go wrong; every message names what and where.
#[derive(Debug, thiserror::Error)]
pub enum RlError {
    #[error("batch: {steps} steps is fewer than one episode ({horizon} steps)")]
    ShortBatch { steps: usize, horizon: usize },
    #[error("{what}: not finite at step {step} of episode {episode}")]
    NotFinite {
        what: &'static str,
        episode: usize,
        step: usize,
    },
    #[error("policy: {0}")]
    Policy(String),
    #[error(transparent)]
    Env(#[from] envs::EnvError),
    #[error("policy checkpoint {path}: {message}")]
    Checkpoint { path: String, message: String },
}
