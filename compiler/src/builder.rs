//! The `build.rs` API (the prost-build pattern): generate a model's code into `OUT_DIR` at build
//! time and `include!` it.
//!
//! ```no_run
//! // in build.rs, inside `fn main()`:
//! icc::Builder::new().compile("models/rotpen.icm").expect("valid model");
//! // src/main.rs:
//! // #[allow(clippy::all, non_snake_case)]
//! // mod rotpen { include!(concat!(env!("OUT_DIR"), "/rotpen.rs")); }
//! ```
//! The host crate depends on `ic-runtime` and `nalgebra` (no_std, `libm`).

use std::path::{Path, PathBuf};

/// Configures and runs code generation from a build script.
#[derive(Clone, Debug, Default)]
pub struct Builder {
    out_dir: Option<PathBuf>,
}

impl Builder {
    /// A builder writing to `$OUT_DIR`.
    pub fn new() -> Builder {
        Builder::default()
    }

    /// Writes somewhere else than `$OUT_DIR`.
    pub fn out_dir(mut self, dir: impl Into<PathBuf>) -> Builder {
        self.out_dir = Some(dir.into());
        self
    }

    /// Checks `model` and writes `<plant>.rs` (the equations, Jacobians, estimation models and
    /// controllers) to the output directory; returns its path. Diagnostics come back rendered as
    /// the error, so a build script can print them; cargo is told to rerun when the model changes.
    pub fn compile(&self, model: impl AsRef<Path>) -> Result<PathBuf, String> {
        let model = model.as_ref();
        let options = crate::codegen::Options {
            single_file: true,
            ..Default::default()
        };
        let (map, result) = crate::build(model, &options);
        for file in &map.files {
            println!("cargo:rerun-if-changed={}", file.path.display());
        }
        let generated = match result {
            Ok((_, generated)) => generated,
            Err(crate::BuildError::Check(crate::CheckError::Io(msg))) => return Err(msg),
            Err(crate::BuildError::Check(crate::CheckError::Bug(msg))) => {
                return Err(format!("internal error: {msg}"))
            }
            Err(crate::BuildError::Check(crate::CheckError::Invalid(diags))) => {
                return Err(crate::diag::render(&map, &diags, false))
            }
            Err(crate::BuildError::Generate(crate::codegen::GenError::Model(d))) => {
                return Err(crate::diag::render(&map, &[d], false))
            }
            Err(crate::BuildError::Generate(e)) => return Err(e.to_string()),
        };
        let out = match &self.out_dir {
            Some(d) => d.clone(),
            None => PathBuf::from(
                std::env::var_os("OUT_DIR")
                    .ok_or("OUT_DIR is not set: call this from build.rs or set out_dir")?,
            ),
        };
        let body = generated
            .files
            .iter()
            .find(|(p, _)| p.ends_with("model.rs"))
            .map(|(_, t)| t.clone())
            .ok_or("internal error: no model.rs generated")?;
        std::fs::create_dir_all(&out)
            .map_err(|e| format!("cannot create {}: {e}", out.display()))?;
        let path = out.join(format!("{}.rs", generated.dir));
        // Whole or not at all, as every file icc writes: cargo never `include!`s half a file.
        let tmp = crate::output::sibling(&path, "tmp");
        std::fs::write(&tmp, body)
            .and_then(|()| std::fs::rename(&tmp, &path))
            .map_err(|e| {
                let _ = std::fs::remove_file(&tmp);
                format!("cannot write {}: {e}", path.display())
            })?;
        Ok(path)
    }
}
