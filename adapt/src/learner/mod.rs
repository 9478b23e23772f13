//! The learned dynamics model and its training: an MLP on normalized (s, a) predicting the
//! normalized Δs, fitted by plain regression (MB, MB+DE) or by GBAC's meta-objective, adapted
//! online by the update rule, and saved as a safetensors checkpoint with everything needed to
//! resume (normalizers, Adam moments, config).

use crate::config::{Config, RuleConfig, RuleKind};
use crate::data::{Batch, Dataset, Norms};
use crate::model::{LstmDynamics, MlpDynamics, Planning, Scaling};
use dynamics::checkpoint::{Checkpoint, CheckpointError};
use dynamics::infer::Precision;
use dynamics::meta::{adapt_from, meta_gradient_from, Order, Window};
use dynamics::optim::{clip_by_global_norm, Adam};
use dynamics::{Axis, Lstm, Mlp, Normalizer, Params, Tensor, Var};
use envs::EnvKind;
use rand::Rng;
use std::path::Path;
use std::sync::Arc;

/// What a checkpoint must agree with to be loaded for a run.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Architecture {
    pub env: EnvKind,
    pub obs: usize,
    pub act: usize,
    pub hidden: Vec<usize>,
    /// An LSTM (RBAC) with `hidden.len()` layers of `hidden[0]` units instead of an MLP.
    #[serde(default)]
    pub recurrent: bool,
    /// Observation dimensions the model does not see as inputs (their normalized input is 0);
    /// it still predicts their change. For absolute positions (`model.blind`), which a good
    /// policy drives far outside the range the training data covered.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub blind: Vec<usize>,
    /// Entries of the learned context input (`rule.context`; the MLP's last parameter).
    #[serde(default, skip_serializing_if = "crate::config::is_default")]
    pub context: usize,
}

/// The network: an MLP (MB, MB+DE, GBAC) or an LSTM (RBAC).
pub enum Net {
    Mlp(Mlp),
    Lstm(Lstm),
}

impl Net {
    fn new(arch: &Architecture) -> Self {
        let inputs = arch.obs + arch.act;
        if arch.recurrent {
            Net::Lstm(Lstm::new(inputs, arch.hidden[0], arch.hidden.len(), arch.obs))
        } else {
            Net::Mlp(Mlp::new(inputs, &arch.hidden, arch.obs).with_bias_transform(arch.context))
        }
    }

    fn param_shapes(&self) -> Vec<(String, dynamics::Shape)> {
        match self {
            Net::Mlp(m) => m.param_shapes(),
            Net::Lstm(l) => l.param_shapes(),
        }
    }

    fn init(&self, rng: &mut impl Rng) -> Params<f32> {
        match self {
            Net::Mlp(m) => m.init(rng),
            Net::Lstm(l) => l.init(rng),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("checkpoint {path}: it is for {found}, this run needs {expected}")]
    Mismatch {
        path: String,
        expected: String,
        found: String,
    },
}

pub struct Learner {
    pub arch: Architecture,
    pub net: Net,
    pub params: Params<f32>,
    /// Learned per-parameter inner step sizes ψ (GBAC with `learn_step_sizes`), and their Adam.
    pub psi: Option<(Params<f32>, Adam<f32>)>,
    pub norms: Norms,
    pub adam: Adam<f32>,
    /// The rule the model was trained for (and adapts with by default).
    pub rule: RuleConfig,
}

/// Transitions a validation loss is computed over.
const VALIDATION_ROWS: usize = 4096;

/// What one round of fitting did.
#[derive(Clone, Copy, Debug)]
pub struct FitReport {
    /// Mean training loss of the last epoch (post-update loss for GBAC), normalized units.
    pub loss: f32,
    /// Loss on the validation paths after fitting (the best epoch's with early stopping).
    pub validation: Option<f32>,
    /// Epochs run (fewer than `train.epochs` when early stopping ended the round).
    pub epochs: usize,
}

/// Rows of normalized model inputs and targets.
pub type Xy = (Var<f32>, Var<f32>);

impl Learner {
    pub fn new(arch: Architecture, rule: RuleConfig, lr: f32, rng: &mut impl Rng) -> Self {
        let net = Net::new(&arch);
        let params: Params<f32> = net.init(rng);
        let id = |d| Normalizer::identity(d);
        let learn = rule.kind == RuleKind::Gbac && rule.learn_step_sizes;
        let psi = learn.then(|| (step_sizes(&params, rule.alpha), Adam::new(lr)));
        Self {
            psi,
            norms: Norms {
                obs: id(arch.obs),
                act: id(arch.act),
                delta: id(arch.obs),
            },
            net,
            params,
            adam: Adam::new(lr),
            rule,
            arch,
        }
    }

