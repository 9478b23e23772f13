//! A Gaussian MLP policy: the mean is a tanh MLP of the observation, the standard deviation a
//! learned vector (state-independent, as in rllab and the thesis' TRPO).

use dynamics::nn::glorot_uniform;
use dynamics::{Linear, Tensor, Var};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

#[derive(Clone, Debug, PartialEq)]
pub struct GaussianMlp {
    pub obs: usize,
    pub act: usize,
    pub hidden: Vec<usize>,
}

const LN_2PI: f64 = 1.837_877_066_409_345_5;

impl GaussianMlp {
    pub fn new(obs: usize, hidden: &[usize], act: usize) -> Self {
        Self {
            obs,
            act,
            hidden: hidden.to_vec(),
        }
    }

    fn layers(&self) -> Vec<(usize, usize)> {
        let sizes: Vec<usize> = std::iter::once(self.obs)
            .chain(self.hidden.iter().copied())
            .chain(std::iter::once(self.act))
            .collect();
        sizes.windows(2).map(|w| (w[0], w[1])).collect()
    }

    /// Weights and biases per layer (the last layer's weights scaled by 0.01, so the first
    /// actions are the noise's), then the log standard deviations at `log_std`.
    pub fn init(&self, rng: &mut impl Rng, log_std: f64) -> Vec<Var<f64>> {
        let layers = self.layers();
        let mut params = vec![];
        for (i, &(inputs, outputs)) in layers.iter().enumerate() {
            let mut w: Tensor<f64> = glorot_uniform(rng, (inputs, outputs));
            if i + 1 == layers.len() {
                w = w.map(|x| 0.01 * x);
            }
            params.push(Var::param(w));
            params.push(Var::param(Tensor::zeros((1, outputs))));
        }
        params.push(Var::param(Tensor::from_vec(vec![log_std; self.act], (1, self.act))));
        params
    }

    /// The mean (rows × act) and the log standard deviations (1 × act) for observations `obs`.
    pub fn forward(&self, params: &[Var<f64>], obs: &Var<f64>) -> (Var<f64>, Var<f64>) {
        let n = self.layers().len();
        assert_eq!(
            params.len(),
            2 * n + 1,
            "GaussianMlp::forward: wrong number of parameters"
        );
        let mut h = obs.clone();
        for i in 0..n {
            h = Linear::forward(&params[2 * i], &params[2 * i + 1], &h);
            if i + 1 < n {
                h = h.tanh();
            }
        }
        (h, params[2 * n].clone())
    }

    /// log π(a | s) per row (rows × 1).
    pub fn log_prob(&self, params: &[Var<f64>], obs: &Var<f64>, actions: &Var<f64>) -> Var<f64> {
        let (mean, log_std) = self.forward(params, obs);
        let z = actions.sub(&mean).div(&log_std.exp());
        let d = self.act as f64;
        z.square()
            .mul_scalar(-0.5)
            .sub(&log_std)
            .sum_to((obs.shape().0, 1))
            .add_scalar(-0.5 * d * LN_2PI)
    }

    /// The mean over rows of KL(old ‖ new) between diagonal Gaussians, `old` given as constants.
    pub fn kl(&self, params: &[Var<f64>], obs: &Var<f64>, old_mean: &Var<f64>, old_log_std: &Var<f64>) -> Var<f64> {
        let (mean, log_std) = self.forward(params, obs);
        let var = log_std.mul_scalar(2.0).exp();
        let old_var = old_log_std.mul_scalar(2.0).exp();
        let rows = obs.shape().0;
        let per_dim = log_std
            .sub(old_log_std)
            .add(&old_var.add(&old_mean.sub(&mean).square()).div(&var.mul_scalar(2.0)))
            .add_scalar(-0.5);
        per_dim.sum_to((rows, 1)).mean()
    }

    /// An action for `obs` (one row): the mean plus the noise.
    pub fn act(&self, params: &[Var<f64>], obs: &[f64], rng: &mut impl Rng) -> Vec<f64> {
        let _quiet = dynamics::no_grad();
        let (mean, log_std) = self.forward(params, &Var::constant(Tensor::from_vec(obs.to_vec(), (1, self.obs))));
        mean.value()
            .data()
            .iter()
            .zip(log_std.value().data())
            .map(|(m, s)| {
                let e: f64 = StandardNormal.sample(rng);
                m + s.exp() * e
            })
            .collect()
    }
}
