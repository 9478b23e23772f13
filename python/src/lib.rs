//! `limber._limber`: the Rust side of the `limber` Python package. Thin, as the command line is:
//! it parses, calls the library crates and hands back numpy arrays. Long calls (rollouts,
//! trainings, plans) release the GIL; every error is a `limber.LimberError` carrying the same
//! one-line message the command line prints.

use adapt::closed_loop::{planner_reward, Rollout};
use adapt::config::{Config, RuleKind};
use adapt::data::Path as Transitions;
use adapt::eval::EvalSpec;
use adapt::learner::Learner;
use adapt::model::Planning;
use adapt::oracle::TrueDynamics;
use dynamics::infer::Precision;
use envs::render::{Camera, RenderOptions, Renderer, Snapshot};
use envs::{Env, EnvKind, Task};
use limber::run::{self, EvalArgs, RolloutSpec};
use mpc::{PlannerKind, QpConfig};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString, PyTuple};
use std::path::PathBuf;

create_exception!(
    _limber,
    LimberError,
    PyException,
    "An error of Limber's, with its one-line message."
);

/// Any error of the library crates as a `LimberError`: its message, then each cause that the
/// message does not already say, on one line.
fn err(e: impl Into<anyhow::Error>) -> PyErr {
    let e = e.into();
    let mut line = e.to_string();
    for cause in e.chain().skip(1).map(|c| c.to_string()) {
        if !line.contains(&cause) {
            line = format!("{line}: {cause}");
        }
    }
    LimberError::new_err(line)
}

fn parse<T: std::str::FromStr>(what: &str, s: &str) -> PyResult<T>
where
    T::Err: std::fmt::Display,
{
    s.parse().map_err(|e| LimberError::new_err(format!("{what}: {e}")))
}

/// A test task letter (`"a"` … `"m"`) or the path of a task file.
fn task(spec: &str) -> PyResult<Task> {
    let mut letters = spec.chars();
    match (letters.next(), letters.next()) {
        (Some(id), None) => Task::builtin(id)
            .ok_or_else(|| LimberError::new_err(format!("no test task ({id}); `limber tasks` lists them"))),
        _ => Task::load(std::path::Path::new(spec)).map_err(err),
    }
}

