//! `limber.Planner`: a sampling planner over a learned model or the true one.

use crate::common::*;
use crate::env::PyEnv;
use crate::learner::PyLearner;

pub(crate) enum Over {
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
pub(crate) struct PyPlanner {
    pub(crate) over: Over,
    pub(crate) reward: BoxedReward,
    pub(crate) precision: Precision,
    pub(crate) window: usize,
    /// The model's predicted return of the latest plan's sequence.
    pub(crate) predicted_return: Option<f32>,
}

pub(crate) fn build<D: mpc::BatchDynamics + 'static>(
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
    #[pyo3(signature = (model, planner = "rs", candidates = mpc::budget::TRAINING.0, horizon = mpc::budget::TRAINING.1, seed = 0, refine = false, precision = "f32"))]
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
        let precision = crate::common::precision(precision)?;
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
