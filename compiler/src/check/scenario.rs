//! Checking `scenario` blocks: duration, references, parameter schedules, noise, disturbances.

use std::collections::BTreeMap;

use super::dims::Dim;
use super::expr::Scope;
use super::plant_dims::PlantDims;
use super::Checker;
use crate::diag::{Diagnostic, Span};
use crate::ir::{self, Signal};
use crate::syntax::ast::{self, Expr, ExprKind, ScenarioStmt};

const SCENARIO_STATEMENTS: &[(&str, &str)] = &[
    ("duration", "duration T"),
    ("params", "params SET [{ PARAM = VALUE, ... }]"),
    ("reference", "reference OUTPUT = VALUE | step(BEFORE, AFTER, at = T) | square(LOW, HIGH, period = T) | sine(AMPLITUDE, frequency = F)"),
    ("at", "at T set PARAM = | *= | += VALUE"),
    ("noise", "noise input SIGMA, actuator SIGMA, output SIGMA, seed N"),
    ("disturbance", "disturbance INPUT = SIGNAL"),
    ("pulse", "pulse INPUT = VALUE from T for DURATION"),
    ("pull", "pull LINK at (x, y, z) force (fx, fy, fz) from T for DURATION"),
    ("adapt", "adapt from T"),
    ("initial", "initial STATE = VALUE, ..."),
    ("window", "window NAME from T to T"),
    ("friction", "friction COORD = TORQUE"),
    ("backlash", "backlash COORD = WIDTH"),
    ("stop", "stop when |STATE| > VALUE (or STATE > VALUE, STATE < VALUE)"),
];

/// The estimated size of the traces of `controllers` over `duration` seconds, bytes (one row
/// per controller sample): what [`MAX_TRACE_BYTES`] bounds, for a scenario and for `icc run
/// --duration` alike.
pub fn trace_bytes(model: &ir::Model, controllers: &[ir::ControllerId], duration: f64) -> f64 {
    controllers
        .iter()
        .map(|&c| {
            let ctrl = &model.controllers[c];
            let p = model.plant_of(ctrl);
            let columns = 9 + 3 * p.states.len() + 2 * p.inputs.len() + 2 * p.outputs.len();
            duration / ctrl.sample.max(1e-9) * columns as f64 * TRACE_BYTES_PER_VALUE
        })
        .sum()
}

/// Longest scenario, s (about 11.6 days): every duration icc accepts, on the command line too.
pub const MAX_DURATION_S: f64 = 1e6;
/// Largest total size of a scenario's traces, bytes, estimated before the run.
pub const MAX_TRACE_BYTES: f64 = 2e9;
/// Bytes per value in a trace CSV, for the estimate (a value and its comma).
const TRACE_BYTES_PER_VALUE: f64 = 12.0;

/// What the statements of one scenario are checked against: its plant, with the names and
/// dimensions of its parts and the scope of its parameters.
pub(super) struct Context<'p> {
    pub(super) plant: &'p ir::Plant,
    pub(super) scope: Scope,
    pub(super) dims: PlantDims,
    outputs: Vec<&'p str>,
    inputs: Vec<&'p str>,
    params: Vec<&'p str>,
    pub(super) states: Vec<&'p str>,
}

/// A scenario as its statements fill it in: the duration once given, where each output's
/// reference was given, and every scheduled time (checked against the duration at the end).
struct Draft {
    scenario: ir::Scenario,
    duration: Option<f64>,
    reference_spans: Vec<Option<Span>>,
    times: Vec<(f64, Span)>,
}

