//! What the MLP and LSTM inference paths share: plain layers, AMX-packed layers and their row
//! packing, the chunk size.

use crate::kernels::amx;
use crate::nn::Params;
use crate::Float;

/// Rows per parallel chunk: large enough for GEMM to run at its peak, small enough to balance
/// a few thousand candidates over the cores.
pub const DEFAULT_CHUNK_ROWS: usize = 128;

pub(super) struct Layer<T> {
    pub(super) w: Vec<T>,
    pub(super) b: Vec<T>,
    pub(super) inputs: usize,
    pub(super) outputs: usize,
}

pub(super) fn layer<T: Float>(params: &Params<T>, w: usize) -> Layer<T> {
    let (inputs, outputs) = params.vars[w].shape();
    Layer {
        w: params.vars[w].value().to_vec(),
        b: params.vars[w + 1].value().to_vec(),
        inputs,
        outputs,
    }
}

/// bf16 inference needs AMX, which only recent Intel CPUs have.
#[derive(Debug, thiserror::Error)]
#[error("precision bf16 needs AMX-BF16 tiles (Intel Xeon Sapphire Rapids or later); this CPU or OS has none, use f32")]
pub struct NoAmx;

/// A linear layer packed for AMX; `padded` below is a row count rounded up to [`amx::BLOCK`]
/// (rows past the real ones are zero inputs whose outputs are never read).
pub(super) struct PackedLayer {
    pub(super) w: amx::Packed,
    /// Bias padded with zeros to `w.cols()`.
    pub(super) b: Vec<f32>,
    pub(super) outputs: usize,
}

impl PackedLayer {
    pub(super) fn new(l: &Layer<f32>) -> Self {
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
    pub(super) fn linear(&self, a: &[u16], padded: usize, rows: usize, out: &mut [f32]) {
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
    pub(super) fn relu_bf16(&self, a: &[u16], padded: usize, next: &mut [u16]) {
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
pub(super) fn pack_rows(dst: &mut [u16], width: usize, padded: usize, rows: usize, parts: &[(&[f32], usize, usize)]) {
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
