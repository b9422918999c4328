//! The intermittent controller against independent truths: discrete CC (the SMH remark of §3.2.3),
//! the clock-driven special case q = 0, and the predictor with a delay.

use ic_runtime::control::{Continuous, Intermittent, Matrices, Timing, Trigger};
use ic_runtime::dense::Mat;
use ic_runtime::design::{design, HoldSpec, Problem};
use nalgebra::{SMatrix, SVector};

type M = Mat<16>;

/// An inverted pendulum on a cart-like plant: unstable, 3 states, 1 input, 1 output.
fn problem(hold: HoldSpec, delay: f64) -> Problem<16> {
    let a = M::from_fn(3, 3, |i, j| {
        [[0.0, 1.0, 0.0], [9.0, -0.2, 1.0], [0.0, 0.0, -5.0]][i][j]
    })
    .unwrap();
    let b = M::from_fn(3, 1, |i, _| [0.0, 0.0, 5.0][i]).unwrap();
    let c = M::from_fn(1, 3, |_, j| [1.0, 0.0, 0.0][j]).unwrap();
    let q = M::from_fn(3, 3, |i, j| if i == j && i < 2 { 1.0 } else { 0.0 }).unwrap();
    let r = M::identity(1).unwrap();
    Problem {
        a,
        b,
        c,
        q,
        r,
        hold,
        delay,
        integrators: 0,
    }
}

const H: f64 = 0.005;

fn matrices<const NH: usize>(pr: &Problem<16>, delay_steps: usize) -> Matrices<3, 1, 1, NH> {
    let d = design(pr, None).unwrap();
    Matrices::from_design(
        &d,
        &pr.a,
        &pr.b,
        H,
        delay_steps,
        matches!(pr.hold, HoldSpec::SystemMatched),
    )
    .unwrap()
}

fn timing(min_steps: u32, threshold: f64, delay_steps: usize, trigger: Trigger) -> Timing {
    Timing {
        sample: H,
        min_steps,
        threshold,
        delay_steps,
        sampling_delay_steps: 0,
        trigger,
    }
}

#[test]
fn smh_without_disturbance_is_exactly_discrete_cc() {
    let pr = problem(HoldSpec::SystemMatched, 0.0);
    let m = matrices::<3>(&pr, 0);
    let mut ic = Intermittent::<3, 1, 1, 3, 8>::new(
        m,
        timing(10, 1e-3, 0, Trigger::PredictionError),
        SMatrix::identity(),
    )
    .unwrap();
    let mut cc = Continuous::<3, 1, 1, 8>::new(&m, 0).unwrap();
    let (mut x_ic, mut x_cc) = (
        SVector::<f64, 3>::new(0.1, 0.0, 0.0),
        SVector::<f64, 3>::new(0.1, 0.0, 0.0),
    );
    let w = SVector::<f64, 1>::zeros();
    // After its only event the IC runs open loop, so rounding differences grow at the unstable
    // open-loop rate (3 s⁻¹): compare over 3 s.
    for _ in 0..600 {
        let u_ic = ic.step(&x_ic, &w).u;
        let u_cc = cc.step(&x_cc, &w).u;
        x_ic = m.phi * x_ic + m.gamma * u_ic;
        x_cc = m.phi * x_cc + m.gamma * u_cc;
        assert!((x_ic - x_cc).norm() < 1e-11, "{x_ic} vs {x_cc}");
    }
    assert_eq!(ic.events, 1, "no disturbance, so no event after the first");
    assert!(x_cc.norm() < 0.05, "the loop is stable: {x_cc}");
}

