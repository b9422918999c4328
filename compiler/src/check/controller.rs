//! Checking `controller` blocks: timing, LQR weights, hold, trigger, redesign and estimator.

use std::collections::BTreeMap;

use super::expr::{Binding, Scope};
use super::Checker;
use crate::diag::{Diagnostic, Span};
use crate::ir::{self, Mat, PlantKind};
use crate::syntax::ast::{self, Arg, ControllerStmt, EstimatorItem, Expr, ExprKind, Ident};

const CONTROLLER_STATEMENTS: &[(&str, &str)] = &[
    ("sample", "sample PERIOD"),
    ("params", "params SET [{ PARAM = VALUE, ... }]"),
    ("lqr", "lqr Q = MATRIX, R = MATRIX"),
    ("continuous", "continuous"),
    ("hold", "hold system_matched | hold tapping(p = P, N = N, horizon = T, cost = terminal|full)"),
    ("trigger", "trigger prediction_error|closed_loop_error|clock [on (STATES)] [weights Q_t] [threshold q] [min_interval T] [sampling_delay T]"),
    ("delay", "delay T"),
    ("redesign", "redesign never|at_events|every_sample"),
    ("design_model", "design_model PLANT"),
    ("safe_output", "safe_output VALUE"),
    ("estimator", "estimator luenberger|kalman|ekf|ukf(alpha = A, beta = B, kappa = K) { ... }"),
];

