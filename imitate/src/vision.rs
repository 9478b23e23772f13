//! Vision input for the reaching domain: every demonstration's frames drawn by MuJoCo's renderer
//! (camera `top`, [`ReachCamera`]), turned copies of them for training, and the arena's eight
//! symmetries applied to a frame in image space (cheap, no rendering).

use crate::demos::Dataset;
use crate::domain::{self, Task};
use crate::expert::Trajectory;
use envs::reach::{Layout, OBS_DIM, TARGETS, TARGETS_AT};
use envs::render::{ReachCamera, RenderError};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use std::f64::consts::PI;

/// A vision policy's image and convolution stack (thesis B.2.1, reaching: 80 × 64 RGB, three
/// 3 × 3 convolutions of 30 filters with stride 2), then spatial soft-argmax: two coordinates per
/// filter, beside the joint angles and the fingertip, are what the MLP body reads. MIL's inner
/// step adapts the body and the bias transformation, not the convolutions (the reference adapts
/// them too; here that would run the inner gradient back through every frame's convolutions,
/// the dominant cost): they are meta-learned, and a frame's features are computed once per task.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VisionConfig {
    pub width: usize,
    pub height: usize,
    pub filters: usize,
    pub layers: usize,
    pub kernel: usize,
    pub stride: usize,
    /// The last convolution's stride if not `stride`: 1 gives the soft-argmax a feature map twice
    /// as fine (20 × 16 for the preset's image), which located targets better in pose pretraining.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last_stride: Option<usize>,
    /// Renderings of each training demonstration: the first as demonstrated, the others turned
    /// and mirrored at random (training adds the arena's eight symmetries to each in image space).
    pub renderings: usize,
    /// Each turned rendering of a training task's demonstrations also in the colours of another
    /// training task ([`crate::vision::recolored`]): the colours then no longer tell the task.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub recolor: bool,
    /// Each turned rendering also with the two distractor targets moved to fresh positions
    /// ([`Trajectory::with_distractors_moved`](crate::expert::Trajectory::with_distractors_moved)):
    /// the scene's shape then no longer tells the task either (what `train.distractors` does for
    /// the state input; a vision policy's state has no targets, so the copy is exact).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub distractors: bool,
    /// Steps of pose pretraining before meta-training (0: none): the convolutions learn, with a
    /// small head, where the target of a given colour is in a training frame ([`crate::pose`]).
    #[serde(default)]
    pub pretrain: usize,
    /// Meta-training leaves the convolutions as they are (pretrained or not) and reads every
    /// training frame's feature points from a table made once: a meta-step then costs what a
    /// state policy's does.
    #[serde(default)]
    pub freeze: bool,
}

/// One rendering of a demonstration: the demonstration as drawn (its own, or turned and mirrored
/// by [`Trajectory::transformed`], perhaps with its distractors moved), the task as drawn (its
/// own, or recoloured: [`recolored`]) and its T frames, RGB bytes, row-major from the top-left.
#[derive(Clone, Debug)]
pub struct Rendering {
    pub demo: Trajectory,
    pub task: Task,
    pub pixels: Vec<u8>,
}

/// `task` with the colours of a fresh training task on the same targets: the goal's target gets
/// the new target colour, the other two the new distractors (so the colours are not in palette
/// order; only a vision policy, which does not read the slots, is shown such a task). Copy `c`
/// of every demonstration of task `t` gets the same colours, so a demonstration and the one it
/// is scored on still show one task — and a network cannot tell a training task from its
/// colours alone, it has to read the demonstration (Yin et al. 2020's memorization problem).
pub fn recolored(task: &Task, t: usize, c: usize, seed: u64) -> Task {
    let mut rng = StdRng::seed_from_u64(seed ^ 0x5eed_c0102 ^ ((t as u64) << 20) ^ c as u64);
    let fresh = Task::sample(&mut rng, domain::Split::Train);
    let mut others = (0..TARGETS).filter(|&j| j != fresh.goal).map(|j| fresh.colors[j]);
    let colors = std::array::from_fn(|j| {
        if j == task.goal {
            fresh.target_color()
        } else {
            others.next().expect("two distractors")
        }
    });
    Task {
        colors,
        goal: task.goal,
    }
}

