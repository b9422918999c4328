//! The `icc` binary as a user runs it: exit codes, JSON contract, and hostile input.

use std::path::PathBuf;

mod common;
use common::{code, icc};

fn temp_file(name: &str, bytes: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("icc-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join(name);
    std::fs::write(&path, bytes).expect("write temp file");
    path
}

#[test]
fn thesis_models_check() {
    for model in [
        "models/rotpen.icm",
        "models/standing.icm",
        "models/tulip.icm",
    ] {
        let out = icc(&["check", model]);
        assert_eq!(
            code(&out),
            0,
            "{model}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn check_json_lists_plants_controllers_and_scenarios() {
    let out = icc(&["check", "models/rotpen.icm", "--json"]);
    assert_eq!(code(&out), 0);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["plants"][0]["name"], "rotpen");
    assert_eq!(
        v["plants"][0]["states"],
        serde_json::json!(["theta", "alpha", "theta_dot", "alpha_dot"])
    );
    let smh = v["controllers"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "smh_ukf")
        .expect("smh_ukf");
    assert_eq!(smh["plant"], "rotpen");
    assert_eq!(smh["hold"]["kind"], "system_matched");
    assert_eq!(smh["trigger"]["kind"], "prediction_error");
    assert_eq!(smh["estimator"]["kind"], "ukf");
    assert_eq!(
        smh["estimator"]["estimates"],
        serde_json::json!(["m_p", "l_p"])
    );
    assert_eq!(smh["redesign"], "at_events");
    let deg = std::f64::consts::PI / 180.0;
    assert!((smh["trigger"]["threshold"].as_f64().unwrap() - 0.5 * deg).abs() < 1e-15);
    let tracking = v["scenarios"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "tracking")
        .unwrap();
    assert_eq!(tracking["controller"], "cc_ekf");
}

#[test]
fn bad_model_exits_1_with_location() {
    let path = temp_file(
        "typo.icm",
        b"plant p {\n  param l_p = 1\n  coord a\n  kinetic = l_pp*a'^2\n  output a\n}\n",
    );
    let out = icc(&["check", path.to_str().unwrap()]);
    assert_eq!(code(&out), 1);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("typo.icm:4:13"), "{err}");
    assert!(err.contains("did you mean `l_p`?"), "{err}");
}

#[test]
fn missing_file_and_bad_arguments_exit_1() {
    assert_eq!(code(&icc(&["check", "no/such/file.icm"])), 1);
    assert_eq!(code(&icc(&["frobnicate"])), 1);
    assert_eq!(code(&icc(&["--help"])), 0);
    assert_eq!(code(&icc(&["check", "--help"])), 0);
}

#[test]
fn hostile_inputs_never_panic() {
    let deep = format!(
        "plant p {{ const c = {}1{} }}",
        "(".repeat(100_000),
        ")".repeat(100_000)
    );
    let mut big = String::from("plant p {\n");
    while big.len() < 10 << 20 {
        big.push_str("    param a_very_long_parameter_name_to_fill_space = 1.0 kg // padding\n");
    }
    big.push_str("}\n");
    let long_sum = format!("plant p {{ const c = 1{} }}", "+1".repeat(5 << 20));
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("empty.icm", Vec::new()),
        (
            "garbage.icm",
            (0..4096u32)
                .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
                .collect(),
        ),
        ("deep.icm", deep.into_bytes()),
        ("big.icm", big.into_bytes()),
        ("long_sum.icm", long_sum.into_bytes()),
        ("overflow.icm", b"plant p { param m = 1e999 }".to_vec()),
        ("nul.icm", b"plant p {\0}".to_vec()),
    ];
    for (name, bytes) in cases {
        let path = temp_file(name, &bytes);
        let out = icc(&["check", path.to_str().unwrap()]);
        assert_eq!(
            code(&out),
            1,
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
                .chars()
                .take(500)
                .collect::<String>()
        );
        assert!(
            String::from_utf8_lossy(&out.stderr).contains("error"),
            "{name}"
        );
    }
}

