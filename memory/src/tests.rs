use crate::lrre::{Memory, Settings, Value};
use crate::matching::{attend, loss};
use dynamics::{grad, Tensor, Var};
use rand::rngs::StdRng;
use rand::SeedableRng;

fn unit(v: &[f64]) -> Vec<f64> {
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    v.iter().map(|x| x / n).collect()
}

fn small(age_noise: f64) -> Memory {
    Memory::new(Settings {
        slots: 4,
        key_size: 3,
        choose_k: 2,
        margin: 0.1,
        age_noise,
        tolerance: 0.0,
    })
}

fn row(v: &[f64]) -> Tensor<f64> {
    Tensor::from_vec(v.to_vec(), (1, v.len()))
}

#[test]
fn a_right_nearest_key_is_averaged_with_the_query_and_its_age_reset() {
    let mut rng = StdRng::seed_from_u64(0);
    let mut m = small(0.0);
    let q1 = unit(&[1.0, 0.2, 0.0]);
    // An empty memory answers nothing right: q1 goes to the oldest slot (all 1 after the
    // increment, no noise: the first).
    m.update(&row(&q1), &[Value::Label(7)], &mut rng);
    assert_eq!(m.key(0), &q1[..]);
    assert_eq!((m.value(0), m.age(0), m.age(1)), (Some(&Value::Label(7)), 0.0, 1.0));
    let q2 = unit(&[1.0, 0.0, 0.3]);
    m.update(&row(&q2), &[Value::Label(7)], &mut rng);
    let want = unit(&q1.iter().zip(&q2).map(|(a, b)| a + b).collect::<Vec<_>>());
    for (k, w) in m.key(0).iter().zip(&want) {
        assert!((k - w).abs() < 1e-12, "{:?} vs {want:?}", m.key(0));
    }
    assert_eq!(
        (m.age(0), m.age(1)),
        (0.0, 2.0),
        "the used slot's age reset, the others grew"
    );
}

#[test]
fn a_wrong_nearest_key_sends_the_query_to_the_oldest_slot_give_or_take_the_age_noise() {
    let mut rng = StdRng::seed_from_u64(1);
    let mut m = small(8.0);
    let q = unit(&[1.0, 0.2, 0.0]);
    // Slot ages far apart: the oldest wins whatever the noise (±8).
    for (i, label) in [3, 4, 5].into_iter().enumerate() {
        let mut key = [1e-3; 3];
        key[i] = 1.0;
        for _ in 0..20 {
            m.update(&row(&unit(&key)), &[Value::Label(label)], &mut rng);
        }
    }
    let oldest = (0..4).max_by(|&a, &b| m.age(a).total_cmp(&m.age(b))).unwrap();
    let gap = (0..4)
        .filter(|&s| s != oldest)
        .map(|s| m.age(oldest) - m.age(s))
        .fold(f64::INFINITY, f64::min);
    assert!(gap > 16.0, "ages {:?}", (0..4).map(|s| m.age(s)).collect::<Vec<_>>());
    m.update(&row(&q), &[Value::Label(9)], &mut rng);
    assert_eq!(
        (m.key(oldest), m.value(oldest), m.age(oldest)),
        (&q[..], Some(&Value::Label(9)), 0.0)
    );
    // Equal ages: the noise decides, so different draws pick different slots.
    let chosen: std::collections::BTreeSet<usize> = (0..40)
        .map(|seed| {
            let mut m = small(8.0);
            m.update(&row(&q), &[Value::Label(1)], &mut StdRng::seed_from_u64(seed));
            (0..4).find(|&s| m.value(s).is_some()).unwrap()
        })
        .collect();
    assert!(chosen.len() > 1, "the age noise never moved the choice: {chosen:?}");
}

#[test]
fn a_reset_empties_every_slot() {
    let mut rng = StdRng::seed_from_u64(2);
    let mut m = small(0.0);
    m.update(&row(&unit(&[0.0, 1.0, 1.0])), &[Value::Label(1)], &mut rng);
    m.reset();
    for s in 0..4 {
        assert_eq!((m.key(s), m.value(s), m.age(s)), (&[0.0; 3][..], None, 0.0));
    }
}

#[test]
fn the_lookup_loss_pulls_the_query_toward_the_right_key_only() {
    let mut rng = StdRng::seed_from_u64(3);
    let mut m = small(0.0);
    let (e1, e2) = ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
    m.update(&row(&e1), &[Value::Label(1)], &mut rng);
    m.update(&row(&e2), &[Value::Label(2)], &mut rng);
    let q = Var::param(row(&unit(&[1.0, 0.9, 0.0])));
    let look = m.lookup(&q, &[Value::Label(1)]);
    assert_eq!(look.answers, vec![Some(Value::Label(1))]);
    assert_eq!(look.slots[0][0], 0, "the nearest slot first");
    let (sp, sn) = (q.value().data()[0], q.value().data()[1]);
    let want = (sn - sp + 0.1f64).max(0.0) - 0.1;
    assert!((look.loss.item() - want).abs() < 1e-12);
    // Inside the margin the gradient is e2 − e1 (the keys get none: they are constants).
    let g = grad(&look.loss, std::slice::from_ref(&q), false);
    assert_eq!(g[0].value().data(), &[-1.0, 1.0, 0.0]);
    // A vector value is right within its tolerance.
    assert!(Value::Vector(vec![0.1, 0.2]).matches(&Value::Vector(vec![0.15, 0.2]), 0.06));
    assert!(!Value::Vector(vec![0.1, 0.2]).matches(&Value::Vector(vec![0.2, 0.2]), 0.06));
    assert!(!Value::Label(1).matches(&Value::Vector(vec![1.0]), 1.0));
}

