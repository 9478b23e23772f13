//! Every op: gradient vs central differences in f64, and gradient-of-gradient (Hessian-vector
//! product) vs central differences of gradients.

use dynamics::{grad, spatial_soft_argmax, Axis, Conv2d, Tensor, Var};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

type F = Box<dyn Fn(&[Var<f64>]) -> Var<f64>>;

/// A 5 × 5 × 2 image, a 3 × 3 kernel, stride 2, padding 1: 3 × 3 outputs.
const CONV: Conv2d = Conv2d {
    height: 5,
    width: 5,
    channels: 2,
    kernel: (3, 3),
    stride: 2,
    padding: 1,
};

/// Values in ±[lo, hi] with a random sign, away from kinks at 0 (ReLU, abs).
fn away_from_zero(rng: &mut StdRng, shape: (usize, usize), lo: f64, hi: f64) -> Tensor<f64> {
    Tensor::from_fn(shape, |_, _| {
        rng.random_range(lo..hi) * if rng.random_bool(0.5) { 1.0 } else { -1.0 }
    })
}

fn positive(rng: &mut StdRng, shape: (usize, usize)) -> Tensor<f64> {
    Tensor::from_fn(shape, |_, _| rng.random_range(0.5..2.0))
}

fn perturbed(xs: &[Tensor<f64>], i: usize, j: usize, h: f64) -> Vec<Tensor<f64>> {
    let mut out = xs.to_vec();
    let mut v = out[i].to_vec();
    v[j] += h;
    out[i] = Tensor::from_vec(v, xs[i].shape());
    out
}

fn close(analytic: f64, numeric: f64, rtol: f64) -> bool {
    (analytic - numeric).abs() <= rtol * analytic.abs().max(numeric.abs()).max(1.0)
}

/// L(x) = Σ f(x) ⊙ R for a fixed random R, so that every output element is weighted.
fn scalar_loss(f: &F, xs: &[Var<f64>], r: &Tensor<f64>) -> Var<f64> {
    f(xs).mul(&Var::constant(r.clone())).sum()
}

fn check(name: &str, f: F, inputs: Vec<Tensor<f64>>, rng: &mut StdRng) {
    let out_shape = f(&inputs.iter().cloned().map(Var::constant).collect::<Vec<_>>()).shape();
    let r = Tensor::from_fn(out_shape, |_, _| rng.random_range(-1.0..1.0));
    let loss =
        |xs: &[Tensor<f64>]| scalar_loss(&f, &xs.iter().cloned().map(Var::constant).collect::<Vec<_>>(), &r).item();
    let gradient = |xs: &[Tensor<f64>], create_graph: bool| {
        let vars: Vec<_> = xs.iter().cloned().map(Var::param).collect();
        let g = grad(&scalar_loss(&f, &vars, &r), &vars, create_graph);
        (vars, g)
    };

    // First order.
    let (_, g) = gradient(&inputs, false);
    let h = 1e-6;
    for (i, x) in inputs.iter().enumerate() {
        assert_eq!(g[i].shape(), x.shape(), "{name}: gradient {i} has the wrong shape");
        for j in 0..x.len() {
            let numeric = (loss(&perturbed(&inputs, i, j, h)) - loss(&perturbed(&inputs, i, j, -h))) / (2.0 * h);
            let analytic = g[i].value().data()[j];
            assert!(
                close(analytic, numeric, 1e-6),
                "{name}: ∂L/∂x{i}[{j}] analytic {analytic} vs numeric {numeric}"
            );
        }
    }

    // Second order: H·v by backward-over-backward vs central differences of the gradient along v.
    let v: Vec<Tensor<f64>> = inputs
        .iter()
        .map(|x| Tensor::from_fn(x.shape(), |_, _| rng.random_range(-1.0..1.0)))
        .collect();
    let (vars, g) = gradient(&inputs, true);
    let gv = g
        .iter()
        .zip(&v)
        .map(|(g, v)| g.mul(&Var::constant(v.clone())).sum())
        .reduce(|a, b| a.add(&b))
        .unwrap();
    let hv = grad(&gv, &vars, false);
    let shifted = |s: f64| {
        let xs: Vec<_> = inputs.iter().zip(&v).map(|(x, v)| x.zip(v, |x, v| x + s * v)).collect();
        gradient(&xs, false).1
    };
    let h = 1e-5;
    let (gp, gm) = (shifted(h), shifted(-h));
    for i in 0..inputs.len() {
        for j in 0..inputs[i].len() {
            let numeric = (gp[i].value().data()[j] - gm[i].value().data()[j]) / (2.0 * h);
            let analytic = hv[i].value().data()[j];
            assert!(
                close(analytic, numeric, 1e-6),
                "{name}: (Hv)x{i}[{j}] analytic {analytic} vs numeric {numeric}"
            );
        }
    }
}

