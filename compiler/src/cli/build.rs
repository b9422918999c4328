//! `icc build`: generate the controller crate.

use std::path::PathBuf;

use super::common::{inputs, report, warnings, Global, INTERNAL_ERROR, USER_ERROR};

/// The arguments of `icc build` (its help text is on [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// The .icm file; with `--c-abi` and `-o`, several: one C library for all of them.
    #[arg(required = true, value_name = "FILE")]
    files: Vec<PathBuf>,
    /// Output directory (default: generated/<plant>).
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// Replace the output directory even if icc did not write it.
    #[arg(long)]
    force: bool,
    /// Depend on ic-runtime at this path, written into Cargo.toml exactly as given (absolute
    /// stays absolute, relative is relative to the output). Default: by version only.
    #[arg(long, value_name = "DIR")]
    runtime_path: Option<PathBuf>,
    /// Also emit a C ABI: extern "C" functions, include/<crate>.h and a staticlib.
    #[arg(long)]
    c_abi: bool,
    /// The scalar the crate computes in (default: what the controllers' `scalar` statements
    /// say, else f64). f32 is for cores whose FPU has no double precision (Cortex-M4F, M33).
    #[arg(long, value_name = "f64|f32", value_parser = super::common::parse_scalar)]
    scalar: Option<icc::ir::Scalar>,
    /// Also write a starting point beside the crate: `firmware` (a cortex-m-rt program in
    /// `firmware/` that runs the plant's first controller from the SysTick interrupt).
    #[arg(long, value_name = "firmware", value_parser = ["firmware"])]
    example: Option<String>,
}

/// Runs `icc build`.
pub fn run(args: Args, global: Global) -> u8 {
    let Args {
        files,
        out,
        force,
        runtime_path,
        c_abi,
        scalar,
        example,
    } = args;
    let runtime_path = match utf8_runtime_path(runtime_path) {
        Ok(p) => p,
        Err(code) => return code,
    };
    let options = icc::codegen::Options {
        runtime_path,
        c_abi,
        scalar,
        ..Default::default()
    };
    let file = match <[PathBuf; 1]>::try_from(files) {
        Ok([file]) => file,
        Err(files) => {
            return library(&files, out, force, example.is_some(), &options, global);
        }
    };
    // The whole pipeline in one call, as a library user's: every controller was designed
    // while loading, so no crate whose controller cannot start is written.
    let (map, built) = icc::build(&file, &options);
    let (model, mut generated) = match built {
        Ok(built) => built,
        Err(icc::BuildError::Check(e)) => return report(&map, e),
        Err(icc::BuildError::Generate(e)) => return generation_failed(&map, e),
    };
    if let Err(code) = warnings(&map, &model, global) {
        return code;
    }
    let dir = out.unwrap_or_else(|| PathBuf::from("generated").join(&generated.dir));
    if example.is_some() {
        match firmware_files(&model, &generated.package, &options) {
            Ok(files) => generated.files.extend(files),
            Err(e) => {
                eprintln!("error: --example firmware: {e}");
                return USER_ERROR;
            }
        }
    }
    if let Err(e) = icc::codegen::write_crate(&generated, &dir, force, &inputs(&map)) {
        eprintln!("error: {e}");
        return USER_ERROR;
    }
    say!("wrote {} to {}", generated.package, dir.display());
    0
}

/// `--runtime-path` as the string Cargo.toml will hold: a path that is not UTF-8 cannot be
/// written there as it is, so it is refused, not replaced by U+FFFD (which names another
/// directory).
fn utf8_runtime_path(path: Option<PathBuf>) -> Result<Option<String>, u8> {
    path.map(|p| p.into_os_string().into_string())
        .transpose()
        .map_err(|p| {
            eprintln!(
                "error: --runtime-path {}: not valid UTF-8, so Cargo.toml cannot name it",
                std::path::Path::new(&p).display()
            );
            USER_ERROR
        })
}

/// Reports why a crate could not be generated for the model of `map`: the exit code.
fn generation_failed(map: &icc::SourceMap, e: icc::codegen::GenError) -> u8 {
    match e {
        icc::codegen::GenError::Bug(_) => {
            eprintln!("{e}");
            INTERNAL_ERROR
        }
        icc::codegen::GenError::Model(d) => report(map, icc::CheckError::Invalid(vec![d])),
        e => {
            eprintln!("error: {e}");
            USER_ERROR
        }
    }
}

/// `icc build --c-abi A.icm B.icm … -o DIR`: one C library for several models
/// ([`icc::codegen::generate_library`]).
fn library(
    files: &[PathBuf],
    out: Option<PathBuf>,
    force: bool,
    example: bool,
    options: &icc::codegen::Options,
    global: Global,
) -> u8 {
    let refuse = |why: &str| {
        eprintln!("error: {why}");
        USER_ERROR
    };
    if !options.c_abi {
        return refuse(
            "several models make one C library: add --c-abi (a Rust crate is built per model)",
        );
    }
    if example {
        return refuse("--example firmware takes one model");
    }
    let Some(dir) = out else {
        return refuse("one C library of several models needs -o DIR (it holds a crate per model, capi/ and include/)");
    };
    let paths: Vec<&std::path::Path> = files.iter().map(PathBuf::as_path).collect();
    let (loaded, generated) = match icc::build_library(&paths, options) {
        Ok(built) => built,
        Err((map, icc::BuildError::Check(e))) => return report(&map, e),
        Err((map, icc::BuildError::Generate(e))) => return generation_failed(&map, e),
    };
    for (map, model) in &loaded {
        if let Err(code) = warnings(map, model, global) {
            return code;
        }
    }
    let inputs: Vec<PathBuf> = loaded.iter().flat_map(|(map, _)| inputs(map)).collect();
    if let Err(e) = icc::codegen::write_crate(&generated, &dir, force, &inputs) {
        eprintln!("error: {e}");
        return USER_ERROR;
    }
    say!(
        "wrote one C library of {} models to {}",
        files.len(),
        dir.display()
    );
    0
}

/// The files of `--example firmware` for the plant's first controller: its `Cargo.toml` points
/// `ic-runtime` at `--runtime-path` (seen from `firmware/`) or at this icc's own runtime source.
fn firmware_files(
    model: &icc::Designed,
    package: &str,
    options: &icc::codegen::Options,
) -> Result<Vec<(PathBuf, String)>, String> {
    let scalar = options.scalar.unwrap_or_else(|| model.scalar());
    let Some(plant) = icc::codegen::main_plant(model) else {
        return Err("the model has no plant".into());
    };
    let Some(c) = model.controllers.iter().find(|c| c.plant == plant) else {
        return Err("the plant has no controller to run".into());
    };
    let runtime = match &options.runtime_path {
        Some(p) if std::path::Path::new(p).is_absolute() => Some(p.clone()),
        Some(p) => Some(format!("../{p}")),
        None => std::fs::canonicalize(concat!(env!("CARGO_MANIFEST_DIR"), "/../runtime"))
            .ok()
            .and_then(|p| p.into_os_string().into_string().ok()),
    };
    Ok(icc::codegen::firmware::files(
        &model.plants[plant],
        c,
        package,
        runtime.as_deref(),
        icc::codegen::scalar::Spelling(scalar),
    ))
}
