//! `icc linearize`: a plant's linearisation about its equilibrium.

use std::path::PathBuf;

use super::common::{load, param_set, Global, INTERNAL_ERROR, USER_ERROR};

/// The arguments of `icc linearize` (its help text is on [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// The .icm file.
    file: PathBuf,
    /// Which plant (default: the first).
    #[arg(long)]
    plant: Option<String>,
    /// Linearise at a named parameter set of the plant (`nominal`: the nominal values).
    #[arg(long)]
    params: Option<String>,
    /// Print one JSON object: names and matrices as arrays of rows.
    #[arg(long)]
    json: bool,
}

/// Runs `icc linearize`.
pub fn run(args: Args, global: Global) -> u8 {
    let Args {
        file,
        plant,
        params,
        json,
    } = args;
    let (_, model) = match load(&file, global) {
        Ok(loaded) => loaded,
        Err(code) => return code,
    };
    let index = match &plant {
        Some(name) => model.plant_id(name),
        None => model.plant_ids().next(),
    };
    let Some(index) = index else {
        let names: Vec<&str> = model.plants.iter().map(|p| p.name.as_str()).collect();
        eprintln!(
            "error: no plant `{}` in {} (plants: {})",
            plant.unwrap_or_default(),
            file.display(),
            names.join(", ")
        );
        return USER_ERROR;
    };
    let set = match params
        .as_deref()
        .map(|p| param_set(&model.plants[index], p))
        .transpose()
    {
        Ok(set) => set.flatten(),
        Err(code) => return code,
    };
    let Some(r) = icc::report::linear_report(&model, index, set) else {
        eprintln!("error: internal: the design stage did not linearise this plant there");
        return INTERNAL_ERROR;
    };
    if json {
        say!("{}", r.json());
    } else {
        say_raw!("{}", r.text());
    }
    0
}
