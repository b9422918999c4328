//! icc compiles `.icm` controller models into specialised, fixed-size, `no_std` Rust crates.
//!
//! The pipeline, one module per stage:
//! ```text
//! source ──syntax──▶ AST ──check──▶ ir::Model ──mechanics──▶ equations ──design──▶ numbers ──codegen──▶ crate
//! ```
#![deny(missing_docs)]

pub mod builder;
pub mod check;
pub mod codegen;
pub mod design;
pub mod diag;
pub mod hardware;
pub mod ir;
pub mod json;
pub mod mechanics;
pub mod output;
pub mod plotting;
pub mod report;
pub mod simulate;
pub mod sweep;

pub mod sym;
pub mod syntax;

use std::path::Path;

pub use builder::Builder;
pub use check::CheckError;
pub use diag::{Diagnostic, SourceMap};

/// Parses and checks a model file and its imports, then its plants' operating points
/// ([`design::sanity`]).
pub fn load(path: &Path) -> (SourceMap, Result<ir::Model, CheckError>) {
    let mut map = SourceMap::default();
    let result = check::check_file(&mut map, path).and_then(sane);
    (map, result)
}

/// Parses and checks model text held in memory (imports resolve relative to `path`).
pub fn load_str(path: &Path, text: &str) -> (SourceMap, Result<ir::Model, CheckError>) {
    let mut map = SourceMap::default();
    let result = check::check_bytes(&mut map, path, text.as_bytes().to_vec()).and_then(sane);
    (map, result)
}

fn sane(mut model: ir::Model) -> Result<ir::Model, CheckError> {
    let (warnings, errors): (Vec<_>, Vec<_>) = design::sanity::check_model(&model)
        .into_iter()
        .partition(Diagnostic::is_warning);
    if errors.is_empty() {
        model.warnings = warnings;
        Ok(model)
    } else {
        Err(CheckError::Invalid(errors))
    }
}
