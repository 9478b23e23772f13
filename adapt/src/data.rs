//! Transitions stored per path (rollout), windows of M past and K future transitions (thesis
//! eq. 15–16), and normalization statistics over the whole aggregate.

use dynamics::{Normalizer, Tensor};
use rand::Rng;

/// One rollout: observations s_0..s_T and actions a_0..a_{T−1}, row-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Path {
    pub obs: Vec<f64>,
    pub act: Vec<f64>,
}

impl Path {
    pub fn len(&self, act_dim: usize) -> usize {
        self.act.len() / act_dim
    }

    /// Transitions `start..start + n` as a batch.
    pub fn transitions(&self, start: usize, n: usize, obs_dim: usize, act_dim: usize) -> Batch {
        let (o, a) = (obs_dim, act_dim);
        Batch {
            s: self.obs[start * o..(start + n) * o].to_vec(),
            a: self.act[start * a..(start + n) * a].to_vec(),
            next: self.obs[(start + 1) * o..(start + n + 1) * o].to_vec(),
        }
    }
}

/// Rows of transitions (s, a, s′), row-major.
#[derive(Clone, Debug, Default)]
pub struct Batch {
    pub s: Vec<f64>,
    pub a: Vec<f64>,
    pub next: Vec<f64>,
}

impl Batch {
    pub fn rows(&self, obs_dim: usize) -> usize {
        self.s.len() / obs_dim
    }

    fn append(&mut self, other: Batch) {
        self.s.extend(other.s);
        self.a.extend(other.a);
        self.next.extend(other.next);
    }
}

/// An index drawn with probability proportional to its weight (the weights non-negative, their
/// sum positive).
fn draw(weights: impl Iterator<Item = f64> + Clone, rng: &mut impl Rng) -> usize {
    let mut u = rng.random::<f64>() * weights.clone().sum::<f64>();
    let mut last = 0;
    for (i, w) in weights.enumerate() {
        if w > 0.0 {
            last = i;
            if u < w {
                return i;
            }
            u -= w;
        }
    }
    last
}

/// Normalization of model inputs and targets: observations, actions and state deltas.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Norms {
    pub obs: Normalizer,
    pub act: Normalizer,
    pub delta: Normalizer,
}

#[derive(Clone, Debug)]
pub struct Dataset {
    pub obs_dim: usize,
    pub act_dim: usize,
    pub paths: Vec<Path>,
}

impl Dataset {
    pub fn new(obs_dim: usize, act_dim: usize) -> Self {
        Self {
            obs_dim,
            act_dim,
            paths: vec![],
        }
    }

    pub fn push(&mut self, path: Path) {
        assert_eq!(
            path.obs.len(),
            (path.len(self.act_dim) + 1) * self.obs_dim,
            "path: T + 1 observations"
        );
        self.paths.push(path);
    }

    pub fn transitions(&self) -> usize {
        self.paths.iter().map(|p| p.len(self.act_dim)).sum()
    }

    /// Transitions `start..start + n` of path `p`.
    pub fn slice(&self, p: usize, start: usize, n: usize) -> Batch {
        self.paths[p].transitions(start, n, self.obs_dim, self.act_dim)
    }

    /// Per-path draw weights for `train.recent_weight` = `w`: the newest path is drawn `w` times
    /// as often as the oldest, geometrically in between (paths are stored in collection order),
    /// so that the fit leans toward the data of the newest, most on-policy iterations. `None`
    /// (uniform draws, the thesis) for `w` ≤ 1.
    pub fn recency(&self, w: f64) -> Option<Vec<f64>> {
        if w <= 1.0 || self.paths.len() < 2 {
            return None;
        }
        let last = (self.paths.len() - 1) as f64;
        Some((0..self.paths.len()).map(|p| w.powf(p as f64 / last)).collect())
    }

    /// A window of `m` past and `k` future transitions from a drawn path (uniformly, or by
    /// `weights` from [`Dataset::recency`]) and a uniform start.
    pub fn window(&self, m: usize, k: usize, weights: Option<&[f64]>, rng: &mut impl Rng) -> Option<(Batch, Batch)> {
        let long: Vec<usize> = (0..self.paths.len())
            .filter(|&p| self.paths[p].len(self.act_dim) >= m + k)
            .collect();
        if long.is_empty() {
            return None;
        }
        let p = match weights {
            None => long[rng.random_range(0..long.len())],
            Some(w) => long[draw(long.iter().map(|&p| w[p]), rng)],
        };
        let start = rng.random_range(0..=self.paths[p].len(self.act_dim) - m - k);
        Some((self.slice(p, start, m), self.slice(p, start + m, k)))
    }

