//! The embedding network the learned methods share: the few-shot papers' four convolutional
//! blocks, each 3 × 3 with `channels` filters, with a stride of 2 standing in for max-pooling and
//! layer norm (over each image's feature map) for batch norm, then ReLU; 28 × 28 → 14 → 7 → 4 → 2.

use dynamics::{nn::glorot_uniform, Conv2d, Params, Tensor, Var};
use rand::Rng;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConvNet {
    /// Input images are `size` × `size`, one channel.
    pub size: usize,
    pub channels: usize,
    pub blocks: usize,
}

impl ConvNet {
    fn geometry(&self) -> Vec<Conv2d> {
        let mut side = self.size;
        (0..self.blocks)
            .map(|b| {
                let conv = Conv2d {
                    height: side,
                    width: side,
                    channels: if b == 0 { 1 } else { self.channels },
                    kernel: (3, 3),
                    stride: 2,
                    padding: 1,
                };
                side = conv.out_hw().0;
                conv
            })
            .collect()
    }

    /// The length of an image's embedding.
    pub fn features(&self) -> usize {
        let last = *self.geometry().last().expect("at least one block");
        let (h, w) = last.out_hw();
        h * w * self.channels
    }

    /// Named initial parameters (`conv{b}.w`, `conv{b}.b`), Glorot-uniform weights, zero biases.
    pub fn init(&self, rng: &mut impl Rng) -> Vec<(String, Tensor<f64>)> {
        self.geometry()
            .iter()
            .enumerate()
            .flat_map(|(b, conv)| {
                let w = glorot_uniform(rng, (conv.patch(), self.channels));
                [
                    (format!("conv{b}.w"), w),
                    (format!("conv{b}.b"), Tensor::zeros((1, self.channels))),
                ]
            })
            .collect()
    }

    /// The embeddings (rows) of `images` (rows of `size`² ink); `params` starts with this
    /// network's 2 · blocks tensors.
    pub fn forward(&self, params: &[Var<f64>], images: &Var<f64>) -> Var<f64> {
        self.geometry().iter().enumerate().fold(images.clone(), |x, (b, conv)| {
            conv.forward(&x, &params[2 * b], &params[2 * b + 1])
                .layer_norm(1e-5)
                .relu()
        })
    }

    /// How many of a parameter list's tensors are this network's.
    pub fn param_count(&self) -> usize {
        2 * self.blocks
    }
}

/// A network and a linear layer after it (`head.w`, `head.b`): MAML's classifier, LRRE's query
/// projection.
pub fn with_head(net: &ConvNet, outputs: usize, bias: bool, rng: &mut impl Rng) -> Params<f64> {
    let mut named = net.init(rng);
    named.push(("head.w".into(), glorot_uniform(rng, (net.features(), outputs))));
    if bias {
        named.push(("head.b".into(), Tensor::zeros((1, outputs))));
    }
    Params::new(named)
}

/// The network's embedding times the head (plus its bias if it has one).
pub fn head_forward(net: &ConvNet, params: &[Var<f64>], images: &Var<f64>) -> Var<f64> {
    let k = net.param_count();
    let out = net.forward(params, images).matmul(&params[k]);
    match params.get(k + 1) {
        Some(b) => out.add(b),
        None => out,
    }
}
