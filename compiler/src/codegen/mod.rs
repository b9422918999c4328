//! IR → Rust: one `quote!` fragment per generated item, assembled into a `syn::File` and printed
//! by prettyplease. The same input gives byte-identical output; no path, time or hash order
//! reaches it.

mod c_abi;
mod controller;
mod emit_expr;
pub mod firmware;
mod items;
pub mod layout;

mod numbers;
mod products;
pub mod scalar;

use std::path::{Path, PathBuf};

use proc_macro2::{Literal, TokenStream};

use crate::design::Designed;
use crate::diag::Diagnostic;
use crate::ir::Model;

pub use emit_expr::{block, number};
pub use items::param_leaf;

/// A generated crate: its name and files (relative path, contents).
#[derive(Clone, Debug, PartialEq)]
pub struct Generated {
    /// The Cargo package name.
    pub package: String,
    /// The directory name under `generated/`.
    pub dir: String,
    /// Files relative to the crate root.
    pub files: Vec<(PathBuf, String)>,
}

/// Why a crate could not be generated.
#[derive(Debug, Clone, PartialEq)]
pub enum GenError {
    /// The model has no plant to generate code for: exit code 1.
    NoPlant,
    /// The model cannot be generated as written (a budget, a non-finite constant): a
    /// diagnostic at the plant, the user's to fix, exit code 1.
    Model(Diagnostic),
    /// icc produced something invalid: a bug, exit code 2.
    Bug(String),
}

impl std::fmt::Display for GenError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GenError::NoPlant => f.write_str("the model defines no plant to generate code for"),
            GenError::Model(d) => {
                f.write_str(&d.message)?;
                d.notes.iter().try_for_each(|n| write!(f, "; {n}"))
            }
            GenError::Bug(m) => write!(f, "internal error: {m}"),
        }
    }
}

impl From<GenError> for String {
    fn from(e: GenError) -> String {
        e.to_string()
    }
}

/// The generation budget: most lines the generated Rust sources (`src/model.rs` and its
/// modules' files) may have together (docs/language.md, Limits).
pub const MAX_EMITTED_LINES: usize = 400_000;

/// Why no crate can be made of the emitted sources, if there is a reason: together they are
/// over `budget` lines.
fn over_budget(sources: &[(PathBuf, String)], budget: usize) -> Option<String> {
    let lines: usize = sources.iter().map(|(_, text)| text.lines().count()).sum();
    (lines > budget).then(|| format!(
        "the generated code would have {lines} lines, more than the budget of {budget} (docs/language.md, Limits): split the model or reduce its size"
    ))
}

/// A refusal as the user's diagnostic, at the plant.
fn refused(plant: &crate::ir::Plant, why: String) -> GenError {
    GenError::Model(
        Diagnostic::error(
            plant.span,
            format!("no crate can be generated for plant `{}`", plant.name),
            "this plant",
        )
        .with_note(why),
    )
}

/// The plant a model's crate is generated for: the one the first controller controls, or the
/// first plant.
pub fn main_plant(model: &Model) -> Option<crate::ir::PlantId> {
    model
        .controllers
        .first()
        .map(|c| c.plant)
        .or(model.plant_ids().next())
}

/// How a crate is generated beyond the model: where its runtime comes from and what it exposes.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Options {
    /// `None`: `ic-runtime` by version requirement only (a workspace or the user's project
    /// supplies it, e.g. by `[patch.crates-io]`); `Some(dir)`: also a path dependency, written
    /// exactly as given (`--runtime-path`: absolute stays absolute, relative is relative to the
    /// crate).
    pub runtime_path: Option<String>,
    /// Adds the C ABI (`--c-abi`): `src/c_abi.rs`, `include/<crate>.h`, a `staticlib`.
    pub c_abi: bool,
    /// The scalar (`--scalar`); `None`: what the model's controllers state ([`Model::scalar`]).
    ///
    /// [`Model::scalar`]: crate::ir::Model::scalar
    pub scalar: Option<crate::ir::Scalar>,
    /// The package name, instead of `icc-gen-<plant>` (the simulation's f64 copy of an f32
    /// crate's plant, which links beside it).
    pub package: Option<String>,
    /// Everything in `src/model.rs`, the modules inline, rather than a file per module
    /// ([`layout`]): for [`crate::Builder`], whose one file a build script `include!`s.
    pub single_file: bool,
}

