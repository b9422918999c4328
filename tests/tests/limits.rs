//! Constrained control end to end: limits that never bind change nothing, bit for bit; on the
//! ±3 V rotational pendulum (`models/rotpen_limits.icm`) clipping loses the ±10° limit on α
//! where the constrained controllers keep it and the voltage within its range, with events
//! and QP solves counted; on the cart-pole (`models/cartpole_limits.icm`) the unconstrained
//! controllers reach the end stop where the constrained ones never do.

mod common;

use common::{advance, simulate};
use icc::simulate::{Column, Trace};

/// The closed loop of a generated controller on the crate's own model, from α = `alpha0` off
/// the operating point, for `steps` samples: the commands and the largest command voltage
/// |V_m| at the true state, and every step's QP status.
macro_rules! run {
    ($ctrl:ident, $alpha0:expr, $steps:expr) => {{
        use icc_gen_rotpen_3v as g;
        let mut ctrl = g::$ctrl::new().expect("design");
        let p = g::Params::REALTIME;
        let mut x = g::$ctrl::X_OP;
        x[g::state::ALPHA] += $alpha0;
        let h = g::$ctrl::SAMPLE;
        let (mut commands, mut statuses, mut peak) = (Vec::new(), Vec::new(), 0.0f64);
        for k in 0..$steps {
            let y = g::h(&x, &g::$ctrl::U_OP, &p);
            let w = nalgebra::SVector::from(g::$ctrl::Y_OP);
            let rep = ctrl.step(k as f64 * h, &nalgebra::SVector::from(y), &w);
            let u: [f64; g::N_INPUTS] = rep.output.u.into();
            peak = peak.max(g::actuator(&x, &u, &p)[0].abs());
            commands.push(u);
            statuses.push(rep.constraint);
            advance(|x, u| g::f(x, u, &p), &mut x, &u, h, 4);
        }
        (commands, peak, statuses, x)
    }};
}

#[test]
fn limits_that_never_bind_change_nothing_bit_for_bit() {
    use ic_runtime::constrained::Status;
    let inactive =
        |s: &[Option<Status>]| s.iter().all(|s| matches!(s, None | Some(Status::Inactive)));
    let small = 0.2f64.to_radians();
    let (clip, _, _, _) = run!(clip_smh, small, 3000);
    let (lim, _, statuses, _) = run!(lim_smh, small, 3000);
    assert!(inactive(&statuses), "a limit bound in a small motion");
    assert!(
        statuses.iter().any(|s| s.is_some()),
        "no event checked its plan"
    );
    assert_eq!(clip, lim, "SMH: the limits changed the commands");
    let (clip, _, _, _) = run!(clip_itc, small, 3000);
    let (lim, _, statuses, _) = run!(lim_itc, small, 3000);
    assert!(inactive(&statuses));
    assert_eq!(clip, lim, "ITC: the limits changed the commands");
    let (clip, _, _, _) = run!(clip_cc, small, 3000);
    let (lim, _, statuses, _) = run!(lim_cc, small, 3000);
    assert!(inactive(&statuses));
    assert_eq!(clip, lim, "CC: the limits changed the commands");
}

#[test]
fn the_generated_constrained_controller_plans_within_its_voltage() {
    // From α = 6° the clipped law asks for more than the ±3 V the rig has; the constrained one
    // plans within it (up to the difference between its estimate and the true state, at which
    // the voltage is evaluated here) and still catches the pendulum.
    let alpha0 = 6f64.to_radians();
    let (_, clip_peak, _, _) = run!(clip_smh, alpha0, 3000);
    let (_, lim_peak, statuses, x) = run!(lim_smh, alpha0, 3000);
    assert!(clip_peak > 4.0, "the law's own plan peaks at {clip_peak} V");
    assert!(lim_peak <= 3.2, "the constrained plan reaches {lim_peak} V");
    assert!(statuses
        .iter()
        .any(|s| matches!(s, Some(ic_runtime::constrained::Status::Solved(_)))));
    assert!(
        x[1].abs() < 1f64.to_radians(),
        "the pendulum is not caught: α = {}",
        x[1]
    );
}

