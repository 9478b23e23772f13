//! The benchmark: every method trained on the background classes (with their rotations) and
//! scored on the same evaluation episodes, N-way K-shot for each N and K of the preset.

use crate::dataset::{Dataset, Episode, Split};
use crate::glyphs::GlyphSpec;
use crate::methods::{online_rounds, pixel_nn, Lrre, Maml, Matching, TrainConfig};
use crate::net::ConvNet;
use rand::rngs::StdRng;
use rand::SeedableRng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    PixelNn,
    Matching,
    Lrre,
    Maml,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::PixelNn => "pixel-nn",
            Method::Matching => "matching",
            Method::Lrre => "lrre",
            Method::Maml => "maml",
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalConfig {
    /// Episodes per (ways, shots); the same episodes for every method.
    pub episodes: usize,
    /// Query images per class.
    pub queries: usize,
    pub ways: Vec<usize>,
    pub shots: Vec<usize>,
    pub seed: u64,
}

/// A benchmark run: the data, the network, training and evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchConfig {
    pub methods: Vec<Method>,
    /// The training seed (initial weights, training episodes, memory noise).
    pub seed: u64,
    /// The data: Omniglot's folder layout at this path if given, else the generated glyphs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub omniglot: Option<PathBuf>,
    pub glyphs: GlyphSpec,
    /// The background classes' rotations by 90°, 180° and 270° as more training classes.
    pub rotations: bool,
    pub net: ConvNet,
    pub train: TrainConfig,
    pub eval: EvalConfig,
}

/// The presets: `quick` finishes in minutes on two cores; `paper` is the papers' scale (64
/// filters, tens of thousands of episodes) for a bigger machine.
pub fn preset(name: &str) -> Option<BenchConfig> {
    let quick = BenchConfig {
        methods: vec![Method::PixelNn, Method::Matching, Method::Lrre, Method::Maml],
        seed: 0,
        omniglot: None,
        glyphs: GlyphSpec::default(),
        rotations: true,
        net: ConvNet {
            size: 28,
            channels: 32,
            blocks: 4,
        },
        train: TrainConfig {
            steps: 1000,
            lr: 1e-3,
            shots: 1,
            queries: 3,
            meta_batch: 2,
            inner_lr: 0.4,
            inner_steps: 1,
            test_steps: 3,
            rounds: 6,
            slots: 128,
            key_size: 128,
            fce_steps: 0,
        },
        eval: EvalConfig {
            episodes: 200,
            queries: 5,
            ways: vec![5, 20],
            shots: vec![1, 5],
            seed: 1_000_000,
        },
    };
    match name {
        "quick" => Some(quick),
        "paper" => Some(BenchConfig {
            net: ConvNet {
                channels: 64,
                ..quick.net
            },
            train: TrainConfig {
                steps: 20_000,
                meta_batch: 32,
                ..quick.train
            },
            eval: EvalConfig {
                episodes: 1000,
                ..quick.eval
            },
            ..quick
        }),
        _ => None,
    }
}

/// One line of the results: the mean over episodes of the fraction of queries answered right,
/// and its 95% interval (normal approximation over episodes).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub method: String,
    pub ways: usize,
    pub shots: usize,
    pub accuracy: f64,
    pub interval: [f64; 2],
    pub episodes: usize,
}

fn row(method: Method, ways: usize, shots: usize, scores: &[f64]) -> Row {
    let n = scores.len() as f64;
    let mean = scores.iter().sum::<f64>() / n;
    let var = scores.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    let half = 1.96 * (var / n).sqrt();
    Row {
        method: method.name().into(),
        ways,
        shots,
        accuracy: mean,
        interval: [mean - half, mean + half],
        episodes: scores.len(),
    }
}

/// The generator for evaluation episode `i` of (`ways`, `shots`): the same for every method.
fn episode_rng(cfg: &EvalConfig, ways: usize, shots: usize, i: usize) -> StdRng {
    StdRng::seed_from_u64(cfg.seed ^ ((ways as u64) << 40) ^ ((shots as u64) << 32) ^ i as u64)
}

