//! Lowering expressions: names to indices, units to SI, constants folded; and numeric
//! evaluation of constant scalars and matrices.

use std::collections::BTreeMap;

use super::units::{parse_unit, Dim, UnitError};
use super::Checker;
use crate::diag::{suggest, Diagnostic, Span};
use crate::ir::{self, Func, Mat};
use crate::syntax::ast::{BinOp, Expr, ExprKind};

/// What a name means in an expression.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Binding {
    /// A folded number (constants, `pi`).
    Value(f64),
    /// Parameter φ_i.
    Param(usize),
    /// Coordinate q_i (velocities allowed as `q'`).
    Coord(usize),
    /// State x_i.
    State(usize),
    /// Input u_i.
    Input(usize),
}

/// The names visible in an expression.
#[derive(Clone, Debug, Default)]
pub struct Scope {
    /// Name → meaning.
    pub names: BTreeMap<String, Binding>,
    /// What the scope is for, for messages ("plant `rotpen`").
    pub what: String,
    /// The nominal value of each parameter [`Binding::Param`] names: a sub-expression of
    /// parameters and numbers alone must be finite there.
    pub param_values: Vec<f64>,
}

impl Scope {
    /// A scope with `pi` only.
    pub fn new(what: impl Into<String>) -> Scope {
        let mut names = BTreeMap::new();
        names.insert("pi".to_string(), Binding::Value(std::f64::consts::PI));
        Scope {
            names,
            what: what.into(),
            param_values: Vec::new(),
        }
    }

    /// Adds a binding.
    pub fn bind(&mut self, name: &str, b: Binding) {
        self.names.insert(name.to_string(), b);
    }
}

/// A matrix-valued intermediate: scalars, lazily sized identities, and dense matrices.
#[derive(Clone, Debug)]
enum Value {
    Scalar(f64),
    /// `s * I`, sized by its context.
    Identity(f64),
    Matrix(Mat),
}

fn bin(op: BinOp, a: ir::Expr, b: ir::Expr) -> ir::Expr {
    let (a, b) = (Box::new(a), Box::new(b));
    match op {
        BinOp::Add => ir::Expr::Add(a, b),
        BinOp::Sub => ir::Expr::Sub(a, b),
        BinOp::Mul => ir::Expr::Mul(a, b),
        BinOp::Div => ir::Expr::Div(a, b),
        BinOp::Pow => ir::Expr::Pow(a, b),
    }
}

fn shape(m: &Mat) -> (usize, usize) {
    (m.len(), m.first().map_or(0, Vec::len))
}

impl Checker {
    /// Converts a quantity to SI, reporting unknown units.
    pub(crate) fn quantity(&mut self, value: f64, unit: &str, span: Span) -> Option<f64> {
        match super::units::unit(unit) {
            Ok(u) => Some(value * u.scale),
            Err(e) => {
                let label = match e {
                    UnitError::Unknown(_) => "unknown unit",
                    UnitError::Exponent(_) => "exponent out of range",
                };
                self.diags
                    .push(Diagnostic::error(span, e.to_string(), label));
                None
            }
        }
    }

    /// Lowers a scalar expression in `scope`. Reports every problem; `None` if any. A
    /// sub-expression of numbers and parameters alone that is not finite at the parameters'
    /// nominal values (`0/0`, `1/(k - 1)` at k = 1, `sqrt(-1)`) is refused where it is written:
    /// the simplifier would otherwise be free to fold `0·(1/0)` to 0.
    pub(crate) fn lower(&mut self, e: &Expr, scope: &Scope) -> Option<ir::Expr> {
        let lowered = self.lower_rec(e, scope)?;
        self.nominal(e, scope).ok()?;
        Some(lowered)
    }

