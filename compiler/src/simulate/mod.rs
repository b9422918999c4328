//! `icc sim`: a scenario runs as a small generated host program that links the model's
//! generated crate and the runtime's simulated rig, so what is simulated is exactly the code that
//! would run on the target. The program writes the traces; this module then computes the summary
//! metrics and draws the plots.

mod plot;
mod runner;
mod summary;
mod trace;

use std::path::{Path, PathBuf};

use crate::codegen::relative_path;
use crate::derive::Derived;
use crate::design::Designed;
use crate::ir::{Model, Scenario};
use crate::Failure;

pub use plot::plot;
pub use runner::runner_source;
pub use summary::{summarize, Metric, Metrics, Summary};
pub use trace::{read_trace, Column, Schema, Trace};

/// What a run produced.
#[derive(Debug)]
pub struct Outcome {
    /// Trace files written, one per controller.
    pub traces: Vec<PathBuf>,
    /// Scenario features that were declared but are not simulated yet.
    pub ignored: Vec<String>,
    /// Per controller (in the scenario's order), how long its simulation took, as the runner
    /// measured it; `None` if it did not say.
    pub timing: Vec<Option<ic_host::Simulated>>,
}

fn unmodelled(model: &Derived, scenario: &Scenario) -> Vec<String> {
    let plant = model.controllers[scenario.controllers[0]].plant;
    let mut ignored = Vec::new();
    let mechanical = model.dynamics(plant).mechanical.is_some();
    if !mechanical && (!scenario.friction.is_empty() || !scenario.backlash.is_empty()) {
        ignored.push("friction/backlash (the plant has no joints)".to_string());
    }
    ignored
}

/// Most RK4 sub-steps per sample the simulated plant takes (stiffer plants are refused at run
/// time when they diverge, with this number in the message).
pub const MAX_SUBSTEPS: usize = 100_000;

