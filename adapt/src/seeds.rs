//! Every seed a run draws, derived from its config's `seed` in this one place, each by name. The
//! derivations are the ones Limber has always used, so trained models, cached rollouts and the
//! demo keep their values.

/// A run's seed (its config's `seed`) and the seeds derived from it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Seeds(pub u64);

impl Seeds {
    /// The networks' initial weights.
    pub fn init(self) -> u64 {
        self.0
    }

    /// Training iteration `it`'s fitting (minibatch order, validation split).
    pub fn iteration(self, it: usize) -> u64 {
        self.0.wrapping_mul(1_000_003).wrapping_add(it as u64)
    }

    /// Rollout `r` of training iteration `it`: its env reset, task draw and planner.
    pub fn collection(self, it: usize, r: usize) -> u64 {
        self.0.wrapping_mul(1_000_000).wrapping_add((it * 1000 + r) as u64)
    }

    /// The eval's env seed `s`: its rollouts of every method and every training seed start alike.
    pub fn eval_rollout(self, s: u64) -> u64 {
        self.0.wrapping_mul(1000).wrapping_add(s)
    }
}

/// The random actions of a rollout whose env resets with `seed`.
pub fn random_actions(seed: u64) -> u64 {
    seed ^ 0x5eed
}
