use super::*;
use crate::data::Path;
use mpc::BatchDynamics;
use rand::SeedableRng;

/// A small model of 3 observations and 2 actions.
fn small(hidden: usize, recurrent: bool) -> Architecture {
    Architecture {
        env: EnvKind::Cheetah,
        obs: 3,
        act: 2,
        hidden: vec![hidden],
        recurrent,
        blind: vec![],
        context: 0,
    }
}

#[test]
fn rbac_chunked_gradient_equals_the_whole_batch_gradient() {
    let arch = small(8, true);
    let rule = RuleConfig {
        kind: RuleKind::Rbac,
        steps: 1,
        alpha: 0.01,
        order: Order::Second,
        learn_step_sizes: false,
        prior_weight: 0.0,
        context: 0,
        loss_steps: 0,
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let learner = Learner::new(arch, rule, 1e-3, &mut rng);
    let batch = |n: usize, rng: &mut rand::rngs::StdRng| Batch {
        s: (0..n * 3).map(|_| rng.random_range(-1.0..1.0)).collect(),
        a: (0..n * 2).map(|_| rng.random_range(-1.0..1.0)).collect(),
        next: (0..n * 3).map(|_| rng.random_range(-1.0..1.0)).collect(),
    };
    // 7 windows: chunks of unequal size on two threads.
    let windows: Vec<(Batch, Batch)> = (0..7).map(|_| (batch(4, &mut rng), batch(3, &mut rng))).collect();
    let (chunked, loss) = learner.sequence_gradient(&windows);
    let whole = learner.sequence_loss(&windows);
    let reference = dynamics::grad(&whole, &learner.params.vars, false);
    assert!((loss - whole.item()).abs() < 1e-5 * whole.item().abs().max(1.0));
    for (c, r) in chunked.iter().zip(&reference) {
        for (x, y) in c.data().iter().zip(r.value().data()) {
            assert!((x - y).abs() < 1e-5 * y.abs().max(1e-3), "{x} vs {y}");
        }
    }
}

/// Paths of `n` transitions whose dynamics differ by a per-path sign on the second action.
fn tasks_dataset(paths: usize, n: usize, rng: &mut rand::rngs::StdRng) -> Dataset {
    let mut data = Dataset::new(3, 2);
    for p in 0..paths {
        let sign = if p % 2 == 0 { 1.0 } else { -1.0 };
        let mut s = vec![0.0f64; 3];
        let mut path = Path::default();
        path.obs.extend(&s);
        for _ in 0..n {
            let a: Vec<f64> = (0..2).map(|_| rng.random_range(-1.0..1.0)).collect();
            s = vec![
                0.9 * s[0] + 0.3 * a[0],
                0.9 * s[1] + 0.3 * sign * a[1],
                0.9 * s[2] + 0.1 * (s[0] * a[1]).tanh(),
            ];
            path.act.extend(&a);
            path.obs.extend(&s);
        }
        data.push(path);
    }
    data
}

/// GBAC's rule with one second-order step of `alpha`.
fn gbac(alpha: f32, prior_weight: f32, context: usize) -> RuleConfig {
    RuleConfig {
        kind: RuleKind::Gbac,
        steps: 1,
        alpha,
        order: Order::Second,
        learn_step_sizes: false,
        prior_weight,
        context,
        loss_steps: 0,
    }
}

/// `quick` with `epochs` of meta-batches of 8 windows of 4 + 4, and training and held-out
/// paths of the two tasks.
fn two_tasks(epochs: usize) -> (Config, rand::rngs::StdRng, Dataset, Dataset) {
    let mut cfg = Config::preset("quick").unwrap();
    (cfg.train.epochs, cfg.train.meta_batch, cfg.train.m, cfg.train.k) = (epochs, 8, 4, 4);
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    let data = tasks_dataset(16, 60, &mut rng);
    let held_out = tasks_dataset(8, 60, &mut rng);
    (cfg, rng, data, held_out)
}

#[test]
fn the_prior_weight_makes_gbacs_unadapted_model_more_accurate() {
    let (cfg, _, data, held_out) = two_tasks(15);
    let prior_loss = |weight: f32| {
        let arch = small(16, false);
        let rule = gbac(0.3, weight, 0);
        let mut rng = rand::rngs::StdRng::seed_from_u64(9);
        let mut learner = Learner::new(arch, rule, 3e-3, &mut rng);
        learner.fit(&data, None, &cfg, &mut rng);
        let rows = held_out.sample(400, None, &mut rand::rngs::StdRng::seed_from_u64(1));
        learner.loss(&learner.params.vars, &learner.xy(&rows)).item()
    };
    // A large inner step, so that the post-update loss alone leaves θ itself inaccurate.
    let (without, with, strong) = (prior_loss(0.0), prior_loss(1.0), prior_loss(10.0));
    assert!(
        with < 0.9 * without,
        "θ's one-step loss: {with} with the prior term, {without} without"
    );
    assert!(
        strong < with,
        "a larger weight, a more accurate θ: {strong} at 10, {with} at 1"
    );
}

#[test]
fn gbac_with_a_context_adapts_only_the_context_and_that_lowers_the_error() {
    let (cfg, mut rng, data, held_out) = two_tasks(80);
    let rule = gbac(1.0, 0.0, 2);
    let arch = Architecture {
        context: 2,
        ..small(16, false)
    };
    let mut learner = Learner::new(arch, rule.clone(), 3e-3, &mut rng);
    learner.fit(&data, None, &cfg, &mut rng);
    let (mut pre, mut post) = (0.0, 0.0);
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    for _ in 0..50 {
        let (past, future) = held_out.window(4, 4, None, &mut rng).unwrap();
        let phi = learner.adapt(&rule, &past);
        let last = phi.len() - 1;
        for (i, (a, b)) in phi.vars.iter().zip(&learner.params.vars).enumerate() {
            let moved = a.value().data() != b.value().data();
            assert_eq!(moved, i == last, "parameter {} moved = {moved}", phi.names[i]);
        }
        let xy = learner.xy(&future);
        pre += learner.loss(&learner.params.vars, &xy).item();
        post += learner.loss(&phi.vars, &xy).item();
        // The planner's frozen model predicts what the graph does, context included.
        let Planning::Mlp(model) = learner.planning(&phi, Precision::F32) else {
            unreachable!("an MLP")
        };
        let f32s = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        let (states, actions) = (f32s(&future.s), f32s(&future.a));
        let mut next = vec![0.0; states.len()];
        model.predict(&mut model.workspace(future.rows(3)), &states, &actions, &mut next);
        let Net::Mlp(mlp) = &learner.net else { unreachable!() };
        let out = mlp.forward(&phi.vars, &xy.0);
        let d = &learner.norms.delta;
        for (i, &n) in next.iter().enumerate() {
            let c = i % 3;
            let graph = future.s[i] + d.mean[c] + d.std[c] * out.value().data()[i] as f64;
            assert!(
                (n as f64 - graph).abs() < 1e-4,
                "row {} entry {c}: planner {n}, graph {graph}",
                i / 3
            );
        }
    }
    assert!(
        post < 0.7 * pre,
        "held-out future loss: {post} after the context step, {pre} before"
    );
}

#[test]
fn the_multi_step_loss_is_the_planners_own_rollout_error() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let data = tasks_dataset(2, 30, &mut rng);
    // A blind input: its predicted state evolves but never feeds the next step.
    let arch = Architecture {
        blind: vec![2],
        ..small(16, false)
    };
    let mut learner = Learner::new(arch, gbac(0.1, 0.0, 0), 1e-3, &mut rng);
    learner.norms = data.norms();
    let future = data.slice(1, 7, 6);
    let xy = learner.xy(&future);
    let Planning::Mlp(model) = learner.planning(&learner.params, Precision::F32) else {
        unreachable!("an MLP")
    };
    let mut ws = model.workspace(1);
    let sd = &learner.norms.delta.std;
    for h in [1, 2, 4, 6] {
        learner.rule.loss_steps = h;
        let graph = learner.future_loss(&learner.params.vars, &xy).item() as f64;
        // Each start's h-step rollout through the planner's model with the recorded actions.
        let starts = 6 - h + 1;
        let mut reference = 0.0;
        for j in 0..starts {
            let mut s: Vec<f32> = future.s[j * 3..j * 3 + 3].iter().map(|&v| v as f32).collect();
            for i in 0..h {
                let a: Vec<f32> = future.a[(j + i) * 2..(j + i) * 2 + 2]
                    .iter()
                    .map(|&v| v as f32)
                    .collect();
                let mut next = vec![0.0; 3];
                model.predict(&mut ws, &s, &a, &mut next);
                for c in 0..3 {
                    let e = (next[c] as f64 - future.next[(j + i) * 3 + c]) / sd[c];
                    reference += e * e / (3 * starts * h) as f64;
                }
                s = next;
            }
        }
        assert!(
            (graph - reference).abs() < 1e-4 * reference.max(1e-3),
            "{h}-step loss: graph {graph}, planner rollouts {reference}"
        );
        if h == 1 {
            assert_eq!(graph as f32, learner.loss(&learner.params.vars, &xy).item());
        }
    }
}