const ESTIMATOR_ITEMS: &[(&str, &str)] = &[
    ("estimate", "estimate PARAM, PARAM [as value|factor]"),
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
    redesign: Option<(&'a Ident, Span)>,
    design_model: Option<(&'a Ident, Span)>,
    safe_output: Option<(&'a Expr, Span)>,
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
        let (param_set, params) = match s.params {
            Some(((set, overrides), _)) => {
                if !plant.param_sets.contains_key(&set.name) {
                    let sets: Vec<&str> = plant.param_sets.keys().map(String::as_str).collect();
                    self.unknown("parameter set", set, &sets);
                }
                let mut values = plant.param_values(Some(&set.name));
                for (i, v) in self.overrides(overrides, &plant.params, &scope) {
                    values[i] = v;
                }
                (Some(set.name.clone()), values)
            }
            None => (None, plant.param_values(None)),
        };
        let design_params = if design_idx == plant_idx {
            params.clone()
        } else {
            design.param_values(param_set.as_deref())
        };
        let mats = nominal_matrices(&design, &design_params);
        let (n, m) = (design.states.len(), design.inputs.len());

        let sample = match s.sample {
            Some((e, _)) => self.time(e, &scope, "the sample period", true),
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
        };
        let (lqr_q, lqr_r) = self.lqr(block, &s, n, m, &scope, &mats).unzip();
        let delay = s
            .delay
            .map_or(Some(0.0), |(e, _)| self.time(e, &scope, "the delay", false));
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
        if let (Some(delay), Some((e, _)), Some(ir::Law::Intermittent { trigger, .. })) =
            (delay, s.delay, law.as_ref())
        {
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
        if estimator.is_none() && s.estimator.is_none() {
            self.full_state_outputs(block, &plant, &params);
        }
        if self.diags.len() != before {
            return None;
        }
        Some(ir::Controller {
            name: block.name.name.clone(),
            plant: plant_idx,
            design_plant: design_idx,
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
            span: block.name.span,
        })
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
                ControllerStmt::Redesign(id) => self.once(&mut s.redesign, id, span, "`redesign`"),
                ControllerStmt::DesignModel(id) => {
                    self.once(&mut s.design_model, id, span, "`design_model`")
                }
                ControllerStmt::SafeOutput(e) => {
                    self.once(&mut s.safe_output, e, span, "`safe_output`")
                }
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

    fn trigger(
        &mut self,
        stmt: &ControllerStmt,
        plant: &ir::Plant,
        sample: f64,
        scope: &Scope,
        mats: &BTreeMap<String, Mat>,
    ) -> Option<ir::Trigger> {
        let ControllerStmt::Trigger { kind, on, clauses } = stmt else {
            return None;
        };
        let kind_v = match kind.name.as_str() {
            "prediction_error" => ir::TriggerKind::PredictionError,
            "closed_loop_error" => ir::TriggerKind::ClosedLoopError,
            "clock" => ir::TriggerKind::Clock,
            _ => {
                self.unknown(
                    "trigger",
                    kind,
                    &["prediction_error", "closed_loop_error", "clock"],
                );
                return None;
            }
        };
        let n = plant.states.len();
        let mut weights = None;
        if let Some(on) = on {
            let mut w = vec![vec![0.0; n]; n];
            let states: Vec<&str> = plant.states.iter().map(String::as_str).collect();
            for id in on {
                match states.iter().position(|s| *s == id.name) {
                    Some(i) => w[i][i] = 1.0,
                    None => self.unknown("state", id, &states),
                }
            }
            weights = Some(w);
        }
        let (mut threshold, mut min_interval, mut sampling_delay) = (None, None, 0.0);
        let mut per_state: Option<(Vec<f64>, &[Expr], Span)> = None;
        let mut scalar_threshold: Option<&Expr> = None;
        let explicit_weights = clauses.iter().any(|(k, _)| k.name == "weights");
        // A clause that is given but invalid has been reported; it is not also "missing".
        let given = |k: &str| clauses.iter().any(|(key, _)| key.name == k);
        let (has_threshold, has_min_interval) = (given("threshold"), given("min_interval"));
        for (key, value) in clauses {
            match key.name.as_str() {
                "threshold" => {
                    threshold = match &value.kind {
                        ExprKind::Tuple(items) => {
                            let q: Option<Vec<f64>> = items
                                .iter()
                                .map(|x| self.positive(x, scope, "a threshold", true))
                                .collect();
                            per_state = q.map(|q| (q, items.as_slice(), value.span));
                            per_state.as_ref().map(|p| p.0[0])
                        }
                        _ => {
                            scalar_threshold = Some(value);
                            self.positive(value, scope, "the threshold q", false)
                        }
                    }
                }
                "min_interval" => {
                    min_interval = self.time(value, scope, "the minimum open-loop interval", true)
                }
                "sampling_delay" => {
                    sampling_delay = self
                        .time(value, scope, "the sampling delay", false)
                        .unwrap_or(0.0)
                }
                _ => {
                    if weights.is_some() {
                        self.diags.push(Diagnostic::error(
                            key.span,
                            "give either `on (...)` or `weights`, not both",
                            "second weighting",
                        ));
                    }
                    weights = self
                        .matrix(value, n, n, scope, mats, "the trigger weight Q_t")
                        .filter(|w| {
                            self.check_covariance(w, value.span, "the trigger weight Q_t", false)
                        });
                }
            }
        }
        let threshold = match (kind_v, threshold) {
            (ir::TriggerKind::Clock, Some(_)) => {
                self.diags.push(Diagnostic::error(
                    kind.span,
                    "a clock trigger has no threshold",
                    "clock-driven (q = 0)",
                ));
                return None;
            }
            (ir::TriggerKind::Clock, None) => 0.0,
            (_, Some(q)) => q,
            (_, None) if has_threshold => return None,
            (_, None) => {
                self.diags.push(
                    Diagnostic::error(
                        kind.span,
                        "an event trigger needs a `threshold`",
                        "no threshold",
                    )
                    .with_note("`threshold 0` gives clock-driven IC"),
                );
                return None;
            }
        };
        let Some(min_interval) = min_interval else {
            if has_min_interval {
                return None;
            }
            self.diags.push(Diagnostic::error(
                kind.span,
                "the trigger needs a `min_interval` (Δmin)",
                "no min_interval",
            ));
            return None;
        };
        if sample > 0.0 && min_interval < sample * (1.0 - 1e-9) {
            self.diags.push(Diagnostic::error(
                kind.span,
                format!("Δmin = {min_interval} s is shorter than the sample period {sample} s"),
                "Δmin < sample",
            ));
            return None;
        }
        if let Some((_, value)) = clauses.iter().find(|(k, _)| k.name == "sampling_delay") {
            if sampling_delay >= min_interval {
                self.diags.push(
                    Diagnostic::error(
                        value.span,
                        format!(
                            "the sampling delay Δs = {sampling_delay} s is not shorter than Δmin = {min_interval} s"
                        ),
                        "Δs ≥ Δmin",
                    )
                    .with_note("the sample that closes the loop is taken Δs after an event, inside the open-loop interval: Δs < Δmin"),
                );
                return None;
            }
        }
        let mut weights = weights.unwrap_or_else(|| {
            (0..n)
                .map(|i| (0..n).map(|j| f64::from(u8::from(i == j))).collect())
                .collect()
        });
        // The states the trigger compares, and what the dimensional analysis knows of them.
        let compared: Vec<usize> = (0..n).filter(|&i| weights[i][i] != 0.0).collect();
        let dims = self.dims.get(&self.controlled).cloned().unwrap_or_default();
        let state_dim = |i: usize| dims.states.get(i).copied().flatten();
        if let Some((q, items, span)) = &per_state {
            if explicit_weights || q.len() != compared.len() {
                self.diags.push(
                    Diagnostic::error(
                        *span,
                        format!(
                            "{} thresholds given for the {} states the trigger compares ({})",
                            q.len(),
                            compared.len(),
                            compared.iter().map(|&i| plant.states[i].as_str()).collect::<Vec<_>>().join(", ")
                        ),
                        "one threshold per state",
                    )
                    .with_note("per-state thresholds go with `on (STATES)` (or all states), not with `weights`"),
                );
                return None;
            }
            let mut ok = true;
            for ((&i, e), &qi) in compared.iter().zip(items.iter()).zip(q) {
                ok &= self.slot(
                    e,
                    state_dim(i),
                    &format!("the threshold for `{}`", plant.states[i]),
                );
                // eᵀ Q_t e ≥ q₁² with Q_t = diag((q₁/q_i)²): the same events as Σ (e_i/q_i)² ≥ 1.
                weights[i][i] = (q[0] / qi).powi(2);
            }
            if !ok {
                return None;
            }
        } else if let (Some(e), false) = (scalar_threshold, explicit_weights) {
            let known: Vec<(usize, crate::check::dims::Dim)> = compared
                .iter()
                .filter_map(|&i| state_dim(i).map(|d| (i, d)))
                .collect();
            if let Some(&(i0, d0)) = known.first() {
                if let Some(&(i1, d1)) = known.iter().find(|(_, d)| !d.same(d0)) {
                    let spell = |i: usize, d: crate::check::dims::Dim| {
                        format!("`{}` ({})", plant.states[i], d.unit().unwrap_or("?"))
                    };
                    self.diags.push(
                        Diagnostic::error(
                            e.span,
                            format!(
                                "one threshold for states of different dimensions: {} is {d0}, {} is {d1}",
                                plant.states[i0], plant.states[i1]
                            ),
                            "one threshold for all",
                        )
                        .with_note(format!(
                            "give one threshold per compared state, in their units, e.g. `threshold ({})` for {}",
                            compared
                                .iter()
                                .map(|&i| match state_dim(i).and_then(|d| d.unit()) {
                                    Some("rad") => "1 deg".to_string(),
                                    Some("rad/s") => "1 deg/s".to_string(),
                                    Some(u) => format!("0.01 {u}"),
                                    None => "0.01".to_string(),
                                })
                                .collect::<Vec<_>>()
                                .join(", "),
                            compared.iter().map(|&i| plant.states[i].as_str()).collect::<Vec<_>>().join(", ")
                        ))
                        .with_note(format!("or compare only states of one dimension with `on (...)` ({} and {})", spell(i0, d0), spell(i1, d1))),
                    );
                    return None;
                }
                if !self.slot(e, Some(d0), "the threshold") {
                    return None;
                }
            }
        }
        Some(ir::Trigger {
            kind: kind_v,
            weights,
            threshold,
            min_interval,
            sampling_delay,
        })
    }

    fn redesign(
        &mut self,
        id: &Ident,
        span: Span,
        law: &Option<ir::Law>,
        est: Option<&ir::Estimator>,
    ) -> Option<ir::Redesign> {
        let r = match id.name.as_str() {
            "never" => ir::Redesign::Never,
            "at_events" => ir::Redesign::AtEvents,
            "every_sample" => ir::Redesign::EverySample,
            _ => {
                self.unknown(
                    "redesign policy",
                    id,
                    &["never", "at_events", "every_sample"],
                );
                return None;
            }
        };
        let continuous = matches!(law, Some(ir::Law::Continuous));
        if r == ir::Redesign::AtEvents && continuous {
            self.diags.push(Diagnostic::error(
                id.span,
                "a continuous controller has no events to redesign at",
                "use `every_sample`",
            ));
        }
        if r == ir::Redesign::EverySample && matches!(law, Some(ir::Law::Intermittent { .. })) {
            self.diags.push(Diagnostic::error(
                id.span,
                "an intermittent controller redesigns `at_events`",
                "use `at_events`",
            ));
        }
        if r != ir::Redesign::Never && est.is_none_or(|e| e.estimated.is_empty()) {
            self.diags.push(
                Diagnostic::error(span, "redesign needs estimated parameters", "nothing to adapt to")
                    .with_note("add an `ekf` or `ukf` estimator with `estimate PARAM`, or use `redesign never`"),
            );
        }
        Some(r)
    }

    fn estimator(
        &mut self,
        stmt: &ControllerStmt,
        span: Span,
        plant: &ir::Plant,
        params: &[f64],
        scope: &Scope,
        mats: &BTreeMap<String, Mat>,
    ) -> Option<ir::Estimator> {
        let ControllerStmt::Estimator { kind, items } = stmt else {
            return None;
        };
        let kind = self.estimator_kind(kind, scope)?;
        let mut estimated = Vec::new();
        let mut reading = ir::ParamReading::Value;
        let mut assigns: BTreeMap<String, &Expr> = BTreeMap::new();
        for item in items {
            match &item.kind {
                EstimatorItem::Estimate { names, reading: r } => {
                    for id in names {
                        if let Some(i) = self.estimated_param(id, plant) {
                            estimated.push(i);
                        }
                    }
                    match r.as_ref().map(|r| r.name.as_str()) {
                        None | Some("value") => {}
                        Some("factor") => reading = ir::ParamReading::Factor,
                        Some(_) => self.unknown("reading", r.as_ref()?, &["value", "factor"]),
                    }
                }
                EstimatorItem::Assign(a) => {
                    if !["P0", "Q", "R", "x0"].contains(&a.name.name.as_str()) {
                        self.unknown_statement(&a.name, "estimator", ESTIMATOR_ITEMS);
                    } else if assigns.insert(a.name.name.clone(), &a.value).is_some() {
                        self.diags.push(Diagnostic::error(
                            a.name.span,
                            format!("`{}` is given twice", a.name.name),
                            "second time",
                        ));
                    }
                }
                EstimatorItem::Unknown(id) => {
                    self.unknown_statement(id, "estimator", ESTIMATOR_ITEMS)
                }
            }
        }
        let linear = matches!(
            kind,
            ir::EstimatorKind::Luenberger | ir::EstimatorKind::Kalman
        );
        if linear && !estimated.is_empty() {
            self.diags.push(
                Diagnostic::error(
                    span,
                    format!("a {} estimator cannot estimate parameters", kind.name()),
                    "linear estimator",
                )
                .with_note("joint state–parameter estimation needs `ekf` or `ukf` (3.76)–(3.77)"),
            );
            return None;
        }
        let (n, p) = (plant.states.len(), plant.outputs.len());
        let n_aug = n + estimated.len();
        let eq = plant.equilibrium_state();
        let mut x0_default = eq;
        for &i in &estimated {
            x0_default.push(if reading == ir::ParamReading::Factor {
                1.0
            } else {
                params[i]
            });
        }
        let cov = |this: &mut Self,
                   key: &str,
                   size: usize,
                   default: Mat,
                   strict: bool,
                   what: &str|
         -> Option<Mat> {
            match assigns.get(key) {
                Some(e) => this
                    .matrix(e, size, size, scope, mats, what)
                    .filter(|m| this.check_covariance(m, e.span, what, strict)),
                None => Some(default),
            }
        };
        let ident = |k: usize, s: f64| -> Mat {
            (0..k)
                .map(|i| (0..k).map(|j| if i == j { s } else { 0.0 }).collect())
                .collect()
        };
        let p0 = cov(
            self,
            "P0",
            n_aug,
            ident(n_aug, 1.0),
            false,
            "the initial covariance P0",
        );
        let q = cov(
            self,
            "Q",
            n_aug,
            ident(n_aug, 1.0),
            false,
            "the process noise Q",
        );
        let r = cov(self, "R", p, ident(p, 1.0), true, "the measurement noise R");
        let x0 = match assigns.get("x0") {
            Some(e) => {
                if let ExprKind::Tuple(items) = &e.kind {
                    let dims = self.dims.get(&plant.name).cloned().unwrap_or_default();
                    for (k, item) in items.iter().enumerate() {
                        let (name, want) = match k.checked_sub(plant.states.len()) {
                            None => (&plant.states[k], dims.states[k]),
                            Some(j) if j < estimated.len() => {
                                let i = estimated[j];
                                let want = match reading {
                                    ir::ParamReading::Value => dims.params[i],
                                    ir::ParamReading::Factor => Some(crate::check::dims::Dim::NONE),
                                };
                                (&plant.params[i].name, want)
                            }
                            Some(_) => break,
                        };
                        self.slot(item, want, &format!("the initial estimate of `{name}`"));
                    }
                }
                self.vector(e, n_aug, scope, mats, "the initial estimate x0")
            }
            None => Some(x0_default),
        };
        Some(ir::Estimator {
            kind,
            estimated,
            reading,
            p0: p0?,
            q: q?,
            r: r?,
            x0: x0?,
        })
    }

    fn estimator_kind(&mut self, e: &Expr, scope: &Scope) -> Option<ir::EstimatorKind> {
        let (name, args): (&Ident, &[Arg]) = match &e.kind {
            ExprKind::Var(id) => (id, &[]),
            ExprKind::Call(id, args) => (id, args),
            _ => return None,
        };
        let kind = match name.name.as_str() {
            "luenberger" => ir::EstimatorKind::Luenberger,
            "kalman" => ir::EstimatorKind::Kalman,
            "ekf" => ir::EstimatorKind::Ekf,
            "ukf" => {
                let a = self.named_args(args, &["alpha", "beta", "kappa"], "ukf")?;
                let alpha = a
                    .get("alpha")
                    .map_or(Some(1e-3), |v| self.positive(v, scope, "the UKF α", true))?;
                if alpha > 1.0 {
                    let span = a.get("alpha").map_or(e.span, |v| v.span);
                    self.diags.push(Diagnostic::error(
                        span,
                        "the UKF α must lie in (0, 1]",
                        format!("= {alpha}"),
                    ));
                    return None;
                }
                let beta = a
                    .get("beta")
                    .map_or(Some(2.0), |v| self.positive(v, scope, "the UKF β", false))?;
                let kappa = a
                    .get("kappa")
                    .map_or(Some(0.0), |v| self.constant(v, scope))?;
                return Some(ir::EstimatorKind::Ukf { alpha, beta, kappa });
            }
            _ => {
                self.unknown("estimator", name, &["luenberger", "kalman", "ekf", "ukf"]);
                return None;
            }
        };
        if !args.is_empty() {
            self.diags.push(Diagnostic::error(
                e.span,
                format!("`{}` takes no arguments", name.name),
                "remove the arguments",
            ));
            return None;
        }
        Some(kind)
    }

    fn estimated_param(&mut self, id: &Ident, plant: &ir::Plant) -> Option<usize> {
        let names: Vec<&str> = plant.params.iter().map(|p| p.name.as_str()).collect();
        let Some(i) = plant.param_index(&id.name) else {
            self.unknown("parameter", id, &names);
            return None;
        };
        let param = &plant.params[i];
        if !param.estimable {
            self.diags.push(
                Diagnostic::error(
                    id.span,
                    format!("parameter `{}` is not marked `estimate`", id.name),
                    "not estimable",
                )
                .with_label(param.span, "declared here")
                .with_note(format!(
                    "write `param {} = ... estimate` in plant `{}`",
                    id.name, plant.name
                )),
            );
            return None;
        }
        if !plant_mentions(plant, i) {
            self.diags.push(
                Diagnostic::error(
                    id.span,
                    format!(
                        "parameter `{}` does not appear in the dynamics of `{}`",
                        id.name, plant.name
                    ),
                    "cannot be estimated",
                )
                .with_label(param.span, "declared here")
                .with_note("a parameter the outputs do not depend on is unobservable"),
            );
            return None;
        }
        Some(i)
    }
}

/// Whether parameter `i` occurs anywhere in the plant's dynamics.
fn plant_mentions(plant: &ir::Plant, i: usize) -> bool {
    match &plant.kind {
        PlantKind::Lagrangian(l) => {
            l.kinetic.mentions_param(i)
                || l.potential.mentions_param(i)
                || l.forces.iter().any(|f| f.mentions_param(i))
        }
        PlantKind::StateSpace(s) => [&s.a, &s.b, &s.c, &s.d]
            .iter()
            .any(|m| m.iter().flatten().any(|e| e.mentions_param(i))),
        PlantKind::Chain(c) => c.links.iter().any(|l| {
            l.mass.mentions_param(i)
                || l.length.mentions_param(i)
                || l.com.iter().chain(&l.inertia).any(|e| e.mentions_param(i))
        }),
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
        d = d.with_note(if matches!(plant.kind, PlantKind::StateSpace(_)) {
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
    if let PlantKind::StateSpace(s) = &plant.kind {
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
