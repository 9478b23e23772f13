//! `limber.Learner` (a checkpoint and its rule, rolled out as `limber rollout` does), `limber.load`
//! and `limber.config`.

use crate::common::*;

/// A trained model (a checkpoint of `limber train`) with its update rule.
#[pyclass(module = "limber._limber", name = "Learner", frozen)]
pub(crate) struct PyLearner {
    pub(crate) checkpoint: PathBuf,
    pub(crate) learner: Learner,
    pub(crate) config: Config,
}

/// A rollout's per-step records as numpy arrays.
pub(crate) fn records<'py>(py: Python<'py>, r: &Rollout, files: Vec<String>) -> PyResult<Bound<'py, PyDict>> {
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
            task: task.map(crate::common::task).transpose()?,
            rules: rule.map(rule_kind).transpose()?.into_iter().collect(),
            seed,
            steps,
            precision: precision.map(crate::common::precision).transpose()?,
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
                        let o = run::rollout(&spec, &Quiet)?.remove(0);
                        let files = o.files.iter().map(|f| f.display().to_string()).collect();
                        (o.rollout, files)
                    }
                    None => (run::rollout_records(&spec, &Quiet)?.remove(0).1, vec![]),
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

/// The resolved config (TOML) of a preset or file for an env and rule, by the same pipeline as
/// `limber train` and `limber config show --toml`.
#[pyfunction]
#[pyo3(signature = (preset = "quick", config = None, env = None, rule = None, seed = None))]
pub(crate) fn config(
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

/// Loads a checkpoint (`runs/…/checkpoint.safetensors`).
#[pyfunction]
pub(crate) fn load(checkpoint: PathBuf) -> PyResult<PyLearner> {
    let (learner, ck) = Learner::load(&checkpoint, None).map_err(err)?;
    let config: Config = ck.meta("config").map_err(err)?;
    Ok(PyLearner {
        checkpoint,
        learner,
        config,
    })
}
