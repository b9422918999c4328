//! Single-precision controllers (`scalar f32`, issue #20) as a user runs them: `icc sim` of
//! `models/rotpen_f32.icm` in f32 and, with `--scalar f64`, the same controllers in f64. The
//! plant is simulated in f64 in both; only the controllers' arithmetic differs.

mod common;

use common::{by, converged, num, sim_with};
use serde_json::Value;

fn sim(scenario: &str, scalar: &str) -> Vec<Value> {
    let file = "models/rotpen_f32.icm";
    sim_with(&["sim", file, "--scenario", scenario, "--scalar", scalar])
}

#[test]
fn the_realtime_protocol_in_f32_matches_f64_within_ten_percent() {
    let (single, double) = (
        sim("realtime_protocol", "f32"),
        sim("realtime_protocol", "f64"),
    );
    for name in ["rt_smh_ekf", "rt_smh_ukf"] {
        let (s, d) = (by(&single, name), by(&double, name));
        assert_eq!(s["non_finite"], false);
        for o in ["theta", "alpha"] {
            let (rs, rd) = (num(&s["rms"][o]), num(&d["rms"][o]));
            assert!(
                (rs / rd - 1.0).abs() < 0.10,
                "{name}: RMS {o} {rs} in f32 against {rd} in f64"
            );
        }
        // Every redesign at an event succeeds in f32 here, and the estimate converges.
        assert_eq!(num(&s["redesign_failures"]), 0.0, "{name}");
        converged(s, "m_p", 1.0);
    }
    // Spread over the open-loop interval (one Newton step per sample, in force at the next
    // event), in f32, against the redesign at once in f64: the same control within 10 %, about
    // as many redesigns, and the estimate converges.
    let (s, d) = (by(&single, "rt_smh_ekf_spread"), by(&double, "rt_smh_ekf"));
    for o in ["theta", "alpha"] {
        let (rs, rd) = (num(&s["rms"][o]), num(&d["rms"][o]));
        assert!(
            (rs / rd - 1.0).abs() < 0.10,
            "spread: RMS {o} {rs} in f32 against {rd} at once in f64"
        );
    }
    assert!(num(&s["redesigns"]) >= 0.8 * num(&d["redesigns"]), "{s}");
    converged(s, "m_p", 1.0);
}

#[test]
fn the_tracking_study_in_f32_balances_and_estimates() {
    // §5.3 in f32: the pendulum stays up, both estimates follow the ×2.5 and ×2 changes, and
    // no more redesigns at events fail than in f64 (where the pair (A, B) after the changes is
    // close to uncontrollable: the balanced CARE solves it in f32). The RMS is not asserted
    // within 10 % of f64's here (docs/hardware.md, "Single precision", has the figures).
    let (single, double) = (sim("tracking", "f32"), sim("tracking", "f64"));
    for name in ["smh_ekf", "smh_ukf"] {
        let (s, d) = (by(&single, name), by(&double, name));
        assert!(
            num(&s["redesign_failures"]) <= num(&d["redesign_failures"]),
            "{name}: {} failed redesigns in f32, {} in f64",
            s["redesign_failures"],
            d["redesign_failures"]
        );
        assert_eq!(s["non_finite"], false);
        assert!(
            num(&s["max_abs_error"]["alpha"]) < 10f64.to_radians(),
            "{name} fell"
        );
        converged(s, "m_p", 8.0);
        converged(s, "l_p", 8.0);
    }
}