#[test]
fn every_op_matches_finite_differences_to_second_order() {
    let rng = &mut StdRng::seed_from_u64(7);
    let a = |rng: &mut StdRng, s| away_from_zero(rng, s, 0.2, 1.5);
    let cases: Vec<(&str, F, Vec<Tensor<f64>>)> = vec![
        (
            "add",
            Box::new(|x| x[0].add(&x[1])),
            vec![a(rng, (3, 4)), a(rng, (3, 4))],
        ),
        (
            "add row broadcast",
            Box::new(|x| x[0].add(&x[1]).square()),
            vec![a(rng, (3, 4)), a(rng, (1, 4))],
        ),
        (
            "add column broadcast",
            Box::new(|x| x[1].add(&x[0]).square()),
            vec![a(rng, (3, 4)), a(rng, (3, 1))],
        ),
        (
            "sub scalar broadcast",
            Box::new(|x| x[0].sub(&x[1]).square()),
            vec![a(rng, (3, 4)), a(rng, (1, 1))],
        ),
        (
            "mul",
            Box::new(|x| x[0].mul(&x[1])),
            vec![a(rng, (3, 4)), a(rng, (3, 4))],
        ),
        (
            "mul row broadcast",
            Box::new(|x| x[0].mul(&x[1])),
            vec![a(rng, (3, 4)), a(rng, (1, 4))],
        ),
        (
            "div",
            Box::new(|x| x[0].div(&x[1])),
            vec![a(rng, (3, 4)), positive(rng, (3, 4))],
        ),
        (
            "div column broadcast",
            Box::new(|x| x[0].div(&x[1])),
            vec![a(rng, (3, 4)), positive(rng, (3, 1))],
        ),
        ("neg", Box::new(|x| x[0].neg().square()), vec![a(rng, (2, 3))]),
        (
            "add_scalar",
            Box::new(|x| x[0].add_scalar(0.7).square()),
            vec![a(rng, (2, 3))],
        ),
        (
            "mul_scalar",
            Box::new(|x| x[0].mul_scalar(-1.3).square()),
            vec![a(rng, (2, 3))],
        ),
        ("powf", Box::new(|x| x[0].powf(2.5)), vec![positive(rng, (2, 3))]),
        (
            "matmul",
            Box::new(|x| x[0].matmul(&x[1])),
            vec![a(rng, (3, 4)), a(rng, (4, 2))],
        ),
        (
            "matmul aᵀb",
            Box::new(|x| x[0].matmul_t(&x[1], true, false)),
            vec![a(rng, (4, 3)), a(rng, (4, 2))],
        ),
        (
            "matmul abᵀ",
            Box::new(|x| x[0].matmul_t(&x[1], false, true)),
            vec![a(rng, (3, 4)), a(rng, (2, 4))],
        ),
        (
            "matmul aᵀbᵀ",
            Box::new(|x| x[0].matmul_t(&x[1], true, true)),
            vec![a(rng, (4, 3)), a(rng, (2, 4))],
        ),
        (
            "matmul of a square",
            Box::new(|x| x[0].matmul(&x[0])),
            vec![a(rng, (3, 3))],
        ),
        ("transpose", Box::new(|x| x[0].t().matmul(&x[0])), vec![a(rng, (3, 2))]),
        ("exp", Box::new(|x| x[0].exp()), vec![a(rng, (2, 3))]),
        ("log", Box::new(|x| x[0].log()), vec![positive(rng, (2, 3))]),
        ("sqrt", Box::new(|x| x[0].sqrt()), vec![positive(rng, (2, 3))]),
        ("square", Box::new(|x| x[0].square()), vec![a(rng, (2, 3))]),
        ("relu", Box::new(|x| x[0].relu().mul(&x[0])), vec![a(rng, (3, 4))]),
        ("tanh", Box::new(|x| x[0].tanh()), vec![a(rng, (3, 4))]),
        ("sigmoid", Box::new(|x| x[0].sigmoid()), vec![a(rng, (3, 4))]),
        ("abs", Box::new(|x| x[0].abs().mul(&x[0])), vec![a(rng, (3, 4))]),
        (
            "clip",
            Box::new(|x| x[0].clip(-0.9, 0.9).square()),
            vec![away_from_zero(rng, (3, 4), 0.2, 0.8)],
        ),
        (
            "clip outside",
            Box::new(|x| x[0].clip(-0.1, 0.1).mul(&x[0])),
            vec![a(rng, (3, 4))],
        ),
        ("sum", Box::new(|x| x[0].sum().square()), vec![a(rng, (3, 4))]),
        ("mean", Box::new(|x| x[0].mean().square()), vec![a(rng, (3, 4))]),
        (
            "sum over rows",
            Box::new(|x| x[0].sum_axis(Axis::Rows).square()),
            vec![a(rng, (3, 4))],
        ),
        (
            "mean over columns",
            Box::new(|x| x[0].mean_axis(Axis::Cols).square()),
            vec![a(rng, (3, 4))],
        ),
        (
            "broadcast_to",
            Box::new(|x| x[0].broadcast_to((3, 4)).square()),
            vec![a(rng, (1, 4))],
        ),
        (
            "concat columns",
            Box::new(|x| Var::concat(&[x[0].clone(), x[1].square()], Axis::Cols).square()),
            vec![a(rng, (3, 2)), a(rng, (3, 3))],
        ),
        (
            "concat rows",
            Box::new(|x| Var::concat(&[x[0].clone(), x[1].clone()], Axis::Rows).square()),
            vec![a(rng, (2, 3)), a(rng, (1, 3))],
        ),
        (
            "slice columns",
            Box::new(|x| x[0].slice(Axis::Cols, 1, 3).square()),
            vec![a(rng, (3, 4))],
        ),
        (
            "slice rows",
            Box::new(|x| x[0].slice(Axis::Rows, 1, 2).square()),
            vec![a(rng, (3, 4))],
        ),
        (
            "split",
            Box::new(|x| {
                let p = x[0].split(Axis::Cols, &[1, 3]);
                p[0].mul(&p[1].sum_axis(Axis::Cols))
            }),
            vec![a(rng, (3, 4))],
        ),
        ("layer_norm", Box::new(|x| x[0].layer_norm(1e-5)), vec![a(rng, (3, 5))]),
        (
            "mse",
            Box::new(|x| x[0].mse(&x[1])),
            vec![a(rng, (3, 4)), a(rng, (3, 4))],
        ),
        (
            "reshape",
            Box::new(|x| x[0].reshape((2, 6)).square()),
            vec![a(rng, (3, 4))],
        ),
        (
            "conv2d (im2col, GEMM; col2im backward), stride 2, padding 1",
            Box::new(|x| CONV.forward(&x[0], &x[1], &x[2]).square()),
            vec![a(rng, (2, 5 * 5 * 2)), a(rng, (3 * 3 * 2, 3)), a(rng, (1, 3))],
        ),
        (
            "conv2d, stride 1, no padding, 2×1 kernel",
            Box::new(|x| {
                let conv = Conv2d {
                    height: 3,
                    width: 4,
                    channels: 1,
                    kernel: (2, 1),
                    stride: 1,
                    padding: 0,
                };
                conv.forward(&x[0], &x[1], &x[2]).tanh()
            }),
            vec![a(rng, (2, 12)), a(rng, (2, 2)), a(rng, (1, 2))],
        ),
        (
            "softmax over rows",
            Box::new(|x| x[0].softmax_rows()),
            vec![a(rng, (3, 4))],
        ),
        (
            "log-softmax over rows",
            Box::new(|x| x[0].log_softmax_rows()),
            vec![a(rng, (3, 4))],
        ),
        (
            "cross-entropy",
            Box::new(|x| x[0].cross_entropy(&[2, 0, 3])),
            vec![a(rng, (3, 4))],
        ),
        (
            "L2-normalised rows, then their cosines",
            Box::new(|x| {
                let (q, k) = (x[0].l2_normalize_rows(1e-8), x[1].l2_normalize_rows(1e-8));
                q.matmul_t(&k, false, true)
            }),
            vec![a(rng, (2, 4)), a(rng, (3, 4))],
        ),
        (
            "spatial soft-argmax",
            Box::new(|x| spatial_soft_argmax(&x[0], 3, 4, 2)),
            vec![a(rng, (2, 3 * 4 * 2))],
        ),
        (
            "conv2d, layer norm, ReLU, spatial soft-argmax (a vision policy's stack)",
            Box::new(|x| {
                let y = CONV.forward(&x[0], &x[1], &x[2]).layer_norm(1e-5).relu();
                let (h, w) = CONV.out_hw();
                spatial_soft_argmax(&y, h, w, 3)
            }),
            vec![a(rng, (2, 5 * 5 * 2)), a(rng, (3 * 3 * 2, 3)), a(rng, (1, 3))],
        ),
    ];
    for (name, f, inputs) in cases {
        check(name, f, inputs, rng);
    }
}

