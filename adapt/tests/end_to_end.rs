//! Learning to adapt end to end, at small size: meta-training, the closed loop, model errors,
//! checkpoints and resume, bad input.

use adapt::closed_loop::{run, Controller, LoopConfig};
use adapt::config::{Config, PrecisionSetting, RuleKind};
use adapt::learner::Learner;
use adapt::train::{train, CHECKPOINT};
use dynamics::infer::Precision;
use dynamics::kernels::amx;
use envs::{suite, Env, EnvKind, Perturbation, Schedule};
use std::path::PathBuf;

fn small(env: EnvKind) -> Config {
    let mut cfg = Config::from_toml(include_str!("small.toml"), "small.toml").unwrap();
    cfg.env = env;
    cfg
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("limber-e2e-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn trained(env: EnvKind, name: &str) -> (Learner, Config) {
    let cfg = small(env);
    let learner = train(&cfg, &dir(name), false, &mut |_, _| {}, |_| {}).unwrap();
    (learner, cfg)
}

fn medians(learner: &Learner, cfg: &Config, schedule: Schedule, seed: u64) -> (f64, f64, f64) {
    let mut env = Env::new(cfg.env).unwrap();
    env.set_schedule(schedule);
    let loop_cfg = LoopConfig::test(cfg, cfg.eval.steps, seed);
    let controller = Controller::Learned {
        members: std::slice::from_ref(learner),
        rule: &learner.rule,
    };
    let r = run(controller, &mut env, &loop_cfg, |_, _| {}).unwrap();
    assert_eq!(
        r.records.iter().filter(|s| s.post_error.is_some()).count(),
        cfg.eval.steps + 1 - cfg.eval.error_horizon
    );
    (
        r.pre_error_median().unwrap(),
        r.post_error_median().unwrap(),
        r.total_return,
    )
}

/// Pre- and post-update median errors summed over three rollout seeds (less noise than one).
fn over_seeds(learner: &Learner, cfg: &Config, schedule: Schedule) -> (f64, f64) {
    (1..=3)
        .map(|seed| medians(learner, cfg, schedule.clone(), seed))
        .fold((0.0, 0.0), |(a, b), (p, q, _)| (a + p, b + q))
}

#[test]
fn gbac_adaptation_lowers_the_model_error_on_a_disabled_joint_cheetah() {
    let (learner, cfg) = trained(EnvKind::Cheetah, "cheetah");
    let (pre, post) = over_seeds(&learner, &cfg, suite::test_task('a').unwrap().schedule);
    assert!(post < pre, "post-update medians {post} are not below pre-update {pre}");
}

#[test]
fn gbac_adaptation_lowers_the_model_error_under_an_object_force() {
    let (learner, cfg) = trained(EnvKind::Arm, "arm");
    let (pre, post) = over_seeds(&learner, &cfg, Schedule::Fixed(Perturbation::ObjectForce { g: 1.5 }));
    assert!(post < pre, "post-update medians {post} are not below pre-update {pre}");
}

#[test]
fn a_resumed_run_equals_an_uninterrupted_one() {
    let mut cfg = small(EnvKind::Cheetah);
    cfg.train.iterations = 2;
    let d = dir("resume");
    train(&cfg, &d, false, &mut |_, _| {}, |_| {}).unwrap();
    cfg.train.iterations = 3;
    let resumed = train(&cfg, &d, true, &mut |_, _| {}, |r| {
        assert_eq!(r.iteration, 2, "only the missing iteration runs")
    })
    .unwrap();
    let whole = train(&cfg, &dir("whole"), false, &mut |_, _| {}, |_| {}).unwrap();
    assert_eq!(resumed.params.values(), whole.params.values());
    assert_eq!(resumed.adam.t, whole.adam.t);
    // A finished run is its checkpoint: without the data file it loads, and trains nothing.
    std::fs::remove_file(d.join("data.safetensors")).unwrap();
    let done = train(&cfg, &d, true, &mut |_, _| {}, |_| panic!("a finished run trained")).unwrap();
    assert_eq!(done.params.values(), whole.params.values());
}

#[test]
fn a_checkpoint_for_another_env_or_architecture_is_refused_by_name() {
    let mut cfg = small(EnvKind::Cheetah);
    cfg.train.iterations = 1;
    let d = dir("mismatch");
    let learner = train(&cfg, &d, false, &mut |_, _| {}, |_| {}).unwrap();
    let mut other = learner.arch.clone();
    other.env = EnvKind::Ant;
    let e = Learner::load(&d.join(CHECKPOINT), Some(&other))
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("env cheetah") && e.contains("env ant") && e.contains(CHECKPOINT),
        "{e}"
    );
    // Edit the architecture record to claim a wider net: the tensor that disagrees is named.
    let mut ck = dynamics::Checkpoint::<f32>::load(d.join(CHECKPOINT)).unwrap();
    let mut arch = learner.arch.clone();
    arch.hidden = vec![64, 80];
    ck = ck.with_meta("architecture", &arch);
    ck.save(d.join("edited.safetensors")).unwrap();
    let e = Learner::load(&d.join("edited.safetensors"), None)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("model/") && e.contains("shape"), "{e}");
}

