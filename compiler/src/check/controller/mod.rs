//! Checking `controller` blocks: timing, LQR weights, hold, trigger, redesign and estimator.

mod estimator;
mod limits;
mod trigger;

use std::collections::BTreeMap;

use super::expr::{Binding, Scope};
use super::Checker;
use crate::diag::{Diagnostic, Span};
use crate::ir::{self, Mat};
use crate::syntax::ast::{self, Arg, ControllerStmt, Expr, ExprKind, Ident};

const CONTROLLER_STATEMENTS: &[(&str, &str)] = &[
    ("sample", "sample PERIOD"),
    ("params", "params SET [{ PARAM = VALUE, ... }]"),
    ("lqr", "lqr Q = MATRIX, R = MATRIX"),
    ("continuous", "continuous"),
    ("hold", "hold system_matched | hold tapping(p = P, N = N, horizon = T, cost = terminal|full)"),
    ("trigger", "trigger prediction_error|closed_loop_error|clock [on (STATES)] [weights Q_t] [threshold q] [min_interval T] [sampling_delay T]"),
    ("delay", "delay T"),
    ("integral", "integral on (OUTPUTS) [weight W | weight (W1, W2, ...)]"),
    ("constrain", "constrain NAME in (LO, HI) [soft WEIGHT]"),
    ("horizon", "horizon T [grid T]"),
    ("redesign", "redesign never|at_events|every_sample|spread"),
    ("design_model", "design_model PLANT"),
    ("safe_output", "safe_output VALUE"),
    ("scalar", "scalar f64|f32"),
    ("estimator", "estimator luenberger|kalman|ekf|ukf(alpha = A, beta = B, kappa = K) { ... }"),
];

const ESTIMATOR_ITEMS: &[(&str, &str)] = &[
    ("estimate", "estimate PARAM, PARAM [as value|factor] | estimate disturbance on INPUTS | estimate bias on OUTPUTS"),
    ("P0", "P0 = MATRIX"),
    ("Q", "Q = MATRIX"),
    ("R", "R = MATRIX"),
    ("x0", "x0 = (VALUES)"),
];