#[test]
fn rbacs_multi_step_loss_is_the_planners_own_rollout_error() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(12);
    let data = tasks_dataset(2, 30, &mut rng);
    let arch = Architecture {
        blind: vec![2],
        ..small(8, true)
    };
    let rule = RuleConfig {
        kind: RuleKind::Rbac,
        ..gbac(0.0, 0.0, 0)
    };
    let mut learner = Learner::new(arch, rule, 1e-3, &mut rng);
    learner.norms = data.norms();
    // A window of path 1: 4 warm-up transitions, then 6 consecutive ones scored.
    let (past, future) = (data.slice(1, 3, 4), data.slice(1, 7, 6));
    let Planning::Lstm(prior) = learner.planning(&learner.params, Precision::F32) else {
        unreachable!("an LSTM")
    };
    let mut ws = prior.workspace(1);
    let model = prior.after(&mut ws, &past);
    let row = |v: &[f64], i: usize, n: usize| v[i * n..(i + 1) * n].iter().map(|&x| x as f32).collect::<Vec<f32>>();
    let sd = &learner.norms.delta.std;
    for h in [1, 2, 4, 6] {
        learner.rule.loss_steps = h;
        let graph = learner.sequence_loss(&[(past.clone(), future.clone())]).item() as f64;
        // The planner's model from the warmed-up state: each block of h starts at the
        // recorded state and runs on its own predictions; the hidden state runs through.
        model.begin(&mut ws);
        let mut s = vec![];
        let mut reference = 0.0;
        for i in 0..6 {
            if i % h == 0 {
                s = row(&future.s, i, 3);
            }
            let mut next = vec![0.0; 3];
            model.predict(&mut ws, &s, &row(&future.a, i, 2), &mut next);
            for c in 0..3 {
                let e = (next[c] as f64 - future.next[i * 3 + c]) / sd[c];
                reference += e * e / 18.0;
            }
            s = next;
        }
        assert!(
            (graph - reference).abs() < 1e-4 * reference.max(1e-3),
            "{h}-step loss: graph {graph}, planner rollouts {reference}"
        );
    }
}