/// FNV-1a over the texts (stable across runs and machines, unlike `std`'s hasher).
pub(crate) fn content_hash<'a>(texts: impl Iterator<Item = &'a str>) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for t in texts {
        for b in t.bytes().chain([0xff]) {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

/// The source tree icc was built from (its runtime is compiled into every runner).
pub(crate) fn icc_root() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    std::fs::canonicalize(&root).unwrap_or(root)
}

/// A scratch directory chosen on the command line (`--target-dir`), before any simulation.
static SCRATCH: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();

/// Sets where runners are built (`icc --target-dir DIR`): `DIR/icc-sim`. Only the first call
/// counts.
pub fn set_target_dir(dir: &Path) {
    let _ = SCRATCH.set(dir.join("icc-sim"));
}

/// Where `icc sim`, `sweep`, `run` and `serve-plant` build their runners, never a `target/` of
/// whatever directory icc runs in: `--target-dir DIR` → `DIR/icc-sim`; else `$CARGO_TARGET_DIR/
/// icc-sim`; else the `target/icc-sim` of icc's own source tree when it can be written; else
/// `$XDG_CACHE_HOME/icc/sim` (default `~/.cache/icc/sim`).
pub fn scratch_dir() -> PathBuf {
    if let Some(dir) = SCRATCH.get() {
        return dir.clone();
    }
    if let Some(dir) = std::env::var_os("CARGO_TARGET_DIR").filter(|d| !d.is_empty()) {
        return PathBuf::from(dir).join("icc-sim");
    }
    let own = icc_root().join("target").join("icc-sim");
    if std::fs::create_dir_all(&own).is_ok() {
        return own;
    }
    let cache = std::env::var_os("XDG_CACHE_HOME")
        .filter(|d| !d.is_empty())
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
        .unwrap_or_else(std::env::temp_dir);
    cache.join("icc").join("sim")
}

/// Generates the crate and the runner for `scenario` and builds it with cargo (release); returns
/// the runner's binary, copied beside its sources so that several runs can use it at once.
pub fn build_runner(
    model: &Designed,
    scenario: &Scenario,
    source: &Path,
    quiet: bool,
) -> Result<PathBuf, Failure> {
    let plant = model.scenario_plant(scenario);
    // The runner links its own copy of the generated crate, so a simulation never rewrites the
    // checked-in `generated/` tree. Its directory and package are named by the hash of what is
    // generated, so runs of different models that share plant and scenario names never build
    // or run each other's runner; runs of the same model share one.
    let runtime = icc_root().join("runtime");
    let scratch = scratch_dir();
    // Scratch crates are never moved: the runtime is named by its absolute path.
    let options = crate::codegen::Options {
        runtime_path: Some(runtime.to_string_lossy().into_owned()),
        ..Default::default()
    };
    let generated = crate::codegen::generate(model, source, &options)?;
    // An f32 model's plant is simulated by its f64 copy (the world is not single precision).
    let world = match model.scalar() {
        crate::ir::Scalar::F64 => None,
        crate::ir::Scalar::F32 => Some(crate::codegen::generate(
            model,
            source,
            &crate::codegen::Options {
                scalar: Some(crate::ir::Scalar::F64),
                package: Some(format!("icc-world-{}", plant.name.replace('_', "-"))),
                ..options.clone()
            },
        )?),
    };
    let world_package = world.as_ref().unwrap_or(&generated).package.clone();
    let main_rs = runner_source(model, scenario, &generated.package, &world_package)?;
    let libraries = library_sources();
    let key = content_hash(
        generated
            .files
            .iter()
            .chain(world.iter().flat_map(|w| &w.files))
            .map(|(_, t)| t.as_str())
            .chain([main_rs.as_str()])
            .chain(libraries.iter().map(String::as_str)),
    );
    let runner = scratch.join(format!("{}-{}-{key:016x}", plant.name, scenario.name));
    let gen_dir = runner.join("model");
    std::fs::create_dir_all(runner.join("src"))
        .map_err(|e| format!("cannot create {}: {e}", runner.display()))?;
    std::fs::create_dir_all(&gen_dir)
        .map_err(|e| format!("cannot create {}: {e}", gen_dir.display()))?;
    crate::codegen::write(&generated, &gen_dir)
        .map_err(|e| format!("cannot write {}: {e}", gen_dir.display()))?;
    let mut crates = vec![(generated.package.clone(), gen_dir)];
    if let Some(world) = &world {
        let dir = runner.join("world");
        crate::codegen::write(world, &dir)
            .map_err(|e| format!("cannot write {}: {e}", dir.display()))?;
        crates.push((world.package.clone(), dir));
    }
    let package = write_runner_crate(&runner, &crates, plant, scenario, key, main_rs)?;
    // The key covers everything the runner is built from, so a runner installed under it is
    // current: it is run without asking cargo (which costs a few hundred ms even when fresh).
    let installed = runner.join(format!("{package}{}", std::env::consts::EXE_SUFFIX));
    if installed.is_file() {
        return Ok(installed);
    }
    if !quiet {
        eprintln!(
            "building the runner of scenario `{}` ({} controller(s))…",
            scenario.name,
            scenario.controllers.len()
        );
    }
    cargo_build(&runner, &scratch.join("target"), &package)
}

/// The sources of the libraries every runner links by path (the runtime and ic-host): their
/// manifests and `.rs` files, in a fixed order, each preceded by its path.
fn library_sources() -> Vec<String> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            if path.is_dir() {
                walk(&path, out);
            } else if path.extension().is_some_and(|e| e == "rs") || path.ends_with("Cargo.toml") {
                out.push(path);
            }
        }
    }
    let root = icc_root();
    let mut files = Vec::new();
    for lib in ["runtime", "host"] {
        walk(&root.join(lib), &mut files);
    }
    files.push(root.join("Cargo.toml"));
    files.sort();
    files
        .iter()
        .flat_map(|f| {
            [
                f.to_string_lossy().into_owned(),
                std::fs::read_to_string(f).unwrap_or_default(),
            ]
        })
        .collect()
}

