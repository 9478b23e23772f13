//! Matching networks' attention (Vinyals et al. 2016): a query's class distribution is
//! ŷ = Σᵢ a(x̂, xᵢ) yᵢ over a labelled support set, with a the softmax over the support of the
//! cosine between the query's embedding f(x̂) and each support embedding g(xᵢ). The embeddings
//! are the caller's networks; trained episodically with [`loss`].

use dynamics::{Axis, Gather, Lstm, Tensor, Var};

/// The class probabilities (queries × classes) of `queries` (rows: f(x̂)) given the
/// `support` embeddings (rows: g(xᵢ)) and their labels.
pub fn attend(queries: &Var<f64>, support: &Var<f64>, labels: &[usize], classes: usize) -> Var<f64> {
    assert_eq!(labels.len(), support.shape().0, "matching: one label per support row");
    let cosines = queries
        .l2_normalize_rows(1e-12)
        .matmul_t(&support.l2_normalize_rows(1e-12), false, true);
    let one_hot = Tensor::from_fn((labels.len(), classes), |i, c| f64::from(u8::from(labels[i] == c)));
    cosines.softmax_rows().matmul(&Var::constant(one_hot))
}

/// The mean over queries of −log ŷ[label].
pub fn loss(probabilities: &Var<f64>, labels: &[usize]) -> Var<f64> {
    let (rows, classes) = probabilities.shape();
    let picked = labels
        .iter()
        .enumerate()
        .map(|(i, &l)| (i * classes + l) as u32)
        .collect();
    probabilities
        .gather(&Gather::new(picked, (rows, classes), (rows, 1)))
        .log()
        .mean()
        .neg()
}

/// Full context embeddings (Vinyals et al. 2016, appendix A), on the core's LSTM: the support
/// embeddings see the whole support set through a bidirectional LSTM, g(xᵢ) = g'(xᵢ) + →hᵢ + ←hᵢ,
/// and each query's embedding is refined by `steps` reads of the support: an LSTM whose input
/// is [f'(x̂), r] gives ĥ, h = ĥ + f'(x̂), and r = Σᵢ softmax(h·g(xᵢ)) g(xᵢ) is the next read;
/// f(x̂) is the last h. g' and f' are the caller's embeddings (`dim` long).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FullContext {
    pub dim: usize,
    /// The attention LSTM's processing steps (K).
    pub steps: usize,
}

impl FullContext {
    fn forward_lstm(&self) -> Lstm {
        Lstm::new(self.dim, self.dim, 1, self.dim)
    }

    fn read_lstm(&self) -> Lstm {
        Lstm::new(2 * self.dim, self.dim, 1, self.dim)
    }

    /// Named initial parameters: the two support LSTMs' (`fce.fwd.*`, `fce.bwd.*`), then the
    /// query's (`fce.read.*`), four tensors each.
    pub fn init(&self, rng: &mut impl rand::Rng) -> Vec<(String, Tensor<f64>)> {
        fn named(prefix: &str, lstm: Lstm, rng: &mut impl rand::Rng) -> Vec<(String, Tensor<f64>)> {
            let p = lstm.init::<f64>(rng);
            p.names
                .iter()
                .zip(p.values())
                .map(|(n, v)| (format!("fce.{prefix}.{n}"), v))
                .collect()
        }
        let mut out = named("fwd", self.forward_lstm(), rng);
        out.extend(named("bwd", self.forward_lstm(), rng));
        out.extend(named("read", self.read_lstm(), rng));
        out
    }

    /// The parameter tensors [`FullContext::init`] makes.
    pub const PARAMS: usize = 12;

    /// g(xᵢ) for the support embeddings g'(xᵢ) (rows, in the episode's order).
    pub fn support(&self, p: &[Var<f64>], embedded: &Var<f64>) -> Var<f64> {
        let n = embedded.shape().0;
        let lstm = self.forward_lstm();
        let run = |params: &[Var<f64>], order: Vec<usize>| {
            let mut state = lstm.zero_state(1);
            let mut outs = vec![None; n];
            for i in order {
                let (y, next) = lstm.step(params, &embedded.slice(Axis::Rows, i, i + 1), &state);
                outs[i] = Some(y);
                state = next;
            }
            Var::concat(
                &outs.into_iter().map(|o| o.expect("every row")).collect::<Vec<_>>(),
                Axis::Rows,
            )
        };
        let forward = run(&p[0..4], (0..n).collect());
        let backward = run(&p[4..8], (0..n).rev().collect());
        embedded.add(&forward).add(&backward)
    }

    /// f(x̂) for the query embeddings f'(x̂) (rows) against the support's g (rows).
    pub fn queries(&self, p: &[Var<f64>], embedded: &Var<f64>, support: &Var<f64>) -> Var<f64> {
        let lstm = self.read_lstm();
        let read = |h: &Var<f64>| h.matmul_t(support, false, true).softmax_rows().matmul(support);
        let mut state = lstm.zero_state(embedded.shape().0);
        let mut h = embedded.clone();
        for _ in 0..self.steps {
            let input = Var::concat(&[embedded.clone(), read(&h)], Axis::Cols);
            let (out, next) = lstm.step(&p[8..12], &input, &state);
            h = out.add(embedded);
            state = next;
        }
        h
    }
}
