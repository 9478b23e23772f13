//! The whole GBAC/MAML meta-gradient of a 2-hidden-layer MLP against finite differences of
//! L_future(θ − α∇L_past(θ)), and the first-order and Reptile variants against their definitions.

use dynamics::meta::{adapt, adapt_from, reptile, Order};
use dynamics::optim::Sgd;
use dynamics::{grad, Mlp, Params, Tensor, Var};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

struct Problem {
    mlp: Mlp,
    theta: Params<f64>,
    past: (Var<f64>, Var<f64>),
    future: (Var<f64>, Var<f64>),
    alpha: f64,
    /// The first parameter the inner step changes (0: all of them).
    first: usize,
}

fn problem(seed: u64) -> Problem {
    problem_of(seed, Mlp::new(3, &[8, 8], 2))
}

/// An MLP with a 2-d context input (the bias transformation) whose inner step changes only the
/// context, at a step size of the size context adaptation uses.
fn context_problem(seed: u64) -> Problem {
    let p = problem_of(seed, Mlp::new(3, &[8, 8], 2).with_bias_transform(2));
    Problem {
        first: p.theta.len() - 1,
        alpha: 1.0,
        ..p
    }
}

fn problem_of(seed: u64, mlp: Mlp) -> Problem {
    let rng = &mut StdRng::seed_from_u64(seed);
    // tanh-free ReLU net: second-order terms come from products of layers, as in the dynamics model.
    let mut theta: Params<f64> = mlp.init(rng);
    // Non-zero biases so that the ReLU pattern is generic.
    let shifted = theta
        .values()
        .iter()
        .map(|t| Tensor::from_fn(t.shape(), |r, c| t.get(r, c) + rng.random_range(-0.1..0.1)))
        .collect();
    theta = theta.with_values(shifted);
    let mut data = |rows| {
        let x = Tensor::from_fn((rows, 3), |_, _| rng.random_range(-1.0..1.0));
        let y = Tensor::from_fn((rows, 2), |_, _| rng.random_range(-1.0..1.0));
        (Var::constant(x), Var::constant(y))
    };
    Problem {
        mlp,
        theta,
        past: data(6),
        future: data(5),
        alpha: 0.3,
        first: 0,
    }
}

impl Problem {
    fn loss(&self, params: &[Var<f64>], (x, y): &(Var<f64>, Var<f64>)) -> Var<f64> {
        self.mlp.forward(params, x).mse(y)
    }

    /// L_future after `steps` inner steps, as a plain number (inner gradients not recorded).
    fn objective(&self, theta: &[Tensor<f64>], steps: usize) -> f64 {
        let vars: Vec<_> = theta.iter().cloned().map(Var::param).collect();
        let phi = adapt_from(&vars, self.first, steps, self.alpha, Order::First, |p| {
            self.loss(p, &self.past)
        });
        let phi: Vec<_> = phi.iter().map(Var::detach).collect();
        self.loss(&phi, &self.future).item()
    }

    fn meta_gradient(&self, steps: usize, order: Order) -> Vec<Tensor<f64>> {
        let phi = adapt_from(&self.theta.vars, self.first, steps, self.alpha, order, |p| {
            self.loss(p, &self.past)
        });
        grad(&self.loss(&phi, &self.future), &self.theta.vars, false)
            .iter()
            .map(|g| g.value().clone())
            .collect()
    }
}

fn finite_differences(p: &Problem, steps: usize) -> Vec<Tensor<f64>> {
    let theta = p.theta.values();
    let h = 1e-6;
    (0..theta.len())
        .map(|i| {
            let numeric = (0..theta[i].len())
                .map(|j| {
                    let shifted = |s: f64| {
                        let mut t = theta.clone();
                        let mut v = t[i].to_vec();
                        v[j] += s;
                        t[i] = Tensor::from_vec(v, theta[i].shape());
                        p.objective(&t, steps)
                    };
                    (shifted(h) - shifted(-h)) / (2.0 * h)
                })
                .collect();
            Tensor::from_vec(numeric, theta[i].shape())
        })
        .collect()
}

