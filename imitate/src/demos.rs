//! Demonstration datasets: a split's tasks, several expert demonstrations per task (each in a
//! scene of its own), generated in parallel from one seed and stored as safetensors with the
//! recipe in the header, so that the same recipe is never generated twice.

use crate::domain::{Split, Task};
use crate::expert::{demonstrate, ExpertConfig, Trajectory};
use dynamics::{Checkpoint, Tensor};
use envs::reach::{Layout, ACT_DIM, OBS_DIM, T};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The domain name datasets and checkpoints carry.
pub const DOMAIN: &str = "reach";
/// Seeds the expert may try per demonstration before the task is reported as undemonstrable.
const ATTEMPTS: u64 = 8;

/// What a dataset was generated from; equal recipes give equal datasets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recipe {
    pub split: Split,
    pub seed: u64,
    pub tasks: usize,
    pub demos_per_task: usize,
    pub expert: ExpertConfig,
}

/// Demonstrations of a list of tasks, `demos_per_task` each, in task-major order.
#[derive(Clone, Debug)]
pub struct Dataset {
    pub recipe: Recipe,
    pub tasks: Vec<Task>,
    pub demos: Vec<Trajectory>,
    /// How many expert attempts failed to reach (and were replaced by another seed).
    pub retries: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    #[error(transparent)]
    Checkpoint(#[from] dynamics::CheckpointError),
    #[error("demo file {path}: {field} {message}")]
    Field {
        path: String,
        field: &'static str,
        message: String,
    },
    #[error("the expert did not reach task {task}'s target in {ATTEMPTS} attempts (demo {demo})")]
    Undemonstrable { task: usize, demo: usize },
    #[error(transparent)]
    Mujoco(#[from] envs::mujoco::MujocoError),
}

/// The scene of demonstration `demo` of task `task` under `seed`, and the expert's seed for it.
fn scene(seed: u64, task: &Task, index: usize, demo: usize, attempt: u64) -> (Layout, u64) {
    let s = seed
        .wrapping_mul(1_000_003)
        .wrapping_add((index as u64) << 20)
        .wrapping_add((demo as u64) << 8)
        .wrapping_add(attempt);
    (task.layout(&mut StdRng::seed_from_u64(s)), s)
}

impl Dataset {
    /// Generates the recipe's demonstrations (both cores; a failed expert attempt is redrawn in
    /// a new scene).
    pub fn generate(recipe: &Recipe, progress: impl Fn(usize) + Sync) -> Result<Self, DemoError> {
        let tasks = Task::list(recipe.split, recipe.seed, recipe.tasks);
        let jobs: Vec<(usize, usize)> = (0..recipe.tasks)
            .flat_map(|t| (0..recipe.demos_per_task).map(move |d| (t, d)))
            .collect();
        let results: Vec<Result<(Trajectory, usize), DemoError>> = jobs
            .par_iter()
            .map(|&(t, d)| {
                for attempt in 0..ATTEMPTS {
                    let (layout, s) = scene(recipe.seed, &tasks[t], t, d, attempt);
                    let demo = demonstrate(&tasks[t], &layout, &recipe.expert, s)?;
                    if demo.reached(&tasks[t], &layout) {
                        progress(1);
                        return Ok((demo, attempt as usize));
                    }
                }
                Err(DemoError::Undemonstrable { task: t, demo: d })
            })
            .collect();
        let mut demos = Vec::with_capacity(jobs.len());
        let mut retries = 0;
        for r in results {
            let (demo, tries) = r?;
            demos.push(demo);
            retries += tries;
        }
        Ok(Self {
            recipe: recipe.clone(),
            tasks,
            demos,
            retries,
        })
    }

    /// The demonstrations of task `t`.
    pub fn of_task(&self, t: usize) -> &[Trajectory] {
        let k = self.recipe.demos_per_task;
        &self.demos[t * k..(t + 1) * k]
    }

    /// The first `tasks` tasks only (dataset sizes nest: a smaller size is a prefix).
    pub fn prefix(&self, tasks: usize) -> Self {
        let tasks = tasks.min(self.tasks.len());
        Self {
            recipe: Recipe {
                tasks,
                ..self.recipe.clone()
            },
            tasks: self.tasks[..tasks].to_vec(),
            demos: self.demos[..tasks * self.recipe.demos_per_task].to_vec(),
            retries: self.retries,
        }
    }

    pub fn save(&self, path: &Path) -> Result<(), DemoError> {
        let n = self.demos.len();
        let cat = |f: fn(&Trajectory) -> Vec<f32>, cols| {
            Tensor::from_vec(self.demos.iter().flat_map(f).collect(), (n * T, cols))
        };
        let tips = |d: &Trajectory| d.tips.iter().flat_map(|p| p.map(|x| x as f32)).collect();
        let checkpoint = Checkpoint::<f32>::new(&dynamics::Params::new(vec![]))
            .with_tensors([
                ("obs".to_string(), cat(|d| d.obs.clone(), OBS_DIM)),
                ("actions".to_string(), cat(|d| d.actions.clone(), ACT_DIM)),
                ("tips".to_string(), cat(tips, 2)),
            ])
            .with_meta("domain", &DOMAIN)
            .with_meta("recipe", &self.recipe)
            .with_meta("task_list", &self.tasks)
            .with_meta("retries", &self.retries)
            .with_meta("horizon", &T)
            .with_meta("obs_dim", &OBS_DIM);
        Ok(checkpoint.save(path)?)
    }

    pub fn load(path: &Path) -> Result<Self, DemoError> {
        let c = Checkpoint::<f32>::load(path)?;
        let field = |field, message: String| DemoError::Field {
            path: path.display().to_string(),
            field,
            message,
        };
        let domain: String = c.meta("domain")?;
        if domain != DOMAIN {
            return Err(field("domain", format!("is '{domain}', expected '{DOMAIN}'")));
        }
        for (key, want) in [("horizon", T), ("obs_dim", OBS_DIM)] {
            let got: usize = c.meta(key)?;
            if got != want {
                return Err(field(key, format!("is {got}, expected {want}")));
            }
        }
        let recipe: Recipe = c.meta("recipe")?;
        let tasks: Vec<Task> = c.meta("task_list")?;
        let n = tasks.len() * recipe.demos_per_task;
        if tasks.len() != recipe.tasks {
            return Err(field(
                "task_list",
                format!("has {} tasks, the recipe {}", tasks.len(), recipe.tasks),
            ));
        }
        let get = |name: &'static str, cols: usize| -> Result<Vec<f32>, DemoError> {
            let t = c.tensor(name).ok_or_else(|| field(name, "is missing".into()))?;
            if t.shape() != (n * T, cols) {
                return Err(field(
                    name,
                    format!("has shape {:?}, expected {:?}", t.shape(), (n * T, cols)),
                ));
            }
            Ok(t.to_vec())
        };
        let (obs, actions, tips) = (get("obs", OBS_DIM)?, get("actions", ACT_DIM)?, get("tips", 2)?);
        let demos = (0..n)
            .map(|i| Trajectory {
                obs: obs[i * T * OBS_DIM..(i + 1) * T * OBS_DIM].to_vec(),
                actions: actions[i * T * ACT_DIM..(i + 1) * T * ACT_DIM].to_vec(),
                tips: tips[i * T * 2..(i + 1) * T * 2]
                    .chunks_exact(2)
                    .map(|p| [p[0] as f64, p[1] as f64])
                    .collect(),
            })
            .collect();
        Ok(Self {
            recipe,
            tasks,
            demos,
            retries: c.meta("retries")?,
        })
    }

    /// The dataset at `path` if it holds `recipe`, else generated and saved there.
    pub fn cached(path: &Path, recipe: &Recipe, progress: impl Fn(usize) + Sync) -> Result<Self, DemoError> {
        if path.exists() {
            let d = Self::load(path)?;
            if &d.recipe == recipe {
                return Ok(d);
            }
        }
        let d = Self::generate(recipe, progress)?;
        d.save(path)?;
        Ok(d)
    }
}
