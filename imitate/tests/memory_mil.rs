//! MIL's memory variants (imitate::recall): the matching variant's meta-gradient is exact through
//! its attention over the demonstration (the LRRE variant's keys are constants by design, so
//! finite differences, which move them, cannot check it); the LRRE memory holds the
//! demonstration's steps, merged only where its update rule merges them; both variants act on
//! what the demonstration did, which plain MIL's output layer cannot see.

use dynamics::{grad, Tensor, Var};
use imitate::policy::{Context, Demo, Method, Network, PolicyConfig, VisionConfig};
use imitate::recall::{MemoryConfig, Recall};
use rand::rngs::StdRng;
use rand::SeedableRng;

mod common;
use common::TINY_VISION;

const ROWS: usize = 6;

fn tiny(method: Method, memory: MemoryConfig) -> Network {
    tiny_with(method, memory, None)
}

fn tiny_with(method: Method, memory: MemoryConfig, vision: Option<VisionConfig>) -> Network {
    Network::new(
        method,
        &PolicyConfig {
            hidden: vec![5, 4],
            bias_transform: 3,
            two_head: true,
            inner_steps: 1,
            inner_lr: 0.3,
            inner_clip: 1e6,
            loss_multiplier: 1.5,
            memory: Some(memory),
            vision,
            ..PolicyConfig::default()
        },
    )
}

fn small_memory() -> MemoryConfig {
    MemoryConfig {
        key: 3,
        temperature: 4.0,
        slots: 16,
        choose_k: 4,
        tolerance: 0.0,
        loss_weight: 0.5,
    }
}

fn demo(net: &Network, rng: &mut StdRng) -> Demo<f64> {
    common::random_demo(net, ROWS, rng)
}

/// Parameters with nonzero biases and bias transformation.
fn params(net: &Network, rng: &mut StdRng) -> dynamics::Params<f64> {
    let p = net.init::<f64>(rng);
    let values = p
        .values()
        .iter()
        .map(|v| v.map(|x| x + 0.1 * (x * 37.0).sin() + 0.05))
        .collect();
    p.with_values(values)
}

#[test]
fn the_matching_variants_meta_gradient_is_exact_through_its_attention() {
    let net = tiny(Method::MilMatching, small_memory());
    let p = params(&net, &mut StdRng::seed_from_u64(5));
    assert_eq!(p.names.last().map(String::as_str), Some("memory.query.weight"));
    check_meta_gradient(&net);
    // From pixels too: the keys then come through the convolutions' feature points.
    check_meta_gradient(&tiny_with(Method::MilMatching, small_memory(), Some(TINY_VISION)));
}

fn check_meta_gradient(net: &Network) {
    let mut rng = StdRng::seed_from_u64(5);
    let p = params(net, &mut rng);
    let (support, query) = ([demo(net, &mut rng)], demo(net, &mut rng));
    let loss = |p: &[Var<f64>]| net.task_loss(p, &support, &query);
    let g = grad(&loss(&p.vars), &p.vars, false);
    let mut checked = 0;
    for (i, v) in p.vars.iter().enumerate() {
        for j in (0..v.value().len()).step_by(2) {
            let at = |d: f64| {
                let mut values = p.values();
                let mut x = values[i].to_vec();
                x[j] += d;
                values[i] = Tensor::from_vec(x, values[i].shape());
                loss(&p.with_values(values).vars).item()
            };
            let fd = (at(1e-6) - at(-1e-6)) / 2e-6;
            let exact = g[i].value().data()[j];
            assert!(
                (fd - exact).abs() <= 1e-5 * (1.0 + fd.abs()),
                "{}[{j}]: exact {exact}, finite differences {fd}",
                p.names[i]
            );
            checked += 1;
        }
    }
    assert!(checked > 30, "{checked} entries checked");
    let query_weight = g.last().expect("the key projection's gradient");
    assert!(
        query_weight.value().data().iter().any(|x| x.abs() > 1e-9),
        "the keys learn"
    );
}

#[test]
fn the_lrre_memory_holds_the_demonstrations_steps_and_merges_only_right_ones() {
    let mut rng = StdRng::seed_from_u64(6);
    let exact = tiny(Method::MilLrre, small_memory());
    let p = params(&exact, &mut rng);
    let demos = [demo(&exact, &mut rng), demo(&exact, &mut rng)];
    let written = |net: &Network| {
        let Context::Recall(Recall::Lrre { memory, .. }) = net.context(&p.vars, &demos) else {
            panic!("an LRRE memory")
        };
        (0..memory.settings.slots)
            .filter_map(|s| memory.value(s).cloned())
            .collect::<Vec<_>>()
    };
    // Tolerance 0: every step of both demonstrations (random, distinct actions) is written to a
    // slot of its own, the oldest give or take the age noise (which may pick a slot written a
    // few steps before over an empty one, as the reference's rule does).
    let values = written(&exact);
    assert!(
        values.len() > ROWS && values.len() <= 2 * ROWS,
        "{} slots",
        values.len()
    );
    let actions: Vec<f64> = demos.iter().flat_map(|d| d.actions.value().to_vec()).collect();
    for v in &values {
        let memory::lrre::Value::Vector(a) = v else {
            panic!("vector values")
        };
        assert!(actions.chunks(2).any(|r| r == &a[..]), "{a:?} is a demonstrated action");
    }
    // Any action answers any other (tolerance 2 on torques in [-1, 1]): a step merges into the
    // nearest key (unless an empty slot is nearer), so fewer slots fill.
    let lenient = tiny(
        Method::MilLrre,
        MemoryConfig {
            tolerance: 2.0,
            ..small_memory()
        },
    );
    assert!(written(&lenient).len() < values.len().min(ROWS));
}

#[test]
fn memory_variants_act_on_what_the_demonstration_did() {
    for method in [Method::MilMatching, Method::MilLrre] {
        let net = tiny(method, small_memory());
        let mut rng = StdRng::seed_from_u64(7);
        let p = params(&net, &mut rng);
        let d = demo(&net, &mut rng);
        // The same observations, the opposite actions: MIL's adapted parameters change too, so
        // compare with the adaptation held fixed and only the memory written from the other.
        let flipped = Demo {
            actions: Var::constant(d.actions.value().map(|a| -a)),
            ..d.clone()
        };
        let phi = net.adapt(&p.vars, std::slice::from_ref(&d), false);
        let act = |demo: &Demo<f64>| {
            let context = net.context(&phi, std::slice::from_ref(demo));
            net.act(&phi, &d.obs, &context).value().to_vec()
        };
        let (a, b) = (act(&d), act(&flipped));
        let moved = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        assert!(moved > 1e-3, "{method}: the memory changed nothing ({moved})");
        // The LRRE variant's loss has the memory's term: its meta-gradient reaches the keys.
        let loss = net.task_loss(&p.vars, std::slice::from_ref(&d), &d);
        let g = grad(&loss, &p.vars, false);
        assert!(
            g.last().unwrap().value().data().iter().any(|x| x.abs() > 1e-9),
            "{method}"
        );
    }
}

#[test]
fn bad_memory_settings_are_refused_by_name() {
    let quick = imitate::experiment::QUICK;
    let bad = format!("{quick}\n[policy.memory]\nkey = 8\ntemperature = 10.0\nslots = 4\nchoose_k = 9\ntolerance = 0.1\nloss_weight = 1.0\n");
    let e = imitate::experiment::ImitateConfig::from_toml(&bad, "m.toml")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("m.toml: policy.memory"), "{e}");
}
