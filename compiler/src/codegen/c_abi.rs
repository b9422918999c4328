//! The C ABI of a generated crate (`icc build --c-abi`): a sibling crate `capi/` that builds the
//! controllers as a `staticlib` with `extern "C"` functions, and the header `include/<crate>.h`;
//! or one `capi/` for several models' crates ([`library`]), which carries `core` once.
//!
//! No allocation: each controller has one static instance, initialised by `<prefix>_init`
//! (not reentrant: one context, e.g. the timer interrupt, calls it), and as many more as
//! contexts the caller provides (`<prefix>_init_in`). Arrays are
//! doubles in SI units; every function returns a status code (0, or a negative `ICC_E_*`). The
//! codes and the static storage do not depend on the model: they are `ic_runtime::capi`.

use std::path::PathBuf;

use proc_macro2::{Ident, TokenStream};
use quote::{format_ident, quote};

use super::items::crate_name;
use crate::ir::{self, Model};
use crate::names::ident;

/// The C name prefix of controller `c` of `plant`: `icc_<plant>_<controller>`.
fn prefix(plant: &ir::Plant, c: &ir::Controller) -> String {
    format!("icc_{}_{}", plant.name, c.name)
}

/// The files of the C ABI, relative to the generated crate's root: `capi/Cargo.toml`,
/// `capi/src/lib.rs` and `include/<crate>.h`.
pub fn files(
    model: &Model,
    plant_idx: ir::PlantId,
    package: &str,
    banner: &str,
) -> Result<Vec<(PathBuf, String)>, String> {
    let part = Part {
        model,
        plant: plant_idx,
        package,
        path: "..",
    };
    library(&[part], &format!("{package}-capi"), banner)
}

/// One model's share of a C library: its plant, its crate's package and the path from `capi/`
/// to that crate.
pub struct Part<'a> {
    /// The model.
    pub model: &'a Model,
    /// The plant whose controllers the library exports.
    pub plant: ir::PlantId,
    /// The generated crate's package name.
    pub package: &'a str,
    /// The crate's directory, relative to `capi/`.
    pub path: &'a str,
}

/// The C symbols a plant defines beside its controllers' ([`crate::names::c_symbols`]): its
/// report type, its size macros, its header's guard and its module in the library.
pub fn plant_symbols(plant: &ir::Plant) -> Vec<String> {
    let up = plant.name.to_uppercase();
    let mut out = vec![
        format!("icc_{}_report", plant.name),
        format!("icc_{}", plant.name),
        format!("{}_H", crate_name(plant).to_uppercase()),
    ];
    out.extend(["N_STATES", "N_INPUTS", "N_OUTPUTS"].map(|m| format!("ICC_{up}_{m}")));
    out
}

/// The static library `capi` (Cargo package `capi_package`) exporting the controllers of every
/// part, and one header per part: `capi/Cargo.toml`, `capi/src/lib.rs`, `include/<crate>.h`.
/// One library carries `core` and the panic handler once, so several models link into one
/// firmware image.
pub fn library(
    parts: &[Part],
    capi_package: &str,
    banner: &str,
) -> Result<Vec<(PathBuf, String)>, String> {
    let lib_name = capi_package.replace('-', "_");
    let modules = parts.iter().map(module);
    let lib = quote! {
        //! The C ABI: one static instance per controller; see the headers.
        #![no_std]
        #![allow(non_camel_case_types, clippy::missing_safety_doc)]

        /// Unreachable: `tests/no_panic` proves that no API function can panic. Halts.
        #[cfg(not(test))]
        #[panic_handler]
        fn panic(_: &core::panic::PanicInfo) -> ! {
            loop {}
        }

        /// Never called (the library is built with `panic = "abort"`): satisfies the reference
        /// that a hosted target's precompiled `core` makes to the unwinder's personality.
        #[cfg(not(target_os = "none"))]
        #[no_mangle]
        pub extern "C" fn rust_eh_personality() {}

        #(#modules)*
    };
    let file: syn::File = syn::parse2(super::unsuffixed(lib))
        .map_err(|e| format!("internal error: the C ABI does not parse: {e}"))?;
    let lib_rs = format!("// {banner}\n{}", prettyplease::unparse(&file));
    let dependencies: String = parts
        .iter()
        .map(|p| format!("{} = {{ path = \"{}\" }}\n", p.package, p.path))
        .collect();
    let headers: Vec<String> = parts
        .iter()
        .map(|p| format!("include/{}.h", crate_name(&p.model.plants[p.plant])))
        .collect();
    let packages: Vec<&str> = parts.iter().map(|p| p.package).collect();
    let cargo = format!(
        "# {banner}\n[package]\nname = \"{capi_package}\"\nversion = \"0.1.0\"\nedition = \"2021\"\npublish = false\ndescription = \"C ABI of {}: a static library and {}\"\n\n[lib]\nname = \"{lib_name}\"\ncrate-type = [\"staticlib\"]\n\n[dependencies]\n{dependencies}\n[profile.dev]\npanic = \"abort\"\n\n[profile.release]\npanic = \"abort\"\nlto = true\ncodegen-units = 1\n\n# Its own workspace: built on its own, wherever the crate is.\n[workspace]\n",
        packages.join(", "),
        headers.join(", "),
    );
    let mut out = vec![
        (PathBuf::from("capi/Cargo.toml"), cargo),
        (PathBuf::from("capi/src/lib.rs"), lib_rs),
    ];
    for (part, path) in parts.iter().zip(headers) {
        out.push((
            PathBuf::from(path),
            header(part.model, part.plant, &format!("lib{lib_name}.a"), banner),
        ));
    }
    Ok(out)
}

