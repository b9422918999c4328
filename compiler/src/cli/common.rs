//! What the subcommands share: loading a model with its diagnostics, exit codes, output
//! directories and name lookups with suggestions. Subcommands import this, never each other.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

/// Exit code for a user error (bad model, arguments or environment).
pub const USER_ERROR: u8 = 1;
/// Exit code for an internal error.
pub const INTERNAL_ERROR: u8 = 2;

/// Options every subcommand takes.
#[derive(Clone, Copy, Debug)]
pub struct Global {
    /// `--deny-warnings`.
    pub deny_warnings: bool,
}

/// Loads (checks and derives) a model: prints its warnings (refusing it under
/// `--deny-warnings`) or its errors.
pub fn load(file: &Path, global: Global) -> Result<(icc::SourceMap, icc::Designed), u8> {
    let (map, result) = icc::load(file);
    let model = result.map_err(|e| report(&map, e))?;
    warnings(&map, &model, global)?;
    Ok((map, model))
}

/// Prints a loaded model's warnings, or refuses them under `--deny-warnings` (the exit code).
pub fn warnings(map: &icc::SourceMap, model: &icc::Designed, global: Global) -> Result<(), u8> {
    if !model.warnings.is_empty() {
        if global.deny_warnings {
            let denied = model
                .warnings
                .iter()
                .cloned()
                .map(icc::Diagnostic::denied)
                .collect();
            return Err(report(map, icc::CheckError::Invalid(denied)));
        }
        let color = std::io::stderr().is_terminal();
        eprint!("{}", icc::diag::render(map, &model.warnings, color));
        eprintln!("{} warning(s)", model.warnings.len());
    }
    Ok(())
}

/// Prints a check error (rendered diagnostics, or an I/O message); the user's exit code.
pub fn report(map: &icc::SourceMap, err: icc::CheckError) -> u8 {
    let code = err.exit_code();
    match err {
        icc::CheckError::Io(msg) => eprintln!("error: {msg}"),
        icc::CheckError::Invalid(diags) => {
            let color = std::io::stderr().is_terminal();
            eprint!("{}", icc::diag::render(map, &diags, color));
            eprintln!("{} error(s)", diags.len());
        }
        icc::CheckError::Bug(msg) => eprintln!("internal error: {msg}"),
    }
    code
}

/// Starts an output directory (see `icc::output`), or says why not; the commit will neither
/// replace nor remove any of `inputs` (the model and its imports, merged shards).
pub fn stage(target: &Path, force: bool, inputs: &[PathBuf]) -> Option<icc::output::Staging> {
    let mut staging = icc::output::Staging::new(target, force, icc::output::Extra::Drop)
        .map_err(|e| eprintln!("error: {e}"))
        .ok()?;
    for input in inputs {
        staging.protect(input);
    }
    Some(staging)
}

/// The files a loaded model was read from.
pub fn inputs(map: &icc::SourceMap) -> Vec<PathBuf> {
    map.files.iter().map(|f| f.path.clone()).collect()
}

/// Puts a staged output in place, or says why not.
pub fn commit(staging: icc::output::Staging) -> bool {
    staging
        .commit()
        .map_err(|e| eprintln!("error: {e}"))
        .is_ok()
}

/// The parameter set `name` of `plant` (`nominal` = no set), or an error naming the sets.
pub fn param_set<'a>(plant: &icc::ir::Plant, name: &'a str) -> Result<Option<&'a str>, u8> {
    if name == "nominal" {
        return Ok(None);
    }
    if plant.param_sets.contains_key(name) {
        return Ok(Some(name));
    }
    let sets: Vec<&str> = plant.param_sets.keys().map(String::as_str).collect();
    let hint = icc::diag::suggest(name, sets.iter().copied())
        .map_or(String::new(), |s| format!(" — did you mean `{s}`?"));
    eprintln!(
        "error: plant `{}` has no parameter set `{name}`{hint}\nsets: nominal{}",
        plant.name,
        sets.iter().map(|s| format!(", {s}")).collect::<String>()
    );
    Err(USER_ERROR)
}

/// Whether the traces of `controllers` over `seconds` (a `--duration`) fit the trace budget
/// a scenario's do (`check::scenario::MAX_TRACE_BYTES`); says why not.
pub fn trace_fits(
    model: &icc::ir::Model,
    controllers: &[icc::ir::ControllerId],
    seconds: f64,
) -> bool {
    use icc::check::scenario::{trace_bytes, MAX_TRACE_BYTES};
    let bytes = trace_bytes(model, controllers, seconds);
    if bytes > MAX_TRACE_BYTES {
        eprintln!(
            "error: --duration {seconds} s: the trace would take about {:.1} GB, more than the limit of {:.0} GB; run shorter, or in parts",
            bytes / 1e9,
            MAX_TRACE_BYTES / 1e9
        );
    }
    bytes <= MAX_TRACE_BYTES
}

/// A duration such as `20s` or `500ms`, or the default.
pub fn duration_arg(text: &Option<String>, default: f64) -> Result<f64, String> {
    match text {
        None => Ok(default),
        Some(t) => {
            let v = icc::sweep::duration(t).map_err(|e| format!("--duration: {e}"))?;
            if v > 0.0 {
                Ok(v)
            } else {
                Err(format!("--duration {t}: must be positive"))
            }
        }
    }
}

/// The index of controller `name`, or a message with a suggestion.
pub fn find_controller(
    model: &icc::ir::Model,
    file: &Path,
    name: &str,
) -> Option<icc::ir::ControllerId> {
    let found = model.controller_id(name);
    if found.is_none() {
        let names: Vec<&str> = model.controllers.iter().map(|c| c.name.as_str()).collect();
        missing("controller", name, file, &names);
    }
    found
}

/// The scenario named `name`, or a message with a suggestion.
pub fn find_scenario<'m>(
    model: &'m icc::ir::Model,
    file: &Path,
    name: &str,
) -> Option<&'m icc::ir::Scenario> {
    let found = model.scenario(name);
    if found.is_none() {
        let names: Vec<&str> = model.scenarios.iter().map(|s| s.name.as_str()).collect();
        missing("scenario", name, file, &names);
    }
    found
}

/// "error: no WHAT `name` in FILE — did you mean …?" and the names there are.
fn missing(what: &str, name: &str, file: &Path, names: &[&str]) {
    let hint = icc::diag::suggest(name, names.iter().copied())
        .map_or(String::new(), |s| format!(" — did you mean `{s}`?"));
    eprintln!(
        "error: no {what} `{name}` in {}{hint}\n{what}s: {}",
        file.display(),
        names.join(", ")
    );
}

/// `--scalar f64|f32`.
pub fn parse_scalar(text: &str) -> Result<icc::ir::Scalar, String> {
    icc::ir::Scalar::from_name(text).ok_or_else(|| format!("`{text}`: the scalar is f64 or f32"))
}
