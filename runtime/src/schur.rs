//! The stabilising solution of the continuous algebraic Riccati equation by the ordered Schur
//! method (Laub 1979), in complex arithmetic: the Hamiltonian H = [[A, −G], [−Q, −Aᵀ]] is reduced
//! to Hessenberg form by Householder reflections and to complex Schur form T = Zᴴ H Z by the
//! shifted QR iteration (Wilkinson shifts, Givens rotations); the eigenvalues in the open left
//! half plane are moved to the top by swapping adjacent diagonal entries (each swap one Givens
//! rotation, as LAPACK's `ztrexc`), and the first n Schur vectors [U₁; U₂] span the stable
//! invariant subspace, so P = U₂ U₁⁻¹. Unlike the sign function this does not slow down or stall
//! when eigenvalues come close to the imaginary axis: it only needs their real parts' signs,
//! which the QR iteration resolves to about ε‖H‖.
//!
//! It is the fallback of [`super::care::care`], used when the sign function fails. Storage is
//! two S × S complex arrays (S the capacity, at least 2n); every iteration is capped.

use super::dense::Mat;
use super::view::{MatMut, MatRef};
use super::Real;
use super::{Error, Result};

/// A complex number (the runtime has no complex type of its own).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Cx {
    re: Real,
    im: Real,
}

impl Cx {
    const ZERO: Cx = Cx { re: 0.0, im: 0.0 };
    fn new(re: Real, im: Real) -> Cx {
        Cx { re, im }
    }
    fn abs(self) -> Real {
        super::libm::hypot(self.re, self.im)
    }
    fn conj(self) -> Cx {
        Cx::new(self.re, -self.im)
    }
    fn add(self, o: Cx) -> Cx {
        Cx::new(self.re + o.re, self.im + o.im)
    }
    fn sub(self, o: Cx) -> Cx {
        Cx::new(self.re - o.re, self.im - o.im)
    }
    fn mul(self, o: Cx) -> Cx {
        Cx::new(
            self.re * o.re - self.im * o.im,
            self.re * o.im + self.im * o.re,
        )
    }
    fn scale(self, k: Real) -> Cx {
        Cx::new(self.re * k, self.im * k)
    }
    /// self / o by Smith's method (no overflow for large |o|).
    fn div(self, o: Cx) -> Cx {
        if super::libm::fabs(o.re) >= super::libm::fabs(o.im) {
            let r = o.im / o.re;
            let d = o.re + o.im * r;
            Cx::new((self.re + self.im * r) / d, (self.im - self.re * r) / d)
        } else {
            let r = o.re / o.im;
            let d = o.re * r + o.im;
            Cx::new((self.re * r + self.im) / d, (self.im * r - self.re) / d)
        }
    }
    fn sqrt(self) -> Cx {
        let m = self.abs();
        let re = super::math::sqrt(0.5 * (m + self.re).max(0.0));
        let im = super::math::sqrt(0.5 * (m - self.re).max(0.0));
        Cx::new(re, if self.im < 0.0 { -im } else { im })
    }
}

/// A plane rotation [c, s; −s̄, c] (c real) with [c, s; −s̄, c] [f; g] = [r; 0].
fn givens(f: Cx, g: Cx) -> (Real, Cx) {
    let (af, ag) = (f.abs(), g.abs());
    if ag == 0.0 {
        return (1.0, Cx::ZERO);
    }
    if af == 0.0 {
        return (0.0, g.conj().scale(1.0 / ag));
    }
    let norm = super::libm::hypot(af, ag);
    (af / norm, f.scale(1.0 / af).mul(g.conj()).scale(1.0 / norm))
}

/// Rows `i`, `i + 1` of `m`, columns `cols`, times the rotation from the left.
fn rotate_rows<const S: usize>(
    m: &mut [[Cx; S]; S],
    i: usize,
    (c, s): (Real, Cx),
    cols: core::ops::Range<usize>,
) {
    if i + 1 >= S {
        return;
    }
    for j in cols.start..cols.end.min(S) {
        let (x, y) = (m[i][j], m[i + 1][j]);
        m[i][j] = x.scale(c).add(s.mul(y));
        m[i + 1][j] = y.scale(c).sub(s.conj().mul(x));
    }
}