impl Checker {
    /// The standard deviations of `noise input|output VALUE`, one per channel: one value for
    /// every channel (which must then share a dimension), or a tuple with one per channel
    /// (`noise output (1 mm, 0.1 deg)`), each checked against its channel's dimension.
    fn noise_levels(
        &mut self,
        value: &Expr,
        dims: &[Option<Dim>],
        names: &[&str],
        scope: &Scope,
        which: &str,
    ) -> Vec<f64> {
        let n = names.len();
        let ExprKind::Tuple(items) = &value.kind else {
            // One value stands for every channel, so it must fit each.
            for (d, name) in dims.iter().zip(names) {
                let what = format!(
                    "one {which} noise for every {which} (here `{name}`; write one per {which} as a tuple, `({})`, where they differ)",
                    vec!["σ"; n].join(", ")
                );
                if !self.slot(value, *d, &what) {
                    break;
                }
            }
            let what = format!("the {which} noise");
            let v = self.positive(value, scope, &what, false).unwrap_or(0.0);
            return vec![v; n];
        };
        if items.len() != n {
            self.diags.push(
                Diagnostic::error(
                    value.span,
                    format!(
                        "the {which} noise has {} entries, but the plant has {n} {which}s",
                        items.len()
                    ),
                    format!("expected {n}"),
                )
                .with_note(format!(
                    "one standard deviation per {which}, in order: {}",
                    names.join(", ")
                )),
            );
            return vec![0.0; n];
        }
        items
            .iter()
            .zip(names)
            .enumerate()
            .map(|(i, (e, name))| {
                let what = format!("the noise on {which} `{name}`");
                self.slot(e, dims.get(i).copied().flatten(), &what);
                self.positive(e, scope, &what, false).unwrap_or(0.0)
            })
            .collect()
    }

    pub(crate) fn check_scenario(
        &mut self,
        block: &ast::Block<ScenarioStmt>,
    ) -> Option<ir::Scenario> {
        let before = self.diags.len();
        let controllers = self.scenario_controllers(block)?;
        let first = &self.model.controllers[controllers[0]];
        let plant = self.model.plant_of(first).clone();
        let cx = Context {
            scope: self.numeric_scope(&plant, &format!("scenario `{}`", block.name.name)),
            dims: self.dims.get(&plant.name).cloned().unwrap_or_default(),
            outputs: plant.outputs.iter().map(String::as_str).collect(),
            inputs: plant.inputs.iter().map(String::as_str).collect(),
            params: plant.params.iter().map(|p| p.name.as_str()).collect(),
            states: plant.states.iter().map(String::as_str).collect(),
            plant: &plant,
        };
        let mut draft = Draft {
            scenario: ir::Scenario {
                name: block.name.name.clone(),
                duration: 0.0,
                params: plant.param_values(first.param_set.as_deref()),
                references: vec![Signal::Operating; plant.outputs.len()],
                changes: Vec::new(),
                noise: ir::Noise {
                    input: vec![0.0; plant.inputs.len()],
                    output: vec![0.0; plant.outputs.len()],
                    ..Default::default()
                },
                disturbances: Vec::new(),
                pulses: Vec::new(),
                pulls: Vec::new(),
                adapt_from: 0.0,
                initial: plant.equilibrium_state(),
                initial_given: vec![false; plant.states.len()],
                windows: Vec::new(),
                friction: Vec::new(),
                backlash: Vec::new(),
                stops: Vec::new(),
                span: block.name.span,
                controllers,
            },
            duration: None,
            reference_spans: vec![None; plant.outputs.len()],
            times: Vec::new(),
        };
        for stmt in &block.stmts {
            self.scenario_stmt(&cx, &mut draft, stmt);
        }
        let scenario = self.finish_scenario(block, draft)?;
        (self.diags.len() == before).then_some(scenario)
    }