/// The `numpy` module, imported once.
fn numpy_module(py: Python<'_>) -> PyResult<&Bound<'_, PyModule>> {
    static NUMPY: pyo3::sync::PyOnceLock<Py<PyModule>> = pyo3::sync::PyOnceLock::new();
    NUMPY
        .get_or_try_init(py, || Ok::<_, PyErr>(py.import("numpy")?.unbind()))
        .map(|m| m.bind(py))
}

/// The reward planners take, boxed so that planners over any model can share its type.
type BoxedReward = Box<dyn Fn(&[f32], &[f32], &[f32], &mut [f32]) + Sync + Send>;

fn boxed_reward(env: &Env) -> BoxedReward {
    Box::new(planner_reward(env))
}

/// MuJoCo's offscreen renderer of one env, bound to the thread that made it.
#[pyclass(unsendable, module = "limber._limber")]
struct EnvRenderer(Renderer);

/// An episode as its reset seed and the actions stepped since (row after row).
type Episode = (u64, Vec<f64>);

/// One MuJoCo environment with GrBAL's observations, rewards and perturbations.
#[pyclass(module = "limber._limber", name = "Env")]
struct PyEnv {
    env: Env,
    /// What the env was made from (its schedule, its own MJCF if any).
    task: Task,
    /// The episode so far: a pickled or copied env replays it, so the copy is exact, its
    /// perturbation schedule included.
    episode: Option<Episode>,
    /// The task's episode length.
    steps: usize,
    description: String,
    /// Made at the first `render` (its EGL context belongs to the thread that made it, so it
    /// lives in an object of its own and the env itself can be pickled on any thread).
    renderer: Option<Py<EnvRenderer>>,
    /// `reward_<term>` for every reward term, made at the first step.
    reward_keys: Vec<Py<PyString>>,
}

impl PyEnv {
    fn of(task: Task) -> PyResult<Self> {
        Ok(Self {
            env: task.env().map_err(err)?,
            steps: task.steps(),
            description: task.describe(),
            task,
            episode: None,
            renderer: None,
            reward_keys: vec![],
        })
    }
}

#[pymethods]
impl PyEnv {
    /// `env`: cheetah, cheetah-slope, cheetah-pier, ant or arm; `task`: a test task's letter or a
    /// task file (its env is the env, its schedule the perturbation).
    #[new]
    #[pyo3(signature = (env = None, task = None))]
    fn new(env: Option<&str>, task: Option<&str>) -> PyResult<Self> {
        let kind: Option<EnvKind> = env.map(|e| parse("env", e)).transpose()?;
        let t = match (task.map(self::task).transpose()?, kind) {
            (Some(t), Some(k)) if k != t.env => {
                let name = task.unwrap_or_default();
                return Err(LimberError::new_err(format!(
                    "task {name} is for env {}, not {k}",
                    t.env
                )));
            }
            (Some(t), _) => t,
            (None, Some(env)) => Task::unperturbed(env),
            (None, None) => return Err(LimberError::new_err("an env or a task is needed")),
        };
        Self::of(t)
    }

    /// Starts an episode; the same seed and actions give the identical trajectory.
    fn reset<'py>(&mut self, py: Python<'py>, seed: u64) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let obs = self.env.reset(seed).map_err(err)?;
        self.episode = Some((seed, vec![]));
        Ok(obs.into_pyarray(py))
    }

    /// Pickling (and `copy.deepcopy`) makes the env anew from its env's name, then
    /// `__setstate__` gives it the task and the episode.
    fn __getnewargs__(&self) -> (&'static str,) {
        (self.env.kind().name(),)
    }

    /// The task as JSON, and the episode so far (its seed and actions), or `None` before a reset.
    fn __getstate__(&self) -> PyResult<(String, Option<Episode>)> {
        Ok((serde_json::to_string(&self.task).map_err(err)?, self.episode.clone()))
    }

    fn __setstate__(&mut self, state: (String, Option<Episode>)) -> PyResult<()> {
        let (task, episode) = state;
        let task: Task = serde_json::from_str(&task)
            .map_err(|e| LimberError::new_err(format!("unpickling an Env: its task: {e}")))?;
        *self = Self::of(task)?;
        if let Some((seed, actions)) = episode {
            self.env.reset(seed).map_err(err)?;
            for a in actions.chunks_exact(self.env.act_dim()) {
                self.env.step(a).map_err(err)?;
            }
            self.episode = Some((seed, actions));
        }
        Ok(())
    }

    /// One control step, as Gymnasium's `step` returns it: (observation, reward, terminated
    /// (always False), truncated (after the task's steps), info with every reward term as
    /// `reward_<name>` and `perturbation`, the one that took effect at this step or None).
    /// `action`: A values in [-1, 1], any array-like (a contiguous float64 array is not copied).
    fn step<'py>(&mut self, py: Python<'py>, action: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyTuple>> {
        let converted;
        let action: &[f64] = match action.cast::<PyArray1<f64>>() {
            // SAFETY: the values are read at once, under the GIL, and no Rust code holds a
            // mutable view of a Python array; this skips numpy's borrow registry, which cost a
            // tenth of a step (python/bench/step.py).
            Ok(a) if a.is_contiguous() => unsafe { a.as_slice()? },
            _ => {
                let a = numpy_module(py)?
                    .call_method1(intern!(py, "ascontiguousarray"), (action, intern!(py, "float64")))?;
                converted = a.cast::<PyArray1<f64>>()?.to_vec()?;
                &converted
            }
        };
        let step = self.env.step(action).map_err(err)?;
        if let Some((_, actions)) = &mut self.episode {
            actions.extend_from_slice(action);
        }
        if self.reward_keys.is_empty() {
            self.reward_keys = step
                .info
                .reward_terms
                .iter()
                .map(|(name, _)| PyString::new(py, &format!("reward_{name}")).unbind())
                .collect();
        }
        let info = PyDict::new(py);
        for (key, (_, value)) in self.reward_keys.iter().zip(&step.info.reward_terms) {
            info.set_item(key.bind(py), value)?;
        }
        info.set_item(intern!(py, "perturbation"), step.info.event.map(|p| p.describe()))?;
        let obs = PyArray1::from_slice(py, &step.obs);
        let truncated = self.env.t() >= self.steps;
        (obs, step.reward, false, truncated, info).into_pyobject(py)
    }

    /// The current frame, RGB, height × width × 3 (MuJoCo's offscreen renderer; EGL needed).
    #[pyo3(signature = (width = 320, height = 240, camera = "auto"))]
    fn render<'py>(
        &mut self,
        py: Python<'py>,
        width: usize,
        height: usize,
        camera: &str,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let options = RenderOptions {
            width,
            height,
            camera: parse::<Camera>("camera", camera)?,
            shadows: false,
        };
        if self
            .renderer
            .as_ref()
            .is_none_or(|r| r.borrow(py).0.options() != &options)
        {
            let renderer = Renderer::new(&self.env, &options).map_err(err)?;
            self.renderer = Some(Py::new(py, EnvRenderer(renderer))?);
        }
        let renderer = self.renderer.as_ref().expect("made above");
        let rgb = renderer
            .borrow_mut(py)
            .0
            .render(&Snapshot::of(&self.env))
            .map_err(err)?
            .to_vec();
        Ok(numpy::ndarray::Array3::from_shape_vec((height, width, 3), rgb)
            .expect("width × height × 3 bytes")
            .into_pyarray(py))
    }

    #[getter]
    fn kind(&self) -> &'static str {
        self.env.kind().name()
    }
    #[getter]
    fn obs_dim(&self) -> usize {
        self.env.obs_dim()
    }
    #[getter]
    fn act_dim(&self) -> usize {
        self.env.act_dim()
    }
    /// Seconds per control step.
    #[getter]
    fn dt(&self) -> f64 {
        self.env.dt()
    }
    /// The task's episode length in control steps.
    #[getter]
    fn steps(&self) -> usize {
        self.steps
    }
    /// Control steps since the last reset.
    #[getter]
    fn t(&self) -> usize {
        self.env.t()
    }
    #[getter]
    fn description(&self) -> &str {
        &self.description
    }
    #[getter]
    fn observation_names(&self) -> Vec<String> {
        self.env.observation_layout().to_vec()
    }

    /// Resets with `seed`, steps the rows of `actions` in Rust alone and returns the seconds the
    /// steps took: the baseline of the Python wrapper's cost (`python/bench/step.py` steps the same
    /// actions from Python, so both follow the same trajectory).
    fn bench_steps(&mut self, py: Python<'_>, actions: PyReadonlyArray2<'_, f64>, seed: u64) -> PyResult<f64> {
        let actions = actions.as_array().to_owned();
        if actions.ncols() != self.env.act_dim() {
            return Err(LimberError::new_err(format!(
                "bench_steps: actions of {} values, the env takes {}",
                actions.ncols(),
                self.env.act_dim()
            )));
        }
        let env = &mut self.env;
        let seconds = py
            .detach(|| {
                env.reset(seed)?;
                let clock = std::time::Instant::now();
                for a in actions.rows() {
                    std::hint::black_box(env.step(a.as_slice().expect("rows of an owned array"))?);
                }
                Ok(clock.elapsed().as_secs_f64())
            })
            .map_err(|e: envs::EnvError| err(e))?;
        self.episode = Some((seed, actions.into_iter().collect()));
        Ok(seconds)
    }
}

