//! The batched MLP forward, in f32 (or f64) and in bf16 on AMX tiles.

use rayon::prelude::*;

use super::layer::{layer, pack_rows, Layer, NoAmx, PackedLayer, DEFAULT_CHUNK_ROWS};
use crate::kernels::{amx, bias_act, gemm};
use crate::nn::{Mlp, Params};
use crate::Float;

/// A frozen MLP: plain weight buffers, shared read-only between threads.
pub struct MlpWeights<T: Float> {
    layers: Vec<Layer<T>>,
    inputs: usize,
    bias_transform: Vec<T>,
    width: usize,
}

/// One thread's activations for up to `rows` rows of an [`MlpWeights`] forward pass.
pub struct MlpScratch<T> {
    a: Vec<T>,
    b: Vec<T>,
    rows: usize,
}

impl<T: Float> MlpWeights<T> {
    pub fn new(mlp: &Mlp, params: &Params<T>) -> Self {
        assert_eq!(
            params.len(),
            mlp.param_shapes().len(),
            "MlpInference: parameters do not match the MLP"
        );
        let n_layers = mlp.hidden.len() + 1;
        let layers: Vec<_> = (0..n_layers).map(|i| layer(params, 2 * i)).collect();
        let bias_transform = if mlp.bias_transform > 0 {
            params.vars[2 * n_layers].value().to_vec()
        } else {
            Vec::new()
        };
        let width = layers.iter().map(|l| l.inputs.max(l.outputs)).max().unwrap_or(0);
        Self {
            layers,
            inputs: mlp.inputs,
            bias_transform,
            width,
        }
    }

    pub fn inputs(&self) -> usize {
        self.inputs
    }

    pub fn outputs(&self) -> usize {
        self.layers.last().map_or(0, |l| l.outputs)
    }

    /// Multiply-adds per row (for GFLOP/s reports).
    pub fn macs_per_row(&self) -> usize {
        self.layers.iter().map(|l| l.inputs * l.outputs).sum()
    }

    /// Scratch for chunks of up to `rows` rows (allocates; create once per thread).
    pub fn scratch(&self, rows: usize) -> MlpScratch<T> {
        MlpScratch {
            a: vec![T::zero(); rows * self.width],
            b: vec![T::zero(); rows * self.width],
            rows,
        }
    }

    /// `out = mlp(x)` for at most `scratch.rows` rows, on this thread, without allocating.
    pub fn forward_chunk(&self, scratch: &mut MlpScratch<T>, x: &[T], out: &mut [T]) {
        let inputs = self.inputs;
        let rows = x.len() / inputs.max(1);
        assert!(
            rows <= scratch.rows,
            "MlpWeights::forward_chunk: {rows} rows, scratch holds {}",
            scratch.rows
        );
        let bt = &self.bias_transform;
        let width = inputs + bt.len();
        let (a, b) = (&mut scratch.a, &mut scratch.b);
        for (r, row) in x.chunks_exact(inputs).enumerate() {
            a[r * width..r * width + inputs].copy_from_slice(row);
            a[r * width + inputs..(r + 1) * width].copy_from_slice(bt);
        }
        let (mut src, mut dst) = (a, b);
        for (i, l) in self.layers.iter().enumerate() {
            let last = i + 1 == self.layers.len();
            let y = if last {
                &mut out[..]
            } else {
                &mut dst[..rows * l.outputs]
            };
            gemm(
                y,
                &src[..rows * l.inputs],
                &l.w,
                (rows, l.inputs, l.outputs),
                false,
                false,
                false,
            );
            bias_act(y, &l.b, !last);
            std::mem::swap(&mut src, &mut dst);
        }
    }
}

/// A frozen MLP in bf16 on AMX tiles ([`Precision::Bf16`]): each layer's input and weights are
/// rounded to bf16 and its products summed in f32, so outputs differ from [`MlpWeights`] by a few
/// bf16 roundings (relative 2⁻⁹ each) at several times the speed.
pub struct MlpBf16 {
    layers: Vec<PackedLayer>,
    inputs: usize,
    bias_transform: Vec<f32>,
    macs_per_row: usize,
}

/// One thread's bf16 activations for up to `rows` rows of an [`MlpBf16`].
pub struct MlpBf16Scratch {
    x: amx::Buffer,
    y: amx::Buffer,
    rows: usize,
}

