//! Limber's autodiff core and neural models; knows nothing about robots.
//! Owns: tensors and the one GEMM dispatch, reverse mode with exact higher-order gradients,
//! functional MLP/LSTM models, convolutions for vision policies, optimizers, normalizers,
//! checkpoints and the tape-free inference path.

pub mod checkpoint;
pub mod conv;
pub mod infer;
pub mod kernels;
pub mod meta;
pub mod nn;
pub mod normalizer;
mod ops;
pub mod optim;
pub mod rows;
pub mod sine;
pub mod tensor;
pub mod var;

pub use checkpoint::{Checkpoint, CheckpointError};
pub use conv::{spatial_soft_argmax, Conv2d};
pub use nn::{Linear, Lstm, LstmState, Mlp, Params};
pub use normalizer::Normalizer;
pub use ops::Gather;
pub use rows::top_k_rows;
pub use tensor::{Axis, Shape, Tensor};
pub use var::{grad, no_grad, Var};

/// The element types the engine runs on: `f32` for training and inference, `f64` for checks.
pub trait Float:
    num_traits::Float
    + kernels::Gemm
    + Send
    + Sync
    + 'static
    + std::fmt::Debug
    + std::fmt::Display
    + std::iter::Sum
    + Default
{
    /// The safetensors dtype of this type.
    const DTYPE: safetensors::Dtype;

    /// Converts from `f64` (rounding for `f32`).
    fn c(x: f64) -> Self;

    /// Converts to `f64`.
    fn f64(self) -> f64;

    fn from_le_bytes(bytes: &[u8]) -> Self;

    fn extend_le_bytes(self, out: &mut Vec<u8>);

    /// tanh for the tape-free inference path: a vectorizable rational approximation in f32
    /// (see [`kernels::tanh_f32`]), exact `tanh` in f64.
    fn tanh_fast(self) -> Self;
}

impl Float for f32 {
    const DTYPE: safetensors::Dtype = safetensors::Dtype::F32;

    fn c(x: f64) -> Self {
        x as f32
    }

    fn f64(self) -> f64 {
        self as f64
    }

    fn from_le_bytes(bytes: &[u8]) -> Self {
        f32::from_le_bytes(bytes.try_into().expect("4 bytes"))
    }

    fn extend_le_bytes(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }

    #[inline(always)]
    fn tanh_fast(self) -> Self {
        kernels::tanh_f32(self)
    }
}

impl Float for f64 {
    const DTYPE: safetensors::Dtype = safetensors::Dtype::F64;

    fn c(x: f64) -> Self {
        x
    }

    fn f64(self) -> f64 {
        self
    }

    fn from_le_bytes(bytes: &[u8]) -> Self {
        f64::from_le_bytes(bytes.try_into().expect("8 bytes"))
    }

    fn extend_le_bytes(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }

    fn tanh_fast(self) -> Self {
        self.tanh()
    }
}