/// Columns `j`, `j + 1` of `m`, rows `rows`, times the rotation's conjugate transpose from the
/// right (so that a similarity G M Gᴴ is completed).
fn rotate_cols<const S: usize>(
    m: &mut [[Cx; S]; S],
    j: usize,
    (c, s): (Real, Cx),
    rows: core::ops::Range<usize>,
) {
    if j + 1 >= S {
        return;
    }
    for row in m.iter_mut().take(rows.end).skip(rows.start) {
        let (x, y) = (row[j], row[j + 1]);
        row[j] = x.scale(c).add(s.conj().mul(y));
        row[j + 1] = y.scale(c).sub(s.mul(x));
    }
}

/// Entry (i, j) of a work array, zero outside it: for indices the compiler cannot bound
/// (window ends, offsets), so that no bounds check remains (they are always inside).
#[inline(always)]
fn entry<const S: usize>(m: &[[Cx; S]; S], i: usize, j: usize) -> Cx {
    m.get(i).and_then(|r| r.get(j)).copied().unwrap_or(Cx::ZERO)
}

/// Σ_{j = from}^{to − 1} row[j].re · v[j], in that order.
#[inline(always)]
fn dot_tail<const S: usize>(row: &[Cx; S], v: &[Real; S], from: usize, to: usize) -> Real {
    row.iter()
        .zip(v.iter())
        .take(to)
        .skip(from)
        .map(|(r, x)| r.re * x)
        .sum()
}

/// Most QR iterations per eigenvalue.
const ITERATIONS_PER_EIGENVALUE: usize = 60;

/// Brings `t` (real, in the complex arrays) to upper Hessenberg form by Householder
/// reflections, accumulating them into `z`.
fn hessenberg<const S: usize>(t: &mut [[Cx; S]; S], z: &mut [[Cx; S]; S], n: usize) {
    // A no-op (n ≤ S), so that the indices below are provably inside the arrays.
    let n = n.min(S);
    for k in 0..n.saturating_sub(2) {
        let alpha = super::libm::sqrt(
            t.iter()
                .take(n)
                .skip(k + 1)
                .map(|r| r[k].re * r[k].re)
                .sum::<Real>(),
        );
        if alpha == 0.0 {
            continue;
        }
        let mut v = [0.0 as Real; S];
        let x0 = entry(t, k + 1, k).re;
        let a = if x0 > 0.0 { -alpha } else { alpha };
        for i in k + 1..n {
            v[i] = t[i][k].re;
        }
        if let Some(v1) = v.get_mut(k + 1) {
            *v1 -= a;
        }
        // Iterators rather than ranges of indices: the same sums, with no bounds checks.
        let vv: Real = v.iter().take(n).skip(k + 1).map(|x| x * x).sum();
        if vv == 0.0 {
            continue;
        }
        // T ← (I − 2vvᵀ/vᵀv) T (I − 2vvᵀ/vᵀv), Z ← Z (I − 2vvᵀ/vᵀv).
        for j in 0..n {
            let d: Real = v
                .iter()
                .zip(t.iter())
                .take(n)
                .skip(k + 1)
                .map(|(vi, ti)| vi * ti[j].re)
                .sum::<Real>()
                * 2.0
                / vv;
            for i in k + 1..n {
                t[i][j].re -= d * v[i];
            }
        }
        for row in t.iter_mut().take(n) {
            let d: Real = dot_tail(row, &v, k + 1, n) * 2.0 / vv;
            for j in k + 1..n {
                row[j].re -= d * v[j];
            }
        }
        for row in z.iter_mut().take(n) {
            let d: Real = dot_tail(row, &v, k + 1, n) * 2.0 / vv;
            for j in k + 1..n {
                row[j].re -= d * v[j];
            }
        }
        for row in t.iter_mut().take(n).skip(k + 2) {
            row[k] = Cx::ZERO;
        }
    }
}

