//! icc compiles `.icm` controller models into specialised, fixed-size, `no_std` Rust crates.
//!
//! The pipeline, one module per stage, each run once per command and its value handed on
//! ([`build`] is the whole of `icc build` in one function):
//! ```text
//! source ─syntax─▶ AST ─check─▶ ir::Model ─derive─▶ Derived ─design─▶ Designed ─codegen─▶ Generated ─emit─▶ files
//! ```
//! - [`check`] resolves names, units and dimensions: [`ir::Model`], numbers in SI.
//! - [`derive()`](derive::derive) derives each plant's equations once: [`Derived`].
//! - [`design`] checks each plant at its operating points and each controller at its design
//!   point, and designs every controller with the runtime's routines: [`Designed`]. [`load`]
//!   runs these three.
//! - [`codegen`] turns a designed model into files in memory: [`codegen::Generated`].
//! - [`codegen::write_crate`] (through [`output`]) is the only writer of a crate.
//!
//! With the default `cli` feature the library also has the simulation runner, sweeps and rigs
//! (`simulate`, `sweep`, `hardware`); a `build.rs` takes `default-features = false`.
#![deny(missing_docs)]

#[cfg(feature = "cli")]
pub mod budget;
pub mod builder;
pub mod check;
pub mod codegen;
pub mod derive;
pub mod design;
pub mod diag;
pub mod failure;
#[cfg(feature = "cli")]
pub mod hardware;
pub mod ir;
pub mod json;
pub mod linalg;
pub mod mechanics;
pub mod names;
pub mod output;
#[cfg(feature = "plot")]
pub mod plotting;
pub mod report;
#[cfg(feature = "cli")]
pub mod simulate;
#[cfg(feature = "cli")]
pub mod sweep;

pub mod sym;
pub mod syntax;

use std::path::Path;

pub use builder::Builder;
pub use check::CheckError;
pub use derive::Derived;
pub use design::Designed;
pub use diag::{Diagnostic, SourceMap};
pub use failure::Failure;

/// Parses and checks a model file and its imports, derives its plants, then checks their
/// operating points and its controllers ([`design::sanity`]).
pub fn load(path: &Path) -> (SourceMap, Result<Designed, CheckError>) {
    let mut map = SourceMap::default();
    let result = check::check_file(&mut map, path).and_then(sane);
    (map, result)
}

/// Parses and checks model text held in memory (imports resolve relative to `path`).
pub fn load_str(path: &Path, text: &str) -> (SourceMap, Result<Designed, CheckError>) {
    let mut map = SourceMap::default();
    let result = check::check_bytes(&mut map, path, text.as_bytes().to_vec()).and_then(sane);
    (map, result)
}

/// Why [`build`] stopped.
#[derive(Debug)]
pub enum BuildError {
    /// The model did not load: diagnostics (or an I/O message).
    Check(CheckError),
    /// No crate could be generated.
    Generate(codegen::GenError),
}

/// `icc build` as one function: load (check ▶ derive ▶ design), then generate. Writing the
/// files is the caller's ([`codegen::write_crate`], or [`Builder`] for a build script).
pub fn build(
    path: &Path,
    options: &codegen::Options,
) -> (
    SourceMap,
    Result<(Designed, codegen::Generated), BuildError>,
) {
    let (map, loaded) = load(path);
    let result = loaded.map_err(BuildError::Check).and_then(|designed| {
        let generated =
            codegen::generate(&designed, path, options).map_err(BuildError::Generate)?;
        Ok((designed, generated))
    });
    (map, result)
}

/// A model that loaded, with its source map (for its warnings).
pub type Loaded = (SourceMap, Designed);

/// `icc build --c-abi A.icm B.icm …` as one function: load each model, then generate one C
/// library over them ([`codegen::generate_library`]). A failure carries the source map of the
/// model it is in.
pub fn build_library(
    paths: &[&Path],
    options: &codegen::Options,
) -> Result<(Vec<Loaded>, codegen::Generated), (SourceMap, BuildError)> {
    let mut loaded = Vec::new();
    for path in paths {
        match load(path) {
            (map, Ok(model)) => loaded.push((map, model)),
            (map, Err(e)) => return Err((map, BuildError::Check(e))),
        }
    }
    let models: Vec<(&Designed, &Path)> = loaded
        .iter()
        .zip(paths)
        .map(|((_, model), path)| (model, *path))
        .collect();
    match codegen::generate_library(&models, options) {
        Ok(generated) => Ok((loaded, generated)),
        Err((i, e)) => Err((loaded.swap_remove(i).0, BuildError::Generate(e))),
    }
}

fn sane(model: ir::Model) -> Result<Designed, CheckError> {
    let mut derived = derive::derive(model);
    let (diags, designs, equations) = design::sanity::check_model(&derived);
    let (warnings, errors): (Vec<_>, Vec<_>) = diags.into_iter().partition(Diagnostic::is_warning);
    if !errors.is_empty() {
        return Err(CheckError::Invalid(errors));
    }
    // Without an error every controller was designed.
    let designs = designs
        .into_iter()
        .collect::<Option<Vec<_>>>()
        .ok_or_else(|| CheckError::Bug("a controller was not designed".into()))?;
    derived.set_warnings(warnings);
    Ok(Designed::new(derived, designs, equations))
}
