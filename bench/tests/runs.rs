//! The benchmark program builds and runs one short iteration of every op (the timings
//! themselves are not part of the test suite).

use std::process::Command;

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_icc-bench"))
        .args(args)
        .output()
        .expect("icc-bench runs")
}

#[test]
fn every_op_runs_once_and_reports_json() {
    let out = run(&["--quick", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let ops = v["ops"].as_object().expect("an `ops` object");
    for name in [
        "rotpen.f",
        "rotpen.f_jac",
        "rotpen.rk4_jac",
        "rotpen.ekf_step",
        "rotpen.ukf_step",
        "rotpen.ekf_step_generic_fd",
        "rotpen.redesign_smh",
        "rotpen.redesign_tapping",
        "care4",
        "care4_warm",
        "expm8",
        "tulip3.rnea",
        "tulip3.crba",
        "chain3.rnea",
        "chain6.rnea",
        "chain12.rnea",
        "chain24.rnea",
        "arms.rnea",
        "tulip3.aba",
        "chain3.aba",
        "chain6.aba",
        "chain12.aba",
        "chain24.aba",
        "arms.aba",
        "chain3.ekf_step",
        "arm6.ekf_step",
    ] {
        let op = &ops[name];
        assert_eq!(op["iters"], 1, "{name}");
        for key in ["median_ns", "min_ns"] {
            let t = op[key].as_f64().unwrap_or(f64::NAN);
            assert!(t.is_finite() && t > 0.0, "{name}.{key} = {t}");
        }
    }
}

#[test]
fn filter_selects_exact_names_or_substrings() {
    let out = run(&["--quick", "--json", "--filter", "rotpen.ekf_step"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let names: Vec<&String> = v["ops"].as_object().expect("ops").keys().collect();
    assert_eq!(names, ["rotpen.ekf_step"]);
    let out = run(&["--quick", "--json", "--filter", "chain"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["ops"].as_object().expect("ops").len(), 9);
}

#[test]
fn a_bad_argument_is_an_error_not_a_panic() {
    let out = run(&["--frobnicate"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown argument"));
}

#[test]
fn the_chain_cost_figure_is_written_as_svg_and_png() {
    let dir = std::env::temp_dir().join(format!("icc-bench-plot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let svg = dir.join("cost.svg");
    let out = run(&[
        "--quick",
        "--json",
        "--filter",
        "chain",
        "--plot",
        svg.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for file in ["cost.svg", "cost.png"] {
        let len = std::fs::metadata(dir.join(file))
            .map(|m| m.len())
            .unwrap_or(0);
        assert!(len > 1000, "{file}: {len} bytes");
    }
}

/// `--peers` either times CasADi's generated C (after the bench has checked that it computes
/// icc's f, Jacobian and RK4 step to 1e-9: a second derivation of the same Lagrangian) and
/// reports icc's time over it, or says that the peer is unavailable and why; never a zero.
#[test]
fn peers_are_timed_or_reported_unavailable() {
    let out = run(&["--quick", "--json", "--peers", "--filter", "rotpen."]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    // kfilter (a Rust peer, behind `--features rust-peers`) is timed or says how to build it.
    let kfilter = &v["peers"]["kfilter"];
    match kfilter["unavailable"].as_str() {
        Some(why) => assert!(why.contains("--features rust-peers"), "{why}"),
        None => {
            let r = kfilter["rotpen.ekf_step"]["icc_over_peer"]
                .as_f64()
                .expect("a ratio");
            assert!(r > 0.0 && r.is_finite(), "{r}");
        }
    }
    let casadi = &v["peers"]["casadi"];
    if let Some(why) = casadi["unavailable"].as_str() {
        eprintln!("SKIPPED: the CasADi peer is not built ({why}); bench/peers/setup builds it");
        assert!(why.contains("bench/peers/setup"), "{why}");
        assert!(v["ratios"].as_object().is_some_and(|r| r.is_empty()));
        return;
    }
    for op in [
        "rotpen.f",
        "rotpen.f_jac",
        "rotpen.rk4_jac",
        "rotpen.ekf_step",
        "rotpen.ekf_step against icc's rotpen.ukf_step",
    ] {
        let t = casadi[op]["median_ns"].as_f64().expect(op);
        assert!(t > 0.0 && t.is_finite(), "{op}: {t}");
        let r = v["ratios"][op].as_f64().expect(op);
        assert!(r > 0.0 && r.is_finite(), "{op}: {r}");
    }
}
