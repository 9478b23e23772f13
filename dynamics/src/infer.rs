//! The tape-free inference path: batched MLP and LSTM forward over thousands of rows.
//!
//! Weights are copied once into plain buffers; rows are split into fixed-size chunks, one
//! rayon task each, and every chunk owns preallocated scratch, so a call allocates nothing once
//! the workspace has grown to the largest batch seen (warm-up). GEMMs inside a chunk are
//! single-threaded; bias and activation are fused into one pass over the GEMM's output.

use rayon::prelude::*;

use crate::kernels::{bias_act, gemm};
use crate::nn::{Lstm, Mlp, Params};
use crate::Float;

/// Rows per parallel chunk: large enough for GEMM to run at its peak, small enough to balance
/// a few thousand candidates over the cores.
pub const DEFAULT_CHUNK_ROWS: usize = 128;

struct Layer<T> {
    w: Vec<T>,
    b: Vec<T>,
    inputs: usize,
    outputs: usize,
}

fn layer<T: Float>(params: &Params<T>, w: usize) -> Layer<T> {
    let (inputs, outputs) = params.vars[w].shape();
    Layer {
        w: params.vars[w].value().to_vec(),
        b: params.vars[w + 1].value().to_vec(),
        inputs,
        outputs,
    }
}

/// A frozen MLP for batched forward passes.
pub struct MlpInference<T: Float> {
    layers: Vec<Layer<T>>,
    inputs: usize,
    bias_transform: Vec<T>,
    chunk_rows: usize,
    width: usize,
    scratch: Vec<(Vec<T>, Vec<T>)>,
}

impl<T: Float> MlpInference<T> {
    pub fn new(mlp: &Mlp, params: &Params<T>) -> Self {
        Self::with_chunk_rows(mlp, params, DEFAULT_CHUNK_ROWS)
    }

    pub fn with_chunk_rows(mlp: &Mlp, params: &Params<T>, chunk_rows: usize) -> Self {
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
            chunk_rows: chunk_rows.max(1),
            width,
            scratch: Vec::new(),
        }
    }

    pub fn outputs(&self) -> usize {
        self.layers.last().map_or(0, |l| l.outputs)
    }

    /// Grows the scratch space to `rows` (the only place this path allocates).
    pub fn reserve(&mut self, rows: usize) {
        let chunks = rows.div_ceil(self.chunk_rows);
        let size = self.chunk_rows * self.width;
        while self.scratch.len() < chunks {
            self.scratch.push((vec![T::zero(); size], vec![T::zero(); size]));
        }
    }

    /// `out = mlp(x)` for `x` of `rows × inputs` (row-major) into `out` of `rows × outputs`.
    pub fn forward(&mut self, x: &[T], out: &mut [T]) {
        let (inputs, outputs) = (self.inputs, self.outputs());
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
        let (layers, bt, chunk) = (&self.layers, &self.bias_transform, self.chunk_rows);
        x.par_chunks(chunk * inputs)
            .zip(out.par_chunks_mut(chunk * outputs))
            .zip(self.scratch.par_iter_mut())
            .for_each(|((x, out), (a, b))| {
                let rows = x.len() / inputs;
                let width = inputs + bt.len();
                for (r, row) in x.chunks_exact(inputs).enumerate() {
                    a[r * width..r * width + inputs].copy_from_slice(row);
                    a[r * width + inputs..(r + 1) * width].copy_from_slice(bt);
                }
                let (mut src, mut dst) = (a, b);
                for (i, l) in layers.iter().enumerate() {
                    let last = i + 1 == layers.len();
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
            });
    }
}

/// A frozen LSTM whose per-row state advances one step per call, for MPC over candidates.
pub struct LstmInference<T: Float> {
    cells: Vec<Layer<T>>,
    head: Layer<T>,
    hidden: usize,
    chunk_rows: usize,
    rows: usize,
    /// Per chunk: h and c for every layer, then scratch for [x, h] and the gates.
    chunks: Vec<LstmChunk<T>>,
}

struct LstmChunk<T> {
    h: Vec<Vec<T>>,
    c: Vec<Vec<T>>,
    xh: Vec<T>,
    z: Vec<T>,
}

