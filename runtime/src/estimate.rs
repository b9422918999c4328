//! Estimators over a [`Model`]: linear Kalman (3.16)–(3.23), Luenberger (3.12)–(3.15), EKF
//! (3.78)–(3.84) and UKF (3.85)–(3.99). Covariance updates are symmetrised; a
//! measurement with NaN/∞ is rejected without touching the state; estimated parameters are kept
//! in their bounds; a step that produces a non-finite number is undone.

use super::Real;
use nalgebra::{SMatrix, SVector};

use super::dense::Mat;
use super::design::{luenberger_discrete, observer_gain};
use super::expm::zoh;

/// A model for estimation: continuous dynamics ẋ = f(x, u) and outputs y = h(x).
pub trait Model<const N: usize, const M: usize, const P: usize> {
    /// ẋ = f(x, u).
    fn f(&self, x: &SVector<Real, N>, u: &SVector<Real, M>) -> SVector<Real, N>;
    /// y = h(x).
    fn h(&self, x: &SVector<Real, N>) -> SVector<Real, P>;
    /// ∂f/∂x; the default is a central finite difference (generated models supply the exact one).
    fn f_x(&self, x: &SVector<Real, N>, u: &SVector<Real, M>) -> SMatrix<Real, N, N> {
        let mut j = SMatrix::<Real, N, N>::zeros();
        for k in 0..N {
            let step = super::tol::DIFFERENCE_STEP * (1.0 + super::libm::fabs(x[k]));
            let (mut xp, mut xm) = (*x, *x);
            xp[k] += step;
            xm[k] -= step;
            j.set_column(k, &((self.f(&xp, u) - self.f(&xm, u)) / (2.0 * step)));
        }
        j
    }
    /// ∂h/∂x; default by central differences.
    fn h_x(&self, x: &SVector<Real, N>) -> SMatrix<Real, P, N> {
        let mut j = SMatrix::<Real, P, N>::zeros();
        for k in 0..N {
            let step = super::tol::DIFFERENCE_STEP * (1.0 + super::libm::fabs(x[k]));
            let (mut xp, mut xm) = (*x, *x);
            xp[k] += step;
            xm[k] -= step;
            j.set_column(k, &((self.h(&xp) - self.h(&xm)) / (2.0 * step)));
        }
        j
    }
    /// f and ∂f/∂x at one point; generated models override this with one fused evaluation.
    fn f_and_f_x(
        &self,
        x: &SVector<Real, N>,
        u: &SVector<Real, M>,
    ) -> (SVector<Real, N>, SMatrix<Real, N, N>) {
        (self.f(x, u), self.f_x(x, u))
    }
    /// f and ∂f/∂x · m at one point; generated models skip the Jacobian's structural zeros.
    fn f_and_f_x_mul(
        &self,
        x: &SVector<Real, N>,
        u: &SVector<Real, M>,
        m: &SMatrix<Real, N, N>,
    ) -> (SVector<Real, N>, SMatrix<Real, N, N>) {
        let (f, j) = self.f_and_f_x(x, u);
        (f, j * m)
    }
    /// F P Fᵀ for the one-step Jacobian F, symmetric; generated augmented models override this
    /// with [`propagate_identity_tail`], since their parameter rows of F are identity rows.
    fn propagate(&self, f: &SMatrix<Real, N, N>, p: &SMatrix<Real, N, N>) -> SMatrix<Real, N, N> {
        symmetrize(&(f * p * f.transpose()))
    }
    /// The EKF prediction as one routine: x⁻ = RK4(x, u, h) and F P Fᵀ for its exact Jacobian
    /// F = ∂x⁻/∂x, for a symmetric P (the result is exactly symmetric). `None`, the default,
    /// makes [`Filter::ekf_step`] compose it from [`rk4_with_jacobian`] and
    /// [`propagate`](Self::propagate); generated augmented models return their straight-line
    /// `ekf_predict`, the same arithmetic with every structural zero folded away.
    fn predict(
        &self,
        _x: &SVector<Real, N>,
        _p: &SMatrix<Real, N, N>,
        _u: &SVector<Real, M>,
        _h: Real,
    ) -> Option<(SVector<Real, N>, SMatrix<Real, N, N>)> {
        None
    }
    /// `Some(idx)` when the outputs are states, y = x\[idx\] (H selects rows of the identity):
    /// the update then reads P's columns instead of forming P Hᵀ.
    fn output_states(&self) -> Option<[usize; P]> {
        None
    }
    /// Open bounds for state `i` (estimated parameters); estimates are clamped inside.
    fn bounds(&self, _i: usize) -> Option<(Real, Real)> {
        None
    }
}

