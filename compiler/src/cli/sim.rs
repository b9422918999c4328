//! `icc sim`: a scenario against the simulated nonlinear plant, with traces, summaries and plots.

use std::path::PathBuf;

use super::common::{commit, find_scenario, inputs, load, stage, Global, USER_ERROR};

/// The arguments of `icc sim` (its help text is on [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// The .icm file.
    file: PathBuf,
    /// Which scenario.
    #[arg(long)]
    scenario: String,
    /// Output directory (default: out/<scenario>).
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// Replace the output directory even if icc did not write it.
    #[arg(long)]
    force: bool,
    /// No progress messages.
    #[arg(long)]
    quiet: bool,
    /// Simulate the controllers as built with `icc build --scalar` (the plant is always
    /// simulated in f64).
    #[arg(long, value_name = "f64|f32", value_parser = super::common::parse_scalar)]
    scalar: Option<icc::ir::Scalar>,
}

/// Runs `icc sim`.
pub fn run(args: Args, global: Global) -> u8 {
    let Args {
        file,
        scenario,
        out,
        force,
        quiet,
        scalar,
    } = args;
    let (map, mut model) = match load(&file, global) {
        Ok(loaded) => loaded,
        Err(code) => return code,
    };
    if let Some(scalar) = scalar {
        model.set_scalar(scalar);
    }
    let Some(sc) = find_scenario(&model, &file, &scenario) else {
        return USER_ERROR;
    };
    let target = out.unwrap_or_else(|| PathBuf::from("out").join(&sc.name));
    let Some(staging) = stage(&target, force, &inputs(&map)) else {
        return USER_ERROR;
    };
    let dir = staging.dir().to_path_buf();
    let outcome = match icc::simulate::run(&model, sc, &file, &dir, quiet) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("error: {e}");
            return e.exit_code();
        }
    };
    for what in &outcome.ignored {
        eprintln!(
            "warning: scenario `{}` declares {what}, which the simulator does not model yet",
            sc.name
        );
    }
    // Each controller's trace is read and summarised on its own thread.
    use rayon::prelude::*;
    let read: Vec<Result<(icc::simulate::Summary, icc::simulate::Trace), icc::Failure>> = sc
        .controllers
        .par_iter()
        .zip(&outcome.traces)
        .zip(&outcome.timing)
        .map(|((&ci, path), timing)| {
            let trace = icc::simulate::read_trace(&model, sc, ci, path, true)?;
            let mut summary = icc::simulate::summarize(&model, sc, ci, &trace)?;
            let factor = timing.as_ref().and_then(icc::simulate::realtime_factor);
            summary.realtime_factor = Some(factor);
            // A run that ended early says how; its trace holds every sample up to then.
            match timing.as_ref().and_then(|t| t.ended.as_ref()) {
                Some(ic_host::Ended::Failed(m)) => summary.failed = Some(m.clone()),
                Some(ic_host::Ended::Stopped(m)) => summary.stopped = Some(m.clone()),
                None => {}
            }
            Ok((summary, trace))
        })
        .collect();
    let mut traces = Vec::new();
    let mut summaries = Vec::new();
    for (&ci, r) in sc.controllers.iter().zip(read) {
        match r {
            Ok((summary, trace)) => {
                summaries.push(summary);
                traces.push((ci, trace));
            }
            Err(e) => {
                eprintln!("error: {e}");
                return e.exit_code();
            }
        }
    }
    let text = icc::simulate::Summary::file_text(&summaries);
    if let Err(e) = std::fs::write(dir.join("summary.json"), text) {
        eprintln!("error: cannot write summary.json: {e}");
        return USER_ERROR;
    }
    let plots = match icc::simulate::plot(&model, sc, &traces, &dir) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: plotting failed: {e}");
            return e.exit_code();
        }
    };
    for s in &summaries {
        say!(
            "{:<16} rms {}  events {}  open-loop median {:.3} s  energy {}  {:.0}× real time",
            s.controller,
            serde_json::json!(s.rms),
            s.events,
            s.open_loop_interval.median.0,
            short(s.control_energy.0),
            s.realtime_factor.flatten().unwrap_or(f64::NAN)
        );
        if s.non_finite {
            eprintln!(
                "warning: controller `{}`: `non_finite` is true in summary.json: a signal was \
                 not finite, or a metric overflowed (an RMS or the energy of finite signals \
                 too large to square is null there)",
                s.controller
            );
        }
    }
    if !commit(staging) {
        return USER_ERROR;
    }
    say!(
        "wrote {} trace(s), summary.json and {} plot(s) to {}",
        traces.len(),
        plots.len(),
        target.display()
    );
    // Controllers whose run ended early fail the command, after every trace was kept.
    let mut failed = false;
    for (&ci, timing) in sc.controllers.iter().zip(&outcome.timing) {
        if let Some(ended) = timing.as_ref().and_then(|t| t.ended.as_ref()) {
            eprintln!(
                "error: controller `{}`: {}",
                model.controllers[ci].name,
                ended.message()
            );
            failed = true;
        }
    }
    if failed {
        eprintln!(
            "(the traces up to there, the summary and the plots are in {})",
            target.display()
        );
        return USER_ERROR;
    }
    0
}

/// A number for a summary line: four decimals, or four significant digits in exponent form
/// when it is too large or small for that to read (a diverged run's energy of 1e300).
fn short(v: f64) -> String {
    if v == 0.0 || (1e-3..1e6).contains(&v.abs()) || !v.is_finite() {
        format!("{v:.4}")
    } else {
        format!("{v:.3e}")
    }
}
