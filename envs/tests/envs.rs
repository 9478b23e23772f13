//! Environments: layouts, determinism, rewards, perturbations, schedules, bad input.

use envs::perturb::{Perturbation, Schedule, Terrain};
use envs::suite;
use envs::{Env, EnvKind, TrueModel};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::path::PathBuf;

fn actions(n: usize, dim: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| (0..dim).map(|_| rng.random_range(-1.0..1.0)).collect())
        .collect()
}

fn rollout(env: &mut Env, seed: u64, acts: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let mut out = vec![env.reset(seed).unwrap()];
    for a in acts {
        out.push(env.step(a).unwrap().obs);
    }
    out
}

fn assets() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets")
}

#[test]
fn layouts_dims_and_timesteps() {
    let expect = [
        (EnvKind::Cheetah, 20, 6, 0.01),
        (EnvKind::CheetahSlope, 20, 6, 0.01),
        (EnvKind::CheetahPier, 20, 6, 0.01),
        (EnvKind::Ant, 41, 8, 0.02),
        (EnvKind::Arm, 23, 7, 0.02),
    ];
    for (kind, obs, act, dt) in expect {
        let mut env = Env::new(kind).unwrap();
        assert_eq!((env.obs_dim(), env.act_dim(), env.dt()), (obs, act, dt), "{kind}");
        assert_eq!(env.observation_layout().len(), obs);
        assert_eq!(env.reset(0).unwrap().len(), obs);
    }
    let cheetah = Env::new(EnvKind::Cheetah).unwrap();
    let layout = cheetah.observation_layout();
    assert_eq!(layout[0], "qpos:rootz");
    assert_eq!(layout[8], "qvel:rootx");
    assert_eq!(layout[17], "com:torso:x");
    // The pier's block joints come first in qpos but are not observed.
    let pier = Env::new(EnvKind::CheetahPier).unwrap();
    assert_eq!(pier.observation_layout(), layout);
    assert_eq!(
        Env::new(EnvKind::Arm).unwrap().observation_layout()[20],
        "object_minus_target:x"
    );
}

#[test]
fn reset_is_deterministic() {
    for kind in EnvKind::ALL {
        let mut env = Env::new(kind).unwrap();
        let acts = actions(60, env.act_dim(), 3);
        let a = rollout(&mut env, 7, &acts);
        let b = rollout(&mut env, 7, &acts);
        assert_eq!(a, b, "{kind}: same seed and actions");
        let mut fresh = Env::new(kind).unwrap();
        assert_eq!(a, rollout(&mut fresh, 7, &acts), "{kind}: a fresh env");
        assert_ne!(a[0], rollout(&mut env, 8, &acts)[0], "{kind}: another seed");
    }
}

#[test]
fn batched_reward_equals_env_reward() {
    for kind in EnvKind::ALL {
        let mut env = Env::new(kind).unwrap();
        let reward = env.reward_fn();
        let mut obs = env.reset(1).unwrap();
        let (mut s32, mut a32, mut n32, mut env_r) = (vec![], vec![], vec![], vec![]);
        for a in actions(40, env.act_dim(), 5) {
            let step = env.step(&a).unwrap();
            let sum: f64 = step.info.reward_terms.iter().map(|(_, v)| v).sum();
            assert_eq!(step.reward, sum, "{kind}: terms sum to the reward");
            assert_eq!(reward.reward(&obs, &a, &step.obs), step.reward, "{kind}");
            s32.extend(obs.iter().map(|&v| v as f32));
            a32.extend(a.iter().map(|&v| v as f32));
            n32.extend(step.obs.iter().map(|&v| v as f32));
            env_r.push(step.reward);
            obs = step.obs;
        }
        let mut out = vec![0f32; env_r.len()];
        reward.batch(&s32, &a32, &n32, &mut out);
        for (b, e) in out.iter().zip(&env_r) {
            // f32 observations: the COM difference over dt loses ~1e-5 absolute.
            assert!(
                (*b as f64 - e).abs() < 1e-3 * (1.0 + e.abs()),
                "{kind}: batch {b} vs env {e}"
            );
        }
    }
}

#[test]
fn disabled_joint_zeroes_its_control() {
    let mut env = Env::new(EnvKind::Cheetah).unwrap();
    env.set_schedule(Schedule::Fixed(Perturbation::DisabledJoint { joint: 2 }));
    env.reset(0).unwrap();
    env.step(&[0.5; 6]).unwrap();
    assert_eq!(env.ctrl(), &[0.5, 0.5, 0.0, 0.5, 0.5, 0.5]);
    // A disabled joint changes the trajectory.
    let acts = actions(50, 6, 1);
    let crippled = rollout(&mut env, 0, &acts);
    env.set_schedule(Schedule::Fixed(Perturbation::None));
    assert_ne!(crippled.last(), rollout(&mut env, 0, &acts).last());
}

