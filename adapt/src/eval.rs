//! The thesis' comparison as one call: methods × test tasks × seeds. Models are trained (or reused
//! from the cache folder) with one preset per env, the MB oracle on each test task itself; every
//! rollout is seeded, so the same seed gives the same table. Returns are normalized per task as the
//! thesis does: MB oracle = 1, the worst method = 0.

use crate::closed_loop::{median, run, run_true_model, LoopConfig};
use crate::config::{Config, ConfigError, RuleKind, TrainTask};
use crate::learner::Learner;
use crate::train::{train, TrainError};
use envs::suite::{self, Group};
use envs::{EnvError, Task, TaskError};
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// A method of the comparison.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    Mb,
    MbDe,
    Gbac,
    Rbac,
    /// MB trained on the test task itself.
    MbOracle,
    /// MPC with the true MuJoCo model.
    TrueModel,
}

impl Method {
    pub const ALL: [Method; 6] = [
        Method::Mb,
        Method::MbDe,
        Method::Gbac,
        Method::Rbac,
        Method::MbOracle,
        Method::TrueModel,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Method::Mb => "mb",
            Method::MbDe => "mb-de",
            Method::Gbac => "gbac",
            Method::Rbac => "rbac",
            Method::MbOracle => "mb-oracle",
            Method::TrueModel => "true-model",
        }
    }
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Method::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| {
            let names: Vec<_> = Method::ALL.iter().map(|m| m.name()).collect();
            format!("unknown method '{s}' (one of: {})", names.join(", "))
        })
    }
}

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Train(#[from] TrainError),
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Task(#[from] TaskError),
    #[error("eval: {0}")]
    Spec(String),
}

/// A row of the comparison: a thesis test task (id = its letter) or a user's task file (id = the
/// file's name without `.toml`; its MB oracle trains on the task written inline in its config).
#[derive(Clone, Debug)]
pub struct EvalTask {
    pub id: String,
    pub task: Task,
    /// The thesis' figure group; `None` for a user's task.
    pub group: Option<Group>,
    /// The task file a user's task was read from.
    pub file: Option<PathBuf>,
}

impl EvalTask {
    pub fn builtin(id: char) -> Result<Self, EvalError> {
        let (task, group) = Task::builtin(id)
            .zip(suite::test_task(id).map(|t| t.group))
            .ok_or_else(|| EvalError::Spec(format!("no test task ({id}); `limber tasks` lists them")))?;
        Ok(Self {
            id: id.to_string(),
            task,
            group: Some(group),
            file: None,
        })
    }

    pub fn from_file(path: &Path) -> Result<Self, EvalError> {
        let id = path.file_stem().unwrap_or_default().to_string_lossy().into_owned();
        if id.chars().count() <= 1 || id.contains(['/', '\\']) {
            return Err(EvalError::Spec(format!(
                "task file {}: its name (without .toml) names the row and must be longer than one letter",
                path.display()
            )));
        }
        Ok(Self {
            id,
            task: Task::load(path)?,
            group: None,
            file: Some(path.to_path_buf()),
        })
    }

    /// "(a)" for a thesis task, the file's name for a user's.
    pub fn label(&self) -> String {
        label(&self.id)
    }

    /// What the MB oracle trains on; a thesis task by its letter, so cached models keep matching.
    fn train_task(&self) -> TrainTask {
        match (self.group, self.id.chars().next()) {
            (Some(_), Some(letter)) => TrainTask::Builtin(letter),
            _ => TrainTask::Custom(Box::new(self.task.clone())),
        }
    }
}

/// A task id as tables show it: "(a)" for a thesis task's letter, a user's task by its name.
pub fn label(id: &str) -> String {
    if id.chars().count() == 1 {
        format!("({id})")
    } else {
        id.to_string()
    }
}

/// One (task, method) cell of the table.
#[derive(Clone, Debug, Serialize)]
pub struct Cell {
    pub task: String,
    pub env: String,
    /// The thesis' figure group (`None`: a user's task).
    pub group: Option<Group>,
    pub method: Method,
    pub returns: Vec<f64>,
    pub mean: f64,
    /// Half-width of the 95% confidence interval of the mean (Student's t over the seeds).
    pub ci95: f64,
    /// Median over seeds of each rollout's median K-step error before and after adaptation.
    pub pre_error: Option<f64>,
    pub post_error: Option<f64>,
    /// (mean − worst method's mean) / (MB oracle's mean − worst), if the oracle ran.
    pub normalized: Option<f64>,
}

pub struct EvalSpec {
    /// The preset every model is trained with (its `env` and `rule` are set per model).
    pub config: Config,
    /// Where the config came from (a preset's name or a file), for the report.
    pub source: String,
    pub tasks: Vec<EvalTask>,
    pub methods: Vec<Method>,
    pub seeds: usize,
    /// Where trained models are cached (`models/…`).
    pub dir: PathBuf,
}

/// Trains (or loads, when the cache holds a finished run of the same config) one model.
fn model(cfg: &Config, dir: &Path) -> Result<Learner, EvalError> {
    let text = cfg.to_toml();
    // The values a model was trained with, whatever else the stored file says.
    let stale = std::fs::read_to_string(dir.join("config.toml"))
        .ok()
        .and_then(|t| Config::from_toml(&t, "cached config").ok())
        .is_none_or(|stored| stored.to_toml() != text);
    if stale {
        let _ = std::fs::remove_dir_all(dir);
    }
    // Resumes a model whose training was killed; a fresh one writes its config.toml.
    Ok(train(cfg, dir, true, &mut |_, _| {}, |_| {})?)
}

/// What one (task, method, seed) rollout gave.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
struct Outcome {
    ret: f64,
    pre: Option<f64>,
    post: Option<f64>,
}

/// The hash a cached outcome carries over its key and value (`---\nxxh3:…` after them).
fn checksum(key: &str, value: &str) -> String {
    format!(
        "xxh3:{:016x}",
        xxhash_rust::xxh3::xxh3_64(format!("{key}\n---\n{value}").as_bytes())
    )
}

impl Outcome {
    /// The outcome stored at `path` for the same `key` (config and loop settings), if any; a file
    /// whose checksum does not match is an error naming it. `Ok(Some((o, false)))`: a file written
    /// before checksums existed, used unchecked.
    fn cached(path: &Path, key: &str) -> Result<Option<(Self, bool)>, EvalError> {
        let Ok(text) = std::fs::read_to_string(path) else {
            return Ok(None);
        };
        let corrupt = |what: &str| {
            EvalError::Spec(format!(
                "{} {what}: the file is corrupt; delete it to rerun that rollout",
                path.display()
            ))
        };
        let (stored_key, rest) = text.split_once("\n---\n").ok_or_else(|| corrupt("has no key"))?;
        let (value, checked) = match rest.rsplit_once("\n---\n") {
            Some((value, sum)) if sum == checksum(stored_key, value) => (value, true),
            Some(_) => return Err(corrupt("does not match its checksum")),
            None => (rest, false),
        };
        if stored_key != key {
            return Ok(None);
        }
        Ok(serde_json::from_str(value).ok().map(|o| (o, checked)))
    }

    /// Written atomically (temp file, rename), so a kill leaves either nothing or the whole file.
    fn store(&self, path: &Path, key: &str) -> Result<(), EvalError> {
        let io = |e: std::io::Error| EvalError::Spec(format!("write {}: {e}", path.display()));
        std::fs::create_dir_all(path.parent().expect("a file in a folder")).map_err(io)?;
        let tmp = path.with_extension("tmp");
        let value = serde_json::to_string(self).expect("an outcome serializes");
        let sum = checksum(key, &value);
        std::fs::write(&tmp, format!("{key}\n---\n{value}\n---\n{sum}")).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)
    }
}