    /// The controllers a scenario names, which must all control one plant; `None` if none is
    /// known.
    fn scenario_controllers(
        &mut self,
        block: &ast::Block<ScenarioStmt>,
    ) -> Option<Vec<ir::ControllerId>> {
        let names: Vec<String> = self
            .model
            .controllers
            .iter()
            .map(|c| c.name.clone())
            .collect();
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        let mut controllers = Vec::new();
        for t in &block.targets {
            match self.model.controllers.iter().position(|c| c.name == t.name) {
                Some(i) => controllers.push(ir::ControllerId(i)),
                None => self.unknown("controller", t, &refs),
            }
        }
        let plant = self.model.controllers[*controllers.first()?].plant;
        for (&c, t) in controllers.iter().zip(&block.targets) {
            if self.model.controllers[c].plant != plant {
                self.diags.push(
                    Diagnostic::error(
                        t.span,
                        "controllers compared in one scenario must control the same plant",
                        "another plant",
                    )
                    .with_note(format!(
                        "`{}` controls `{}`",
                        t.name,
                        self.model.plant_of(&self.model.controllers[c]).name
                    )),
                );
            }
        }
        Some(controllers)
    }

    /// One statement of a scenario, into the draft.
    fn scenario_stmt(&mut self, cx: &Context, draft: &mut Draft, stmt: &ast::Stmt<ScenarioStmt>) {
        let scope = &cx.scope;
        let sc = &mut draft.scenario;
        match &stmt.kind {
            ScenarioStmt::Duration(e) => draft.duration = self.time(e, scope, "the duration", true),
            ScenarioStmt::Params { name, overrides } => {
                sc.params = self.param_set_values(cx.plant, name, overrides, scope)
            }
            ScenarioStmt::Reference { output, value } => self.reference(cx, draft, output, value),
            ScenarioStmt::At {
                time,
                target,
                op,
                value,
            } => self.param_change(cx, draft, time, target, op, value),
            ScenarioStmt::Noise(items) => {
                for (key, value) in items {
                    self.noise(cx, &mut sc.noise, key, value);
                }
            }
            ScenarioStmt::Disturbance { input, value } => self.disturbance(cx, sc, input, value),
            ScenarioStmt::Pulse {
                input,
                value,
                from,
                duration,
            } => self.pulse(cx, draft, input, value, from, duration),
            ScenarioStmt::Pull {
                link,
                point,
                force,
                from,
                duration,
            } => self.pull(cx, sc, stmt.span, link, [point, force], from, duration),
            ScenarioStmt::Adapt(e) => {
                sc.adapt_from = self
                    .time(e, scope, "the adaptation start", false)
                    .unwrap_or(0.0)
            }
            ScenarioStmt::Initial(assigns) => self.initial(cx, sc, assigns),
            ScenarioStmt::Window { name, from, to } => self.window(cx, draft, name, from, to),
            ScenarioStmt::Friction { joint, value } => {
                if let Some(f) = self.joint_effect(cx, joint, value, true) {
                    sc.friction.push(f)
                }
            }
            ScenarioStmt::Backlash { joint, value } => {
                if let Some(b) = self.joint_effect(cx, joint, value, false) {
                    sc.backlash.push(b)
                }
            }
            ScenarioStmt::Stop {
                state,
                abs,
                above,
                value,
                ..
            } => {
                if let Some(stop) = self.stop(cx, state, (*abs, *above), value) {
                    sc.stops.push(stop);
                }
            }
            ScenarioStmt::Unknown(id) => {
                self.unknown_statement(id, "scenario", SCENARIO_STATEMENTS)
            }
        }
    }

    /// `initial STATE = VALUE, ...`.
    fn initial(&mut self, cx: &Context, sc: &mut ir::Scenario, assigns: &[ast::Assign]) {
        for a in assigns {
            match cx.states.iter().position(|s| *s == a.name.name) {
                Some(i) => {
                    let what = format!("the initial value of `{}`", a.name.name);
                    self.slot(&a.value, cx.dims.states[i], &what);
                    if let Some(v) = self.constant(&a.value, &cx.scope) {
                        sc.initial[i] = v;
                        sc.initial_given[i] = true;
                    }
                }
                None => self.unknown("state", &a.name, &cx.states),
            }
        }
    }

