//! `limber._limber`: the Rust side of the `limber` Python package. Thin, as the command line is:
//! it parses, calls the library crates and hands back numpy arrays. Long calls (rollouts,
//! trainings, plans) release the GIL; every error is a `limber.LimberError` carrying the same
//! one-line message the command line prints.

mod common;
mod env;
mod eval;
mod learner;
mod planner;

use common::LimberError;
use envs::{EnvKind, Task};
use pyo3::prelude::*;
use pyo3::types::PyDict;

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
