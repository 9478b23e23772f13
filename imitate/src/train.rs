//! Meta-training: every method on the same pairs of demonstrations of one task (one to adapt on
//! or read, one to imitate), Adam on the mean over a meta-batch of tasks, the meta-gradient
//! clipped by value; checkpoints every few hundred iterations, from which a killed run resumes.

use crate::demos::{Dataset, Recipe, DOMAIN};
use crate::policy::{Demo, Method, Network, PolicyConfig};
use crate::pose;
use crate::vision::{self, Frames};
use dynamics::optim::{clip_by_value, cosine_lr, Adam};
use dynamics::{grad, Checkpoint, CheckpointError, Normalizer, Params, Tensor, Var};
use envs::reach::{ACT_DIM, OBS_DIM, T};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::f64::consts::PI;
use std::path::Path;

/// Where `train.cosine` ends its step size, as a fraction of `train.lr`.
const ANNEALED_TO: f64 = 0.05;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub iterations: usize,
    /// Tasks per meta-gradient (thesis: 5).
    pub meta_batch: usize,
    /// Adam's learning rate.
    pub lr: f64,
    /// Anneal it: the step size falls along a half cosine from `lr` to a twentieth of it by the
    /// last iteration (off: constant, the thesis). The schedule depends on `iterations`, so an
    /// annealed run resumes only into a run of the same length.
    #[serde(default)]
    pub cosine: bool,
    /// The meta-gradient is clipped to ±this, element-wise (thesis: 20).
    pub meta_clip: f64,
    /// Iterations between checkpoints.
    pub checkpoint_every: usize,
    /// Train on each demonstration turned by a random angle and mirrored at random (exact
    /// symmetries of the arm, [`Trajectory::transformed`](crate::expert::Trajectory::transformed)).
    pub augment: bool,
    /// Train on each demonstration with its two distractor targets moved to fresh positions
    /// (state input only: [`Trajectory::with_distractors_moved`](crate::expert::Trajectory::with_distractors_moved)).
    #[serde(default)]
    pub distractors: bool,
    /// MIL adapts on the support demonstration in the first this many of the arena's eight
    /// symmetries, its inner gradient averaged over them, as it does at test time with
    /// `eval.views` (state input; 1: as drawn).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub support_views: usize,
    pub seed: u64,
}

fn one() -> usize {
    1
}

fn is_one(n: &usize) -> bool {
    *n == 1
}

impl TrainConfig {
    /// Whether a checkpoint made with `other` can continue under these settings: everything but
    /// the length of the run and how often it is saved must agree (the length too when annealed:
    /// the schedule is drawn over it).
    fn same_run(&self, other: &Self) -> bool {
        let length = |t: &Self| Self {
            iterations: if t.cosine { t.iterations } else { 0 },
            checkpoint_every: 0,
            ..t.clone()
        };
        length(self) == length(other)
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            iterations: 2000,
            meta_batch: 5,
            lr: 1e-3,
            cosine: false,
            meta_clip: 20.0,
            checkpoint_every: 250,
            augment: true,
            distractors: false,
            support_views: 1,
            seed: 0,
        }
    }
}

/// What [`train`] reports as it goes.
#[derive(Clone, Copy, Debug)]
pub enum Step {
    /// A step of pose pretraining (`policy.vision.pretrain`) and its loss.
    Pose { step: usize, of: usize, loss: f32 },
    /// A demonstration's feature points tabulated for frozen convolutions.
    Table { done: usize, of: usize },
    /// A meta-training iteration (1-based) and its meta-loss.
    Meta { iteration: usize, loss: f32 },
}

/// Feature points of every training rendering in each of the arena's eight symmetries, for
/// frozen convolutions: `[demo][rendering][turns + 4 · mirror]`, T × 2·filters.
type Table = Vec<Vec<Vec<Tensor<f32>>>>;

/// The table of the first `demos` demonstrations' frames.
fn tabulate(
    network: &Network,
    params: &Params<f32>,
    frames: &Frames,
    demos: usize,
    progress: &(impl Fn(Step) + Sync),
) -> Table {
    let conv = &params.vars[network.n_before_conv()..];
    let done = std::sync::atomic::AtomicUsize::new(0);
    frames.demos[..demos]
        .par_iter()
        .map(|renderings| {
            // Forward only: no tape.
            let _forward = dynamics::no_grad();
            let rows = renderings
                .iter()
                .map(|r| {
                    (0..8)
                        .map(|s| {
                            let pixels = vision::symmetry(&r.pixels, frames.width, frames.height, s % 4, s >= 4);
                            let images = Tensor::from_vec(vision::to_unit(&pixels), (T, frames.frame_len()));
                            network.features(conv, &Var::constant(images)).value().clone()
                        })
                        .collect()
                })
                .collect();
            let done = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(Step::Table { done, of: demos });
            rows
        })
        .collect()
}

