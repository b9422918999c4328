//! What icc keeps and what it replaces when it writes: a rebuilt crate holds only the new
//! model's files and the user's, and a simulation that fails keeps every trace (#40).

mod common;
use common::{code, icc};

/// Building another model into a crate directory replaces the first model's files: its C ABI
/// (`capi/`, `include/`) does not stay behind, while a file the user added does (#40). A model
/// file name with a newline is written into the crate escaped, not as a line of TOML.
#[test]
fn a_rebuilt_crate_holds_only_the_new_model_and_the_users_files() {
    let dir = std::env::temp_dir().join(format!("icc-rebuild-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("crate");
    let o = out.to_str().unwrap();
    let first = icc(&["build", "models/tank.icm", "-o", o, "--c-abi"]);
    assert_eq!(
        code(&first),
        0,
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    assert!(out.join("capi/Cargo.toml").is_file() && out.join("include").is_dir());
    std::fs::write(out.join("NOTES.md"), "mine").unwrap();
    let odd = dir.join("odd\n[features]\ninjected = [].icm");
    std::fs::copy(
        concat!(env!("CARGO_MANIFEST_DIR"), "/../models/maglev.icm"),
        &odd,
    )
    .unwrap();
    let second = icc(&["build", odd.to_str().unwrap(), "-o", o, "--force"]);
    assert_eq!(
        code(&second),
        0,
        "{}",
        String::from_utf8_lossy(&second.stderr)
    );
    assert!(!out.join("capi").exists(), "the tank's C ABI stayed");
    assert!(!out.join("include").exists(), "the tank's header stayed");
    assert_eq!(
        std::fs::read_to_string(out.join("NOTES.md")).unwrap(),
        "mine"
    );
    let toml = std::fs::read_to_string(out.join("Cargo.toml")).unwrap();
    assert!(
        toml.contains("maglev") && !toml.contains("\ninjected"),
        "{toml}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A simulation in which one controller fails keeps everything (#40): the controller that
/// holds the plant has its whole trace, the one that loses it (designed for a plant 400 times
/// slower) its trace up to the failure, the summary says how each ended, and icc exits 1.
/// `stop when` ends a run at the user's envelope and says so.
#[test]
fn a_failed_simulation_keeps_its_traces_and_stop_when_ends_a_run() {
    let dir = std::env::temp_dir().join(format!("icc-failed-sim-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let model = dir.join("blowup.icm");
    std::fs::write(
        &model,
        "plant p {\n  param a = 1 s^-1\n  state x\n  input u\n  output y\n  A = [a]\n  B = [1]\n  C = [1]\n  \
         params fast { a = 400 s^-1 }\n}\n\
         controller naive for p { sample 1 ms; lqr Q = diag(1), R = 1; continuous }\n\
         controller good for p { sample 1 ms; params fast; lqr Q = diag(1), R = 1; continuous }\n\
         scenario run for naive, good { duration 2 s; params fast; initial x = 0.1 }\n\
         scenario envelope for naive, good { duration 2 s; params fast; initial x = 0.1; stop when |x| > 1e6 }\n",
    )
    .unwrap();
    let m = model.to_str().unwrap();
    for (scenario, key) in [("run", "failed"), ("envelope", "stopped")] {
        let out = dir.join(scenario);
        let res = icc(&[
            "sim",
            m,
            "--scenario",
            scenario,
            "-o",
            out.to_str().unwrap(),
            "--quiet",
        ]);
        let stderr = String::from_utf8_lossy(&res.stderr);
        assert_eq!(code(&res), 1, "{stderr}");
        assert!(stderr.contains("controller `naive`"), "{stderr}");
        let rows = |c: &str| {
            std::fs::read_to_string(out.join(format!("trace.{c}.csv")))
                .unwrap()
                .lines()
                .count()
        };
        // 2 s at 1 ms: samples at 0, 1 ms, …, 1.999 s, and the header.
        assert_eq!(
            rows("good"),
            1 + 2000,
            "the controller that held kept its whole trace"
        );
        let partial = rows("naive");
        assert!(partial > 10 && partial < 2000, "{scenario}: {partial} rows");
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        let naive = &summary[0];
        assert_eq!(naive["controller"], "naive");
        assert!(naive[key].as_str().is_some(), "{summary:#}");
        assert!(summary[1].get("failed").is_none() && summary[1].get("stopped").is_none());
        if key == "stopped" {
            // It stopped at the first sample beyond the envelope, long before x overflows.
            let last = std::fs::read_to_string(out.join("trace.naive.csv")).unwrap();
            let header: Vec<&str> = last.lines().next().unwrap().split(',').collect();
            let y = header.iter().position(|c| *c == "y.y").unwrap();
            let values: Vec<f64> = last
                .lines()
                .skip(1)
                .map(|l| l.split(',').nth(y).unwrap().parse().unwrap())
                .collect();
            assert!(values[values.len() - 1].abs() > 1e6);
            assert!(values[..values.len() - 1].iter().all(|v| v.abs() <= 1e6));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `icc sweep --merge` into the directory of one of its shards keeps the shards (#40): they
/// are the command's inputs, which no commit replaces or removes, though icc wrote them there.
#[test]
fn a_merge_into_a_shards_directory_keeps_the_shards() {
    let dir = std::env::temp_dir().join(format!("icc-merge-into-shard-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut manifest =
        String::from("# written by icc; the next run of the same kind replaces these files\n");
    let mut shards = Vec::new();
    for i in 0..2 {
        let name = format!("sweep.shard-{i}-of-2.csv");
        let text = format!(
            "point,q,controller,rms.y,grid_points\n{i},{},c,0.5,2\n",
            0.01 * (i + 1) as f64
        );
        std::fs::write(dir.join(&name), &text).unwrap();
        manifest.push_str(&format!("output {name}\n"));
        shards.push((dir.join(&name), text));
    }
    std::fs::write(dir.join(".icc-output"), manifest).unwrap();
    let d = dir.to_str().unwrap();
    let (a, b) = (shards[0].0.to_str().unwrap(), shards[1].0.to_str().unwrap());
    let out = icc(&["sweep", "--merge", a, b, "-o", d]);
    assert_eq!(code(&out), 0, "{}", String::from_utf8_lossy(&out.stderr));
    for (path, text) in &shards {
        assert_eq!(
            &std::fs::read_to_string(path).unwrap(),
            text,
            "{}",
            path.display()
        );
    }
    assert!(dir.join("sweep.csv").is_file());
    let _ = std::fs::remove_dir_all(&dir);
}

/// SIGINT, SIGTERM and SIGHUP during `icc sim` (#40): icc exits 1, the runner it started is
/// stopped with it, and neither the output directory nor any staging is left behind.
#[cfg(target_os = "linux")]
#[test]
fn an_interrupted_simulation_stops_its_runner_and_leaves_nothing() {
    use common::{alive, children, send};
    use std::time::{Duration, Instant};
    let dir = std::env::temp_dir().join(format!("icc-interrupted-sim-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // The tank's continuous controller for 30,000 s at 10 ms: 3 million samples, seconds of
    // runner time (a trace of ≈ 300 MB in the staging, removed on the signal).
    let model = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../models/tank.icm"))
        .unwrap()
        .replace(
            "scenario level for cc, smh, itc {",
            "scenario level for cc {",
        )
        .replace("duration 60 s", "duration 30000 s");
    let file = dir.join("long.icm");
    std::fs::write(&file, model).unwrap();
    for signal in ["INT", "TERM", "HUP"] {
        let out = dir.join(format!("out-{signal}"));
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_icc"))
            .args(["sim", file.to_str().unwrap(), "--scenario", "level", "-o"])
            .arg(&out)
            .arg("--quiet")
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("icc starts");
        // Wait for the runner (the first time, it is built: minutes at most).
        let end = Instant::now() + Duration::from_secs(600);
        let runner = loop {
            let runner = children(child.id())
                .into_iter()
                .find(|(_, exe)| exe.to_string_lossy().contains("icc-sim"));
            if let Some((pid, _)) = runner {
                break pid;
            }
            if let Ok(Some(status)) = child.try_wait() {
                panic!("icc ended before its runner was seen: {status}");
            }
            assert!(Instant::now() < end, "no runner within 600 s");
            std::thread::sleep(Duration::from_millis(10));
        };
        std::thread::sleep(Duration::from_millis(200));
        send(signal, child.id());
        let output = child.wait_with_output().expect("icc ends");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(1), "SIG{signal}: {stderr}");
        assert!(stderr.contains("interrupted"), "SIG{signal}: {stderr}");
        let end = Instant::now() + Duration::from_secs(10);
        while alive(runner) {
            assert!(
                Instant::now() < end,
                "SIG{signal}: the runner {runner} runs on"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        assert!(!out.exists(), "SIG{signal}: {} was written", out.display());
        let left: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with('.'))
            .collect();
        assert!(left.is_empty(), "SIG{signal} left {left:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