#[test]
fn each_rule_adapts_as_it_is_defined_and_an_lstm_through_its_state() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let recent = Batch {
        s: (0..12).map(|i| (i as f64 * 0.3).sin()).collect(),
        a: (0..8).map(|i| (i as f64 * 0.7).cos()).collect(),
        next: (0..12).map(|i| (i as f64 * 0.3).sin() + 0.1).collect(),
    };
    let mlp = Learner::new(small(8, false), gbac(0.1, 0.0, 0), 1e-3, &mut rng);
    let prior = mlp.planning(&mlp.params, Precision::F32);
    let mut ws = prior.workspace(1);
    let predict = |m: &Planning| {
        let mut ws = m.workspace(1);
        let mut next = vec![0.0f32; 3];
        m.begin(&mut ws);
        m.predict(&mut ws, &[0.2, -0.1, 0.4], &[0.5, -0.5], &mut next);
        next
    };
    for (kind, steps) in [(RuleKind::Mb, false), (RuleKind::De, true), (RuleKind::Gbac, true)] {
        let rule = RuleConfig {
            kind,
            ..mlp.rule.clone()
        };
        assert_eq!(update_rule(kind).steps_parameters(), steps, "{kind}");
        let adapted = mlp
            .update_rule(kind)
            .adapted(&mlp, &rule, &recent, Precision::F32, &prior, &mut ws);
        assert_eq!(adapted.is_some(), steps, "{kind}");
        if let Some(m) = adapted {
            assert_ne!(
                predict(&m),
                predict(&prior),
                "{kind}: a gradient step changes the model"
            );
        }
        // Nothing adapts before the first transition.
        let none = mlp
            .update_rule(kind)
            .adapted(&mlp, &rule, &Batch::default(), Precision::F32, &prior, &mut ws);
        assert!(none.is_none(), "{kind}");
    }
    // An LSTM adapts through its state whatever rule it is asked for; RBAC steps no parameter.
    assert!(!update_rule(RuleKind::Rbac).steps_parameters());
    let lstm = Learner::new(small(8, true), gbac(0.1, 0.0, 0), 1e-3, &mut rng);
    let prior = lstm.planning(&lstm.params, Precision::F32);
    let mut ws = prior.workspace(1);
    let after = lstm
        .update_rule(RuleKind::Gbac)
        .adapted(&lstm, &lstm.rule, &recent, Precision::F32, &prior, &mut ws)
        .expect("the state run over the window");
    assert!(matches!(after, Planning::Lstm(_)));
    assert_ne!(predict(&after), predict(&prior), "the window moved the LSTM's state");
}
