//! The pipeline's stage values on small models, in the style of `check(input, expect)`: what
//! `derive` produced (the plant's f and h, symbolic) and what `design` produced (the
//! linearisation and the offline design), as insta snapshots, each also checked against a
//! closed form.

use std::path::Path;

/// A pendulum on a motor, q from upright: m l² q̈ = u + m g l sin q, so with l = 1 m,
/// f = [q̇, u/(m l²) + (g/l) sin q].
const PENDULUM: &str = "
plant p {
    param m = 2 kg
    param l = 1 m
    const g = 9.81 m/s^2
    coord q
    input u
    kinetic = 1/2*m*l^2*q'^2
    potential = m*g*l*cos(q)
    force q = u
    output q, q_dot
}
controller cc for p {
    sample 1 ms
    lqr Q = I, R = 1
    continuous
}
";

/// The double integrator: with Q = I and R = 1 the LQR gain is k = [1, √3].
const DOUBLE_INTEGRATOR: &str = "
plant di {
    state x, v
    input u
    output x, v
    A = [0, 1; 0, 0]
    B = [0; 1]
    C = [1, 0; 0, 1]
}
controller cc for di {
    sample 1 ms
    lqr Q = I, R = 1
    continuous
}
";

fn load(text: &str) -> icc::Designed {
    let (map, result) = icc::load_str(Path::new("stage.icm"), text);
    result.unwrap_or_else(|e| match e {
        icc::CheckError::Invalid(d) => panic!("{}", icc::diag::render(&map, &d, false)),
        icc::CheckError::Io(e) | icc::CheckError::Bug(e) => panic!("{e}"),
    })
}

/// The derive stage's value: each plant's ẋ = f and y = h over its own names.
fn derived(model: &icc::Designed) -> String {
    let mut out = String::new();
    for (pi, plant) in model.plant_ids().zip(&model.plants) {
        let d = model.dynamics(pi);
        let name = |v: icc::sym::Var| match v {
            icc::sym::Var::State(i) => plant.states[i as usize].clone(),
            icc::sym::Var::Input(i) => plant.inputs[i as usize].clone(),
            icc::sym::Var::Param(i) => plant.params[i as usize].name.clone(),
            other => format!("{other:?}"),
        };
        out += &format!("plant {}\n", plant.name);
        for (i, &e) in d.f.iter().flatten().enumerate() {
            out += &format!(
                "  d{}/dt = {}\n",
                plant.states[i],
                d.graph.display(e, &name)
            );
        }
        for (i, &e) in d.h.iter().enumerate() {
            out += &format!("  {} = {}\n", plant.outputs[i], d.graph.display(e, &name));
        }
    }
    out
}

/// The design stage's value: each controller's linearisation and offline design.
fn designed(model: &icc::Designed) -> String {
    let mut out = String::new();
    for (ci, c) in model.controller_ids().zip(&model.controllers) {
        let d = model.design(ci);
        out += &format!(
            "controller {}\n  A = {:?}\n  B = {:?}\n{}",
            c.name,
            d.linearization.a,
            d.linearization.b,
            d.offline.text(c)
        );
    }
    out
}

#[test]
fn the_pendulum_derives_and_designs() {
    let model = load(PENDULUM);
    insta::assert_snapshot!("pendulum_derived", derived(&model));
    insta::assert_snapshot!("pendulum_designed", designed(&model));
    // f against the closed form, at a few points.
    let d = model.dynamics(icc::ir::PlantId(0));
    for (q, qd, u) in [(0.3, -1.0, 0.5), (-2.0, 0.25, -3.0), (1.0, 0.0, 0.0)] {
        let f = d.eval_f(&[q, qd], &[u], &[2.0, 1.0]);
        let want = [qd, u / 2.0 + 9.81 * f64::sin(q)];
        for (a, b) in f.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "f = {f:?}, closed form {want:?}");
        }
    }
    // Upright: A = [0 1; g 0], B = [0; 1/m].
    let lin = &model.design(icc::ir::ControllerId(0)).linearization;
    assert_eq!(lin.a, vec![vec![0.0, 1.0], vec![9.81, 0.0]]);
    assert_eq!(lin.b, vec![vec![0.0], vec![0.5]]);
}

#[test]
fn the_double_integrator_designs_the_closed_form_gain() {
    let model = load(DOUBLE_INTEGRATOR);
    insta::assert_snapshot!("double_integrator_derived", derived(&model));
    let k = &model.design(icc::ir::ControllerId(0)).offline.k;
    assert!((k[0][0] - 1.0).abs() < 1e-9, "k = {k:?}");
    assert!((k[0][1] - 3f64.sqrt()).abs() < 1e-9, "k = {k:?}");
}
