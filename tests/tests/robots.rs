//! Robots as chains and trees (issue #19): the cart-pole chain of `models/cartpole.icm` against
//! an independent Lagrangian derivation of the same machine and the textbook closed form; the
//! trees and the long estimating chain against their own energies and the RNEA.

use icc::design::linearize;
use icc::mechanics::derive;

fn load(path: &str) -> icc::Designed {
    icc::load(std::path::Path::new(path))
        .1
        .expect("valid model")
}

/// The cart-pole written by hand as a Lagrangian plant: cart x, pendulum angle θ from upright
/// (tipping towards +x), a uniform rod of length L on a pivot at the cart.
const CARTPOLE_LAGRANGE: &str = "plant cartpole_lagrange {
    param m_p = 0.23 kg
    const M = 0.57 kg;  const L = 0.6604 m;  const g = 9.81 m/s^2
    coord x : m, th
    input F
    kinetic = 1/2*(M + m_p)*x'^2 + m_p*(L/2)*cos(th)*x'*th' + 1/2*(m_p*L^2/12 + m_p*(L/2)^2)*th'^2
    potential = m_p*g*(L/2)*cos(th)
    force x = F
    output x, th
    equilibrium x = 0, th = 0
}";

/// The cart-pole of `models/cartpole.icm` and [`CARTPOLE_LAGRANGE`].
fn cartpoles() -> (icc::Designed, icc::Designed) {
    let (_, lag_model) = icc::load_str(std::path::Path::new("lagrange.icm"), CARTPOLE_LAGRANGE);
    (load("../models/cartpole.icm"), lag_model.expect("valid"))
}

#[test]
fn the_cartpole_chain_linearises_as_its_lagrangian_and_the_closed_form() {
    let (chain_model, lag_model) = cartpoles();
    let chain_plant = chain_model.plant("cartpole").unwrap();
    let lag_plant = &lag_model.plants[0];
    let mut chain_dyn = derive(chain_plant);
    let mut lag_dyn = derive(lag_plant);
    // At the nominal mass and away from it (the estimator's range).
    for m_p in [0.23, 0.05, 0.345, 1.2] {
        let a = linearize(chain_plant, &mut chain_dyn, &[m_p]);
        let b = linearize(lag_plant, &mut lag_dyn, &[m_p]);
        for (ra, rb) in a.a.iter().chain(&a.b).zip(b.a.iter().chain(&b.b)) {
            for (x, y) in ra.iter().zip(rb) {
                assert!(
                    (x - y).abs() < 1e-10 * (1.0 + y.abs()),
                    "m_p = {m_p}: chain {x} vs Lagrange {y}"
                );
            }
        }
        // Closed form: (M + m) ẍ + m l θ̈ = F, m l ẍ + (4/3) m l² θ̈ − m g l θ = 0, l = L/2.
        let (big_m, l, g) = (0.57, 0.3302, 9.81);
        let j = 4.0 / 3.0 * m_p * l * l;
        let det = (big_m + m_p) * j - (m_p * l).powi(2);
        let want = [
            (2, 1, -(m_p * l) * m_p * g * l / det),
            (3, 1, (big_m + m_p) * m_p * g * l / det),
        ];
        for (r, c, v) in want {
            assert!(
                (a.a[r][c] - v).abs() < 1e-10 * v.abs(),
                "A[{r}][{c}] = {} vs {v}",
                a.a[r][c]
            );
        }
        assert!((a.b[2][0] - j / det).abs() < 1e-10 * (j / det));
        assert!((a.b[3][0] + m_p * l / det).abs() < 1e-10 * (m_p * l / det));
    }
}

#[test]
fn the_cartpole_f_equals_its_lagrangian_away_from_upright() {
    let (chain_model, lag_model) = cartpoles();
    let chain_dyn = derive(chain_model.plant("cartpole").unwrap());
    let lag_dyn = derive(&lag_model.plants[0]);
    let mut seed = 7u64;
    let mut next = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 4.0 - 2.0
    };
    for _ in 0..200 {
        let x = [next() * 0.2, next(), next(), next() * 3.0];
        let u = [next() * 5.0];
        let p = [0.23 + 0.1 * next().abs()];
        let a = chain_dyn.eval_f(&x, &u, &p);
        let b = lag_dyn.eval_f(&x, &u, &p);
        for (fa, fb) in a.iter().zip(&b) {
            assert!((fa - fb).abs() < 1e-10 * (1.0 + fb.abs()), "{a:?} vs {b:?}");
        }
    }
}