/// The module of one part in the library: the plant's report type and its controllers'
/// functions, on its crate (`g`).
fn module(part: &Part) -> TokenStream {
    let plant = &part.model.plants[part.plant];
    let krate = format_ident!("{}", part.package.replace('-', "_"));
    let name = format_ident!("icc_{}", plant.name);
    let report = format_ident!("icc_{}_report", plant.name);
    let fns = part
        .model
        .controllers
        .iter()
        .filter(|c| c.plant == part.plant)
        .map(|c| controller_fns(plant, c, &report));
    let report_struct = report_struct(&report);
    let doc = format!(
        " The controllers of plant `{}` (`{}`).",
        plant.name, part.package
    );
    quote! {
        #[doc = #doc]
        pub mod #name {
            use #krate as g;
            use g::ic_runtime;
            use core::ffi::c_void;
            use ic_runtime::capi::{context_align, context_size, error_code, instance, place, status_code, Slot, ICC_E_NON_FINITE, ICC_E_NOT_INITIALISED, ICC_E_NULL, ICC_OK};
            use ic_runtime::nalgebra::SVector;

            #report_struct

            #(#fns)*
        }
    }
}

/// The C-layout report of one step.
fn report_struct(report: &Ident) -> TokenStream {
    let report_doc = format!(" What one step did (`{}` in C).", report);
    quote! {
    #[doc = #report_doc]
    #[repr(C)]
    pub struct #report {
        /// Time since the last event, s.
        pub open_loop_interval: f64,
        /// 1 if an event happened at this sample.
        pub event: i32,
        /// The estimator's status: 0 ok, 1 measurement rejected, 2 covariance repaired, 3 numeric failure.
        pub estimator: i32,
        /// 1 if the design was redone at this sample.
        pub redesigned: i32,
        /// 1 if a redesign was attempted and failed (the previous design was kept).
        pub redesign_failed: i32,
        /// 1 if a reference entry was not finite (the last finite one was used).
        pub reference_rejected: i32,
    }
    }
}

