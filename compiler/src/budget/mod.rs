//! `icc budget`: what each controller of a model costs on a Cortex-M core, measured rather than
//! estimated. icc generates the model's crate and a probe firmware around it, builds the probe
//! for the core, runs it under `qemu-system-arm -icount shift=0` (every instruction takes 1 ns
//! of virtual time; SysTick, calibrated on a known number of `nop`s, counts them) and reads its
//! report through semihosting. Per controller: the instructions of `new()`, of the steps
//! without and with an event (mean and max) in a closed loop against the crate's own model,
//! the same loop with `redesign spread` for an adaptive intermittent controller, the peak stack
//! of `new()` and of the loop (painted), `size_of` the controller, and the text of a firmware
//! holding that controller alone at opt-level 3, "s" and "z". The probe is the one
//! `bench/mcu` measures the project's models with, so their numbers are the same.

mod probe;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::design::Designed;
use crate::ir::{ControllerId, Scalar};
use crate::Failure;

/// A Cortex-M core the probe is built for and emulated on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Core {
    /// Cortex-M4F: single-precision FPU (f64 in software), `thumbv7em-none-eabihf`.
    M4f,
    /// Cortex-M7 with its double-precision FPU, `thumbv7em-none-eabihf`.
    M7,
    /// Cortex-M0/M0+: no FPU, ARMv6-M (`thumbv6m-none-eabi`); emulated on QEMU's Cortex-M3
    /// board, which executes ARMv6-M code instruction for instruction.
    M0,
}

impl Core {
    /// Every core, in the order `--core` lists them.
    pub const ALL: [Core; 3] = [Core::M4f, Core::M7, Core::M0];

    /// Its `--core` name.
    pub fn name(self) -> &'static str {
        match self {
            Core::M4f => "cortex-m4f",
            Core::M7 => "cortex-m7",
            Core::M0 => "cortex-m0",
        }
    }

    /// The core named `name`.
    pub fn from_name(name: &str) -> Option<Core> {
        Core::ALL.into_iter().find(|c| c.name() == name)
    }

    /// The Rust target.
    pub fn target(self) -> &'static str {
        match self {
            Core::M4f | Core::M7 => "thumbv7em-none-eabihf",
            Core::M0 => "thumbv6m-none-eabi",
        }
    }

    /// QEMU's machine and CPU.
    fn machine(self) -> (&'static str, &'static str) {
        match self {
            Core::M4f => ("mps2-an386", "cortex-m4"),
            Core::M7 => ("mps2-an500", "cortex-m7"),
            Core::M0 => ("mps2-an385", "cortex-m3"),
        }
    }

    /// Extra rustc flags for the core.
    fn rustflags(self) -> &'static str {
        match self {
            Core::M7 => " -C target-cpu=cortex-m7",
            Core::M4f | Core::M0 => "",
        }
    }
}

/// What `icc budget` measures, and how.
#[derive(Clone, Debug)]
pub struct Request {
    /// The core.
    pub core: Core,
    /// The scalar of the crate (`None`: the model's own).
    pub scalar: Option<Scalar>,
    /// The controllers, all of the model's when empty.
    pub controllers: Vec<ControllerId>,
    /// Samples of the closed loop.
    pub samples: u32,
    /// The closed loop's start: (state, displacement from the operating point, SI); empty:
    /// the first state displaced by 0.01.
    pub displace: Vec<(usize, f64)>,
    /// Whether to build the controller-alone firmwares for their text (three builds each).
    pub text: bool,
}

/// Instructions of a class of steps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Steps {
    /// How many steps.
    pub count: u64,
    /// Mean instructions per step (0 when there were none).
    pub mean: u64,
    /// Most instructions of one step.
    pub max: u64,
}

/// One closed-loop run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Run {
    /// The steps without an event.
    pub quiet: Steps,
    /// The steps with an event (and, for an adaptive controller, its redesign).
    pub event: Steps,
    /// Peak stack of the loop's steps, bytes (below the caller's frame: what `step` uses).
    pub stack: u64,
    /// Redesigns done.
    pub redesigns: u64,
    /// Redesigns that failed (the design in force was kept).
    pub redesign_failures: u64,
}

