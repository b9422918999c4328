//! State-space plants, second-order systems and series of plants.

use std::collections::BTreeMap;

use super::{mechanical_states, Decls, Parts};
use crate::check::expr::Scope;
use crate::check::Checker;
use crate::diag::{Diagnostic, Span};
use crate::ir::{self, PlantKind};
use crate::syntax::ast::{self, Ident, PlantStmt};

impl Checker {
    pub(super) fn state_space(
        &mut self,
        block: &ast::Block<PlantStmt>,
        d: &Decls<'_>,
        scope: &mut Scope,
    ) -> Option<Parts> {
        let Some((states, _)) = &d.states else {
            self.diags.push(
                Diagnostic::error(
                    block.name.span,
                    format!("state-space plant `{}` names no states", block.name.name),
                    "no `state`",
                )
                .with_note("add `state x1, x2` in the order of the rows of A"),
            );
            return None;
        };
        let states: Vec<String> = states.iter().map(|s| s.name.clone()).collect();
        let inputs: Vec<String> = d.inputs.iter().map(|c| c.name.clone()).collect();
        let outputs: Vec<String> = d
            .outputs
            .as_ref()
            .map(|o| o.0.iter().map(|i| i.name.clone()).collect())
            .unwrap_or_default();
        let (n, m, p) = (states.len(), inputs.len(), outputs.len());
        if p == 0 {
            self.diags.push(Diagnostic::error(
                block.name.span,
                format!("plant `{}` declares no outputs", block.name.name),
                "no `output`",
            ));
        }
        let mut get = |name, rows, cols, required| {
            self.plant_matrix(block, d, scope, name, (rows, cols), required)
        };
        let a = get("A", n, n, true);
        let b = get("B", n, m, true);
        let c = get("C", p, n, true);
        let dd = get("D", p, m, false);
        if d.kinetic.is_some() || !d.forces.is_empty() || !d.coords.is_empty() {
            self.diags.push(Diagnostic::error(
                block.name.span,
                "a state-space plant takes no `coord`, `kinetic` or `force`",
                "mixed plant kinds",
            ));
        }
        let (equilibrium, outputs_fixed) =
            self.state_space_equilibrium(d, &states, &outputs, scope);
        Some(Parts {
            states,
            inputs,
            outputs,
            kind: PlantKind::StateSpace(ir::StateSpace {
                a: a?,
                b: b?,
                c: c?,
                d: dd?,
                equilibrium,
                outputs_fixed,
            }),
            actuator: None,
        })
    }

    /// The operating point: each state the `equilibrium` statement names is fixed at its value,
    /// each output it names (a name that is not a state) is held at its value, and the trim
    /// solves for the other states; without a statement all states are zero.
    fn state_space_equilibrium(
        &mut self,
        d: &Decls<'_>,
        states: &[String],
        outputs: &[String],
        scope: &Scope,
    ) -> (Vec<Option<f64>>, Vec<(usize, f64)>) {
        if d.equilibrium.is_empty() {
            return (vec![Some(0.0); states.len()], Vec::new());
        }
        let mut eq = vec![None; states.len()];
        let mut fixed: Vec<(usize, f64)> = Vec::new();
        let candidates: Vec<&str> = states.iter().chain(outputs).map(String::as_str).collect();
        let mut given: Vec<(&str, Span)> = Vec::new();
        for a in &d.equilibrium {
            if let Some((_, first)) = given.iter().find(|(n, _)| *n == a.name.name) {
                let first = *first;
                self.diags.push(
                    Diagnostic::error(
                        a.name.span,
                        format!("the equilibrium of `{}` is given twice", a.name.name),
                        "second time",
                    )
                    .with_label(first, "first given here"),
                );
                continue;
            }
            let state = states.iter().position(|c| *c == a.name.name);
            let output = outputs.iter().position(|c| *c == a.name.name);
            if state.is_none() && output.is_none() {
                self.unknown("state or output", &a.name, &candidates);
                continue;
            }
            given.push((&a.name.name, a.name.span));
            // A value that does not read has its diagnostic; the slot stays at zero.
            let v = self.constant(&a.value, scope).unwrap_or(0.0);
            match (state, output) {
                (Some(i), _) => eq[i] = Some(v),
                (None, Some(o)) => fixed.push((o, v)),
                (None, None) => {}
            }
        }
        (eq, fixed)
    }

