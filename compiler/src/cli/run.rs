//! `icc run`: a controller on this host against a rig, in real time.

use std::path::PathBuf;

use super::common::{
    commit, duration_arg, find_controller, find_scenario, inputs, load, stage, Global, USER_ERROR,
};

/// The arguments of `icc run` (its help text is on [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// The .icm file.
    file: PathBuf,
    /// Which controller.
    #[arg(long)]
    controller: String,
    /// The rig: udp://HOST:PORT or quarc://HOST:PORT[?layout].
    #[arg(long)]
    backend: String,
    /// Take the references and the adaptation start from this scenario (default: zero
    /// references, adaptation from the start).
    #[arg(long)]
    scenario: Option<String>,
    /// How long to run, e.g. 20s (default: the scenario's duration, or 10 s).
    #[arg(long)]
    duration: Option<String>,
    /// Output directory (default: out/run-<controller>).
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// Replace the output directory even if icc did not write it.
    #[arg(long)]
    force: bool,
    #[command(flatten)]
    faults: icc::hardware::LinkFaults,
    /// No build messages.
    #[arg(long)]
    quiet: bool,
}

/// Runs `icc run`.
pub fn run(args: Args, global: Global) -> u8 {
    let Args {
        file,
        controller,
        backend,
        scenario,
        duration,
        out,
        force,
        faults,
        quiet,
    } = args;
    let (map, model) = match load(&file, global) {
        Ok(loaded) => loaded,
        Err(code) => return code,
    };
    let Some(ci) = find_controller(&model, &file, &controller) else {
        return USER_ERROR;
    };
    let sc = match &scenario {
        Some(name) => {
            let Some(sc) = find_scenario(&model, &file, name) else {
                return USER_ERROR;
            };
            let mut sc = sc.clone();
            sc.controllers = vec![ci];
            sc
        }
        None => icc::hardware::bare_scenario(&model, ci, 10.0),
    };
    let seconds = match duration_arg(&duration, sc.duration) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("error: {e}");
            return USER_ERROR;
        }
    };
    if !super::common::trace_fits(&model, &[ci], seconds) {
        return USER_ERROR;
    }
    let target = out.unwrap_or_else(|| PathBuf::from("out").join(format!("run-{controller}")));
    let Some(staging) = stage(&target, force, &inputs(&map)) else {
        return USER_ERROR;
    };
    // Ctrl-C stops the rig run early and keeps its trace, summary and loop statistics.
    icc::output::keep_on_signal();
    let session = icc::hardware::Session {
        url: backend.clone(),
        duration: seconds,
        out: staging.dir().to_path_buf(),
        faults,
        wait: None,
        quiet,
    };
    let outcome = match icc::hardware::run_controller(&model, &sc, ci, &file, &session) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("error: {e}");
            return e.exit_code();
        }
    };
    let s = &outcome.summary;
    let l = s.loop_json();
    say!(
        "{:<16} rms {}  events {}  samples {}  deadline misses {}  safe outputs {}  jitter p50/p99/max {}/{}/{} µs  link {}",
        controller,
        serde_json::json!(s.rms),
        s.events,
        l["samples"],
        l["deadline_misses"],
        l["safe_outputs"],
        l["jitter_us"]["p50"],
        l["jitter_us"]["p99"],
        l["jitter_us"]["max"],
        l["link"]
    );
    if !commit(staging) {
        return USER_ERROR;
    }
    if icc::output::interrupted() {
        eprintln!(
            "interrupted: the run stopped early; what ran is in {}",
            target.display()
        );
        return USER_ERROR;
    }
    if let Some(problem) = outcome.problem(&backend) {
        eprintln!("error: {problem}");
        eprintln!(
            "(the trace and loop statistics are in {})",
            target.display()
        );
        return USER_ERROR;
    }
    say!(
        "wrote {}, summary.json, loop.json and {} plot(s) to {}",
        outcome
            .trace
            .file_name()
            .map_or("the trace".into(), |n| n.to_string_lossy()),
        outcome.plots.len(),
        target.display()
    );
    0
}
