//! Plants regulated away from zero (issue #34): the checked-in crates of a pendulum held at an
//! angle (EKF and UKF estimating its mass, redesign at events), a motor at a speed (a trim of
//! the current and the voltage), a tank at a level (Kalman and Luenberger in deviations) and a
//! magnetic levitation at a gap (a force quadratic in the current). `icc sim` simulates each
//! scenario; its recorded measurements and references are fed, sample by sample, to the
//! generated `step` a firmware calls, which must give the same commands bit for bit; and each
//! controller must hold its plant at the operating point — the closed forms below — from a start
//! 10 % away.

mod common;

use common::simulate;
use icc::simulate::{Column, Trace};

fn column(trace: &Trace, c: Column) -> Vec<f64> {
    trace.get(c).unwrap_or_else(|e| panic!("{e}"))
}

/// Feeds `trace`'s measurements and references to `step` and checks every command against the
/// one `icc sim` applied, bit for bit.
fn replay<C, const P: usize, const M: usize>(
    name: &str,
    trace: &Trace,
    mut ctrl: C,
    step: impl Fn(&mut C, f64, &[f64; P], &[f64; P]) -> [f64; M],
) {
    let t = column(trace, Column::Time);
    let y: Vec<Vec<f64>> = (0..P).map(|i| column(trace, Column::Measured(i))).collect();
    let w: Vec<Vec<f64>> = (0..P)
        .map(|i| column(trace, Column::Reference(i)))
        .collect();
    let u: Vec<Vec<f64>> = (0..M).map(|j| column(trace, Column::Input(j))).collect();
    for k in 0..t.len() {
        let out = step(
            &mut ctrl,
            t[k],
            &std::array::from_fn(|i| y[i][k]),
            &std::array::from_fn(|i| w[i][k]),
        );
        for j in 0..M {
            assert_eq!(
                out[j].to_bits(),
                u[j][k].to_bits(),
                "{name}, sample {k} (t = {} s): step gives {}, icc sim commanded {}",
                t[k],
                out[j],
                u[j][k]
            );
        }
    }
}

/// The mean of column `c` of `trace` over `from` ≤ t < `to` seconds.
fn mean(trace: &Trace, c: Column, (from, to): (f64, f64)) -> f64 {
    let t = column(trace, Column::Time);
    let v = column(trace, c);
    let window: Vec<f64> = (t.iter().zip(&v))
        .filter(|(t, _)| **t >= from && **t < to)
        .map(|(_, v)| *v)
        .collect();
    assert!(!window.is_empty(), "no samples in [{from}, {to})");
    window.iter().sum::<f64>() / window.len() as f64
}

/// The mean of the true output `i` from `from` seconds to the end.
fn settled(trace: &Trace, i: usize, from: f64) -> f64 {
    mean(trace, Column::Output(i), (from, f64::INFINITY))
}

macro_rules! replay_all {
    ($g:ident, $traces:expr, [$($c:ident),*]) => {
        for (name, trace) in $traces {
            match name.as_str() {
                $(stringify!($c) => replay(name, trace, $g::$c::new().expect("design"), $g::$c::step),)*
                other => panic!("no replay for {other}"),
            }
        }
    };
}

#[test]
fn a_pendulum_held_at_an_angle_stays_there_and_step_is_the_simulation() {
    use icc_gen_held_pendulum as g;
    let (m, l, grav, q_eq) = (1.0, 0.5, 9.81, 0.5f64);
    // The closed form of the operating point and the linearisation the controllers use.
    assert_eq!(g::X_EQ, [q_eq, 0.0]);
    assert!((g::U_EQ[0] - m * grav * l * q_eq.sin()).abs() < 1e-12);
    let a = g::a_matrix(&g::Params::NOMINAL);
    assert!((a[1][0] + grav * q_eq.cos() / l).abs() < 1e-12, "{a:?}");
    assert!((a[1][1] + 0.05 / (m * l * l)).abs() < 1e-12);
    let (_, traces) = simulate("held_pendulum.icm", "hold");
    replay_all!(
        g,
        &traces,
        [cc_ekf, smh_ekf, itc_ekf, cc_ukf, smh_ukf, itc_ukf]
    );
    for (name, trace) in &traces {
        // Released at 0.55 rad: each holds 0.5 rad (before issue #34, CC settled at 0.205).
        let q = settled(trace, 0, 5.0);
        let tol = if name.starts_with("cc") {
            1e-4
        } else {
            0.2f64.to_radians()
        };
        assert!((q - q_eq).abs() < tol, "{name}: settled at {q} rad");
    }
}