    /// The value of `e` at the parameters' nominal values when it depends on nothing else
    /// (`Ok(None)` when it does); the innermost sub-expression that is not finite there is
    /// reported and `Err` returned. Only called on expressions that lowered without a problem.
    fn nominal(&mut self, e: &Expr, scope: &Scope) -> Result<Option<f64>, ()> {
        let value = match &e.kind {
            ExprKind::Number(v) => Some(*v),
            ExprKind::Quantity(v, u) => parse_unit(u).map(|u| v * u.scale),
            ExprKind::Var(id) => match scope.names.get(&id.name) {
                Some(Binding::Value(v)) => Some(*v),
                Some(Binding::Param(i)) => scope.param_values.get(*i).copied(),
                _ => None,
            },
            ExprKind::Neg(a) => self.nominal(a, scope)?.map(|v| -v),
            ExprKind::Binary(op, a, b) => {
                let (x, y) = (self.nominal(a, scope)?, self.nominal(b, scope)?);
                x.zip(y).map(|(x, y)| {
                    bin(*op, ir::Expr::Num(x), ir::Expr::Num(y)).eval(&ir::Env::default())
                })
            }
            ExprKind::Call(f, args) => match (Func::from_name(&f.name), args.first()) {
                (Some(func), Some(a)) => self.nominal(&a.value, scope)?.map(|v| func.apply(v)),
                _ => None,
            },
            ExprKind::Velocity(_) | ExprKind::Tuple(_) | ExprKind::Matrix(_) => None,
        };
        match value {
            Some(v) if !v.is_finite() => {
                let mut d = Diagnostic::error(
                    e.span,
                    format!("this expression is not a finite number in {}", scope.what),
                    format!("= {v}"),
                );
                if !scope.param_values.is_empty() {
                    d = d.with_note("parameters are evaluated at their nominal values");
                }
                self.diags.push(d);
                Err(())
            }
            v => Ok(v),
        }
    }

    fn lower_rec(&mut self, e: &Expr, scope: &Scope) -> Option<ir::Expr> {
        Some(match &e.kind {
            ExprKind::Number(v) => ir::Expr::Num(*v),
            ExprKind::Quantity(v, u) => ir::Expr::Num(self.quantity(*v, u, e.span)?),
            ExprKind::Var(id) => match scope.names.get(&id.name) {
                Some(Binding::Value(v)) => ir::Expr::Num(*v),
                Some(Binding::Param(i)) => ir::Expr::Param(*i),
                Some(Binding::Coord(i)) => ir::Expr::Coord(*i),
                Some(Binding::State(i)) => ir::Expr::State(*i),
                Some(Binding::Input(i)) => ir::Expr::Input(*i),
                None => {
                    self.unknown_name(&id.name, id.span, scope);
                    return None;
                }
            },
            ExprKind::Velocity(id) => match scope.names.get(&id.name) {
                Some(Binding::Coord(i)) => ir::Expr::Vel(*i),
                Some(_) => {
                    self.diags.push(
                        Diagnostic::error(
                            e.span,
                            format!(
                                "`{}` is not a generalised coordinate, so `{}'` has no meaning",
                                id.name, id.name
                            ),
                            "not a coordinate",
                        )
                        .with_note("velocities `q'` exist only for names declared with `coord`"),
                    );
                    return None;
                }
                None => {
                    self.unknown_name(&id.name, id.span, scope);
                    return None;
                }
            },
            ExprKind::Neg(a) => ir::Expr::Neg(Box::new(self.lower_rec(a, scope)?)),
            ExprKind::Binary(op, a, b) => {
                let (a, b) = (self.lower_rec(a, scope), self.lower_rec(b, scope));
                bin(*op, a?, b?)
            }
            ExprKind::Call(f, args) => {
                let Some(func) = Func::from_name(&f.name) else {
                    let known = ["sin", "cos", "tan", "exp", "log", "sqrt", "abs"];
                    let mut d = Diagnostic::error(
                        f.span,
                        format!("unknown function `{}`", f.name),
                        "unknown function",
                    )
                    .with_note(format!("scalar functions are {}", known.join(", ")));
                    if let Some(s) = suggest(&f.name, known) {
                        d = d.with_note(format!("did you mean `{s}`?"));
                    }
                    self.diags.push(d);
                    return None;
                };
                if args.len() != 1 || args[0].name.is_some() {
                    self.diags.push(Diagnostic::error(
                        e.span,
                        format!("`{}` takes exactly one positional argument", f.name),
                        format!("{} argument(s) given", args.len()),
                    ));
                    return None;
                }
                ir::Expr::Call(func, Box::new(self.lower_rec(&args[0].value, scope)?))
            }
            ExprKind::Tuple(_) | ExprKind::Matrix(_) => {
                self.diags.push(Diagnostic::error(
                    e.span,
                    format!(
                        "expected a scalar expression in {}, found a vector or matrix",
                        scope.what
                    ),
                    "not a scalar",
                ));
                return None;
            }
        })
    }

