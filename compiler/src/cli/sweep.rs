//! `icc sweep`: a scenario over a grid of settings, in parallel.

use std::path::PathBuf;

use super::common::{commit, find_scenario, inputs, load, stage, Global, USER_ERROR};

/// The arguments of `icc sweep` (its help text is on [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// The .icm file (not with --merge).
    #[arg(required_unless_present = "merge")]
    file: Option<PathBuf>,
    /// Which scenario (not with --merge).
    #[arg(long, required_unless_present = "merge")]
    scenario: Option<String>,
    /// An axis: NAME=LO..HI:COUNT (units such as deg, ms allowed) or NAME=A,B,C. Repeatable.
    #[arg(long = "vary", required_unless_present = "merge")]
    vary: Vec<String>,
    /// Combine the shard CSVs of one sweep (run with --shard i/N, anywhere) into one
    /// sweep.csv and its figures, instead of running a sweep.
    #[arg(long, num_args = 1.., value_name = "CSV", conflicts_with_all = ["file", "scenario", "vary", "shard", "jobs"])]
    merge: Vec<PathBuf>,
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

/// `icc sweep --merge CSV… [-o DIR]`: the shards combined (default directory `out/merged-sweep`).
fn run_merge(inputs: &[PathBuf], out: Option<PathBuf>, force: bool) -> u8 {
    let target = out.unwrap_or_else(|| PathBuf::from("out").join("merged-sweep"));
    let Some(staging) = stage(&target, force, inputs) else {
        return USER_ERROR;
    };
    match icc::sweep::merge(inputs, staging.dir()) {
        Ok(r) => {
            if !commit(staging) {
                return USER_ERROR;
            }
            say!(
                "{} point(s) from {} shard(s): wrote {} and {} figure(s)",
                r.points,
                inputs.len(),
                target.join("sweep.csv").display(),
                r.figures.len()
            );
            0
        }
        Err(e) => {
            eprintln!("error: {e}");
            USER_ERROR
        }
    }
}

/// Runs `icc sweep`.
pub fn run(args: Args, global: Global) -> u8 {
    let Args {
        file,
        scenario,
        vary,
        merge,
        shard,
        jobs,
        out,
        force,
        quiet,
    } = args;
    if !merge.is_empty() {
        return run_merge(&merge, out, force);
    }
    let (Some(file), Some(scenario)) = (file, scenario) else {
        eprintln!("error: icc sweep needs FILE and --scenario (or --merge)");
        return USER_ERROR;
    };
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
    let (map, model) = match load(&file, global) {
        Ok(loaded) => loaded,
        Err(code) => return code,
    };
    let Some(sc) = find_scenario(&model, &file, &scenario) else {
        return USER_ERROR;
    };
    let target = out.unwrap_or_else(|| PathBuf::from("out").join(format!("{}-sweep", sc.name)));
    let Some(staging) = stage(&target, force, &inputs(&map)) else {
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
            e.exit_code()
        }
    }
}
