//! `icc budget`: each controller's instructions, stack, size and text on a Cortex-M core,
//! measured under QEMU (`icc::budget`).

use std::path::PathBuf;

use super::common::{find_controller, load, Global, USER_ERROR};

/// The arguments of `icc budget` (its help text is on [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// The .icm file.
    file: PathBuf,
    /// Only this controller (repeatable; default: every controller of the model's crate).
    #[arg(long)]
    controller: Vec<String>,
    /// The core: cortex-m4f (f64 in software), cortex-m7 (double-precision FPU) or cortex-m0
    /// (no FPU, ARMv6-M).
    #[arg(long, default_value = "cortex-m4f")]
    core: String,
    /// The crate's scalar, f64 or f32 (default: what the model's controllers state).
    #[arg(long)]
    scalar: Option<String>,
    /// Samples of the closed loop against the crate's own model.
    #[arg(long, default_value_t = 1000)]
    samples: u32,
    /// Skip the three controller-alone builds that measure each controller's text.
    #[arg(long)]
    no_text: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// Runs `icc budget`.
pub fn run(args: Args, global: Global) -> u8 {
    let Some(core) = icc::budget::Core::from_name(&args.core) else {
        let names: Vec<&str> = icc::budget::Core::ALL.iter().map(|c| c.name()).collect();
        eprintln!(
            "error: no core `{}` (cores: {})",
            args.core,
            names.join(", ")
        );
        return USER_ERROR;
    };
    let scalar = match args.scalar.as_deref().map(icc::ir::Scalar::from_name) {
        None => None,
        Some(Some(s)) => Some(s),
        Some(None) => {
            eprintln!(
                "error: no scalar `{}` (f64, f32)",
                args.scalar.unwrap_or_default()
            );
            return USER_ERROR;
        }
    };
    if !(1..=1_000_000).contains(&args.samples) {
        eprintln!("error: --samples must be between 1 and 1000000");
        return USER_ERROR;
    }
    let (_, model) = match load(&args.file, global) {
        Ok(loaded) => loaded,
        Err(code) => return code,
    };
    let mut controllers = Vec::new();
    for name in &args.controller {
        let Some(ci) = find_controller(&model, &args.file, name) else {
            return USER_ERROR;
        };
        controllers.push(ci);
    }
    let request = icc::budget::Request {
        core,
        scalar,
        controllers,
        samples: args.samples,
        text: !args.no_text,
    };
    let quiet = args.json;
    let mut progress = |line: &str| {
        if !quiet {
            eprintln!("{line}");
        }
    };
    let budgets = match icc::budget::measure(&model, &args.file, &request, &mut progress) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("error: {e}");
            return e.exit_code();
        }
    };
    let scalar = scalar.unwrap_or_else(|| model.scalar()).name();
    if args.json {
        let json = serde_json::json!({
            "core": core.name(),
            "scalar": scalar,
            "samples": args.samples,
            "controllers": budgets,
        });
        say!("{json}");
    } else {
        say_raw!(
            "{}",
            icc::budget::table(&budgets, core, scalar, args.samples)
        );
    }
    0
}
