//! Multi-input, multi-output intermittent control: TUlip's design model (4.10), three inputs and
//! six states, under event-driven SMH IC with the Table 4.2 timing, recovers from an initial lean.

use ic_runtime::control::{Intermittent, Matrices, Timing, Trigger};
use ic_runtime::dense::Mat;
use ic_runtime::design::{design, HoldSpec, Problem};
use nalgebra::{SMatrix, SVector};

type M = Mat<16>;

fn mat(m: &[Vec<f64>]) -> M {
    M::from_fn(m.len(), m[0].len(), |i, j| m[i][j]).unwrap()
}

#[test]
fn tulip_ice_balances_from_a_lean() {
    let model = icc::load(std::path::Path::new("../models/tulip.icm"))
        .1
        .expect("valid");
    let c = model.controller("ice_medium").unwrap();
    let plant = &model.plants[c.design_plant];
    let mut d = icc::mechanics::derive(plant);
    let lin = icc::design::linearize(plant, &mut d, &plant.param_values(None));
    let pr = Problem {
        a: mat(&lin.a),
        b: mat(&lin.b),
        c: mat(&lin.c),
        q: mat(&c.lqr_q),
        r: mat(&c.lqr_r),
        hold: HoldSpec::SystemMatched,
        delay: c.delay,
        integrators: 0,
    };
    let delay_steps = (c.delay / c.sample).round() as usize;
    let des = design(&pr, None).expect("design");
    let m: Matrices<6, 3, 6, 6> =
        Matrices::from_design(&des, &pr.a, &pr.b, c.sample, delay_steps, true).unwrap();
    let icc::ir::Law::Intermittent { trigger, .. } = &c.law else {
        panic!()
    };
    let timing = Timing {
        sample: c.sample,
        min_steps: (trigger.min_interval / c.sample).round() as u32,
        threshold: trigger.threshold,
        delay_steps,
        sampling_delay_steps: 0,
        trigger: Trigger::PredictionError,
    };
    let q_t = SMatrix::<f64, 6, 6>::identity();
    let mut ic = Intermittent::<6, 3, 6, 6, 16>::new(m, timing, q_t).unwrap();
    let mut x = SVector::<f64, 6>::from([0.03, -0.02, 0.04, 0.0, 0.0, 0.0]);
    // An unmodelled input disturbance makes events necessary.
    for k in 0..5000 {
        let out = ic.step(&x, &SVector::zeros());
        let push = if (1000..1250).contains(&k) {
            SVector::<f64, 3>::new(2.0, 0.0, 1.0)
        } else {
            SVector::zeros()
        };
        x = m.phi * x + m.gamma * (out.u + push);
    }
    assert!(x.norm() < 1e-3, "{x}");
    assert!(ic.events > 3, "events: {}", ic.events);
}
