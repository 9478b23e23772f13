//! Memory-augmented MIL (issue 51): MIL whose adapted policy also reads an episodic memory of
//! the demonstration (the network's side is in [`crate::policy`]; this module knows only keys,
//! values and the two memories). The memory is made afresh for every task from the adapted parameters φ:
//! each demonstration step's key is the last hidden layer under φ, projected by a learned matrix
//! and L2-normalised, and its value is the expert's action there. At every step the policy's
//! own key queries the memory, and the answer (an action) is concatenated to the last hidden
//! layer before the output layer. The inner loss reads no memory: adaptation stays MIL's.
//!
//! Two memories, both from the `memory` crate:
//! - **matching** ([`MilMatching`](crate::policy::Method::MilMatching)): attention over every demonstration step, the
//!   softmax of `temperature` times the cosines; differentiable through the keys, so the
//!   meta-gradient shapes how the demonstration is written too.
//! - **LRRE** ([`MilLrre`](crate::policy::Method::MilLrre)): the memory of "Learning to Remember Rare Events", written
//!   step by step with its update rule (a step whose action the nearest key already answers,
//!   within `tolerance`, is averaged into that key); read by the softmax over the `choose_k`
//!   nearest keys ([`memory::lrre::Memory::read`]). The keys are constants, as in the paper: the
//!   query gets the gradient, from the cloning loss and the memory's own loss.

use dynamics::{Float, Tensor, Var};
use memory::lrre::{Memory, Settings, Value};
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

/// The memory variants' memory. The defaults: keys of 32 (a fraction of the 200 hidden units,
/// as the LRRE paper's 128 is of its networks'), and for LRRE room for every step of a 5-shot
/// support (5 × 50), read through its 16 nearest keys.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MemoryConfig {
    /// Key size: the projection of the last hidden layer.
    pub key: usize,
    /// Matching: the cosines are multiplied by this before the softmax (plain cosines over 50
    /// steps would give nearly uniform weights).
    pub temperature: f64,
    /// LRRE: slots, keys read per query, and how near a stored action must be to a target
    /// (every entry, in torque units) to count as right.
    pub slots: usize,
    pub choose_k: usize,
    pub tolerance: f64,
    /// LRRE: the weight of the memory's loss beside the cloning loss.
    pub loss_weight: f64,
}

impl Default for MemoryConfig {
    fn default() -> Self {
        Self {
            key: 32,
            temperature: 10.0,
            slots: 256,
            choose_k: 16,
            tolerance: 0.1,
            loss_weight: 1.0,
        }
    }
}

impl MemoryConfig {
    /// What is wrong with these settings, if anything.
    pub fn problem(&self) -> Option<&'static str> {
        let ok = self.key >= 1
            && self.slots >= 1
            && (1..=self.slots).contains(&self.choose_k)
            && [self.temperature, self.tolerance, self.loss_weight]
                .iter()
                .all(|x| x.is_finite() && *x >= 0.0);
        (!ok).then_some(
            "policy.memory: key and slots must be at least 1, choose_k between 1 and slots, \
             temperature, tolerance and loss_weight finite and non-negative",
        )
    }

    fn settings(&self) -> Settings {
        Settings {
            slots: self.slots,
            key_size: self.key,
            choose_k: self.choose_k,
            tolerance: self.tolerance,
            ..Settings::default()
        }
    }
}

/// A task's memory of its demonstrations.
pub enum Recall<T: Float = f32> {
    /// Matching: every demonstration step's key (rows, unit vectors) and action.
    Attention { keys: Var<T>, values: Var<T> },
    /// LRRE: the memory written from every demonstration step, and its values' length.
    Lrre { memory: Memory, width: usize },
}

impl<T: Float> Recall<T> {
    /// Matching's memory: the demonstration steps' unit `keys` (rows) and their `actions`.
    pub fn attention(keys: Var<T>, actions: Var<T>) -> Self {
        Recall::Attention { keys, values: actions }
    }

    /// LRRE's memory, cleared, then written with the demonstration steps' unit `keys` (rows, held
    /// constant) and `actions` one step after the other.
    pub fn lrre(config: &MemoryConfig, keys: &Tensor<T>, actions: &Tensor<T>) -> Self {
        let mut memory = Memory::new(config.settings());
        // The age noise only matters once the memory is full; seeded, so that acting is a
        // function of the demonstrations.
        memory.update(keys, &vectors(actions), &mut StdRng::seed_from_u64(0));
        Recall::Lrre {
            memory,
            width: actions.cols(),
        }
    }

    /// What the memory answers the unit `queries` (rows × actions); given the expert's
    /// `targets`, an LRRE memory's lookup loss too.
    pub fn read(
        &self,
        config: &MemoryConfig,
        queries: &Var<T>,
        targets: Option<&Tensor<T>>,
    ) -> (Var<T>, Option<Var<T>>) {
        match self {
            Recall::Attention { keys, values } => {
                let scores = queries.matmul_t(keys, false, true).mul_scalar(T::c(config.temperature));
                (scores.softmax_rows().matmul(values), None)
            }
            Recall::Lrre { memory, width } => (
                memory.read(queries, *width),
                targets.map(|t| memory.lookup(queries, &vectors(t)).loss),
            ),
        }
    }
}

/// Each row of `actions` as a memory value.
fn vectors<T: Float>(actions: &Tensor<T>) -> Vec<Value> {
    actions
        .data()
        .chunks(actions.cols())
        .map(|r| Value::Vector(r.iter().map(|x| x.f64()).collect()))
        .collect()
}