#[test]
fn a_weight_in_many_products_and_elsewhere_matches_finite_differences() {
    // `grad` without create_graph takes a parameter's gradient through several products `a·w`
    // as one product of the stacked rows; its other uses (w ⊙ w) accumulate as usual.
    let rng = &mut StdRng::seed_from_u64(5);
    let xs: Vec<Var<f64>> = [1, 3, 2]
        .iter()
        .map(|&rows| Var::constant(away_from_zero(rng, (rows, 4), 0.1, 1.0)))
        .collect();
    let f: F = Box::new(move |p| {
        let (w, h) = (&p[0], &p[1]);
        let mut out = h.matmul(w).tanh();
        for x in &xs {
            out = out.add(&x.matmul(w).mul(&out).sum_to((1, 3)));
        }
        // m in two products and in one with itself (whose gradient is not deferred).
        let m = &p[2];
        let out = out.matmul(m).tanh().matmul(m).add(&m.matmul(m).sum_to((1, 3)));
        out.add(&w.mul(w).sum_to((1, 3)))
    });
    check(
        "a weight in many products",
        f,
        vec![
            away_from_zero(rng, (4, 3), 0.1, 1.0),
            away_from_zero(rng, (1, 4), 0.1, 1.0),
            away_from_zero(rng, (3, 3), 0.1, 1.0),
        ],
        rng,
    );
}

