//! Pose pretraining of a vision policy's convolutions, as Levine et al. (2016) pretrain their
//! spatial soft-argmax layers: before meta-training, the convolutions and a small head learn
//! where the target of a given colour is in a training frame. The head reads a frame's feature
//! points beside the colour asked for (each of the frame's three targets is one question), so the
//! feature points come to say where each colour is — what a demonstration then points MIL to.
//! The head is dropped afterwards; only the convolutions' parameters change in the policy.

use crate::demos::{Dataset, Recipe};
use crate::domain;
use crate::policy::{Network, VisionConfig};
use crate::vision::{self, Frames};
use dynamics::optim::{cosine_lr, Adam};
use dynamics::{grad, Axis, Checkpoint, CheckpointError, Params, Tensor, Var};
use envs::reach::{OBS_DIM, TARGETS};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use std::path::Path;

/// Frames per pretraining step (two halves, one per core).
pub const BATCH: usize = 64;
/// Hidden units of the head.
const HEAD: usize = 64;
/// Positions are regressed in units of half the arena's side, the feature points' range.
const SCALE: f32 = 0.3;
/// Adam's first step size (1e-3 learned about half as fast per step here), lowered along a
/// cosine to a twentieth of it by the last step.
const LR: f32 = 3e-3;

/// One training frame and what it shows: each target's position and colour.
struct Sample {
    pixels: Vec<f32>,
    targets: [[f32; 2]; TARGETS],
    colors: [[f32; 3]; TARGETS],
}

/// A random frame of a random training rendering, in one of the arena's eight symmetries.
fn sample(data: &Dataset, frames: &Frames, rng: &mut StdRng) -> Sample {
    let i = rng.random_range(0..data.demos.len());
    let r = &frames.demos[i][rng.random_range(0..frames.demos[i].len())];
    let t = rng.random_range(0..r.pixels.len() / frames.frame_len());
    let (turns, mirror) = (rng.random_range(0..4), rng.random_bool(0.5));
    let frame = &r.pixels[t * frames.frame_len()..(t + 1) * frames.frame_len()];
    let pixels = vision::to_unit(&vision::symmetry(frame, frames.width, frames.height, turns, mirror));
    let traj = r.scene(turns, mirror);
    let obs = &traj.obs[t * OBS_DIM..(t + 1) * OBS_DIM];
    Sample {
        pixels,
        targets: std::array::from_fn(|j| {
            [
                obs[envs::reach::TARGETS_AT + 2 * j],
                obs[envs::reach::TARGETS_AT + 2 * j + 1],
            ]
        }),
        colors: r.task.colors.map(domain::color),
    }
}

/// The head's mean squared position error (in units of [`SCALE`]) over every target of `batch`;
/// `p` holds the convolutions' parameters, then the head's (an MLP on the feature points beside
/// the colour asked for).
fn loss(network: &Network, p: &[Var<f32>], batch: &[Sample]) -> Var<f32> {
    let n = batch.len();
    let conv = p.len() - 4;
    let images = Tensor::from_vec(
        batch.iter().flat_map(|s| s.pixels.iter().copied()).collect(),
        (n, batch[0].pixels.len()),
    );
    let features = network.features(&p[..conv], &Var::constant(images));
    // Row j·n + i asks image i for its target j.
    let colors = Tensor::from_fn((TARGETS * n, 3), |r, c| batch[r % n].colors[r / n][c]);
    let targets = Tensor::from_fn((TARGETS * n, 2), |r, c| batch[r % n].targets[r / n][c] / SCALE);
    let asked = Var::concat(&vec![features; TARGETS], Axis::Rows);
    let x = Var::concat(&[asked, Var::constant(colors)], Axis::Cols);
    let h = x.matmul(&p[conv]).add(&p[conv + 1]).relu();
    h.matmul(&p[conv + 2])
        .add(&p[conv + 3])
        .sub(&Var::constant(targets))
        .square()
        .mean()
}