/// The Wilkinson shift of the window ending at `hi`: the eigenvalue of the trailing 2 × 2 block
/// closer to its last entry; an exceptional shift every tenth iteration without deflation
/// (`since`).
fn shift<const S: usize>(t: &[[Cx; S]; S], hi: usize, since: usize) -> Cx {
    let (a, b, c, d) = (
        entry(t, hi - 2, hi - 2),
        entry(t, hi - 2, hi - 1),
        entry(t, hi - 1, hi - 2),
        entry(t, hi - 1, hi - 1),
    );
    if since.is_multiple_of(10) {
        d.add(Cx::new(0.75 * c.abs(), 0.0))
    } else {
        let half = a.sub(d).scale(0.5);
        let disc = half.mul(half).add(b.mul(c)).sqrt();
        let (l1, l2) = (d.add(half).add(disc), d.add(half).sub(disc));
        if l1.sub(d).abs() < l2.sub(d).abs() {
            l1
        } else {
            l2
        }
    }
}

/// One shifted QR step on the window [lo, hi) of `t` by Givens rotations, accumulated into `z`.
fn qr_step<const S: usize>(
    t: &mut [[Cx; S]; S],
    z: &mut [[Cx; S]; S],
    lo: usize,
    hi: usize,
    n: usize,
    mu: Cx,
) {
    // The window and n, clamped (no-ops) so that the indices are provably inside the arrays.
    let (lo, end, n) = (lo.min(S), hi.min(S), n.min(S));
    for i in lo..end {
        t[i][i] = t[i][i].sub(mu);
    }
    let mut rots = [(1.0, Cx::ZERO); S];
    for k in lo..end.saturating_sub(1) {
        let g = givens(t[k][k], t[k + 1][k]);
        rots[k] = g;
        rotate_rows(t, k, g, k..n);
        t[k + 1][k] = Cx::ZERO;
    }
    for k in lo..end.saturating_sub(1) {
        rotate_cols(t, k, rots[k], 0..(k + 2).min(end));
        rotate_cols(z, k, rots[k], 0..n);
    }
    for i in lo..end {
        t[i][i] = t[i][i].add(mu);
    }
}

/// Complex Schur form of the real `h` (N × N, N ≤ S): returns (T, Z) with H = Z T Zᴴ, T upper
/// triangular.
#[allow(clippy::type_complexity)]
fn schur<const S: usize>(h: &Mat<S>) -> Result<([[Cx; S]; S], [[Cx; S]; S])> {
    // Clamps like this one change nothing (a Mat never exceeds its capacity) but let the
    // compiler prove the indices in bounds: no panic path.
    let n = h.rows().min(S);
    let mut t = [[Cx::ZERO; S]; S];
    let mut z = [[Cx::ZERO; S]; S];
    for i in 0..n {
        z[i][i] = Cx::new(1.0, 0.0);
        for j in 0..n {
            t[i][j] = Cx::new(h.at(i, j), 0.0);
        }
    }
    hessenberg(&mut t, &mut z, n);
    // Shifted QR on the active window [lo, hi], deflating from the bottom.
    let mut hi = n;
    let mut budget = ITERATIONS_PER_EIGENVALUE * n.max(1);
    let mut since = 0;
    while hi > 1 {
        hi = hi.min(n); // no-op (hi ≤ n always), for the bounds checks
                        // The lowest negligible subdiagonal entry above hi − 1 starts the window.
        let mut lo = hi - 1;
        while lo > 0 {
            let scale = entry(&t, lo - 1, lo - 1).abs() + entry(&t, lo, lo).abs();
            if entry(&t, lo, lo - 1).abs() <= Real::EPSILON * scale.max(Real::MIN_POSITIVE) {
                if let Some(x) = t.get_mut(lo).and_then(|r| r.get_mut(lo - 1)) {
                    *x = Cx::ZERO;
                }
                break;
            }
            lo -= 1;
        }
        if lo == hi - 1 {
            hi -= 1;
            since = 0;
            continue;
        }
        if budget == 0 {
            return Err(Error::NotConverged);
        }
        budget -= 1;
        since += 1;
        let mu = shift(&t, hi, since);
        qr_step(&mut t, &mut z, lo, hi, n, mu);
    }
    for (i, row) in t.iter_mut().enumerate().take(n) {
        for x in row.iter_mut().take(i) {
            *x = Cx::ZERO;
        }
    }
    if t.iter()
        .take(n)
        .flatten()
        .any(|x| !(x.re.is_finite() && x.im.is_finite()))
    {
        return Err(Error::NonFinite);
    }
    Ok((t, z))
}