/// Writes the runner's own crate (its manifest, with the dependencies by path, and `main.rs`)
/// into `runner`; returns its package name.
fn write_runner_crate(
    runner: &Path,
    crates: &[(String, PathBuf)],
    plant: &crate::ir::Plant,
    scenario: &Scenario,
    key: u64,
    main_rs: String,
) -> Result<String, String> {
    // Each runner has its own package (and so binary) name: runners share one target directory
    // (their dependencies build once) and may build concurrently.
    let package = format!(
        "icc-sim-{}-{}-{:08x}",
        plant.name,
        scenario.name,
        key & 0xffff_ffff
    )
    .replace('_', "-");
    let models: String = crates
        .iter()
        .map(|(name, dir)| format!("{name} = {{ path = \"{}\" }}\n", relative_path(runner, dir)))
        .collect();
    let cargo = format!(
        "[package]\nname = \"{package}\"\nversion = \"0.0.0\"\nedition = \"2021\"\npublish = false\n\n[dependencies]\nic-runtime = {{ path = \"{}\" }}\nic-host = {{ path = \"{}\" }}\n{models}nalgebra = {{ version = \"0.33\", default-features = false, features = [\"libm\"] }}\n\n[profile.release]\nopt-level = 3\n\n[workspace]\n",
        relative_path(runner, &icc_root().join("runtime")),
        relative_path(runner, &icc_root().join("host")),
    );
    crate::codegen::write(
        &crate::codegen::Generated {
            package: package.clone(),
            dir: String::new(),
            files: vec![
                (PathBuf::from("Cargo.toml"), cargo),
                (PathBuf::from("src/main.rs"), main_rs),
            ],
        },
        runner,
    )
    .map_err(|e| format!("cannot write the runner: {e}"))?;
    // Pin the runner's dependencies to the versions icc itself was built and tested with.
    if let Ok(lock) = std::fs::read_to_string(icc_root().join("Cargo.lock")) {
        if std::fs::read_to_string(runner.join("Cargo.lock")).is_err() {
            let _ = std::fs::write(runner.join("Cargo.lock"), lock);
        }
    }
    Ok(package)
}

/// Builds the runner crate with cargo (release, into the shared `target`) and installs its
/// binary beside its sources.
fn cargo_build(runner: &Path, target: &Path, package: &str) -> Result<PathBuf, Failure> {
    let mut cmd =
        std::process::Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    cmd.args(["build", "-q", "--release", "--manifest-path"])
        .arg(runner.join("Cargo.toml"))
        .env("CARGO_TARGET_DIR", target);
    // A registered child: interrupting icc stops the build too.
    let result =
        crate::output::run_child(&mut cmd, true).map_err(|e| format!("cannot run cargo: {e}"))?;
    if !result.status.success() {
        return Err(format!(
            "building the simulation failed:\n{}",
            String::from_utf8_lossy(&result.stderr)
        )
        .into());
    }
    let exe = format!("{package}{}", std::env::consts::EXE_SUFFIX);
    let binary = runner.join(&exe);
    install(&target.join("release").join(&exe), &binary)
        .map_err(|e| format!("cannot copy the runner: {e}"))?;
    Ok(binary)
}

/// Copies `built` to `binary`, then renames it into place: another icc may be running the
/// previous copy (overwriting a running executable fails with "text file busy"; replacing its
/// directory entry does not). The staging name is unique per call, as two threads of one
/// process (two tests, a library user's parallel runs) may install the same runner at once.
fn install(built: &Path, binary: &Path) -> std::io::Result<()> {
    // The copies an interrupted icc left (a runner's size each) go first.
    if let Some(dir) = binary.parent() {
        crate::output::remove_stale(dir);
    }
    let staging = crate::output::sibling(binary, "copy");
    std::fs::copy(built, &staging)?;
    std::fs::rename(&staging, binary)
}

/// Runs a built runner into `out` with sweep `settings`.
pub fn execute(
    binary: &Path,
    out: &Path,
    settings: &ic_host::settings::Values,
    progress: bool,
) -> Result<(), String> {
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let mut cmd = std::process::Command::new(binary);
    cmd.arg(out)
        .env(ic_host::settings::ENV, settings.to_string());
    if progress {
        // Progress bars go straight to the terminal.
        let status = crate::output::run_child(cmd.env("ICC_SIM_PROGRESS", "1"), false)
            .map_err(|e| format!("cannot run {}: {e}", binary.display()))?
            .status;
        if !status.success() {
            return Err("the simulation failed (see the messages above)".into());
        }
    } else {
        let result = crate::output::run_child(&mut cmd, true)
            .map_err(|e| format!("cannot run {}: {e}", binary.display()))?;
        if !result.status.success() {
            return Err(format!(
                "the simulation failed:\n{}",
                String::from_utf8_lossy(&result.stderr)
            ));
        }
    }
    Ok(())
}