    /// `n` transitions drawn from the aggregate: uniformly, or each path's by its `weights`.
    pub fn sample(&self, n: usize, weights: Option<&[f64]>, rng: &mut impl Rng) -> Batch {
        let total = self.transitions();
        let len = |p: usize| self.paths[p].len(self.act_dim);
        // A path's share of the rows: its weight times its length, once per call.
        let by_rows: Option<Vec<f64>> = weights.map(|w| (0..self.paths.len()).map(|p| w[p] * len(p) as f64).collect());
        let mut b = Batch::default();
        for _ in 0..n {
            let (p, i) = match &by_rows {
                None => {
                    let mut i = rng.random_range(0..total);
                    let mut p = 0;
                    while i >= len(p) {
                        i -= len(p);
                        p += 1;
                    }
                    (p, i)
                }
                Some(r) => {
                    let p = draw(r.iter().copied(), rng);
                    (p, rng.random_range(0..len(p)))
                }
            };
            b.append(self.slice(p, i, 1));
        }
        b
    }

    /// The paths whose index `keep` accepts, as a dataset of their own.
    pub fn subset(&self, keep: impl Fn(usize) -> bool) -> Dataset {
        Dataset {
            paths: (0..self.paths.len())
                .filter(|&i| keep(i))
                .map(|i| self.paths[i].clone())
                .collect(),
            ..*self
        }
    }

    /// Per-dimension statistics over every transition of the aggregate (not just the newest data).
    pub fn norms(&self) -> Norms {
        let all = self.all();
        let fit = |v: &[f64], d: usize| Normalizer::fit(&Tensor::from_vec(v.to_vec(), (v.len() / d, d)));
        let delta: Vec<f64> = all.next.iter().zip(&all.s).map(|(n, s)| n - s).collect();
        Norms {
            obs: fit(&all.s, self.obs_dim),
            act: fit(&all.a, self.act_dim),
            delta: fit(&delta, self.obs_dim),
        }
    }

    fn all(&self) -> Batch {
        let mut b = Batch::default();
        for p in 0..self.paths.len() {
            b.append(self.slice(p, 0, self.paths[p].len(self.act_dim)));
        }
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// Three paths of 10, 20 and 10 transitions whose observations are their index.
    fn three_paths() -> Dataset {
        let mut data = Dataset::new(1, 1);
        for (p, len) in [10, 20, 10].into_iter().enumerate() {
            data.push(Path {
                obs: vec![p as f64; len + 1],
                act: vec![0.0; len],
            });
        }
        data
    }

    /// The share of each path among drawn rows (a row's observation names its path).
    fn shares(rows: &[f64]) -> Vec<f64> {
        (0..3)
            .map(|p| rows.iter().filter(|&&x| x == p as f64).count() as f64 / rows.len() as f64)
            .collect()
    }

    fn close(got: &[f64], want: &[f64]) -> bool {
        got.iter().zip(want).all(|(g, w)| (g - w).abs() < 0.02)
    }

    #[test]
    fn recent_weight_draws_newer_paths_more_often_geometrically() {
        let data = three_paths();
        assert!(data.recency(1.0).is_none() && data.recency(0.0).is_none());
        let w = data.recency(4.0).unwrap();
        assert_eq!(w, vec![1.0, 2.0, 4.0]);
        let mut rng = rand::rngs::StdRng::seed_from_u64(0);
        let n = 20_000;
        // Windows: a path by its weight alone (1 : 2 : 4); rows: by weight times length (10 : 40 : 40).
        let windows: Vec<f64> = (0..n)
            .map(|_| data.window(2, 2, Some(&w), &mut rng).unwrap().0.s[0])
            .collect();
        assert!(
            close(&shares(&windows), &[1.0 / 7.0, 2.0 / 7.0, 4.0 / 7.0]),
            "{:?}",
            shares(&windows)
        );
        let rows = data.sample(n, Some(&w), &mut rng).s;
        assert!(
            close(&shares(&rows), &[1.0 / 9.0, 4.0 / 9.0, 4.0 / 9.0]),
            "{:?}",
            shares(&rows)
        );
        // Uniform: windows by path, rows by length.
        let windows: Vec<f64> = (0..n)
            .map(|_| data.window(2, 2, None, &mut rng).unwrap().0.s[0])
            .collect();
        assert!(close(&shares(&windows), &[1.0 / 3.0; 3]), "{:?}", shares(&windows));
        let rows = data.sample(n, None, &mut rng).s;
        assert!(close(&shares(&rows), &[0.25, 0.5, 0.25]), "{:?}", shares(&rows));
    }
}
