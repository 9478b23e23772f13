//! Per-dimension standardization of inputs and targets.

use serde::{Deserialize, Serialize};

use crate::tensor::Tensor;
use crate::Float;

/// Mean and standard deviation per dimension. A dimension that never varies gets std 1 rather
/// than a division by (almost) zero.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
}

impl Normalizer {
    /// Below this a std is treated as zero.
    pub const EPS: f64 = 1e-8;

    /// The identity on `dim` dimensions.
    pub fn identity(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            std: vec![1.0; dim],
        }
    }

    /// Statistics over the rows of `data` (`rows × dim`), accumulated in f64.
    pub fn fit<T: Float>(data: &Tensor<T>) -> Self {
        let (rows, dim) = data.shape();
        let mut mean = vec![0.0; dim];
        let mut sq = vec![0.0; dim];
        for row in data.data().chunks_exact(dim.max(1)) {
            mean.iter_mut().zip(row).for_each(|(m, x)| *m += x.f64());
        }
        let n = rows.max(1) as f64;
        mean.iter_mut().for_each(|m| *m /= n);
        for row in data.data().chunks_exact(dim.max(1)) {
            for ((s, m), x) in sq.iter_mut().zip(&mean).zip(row) {
                *s += (x.f64() - m).powi(2);
            }
        }
        let std = sq
            .iter()
            .map(|s| (s / n).sqrt())
            .map(|s| if s < Self::EPS { 1.0 } else { s })
            .collect();
        Self { mean, std }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// `(x − mean) / std`, row by row.
    pub fn normalize<T: Float>(&self, x: &Tensor<T>) -> Tensor<T> {
        self.check(x);
        Tensor::from_fn(x.shape(), |r, c| T::c((x.get(r, c).f64() - self.mean[c]) / self.std[c]))
    }

    /// `x · std + mean`, row by row.
    pub fn denormalize<T: Float>(&self, x: &Tensor<T>) -> Tensor<T> {
        self.check(x);
        Tensor::from_fn(x.shape(), |r, c| T::c(x.get(r, c).f64() * self.std[c] + self.mean[c]))
    }

    fn check<T: Float>(&self, x: &Tensor<T>) {
        assert_eq!(
            x.cols(),
            self.dim(),
            "normalizer of {} dimensions applied to {} columns",
            self.dim(),
            x.cols()
        );
    }
}
