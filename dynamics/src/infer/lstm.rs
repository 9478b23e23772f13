//! The tape-free LSTM: frozen weights stepped over batches of rows, in f32 or bf16 on AMX tiles,
//! each row keeping its own state.

use super::layer::{layer, pack_rows, Layer, NoAmx, PackedLayer, DEFAULT_CHUNK_ROWS};
use crate::kernels::{amx, bias_act, gemm};
use crate::nn::{Lstm, Params};
use crate::Float;
use rayon::prelude::*;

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
