//! The benchmark's methods: raw-pixel nearest neighbour, matching networks, the LRRE memory and
//! MAML, each trained episodically on the background classes and scored on episodes of the
//! evaluation classes. A model answers a whole episode; [`Scores`] holds, per episode, the
//! fraction of its queries answered right.

use crate::dataset::{Episode, Split};
use crate::net::{head_forward, with_head, ConvNet};
use dynamics::meta::{adapt, meta_gradient, Order, Window};
use dynamics::optim::Adam;
use dynamics::{grad, no_grad, Axis, Params, Tensor, Var};
use memory::lrre::{Memory, Settings, Value};
use memory::matching::{self, FullContext};
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

/// How the learned methods train (the preset's `[train]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Optimizer steps (episodes for matching and LRRE, meta-batches for MAML).
    pub steps: usize,
    pub lr: f64,
    /// Support images per class of a training episode (matching, MAML).
    pub shots: usize,
    /// Query images per class of a training episode (matching, MAML).
    pub queries: usize,
    /// MAML: episodes per meta-step, the inner step size, inner steps in training and at test.
    pub meta_batch: usize,
    pub inner_lr: f64,
    pub inner_steps: usize,
    pub test_steps: usize,
    /// LRRE: presentations of each class in a training episode.
    pub rounds: usize,
    /// LRRE: the memory's slots and key size (k = every slot).
    pub slots: usize,
    pub key_size: usize,
    /// Matching networks' full context embeddings with this many processing steps (0: none).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub fce_steps: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

fn argmax(row: &[f64]) -> usize {
    row.iter()
        .enumerate()
        .fold((0, f64::NEG_INFINITY), |b, (i, &v)| if v > b.1 { (i, v) } else { b })
        .0
}

fn fraction_right(scores: &Tensor<f64>, labels: &[usize]) -> f64 {
    let right = scores
        .data()
        .chunks(scores.cols())
        .zip(labels)
        .filter(|(row, &l)| argmax(row) == l)
        .count();
    right as f64 / labels.len() as f64
}

fn one_hot(labels: &[usize], classes: usize) -> Var<f64> {
    Var::constant(Tensor::from_fn((labels.len(), classes), |i, c| {
        f64::from(u8::from(labels[i] == c))
    }))
}

fn values(grads: Vec<Var<f64>>) -> Vec<Tensor<f64>> {
    grads.into_iter().map(|g| g.value().clone()).collect()
}

/// Each query answered with the label of its most similar support image by cosine of raw ink.
pub fn pixel_nn(split: &Split, e: &Episode) -> f64 {
    let _guard = no_grad();
    let unit = |items| Var::constant(split.rows(items)).l2_normalize_rows(1e-12);
    let sims = unit(&e.query).matmul_t(&unit(&e.support), false, true);
    let right = sims
        .value()
        .data()
        .chunks(e.support.len())
        .zip(&e.query_labels)
        .filter(|(row, &l)| e.support_labels[argmax(row)] == l)
        .count();
    right as f64 / e.query.len() as f64
}

/// Matching networks: f' = g' = the embedding network, then optionally the full context
/// embeddings (`fce`).
pub struct Matching {
    pub net: ConvNet,
    pub fce: Option<FullContext>,
    pub params: Params<f64>,
}

impl Matching {
    pub fn new(net: ConvNet, fce_steps: usize, rng: &mut StdRng) -> Self {
        let fce = (fce_steps > 0).then_some(FullContext {
            dim: net.features(),
            steps: fce_steps,
        });
        let mut named = net.init(rng);
        named.extend(fce.map(|f| f.init(rng)).unwrap_or_default());
        Self {
            net,
            fce,
            params: Params::new(named),
        }
    }

    /// The class probabilities of the episode's queries.
    fn attend(&self, params: &[Var<f64>], split: &Split, e: &Episode) -> Var<f64> {
        let items: Vec<_> = e.support.iter().chain(&e.query).copied().collect();
        let embedded = self.net.forward(params, &Var::constant(split.rows(&items)));
        let support = embedded.slice(Axis::Rows, 0, e.support.len());
        let query = embedded.slice(Axis::Rows, e.support.len(), items.len());
        let (query, support) = match &self.fce {
            None => (query, support),
            Some(fce) => {
                let p = &params[self.net.param_count()..];
                let support = fce.support(p, &support);
                (fce.queries(p, &query, &support), support)
            }
        };
        matching::attend(&query, &support, &e.support_labels, e.ways)
    }

    pub fn train(&mut self, split: &Split, ways: usize, cfg: &TrainConfig, rng: &mut StdRng) {
        let mut adam = Adam::new(cfg.lr);
        for _ in 0..cfg.steps {
            let e = Episode::sample(split, ways, cfg.shots, cfg.queries, rng);
            let loss = matching::loss(&self.attend(&self.params.vars, split, &e), &e.query_labels);
            let g = grad(&loss, &self.params.vars, false);
            adam.step(&mut self.params, &values(g));
        }
    }

    pub fn score(&self, split: &Split, e: &Episode) -> f64 {
        let _guard = no_grad();
        fraction_right(self.attend(&self.params.vars, split, e).value(), &e.query_labels)
    }
}

/// The LRRE memory on the embedding network: a query is the l2-normalised projection of an
/// image's embedding; the memory is cleared at every episode (as the reference code does).
pub struct Lrre {
    pub net: ConvNet,
    pub params: Params<f64>,
    pub settings: Settings,
}