/// Half-width of the 95% confidence interval of the mean of `v` (Student's t; 0 for one value).
pub fn ci95(v: &[f64]) -> f64 {
    let n = v.len();
    if n < 2 {
        return 0.0;
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    // Two-sided 97.5% quantiles of t with n − 1 degrees of freedom.
    const T: [f64; 10] = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228];
    let t = T.get(n - 2).copied().unwrap_or(1.96 + 2.4 / (n - 1) as f64);
    t * (var / n as f64).sqrt()
}

fn rule_of(method: Method) -> RuleKind {
    match method {
        Method::Mb | Method::MbDe | Method::MbOracle | Method::TrueModel => RuleKind::Mb,
        Method::Gbac => RuleKind::Gbac,
        Method::Rbac => RuleKind::Rbac,
    }
}

/// Runs the comparison; `progress(message)` is called as models are trained and cells finish.
pub fn evaluate(spec: &EvalSpec, progress: &(dyn Fn(&str) + Sync)) -> Result<Vec<Cell>, EvalError> {
    let tasks = &spec.tasks;
    if spec.methods.is_empty() || spec.seeds == 0 || tasks.is_empty() {
        return Err(EvalError::Spec("no tasks, no methods or no seeds".into()));
    }
    for (i, t) in tasks.iter().enumerate() {
        if tasks[..i].iter().any(|u| u.id == t.id) {
            return Err(EvalError::Spec(format!("task {} is listed twice", t.label())));
        }
    }
    // The config of each task's env (its `per_env` settings merged in).
    let configs: Vec<Config> = tasks
        .iter()
        .map(|t| spec.config.for_env(t.task.env, "eval config"))
        .collect::<Result<_, _>>()?;
    // Every rollout, with where its result is cached and the values it depends on.
    let jobs: Vec<(usize, Method, u64)> = (0..tasks.len())
        .flat_map(|t| {
            spec.methods
                .iter()
                .flat_map(move |&m| (0..spec.seeds as u64).map(move |s| (t, m, s)))
        })
        .collect();
    let loop_cfg =
        |t: usize, seed: u64| LoopConfig::test(&configs[t], tasks[t].task.steps(), spec.config.seed * 1000 + seed);
    let cache_of = |&(t, method, seed): &(usize, Method, u64)| {
        let task = &tasks[t];
        let loop_cfg = loop_cfg(t, seed);
        // A finished rollout is kept, so a killed eval (or one run in parts) redoes nothing.
        let path = spec
            .dir
            .join("rollouts")
            .join(format!("{}-{}-{}.json", task.id, method.name(), loop_cfg.seed));
        // MPC on the true model depends on the planner settings alone, not on any training.
        let mut key = match method {
            Method::TrueModel => format!("{:?} {:?}", task.task.schedule, loop_cfg),
            _ => format!("{}\n{:?}", configs[t].to_toml(), loop_cfg),
        };
        if let Some(mjcf) = &task.task.mjcf {
            key += &format!("\nmjcf {}", mjcf.display());
        }
        (path, key)
    };
    let caches: Vec<(PathBuf, String)> = jobs.iter().map(cache_of).collect();
    let unchecked = std::sync::atomic::AtomicUsize::new(0);
    let cached: Vec<Option<Outcome>> = caches
        .iter()
        .map(|(path, key)| {
            Ok(Outcome::cached(path, key)?.map(|(o, checked)| {
                if !checked {
                    unchecked.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                }
                o
            }))
        })
        .collect::<Result<_, EvalError>>()?;
    // Models, trained in order (training itself is parallel inside), and only those that a
    // rollout still needs: a table whose rollouts are all cached is rebuilt without any.
    let mut models: Vec<((String, Method), Learner)> = vec![];
    for (t, (task, task_cfg)) in tasks.iter().zip(&configs).enumerate() {
        for &method in &spec.methods {
            let needed = jobs
                .iter()
                .zip(&cached)
                .any(|(j, c)| j.0 == t && j.1 == method && c.is_none());
            if method == Method::TrueModel || !needed {
                continue;
            }
            let mut cfg = task_cfg.clone();
            let kind = serde_json::to_value(rule_of(method)).expect("a rule serializes");
            cfg.set("rule.kind", kind.as_str().unwrap_or_default(), "eval")?;
            let name = match method {
                Method::MbOracle => {
                    cfg.train.task = Some(task.train_task());
                    format!("oracle-{}", task.id)
                }
                _ => format!(
                    "{}-{}",
                    task.task.env,
                    serde_json::to_value(cfg.rule.kind).unwrap().as_str().unwrap_or("")
                ),
            };
            progress(&format!("model {name}"));
            let learner = model(&cfg, &spec.dir.join("models").join(name))?;
            models.push(((task.id.clone(), method), learner));
        }
    }
    let find = |id: &str, m: Method| models.iter().find(|((t, mm), _)| t == id && *mm == m).map(|(_, l)| l);
    // Every rollout not cached, in parallel.
    let outcomes: Vec<Outcome> = jobs
        .par_iter()
        .zip(&cached)
        .zip(&caches)
        .map(|((job, cached), (path, key))| -> Result<Outcome, EvalError> {
            if let Some(o) = cached {
                return Ok(o.clone());
            }
            let &(t, method, seed) = job;
            let task = &tasks[t];
            let loop_cfg = loop_cfg(t, seed);
            let mut env = task.task.env()?;
            let o = if method == Method::TrueModel {
                Outcome {
                    ret: run_true_model(&mut env, &loop_cfg)?,
                    pre: None,
                    post: None,
                }
            } else {
                let learner = find(&task.id, method).expect("trained above");
                let mut rule = learner.rule.clone();
                rule.kind = if method == Method::MbDe {
                    RuleKind::De
                } else {
                    rule.kind
                };
                let r = run(learner, &rule, &mut env, &loop_cfg, |_, _| {})?;
                Outcome {
                    ret: r.total_return,
                    pre: r.pre_error_median(),
                    post: r.post_error_median(),
                }
            };
            o.store(path, key)?;
            progress(&format!(
                "{} {} seed {}: return {:.1}",
                task.label(),
                method.name(),
                loop_cfg.seed,
                o.ret
            ));
            Ok(o)
        })
        .collect::<Result<_, _>>()?;
    let unchecked = unchecked.into_inner();
    if unchecked > 0 {
        progress(&format!(
            "warning: {unchecked} cached rollouts have no checksum (written before Limber checked its files); used unchecked"
        ));
    }
    let mut cells: Vec<Cell> = vec![];
    for (t, task) in tasks.iter().enumerate() {
        for &method in &spec.methods {
            let os: Vec<&Outcome> = jobs
                .iter()
                .zip(&outcomes)
                .filter(|((jt, jm, _), _)| *jt == t && *jm == method)
                .map(|(_, o)| o)
                .collect();
            let rs: Vec<f64> = os.iter().map(|o| o.ret).collect();
            cells.push(Cell {
                task: task.id.clone(),
                env: task.task.env.to_string(),
                group: task.group,
                method,
                mean: rs.iter().sum::<f64>() / rs.len() as f64,
                ci95: ci95(&rs),
                returns: rs,
                normalized: None,
                pre_error: median(os.iter().filter_map(|o| o.pre)),
                post_error: median(os.iter().filter_map(|o| o.post)),
            });
        }
        let row = &mut cells[t * spec.methods.len()..];
        let worst = row.iter().map(|c| c.mean).fold(f64::INFINITY, f64::min);
        if let Some(oracle) = row.iter().find(|c| c.method == Method::MbOracle).map(|c| c.mean) {
            for c in row.iter_mut() {
                c.normalized = Some(if oracle > worst {
                    (c.mean - worst) / (oracle - worst)
                } else {
                    1.0
                });
            }
        }
    }
    Ok(cells)
}

