//! The `icc` command line.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// `println!` that ends quietly on a closed pipe (`icc linearize … | head -1`) instead of
/// panicking; any other write error is ignored too, as stdout is icc's report, not its output.
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

/// `print!` with the same rule as [`say!`].
macro_rules! say_raw {
    ($($t:tt)*) => {{
        use std::io::Write;
        let _ = write!(std::io::stdout(), $($t)*);
    }};
}

/// icc — a compiler for (adaptive) intermittent controllers.
///
/// A `.icm` file describes a plant (Lagrangian, state-space or kinematic chain), controllers on it
/// and scenarios that exercise them. icc derives the mathematics and emits a no_std Rust crate.
#[derive(Parser)]
#[command(
    name = "icc",
    version,
    after_help = "Exit codes: 0 success, 1 the model, the arguments or the environment (diagnostics say which), 2 a bug in icc.\nThe full contract: docs/cli.md.\n\nExample:\n  icc check models/rotpen.icm\n  icc check models/rotpen.icm --json"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Treat warnings (accepted but probably unintended models) as errors.
    #[arg(long, global = true)]
    deny_warnings: bool,
    /// Where simulation runners are built (`DIR/icc-sim`; default: $CARGO_TARGET_DIR, else icc's
    /// own target directory, else ~/.cache/icc/sim).
    #[arg(long, global = true, value_name = "DIR")]
    target_dir: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Command {
    /// Parse and check a model; exit 0 if it is valid, 1 with diagnostics if not.
    #[command(
        after_help = "Example:\n  icc check models/rotpen.icm\n  icc check models/standing.icm --json | jq '.controllers[].name'"
    )]
    Check {
        /// The .icm file.
        file: PathBuf,
        /// Print the plants, controllers and scenarios as one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Linearise a plant about its equilibrium at the nominal parameters: A, B, C, D, the
    /// symbolic A(φ), B(φ), eigenvalues, controllability and observability.
    #[command(
        after_help = "Example:\n  icc linearize models/rotpen.icm\n  icc linearize models/standing.icm --plant standing --json"
    )]
    Linearize {
        /// The .icm file.
        file: PathBuf,
        /// Which plant (default: the first).
        #[arg(long)]
        plant: Option<String>,
        /// Linearise at a named parameter set of the plant (`nominal`: the nominal values).
        #[arg(long)]
        params: Option<String>,
        /// Print one JSON object: names and matrices as arrays of rows.
        #[arg(long)]
        json: bool,
    },
    /// Generate the controller crate: a no_std, allocation-free Rust crate with the model's
    /// equations, Jacobians, augmented estimation models and design constants.
    #[command(
        after_help = "Example:\n  icc build models/rotpen.icm            # writes generated/rotpen\n  icc build models/rotpen.icm -o /tmp/rotpen --runtime-path /opt/icc/runtime --c-abi"
    )]
    Build {
        /// The .icm file.
        file: PathBuf,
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
    },
    /// Run a scenario against the simulated nonlinear plant: writes trace.csv (trace.<controller>.csv
    /// when several), summary.json and SVG plots.
    #[command(
        after_help = "Example:\n  icc sim models/rotpen.icm --scenario regulation -o out/regulation"
    )]
    Sim {
        /// The .icm file.
        file: PathBuf,
        /// Which scenario.
        #[arg(long)]
        scenario: String,
        /// Output directory (default: out/<scenario>).
        #[arg(short, long)]
        out: Option<PathBuf>,
        /// Replace the output directory even if icc did not write it.
        #[arg(long)]
        force: bool,
        /// No progress messages.
        #[arg(long)]
        quiet: bool,
    },
    /// Runs a scenario over a grid of settings in parallel: a CSV of the summary metrics per
    /// point and controller, and heatmaps of the RMS tracking error.
    #[command(
        after_help = "Settings: q (trigger threshold), min_interval (Δmin), pole and horizon (tapping hold),\nseed, input_noise, actuator_noise, output_noise, process_noise_scale (a factor on the filters' Q).\n\nExamples:\n  icc sweep models/rotpen.icm --scenario fixed_model --vary q=0.1deg..2deg:10 --vary min_interval=10ms..100ms:10\n  icc sweep models/rotpen.icm --scenario tracking --vary seed=1..20:20 --shard 0/4"
    )]
    Sweep {
        /// The .icm file.
        file: PathBuf,
        /// Which scenario.
        #[arg(long)]
        scenario: String,
        /// An axis: NAME=LO..HI:COUNT (units such as deg, ms allowed) or NAME=A,B,C. Repeatable.
        #[arg(long = "vary", required = true)]
        vary: Vec<String>,
        /// Run only the points whose index is i mod N (for spreading a sweep over machines).
        #[arg(long)]
        shard: Option<String>,
        /// Parallel runs (default: one per core).
        #[arg(long)]
        jobs: Option<usize>,
        /// Output directory (default: out/<scenario>-sweep).
        #[arg(short, long)]
        out: Option<PathBuf>,
        /// Replace the output directory even if icc did not write it.
        #[arg(long)]
        force: bool,
        /// No progress messages.
        #[arg(long)]
        quiet: bool,
    },
    /// Run a controller on this host against a rig (or `icc serve-plant`) in real time, through
    /// icc's UDP protocol or a Quanser QUARC stream: writes trace.csv, summary.json (with the
    /// loop statistics under "loop"), loop.json and plots.
    #[command(
        after_help = "The controller needs an estimator (a rig sends outputs, not the state). Its command goes out\nthrough the plant's actuator map and limit (e.g. volts); the safe output is a zero physical command.\n\nQUARC channel layout: quarc://HOST:PORT?recv=N&send=M&y=IDX*SCALE+OFFSET,...&u=IDX*SCALE&order=be|le\n\nExamples:\n  icc run models/rotpen.icm --controller rt_smh_ekf --backend udp://127.0.0.1:18000 --scenario realtime_protocol --duration 20s\n  icc run models/rotpen.icm --controller rt_smh_ekf --backend 'quarc://192.168.0.10:18000?recv=2&y=0*0.0015339808,1*0.0015339808+-3.14159265'"
    )]
    Run {
        /// The .icm file.
        file: PathBuf,
        /// Which controller.
        #[arg(long)]
        controller: String,
        /// The rig: udp://HOST:PORT or quarc://HOST:PORT[?layout].
        #[arg(long)]
        backend: String,
        /// Take the references and the adaptation start from this scenario (default: zero
        /// references, adaptation from the start).
        #[arg(long)]
        scenario: Option<String>,
        /// How long to run, e.g. 20s (default: the scenario's duration, or 10 s).
        #[arg(long)]
        duration: Option<String>,
        /// Output directory (default: out/run-<controller>).
        #[arg(short, long)]
        out: Option<PathBuf>,
        /// Replace the output directory even if icc did not write it.
        #[arg(long)]
        force: bool,
        #[command(flatten)]
        faults: icc::hardware::LinkFaults,
        /// No build messages.
        #[arg(long)]
        quiet: bool,
    },
    /// Serve a scenario's simulated nonlinear plant in real time behind a device protocol, as if
    /// it were hardware; it starts when the first command arrives. Writes plant.csv (true outputs,
    /// applied inputs, stale flags) and plant_loop.json.
    #[command(
        name = "serve-plant",
        after_help = "Examples:\n  icc serve-plant models/rotpen.icm --scenario realtime_protocol --listen 127.0.0.1:18000 --protocol udp --loss 0.05\n  icc serve-plant models/rotpen.icm --scenario realtime_protocol --listen 127.0.0.1:18000 --protocol quarc --outage 100ms@5s"
    )]
    ServePlant {
        /// The .icm file.
        file: PathBuf,
        /// Which scenario (true parameters, initial state, noise, imperfections).
        #[arg(long)]
        scenario: String,
        /// Where to listen, HOST:PORT.
        #[arg(long)]
        listen: String,
        /// udp or quarc.
        #[arg(long, default_value = "udp")]
        protocol: String,
        /// How long to run once a controller is there (default: the scenario's duration).
        #[arg(long)]
        duration: Option<String>,
        /// How long to wait for the first command before giving up with exit code 1.
        #[arg(long, default_value = "60s")]
        wait: String,
        /// Output directory (default: out/<scenario>-plant).
        #[arg(short, long)]
        out: Option<PathBuf>,
        /// Replace the output directory even if icc did not write it.
        #[arg(long)]
        force: bool,
        #[command(flatten)]
        faults: icc::hardware::LinkFaults,
        /// No build messages.
        #[arg(long)]
        quiet: bool,
    },
    /// The offline design of a controller: k, x_ss, u_ss, observer/Kalman gain L, A_h, K_h,
    /// E_pp, E_ph and the closed-loop poles, computed with the runtime's routines.
    #[command(
        after_help = "Example:\n  icc design models/standing.icm --controller itc_luenberger\n  icc design models/rotpen.icm --controller smh_ukf --json"
    )]
    Design {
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
    },
}