    /// Normalized inputs `[norm(s), norm(a)]` and targets `norm(s′ − s)`.
    pub fn xy(&self, b: &Batch) -> Xy {
        let (o, a) = (self.arch.obs, self.arch.act);
        let rows = b.rows(o);
        let n = &self.norms;
        let x = Tensor::from_fn((rows, o + a), |r, c| {
            let v = if self.arch.blind.contains(&c) {
                0.0
            } else if c < o {
                (b.s[r * o + c] - n.obs.mean[c]) / n.obs.std[c]
            } else {
                (b.a[r * a + c - o] - n.act.mean[c - o]) / n.act.std[c - o]
            };
            v as f32
        });
        let y = Tensor::from_fn((rows, o), |r, c| {
            ((b.next[r * o + c] - b.s[r * o + c] - n.delta.mean[c]) / n.delta.std[c]) as f32
        });
        (Var::constant(x), Var::constant(y))
    }

    pub fn loss(&self, params: &[Var<f32>], (x, y): &Xy) -> Var<f32> {
        match &self.net {
            Net::Mlp(m) => m.forward(params, x).mse(y),
            Net::Lstm(_) => panic!("Learner::loss is the MLP's one-step loss; RBAC trains on sequences"),
        }
    }

    /// GBAC's post-update loss on a window's future rows (consecutive transitions): the one-step
    /// loss, or with `rule.loss_steps = h ≥ 2` the mean over i < h of the squared error of the
    /// state predicted i + 1 steps ahead from every start that has h future rows, each step fed
    /// the model's own predicted state and the recorded action. Errors are kept in Δ-normalized
    /// units, e = (ŝ − s)/σ_Δ, so that e₁ is the one-step loss's residual and e_{i+1} = e_i +
    /// (predicted − true normalized Δ); the next input is the true one moved by e_i σ_Δ/σ_s.
    pub fn future_loss(&self, params: &[Var<f32>], xy: &Xy) -> Var<f32> {
        let (x, y) = xy;
        let rows = x.shape().0;
        let h = self.rule.loss_steps.min(rows);
        if h <= 1 {
            return self.loss(params, xy);
        }
        let Net::Mlp(mlp) = &self.net else {
            panic!("future_loss is the MLP's")
        };
        let shift = self.error_shift();
        let starts = rows - h + 1;
        let mut error: Option<Var<f32>> = None;
        let mut total: Option<Var<f32>> = None;
        for i in 0..h {
            let xi = x.slice(Axis::Rows, i, i + starts);
            let yi = y.slice(Axis::Rows, i, i + starts);
            let input = match &error {
                Some(e) => xi.add(&e.matmul(&shift)),
                None => xi,
            };
            let step = mlp.forward(params, &input).sub(&yi);
            let e = match error {
                Some(e) => e.add(&step),
                None => step,
            };
            let l = e.square().mean();
            total = Some(match total {
                Some(t) => t.add(&l),
                None => l,
            });
            error = Some(e);
        }
        total.expect("h ≥ 2").mul_scalar(1.0 / h as f32)
    }

    /// e ↦ its shift of the normalized input: a state error e in Δ-normalized units moves the
    /// state input by e σ_Δ/σ_s (blind inputs stay 0, actions are recorded).
    fn error_shift(&self) -> Var<f32> {
        let (o, a) = (self.arch.obs, self.arch.act);
        let n = &self.norms;
        Var::constant(Tensor::from_fn((o, o + a), |r, c| {
            if r == c && !self.arch.blind.contains(&c) {
                (n.delta.std[c] / n.obs.std[c]) as f32
            } else {
                0.0
            }
        }))
    }

    /// One round of fitting on the aggregate (Algorithm 6's inner loop), with statistics over
    /// all of it. With validation paths and `train.patience > 0`, stops once the validation loss
    /// has not improved for that many epochs and keeps the parameters of its best epoch.
    pub fn fit(&mut self, data: &Dataset, validation: Option<&Dataset>, cfg: &Config, rng: &mut impl Rng) -> FitReport {
        self.norms = data.norms();
        let t = &cfg.train;
        let mut report = FitReport {
            loss: f32::NAN,
            validation: None,
            epochs: 0,
        };
        // The best epoch so far: its validation loss, θ and ψ.
        type Snapshot = (f32, Vec<Tensor<f32>>, Option<Vec<Tensor<f32>>>);
        let mut best: Option<Snapshot> = None;
        let mut since_best = 0;
        for _ in 0..t.epochs {
            report.loss = self.epoch(data, cfg, rng);
            report.epochs += 1;
            let Some(val) = validation.filter(|_| t.patience > 0) else {
                continue;
            };
            let v = self.validation_loss(val, cfg);
            if best.as_ref().is_none_or(|(b, ..)| v < *b) {
                let psi = self.psi.as_ref().map(|(p, _)| p.values());
                best = Some((v, self.params.values(), psi));
                since_best = 0;
            } else {
                since_best += 1;
                if since_best >= t.patience {
                    break;
                }
            }
        }
        if let Some((_, params, psi)) = best {
            self.params = self.params.with_values(params);
            if let (Some((p, _)), Some(values)) = (self.psi.as_mut(), psi) {
                *p = p.with_values(values);
            }
        }
        report.validation = validation.map(|val| self.validation_loss(val, cfg));
        report
    }