#[test]
fn threshold_zero_is_clock_driven_every_min_interval() {
    let pr = problem(HoldSpec::SystemMatched, 0.0);
    let m = matrices::<3>(&pr, 0);
    let min_steps = 7;
    let mut ic = Intermittent::<3, 1, 1, 3, 8>::new(
        m,
        timing(min_steps, 0.0, 0, Trigger::PredictionError),
        SMatrix::identity(),
    )
    .unwrap();
    let mut x = SVector::<f64, 3>::new(0.1, 0.0, 0.0);
    let mut event_steps = Vec::new();
    for k in 0..200 {
        let out = ic.step(&x, &SVector::zeros());
        if out.event {
            event_steps.push(k);
            assert_eq!(out.open_loop_interval, 0.0);
        } else {
            assert!(out.open_loop_interval > 0.0);
        }
        x = m.phi * x + m.gamma * out.u;
    }
    assert!(
        event_steps
            .windows(2)
            .all(|w| w[1] - w[0] == min_steps as usize),
        "{event_steps:?}"
    );
    assert_eq!(event_steps.len(), 200 / min_steps as usize + 1);
}

#[test]
fn predictor_compensates_the_delay_exactly() {
    // With a delay of d samples, SMH IC (perfect model) reproduces CC with the same predictor.
    let d = 4;
    let pr = problem(HoldSpec::SystemMatched, d as f64 * H);
    let m = matrices::<3>(&pr, d);
    let mut ic = Intermittent::<3, 1, 1, 3, 8>::new(
        m,
        timing(10, 1e-3, d, Trigger::PredictionError),
        SMatrix::identity(),
    )
    .unwrap();
    let mut cc = Continuous::<3, 1, 1, 8>::new(&m, d).unwrap();
    let (mut x_ic, mut x_cc) = (
        SVector::<f64, 3>::new(0.05, 0.0, 0.0),
        SVector::<f64, 3>::new(0.05, 0.0, 0.0),
    );
    // The IC runs open loop after its single event, so rounding differences grow at the rate of
    // the unstable open-loop pole (3 s⁻¹); 3 s keeps them far below the tolerance.
    for k in 0..600 {
        let u_ic = ic.step(&x_ic, &SVector::zeros()).u;
        let u_cc = cc.step(&x_cc, &SVector::zeros()).u;
        x_ic = m.phi * x_ic + m.gamma * u_ic;
        x_cc = m.phi * x_cc + m.gamma * u_cc;
        // Until the first command arrives both are open loop; after that they must agree.
        if k > d {
            assert!(
                (x_ic - x_cc).norm() < 1e-9 * (1.0 + x_cc.norm()),
                "step {k}: {x_ic} vs {x_cc}"
            );
        }
    }
    assert!(
        x_cc.norm() < 0.05 * 0.05,
        "stable despite the delay: {x_cc}"
    );
}

#[test]
fn tapping_hold_with_events_stabilises_the_plant() {
    let pr = problem(
        HoldSpec::Tapping {
            pole: 15.0,
            n: 2,
            horizon: 0.05,
            full: false,
        },
        0.0,
    );
    let m = matrices::<2>(&pr, 0);
    let mut ic = Intermittent::<3, 1, 1, 2, 8>::new(
        m,
        timing(10, 1e-3, 0, Trigger::ClosedLoopError),
        SMatrix::identity(),
    )
    .unwrap();
    let mut x = SVector::<f64, 3>::new(0.1, 0.0, 0.0);
    for _ in 0..4000 {
        let out = ic.step(&x, &SVector::zeros());
        x = m.phi * x + m.gamma * out.u;
    }
    assert!(x.norm() < 1e-2, "{x}");
    assert!(ic.events > 1, "the tapping hold needs repeated events");
}

#[test]
fn reference_tracking_reaches_the_steady_state() {
    let pr = problem(HoldSpec::SystemMatched, 0.0);
    let m = matrices::<3>(&pr, 0);
    let mut ic = Intermittent::<3, 1, 1, 3, 8>::new(
        m,
        timing(10, 1e-4, 0, Trigger::PredictionError),
        SMatrix::identity(),
    )
    .unwrap();
    let mut x = SVector::<f64, 3>::zeros();
    let w = SVector::<f64, 1>::new(0.2);
    for _ in 0..4000 {
        let out = ic.step(&x, &w);
        x = m.phi * x + m.gamma * out.u;
    }
    assert!((x[0] - 0.2).abs() < 1e-6, "y = {}", x[0]);
}

