//! Dimensional analysis: every quantity of a plant gets a dimension — from the units written
//! on numbers, from its role (T and V are energies, a revolute joint's angle is dimensionless,
//! a link's mass is a mass) or by inference — and every sum, function argument and slot must
//! agree. Unknown dimensions (a parameter or constant written without a unit, a coordinate, an
//! input, a state) are solved for as a linear system over the exponents; a system without a
//! solution is a mismatch, reported where the contradiction appears.
//!
//! The radian is dimensionless (as in SI): `deg` and `rad` may stand wherever a dimensionless
//! quantity is expected, and nowhere else. A bare number is dimensionless inside a product,
//! quotient, power or function, and takes the dimension its place needs where it stands alone
//! (a whole slot value, a matrix entry, an operand of `+` or `-`), since it is then written in
//! SI units.

use std::fmt;

use super::units::parse_unit;
use super::Checker;
use crate::diag::{Diagnostic, Span};
use crate::syntax::ast::{BinOp, Expr, ExprKind};

/// Exponents of m, kg, s, A (rational exponents allowed: `sqrt(m)`).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Dim(pub [f64; 4]);

const TOL: f64 = 1e-9;

impl Dim {
    /// Dimensionless (ratios and angles).
    pub const NONE: Dim = Dim([0.0; 4]);
    /// Energy, kg·m²/s².
    pub const ENERGY: Dim = Dim([2.0, 1.0, -2.0, 0.0]);
    /// Length, m.
    pub const LENGTH: Dim = Dim([1.0, 0.0, 0.0, 0.0]);
    /// Mass, kg.
    pub const MASS: Dim = Dim([0.0, 1.0, 0.0, 0.0]);
    /// Time, s.
    pub const TIME: Dim = Dim([0.0, 0.0, 1.0, 0.0]);
    /// Moment of inertia, kg·m².
    pub const INERTIA: Dim = Dim([2.0, 1.0, 0.0, 0.0]);
    /// Acceleration, m/s².
    pub const ACCELERATION: Dim = Dim([1.0, 0.0, -2.0, 0.0]);
    /// Force, N.
    pub const FORCE: Dim = Dim([1.0, 1.0, -2.0, 0.0]);

    /// From the integer exponents of a parsed unit.
    pub fn of_unit(text: &str) -> Option<Dim> {
        parse_unit(text).map(|u| Dim(u.dim.0.map(f64::from)))
    }
    /// `self + other` (a product of the quantities).
    pub fn plus(self, o: Dim) -> Dim {
        Dim(std::array::from_fn(|i| self.0[i] + o.0[i]))
    }
    /// `self · k` (a power of the quantity).
    pub fn times(self, k: f64) -> Dim {
        Dim(self.0.map(|x| x * k))
    }
    /// Whether two dimensions are equal.
    pub fn same(self, o: Dim) -> bool {
        (0..4).all(|i| (self.0[i] - o.0[i]).abs() < TOL)
    }
    /// A unit spelling for this dimension, where icc has one.
    pub fn unit(self) -> Option<&'static str> {
        const TABLE: [(&str, [f64; 4]); 17] = [
            ("rad", [0.0, 0.0, 0.0, 0.0]),
            ("m", [1.0, 0.0, 0.0, 0.0]),
            ("kg", [0.0, 1.0, 0.0, 0.0]),
            ("s", [0.0, 0.0, 1.0, 0.0]),
            ("A", [0.0, 0.0, 0.0, 1.0]),
            ("rad/s", [0.0, 0.0, -1.0, 0.0]),
            ("m/s", [1.0, 0.0, -1.0, 0.0]),
            ("m/s^2", [1.0, 0.0, -2.0, 0.0]),
            ("N", [1.0, 1.0, -2.0, 0.0]),
            ("N.m", [2.0, 1.0, -2.0, 0.0]),
            ("kg.m^2", [2.0, 1.0, 0.0, 0.0]),
            ("N.m.s/rad", [2.0, 1.0, -1.0, 0.0]),
            ("N.s/m", [0.0, 1.0, -1.0, 0.0]),
            ("V", [2.0, 1.0, -3.0, -1.0]),
            ("ohm", [2.0, 1.0, -3.0, -2.0]),
            ("H", [2.0, 1.0, -2.0, -2.0]),
            ("W", [2.0, 1.0, -3.0, 0.0]),
        ];
        TABLE
            .iter()
            .find(|(_, d)| self.same(Dim(*d)))
            .map(|(u, _)| *u)
    }
}

