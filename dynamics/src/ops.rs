//! The differentiable ops: forward on tensors, backward written in the same ops.
//!
//! A backward rule receives the op's output `out` and the incoming gradient `g` as variables,
//! so every rule is itself recorded when the caller asked for `create_graph`. Masks (ReLU, clip,
//! abs) are constants: their own derivative is zero almost everywhere.

use std::ops::{Add, Div, Mul, Neg, Sub};
use std::sync::Arc;

use crate::tensor::{Axis, Shape, Tensor};
use crate::var::Var;
use crate::Float;

/// How a recorded value was made.
pub(crate) enum Op<T: Float> {
    Add(Var<T>, Var<T>),
    Sub(Var<T>, Var<T>),
    Mul(Var<T>, Var<T>),
    Div(Var<T>, Var<T>),
    Neg(Var<T>),
    AddScalar(Var<T>),
    SubScaled(Var<T>, Var<T>, T),
    MulScalar(Var<T>, T),
    PowScalar(Var<T>, T),
    MatMul(Var<T>, Var<T>, bool, bool),
    Transpose(Var<T>),
    Exp(Var<T>),
    Log(Var<T>),
    Sqrt(Var<T>),
    Square(Var<T>),
    Relu(Var<T>),
    Tanh(Var<T>),
    Sigmoid(Var<T>),
    Abs(Var<T>),
    Clip(Var<T>, T, T),
    SumTo(Var<T>),
    BroadcastTo(Var<T>),
    Slice(Var<T>, Axis, usize),
    Concat(Vec<Var<T>>, Axis),
    Gather(Var<T>, Arc<Gather>),
    Reshape(Var<T>),
    Scatter(Var<T>, Arc<Gather>),
}

/// A fixed linear re-indexing of a tensor's elements (row-major): `out[i] = x[src[i]]`, or 0
/// where `src[i]` is [`Gather::ZERO`]. Permutations and im2col are each one. Its
/// adjoint scatters back (summing where an element was read more than once); each is the other's
/// backward, so both are differentiable to any order.
#[derive(Debug)]
pub struct Gather {
    pub(crate) src: Vec<u32>,
    pub(crate) from: Shape,
    pub(crate) to: Shape,
    /// The same index as runs of consecutive sources, when they are long enough to copy (im2col:
    /// a kernel row's taps × channels), else empty.
    runs: Vec<Run>,
}

/// `out[dst..dst + len] = x[src..src + len]`.
#[derive(Debug, Clone, Copy)]
struct Run {
    dst: usize,
    src: usize,
    len: usize,
}

impl Gather {
    /// An output element that reads nothing (im2col's padding).
    pub const ZERO: u32 = u32::MAX;

    /// `src` has one entry per element of `to` (row-major), each an element of `from` or ZERO.
    pub fn new(src: Vec<u32>, from: Shape, to: Shape) -> Arc<Self> {
        assert_eq!(src.len(), to.0 * to.1, "one source per output element");
        let n = (from.0 * from.1) as u32;
        assert!(
            src.iter().all(|&s| s < n || s == Self::ZERO),
            "sources inside the input"
        );
        let mut runs: Vec<Run> = Vec::new();
        for (dst, &s) in src.iter().enumerate() {
            if s == Self::ZERO {
                continue;
            }
            match runs.last_mut() {
                Some(r) if r.dst + r.len == dst && r.src + r.len == s as usize => r.len += 1,
                _ => runs.push(Run {
                    dst,
                    src: s as usize,
                    len: 1,
                }),
            }
        }
        // Runs pay off only where they are long; a transpose's are all of length 1.
        if runs.len() * 4 > src.len() {
            runs = Vec::new();
        }
        Arc::new(Self { src, from, to, runs })
    }
}