#[test]
fn actuator_gains_scale_each_control_and_a_zero_gain_is_a_disabled_joint() {
    let mut env = Env::new(EnvKind::Cheetah).unwrap();
    let gains = |g: [f64; 6]| Schedule::Fixed(Perturbation::ActuatorGains { gains: g.to_vec() });
    env.set_schedule(gains([0.3, 1.5, 0.0, 1.0, 0.5, 1.0]));
    env.reset(0).unwrap();
    env.step(&[0.5, 0.5, 0.5, -0.5, 1.0, 2.0]).unwrap();
    // ctrlrange ±1: gain × the action clipped to [-1, 1], clipped again to the range.
    let want = [0.15, 0.75, 0.0, -0.5, 0.5, 1.0];
    assert!(
        env.ctrl().iter().zip(want).all(|(c, w)| (c - w).abs() < 1e-12),
        "{:?}",
        env.ctrl()
    );
    let acts = actions(50, 6, 1);
    let mut run = |s: Schedule| {
        env.set_schedule(s);
        rollout(&mut env, 0, &acts)
    };
    // Gain 0 on fthigh moves the cheetah exactly as disabling it does; gains of 1, as nothing.
    let disabled = run(Schedule::Fixed(Perturbation::DisabledJoint { joint: 3 }));
    assert_eq!(run(gains([1.0, 1.0, 1.0, 0.0, 1.0, 1.0])), disabled);
    let nominal = run(Schedule::Fixed(Perturbation::None));
    assert_eq!(run(gains([1.0; 6])), nominal);
    assert_ne!(run(gains([1.0, 1.0, 1.0, 0.5, 1.0, 1.0])).last(), nominal.last());
    // A task file names a bad gain; a distribution draws each gain in its range.
    let dir = std::env::temp_dir().join(format!("limber-gains-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("weak.toml");
    std::fs::write(&file, "env = \"cheetah\"\n[schedule]\nschedule = \"fixed\"\nkind = \"actuator_gains\"\ngains = [1, 1, -0.5, 1, 1, 1]\n").unwrap();
    let e = envs::Task::load(&file).unwrap_err().to_string();
    assert!(e.contains("weak.toml") && e.contains("gains[2] = -0.5"), "{e}");
    let d = envs::perturb::Distribution::ActuatorGains { gain: (0.3, 1.5) };
    let mut rng = StdRng::seed_from_u64(0);
    for _ in 0..20 {
        match d.sample(&mut rng) {
            Perturbation::ActuatorGains { gains } => {
                assert!(
                    gains.len() == 6 && gains.iter().all(|g| (0.3..=1.5).contains(g)),
                    "{gains:?}"
                )
            }
            p => panic!("{p:?}"),
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn ant_controls_are_rescaled_and_legs_crippled() {
    let mut env = Env::new(EnvKind::Ant).unwrap();
    env.set_schedule(Schedule::Fixed(Perturbation::CrippledLeg { leg: 3, shrink: true }));
    env.reset(0).unwrap();
    env.step(&[1.0, -1.0, 0.5, -0.5, 1.0, 1.0, 1.0, 2.0]).unwrap();
    // ctrlrange ±150; leg 3 = actions 0 and 1; out-of-range actions are clipped.
    assert_eq!(env.ctrl(), &[0.0, 0.0, 75.0, -75.0, 150.0, 150.0, 150.0, 150.0]);
}

#[test]
fn terrain_profiles_match_the_reference_construction() {
    let gentle = Terrain::gentle().elevations();
    assert_eq!(gentle[249], 0.0);
    assert!((gentle[340] - 1.0).abs() < 1e-12 && (gentle[499] - 1.0).abs() < 1e-12);
    assert!(gentle.windows(2).all(|w| w[1] >= w[0]), "monotonic");
    let hill = Terrain::hill().elevations();
    let peak = hill.iter().cloned().fold(0.0, f64::max);
    assert!((peak - 0.6).abs() < 1e-12 && hill[264] == peak && hill[290] == 0.0);
    let basin = Terrain::basin().elevations();
    assert!((basin[0] - 0.55).abs() < 1e-12 && basin[264] == 0.0);
    let steep = Terrain::steep().elevations();
    assert!((steep[499] - 4.0).abs() < 1e-12);
    let mut rng = StdRng::seed_from_u64(0);
    for _ in 0..20 {
        let t = Terrain::training(&mut rng);
        assert!((0.2..1.0).contains(&t.height) && t.walls.len() == 6 && t.walls[0].1 > 0.0);
    }
}

#[test]
fn cheetah_starts_above_the_terrain_and_climbs_it() {
    let mut env = Env::new(EnvKind::CheetahSlope).unwrap();
    env.set_schedule(Schedule::Fixed(Perturbation::Terrain(Terrain::basin())));
    let obs = env.reset(0).unwrap();
    // Basin starts at 0.55 m: the torso (rootz is relative to its 0.7 m rest height) is put
    // that much higher, not inside the terrain.
    assert!((obs[0] - 0.55).abs() < 0.05, "rootz {}", obs[0]);
    let mut z = 0.0;
    for _ in 0..100 {
        z = env.step(&[0.0; 6]).unwrap().obs[0];
    }
    // On the flat floor it settles at rootz ≈ -0.13; here 0.55 m higher, not fallen through.
    assert!(z > 0.3, "the cheetah rests on the terrain, not below it: rootz {z}");
}

#[test]
fn pier_damping_changes_the_blocks() {
    let mut env = Env::new(EnvKind::CheetahPier).unwrap();
    let acts = actions(150, 6, 2);
    let run = |env: &mut Env, d: f64| {
        env.set_schedule(Schedule::Fixed(Perturbation::PierBlocks {
            damping: vec![d; 8],
            friction: vec![0.4; 8],
        }));
        rollout(env, 0, &acts).last().unwrap().clone()
    };
    assert_ne!(run(&mut env, 0.0), run(&mut env, 10.0));
    assert_eq!(run(&mut env, 3.0), run(&mut env, 3.0));
    assert!(
        env.apply(Perturbation::ObjectForce { g: 1.0 }).is_err(),
        "an arm perturbation on the pier"
    );
}

#[test]
fn object_force_pushes_the_arm_down() {
    let mut env = Env::new(EnvKind::Arm).unwrap();
    let drop = |env: &mut Env, g: f64| {
        env.set_schedule(Schedule::Fixed(Perturbation::ObjectForce { g }));
        let z0 = env.reset(0).unwrap()[22];
        let mut z = z0;
        for _ in 0..50 {
            z = env.step(&[0.0; 7]).unwrap().obs[22];
        }
        z0 - z
    };
    let (none, strong) = (drop(&mut env, 0.0), drop(&mut env, 6.0));
    assert!(
        strong > none + 0.01,
        "object z drop {strong} with g = 6 vs {none} without"
    );
}

#[test]
fn schedules_switch_and_resample() {
    let mut env = Env::new(EnvKind::Cheetah).unwrap();
    env.set_schedule(suite::test_task('c').unwrap().schedule);
    env.reset(0).unwrap();
    let mut events = vec![];
    for t in 0..600 {
        if let Some(p) = env.step(&[0.1; 6]).unwrap().info.event {
            events.push((t, p));
        }
    }
    assert_eq!(events, vec![(500, Perturbation::DisabledJoint { joint: 4 })]);
    let mut arm = Env::new(EnvKind::Arm).unwrap();
    arm.set_schedule(suite::test_task('m').unwrap().schedule);
    arm.reset(0).unwrap();
    let at: Vec<usize> = (0..160)
        .filter(|_| arm.step(&[0.0; 7]).unwrap().info.event.is_some())
        .collect();
    assert_eq!(at, vec![50, 100, 150]);
}

#[test]
fn save_and_restore_replay_exactly() {
    for kind in EnvKind::ALL {
        let mut env = Env::new(kind).unwrap();
        env.set_schedule(Schedule::Sampled(suite::training(kind)));
        let acts = actions(40, env.act_dim(), 9);
        env.reset(4).unwrap();
        for a in &acts[..20] {
            env.step(a).unwrap();
        }
        let saved = env.save_state();
        let first: Vec<_> = acts[20..].iter().map(|a| env.step(a).unwrap().obs).collect();
        env.restore_state(&saved);
        let again: Vec<_> = acts[20..].iter().map(|a| env.step(a).unwrap().obs).collect();
        assert_eq!(first, again, "{kind}");
    }
}

#[test]
fn true_model_rollouts_equal_env_steps() {
    for kind in [EnvKind::Cheetah, EnvKind::Arm] {
        let mut env = Env::new(kind).unwrap();
        let p = if kind == EnvKind::Arm {
            Perturbation::ObjectForce { g: 1.5 }
        } else {
            Perturbation::DisabledJoint { joint: 1 }
        };
        env.set_schedule(Schedule::Fixed(p));
        env.reset(2).unwrap();
        let saved = env.save_state();
        let (n, h, a, o) = (9, 12, env.act_dim(), env.obs_dim());
        let seqs = actions(n * h, a, 11).concat();
        let model = TrueModel::new(&env);
        let mut predicted = vec![0.0; n * h * o];
        assert_eq!(model.rollouts(&saved, &seqs, h, &mut predicted), 0);
        for i in 0..n {
            env.restore_state(&saved);
            for k in 0..h {
                let obs = env.step(&seqs[(i * h + k) * a..(i * h + k + 1) * a]).unwrap().obs;
                assert_eq!(
                    obs,
                    predicted[(i * h + k) * o..(i * h + k + 1) * o],
                    "{kind} seq {i} step {k}"
                );
            }
        }
    }
}

#[test]
fn bad_actions_are_errors_naming_the_index() {
    let mut env = Env::new(EnvKind::Cheetah).unwrap();
    let e = env.step(&[0.0; 6]).unwrap_err().to_string();
    assert!(e.contains("before reset"), "{e}");
    env.reset(0).unwrap();
    let e = env.step(&[0.0; 5]).unwrap_err().to_string();
    assert!(e.contains("5 entries, expected 6"), "{e}");
    let e = env.step(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]).unwrap_err().to_string();
    assert!(e.contains("action[2] is NaN"), "{e}");
    let e = env
        .step(&[0.0, 0.0, 0.0, 0.0, f64::INFINITY, 0.0])
        .unwrap_err()
        .to_string();
    assert!(e.contains("action[4] is inf"), "{e}");
    env.step(&[0.0; 6]).expect("the env still works after refused actions");
}

/// Copies the assets to a temp folder with `edit` applied to `file`.
fn edited_assets(tag: &str, file: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("limber-assets-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for entry in std::fs::read_dir(assets()).unwrap() {
        let path = entry.unwrap().path();
        let mut text = std::fs::read_to_string(&path).unwrap();
        if path.file_name().unwrap() == file {
            text = edit(text);
        }
        std::fs::write(dir.join(path.file_name().unwrap()), text).unwrap();
    }
    dir
}

#[test]
fn user_mjcf_with_the_same_names_works_and_a_missing_name_is_named() {
    let env = Env::from_path(EnvKind::Ant, &assets().join("ant.xml")).unwrap();
    assert_eq!(env.obs_dim(), 41);
    let dir = edited_assets("rename", "cheetah_common.xml", |s| {
        s.replace(r#"joint="bfoot" name="bfoot""#, r#"joint="bfoot" name="back_foot""#)
    });
    let e = Env::from_path(EnvKind::Cheetah, &dir.join("half_cheetah.xml"))
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("no actuator named 'bfoot'") && e.contains("half_cheetah.xml"),
        "{e}"
    );
    let e = Env::from_path(EnvKind::Cheetah, &dir.join("missing.xml"))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("missing.xml") && e.contains("no such file"), "{e}");
}

#[test]
fn a_diverging_simulation_is_an_error_with_its_step() {
    // A 100x timestep and no damping: the cheetah blows up within a few steps.
    let dir = edited_assets("diverge", "cheetah_common.xml", |s| {
        s.replace(r#"timestep="0.01""#, r#"timestep="1.0""#)
    });
    let mut env = Env::from_path(EnvKind::Cheetah, &dir.join("half_cheetah.xml")).unwrap();
    env.reset(0).unwrap();
    let err = (0..1000).find_map(|_| env.step(&[1.0; 6]).err()).expect("diverges");
    let e = err.to_string();
    assert!(
        e.contains("half_cheetah.xml diverged at step ") && e.contains("bad q"),
        "{e}"
    );
    let e = env.step(&[0.0; 6]).unwrap_err().to_string();
    assert!(e.contains("reset"), "after divergence the env must be reset: {e}");
}

#[test]
fn the_task_suite_is_complete() {
    let tasks = suite::test_tasks();
    let ids: String = tasks.iter().map(|t| t.id).collect();
    assert_eq!(ids, "abcdefghijklm");
    for t in &tasks {
        let mut env = Env::new(t.env).unwrap();
        env.set_schedule(t.schedule.clone());
        env.reset(0).unwrap_or_else(|e| panic!("task ({}): {e}", t.id));
        env.step(&vec![0.0; env.act_dim()]).unwrap();
    }
    for kind in EnvKind::ALL {
        let mut env = Env::new(kind).unwrap();
        env.set_schedule(Schedule::Sampled(suite::training(kind)));
        env.reset(3).unwrap();
        assert_ne!(
            env.perturbation(),
            &Perturbation::None,
            "{kind} training samples a perturbation"
        );
    }
}

#[test]
fn the_training_distribution_task_files_are_the_envs_training_distributions() {
    // `scripts/validate.sh` tunes on these files: each must stay its env's training distribution.
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/tasks");
    for (file, kind) in [
        ("cheetah-training.toml", EnvKind::Cheetah),
        ("ant-training.toml", EnvKind::Ant),
        ("arm-training.toml", EnvKind::Arm),
        ("pier-training.toml", EnvKind::CheetahPier),
        ("slope-training.toml", EnvKind::CheetahSlope),
    ] {
        let task = envs::Task::load(&dir.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert_eq!(task.env, kind, "{file}");
        assert_eq!(task.schedule, Schedule::Sampled(suite::training(kind)), "{file}");
    }
}
