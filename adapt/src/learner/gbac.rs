//! GBAC's training objective: the post-update loss on a window's future (one-step or rolled
//! several steps as a plan does), learned per-parameter step sizes ψ, and θ's own prior term.

use super::{Learner, Net, Xy};
use dynamics::meta::{Order, Window};
use dynamics::{Axis, Params, Tensor, Var};

impl Learner {
    /// GBAC's post-update loss on a window's future rows (consecutive transitions): the one-step
    /// loss, or with `rule.loss_steps = h ≥ 2` the mean over i < h of the squared error of the
    /// state predicted i + 1 steps ahead from every start that has h future rows, each step fed
    /// the model's own predicted state and the recorded action. Errors are kept in Δ-normalized
    /// units, e = (ŝ − s)/σ_Δ, so that e₁ is the one-step loss's residual and e_{i+1} = e_i +
    /// (predicted − true normalized Δ); the next input is the true one moved by e_i σ_Δ/σ_s.
    pub fn future_loss(&self, params: &[Var<f32>], xy: &Xy) -> Var<f32> {
        let (x, y) = xy;
        let rows = x.shape().0;
        let h = self.rule.loss_steps.min(rows);
        if h <= 1 {
            return self.loss(params, xy);
        }
        let Net::Mlp(mlp) = &self.net else {
            panic!("future_loss is the MLP's")
        };
        let shift = self.error_shift();
        let starts = rows - h + 1;
        let mut error: Option<Var<f32>> = None;
        let mut total: Option<Var<f32>> = None;
        for i in 0..h {
            let xi = x.slice(Axis::Rows, i, i + starts);
            let yi = y.slice(Axis::Rows, i, i + starts);
            let input = match &error {
                Some(e) => xi.add(&e.matmul(&shift)),
                None => xi,
            };
            let step = mlp.forward(params, &input).sub(&yi);
            let e = match error {
                Some(e) => e.add(&step),
                None => step,
            };
            let l = e.square().mean();
            total = Some(match total {
                Some(t) => t.add(&l),
                None => l,
            });
            error = Some(e);
        }
        total.expect("h ≥ 2").mul_scalar(1.0 / h as f32)
    }

    /// e ↦ its shift of the normalized input: a state error e in Δ-normalized units moves the
    /// state input by e σ_Δ/σ_s (blind inputs stay 0, actions are recorded).
    pub(super) fn error_shift(&self) -> Var<f32> {
        let (o, a) = (self.arch.obs, self.arch.act);
        let n = &self.norms;
        Var::constant(Tensor::from_fn((o, o + a), |r, c| {
            if r == c && !self.arch.blind.contains(&c) {
                (n.delta.std[c] / n.obs.std[c]) as f32
            } else {
                0.0
            }
        }))
    }

    /// φ = θ − ψ ⊙ ∇L_past(θ), repeated `rule.steps` times; on the graph when `create_graph`.
    pub(super) fn inner_psi(&self, psi: &Params<f32>, past: &Xy, create_graph: bool) -> Vec<Var<f32>> {
        let mut phi = self.params.vars.clone();
        for _ in 0..self.rule.steps {
            let g = dynamics::grad(&self.loss(&phi, past), &phi, create_graph);
            phi = phi
                .iter()
                .zip(&g)
                .zip(&psi.vars)
                .map(|((p, g), s)| p.sub(&s.mul(g)))
                .collect();
        }
        phi
    }

    /// The meta-gradient with respect to θ and ψ, averaged over windows (in parallel, summed in
    /// window order so results are deterministic).
    pub(super) fn meta_gradient_psi(&self, windows: &[Window<f32>]) -> (Vec<Tensor<f32>>, Vec<Tensor<f32>>, f32) {
        use rayon::prelude::*;
        let (psi, _) = self.psi.as_ref().expect("learned step sizes");
        let per: Vec<(Vec<Tensor<f32>>, f32)> = windows
            .par_iter()
            .map(|w| {
                let phi = self.inner_psi(psi, &w.past, self.rule.order == Order::Second);
                let l = self.future_loss(&phi, &w.future);
                let wrt: Vec<Var<f32>> = self.params.vars.iter().chain(&psi.vars).cloned().collect();
                let g = dynamics::grad(&l, &wrt, false)
                    .into_iter()
                    .map(|g| g.value().clone())
                    .collect();
                (g, l.item())
            })
            .collect();
        let loss = per.iter().map(|(_, l)| l).sum::<f32>() / per.len().max(1) as f32;
        let mut mean = dynamics::meta::mean_of(&per.into_iter().map(|(g, _)| g).collect::<Vec<_>>());
        let gp = mean.split_off(self.params.len());
        (mean, gp, loss)
    }

    /// Adds `rule.prior_weight` × the gradient of θ's one-step loss on every window's past rows.
    pub(super) fn add_prior_gradient(&self, g: &mut [Tensor<f32>], windows: &[Window<f32>]) {
        if self.rule.prior_weight == 0.0 {
            return;
        }
        let rows = |pick: fn(&Window<f32>) -> &Var<f32>| {
            Var::concat(&windows.iter().map(|w| pick(w).clone()).collect::<Vec<_>>(), Axis::Rows)
        };
        let past = (rows(|w| &w.past.0), rows(|w| &w.past.1));
        let prior = self.loss(&self.params.vars, &past);
        let w = self.rule.prior_weight;
        for (g, p) in g.iter_mut().zip(dynamics::grad(&prior, &self.params.vars, false)) {
            *g = g.zip(p.value(), |g, p| g + w * p);
        }
    }
}