impl fmt::Display for Dim {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.same(Dim::NONE) {
            return f.write_str("dimensionless");
        }
        let mut parts = Vec::new();
        for (name, e) in ["m", "kg", "s", "A"].iter().zip(self.0) {
            if e.abs() < TOL {
                continue;
            }
            if (e - 1.0).abs() < TOL {
                parts.push(name.to_string());
            } else if (e - e.round()).abs() < TOL {
                parts.push(format!("{name}^{}", e.round()));
            } else {
                parts.push(format!("{name}^{e:.3}"));
            }
        }
        f.write_str(&parts.join("·"))?;
        if let Some(u) = self.unit() {
            if ["N", "N.m", "N.m.s/rad", "N.s/m", "V", "ohm", "H", "W"].contains(&u) {
                write!(f, " = {u}")?;
            }
        }
        Ok(())
    }
}

/// A dimension that may depend on unknowns: `base + Σ coef · var`.
#[derive(Clone, Debug, Default)]
pub struct Term {
    base: Dim,
    vars: Vec<(usize, f64)>,
}

impl Term {
    /// A known dimension.
    pub fn known(d: Dim) -> Term {
        Term {
            base: d,
            vars: Vec::new(),
        }
    }
    fn var(v: usize) -> Term {
        Term {
            base: Dim::NONE,
            vars: vec![(v, 1.0)],
        }
    }
    /// `self + k · o`.
    pub fn plus(&self, o: &Term, k: f64) -> Term {
        let mut out = self.clone();
        out.base = out.base.plus(o.base.times(k));
        for &(v, c) in &o.vars {
            match out.vars.iter_mut().find(|(w, _)| *w == v) {
                Some(e) => e.1 += k * c,
                None => out.vars.push((v, k * c)),
            }
        }
        out.vars.retain(|(_, c)| c.abs() > TOL);
        out
    }
    fn scale(&self, k: f64) -> Term {
        Term::default().plus(self, k)
    }
}

/// The unknown dimensions of one plant and what is known about them.
#[derive(Clone, Default)]
pub struct Solver {
    /// `solution[v]`: v expressed in free unknowns only.
    solution: Vec<Option<Term>>,
}

impl Solver {
    /// A new unknown.
    pub fn fresh(&mut self) -> Term {
        self.solution.push(None);
        Term::var(self.solution.len() - 1)
    }
    /// `t` with every solved unknown substituted.
    pub fn resolve(&self, t: &Term) -> Term {
        let mut out = Term::known(t.base);
        for &(v, c) in &t.vars {
            match &self.solution[v] {
                Some(s) => out = out.plus(s, c),
                None => out = out.plus(&Term::var(v), c),
            }
        }
        out
    }
    /// The dimension of `t` if it no longer depends on unknowns.
    pub fn known(&self, t: &Term) -> Option<Dim> {
        let r = self.resolve(t);
        r.vars.is_empty().then_some(r.base)
    }
    /// Requires `a = b`; on a contradiction returns both sides as far as they are known.
    pub fn unify(&mut self, a: &Term, b: &Term) -> Result<(), (Term, Term)> {
        let d = self.resolve(&a.plus(b, -1.0));
        let Some(&(v, c)) = d.vars.iter().max_by(|x, y| x.1.abs().total_cmp(&y.1.abs())) else {
            return if d.base.same(Dim::NONE) {
                Ok(())
            } else {
                Err((self.resolve(a), self.resolve(b)))
            };
        };
        // c·v + rest = 0  ⇒  v = −rest / c
        let rest = d.plus(&Term::var(v), -c);
        let value = rest.scale(-1.0 / c);
        for s in self.solution.iter_mut().flatten() {
            if let Some(&(_, k)) = s.vars.iter().find(|(w, _)| *w == v) {
                *s = s.plus(&Term::var(v), -k).plus(&value, k);
            }
        }
        self.solution[v] = Some(value);
        Ok(())
    }
    /// A term for messages: its dimension, or what it is known to depend on.
    pub fn show(&self, t: &Term) -> String {
        match self.known(t) {
            Some(d) => d.to_string(),
            None => "an undetermined dimension".into(),
        }
    }
}

/// What a name means to the dimension inference.
#[derive(Clone, Debug)]
pub enum DimBinding {
    /// A quantity of this (possibly unknown) dimension, with the unit it was written in, if any.
    Quantity(Term, Option<String>),
    /// A coordinate, with its declared unit, if any; `q'` is its dimension over time.
    Coord(Term, Option<String>),
}

