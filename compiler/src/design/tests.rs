//! Linearisations against finite differences, the thesis' printed forms and eigenvalues.

use super::*;
use crate::ir;
use crate::mechanics::derive;
use crate::sym::Values;

fn load(path: &str) -> crate::Designed {
    let full = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(path);
    crate::load(&full)
        .1
        .unwrap_or_else(|e| panic!("{path}: {e:?}"))
}

fn load_text(text: &str) -> crate::Designed {
    crate::load_str(std::path::Path::new("t.icm"), text)
        .1
        .expect("valid model")
}

type Nudge<'a> = &'a dyn Fn(&mut Vec<f64>, &mut Vec<f64>, f64);

/// Central-difference Jacobian of ẋ = f(x, u) at (x, u).
fn fd_jacobian(
    d: &crate::mechanics::Dynamics,
    x: &[f64],
    u: &[f64],
    phi: &[f64],
) -> (ir::Mat, ir::Mat) {
    let h = 1e-6;
    let n = x.len();
    let col = |dx: Nudge<'_>| -> Vec<f64> {
        let (mut xp, mut up, mut xm, mut um) = (x.to_vec(), u.to_vec(), x.to_vec(), u.to_vec());
        dx(&mut xp, &mut up, h);
        dx(&mut xm, &mut um, -h);
        let (fp, fm) = (d.eval_f(&xp, &up, phi), d.eval_f(&xm, &um, phi));
        fp.iter()
            .zip(&fm)
            .map(|(a, b)| (a - b) / (2.0 * h))
            .collect()
    };
    let a_cols: Vec<Vec<f64>> = (0..n)
        .map(|j| col(&|x: &mut Vec<f64>, _: &mut Vec<f64>, s| x[j] += s))
        .collect();
    let b_cols: Vec<Vec<f64>> = (0..u.len())
        .map(|j| col(&|_: &mut Vec<f64>, u: &mut Vec<f64>, s| u[j] += s))
        .collect();
    let t = |cols: Vec<Vec<f64>>| {
        (0..n)
            .map(|i| cols.iter().map(|c| c[i]).collect())
            .collect()
    };
    (t(a_cols), t(b_cols))
}

fn assert_close(a: &ir::Mat, b: &ir::Mat, tol: f64, what: &str) {
    for (i, (ra, rb)) in a.iter().zip(b).enumerate() {
        for (j, (x, y)) in ra.iter().zip(rb).enumerate() {
            assert!(
                (x - y).abs() <= tol * (1.0 + y.abs()),
                "{what}[{i}][{j}]: {x} vs {y}"
            );
        }
    }
}

#[test]
fn rotpen_linearisation_is_the_jacobian_of_f() {
    let m = load("models/rotpen.icm");
    let plant = m.plant("rotpen").unwrap();
    for set in [None, Some("realtime")] {
        let phi = plant.param_values(set);
        let mut d = derive(plant);
        let lin = linearize(plant, &mut d, &phi);
        let (fa, fb) = fd_jacobian(&d, &lin.equilibrium.x, &lin.equilibrium.u, &phi);
        assert_close(&lin.a, &fa, 1e-6, "A");
        assert_close(&lin.b, &fb, 1e-6, "B");
        assert_eq!(
            lin.c,
            vec![vec![1.0, 0.0, 0.0, 0.0], vec![0.0, 1.0, 0.0, 0.0]]
        );
    }
}

#[test]
fn rotpen_upright_is_unstable_with_eigenvalue_8_17() {
    // THESIS.md: the correct upright linearisation has an open-loop eigenvalue ≈ +8.17 s⁻¹.
    let m = load("models/rotpen.icm");
    let plant = m.plant("rotpen").unwrap();
    let phi = plant.param_values(None);
    let mut d = derive(plant);
    let lin = linearize(plant, &mut d, &phi);
    let a = nalgebra::DMatrix::from_fn(4, 4, |i, j| lin.a[i][j]);
    let max_re = a
        .complex_eigenvalues()
        .iter()
        .map(|z| z.re)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!((max_re - 8.17).abs() < 0.01, "largest eigenvalue {max_re}");
}

