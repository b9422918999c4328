//! Matrices in borrowed storage, sized by the problem rather than a capacity: [`MatRef`] and
//! [`MatMut`] are an `rows × cols` window (row-major, with a row stride) onto a slice, and
//! [`Work`] hands out zeroed matrices of exactly the size asked from one caller-provided buffer,
//! so a routine's temporaries are as large as its problem and live where the caller put them
//! (a controller keeps its redesign's workspace; icc's offline design passes its own). The
//! routines here write into the storage they are given (`_into`, `_in_place`); nothing large is
//! returned by value.
//!
//! Invariant: a view's `rows × cols` entries lie inside its slice (every constructor checks),
//! and every access goes through `get`, row slices or iterators, so no access can panic (the
//! no-panic check of `compiler/tests/portable.rs`).

use super::Real;
use super::{Error, Result};

/// Whether an `rows × cols` window with row stride `stride` fits in `len` entries.
fn fits(rows: usize, cols: usize, stride: usize, len: usize) -> bool {
    cols <= stride
        && (rows == 0
            || cols == 0
            || (rows - 1)
                .checked_mul(stride)
                .and_then(|s| s.checked_add(cols))
                .is_some_and(|end| end <= len))
}

/// A read-only `rows × cols` matrix: entry (i, j) is `d[i·stride + j]`.
#[derive(Clone, Copy, Debug)]
pub struct MatRef<'a> {
    rows: usize,
    cols: usize,
    stride: usize,
    d: &'a [Real],
}

/// A writable `rows × cols` matrix: entry (i, j) is `d[i·stride + j]`.
#[derive(Debug)]
pub struct MatMut<'a> {
    rows: usize,
    cols: usize,
    stride: usize,
    d: &'a mut [Real],
}

impl<'a> MatRef<'a> {
    /// The window, or `BadDimensions` if it does not fit in `d`.
    pub fn new(rows: usize, cols: usize, stride: usize, d: &'a [Real]) -> Result<Self> {
        if !fits(rows, cols, stride, d.len()) {
            return Err(Error::BadDimensions);
        }
        Ok(MatRef {
            rows,
            cols,
            stride,
            d,
        })
    }

    /// The window, or an empty matrix if it does not fit (for storage known to hold it).
    pub fn clamped(rows: usize, cols: usize, stride: usize, d: &'a [Real]) -> Self {
        Self::new(rows, cols, stride, d).unwrap_or(MatRef {
            rows: 0,
            cols: 0,
            stride: 0,
            d,
        })
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Row i (empty outside the matrix).
    #[inline]
    pub fn row(&self, i: usize) -> &'a [Real] {
        if i >= self.rows {
            return &[];
        }
        let from = i.wrapping_mul(self.stride);
        self.d
            .get(from..)
            .and_then(|r| r.get(..self.cols))
            .unwrap_or(&[])
    }

    /// Entry (i, j), or 0 outside the matrix.
    #[inline]
    pub fn at(&self, i: usize, j: usize) -> Real {
        self.row(i).get(j).copied().unwrap_or(0.0)
    }

    /// The `r × c` block at (r0, c0), without copying.
    pub fn block(&self, r0: usize, c0: usize, r: usize, c: usize) -> Result<MatRef<'a>> {
        let inside =
            |at: usize, len: usize, within: usize| at.checked_add(len).is_some_and(|e| e <= within);
        if !inside(r0, r, self.rows) || !inside(c0, c, self.cols) {
            return Err(Error::BadDimensions);
        }
        let from = r0.wrapping_mul(self.stride).wrapping_add(c0);
        MatRef::new(r, c, self.stride, self.d.get(from..).unwrap_or(&[]))
    }

    /// The 1-norm (largest column sum).
    pub fn norm1(&self) -> Real {
        let mut best = 0.0 as Real;
        for j in 0..self.cols {
            let mut s = 0.0;
            for i in 0..self.rows {
                s += super::libm::fabs(self.at(i, j));
            }
            best = best.max(s);
        }
        best
    }

    /// The largest absolute entry.
    pub fn max_abs(&self) -> Real {
        let mut best = 0.0 as Real;
        for i in 0..self.rows {
            for v in self.row(i) {
                best = best.max(super::libm::fabs(*v));
            }
        }
        best
    }

    /// Whether every entry is finite.
    pub fn is_finite(&self) -> bool {
        (0..self.rows).all(|i| self.row(i).iter().all(|v| v.is_finite()))
    }
}