/// The eigenvalues (re, im) of the square `m` into `out[..n]`, from its complex Schur form
/// (for callers whose own eigenvalue routine failed to converge).
pub fn eigenvalues<const S: usize>(m: &Mat<S>, out: &mut [(Real, Real)]) -> Result<()> {
    let n = m.rows();
    if m.cols() != n || out.len() < n {
        return Err(Error::BadDimensions);
    }
    let (t, _) = schur(&m.finite()?)?;
    for (i, o) in out.iter_mut().enumerate().take(n) {
        *o = (t[i][i].re, t[i][i].im);
    }
    Ok(())
}

/// The Hamiltonian [[A, −G], [−Q, −Aᵀ]] of the CARE (G = BR⁻¹Bᵀ).
pub fn hamiltonian<const S: usize>(a: &Mat<S>, g: &Mat<S>, q: &Mat<S>) -> Result<Mat<S>> {
    let n = a.rows();
    let mut h = Mat::<S>::zeros(2 * n, 2 * n)?;
    hamiltonian_into(a.view(), g.view(), q.view(), [1.0, 1.0], &mut h.view_mut())?;
    Ok(h)
}

/// The Hamiltonian [[A, −γ_g G], [−γ_q Q, −Aᵀ]] of the scaled CARE into `h` (2n × 2n), with
/// `[γ_g, γ_q]` = `scales` (each entry scaled, then negated).
pub fn hamiltonian_into(
    a: MatRef,
    g: MatRef,
    q: MatRef,
    scales: [Real; 2],
    h: &mut MatMut,
) -> Result<()> {
    let n = a.rows();
    let square = |m: MatRef| m.rows() == n && m.cols() == n;
    if !square(a) || !square(g) || !square(q) || h.rows() != 2 * n || h.cols() != 2 * n {
        return Err(Error::BadDimensions);
    }
    for i in 0..n {
        for j in 0..n {
            h.set(i, j, a.at(i, j));
            h.set(i, n + j, -(g.at(i, j) * scales[0]));
            h.set(n + i, j, -(q.at(i, j) * scales[1]));
            h.set(n + i, n + j, -a.at(j, i));
        }
    }
    Ok(())
}