/// The parameter set `name` of `plant` (`nominal` = no set), or an error naming the sets.
fn param_set<'a>(plant: &icc::ir::Plant, name: &'a str) -> Result<Option<&'a str>, u8> {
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

/// A duration such as `20s` or `500ms`, or the default.
fn duration_arg(text: &Option<String>, default: f64) -> Result<f64, String> {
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

/// Exit code for a user error (bad model or arguments).
const USER_ERROR: u8 = 1;
/// Exit code for an internal error.
const INTERNAL_ERROR: u8 = 2;

/// Loads a model: prints its warnings (refusing it under `--deny-warnings`) or its errors.
fn load(file: &std::path::Path, deny_warnings: bool) -> Result<(icc::SourceMap, icc::Derived), u8> {
    let (map, result) = icc::load(file);
    let model = result.map_err(|e| report(&map, e))?;
    if !model.warnings.is_empty() {
        if deny_warnings {
            let denied = model
                .warnings
                .iter()
                .cloned()
                .map(icc::Diagnostic::denied)
                .collect();
            return Err(report(&map, icc::CheckError::Invalid(denied)));
        }
        let color = std::io::stderr().is_terminal();
        eprint!("{}", icc::diag::render(&map, &model.warnings, color));
        eprintln!("{} warning(s)", model.warnings.len());
    }
    Ok((map, model))
}

fn run(cli: Cli) -> u8 {
    let deny = cli.deny_warnings;
    if let Some(dir) = &cli.target_dir {
        icc::simulate::set_target_dir(dir);
    }
    match cli.command {
        Command::Check { file, json } => {
            let (map, model) = match load(&file, deny) {
                Ok(loaded) => loaded,
                Err(code) => return code,
            };
            if json {
                let mut v = icc::json::check_json(&model);
                v["warnings"] = icc::json::diagnostics_json(&map, &model.warnings);
                say!("{v}");
            } else {
                say!(
                    "{}: ok — {} plant(s), {} controller(s), {} scenario(s){}",
                    file.display(),
                    model.plants.len(),
                    model.controllers.len(),
                    model.scenarios.len(),
                    match model.warnings.len() {
                        0 => String::new(),
                        n => format!(", {n} warning(s)"),
                    }
                );
            }
            0
        }
        Command::Linearize {
            file,
            plant,
            params,
            json,
        } => {
            let (_, model) = match load(&file, deny) {
                Ok(loaded) => loaded,
                Err(code) => return code,
            };
            let index = match &plant {
                Some(name) => model.plants.iter().position(|p| &p.name == name),
                None => (!model.plants.is_empty()).then_some(0),
            };
            let Some(index) = index else {
                let names: Vec<&str> = model.plants.iter().map(|p| p.name.as_str()).collect();
                eprintln!(
                    "error: no plant `{}` in {} (plants: {})",
                    plant.unwrap_or_default(),
                    file.display(),
                    names.join(", ")
                );
                return USER_ERROR;
            };
            let set = match params
                .as_deref()
                .map(|p| param_set(&model.plants[index], p))
                .transpose()
            {
                Ok(set) => set.flatten(),
                Err(code) => return code,
            };
            let r = icc::report::linear_report(&model, index, set);
            if json {
                say!("{}", r.json());
            } else {
                say_raw!("{}", r.text());
            }
            0
        }
        Command::Build {
            file,
            out,
            force,
            runtime_path,
            c_abi,
        } => {
            let (_, model) = match load(&file, deny) {
                Ok(loaded) => loaded,
                Err(code) => return code,
            };
            let Some(plant) = icc::codegen::main_plant(&model) else {
                eprintln!(
                    "error: {} defines no plant to generate code for",
                    file.display()
                );
                return USER_ERROR;
            };
            // Every controller was designed by `load` (design::verify): no crate whose
            // controller cannot start is written.
            let dir =
                out.unwrap_or_else(|| PathBuf::from("generated").join(&model.plants[plant].name));
            let options = icc::codegen::Options {
                runtime_path: runtime_path.map(|p| p.to_string_lossy().into_owned()),
                c_abi,
            };
            let generated = match icc::codegen::generate(&model, &file, &options) {
                Ok(g) => g,
                Err(e @ icc::codegen::GenError::Bug(_)) => {
                    eprintln!("{e}");
                    return INTERNAL_ERROR;
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    return USER_ERROR;
                }
            };
            if let Err(e) = icc::codegen::write_crate(&generated, &dir, force) {
                eprintln!("error: {e}");
                return USER_ERROR;
            }
            say!("wrote {} to {}", generated.package, dir.display());
            0
        }
        Command::Sim {
            file,
            scenario,
            out,
            force,
            quiet,
        } => {
            let (_, model) = match load(&file, deny) {
                Ok(loaded) => loaded,
                Err(code) => return code,
            };
            let Some(sc) = find_scenario(&model, &file, &scenario) else {
                return USER_ERROR;
            };
            let target = out.unwrap_or_else(|| PathBuf::from("out").join(&sc.name));
            let Some(staging) = stage(&target, force) else {
                return USER_ERROR;
            };
            let dir = staging.dir().to_path_buf();
            let outcome = match icc::simulate::run(&model, sc, &file, &dir, quiet) {
                Ok(o) => o,
                Err(e) => {
                    eprintln!("error: {e}");
                    return exit_code(&e);
                }
            };
            for what in &outcome.ignored {
                eprintln!("warning: scenario `{}` declares {what}, which the simulator does not model yet", sc.name);
            }
            let mut traces = Vec::new();
            let mut summaries = Vec::new();
            for (&ci, path) in sc.controllers.iter().zip(&outcome.traces) {
                let trace = match icc::simulate::Trace::read(path) {
                    Ok(t) => t,
                    Err(e) => {
                        eprintln!("error: {e}");
                        return INTERNAL_ERROR;
                    }
                };
                summaries.push(icc::simulate::summarize(&model, sc, ci, &trace));
                traces.push((ci, trace));
            }
            let summary = if summaries.len() == 1 {
                summaries[0].clone()
            } else {
                serde_json::Value::Array(summaries.clone())
            };
            if let Err(e) = std::fs::write(dir.join("summary.json"), format!("{summary:#}\n")) {
                eprintln!("error: cannot write summary.json: {e}");
                return USER_ERROR;
            }
            let plots = match icc::simulate::plot(&model, sc, &traces, &dir) {
                Ok(p) => p,
                Err(e) => {
                    eprintln!("error: plotting failed: {e}");
                    return INTERNAL_ERROR;
                }
            };
            for s in &summaries {
                say!(
                    "{:<16} rms {}  events {}  open-loop median {:.3} s  energy {:.4}",
                    s["controller"].as_str().unwrap_or("?"),
                    s["rms"],
                    s["events"],
                    s["open_loop_interval"]["median"]
                        .as_f64()
                        .unwrap_or(f64::NAN),
                    s["control_energy"].as_f64().unwrap_or(f64::NAN)
                );
            }
            if !commit(staging) {
                return USER_ERROR;
            }
            say!(
                "wrote {} trace(s), summary.json and {} plot(s) to {}",
                traces.len(),
                plots.len(),
                target.display()
            );
            0
        }
        Command::Run {
            file,
            controller,
            backend,
            scenario,
            duration,
            out,
            force,
            faults,
            quiet,
        } => {
            let (_, model) = match load(&file, deny) {
                Ok(loaded) => loaded,
                Err(code) => return code,
            };
            let Some(ci) = find_controller(&model, &file, &controller) else {
                return USER_ERROR;
            };
            let sc = match &scenario {
                Some(name) => {
                    let Some(sc) = find_scenario(&model, &file, name) else {
                        return USER_ERROR;
                    };
                    let mut sc = sc.clone();
                    sc.controllers = vec![ci];
                    sc
                }
                None => icc::hardware::bare_scenario(&model, ci, 10.0),
            };
            let seconds = match duration_arg(&duration, sc.duration) {
                Ok(d) => d,
                Err(e) => {
                    eprintln!("error: {e}");
                    return USER_ERROR;
                }
            };
            let target =
                out.unwrap_or_else(|| PathBuf::from("out").join(format!("run-{controller}")));
            let Some(staging) = stage(&target, force) else {
                return USER_ERROR;
            };
            let session = icc::hardware::Session {
                url: backend.clone(),
                duration: seconds,
                out: staging.dir().to_path_buf(),
                faults,
                wait: None,
                quiet,
            };
            let outcome = match icc::hardware::run_controller(&model, &sc, ci, &file, &session) {
                Ok(o) => o,
                Err(e) => {
                    eprintln!("error: {e}");
                    return USER_ERROR;
                }
            };
            let s = &outcome.summary;
            let l = &s["loop"];
            say!(
                "{:<16} rms {}  events {}  samples {}  deadline misses {}  safe outputs {}  jitter p50/p99/max {}/{}/{} µs  link {}",
                controller,
                s["rms"],
                s["events"],
                l["samples"],
                l["deadline_misses"],
                l["safe_outputs"],
                l["jitter_us"]["p50"],
                l["jitter_us"]["p99"],
                l["jitter_us"]["max"],
                l["link"]
            );
            if !commit(staging) {
                return USER_ERROR;
            }
            if let Some(problem) = outcome.problem(&backend) {
                eprintln!("error: {problem}");
                eprintln!(
                    "(the trace and loop statistics are in {})",
                    target.display()
                );
                return USER_ERROR;
            }
            say!(
                "wrote {}, summary.json, loop.json and {} plot(s) to {}",
                outcome
                    .trace
                    .file_name()
                    .map_or("the trace".into(), |n| n.to_string_lossy()),
                outcome.plots.len(),
                target.display()
            );
            0
        }
        Command::ServePlant {
            file,
            scenario,
            listen,
            protocol,
            duration,
            wait,
            out,
            force,
            faults,
            quiet,
        } => {
            let (_, model) = match load(&file, deny) {
                Ok(loaded) => loaded,
                Err(code) => return code,
            };
            let Some(sc) = find_scenario(&model, &file, &scenario) else {
                return USER_ERROR;
            };
            let seconds = match duration_arg(&duration, sc.duration) {
                Ok(d) => d,
                Err(e) => {
                    eprintln!("error: {e}");
                    return USER_ERROR;
                }
            };
            let target =
                out.unwrap_or_else(|| PathBuf::from("out").join(format!("{scenario}-plant")));
            let Some(staging) = stage(&target, force) else {
                return USER_ERROR;
            };
            let session = icc::hardware::Session {
                url: format!("{protocol}://{listen}"),
                duration: seconds,
                out: staging.dir().to_path_buf(),
                faults,
                wait: Some(wait),
                quiet,
            };
            match icc::hardware::serve_plant(&model, sc, &file, &session) {
                Ok(stats) => {
                    if !commit(staging) {
                        return USER_ERROR;
                    }
                    say!("plant served: {stats}");
                    say!(
                        "wrote plant.csv and plant_loop.json to {}",
                        target.display()
                    );
                    0
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    USER_ERROR
                }
            }
        }
        Command::Sweep {
            file,
            scenario,
            vary,
            shard,
            jobs,
            out,
            force,
            quiet,
        } => {
            let axes: Result<Vec<_>, String> =
                vary.iter().map(|v| icc::sweep::parse_axis(v)).collect();
            let axes = match axes {
                Ok(a) => a,
                Err(e) => {
                    eprintln!("error: --vary {e}");
                    return USER_ERROR;
                }
            };
            let shard = match shard.as_deref().map(icc::sweep::parse_shard).transpose() {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("error: --shard {e}");
                    return USER_ERROR;
                }
            };
            let (_, model) = match load(&file, deny) {
                Ok(loaded) => loaded,
                Err(code) => return code,
            };
            let Some(sc) = find_scenario(&model, &file, &scenario) else {
                return USER_ERROR;
            };
            let target =
                out.unwrap_or_else(|| PathBuf::from("out").join(format!("{}-sweep", sc.name)));
            let Some(staging) = stage(&target, force) else {
                return USER_ERROR;
            };
            match icc::sweep::run(&model, sc, &file, &axes, shard, staging.dir(), jobs, quiet) {
                Ok(r) => {
                    if !commit(staging) {
                        return USER_ERROR;
                    }
                    let csv = r.csv.file_name().map_or(PathBuf::new(), |n| target.join(n));
                    say!(
                        "{} point(s): wrote {} and {} figure(s) to {}",
                        r.points,
                        csv.display(),
                        r.figures.len(),
                        target.display()
                    );
                    0
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    exit_code(&e)
                }
            }
        }
        Command::Design {
            file,
            controller,
            params,
            json,
        } => {
            let (map, model) = match load(&file, deny) {
                Ok(loaded) => loaded,
                Err(code) => return code,
            };
            let Some(ci) = find_controller(&model, &file, &controller) else {
                return USER_ERROR;
            };
            let mut ctrl = model.controllers[ci].clone();
            if let Some(name) = &params {
                let plant = &model.plants[ctrl.plant];
                let set = match param_set(plant, name) {
                    Ok(set) => set,
                    Err(code) => return code,
                };
                ctrl.params = plant.param_values(set);
                ctrl.param_set = set.map(str::to_string);
            }
            let ctrl = &ctrl;
            match icc::design::offline(&model, ctrl) {
                Ok(d) if json => say!("{}", d.json(ctrl)),
                Ok(d) => say_raw!("{}", d.text(ctrl)),
                Err(e) => {
                    let d = icc::design::sanity::design_failed(ctrl, e);
                    return report(&map, icc::CheckError::Invalid(vec![d]));
                }
            }
            0
        }
    }
}