/// Names visible to the inference.
pub type DimScope = std::collections::BTreeMap<String, DimBinding>;

/// Evaluates a literal expression (numbers only) for a power's exponent.
fn literal_value(e: &Expr) -> Option<f64> {
    match &e.kind {
        ExprKind::Number(v) => Some(*v),
        ExprKind::Neg(a) => literal_value(a).map(|v| -v),
        ExprKind::Binary(op, a, b) => {
            let (a, b) = (literal_value(a)?, literal_value(b)?);
            Some(match op {
                BinOp::Add => a + b,
                BinOp::Sub => a - b,
                BinOp::Mul => a * b,
                BinOp::Div => a / b,
                BinOp::Pow => a.powf(b),
            })
        }
        _ => None,
    }
}

impl Checker {
    /// The dimension of `e` in `scope`, `None` for a bare literal (which takes whatever its
    /// place needs). Mismatches are reported; the result is then best effort.
    pub(crate) fn infer(&mut self, s: &mut Solver, e: &Expr, scope: &DimScope) -> Option<Term> {
        let none = Term::known(Dim::NONE);
        match &e.kind {
            ExprKind::Number(_) => None,
            ExprKind::Quantity(_, u) => Dim::of_unit(u).map(Term::known),
            ExprKind::Var(id) => match scope.get(&id.name) {
                Some(DimBinding::Quantity(t, _) | DimBinding::Coord(t, _)) => Some(t.clone()),
                // Keywords of a slot (`rod`, `I`) and names reported elsewhere.
                None => None,
            },
            ExprKind::Velocity(id) => match scope.get(&id.name) {
                Some(DimBinding::Coord(t, _)) => Some(t.plus(&Term::known(Dim::TIME), -1.0)),
                _ => None,
            },
            ExprKind::Neg(a) => self.infer(s, a, scope),
            ExprKind::Binary(op @ (BinOp::Add | BinOp::Sub), a, b) => {
                let (ta, tb) = (self.infer(s, a, scope), self.infer(s, b, scope));
                match (ta, tb) {
                    (Some(x), Some(y)) => {
                        let sign = if *op == BinOp::Add { "+" } else { "-" };
                        let what = format!("the two sides of `{sign}`");
                        // After a mismatch the sum has no dimension to check further.
                        self.agree(s, &x, &y, e.span, scope, e, &what, None)
                            .then_some(x)
                    }
                    (x, y) => x.or(y),
                }
            }
            ExprKind::Binary(op @ (BinOp::Mul | BinOp::Div), a, b) => {
                let (ta, tb) = (self.infer(s, a, scope), self.infer(s, b, scope));
                if ta.is_none() && tb.is_none() {
                    return None;
                }
                let k = if *op == BinOp::Mul { 1.0 } else { -1.0 };
                Some(ta.unwrap_or_default().plus(&tb.unwrap_or_default(), k))
            }
            ExprKind::Binary(BinOp::Pow, a, b) => {
                let ta = self.infer(s, a, scope);
                match literal_value(b) {
                    Some(r) if r.is_finite() => ta.map(|t| t.scale(r)),
                    _ => {
                        if let Some(tb) = self.infer(s, b, scope) {
                            self.agree(s, &tb, &none, b.span, scope, b, "an exponent", Some(&none));
                        }
                        if let Some(ta) = &ta {
                            self.agree(
                                s,
                                ta,
                                &none,
                                a.span,
                                scope,
                                a,
                                "the base of a power with a non-constant exponent",
                                Some(&none),
                            );
                        }
                        ta.map(|_| none)
                    }
                }
            }
            ExprKind::Call(f, args) => {
                let arg = args.first()?;
                let t = self.infer(s, &arg.value, scope);
                match f.name.as_str() {
                    "sqrt" => t.map(|t| t.scale(0.5)),
                    "abs" => t,
                    name => {
                        if let Some(t) = &t {
                            self.agree(
                                s,
                                t,
                                &none,
                                arg.value.span,
                                scope,
                                &arg.value,
                                &format!("the argument of `{name}`"),
                                Some(&none),
                            );
                        }
                        Some(none)
                    }
                }
            }
            ExprKind::Tuple(_) | ExprKind::Matrix(_) => None,
        }
    }

