//! Equations of motion: Lagrangian plants by Euler–Lagrange, chains by recursive Newton–Euler,
//! state-space plants passed through. Everything lands in one [`Dynamics`] over state symbols.

mod aba;
mod chain;
mod lagrange;

use std::collections::HashMap;

use crate::ir::{self, PlantKind};
use crate::sym::{ir_leaf, Graph, Id, Values, Var};

pub use aba::aba;
pub use chain::{chain_lagrangian, point_force_torques, rnea};
pub use lagrange::euler_lagrange;

/// M(q) q̈ = rhs(q, q̇, u): the second-order form of a mechanical plant, in coordinate symbols.
#[derive(Clone, Debug)]
pub struct Mechanical {
    /// Number of coordinates n.
    pub n: usize,
    /// Mass matrix M(q), n×n.
    pub mass: Vec<Vec<Id>>,
    /// Velocity terms C(q, q̇)q̇, n.
    pub coriolis: Vec<Id>,
    /// Gravity G(q), n.
    pub gravity: Vec<Id>,
    /// Generalised forces 𝒯(q, q̇, u), n.
    pub forces: Vec<Id>,
    /// rhs = 𝒯 − C q̇ − G, n.
    pub rhs: Vec<Id>,
}

/// ẋ = f(x, u, φ), y = h(x, u, φ) over [`Var::State`], [`Var::Input`], [`Var::Param`].
#[derive(Clone, Debug)]
pub struct Dynamics {
    /// The graph holding every expression below.
    pub graph: Graph,
    /// States, inputs, outputs, parameters.
    pub sizes: Sizes,
    /// The second-order form, for Lagrangian plants and chains (in Coord/Vel/Input symbols).
    pub mechanical: Option<Mechanical>,
    /// ẋ = f, when it is explicit (state-space plants, Lagrangian plants with n ≤ 3 through
    /// the adjugate inverse, chains through the adjugate or the articulated-body algorithm);
    /// `None` for larger Lagrangian plants, whose accelerations come from a solve.
    pub f: Option<Vec<Id>>,
    /// For a mechanical plant, how f's accelerations are written and what each form costs.
    pub forward: Option<Forward>,
    /// y = h.
    pub h: Vec<Id>,
}

/// Sizes of a plant.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sizes {
    /// States n_x.
    pub states: usize,
    /// Inputs n_u.
    pub inputs: usize,
    /// Outputs n_y.
    pub outputs: usize,
    /// Parameters n_φ.
    pub params: usize,
}

/// Coordinates and velocities as states: q_i → x_i, q̇_i → x_{n+i}.
pub fn state_map(graph: &mut Graph, n: usize) -> HashMap<Var, Id> {
    let mut map = HashMap::new();
    for i in 0..n as u32 {
        map.insert(Var::Coord(i), graph.var(Var::State(i)));
        map.insert(Var::Vel(i), graph.var(Var::State(n as u32 + i)));
    }
    map
}

thread_local! {
    static DERIVATIONS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// How many plants [`derive`] has derived on this thread: the pipeline derives each plant once
/// per command ([`crate::derive::derive`]), and a test counts it.
pub fn derivations() -> usize {
    DERIVATIONS.with(std::cell::Cell::get)
}

/// Derives the dynamics of a checked plant. Called only by [`crate::derive::derive`] (and by
/// unit tests of this module).
pub fn derive(plant: &ir::Plant) -> Dynamics {
    DERIVATIONS.with(|n| n.set(n.get() + 1));
    let mut graph = Graph::new();
    let sizes = Sizes {
        states: plant.states.len(),
        inputs: plant.inputs.len(),
        outputs: plant.outputs.len(),
        params: plant.params.len(),
    };
    let parts = match &plant.kind {
        PlantKind::StateSpace(ss) => {
            let (f, h) = state_space(&mut graph, ss);
            (None, Some(f), h, None)
        }
        PlantKind::Lagrangian(l) => {
            let mech = euler_lagrange(&mut graph, l);
            let h = l
                .output_coords
                .iter()
                .map(|&i| graph.var(Var::State(i as u32)))
                .collect();
            let f = explicit_f(&mut graph, &mech);
            let candidates: Vec<(Method, &Vec<Id>)> =
                f.iter().map(|f| (Method::Adjugate, f)).collect();
            let (_, forward) = Forward::choose(&graph, &mech, &candidates);
            (Some(mech), f, h, Some(forward))
        }
        PlantKind::Chain(c) => {
            let mech = chain::chain_mechanics(&mut graph, c, plant.inputs.len());
            let h = c
                .output_joints
                .iter()
                .map(|&i| graph.var(Var::State(i as u32)))
                .collect();
            let (f, forward) = chain_f(&mut graph, c, &mech);
            (Some(mech), Some(f), h, Some(forward))
        }
    };
    let (mechanical, f, h, forward) = parts;
    Dynamics {
        graph,
        sizes,
        mechanical,
        f,
        forward,
        h,
    }
}

/// How a mechanical plant's f computes q̈.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// q̈ = M(q)⁻¹ rhs with the inverse written out by the adjugate (n ≤ 3).
    Adjugate,
    /// Featherstone's articulated-body algorithm, unrolled.
    Aba,
    /// A numeric LU solve of M(q) q̈ = rhs at run time (no symbolic f).
    Solve,
}