/// A trained model (a checkpoint of `limber train`) with its update rule.
#[pyclass(module = "limber._limber", name = "Learner", frozen)]
struct PyLearner {
    checkpoint: PathBuf,
    learner: Learner,
    config: Config,
}

fn rule_kind(name: &str) -> PyResult<RuleKind> {
    parse("rule", name)
}

fn precision(name: &str) -> PyResult<Precision> {
    serde_json::from_value(serde_json::Value::String(name.into()))
        .map_err(|_| LimberError::new_err(format!("precision: unknown precision '{name}' (f32 or bf16)")))
}

/// A rollout's per-step records as numpy arrays.
fn records<'py>(py: Python<'py>, r: &Rollout, files: Vec<String>) -> PyResult<Bound<'py, PyDict>> {
    let rows = |f: &dyn Fn(&adapt::closed_loop::StepRecord) -> &[f64]| -> PyResult<Bound<'py, PyArray2<f64>>> {
        let width = r.records.first().map_or(0, |s| f(s).len());
        let flat: Vec<f64> = r.records.iter().flat_map(|s| f(s).iter().copied()).collect();
        Ok(numpy::ndarray::Array2::from_shape_vec((r.records.len(), width), flat)
            .expect("one row per step")
            .into_pyarray(py))
    };
    let column = |f: &dyn Fn(&adapt::closed_loop::StepRecord) -> f64| -> Bound<'py, PyArray1<f64>> {
        r.records.iter().map(f).collect::<Vec<_>>().into_pyarray(py)
    };
    let d = PyDict::new(py);
    d.set_item("observations", rows(&|s| &s.obs)?)?;
    d.set_item("actions", rows(&|s| &s.action)?)?;
    d.set_item("rewards", column(&|s| s.reward))?;
    let terms = PyDict::new(py);
    if let Some(first) = r.records.first() {
        for (i, (name, _)) in first.reward_terms.iter().enumerate() {
            terms.set_item(name, column(&|s| s.reward_terms[i].1))?;
        }
    }
    d.set_item("reward_terms", terms)?;
    d.set_item("pre_error", column(&|s| s.pre_error.unwrap_or(f64::NAN)))?;
    d.set_item("post_error", column(&|s| s.post_error.unwrap_or(f64::NAN)))?;
    d.set_item("adapt_ms", column(&|s| s.adapt_ms))?;
    d.set_item("plan_ms", column(&|s| s.plan_ms))?;
    d.set_item("env_ms", column(&|s| s.env_ms))?;
    d.set_item("events", r.records.iter().map(|s| s.event.clone()).collect::<Vec<_>>())?;
    d.set_item("error_horizon", r.error_horizon)?;
    d.set_item("total_return", r.total_return)?;
    d.set_item("files", files)?;
    Ok(d)
}

