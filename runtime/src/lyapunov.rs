//! Lyapunov equations Fᵀ X + X F + Q = 0 for small dense systems: directly (the symmetric
//! unknowns by LU) up to [`DIRECT_LYAPUNOV_MAX`] states, beyond by the matrix sign function
//! ([`sign`], which the Riccati solvers share). The Newton–Kleinman steps of the Riccati
//! solvers ([`super::care`]) are one solve each.

use super::dense::Mat;
use super::dense::Scratch;
use super::view::{solve_in_place, transpose_into, MatMut, MatRef, Work};
use super::Real;
use super::{Error, Result};

/// Cap on sign-function iterations (quadratic convergence needs far fewer).
const MAX_SIGN_ITERATIONS: usize = 100;

/// sign(Z) by the scaled Newton iteration Z ← (Z/c + c·Z⁻¹)/2. Fails with `NotConverged` when Z
/// has eigenvalues on (or numerically near) the imaginary axis.
pub fn sign<const S: usize>(z: &Mat<S>) -> Result<Mat<S>> {
    let mut scratch = Scratch::<S>::new();
    let mut out = *z;
    sign_in_place(&mut out.view_mut(), scratch.work())?;
    Ok(out)
}

/// Entries of [`sign_in_place`]'s workspace for a k × k matrix.
pub const fn sign_work(k: usize) -> usize {
    3 * k * k
}

/// [`sign`] in place.
pub fn sign_in_place(z: &mut MatMut, mut w: Work) -> Result<()> {
    if !z.as_ref().is_finite() {
        return Err(Error::NonFinite);
    }
    let k = z.rows();
    let (mut inv, mut lu, mut next) = (w.mat(k, k)?, w.mat(k, k)?, w.mat(k, k)?);
    for _ in 0..MAX_SIGN_ITERATIONS {
        lu.copy_from(z.as_ref())?;
        inv.set_identity();
        solve_in_place(&mut lu, &mut inv)?;
        let (nz, ni) = (frobenius(z.as_ref()), frobenius(inv.as_ref()));
        let c = if nz > 0.0 {
            super::math::sqrt(ni / nz)
        } else {
            1.0
        };
        next.copy_from(z.as_ref())?;
        next.scale(0.5 * c);
        next.add_scaled(0.5 / c, inv.as_ref())?;
        if !next.as_ref().is_finite() {
            return Err(Error::NonFinite);
        }
        lu.copy_from(next.as_ref())?;
        lu.sub(z.as_ref())?;
        let change = lu.as_ref().norm1();
        z.copy_from(next.as_ref())?;
        if change <= super::tol::SIGN_CONVERGED * z.as_ref().norm1() {
            return Ok(());
        }
    }
    Err(Error::NotConverged)
}

fn frobenius(m: MatRef) -> Real {
    let mut s = 0.0;
    for i in 0..m.rows() {
        for j in 0..m.cols() {
            s += m.at(i, j) * m.at(i, j);
        }
    }
    super::math::sqrt(s)
}

/// Largest n solved by the direct (Kronecker) Lyapunov method; larger systems use the sign
/// function.
pub const DIRECT_LYAPUNOV_MAX: usize = 6;

/// Solves Fᵀ X + X F + Q = 0 for Hurwitz F; `NotStabilizable` if F is not Hurwitz. For
/// n ≤ [`DIRECT_LYAPUNOV_MAX`] by [`lyapunov_direct`], otherwise by [`lyapunov_sign`].
pub fn lyapunov<const S: usize>(f: &Mat<S>, q: &Mat<S>) -> Result<Mat<S>> {
    if f.rows() <= DIRECT_LYAPUNOV_MAX {
        lyapunov_direct(f, q)
    } else {
        lyapunov_sign(f, q)
    }
}

/// Entries of [`lyapunov_into`]'s workspace for n states.
pub const fn lyapunov_work(n: usize) -> usize {
    if n <= DIRECT_LYAPUNOV_MAX {
        lyapunov_direct_work(n)
    } else {
        5 * n * n + sign_work(2 * n)
    }
}

/// [`lyapunov`] on views, into `x`, with a workspace of at least [`lyapunov_work`] entries.
pub fn lyapunov_into(f: MatRef, q: MatRef, x: &mut MatMut, w: Work) -> Result<()> {
    if f.rows() <= DIRECT_LYAPUNOV_MAX {
        lyapunov_direct_into(f, q, x, w)
    } else {
        lyapunov_sign_into(f, q, x, w)
    }
}

/// Entries of [`lyapunov_direct_into`]'s workspace for n states: the n(n+1)/2 equations of the
/// symmetric unknowns, their two right-hand sides, and the n × n certificate.
pub const fn lyapunov_direct_work(n: usize) -> usize {
    let m = n * (n + 1) / 2;
    m * m + 2 * m + n * n
}

/// [`lyapunov_direct_into`] on capacity matrices, with a workspace on the stack.
pub fn lyapunov_direct<const S: usize>(f: &Mat<S>, q: &Mat<S>) -> Result<Mat<S>> {
    // lyapunov_direct_work(DIRECT_LYAPUNOV_MAX) = 21² + 2·21 + 6² = 519 ≤ 25 · 21.
    let mut buf = [[0.0 as Real; 21]; 25];
    let mut x = Mat::<S>::zeros(f.rows(), f.rows())?;
    lyapunov_direct_into(
        f.view(),
        q.view(),
        &mut x.view_mut(),
        Work::new(buf.as_flattened_mut()),
    )?;
    Ok(x)
}

