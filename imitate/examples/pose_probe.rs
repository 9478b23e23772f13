//! Pose pretraining alone (`imitate::pose`), to compare vision networks by how well their
//! feature points locate a target before any meta-training: the vision preset's network on the
//! validate harness's training set (`runs/validate/train.safetensors`, made if missing), `STEPS`
//! steps (2000), with `FILTERS` (30) and the last convolution's `LAST_STRIDE` (the preset's) from
//! the environment; prints the mean loss of every 100 steps (squared error in units of 0.3 m).
//!
//! `cargo run --release -p imitate --example pose_probe`
use imitate::demos::{Dataset, Recipe};
use imitate::domain::Split;
use imitate::expert::ExpertConfig;
use imitate::policy::{Method, Network, PolicyConfig};
use rand::SeedableRng;
use std::path::Path;

fn main() {
    let env = |k: &str, d: f64| std::env::var(k).ok().map_or(d, |v| v.parse().expect("a number"));
    let dir = Path::new("runs/validate");
    let recipe = Recipe {
        split: Split::Train,
        seed: 1,
        tasks: 100,
        demos_per_task: 4,
        expert: ExpertConfig::default(),
    };
    let data = Dataset::cached(&dir.join("train.safetensors"), &recipe, |_| {}).unwrap();
    let preset = imitate::experiment::ImitateConfig::preset("vision").unwrap();
    let v = imitate::policy::VisionConfig {
        filters: env("FILTERS", 30.0) as usize,
        last_stride: std::env::var("LAST_STRIDE").ok().map(|s| s.parse().expect("a stride")),
        ..preset.policy.vision.unwrap()
    };
    let policy = PolicyConfig {
        vision: Some(v.clone()),
        ..PolicyConfig::default()
    };
    let clock = std::time::Instant::now();
    let frames = imitate::vision::Frames::render(&data, &v, v.renderings, 0, || {}).unwrap();
    eprintln!("rendered in {:.0} s", clock.elapsed().as_secs_f64());
    let network = Network::new(Method::Mil, &policy);
    let mut params = network.init::<f32>(&mut rand::rngs::StdRng::seed_from_u64(0));
    let clock = std::time::Instant::now();
    let steps = env("STEPS", 2000.0) as usize;
    let acc = std::cell::Cell::new(0.0f32);
    imitate::pose::pretrain(&network, &mut params, &data, &frames, steps, 0, |step, loss| {
        acc.set(acc.get() + loss);
        if step % 100 == 0 {
            println!("{step} {:.4} {:.0}s", acc.get() / 100.0, clock.elapsed().as_secs_f64());
            acc.set(0.0);
        }
    });
}