#[pymethods]
impl PyLearner {
    /// One closed-loop rollout, exactly as `limber rollout` runs it (the same seed gives the same
    /// records to the bit). With `out`, writes the same run folder as the command line.
    #[pyo3(signature = (task = None, seed = 0, steps = None, rule = None, planner = None, candidates = None, horizon = None, precision = None, out = None))]
    #[allow(clippy::too_many_arguments)]
    fn rollout<'py>(
        &self,
        py: Python<'py>,
        task: Option<&str>,
        seed: u64,
        steps: Option<usize>,
        rule: Option<&str>,
        planner: Option<&str>,
        candidates: Option<usize>,
        horizon: Option<usize>,
        precision: Option<&str>,
        out: Option<PathBuf>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let spec = RolloutSpec {
            checkpoint: self.checkpoint.clone(),
            ensemble: vec![],
            task: task.map(self::task).transpose()?,
            rules: rule.map(rule_kind).transpose()?.into_iter().collect(),
            seed,
            steps,
            precision: precision.map(self::precision).transpose()?,
            planner: planner.map(|p| parse::<PlannerKind>("planner", p)).transpose()?,
            budget: (candidates, horizon),
            adaptation: (None, None),
            video: None,
            out: out.clone().unwrap_or_default(),
        };
        let (rollout, files) = py
            .detach(|| -> anyhow::Result<(Rollout, Vec<String>)> {
                Ok(match &out {
                    Some(_) => {
                        let o = run::rollout(&spec)?.remove(0);
                        let files = o.files.iter().map(|f| f.display().to_string()).collect();
                        (o.rollout, files)
                    }
                    None => (run::rollout_records(&spec)?.remove(0).1, vec![]),
                })
            })
            .map_err(err)?;
        records(py, &rollout, files)
    }

    /// The env the model was trained for.
    #[getter]
    fn env(&self) -> &'static str {
        self.learner.arch.env.name()
    }
    /// Its update rule: mb, de, gbac or rbac.
    #[getter]
    fn rule(&self) -> String {
        self.learner.rule.kind.name().to_string()
    }
    #[getter]
    fn checkpoint(&self) -> String {
        self.checkpoint.display().to_string()
    }
    /// The config it was trained with, as TOML.
    #[getter]
    fn config(&self) -> String {
        self.config.to_toml()
    }
}

/// Loads a checkpoint (`runs/…/checkpoint.safetensors`).
/// The resolved config (TOML) of a preset or file for an env and rule, by the same pipeline as
/// `limber train` and `limber config show --toml`.
#[pyfunction]
#[pyo3(signature = (preset = "quick", config = None, env = None, rule = None, seed = None))]
fn config(
    preset: &str,
    config: Option<PathBuf>,
    env: Option<&str>,
    rule: Option<&str>,
    seed: Option<u64>,
) -> PyResult<String> {
    let env = env.map(|e| parse("env", e)).transpose()?;
    let rule = rule.map(rule_kind).transpose()?;
    Ok(run::train_config(preset, config.as_deref(), env, rule, seed)
        .map_err(err)?
        .to_toml())
}