    /// One pass over the aggregate; the mean training loss (post-update loss for GBAC).
    fn epoch(&mut self, data: &Dataset, cfg: &Config, rng: &mut impl Rng) -> f32 {
        let t = &cfg.train;
        let weights = data.recency(t.recent_weight);
        let (mut sum, mut n) = (0.0, 0);
        match self.rule.kind {
            RuleKind::Gbac => {
                for _ in 0..(data.transitions() / (t.meta_batch * (t.m + t.k))).max(1) {
                    let windows: Vec<Window<f32>> = (0..t.meta_batch)
                        .filter_map(|_| data.window(t.m, t.k, weights.as_deref(), rng))
                        .map(|(past, future)| Window {
                            past: self.xy(&past),
                            future: self.xy(&future),
                        })
                        .collect();
                    let l = if self.psi.is_some() {
                        let (mut g, mut gp, l) = self.meta_gradient_psi(&windows);
                        self.add_prior_gradient(&mut g, &windows);
                        self.step(&mut g);
                        let (psi, adam) = self.psi.as_mut().expect("checked");
                        clip_by_global_norm(&mut gp, 10.0);
                        adam.step(psi, &gp);
                        l
                    } else {
                        let (mut g, l) = meta_gradient_from(
                            &self.params,
                            self.first_adapted(self.rule.kind),
                            &windows,
                            self.rule.steps,
                            self.rule.alpha,
                            self.rule.order,
                            |p, xy| self.loss(p, xy),
                            |p, xy| self.future_loss(p, xy),
                        );
                        self.add_prior_gradient(&mut g, &windows);
                        self.step(&mut g);
                        l
                    };
                    sum += l;
                    n += 1;
                }
            }
            RuleKind::Rbac => {
                for _ in 0..(data.transitions() / (t.meta_batch * (t.m + t.k))).max(1) {
                    let windows: Vec<_> = (0..t.meta_batch)
                        .filter_map(|_| data.window(t.m, t.k, weights.as_deref(), rng))
                        .collect();
                    let (mut g, l) = self.sequence_gradient(&windows);
                    self.step(&mut g);
                    sum += l;
                    n += 1;
                }
            }
            RuleKind::Mb | RuleKind::De => {
                for _ in 0..(data.transitions() / t.batch).max(1) {
                    let xy = self.xy(&data.sample(t.batch, weights.as_deref(), rng));
                    sum += self.descend(&self.loss(&self.params.vars, &xy));
                    n += 1;
                }
            }
        }
        sum / n.max(1) as f32
    }

    /// The loss the rule trains on, over validation paths, without training on them: one-step
    /// MSE (MB, MB+DE), post-update loss on M + K windows (GBAC), sequence loss (RBAC). The same
    /// windows every call (a fixed seed), so epochs and iterations compare.
    pub fn validation_loss(&self, val: &Dataset, cfg: &Config) -> f32 {
        use rand::SeedableRng;
        let t = &cfg.train;
        let mut rng = rand::rngs::StdRng::seed_from_u64(0x7a11d);
        match self.rule.kind {
            RuleKind::Mb | RuleKind::De => {
                let xy = self.xy(&val.sample(VALIDATION_ROWS, None, &mut rng));
                self.loss(&self.params.vars, &xy).item()
            }
            RuleKind::Gbac => {
                let windows: Vec<(Batch, Batch)> = (0..VALIDATION_ROWS / (t.m + t.k))
                    .filter_map(|_| val.window(t.m, t.k, None, &mut rng))
                    .collect();
                let losses: Vec<f32> = {
                    use rayon::prelude::*;
                    windows
                        .par_iter()
                        .map(|(past, future)| {
                            let phi = self.adapt(&self.rule, past);
                            self.future_loss(&phi.vars, &self.xy(future)).item()
                        })
                        .collect()
                };
                losses.iter().sum::<f32>() / losses.len().max(1) as f32
            }
            RuleKind::Rbac => {
                let windows: Vec<_> = (0..VALIDATION_ROWS / (t.m + t.k))
                    .filter_map(|_| val.window(t.m, t.k, None, &mut rng))
                    .collect();
                if windows.is_empty() {
                    return f32::NAN;
                }
                self.sequence_loss(&windows).item()
            }
        }
    }

    /// φ = θ − ψ ⊙ ∇L_past(θ), repeated `rule.steps` times; on the graph when `create_graph`.
    fn inner_psi(&self, psi: &Params<f32>, past: &Xy, create_graph: bool) -> Vec<Var<f32>> {
        let mut phi = self.params.vars.clone();
        for _ in 0..self.rule.steps {
            let g = dynamics::grad(&self.loss(&phi, past), &phi, create_graph);
            phi = phi
                .iter()
                .zip(&g)
                .zip(&psi.vars)
                .map(|((p, g), s)| p.sub(&s.mul(g)))
                .collect();
        }
        phi
    }

