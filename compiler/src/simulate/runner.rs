//! The runner's source: model glue around [`ic_host`] — the scenario's plant on the simulated
//! rig, each controller's constructor and loop, and the trace rows they write.

use proc_macro2::TokenStream;
use quote::{format_ident, quote};

use super::trace::{Column, Schema};
use super::MAX_SUBSTEPS;
use crate::codegen::number;
use crate::derive::Derived;
use crate::design::Designed;
use crate::ir::{self, ChangeOp, Model, ParamReading, Scenario, Signal};
use crate::Failure;

/// Reference `i` of controller module `module` at time `t` (absolute; a reference the scenario
/// does not give is the controller's operating point).
fn reference(s: &Signal, i: usize, module: &proc_macro2::Ident) -> TokenStream {
    match s {
        Signal::Operating => quote!((g::#module::Y_OP[#i] as f64)),
        s => signal(s),
    }
}

/// A signal's value at time `t`.
fn signal(s: &Signal) -> TokenStream {
    match s {
        // Only a reference defaults to the operating point ([`reference`]); as a disturbance it
        // is no disturbance.
        Signal::Operating => quote!(0.0),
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
    let sig = quote!(x: &[f64; w::N_STATES], v: &[f64; w::N_INPUTS], p: &w::Params);
    match &p.actuator {
        Some(act) => {
            let j = act.input;
            let clamp = if act.limit.is_some() {
                quote!(let (lo, hi) = w::ACTUATOR_LIMIT; v.clamp(lo, hi))
            } else {
                quote!(v)
            };
            quote! {
                /// What the actuator takes for the command `v` at state `x`.
                fn physical(#sig) -> [f64; w::N_INPUTS] {
                    let mut out = *v;
                    out[#j] = w::actuator(x, v, p)[0];
                    out
                }
                /// The actuator's limit on a physical command.
                fn limit(v: &[f64; w::N_INPUTS]) -> [f64; w::N_INPUTS] {
                    let mut out = *v;
                    out[#j] = { let v = out[#j]; #clamp };
                    out
                }
                /// The command that gives the physical command `v` (plus `noise`, then limited)
                /// at state `x`: the map is affine in its input, so it is inverted at `x`.
                fn from_physical(#sig, noise: f64) -> [f64; w::N_INPUTS] {
                    let mut u = *v;
                    let (mut zero, mut one) = (*v, *v);
                    zero[#j] = 0.0;
                    one[#j] = 1.0;
                    let (v0, v1) = (w::actuator(x, &zero, p)[0], w::actuator(x, &one, p)[0]);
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
            fn physical(_x: &[f64; w::N_STATES], v: &[f64; w::N_INPUTS], _p: &w::Params) -> [f64; w::N_INPUTS] { *v }
            fn limit(v: &[f64; w::N_INPUTS]) -> [f64; w::N_INPUTS] { *v }
            fn from_physical(_x: &[f64; w::N_STATES], v: &[f64; w::N_INPUTS], _p: &w::Params, _noise: f64) -> [f64; w::N_INPUTS] { *v }
        },
    }
}

/// The design stage's linearisation of the plant at the scenario's parameters (for the step
/// size and a trimmed initial state) and its pulls' torques.
fn printed<'a>(
    model: &'a Designed,
    sc: &Scenario,
    plant: ir::PlantId,
) -> Result<(&'a crate::design::Linearization, &'a [crate::design::Apart]), Failure> {
    let equations = model.equations(plant);
    let bug = |what: &str| {
        Failure::Bug(format!(
            "scenario `{}`: the design stage made no {what}",
            sc.name
        ))
    };
    let at = equations
        .at(&sc.params)
        .ok_or_else(|| bug("linearisation at its parameters"))?;
    let pulls = equations
        .pulls(sc)
        .ok_or_else(|| bug("torques of its pulls"))?;
    Ok((at, pulls))
}

fn plant_parts(model: &Designed, sc: &Scenario, plant: ir::PlantId) -> Result<PlantParts, Failure> {
    let p = &model.plants[plant];
    let (at, pulls) = printed(model, sc, plant)?;
    let true_params = {
        let vals = sc.params.iter().map(|&v| number(v));
        quote!(w::Params::from_array(&[#(#vals),*]))
    };
    // A state the trim solves for starts at its solved value unless the scenario gives it.
    let solved = p.trimmed_states();
    let eq = solved.iter().any(|&t| t).then_some(&at.equilibrium);
    let x0 = (0..p.states.len()).map(|i| match &eq {
        Some(eq) if solved[i] && !sc.initial_given[i] => number(eq.x[i]),
        _ => number(sc.initial[i]),
    });
    let (input_noise, output_noise, actuator_noise, seed) = (
        // One σ per channel; a channel the scenario gives none (a synthesized `icc run`
        // scenario) is noise free.
        (0..p.inputs.len()).map(|i| number(sc.noise.input.get(i).copied().unwrap_or(0.0))),
        (0..p.outputs.len()).map(|i| number(sc.noise.output.get(i).copied().unwrap_or(0.0))),
        number(sc.noise.actuator),
        sc.noise.seed,
    );
    let duration = number(sc.duration);
    let dynamics = model.dynamics(plant);
    let rho = rk4_radius(at);
    let rho = number(2.0 * rho);
    let max_substeps = MAX_SUBSTEPS;
    let k = dynamics.mechanical.as_ref().map_or(0, |m| m.n);
    let pull_terms = pull_terms(p, pulls, k);
    let n_pulls = pull_terms.len();
    let stops = end_stops(p, k);
    let pull_windows = sc.pulls.iter().enumerate().map(|(n_pull, pl)| {
        let (from, to) = (number(pl.from), number(pl.from + pl.duration));
        quote!(pulls[#n_pull].set(t >= #from && t < #to);)
    });
    let f_call = with_unmodelled_forces(sc, dynamics.f.is_some(), &pull_terms, &stops, k);
    let n_coords = k.max(1);
    let h_call = measured(sc);
    let schedule = schedule(sc);
    let setup = quote! {
        let seed: u64 = ic_host::setting(&ic_host::settings::SEED).map_or(#seed, |s| s as u64);
        let actuator_noise = ic_host::setting(&ic_host::settings::ACTUATOR_NOISE).unwrap_or(#actuator_noise);
        #schedule
        let x0: [f64; w::N_STATES] = [#(#x0),*];
        let play: [std::cell::Cell<f64>; #n_coords] = std::array::from_fn(|i| std::cell::Cell::new(x0[i]));
        // Whether each pull acts over the coming sample.
        let pulls: [std::cell::Cell<bool>; #n_pulls] = std::array::from_fn(|_| std::cell::Cell::new(false));
        let mut rig = ic_runtime::sim::Rig::new(
            |x: &[f64; w::N_STATES], u: &[f64; w::N_INPUTS], p: &w::Params| #f_call,
            |x: &[f64; w::N_STATES], u: &[f64; w::N_INPUTS], p: &w::Params| #h_call,
            schedule,
            #true_params,
            x0,
            sample,
            #duration,
        );
        rig.substeps = ((sample * #rho / 2.0).ceil() as usize).clamp(10, #max_substeps);
        // A swept noise level is one σ for every channel.
        rig.input_noise = ic_host::setting(&ic_host::settings::INPUT_NOISE).map_or([#(#input_noise),*], |s| [s; w::N_INPUTS]);
        rig.output_noise = ic_host::setting(&ic_host::settings::OUTPUT_NOISE).map_or([#(#output_noise),*], |s| [s; w::N_OUTPUTS]);
        rig.rng = ic_runtime::sim::Rng::new(seed);
        let mut disturbance_rng = ic_runtime::sim::Rng::new(seed ^ 0xD157);
        let mut actuator_rng = ic_runtime::sim::Rng::new(seed ^ 0xAC7);
    };
    Ok(PlantParts {
        setup,
        apply: apply_inputs(sc),
        after: quote!(#(#pull_windows)*),
    })
}

/// The scheduled changes of the true plant, as `schedule`, which applies those due at t.
fn schedule(sc: &Scenario) -> TokenStream {
    let changes = sc.changes.iter().map(|ch| {
        let (t, i, v) = (number(ch.time), ch.param, number(ch.value));
        let apply = match ch.op {
            ChangeOp::Set => quote!(a[#i] = #v),
            ChangeOp::Scale => quote!(a[#i] *= #v),
            ChangeOp::Add => quote!(a[#i] += #v),
        };
        quote!((#t, |a: &mut [f64; w::N_PARAMS]| #apply))
    });
    let n_changes = sc.changes.len();
    quote! {
        let changes: [(f64, fn(&mut [f64; w::N_PARAMS])); #n_changes] = [#(#changes),*];
        let mut next_change = 0;
        let schedule = move |t: f64, p: &mut w::Params| {
            let mut a = p.to_array();
            while next_change < changes.len() && t >= changes[next_change].0 - 1e-12 {
                (changes[next_change].1)(&mut a);
                next_change += 1;
            }
            *p = w::Params::from_array(&a);
        };
    }
}

/// The input the plant receives: the command with the disturbances and pulses, through the
/// actuator map and its saturation.
fn apply_inputs(sc: &Scenario) -> TokenStream {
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
    // The actuator's saturation (e.g. ±10 V for (5.13)) limits the torque the plant receives;
    // actuator noise (`noise actuator σ`) is added to that physical command before the limit.
    quote! {
        let mut u = u;
        #(#disturb)*
        #(#pulses)*
        let noise = if actuator_noise > 0.0 { actuator_noise * actuator_rng.gaussian() } else { 0.0 };
        let u = from_physical(&rig.x, &physical(&rig.x, &u, &rig.params), &rig.params, noise);
    }
}

/// The spectral radius of A at the scenario's true parameters. RK4 is stable for |λ h| below
/// about 2.8: the sub-steps are chosen from it (twice it, for schedules and margin), so a stiff
/// but stable plant stays stable in simulation.
fn rk4_radius(lin: &crate::design::Linearization) -> f64 {
    lin.eigenvalues().map_or(0.0, |ev| {
        ev.iter().fold(0.0f64, |r, &(re, im)| r.max(re.hypot(im)))
    })
}

/// A pull (a force at a point of a chain link) enters as Jᵀ F (virtual work), while active.
fn pull_terms(p: &ir::Plant, pulls: &[crate::design::Apart], k: usize) -> Vec<TokenStream> {
    pulls
        .iter()
        .enumerate()
        .map(|(n_pull, tau)| {
            let leaf = |v: crate::sym::Var| match v {
                crate::sym::Var::Coord(i) => {
                    let i = i as usize;
                    quote!(x[#i])
                }
                crate::sym::Var::Param(j) => crate::codegen::param_leaf(p, j),
                _ => quote!(0.0),
            };
            // The world the runner simulates is f64.
            let f64 = crate::codegen::scalar::Spelling(ir::Scalar::F64);
            let (lets, exprs) = crate::codegen::block(&tau.graph, &tau.roots, &leaf, f64);
            quote!(if pulls[#n_pull].get() {
                #(#lets)*
                let add: [f64; #k] = [#(#exprs),*];
                for i in 0..#k { tau[i] += add[i]; }
            })
        })
        .collect()
}

/// Joint limits as stiff end stops (1000 N·m/rad, damped while pressing in): the TUlip knee is
/// "locked via software while allowing small rotations" (§4.4.2); the controller is not told.
fn end_stops(p: &ir::Plant, k: usize) -> Vec<TokenStream> {
    match p.chain() {
        Some(chain) => chain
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
        None => Vec::new(),
    }
}

/// ẋ with the forces the controller's model does not know: Coulomb friction, τ_f =
/// −F·tanh(q̇/ε) on the joint (ε = 1 mrad/s smooths the sign so that RK4 stays accurate),
/// pulls and end stops, each entering as M(q)⁻¹ τ.
fn with_unmodelled_forces(
    sc: &Scenario,
    explicit: bool,
    pull_terms: &[TokenStream],
    stops: &[TokenStream],
    k: usize,
) -> TokenStream {
    let f_plain = if explicit {
        quote!(w::f(x, u, p))
    } else {
        quote!(w::f(x, u, p).unwrap_or([f64::NAN; w::N_STATES]))
    };
    if (sc.friction.is_empty() && pull_terms.is_empty() && stops.is_empty()) || k == 0 {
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
            let m = w::mass_matrix(x, u, p);
            let mm = nalgebra::SMatrix::<f64, #k, #k>::from_fn(|i, j| m[i][j]);
            if let Some(acc) = mm.lu().solve(&nalgebra::SVector::<f64, #k>::from(tau)) {
                for i in 0..#k {
                    dx[#k + i] += acc[i];
                }
            }
            dx
        })
    }
}

/// The measurement, with backlash as play between a joint and its sensor: the measured angle
/// stays put until the joint has moved half the width past it (a geared joint read on its
/// motor side).
fn measured(sc: &Scenario) -> TokenStream {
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
    quote!({
        let mut xm = *x;
        #(#plays)*
        w::h(&xm, u, p)
    })
}

/// Statements that design controller `c` into `ctrl` (exiting with a message if the design
/// fails) and apply the sweep settings.
fn controller_setup(c: &ir::Controller, sc: &Scenario) -> TokenStream {
    let module = crate::names::ident(&c.name);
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
            let s = |v: Option<f64>| v.map(|v| v as S);
            match ctrl.retune(s(q), s(dmin), (s(pole), s(horizon))) {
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
            ctrl.filter.q *= s as S;
        }
    }
}

/// Statements that write one trace row: a value per column of `schema`, in its order (so the
/// runner writes exactly the columns every reader asks for).
fn trace_row(model: &Model, c: &ir::Controller, schema: &Schema) -> TokenStream {
    let n = model.plant_of(c).states.len();
    let pushes = schema.columns.iter().map(|&column| match column {
        Column::Time => quote!(row.push(t);),
        Column::Reference(i) => quote!(row.push(r[#i]);),
        Column::Output(i) => quote!(row.push(y[#i]);),
        Column::Measured(i) => quote!(row.push(ym[#i]);),
        Column::Input(i) => quote!(row.push(command[#i]);),
        Column::State(i) => quote!(row.push(x[#i]);),
        Column::Estimate(i) => quote!(row.push(ctrl.filter.x[#i] as f64);),
        Column::ParamEstimate(pi) => {
            let e = c.estimator.as_ref();
            let k = e.and_then(|e| e.estimated.iter().position(|&q| q == pi));
            let idx = n + k.unwrap_or(0);
            let factor = e.is_some_and(|e| e.reading == ParamReading::Factor);
            let s = number(if factor { c.params[pi] } else { 1.0 });
            quote!(row.push(ctrl.filter.x[#idx] as f64 * #s);)
        }
        Column::ParamTruth(i) => quote!(row.push(rig.params.to_array()[#i]);),
        Column::Event => quote!(row.push(if report.output.event { 1.0 } else { 0.0 });),
        Column::OpenLoopInterval => {
            quote!(row.push(report.output.open_loop_interval as f64);)
        }
        Column::Redesign => quote!(row.push(if report.redesigned { 1.0 } else { 0.0 });),
        Column::RedesignFailed => {
            quote!(row.push(if report.redesign_failed { 1.0 } else { 0.0 });)
        }
        Column::EstimatorStatus => {
            quote!(row.push(match report.estimator {
                rt::estimate::Status::Ok => 0.0,
                rt::estimate::Status::MeasurementRejected => 1.0,
                rt::estimate::Status::CovarianceRepaired => 2.0,
                rt::estimate::Status::NumericFailure => 3.0,
            });)
        }
        Column::Qp => quote!(row.push(report.constraint.map_or(0.0, |s| f64::from(s.code())));),
        Column::QpIterations => {
            quote!(row.push(report.constraint.map_or(0.0, |s| s.iterations() as f64));)
        }
        Column::ComputeNs => quote!(row.push(ns);),
    });
    quote!(#(#pushes)*)
}

/// The simulation of controller `ci` in scenario `sc`, writing `file`.
fn controller_fn(
    model: &Model,
    sc: &Scenario,
    ci: ir::ControllerId,
    file: &str,
    plant: &PlantParts,
) -> TokenStream {
    let c = &model.controllers[ci];
    let module = crate::names::ident(&c.name);
    let cname = c.name.as_str();
    let fname = format_ident!("run_{}", c.name);
    let schema = Schema::of(model, sc, c, true);
    let header = schema.header();
    let refs = (sc.references.iter().enumerate()).map(|(i, s)| reference(s, i, &module));
    let duration = number(sc.duration);
    let PlantParts {
        setup,
        apply,
        after,
    } = plant;
    let controller = controller_setup(c, sc);
    let row = trace_row(model, c, &schema);
    let stops = stop_conditions(sc);
    quote! {
        fn #fname(out: &std::path::Path) -> std::io::Result<ic_host::Simulated> {
            #controller
            let sample = g::#module::SAMPLE as f64;
            #setup
            let path = out.join(#file);
            ic_host::simulate(#cname, #duration, #header, &path, |row| {
                let t = rig.tick()?;
                let ym = rig.read();
                let y = w::h(&rig.x, &rig.u, &rig.params);
                // The true state at the sample, as y is (the row's `x.<state>`).
                let x = rig.x;
                let r: [f64; g::N_OUTPUTS] = [#(#refs),*];
                let start = std::time::Instant::now();
                let report = ctrl.step(t as S, &to_s(&ym), &to_s(&r));
                let ns = start.elapsed().as_nanos() as f64;
                let u: [f64; g::N_INPUTS] = std::array::from_fn(|i| report.output.u[i] as f64);
                let command = u;
                #apply
                // The controller's output is already the command the plant receives: the laws
                // emulate the loop's delay t_d (and compensate it with their predictor).
                rig.write(&u);
                #after
                #row
                let failure = rig.x.iter().position(|v| !v.is_finite()).map(|i| ic_host::Ended::Failed(format!(
                    "the simulated plant went non-finite at t = {t:.6} s (state `{}` = {}); the loop is unstable or the plant too stiff for {} RK4 sub-steps per sample",
                    g::STATE_NAMES[i], rig.x[i], rig.substeps
                )));
                let stopped = #stops;
                Some((t, failure.or(stopped)))
            })
        }
    }
}

/// The scenario's `stop when` conditions on the true state `rig.x` at time `t`: the first that
/// holds, as an [`ic_host::Ended::Stopped`], else `None`.
fn stop_conditions(sc: &Scenario) -> TokenStream {
    let checks = sc.stops.iter().map(|s| {
        let (i, v, text) = (s.state, s.value, &s.text);
        let x = if s.abs {
            quote!(rig.x[#i].abs())
        } else {
            quote!(rig.x[#i])
        };
        let holds = if s.above {
            quote!(#x > #v)
        } else {
            quote!(#x < #v)
        };
        quote! {
            if #holds {
                return Some(ic_host::Ended::Stopped(format!(
                    "left the envelope at t = {t:.6} s: `stop when {}` holds (`{}` = {})",
                    #text, g::STATE_NAMES[#i], rig.x[#i]
                )));
            }
        }
    });
    quote!((|| -> Option<ic_host::Ended> { #(#checks)* None })())
}

/// Controller `ci` against a device link in real time (`icc run`): the controller as an
/// [`ic_host::LinkController`] for [`ic_host::run_link`], which writes `trace.csv` (the
/// measurement stands in for the true output, which a rig does not send) and `loop.json`.
fn link_controller_fn(model: &Model, sc: &Scenario, ci: ir::ControllerId) -> TokenStream {
    let c = &model.controllers[ci];
    let module = crate::names::ident(&c.name);
    let fname = format_ident!("link_{}", c.name);
    let schema = Schema::of(model, sc, c, false);
    let header = schema.header();
    let refs = (sc.references.iter().enumerate()).map(|(i, s)| reference(s, i, &module));
    let controller = controller_setup(c, sc);
    let row = trace_row(model, c, &schema);
    quote! {
        fn #fname<L: ic_host::link::Link>(link: L, out: &std::path::Path, duration: f64) -> std::io::Result<()> {
            struct Run {
                ctrl: g::#module::Controller,
                // References may be noise signals.
                disturbance_rng: ic_runtime::sim::Rng,
                r: [f64; g::N_OUTPUTS],
                ym: [f64; g::N_OUTPUTS],
                command: [f64; g::N_INPUTS],
                report: Option<rt::adaptive::Report<{ g::N_INPUTS }>>,
                ns: f64,
            }
            fn make() -> g::#module::Controller {
                #controller
                ctrl
            }
            impl ic_host::LinkController<{ g::N_INPUTS }, { g::N_OUTPUTS }> for Run {
                fn restart(&mut self) {
                    let kept = self.ctrl.filter.x;
                    self.ctrl = make();
                    for i in g::N_STATES..kept.len() {
                        if kept[i].is_finite() {
                            self.ctrl.filter.x[i] = kept[i];
                        }
                    }
                }
                fn step(&mut self, t: f64, ym: &[f64; g::N_OUTPUTS]) -> [f64; g::N_INPUTS] {
                    let r: [f64; g::N_OUTPUTS] = {
                        let disturbance_rng = &mut self.disturbance_rng;
                        [#(#refs),*]
                    };
                    let start = std::time::Instant::now();
                    let report = self.ctrl.step(t as S, &to_s(ym), &to_s(&r));
                    self.ns = start.elapsed().as_nanos() as f64;
                    let command: [f64; g::N_INPUTS] = std::array::from_fn(|i| report.output.u[i] as f64);
                    (self.r, self.ym, self.command, self.report) = (r, *ym, command, Some(report));
                    // What the rig's actuator takes, at the estimated state, within its limit.
                    let xh: [f64; g::N_STATES] = std::array::from_fn(|i| self.ctrl.filter.x[i] as f64);
                    let design = w::Params::from_array(&g::#module::DESIGN_PARAMS.to_array().map(|v| v as f64));
                    limit(&physical(&xh, &command, &design))
                }
                fn row(&self, t: f64, y: &[f64; g::N_OUTPUTS], row: &mut Vec<f64>) {
                    let (r, ym, command, ns, ctrl) = (&self.r, &self.ym, &self.command, self.ns, &self.ctrl);
                    let Some(report) = &self.report else { return };
                    #row
                }
            }
            let run = Run {
                ctrl: make(),
                disturbance_rng: ic_runtime::sim::Rng::new(0xD157),
                r: [0.0; g::N_OUTPUTS],
                ym: [0.0; g::N_OUTPUTS],
                command: [0.0; g::N_INPUTS],
                report: None,
                ns: 0.0,
            };
            ic_host::run_link(link, run, #header, out, g::#module::SAMPLE as f64, duration)
        }
    }
}

/// The plant of scenario `sc` served behind a device link in real time (`icc serve-plant`); it
/// starts when the first command arrives and writes `plant.csv` and `plant_loop.json`.
fn serve_fn(model: &Model, sc: &Scenario, plant: &PlantParts) -> TokenStream {
    let c = &model.controllers[sc.controllers[0]];
    let p = model.plant_of(c);
    let module = crate::names::ident(&c.name);
    let PlantParts {
        setup,
        apply,
        after,
    } = plant;
    let outputs = p.outputs.iter().map(|o| format!("y.{o}"));
    let inputs = p.inputs.iter().map(|u| format!("u.{u}"));
    let header = std::iter::once("t".to_string())
        .chain(outputs)
        .chain(inputs)
        .chain(["stale".to_string()])
        .collect::<Vec<_>>()
        .join(",");
    quote! {
        fn serve<L: ic_host::link::Link>(link: L, out: &std::path::Path, duration: f64) -> std::io::Result<()> {
            let sample = g::#module::SAMPLE as f64;
            #setup
            rig.end = duration;
            let mut server = ic_host::link::Server::<L, { g::N_INPUTS }>::new(
                link, std::time::Duration::from_secs_f64(sample), [0.0; g::N_INPUTS],
            );
            // Like a rig whose model is started with its controller: the plant waits (`wait`
            // seconds at most, default 60) for the first command.
            let y0 = w::h(&rig.x, &rig.u, &rig.params);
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
            let mut w = ic_host::TraceWriter::create(&out.join("plant.csv"), #header)?;
            while let Some(t) = rig.tick() {
                let ym = rig.read();
                let y = w::h(&rig.x, &rig.u, &rig.params);
                let v = server.exchange(&ym);
                let stale = server.link.stale();
                let u = from_physical(&rig.x, &v, &rig.params, 0.0);
                #apply
                rig.write(&u);
                #after
                w.row(std::iter::once(t).chain(y).chain(rig.u).chain([if stale { 1.0 } else { 0.0 }]))?;
            }
            server.link.close();
            w.finish()?;
            ic_host::write_loop(&out.join("plant_loop.json"), &server.stats, &server.link.stats(), None)
        }
    }
}

/// Per controller of `sc`: its simulation and link functions, the call that simulates it and
/// the arm that runs it against a device link (controllers with an estimator only).
fn controller_pieces(
    model: &Derived,
    sc: &Scenario,
    parts: &PlantParts,
) -> (Vec<TokenStream>, Vec<TokenStream>, Vec<TokenStream>) {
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
        fns.push(controller_fn(model, sc, ci, &file, parts));
        let f = format_ident!("run_{}", name);
        calls.push(quote!(match #f(out) {
            Ok(s) => timing.push((#name, s)),
            Err(e) => {
                eprintln!("error: {e}");
                std::process::exit(1);
            }
        }));
        if model.controllers[ci].estimator.is_some() {
            fns.push(link_controller_fn(model, sc, ci));
            let f = format_ident!("link_{}", name);
            links.push(quote!(#name => #f(link, out, duration).map(|()| true),));
        }
    }
    (fns, calls, links)
}

/// The runner's `main.rs`: the controllers from crate `package` (`g`), the true plant from
/// `world` (`w`, the same crate for an f64 model; its f64 copy for an f32 one, so that the
/// plant is simulated in f64 whatever the controllers compute in).
pub fn runner_source(
    model: &Designed,
    sc: &Scenario,
    package: &str,
    world: &str,
) -> Result<String, Failure> {
    let krate = format_ident!("{}", package.replace('-', "_"));
    let world = format_ident!("{}", world.replace('-', "_"));
    let (scalar, runtime) = match model.scalar() {
        ir::Scalar::F64 => (quote!(f64), quote!(ic_runtime)),
        ir::Scalar::F32 => (quote!(f32), quote!(ic_runtime::f32)),
    };
    // Every controller of a scenario drives the same true plant: its simulation is built once.
    let parts = plant_parts(model, sc, model.controllers[sc.controllers[0]].plant)?;
    let (fns, calls, links) = controller_pieces(model, sc, &parts);
    let plant = model.scenario_plant(sc);
    let actuator = actuator_fns(plant);
    let serve = serve_fn(model, sc, &parts);
    let tokens = quote! {
        //! Generated by icc; runs one scenario and writes its traces (`icc sim`), serves its plant
        //! behind a device link (`icc serve-plant`), or runs one of its controllers against one
        //! (`icc run`).
        // Generated per scenario: not every scenario uses every piece.
        #![allow(unused_mut, unused_variables, unused_parens)]
        use ic_runtime::backend::Backend;
        use ic_host::link::Link;
        use #krate as g;
        use #world as w;
        /// The controllers' scalar, and their runtime.
        type S = #scalar;
        use #runtime as rt;
        /// A measurement or reference (f64, the plant's) as the controllers' vector.
        fn to_s<const K: usize>(v: &[f64; K]) -> nalgebra::SVector<S, K> {
            nalgebra::SVector::from(v.map(|x| x as S))
        }
        #actuator
        #(#fns)*
        #serve
        /// The scenario's controllers and plant, for [`ic_host::main`].
        struct Scenario;
        impl ic_host::Runner for Scenario {
            const OUTPUTS: usize = g::N_OUTPUTS;
            const INPUTS: usize = g::N_INPUTS;
            fn simulate(&self, out: &std::path::Path) -> std::io::Result<()> {
                let mut timing = Vec::new();
                #(#calls)*
                ic_host::write_timing(out, &timing)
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
    let file: syn::File =
        syn::parse2(tokens).map_err(|e| Failure::bug(format!("the runner does not parse: {e}")))?;
    Ok(prettyplease::unparse(&file))
}
