//! Lyapunov equations Fᵀ X + X F + Q = 0 for small dense systems: directly (the symmetric
//! unknowns by LU) up to [`DIRECT_LYAPUNOV_MAX`] states, beyond by the matrix sign function
//! ([`sign`], which the Riccati solvers share). The Newton–Kleinman steps of the Riccati
//! solvers ([`super::care`]) are one solve each.

use super::dense::Mat;
use super::Real;
use super::{Error, Result};

/// Cap on sign-function iterations (quadratic convergence needs far fewer).
const MAX_SIGN_ITERATIONS: usize = 100;

/// sign(Z) by the scaled Newton iteration Z ← (Z/c + c·Z⁻¹)/2. Fails with `NotConverged` when Z
/// has eigenvalues on (or numerically near) the imaginary axis.
pub fn sign<const S: usize>(z: &Mat<S>) -> Result<Mat<S>> {
    let mut z = z.finite()?;
    for _ in 0..MAX_SIGN_ITERATIONS {
        let inv = z.inverse()?;
        let (nz, ni) = (frobenius(&z), frobenius(&inv));
        let c = if nz > 0.0 {
            super::math::sqrt(ni / nz)
        } else {
            1.0
        };
        let next = z.scale(0.5 * c).add(&inv.scale(0.5 / c))?.finite()?;
        let change = next.sub(&z)?.norm1();
        z = next;
        if change <= super::tol::SIGN_CONVERGED * z.norm1() {
            return Ok(z);
        }
    }
    Err(Error::NotConverged)
}