#[test]
fn a_redesign_moves_the_operating_input_with_the_estimated_mass() {
    use icc_gen_held_pendulum as g;
    // The true plant is 30 % heavier than the design: the estimate finds the mass, and the
    // redesign holds the angle with m̂ g l sin(q_eq) (no integral action).
    let (_, traces) = simulate("held_pendulum.icm", "heavier");
    replay_all!(
        g,
        &traces,
        [cc_ekf, smh_ekf, itc_ekf, cc_ukf, smh_ukf, itc_ukf]
    );
    let hold = 1.3 * 9.81 * 0.5 * 0.5f64.sin();
    for (name, trace) in &traces {
        let q = settled(trace, 0, 5.0);
        let u = mean(trace, Column::Input(0), (5.0, f64::INFINITY));
        assert!(
            (q - 0.5).abs() < 0.2f64.to_radians(),
            "{name}: settled at {q} rad"
        );
        assert!(
            (u - hold).abs() < 0.01 * hold,
            "{name}: holds with {u} N·m, not {hold}"
        );
        let redesigns = column(trace, Column::Redesign)
            .iter()
            .filter(|&&r| r > 0.5)
            .count();
        assert!(redesigns > 0, "{name}: never redesigned");
    }
}

#[test]
fn a_motor_at_speed_a_tank_at_a_level_and_a_levitated_ball_hold_their_operating_points() {
    {
        use icc_gen_speed_motor as g;
        // i_eq = b ω / K, v_eq = R i_eq + K ω at ω = 20 rad/s.
        let (b, k, r, omega) = (0.1, 0.5, 1.0, 20.0);
        let i_eq = b * omega / k;
        assert!((g::X_EQ[0] - i_eq).abs() < 1e-12 && g::X_EQ[1] == omega);
        assert!((g::U_EQ[0] - (r * i_eq + k * omega)).abs() < 1e-12);
        let (_, traces) = simulate("speed_motor.icm", "hold");
        replay_all!(g, &traces, [cc, smh, itc]);
        for (name, trace) in &traces {
            true_state_obeys_the_motor(name, trace);
        }
        for (name, trace) in &traces {
            let before = mean(trace, Column::Output(0), (1.5, 2.0));
            let after = settled(trace, 0, 3.5);
            let tol = 0.01 * omega; // 1 % of the speed; the trigger threshold is 0.2 rad/s
            assert!((before - omega).abs() < tol, "{name}: {before} rad/s");
            assert!(
                (after - 25.0).abs() < tol,
                "{name}: {after} rad/s after the step"
            );
        }
    }
    {
        use icc_gen_tank as g;
        // q_eq = k h_eq; the sensor reads 10 V/m.
        assert!((g::U_EQ[0] - 0.01 * 0.4).abs() < 1e-15);
        assert!((g::Y_EQ[0] - 4.0).abs() < 1e-12);
        let (_, traces) = simulate("tank.icm", "level");
        replay_all!(g, &traces, [cc, smh, itc]);
        for (name, trace) in &traces {
            let level = settled(trace, 0, 50.0);
            // Within the trigger's 2 mm (20 mV) of the level, CC exactly.
            assert!((level - 4.0).abs() < 0.02, "{name}: {level} V");
        }
    }
    {
        use icc_gen_maglev as g;
        // m g = c i²/x² at x = 10 mm.
        let i_eq = 0.01 * (0.05 * 9.81 / 1e-4f64).sqrt();
        assert!((g::U_EQ[0] - i_eq).abs() < 1e-12, "{:?}", g::U_EQ);
        let (_, traces) = simulate("maglev.icm", "gap");
        replay_all!(
            g,
            &traces,
            [cc_ekf, smh_ekf, itc_ekf, cc_ukf, smh_ukf, itc_ukf]
        );
        for (name, trace) in &traces {
            let x = settled(trace, 0, 1.5);
            assert!((x - 0.01).abs() < 0.05e-3, "{name}: {x} m");
        }
    }
}

