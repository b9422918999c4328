//! Mechanics against independent truths: the thesis' printed (5.2)–(5.4), and RNEA against the
//! chain's own Lagrangian.

use super::*;
use crate::sym::Values;

fn model(path: &str) -> crate::Designed {
    let full = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(path);
    let (_, m) = crate::load(&full);
    m.unwrap_or_else(|e| panic!("{path}: {e:?}"))
}

pub(crate) fn points(seed: u64, count: usize, dims: usize, lo: f64, hi: f64) -> Vec<Vec<f64>> {
    crate::sym::tests_support::random_points(seed, count, dims, lo, hi)
}

#[test]
fn rotpen_reproduces_thesis_5_2_to_5_4() {
    let m = model("models/rotpen.icm");
    let plant = m.plant("rotpen").unwrap();
    let dynamics = derive(plant);
    let mech = dynamics.mechanical.as_ref().unwrap();
    let g = &dynamics.graph;
    for set in [None, Some("realtime")] {
        let phi = plant.param_values(set);
        let p = |name: &str| phi[plant.param_index(name).unwrap()];
        let (mp, lp, lr, jp, jr, dr, dp) = (
            p("m_p"),
            p("l_p"),
            p("L_r"),
            p("J_p"),
            p("J_r"),
            p("D_r"),
            p("D_p"),
        );
        for x in points(3, 200, 5, -3.0, 3.0) {
            let (al, thd, ald, tau) = (x[1], x[2], x[3], x[4]);
            let values = Values {
                params: phi.clone(),
                coords: vec![x[0], al],
                vels: vec![thd, ald],
                inputs: vec![tau],
                ..Values::default()
            };
            let ev = |id: Id| g.eval(id, &values);
            let (s, c) = (al.sin(), al.cos());
            // (5.2)
            let m_printed = [
                [
                    mp * lr * lr + mp * lp * lp - mp * lp * lp * c * c + jr,
                    -mp * lp * lr * c,
                ],
                [-mp * lp * lr * c, jp + mp * lp * lp],
            ];
            // (5.3) times q̇
            let c_printed = [
                2.0 * mp * lp * lp * s * c * ald * thd + mp * lp * lr * s * ald * ald,
                -mp * lp * lp * c * s * thd * thd,
            ];
            // (5.4)
            let g_printed = [0.0, -mp * lp * 9.81 * s];
            let t_printed = [tau - dr * thd, -dp * ald];
            for i in 0..2 {
                for j in 0..2 {
                    assert!(
                        (ev(mech.mass[i][j]) - m_printed[i][j]).abs() < 1e-12,
                        "M[{i}][{j}]"
                    );
                }
                assert!(
                    (ev(mech.coriolis[i]) - c_printed[i]).abs() < 1e-12,
                    "Cq̇[{i}]"
                );
                assert!((ev(mech.gravity[i]) - g_printed[i]).abs() < 1e-12, "G[{i}]");
                assert!((ev(mech.forces[i]) - t_printed[i]).abs() < 1e-12, "𝒯[{i}]");
            }
        }
    }
}

#[test]
fn explicit_f_agrees_with_solving_m() {
    let m = model("models/rotpen.icm");
    let plant = m.plant("rotpen").unwrap();
    let mut dynamics = derive(plant);
    let phi = plant.param_values(None);
    for x in points(5, 100, 5, -2.0, 2.0) {
        let state = [x[0], x[1], x[2], x[3]];
        let explicit = dynamics.eval_f(&state, &[x[4]], &phi);
        let f = dynamics.f.take();
        let solved = dynamics.eval_f(&state, &[x[4]], &phi);
        dynamics.f = f;
        for (a, b) in explicit.iter().zip(&solved) {
            assert!(
                (a - b).abs() < 1e-9 * (1.0 + b.abs()),
                "{explicit:?} vs {solved:?}"
            );
        }
    }
}

fn check_rnea_against_lagrangian(chain: &ir::Chain, seed: u64) {
    let mut g = Graph::new();
    let n = chain.joints.len();
    let tau = rnea(&mut g, chain);
    let lag = chain_lagrangian(&mut g, chain);
    for x in points(seed, 50, 3 * n, -1.5, 1.5) {
        let values = Values {
            coords: x[..n].to_vec(),
            vels: x[n..2 * n].to_vec(),
            accs: x[2 * n..].to_vec(),
            inputs: vec![0.0; n],
            ..Values::default()
        };
        for i in 0..n {
            let rnea_tau = g.eval(tau[i], &values);
            let mut lagr = g.eval(lag.coriolis[i], &values) + g.eval(lag.gravity[i], &values);
            for j in 0..n {
                lagr += g.eval(lag.mass[i][j], &values) * values.accs[j];
            }
            assert!(
                (rnea_tau - lagr).abs() < 1e-10 * (1.0 + lagr.abs()),
                "joint {i}: RNEA {rnea_tau} vs Lagrange {lagr}"
            );
        }
    }
}

#[test]
fn tulip_chain_rnea_equals_its_lagrangian() {
    let m = model("models/tulip.icm");
    let ir::PlantKind::Chain(chain) = &m.plant("tulip").unwrap().kind else {
        panic!()
    };
    check_rnea_against_lagrangian(chain, 11);
}

#[test]
fn spatial_chain_rnea_equals_its_lagrangian() {
    let src = "plant arm {
        joint a revolute z
        link l1 { mass = 1.3 kg, length = 0.4 m, com = (0.02, -0.01, 0.2), inertia = (0.02, 0.03, 0.01) }
        joint b revolute x
        link l2 { mass = 0.9 kg, length = 0.3 m, com = (0.0, 0.03, 0.1), inertia = (0.01, 0.015, 0.005) }
        joint c revolute y
        link l3 { mass = 0.5 kg, length = 0.2 m, com = (0.01, 0.0, 0.12), inertia = rod }
        output a, b, c
    }";
    let (_, m) = crate::load_str(std::path::Path::new("arm.icm"), src);
    let m = m.expect("valid");
    let ir::PlantKind::Chain(chain) = &m.plants[0].kind else {
        panic!()
    };
    check_rnea_against_lagrangian(chain, 13);
}