    pub(crate) fn unknown_name(&mut self, name: &str, span: Span, scope: &Scope) {
        let mut d = Diagnostic::error(
            span,
            format!("unknown name `{name}` in {}", scope.what),
            "not declared",
        );
        if let Some(s) = suggest(name, scope.names.keys().map(String::as_str)) {
            d = d.with_note(format!("did you mean `{s}`?"));
        }
        if parse_unit(name).is_some() {
            d = d.with_note(format!(
                "`{name}` is a unit: a unit follows its number and joins others with `.` and `/`, \
                 as in `0.1 N.m.s` or `2 kg.m^2` (left to right: `a/b.c` is (a/b)·c)"
            ));
        }
        self.diags.push(d);
    }

    /// Evaluates a constant scalar (numbers, units and names bound to values).
    pub(crate) fn constant(&mut self, e: &Expr, scope: &Scope) -> Option<f64> {
        let lowered = self.lower(e, scope)?;
        let mut symbolic = false;
        lowered.for_each_leaf(&mut |l| symbolic |= !matches!(l, ir::Expr::Num(_)));
        if symbolic {
            self.diags.push(
                Diagnostic::error(
                    e.span,
                    format!("expected a constant in {}", scope.what),
                    "depends on a parameter or signal",
                )
                .with_note("only numbers, units and `const` names may appear here"),
            );
            return None;
        }
        let v = lowered.eval(&ir::Env::default());
        if !v.is_finite() {
            self.diags.push(Diagnostic::error(
                e.span,
                "this constant evaluates to a non-finite number",
                format!("= {v}"),
            ));
            return None;
        }
        Some(v)
    }

    /// A closed interval `(lo, hi)` of constants: both finite and `lo < hi` (a reversed or
    /// empty interval is refused, naming `what`).
    pub(crate) fn interval(
        &mut self,
        (lo, hi): (&Expr, &Expr),
        scope: &Scope,
        what: &str,
    ) -> Option<(f64, f64)> {
        let (l, h) = (self.constant(lo, scope), self.constant(hi, scope));
        let (l, h) = (l?, h?);
        if l >= h {
            self.diags.push(
                Diagnostic::error(
                    lo.span.to(hi.span),
                    format!("{what} are empty"),
                    format!("{l} ≥ {h}"),
                )
                .with_note("write the lower end first: (lo, hi) with lo < hi"),
            );
            return None;
        }
        Some((l, h))
    }

    /// The dimension of a literal expression, where it can be read off the units written.
    pub(crate) fn literal_dim(e: &Expr) -> Option<Dim> {
        match &e.kind {
            ExprKind::Quantity(_, u) => parse_unit(u).map(|u| u.dim),
            ExprKind::Neg(a) => Self::literal_dim(a),
            ExprKind::Binary(BinOp::Add | BinOp::Sub, a, b) => {
                Self::literal_dim(a).or(Self::literal_dim(b))
            }
            ExprKind::Binary(BinOp::Mul, a, b) => {
                match (Self::literal_dim(a), Self::literal_dim(b)) {
                    (Some(x), Some(y)) => Some(Dim([
                        x.0[0] + y.0[0],
                        x.0[1] + y.0[1],
                        x.0[2] + y.0[2],
                        x.0[3] + y.0[3],
                    ])),
                    (x, y) => x.or(y),
                }
            }
            _ => None,
        }
    }

    /// A constant that must be a time (a plain number is taken as seconds), optionally > 0.
    pub(crate) fn time(
        &mut self,
        e: &Expr,
        scope: &Scope,
        what: &str,
        positive: bool,
    ) -> Option<f64> {
        if let Some(dim) = Self::literal_dim(e) {
            if dim != Dim::TIME {
                self.diags.push(Diagnostic::error(
                    e.span,
                    format!("{what} must be a time, found a quantity in {dim}"),
                    "expected s, ms or us",
                ));
                return None;
            }
        }
        let v = self.constant(e, scope)?;
        if v < 0.0 || (positive && v == 0.0) {
            let need = if positive { "positive" } else { "non-negative" };
            self.diags.push(Diagnostic::error(
                e.span,
                format!("{what} must be {need}"),
                format!("= {v} s"),
            ));
            return None;
        }
        Some(v)
    }

    /// A constant that must be > 0 (`strict`) or ≥ 0.
    pub(crate) fn positive(
        &mut self,
        e: &Expr,
        scope: &Scope,
        what: &str,
        strict: bool,
    ) -> Option<f64> {
        let v = self.constant(e, scope)?;
        if v < 0.0 || (strict && v == 0.0) {
            let need = if strict { "positive" } else { "non-negative" };
            self.diags.push(Diagnostic::error(
                e.span,
                format!("{what} must be {need}"),
                format!("= {v}"),
            ));
            return None;
        }
        Some(v)
    }

