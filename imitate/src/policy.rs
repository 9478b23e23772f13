//! The policies: MIL (an MLP meta-trained so that one behavioural-cloning gradient step on a
//! demonstration adapts it, thesis 7.1) and the baselines that instead read the demonstration as
//! input — the contextual policy (the demonstration's final observation), an LSTM that encodes
//! the demonstration, and an LSTM whose steps the policy attends over. All share the same MLP
//! body; all are trained on the same pairs (a demonstration to learn from, another of the same
//! task to imitate). With [`VisionConfig`] the observation is an image plus the arm's own state:
//! a convolution stack with spatial soft-argmax turns each frame into feature points first.
//! MIL's memory variants also read an episodic memory of the demonstration ([`crate::recall`]).

pub use crate::method::Method;
use crate::recall::{MemoryConfig, Recall};
pub use crate::vision::VisionConfig;
use dynamics::{grad, spatial_soft_argmax, Axis, Conv2d, Float, Lstm, Params, Tensor, Var};
use envs::reach::{ACT_DIM, OBS_DIM, T};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Network sizes and MIL's inner loop. Defaults: the quick preset's (thesis B.2.1 sizes; the inner
/// step as tuned here, docs/guides/imitation.md; the reference code's values: thesis appendix B.2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyConfig {
    /// Hidden layers of the MLP body (thesis: 200 units).
    pub hidden: Vec<usize>,
    /// Layer normalization after every hidden layer (the reference code's default).
    pub layer_norm: bool,
    /// Bias-transformation size for MIL (thesis: 10).
    pub bias_transform: usize,
    /// A separate output layer for the pre-update (inner) loss.
    pub two_head: bool,
    /// Inner steps and their size α.
    pub inner_steps: usize,
    pub inner_lr: f64,
    /// The inner gradient is clipped to ±this, element-wise.
    pub inner_clip: f64,
    /// MIL learns its inner step size per adapted parameter entry (Meta-SGD; GBAC's ψ): each
    /// entry's step is `inner_lr` times a meta-learned scale that starts at 1 (a scale, so that
    /// the outer Adam moves every step size by the same relative amount).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub learn_inner_lr: bool,
    /// The behavioural-cloning loss is mean((m·a − m·â)²).
    pub loss_multiplier: f64,
    /// LSTM units of the recurrent baselines (thesis: 512).
    pub lstm_hidden: usize,
    /// Size of the LSTM baselines' demonstration encoding.
    pub context: usize,
    /// Image input instead of the targets' positions (absent: state input).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vision: Option<VisionConfig>,
    /// The memory variants' memory (absent: [`MemoryConfig::default`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub memory: Option<MemoryConfig>,
}

/// What a vision policy sees of the arm besides the image: the joint angles (cosine, sine) and
/// the fingertip, the first columns of the state observation.
pub const VISION_STATE: usize = 6;

impl Default for PolicyConfig {
    fn default() -> Self {
        Self {
            hidden: vec![200, 200, 200],
            layer_norm: false,
            bias_transform: 10,
            two_head: false,
            inner_steps: 1,
            inner_lr: 0.01,
            inner_clip: 10.0,
            learn_inner_lr: false,
            loss_multiplier: 10.0,
            lstm_hidden: 512,
            context: 64,
            vision: None,
            memory: None,
        }
    }
}

/// What a demonstration is to a policy: normalized observations (T × OBS; for vision only the
/// arm's [`VISION_STATE`]) and actions (T × A), and for vision its frames (T × H·W·3 in [0, 1],
/// NHWC rows). [`Network::prepare`] turns it into what the body reads.
#[derive(Clone)]
pub struct Demo<T: Float = f32> {
    pub obs: Var<T>,
    pub actions: Var<T>,
    pub images: Option<Var<T>>,
}

/// What the baselines read from the demonstrations before acting (MIL reads nothing: its
/// adapted parameters are its memory).
pub enum Context<T: Float = f32> {
    None,
    /// Each demonstration's final observation (k × OBS).
    Final(Var<T>),
    /// The mean of the demonstrations' encodings (1 × context).
    Encoding(Var<T>),
    /// Every demonstration step's encoding (k·T × context), to attend over.
    Memory(Var<T>),
    /// A memory variant's memory of the demonstrations.
    Recall(Recall<T>),
}

