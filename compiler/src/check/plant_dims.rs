//! The dimensions of a plant's quantities ([`super::dims`] applied to each kind of dynamics):
//! T and V are energies and each generalised force an energy per unit of its coordinate
//! (Lagrangian plants); a link's mass, length, centre of mass and inertia, gravity, and joint
//! angles (chains); ẋ = A x + B u and y = C x + D u row by row (state-space plants). Series
//! connections and `M q'' + K q = u` plants stay unchecked.

use super::dims::{written_dim, Dim, DimBinding, DimScope, Solver, Term};
use super::plant::Decls;
use super::Checker;
use crate::ir::{self, PlantKind};
use crate::syntax::ast::{Expr, ExprKind};

/// What is known of a plant's dimensions after its own checks (`None`: unknown, unchecked).
#[derive(Clone, Debug, Default)]
pub struct PlantDims {
    /// Per parameter.
    pub params: Vec<Option<Dim>>,
    /// Per state.
    pub states: Vec<Option<Dim>>,
    /// Per input.
    pub inputs: Vec<Option<Dim>>,
    /// Per output.
    pub outputs: Vec<Option<Dim>>,
    /// The actuator command (e.g. a voltage).
    pub actuator: Option<Dim>,
}

impl PlantDims {
    /// The units as text, for the generated documentation (see [`ir::Units`]).
    pub fn units(&self) -> ir::Units {
        // A dimensionless signal is most often an angle; a dimensionless parameter a ratio.
        let text = |d: &Option<Dim>, none: &str| match d {
            None => String::new(),
            Some(d) if d.same(Dim::NONE) => none.into(),
            Some(d) => d
                .unit()
                .map_or_else(|| d.to_string(), |u| u.replace('.', "·")),
        };
        let all = |v: &[Option<Dim>], none: &str| v.iter().map(|d| text(d, none)).collect();
        ir::Units {
            states: all(&self.states, "rad"),
            inputs: all(&self.inputs, "rad"),
            outputs: all(&self.outputs, "rad"),
            params: all(&self.params, "1"),
            actuator: text(&self.actuator, "1"),
        }
    }
}

/// The solver and scope of one plant's inference, its inputs' terms and the units declared on
/// its coordinates and states.
struct Env<'a> {
    s: Solver,
    scope: DimScope,
    inputs: Vec<Term>,
    units: Vec<(&'a str, Dim, &'a str)>,
}

impl Env<'_> {
    /// Fixes a declared quantity's dimension; returns the unit it was declared in.
    fn pin(&mut self, name: &str, t: &Term) -> Option<String> {
        let (_, dim, unit) = self.units.iter().find(|(n, ..)| *n == name)?;
        let _ = self.s.unify(t, &Term::known(*dim));
        Some(unit.to_string())
    }
}

fn entries(e: &Expr) -> Vec<Vec<&Expr>> {
    match &e.kind {
        ExprKind::Matrix(rows) => rows.iter().map(|r| r.iter().collect()).collect(),
        _ => vec![vec![e]],
    }
}

impl Checker {
    /// Infers and checks the dimensions of `plant` (already checked otherwise) from its
    /// declarations `d`.
    pub(super) fn plant_dims(&mut self, d: &Decls<'_>, plant: &ir::Plant) -> PlantDims {
        let mut s = Solver::default();
        let mut scope = DimScope::new();
        scope.insert(
            "pi".into(),
            DimBinding::Quantity(Term::known(Dim::NONE), None),
        );
        let params = self.param_dims(&mut s, &mut scope, d, plant);
        let inputs: Vec<Term> = plant.inputs.iter().map(|_| s.fresh()).collect();
        for (name, t) in plant.inputs.iter().zip(&inputs) {
            scope.insert(name.clone(), DimBinding::Quantity(t.clone(), None));
        }
        let units = self.declared_units(d);
        let mut env = Env {
            s,
            scope,
            inputs,
            units,
        };
        let (states, outputs): (Vec<Term>, Vec<Term>) = match &plant.kind {
            PlantKind::Lagrangian(l) => self.lagrangian_dims(&mut env, d, l),
            PlantKind::Chain(c) => self.chain_dims(&mut env, d, c),
            PlantKind::StateSpace(_)
                if d.matrices.contains_key("A")
                    && !d.matrices.contains_key("M")
                    && d.series.is_none() =>
            {
                self.state_space_dims(&mut env, d, plant)
            }
            PlantKind::StateSpace(_) => {
                let states: Vec<Term> = plant.states.iter().map(|_| env.s.fresh()).collect();
                for (name, t) in plant.states.iter().zip(&states) {
                    let _ = env.pin(name, t);
                }
                (
                    states,
                    plant.outputs.iter().map(|_| env.s.fresh()).collect(),
                )
            }
        };
        let actuator = self.actuator_dim(&mut env, d, plant);
        let s = &env.s;
        let known = |ts: &[Term]| ts.iter().map(|t| s.known(t)).collect::<Vec<_>>();
        let dims = PlantDims {
            params: known(&params),
            states: known(&states),
            inputs: known(&env.inputs),
            outputs: known(&outputs),
            actuator: actuator.and_then(|t| s.known(&t)),
        };
        for a in &d.equilibrium {
            let what = format!("the equilibrium of `{}`", a.name.name);
            if let Some(i) = plant.states.iter().position(|x| *x == a.name.name) {
                self.slot(&a.value, dims.states[i], &what);
            } else if let Some(o) = plant.outputs.iter().position(|y| *y == a.name.name) {
                self.slot(&a.value, dims.outputs[o], &what);
            }
        }
        dims
    }

