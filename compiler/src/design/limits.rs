//! A controller's `constrain` limits as the runtime's event QP takes them: each an affine
//! function of the plant's absolute state and input, q = c + xᵀx + uᵀu — a state or an input
//! exactly, an output by the design's linearisation y = y_eq + C(x − x_eq) + D(u − u_eq), the
//! actuator's command by its map's Jacobian at the operating point — and the check that the
//! operating point meets them (else no plan can: the event QP starts there).

use super::{Equilibrium, Linearization};
use crate::diag::Diagnostic;
use crate::ir::{self, LimitOn};
use crate::sym::{Graph, Values, Var};

/// One limit, affine in the absolute state and input.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearLimit {
    /// The coefficients of the plant's states.
    pub x: Vec<f64>,
    /// The coefficients of its inputs.
    pub u: Vec<f64>,
    /// c.
    pub offset: f64,
    /// Bounds (absolute).
    pub lo: f64,
    /// Bounds (absolute).
    pub hi: f64,
    /// ρ of a soft limit, 0 for a hard one.
    pub soft: f64,
}

impl LinearLimit {
    /// Its value at (x, u).
    pub fn at(&self, x: &[f64], u: &[f64]) -> f64 {
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(a, b)| a * b).sum::<f64>();
        self.offset + dot(&self.x, x) + dot(&self.u, u)
    }
}

/// The limits of `c` about the operating point `op` of its plant, with the design's
/// linearisation `lin` (for outputs).
pub fn linear(
    plant: &ir::Plant,
    c: &ir::Controller,
    lin: &Linearization,
    op: &Equilibrium,
) -> Vec<LinearLimit> {
    let Some(limits) = &c.limits else {
        return Vec::new();
    };
    let (n, m) = (plant.states.len(), plant.inputs.len());
    let unit = |len: usize, i: usize| (0..len).map(|k| f64::from(u8::from(k == i))).collect();
    limits
        .limits
        .iter()
        .map(|l| {
            let (x, u) = match l.on {
                LimitOn::State(i) => (unit(n, i), vec![0.0; m]),
                LimitOn::Input(i) => (vec![0.0; n], unit(m, i)),
                LimitOn::Output(i) => (
                    lin.c.get(i).cloned().unwrap_or_else(|| vec![0.0; n]),
                    lin.d.get(i).cloned().unwrap_or_else(|| vec![0.0; m]),
                ),
                LimitOn::Actuator => actuator_jacobian(plant, c, op),
            };
            // c = q(x_eq, u_eq) − xᵀx_eq − uᵀu_eq, with q(x_eq, u_eq) its value there.
            let value = match l.on {
                LimitOn::State(i) => op.x[i],
                LimitOn::Input(i) => op.u[i],
                LimitOn::Output(i) => op.y[i],
                LimitOn::Actuator => actuator_value(plant, c, op),
            };
            let mut limit = LinearLimit {
                x,
                u,
                offset: 0.0,
                lo: l.lo,
                hi: l.hi,
                soft: l.soft,
            };
            limit.offset = value - limit.at(&op.x, &op.u);
            limit
        })
        .collect()
}

/// The actuator map's graph over `Var::State` and `Var::Input`, with its root.
fn actuator_graph(plant: &ir::Plant) -> Option<(Graph, crate::sym::Id)> {
    let act = plant.actuator.as_ref()?;
    let n = plant.states.len();
    let mut graph = Graph::new();
    let map = |e: &ir::Expr| match e {
        ir::Expr::Coord(i) => Var::State(*i as u32),
        ir::Expr::Vel(i) => Var::State((n / 2 + i) as u32),
        other => crate::sym::ir_leaf(other),
    };
    let root = graph.from_ir(&act.expr, &map);
    Some((graph, root))
}

fn values(c: &ir::Controller, op: &Equilibrium) -> Values {
    Values {
        params: c.params.clone(),
        states: op.x.clone(),
        inputs: op.u.clone(),
        ..Values::default()
    }
}

fn actuator_value(plant: &ir::Plant, c: &ir::Controller, op: &Equilibrium) -> f64 {
    actuator_graph(plant).map_or(f64::NAN, |(g, root)| g.eval(root, &values(c, op)))
}

fn actuator_jacobian(
    plant: &ir::Plant,
    c: &ir::Controller,
    op: &Equilibrium,
) -> (Vec<f64>, Vec<f64>) {
    let (n, m) = (plant.states.len(), plant.inputs.len());
    let Some((g, root)) = actuator_graph(plant) else {
        return (vec![f64::NAN; n], vec![f64::NAN; m]);
    };
    let vars: Vec<Var> = (0..n as u32)
        .map(Var::State)
        .chain((0..m as u32).map(Var::Input))
        .collect();
    let row = g
        .eval_jacobian(&[root], &vars, &values(c, op))
        .pop()
        .unwrap_or_default();
    let (x, u) = row.split_at(n.min(row.len()));
    (x.to_vec(), u.to_vec())
}

/// Errors for limits the operating point violates (the event QP's plans all start and end
/// there: none could meet them) or whose linearisation is not finite.
pub fn verify(c: &ir::Controller, limits: &[LinearLimit], op: &Equilibrium) -> Vec<Diagnostic> {
    let Some(spec) = &c.limits else {
        return Vec::new();
    };
    let mut diags = Vec::new();
    for (l, written) in limits.iter().zip(&spec.limits) {
        let finite = l.x.iter().chain(&l.u).all(|v| v.is_finite()) && l.offset.is_finite();
        if !finite {
            diags.push(Diagnostic::error(
                written.span,
                format!(
                    "controller `{}`'s limit is not finite at its operating point",
                    c.name
                ),
                "this limit",
            ));
            continue;
        }
        let q = l.at(&op.x, &op.u);
        let slack = 1e-9 * (1.0 + q.abs());
        if q < l.lo - slack || q > l.hi + slack {
            diags.push(
                Diagnostic::error(
                    written.span,
                    format!(
                        "the operating point of controller `{}` violates this limit: the value there is {q}, outside ({}, {})",
                        c.name, l.lo, l.hi
                    ),
                    "violated at the operating point",
                )
                .with_note("the limits are absolute; every plan starts from and returns to the operating point (for an input: the steady input u_eq that holds it), so no plan could meet this one: widen it, or move the operating point"),
            );
        }
    }
    diags
}