    /// Matrix `name` (rows × cols) of a state-space plant; zero if it is optional and absent.
    fn plant_matrix(
        &mut self,
        block: &ast::Block<PlantStmt>,
        d: &Decls<'_>,
        scope: &Scope,
        name: &str,
        (r, c): (usize, usize),
        required: bool,
    ) -> Option<Vec<Vec<ir::Expr>>> {
        match d.matrices.get(name) {
            Some((e, _)) => self.symbolic_matrix(e, r, c, scope, &format!("`{name}`")),
            None if required => {
                self.diags.push(Diagnostic::error(
                    block.name.span,
                    format!(
                        "state-space plant `{}` has no `{name}` matrix",
                        block.name.name
                    ),
                    format!("`{name}` missing"),
                ));
                None
            }
            None => Some(vec![vec![ir::Expr::Num(0.0); c]; r]),
        }
    }

    /// M q̈ + K q = u as ẋ = [0 I; −M⁻¹K 0]x + [0; M⁻¹]u (4.3), (4.9), with constant M, K.
    pub(super) fn second_order(
        &mut self,
        block: &ast::Block<PlantStmt>,
        d: &Decls<'_>,
        scope: &Scope,
    ) -> Option<Parts> {
        let coords: Vec<String> = d.coords.iter().map(|c| c.name.clone()).collect();
        let n = coords.len();
        let inputs: Vec<String> = d.inputs.iter().map(|c| c.name.clone()).collect();
        if n == 0 || inputs.len() != n {
            self.diags.push(
                Diagnostic::error(
                    block.name.span,
                    "a second-order plant needs `coord` names and one `input` per coordinate",
                    "M q'' + K q = u",
                )
                .with_note(format!("found {n} coordinates and {} inputs", inputs.len())),
            );
            return None;
        }
        let none = BTreeMap::new();
        let get = |this: &mut Self, key: &str| -> Option<crate::ir::Mat> {
            let Some((e, _)) = d.matrices.get(key) else {
                this.diags.push(Diagnostic::error(
                    block.name.span,
                    format!("second-order plant `{}` has no `{key}`", block.name.name),
                    format!("`{key}` missing"),
                ));
                return None;
            };
            this.matrix(e, n, n, scope, &none, &format!("`{key}`"))
        };
        let (m, k) = (get(self, "M")?, get(self, "K")?);
        let mm = nalgebra::DMatrix::from_fn(n, n, |i, j| m[i][j]);
        let Some(minv) = mm.try_inverse() else {
            let span = d.matrices.get("M").map_or(block.name.span, |x| x.1);
            self.diags.push(Diagnostic::error(
                span,
                "the mass matrix `M` is singular",
                "not invertible",
            ));
            return None;
        };
        let kk = nalgebra::DMatrix::from_fn(n, n, |i, j| k[i][j]);
        let mk = -(&minv * kk);
        let (a, b) = first_order(&minv, &mk);
        let num = |v: f64| ir::Expr::Num(v);
        let (outputs, idx) = self.outputs_as(
            d,
            block,
            &mechanical_states(&coords),
            "coordinate or velocity",
        );
        let c = idx
            .iter()
            .map(|&o| {
                (0..2 * n)
                    .map(|j| num(f64::from(u8::from(j == o))))
                    .collect()
            })
            .collect();
        let dd = vec![vec![num(0.0); n]; outputs.len()];
        Some(Parts {
            states: mechanical_states(&coords),
            inputs,
            outputs,
            kind: PlantKind::StateSpace(ir::StateSpace {
                a,
                b,
                c,
                d: dd,
                equilibrium: vec![Some(0.0); 2 * n],
                outputs_fixed: Vec::new(),
            }),
            actuator: None,
        })
    }

