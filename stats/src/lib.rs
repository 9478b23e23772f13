//! Results over independent runs, as Agarwal et al. (NeurIPS 2021, the `rliable` library) report
//! them: the training run is the independent unit and its evaluation episodes are repeated
//! measures of it. Scores come as `runs[i][j]` (run i, episode j) per task; a run's score is the
//! mean of its episodes. The intervals over runs are 95% percentile bootstraps, seeded, so the
//! same data give the same interval; `t_half_width` is Student's t over one run's episodes.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Serialize;

/// A point estimate with its 95% interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Interval {
    pub estimate: f64,
    pub low: f64,
    pub high: f64,
}

impl Interval {
    /// The interval mapped through the increasing affine map `x ↦ (x − a) / s` (s > 0).
    pub fn normalized(self, a: f64, s: f64) -> Self {
        let f = |x: f64| (x - a) / s;
        Self {
            estimate: f(self.estimate),
            low: f(self.low),
            high: f(self.high),
        }
    }
}

/// How many resamples a bootstrap draws, and its seed.
#[derive(Clone, Copy, Debug)]
pub struct Bootstrap {
    pub resamples: usize,
    pub seed: u64,
}

impl Default for Bootstrap {
    /// rliable's default number of resamples.
    fn default() -> Self {
        Self {
            resamples: 2000,
            seed: 0,
        }
    }
}

impl Bootstrap {
    /// The same bootstrap with its seed mixed with `name` (a task's and method's), so that each
    /// cell of a table draws its own resamples, the same ones each time.
    pub fn named(self, name: &str) -> Self {
        // FNV-1a: stable across platforms and Rust versions, unlike `DefaultHasher`.
        let h = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
        });
        Self {
            seed: self.seed ^ h,
            ..self
        }
    }

    fn rng(&self) -> StdRng {
        StdRng::seed_from_u64(self.seed)
    }

    /// The 2.5% and 97.5% percentiles of `statistic` over resamples drawn by `draw`.
    fn percentiles(&self, estimate: f64, mut draw: impl FnMut(&mut StdRng) -> f64) -> Interval {
        let mut rng = self.rng();
        let mut v: Vec<f64> = (0..self.resamples.max(1)).map(|_| draw(&mut rng)).collect();
        v.sort_by(f64::total_cmp);
        Interval {
            estimate,
            low: quantile(&v, 0.025),
            high: quantile(&v, 0.975),
        }
    }
}

/// The `q` quantile of sorted `v`, linearly interpolated (NumPy's default).
pub fn quantile(v: &[f64], q: f64) -> f64 {
    let pos = q * (v.len() - 1) as f64;
    let (i, f) = (pos.floor() as usize, pos.fract());
    match v.get(i + 1) {
        Some(next) => v[i] + f * (next - v[i]),
        None => v[i],
    }
}

pub fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Half-width of the 95% confidence interval of the mean of `v` (Student's t; 0 for one value).
pub fn t_half_width(v: &[f64]) -> f64 {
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

/// Each run's score: the mean over its episodes.
pub fn run_means(runs: &[Vec<f64>]) -> Vec<f64> {
    runs.iter().map(|r| mean(r)).collect()
}

/// The mean over runs of each run's mean over its episodes.
pub fn mean_of_runs(runs: &[Vec<f64>]) -> f64 {
    mean(&run_means(runs))
}

/// [`mean_of_runs`] with a two-level (hierarchical) bootstrap interval: resample runs with
/// replacement, then episodes within each drawn run. With one run it resamples episodes alone.
pub fn hierarchical_mean(runs: &[Vec<f64>], b: Bootstrap) -> Interval {
    assert!(
        !runs.is_empty() && runs.iter().all(|r| !r.is_empty()),
        "no runs or a run without episodes"
    );
    b.percentiles(mean_of_runs(runs), |rng| {
        let mut total = 0.0;
        for _ in 0..runs.len() {
            let run = &runs[rng.random_range(0..runs.len())];
            total += (0..run.len()).map(|_| run[rng.random_range(0..run.len())]).sum::<f64>() / run.len() as f64;
        }
        total / runs.len() as f64
    })
}

/// The interquartile mean: the mean of the middle 50% of `v` (`scipy.stats.trim_mean(v, 0.25)`:
/// ⌊n/4⌋ values cut from each end).
pub fn iqm(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let cut = s.len() / 4;
    mean(&s[cut..s.len() - cut])
}

/// Draws each task's runs with replacement, within the task (the strata are tasks).
fn resample_within(tasks: &[Vec<f64>], rng: &mut StdRng) -> Vec<Vec<f64>> {
    tasks
        .iter()
        .map(|runs| (0..runs.len()).map(|_| runs[rng.random_range(0..runs.len())]).collect())
        .collect()
}

/// The IQM of all (task, run) scores pooled (`tasks[m]`: task m's run scores), with a
/// stratified bootstrap interval.
pub fn stratified_iqm(tasks: &[Vec<f64>], b: Bootstrap) -> Interval {
    let pooled = |t: &[Vec<f64>]| iqm(&t.concat());
    b.percentiles(pooled(tasks), |rng| pooled(&resample_within(tasks, rng)))
}

/// P(X > Y) over tasks: per task the fraction of (x run, y run) pairs where x's score is higher
/// (½ for a tie; the Mann–Whitney U statistic over N·K), averaged over tasks.
pub fn p_improvement(x: &[Vec<f64>], y: &[Vec<f64>]) -> f64 {
    assert_eq!(x.len(), y.len(), "the same tasks for both methods");
    let per_task = |x: &[f64], y: &[f64]| {
        let s: f64 = x
            .iter()
            .flat_map(|a| {
                y.iter().map(move |b| match a.partial_cmp(b) {
                    Some(std::cmp::Ordering::Greater) => 1.0,
                    Some(std::cmp::Ordering::Equal) => 0.5,
                    _ => 0.0,
                })
            })
            .sum();
        s / (x.len() * y.len()) as f64
    };
    mean(&x.iter().zip(y).map(|(x, y)| per_task(x, y)).collect::<Vec<_>>())
}

/// [`p_improvement`] with a stratified bootstrap interval: both methods' runs resampled within
/// each task. "X improves on Y" is claimed when the interval's low end is above ½.
pub fn p_improvement_interval(x: &[Vec<f64>], y: &[Vec<f64>], b: Bootstrap) -> Interval {
    b.percentiles(p_improvement(x, y), |rng| {
        p_improvement(&resample_within(x, rng), &resample_within(y, rng))
    })
}

/// The performance profile: for each τ, the fraction of all (task, run) scores above τ.
pub fn performance_profile(tasks: &[Vec<f64>], taus: &[f64]) -> Vec<f64> {
    let pooled = tasks.concat();
    taus.iter()
        .map(|&t| pooled.iter().filter(|&&s| s > t).count() as f64 / pooled.len() as f64)
        .collect()
}

#[cfg(test)]
mod tests;
