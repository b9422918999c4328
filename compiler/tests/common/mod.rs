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
