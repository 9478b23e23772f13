//! What the imitate tests share.

use dynamics::{Tensor, Var};
use imitate::policy::{Demo, Network, VisionConfig};
use rand::rngs::StdRng;
use rand::Rng;

/// A tiny vision stack: 7 × 6 images, two 3 × 3 convolutions of 2 filters, stride 2.
pub const TINY_VISION: VisionConfig = VisionConfig {
    width: 7,
    height: 6,
    filters: 2,
    layers: 2,
    kernel: 3,
    stride: 2,
    last_stride: None,
    renderings: 1,
    recolor: false,
    distractors: false,
    pretrain: 0,
    freeze: false,
};

/// `rows` random observations and actions (and, for a vision network, images) of the sizes
/// `net` reads.
pub fn random_demo(net: &Network, rows: usize, rng: &mut StdRng) -> Demo<f64> {
    let obs = Tensor::from_fn((rows, net.obs_dim()), |_, _| rng.random_range(-1.0..1.0));
    let act = Tensor::from_fn((rows, envs::reach::ACT_DIM), |_, _| rng.random_range(-1.0..1.0));
    let images = net.vision().map(|v| {
        Var::constant(Tensor::from_fn((rows, v.width * v.height * 3), |_, _| {
            rng.random_range(0.0..1.0)
        }))
    });
    Demo {
        obs: Var::constant(obs),
        actions: Var::constant(act),
        images,
    }
}
