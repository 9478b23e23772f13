//! The table from the cached rollouts: per (task, method) the mean over training runs with its
//! interval and normalized scores, and across tasks each method's IQM and its probability of
//! improving on MB (Agarwal et al. 2021; the `stats` crate).

use super::plan::Plan;
use super::spec::{EvalError, Method};
use crate::closed_loop::median;
use crate::machine::Machine;
use envs::suite::Group;
use serde::Serialize;
use stats::{Bootstrap, Interval};
use std::collections::BTreeMap;

/// One (task, method) cell of the table.
#[derive(Clone, Debug, Serialize)]
pub struct Cell {
    pub task: String,
    pub env: String,
    /// The thesis' figure group (`None`: a user's task).
    pub group: Option<Group>,
    pub method: Method,
    /// Every rollout's return, training run after training run (each run's env seeds in order).
    pub returns: Vec<f64>,
    /// How many trained models (training seeds) the returns come from; 1 for a method that
    /// trains nothing.
    pub train_runs: usize,
    /// The training seed of each run (none for a method that trains nothing).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub train_seeds: Vec<u64>,
    /// The mean over training runs of each run's mean return over the env seeds.
    pub mean: f64,
    /// Half-width of the 95% interval of the mean over env seeds (Student's t), for a cell of
    /// one training run: it says nothing of what another training seed gives.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ci95: Option<f64>,
    /// The 95% interval of `mean`: over several training runs by a two-level bootstrap (runs,
    /// then env seeds within each), for one run `mean ∓ ci95`.
    pub low: f64,
    pub high: f64,
    /// Median over rollouts of each rollout's median K-step error before and after adaptation.
    pub pre_error: Option<f64>,
    pub post_error: Option<f64>,
    /// The thesis' normalization: (mean − worst method's mean) / (MB oracle's − worst), if the
    /// oracle ran.
    pub normalized: Option<f64>,
    /// (mean − random actions' mean) / (true model's mean − random's), with its interval, if
    /// both anchors ran (and the true model did better).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub score: Option<Interval>,
}

impl Cell {
    /// Each training run's returns over the env seeds.
    pub fn runs(&self) -> Vec<Vec<f64>> {
        self.returns
            .chunks(self.returns.len() / self.train_runs)
            .map(<[f64]>::to_vec)
            .collect()
    }

    /// Each training run's normalized score (its mean return between the anchors).
    fn run_scores(&self, anchors: (f64, f64)) -> Vec<f64> {
        stats::run_means(&self.runs())
            .into_iter()
            .map(|m| (m - anchors.0) / (anchors.1 - anchors.0))
            .collect()
    }
}

/// The bootstrap of every interval in a table, seeded: the same rollouts give the same table.
fn bootstrap(name: &str) -> Bootstrap {
    Bootstrap::default().named(name)
}

impl Plan<'_> {
    /// Where the cached rollouts ran: each machine (none: not recorded, a migrated file) and
    /// how many rollouts ran there.
    pub fn ran_on(&self) -> Result<Vec<(Option<Machine>, usize)>, EvalError> {
        let mut counts: Vec<(Option<Machine>, usize)> = vec![];
        for o in self.cached_outcomes()? {
            match counts.iter_mut().find(|(m, _)| *m == o.ran_on) {
                Some((_, n)) => *n += 1,
                None => counts.push((o.ran_on, 1)),
            }
        }
        Ok(counts)
    }

    /// The table, from the eval folder's cached rollouts (an error names the first one missing).
    pub fn cells(&self) -> Result<Vec<Cell>, EvalError> {
        let outcomes = self.outcomes()?;
        let methods = &self.spec.methods;
        let mut cells: Vec<Cell> = vec![];
        for (t, task) in self.spec.tasks.iter().enumerate() {
            for &method in methods {
                let jobs: Vec<_> = self
                    .rollouts
                    .iter()
                    .zip(&outcomes)
                    .filter(|((j, _), _)| j.task == t && j.method == method)
                    .map(|((j, _), o)| (j, o))
                    .collect();
                let returns: Vec<f64> = jobs.iter().map(|(_, o)| o.total_return).collect();
                let mut train_seeds: Vec<Option<u64>> = jobs.iter().map(|(j, _)| j.train_seed).collect();
                train_seeds.dedup();
                let train_runs = train_seeds.len();
                let train_seeds: Vec<u64> = train_seeds.into_iter().flatten().collect();
                let runs: Vec<Vec<f64>> = returns
                    .chunks(returns.len() / train_runs)
                    .map(<[f64]>::to_vec)
                    .collect();
                let (interval, half) = match train_runs {
                    1 => {
                        let (mean, half) = (stats::mean(&returns), stats::t_half_width(&returns));
                        let i = Interval {
                            estimate: mean,
                            low: mean - half,
                            high: mean + half,
                        };
                        (i, Some(half))
                    }
                    _ => {
                        let name = format!("{}/{}", task.id, method.name());
                        (stats::hierarchical_mean(&runs, bootstrap(&name)), None)
                    }
                };
                cells.push(Cell {
                    task: task.id.clone(),
                    env: task.task.env.to_string(),
                    group: task.group,
                    method,
                    mean: interval.estimate,
                    ci95: half,
                    low: interval.low,
                    high: interval.high,
                    returns,
                    train_runs,
                    train_seeds,
                    pre_error: median(jobs.iter().filter_map(|(_, o)| o.pre)),
                    post_error: median(jobs.iter().filter_map(|(_, o)| o.post)),
                    normalized: None,
                    score: None,
                });
            }
            let row = &mut cells[t * methods.len()..];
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
            if let Some((zero, one)) = anchors(&row.iter().collect::<Vec<_>>()) {
                for c in row.iter_mut() {
                    let i = Interval {
                        estimate: c.mean,
                        low: c.low,
                        high: c.high,
                    };
                    c.score = Some(i.normalized(zero, one - zero));
                }
            }
        }
        Ok(cells)
    }
}