    pub(super) fn series_plant(
        &mut self,
        block: &ast::Block<PlantStmt>,
        d: &Decls<'_>,
        from: &Ident,
        to: &Ident,
        span: Span,
    ) -> Option<ir::Plant> {
        let parts = self.series_parts([from, to]);
        let [first, second] = <[ir::Plant; 2]>::try_from(parts).ok()?;
        if first.outputs.len() != second.inputs.len() {
            self.diags.push(Diagnostic::error(
                span,
                format!(
                    "`{}` has {} outputs but `{}` has {} inputs",
                    first.name,
                    first.outputs.len(),
                    second.name,
                    second.inputs.len()
                ),
                "sizes do not match",
            ));
            return None;
        }
        let combined = crate::check::series::connect(&first, &second, &block.name.name);
        let Some(combined) = combined else {
            self.diags.push(
                Diagnostic::error(
                    span,
                    "the two plants share a state or parameter name",
                    "name clash",
                )
                .with_note("rename the states or parameters of one of the plants"),
            );
            return None;
        };
        let combined = match &d.states {
            Some((order, order_span)) => self.reorder(combined, order, *order_span)?,
            None => combined,
        };
        Some(ir::Plant {
            span: block.name.span,
            units: ir::Units::default(),
            ..combined
        })
    }
    /// The plants a series connects, which must be state-space plants defined before it.
    fn series_parts(&mut self, ids: [&Ident; 2]) -> Vec<ir::Plant> {
        let mut parts = Vec::new();
        for id in ids {
            let names: Vec<&str> = self.model.plants.iter().map(|p| p.name.as_str()).collect();
            match self.model.plant(&id.name) {
                Some(p) if p.state_space().is_some() => parts.push(p.clone()),
                Some(_) => {
                    self.diags.push(Diagnostic::error(
                        id.span,
                        format!("`{}` is not a state-space plant", id.name),
                        "series needs state-space plants",
                    ));
                }
                None => {
                    let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();
                    let refs: Vec<&str> = names.iter().map(String::as_str).collect();
                    self.unknown("plant", id, &refs);
                    if let Some(d) = self.diags.last_mut() {
                        d.notes
                            .push("plants used in `series` must be defined before it".into());
                    }
                }
            }
        }
        parts
    }

    /// The series connection with its states in the order `state` lists them (each once).
    fn reorder(
        &mut self,
        combined: ir::Plant,
        order: &[&Ident],
        order_span: Span,
    ) -> Option<ir::Plant> {
        let names: Vec<String> = order.iter().map(|s| s.name.clone()).collect();
        let mut perm = Vec::new();
        for id in order {
            match combined.states.iter().position(|s| *s == id.name) {
                Some(i) => perm.push(i),
                None => {
                    let c: Vec<&str> = combined.states.iter().map(String::as_str).collect();
                    self.unknown("state", id, &c);
                }
            }
        }
        let mut sorted = perm.clone();
        sorted.sort_unstable();
        sorted.dedup();
        if sorted.len() != combined.states.len() || perm.len() != names.len() {
            self.diags.push(Diagnostic::error(
                order_span,
                "`state` must list every state of the series connection once",
                format!("states are {}", combined.states.join(", ")),
            ));
            return None;
        }
        Some(crate::check::series::permute(combined, &perm))
    }
}

/// ẋ = [0 I; −M⁻¹K 0]x + [0; M⁻¹]u: A and B, from M⁻¹ and −M⁻¹K.
fn first_order(
    minv: &nalgebra::DMatrix<f64>,
    mk: &nalgebra::DMatrix<f64>,
) -> (Vec<Vec<ir::Expr>>, Vec<Vec<ir::Expr>>) {
    let n = minv.nrows();
    let num = |v: f64| ir::Expr::Num(v);
    let a = (0..2 * n)
        .map(|i| {
            (0..2 * n)
                .map(|j| {
                    num(if i < n {
                        f64::from(u8::from(j == i + n))
                    } else if j < n {
                        mk[(i - n, j)]
                    } else {
                        0.0
                    })
                })
                .collect()
        })
        .collect();
    let b = (0..2 * n)
        .map(|i| {
            (0..n)
                .map(|j| num(if i < n { 0.0 } else { minv[(i - n, j)] }))
                .collect()
        })
        .collect();
    (a, b)
}