/// A method's network: the MLP body's layers, then the method's extra parts, in one parameter
/// list (names say which is which).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Network {
    pub method: Method,
    pub config: PolicyConfig,
}

impl Network {
    pub fn new(method: Method, config: &PolicyConfig) -> Self {
        Self {
            method,
            config: config.clone(),
        }
    }

    fn bias_transform(&self) -> usize {
        if matches!(self.method, Method::Mil | Method::MilLrre | Method::MilMatching) {
            self.config.bias_transform
        } else {
            0
        }
    }

    pub fn vision(&self) -> Option<&VisionConfig> {
        self.config.vision.as_ref()
    }

    /// Columns of the normalized observation a demonstration holds.
    pub fn obs_dim(&self) -> usize {
        if self.vision().is_some() {
            VISION_STATE
        } else {
            OBS_DIM
        }
    }

    /// Columns of what the body reads per step: the observation, or for vision the image's
    /// feature points (x, y per filter) and the arm's state.
    fn feature_dim(&self) -> usize {
        match self.vision() {
            None => OBS_DIM,
            Some(v) => 2 * v.filters + VISION_STATE,
        }
    }

    /// The convolutions' geometries, input first ('same' padding).
    fn convs(&self) -> Vec<Conv2d> {
        let Some(v) = self.vision() else { return vec![] };
        let (mut height, mut width, mut channels) = (v.height, v.width, 3);
        (0..v.layers)
            .map(|i| {
                let last = i + 1 == v.layers;
                let c = Conv2d {
                    height,
                    width,
                    channels,
                    kernel: (v.kernel, v.kernel),
                    stride: v.last_stride.filter(|_| last).unwrap_or(v.stride),
                    padding: v.kernel / 2,
                };
                (height, width) = c.out_hw();
                channels = v.filters;
                c
            })
            .collect()
    }

    /// The parameters MIL's inner step adapts, which come first.
    fn n_adapted(&self) -> usize {
        let mil = self.method.is_mil();
        self.n_body()
            + usize::from(self.bias_transform() > 0)
            + 2 * usize::from(mil && self.config.two_head)
            + self.encoder().map_or(0, |l| 2 * l.layers + 2)
            + usize::from(self.method == Method::LstmAttention)
    }

    /// Whether the inner step's sizes are learned (MIL with `learn_inner_lr`).
    fn learns_inner_lr(&self) -> bool {
        self.method.is_mil() && self.config.learn_inner_lr
    }

    /// Where the memory's key projection is: after the adapted parameters and their learned
    /// step-size scales if any (the inner loss reads no memory: its gradient there is zero).
    fn memory_at(&self) -> usize {
        self.n_adapted() * (1 + usize::from(self.learns_inner_lr()))
    }

    /// Parameters before the convolutions' (which come last): the adapted ones, their learned
    /// step-size scales if any, the memory's key projection if any.
    pub fn n_before_conv(&self) -> usize {
        self.memory_at() + usize::from(self.method.has_memory())
    }

    fn memory(&self) -> MemoryConfig {
        self.config.memory.clone().unwrap_or_default()
    }

    /// Units of the last hidden layer (the body's inputs if none): a memory's keys come from it.
    fn last_hidden(&self) -> usize {
        self.config.hidden.last().copied().unwrap_or_else(|| self.body_inputs())
    }

    fn body_inputs(&self) -> usize {
        self.feature_dim()
            + self.bias_transform()
            + match self.method {
                Method::Mil | Method::MilNoBt | Method::MilLrre | Method::MilMatching => 0,
                Method::Contextual => self.feature_dim(),
                Method::Lstm | Method::LstmAttention => self.config.context,
            }
    }

