//! `stop when |STATE| > VALUE`: the user's envelope of a scenario (docs/language.md).

use super::scenario::Context;
use super::Checker;
use crate::diag::Diagnostic;
use crate::ir;
use crate::syntax::ast;

impl Checker {
    /// `stop when |STATE| > VALUE`: a state of the plant, a bound in its units (a magnitude
    /// bound must be positive).
    pub(super) fn stop(
        &mut self,
        cx: &Context,
        state: &ast::Ident,
        (abs, above): (bool, bool),
        value: &ast::Expr,
    ) -> Option<ir::Stop> {
        let Some(i) = cx.states.iter().position(|s| *s == state.name) else {
            self.unknown("state", state, &cx.states);
            return None;
        };
        let what = format!("the bound on `{}`", state.name);
        self.slot(value, cx.dims.states[i], &what);
        let v = self.constant(value, &cx.scope)?;
        if abs && (v <= 0.0 || !above) {
            self.diags.push(Diagnostic::error(
                value.span,
                "a bound on a magnitude must be `|STATE| > VALUE` with VALUE positive",
                format!("= {v}"),
            ));
            return None;
        }
        let bar = if abs { "|" } else { "" };
        let unit = cx.plant.units.states.get(i).map_or("", String::as_str);
        let text = format!(
            "{bar}{}{bar} {} {v} {unit}",
            state.name,
            if above { ">" } else { "<" }
        );
        Some(ir::Stop {
            state: i,
            abs,
            above,
            value: v,
            text: text.trim_end().to_string(),
        })
    }
}
