//! One-shot and k-shot evaluation on held-out tasks (reference protocol, `eval_reach.py`): per
//! test task the policy gets its first k demonstrations, then runs trials in new scenes of that
//! task; a trial succeeds if the fingertip is within 0.05 m of the target at some step of the
//! last 10.

use crate::demos::Dataset;
use crate::policy::Context;
use crate::train::Policy;
use crate::vision::{self, Frames};
use dynamics::{no_grad, Tensor, Var};
use envs::mujoco::MujocoError;
use envs::reach::{self, Layout, Reach, OBS_DIM, T};
use envs::render::RenderError;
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
pub fn rollout<E: From<MujocoError>>(
    env: &mut Reach,
    layout: &Layout,
    mut act: impl FnMut(&[f64; OBS_DIM]) -> Result<[f64; 2], E>,
) -> Result<Vec<[f64; 2]>, E> {
    env.reset(layout);
    let mut tips = Vec::with_capacity(T);
    for _ in 0..T {
        let a = act(&env.observation())?;
        env.step(a)?;
        tips.push(env.tip());
    }
    Ok(tips)
}

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Mujoco(#[from] MujocoError),
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(transparent)]
    Frames(#[from] crate::train::TrainError),
}

/// Successes of `policy` over `trials` trials of each test task, given `shots` demonstrations
/// (a vision policy: their `frames`, and every trial step rendered as it goes).
pub fn success(
    policy: &Policy,
    test: &Dataset,
    frames: Option<&Frames>,
    shots: usize,
    trials: usize,
    seed: u64,
) -> Result<usize, EvalError> {
    let net = &policy.network;
    let frames = crate::train::check_frames(net, frames, "the test frames")?;
    let k = test.recipe.demos_per_task;
    let per_task: Vec<Result<usize, EvalError>> = (0..test.tasks.len())
        .into_par_iter()
        .map(|t| {
            let demos: Vec<_> = (t * k..t * k + shots)
                .map(|i| policy.demo(&test.demos[i], frames.map(|f| &f.demos[i][0].pixels[..])))
                .collect();
            let theta = &policy.params.vars;
            let prepared = net.prepare(theta, &demos);
            let phi = net.adapt(theta, &prepared, false);
            let _g = no_grad();
            let context: Context = net.context(&phi, &prepared);
            let mut env = Reach::new()?;
            let mut hits = 0;
            for trial in 0..trials {
                let layout = trial_layout(seed, test, t, trial);
                let tips = rollout(&mut env, &layout, |o| {
                    let row: Vec<f32> = o.iter().map(|&v| v as f32).collect();
                    // A vision policy sees this step's frame, drawn from the observation.
                    let image = match frames {
                        Some(f) => {
                            let p =
                                vision::with_camera(f.width, f.height, |cam| vision::frame(cam, &test.tasks[t], &row))?;
                            Some(Var::constant(Tensor::from_vec(vision::to_unit(&p), (1, f.frame_len()))))
                        }
                        None => None,
                    };
                    let x = Var::constant(policy.observation(&Tensor::from_vec(row, (1, OBS_DIM))));
                    let a = net.act(&phi, &net.observe(&phi, &x, image.as_ref()), &context);
                    Ok::<_, EvalError>([a.value().get(0, 0) as f64, a.value().get(0, 1) as f64])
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
                    Ok::<_, MujocoError>([rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)])
                })?;
                hits += usize::from(reach::reached(&tips, layout.targets[test.tasks[t].goal]));
            }
            Ok(hits)
        })
        .collect();
    per_task.into_iter().sum()
}