    /// [`Checker::infer`] for a statement's expression: one mismatch per statement is reported.
    pub(crate) fn infer_stmt(
        &mut self,
        s: &mut Solver,
        e: &Expr,
        scope: &DimScope,
    ) -> Option<Term> {
        self.dim_mark = self.diags.len();
        self.infer(s, e, scope)
    }

    /// One statement: `e` must have the dimension `offset + (dimension of e) = want`, i.e. `e`'s
    /// dimension plus `offset` equals `want` (`offset` is zero for a plain slot).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn expect(
        &mut self,
        s: &mut Solver,
        e: &Expr,
        offset: Option<&Term>,
        want: &Term,
        scope: &DimScope,
        what: &str,
    ) {
        self.statement(s, |this, s| {
            if let Some(t) = this.infer(s, e, scope) {
                let t = offset.map_or(t.clone(), |o| t.plus(o, 1.0));
                let whole = offset.is_none().then_some(want);
                this.agree(s, &t, want, e.span, scope, e, what, whole);
            }
        });
    }

    /// Runs one statement's checks; if it reports a mismatch, what it taught the solver is
    /// forgotten, so that one mistake does not spread into the statements after it.
    pub(crate) fn statement<T>(
        &mut self,
        s: &mut Solver,
        f: impl FnOnce(&mut Checker, &mut Solver) -> T,
    ) -> T {
        let (saved, before) = (s.clone(), self.diags.len());
        self.dim_mark = before;
        let out = f(self, s);
        if self.diags.len() > before {
            *s = saved;
        }
        out
    }

    /// Requires `found` (of `e`, at `span`) to have the dimension `want`; a mismatch is an error
    /// naming both and the units written inside `e`, and, where changing one written unit
    /// would make `e` consistent (with `whole`, the dimension all of `e` must have), that unit.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn agree(
        &mut self,
        s: &mut Solver,
        found: &Term,
        want: &Term,
        span: Span,
        scope: &DimScope,
        e: &Expr,
        what: &str,
        whole: Option<&Term>,
    ) -> bool {
        let probe = s.clone();
        let Err((x, y)) = s.unify(found, want) else {
            return true;
        };
        if self.diags.len() > self.dim_mark {
            return false;
        }
        let (xs, ys) = (s.show(&x), s.show(&y));
        let mut d = Diagnostic::error(
            span,
            format!("dimension mismatch: {what} must agree, but one is {xs} and the other {ys}"),
            format!("{xs} here, {ys} expected"),
        );
        let written = units_written(e, scope);
        if let Some(hint) = culprit(&probe, e, scope, whole) {
            d = d.with_note(hint);
        } else if !written.is_empty() {
            d = d.with_note(format!("units written here: {}", written.join(", ")));
        }
        self.diags.push(d);
        false
    }

    /// Requires the constant slot value `e` (an initial state, a threshold, a limit) to have the
    /// dimension `want` (skipped where `want` is unknown or `e` carries no unit).
    pub(crate) fn slot(&mut self, e: &Expr, want: Option<Dim>, what: &str) -> bool {
        self.dim_mark = self.diags.len();
        let (Some(want), Some(found)) = (want, written_dim(e)) else {
            return true;
        };
        if found.same(want) {
            return true;
        }
        let need = if want.same(Dim::NONE) {
            "dimensionless (an angle in rad or deg, or a plain number)".to_string()
        } else {
            format!("in {want}")
        };
        let written = if found.same(Dim::NONE) {
            "as an angle, which is dimensionless".to_string()
        } else {
            format!("in {found}")
        };
        let mut d = Diagnostic::error(
            e.span,
            format!("{what} must be {need}, but is written {written}"),
            format!("expected {want}"),
        );
        if want.same(Dim::NONE) {
            d = d.with_note("write it in `rad` or `deg`, or as a plain number");
        } else if let Some(u) = want.unit() {
            d = d.with_note(format!("write it in `{u}` (or another unit of {want})"));
        }
        self.diags.push(d);
        false
    }
}

/// The dimension a constant expression's written units give it (`None`: no unit written).
pub fn written_dim(e: &Expr) -> Option<Dim> {
    let mut s = Solver::default();
    let mut sink = Checker::default();
    sink.infer(&mut s, e, &DimScope::new())
        .and_then(|t| s.known(&t))
}

