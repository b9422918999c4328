//! A controller's event trigger (3.65): threshold, weights, minimum interval, sampling delay.

use std::collections::BTreeMap;

use crate::check::dims::Dim;
use crate::check::expr::Scope;
use crate::check::Checker;
use crate::diag::{Diagnostic, Span};
use crate::ir::{self, Mat};
use crate::syntax::ast::{ControllerStmt, Expr, ExprKind};

/// A trigger's clauses as given: `threshold` (one, or one per compared state), `min_interval`,
/// `sampling_delay` and `weights` (or `on (...)`).
struct Clauses<'e> {
    threshold: Option<f64>,
    min_interval: Option<f64>,
    sampling_delay: f64,
    per_state: Option<(Vec<f64>, &'e [Expr], Span)>,
    scalar_threshold: Option<&'e Expr>,
    weights: Option<Vec<Vec<f64>>>,
}

impl Checker {
    pub(super) fn trigger(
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
        let on = on.as_ref().map(|on| {
            let mut w = vec![vec![0.0; n]; n];
            let states: Vec<&str> = plant.states.iter().map(String::as_str).collect();
            for id in on {
                match states.iter().position(|s| *s == id.name) {
                    Some(i) => w[i][i] = 1.0,
                    None => self.unknown("state", id, &states),
                }
            }
            w
        });
        let given = self.trigger_clauses(clauses, on, n, scope, mats);
        // A clause that is given but invalid has been reported; it is not also "missing".
        let has = |k: &str| clauses.iter().any(|(key, _)| key.name == k);
        let threshold = match (kind_v, given.threshold) {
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
            (_, None) if has("threshold") => return None,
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
        let min_interval = self.trigger_timing(kind.span, clauses, &given, sample)?;
        let weights = self.threshold_weights(plant, &given, has("weights"))?;
        Some(ir::Trigger {
            kind: kind_v,
            weights,
            threshold,
            min_interval,
            sampling_delay: given.sampling_delay,
        })
    }

    /// Reads the clauses; `on` is the weighting `on (...)` gave, if it did.
    fn trigger_clauses<'e>(
        &mut self,
        clauses: &'e [(crate::syntax::ast::Ident, Expr)],
        on: Option<Vec<Vec<f64>>>,
        n: usize,
        scope: &Scope,
        mats: &BTreeMap<String, Mat>,
    ) -> Clauses<'e> {
        let mut c = Clauses {
            threshold: None,
            min_interval: None,
            sampling_delay: 0.0,
            per_state: None,
            scalar_threshold: None,
            weights: on,
        };
        for (key, value) in clauses {
            match key.name.as_str() {
                "threshold" => {
                    c.threshold = match &value.kind {
                        ExprKind::Tuple(items) => {
                            let q: Option<Vec<f64>> = items
                                .iter()
                                .map(|x| self.positive(x, scope, "a threshold", true))
                                .collect();
                            c.per_state = q.map(|q| (q, items.as_slice(), value.span));
                            c.per_state.as_ref().map(|p| p.0[0])
                        }
                        _ => {
                            c.scalar_threshold = Some(value);
                            self.positive(value, scope, "the threshold q", false)
                        }
                    }
                }
                "min_interval" => {
                    c.min_interval = self.time(value, scope, "the minimum open-loop interval", true)
                }
                "sampling_delay" => {
                    c.sampling_delay = self
                        .time(value, scope, "the sampling delay", false)
                        .unwrap_or(0.0)
                }
                _ => {
                    if c.weights.is_some() {
                        self.diags.push(Diagnostic::error(
                            key.span,
                            "give either `on (...)` or `weights`, not both",
                            "second weighting",
                        ));
                    }
                    c.weights = self
                        .matrix(value, n, n, scope, mats, "the trigger weight Q_t")
                        .filter(|w| {
                            self.check_covariance(w, value.span, "the trigger weight Q_t", false)
                        });
                }
            }
        }
        c
    }

    /// Δmin, which must be given, at least the sample period and longer than the sampling
    /// delay Δs.
    fn trigger_timing(
        &mut self,
        span: Span,
        clauses: &[(crate::syntax::ast::Ident, Expr)],
        given: &Clauses<'_>,
        sample: f64,
    ) -> Option<f64> {
        let Some(min_interval) = given.min_interval else {
            if clauses.iter().any(|(k, _)| k.name == "min_interval") {
                return None;
            }
            self.diags.push(Diagnostic::error(
                span,
                "the trigger needs a `min_interval` (Δmin)",
                "no min_interval",
            ));
            return None;
        };
        if sample > 0.0 && min_interval < sample * (1.0 - 1e-9) {
            self.diags.push(Diagnostic::error(
                span,
                format!("Δmin = {min_interval} s is shorter than the sample period {sample} s"),
                "Δmin < sample",
            ));
            return None;
        }
        let sampling_delay = given.sampling_delay;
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
        Some(min_interval)
    }

    /// The weight Q_t: as given (identity by default), or diag((q₁/q_i)²) for per-state
    /// thresholds, each in its state's dimension; one threshold must fit every compared state.
    fn threshold_weights(
        &mut self,
        plant: &ir::Plant,
        given: &Clauses<'_>,
        explicit_weights: bool,
    ) -> Option<Vec<Vec<f64>>> {
        let n = plant.states.len();
        let mut weights = given.weights.clone().unwrap_or_else(|| {
            (0..n)
                .map(|i| (0..n).map(|j| f64::from(u8::from(i == j))).collect())
                .collect()
        });
        // The states the trigger compares, and what the dimensional analysis knows of them.
        let compared: Vec<usize> = (0..n).filter(|&i| weights[i][i] != 0.0).collect();
        let dims = self.dims.get(&self.controlled).cloned().unwrap_or_default();
        let state_dim = |i: usize| dims.states.get(i).copied().flatten();
        if let Some((q, items, span)) = &given.per_state {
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
            return ok.then_some(weights);
        }
        if let (Some(e), false) = (given.scalar_threshold, explicit_weights) {
            let known: Vec<(usize, Dim)> = compared
                .iter()
                .filter_map(|&i| state_dim(i).map(|d| (i, d)))
                .collect();
            if let Some(&(i0, d0)) = known.first() {
                if let Some(&(i1, d1)) = known.iter().find(|(_, d)| !d.same(d0)) {
                    self.mixed_threshold(plant, e, &compared, &state_dim, [(i0, d0), (i1, d1)]);
                    return None;
                }
                if !self.slot(e, Some(d0), "the threshold") {
                    return None;
                }
            }
        }
        Some(weights)
    }

    /// One threshold for compared states of different dimensions (`i0` and `i1`, say): reports
    /// it, with the per-state thresholds to write instead.
    fn mixed_threshold(
        &mut self,
        plant: &ir::Plant,
        e: &Expr,
        compared: &[usize],
        state_dim: &dyn Fn(usize) -> Option<Dim>,
        [(i0, d0), (i1, d1)]: [(usize, Dim); 2],
    ) {
        let spell =
            |i: usize, d: Dim| format!("`{}` ({})", plant.states[i], d.unit().unwrap_or("?"));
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
    }
}