/// The direct method, into `x`: the n(n+1)/2 equations of the symmetric solution solved by LU
/// with partial pivoting, on matrices of exactly that size from the workspace (at least
/// [`lyapunov_direct_work`]`(n)` entries). The same factorisation also solves
/// Fᵀ Y + Y F + I = 0, and F is Hurwitz exactly when that Y is positive definite (Lyapunov's
/// theorem), which certifies the result.
pub fn lyapunov_direct_into(f: MatRef, q: MatRef, x: &mut MatMut, mut w: Work) -> Result<()> {
    let n = f.rows();
    if f.cols() != n || q.rows() != n || q.cols() != n || x.rows() != n || x.cols() != n {
        return Err(Error::BadDimensions);
    }
    if n > DIRECT_LYAPUNOV_MAX {
        return Err(Error::BadDimensions);
    }
    let idx = |i: usize, j: usize| {
        let (a, b) = if i <= j { (i, j) } else { (j, i) };
        a * n - a * (a + 1) / 2 + b
    };
    let m = n * (n + 1) / 2;
    // The equations with their right-hand sides −Q and −I as two more columns.
    let mut a = w.mat(m, m + 2)?;
    for i in 0..n {
        for j in i..n {
            let row = a.row_mut(idx(i, j));
            for k in 0..n {
                let (c1, c2) = (idx(k, j), idx(i, k));
                if let Some(e) = row.get_mut(c1) {
                    *e += f.at(k, i);
                }
                if let Some(e) = row.get_mut(c2) {
                    *e += f.at(k, j);
                }
            }
            if let Some([r0, r1]) = row.get_mut(m..).and_then(|r| r.first_chunk_mut::<2>()) {
                *r0 = -0.5 * (q.at(i, j) + q.at(j, i));
                *r1 = if i == j { -1.0 } else { 0.0 };
            }
        }
    }
    eliminate(&mut a)?;
    let mut certificate = w.mat(n, n)?;
    for i in 0..n {
        for j in 0..n {
            x.set(i, j, a.at(idx(i, j), m));
            certificate.set(i, j, a.at(idx(i, j), m + 1));
        }
    }
    if !x.as_ref().is_finite() {
        return Err(Error::NonFinite);
    }
    match super::view::cholesky_in_place(&mut certificate) {
        Ok(()) => Ok(()),
        Err(Error::NonFinite) => Err(Error::NonFinite),
        Err(_) => Err(Error::NotStabilizable),
    }
}

/// Solves the m equations of `a` (m × (m + 2)) for both right-hand sides in its last two
/// columns, in place, by Gaussian elimination with partial pivoting; a (numerically) singular
/// operator means λᵢ + λⱼ = 0 for two eigenvalues of F: `NotStabilizable`.
fn eliminate(a: &mut MatMut) -> Result<()> {
    let m = a.rows();
    let scale = a.as_ref().block(0, 0, m, m)?.max_abs();
    if !scale.is_finite() {
        return Err(Error::NonFinite);
    }
    for k in 0..m {
        let (p, best) = super::view::pivot_of(a.as_ref(), k);
        // A (numerically) singular operator means λᵢ + λⱼ = 0 for two eigenvalues of F.
        if best <= super::tol::PIVOT * scale || scale == 0.0 {
            return Err(Error::NotStabilizable);
        }
        if p != k {
            a.swap_rows(k, p);
        }
        super::view::eliminate_below(a, k, |_, _| {});
    }
    for k in (0..m).rev() {
        let (mut s0, mut s1) = (a.at(k, m), a.at(k, m + 1));
        let row = a.as_ref().row(k).get(k + 1..m).unwrap_or(&[]);
        for (f, r) in row.iter().zip(a.as_ref().rows_from(k + 1)) {
            s0 -= f * r.get(m).copied().unwrap_or(0.0);
            s1 -= f * r.get(m + 1).copied().unwrap_or(0.0);
        }
        let d = a.at(k, k);
        a.set(k, m, s0 / d);
        a.set(k, m + 1, s1 / d);
    }
    Ok(())
}

/// The sign-function method: sign([[Fᵀ, Q], [0, −F]]) = [[−I, 2X], [0, I]].
pub fn lyapunov_sign<const S: usize>(f: &Mat<S>, q: &Mat<S>) -> Result<Mat<S>> {
    let mut scratch = Scratch::<S>::new();
    let mut x = Mat::<S>::zeros(f.rows(), f.rows())?;
    lyapunov_sign_into(f.view(), q.view(), &mut x.view_mut(), scratch.work())?;
    Ok(x)
}

/// [`lyapunov_sign`] into `x`.
fn lyapunov_sign_into(f: MatRef, q: MatRef, x: &mut MatMut, mut w: Work) -> Result<()> {
    let n = f.rows();
    if f.cols() != n || q.rows() != n || q.cols() != n || x.rows() != n || x.cols() != n {
        return Err(Error::BadDimensions);
    }
    let mut h = w.mat(2 * n, 2 * n)?;
    transpose_into(f, &mut h.block_mut(0, 0, n, n)?)?;
    h.block_mut(0, n, n, n)?.copy_from(q)?;
    let mut minus_f = h.block_mut(n, n, n, n)?;
    minus_f.copy_from(f)?;
    minus_f.scale(-1.0);
    sign_in_place(&mut h, w.share()).map_err(|e| {
        if e == Error::NotConverged {
            Error::NotStabilizable
        } else {
            e
        }
    })?;
    let mut minus_i = w.copy(h.as_ref().block(0, 0, n, n)?)?;
    for i in 0..n {
        minus_i.set(i, i, minus_i.at(i, i) + 1.0);
    }
    if minus_i.as_ref().max_abs() > super::tol::SIGN_SQUARED {
        return Err(Error::NotStabilizable);
    }
    x.copy_from(h.as_ref().block(0, n, n, n)?)?;
    x.scale(0.5);
    x.symmetrize();
    Ok(())
}
