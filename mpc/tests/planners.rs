//! Planners on toy problems with known optima.

mod common;

use common::{goal_reward, Linear};
use mpc::{
    BatchDynamics, Cem, CemConfig, CommandFilter, Limits, Mppi, MppiConfig, Planner, QpConfig, RandomShooting, Refined,
};

type Rs = RandomShooting<()>;

const GOAL: [f32; 2] = [0.3, -0.2];
/// x' = x + 0.5u from 0: u* = 2·goal.
const OPTIMUM: [f32; 2] = [0.6, -0.4];

fn distance(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f32>().sqrt()
}

fn first_action<P: Planner<Linear, R>, R: mpc::BatchReward>(p: &mut P, model: &Linear, reward: &R) -> Vec<f32> {
    p.plan(model, reward, &[0.0, 0.0]).action.to_vec()
}

#[test]
fn every_planner_finds_the_optimum_of_a_linear_system() {
    let model = Linear::new(2, 0.5);
    let reward = goal_reward(GOAL.to_vec());
    let rs = first_action(&mut Rs::new(5000, 1, 2, 0), &model, &reward);
    assert!(distance(&rs, &OPTIMUM) < 0.05, "random shooting {rs:?}");
    // Longer horizons: reaching the goal at once and staying is optimal.
    let cem = first_action(&mut Cem::<()>::new(CemConfig::cem(500, 3, 10), 2, 0), &model, &reward);
    assert!(distance(&cem, &OPTIMUM) < 0.05, "CEM {cem:?}");
    let icem = first_action(&mut Cem::<()>::new(CemConfig::icem(500, 3, 10), 2, 0), &model, &reward);
    assert!(distance(&icem, &OPTIMUM) < 0.05, "iCEM {icem:?}");
    let mut cfg = MppiConfig::new(2000, 3);
    cfg.temperature = 0.002;
    cfg.iterations = 10;
    cfg.sigma = 0.3;
    let mppi = first_action(&mut Mppi::<()>::new(cfg, 2, 0), &model, &reward);
    assert!(distance(&mppi, &OPTIMUM) < 0.05, "MPPI {mppi:?}");
    // The problem is quadratic, so one Newton step (no proximal term) lands on the optimum.
    let exact = QpConfig {
        trust_region: 1.0,
        regularization: 1e-9,
        ..QpConfig::default()
    };
    let mut qp = Refined::new(Rs::new(200, 3, 2, 0), exact);
    let refined = first_action(&mut qp, &model, &reward);
    assert!(
        qp.accepted && distance(&refined, &OPTIMUM) < 0.01,
        "QP-refined random shooting {refined:?}"
    );
}

#[test]
fn cem_converges_on_a_quadratic() {
    // r = −‖u − c‖² at every step, whatever the state: the optimal sequence is c, c, …, c.
    let (h, a) = (4, 3);
    let c = vec![0.5, -0.3, 0.1];
    let target = c.clone();
    let reward = move |_s: &[f32], act: &[f32], _n: &[f32], out: &mut [f32]| {
        for (o, u) in out.iter_mut().zip(act.chunks(a)) {
            *o = -u.iter().zip(&target).map(|(x, t)| (x - t).powi(2)).sum::<f32>();
        }
    };
    let mut cem = Cem::<()>::new(CemConfig::cem(300, h, 10), a, 1);
    let plan = cem.plan(&Linear::new(a, 0.0), &reward, &[0.0; 3]);
    for k in 0..h {
        let step = &plan.sequence[k * a..(k + 1) * a];
        assert!(distance(step, &c) < 0.05, "step {k}: {step:?} vs {c:?}");
    }
    assert!(
        plan.predicted_return > -0.005 * h as f32,
        "return {}",
        plan.predicted_return
    );
    // Random shooting with the same budget is far worse: CEM's iterations matter.
    let rs = RandomShooting::<()>::new(3000, h, a, 1)
        .plan(&Linear::new(a, 0.0), &reward, &[0.0; 3])
        .predicted_return;
    assert!(
        plan.predicted_return > rs,
        "CEM {} vs random shooting {rs}",
        plan.predicted_return
    );
}

