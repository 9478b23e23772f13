//! First-order optimizers on parameter lists, and gradient clipping.

use crate::nn::Params;
use crate::tensor::Tensor;
use crate::Float;

/// Adam with bias correction (Kingma & Ba, 2015).
#[derive(Clone, Debug)]
pub struct Adam<T: Float> {
    pub lr: T,
    pub beta1: T,
    pub beta2: T,
    pub eps: T,
    /// Steps taken so far.
    pub t: u64,
    /// First and second moment estimates, one per parameter (empty until the first step).
    pub m: Vec<Vec<T>>,
    pub v: Vec<Vec<T>>,
}

impl<T: Float> Adam<T> {
    pub fn new(lr: T) -> Self {
        Self {
            lr,
            beta1: T::c(0.9),
            beta2: T::c(0.999),
            eps: T::c(1e-8),
            t: 0,
            m: Vec::new(),
            v: Vec::new(),
        }
    }

    /// Updates `params` in place (fresh leaves) from `grads`, one tensor per parameter.
    pub fn step(&mut self, params: &mut Params<T>, grads: &[Tensor<T>]) {
        assert_eq!(
            grads.len(),
            params.len(),
            "Adam::step: {} gradients for {} parameters",
            grads.len(),
            params.len()
        );
        if self.m.is_empty() {
            self.m = grads.iter().map(|g| vec![T::zero(); g.len()]).collect();
            self.v = self.m.clone();
        }
        self.t += 1;
        let t = self.t as i32;
        let c1 = T::one() - self.beta1.powi(t);
        let c2 = T::one() - self.beta2.powi(t);
        let step = self.lr * c2.sqrt() / c1;
        let eps_hat = self.eps * c2.sqrt();
        let values = params
            .vars
            .iter()
            .zip(grads)
            .zip(self.m.iter_mut().zip(self.v.iter_mut()))
            .map(|((p, g), (m, v))| {
                assert_eq!(
                    p.shape(),
                    g.shape(),
                    "Adam::step: gradient shape differs from its parameter"
                );
                let mut w = p.value().to_vec();
                for i in 0..w.len() {
                    let gi = g.data()[i];
                    m[i] = self.beta1 * m[i] + (T::one() - self.beta1) * gi;
                    v[i] = self.beta2 * v[i] + (T::one() - self.beta2) * gi * gi;
                    w[i] = w[i] - step * m[i] / (v[i].sqrt() + eps_hat);
                }
                Tensor::from_vec(w, p.shape())
            })
            .collect();
        *params = params.with_values(values);
    }
}

/// Plain gradient descent: `θ ← θ − lr·g`.
#[derive(Clone, Copy, Debug)]
pub struct Sgd<T: Float> {
    pub lr: T,
}

impl<T: Float> Sgd<T> {
    pub fn step(&self, params: &mut Params<T>, grads: &[Tensor<T>]) {
        let values = params
            .vars
            .iter()
            .zip(grads)
            .map(|(p, g)| p.value().zip(g, |w, g| w - self.lr * g))
            .collect();
        *params = params.with_values(values);
    }
}

/// The step size at `step` of `steps` when it falls along a half cosine from `lr` at the first
/// step to `floor × lr` at the last (annealing: large early steps, small ones to settle).
pub fn cosine_lr(lr: f64, floor: f64, step: usize, steps: usize) -> f64 {
    let cosine = 0.5 * (1.0 + (std::f64::consts::PI * step as f64 / steps.max(1) as f64).cos());
    lr * (floor + (1.0 - floor) * cosine)
}

/// Clamps every gradient element into `[-limit, limit]`.
pub fn clip_by_value<T: Float>(grads: &mut [Tensor<T>], limit: T) {
    for g in grads.iter_mut() {
        *g = g.map(|x| x.max(-limit).min(limit));
    }
}

/// Rescales the gradients so that their joint L2 norm is at most `max_norm`; returns the norm
/// before clipping (non-finite if any gradient is, in which case nothing is rescaled).
pub fn clip_by_global_norm<T: Float>(grads: &mut [Tensor<T>], max_norm: T) -> T {
    let norm = grads
        .iter()
        .flat_map(|g| g.data())
        .fold(T::zero(), |s, &x| s + x * x)
        .sqrt();
    if norm.is_finite() && norm > max_norm {
        let scale = max_norm / norm;
        for g in grads.iter_mut() {
            *g = g.map(|x| x * scale);
        }
    }
    norm
}

#[cfg(test)]
mod tests {
    use super::cosine_lr;

    #[test]
    fn the_cosine_schedule_falls_from_lr_to_its_floor() {
        let lr = |step| cosine_lr(2e-3, 0.05, step, 100);
        assert_eq!(lr(0), 2e-3);
        assert!((lr(100) - 1e-4).abs() < 1e-12, "{}", lr(100));
        assert!((lr(50) - 2e-3 * 0.525).abs() < 1e-12, "{}", lr(50));
        assert!((1..=100).all(|s| lr(s) < lr(s - 1)), "falls at every step");
    }
}
