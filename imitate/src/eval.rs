//! One-shot and k-shot evaluation on held-out tasks (reference protocol, `eval_reach.py`): per
//! test task the policy gets its first k demonstrations, then runs trials in new scenes of that
//! task; a trial succeeds if the fingertip is within 0.05 m of the target at some step of the
//! last 10.

use crate::demos::Dataset;
use crate::policy::Context;
use crate::train::Policy;
use dynamics::{no_grad, Tensor, Var};
use envs::mujoco::MujocoError;
use envs::reach::{self, Layout, Reach, OBS_DIM, T};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

/// The scene of trial `trial` of test task `task` (never a demonstration's scene: demonstrations
/// are drawn from the dataset's own seed).
pub fn trial_layout(seed: u64, data: &Dataset, task: usize, trial: usize) -> Layout {
    let s = seed ^ 0x7e57_0000_0000 ^ ((task as u64) << 16) ^ trial as u64;
    data.tasks[task].layout(&mut StdRng::seed_from_u64(s))
}

/// Runs `act` from each observation for one episode of `env` in `layout`; the fingertip's path.
pub fn rollout(
    env: &mut Reach,
    layout: &Layout,
    mut act: impl FnMut(&[f64; OBS_DIM]) -> [f64; 2],
) -> Result<Vec<[f64; 2]>, MujocoError> {
    env.reset(layout);
    let mut tips = Vec::with_capacity(T);
    for _ in 0..T {
        let a = act(&env.observation());
        env.step(a)?;
        tips.push(env.tip());
    }
    Ok(tips)
}

/// Successes of `policy` over `trials` trials of each test task, given `shots` demonstrations.
pub fn success(policy: &Policy, test: &Dataset, shots: usize, trials: usize, seed: u64) -> Result<usize, MujocoError> {
    let net = &policy.network;
    let per_task: Vec<Result<usize, MujocoError>> = (0..test.tasks.len())
        .into_par_iter()
        .map(|t| {
            let demos: Vec<_> = test.of_task(t)[..shots].iter().map(|d| policy.demo(d)).collect();
            let phi = net.adapt(&policy.params.vars, &demos, false);
            let _g = no_grad();
            let context: Context = net.context(&phi, &demos);
            let mut env = Reach::new()?;
            let mut hits = 0;
            for trial in 0..trials {
                let layout = trial_layout(seed, test, t, trial);
                let tips = rollout(&mut env, &layout, |o| {
                    let x = Tensor::from_vec(o.iter().map(|&v| v as f32).collect(), (1, OBS_DIM));
                    let a = net.act(&phi, &Var::constant(policy.normalizer.normalize(&x)), &context);
                    [a.value().get(0, 0) as f64, a.value().get(0, 1) as f64]
                })?;
                hits += usize::from(reach::reached(&tips, layout.targets[test.tasks[t].goal]));
            }
            Ok(hits)
        })
        .collect();
    per_task.into_iter().sum()
}

/// The floor: uniformly random torques, on the same trials.
pub fn random_success(test: &Dataset, trials: usize, seed: u64) -> Result<usize, MujocoError> {
    let per_task: Vec<Result<usize, MujocoError>> = (0..test.tasks.len())
        .into_par_iter()
        .map(|t| {
            let mut rng = StdRng::seed_from_u64(seed ^ t as u64);
            let mut env = Reach::new()?;
            let mut hits = 0;
            for trial in 0..trials {
                let layout = trial_layout(seed, test, t, trial);
                let tips = rollout(&mut env, &layout, |_| {
                    [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)]
                })?;
                hits += usize::from(reach::reached(&tips, layout.targets[test.tasks[t].goal]));
            }
            Ok(hits)
        })
        .collect();
    per_task.into_iter().sum()
}