    /// `disturbance INPUT = SIGNAL`.
    fn disturbance(
        &mut self,
        cx: &Context,
        sc: &mut ir::Scenario,
        input: &ast::Ident,
        value: &Expr,
    ) {
        match cx.inputs.iter().position(|u| *u == input.name) {
            Some(i) => {
                let what = format!("the disturbance on `{}`", input.name);
                self.signal_dims(value, cx.dims.inputs.get(i).copied().flatten(), &what);
                if let Some(s) = self.signal(value, &cx.scope) {
                    sc.disturbances.push((i, s));
                }
            }
            None => self.unknown("input", input, &cx.inputs),
        }
    }

    /// `reference OUTPUT = SIGNAL`, at most once per output.
    fn reference(&mut self, cx: &Context, draft: &mut Draft, output: &ast::Ident, value: &Expr) {
        let Some(i) = cx.outputs.iter().position(|o| *o == output.name) else {
            self.unknown("output", output, &cx.outputs);
            return;
        };
        if let Some(first) = draft.reference_spans[i] {
            self.diags.push(
                Diagnostic::error(
                    output.span,
                    format!("reference for `{}` is given twice", output.name),
                    "second time",
                )
                .with_label(first, "first given here"),
            );
        }
        draft.reference_spans[i] = Some(output.span);
        let what = format!("the reference for `{}`", output.name);
        self.signal_dims(value, cx.dims.outputs.get(i).copied().flatten(), &what);
        if let Some(s) = self.signal(value, &cx.scope) {
            draft.scenario.references[i] = s;
        }
    }

    /// `at T set PARAM = | *= | += VALUE`: a scheduled change of the true plant.
    fn param_change(
        &mut self,
        cx: &Context,
        draft: &mut Draft,
        time: &Expr,
        target: &ast::Ident,
        op: &str,
        value: &Expr,
    ) {
        let t = self.time(time, &cx.scope, "the time of a change", false);
        let Some(i) = cx.params.iter().position(|p| *p == target.name) else {
            self.unknown("parameter", target, &cx.params);
            return;
        };
        let op = match op {
            "*=" => ir::ChangeOp::Scale,
            "+=" => ir::ChangeOp::Add,
            _ => ir::ChangeOp::Set,
        };
        let want = match op {
            ir::ChangeOp::Scale => Some(Dim::NONE),
            _ => cx.dims.params.get(i).copied().flatten(),
        };
        self.slot(value, want, &format!("the change of `{}`", target.name));
        if let (Some(t), Some(v)) = (t, self.constant(value, &cx.scope)) {
            draft.times.push((t, time.span));
            draft.scenario.changes.push(ir::ParamChange {
                time: t,
                param: i,
                op,
                value: v,
            });
        }
    }

    /// One item of `noise input SIGMA, actuator SIGMA, output SIGMA, seed N`.
    fn noise(&mut self, cx: &Context, noise: &mut ir::Noise, key: &ast::Ident, value: &Expr) {
        let scope = &cx.scope;
        match key.name.as_str() {
            "input" => {
                noise.input = self.noise_levels(value, &cx.dims.inputs, &cx.inputs, scope, "input")
            }
            "output" => {
                noise.output =
                    self.noise_levels(value, &cx.dims.outputs, &cx.outputs, scope, "output")
            }
            "actuator" => {
                self.slot(value, cx.dims.actuator, "the actuator noise");
                noise.actuator = self
                    .positive(value, scope, "the actuator noise", false)
                    .unwrap_or(0.0);
                if cx.plant.actuator.is_none() {
                    self.diags.push(
                        Diagnostic::error(
                            key.span,
                            "actuator noise needs an `actuator` map on the plant",
                            "no actuator here",
                        )
                        .with_note("use `noise input SIGMA` for noise on the model input u"),
                    );
                }
            }
            _ => {
                let s = self
                    .positive(value, scope, "the seed", false)
                    .unwrap_or(0.0);
                if s.fract() != 0.0 || s > 9.0e15 {
                    self.diags.push(Diagnostic::error(
                        value.span,
                        "the seed must be a whole number",
                        format!("= {s}"),
                    ));
                }
                noise.seed = s as u64;
            }
        }
    }

