//! The memory of "Learning to Remember Rare Events" as its reference code
//! (tensorflow/models `research/learning_to_remember_rare_events/memory.py`) defines it: N slots
//! of a key (a unit vector, not trained by gradient), a value and an age. A query q (a unit
//! vector, e.g. l2-normalised x·W) reads the k keys most similar by cosine; the output is the
//! nearest key's value. The loss, relu(s_neg − s_pos + α) − α, pulls q toward the most similar
//! key with the right value (s_pos, 0 if none is among the k) and away from the most similar
//! with a wrong one (s_neg); only q receives its gradient. The memory is then updated outside
//! the gradient: every age grows by one; if the nearest key's value is right, that key becomes
//! normalize(q + key) and its age 0; otherwise (q, value) replaces the slot with the largest
//! age + U(−8, 8).

use dynamics::{top_k_rows, Axis, Float, Gather, Tensor, Var};
use rand::Rng;

/// A slot's value: a class label, or a vector that is "right" within a tolerance.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Label(usize),
    Vector(Vec<f64>),
}

impl Value {
    /// Whether this value answers `target` (a vector: every entry within `tolerance`).
    pub fn matches(&self, target: &Value, tolerance: f64) -> bool {
        match (self, target) {
            (Value::Label(a), Value::Label(b)) => a == b,
            (Value::Vector(a), Value::Vector(b)) => {
                a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tolerance)
            }
            _ => false,
        }
    }
}

/// The memory's settings; the defaults are the reference code's.
#[derive(Clone, Copy, Debug)]
pub struct Settings {
    pub slots: usize,
    pub key_size: usize,
    /// Keys read per query (k).
    pub choose_k: usize,
    /// The loss's margin α.
    pub margin: f64,
    /// The age noise's half-width when choosing the slot to overwrite.
    pub age_noise: f64,
    /// A vector value's tolerance for being right.
    pub tolerance: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            slots: 8192,
            key_size: 128,
            choose_k: 256,
            margin: 0.1,
            age_noise: 8.0,
            tolerance: 0.0,
        }
    }
}

impl Settings {
    /// The reference code's softmax temperature over the k similarities, max(1, ln(0.2k) / α).
    pub fn temperature(&self) -> f64 {
        ((0.2 * self.choose_k as f64).ln() / self.margin).max(1.0)
    }
}

pub struct Memory {
    pub settings: Settings,
    /// Slots × key size, row-major, each row a unit vector or zero (empty).
    keys: Vec<f64>,
    /// `None`: an empty slot, never right.
    values: Vec<Option<Value>>,
    ages: Vec<f64>,
}

/// What a batch of queries read: per query, its k slots (most similar first) and the nearest
/// slot's value (the memory's answer); the loss, differentiable in the queries.
pub struct Lookup<T: Float = f64> {
    pub slots: Vec<Vec<usize>>,
    pub answers: Vec<Option<Value>>,
    pub loss: Var<T>,
}

impl Memory {
    /// An empty memory: zero keys, no values, ages 0.
    pub fn new(settings: Settings) -> Self {
        Self {
            keys: vec![0.0; settings.slots * settings.key_size],
            values: vec![None; settings.slots],
            ages: vec![0.0; settings.slots],
            settings,
        }
    }

    /// Empties every slot (the reference code does this every episode; the paper never).
    pub fn reset(&mut self) {
        *self = Self::new(self.settings);
    }

    pub fn key(&self, slot: usize) -> &[f64] {
        let d = self.settings.key_size;
        &self.keys[slot * d..(slot + 1) * d]
    }

    pub fn value(&self, slot: usize) -> Option<&Value> {
        self.values[slot].as_ref()
    }

    pub fn age(&self, slot: usize) -> f64 {
        self.ages[slot]
    }

    /// The cosine of every query (rows: unit vectors) with every key (rows × slots).
    fn similarities<T: Float>(&self, queries: &Var<T>) -> Var<T> {
        let d = queries.shape().1;
        assert_eq!(
            d, self.settings.key_size,
            "memory: a query of {d} entries, keys of {}",
            self.settings.key_size
        );
        let keys = Tensor::from_vec(self.keys.iter().map(|&k| T::c(k)).collect(), (self.settings.slots, d));
        queries.matmul_t(&Var::constant(keys), false, true)
    }