#[test]
fn non_finite_estimate_gives_a_defined_command() {
    let pr = problem(HoldSpec::SystemMatched, 0.0);
    let m = matrices::<3>(&pr, 0);
    let mut ic = Intermittent::<3, 1, 1, 3, 8>::new(
        m,
        timing(1, 0.0, 0, Trigger::PredictionError),
        SMatrix::identity(),
    )
    .unwrap();
    let good = ic.step(&SVector::<f64, 3>::new(0.1, 0.0, 0.0), &SVector::zeros());
    assert!(good.event);
    let bad = ic.step(
        &SVector::<f64, 3>::new(f64::NAN, 0.0, 0.0),
        &SVector::zeros(),
    );
    assert!(!bad.event, "a NaN estimate never triggers a reset");
    assert!(
        bad.u.iter().all(|v| v.is_finite()),
        "the hold keeps producing a finite command"
    );
}

#[test]
fn warm_redesign_after_a_parameter_change_matches_a_cold_design() {
    let pr = problem(HoldSpec::SystemMatched, 0.01);
    let m = matrices::<3>(&pr, 2);
    let mut changed = pr;
    changed.a = pr.a.scale(1.01);
    let warm = ic_runtime::redesign::redesign(&changed, &m, H, 2).unwrap();
    let cold = matrices::<3>(&changed, 2);
    assert!((warm.k - cold.k).norm() < 1e-8 * cold.k.norm());
    assert!((warm.e_pp - cold.e_pp).norm() < 1e-10);
    // A failing redesign keeps the previous design.
    let mut ic = Intermittent::<3, 1, 1, 3, 8>::new(
        m,
        timing(10, 0.0, 2, Trigger::PredictionError),
        SMatrix::identity(),
    )
    .unwrap();
    let mut broken = pr;
    broken.a.set(0, 0, f64::NAN);
    let before = ic.m.k;
    assert!(ic
        .set_design(ic_runtime::redesign::redesign(&broken, &m, H, 2))
        .is_err());
    assert_eq!(ic.m.k, before);
}

#[test]
fn sampling_delay_is_bridged_by_the_predictor() {
    // Δs = 3 and t_d = 2 samples: at each event the SMH hold is reset to the prediction of the
    // state t_d ahead made from the estimate Δs old, which must equal the true state then.
    for (d, s) in [(0, 3), (2, 0), (2, 3)] {
        check_sampling_delay(d, s);
    }
}

fn check_sampling_delay(d: usize, s: usize) {
    let pr = problem(HoldSpec::SystemMatched, 0.0);
    let m = matrices::<3>(&pr, d + s);
    let mut t = timing(10, 0.0, d, Trigger::PredictionError);
    t.sampling_delay_steps = s;
    let mut ic = Intermittent::<3, 1, 1, 3, 8>::new(m, t, SMatrix::identity()).unwrap();
    let mut x = SVector::<f64, 3>::new(0.05, 0.0, 0.0);
    let mut states = Vec::new();
    let mut resets = Vec::new();
    for k in 0..400 {
        states.push(x);
        // After the step the hold has advanced one sample: x_h(k + 1), which must be x(k + 1 + d).
        let out = ic.step(&x, &SVector::zeros());
        if out.event {
            resets.push((k, ic.hold_state()));
        }
        x = m.phi * x + m.gamma * out.u;
    }
    assert_eq!(resets[0].0, s, "the first usable sample arrives Δs late");
    for &(k, x_h) in &resets[1..] {
        assert!(
            (x_h - states[k + 1 + d]).norm() < 1e-10,
            "d {d} s {s} event at {k}: {x_h} vs {}",
            states[k + 1 + d]
        );
    }
    assert!(resets.len() > 30);
}
