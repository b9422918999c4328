//! The thesis' simulation studies as a user runs them (`icc sim` on the scenarios in `models/`),
//! against what the thesis reports. docs/reproduction.md has the figures and the comparison; a
//! test here fails if a controller that the thesis reports as stable, and that icc reproduces as
//! stable, falls over, or an adaptive estimate the thesis reports converging does not. Where
//! icc departs from the printed settings (the process noise of §5.3) the model file and the docs
//! say so.

mod common;

use common::{by, icc_output, num, sim};
use serde_json::Value;

/// Stayed up: the pendulum angle never left ±`limit` rad of its reference.
fn stayed_up(s: &Value, output: &str, limit: f64) -> bool {
    !s["non_finite"].as_bool().unwrap_or(true) && num(&s["max_abs_error"][output]) < limit
}

#[test]
fn standing_balance_section_3_3() {
    // SMH and ITC × Luenberger and Kalman with Table 3.1 timing (Δmin = 0.25 s): all balance,
    // and the open-loop intervals start at Δmin and grow well beyond it (Figs. 3.5–3.7), the
    // SMH's longer than the ITC's (the thesis: 0.5–3.5 s against 0.5–2.5 s).
    let all = sim("models/standing.icm", "balance");
    for s in &all {
        let name = s["controller"].as_str().unwrap_or("?");
        assert!(stayed_up(s, "theta", 0.15), "{name} fell: {s}");
        let iv = &s["open_loop_interval"];
        assert!((num(&iv["min"]) - 0.25).abs() < 1e-9, "{name}: {iv}");
        assert!(num(&iv["median"]) > 2.0 * 0.25, "{name}: {iv}");
    }
    for est in ["luenberger", "kalman"] {
        let smh = num(&by(&all, &format!("smh_{est}"))["open_loop_interval"]["median"]);
        let itc = num(&by(&all, &format!("itc_{est}"))["open_loop_interval"]["median"]);
        assert!(smh > itc, "{est}: SMH {smh} s vs ITC {itc} s");
    }
}

#[test]
fn rotpen_non_adaptive_fig_5_2() {
    // Fixed model: all three follow the square reference. m_p 0.230 → 0.345 kg at 17.5 s: the
    // thesis reports CC least affected and SMH oscillating but following; both reproduce. (It
    // reports ITC unstable; in icc ITC oscillates and stays up, see docs/reproduction.md.)
    let fixed = sim("models/rotpen.icm", "fixed_model");
    for s in &fixed {
        assert!(stayed_up(s, "alpha", 0.1), "{s}");
        assert!(num(&s["rms"]["theta"]) < 0.08, "{s}");
    }
    let varying = sim("models/rotpen.icm", "varying_mass");
    let (cc, smh) = (by(&varying, "cc_fixed"), by(&varying, "smh_fixed"));
    assert!(stayed_up(cc, "alpha", 0.1), "{cc}");
    assert!(stayed_up(smh, "alpha", 0.5), "{smh}");
    let rms = |s: &Value| num(&s["rms"]["theta"]);
    let fixed_cc = rms(by(&fixed, "cc_fixed"));
    assert!(
        rms(cc) < 1.1 * fixed_cc,
        "CC is barely affected: {} vs {fixed_cc}",
        rms(cc)
    );
    assert!(rms(cc) < rms(smh), "CC is the least affected");
    // SMH oscillates after the change: its α error is far above the fixed-model run's.
    assert!(
        num(&smh["max_abs_error"]["alpha"])
            > 3.0 * num(&by(&fixed, "smh_fixed")["max_abs_error"]["alpha"])
    );
}

/// Seconds after parameter change `k` (0: the start) until the estimate of `param` stayed within
/// 5 % of the truth for 1 s; NaN if it never did.
fn settle(s: &Value, param: &str, k: usize) -> f64 {
    num(&s["convergence"][param][k]["within_5pct_after"])
}

#[test]
fn rotpen_adaptive_section_5_3() {
    // With the process noise of (5.22) × 100 (models/rotpen.icm says why) all six adaptive
    // controllers balance through the ×2.5 mass and ×2 length changes, and in tracking every
    // estimate comes within 5 % of the changed value before the next change: the thesis reports
    // ≈2.5 s (m_p) and ≈5 s (l_p) for IC, the CC estimates waiting for the next reference step.
    let controllers = [
        "cc_ekf", "smh_ekf", "itc_ekf", "cc_ukf", "smh_ukf", "itc_ukf",
    ];
    let tracking = sim("models/rotpen.icm", "tracking");
    for c in controllers {
        let s = by(&tracking, c);
        assert!(stayed_up(s, "alpha", 0.5), "tracking {c}: {s}");
        let (m, l) = (settle(s, "m_p", 1), settle(s, "l_p", 2));
        assert!(m < 10.0, "tracking {c}: m_p within 5 % after {m} s");
        assert!(l < 12.5, "tracking {c}: l_p within 5 % after {l} s");
        if c != "cc_ekf" {
            assert!(l < 5.0, "tracking {c}: l_p within 5 % after {l} s");
        }
    }
    // Regulation: all six balance; without a reference to excite the plant the EKF-based ICs'
    // estimates still converge after each change (the UKF-based ones and CC do not always).
    let regulation = sim("models/rotpen.icm", "regulation");
    for c in controllers {
        let s = by(&regulation, c);
        assert!(stayed_up(s, "alpha", 0.5), "regulation {c}: {s}");
    }
    for c in ["smh_ekf", "itc_ekf"] {
        let s = by(&regulation, c);
        let (m, l) = (settle(s, "m_p", 1), settle(s, "l_p", 2));
        assert!(m < 10.0 && l < 12.5, "regulation {c}: m_p {m} s, l_p {l} s");
    }
}