/// The trace files a run of `scenario` writes into `out`.
pub fn trace_paths(model: &Model, scenario: &Scenario, out: &Path) -> Vec<PathBuf> {
    let several = scenario.controllers.len() > 1;
    scenario
        .controllers
        .iter()
        .map(|&ci| {
            out.join(if several {
                format!("trace.{}.csv", model.controllers[ci].name)
            } else {
                "trace.csv".into()
            })
        })
        .collect()
}

/// Generates the crate and the runner, builds and runs it with cargo, and returns the traces.
pub fn run(
    model: &Designed,
    scenario: &Scenario,
    source: &Path,
    out: &Path,
    quiet: bool,
) -> Result<Outcome, Failure> {
    let binary = build_runner(model, scenario, source, quiet)?;
    execute(&binary, out, &Default::default(), !quiet)?;
    Ok(Outcome {
        traces: trace_paths(model, scenario, out),
        ignored: unmodelled(model, scenario),
        timing: take_timing(model, scenario, out),
    })
}

/// The first controller of a finished run in `out` whose simulation ended early, and why
/// (`icc sweep` fails the point, as the run would have been cut short).
pub fn ended_early(model: &Derived, scenario: &Scenario, out: &Path) -> Option<String> {
    scenario
        .controllers
        .iter()
        .zip(take_timing(model, scenario, out))
        .find_map(|(&ci, t)| {
            let ended = t?.ended?;
            Some(format!(
                "controller `{}`: {}",
                model.controllers[ci].name,
                ended.message()
            ))
        })
}

/// Reads (and removes) the runner's [`ic_host::TIMING_FILE`] in `out`.
fn take_timing(
    model: &Derived,
    scenario: &Scenario,
    out: &Path,
) -> Vec<Option<ic_host::Simulated>> {
    let path = out.join(ic_host::TIMING_FILE);
    let read: serde_json::Value = std::fs::read_to_string(&path)
        .ok()
        .and_then(|text| serde_json::from_str(&text).ok())
        .unwrap_or_default();
    let _ = std::fs::remove_file(&path);
    scenario
        .controllers
        .iter()
        .map(|&ci| {
            let entry = &read[model.controllers[ci].name.as_str()];
            let text = |key: &str| entry[key].as_str().map(String::from);
            Some(ic_host::Simulated {
                seconds: entry["seconds"].as_f64()?,
                wall_seconds: entry["wall_seconds"].as_f64()?,
                ended: text("failed")
                    .map(ic_host::Ended::Failed)
                    .or_else(|| text("stopped").map(ic_host::Ended::Stopped)),
            })
        })
        .collect()
}

/// Simulated seconds per wall-clock second, or `None` when the run was too short to time.
pub fn realtime_factor(s: &ic_host::Simulated) -> Option<f64> {
    (s.wall_seconds > 0.0 && s.seconds.is_finite()).then(|| s.seconds / s.wall_seconds)
}

#[cfg(test)]
mod tests {
    /// Threads installing the same runner at once each succeed (the staging name once was the
    /// process id alone, and a thread's rename then found its file taken by another's).
    #[test]
    fn concurrent_installs_of_one_runner_all_succeed() {
        let dir = std::env::temp_dir().join(format!("icc-install-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let built = dir.join("built");
        std::fs::write(&built, vec![7u8; 1 << 16]).unwrap();
        let binary = dir.join("runner");
        let barrier = std::sync::Barrier::new(16);
        let failures: usize = std::thread::scope(|s| {
            let handles: Vec<_> = (0..16)
                .map(|_| {
                    s.spawn(|| {
                        barrier.wait();
                        (0..50)
                            .filter(|_| super::install(&built, &binary).is_err())
                            .count()
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).sum()
        });
        assert_eq!(failures, 0);
        assert_eq!(std::fs::read(&binary).unwrap().len(), 1 << 16);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
