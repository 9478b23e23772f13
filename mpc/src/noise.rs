//! Gaussian noise along the horizon: white, or colored with a power-law spectrum 1/f^β (iCEM),
//! whose low frequencies make smoother action sequences. Unit variance at every step.

use rand::Rng;
use rand_distr::StandardNormal;

/// Draws sequences of length `horizon` with spectrum 1/f^β, from a precomputed real Fourier basis.
pub struct ColoredNoise {
    horizon: usize,
    /// Per frequency k: (amplitude, whether the sine term exists).
    scales: Vec<(f32, bool)>,
    cos: Vec<f32>,
    sin: Vec<f32>,
    coeffs: Vec<(f32, f32)>,
}

impl ColoredNoise {
    pub fn new(horizon: usize, beta: f32) -> Self {
        let h = horizon.max(1);
        let kmax = h / 2;
        let f = |k: usize| (k.max(1) as f32) / h as f32;
        let mut scales: Vec<(f32, bool)> = (0..=kmax)
            .map(|k| (f(k).powf(-beta / 2.0), k != 0 && !(h.is_multiple_of(2) && k == kmax)))
            .collect();
        let total: f32 = scales.iter().map(|(s, _)| s * s).sum();
        scales.iter_mut().for_each(|(s, _)| *s /= total.sqrt());
        let angle = |k: usize, t: usize| 2.0 * std::f32::consts::PI * (k * t) as f32 / h as f32;
        let cos = (0..=kmax)
            .flat_map(|k| (0..h).map(move |t| angle(k, t).cos()))
            .collect();
        let sin = (0..=kmax)
            .flat_map(|k| (0..h).map(move |t| angle(k, t).sin()))
            .collect();
        Self {
            horizon: h,
            scales,
            cos,
            sin,
            coeffs: vec![(0.0, 0.0); kmax + 1],
        }
    }

    /// Fills `out` (horizon entries, stride `stride`) with one sequence. With β = 0 the samples are
    /// white; every entry has unit variance.
    pub fn sample(&mut self, rng: &mut impl Rng, out: &mut [f32], stride: usize) {
        for (c, &(s, has_sin)) in self.coeffs.iter_mut().zip(&self.scales) {
            let a: f32 = rng.sample(StandardNormal);
            let b: f32 = if has_sin { rng.sample(StandardNormal) } else { 0.0 };
            *c = (s * a, s * b);
        }
        let h = self.horizon;
        for t in 0..h {
            let mut x = 0.0;
            for (k, &(a, b)) in self.coeffs.iter().enumerate() {
                x += a * self.cos[k * h + t] + b * self.sin[k * h + t];
            }
            out[t * stride] = x;
        }
    }
}
