//! A small dense matrix with fixed capacity `S×S` and runtime size, for the design routines that
//! run at events (their block sizes, such as 2n or n + n_h, are not expressible as const generics).
//! Invariants: `rows ≤ S` and `cols ≤ S`, enforced by every constructor, so loops over `rows` and
//! `cols` stay in bounds; and every entry outside `rows × cols` is zero (constructors start from
//! zeros and every operation writes only inside), so a product may run its inner loop over the
//! whole capacity, a fixed trip count the compiler vectorises.

use super::view::{
    cholesky_in_place, mul_into, solve_in_place, transpose_into, MatMut, MatRef, Work,
};
use super::Real;
use super::{Error, Result};

/// A `rows × cols` matrix stored in an `S × S` array.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mat<const S: usize> {
    rows: usize,
    cols: usize,
    d: [[Real; S]; S],
}

impl<const S: usize> Mat<S> {
    /// A zero matrix, or `BadDimensions` beyond the capacity.
    pub fn zeros(rows: usize, cols: usize) -> Result<Self> {
        if rows > S || cols > S {
            return Err(Error::BadDimensions);
        }
        Ok(Mat {
            rows,
            cols,
            d: [[0.0; S]; S],
        })
    }

    /// The n×n identity.
    pub fn identity(n: usize) -> Result<Self> {
        let mut m = Self::zeros(n, n)?;
        for i in 0..n.min(S) {
            m.d[i][i] = 1.0;
        }
        Ok(m)
    }

    /// Builds from a function of (row, column).
    pub fn from_fn(rows: usize, cols: usize, f: impl Fn(usize, usize) -> Real) -> Result<Self> {
        let mut m = Self::zeros(rows, cols)?;
        for i in 0..rows.min(S) {
            for j in 0..cols.min(S) {
                m.d[i][j] = f(i, j);
            }
        }
        Ok(m)
    }

    /// Copies a nalgebra matrix in.
    pub fn from_matrix<const R: usize, const C: usize>(
        m: &nalgebra::SMatrix<Real, R, C>,
    ) -> Result<Self> {
        Self::from_fn(R, C, |i, j| m[(i, j)])
    }

    /// Copies out into a nalgebra matrix of matching size.
    pub fn to_matrix<const R: usize, const C: usize>(
        &self,
    ) -> Result<nalgebra::SMatrix<Real, R, C>> {
        if self.rows != R || self.cols != C {
            return Err(Error::BadDimensions);
        }
        Ok(nalgebra::SMatrix::<Real, R, C>::from_fn(|i, j| {
            self.d[i][j]
        }))
    }

    /// The dimensions clamped to the capacity. They never exceed it (every constructor checks),
    /// so the clamp changes nothing but lets the compiler prove each index in bounds: no
    /// routine here has a reachable panic (the no-panic check of `compiler/tests/portable.rs`).
    #[inline(always)]
    fn dims(&self) -> (usize, usize) {
        (self.rows.min(S), self.cols.min(S))
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Entry (i, j), or 0 outside the matrix.
    pub fn at(&self, i: usize, j: usize) -> Real {
        let (rows, cols) = self.dims();
        if i < rows && j < cols {
            self.d[i][j]
        } else {
            0.0
        }
    }

    /// Sets entry (i, j); ignored outside the matrix.
    pub fn set(&mut self, i: usize, j: usize, v: Real) {
        let (rows, cols) = self.dims();
        if i < rows && j < cols {
            self.d[i][j] = v;
        }
    }

    /// The matrix as a view (row stride `S`).
    pub fn view(&self) -> MatRef<'_> {
        let (rows, cols) = self.dims();
        MatRef::clamped(rows, cols, S, self.d.as_flattened())
    }