/// Median K-step errors before → after adaptation, one row per task, for the methods that adapt.
pub fn error_markdown(cells: &[Cell], methods: &[Method]) -> String {
    let adapting: Vec<Method> = methods
        .iter()
        .copied()
        .filter(|m| matches!(m, Method::MbDe | Method::Gbac | Method::Rbac))
        .collect();
    if adapting.is_empty() {
        return String::new();
    }
    let mut s = String::from("| task |");
    for m in &adapting {
        s += &format!(" {} pre → post |", m.name());
    }
    s += "\n|---|";
    s += &"---|".repeat(adapting.len());
    s += "\n";
    let mut tasks: Vec<&str> = cells.iter().map(|c| c.task.as_str()).collect();
    tasks.dedup();
    for t in tasks {
        s += &format!("| {} |", label(t));
        for m in &adapting {
            match cells.iter().find(|c| c.task == t && c.method == *m) {
                Some(Cell {
                    pre_error: Some(pre),
                    post_error: Some(post),
                    ..
                }) => {
                    let mark = if post < pre { "" } else { " ✗" };
                    s += &format!(" {pre:.4} → {post:.4}{mark} |");
                }
                _ => s += " — |",
            }
        }
        s += "\n";
    }
    s
}

/// The table as Markdown: one row per task, mean ± 95% interval (normalized) per method.
pub fn markdown(cells: &[Cell], methods: &[Method]) -> String {
    let mut s = String::from("| task | env | group |");
    for m in methods {
        s += &format!(" {} |", m.name());
    }
    s += "\n|---|---|---|";
    s += &"---|".repeat(methods.len());
    s += "\n";
    let mut tasks: Vec<&str> = cells.iter().map(|c| c.task.as_str()).collect();
    tasks.dedup();
    for t in tasks {
        let row: Vec<&Cell> = cells.iter().filter(|c| c.task == t).collect();
        let group = serde_json::to_value(row[0].group).unwrap();
        s += &format!(
            "| {} | {} | {} |",
            label(t),
            row[0].env,
            group.as_str().unwrap_or("your task").replace('_', " ")
        );
        for m in methods {
            match row.iter().find(|c| c.method == *m) {
                Some(c) => match c.normalized {
                    Some(n) => s += &format!(" {:.1} ± {:.1} ({n:.2}) |", c.mean, c.ci95),
                    None => s += &format!(" {:.1} ± {:.1} |", c.mean, c.ci95),
                },
                None => s += " — |",
            }
        }
        s += "\n";
    }
    s
}
