//! Operating points away from zero (issue #34) as a user meets them on the command line: the
//! trim's solution against closed forms in `icc linearize --json` and `icc design --json`, and
//! `icc check` refusing an operating point the inputs cannot hold or that is not unique.

mod common;

use common::{code, icc};
use serde_json::Value;

fn json(args: &[&str]) -> Value {
    let out = icc(args);
    assert_eq!(code(&out), 0, "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("JSON")
}

fn vector(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + b.abs())
}

/// Writes `text` to a temporary model file and runs `icc check` on it.
fn check_text(name: &str, text: &str) -> (i32, String) {
    let path = std::env::temp_dir().join(format!("icc-op-{}-{name}.icm", std::process::id()));
    std::fs::write(&path, text).unwrap();
    let out = icc(&["check", path.to_str().unwrap()]);
    let _ = std::fs::remove_file(&path);
    (
        code(&out),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_trim_solves_the_operating_point_in_closed_form() {
    // A pendulum held at 0.5 rad: u_eq = m g l sin(q), A₂₁ = −g cos(q)/l; y_eq = q.
    let lin = json(&["linearize", "models/held_pendulum.icm", "--json"]);
    let (m, l, g, q) = (1.0, 0.5, 9.81, 0.5f64);
    assert_eq!(vector(&lin["x_eq"]), [q, 0.0]);
    assert!(close(vector(&lin["u_eq"])[0], m * g * l * q.sin()));
    assert_eq!(vector(&lin["y_eq"]), [q]);
    assert!(close(vector(&lin["A"][1])[0], -g * q.cos() / l));
    // The heavier parameter set needs a larger torque.
    let heavy = json(&[
        "linearize",
        "models/held_pendulum.icm",
        "--params",
        "heavy",
        "--json",
    ]);
    assert!(close(vector(&heavy["u_eq"])[0], 1.3 * g * l * q.sin()));
    // A motor at 20 rad/s: the current against the friction, the voltage against the EMF.
    let motor = json(&["linearize", "models/speed_motor.icm", "--json"]);
    let (b, k, r, w) = (0.1, 0.5, 1.0, 20.0);
    let x = vector(&motor["x_eq"]);
    assert!(close(x[0], b * w / k) && x[1] == w, "{x:?}");
    assert!(close(vector(&motor["u_eq"])[0], r * b * w / k + k * w));
    // A levitated ball: m g = c i²/x², a force quadratic in the current (Newton from u = 1).
    let maglev = json(&["linearize", "models/maglev.icm", "--json"]);
    let i = vector(&maglev["u_eq"])[0];
    assert!(close(i, 0.01 * (0.05 * 9.81 / 1e-4f64).sqrt()), "{i}");
    // The design reports the point it works about.
    let design = json(&["design", "models/tank.icm", "--controller", "cc", "--json"]);
    assert_eq!(vector(&design["x_eq"]), [0.4]);
    assert!(close(vector(&design["u_eq"])[0], 0.01 * 0.4));
    assert!(close(vector(&design["y_eq"])[0], 4.0));
}

#[test]
fn an_operating_point_the_inputs_cannot_hold_is_refused_at_its_statement() {
    // A pendulum whose only input drives another coordinate cannot be declared at an angle.
    let held = "plant p { param m = 1 kg; param l = 1 m; const g = 9.81 m/s^2; coord q, s; input u; \
        kinetic = 1/2*m*l^2*q'^2 + 1/2*m*s'^2; potential = -m*g*l*cos(q); force s = u; output q, s; equilibrium q = 0.2 }\n";
    let (rc, err) = check_text("unheld", held);
    assert_eq!(rc, 1, "{err}");
    assert!(
        err.contains("cannot be held at this operating point"),
        "{err}"
    );
    assert!(
        err.contains("equilibrium q = 0.2") && err.contains("q_dot"),
        "{err}"
    );
    // At the hanging position (or upright, where sin π leaves a rounding residue) it is one.
    for at in ["0", "pi"] {
        let (rc, err) = check_text("rest", &held.replace("q = 0.2", &format!("q = {at}")));
        assert_eq!(rc, 0, "q = {at}: {err}");
    }
    // Actuated, any angle is held.
    let (rc, err) = check_text("actuated", &held.replace("force s = u", "force q = u"));
    assert_eq!(rc, 0, "{err}");
}

#[test]
fn every_existing_model_still_checks() {
    for m in [
        "rotpen",
        "standing",
        "tulip",
        "cartpole",
        "arms",
        "upper_body",
        "arm6",
        "dcmotor",
        "held_pendulum",
        "speed_motor",
        "tank",
        "maglev",
        "rotpen_limits",
        "cartpole_limits",
    ] {
        let out = icc(&["check", &format!("models/{m}.icm")]);
        assert_eq!(
            code(&out),
            0,
            "{m}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn integral_statements_are_checked() {
    let plant = "plant p { state v, x; input u; output x, v; A = [0, 0; 1, 0]; B = [1; 0]; C = [0, 1; 1, 0] }\n";
    let controller = |integral: &str| {
        format!("{plant}controller c for p {{ sample 1 ms; lqr Q = diag(1, 1), R = 1; continuous; {integral} }}\n")
    };
    // Holding the position at any value is possible: accepted, with the integrator as a design
    // state named after its output.
    let (rc, err) = check_text("ok", &controller("integral on (x) weight 10"));
    assert_eq!(rc, 0, "{err}");
    for (name, integral, expect) in [
        ("unknown", "integral on (y)", "unknown output `y`"),
        ("twice", "integral on (x, x)", "integrated twice"),
        ("weight", "integral on (x) weight -1", "must be positive"),
        (
            "count",
            "integral on (x, v) weight (1, 2, 3)",
            "must have 2 entries",
        ),
        (
            "windup",
            "integral on (x) anti_windup sometimes",
            "unknown anti-windup",
        ),
        // A constant speed makes the position run away: no input holds v ≠ 0 at rest.
        (
            "unholdable",
            "integral on (v)",
            "cannot hold it at a constant value",
        ),
        (
            "both",
            "integral on (x, v)",
            "cannot hold them at a constant value",
        ),
    ] {
        let (rc, err) = check_text(name, &controller(integral));
        assert_eq!(rc, 1, "{integral}: {err}");
        assert!(err.contains(expect), "{integral}: {err}");
    }
    let design = json(&[
        "design",
        "models/held_pendulum.icm",
        "--controller",
        "cc_pi",
        "--json",
    ]);
    assert_eq!(design["states"], serde_json::json!(["q", "q_dot", "∫q"]));
    assert_eq!(vector(&design["k"][0]).len(), 3);
}

#[test]
fn disturbance_models_the_outputs_cannot_tell_apart_are_refused() {
    let plant = "plant p { state v; input u; output v; A = [-1]; B = [1]; C = [1] }\n";
    let ekf = |items: &str| {
        format!("{plant}controller c for p {{ sample 1 ms; lqr Q = 1, R = 1; continuous; estimator ekf {{ {items}; P0 = 0.1 * I; Q = 1e-6 * I; R = 1e-4 }} }}\n")
    };
    let (rc, err) = check_text("dist", &ekf("estimate disturbance on u"));
    assert_eq!(rc, 0, "{err}");
    let (rc, err) = check_text("bias", &ekf("estimate bias on v"));
    assert_eq!(rc, 0, "{err}");
    // One output cannot tell an input disturbance from a sensor bias.
    let (rc, err) = check_text(
        "both",
        &ekf("estimate disturbance on u; estimate bias on v"),
    );
    assert_eq!(rc, 1, "{err}");
    assert!(
        err.contains("cannot tell its disturbance on `u` and bias on `v` apart"),
        "{err}"
    );
    for (name, items, expect) in [
        ("unknown", "estimate disturbance on w", "unknown input `w`"),
        ("twice", "estimate bias on v, v", "`v` is estimated twice"),
    ] {
        let (rc, err) = check_text(name, &ekf(items));
        assert_eq!(rc, 1, "{items}: {err}");
        assert!(
            err.contains(expect) || err.contains("error"),
            "{items}: {err}"
        );
    }
    let linear = format!("{plant}controller c for p {{ sample 1 ms; lqr Q = 1, R = 1; continuous; estimator kalman {{ estimate disturbance on u }} }}\n");
    let (rc, err) = check_text("kalman", &linear);
    assert_eq!(rc, 1, "{err}");
    assert!(
        err.contains("cannot estimate parameters, disturbances or biases"),
        "{err}"
    );
}

#[test]
fn an_operating_point_given_by_an_output_is_trimmed_to_its_state() {
    // The tank held at a reading of 4 V (10 V/m): the trim solves h = 0.4 m and q = k h.
    let tank = "plant tank { param area = 0.5 m^2; param k = 0.01 m^2/s; param gain = 10 V/m; state h : m; input q; output level; \
        A = [-k/area]; B = [1/area]; C = [gain]; equilibrium level = 4 V }\n";
    let path = std::env::temp_dir().join(format!("icc-op-{}-level.icm", std::process::id()));
    std::fs::write(&path, tank).unwrap();
    let lin = json(&["linearize", path.to_str().unwrap(), "--json"]);
    let _ = std::fs::remove_file(&path);
    assert!((vector(&lin["x_eq"])[0] - 0.4).abs() < 1e-12, "{lin}");
    assert!((vector(&lin["u_eq"])[0] - 0.004).abs() < 1e-12, "{lin}");
    assert!((vector(&lin["y_eq"])[0] - 4.0).abs() < 1e-12, "{lin}");
    // A reading in the wrong unit, and an output no state moves, are refused.
    let (rc, err) = check_text("unit", &tank.replace("level = 4 V", "level = 4 m"));
    assert_eq!(rc, 1, "{err}");
    assert!(
        err.contains("the equilibrium of `level` must be in"),
        "{err}"
    );
    let (rc, err) = check_text("blind", &tank.replace("C = [gain]", "C = [0*gain]"));
    assert_eq!(rc, 1, "{err}");
    assert!(err.contains("the error of output `level`"), "{err}");
}

#[test]
fn limit_statements_are_checked_against_units_ranges_and_the_operating_point() {
    // A pendulum held at q = 0.5 rad by u_eq = m g l sin 0.5 ≈ 2.35 N·m: limits are absolute.
    let plant = "plant p { param m = 1 kg; param l = 0.5 m; const g = 9.81 m/s^2; coord q : rad; input tau; kinetic = 1/2*m*l^2*q'^2; potential = -m*g*l*cos(q); force q = tau; output q, q_dot; equilibrium q = 0.5; actuator torque for tau = tau limit (-5 N.m, 5 N.m) }\n";
    let controller = |limits: &str| {
        format!("{plant}controller c for p {{ sample 1 ms; lqr Q = diag(10, 1), R = 1; hold system_matched; trigger prediction_error on (q) threshold 0.01 min_interval 10 ms\n {limits} }}\n")
    };
    for ok in [
        "constrain tau in (0 N.m, 4 N.m)",
        "constrain q in (0.4 rad, 0.6 rad) soft 1e3; horizon 200 ms grid 10 ms",
        "constrain torque in (-4 N.m, 4 N.m); constrain q_dot in (-1 rad/s, 1 rad/s) soft 10",
    ] {
        let (rc, err) = check_text("limits-ok", &controller(ok));
        assert_eq!(rc, 0, "{ok}: {err}");
    }
    for (name, limits, expect) in [
        (
            "op",
            "constrain tau in (-2 N.m, 2 N.m)",
            "violates this limit",
        ),
        (
            "op-act",
            "constrain torque in (-1 N.m, 1 N.m)",
            "violates this limit",
        ),
        (
            "op-state",
            "constrain q in (-0.2, 0.2)",
            "violates this limit",
        ),
        (
            "units",
            "constrain q in (1 N.m, 2 N.m)",
            "the limit on `q` must be dimensionless",
        ),
        (
            "units-u",
            "constrain tau in (0 m, 4 m)",
            "the limit on `tau` must be",
        ),
        (
            "soft-u",
            "constrain tau in (0 N.m, 4 N.m) soft 10",
            "cannot be soft",
        ),
        (
            "unknown",
            "constrain z in (0, 1)",
            "unknown input, state, output or actuator `z`",
        ),
        ("range", "constrain q in (0.6, 0.4)", "not a range"),
        (
            "twice",
            "constrain q in (0.4, 0.6); constrain q in (0.3, 0.7)",
            "limited twice",
        ),
        (
            "weight",
            "constrain q in (0.4, 0.6) soft -1",
            "must be positive",
        ),
        ("alone", "horizon 100 ms", "without limits"),
        (
            "grid",
            "constrain q in (0.4, 0.6); horizon 10 ms grid 20 ms",
            "shorter than its grid",
        ),
        (
            "fine",
            "constrain q in (0.4, 0.6); horizon 10 s grid 1 ms",
            "grid points",
        ),
    ] {
        let (rc, err) = check_text(name, &controller(limits));
        assert_eq!(rc, 1, "{limits}: {err}");
        assert!(err.contains(expect), "{limits}: {err}");
        // Every diagnostic points into the controller's line (line 3 of the file).
        assert!(
            err.contains(".icm:3:"),
            "{limits}: no position on line 3: {err}"
        );
    }
}
