//! What the extension's classes share, as one prelude: the crates' types they convert, the
//! `LimberError` every failure becomes, and the parsers of names and task specs.

pub(crate) use adapt::closed_loop::{planner_reward, Rollout};
pub(crate) use adapt::config::{Config, RuleKind};
pub(crate) use adapt::data::Path as Transitions;
pub(crate) use adapt::eval::EvalSpec;
pub(crate) use adapt::learner::Learner;
pub(crate) use adapt::model::Planning;
pub(crate) use adapt::oracle::TrueDynamics;
pub(crate) use dynamics::infer::Precision;
pub(crate) use envs::render::{Camera, RenderOptions, Renderer, Snapshot};
pub(crate) use envs::{Env, EnvKind, Task};
pub(crate) use mpc::{PlannerKind, QpConfig};
pub(crate) use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
pub(crate) use pyo3::create_exception;
pub(crate) use pyo3::exceptions::PyException;
pub(crate) use pyo3::intern;
pub(crate) use pyo3::prelude::*;
pub(crate) use pyo3::types::{PyDict, PyString, PyTuple};
pub(crate) use runlib::eval::EvalArgs;
pub(crate) use runlib::progress::Quiet;
pub(crate) use runlib::run::{self, RolloutSpec};
pub(crate) use std::path::PathBuf;

create_exception!(
    _limber,
    LimberError,
    PyException,
    "An error of Limber's, with its one-line message."
);

/// Any error of the library crates as a `LimberError`: its message, then each cause that the
/// message does not already say, on one line.
pub(crate) fn err(e: impl Into<anyhow::Error>) -> PyErr {
    let e = e.into();
    let mut line = e.to_string();
    for cause in e.chain().skip(1).map(|c| c.to_string()) {
        if !line.contains(&cause) {
            line = format!("{line}: {cause}");
        }
    }
    LimberError::new_err(line)
}

pub(crate) fn parse<T: std::str::FromStr>(what: &str, s: &str) -> PyResult<T>
where
    T::Err: std::fmt::Display,
{
    s.parse().map_err(|e| LimberError::new_err(format!("{what}: {e}")))
}

/// A test task letter (`"a"` … `"m"`) or the path of a task file.
pub(crate) fn task(spec: &str) -> PyResult<Task> {
    let mut letters = spec.chars();
    match (letters.next(), letters.next()) {
        (Some(id), None) => Task::builtin(id)
            .ok_or_else(|| LimberError::new_err(format!("no test task ({id}); `limber tasks` lists them"))),
        _ => Task::load(std::path::Path::new(spec)).map_err(err),
    }
}

pub(crate) fn rule_kind(name: &str) -> PyResult<RuleKind> {
    parse("rule", name)
}

pub(crate) fn precision(name: &str) -> PyResult<Precision> {
    serde_json::from_value(serde_json::Value::String(name.into()))
        .map_err(|_| LimberError::new_err(format!("precision: unknown precision '{name}' (f32 or bf16)")))
}

/// The `numpy` module, imported once.
pub(crate) fn numpy_module(py: Python<'_>) -> PyResult<&Bound<'_, PyModule>> {
    static NUMPY: pyo3::sync::PyOnceLock<Py<PyModule>> = pyo3::sync::PyOnceLock::new();
    NUMPY
        .get_or_try_init(py, || Ok::<_, PyErr>(py.import("numpy")?.unbind()))
        .map(|m| m.bind(py))
}

/// The reward planners take, boxed so that planners over any model can share its type.
pub(crate) type BoxedReward = Box<dyn Fn(&[f32], &[f32], &[f32], &mut [f32]) + Sync + Send>;

pub(crate) fn boxed_reward(env: &Env) -> BoxedReward {
    Box::new(planner_reward(env))
}