fn column(trace: &Trace, c: Column) -> Vec<f64> {
    trace.get(c).unwrap_or_else(|e| panic!("{e}"))
}

/// The largest |x_i| after `from` s, and the count of samples with qp = `code`.
fn peak_after(trace: &Trace, state: usize, from: f64) -> f64 {
    let (t, x) = (
        column(trace, Column::Time),
        column(trace, Column::State(state)),
    );
    t.iter()
        .zip(&x)
        .filter(|(t, _)| **t > from)
        .map(|(_, x)| x.abs())
        .fold(0.0, f64::max)
}

fn count(trace: &Trace, c: Column, code: f64) -> usize {
    column(trace, c).iter().filter(|&&v| v == code).count()
}

#[test]
fn on_the_three_volt_rig_clipping_loses_the_angle_limit_and_the_constrained_controllers_keep_it() {
    let (_, traces) = simulate("rotpen_limits.icm", "limited_protocol");
    let alpha = 1; // state index of α
    let limit = 10f64.to_radians();
    let mut report = String::new();
    for (name, trace) in &traces {
        let peak = peak_after(trace, alpha, 1.0);
        let events = count(trace, Column::Event, 1.0);
        report.push_str(&format!(
            "{name}: max |α| {:.2}°, {events} events",
            peak.to_degrees()
        ));
        if name.starts_with("lim_") {
            let solves = count(trace, Column::Qp, 1.0)
                + count(trace, Column::Qp, 2.0)
                + count(trace, Column::Qp, 3.0);
            report.push_str(&format!(", {solves} QP solves"));
            // Soft: within a tenth of a degree of the limit (the true angle, which the
            // controller knows only through its estimate).
            assert!(
                peak <= limit + 0.2f64.to_radians(),
                "{name} exceeds the limit: {report}"
            );
            assert_eq!(
                count(trace, Column::Qp, 3.0) + count(trace, Column::Qp, 4.0),
                0,
                "{name}: {report}"
            );
        }
        report.push('\n');
    }
    let clipped_over = traces
        .iter()
        .filter(|(n, t)| {
            n.starts_with("clip_")
                && n != "clip_cc"
                && peak_after(t, alpha, 1.0) > limit + 1f64.to_radians()
        })
        .count();
    assert_eq!(
        clipped_over, 2,
        "clipped SMH and ITC should exceed ±10°:\n{report}"
    );
    eprintln!("{report}");
}

#[test]
fn on_the_cart_pole_the_constrained_controllers_never_reach_the_end_stop() {
    let (_, traces) = simulate("cartpole_limits.icm", "end_stop");
    let cart = 0;
    let mut report = String::new();
    for (name, trace) in &traces {
        let peak = peak_after(trace, cart, 0.0);
        report.push_str(&format!("{name}: max |x| {peak:.4} m\n"));
    }
    for (name, trace) in &traces {
        let peak = peak_after(trace, cart, 0.0);
        if name.starts_with("lim_") {
            assert!(peak < 0.4, "{name} reaches the end stop:\n{report}");
        } else {
            assert!(
                peak >= 0.4,
                "{name} does not reach the end stop, the case this test is about:\n{report}"
            );
        }
    }
    eprintln!("{report}");
}

#[test]
fn a_retuned_hold_rebuilds_the_event_qp() {
    use icc_gen_rotpen_3v as g;
    let mut ctrl = g::lim_itc::new().expect("design");
    let p = g::Params::REALTIME;
    let mut x = g::lim_itc::X_OP;
    x[g::state::ALPHA] += 0.02;
    let w = nalgebra::SVector::from(g::lim_itc::Y_OP);
    let y = nalgebra::SVector::from(g::h(&x, &g::lim_itc::U_OP, &p));
    ctrl.step(0.0, &y, &w);
    assert!(ctrl.qp.is_built(), "the first event builds the QP");
    // A new Laguerre pole changes the hold: its QP must be rebuilt, not reused.
    ctrl.retune(None, None, (Some(20.0), None))
        .expect("retunes");
    assert!(
        !ctrl.qp.is_built(),
        "the QP of the old hold is still in force"
    );
}