/// An online episode: `rounds` presentations of each of `ways` classes, each round the classes
/// once in a random order, distinct images throughout; (image, label) per round.
pub fn online_rounds(split: &Split, ways: usize, rounds: usize, rng: &mut StdRng) -> Vec<Vec<((usize, usize), usize)>> {
    let e = Episode::sample(split, ways, rounds, 0, rng);
    (0..rounds)
        .map(|r| {
            let mut round: Vec<_> = (0..ways)
                .map(|c| (e.support[c * rounds + r], e.support_labels[c * rounds + r]))
                .collect();
            round.shuffle(rng);
            round
        })
        .collect()
}

impl Lrre {
    pub fn new(net: ConvNet, cfg: &TrainConfig, rng: &mut StdRng) -> Self {
        let settings = Settings {
            slots: cfg.slots,
            key_size: cfg.key_size,
            choose_k: cfg.slots,
            ..Settings::default()
        };
        Self {
            net,
            params: with_head(&net, cfg.key_size, false, rng),
            settings,
        }
    }

    /// Runs one online episode from an empty memory: per round, the memory's loss and the
    /// fraction of that round's images it answered right before learning them.
    fn episode(
        &self,
        split: &Split,
        rounds: &[Vec<((usize, usize), usize)>],
        rng: &mut StdRng,
    ) -> Vec<(Var<f64>, f64)> {
        let mut memory = Memory::new(self.settings);
        rounds
            .iter()
            .map(|round| {
                let items: Vec<_> = round.iter().map(|(i, _)| *i).collect();
                let targets: Vec<_> = round.iter().map(|(_, l)| Value::Label(*l)).collect();
                let x = Var::constant(split.rows(&items));
                let q = head_forward(&self.net, &self.params.vars, &x).l2_normalize_rows(1e-12);
                let read = memory.lookup(&q, &targets);
                let right = read
                    .answers
                    .iter()
                    .zip(&targets)
                    .filter(|(a, t)| a.as_ref() == Some(t))
                    .count();
                memory.update(q.value(), &targets, rng);
                (read.loss, right as f64 / round.len() as f64)
            })
            .collect()
    }

    pub fn train(&mut self, split: &Split, ways: usize, cfg: &TrainConfig, rng: &mut StdRng) {
        let mut adam = Adam::new(cfg.lr);
        for _ in 0..cfg.steps {
            let rounds = online_rounds(split, ways, cfg.rounds, rng);
            let losses: Vec<_> = self.episode(split, &rounds, rng).into_iter().map(|(l, _)| l).collect();
            let loss = losses[1..]
                .iter()
                .fold(losses[0].clone(), |a, l| a.add(l))
                .mul_scalar(1.0 / losses.len() as f64);
            let g = grad(&loss, &self.params.vars, false);
            adam.step(&mut self.params, &values(g));
        }
    }

    /// The fraction right on each round of an online episode: round s is the s-shot accuracy.
    pub fn score_rounds(&self, split: &Split, rounds: &[Vec<((usize, usize), usize)>], rng: &mut StdRng) -> Vec<f64> {
        let _guard = no_grad();
        self.episode(split, rounds, rng).into_iter().map(|(_, a)| a).collect()
    }
}

/// MAML (Finn et al. 2017) on the embedding network with a `ways`-way linear classifier:
/// exact second-order meta-gradients through the inner steps, first order at test (nothing
/// differentiates the adapted parameters there).
pub struct Maml {
    pub net: ConvNet,
    pub ways: usize,
    pub params: Params<f64>,
}

impl Maml {
    pub fn new(net: ConvNet, ways: usize, rng: &mut StdRng) -> Self {
        Self {
            net,
            ways,
            params: with_head(&net, ways, true, rng),
        }
    }

    fn loss(&self, params: &[Var<f64>], (x, y): &(Var<f64>, Var<f64>)) -> Var<f64> {
        let logits = head_forward(&self.net, params, x);
        logits
            .log_softmax_rows()
            .mul(y)
            .sum()
            .mul_scalar(-1.0 / x.shape().0 as f64)
    }

    fn window(&self, split: &Split, e: &Episode) -> Window<f64> {
        let part = |items, labels| (Var::constant(split.rows(items)), one_hot(labels, self.ways));
        Window {
            past: part(&e.support, &e.support_labels),
            future: part(&e.query, &e.query_labels),
        }
    }

    pub fn train(&mut self, split: &Split, cfg: &TrainConfig, rng: &mut StdRng) {
        let mut adam = Adam::new(cfg.lr);
        for _ in 0..cfg.steps {
            let windows: Vec<_> = (0..cfg.meta_batch)
                .map(|_| self.window(split, &Episode::sample(split, self.ways, cfg.shots, cfg.queries, rng)))
                .collect();
            let (g, _) = meta_gradient(
                &self.params,
                &windows,
                cfg.inner_steps,
                cfg.inner_lr,
                Order::Second,
                |p, data| self.loss(p, data),
            );
            adam.step(&mut self.params, &g);
        }
    }

    pub fn score(&self, split: &Split, e: &Episode, cfg: &TrainConfig) -> f64 {
        let w = self.window(split, e);
        let phi = adapt(&self.params.vars, cfg.test_steps, cfg.inner_lr, Order::First, |p| {
            self.loss(p, &w.past)
        });
        let _guard = no_grad();
        fraction_right(head_forward(&self.net, &phi, &w.future.0).value(), &e.query_labels)
    }
}
