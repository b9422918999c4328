//! The fused EKF prediction: one RK4 step of an augmented model, its exact Jacobian F = ∂x⁻/∂x
//! by the chain rule through the four stages, and the propagated covariance F P Fᵀ, all built in
//! the symbolic graph so that codegen emits the whole prediction as one straight-line routine.
//!
//! Building it symbolically is what makes it fast: every structural zero of the stage
//! Jacobians, of their products and of F is folded away by the graph's constructors (the
//! identity rows of the parameter block, the rows q̇ of the kinematic part), and common
//! subexpressions are shared across the stages, the products and the covariance. What the
//! runtime composes from [`Model`](ic_runtime::estimate::Model)'s `f_and_f_x`, `f_and_f_x_mul`
//! and `propagate` — the baseline this is tested against — is the same arithmetic in loops.
//!
//! The routine reads x, u and φ as the augmented model does, and [`Var::Aux`] arguments: the
//! step's h/2, h and h/6 ([`HALF`], [`FULL`], [`SIXTH`]) and P's upper triangle ([`cov`]).

use std::collections::HashMap;

use super::Augmented;
use crate::sym::{Graph, Id, Var};

/// `Var::Aux(HALF)` is h/2.
pub const HALF: u32 = 0;
/// `Var::Aux(FULL)` is h.
pub const FULL: u32 = 1;
/// `Var::Aux(SIXTH)` is h/6.
pub const SIXTH: u32 = 2;

/// The auxiliary index of the covariance entry P[i][j] = P[j][i]: its upper triangle, row by
/// row, after the three step sizes.
pub fn cov(n: usize, i: usize, j: usize) -> u32 {
    let (i, j) = (i.min(j), i.max(j));
    // Entries before row i: n + (n − 1) + … + (n − i + 1).
    let before = i * n - i * i.saturating_sub(1) / 2;
    3 + (before + (j - i)) as u32
}

/// x⁻ and F P Fᵀ's upper triangle (row by row, `p[k]` for the k-th pair (i, j ≥ i)).
#[derive(Clone, Debug)]
pub struct Prediction {
    /// x⁻ = RK4(x, u, h), n_aug entries.
    pub x: Vec<Id>,
    /// F P Fᵀ on and above the diagonal, as ((i, j), entry).
    pub p: Vec<((usize, usize), Id)>,
}

type Matrix = Vec<Vec<Id>>;

/// a · b over the non-zeros of both.
fn product(g: &mut Graph, a: &Matrix, b: &Matrix) -> Matrix {
    let n = b.len();
    let cols = b.first().map_or(0, Vec::len);
    a.iter()
        .map(|row| {
            (0..cols)
                .map(|j| {
                    let pairs: Vec<(Id, Id)> = (0..n).map(|k| (row[k], b[k][j])).collect();
                    dot(g, &pairs)
                })
                .collect()
        })
        .collect()
}

/// Σ aₖ bₖ over the pairs in which neither is a structural zero.
fn dot(g: &mut Graph, pairs: &[(Id, Id)]) -> Id {
    let mut terms = Vec::with_capacity(pairs.len());
    for &(a, b) in pairs {
        if !g.is_num(a, 0.0) && !g.is_num(b, 0.0) {
            terms.push(g.mul2(a, b));
        }
    }
    g.add(&terms)
}

/// I + c · m.
fn identity_plus(g: &mut Graph, c: Id, m: &Matrix) -> Matrix {
    let one = g.num(1.0);
    m.iter()
        .enumerate()
        .map(|(i, row)| {
            row.iter()
                .enumerate()
                .map(|(j, &e)| {
                    let scaled = g.mul2(c, e);
                    if i == j {
                        g.add2(one, scaled)
                    } else {
                        scaled
                    }
                })
                .collect()
        })
        .collect()
}

/// The stage value f(x_s) and Jacobian ∂f/∂x(x_s) at x_s = x + c · k.
fn stage(g: &mut Graph, aug: &Augmented, c: Id, k: &[Id]) -> (Vec<Id>, Matrix) {
    let mut map: HashMap<Var, Id> = HashMap::new();
    for (i, &ki) in k.iter().enumerate() {
        let x = g.var(Var::State(i as u32));
        let step = g.mul2(c, ki);
        map.insert(Var::State(i as u32), g.add2(x, step));
    }
    let mut roots = aug.f.clone();
    roots.extend(aug.f_x.iter().flatten().copied());
    let all = g.subst_many(&roots, &map);
    let (f, jac) = all.split_at(aug.n_aug);
    (
        f.to_vec(),
        jac.chunks(aug.n_aug).map(<[Id]>::to_vec).collect(),
    )
}

/// RK4's weighted sum a + 2b + 2c + d.
fn weighted(g: &mut Graph, [a, b, c, d]: [Id; 4]) -> Id {
    let two = g.num(2.0);
    let (b2, c2) = (g.mul2(two, b), g.mul2(two, c));
    g.add(&[a, b2, c2, d])
}

/// The prediction of the EKF step (3.78)–(3.80) over `aug`, as the runtime's
/// `rk4_with_jacobian` and `propagate` compute it: stage Jacobians j₁ = J(x), jₛ = J(xₛ)(I + cₛ
/// jₛ₋₁), F = I + h/6 (j₁ + 2j₂ + 2j₃ + j₄).
pub fn ekf_prediction(g: &mut Graph, aug: &Augmented) -> Prediction {
    let n = aug.n_aug;
    let (half, full, sixth) = (
        g.var(Var::Aux(HALF)),
        g.var(Var::Aux(FULL)),
        g.var(Var::Aux(SIXTH)),
    );
    let (k1, j1) = (aug.f.clone(), aug.f_x.clone());
    let (k2, jac2) = stage(g, aug, half, &k1);
    let phi = identity_plus(g, half, &j1);
    let j2 = product(g, &jac2, &phi);
    let (k3, jac3) = stage(g, aug, half, &k2);
    let phi = identity_plus(g, half, &j2);
    let j3 = product(g, &jac3, &phi);
    let (k4, jac4) = stage(g, aug, full, &k3);
    let phi = identity_plus(g, full, &j3);
    let j4 = product(g, &jac4, &phi);
    let incr: Vec<Id> = (0..n)
        .map(|i| weighted(g, [k1[i], k2[i], k3[i], k4[i]]))
        .collect();
    let sums: Matrix = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| weighted(g, [j1[i][j], j2[i][j], j3[i][j], j4[i][j]]))
                .collect()
        })
        .collect();
    let x: Vec<Id> = (0..n)
        .map(|i| {
            let xi = g.var(Var::State(i as u32));
            let step = g.mul2(sixth, incr[i]);
            g.add2(xi, step)
        })
        .collect();
    let f = identity_plus(g, sixth, &sums);
    let p: Matrix = (0..n)
        .map(|i| (0..n).map(|j| g.var(Var::Aux(cov(n, i, j)))).collect())
        .collect();
    let fp = product(g, &f, &p);
    let mut out = Vec::with_capacity(n * (n + 1) / 2);
    for i in 0..n {
        for j in i..n {
            let pairs: Vec<(Id, Id)> = (0..n).map(|k| (fp[i][k], f[j][k])).collect();
            out.push(((i, j), dot(g, &pairs)));
        }
    }
    Prediction { x, p: out }
}
