//! Meta-imitation: exact meta-gradients (against finite differences in f64, through the clipped
//! inner step, the bias transformation, layer norm, two heads and the attention baseline),
//! datasets that refuse the wrong file, training that resumes to the same parameters, and a
//! trained MIL policy whose adapted loss on a new demonstration is below its unadapted loss.

use dynamics::{grad, Tensor, Var};
use imitate::demos::{Dataset, Recipe};
use imitate::domain::Split;
use imitate::expert::ExpertConfig;
use imitate::policy::{Context, Demo, Method, Network, PolicyConfig, VisionConfig, VISION_STATE};
use imitate::train::{train, Step, TrainConfig};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

mod common;
use common::TINY_VISION;

const ROWS: usize = 4;

fn demo(rng: &mut StdRng) -> Demo<f64> {
    demo_for(&tiny(Method::Mil), rng)
}

/// Random observations (and, for a vision network, images) of the sizes `net` reads.
fn demo_for(net: &Network, rng: &mut StdRng) -> Demo<f64> {
    common::random_demo(net, ROWS, rng)
}

fn tiny(method: Method) -> Network {
    tiny_with(method, None)
}

fn tiny_with(method: Method, vision: Option<VisionConfig>) -> Network {
    Network::new(
        method,
        &PolicyConfig {
            hidden: vec![5, 4],
            layer_norm: true,
            bias_transform: 3,
            two_head: true,
            inner_steps: 2,
            inner_lr: 0.3,
            inner_clip: 1e6,
            learn_inner_lr: false,
            loss_multiplier: 1.5,
            lstm_hidden: 3,
            context: 2,
            vision,
            memory: None,
        },
    )
}

/// The meta-gradient of `task_loss` against central differences of the same loss.
fn check_meta_gradient(method: Method) {
    check_meta_gradient_of(&tiny(method));
}

fn check_meta_gradient_of(net: &Network) {
    let method = net.method;
    let mut rng = StdRng::seed_from_u64(3);
    let params = net.init::<f64>(&mut rng);
    // Nonzero bias transformation and biases, so that their gradients are exercised too.
    let values: Vec<Tensor<f64>> = params
        .values()
        .iter()
        .map(|v| v.map(|x| x + 0.1 * (x * 37.0).sin() + 0.05))
        .collect();
    let params = params.with_values(values);
    let (support, query) = (
        [demo_for(net, &mut rng), demo_for(net, &mut rng)],
        demo_for(net, &mut rng),
    );
    let loss = |p: &[Var<f64>]| net.task_loss(p, &support, &query);
    let g = grad(&loss(&params.vars), &params.vars, false);
    let eps = 1e-6;
    let mut checked = 0;
    for (i, v) in params.vars.iter().enumerate() {
        for j in (0..v.value().len()).step_by(3) {
            let at = |d: f64| {
                let values: Vec<Tensor<f64>> = params
                    .values()
                    .into_iter()
                    .enumerate()
                    .map(|(k, t)| {
                        if k == i {
                            let mut x = t.to_vec();
                            x[j] += d;
                            Tensor::from_vec(x, t.shape())
                        } else {
                            t
                        }
                    })
                    .collect();
                loss(&params.with_values(values).vars).item()
            };
            let fd = (at(eps) - at(-eps)) / (2.0 * eps);
            let exact = g[i].value().data()[j];
            assert!(
                (fd - exact).abs() <= 1e-5 * (1.0 + fd.abs()),
                "{method} {}[{j}]: exact {exact}, finite differences {fd}",
                params.names[i]
            );
            checked += 1;
        }
    }
    assert!(checked > 20, "{checked} entries checked");
}

#[test]
fn mil_meta_gradient_is_exact_second_order() {
    check_meta_gradient(Method::Mil);
}

#[test]
fn mil_meta_gradient_with_learned_step_sizes_is_exact() {
    let mut net = tiny(Method::Mil);
    net.config.learn_inner_lr = true;
    let names: Vec<String> = net.param_shapes().into_iter().map(|(n, _)| n).collect();
    assert!(names.contains(&"inner_lr.bias_transform".to_string()), "{names:?}");
    check_meta_gradient_of(&net);
    // Scales of 1 are plain MIL's step; scales of 0 leave the policy unadapted.
    let plain = tiny(Method::Mil);
    let mut rng = StdRng::seed_from_u64(5);
    let params = net.init::<f64>(&mut rng);
    let (support, query) = ([demo(&mut rng)], demo(&mut rng));
    let theta: Vec<Var<f64>> = params
        .names
        .iter()
        .zip(&params.vars)
        .filter(|(n, _)| !n.starts_with("inner_lr."))
        .map(|(_, v)| v.clone())
        .collect();
    let learned = net.task_loss(&params.vars, &support, &query).item();
    let expected = plain.task_loss(&theta, &support, &query).item();
    assert!(
        (learned - expected).abs() < 1e-12,
        "scales of 1: {learned} against plain MIL's {expected}"
    );
    let zeroed: Vec<Tensor<f64>> = params
        .names
        .iter()
        .zip(params.values())
        .map(|(n, v)| if n.starts_with("inner_lr.") { v.map(|_| 0.0) } else { v })
        .collect();
    let unadapted = net.task_loss(&params.with_values(zeroed).vars, &support, &query).item();
    let expected = plain.loss(&theta, &Context::None, &[query], false).item();
    assert!(
        (unadapted - expected).abs() < 1e-12,
        "scales of 0: {unadapted} against the unadapted {expected}"
    );
    assert!((learned - unadapted).abs() > 1e-6, "the inner step changes the loss");
}