#[test]
fn an_unknown_config_key_is_an_error_naming_it() {
    let text = include_str!("small.toml").replace("epochs = 60", "epocs = 60");
    let e = Config::from_toml(&text, "my.toml").err().unwrap().to_string();
    assert!(e.contains("my.toml") && e.contains("epocs"), "{e}");
    let e = Config::preset("fast").err().unwrap().to_string();
    assert!(e.contains("fast") && e.contains("quick"), "{e}");
    assert_eq!(Config::preset("quick").unwrap().rule.kind, RuleKind::Gbac);
    assert_eq!(Config::preset("paper").unwrap().model.hidden, vec![512, 512, 512]);
    // Precision: f32 unless asked; a wrong value names the choices; a bf16 config reads on any
    // CPU (its cached results too), and a run planning in bf16 needs AMX.
    assert_eq!(Config::preset("quick").unwrap().mpc.precision, PrecisionSetting::F32);
    // "auto" stays "auto" in the config; a run decides it (bf16 only where AMX is).
    let auto = Config::preset("standard").unwrap();
    assert_eq!(auto.mpc.precision, PrecisionSetting::Auto);
    let run = auto.for_this_cpu();
    let chosen = if amx::available() {
        PrecisionSetting::Bf16
    } else {
        PrecisionSetting::F32
    };
    assert_eq!(run.mpc.precision, chosen);
    let with =
        |p: &str| include_str!("small.toml").replace("horizon = 5", &format!("horizon = 5\nprecision = \"{p}\""));
    let e = Config::from_toml(&with("fp8"), "my.toml").err().unwrap().to_string();
    assert!(e.contains("fp8") && e.contains("bf16"), "{e}");
    let cfg = Config::from_toml(&with("bf16"), "my.toml").unwrap();
    assert_eq!(cfg.mpc.precision, PrecisionSetting::Bf16);
    match cfg.check_hardware("my.toml") {
        Ok(()) => assert!(amx::available()),
        Err(e) => assert!(!amx::available() && e.to_string().contains("mpc.precision"), "{e}"),
    }
}

#[test]
fn learned_step_sizes_are_trained_saved_and_used() {
    let mut cfg = small(EnvKind::Cheetah);
    cfg.rule.learn_step_sizes = true;
    let d = dir("psi");
    let learner = train(&cfg, &d, false, &mut |_, _| {}, |_| {}).unwrap();
    let (psi, adam) = learner.psi.as_ref().expect("ψ is learned");
    let moved = psi
        .vars
        .iter()
        .flat_map(|v| v.value().to_vec())
        .filter(|&s| (s - cfg.rule.alpha).abs() > 1e-4)
        .count();
    assert!(moved > 1000 && adam.t > 0, "ψ moved away from α in {moved} entries");
    let (loaded, _) = Learner::load(&d.join(CHECKPOINT), Some(&learner.arch)).unwrap();
    assert_eq!(loaded.psi.as_ref().unwrap().0.values(), psi.values());
    let (pre, post, _) = medians(&loaded, &cfg, suite::test_task('a').unwrap().schedule, 1);
    assert!(post < pre, "post-update median {post} is not below pre-update {pre}");
}

#[test]
fn rbac_hidden_state_lowers_the_model_error_after_warm_up() {
    let mut cfg = small(EnvKind::Cheetah);
    cfg.rule.kind = RuleKind::Rbac;
    cfg.model.lstm = vec![64];
    let d = dir("rbac");
    let learner = train(&cfg, &d, false, &mut |_, _| {}, |_| {}).unwrap();
    assert!(learner.arch.recurrent);
    let (loaded, _) = Learner::load(&d.join(CHECKPOINT), Some(&learner.arch)).unwrap();
    let (pre, post, _) = medians(&loaded, &cfg, suite::test_task('a').unwrap().schedule, 1);
    assert!(
        post < pre,
        "RBAC's state after the newest M transitions: median error {post} is not below the zero state's {pre}"
    );
    // Planned in bf16 (AMX), the hidden state still carries what the window taught it.
    if amx::available() {
        let mut bf16 = cfg.clone();
        bf16.mpc.precision = PrecisionSetting::Bf16;
        let (pre, post, _) = medians(&loaded, &bf16, suite::test_task('a').unwrap().schedule, 1);
        assert!(
            post < pre,
            "bf16 RBAC: median error {post} is not below the zero state's {pre}"
        );
    }
}

