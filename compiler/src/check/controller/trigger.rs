//! A controller's event trigger (3.65): threshold, weights, minimum interval, sampling delay.

use std::collections::BTreeMap;

use crate::check::expr::Scope;
use crate::check::Checker;
use crate::diag::{Diagnostic, Span};
use crate::ir::{self, Mat};
use crate::syntax::ast::{ControllerStmt, Expr, ExprKind};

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
}
