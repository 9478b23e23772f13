//! Dense row-major 2-D tensors: the values that flow through the tape.
//!
//! Storage is shared (`Arc`), so cloning a tensor or saving it for a backward rule is free.
//! Scalars are `1 × 1`; a row vector (`1 × n`) or column vector (`m × 1`) broadcasts against
//! an `m × n` operand in element-wise ops.

use std::fmt;
use std::sync::Arc;

use crate::kernels;
use crate::Float;

/// Rows and columns.
pub type Shape = (usize, usize);

/// Which dimension an operation works along.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    Rows = 0,
    Cols = 1,
}

/// A dense row-major matrix with shared, immutable storage.
#[derive(Clone, PartialEq)]
pub struct Tensor<T> {
    rows: usize,
    cols: usize,
    data: Arc<Vec<T>>,
}

impl<T: Float> Tensor<T> {
    /// A tensor from row-major data. Panics if the length does not match the shape.
    pub fn from_vec(data: Vec<T>, (rows, cols): Shape) -> Self {
        assert_eq!(
            data.len(),
            rows * cols,
            "Tensor::from_vec: {} values for shape {rows}×{cols}",
            data.len()
        );
        Self {
            rows,
            cols,
            data: Arc::new(data),
        }
    }

    pub fn full(shape: Shape, value: T) -> Self {
        Self::from_vec(vec![value; shape.0 * shape.1], shape)
    }

    pub fn zeros(shape: Shape) -> Self {
        Self::full(shape, T::zero())
    }

    pub fn ones(shape: Shape) -> Self {
        Self::full(shape, T::one())
    }

    pub fn scalar(value: T) -> Self {
        Self::full((1, 1), value)
    }

    /// A tensor whose element (r, c) is `f(r, c)`.
    pub fn from_fn(shape: Shape, mut f: impl FnMut(usize, usize) -> T) -> Self {
        let mut data = Vec::with_capacity(shape.0 * shape.1);
        for r in 0..shape.0 {
            for c in 0..shape.1 {
                data.push(f(r, c));
            }
        }
        Self::from_vec(data, shape)
    }