impl<T: Float> Op<T> {
    pub(crate) fn inputs(&self) -> Vec<&Var<T>> {
        use Op::*;
        match self {
            Add(a, b) | Sub(a, b) | Mul(a, b) | Div(a, b) | MatMul(a, b, ..) | SubScaled(a, b, _) => vec![a, b],
            Neg(a)
            | AddScalar(a)
            | MulScalar(a, _)
            | PowScalar(a, _)
            | Transpose(a)
            | Exp(a)
            | Log(a)
            | Sqrt(a)
            | Square(a)
            | Relu(a)
            | Tanh(a)
            | Sigmoid(a)
            | Abs(a)
            | Clip(a, ..)
            | SumTo(a)
            | BroadcastTo(a)
            | Slice(a, ..)
            | Gather(a, _)
            | Reshape(a)
            | Scatter(a, _) => vec![a],
            Concat(parts, _) => parts.iter().collect(),
        }
    }

    /// The inputs as owned handles, for `Node`'s iterative drop: the op itself is dropped here, so
    /// each returned handle is the last one to its node unless the graph shares it.
    pub(crate) fn into_inputs(self) -> Vec<Var<T>> {
        self.inputs().into_iter().cloned().collect()
    }

    /// The gradient contribution to each input that `wants` one, given `g` = ∂L/∂out.
    pub(crate) fn backward(&self, out: &Var<T>, g: &Var<T>, wants: &dyn Fn(&Var<T>) -> bool) -> Vec<(Var<T>, Var<T>)> {
        use Op::*;
        let mut grads = Vec::with_capacity(2);
        let mut push = |input: &Var<T>, f: &dyn Fn() -> Var<T>| {
            if input.requires_grad() && wants(input) {
                grads.push((input.clone(), f()));
            }
        };
        match self {
            Add(a, b) => {
                push(a, &|| g.sum_to(a.shape()));
                push(b, &|| g.sum_to(b.shape()));
            }
            Sub(a, b) => {
                push(a, &|| g.sum_to(a.shape()));
                push(b, &|| g.neg().sum_to(b.shape()));
            }
            Mul(a, b) => {
                push(a, &|| g.mul(b).sum_to(a.shape()));
                push(b, &|| g.mul(a).sum_to(b.shape()));
            }
            Div(a, b) => {
                push(a, &|| g.div(b).sum_to(a.shape()));
                push(b, &|| g.mul(out).div(b).neg().sum_to(b.shape()));
            }
            Neg(a) => push(a, &|| g.neg()),
            AddScalar(a) => push(a, &|| g.clone()),
            SubScaled(a, b, c) => {
                push(a, &|| g.clone());
                push(b, &|| g.mul_scalar(-*c));
            }
            MulScalar(a, c) => push(a, &|| g.mul_scalar(*c)),
            PowScalar(a, p) => push(a, &|| g.mul(&a.powf(*p - T::one())).mul_scalar(*p)),
            MatMul(a, b, ta, tb) => {
                let (ta, tb) = (*ta, *tb);
                // out = a'·b' with a' = op(a), b' = op(b): ∂a' = g·b'ᵀ, ∂b' = a'ᵀ·g.
                push(a, &|| {
                    if ta {
                        b.matmul_t(g, tb, true)
                    } else {
                        g.matmul_t(b, false, !tb)
                    }
                });
                push(b, &|| {
                    if tb {
                        g.matmul_t(a, true, ta)
                    } else {
                        a.matmul_t(g, !ta, false)
                    }
                });
            }
            Transpose(a) => push(a, &|| g.t()),
            Exp(a) => push(a, &|| g.mul(out)),
            Log(a) => push(a, &|| g.div(a)),
            Sqrt(a) => push(a, &|| g.div(out).mul_scalar(T::c(0.5))),
            Square(a) => push(a, &|| g.mul(a).mul_scalar(T::c(2.0))),
            Relu(a) => push(a, &|| g.mul(&mask(a, |x| x > T::zero()))),
            Tanh(a) => push(a, &|| g.mul(&out.square().neg().add_scalar(T::one()))),
            Sigmoid(a) => push(a, &|| g.mul(out).mul(&out.neg().add_scalar(T::one()))),
            Abs(a) => push(a, &|| {
                g.mul(&Var::constant(a.value().map(|x| {
                    if x > T::zero() {
                        T::one()
                    } else if x < T::zero() {
                        -T::one()
                    } else {
                        T::zero()
                    }
                })))
            }),
            Clip(a, lo, hi) => push(a, &|| g.mul(&mask(a, |x| x >= *lo && x <= *hi))),
            SumTo(a) => push(a, &|| g.broadcast_to(a.shape())),
            BroadcastTo(a) => push(a, &|| g.sum_to(a.shape())),
            Slice(a, axis, start) => push(a, &|| {
                let (rows, cols) = a.shape();
                let (len, before) = (dim(out.shape(), *axis), *start);
                let after = dim((rows, cols), *axis) - before - len;
                let zeros = |n: usize| {
                    Var::constant(Tensor::zeros(match axis {
                        Axis::Rows => (n, cols),
                        Axis::Cols => (rows, n),
                    }))
                };
                let mut parts = Vec::with_capacity(3);
                if before > 0 {
                    parts.push(zeros(before));
                }
                parts.push(g.clone());
                if after > 0 {
                    parts.push(zeros(after));
                }
                Var::concat(&parts, *axis)
            }),
            Gather(a, index) => push(a, &|| g.scatter(index)),
            Reshape(a) => push(a, &|| g.reshape(a.shape())),
            Scatter(a, index) => push(a, &|| g.gather(index)),
            Concat(parts, axis) => {
                let mut offset = 0;
                for p in parts {
                    let len = dim(p.shape(), *axis);
                    push(p, &|| g.slice(*axis, offset, offset + len));
                    offset += len;
                }
            }
        }
        grads
    }
}