/// What happened in an estimator step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// Predicted and corrected.
    Ok,
    /// The measurement was not finite, or implausibly far from the prediction (beyond the
    /// innovation gate, 10⁸ standard deviations): prediction only.
    MeasurementRejected,
    /// The covariance lost positive definiteness and was repaired.
    CovarianceRepaired,
    /// The step produced a non-finite number; the previous estimate was kept.
    NumericFailure,
}

/// One RK4 step of ẋ = f(x, u) over `h`, and its exact Jacobian ∂x⁺/∂x by the chain rule
/// through the four stages.
pub fn rk4_with_jacobian<const N: usize, const M: usize, const P: usize>(
    model: &impl Model<N, M, P>,
    x: &SVector<Real, N>,
    u: &SVector<Real, M>,
    h: Real,
) -> (SVector<Real, N>, SMatrix<Real, N, N>) {
    let id = SMatrix::<Real, N, N>::identity();
    let (k1, j1) = model.f_and_f_x(x, u);
    let x2 = x + k1 * (h / 2.0);
    let (k2, j2) = model.f_and_f_x_mul(&x2, u, &(id + j1 * (h / 2.0)));
    let x3 = x + k2 * (h / 2.0);
    let (k3, j3) = model.f_and_f_x_mul(&x3, u, &(id + j2 * (h / 2.0)));
    let x4 = x + k3 * h;
    let (k4, j4) = model.f_and_f_x_mul(&x4, u, &(id + j3 * h));
    let next = x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    let jac = id + (j1 + j2 * 2.0 + j3 * 2.0 + j4) * (h / 6.0);
    (next, jac)
}

/// F P Fᵀ when the rows of F after the first K are identity rows (F = [[F₁₁, F₁₂], [0, I]]), as
/// for an augmented model whose parameters have φ̇ = 0: K·N² + K²·N multiplications, not 2N³.
pub fn propagate_identity_tail<const N: usize, const K: usize>(
    f: &SMatrix<Real, N, N>,
    p: &SMatrix<Real, N, N>,
) -> SMatrix<Real, N, N> {
    // t = F[..K, :] · P (K × N), accumulated column by column of P (nalgebra is column-major).
    let mut t = SMatrix::<Real, K, N>::zeros();
    for c in 0..N {
        for k in 0..N {
            let pkc = p[(k, c)];
            for i in 0..K {
                t[(i, c)] += f[(i, k)] * pkc;
            }
        }
    }
    let mut out = *p;
    for i in 0..K {
        // The K × K corner t·F[..K, :]ᵀ on one triangle, so the result is exactly symmetric.
        for j in i..K {
            let mut v = 0.0;
            for c in 0..N {
                v += t[(i, c)] * f[(j, c)];
            }
            out[(i, j)] = v;
            out[(j, i)] = v;
        }
        for j in K..N {
            out[(i, j)] = t[(i, j)];
            out[(j, i)] = t[(i, j)];
        }
    }
    out
}