    /// The constants' and parameters' dimensions as written (bounds and parameter sets must
    /// agree with them), bound in `scope`; one term per parameter.
    fn param_dims(
        &mut self,
        s: &mut Solver,
        scope: &mut DimScope,
        d: &Decls<'_>,
        plant: &ir::Plant,
    ) -> Vec<Term> {
        let declared = |s: &mut Solver, e: &Expr| match (written_dim(e), unit_text(e)) {
            (Some(dim), unit) => (Term::known(dim), unit),
            (None, _) => (s.fresh(), None),
        };
        for (name, value) in &d.consts {
            let (t, u) = declared(s, value);
            scope.insert(name.name.clone(), DimBinding::Quantity(t, u));
        }
        let mut params = Vec::new();
        for (name, value, _, bounds) in &d.params {
            let (t, u) = declared(s, value);
            if let Some((lo, hi)) = bounds {
                for b in [lo, hi] {
                    if let Some(bd) = written_dim(b) {
                        let what = format!("the bound and the value of `{}`", name.name);
                        self.dim_mark = self.diags.len();
                        self.agree(s, &Term::known(bd), &t, b.span, &*scope, b, &what, None);
                    }
                }
            }
            scope.insert(name.name.clone(), DimBinding::Quantity(t.clone(), u));
            params.push(t);
        }
        for (_, values) in &d.sets {
            for a in values.iter() {
                if let (Some(i), Some(vd)) =
                    (plant.param_index(&a.name.name), written_dim(&a.value))
                {
                    let what = format!("the value in the set and parameter `{}`", a.name.name);
                    self.dim_mark = self.diags.len();
                    self.agree(
                        s,
                        &Term::known(vd),
                        &params[i],
                        a.value.span,
                        &*scope,
                        &a.value,
                        &what,
                        None,
                    );
                }
            }
        }
        params
    }

    /// T and V are energies, each generalised force an energy per unit of its coordinate; a
    /// coordinate inside sin, cos or tan is an angle. The states (coordinates, velocities) and
    /// outputs.
    fn lagrangian_dims(
        &mut self,
        env: &mut Env<'_>,
        d: &Decls<'_>,
        l: &ir::Lagrangian,
    ) -> (Vec<Term>, Vec<Term>) {
        let time = Term::known(Dim::TIME);
        let coords: Vec<Term> = l.coords.iter().map(|_| env.s.fresh()).collect();
        for (c, t) in l.coords.iter().zip(&coords) {
            let unit = env.pin(c, t);
            env.scope
                .insert(c.clone(), DimBinding::Coord(t.clone(), unit));
        }
        // A coordinate that is the argument of sin, cos or tan is an angle: known
        // first, so that a mistake elsewhere is blamed where it is made.
        let mut angles = Vec::new();
        for e in d
            .kinetic
            .map(|k| k.0)
            .into_iter()
            .chain(d.potential.map(|p| p.0))
            .chain(d.forces.iter().map(|f| f.1))
        {
            trig_arguments(e, &mut angles);
        }
        for (c, t) in l.coords.iter().zip(&coords) {
            if angles.contains(&c.as_str()) {
                let _ = env.s.unify(t, &Term::known(Dim::NONE));
            }
        }
        let energy = Term::known(Dim::ENERGY);
        for (e, what) in [
            (d.kinetic.map(|k| k.0), "the kinetic energy T and an energy"),
            (
                d.potential.map(|p| p.0),
                "the potential energy V and an energy",
            ),
        ] {
            if let Some(e) = e {
                self.expect(&mut env.s, e, None, &energy, &env.scope, what);
            }
        }
        for (coord, value) in &d.forces {
            let Some(i) = l.coords.iter().position(|c| *c == coord.name) else {
                continue;
            };
            let want = energy.plus(&coords[i], -1.0);
            let what = format!(
                "the force on `{}` and an energy per unit of `{}`",
                coord.name, coord.name
            );
            self.expect(&mut env.s, value, None, &want, &env.scope, &what);
        }
        let velocities: Vec<Term> = coords.iter().map(|t| t.plus(&time, -1.0)).collect();
        let states: Vec<Term> = coords.iter().chain(&velocities).cloned().collect();
        let outputs = l.output_coords.iter().map(|&i| states[i].clone()).collect();
        (states, outputs)
    }