impl<'a> MatMut<'a> {
    /// The window, or `BadDimensions` if it does not fit in `d`.
    pub fn new(rows: usize, cols: usize, stride: usize, d: &'a mut [Real]) -> Result<Self> {
        if !fits(rows, cols, stride, d.len()) {
            return Err(Error::BadDimensions);
        }
        Ok(MatMut {
            rows,
            cols,
            stride,
            d,
        })
    }

    /// The window, or an empty matrix if it does not fit (for storage known to hold it).
    pub fn clamped(rows: usize, cols: usize, stride: usize, d: &'a mut [Real]) -> Self {
        let (rows, cols) = if fits(rows, cols, stride, d.len()) {
            (rows, cols)
        } else {
            (0, 0)
        };
        MatMut {
            rows,
            cols,
            stride,
            d,
        }
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// The same matrix, read-only.
    pub fn as_ref(&self) -> MatRef<'_> {
        MatRef {
            rows: self.rows,
            cols: self.cols,
            stride: self.stride,
            d: self.d,
        }
    }

    /// The same matrix, borrowed for a shorter time.
    pub fn rb(&mut self) -> MatMut<'_> {
        MatMut {
            rows: self.rows,
            cols: self.cols,
            stride: self.stride,
            d: self.d,
        }
    }

    /// Row i, writable (empty outside the matrix).
    #[inline]
    pub fn row_mut(&mut self, i: usize) -> &mut [Real] {
        if i >= self.rows {
            return &mut [];
        }
        let (from, cols) = (i.wrapping_mul(self.stride), self.cols);
        self.d
            .get_mut(from..)
            .and_then(|r| r.get_mut(..cols))
            .unwrap_or(&mut [])
    }

    /// Entry (i, j), or 0 outside the matrix.
    #[inline]
    pub fn at(&self, i: usize, j: usize) -> Real {
        self.as_ref().at(i, j)
    }

    /// Sets entry (i, j); ignored outside the matrix.
    #[inline]
    pub fn set(&mut self, i: usize, j: usize, v: Real) {
        if let Some(e) = self.row_mut(i).get_mut(j) {
            *e = v;
        }
    }

    /// The `r × c` block at (r0, c0), writable, without copying.
    pub fn block_mut(&mut self, r0: usize, c0: usize, r: usize, c: usize) -> Result<MatMut<'_>> {
        let inside =
            |at: usize, len: usize, within: usize| at.checked_add(len).is_some_and(|e| e <= within);
        if !inside(r0, r, self.rows) || !inside(c0, c, self.cols) {
            return Err(Error::BadDimensions);
        }
        let from = r0.wrapping_mul(self.stride).wrapping_add(c0);
        let stride = self.stride;
        MatMut::new(r, c, stride, self.d.get_mut(from..).unwrap_or(&mut []))
    }

    /// Every entry set to `v`.
    pub fn fill(&mut self, v: Real) {
        for i in 0..self.rows {
            self.row_mut(i).fill(v);
        }
    }

    /// The identity (of a square matrix; ones on the diagonal of any).
    pub fn set_identity(&mut self) {
        for i in 0..self.rows {
            let row = self.row_mut(i);
            row.fill(0.0);
            if let Some(e) = row.get_mut(i) {
                *e = 1.0;
            }
        }
    }

    /// self = a (same dimensions, or `BadDimensions`).
    pub fn copy_from(&mut self, a: MatRef) -> Result<()> {
        same(self, &a)?;
        for i in 0..self.rows {
            for (d, v) in self.row_mut(i).iter_mut().zip(a.row(i)) {
                *d = *v;
            }
        }
        Ok(())
    }

    /// self ← f(self, a) entry by entry (same dimensions, or `BadDimensions`).
    fn zip_with(&mut self, a: MatRef, f: impl Fn(Real, Real) -> Real) -> Result<()> {
        same(self, &a)?;
        for i in 0..self.rows {
            for (s, x) in self.row_mut(i).iter_mut().zip(a.row(i)) {
                *s = f(*s, *x);
            }
        }
        Ok(())
    }

    /// self += a.
    pub fn add(&mut self, a: MatRef) -> Result<()> {
        self.zip_with(a, |s, x| s + x)
    }

    /// self −= a.
    pub fn sub(&mut self, a: MatRef) -> Result<()> {
        self.zip_with(a, |s, x| s - x)
    }

    /// self += k · a.
    pub fn add_scaled(&mut self, k: Real, a: MatRef) -> Result<()> {
        self.zip_with(a, |s, x| s + k * x)
    }

    /// self *= k.
    pub fn scale(&mut self, k: Real) {
        for i in 0..self.rows {
            for v in self.row_mut(i) {
                *v *= k;
            }
        }
    }

    /// self ← (self + selfᵀ)/2 (the square part).
    pub fn symmetrize(&mut self) {
        for i in 0..self.rows.min(self.cols) {
            for j in 0..i {
                let m = 0.5 * (self.at(i, j) + self.at(j, i));
                self.set(i, j, m);
                self.set(j, i, m);
            }
        }
    }

    /// Swaps rows i and j (nothing for i = j or outside).
    pub fn swap_rows(&mut self, i: usize, j: usize) {
        let (lo, hi) = (i.min(j), i.max(j));
        if lo == hi || hi >= self.rows {
            return;
        }
        let (stride, cols) = (self.stride, self.cols);
        let (head, tail) = self
            .d
            .split_at_mut(hi.wrapping_mul(stride).min(self.d.len()));
        let a = head
            .get_mut(lo.wrapping_mul(stride)..)
            .and_then(|r| r.get_mut(..cols));
        if let (Some(a), Some(b)) = (a, tail.get_mut(..cols)) {
            a.swap_with_slice(b);
        }
    }
}