    /// Reads the memory for `queries` (rows: unit vectors) that should answer `targets`.
    pub fn lookup<T: Float>(&self, queries: &Var<T>, targets: &[Value]) -> Lookup<T> {
        let rows = queries.shape().0;
        assert_eq!(targets.len(), rows, "memory: one target per query");
        let sims = self.similarities(queries);
        let slots = top_k_rows(sims.value(), self.settings.choose_k);
        let n = self.settings.slots;
        // Per query the columns of s_pos and s_neg in `sims` (ZERO: none of the k, s = 0).
        let mut picks = vec![Gather::ZERO; 2 * rows];
        for (i, (top, target)) in slots.iter().zip(targets).enumerate() {
            let right = |s: &usize| {
                self.values[*s]
                    .as_ref()
                    .is_some_and(|v| v.matches(target, self.settings.tolerance))
            };
            if let Some(s) = top.iter().find(|s| right(s)) {
                picks[2 * i] = (i * n + s) as u32;
            }
            if let Some(s) = top.iter().find(|s| !right(s)) {
                picks[2 * i + 1] = (i * n + s) as u32;
            }
        }
        let pair = sims.gather(&Gather::new(picks, (rows, n), (rows, 2)));
        let (pos, neg) = (pair.slice(Axis::Cols, 0, 1), pair.slice(Axis::Cols, 1, 2));
        let alpha = T::c(self.settings.margin);
        let loss = neg.sub(&pos).add_scalar(alpha).relu().add_scalar(-alpha).mean();
        let answers = slots
            .iter()
            .map(|top| top.first().and_then(|&s| self.values[s].clone()))
            .collect();
        Lookup { slots, answers, loss }
    }

    /// What vector-valued slots answer `queries` (rows: unit vectors), differentiably in the
    /// queries: the values of each query's k nearest slots weighted by the softmax of their
    /// similarities times [`Settings::temperature`] (rows × `width`; an empty slot or a label
    /// reads as zeros). The nearest slot's value alone, the reference's output, has no gradient.
    pub fn read<T: Float>(&self, queries: &Var<T>, width: usize) -> Var<T> {
        let (rows, n) = (queries.shape().0, self.settings.slots);
        let sims = self.similarities(queries);
        let slots = top_k_rows(sims.value(), self.settings.choose_k);
        let k = slots.first().map_or(0, Vec::len);
        let picks = slots
            .iter()
            .enumerate()
            .flat_map(|(i, top)| top.iter().map(move |s| (i * n + s) as u32))
            .collect();
        let weights = sims
            .gather(&Gather::new(picks, (rows, n), (rows, k)))
            .mul_scalar(T::c(self.settings.temperature()))
            .softmax_rows();
        let entry = |s: usize, j: usize| match &self.values[s] {
            Some(Value::Vector(v)) => T::c(v.get(j).copied().unwrap_or(0.0)),
            _ => T::zero(),
        };
        let columns: Vec<Var<T>> = (0..width)
            .map(|j| {
                let v = Tensor::from_fn((rows, k), |i, c| entry(slots[i][c], j));
                weights.mul(&Var::constant(v)).sum_axis(Axis::Cols)
            })
            .collect();
        Var::concat(&columns, Axis::Cols)
    }

    /// The update after a lookup, outside the gradient, one query after the other.
    pub fn update<T: Float>(&mut self, queries: &Tensor<T>, targets: &[Value], rng: &mut impl Rng) {
        let d = self.settings.key_size;
        let queries: Vec<f64> = queries.data().iter().map(|q| q.f64()).collect();
        for (q, target) in queries.chunks(d).zip(targets) {
            self.ages.iter_mut().for_each(|a| *a += 1.0);
            let nearest = self.nearest(q);
            let right = self.values[nearest]
                .as_ref()
                .is_some_and(|v| v.matches(target, self.settings.tolerance));
            let keys = &mut self.keys;
            if right {
                let key = &mut keys[nearest * d..(nearest + 1) * d];
                key.iter_mut().zip(q).for_each(|(k, q)| *k += q);
                let norm = key.iter().map(|k| k * k).sum::<f64>().sqrt();
                if norm > 0.0 {
                    key.iter_mut().for_each(|k| *k /= norm);
                }
                self.ages[nearest] = 0.0;
            } else {
                let noise = self.settings.age_noise;
                let oldest = (0..self.settings.slots)
                    .map(|s| (s, self.ages[s] + rng.random_range(-noise..=noise)))
                    .fold(
                        (0, f64::NEG_INFINITY),
                        |best, (s, a)| if a > best.1 { (s, a) } else { best },
                    );
                keys[oldest.0 * d..(oldest.0 + 1) * d].copy_from_slice(q);
                self.values[oldest.0] = Some(target.clone());
                self.ages[oldest.0] = 0.0;
            }
        }
    }

    /// The slot whose key is most similar to `q` (the lower slot on ties).
    fn nearest(&self, q: &[f64]) -> usize {
        let d = self.settings.key_size;
        (0..self.settings.slots)
            .map(|s| {
                (
                    s,
                    self.keys[s * d..(s + 1) * d]
                        .iter()
                        .zip(q)
                        .map(|(k, q)| k * q)
                        .sum::<f64>(),
                )
            })
            .fold(
                (0, f64::NEG_INFINITY),
                |best, (s, sim)| if sim > best.1 { (s, sim) } else { best },
            )
            .0
    }
}
