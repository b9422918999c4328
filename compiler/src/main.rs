//! The `icc` command line.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// icc — a compiler for (adaptive) intermittent controllers.
///
/// A `.icm` file describes a plant (Lagrangian, state-space or kinematic chain), controllers on it
/// and scenarios that exercise them. icc derives the mathematics and emits a no_std Rust crate.
#[derive(Parser)]
#[command(
    name = "icc",
    version,
    after_help = "Example:\n  icc check models/rotpen.icm\n  icc check models/rotpen.icm --json"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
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
        /// Print one JSON object: names and matrices as arrays of rows.
        #[arg(long)]
        json: bool,
    },
    /// Generate the controller crate: a no_std, allocation-free Rust crate with the model's
    /// equations, Jacobians, augmented estimation models and design constants.
    #[command(
        after_help = "Example:\n  icc build models/rotpen.icm            # writes generated/rotpen\n  icc build models/rotpen.icm -o /tmp/rotpen"
    )]
    Build {
        /// The .icm file.
        file: PathBuf,
        /// Output directory (default: generated/<plant>).
        #[arg(short, long)]
        out: Option<PathBuf>,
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
        /// No progress messages.
        #[arg(long)]
        quiet: bool,
    },
    /// Runs a scenario over a grid of settings in parallel: a CSV of the summary metrics per
    /// point and controller, and heatmaps of the RMS tracking error.
    #[command(
        after_help = "Settings: q (trigger threshold), min_interval (Δmin), pole and horizon (tapping hold),\nseed, input_noise, actuator_noise, output_noise.\n\nExamples:\n  icc sweep models/rotpen.icm --scenario fixed_model --vary q=0.1deg..2deg:10 --vary min_interval=10ms..100ms:10\n  icc sweep models/rotpen.icm --scenario tracking --vary seed=1..20:20 --shard 0/4"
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
        /// No progress messages.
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
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
}

/// Exit code for a user error (bad model or arguments).
const USER_ERROR: u8 = 1;
/// Exit code for an internal error.
const INTERNAL_ERROR: u8 = 2;

fn run(cli: Cli) -> u8 {
    match cli.command {
        Command::Check { file, json } => {
            let (map, result) = icc::load(&file);
            match result {
                Ok(model) => {
                    if json {
                        println!("{}", icc::json::check_json(&model));
                    } else {
                        println!(
                            "{}: ok — {} plant(s), {} controller(s), {} scenario(s)",
                            file.display(),
                            model.plants.len(),
                            model.controllers.len(),
                            model.scenarios.len()
                        );
                    }
                    0
                }
                Err(e) => report(&map, e),
            }
        }
        Command::Linearize { file, plant, json } => {
            let (map, result) = icc::load(&file);
            let model = match result {
                Ok(m) => m,
                Err(e) => return report(&map, e),
            };
            let chosen = match &plant {
                Some(name) => model.plant(name),
                None => model.plants.first(),
            };
            let Some(chosen) = chosen else {
                let names: Vec<&str> = model.plants.iter().map(|p| p.name.as_str()).collect();
                eprintln!(
                    "error: no plant `{}` in {} (plants: {})",
                    plant.unwrap_or_default(),
                    file.display(),
                    names.join(", ")
                );
                return USER_ERROR;
            };
            let r = icc::report::linear_report(chosen);
            if json {
                println!("{}", r.json());
            } else {
                print!("{}", r.text());
            }
            0
        }
        Command::Build { file, out } => {
            let (map, result) = icc::load(&file);
            let model = match result {
                Ok(m) => m,
                Err(e) => return report(&map, e),
            };
            let Some(plant) = icc::codegen::main_plant(&model) else {
                eprintln!(
                    "error: {} defines no plant to generate code for",
                    file.display()
                );
                return USER_ERROR;
            };
            let dir =
                out.unwrap_or_else(|| PathBuf::from("generated").join(&model.plants[plant].name));
            if let Err(e) = std::fs::create_dir_all(&dir) {
                eprintln!("error: cannot create {}: {e}", dir.display());
                return USER_ERROR;
            }
            let runtime = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../runtime");
            let rel = icc::codegen::relative_path(&dir, &runtime);
            let generated = match icc::codegen::generate(&model, &file, &rel) {
                Ok(g) => g,
                Err(e) => {
                    eprintln!("error: {e}");
                    return INTERNAL_ERROR;
                }
            };
            if let Err(e) = icc::codegen::write(&generated, &dir) {
                eprintln!("error: cannot write {}: {e}", dir.display());
                return USER_ERROR;
            }
            println!("wrote {} to {}", generated.package, dir.display());
            0
        }
        Command::Sim {
            file,
            scenario,
            out,
            quiet,
        } => {
            let (map, result) = icc::load(&file);
            let model = match result {
                Ok(m) => m,
                Err(e) => return report(&map, e),
            };
            let Some(sc) = find_scenario(&model, &file, &scenario) else {
                return USER_ERROR;
            };
            let dir = out.unwrap_or_else(|| PathBuf::from("out").join(&sc.name));
            let outcome = match icc::simulate::run(&model, sc, &file, &dir, quiet) {
                Ok(o) => o,
                Err(e) => {
                    eprintln!("error: {e}");
                    return INTERNAL_ERROR;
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
                println!(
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
            println!(
                "wrote {} trace(s), summary.json and {} plot(s) to {}",
                traces.len(),
                plots.len(),
                dir.display()
            );
            0
        }
        Command::Sweep {
            file,
            scenario,
            vary,
            shard,
            jobs,
            out,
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
            let (map, result) = icc::load(&file);
            let model = match result {
                Ok(m) => m,
                Err(e) => return report(&map, e),
            };
            let Some(sc) = find_scenario(&model, &file, &scenario) else {
                return USER_ERROR;
            };
            let dir =
                out.unwrap_or_else(|| PathBuf::from("out").join(format!("{}-sweep", sc.name)));
            match icc::sweep::run(&model, sc, &file, &axes, shard, &dir, jobs, quiet) {
                Ok(r) => {
                    println!(
                        "{} point(s): wrote {} and {} figure(s) to {}",
                        r.points,
                        r.csv.display(),
                        r.figures.len(),
                        dir.display()
                    );
                    0
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    INTERNAL_ERROR
                }
            }
        }
        Command::Design {
            file,
            controller,
            json,
        } => {
            let (map, result) = icc::load(&file);
            let model = match result {
                Ok(m) => m,
                Err(e) => return report(&map, e),
            };
            let Some(ctrl) = model.controller(&controller) else {
                let names: Vec<&str> = model.controllers.iter().map(|c| c.name.as_str()).collect();
                let hint = icc::diag::suggest(&controller, names.iter().copied())
                    .map_or(String::new(), |s| format!(" — did you mean `{s}`?"));
                eprintln!(
                    "error: no controller `{controller}` in {}{hint}\ncontrollers: {}",
                    file.display(),
                    names.join(", ")
                );
                return USER_ERROR;
            };
            match icc::design::offline(&model, ctrl) {
                Ok(d) if json => println!("{}", d.json(ctrl)),
                Ok(d) => print!("{}", d.text(ctrl)),
                Err(e) => {
                    eprintln!("error: controller `{controller}`: {e}");
                    return USER_ERROR;
                }
            }
            0
        }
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