/// The stabilising solution P of Aᵀ P + P A − P G P + Q = 0 (G = B R⁻¹ Bᵀ given), by the
/// ordered Schur method. `NotStabilizable` when the Hamiltonian has an eigenvalue within
/// 100 ε‖H‖ of the imaginary axis (no stabilising solution, or none that can be told apart from
/// a marginal one) or its stable subspace is not a graph over the first n coordinates.
// Never inlined: its four S × S complex arrays then live on the stack only while the fallback
// runs, not in every frame of `care` (a firmware's stack is small).
#[inline(never)]
pub fn care_schur<const S: usize>(a: &Mat<S>, g: &Mat<S>, q: &Mat<S>) -> Result<Mat<S>> {
    let n = a.rows();
    if 2 * n > S || g.rows() != n || q.rows() != n {
        return Err(Error::BadDimensions);
    }
    let n = n.min(S / 2);
    let h = hamiltonian(a, g, q)?.finite()?;
    let norm = h.norm1();
    let (mut t, mut z) = schur(&h)?;
    let m = 2 * n;
    let axis = 100.0 * Real::EPSILON * norm;
    if (0..m).any(|i| super::libm::fabs(t[i][i].re) <= axis) {
        return Err(Error::NotStabilizable);
    }
    // Bubble each stable eigenvalue up to the next free place at the top.
    let mut top = 0;
    for j in 0..m {
        if t[j][j].re >= 0.0 {
            continue;
        }
        for k in (top..j).rev() {
            let (t11, t22) = (t[k][k], t[k + 1][k + 1]);
            let g = givens(t[k][k + 1], t22.sub(t11));
            rotate_rows(&mut t, k, g, k..m);
            rotate_cols(&mut t, k, g, 0..k + 2);
            rotate_cols(&mut z, k, g, 0..m);
            t[k][k] = t22;
            t[k + 1][k + 1] = t11;
            t[k + 1][k] = Cx::ZERO;
        }
        top += 1;
    }
    if top != n {
        return Err(Error::NotStabilizable);
    }
    // P = U₂ U₁⁻¹: solve U₁ᵀ Pᵀ = U₂ᵀ by Gaussian elimination with partial pivoting.
    let mut lhs = [[Cx::ZERO; S]; S];
    let mut rhs = [[Cx::ZERO; S]; S];
    for i in 0..n {
        for j in 0..n {
            lhs[i][j] = z[j][i];
            rhs[i][j] = entry(&z, n + j, i);
        }
    }
    let mut scale = 0.0 as Real;
    for row in lhs.iter().take(n) {
        for v in row.iter().take(n) {
            scale = scale.max(v.abs());
        }
    }
    for col in 0..n {
        let pivot = (col..n)
            .max_by(|&x, &y| {
                entry(&lhs, x, col)
                    .abs()
                    .total_cmp(&entry(&lhs, y, col).abs())
            })
            .unwrap_or(col)
            .min(n - 1);
        if entry(&lhs, pivot, col).abs() <= 1e3 * Real::EPSILON * scale {
            return Err(Error::NotStabilizable);
        }
        super::dense::swap_rows(&mut lhs, col, pivot);
        super::dense::swap_rows(&mut rhs, col, pivot);
        for i in col + 1..n {
            let f = lhs[i][col].div(lhs[col][col]);
            for j in col..n {
                lhs[i][j] = lhs[i][j].sub(f.mul(lhs[col][j]));
            }
            for j in 0..n {
                rhs[i][j] = rhs[i][j].sub(f.mul(rhs[col][j]));
            }
        }
    }
    for col in (0..n).rev() {
        for j in 0..n {
            let mut s = rhs[col][j];
            for k in col + 1..n {
                s = s.sub(lhs[col][k].mul(entry(&rhs, k, j)));
            }
            rhs[col][j] = s.div(lhs[col][col]);
        }
    }
    // rhs holds Pᵀ; P is real (the stable subspace is closed under conjugation).
    Mat::<S>::from_fn(n, n, |i, j| rhs[j][i].re)?
        .symmetrize()
        .finite()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dense::rows as m;
    type M = Mat<16>;

    #[test]
    fn schur_form_reproduces_the_matrix_and_its_eigenvalues() {
        // A real matrix with a complex pair: eigenvalues 2, 1 ± 2i (companion of
        // (s − 2)(s² − 2s + 5) = s³ − 4s² + 9s − 10).
        let h = m(&[&[4.0, -9.0, 10.0], &[1.0, 0.0, 0.0], &[0.0, 1.0, 0.0]]);
        let (t, z) = schur(&h).unwrap();
        let n = 3;
        // Z T Zᴴ = H.
        for i in 0..n {
            for j in 0..n {
                let mut s = Cx::ZERO;
                for k in 0..n {
                    for l in 0..n {
                        s = s.add(z[i][k].mul(t[k][l]).mul(z[j][l].conj()));
                    }
                }
                assert!((s.re - h.at(i, j)).abs() < 1e-12 && s.im.abs() < 1e-12);
            }
        }
        let mut eig: [(f64, f64); 3] = core::array::from_fn(|i| (t[i][i].re, t[i][i].im));
        eig.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        let want = [(1.0, -2.0), (1.0, 2.0), (2.0, 0.0)];
        for (g, w) in eig.iter().zip(&want) {
            assert!(
                (g.0 - w.0).abs() < 1e-12 && (g.1 - w.1).abs() < 1e-12,
                "{eig:?}"
            );
        }
    }

    #[test]
    fn care_near_the_imaginary_axis() {
        // CAREX 14 (Benner, Laub & Mehrmann): modes at ±1e-6 ± i, Q = 1 1ᵀ, R = 1. The
        // Hamiltonian's eigenvalues nearest the axis are ±5e-13 ± i, where the sign function
        // stalls; the residual must be at rounding level.
        let e = 1e-6;
        let a = m(&[
            &[-e, 1.0, 0.0, 0.0],
            &[-1.0, -e, 0.0, 0.0],
            &[0.0, 0.0, e, 1.0],
            &[0.0, 0.0, -1.0, e],
        ]);
        let b = m(&[&[1.0], &[1.0], &[1.0], &[1.0]]);
        let q = M::from_fn(4, 4, |_, _| 1.0).unwrap();
        let r = m(&[&[1.0]]);
        let g = b.mul(&b.transpose()).unwrap();
        let p = care_schur(&a, &g, &q).unwrap();
        let res = crate::care::residual(&a, &b, &q, &r, &p).unwrap();
        assert!(res < 1e-13, "relative residual {res}");
    }
}
