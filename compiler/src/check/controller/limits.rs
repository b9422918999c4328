//! `constrain NAME in (LO, HI) [soft WEIGHT]` and `horizon T [grid T]`: the limits a
//! controller designs for (constrained IC, or MPC for a continuous law), with their units
//! checked and their horizon in whole samples. Whether the operating point meets them is the
//! design stage's check (`design::limits`), which knows the operating point.

use super::super::expr::Scope;
use super::super::Checker;
use crate::diag::{Diagnostic, Span};
use crate::ir::{self, LimitOn};
use crate::syntax::ast::{ControllerStmt, Expr};

/// The default horizon, in samples, and the least in minimum open-loop intervals.
pub(crate) const DEFAULT_HORIZON_SAMPLES: usize = 100;
/// The default horizon in minimum open-loop intervals Δmin (the longer default wins).
pub(crate) const DEFAULT_HORIZON_INTERVALS: f64 = 4.0;
/// The default grid: the horizon in this many steps (whole samples, at least one).
pub(crate) const DEFAULT_GRID_POINTS: usize = 20;
/// The most grid points a horizon may have (each is a row of the event QP per limit).
pub(crate) const MAX_GRID_POINTS: usize = 400;

impl Checker {
    /// The limits of a controller's `constrain` statements over its `horizon`; `Some(None)`
    /// when it has none, `None` after a diagnostic.
    pub(super) fn limits(
        &mut self,
        slots: &super::Slots<'_>,
        plant: &ir::Plant,
        (law, sample): (Option<&ir::Law>, Option<f64>),
        scope: &Scope,
        controller: Span,
    ) -> Option<Option<ir::Limits>> {
        let (stmts, horizon) = (&slots.constrain, slots.horizon);
        let sample = sample.unwrap_or(0.0);
        if stmts.is_empty() {
            if let Some((_, span)) = horizon {
                self.diags.push(
                    Diagnostic::error(span, "a `horizon` without limits", "nothing to hold")
                        .with_note("`horizon` says how far ahead `constrain` limits hold; add a `constrain NAME in (LO, HI)` or remove it"),
                );
                return None;
            }
            return Some(None);
        }
        let before = self.diags.len();
        let mut limits: Vec<ir::Limit> = Vec::new();
        for &(stmt, span) in stmts.iter() {
            if let Some(limit) = self.limit(stmt, span, plant, &limits, scope) {
                limits.push(limit);
            }
        }
        let grid = self.grid(horizon, (law, sample), scope, controller)?;
        (self.diags.len() == before).then_some(Some(ir::Limits {
            limits,
            points: grid.0,
            stride: grid.1,
        }))
    }

    /// One `constrain NAME in (LO, HI) [soft WEIGHT]`, given the limits before it.
    fn limit(
        &mut self,
        stmt: &ControllerStmt,
        span: Span,
        plant: &ir::Plant,
        earlier: &[ir::Limit],
        scope: &Scope,
    ) -> Option<ir::Limit> {
        let ControllerStmt::Constrain { name, lo, hi, soft } = stmt else {
            return None;
        };
        let on = self.limited(plant, name)?;
        if let Some(first) = earlier.iter().find(|l| l.on == on) {
            self.diags.push(
                Diagnostic::error(
                    name.span,
                    format!("`{}` is limited twice", name.name),
                    "second limit",
                )
                .with_label(first.span, "first here")
                .with_note("write one `constrain` per quantity, with both bounds"),
            );
            return None;
        }
        let what = format!("the limit on `{}`", name.name);
        let want = self.limit_dim(plant, on);
        let (lo_ok, hi_ok) = (self.slot(lo, want, &what), self.slot(hi, want, &what));
        let (l, h) = (self.constant(lo, scope)?, self.constant(hi, scope)?);
        if !(lo_ok && hi_ok) {
            return None;
        }
        if !(l.is_finite() && h.is_finite() && l < h) {
            self.diags.push(
                Diagnostic::error(
                    span,
                    format!("the limit on `{}` is ({l}, {h})", name.name),
                    "not a range",
                )
                .with_note("a limit needs finite bounds LO < HI"),
            );
            return None;
        }
        let soft = match soft {
            None => 0.0,
            Some(e) => self.soft_weight(e, on, &name.name, scope)?,
        };
        Some(ir::Limit {
            on,
            lo: l,
            hi: h,
            soft,
            span,
        })
    }