/// The trace's true state (`x.i`, `x.omega`) against the motor itself: the tachometer's true
/// output is the state ω exactly; each sample's step of x obeys L di/dt = v − R i − K ω and
/// J dω/dt = K i − b ω under the held command (trapezoidal rule, error O(h²)); and the Kalman
/// filter's estimate of the unmeasured current tracks the true one once settled.
fn true_state_obeys_the_motor(name: &str, trace: &Trace) {
    let (j, b, k, r, l) = (0.01, 0.1, 0.5, 1.0, 0.5);
    let t = column(trace, Column::Time);
    let (i, w) = (
        column(trace, Column::State(0)),
        column(trace, Column::State(1)),
    );
    let (y, v) = (
        column(trace, Column::Output(0)),
        column(trace, Column::Input(0)),
    );
    let i_hat = column(trace, Column::Estimate(0));
    assert!(
        (w.iter().zip(&y)).all(|(w, y)| w.to_bits() == y.to_bits()),
        "{name}: y.omega is x.omega"
    );
    let h = t[1] - t[0];
    let (mut worst_i, mut worst_w) = (0.0f64, 0.0f64);
    for n in 0..t.len() - 1 {
        let di = |n: usize| (v[n.min(t.len() - 1)] - r * i[n] - k * w[n]) / l;
        let dw = |n: usize| (k * i[n] - b * w[n]) / j;
        // The command of row n is held over [t_n, t_n+1]: both ends' rates use it.
        let di_end = (v[n] - r * i[n + 1] - k * w[n + 1]) / l;
        worst_i = worst_i.max(((i[n + 1] - i[n]) / h - 0.5 * (di(n) + di_end)).abs());
        worst_w = worst_w.max(((w[n + 1] - w[n]) / h - 0.5 * (dw(n) + dw(n + 1))).abs());
    }
    assert!(
        worst_i < 1e-2 && worst_w < 1e-2,
        "{name}: {worst_i} A/s, {worst_w} rad/s²"
    );
    let settled: Vec<f64> = (0..t.len())
        .filter(|&n| t[n] > 1.0)
        .map(|n| (i_hat[n] - i[n]).abs())
        .collect();
    let worst = settled.iter().fold(0.0f64, |a, &e| a.max(e));
    assert!(
        worst < 0.1,
        "{name}: the current's estimate is {worst} A off"
    );
}

/// The largest excursion of output 0 above `target` after `from` seconds.
fn overshoot(trace: &Trace, target: f64, from: f64) -> f64 {
    let t = column(trace, Column::Time);
    let y = column(trace, Column::Output(0));
    (t.iter().zip(&y))
        .filter(|(t, _)| **t >= from)
        .fold(0.0f64, |m, (_, y)| m.max(y - target))
}

#[test]
fn integral_action_removes_the_offset_a_wrong_mass_leaves() {
    use icc_gen_held_pendulum as g;
    // The plant is 30 % heavier than every controller's model and none estimates the mass;
    // the reference steps 0.5 → 0.7 rad.
    let (_, traces) = simulate("held_pendulum.icm", "offset");
    replay_all!(g, &traces, [cc_fixed, cc_pi, smh_pi, itc_pi]);
    let step = 0.2;
    for (name, trace) in &traces {
        let error = (settled(trace, 0, 11.0) - 0.7).abs();
        if name == "cc_fixed" {
            assert!(error > 0.5 * step, "{name}: an offset of only {error} rad");
        } else {
            assert!(error < 0.01 * step, "{name}: an offset of {error} rad");
        }
    }
}

