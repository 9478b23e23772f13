//! The one place that multiplies matrices: every GEMM in Limber goes through [`gemm`].
//!
//! faer was chosen by measurement on the 2-core target (docs/guides/speed.md): it matched
//! or beat `matrixmultiply` and `gemm` at every MLP shape single-threaded, and it is the only one
//! of the three that allocates nothing per call. Callers parallelize over row chunks themselves,
//! so the kernel always runs sequentially (no nested thread pools).

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// `c = a' · b'` (or `c += a' · b'` with `accumulate`) on row-major buffers, where
/// `a' = aᵀ` if `ta`, else `a` (likewise `b'`). `a'` is `m × k`, `b'` is `k × n`, `c` is `m × n`.
#[allow(clippy::too_many_arguments)]
pub fn gemm<T: Gemm + num_traits::Float>(
    c: &mut [T],
    a: &[T],
    b: &[T],
    (m, k, n): (usize, usize, usize),
    ta: bool,
    tb: bool,
    accumulate: bool,
) {
    debug_assert_eq!(c.len(), m * n);
    debug_assert_eq!(a.len(), m * k);
    debug_assert_eq!(b.len(), k * n);
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            c.fill(T::zero());
        }
        return;
    }
    T::gemm(c, a, b, (m, k, n), ta, tb, accumulate);
}

/// `a' · b'` (as in [`gemm`]) into a new buffer, which is written once and never zeroed first:
/// for the big GEMMs of a convolution, zero-filling the output cost about a third as much as
/// the multiplication.
pub fn gemm_new<T: Gemm + num_traits::Float>(
    a: &[T],
    b: &[T],
    (m, k, n): (usize, usize, usize),
    ta: bool,
    tb: bool,
) -> Vec<T> {
    if m == 0 || n == 0 || k == 0 {
        return vec![T::zero(); m * n];
    }
    let mut c: Vec<T> = Vec::with_capacity(m * n);
    // SAFETY: `c` has room for m·n elements; a replacing GEMM only writes its output (every
    // element of it, k ≥ 1), so all m·n are initialized before `set_len`.
    unsafe {
        T::gemm_raw(c.as_mut_ptr(), a, b, (m, k, n), ta, tb);
        c.set_len(m * n);
    }
    c
}

/// The per-type GEMM entry point; implemented for `f32` and `f64`.
pub trait Gemm: Sized {
    #[allow(clippy::too_many_arguments)]
    fn gemm(c: &mut [Self], a: &[Self], b: &[Self], mkn: (usize, usize, usize), ta: bool, tb: bool, accumulate: bool);

    /// `c = a' · b'` into `m × n` row-major elements at `c`, which need not be initialized.
    ///
    /// # Safety
    /// `c` must be valid for writes of m·n elements and not alias `a` or `b`.
    unsafe fn gemm_raw(c: *mut Self, a: &[Self], b: &[Self], mkn: (usize, usize, usize), ta: bool, tb: bool);
}

/// `a'` (m × k) and `b'` (k × n) as faer views of row-major buffers.
fn operands<'a, T>(
    a: &'a [T],
    b: &'a [T],
    (m, k, n): (usize, usize, usize),
    ta: bool,
    tb: bool,
) -> (MatRef<'a, T>, MatRef<'a, T>) {
    let a = if ta {
        MatRef::from_row_major_slice(a, k, m).transpose()
    } else {
        MatRef::from_row_major_slice(a, m, k)
    };
    let b = if tb {
        MatRef::from_row_major_slice(b, n, k).transpose()
    } else {
        MatRef::from_row_major_slice(b, k, n)
    };
    (a, b)
}

macro_rules! impl_gemm {
    ($t:ty) => {
        impl Gemm for $t {
            fn gemm(
                c: &mut [$t],
                a: &[$t],
                b: &[$t],
                (m, k, n): (usize, usize, usize),
                ta: bool,
                tb: bool,
                accumulate: bool,
            ) {
                let (a, b) = operands(a, b, (m, k, n), ta, tb);
                let c = MatMut::from_row_major_slice_mut(c, m, n);
                let accum = if accumulate { Accum::Add } else { Accum::Replace };
                matmul(c, accum, a, b, 1.0, Par::Seq);
            }

            unsafe fn gemm_raw(c: *mut $t, a: &[$t], b: &[$t], (m, k, n): (usize, usize, usize), ta: bool, tb: bool) {
                let (a, b) = operands(a, b, (m, k, n), ta, tb);
                // SAFETY: the caller's contract; `Accum::Replace` writes without reading.
                let c = unsafe { MatMut::from_raw_parts_mut(c, m, n, n as isize, 1) };
                matmul(c, Accum::Replace, a, b, 1.0, Par::Seq);
            }
        }
    };
}
impl_gemm!(f32);
impl_gemm!(f64);

/// Adds the bias row to every row of `y` (`rows × bias.len()`) and applies ReLU if asked:
/// the fused epilogue of a linear layer on the inference path.
pub fn bias_act<T: Gemm + num_traits::Float>(y: &mut [T], bias: &[T], relu: bool) {
    let n = bias.len();
    for row in y.chunks_exact_mut(n) {
        if relu {
            for (v, &b) in row.iter_mut().zip(bias) {
                let s = *v + b;
                *v = if s > T::zero() { s } else { T::zero() };
            }
        } else {
            for (v, &b) in row.iter_mut().zip(bias) {
                *v = *v + b;
            }
        }
    }
}

/// tanh(x) as x·P(x²)/Q(x²), clamped to ±7.905 (Eigen's float approximation, within a few ulp of
/// `f32::tanh`). Plain arithmetic, so gate loops vectorize; libm's tanh made the LSTM inference
/// path 10× slower than its GEMMs.
#[inline(always)]
pub fn tanh_f32(x: f32) -> f32 {
    let x = x.clamp(-7.905_311, 7.905_311);
    let x2 = x * x;
    let p = x2
        * (x2
            * (x2 * (x2 * (x2 * (x2 * -2.760_768_4e-16 + 2.000_188e-13) + -8.604_672e-11) + 5.122_297e-8)
                + 1.485_722_4e-5)
            + 6.372_619_3e-4)
        + 4.893_524_6e-3;
    let q = x2 * (x2 * (x2 * 1.198_258_4e-6 + 1.185_347_1e-4) + 2.268_434_6e-3) + 4.893_525e-3;
    x * p / q
}

pub mod amx;