    /// A vector of `n` constants: `(a, b, c)` or `[a, b, c]`.
    pub(crate) fn vector(
        &mut self,
        e: &Expr,
        n: usize,
        scope: &Scope,
        mats: &BTreeMap<String, Mat>,
        what: &str,
    ) -> Option<Vec<f64>> {
        let m = self.matrix_value(e, scope, mats)?;
        let m = match m {
            Value::Scalar(v) => vec![vec![v]],
            Value::Matrix(m) => m,
            Value::Identity(_) => {
                self.diags.push(Diagnostic::error(
                    e.span,
                    format!("{what} must be a vector, not `I`"),
                    "expected a vector",
                ));
                return None;
            }
        };
        let (r, c) = shape(&m);
        let flat: Vec<f64> = if c == 1 {
            m.iter().map(|row| row[0]).collect()
        } else if r == 1 {
            m[0].clone()
        } else {
            Vec::new()
        };
        if flat.len() != n {
            self.diags.push(
                Diagnostic::error(
                    e.span,
                    format!("{what} must have {n} entries"),
                    format!("found {r}×{c}"),
                )
                .with_note(format!(
                    "write a tuple of {n} values, e.g. ({})",
                    vec!["0"; n].join(", ")
                )),
            );
            return None;
        }
        Some(flat)
    }

    /// A constant matrix of the given shape. `mats` names matrices the expression may use
    /// (for example the plant's `A`, `B`, `C`).
    pub(crate) fn matrix(
        &mut self,
        e: &Expr,
        rows: usize,
        cols: usize,
        scope: &Scope,
        mats: &BTreeMap<String, Mat>,
        what: &str,
    ) -> Option<Mat> {
        let m = match self.matrix_value(e, scope, mats)? {
            Value::Scalar(v) if rows == 1 && cols == 1 => vec![vec![v]],
            Value::Scalar(v) => {
                self.diags.push(
                    Diagnostic::error(
                        e.span,
                        format!("{what} must be a {rows}×{cols} matrix, found a scalar"),
                        "a scalar",
                    )
                    .with_note(format!(
                        "write `{v} * I` for a scaled identity or `diag(...)` for a diagonal"
                    )),
                );
                return None;
            }
            Value::Identity(s) if rows == cols => identity(rows, s),
            Value::Identity(_) => {
                self.diags.push(Diagnostic::error(
                    e.span,
                    format!("{what} must be {rows}×{cols}; `I` is square"),
                    "not square",
                ));
                return None;
            }
            Value::Matrix(m) => m,
        };
        if shape(&m) != (rows, cols) {
            let (r, c) = shape(&m);
            self.diags.push(Diagnostic::error(
                e.span,
                format!("{what} must be {rows}×{cols}, found {r}×{c}"),
                format!("this is {r}×{c}"),
            ));
            return None;
        }
        Some(m)
    }

    fn matrix_value(
        &mut self,
        e: &Expr,
        scope: &Scope,
        mats: &BTreeMap<String, Mat>,
    ) -> Option<Value> {
        match &e.kind {
            ExprKind::Var(id) if id.name == "I" => Some(Value::Identity(1.0)),
            ExprKind::Var(id) if mats.contains_key(&id.name) => {
                mats.get(&id.name).cloned().map(Value::Matrix)
            }
            ExprKind::Tuple(items) => {
                let col: Option<Vec<f64>> = items.iter().map(|i| self.constant(i, scope)).collect();
                Some(Value::Matrix(col?.into_iter().map(|v| vec![v]).collect()))
            }
            ExprKind::Matrix(rows) => {
                let m: Option<Mat> = rows
                    .iter()
                    .map(|r| {
                        r.iter()
                            .map(|x| self.constant(x, scope))
                            .collect::<Option<Vec<f64>>>()
                    })
                    .collect();
                let m = m?;
                if m.iter().any(|r| r.len() != m[0].len()) {
                    self.diags.push(Diagnostic::error(
                        e.span,
                        "matrix rows have different lengths",
                        "ragged matrix",
                    ));
                    return None;
                }
                Some(Value::Matrix(m))
            }
            ExprKind::Call(f, args) if f.name == "diag" => {
                let vals: Option<Vec<f64>> = args
                    .iter()
                    .map(|a| self.constant(&a.value, scope))
                    .collect();
                let vals = vals?;
                let n = vals.len();
                Some(Value::Matrix(
                    (0..n)
                        .map(|i| (0..n).map(|j| if i == j { vals[i] } else { 0.0 }).collect())
                        .collect(),
                ))
            }
            ExprKind::Call(f, args) if f.name == "transpose" && args.len() == 1 => {
                match self.matrix_value(&args[0].value, scope, mats)? {
                    Value::Matrix(m) => {
                        let (r, c) = shape(&m);
                        Some(Value::Matrix(
                            (0..c).map(|j| (0..r).map(|i| m[i][j]).collect()).collect(),
                        ))
                    }
                    other => Some(other),
                }
            }
            ExprKind::Neg(a) => self.matrix_value(a, scope, mats).map(|v| scale(v, -1.0)),
            ExprKind::Binary(op, a, b) => {
                let (x, y) = (
                    self.matrix_value(a, scope, mats),
                    self.matrix_value(b, scope, mats),
                );
                self.combine(*op, x?, y?, e.span)
            }
            _ => self.constant(e, scope).map(Value::Scalar),
        }
    }