    fn body_layers(&self) -> Vec<(usize, usize)> {
        let mut sizes = vec![self.body_inputs()];
        sizes.extend(&self.config.hidden);
        sizes.push(ACT_DIM);
        let mut layers: Vec<(usize, usize)> = sizes.windows(2).map(|w| (w[0], w[1])).collect();
        if self.method.has_memory() {
            // The output layer also reads the memory's answer, an action.
            layers.last_mut().expect("an output layer").0 += ACT_DIM;
        }
        layers
    }

    fn encoder(&self) -> Option<Lstm> {
        matches!(self.method, Method::Lstm | Method::LstmAttention).then(|| {
            Lstm::new(
                self.feature_dim() + ACT_DIM,
                self.config.lstm_hidden,
                1,
                self.config.context,
            )
        })
    }

    /// Every parameter's name and shape, in the order `forward` reads them.
    pub fn param_shapes(&self) -> Vec<(String, (usize, usize))> {
        let mut out = Vec::new();
        for (i, (a, b)) in self.body_layers().into_iter().enumerate() {
            out.push((format!("fc.{i}.weight"), (a, b)));
            out.push((format!("fc.{i}.bias"), (1, b)));
        }
        if self.bias_transform() > 0 {
            out.push(("bias_transform".into(), (1, self.bias_transform())));
        }
        if self.method.is_mil() && self.config.two_head {
            out.push(("head2.weight".into(), (self.last_hidden(), ACT_DIM)));
            out.push(("head2.bias".into(), (1, ACT_DIM)));
        }
        if let Some(lstm) = self.encoder() {
            out.extend(
                lstm.param_shapes()
                    .into_iter()
                    .map(|(n, s)| (format!("encoder.{n}"), s)),
            );
        }
        if self.method == Method::LstmAttention {
            out.push(("query.weight".into(), (self.feature_dim(), self.config.context)));
        }
        if self.learns_inner_lr() {
            let scales: Vec<_> = out.iter().map(|(n, s)| (format!("inner_lr.{n}"), *s)).collect();
            out.extend(scales);
        }
        if self.method.has_memory() {
            out.push(("memory.query.weight".into(), (self.last_hidden(), self.memory().key)));
        }
        let filters = self.vision().map_or(0, |v| v.filters);
        for (i, c) in self.convs().into_iter().enumerate() {
            out.push((format!("conv.{i}.weight"), (c.patch(), filters)));
            out.push((format!("conv.{i}.bias"), (1, filters)));
        }
        out
    }

    /// Glorot weights, zero biases and bias transformation, the LSTM's own init, step-size
    /// scales of 1.
    pub fn init<T: Float>(&self, rng: &mut impl Rng) -> Params<T> {
        let shapes = self.param_shapes();
        let mut values: Vec<Option<Tensor<T>>> = shapes
            .iter()
            .map(|(name, shape)| {
                (!name.starts_with("encoder.")).then(|| {
                    if name.starts_with("inner_lr.") {
                        Tensor::ones(*shape)
                    } else if name.ends_with("weight") {
                        dynamics::nn::glorot_uniform(rng, *shape)
                    } else {
                        Tensor::zeros(*shape)
                    }
                })
            })
            .collect();
        // The encoder's own init, drawn after the rest, fills its (contiguous) slots.
        let mut encoder = self.encoder().map(|l| l.init::<T>(rng).values()).into_iter().flatten();
        for v in values.iter_mut().filter(|v| v.is_none()) {
            *v = encoder.next();
        }
        Params::new(
            shapes
                .into_iter()
                .zip(values)
                .map(|((name, _), v)| (name, v.expect("every parameter initialized")))
                .collect(),
        )
    }

    fn n_body(&self) -> usize {
        2 * self.body_layers().len()
    }

    /// The MLP body on `x` (rows × body inputs without the bias transformation).
    fn body<T: Float>(&self, p: &[Var<T>], x: &Var<T>, inner: bool) -> Var<T> {
        self.output(p, &self.hidden(p, x), None, inner)
    }

