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

    /// A window of `m` past and `k` future transitions from a uniformly drawn path and start.
    pub fn window(&self, m: usize, k: usize, rng: &mut impl Rng) -> Option<(Batch, Batch)> {
        let long: Vec<usize> = (0..self.paths.len())
            .filter(|&p| self.paths[p].len(self.act_dim) >= m + k)
            .collect();
        if long.is_empty() {
            return None;
        }
        let p = long[rng.random_range(0..long.len())];
        let start = rng.random_range(0..=self.paths[p].len(self.act_dim) - m - k);
        Some((self.slice(p, start, m), self.slice(p, start + m, k)))
    }

    /// `n` transitions drawn uniformly from the aggregate.
    pub fn sample(&self, n: usize, rng: &mut impl Rng) -> Batch {
        let total = self.transitions();
        let mut b = Batch::default();
        for _ in 0..n {
            let mut i = rng.random_range(0..total);
            let mut p = 0;
            while i >= self.paths[p].len(self.act_dim) {
                i -= self.paths[p].len(self.act_dim);
                p += 1;
            }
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