#[test]
fn every_planner_runs_in_the_closed_loop_seeded_and_the_filter_limits_commands() {
    use mpc::PlannerKind;
    let (learner, mut cfg) = trained(EnvKind::Cheetah, "planners");
    cfg.eval.steps = 40;
    cfg.eval.error_horizon = 4;
    let learned = Controller::Learned {
        members: std::slice::from_ref(&learner),
        rule: &learner.rule,
    };
    let roll = |cfg: &Config, controller: Controller| {
        let mut env = Env::new(EnvKind::Cheetah).unwrap();
        env.set_schedule(suite::test_task('a').unwrap().schedule);
        run(
            controller,
            &mut env,
            &LoopConfig::test(cfg, cfg.eval.steps, 3),
            |_, _| {},
        )
        .unwrap()
    };
    for planner in PlannerKind::ALL {
        for refine in [false, true] {
            cfg.mpc.planner = planner;
            cfg.mpc.refine = refine;
            let (a, b) = (roll(&cfg, learned), roll(&cfg, learned));
            assert!(a.total_return.is_finite(), "{planner} refine {refine}");
            assert_eq!(a.total_return, b.total_return, "{planner} refine {refine}: seeded");
        }
    }
    // With jerk limits no command moves faster than the velocity limit allows in one step, for
    // a learned model and MPC on the true model alike (one loop plans both).
    cfg.mpc.planner = PlannerKind::RandomShooting;
    cfg.mpc.refine = false;
    let velocity = 20.0;
    let dt = Env::new(EnvKind::Cheetah).unwrap().dt();
    let fastest = |r: &adapt::closed_loop::Rollout| {
        r.records
            .windows(2)
            .flat_map(|w| {
                w[0].action
                    .iter()
                    .zip(&w[1].action)
                    .map(|(u, v)| (v - u).abs() / dt)
                    .collect::<Vec<_>>()
            })
            .fold(0.0, f64::max)
    };
    for (name, controller) in [("learned", learned), ("true model", Controller::TrueModel)] {
        cfg.mpc.filter = Some(adapt::config::FilterConfig {
            velocity,
            acceleration: 400.0,
            jerk: 20_000.0,
        });
        let filtered = roll(&cfg, controller);
        let fast = fastest(&filtered);
        assert!(
            fast <= velocity * 1.01,
            "{name}: a command moved at {fast}/s, the limit is {velocity}"
        );
        cfg.mpc.filter = None;
        let jumps = fastest(&roll(&cfg, controller));
        assert!(
            jumps > velocity * 2.0,
            "{name}: random shooting alone jumps ({jumps}/s): the limit was tested"
        );
        // The true model measures no model error; a learned one does.
        let errors = filtered.records.iter().filter(|r| r.pre_error.is_some()).count();
        assert_eq!(errors > 0, name == "learned", "{name}: {errors} errors");
    }
}

#[test]
fn a_blind_input_changes_nothing_the_model_predicts_but_its_own_position() {
    use adapt::learner::{Architecture, Learner};
    use mpc::BatchDynamics;
    use rand::SeedableRng;
    let cfg = small(EnvKind::Cheetah);
    let env = Env::new(EnvKind::Cheetah).unwrap();
    let x = env
        .observation_layout()
        .iter()
        .position(|n| n == "com:torso:x")
        .unwrap();
    let mut blind_cfg = cfg.clone();
    blind_cfg.model.blind = vec!["com:torso:x".into()];
    let arch: Architecture = adapt::train::architecture(&blind_cfg, &env).unwrap();
    assert_eq!(arch.blind, [x]);
    let learner = Learner::new(arch, cfg.rule.clone(), 1e-3, &mut rand::rngs::StdRng::seed_from_u64(1));
    let model = learner.planning(&learner.params, Precision::F32);
    let mut ws = model.workspace(2);
    // Two rows, the same state but the second 25 m further along.
    let s0: Vec<f32> = (0..20).map(|i| (i as f32 * 0.37).sin()).collect();
    let mut states = [s0.clone(), s0].concat();
    states[20 + x] += 25.0;
    let actions = vec![0.3f32; 12];
    let mut next = vec![0.0f32; 40];
    model.predict(&mut ws, &states, &actions, &mut next);
    for d in 0..20 {
        let (delta0, delta1) = (next[d] - states[d], next[20 + d] - states[20 + d]);
        assert!((delta0 - delta1).abs() < 1e-4, "dim {d}: {delta0} vs {delta1}");
    }
    // An unknown name is refused, listing what the env observes.
    blind_cfg.model.blind = vec!["com:torso:w".into()];
    let e = adapt::train::architecture(&blind_cfg, &env).unwrap_err().to_string();
    assert!(
        e.contains("model.blind") && e.contains("com:torso:w") && e.contains("com:torso:x"),
        "{e}"
    );
}
