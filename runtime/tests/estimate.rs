//! Estimators against each other (EKF and UKF reduce to the Kalman filter on a linear model) and
//! against finite differences, plus their behaviour on bad numbers.

use ic_runtime::estimate::{rk4_with_jacobian, Filter, Linear, Model, Status, Ukf};
use nalgebra::{SMatrix, SVector};

/// A damped oscillator with a known input: linear, so every filter must agree.
struct Oscillator;
impl Model<2, 1, 1> for Oscillator {
    fn f(&self, x: &SVector<f64, 2>, u: &SVector<f64, 1>) -> SVector<f64, 2> {
        v([x[1], -4.0 * x[0] - 0.3 * x[1] + u[0]])
    }
    fn h(&self, x: &SVector<f64, 2>) -> SVector<f64, 1> {
        v([x[0]])
    }
}

/// A pendulum whose length is estimated jointly with the state; the length is bounded.
struct Pendulum;
impl Model<3, 1, 1> for Pendulum {
    fn f(&self, x: &SVector<f64, 3>, u: &SVector<f64, 1>) -> SVector<f64, 3> {
        v([
            x[1],
            -9.81 / x[2] * libm::sin(x[0]) - 0.1 * x[1] + u[0],
            0.0,
        ])
    }
    fn h(&self, x: &SVector<f64, 3>) -> SVector<f64, 1> {
        v([x[0]])
    }
    fn bounds(&self, i: usize) -> Option<(f64, f64)> {
        (i == 2).then_some((0.1, 5.0))
    }
}

const DT: f64 = 0.01;

fn v<const N: usize>(a: [f64; N]) -> SVector<f64, N> {
    SVector::from(a)
}

fn linear_equivalent() -> Linear<2, 1, 1> {
    // For a linear f the RK4 step is exactly x⁺ = Φx + Γu with Φ its Jacobian.
    let (_, phi) = rk4_with_jacobian(&Oscillator, &SVector::zeros(), &SVector::zeros(), DT);
    let gamma = ic_runtime::estimate::rk4(&Oscillator, &SVector::zeros(), &v([1.0]), DT);
    Linear {
        phi,
        gamma: SMatrix::<f64, 2, 1>::new(gamma[0], gamma[1]),
        c: SMatrix::<f64, 1, 2>::new(1.0, 0.0),
    }
}

fn filter() -> Filter<2, 1> {
    Filter {
        x: v([0.5, -0.2]),
        p: SMatrix::identity() * 0.3,
        q: SMatrix::identity() * 1e-4,
        r: SMatrix::identity() * 1e-2,
    }
}

fn measurement(k: usize) -> (SVector<f64, 1>, SVector<f64, 1>) {
    let t = k as f64 * DT;
    (
        v([libm::sin(3.0 * t)]),
        v([0.3 * libm::cos(2.0 * t) + 0.05 * libm::sin(17.0 * t)]),
    )
}

#[test]
fn ekf_on_a_linear_model_is_the_kalman_filter() {
    let lin = linear_equivalent();
    let (mut kf, mut ekf) = (filter(), filter());
    for k in 0..500 {
        let (u, y) = measurement(k);
        assert_eq!(kf.kalman_step(&lin, &u, &y), Status::Ok);
        assert_eq!(ekf.ekf_step(&Oscillator, &u, &y, DT), Status::Ok);
        assert!(
            (kf.x - ekf.x).norm() < 1e-7,
            "step {k}: {} vs {}",
            kf.x,
            ekf.x
        );
        assert!((kf.p - ekf.p).norm() < 1e-7);
    }
}

#[test]
fn ukf_on_a_linear_model_is_the_kalman_filter() {
    let lin = linear_equivalent();
    let (mut kf, mut ukf) = (filter(), filter());
    let params = Ukf {
        alpha: 1.0,
        beta: 2.0,
        kappa: 1.0,
    };
    for k in 0..500 {
        let (u, y) = measurement(k);
        kf.kalman_step(&lin, &u, &y);
        assert_eq!(ukf.ukf_step(&Oscillator, &u, &y, DT, &params), Status::Ok);
        assert!(
            (kf.x - ukf.x).norm() < 1e-9,
            "step {k}: {} vs {}",
            kf.x,
            ukf.x
        );
        assert!((kf.p - ukf.p).norm() < 1e-9);
    }
}

