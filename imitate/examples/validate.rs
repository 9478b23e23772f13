//! The tuning harness behind the validation numbers of docs/guides/imitation.md: one method trained on the first
//! TASKS training tasks (seed 1, the quick preset's training set) and scored on a validation set
//! of 40 held-out tasks × 10 trials (seed 2, never the reported test seed 1001).
//!
//! `cargo run --release -p imitate --example validate -- METHOD ITERATIONS TASKS [INNER_LR]`,
//! with `M` (loss multiplier), `CLIP`, `LEARN_LR` (0/1: MIL learns its step sizes), `LN` (0/1), `TWO` (0/1), `STEPS`, `BT`, `LSTM` (units; quick: 128), `MB`, `LR`,
//! `AUGMENT` (0/1), `DISTRACTORS` (0/1: move the distractor targets; with `VISION=1` in the turned renderings), `COSINE` (0/1: anneal `LR`), `SUPPORT_VIEWS` (MIL adapts on that many of the arena's 8 symmetries of the support in training), `TAG` (the checkpoint's name suffix), `TEST` (1: score on the quick
//! experiment's test tasks, seed 1001), `SEEN` (1: on 40 tasks of the training colours, seed 3), `EVAL` (1: score the checkpoint as saved, no training), `VIEWS` (read the demonstrations and act in that many of the arena's 8 symmetries; `eval.views`)
//! and `VISION` (1: the vision preset's network, with
//! `PRETRAIN` steps of pose pretraining, `FREEZE` 0/1, `LAYERS` convolutions of `FILTERS`, the last of stride `LAST_STRIDE`; frames rendered
//! at start) in the
//! environment; defaults are the quick preset's. A run folder
//! `runs/validate/` caches the datasets and the checkpoint (a longer run resumes a shorter one).

use imitate::demos::{Dataset, Recipe};
use imitate::domain::Split;
use imitate::expert::ExpertConfig;
use imitate::policy::{Method, PolicyConfig};
use imitate::train::{train, Step, TrainConfig};
use std::path::Path;

