//! kfilter's EKF on the augmented rotary pendulum, written as a kfilter user writes it: the
//! model from the thesis' Lagrangian (5.2)–(5.4) by hand (M(q) q̈ = rhs, its Jacobian by
//! ∂q̈/∂z = M⁻¹ (∂rhs/∂z − ∂M/∂z q̈) with every partial derivative written out), the RK4 step
//! with its exact Jacobian by the chain rule, and kfilter's `Kalman1M` doing F P Fᵀ + Q and the
//! update with y = [θ, α]. The same parameters, Q and R as icc's `rotpen.ekf_step`. And
//! oxictl's continuous-time LQR solver on the 4-state pendulum of icc's `care4`.

use kfilter::kalman::{Kalman1M, KalmanFilter, KalmanPredictInput};
use kfilter::measurement::LinearMeasurement;
use kfilter::system::{NonLinearSystem, StepReturn};
use nalgebra034::{SMatrix, SVector};

/// Table 5.1's fixed parameters (the estimated m_p and l_p are states).
const J_R: f64 = 0.001;
const L_R: f64 = 0.216;
const J_P: f64 = 0.008;
const D_R: f64 = 0.0024;
const D_P: f64 = 0.0024;
const G: f64 = 9.81;
/// The step, s.
const H: f64 = 0.001;

type V6 = SVector<f64, 6>;
type M6 = SMatrix<f64, 6, 6>;

/// ẋ for x = [θ, α, θ̇, α̇, m_p, l_p], and ∂ẋ/∂x.
fn dynamics(x: &V6, u: f64) -> (V6, M6) {
    let (alpha, td, ad, m, l) = (x[1], x[2], x[3], x[4], x[5]);
    let (s, c) = alpha.sin_cos();
    // M(q) and the right-hand side Q + ∂T/∂q − ∂V/∂q − (∂p/∂q) q̇.
    let m00 = J_R + m * L_R * L_R + m * l * l * s * s;
    let m01 = -m * L_R * l * c;
    let m11 = J_P + m * l * l;
    let r0 = u - D_R * td - (2.0 * m * l * l * s * c * td + m * L_R * l * s * ad) * ad;
    let r1 = -D_P * ad + m * l * l * s * c * td * td + m * G * l * s;
    let det = m00 * m11 - m01 * m01;
    let solve = |a: f64, b: f64| ((m11 * a - m01 * b) / det, (m00 * b - m01 * a) / det);
    let (q0, q1) = solve(r0, r1);
    // Per variable z: (∂M/∂z as m00, m01, m11; ∂rhs/∂z as r0, r1).
    let cc = c * c - s * s;
    let partials = [
        // α
        (
            (2.0 * m * l * l * s * c, m * L_R * l * s, 0.0),
            (
                -(2.0 * m * l * l * cc * td + m * L_R * l * c * ad) * ad,
                m * l * l * cc * td * td + m * G * l * c,
            ),
        ),
        // θ̇
        (
            (0.0, 0.0, 0.0),
            (
                -D_R - 2.0 * m * l * l * s * c * ad,
                2.0 * m * l * l * s * c * td,
            ),
        ),
        // α̇
        (
            (0.0, 0.0, 0.0),
            (
                -(2.0 * m * l * l * s * c * td + 2.0 * m * L_R * l * s * ad),
                -D_P,
            ),
        ),
        // m_p
        (
            (L_R * L_R + l * l * s * s, -L_R * l * c, l * l),
            (
                -(2.0 * l * l * s * c * td + L_R * l * s * ad) * ad,
                l * l * s * c * td * td + G * l * s,
            ),
        ),
        // l_p
        (
            (2.0 * m * l * s * s, -m * L_R * c, 2.0 * m * l),
            (
                -(4.0 * m * l * s * c * td + m * L_R * s * ad) * ad,
                2.0 * m * l * s * c * td * td + m * G * s,
            ),
        ),
    ];
    let mut jac = M6::zeros();
    jac[(0, 2)] = 1.0;
    jac[(1, 3)] = 1.0;
    for (k, ((dm00, dm01, dm11), (dr0, dr1))) in partials.into_iter().enumerate() {
        let (a, b) = solve(dr0 - (dm00 * q0 + dm01 * q1), dr1 - (dm01 * q0 + dm11 * q1));
        jac[(2, k + 1)] = a;
        jac[(3, k + 1)] = b;
    }
    (V6::from([td, ad, q0, q1, 0.0, 0.0]), jac)
}

/// kfilter's step function: one RK4 step of H with its exact Jacobian, and Q.
fn step(x: V6, u: SVector<f64, 1>) -> StepReturn<f64, 6> {
    let id = M6::identity();
    let (k1, j1) = dynamics(&x, u[0]);
    let (k2, j2) = dynamics(&(x + k1 * (H / 2.0)), u[0]);
    let j2 = j2 * (id + j1 * (H / 2.0));
    let (k3, j3) = dynamics(&(x + k2 * (H / 2.0)), u[0]);
    let j3 = j3 * (id + j2 * (H / 2.0));
    let (k4, j4) = dynamics(&(x + k3 * H), u[0]);
    let j4 = j4 * (id + j3 * H);
    StepReturn {
        state: x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (H / 6.0),
        jacobian: id + (j1 + j2 * 2.0 + j3 * 2.0 + j4) * (H / 6.0),
        covariance: M6::from_fn(|i, j| crate::aug::Q[i][j]),
    }
}

