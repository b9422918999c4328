//! `icc sim`: a scenario runs as a small generated host program that links the model's
//! generated crate and the runtime's simulated rig, so what is simulated is exactly the code that
//! would run on the target. The program writes the traces; this module then computes the summary
//! metrics and draws the plots.

use std::path::{Path, PathBuf};

use proc_macro2::TokenStream;
use quote::{format_ident, quote};

use crate::codegen::{number, relative_path};
use crate::derive::Derived;
use crate::ir::{self, ChangeOp, Model, ParamReading, Scenario, Signal};

/// What a run produced.
#[derive(Debug)]
pub struct Outcome {
    /// Trace files written, one per controller.
    pub traces: Vec<PathBuf>,
    /// Scenario features that were declared but are not simulated yet.
    pub ignored: Vec<String>,
}

fn signal(s: &Signal) -> TokenStream {
    match s {
        Signal::Constant(v) => number(*v),
        Signal::Step { before, after, at } => {
            let (b, a, at) = (number(*before), number(*after), number(*at));
            quote!(if t < #at { #b } else { #a })
        }
        Signal::Square { low, high, period } => {
            let (l, h, p) = (number(*low), number(*high), number(*period));
            quote!(if (t / #p).fract() < 0.5 { #l } else { #h })
        }
        Signal::Sine {
            amplitude,
            frequency,
        } => {
            let (a, f) = (number(*amplitude), number(*frequency));
            quote!(#a * (std::f64::consts::TAU * #f * t).sin())
        }
        Signal::Noise { sigma } => {
            let s = number(*sigma);
            quote!(#s * disturbance_rng.gaussian())
        }
    }
}

/// The trace's columns; with `truth`, the true parameters (which only a simulation knows).
fn csv_header(model: &Model, sc: &Scenario, c: &ir::Controller, truth: bool) -> String {
    let p = &model.plants[c.plant];
    let mut cols = vec!["t".to_string()];
    cols.extend(p.outputs.iter().map(|o| format!("ref.{o}")));
    cols.extend(p.outputs.iter().map(|o| format!("y.{o}")));
    cols.extend(p.outputs.iter().map(|o| format!("ym.{o}")));
    cols.extend(p.inputs.iter().map(|u| format!("u.{u}")));
    cols.extend(p.states.iter().map(|s| format!("xhat.{s}")));
    let est: Vec<usize> = c
        .estimator
        .as_ref()
        .map(|e| e.estimated.clone())
        .unwrap_or_default();
    cols.extend(est.iter().map(|&i| format!("phat.{}", p.params[i].name)));
    if truth {
        cols.extend(
            tracked_params(sc, c)
                .iter()
                .map(|&i| format!("p.{}", p.params[i].name)),
        );
    }
    cols.extend(
        [
            "event",
            "open_loop_interval",
            "redesign",
            "redesign_failed",
            "compute_ns",
        ]
        .map(String::from),
    );
    cols.join(",")
}

/// True parameters written to the trace: the estimated ones and the scheduled ones.
fn tracked_params(sc: &Scenario, c: &ir::Controller) -> Vec<usize> {
    let mut v: Vec<usize> = c
        .estimator
        .as_ref()
        .map(|e| e.estimated.clone())
        .unwrap_or_default();
    v.extend(sc.changes.iter().map(|ch| ch.param));
    v.sort_unstable();
    v.dedup();
    v
}

/// The pieces of a runner that simulate a scenario's true plant.
struct PlantParts {
    /// Statements that make `rig` (period `sample`, an `f64` in scope) and what it needs: the
    /// seed, noise generators, parameter schedule, pull and play cells.
    setup: TokenStream,
    /// Statements that turn the command `u` (in the model's input units) into what the plant
    /// receives at time `t`: disturbances, pulses, actuator noise and saturation.
    apply: TokenStream,
    /// Statements after the rig was written (which pulls act over the coming sample).
    after: TokenStream,
}

/// The runner's actuator helpers: `physical` (what the actuator takes for the command u at state
/// x), `from_physical` (the command that gives a physical command, after actuator noise and the
/// limit) and `limit` (the physical limit). Without an actuator map all three are the identity.
fn actuator_fns(p: &ir::Plant) -> TokenStream {
    let sig = quote!(x: &[f64; g::N_STATES], v: &[f64; g::N_INPUTS], p: &g::Params);
    match &p.actuator {
        Some(act) => {
            let j = act.input;
            let clamp = if act.limit.is_some() {
                quote!(let (lo, hi) = g::ACTUATOR_LIMIT; v.clamp(lo, hi))
            } else {
                quote!(v)
            };
            quote! {
                /// What the actuator takes for the command `v` at state `x`.
                fn physical(#sig) -> [f64; g::N_INPUTS] {
                    let mut out = *v;
                    out[#j] = g::actuator(x, v, p)[0];
                    out
                }
                /// The actuator's limit on a physical command.
                fn limit(v: &[f64; g::N_INPUTS]) -> [f64; g::N_INPUTS] {
                    let mut out = *v;
                    out[#j] = { let v = out[#j]; #clamp };
                    out
                }
                /// The command that gives the physical command `v` (plus `noise`, then limited)
                /// at state `x`: the map is affine in its input, so it is inverted at `x`.
                fn from_physical(#sig, noise: f64) -> [f64; g::N_INPUTS] {
                    let mut u = *v;
                    let (mut zero, mut one) = (*v, *v);
                    zero[#j] = 0.0;
                    one[#j] = 1.0;
                    let (v0, v1) = (g::actuator(x, &zero, p)[0], g::actuator(x, &one, p)[0]);
                    let gain = v1 - v0;
                    let target = limit(&{ let mut w = *v; w[#j] += noise; w })[#j];
                    if gain != 0.0 && target.is_finite() {
                        u[#j] = (target - v0) / gain;
                    }
                    u
                }
            }
        }
        None => quote! {
            fn physical(_x: &[f64; g::N_STATES], v: &[f64; g::N_INPUTS], _p: &g::Params) -> [f64; g::N_INPUTS] { *v }
            fn limit(v: &[f64; g::N_INPUTS]) -> [f64; g::N_INPUTS] { *v }
            fn from_physical(_x: &[f64; g::N_STATES], v: &[f64; g::N_INPUTS], _p: &g::Params, _noise: f64) -> [f64; g::N_INPUTS] { *v }
        },
    }
}

fn plant_parts(model: &Derived, sc: &Scenario, plant: usize) -> PlantParts {
    let p = &model.plants[plant];
    let true_params = {
        let vals = sc.params.iter().map(|&v| number(v));
        quote!(g::Params::from_array(&[#(#vals),*]))
    };
    let x0 = sc.initial.iter().map(|&v| number(v));
    let changes = sc.changes.iter().map(|ch| {
        let (t, i, v) = (number(ch.time), ch.param, number(ch.value));
        let apply = match ch.op {
            ChangeOp::Set => quote!(a[#i] = #v),
            ChangeOp::Scale => quote!(a[#i] *= #v),
            ChangeOp::Add => quote!(a[#i] += #v),
        };
        quote!((#t, |a: &mut [f64; g::N_PARAMS]| #apply))
    });
    let n_changes = sc.changes.len();
    let (input_noise, output_noise, actuator_noise, seed) = (
        // One σ per channel; a channel the scenario gives none (a synthesized `icc run`
        // scenario) is noise free.
        (0..p.inputs.len()).map(|i| number(sc.noise.input.get(i).copied().unwrap_or(0.0))),
        (0..p.outputs.len()).map(|i| number(sc.noise.output.get(i).copied().unwrap_or(0.0))),
        number(sc.noise.actuator),
        sc.noise.seed,
    );
    let duration = number(sc.duration);
    let disturb = sc.disturbances.iter().map(|(j, s)| {
        let e = signal(s);
        quote!(u[#j] += #e;)
    });
    let pulses = sc.pulses.iter().map(|pl| {
        let (j, v, from, to) = (
            pl.input,
            number(pl.value),
            number(pl.from),
            number(pl.from + pl.duration),
        );
        quote!(if t >= #from && t < #to { u[#j] += #v; })
    });
    let mut dynamics = model.graph_of(plant);
    // RK4 is stable for |λ h| below about 2.8: the sub-steps are chosen from the spectral radius
    // of A at the scenario's true parameters (twice it, for schedules and margin), so a stiff
    // but stable plant stays stable in simulation.
    let rho = {
        let lin = crate::design::linearize(p, &mut dynamics, &sc.params);
        let n = p.states.len();
        let a = nalgebra::DMatrix::from_fn(n, n, |i, j| lin.a[i][j]);
        crate::design::linalg::eigenvalues(&a).map_or(0.0, |ev| {
            ev.iter().fold(0.0f64, |r, &(re, im)| r.max(re.hypot(im)))
        })
    };
    let rho = number(2.0 * rho);
    let max_substeps = MAX_SUBSTEPS;
    let f_plain = if dynamics.f.is_some() {
        quote!(g::f(x, u, p))
    } else {
        quote!(g::f(x, u, p).unwrap_or([f64::NAN; g::N_STATES]))
    };
    // Coulomb friction the controller does not know: τ_f = −F·tanh(q̇/ε) on the joint (ε =
    // 1 mrad/s smooths the sign so that RK4 stays accurate), entering as M(q)⁻¹ τ_f.
    let k = dynamics.mechanical.as_ref().map_or(0, |m| m.n);
    // A pull (a force at a point of a chain link) enters as Jᵀ F (virtual work), while active.
    let pull_terms: Vec<TokenStream> = match &p.kind {
        ir::PlantKind::Chain(chain) => sc
            .pulls
            .iter()
            .enumerate()
            .map(|(n_pull, pl)| {
                let mut graph = crate::sym::Graph::new();
                let tau = crate::mechanics::point_force_torques(
                    &mut graph, chain, pl.link, pl.point, pl.force,
                );
                let leaf = |v: crate::sym::Var| match v {
                    crate::sym::Var::Coord(i) => {
                        let i = i as usize;
                        quote!(x[#i])
                    }
                    crate::sym::Var::Param(j) => crate::codegen::param_leaf(p, j),
                    _ => quote!(0.0),
                };
                let (lets, exprs) = crate::codegen::block(&graph, &tau, &leaf);
                quote!(if pulls[#n_pull].get() {
                    #(#lets)*
                    let add: [f64; #k] = [#(#exprs),*];
                    for i in 0..#k { tau[i] += add[i]; }
                })
            })
            .collect(),
        _ => Vec::new(),
    };
    let n_pulls = pull_terms.len();
    // Joint limits as stiff end stops (1000 N·m/rad, damped while pressing in): the TUlip knee is
    // "locked via software while allowing small rotations" (§4.4.2); the controller is not told.
    let stops: Vec<TokenStream> = match &p.kind {
        ir::PlantKind::Chain(chain) => chain
            .joints
            .iter()
            .enumerate()
            .filter_map(|(i, j)| {
                let (lo, hi) = j.limit?;
                let (lo, hi) = (number(lo), number(hi));
                Some(quote! {
                    if x[#i] > #hi {
                        tau[#i] -= 1000.0 * (x[#i] - #hi) + 50.0 * x[#k + #i].max(0.0);
                    } else if x[#i] < #lo {
                        tau[#i] += 1000.0 * (#lo - x[#i]) - 50.0 * x[#k + #i].min(0.0);
                    }
                })
            })
            .collect(),
        _ => Vec::new(),
    };
    let pull_windows = sc.pulls.iter().enumerate().map(|(n_pull, pl)| {
        let (from, to) = (number(pl.from), number(pl.from + pl.duration));
        quote!(pulls[#n_pull].set(t >= #from && t < #to);)
    });
    let f_call = if (sc.friction.is_empty() && pull_terms.is_empty() && stops.is_empty()) || k == 0
    {
        f_plain
    } else {
        let terms = sc.friction.iter().map(|&(i, v)| {
            let v = number(v);
            quote!(tau[#i] = -#v * (x[#k + #i] / 1e-3).tanh();)
        });
        quote!({
            let mut dx = #f_plain;
            let mut tau = [0.0; #k];
            #(#terms)*
            #(#pull_terms)*
            #(#stops)*
            let m = g::mass_matrix(x, u, p);
            let mm = nalgebra::SMatrix::<f64, #k, #k>::from_fn(|i, j| m[i][j]);
            if let Some(acc) = mm.lu().solve(&nalgebra::SVector::<f64, #k>::from(tau)) {
                for i in 0..#k {
                    dx[#k + i] += acc[i];
                }
            }
            dx
        })
    };
    // Backlash as play between a joint and its sensor: the measured angle stays put until the
    // joint has moved half the width past it (a geared joint read on its motor side).
    let plays = sc.backlash.iter().map(|&(i, w)| {
        let half = number(w / 2.0);
        quote!({
            let mut q = play[#i].get();
            if x[#i] - q > #half { q = x[#i] - #half; }
            if q - x[#i] > #half { q = x[#i] + #half; }
            play[#i].set(q);
            xm[#i] = q;
        })
    });
    let n_coords = k.max(1);
    let h_call = quote!({
        let mut xm = *x;
        #(#plays)*
        g::h(&xm, u, p)
    });
    let setup = quote! {
        let seed: u64 = ic_host::setting(&ic_host::settings::SEED).map_or(#seed, |s| s as u64);
        let actuator_noise = ic_host::setting(&ic_host::settings::ACTUATOR_NOISE).unwrap_or(#actuator_noise);
        let changes: [(f64, fn(&mut [f64; g::N_PARAMS])); #n_changes] = [#(#changes),*];
        let mut next_change = 0;
        let schedule = move |t: f64, p: &mut g::Params| {
            let mut a = p.to_array();
            while next_change < changes.len() && t >= changes[next_change].0 - 1e-12 {
                (changes[next_change].1)(&mut a);
                next_change += 1;
            }
            *p = g::Params::from_array(&a);
        };
        let x0: [f64; g::N_STATES] = [#(#x0),*];
        let play: [std::cell::Cell<f64>; #n_coords] = std::array::from_fn(|i| std::cell::Cell::new(x0[i]));
        // Whether each pull acts over the coming sample.
        let pulls: [std::cell::Cell<bool>; #n_pulls] = std::array::from_fn(|_| std::cell::Cell::new(false));
        let mut rig = ic_runtime::sim::Rig::new(
            |x: &[f64; g::N_STATES], u: &[f64; g::N_INPUTS], p: &g::Params| #f_call,
            |x: &[f64; g::N_STATES], u: &[f64; g::N_INPUTS], p: &g::Params| #h_call,
            schedule,
            #true_params,
            x0,
            sample,
            #duration,
        );
        rig.substeps = ((sample * #rho / 2.0).ceil() as usize).clamp(10, #max_substeps);
        // A swept noise level is one σ for every channel.
        rig.input_noise = ic_host::setting(&ic_host::settings::INPUT_NOISE).map_or([#(#input_noise),*], |s| [s; g::N_INPUTS]);
        rig.output_noise = ic_host::setting(&ic_host::settings::OUTPUT_NOISE).map_or([#(#output_noise),*], |s| [s; g::N_OUTPUTS]);
        rig.rng = ic_runtime::sim::Rng::new(seed);
        let mut disturbance_rng = ic_runtime::sim::Rng::new(seed ^ 0xD157);
        let mut actuator_rng = ic_runtime::sim::Rng::new(seed ^ 0xAC7);
    };
    // The actuator's saturation (e.g. ±10 V for (5.13)) limits the torque the plant receives;
    // actuator noise (`noise actuator σ`) is added to that physical command before the limit.
    let apply = quote! {
        let mut u = u;
        #(#disturb)*
        #(#pulses)*
        let noise = if actuator_noise > 0.0 { actuator_noise * actuator_rng.gaussian() } else { 0.0 };
        let u = from_physical(&rig.x, &physical(&rig.x, &u, &rig.params), &rig.params, noise);
    };
    PlantParts {
        setup,
        apply,
        after: quote!(#(#pull_windows)*),
    }
}

/// Statements that design controller `c` into `ctrl` (exiting with a message if the design
/// fails) and apply the sweep settings.
fn controller_setup(c: &ir::Controller, sc: &Scenario) -> TokenStream {
    let module = crate::codegen::names::ident(&c.name);
    let cname = c.name.as_str();
    let adapt_from = number(sc.adapt_from);
    quote! {
        let mut ctrl = match g::#module::new() {
            Ok(c) => c,
            Err(e) => {
                eprintln!("controller {}: the design failed: {e}", #cname);
                std::process::exit(1);
            }
        };
        ctrl.adapt_from = #adapt_from;
        // Sweep settings (`icc sweep`): trigger and hold of an intermittent law; a
        // continuous law has neither, so they do not apply to it.
        let (q, dmin, pole, horizon) = (ic_host::setting(&ic_host::settings::Q), ic_host::setting(&ic_host::settings::MIN_INTERVAL), ic_host::setting(&ic_host::settings::POLE), ic_host::setting(&ic_host::settings::HORIZON));
        if q.is_some() || dmin.is_some() || pole.is_some() || horizon.is_some() {
            match ctrl.retune(q, dmin, (pole, horizon)) {
                Ok(()) | Err(ic_runtime::Error::BadDimensions) => {}
                Err(e) => {
                    eprintln!("controller {}: the sweep settings failed: {e}", #cname);
                    std::process::exit(1);
                }
            }
        }
        // A factor on the estimator's process noise Q (`process_noise_scale`).
        if let Some(s) = ic_host::setting(&ic_host::settings::PROCESS_NOISE_SCALE) {
            if !(s > 0.0 && s.is_finite()) {
                eprintln!("process_noise_scale {s}: must be positive");
                std::process::exit(1);
            }
            ctrl.filter.q *= s;
        }
    }
}

/// Statements that write one trace row (`t`, `r`, `y`, `ym`, `command`, `report`, `ns` in
/// scope; with `truth`, the true parameters from `rig`).
fn trace_row(model: &Model, sc: &Scenario, c: &ir::Controller, truth: bool) -> TokenStream {
    let n = model.plants[c.plant].states.len();
    let phat = c.estimator.iter().flat_map(|e| {
        e.estimated.iter().enumerate().map(move |(k, &pi)| {
            let idx = n + k;
            let scale = if e.reading == ParamReading::Factor {
                c.params[pi]
            } else {
                1.0
            };
            let s = number(scale);
            quote!(row.push(ctrl.filter.x[#idx] * #s);)
        })
    });
    let ptrue: Vec<TokenStream> = if truth {
        tracked_params(sc, c)
            .iter()
            .map(|&i| quote!(row.push(rig.params.to_array()[#i]);))
            .collect()
    } else {
        Vec::new()
    };
    quote! {
        row.clear();
        row.push(t);
        row.extend_from_slice(&r);
        row.extend_from_slice(&y);
        row.extend_from_slice(&ym);
        row.extend_from_slice(&command);
        row.extend((0..g::N_STATES).map(|i| ctrl.filter.x[i]));
        #(#phat)*
        #(#ptrue)*
        row.push(if report.output.event { 1.0 } else { 0.0 });
        row.push(report.output.open_loop_interval);
        row.push(if report.redesigned { 1.0 } else { 0.0 });
        row.push(if report.redesign_failed { 1.0 } else { 0.0 });
        row.push(ns);
        let text: Vec<String> = row.iter().map(|v| format!("{v}")).collect();
        writeln!(w, "{}", text.join(","))?;
    }
}

/// The simulation of controller `ci` in scenario `sc`, writing `file`.
fn controller_fn(model: &Derived, sc: &Scenario, ci: usize, file: &str) -> TokenStream {
    let c = &model.controllers[ci];
    let module = crate::codegen::names::ident(&c.name);
    let cname = c.name.as_str();
    let fname = format_ident!("run_{}", c.name);
    let header = csv_header(model, sc, c, true);
    let refs = sc.references.iter().map(signal);
    let duration = number(sc.duration);
    let PlantParts {
        setup,
        apply,
        after,
    } = plant_parts(model, sc, c.plant);
    let controller = controller_setup(c, sc);
    let row = trace_row(model, sc, c, true);
    quote! {
        fn #fname(out: &std::path::Path) -> std::io::Result<()> {
            #controller
            let sample = g::#module::SAMPLE;
            #setup
            let mut w = std::io::BufWriter::new(std::fs::File::create(out.join(#file))?);
            writeln!(w, "{}", #header)?;
            let mut row: Vec<f64> = Vec::new();

            let mut progress = ic_host::Progress::new(#cname, #duration);
            while let Some(t) = rig.tick() {
                progress.at(t);
                let ym = rig.read();
                let y = g::h(&rig.x, &rig.u, &rig.params);
                let r: [f64; g::N_OUTPUTS] = [#(#refs),*];
                let start = std::time::Instant::now();
                let report = ctrl.step(t, &nalgebra::SVector::from(ym), &nalgebra::SVector::from(r));
                let ns = start.elapsed().as_nanos() as f64;
                let u: [f64; g::N_INPUTS] = report.output.u.into();
                let command = u;
                #apply
                // The controller's output is already the command the plant receives: the laws
                // emulate the loop's delay t_d (and compensate it with their predictor).
                rig.write(&u);
                #after
                #row
                if let Some(i) = rig.x.iter().position(|v| !v.is_finite()) {
                    w.flush()?;
                    return Err(std::io::Error::other(format!(
                        "controller `{}`: the simulated plant went non-finite at t = {t:.6} s (state `{}` = {}); the loop is unstable or the plant too stiff for {} RK4 sub-steps per sample",
                        #cname, g::STATE_NAMES[i], rig.x[i], rig.substeps
                    )));
                }
            }
            w.flush()
        }
    }
}

/// Controller `ci` against a device link in real time (`icc run`): writes `trace.csv` (the
/// measurement stands in for the true output, which a rig does not send) and `loop.json`.
fn link_controller_fn(model: &Model, sc: &Scenario, ci: usize) -> TokenStream {
    let c = &model.controllers[ci];
    let module = crate::codegen::names::ident(&c.name);
    let fname = format_ident!("link_{}", c.name);
    let header = csv_header(model, sc, c, false);
    let refs = sc.references.iter().map(signal);
    let controller = controller_setup(c, sc);
    let row = trace_row(model, sc, c, false);
    quote! {
        fn #fname<L: ic_runtime::link::Link>(link: L, out: &std::path::Path, duration: f64) -> std::io::Result<()> {
            let make = || {
                #controller
                ctrl
            };
            let mut ctrl = make();
            // After the data has been stale this long, the controller's state estimate (predicted
            // open loop all the while, its covariance growing with the unstable dynamics) and
            // its law's memory are worthless: it restarts from its start-up design and initial
            // estimate, keeping its parameter estimates, when the data returns.
            let reset_after = ic_host::setting(&ic_host::settings::RESET_AFTER).unwrap_or(0.1);
            let mut stale_from: Option<f64> = None;
            let mut resets = 0u64;
            // References may be noise signals.
            let mut disturbance_rng = ic_runtime::sim::Rng::new(0xD157);
            let sample = std::time::Duration::from_secs_f64(g::#module::SAMPLE);
            // The safe output is a zero physical command (0 V on a motor).
            let mut backend = ic_runtime::link::LinkBackend::<L, { g::N_INPUTS }, { g::N_OUTPUTS }>::new(
                link, sample, std::time::Duration::from_secs_f64(duration), [0.0; g::N_INPUTS],
            );
            let mut w = std::io::BufWriter::new(std::fs::File::create(out.join("trace.csv"))?);
            writeln!(w, "{}", #header)?;
            let mut row: Vec<f64> = Vec::new();
            while let Some(t) = backend.tick() {
                let ym = backend.read();
                let r: [f64; g::N_OUTPUTS] = [#(#refs),*];
                // Until the first measurement the controller does not run: the safe output goes
                // out (and tells the rig where this controller is).
                if backend.last().is_none() {
                    backend.write(&[0.0; g::N_INPUTS]);
                    continue;
                }
                if backend.stale() {
                    stale_from.get_or_insert(t);
                } else if let Some(since) = stale_from.take() {
                    if t - since > reset_after {
                        let kept = ctrl.filter.x;
                        ctrl = make();
                        for i in g::N_STATES..kept.len() {
                            if kept[i].is_finite() {
                                ctrl.filter.x[i] = kept[i];
                            }
                        }
                        resets += 1;
                    }
                }
                let start = std::time::Instant::now();
                let report = ctrl.step(t, &nalgebra::SVector::from(ym), &nalgebra::SVector::from(r));
                let ns = start.elapsed().as_nanos() as f64;
                let command: [f64; g::N_INPUTS] = report.output.u.into();
                // What the rig's actuator takes, at the estimated state, within its limit.
                let xh: [f64; g::N_STATES] = std::array::from_fn(|i| ctrl.filter.x[i]);
                backend.write(&limit(&physical(&xh, &command, &g::#module::DESIGN_PARAMS)));
                // The trace starts with the first measurement; `y` holds the newest one (the
                // rig's output as far as anyone here knows), `ym` what the controller was given
                // (NaN while the data is stale).
                let Some(y) = backend.last() else { continue };
                #row
            }
            w.flush()?;
            ic_host::write_loop(&out.join("loop.json"), &backend.stats, &backend.link_stats(), Some(resets))
        }
    }
}

/// The plant of scenario `sc` served behind a device link in real time (`icc serve-plant`); it
/// starts when the first command arrives and writes `plant.csv` and `plant_loop.json`.
fn serve_fn(model: &Derived, sc: &Scenario) -> TokenStream {
    let c = &model.controllers[sc.controllers[0]];
    let p = &model.plants[c.plant];
    let module = crate::codegen::names::ident(&c.name);
    let PlantParts {
        setup,
        apply,
        after,
    } = plant_parts(model, sc, c.plant);
    let outputs = p.outputs.iter().map(|o| format!("y.{o}"));
    let inputs = p.inputs.iter().map(|u| format!("u.{u}"));
    let header = std::iter::once("t".to_string())
        .chain(outputs)
        .chain(inputs)
        .chain(["stale".to_string()])
        .collect::<Vec<_>>()
        .join(",");
    quote! {
        fn serve<L: ic_runtime::link::Link>(link: L, out: &std::path::Path, duration: f64) -> std::io::Result<()> {
            let sample = g::#module::SAMPLE;
            #setup
            rig.end = duration;
            let mut server = ic_runtime::link::Server::<L, { g::N_INPUTS }>::new(
                link, std::time::Duration::from_secs_f64(sample), [0.0; g::N_INPUTS],
            );
            // Like a rig whose model is started with its controller: the plant waits (`wait`
            // seconds at most, default 60) for the first command.
            let y0 = g::h(&rig.x, &rig.u, &rig.params);
            eprintln!("plant ready; waiting for a controller");
            let patience = std::time::Duration::try_from_secs_f64(ic_host::setting(&ic_host::settings::WAIT).unwrap_or(60.0)).unwrap_or(std::time::Duration::from_secs(60));
            let waiting = std::time::Instant::now();
            while server.link.stale() {
                server.exchange(&y0);
                if waiting.elapsed() > patience {
                    eprintln!("error: no controller came within {patience:?}");
                    std::process::exit(1);
                }
            }
            eprintln!("controller connected; running {duration} s");
            server.stats = Default::default();
            // Faults are timed from here (`--outage 100ms@5s`: 5 s into the run).
            server.link.restart_fault_clock();
            let mut w = std::io::BufWriter::new(std::fs::File::create(out.join("plant.csv"))?);
            writeln!(w, "{}", #header)?;
            while let Some(t) = rig.tick() {
                let ym = rig.read();
                let y = g::h(&rig.x, &rig.u, &rig.params);
                let v = server.exchange(&ym);
                let stale = server.link.stale();
                let u = from_physical(&rig.x, &v, &rig.params, 0.0);
                #apply
                rig.write(&u);
                #after
                let text: Vec<String> = std::iter::once(t).chain(y).chain(rig.u).chain([if stale { 1.0 } else { 0.0 }]).map(|v| format!("{v}")).collect();
                writeln!(w, "{}", text.join(","))?;
            }
            server.link.close();
            w.flush()?;
            ic_host::write_loop(&out.join("plant_loop.json"), &server.stats, &server.link.stats(), None)
        }
    }
}

/// The runner's `main.rs`.
pub fn runner_source(model: &Derived, sc: &Scenario, package: &str) -> Result<String, String> {
    let krate = format_ident!("{}", package.replace('-', "_"));
    let several = sc.controllers.len() > 1;
    let mut fns = Vec::new();
    let mut calls = Vec::new();
    let mut links = Vec::new();
    for &ci in &sc.controllers {
        let name = &model.controllers[ci].name;
        let file = if several {
            format!("trace.{name}.csv")
        } else {
            "trace.csv".to_string()
        };
        fns.push(controller_fn(model, sc, ci, &file));
        let f = format_ident!("run_{}", name);
        calls.push(quote!(if let Err(e) = #f(out) {
            eprintln!("error: {e}");
            std::process::exit(1);
        }));
        if model.controllers[ci].estimator.is_some() {
            fns.push(link_controller_fn(model, sc, ci));
            let f = format_ident!("link_{}", name);
            links.push(quote!(#name => #f(link, out, duration).map(|()| true),));
        }
    }
    let plant = &model.plants[model.controllers[sc.controllers[0]].plant];
    let actuator = actuator_fns(plant);
    let serve = serve_fn(model, sc);
    let tokens = quote! {
        //! Generated by icc; runs one scenario and writes its traces (`icc sim`), serves its plant
        //! behind a device link (`icc serve-plant`), or runs one of its controllers against one
        //! (`icc run`).
        // Generated per scenario: not every scenario uses every piece.
        #![allow(unused_mut, unused_variables, unused_parens)]
        use std::io::Write;
        use ic_runtime::backend::Backend;
        use ic_runtime::link::Link;
        use #krate as g;
        #actuator
        #(#fns)*
        #serve
        /// The scenario's controllers and plant, for [`ic_host::main`].
        struct Scenario;
        impl ic_host::Runner for Scenario {
            const OUTPUTS: usize = g::N_OUTPUTS;
            const INPUTS: usize = g::N_INPUTS;
            fn simulate(&self, out: &std::path::Path) -> std::io::Result<()> {
                #(#calls)*
                Ok(())
            }
            fn serve<L: Link>(&self, link: L, out: &std::path::Path, duration: f64) -> std::io::Result<()> {
                serve(link, out, duration)
            }
            fn run<L: Link>(&self, name: &str, link: L, out: &std::path::Path, duration: f64) -> std::io::Result<bool> {
                match name {
                    #(#links)*
                    _ => Ok(false),
                }
            }
        }
        fn main() -> std::io::Result<()> {
            ic_host::main(Scenario)
        }
    };
    let file: syn::File = syn::parse2(tokens)
        .map_err(|e| format!("internal error: the runner does not parse: {e}"))?;
    Ok(prettyplease::unparse(&file))
}

/// What the simulator was asked for but does not model, as warnings.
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
fn content_hash<'a>(texts: impl Iterator<Item = &'a str>) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for t in texts {
        for b in t.bytes().chain([0xff]) {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

/// The source tree icc was built from (its runtime is compiled into every runner).
fn icc_root() -> PathBuf {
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
    model: &Derived,
    scenario: &Scenario,
    source: &Path,
    quiet: bool,
) -> Result<PathBuf, String> {
    let plant = &model.plants[model.controllers[scenario.controllers[0]].plant];
    // The runner links its own copy of the generated crate, so a simulation never rewrites the
    // checked-in `generated/` tree. Its directory and package are named by the hash of what is
    // generated, so runs of different models that share plant and scenario names never build
    // or run each other's runner; runs of the same model share one.
    let runtime = icc_root().join("runtime");
    let scratch = scratch_dir();
    // Scratch crates are never moved: the runtime is named by its absolute path.
    let options = crate::codegen::Options {
        runtime_path: Some(runtime.to_string_lossy().into_owned()),
        c_abi: false,
    };
    let generated = crate::codegen::generate(model, source, &options)?;
    let main_rs = runner_source(model, scenario, &generated.package)?;
    let key = content_hash(
        generated
            .files
            .iter()
            .map(|(_, t)| t.as_str())
            .chain([main_rs.as_str()]),
    );
    let runner = scratch.join(format!("{}-{}-{key:016x}", plant.name, scenario.name));
    let gen_dir = runner.join("model");
    std::fs::create_dir_all(runner.join("src"))
        .map_err(|e| format!("cannot create {}: {e}", runner.display()))?;
    std::fs::create_dir_all(&gen_dir)
        .map_err(|e| format!("cannot create {}: {e}", gen_dir.display()))?;
    crate::codegen::write(&generated, &gen_dir)
        .map_err(|e| format!("cannot write {}: {e}", gen_dir.display()))?;
    // Each runner has its own package (and so binary) name: runners share one target directory
    // (their dependencies build once) and may build concurrently.
    let package = format!(
        "icc-sim-{}-{}-{:08x}",
        plant.name,
        scenario.name,
        key & 0xffff_ffff
    )
    .replace('_', "-");
    let cargo = format!(
        "[package]\nname = \"{package}\"\nversion = \"0.0.0\"\nedition = \"2021\"\npublish = false\n\n[dependencies]\nic-runtime = {{ path = \"{}\", features = [\"std\"] }}\nic-host = {{ path = \"{}\" }}\n{} = {{ path = \"{}\" }}\nnalgebra = {{ version = \"0.33\", default-features = false, features = [\"libm\"] }}\n\n[profile.release]\nopt-level = 3\n\n[workspace]\n",
        relative_path(&runner, &runtime),
        relative_path(&runner, &icc_root().join("host")),
        generated.package,
        relative_path(&runner, &gen_dir)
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
        &runner,
    )
    .map_err(|e| format!("cannot write the runner: {e}"))?;
    // Pin the runner's dependencies to the versions icc itself was built and tested with.
    if let Ok(lock) = std::fs::read_to_string(icc_root().join("Cargo.lock")) {
        if std::fs::read_to_string(runner.join("Cargo.lock")).is_err() {
            let _ = std::fs::write(runner.join("Cargo.lock"), lock);
        }
    }
    if !quiet {
        eprintln!(
            "building the runner of scenario `{}` ({} controller(s))…",
            scenario.name,
            scenario.controllers.len()
        );
    }
    let target = scratch.join("target");
    let mut cmd =
        std::process::Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    cmd.args(["build", "-q", "--release", "--manifest-path"])
        .arg(runner.join("Cargo.toml"))
        .env("CARGO_TARGET_DIR", &target);
    let result = cmd.output().map_err(|e| format!("cannot run cargo: {e}"))?;
    if !result.status.success() {
        return Err(format!(
            "building the simulation failed:\n{}",
            String::from_utf8_lossy(&result.stderr)
        ));
    }
    let exe = format!("{package}{}", std::env::consts::EXE_SUFFIX);
    // Copy, then rename into place: another icc may be running the previous copy (overwriting
    // a running executable fails with "text file busy"; replacing its directory entry does not).
    let binary = runner.join(&exe);
    let staging = runner.join(format!("{exe}.{}", std::process::id()));
    std::fs::copy(target.join("release").join(&exe), &staging)
        .and_then(|_| std::fs::rename(&staging, &binary))
        .map_err(|e| format!("cannot copy the runner: {e}"))?;
    Ok(binary)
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
        let status = cmd
            .env("ICC_SIM_PROGRESS", "1")
            .status()
            .map_err(|e| format!("cannot run {}: {e}", binary.display()))?;
        if !status.success() {
            return Err("the simulation failed (see the messages above)".into());
        }
    } else {
        let result = cmd
            .output()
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
    model: &Derived,
    scenario: &Scenario,
    source: &Path,
    out: &Path,
    quiet: bool,
) -> Result<Outcome, String> {
    let binary = build_runner(model, scenario, source, quiet)?;
    execute(&binary, out, &Default::default(), !quiet)?;
    Ok(Outcome {
        traces: trace_paths(model, scenario, out),
        ignored: unmodelled(model, scenario),
    })
}

/// A trace read back: column names and rows.
pub struct Trace {
    /// Column names.
    pub columns: Vec<String>,
    /// Rows of numbers.
    pub rows: Vec<Vec<f64>>,
}

impl Trace {
    /// Reads a trace CSV.
    pub fn read(path: &Path) -> Result<Trace, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut lines = text.lines();
        let columns: Vec<String> = lines
            .next()
            .unwrap_or_default()
            .split(',')
            .map(String::from)
            .collect();
        let rows = lines
            .map(|l| {
                l.split(',')
                    .map(|v| v.parse().unwrap_or(f64::NAN))
                    .collect()
            })
            .collect();
        Ok(Trace { columns, rows })
    }

    /// An output's true value and its reference, `y.<o>` and `ref.<o>` (empty if absent).
    pub fn output(&self, o: &str) -> (Vec<f64>, Vec<f64>) {
        (
            self.col(&format!("y.{o}")).unwrap_or_default(),
            self.col(&format!("ref.{o}")).unwrap_or_default(),
        )
    }

    /// A column by name.
    pub fn col(&self, name: &str) -> Option<Vec<f64>> {
        let i = self.columns.iter().position(|c| c == name)?;
        Some(
            self.rows
                .iter()
                .map(|r| r.get(i).copied().unwrap_or(f64::NAN))
                .collect(),
        )
    }
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for x in v {
        s += x * x;
        n += 1;
    }
    if n == 0 {
        f64::NAN
    } else {
        (s / n as f64).sqrt()
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The summary of one controller's trace (the `summary.json` contract of DESIGN.md).
pub fn summarize(model: &Model, sc: &Scenario, ci: usize, trace: &Trace) -> serde_json::Value {
    use serde_json::json;
    let c = &model.controllers[ci];
    let p = &model.plants[c.plant];
    let t = trace.col("t").unwrap_or_default();
    let within = |from: f64, to: f64| -> Vec<usize> {
        (0..t.len())
            .filter(|&i| t[i] >= from && t[i] < to)
            .collect()
    };
    let all: Vec<usize> = (0..t.len()).collect();
    // Each output's (name, y, reference), read from the trace once.
    let outputs: Vec<(&String, Vec<f64>, Vec<f64>)> = p
        .outputs
        .iter()
        .map(|o| {
            let (y, r) = trace.output(o);
            (o, y, r)
        })
        .collect();
    let output_rms = |idx: &[usize]| -> serde_json::Map<String, serde_json::Value> {
        outputs
            .iter()
            .map(|(o, y, r)| (o.to_string(), json!(rms(idx.iter().map(|&i| y[i] - r[i])))))
            .collect()
    };
    let param_rms = |idx: &[usize]| -> serde_json::Map<String, serde_json::Value> {
        c.estimator
            .iter()
            .flat_map(|e| e.estimated.iter())
            .filter_map(|&pi| {
                let name = &p.params[pi].name;
                let (est, truth) = (
                    trace.col(&format!("phat.{name}"))?,
                    trace.col(&format!("p.{name}"))?,
                );
                Some((
                    name.clone(),
                    json!(rms(idx.iter().map(|&i| truth[i] - est[i]))),
                ))
            })
            .collect()
    };
    // Per output over a window: the mean (4.18), and the mean and variance of |y − w| ((4.20),
    // (4.21)), the thesis' steady-state measures for the TUlip experiments.
    let output_stats = |idx: &[usize]| -> serde_json::Map<String, serde_json::Value> {
        outputs
            .iter()
            .map(|(o, y, r)| {
                let m = idx.len() as f64;
                let mean = idx.iter().map(|&i| y[i]).sum::<f64>() / m;
                let e: Vec<f64> = idx.iter().map(|&i| (y[i] - r[i]).abs()).collect();
                let e_w = e.iter().sum::<f64>() / m;
                let var = e.iter().map(|v| (v - e_w) * (v - e_w)).sum::<f64>() / (m - 1.0);
                (
                    o.to_string(),
                    json!({"mean": mean, "mean_abs_error": e_w, "var_abs_error": var}),
                )
            })
            .collect()
    };
    let windows: serde_json::Map<String, serde_json::Value> = sc
        .windows
        .iter()
        .map(|w| {
            let idx = within(w.from, w.to);
            (
                w.name.clone(),
                json!({"rms": output_rms(&idx), "rms_param": param_rms(&idx), "outputs": output_stats(&idx)}),
            )
        })
        .collect();
    // The joint-angle shift (4.19) from the first window to the second.
    let shift: serde_json::Map<String, serde_json::Value> = match sc.windows.as_slice() {
        [a, b, ..] => p
            .outputs
            .iter()
            .map(|o| {
                let m = |w: &str| {
                    windows[w]["outputs"][o]["mean"]
                        .as_f64()
                        .unwrap_or(f64::NAN)
                };
                (o.clone(), json!(m(&b.name) - m(&a.name)))
            })
            .collect(),
        _ => serde_json::Map::new(),
    };
    let events = trace.col("event").unwrap_or_default();
    let event_times: Vec<f64> = (0..t.len())
        .filter(|&i| events[i] > 0.5)
        .map(|i| t[i])
        .collect();
    let intervals: Vec<f64> = event_times.windows(2).map(|w| w[1] - w[0]).collect();
    let h = c.sample;
    let energy: f64 = p
        .inputs
        .iter()
        .map(|u| {
            trace
                .col(&format!("u.{u}"))
                .unwrap_or_default()
                .iter()
                .map(|v| v * v * h)
                .sum::<f64>()
        })
        .sum();
    let ns = trace.col("compute_ns").unwrap_or_default();
    let max_abs_error: serde_json::Map<String, serde_json::Value> = outputs
        .iter()
        .map(|(o, y, r)| {
            let m = y
                .iter()
                .zip(r)
                .map(|(a, b)| (a - b).abs())
                .fold(
                    0.0f64,
                    |m, e| if e.is_nan() { f64::INFINITY } else { m.max(e) },
                );
            (o.to_string(), json!(m))
        })
        .collect();
    // After the start and after each scheduled change: how long each estimate takes to come
    // within 5 % of the true value and stay there for a second (or until the next change).
    let mut epochs: Vec<f64> = std::iter::once(0.0)
        .chain(sc.changes.iter().map(|ch| ch.time))
        .collect();
    epochs.sort_by(f64::total_cmp);
    epochs.dedup();
    let convergence: serde_json::Map<String, serde_json::Value> = c
        .estimator
        .iter()
        .flat_map(|e| e.estimated.iter())
        .filter_map(|&pi| {
            let name = &p.params[pi].name;
            let est = trace.col(&format!("phat.{name}"))?;
            let truth = trace.col(&format!("p.{name}"))?;
            let list: Vec<serde_json::Value> = epochs
                .iter()
                .enumerate()
                .map(|(k, &from)| {
                    let until = epochs.get(k + 1).copied().unwrap_or(f64::INFINITY);
                    let close = |i: usize| (est[i] - truth[i]).abs() <= 0.05 * truth[i].abs();
                    let idx: Vec<usize> = (0..t.len()).filter(|&i| t[i] >= from && t[i] < until).collect();
                    let settled = idx.iter().position(|&i| {
                        let hold_to = (t[i] + 1.0).min(until);
                        idx.iter().filter(|&&j| t[j] >= t[i] && t[j] < hold_to).all(|&j| close(j))
                    });
                    json!({"change_at": from, "within_5pct_after": settled.map(|s| t[idx[s]] - from)})
                })
                .collect();
            Some((name.clone(), json!(list)))
        })
        .collect();
    let mut summary = json!({
        "shift": shift,
        "max_abs_error": max_abs_error,
        "convergence": convergence,
        "controller": c.name,
        "scenario": sc.name,
        "rms": output_rms(&all),
        "rms_param": param_rms(&all),
        "windows": windows,
        "events": event_times.len(),
        "redesigns": trace.col("redesign").unwrap_or_default().iter().filter(|&&v| v > 0.5).count(),
        "redesign_failures": trace.col("redesign_failed").unwrap_or_default().iter().filter(|&&v| v > 0.5).count(),
        "open_loop_interval": {
            "min": intervals.iter().copied().fold(f64::INFINITY, f64::min),
            "median": median(intervals.clone()),
            "max": intervals.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        },
        "control_energy": energy,
        "compute_ns_per_step": {"median": median(ns.clone()), "max": ns.iter().copied().fold(0.0, f64::max)},
        "non_finite": t.is_empty() || outputs.iter().any(|(_, y, _)| y.iter().any(|v| !v.is_finite())),
    });
    // A metric that overflowed (a reference of 1e300 squares to infinity) is JSON null: say so.
    let overflowed = |v: &serde_json::Value| {
        v.as_object()
            .is_some_and(|o| o.values().any(|x| !x.as_f64().is_some_and(f64::is_finite)))
    };
    if overflowed(&summary["rms"])
        || !summary["control_energy"]
            .as_f64()
            .is_some_and(f64::is_finite)
    {
        summary["non_finite"] = json!(true);
    }
    summary
}

/// One SVG per quantity, all controllers overlaid: outputs with references and event marks,
/// inputs, estimated vs true parameters, open-loop intervals.
pub fn plot(
    model: &Model,
    sc: &Scenario,
    traces: &[(usize, Trace)],
    out: &Path,
) -> Result<Vec<PathBuf>, String> {
    let p = &model.plants[model.controllers[sc.controllers[0]].plant];
    let mut figures: Vec<(String, Vec<(String, String)>)> = Vec::new(); // (file stem, [(label, column)])
    for o in &p.outputs {
        figures.push((
            format!("output_{o}"),
            vec![
                ("reference".into(), format!("ref.{o}")),
                ("".into(), format!("y.{o}")),
            ],
        ));
    }
    for u in &p.inputs {
        figures.push((format!("input_{u}"), vec![("".into(), format!("u.{u}"))]));
    }
    let estimated: Vec<usize> = sc
        .controllers
        .iter()
        .flat_map(|&ci| {
            model.controllers[ci]
                .estimator
                .iter()
                .flat_map(|e| e.estimated.clone())
        })
        .collect();
    let mut seen = Vec::new();
    for pi in estimated {
        if seen.contains(&pi) {
            continue;
        }
        seen.push(pi);
        let name = &p.params[pi].name;
        figures.push((
            format!("param_{name}"),
            vec![
                ("true".into(), format!("p.{name}")),
                ("".into(), format!("phat.{name}")),
            ],
        ));
    }
    figures.push((
        "open_loop_interval".into(),
        vec![("".into(), "open_loop_interval".into())],
    ));
    let mut written = Vec::new();
    for (stem, series) in figures {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for (_, tr) in traces {
            for (_, col) in &series {
                for v in tr.col(col).unwrap_or_default() {
                    if v.is_finite() {
                        lo = lo.min(v);
                        hi = hi.max(v);
                    }
                }
            }
        }
        if !lo.is_finite() {
            continue;
        }
        let figure = Figure {
            title: format!("{} — {stem}", sc.name),
            duration: sc.duration,
            range: (lo, hi),
            series: &series,
            traces,
            model,
            event_marks: stem.starts_with("output_"),
        };
        written.extend(crate::plotting::save(&figure, out, &stem, (900, 420))?);
    }
    // Box plots of |y − w| per output over each named window, one box per controller and
    // window (the steady-state error distributions of Figs. 4.17–4.19).
    if !sc.windows.is_empty() {
        for o in &p.outputs {
            let mut boxes = Vec::new();
            for (ci, tr) in traces {
                let t = tr.col("t").unwrap_or_default();
                let (y, r) = tr.output(o);
                for w in &sc.windows {
                    let e: Vec<f64> = (0..t.len())
                        .filter(|&i| t[i] >= w.from && t[i] < w.to)
                        .map(|i| (y[i] - r[i]).abs())
                        .filter(|v| v.is_finite())
                        .collect();
                    if let Some(q) = Spread::of(e) {
                        boxes.push((format!("{} {}", model.controllers[*ci].name, w.name), q));
                    }
                }
            }
            if boxes.is_empty() {
                continue;
            }
            let chart = BoxChart {
                title: format!("{} — |{o} − reference| per window", sc.name),
                boxes: &boxes,
            };
            written.extend(crate::plotting::save(
                &chart,
                out,
                &format!("box_{o}"),
                (900, 420),
            )?);
        }
    }
    Ok(written)
}

/// Minimum, quartiles and maximum of a sample.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Spread {
    min: f64,
    q1: f64,
    median: f64,
    q3: f64,
    max: f64,
}

impl Spread {
    /// Of a non-empty sample (linear interpolation between order statistics).
    fn of(mut v: Vec<f64>) -> Option<Spread> {
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let at = |p: f64| {
            let x = p * (v.len() - 1) as f64;
            let (i, f) = (x.floor() as usize, x.fract());
            v[i] + f * (v[(i + 1).min(v.len() - 1)] - v[i])
        };
        Some(Spread {
            min: v[0],
            q1: at(0.25),
            median: at(0.5),
            q3: at(0.75),
            max: v[v.len() - 1],
        })
    }
}

/// Box plots side by side: box from Q1 to Q3, a line at the median, whiskers to min and max.
struct BoxChart<'a> {
    title: String,
    boxes: &'a [(String, Spread)],
}

impl crate::plotting::Draw for BoxChart<'_> {
    fn draw<DB: plotters::prelude::DrawingBackend>(
        &self,
        root: plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), String> {
        use plotters::prelude::*;
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        root.fill(&WHITE).map_err(err)?;
        let top = self
            .boxes
            .iter()
            .map(|b| b.1.max)
            .fold(0.0f64, f64::max)
            .max(1e-12)
            * 1.05;
        let n = self.boxes.len();
        let labels: Vec<String> = self.boxes.iter().map(|b| b.0.clone()).collect();
        let mut chart = ChartBuilder::on(&root)
            .caption(&self.title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(-0.5..n as f64 - 0.5, 0.0..top * 1.08)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_label_formatter(&|_| String::new())
            .draw()
            .map_err(err)?;
        // Each box's name above it.
        chart
            .draw_series(labels.iter().enumerate().map(|(k, l)| {
                Text::new(
                    l.clone(),
                    (k as f64 - 0.45, top * 1.06),
                    ("sans-serif", 12).into_font(),
                )
            }))
            .map_err(err)?;
        let blue = RGBColor(0, 114, 178);
        for (k, (_, q)) in self.boxes.iter().enumerate() {
            let (l, c, r) = (k as f64 - 0.25, k as f64, k as f64 + 0.25);
            chart
                .draw_series([
                    Rectangle::new([(l, q.q1), (r, q.q3)], blue.mix(0.3).filled()),
                    Rectangle::new([(l, q.q1), (r, q.q3)], blue.stroke_width(1)),
                ])
                .map_err(err)?;
            chart
                .draw_series([
                    PathElement::new(vec![(l, q.median), (r, q.median)], BLACK.stroke_width(2)),
                    PathElement::new(vec![(c, q.q3), (c, q.max)], BLACK.stroke_width(1)),
                    PathElement::new(vec![(c, q.q1), (c, q.min)], BLACK.stroke_width(1)),
                ])
                .map_err(err)?;
        }
        root.present().map_err(err)?;
        Ok(())
    }
}

/// One figure: every controller's trace of the given columns over the scenario.
struct Figure<'a> {
    title: String,
    duration: f64,
    range: (f64, f64),
    series: &'a [(String, String)],
    traces: &'a [(usize, Trace)],
    model: &'a Model,
    /// Whether to mark each controller's events along the bottom.
    event_marks: bool,
}

impl crate::plotting::Draw for Figure<'_> {
    fn draw<DB: plotters::prelude::DrawingBackend>(
        &self,
        root: plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), String> {
        use plotters::prelude::*;
        let colours = [
            RGBColor(0, 114, 178),
            RGBColor(213, 94, 0),
            RGBColor(0, 158, 115),
            RGBColor(204, 121, 167),
            RGBColor(230, 159, 0),
            RGBColor(86, 180, 233),
        ];
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        root.fill(&WHITE).map_err(err)?;
        let (lo, hi) = self.range;
        let pad = ((hi - lo) * 0.05).max(1e-9);
        let mut chart = ChartBuilder::on(&root)
            .caption(&self.title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..self.duration, (lo - pad)..(hi + pad))
            .map_err(err)?;
        chart.configure_mesh().x_desc("t [s]").draw().map_err(err)?;
        for (k, (ci, tr)) in self.traces.iter().enumerate() {
            let t = tr.col("t").unwrap_or_default();
            // At most ~2,000 points per series keep the figures small and readable.
            let stride = (t.len() / 2000).max(1);
            let colour = colours[k % colours.len()];
            for (label, col) in self.series {
                // A labelled series (the reference, the true parameter) is common to every
                // controller of the scenario: drawn once, in black.
                if !label.is_empty() && k > 0 {
                    continue;
                }
                let v = tr.col(col).unwrap_or_default();
                let (name, style) = if label.is_empty() {
                    (
                        self.model.controllers[*ci].name.clone(),
                        colour.stroke_width(1),
                    )
                } else {
                    (label.clone(), BLACK.stroke_width(1))
                };
                let key = if label.is_empty() { colour } else { BLACK };
                chart
                    .draw_series(LineSeries::new(
                        t.iter()
                            .zip(&v)
                            .step_by(stride)
                            .filter(|(_, y)| y.is_finite())
                            .map(|(&a, &b)| (a, b)),
                        style,
                    ))
                    .map_err(err)?
                    .label(name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], key));
            }
            // Event marks: a short tick at the bottom per event (not for CC, whose every sample
            // is an event).
            let events = tr.col("event").unwrap_or_default();
            let count = events.iter().filter(|&&e| e > 0.5).count();
            if self.event_marks && count > 0 && count < 2000 {
                let (y0, h) = (lo - pad, (hi - lo + 2.0 * pad) * 0.04);
                let y0 = y0 + h * k as f64 * 0.5;
                chart
                    .draw_series(
                        t.iter()
                            .zip(&events)
                            .filter(|(_, &e)| e > 0.5)
                            .map(|(&te, _)| {
                                PathElement::new(
                                    vec![(te, y0), (te, y0 + h)],
                                    colour.stroke_width(1),
                                )
                            }),
                    )
                    .map_err(err)?;
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
        root.present().map_err(err)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::Spread;

    #[test]
    fn quartiles_of_a_known_sample() {
        // 1..=9: median 5, quartiles at positions 2 and 6 of 0..8, i.e. 3 and 7.
        let q = Spread::of((1..=9).map(f64::from).collect()).unwrap();
        assert_eq!(
            (q.min, q.q1, q.median, q.q3, q.max),
            (1.0, 3.0, 5.0, 7.0, 9.0)
        );
        // Interpolated: 1, 2, 3, 4 → Q1 = 1.75, median 2.5, Q3 = 3.25.
        let q = Spread::of(vec![4.0, 1.0, 3.0, 2.0]).unwrap();
        assert_eq!((q.q1, q.median, q.q3), (1.75, 2.5, 3.25));
        assert!(Spread::of(Vec::new()).is_none());
    }
}