fn dim(shape: Shape, axis: Axis) -> usize {
    match axis {
        Axis::Rows => shape.0,
        Axis::Cols => shape.1,
    }
}

/// A constant 0/1 mask of where `keep` holds on `a`'s value.
fn mask<T: Float>(a: &Var<T>, keep: impl Fn(T) -> bool) -> Var<T> {
    Var::constant(a.value().map(|x| if keep(x) { T::one() } else { T::zero() }))
}

impl<T: Float> Var<T> {
    /// Element-wise sum with broadcasting (row, column or scalar operands).
    pub fn add(&self, other: &Var<T>) -> Var<T> {
        Var::from_op(
            self.value().zip(other.value(), |a, b| a + b),
            Op::Add(self.clone(), other.clone()),
        )
    }

    pub fn sub(&self, other: &Var<T>) -> Var<T> {
        Var::from_op(
            self.value().zip(other.value(), |a, b| a - b),
            Op::Sub(self.clone(), other.clone()),
        )
    }

    pub fn mul(&self, other: &Var<T>) -> Var<T> {
        Var::from_op(
            self.value().zip(other.value(), |a, b| a * b),
            Op::Mul(self.clone(), other.clone()),
        )
    }

    pub fn div(&self, other: &Var<T>) -> Var<T> {
        Var::from_op(
            self.value().zip(other.value(), |a, b| a / b),
            Op::Div(self.clone(), other.clone()),
        )
    }

    pub fn neg(&self) -> Var<T> {
        Var::from_op(self.value().map(|x| -x), Op::Neg(self.clone()))
    }

    pub fn add_scalar(&self, c: T) -> Var<T> {
        Var::from_op(self.value().map(|x| x + c), Op::AddScalar(self.clone()))
    }

    /// `self − c·other` for same-shaped operands in one pass: the gradient step `θ − α·g`.
    pub fn sub_scaled(&self, other: &Var<T>, c: T) -> Var<T> {
        assert_eq!(self.shape(), other.shape(), "sub_scaled: shapes differ");
        Var::from_op(
            self.value().zip(other.value(), |a, b| a - c * b),
            Op::SubScaled(self.clone(), other.clone(), c),
        )
    }

    pub fn mul_scalar(&self, c: T) -> Var<T> {
        Var::from_op(self.value().map(|x| x * c), Op::MulScalar(self.clone(), c))
    }

    /// `x^p` for a constant exponent.
    pub fn powf(&self, p: T) -> Var<T> {
        Var::from_op(self.value().map(|x| x.powf(p)), Op::PowScalar(self.clone(), p))
    }

    /// Matrix product `self · other`.
    pub fn matmul(&self, other: &Var<T>) -> Var<T> {
        self.matmul_t(other, false, false)
    }