fn max_relative_error(a: &[Tensor<f64>], b: &[Tensor<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(a, b)| {
            a.data()
                .iter()
                .zip(b.data())
                .map(|(x, y)| (x - y).abs() / x.abs().max(y.abs()).max(1e-3))
        })
        .fold(0.0, f64::max)
}

#[test]
fn second_order_meta_gradient_matches_finite_differences_one_and_two_steps() {
    for steps in [1, 2] {
        let p = problem(steps as u64);
        let exact = p.meta_gradient(steps, Order::Second);
        let numeric = finite_differences(&p, steps);
        let err = max_relative_error(&exact, &numeric);
        assert!(err < 1e-5, "{steps} inner step(s): meta-gradient relative error {err}");
        // The check is sensitive: the first-order approximation is measurably different here.
        let first = p.meta_gradient(steps, Order::First);
        let fo_err = max_relative_error(&first, &numeric);
        assert!(fo_err > 1e-2, "{steps} step(s): FOMAML is indistinguishable from MAML ({fo_err}); the test would not catch a dropped second-order term");
    }
}

#[test]
fn context_adaptation_changes_only_the_context_and_its_meta_gradient_is_exact() {
    for steps in [1, 2] {
        let p = context_problem(10 + steps as u64);
        let phi = adapt_from(&p.theta.vars, p.first, steps, p.alpha, Order::First, |x| {
            p.loss(x, &p.past)
        });
        for (i, (a, b)) in phi.iter().zip(&p.theta.vars).enumerate() {
            let moved = a.value().data().iter().zip(b.value().data()).any(|(a, b)| a != b);
            assert_eq!(moved, i == p.first, "{steps} step(s): parameter {i} moved = {moved}");
        }
        let before = p.loss(&p.theta.vars, &p.past).item();
        let after = p.loss(&phi, &p.past).item();
        assert!(
            after < before,
            "{steps} step(s): the context step did not lower the past loss ({before} -> {after})"
        );
        let exact = p.meta_gradient(steps, Order::Second);
        let numeric = finite_differences(&p, steps);
        let err = max_relative_error(&exact, &numeric);
        assert!(
            err < 1e-5,
            "{steps} context step(s): meta-gradient relative error {err}"
        );
        let fo_err = max_relative_error(&p.meta_gradient(steps, Order::First), &numeric);
        assert!(
            fo_err > 1e-2,
            "{steps} step(s): the first-order gradient matches too ({fo_err})"
        );
    }
}

#[test]
fn first_order_meta_gradient_is_the_gradient_at_the_adapted_parameters() {
    let p = problem(3);
    let fo = p.meta_gradient(1, Order::First);
    let phi = adapt(&p.theta.vars, 1, p.alpha, Order::First, |x| p.loss(x, &p.past));
    let leaves: Vec<_> = phi.iter().map(|v| Var::param(v.value().clone())).collect();
    let at_phi: Vec<_> = grad(&p.loss(&leaves, &p.future), &leaves, false)
        .iter()
        .map(|g| g.value().clone())
        .collect();
    assert!(max_relative_error(&fo, &at_phi) < 1e-12);
}

#[test]
fn reptile_step_matches_its_definition() {
    let p = problem(4);
    let (epsilon, inner) = (0.25, 3);
    // φ̃: three SGD steps on the task from θ.
    let mut phi = p.theta.clone();
    let sgd = Sgd { lr: p.alpha };
    for _ in 0..inner {
        let g: Vec<_> = grad(&p.loss(&phi.vars, &p.past), &phi.vars, false)
            .iter()
            .map(|g| g.value().clone())
            .collect();
        sgd.step(&mut phi, &g);
    }
    let updated = reptile(&p.theta, &phi.values(), epsilon);
    for ((new, old), adapted) in updated.values().iter().zip(p.theta.values()).zip(phi.values()) {
        for ((n, o), a) in new.data().iter().zip(old.data()).zip(adapted.data()) {
            assert!((n - (o + epsilon * (a - o))).abs() < 1e-15);
        }
    }
    // And the inner steps did move the parameters (the check is not vacuous).
    assert!(max_relative_error(&phi.values(), &p.theta.values()) > 1e-3);
}