/// Starts an output directory (see `icc::output`), or says why not.
fn stage(target: &std::path::Path, force: bool) -> Option<icc::output::Staging> {
    icc::output::Staging::new(target, force, icc::output::Extra::Drop)
        .map_err(|e| eprintln!("error: {e}"))
        .ok()
}

/// Puts a staged output in place, or says why not.
fn commit(staging: icc::output::Staging) -> bool {
    staging
        .commit()
        .map_err(|e| eprintln!("error: {e}"))
        .is_ok()
}

/// The exit code for an error message from a later stage: 2 only for icc's own bugs.
fn exit_code(message: &str) -> u8 {
    if message.starts_with("internal error") {
        INTERNAL_ERROR
    } else {
        USER_ERROR
    }
}

fn report(map: &icc::SourceMap, err: icc::CheckError) -> u8 {
    match err {
        icc::CheckError::Io(msg) => eprintln!("error: {msg}"),
        icc::CheckError::Invalid(diags) => {
            let color = std::io::stderr().is_terminal();
            eprint!("{}", icc::diag::render(map, &diags, color));
            eprintln!("{} error(s)", diags.len());
        }
    }
    USER_ERROR
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { USER_ERROR } else { 0 });
        }
    };
    // The front end is iterative where input size matters, but a roomy stack keeps the
    // remaining recursion (bounded by the nesting limits) far from the edge.
    let worker = std::thread::Builder::new()
        .stack_size(256 << 20)
        .spawn(move || run(cli));
    match worker.map(|h| h.join()) {
        Ok(Ok(code)) => ExitCode::from(code),
        _ => {
            eprintln!(
                "internal error: icc stopped unexpectedly; please report this with the model file"
            );
            ExitCode::from(INTERNAL_ERROR)
        }
    }
}