/// A controller's static instance and its `_init`, `_reset`, `_step` and accessors, and the
/// same on a context the caller provides (`_context_size`, `_context_align`, `_init_in`,
/// `_step_in`, `_state_in`, `_parameters_in`): as many instances as contexts.
fn controller_fns(plant: &ir::Plant, c: &ir::Controller, report: &Ident) -> TokenStream {
    let module = ident(&c.name);
    let p = prefix(plant, c);
    // Every symbol below is one of names::c_symbols (the check refuses two controllers whose
    // symbols collide; a test compares the emitted ABI with that list).
    let slot = format_ident!("SLOT_{}", c.name.to_uppercase());
    let [init, reset, step, init_in, step_in, size, align, step_on] = [
        "init",
        "reset",
        "step",
        "init_in",
        "step_in",
        "context_size",
        "context_align",
        "step_on",
    ]
    .map(|f| format_ident!("{p}_{f}"));
    let accessors = accessor_fns(&p, &slot, &module);
    let context = context_fns(&module, [&size, &align, &init_in]);
    let sample = sample_fns(&module, report, [&step_in, &step_on]);
    let doc = format!(
        " Controller `{}`: see `{}::{}`.",
        c.name,
        crate_name(plant),
        c.name
    );
    quote! {
        #[doc = #doc]
        static #slot: Slot<g::#module::Controller> = Slot::new();

        /// Assembles the controller from the design icc computed offline at its design
        /// parameters (nothing is designed at start-up) and makes it the current instance
        /// (also the reset): 0, or the error code.
        #[no_mangle]
        pub extern "C" fn #init() -> i32 {
            match g::#module::new() {
                // SAFETY: one context calls this API (documented in the header).
                Ok(ctrl) => unsafe { #slot.put(ctrl) },
                Err(e) => error_code(e),
            }
        }

        /// Resets the controller to its start-up state (the same design as `_init`).
        #[no_mangle]
        pub extern "C" fn #reset() -> i32 {
            #init()
        }

        #context

        /// One sample: `y` and `w` (N_OUTPUTS doubles each) in, `u` (N_INPUTS) out;
        /// `report` may be NULL. On a non-finite command, `u` is the safe output.
        ///
        /// # Safety
        /// `y`, `w` point to N_OUTPUTS doubles, `u` to N_INPUTS, `report` to a report or NULL.
        #[no_mangle]
        pub unsafe extern "C" fn #step(t: f64, y: *const f64, w: *const f64, u: *mut f64, report: *mut #report) -> i32 {
            let Some(ctrl) = #slot.get() else { return ICC_E_NOT_INITIALISED };
            #step_on(ctrl, t, y, w, u, report)
        }

        #sample
        #accessors
    }
}

/// `_context_size`, `_context_align` and `_init_in` of controller `module`.
fn context_fns(module: &Ident, [size, align, init_in]: [&Ident; 3]) -> TokenStream {
    quote! {
        /// Bytes of a context for one more instance of this controller (`_init_in`).
        #[no_mangle]
        pub extern "C" fn #size() -> usize {
            context_size::<g::#module::Controller>()
        }

        /// The alignment a context needs.
        #[no_mangle]
        pub extern "C" fn #align() -> usize {
            context_align::<g::#module::Controller>()
        }

        /// Assembles the controller as `_init` does, into the caller's context `ctx`
        /// (`_context_size` bytes aligned to `_context_align`; also the reset).
        ///
        /// # Safety
        /// `ctx` is NULL or points to such memory, used by no other call at the same time.
        #[no_mangle]
        pub unsafe extern "C" fn #init_in(ctx: *mut c_void) -> i32 {
            match g::#module::new() {
                // SAFETY: the caller's guarantee.
                Ok(ctrl) => unsafe { place(ctx, ctrl) },
                Err(e) => error_code(e),
            }
        }

    }
}

/// `_step_in` and the sample both `_step` and `_step_in` run (`_step_on`).
fn sample_fns(module: &Ident, report: &Ident, [step_in, step_on]: [&Ident; 2]) -> TokenStream {
    quote! {
        /// `_step` on the instance in the context `ctx` (`_init_in`).
        ///
        /// # Safety
        /// As `_step`; `ctx` is NULL or a context of this controller, used by no other call at
        /// the same time (zeroed or initialised memory: a context never initialised is refused).
        #[no_mangle]
        pub unsafe extern "C" fn #step_in(ctx: *mut c_void, t: f64, y: *const f64, w: *const f64, u: *mut f64, report: *mut #report) -> i32 {
            if ctx.is_null() {
                return ICC_E_NULL;
            }
            let Some(ctrl) = instance::<g::#module::Controller>(ctx) else { return ICC_E_NOT_INITIALISED };
            #step_on(ctrl, t, y, w, u, report)
        }

        /// The sample of `_step` and `_step_in`.
        unsafe fn #step_on(ctrl: &mut g::#module::Controller, t: f64, y: *const f64, w: *const f64, u: *mut f64, report: *mut #report) -> i32 {
            if y.is_null() || w.is_null() || u.is_null() {
                return ICC_E_NULL;
            }
            let y = SVector::<f64, { g::N_OUTPUTS }>::from_fn(|i, _| y.add(i).read());
            let w = SVector::<f64, { g::N_OUTPUTS }>::from_fn(|i, _| w.add(i).read());
            let r = ctrl.step(t, &y, &w);
            let finite = r.output.u.iter().all(|v| v.is_finite());
            for j in 0..g::N_INPUTS {
                let v = if finite { r.output.u[j] } else { g::#module::SAFE_OUTPUT[j] };
                u.add(j).write(v);
            }
            if !report.is_null() {
                report.write(#report {
                    open_loop_interval: r.output.open_loop_interval,
                    event: i32::from(r.output.event),
                    estimator: status_code(r.estimator),
                    redesigned: i32::from(r.redesigned),
                    redesign_failed: i32::from(r.redesign_failed),
                    reference_rejected: i32::from(r.reference_rejected),
                });
            }
            if finite { ICC_OK } else { ICC_E_NON_FINITE }
        }
    }
}