#[test]
fn detach_stops_the_gradient() {
    let x = Var::param(Tensor::from_vec(vec![2.0f64, -3.0], (1, 2)));
    let g = grad(&x.mul(&x.detach()).sum(), std::slice::from_ref(&x), false);
    assert_eq!(g[0].value().data(), &[2.0, -3.0], "d(x·sg(x))/dx must be sg(x), not 2x");
}

#[test]
fn gradient_without_create_graph_records_nothing() {
    let x = Var::param(Tensor::from_vec(vec![0.5f64, 1.5], (1, 2)));
    let g = grad(&x.tanh().sum(), std::slice::from_ref(&x), false);
    assert!(!g[0].requires_grad());
    let g2 = grad(&x.tanh().sum(), std::slice::from_ref(&x), true);
    assert!(g2[0].requires_grad());
}

#[test]
fn long_chains_do_not_overflow_the_stack() {
    let x = Var::param(Tensor::scalar(1.0f64));
    let mut y = x.clone();
    for _ in 0..200_000 {
        y = y.mul_scalar(1.0);
    }
    let g = grad(&y, std::slice::from_ref(&x), false);
    assert_eq!(g[0].item(), 1.0);
    drop(y);
}

#[test]
fn models_match_finite_differences_to_second_order() {
    use dynamics::{Lstm, Mlp};
    let rng = &mut StdRng::seed_from_u64(11);
    // MLP with a bias-transformation vector (non-zero, so that its gradient path is generic).
    let mlp = Mlp::new(3, &[5, 4], 2).with_bias_transform(2);
    let x = Var::constant(away_from_zero(rng, (4, 3), 0.1, 1.0));
    let params: Vec<Tensor<f64>> = mlp
        .init::<f64>(rng)
        .values()
        .iter()
        .map(|t| t.map(|v| v + 0.1))
        .collect();
    let f: F = Box::new(move |p| mlp.forward(p, &x));
    check("mlp with bias transformation", f, params, rng);

    // Two-layer LSTM unrolled over three steps.
    let lstm = Lstm::new(2, 3, 2, 2);
    let xs: Vec<_> = (0..3)
        .map(|_| Var::constant(away_from_zero(rng, (2, 2), 0.1, 1.0)))
        .collect();
    let params = lstm.init::<f64>(rng).values();
    let f: F = Box::new(move |p| {
        let mut state = lstm.zero_state(2);
        let mut outs = Vec::new();
        for x in &xs {
            let (y, next) = lstm.step(p, x, &state);
            outs.push(y);
            state = next;
        }
        Var::concat(&outs, Axis::Rows)
    });
    check("lstm over three steps", f, params, rng);
}

