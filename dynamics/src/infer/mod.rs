//! The tape-free inference path: batched MLP and LSTM forward over thousands of rows.
//!
//! Weights are copied once into plain buffers; rows are split into fixed-size chunks, one
//! rayon task each, and every chunk owns preallocated scratch, so a call allocates nothing once
//! the workspace has grown to the largest batch seen (warm-up). GEMMs inside a chunk are
//! single-threaded; bias and activation are fused into one pass over the GEMM's output.

mod layer;
mod lstm;
mod mlp;

pub use layer::{NoAmx, DEFAULT_CHUNK_ROWS};
pub use lstm::{LstmBf16, LstmBf16Scratch, LstmInference, LstmScratch, LstmWeights};
pub use mlp::{MlpBf16, MlpBf16Scratch, MlpInference, MlpScratch, MlpWeights};

/// The arithmetic of a frozen planning model.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// f32 throughout (the default; what training and the model-error metrics use).
    #[default]
    F32,
    /// Weights and activations rounded to bf16, products summed in f32, on AMX tiles.
    Bf16,
}

names::named!(Precision, "precision", { F32 => "f32", Bf16 => "bf16" });