/// The budget of one controller.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Budget {
    /// The controller.
    pub controller: String,
    /// Instructions of `new()`.
    pub new: u64,
    /// Peak stack of `new()`, bytes (below the caller's frame).
    pub stack_new: u64,
    /// `size_of` the controller on the core, bytes.
    pub bytes: u64,
    /// The closed loop with the controller's own redesign policy.
    pub run: Run,
    /// The same loop with `redesign spread`, for an adaptive intermittent controller.
    pub spread: Option<Run>,
    /// Text of a firmware holding this controller alone at opt-level 3, "s", "z", bytes.
    pub text: Option<[u64; 3]>,
}

/// Why the environment cannot run a budget, with the command that fixes it.
pub fn missing_tools(core: Core) -> Option<String> {
    if which(&qemu()).is_none() {
        return Some(format!(
            "`{}` was not found: install QEMU's Arm system emulator (Debian/Ubuntu: `sudo apt-get install qemu-system-arm`; from icc's source tree `scripts/setup-embedded` does it), or point ICC_QEMU at it",
            qemu()
        ));
    }
    let libdir = std::process::Command::new(rustc())
        .args(["--print", "target-libdir", "--target", core.target()])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| PathBuf::from(String::from_utf8_lossy(&o.stdout).trim()));
    let installed = libdir
        .and_then(|d| std::fs::read_dir(d).ok())
        .is_some_and(|mut entries| {
            entries
                .any(|e| e.is_ok_and(|e| e.file_name().to_string_lossy().starts_with("libcore-")))
        });
    (!installed).then(|| {
        format!(
            "the Rust target `{}` is not installed: `rustup target add {}`",
            core.target(),
            core.target()
        )
    })
}

fn qemu() -> String {
    std::env::var("ICC_QEMU").unwrap_or_else(|_| "qemu-system-arm".into())
}

fn rustc() -> String {
    std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into())
}

fn cargo() -> String {
    std::env::var("CARGO").unwrap_or_else(|_| "cargo".into())
}

/// The program `name` resolves to on PATH (or `name` itself when it is a path to a file).
fn which(name: &str) -> Option<PathBuf> {
    let path = Path::new(name);
    if path.components().count() > 1 {
        return path.is_file().then(|| path.to_path_buf());
    }
    std::env::split_paths(&std::env::var_os("PATH")?)
        .map(|dir| dir.join(name))
        .find(|p| p.is_file())
}

