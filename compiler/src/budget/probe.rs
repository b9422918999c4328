//! The probe crate of `icc budget`: its manifest (a release profile and "s" and "z" profiles
//! beside it), build script and memory map, the probe firmware and one controller-alone firmware
//! per controller. The firmware's text is written here as templates whose `@NAME@`s are filled
//! with the crate, the runtime instance, the scalar and the controllers.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::ir::Scalar;

/// The statements that displace the closed loop's start from the operating point.
fn displacement(displace: &[(usize, f64)]) -> String {
    if displace.is_empty() {
        return "x0[0] += 0.01;".into();
    }
    displace
        .iter()
        .map(|(i, v)| format!("x0[{i}] += {v:?};"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The probe crate: its manifest, build script, memory map, the probe (`src/bin/probe.rs`) and
/// one controller-alone firmware per controller (`src/bin/alone_K.rs`).
pub(super) fn probe_sources(
    package: &str,
    names: &[&str],
    scalar: Scalar,
    (samples, displace): (u32, &[(usize, f64)]),
    runtime: &Path,
) -> Vec<(PathBuf, String)> {
    let krate = package.replace('-', "_");
    let mut bins = String::new();
    for name in ["probe".to_string()]
        .into_iter()
        .chain((0..names.len()).map(|k| format!("alone_{k}")))
    {
        let _ = write!(
            bins,
            "\n[[bin]]\nname = \"{name}\"\npath = \"src/bin/{name}.rs\"\ntest = false\nbench = false\n"
        );
    }
    let manifest = format!(
        "# The probe firmware of `icc budget` (generated; rebuilt from the model on every run).\n[package]\nname = \"icc-budget-probe\"\nversion = \"0.0.0\"\nedition = \"2021\"\npublish = false\nautobins = false\n{bins}\n[dependencies]\n{package} = {{ path = \"model\" }}\nic-runtime = {{ path = {runtime:?} }}\ncortex-m = \"0.7\"\ncortex-m-rt = \"0.7\"\ncortex-m-semihosting = \"0.5\"\n\n[patch.crates-io]\nic-runtime = {{ path = {runtime:?} }}\n\n[profile.release]\nopt-level = 3\nlto = true\ncodegen-units = 1\ndebug = false\npanic = \"abort\"\n\n[profile.release-s]\ninherits = \"release\"\nopt-level = \"s\"\n\n[profile.release-z]\ninherits = \"release\"\nopt-level = \"z\"\n\n[workspace]\n"
    );
    let (rt, real) = match scalar {
        Scalar::F64 => ("ic_runtime", "f64"),
        Scalar::F32 => ("ic_runtime::f32", "f32"),
    };
    // One function per controller, not inlined: each one's stack is its own, not a share of
    // one frame holding every controller.
    let (mut runs, mut functions) = (String::new(), String::new());
    for (k, name) in names.iter().enumerate() {
        let _ = writeln!(runs, "    budget_{k}(out, clock);");
        let _ = writeln!(
            functions,
            "\n/// `{name}`'s budget.\n#[inline(never)]\nfn budget_{k}(out: &mut Out, clock: &mut Clock) {{\n    budget!(out, clock, {k}, {name});\n}}"
        );
    }
    let probe = PROBE
        .replace("@CRATE@", &krate)
        .replace("@RT@", rt)
        .replace("@REAL@", real)
        .replace("@SAMPLES@", &samples.to_string())
        .replace("@DISPLACE@", &displacement(displace))
        .replace("@RUNS@", &runs)
        .replace("@FUNCTIONS@", &functions)
        .replace("@PANIC@", PANIC);
    let mut files = vec![
        (PathBuf::from("Cargo.toml"), manifest),
        (PathBuf::from("build.rs"), BUILD_RS.to_string()),
        (PathBuf::from("memory.x"), MEMORY_X.to_string()),
        (PathBuf::from("src/bin/probe.rs"), probe),
    ];
    for (k, name) in names.iter().enumerate() {
        let alone = ALONE
            .replace("@CRATE@", &krate)
            .replace("@REAL@", real)
            .replace("@CTRL@", name)
            .replace("@PANIC@", PANIC);
        files.push((PathBuf::from(format!("src/bin/alone_{k}.rs")), alone));
    }
    files
}

/// The panic handler both firmwares end with: the run fails (semihosting's exit code).
const PANIC: &str = "#[panic_handler]\nfn panic(_: &core::panic::PanicInfo) -> ! {\n    debug::exit(debug::EXIT_FAILURE);\n    loop {}\n}\n";

const BUILD_RS: &str = r#"//! Puts memory.x where the linker finds it (cortex-m-rt's link.x includes it).
fn main() {
    let out = std::path::PathBuf::from(std::env::var_os("OUT_DIR").expect("OUT_DIR"));
    std::fs::copy("memory.x", out.join("memory.x")).expect("memory.x");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
}
"#;

const MEMORY_X: &str = "/* ARM MPS2 (AN385 Cortex-M3, AN386 Cortex-M4, AN500 Cortex-M7) under QEMU: 4 MB of code SRAM at 0,\n   4 MB of data SRAM at 0x20000000. */\nMEMORY\n{\n  FLASH : ORIGIN = 0x00000000, LENGTH = 4M\n  RAM   : ORIGIN = 0x20000000, LENGTH = 4M\n}\n";

/// A firmware with one controller and nothing else: `new()` and 1,000 steps on measurements the
/// compiler cannot predict, as `examples/qemu --features bare` (bench/mcu's text of one
/// controller).
const ALONE: &str = r#"//! `@CTRL@` alone: `new()` and steps on black-boxed measurements, for its text.
#![no_std]
#![no_main]

use @CRATE@ as plant;
use plant::@CTRL@ as controller;
use cortex_m_rt::entry;
use cortex_m_semihosting::debug;
use ic_runtime::nalgebra::SVector;

fn alone(n: u32) -> f64 {
    let Ok(mut ctrl) = controller::new() else {
        return f64::NAN;
    };
    let mut sum = 0.0f64;
    for k in 0..n {
        let y = core::hint::black_box(SVector::<@REAL@, { plant::N_OUTPUTS }>::zeros());
        let w = core::hint::black_box(SVector::<@REAL@, { plant::N_OUTPUTS }>::zeros());
        let report = ctrl.step(k as @REAL@ * controller::SAMPLE, &y, &w);
        sum += f64::from(report.output.u[0]);
    }
    sum
}

#[entry]
fn main() -> ! {
    let u = alone(core::hint::black_box(1000));
    debug::exit(if u.is_finite() { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
    loop {}
}

@PANIC@"#;

/// The probe: SysTick calibrated on `nop`s, the stack painted, then per controller `new()` and
/// the closed loop against the crate's own model at the design parameters, from the operating
/// point with the first state displaced by 0.01, regulating to `Y_OP`.
const PROBE: &str = r#"//! The probe firmware of `icc budget`: instructions (SysTick under `qemu -icount shift=0`),
//! painted stack and sizes of every controller, reported through semihosting.
#![no_std]
#![no_main]

use core::fmt::Write;

use @CRATE@ as plant;
use @RT@ as rt;
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hio};
use rt::backend::Backend as _;
use ic_runtime::nalgebra::SVector;

struct Out(hio::HostStream);

impl Write for Out {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        self.0.write_all(s.as_bytes()).map_err(|_| core::fmt::Error)
    }
}

macro_rules! ten {
    ($s:expr) => {
        concat!($s, $s, $s, $s, $s, $s, $s, $s, $s, $s)
    };
}

macro_rules! thousand_nops {
    () => {
        ten!(ten!(ten!("nop\n")))
    };
}

/// `n` blocks of 1,000 `nop`s.
#[inline(never)]
fn nops_1000(n: u32) {
    for _ in 0..n {
        // SAFETY: no operands, no effect but time.
        unsafe { core::arch::asm!(thousand_nops!(), options(nomem, nostack)) }
    }
}

/// `n` blocks of 2,000 `nop`s in the same loop: the difference is exactly 1,000 n instructions.
#[inline(never)]
fn nops_2000(n: u32) {
    for _ in 0..n {
        // SAFETY: no operands, no effect but time.
        unsafe { core::arch::asm!(thousand_nops!(), thousand_nops!(), options(nomem, nostack)) }
    }
}

/// Instructions from SysTick (24 bits, on the core clock; calls less than 2²⁴ ticks apart).
struct Clock {
    last: u32,
    ticks: u64,
    per_tick: f64,
}

impl Clock {
    fn now(&mut self) -> u64 {
        let current = cortex_m::peripheral::SYST::get_current();
        self.ticks += u64::from(self.last.wrapping_sub(current) & 0x00ff_ffff);
        self.last = current;
        (self.ticks as f64 * self.per_tick) as u64
    }
}

extern "C" {
    static _stack_start: u32;
    static _stack_end: u32;
}

const PAINT: u32 = 0xdead_beef;

/// Paints the free stack below the current frame; the stack pointer it painted below (the
/// caller's frame is not the controller's use).
#[inline(never)]
fn paint_stack() -> usize {
    let sp = cortex_m::register::msp::read() as usize;
    // SAFETY: the linker's symbols bound the stack; the words lie below the stack pointer
    // (minus a margin), which nothing live occupies.
    unsafe {
        let mut p = core::ptr::addr_of!(_stack_end) as usize;
        while p + 256 < sp {
            core::ptr::write_volatile(p as *mut u32, PAINT);
            p += 4;
        }
    }
    sp
}

/// Bytes of stack used below `top` (what `paint_stack` returned) at the deepest point since.
fn stack_used(top: usize) -> u64 {
    // SAFETY: reads within the painted region only.
    unsafe {
        let (end, start) = (
            core::ptr::addr_of!(_stack_end) as usize,
            core::ptr::addr_of!(_stack_start) as usize,
        );
        let mut p = end;
        while p < start && core::ptr::read_volatile(p as *const u32) == PAINT {
            p += 4;
        }
        top.saturating_sub(p) as u64
    }
}

/// One closed loop: `run K TAG quiet(count sum max) event(count sum max) stack redesigns
/// failures`.
macro_rules! closed_loop {
    ($out:ident, $clock:ident, $k:literal, $tag:literal, $ctrl:ident, $controller:ident) => {{
        let mut ctrl = $ctrl;
        let mut x0 = $controller::X_OP;
        @DISPLACE@
        ctrl.set_state(&x0);
        let no_change = |_: @REAL@, _: &mut plant::Params| {};
        let mut rig = rt::sim::Rig::new(
            plant::f,
            plant::h,
            no_change,
            $controller::DESIGN_PARAMS,
            x0,
            $controller::SAMPLE,
            @SAMPLES@ as @REAL@ * $controller::SAMPLE,
        );
        let w = SVector::from($controller::Y_OP);
        let (mut quiet, mut event) = ((0u64, 0u64, 0u64), (0u64, 0u64, 0u64));
        let top = paint_stack();
        while let Some(t) = rig.tick() {
            let y = rig.read();
            let before = $clock.now();
            let report = ctrl.step(t, &SVector::from(y), &w);
            let cost = $clock.now() - before;
            let b = if report.output.event { &mut event } else { &mut quiet };
            *b = (b.0 + 1, b.1 + cost, b.2.max(cost));
            rig.write(&report.output.u.into());
        }
        let stack = stack_used(top);
        let _ = writeln!(
            $out,
            "run {} {} {} {} {} {} {} {} {stack} {} {}",
            $k, $tag, quiet.0, quiet.1, quiet.2, event.0, event.1, event.2,
            ctrl.redesigns, ctrl.redesign_failures
        );
    }};
}

/// Controller K's budget: `new K instructions stack N bytes N`, its loop, and the loop with
/// `redesign spread` when it redesigns at events.
macro_rules! budget {
    ($out:ident, $clock:ident, $k:literal, $name:ident) => {{
        use plant::$name as controller;
        let top = paint_stack();
        let start = $clock.now();
        let designed = controller::new();
        let cost_new = $clock.now() - start;
        let stack_new = stack_used(top);
        match designed {
            Ok(ctrl) => {
                let _ = writeln!(
                    $out,
                    "new {} {cost_new} stack {stack_new} bytes {}",
                    $k,
                    core::mem::size_of::<controller::Controller>()
                );
                let fresh = ctrl;
                closed_loop!($out, $clock, $k, "at_once", fresh, controller);
                if ctrl.can_spread() {
                    let mut spread = ctrl;
                    spread.policy = rt::adaptive::Policy::Spread;
                    closed_loop!($out, $clock, $k, "spread", spread, controller);
                }
            }
            Err(_) => {
                let _ = writeln!($out, "new {} failed", $k);
            }
        }
    }};
}

@FUNCTIONS@
#[entry]
fn main() -> ! {
    let Some(mut p) = cortex_m::Peripherals::take() else {
        debug::exit(debug::EXIT_FAILURE);
        loop {}
    };
    p.SYST.set_clock_source(cortex_m::peripheral::syst::SystClkSource::Core);
    p.SYST.set_reload(0x00ff_ffff);
    p.SYST.clear_current();
    p.SYST.enable_counter();
    let mut clock = Clock { last: cortex_m::peripheral::SYST::get_current(), ticks: 0, per_tick: 1.0 };
    let n = core::hint::black_box(100);
    let t0 = clock.now();
    nops_1000(n);
    let t1 = clock.now();
    nops_2000(n);
    let ticks = (clock.now() - t1).saturating_sub(t1 - t0).max(1);
    clock.per_tick = 100_000.0 / ticks as f64;
    let Ok(stream) = hio::hstdout() else {
        debug::exit(debug::EXIT_FAILURE);
        loop {}
    };
    let mut out = Out(stream);
    let clock = &mut clock;
    let out = &mut out;
@RUNS@    debug::exit(debug::EXIT_SUCCESS);
    loop {}
}

@PANIC@"#;