    /// `pulse INPUT = VALUE from T for DURATION`.
    fn pulse(
        &mut self,
        cx: &Context,
        draft: &mut Draft,
        input: &ast::Ident,
        value: &Expr,
        from: &Expr,
        duration: &Expr,
    ) {
        let i = cx.inputs.iter().position(|u| *u == input.name);
        match i {
            None => self.unknown("input", input, &cx.inputs),
            Some(i) => {
                let what = format!("the pulse on `{}`", input.name);
                self.slot(value, cx.dims.inputs[i], &what);
            }
        }
        let (v, f, d) = (
            self.constant(value, &cx.scope),
            self.time(from, &cx.scope, "the pulse start", false),
            self.time(duration, &cx.scope, "the pulse length", true),
        );
        if let (Some(input), Some(value), Some(f), Some(duration)) = (i, v, f, d) {
            draft.times.push((f, from.span));
            draft.scenario.pulses.push(ir::Pulse {
                input,
                value,
                from: f,
                duration,
            });
        }
    }

    /// `pull LINK at (x, y, z) force (fx, fy, fz) from T for DURATION`, on a chain only.
    #[allow(clippy::too_many_arguments)]
    fn pull(
        &mut self,
        cx: &Context,
        sc: &mut ir::Scenario,
        span: Span,
        link: &ast::Ident,
        [point, force]: [&Expr; 2],
        from: &Expr,
        duration: &Expr,
    ) {
        let Some(chain) = cx.plant.chain() else {
            self.diags.push(Diagnostic::error(
                span,
                "`pull` applies a force to a chain link; this plant is not a chain",
                "not a chain",
            ));
            return;
        };
        let links: Vec<&str> = chain.links.iter().map(|l| l.name.as_str()).collect();
        let li = links.iter().position(|l| *l == link.name);
        if li.is_none() {
            self.unknown("link", link, &links);
        }
        let none = BTreeMap::new();
        self.each_entry(point, Some(Dim::LENGTH), "the point of a pull");
        self.each_entry(force, Some(Dim::FORCE), "the force of a pull");
        let p = self.vector(point, 3, &cx.scope, &none, "the point");
        let fv = self.vector(force, 3, &cx.scope, &none, "the force");
        let (f, d) = (
            self.time(from, &cx.scope, "the pull start", false),
            self.time(duration, &cx.scope, "the pull length", true),
        );
        if let (Some(link), Some(p), Some(fv), Some(from), Some(duration)) = (li, p, fv, f, d) {
            sc.pulls.push(ir::Pull {
                link,
                point: [p[0], p[1], p[2]],
                force: [fv[0], fv[1], fv[2]],
                from,
                duration,
            });
        }
    }

    /// `window NAME from T to T`: a named, non-empty analysis window.
    fn window(
        &mut self,
        cx: &Context,
        draft: &mut Draft,
        name: &ast::Ident,
        from: &Expr,
        to: &Expr,
    ) {
        let (f, t) = (
            self.time(from, &cx.scope, "the window start", false),
            self.time(to, &cx.scope, "the window end", true),
        );
        let windows = &mut draft.scenario.windows;
        if let Some(w) = windows.iter().find(|w| w.name == name.name) {
            self.diags.push(Diagnostic::error(
                name.span,
                format!("window `{}` is defined twice", w.name),
                "second definition",
            ));
        } else if let (Some(f), Some(t)) = (f, t) {
            if f >= t {
                self.diags.push(Diagnostic::error(
                    from.span.to(to.span),
                    format!("window `{}` is empty", name.name),
                    format!("{f} s ≥ {t} s"),
                ));
            } else {
                draft.times.push((t, to.span));
                windows.push(ir::Window {
                    name: name.name.clone(),
                    from: f,
                    to: t,
                });
            }
        }
    }

