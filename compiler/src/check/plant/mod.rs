//! Checking `plant` blocks: Lagrangian, state-space (and series connections) and chains.

mod state_space;

use std::collections::BTreeMap;

use super::expr::{Binding, Scope};
use super::Checker;
use crate::diag::{Diagnostic, Span};
use crate::ir::{self, PlantKind};
use crate::names;
use crate::syntax::ast::{self, Expr, ExprKind, Ident, PlantStmt};

const PLANT_STATEMENTS: &[(&str, &str)] = &[
    ("param", "param NAME = VALUE [estimate] [in (LOW, HIGH)]"),
    ("const", "const NAME = VALUE"),
    ("coord", "coord NAME, NAME, ..."),
    ("state", "state NAME, NAME, ..."),
    ("input", "input NAME, NAME, ..."),
    ("output", "output NAME, NAME, ..."),
    ("kinetic", "kinetic = EXPRESSION"),
    ("potential", "potential = EXPRESSION"),
    ("force", "force COORD = EXPRESSION"),
    ("equilibrium", "equilibrium COORD = VALUE, ..."),
    (
        "actuator",
        "actuator NAME for INPUT = EXPRESSION [limit (LOW, HIGH)]",
    ),
    ("A", "A = [a, b; c, d]"),
    ("B", "B = [b1; b2]"),
    ("C", "C = [c1, c2]"),
    ("D", "D = [d]"),
    (
        "M",
        "M = [m11, m12; m21, m22]  (with K: M q'' + K q = u, thesis (4.3))",
    ),
    ("K", "K = [k11, k12; k21, k22]"),
    ("series", "series FIRST -> SECOND"),
    ("params", "params NAME { PARAM = VALUE, ... }"),
    ("gravity", "gravity = (gx, gy, gz)"),
    ("joint", "joint NAME revolute|prismatic x|y|z [limit (LOW, HIGH)]"),
    (
        "link",
        "link NAME [parent LINK] { mass = M, length = L, com = (x, y, z), inertia = (Ixx, Iyy, Izz) | rod, origin = (x, y, z) }",
    ),
    ("actuated", "actuated JOINT, JOINT, ..."),
];

pub(super) type ParamDecl<'a> = (&'a Ident, &'a Expr, Option<Span>, Option<&'a (Expr, Expr)>);
/// A joint: its name, kind (`revolute`/`prismatic`), axis and limit.
pub(super) type JointDecl<'a> = (&'a Ident, &'a Ident, &'a Ident, Option<&'a (Expr, Expr)>);
/// A link: its name, parent, properties and span.
pub(super) type LinkDecl<'a> = (&'a Ident, Option<&'a Ident>, &'a [ast::Assign], Span);