/// [`tabulate`], read from the cache file `path` if it holds the table of the same frames (the
/// first `demos`, by a digest of their pixels) through the same convolutions (exactly), else
/// computed now and saved there (a cache of other frames or convolutions is replaced). Every
/// frozen method of an experiment at one dataset size reads the same pretrained convolutions,
/// so they share one table, and a resumed run does not recompute it.
fn tabulated(
    network: &Network,
    params: &Params<f32>,
    frames: &Frames,
    demos: usize,
    path: &Path,
    progress: &(impl Fn(Step) + Sync),
) -> Result<Table, CheckpointError> {
    let at = network.n_before_conv();
    let convs = &network.param_shapes()[at..];
    let renderings = frames.demos[..demos].iter().map(Vec::len).collect::<Vec<_>>();
    let points = 2 * network.vision().expect("a vision network").filters;
    let rows = renderings.iter().sum::<usize>() * 8 * T;
    let mut shapes = convs.to_vec();
    shapes.push(("table".into(), (rows, points)));
    let digest = frames_digest(frames, demos);
    if path.exists() {
        let c = Checkpoint::<f32>::load(path)?;
        let same_convs = |p: &Params<f32>| {
            let theirs = p.vars[..convs.len()].iter().map(Var::value);
            theirs.eq(params.vars[at..].iter().map(Var::value))
        };
        let cached = (c.meta::<u64>("frames").ok() == Some(digest))
            .then(|| c.params(&shapes, "").ok())
            .flatten()
            .filter(same_convs);
        if let Some(p) = cached {
            // Read in place: the table is hundreds of megabytes at the full recipe.
            let table = p.vars.last().expect("the table").value();
            let mut chunks = table.data().chunks_exact(T * points);
            return Ok(renderings
                .iter()
                .map(|&n| {
                    (0..n)
                        .map(|_| {
                            (0..8)
                                .map(|_| Tensor::from_vec(chunks.next().expect("sized").to_vec(), (T, points)))
                                .collect()
                        })
                        .collect()
                })
                .collect());
        }
    }
    let table = tabulate(network, params, frames, demos, progress);
    let flat: Vec<f32> = table
        .iter()
        .flatten()
        .flatten()
        .flat_map(|t| t.data().iter().copied())
        .collect();
    let mut named: Vec<(String, Tensor<f32>)> = convs
        .iter()
        .map(|(n, _)| n.clone())
        .zip(params.vars[at..].iter().map(|v| v.value().clone()))
        .collect();
    named.push(("table".into(), Tensor::from_vec(flat, (rows, points))));
    Checkpoint::new(&Params::new(named))
        .with_meta("frames", &digest)
        .save(path)?;
    Ok(table)
}

/// A digest of the first `demos` demonstrations' frames (their sizes and pixels). std's hasher:
/// a new toolchain may change it, which only costs one recomputed table.
fn frames_digest(frames: &Frames, demos: usize) -> u64 {
    use std::hash::{Hash, Hasher};
    let per_demo: Vec<u64> = frames.demos[..demos]
        .par_iter()
        .map(|renderings| {
            let mut h = std::hash::DefaultHasher::new();
            for r in renderings {
                r.pixels.hash(&mut h);
            }
            h.finish()
        })
        .collect();
    let mut h = std::hash::DefaultHasher::new();
    (frames.width, frames.height, per_demo).hash(&mut h);
    h.finish()
}

/// A trained policy: its network, parameters and the observation normalizer of its data.
#[derive(Clone, Debug)]
pub struct Policy {
    pub network: Network,
    pub params: Params<f32>,
    pub normalizer: Normalizer,
}

