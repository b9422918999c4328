//! What the command-line test files share.

use std::path::PathBuf;
use std::process::{Command, Output};

use serde_json::Value;

/// Runs the `icc` binary from the repository root.
#[allow(dead_code)]
pub fn icc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_icc"))
        .args(args)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .output()
        .expect("icc runs")
}

/// The exit code of a process that exited normally.
#[allow(dead_code)]
pub fn code(out: &Output) -> i32 {
    out.status.code().expect("exited normally")
}

/// The number after `name` in a report line of `name value` pairs (`samples 10000 events 20 …`).
#[allow(dead_code)] // not every test file reads report lines
pub fn field(line: &str, name: &str) -> f64 {
    let words: Vec<&str> = line.split_whitespace().collect();
    let at = words
        .iter()
        .position(|w| *w == name)
        .unwrap_or_else(|| panic!("no `{name}` in: {line}"));
    words
        .get(at + 1)
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no number after `{name}` in: {line}"))
}

#[allow(dead_code)] // the files that simulate
/// Runs `icc ARGS -o DIR --quiet` from the workspace root and returns the file `name` it wrote.
pub fn icc_output(args: &[&str], name: &str) -> String {
    let dir = std::env::temp_dir().join(format!(
        "icc-repro-{}-{}",
        std::process::id(),
        args.join("-").replace('/', "_")
    ));
    let out = Command::new(env!("CARGO_BIN_EXE_icc"))
        .args(args)
        .args(["--quiet", "-o"])
        .arg(&dir)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .output()
        .expect("icc runs");
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(PathBuf::from(&dir).join(name)).expect(name);
    let _ = std::fs::remove_dir_all(&dir);
    text
}

/// Runs `icc sim FILE --scenario S` and returns its summaries by controller.
#[allow(dead_code)]
pub fn sim(file: &str, scenario: &str) -> Vec<Value> {
    sim_with(&["sim", file, "--scenario", scenario])
}

/// Runs `icc ARGS` (an `icc sim` with options) and returns its summaries by controller.
#[allow(dead_code)]
pub fn sim_with(args: &[&str]) -> Vec<Value> {
    let text = icc_output(args, "summary.json");
    match serde_json::from_str(&text).expect("JSON") {
        Value::Array(a) => a,
        one => vec![one],
    }
}

#[allow(dead_code)]
pub fn by<'a>(all: &'a [Value], name: &str) -> &'a Value {
    all.iter()
        .find(|s| s["controller"] == name)
        .unwrap_or_else(|| panic!("no controller {name}"))
}

#[allow(dead_code)]
pub fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

#[allow(dead_code)]
/// The estimate of `param` came within 5 % of the truth after each change, within `seconds`.
pub fn converged(s: &Value, param: &str, seconds: f64) {
    let changes = s["convergence"][param].as_array().expect("convergence");
    assert!(
        !changes.is_empty(),
        "{}: no convergence record",
        s["controller"]
    );
    for c in changes {
        let t = num(&c["within_5pct_after"]);
        assert!(
            t < seconds,
            "{}: {param} after the change at {} s took {t} s",
            s["controller"],
            c["change_at"]
        );
    }
}

/// The processes whose parent is `pid` (Linux: `/proc/<child>/stat`), with their executables.
#[allow(dead_code)] // the files that interrupt icc
pub fn children(pid: u32) -> Vec<(u32, PathBuf)> {
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter_map(|e| {
            let child: u32 = e.file_name().to_str()?.parse().ok()?;
            let stat = std::fs::read_to_string(e.path().join("stat")).ok()?;
            // `pid (comm) state ppid …`: comm may hold spaces and parentheses.
            let ppid: u32 = stat[stat.rfind(')')? + 1..]
                .split_whitespace()
                .nth(1)?
                .parse()
                .ok()?;
            let exe = std::fs::read_link(e.path().join("exe")).ok()?;
            (ppid == pid).then_some((child, exe))
        })
        .collect()
}

/// Whether process `pid` still runs (a zombie, ended but not yet reaped, does not).
#[allow(dead_code)] // the files that interrupt icc
pub fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|stat| {
        stat.rfind(')')
            .and_then(|i| stat[i + 1..].split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X")
    })
}

/// Sends `signal` (`"INT"`, `"TERM"`, `"HUP"`) to `pid` with kill(1).
#[allow(dead_code)] // the files that interrupt icc
pub fn send(signal: &str, pid: u32) {
    let status = Command::new("kill")
        .args([format!("-{signal}"), pid.to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success(), "kill -{signal} {pid}");
}
