use crate::batch::{
    cholesky_solve, discounted_returns, mean_return, sample, samples, Episode, LinearBaseline, Samples,
};
use crate::nav::{Nav, HORIZON};
use crate::policy::GaussianMlp;
use crate::trpo::{conjugate_gradient, flatten, trpo_step, unflatten, Fisher, TrpoConfig};
use crate::{Env, RlError};
use dynamics::{grad, Tensor, Var};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn obs(rng: &mut StdRng, rows: usize) -> Var<f64> {
    Var::constant(Tensor::from_vec(
        (0..rows * 2).map(|_| rng.random_range(-1.0..1.0)).collect(),
        (rows, 2),
    ))
}

#[test]
fn the_fisher_vector_product_equals_finite_differences_of_the_kl_gradient() {
    let mut rng = StdRng::seed_from_u64(0);
    let policy = GaussianMlp::new(2, &[8, 8], 2);
    let params = policy.init(&mut rng, -0.5);
    // Away from the small initial last layer, so that every parameter matters.
    let theta: Vec<f64> = flatten(&params)
        .iter()
        .map(|x| x + rng.random_range(-0.3..0.3))
        .collect();
    let params = unflatten(&params, &theta);
    let o = obs(&mut rng, 30);
    let (m, l) = policy.forward(&params, &o);
    let (old_m, old_l) = (m.detach(), l.detach());
    let v: Vec<f64> = theta.iter().map(|_| rng.random_range(-1.0..1.0)).collect();
    let exact = Fisher::new(&policy, &params, &o).product(&v);
    let kl_grad = |t: &[f64]| {
        let p = unflatten(&params, t);
        flatten(&grad(&policy.kl(&p, &o, &old_m, &old_l), &p, false))
    };
    let eps = 1e-5;
    let plus: Vec<f64> = theta.iter().zip(&v).map(|(t, v)| t + eps * v).collect();
    let minus: Vec<f64> = theta.iter().zip(&v).map(|(t, v)| t - eps * v).collect();
    let (gp, gm) = (kl_grad(&plus), kl_grad(&minus));
    let fd: Vec<f64> = gp.iter().zip(&gm).map(|(a, b)| (a - b) / (2.0 * eps)).collect();
    let norm = |x: &[f64]| x.iter().map(|a| a * a).sum::<f64>().sqrt();
    let diff: Vec<f64> = exact.iter().zip(&fd).map(|(a, b)| a - b).collect();
    assert!(norm(&exact) > 1e-3, "a product that is not trivially zero");
    assert!(
        norm(&diff) / norm(&exact) < 1e-6,
        "relative error {}",
        norm(&diff) / norm(&exact)
    );
    // And it is the Fisher's: vᵀFv ≥ 0, zero KL gradient at the point itself.
    assert!(exact.iter().zip(&v).map(|(a, b)| a * b).sum::<f64>() > 0.0);
    assert!(norm(&kl_grad(&theta)) < 1e-12);
}

#[test]
fn conjugate_gradient_and_cholesky_solve_a_positive_definite_system() {
    let mut rng = StdRng::seed_from_u64(1);
    let n = 6;
    let b: Vec<f64> = (0..n * n).map(|_| rng.random_range(-1.0..1.0)).collect();
    // A = BᵀB + I.
    let a: Vec<f64> = (0..n * n)
        .map(|ij| {
            (0..n).map(|k| b[k * n + ij / n] * b[k * n + ij % n]).sum::<f64>() + f64::from(u8::from(ij / n == ij % n))
        })
        .collect();
    let rhs: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let times = |x: &[f64]| -> Vec<f64> { (0..n).map(|i| (0..n).map(|j| a[i * n + j] * x[j]).sum()).collect() };
    for x in [conjugate_gradient(times, &rhs, n), cholesky_solve(&a, &rhs, n).unwrap()] {
        let r: f64 = times(&x).iter().zip(&rhs).map(|(ax, b)| (ax - b).powi(2)).sum();
        assert!(r.sqrt() < 1e-8, "residual {r}");
    }
    assert_eq!(
        cholesky_solve(&[1.0, 2.0, 2.0, 1.0], &[1.0, 1.0], 2),
        None,
        "indefinite"
    );
}