#[test]
fn rk4_jacobian_matches_finite_differences() {
    let x = SVector::<f64, 3>::new(0.7, -0.3, 0.9);
    let u = SVector::<f64, 1>::new(0.2);
    let (_, jac) = rk4_with_jacobian(&Pendulum, &x, &u, 0.02);
    for j in 0..3 {
        let e = 1e-6;
        let (mut xp, mut xm) = (x, x);
        xp[j] += e;
        xm[j] -= e;
        let fd = (ic_runtime::estimate::rk4(&Pendulum, &xp, &u, 0.02)
            - ic_runtime::estimate::rk4(&Pendulum, &xm, &u, 0.02))
            / (2.0 * e);
        assert!((jac.column(j) - fd).norm() < 1e-6, "column {j}");
    }
}

fn simulate_pendulum(
    steps: usize,
    mut filter_step: impl FnMut(&SVector<f64, 1>, &SVector<f64, 1>) -> SVector<f64, 3>,
) -> SVector<f64, 3> {
    let mut truth = SVector::<f64, 3>::new(0.4, 0.0, 1.3);
    let mut est = SVector::zeros();
    for k in 0..steps {
        let u = v([0.5 * libm::sin(1.3 * k as f64 * DT)]);
        truth = ic_runtime::estimate::rk4(&Pendulum, &truth, &u, DT);
        est = filter_step(&u, &v([truth[0]]));
    }
    est
}

#[test]
fn ekf_and_ukf_estimate_a_pendulum_length() {
    let start = Filter {
        x: SVector::<f64, 3>::new(0.4, 0.0, 0.8),
        p: SMatrix::<f64, 3, 3>::from_diagonal(&v([0.01, 0.01, 0.5])),
        q: SMatrix::<f64, 3, 3>::from_diagonal(&v([1e-8, 1e-8, 1e-9])),
        r: SMatrix::identity() * 1e-6,
    };
    let mut ekf = start;
    let est = simulate_pendulum(3000, |u, y| {
        ekf.ekf_step(&Pendulum, u, y, DT);
        ekf.x
    });
    assert!((est[2] - 1.3).abs() < 0.01, "EKF length {}", est[2]);
    let mut ukf = start;
    let params = Ukf {
        alpha: 1e-3,
        beta: 2.0,
        kappa: 0.0,
    };
    let est = simulate_pendulum(3000, |u, y| {
        ukf.ukf_step(&Pendulum, u, y, DT, &params);
        ukf.x
    });
    assert!((est[2] - 1.3).abs() < 0.01, "UKF length {}", est[2]);
}

#[test]
fn nan_measurement_is_rejected_without_corrupting_the_state() {
    let (mut f, mut g) = (filter(), filter());
    let u = v([0.1]);
    assert_eq!(
        f.ekf_step(&Oscillator, &u, &v([f64::NAN]), DT),
        Status::MeasurementRejected
    );
    // Prediction only: the same as a filter that never saw a measurement.
    let lin = linear_equivalent();
    g.x = lin.phi * g.x + lin.gamma * u;
    assert!((f.x - g.x).norm() < 1e-12);
    assert!(f.x.iter().all(|v| v.is_finite()));
    let mut u_f = filter();
    assert_eq!(
        u_f.ukf_step(
            &Oscillator,
            &u,
            &v([f64::INFINITY]),
            DT,
            &Ukf {
                alpha: 1e-3,
                beta: 2.0,
                kappa: 0.0
            }
        ),
        Status::MeasurementRejected
    );
}

#[test]
fn estimated_parameters_stay_in_bounds_and_bad_covariances_are_repaired() {
    let mut f = Filter {
        x: SVector::<f64, 3>::new(0.1, 0.0, 0.2),
        p: SMatrix::identity() * 10.0,
        q: SMatrix::zeros(),
        r: SMatrix::identity() * 1e-6,
    };
    // A wildly wrong measurement pushes the length estimate hard.
    for _ in 0..20 {
        f.ekf_step(&Pendulum, &SVector::zeros(), &v([3.0]), DT);
        assert!(f.x[2] > 0.1 && f.x[2] < 5.0, "length {}", f.x[2]);
    }
    let mut g = filter();
    g.p = SMatrix::<f64, 2, 2>::new(1.0, 2.0, 2.0, 1.0); // indefinite
    let status = g.ukf_step(
        &Oscillator,
        &SVector::zeros(),
        &v([0.1]),
        DT,
        &Ukf {
            alpha: 1e-3,
            beta: 2.0,
            kappa: 0.0,
        },
    );
    assert_eq!(status, Status::CovarianceRepaired);
    assert!(g.x.iter().chain(g.p.iter()).all(|v| v.is_finite()));
}

