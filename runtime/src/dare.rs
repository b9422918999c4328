//! The discrete algebraic Riccati equation, by structure-preserving doubling: the steady-state
//! gain of a linear Kalman filter, designed offline (`ic_runtime::care::dare`).

use super::dense::Mat;
use super::Real;
use super::{Error, Result};

/// Cap on doubling steps (quadratic convergence: each squares the contraction).
const MAX_DOUBLING_STEPS: usize = 80;

/// The stabilising solution X of the discrete algebraic Riccati equation
/// X = Aᵀ X A − Aᵀ X B (R + Bᵀ X B)⁻¹ Bᵀ X A + Q (R ≻ 0), by the structure-preserving doubling
/// algorithm (Chu, Fan, Lin & Wang 2004): A₀ = A, G₀ = B R⁻¹ Bᵀ, H₀ = Q and, with W = I + G H,
/// A ← A W⁻¹ A, G ← G + A W⁻¹ G Aᵀ, H ← H + Aᵀ H W⁻¹ A; H converges quadratically to X when
/// (A, B) is stabilisable and (Q, A) has no unobservable mode on the unit circle. For the
/// Kalman filter pass (Φᵀ, Cᵀ, Q, R): X is then the predicted covariance. Checked on the
/// residual; `NotStabilizable` if the iteration does not settle.
pub fn dare<const S: usize>(a: &Mat<S>, b: &Mat<S>, q: &Mat<S>, r: &Mat<S>) -> Result<Mat<S>> {
    let n = a.rows();
    if a.cols() != n || b.rows() != n || q.rows() != n || r.rows() != b.cols() {
        return Err(Error::BadDimensions);
    }
    r.cholesky()?;
    let id = Mat::<S>::identity(n)?;
    let mut ak = a.finite()?;
    let mut g = b.mul(&r.solve(&b.transpose())?)?.symmetrize();
    let mut h = q.finite()?.symmetrize();
    for _ in 0..MAX_DOUBLING_STEPS {
        let w = id.add(&g.mul(&h)?)?;
        let (wa, wg) = (w.solve(&ak)?, w.solve(&g)?);
        let next_h = h
            .add(&ak.transpose().mul(&h)?.mul(&wa)?)?
            .symmetrize()
            .finite()?;
        g = g
            .add(&ak.mul(&wg)?.mul(&ak.transpose())?)?
            .symmetrize()
            .finite()?;
        ak = ak.mul(&wa)?.finite()?;
        let change = next_h.sub(&h)?.norm1();
        h = next_h;
        if change <= super::tol::DOUBLING_CONVERGED * h.norm1() || ak.norm1() <= super::tol::TINY {
            let xb = h.mul(b)?;
            let at = a.transpose();
            let atxa = at.mul(&h)?.mul(a)?;
            let res = atxa.sub(&h)?.add(q)?.sub(
                &at.mul(&xb)?.mul(
                    &r.add(&b.transpose().mul(&xb)?)?
                        .solve(&xb.transpose().mul(a)?)?,
                )?,
            )?;
            let scale = q.norm1() + atxa.norm1();
            if res.norm1() > super::tol::ACCEPTED_RESIDUAL * scale.max(Real::MIN_POSITIVE) {
                return Err(Error::NotConverged);
            }
            return Ok(h);
        }
    }
    Err(Error::NotStabilizable)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dense::rows as m;
    type M = Mat<16>;

    #[test]
    fn dare_scalar_closed_form() {
        // x = a²x − a²b²x²/(r + b²x) + q with a = 2, b = r = q = 1: x² − 4x − 1 = 0, x = 2 + √5.
        let x = dare(&m(&[&[2.0]]), &m(&[&[1.0]]), &m(&[&[1.0]]), &m(&[&[1.0]])).unwrap();
        assert!(
            (x.at(0, 0) - (2.0 + libm::sqrt(5.0))).abs() < 1e-13,
            "{}",
            x.at(0, 0)
        );
        // An unstable mode B cannot reach: no stabilising solution.
        let e = dare(
            &m(&[&[2.0, 0.0], &[0.0, 0.5]]),
            &m(&[&[0.0], &[1.0]]),
            &M::identity(2).unwrap(),
            &m(&[&[1.0]]),
        );
        assert!(e.is_err(), "{e:?}");
    }
}