    /// The meta-gradient with respect to θ and ψ, averaged over windows (in parallel, summed in
    /// window order so results are deterministic).
    fn meta_gradient_psi(&self, windows: &[Window<f32>]) -> (Vec<Tensor<f32>>, Vec<Tensor<f32>>, f32) {
        use rayon::prelude::*;
        let (psi, _) = self.psi.as_ref().expect("learned step sizes");
        let per: Vec<(Vec<Tensor<f32>>, f32)> = windows
            .par_iter()
            .map(|w| {
                let phi = self.inner_psi(psi, &w.past, self.rule.order == Order::Second);
                let l = self.future_loss(&phi, &w.future);
                let wrt: Vec<Var<f32>> = self.params.vars.iter().chain(&psi.vars).cloned().collect();
                let g = dynamics::grad(&l, &wrt, false)
                    .into_iter()
                    .map(|g| g.value().clone())
                    .collect();
                (g, l.item())
            })
            .collect();
        let loss = per.iter().map(|(_, l)| l).sum::<f32>() / per.len().max(1) as f32;
        let mut mean = dynamics::meta::mean_of(&per.into_iter().map(|(g, _)| g).collect::<Vec<_>>());
        let gp = mean.split_off(self.params.len());
        (mean, gp, loss)
    }

    /// RBAC's training loss: the LSTM runs from the zero state over each window's M warm-up
    /// transitions and is scored on the next K (back-propagation through all M + K steps).
    /// Windows are the rows of one batch. With `rule.loss_steps = h ≥ 2` the K are scored in
    /// blocks of h as a plan runs: each block starts from the recorded state and feeds the LSTM
    /// its own predicted states after that (in [`future_loss`](Self::future_loss)'s units); its
    /// hidden state runs on through the blocks.
    fn sequence_loss(&self, windows: &[(Batch, Batch)]) -> Var<f32> {
        let Net::Lstm(lstm) = &self.net else {
            panic!("sequence_loss needs the LSTM")
        };
        let (o, a) = (self.arch.obs, self.arch.act);
        let (m, k) = (windows[0].0.rows(o), windows[0].1.rows(o));
        // Step i of every window, as one batch of rows.
        let at = |i: usize| {
            let mut b = Batch::default();
            for (past, future) in windows {
                let (src, j) = if i < m { (past, i) } else { (future, i - m) };
                b.s.extend_from_slice(&src.s[j * o..(j + 1) * o]);
                b.a.extend_from_slice(&src.a[j * a..(j + 1) * a]);
                b.next.extend_from_slice(&src.next[j * o..(j + 1) * o]);
            }
            self.xy(&b)
        };
        let h = self.rule.loss_steps.max(1);
        let shift = (h > 1).then(|| self.error_shift());
        let mut state = lstm.zero_state(windows.len());
        let mut total: Option<Var<f32>> = None;
        // The state error carried within a block.
        let mut error: Option<Var<f32>> = None;
        for i in 0..m + k {
            let (x, y) = at(i);
            if i >= m && (i - m) % h == 0 {
                error = None;
            }
            let input = match (&error, &shift) {
                (Some(e), Some(shift)) => x.add(&e.matmul(shift)),
                _ => x,
            };
            let (pred, next) = lstm.step(&self.params.vars, &input, &state);
            state = next;
            if i >= m {
                let l = if h == 1 {
                    pred.mse(&y)
                } else {
                    let e = match error.take() {
                        Some(e) => e.add(&pred.sub(&y)),
                        None => pred.sub(&y),
                    };
                    let l = e.square().mean();
                    error = Some(e);
                    l
                };
                total = Some(match total {
                    Some(t) => t.add(&l),
                    None => l,
                });
            }
        }
        total.expect("k > 0").mul_scalar(1.0 / k as f32)
    }

    /// The gradient of RBAC's sequence loss over `windows` and the loss: the windows are split
    /// into one chunk per thread, each chunk's graph built and differentiated on its own thread
    /// (the LSTM's small per-step products leave a core idle otherwise), and the chunks' gradients
    /// summed in order, weighted by their share of the windows.
    fn sequence_gradient(&self, windows: &[(Batch, Batch)]) -> (Vec<Tensor<f32>>, f32) {
        use rayon::prelude::*;
        let size = windows.len().div_ceil(rayon::current_num_threads()).max(1);
        let per: Vec<(Vec<Tensor<f32>>, f32, f32)> = windows
            .par_chunks(size)
            .map(|chunk| {
                let loss = self.sequence_loss(chunk);
                let share = chunk.len() as f32 / windows.len() as f32;
                let g = dynamics::grad(&loss, &self.params.vars, false)
                    .into_iter()
                    .map(|g| g.value().clone())
                    .collect();
                (g, loss.item(), share)
            })
            .collect();
        let mut total: Vec<Vec<f32>> = per[0].0.iter().map(|g| vec![0.0; g.len()]).collect();
        let mut loss = 0.0;
        for (g, l, share) in &per {
            for (t, gi) in total.iter_mut().zip(g) {
                t.iter_mut().zip(gi.data()).for_each(|(t, x)| *t += share * x);
            }
            loss += share * l;
        }
        let shapes = per[0].0.iter().map(|g| g.shape());
        (
            total
                .into_iter()
                .zip(shapes)
                .map(|(v, s)| Tensor::from_vec(v, s))
                .collect(),
            loss,
        )
    }