impl MlpBf16 {
    pub fn new(mlp: &Mlp, params: &Params<f32>) -> Result<Self, NoAmx> {
        if !amx::available() {
            return Err(NoAmx);
        }
        let f32_weights = MlpWeights::new(mlp, params);
        let layers = f32_weights.layers.iter().map(PackedLayer::new).collect();
        Ok(Self {
            layers,
            inputs: f32_weights.inputs,
            bias_transform: f32_weights.bias_transform.clone(),
            macs_per_row: f32_weights.macs_per_row(),
        })
    }

    pub fn inputs(&self) -> usize {
        self.inputs
    }

    pub fn outputs(&self) -> usize {
        self.layers.last().map_or(0, |l| l.outputs)
    }

    /// Multiply-adds per row of the unpadded model (for GFLOP/s reports).
    pub fn macs_per_row(&self) -> usize {
        self.macs_per_row
    }

    /// Scratch for chunks of up to `rows` rows (allocates; create once per thread).
    pub fn scratch(&self, rows: usize) -> MlpBf16Scratch {
        let padded = amx::round_up(rows);
        let width = self
            .layers
            .iter()
            .map(|l| l.w.rows().max(l.w.cols()))
            .max()
            .unwrap_or(0);
        MlpBf16Scratch {
            x: amx::Buffer::zeros(padded * width),
            y: amx::Buffer::zeros(padded * width),
            rows,
        }
    }

    /// `out = mlp(x)` for at most `scratch.rows` rows, on this thread, without allocating.
    pub fn forward_chunk(&self, scratch: &mut MlpBf16Scratch, x: &[f32], out: &mut [f32]) {
        let rows = x.len() / self.inputs.max(1);
        assert!(
            rows <= scratch.rows,
            "MlpBf16::forward_chunk: {rows} rows, scratch holds {}",
            scratch.rows
        );
        let Some(first) = self.layers.first() else {
            return;
        };
        let padded = amx::round_up(rows);
        let (mut src, mut dst) = (&mut scratch.x, &mut scratch.y);
        let bt = &self.bias_transform;
        let parts = [(x, self.inputs, self.inputs), (&bt[..], bt.len(), 0)];
        pack_rows(src, first.w.rows(), padded, rows, &parts);
        let (hidden, last) = self.layers.split_at(self.layers.len() - 1);
        for l in hidden {
            l.relu_bf16(src, padded, dst);
            std::mem::swap(&mut src, &mut dst);
        }
        last[0].linear(src, padded, rows, out);
    }
}

/// A frozen MLP for batched forward passes over all cores.
pub struct MlpInference<T: Float> {
    weights: MlpWeights<T>,
    chunk_rows: usize,
    scratch: Vec<MlpScratch<T>>,
}

impl<T: Float> MlpInference<T> {
    pub fn new(mlp: &Mlp, params: &Params<T>) -> Self {
        Self::with_chunk_rows(mlp, params, DEFAULT_CHUNK_ROWS)
    }

    pub fn with_chunk_rows(mlp: &Mlp, params: &Params<T>, chunk_rows: usize) -> Self {
        Self {
            weights: MlpWeights::new(mlp, params),
            chunk_rows: chunk_rows.max(1),
            scratch: Vec::new(),
        }
    }

    pub fn outputs(&self) -> usize {
        self.weights.outputs()
    }

    /// Grows the scratch space to `rows` (the only place this path allocates).
    pub fn reserve(&mut self, rows: usize) {
        while self.scratch.len() < rows.div_ceil(self.chunk_rows) {
            self.scratch.push(self.weights.scratch(self.chunk_rows));
        }
    }

    /// `out = mlp(x)` for `x` of `rows × inputs` (row-major) into `out` of `rows × outputs`.
    pub fn forward(&mut self, x: &[T], out: &mut [T]) {
        let (inputs, outputs) = (self.weights.inputs, self.outputs());
        let rows = x.len() / inputs.max(1);
        assert_eq!(
            x.len(),
            rows * inputs,
            "MlpInference::forward: input is not rows × {inputs}"
        );
        assert_eq!(
            out.len(),
            rows * outputs,
            "MlpInference::forward: output is not {rows} × {outputs}"
        );
        self.reserve(rows);
        let (weights, chunk) = (&self.weights, self.chunk_rows);
        x.par_chunks(chunk * inputs)
            .zip(out.par_chunks_mut(chunk * outputs))
            .zip(self.scratch.par_iter_mut())
            .for_each(|((x, out), s)| weights.forward_chunk(s, x, out));
    }
}
