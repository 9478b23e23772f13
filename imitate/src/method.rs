//! The meta-imitation methods compared (thesis Figure 25) and MIL's memory variants (issue 51).

use serde::{Deserialize, Serialize};

/// The methods compared.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Meta-imitation learning with the bias transformation.
    Mil,
    /// MIL without the bias transformation (the thesis' ablation).
    MilNoBt,
    /// An MLP on the observation and the demonstration's final observation.
    Contextual,
    /// An MLP on the observation and an LSTM's encoding of the demonstration.
    Lstm,
    /// An MLP on the observation and an attention read over the LSTM's demonstration steps.
    LstmAttention,
    /// MIL reading an LRRE memory written from the demonstration's steps ([`crate::recall`]).
    MilLrre,
    /// MIL attending over the demonstration's steps as matching networks do ([`crate::recall`]).
    MilMatching,
}

names::named!(Method, "method", {
    Mil => "mil",
    MilNoBt => "mil-no-bt",
    Contextual => "contextual",
    Lstm => "lstm",
    LstmAttention => "lstm-attention",
    MilLrre => "mil-lrre",
    MilMatching => "mil-matching",
});

impl Method {
    /// Adapts by MIL's inner gradient step.
    pub fn is_mil(self) -> bool {
        matches!(
            self,
            Method::Mil | Method::MilNoBt | Method::MilLrre | Method::MilMatching
        )
    }

    /// Also reads an episodic memory of the demonstration.
    pub fn has_memory(self) -> bool {
        matches!(self, Method::MilLrre | Method::MilMatching)
    }
}