#[test]
fn conv2d_equals_a_direct_convolution_and_soft_argmax_finds_the_peak() {
    let rng = &mut StdRng::seed_from_u64(3);
    let (n, oc) = (2, 3);
    let x = Tensor::from_fn((n, 5 * 5 * 2), |_, _| rng.random_range(-1.0..1.0));
    let w = Tensor::from_fn((3 * 3 * 2, oc), |_, _| rng.random_range(-1.0..1.0));
    let b = Tensor::from_fn((1, oc), |_, _| rng.random_range(-1.0..1.0));
    let y = CONV.forward(
        &Var::constant(x.clone()),
        &Var::constant(w.clone()),
        &Var::constant(b.clone()),
    );
    let (oh, ow) = CONV.out_hw();
    assert_eq!((oh, ow), (3, 3));
    assert_eq!(y.shape(), (n, oh * ow * oc));
    let at = |t: &Tensor<f64>, r: usize, c: usize| t.data()[r * t.shape().1 + c];
    for i in 0..n {
        for yy in 0..oh {
            for xx in 0..ow {
                for o in 0..oc {
                    let mut direct = at(&b, 0, o);
                    for ky in 0..3 {
                        for kx in 0..3 {
                            let (sy, sx) = ((yy * 2 + ky) as isize - 1, (xx * 2 + kx) as isize - 1);
                            if sy < 0 || sx < 0 || sy >= 5 || sx >= 5 {
                                continue;
                            }
                            for c in 0..2 {
                                let pixel = at(&x, i, (sy as usize * 5 + sx as usize) * 2 + c);
                                direct += pixel * at(&w, (ky * 3 + kx) * 2 + c, o);
                            }
                        }
                    }
                    let got = at(y.value(), i, (yy * ow + xx) * oc + o);
                    assert!(
                        (got - direct).abs() < 1e-12,
                        "({i}, {yy}, {xx}, {o}): {got} vs {direct}"
                    );
                }
            }
        }
    }
    // A sharp peak in channel 1 at (h 2, w 3) of a 3 × 4 map: soft-argmax ≈ (x 1, y 1) there.
    let mut img = vec![0.0f64; 3 * 4 * 2];
    img[(2 * 4 + 3) * 2 + 1] = 50.0;
    img[0] = 50.0; // channel 0 peaks at the top-left pixel: (−1, −1)
    let s = spatial_soft_argmax(&Var::constant(Tensor::from_vec(img, (1, 24))), 3, 4, 2);
    let v = s.value().data();
    assert!((v[0] + 1.0).abs() < 1e-6 && (v[1] + 1.0).abs() < 1e-6, "{v:?}");
    assert!((v[2] - 1.0).abs() < 1e-6 && (v[3] - 1.0).abs() < 1e-6, "{v:?}");
}