/// A task's row's anchors: the mean returns of random actions (0) and of the true model (1).
fn anchors(row: &[&Cell]) -> Option<(f64, f64)> {
    let mean = |m: Method| row.iter().find(|c| c.method == m).map(|c| c.mean);
    let (zero, one) = (mean(Method::Random)?, mean(Method::TrueModel)?);
    (one > zero).then_some((zero, one))
}

/// A probability of improvement with its 95% interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Probability {
    pub p: f64,
    pub low: f64,
    pub high: f64,
}

/// The comparison across tasks, on normalized scores (random actions = 0, true model = 1) of each
/// training run.
#[derive(Clone, Debug, Serialize)]
pub struct Aggregate {
    /// The tasks aggregated over (those with both anchors).
    pub tasks: Vec<String>,
    /// The fewest training runs of any learned cell aggregated: with one, the intervals over
    /// runs below have nothing to resample and say nothing.
    pub train_runs: usize,
    /// Per method, the interquartile mean of all (task, training run) scores, with a stratified
    /// bootstrap interval (runs resampled within each task).
    pub iqm: BTreeMap<String, Interval>,
    /// Per adapting method, P(method > MB): the chance that a training run of it scores above
    /// one of MB on a task, averaged over tasks, with a stratified bootstrap interval.
    pub p_improvement: BTreeMap<String, Probability>,
    /// The same per task (task id → method → P), for claims about one task.
    pub p_improvement_per_task: BTreeMap<String, BTreeMap<String, Probability>>,
    /// What all of it is computed from: per method, per task (in `tasks`' order) each training
    /// run's normalized score.
    pub run_scores: BTreeMap<String, Vec<Vec<f64>>>,
}

/// The aggregate of `cells` (as [`Plan::cells`] gives them), if some task has both anchors.
pub fn aggregate(cells: &[Cell]) -> Option<Aggregate> {
    let mut tasks: Vec<&str> = cells.iter().map(|c| c.task.as_str()).collect();
    tasks.dedup();
    let rows: Vec<(&str, Vec<&Cell>, (f64, f64))> = tasks
        .into_iter()
        .filter_map(|t| {
            let row: Vec<&Cell> = cells.iter().filter(|c| c.task == t).collect();
            anchors(&row).map(|a| (t, row, a))
        })
        .collect();
    if rows.is_empty() {
        return None;
    }
    // Per method, each task's run scores, for the methods present on every aggregated task.
    let scores = |m: Method| -> Option<Vec<Vec<f64>>> {
        rows.iter()
            .map(|(_, row, a)| row.iter().find(|c| c.method == m).map(|c| c.run_scores(*a)))
            .collect()
    };
    let mut iqm = BTreeMap::new();
    let mut run_scores = BTreeMap::new();
    let mut p_improvement = BTreeMap::new();
    let mut p_improvement_per_task: BTreeMap<String, BTreeMap<String, Probability>> = BTreeMap::new();
    let probability = |i: Interval| Probability {
        p: i.estimate,
        low: i.low,
        high: i.high,
    };
    let mb = scores(Method::Mb);
    for m in Method::ALL.into_iter().filter(|m| *m != Method::Random) {
        let Some(s) = scores(m) else { continue };
        iqm.insert(
            m.name().to_string(),
            stats::stratified_iqm(&s, bootstrap(&format!("iqm/{}", m.name()))),
        );
        run_scores.insert(m.name().to_string(), s.clone());
        if let (Some(mb), true) = (&mb, matches!(m, Method::MbDe | Method::Gbac | Method::Rbac)) {
            let i = stats::p_improvement_interval(&s, mb, bootstrap(&format!("p/{}", m.name())));
            p_improvement.insert(m.name().to_string(), probability(i));
            for (((task, _, _), x), y) in rows.iter().zip(&s).zip(mb) {
                let b = bootstrap(&format!("p/{}/{task}", m.name()));
                let i = stats::p_improvement_interval(std::slice::from_ref(x), std::slice::from_ref(y), b);
                p_improvement_per_task
                    .entry(task.to_string())
                    .or_default()
                    .insert(m.name().to_string(), probability(i));
            }
        }
    }
    let train_runs = rows
        .iter()
        .flat_map(|(_, row, _)| row.iter().filter(|c| c.method.trains()).map(|c| c.train_runs))
        .min()
        .unwrap_or(1);
    Some(Aggregate {
        tasks: rows.iter().map(|(t, _, _)| t.to_string()).collect(),
        train_runs,
        iqm,
        p_improvement,
        p_improvement_per_task,
        run_scores,
    })
}