/// `BadDimensions` unless `a` and `b` have the same dimensions.
fn same(a: &MatMut, b: &MatRef) -> Result<()> {
    if a.rows != b.rows || a.cols != b.cols {
        return Err(Error::BadDimensions);
    }
    Ok(())
}

/// out = a · b (overwritten).
pub fn mul_into(a: MatRef, b: MatRef, out: &mut MatMut) -> Result<()> {
    if a.cols != b.rows || out.rows != a.rows || out.cols != b.cols {
        return Err(Error::BadDimensions);
    }
    for i in 0..a.rows {
        let row = out.row_mut(i);
        row.fill(0.0);
        for (k, &x) in a.row(i).iter().enumerate() {
            if x == 0.0 {
                continue;
            }
            for (o, y) in row.iter_mut().zip(b.row(k)) {
                *o += x * y;
            }
        }
    }
    Ok(())
}

/// out = aᵀ · b (overwritten): the same sums, in the same order, as forming aᵀ and then
/// [`mul_into`].
pub fn mul_tn_into(a: MatRef, b: MatRef, out: &mut MatMut) -> Result<()> {
    if a.rows != b.rows || out.rows != a.cols || out.cols != b.cols {
        return Err(Error::BadDimensions);
    }
    for i in 0..a.cols {
        let row = out.row_mut(i);
        row.fill(0.0);
        for k in 0..a.rows {
            let x = a.at(k, i);
            if x == 0.0 {
                continue;
            }
            for (o, y) in row.iter_mut().zip(b.row(k)) {
                *o += x * y;
            }
        }
    }
    Ok(())
}

/// out = aᵀ.
pub fn transpose_into(a: MatRef, out: &mut MatMut) -> Result<()> {
    if out.rows != a.cols || out.cols != a.rows {
        return Err(Error::BadDimensions);
    }
    for i in 0..a.rows {
        for (j, &v) in a.row(i).iter().enumerate() {
            out.set(j, i, v);
        }
    }
    Ok(())
}