/// The version requirement a generated crate puts on `ic-runtime`: the runtime's own
/// major.minor (`0.1` for 0.1.x), so any compatible runtime release satisfies it.
pub fn runtime_requirement() -> String {
    let mut parts = ic_runtime::VERSION.split('.');
    match (parts.next(), parts.next()) {
        (Some(major), Some(minor)) => format!("{major}.{minor}"),
        _ => ic_runtime::VERSION.to_string(),
    }
}

/// The `ic-runtime` line of a generated `Cargo.toml`.
fn runtime_dependency(options: &Options) -> String {
    let version = runtime_requirement();
    match &options.runtime_path {
        Some(path) => format!(
            "ic-runtime = {{ version = \"{version}\", path = {} }}",
            toml_string(path)
        ),
        None => format!("ic-runtime = \"{version}\""),
    }
}

/// `text` as a TOML basic string: quotes, backslashes (a Windows path's) and control
/// characters escaped, so any path the user gives stays one value.
fn toml_string(text: &str) -> String {
    let mut out = String::from("\"");
    for c in text.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if c.is_control() => out.push_str(&format!("\\u{:04X}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// A file name as the generated files' comments carry it: control characters (a newline would
/// end a `#`, `//` or `<!--` comment and start a line of TOML or Rust) as `\u{…}` escapes,
/// and `*/` (which ends the C header's comment) broken.
fn printable(name: &str) -> String {
    let mut out = String::new();
    for c in name.chars() {
        if c.is_control() {
            out.push_str(&format!("\\u{{{:04X}}}", c as u32));
        } else {
            out.push(c);
        }
    }
    out.replace("*/", "* /").replace("-->", "- ->")
}

/// Integer literals as a person writes them, `x[2]` rather than quote's `x[2usize]`: an index's
/// or a length's type comes from where it stands (a literal whose type nothing fixes would not
/// compile, which the builds of the checked-in crates would show).
pub(crate) fn unsuffixed(tokens: TokenStream) -> TokenStream {
    tokens
        .into_iter()
        .map(|t| match t {
            proc_macro2::TokenTree::Group(g) => {
                let mut out = proc_macro2::Group::new(g.delimiter(), unsuffixed(g.stream()));
                out.set_span(g.span());
                proc_macro2::TokenTree::Group(out)
            }
            proc_macro2::TokenTree::Literal(l) => {
                let text = l.to_string();
                match text.strip_suffix("usize").map(str::parse::<usize>) {
                    Some(Ok(v)) => proc_macro2::TokenTree::Literal(Literal::usize_unsuffixed(v)),
                    _ => proc_macro2::TokenTree::Literal(l),
                }
            }
            other => other,
        })
        .collect()
}

/// The crate's Rust sources from the emitted file: `src/model.rs` and its modules' files
/// ([`layout`]), or `src/model.rs` alone with the modules inline (`single_file`).
fn rust_sources(file: syn::File, single_file: bool, source_name: &str) -> Vec<(PathBuf, String)> {
    let (root, modules) = if single_file {
        (file, Vec::new())
    } else {
        layout::split(file, crate::names::INDEX_MODULES)
    };
    let banner = format!("// {}\n", banner(source_name));
    std::iter::once((PathBuf::from("src/model.rs"), root))
        .chain(modules)
        .map(|(path, file)| (path, banner.clone() + &prettyplease::unparse(&file)))
        .collect()
}

/// The generated crate's `Cargo.toml`.
fn cargo_toml(
    plant: &crate::ir::Plant,
    package: &str,
    source_name: &str,
    options: &Options,
) -> String {
    format!(
        "# {}\n[package]\nname = \"{package}\"\nversion = \"0.1.0\"\nedition = \"2021\"\npublish = false\ndescription = \"Controller for plant `{}` generated by icc\"\n\n[dependencies]\n{runtime}\nnalgebra = {{ version = \"0.33\", default-features = false, features = [\"libm\"] }}\n",
        banner(source_name),
        plant.name,
        runtime = runtime_dependency(options),
    )
}

/// The generated crate's README: what it is and the one line a user adds.
fn crate_readme(plant: &crate::ir::Plant, package: &str, source: &str) -> String {
    format!(
        "<!-- {} -->\n# {package}\n\nThe controllers of plant `{}`, generated by icc from `{source}`: `#![no_std]`, no heap.\n\nTo use it, add `{package} = {{ path = \"…\" }}` to your dependencies and, unless it was\ngenerated with `--runtime-path`, this to your workspace's `Cargo.toml`:\n\n```toml\n[patch.crates-io]\nic-runtime = {{ path = \"/path/to/icc/runtime\" }}\n```\n\nEach controller module (`cargo doc --open`) documents its law, estimator, signals and units,\nwith an example; icc's `docs/generated-api.md` describes the life cycle and the C ABI.\n",
        banner(source),
        plant.name
    )
}

/// The first line of every generated file, inside the file's own comment syntax.
fn banner(source_names: &str) -> String {
    format!(
        "GENERATED by icc {} from {source_names} — DO NOT EDIT.",
        env!("CARGO_PKG_VERSION")
    )
}

/// A model file as the generated files name it: its file name, printable in a comment.
fn source_name(source: &Path) -> String {
    printable(
        &source
            .file_name()
            .map_or("model.icm".into(), |s| s.to_string_lossy()),
    )
}

/// Generates the crate for `model`, read from `source` (named in the header only by file name).
pub fn generate(model: &Designed, source: &Path, options: &Options) -> Result<Generated, GenError> {
    let plant_idx = main_plant(model).ok_or(GenError::NoPlant)?;
    let plant = &model.plants[plant_idx];
    let source_name = source_name(source);
    let scalar = options.scalar.unwrap_or_else(|| model.scalar());
    if let Some(d) = crate::check::scalar_refusal(model, scalar) {
        return Err(GenError::Model(d));
    }
    if options.c_abi && scalar == crate::ir::Scalar::F32 {
        return Err(f64_only(plant));
    }
    // An f32 crate is its own package, so that one workspace or firmware can hold both.
    let package = options.package.clone().unwrap_or_else(|| match scalar {
        crate::ir::Scalar::F64 => items::package_name(plant),
        crate::ir::Scalar::F32 => format!("{}-f32", items::package_name(plant)),
    });
    // The doc-tested examples `use` the crate by its own name.
    let (header, tokens) = items::crate_tokens(
        model,
        plant_idx,
        &source_name,
        &package.replace('-', "_"),
        scalar::Spelling(scalar),
    )
    .map_err(GenError::Bug)?;
    let tokens = unsuffixed(tokens);
    let header = match scalar {
        crate::ir::Scalar::F64 => header,
        crate::ir::Scalar::F32 => format!(
            "{header}\n\nComputes in **f32** (`--scalar f32`): every function, constant and controller is\nsingle precision, on `ic_runtime::f32`. The design constants were computed in f64 and\nrounded once."
        ),
    };
    let file: syn::File = syn::parse2(tokens)
        .map_err(|e| GenError::Bug(format!("generated code does not parse: {e}")))?;
    if let Some(why) = numbers::refusal(&file, scalar) {
        return Err(refused(plant, why));
    }
    let sources = rust_sources(file, options.single_file, &source_name);
    if let Some(why) = over_budget(&sources, MAX_EMITTED_LINES) {
        return Err(refused(plant, why));
    }
    let doc: String = header.lines().map(|l| format!("//!{l}\n")).collect();
    // The equations live in `model.rs`, formatted by prettyplease and left alone by rustfmt; this
    // file is written in rustfmt's own style so that `cargo fmt --check` passes on the workspace.
    let lib = format!(
        "{doc}#![no_std]\n#![warn(missing_docs)]\n\n#[rustfmt::skip]\n#[allow(clippy::all, clippy::pedantic, non_snake_case)]\nmod model;\n\npub use model::*;\n\n/// The runtime this crate was generated against (its nalgebra is `ic_runtime::nalgebra`).\npub use ic_runtime;\n"
    );
    let mut files = vec![
        (
            PathBuf::from("Cargo.toml"),
            cargo_toml(plant, &package, &source_name, options),
        ),
        (PathBuf::from("src/lib.rs"), lib),
    ];
    files.extend(sources);
    files.push((
        PathBuf::from("README.md"),
        crate_readme(plant, &package, &source_name),
    ));
    if options.c_abi {
        let banner = banner(&source_name);
        files.extend(c_abi::files(model, plant_idx, &package, &banner).map_err(GenError::Bug)?);
    }
    Ok(Generated {
        package,
        dir: plant.name.clone(),
        files,
    })
}

/// The refusal of a C ABI in f32.
fn f64_only(plant: &crate::ir::Plant) -> GenError {
    refused(
        plant,
        "the C ABI is f64 (`double`) only; build it without `--scalar f32`, or use the Rust crate"
            .into(),
    )
}

/// One C library for several models (`icc build --c-abi A.icm B.icm -o DIR`): each model's
/// crate in `<plant>/`, one static library `capi/` (package `icc-capi`, `libicc_capi.a`)
/// exporting every model's controllers, with `core` and the panic handler once, and
/// `include/<crate>.h` per model. A relative `runtime_path` is relative to `DIR`. A model that
/// cannot be generated, or whose C symbols an earlier model defines, is an error of that model:
/// its index in `models`.
pub fn generate_library(
    models: &[(&Designed, &Path)],
    options: &Options,
) -> Result<Generated, (usize, GenError)> {
    let per_model = Options {
        c_abi: false,
        runtime_path: options.runtime_path.as_ref().map(|p| {
            if Path::new(p).is_absolute() {
                p.clone()
            } else {
                format!("../{p}")
            }
        }),
        ..options.clone()
    };
    let mut files = Vec::new();
    let mut crates = Vec::new();
    let mut defined: std::collections::BTreeMap<String, usize> = Default::default();
    for (i, (model, source)) in models.iter().enumerate() {
        let plant_idx = main_plant(model).ok_or((i, GenError::NoPlant))?;
        let plant = &model.plants[plant_idx];
        if options.scalar.unwrap_or_else(|| model.scalar()) == crate::ir::Scalar::F32 {
            return Err((i, f64_only(plant)));
        }
        if let Some(why) = collision(models, i, plant_idx, &mut defined) {
            return Err((i, refused(plant, why)));
        }
        let generated = generate(model, source, &per_model).map_err(|e| (i, e))?;
        let dir = generated.dir.clone();
        files.extend(
            generated
                .files
                .into_iter()
                .map(|(rel, text)| (Path::new(&dir).join(rel), text)),
        );
        crates.push((plant_idx, generated.package, format!("../{dir}")));
    }
    let sources: Vec<String> = models.iter().map(|(_, s)| source_name(s)).collect();
    let banner = banner(&sources.join(", "));
    let parts: Vec<c_abi::Part> = models
        .iter()
        .zip(&crates)
        .map(|((model, _), (plant, package, path))| c_abi::Part {
            model,
            plant: *plant,
            package,
            path,
        })
        .collect();
    files.extend(c_abi::library(&parts, "icc-capi", &banner).map_err(|e| (0, GenError::Bug(e)))?);
    files.push((PathBuf::from("README.md"), library_readme(&parts, &banner)));
    Ok(Generated {
        package: "icc-capi".into(),
        dir: "capi".into(),
        files,
    })
}

/// Why model `i` of a C library cannot join it, if it cannot: a C symbol of its plant or its
/// controllers that an earlier model defines (`defined`: symbol → model, to which its own are
/// added).
fn collision(
    models: &[(&Designed, &Path)],
    i: usize,
    plant_idx: crate::ir::PlantId,
    defined: &mut std::collections::BTreeMap<String, usize>,
) -> Option<String> {
    let (model, _) = models[i];
    let plant = &model.plants[plant_idx];
    let symbols = c_abi::plant_symbols(plant).into_iter().chain(
        model
            .controllers
            .iter()
            .filter(|c| c.plant == plant_idx)
            .flat_map(|c| crate::names::c_symbols(&plant.name, &c.name))
            // A controller's static instance is private to its plant's module.
            .filter(|s| !s.starts_with("SLOT_")),
    );
    for symbol in symbols {
        match defined.insert(symbol.clone(), i) {
            Some(j) if j != i => {
                return Some(format!(
                    "the C symbol `{symbol}` is defined by {} already (model {} of the library): rename this plant or the controller",
                    printable(&models[j].1.display().to_string()),
                    j + 1
                ))
            }
            _ => {}
        }
    }
    None
}

/// The README of a C library of several models: what is where and how to build and link it.
fn library_readme(parts: &[c_abi::Part], banner: &str) -> String {
    let mut text = format!(
        "<!-- {banner} -->\n# One C library for {} models\n\nBuild `libicc_capi.a` once and link it (and `-lm`) into one program or firmware image; it\ncarries Rust's `core` and the panic handler once. Include a header per model:\n\n",
        parts.len()
    );
    for part in parts {
        let plant = &part.model.plants[part.plant];
        text.push_str(&format!(
            "- `include/{}.h`: the controllers of plant `{}` (crate `{}/`), functions `icc_{}_<controller>_*`\n",
            items::crate_name(plant),
            plant.name,
            plant.name,
            plant.name
        ));
    }
    text.push_str("\n```sh\ncargo build --release --manifest-path capi/Cargo.toml   # target/release/libicc_capi.a\n```\n\nFor a Cortex-M, add `--target thumbv7em-none-eabihf`. icc's `docs/generated-api.md` describes\nthe C API.\n");
    text
}

/// Writes a generated crate under `dir` (the only place besides the CLI that writes files).
pub fn write(generated: &Generated, dir: &Path) -> std::io::Result<()> {
    for (rel, text) in &generated.files {
        let path = dir.join(rel);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)?;
        }
        if std::fs::read_to_string(&path).ok().as_deref() != Some(text.as_str()) {
            // Whole or not at all: a reader (cargo, a concurrent icc) never sees half a file.
            // The temporary name is unique per write, as two threads of one process may write
            // the same runner at once.
            let tmp = crate::output::sibling(&path, "tmp");
            std::fs::write(&tmp, text)?;
            std::fs::rename(&tmp, &path)?;
        }
    }
    Ok(())
}

/// Writes a crate to `dir` all at once (see [`crate::output`]): nothing happens if every file
/// is already as generated (so cargo sees no change), a directory icc did not write is refused
/// unless `force`, and files the crate does not generate (`target/`, `Cargo.lock`) are kept.
/// The model's own files (`inputs`) are never replaced or removed.
pub fn write_crate(
    generated: &Generated,
    dir: &Path,
    force: bool,
    inputs: &[PathBuf],
) -> Result<(), String> {
    let current = generated.files.iter().all(|(rel, text)| {
        std::fs::read_to_string(dir.join(rel)).ok().as_deref() == Some(text.as_str())
    });
    let files: Vec<&Path> = generated
        .files
        .iter()
        .map(|(rel, _)| rel.as_path())
        .collect();
    if current && crate::output::lists_exactly(dir, &files) {
        return Ok(());
    }
    let mut staging = crate::output::Staging::new(dir, force, crate::output::Extra::Keep)?;
    for input in inputs {
        staging.protect(input);
    }
    write(generated, staging.dir())
        .map_err(|e| format!("cannot write {}: {e}", staging.dir().display()))?;
    staging.commit()
}

/// The relative path from `from` (a directory) to `to`, both made absolute first.
pub fn relative_path(from: &Path, to: &Path) -> String {
    // The canonical form of the longest existing ancestor, then the rest as written: the
    // output directory need not exist yet (it is staged and renamed into place).
    let abs = |p: &Path| {
        let p = if p.is_absolute() {
            p.to_path_buf()
        } else {
            std::env::current_dir().map_or_else(|_| p.to_path_buf(), |c| c.join(p))
        };
        let mut rest = Vec::new();
        let mut base = p.as_path();
        loop {
            if let Ok(c) = std::fs::canonicalize(base) {
                return rest
                    .iter()
                    .rev()
                    .fold(c, |acc: PathBuf, part| acc.join(part));
            }
            match (base.parent(), base.file_name()) {
                (Some(parent), Some(name)) => {
                    rest.push(name.to_os_string());
                    base = parent;
                }
                _ => return p.clone(),
            }
        }
    };
    let (from, to) = (abs(from), abs(to));
    let (fc, tc): (Vec<_>, Vec<_>) = (from.components().collect(), to.components().collect());
    let common = fc.iter().zip(&tc).take_while(|(a, b)| a == b).count();
    let mut parts: Vec<String> = vec!["..".to_string(); fc.len() - common];
    parts.extend(
        tc[common..]
            .iter()
            .map(|c| c.as_os_str().to_string_lossy().into_owned()),
    );
    if parts.is_empty() {
        ".".into()
    } else {
        parts.join("/")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Threads writing the same files at once each succeed (the temporary name once was the
    /// process id alone, and a thread's rename then found its file taken by another's).
    #[test]
    fn concurrent_writes_of_one_crate_all_succeed() {
        let dir = std::env::temp_dir().join(format!("icc-write-{}", std::process::id()));
        let barrier = std::sync::Barrier::new(16);
        let failures: usize = std::thread::scope(|s| {
            let handles: Vec<_> = (0..16)
                .map(|t| {
                    let (dir, barrier) = (&dir, &barrier);
                    s.spawn(move || {
                        barrier.wait();
                        (0..50)
                            .filter(|k| {
                                // A different text each time, so that no write is skipped.
                                let g = Generated {
                                    package: "p".into(),
                                    dir: "p".into(),
                                    files: vec![(PathBuf::from("src/x.rs"), format!("{t} {k}"))],
                                };
                                write(&g, dir).is_err()
                            })
                            .count()
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).sum()
        });
        assert_eq!(failures, 0);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A crate over the line budget or with a non-finite constant is refused with a diagnostic
    /// at the plant (exit 1, the user's input), naming the budget or the item; a clean body is
    /// not.
    #[test]
    fn refusals_name_the_budget_or_the_item_at_the_plant() {
        let body = "/// Doc with f64::NAN in a comment.\npub const X_EQ: [f64; 1] = [0.0];\npub fn f(x: f64) -> f64 {\n    x\n}\n";
        let file = |text: &str| (PathBuf::from("src/model/c.rs"), text.to_string());
        assert_eq!(over_budget(&[file(body)], 100), None);
        // The budget counts every file of the crate.
        let why = over_budget(&[file(body), file(body)], 9).expect("over budget");
        assert!(
            why.contains("10 lines") && why.contains("budget of 9"),
            "{why}"
        );
        let bad = format!("{body}pub const GAIN: [f64; 2] = [1.0, f64::INFINITY];\n");
        let bad = syn::parse_file(&bad).unwrap();
        let why = numbers::refusal(&bad, crate::ir::Scalar::F64).expect("non-finite");
        assert!(why.contains("`GAIN`"), "{why}");
        let (_, designed) = crate::load_str(
            Path::new("p.icm"),
            "plant p { param m = 1; param k = 1; coord q; input u; kinetic = 1/2*m*q'^2; potential = 1/2*k*q^2; force q = u; output q }",
        );
        let designed = designed.expect("a plant checks");
        let plant = &designed.plants[0];
        match refused(plant, why) {
            GenError::Model(d) => {
                assert_eq!(d.span(), plant.span);
                assert!(d.message.contains("plant `p`"), "{}", d.message);
                assert!(d.notes.iter().any(|n| n.contains("`GAIN`")));
            }
            other => panic!("not the user's diagnostic: {other}"),
        }
    }

    /// The path from a directory that does not exist yet (an output about to be staged) is
    /// computed from its existing ancestor, `..` included, and leads to the target.
    #[test]
    fn relative_paths_from_directories_not_yet_written() {
        let root = std::env::temp_dir().join(format!("icc-rel-{}", std::process::id()));
        let target = root.join("runtime");
        std::fs::create_dir_all(&target).unwrap();
        std::fs::create_dir_all(root.join("here")).unwrap();
        let from = root.join("here/../out/deep/crate");
        let rel = relative_path(&from, &target);
        assert_eq!(rel, "../../../runtime");
        std::fs::create_dir_all(root.join("out/deep/crate")).unwrap();
        assert!(
            root.join("out/deep/crate")
                .join(&rel)
                .canonicalize()
                .unwrap()
                == target.canonicalize().unwrap()
        );
    }
}