#[test]
fn matching_attention_weights_the_nearest_support_and_its_gradient_is_exact() {
    let support = Var::constant(Tensor::from_vec(vec![1.0, 0.0, 0.0, 1.0, -1.0, 0.1], (3, 2)));
    let labels = [0, 1, 2];
    let q = Tensor::from_vec(vec![0.9, 0.1, -0.2, 1.0], (2, 2));
    let p = attend(&Var::constant(q.clone()), &support, &labels, 3);
    for (i, r) in p.value().data().chunks(3).enumerate() {
        assert!((r.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let best = (0..3).max_by(|&a, &b| r[a].total_cmp(&r[b])).unwrap();
        assert_eq!(best, i, "query {i} is nearest support {i}: {r:?}");
    }
    let f = |t: &Tensor<f64>| loss(&attend(&Var::constant(t.clone()), &support, &labels, 3), &[0, 1]).item();
    let qv = Var::param(q.clone());
    let g = grad(
        &loss(&attend(&qv, &support, &labels, 3), &[0, 1]),
        std::slice::from_ref(&qv),
        false,
    );
    for j in 0..4 {
        let h = 1e-6;
        let shifted = |s: f64| {
            Tensor::from_vec(
                q.data()
                    .iter()
                    .enumerate()
                    .map(|(k, x)| if k == j { x + s } else { *x })
                    .collect(),
                (2, 2),
            )
        };
        let numeric = (f(&shifted(h)) - f(&shifted(-h))) / (2.0 * h);
        assert!((g[0].value().data()[j] - numeric).abs() < 1e-6, "entry {j}");
    }
}

#[test]
fn full_context_embeddings_see_the_whole_support_and_their_gradients_are_exact() {
    use crate::matching::FullContext;
    use dynamics::Params;
    let fce = FullContext { dim: 3, steps: 2 };
    let params = Params::new(fce.init(&mut StdRng::seed_from_u64(1)));
    assert_eq!(params.len(), FullContext::PARAMS);
    let support = Tensor::from_vec(vec![1.0, 0.0, 0.2, 0.0, 1.0, -0.3, 0.5, 0.5, 0.9], (3, 3));
    let queries = Tensor::from_vec(vec![0.9, 0.1, 0.0, -0.2, 1.0, 0.4], (2, 3));
    let g = |s: &Tensor<f64>| fce.support(&params.vars, &Var::constant(s.clone()));
    // The first support row's embedding changes when only the last support row does.
    let mut moved = support.to_vec();
    moved[8] = -0.9;
    let (a, b) = (g(&support), g(&Tensor::from_vec(moved, (3, 3))));
    assert!((a.value().data()[0] - b.value().data()[0]).abs() > 1e-6, "no context");
    // No processing steps: the query embeddings as given.
    let none = FullContext { steps: 0, ..fce };
    let f0 = none.queries(&params.vars, &Var::constant(queries.clone()), &a);
    assert_eq!(f0.value().data(), queries.data());
    // The loss through both against central differences, in a weight of each LSTM.
    let total = |p: &[Var<f64>]| {
        let s = fce.support(p, &Var::constant(support.clone()));
        let f = fce.queries(p, &Var::constant(queries.clone()), &s);
        loss(&attend(&f, &s, &[0, 1, 2], 3), &[0, 1])
    };
    let grads = grad(&total(&params.vars), &params.vars, false);
    for which in [0, 4, 8] {
        let value = params.vars[which].value();
        for j in [0, 5] {
            let shifted = |h: f64| {
                let mut v = value.to_vec();
                v[j] += h;
                let mut p = params.values();
                p[which] = Tensor::from_vec(v, value.shape());
                total(&params.with_values(p).vars).item()
            };
            let numeric = (shifted(1e-6) - shifted(-1e-6)) / 2e-6;
            let exact = grads[which].value().data()[j];
            assert!(
                (exact - numeric).abs() < 1e-6,
                "tensor {which} entry {j}: {exact} vs {numeric}"
            );
            assert!(exact != 0.0, "tensor {which} entry {j} gets no gradient");
        }
    }
}

#[test]
fn a_vector_read_weights_the_nearest_values_and_passes_a_gradient_to_the_query() {
    let mut rng = StdRng::seed_from_u64(4);
    let mut m = small(0.0);
    let (e1, e2) = ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
    m.update(&row(&e1), &[Value::Vector(vec![1.0, -1.0])], &mut rng);
    m.update(&row(&e2), &[Value::Vector(vec![-2.0, 0.5])], &mut rng);
    // In f32, as a policy reads it: nearer e1, so more of e1's value; 2 of the 4 slots read.
    let q = Var::param(Tensor::from_vec(
        unit(&[1.0, 0.6, 0.0]).iter().map(|&x| x as f32).collect(),
        (1, 3),
    ));
    let read = m.read(&q, 2);
    let t = m.settings.temperature();
    let w1 = 1.0 / (1.0 + (t * (q.value().data()[1] - q.value().data()[0]) as f64).exp());
    let want = [w1 - 2.0 * (1.0 - w1), -w1 + 0.5 * (1.0 - w1)];
    for (r, w) in read.value().data().iter().zip(want) {
        assert!((f64::from(*r) - w).abs() < 1e-5, "{r} vs {w}");
    }
    let g = grad(&read.sum(), std::slice::from_ref(&q), false);
    assert!(
        g[0].value().data()[..2].iter().all(|x| x.abs() > 1e-3),
        "{:?}",
        g[0].value().data()
    );
    // An empty memory reads zeros.
    let empty = small(0.0).read(&q, 2);
    assert_eq!(empty.value().data(), &[0.0, 0.0]);
}