/// Solves a · X = x for X by LU with partial pivoting, in place: `a` is destroyed and `x` (the
/// right-hand sides) becomes the solution. `Singular` if a pivot is below `tol::LU_PIVOT` of
/// a's largest entry.
pub fn solve_in_place(a: &mut MatMut, x: &mut MatMut) -> Result<()> {
    let n = a.rows;
    if a.cols != n || x.rows != n {
        return Err(Error::BadDimensions);
    }
    let scale = a.as_ref().max_abs();
    if !scale.is_finite() || !x.as_ref().is_finite() {
        return Err(Error::NonFinite);
    }
    for k in 0..n {
        let (mut p, mut best) = (k, super::libm::fabs(a.at(k, k)));
        for i in k + 1..n {
            if super::libm::fabs(a.at(i, k)) > best {
                (p, best) = (i, super::libm::fabs(a.at(i, k)));
            }
        }
        if super::libm::fabs(a.at(p, k)) <= super::tol::LU_PIVOT * scale || scale == 0.0 {
            return Err(Error::Singular);
        }
        a.swap_rows(k, p);
        x.swap_rows(k, p);
        let pivot = a.at(k, k);
        for i in k + 1..n {
            let f = a.at(i, k) / pivot;
            if f == 0.0 {
                continue;
            }
            row_update(a, i, k, f);
            row_update(x, i, k, f);
        }
    }
    for k in (0..n).rev() {
        for i in k + 1..n {
            let f = a.at(k, i);
            row_update(x, k, i, f);
        }
        let inv = 1.0 / a.at(k, k);
        for v in x.row_mut(k) {
            *v *= inv;
        }
    }
    if x.as_ref().is_finite() {
        Ok(())
    } else {
        Err(Error::NonFinite)
    }
}

/// Row `target` −= f · row `source` (distinct rows).
fn row_update(m: &mut MatMut, target: usize, source: usize, f: Real) {
    row_update_from(m, target, source, f, 0);
}

/// Row `target` −= f · row `source` in the columns from `from` on (distinct rows): the
/// elimination step of a factorisation.
pub fn row_update_from(m: &mut MatMut, target: usize, source: usize, f: Real, from: usize) {
    let (stride, cols) = (m.stride, m.cols);
    if target == source || target >= m.rows || source >= m.rows {
        return;
    }
    let (lo, hi) = (target.min(source), target.max(source));
    let (head, tail) = m.d.split_at_mut(hi.wrapping_mul(stride).min(m.d.len()));
    let low = head
        .get_mut(lo.wrapping_mul(stride)..)
        .and_then(|r| r.get_mut(..cols));
    let (Some(low), Some(high)) = (low, tail.get_mut(..cols)) else {
        return;
    };
    let (t, s) = if target < source {
        (low, &*high)
    } else {
        (high, &*low)
    };
    for (t, s) in t.iter_mut().zip(s).skip(from) {
        *t -= f * s;
    }
}

/// The lower Cholesky factor of `a`, in place (the strict upper triangle set to zero);
/// `NotPositiveDefinite` if a pivot is ≤ 0, `NonFinite` if one is NaN.
pub fn cholesky_in_place(a: &mut MatMut) -> Result<()> {
    let n = a.rows;
    if a.cols != n {
        return Err(Error::BadDimensions);
    }
    for j in 0..n {
        let mut s = a.at(j, j);
        for k in 0..j {
            s -= a.at(j, k) * a.at(j, k);
        }
        if s.is_nan() {
            return Err(Error::NonFinite);
        }
        if s <= 0.0 {
            return Err(Error::NotPositiveDefinite);
        }
        let r = super::math::sqrt(s);
        a.set(j, j, r);
        for i in j + 1..n {
            let mut t = a.at(i, j);
            for k in 0..j {
                t -= a.at(i, k) * a.at(j, k);
            }
            a.set(i, j, t / r);
        }
        for k in j + 1..n {
            a.set(j, k, 0.0);
        }
    }
    if a.as_ref().is_finite() {
        Ok(())
    } else {
        Err(Error::NonFinite)
    }
}

