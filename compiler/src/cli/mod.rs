//! The `icc` command line: one module per subcommand. Subcommands share [`common`] and do not
//! import each other; each runs the pipeline stages it needs once (`icc::load` checks and
//! derives) and hands the values on.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

mod budget;
mod build;
mod check;
mod common;
mod design;
mod linearize;
mod run;
mod serve_plant;
mod sim;
mod sweep;

pub use common::{INTERNAL_ERROR, USER_ERROR};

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
pub struct Cli {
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
    Check(check::Args),
    /// Linearise a plant about its equilibrium at the nominal parameters: A, B, C, D, the
    /// symbolic A(φ), B(φ), eigenvalues, controllability and observability.
    #[command(
        after_help = "Example:\n  icc linearize models/rotpen.icm\n  icc linearize models/standing.icm --plant standing --json"
    )]
    Linearize(linearize::Args),
    /// Generate the controller crate: a no_std, allocation-free Rust crate with the model's
    /// equations, Jacobians, augmented estimation models and design constants.
    #[command(
        after_help = "Example:\n  icc build models/rotpen.icm            # writes generated/rotpen\n  icc build models/rotpen.icm -o /tmp/rotpen --runtime-path /opt/icc/runtime --c-abi"
    )]
    Build(build::Args),
    /// Run a scenario against the simulated nonlinear plant: writes trace.csv (trace.<controller>.csv
    /// when several), summary.json and SVG plots.
    #[command(
        after_help = "Example:\n  icc sim models/rotpen.icm --scenario regulation -o out/regulation"
    )]
    Sim(sim::Args),
    /// Runs a scenario over a grid of settings in parallel: a CSV of the summary metrics per
    /// point and controller, and heatmaps of the RMS tracking error.
    #[command(
        after_help = sweep_help() + "\n\nExamples:\n  icc sweep models/rotpen.icm --scenario fixed_model --vary q=0.1deg..2deg:10 --vary min_interval=10ms..100ms:10\n  icc sweep models/rotpen.icm --scenario tracking --vary seed=1..20:20 --shard 0/4"
    )]
    Sweep(sweep::Args),
    /// Run a controller on this host against a rig (or `icc serve-plant`) in real time, through
    /// icc's UDP protocol or a Quanser QUARC stream: writes trace.csv, summary.json (with the
    /// loop statistics under "loop"), loop.json and plots.
    #[command(
        after_help = "The controller needs an estimator (a rig sends outputs, not the state). Its command goes out\nthrough the plant's actuator map and limit (e.g. volts); the safe output is a zero physical command.\n\nQUARC channel layout: quarc://HOST:PORT?recv=N&send=M&y=IDX*SCALE+OFFSET,...&u=IDX*SCALE&order=be|le\n\nExamples:\n  icc run models/rotpen.icm --controller rt_smh_ekf --backend udp://127.0.0.1:18000 --scenario realtime_protocol --duration 20s\n  icc run models/rotpen.icm --controller rt_smh_ekf --backend 'quarc://192.168.0.10:18000?recv=2&y=0*0.0015339808,1*0.0015339808+-3.14159265'"
    )]
    Run(run::Args),
    /// Serve a scenario's simulated nonlinear plant in real time behind a device protocol, as if
    /// it were hardware; it starts when the first command arrives. Writes plant.csv (true outputs,
    /// applied inputs, stale flags) and plant_loop.json.
    #[command(
        name = "serve-plant",
        after_help = "Examples:\n  icc serve-plant models/rotpen.icm --scenario realtime_protocol --listen 127.0.0.1:18000 --protocol udp --loss 0.05\n  icc serve-plant models/rotpen.icm --scenario realtime_protocol --listen 127.0.0.1:18000 --protocol quarc --outage 100ms@5s"
    )]
    ServePlant(serve_plant::Args),
    /// The offline design of a controller: k, x_ss, u_ss, observer/Kalman gain L, A_h, K_h,
    /// E_pp, E_ph and the closed-loop poles, computed with the runtime's routines.
    #[command(
        after_help = "Example:\n  icc design models/standing.icm --controller itc_luenberger\n  icc design models/rotpen.icm --controller smh_ukf --json"
    )]
    Design(design::Args),
    /// Measure each controller on an emulated Cortex-M core: instructions of new(), of steps
    /// without and with an event (and with redesign spread), peak stack, size and text, by a
    /// probe firmware run under qemu-system-arm -icount.
    #[command(
        after_help = "Needs qemu-system-arm and the core's Rust target (`rustup target add thumbv7em-none-eabihf`,\nor thumbv6m-none-eabi for cortex-m0); without them it exits 1 and says which command installs them.\n\nExample:\n  icc budget models/rotpen.icm --controller rt_smh_ekf --core cortex-m7\n  icc budget models/rotpen_f32.icm --core cortex-m4f --json"
    )]
    Budget(budget::Args),
}

/// The settings `icc sweep --vary` takes, from the one table of them.
fn sweep_help() -> String {
    let list: Vec<String> = ic_host::settings::ALL
        .iter()
        .filter(|s| s.sweep)
        .map(|s| format!("  {:<20} {}", s.name, s.what))
        .collect();
    format!("Settings:\n{}", list.join("\n"))
}

/// Runs the parsed command line; the process exit code.
pub fn run(cli: Cli) -> u8 {
    let global = common::Global {
        deny_warnings: cli.deny_warnings,
    };
    if let Some(dir) = &cli.target_dir {
        icc::simulate::set_target_dir(dir);
    }
    match cli.command {
        Command::Check(args) => check::run(args, global),
        Command::Linearize(args) => linearize::run(args, global),
        Command::Build(args) => build::run(args, global),
        Command::Sim(args) => sim::run(args, global),
        Command::Sweep(args) => sweep::run(args, global),
        Command::Run(args) => run::run(args, global),
        Command::ServePlant(args) => serve_plant::run(args, global),
        Command::Design(args) => design::run(args, global),
        Command::Budget(args) => budget::run(args, global),
    }
}