impl Policy {
    /// A demonstration as this policy reads it; a vision policy needs its frames (T of them).
    pub fn demo(&self, d: &crate::expert::Trajectory, frames: Option<&[u8]>) -> Demo {
        let obs = Tensor::from_vec(d.obs.clone(), (T, OBS_DIM));
        Demo {
            obs: Var::constant(self.observation(&obs)),
            actions: Var::constant(Tensor::from_vec(d.actions.clone(), (T, ACT_DIM))),
            images: frames.map(|f| Var::constant(Tensor::from_vec(vision::to_unit(f), (T, f.len() / T)))),
        }
    }

    /// State observations (rows × OBS_DIM) normalized, and for vision only the arm's columns.
    pub fn observation(&self, obs: &Tensor<f32>) -> Tensor<f32> {
        let x = self.normalizer.normalize(obs);
        match self.network.obs_dim() {
            OBS_DIM => x,
            d => Tensor::from_fn((x.shape().0, d), |r, c| x.get(r, c)),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("{path}: made with other settings ({what} differs); use another --out or delete it")]
    Mismatch { path: String, what: &'static str },
    #[error("meta-training needs at least 2 demonstrations per task, the dataset has {0}")]
    TooFewDemos(usize),
    #[error("train.distractors moves the targets of the state input; a vision policy sees them in its frames: set policy.vision.distractors to render them moved")]
    DistractorsInFrames,
    #[error("train.support_views = {0} needs a MIL policy on state input, at most 8 views")]
    SupportViews(usize),
    #[error("{what}: frames of {got}, the network (policy.vision) reads {want}")]
    ImageSize { what: String, got: String, want: String },
    #[error("the {method} meta-loss became {loss} at iteration {iteration} (lower train.lr or the inner step)")]
    Diverged {
        method: Method,
        iteration: usize,
        loss: f32,
    },
}

/// The training state a checkpoint holds.
struct State {
    policy: Policy,
    adam: Adam<f32>,
    iteration: usize,
    losses: Vec<f32>,
}

fn save(path: &Path, s: &State, train: &TrainConfig, recipe: &Recipe) -> Result<(), CheckpointError> {
    let p = &s.policy.params;
    let named = Params::new(p.names.iter().map(|n| format!("policy/{n}")).zip(p.values()).collect());
    Checkpoint::new(&named)
        .with_adam("adam", &s.adam, &s.policy.params)
        .with_meta("domain", &DOMAIN)
        .with_meta("network", &s.policy.network)
        .with_meta("normalizer", &s.policy.normalizer)
        .with_meta("train", train)
        .with_meta("data", recipe)
        .with_meta("iteration", &s.iteration)
        .with_meta("losses", &s.losses)
        .save(path)
}

/// `frames` if the network reads images of their size (a state network reads none).
pub fn check_frames<'a>(
    network: &Network,
    frames: Option<&'a Frames>,
    what: &str,
) -> Result<Option<&'a Frames>, TrainError> {
    let Some(v) = network.vision() else { return Ok(None) };
    let want = format!("{} × {}", v.width, v.height);
    match frames {
        Some(f) if (f.width, f.height) == (v.width, v.height) => Ok(Some(f)),
        other => Err(TrainError::ImageSize {
            what: what.into(),
            got: other.map_or("none".into(), |f| format!("{} × {}", f.width, f.height)),
            want,
        }),
    }
}

/// Loads a trained policy (any checkpoint `train` wrote).
pub fn load(path: &Path) -> Result<Policy, TrainError> {
    Ok(load_state(path)?.0.policy)
}

fn load_state(path: &Path) -> Result<(State, TrainConfig, Recipe), TrainError> {
    let c = Checkpoint::<f32>::load(path)?;
    let domain: String = c.meta("domain")?;
    if domain != DOMAIN {
        return Err(TrainError::Mismatch {
            path: path.display().to_string(),
            what: "domain",
        });
    }
    let network: Network = c.meta("network")?;
    let params = c.params(&network.param_shapes(), "policy/")?;
    let train: TrainConfig = c.meta("train")?;
    let adam = c.adam("adam", train.lr as f32, &params)?;
    let state = State {
        policy: Policy {
            network,
            params,
            normalizer: c.meta("normalizer")?,
        },
        adam,
        iteration: c.meta("iteration")?,
        losses: c.meta("losses")?,
    };
    Ok((state, train, c.meta("data")?))
}

