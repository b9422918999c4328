//! The rustdoc of a generated controller module.

use crate::codegen::scalar::Spelling;
use crate::ir;
use crate::names::ident;

/// `names[i] [unit]` for each quantity, comma separated.
fn with_units(names: &[String], units: &[String]) -> String {
    names
        .iter()
        .enumerate()
        .map(|(i, n)| match units.get(i).map(String::as_str) {
            None | Some("") => format!("`{n}`"),
            Some(u) => format!("`{n}` \\[{u}\\]"),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// What the documentation says that the controller block does not: whether the plant's `f`
/// is explicit (the example calls it) and whether the design holds a linear estimator's
/// `OBSERVER_*` constants.
#[derive(Clone, Copy)]
pub(super) struct Facts {
    pub explicit_f: bool,
    pub observer: bool,
    /// The crate's scalar, as the example spells it.
    pub sp: Spelling,
}

/// The rustdoc of a controller module: what the controller is, its signals with units, the
/// thesis equations it implements, its life cycle and a doc-tested example.
pub(super) fn controller_doc(
    plant: &ir::Plant,
    c: &ir::Controller,
    facts: Facts,
    crate_name: &str,
) -> Vec<String> {
    let law = match &c.law {
        ir::Law::Continuous => "continuous LQR with a delay predictor (CC)".to_string(),
        ir::Law::Intermittent { hold, .. } => format!(
            "intermittent control with a {} hold",
            match hold {
                ir::Hold::SystemMatched => "system-matched",
                ir::Hold::Tapping { .. } => "tapping",
            }
        ),
    };
    let mut doc = vec![
        format!(
            " Controller `{}`: {law}; redesign {}.",
            c.name,
            c.redesign.name()
        ),
        String::new(),
    ];
    doc.push(match &c.law {
        ir::Law::Continuous => format!(
            " The LQR state feedback u = u_eq − K (x̂ − x_eq − x_ss·(w − y_eq)) + u_ss·(w − y_eq) of (3.8) about the operating point (`X_OP`, `U_OP`, `Y_OP`), with the state predicted over the delay of {} s (5.19), every sample of {} s.",
            c.delay, c.sample
        ),
        ir::Law::Intermittent { trigger, .. } => format!(
            " Open loop between events: the hold (3.30)–(3.31) generates the command (a deviation from `U_OP`) from the state's deviation from the operating point at the last event, predicted over the delay of {} s by the intermittent predictor (3.52)–(3.61). An event (3.62)–(3.65) occurs when the prediction error's Q_t-norm exceeds the threshold {} and at least Δmin = {} s have passed since the last one. Sample period {} s.",
            c.delay, trigger.threshold, trigger.min_interval, c.sample
        ),
    });
    doc.push(String::new());
    doc.push(match &c.estimator {
        None => " Estimator: none. The measured outputs are the state (full state feedback).".into(),
        Some(e) => {
            let estimated: Vec<String> =
                e.estimated.iter().map(|&i| format!("`{}`", plant.params[i].name)).collect();
            let what = match e.kind {
                ir::EstimatorKind::Luenberger => "a Luenberger observer (3.12)–(3.15)",
                ir::EstimatorKind::Kalman => "a linear Kalman filter (3.16)–(3.23)",
                ir::EstimatorKind::Ekf => "an extended Kalman filter (3.78)–(3.84)",
                ir::EstimatorKind::Ukf { .. } => "an unscented Kalman filter (3.85)–(3.99)",
            };
            if estimated.is_empty() {
                format!(" Estimator: {what} of the state.")
            } else {
                format!(
                    " Estimator: {what} of the state augmented with {} (3.76)–(3.77), held {}; the design is rebuilt from them (3.104) {}.",
                    estimated.join(", "),
                    match e.reading {
                        ir::ParamReading::Value => "as values in SI units",
                        ir::ParamReading::Factor => "as factors of their design values",
                    },
                    match c.redesign {
                        ir::Redesign::Never => "never (fixed design)",
                        ir::Redesign::AtEvents => "at each event",
                        ir::Redesign::EverySample => "every sample",
                        ir::Redesign::Spread => {
                            "at each event, spread over the open-loop interval that follows"
                        }
                    }
                )
            }
        }
    });
    doc.extend(life_cycle(facts.observer));
    doc.extend(example(c, facts.explicit_f, crate_name, facts.sp));
    wrap_prose(&doc, 96)
}

/// The crate-level sections on the signals (with units) and the life cycle, which every
/// controller of the plant shares (each controller's doc links here).
pub(super) fn signals_and_life_cycle(plant: &ir::Plant) -> Vec<String> {
    let u = &plant.units;
    let lines = vec![
        String::new(),
        " # Signals".into(),
        String::new(),
        " Every controller module `c` has `c::step(&mut controller, t, y, w) -> u`:".into(),
        String::new(),
        format!(
            " - `y`: the measured outputs {}, in SI units. A non-finite entry is rejected by the estimator (prediction only).",
            with_units(&plant.outputs, &u.outputs)
        ),
        " - `w`: the reference, one per output, absolute, in the same units; the module's `Y_OP` (the outputs at its operating point `X_OP`, `U_OP`) regulates to the operating point. The law works in deviations from that point; every signal here is absolute.".into(),
        format!(
            " - the returned `u`: the inputs {}. {}",
            with_units(&plant.inputs, &u.inputs),
            match &plant.actuator {
                Some(a) if a.limit.is_some() => "`actuator(x, u, p)` maps it to the physical command, which your driver limits to `ACTUATOR_LIMIT` (the controller does not saturate).",
                Some(_) => "`actuator(x, u, p)` maps it to the physical command (the controller does not saturate).",
                None => "The controller does not saturate it: your driver limits what it applies.",
            }
        ),
        " - the module's `SAFE_OUTPUT`: what to apply instead when measurements stop or a command is not finite.".into(),
        String::new(),
        " # Life cycle".into(),
        String::new(),
        " A module's `new()` assembles its controller from the design icc computed offline at the module's `DESIGN_PARAMS` (the constants of its `design` submodule), so it designs nothing (an error, never a panic). `Controller::set_state` sets the initial estimate. Call `step` (the command only) or `Controller::step` (a report: event flag, open-loop interval, estimator status, redesign outcome) once per the module's `SAMPLE` seconds. A failed redesign keeps the previous design and is counted in `redesign_failures`. To reset, assign a fresh `new()`. The controller holds no references and allocates nothing; it is `Copy`.".into(),
    ];
    wrap_prose(&lines, 96)
}

/// What a controller's own doc says of its signals and life cycle: the constants its `new()`
/// assembles, and the link to the crate's sections.
fn life_cycle(observer: bool) -> Vec<String> {
    let constants = if observer {
        "the constants of [`design`]: its `DESIGN_*` matrices (LQR, steady state, hold, predictor) and the linear estimator's `OBSERVER_*`"
    } else {
        "the constants of [`design`]: its `DESIGN_*` matrices (LQR, steady state, hold, predictor)"
    };
    vec![
        String::new(),
        format!(" [`new`] assembles the controller from {constants}, computed offline at `DESIGN_PARAMS`. Call [`step`] once per `SAMPLE` seconds; the [crate's documentation](crate#signals) describes the signals (all absolute, in SI units) and the [life cycle](crate#life-cycle)."),
    ]
}

/// The doc-tested example: the controller against the crate's own nonlinear model.
fn example(c: &ir::Controller, explicit_f: bool, crate_name: &str, sp: Spelling) -> Vec<String> {
    let (rt, real) = (sp.runtime(), sp.name());
    let mut doc: Vec<String> = vec![
        String::new(),
        " # Example".into(),
        String::new(),
        " Stepping the controller against this crate's own nonlinear model for 20 samples:".into(),
        String::new(),
        " ```".into(),
        format!(" use {crate_name} as plant;"),
        format!(" use plant::{} as controller;", ident(&c.name)),
        format!(" use {rt}::backend::Backend;"),
        format!(" use {rt}::nalgebra::SVector;"),
        String::new(),
        " let mut ctrl = controller::new().expect(\"the design at DESIGN_PARAMS succeeds\");"
            .into(),
        " // The initial estimate: the operating point, with the first state displaced a little."
            .into(),
        " let mut x0 = controller::X_OP;".into(),
        " x0[0] += 0.01;".into(),
        " ctrl.set_state(&x0);".into(),
        " // The plant: the model's f and h integrated by RK4 between samples, for 20 samples."
            .into(),
        " let end = 20.0 * controller::SAMPLE;".into(),
        format!(" let no_change = |_: {real}, _: &mut plant::Params| {{}};"),
    ];
    if explicit_f {
        doc.push(" let f = plant::f;".into());
    } else {
        doc.extend([
            " // This plant's f solves M(q) q̈ = rhs and is `None` where M is singular.".into(),
            format!(" let f = |x: &[{real}; plant::N_STATES], u: &[{real}; plant::N_INPUTS], p: &plant::Params| {{"),
            format!("     plant::f(x, u, p).unwrap_or([{real}::NAN; plant::N_STATES])"),
            " };".into(),
        ]);
    }
    doc.extend([
        format!(" let mut rig = {rt}::sim::Rig::new(f, plant::h, no_change, controller::DESIGN_PARAMS, x0, controller::SAMPLE, end);"),
        " // Regulate to the operating point.".into(),
        " let w = controller::Y_OP;".into(),
        " let mut events = 0;".into(),
        " while let Some(t) = rig.tick() {".into(),
        "     let y = rig.read();".into(),
        "     let report = ctrl.step(t, &SVector::from(y), &SVector::from(w));".into(),
        format!("     let u: [{real}; plant::N_INPUTS] = report.output.u.into();"),
        "     assert!(u.iter().all(|v| v.is_finite()));".into(),
        "     events += usize::from(report.output.event);".into(),
        "     assert!(report.output.open_loop_interval >= 0.0);".into(),
        format!("     assert_ne!(report.estimator, {rt}::estimate::Status::NumericFailure);"),
        "     rig.write(&u);".into(),
        " }".into(),
        " assert!(events >= 1, \"the first sample is an event\");".into(),
        format!(" let theta: &[{real}] = ctrl.parameter_estimates();"),
        " assert!(theta.iter().all(|v| v.is_finite()));".into(),
        " assert_eq!(ctrl.redesign_failures, 0);".into(),
        " ```".into(),
    ]);
    doc
}

/// Doc lines with the prose (outside code fences) wrapped at `width` characters; list items
/// continue indented.
fn wrap_prose(lines: &[String], width: usize) -> Vec<String> {
    let mut out = Vec::new();
    let mut in_code = false;
    for line in lines {
        if line.trim_start().starts_with("```") {
            in_code = !in_code;
        }
        if in_code || line.chars().count() <= width {
            out.push(line.clone());
            continue;
        }
        let indent = if line.starts_with(" - ") { "   " } else { " " };
        let mut current = String::new();
        for word in line.split_whitespace() {
            if current.is_empty() {
                current.push(' ');
            } else if current.chars().count() + 1 + word.chars().count() > width {
                out.push(std::mem::take(&mut current));
                current.push_str(indent);
            } else {
                current.push(' ');
            }
            current.push_str(word);
        }
        out.push(current);
    }
    out
}
