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
    /// Start the closed loop with STATE displaced by VALUE (SI: rad, m, …) from the operating
    /// point (repeatable; default: the first state by 0.01), e.g. to make limits bind.
    #[arg(long, value_name = "STATE=VALUE")]
    displace: Vec<String>,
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
    let Some(displace) = displacements(&model, &args.displace) else {
        return USER_ERROR;
    };
    let request = icc::budget::Request {
        core,
        scalar,
        controllers,
        samples: args.samples,
        displace,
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

/// `--displace STATE=VALUE` as (state, value) of the model's crate plant, or `None` after a
/// message.
fn displacements(model: &icc::Designed, given: &[String]) -> Option<Vec<(usize, f64)>> {
    let plant = icc::codegen::main_plant(model).map(|p| &model.plants[p])?;
    let mut out = Vec::new();
    for g in given {
        let parsed = g.split_once('=').and_then(|(name, v)| {
            let i = plant.states.iter().position(|s| s == name.trim())?;
            let v: f64 = v.trim().parse().ok().filter(|v: &f64| v.is_finite())?;
            Some((i, v))
        });
        match parsed {
            Some(d) => out.push(d),
            None => {
                eprintln!(
                    "error: --displace {g}: expected STATE=VALUE with a finite VALUE (SI) and STATE one of {}",
                    plant.states.join(", ")
                );
                return None;
            }
        }
    }
    Some(out)
}