    /// The matrix as a writable view (row stride `S`).
    pub fn view_mut(&mut self) -> MatMut<'_> {
        let (rows, cols) = self.dims();
        MatMut::clamped(rows, cols, S, self.d.as_flattened_mut())
    }

    /// self · o.
    pub fn mul(&self, o: &Self) -> Result<Self> {
        let mut out = Self::zeros(self.rows, o.cols)?;
        mul_into(self.view(), o.view(), &mut out.view_mut())?;
        Ok(out)
    }

    /// A copy changed entry by entry by `f` with `o` (same dimensions).
    fn zip(&self, o: &Self, f: impl Fn(&mut MatMut, MatRef) -> Result<()>) -> Result<Self> {
        let mut out = *self;
        f(&mut out.view_mut(), o.view())?;
        Ok(out)
    }

    /// self + o.
    pub fn add(&self, o: &Self) -> Result<Self> {
        self.zip(o, |s, o| s.add(o))
    }

    /// self − o.
    pub fn sub(&self, o: &Self) -> Result<Self> {
        self.zip(o, |s, o| s.sub(o))
    }

    /// self += k · o, in place.
    pub fn add_scaled(&mut self, k: Real, o: &Self) -> Result<()> {
        self.view_mut().add_scaled(k, o.view())
    }

    /// k · self.
    pub fn scale(&self, k: Real) -> Self {
        let mut out = *self;
        out.view_mut().scale(k);
        out
    }

    /// selfᵀ.
    pub fn transpose(&self) -> Self {
        let mut out = Mat {
            rows: self.cols,
            cols: self.rows,
            d: [[0.0; S]; S],
        };
        // The dimensions are swapped, so they fit.
        let _ = transpose_into(self.view(), &mut out.view_mut());
        out
    }

    /// (self + selfᵀ)/2.
    pub fn symmetrize(&self) -> Self {
        let mut out = *self;
        out.view_mut().symmetrize();
        out
    }

    /// The `r × c` block at (r0, c0).
    pub fn block(&self, r0: usize, c0: usize, r: usize, c: usize) -> Result<Self> {
        Self::from_view(self.view().block(r0, c0, r, c)?)
    }

    /// A copy of a view.
    pub fn from_view(v: MatRef) -> Result<Self> {
        Self::from_fn(v.rows(), v.cols(), |i, j| v.at(i, j))
    }

    /// Writes `b` at (r0, c0).
    pub fn set_block(&mut self, r0: usize, c0: usize, b: &Self) -> Result<()> {
        self.view_mut()
            .block_mut(r0, c0, b.rows, b.cols)?
            .copy_from(b.view())
    }

    /// The 1-norm (largest column sum).
    pub fn norm1(&self) -> Real {
        self.view().norm1()
    }

    /// The largest absolute entry.
    pub fn max_abs(&self) -> Real {
        self.view().max_abs()
    }

    /// Whether every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.view().is_finite()
    }

    /// Errors with `NonFinite` unless every entry is finite.
    pub fn finite(self) -> Result<Self> {
        if self.is_finite() {
            Ok(self)
        } else {
            Err(Error::NonFinite)
        }
    }

    /// Solves self · X = b by LU with partial pivoting.
    pub fn solve(&self, b: &Self) -> Result<Self> {
        let (mut a, mut x) = (*self, *b);
        solve_in_place(&mut a.view_mut(), &mut x.view_mut())?;
        Ok(x)
    }

    /// self⁻¹.
    pub fn inverse(&self) -> Result<Self> {
        self.solve(&Self::identity(self.rows)?)
    }

    /// The lower Cholesky factor L with L Lᵀ = self; `NotPositiveDefinite` if a pivot is ≤ 0.
    pub fn cholesky(&self) -> Result<Self> {
        let mut l = *self;
        cholesky_in_place(&mut l.view_mut())?;
        Ok(l)
    }
}

/// Matrices of a capacity's size that a routine on views works in, for the capacity-`S`
/// wrappers of routines that take a [`Work`]: [`Scratch::UNITS`] matrices of S × S, on the
/// caller's stack.
pub struct Scratch<const S: usize> {
    buf: [[[Real; S]; S]; SCRATCH_UNITS],
}