/// Trains and scores every method of `cfg` on `data`; `progress` hears what starts.
pub fn run(cfg: &BenchConfig, data: &Dataset, progress: &(dyn Fn(&str) + Sync)) -> Vec<Row> {
    cfg.methods
        .iter()
        .flat_map(|&m| run_method(cfg, data, m, progress))
        .collect()
}

/// One method's rows: for each number of ways, a model trained on `ways`-way episodes of the
/// background classes (with their rotations), scored on every number of shots.
pub fn run_method(cfg: &BenchConfig, data: &Dataset, method: Method, progress: &(dyn Fn(&str) + Sync)) -> Vec<Row> {
    assert_eq!(
        cfg.net.size, data.background.size,
        "the network's input size is the images'"
    );
    let background = if cfg.rotations && method != Method::PixelNn {
        data.background.with_rotations()
    } else {
        data.background.clone()
    };
    let test = &data.evaluation;
    let e = &cfg.eval;
    let t = &cfg.train;
    let mut rows = Vec::new();
    for &ways in &e.ways {
        let mut rng = StdRng::seed_from_u64(cfg.seed);
        if method != Method::PixelNn {
            progress(&format!("training {} on {ways}-way episodes", method.name()));
        }
        let score: Box<dyn Fn(&Episode) -> f64 + Sync> = match method {
            Method::PixelNn => Box::new(|ep| pixel_nn(test, ep)),
            Method::Matching => {
                let mut m = Matching::new(cfg.net, t.fce_steps, &mut rng);
                m.train(&background, ways, t, &mut rng);
                Box::new(move |ep| m.score(test, ep))
            }
            Method::Maml => {
                let mut m = Maml::new(cfg.net, ways, &mut rng);
                m.train(&background, t, &mut rng);
                Box::new(move |ep| m.score(test, ep, t))
            }
            Method::Lrre => {
                let mut m = Lrre::new(cfg.net, t, &mut rng);
                m.train(&background, ways, t, &mut rng);
                rows.extend(score_lrre(&m, test, ways, e, progress));
                continue;
            }
        };
        for &shots in &e.shots {
            progress(&format!("scoring {} on {ways}-way {shots}-shot", method.name()));
            let scores: Vec<f64> = (0..e.episodes)
                .into_par_iter()
                .map(|i| {
                    score(&Episode::sample(
                        test,
                        ways,
                        shots,
                        e.queries,
                        &mut episode_rng(e, ways, shots, i),
                    ))
                })
                .collect();
            rows.push(row(method, ways, shots, &scores));
        }
    }
    rows
}

/// LRRE's per-shot online protocol: each evaluation episode presents every class
/// max(shots) + 1 times; the s-shot accuracy is that on the presentations after s earlier ones.
fn score_lrre(m: &Lrre, test: &Split, ways: usize, e: &EvalConfig, progress: &(dyn Fn(&str) + Sync)) -> Vec<Row> {
    let rounds = e.shots.iter().max().map_or(1, |s| s + 1);
    progress(&format!(
        "scoring lrre on {ways}-way online episodes of {rounds} rounds"
    ));
    let per_episode: Vec<Vec<f64>> = (0..e.episodes)
        .into_par_iter()
        .map(|i| {
            let mut rng = episode_rng(e, ways, 0, i);
            let r = online_rounds(test, ways, rounds, &mut rng);
            m.score_rounds(test, &r, &mut rng)
        })
        .collect();
    e.shots
        .iter()
        .map(|&s| {
            let scores: Vec<f64> = per_episode.iter().map(|r| r[s]).collect();
            row(Method::Lrre, ways, s, &scores)
        })
        .collect()
}

/// The data a config names: Omniglot's folder layout or the generated glyphs.
pub fn data(cfg: &BenchConfig) -> Result<Dataset, crate::omniglot::OmniglotError> {
    match &cfg.omniglot {
        Some(root) => crate::omniglot::load(root, cfg.net.size),
        None => Ok(crate::glyphs::generate(&cfg.glyphs)),
    }
}