fn frobenius<const S: usize>(m: &Mat<S>) -> Real {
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
/// Unknowns of a symmetric n × n solution for n = `DIRECT_LYAPUNOV_MAX`.
const SYM_MAX: usize = DIRECT_LYAPUNOV_MAX * (DIRECT_LYAPUNOV_MAX + 1) / 2;

/// Solves Fᵀ X + X F + Q = 0 for Hurwitz F; `NotStabilizable` if F is not Hurwitz. For
/// n ≤ [`DIRECT_LYAPUNOV_MAX`] by [`lyapunov_direct`], otherwise by [`lyapunov_sign`].
pub fn lyapunov<const S: usize>(f: &Mat<S>, q: &Mat<S>) -> Result<Mat<S>> {
    if f.rows() <= DIRECT_LYAPUNOV_MAX {
        lyapunov_direct(f, q)
    } else {
        lyapunov_sign(f, q)
    }
}

/// The direct method: the n(n+1)/2 equations of the symmetric solution solved by LU with
/// partial pivoting, on arrays sized to the unknowns (not [`Mat::solve`]: a `Mat` large enough
/// for 21 unknowns makes every copy and whole-capacity row operation 2–4× larger than the
/// system, and measured 40 % slower in the warm-started CARE at events). The same factorisation also solves Fᵀ Y + Y F + I = 0, and F is Hurwitz
/// exactly when that Y is positive definite (Lyapunov's theorem), which certifies the result.
pub fn lyapunov_direct<const S: usize>(f: &Mat<S>, q: &Mat<S>) -> Result<Mat<S>> {
    let n = f.rows();
    if f.cols() != n || q.rows() != n || q.cols() != n || n > DIRECT_LYAPUNOV_MAX {
        return Err(Error::BadDimensions);
    }
    // Every index is below m ≤ SYM_MAX (n ≤ DIRECT_LYAPUNOV_MAX); the clamps only let the
    // compiler prove it, so that no bounds check (a panic path) remains.
    let idx = |i: usize, j: usize| {
        let (a, b) = if i <= j { (i, j) } else { (j, i) };
        (a * n - a * (a + 1) / 2 + b).min(SYM_MAX - 1)
    };
    let m = (n * (n + 1) / 2).min(SYM_MAX);
    let mut a = [[0.0 as Real; SYM_MAX]; SYM_MAX];
    // Right-hand sides: −Q and −I.
    let mut rhs = [[0.0 as Real; 2]; SYM_MAX];
    for i in 0..n {
        for j in i..n {
            let row = idx(i, j);
            for k in 0..n {
                a[row][idx(k, j)] += f.at(k, i);
                a[row][idx(i, k)] += f.at(k, j);
            }
            rhs[row][0] = -0.5 * (q.at(i, j) + q.at(j, i));
            rhs[row][1] = if i == j { -1.0 } else { 0.0 };
        }
    }
    eliminate(&mut a, &mut rhs, m)?;
    let x = Mat::<S>::from_fn(n, n, |i, j| rhs[idx(i, j)][0])?.finite()?;
    let certificate = Mat::<S>::from_fn(n, n, |i, j| rhs[idx(i, j)][1])?;
    match certificate.cholesky() {
        Ok(_) => Ok(x),
        Err(Error::NonFinite) => Err(Error::NonFinite),
        Err(_) => Err(Error::NotStabilizable),
    }
}

/// Solves the first `m` rows and columns of `a` for both right-hand sides of `rhs`, in place, by
/// Gaussian elimination with partial pivoting; a (numerically) singular operator means
/// λᵢ + λⱼ = 0 for two eigenvalues of F: `NotStabilizable`.
fn eliminate(
    a: &mut [[Real; SYM_MAX]; SYM_MAX],
    rhs: &mut [[Real; 2]; SYM_MAX],
    m: usize,
) -> Result<()> {
    // As in the caller: the clamp lets the compiler prove every index in bounds.
    let m = m.min(SYM_MAX);
    let mut scale = 0.0 as Real;
    for row in a.iter().take(m) {
        for v in row.iter().take(m) {
            scale = scale.max(super::libm::fabs(*v));
        }
    }
    if !scale.is_finite() {
        return Err(Error::NonFinite);
    }
    for k in 0..m {
        let (mut p, mut best) = (k, super::libm::fabs(a[k][k]));
        for i in k + 1..m {
            if super::libm::fabs(a[i][k]) > best {
                (p, best) = (i, super::libm::fabs(a[i][k]));
            }
        }
        let p = p.min(m - 1);
        // A (numerically) singular operator means λᵢ + λⱼ = 0 for two eigenvalues of F.
        if super::libm::fabs(a[p][k]) <= super::tol::PIVOT * scale || scale == 0.0 {
            return Err(Error::NotStabilizable);
        }
        // Only the m columns in use, and only when the pivot moves (a whole-row swap copies all
        // SYM_MAX entries).
        if p != k {
            for j in 0..m {
                let t = a[k][j];
                a[k][j] = a[p][j];
                a[p][j] = t;
            }
            super::dense::swap_rows(rhs, k, p);
        }
        for i in k + 1..m {
            let g = a[i][k] / a[k][k];
            if g == 0.0 {
                continue;
            }
            for j in k..m {
                a[i][j] -= g * a[k][j];
            }
            for c in 0..2 {
                rhs[i][c] -= g * rhs[k][c];
            }
        }
    }
    for k in (0..m).rev() {
        for c in 0..2 {
            let mut s = rhs[k][c];
            for i in k + 1..m {
                s -= a[k][i] * rhs[i][c];
            }
            rhs[k][c] = s / a[k][k];
        }
    }
    Ok(())
}

/// The sign-function method: sign([[Fᵀ, Q], [0, −F]]) = [[−I, 2X], [0, I]].
pub fn lyapunov_sign<const S: usize>(f: &Mat<S>, q: &Mat<S>) -> Result<Mat<S>> {
    let n = f.rows();
    let mut h = Mat::<S>::zeros(2 * n, 2 * n)?;
    h.set_block(0, 0, &f.transpose())?;
    h.set_block(0, n, q)?;
    h.set_block(n, n, &f.scale(-1.0))?;
    let w = sign(&h).map_err(|e| {
        if e == Error::NotConverged {
            Error::NotStabilizable
        } else {
            e
        }
    })?;
    let minus_i = w.block(0, 0, n, n)?.add(&Mat::identity(n)?)?;
    if minus_i.max_abs() > super::tol::SIGN_SQUARED {
        return Err(Error::NotStabilizable);
    }
    Ok(w.block(0, n, n, n)?.scale(0.5).symmetrize())
}
