//! The parallel candidate evaluator every sampling planner shares: candidates are split into
//! fixed-size chunks, one rayon task each, each with its own model workspace and buffers, so the
//! model's GEMMs run single-threaded inside a chunk and nothing is allocated after warm-up.

use crate::{BatchDynamics, BatchReward};
use rayon::prelude::*;

/// Most rows per chunk. Candidates are split into a multiple of the thread count of chunks of at
/// most this many rows: large enough for GEMM to run near its peak, and balanced over the cores
/// (measured: 2500 × 15 with a 3×512 MLP takes 188 ms in chunks of 64 rows, 168 ms with 128,
/// 158 ms with 250, 177 ms with 512 rows, whose 5 chunks load 2 cores unevenly).
pub const CHUNK_ROWS: usize = 256;

struct Chunk<W> {
    ws: W,
    s: Vec<f32>,
    next: Vec<f32>,
    r: Vec<f32>,
}

/// Rolls candidate action sequences through a model and sums their rewards.
pub struct Evaluator<W> {
    /// Rows every chunk's buffers hold (the most a chunk gets).
    chunk_rows: usize,
    chunks: Vec<Chunk<W>>,
}

impl<W: Send> Default for Evaluator<W> {
    fn default() -> Self {
        Self::new(CHUNK_ROWS)
    }
}

impl<W: Send> Evaluator<W> {
    pub fn new(chunk_rows: usize) -> Self {
        Self {
            chunk_rows: chunk_rows.max(1),
            chunks: Vec::new(),
        }
    }

    /// Rows per chunk for `n` candidates: a multiple of the thread count of chunks, each at most
    /// `chunk_rows`; then grows the chunk pool (the only place this allocates).
    fn reserve<D: BatchDynamics<Workspace = W>>(&mut self, model: &D, n: usize) -> usize {
        let threads = rayon::current_num_threads().max(1);
        let n_chunks = threads * n.div_ceil(threads * self.chunk_rows);
        let (rows, s) = (n.div_ceil(n_chunks.max(1)).max(1), model.state_dim());
        let capacity = self.chunk_rows;
        while self.chunks.len() < n.div_ceil(rows) {
            self.chunks.push(Chunk {
                ws: model.workspace(capacity),
                s: vec![0.0; capacity * s],
                next: vec![0.0; capacity * s],
                r: vec![0.0; capacity],
            });
        }
        rows
    }

    /// `returns[i]` = Σ_h r(ŝ_h, a_h, ŝ_{h+1}) for the `n` sequences in `actions`, laid out
    /// `[h][i][a]` (horizon × n × A), all starting at `state`. A sequence whose return is not
    /// finite gets −∞, so selection drops it; the count of those is returned.
    pub fn evaluate<D: BatchDynamics<Workspace = W>, R: BatchReward>(
        &mut self,
        model: &D,
        reward: &R,
        state: &[f32],
        actions: &[f32],
        horizon: usize,
        returns: &mut [f32],
    ) -> usize {
        let (s_dim, a_dim, n) = (model.state_dim(), model.action_dim(), returns.len());
        assert_eq!(
            state.len(),
            s_dim,
            "state has {} entries, the model {s_dim}",
            state.len()
        );
        assert_eq!(actions.len(), horizon * n * a_dim, "actions: horizon × n × action_dim");
        let rows = self.reserve(model, n);
        self.chunks
            .par_iter_mut()
            .zip(returns.par_chunks_mut(rows))
            .enumerate()
            .map(|(c, (chunk, ret))| {
                let (m, first) = (ret.len(), c * rows);
                model.begin(&mut chunk.ws);
                let (s, next, r) = (
                    &mut chunk.s[..m * s_dim],
                    &mut chunk.next[..m * s_dim],
                    &mut chunk.r[..m],
                );
                s.chunks_exact_mut(s_dim).for_each(|row| row.copy_from_slice(state));
                ret.fill(0.0);
                for h in 0..horizon {
                    let start = (h * n + first) * a_dim;
                    let a = &actions[start..start + m * a_dim];
                    model.predict(&mut chunk.ws, s, a, next);
                    reward.reward(s, a, next, r);
                    ret.iter_mut().zip(r.iter()).for_each(|(t, r)| *t += r);
                    s.copy_from_slice(next);
                }
                let mut dropped = 0;
                for t in ret.iter_mut().filter(|t| !t.is_finite()) {
                    *t = f32::NEG_INFINITY;
                    dropped += 1;
                }
                dropped
            })
            .sum()
    }
}

/// Index of the largest finite return, if any.
pub fn argmax(returns: &[f32]) -> Option<usize> {
    returns
        .iter()
        .enumerate()
        .filter(|(_, r)| r.is_finite())
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, _)| i)
}

/// Copies sequence `i` out of the `[h][n][a]` layout into `out` (H × A).
pub fn gather(actions: &[f32], n: usize, i: usize, a_dim: usize, out: &mut [f32]) {
    for (h, dst) in out.chunks_exact_mut(a_dim).enumerate() {
        let start = (h * n + i) * a_dim;
        dst.copy_from_slice(&actions[start..start + a_dim]);
    }
}

/// Writes the H × A sequence `seq` as candidate `i` of the `[h][n][a]` layout.
pub fn scatter(seq: &[f32], n: usize, i: usize, a_dim: usize, actions: &mut [f32]) {
    for (h, src) in seq.chunks_exact(a_dim).enumerate() {
        let start = (h * n + i) * a_dim;
        actions[start..start + a_dim].copy_from_slice(src);
    }
}