/// The pendulum with its output declared a state selection: the UKF then corrects with the
/// exact linear update instead of redrawn sigma points.
struct SelectedPendulum;
impl Model<3, 1, 1> for SelectedPendulum {
    fn f(&self, x: &SVector<f64, 3>, u: &SVector<f64, 1>) -> SVector<f64, 3> {
        Pendulum.f(x, u)
    }
    fn h(&self, x: &SVector<f64, 3>) -> SVector<f64, 1> {
        Pendulum.h(x)
    }
    fn bounds(&self, i: usize) -> Option<(f64, f64)> {
        Pendulum.bounds(i)
    }
    fn output_states(&self) -> Option<[usize; 1]> {
        Some([0])
    }
}

/// For a linear output the unscented transform is exact, so the UKF's linear correction and
/// its sigma-point correction are the same filter: with a spread that keeps the sigma-point
/// sums well conditioned they agree to rounding over many steps.
#[test]
fn ukf_linear_output_correction_equals_the_sigma_point_one() {
    let start = Filter {
        x: SVector::<f64, 3>::new(0.3, 0.0, 1.0),
        p: SMatrix::from_diagonal(&SVector::<f64, 3>::new(0.1, 0.1, 0.2)),
        q: SMatrix::from_diagonal(&SVector::<f64, 3>::new(1e-6, 1e-6, 1e-8)),
        r: SMatrix::identity() * 1e-4,
    };
    let params = Ukf {
        alpha: 0.5,
        beta: 2.0,
        kappa: 0.0,
    };
    let (mut sigma, mut linear) = (start, start);
    let mut worst = 0.0f64;
    simulate_pendulum(500, |u, y| {
        sigma.ukf_step(&Pendulum, u, y, DT, &params);
        linear.ukf_step(&SelectedPendulum, u, y, DT, &params);
        let scale = 1.0 + sigma.x.norm() + sigma.p.norm();
        worst = worst.max(((sigma.x - linear.x).norm() + (sigma.p - linear.p).norm()) / scale);
        linear.x
    });
    assert!(worst < 1e-9, "the two corrections differ by {worst:e}");
    assert!((linear.x[2] - 1.3).abs() < 0.05, "length {}", linear.x[2]);
}

/// The innovation gate (#40): a finite measurement 10⁹ innovation standard deviations from the
/// prediction (a corrupt 1e308 or a value no sensor gives) is rejected as a NaN one is, by every
/// Kalman-type filter, leaving exactly the prediction; one 10⁷ deviations away (νᵀS⁻¹ν = 1e14,
/// under the gate of 1e16) is still a measurement.
#[test]
fn implausible_innovations_are_gated() {
    let u = v([0.1]);
    let lin = linear_equivalent();
    let ukf = Ukf {
        alpha: 1e-3,
        beta: 2.0,
        kappa: 0.0,
    };
    // S = H P⁻ Hᵀ + R ≈ 0.31 here, so σ_ν ≈ 0.56.
    let sigma = {
        let f = filter();
        let p = lin.phi * f.p * lin.phi.transpose() + f.q;
        (p[(0, 0)] + f.r[(0, 0)]).sqrt()
    };
    let step = |y: f64| {
        let (mut k, mut e, mut s) = (filter(), filter(), filter());
        [
            (k.kalman_step(&lin, &u, &v([y])), k.x),
            (e.ekf_step(&Oscillator, &u, &v([y]), DT), e.x),
            (s.ukf_step(&Oscillator, &u, &v([y]), DT, &ukf), s.x),
        ]
    };
    let nan = step(f64::NAN);
    for y in [1e308, 1e9 * sigma] {
        for ((status, x), (_, x_nan)) in step(y).iter().zip(&nan) {
            assert_eq!(*status, Status::MeasurementRejected, "y = {y:e}");
            assert_eq!(x, x_nan, "y = {y:e}: not the prediction");
        }
    }
    for (status, x) in step(1e7 * sigma) {
        assert_eq!(status, Status::Ok);
        assert!(x.iter().all(|v| v.is_finite()));
    }
}
