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
    check_rnea_against_lagrangian(&chain_of(src), 13);
}

/// A chain from source (the first plant of `src`).
fn chain_of(src: &str) -> ir::Chain {
    let (_, m) = crate::load_str(std::path::Path::new("chain.icm"), src);
    let m = m.unwrap_or_else(|e| panic!("{e:?}"));
    let ir::PlantKind::Chain(chain) = &m.plants[0].kind else {
        panic!("not a chain")
    };
    chain.clone()
}

/// Planar and spatial, serial and branched, revolute and prismatic: the structures ABA must
/// handle, each with offsets, asymmetric CoMs and inertias so that no term vanishes by luck.
const STRUCTURES: [&str; 4] = [
    // A cart with a pendulum: prismatic then revolute, planar.
    "plant cartpole {
        joint cart prismatic x
        link carriage { mass = 0.57 kg, length = 0, inertia = 0 }
        joint pole revolute y
        link rod { mass = 0.23 kg, length = 0.6604 m, inertia = rod }
        actuated cart
        output cart, pole
    }",
    // Spatial, with a prismatic joint between revolute ones and a lateral joint offset.
    "plant arm {
        joint a revolute z
        link l1 { mass = 1.3 kg, length = 0.4 m, com = (0.02, -0.01, 0.2), inertia = (0.02, 0.03, 0.01) }
        joint s prismatic y
        link l2 { mass = 0.7 kg, length = 0.2 m, com = (0.01, 0.02, 0.05), inertia = (0.004, 0.002, 0.003), origin = (0.05 m, 0, 0.4 m) }
        joint b revolute x
        link l3 { mass = 0.9 kg, length = 0.3 m, com = (0.0, 0.03, 0.1), inertia = (0.01, 0.015, 0.005) }
        joint c revolute y
        link l4 { mass = 0.5 kg, length = 0.2 m, com = (0.01, 0.0, 0.12), inertia = rod }
        output a, s, b, c
    }",
    // A tree: a torso on a waist joint with two 2-link arms at the shoulders, spatial.
    "plant upper {
        joint waist revolute z
        link torso { mass = 8 kg, length = 0.5 m, com = (0, 0, 0.25 m), inertia = (0.2, 0.18, 0.05) }
        joint l_shoulder revolute y
        link l_upper parent torso { mass = 1.5 kg, length = 0.3 m, com = (0, 0.01, 0.15 m), inertia = rod, origin = (0, 0.2 m, 0.45 m) }
        joint l_elbow revolute x
        link l_fore { mass = 1 kg, length = 0.25 m, inertia = (0.005, 0.006, 0.001) }
        joint r_shoulder revolute y
        link r_upper parent torso { mass = 1.5 kg, length = 0.3 m, com = (0.01, 0, 0.15 m), inertia = rod, origin = (0, -0.2 m, 0.45 m) }
        joint r_elbow revolute x
        link r_fore { mass = 1 kg, length = 0.25 m, inertia = (0.005, 0.006, 0.001) }
        output waist, l_shoulder, l_elbow, r_shoulder, r_elbow
    }",
    // A tree whose branches start at the base, one of them prismatic, planar gravity along x.
    "plant legs {
        gravity = (-9.81, 0, 0)
        joint lift prismatic z
        link column { mass = 2 kg, length = 0.5 m, com = (0.01, 0, 0.2 m), inertia = (0.05, 0.05, 0.01) }
        joint hinge revolute y
        link flap parent base { mass = 0.8 kg, length = 0.4 m, inertia = rod, origin = (0.1 m, 0, 0) }
        joint tip revolute y
        link end parent column { mass = 0.3 kg, length = 0.2 m, inertia = rod }
        output lift, hinge, tip
    }",
];

#[test]
fn rnea_equals_the_lagrangian_for_prismatic_joints_and_trees() {
    for (k, src) in STRUCTURES.iter().enumerate() {
        check_rnea_against_lagrangian(&chain_of(src), 40 + k as u64);
    }
}

