//! Planners by name, as configs and command lines choose them, each built at one budget of
//! candidate sequences per plan so that they compare at equal model-evaluation cost.

use crate::{BatchDynamics, BatchReward, Cem, CemConfig, Mppi, MppiConfig, Planner, QpConfig, RandomShooting, Refined};
use serde::{Deserialize, Serialize};

/// A sampling planner.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum PlannerKind {
    /// Random shooting (the thesis' planner, eq. 17).
    #[default]
    #[serde(rename = "rs")]
    RandomShooting,
    /// CEM: 5 iterations of a fifth of the budget.
    #[serde(rename = "cem")]
    Cem,
    /// iCEM: 5 decaying iterations summing to the budget, elites and mean carried across steps.
    #[serde(rename = "icem")]
    Icem,
    /// MPPI: one update of the whole budget around the shifted nominal.
    #[serde(rename = "mppi")]
    Mppi,
}

names::named!(PlannerKind, "planner", {
    RandomShooting => "rs",
    Cem => "cem",
    Icem => "icem",
    Mppi => "mppi",
});

impl PlannerKind {
    /// The planner for `candidates` sequences of `horizon` steps per plan, seeded; with
    /// `refine`, each plan is then refined by the Clarabel QP. `Send`, so a plan may run on
    /// another thread than the one that holds the planner (the Python package plans without the GIL).
    pub fn build<D, R>(
        self,
        candidates: usize,
        horizon: usize,
        action_dim: usize,
        seed: u64,
        refine: Option<QpConfig>,
    ) -> Box<dyn Planner<D, R> + Send>
    where
        D: BatchDynamics + 'static,
        R: BatchReward + 'static,
    {
        let a = action_dim;
        let planner: Box<dyn Planner<D, R> + Send> = match self {
            Self::RandomShooting => Box::new(RandomShooting::new(candidates, horizon, a, seed)),
            Self::Cem => Box::new(Cem::new(CemConfig::cem((candidates / 5).max(2), horizon, 5), a, seed)),
            Self::Icem => {
                // The population decays per iteration; size the first so the total is the budget.
                let scale = candidates as f64 / CemConfig::icem(candidates, horizon, 5).budget() as f64;
                let first = ((candidates as f64 * scale) as usize).max(2);
                Box::new(Cem::new(CemConfig::icem(first, horizon, 5), a, seed))
            }
            Self::Mppi => Box::new(Mppi::new(MppiConfig::new(candidates, horizon), a, seed)),
        };
        match refine {
            Some(config) => Box::new(Refined::new(planner, config)),
            None => planner,
        }
    }
}
