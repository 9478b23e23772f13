//! MPC with the true MuJoCo model.

use adapt::oracle::TrueDynamics;
use envs::{Env, EnvKind, Perturbation, Schedule};
use mpc::{BatchDynamics, Planner, RandomShooting};

#[test]
fn true_dynamics_predict_what_the_env_does() {
    let mut env = Env::new(EnvKind::Cheetah).unwrap();
    env.set_schedule(Schedule::Fixed(Perturbation::DisabledJoint { joint: 2 }));
    env.reset(0).unwrap();
    let model = TrueDynamics::new(&env);
    let mut ws = model.workspace(3);
    model.begin(&mut ws);
    let actions: Vec<f32> = (0..3 * 6).map(|i| ((i as f32) * 0.37).sin()).collect();
    let states = vec![0.0f32; 3 * 20];
    let mut next = vec![0.0f32; 3 * 20];
    model.predict(&mut ws, &states, &actions, &mut next);
    let saved = env.save_state();
    for r in 0..3 {
        env.restore_state(&saved);
        let a: Vec<f64> = actions[r * 6..(r + 1) * 6].iter().map(|&v| v as f64).collect();
        let obs = env.step(&a).unwrap().obs;
        for (p, o) in next[r * 20..(r + 1) * 20].iter().zip(&obs) {
            assert_eq!(*p, *o as f32);
        }
    }
}

#[test]
fn mpc_with_the_true_model_runs_forward() {
    let mut env = Env::new(EnvKind::Cheetah).unwrap();
    let mut obs = env.reset(0).unwrap();
    let mut model = TrueDynamics::new(&env);
    let reward = env.reward_fn();
    let batch = move |s: &[f32], a: &[f32], n: &[f32], out: &mut [f32]| reward.batch(s, a, n, out);
    let mut planner = RandomShooting::new(200, 10, 6, 0);
    let mut total = 0.0;
    for _ in 0..60 {
        let state: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
        let action: Vec<f64> = planner
            .plan(&model, &batch, &state)
            .action
            .iter()
            .map(|&v| v as f64)
            .collect();
        let step = env.step(&action).unwrap();
        total += step.info.reward_terms[0].1;
        obs = step.obs;
        model.set_state(&env.save_state());
    }
    assert!(total / 60.0 > 0.5, "mean forward reward {}", total / 60.0);
}
