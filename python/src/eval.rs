//! `limber.Eval`: `limber eval` taken apart into jobs for `limber.ray`.

use crate::common::*;

/// The comparison of `limber eval`, taken apart into jobs that can run anywhere (`limber.ray`):
/// models to train, rollouts to run, the table from the cached rollouts.
#[pyclass(module = "limber._limber", name = "Eval", frozen)]
pub(crate) struct PyEval {
    pub(crate) spec: EvalSpec,
    /// The run folder's lock, once `lock()` took it (held until this object goes).
    pub(crate) lock: std::sync::Mutex<Option<adapt::runlock::RunLock>>,
}

#[pymethods]
impl PyEval {
    /// The arguments of `limber eval`, by the same names.
    #[new]
    #[pyo3(signature = (out, preset = "quick", config = None, planner = None, tasks = None, task_files = vec![], methods = None, seeds = 3, train_seeds = 1, seed = None))]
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
        train_seeds: usize,
        seed: Option<u64>,
    ) -> PyResult<Self> {
        if seeds == 0 || train_seeds == 0 {
            return Err(LimberError::new_err("seeds and train_seeds: at least 1 each"));
        }
        let methods =
            methods.unwrap_or_else(|| adapt::eval::Method::ALL.iter().map(|m| m.name().to_string()).collect());
        let spec = runlib::eval::eval_spec(&EvalArgs {
            preset: preset.into(),
            config,
            planner: planner.map(|p| parse("planner", p)).transpose()?,
            tasks,
            task_files,
            methods,
            seeds,
            train_seeds,
            // Ray trains the models the eval needs as tasks of their own.
            trained_only: false,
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
    /// does (training and running whatever is still missing here), and returns eval.json's text.
    fn report(&self, py: Python<'_>) -> PyResult<String> {
        let locked = self.lock.lock().expect("the lock's mutex").is_some();
        py.detach(|| {
            if locked {
                runlib::eval::eval_files_locked(&self.spec, &Quiet)
            } else {
                runlib::eval::eval_files(&self.spec, &Quiet)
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