/// Meta-trains `method` on `data` into `path` for `train.iterations` in all (resuming from the
/// checkpoint there if it holds a run of the same settings; returning it if that has finished).
/// A vision policy reads `frames` (of `data`'s demonstrations, or a dataset it is a prefix of).
/// A fresh vision run with `policy.vision.pretrain` first pretrains the convolutions (or reads
/// them from `pose-TASKS.safetensors` beside `path`, [`pose::pretrained`]) and saves that as its
/// first checkpoint; frozen convolutions' feature points are cached in `table-TASKS.safetensors`
/// beside it ([`tabulated`]).
pub fn train(
    method: Method,
    config: &PolicyConfig,
    train: &TrainConfig,
    data: &Dataset,
    frames: Option<&Frames>,
    path: &Path,
    progress: impl Fn(Step) + Sync,
) -> Result<(Policy, Vec<f32>), TrainError> {
    let k = data.recipe.demos_per_task;
    if k < 2 {
        return Err(TrainError::TooFewDemos(k));
    }
    let network = Network::new(method, config);
    if train.distractors && network.vision().is_some() {
        return Err(TrainError::DistractorsInFrames);
    }
    let frames = check_frames(&network, frames, "the training frames")?;
    let views = train.support_views;
    if views == 0 || views > crate::eval::SYMMETRIES || (views > 1 && (!method.is_mil() || network.vision().is_some()))
    {
        return Err(TrainError::SupportViews(views));
    }
    let mut state = if path.exists() {
        let (state, t, recipe) = load_state(path)?;
        let what = if state.policy.network != network {
            Some("the network")
        } else if !t.same_run(train) {
            Some("the training settings")
        } else if recipe != data.recipe {
            Some("the dataset")
        } else {
            None
        };
        if let Some(what) = what {
            return Err(TrainError::Mismatch {
                path: path.display().to_string(),
                what,
            });
        }
        state
    } else {
        let obs: Vec<f32> = data.demos.iter().flat_map(|d| d.obs.iter().copied()).collect();
        let rows = obs.len() / OBS_DIM;
        let mut rng = StdRng::seed_from_u64(train.seed);
        let mut state = State {
            policy: Policy {
                params: network.init(&mut rng),
                network: network.clone(),
                normalizer: Normalizer::fit(&Tensor::from_vec(obs, (rows, OBS_DIM))),
            },
            adam: Adam::new(train.lr as f32),
            iteration: 0,
            losses: vec![],
        };
        if let (Some(v), Some(f)) = (network.vision(), frames) {
            if v.pretrain > 0 {
                let of = v.pretrain;
                let cache = path.with_file_name(format!("pose-{}.safetensors", data.tasks.len()));
                pose::pretrained(
                    &network,
                    &mut state.policy.params,
                    data,
                    f,
                    train.seed,
                    &cache,
                    |step, loss| progress(Step::Pose { step, of, loss }),
                )?;
                save(path, &state, train, &data.recipe)?;
            }
        }
        state
    };
    let frozen = network.vision().is_some_and(|v| v.freeze);
    let recolor = network.vision().is_some_and(|v| v.recolor);
    let table = match frames {
        Some(f) if frozen && state.iteration < train.iterations => {
            let cache = path.with_file_name(format!("table-{}.safetensors", data.tasks.len()));
            tabulated(&network, &state.policy.params, f, data.demos.len(), &cache, &progress)?
        }
        _ => vec![],
    };
    // Without augmentation every draw is one of these; with it, each draw is made fresh.
    let plain: Vec<Demo> = if train.augment || train.distractors || frozen {
        vec![]
    } else {
        (0..data.demos.len())
            .map(|i| {
                state
                    .policy
                    .demo(&data.demos[i], frames.map(|f| &f.demos[i][0].pixels[..]))
            })
            .collect()
    };
    while state.iteration < train.iterations {
        // Each iteration's draws depend on the seed and the iteration only, so a resumed run
        // draws what the uninterrupted one would have.
        let mut rng = StdRng::seed_from_u64(train.seed ^ (state.iteration as u64).wrapping_mul(0x9e37_79b9));
        let policy = &state.policy;
        // A state demonstration as drawn: augmented, its distractors moved.
        let drawn = |i: usize, rng: &mut StdRng| {
            let mut d = Cow::Borrowed(&data.demos[i]);
            if train.augment {
                let (angle, mirror) = (rng.random_range(-PI..PI), rng.random_bool(0.5));
                d = Cow::Owned(d.transformed(angle, mirror));
            }
            if train.distractors {
                d = Cow::Owned(d.with_distractors_moved(data.tasks[i / k].goal, rng));
            }
            d
        };
        // With `recolor`, a task's two demonstrations are drawn from the same rendering copy `r`
        // (the same colours); otherwise each draws its own.
        let demo = |i: usize, r: Option<usize>, rng: &mut StdRng| match frames {
            _ if !plain.is_empty() => plain[i].clone(),
            None => policy.demo(&drawn(i, rng), None),
            // One of the turned renderings (the first without augmentation), then one of the
            // arena's eight symmetries; frozen convolutions read its feature points from the table.
            Some(f) => {
                let (r, turns, mirror) = if train.augment {
                    (
                        r.unwrap_or_else(|| rng.random_range(0..f.demos[i].len())),
                        rng.random_range(0..4),
                        rng.random_bool(0.5),
                    )
                } else {
                    (0, 0, false)
                };
                let rendering = &f.demos[i][r];
                let traj = rendering.scene(turns, mirror);
                if frozen {
                    let d = policy.demo(&traj, None);
                    let points = Var::constant(table[i][r][turns + 4 * usize::from(mirror)].clone());
                    Demo {
                        obs: Var::concat(&[points, d.obs], dynamics::Axis::Cols),
                        ..d
                    }
                } else {
                    let pixels = vision::symmetry(&rendering.pixels, f.width, f.height, turns, mirror);
                    policy.demo(&traj, Some(&pixels))
                }
            }
        };
        let pairs: Vec<(Vec<Demo>, Demo)> = (0..train.meta_batch)
            .map(|_| {
                let t = rng.random_range(0..data.tasks.len());
                let a = rng.random_range(0..k);
                let b = (a + rng.random_range(1..k)) % k;
                let r = match frames {
                    Some(f) if recolor && train.augment => Some(rng.random_range(0..f.demos[t * k].len())),
                    _ => None,
                };
                let support = if views > 1 {
                    let d = drawn(t * k + a, &mut rng);
                    (0..views)
                        .map(|v| policy.demo(&crate::eval::in_view(&d, v), None))
                        .collect()
                } else {
                    vec![demo(t * k + a, r, &mut rng)]
                };
                (support, demo(t * k + b, r, &mut rng))
            })
            .collect();
        let (mut mean, loss) = meta_gradient(&network, &state.policy.params.vars, &pairs, frozen);
        if !loss.is_finite() {
            return Err(TrainError::Diverged {
                method,
                iteration: state.iteration,
                loss,
            });
        }
        clip_by_value(&mut mean, train.meta_clip as f32);
        if train.cosine {
            state.adam.lr = cosine_lr(train.lr, ANNEALED_TO, state.iteration, train.iterations) as f32;
        }
        state.adam.step(&mut state.policy.params, &mean);
        state.losses.push(loss);
        state.iteration += 1;
        progress(Step::Meta {
            iteration: state.iteration,
            loss,
        });
        if state.iteration % train.checkpoint_every.max(1) == 0 || state.iteration == train.iterations {
            save(path, &state, train, &data.recipe)?;
        }
    }
    if !path.exists() {
        save(path, &state, train, &data.recipe)?;
    }
    Ok((state.policy, state.losses))
}

