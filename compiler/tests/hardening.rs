//! Hostile use of the `icc` binary (issue #15): every case ends in a diagnostic or a defined
//! status with exit code 1 — never a panic (2), a hang or lost output.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

mod common;
use common::{code, icc};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("icc-hard-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// A model file `name` with `text` in a fresh scratch directory of its own.
fn model_file(name: &str, text: &str) -> PathBuf {
    let m = scratch(name.trim_end_matches(".icm")).join(name);
    std::fs::write(&m, text).expect("model file");
    m
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

#[test]
fn only_regular_files_are_read() {
    let dir = scratch("files");
    let fifo = dir.join("fifo.icm");
    let made = Command::new("mkfifo").arg(&fifo).status();
    let mut paths = vec!["/dev/zero".to_string(), "/dev/null".to_string()];
    if made.is_ok_and(|s| s.success()) {
        paths.push(s(&fifo).to_string());
    }
    let import = dir.join("import.icm");
    std::fs::write(&import, "import \"/dev/zero\"\n").unwrap();
    paths.push(s(&import).to_string());
    for p in &paths {
        let out = icc(&["check", p]);
        assert_eq!(code(&out), 1, "{p}: {}", stderr(&out));
        assert!(
            stderr(&out).contains("regular file"),
            "{p}: {}",
            stderr(&out)
        );
    }
}

#[test]
fn a_closed_pipe_ends_quietly() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_icc"))
        .args(["linearize", "models/rotpen.icm"])
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("icc starts");
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("icc ends");
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    assert!(!stderr(&out).contains("panicked"), "{}", stderr(&out));
}

#[test]
fn bad_addresses_and_durations_are_user_errors() {
    let run = [
        "run",
        "models/rotpen.icm",
        "--controller",
        "rt_smh_ekf",
        "--backend",
    ];
    let serve = [
        "serve-plant",
        "models/rotpen.icm",
        "--scenario",
        "realtime_protocol",
    ];
    for (head, tail, says) in [
        (
            &run[..],
            &["quarc://127.0.0.1:99999"][..],
            "outside 1–65535",
        ),
        (&run, &["udp://::1:5000"], "brackets"),
        (
            &run,
            &["udp://127.0.0.1:5000", "--duration", "1e300s"],
            "limit",
        ),
        (
            &run,
            &["udp://127.0.0.1:5000", "--watchdog", "1e400s"],
            "finite",
        ),
        (
            &serve,
            &["--listen", "127.0.0.1:5000", "--wait", "1e300s"],
            "limit",
        ),
    ] {
        let args: Vec<&str> = head.iter().chain(tail).copied().collect();
        let out = icc(&args);
        assert_eq!(code(&out), 1, "{args:?}: {}", stderr(&out));
        assert!(stderr(&out).contains(says), "{args:?}: {}", stderr(&out));
    }
}

#[test]
fn a_scenario_too_long_for_its_traces_is_refused_at_check() {
    let m = model_file(
        "long.icm",
        "plant p { state x; input u; output x; A = [-1]; B = [1]; C = [1] }\n\
         controller c for p { sample 1 ms; lqr Q = 1, R = 1; continuous }\n\
         scenario forever for c { duration 1e9 s }\n",
    );
    let out = icc(&["check", s(&m)]);
    assert_eq!(code(&out), 1);
    assert!(stderr(&out).contains("long.icm:3:"), "{}", stderr(&out));
}

#[test]
fn build_never_overwrites_a_directory_icc_did_not_write() {
    let dir = scratch("build");
    let project = dir.join("project");
    std::fs::create_dir_all(project.join("src")).unwrap();
    std::fs::write(project.join("Cargo.toml"), "[package]\nname = \"mine\"\n").unwrap();
    std::fs::write(project.join("src/lib.rs"), "// mine\n").unwrap();
    let out = icc(&["build", "models/standing.icm", "-o", s(&project)]);
    assert_eq!(code(&out), 1, "{}", stderr(&out));
    assert!(stderr(&out).contains("--force"));
    assert_eq!(
        std::fs::read_to_string(project.join("src/lib.rs")).unwrap(),
        "// mine\n"
    );
    // Its own output it replaces, keeping what it does not generate.
    let mine = dir.join("crate");
    assert_eq!(
        code(&icc(&["build", "models/standing.icm", "-o", s(&mine)])),
        0
    );
    std::fs::write(mine.join("Cargo.lock"), "# kept\n").unwrap();
    let out = icc(&["build", "models/rotpen.icm", "-o", s(&mine)]);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    assert!(std::fs::read_to_string(mine.join("Cargo.toml"))
        .unwrap()
        .contains("icc-gen-rotpen"));
    assert_eq!(
        std::fs::read_to_string(mine.join("Cargo.lock")).unwrap(),
        "# kept\n"
    );
    let out = icc(&["build", "models/standing.icm", "-o", s(&project), "--force"]);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    assert_eq!(left.len(), 2, "no staging directory left behind: {left:?}");
}

/// A controller designed on a stable model runs an unstable plant: the simulation diverges.
const DIVERGES: &str = "plant real { state x; input u; output x; A = [300]; B = [1]; C = [1] }\n\
    plant model { state x; input u; output x; A = [-1]; B = [1]; C = [1] }\n\
    controller c for real { sample 10 ms; design_model model; lqr Q = 1, R = 1; continuous }\n\
    scenario go for c { duration 5 s; initial x = 1 }\n";

/// A stable plant with a fast mode at -1e6 rad/s sampled at 1 ms (|λ h| = 1000).
const STIFF: &str = "plant s { state a, b; input u; output a, b; A = [-1e6, 0; 0, -1]; B = [1; 1]; C = [1, 0; 0, 1] }\n\
    controller c for s { sample 1 ms; lqr Q = diag(1, 1), R = 1; continuous }\n\
    scenario go for c { duration 1 s; initial a = 1, b = 1 }\n";

#[test]
fn simulations_stop_on_non_finite_numbers_and_keep_stiff_plants_stable() {
    let dir = scratch("sim");
    let (bad, stiff) = (dir.join("diverges.icm"), dir.join("stiff.icm"));
    std::fs::write(&bad, DIVERGES).unwrap();
    std::fs::write(&stiff, STIFF).unwrap();
    let out_dir = dir.join("out");
    let ok = icc(&[
        "sim",
        s(&stiff),
        "--scenario",
        "go",
        "-o",
        s(&out_dir),
        "--quiet",
    ]);
    assert_eq!(code(&ok), 0, "{}", stderr(&ok));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["non_finite"], false, "{summary}");
    // The fast state decays within the first sample: its RMS over 1 s is that of one sample of
    // 1 (sqrt(1/1000)); the slow one stays below its initial value.
    let rms_a = summary["rms"]["a"].as_f64().unwrap();
    assert!((rms_a - (1e-3f64).sqrt()).abs() < 1e-3, "{summary}");
    assert!(summary["rms"]["b"].as_f64().unwrap() < 1.0, "{summary}");
    assert_eq!(summary["redesign_failures"], 0);
    // The diverging run fails with exit 1 and says when and which state; it keeps what ran
    // (#40): its trace up to the failure and a summary that says `failed`.
    let bad_run = icc(&[
        "sim",
        s(&bad),
        "--scenario",
        "go",
        "-o",
        s(&out_dir),
        "--quiet",
    ]);
    assert_eq!(code(&bad_run), 1, "{}", stderr(&bad_run));
    let msg = stderr(&bad_run);
    assert!(
        msg.contains("non-finite at t =") && msg.contains("state `x`"),
        "{msg}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap())
            .unwrap();
    assert!(
        summary["failed"]
            .as_str()
            .is_some_and(|m| m.contains("non-finite")),
        "{summary}"
    );
    assert!(out_dir.join("trace.csv").exists());
}

/// A controller whose design fails (its unstable mode at +2 is not reachable from the input) is
/// a diagnostic at the controller for `design` and `build`, with exit 1, and nothing is built.
#[test]
fn a_design_that_cannot_succeed_is_refused_before_anything_is_built() {
    let m = model_file("unstabilisable.icm",
        "plant p { state x, y; input u; output x, y; A = [1, 0; 0, 2]; B = [1; 0]; C = [1, 0; 0, 1] }\n\
         controller c for p { sample 1 ms; lqr Q = 1 * I, R = 1; continuous }\n",
    );
    let out = m.with_file_name("crate");
    for args in [
        vec!["design", s(&m), "--controller", "c"],
        vec!["build", s(&m), "-o", s(&out)],
    ] {
        let res = icc(&args);
        assert_eq!(code(&res), 1, "{args:?}: {}", stderr(&res));
        assert!(
            stderr(&res).contains("unstabilisable.icm:2:12"),
            "{}",
            stderr(&res)
        );
        assert!(stderr(&res).contains("stabilis"), "{}", stderr(&res));
    }
    assert!(!out.exists());
}

/// A Kalman filter on a plant whose unstable mode (+2) the output cannot see has no
/// steady-state gain: an error naming detectability, not a gain after 20,000 iterations.
#[test]
fn an_undetectable_kalman_filter_is_an_error() {
    let m = model_file(
        "undetectable.icm",
        "plant p { state x, y; input u; output x; A = [1, 0; 0, 2]; B = [1; 1]; C = [1, 0] }\n\
         controller c for p {\n    sample 10 ms\n    lqr Q = 1 * I, R = 1\n    continuous\n    \
         estimator kalman {\n        Q = 1e-3 * I\n        R = 1e-4 * I\n    }\n}\n",
    );
    let out = icc(&["design", s(&m), "--controller", "c"]);
    assert_eq!(code(&out), 1, "{}", stderr(&out));
    assert!(stderr(&out).contains("detectable"), "{}", stderr(&out));
}

/// A byte-order mark (some Windows editors write one) is not part of the text.
#[test]
fn a_byte_order_mark_is_skipped() {
    let dir = scratch("bom");
    let m = dir.join("bom.icm");
    let mut bytes = b"\xEF\xBB\xBF".to_vec();
    bytes.extend_from_slice(
        b"plant p { param m = 1 kg; coord q; input u; kinetic = 1/2*m*q'^2; force q = u; output q }\n",
    );
    std::fs::write(&m, bytes).unwrap();
    let out = icc(&["check", s(&m)]);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
}

/// `icc run` with nobody at the address (IPv4 or IPv6) fails with exit 1 and says so, and
/// keeps what it wrote.
#[test]
fn a_run_without_a_rig_is_not_a_success() {
    let dir = scratch("norig");
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("a port")
        .port();
    for host in ["127.0.0.1", "[::1]"] {
        if host.starts_with('[') && std::net::UdpSocket::bind("[::1]:0").is_err() {
            continue; // no IPv6 loopback on this machine
        }
        let out_dir = dir.join(if host.starts_with('[') { "v6" } else { "v4" });
        let url = format!("udp://{host}:{port}");
        let out = icc(&[
            "run",
            "models/rotpen.icm",
            "--controller",
            "rt_smh_ekf",
            "--backend",
            &url,
            "--duration",
            "300ms",
            "-o",
            s(&out_dir),
            "--quiet",
        ]);
        assert_eq!(code(&out), 1, "{url}: {}", stderr(&out));
        assert!(
            stderr(&out).contains("no measurement arrived"),
            "{url}: {}",
            stderr(&out)
        );
        assert!(
            out_dir.join("loop.json").exists(),
            "{url}: the output is kept"
        );
    }
}

/// A number an f32 crate cannot hold (beyond ±3.4e38, where it would round to infinity) is
/// refused at the plant, naming the item that holds it, and nothing is written; the same model
/// in f64 builds.
#[test]
fn a_constant_beyond_f32_is_refused_naming_its_item() {
    let text = "plant p {\n  param m = 1 kg\n  param k = 1 N/m\n  param z = 1e39\n  coord q\n  input u\n  kinetic = 1/2*m*q'^2\n  potential = 1/2*k*q^2\n  force q = u\n  output q, q_dot\n}\ncontroller c for p {\n  scalar f32\n  sample 10 ms\n  lqr Q = diag(1, 1), R = 1\n  continuous\n}\n";
    let m = model_file("beyond_f32.icm", text);
    let out_dir = m.with_file_name("crate");
    let out = icc(&["build", s(&m), "-o", s(&out_dir)]);
    let err = stderr(&out);
    assert_eq!(code(&out), 1, "{err}");
    assert!(err.contains("beyond_f32.icm:1:"), "{err}");
    assert!(
        err.contains("`NOMINAL`") && err.contains("range of f32"),
        "{err}"
    );
    assert!(!out_dir.exists(), "nothing is written");
    let f64_model = m.with_file_name("in_f64.icm");
    std::fs::write(&f64_model, text.replace("scalar f32", "scalar f64")).unwrap();
    let out = icc(&["build", s(&f64_model), "-o", s(&out_dir)]);
    assert_eq!(code(&out), 0, "{}", stderr(&out));
}