/// `_set_state`, `_state` and `_parameters` of the controller in `slot`, and `_state_in` and
/// `_parameters_in` of one in a context.
fn accessor_fns(p: &str, slot: &Ident, module: &Ident) -> TokenStream {
    let [set_state, state, parameters, state_in, parameters_in, state_on, parameters_on] = [
        "set_state",
        "state",
        "parameters",
        "state_in",
        "parameters_in",
        "state_on",
        "parameters_on",
    ]
    .map(|f| format_ident!("{p}_{f}"));
    let operating = operating_point_fn(p, slot);
    let params = parameter_fns(slot, module, [&parameters, &parameters_in, &parameters_on]);
    quote! {
        #operating
        /// Sets the plant-state estimate (N_STATES doubles): the initial estimate.
        ///
        /// # Safety
        /// `x` points to N_STATES doubles.
        #[no_mangle]
        pub unsafe extern "C" fn #set_state(x: *const f64) -> i32 {
            let Some(ctrl) = #slot.get() else { return ICC_E_NOT_INITIALISED };
            if x.is_null() {
                return ICC_E_NULL;
            }
            let x: [f64; g::N_STATES] = core::array::from_fn(|i| x.add(i).read());
            if !x.iter().all(|v| v.is_finite()) {
                return ICC_E_NON_FINITE;
            }
            ctrl.set_state(&x);
            ICC_OK
        }

        /// Writes the plant-state estimate (N_STATES doubles) to `x`.
        ///
        /// # Safety
        /// `x` points to room for N_STATES doubles.
        #[no_mangle]
        pub unsafe extern "C" fn #state(x: *mut f64) -> i32 {
            let Some(ctrl) = #slot.get() else { return ICC_E_NOT_INITIALISED };
            #state_on(ctrl, x)
        }

        /// `_state` of the instance in the context `ctx`.
        ///
        /// # Safety
        /// As `_state` and `_step_in`.
        #[no_mangle]
        pub unsafe extern "C" fn #state_in(ctx: *mut c_void, x: *mut f64) -> i32 {
            let Some(ctrl) = instance::<g::#module::Controller>(ctx) else { return ICC_E_NOT_INITIALISED };
            #state_on(ctrl, x)
        }

        unsafe fn #state_on(ctrl: &g::#module::Controller, x: *mut f64) -> i32 {
            if x.is_null() {
                return ICC_E_NULL;
            }
            for (i, v) in ctrl.state().iter().enumerate() {
                x.add(i).write(*v);
            }
            ICC_OK
        }

        #params
    }
}

/// `_parameters`, `_parameters_in` and the reading both run (`_parameters_on`).
fn parameter_fns(
    slot: &Ident,
    module: &Ident,
    [parameters, parameters_in, parameters_on]: [&Ident; 3],
) -> TokenStream {
    quote! {
        /// Writes up to `capacity` parameter estimates to `theta`; returns how many the
        /// controller has (0 without joint estimation), or an error code.
        ///
        /// # Safety
        /// `theta` points to room for `capacity` doubles (or is NULL with capacity 0).
        #[no_mangle]
        pub unsafe extern "C" fn #parameters(theta: *mut f64, capacity: usize) -> i32 {
            let Some(ctrl) = #slot.get() else { return ICC_E_NOT_INITIALISED };
            #parameters_on(ctrl, theta, capacity)
        }

        /// `_parameters` of the instance in the context `ctx`.
        ///
        /// # Safety
        /// As `_parameters` and `_step_in`.
        #[no_mangle]
        pub unsafe extern "C" fn #parameters_in(ctx: *mut c_void, theta: *mut f64, capacity: usize) -> i32 {
            let Some(ctrl) = instance::<g::#module::Controller>(ctx) else { return ICC_E_NOT_INITIALISED };
            #parameters_on(ctrl, theta, capacity)
        }

        unsafe fn #parameters_on(ctrl: &g::#module::Controller, theta: *mut f64, capacity: usize) -> i32 {
            let est = ctrl.parameter_estimates();
            if theta.is_null() && capacity > 0 {
                return ICC_E_NULL;
            }
            for (i, v) in est.iter().take(capacity).enumerate() {
                theta.add(i).write(*v);
            }
            est.len() as i32
        }
    }
}

