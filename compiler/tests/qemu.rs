//! The generated §5.4 controller on emulated Cortex-M cores (examples/qemu): `rt_smh_ekf`
//! against the generated nonlinear pendulum integrated on the target itself, 5 s at 1 kHz,
//! reporting through semihosting, on a Cortex-M4F (`mps2-an386`, f64 in software) and a
//! Cortex-M7 (`mps2-an500`, built with `target-cpu=cortex-m7`: f64 in hardware). The pendulum
//! must stay up, and every reported command must equal the host's run of the same program to
//! within 1e-12 (relative): the same IEEE arithmetic on three processors. The same again for the
//! single-precision controller of `generated/rotpen_f32` (f32 on the M4F's FPU; the plant stays
//! f64), whose commands equal the host's f32 run likewise, with no failed redesign.
//!
//! Needs the `thumbv7em-none-eabihf` target and `qemu-system-arm`; without them the test says
//! so loudly and passes (`scripts/setup-embedded` installs both; `.ci/run` runs it first).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const TARGET: &str = "thumbv7em-none-eabihf";

fn root() -> PathBuf {
    std::fs::canonicalize(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).expect("root")
}

fn cargo() -> Command {
    Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
}

/// Why the embedded tools are missing, if they are.
fn missing_tools() -> Option<String> {
    let qemu = Command::new("qemu-system-arm")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    let sysroot = Command::new("rustc")
        .args(["--print", "sysroot"])
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    let target = sysroot.is_some_and(|s| Path::new(&s).join("lib/rustlib").join(TARGET).is_dir());
    match (qemu, target) {
        (true, true) => None,
        (q, t) => Some(format!(
            "{}{}",
            if q {
                ""
            } else {
                "qemu-system-arm is not installed; "
            },
            if t {
                ""
            } else {
                "the thumbv7em-none-eabihf target is not installed; "
            }
        )),
    }
}

/// Builds examples/qemu (for the target with `rustflags`, or for the host) and returns the
/// binary.
fn build(target: Option<&str>, rustflags: &str, dir: &str) -> PathBuf {
    let example = root().join("examples/qemu");
    let target_dir = root().join("target").join(dir);
    let mut cmd = cargo();
    cmd.args(["build", "-q", "--release"])
        .current_dir(&example)
        .env("CARGO_TARGET_DIR", &target_dir);
    if let Some(t) = target {
        cmd.args(["--target", t]).env("RUSTFLAGS", rustflags);
    }
    let out = cmd.output().expect("cargo runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    match target {
        Some(t) => target_dir.join(t).join("release/qemu-firmware"),
        None => target_dir.join("release/qemu-firmware"),
    }
}

