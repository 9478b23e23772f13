//! Rollouts with the true dynamics, in parallel: one simulation per rayon thread over a shared,
//! read-only copy of an env's (perturbed) model. This is the ground truth for the oracle planner.

use crate::env::{Controls, Env, EnvState, ObsSpec};
use crate::mujoco::SharedSim;
use rayon::prelude::*;
use std::sync::Mutex;

/// One thread's simulation of a [`TrueModel`].
pub struct TrueSim {
    sim: SharedSim,
    ctrl: Vec<f64>,
    action: Vec<f64>,
}

/// The true model of an env as it is now (its perturbation, its disabled actions).
pub struct TrueModel {
    workers: Vec<Mutex<(SharedSim, Vec<f64>)>>,
    physics_len: usize,
    obs: ObsSpec,
    controls: Controls,
    frame_skip: usize,
    act_dim: usize,
}

impl TrueModel {
    /// A snapshot of `env`'s model with one simulation per rayon thread.
    pub fn new(env: &Env) -> Self {
        let (sim, obs, controls) = env.parts();
        let model = sim.shared_model();
        let nu = sim.nu();
        let workers = (0..rayon::current_num_threads().max(1))
            .map(|_| Mutex::new((SharedSim::new(model.clone()), vec![0.0; nu])))
            .collect();
        Self {
            workers,
            physics_len: env.save_state().physics().len(),
            obs: obs.clone(),
            controls: controls.clone(),
            frame_skip: env.frame_skip(),
            act_dim: env.act_dim(),
        }
    }

    pub fn obs_dim(&self) -> usize {
        self.obs.len()
    }

    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Length of the physics state [`TrueModel::step`] carries.
    pub fn physics_len(&self) -> usize {
        self.physics_len
    }

    /// A simulation for one thread (allocates; make one per worker).
    pub fn sim(&self) -> TrueSim {
        let guard = self.workers[0].lock().expect("worker poisoned");
        TrueSim {
            sim: guard.0.sibling(),
            ctrl: vec![0.0; guard.1.len()],
            action: vec![0.0; self.act_dim],
        }
    }

    /// One step from `physics` (updated in place) with an agent action, writing the observation.
    /// `false` if the simulation diverged (the observation is then NaN).
    pub fn step(&self, sim: &mut TrueSim, physics: &mut [f64], action: &[f32], obs: &mut [f64]) -> bool {
        sim.sim.restore(physics);
        sim.action.iter_mut().zip(action).for_each(|(d, &a)| *d = a as f64);
        self.controls.write(&sim.action, &mut sim.ctrl);
        let ok = sim.sim.step(&sim.ctrl, self.frame_skip);
        if ok {
            self.obs.fill(&sim.sim, obs);
            sim.sim.save_into(physics);
        } else {
            obs.fill(f64::NAN);
        }
        ok
    }

    /// Rolls `n` action sequences (`actions`: n × horizon × act_dim, row-major) from `state`,
    /// writing every predicted observation (`obs_out`: n × horizon × obs_dim). Returns how many
    /// sequences diverged (their remaining observations are NaN). No allocation per call.
    pub fn rollouts(&self, state: &EnvState, actions: &[f64], horizon: usize, obs_out: &mut [f64]) -> usize {
        let (a_len, o_len) = (horizon * self.act_dim, horizon * self.obs.len());
        assert!(
            a_len > 0 && actions.len().is_multiple_of(a_len),
            "actions: n × horizon × act_dim"
        );
        let n = actions.len() / a_len;
        assert_eq!(obs_out.len(), n * o_len, "obs_out: n × horizon × obs_dim");
        let per = n.div_ceil(self.workers.len());
        obs_out
            .par_chunks_mut(per * o_len)
            .zip(actions.par_chunks(per * a_len))
            .enumerate()
            .map(|(w, (obs, acts))| {
                let mut guard = self.workers[w].lock().expect("worker poisoned");
                let (sim, ctrl) = &mut *guard;
                let mut diverged = 0;
                for (o_seq, a_seq) in obs.chunks_mut(o_len).zip(acts.chunks(a_len)) {
                    sim.restore(state.physics());
                    let mut ok = true;
                    for (o, a) in o_seq.chunks_mut(self.obs.len()).zip(a_seq.chunks(self.act_dim)) {
                        if ok {
                            self.controls.write(a, ctrl);
                            ok = sim.step(ctrl, self.frame_skip);
                        }
                        if ok {
                            self.obs.fill(sim, o);
                        } else {
                            o.fill(f64::NAN);
                        }
                    }
                    diverged += usize::from(!ok);
                }
                diverged
            })
            .sum()
    }
}