/// One meta-step's gradient and loss: the mean over the meta-batch's (support, query) pairs of
/// [`Network::task_loss`] (of [`Network::prepared_task_loss`] if the demonstrations are
/// `prepared`), with respect to `theta`, the tasks in parallel (`limber bench imitate` times it;
/// one graph per thread, the LSTM's demonstrations in one batch, was no faster).
pub fn meta_gradient(
    network: &Network,
    theta: &[Var<f32>],
    pairs: &[(Vec<Demo>, Demo)],
    prepared: bool,
) -> (Vec<Tensor<f32>>, f32) {
    let per_task: Vec<(Vec<Tensor<f32>>, f32)> = pairs
        .par_iter()
        .map(|(a, b)| {
            let loss = if prepared {
                network.prepared_task_loss(theta, a, b)
            } else {
                network.task_loss(theta, a, b)
            };
            let g = grad(&loss, theta, false)
                .into_iter()
                .map(|g| g.value().clone())
                .collect();
            (g, loss.item())
        })
        .collect();
    let loss = per_task.iter().map(|(_, l)| l).sum::<f32>() / pairs.len() as f32;
    let grads: Vec<Vec<Tensor<f32>>> = per_task.into_iter().map(|(g, _)| g).collect();
    (dynamics::meta::mean_of(&grads), loss)
}
