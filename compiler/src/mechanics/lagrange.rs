//! Euler–Lagrange equations: d/dt ∂T/∂q̇ − ∂T/∂q + ∂V/∂q = 𝒯, written as M q̈ + C q̇ + G = 𝒯.

use super::Mechanical;
use crate::ir;
use crate::sym::{ir_leaf, Graph, Id, Var};

/// M_ij = ∂²T/∂q̇_i∂q̇_j, (C q̇)_i = Σ_j ∂²T/∂q̇_i∂q_j q̇_j − ∂T/∂q_i, G_i = ∂V/∂q_i.
pub fn euler_lagrange(g: &mut Graph, l: &ir::Lagrangian) -> Mechanical {
    let t = g.from_ir(&l.kinetic, &ir_leaf);
    let v = g.from_ir(&l.potential, &ir_leaf);
    let forces: Vec<Id> = l.forces.iter().map(|f| g.from_ir(f, &ir_leaf)).collect();
    energy_to_mechanical(g, l.coords.len(), t, v, forces)
}

/// The Euler–Lagrange equations of given T(q, q̇), V(q) and forces, in Coord/Vel symbols.
pub fn energy_to_mechanical(g: &mut Graph, n: usize, t: Id, v: Id, forces: Vec<Id>) -> Mechanical {
    let q: Vec<Var> = (0..n as u32).map(Var::Coord).collect();
    let qd: Vec<Var> = (0..n as u32).map(Var::Vel).collect();
    let momenta: Vec<Id> = qd.iter().map(|&w| g.diff(t, w)).collect();
    let mass = g.jacobian(&momenta, &qd);
    let dp_dq = g.jacobian(&momenta, &q);
    let dt_dq: Vec<Id> = q.iter().map(|&w| g.diff(t, w)).collect();
    let gravity: Vec<Id> = q.iter().map(|&w| g.diff(v, w)).collect();
    let coriolis: Vec<Id> = (0..n)
        .map(|i| {
            let mut terms: Vec<Id> = (0..n)
                .map(|j| {
                    let vel = g.var(qd[j]);
                    g.mul2(dp_dq[i][j], vel)
                })
                .collect();
            terms.push(g.neg(dt_dq[i]));
            g.add(&terms)
        })
        .collect();
    let rhs = (0..n).map(|i| {
        let cg = g.add2(coriolis[i], gravity[i]);
        g.sub(forces[i], cg)
    });
    let rhs = rhs.collect();
    Mechanical {
        n,
        mass,
        coriolis,
        gravity,
        forces,
        rhs,
    }
}