    /// Matrix product with optional transposes: `op(self) · op(other)`.
    pub fn matmul_t(&self, other: &Var<T>, ta: bool, tb: bool) -> Var<T> {
        Var::from_op(
            self.value().matmul(other.value(), ta, tb),
            Op::MatMul(self.clone(), other.clone(), ta, tb),
        )
    }

    /// Transpose.
    pub fn t(&self) -> Var<T> {
        Var::from_op(self.value().transpose(), Op::Transpose(self.clone()))
    }

    pub fn exp(&self) -> Var<T> {
        Var::from_op(self.value().map(T::exp), Op::Exp(self.clone()))
    }

    pub fn log(&self) -> Var<T> {
        Var::from_op(self.value().map(T::ln), Op::Log(self.clone()))
    }

    pub fn sqrt(&self) -> Var<T> {
        Var::from_op(self.value().map(T::sqrt), Op::Sqrt(self.clone()))
    }

    pub fn square(&self) -> Var<T> {
        Var::from_op(self.value().map(|x| x * x), Op::Square(self.clone()))
    }

    pub fn relu(&self) -> Var<T> {
        Var::from_op(
            self.value().map(|x| if x > T::zero() { x } else { T::zero() }),
            Op::Relu(self.clone()),
        )
    }

    pub fn tanh(&self) -> Var<T> {
        Var::from_op(self.value().map(T::tanh), Op::Tanh(self.clone()))
    }

    pub fn sigmoid(&self) -> Var<T> {
        Var::from_op(
            self.value().map(|x| T::one() / (T::one() + (-x).exp())),
            Op::Sigmoid(self.clone()),
        )
    }

    pub fn abs(&self) -> Var<T> {
        Var::from_op(self.value().map(T::abs), Op::Abs(self.clone()))
    }

    /// Clamps every element into `[lo, hi]`; the gradient passes only inside the range.
    pub fn clip(&self, lo: T, hi: T) -> Var<T> {
        Var::from_op(self.value().map(|x| x.max(lo).min(hi)), Op::Clip(self.clone(), lo, hi))
    }

    /// Sums over broadcast dimensions down to `shape` (`1 × 1`, `1 × n` or `m × 1`).
    pub fn sum_to(&self, shape: Shape) -> Var<T> {
        if shape == self.shape() {
            return self.clone();
        }
        Var::from_op(self.value().sum_to(shape), Op::SumTo(self.clone()))
    }

    /// Repeats a `1 × 1`, `1 × n` or `m × 1` variable to `shape`.
    pub fn broadcast_to(&self, shape: Shape) -> Var<T> {
        if shape == self.shape() {
            return self.clone();
        }
        Var::from_op(self.value().broadcast_to(shape), Op::BroadcastTo(self.clone()))
    }

    /// Sum of all elements (`1 × 1`).
    pub fn sum(&self) -> Var<T> {
        self.sum_to((1, 1))
    }

    /// Mean of all elements (`1 × 1`).
    pub fn mean(&self) -> Var<T> {
        let n = self.value().len().max(1);
        self.sum().mul_scalar(T::one() / T::c(n as f64))
    }

    /// Sums along `axis`, keeping it with size 1 (`Axis::Rows` gives `1 × n`).
    pub fn sum_axis(&self, axis: Axis) -> Var<T> {
        let (rows, cols) = self.shape();
        self.sum_to(match axis {
            Axis::Rows => (1, cols),
            Axis::Cols => (rows, 1),
        })
    }

    pub fn mean_axis(&self, axis: Axis) -> Var<T> {
        let n = dim(self.shape(), axis).max(1);
        self.sum_axis(axis).mul_scalar(T::one() / T::c(n as f64))
    }

    /// Rows or columns `start..end`.
    pub fn slice(&self, axis: Axis, start: usize, end: usize) -> Var<T> {
        if start == 0 && end == dim(self.shape(), axis) {
            return self.clone();
        }
        Var::from_op(
            self.value().slice(axis, start, end),
            Op::Slice(self.clone(), axis, start),
        )
    }