impl<T: Float> LstmInference<T> {
    pub fn new(lstm: &Lstm, params: &Params<T>) -> Self {
        assert_eq!(
            params.len(),
            lstm.param_shapes().len(),
            "LstmInference: parameters do not match the LSTM"
        );
        let cells = (0..lstm.layers).map(|l| layer(params, 2 * l)).collect();
        let head = layer(params, 2 * lstm.layers);
        Self {
            cells,
            head,
            hidden: lstm.hidden,
            chunk_rows: DEFAULT_CHUNK_ROWS,
            rows: 0,
            chunks: Vec::new(),
        }
    }

    /// Sets `rows` sequences, every one starting from the same state (`h`, `c`: one
    /// `hidden`-vector per layer; empty for zeros).
    pub fn reset(&mut self, rows: usize, h: &[Vec<T>], c: &[Vec<T>]) {
        let (hd, layers) = (self.hidden, self.cells.len());
        let n_chunks = rows.div_ceil(self.chunk_rows);
        while self.chunks.len() < n_chunks {
            let width = self.cells.iter().map(|l| l.inputs).max().unwrap_or(0);
            self.chunks.push(LstmChunk {
                h: vec![vec![T::zero(); self.chunk_rows * hd]; layers],
                c: vec![vec![T::zero(); self.chunk_rows * hd]; layers],
                xh: vec![T::zero(); self.chunk_rows * width],
                z: vec![T::zero(); self.chunk_rows * 4 * hd],
            });
        }
        self.rows = rows;
        for chunk in &mut self.chunks[..n_chunks] {
            for l in 0..layers {
                for (state, init) in [(&mut chunk.h[l], h.get(l)), (&mut chunk.c[l], c.get(l))] {
                    match init {
                        Some(v) => state.chunks_exact_mut(hd).for_each(|row| row.copy_from_slice(v)),
                        None => state.fill(T::zero()),
                    }
                }
            }
        }
    }

    /// Advances every row by one input (`rows × inputs`) and writes the head's output.
    pub fn step(&mut self, x: &[T], out: &mut [T]) {
        let (hd, chunk_rows, rows) = (self.hidden, self.chunk_rows, self.rows);
        let inputs = self.cells[0].inputs - hd;
        let outputs = self.head.outputs;
        assert_eq!(
            x.len(),
            rows * inputs,
            "LstmInference::step: input is not {rows} × {inputs} (call reset first)"
        );
        assert_eq!(
            out.len(),
            rows * outputs,
            "LstmInference::step: output is not {rows} × {outputs}"
        );
        let (cells, head) = (&self.cells, &self.head);
        x.par_chunks(chunk_rows * inputs)
            .zip(out.par_chunks_mut(chunk_rows * outputs))
            .zip(self.chunks.par_iter_mut())
            .for_each(|((x, out), st)| {
                let n = x.len() / inputs;
                for (l, cell) in cells.iter().enumerate() {
                    let input = cell.inputs - hd;
                    let width = cell.inputs;
                    for r in 0..n {
                        let dst = &mut st.xh[r * width..(r + 1) * width];
                        let src = if l == 0 {
                            &x[r * input..(r + 1) * input]
                        } else {
                            &st.h[l - 1][r * hd..(r + 1) * hd]
                        };
                        dst[..input].copy_from_slice(src);
                        dst[input..].copy_from_slice(&st.h[l][r * hd..(r + 1) * hd]);
                    }
                    let z = &mut st.z[..n * 4 * hd];
                    gemm(z, &st.xh[..n * width], &cell.w, (n, width, 4 * hd), false, false, false);
                    bias_act(z, &cell.b, false);
                    let (h, c) = (&mut st.h[l], &mut st.c[l]);
                    for r in 0..n {
                        let zr = &z[r * 4 * hd..(r + 1) * 4 * hd];
                        for j in 0..hd {
                            let i = sigmoid(zr[j]);
                            let f = sigmoid(zr[hd + j]);
                            let g = zr[2 * hd + j].tanh();
                            let o = sigmoid(zr[3 * hd + j]);
                            let cj = f * c[r * hd + j] + i * g;
                            c[r * hd + j] = cj;
                            h[r * hd + j] = o * cj.tanh();
                        }
                    }
                }
                let top = &st.h[cells.len() - 1][..n * hd];
                gemm(out, top, &head.w, (n, hd, outputs), false, false, false);
                bias_act(out, &head.b, false);
            });
    }
}

fn sigmoid<T: Float>(x: T) -> T {
    T::one() / (T::one() + (-x).exp())
}
