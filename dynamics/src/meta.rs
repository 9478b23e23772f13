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
    let mut phi = theta.to_vec();
    for _ in 0..steps {
        let g = grad(&loss(&phi), &phi, order == Order::Second);
        phi = phi
            .iter()
            .zip(&g)
            .map(|(p, g)| p.sub(&g.mul_scalar(alpha)))
            .collect();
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