    /// Consecutive pieces of the given sizes along `axis`.
    pub fn split(&self, axis: Axis, sizes: &[usize]) -> Vec<Var<T>> {
        assert_eq!(
            sizes.iter().sum::<usize>(),
            dim(self.shape(), axis),
            "split sizes {sizes:?} do not add up"
        );
        let mut start = 0;
        sizes
            .iter()
            .map(|&n| {
                start += n;
                self.slice(axis, start - n, start)
            })
            .collect()
    }

    /// Joins variables along `axis`.
    pub fn concat(parts: &[Var<T>], axis: Axis) -> Var<T> {
        if parts.len() == 1 {
            return parts[0].clone();
        }
        let values: Vec<&Tensor<T>> = parts.iter().map(Var::value).collect();
        Var::from_op(Tensor::concat(&values, axis), Op::Concat(parts.to_vec(), axis))
    }

    /// `out[i] = self[index.src[i]]` (see [`Gather`]).
    pub fn gather(&self, index: &Arc<Gather>) -> Var<T> {
        assert_eq!(self.shape(), index.from, "gather: input shape");
        let x = self.value().data();
        let out: Vec<T> = if index.runs.is_empty() {
            index
                .src
                .iter()
                .map(|&s| if s == Gather::ZERO { T::zero() } else { x[s as usize] })
                .collect()
        } else {
            // Built in output order: the gaps between runs (padding) are the only zeros written.
            let mut out = Vec::with_capacity(index.src.len());
            for r in &index.runs {
                out.resize(r.dst, T::zero());
                out.extend_from_slice(&x[r.src..r.src + r.len]);
            }
            out.resize(index.src.len(), T::zero());
            out
        };
        Var::from_op(Tensor::from_vec(out, index.to), Op::Gather(self.clone(), index.clone()))
    }

    /// The adjoint of [`Var::gather`]: each element added into the one it was read from.
    pub fn scatter(&self, index: &Arc<Gather>) -> Var<T> {
        assert_eq!(self.shape(), index.to, "scatter: input shape");
        let mut out = vec![T::zero(); index.from.0 * index.from.1];
        let g = self.value().data();
        if index.runs.is_empty() {
            for (&s, &g) in index.src.iter().zip(g) {
                if s != Gather::ZERO {
                    out[s as usize] = out[s as usize] + g;
                }
            }
        } else {
            // The same sums in the same order: runs are in output order.
            for r in &index.runs {
                for (o, &g) in out[r.src..r.src + r.len].iter_mut().zip(&g[r.dst..r.dst + r.len]) {
                    *o = *o + g;
                }
            }
        }
        Var::from_op(
            Tensor::from_vec(out, index.from),
            Op::Scatter(self.clone(), index.clone()),
        )
    }

    /// The same elements (row-major) in another shape (a copy: no index is built).
    pub fn reshape(&self, shape: Shape) -> Var<T> {
        let (from, n) = (self.shape(), self.shape().0 * self.shape().1);
        assert_eq!(n, shape.0 * shape.1, "reshape {from:?} to {shape:?}");
        if from == shape {
            return self.clone();
        }
        Var::from_op(self.value().reshaped(shape), Op::Reshape(self.clone()))
    }

    /// Normalizes each row to zero mean and unit variance (a composite of the ops above).
    pub fn layer_norm(&self, eps: T) -> Var<T> {
        let centered = self.sub(&self.mean_axis(Axis::Cols));
        let var = centered.square().mean_axis(Axis::Cols);
        centered.div(&var.add_scalar(eps).sqrt())
    }

    /// Mean squared error against `target`.
    pub fn mse(&self, target: &Var<T>) -> Var<T> {
        self.sub(target).square().mean()
    }
}

macro_rules! binary_operator {
    ($trait:ident, $method:ident) => {
        impl<T: Float> $trait<&Var<T>> for &Var<T> {
            type Output = Var<T>;
            fn $method(self, rhs: &Var<T>) -> Var<T> {
                Var::$method(self, rhs)
            }
        }
    };
}
binary_operator!(Add, add);
binary_operator!(Sub, sub);
binary_operator!(Mul, mul);
binary_operator!(Div, div);

impl<T: Float> Neg for &Var<T> {
    type Output = Var<T>;
    fn neg(self) -> Var<T> {
        Var::neg(self)
    }
}
