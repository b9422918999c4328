//! `icc build --example firmware`: a starting point for a bare-metal firmware around the
//! generated crate, so that a user does not write the vector table, the linker setup and the
//! sample-period interrupt by hand. It is a template: the user edits the core clock, the memory
//! map and the two functions that read the sensors and drive the actuators.

use std::path::PathBuf;

use crate::ir;

/// The files of `firmware/` (relative to the generated crate's root) for controller `c` of
/// `plant`, in crate `package`, which computes in `sp`; `runtime` is where `ic-runtime`'s
/// source is, as the firmware's `Cargo.toml` should name it (`None`: a placeholder the user
/// fills in).
pub fn files(
    plant: &ir::Plant,
    c: &ir::Controller,
    package: &str,
    runtime: Option<&str>,
    sp: super::scalar::Spelling,
) -> Vec<(PathBuf, String)> {
    let krate = package.replace('-', "_");
    let patch = match runtime {
        Some(dir) => format!("[patch.crates-io]\nic-runtime = {{ path = {dir:?} }}\n"),
        None => "# ic-runtime is not on crates.io: point this at icc's runtime/ directory.\n# [patch.crates-io]\n# ic-runtime = { path = \"/path/to/icc/runtime\" }\n".to_string(),
    };
    let cargo = format!(
        "# A firmware starting point for `{package}`, written by `icc build --example firmware`:\n\
         # edit it freely (icc rewrites it only when asked to again).\n\
         [package]\nname = \"{package}-firmware\"\nversion = \"0.1.0\"\nedition = \"2021\"\npublish = false\n\n\
         [dependencies]\n{package} = {{ path = \"..\" }}\ncortex-m = \"0.7\"\ncortex-m-rt = \"0.7\"\n\n\
         {patch}\n\
         [profile.release]\nopt-level = 3\nlto = true\ncodegen-units = 1\ndebug = true\npanic = \"abort\"\n\n\
         [profile.dev]\npanic = \"abort\"\n\n\
         # Its own workspace: built for the target on its own.\n[workspace]\n"
    );
    let config = "# Build for a Cortex-M4F/M7 with an FPU (change the target for another core: thumbv6m-none-eabi\n# for an M0, thumbv8m.main-none-eabihf for an M33), linked by cortex-m-rt's link.x and memory.x.\n[build]\ntarget = \"thumbv7em-none-eabihf\"\n\n[target.'cfg(all(target_arch = \"arm\", target_os = \"none\"))']\nrustflags = [\"-C\", \"link-arg=-Tlink.x\"]\n".to_string();
    let memory = "/* The memory map of the board: EDIT to your part's datasheet (here an STM32F4-class part:\n   512 KB of flash at 0x08000000, 128 KB of RAM at 0x20000000). */\nMEMORY\n{\n  FLASH : ORIGIN = 0x08000000, LENGTH = 512K\n  RAM : ORIGIN = 0x20000000, LENGTH = 128K\n}\n".to_string();
    let main = format!(
        r#"//! Controller `{ctrl}` of plant `{plant}` on a Cortex-M: SysTick interrupts once per sample
//! period ({sample} s); each interrupt reads the outputs, steps the controller and drives the
//! inputs. EDIT `CORE_HZ`, `read_outputs` and `write_inputs` for your board; everything else is
//! the wiring (vector table and reset by cortex-m-rt, the controller in a critical-section cell).
#![no_std]
#![no_main]

use core::cell::RefCell;

use cortex_m::interrupt::Mutex;
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::{{entry, exception}};
use {krate} as g;
use g::{module} as ctrl;

/// The core clock SysTick counts, Hz: EDIT to your board's.
const CORE_HZ: {real} = 168e6;

/// The controller, once `main` has made it.
static CONTROLLER: Mutex<RefCell<Option<ctrl::Controller>>> = Mutex::new(RefCell::new(None));

/// EDIT: the measured outputs ({outputs}), absolute, SI units, in the plant's order.
fn read_outputs() -> [{real}; g::N_OUTPUTS] {{
    ctrl::Y_OP
}}

/// EDIT: drive the inputs ({inputs}), SI units (the model's input, before any actuator map).
fn write_inputs(u: &[{real}; g::N_INPUTS]) {{
    let _ = u;
}}

/// The reference: the operating point's output (EDIT for a setpoint that moves).
fn reference(_t: {real}) -> [{real}; g::N_OUTPUTS] {{
    ctrl::Y_OP
}}

#[entry]
fn main() -> ! {{
    let Some(mut core) = cortex_m::Peripherals::take() else {{
        loop {{
            cortex_m::asm::wfi();
        }}
    }};
    // The design was done offline by icc: `new` assembles it (no design at start-up).
    let Ok(controller) = ctrl::new() else {{
        loop {{
            cortex_m::asm::wfi();
        }}
    }};
    cortex_m::interrupt::free(|cs| CONTROLLER.borrow(cs).replace(Some(controller)));
    let reload = (CORE_HZ * ctrl::SAMPLE) as u32;
    core.SYST.set_clock_source(SystClkSource::Core);
    core.SYST.set_reload(reload.saturating_sub(1).min(0x00ff_ffff));
    core.SYST.clear_current();
    core.SYST.enable_interrupt();
    core.SYST.enable_counter();
    loop {{
        cortex_m::asm::wfi();
    }}
}}

#[exception]
fn SysTick() {{
    static mut T: {real} = 0.0;
    let (y, w) = (read_outputs(), reference(*T));
    cortex_m::interrupt::free(|cs| {{
        if let Some(c) = CONTROLLER.borrow(cs).borrow_mut().as_mut() {{
            let u = c.step_array(*T, &y, &w);
            // A non-finite command is never applied: the safe output instead.
            let safe = u.iter().all(|v| v.is_finite());
            write_inputs(if safe {{ &u }} else {{ &ctrl::SAFE_OUTPUT }});
        }}
    }});
    *T += ctrl::SAMPLE;
}}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {{
    // EDIT: put the actuators in a safe state here.
    loop {{
        cortex_m::asm::wfi();
    }}
}}
"#,
        real = sp.name(),
        ctrl = c.name,
        plant = plant.name,
        sample = c.sample,
        module = crate::names::ident(&c.name),
        outputs = plant.outputs.join(", "),
        inputs = plant.inputs.join(", "),
    );
    vec![
        (PathBuf::from("firmware/Cargo.toml"), cargo),
        (PathBuf::from("firmware/.cargo/config.toml"), config),
        (PathBuf::from("firmware/memory.x"), memory),
        (PathBuf::from("firmware/src/main.rs"), main),
    ]
}