#[test]
fn integral_action_and_disturbance_estimation_remove_a_constant_input_disturbance() {
    use icc_gen_speed_motor as g;
    // A 2 V sag of the supply through a 5 rad/s step of the speed reference.
    let (_, traces) = simulate("speed_motor.icm", "load");
    replay_all!(
        g,
        &traces,
        [cc, smh, itc, cc_i, smh_i, itc_i, cc_d, smh_d, itc_d]
    );
    let step = 5.0;
    for (name, trace) in &traces {
        let error = (settled(trace, 0, 5.0) - 25.0).abs();
        // Integral action (`_i`) and disturbance estimation (`_d`) are offset-free.
        if name.ends_with("_i") || name.ends_with("_d") {
            assert!(error < 0.01 * step, "{name}: an offset of {error} rad/s");
        } else {
            assert!(
                error > 0.05 * step,
                "{name}: an offset of only {error} rad/s"
            );
        }
    }
}

#[test]
fn anti_windup_at_least_halves_the_overshoot_of_a_saturating_step() {
    use icc_gen_held_pendulum as g;
    // A step to 0.8 rad that needs more than the 5 N·m limit on the way.
    let (_, traces) = simulate("held_pendulum.icm", "windup");
    replay_all!(g, &traces, [cc_pi, cc_windup]);
    let by = |n: &str| &traces.iter().find(|(name, _)| name == n).expect(n).1;
    let limit = column(by("cc_windup"), Column::Input(0));
    assert!(limit.iter().any(|&u| u > 5.0), "the step does not saturate");
    let (with, without) = (
        overshoot(by("cc_pi"), 0.8, 1.0),
        overshoot(by("cc_windup"), 0.8, 1.0),
    );
    assert!(
        without > 0.005,
        "no wind-up to prevent: overshoot {without} rad"
    );
    assert!(
        with <= 0.5 * without,
        "overshoot {with} rad with anti-windup, {without} without"
    );
}

/// A non-finite reference is refused without touching the controller's state: one NaN or ±inf
/// sample in a run changes no command of the same run without it (the last finite reference
/// stands in), and the report says so.
#[test]
fn a_bad_reference_sample_is_refused_and_leaves_no_trace() {
    use ic_runtime::nalgebra::SVector;
    use icc_gen_held_pendulum as g;
    fn run<C>(
        mut ctrl: C,
        step: impl Fn(&mut C, f64, &SVector<f64, 1>, &SVector<f64, 1>) -> (f64, bool),
        bad: Option<f64>,
    ) -> Vec<u64> {
        (0..1200)
            .map(|k| {
                let t = k as f64 * 1e-3;
                let y = SVector::from([0.5 + 0.02 * (7.0 * t).sin()]);
                let w = match bad {
                    Some(v) if k == 100 => SVector::from([v]),
                    _ => SVector::from(g::cc_pi::Y_OP),
                };
                let (u, rejected) = step(&mut ctrl, t, &y, &w);
                assert_eq!(rejected, bad.is_some() && k == 100, "sample {k}");
                u.to_bits()
            })
            .collect()
    }
    macro_rules! check {
        ($($c:ident),*) => {$(
            let step = |c: &mut g::$c::Controller, t, y: &SVector<f64, 1>, w: &SVector<f64, 1>| {
                let r = c.step(t, y, w);
                (r.output.u[0], r.reference_rejected)
            };
            let clean = run(g::$c::new().unwrap(), step, None);
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let with_bad = run(g::$c::new().unwrap(), step, Some(bad));
                assert_eq!(with_bad, clean, "{}: a {bad} reference changed the commands", stringify!($c));
            }
        )*};
    }
    check!(cc_ekf, smh_ekf, itc_ukf, cc_fixed, cc_pi, smh_pi, itc_pi, cc_windup);
}
