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
pub mod derive;
pub mod design;
pub mod diag;
#[cfg(feature = "cli")]
pub mod hardware;
pub mod ir;
pub mod json;
pub mod mechanics;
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
pub use diag::{Diagnostic, SourceMap};

/// Parses and checks a model file and its imports, derives its plants, then checks their
/// operating points and its controllers ([`design::sanity`]).
pub fn load(path: &Path) -> (SourceMap, Result<Derived, CheckError>) {
    let mut map = SourceMap::default();
    let result = check::check_file(&mut map, path).and_then(sane);
    (map, result)
}

/// Parses and checks model text held in memory (imports resolve relative to `path`).
pub fn load_str(path: &Path, text: &str) -> (SourceMap, Result<Derived, CheckError>) {
    let mut map = SourceMap::default();
    let result = check::check_bytes(&mut map, path, text.as_bytes().to_vec()).and_then(sane);
    (map, result)
}

fn sane(model: ir::Model) -> Result<Derived, CheckError> {
    let mut derived = derive::derive(model);
    let (warnings, errors): (Vec<_>, Vec<_>) = design::sanity::check_model(&derived)
        .into_iter()
        .partition(Diagnostic::is_warning);
    if errors.is_empty() {
        derived.set_warnings(warnings);
        Ok(derived)
    } else {
        Err(CheckError::Invalid(errors))
    }
}