/// The allocator `limber` runs with, so that this harness's timings are the binary's: glibc's
/// returns freed tensor buffers to the OS and faults them back in (a tenth of a MIL meta-step here).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let method: Method = a[1].parse().expect("a method");
    let iterations: usize = a[2].parse().expect("iterations");
    let tasks: usize = a[3].parse().expect("training tasks");
    let env = |k: &str, d: f64| std::env::var(k).ok().map_or(d, |v| v.parse().expect("a number"));
    let dir = Path::new("runs/validate");
    std::fs::create_dir_all(dir).unwrap();
    let recipe = |split, seed, tasks, demos_per_task| Recipe {
        split,
        seed,
        tasks,
        demos_per_task,
        expert: ExpertConfig::default(),
    };
    let train_data = Dataset::cached(&dir.join("train.safetensors"), &recipe(Split::Train, 1, 100, 4), |_| {}).unwrap();
    // `TEST=1`: score on the quick experiment's test tasks instead (seed 1001, 150 tasks), once a
    // setting has been chosen on the validation set.
    let validation = if env("TEST", 0.0) > 0.5 {
        Dataset::cached(
            &dir.join("test.safetensors"),
            &recipe(Split::Test, 1001, 150, 5),
            |_| {},
        )
    } else if env("SEEN", 0.0) > 0.5 {
        // `SEEN=1`: tasks of the training colours in new scenes (is it the colours that do not carry over?).
        Dataset::cached(&dir.join("seen.safetensors"), &recipe(Split::Train, 3, 40, 5), |_| {})
    } else {
        Dataset::cached(
            &dir.join("validation.safetensors"),
            &recipe(Split::Test, 2, 40, 5),
            |_| {},
        )
    }
    .unwrap();
    let policy = PolicyConfig {
        inner_lr: a.get(4).map_or(0.01, |s| s.parse().expect("inner lr")),
        loss_multiplier: env("M", 10.0),
        inner_clip: env("CLIP", 10.0),
        learn_inner_lr: env("LEARN_LR", 0.0) > 0.5,
        layer_norm: env("LN", 0.0) > 0.5,
        two_head: env("TWO", 0.0) > 0.5,
        inner_steps: env("STEPS", 1.0) as usize,
        bias_transform: env("BT", 10.0) as usize,
        lstm_hidden: env("LSTM", 512.0) as usize,
        vision: (env("VISION", 0.0) > 0.5).then(|| {
            let preset = imitate::experiment::ImitateConfig::preset("vision").unwrap();
            imitate::policy::VisionConfig {
                pretrain: env("PRETRAIN", 0.0) as usize,
                freeze: env("FREEZE", 0.0) > 0.5,
                layers: env("LAYERS", 3.0) as usize,
                filters: env("FILTERS", 30.0) as usize,
                last_stride: std::env::var("LAST_STRIDE").ok().map(|s| s.parse().expect("a stride")),
                renderings: env("RENDERINGS", 4.0) as usize,
                recolor: env("RECOLOR", 0.0) > 0.5,
                distractors: env("DISTRACTORS", 0.0) > 0.5,
                ..preset.policy.vision.unwrap()
            }
        }),
        ..PolicyConfig::default()
    };
    let train_data = train_data.prefix(tasks);
    let render = |data: &Dataset, copies| {
        let v = policy.vision.as_ref()?;
        let clock = std::time::Instant::now();
        let f = imitate::vision::Frames::render(data, v, copies, 0, || {}).unwrap();
        eprintln!(
            "rendered {} demonstrations in {:.0} s",
            data.demos.len(),
            clock.elapsed().as_secs_f64()
        );
        Some(f)
    };
    let frames = render(&validation, 1);
    let t = TrainConfig {
        iterations,
        meta_batch: env("MB", 5.0) as usize,
        lr: env("LR", 0.001),
        cosine: env("COSINE", 0.0) > 0.5,
        augment: env("AUGMENT", 1.0) > 0.5,
        // With `VISION=1`, `DISTRACTORS` moves them in the renderings instead.
        distractors: env("DISTRACTORS", 0.0) > 0.5 && policy.vision.is_none(),
        support_views: env("SUPPORT_VIEWS", 1.0) as usize,
        ..TrainConfig::default()
    };
    // `TAG=name`: a checkpoint of its own for another setting (else `METHOD-TASKS`).
    let tag = std::env::var("TAG").map_or(String::new(), |t| format!("-{t}"));
    let path = dir.join(format!("{method}-{tasks}{tag}.safetensors"));
    // `EVAL=1`: score the checkpoint as it is (say a run stopped early), neither rendering the
    // training frames nor training.
    if env("EVAL", 0.0) > 0.5 {
        let trained = imitate::train::load(&path).unwrap();
        return score(
            &trained,
            &validation,
            frames.as_ref(),
            &format!("{method} {tasks} tasks (as saved)"),
        );
    }
    let train_frames = render(&train_data, policy.vision.as_ref().map_or(1, |v| v.renderings));
    let clock = std::time::Instant::now();
    let (trained, losses) = train(
        method,
        &policy,
        &t,
        &train_data,
        train_frames.as_ref(),
        &path,
        |step| match step {
            Step::Pose { step, loss, .. } if step % 100 == 0 => eprintln!("pose {step} {loss:.4}"),
            Step::Meta { iteration, loss } if iteration % 1000 == 0 => eprintln!("{iteration} {loss:.4}"),
            _ => {}
        },
    )
    .unwrap();
    let tail = losses.iter().rev().take(50);
    eprintln!(
        "trained in {:.0} s, last losses {:.4}",
        clock.elapsed().as_secs_f64(),
        tail.clone().sum::<f32>() / tail.count().max(1) as f32
    );
    score(
        &trained,
        &validation,
        frames.as_ref(),
        &format!("{method} {tasks} tasks {iterations} iterations"),
    );
}

/// Prints the one- and five-shot success counts of `policy` on `data` (10 trials a task), and
/// how the misses split: nearest another target (the demonstration misread) or the goal (missed it).
fn score(policy: &imitate::train::Policy, data: &Dataset, frames: Option<&imitate::vision::Frames>, name: &str) {
    let views = std::env::var("VIEWS").map_or(1, |v| v.parse().expect("a number of views"));
    for shots in [1, 5] {
        let ends = imitate::eval::outcomes(policy, data, frames, shots, views, 10, 0).unwrap();
        let hits = ends.iter().filter(|o| o.reached).count();
        let wrong = ends.iter().filter(|o| !o.reached && !o.nearest_is_goal).count();
        println!(
            "{name}: {shots}-shot {hits}/{} (misses: {wrong} nearest another target, {} nearest the goal)",
            ends.len(),
            ends.len() - hits - wrong
        );
    }
}