const SCRATCH_UNITS: usize = 32;

impl<const S: usize> Scratch<S> {
    /// How many S × S matrices it holds.
    pub const UNITS: usize = SCRATCH_UNITS;

    /// Zeroed scratch.
    pub fn new() -> Self {
        Scratch {
            buf: [[[0.0; S]; S]; SCRATCH_UNITS],
        }
    }

    /// The scratch as a workspace.
    pub fn work(&mut self) -> Work<'_> {
        Work::new(self.buf.as_flattened_mut().as_flattened_mut())
    }
}

impl<const S: usize> Default for Scratch<S> {
    fn default() -> Self {
        Self::new()
    }
}

/// Swaps elements `i` and `j` of `d` (rows of a matrix): as two disjoint borrows, not through
/// `<[T]>::swap`, whose copies may overlap (`i == j`) and so call `memmove` — 1.5 KB of a
/// firmware's text for the row swaps of the pivoted eliminations alone. Nothing happens for
/// `i == j` or an index out of range.
pub(crate) fn swap_rows<T>(d: &mut [T], i: usize, j: usize) {
    let (i, j) = (i.min(j), i.max(j));
    if i == j {
        return;
    }
    let (lo, hi) = d.split_at_mut(j.min(d.len()));
    if let (Some(a), Some(b)) = (lo.get_mut(i), hi.first_mut()) {
        core::mem::swap(a, b);
    }
}

/// Test matrices written by rows (capacity 16), shared by the routines' tests.
#[cfg(test)]
pub(crate) fn rows(rows: &[&[Real]]) -> Mat<16> {
    Mat::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j]).expect("fits")
}

#[cfg(test)]
mod tests {
    use super::*;
    type M = Mat<8>;

    #[test]
    fn swap_rows_swaps_two_and_ignores_one_or_out_of_range() {
        let mut d = [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]];
        swap_rows(&mut d, 2, 0);
        assert_eq!(d, [[5.0, 6.0], [3.0, 4.0], [1.0, 2.0]]);
        swap_rows(&mut d, 1, 1);
        swap_rows(&mut d, 1, 3);
        assert_eq!(d, [[5.0, 6.0], [3.0, 4.0], [1.0, 2.0]]);
    }

    #[test]
    fn solve_recovers_a_known_solution() {
        let a = M::from_fn(4, 4, |i, j| {
            if i == j {
                4.0
            } else {
                1.0 / (1.0 + (i + j) as f64)
            }
        })
        .unwrap();
        let x = M::from_fn(4, 2, |i, j| (i as f64) - 2.0 * (j as f64)).unwrap();
        let b = a.mul(&x).unwrap();
        let got = a.solve(&b).unwrap();
        assert!(got.sub(&x).unwrap().max_abs() < 1e-12);
    }

    #[test]
    fn singular_and_non_finite_are_errors_not_panics() {
        let a = M::from_fn(3, 3, |i, j| (i * 3 + j) as f64).unwrap(); // rank 2
        assert_eq!(a.inverse(), Err(Error::Singular));
        let mut b = M::identity(3).unwrap();
        b.set(1, 1, f64::NAN);
        assert_eq!(b.inverse(), Err(Error::NonFinite));
        assert_eq!(M::zeros(9, 1), Err(Error::BadDimensions));
    }

    #[test]
    fn cholesky_factors_and_rejects_indefinite() {
        let a = M::from_fn(3, 3, |i, j| {
            [[4.0, 2.0, 0.4], [2.0, 5.0, 1.0], [0.4, 1.0, 3.0]][i][j]
        })
        .unwrap();
        let l = a.cholesky().unwrap();
        assert!(l.mul(&l.transpose()).unwrap().sub(&a).unwrap().max_abs() < 1e-12);
        let mut bad = a;
        bad.set(2, 2, -1.0);
        assert_eq!(bad.cholesky(), Err(Error::NotPositiveDefinite));
    }
}