    /// `friction COORD = TORQUE` (`is_friction`) or `backlash COORD = WIDTH`: the coordinate's
    /// index and the value.
    fn joint_effect(
        &mut self,
        cx: &Context,
        joint: &ast::Ident,
        value: &Expr,
        is_friction: bool,
    ) -> Option<(usize, f64)> {
        let coords = &cx.states[..cx.plant.coord_count()];
        let Some(i) = coords.iter().position(|c| *c == joint.name) else {
            self.unknown("coordinate", joint, coords);
            return None;
        };
        let what = if is_friction {
            "the Coulomb friction"
        } else {
            "the backlash width"
        };
        // Friction is a generalised force on the coordinate (an energy per unit of it: N·m on
        // an angle, N on a length); play has the coordinate's dimension.
        let coord = cx.dims.states.get(i).copied().flatten();
        let want = if is_friction {
            coord.map(|d| Dim::ENERGY.plus(d.times(-1.0)))
        } else {
            coord
        };
        self.slot(value, want, &format!("{what} on `{}`", joint.name));
        self.positive(value, &cx.scope, what, false).map(|v| (i, v))
    }

    /// The draft as a scenario, once its duration is known and within the limits: at most
    /// [`MAX_DURATION_S`], traces of at most [`MAX_TRACE_BYTES`], nothing scheduled after the
    /// end.
    fn finish_scenario(
        &mut self,
        block: &ast::Block<ScenarioStmt>,
        draft: Draft,
    ) -> Option<ir::Scenario> {
        let duration_stmt = block
            .stmts
            .iter()
            .find(|s| matches!(s.kind, ScenarioStmt::Duration(_)));
        let Some(duration) = draft.duration else {
            if duration_stmt.is_none() {
                self.diags.push(
                    Diagnostic::error(
                        block.name.span,
                        format!("scenario `{}` has no duration", block.name.name),
                        "no `duration`",
                    )
                    .with_note("add e.g. `duration 30 s`"),
                );
            }
            return None;
        };
        let duration_span = duration_stmt.map_or(block.name.span, |s| s.span);
        let mut scenario = draft.scenario;
        scenario.duration = duration;
        if !self.within_limits(&scenario, duration_span) {
            return None;
        }
        for (t, span) in draft.times {
            if t > duration {
                self.diags.push(Diagnostic::error(
                    span,
                    format!("{t} s lies after the end of the scenario ({duration} s)"),
                    "after the end",
                ));
            }
        }
        scenario.changes.sort_by(|a, b| a.time.total_cmp(&b.time));
        Some(scenario)
    }

    /// Whether the scenario's duration and its traces' estimated size (one row per controller
    /// sample, before anything runs) are within the limits; a diagnostic at `span` if not.
    fn within_limits(&mut self, scenario: &ir::Scenario, span: Span) -> bool {
        let duration = scenario.duration;
        if duration > MAX_DURATION_S {
            self.diags.push(
                Diagnostic::error(
                    span,
                    format!("a scenario lasts at most {MAX_DURATION_S:e} s"),
                    format!("{duration:e} s"),
                )
                .with_note("the limit keeps every simulated time and sample count exact"),
            );
            return false;
        }
        let trace_bytes = trace_bytes(&self.model, &scenario.controllers, duration);
        if trace_bytes > MAX_TRACE_BYTES {
            self.diags.push(
                Diagnostic::error(
                    span,
                    format!(
                        "the traces of this scenario would take about {:.1} GB, more than the limit of {:.0} GB",
                        trace_bytes / 1e9,
                        MAX_TRACE_BYTES / 1e9
                    ),
                    "too long for the sample period",
                )
                .with_note("shorten the duration, or lengthen the controllers' sample period"),
            );
            return false;
        }
        true
    }

    /// The levels of a signal (`square(LOW, HIGH, ...)`, `step(BEFORE, AFTER, ...)`, the
    /// amplitude of `sine` and `noise`, or a constant) must have the dimension `want`.
    fn signal_dims(&mut self, e: &Expr, want: Option<Dim>, what: &str) {
        match &e.kind {
            ExprKind::Call(_, args) => {
                for a in args.iter().filter(|a| a.name.is_none()) {
                    self.slot(&a.value, want, what);
                }
            }
            _ => {
                self.slot(e, want, what);
            }
        }
    }