    /// Links' masses, lengths, centres of mass and inertias, gravity, joint angles and limits;
    /// the inputs are joint torques.
    fn chain_dims(
        &mut self,
        env: &mut Env<'_>,
        d: &Decls<'_>,
        c: &ir::Chain,
    ) -> (Vec<Term>, Vec<Term>) {
        // A revolute joint's coordinate is an angle and its input a torque; a prismatic
        // joint's a length and a force.
        let coord_dim = |j: &ir::Joint| match j.kind {
            ir::JointKind::Revolute => Dim::NONE,
            ir::JointKind::Prismatic => Dim::LENGTH,
        };
        for ((name, _, _, limit), joint) in d.joints.iter().zip(&c.joints) {
            let dim = coord_dim(joint);
            env.scope
                .insert(name.name.clone(), DimBinding::Coord(Term::known(dim), None));
            if let Some((lo, hi)) = limit {
                for b in [lo, hi] {
                    self.slot(b, Some(dim), &format!("the limit of joint `{}`", name.name));
                }
            }
        }
        if let Some((g, _)) = d.gravity {
            self.each_entry(g, Some(Dim::ACCELERATION), "gravity");
        }
        for (link, _, props, _) in &d.links {
            for a in props.iter() {
                let want = match a.name.name.as_str() {
                    "mass" => Dim::MASS,
                    "length" | "com" | "origin" => Dim::LENGTH,
                    "inertia" => Dim::INERTIA,
                    _ => continue,
                };
                let what = format!("the {} of link `{}` and {want}", a.name.name, link.name);
                let parts: Vec<&Expr> = match &a.value.kind {
                    ExprKind::Tuple(items) => items.iter().collect(),
                    _ => vec![&a.value],
                };
                for p in parts {
                    self.expect(&mut env.s, p, None, &Term::known(want), &env.scope, &what);
                }
            }
        }
        for (t, &j) in env.inputs.iter().zip(&c.actuated) {
            let effort = match c.joints[j].kind {
                ir::JointKind::Revolute => Dim::ENERGY,
                ir::JointKind::Prismatic => Dim::FORCE,
            };
            let _ = env.s.unify(t, &Term::known(effort));
        }
        let per_second = Dim([0.0, 0.0, -1.0, 0.0]);
        let coords = c.joints.iter().map(|j| Term::known(coord_dim(j)));
        let rates = c
            .joints
            .iter()
            .map(|j| Term::known(coord_dim(j).plus(per_second)));
        let states: Vec<Term> = coords.chain(rates).collect();
        let outputs = c.output_joints.iter().map(|&i| states[i].clone()).collect();
        (states, outputs)
    }

    /// ẋ = A x + B u and y = C x + D u, entry by entry.
    fn state_space_dims(
        &mut self,
        env: &mut Env<'_>,
        d: &Decls<'_>,
        plant: &ir::Plant,
    ) -> (Vec<Term>, Vec<Term>) {
        let time = Term::known(Dim::TIME);
        let inputs = env.inputs.clone();
        let states: Vec<Term> = plant.states.iter().map(|_| env.s.fresh()).collect();
        for (name, t) in plant.states.iter().zip(&states) {
            let unit = env.pin(name, t);
            env.scope
                .insert(name.clone(), DimBinding::Quantity(t.clone(), unit));
        }
        let outputs: Vec<Term> = plant.outputs.iter().map(|_| env.s.fresh()).collect();
        let rates: Vec<Term> = states.iter().map(|t| t.plus(&time, -1.0)).collect();
        for (name, rows, cols) in [
            ("A", &rates, &states),
            ("B", &rates, &inputs),
            ("C", &outputs, &states),
            ("D", &outputs, &inputs),
        ] {
            let Some((m, _)) = d.matrices.get(name) else {
                continue;
            };
            for (i, row) in entries(m).into_iter().enumerate() {
                for (j, e) in row.into_iter().enumerate() {
                    let (Some(lhs), Some(col)) = (rows.get(i), cols.get(j)) else {
                        continue;
                    };
                    let what = format!(
                        "{name}[{}, {}] times its column's quantity and its row's",
                        i + 1,
                        j + 1
                    );
                    self.expect(&mut env.s, e, Some(col), lhs, &env.scope, &what);
                }
            }
        }
        (states, outputs)
    }