/// The declarations of a plant block, gathered before anything is lowered.
#[derive(Default)]
pub(super) struct Decls<'a> {
    pub(super) params: Vec<ParamDecl<'a>>,
    pub(super) consts: Vec<(&'a Ident, &'a Expr)>,
    pub(super) coords: Vec<&'a Ident>,
    /// Units declared on coordinates and states (`coord x : m`).
    pub(super) units: Vec<(&'a Ident, &'a (String, Span))>,
    pub(super) states: Option<(Vec<&'a Ident>, Span)>,
    pub(super) inputs: Vec<&'a Ident>,
    pub(super) outputs: Option<(Vec<&'a Ident>, Span)>,
    pub(super) kinetic: Option<(&'a Expr, Span)>,
    pub(super) potential: Option<(&'a Expr, Span)>,
    pub(super) forces: Vec<(&'a Ident, &'a Expr)>,
    pub(super) equilibrium: Vec<&'a ast::Assign>,
    pub(super) actuator: Option<(&'a PlantStmt, Span)>,
    pub(super) matrices: BTreeMap<String, (&'a Expr, Span)>,
    pub(super) series: Option<((&'a Ident, &'a Ident), Span)>,
    pub(super) sets: Vec<(&'a Ident, &'a [ast::Assign])>,
    pub(super) gravity: Option<(&'a Expr, Span)>,
    pub(super) joints: Vec<JointDecl<'a>>,
    pub(super) links: Vec<LinkDecl<'a>>,
    pub(super) actuated: Option<(Vec<&'a Ident>, Span)>,
}

/// What each plant kind's checker finds: the signals, the dynamics and the actuator map; the
/// parts every plant has (name, parameters, their sets, span) are added in one place.
pub(super) struct Parts {
    pub states: Vec<String>,
    pub inputs: Vec<String>,
    pub outputs: Vec<String>,
    pub kind: PlantKind,
    pub actuator: Option<ir::Actuator>,
}

impl Checker {
    pub(crate) fn check_plant(&mut self, block: &ast::Block<PlantStmt>) -> Option<ir::Plant> {
        let before = self.diags.len();
        let d = self.gather(block);
        let consts = self.consts(&d);
        let mut scope = Scope::new(format!("plant `{}`", block.name.name));
        for (name, v) in &consts {
            scope.bind(name, Binding::Value(*v));
        }
        let params = self.params(&d, &scope);
        for (i, p) in params.iter().enumerate() {
            scope.bind(&p.name, Binding::Param(i));
        }
        scope.param_values = params.iter().map(|p| p.value).collect();
        let param_sets = self.param_sets(&d, &params, &scope);
        let plant = if let Some(((from, to), span)) = d.series {
            self.series_plant(block, &d, from, to, span)
        } else {
            let kinds = [
                d.kinetic.map(|k| ("kinetic", k.1)),
                d.matrices
                    .get("A")
                    .or(d.matrices.get("M"))
                    .map(|a| ("A", a.1)),
                d.joints.first().map(|j| ("joint", j.0.span)),
            ];
            let present: Vec<(&str, Span)> = kinds.into_iter().flatten().collect();
            if present.len() > 1 {
                self.diags.push(
                    Diagnostic::error(present[1].1, format!("plant `{}` mixes two kinds of dynamics", block.name.name), format!("`{}` here", present[1].0))
                        .with_label(present[0].1, format!("`{}` here", present[0].0))
                        .with_note("a plant is Lagrangian (`kinetic`), state-space (`A`, `B`, `C`), a chain (`joint`, `link`) or a `series` connection"),
                );
                return None;
            }
            let parts = match present.first().map(|p| p.0) {
                Some("kinetic") => self.lagrangian(block, &d, &mut scope),
                Some("A") if d.matrices.contains_key("M") => self.second_order(block, &d, &scope),
                Some("A") => self.state_space(block, &d, &mut scope),
                Some(_) => self.chain(block, &d, &mut scope),
                // A statement that failed to read may have been the dynamics: say only that.
                None if self.diags.len() > before => return None,
                None => {
                    self.diags.push(
                        Diagnostic::error(block.name.span, format!("plant `{}` has no dynamics", block.name.name), "nothing to simulate")
                            .with_note("give `kinetic` (and `potential`), state-space matrices `A`, `B`, `C`, a chain of `joint`/`link`, or `series A -> B`"),
                    );
                    None
                }
            };
            parts.map(|p| ir::Plant {
                name: block.name.name.clone(),
                params,
                param_sets,
                states: p.states,
                inputs: p.inputs,
                outputs: p.outputs,
                kind: p.kind,
                actuator: p.actuator,
                span: block.name.span,
                equilibrium_span: d.equilibrium.first().map(|a| a.name.span),
                units: ir::Units::default(),
            })
        };
        let mut plant = (self.diags.len() == before).then_some(plant).flatten()?;
        let dims = if self.skip_dims {
            Default::default()
        } else {
            self.plant_dims(&d, &plant)
        };
        if self.diags.len() != before {
            return None;
        }
        plant.units = dims.units();
        self.dims.insert(plant.name.clone(), dims);
        Some(plant)
    }

    /// Declares `id` in the plant: a name is declared once, and must be one codegen can emit.
    fn declare<'a>(
        &mut self,
        declared: &mut BTreeMap<&'a str, Span>,
        id: &'a Ident,
        block: &ast::Block<PlantStmt>,
    ) {
        if let Some(first) = declared.get(id.name.as_str()) {
            self.diags.push(
                Diagnostic::error(
                    id.span,
                    format!(
                        "`{}` is declared twice in plant `{}`",
                        id.name, block.name.name
                    ),
                    "second declaration",
                )
                .with_label(*first, "first declared here"),
            );
        } else {
            declared.insert(&id.name, id.span);
            self.emittable(id, names::Role::Other);
        }
    }

    /// A plant matrix (`A = ...`), given at most once.
    fn matrix_once<'a>(&mut self, d: &mut Decls<'a>, name: &Ident, value: &'a Expr, span: Span) {
        if let Some((_, first)) = d.matrices.get(&name.name) {
            self.diags.push(
                Diagnostic::error(
                    span,
                    format!("matrix `{}` is given twice", name.name),
                    "second time",
                )
                .with_label(*first, "first given here"),
            );
        } else {
            d.matrices.insert(name.name.clone(), (value, span));
        }
    }

    fn gather<'a>(&mut self, block: &'a ast::Block<PlantStmt>) -> Decls<'a> {
        let mut d = Decls::default();
        let mut declared: BTreeMap<&str, Span> = BTreeMap::new();
        let mut declare = |this: &mut Self, id: &'a Ident| this.declare(&mut declared, id, block);
        for stmt in &block.stmts {
            let span = stmt.span;
            match &stmt.kind {
                PlantStmt::Param {
                    name,
                    value,
                    estimate,
                    bounds,
                } => {
                    declare(self, name);
                    d.params.push((name, value, *estimate, bounds.as_ref()));
                }
                PlantStmt::Const { name, value } => {
                    declare(self, name);
                    d.consts.push((name, value));
                }
                PlantStmt::Coord(ids) => ids.iter().for_each(|id| {
                    declare(self, &id.name);
                    d.coords.push(&id.name);
                    d.units.extend(id.unit.as_ref().map(|u| (&id.name, u)));
                }),
                PlantStmt::State(ids) => {
                    let v: Vec<&Ident> = ids.iter().map(|id| &id.name).collect();
                    if d.states.is_none() {
                        d.units.extend(
                            ids.iter()
                                .filter_map(|id| Some((&id.name, id.unit.as_ref()?))),
                        );
                    }
                    self.once(&mut d.states, v, span, "`state`");
                }
                PlantStmt::Input(ids) => ids.iter().for_each(|id| {
                    declare(self, id);
                    d.inputs.push(id);
                }),
                PlantStmt::Output(ids) => {
                    let v: Vec<&Ident> = ids.iter().collect();
                    self.once(&mut d.outputs, v, span, "`output`");
                }
                PlantStmt::Kinetic(e) => self.once(&mut d.kinetic, e, span, "`kinetic`"),
                PlantStmt::Potential(e) => self.once(&mut d.potential, e, span, "`potential`"),
                PlantStmt::Force { coord, value } => d.forces.push((coord, value)),
                PlantStmt::Equilibrium(a) => d.equilibrium.extend(a.iter()),
                PlantStmt::Actuator { .. } => {
                    self.once(&mut d.actuator, &stmt.kind, span, "`actuator`")
                }
                PlantStmt::Matrix { name, value } => self.matrix_once(&mut d, name, value, span),
                PlantStmt::Series { from, to } => {
                    self.once(&mut d.series, (from, to), span, "`series`")
                }
                PlantStmt::Params { name, values } => d.sets.push((name, values)),
                PlantStmt::Gravity(e) => self.once(&mut d.gravity, e, span, "`gravity`"),
                PlantStmt::Joint {
                    name,
                    kind,
                    axis,
                    limit,
                } => {
                    declare(self, name);
                    d.joints.push((name, kind, axis, limit.as_ref()));
                }
                PlantStmt::Link {
                    name,
                    parent,
                    props,
                } => d.links.push((name, parent.as_ref(), props, span)),
                PlantStmt::Actuated(ids) => {
                    let v: Vec<&Ident> = ids.iter().collect();
                    self.once(&mut d.actuated, v, span, "`actuated`");
                }
                PlantStmt::Unknown(id) => self.unknown_statement(id, "plant", PLANT_STATEMENTS),
            }
        }
        d
    }

    fn consts(&mut self, d: &Decls<'_>) -> Vec<(String, f64)> {
        let mut scope = Scope::new("a constant");
        let mut out = Vec::new();
        for (name, value) in &d.consts {
            if let Some(v) = self.constant(value, &scope) {
                scope.bind(&name.name, Binding::Value(v));
                out.push((name.name.clone(), v));
            }
        }
        out
    }

    fn params(&mut self, d: &Decls<'_>, scope: &Scope) -> Vec<ir::Param> {
        let mut scope = scope.clone();
        scope.what = "a parameter value".into();
        let mut out = Vec::new();
        for (name, value, estimate, bounds) in &d.params {
            let v = self.constant(value, &scope).unwrap_or(f64::NAN);
            let bounds = bounds.and_then(|(lo, hi)| {
                let what = format!("bounds of `{}`", name.name);
                let (l, h) = self.interval((lo, hi), &scope, &what)?;
                if !(l < v && v < h) && v.is_finite() {
                    self.diags.push(
                        Diagnostic::error(
                            value.span,
                            format!("nominal value of `{}` lies outside its bounds", name.name),
                            format!("{v} is not in ({l}, {h})"),
                        )
                        .with_label(lo.span.to(hi.span), "bounds"),
                    );
                }
                Some((l, h))
            });
            out.push(ir::Param {
                name: name.name.clone(),
                value: v,
                estimable: estimate.is_some(),
                bounds,
                span: name.span,
            });
        }
        out
    }

    fn param_sets(
        &mut self,
        d: &Decls<'_>,
        params: &[ir::Param],
        scope: &Scope,
    ) -> BTreeMap<String, Vec<(usize, f64)>> {
        let mut sets = BTreeMap::new();
        let mut first: BTreeMap<&str, Span> = BTreeMap::new();
        for (name, values) in &d.sets {
            if let Some(f) = first.get(name.name.as_str()) {
                self.diags.push(
                    Diagnostic::error(
                        name.span,
                        format!("parameter set `{}` is defined twice", name.name),
                        "second definition",
                    )
                    .with_label(*f, "first defined here"),
                );
                continue;
            }
            if let Some((other, f)) = first
                .iter()
                .find(|(n, _)| n.to_uppercase() == name.name.to_uppercase())
            {
                self.diags.push(
                    Diagnostic::error(
                        name.span,
                        format!(
                            "parameter sets `{other}` and `{}` both become `Params::{}` in the generated crate",
                            name.name,
                            name.name.to_uppercase()
                        ),
                        "same name in capitals",
                    )
                    .with_label(*f, "the other set"),
                );
                continue;
            }
            first.insert(&name.name, name.span);
            self.emittable(name, names::Role::ParamSet);
            let overrides = self.overrides(values, params, scope);
            sets.insert(name.name.clone(), overrides);
        }
        sets
    }

    /// `params SET { NAME = VALUE, ... }`: the values of `plant`'s parameter set `set` (which
    /// must exist) with the overrides applied.
    pub(crate) fn param_set_values(
        &mut self,
        plant: &ir::Plant,
        set: &Ident,
        overrides: &[ast::Assign],
        scope: &Scope,
    ) -> Vec<f64> {
        if !plant.param_sets.contains_key(&set.name) {
            let sets: Vec<&str> = plant.param_sets.keys().map(String::as_str).collect();
            self.unknown("parameter set", set, &sets);
        }
        let mut values = plant.param_values(Some(&set.name));
        for (i, v) in self.overrides(overrides, &plant.params, scope) {
            values[i] = v;
        }
        values
    }

    /// `NAME = VALUE` overrides of parameter values, checked against `params`.
    pub(crate) fn overrides(
        &mut self,
        values: &[ast::Assign],
        params: &[ir::Param],
        scope: &Scope,
    ) -> Vec<(usize, f64)> {
        let names: Vec<&str> = params.iter().map(|p| p.name.as_str()).collect();
        let mut out = Vec::new();
        for a in values {
            let Some(i) = names.iter().position(|n| *n == a.name.name) else {
                self.unknown("parameter", &a.name, &names);
                continue;
            };
            let mut s = scope.clone();
            s.what = "a parameter value".into();
            if let Some(v) = self.constant(&a.value, &s) {
                out.push((i, v));
            }
        }
        out
    }

    pub(super) fn outputs_as(
        &mut self,
        d: &Decls<'_>,
        block: &ast::Block<PlantStmt>,
        names: &[String],
        what: &str,
    ) -> (Vec<String>, Vec<usize>) {
        let Some((outs, _)) = &d.outputs else {
            self.diags.push(
                Diagnostic::error(
                    block.name.span,
                    format!("plant `{}` declares no outputs", block.name.name),
                    "no `output`",
                )
                .with_note(format!(
                    "add `output {}` to say what is measured",
                    names.first().map_or("y", String::as_str)
                )),
            );
            return (Vec::new(), Vec::new());
        };
        let candidates: Vec<&str> = names.iter().map(String::as_str).collect();
        let mut idx = Vec::new();
        for o in outs {
            match names.iter().position(|n| *n == o.name) {
                Some(i) => idx.push(i),
                None => self.unknown(what, o, &candidates),
            }
        }
        (outs.iter().map(|o| o.name.clone()).collect(), idx)
    }

    pub(super) fn equilibrium(
        &mut self,
        d: &Decls<'_>,
        coords: &[String],
        scope: &Scope,
    ) -> Vec<f64> {
        let mut eq = vec![0.0; coords.len()];
        let candidates: Vec<&str> = coords.iter().map(String::as_str).collect();
        for a in &d.equilibrium {
            match coords.iter().position(|c| *c == a.name.name) {
                Some(i) => {
                    if let Some(v) = self.constant(&a.value, scope) {
                        eq[i] = v;
                    }
                }
                None => self.unknown("coordinate", &a.name, &candidates),
            }
        }
        eq
    }

    fn lagrangian(
        &mut self,
        block: &ast::Block<PlantStmt>,
        d: &Decls<'_>,
        scope: &mut Scope,
    ) -> Option<Parts> {
        let coords: Vec<String> = d.coords.iter().map(|c| c.name.clone()).collect();
        if coords.is_empty() {
            self.diags.push(
                Diagnostic::error(
                    block.name.span,
                    format!(
                        "Lagrangian plant `{}` declares no coordinates",
                        block.name.name
                    ),
                    "no `coord`",
                )
                .with_note("add `coord q1, q2` naming the generalised coordinates"),
            );
            return None;
        }
        for (i, c) in coords.iter().enumerate() {
            scope.bind(c, Binding::Coord(i));
        }
        let inputs: Vec<String> = d.inputs.iter().map(|c| c.name.clone()).collect();
        for (i, u) in inputs.iter().enumerate() {
            scope.bind(u, Binding::Input(i));
        }
        let kinetic = d.kinetic.and_then(|(e, _)| self.lower(e, scope));
        let potential = match d.potential {
            Some((e, _)) => self.lower(e, scope),
            None => Some(ir::Expr::Num(0.0)),
        };
        let forces = self.forces(d, &coords, scope);
        let equilibrium = self.equilibrium(d, &coords, scope);
        let (outputs, output_coords) = self.outputs_as(
            d,
            block,
            &mechanical_states(&coords),
            "coordinate or velocity",
        );
        let states: Vec<String> = mechanical_states(&coords);
        let actuator = self.actuator(d, &inputs, scope);
        self.only_lagrangian(block, d);
        Some(Parts {
            states,
            inputs,
            outputs,
            kind: PlantKind::Lagrangian(ir::Lagrangian {
                coords,
                kinetic: kinetic?,
                potential: potential?,
                forces,
                equilibrium,
                output_coords,
            }),
            actuator,
        })
    }

    /// One generalised force per coordinate (zero unless given), each given once.
    fn forces(&mut self, d: &Decls<'_>, coords: &[String], scope: &Scope) -> Vec<ir::Expr> {
        let mut forces = vec![ir::Expr::Num(0.0); coords.len()];
        let mut force_spans: Vec<Option<Span>> = vec![None; coords.len()];
        let candidates: Vec<&str> = coords.iter().map(String::as_str).collect();
        for (coord, value) in &d.forces {
            let Some(i) = coords.iter().position(|c| *c == coord.name) else {
                self.unknown("coordinate", coord, &candidates);
                continue;
            };
            if let Some(first) = force_spans[i] {
                self.diags.push(
                    Diagnostic::error(
                        coord.span,
                        format!("force on `{}` is given twice", coord.name),
                        "second time",
                    )
                    .with_label(first, "first given here")
                    .with_note("write the sum of all generalised forces in one `force` statement"),
                );
                continue;
            }
            force_spans[i] = Some(coord.span);
            if let Some(f) = self.lower(value, scope) {
                forces[i] = f;
            }
        }
        forces
    }

    /// A Lagrangian plant has no states, matrices, gravity or links.
    fn only_lagrangian(&mut self, block: &ast::Block<PlantStmt>, d: &Decls<'_>) {
        if d.states.is_some()
            || !d.matrices.is_empty()
            || d.gravity.is_some()
            || !d.links.is_empty()
        {
            let span = d
                .states
                .as_ref()
                .map(|s| s.1)
                .or(d.matrices.values().next().map(|m| m.1))
                .or(d.gravity.map(|g| g.1))
                .unwrap_or(block.name.span);
            self.diags.push(Diagnostic::error(
                span,
                "this statement does not belong in a Lagrangian plant",
                "not Lagrangian",
            ));
        }
    }

    fn actuator(
        &mut self,
        d: &Decls<'_>,
        inputs: &[String],
        scope: &Scope,
    ) -> Option<ir::Actuator> {
        let (
            PlantStmt::Actuator {
                name,
                input,
                value,
                limit,
            },
            _,
        ) = d.actuator?
        else {
            return None;
        };
        let candidates: Vec<&str> = inputs.iter().map(String::as_str).collect();
        let Some(i) = inputs.iter().position(|u| *u == input.name) else {
            self.unknown("input", input, &candidates);
            return None;
        };
        let expr = self.lower(value, scope)?;
        if !expr_mentions(&expr, &ir::Expr::Input(i)) {
            self.diags.push(Diagnostic::error(
                value.span,
                format!(
                    "actuator map `{}` does not depend on input `{}`",
                    name.name, input.name
                ),
                "input not used",
            ));
            return None;
        }
        let limit = match limit {
            Some((lo, hi)) => Some(self.interval((lo, hi), scope, "actuator limits")?),
            None => None,
        };
        Some(ir::Actuator {
            name: name.name.clone(),
            input: i,
            expr,
            limit,
        })
    }

    fn symbolic_matrix(
        &mut self,
        e: &Expr,
        rows: usize,
        cols: usize,
        scope: &Scope,
        what: &str,
    ) -> Option<Vec<Vec<ir::Expr>>> {
        let m: Vec<Vec<ir::Expr>> = match &e.kind {
            ExprKind::Matrix(r) => {
                let mut out = Vec::new();
                for row in r {
                    let lowered: Option<Vec<ir::Expr>> =
                        row.iter().map(|x| self.lower(x, scope)).collect();
                    out.push(lowered?);
                }
                out
            }
            ExprKind::Tuple(items) => {
                let lowered: Option<Vec<ir::Expr>> =
                    items.iter().map(|x| self.lower(x, scope)).collect();
                lowered?.into_iter().map(|x| vec![x]).collect()
            }
            _ => vec![vec![self.lower(e, scope)?]],
        };
        let (r, c) = (m.len(), m.first().map_or(0, Vec::len));
        if m.iter().any(|row| row.len() != c) {
            self.diags.push(Diagnostic::error(
                e.span,
                format!("rows of {what} have different lengths"),
                "ragged matrix",
            ));
            return None;
        }
        if (r, c) != (rows, cols) {
            self.diags.push(Diagnostic::error(
                e.span,
                format!("{what} must be {rows}×{cols}, found {r}×{c}"),
                format!("this is {r}×{c}"),
            ));
            return None;
        }
        Some(m)
    }
}

fn expr_mentions(e: &ir::Expr, leaf: &ir::Expr) -> bool {
    let mut found = false;
    e.for_each_leaf(&mut |l| found |= l == leaf);
    found
}

/// The states of a mechanical plant: the coordinates, then their velocities `<coord>_dot`.
pub(super) fn mechanical_states(coords: &[String]) -> Vec<String> {
    coords
        .iter()
        .cloned()
        .chain(coords.iter().map(|c| format!("{c}_dot")))
        .collect()
}