/// A peer's EKF on the same model, stepped like icc's.
pub trait PeerFilter {
    /// One predict and update; false if the peer reports an error.
    fn step(&mut self, u: &[f64; 1], y: &[f64; 2]) -> bool;
    /// The estimate and the covariance, row by row.
    fn state(&self) -> Vec<f64>;
}

/// kfilter's EKF, started where [`crate::rotpen_filter`] starts.
pub struct KFilter(
    Kalman1M<f64, 6, 1, 2, NonLinearSystem<f64, 6, 1>, LinearMeasurement<f64, 6, 2>>,
);

impl KFilter {
    /// A fresh filter.
    pub fn new() -> KFilter {
        let f = crate::rotpen_filter();
        let mut h = SMatrix::<f64, 2, 6>::zeros();
        h[(0, 0)] = 1.0;
        h[(1, 1)] = 1.0;
        KFilter(Kalman1M::new_ekf_with_input(
            step,
            h,
            SMatrix::from_fn(|i, j| f.r[(i, j)]),
            V6::from_fn(|i, _| f.x[i]),
            M6::from_fn(|i, j| f.p[(i, j)]),
        ))
    }
}

impl PeerFilter for KFilter {
    fn step(&mut self, u: &[f64; 1], y: &[f64; 2]) -> bool {
        self.0.predict(SVector::from(*u)).is_ok() && self.0.update(SVector::from(*y)).is_ok()
    }

    fn state(&self) -> Vec<f64> {
        let (x, p) = (self.0.state(), self.0.covariance());
        let rows = (0..6).flat_map(|r| (0..6).map(move |c| (r, c)));
        x.iter().copied().chain(rows.map(|rc| p[rc])).collect()
    }
}

/// oxictl's `solve_care` for `care4`'s problem (A, B of the upright pendulum, the LQR Q and R),
/// run for `iterations` of its Riccati-ODE iteration: its P and the Frobenius norm of the
/// Riccati residual A'P + PA − PBR⁻¹B'P + Q at that P.
pub fn oxictl_care(
    a: &[[f64; 4]; 4],
    b: &[[f64; 1]; 4],
    q: &[[f64; 4]; 4],
    r: f64,
    iterations: usize,
) -> Option<([[f64; 4]; 4], f64)> {
    use oxictl::core::matrix::Matrix;
    let (am, bm, qm) = (
        Matrix { data: *a },
        Matrix { data: *b },
        Matrix { data: *q },
    );
    let rm = Matrix { data: [[r]] };
    let p = oxictl::state_feedback::continuous_lqr::solve_care(&am, &bm, &qm, &rm, iterations)?;
    let p = p.data;
    let mut sum = 0.0;
    for i in 0..4 {
        for j in 0..4 {
            let mut v = q[i][j];
            for k in 0..4 {
                v += a[k][i] * p[k][j] + p[i][k] * a[k][j];
            }
            let (pb_i, pb_j): (f64, f64) = (
                (0..4).map(|k| p[i][k] * b[k][0]).sum(),
                (0..4).map(|k| p[j][k] * b[k][0]).sum(),
            );
            v -= pb_i * pb_j / r;
            sum += v * v;
        }
    }
    Some((p, sum.sqrt()))
}

/// oxictl's EKF on the same model: its API takes the discrete step and its Jacobian as two
/// functions, so, as an oxictl user writes it, the RK4 step with its chain-rule Jacobian above
/// serves both (the stages are computed twice per prediction), with y = [θ, α] by hand.
pub struct OxFilter(oxictl::estimator::ekf::Ekf<f64, 6, 2, 1>);

fn ox_f(x: &[f64; 6], u: &[f64; 1]) -> [f64; 6] {
    let s = step(V6::from(*x), SVector::from(*u)).state;
    core::array::from_fn(|i| s[i])
}

fn ox_f_jac(x: &[f64; 6], u: &[f64; 1]) -> oxictl::core::matrix::Matrix<f64, 6, 6> {
    let j = step(V6::from(*x), SVector::from(*u)).jacobian;
    oxictl::core::matrix::Matrix {
        data: core::array::from_fn(|r| core::array::from_fn(|c| j[(r, c)])),
    }
}

fn ox_h(x: &[f64; 6]) -> [f64; 2] {
    [x[0], x[1]]
}

fn ox_h_jac(_: &[f64; 6]) -> oxictl::core::matrix::Matrix<f64, 2, 6> {
    let mut h = oxictl::core::matrix::Matrix::zeros();
    h.data[0][0] = 1.0;
    h.data[1][1] = 1.0;
    h
}