#[test]
fn printed_5_11_is_the_linearisation_about_the_hanging_position() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../models/rotpen_plant.icm"
    ))
    .unwrap();
    let hanging = text.replace(
        "equilibrium theta = 0, alpha = 0",
        "equilibrium theta = 0, alpha = pi",
    );
    assert_ne!(text, hanging);
    let m = load_text(&hanging);
    let plant = m.plant("rotpen").unwrap();
    let phi = plant.param_values(None);
    let mut d = derive(plant);
    let lin = linearize(plant, &mut d, &phi);
    let p = |name: &str| phi[plant.param_index(name).unwrap()];
    let (mp, lp, lr, jp, jr, dr, dp, g) = (
        p("m_p"),
        p("l_p"),
        p("L_r"),
        p("J_p"),
        p("J_r"),
        p("D_r"),
        p("D_p"),
        9.81,
    );
    let jt = jp * mp * lr * lr + jr * jp + jr * mp * lp * lp; // (5.8)
    let printed_a = vec![
        vec![0.0, 0.0, 1.0, 0.0],
        vec![0.0, 0.0, 0.0, 1.0],
        vec![
            0.0,
            mp * mp * lp * lp * lr * g / jt,
            -(jp + mp * lp * lp) * dr / jt,
            mp * lp * lr * dp / jt,
        ],
        vec![
            0.0,
            -mp * lp * g * (jr + mp * lr * lr) / jt,
            mp * lp * lr * dr / jt,
            -(jr + mp * lr * lr) * dp / jt,
        ],
    ];
    let printed_b = vec![
        vec![0.0],
        vec![0.0],
        vec![(jp + mp * lp * lp) / jt],
        vec![-mp * lp * lr / jt],
    ];
    assert_close(&lin.a, &printed_a, 1e-12, "A(α = π) vs (5.11)");
    assert_close(&lin.b, &printed_b, 1e-12, "B(α = π) vs (5.12)");
}

#[test]
fn symbolic_a_of_phi_matches_numeric_at_other_parameters() {
    let m = load("models/rotpen.icm");
    let plant = m.plant("rotpen").unwrap();
    let mut d = derive(plant);
    let lin = linearize(plant, &mut d, &plant.param_values(None));
    let a_sym = lin.a_sym.expect("explicit for n = 2");
    let mut phi = plant.param_values(None);
    phi[0] *= 2.5;
    phi[1] *= 2.0;
    let mut d2 = derive(plant);
    let lin2 = linearize(plant, &mut d2, &phi);
    let values = Values {
        params: phi,
        ..Values::default()
    };
    let a_eval: ir::Mat = a_sym
        .iter()
        .map(|r| d.graph.eval_many(r, &values))
        .collect();
    assert_close(&a_eval, &lin2.a, 1e-12, "A(φ)");
}

#[test]
fn augmented_jacobians_match_finite_differences() {
    let m = load("models/rotpen.icm");
    let ctrl = m.controller("smh_ukf").unwrap();
    let plant = &m.plants[ctrl.plant];
    let mut d = derive(plant);
    let est = ctrl.estimator.as_ref().unwrap();
    let aug = augment(&mut d, est, &ctrl.params).expect("explicit");
    assert_eq!(aug.n_aug, 6);
    let g = &d.graph;
    let phi = ctrl.params.clone();
    for p in crate::sym::tests_support::random_points(21, 40, 7, -1.0, 1.0) {
        let mut x: Vec<f64> = p[..6].to_vec();
        x[4] = 0.1 + x[4].abs() * 0.5; // m_p > 0
        x[5] = 0.1 + x[5].abs() * 0.5; // l_p > 0
        let vals = |x: &[f64]| Values {
            params: phi.clone(),
            states: x.to_vec(),
            inputs: vec![p[6]],
            ..Values::default()
        };
        for j in 0..6 {
            let h = 1e-6;
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[j] += h;
            xm[j] -= h;
            let fp = g.eval_many(&aug.f, &vals(&xp));
            let fm = g.eval_many(&aug.f, &vals(&xm));
            for i in 0..6 {
                let exact = g.eval(aug.f_x[i][j], &vals(&x));
                let fd = (fp[i] - fm[i]) / (2.0 * h);
                assert!(
                    (exact - fd).abs() < 1e-5 * (1.0 + fd.abs()),
                    "∂f{i}/∂x{j}: {exact} vs {fd}"
                );
            }
        }
        // With x_aug = [x; φ], f_aug equals f of the plant at those parameters.
        let mut phi_at = phi.clone();
        phi_at[0] = x[4];
        phi_at[1] = x[5];
        let f_plant = d.eval_f(&x[..4], &[p[6]], &phi_at);
        let f_aug = g.eval_many(&aug.f, &vals(&x));
        for i in 0..4 {
            assert!((f_plant[i] - f_aug[i]).abs() < 1e-12 * (1.0 + f_plant[i].abs()));
        }
        assert_eq!(g.eval(aug.f[4], &vals(&x)), 0.0);
    }
}

