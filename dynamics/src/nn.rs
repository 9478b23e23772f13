//! Functional models over explicit, named parameter lists.
//!
//! A model is a description (layer sizes) plus `forward(params, x)`; the parameters live
//! outside it, so MAML's adapted parameters `φ = θ − α∇L(θ)` are just another list passed to the
//! same forward, still on the graph. Row vectors: `y = x·W + b` with `W` of shape `in × out`.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::tensor::{Axis, Shape, Tensor};
use crate::var::Var;
use crate::Float;

/// Named parameters in a fixed order.
#[derive(Clone, Debug)]
pub struct Params<T: Float> {
    pub names: Vec<String>,
    pub vars: Vec<Var<T>>,
}

impl<T: Float> Params<T> {
    /// Parameters (leaves that take gradients) from named tensors.
    pub fn new(named: Vec<(String, Tensor<T>)>) -> Self {
        let (names, values): (Vec<_>, Vec<_>) = named.into_iter().unzip();
        Self {
            names,
            vars: values.into_iter().map(Var::param).collect(),
        }
    }

    pub fn len(&self) -> usize {
        self.vars.len()
    }

    pub fn is_empty(&self) -> bool {
        self.vars.is_empty()
    }

    /// Total number of scalars.
    pub fn num_scalars(&self) -> usize {
        self.vars.iter().map(|v| v.value().len()).sum()
    }

    pub fn values(&self) -> Vec<Tensor<T>> {
        self.vars.iter().map(|v| v.value().clone()).collect()
    }

    /// The same names with new values (fresh leaves).
    pub fn with_values(&self, values: Vec<Tensor<T>>) -> Self {
        assert_eq!(values.len(), self.len(), "Params::with_values: wrong count");
        Self {
            names: self.names.clone(),
            vars: values.into_iter().map(Var::param).collect(),
        }
    }

    pub fn get(&self, name: &str) -> Option<&Var<T>> {
        self.names.iter().position(|n| n == name).map(|i| &self.vars[i])
    }
}

/// Glorot (Xavier) uniform initialization for an `inputs × outputs` weight.
pub fn glorot_uniform<T: Float>(rng: &mut impl Rng, (inputs, outputs): Shape) -> Tensor<T> {
    let limit = (6.0 / (inputs + outputs) as f64).sqrt();
    Tensor::from_fn((inputs, outputs), |_, _| T::c(rng.random_range(-limit..limit)))
}

/// An affine layer `x·W + b`: parameters `[W (in × out), b (1 × out)]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Linear {
    pub inputs: usize,
    pub outputs: usize,
}

impl Linear {
    pub fn shapes(&self) -> [Shape; 2] {
        [(self.inputs, self.outputs), (1, self.outputs)]
    }

    pub fn init<T: Float>(&self, rng: &mut impl Rng) -> [Tensor<T>; 2] {
        [
            glorot_uniform(rng, (self.inputs, self.outputs)),
            Tensor::zeros((1, self.outputs)),
        ]
    }

    pub fn forward<T: Float>(w: &Var<T>, b: &Var<T>, x: &Var<T>) -> Var<T> {
        x.matmul(w).add(b)
    }
}

/// A multi-layer perceptron: ReLU hidden layers, a linear output, Glorot-uniform weights, zero
/// biases, and optionally a learned bias-transformation vector concatenated to the input
/// (zeros at init; adapting it shifts the first layer's effective bias on its own).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Mlp {
    pub inputs: usize,
    pub hidden: Vec<usize>,
    pub outputs: usize,
    #[serde(default)]
    pub bias_transform: usize,
}

impl Mlp {
    /// The default dynamics model: 3 × 512 ReLU.
    pub fn new(inputs: usize, hidden: &[usize], outputs: usize) -> Self {
        Self {
            inputs,
            hidden: hidden.to_vec(),
            outputs,
            bias_transform: 0,
        }
    }

    pub fn with_bias_transform(mut self, dim: usize) -> Self {
        self.bias_transform = dim;
        self
    }

    pub fn layers(&self) -> Vec<Linear> {
        let mut sizes = vec![self.inputs + self.bias_transform];
        sizes.extend(&self.hidden);
        sizes.push(self.outputs);
        sizes
            .windows(2)
            .map(|w| Linear {
                inputs: w[0],
                outputs: w[1],
            })
            .collect()
    }

    /// Parameter names and shapes, in the order `forward` takes them.
    pub fn param_shapes(&self) -> Vec<(String, Shape)> {
        let mut out = Vec::new();
        for (i, layer) in self.layers().iter().enumerate() {
            let [w, b] = layer.shapes();
            out.push((format!("layers.{i}.weight"), w));
            out.push((format!("layers.{i}.bias"), b));
        }
        if self.bias_transform > 0 {
            out.push(("bias_transform".into(), (1, self.bias_transform)));
        }
        out
    }

