//! `icc serve-plant`: a scenario's simulated plant behind a device protocol, as if it were hardware.

use std::path::PathBuf;

use super::common::{commit, duration_arg, find_scenario, inputs, load, stage, Global, USER_ERROR};

/// The arguments of `icc serve-plant` (its help text is on [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// The .icm file.
    file: PathBuf,
    /// Which scenario (true parameters, initial state, noise, imperfections).
    #[arg(long)]
    scenario: String,
    /// Where to listen, HOST:PORT.
    #[arg(long)]
    listen: String,
    /// udp or quarc.
    #[arg(long, default_value = "udp")]
    protocol: String,
    /// How long to run once a controller is there (default: the scenario's duration).
    #[arg(long)]
    duration: Option<String>,
    /// How long to wait for the first command before giving up with exit code 1.
    #[arg(long, default_value = "60s")]
    wait: String,
    /// Output directory (default: out/<scenario>-plant).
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

/// Runs `icc serve-plant`.
pub fn run(args: Args, global: Global) -> u8 {
    let Args {
        file,
        scenario,
        listen,
        protocol,
        duration,
        wait,
        out,
        force,
        faults,
        quiet,
    } = args;
    let (map, model) = match load(&file, global) {
        Ok(loaded) => loaded,
        Err(code) => return code,
    };
    let Some(sc) = find_scenario(&model, &file, &scenario) else {
        return USER_ERROR;
    };
    let seconds = match duration_arg(&duration, sc.duration) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("error: {e}");
            return USER_ERROR;
        }
    };
    if !super::common::trace_fits(
        &model,
        &sc.controllers[..1.min(sc.controllers.len())],
        seconds,
    ) {
        return USER_ERROR;
    }
    let target = out.unwrap_or_else(|| PathBuf::from("out").join(format!("{scenario}-plant")));
    let Some(staging) = stage(&target, force, &inputs(&map)) else {
        return USER_ERROR;
    };
    let session = icc::hardware::Session {
        url: format!("{protocol}://{listen}"),
        duration: seconds,
        out: staging.dir().to_path_buf(),
        faults,
        wait: Some(wait),
        quiet,
    };
    match icc::hardware::serve_plant(&model, sc, &file, &session) {
        Ok(stats) => {
            if !commit(staging) {
                return USER_ERROR;
            }
            say!("plant served: {stats}");
            say!(
                "wrote plant.csv and plant_loop.json to {}",
                target.display()
            );
            0
        }
        Err(e) => {
            eprintln!("error: {e}");
            e.exit_code()
        }
    }
}
