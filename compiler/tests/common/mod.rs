//! What the command-line test files share.

use std::process::{Command, Output};

/// Runs the `icc` binary from the repository root.
pub fn icc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_icc"))
        .args(args)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .output()
        .expect("icc runs")
}

/// The exit code of a process that exited normally.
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