#[test]
fn first_order_would_differ() {
    // The same loss with the inner gradient detached (FOMAML) gives another gradient: the check
    // above would catch a silently first-order inner step.
    let net = tiny(Method::Mil);
    let mut rng = StdRng::seed_from_u64(4);
    let params = net.init::<f64>(&mut rng);
    let (support, query) = ([demo(&mut rng)], demo(&mut rng));
    let second = grad(&net.task_loss(&params.vars, &support, &query), &params.vars, false);
    let phi: Vec<Var<f64>> = net
        .adapt(&params.vars, &support, false)
        .iter()
        .map(Var::detach)
        .collect();
    let leaves: Vec<Var<f64>> = phi.iter().map(|p| Var::param(p.value().clone())).collect();
    let first = grad(&net.loss(&leaves, &Context::None, &[query], false), &leaves, false);
    let diff: f64 = second
        .iter()
        .zip(&first)
        .map(|(a, b)| a.value().zip(b.value(), |x, y| (x - y).abs()).max_abs())
        .fold(0.0, f64::max);
    assert!(diff > 1e-4, "second- and first-order meta-gradients agree ({diff})");
}

#[test]
fn vision_meta_gradients_are_exact_through_the_convolutions() {
    // MIL second order through the body, first order into the convolutions (their features feed
    // both the inner and the outer loss); the baselines read the demonstration's frames too.
    for m in [Method::Mil, Method::Contextual, Method::Lstm] {
        let net = tiny_with(m, Some(TINY_VISION));
        let shapes = net.param_shapes();
        let first_conv = shapes.iter().position(|(n, _)| n == "conv.0.weight");
        assert_eq!(first_conv, Some(net.n_before_conv()), "{m}: the convolutions come last");
        assert_eq!(shapes.len(), net.n_before_conv() + 2 * TINY_VISION.layers);
        assert_eq!(net.obs_dim(), VISION_STATE);
        check_meta_gradient_of(&net);
    }
    // The last convolution at stride 1 (a finer map for the soft-argmax): the same parameters
    // read other feature points, and the gradients stay exact.
    let finer = VisionConfig {
        last_stride: Some(1),
        ..TINY_VISION
    };
    let (coarse, fine) = (
        tiny_with(Method::Mil, Some(TINY_VISION)),
        tiny_with(Method::Mil, Some(finer)),
    );
    assert_eq!(coarse.param_shapes(), fine.param_shapes());
    let p = coarse.init::<f64>(&mut StdRng::seed_from_u64(3));
    let at = coarse.n_before_conv();
    let mut rng = StdRng::seed_from_u64(4);
    let image = Var::constant(Tensor::from_fn((2, 7 * 6 * 3), |_, _| rng.random::<f64>()));
    let (a, b) = (
        coarse.features(&p.vars[at..], &image),
        fine.features(&p.vars[at..], &image),
    );
    let moved = a
        .value()
        .data()
        .iter()
        .zip(b.value().data())
        .any(|(x, y)| (x - y).abs() > 1e-6);
    assert!(moved, "last_stride changes the feature map");
    check_meta_gradient_of(&fine);
}

#[test]
fn a_vision_network_refuses_missing_or_other_sized_frames() {
    let data = Dataset::generate(&small_recipe(2), |_| {}).unwrap();
    let config = PolicyConfig {
        vision: Some(TINY_VISION),
        ..PolicyConfig::default()
    };
    let path = std::env::temp_dir().join(format!("limber-vision-frames-{}", std::process::id()));
    let t = TrainConfig::default();
    let e = train(Method::Mil, &config, &t, &data, None, &path, |_| {})
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("policy.vision") && e.contains("7 × 6") && e.contains("none"),
        "{e}"
    );
    let other = imitate::vision::Frames {
        width: 8,
        height: 6,
        demos: vec![],
    };
    let e = train(Method::Mil, &config, &t, &data, Some(&other), &path, |_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("frames of 8 × 6") && e.contains("reads 7 × 6"), "{e}");
    // Moving distractor targets is an augmentation of the state input, not of frames.
    let moved = TrainConfig {
        distractors: true,
        ..TrainConfig::default()
    };
    let e = train(Method::Mil, &config, &moved, &data, None, &path, |_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("train.distractors") && e.contains("policy.vision"), "{e}");
    assert!(!path.exists(), "nothing written");
}