/// The convolutions of `network` in `params` pretrained on `data`'s frames: read from the cache
/// file `path` if it was made with the same image settings, data and seed (every method of an
/// experiment shares one pretraining per dataset size), else pretrained now ([`pretrain`]) and
/// saved there (a cache of other settings is replaced).
pub fn pretrained(
    network: &Network,
    params: &mut Params<f32>,
    data: &Dataset,
    frames: &Frames,
    seed: u64,
    path: &Path,
    progress: impl Fn(usize, f32),
) -> Result<(), CheckpointError> {
    let v = network.vision().expect("a vision network");
    // Freezing is how meta-training uses the convolutions, not part of pretraining them.
    let key = VisionConfig {
        freeze: false,
        ..v.clone()
    };
    let at = network.n_before_conv();
    let shapes = &network.param_shapes()[at..];
    if path.exists() {
        let c = Checkpoint::<f32>::load(path)?;
        let same = c.meta::<VisionConfig>("vision")? == key
            && c.meta::<Recipe>("data")? == data.recipe
            && c.meta::<u64>("seed")? == seed;
        if same {
            let mut values = params.values();
            values[at..].clone_from_slice(&c.params(shapes, "")?.values());
            *params = params.with_values(values);
            return Ok(());
        }
    }
    pretrain(network, params, data, frames, v.pretrain, seed, progress);
    let convs = Params::new(
        params.names[at..]
            .iter()
            .cloned()
            .zip(params.values()[at..].to_vec())
            .collect(),
    );
    Checkpoint::new(&convs)
        .with_meta("vision", &key)
        .with_meta("data", &data.recipe)
        .with_meta("seed", &seed)
        .save(path)
}

/// Pretrains the convolutions of `network` in `params` for `steps` on `data`'s training frames,
/// from a fresh initialization drawn from `seed` alone (so that every method gets the same);
/// returns each step's loss (mean squared error in units of 0.3 m per coordinate).
pub fn pretrain(
    network: &Network,
    params: &mut Params<f32>,
    data: &Dataset,
    frames: &Frames,
    steps: usize,
    seed: u64,
    progress: impl Fn(usize, f32),
) -> Vec<f32> {
    let v = network.vision().expect("a vision network");
    let at = network.n_before_conv();
    let mut rng = StdRng::seed_from_u64(seed);
    let shapes = network.param_shapes();
    let mut named: Vec<(String, Tensor<f32>)> = shapes[at..]
        .iter()
        .map(|(name, shape)| {
            let init = if name.ends_with("weight") {
                dynamics::nn::glorot_uniform(&mut rng, *shape)
            } else {
                Tensor::zeros(*shape)
            };
            (name.clone(), init)
        })
        .collect();
    let dim = 2 * v.filters + 3;
    named.push((
        "pose.0.weight".into(),
        dynamics::nn::glorot_uniform(&mut rng, (dim, HEAD)),
    ));
    named.push(("pose.0.bias".into(), Tensor::zeros((1, HEAD))));
    named.push((
        "pose.1.weight".into(),
        dynamics::nn::glorot_uniform(&mut rng, (HEAD, 2)),
    ));
    named.push(("pose.1.bias".into(), Tensor::zeros((1, 2))));
    let mut p = Params::new(named);
    let mut adam = Adam::new(LR);
    let mut losses = Vec::with_capacity(steps);
    for step in 0..steps {
        adam.lr = cosine_lr(LR as f64, 0.05, step, steps) as f32;
        let mut rng = StdRng::seed_from_u64(seed ^ (step as u64 + 1).wrapping_mul(0x2545_f491));
        let batch: Vec<Sample> = (0..BATCH).map(|_| sample(data, frames, &mut rng)).collect();
        let halves: Vec<(Vec<Tensor<f32>>, f32)> = batch
            .par_chunks(BATCH / 2)
            .map(|half| {
                let l = loss(network, &p.vars, half);
                (
                    grad(&l, &p.vars, false)
                        .into_iter()
                        .map(|g| g.value().clone())
                        .collect(),
                    l.item(),
                )
            })
            .collect();
        let l = halves.iter().map(|(_, l)| l).sum::<f32>() / halves.len() as f32;
        let grads: Vec<Vec<Tensor<f32>>> = halves.into_iter().map(|(g, _)| g).collect();
        adam.step(&mut p, &dynamics::meta::mean_of(&grads));
        losses.push(l);
        progress(step + 1, l);
    }
    let mut values = params.values();
    for (slot, trained) in values[at..].iter_mut().zip(p.values()) {
        *slot = trained;
    }
    *params = params.with_values(values);
    losses
}