    /// The body's last hidden layer on `x` (rows × body inputs without the bias transformation).
    fn hidden<T: Float>(&self, p: &[Var<T>], x: &Var<T>) -> Var<T> {
        let mut h = if self.bias_transform() > 0 {
            let bt = p[self.n_body()].broadcast_to((x.shape().0, self.bias_transform()));
            Var::concat(&[x.clone(), bt], Axis::Cols)
        } else {
            x.clone()
        };
        for i in 0..self.body_layers().len() - 1 {
            h = h.matmul(&p[2 * i]).add(&p[2 * i + 1]);
            if self.config.layer_norm {
                h = h.layer_norm(T::c(1e-5));
            }
            h = h.relu();
        }
        h
    }

    /// The output layer on the last hidden layer `h` and, for a memory variant, the memory's
    /// answer `read` (zeros if none); with `two_head` the inner loss's own head, which reads no
    /// memory.
    fn output<T: Float>(&self, p: &[Var<T>], h: &Var<T>, read: Option<&Var<T>>, inner: bool) -> Var<T> {
        if inner && self.method.is_mil() && self.config.two_head {
            let at = self.n_body() + usize::from(self.bias_transform() > 0);
            return h.matmul(&p[at]).add(&p[at + 1]);
        }
        let i = self.body_layers().len() - 1;
        let input = if self.method.has_memory() {
            let zeros = || Var::constant(Tensor::zeros((h.shape().0, ACT_DIM)));
            Var::concat(&[h.clone(), read.cloned().unwrap_or_else(zeros)], Axis::Cols)
        } else {
            h.clone()
        };
        input.matmul(&p[2 * i]).add(&p[2 * i + 1])
    }