#[test]
fn qp_refinement_never_returns_a_worse_plan() {
    // A nonlinear model: x' = x + sin(2u); the reward wants x at the goal.
    struct Sine;
    impl BatchDynamics for Sine {
        type Workspace = ();
        fn state_dim(&self) -> usize {
            2
        }
        fn action_dim(&self) -> usize {
            2
        }
        fn workspace(&self, _: usize) {}
        fn predict(&self, _: &mut (), s: &[f32], a: &[f32], n: &mut [f32]) {
            for i in 0..n.len() {
                n[i] = s[i] + 0.4 * (2.0 * a[i]).sin();
            }
        }
    }
    let reward = goal_reward(vec![0.9, -0.7]);
    let mut accepted = 0;
    for seed in 0..20 {
        let state = [seed as f32 * 0.05 - 0.5, 0.2];
        let mut plain = Rs::new(64, 5, 2, seed);
        let base = plain.plan(&Sine, &reward, &state).predicted_return;
        let mut refined = Refined::new(Rs::new(64, 5, 2, seed), QpConfig::default());
        let plan = refined.plan(&Sine, &reward, &state);
        assert!(
            plan.predicted_return >= base,
            "seed {seed}: {} < {base}",
            plan.predicted_return
        );
        assert!(plan.sequence.iter().all(|u| (-1.0..=1.0).contains(u)));
        accepted += usize::from(refined.accepted);
    }
    assert!(accepted > 10, "the QP improved only {accepted} of 20 plans");
}

#[test]
fn nan_predictions_are_dropped_and_counted() {
    let mut model = Linear::new(2, 0.5);
    model.nan_above = 0.5; // the optimum 0.6 is poisoned
    let reward = goal_reward(GOAL.to_vec());
    let mut rs = Rs::new(2000, 1, 2, 0);
    let plan = rs.plan(&model, &reward, &[0.0, 0.0]);
    assert!(plan.dropped > 300, "dropped {}", plan.dropped);
    assert!(plan.action[0] <= 0.5 && plan.predicted_return.is_finite());
}

#[test]
fn plans_are_seeded() {
    let model = Linear::new(2, 0.5);
    let reward = goal_reward(GOAL.to_vec());
    let plan = |seed| first_action(&mut Rs::new(100, 4, 2, seed), &model, &reward);
    assert_eq!(plan(3), plan(3));
    assert_ne!(plan(3), plan(4));
}

#[test]
fn the_command_filter_never_exceeds_its_limits() {
    let dt = 0.01;
    let limits = Limits::uniform(3, 2.0, 20.0, 500.0);
    let mut f = CommandFilter::new(3, dt, limits.clone()).unwrap();
    let mut rng = 12345u64;
    let mut next = || {
        rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((rng >> 33) as f32 / (1u64 << 31) as f32) * 2.0 - 1.0
    };
    let mut last_acc = vec![0.0; 3];
    let mut moved = 0.0f64;
    for step in 0..2000 {
        let target: Vec<f32> = (0..3).map(|_| next()).collect();
        let before = f.state().unwrap().0;
        f.filter(&target).unwrap();
        let (p, v, acc) = f.state().unwrap();
        for i in 0..3 {
            let tol = 1e-6;
            assert!(p[i].abs() <= 1.0 + tol, "step {step}: position {}", p[i]);
            assert!(
                v[i].abs() <= limits.velocity[i] * (1.0 + tol),
                "step {step}: velocity {}",
                v[i]
            );
            assert!(
                acc[i].abs() <= limits.acceleration[i] * (1.0 + tol),
                "step {step}: acceleration {}",
                acc[i]
            );
            let jerk = (acc[i] - last_acc[i]) / dt;
            assert!(jerk.abs() <= limits.jerk[i] * (1.0 + 1e-3), "step {step}: jerk {jerk}");
            assert!((p[i] - before[i]).abs() <= limits.velocity[i] * dt * (1.0 + tol));
            moved += (p[i] - before[i]).abs();
        }
        last_acc = acc;
    }
    assert!(moved > 1.0, "the filter follows its targets (moved {moved})");
    let mut off = CommandFilter::pass_through(2);
    assert_eq!(off.filter(&[0.25, -0.5]).unwrap(), &[0.25, -0.5]);
    assert!(CommandFilter::new(3, dt, Limits::uniform(2, 1.0, 1.0, 1.0)).is_err());
    let e = CommandFilter::new(1, dt, Limits::uniform(1, 1.0, f64::NAN, 1.0))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("acceleration[0]"), "{e}");
}
