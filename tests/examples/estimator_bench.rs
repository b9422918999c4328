//! Per-step cost of the EKF and UKF on the rotational pendulum's augmented model (6 states,
//! (5.15)): the runtime's filter with the generated model and its exact Jacobians, against the
//! same filter with finite-difference Jacobians (the in-house generic baseline), side by side.
//!
//! Run: `cargo run --release -p icc-tests --example estimator_bench`

use std::hint::black_box;
use std::time::Instant;

use ic_runtime::estimate::{Filter, Model, Ukf};
use icc_gen_rotpen::smh_ukf as c;
use nalgebra::{SMatrix, SVector};

struct FiniteDifference(c::Model);
impl Model<6, 1, 2> for FiniteDifference {
    fn f(&self, x: &SVector<f64, 6>, u: &SVector<f64, 1>) -> SVector<f64, 6> {
        self.0.f(x, u)
    }
    fn h(&self, x: &SVector<f64, 6>) -> SVector<f64, 2> {
        self.0.h(x)
    }
}

fn filter() -> Filter<6, 2> {
    Filter {
        x: SVector::from([0.0, 0.04, 0.0, 0.0, 0.25, 0.3]),
        p: SMatrix::from_fn(|i, j| c::P0[i][j]),
        q: SMatrix::from_fn(|i, j| c::Q[i][j]),
        r: SMatrix::from_fn(|i, j| c::R[i][j]),
    }
}

fn time(name: &str, mut step: impl FnMut(usize)) -> f64 {
    let iters = 100_000;
    for k in 0..2000 {
        step(k);
    }
    let mut batches = Vec::new();
    for b in 0..20 {
        let t = Instant::now();
        for k in 0..iters / 20 {
            step(b * 1000 + k);
        }
        batches.push(t.elapsed().as_secs_f64() * 1e9 / (iters / 20) as f64);
    }
    batches.sort_by(f64::total_cmp);
    let median = batches[batches.len() / 2];
    println!("| {name} | {median:.0} |");
    median
}

fn main() {
    let exact = c::Model {
        params: c::DESIGN_PARAMS,
    };
    let generic = FiniteDifference(exact);
    let y = |k: usize| {
        SVector::<f64, 2>::new(
            0.001 * (k as f64 * 0.01).sin(),
            0.04 + 0.001 * (k as f64 * 0.013).cos(),
        )
    };
    let u = |k: usize| SVector::<f64, 1>::new(0.01 * (k as f64 * 0.007).sin());
    println!("| step (rotpen, 6-state augmented model) | ns per step (median) |");
    println!("|---|---|");
    let mut f = filter();
    let e = time("EKF, generated exact Jacobian", |k| {
        if k % 1000 == 0 {
            f = filter();
        }
        black_box(f.ekf_step(&exact, &u(k), &y(k), c::SAMPLE));
    });
    let mut f = filter();
    let g = time("EKF, generic finite-difference Jacobian", |k| {
        if k % 1000 == 0 {
            f = filter();
        }
        black_box(f.ekf_step(&generic, &u(k), &y(k), c::SAMPLE));
    });
    let mut f = filter();
    let params = Ukf {
        alpha: 1e-3,
        ..c::UKF
    };
    let uk = time("UKF (α = 1e-3, β = 2, κ = 0)", |k| {
        if k % 1000 == 0 {
            f = filter();
        }
        black_box(f.ukf_step(&exact, &u(k), &y(k), c::SAMPLE, &params));
    });
    let xs = SVector::<f64, 6>::from([0.01, 0.04, 0.1, -0.2, 0.25, 0.3]);
    let us = SVector::<f64, 1>::new(0.01);
    time("component: f_aug", |k| {
        black_box(exact.f(&black_box(xs), &SVector::<f64, 1>::new(k as f64 * 1e-9)));
    });
    time("component: f_aug_x", |k| {
        black_box(exact.f_x(&black_box(xs), &SVector::<f64, 1>::new(k as f64 * 1e-9)));
    });
    time("component: RK4 step with exact Jacobian", |k| {
        black_box(ic_runtime::estimate::rk4_with_jacobian(
            &exact,
            &black_box(xs),
            &SVector::<f64, 1>::new(k as f64 * 1e-9),
            c::SAMPLE,
        ));
    });
    let (_, fj) = ic_runtime::estimate::rk4_with_jacobian(&exact, &xs, &us, c::SAMPLE);
    let p0 = filter().p;
    time("component: F P Fᵀ (identity tail)", |_| {
        black_box(exact.propagate(&black_box(fj), &black_box(p0)));
    });
    time("component: F P Fᵀ (dense)", |_| {
        black_box(black_box(fj) * black_box(p0) * black_box(fj).transpose());
    });
    time("component: h_aug_x", |_| {
        black_box(exact.h_x(&black_box(xs)));
    });
    println!("\nEKF speed-up of the generated model over the generic baseline: {:.1}×; UKF/EKF cost ratio {:.1}", g / e, uk / e);
}