    fn encoder_params<'a, T: Float>(&self, p: &'a [Var<T>]) -> &'a [Var<T>] {
        let start = self.n_body();
        &p[start..start + 4]
    }

    /// The encoder's output at every step of one demonstration (T × context).
    fn encode<T: Float>(&self, p: &[Var<T>], demo: &Demo<T>) -> Var<T> {
        let lstm = self.encoder().expect("an LSTM method");
        let enc = self.encoder_params(p);
        let x = Var::concat(&[demo.obs.clone(), demo.actions.clone()], Axis::Cols);
        let mut state = lstm.zero_state(1);
        let mut outs = Vec::with_capacity(T);
        for t in 0..x.shape().0 {
            let (y, next) = lstm.step(enc, &x.slice(Axis::Rows, t, t + 1), &state);
            outs.push(y);
            state = next;
        }
        Var::concat(&outs, Axis::Rows)
    }

    /// What the body reads per step from normalized observations `obs` (rows × obs_dim) and, for
    /// vision, their frames: the observations themselves, or the frames' feature points beside them.
    pub fn observe<T: Float>(&self, p: &[Var<T>], obs: &Var<T>, images: Option<&Var<T>>) -> Var<T> {
        if self.vision().is_none() {
            return obs.clone();
        }
        let images = images.expect("a vision policy reads images");
        let features = self.features(&p[self.n_before_conv()..], images);
        Var::concat(&[features, obs.clone()], Axis::Cols)
    }

    /// The feature points (rows × 2·filters) of `images` (rows × H·W·3) under the convolutions'
    /// parameters `conv` (weight, bias per layer).
    pub fn features<T: Float>(&self, conv: &[Var<T>], images: &Var<T>) -> Var<T> {
        let v = self.vision().expect("a vision network");
        let convs = self.convs();
        let mut x = images.clone();
        for (i, c) in convs.iter().enumerate() {
            x = c.forward(&x, &conv[2 * i], &conv[2 * i + 1]).relu();
        }
        let (h, w) = convs.last().expect("at least one convolution").out_hw();
        spatial_soft_argmax(&x, h, w, v.filters)
    }

    /// `demos` as the body reads them (see [`Network::observe`]); `adapt`, `context` and `loss`
    /// take prepared demonstrations.
    pub fn prepare<T: Float>(&self, p: &[Var<T>], demos: &[Demo<T>]) -> Vec<Demo<T>> {
        demos
            .iter()
            .map(|d| Demo {
                obs: self.observe(p, &d.obs, d.images.as_ref()),
                actions: d.actions.clone(),
                images: None,
            })
            .collect()
    }

    /// Unit keys of last hidden layers `h` (rows): a memory variant's keys and queries.
    fn keys<T: Float>(&self, p: &[Var<T>], h: &Var<T>) -> Var<T> {
        h.matmul(&p[self.memory_at()]).l2_normalize_rows(T::c(1e-12))
    }

    /// A memory variant's memory of (prepared) `demos` under (adapted) parameters `p`: each
    /// step's key and the expert's action there.
    fn recall<T: Float>(&self, p: &[Var<T>], demos: &[Demo<T>]) -> Recall<T> {
        let rows = |f: fn(&Demo<T>) -> &Var<T>| {
            Var::concat(&demos.iter().map(|d| f(d).clone()).collect::<Vec<_>>(), Axis::Rows)
        };
        let (obs, actions) = (rows(|d| &d.obs), rows(|d| &d.actions));
        if self.method == Method::MilLrre {
            let _constant = dynamics::no_grad();
            let keys = self.keys(p, &self.hidden(p, &obs));
            Recall::lrre(&self.memory(), keys.value(), actions.value())
        } else {
            Recall::attention(self.keys(p, &self.hidden(p, &obs)), actions)
        }
    }

    /// Actions for observations `obs` (rows) reading `recall`; given the expert's `targets`, an
    /// LRRE memory's lookup loss too.
    fn recall_act<T: Float>(
        &self,
        p: &[Var<T>],
        obs: &Var<T>,
        recall: &Recall<T>,
        targets: Option<&Var<T>>,
    ) -> (Var<T>, Option<Var<T>>) {
        let h = self.hidden(p, obs);
        let (read, lookup) = recall.read(&self.memory(), &self.keys(p, &h), targets.map(Var::value));
        (self.output(p, &h, Some(&read), false), lookup)
    }

    /// What the policy reads from `demos` with parameters `p`.
    pub fn context<T: Float>(&self, p: &[Var<T>], demos: &[Demo<T>]) -> Context<T> {
        match self.method {
            Method::Mil | Method::MilNoBt => Context::None,
            Method::MilLrre | Method::MilMatching => Context::Recall(self.recall(p, demos)),
            Method::Contextual => {
                let finals: Vec<Var<T>> = demos
                    .iter()
                    .map(|d| d.obs.slice(Axis::Rows, d.obs.shape().0 - 1, d.obs.shape().0))
                    .collect();
                Context::Final(Var::concat(&finals, Axis::Rows))
            }
            Method::Lstm => {
                let encs: Vec<Var<T>> = demos
                    .iter()
                    .map(|d| {
                        let e = self.encode(p, d);
                        e.slice(Axis::Rows, e.shape().0 - 1, e.shape().0)
                    })
                    .collect();
                Context::Encoding(Var::concat(&encs, Axis::Rows).mean_axis(Axis::Rows))
            }
            Method::LstmAttention => {
                let encs: Vec<Var<T>> = demos.iter().map(|d| self.encode(p, d)).collect();
                Context::Memory(Var::concat(&encs, Axis::Rows))
            }
        }
    }

    /// Actions (rows × A) for normalized observations `obs` (rows × OBS).
    pub fn act<T: Float>(&self, p: &[Var<T>], obs: &Var<T>, context: &Context<T>) -> Var<T> {
        self.act_with(p, obs, context, false)
    }

    fn act_with<T: Float>(&self, p: &[Var<T>], obs: &Var<T>, context: &Context<T>, inner: bool) -> Var<T> {
        let rows = obs.shape().0;
        match context {
            Context::None => self.body(p, obs, inner),
            Context::Final(finals) => {
                // Several demonstrations: the mean of the actions each one suggests.
                let k = finals.shape().0;
                let outs: Vec<Var<T>> = (0..k)
                    .map(|j| {
                        let c = finals
                            .slice(Axis::Rows, j, j + 1)
                            .broadcast_to((rows, self.feature_dim()));
                        self.body(p, &Var::concat(&[obs.clone(), c], Axis::Cols), inner)
                    })
                    .collect();
                outs[1..]
                    .iter()
                    .fold(outs[0].clone(), |a, b| a.add(b))
                    .mul_scalar(T::c(1.0 / k as f64))
            }
            Context::Encoding(e) => {
                let c = e.broadcast_to((rows, self.config.context));
                self.body(p, &Var::concat(&[obs.clone(), c], Axis::Cols), inner)
            }
            Context::Memory(m) => {
                let q = obs.matmul(&p[self.n_adapted() - 1]);
                let scores = q
                    .matmul_t(m, false, true)
                    .mul_scalar(T::c(1.0 / (self.config.context as f64).sqrt()));
                let read = scores.softmax_rows().matmul(m);
                self.body(p, &Var::concat(&[obs.clone(), read], Axis::Cols), inner)
            }
            Context::Recall(r) => self.recall_act(p, obs, r, None).0,
        }
    }

    /// The behavioural-cloning loss on demonstrations: mean((m·â − m·a)²); with an LRRE memory
    /// (outside the inner loss) plus `memory.loss_weight` times its lookup loss.
    pub fn loss<T: Float>(&self, p: &[Var<T>], context: &Context<T>, demos: &[Demo<T>], inner: bool) -> Var<T> {
        let m = self.config.loss_multiplier;
        let mut lookups = Vec::new();
        let losses: Vec<Var<T>> = demos
            .iter()
            .map(|d| {
                let actions = match context {
                    Context::Recall(r) if !inner => {
                        let (actions, lookup) = self.recall_act(p, &d.obs, r, Some(&d.actions));
                        lookups.extend(lookup);
                        actions
                    }
                    _ => self.act_with(p, &d.obs, context, inner),
                };
                actions.sub(&d.actions).square().mean()
            })
            .collect();
        let n = losses.len() as f64;
        let cloning = losses[1..]
            .iter()
            .fold(losses[0].clone(), |a, b| a.add(b))
            .mul_scalar(T::c(m * m / n));
        let weight = T::c(self.memory().loss_weight / n);
        lookups.iter().fold(cloning, |l, e| l.add(&e.mul_scalar(weight)))
    }

    /// The parameters the policy acts with after seeing (prepared) `demos`: for MIL, `inner_steps`
    /// clipped gradient steps on their loss (the gradient averaged over the demonstrations, each
    /// entry's step scaled by its learned scale if `learn_inner_lr`; differentiable in `theta`
    /// with `create_graph`; the scales and a vision policy's convolutions stay); the others act
    /// with `theta` itself.
    pub fn adapt<T: Float>(&self, theta: &[Var<T>], demos: &[Demo<T>], create_graph: bool) -> Vec<Var<T>> {
        if !self.method.is_mil() {
            return theta.to_vec();
        }
        let (alpha, clip) = (T::c(self.config.inner_lr), T::c(self.config.inner_clip));
        let n = self.n_adapted();
        let scales = self.learns_inner_lr().then(|| &theta[n..2 * n]);
        let mut phi = theta.to_vec();
        for _ in 0..self.config.inner_steps {
            let g = grad(&self.loss(&phi, &Context::None, demos, true), &phi[..n], create_graph);
            for (i, (p, g)) in phi.iter_mut().zip(&g).enumerate() {
                let step = match scales {
                    Some(s) => g.clip(-clip, clip).mul(&s[i]),
                    None => g.clip(-clip, clip),
                };
                *p = p.sub_scaled(&step, alpha);
            }
        }
        phi
    }

    /// The meta-training loss of one task: adapt on (or read) `support`, imitate `query`.
    pub fn task_loss<T: Float>(&self, theta: &[Var<T>], support: &[Demo<T>], query: &Demo<T>) -> Var<T> {
        let support = self.prepare(theta, support);
        let query = self.prepare(theta, std::slice::from_ref(query));
        self.prepared_task_loss(theta, &support, &query[0])
    }

    /// [`Network::task_loss`] on prepared demonstrations (the query's features do not depend on
    /// the adaptation: it leaves the convolutions as they are).
    pub fn prepared_task_loss<T: Float>(&self, theta: &[Var<T>], support: &[Demo<T>], query: &Demo<T>) -> Var<T> {
        let phi = self.adapt(theta, support, true);
        let context = self.context(&phi, support);
        self.loss(&phi, &context, std::slice::from_ref(query), false)
    }
}