    fn signal(&mut self, e: &Expr, scope: &Scope) -> Option<Signal> {
        let ExprKind::Call(f, args) = &e.kind else {
            return self.constant(e, scope).map(Signal::Constant);
        };
        let (pos, named): (Vec<&ast::Arg>, Vec<&ast::Arg>) =
            args.iter().partition(|a| a.name.is_none());
        let spec: (&[&str], &[&str]) = match f.name.as_str() {
            "step" => (&["before", "after"], &["at"]),
            "square" => (&["low", "high"], &["period"]),
            "sine" => (&["amplitude"], &["frequency"]),
            "noise" => (&["sigma"], &[]),
            _ => {
                let mut d = Diagnostic::error(
                    f.span,
                    format!("unknown signal `{}`", f.name),
                    "not a signal",
                )
                .with_note(
                    "signals are a constant, step(...), square(...), sine(...) and noise(...)",
                );
                if let Some(s) = crate::diag::suggest(&f.name, ["step", "square", "sine", "noise"])
                {
                    d = d.with_note(format!("did you mean `{s}`?"));
                }
                self.diags.push(d);
                return None;
            }
        };
        let values = self.signal_args(e, f, &pos, &named, spec)?;
        let num = |this: &mut Self, k: &str| this.constant(values[k], scope);
        Some(match f.name.as_str() {
            "step" => Signal::Step {
                before: num(self, "before")?,
                after: num(self, "after")?,
                at: self.time(values["at"], scope, "the step time", false)?,
            },
            "square" => Signal::Square {
                low: num(self, "low")?,
                high: num(self, "high")?,
                period: self.time(values["period"], scope, "the period", true)?,
            },
            "sine" => Signal::Sine {
                amplitude: num(self, "amplitude")?,
                frequency: self.positive(values["frequency"], scope, "the frequency", true)?,
            },
            _ => Signal::Noise {
                sigma: self.positive(values["sigma"], scope, "the noise level", false)?,
            },
        })
    }
    /// The arguments of signal `f`, positional and named, by name: every one of `spec` (its
    /// levels, then its timing) given once.
    fn signal_args<'e>(
        &mut self,
        e: &Expr,
        f: &ast::Ident,
        pos: &[&'e ast::Arg],
        named: &[&'e ast::Arg],
        spec: (&[&'static str], &[&'static str]),
    ) -> Option<BTreeMap<&'static str, &'e Expr>> {
        let mut values: BTreeMap<&'static str, &'e Expr> = BTreeMap::new();
        for (a, key) in pos.iter().zip(spec.0.iter().chain(spec.1)) {
            values.insert(key, &a.value);
        }
        for a in named {
            let Some(n) = &a.name else { continue };
            match spec.0.iter().chain(spec.1).find(|k| **k == n.name) {
                Some(k) => {
                    values.insert(k, &a.value);
                }
                None => {
                    let keys: Vec<&str> = spec.0.iter().chain(spec.1).copied().collect();
                    self.unknown(&format!("argument of `{}`", f.name), n, &keys);
                    return None;
                }
            }
        }
        let all: Vec<&str> = spec.0.iter().chain(spec.1).copied().collect();
        if pos.len() > all.len() {
            self.diags.push(Diagnostic::error(
                e.span,
                format!("`{}` takes {} arguments", f.name, all.len()),
                "too many arguments",
            ));
            return None;
        }
        for k in &all {
            if !values.contains_key(k) {
                self.diags.push(
                    Diagnostic::error(
                        e.span,
                        format!("`{}` needs `{k}`", f.name),
                        format!("no `{k}`"),
                    )
                    .with_note(format!(
                        "write `{}({})`",
                        f.name,
                        all.iter()
                            .map(|a| format!("{a} = ..."))
                            .collect::<Vec<_>>()
                            .join(", ")
                    )),
                );
                return None;
            }
        }
        Some(values)
    }
}