/// The one name with a written unit whose unit, if it were left to inference, would make `e`
/// consistent (and of dimension `whole`): "`l_p` is written in deg; here it must be in m".
fn culprit(s: &Solver, e: &Expr, scope: &DimScope, whole: Option<&Term>) -> Option<String> {
    let mut found = Vec::new();
    for (name, b) in scope {
        let DimBinding::Quantity(_, Some(unit)) = b else {
            continue;
        };
        if !mentions(e, name) {
            continue;
        }
        let mut s = s.clone();
        let mut scope = scope.clone();
        let free = s.fresh();
        scope.insert(name.clone(), DimBinding::Quantity(free.clone(), None));
        let mut sink = Checker::default();
        let t = sink.infer(&mut s, e, &scope);
        let fits = sink.diags.is_empty()
            && match (whole, t) {
                (Some(w), Some(t)) => s.unify(&t, w).is_ok(),
                _ => true,
            };
        let was = Dim::of_unit(unit).unwrap_or_default();
        // Only the common slips: an angle unit on a quantity that has a dimension, or a base
        // unit (m, kg, s, A) in place of another.
        let base = |d: Dim| {
            d.0.iter().filter(|x| x.abs() > TOL).count() == 1
                && d.0.iter().all(|x| x.abs() < TOL || (x - 1.0).abs() < TOL)
        };
        let plausible =
            |d: &Dim| d.unit().is_some() && (was.same(Dim::NONE) || base(*d) && base(was));
        if let (true, Some(meant)) = (fits, s.known(&free).filter(plausible)) {
            let spell = meant.unit().map_or(String::new(), |u| format!(" (`{u}`)"));
            found.push(format!(
                "`{name}` is written in {unit} ({was}); this expression is consistent if it is in {meant}{spell}"
            ));
        }
    }
    (found.len() == 1).then(|| found.remove(0))
}

fn mentions(e: &Expr, name: &str) -> bool {
    match &e.kind {
        ExprKind::Var(id) | ExprKind::Velocity(id) => id.name == name,
        ExprKind::Neg(a) => mentions(a, name),
        ExprKind::Binary(_, a, b) => mentions(a, name) || mentions(b, name),
        ExprKind::Call(_, args) => args.iter().any(|a| mentions(&a.value, name)),
        ExprKind::Tuple(items) => items.iter().any(|x| mentions(x, name)),
        ExprKind::Matrix(rows) => rows.iter().flatten().any(|x| mentions(x, name)),
        _ => false,
    }
}

/// `name in unit` for every name with a written unit used in `e`, and the units on its numbers.
fn units_written(e: &Expr, scope: &DimScope) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack = vec![e];
    while let Some(e) = stack.pop() {
        match &e.kind {
            ExprKind::Var(id) | ExprKind::Velocity(id) => {
                let item = match scope.get(&id.name) {
                    Some(DimBinding::Quantity(_, Some(u))) => {
                        let what = Dim::of_unit(u).map_or(String::new(), |d| format!(" ({d})"));
                        format!("`{}` in {u}{what}", id.name)
                    }
                    Some(DimBinding::Coord(_, Some(u))) => format!("`{}` declared in {u}", id.name),
                    _ => continue,
                };
                if !out.contains(&item) {
                    out.push(item);
                }
            }
            ExprKind::Quantity(_, u) => {
                let item = format!("a number in {u}");
                if !out.contains(&item) {
                    out.push(item);
                }
            }
            ExprKind::Neg(a) => stack.push(a),
            ExprKind::Binary(_, a, b) => {
                stack.push(a);
                stack.push(b);
            }
            ExprKind::Call(_, args) => stack.extend(args.iter().map(|a| &a.value)),
            _ => {}
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solver_finds_and_refuses() {
        let mut s = Solver::default();
        let (x, y) = (s.fresh(), s.fresh());
        // x·y = kg·m², x = kg ⇒ y = m²
        let xy = x.plus(&y, 1.0);
        s.unify(&xy, &Term::known(Dim::INERTIA)).unwrap();
        s.unify(&x, &Term::known(Dim::MASS)).unwrap();
        assert!(s.known(&y).unwrap().same(Dim([2.0, 0.0, 0.0, 0.0])));
        // y = m contradicts
        assert!(s.unify(&y, &Term::known(Dim::LENGTH)).is_err());
        // sqrt: half exponents
        assert!(Term::known(Dim::INERTIA)
            .scale(0.5)
            .base
            .same(Dim([1.0, 0.5, 0.0, 0.0])));
        assert_eq!(Dim::ENERGY.to_string(), "m^2·kg·s^-2 = N.m");
        assert_eq!(Dim::of_unit("V.s/rad").unwrap().unit(), None);
    }
}