impl Rendering {
    /// The demonstration in one of the arena's eight symmetries: the trajectory whose frames are
    /// [`symmetry`]`(&self.pixels, …, quarter_turns, mirror)`.
    pub fn scene(&self, quarter_turns: usize, mirror: bool) -> Trajectory {
        self.demo.transformed(quarter_turns as f64 * PI / 2.0, mirror)
    }
}

/// The frames of every demonstration of a dataset (same order), each in `copies` renderings:
/// the first as demonstrated, the others turned and mirrored at random.
#[derive(Clone, Debug)]
pub struct Frames {
    pub width: usize,
    pub height: usize,
    pub demos: Vec<Vec<Rendering>>,
}

thread_local! {
    /// One GL context per thread (a renderer is not `Send`), made on first use.
    static CAMERA: RefCell<Option<((usize, usize), ReachCamera)>> = const { RefCell::new(None) };
}

/// Runs `f` with this thread's camera of that size.
pub fn with_camera<R>(
    width: usize,
    height: usize,
    f: impl FnOnce(&mut ReachCamera) -> Result<R, RenderError>,
) -> Result<R, RenderError> {
    CAMERA.with(|cell| {
        let mut cam = cell.borrow_mut();
        if cam.as_ref().is_none_or(|(size, _)| *size != (width, height)) {
            *cam = Some(((width, height), ReachCamera::new(width, height)?));
        }
        f(&mut cam.as_mut().expect("camera made").1)
    })
}

/// The scene a state observation row shows: its targets in the task's colours.
pub fn layout(task: &Task, obs: &[f32]) -> Layout {
    let mut targets = [[0.0; 2]; TARGETS];
    for (i, t) in targets.iter_mut().enumerate() {
        *t = [obs[TARGETS_AT + 2 * i] as f64, obs[TARGETS_AT + 2 * i + 1] as f64];
    }
    Layout {
        targets,
        colors: task.colors.map(domain::color),
        qpos: arm(obs),
    }
}

/// The joint angles of a state observation row (from their cosines and sines).
fn arm(obs: &[f32]) -> [f64; 2] {
    [
        (obs[1] as f64).atan2(obs[0] as f64),
        (obs[3] as f64).atan2(obs[2] as f64),
    ]
}

/// The frame of one state observation row of `task` (what a vision policy sees at that step).
pub fn frame(cam: &mut ReachCamera, task: &Task, obs: &[f32]) -> Result<Vec<u8>, RenderError> {
    let [q0, q1] = arm(obs);
    Ok(cam.render(&layout(task, obs), [q0, q1, 0.0, 0.0])?.to_vec())
}

/// The T frames of a trajectory of `task`.
pub fn render(cam: &mut ReachCamera, task: &Task, traj: &Trajectory) -> Result<Vec<u8>, RenderError> {
    let mut pixels = Vec::new();
    for o in traj.obs.chunks_exact(OBS_DIM) {
        pixels.extend(frame(cam, task, o)?);
    }
    Ok(pixels)
}

