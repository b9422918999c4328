//! Dense eigenvalue and singular-value routines with an iteration cap. nalgebra's plain
//! `complex_eigenvalues`, `symmetric_eigen` and `svd` iterate until convergence without a cap,
//! and some finite matrices (entries spanning 1e-300 to 1e300) never converge: every call in
//! the compiler goes through here and gets `None` instead of a hang.

use nalgebra::DMatrix;

/// Iterations allowed per decomposition (far above what any well-posed matrix needs).
pub const MAX_ITERATIONS: usize = 10_000;

fn usable(m: &DMatrix<f64>) -> bool {
    !m.is_empty() && m.iter().all(|v| v.is_finite())
}

/// Eigenvalues (re, im) of a square matrix, or `None` if they could not be computed.
pub fn eigenvalues(m: &DMatrix<f64>) -> Option<Vec<(f64, f64)>> {
    if !usable(m) {
        return None;
    }
    // Scaled to unit largest entry (the iteration's tolerances are relative); the zero matrix,
    // on which nalgebra's Schur iteration never ends, is answered directly.
    let scale = m.amax();
    if scale == 0.0 {
        return Some(vec![(0.0, 0.0); m.nrows()]);
    }
    match (m / scale).try_schur(f64::EPSILON, MAX_ITERATIONS) {
        Some(schur) => Some(
            schur
                .complex_eigenvalues()
                .iter()
                .map(|z| (z.re * scale, z.im * scale))
                .collect(),
        ),
        // nalgebra's real Schur iteration does not converge on some matrices (CAREX 6): the
        // runtime's complex QR with Wilkinson shifts does.
        None => complex_qr_eigenvalues(m),
    }
}

/// Up to this order the fallback eigenvalue routine runs (at least the offline design's
/// capacity, `design::MAX_CAPACITY`, which asserts so at compile time).
pub const FALLBACK_ORDER: usize = 128;

fn complex_qr_eigenvalues(m: &DMatrix<f64>) -> Option<Vec<(f64, f64)>> {
    let n = m.nrows();
    if n > FALLBACK_ORDER {
        return None;
    }
    std::thread::scope(|s| {
        std::thread::Builder::new()
            .stack_size(64 << 20)
            .spawn_scoped(s, || {
                let mat = ic_runtime::dense::Mat::<FALLBACK_ORDER>::from_fn(n, n, |i, j| m[(i, j)])
                    .ok()?;
                let mut out = vec![(0.0, 0.0); n];
                ic_runtime::schur::eigenvalues(&mat, &mut out).ok()?;
                Some(out)
            })
            .ok()?
            .join()
            .ok()
            .flatten()
    })
}

/// Eigenvalues and eigenvectors of the symmetric part of a square matrix.
pub fn symmetric_eigen(m: &DMatrix<f64>) -> Option<nalgebra::SymmetricEigen<f64, nalgebra::Dyn>> {
    if !usable(m) {
        return None;
    }
    let sym = (m + m.transpose()) * 0.5;
    sym.try_symmetric_eigen(f64::EPSILON, MAX_ITERATIONS)
}

/// Singular values, or `None`.
pub fn singular_values(m: &DMatrix<f64>) -> Option<nalgebra::DVector<f64>> {
    if !usable(m) {
        return None;
    }
    m.clone()
        .try_svd(false, false, f64::EPSILON, MAX_ITERATIONS)
        .map(|s| s.singular_values)
}

/// The least-squares solution of `m x = rhs` by SVD (singular values below `eps` dropped).
pub fn svd_solve(
    m: &DMatrix<f64>,
    rhs: &nalgebra::DVector<f64>,
    eps: f64,
) -> Option<nalgebra::DVector<f64>> {
    if !usable(m) || rhs.iter().any(|v| !v.is_finite()) {
        return None;
    }
    m.clone()
        .try_svd(true, true, f64::EPSILON, MAX_ITERATIONS)?
        .solve(rhs, eps)
        .ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against closed forms: a rotation generator has eigenvalues ±i ω, a symmetric matrix its
    /// diagonal after a known similarity, a rank-1 matrix one singular value.
    #[test]
    fn closed_forms_and_refusals() {
        let w = 3.0;
        let rot = DMatrix::from_row_slice(2, 2, &[0.0, -w, w, 0.0]);
        let mut ev = eigenvalues(&rot).unwrap();
        ev.sort_by(|a, b| a.1.total_cmp(&b.1));
        assert!((ev[0].1 + w).abs() < 1e-12 && (ev[1].1 - w).abs() < 1e-12);
        let s = symmetric_eigen(&DMatrix::from_row_slice(2, 2, &[2.0, 1.0, 1.0, 2.0])).unwrap();
        let mut vals: Vec<f64> = s.eigenvalues.iter().copied().collect();
        vals.sort_by(f64::total_cmp);
        assert!((vals[0] - 1.0).abs() < 1e-12 && (vals[1] - 3.0).abs() < 1e-12);
        let sv = singular_values(&DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 4.0])).unwrap();
        assert!((sv.max() - 5.0).abs() < 1e-12 && sv.min().abs() < 1e-12);
        assert_eq!(
            eigenvalues(&DMatrix::zeros(3, 3)).unwrap(),
            vec![(0.0, 0.0); 3]
        );
        assert_eq!(singular_values(&DMatrix::zeros(3, 2)).unwrap().max(), 0.0);
        assert_eq!(
            symmetric_eigen(&DMatrix::zeros(3, 3))
                .unwrap()
                .eigenvalues
                .max(),
            0.0
        );
        let huge = DMatrix::from_row_slice(2, 2, &[1e300, 0.0, 0.0, 0.5]);
        let mut ev = eigenvalues(&huge).unwrap();
        ev.sort_by(|a, b| a.0.total_cmp(&b.0));
        assert_eq!(ev[1].0, 1e300);
        let bad = DMatrix::from_row_slice(1, 1, &[f64::NAN]);
        assert!(eigenvalues(&bad).is_none() && singular_values(&bad).is_none());
        assert!(eigenvalues(&DMatrix::zeros(0, 0)).is_none());
    }
}