    /// The actuator command's dimension, from its map (its limits must agree with it).
    fn actuator_dim(
        &mut self,
        env: &mut Env<'_>,
        d: &Decls<'_>,
        plant: &ir::Plant,
    ) -> Option<Term> {
        if let (Some(_), Some((crate::syntax::ast::PlantStmt::Actuator { value, limit, .. }, _))) =
            (&plant.actuator, d.actuator)
        {
            let t = self.infer_stmt(&mut env.s, value, &env.scope);
            if let (Some(t), Some((lo, hi))) = (&t, limit) {
                for b in [lo, hi] {
                    if let Some(bd) = written_dim(b) {
                        self.dim_mark = self.diags.len();
                        self.agree(
                            &mut env.s,
                            &Term::known(bd),
                            t,
                            b.span,
                            &env.scope,
                            b,
                            "the actuator limit and the actuator command",
                            None,
                        );
                    }
                }
            }
            return t;
        }
        None
    }

    /// The dimensions of the units declared on coordinates and states (`coord x : m`). A
    /// declaration names the quantity's SI unit: icc computes in SI, so a scaled unit (`mm`,
    /// `deg`) would misstate what the numbers are, and is refused.
    fn declared_units<'a>(&mut self, d: &Decls<'a>) -> Vec<(&'a str, Dim, &'a str)> {
        let mut out = Vec::new();
        for (name, (text, span)) in &d.units {
            let u = match super::units::unit(text) {
                Ok(u) => u,
                Err(e) => {
                    self.diags.push(crate::diag::Diagnostic::error(
                        *span,
                        format!("the unit declared on `{}` cannot be used: {e}", name.name),
                        "not a unit icc knows",
                    ));
                    continue;
                }
            };
            if (u.scale - 1.0).abs() > 1e-12 {
                let dim = Dim(u.dim.0.map(f64::from));
                let si = if u.angle { Some("rad") } else { dim.unit() };
                let mut diag = crate::diag::Diagnostic::error(
                    *span,
                    format!(
                        "`{}` is declared in `{text}`, a scaled unit; icc computes in SI units",
                        name.name
                    ),
                    "not an SI unit",
                );
                if let Some(si) = si {
                    diag = diag.with_note(format!(
                        "declare `{} : {si}`; values may still be written in `{text}` \
                         wherever a number is given",
                        name.name
                    ));
                }
                self.diags.push(diag);
                continue;
            }
            out.push((
                name.name.as_str(),
                Dim(u.dim.0.map(f64::from)),
                text.as_str(),
            ));
        }
        out
    }

    /// Checks each entry of a tuple (or the value) against `want`.
    pub(crate) fn each_entry(&mut self, e: &Expr, want: Option<Dim>, what: &str) {
        match &e.kind {
            ExprKind::Tuple(items) => {
                for x in items {
                    self.slot(x, want, what);
                }
            }
            _ => {
                self.slot(e, want, what);
            }
        }
    }
}

/// The unit written on a number (`0.3 m` → `m`).
fn unit_text(e: &Expr) -> Option<String> {
    match &e.kind {
        ExprKind::Quantity(_, u) => Some(u.clone()),
        ExprKind::Neg(a) => unit_text(a),
        _ => None,
    }
}

/// Names that stand alone (or negated) as the argument of `sin`, `cos` or `tan` in `e`.
fn trig_arguments<'a>(e: &'a Expr, out: &mut Vec<&'a str>) {
    match &e.kind {
        ExprKind::Call(f, args) => {
            for a in args {
                if ["sin", "cos", "tan"].contains(&f.name.as_str()) {
                    let mut v = &a.value;
                    while let ExprKind::Neg(inner) = &v.kind {
                        v = inner;
                    }
                    if let ExprKind::Var(id) = &v.kind {
                        out.push(&id.name);
                    }
                }
                trig_arguments(&a.value, out);
            }
        }
        ExprKind::Neg(a) => trig_arguments(a, out),
        ExprKind::Binary(_, a, b) => {
            trig_arguments(a, out);
            trig_arguments(b, out);
        }
        _ => {}
    }
}