    fn combine(&mut self, op: BinOp, x: Value, y: Value, span: Span) -> Option<Value> {
        use Value::*;
        let mismatch = |this: &mut Self, msg: String| {
            this.diags
                .push(Diagnostic::error(span, msg, "shapes do not fit"));
            None
        };
        match (op, x, y) {
            (_, Scalar(a), Scalar(b)) => {
                let v = bin(op, ir::Expr::Num(a), ir::Expr::Num(b)).eval(&ir::Env::default());
                Some(Scalar(v))
            }
            (BinOp::Mul, Scalar(s), m) | (BinOp::Mul, m, Scalar(s)) => Some(scale(m, s)),
            (BinOp::Div, m, Scalar(s)) => Some(scale(m, 1.0 / s)),
            (BinOp::Add | BinOp::Sub, Identity(a), Identity(b)) => {
                Some(Identity(if op == BinOp::Add { a + b } else { a - b }))
            }
            (BinOp::Mul, Identity(a), Identity(b)) => Some(Identity(a * b)),
            (BinOp::Mul, Identity(a), Matrix(m)) | (BinOp::Mul, Matrix(m), Identity(a)) => {
                Some(scale(Matrix(m), a))
            }
            (BinOp::Add | BinOp::Sub, Identity(a), Matrix(m)) => {
                let i = identity(m.len(), a);
                self.add(op, i, m, span)
            }
            (BinOp::Add | BinOp::Sub, Matrix(m), Identity(a)) => {
                let i = identity(m.len(), a);
                self.add(op, m, i, span)
            }
            (BinOp::Add | BinOp::Sub, Matrix(a), Matrix(b)) => self.add(op, a, b, span),
            (BinOp::Mul, Matrix(a), Matrix(b)) => {
                let ((ra, ca), (rb, cb)) = (shape(&a), shape(&b));
                if ca != rb {
                    return mismatch(self, format!("cannot multiply {ra}×{ca} by {rb}×{cb}"));
                }
                Some(Matrix(
                    (0..ra)
                        .map(|i| {
                            (0..cb)
                                .map(|j| (0..ca).map(|k| a[i][k] * b[k][j]).sum())
                                .collect()
                        })
                        .collect(),
                ))
            }
            _ => mismatch(self, "this operation is not defined for matrices".into()),
        }
    }

    fn add(&mut self, op: BinOp, a: Mat, b: Mat, span: Span) -> Option<Value> {
        if shape(&a) != shape(&b) {
            let ((ra, ca), (rb, cb)) = (shape(&a), shape(&b));
            self.diags.push(Diagnostic::error(
                span,
                format!("cannot add {ra}×{ca} and {rb}×{cb}"),
                "shapes do not fit",
            ));
            return None;
        }
        let sign = if op == BinOp::Add { 1.0 } else { -1.0 };
        Some(Value::Matrix(
            a.iter()
                .zip(&b)
                .map(|(x, y)| x.iter().zip(y).map(|(p, q)| p + sign * q).collect())
                .collect(),
        ))
    }
}

fn identity(n: usize, s: f64) -> Mat {
    (0..n)
        .map(|i| (0..n).map(|j| if i == j { s } else { 0.0 }).collect())
        .collect()
}

fn scale(v: Value, s: f64) -> Value {
    match v {
        Value::Scalar(a) => Value::Scalar(a * s),
        Value::Identity(a) => Value::Identity(a * s),
        Value::Matrix(m) => Value::Matrix(
            m.into_iter()
                .map(|r| r.into_iter().map(|x| x * s).collect())
                .collect(),
        ),
    }
}
