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
use runlib::eval::EvalArgs;
use runlib::progress::Quiet;
use runlib::run::{self, RolloutSpec};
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

fn rule_kind(name: &str) -> PyResult<RuleKind> {
    parse("rule", name)
}

fn precision(name: &str) -> PyResult<Precision> {
    serde_json::from_value(serde_json::Value::String(name.into()))
        .map_err(|_| LimberError::new_err(format!("precision: unknown precision '{name}' (f32 or bf16)")))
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

mod env;
mod eval;
mod learner;
mod planner;

use env::PyEnv;
use eval::PyEval;
use learner::{config, load, PyLearner};
use planner::PyPlanner;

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
