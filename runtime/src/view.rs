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
        if i >= self.rows || self.cols == 0 {
            return &[];
        }
        let from = i * self.stride;
        // SAFETY: i < rows and cols > 0, so from + cols ≤ (rows − 1)·stride + cols ≤ d.len()
        // (the invariant every constructor checks with `fits`).
        unsafe { self.d.get_unchecked(from..from + self.cols) }
    }

    /// Entry (i, j), or 0 outside the matrix.
    #[inline]
    pub fn at(&self, i: usize, j: usize) -> Real {
        if i >= self.rows || j >= self.cols {
            return 0.0;
        }
        // SAFETY: as in `row`, i·stride + j < (rows − 1)·stride + cols ≤ d.len().
        unsafe { *self.d.get_unchecked(i * self.stride + j) }
    }

    /// The rows in order, each `cols` long.
    #[inline]
    pub fn rows_iter(&self) -> impl Iterator<Item = &'a [Real]> + 'a {
        self.rows_from(0)
    }

    /// Rows first, first + 1, …, each `cols` long.
    #[inline]
    pub fn rows_from(&self, first: usize) -> impl Iterator<Item = &'a [Real]> + 'a {
        let (cols, stride) = (self.cols, self.stride.max(1));
        let rest = self.d.get(first.saturating_mul(stride)..).unwrap_or(&[]);
        rest.chunks(stride)
            .take(self.rows.saturating_sub(first))
            .map(move |r| r.get(..cols).unwrap_or(&[]))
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
        if i >= self.rows || self.cols == 0 {
            return &mut [];
        }
        let from = i * self.stride;
        // SAFETY: as in `MatRef::row`.
        unsafe { self.d.get_unchecked_mut(from..from + self.cols) }
    }

    /// Entry (i, j), or 0 outside the matrix.
    #[inline]
    pub fn at(&self, i: usize, j: usize) -> Real {
        self.as_ref().at(i, j)
    }

    /// Sets entry (i, j); ignored outside the matrix.
    #[inline]
    pub fn set(&mut self, i: usize, j: usize, v: Real) {
        if i < self.rows && j < self.cols {
            // SAFETY: as in `MatRef::at`.
            unsafe { *self.d.get_unchecked_mut(i * self.stride + j) = v }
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
        let n = self.rows * self.cols;
        if self.stride == self.cols && a.stride == a.cols {
            if let (Some(d), Some(s)) = (self.d.get_mut(..n), a.d.get(..n)) {
                d.copy_from_slice(s);
                return Ok(());
            }
        }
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

/// Columns of an output row summed at once by [`mul_into`] and [`mul_tn_into`]: a block of
/// accumulators the compiler keeps in registers.
const BLOCK: usize = 8;

/// out = a · b (overwritten). Entry (i, j) is summed over k in order from 0.0, skipping the
/// terms whose a(i, k) is zero.
pub fn mul_into(a: MatRef, b: MatRef, out: &mut MatMut) -> Result<()> {
    if a.cols != b.rows || out.rows != a.rows || out.cols != b.cols {
        return Err(Error::BadDimensions);
    }
    for i in 0..a.rows {
        let ai = a.row(i);
        for_blocks(out.row_mut(i), |j0, acc| {
            for (k, &x) in ai.iter().enumerate() {
                if x != 0.0 {
                    axpy(acc, x, b, k, j0);
                }
            }
        });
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
        for_blocks(out.row_mut(i), |j0, acc| {
            for (k, ak) in a.rows_iter().enumerate() {
                let x = ak.get(i).copied().unwrap_or(0.0);
                if x != 0.0 {
                    axpy(acc, x, b, k, j0);
                }
            }
        });
    }
    Ok(())
}

/// Fills `row` a block of [`BLOCK`] columns at a time: `sum(j0, acc)` adds the block's terms,
/// starting at column j0, into accumulators that start at 0.0 (kept in registers: they are
/// only ever indexed by constants).
#[inline(always)]
fn for_blocks(row: &mut [Real], mut sum: impl FnMut(usize, &mut [Real; BLOCK])) {
    for (b, chunk) in row.chunks_mut(BLOCK).enumerate() {
        let mut acc = [0.0 as Real; BLOCK];
        sum(b * BLOCK, &mut acc);
        for (l, s) in acc.into_iter().enumerate() {
            if let Some(o) = chunk.get_mut(l) {
                *o = s;
            }
        }
    }
}

/// acc += x · b(k, j0..j0 + BLOCK). Where the storage holds [`BLOCK`] entries from (k, j0) they
/// are all taken, though some may lie beyond the row (those lanes are never stored); otherwise
/// the row's own, padded with zeros.
#[inline(always)]
fn axpy(acc: &mut [Real; BLOCK], x: Real, b: MatRef, k: usize, j0: usize) {
    let from = k.wrapping_mul(b.stride).wrapping_add(j0);
    let wide = b.d.get(from..).and_then(|y| y.get(..BLOCK));
    let y: [Real; BLOCK] = match wide.and_then(|y| <[Real; BLOCK]>::try_from(y).ok()) {
        Some(y) => y,
        None => {
            let mut y = [0.0; BLOCK];
            for (d, s) in y.iter_mut().zip(b.row(k).get(j0..).unwrap_or(&[])) {
                *d = *s;
            }
            y
        }
    };
    for (s, y) in acc.iter_mut().zip(y) {
        *s += x * y;
    }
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
        let (p, best) = pivot_of(a.as_ref(), k);
        if best <= super::tol::LU_PIVOT * scale || scale == 0.0 {
            return Err(Error::Singular);
        }
        a.swap_rows(k, p);
        x.swap_rows(k, p);
        eliminate_below(a, k, |i, f| row_update(x, i, k, f));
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

/// The row p ≥ k whose |a(p, k)| is largest (the first of equals) and that magnitude: the
/// partial pivot of column k.
#[inline]
pub fn pivot_of(a: MatRef, k: usize) -> (usize, Real) {
    let (mut p, mut best) = (k, super::libm::fabs(a.at(k, k)));
    for (i, r) in (k + 1..).zip(a.rows_from(k + 1)) {
        let v = super::libm::fabs(r.get(k).copied().unwrap_or(0.0));
        if v > best {
            (p, best) = (i, v);
        }
    }
    (p, best)
}

/// One step of Gaussian elimination: for every row i > k, with g = a(i, k) / a(k, k) ≠ 0, row i
/// −= g · row k in the columns from k on, then `also(i, g)` (to apply the same step to
/// right-hand sides). The columns before k are left as they are: a factorisation never reads
/// them again.
#[inline]
pub fn eliminate_below(a: &mut MatMut, k: usize, mut also: impl FnMut(usize, Real)) {
    let (stride, cols, rows) = (a.stride, a.cols, a.rows);
    if k >= rows || k >= cols {
        return;
    }
    let split = ((k + 1) * stride).min(a.d.len());
    let (head, tail) = a.d.split_at_mut(split);
    let Some(pivot) = head.get(k * stride + k..k * stride + cols) else {
        return;
    };
    let p0 = pivot.first().copied().unwrap_or(0.0);
    for (off, row) in tail
        .chunks_mut(stride.max(1))
        .take(rows - k - 1)
        .enumerate()
    {
        let Some(r) = row.get_mut(k..cols) else {
            continue;
        };
        let g = r.first().copied().unwrap_or(0.0) / p0;
        if g == 0.0 {
            continue;
        }
        for (t, s) in r.iter_mut().zip(pivot) {
            *t -= g * s;
        }
        also(k + 1 + off, g);
    }
}

/// Row `target` −= f · row `source` (distinct rows).
fn row_update(m: &mut MatMut, target: usize, source: usize, f: Real) {
    row_update_from(m, target, source, f, 0);
}

/// Row `target` −= f · row `source` in the columns from `from` on (distinct rows): the
/// elimination step of a factorisation.
#[inline]
pub fn row_update_from(m: &mut MatMut, target: usize, source: usize, f: Real, from: usize) {
    let (stride, cols) = (m.stride, m.cols);
    if target == source || target >= m.rows || source >= m.rows || from >= cols {
        return;
    }
    let (lo, hi) = (target.min(source), target.max(source));
    let (head, tail) = m.d.split_at_mut(hi.wrapping_mul(stride).min(m.d.len()));
    let low = head
        .get_mut(lo.wrapping_mul(stride).wrapping_add(from)..)
        .and_then(|r| r.get_mut(..cols - from));
    let (Some(low), Some(high)) = (low, tail.get_mut(from..cols)) else {
        return;
    };
    let (t, s) = if target < source {
        (low, &*high)
    } else {
        (high, &*low)
    };
    for (t, s) in t.iter_mut().zip(s) {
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
        MatMut::new(rows, cols, cols, self.vec(n)?)
    }

    /// A zeroed vector of n entries.
    pub fn vec(&mut self, n: usize) -> Result<&'a mut [Real]> {
        let free = core::mem::take(&mut self.free);
        if n > free.len() {
            self.free = free;
            return Err(Error::BadDimensions);
        }
        let (mine, rest) = free.split_at_mut(n);
        self.free = rest;
        mine.fill(0.0);
        Ok(mine)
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