impl Frames {
    /// Renders `data` at `vision`'s size (both cores, one camera each) in `copies` renderings per
    /// demonstration: copy `c > 0` of demonstration `i` is turned by an angle and mirrored as
    /// drawn from `seed`, `c` and `i`, with `vision.recolor` drawn in the colours of another
    /// training task ([`recolored`]), with `vision.distractors` with its distractors moved.
    pub fn render(
        data: &Dataset,
        vision: &VisionConfig,
        copies: usize,
        seed: u64,
        progress: impl Fn() + Sync,
    ) -> Result<Self, RenderError> {
        let (width, height) = (vision.width, vision.height);
        let k = data.recipe.demos_per_task;
        let demos = (0..data.demos.len())
            .into_par_iter()
            .map(|i| {
                let own = &data.tasks[i / k];
                let r = (0..copies.max(1))
                    .map(|c| {
                        let (demo, task) = if c == 0 {
                            (data.demos[i].clone(), *own)
                        } else {
                            let mut rng = StdRng::seed_from_u64(seed ^ ((i as u64) << 16) ^ c as u64);
                            let (angle, mirror) = (rng.random_range(-PI..PI), rng.random_bool(0.5));
                            let mut demo = data.demos[i].transformed(angle, mirror);
                            if vision.distractors {
                                demo = demo.with_distractors_moved(own.goal, &mut rng);
                            }
                            let task = if vision.recolor {
                                recolored(own, i / k, c, seed)
                            } else {
                                *own
                            };
                            (demo, task)
                        };
                        let pixels = with_camera(width, height, |cam| render(cam, &task, &demo))?;
                        Ok(Rendering { demo, task, pixels })
                    })
                    .collect::<Result<Vec<_>, RenderError>>();
                progress();
                r
            })
            .collect::<Result<Vec<_>, RenderError>>()?;
        Ok(Self { width, height, demos })
    }

    /// Frame bytes per step.
    pub fn frame_len(&self) -> usize {
        self.width * self.height * 3
    }
}

/// A demonstration's frames as a policy reads them: T × H·W·3 in [0, 1].
pub fn to_unit(pixels: &[u8]) -> Vec<f32> {
    pixels.iter().map(|&b| b as f32 / 255.0).collect()
}

/// `pixels` (frames of `width` × `height`) as the scene looks after mirroring it across the x axis
/// (if `mirror`) and then turning it by `quarter_turns` × 90° about the shoulder — the image of
/// [`Trajectory::transformed`]`(quarter_turns · π/2, mirror)`. The camera looks straight down at
/// the shoulder, so this permutes the pixels of the central square (the arena); the rest
/// (background) stays.
pub fn symmetry(pixels: &[u8], width: usize, height: usize, quarter_turns: usize, mirror: bool) -> Vec<u8> {
    let side = width.min(height);
    let (x0, y0) = ((width - side) / 2, (height - side) / 2);
    let frame = width * height * 3;
    let mut out = pixels.to_vec();
    let last = side as isize - 1;
    for (src, dst) in pixels.chunks_exact(frame).zip(out.chunks_exact_mut(frame)) {
        for r in 0..side {
            for c in 0..side {
                // Doubled centred coordinates (x right, y up) of the output pixel...
                let (mut x, mut y) = (2 * c as isize - last, last - 2 * r as isize);
                // ...taken back through the inverse turn, then the mirror.
                for _ in 0..quarter_turns % 4 {
                    (x, y) = (y, -x);
                }
                if mirror {
                    y = -y;
                }
                let (sc, sr) = (((x + last) / 2) as usize, ((last - y) / 2) as usize);
                let (d, s) = (((y0 + r) * width + x0 + c) * 3, ((y0 + sr) * width + x0 + sc) * 3);
                dst[d..d + 3].copy_from_slice(&src[s..s + 3]);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symmetries_permute_the_square_and_compose() {
        let (w, h) = (6, 4);
        let pixels: Vec<u8> = (0..w * h * 3).map(|i| (i * 7 % 251) as u8).collect();
        assert_eq!(symmetry(&pixels, w, h, 0, false), pixels);
        let turned = (0..4).fold(pixels.clone(), |p, _| symmetry(&p, w, h, 1, false));
        assert_eq!(turned, pixels, "four quarter turns are none");
        assert_eq!(symmetry(&symmetry(&pixels, w, h, 0, true), w, h, 0, true), pixels);
        assert_eq!(
            symmetry(&symmetry(&pixels, w, h, 1, false), w, h, 1, false),
            symmetry(&pixels, w, h, 2, false)
        );
        // A quarter turn takes the square's top-right pixel to its top-left.
        let one = symmetry(&pixels, w, h, 1, false);
        let at = |p: &[u8], r: usize, c: usize| p[(r * w + c) * 3];
        assert_eq!(at(&one, 0, 1), at(&pixels, 0, 4));
        assert_eq!(at(&one, 0, 0), at(&pixels, 0, 0), "outside the square: kept");
    }
}