#[pyfunction]
fn load(checkpoint: PathBuf) -> PyResult<PyLearner> {
    let (learner, ck) = Learner::load(&checkpoint, None).map_err(err)?;
    let config: Config = ck.meta("config").map_err(err)?;
    Ok(PyLearner {
        checkpoint,
        learner,
        config,
    })
}

enum Over {
    /// A learned model, adapted with the learner's rule on the transitions a plan is given.
    Learned {
        learner: Py<PyLearner>,
        planner: Box<dyn mpc::Planner<Planning, BoxedReward> + Send>,
    },
    /// MuJoCo itself, from the env's state at each plan.
    True(Box<dyn mpc::Planner<TrueDynamics, BoxedReward> + Send>),
}

/// A sampling planner (rs, cem, icem or mppi, optionally QP-refined) over a learned or the true
/// model. It keeps its warm start from plan to plan, as in the closed loop.
#[pyclass(unsendable, module = "limber._limber", name = "Planner")]
struct PyPlanner {
    over: Over,
    reward: BoxedReward,
    precision: Precision,
    window: usize,
    /// The model's predicted return of the latest plan's sequence.
    predicted_return: Option<f32>,
}

fn build<D: mpc::BatchDynamics + 'static>(
    kind: &str,
    candidates: usize,
    horizon: usize,
    action_dim: usize,
    seed: u64,
    refine: bool,
) -> PyResult<Box<dyn mpc::Planner<D, BoxedReward> + Send>> {
    if candidates == 0 || horizon == 0 {
        return Err(LimberError::new_err(
            "planner: candidates and horizon must be at least 1",
        ));
    }
    Ok(parse::<PlannerKind>("planner", kind)?.build(
        candidates,
        horizon,
        action_dim,
        seed,
        refine.then(QpConfig::default),
    ))
}