/// A structure's joint count, its graph with the RNEA's second-order form and the ABA's q̈
/// under the actuated joints' inputs.
fn aba_of(src: &str) -> (usize, Graph, Mechanical, Vec<Id>) {
    let chain = chain_of(src);
    let n = chain.joints.len();
    let mut g = Graph::new();
    let mech = chain::chain_mechanics(&mut g, &chain, n);
    let acc = aba(&mut g, &chain, &mech.forces);
    (n, g, mech, acc)
}

/// q̈ of the articulated-body algorithm against the solve M(q)⁻¹(τ − C q̇ − G) with M and the
/// bias from the recursive Newton–Euler algorithm, at random states and efforts.
#[test]
fn aba_equals_the_rnea_mass_matrix_solve() {
    for (k, src) in STRUCTURES.iter().enumerate() {
        let (n, g, mech, acc) = aba_of(src);
        for x in points(60 + k as u64, 40, 3 * n, -1.5, 1.5) {
            let values = Values {
                coords: x[..n].to_vec(),
                vels: x[n..2 * n].to_vec(),
                inputs: x[2 * n..].to_vec(),
                ..Values::default()
            };
            let m: Vec<f64> = mech
                .mass
                .iter()
                .flatten()
                .map(|&e| g.eval(e, &values))
                .collect();
            let r: Vec<f64> = mech.rhs.iter().map(|&e| g.eval(e, &values)).collect();
            let solved = nalgebra::DMatrix::from_row_slice(n, n, &m)
                .lu()
                .solve(&nalgebra::DVector::from_vec(r))
                .expect("M is regular");
            for i in 0..n {
                let by_aba = g.eval(acc[i], &values);
                assert!(
                    (by_aba - solved[i]).abs() < 1e-10 * (1.0 + solved[i].abs()),
                    "structure {k}, joint {i}: ABA {by_aba} vs solve {}",
                    solved[i]
                );
            }
        }
    }
}

/// The graph's derivatives of the articulated-body algorithm against central differences of
/// it, and, for n ≤ 3, against the symbolic Jacobian of the adjugate form.
#[test]
fn aba_derivatives_equal_finite_differences_and_the_adjugate_jacobian() {
    for (k, src) in STRUCTURES.iter().enumerate() {
        let (n, mut g, mech, acc) = aba_of(src);
        let vars: Vec<Var> = (0..n as u32)
            .map(Var::Coord)
            .chain((0..n as u32).map(Var::Vel))
            .chain((0..n as u32).map(Var::Input))
            .collect();
        let jac = g.jacobian(&acc, &vars);
        let adjugate = (n <= MAX_EXPLICIT).then(|| {
            let a = solve_adjugate(&mut g, &mech.mass, &mech.rhs);
            g.jacobian(&a, &vars)
        });
        let at = |x: &[f64]| Values {
            coords: x[..n].to_vec(),
            vels: x[n..2 * n].to_vec(),
            inputs: x[2 * n..].to_vec(),
            ..Values::default()
        };
        for x in points(80 + k as u64, 10, 3 * n, -1.2, 1.2) {
            for (c, _) in vars.iter().enumerate() {
                let h = 1e-6;
                let (mut hi, mut lo) = (x.clone(), x.clone());
                hi[c] += h;
                lo[c] -= h;
                for i in 0..n {
                    let exact = g.eval(jac[i][c], &at(&x));
                    let fd = (g.eval(acc[i], &at(&hi)) - g.eval(acc[i], &at(&lo))) / (2.0 * h);
                    assert!(
                        (exact - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                        "structure {k}: ∂q̈{i}/∂z{c} = {exact}, differences {fd}"
                    );
                    if let Some(adj) = &adjugate {
                        let other = g.eval(adj[i][c], &at(&x));
                        assert!(
                            (exact - other).abs() < 1e-9 * (1.0 + other.abs()),
                            "structure {k}: ∂q̈{i}/∂z{c} = {exact}, adjugate {other}"
                        );
                    }
                }
            }
        }
    }
}