/// One RK4 step without the Jacobian.
pub fn rk4<const N: usize, const M: usize, const P: usize>(
    model: &impl Model<N, M, P>,
    x: &SVector<Real, N>,
    u: &SVector<Real, M>,
    h: Real,
) -> SVector<Real, N> {
    let k1 = model.f(x, u);
    let k2 = model.f(&(x + k1 * (h / 2.0)), u);
    let k3 = model.f(&(x + k2 * (h / 2.0)), u);
    let k4 = model.f(&(x + k3 * h), u);
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

fn finite<const R: usize, const C: usize>(m: &SMatrix<Real, R, C>) -> bool {
    m.iter().all(|v| v.is_finite())
}

fn symmetrize<const N: usize>(p: &SMatrix<Real, N, N>) -> SMatrix<Real, N, N> {
    (p + p.transpose()) * 0.5
}

/// The lower Cholesky factor L (L Lᵀ = S) of a symmetric positive definite S, in loops the
/// compiler unrolls for these small sizes; `None` unless S is positive definite.
fn cholesky<const N: usize>(s: &SMatrix<Real, N, N>) -> Option<SMatrix<Real, N, N>> {
    let mut l = SMatrix::<Real, N, N>::zeros();
    for j in 0..N {
        let mut d = s[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if d.is_nan() || d <= 0.0 || !d.is_finite() {
            return None;
        }
        let r = super::math::sqrt(d);
        l[(j, j)] = r;
        for i in j + 1..N {
            let mut t = s[(i, j)];
            for k in 0..j {
                t -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = t / r;
        }
    }
    Some(l)
}

/// S⁻¹ = L⁻ᵀ L⁻¹ for a symmetric positive definite S; `None` unless S is positive definite.
fn spd_inverse<const P: usize>(s: &SMatrix<Real, P, P>) -> Option<SMatrix<Real, P, P>> {
    let l = cholesky(s)?;
    let mut li = SMatrix::<Real, P, P>::zeros();
    for j in 0..P {
        li[(j, j)] = 1.0 / l[(j, j)];
        for i in j + 1..P {
            let mut t = 0.0;
            for k in j..i {
                t -= l[(i, k)] * li[(k, j)];
            }
            li[(i, j)] = t / l[(i, i)];
        }
    }
    Some(li.transpose() * li)
}

/// A covariance's Cholesky factor, repairing it when it is no longer positive definite: first
/// with a small diagonal jitter, then by resetting to the absolute diagonal.
fn chol_repaired<const N: usize>(
    p: &mut SMatrix<Real, N, N>,
) -> Option<(SMatrix<Real, N, N>, bool)> {
    if let Some(l) = cholesky(p) {
        return Some((l, false));
    }
    let scale = p
        .diagonal()
        .iter()
        .fold(0.0 as Real, |a, x| a.max(super::libm::fabs(*x)))
        .max(1e-12);
    let jittered = *p + SMatrix::<Real, N, N>::identity() * (super::tol::JITTER * scale);
    if let Some(l) = cholesky(&jittered) {
        *p = jittered;
        return Some((l, true));
    }
    let reset = SMatrix::<Real, N, N>::from_diagonal(
        &p.diagonal().map(|d| super::libm::fabs(d).max(1e-12)),
    );
    *p = reset;
    cholesky(&reset).map(|l| (l, true))
}

/// What a measurement update did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Correction {
    /// Corrected.
    Done,
    /// The innovation covariance was not positive definite: nothing changed.
    Singular,
    /// The innovation was beyond the gate: nothing changed.
    Gated,
}

/// Whether an innovation ν with inverse covariance S⁻¹ is within the gate
/// (νᵀS⁻¹ν ≤ [`INNOVATION_GATE`](super::tol::INNOVATION_GATE); NaN and overflow are not).
fn plausible<const P: usize>(innovation: &SVector<Real, P>, s_inv: &SMatrix<Real, P, P>) -> bool {
    let nis = innovation.dot(&(s_inv * innovation));
    nis <= super::tol::INNOVATION_GATE
}

/// The common state of the Kalman-type filters.
#[derive(Clone, Copy, Debug)]
pub struct Filter<const N: usize, const P: usize> {
    /// Estimate x̂.
    pub x: SVector<Real, N>,
    /// Covariance P.
    pub p: SMatrix<Real, N, N>,
    /// Process noise Q (per step).
    pub q: SMatrix<Real, N, N>,
    /// Measurement noise R.
    pub r: SMatrix<Real, P, P>,
}

impl<const N: usize, const P: usize> Filter<N, P> {
    fn clamp<const M: usize>(&mut self, model: &impl Model<N, M, P>) {
        for i in 0..N {
            if let Some((lo, hi)) = model.bounds(i) {
                let eps = super::tol::BOUND_MARGIN * (hi - lo);
                self.x[i] = self.x[i].clamp(lo + eps, hi - eps);
            }
        }
    }

    /// The measurement update with gain K = P Hᵀ S⁻¹, S = H P Hᵀ + R, and the Joseph form
    /// P⁺ = (I − K H) P (I − K H)ᵀ + K R Kᵀ, expanded as P − K H P − (K H P)ᵀ + K S Kᵀ (it holds
    /// for any gain, so the rounding in S⁻¹ cannot make P⁺ lose symmetry or its meaning) and
    /// evaluated on one triangle: P⁺ is symmetric by construction.
    fn correct(&mut self, h_x: &SMatrix<Real, P, N>, innovation: &SVector<Real, P>) -> Correction {
        let pht = self.p * h_x.transpose();
        let s = symmetrize(&(h_x * pht + self.r));
        self.update(&pht, &s, innovation)
    }

    /// [`correct`](Self::correct) for y = x[idx]: P Hᵀ is a choice of P's columns. The indices
    /// are clamped to the state (a model's `output_states` are in range; the clamp lets the
    /// compiler prove every access in bounds wherever this is not inlined with constant
    /// indices, so no step has a reachable panic).
    fn correct_selected(&mut self, idx: &[usize; P], innovation: &SVector<Real, P>) -> Correction {
        let idx = idx.map(|i| i.min(N.saturating_sub(1)));
        let pht = SMatrix::<Real, N, P>::from_fn(|i, c| self.p[(i, idx[c])]);
        let s = SMatrix::<Real, P, P>::from_fn(|a, b| {
            0.5 * (self.p[(idx[a], idx[b])] + self.p[(idx[b], idx[a])]) + self.r[(a, b)]
        });
        self.update(&pht, &s, innovation)
    }

    /// The gain and Joseph-form update from P Hᵀ and S; nothing changes when S is singular or
    /// the innovation is beyond the gate.
    fn update(
        &mut self,
        pht: &SMatrix<Real, N, P>,
        s: &SMatrix<Real, P, P>,
        innovation: &SVector<Real, P>,
    ) -> Correction {
        let Some(s_inv) = spd_inverse(s) else {
            return Correction::Singular;
        };
        if !plausible(innovation, &s_inv) {
            return Correction::Gated;
        }
        let k = pht * s_inv;
        let ks = k * s;
        self.x += k * innovation;
        for i in 0..N {
            for j in i..N {
                let mut v = self.p[(i, j)];
                for c in 0..P {
                    v -= k[(i, c)] * pht[(j, c)] + k[(j, c)] * pht[(i, c)] - ks[(i, c)] * k[(j, c)];
                }
                self.p[(i, j)] = v;
                self.p[(j, i)] = v;
            }
        }
        Correction::Done
    }

    /// EKF step: RK4 prediction with its exact Jacobian, P⁻ = F P Fᵀ + Q, Joseph-form update.
    pub fn ekf_step<const M: usize>(
        &mut self,
        model: &impl Model<N, M, P>,
        u: &SVector<Real, M>,
        y: &SVector<Real, P>,
        h: Real,
    ) -> Status {
        let saved = (self.x, self.p);
        let (x_pred, fpft) = model.predict(&self.x, &self.p, u, h).unwrap_or_else(|| {
            let (x_pred, f) = rk4_with_jacobian(model, &self.x, u, h);
            (x_pred, model.propagate(&f, &self.p))
        });
        self.x = x_pred;
        // Symmetric: the prediction is, and Q is (checked by the compiler).
        self.p = fpft + self.q;
        let status = if finite(y) {
            let innovation = y - model.h(&self.x);
            let corrected = match model.output_states() {
                Some(idx) => self.correct_selected(&idx, &innovation),
                None => self.correct(&model.h_x(&self.x), &innovation),
            };
            self.settle(corrected)
        } else {
            Status::MeasurementRejected
        };
        self.clamp(model);
        self.finish(saved, status)
    }

    /// The status of a correction: a singular S is repaired (the covariance made positive
    /// definite again), a gated measurement leaves the prediction.
    fn settle(&mut self, corrected: Correction) -> Status {
        match corrected {
            Correction::Done => Status::Ok,
            Correction::Singular => {
                let _ = chol_repaired(&mut self.p);
                Status::CovarianceRepaired
            }
            Correction::Gated => Status::MeasurementRejected,
        }
    }

    /// Keeps the step if it is finite, else restores the saved estimate and covariance.
    fn finish(&mut self, saved: (SVector<Real, N>, SMatrix<Real, N, N>), status: Status) -> Status {
        if finite(&self.x) && finite(&self.p) {
            status
        } else {
            (self.x, self.p) = saved;
            Status::NumericFailure
        }
    }

    /// The unscented prediction through the dynamics: the 2n + 1 sigma points of P's Cholesky
    /// factor through RK4, the mean taken relative to the centre point; `None` if P has no
    /// factor even repaired.
    fn ukf_predict<const M: usize>(
        &mut self,
        model: &impl Model<N, M, P>,
        u: &SVector<Real, M>,
        h: Real,
        ukf: &Ukf,
    ) -> Option<Status> {
        let (_, wc0, wi, gamma) = ukf.weights(N);
        let (l, repaired) = chol_repaired(&mut self.p)?;
        let status = if repaired {
            Status::CovarianceRepaired
        } else {
            Status::Ok
        };
        let center = rk4(model, &self.x, u, h);
        let mut plus = [SVector::<Real, N>::zeros(); N];
        let mut minus = [SVector::<Real, N>::zeros(); N];
        for k in 0..N {
            let d = l.column(k).map(|v| v * gamma); // map: no view-to-owned assert
            plus[k] = rk4(model, &(self.x + d), u, h);
            minus[k] = rk4(model, &(self.x - d), u, h);
        }
        // Mean relative to the centre point, for accuracy when wm0 is large and negative.
        let mut dmean = SVector::<Real, N>::zeros();
        for k in 0..N {
            dmean += (plus[k] - center) * wi + (minus[k] - center) * wi;
        }
        let mean = center + dmean;
        let mut p = self.q + (center - mean) * (center - mean).transpose() * wc0;
        for k in 0..N {
            let (a, b) = (plus[k] - mean, minus[k] - mean);
            p += (a * a.transpose() + b * b.transpose()) * wi;
        }
        self.x = mean;
        self.p = symmetrize(&p);
        Some(status)
    }

    /// UKF step (3.85)–(3.99) with spread α, prior β and scaling κ; when the model's outputs
    /// are states ([`Model::output_states`]) the correction uses the exact linear update.
    pub fn ukf_step<const M: usize>(
        &mut self,
        model: &impl Model<N, M, P>,
        u: &SVector<Real, M>,
        y: &SVector<Real, P>,
        h: Real,
        ukf: &Ukf,
    ) -> Status {
        let saved = (self.x, self.p);
        let (_, wc0, wi, gamma) = ukf.weights(N);
        let Some(mut status) = self.ukf_predict(model, u, h, ukf) else {
            return Status::NumericFailure;
        };
        if !finite(y) {
            self.clamp(model);
            return self.finish(saved, Status::MeasurementRejected);
        }
        // Outputs that are states (y = x[idx]) are linear: the unscented transform of a linear
        // map reproduces its mean and covariance exactly, so the correction is the Kalman one
        // with P Hᵀ = P's columns and S = H P Hᵀ + R — without a second Cholesky factor and 2n
        // output evaluations, and without the cancellation that the sigma-point sums suffer when
        // α is small (W_m0 ≈ −1/α²).
        if let Some(idx) = model.output_states() {
            let innovation = y - model.h(&self.x);
            let corrected = self.correct_selected(&idx, &innovation);
            status = match self.settle(corrected) {
                Status::Ok => status,
                other => other,
            };
            self.clamp(model);
            return self.finish(saved, status);
        }
        // Correction from sigma points redrawn around the prediction.
        let Some((l, repaired)) = chol_repaired(&mut self.p) else {
            (self.x, self.p) = saved;
            return Status::NumericFailure;
        };
        if repaired {
            status = Status::CovarianceRepaired;
        }
        let yc = model.h(&self.x);
        let mut yp = [SVector::<Real, P>::zeros(); N];
        let mut ym = [SVector::<Real, P>::zeros(); N];
        let mut dx = [SVector::<Real, N>::zeros(); N];
        let mut dy = SVector::<Real, P>::zeros();
        for k in 0..N {
            dx[k] = l.column(k).map(|v| v * gamma);
            yp[k] = model.h(&(self.x + dx[k]));
            ym[k] = model.h(&(self.x - dx[k]));
            dy += (yp[k] - yc) * wi + (ym[k] - yc) * wi;
        }
        let ymean = yc + dy;
        let mut pyy = self.r + (yc - ymean) * (yc - ymean).transpose() * wc0;
        let mut pxy = SMatrix::<Real, N, P>::zeros();
        for k in 0..N {
            let (a, b) = (yp[k] - ymean, ym[k] - ymean);
            pyy += (a * a.transpose() + b * b.transpose()) * wi;
            pxy += (dx[k] * a.transpose() - dx[k] * b.transpose()) * wi;
        }
        let Some(pyy_inv) = spd_inverse(&symmetrize(&pyy)) else {
            (self.x, self.p) = saved;
            return Status::NumericFailure;
        };
        if !plausible(&(y - ymean), &pyy_inv) {
            self.clamp(model);
            return self.finish(saved, Status::MeasurementRejected);
        }
        let k = pxy * pyy_inv;
        self.x += k * (y - ymean);
        self.p = symmetrize(&(self.p - k * pyy * k.transpose()));
        self.clamp(model);
        self.finish(saved, status)
    }
}

/// UKF parameters (α, β, κ).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ukf {
    /// Spread α.
    pub alpha: Real,
    /// Prior β (2 for Gaussians).
    pub beta: Real,
    /// Secondary scaling κ.
    pub kappa: Real,
}

impl Ukf {
    /// (W_m0, W_c0, W_i, γ = √(n + λ)) with λ = α²(n + κ) − n.
    ///
    /// n + λ is computed as α²(n + κ), never as n + λ: with α = 1e-4 and n = 6, λ rounds to −n
    /// in f32 (α²n = 6e-8 is below half of f32's spacing at 6), and n + λ would be 0.
    pub fn weights(&self, n: usize) -> (Real, Real, Real, Real) {
        let n = n as Real;
        let spread = self.alpha * self.alpha * (n + self.kappa);
        let wm0 = 1.0 - n / spread;
        let wc0 = wm0 + 1.0 - self.alpha * self.alpha + self.beta;
        let wi = 1.0 / (2.0 * spread);
        (wm0, wc0, wi, super::math::sqrt(spread))
    }
}

/// A discrete linear model x⁺ = Φx + Γu, y = Cx, for the linear Kalman filter.
#[derive(Clone, Copy, Debug)]
pub struct Linear<const N: usize, const M: usize, const P: usize> {
    /// Φ.
    pub phi: SMatrix<Real, N, N>,
    /// Γ.
    pub gamma: SMatrix<Real, N, M>,
    /// C.
    pub c: SMatrix<Real, P, N>,
}

impl<const N: usize, const P: usize> Filter<N, P> {
    /// Linear Kalman step (3.18)–(3.22), Joseph-form update.
    pub fn kalman_step<const M: usize>(
        &mut self,
        model: &Linear<N, M, P>,
        u: &SVector<Real, M>,
        y: &SVector<Real, P>,
    ) -> Status {
        let saved = (self.x, self.p);
        self.x = model.phi * self.x + model.gamma * u;
        self.p = symmetrize(&(model.phi * self.p * model.phi.transpose() + self.q));
        if !finite(y) {
            return self.finish(saved, Status::MeasurementRejected);
        }
        let innovation = y - model.c * self.x;
        let status = match self.correct(&model.c, &innovation) {
            Correction::Done => Status::Ok,
            Correction::Singular => Status::CovarianceRepaired,
            Correction::Gated => Status::MeasurementRejected,
        };
        self.finish(saved, status)
    }
}

/// A Luenberger observer discretised exactly under ZOH:
/// x̂⁺ = Φ_o x̂ + Γ_u u + Γ_y y with Φ_o = e^{(A − LC)h}.
#[derive(Clone, Copy, Debug)]
pub struct Luenberger<const N: usize, const M: usize, const P: usize> {
    /// Estimate.
    pub x: SVector<Real, N>,
    /// Φ_o.
    pub phi: SMatrix<Real, N, N>,
    /// Input gain.
    pub gamma_u: SMatrix<Real, N, M>,
    /// Output gain.
    pub gamma_y: SMatrix<Real, N, P>,
}

impl<const N: usize, const M: usize, const P: usize> Luenberger<N, M, P> {
    /// One step; a non-finite measurement is replaced by the observer's own output prediction.
    pub fn step(
        &mut self,
        u: &SVector<Real, M>,
        y: &SVector<Real, P>,
        c: &SMatrix<Real, P, N>,
    ) -> Status {
        let (y, status) = if finite(y) {
            (*y, Status::Ok)
        } else {
            (c * self.x, Status::MeasurementRejected)
        };
        let next = self.phi * self.x + self.gamma_u * u + self.gamma_y * y;
        if finite(&next) {
            self.x = next;
            status
        } else {
            Status::NumericFailure
        }
    }
}

/// The state estimator of a loop.
#[derive(Clone, Copy, Debug)]
pub enum Estimator<const NA: usize, const M: usize, const P: usize> {
    /// The measured output is the state (full state feedback, P = NA).
    None,
    /// The measured outputs are the states in another order: output i is state `order[i]`.
    Measured([usize; P]),
    /// Extended Kalman filter on the model.
    Ekf,
    /// Unscented Kalman filter on the model.
    Ukf(Ukf),
    /// Linear Kalman filter on a discrete model.
    Kalman(Linear<NA, M, P>),
    /// Luenberger observer (and the output matrix for its fallback).
    Luenberger(Luenberger<NA, M, P>, SMatrix<Real, P, NA>),
}

impl<const NA: usize, const M: usize, const P: usize> Estimator<NA, M, P> {
    /// A Luenberger observer designed by LQR on the dual (3.12)–(3.15) with weights Q_o, R_o and
    /// discretised exactly under ZOH: x̂⁺ = e^{(A−LC)h} x̂ + Γ_u u + Γ_y y.
    pub fn luenberger<const S: usize>(
        a: &Mat<S>,
        b: &Mat<S>,
        c: &Mat<S>,
        q_o: &Mat<S>,
        r_o: &Mat<S>,
        sample: Real,
        x0: SVector<Real, NA>,
    ) -> super::Result<Self> {
        let l = observer_gain(a, c, q_o, r_o)?;
        let [phi, gamma_u, gamma_y] = luenberger_discrete(a, b, c, &l, sample)?;
        let obs = Luenberger {
            x: x0,
            phi: phi.to_matrix()?,
            gamma_u: gamma_u.to_matrix()?,
            gamma_y: gamma_y.to_matrix()?,
        };
        Ok(Estimator::Luenberger(obs, c.to_matrix()?))
    }

    /// A linear Kalman filter on the ZOH discretisation of (A, B, C) (3.16)–(3.22).
    pub fn kalman<const S: usize>(
        a: &Mat<S>,
        b: &Mat<S>,
        c: &Mat<S>,
        sample: Real,
    ) -> super::Result<Self> {
        let (phi, gamma) = zoh(a, b, sample)?;
        Ok(Estimator::Kalman(Linear {
            phi: phi.to_matrix()?,
            gamma: gamma.to_matrix()?,
            c: c.to_matrix()?,
        }))
    }
}
