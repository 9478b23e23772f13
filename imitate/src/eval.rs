//! One-shot and k-shot evaluation on held-out tasks (reference protocol, `eval_reach.py`): per
//! test task the policy gets its first k demonstrations, then runs trials in new scenes of that
//! task; a trial succeeds if the fingertip is within 0.05 m of the target at some step of the
//! last 10.

use crate::demos::Dataset;
use crate::policy::{Context, Demo};
use crate::train::Policy;
use crate::vision::{self, Frames};
use dynamics::{no_grad, Tensor, Var};
use envs::mujoco::MujocoError;
use envs::reach::{self, Layout, Reach, OBS_DIM, T};
use envs::render::RenderError;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use std::f64::consts::FRAC_PI_2;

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

/// How one trial ended, judged on the steps the success test looks at (the last 10).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outcome {
    /// Within the success radius of the goal at one of those steps.
    pub reached: bool,
    /// The goal is the target the fingertip came nearest to in them (a miss nearest another
    /// target is a misread demonstration, a miss nearest the goal an imprecise reach).
    pub nearest_is_goal: bool,
}

impl Outcome {
    fn of(tips: &[[f64; 2]], layout: &Layout, goal: usize) -> Self {
        let window = &tips[tips.len().saturating_sub(reach::SUCCESS_WINDOW)..];
        let closest = |target| {
            window
                .iter()
                .map(|&p| reach::dist(p, target))
                .fold(f64::INFINITY, f64::min)
        };
        let d: Vec<f64> = layout.targets.iter().map(|&t| closest(t)).collect();
        Self {
            reached: reach::reached(tips, layout.targets[goal]),
            nearest_is_goal: d.iter().all(|&x| x >= d[goal]),
        }
    }
}

/// The arena's symmetries: quarter turns about the shoulder, each also mirrored.
pub const SYMMETRIES: usize = 8;

/// Demonstration `i` of `test` in symmetry `v` of the arena (0: as demonstrated; then mirrored,
/// a quarter turn, a quarter turn mirrored, …) as `policy` reads it: an exact demonstration of
/// the same task in the turned scene, a vision policy's frames permuted to match.
pub fn view(policy: &Policy, test: &Dataset, frames: Option<&Frames>, i: usize, v: usize) -> Demo {
    let (turns, mirror) = (v / 2, v % 2 == 1);
    match frames {
        None => policy.demo(&test.demos[i].transformed(turns as f64 * FRAC_PI_2, mirror), None),
        Some(f) => {
            let r = &f.demos[i][0];
            let pixels = vision::symmetry(&r.pixels, f.width, f.height, turns, mirror);
            policy.demo(&r.scene(turns, mirror), Some(&pixels))
        }
    }
}

/// How each of `trials` trials of every test task ends (task by task) for `policy`, given
/// `shots` demonstrations (a vision policy: their `frames`, and every trial step rendered as it
/// goes). A MIL policy adapts on each demonstration in the first `views` of the arena's
/// [`SYMMETRIES`] (its inner gradient averaged over them, as k-shot averages it over
/// demonstrations); the baselines read each demonstration once.
pub fn outcomes(
    policy: &Policy,
    test: &Dataset,
    frames: Option<&Frames>,
    shots: usize,
    views: usize,
    trials: usize,
    seed: u64,
) -> Result<Vec<Outcome>, EvalError> {
    let net = &policy.network;
    let frames = crate::train::check_frames(net, frames, "the test frames")?;
    let k = test.recipe.demos_per_task;
    let views = if net.method.is_mil() { views } else { 1 };
    let per_task: Vec<Result<Vec<Outcome>, EvalError>> = (0..test.tasks.len())
        .into_par_iter()
        .map(|t| {
            let demos: Vec<_> = (t * k..t * k + shots)
                .flat_map(|i| (0..views).map(move |v| view(policy, test, frames, i, v)))
                .collect();
            let theta = &policy.params.vars;
            let prepared = net.prepare(theta, &demos);
            let phi = net.adapt(theta, &prepared, false);
            let _g = no_grad();
            let context: Context = net.context(&phi, &prepared);
            let mut env = Reach::new()?;
            let mut ends = Vec::with_capacity(trials);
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
                ends.push(Outcome::of(&tips, &layout, test.tasks[t].goal));
            }
            Ok(ends)
        })
        .collect();
    Ok(per_task.into_iter().collect::<Result<Vec<_>, _>>()?.concat())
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
