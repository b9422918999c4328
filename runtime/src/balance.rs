//! The diagonal balancing of the Riccati solvers: powers of two, so every scaling is exact.

use super::dense::Mat;
use super::view::{MatMut, MatRef};
use super::Real;
use super::{Error, Result};

/// The power of two γ nearest √(q/g) (1 if either is zero or not finite): exact to scale by.
pub(crate) fn balancing_power_of_two(q: Real, g: Real) -> Real {
    let mut gamma: Real = 1.0;
    if !(q > 0.0 && g > 0.0 && q.is_finite() && g.is_finite()) {
        return gamma;
    }
    // Each loop ends within the exponent range (≤ 1100 halvings or doublings of γ²).
    for _ in 0..1100 {
        if gamma * gamma * g > 2.0 * q {
            gamma *= 0.5;
        } else if 2.0 * gamma * gamma * g < q {
            gamma *= 2.0;
        } else {
            break;
        }
    }
    if gamma.is_finite() && gamma > 0.0 {
        gamma
    } else {
        1.0
    }
}

/// A diagonal similarity D (powers of two, so exact) that balances A's off-diagonal row and
/// column norms (Parlett & Reinsch, as LAPACK's `gebal` without permutations). The Riccati
/// equation of x = D x̃ has Ã = D⁻¹AD, B̃ = D⁻¹B, Q̃ = DQD and the solution P̃ = DPD, K̃ = KD: a
/// pendulum's A mixes 1 (kinematics) with 10² (gravity), and its closed loop's Lyapunov
/// equations are better conditioned balanced (f32 reaches f64's solution where it did not).
#[derive(Clone, Copy, Debug)]
pub struct Balance<const S: usize> {
    d: [Real; S],
}

impl<const S: usize> Balance<S> {
    /// The balancing of `a` (the identity if `a` is not square or not finite).
    pub fn of(a: &Mat<S>) -> Self {
        Self::of_view(a.view())
    }

    /// [`Balance::of`] a view.
    pub fn of_view(a: MatRef) -> Self {
        let n = a.rows().min(S);
        let mut d = [1.0 as Real; S];
        if a.cols() != n || !a.max_abs().is_finite() {
            return Balance { d };
        }
        // A sweep that changes no scale ends the loop; the sweeps are capped all the same.
        for _ in 0..64 {
            let mut done = true;
            for i in 0..n {
                let (mut c, mut r) = (0.0 as Real, 0.0 as Real);
                for j in 0..n {
                    if j != i {
                        let (di, dj) = (d[i.min(S - 1)], d[j.min(S - 1)]);
                        c += super::libm::fabs(a.at(j, i) * di / dj);
                        r += super::libm::fabs(a.at(i, j) * dj / di);
                    }
                }
                // f, the power of two with c·f² within a factor of two of r (1 where either is
                // zero): c·f + r/f is then within 6 % of its least.
                let (s0, f) = (c + r, balancing_power_of_two(r, c));
                if (c * f + r / f) < 0.95 * s0 {
                    done = false;
                    d[i.min(S - 1)] *= f;
                }
            }
            if done {
                break;
            }
        }
        Balance { d }
    }

    pub(crate) fn at(&self, i: usize) -> Real {
        self.d[i.min(S - 1)]
    }

    /// Ã = D⁻¹AD into `out`.
    pub(crate) fn balance_a(&self, a: MatRef, out: &mut MatMut) -> Result<()> {
        self.each(a, out, |v, i, j| v * self.at(j) / self.at(i))
    }

    /// B̃ = D⁻¹B into `out`.
    pub(crate) fn balance_b(&self, b: MatRef, out: &mut MatMut) -> Result<()> {
        self.each(b, out, |v, i, _| v / self.at(i))
    }

    /// Q̃ = DQD (also P̃ = DPD) into `out`.
    pub(crate) fn balance_q(&self, q: MatRef, out: &mut MatMut) -> Result<()> {
        self.each(q, out, |v, i, j| v * self.at(i) * self.at(j))
    }

    /// `out` ← f(m(i, j), i, j) (same dimensions).
    pub(crate) fn each(
        &self,
        m: MatRef,
        out: &mut MatMut,
        f: impl Fn(Real, usize, usize) -> Real,
    ) -> Result<()> {
        if out.rows() != m.rows() || out.cols() != m.cols() {
            return Err(Error::BadDimensions);
        }
        for i in 0..m.rows() {
            for j in 0..m.cols() {
                out.set(i, j, f(m.at(i, j), i, j));
            }
        }
        Ok(())
    }

    /// P = D⁻¹P̃D⁻¹ and K = K̃D⁻¹ of the balanced system's solution, in place.
    pub(crate) fn unbalance(&self, p: &mut MatMut, k: &mut MatMut) {
        for i in 0..p.rows() {
            for j in 0..p.cols() {
                p.set(i, j, p.at(i, j) / (self.at(i) * self.at(j)));
            }
        }
        for i in 0..k.rows() {
            for j in 0..k.cols() {
                k.set(i, j, k.at(i, j) / self.at(j));
            }
        }
    }

    /// Ã = D⁻¹AD.
    pub fn a(&self, a: &Mat<S>) -> Result<Mat<S>> {
        Mat::from_fn(a.rows(), a.cols(), |i, j| {
            a.at(i, j) * self.at(j) / self.at(i)
        })
    }

    /// B̃ = D⁻¹B.
    pub fn b(&self, b: &Mat<S>) -> Result<Mat<S>> {
        Mat::from_fn(b.rows(), b.cols(), |i, j| b.at(i, j) / self.at(i))
    }

    /// Q̃ = DQD (also P̃ = DPD).
    pub fn q(&self, q: &Mat<S>) -> Result<Mat<S>> {
        Mat::from_fn(q.rows(), q.cols(), |i, j| {
            q.at(i, j) * self.at(i) * self.at(j)
        })
    }
}