    pub fn shape(&self) -> Shape {
        (self.rows, self.cols)
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    pub fn len(&self) -> usize {
        self.data.len()
    }

    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    pub fn data(&self) -> &[T] {
        &self.data
    }

    pub fn to_vec(&self) -> Vec<T> {
        self.data.to_vec()
    }

    /// The same data seen as another shape of as many elements: shares the storage, copies nothing.
    pub fn reshaped(&self, (rows, cols): Shape) -> Self {
        assert_eq!(
            rows * cols,
            self.data.len(),
            "reshape {:?} to {:?}",
            self.shape(),
            (rows, cols)
        );
        Self {
            rows,
            cols,
            data: self.data.clone(),
        }
    }

    /// The data, copied only if the storage is shared.
    pub fn into_vec(self) -> Vec<T> {
        Arc::try_unwrap(self.data).unwrap_or_else(|shared| shared.to_vec())
    }

    pub fn get(&self, r: usize, c: usize) -> T {
        self.data[r * self.cols + c]
    }

    /// The single value of a `1 × 1` tensor.
    pub fn item(&self) -> T {
        assert_eq!(
            self.shape(),
            (1, 1),
            "Tensor::item on a {}×{} tensor",
            self.rows,
            self.cols
        );
        self.data[0]
    }

    /// The same data in another precision.
    pub fn cast<U: Float>(&self) -> Tensor<U> {
        Tensor::from_vec(self.data.iter().map(|&x| U::c(x.f64())).collect(), self.shape())
    }

    /// Adds a same-shaped `other` into this tensor's storage if nothing else holds it (then
    /// `true`; otherwise `false` and nothing changes): gradient accumulation without a new buffer.
    pub fn add_in_place(&mut self, other: &Self) -> bool {
        if self.shape() != other.shape() {
            return false;
        }
        let Some(data) = Arc::get_mut(&mut self.data) else {
            return false;
        };
        for (y, &b) in data.iter_mut().zip(other.data.iter()) {
            *y = *y + b;
        }
        true
    }

    pub fn map(&self, f: impl Fn(T) -> T) -> Self {
        // The loop in this body, not in `collect`, so that `f`'s captures are known not to alias
        // the output and the loop vectorizes (through `collect` it ran scalar, reloading them).
        let mut data = vec![T::zero(); self.data.len()];
        for (y, &x) in data.iter_mut().zip(self.data.iter()) {
            *y = f(x);
        }
        Self::from_vec(data, self.shape())
    }

    /// Element-wise `f(a, b)` with row/column/scalar broadcasting.
    pub fn zip(&self, other: &Self, f: impl Fn(T, T) -> T) -> Self {
        // The loops write into a zeroed buffer in this body, as in `map`, so that they vectorize.
        if self.shape() == other.shape() {
            let mut data = vec![T::zero(); self.data.len()];
            for ((y, &a), &b) in data.iter_mut().zip(self.data.iter()).zip(other.data.iter()) {
                *y = f(a, b);
            }
            return Self::from_vec(data, self.shape());
        }
        if other.rows == 1 && other.cols == self.cols && self.cols > 1 {
            // A row broadcast over every row (a bias): row by row.
            let mut data = vec![T::zero(); self.data.len()];
            for (out, row) in data.chunks_exact_mut(self.cols).zip(self.data.chunks_exact(self.cols)) {
                for ((y, &a), &b) in out.iter_mut().zip(row).zip(other.data.iter()) {
                    *y = f(a, b);
                }
            }
            return Self::from_vec(data, self.shape());
        }
        let shape = broadcast_shape(self.shape(), other.shape());
        let (ar, ac) = strides(self.shape());
        let (br, bc) = strides(other.shape());
        let mut data = Vec::with_capacity(shape.0 * shape.1);
        for r in 0..shape.0 {
            for c in 0..shape.1 {
                data.push(f(self.data[r * ar + c * ac], other.data[r * br + c * bc]));
            }
        }
        Self::from_vec(data, shape)
    }

    /// `a' · b'` with optional transposes of either operand.
    pub fn matmul(&self, other: &Self, ta: bool, tb: bool) -> Self {
        let (m, k) = if ta { (self.cols, self.rows) } else { self.shape() };
        let (k2, n) = if tb { (other.cols, other.rows) } else { other.shape() };
        assert_eq!(
            k,
            k2,
            "matmul: inner dimensions differ ({}×{}{} · {}×{}{})",
            self.rows,
            self.cols,
            if ta { "ᵀ" } else { "" },
            other.rows,
            other.cols,
            if tb { "ᵀ" } else { "" }
        );
        Self::from_vec(kernels::gemm_new(&self.data, &other.data, (m, k, n), ta, tb), (m, n))
    }

    pub fn transpose(&self) -> Self {
        Self::from_fn((self.cols, self.rows), |r, c| self.get(c, r))
    }

    /// Sums over the broadcast dimensions so that the result has `shape`
    /// (`1 × 1`, `1 × n`, `m × 1` or the tensor's own shape).
    pub fn sum_to(&self, shape: Shape) -> Self {
        if shape == self.shape() {
            return self.clone();
        }
        assert!(
            (shape.0 == self.rows || shape.0 == 1) && (shape.1 == self.cols || shape.1 == 1),
            "sum_to: cannot reduce {}×{} to {}×{}",
            self.rows,
            self.cols,
            shape.0,
            shape.1
        );
        let (sr, sc) = strides(shape);
        let mut out = vec![T::zero(); shape.0 * shape.1];
        if shape == (1, self.cols) {
            // Column sums (a bias gradient): the same additions in the same order, row by row.
            for row in self.data.chunks_exact(self.cols) {
                out.iter_mut().zip(row).for_each(|(o, &x)| *o = *o + x);
            }
            return Self::from_vec(out, shape);
        }
        for r in 0..self.rows {
            for c in 0..self.cols {
                let o = &mut out[r * sr + c * sc];
                *o = *o + self.data[r * self.cols + c];
            }
        }
        Self::from_vec(out, shape)
    }

    /// Repeats a `1 × 1`, `1 × n` or `m × 1` tensor to `shape`.
    pub fn broadcast_to(&self, shape: Shape) -> Self {
        if shape == self.shape() {
            return self.clone();
        }
        assert_eq!(
            broadcast_shape(self.shape(), shape),
            shape,
            "broadcast_to: cannot broadcast {}×{} to {}×{}",
            self.rows,
            self.cols,
            shape.0,
            shape.1
        );
        let data = match self.shape() {
            (1, 1) => vec![self.data[0]; shape.0 * shape.1],
            (1, _) => self.data.repeat(shape.0),
            _ => {
                let mut data = Vec::with_capacity(shape.0 * shape.1);
                for &x in self.data.iter() {
                    data.extend(std::iter::repeat_n(x, shape.1));
                }
                data
            }
        };
        Self::from_vec(data, shape)
    }

    /// Rows or columns `start..end`.
    pub fn slice(&self, axis: Axis, start: usize, end: usize) -> Self {
        let dim = match axis {
            Axis::Rows => self.rows,
            Axis::Cols => self.cols,
        };
        assert!(
            start <= end && end <= dim,
            "slice {start}..{end} out of range for {axis:?} of size {dim}"
        );
        match axis {
            Axis::Rows => Self::from_vec(
                self.data[start * self.cols..end * self.cols].to_vec(),
                (end - start, self.cols),
            ),
            Axis::Cols => Self::from_fn((self.rows, end - start), |r, c| self.get(r, start + c)),
        }
    }

    /// Joins tensors along `axis`; the other dimension must agree.
    pub fn concat(parts: &[&Self], axis: Axis) -> Self {
        assert!(!parts.is_empty(), "concat of no tensors");
        match axis {
            Axis::Rows => {
                let cols = parts[0].cols;
                let mut data = Vec::new();
                for p in parts {
                    assert_eq!(p.cols, cols, "concat along rows: {} vs {} columns", p.cols, cols);
                    data.extend_from_slice(&p.data);
                }
                Self::from_vec(data, (parts.iter().map(|p| p.rows).sum(), cols))
            }
            Axis::Cols => {
                let rows = parts[0].rows;
                let cols: usize = parts.iter().map(|p| p.cols).sum();
                let mut data = Vec::with_capacity(rows * cols);
                for r in 0..rows {
                    for p in parts {
                        assert_eq!(p.rows, rows, "concat along columns: {} vs {} rows", p.rows, rows);
                        data.extend_from_slice(&p.data[r * p.cols..(r + 1) * p.cols]);
                    }
                }
                Self::from_vec(data, (rows, cols))
            }
        }
    }

    pub fn sum(&self) -> T {
        self.data.iter().copied().fold(T::zero(), |a, b| a + b)
    }

    /// Largest absolute value (0 for an empty tensor).
    pub fn max_abs(&self) -> T {
        self.data.iter().fold(T::zero(), |m, &x| m.max(x.abs()))
    }

    pub fn all_finite(&self) -> bool {
        self.data.iter().all(|x| x.is_finite())
    }
}

impl<T: Float> fmt::Debug for Tensor<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Tensor {}×{} ", self.rows, self.cols)?;
        let shown: Vec<_> = self.data.iter().take(8).collect();
        write!(f, "{shown:?}{}", if self.len() > 8 { " …" } else { "" })
    }
}