#[test]
fn returns_advantages_and_the_baseline_on_small_fixtures() {
    assert_eq!(
        discounted_returns(&[1.0, 2.0, 4.0], 0.5),
        vec![1.0 + 1.0 + 1.0, 2.0 + 2.0, 4.0]
    );
    // The baseline explains most of a return that falls with time.
    let episodes: Vec<Episode> = (0..4)
        .map(|i| Episode {
            obs: (0..HORIZON).map(|t| vec![t as f64 / 100.0, i as f64]).collect(),
            actions: vec![vec![0.0, 0.0]; HORIZON],
            rewards: vec![1.0; HORIZON],
        })
        .collect();
    let b = LinearBaseline::fit(&episodes, 1.0);
    let worst = (0..HORIZON)
        .map(|t| (b.predict(&episodes[0].obs[t], t) - (HORIZON - t) as f64).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1.0, "the baseline misses the return by {worst}");
    // Advantages come out normalized.
    let s = samples(&episodes, 0.99, 0.97).unwrap();
    let a = s.advantages.value().data();
    let mean = a.iter().sum::<f64>() / a.len() as f64;
    assert!(mean.abs() < 1e-9 && a.len() == 4 * HORIZON);
}

#[test]
fn bad_batches_are_refused_naming_what_and_where() {
    let mut rng = StdRng::seed_from_u64(2);
    let policy = GaussianMlp::new(2, &[8], 2);
    let params = policy.init(&mut rng, 0.0);
    let e = sample(&mut Nav::new([0.1, 0.1]), &policy, &params, 50, &mut rng).unwrap_err();
    assert!(
        matches!(
            e,
            RlError::ShortBatch {
                steps: 50,
                horizon: HORIZON
            }
        ),
        "{e:?}"
    );
    assert_eq!(e.to_string(), "batch: 50 steps is fewer than one episode (100 steps)");
    let mut episodes = sample(&mut Nav::new([0.1, 0.1]), &policy, &params, 200, &mut rng).unwrap();
    episodes[1].rewards[7] = f64::NAN;
    let e = samples(&episodes, 0.99, 0.97).err().unwrap().to_string();
    assert_eq!(e, "reward: not finite at step 7 of episode 1");
}

/// 15 updates of a 32 × 32 policy on one navigation goal, each on 2,000 fresh samples with
/// GAE(0.99, `lambda`); the mean return of each batch.
fn learn_a_goal(
    lambda: f64,
    mut update: impl FnMut(&GaussianMlp, &[Var<f64>], &Samples, &mut StdRng) -> Vec<Var<f64>>,
) -> Vec<f64> {
    let mut rng = StdRng::seed_from_u64(3);
    let mut env = Nav::new([0.3, -0.2]);
    let policy = GaussianMlp::new(env.obs_dim(), &[32, 32], env.act_dim());
    let mut params = policy.init(&mut rng, -1.0);
    let mut curve = vec![];
    for _ in 0..15 {
        let episodes = sample(&mut env, &policy, &params, 2000, &mut rng).unwrap();
        curve.push(mean_return(&episodes));
        let s = samples(&episodes, 0.99, lambda).unwrap();
        params = update(&policy, &params, &s, &mut rng);
    }
    curve
}

#[test]
fn trpo_learns_to_reach_a_goal_within_its_kl_steps() {
    let cfg = TrpoConfig {
        max_kl: 0.05,
        ..TrpoConfig::default()
    };
    let curve = learn_a_goal(0.97, |policy, params, s, _| {
        let (next, report) = trpo_step(policy, params, s, &cfg).unwrap();
        assert!(report.kl <= cfg.max_kl && report.surrogate_gain >= 0.0, "{report:?}");
        next
    });
    let (first, last) = (curve[0], *curve.last().unwrap());
    // Standing still costs 100 · 0.13 = 13; reaching the goal in 4 steps and staying, about 1.
    assert!(last > first + 3.0 && last > -6.0, "returns {curve:?}");
}

#[test]
fn ppo_learns_to_reach_a_goal_and_its_clip_binds() {
    use crate::ppo::{clipped_surrogate, ppo_update, PpoConfig};
    let cfg = PpoConfig {
        lr: 3e-3,
        ..PpoConfig::default()
    };
    let mut adam = dynamics::optim::Adam::new(cfg.lr);
    let curve = learn_a_goal(0.95, |policy, params, s, rng| {
        let old = policy.log_prob(params, &s.obs, &s.actions).detach();
        // At the sampling policy the ratio is 1: nothing is clipped and the surrogate is mean(A) = 0.
        let (at_start, binds) = clipped_surrogate(policy, params, s, &old, cfg.clip);
        assert!(at_start.item().abs() < 1e-9 && binds == 0.0);
        let (next, report) = ppo_update(policy, params, s, &cfg, &mut adam, rng).unwrap();
        // Ten epochs move the policy, and the clip is what holds some ratios back.
        assert!(report.kl > 0.0 && report.clipped > 0.0, "{report:?}");
        next
    });
    let (first, last) = (curve[0], *curve.last().unwrap());
    assert!(last > first + 3.0 && last > -6.0, "returns {curve:?}");
}