#[test]
fn factor_reading_scales_by_the_design_value() {
    let m = load("models/rotpen.icm");
    let ctrl = m.controller("rt_smh_ekf").unwrap();
    let plant = &m.plants[ctrl.plant];
    let mut d = derive(plant);
    let aug = augment(&mut d, ctrl.estimator.as_ref().unwrap(), &ctrl.params).unwrap();
    assert_eq!(aug.n_aug, 5);
    // factor 2 of the design mass 0.07 kg is 0.14 kg.
    let x = [0.0, 0.1, 0.0, 0.0, 2.0];
    let mut phi = ctrl.params.clone();
    phi[0] = 0.14;
    let vals = Values {
        params: ctrl.params.clone(),
        states: x.to_vec(),
        inputs: vec![0.0],
        ..Values::default()
    };
    let f_aug = d.graph.eval_many(&aug.f, &vals);
    let f_plant = d.eval_f(&x[..4], &[0.0], &phi);
    assert!((f_aug[3] - f_plant[3]).abs() < 1e-12);
}

#[test]
fn standing_series_model_matches_3_69_and_3_72() {
    let m = load("models/standing.icm");
    let plant = m.plant("standing").unwrap();
    let phi = plant.param_values(None);
    let mut d = derive(plant);
    let lin = linearize(plant, &mut d, &phi);
    // (3.69) to the printed precision, and the scaled NMS of THESIS.md (gain 4, coupling 17.45).
    let want_a = [
        [-0.037, 1.231, 0.0, 17.45],
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, -10.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ];
    for i in 0..4 {
        for j in 0..4 {
            assert!(
                (lin.a[i][j] - want_a[i][j]).abs() < 0.02 * want_a[i][j].abs().max(0.05),
                "A[{i}][{j}] = {}",
                lin.a[i][j]
            );
        }
    }
    assert_eq!(lin.b, vec![vec![0.0], vec![0.0], vec![4.0], vec![0.0]]);
    assert_eq!(lin.c, vec![vec![0.0, 1.0, 0.0, 0.0]]);
}

#[test]
fn tulip_chain_linearisation_is_the_jacobian_and_compensates_gravity() {
    let m = load("models/tulip.icm");
    let plant = m.plant("tulip").unwrap();
    let phi = plant.param_values(None);
    let mut d = derive(plant);
    let lin = linearize(plant, &mut d, &phi);
    // u_eq holds the upright pose: f(x_eq, u_eq) = 0.
    let f = d.eval_f(&lin.equilibrium.x, &lin.equilibrium.u, &phi);
    assert!(f.iter().all(|v| v.abs() < 1e-12), "{f:?}");
    assert!(
        lin.equilibrium.u.iter().any(|u| u.abs() > 0.1),
        "CoM offsets need torque: {:?}",
        lin.equilibrium.u
    );
    let (fa, fb) = fd_jacobian(&d, &lin.equilibrium.x, &lin.equilibrium.u, &phi);
    assert_close(&lin.a, &fa, 1e-5, "A");
    assert_close(&lin.b, &fb, 1e-5, "B");
}

#[test]
fn controllability_rank() {
    let m = load("models/rotpen.icm");
    let plant = m.plant("rotpen").unwrap();
    let mut d = derive(plant);
    let lin = linearize(plant, &mut d, &plant.param_values(None));
    let a = nalgebra::DMatrix::from_fn(4, 4, |i, j| lin.a[i][j]);
    let b = nalgebra::DMatrix::from_fn(4, 1, |i, j| lin.b[i][j]);
    let mut ctrb = nalgebra::DMatrix::zeros(4, 4);
    let mut col = b.clone();
    for k in 0..4 {
        ctrb.set_column(k, &col.column(0));
        col = &a * col;
    }
    assert_eq!(rank(&ctrb), 4);
    // An uncontrollable pair: drop the input.
    assert_eq!(rank(&nalgebra::DMatrix::<f64>::zeros(4, 4)), 0);
}