#[test]
fn linearize_json_follows_the_contract() {
    let out = icc(&["linearize", "models/rotpen.icm", "--json"]);
    assert_eq!(code(&out), 0, "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(
        v["states"],
        serde_json::json!(["theta", "alpha", "theta_dot", "alpha_dot"])
    );
    assert_eq!(v["inputs"], serde_json::json!(["tau"]));
    assert_eq!(v["A"].as_array().unwrap().len(), 4);
    assert_eq!(v["B"][2].as_array().unwrap().len(), 1);
    assert_eq!(v["controllable"], true);
    let out = icc(&[
        "linearize",
        "models/standing.icm",
        "--plant",
        "standing",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(
        v["states"],
        serde_json::json!(["theta_dot", "theta", "bias_rate", "bias"])
    );
    assert_eq!(
        code(&icc(&[
            "linearize",
            "models/standing.icm",
            "--plant",
            "nope"
        ])),
        1
    );
}

#[test]
fn design_json_follows_the_contract() {
    let out = icc(&[
        "design",
        "models/rotpen.icm",
        "--controller",
        "itc_ekf",
        "--json",
    ]);
    assert_eq!(code(&out), 0, "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    for key in [
        "states", "k", "x_ss", "u_ss", "L", "A_h", "K_h", "E_pp", "E_ph", "poles",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["k"][0].as_array().unwrap().len(), 4);
    assert_eq!(v["A_h"].as_array().unwrap().len(), 2); // N = 2 Laguerre functions
    assert_eq!(v["A_h"][1][0], -30.0); // (5.21)
    assert_eq!(
        code(&icc(&[
            "design",
            "models/rotpen.icm",
            "--controller",
            "smh_ekff"
        ])),
        1
    );
}

#[test]
fn build_writes_a_deterministic_crate_and_nothing_for_a_bad_model() {
    let dir = std::env::temp_dir().join(format!("icc-build-{}", std::process::id()));
    let (a, b) = (dir.join("a"), dir.join("b"));
    for out in [&a, &b] {
        let res = icc(&["build", "models/standing.icm", "-o", out.to_str().unwrap()]);
        assert_eq!(code(&res), 0, "{}", String::from_utf8_lossy(&res.stderr));
    }
    for file in [
        "Cargo.toml",
        "src/lib.rs",
        "src/model.rs",
        "src/model/smh_kalman.rs",
    ] {
        let (x, y) = (
            std::fs::read(a.join(file)).unwrap(),
            std::fs::read(b.join(file)).unwrap(),
        );
        assert_eq!(x, y, "{file} differs between runs");
    }
    let lib = std::fs::read_to_string(a.join("src/lib.rs")).unwrap()
        + &std::fs::read_to_string(a.join("src/model.rs")).unwrap();
    assert!(lib.contains("#![no_std]") && lib.contains("DO NOT EDIT"));
    assert!(
        !lib.contains(env!("CARGO_MANIFEST_DIR")),
        "no absolute paths in generated code"
    );
    let bad = temp_file(
        "bad_build.icm",
        b"plant p { coord q; kinetic = q'^2; output qq }",
    );
    let out = dir.join("bad");
    let res = icc(&["build", bad.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert_eq!(code(&res), 1);
    assert!(
        String::from_utf8_lossy(&res.stderr).contains("bad_build.icm:1:"),
        "same diagnostics as check"
    );
    assert!(!out.exists(), "nothing is written for a bad model");
}

#[test]
fn sim_writes_traces_summary_and_plots_per_the_contract() {
    let dir = std::env::temp_dir().join(format!("icc-sim-{}", std::process::id()));
    let started = std::time::Instant::now();
    let out = icc(&[
        "sim",
        "models/standing.icm",
        "--scenario",
        "balance",
        "-o",
        dir.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code(&out), 0, "{}", String::from_utf8_lossy(&out.stderr));
    let trace = std::fs::read_to_string(dir.join("trace.smh_kalman.csv"))
        .expect("one trace per controller");
    let header = trace.lines().next().unwrap();
    for col in [
        "t",
        "ref.theta",
        "y.theta",
        "ym.theta",
        "u.u",
        "xhat.theta_dot",
        "xhat.bias",
        "event",
        "open_loop_interval",
    ] {
        assert!(
            header.split(',').any(|c| c == col),
            "missing column {col}: {header}"
        );
    }
    assert_eq!(
        trace.lines().count(),
        30_000 + 1,
        "one row per 1 ms sample over 30 s"
    );
    let elapsed = started.elapsed().as_secs_f64();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let all = summary.as_array().expect("one object per controller");
    assert_eq!(all.len(), 4);
    assert!(
        !dir.join("timing.json").exists(),
        "the runner's timing is read into summary.json, not left beside it"
    );
    for s in all {
        // Each controller's simulation took part of the whole `icc sim` run: its 30 simulated
        // seconds over its own wall time are at least 30 s over the whole run's.
        let factor = s["realtime_factor"].as_f64().expect("realtime_factor");
        assert!(
            factor.is_finite() && factor >= 30.0 / elapsed,
            "realtime_factor {factor} with the whole run taking {elapsed} s"
        );
        for key in [
            "controller",
            "rms",
            "rms_param",
            "windows",
            "events",
            "redesigns",
            "open_loop_interval",
            "control_energy",
            "compute_ns_per_step",
            "realtime_factor",
        ] {
            assert!(s.get(key).is_some(), "summary lacks {key}");
        }
        // §3.3: the pendulum stays up, and events are spaced at least Δmin = 0.25 s apart.
        assert_eq!(s["non_finite"], false, "{s}");
        assert!(s["rms"]["theta"].as_f64().unwrap() < 0.06, "{s}"); // the initial lean is 0.05 rad
        assert!(
            s["open_loop_interval"]["min"].as_f64().unwrap() >= 0.25 - 1e-9,
            "{s}"
        );
        assert!(s["events"].as_u64().unwrap() >= 2);
    }
    assert!(dir.join("output_theta.svg").exists() && dir.join("open_loop_interval.svg").exists());
    // Deterministic: the same scenario again gives the same trace.
    // The runner built above is current, so the second run does not need cargo at all (a
    // cargo that cannot run would fail it otherwise).
    let again = dir.join("again");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_icc"))
        .args(["sim", "models/standing.icm", "--scenario", "balance", "-o"])
        .arg(&again)
        .arg("--quiet")
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .env("CARGO", "/nonexistent/cargo")
        .output()
        .expect("icc runs");
    assert_eq!(code(&out), 0, "{}", String::from_utf8_lossy(&out.stderr));
    let strip = |s: &str| -> Vec<String> {
        s.lines()
            .map(|l| l.rsplit_once(',').map_or(l, |(a, _)| a).to_string())
            .collect()
    };
    let second = std::fs::read_to_string(again.join("trace.smh_kalman.csv")).unwrap();
    assert_eq!(
        strip(&trace),
        strip(&second),
        "bit-identical apart from the compute-time column"
    );
    assert_eq!(
        code(&icc(&[
            "sim",
            "models/standing.icm",
            "--scenario",
            "balanse"
        ])),
        1
    );
}

#[test]
fn sweep_runs_a_sharded_grid_and_agrees_with_sim() {
    let dir = std::env::temp_dir().join(format!("icc-sweep-{}", std::process::id()));
    let out = icc(&[
        "sweep",
        "models/standing.icm",
        "--scenario",
        "balance",
        "--vary",
        "q=0.01rad,0.04rad",
        "--vary",
        "seed=1,2",
        "--shard",
        "0/2",
        "--jobs",
        "2",
        "-o",
        dir.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code(&out), 0, "{}", String::from_utf8_lossy(&out.stderr));
    let csv = std::fs::read_to_string(dir.join("sweep.shard-0-of-2.csv")).expect("the shard's CSV");
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(&header[..4], ["point", "q", "seed", "controller"]);
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    // Shard 0 of 2 holds the even points of the 2 × 2 grid: (q 0.01, seed 1) and (q 0.04, seed 1).
    assert_eq!(rows.len(), 2 * 4);
    assert!(rows
        .iter()
        .all(|r| r[col("point")] == "0" || r[col("point")] == "2"));
    assert!(rows.iter().all(|r| r[col("seed")] == "1"));
    // A four times larger threshold gives fewer events for every controller.
    for c in [
        "smh_luenberger",
        "smh_kalman",
        "itc_luenberger",
        "itc_kalman",
    ] {
        let events = |q: &str| -> f64 {
            rows.iter()
                .find(|r| r[col("controller")] == c && r[col("q")].starts_with(q))
                .map(|r| r[col("events")].parse().unwrap())
                .unwrap()
        };
        assert!(events("0.04") < events("0.01"), "{c}");
    }
    // The point with the model's own settings (q = 0.01 rad; the scenario's seed is 1) is the
    // plain simulation.
    let sim_dir = dir.join("sim");
    assert_eq!(
        code(&icc(&[
            "sim",
            "models/standing.icm",
            "--scenario",
            "balance",
            "-o",
            sim_dir.to_str().unwrap(),
            "--quiet",
        ])),
        0
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sim_dir.join("summary.json")).unwrap())
            .unwrap();
    for s in summary.as_array().unwrap() {
        let c = s["controller"].as_str().unwrap();
        let row = rows
            .iter()
            .find(|r| r[col("controller")] == c && r[col("point")] == "0")
            .unwrap();
        let rms: f64 = row[col("rms.theta")].parse().unwrap();
        assert_eq!(rms, s["rms"]["theta"].as_f64().unwrap(), "{c}");
    }
    // Bad axes and shards are user errors.
    for bad in [
        ["--vary", "qq=1,2", "--shard", "0/1"],
        ["--vary", "q=1ms,2ms", "--shard", "0/1"],
        ["--vary", "q=1,2", "--shard", "3/2"],
    ] {
        let mut args = vec!["sweep", "models/standing.icm", "--scenario", "balance"];
        args.extend(bad);
        assert_eq!(code(&icc(&args)), 1, "{bad:?}");
    }
}

#[test]
fn run_and_serve_plant_refuse_bad_requests_before_building_anything() {
    for (args, says) in [
        (
            &[
                "run",
                "models/rotpen.icm",
                "--controller",
                "rt_smh_ekf",
                "--backend",
                "tcp://127.0.0.1:1",
            ][..],
            "unknown protocol",
        ),
        (
            &[
                "run",
                "models/rotpen.icm",
                "--controller",
                "rt_smh_ekf",
                "--backend",
                "udp://127.0.0.1",
            ],
            "no port",
        ),
        (
            &[
                "run",
                "models/rotpen.icm",
                "--controller",
                "rt_smh_ekg",
                "--backend",
                "udp://127.0.0.1:1",
            ],
            "did you mean",
        ),
        (
            &[
                "serve-plant",
                "models/rotpen.icm",
                "--scenario",
                "realtime_protocol",
                "--listen",
                "127.0.0.1:1",
                "--protocol",
                "quarc",
                "--corrupt",
                "0.01",
            ],
            "TCP",
        ),
        (
            &[
                "serve-plant",
                "models/rotpen.icm",
                "--scenario",
                "realtime_protocol",
                "--listen",
                "127.0.0.1:1",
                "--outage",
                "100ms",
            ],
            "LENGTH@START",
        ),
        (
            &[
                "serve-plant",
                "models/rotpen.icm",
                "--scenario",
                "realtime_protocol",
                "--listen",
                "127.0.0.1:1",
                "--loss",
                "2",
            ],
            "probability",
        ),
    ] {
        let out = icc(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(code(&out), 1, "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn sim_from_another_directory_leaves_no_target_there() {
    // The runner is built under the target directory given (here the workspace's own, so the
    // build is shared with the other simulations of the suite), never in `./target` of the
    // directory icc runs in.
    let cwd = std::env::temp_dir().join(format!("icc-foreign-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&cwd);
    std::fs::create_dir_all(&cwd).expect("temp dir");
    let root = std::fs::canonicalize(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).expect("root");
    let target = root.join("target");
    let out = cwd.join("out");
    let res = std::process::Command::new(env!("CARGO_BIN_EXE_icc"))
        .arg("--target-dir")
        .arg(&target)
        .arg("sim")
        .arg(root.join("models/standing.icm"))
        .args(["--scenario", "balance", "--quiet", "-o"])
        .arg(&out)
        .current_dir(&cwd)
        .output()
        .expect("icc runs");
    assert_eq!(code(&res), 0, "{}", String::from_utf8_lossy(&res.stderr));
    assert!(out.join("summary.json").is_file());
    assert!(!cwd.join("target").exists(), "icc sim wrote ./target");
    let runners: Vec<String> = std::fs::read_dir(target.join("icc-sim"))
        .expect("the scratch directory")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        runners.iter().any(|r| r.starts_with("standing-balance-")),
        "{runners:?}"
    );
    let _ = std::fs::remove_dir_all(&cwd);
}

/// A scenario with a controller that estimates m_p and one that estimates nothing, short.
const MIXED: &str = "
scenario mixed for smh_fixed, smh_ekf {
    duration 2 s
    reference theta = square(0 deg, 11.5 deg, period = 2 s)
    at 1 s set m_p *= 1.5
    noise actuator 0.01, output 0.001, seed 1
}
";

/// A fresh directory `icc-<name>-<pid>` holding `mixed.icm`: rotpen with the scenario [`MIXED`].
fn mixed_model(name: &str) -> (PathBuf, PathBuf) {
    let dir = std::env::temp_dir().join(format!("icc-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let model = dir.join("mixed.icm");
    let text = std::fs::read_to_string(root.join("models/rotpen.icm")).unwrap() + MIXED;
    std::fs::write(&model, text).unwrap();
    // rotpen.icm imports its plant from beside it.
    std::fs::copy(
        root.join("models/rotpen_plant.icm"),
        dir.join("rotpen_plant.icm"),
    )
    .unwrap();
    (dir, model)
}

/// Four shards of a sweep, each run as its own process (as on four machines), merged with
/// `--merge`: the same file, row for row, as the sweep run in one place — with one fixed header
/// for a controller that estimates and one that does not. Incomplete or repeated shards are
/// refused.
#[test]
fn sweep_shards_merge_into_the_unsharded_sweep() {
    let (dir, model) = mixed_model("merge");
    let sweep = |extra: &[&str], out: &std::path::Path| {
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_icc"));
        cmd.arg("sweep")
            .arg(&model)
            .args(["--scenario", "mixed", "--vary", "q=0.01rad,0.02rad"])
            .args(["--vary", "seed=1,2", "--jobs", "1", "--quiet", "-o"])
            .arg(out)
            .args(extra);
        cmd
    };
    let whole = dir.join("whole");
    let out = sweep(&[], &whole).output().unwrap();
    assert_eq!(code(&out), 0, "{}", String::from_utf8_lossy(&out.stderr));
    // The four shards at once, as separate processes.
    let shards: Vec<_> = (0..4)
        .map(|i| {
            let spec = format!("{i}/4");
            sweep(&["--shard", &spec], &dir.join(format!("shard{i}")))
                .stdout(std::process::Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    for mut s in shards {
        assert!(s.wait().unwrap().success());
    }
    let csv = |i: usize| dir.join(format!("shard{i}/sweep.shard-{i}-of-4.csv"));
    let merge = |inputs: &[std::path::PathBuf], out: &str| {
        let mut args = vec!["sweep".to_string(), "--merge".into()];
        args.extend(inputs.iter().map(|p| p.to_string_lossy().into_owned()));
        args.extend(["-o".into(), dir.join(out).to_string_lossy().into_owned()]);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        icc(&args)
    };
    // Given in another order than their indices.
    let out = merge(&[csv(2), csv(0), csv(3), csv(1)], "merged");
    assert_eq!(code(&out), 0, "{}", String::from_utf8_lossy(&out.stderr));
    let want = std::fs::read_to_string(whole.join("sweep.csv")).unwrap();
    let got = std::fs::read_to_string(dir.join("merged/sweep.csv")).unwrap();
    assert_eq!(got, want, "the merge is the unsharded sweep");
    assert_eq!(want.lines().count(), 1 + 4 * 2, "4 points × 2 controllers");
    // One header for both controllers: the estimating one fills the settling times (before and
    // after the change at 1 s), the other leaves them empty.
    let header: Vec<&str> = want.lines().next().unwrap().split(',').collect();
    let settle = header
        .iter()
        .position(|c| *c == "settle.m_p.1")
        .expect("{header:?}");
    assert!(header.contains(&"settle.m_p.0"));
    for line in want.lines().skip(1) {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells.len(), header.len());
        match cells[header.iter().position(|c| *c == "controller").unwrap()] {
            "smh_fixed" => assert_eq!(cells[settle], "", "{line}"),
            "smh_ekf" => assert!(cells[settle].parse::<f64>().is_ok(), "{line}"),
            other => panic!("controller {other}"),
        }
    }
    assert!(dir.join("merged/sweep_rms_theta_smh_ekf.svg").exists());
    // A missing shard and a repeated one are refused, and nothing is written.
    let out = merge(&[csv(0), csv(1), csv(2)], "partial");
    assert_eq!(code(&out), 1);
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing points 3"));
    assert!(!dir.join("partial").exists());
    let out = merge(&[csv(0), csv(1), csv(2), csv(3), csv(3)], "twice");
    assert_eq!(code(&out), 1);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The figures of a scenario that mixes an estimating and a non-estimating controller: the
/// parameter plot's legend lists the true value and the controller that estimates it, not the
/// other; the output plot lists both; no tick reads `-0`.
#[test]
fn figures_list_only_the_controllers_that_have_the_signal() {
    let (dir, model) = mixed_model("figures");
    let out = dir.join("out");
    let res = icc(&[
        "sim",
        model.to_str().unwrap(),
        "--scenario",
        "mixed",
        "-o",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code(&res), 0, "{}", String::from_utf8_lossy(&res.stderr));
    let svg = |name: &str| std::fs::read_to_string(out.join(name)).unwrap();
    let texts = |doc: &str| -> Vec<String> {
        doc.split("<text")
            .skip(1)
            .filter_map(|t| t.split_once('>').and_then(|(_, r)| r.split_once("</text>")))
            .map(|(inner, _)| inner.trim().to_string())
            .collect()
    };
    let param = texts(&svg("param_m_p.svg"));
    assert!(param.iter().any(|t| t == "smh_ekf"), "{param:?}");
    assert!(param.iter().any(|t| t == "true"), "{param:?}");
    assert!(!param.iter().any(|t| t == "smh_fixed"), "{param:?}");
    let output = texts(&svg("output_theta.svg"));
    assert!(output.iter().any(|t| t == "smh_fixed") && output.iter().any(|t| t == "smh_ekf"));
    for name in [
        "param_m_p.svg",
        "output_theta.svg",
        "output_alpha.svg",
        "input_tau.svg",
    ] {
        for t in texts(&svg(name)) {
            let negative_zero = t.starts_with('-') && t[1..].chars().all(|c| c == '0' || c == '.');
            assert!(!negative_zero, "{name}: tick `{t}`");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Several models make one C library only with `--c-abi` and `-o`; two models that would define
/// one C symbol (the same plant twice, or plant `a` + controller `b_c` against plant `a_b` +
/// controller `c`) are refused at the second model's plant, and nothing is written.
#[test]
fn a_c_library_of_several_models_is_refused_when_it_cannot_be_one() {
    let dir = std::env::temp_dir().join(format!("icc-c-library-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.join("lib");
    let o = out.to_str().unwrap();
    let refused = |args: &[&str], says: &str| {
        let r = icc(args);
        let err = String::from_utf8_lossy(&r.stderr).into_owned();
        assert_eq!(code(&r), 1, "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?} wrote {o}");
    };
    let (tank, maglev) = ("models/tank.icm", "models/maglev.icm");
    refused(&["build", tank, maglev, "-o", o], "add --c-abi");
    refused(&["build", "--c-abi", tank, maglev], "needs -o DIR");
    refused(
        &[
            "build",
            "--c-abi",
            tank,
            maglev,
            "-o",
            o,
            "--example",
            "firmware",
        ],
        "takes one model",
    );
    refused(
        &["build", "--c-abi", tank, tank, "-o", o],
        "the C symbol `icc_tank_report` is defined by",
    );
    let plant = |name: &str, ctrl: &str| {
        format!(
            "plant {name} {{\n    state x : m\n    input u\n    output y\n    A = [-1]\n    B = [1]\n    C = [1]\n}}\n\ncontroller {ctrl} for {name} {{\n    sample 10 ms\n    lqr Q = diag(1), R = 1\n    continuous\n}}\n"
        )
    };
    std::fs::create_dir_all(&dir).unwrap();
    let (first, second) = (dir.join("first.icm"), dir.join("second.icm"));
    std::fs::write(&first, plant("a", "b_c")).unwrap();
    std::fs::write(&second, plant("a_b", "c")).unwrap();
    let both = || {
        let (a, b) = (first.to_str().unwrap(), second.to_str().unwrap());
        icc(&["build", "--c-abi", a, b, "-o", o])
    };
    let r = both();
    let err = String::from_utf8_lossy(&r.stderr).into_owned();
    assert_eq!(code(&r), 1, "{err}");
    assert!(
        err.contains("icc_a_b_c_init") && err.contains("second.icm:1:"),
        "the collision, at the second model's plant: {err}"
    );
    assert!(!out.exists());
    // Apart, the same two models make one library.
    std::fs::write(&second, plant("d", "c")).unwrap();
    let r = both();
    assert_eq!(code(&r), 0, "{}", String::from_utf8_lossy(&r.stderr));
    let lib = std::fs::read_to_string(out.join("capi/src/lib.rs")).unwrap();
    assert!(lib.contains("pub extern \"C\" fn icc_a_b_c_init") && lib.contains("fn icc_d_c_init"));
    assert_eq!(lib.matches("fn rust_eh_personality").count(), 1);
    let _ = std::fs::remove_dir_all(&dir);
}