/// The scenario named `name`, or an error message with a suggestion.
/// The index of controller `name`, or a message with a suggestion.
fn find_controller(model: &icc::ir::Model, file: &std::path::Path, name: &str) -> Option<usize> {
    let found = model.controllers.iter().position(|c| c.name == name);
    if found.is_none() {
        let names: Vec<&str> = model.controllers.iter().map(|c| c.name.as_str()).collect();
        let hint = icc::diag::suggest(name, names.iter().copied())
            .map_or(String::new(), |s| format!(" — did you mean `{s}`?"));
        eprintln!(
            "error: no controller `{name}` in {}{hint}\ncontrollers: {}",
            file.display(),
            names.join(", ")
        );
    }
    found
}

fn find_scenario<'m>(
    model: &'m icc::ir::Model,
    file: &std::path::Path,
    name: &str,
) -> Option<&'m icc::ir::Scenario> {
    let found = model.scenario(name);
    if found.is_none() {
        let names: Vec<&str> = model.scenarios.iter().map(|s| s.name.as_str()).collect();
        let hint = icc::diag::suggest(name, names.iter().copied())
            .map_or(String::new(), |s| format!(" — did you mean `{s}`?"));
        eprintln!(
            "error: no scenario `{name}` in {}{hint}\nscenarios: {}",
            file.display(),
            names.join(", ")
        );
    }
    found
}
