//! `icc design`: a controller's offline design, with the runtime's routines.

use std::path::PathBuf;

use super::common::{find_controller, load, param_set, report, Global, USER_ERROR};

/// The arguments of `icc design` (its help text is on [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// The .icm file.
    file: PathBuf,
    /// Which controller.
    #[arg(long)]
    controller: String,
    /// Design at a named parameter set of the plant (`nominal`: the nominal values) instead
    /// of the controller's own parameters.
    #[arg(long)]
    params: Option<String>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// Runs `icc design`.
pub fn run(args: Args, global: Global) -> u8 {
    let Args {
        file,
        controller,
        params,
        json,
    } = args;
    let (map, model) = match load(&file, global) {
        Ok(loaded) => loaded,
        Err(code) => return code,
    };
    let Some(ci) = find_controller(&model, &file, &controller) else {
        return USER_ERROR;
    };
    let mut ctrl = model.controllers[ci].clone();
    // The design stage designed every controller at its own parameters; another parameter
    // set is a new design.
    let design = match &params {
        None => model
            .design_of(&ctrl)
            .map(|d| d.offline.clone())
            .ok_or_else(|| "internal error: the controller was not designed".to_string()),
        Some(name) => {
            let plant = model.plant_of(&ctrl);
            let set = match param_set(plant, name) {
                Ok(set) => set,
                Err(code) => return code,
            };
            ctrl.params = plant.param_values(set);
            ctrl.param_set = set.map(str::to_string);
            icc::design::offline(&model, &ctrl)
        }
    };
    let ctrl = &ctrl;
    match design {
        Ok(d) if json => say!("{}", d.json(ctrl)),
        Ok(d) => say_raw!("{}", d.text(ctrl)),
        Err(e) => {
            let d = icc::design::verify::design_failed(ctrl, e);
            return report(&map, icc::CheckError::Invalid(vec![d]));
        }
    }
    0
}
