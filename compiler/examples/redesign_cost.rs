//! The cost of a redesign at an event (LQR warm-started from the previous P, steady state, hold
//! and predictor, then discretisation), for the rotational pendulum (4 states) and TUlip
//! (6 states), as a fraction of the minimum open-loop interval Δmin.
//!
//! Run: `cargo run --release -p icc --example redesign_cost`

use std::hint::black_box;
use std::time::Instant;

use ic_runtime::control::Matrices;
use ic_runtime::dense::Mat;
use ic_runtime::design::{design, HoldSpec, Problem};
use ic_runtime::redesign::redesign;

const S: usize = 12;
type M = Mat<S>;

fn mat(m: &[Vec<f64>]) -> M {
    M::from_fn(m.len(), m[0].len(), |i, j| m[i][j]).expect("fits")
}

fn problem(file: &str, controller: &str) -> (Problem<S>, f64, f64, usize) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(file);
    let model = icc::load(&path).1.expect("valid model");
    let c = model.controller(controller).expect("controller");
    let plant = &model.plants[c.design_plant];
    let mut d = icc::mechanics::derive(plant);
    let lin = icc::design::linearize(plant, &mut d, &plant.param_values(c.param_set.as_deref()));
    let hold = icc::design::hold_spec(&c.law);
    let dmin = match &c.law {
        icc::ir::Law::Intermittent { trigger, .. } => trigger.min_interval,
        icc::ir::Law::Continuous => c.sample,
    };
    let pr = Problem {
        a: mat(&lin.a),
        b: mat(&lin.b),
        c: mat(&lin.c),
        q: mat(&c.lqr_q),
        r: mat(&c.lqr_r),
        hold,
        delay: c.delay,
        integrators: 0,
    };
    (pr, dmin, c.sample, (c.delay / c.sample).round() as usize)
}

fn time<const N: usize, const P: usize, const H: usize>(name: &str, file: &str, controller: &str) {
    let (pr, dmin, sample, delay_steps) = problem(file, controller);
    let first = design(&pr, None).expect("design");
    let base: Matrices<N, 1, P, H> = match Matrices::from_design(
        &first,
        &pr.a,
        &pr.b,
        sample,
        delay_steps,
        matches!(pr.hold, HoldSpec::SystemMatched),
    ) {
        Ok(m) => m,
        Err(e) => panic!("{name}: {e:?}"),
    };
    let mut changed = pr;
    changed.a = pr.a.scale(1.01);
    let iters = 2000;
    let (mut cold, mut warm) = (Vec::new(), Vec::new());
    for _ in 0..iters {
        let t = Instant::now();
        black_box(design(black_box(&changed), None).expect("cold"));
        cold.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        black_box(redesign(black_box(&changed), &base, sample, delay_steps).expect("warm"));
        warm.push(t.elapsed().as_secs_f64());
    }
    cold.sort_by(f64::total_cmp);
    warm.sort_by(f64::total_cmp);
    let (c, w) = (cold[iters / 2], warm[iters / 2]);
    println!(
        "| {name} | {:.1} | {:.1} | {:.0} | {:.4} % |",
        c * 1e6,
        w * 1e6,
        dmin * 1e3,
        100.0 * w / dmin
    );
}

fn main() {
    println!("| controller | cold design µs (median) | redesign at event µs (median) | Δmin ms | redesign / Δmin |");
    println!("|---|---|---|---|---|");
    time::<4, 2, 4>("rotpen smh (§5.3)", "models/rotpen.icm", "smh_ekf");
    time::<4, 2, 2>("rotpen itc (§5.3)", "models/rotpen.icm", "itc_ekf");
    time::<4, 2, 4>(
        "rotpen smh real-time (§5.4)",
        "models/rotpen.icm",
        "rt_smh_ekf",
    );
    time3();
}

/// TUlip has three inputs.
fn time3() {
    let (pr, dmin, sample, delay_steps) = problem("models/tulip.icm", "ice_medium");
    let first = design(&pr, None).expect("design");
    let base: Matrices<6, 3, 3, 6> =
        Matrices::from_design(&first, &pr.a, &pr.b, sample, delay_steps, true).expect("fits");
    let mut changed = pr;
    changed.a = pr.a.scale(1.01);
    let mut warm = Vec::new();
    for _ in 0..2000 {
        let t = Instant::now();
        black_box(redesign(black_box(&changed), &base, sample, delay_steps).expect("warm"));
        warm.push(t.elapsed().as_secs_f64());
    }
    warm.sort_by(f64::total_cmp);
    let w = warm[1000];
    let t = Instant::now();
    black_box(design(&changed, None).expect("cold"));
    let c = t.elapsed().as_secs_f64();
    println!(
        "| TUlip ICe (Table 4.2) | {:.1} | {:.1} | {:.0} | {:.4} % |",
        c * 1e6,
        w * 1e6,
        dmin * 1e3,
        100.0 * w / dmin
    );
}