#[test]
fn gather_and_scatter_by_runs_match_their_definition() {
    // Long runs of consecutive sources (copied as runs) with padding gaps and a repeated read,
    // and a transpose-like index (element by element): both against the definition.
    use dynamics::Gather;
    let mut rng = StdRng::seed_from_u64(9);
    let x = Tensor::from_fn((4, 10), |_, _| rng.random_range(-1.0..1.0));
    let runs: Vec<u32> = (0..60)
        .map(|i| match i % 15 {
            0..=1 => Gather::ZERO,
            k => ((i / 15) * 8 + k) as u32,
        })
        .collect();
    let shuffled: Vec<u32> = (0..40).map(|i| ((i * 7) % 40) as u32).collect();
    for src in [runs, shuffled] {
        let n = src.len();
        let index = Gather::new(src.clone(), (4, 10), (n / 10, 10));
        let got = Var::constant(x.clone()).gather(&index);
        let want: Vec<f64> = src
            .iter()
            .map(|&s| if s == Gather::ZERO { 0.0 } else { x.data()[s as usize] })
            .collect();
        assert_eq!(got.value().data(), &want[..]);
        let g = Tensor::from_fn((n / 10, 10), |r, c| (r * 10 + c) as f64 * 0.5 - 3.0);
        let back = Var::constant(g.clone()).scatter(&index);
        let mut want = vec![0.0; 40];
        for (&s, &v) in src.iter().zip(g.data()) {
            if s != Gather::ZERO {
                want[s as usize] += v;
            }
        }
        assert_eq!(back.value().data(), &want[..]);
    }
}

#[test]
fn row_composites_have_their_definitions() {
    let x = Var::constant(Tensor::from_vec(vec![1.0, 2.0, 3.0, -1.0, 0.0, 1000.0], (2, 3)));
    let p = x.softmax_rows();
    for row in p.value().data().chunks(3) {
        assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12, "{row:?}");
    }
    // exp(1000) overflows; the shifted softmax does not.
    assert!(p.value().all_finite() && (p.value().data()[5] - 1.0).abs() < 1e-12);
    let log_p = x.log_softmax_rows();
    for (l, q) in log_p.value().data().iter().zip(p.value().data()).take(3) {
        assert!((l - q.ln()).abs() < 1e-12);
    }
    let ce = x.cross_entropy(&[2, 0]).item();
    let want = -(log_p.value().data()[2] + log_p.value().data()[3]) / 2.0;
    assert!((ce - want).abs() < 1e-12, "{ce} vs {want}");
    let n = x.l2_normalize_rows(0.0);
    for row in n.value().data().chunks(3) {
        assert!((row.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-12);
    }
    let t = Tensor::from_vec(vec![0.1, 0.9, 0.5, 0.9, 3.0, 3.0, -1.0, 2.0], (2, 4));
    assert_eq!(dynamics::top_k_rows(&t, 2), vec![vec![1, 3], vec![0, 1]]);
    assert_eq!(
        dynamics::top_k_rows(&t, 9)[1],
        vec![0, 1, 3, 2],
        "k beyond the row: all of it"
    );
}