    /// Adds `rule.prior_weight` × the gradient of θ's one-step loss on every window's past rows.
    fn add_prior_gradient(&self, g: &mut [Tensor<f32>], windows: &[Window<f32>]) {
        if self.rule.prior_weight == 0.0 {
            return;
        }
        let rows = |pick: fn(&Window<f32>) -> &Var<f32>| {
            Var::concat(&windows.iter().map(|w| pick(w).clone()).collect::<Vec<_>>(), Axis::Rows)
        };
        let past = (rows(|w| &w.past.0), rows(|w| &w.past.1));
        let prior = self.loss(&self.params.vars, &past);
        let w = self.rule.prior_weight;
        for (g, p) in g.iter_mut().zip(dynamics::grad(&prior, &self.params.vars, false)) {
            *g = g.zip(p.value(), |g, p| g + w * p);
        }
    }

    /// One Adam step on `loss`'s gradient with respect to θ; returns the loss.
    fn descend(&mut self, loss: &Var<f32>) -> f32 {
        let mut g: Vec<Tensor<f32>> = dynamics::grad(loss, &self.params.vars, false)
            .into_iter()
            .map(|g| g.value().clone())
            .collect();
        self.step(&mut g);
        loss.item()
    }

    fn step(&mut self, grads: &mut [Tensor<f32>]) {
        clip_by_global_norm(grads, 10.0);
        self.adam.step(&mut self.params, grads);
    }

    /// Whether `rule` changes the parameters on `recent` (MB and RBAC never do; nothing does
    /// before the first transition).
    pub fn adapts(rule: &RuleConfig, recent: &Batch) -> bool {
        !matches!(rule.kind, RuleKind::Mb | RuleKind::Rbac) && !recent.s.is_empty()
    }

    /// φ from θ* on the newest transitions (Algorithm 8): none for MB, `steps` gradient steps of
    /// size α for MB+DE and GBAC.
    pub fn adapt(&self, rule: &RuleConfig, recent: &Batch) -> Params<f32> {
        if !Self::adapts(rule, recent) {
            return self.params.clone();
        }
        let xy = self.xy(recent);
        // First order: the inner gradients are not differentiated again at test time.
        let phi = match &self.psi {
            Some((psi, _)) if rule.kind == RuleKind::Gbac => self.inner_psi(psi, &xy, false),
            _ => adapt_from(
                &self.params.vars,
                self.first_adapted(rule.kind),
                rule.steps,
                rule.alpha,
                Order::First,
                |p| self.loss(p, &xy),
            ),
        };
        self.params.with_values(phi.iter().map(|v| v.value().clone()).collect())
    }

    /// The first parameter `rule`'s inner step changes: GBAC on a model with a context input
    /// changes only the context (the last parameter); every other step changes all of them.
    fn first_adapted(&self, rule: RuleKind) -> usize {
        if rule == RuleKind::Gbac && self.arch.context > 0 {
            self.params.len() - 1
        } else {
            0
        }
    }

    fn scaling(&self) -> Scaling {
        Scaling::new(&self.norms.obs, &self.norms.act, &self.norms.delta).blind(&self.arch.blind)
    }

    /// The planning model for parameters `params` (θ* or an adapted φ) at `precision`; an LSTM
    /// starts from the zero state. Panics on bf16 without AMX, which config validation and the
    /// rollout command rule out.
    pub fn planning(&self, params: &Params<f32>, precision: Precision) -> Planning {
        match &self.net {
            Net::Mlp(m) => Planning::Mlp(Arc::new(
                MlpDynamics::with_precision(m, params, self.scaling(), precision).unwrap_or_else(|e| panic!("{e}")),
            )),
            Net::Lstm(l) => Planning::Lstm(
                LstmDynamics::with_precision(l, params, self.scaling(), precision).unwrap_or_else(|e| panic!("{e}")),
            ),
        }
    }

