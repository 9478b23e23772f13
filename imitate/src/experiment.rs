//! The experiment of thesis Figure 25 as a config: datasets, every method trained at every
//! meta-training dataset size, one-shot and k-shot success on held-out tasks. Everything it makes
//! is cached in its folder (datasets, checkpoints, result rows), so a killed run re-run with the
//! same config continues where it stopped and a finished one prints its table at once.

use crate::demos::{Dataset, DemoError, Recipe};
use crate::domain::Split;
use crate::expert::ExpertConfig;
use crate::policy::{Method, PolicyConfig};
use crate::train::{self, Policy, Step, TrainConfig, TrainError};
use crate::vision::Frames;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub const QUICK: &str = include_str!("../presets/quick.toml");
pub const STANDARD: &str = include_str!("../presets/standard.toml");
pub const VISION: &str = include_str!("../presets/vision.toml");

/// Where the demonstrations come from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    /// Meta-training tasks of the largest dataset (smaller sizes are its first tasks).
    pub train_tasks: usize,
    pub demos_per_task: usize,
    /// Held-out tasks and the demonstrations each offers (the first k are a k-shot's).
    pub test_tasks: usize,
    pub test_demos: usize,
    pub seed: u64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalConfig {
    /// Meta-training dataset sizes, in tasks.
    pub sizes: Vec<usize>,
    pub methods: Vec<Method>,
    pub shots: Vec<usize>,
    /// Trials per test task.
    pub trials: usize,
    pub seed: u64,
    /// Every method reads the demonstrations and acts in this many of the arena's eight
    /// symmetries, its torques turned back and averaged ([`crate::eval::outcomes`]; 1: as given).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub views: usize,
    /// Every method is trained with this many seeds, `train.seed` and those after it, and each
    /// is evaluated on the same trials: the spread over training runs (1: `train.seed` alone).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub train_seeds: usize,
}

fn one() -> usize {
    1
}