/// `_operating_point` of the controller in `slot`.
fn operating_point_fn(p: &str, slot: &Ident) -> TokenStream {
    let operating = format_ident!("{p}_operating_point");
    quote! {
        /// Writes the operating point in force (absolute): x_eq (N_STATES doubles), u_eq
        /// (N_INPUTS) and y_eq (N_OUTPUTS), the reference that regulates to it. A redesign at
        /// an event moves it with the estimated parameters.
        ///
        /// # Safety
        /// `x`, `u`, `y` point to room for N_STATES, N_INPUTS and N_OUTPUTS doubles.
        #[no_mangle]
        pub unsafe extern "C" fn #operating(x: *mut f64, u: *mut f64, y: *mut f64) -> i32 {
            let Some(ctrl) = #slot.get() else { return ICC_E_NOT_INITIALISED };
            if x.is_null() || u.is_null() || y.is_null() {
                return ICC_E_NULL;
            }
            let op = ctrl.op;
            for (i, v) in op.x.iter().enumerate() {
                x.add(i).write(*v);
            }
            for (j, v) in op.u.iter().enumerate() {
                u.add(j).write(*v);
            }
            for (i, v) in op.y.iter().enumerate() {
                y.add(i).write(*v);
            }
            ICC_OK
        }
    }
}

