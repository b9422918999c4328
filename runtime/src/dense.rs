//! A small dense matrix with fixed capacity `S×S` and runtime size, for the design routines that
//! run at events (their block sizes, such as 2n or n + n_h, are not expressible as const generics).
//! Invariants: `rows ≤ S` and `cols ≤ S`, enforced by every constructor, so loops over `rows` and
//! `cols` stay in bounds; and every entry outside `rows × cols` is zero (constructors start from
//! zeros and every operation writes only inside), so a product may run its inner loop over the
//! whole capacity, a fixed trip count the compiler vectorises.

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

    /// self · o.
    pub fn mul(&self, o: &Self) -> Result<Self> {
        if self.cols != o.rows {
            return Err(Error::BadDimensions);
        }
        let mut out = Self::zeros(self.rows, o.cols)?;
        let (rows, cols) = self.dims();
        for i in 0..rows {
            for k in 0..cols {
                let a = self.d[i][k];
                if a == 0.0 {
                    continue;
                }
                // Columns ≥ o.cols of o are zero (the invariant), so this leaves them zero in out.
                for j in 0..S {
                    out.d[i][j] += a * o.d[k][j];
                }
            }
        }
        Ok(out)
    }

    fn zip(&self, o: &Self, f: impl Fn(Real, Real) -> Real) -> Result<Self> {
        if self.rows != o.rows || self.cols != o.cols {
            return Err(Error::BadDimensions);
        }
        Self::from_fn(self.rows, self.cols, |i, j| f(self.at(i, j), o.at(i, j)))
    }

    /// self + o.
    pub fn add(&self, o: &Self) -> Result<Self> {
        self.zip(o, |a, b| a + b)
    }

    /// self − o.
    pub fn sub(&self, o: &Self) -> Result<Self> {
        self.zip(o, |a, b| a - b)
    }

    /// self += k · o, in place.
    pub fn add_scaled(&mut self, k: Real, o: &Self) -> Result<()> {
        if self.rows != o.rows || self.cols != o.cols {
            return Err(Error::BadDimensions);
        }
        let (rows, cols) = self.dims();
        for i in 0..rows {
            for j in 0..cols {
                self.d[i][j] += k * o.d[i][j];
            }
        }
        Ok(())
    }

    /// k · self.
    pub fn scale(&self, k: Real) -> Self {
        let mut out = *self;
        let (rows, cols) = self.dims();
        for i in 0..rows {
            for j in 0..cols {
                out.d[i][j] *= k;
            }
        }
        out
    }

    /// selfᵀ.
    pub fn transpose(&self) -> Self {
        let mut out = Mat {
            rows: self.cols,
            cols: self.rows,
            d: [[0.0; S]; S],
        };
        let (rows, cols) = self.dims();
        for i in 0..rows {
            for j in 0..cols {
                out.d[j][i] = self.d[i][j];
            }
        }
        out
    }

    /// (self + selfᵀ)/2.
    pub fn symmetrize(&self) -> Self {
        let mut out = *self;
        let (rows, cols) = self.dims();
        for i in 0..rows.min(cols) {
            for j in 0..i {
                let m = 0.5 * (self.d[i][j] + self.d[j][i]);
                out.d[i][j] = m;
                out.d[j][i] = m;
            }
        }
        out
    }

    /// The `r × c` block at (r0, c0).
    pub fn block(&self, r0: usize, c0: usize, r: usize, c: usize) -> Result<Self> {
        let fits =
            |at: usize, len: usize, within: usize| at.checked_add(len).is_some_and(|e| e <= within);
        if !fits(r0, r, self.rows) || !fits(c0, c, self.cols) {
            return Err(Error::BadDimensions);
        }
        Self::from_fn(r, c, |i, j| self.at(r0 + i, c0 + j))
    }

    /// Writes `b` at (r0, c0).
    pub fn set_block(&mut self, r0: usize, c0: usize, b: &Self) -> Result<()> {
        let fits =
            |at: usize, len: usize, within: usize| at.checked_add(len).is_some_and(|e| e <= within);
        if !fits(r0, b.rows, self.rows) || !fits(c0, b.cols, self.cols) {
            return Err(Error::BadDimensions);
        }
        let (rows, cols) = b.dims();
        for i in 0..rows {
            for j in 0..cols {
                self.set(r0 + i, c0 + j, b.d[i][j]);
            }
        }
        Ok(())
    }

    /// The 1-norm (largest column sum).
    pub fn norm1(&self) -> Real {
        let mut best = 0.0 as Real;
        let (rows, cols) = self.dims();
        for j in 0..cols {
            let mut s = 0.0;
            for i in 0..rows {
                s += super::libm::fabs(self.d[i][j]);
            }
            best = best.max(s);
        }
        best
    }

    /// The largest absolute entry.
    pub fn max_abs(&self) -> Real {
        let mut best = 0.0 as Real;
        let (rows, cols) = self.dims();
        for i in 0..rows {
            for j in 0..cols {
                best = best.max(super::libm::fabs(self.d[i][j]));
            }
        }
        best
    }

    /// Whether every entry is finite.
    pub fn is_finite(&self) -> bool {
        let (rows, cols) = self.dims();
        (0..rows).all(|i| (0..cols).all(|j| self.d[i][j].is_finite()))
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
        let n = self.rows.min(S);
        if self.cols != self.rows || b.rows != self.rows {
            return Err(Error::BadDimensions);
        }
        let (mut a, mut x) = (*self, *b);
        let scale = self.max_abs();
        if !scale.is_finite() || !b.is_finite() {
            return Err(Error::NonFinite);
        }
        for k in 0..n {
            let (mut p, mut best) = (k, super::libm::fabs(a.d[k][k]));
            for i in k + 1..n {
                if super::libm::fabs(a.d[i][k]) > best {
                    (p, best) = (i, super::libm::fabs(a.d[i][k]));
                }
            }
            let p = p.min(n - 1);
            if super::libm::fabs(a.d[p][k]) <= super::tol::LU_PIVOT * scale || scale == 0.0 {
                return Err(Error::Singular);
            }
            swap_rows(&mut a.d, k, p);
            swap_rows(&mut x.d, k, p);
            for i in k + 1..n {
                let f = a.d[i][k] / a.d[k][k];
                if f == 0.0 {
                    continue;
                }
                // Whole rows: the padding is zero (the invariant) and stays zero.
                for j in 0..S {
                    a.d[i][j] -= f * a.d[k][j];
                    x.d[i][j] -= f * x.d[k][j];
                }
            }
        }
        for k in (0..n).rev() {
            for i in k + 1..n {
                let f = a.d[k][i];
                for j in 0..S {
                    x.d[k][j] -= f * x.d[i][j];
                }
            }
            let inv = 1.0 / a.d[k][k];
            for j in 0..S {
                x.d[k][j] *= inv;
            }
        }
        x.finite()
    }

    /// self⁻¹.
    pub fn inverse(&self) -> Result<Self> {
        self.solve(&Self::identity(self.rows)?)
    }

    /// The lower Cholesky factor L with L Lᵀ = self; `NotPositiveDefinite` if a pivot is ≤ 0.
    pub fn cholesky(&self) -> Result<Self> {
        let n = self.rows.min(S);
        if self.cols != self.rows {
            return Err(Error::BadDimensions);
        }
        let mut l = Self::zeros(n, n)?;
        for j in 0..n {
            let mut s = self.d[j][j];
            for k in 0..j {
                s -= l.d[j][k] * l.d[j][k];
            }
            if s.is_nan() {
                return Err(Error::NonFinite);
            }
            if s <= 0.0 {
                return Err(Error::NotPositiveDefinite);
            }
            let r = super::math::sqrt(s);
            l.d[j][j] = r;
            for i in j + 1..n {
                let mut t = self.d[i][j];
                for k in 0..j {
                    t -= l.d[i][k] * l.d[j][k];
                }
                l.d[i][j] = t / r;
            }
        }
        l.finite()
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