#[test]
fn baselines_gradients_are_exact() {
    for m in [Method::Contextual, Method::Lstm, Method::LstmAttention, Method::MilNoBt] {
        check_meta_gradient(m);
    }
    for m in Method::ALL {
        assert_eq!(
            tiny(m).n_before_conv(),
            tiny(m).param_shapes().len(),
            "{m}: no convolutions"
        );
    }
}

fn small_recipe(tasks: usize) -> Recipe {
    Recipe {
        split: Split::Train,
        seed: 7,
        tasks,
        demos_per_task: 3,
        expert: ExpertConfig {
            candidates: 60,
            ..ExpertConfig::default()
        },
    }
}

#[test]
fn datasets_are_seeded_and_refuse_other_files() {
    let dir = std::env::temp_dir().join(format!("limber-demos-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("d.safetensors");
    let recipe = small_recipe(2);
    let a = Dataset::cached(&path, &recipe, |_| {}).unwrap();
    let b = Dataset::generate(&recipe, |_| {}).unwrap();
    assert_eq!(a.demos, b.demos, "the same recipe gives the same demonstrations");
    for (task, demos) in a.tasks.iter().zip(a.demos.chunks(3)) {
        for d in demos {
            let o = &d.obs;
            let targets = [0, 1, 2].map(|i| [o[6 + 2 * i] as f64, o[7 + 2 * i] as f64]);
            assert!(
                envs::reach::reached(&d.tips, targets[task.goal]),
                "every demonstration reaches"
            );
        }
    }
    let loaded = Dataset::load(&path).unwrap();
    assert_eq!(loaded.demos, a.demos);
    // A policy checkpoint is not a demo file: the message names the file and the field.
    let net = tiny(Method::Mil);
    let params = net.init::<f32>(&mut StdRng::seed_from_u64(0));
    let other = dir.join("other.safetensors");
    dynamics::Checkpoint::new(&params)
        .with_meta("domain", &"push")
        .save(&other)
        .unwrap();
    let e = Dataset::load(&other).unwrap_err().to_string();
    assert!(e.contains("other.safetensors") && e.contains("domain"), "{e}");
    dynamics::Checkpoint::new(&params)
        .with_meta("domain", &"reach")
        .with_meta("horizon", &50)
        .with_meta("obs_dim", &10)
        .save(&other)
        .unwrap();
    let e = Dataset::load(&other).unwrap_err().to_string();
    assert!(e.contains("obs_dim") && e.contains("10"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn training_resumes_to_the_same_parameters_and_adaptation_helps() {
    let dir = std::env::temp_dir().join(format!("limber-mil-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let data = Dataset::generate(&small_recipe(8), |_| {}).unwrap();
    let config = PolicyConfig {
        hidden: vec![64, 64],
        ..PolicyConfig::default()
    };
    let run = |iterations, path: &std::path::Path| {
        let t = TrainConfig {
            iterations,
            checkpoint_every: 20,
            ..TrainConfig::default()
        };
        train(Method::Mil, &config, &t, &data, None, path, |_| {}).unwrap().0
    };
    let whole = run(300, &dir.join("whole.safetensors"));
    let part = dir.join("part.safetensors");
    run(140, &part);
    let resumed = run(300, &part);
    assert_eq!(
        whole.params.values(),
        resumed.params.values(),
        "resumed run = uninterrupted run"
    );
    let loaded = imitate::train::load(&part).unwrap();
    assert_eq!(loaded.params.values(), whole.params.values());

    // Adapted on one demonstration of a task, the policy imitates another demonstration of the
    // same task better than unadapted (on most tasks, and on average).
    let net = &whole.network;
    let (mut better, mut pre, mut post) = (0, 0.0, 0.0);
    for t in 0..data.tasks.len() {
        let demos = data.of_task(t);
        let support = [whole.demo(&demos[0], None)];
        let query = [whole.demo(&demos[2], None)];
        let phi = net.adapt(&whole.params.vars, &support, false);
        let before = net.loss(&whole.params.vars, &Context::None, &query, false).item();
        let after = net.loss(&phi, &Context::None, &query, false).item();
        better += usize::from(after < before);
        pre += before;
        post += after;
    }
    assert!(
        post < pre && better * 2 > data.tasks.len(),
        "pre {pre}, post {post}, better on {better}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_annealed_run_resumes_exactly_and_only_into_a_run_of_its_length() {
    let dir = std::env::temp_dir().join(format!("limber-mil-cosine-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let data = Dataset::generate(&small_recipe(4), |_| {}).unwrap();
    let config = PolicyConfig {
        hidden: vec![32, 32],
        ..PolicyConfig::default()
    };
    let t = |iterations, cosine| TrainConfig {
        iterations,
        cosine,
        lr: 3e-3,
        checkpoint_every: 20,
        ..TrainConfig::default()
    };
    let run = |t: &TrainConfig, path: &std::path::Path| train(Method::Mil, &config, t, &data, None, path, |_| {});
    let whole = run(&t(60, true), &dir.join("whole.safetensors")).unwrap().0;
    let constant = run(&t(60, false), &dir.join("constant.safetensors")).unwrap().0;
    assert_ne!(
        whole.params.values(),
        constant.params.values(),
        "the schedule changes the steps"
    );
    // Killed after its checkpoint at iteration 40, resumed: the parameters of the whole run.
    let part = dir.join("part.safetensors");
    let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        train(Method::Mil, &config, &t(60, true), &data, None, &part, |step| {
            if let Step::Meta { iteration: 41, .. } = step {
                panic!("killed");
            }
        })
    }));
    assert!(killed.is_err());
    assert_eq!(
        run(&t(60, true), &part).unwrap().0.params.values(),
        whole.params.values()
    );
    // Its schedule depends on its length: a longer run is refused, naming the file and what differs.
    let e = run(&t(80, true), &part).unwrap_err().to_string();
    assert!(e.contains("part.safetensors") && e.contains("training settings"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A scene and random torques in it, and what the arm does with them in MuJoCo.
fn random_replay(seed: u64) -> (envs::reach::Layout, Vec<[f64; 2]>, imitate::expert::Trajectory) {
    let mut rng = StdRng::seed_from_u64(seed);
    let layout = envs::reach::Layout::sample(&mut rng, [[1.0, 0.0, 0.0]; 3]);
    let actions: Vec<[f64; 2]> = (0..envs::reach::T)
        .map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)])
        .collect();
    let replayed = replay(&layout, &actions);
    (layout, actions, replayed)
}

/// What the arm does in `layout` with `actions`, as a demonstration.
fn replay(layout: &envs::reach::Layout, actions: &[[f64; 2]]) -> imitate::expert::Trajectory {
    let mut reach = envs::reach::Reach::new().unwrap();
    reach.reset(layout);
    let mut t = imitate::expert::Trajectory {
        obs: vec![],
        actions: vec![],
        tips: vec![],
    };
    for a in actions {
        t.obs.extend(reach.observation().map(|x| x as f32));
        t.actions.extend(a.map(|x| x as f32));
        reach.step(*a).unwrap();
        t.tips.push(reach.tip());
    }
    t
}

/// The largest elementwise difference of two observation sequences.
fn largest_difference(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

#[test]
fn turned_and_mirrored_demonstrations_are_what_the_arm_does_in_the_turned_scene() {
    use envs::reach::Layout;
    let (layout, actions, original) = random_replay(11);
    for (angle, mirror) in [(0.7, false), (-2.0, true), (3.0, true)] {
        let m = if mirror { -1.0 } else { 1.0 };
        let (c, s) = (f64::cos(angle), f64::sin(angle));
        let turn = |p: [f64; 2]| [c * p[0] - s * m * p[1], s * p[0] + c * m * p[1]];
        let turned_layout = Layout {
            targets: layout.targets.map(turn),
            colors: layout.colors,
            qpos: [m * layout.qpos[0] + angle, m * layout.qpos[1]],
        };
        let turned_actions: Vec<_> = actions.iter().map(|a| a.map(|x| m * x)).collect();
        let simulated = replay(&turned_layout, &turned_actions);
        let predicted = original.transformed(angle, mirror);
        let worst = largest_difference(&simulated.obs, &predicted.obs);
        assert!(
            worst < 1e-4,
            "angle {angle}, mirror {mirror}: observations differ by {worst}"
        );
        assert_eq!(simulated.actions, predicted.actions);
        for (a, b) in simulated.tips.iter().zip(&predicted.tips) {
            assert!(envs::reach::dist(*a, *b) < 1e-5);
        }
    }
}

#[test]
fn moved_distractors_are_what_the_arm_does_in_the_scene_with_them_moved() {
    use envs::reach::{dist, Layout, OBS_DIM, T};
    let (layout, actions, original) = random_replay(12);
    let mut rng = StdRng::seed_from_u64(13);
    for goal in 0..3 {
        let moved = original.with_distractors_moved(goal, &mut rng);
        let at = |i: usize| {
            let j = envs::reach::TARGETS_AT + 2 * i;
            [moved.obs[j] as f64, moved.obs[j + 1] as f64]
        };
        let targets = [at(0), at(1), at(2)];
        assert_eq!(
            targets[goal],
            layout.targets[goal].map(|x| x as f32 as f64),
            "the goal stays"
        );
        for i in (0..3).filter(|&i| i != goal) {
            assert!(dist(targets[i], layout.targets[i]) > 1e-6, "slot {i} is not moved");
            assert!(
                (0.08..0.25).contains(&dist(targets[i], [0.0; 2])),
                "slot {i} outside the annulus"
            );
            for j in (0..3).filter(|&j| j != i) {
                assert!(dist(targets[i], targets[j]) >= 0.1, "slots {i} and {j} overlap");
            }
        }
        // The same actions in the scene with those targets: the same demonstration.
        let simulated = replay(&Layout { targets, ..layout }, &actions);
        let worst = largest_difference(&simulated.obs, &moved.obs);
        assert!(worst < 1e-6, "goal {goal}: observations differ by {worst}");
        assert_eq!(
            (simulated.actions, simulated.tips),
            (moved.actions.clone(), moved.tips.clone())
        );
        assert_eq!(moved.obs.len(), T * OBS_DIM);
    }
}

#[test]
fn image_symmetries_are_the_frames_of_the_turned_demonstration() {
    use envs::reach::{Reach, OBS_DIM};
    use imitate::domain::Task;
    use imitate::expert::Trajectory;
    use imitate::vision::{render, symmetry, with_camera};
    let mut rng = StdRng::seed_from_u64(5);
    let task = Task::sample(&mut rng, Split::Train);
    let mut env = Reach::new().unwrap();
    env.reset(&task.layout(&mut rng));
    let mut obs = vec![];
    for t in 0..6 {
        env.step([0.8, if t < 3 { -0.6 } else { 0.9 }]).unwrap();
        obs.extend(env.observation().map(|x| x as f32));
    }
    let rows = obs.len() / OBS_DIM;
    let traj = Trajectory {
        obs,
        actions: vec![0.0; rows * 2],
        tips: vec![[0.0; 2]; rows],
    };
    let (w, h) = (80, 64);
    // Pixels with a channel more than 40 apart.
    let differing = |a: &[u8], b: &[u8]| {
        a.chunks(3)
            .zip(b.chunks(3))
            .filter(|(p, q)| p.iter().zip(q.iter()).any(|(x, y)| x.abs_diff(*y) > 40))
            .count()
    };
    let frames = with_camera(w, h, |cam| render(cam, &task, &traj)).unwrap();
    for (turns, mirror) in [(1, false), (2, true), (3, false), (0, true)] {
        let turned = traj.transformed(turns as f64 * std::f64::consts::FRAC_PI_2, mirror);
        let rendered = with_camera(w, h, |cam| render(cam, &task, &turned)).unwrap();
        let permuted = symmetry(&frames, w, h, turns, mirror);
        let off = differing(&rendered, &permuted);
        assert!(
            off * 100 < rows * w * h,
            "{turns} quarter turns, mirror {mirror}: {off} of {} pixels differ",
            rows * w * h
        );
        let unpermuted = differing(&frames, &rendered);
        assert!(
            unpermuted > 3 * off,
            "the turn moved too little to tell: {unpermuted} vs {off}"
        );
    }
}

#[test]
fn pretrained_convolutions_are_shared_and_frozen_ones_read_the_features_unfrozen_ones_compute() {
    use imitate::train::Step;
    use imitate::vision::{Frames, Rendering};
    use std::sync::Mutex;
    let data = Dataset::generate(&small_recipe(2), |_| {}).unwrap();
    let mut rng = StdRng::seed_from_u64(3);
    let frame = TINY_VISION.width * TINY_VISION.height * 3;
    let frames = Frames {
        width: TINY_VISION.width,
        height: TINY_VISION.height,
        demos: (0..data.demos.len())
            .map(|i| {
                (0..2)
                    .map(|c| Rendering {
                        demo: if c == 0 {
                            data.demos[i].clone()
                        } else {
                            data.demos[i].transformed(rng.random_range(-3.0..3.0), true)
                        },
                        task: data.tasks[i / data.recipe.demos_per_task],
                        pixels: (0..envs::reach::T * frame).map(|_| rng.random()).collect(),
                    })
                    .collect()
            })
            .collect(),
    };
    let dir = std::env::temp_dir().join(format!("limber-frozen-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let run_method = |method: Method, freeze: bool, iterations: usize, pretrain: usize| {
        let config = PolicyConfig {
            hidden: vec![16],
            vision: Some(VisionConfig {
                pretrain,
                freeze,
                ..TINY_VISION
            }),
            ..PolicyConfig::default()
        };
        let t = TrainConfig {
            iterations,
            meta_batch: 3,
            ..TrainConfig::default()
        };
        let (pose, meta, tables) = (Mutex::new(vec![]), Mutex::new(vec![]), Mutex::new(0));
        // One folder per method: each pretrains (or reads the cache) on its own.
        std::fs::create_dir_all(dir.join(method.name())).unwrap();
        let path = dir
            .join(method.name())
            .join(format!("{freeze}-{iterations}-{pretrain}.safetensors"));
        let (policy, _) = train(method, &config, &t, &data, Some(&frames), &path, |s| match s {
            Step::Pose { loss, .. } => pose.lock().unwrap().push(loss),
            Step::Meta { loss, .. } => meta.lock().unwrap().push(loss),
            Step::Table { .. } => *tables.lock().unwrap() += 1,
        })
        .unwrap();
        let tables = tables.into_inner().unwrap();
        (policy, pose.into_inner().unwrap(), meta.into_inner().unwrap(), tables)
    };
    let run = |freeze, iterations, pretrain| run_method(Method::Mil, freeze, iterations, pretrain);
    let (pretrained, pose, _, _) = run(true, 0, 5);
    assert_eq!(pose.len(), 5, "pretrained");
    // Every later run of this data and these settings reads the pretraining from its cache.
    let (frozen, pose_frozen, meta_frozen, tabulated) = run(true, 3, 5);
    let (live, pose_live, meta_live, _) = run(false, 3, 5);
    assert!(pose_frozen.is_empty() && pose_live.is_empty(), "read from the cache");
    // A longer frozen run reads the feature points from the table made by the first one, and
    // sees the same first meta-loss.
    let (_, _, meta_cached, retabulated) = run(true, 4, 5);
    assert_eq!((tabulated, retabulated), (data.demos.len(), 0), "the table is cached");
    assert_eq!(
        meta_cached[0], meta_frozen[0],
        "the cached table holds the same feature points"
    );
    assert_eq!(run(true, 0, 6).1.len(), 6, "other settings: pretrained again");
    // Other convolutions (pretrained for 6 steps) are tabulated again.
    assert_eq!(
        run(true, 3, 6).3,
        data.demos.len(),
        "other convolutions: tabulated again"
    );
    // The first meta-step sees the same draws through the same convolutions: from the table, or
    // computed from the (permuted) frames.
    assert!(
        (meta_frozen[0] - meta_live[0]).abs() <= 1e-5 * meta_live[0].abs(),
        "frozen {} vs live {}",
        meta_frozen[0],
        meta_live[0]
    );
    let n = frozen.network.n_before_conv();
    let convs = |p: &imitate::train::Policy| p.params.values()[n..].to_vec();
    let init = frozen.network.init::<f32>(&mut StdRng::seed_from_u64(0));
    assert_ne!(
        convs(&pretrained),
        init.values()[n..].to_vec(),
        "pretraining moves the convolutions"
    );
    assert_eq!(convs(&frozen), convs(&pretrained), "frozen: the convolutions stay");
    assert_ne!(convs(&live), convs(&pretrained));
    assert_ne!(
        frozen.params.values()[..n],
        pretrained.params.values()[..n],
        "the body learns"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Renderings at the vision preset's frame size, plain.
const FRAMES: VisionConfig = VisionConfig {
    width: 80,
    height: 64,
    ..TINY_VISION
};

/// Every demonstration of `data` in three renderings (seed 5), drawn plain and with `changed`.
fn three_renderings(data: &Dataset, changed: VisionConfig) -> (imitate::vision::Frames, imitate::vision::Frames) {
    let render = |v: &VisionConfig| imitate::vision::Frames::render(data, v, 3, 5, || {}).unwrap();
    (render(&FRAMES), render(&changed))
}

#[test]
fn recoloured_renderings_show_one_task_in_new_colours() {
    use imitate::domain::Task;
    use imitate::vision::recolored;
    let held_out: Vec<usize> = Task::list(Split::Test, 9, 500).iter().map(Task::target_color).collect();
    let task = Task::list(Split::Train, 1, 1)[0];
    let mut targets = std::collections::BTreeSet::new();
    for c in 1..40 {
        let r = recolored(&task, 0, c, 7);
        assert_eq!(
            r,
            recolored(&task, 0, c, 7),
            "drawn from the task, the copy and the seed"
        );
        assert_eq!(r.goal, task.goal, "the same target is the goal");
        assert!(!held_out.contains(&r.target_color()), "{r:?}: a held-out target colour");
        assert!(r.colors[0] != r.colors[1] && r.colors[1] != r.colors[2] && r.colors[0] != r.colors[2]);
        targets.insert(r.target_color());
    }
    assert!(targets.len() > 10, "the target's colour varies: {targets:?}");
    // Rendered: copy 0 in the task's own colours, copy c of every demonstration of a task in the
    // same new colours, and the pixels show them.
    let data = Dataset::generate(&small_recipe(2), |_| {}).unwrap();
    let k = data.recipe.demos_per_task;
    let (plain, colored) = three_renderings(
        &data,
        VisionConfig {
            recolor: true,
            ..FRAMES
        },
    );
    for (i, (p, q)) in plain.demos.iter().zip(&colored.demos).enumerate() {
        assert_eq!(q[0].task, data.tasks[i / k]);
        assert!(q[0].pixels == p[0].pixels, "copy 0 as demonstrated");
        for c in 1..3 {
            assert_eq!(q[c].task, colored.demos[i / k * k][c].task, "one task's copy {c}");
            assert_eq!(q[c].demo.obs, p[c].demo.obs, "the same turn");
            assert_ne!(q[c].task.colors, data.tasks[i / k].colors);
            assert!(q[c].pixels != p[c].pixels, "drawn in the new colours");
        }
    }
}

#[test]
fn renderings_with_moved_distractors_keep_the_arm_the_goal_and_the_turn() {
    use envs::reach::{dist, OBS_DIM, TARGETS_AT};
    use imitate::policy::VISION_STATE;
    use imitate::vision::{render, with_camera};
    let data = Dataset::generate(&small_recipe(2), |_| {}).unwrap();
    let k = data.recipe.demos_per_task;
    let (plain, frames) = three_renderings(
        &data,
        VisionConfig {
            distractors: true,
            ..FRAMES
        },
    );
    let slot = |o: &[f32], j: usize| [o[TARGETS_AT + 2 * j] as f64, o[TARGETS_AT + 2 * j + 1] as f64];
    for (i, (p, q)) in plain.demos.iter().zip(&frames.demos).enumerate() {
        let goal = data.tasks[i / k].goal;
        assert!(
            q[0].pixels == p[0].pixels && q[0].demo.obs == p[0].demo.obs,
            "copy 0 as demonstrated"
        );
        for c in 1..3 {
            let (a, b) = (&p[c].demo, &q[c].demo);
            assert_eq!(
                (&a.actions, &a.tips),
                (&b.actions, &b.tips),
                "the same turned demonstration"
            );
            for (x, y) in a.obs.chunks_exact(OBS_DIM).zip(b.obs.chunks_exact(OBS_DIM)) {
                assert_eq!(x[..VISION_STATE], y[..VISION_STATE], "what the policy reads of the arm");
                assert_eq!(slot(x, goal), slot(y, goal), "the goal stays");
                for j in (0..3).filter(|&j| j != goal) {
                    assert!(
                        dist(slot(x, j), slot(y, j)) > 1e-6,
                        "copy {c}: distractor {j} not moved"
                    );
                    assert_eq!(slot(y, j), slot(&b.obs, j), "one place for the whole demonstration");
                }
            }
            // The frames are MuJoCo's of the scene as moved, and differ from the unmoved ones.
            let drawn = with_camera(80, 64, |cam| render(cam, &q[c].task, b)).unwrap();
            assert!(drawn == q[c].pixels);
            assert!(q[c].pixels != p[c].pixels, "copy {c}: the moved targets are drawn");
        }
    }
}

#[test]
fn a_demonstrations_views_are_its_turned_scene_in_state_and_frames_alike() {
    use envs::reach::{OBS_DIM, T};
    use imitate::eval::{view, SYMMETRIES};
    use imitate::train::Policy;
    use imitate::vision::{render, to_unit, with_camera, Frames};
    use std::f64::consts::FRAC_PI_2;
    let data = Dataset::generate(&small_recipe(1), |_| {}).unwrap();
    let frames = Frames::render(&data, &FRAMES, 1, 5, || {}).unwrap();
    let obs: Vec<f32> = data.demos.iter().flat_map(|d| d.obs.clone()).collect();
    let rows = obs.len() / OBS_DIM;
    let network = Network::new(
        Method::Mil,
        &PolicyConfig {
            vision: Some(FRAMES),
            ..PolicyConfig::default()
        },
    );
    let policy = Policy {
        params: network.init(&mut StdRng::seed_from_u64(1)),
        network,
        normalizer: dynamics::Normalizer::fit(&Tensor::from_vec(obs, (rows, OBS_DIM))),
    };
    let (w, h) = (FRAMES.width, FRAMES.height);
    let mut seen = Vec::new();
    for v in 0..SYMMETRIES {
        // The documented order: as demonstrated, mirrored, a quarter turn, a quarter turn mirrored, ...
        let turned = data.demos[0].transformed((v / 2) as f64 * FRAC_PI_2, v % 2 == 1);
        let expected = policy.demo(&turned, None);
        let got = view(&policy, &data, Some(&frames), 0, v);
        assert_eq!(
            got.obs.value().to_vec(),
            expected.obs.value().to_vec(),
            "view {v}: the arm"
        );
        assert_eq!(
            got.actions.value().to_vec(),
            expected.actions.value().to_vec(),
            "view {v}: the actions"
        );
        // Its frames are what MuJoCo draws for the turned demonstration (all but a few edge pixels).
        let drawn = to_unit(&with_camera(w, h, |cam| render(cam, &data.tasks[0], &turned)).unwrap());
        let images = got.images.as_ref().expect("frames").value().to_vec();
        assert_eq!(images.len(), T * w * h * 3);
        let off = images
            .iter()
            .zip(&drawn)
            .filter(|(a, b)| (*a - *b).abs() > 40.0 / 255.0)
            .count();
        assert!(
            off * 100 < images.len(),
            "view {v}: {off} of {} values differ",
            images.len()
        );
        seen.push(images);
    }
    for (a, b) in seen.iter().zip(&seen[1..]) {
        assert!(a != b, "eight different views");
    }
    // A state policy's views are the turned demonstration too.
    let state = Policy {
        network: Network::new(Method::Mil, &PolicyConfig::default()),
        ..policy.clone()
    };
    let turned = data.demos[0].transformed(3.0 * FRAC_PI_2, true);
    assert_eq!(
        view(&state, &data, None, 0, 7).obs.value().to_vec(),
        state.demo(&turned, None).obs.value().to_vec()
    );
}

#[test]
fn acting_in_the_views_turns_the_frame_with_the_scene_and_gives_an_equivariant_policy_its_own_torques() {
    use envs::reach::OBS_DIM;
    use imitate::eval::{torques_back, turned_views, SYMMETRIES};
    use imitate::vision::{frame, to_unit, with_camera};
    let data = Dataset::generate(&small_recipe(1), |_| {}).unwrap();
    let (w, h) = (FRAMES.width, FRAMES.height);
    let row = &data.demos[0].obs[10 * OBS_DIM..11 * OBS_DIM];
    let drawn = with_camera(w, h, |cam| frame(cam, &data.tasks[0], row)).unwrap();
    let (rows, pixels) = turned_views(row, Some((&drawn, w, h)), SYMMETRIES);
    let pixels = pixels.expect("frames");
    let len = w * h * 3;
    assert_eq!((rows.len(), pixels.len()), (SYMMETRIES * OBS_DIM, SYMMETRIES * len));
    for v in 0..SYMMETRIES {
        // Each view's frame is what MuJoCo draws for that view's observation (bar a few edge pixels).
        let r = &rows[v * OBS_DIM..(v + 1) * OBS_DIM];
        let expected = to_unit(&with_camera(w, h, |cam| frame(cam, &data.tasks[0], r)).unwrap());
        let got = &pixels[v * len..(v + 1) * len];
        let off = got
            .iter()
            .zip(&expected)
            .filter(|(a, b)| (*a - *b).abs() > 40.0 / 255.0)
            .count();
        assert!(off * 100 < len, "view {v}: {off} of {len} values differ");
    }
    // A policy equivariant by construction (the elbow's sine; the fingertip crossed with the
    // first target): turns leave both, a mirror flips both, as it flips torques.
    let g = |o: &[f32]| [o[3], o[4] * o[7] - o[5] * o[6]];
    let chosen = Tensor::from_fn((SYMMETRIES, 2), |v, j| g(&rows[v * OBS_DIM..])[j]);
    let back = torques_back(&chosen);
    let own = g(row);
    assert!(own.iter().all(|x| x.abs() > 1e-3), "{own:?}");
    for j in 0..2 {
        assert!(
            (back[j] - own[j] as f64).abs() < 1e-6,
            "joint {j}: {back:?} against {own:?}"
        );
    }
    // A policy blind to the symmetry (torques = the fingertip's coordinates) averages to nothing.
    let blind = Tensor::from_fn((SYMMETRIES, 2), |v, j| rows[v * OBS_DIM + 4 + j]);
    assert!(torques_back(&blind).iter().all(|x| x.abs() < 1e-6));
    assert!(row[4].abs() + row[5].abs() > 1e-2);
}

#[test]
fn support_views_need_mil_on_state_input_and_are_part_of_the_run() {
    let dir = std::env::temp_dir().join(format!("limber-mil-views-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let data = Dataset::generate(&small_recipe(4), |_| {}).unwrap();
    let config = PolicyConfig {
        hidden: vec![16, 16],
        lstm_hidden: 8,
        ..PolicyConfig::default()
    };
    let t = |support_views| TrainConfig {
        iterations: 20,
        support_views,
        checkpoint_every: 10,
        ..TrainConfig::default()
    };
    let path = dir.join("views.safetensors");
    for (method, views) in [(Method::Lstm, 8), (Method::Mil, 0), (Method::Mil, 9)] {
        let e = train(method, &config, &t(views), &data, None, &path, |_| {})
            .unwrap_err()
            .to_string();
        assert!(e.contains(&format!("support_views = {views}")), "{e}");
    }
    assert!(!path.exists(), "refused before anything was written");
    let trained = train(Method::Mil, &config, &t(8), &data, None, &path, |_| {})
        .unwrap()
        .0;
    assert!(trained
        .params
        .values()
        .iter()
        .all(|v| v.data().iter().all(|x| x.is_finite())));
    // A run adapting on eight views does not resume as a run adapting on one.
    let e = train(Method::Mil, &config, &t(1), &data, None, &path, |_| {})
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("views.safetensors") && e.contains("training settings"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