/// Q, R, x₀ and P₀ of [`crate::rotpen_filter`] in oxictl's matrices: where both oxictl filters
/// start.
#[allow(clippy::type_complexity)]
fn ox_start() -> (
    oxictl::core::matrix::Matrix<f64, 6, 6>,
    oxictl::core::matrix::Matrix<f64, 2, 2>,
    [f64; 6],
    oxictl::core::matrix::Matrix<f64, 6, 6>,
) {
    use oxictl::core::matrix::Matrix;
    let f = crate::rotpen_filter();
    (
        Matrix {
            data: crate::aug::Q,
        },
        Matrix {
            data: core::array::from_fn(|r| core::array::from_fn(|c| f.r[(r, c)])),
        },
        core::array::from_fn(|i| f.x[i]),
        Matrix {
            data: core::array::from_fn(|r| core::array::from_fn(|c| f.p[(r, c)])),
        },
    )
}

impl OxFilter {
    /// A fresh filter, started where [`crate::rotpen_filter`] starts.
    pub fn new() -> OxFilter {
        let (q, r, x0, p0) = ox_start();
        OxFilter(oxictl::estimator::ekf::Ekf::new(
            q, r, ox_f, ox_f_jac, ox_h, ox_h_jac, x0, p0,
        ))
    }
}

impl PeerFilter for OxFilter {
    /// False if oxictl reports a singular S.
    fn step(&mut self, u: &[f64; 1], y: &[f64; 2]) -> bool {
        self.0.predict(u);
        self.0.update(y).is_some()
    }

    fn state(&self) -> Vec<f64> {
        let p = self.0.covariance();
        let x = self.0.state();
        x.iter()
            .copied()
            .chain(p.data.iter().flatten().copied())
            .collect()
    }
}

/// oxictl's UKF on the same augmented pendulum, started where [`crate::rotpen_filter`] starts,
/// with the RK4 step as its transition and y = [θ, α], at icc's `rotpen.ukf_step` spread
/// (α 1e-4, β 2, κ 0).
pub struct OxUkf(oxictl::estimator::ukf::Ukf<f64, 6, 2, 1>);

impl OxUkf {
    /// A fresh filter.
    pub fn new() -> OxUkf {
        let (q, r, x0, p0) = ox_start();
        let ukf = crate::ukf_params();
        OxUkf(oxictl::estimator::ukf::Ukf::new(
            q, r, ox_f, ox_h, x0, p0, ukf.alpha, ukf.beta, ukf.kappa,
        ))
    }
}

impl PeerFilter for OxUkf {
    /// False if oxictl's Cholesky or S⁻¹ fails.
    fn step(&mut self, u: &[f64; 1], y: &[f64; 2]) -> bool {
        self.0.predict(u) && self.0.update(y).is_some()
    }

    fn state(&self) -> Vec<f64> {
        let p = self.0.covariance();
        let x = self.0.state();
        x.iter()
            .copied()
            .chain(p.data.iter().flatten().copied())
            .collect()
    }
}

/// oxictl's self-triggered LQR (`networked::self_triggered::SelfTriggeredLqr`) as its users
/// set it up: the gain K of u = −K x, the spectral norm of the closed-loop matrix A − B K, and
/// its trigger threshold σ; the next update comes ln(1 + σ) / ‖A − BK‖ after the last one, between 1 ms and
/// 1 s.
pub struct OxSelfTriggered {
    lqr: oxictl::networked::self_triggered::SelfTriggeredLqr<f64, 4>,
    /// ‖A − BK‖₂.
    pub a_cl_norm: f64,
}

impl OxSelfTriggered {
    /// The controller for (A, B), gain K, threshold σ and start x0; `None` when oxictl refuses
    /// the set-up.
    pub fn new(
        a: &[[f64; 4]; 4],
        b: &[[f64; 1]; 4],
        k: [f64; 4],
        sigma: f64,
        x0: [f64; 4],
    ) -> Option<Self> {
        use oxictl::networked::self_triggered::{LqrGain, SelfTrigger, SelfTriggeredLqr};
        let acl: [[f64; 4]; 4] =
            std::array::from_fn(|i| std::array::from_fn(|j| a[i][j] - b[i][0] * k[j]));
        let trigger = SelfTrigger::new(sigma, 1e-3, 1.0).ok()?;
        let a_cl_norm = spectral_norm(&acl);
        let lqr = SelfTriggeredLqr::new(LqrGain { k }, trigger, a_cl_norm, x0).ok()?;
        Some(OxSelfTriggered { lqr, a_cl_norm })
    }

    /// The command at `t` (s) for the true state `x`, and whether oxictl updated it.
    pub fn update(&mut self, x: &[f64; 4], t: f64) -> (f64, bool) {
        match self.lqr.update(x, t * 1000.0) {
            Ok((u, next)) => (u, next.is_some()),
            Err(_) => (f64::NAN, false),
        }
    }
}

/// ‖M‖₂, the largest singular value.
fn spectral_norm(m: &[[f64; 4]; 4]) -> f64 {
    nalgebra::Matrix4::from_fn(|i, j| m[i][j])
        .singular_values()
        .max()
}