    /// What `name` names: a state, an input, an output (a state of the same name wins) or the
    /// actuator's command.
    fn limited(&mut self, plant: &ir::Plant, name: &crate::syntax::ast::Ident) -> Option<LimitOn> {
        let find = |v: &[String]| v.iter().position(|s| *s == name.name);
        if let Some(i) = find(&plant.states) {
            return Some(LimitOn::State(i));
        }
        if let Some(i) = find(&plant.inputs) {
            return Some(LimitOn::Input(i));
        }
        if let Some(i) = find(&plant.outputs) {
            return Some(LimitOn::Output(i));
        }
        if plant.actuator.as_ref().is_some_and(|a| a.name == name.name) {
            return Some(LimitOn::Actuator);
        }
        let mut candidates: Vec<&str> = plant
            .states
            .iter()
            .chain(&plant.inputs)
            .chain(&plant.outputs)
            .map(String::as_str)
            .collect();
        if let Some(a) = &plant.actuator {
            candidates.push(&a.name);
        }
        self.unknown("input, state, output or actuator", name, &candidates);
        None
    }

    fn limit_dim(&self, plant: &ir::Plant, on: LimitOn) -> Option<super::super::dims::Dim> {
        let dims = self.dims.get(&plant.name)?;
        match on {
            LimitOn::State(i) => dims.states.get(i).copied().flatten(),
            LimitOn::Input(i) => dims.inputs.get(i).copied().flatten(),
            LimitOn::Output(i) => dims.outputs.get(i).copied().flatten(),
            LimitOn::Actuator => dims.actuator,
        }
    }

    /// A soft limit's weight: positive and finite, and only on a state or an output (the
    /// actuator's limits are hard: no plan can exceed them).
    fn soft_weight(&mut self, e: &Expr, on: LimitOn, name: &str, scope: &Scope) -> Option<f64> {
        if matches!(on, LimitOn::Input(_) | LimitOn::Actuator) {
            self.diags.push(
                Diagnostic::error(e.span, format!("the limit on input `{name}` cannot be soft"), "an input limit is hard")
                    .with_note("the actuator cannot exceed its limit whatever the plan: input limits are always hard; soften the limits on states and outputs instead"),
            );
            return None;
        }
        let w = self.constant(e, scope)?;
        if !(w.is_finite() && w > 0.0) {
            self.diags.push(
                Diagnostic::error(e.span, format!("a soft limit's weight must be positive and finite, not {w}"), "not a weight")
                    .with_note("the weight ρ prices the limit's excess squared against the LQ cost: larger keeps closer to the limit"),
            );
            return None;
        }
        Some(w)
    }

    /// The grid of `horizon T [grid T]` in samples: (points, stride). Without the statement the
    /// horizon is the longer of `DEFAULT_HORIZON_SAMPLES` samples and
    /// `DEFAULT_HORIZON_INTERVALS` × Δmin, in `DEFAULT_GRID_POINTS` steps.
    fn grid(
        &mut self,
        horizon: Option<(&ControllerStmt, Span)>,
        (law, sample): (Option<&ir::Law>, f64),
        scope: &Scope,
        controller: Span,
    ) -> Option<(usize, usize)> {
        if sample.is_nan() || sample <= 0.0 {
            return None;
        }
        let samples = |t: f64| (t / sample).round().max(0.0) as usize;
        let (total, stride, span) = match horizon {
            Some((ControllerStmt::Horizon { horizon, grid }, span)) => {
                let t = self.time(horizon, scope, "the horizon", true)?;
                let g = match grid {
                    Some(g) => Some(self.time(g, scope, "the horizon's grid", true)?),
                    None => None,
                };
                let total = samples(t);
                let stride = g.map_or((total / DEFAULT_GRID_POINTS).max(1), samples);
                (total, stride, Some(span))
            }
            _ => {
                let dmin = law
                    .and_then(|l| l.trigger())
                    .map_or(0.0, |t| t.min_interval);
                let total = DEFAULT_HORIZON_SAMPLES.max(samples(DEFAULT_HORIZON_INTERVALS * dmin));
                (total, (total / DEFAULT_GRID_POINTS).max(1), None)
            }
        };
        let at = span.unwrap_or(controller);
        if stride == 0 || total < stride {
            self.diags.push(
                Diagnostic::error(at, "the horizon is shorter than its grid, or the grid than a sample", "no grid")
                    .with_note(format!("the limits are checked every grid step of whole samples ({sample} s) up to the horizon")),
            );
            return None;
        }
        let points = total / stride;
        if points > MAX_GRID_POINTS {
            self.diags.push(
                Diagnostic::error(at, format!("the horizon has {points} grid points"), "too fine")
                    .with_note(format!("at most {MAX_GRID_POINTS}: each point is a row of the event QP per limit; add `grid T` with a coarser step")),
            );
            return None;
        }
        Some((points, stride))
    }
}
