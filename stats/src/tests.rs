use super::*;
use rand_distr::{Distribution, Normal};

#[test]
fn iqm_cuts_a_quarter_from_each_end_as_scipy_does() {
    // scipy.stats.trim_mean(v, 0.25) on each.
    assert_eq!(iqm(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]), 4.5);
    assert_eq!(iqm(&[100.0, 2.0, 3.0, 1.0]), 2.5);
    assert!((iqm(&[5.0, 1.0, 4.0, 2.0, 100.0]) - 11.0 / 3.0).abs() < 1e-12);
    assert_eq!(iqm(&[7.0, 9.0, 8.0]), 8.0);
}

#[test]
fn probability_of_improvement_counts_pairs_per_task_then_averages_tasks() {
    // Task 1: (3, 4) lower, (5, 4) higher: 1/2. Task 2: (1, 2) 0, (1, 0) 1, (2, 2) ½, (2, 0) 1: 5/8.
    let x = vec![vec![3.0, 5.0], vec![1.0, 2.0]];
    let y = vec![vec![4.0], vec![2.0, 0.0]];
    assert_eq!(p_improvement(&x, &y), (0.5 + 0.625) / 2.0);
    assert_eq!(p_improvement(&y, &x), 1.0 - (0.5 + 0.625) / 2.0);
    assert_eq!(p_improvement(&x, &x), 0.5);
}

#[test]
fn the_performance_profile_is_the_fraction_of_scores_above_each_threshold() {
    let tasks = vec![vec![0.1, 0.5], vec![0.9, 1.2]];
    assert_eq!(
        performance_profile(&tasks, &[0.0, 0.5, 1.0, 2.0]),
        [1.0, 0.5, 0.25, 0.0]
    );
}

#[test]
fn quantiles_interpolate_as_numpy_does() {
    let v = [1.0, 2.0, 4.0, 8.0];
    // numpy.quantile(v, [0, 0.025, 0.5, 0.975, 1])
    for (q, want) in [(0.0, 1.0), (0.025, 1.075), (0.5, 3.0), (0.975, 7.7), (1.0, 8.0)] {
        assert!((quantile(&v, q) - want).abs() < 1e-12, "{q}");
    }
}

#[test]
fn the_mean_of_runs_weighs_each_run_alike_whatever_its_episodes() {
    let runs = vec![vec![1.0], vec![2.0, 4.0, 6.0]];
    assert_eq!(mean_of_runs(&runs), 2.5);
    let i = hierarchical_mean(&runs, Bootstrap::default());
    assert_eq!(i.estimate, 2.5);
    assert!(i.low >= 1.0 && i.high <= 6.0 && i.low < i.high, "{i:?}");
    // Nothing varies: the interval is the point.
    let same = hierarchical_mean(&[vec![3.0, 3.0], vec![3.0, 3.0]], Bootstrap::default());
    assert_eq!((same.low, same.high), (3.0, 3.0));
}

#[test]
fn the_bootstrap_is_seeded_and_each_name_draws_its_own() {
    let runs = vec![vec![1.13, 5.71, 2.29], vec![8.37, 3.41, 4.53], vec![0.67, 9.79, 6.83]];
    let b = Bootstrap::default();
    assert_eq!(hierarchical_mean(&runs, b), hierarchical_mean(&runs, b));
    assert_eq!(
        hierarchical_mean(&runs, b.named("a/gbac")),
        hierarchical_mean(&runs, b.named("a/gbac"))
    );
    assert_ne!(
        hierarchical_mean(&runs, b.named("a/gbac")),
        hierarchical_mean(&runs, b.named("a/mb"))
    );
}

/// Over many synthetic experiments (run effects and episode noise both normal), the fraction of
/// intervals that hold the true mean.
fn coverage(
    experiments: usize,
    runs: usize,
    episodes: usize,
    interval: impl Fn(&[Vec<f64>], Bootstrap) -> Interval,
) -> f64 {
    let mut rng = StdRng::seed_from_u64(7);
    let (run_effect, noise) = (Normal::new(0.0, 1.0).unwrap(), Normal::new(0.0, 1.0).unwrap());
    let mut hits = 0;
    for e in 0..experiments {
        let data: Vec<Vec<f64>> = (0..runs)
            .map(|_| {
                let b = run_effect.sample(&mut rng);
                (0..episodes).map(|_| b + noise.sample(&mut rng)).collect()
            })
            .collect();
        let b = Bootstrap {
            resamples: 1000,
            seed: e as u64,
        };
        let i = interval(&data, b);
        hits += (i.low <= 0.0 && 0.0 <= i.high) as usize;
    }
    hits as f64 / experiments as f64
}

#[test]
fn the_hierarchical_interval_covers_the_true_mean_about_95_percent_of_the_time() {
    // The two-level bootstrap counts the episode noise twice (once in the runs' spread, once
    // again within each run), which makes up for the percentile bootstrap's narrowness with few
    // runs.
    let c = coverage(1000, 20, 5, hierarchical_mean);
    assert!((0.92..=0.98).contains(&c), "coverage {c}");
}

#[test]
fn an_interval_over_episodes_alone_misses_the_spread_of_runs() {
    // The flaw of a table whose intervals are over one model's env seeds: pooling episodes as if
    // they were independent runs covers the true mean far less often than 95%.
    let pooled = |runs: &[Vec<f64>], b: Bootstrap| hierarchical_mean(&[runs.concat()], b);
    let c = coverage(1000, 20, 5, pooled);
    assert!(c < 0.85, "coverage {c}");
}

#[test]
fn the_stratified_intervals_cover_the_true_iqm_and_probability_about_95_percent_of_the_time() {
    // Three tasks of 20 runs each, scores normal around a task's own level: the pooled IQM's true
    // value is the IQM of the mixture (computed from a large sample); two identical methods
    // have P(X > Y) = ½.
    let levels = [0.2, 0.5, 0.9];
    let normal = Normal::new(0.0, 0.2).unwrap();
    let mut rng = StdRng::seed_from_u64(11);
    let mut draw = |n: usize| -> Vec<Vec<f64>> {
        levels
            .iter()
            .map(|l| (0..n).map(|_| l + normal.sample(&mut rng)).collect())
            .collect()
    };
    let truth = iqm(&draw(200_000).concat());
    let (mut iqm_hits, mut p_hits) = (0, 0);
    let experiments = 1000;
    for e in 0..experiments {
        let b = Bootstrap {
            resamples: 1000,
            seed: e,
        };
        let (x, y) = (draw(20), draw(20));
        let i = stratified_iqm(&x, b);
        iqm_hits += (i.low <= truth && truth <= i.high) as usize;
        let p = p_improvement_interval(&x, &y, b);
        p_hits += (p.low <= 0.5 && 0.5 <= p.high) as usize;
    }
    for (what, hits) in [("IQM", iqm_hits), ("P(X > Y)", p_hits)] {
        let c = hits as f64 / experiments as f64;
        assert!((0.92..=0.98).contains(&c), "{what} coverage {c}");
    }
}
