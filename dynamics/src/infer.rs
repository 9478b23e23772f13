//! The tape-free inference path: batched MLP and LSTM forward over thousands of rows.
//!
//! Weights are copied once into plain buffers; rows are split into fixed-size chunks, one
//! rayon task each, and every chunk owns preallocated scratch, so a call allocates nothing once
//! the workspace has grown to the largest batch seen (warm-up). GEMMs inside a chunk are
//! single-threaded; bias and activation are fused into one pass over the GEMM's output.

use rayon::prelude::*;

use crate::kernels::{amx, bias_act, gemm};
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

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::F32 => "f32",
            Self::Bf16 => "bf16",
        })
    }
}

impl std::str::FromStr for Precision {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "f32" => Ok(Self::F32),
            "bf16" => Ok(Self::Bf16),
            _ => Err(format!("unknown precision '{s}' (one of: f32, bf16)")),
        }
    }
}

/// bf16 inference needs AMX, which only recent Intel CPUs have.
#[derive(Debug, thiserror::Error)]
#[error("precision bf16 needs AMX-BF16 tiles (Intel Xeon Sapphire Rapids or later); this CPU or OS has none, use f32")]
pub struct NoAmx;

/// A linear layer packed for AMX; `padded` below is a row count rounded up to [`amx::BLOCK`]
/// (rows past the real ones are zero inputs whose outputs are never read).
struct PackedLayer {
    w: amx::Packed,
    /// Bias padded with zeros to `w.cols()`.
    b: Vec<f32>,
    outputs: usize,
}

impl PackedLayer {
    fn new(l: &Layer<f32>) -> Self {
        let w = amx::Packed::new(&l.w, l.inputs, l.outputs);
        let mut b = l.b.clone();
        b.resize(w.cols(), 0.0);
        Self {
            w,
            b,
            outputs: l.outputs,
        }
    }

    /// `out = a·W + b` for the first `rows` of `a`'s `padded` rows (`out`: rows × outputs).
    fn linear(&self, a: &[u16], padded: usize, rows: usize, out: &mut [f32]) {
        let (k, outputs) = (self.w.rows(), self.outputs);
        amx::gemm_blocks(&a[..padded * k], k, &self.w, padded, |row, col, block| {
            let cols = outputs.saturating_sub(col).min(amx::BLOCK);
            let real = rows.saturating_sub(row).min(amx::BLOCK);
            for (r, v) in block.0.chunks_exact(amx::BLOCK).take(real).enumerate() {
                let o = &mut out[(row + r) * outputs + col..][..cols];
                for ((o, &v), &b) in o.iter_mut().zip(v).zip(&self.b[col..]) {
                    *o = v + b;
                }
            }
        });
    }

    /// `next = bf16(relu(a·W + b))` for all `padded` rows (`next`: padded × `w.cols()`; padded
    /// columns come out zero, as the next layer's padded rows need).
    fn relu_bf16(&self, a: &[u16], padded: usize, next: &mut [u16]) {
        let (k, n) = (self.w.rows(), self.w.cols());
        let next = &mut next[..padded * n];
        amx::gemm_blocks(&a[..padded * k], k, &self.w, padded, |row, col, block| {
            amx::bias_relu_bf16(block, &self.b[col..col + amx::BLOCK], &mut next[row * n + col..], n)
        });
    }
}