/// The C header.
fn header(model: &Model, plant_idx: ir::PlantId, library: &str, banner: &str) -> String {
    let plant = &model.plants[plant_idx];
    let controllers = model.controllers.iter().filter(|c| c.plant == plant_idx);
    let name = crate_name(plant);
    let guard = format!("{}_H", name.to_uppercase());
    let up = plant.name.to_uppercase();
    let mut h = format!(
        "/* {banner} */\n/*\n * C interface of the controllers of plant `{p}`, generated by icc.\n *\n * Link capi's static library (cargo build --release --manifest-path capi/Cargo.toml\n * gives target/release/{library}) and libm. Each controller has one static\n * instance: call <prefix>_init() once (it assembles the controller from icc's offline design; <prefix>_reset() starts over),\n * then <prefix>_step() once per sample period from one context (not reentrant); the _in\n * functions keep as many more instances as contexts the caller provides.\n * All arrays are doubles in SI units; every function returns ICC_OK (0) or an ICC_E_* code.\n */\n#ifndef {guard}\n#define {guard}\n\n#include <stddef.h>\n#include <stdint.h>\n\n#ifdef __cplusplus\nextern \"C\" {{\n#endif\n\n#ifndef ICC_OK\n",
        p = plant.name
    );
    for (code, value, doc) in ic_runtime::capi::CODES {
        h.push_str(&format!("/* {doc} */\n#define {code} ({value})\n"));
    }
    h.push_str("#endif\n\n");
    let list = |names: &[String]| names.join(", ");
    h.push_str(&format!(
        "/* States: {}. */\n#define ICC_{up}_N_STATES {}\n/* Inputs (u): {}. */\n#define ICC_{up}_N_INPUTS {}\n/* Outputs (y, and the reference w): {}. */\n#define ICC_{up}_N_OUTPUTS {}\n\n",
        list(&plant.states),
        plant.states.len(),
        list(&plant.inputs),
        plant.inputs.len(),
        list(&plant.outputs),
        plant.outputs.len()
    ));
    h.push_str(&format!(
        "/* What one step did. */\ntypedef struct {{\n    double open_loop_interval; /* time since the last event, s */\n    int32_t event;             /* 1 if an event happened at this sample */\n    int32_t estimator;         /* 0 ok, 1 measurement rejected, 2 covariance repaired, 3 numeric failure */\n    int32_t redesigned;        /* 1 if the design was redone at this sample */\n    int32_t redesign_failed;   /* 1 if a redesign failed (the previous design was kept) */\n    int32_t reference_rejected; /* 1 if a reference entry was not finite (the last finite one was used) */\n}} icc_{}_report;\n\n",
        plant.name
    ));
    for c in controllers {
        let p = prefix(plant, c);
        let cu = format!("{}_{}", up, c.name.to_uppercase());
        let n_est = c.estimator.as_ref().map_or(0, |e| e.estimated.len());
        h.push_str(&format!(
            "/* ---- controller `{}` ---- */\n#define ICC_{cu}_SAMPLE {:?} /* s: call _step at this period */\n#define ICC_{cu}_N_PARAMETERS {n_est} /* jointly estimated parameters */\n/* Assembles the controller from the design icc computed offline at its design parameters\n   (nothing is designed at start-up): ICC_OK or the error. */\nint32_t {p}_init(void);\n/* Back to the start-up state. */\nint32_t {p}_reset(void);\n/* One sample at time t (s): y and w (N_OUTPUTS doubles) in, u (N_INPUTS) out, all absolute\n   (w = y_eq of _operating_point regulates to the operating point); report may be NULL.\n   ICC_E_NON_FINITE: u holds the safe output. */\nint32_t {p}_step(double t, const double *y, const double *w, double *u, icc_{}_report *report);\n/* Sets the plant-state estimate (N_STATES doubles): the initial estimate. */\nint32_t {p}_set_state(const double *x);\n/* Writes the plant-state estimate (N_STATES doubles). */\nint32_t {p}_state(double *x);\n/* Writes up to capacity parameter estimates; returns how many there are (or an error). */\nint32_t {p}_parameters(double *theta, size_t capacity);\n/* Writes the operating point in force: x_eq (N_STATES doubles), u_eq (N_INPUTS), y_eq\n   (N_OUTPUTS). A redesign moves it with the estimated parameters. */\nint32_t {p}_operating_point(double *x, double *u, double *y);\n/* The same controller in memory the caller provides, as many instances as contexts (each used\n   from one context at a time): a context is _context_size() bytes aligned to\n   _context_align(); _init_in assembles the controller there (and resets it); the _in\n   functions act on it as their static namesakes do. A context never initialised (zeroed\n   memory) is refused with ICC_E_NOT_INITIALISED, a NULL or misaligned one with ICC_E_NULL. */\nsize_t {p}_context_size(void);\nsize_t {p}_context_align(void);\nint32_t {p}_init_in(void *ctx);\nint32_t {p}_step_in(void *ctx, double t, const double *y, const double *w, double *u, icc_{}_report *report);\nint32_t {p}_state_in(void *ctx, double *x);\nint32_t {p}_parameters_in(void *ctx, double *theta, size_t capacity);\n\n",
            c.name,
            c.sample,
            plant.name,
            plant.name,
        ));
    }
    h.push_str(&format!(
        "#ifdef __cplusplus\n}}\n#endif\n\n#endif /* {guard} */\n"
    ));
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::names::c_symbols;

    /// The C ABI defines per controller exactly the symbols `names::c_symbols` lists (which
    /// the check keeps distinct between controllers), and nothing else per controller.
    #[test]
    fn the_emitted_symbols_are_the_checked_ones() {
        let (_, model) = crate::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../models/tank.icm"
        )));
        let model = model.expect("tank checks");
        let files = files(&model, ir::PlantId(0), "icc-gen-tank", "test").expect("the C ABI");
        let text: String = files.iter().map(|(_, t)| t.as_str()).collect();
        let plant = &model.plants[0].name;
        let mut expected: Vec<String> = model
            .controllers
            .iter()
            .flat_map(|c| c_symbols(plant, &c.name))
            .collect();
        expected.sort();
        // Per-controller symbols in the emitted text: `icc_tank_<c>_…(`, `ICC_TANK_<C>_…`, `SLOT_…`.
        let mut found: Vec<String> = Vec::new();
        for word in text.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_')) {
            let per_controller = model.controllers.iter().any(|c| {
                let (f, m) = (
                    format!("icc_{plant}_{}_", c.name),
                    format!("ICC_{}_{}_", plant.to_uppercase(), c.name.to_uppercase()),
                );
                word.starts_with(&f)
                    || word.starts_with(&m)
                    || word == format!("SLOT_{}", c.name.to_uppercase())
            });
            if per_controller && !found.iter().any(|w| w == word) {
                found.push(word.to_string());
            }
        }
        found.sort();
        assert_eq!(found, expected);
    }
}
