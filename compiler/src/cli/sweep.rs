//! `icc sweep`: a scenario over a grid of settings, in parallel.

use std::path::PathBuf;

use super::common::{commit, exit_code, find_scenario, load, stage, Global, USER_ERROR};

/// The arguments of `icc sweep` (its help text is on [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// The .icm file.
    file: PathBuf,
    /// Which scenario.
    #[arg(long)]
    scenario: String,
    /// An axis: NAME=LO..HI:COUNT (units such as deg, ms allowed) or NAME=A,B,C. Repeatable.
    #[arg(long = "vary", required = true)]
    vary: Vec<String>,
    /// Run only the points whose index is i mod N (for spreading a sweep over machines).
    #[arg(long)]
    shard: Option<String>,
    /// Parallel runs (default: one per core).
    #[arg(long)]
    jobs: Option<usize>,
    /// Output directory (default: out/<scenario>-sweep).
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// Replace the output directory even if icc did not write it.
    #[arg(long)]
    force: bool,
    /// No progress messages.
    #[arg(long)]
    quiet: bool,
}

/// Runs `icc sweep`.
pub fn run(args: Args, global: Global) -> u8 {
    let Args {
        file,
        scenario,
        vary,
        shard,
        jobs,
        out,
        force,
        quiet,
    } = args;
    let axes: Result<Vec<_>, String> = vary.iter().map(|v| icc::sweep::parse_axis(v)).collect();
    let axes = match axes {
        Ok(a) => a,
        Err(e) => {
            eprintln!("error: --vary {e}");
            return USER_ERROR;
        }
    };
    let shard = match shard.as_deref().map(icc::sweep::parse_shard).transpose() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: --shard {e}");
            return USER_ERROR;
        }
    };
    let (_, model) = match load(&file, global) {
        Ok(loaded) => loaded,
        Err(code) => return code,
    };
    let Some(sc) = find_scenario(&model, &file, &scenario) else {
        return USER_ERROR;
    };
    let target = out.unwrap_or_else(|| PathBuf::from("out").join(format!("{}-sweep", sc.name)));
    let Some(staging) = stage(&target, force) else {
        return USER_ERROR;
    };
    match icc::sweep::run(&model, sc, &file, &axes, shard, staging.dir(), jobs, quiet) {
        Ok(r) => {
            if !commit(staging) {
                return USER_ERROR;
            }
            let csv = r.csv.file_name().map_or(PathBuf::new(), |n| target.join(n));
            say!(
                "{} point(s): wrote {} and {} figure(s) to {}",
                r.points,
                csv.display(),
                r.figures.len(),
                target.display()
            );
            0
        }
        Err(e) => {
            eprintln!("error: {e}");
            exit_code(&e)
        }
    }
}
