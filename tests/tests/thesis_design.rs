//! The offline design reproduces the thesis' printed gains for the human-standing model (§3.3):
//! k of (3.73), L of (3.74) and K_h of (3.75), each within 0.5 % entrywise.

fn model() -> icc::Designed {
    icc::load(std::path::Path::new("../models/standing.icm"))
        .1
        .expect("valid model")
}

fn design(name: &str) -> icc::design::Offline {
    let m = model();
    icc::design::offline(&m, m.controller(name).expect("controller")).expect("design succeeds")
}

fn assert_within(got: &[f64], printed: &[f64], rel: f64, what: &str) {
    assert_eq!(got.len(), printed.len(), "{what}");
    for (i, (g, p)) in got.iter().zip(printed).enumerate() {
        let err = (g - p).abs() / p.abs();
        assert!(
            err < rel,
            "{what}[{i}]: {g} vs printed {p} ({:.3} %)",
            100.0 * err
        );
    }
}

#[test]
fn lqr_gain_reproduces_3_73() {
    let d = design("smh_luenberger");
    assert_within(&d.k[0], &[1.8845, 2.0625, 1.2118, 15.0545], 0.005, "k");
}

#[test]
fn observer_gain_reproduces_3_74() {
    let d = design("smh_luenberger");
    let l: Vec<f64> = d.l.expect("Luenberger gain").iter().map(|r| r[0]).collect();
    assert_within(&l, &[17.0218, 5.8347, 0.0789, 1.2570], 0.005, "L");
}

#[test]
fn tapping_hold_gain_reproduces_3_75_with_the_full_cost() {
    let d = design("itc_luenberger");
    assert_within(&d.k_h[0], &[2.8099, 3.0969, 2.0912, 25.3240], 0.005, "K_h");
    // A_p for p = 10, N = 1 (3.39).
    assert_eq!(d.a_h, vec![vec![-10.0]]);
}

#[test]
fn terminal_cost_alone_does_not_give_3_75() {
    // THESIS.md: the terminal-only cost (3.42) does not reproduce (3.75); the model chooses.
    let m = model();
    let text = std::fs::read_to_string("../models/standing.icm")
        .unwrap()
        .replace("cost = full", "cost = terminal");
    let (_, m2) = icc::load_str(std::path::Path::new("../models/standing.icm"), &text);
    let m2 = m2.expect("valid");
    let d = icc::design::offline(&m2, m2.controller("itc_luenberger").unwrap()).unwrap();
    let full = icc::design::offline(&m, m.controller("itc_luenberger").unwrap()).unwrap();
    let rel = (d.k_h[0][3] - full.k_h[0][3]).abs() / full.k_h[0][3].abs();
    assert!(rel > 0.05, "terminal and full costs differ by only {rel}");
}

#[test]
fn smh_hold_is_the_closed_loop_and_poles_are_stable() {
    let d = design("smh_kalman");
    let n = d.states.len();
    for i in 0..n {
        for j in 0..n {
            let ac = d.a[i][j] - d.b[i][0] * d.k[0][j];
            assert!((d.a_h[i][j] - ac).abs() < 1e-12);
        }
    }
    assert!(d.poles.iter().all(|(re, _)| *re < 0.0), "{:?}", d.poles);
    assert!(d.l.is_some(), "steady-state Kalman gain");
}

#[test]
fn steady_state_solves_3_6() {
    // [[A, B], [C, 0]] [x_ss; u_ss] = [0; 1]
    let d = design("smh_luenberger");
    let n = d.states.len();
    for i in 0..n {
        let r: f64 =
            (0..n).map(|j| d.a[i][j] * d.x_ss[j][0]).sum::<f64>() + d.b[i][0] * d.u_ss[0][0];
        assert!(r.abs() < 1e-12);
    }
    let y: f64 = (0..n).map(|j| d.c[0][j] * d.x_ss[j][0]).sum();
    assert!((y - 1.0).abs() < 1e-12);
}