/// Measures the budget of each requested controller; `progress` gets one line per stage.
pub fn measure(
    model: &Designed,
    source: &Path,
    request: &Request,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<Budget>, Failure> {
    if let Some(missing) = missing_tools(request.core) {
        return Err(Failure::User(missing));
    }
    let plant = crate::codegen::main_plant(model).ok_or("the model has no plant")?;
    let names = controller_names(model, plant, &request.controllers)?;
    let runtime = crate::simulate::icc_root().join("runtime");
    let options = crate::codegen::Options {
        runtime_path: Some(runtime.to_string_lossy().into_owned()),
        scalar: request.scalar,
        ..Default::default()
    };
    let generated = crate::codegen::generate(model, source, &options)?;
    let scalar = request.scalar.unwrap_or_else(|| model.scalar());
    let probe = probe::probe_sources(
        &generated.package,
        &names,
        scalar,
        (request.samples, &request.displace),
        &runtime,
    );
    let key = crate::simulate::content_hash(
        generated
            .files
            .iter()
            .chain(&probe)
            .map(|(_, t)| t.as_str())
            .chain([request.core.name()]),
    );
    let dir = crate::simulate::scratch_dir()
        .join("budget")
        .join(format!("{}-{key:016x}", model.plants[plant].name));
    // The probes of every model share one target directory (their dependencies build once),
    // so each probe's binaries and its model crate's directory are named by its key (cargo
    // hashes a path dependency by its path relative to the probe): two `icc budget` runs at
    // once never build against, or run, each other's model.
    let bins = Bins(format!("{key:016x}"));
    let probe = bins.rename(probe, names.len());
    crate::codegen::write(&generated, &dir.join(bins.model()))
        .map_err(|e| format!("cannot write {}: {e}", dir.display()))?;
    let probe_crate = crate::codegen::Generated {
        package: "icc-budget-probe".into(),
        dir: String::new(),
        files: probe,
    };
    crate::codegen::write(&probe_crate, &dir)
        .map_err(|e| format!("cannot write {}: {e}", dir.display()))?;
    if std::fs::metadata(dir.join("Cargo.lock")).is_err() {
        let lock = crate::simulate::icc_root().join("examples/qemu/Cargo.lock");
        let _ = std::fs::copy(lock, dir.join("Cargo.lock"));
    }
    let target = crate::simulate::scratch_dir()
        .join("budget")
        .join(format!("target-{}", request.core.name()));
    progress(&format!(
        "building the probe for {} ({} controller(s))…",
        request.core.name(),
        names.len()
    ));
    let elf = build(&dir, &target, request.core, "release", Some(&bins.probe()))?;
    progress("running it under qemu-system-arm -icount…");
    let report = emulate(&elf, request.core)?;
    let mut budgets = parse_report(&report, &names)?;
    if request.text {
        for (k, name) in names.iter().enumerate() {
            progress(&format!("text of `{name}` alone at opt-level 3, s, z…"));
            budgets[k].text = Some(text_alone(&dir, &target, request.core, &bins.alone(k))?);
        }
    }
    Ok(budgets)
}

/// The text of controller `k`'s controller-alone firmware at opt-level 3, "s" and "z".
fn text_alone(dir: &Path, target: &Path, core: Core, bin: &str) -> Result<[u64; 3], Failure> {
    let mut text = [0; 3];
    for (slot, profile) in text.iter_mut().zip(["release", "release-s", "release-z"]) {
        let elf = build(dir, target, core, profile, Some(bin))?;
        *slot = elf_sizes(&std::fs::read(&elf).map_err(|e| e.to_string())?)
            .ok_or_else(|| Failure::bug(format!("{} is not an ELF", elf.display())))?
            .0;
    }
    Ok(text)
}

/// The names of a probe's binaries, `probe-KEY` and `alone_K-KEY`, and its model's directory.
struct Bins(String);

impl Bins {
    fn probe(&self) -> String {
        format!("probe-{}", self.0)
    }

    fn model(&self) -> String {
        format!("model-{}", self.0)
    }

    fn alone(&self, k: usize) -> String {
        format!("alone_{k}-{}", self.0)
    }

    /// The probe crate's files with its manifest's binaries so named.
    fn rename(
        &self,
        mut files: Vec<(PathBuf, String)>,
        controllers: usize,
    ) -> Vec<(PathBuf, String)> {
        for (path, text) in files.iter_mut() {
            if path.as_path() != Path::new("Cargo.toml") {
                continue;
            }
            *text = text.replace("name = \"probe\"", &format!("name = \"{}\"", self.probe()));
            *text = text.replace("path = \"model\"", &format!("path = \"{}\"", self.model()));
            for k in 0..controllers {
                let from = format!("name = \"alone_{k}\"");
                *text = text.replace(&from, &format!("name = \"{}\"", self.alone(k)));
            }
        }
        files
    }
}

/// The names of the requested controllers (all of the crate's plant when none is), refusing one
/// on another plant.
fn controller_names<'m>(
    model: &'m Designed,
    plant: crate::ir::PlantId,
    requested: &[ControllerId],
) -> Result<Vec<&'m str>, Failure> {
    let ids: Vec<ControllerId> = if requested.is_empty() {
        model
            .controller_ids()
            .filter(|&ci| model.controllers[ci].plant == plant)
            .collect()
    } else {
        requested.to_vec()
    };
    if let Some(&other) = ids.iter().find(|&&ci| model.controllers[ci].plant != plant) {
        return Err(Failure::User(format!(
            "controller `{}` is not on plant `{}`, the plant of this model's crate",
            model.controllers[other].name, model.plants[plant].name
        )));
    }
    Ok(ids
        .iter()
        .map(|&ci| model.controllers[ci].name.as_str())
        .collect())
}

/// Builds binary `bin` of the probe at `profile` for the core; the ELF's path.
fn build(
    dir: &Path,
    target: &Path,
    core: Core,
    profile: &str,
    bin: Option<&str>,
) -> Result<PathBuf, Failure> {
    let mut cmd = std::process::Command::new(cargo());
    cmd.args([
        "build",
        "-q",
        "--profile",
        profile,
        "--target",
        core.target(),
    ])
    .arg("--manifest-path")
    .arg(dir.join("Cargo.toml"))
    .env("CARGO_TARGET_DIR", target)
    .env(
        "RUSTFLAGS",
        format!("-C link-arg=-Tlink.x{}", core.rustflags()),
    )
    .env_remove("CARGO_ENCODED_RUSTFLAGS");
    if let Some(bin) = bin {
        cmd.args(["--bin", bin]);
    }
    let out =
        crate::output::run_child(&mut cmd, true).map_err(|e| format!("cannot run cargo: {e}"))?;
    if !out.status.success() {
        return Err(Failure::User(format!(
            "building the probe firmware for {} failed:\n{}",
            core.name(),
            String::from_utf8_lossy(&out.stderr)
        )));
    }
    Ok(target
        .join(core.target())
        .join(profile)
        .join(bin.unwrap_or("probe")))
}