impl Method {
    /// Its name in the generated header.
    pub fn describe(self) -> &'static str {
        match self {
            Method::Adjugate => "the adjugate inverse of M(q)",
            Method::Aba => "the articulated-body algorithm",
            Method::Solve => "an LU solve of M(q) q̈ = rhs",
        }
    }
}

/// The form chosen for q̈ and the operation counts ([`crate::sym::op_count`]) of each form
/// considered: the cheapest explicit one is chosen.
#[derive(Clone, Debug, PartialEq)]
pub struct Forward {
    /// The form f uses.
    pub chosen: Method,
    /// (form, operations of f) for every form considered, the LU solve's estimated as M and rhs
    /// plus 2n³/3 + 2n² for the factorisation and substitutions.
    pub costs: Vec<(Method, usize)>,
}

impl Forward {
    /// The cheapest of `candidates` (explicit forms of f; none: the solve) and its index, with
    /// every candidate's operation count and the LU solve's estimate.
    fn choose(
        graph: &Graph,
        mech: &Mechanical,
        candidates: &[(Method, &Vec<Id>)],
    ) -> (usize, Forward) {
        let mut costs: Vec<(Method, usize)> = candidates
            .iter()
            .map(|(m, f)| (*m, crate::sym::op_count(graph, f)))
            .collect();
        let best = (0..costs.len()).min_by_key(|&i| costs[i].1);
        let chosen = best.map_or(Method::Solve, |i| costs[i].0);
        let n = mech.n;
        let mut roots: Vec<Id> = mech.mass.iter().flatten().copied().collect();
        roots.extend(&mech.rhs);
        let lu = crate::sym::op_count(graph, &roots) + 2 * n * n * n / 3 + 2 * n * n;
        costs.push((Method::Solve, lu));
        (best.unwrap_or(0), Forward { chosen, costs })
    }
}

/// A chain's f: through the adjugate (n ≤ 3) or the articulated-body algorithm, whichever costs
/// fewer operations.
fn chain_f(graph: &mut Graph, chain: &ir::Chain, mech: &Mechanical) -> (Vec<Id>, Forward) {
    let acc = aba(graph, chain, &mech.forces);
    let mut candidates = vec![(Method::Aba, state_f(graph, mech.n, &acc))];
    if let Some(f) = explicit_f(graph, mech) {
        candidates.push((Method::Adjugate, f));
    }
    let refs: Vec<(Method, &Vec<Id>)> = candidates.iter().map(|(m, f)| (*m, f)).collect();
    let (best, forward) = Forward::choose(graph, mech, &refs);
    (candidates.swap_remove(best).1, forward)
}

/// ẋ = [q̇; q̈] in state symbols, from q̈ in Coord/Vel symbols.
fn state_f(graph: &mut Graph, n: usize, acc: &[Id]) -> Vec<Id> {
    let map = state_map(graph, n);
    let mut f: Vec<Id> = (0..n)
        .map(|i| graph.var(Var::State((n + i) as u32)))
        .collect();
    f.extend(graph.subst_many(acc, &map));
    f
}

fn state_space(graph: &mut Graph, ss: &ir::StateSpace) -> (Vec<Id>, Vec<Id>) {
    let affine = |graph: &mut Graph, m: &[Vec<ir::Expr>], d: &[Vec<ir::Expr>]| -> Vec<Id> {
        m.iter()
            .zip(d)
            .map(|(row, drow)| {
                let mut terms = Vec::new();
                for (j, e) in row.iter().enumerate() {
                    let a = graph.from_ir(e, &ir_leaf);
                    let x = graph.var(Var::State(j as u32));
                    terms.push(graph.mul2(a, x));
                }
                for (j, e) in drow.iter().enumerate() {
                    let b = graph.from_ir(e, &ir_leaf);
                    let u = graph.var(Var::Input(j as u32));
                    terms.push(graph.mul2(b, u));
                }
                graph.add(&terms)
            })
            .collect()
    };
    let f = affine(graph, &ss.a, &ss.b);
    let h = affine(graph, &ss.c, &ss.d);
    (f, h)
}