/// The shape two broadcastable shapes combine to. Panics naming both if they do not.
pub fn broadcast_shape(a: Shape, b: Shape) -> Shape {
    let dim = |x: usize, y: usize| {
        if x == y || y == 1 {
            Some(x)
        } else if x == 1 {
            Some(y)
        } else {
            None
        }
    };
    match (dim(a.0, b.0), dim(a.1, b.1)) {
        (Some(r), Some(c)) => (r, c),
        _ => panic!("shapes {}×{} and {}×{} do not broadcast", a.0, a.1, b.0, b.1),
    }
}

/// Row and column strides of a row-major tensor of `shape`, 0 along a size-1 (broadcast) dimension.
fn strides((rows, cols): Shape) -> (usize, usize) {
    (if rows == 1 { 0 } else { cols }, if cols == 1 { 0 } else { 1 })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The row-broadcast and column-sum fast paths give what the definitions say, element by element.
    #[test]
    fn a_bias_row_broadcasts_and_column_sums_match_their_definitions() {
        let x = Tensor::<f64>::from_fn((5, 3), |r, c| (r * 3 + c) as f64 * 0.7 - 2.0);
        let b = Tensor::<f64>::from_fn((1, 3), |_, c| c as f64 + 0.25);
        let y = x.zip(&b, |a, b| a - 2.0 * b);
        for r in 0..5 {
            for c in 0..3 {
                assert_eq!(y.get(r, c), x.get(r, c) - 2.0 * b.get(0, c));
            }
        }
        // Broadcasting the other way round (a row on the left) still works.
        let z = b.zip(&x, |a, b| a - b);
        assert_eq!(z.shape(), (5, 3));
        assert_eq!(z.get(4, 2), b.get(0, 2) - x.get(4, 2));
        let s = x.sum_to((1, 3));
        for c in 0..3 {
            assert_eq!(s.get(0, c), (0..5).fold(0.0, |acc, r| acc + x.get(r, c)));
        }
        assert_eq!(x.sum_to((5, 1)).get(2, 0), x.get(2, 0) + x.get(2, 1) + x.get(2, 2));
    }

    /// `broadcast_to` repeats a scalar, a row and a column as the definition says.
    #[test]
    fn scalars_rows_and_columns_broadcast_element_by_element() {
        let row = Tensor::<f64>::from_fn((1, 3), |_, c| c as f64 - 0.5);
        let column = Tensor::<f64>::from_fn((4, 1), |r, _| r as f64 * 2.0 + 1.0);
        let scalar = Tensor::<f64>::scalar(-3.25);
        for t in [&row, &column, &scalar] {
            let b = t.broadcast_to((4, 3));
            assert_eq!(b.shape(), (4, 3));
            for r in 0..4 {
                for c in 0..3 {
                    // The definition: a size-1 dimension repeats its one index.
                    let expected = t.get(if t.rows() == 1 { 0 } else { r }, if t.cols() == 1 { 0 } else { c });
                    assert_eq!(b.get(r, c), expected, "{:?} at ({r}, {c})", t.shape());
                }
            }
        }
        assert_eq!(scalar.broadcast_to((1, 5)).to_vec(), vec![-3.25; 5]);
    }
}