#[test]
fn rotpen_section_5_3_with_the_printed_process_noise_is_not_reproduced() {
    // The other side of the × 100: back at the printed Q (a factor 0.01 on the model's), the
    // same seed loses some of the adaptive IC controllers — so the factor is what makes §5.3.
    let csv = icc_output(
        &[
            "sweep",
            "models/rotpen.icm",
            "--scenario",
            "tracking",
            "--vary",
            "process_noise_scale=0.01",
        ],
        "sweep.csv",
    );
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let (ci, ai) = (col("controller"), col("max_abs_error.alpha"));
    let fell: Vec<String> = lines
        .map(|l| l.split(',').map(str::to_string).collect::<Vec<_>>())
        .filter(|r| !matches!(r[ai].parse::<f64>(), Ok(a) if a < 0.5))
        .map(|r| r[ci].clone())
        .collect();
    assert!(
        fell.iter()
            .any(|c| c.starts_with("smh") || c.starts_with("itc")),
        "with the printed Q every IC balanced: {fell:?}"
    );
}

#[test]
fn rotpen_real_time_protocol_section_5_4() {
    // Against the simulated rig, all six controllers recover from the 12° release and follow
    // the ±10° square wave for 60 s, before and after adaptation is enabled at t_a = 30 s; the
    // mass estimate (started at 2 × 0.07 kg) comes within 5 % of the true 0.127 kg.
    let all = sim("models/rotpen.icm", "realtime_protocol");
    assert_eq!(all.len(), 6);
    for s in &all {
        let name = s["controller"].as_str().unwrap_or("?");
        assert!(stayed_up(s, "alpha", 0.25), "{name}: {s}");
        for w in ["before", "after"] {
            let rms = num(&s["windows"][w]["rms"]["theta"]);
            assert!(rms < 0.2, "{name} {w}: RMS θ {rms}");
        }
        let settled = &s["convergence"]["m_p"][0]["within_5pct_after"];
        assert!(settled.is_number(), "{name}: m_p never within 5 %: {s}");
        assert!(
            num(&s["windows"]["after"]["rms_param"]["m_p"]) < 0.01,
            "{name}: {s}"
        );
    }
}

#[test]
fn tulip_perturbation_section_4_3() {
    // The chain of models/tulip.icm (Table 4.1 made consistent with (4.10)), a 0.5 s pull at the
    // trunk: CC, ICc and ICe recover, and without unmodelled friction CC and ICc return to the
    // set point; ICe's open-loop intervals rise above Δmin = 32 ms.
    let all = sim("models/tulip.icm", "perturbation_medium");
    for s in &all {
        let name = s["controller"].as_str().unwrap_or("?");
        for joint in ["ankle", "knee", "hip"] {
            assert!(stayed_up(s, joint, 0.5), "{name} {joint}: {s}");
            let e = num(&s["windows"]["after"]["outputs"][joint]["mean_abs_error"]);
            let bound = if name.starts_with("ice") {
                2f64.to_radians()
            } else {
                1e-4
            };
            assert!(e < bound, "{name} {joint}: e_w {e}");
        }
    }
    let ice = num(&by(&all, "ice_medium")["open_loop_interval"]["median"]);
    assert!(ice > 0.032 * 2.0, "ICe median interval {ice}");
    // Unmodelled Coulomb friction leaves the joint-angle shift (4.19) that the robot shows.
    let friction = sim("models/tulip.icm", "perturbation_friction");
    for s in &friction {
        let shift = num(&s["shift"]["knee"]).abs();
        assert!(
            shift > 0.5f64.to_radians(),
            "{}: knee shift {shift}",
            s["controller"]
        );
    }
}

#[test]
fn a_twelve_link_chain_is_balanced_by_generated_cc_and_ic() {
    // Scale: the generated controller of a 12-DoF spatial chain (24 states) designs itself at
    // start-up and recovers from a push on the last link.
    let all = sim("models/bench/chain12.icm", "push");
    assert_eq!(all.len(), 2);
    for s in &all {
        for j in 1..=12 {
            assert!(stayed_up(s, &format!("j{j}"), 0.3), "{s}");
        }
    }
    // IC acts at events only: far fewer than the 2,500 samples.
    assert!(by(&all, "ic")["events"].as_u64().unwrap_or(u64::MAX) < 250);
}