/// Fills `dst`'s first `padded` rows of `width` with bf16 rows `[parts…]` for `r < rows`, zeros
/// elsewhere; a part `(src, len, stride)` contributes `src[r·stride..][..len]` (stride 0: the same
/// values in every row).
fn pack_rows(dst: &mut [u16], width: usize, padded: usize, rows: usize, parts: &[(&[f32], usize, usize)]) {
    for (r, row) in dst[..padded * width].chunks_exact_mut(width).enumerate() {
        row.fill(0);
        if r < rows {
            let mut at = 0;
            for &(src, len, stride) in parts {
                amx::to_bf16(&mut row[at..at + len], &src[r * stride..][..len]);
                at += len;
            }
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

/// A frozen LSTM: weight buffers shared read-only between threads.
pub struct LstmWeights<T: Float> {
    cells: Vec<Layer<T>>,
    head: Layer<T>,
    hidden: usize,
}

/// One thread's recurrent state (h and c per layer), the gates' products' input `[x, h]` (a
/// `Vec<T>`, or an [`amx::Buffer`] of bf16 for [`LstmBf16`]) and the gates for up to `rows` rows.
pub struct LstmScratch<T, X = Vec<T>> {
    h: Vec<Vec<T>>,
    c: Vec<Vec<T>>,
    xh: X,
    z: Vec<T>,
    rows: usize,
}

impl<T: Float, X> LstmScratch<T, X> {
    /// Row `r`'s state: (h, c), one `hidden`-vector per layer.
    pub fn row_state(&self, r: usize, hidden: usize) -> (Vec<Vec<T>>, Vec<Vec<T>>) {
        let pick = |v: &Vec<Vec<T>>| v.iter().map(|l| l[r * hidden..(r + 1) * hidden].to_vec()).collect();
        (pick(&self.h), pick(&self.c))
    }

    /// Sets every row of every layer's (h, c) to `h[l]`, `c[l]` (zeros where absent).
    fn reset(&mut self, hd: usize, h: &[Vec<T>], c: &[Vec<T>]) {
        for l in 0..self.h.len() {
            for (state, init) in [(&mut self.h[l], h.get(l)), (&mut self.c[l], c.get(l))] {
                match init {
                    Some(v) => state.chunks_exact_mut(hd).for_each(|row| row.copy_from_slice(v)),
                    None => state.fill(T::zero()),
                }
            }
        }
    }
}

/// An [`LstmBf16`]'s scratch: f32 state and gates, bf16 product inputs.
pub type LstmBf16Scratch = LstmScratch<f32, amx::Buffer>;

impl<T: Float> LstmWeights<T> {
    pub fn new(lstm: &Lstm, params: &Params<T>) -> Self {
        assert_eq!(
            params.len(),
            lstm.param_shapes().len(),
            "LstmInference: parameters do not match the LSTM"
        );
        Self {
            cells: (0..lstm.layers).map(|l| layer(params, 2 * l)).collect(),
            head: layer(params, 2 * lstm.layers),
            hidden: lstm.hidden,
        }
    }

    pub fn hidden(&self) -> usize {
        self.hidden
    }

    pub fn inputs(&self) -> usize {
        self.cells[0].inputs - self.hidden
    }

    pub fn outputs(&self) -> usize {
        self.head.outputs
    }

    /// Multiply-adds per row and step (for GFLOP/s reports).
    pub fn macs_per_row(&self) -> usize {
        self.cells
            .iter()
            .chain([&self.head])
            .map(|l| l.inputs * l.outputs)
            .sum()
    }

    /// Scratch for chunks of up to `rows` rows (allocates; create once per thread).
    pub fn scratch(&self, rows: usize) -> LstmScratch<T> {
        let (hd, layers) = (self.hidden, self.cells.len());
        let width = self.cells.iter().map(|l| l.inputs).max().unwrap_or(0);
        LstmScratch {
            h: vec![vec![T::zero(); rows * hd]; layers],
            c: vec![vec![T::zero(); rows * hd]; layers],
            xh: vec![T::zero(); rows * width],
            z: vec![T::zero(); rows * 4 * hd],
            rows,
        }
    }

    /// Every row of `scratch` starts from the same state (`h`, `c`: one `hidden`-vector per
    /// layer; empty for zeros).
    pub fn reset_chunk(&self, scratch: &mut LstmScratch<T>, h: &[Vec<T>], c: &[Vec<T>]) {
        scratch.reset(self.hidden, h, c);
    }

    /// Advances the first `x.len() / inputs` rows by one input and writes the head's output,
    /// on this thread, without allocating.
    pub fn step_chunk(&self, st: &mut LstmScratch<T>, x: &[T], out: &mut [T]) {
        let hd = self.hidden;
        let n = x.len() / self.inputs();
        assert!(
            n <= st.rows,
            "LstmWeights::step_chunk: {n} rows, scratch holds {}",
            st.rows
        );
        for (l, cell) in self.cells.iter().enumerate() {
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
            cell_update(z, 4 * hd, &cell.b, &mut st.h[l][..n * hd], &mut st.c[l][..n * hd]);
        }
        let top = &st.h[self.cells.len() - 1][..n * hd];
        gemm(out, top, &self.head.w, (n, hd, self.head.outputs), false, false, false);
        bias_act(out, &self.head.b, false);
    }
}

/// A frozen LSTM in bf16 on AMX tiles ([`Precision::Bf16`]): the gate and head products take
/// bf16 inputs and weights and sum in f32; the cell state, the gates' nonlinearities and `h` stay
/// f32 (rounded to bf16 only as the next product's input).
pub struct LstmBf16 {
    cells: Vec<PackedLayer>,
    head: PackedLayer,
    hidden: usize,
    inputs: usize,
    macs_per_row: usize,
}

impl LstmBf16 {
    pub fn new(lstm: &Lstm, params: &Params<f32>) -> Result<Self, NoAmx> {
        if !amx::available() {
            return Err(NoAmx);
        }
        let f32_weights = LstmWeights::new(lstm, params);
        Ok(Self {
            cells: f32_weights.cells.iter().map(PackedLayer::new).collect(),
            head: PackedLayer::new(&f32_weights.head),
            hidden: f32_weights.hidden,
            inputs: f32_weights.inputs(),
            macs_per_row: f32_weights.macs_per_row(),
        })
    }

    pub fn hidden(&self) -> usize {
        self.hidden
    }

    pub fn inputs(&self) -> usize {
        self.inputs
    }

    pub fn outputs(&self) -> usize {
        self.head.outputs
    }

    /// Multiply-adds per row and step of the unpadded model (for GFLOP/s reports).
    pub fn macs_per_row(&self) -> usize {
        self.macs_per_row
    }

    /// Scratch for chunks of up to `rows` rows (allocates; create once per thread).
    pub fn scratch(&self, rows: usize) -> LstmBf16Scratch {
        let (hd, layers) = (self.hidden, self.cells.len());
        let padded = amx::round_up(rows);
        let width = self
            .cells
            .iter()
            .chain([&self.head])
            .map(|l| l.w.rows())
            .max()
            .unwrap_or(0);
        let gates = self.cells.iter().map(|l| l.w.cols()).max().unwrap_or(0);
        LstmScratch {
            h: vec![vec![0.0; rows * hd]; layers],
            c: vec![vec![0.0; rows * hd]; layers],
            xh: amx::Buffer::zeros(padded * width),
            z: vec![0.0; padded * gates],
            rows,
        }
    }

    /// Every row of `scratch` starts from the same state (`h`, `c`: one `hidden`-vector per
    /// layer; empty for zeros).
    pub fn reset_chunk(&self, scratch: &mut LstmBf16Scratch, h: &[Vec<f32>], c: &[Vec<f32>]) {
        scratch.reset(self.hidden, h, c);
    }

    /// Advances the first `x.len() / inputs` rows by one input and writes the head's output,
    /// on this thread, without allocating.
    pub fn step_chunk(&self, st: &mut LstmBf16Scratch, x: &[f32], out: &mut [f32]) {
        let hd = self.hidden;
        let n = x.len() / self.inputs;
        assert!(
            n <= st.rows,
            "LstmBf16::step_chunk: {n} rows, scratch holds {}",
            st.rows
        );
        let padded = amx::round_up(n);
        for (l, cell) in self.cells.iter().enumerate() {
            let (width, ldz) = (cell.w.rows(), cell.w.cols());
            let (below, this) = st.h.split_at_mut(l);
            let input: (&[f32], usize, usize) = match below.last() {
                None => (x, self.inputs, self.inputs),
                Some(h) => (h, hd, hd),
            };
            pack_rows(&mut st.xh, width, padded, n, &[input, (&this[0][..], hd, hd)]);
            let z = &mut st.z[..padded * ldz];
            amx::gemm(z, ldz, &st.xh[..padded * width], width, &cell.w, padded);
            cell_update(
                z,
                ldz,
                &cell.b[..4 * hd],
                &mut this[0][..n * hd],
                &mut st.c[l][..n * hd],
            );
        }
        let top = &st.h[self.cells.len() - 1];
        pack_rows(&mut st.xh, self.head.w.rows(), padded, n, &[(top, hd, hd)]);
        self.head.linear(&st.xh, padded, n, out);
    }
}

/// A frozen LSTM whose per-row state advances one step per call, over all cores.
pub struct LstmInference<T: Float> {
    weights: LstmWeights<T>,
    chunk_rows: usize,
    rows: usize,
    chunks: Vec<LstmScratch<T>>,
}

impl<T: Float> LstmInference<T> {
    pub fn new(lstm: &Lstm, params: &Params<T>) -> Self {
        Self {
            weights: LstmWeights::new(lstm, params),
            chunk_rows: DEFAULT_CHUNK_ROWS,
            rows: 0,
            chunks: Vec::new(),
        }
    }

    /// Sets `rows` sequences, every one starting from the same state (`h`, `c`: one
    /// `hidden`-vector per layer; empty for zeros).
    pub fn reset(&mut self, rows: usize, h: &[Vec<T>], c: &[Vec<T>]) {
        while self.chunks.len() < rows.div_ceil(self.chunk_rows) {
            self.chunks.push(self.weights.scratch(self.chunk_rows));
        }
        self.rows = rows;
        for chunk in &mut self.chunks[..rows.div_ceil(self.chunk_rows)] {
            self.weights.reset_chunk(chunk, h, c);
        }
    }

    /// Advances every row by one input (`rows × inputs`) and writes the head's output.
    pub fn step(&mut self, x: &[T], out: &mut [T]) {
        let (chunk_rows, rows) = (self.chunk_rows, self.rows);
        let (inputs, outputs) = (self.weights.inputs(), self.weights.outputs());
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
        let weights = &self.weights;
        x.par_chunks(chunk_rows * inputs)
            .zip(out.par_chunks_mut(chunk_rows * outputs))
            .zip(self.chunks.par_iter_mut())
            .for_each(|((x, out), st)| weights.step_chunk(st, x, out));
    }
}

/// The LSTM cell for the rows of `h` and `c` (each `hidden = bias.len() / 4` wide) from gate
/// pre-activations `z` (rows of stride `ldz`, the first 4·hidden used: i, f, g, o) plus `bias`:
/// c ← f·c + i·g, h ← o·tanh(c). In AVX-512 where the CPU has it: the build targets plain x86-64,
/// and with SSE2 this loop took as long as the cell's GEMM.
fn cell_update<T: Float>(z: &[T], ldz: usize, bias: &[T], h: &mut [T], c: &mut [T]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU has AVX-512F, checked just above.
        return unsafe { cell_update_avx512(z, ldz, bias, h, c) };
    }
    cell_update_body(z, ldz, bias, h, c)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn cell_update_avx512<T: Float>(z: &[T], ldz: usize, bias: &[T], h: &mut [T], c: &mut [T]) {
    cell_update_body(z, ldz, bias, h, c)
}

#[inline(always)]
fn cell_update_body<T: Float>(z: &[T], ldz: usize, bias: &[T], h: &mut [T], c: &mut [T]) {
    let hd = bias.len() / 4;
    let (bi, rest) = bias.split_at(hd);
    let (bf, rest) = rest.split_at(hd);
    let (bg, bo) = rest.split_at(hd);
    for ((zr, hr), cr) in z.chunks(ldz).zip(h.chunks_exact_mut(hd)).zip(c.chunks_exact_mut(hd)) {
        let (zi, rest) = zr.split_at(hd);
        let (zf, rest) = rest.split_at(hd);
        let (zg, zo) = rest.split_at(hd);
        let gates = zi
            .iter()
            .zip(bi)
            .zip(zf.iter().zip(bf))
            .zip(zg.iter().zip(bg))
            .zip(zo.iter().zip(bo));
        for ((hj, cj), ((((&i, &bi), (&f, &bf)), (&g, &bg)), (&o, &bo))) in hr.iter_mut().zip(cr.iter_mut()).zip(gates)
        {
            let cell = sigmoid(f + bf) * *cj + sigmoid(i + bi) * (g + bg).tanh_fast();
            *cj = cell;
            *hj = sigmoid(o + bo) * cell.tanh_fast();
        }
    }
}

/// σ(x) = (1 + tanh(x/2)) / 2, on the fast tanh.
#[inline(always)]
fn sigmoid<T: Float>(x: T) -> T {
    let half = T::c(0.5);
    half + half * (half * x).tanh_fast()
}
