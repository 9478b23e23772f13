//! bf16 planning on AMX tiles against f32, on the shipped demo model (GBAC, half-cheetah): from
//! the same candidates, bf16 picks a sequence that f32 rates within a few percent of its best.

use adapt::closed_loop::planner_reward;
use adapt::learner::Learner;
use adapt::model::Planning;
use dynamics::infer::Precision;
use dynamics::kernels::amx;
use envs::{Env, EnvKind};
use mpc::{BatchDynamics, Planner, RandomShooting};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::path::Path;

/// The return `model` predicts for `sequence` (H × A) from `state`.
fn predicted_return(
    model: &Planning,
    reward: &impl Fn(&[f32], &[f32], &[f32], &mut [f32]),
    state: &[f32],
    sequence: &[f32],
) -> f32 {
    let mut ws = model.workspace(1);
    model.begin(&mut ws);
    let (mut s, mut next, mut r) = (state.to_vec(), vec![0.0; state.len()], [0.0f32]);
    let mut total = 0.0;
    for a in sequence.chunks_exact(model.action_dim()) {
        model.predict(&mut ws, &s, a, &mut next);
        reward(&s, a, &next, &mut r);
        total += r[0];
        std::mem::swap(&mut s, &mut next);
    }
    total
}

#[test]
fn bf16_planning_picks_what_f32_rates_nearly_best() {
    if !amx::available() {
        eprintln!("skipped: no AMX-BF16 on this machine");
        return;
    }
    let demo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../runlib/assets/demo/cheetah_gbac.safetensors");
    let (learner, _) = Learner::load(&demo, None).unwrap();
    let exact = learner.planning(&learner.params, Precision::F32);
    let fast = learner.planning(&learner.params, Precision::Bf16);
    let mut env = Env::new(EnvKind::Cheetah).unwrap();
    let reward = planner_reward(&env);
    let (candidates, horizon, act) = (1000, 15, env.act_dim());
    let rng = &mut StdRng::seed_from_u64(1);
    env.reset(0).unwrap();
    for step in 0..60 {
        let action: Vec<f64> = (0..act).map(|_| rng.random_range(-1.0..1.0)).collect();
        let obs = env.step(&action).unwrap().obs;
        if step % 15 != 14 {
            continue;
        }
        let state: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
        let seed = step as u64;
        let best = RandomShooting::new(candidates, horizon, act, seed)
            .plan(&exact, &reward, &state)
            .sequence
            .to_vec();
        let mut planner = RandomShooting::new(candidates, horizon, act, seed);
        let plan = planner.plan(&fast, &reward, &state);
        let (chosen, bf16_says) = (plan.sequence.to_vec(), plan.predicted_return);
        // What a random sequence scores, for the scale of the regret.
        let random: f32 = (0..100)
            .map(|_| {
                let seq: Vec<f32> = (0..horizon * act).map(|_| rng.random_range(-1.0..1.0)).collect();
                predicted_return(&exact, &reward, &state, &seq)
            })
            .sum::<f32>()
            / 100.0;
        let (top, got) = (
            predicted_return(&exact, &reward, &state, &best),
            predicted_return(&exact, &reward, &state, &chosen),
        );
        let regret = (top - got) / (top - random);
        eprintln!("step {step}: f32 best {top:.4}, bf16 choice {got:.4} (bf16 says {bf16_says:.4}), random {random:.4}, regret {regret:.4}");
        assert!(
            top > random,
            "step {step}: the f32 best {top} is no better than random {random}"
        );
        assert!(
            regret < 0.05,
            "step {step}: f32 rates bf16's choice {got}, its own best {top}, random {random}"
        );
        // bf16's own estimate of its choice is close to f32's (rounding compounds over the
        // horizon: 8% of the spread at a random-action state of the standard demo model).
        assert!(
            (bf16_says - got).abs() < 0.10 * (top - random),
            "step {step}: bf16 predicts {bf16_says}, f32 {got}"
        );
    }
}
