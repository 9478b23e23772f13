//! One-shot and k-shot evaluation on held-out tasks (reference protocol, `eval_reach.py`): per
//! test task the policy gets its first k demonstrations, then runs trials in new scenes of that
//! task; a trial succeeds if the fingertip is within 0.05 m of the target at some step of the
//! last 10.

use crate::demos::Dataset;
use crate::expert::{transform_observation, Trajectory};
use crate::policy::{Context, Demo};
use crate::train::Policy;
use crate::vision::{self, Frames};
use dynamics::{no_grad, Axis, Tensor, Var};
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

/// Symmetry `v`'s quarter turns and mirror (0: as given; then mirrored, a quarter turn, a quarter
/// turn mirrored, …).
fn turns_and_mirror(v: usize) -> (usize, bool) {
    (v / 2, v % 2 == 1)
}

/// Demonstration `i` of `test` in symmetry `v` of the arena (see [`turns_and_mirror`]) as
/// `policy` reads it: an exact demonstration of the same task in the turned scene, a vision
/// policy's frames permuted to match.
pub fn view(policy: &Policy, test: &Dataset, frames: Option<&Frames>, i: usize, v: usize) -> Demo {
    let (turns, mirror) = turns_and_mirror(v);
    match frames {
        None => policy.demo(&in_view(&test.demos[i], v), None),
        Some(f) => {
            let r = &f.demos[i][0];
            let pixels = vision::symmetry(&r.pixels, f.width, f.height, turns, mirror);
            policy.demo(&r.scene(turns, mirror), Some(&pixels))
        }
    }
}

/// A state demonstration in symmetry `v` of the arena (see [`turns_and_mirror`]).
pub fn in_view(d: &Trajectory, v: usize) -> Trajectory {
    let (turns, mirror) = turns_and_mirror(v);
    d.transformed(turns as f64 * FRAC_PI_2, mirror)
}

/// The observation `row` (and its frame's pixels, width × height) turned into each of the first
/// `views` of the arena's [`SYMMETRIES`], in [`view`]'s order: views × OBS_DIM rows, and
/// views × frame pixels in unit range.
pub fn turned_views(row: &[f32], frame: Option<(&[u8], usize, usize)>, views: usize) -> (Vec<f32>, Option<Vec<f32>>) {
    let mut rows = Vec::with_capacity(views * OBS_DIM);
    let mut pixels = frame.map(|(p, ..)| Vec::with_capacity(views * p.len()));
    for v in 0..views {
        let (turns, mirror) = turns_and_mirror(v);
        rows.extend_from_slice(row);
        transform_observation(
            &mut rows[v * OBS_DIM..(v + 1) * OBS_DIM],
            turns as f64 * FRAC_PI_2,
            mirror,
        );
        if let (Some(out), Some((p, width, height))) = (pixels.as_mut(), frame) {
            out.extend(vision::to_unit(&vision::symmetry(p, width, height, turns, mirror)));
        }
    }
    (rows, pixels)
}

/// The torques for the scene of those a policy chose in each of [`turned_views`] (one row
/// each): turned back (a mirror flips both joints' torques, a turn neither) and averaged.
pub fn torques_back(actions: &Tensor<f32>) -> [f64; 2] {
    let views = actions.shape().0;
    let mut out = [0.0; 2];
    for v in 0..views {
        let m = if turns_and_mirror(v).1 { -1.0 } else { 1.0 };
        for (j, o) in out.iter_mut().enumerate() {
            *o += m * actions.get(v, j) as f64 / views as f64;
        }
    }
    out
}

/// How each of `trials` trials of every test task ends (task by task) for `policy`, given
/// `shots` demonstrations (a vision policy: their `frames`, and every trial step rendered as it
/// goes), read and acted on in the first `views` of the arena's [`SYMMETRIES`]: at every step
/// the policy acts on the observation (and frame) turned into each view, and the torques, turned
/// back, are averaged. A MIL policy adapts once, its inner gradient averaged over every
/// demonstration in every view (as k-shot averages it over demonstrations); a baseline reads the
/// demonstrations in each view for its action in that view.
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
    let per_task: Vec<Result<Vec<Outcome>, EvalError>> = (0..test.tasks.len())
        .into_par_iter()
        .map(|t| {
            let theta = &policy.params.vars;
            let read = |vs: std::ops::Range<usize>| {
                let demos: Vec<_> = (t * k..t * k + shots)
                    .flat_map(|i| vs.clone().map(move |v| view(policy, test, frames, i, v)))
                    .collect();
                net.prepare(theta, &demos)
            };
            // MIL: one adaptation on every view, and its memory variants' one memory of them all;
            // a baseline: each view's context.
            let (phi, contexts): (_, Vec<Context>) = if net.method.is_mil() {
                let demos = read(0..views);
                let phi = net.adapt(theta, &demos, false);
                let _g = no_grad();
                let context = net.context(&phi, &demos);
                (phi, vec![context])
            } else {
                let _g = no_grad();
                (
                    theta.clone(),
                    (0..views).map(|v| net.context(theta, &read(v..v + 1))).collect(),
                )
            };
            let _g = no_grad();
            let mut env = Reach::new()?;
            let mut ends = Vec::with_capacity(trials);
            for trial in 0..trials {
                let layout = trial_layout(seed, test, t, trial);
                let tips = rollout(&mut env, &layout, |o| {
                    let row: Vec<f32> = o.iter().map(|&v| v as f32).collect();
                    // A vision policy sees this step's frame, drawn from the observation.
                    let frame = frames
                        .map(|f| vision::with_camera(f.width, f.height, |cam| vision::frame(cam, &test.tasks[t], &row)))
                        .transpose()?;
                    let (rows, pixels) = turned_views(
                        &row,
                        frame.as_deref().zip(frames).map(|(p, f)| (p, f.width, f.height)),
                        views,
                    );
                    let image = pixels
                        .zip(frames)
                        .map(|(p, f)| Var::constant(Tensor::from_vec(p, (views, f.frame_len()))));
                    let x = Var::constant(policy.observation(&Tensor::from_vec(rows, (views, OBS_DIM))));
                    let seen = net.observe(&phi, &x, image.as_ref());
                    let a: Vec<Var<f32>> = match contexts.as_slice() {
                        [shared] => vec![net.act(&phi, &seen, shared)],
                        each => (0..views)
                            .map(|v| net.act(&phi, &seen.slice(Axis::Rows, v, v + 1), &each[v]))
                            .collect(),
                    };
                    Ok::<_, EvalError>(torques_back(Var::concat(&a, Axis::Rows).value()))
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