    /// Writes the checkpoint (atomically): parameters, Adam moments, normalizers, architecture,
    /// rule, the run's config and `extra` metadata.
    pub fn save(&self, path: &Path, cfg: &Config, extra: &[(&str, serde_json::Value)]) -> Result<(), CheckpointError> {
        let named = Params::new(
            self.params
                .names
                .iter()
                .map(|n| format!("model/{n}"))
                .zip(self.params.values())
                .collect(),
        );
        let psi: Vec<(String, Tensor<f32>)> = match &self.psi {
            Some((psi, _)) => psi
                .names
                .iter()
                .zip(psi.values())
                .map(|(n, v)| (format!("psi/{n}"), v))
                .collect(),
            None => vec![],
        };
        let mut ck = Checkpoint::new(&named)
            .with_adam("adam", &self.adam, &self.params)
            .with_tensors(psi)
            .with_meta("architecture", &self.arch)
            .with_meta("norms", &self.norms)
            .with_meta("rule", &self.rule)
            .with_meta("config", cfg);
        ck = match &self.psi {
            Some((psi, adam)) => ck.with_adam("adam_psi", adam, psi),
            None => ck.with_meta("adam_psi_t", &0u64),
        };
        for (k, v) in extra {
            ck = ck.with_meta(k, v);
        }
        ck.save(path)
    }

