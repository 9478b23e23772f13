//! The thesis' comparison as one call: methods × test tasks × seeds. Models are trained (or reused
//! from the cache folder) with one preset per env, the MB oracle on each test task itself; every
//! rollout is seeded, so the same seed gives the same table. Returns are normalized per task as the
//! thesis does: MB oracle = 1, the worst method = 0.

use crate::closed_loop::{run, run_true_model, LoopConfig};
use crate::config::{Config, RuleKind};
use crate::learner::Learner;
use crate::train::{train, TrainError};
use envs::suite::{self, Group, TestTask};
use envs::{Env, EnvError};
use mpc::CommandFilter;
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
    #[error("eval: {0}")]
    Spec(String),
}

/// One (task, method) cell of the table.
#[derive(Clone, Debug, Serialize)]
pub struct Cell {
    pub task: char,
    pub env: String,
    pub group: Group,
    pub method: Method,
    pub returns: Vec<f64>,
    pub mean: f64,
    /// (mean − worst method's mean) / (MB oracle's mean − worst), if the oracle ran.
    pub normalized: Option<f64>,
}

pub struct EvalSpec {
    /// The preset every model is trained with (its `env` and `rule` are set per model).
    pub config: Config,
    pub tasks: Vec<char>,
    pub methods: Vec<Method>,
    pub seeds: usize,
    /// Where trained models are cached (`models/…`).
    pub dir: PathBuf,
}

/// Trains (or loads, when the cache holds a finished run of the same config) one model.
fn model(cfg: &Config, dir: &Path) -> Result<Learner, EvalError> {
    let text = cfg.to_toml();
    let stale = std::fs::read_to_string(dir.join("config.toml"))
        .map(|t| t != text)
        .unwrap_or(true);
    if stale {
        let _ = std::fs::remove_dir_all(dir);
        std::fs::create_dir_all(dir).map_err(|e| EvalError::Spec(format!("create {}: {e}", dir.display())))?;
        std::fs::write(dir.join("config.toml"), &text)
            .map_err(|e| EvalError::Spec(format!("write {}: {e}", dir.display())))?;
    }
    Ok(train(cfg, dir, true, &mut |_, _, _| {}, |_| {})?)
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
    let tasks: Vec<TestTask> = spec
        .tasks
        .iter()
        .map(|&id| {
            suite::test_task(id)
                .ok_or_else(|| EvalError::Spec(format!("no test task ({id}); `limber tasks` lists them")))
        })
        .collect::<Result<_, _>>()?;
    if spec.methods.is_empty() || spec.seeds == 0 {
        return Err(EvalError::Spec("no methods or no seeds".into()));
    }
    // Models, trained in order (training itself is parallel inside).
    let mut models: Vec<((char, Method), Learner)> = vec![];
    for task in &tasks {
        for &method in &spec.methods {
            if method == Method::TrueModel {
                continue;
            }
            let mut cfg = spec.config.clone();
            cfg.env = task.env;
            cfg.rule.kind = rule_of(method);
            let name = match method {
                Method::MbOracle => {
                    cfg.train.task = Some(task.id);
                    format!("oracle-{}", task.id)
                }
                _ => format!(
                    "{}-{}",
                    task.env,
                    serde_json::to_value(cfg.rule.kind).unwrap().as_str().unwrap_or("")
                ),
            };
            progress(&format!("model {name}"));
            let learner = model(&cfg, &spec.dir.join("models").join(name))?;
            models.push(((task.id, method), learner));
        }
    }
    let find = |id: char, m: Method| models.iter().find(|((t, mm), _)| *t == id && *mm == m).map(|(_, l)| l);
    // Every rollout, in parallel.
    let jobs: Vec<(usize, Method, u64)> = (0..tasks.len())
        .flat_map(|t| {
            spec.methods
                .iter()
                .flat_map(move |&m| (0..spec.seeds as u64).map(move |s| (t, m, s)))
        })
        .collect();
    let returns: Vec<f64> = jobs
        .par_iter()
        .map(|&(t, method, seed)| -> Result<f64, EvalError> {
            let task = &tasks[t];
            let mut env = Env::new(task.env)?;
            env.set_schedule(task.schedule.clone());
            let cfg = &spec.config;
            let seed = spec.config.seed * 1000 + seed;
            let r = if method == Method::TrueModel {
                run_true_model(&mut env, task.horizon, cfg.mpc.candidates, cfg.mpc.horizon, seed)?
            } else {
                let learner = find(task.id, method).expect("trained above");
                let mut rule = learner.rule.clone();
                rule.kind = if method == Method::MbDe {
                    RuleKind::De
                } else {
                    rule.kind
                };
                let loop_cfg = LoopConfig::new(cfg, task.horizon, 0, seed);
                let mut filter = CommandFilter::pass_through(env.act_dim());
                run(learner, &rule, &mut env, &loop_cfg, &mut filter, |_| {})?.total_return
            };
            progress(&format!("({}) {} seed {seed}: return {r:.1}", task.id, method.name()));
            Ok(r)
        })
        .collect::<Result<_, _>>()?;
    let mut cells: Vec<Cell> = vec![];
    for (t, task) in tasks.iter().enumerate() {
        for &method in &spec.methods {
            let rs: Vec<f64> = jobs
                .iter()
                .zip(&returns)
                .filter(|((jt, jm, _), _)| *jt == t && *jm == method)
                .map(|(_, r)| *r)
                .collect();
            cells.push(Cell {
                task: task.id,
                env: task.env.to_string(),
                group: task.group,
                method,
                mean: rs.iter().sum::<f64>() / rs.len() as f64,
                returns: rs,
                normalized: None,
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

/// The table as Markdown: one row per task, mean (normalized) per method.
pub fn markdown(cells: &[Cell], methods: &[Method]) -> String {
    let mut s = String::from("| task | env | group |");
    for m in methods {
        s += &format!(" {} |", m.name());
    }
    s += "\n|---|---|---|";
    s += &"---|".repeat(methods.len());
    s += "\n";
    let mut tasks: Vec<char> = cells.iter().map(|c| c.task).collect();
    tasks.dedup();
    for t in tasks {
        let row: Vec<&Cell> = cells.iter().filter(|c| c.task == t).collect();
        let group = serde_json::to_value(row[0].group).unwrap();
        s += &format!(
            "| ({t}) | {} | {} |",
            row[0].env,
            group.as_str().unwrap_or("").replace('_', " ")
        );
        for m in methods {
            match row.iter().find(|c| c.method == *m) {
                Some(c) => match c.normalized {
                    Some(n) => s += &format!(" {:.1} ({n:.2}) |", c.mean),
                    None => s += &format!(" {:.1} |", c.mean),
                },
                None => s += " — |",
            }
        }
        s += "\n";
    }
    s
}
