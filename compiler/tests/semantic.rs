//! The meaning-level checks from the command line: warnings pass unless `--deny-warnings`,
//! control-theoretic refusals exit 1 with a location, and `--params SET` designs and linearises
//! at a parameter set (checked against the set's own numbers: the realtime set's lighter
//! pendulum changes A's gravity column).

mod common;
use common::{code, icc};

#[test]
fn warnings_pass_unless_denied() {
    let file = "tests/warn/warn_stable_mode_unreachable.icm";
    let ok = icc(&["check", file]);
    assert_eq!(code(&ok), 0);
    let err = String::from_utf8_lossy(&ok.stderr);
    assert!(
        err.contains("warning:") && err.contains("1 warning(s)"),
        "{err}"
    );
    let denied = icc(&["check", file, "--deny-warnings"]);
    assert_eq!(code(&denied), 1);
    let err = String::from_utf8_lossy(&denied.stderr);
    assert!(
        err.contains("error:") && err.contains("--deny-warnings"),
        "{err}"
    );
    let json = icc(&["check", file, "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&json.stdout).expect("json");
    assert_eq!(v["warnings"][0]["level"], "warning");
    assert!(v["warnings"][0]["line"].as_u64().unwrap() > 0);
}

#[test]
fn refusals_are_located_with_exit_1() {
    for file in [
        "tests/err/ctrl_unstable_mode_unreachable.icm",
        "tests/err/timing_delay_above_min_interval.icm",
        "tests/err/cover_no_estimator_partial_outputs.icm",
        "tests/err/dim_length_in_deg.icm",
    ] {
        for cmd in ["check", "build"] {
            let out = icc(&[cmd, file, "-o", "/nonexistent/never-written"]
                [..if cmd == "check" { 2 } else { 4 }]);
            assert_eq!(code(&out), 1, "{cmd} {file}");
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(err.contains(&format!("{file}:")), "{err}");
        }
    }
}

#[test]
fn params_set_on_the_command_line() {
    let nominal = icc(&["linearize", "models/rotpen.icm", "--json"]);
    let set = icc(&[
        "linearize",
        "models/rotpen.icm",
        "--params",
        "realtime",
        "--json",
    ]);
    assert_eq!(code(&set), 0);
    let (a, b): (serde_json::Value, serde_json::Value) = (
        serde_json::from_slice(&nominal.stdout).unwrap(),
        serde_json::from_slice(&set.stdout).unwrap(),
    );
    // Same keys, different numbers.
    assert_eq!(
        a.as_object().unwrap().keys().collect::<Vec<_>>(),
        b.as_object().unwrap().keys().collect::<Vec<_>>()
    );
    assert_ne!(a["A"], b["A"]);
    let bad = icc(&[
        "design",
        "models/rotpen.icm",
        "--controller",
        "rt_smh_ekf",
        "--params",
        "realtim",
    ]);
    assert_eq!(code(&bad), 1);
    assert!(String::from_utf8_lossy(&bad.stderr).contains("did you mean `realtime`"));
    // The controller's own set is the default: asking for it explicitly changes nothing but
    // its overrides (m_p = 0.07 kg), so the gains differ from the set's plain values.
    let own = icc(&[
        "design",
        "models/rotpen.icm",
        "--controller",
        "rt_smh_ekf",
        "--json",
    ]);
    let plain = icc(&[
        "design",
        "models/rotpen.icm",
        "--controller",
        "rt_smh_ekf",
        "--params",
        "realtime",
        "--json",
    ]);
    let (own, plain): (serde_json::Value, serde_json::Value) = (
        serde_json::from_slice(&own.stdout).unwrap(),
        serde_json::from_slice(&plain.stdout).unwrap(),
    );
    assert_ne!(own["k"], plain["k"]);
}