    pub fn init<T: Float>(&self, rng: &mut impl Rng) -> Params<T> {
        let mut named = Vec::new();
        for (i, layer) in self.layers().iter().enumerate() {
            let [w, b] = layer.init(rng);
            named.push((format!("layers.{i}.weight"), w));
            named.push((format!("layers.{i}.bias"), b));
        }
        if self.bias_transform > 0 {
            named.push(("bias_transform".into(), Tensor::zeros((1, self.bias_transform))));
        }
        Params::new(named)
    }

    /// Multiply-adds per input row (for FLOP counts: 2 FLOPs each).
    pub fn macs_per_row(&self) -> usize {
        self.layers().iter().map(|l| l.inputs * l.outputs).sum()
    }

    /// `x` is `rows × inputs`; the result is `rows × outputs`.
    pub fn forward<T: Float>(&self, params: &[Var<T>], x: &Var<T>) -> Var<T> {
        let n_layers = self.hidden.len() + 1;
        assert_eq!(
            params.len(),
            2 * n_layers + usize::from(self.bias_transform > 0),
            "Mlp::forward: wrong number of parameters"
        );
        let mut h = if self.bias_transform > 0 {
            let bt = params[2 * n_layers].broadcast_to((x.shape().0, self.bias_transform));
            Var::concat(&[x.clone(), bt], Axis::Cols)
        } else {
            x.clone()
        };
        for i in 0..n_layers {
            h = Linear::forward(&params[2 * i], &params[2 * i + 1], &h);
            if i + 1 < n_layers {
                h = h.relu();
            }
        }
        h
    }
}

/// A multi-layer LSTM (tanh) with a linear output head. Per layer: `W (in + hidden × 4·hidden)`
/// and `b (1 × 4·hidden)`, gates in the order input, forget, cell, output; forget biases start
/// at 1 so that early training keeps its memory.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Lstm {
    pub inputs: usize,
    pub hidden: usize,
    pub layers: usize,
    pub outputs: usize,
}

/// Hidden and cell states, one `rows × hidden` pair per layer.
#[derive(Clone, Debug)]
pub struct LstmState<T: Float> {
    pub h: Vec<Var<T>>,
    pub c: Vec<Var<T>>,
}

impl Lstm {
    /// The default recurrent model: 2 × 256.
    pub fn new(inputs: usize, hidden: usize, layers: usize, outputs: usize) -> Self {
        Self {
            inputs,
            hidden,
            layers,
            outputs,
        }
    }

    pub fn param_shapes(&self) -> Vec<(String, Shape)> {
        let mut out = Vec::new();
        for l in 0..self.layers {
            let input = if l == 0 { self.inputs } else { self.hidden };
            out.push((format!("lstm.{l}.weight"), (input + self.hidden, 4 * self.hidden)));
            out.push((format!("lstm.{l}.bias"), (1, 4 * self.hidden)));
        }
        out.push(("head.weight".into(), (self.hidden, self.outputs)));
        out.push(("head.bias".into(), (1, self.outputs)));
        out
    }

    pub fn init<T: Float>(&self, rng: &mut impl Rng) -> Params<T> {
        let h = self.hidden;
        let named = self
            .param_shapes()
            .into_iter()
            .map(|(name, shape)| {
                let value = if name.ends_with("weight") {
                    glorot_uniform(rng, shape)
                } else if name.starts_with("lstm") {
                    Tensor::from_fn(shape, |_, c| if (h..2 * h).contains(&c) { T::one() } else { T::zero() })
                } else {
                    Tensor::zeros(shape)
                };
                (name, value)
            })
            .collect();
        Params::new(named)
    }

    /// All-zero states for `rows` sequences.
    pub fn zero_state<T: Float>(&self, rows: usize) -> LstmState<T> {
        let zeros = || {
            (0..self.layers)
                .map(|_| Var::constant(Tensor::zeros((rows, self.hidden))))
                .collect()
        };
        LstmState { h: zeros(), c: zeros() }
    }

    /// One time step: `x` is `rows × inputs`; returns the head's output and the new state.
    pub fn step<T: Float>(&self, params: &[Var<T>], x: &Var<T>, state: &LstmState<T>) -> (Var<T>, LstmState<T>) {
        assert_eq!(
            params.len(),
            2 * self.layers + 2,
            "Lstm::step: wrong number of parameters"
        );
        let hd = self.hidden;
        let mut input = x.clone();
        let mut next = LstmState {
            h: Vec::with_capacity(self.layers),
            c: Vec::with_capacity(self.layers),
        };
        for l in 0..self.layers {
            let xh = Var::concat(&[input, state.h[l].clone()], Axis::Cols);
            let z = Linear::forward(&params[2 * l], &params[2 * l + 1], &xh);
            let gates = z.split(Axis::Cols, &[hd, hd, hd, hd]);
            let (i, f, g, o) = (
                gates[0].sigmoid(),
                gates[1].sigmoid(),
                gates[2].tanh(),
                gates[3].sigmoid(),
            );
            let c = f.mul(&state.c[l]).add(&i.mul(&g));
            let h = o.mul(&c.tanh());
            input = h.clone();
            next.h.push(h);
            next.c.push(c);
        }
        let n = 2 * self.layers;
        (Linear::forward(&params[n], &params[n + 1], &input), next)
    }
}