    /// Loads a checkpoint, refusing one for another env or architecture with a message naming
    /// the mismatch (or the tensor whose shape differs).
    pub fn load(path: &Path, expect: Option<&Architecture>) -> Result<(Self, Checkpoint<f32>), LearnerError> {
        let ck = Checkpoint::<f32>::load(path)?;
        let arch: Architecture = ck.meta("architecture")?;
        if let Some(e) = expect {
            if e != &arch {
                return Err(LearnerError::Mismatch {
                    path: path.display().to_string(),
                    expected: describe(e),
                    found: describe(&arch),
                });
            }
        }
        let net = Net::new(&arch);
        let params = ck.params(&net.param_shapes(), "model/")?;
        let lr = ck.meta::<Config>("config")?.train.lr;
        let adam = ck.adam("adam", lr, &params)?;
        let rule: RuleConfig = ck.meta("rule")?;
        let psi = if rule.kind == RuleKind::Gbac && rule.learn_step_sizes {
            let psi = ck.params(&net.param_shapes(), "psi/")?;
            let adam = ck.adam("adam_psi", lr, &psi)?;
            Some((psi, adam))
        } else {
            None
        };
        let learner = Self {
            psi,
            norms: ck.meta("norms")?,
            rule,
            net,
            params,
            adam,
            arch,
        };
        Ok((learner, ck))
    }
}

/// ψ initialized to α everywhere.
fn step_sizes(params: &Params<f32>, alpha: f32) -> Params<f32> {
    Params::new(
        params
            .names
            .iter()
            .zip(&params.vars)
            .map(|(n, v)| (n.clone(), Tensor::from_vec(vec![alpha; v.value().len()], v.shape())))
            .collect(),
    )
}

/// An architecture in words, for messages about checkpoints that do not fit.
pub fn describe(a: &Architecture) -> String {
    let blind = if a.blind.is_empty() {
        String::new()
    } else {
        format!(", blind to inputs {:?}", a.blind)
    };
    let context = if a.context > 0 {
        format!(", a {}-entry context", a.context)
    } else {
        String::new()
    };
    format!(
        "env {} with obs {}, act {}, {} hidden {:?}{blind}{context}",
        a.env,
        a.obs,
        a.act,
        if a.recurrent { "LSTM" } else { "MLP" },
        a.hidden
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Path;
    use mpc::BatchDynamics;
    use rand::SeedableRng;

    /// A small model of 3 observations and 2 actions.
    fn small(hidden: usize, recurrent: bool) -> Architecture {
        Architecture {
            env: EnvKind::Cheetah,
            obs: 3,
            act: 2,
            hidden: vec![hidden],
            recurrent,
            blind: vec![],
            context: 0,
        }
    }

    #[test]
    fn rbac_chunked_gradient_equals_the_whole_batch_gradient() {
        let arch = small(8, true);
        let rule = RuleConfig {
            kind: RuleKind::Rbac,
            steps: 1,
            alpha: 0.01,
            order: Order::Second,
            learn_step_sizes: false,
            prior_weight: 0.0,
            context: 0,
            loss_steps: 0,
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let learner = Learner::new(arch, rule, 1e-3, &mut rng);
        let batch = |n: usize, rng: &mut rand::rngs::StdRng| Batch {
            s: (0..n * 3).map(|_| rng.random_range(-1.0..1.0)).collect(),
            a: (0..n * 2).map(|_| rng.random_range(-1.0..1.0)).collect(),
            next: (0..n * 3).map(|_| rng.random_range(-1.0..1.0)).collect(),
        };
        // 7 windows: chunks of unequal size on two threads.
        let windows: Vec<(Batch, Batch)> = (0..7).map(|_| (batch(4, &mut rng), batch(3, &mut rng))).collect();
        let (chunked, loss) = learner.sequence_gradient(&windows);
        let whole = learner.sequence_loss(&windows);
        let reference = dynamics::grad(&whole, &learner.params.vars, false);
        assert!((loss - whole.item()).abs() < 1e-5 * whole.item().abs().max(1.0));
        for (c, r) in chunked.iter().zip(&reference) {
            for (x, y) in c.data().iter().zip(r.value().data()) {
                assert!((x - y).abs() < 1e-5 * y.abs().max(1e-3), "{x} vs {y}");
            }
        }
    }

    /// Paths of `n` transitions whose dynamics differ by a per-path sign on the second action.
    fn tasks_dataset(paths: usize, n: usize, rng: &mut rand::rngs::StdRng) -> Dataset {
        let mut data = Dataset::new(3, 2);
        for p in 0..paths {
            let sign = if p % 2 == 0 { 1.0 } else { -1.0 };
            let mut s = vec![0.0f64; 3];
            let mut path = Path::default();
            path.obs.extend(&s);
            for _ in 0..n {
                let a: Vec<f64> = (0..2).map(|_| rng.random_range(-1.0..1.0)).collect();
                s = vec![
                    0.9 * s[0] + 0.3 * a[0],
                    0.9 * s[1] + 0.3 * sign * a[1],
                    0.9 * s[2] + 0.1 * (s[0] * a[1]).tanh(),
                ];
                path.act.extend(&a);
                path.obs.extend(&s);
            }
            data.push(path);
        }
        data
    }

    /// GBAC's rule with one second-order step of `alpha`.
    fn gbac(alpha: f32, prior_weight: f32, context: usize) -> RuleConfig {
        RuleConfig {
            kind: RuleKind::Gbac,
            steps: 1,
            alpha,
            order: Order::Second,
            learn_step_sizes: false,
            prior_weight,
            context,
            loss_steps: 0,
        }
    }

    /// `quick` with `epochs` of meta-batches of 8 windows of 4 + 4, and training and held-out
    /// paths of the two tasks.
    fn two_tasks(epochs: usize) -> (Config, rand::rngs::StdRng, Dataset, Dataset) {
        let mut cfg = Config::preset("quick").unwrap();
        (cfg.train.epochs, cfg.train.meta_batch, cfg.train.m, cfg.train.k) = (epochs, 8, 4, 4);
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let data = tasks_dataset(16, 60, &mut rng);
        let held_out = tasks_dataset(8, 60, &mut rng);
        (cfg, rng, data, held_out)
    }

    #[test]
    fn the_prior_weight_makes_gbacs_unadapted_model_more_accurate() {
        let (cfg, _, data, held_out) = two_tasks(15);
        let prior_loss = |weight: f32| {
            let arch = small(16, false);
            let rule = gbac(0.3, weight, 0);
            let mut rng = rand::rngs::StdRng::seed_from_u64(9);
            let mut learner = Learner::new(arch, rule, 3e-3, &mut rng);
            learner.fit(&data, None, &cfg, &mut rng);
            let rows = held_out.sample(400, None, &mut rand::rngs::StdRng::seed_from_u64(1));
            learner.loss(&learner.params.vars, &learner.xy(&rows)).item()
        };
        // A large inner step, so that the post-update loss alone leaves θ itself inaccurate.
        let (without, with, strong) = (prior_loss(0.0), prior_loss(1.0), prior_loss(10.0));
        assert!(
            with < 0.9 * without,
            "θ's one-step loss: {with} with the prior term, {without} without"
        );
        assert!(
            strong < with,
            "a larger weight, a more accurate θ: {strong} at 10, {with} at 1"
        );
    }

    #[test]
    fn gbac_with_a_context_adapts_only_the_context_and_that_lowers_the_error() {
        let (cfg, mut rng, data, held_out) = two_tasks(80);
        let rule = gbac(1.0, 0.0, 2);
        let arch = Architecture {
            context: 2,
            ..small(16, false)
        };
        let mut learner = Learner::new(arch, rule.clone(), 3e-3, &mut rng);
        learner.fit(&data, None, &cfg, &mut rng);
        let (mut pre, mut post) = (0.0, 0.0);
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        for _ in 0..50 {
            let (past, future) = held_out.window(4, 4, None, &mut rng).unwrap();
            let phi = learner.adapt(&rule, &past);
            let last = phi.len() - 1;
            for (i, (a, b)) in phi.vars.iter().zip(&learner.params.vars).enumerate() {
                let moved = a.value().data() != b.value().data();
                assert_eq!(moved, i == last, "parameter {} moved = {moved}", phi.names[i]);
            }
            let xy = learner.xy(&future);
            pre += learner.loss(&learner.params.vars, &xy).item();
            post += learner.loss(&phi.vars, &xy).item();
            // The planner's frozen model predicts what the graph does, context included.
            let Planning::Mlp(model) = learner.planning(&phi, Precision::F32) else {
                unreachable!("an MLP")
            };
            let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
            let (states, actions) = (f32s(&future.s), f32s(&future.a));
            let mut next = vec![0.0; states.len()];
            model.predict(&mut model.workspace(future.rows(3)), &states, &actions, &mut next);
            let Net::Mlp(mlp) = &learner.net else { unreachable!() };
            let out = mlp.forward(&phi.vars, &xy.0);
            let d = &learner.norms.delta;
            for (i, &n) in next.iter().enumerate() {
                let c = i % 3;
                let graph = future.s[i] + d.mean[c] + d.std[c] * out.value().data()[i] as f64;
                assert!(
                    (n as f64 - graph).abs() < 1e-4,
                    "row {} entry {c}: planner {n}, graph {graph}",
                    i / 3
                );
            }
        }
        assert!(
            post < 0.7 * pre,
            "held-out future loss: {post} after the context step, {pre} before"
        );
    }

    #[test]
    fn the_multi_step_loss_is_the_planners_own_rollout_error() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let data = tasks_dataset(2, 30, &mut rng);
        // A blind input: its predicted state evolves but never feeds the next step.
        let arch = Architecture {
            blind: vec![2],
            ..small(16, false)
        };
        let mut learner = Learner::new(arch, gbac(0.1, 0.0, 0), 1e-3, &mut rng);
        learner.norms = data.norms();
        let future = data.slice(1, 7, 6);
        let xy = learner.xy(&future);
        let Planning::Mlp(model) = learner.planning(&learner.params, Precision::F32) else {
            unreachable!("an MLP")
        };
        let mut ws = model.workspace(1);
        let sd = &learner.norms.delta.std;
        for h in [1, 2, 4, 6] {
            learner.rule.loss_steps = h;
            let graph = learner.future_loss(&learner.params.vars, &xy).item() as f64;
            // Each start's h-step rollout through the planner's model with the recorded actions.
            let starts = 6 - h + 1;
            let mut reference = 0.0;
            for j in 0..starts {
                let mut s: Vec<f32> = future.s[j * 3..j * 3 + 3].iter().map(|&v| v as f32).collect();
                for i in 0..h {
                    let a: Vec<f32> = future.a[(j + i) * 2..(j + i) * 2 + 2]
                        .iter()
                        .map(|&v| v as f32)
                        .collect();
                    let mut next = vec![0.0; 3];
                    model.predict(&mut ws, &s, &a, &mut next);
                    for c in 0..3 {
                        let e = (next[c] as f64 - future.next[(j + i) * 3 + c]) / sd[c];
                        reference += e * e / (3 * starts * h) as f64;
                    }
                    s = next;
                }
            }
            assert!(
                (graph - reference).abs() < 1e-4 * reference.max(1e-3),
                "{h}-step loss: graph {graph}, planner rollouts {reference}"
            );
            if h == 1 {
                assert_eq!(graph as f32, learner.loss(&learner.params.vars, &xy).item());
            }
        }
    }

    #[test]
    fn rbacs_multi_step_loss_is_the_planners_own_rollout_error() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(12);
        let data = tasks_dataset(2, 30, &mut rng);
        let arch = Architecture {
            blind: vec![2],
            ..small(8, true)
        };
        let rule = RuleConfig {
            kind: RuleKind::Rbac,
            ..gbac(0.0, 0.0, 0)
        };
        let mut learner = Learner::new(arch, rule, 1e-3, &mut rng);
        learner.norms = data.norms();
        // A window of path 1: 4 warm-up transitions, then 6 consecutive ones scored.
        let (past, future) = (data.slice(1, 3, 4), data.slice(1, 7, 6));
        let Planning::Lstm(prior) = learner.planning(&learner.params, Precision::F32) else {
            unreachable!("an LSTM")
        };
        let mut ws = prior.workspace(1);
        let model = prior.after(&mut ws, &past);
        let row = |v: &[f64], i: usize, n: usize| v[i * n..(i + 1) * n].iter().map(|&x| x as f32).collect::<Vec<f32>>();
        let sd = &learner.norms.delta.std;
        for h in [1, 2, 4, 6] {
            learner.rule.loss_steps = h;
            let graph = learner.sequence_loss(&[(past.clone(), future.clone())]).item() as f64;
            // The planner's model from the warmed-up state: each block of h starts at the
            // recorded state and runs on its own predictions; the hidden state runs through.
            model.begin(&mut ws);
            let mut s = vec![];
            let mut reference = 0.0;
            for i in 0..6 {
                if i % h == 0 {
                    s = row(&future.s, i, 3);
                }
                let mut next = vec![0.0; 3];
                model.predict(&mut ws, &s, &row(&future.a, i, 2), &mut next);
                for c in 0..3 {
                    let e = (next[c] as f64 - future.next[i * 3 + c]) / sd[c];
                    reference += e * e / 18.0;
                }
                s = next;
            }
            assert!(
                (graph - reference).abs() < 1e-4 * reference.max(1e-3),
                "{h}-step loss: graph {graph}, planner rollouts {reference}"
            );
        }
    }
}