#[pymethods]
impl PyPlanner {
    /// Over a learned model: `model` is a `Learner`; over the true model: an `Env`.
    #[new]
    #[pyo3(signature = (model, planner = "rs", candidates = 1000, horizon = 10, seed = 0, refine = false, precision = "f32"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        model: &Bound<'_, PyAny>,
        planner: &str,
        candidates: usize,
        horizon: usize,
        seed: u64,
        refine: bool,
        precision: &str,
    ) -> PyResult<Self> {
        let precision = self::precision(precision)?;
        if let Ok(learner) = model.cast::<PyLearner>() {
            let l = learner.get();
            let env = Env::new(l.learner.arch.env).map_err(err)?;
            let window = l.config.train.m;
            return Ok(Self {
                over: Over::Learned {
                    learner: learner.clone().unbind(),
                    planner: build(planner, candidates, horizon, env.act_dim(), seed, refine)?,
                },
                reward: boxed_reward(&env),
                precision,
                window,
                predicted_return: None,
            });
        }
        let env = model
            .cast::<PyEnv>()
            .map_err(|_| {
                LimberError::new_err("planner: the model is a Learner (limber.load) or an Env (the true model)")
            })?
            .borrow();
        Ok(Self {
            over: Over::True(build(planner, candidates, horizon, env.env.act_dim(), seed, refine)?),
            reward: boxed_reward(&env.env),
            precision,
            window: 0,
            predicted_return: None,
        })
    }

    /// The action to take now. Over a learned model: from observation `state`, adapting the
    /// model on the newest transitions first when given (`observations` (N+1) × O with the last
    /// row `state`, `actions` N × A; the rule's window M of them). Over the true model: `state`
    /// is the `Env`, planned from its physics state.
    #[pyo3(signature = (state, observations = None, actions = None))]
    fn plan<'py>(
        &mut self,
        py: Python<'py>,
        state: &Bound<'py, PyAny>,
        observations: Option<PyReadonlyArray2<'py, f64>>,
        actions: Option<PyReadonlyArray2<'py, f64>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let reward = &self.reward;
        let (action, predicted): (Vec<f32>, f32) = match &mut self.over {
            Over::Learned { learner, planner } => {
                let l = &learner.get().learner;
                let s: Vec<f32> = state
                    .extract::<PyReadonlyArray1<f64>>()?
                    .as_slice()?
                    .iter()
                    .map(|&v| v as f32)
                    .collect();
                if s.len() != l.arch.obs {
                    return Err(LimberError::new_err(format!(
                        "plan: a state of {} values, the model's env has {}",
                        s.len(),
                        l.arch.obs
                    )));
                }
                let recent = match (observations, actions) {
                    (Some(o), Some(a)) => {
                        let (o, a) = (o.as_array(), a.as_array());
                        if o.ncols() != l.arch.obs || a.ncols() != l.arch.act || o.nrows() != a.nrows() + 1 {
                            return Err(LimberError::new_err(format!(
                                "plan: observations must be (N+1) × {}, actions N × {}; got {:?} and {:?}",
                                l.arch.obs,
                                l.arch.act,
                                o.shape(),
                                a.shape()
                            )));
                        }
                        let n = a.nrows();
                        let path = Transitions {
                            obs: o.iter().copied().collect(),
                            act: a.iter().copied().collect(),
                        };
                        let start = n.saturating_sub(self.window);
                        Some(path.transitions(start, n - start, l.arch.obs, l.arch.act))
                    }
                    (None, None) => None,
                    _ => {
                        return Err(LimberError::new_err(
                            "plan: give both observations and actions, or neither",
                        ))
                    }
                };
                let precision = self.precision;
                py.detach(|| {
                    let params = match &recent {
                        Some(batch) => l.adapt(&l.rule, batch),
                        None => l.params.clone(),
                    };
                    let plan = planner.plan(&l.planning(&params, precision), reward, &s);
                    (plan.action.to_vec(), plan.predicted_return)
                })
            }
            Over::True(planner) => {
                let env = state
                    .cast::<PyEnv>()
                    .map_err(|_| LimberError::new_err("plan: over the true model, the state is the Env"))?
                    .borrow();
                let model = TrueDynamics::new(&env.env);
                let s: Vec<f32> = env.env.observation().iter().map(|&v| v as f32).collect();
                py.detach(|| {
                    let plan = planner.plan(&model, reward, &s);
                    (plan.action.to_vec(), plan.predicted_return)
                })
            }
        };
        self.predicted_return = Some(predicted);
        Ok(action.iter().map(|&v| v as f64).collect::<Vec<_>>().into_pyarray(py))
    }

    /// The model's predicted return of the latest plan's action sequence (None before a plan).
    #[getter]
    fn predicted_return(&self) -> Option<f32> {
        self.predicted_return
    }

    /// Forgets the warm start (a new episode).
    fn reset(&mut self) {
        match &mut self.over {
            Over::Learned { planner, .. } => planner.reset(),
            Over::True(planner) => planner.reset(),
        }
    }
}

/// The comparison of `limber eval`, taken apart into jobs that can run anywhere (`limber.ray`):
/// models to train, rollouts to run, the table from the cached rollouts.
#[pyclass(module = "limber._limber", name = "Eval", frozen)]
struct PyEval {
    spec: EvalSpec,
    /// The run folder's lock, once `lock()` took it (held until this object goes).
    lock: std::sync::Mutex<Option<adapt::runlock::RunLock>>,
}