/// Most virtual time a probe may run (a controller's whole budget takes seconds).
const EMULATION_LIMIT: Duration = Duration::from_secs(600);

/// Runs the probe under QEMU; its semihosted output.
fn emulate(elf: &Path, core: Core) -> Result<String, Failure> {
    let (machine, cpu) = core.machine();
    let mut cmd = std::process::Command::new(qemu());
    cmd.args([
        "-machine",
        machine,
        "-cpu",
        cpu,
        "-nographic",
        "-icount",
        "shift=0",
    ])
    .args(["-semihosting-config", "enable=on,target=native", "-kernel"])
    .arg(elf)
    .stdin(std::process::Stdio::null())
    .stdout(std::process::Stdio::piped())
    .stderr(std::process::Stdio::piped());
    let mut child = cmd
        .spawn()
        .map_err(|e| format!("cannot run {}: {e}", qemu()))?;
    let (mut stdout, mut stderr) = (child.stdout.take(), child.stderr.take());
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        if let Some(out) = stdout.as_mut() {
            let _ = std::io::Read::read_to_string(out, &mut s);
        }
        s
    });
    let errors = std::thread::spawn(move || {
        let mut s = String::new();
        if let Some(err) = stderr.as_mut() {
            let _ = std::io::Read::read_to_string(err, &mut s);
        }
        s
    });
    let start = std::time::Instant::now();
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break status,
            Ok(None) if start.elapsed() > EMULATION_LIMIT => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(Failure::User(format!(
                    "the probe did not finish within {} s under QEMU",
                    EMULATION_LIMIT.as_secs()
                )));
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => return Err(Failure::User(format!("waiting for QEMU: {e}"))),
        }
    };
    let out = reader.join().unwrap_or_default();
    let err = errors.join().unwrap_or_default();
    if !status.success() {
        return Err(Failure::User(format!(
            "the probe failed on the emulated {} ({status}):\n{out}{err}",
            core.name()
        )));
    }
    Ok(out)
}

/// The budgets in the probe's report: for controller k, `new k N stack N bytes N` (or `new k
/// failed`), then `run k at_once|spread QUIET_COUNT QUIET_SUM QUIET_MAX EVENT_COUNT EVENT_SUM
/// EVENT_MAX STACK REDESIGNS FAILURES`.
fn parse_report(report: &str, names: &[&str]) -> Result<Vec<Budget>, Failure> {
    let mut budgets: Vec<Budget> = names
        .iter()
        .map(|n| Budget {
            controller: n.to_string(),
            ..Default::default()
        })
        .collect();
    let mut seen = vec![false; names.len()];
    for line in report.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        let num = |i: usize| -> Result<u64, Failure> {
            words
                .get(i)
                .and_then(|w| w.parse().ok())
                .ok_or_else(|| Failure::bug(format!("the probe's line `{line}` does not parse")))
        };
        match words.first() {
            Some(&"new") if words.get(2) == Some(&"failed") => {
                let k = num(1)? as usize;
                return Err(Failure::User(format!(
                    "`{}`'s new() failed on the core: its design at DESIGN_PARAMS does not hold in this scalar",
                    names.get(k).unwrap_or(&"?")
                )));
            }
            Some(&"new") => {
                let b = budgets
                    .get_mut(num(1)? as usize)
                    .ok_or_else(|| Failure::bug(format!("no controller in `{line}`")))?;
                (b.new, b.stack_new, b.bytes) = (num(2)?, num(4)?, num(6)?);
            }
            Some(&"run") => {
                let k = num(1)? as usize;
                let run = Run {
                    quiet: steps(num(3)?, num(4)?, num(5)?),
                    event: steps(num(6)?, num(7)?, num(8)?),
                    stack: num(9)?,
                    redesigns: num(10)?,
                    redesign_failures: num(11)?,
                };
                let b = budgets
                    .get_mut(k)
                    .ok_or_else(|| Failure::bug(format!("no controller in `{line}`")))?;
                if words.get(2) == Some(&"spread") {
                    b.spread = Some(run);
                } else {
                    b.run = run;
                    seen[k] = true;
                }
            }
            _ => {}
        }
    }
    if let Some(k) = seen.iter().position(|s| !s) {
        return Err(Failure::bug(format!(
            "the probe did not report `{}`:\n{report}",
            names[k]
        )));
    }
    Ok(budgets)
}

