//! Meta-learning steps shared by GBAC, MAML and meta-imitation: inner-loop adaptation on the
//! graph (second or first order) and the Reptile update.

use crate::nn::Params;
use crate::tensor::Tensor;
use crate::var::{grad, Var};
use crate::Float;

/// How the inner gradient enters the meta-gradient.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Order {
    /// Exact MAML: differentiate through the inner gradient (Hessian-vector products).
    Second,
    /// FOMAML: treat the inner gradient as a constant.
    First,
}

/// `steps` gradient steps `φ ← φ − α·∇loss(φ)` from `theta`. With `Order::Second` the result
/// stays differentiable in `theta` through the gradients themselves.
pub fn adapt<T: Float>(
    theta: &[Var<T>],
    steps: usize,
    alpha: T,
    order: Order,
    loss: impl Fn(&[Var<T>]) -> Var<T>,
) -> Vec<Var<T>> {
    adapt_from(theta, 0, steps, alpha, order, loss)
}

/// [`adapt`] changing only `theta[first..]`; the others stay θ's (CAVIA-style context
/// adaptation when the tail is a context vector).
pub fn adapt_from<T: Float>(
    theta: &[Var<T>],
    first: usize,
    steps: usize,
    alpha: T,
    order: Order,
    loss: impl Fn(&[Var<T>]) -> Var<T>,
) -> Vec<Var<T>> {
    let mut phi = theta.to_vec();
    for _ in 0..steps {
        let g = grad(&loss(&phi), &phi[first..], order == Order::Second);
        for (p, g) in phi[first..].iter_mut().zip(&g) {
            *p = p.sub_scaled(g, alpha);
        }
    }
    phi
}

/// The Reptile update `θ + ε(φ̃ − θ)`, with `adapted` = φ̃ the parameters after inner SGD.
pub fn reptile<T: Float>(theta: &Params<T>, adapted: &[Tensor<T>], epsilon: T) -> Params<T> {
    let values = theta
        .vars
        .iter()
        .zip(adapted)
        .map(|(t, a)| t.value().zip(a, |t, a| t + epsilon * (a - t)))
        .collect();
    theta.with_values(values)
}

/// One task's data for a meta-gradient: `past` adapts, `future` is the loss (thesis eq. 15–16).
pub struct Window<T: Float> {
    pub past: (Var<T>, Var<T>),
    pub future: (Var<T>, Var<T>),
}

/// The mean over tasks of `∇θ loss(adapt(θ, past), future)`, with `steps` inner steps of size
/// `alpha`, and the mean post-update loss. Tasks run in parallel (rayon), each on its own graph
/// with single-threaded GEMMs; the sum is taken in task order, so results are deterministic.
pub fn meta_gradient<T: Float>(
    theta: &Params<T>,
    windows: &[Window<T>],
    steps: usize,
    alpha: T,
    order: Order,
    loss: impl Fn(&[Var<T>], &(Var<T>, Var<T>)) -> Var<T> + Sync,
) -> (Vec<Tensor<T>>, T) {
    meta_gradient_from(theta, 0, windows, steps, alpha, order, &loss, &loss)
}

/// [`meta_gradient`] with inner steps that change only `theta[first..]` ([`adapt_from`]), and
/// with its own loss on `future` (`outer`, e.g. a multi-step loss) beside the inner steps'
/// `inner` on `past`; the meta-gradient is still with respect to all of θ.
#[allow(clippy::too_many_arguments)]
pub fn meta_gradient_from<T: Float>(
    theta: &Params<T>,
    first: usize,
    windows: &[Window<T>],
    steps: usize,
    alpha: T,
    order: Order,
    inner: impl Fn(&[Var<T>], &(Var<T>, Var<T>)) -> Var<T> + Sync,
    outer: impl Fn(&[Var<T>], &(Var<T>, Var<T>)) -> Var<T> + Sync,
) -> (Vec<Tensor<T>>, T) {
    use rayon::prelude::*;
    let per_task: Vec<(Vec<Tensor<T>>, T)> = windows
        .par_iter()
        .map(|w| {
            let phi = adapt_from(&theta.vars, first, steps, alpha, order, |p| inner(p, &w.past));
            let l = outer(&phi, &w.future);
            let g = grad(&l, &theta.vars, false)
                .into_iter()
                .map(|g| g.value().clone())
                .collect();
            (g, l.item())
        })
        .collect();
    let mean_loss = per_task.iter().map(|(_, l)| *l).sum::<T>() / T::c(windows.len().max(1) as f64);
    let grads: Vec<Vec<Tensor<T>>> = per_task.into_iter().map(|(g, _)| g).collect();
    (mean_of(&grads), mean_loss)
}

/// The element-wise mean of per-task tensor lists (all of the same shapes), in task order.
pub fn mean_of<T: Float>(per_task: &[Vec<Tensor<T>>]) -> Vec<Tensor<T>> {
    assert!(!per_task.is_empty(), "mean_of: no tasks");
    let scale = T::one() / T::c(per_task.len() as f64);
    (0..per_task[0].len())
        .map(|i| {
            let mut sum = per_task[0][i].to_vec();
            for g in &per_task[1..] {
                sum.iter_mut().zip(g[i].data()).for_each(|(s, &x)| *s = *s + x);
            }
            Tensor::from_vec(sum.into_iter().map(|s| s * scale).collect(), per_task[0][i].shape())
        })
        .collect()
}