#[pymethods]
impl PyEval {
    /// The arguments of `limber eval`, by the same names.
    #[new]
    #[pyo3(signature = (out, preset = "quick", config = None, planner = None, tasks = None, task_files = vec![], methods = None, seeds = 3, seed = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        out: PathBuf,
        preset: &str,
        config: Option<PathBuf>,
        planner: Option<&str>,
        tasks: Option<String>,
        task_files: Vec<PathBuf>,
        methods: Option<Vec<String>>,
        seeds: usize,
        seed: Option<u64>,
    ) -> PyResult<Self> {
        if seeds == 0 {
            return Err(LimberError::new_err("seeds: at least 1"));
        }
        let methods =
            methods.unwrap_or_else(|| adapt::eval::Method::ALL.iter().map(|m| m.name().to_string()).collect());
        let spec = run::eval_spec(&EvalArgs {
            preset: preset.into(),
            config,
            planner: planner.map(|p| parse("planner", p)).transpose()?,
            tasks,
            task_files,
            methods,
            seeds,
            seed,
            out,
        })
        .map_err(err)?;
        Ok(Self {
            spec,
            lock: std::sync::Mutex::new(None),
        })
    }

    /// Takes the run folder's lock, as `limber eval` does while it writes: another writer of
    /// OUT is refused (naming this process) until this `Eval` is dropped or `unlock()`ed.
    fn lock(&self) -> PyResult<()> {
        let mut held = self.lock.lock().expect("the lock's mutex");
        if held.is_none() {
            *held = Some(adapt::runlock::RunLock::acquire(&self.spec.dir).map_err(err)?);
        }
        Ok(())
    }

    /// Gives the run folder's lock back.
    fn unlock(&self) {
        *self.lock.lock().expect("the lock's mutex") = None;
    }

    /// The models the missing rollouts need, by name (their folders under `OUT/models/`).
    fn models(&self) -> PyResult<Vec<String>> {
        let plan = self.spec.plan().map_err(err)?;
        Ok(plan.models().map_err(err)?.into_iter().map(|m| m.name).collect())
    }

    /// The rollouts not cached yet: (cache file relative to OUT, model name or None).
    fn missing(&self) -> PyResult<Vec<(String, Option<String>)>> {
        let plan = self.spec.plan().map_err(err)?;
        Ok(plan
            .missing()
            .into_iter()
            .map(|j| (j.file.display().to_string(), j.model.clone()))
            .collect())
    }

    /// Trains model `name` into `dir` (resuming a killed training there).
    fn train(&self, py: Python<'_>, name: &str, dir: PathBuf) -> PyResult<()> {
        let plan = self.spec.jobs_plan().map_err(err)?;
        let job = plan
            .model(name)
            .map_err(err)?
            .ok_or_else(|| LimberError::new_err(format!("eval: no model {name} in this table")))?;
        py.detach(|| job.run(&dir).map(|_| ())).map_err(err)
    }

    /// Runs the rollout cached as `file`, with the model in `model_dir` (None for the true
    /// model), and returns what its cache file holds.
    #[pyo3(signature = (file, model_dir = None))]
    fn rollout(&self, py: Python<'_>, file: &str, model_dir: Option<PathBuf>) -> PyResult<String> {
        let plan = self.spec.jobs_plan().map_err(err)?;
        let job = self.job(&plan, file)?;
        let learner = model_dir
            .map(|d| Learner::load(&d.join("checkpoint.safetensors"), None).map(|(l, _)| l))
            .transpose()
            .map_err(err)?;
        py.detach(|| plan.run_rollout(job, learner.as_ref())).map_err(err)
    }

    /// Stores a rollout's outcome in OUT (atomically); returns the progress line.
    fn store(&self, file: &str, text: &str) -> PyResult<String> {
        let plan = self.spec.jobs_plan().map_err(err)?;
        plan.store(self.job(&plan, file)?, text).map_err(err)
    }

    /// Writes eval.md, eval.json and the charts from the cached rollouts exactly as `limber eval`
    /// does (training and running whatever is still missing here), and returns eval.json's rows.
    fn report(&self, py: Python<'_>) -> PyResult<String> {
        let locked = self.lock.lock().expect("the lock's mutex").is_some();
        py.detach(|| {
            if locked {
                run::eval_files_locked(&self.spec)
            } else {
                run::eval_files(&self.spec)
            }
        })
        .map(|(_, rows)| rows.to_string())
        .map_err(err)
    }
}

impl PyEval {
    fn job<'a>(&self, plan: &'a adapt::eval::Plan<'_>, file: &str) -> PyResult<&'a adapt::eval::RolloutJob> {
        plan.jobs()
            .find(|j| j.file == std::path::Path::new(file))
            .ok_or_else(|| LimberError::new_err(format!("eval: no rollout {file} in this table")))
    }
}

#[pymodule]
fn _limber(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("LimberError", m.py().get_type::<LimberError>())?;
    m.add_class::<PyEnv>()?;
    m.add_class::<PyLearner>()?;
    m.add_class::<PyPlanner>()?;
    m.add_class::<PyEval>()?;
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(config, m)?)?;
    m.add("ENVS", EnvKind::ALL.iter().map(|k| k.name()).collect::<Vec<_>>())?;
    let steps = PyDict::new(m.py());
    for kind in EnvKind::ALL {
        steps.set_item(kind.name(), Task::unperturbed(kind).steps())?;
    }
    m.add("EPISODE_STEPS", steps)?;
    Ok(())
}