#[test]
fn a_saved_policy_loads_back_and_one_for_another_env_is_refused() {
    let mut rng = StdRng::seed_from_u64(4);
    let policy = GaussianMlp::new(2, &[16], 2);
    let params = policy.init(&mut rng, -0.7);
    let dir = std::env::temp_dir().join(format!("rl-policy-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("policy.safetensors");
    policy.save(&params, "nav", 7, &path).unwrap();
    let saved = GaussianMlp::load(&path, "nav").unwrap();
    assert_eq!(saved.policy, policy);
    assert_eq!(flatten(&saved.params), flatten(&params));
    assert_eq!(saved.iterations, 7);
    let e = GaussianMlp::load(&path, "cheetah").err().unwrap().to_string();
    assert!(
        e.contains("policy.safetensors") && e.contains("for env 'nav', not 'cheetah'"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_mujoco_env_steps_as_envs_does_with_a_new_seed_each_episode() {
    use crate::mujoco::Mujoco;
    use envs::{EnvKind, Schedule};
    let schedule = Schedule::Sampled(envs::suite::training(EnvKind::Cheetah));
    let mut env = Mujoco::new(EnvKind::Cheetah, schedule.clone(), 50, 7).unwrap();
    let mut direct = envs::Env::new(EnvKind::Cheetah).unwrap();
    direct.set_schedule(schedule);
    let actions: Vec<Vec<f64>> = (0..50).map(|t| vec![(t as f64 * 0.1).sin(); 6]).collect();
    for seed in [7, 8] {
        assert_eq!(env.reset().unwrap(), direct.reset(seed).unwrap(), "episode seed {seed}");
        for a in &actions {
            let (obs, r) = env.step(a).unwrap();
            let s = direct.step(a).unwrap();
            assert_eq!((obs, r), (s.obs, s.reward));
        }
    }
    let e = env.step(&[0.0; 2]).unwrap_err().to_string();
    assert!(e.ends_with("action has 2 entries, expected 6"), "{e}");
}

mod maml {
    use crate::maml::{adapt, meta_kl, meta_surrogate, MamlConfig, MetaFisher, Order, TaskBatch};
    use crate::nav::Nav;
    use crate::policy::GaussianMlp;
    use crate::trpo::{flatten, unflatten, Fisher};
    use dynamics::{grad, Var};
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    fn norm(x: &[f64]) -> f64 {
        x.iter().map(|a| a * a).sum::<f64>().sqrt()
    }

    fn dot(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(x, y)| x * y).sum()
    }

    /// A small tanh policy (smooth, for finite differences) and two tasks' batches.
    fn setup(seed: u64) -> (GaussianMlp, Vec<Var<f64>>, Vec<TaskBatch>, MamlConfig) {
        let mut rng = StdRng::seed_from_u64(seed);
        let policy = GaussianMlp::new(2, &[8], 2);
        let params = policy.init(&mut rng, -0.5);
        let theta: Vec<f64> = flatten(&params)
            .iter()
            .map(|x| x + rng.random_range(-0.3..0.3))
            .collect();
        let params = unflatten(&params, &theta);
        // A large inner step, so that the inner step's curvature matters.
        let cfg = MamlConfig {
            episodes: 3,
            inner_lr: 0.5,
            ..MamlConfig::default()
        };
        let batches = [[0.3, -0.2], [-0.4, 0.1]]
            .map(|g| TaskBatch::sample(&Nav::new(g), &policy, &params, &cfg, &mut rng).unwrap())
            .into();
        (policy, params, batches, cfg)
    }

    #[test]
    fn the_meta_gradient_goes_through_the_inner_step_exactly() {
        let (policy, params, batches, cfg) = setup(5);
        let theta = flatten(&params);
        let v: Vec<f64> = {
            let mut rng = StdRng::seed_from_u64(6);
            theta.iter().map(|_| rng.random_range(-1.0..1.0)).collect()
        };
        let at = |cfg: &MamlConfig, t: &[f64]| meta_surrogate(&policy, &unflatten(&params, t), &batches, cfg).item();
        let eps = 1e-5;
        let plus: Vec<f64> = theta.iter().zip(&v).map(|(t, v)| t + eps * v).collect();
        let minus: Vec<f64> = theta.iter().zip(&v).map(|(t, v)| t - eps * v).collect();
        let fd = (at(&cfg, &plus) - at(&cfg, &minus)) / (2.0 * eps);
        let directional = |order| {
            let cfg = MamlConfig { order, ..cfg };
            dot(
                &flatten(&grad(&meta_surrogate(&policy, &params, &batches, &cfg), &params, false)),
                &v,
            )
        };
        let (exact, first) = (directional(Order::Second), directional(Order::First));
        assert!(
            (exact - fd).abs() < 1e-6 * fd.abs().max(1.0),
            "exact {exact} vs finite differences {fd}"
        );
        // The first-order approximation misses the inner step's curvature: a meta-step that
        // dropped the second order would fail the line above.
        assert!((first - fd).abs() > 1e-3 * fd.abs(), "first order {first} vs {fd}");
    }

    #[test]
    fn the_meta_steps_fisher_product_is_the_kls_exact_hessian() {
        let (policy, params, batches, cfg) = setup(7);
        let theta = flatten(&params);
        let mut rng = StdRng::seed_from_u64(8);
        let v: Vec<f64> = theta.iter().map(|_| rng.random_range(-1.0..1.0)).collect();
        let exact = MetaFisher::new(&policy, &params, &batches, &cfg).product(&v);
        // The same product by differentiating the KL three times.
        let third = Fisher::of(&meta_kl(&policy, &params, &batches, &cfg), &params).product(&v);
        let kl_grad = |t: &[f64]| {
            let p = unflatten(&params, t);
            flatten(&grad(&meta_kl(&policy, &p, &batches, &cfg), &p, false))
        };
        let eps = 1e-5;
        let plus: Vec<f64> = theta.iter().zip(&v).map(|(t, v)| t + eps * v).collect();
        let minus: Vec<f64> = theta.iter().zip(&v).map(|(t, v)| t - eps * v).collect();
        let fd: Vec<f64> = kl_grad(&plus)
            .iter()
            .zip(kl_grad(&minus))
            .map(|(a, b)| (a - b) / (2.0 * eps))
            .collect();
        let diff: Vec<f64> = exact.iter().zip(&fd).map(|(a, b)| a - b).collect();
        assert!(norm(&exact) > 1e-3 && dot(&exact, &v) > 0.0);
        assert!(
            norm(&diff) / norm(&exact) < 1e-6,
            "relative error {}",
            norm(&diff) / norm(&exact)
        );
        let diff: Vec<f64> = exact.iter().zip(&third).map(|(a, b)| a - b).collect();
        assert!(
            norm(&diff) / norm(&exact) < 1e-9,
            "against the third derivative: {}",
            norm(&diff) / norm(&exact)
        );
        // The KL is zero, with a zero gradient, where the batches were sampled.
        assert!(meta_kl(&policy, &params, &batches, &cfg).item().abs() < 1e-12);
        assert!(norm(&kl_grad(&theta)) < 1e-10);
    }

    #[test]
    fn an_inner_step_ascends_its_tasks_objective() {
        let (policy, params, batches, _) = setup(9);
        let objective = |p: &[Var<f64>]| crate::maml::vpg_objective(&policy, p, &batches[0].pre).item();
        let adapted = adapt(&policy, &params, &batches[0].pre, 0.01, Order::Second);
        assert!(objective(&adapted) > objective(&params));
    }
}

#[test]
fn locomotion_rewards_the_goal_and_forks_start_apart() {
    use crate::locomotion::{Goal, Locomotion};
    use envs::EnvKind;
    let actions: Vec<Vec<f64>> = (0..30).map(|t| vec![(t as f64 * 0.3).sin(); 6]).collect();
    let run = |goal| {
        let mut env = Locomotion::new(EnvKind::Cheetah, goal, 30, 11).unwrap();
        env.reset().unwrap();
        actions.iter().map(|a| env.step(a).unwrap().1).collect::<Vec<f64>>()
    };
    let (forward, backward) = (run(Goal::Direction(1.0)), run(Goal::Direction(-1.0)));
    let still = run(Goal::Velocity(0.0));
    for ((f, b), s) in forward.iter().zip(&backward).zip(&still) {
        // The same motion: the two directions' rewards differ only in the velocity's sign, and
        // holding still is rewarded −|v| less the same control cost.
        let ctrl = -(f + b) / 2.0;
        assert!(ctrl >= 0.0);
        assert!((s - (-(f + ctrl).abs() - ctrl)).abs() < 1e-12, "{f} {b} {s}");
    }
    assert!(forward.iter().any(|f| (f - backward[0]).abs() > 1e-6));
    let task = Locomotion::new(EnvKind::Cheetah, Goal::Velocity(1.5), 30, 3)
        .unwrap()
        .oracle();
    let (mut a, mut b) = (task.fork(0), task.fork(1));
    let (oa, ob) = (a.reset().unwrap(), b.reset().unwrap());
    assert_eq!(oa.len(), task.obs_dim());
    assert_eq!(*oa.last().unwrap(), 1.5, "the oracle observes the goal");
    assert_ne!(oa, ob, "side-by-side episodes start from different reset noise");
}
