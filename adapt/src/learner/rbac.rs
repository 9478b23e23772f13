//! RBAC's training objective: the LSTM run from the zero state over each window's past and scored
//! on its future, in blocks rolled as a plan does; its gradient over chunks of windows in parallel.

use super::{Learner, Net};
use crate::data::Batch;
use dynamics::{Tensor, Var};

impl Learner {
    /// RBAC's training loss: the LSTM runs from the zero state over each window's M warm-up
    /// transitions and is scored on the next K (back-propagation through all M + K steps).
    /// Windows are the rows of one batch. With `rule.loss_steps = h ≥ 2` the K are scored in
    /// blocks of h as a plan runs: each block starts from the recorded state and feeds the LSTM
    /// its own predicted states after that (in [`future_loss`](Self::future_loss)'s units); its
    /// hidden state runs on through the blocks.
    pub(super) fn sequence_loss(&self, windows: &[(Batch, Batch)]) -> Var<f32> {
        let Net::Lstm(lstm) = &self.net else {
            panic!("sequence_loss needs the LSTM")
        };
        let (o, a) = (self.arch.obs, self.arch.act);
        let (m, k) = (windows[0].0.rows(o), windows[0].1.rows(o));
        // Step i of every window, as one batch of rows.
        let at = |i: usize| {
            let mut b = Batch::default();
            for (past, future) in windows {
                let (src, j) = if i < m { (past, i) } else { (future, i - m) };
                b.s.extend_from_slice(&src.s[j * o..(j + 1) * o]);
                b.a.extend_from_slice(&src.a[j * a..(j + 1) * a]);
                b.next.extend_from_slice(&src.next[j * o..(j + 1) * o]);
            }
            self.xy(&b)
        };
        let h = self.rule.loss_steps.max(1);
        let shift = (h > 1).then(|| self.error_shift());
        let mut state = lstm.zero_state(windows.len());
        let mut total: Option<Var<f32>> = None;
        // The state error carried within a block.
        let mut error: Option<Var<f32>> = None;
        for i in 0..m + k {
            let (x, y) = at(i);
            if i >= m && (i - m) % h == 0 {
                error = None;
            }
            let input = match (&error, &shift) {
                (Some(e), Some(shift)) => x.add(&e.matmul(shift)),
                _ => x,
            };
            let (pred, next) = lstm.step(&self.params.vars, &input, &state);
            state = next;
            if i >= m {
                let l = if h == 1 {
                    pred.mse(&y)
                } else {
                    let e = match error.take() {
                        Some(e) => e.add(&pred.sub(&y)),
                        None => pred.sub(&y),
                    };
                    let l = e.square().mean();
                    error = Some(e);
                    l
                };
                total = Some(match total {
                    Some(t) => t.add(&l),
                    None => l,
                });
            }
        }
        total.expect("k > 0").mul_scalar(1.0 / k as f32)
    }

    /// The gradient of RBAC's sequence loss over `windows` and the loss: the windows are split
    /// into one chunk per thread, each chunk's graph built and differentiated on its own thread
    /// (the LSTM's small per-step products leave a core idle otherwise), and the chunks' gradients
    /// summed in order, weighted by their share of the windows.
    pub(super) fn sequence_gradient(&self, windows: &[(Batch, Batch)]) -> (Vec<Tensor<f32>>, f32) {
        use rayon::prelude::*;
        let size = windows.len().div_ceil(rayon::current_num_threads()).max(1);
        let per: Vec<(Vec<Tensor<f32>>, f32, f32)> = windows
            .par_chunks(size)
            .map(|chunk| {
                let loss = self.sequence_loss(chunk);
                let share = chunk.len() as f32 / windows.len() as f32;
                let g = dynamics::grad(&loss, &self.params.vars, false)
                    .into_iter()
                    .map(|g| g.value().clone())
                    .collect();
                (g, loss.item(), share)
            })
            .collect();
        let mut total: Vec<Vec<f32>> = per[0].0.iter().map(|g| vec![0.0; g.len()]).collect();
        let mut loss = 0.0;
        for (g, l, share) in &per {
            for (t, gi) in total.iter_mut().zip(g) {
                t.iter_mut().zip(gi.data()).for_each(|(t, x)| *t += share * x);
            }
            loss += share * l;
        }
        let shapes = per[0].0.iter().map(|g| g.shape());
        (
            total
                .into_iter()
                .zip(shapes)
                .map(|(v, s)| Tensor::from_vec(v, s))
                .collect(),
            loss,
        )
    }
}