/// The statements of a controller, one slot each.
#[derive(Default)]
struct Slots<'a> {
    sample: Option<(&'a Expr, Span)>,
    params: Option<((&'a Ident, &'a [ast::Assign]), Span)>,
    lqr: Option<(&'a [ast::Assign], Span)>,
    continuous: Option<((), Span)>,
    hold: Option<(&'a Expr, Span)>,
    trigger: Option<(&'a ControllerStmt, Span)>,
    delay: Option<(&'a Expr, Span)>,
    integral: Option<(&'a ControllerStmt, Span)>,
    constrain: Vec<(&'a ControllerStmt, Span)>,
    horizon: Option<(&'a ControllerStmt, Span)>,
    redesign: Option<(&'a Ident, Span)>,
    design_model: Option<(&'a Ident, Span)>,
    safe_output: Option<(&'a Expr, Span)>,
    scalar: Option<(&'a Ident, Span)>,
    estimator: Option<(&'a ControllerStmt, Span)>,
}

impl Checker {
    pub(crate) fn check_controller(
        &mut self,
        block: &ast::Block<ControllerStmt>,
    ) -> Option<ir::Controller> {
        let before = self.diags.len();
        let s = self.slots(block);
        let target = block.targets.first()?;
        let names: Vec<String> = self.model.plants.iter().map(|p| p.name.clone()).collect();
        let Some(plant_idx) = self.model.plants.iter().position(|p| p.name == target.name) else {
            let refs: Vec<&str> = names.iter().map(String::as_str).collect();
            self.unknown("plant", target, &refs);
            return None;
        };
        let plant = self.model.plants[plant_idx].clone();
        let design_idx = match s.design_model {
            Some((id, _)) => self.design_model(id, &plant, &names)?,
            None => plant_idx,
        };
        let design = self.model.plants[design_idx].clone();
        let scope = self.numeric_scope(&plant, &format!("controller `{}`", block.name.name));
        let (param_set, params) = self.controller_params(s.params, &plant, &scope);
        let design_params = if design_idx == plant_idx {
            params.clone()
        } else {
            design.param_values(param_set.as_deref())
        };
        let mats = nominal_matrices(&design, &design_params);
        let (n, m) = (design.states.len(), design.inputs.len());

        let sample = self.sample(block, s.sample, &scope);
        let (lqr_q, lqr_r) = self.lqr(block, &s, n, m, &scope, &mats).unzip();
        self.controlled = plant.name.clone();
        let law = self.law(block, &s, &design, sample.unwrap_or(0.0), &scope, &mats);
        let estimator = s
            .estimator
            .and_then(|(stmt, span)| self.estimator(stmt, span, &plant, &params, &scope, &mats));
        let redesign = match s.redesign {
            None => ir::Redesign::Never,
            Some((id, span)) => self.redesign(id, span, &law, estimator.as_ref())?,
        };
        let safe_output = match s.safe_output {
            Some((e, _)) => self.vector(e, m, &scope, &mats, "the safe output")?,
            None => vec![0.0; m],
        };
        let delay = self.delay(s.delay, &scope, law.as_ref());
        let scalar = s
            .scalar
            .and_then(|(id, _)| self.scalar(id, &block.name.name));
        let integral = self.integral(s.integral.map(|i| i.0), &design, &scope, &mats);
        let limits = self.limits(&s, &plant, (law.as_ref(), sample), &scope, block.name.span);
        if estimator.is_none() && s.estimator.is_none() {
            self.full_state_outputs(block, &plant, &params);
        }
        if self.diags.len() != before {
            return None;
        }
        Some(ir::Controller {
            name: block.name.name.clone(),
            plant: ir::PlantId(plant_idx),
            design_plant: ir::PlantId(design_idx),
            param_set,
            params,
            sample: sample?,
            lqr_q: lqr_q?,
            lqr_r: lqr_r?,
            law: law?,
            delay: delay?,
            redesign,
            estimator,
            safe_output,
            scalar,
            integral: integral?,
            limits: limits?,
            span: block.name.span,
        })
    }

    /// `integral on (OUTPUTS) [weight W] [anti_windup …]`: each output once, with a positive
    /// weight (one for all, or one per output; default 1); none without the statement.
    fn integral(
        &mut self,
        stmt: Option<&ControllerStmt>,
        design: &ir::Plant,
        scope: &Scope,
        mats: &BTreeMap<String, Mat>,
    ) -> Option<ir::Integral> {
        let Some(stmt) = stmt else {
            return Some(ir::Integral::default());
        };
        let ControllerStmt::Integral {
            outputs,
            weight,
            anti_windup,
        } = stmt
        else {
            return None;
        };
        let conditional = match anti_windup {
            None => true,
            Some(id) if id.name == "conditional" => true,
            Some(id) if id.name == "none" => false,
            Some(id) => {
                self.unknown("anti-windup", id, &["conditional", "none"]);
                return None;
            }
        };
        let candidates: Vec<&str> = design.outputs.iter().map(String::as_str).collect();
        let mut found: Vec<(usize, Span)> = Vec::new();
        for o in outputs {
            let Some(i) = design.outputs.iter().position(|y| *y == o.name) else {
                self.unknown("output", o, &candidates);
                continue;
            };
            if let Some((_, first)) = found.iter().find(|(j, _)| *j == i) {
                let first = *first;
                self.diags.push(
                    Diagnostic::error(
                        o.span,
                        format!("output `{}` is integrated twice", o.name),
                        "second time",
                    )
                    .with_label(first, "first here"),
                );
                continue;
            }
            found.push((i, o.span));
        }
        let k = found.len();
        let weights = match weight {
            None => vec![1.0; k],
            Some(e) if matches!(e.kind, ExprKind::Tuple(_) | ExprKind::Matrix(_)) => {
                self.vector(e, k, scope, mats, "the integral weights")?
            }
            Some(e) => vec![self.constant(e, scope)?; k],
        };
        if let (Some(e), Some(w)) = (
            weight,
            weights.iter().find(|w| !(w.is_finite() && **w > 0.0)),
        ) {
            self.diags.push(
                Diagnostic::error(e.span, format!("an integral weight must be positive and finite, not {w}"), "not a weight")
                    .with_note("the weight is the LQR weight of the integrator state: larger removes an offset faster"),
            );
            return None;
        }
        (found.len() == outputs.len()).then(|| ir::Integral {
            outputs: found.iter().map(|f| f.0).zip(weights).collect(),
            anti_windup: conditional,
        })
    }

    /// `scalar f64|f32`, which every controller that states one must agree on: a crate
    /// computes in one scalar (build two models to mix them).
    fn scalar(&mut self, id: &Ident, controller: &str) -> Option<ir::Scalar> {
        let Some(scalar) = ir::Scalar::from_name(&id.name) else {
            self.unknown("scalar", id, &["f64", "f32"]);
            return None;
        };
        match &self.scalar {
            Some((first, other, at)) if *first != scalar => {
                let (first, other, at) = (*first, other.clone(), *at);
                self.diags.push(
                    Diagnostic::error(
                        id.span,
                        format!(
                            "controller `{controller}` asks for {} but `{other}` for {}",
                            scalar.name(),
                            first.name()
                        ),
                        "a generated crate computes in one scalar",
                    )
                    .with_label(at, format!("`{other}` asks for {} here", first.name()))
                    .with_note(
                        "put the controllers that need the other scalar in a model of their own, or build with `--scalar`",
                    ),
                );
                None
            }
            Some(_) => Some(scalar),
            None => {
                self.scalar = Some((scalar, controller.to_string(), id.span));
                Some(scalar)
            }
        }
    }

    /// The controller's design parameters: a parameter set with overrides, or the nominal
    /// values.
    fn controller_params(
        &mut self,
        given: Option<((&Ident, &[ast::Assign]), Span)>,
        plant: &ir::Plant,
        scope: &Scope,
    ) -> (Option<String>, Vec<f64>) {
        match given {
            Some(((set, overrides), _)) => (
                Some(set.name.clone()),
                self.param_set_values(plant, set, overrides, scope),
            ),
            None => (None, plant.param_values(None)),
        }
    }

    /// The delay t_d (0 without `delay`), below Δmin for an intermittent law.
    fn delay(
        &mut self,
        given: Option<(&Expr, Span)>,
        scope: &Scope,
        law: Option<&ir::Law>,
    ) -> Option<f64> {
        let Some((e, _)) = given else {
            return Some(0.0);
        };
        let delay = self.time(e, scope, "the delay", false)?;
        if let Some(law) = law {
            self.delay_within_interval(delay, e, law);
        }
        Some(delay)
    }

    /// The intermittent predictor (3.114) needs the delay t_d below Δmin.
    fn delay_within_interval(&mut self, delay: f64, e: &Expr, law: &ir::Law) {
        let Some(trigger) = law.trigger() else {
            return;
        };
        if delay >= trigger.min_interval {
            self.diags.push(
                Diagnostic::error(
                    e.span,
                    format!(
                        "the delay t_d = {delay} s is not shorter than the minimum open-loop interval Δmin = {} s",
                        trigger.min_interval
                    ),
                    "t_d ≥ Δmin",
                )
                .with_note("the intermittent predictor (3.114) needs t_d < Δmin: the open-loop interval must outlast the delay it predicts across; lengthen `min_interval` or reduce the delay"),
            );
        }
    }

    /// The sample period, which every controller must have.
    fn sample(
        &mut self,
        block: &ast::Block<ControllerStmt>,
        given: Option<(&Expr, Span)>,
        scope: &Scope,
    ) -> Option<f64> {
        match given {
            Some((e, _)) => self.time(e, scope, "the sample period", true),
            None => {
                self.diags.push(
                    Diagnostic::error(
                        block.name.span,
                        format!("controller `{}` has no sample period", block.name.name),
                        "no `sample`",
                    )
                    .with_note("add e.g. `sample 1 ms`"),
                );
                None
            }
        }
    }

    fn slots<'a>(&mut self, block: &'a ast::Block<ControllerStmt>) -> Slots<'a> {
        let mut s = Slots::default();
        for stmt in &block.stmts {
            let span = stmt.span;
            match &stmt.kind {
                ControllerStmt::Sample(e) => self.once(&mut s.sample, e, span, "`sample`"),
                ControllerStmt::Params { name, overrides } => self.once(
                    &mut s.params,
                    (name, overrides.as_slice()),
                    span,
                    "`params`",
                ),
                ControllerStmt::Lqr(a) => self.once(&mut s.lqr, a.as_slice(), span, "`lqr`"),
                ControllerStmt::Continuous => {
                    self.once(&mut s.continuous, (), span, "`continuous`")
                }
                ControllerStmt::Hold(e) => self.once(&mut s.hold, e, span, "`hold`"),
                ControllerStmt::Trigger { .. } => {
                    self.once(&mut s.trigger, &stmt.kind, span, "`trigger`")
                }
                ControllerStmt::Delay(e) => self.once(&mut s.delay, e, span, "`delay`"),
                ControllerStmt::Integral { .. } => {
                    self.once(&mut s.integral, &stmt.kind, span, "`integral`")
                }
                ControllerStmt::Constrain { .. } => s.constrain.push((&stmt.kind, span)),
                ControllerStmt::Horizon { .. } => {
                    self.once(&mut s.horizon, &stmt.kind, span, "`horizon`")
                }
                ControllerStmt::Redesign(id) => self.once(&mut s.redesign, id, span, "`redesign`"),
                ControllerStmt::DesignModel(id) => {
                    self.once(&mut s.design_model, id, span, "`design_model`")
                }
                ControllerStmt::SafeOutput(e) => {
                    self.once(&mut s.safe_output, e, span, "`safe_output`")
                }
                ControllerStmt::Scalar(id) => self.once(&mut s.scalar, id, span, "`scalar`"),
                ControllerStmt::Estimator { .. } => {
                    self.once(&mut s.estimator, &stmt.kind, span, "`estimator`")
                }
                ControllerStmt::Unknown(id) => {
                    self.unknown_statement(id, "controller", CONTROLLER_STATEMENTS)
                }
            }
        }
        s
    }

    /// Names usable in controller and scenario numbers: the plant's parameters (nominal values).
    pub(crate) fn numeric_scope(&self, plant: &ir::Plant, what: &str) -> Scope {
        let mut scope = Scope::new(what);
        for p in &plant.params {
            scope.bind(&p.name, Binding::Value(p.value));
        }
        scope
    }

    fn design_model(&mut self, id: &Ident, plant: &ir::Plant, names: &[String]) -> Option<usize> {
        let Some(i) = self.model.plants.iter().position(|p| p.name == id.name) else {
            let refs: Vec<&str> = names.iter().map(String::as_str).collect();
            self.unknown("plant", id, &refs);
            return None;
        };
        let d = &self.model.plants[i];
        let sizes = |p: &ir::Plant| (p.states.len(), p.inputs.len(), p.outputs.len());
        if sizes(d) != sizes(plant) {
            let (a, b) = (sizes(d), sizes(plant));
            self.diags.push(Diagnostic::error(
                id.span,
                format!("design model `{}` has {} states, {} inputs, {} outputs but plant `{}` has {}, {}, {}", d.name, a.0, a.1, a.2, plant.name, b.0, b.1, b.2),
                "sizes differ",
            ));
            return None;
        }
        Some(i)
    }

    fn lqr(
        &mut self,
        block: &ast::Block<ControllerStmt>,
        s: &Slots<'_>,
        n: usize,
        m: usize,
        scope: &Scope,
        mats: &BTreeMap<String, Mat>,
    ) -> Option<(Mat, Mat)> {
        let Some((assigns, span)) = s.lqr else {
            self.diags.push(
                Diagnostic::error(
                    block.name.span,
                    format!("controller `{}` has no LQR weights", block.name.name),
                    "no `lqr`",
                )
                .with_note(format!(
                    "add e.g. `lqr Q = diag({}), R = {}`",
                    vec!["1"; n].join(", "),
                    if m == 1 { "1" } else { "I" }
                )),
            );
            return None;
        };
        let (mut q, mut r) = (None, None);
        for a in assigns {
            match a.name.name.as_str() {
                "Q" => {
                    q = self
                        .matrix(&a.value, n, n, scope, mats, "the LQR weight Q")
                        .filter(|q| {
                            self.check_covariance(q, a.value.span, "the LQR weight Q", false)
                        })
                }
                "R" => {
                    r = self
                        .matrix(&a.value, m, m, scope, mats, "the LQR weight R")
                        .filter(|r| {
                            self.check_covariance(r, a.value.span, "the LQR weight R", true)
                        })
                }
                _ => self.unknown("LQR weight", &a.name, &["Q", "R"]),
            }
        }
        if q.is_none() && !assigns.iter().any(|a| a.name.name == "Q") {
            self.diags.push(Diagnostic::error(
                span,
                "`lqr` needs a state weight `Q`",
                "no Q",
            ));
        }
        if r.is_none() && !assigns.iter().any(|a| a.name.name == "R") {
            self.diags.push(Diagnostic::error(
                span,
                "`lqr` needs an input weight `R`",
                "no R",
            ));
        }
        Some((q?, r?))
    }

    fn law(
        &mut self,
        block: &ast::Block<ControllerStmt>,
        s: &Slots<'_>,
        plant: &ir::Plant,
        sample: f64,
        scope: &Scope,
        mats: &BTreeMap<String, Mat>,
    ) -> Option<ir::Law> {
        if let Some((_, span)) = s.continuous {
            for (what, other) in [
                ("hold", s.hold.map(|h| h.1)),
                ("trigger", s.trigger.map(|t| t.1)),
            ] {
                if let Some(o) = other {
                    self.diags.push(
                        Diagnostic::error(
                            o,
                            format!("a continuous controller has no {what}"),
                            "not used by CC",
                        )
                        .with_label(span, "declared continuous here"),
                    );
                }
            }
            return Some(ir::Law::Continuous);
        }
        let Some((hold_expr, _)) = s.hold else {
            self.diags.push(
                Diagnostic::error(block.name.span, format!("controller `{}` has no hold", block.name.name), "no `hold`")
                    .with_note("add `hold system_matched`, `hold tapping(p = 15, N = 2, horizon = 50 ms)` or write `continuous` for CC"),
            );
            return None;
        };
        let trigger = match s.trigger {
            Some((stmt, _)) => self.trigger(stmt, plant, sample, scope, mats)?,
            None => {
                self.diags.push(
                    Diagnostic::error(block.name.span, format!("intermittent controller `{}` has no trigger", block.name.name), "no `trigger`")
                        .with_note("add e.g. `trigger prediction_error on (theta) threshold 0.01 min_interval 250 ms`"),
                );
                return None;
            }
        };
        let hold = self.hold(hold_expr, &trigger, scope)?;
        Some(ir::Law::Intermittent { hold, trigger })
    }

    fn hold(&mut self, e: &Expr, trigger: &ir::Trigger, scope: &Scope) -> Option<ir::Hold> {
        let (name, args): (&Ident, &[Arg]) = match &e.kind {
            ExprKind::Var(id) => (id, &[]),
            ExprKind::Call(id, args) => (id, args),
            _ => return None,
        };
        match name.name.as_str() {
            "system_matched" if args.is_empty() => Some(ir::Hold::SystemMatched),
            "system_matched" => {
                self.diags.push(Diagnostic::error(
                    e.span,
                    "`system_matched` takes no arguments",
                    "remove the arguments",
                ));
                None
            }
            "tapping" => {
                let args = self.named_args(args, &["p", "N", "horizon", "cost"], "tapping")?;
                let p = match args.get("p") {
                    Some(v) => self.positive(v, scope, "the Laguerre pole p", true)?,
                    None => {
                        self.diags.push(
                            Diagnostic::error(
                                e.span,
                                "`tapping` needs the Laguerre pole `p`",
                                "no p",
                            )
                            .with_note("e.g. `tapping(p = 15, N = 2)`"),
                        );
                        return None;
                    }
                };
                let n = match args.get("N") {
                    Some(v) => {
                        let x = self.positive(v, scope, "N", true)?;
                        if x.fract() != 0.0 || x > 16.0 {
                            self.diags.push(Diagnostic::error(
                                v.span,
                                "N must be a whole number from 1 to 16",
                                format!("= {x}"),
                            ));
                            return None;
                        }
                        x as usize
                    }
                    None => 1,
                };
                let horizon = match args.get("horizon") {
                    Some(v) => self.time(v, scope, "the hold horizon", true)?,
                    None => trigger.min_interval,
                };
                let cost = match args.get("cost").map(|v| &v.kind) {
                    None => ir::HoldCost::Terminal,
                    Some(ExprKind::Var(id)) if id.name == "terminal" => ir::HoldCost::Terminal,
                    Some(ExprKind::Var(id)) if id.name == "full" => ir::HoldCost::Full,
                    Some(_) => {
                        let span = args.get("cost").map_or(e.span, |v| v.span);
                        self.diags.push(Diagnostic::error(
                            span,
                            "the hold cost is `terminal` (3.42) or `full` (3.41)",
                            "unknown cost",
                        ));
                        return None;
                    }
                };
                Some(ir::Hold::Tapping {
                    p,
                    n,
                    horizon,
                    cost,
                })
            }
            _ => {
                self.unknown("hold", name, &["system_matched", "tapping"]);
                None
            }
        }
    }

    /// Checks that every argument is named and known; returns them by name.
    fn named_args<'a>(
        &mut self,
        args: &'a [Arg],
        known: &[&str],
        what: &str,
    ) -> Option<BTreeMap<String, &'a Expr>> {
        let mut out = BTreeMap::new();
        let mut ok = true;
        for a in args {
            match &a.name {
                Some(n) if known.contains(&n.name.as_str()) => {
                    if out.insert(n.name.clone(), &a.value).is_some() {
                        self.diags.push(Diagnostic::error(
                            n.span,
                            format!("`{}` is given twice", n.name),
                            "second time",
                        ));
                        ok = false;
                    }
                }
                Some(n) => {
                    self.unknown(&format!("argument of `{what}`"), n, known);
                    ok = false;
                }
                None => {
                    self.diags.push(
                        Diagnostic::error(
                            a.value.span,
                            format!("arguments of `{what}` must be named"),
                            "positional argument",
                        )
                        .with_note(format!(
                            "write `{} = ...`",
                            known.first().unwrap_or(&"name")
                        )),
                    );
                    ok = false;
                }
            }
        }
        ok.then_some(out)
    }
}

impl Checker {
    /// A controller without an estimator feeds its law the measured outputs as the state, so
    /// they must be the whole state: C a permutation of the identity and D = 0.
    fn full_state_outputs(
        &mut self,
        block: &ast::Block<ControllerStmt>,
        plant: &ir::Plant,
        params: &[f64],
    ) {
        let order = plant.state_of_outputs(params);
        let n = plant.states.len();
        let mut seen = vec![false; n];
        let covered = order.len() == n
            && order.iter().all(|o| match o {
                Some(i) if !seen[*i] => {
                    seen[*i] = true;
                    true
                }
                _ => false,
            });
        if covered {
            return;
        }
        let missing: Vec<&str> = (0..n)
            .filter(|&i| !order.contains(&Some(i)))
            .map(|i| plant.states[i].as_str())
            .collect();
        let mut d = Diagnostic::error(
            block.name.span,
            format!(
                "controller `{}` has no estimator, but plant `{}`'s outputs are not its whole state",
                block.name.name, plant.name
            ),
            "no estimator",
        )
        .with_note(format!(
            "without an estimator the measured outputs ({}) are used as the state ({}); on a rig the missing states ({}) would stay at zero",
            plant.outputs.join(", "),
            plant.states.join(", "),
            if missing.is_empty() { "outputs that mix states".to_string() } else { missing.join(", ") }
        ));
        d = d.with_note(if plant.state_space().is_some() {
            "add an estimator (`estimator kalman { ... }`, `luenberger`, `ekf` or `ukf`), or measure every state (C a permutation of I, D = 0)".to_string()
        } else {
            format!(
                "add an estimator (`estimator ekf {{ P0 = 0.01 * I; Q = 1e-8 * I; R = 1e-4 * I }}`, or `kalman`, `luenberger`, `ukf`), or measure every state: `output {}`",
                plant.states.join(", ")
            )
        });
        self.diags.push(d);
    }
}

/// A, B, C, D of a state-space plant at the given parameters, by name, for use in weights.
fn nominal_matrices(plant: &ir::Plant, params: &[f64]) -> BTreeMap<String, Mat> {
    let mut out = BTreeMap::new();
    if let Some(s) = plant.state_space() {
        let env = ir::Env {
            params,
            ..Default::default()
        };
        for (name, m) in [("A", &s.a), ("B", &s.b), ("C", &s.c), ("D", &s.d)] {
            out.insert(
                name.to_string(),
                m.iter()
                    .map(|r| r.iter().map(|e| e.eval(&env)).collect())
                    .collect(),
            );
        }
    }
    out
}