fn is_one(n: &usize) -> bool {
    *n == 1
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImitateConfig {
    pub domain: String,
    pub data: DataConfig,
    pub expert: ExpertConfig,
    pub policy: PolicyConfig,
    pub train: TrainConfig,
    pub eval: EvalConfig,
}

#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    #[error("{source_name}: {message}")]
    Config { source_name: String, message: String },
    #[error("unknown preset '{0}' (expected quick, standard or vision)")]
    Preset(String),
    #[error(transparent)]
    Demo(#[from] DemoError),
    #[error(transparent)]
    Train(#[from] TrainError),
    #[error(transparent)]
    Mujoco(#[from] envs::mujoco::MujocoError),
    #[error(transparent)]
    Eval(#[from] crate::eval::EvalError),
    #[error(transparent)]
    Render(#[from] envs::render::RenderError),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
}

impl ImitateConfig {
    pub fn preset(name: &str) -> Result<Self, ExperimentError> {
        match name {
            "quick" => Self::from_toml(QUICK, "preset quick"),
            "standard" => Self::from_toml(STANDARD, "preset standard"),
            "vision" => Self::from_toml(VISION, "preset vision"),
            other => Err(ExperimentError::Preset(other.into())),
        }
    }

    /// Parses and checks a config; `source_name` (a path or preset) goes into every error.
    pub fn from_toml(text: &str, source_name: &str) -> Result<Self, ExperimentError> {
        let error = |message: String| ExperimentError::Config {
            source_name: source_name.into(),
            message,
        };
        let c: Self = toml::from_str(text).map_err(|e| error(e.message().to_string()))?;
        if c.domain != crate::demos::DOMAIN {
            return Err(error(format!("domain '{}' is not known (expected 'reach')", c.domain)));
        }
        let vision_ok = c.policy.vision.as_ref().is_none_or(|v| {
            v.width >= 8
                && v.height >= 8
                && v.filters >= 1
                && v.layers >= 1
                && v.kernel >= 1
                && v.stride >= 1
                && v.last_stride.is_none_or(|s| s >= 1)
                && v.renderings >= 1
        });
        let attention = c.eval.methods.contains(&Method::LstmAttention);
        if let Some(problem) = c.policy.memory.as_ref().and_then(|m| m.problem()) {
            return Err(error(problem.into()));
        }
        let checks: [(&str, bool); 12] = [
            (
                "policy.vision: width and height must be at least 8, the other sizes at least 1",
                vision_ok,
            ),
            (
                "eval.methods: lstm-attention is for state input only (policy.vision is set)",
                !(attention && c.policy.vision.is_some()),
            ),
            ("data.demos_per_task must be at least 2", c.data.demos_per_task >= 2),
            ("data.test_tasks must be at least 1", c.data.test_tasks >= 1),
            ("train.iterations must be at least 1", c.train.iterations >= 1),
            ("train.meta_batch must be at least 1", c.train.meta_batch >= 1),
            ("eval.trials must be at least 1", c.eval.trials >= 1),
            ("eval.train_seeds must be at least 1", c.eval.train_seeds >= 1),
            (
                "eval.views must be between 1 and 8 (the arena's symmetries)",
                (1..=crate::eval::SYMMETRIES).contains(&c.eval.views),
            ),
            (
                "every eval.sizes entry must be between 1 and data.train_tasks",
                !c.eval.sizes.is_empty() && c.eval.sizes.iter().all(|&s| s >= 1 && s <= c.data.train_tasks),
            ),
            (
                "every eval.shots entry must be between 1 and data.test_demos",
                !c.eval.shots.is_empty() && c.eval.shots.iter().all(|&s| s >= 1 && s <= c.data.test_demos),
            ),
            (
                "train.lr, policy.inner_lr and expert.noise must be finite and non-negative",
                [c.train.lr, c.policy.inner_lr, c.expert.noise]
                    .iter()
                    .all(|x| x.is_finite() && *x >= 0.0),
            ),
        ];
        match checks.iter().find(|(_, ok)| !ok) {
            Some((message, _)) => Err(error(message.to_string())),
            None => Ok(c),
        }
    }

    fn recipe(&self, split: Split) -> Recipe {
        let d = &self.data;
        let (tasks, demos, seed) = match split {
            Split::Train => (d.train_tasks, d.demos_per_task, d.seed),
            // Far from the seeds next to `seed`, which settings were tuned on (docs/guides/imitation.md).
            Split::Test => (d.test_tasks, d.test_demos, d.seed + 1000),
        };
        Recipe {
            split,
            seed,
            tasks,
            demos_per_task: demos,
            expert: self.expert.clone(),
        }
    }
}

/// One cell of the table (thesis Figure 25).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub method: String,
    pub shots: usize,
    /// Meta-training demonstrations (tasks × demonstrations per task).
    pub dataset_size: usize,
    pub success: f64,
    pub trials: usize,
    /// The training seed (absent in rows from before several were run: `train.seed`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub train_seed: Option<u64>,
    /// Successes per test task, in order (absent in rows from before they were kept): what
    /// intervals over tasks and training seeds are drawn from.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub task_hits: Vec<usize>,
    /// Where the row was computed ([`Experiment::ran_on`]; absent in rows from before it was
    /// recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ran_on: Option<serde_json::Value>,
}

/// Keeps a named row: reads it from the folder, or makes it and writes it there.
type RowCache<'a> =
    dyn FnMut(String, &mut dyn FnMut() -> Result<Row, ExperimentError>) -> Result<(), ExperimentError> + 'a;

/// What the experiment reports as it goes.
pub enum Progress<'a> {
    Demos {
        split: Split,
        total: usize,
    },
    Demo,
    /// Frames of a split's demonstrations being rendered (each done is a `Demo`).
    Rendering {
        split: Split,
        total: usize,
    },
    Training {
        method: Method,
        size: usize,
        iterations: usize,
    },
    /// A phase before meta-training (pose pretraining, tabulating feature points) of `total` steps.
    Phase {
        what: &'static str,
        total: usize,
    },
    Iteration(usize, f32),
    Row(&'a Row),
}

/// An experiment in a folder.
pub struct Experiment {
    pub config: ImitateConfig,
    pub dir: PathBuf,
    /// The machine and build, recorded in every row computed (the caller knows them: the binary
    /// records its commit).
    pub ran_on: Option<serde_json::Value>,
}

impl Experiment {
    /// The train and test datasets (cached in `DIR/data/`).
    pub fn datasets(&self, progress: &(dyn Fn(Progress) + Sync)) -> Result<(Dataset, Dataset), ExperimentError> {
        let dir = self.dir.join("data");
        std::fs::create_dir_all(&dir).map_err(|source| ExperimentError::Io {
            path: dir.clone(),
            source,
        })?;
        let get = |split: Split, name: &str| -> Result<Dataset, ExperimentError> {
            let recipe = self.config.recipe(split);
            progress(Progress::Demos {
                split,
                total: recipe.tasks * recipe.demos_per_task,
            });
            Ok(Dataset::cached(&dir.join(name), &recipe, |_| progress(Progress::Demo))?)
        };
        Ok((
            get(Split::Train, "train.safetensors")?,
            get(Split::Test, "test.safetensors")?,
        ))
    }

    /// The frames of `data`'s demonstrations if the policy reads images (rendered, not stored:
    /// they are a deterministic function of the dataset): training demonstrations in
    /// `policy.vision.renderings` renderings each, test demonstrations as demonstrated.
    pub fn frames(
        &self,
        data: &Dataset,
        progress: &(dyn Fn(Progress) + Sync),
    ) -> Result<Option<Frames>, ExperimentError> {
        let Some(v) = &self.config.policy.vision else {
            return Ok(None);
        };
        let split = data.recipe.split;
        progress(Progress::Rendering {
            split,
            total: data.demos.len(),
        });
        let renderings = if split == Split::Train { v.renderings } else { 1 };
        let seed = self.config.train.seed;
        let f = Frames::render(data, v, renderings, seed, || progress(Progress::Demo))?;
        Ok(Some(f))
    }

    /// The training seeds, `train.seed` first.
    pub fn train_seeds(&self) -> impl Iterator<Item = u64> {
        let first = self.config.train.seed;
        (0..self.config.eval.train_seeds as u64).map(move |i| first + i)
    }

    /// What the cached files of a training seed end with: nothing for the first (whose files
    /// predate the others), `-seed{seed}` for the others.
    fn seed_suffix(&self, seed: u64) -> String {
        match seed == self.config.train.seed {
            true => String::new(),
            false => format!("-seed{seed}"),
        }
    }

    pub fn checkpoint(&self, method: Method, size: usize, seed: u64) -> PathBuf {
        let name = format!("{method}-{size}{}.safetensors", self.seed_suffix(seed));
        self.dir.join("models").join(name)
    }

    /// `method` meta-trained with `seed` on the first `size` tasks (cached; resumed if killed).
    pub fn train(
        &self,
        method: Method,
        size: usize,
        seed: u64,
        data: &Dataset,
        frames: Option<&Frames>,
        progress: &(dyn Fn(Progress) + Sync),
    ) -> Result<Policy, ExperimentError> {
        let path = self.checkpoint(method, size, seed);
        std::fs::create_dir_all(path.parent().expect("models dir")).map_err(|source| ExperimentError::Io {
            path: path.clone(),
            source,
        })?;
        let training = || Progress::Training {
            method,
            size,
            iterations: self.config.train.iterations,
        };
        progress(training());
        // A phase's first step opens its bar; the first iteration after a phase reopens training's.
        let in_phase = std::sync::atomic::AtomicBool::new(false);
        let config = TrainConfig {
            seed,
            ..self.config.train.clone()
        };
        let (policy, _) = train::train(
            method,
            &self.config.policy,
            &config,
            &data.prefix(size),
            frames,
            &path,
            |step| {
                let (what, done, total) = match step {
                    Step::Pose { step, of, .. } => ("pose pretraining", step, of),
                    Step::Table { done, of } => ("tabulating feature points", done, of),
                    Step::Meta { iteration, loss } => {
                        if in_phase.swap(false, std::sync::atomic::Ordering::Relaxed) {
                            progress(training());
                        }
                        return progress(Progress::Iteration(iteration, loss));
                    }
                };
                if !in_phase.swap(true, std::sync::atomic::Ordering::Relaxed) || done == 1 {
                    progress(Progress::Phase { what, total });
                }
                progress(Progress::Iteration(done, 0.0));
            },
        )?;
        Ok(policy)
    }

    /// Every (method, size, shots) cell, plus the random policy's floor (method "random").
    pub fn run(&self, progress: &(dyn Fn(Progress) + Sync)) -> Result<Vec<Row>, ExperimentError> {
        let (train_data, test) = self.datasets(progress)?;
        let c = &self.config;
        let mut frames = None;
        let trials = test.tasks.len() * c.eval.trials;
        let rows_dir = self.dir.join("rows");
        std::fs::create_dir_all(&rows_dir).map_err(|source| ExperimentError::Io {
            path: rows_dir.clone(),
            source,
        })?;
        let mut rows = Vec::new();
        let mut cached = |name: String, make: &mut dyn FnMut() -> Result<Row, ExperimentError>| {
            let path = rows_dir.join(format!("{name}.json"));
            let row = match std::fs::read_to_string(&path)
                .ok()
                .and_then(|s| serde_json::from_str(&s).ok())
            {
                Some(row) => row,
                None => {
                    let row = make()?;
                    let text = serde_json::to_string(&row).expect("row serializes");
                    std::fs::write(&path, text).map_err(|source| ExperimentError::Io { path, source })?;
                    row
                }
            };
            progress(Progress::Row(&row));
            rows.push(row);
            Ok::<_, ExperimentError>(())
        };
        cached("random".into(), &mut || {
            let random = crate::eval::random_success(&test, c.eval.trials, c.eval.seed)?;
            Ok(Row {
                method: "random".into(),
                shots: 0,
                dataset_size: 0,
                success: random as f64 / trials as f64,
                trials,
                train_seed: None,
                task_hits: vec![],
                ran_on: self.ran_on.clone(),
            })
        })?;
        for seed in self.train_seeds() {
            for &size in &c.eval.sizes {
                for &method in &c.eval.methods {
                    self.cells(
                        method,
                        size,
                        seed,
                        &train_data,
                        &test,
                        &mut frames,
                        &mut cached,
                        progress,
                    )?;
                }
            }
        }
        Ok(rows)
    }

    /// The rows of `method` trained with `seed` on `size` tasks, one per shot count (`cached`
    /// keeps them; the frames are rendered and the policy trained only if a row is missing).
    #[allow(clippy::too_many_arguments)]
    fn cells(
        &self,
        method: Method,
        size: usize,
        seed: u64,
        train_data: &Dataset,
        test: &Dataset,
        frames: &mut Option<(Option<Frames>, Option<Frames>)>,
        cached: &mut RowCache,
        progress: &(dyn Fn(Progress) + Sync),
    ) -> Result<(), ExperimentError> {
        let c = &self.config;
        let trials = test.tasks.len() * c.eval.trials;
        let mut policy: Option<Policy> = None;
        for &shots in &c.eval.shots {
            cached(
                format!("{method}-{size}-{shots}{}", self.seed_suffix(seed)),
                &mut || {
                    if frames.is_none() {
                        *frames = Some((self.frames(train_data, progress)?, self.frames(test, progress)?));
                    }
                    let (train_frames, test_frames) = frames.as_ref().expect("rendered");
                    if policy.is_none() {
                        policy = Some(self.train(method, size, seed, train_data, train_frames.as_ref(), progress)?);
                    }
                    let p = policy.as_ref().expect("trained");
                    let e = &c.eval;
                    let ends = crate::eval::outcomes(p, test, test_frames.as_ref(), shots, e.views, e.trials, e.seed)?;
                    let task_hits: Vec<usize> = ends
                        .chunks(e.trials)
                        .map(|task| task.iter().filter(|o| o.reached).count())
                        .collect();
                    Ok(Row {
                        method: method.name().into(),
                        shots,
                        dataset_size: size * c.data.demos_per_task,
                        success: task_hits.iter().sum::<usize>() as f64 / trials as f64,
                        trials,
                        train_seed: Some(seed),
                        task_hits,
                        ran_on: self.ran_on.clone(),
                    })
                },
            )?;
        }
        Ok(())
    }
}

/// Which experiment a cached row belongs to is the folder's business: a changed config needs a
/// new folder. The config is written there on the first run and compared on every later one.
pub fn open(config: ImitateConfig, dir: &Path) -> Result<Experiment, ExperimentError> {
    std::fs::create_dir_all(dir).map_err(|source| ExperimentError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let path = dir.join("config.toml");
    let text = toml::to_string(&config).expect("config serializes");
    match std::fs::read_to_string(&path) {
        Ok(old) if old != text => {
            return Err(ExperimentError::Config {
                source_name: path.display().to_string(),
                message: "this folder holds an experiment with another config; use another --out".into(),
            })
        }
        Ok(_) => {}
        Err(_) => std::fs::write(&path, text).map_err(|source| ExperimentError::Io { path, source })?,
    }
    Ok(Experiment {
        config,
        dir: dir.to_path_buf(),
        ran_on: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_parse_and_bad_values_name_the_field() {
        for name in ["quick", "standard", "vision"] {
            let c = ImitateConfig::preset(name).unwrap();
            assert!(c.eval.sizes.iter().all(|&s| s <= c.data.train_tasks));
        }
        let bad = QUICK.replace("shots = [1, 5]", "shots = [1, 9]");
        let e = ImitateConfig::from_toml(&bad, "my.toml").unwrap_err().to_string();
        assert!(e.starts_with("my.toml: ") && e.contains("eval.shots"), "{e}");
        let bad = QUICK.replace("views = 8", "views = 9");
        let e = ImitateConfig::from_toml(&bad, "my.toml").unwrap_err().to_string();
        assert!(e.starts_with("my.toml: ") && e.contains("eval.views"), "{e}");
        let bad = QUICK.replace("meta_batch", "metabatch");
        let e = ImitateConfig::from_toml(&bad, "my.toml").unwrap_err().to_string();
        assert!(e.contains("metabatch"), "{e}");
    }
}
