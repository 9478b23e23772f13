//! `limber.Env`: one MuJoCo environment as the Gymnasium wrapper steps it; pickled by its task and episode.

use crate::common::*;

/// MuJoCo's offscreen renderer of one env, bound to the thread that made it.
#[pyclass(unsendable, module = "limber._limber")]
pub(crate) struct EnvRenderer(Renderer);

/// An episode as its reset seed and the actions stepped since (row after row).
pub(crate) type Episode = (u64, Vec<f64>);

/// One MuJoCo environment with GrBAL's observations, rewards and perturbations.
#[pyclass(module = "limber._limber", name = "Env")]
pub(crate) struct PyEnv {
    pub(crate) env: Env,
    /// What the env was made from (its schedule, its own MJCF if any).
    pub(crate) task: Task,
    /// The episode so far: a pickled or copied env replays it, so the copy is exact, its
    /// perturbation schedule included.
    pub(crate) episode: Option<Episode>,
    /// The task's episode length.
    pub(crate) steps: usize,
    pub(crate) description: String,
    /// Made at the first `render` (its EGL context belongs to the thread that made it, so it
    /// lives in an object of its own and the env itself can be pickled on any thread).
    pub(crate) renderer: Option<Py<EnvRenderer>>,
    /// `reward_<term>` for every reward term, made at the first step.
    pub(crate) reward_keys: Vec<Py<PyString>>,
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
        let t = match (task.map(crate::common::task).transpose()?, kind) {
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
