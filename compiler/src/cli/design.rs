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
    // The design stage designed every controller at its own parameters; another parameter
    // set is a new design.
    let set = match params
        .as_deref()
        .map(|name| param_set(model.plant_of(&model.controllers[ci]), name))
        .transpose()
    {
        Ok(set) => set.flatten(),
        Err(code) => return code,
    };
    let (ctrl, design) = match &params {
        None => (
            model.controllers[ci].clone(),
            Ok(model.design(ci).offline.clone()),
        ),
        Some(_) => match model.design_at(ci, set) {
            Ok((ctrl, d)) => (ctrl, Ok(d)),
            Err(e) => (model.controllers[ci].clone(), Err(e)),
        },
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