/// Runs `cmd` for at most `limit`; (exit code, stdout).
fn run_bounded(mut cmd: Command, limit: Duration) -> (i32, String) {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starts");
    let stdout = child.stdout.take().expect("stdout");
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut std::io::BufReader::new(stdout), &mut s);
        s
    });
    let end = Instant::now() + limit;
    let code = loop {
        if let Ok(Some(status)) = child.try_wait() {
            break status.code().unwrap_or(-1);
        }
        if Instant::now() > end {
            let _ = child.kill();
            let _ = child.wait();
            panic!("did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    (code, reader.join().expect("reader"))
}

/// The reported commands of the run whose lines start with `tag`, by sample.
fn commands(report: &str, tag: &str) -> Vec<(u32, f64)> {
    let prefix = format!("{tag}u ");
    report
        .lines()
        .filter_map(|l| l.strip_prefix(prefix.as_str()))
        .map(|l| {
            let (k, u) = l.split_once(' ').expect("k u");
            (k.parse().expect("k"), u.parse().expect("u"))
        })
        .collect()
}

#[test]
fn the_generated_controller_balances_the_pendulum_on_emulated_cortex_m4f_and_m7() {
    if let Some(why) = missing_tools() {
        eprintln!(
            "\n*** SKIPPED the QEMU test: {why}run `scripts/setup-embedded` to install them ***\n"
        );
        return;
    }
    let host = build(None, "", "icc-qemu");
    let (code, host_report) = run_bounded(Command::new(&host), Duration::from_secs(60));
    assert_eq!(code, 0, "the host run failed:\n{host_report}");
    // The f64 controller (generated/rotpen) and the f32 one (generated/rotpen_f32).
    let tags = ["", "f32."];
    let reference: Vec<_> = tags.iter().map(|t| commands(&host_report, t)).collect();
    for r in &reference {
        assert_eq!(r.len(), 500, "{host_report}");
    }
    let link = "-C link-arg=-Tlink.x";
    let cores = [
        (
            "mps2-an386",
            "cortex-m4",
            build(Some(TARGET), link, "icc-qemu-m4f"),
        ),
        (
            "mps2-an500",
            "cortex-m7",
            build(
                Some(TARGET),
                &format!("{link} -C target-cpu=cortex-m7"),
                "icc-qemu-m7",
            ),
        ),
    ];
    for (machine, cpu, elf) in cores {
        let mut qemu = Command::new("qemu-system-arm");
        qemu.args(["-machine", machine, "-cpu", cpu, "-nographic"])
            .args(["-semihosting-config", "enable=on,target=native", "-kernel"])
            .arg(&elf);
        let (code, report) = run_bounded(qemu, Duration::from_secs(90));
        for (tag, reference) in tags.iter().zip(&reference) {
            let done = format!("{tag}done");
            let done = report.lines().find(|l| l.starts_with(&done)).unwrap_or("");
            assert_eq!(
                code, 0,
                "{cpu}: the pendulum fell or the program failed:\n{report}"
            );
            let got = commands(&report, tag);
            assert_eq!(got.len(), reference.len(), "{cpu}: {done}");
            for ((k, u), (_, r)) in got.iter().zip(reference) {
                assert!(
                    (u - r).abs() <= 1e-12 * r.abs().max(1.0),
                    "{cpu}, {tag}: command {k} is {u} on the target, {r} on the host"
                );
            }
            assert!(done.contains("samples 5000"), "{cpu}: {done}");
            assert!(done.contains("failed_redesigns 0"), "{cpu}: {done}");
        }
    }
}

/// A newcomer's model the project's models do not contain: a mass on a spring held away from
/// its rest position by a constant force (the operating point is not zero), measured by its
/// position, with a continuous and an intermittent controller.
const HELD_MASS: &str = r#"plant held_mass {
    param m = 0.5 kg
    param k = 20 N/m
    param c = 0.4 N.s/m
    state x : m, v : m/s
    input f
    output x
    A = [0, 1; -k/m, -c/m]
    B = [0; 1/m]
    C = [1, 0]
    equilibrium x = 0.05 m
}

controller cc for held_mass {
    sample 2 ms
    lqr Q = diag(100, 1), R = 0.1
    continuous
    estimator kalman { Q = 1e-6 * I; R = 1e-6 }
}

controller smh for held_mass {
    sample 2 ms
    lqr Q = diag(100, 1), R = 0.1
    hold system_matched
    trigger prediction_error on (x) threshold 1 mm min_interval 20 ms
    estimator kalman { Q = 1e-6 * I; R = 1e-6 }
}
"#;

/// `icc budget` without QEMU exits 1 and names the command that installs it; an unknown core
/// is refused the same way. Neither needs the tools.
#[test]
fn icc_budget_without_its_tools_says_how_to_install_them() {
    let dir = std::env::temp_dir().join(format!("icc-budget-missing-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let model = dir.join("held_mass.icm");
    std::fs::write(&model, HELD_MASS).expect("model");
    let out = Command::new(env!("CARGO_BIN_EXE_icc"))
        .arg("budget")
        .arg(&model)
        .env("ICC_QEMU", dir.join("no-such-qemu"))
        .output()
        .expect("icc runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("apt-get install qemu-system-arm"), "{err}");
    let out = Command::new(env!("CARGO_BIN_EXE_icc"))
        .args(["budget", "--core", "cortex-m33"])
        .arg(&model)
        .output()
        .expect("icc runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("cortex-m4f, cortex-m7, cortex-m0"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `icc budget` on a model it has not seen, on the Cortex-M4F with the text builds: every
/// controller reported, a continuous controller's every sample an event, an intermittent one's
/// first sample an event and the rest counted, the steps adding up to the samples, a stack
/// within the RAM, and each text a plausible firmware.
#[test]
fn icc_budget_measures_a_new_model_on_an_emulated_cortex_m4f() {
    if let Some(missing) = missing_tools() {
        eprintln!("SKIPPED: {missing}run scripts/setup-embedded");
        return;
    }
    let dir = std::env::temp_dir().join(format!("icc-budget-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let model = dir.join("held_mass.icm");
    std::fs::write(&model, HELD_MASS).expect("model");
    let samples = 300u64;
    let out = Command::new(env!("CARGO_BIN_EXE_icc"))
        .args(["budget", "--core", "cortex-m4f", "--json", "--samples"])
        .arg(samples.to_string())
        .arg(&model)
        .output()
        .expect("icc runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(json["core"], "cortex-m4f");
    let controllers = json["controllers"].as_array().expect("controllers");
    let names: Vec<&str> = controllers
        .iter()
        .map(|c| c["controller"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["cc", "smh"]);
    let n = |v: &serde_json::Value| v.as_u64().unwrap_or_else(|| panic!("a count: {v}"));
    for c in controllers {
        let run = &c["run"];
        let (quiet, events) = (n(&run["quiet"]["count"]), n(&run["event"]["count"]));
        assert_eq!(quiet + events, samples, "{c}");
        if c["controller"] == "cc" {
            assert_eq!(
                events, samples,
                "every sample of a continuous law is an event"
            );
        } else {
            assert!(events >= 1 && quiet > 0, "{c}");
            assert!(n(&run["quiet"]["max"]) >= n(&run["quiet"]["mean"]));
        }
        assert!(n(&c["new"]) > 0 && n(&run["event"]["mean"]) > 0, "{c}");
        // The stack below the probe's frame: what new() and step() use themselves.
        for stack in [n(&c["stack_new"]), n(&run["stack"])] {
            assert!((64..4 << 20).contains(&stack), "{c}");
        }
        let text: Vec<u64> = c["text"].as_array().expect("text").iter().map(n).collect();
        assert_eq!(text.len(), 3);
        assert!(text.iter().all(|&t| (1024..4 << 20).contains(&t)), "{c}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `icc budget` of controllers with limits on the Cortex-M4F: the held mass of [`HELD_MASS`]
/// (held at 0.05 m by f_eq = 1 N) with its force limited to (0.6 N, 1.4 N) and the position
/// softly to (0, 0.1 m), started 4 cm off so that the limits bind. Both laws run on the target;
/// each event step of the constrained ones costs more than its unconstrained twin's (its QP),
/// and the steps without events cost the same to within 5 %.
#[test]
fn icc_budget_runs_constrained_controllers_on_an_emulated_cortex_m4f() {
    if let Some(missing) = missing_tools() {
        eprintln!("SKIPPED: {missing}run scripts/setup-embedded");
        return;
    }
    let dir = std::env::temp_dir().join(format!("icc-budget-limits-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let model = dir.join("held_mass_limits.icm");
    let limited = |name: &str, law: &str| {
        format!(
            "controller {name} for held_mass {{\n    sample 2 ms\n    lqr Q = diag(100, 1), R = 0.1\n    {law}\n    estimator kalman {{ Q = 1e-6 * I; R = 1e-6 }}\n    constrain f in (0.6 N, 1.4 N)\n    constrain x in (0 m, 0.1 m) soft 1e4\n    horizon 100 ms grid 10 ms\n}}\n"
        )
    };
    let smh = "hold system_matched\n    trigger prediction_error on (x) threshold 1 mm min_interval 20 ms";
    let text = format!(
        "{HELD_MASS}\n{}\n{}",
        limited("lim_cc", "continuous"),
        limited("lim_smh", smh)
    );
    std::fs::write(&model, text).expect("model");
    let out = Command::new(env!("CARGO_BIN_EXE_icc"))
        .args([
            "budget",
            "--core",
            "cortex-m4f",
            "--json",
            "--no-text",
            "--samples",
            "300",
        ])
        .args(["--displace", "x=0.04"])
        .arg(&model)
        .output()
        .expect("icc runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let n = |v: &serde_json::Value| v.as_u64().unwrap_or_else(|| panic!("a count: {v}"));
    let by = |name: &str| {
        json["controllers"]
            .as_array()
            .expect("controllers")
            .iter()
            .find(|c| c["controller"] == name)
            .unwrap_or_else(|| panic!("no {name}: {json}"))
            .clone()
    };
    for (twin, limited) in [("cc", "lim_cc"), ("smh", "lim_smh")] {
        let (a, b) = (by(twin), by(limited));
        let (ea, eb) = (n(&a["run"]["event"]["max"]), n(&b["run"]["event"]["max"]));
        assert!(
            eb > ea,
            "{limited}'s worst event {eb} against {twin}'s {ea}: no QP ran"
        );
        if twin == "smh" {
            let (qa, qb) = (n(&a["run"]["quiet"]["mean"]), n(&b["run"]["quiet"]["mean"]));
            assert!(
                (qb as f64) <= 1.05 * qa as f64,
                "steps without events: {qb} against {qa}"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