fn steps(count: u64, sum: u64, max: u64) -> Steps {
    Steps {
        count,
        mean: sum.checked_div(count).unwrap_or(0),
        max,
    }
}

/// The budgets as a Markdown table, with a line on what was measured.
pub fn table(budgets: &[Budget], core: Core, scalar: &str, samples: u32) -> String {
    let mut out = format!(
        "Instructions on {} ({scalar}) under qemu -icount, {samples} samples from a small displacement.\n\n",
        core.name()
    );
    out.push_str("| controller | new() | step, no event (mean / max) | event step (mean / max) | event step, redesign spread (mean / max) | events | stack: new / loop | controller | text: 3 / s / z |\n");
    out.push_str("|---|---|---|---|---|---|---|---|---|\n");
    let pair = |s: &Steps| {
        if s.count == 0 {
            "—".to_string()
        } else {
            format!("{} / {}", s.mean, s.max)
        }
    };
    for b in budgets {
        // Spread, a sample between events may carry a Newton step: its most is shown too.
        let spread = b.spread.as_ref().map_or("—".to_string(), |r| {
            format!("{} (others ≤ {})", pair(&r.event), r.quiet.max)
        });
        let stack = b
            .spread
            .as_ref()
            .map_or(b.run.stack, |r| r.stack.max(b.run.stack));
        let text = b.text.map_or("—".to_string(), |[o3, s, z]| {
            format!("{:.1} / {:.1} / {:.1} KB", kb(o3), kb(s), kb(z))
        });
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {spread} | {} | {} B / {stack} B | {} B | {text} |",
            b.controller,
            b.new,
            pair(&b.run.quiet),
            pair(&b.run.event),
            b.run.event.count,
            b.stack_new,
            b.bytes
        );
    }
    out
}

fn kb(bytes: u64) -> f64 {
    bytes as f64 / 1024.0
}

/// The text (allocated, read-only sections) and data + bss of a 32-bit little-endian ELF, as
/// binutils' `size` counts them; `None` if `elf` is not one.
pub fn elf_sizes(elf: &[u8]) -> Option<(u64, u64)> {
    let u16_at = |at: usize| Some(u16::from_le_bytes(elf.get(at..at + 2)?.try_into().ok()?));
    let u32_at = |at: usize| Some(u32::from_le_bytes(elf.get(at..at + 4)?.try_into().ok()?));
    if elf.get(..5)? != b"\x7fELF\x01" || elf.get(5)? != &1 {
        return None;
    }
    let (shoff, shentsize, shnum) = (u32_at(0x20)? as usize, u16_at(0x2e)?, u16_at(0x30)?);
    let (mut text, mut data) = (0u64, 0u64);
    for i in 0..usize::from(shnum) {
        let at = shoff.checked_add(i.checked_mul(usize::from(shentsize))?)?;
        let (flags, size) = (u32_at(at + 8)?, u64::from(u32_at(at + 0x14)?));
        const WRITE: u32 = 1;
        const ALLOC: u32 = 2;
        match (flags & ALLOC != 0, flags & WRITE != 0) {
            (false, _) => {}
            (true, false) => text += size,
            (true, true) => data += size,
        }
    }
    Some((text, data))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_report_parses_into_budgets() {
        let report = "new 0 100 stack 2000 bytes 300\nrun 0 at_once 9 90 12 1 50 50 2400 1 0\nrun 0 spread 9 99 20 1 40 40 2300 1 0\n";
        let b = parse_report(report, &["c"]).unwrap();
        assert_eq!((b[0].new, b[0].stack_new, b[0].bytes), (100, 2000, 300));
        assert_eq!(b[0].run.quiet, steps(9, 90, 12));
        assert_eq!(b[0].run.quiet.mean, 10);
        assert_eq!(b[0].spread.unwrap().event.mean, 40);
        assert!(parse_report("", &["c"]).is_err());
        assert!(matches!(
            parse_report("new 0 failed\n", &["c"]),
            Err(Failure::User(_))
        ));
    }

    #[test]
    fn elf_sizes_refuses_what_is_not_an_elf32() {
        assert_eq!(elf_sizes(b"not an elf at all"), None);
        assert_eq!(elf_sizes(b""), None);
    }
}
