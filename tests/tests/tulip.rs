//! The TUlip chain of `models/tulip.icm` against the design model (4.10) it must realise, through
//! the generated crate: M(0) and the gravity stiffness ∂G/∂q at the upright pose, and the
//! gravity-compensating torques from RNEA.

use icc_gen_tulip as g;

/// (4.10), as printed.
const M_PRINTED: [[f64; 3]; 3] = [
    [6.0593, 3.383, 1.426],
    [3.383, 2.036, 0.930],
    [1.426, 0.930, 0.504],
];
const K_PRINTED: [[f64; 3]; 3] = [
    [-83.323, -41.280, -15.198],
    [-41.280, -41.280, -15.198],
    [-15.198, -15.198, -15.198],
];

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn the_chain_realises_the_printed_design_model() {
    let p = g::Params::NOMINAL;
    let x0 = [0.0; 6];
    let m = g::mass_matrix(&x0, &[0.0; 3], &p);
    let mut worst_m: f64 = 0.0;
    for i in 0..3 {
        for j in 0..3 {
            worst_m = worst_m.max(relative(m[i][j], M_PRINTED[i][j]));
        }
    }
    // K of M q̈ + K q = u is ∂G/∂q at the upright pose (G on the left of (4.1); negative, as
    // gravity destabilises), here by central differences of the generated G.
    let h = 1e-6;
    let mut worst_k: f64 = 0.0;
    for j in 0..3 {
        let (mut xp, mut xm) = (x0, x0);
        xp[j] += h;
        xm[j] -= h;
        let (gp, gm) = (
            g::gravity(&xp, &[0.0; 3], &p),
            g::gravity(&xm, &[0.0; 3], &p),
        );
        for i in 0..3 {
            let k = (gp[i] - gm[i]) / (2.0 * h);
            worst_k = worst_k.max(relative(k, K_PRINTED[i][j]));
        }
    }
    // The residual (docs/reproduction.md): the printed digits of M, and 0.02 % in K₁₁.
    assert!(worst_m < 2e-4, "M(0) differs from (4.10) by {worst_m:e}");
    assert!(worst_k < 3e-4, "∂G/∂q differs from (4.10) by {worst_k:e}");
    println!("relative residual against (4.10): M {worst_m:.1e}, K {worst_k:.1e}");
}

#[test]
fn upright_pose_needs_the_rnea_torques_and_they_hold_it() {
    // With the forward CoM offsets of Table 4.1 the upright pose needs torques; RNEA with
    // q̇ = q̈ = 0 gives them (4.14), they equal G(0), and with them the chain is at rest.
    let p = g::Params::NOMINAL;
    let zero = [0.0; 3];
    let tau = g::rnea(&zero, &zero, &zero, &p);
    let gravity = g::gravity(&[0.0; 6], &zero, &p);
    for i in 0..3 {
        assert!((tau[i] - gravity[i]).abs() < 1e-12);
        assert!((tau[i] - g::U_EQ[i]).abs() < 1e-12);
    }
    // Σ m g x_CoM over the links above each joint (all links upright, offsets forward): a
    // closed form for the hip, the last link alone.
    let hip = 8.1584 * 9.81 * 0.06;
    assert!(
        (tau[2].abs() - hip).abs() < 1e-9 * hip,
        "{} vs {hip}",
        tau[2]
    );
    let f = g::f(&[0.0; 6], &g::U_EQ, &p);
    assert!(f.iter().all(|v| v.abs() < 1e-12), "{f:?}");
}
