//! A Gaussian MLP policy: the mean is an MLP of the observation (tanh, or ReLU as MAML's
//! policies), the standard deviation a learned vector (state-independent, as in rllab and the
//! thesis' TRPO).

use crate::RlError;
use dynamics::nn::glorot_uniform;
use dynamics::{Checkpoint, Linear, Params, Tensor, Var};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GaussianMlp {
    pub obs: usize,
    pub act: usize,
    pub hidden: Vec<usize>,
    #[serde(default)]
    pub activation: Activation,
}

/// The hidden layers' nonlinearity.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    #[default]
    Tanh,
    Relu,
}

const LN_2PI: f64 = 1.837_877_066_409_345_5;

impl GaussianMlp {
    pub fn new(obs: usize, hidden: &[usize], act: usize) -> Self {
        Self {
            obs,
            act,
            hidden: hidden.to_vec(),
            activation: Activation::Tanh,
        }
    }

    pub fn with_activation(self, activation: Activation) -> Self {
        Self { activation, ..self }
    }

    fn layers(&self) -> Vec<(usize, usize)> {
        let sizes: Vec<usize> = std::iter::once(self.obs)
            .chain(self.hidden.iter().copied())
            .chain(std::iter::once(self.act))
            .collect();
        sizes.windows(2).map(|w| (w[0], w[1])).collect()
    }

    /// Every parameter's shape, in [`GaussianMlp::init`]'s order.
    pub fn shapes(&self) -> Vec<dynamics::Shape> {
        let mut shapes: Vec<dynamics::Shape> = self.layers().iter().flat_map(|&(i, o)| [(i, o), (1, o)]).collect();
        shapes.push((1, self.act));
        shapes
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
                h = match self.activation {
                    Activation::Tanh => h.tanh(),
                    Activation::Relu => h.relu(),
                };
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

    /// The mean action for `obs` (one row): what an evaluated policy does.
    pub fn mean_action(&self, params: &[Var<f64>], obs: &[f64]) -> Vec<f64> {
        let _quiet = dynamics::no_grad();
        let (mean, _) = self.forward(params, &Var::constant(Tensor::from_vec(obs.to_vec(), (1, self.obs))));
        mean.value().data().to_vec()
    }

    /// An action for `obs` (one row): the mean plus the noise.
    pub fn act(&self, params: &[Var<f64>], obs: &[f64], rng: &mut impl Rng) -> Vec<f64> {
        self.act_rows(params, &[obs.to_vec()], rng).pop().expect("one row")
    }

    /// An action for each observation, with one forward pass for all of them.
    pub fn act_rows(&self, params: &[Var<f64>], obs: &[Vec<f64>], rng: &mut impl Rng) -> Vec<Vec<f64>> {
        let _quiet = dynamics::no_grad();
        let flat = obs.iter().flatten().copied().collect();
        let (mean, log_std) = self.forward(params, &Var::constant(Tensor::from_vec(flat, (obs.len(), self.obs))));
        let std: Vec<f64> = log_std.value().data().iter().map(|s| s.exp()).collect();
        mean.value()
            .data()
            .chunks(self.act)
            .map(|row| {
                row.iter()
                    .zip(&std)
                    .map(|(m, s)| {
                        let e: f64 = StandardNormal.sample(rng);
                        m + s * e
                    })
                    .collect()
            })
            .collect()
    }

    /// Saves the policy for `env` (named in the header and checked by [`GaussianMlp::load`])
    /// after `iterations` of training (what a resumed run continues from).
    pub fn save(&self, params: &[Var<f64>], env: &str, iterations: usize, path: &Path) -> Result<(), RlError> {
        let named = params
            .iter()
            .enumerate()
            .map(|(i, p)| (format!("p{i:02}"), p.value().clone()))
            .collect();
        Checkpoint::new(&Params::new(named))
            .with_meta("policy", self)
            .with_meta("env", &env)
            .with_meta("iterations", &iterations)
            .save(path)
            .map_err(|e| checkpoint_error(path, e))
    }

    /// A policy saved for `env`; one for another env, or whose tensors do not fit, is an error
    /// naming the file.
    pub fn load(path: &Path, env: &str) -> Result<Saved, RlError> {
        let error = |message: String| RlError::Checkpoint {
            path: path.display().to_string(),
            message,
        };
        let ck = Checkpoint::<f64>::load(path).map_err(|e| checkpoint_error(path, e))?;
        let saved_for: String = ck.meta("env").map_err(|e| checkpoint_error(path, e))?;
        if saved_for != env {
            return Err(error(format!("is a policy for env '{saved_for}', not '{env}'")));
        }
        let policy: Self = ck.meta("policy").map_err(|e| checkpoint_error(path, e))?;
        let iterations: usize = ck.meta("iterations").map_err(|e| checkpoint_error(path, e))?;
        let params = policy
            .shapes()
            .into_iter()
            .enumerate()
            .map(|(i, shape)| {
                let name = format!("p{i:02}");
                match ck.tensor(&name) {
                    Some(t) if t.shape() == shape => Ok(Var::param(t.clone())),
                    Some(t) => Err(error(format!(
                        "tensor {name} has shape {:?}, the policy needs {shape:?}",
                        t.shape()
                    ))),
                    None => Err(error(format!("tensor {name} is missing"))),
                }
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Saved {
            policy,
            params,
            iterations,
        })
    }
}

/// A policy as [`GaussianMlp::load`] reads it.
pub struct Saved {
    pub policy: GaussianMlp,
    pub params: Vec<Var<f64>>,
    pub iterations: usize,
}

fn checkpoint_error(path: &Path, e: dynamics::CheckpointError) -> RlError {
    RlError::Checkpoint {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}
