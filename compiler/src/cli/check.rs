//! `icc check`: parse and check a model (and derive it: the operating-point and control checks
//! need the equations).

use std::path::PathBuf;

use super::common::{load, Global};

/// The arguments of `icc check` (its help text is on [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// The .icm file.
    file: PathBuf,
    /// Print the plants, controllers and scenarios as one JSON object.
    #[arg(long)]
    json: bool,
}

/// Runs `icc check`.
pub fn run(args: Args, global: Global) -> u8 {
    let Args { file, json } = args;
    let (map, model) = match load(&file, global) {
        Ok(loaded) => loaded,
        Err(code) => return code,
    };
    if json {
        let mut v = icc::json::check_json(&model);
        v["warnings"] = icc::json::diagnostics_json(&map, &model.warnings);
        say!("{v}");
    } else {
        say!(
            "{}: ok — {} plant(s), {} controller(s), {} scenario(s){}",
            file.display(),
            model.plants.len(),
            model.controllers.len(),
            model.scenarios.len(),
            match model.warnings.len() {
                0 => String::new(),
                n => format!(", {n} warning(s)"),
            }
        );
    }
    0
}