/// The fused EKF prediction against a second computation: RK4 of the augmented f evaluated
/// numerically, its Jacobian by central differences of that RK4, and F P Fᵀ multiplied out.
#[test]
fn fused_prediction_is_rk4_with_its_finite_difference_jacobian() {
    let m = load("models/rotpen.icm");
    let ctrl = m.controller("smh_ekf").unwrap();
    let mut d = derive(&m.plants[ctrl.plant]);
    let aug = augment(&mut d, ctrl.estimator.as_ref().unwrap(), &ctrl.params).unwrap();
    let pred = fused::ekf_prediction(&mut d.graph, &aug);
    let (g, n) = (&d.graph, aug.n_aug);
    // A large step, so that the stage products matter in F.
    let h = 0.02;
    for p in crate::sym::tests_support::random_points(22, 10, 7 + 21, -1.0, 1.0) {
        let mut x: Vec<f64> = p[..6].to_vec();
        x[4] = 0.1 + x[4].abs() * 0.5;
        x[5] = 0.1 + x[5].abs() * 0.5;
        let u = vec![p[6]];
        let f = |x: &[f64]| {
            g.eval_many(
                &aug.f,
                &Values {
                    params: ctrl.params.clone(),
                    states: x.to_vec(),
                    inputs: u.clone(),
                    ..Values::default()
                },
            )
        };
        let rk4 = |x: &[f64]| -> Vec<f64> {
            let shifted = |k: &[f64], c: f64| -> Vec<f64> {
                x.iter().zip(k).map(|(a, b)| a + c * b).collect()
            };
            let k1 = f(x);
            let k2 = f(&shifted(&k1, h / 2.0));
            let k3 = f(&shifted(&k2, h / 2.0));
            let k4 = f(&shifted(&k3, h));
            (0..n)
                .map(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
                .collect()
        };
        let jac: Vec<Vec<f64>> = {
            let cols: Vec<Vec<f64>> = (0..n)
                .map(|j| {
                    let e = 1e-6;
                    let (mut xp, mut xm) = (x.clone(), x.clone());
                    xp[j] += e;
                    xm[j] -= e;
                    let (a, b) = (rk4(&xp), rk4(&xm));
                    (0..n).map(|i| (a[i] - b[i]) / (2.0 * e)).collect()
                })
                .collect();
            (0..n)
                .map(|i| (0..n).map(|j| cols[j][i]).collect())
                .collect()
        };
        // A symmetric P with off-diagonal terms.
        let cov: Vec<Vec<f64>> = (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| {
                        let (a, b) = (i.min(j), i.max(j));
                        p[7 + (a * 3 + b) % 21] * 0.1 + if i == j { 1.0 } else { 0.0 }
                    })
                    .collect()
            })
            .collect();
        let mut aux = vec![h / 2.0, h, h / 6.0];
        for i in 0..n {
            for j in i..n {
                assert_eq!(fused::cov(n, i, j) as usize, aux.len());
                aux.push(cov[i][j]);
            }
        }
        let values = Values {
            params: ctrl.params.clone(),
            states: x.clone(),
            inputs: u.clone(),
            aux,
            ..Values::default()
        };
        let xs = g.eval_many(&pred.x, &values);
        for (a, b) in xs.iter().zip(rk4(&x)) {
            assert!((a - b).abs() <= 1e-13 * (1.0 + b.abs()), "x⁻: {a} vs {b}");
        }
        for &((i, j), e) in &pred.p {
            let expected: f64 = (0..n)
                .flat_map(|k| (0..n).map(move |l| (k, l)))
                .map(|(k, l)| jac[i][k] * cov[k][l] * jac[j][l])
                .sum();
            let got = g.eval(e, &values);
            assert!(
                (got - expected).abs() <= 1e-7 * (1.0 + expected.abs()),
                "(F P Fᵀ)[{i}][{j}]: {got} vs {expected}"
            );
        }
        assert_eq!(pred.p.len(), n * (n + 1) / 2);
    }
}
