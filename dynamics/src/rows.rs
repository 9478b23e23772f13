//! Row-wise composites that classifiers and memories need (issue 51): softmax and log-softmax
//! over each row, cross-entropy against integer labels, L2-normalised rows, and the top k of each
//! row of a plain tensor. Built from the tape's ops, so their gradients and Hessian-vector
//! products are exact to any order like the rest.

use crate::ops::Gather;
use crate::tensor::{Axis, Tensor};
use crate::var::Var;
use crate::Float;

impl<T: Float> Var<T> {
    /// Each row's maximum as a constant column: subtracting it leaves a softmax unchanged and
    /// keeps `exp` from overflowing.
    fn row_max(&self) -> Var<T> {
        let (rows, cols) = self.shape();
        let max = self
            .value()
            .data()
            .chunks(cols)
            .map(|r| r.iter().copied().fold(T::neg_infinity(), T::max))
            .collect();
        Var::constant(Tensor::from_vec(max, (rows, 1)))
    }

    /// The softmax of each row.
    pub fn softmax_rows(&self) -> Var<T> {
        let e = self.sub(&self.row_max()).exp();
        e.div(&e.sum_axis(Axis::Cols))
    }

    /// The log-softmax of each row, x − max − log Σ exp(x − max).
    pub fn log_softmax_rows(&self) -> Var<T> {
        let shifted = self.sub(&self.row_max());
        shifted.sub(&shifted.exp().sum_axis(Axis::Cols).log())
    }

    /// The mean over rows of −log softmax(row)[label]: rows are logits, one label per row.
    pub fn cross_entropy(&self, labels: &[usize]) -> Var<T> {
        let (rows, cols) = self.shape();
        assert_eq!(labels.len(), rows, "cross_entropy: one label per row");
        assert!(
            labels.iter().all(|&l| l < cols),
            "cross_entropy: a label outside the classes"
        );
        let picked = labels.iter().enumerate().map(|(i, &l)| (i * cols + l) as u32).collect();
        self.log_softmax_rows()
            .gather(&Gather::new(picked, (rows, cols), (rows, 1)))
            .mean()
            .neg()
    }

    /// Each row divided by its L2 norm (√(Σ x² + eps), so a zero row stays finite).
    pub fn l2_normalize_rows(&self, eps: T) -> Var<T> {
        self.div(&self.square().sum_axis(Axis::Cols).add_scalar(eps).sqrt())
    }
}

/// The columns of each row's `k` largest values, largest first (ties: the lower column first).
pub fn top_k_rows<T: Float>(t: &Tensor<T>, k: usize) -> Vec<Vec<usize>> {
    let cols = t.cols();
    t.data()
        .chunks(cols)
        .map(|row| {
            let mut order: Vec<usize> = (0..cols).collect();
            order.sort_by(|&a, &b| {
                row[b]
                    .partial_cmp(&row[a])
                    .unwrap_or(std::cmp::Ordering::Equal)
                    .then(a.cmp(&b))
            });
            order.truncate(k.min(cols));
            order
        })
        .collect()
}
