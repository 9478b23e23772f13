//! Matching networks' attention (Vinyals et al. 2016): a query's class distribution is
//! ŷ = Σᵢ a(x̂, xᵢ) yᵢ over a labelled support set, with a the softmax over the support of the
//! cosine between the query's embedding f(x̂) and each support embedding g(xᵢ). The embeddings
//! are the caller's networks; trained episodically with [`loss`].

use dynamics::{Gather, Tensor, Var};

/// The class probabilities (queries × classes) of `queries` (rows: f(x̂)) given the
/// `support` embeddings (rows: g(xᵢ)) and their labels.
pub fn attend(queries: &Var<f64>, support: &Var<f64>, labels: &[usize], classes: usize) -> Var<f64> {
    assert_eq!(labels.len(), support.shape().0, "matching: one label per support row");
    let cosines = queries
        .l2_normalize_rows(1e-12)
        .matmul_t(&support.l2_normalize_rows(1e-12), false, true);
    let one_hot = Tensor::from_fn((labels.len(), classes), |i, c| f64::from(u8::from(labels[i] == c)));
    cosines.softmax_rows().matmul(&Var::constant(one_hot))
}

/// The mean over queries of −log ŷ[label].
pub fn loss(probabilities: &Var<f64>, labels: &[usize]) -> Var<f64> {
    let (rows, classes) = probabilities.shape();
    let picked = labels
        .iter()
        .enumerate()
        .map(|(i, &l)| (i * classes + l) as u32)
        .collect();
    probabilities
        .gather(&Gather::new(picked, (rows, classes), (rows, 1)))
        .log()
        .mean()
        .neg()
}