/// The largest system whose accelerations are written out through the adjugate inverse.
pub const MAX_EXPLICIT: usize = 3;

pub use crate::ir::MAX_SYMBOLIC_JACOBIAN;

/// ẋ = [q̇; M⁻¹ rhs] with the inverse written out (n ≤ 3), in state symbols.
fn explicit_f(graph: &mut Graph, mech: &Mechanical) -> Option<Vec<Id>> {
    let n = mech.n;
    if n > MAX_EXPLICIT {
        return None;
    }
    let accel = solve_adjugate(graph, &mech.mass, &mech.rhs);
    Some(state_f(graph, n, &accel))
}

/// M⁻¹ r by the adjugate: det(M)⁻¹ · adj(M) · r, for n ≤ 3.
pub fn solve_adjugate(g: &mut Graph, m: &[Vec<Id>], r: &[Id]) -> Vec<Id> {
    let n = m.len();
    let cof = |g: &mut Graph, i: usize, j: usize| -> Id {
        // Cofactor C_ij of M.
        if n == 1 {
            return g.num(1.0);
        }
        let rows: Vec<usize> = (0..n).filter(|&k| k != i).collect();
        let cols: Vec<usize> = (0..n).filter(|&k| k != j).collect();
        let minor = if n == 2 {
            m[rows[0]][cols[0]]
        } else {
            let a = g.mul2(m[rows[0]][cols[0]], m[rows[1]][cols[1]]);
            let b = g.mul2(m[rows[0]][cols[1]], m[rows[1]][cols[0]]);
            g.sub(a, b)
        };
        if (i + j).is_multiple_of(2) {
            minor
        } else {
            g.neg(minor)
        }
    };
    let cofactors: Vec<Vec<Id>> = (0..n)
        .map(|i| (0..n).map(|j| cof(g, i, j)).collect())
        .collect();
    let det_terms: Vec<Id> = (0..n).map(|j| g.mul2(m[0][j], cofactors[0][j])).collect();
    let det = g.add(&det_terms);
    let inv_det = g.powi(det, -1.0);
    (0..n)
        .map(|i| {
            // (adj M)_ij = C_ji
            let terms: Vec<Id> = (0..n).map(|j| g.mul2(cofactors[j][i], r[j])).collect();
            let s = g.add(&terms);
            g.mul2(inv_det, s)
        })
        .collect()
}

impl Dynamics {
    /// f, when it is explicit and small enough to differentiate symbolically
    /// ([`MAX_SYMBOLIC_JACOBIAN`]).
    pub fn differentiable_f(&self) -> Option<&Vec<Id>> {
        let n = self.mechanical.as_ref().map_or(0, |m| m.n);
        self.f.as_ref().filter(|_| n <= MAX_SYMBOLIC_JACOBIAN)
    }

    /// ẋ at a numeric point, solving for the accelerations when f is not explicit.
    pub fn eval_f(&self, x: &[f64], u: &[f64], params: &[f64]) -> Vec<f64> {
        let values = Values {
            params: params.to_vec(),
            states: x.to_vec(),
            inputs: u.to_vec(),
            ..Values::default()
        };
        if let Some(f) = &self.f {
            return self.graph.eval_many(f, &values);
        }
        let Some(mech) = &self.mechanical else {
            return vec![f64::NAN; x.len()];
        };
        let n = mech.n;
        let values = Values {
            params: params.to_vec(),
            coords: x[..n].to_vec(),
            vels: x[n..].to_vec(),
            inputs: u.to_vec(),
            ..Values::default()
        };
        let flat: Vec<Id> = mech.mass.iter().flatten().copied().collect();
        let mvals = self.graph.eval_many(&flat, &values);
        let rvals = self.graph.eval_many(&mech.rhs, &values);
        let mm = nalgebra::DMatrix::from_row_slice(n, n, &mvals);
        let rr = nalgebra::DVector::from_vec(rvals);
        let acc = mm
            .lu()
            .solve(&rr)
            .map_or(vec![f64::NAN; n], |v| v.iter().copied().collect());
        x[n..].iter().copied().chain(acc).collect()
    }

    /// Expression size: distinct nodes of f (or of M and rhs) and h.
    pub fn size(&self) -> usize {
        let mut roots: Vec<Id> = self.h.clone();
        match (&self.f, &self.mechanical) {
            (Some(f), _) => roots.extend(f),
            (None, Some(m)) => {
                roots.extend(m.mass.iter().flatten());
                roots.extend(&m.rhs);
            }
            _ => {}
        }
        self.graph.dag_size(&roots)
    }
}

#[cfg(test)]
mod tests;
