//! Robots beyond three links (issue #19) as a user runs them: `icc sim` on the cart-pole (a
//! prismatic joint), the two-arm tree, the upper body and the 6-link arm that estimates its
//! payload. Each must stay balanced through its disturbance, and each estimate must reach the
//! true value the scenario set (a mass change the controller is not told of).

mod common;

use common::{by, converged, num, sim};
use serde_json::Value;

/// Never non-finite, and no output ever further than `limit` from its reference.
fn balanced(s: &Value, outputs: &[&str], limit: f64) {
    assert_eq!(s["non_finite"], false, "{}: non-finite", s["controller"]);
    for o in outputs {
        let e = num(&s["max_abs_error"][o]);
        assert!(e < limit, "{} fell: |{o}| reached {e}", s["controller"]);
    }
}

#[test]
fn the_cartpole_balances_and_estimates_its_pendulum_mass() {
    let all = sim("models/cartpole.icm", "mass_change");
    for name in ["cc_ekf", "smh_ekf", "itc_ekf"] {
        let s = by(&all, name);
        // 3° initial tilt, 0.1 m steps of the cart: the pendulum stays within 10°, and the
        // cart within its ±0.4 m track (0.2 m from the ±0.1 m reference after a step).
        balanced(s, &["pole"], 10f64.to_radians());
        balanced(s, &["cart"], 0.3);
        converged(s, "m_p", 4.0);
    }
}

#[test]
fn the_two_arm_tree_and_the_upper_body_survive_their_pushes() {
    let arms = sim("models/arms.icm", "push");
    for name in ["cc", "ic"] {
        balanced(by(&arms, name), &["l_pitch", "l_roll", "l_elbow"], 0.5);
    }
    // The right arm is not pushed and hangs from the fixed torso: it does not move at all.
    let ic = by(&arms, "ic");
    assert!(num(&ic["max_abs_error"]["r_pitch"]) < 1e-9);
    let body = sim("models/upper_body.icm", "push");
    for name in ["cc", "ic"] {
        balanced(
            by(&body, name),
            &["waist_pitch", "neck", "l_shoulder", "r_shoulder"],
            0.5,
        );
    }
}

#[test]
fn the_six_link_arm_estimates_its_payload_by_ekf_and_ukf() {
    let all = sim("models/arm6.icm", "payload");
    for name in ["smh_ekf", "smh_ukf"] {
        let s = by(&all, name);
        balanced(s, &["j1", "j2", "j3", "j4", "j5", "j6"], 5f64.to_radians());
        converged(s, "m_tip", 1.5);
        assert!(
            num(&s["events"]) < 100.0,
            "{name}: intermittent, not sampled"
        );
    }
}