/// A workspace: matrices of exactly the size asked, cut from one caller-provided buffer. A
/// routine takes a `Work` by value and allocates from it; a callee gets [`Work::share`], whose
/// matrices are the callee's own and whose space is free again when it returns. Running out is
/// `BadDimensions` (the workspace is a capacity like any other), never a panic.
#[derive(Debug)]
pub struct Work<'a> {
    free: &'a mut [Real],
}

impl<'a> Work<'a> {
    /// A workspace over `buf`.
    pub fn new(buf: &'a mut [Real]) -> Self {
        Work { free: buf }
    }

    /// Entries still free.
    pub fn len(&self) -> usize {
        self.free.len()
    }

    /// Whether nothing is free.
    pub fn is_empty(&self) -> bool {
        self.free.is_empty()
    }

    /// A zeroed `rows × cols` matrix (row stride `cols`).
    pub fn mat(&mut self, rows: usize, cols: usize) -> Result<MatMut<'a>> {
        let n = rows.checked_mul(cols).ok_or(Error::BadDimensions)?;
        let free = core::mem::take(&mut self.free);
        if n > free.len() {
            self.free = free;
            return Err(Error::BadDimensions);
        }
        let (mine, rest) = free.split_at_mut(n);
        self.free = rest;
        mine.fill(0.0);
        MatMut::new(rows, cols, cols, mine)
    }

    /// A copy of `a` in the workspace.
    pub fn copy(&mut self, a: MatRef) -> Result<MatMut<'a>> {
        let mut m = self.mat(a.rows, a.cols)?;
        m.copy_from(a)?;
        Ok(m)
    }

    /// The rest of the workspace, for a callee.
    pub fn share(&mut self) -> Work<'_> {
        Work { free: self.free }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_that_do_not_fit_are_refused_and_blocks_view_in_place() {
        let d = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        assert!(MatRef::new(2, 3, 3, &d).is_ok());
        assert_eq!(
            MatRef::new(3, 3, 3, &d).map(|_| ()),
            Err(Error::BadDimensions)
        );
        assert_eq!(
            MatRef::new(2, 4, 3, &d).map(|_| ()),
            Err(Error::BadDimensions)
        );
        let m = MatRef::new(2, 3, 3, &d).unwrap();
        let b = m.block(0, 1, 2, 2).unwrap();
        assert_eq!((b.at(0, 0), b.at(1, 1), b.at(2, 0)), (2.0, 6.0, 0.0));
        assert!(m.block(1, 2, 2, 1).is_err());
    }

    #[test]
    fn a_workspace_hands_out_exact_zeroed_matrices_and_refuses_beyond_it() {
        let mut buf = [7.0; 10];
        let mut w = Work::new(&mut buf);
        let a = w.mat(2, 3).unwrap();
        assert_eq!(a.as_ref().max_abs(), 0.0);
        assert_eq!(w.len(), 4);
        {
            let mut inner = w.share();
            assert!(inner.mat(2, 2).is_ok());
            assert_eq!(inner.mat(1, 1).map(|_| ()), Err(Error::BadDimensions));
        }
        assert_eq!(w.len(), 4, "a callee's matrices are free again");
    }

    #[test]
    fn solve_recovers_a_known_solution_and_refuses_singular() {
        let mut buf = [0.0; 64];
        let mut w = Work::new(&mut buf);
        let mut a = w.mat(3, 3).unwrap();
        let mut x = w.mat(3, 1).unwrap();
        for i in 0..3 {
            for j in 0..3 {
                a.set(
                    i,
                    j,
                    if i == j {
                        4.0
                    } else {
                        1.0 / (1 + i + j) as Real
                    },
                );
            }
        }
        let want = [1.0, -2.0, 0.5];
        for i in 0..3 {
            let s: Real = (0..3).map(|j| a.at(i, j) * want[j]).sum();
            x.set(i, 0, s);
        }
        solve_in_place(&mut a, &mut x).unwrap();
        for (i, w) in want.iter().enumerate() {
            assert!((x.at(i, 0) - w).abs() < 1e-12);
        }
        let mut s = w.mat(2, 2).unwrap();
        let mut r = w.mat(2, 1).unwrap();
        assert_eq!(solve_in_place(&mut s, &mut r), Err(Error::Singular));
    }
}
