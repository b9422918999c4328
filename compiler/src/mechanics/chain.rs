//! Kinematic chains: the recursive Newton–Euler algorithm (thesis App. B, after Featherstone and
//! Craig) for inverse dynamics, and the chain's energies for the Lagrangian cross-check.

use std::collections::HashMap;

use super::lagrange::energy_to_mechanical;
use super::Mechanical;
use crate::ir::{self, Func};
use crate::sym::{ir_leaf, Graph, Id, Var};

type V3 = [Id; 3];

struct Ops<'g> {
    g: &'g mut Graph,
}

impl Ops<'_> {
    fn zero(&mut self) -> V3 {
        let z = self.g.num(0.0);
        [z, z, z]
    }
    fn add(&mut self, a: V3, b: V3) -> V3 {
        [
            self.g.add2(a[0], b[0]),
            self.g.add2(a[1], b[1]),
            self.g.add2(a[2], b[2]),
        ]
    }
    fn scale(&mut self, k: Id, a: V3) -> V3 {
        [
            self.g.mul2(k, a[0]),
            self.g.mul2(k, a[1]),
            self.g.mul2(k, a[2]),
        ]
    }
    fn cross(&mut self, a: V3, b: V3) -> V3 {
        let mut c = |i: usize, j: usize| {
            let p = self.g.mul2(a[i], b[j]);
            let q = self.g.mul2(a[j], b[i]);
            self.g.sub(p, q)
        };
        [c(1, 2), c(2, 0), c(0, 1)]
    }
    fn dot(&mut self, a: V3, b: V3) -> Id {
        let t: Vec<Id> = (0..3).map(|i| self.g.mul2(a[i], b[i])).collect();
        self.g.add(&t)
    }
    /// R v, where R rotates by angle (cos c, sin s) about `axis`; `transpose` gives Rᵀ v.
    fn rotate(&mut self, axis: usize, c: Id, s: Id, v: V3, transpose: bool) -> V3 {
        let (i, j) = ((axis + 1) % 3, (axis + 2) % 3);
        let s = if transpose { self.g.neg(s) } else { s };
        let mut out = v;
        let (ci, sj) = (self.g.mul2(c, v[i]), self.g.mul2(s, v[j]));
        out[i] = self.g.sub(ci, sj);
        let (si, cj) = (self.g.mul2(s, v[i]), self.g.mul2(c, v[j]));
        out[j] = self.g.add2(si, cj);
        out
    }
    /// I ω for a diagonal inertia.
    fn inertia(&mut self, inertia: V3, w: V3) -> V3 {
        [
            self.g.mul2(inertia[0], w[0]),
            self.g.mul2(inertia[1], w[1]),
            self.g.mul2(inertia[2], w[2]),
        ]
    }
    fn unit(&mut self, axis: usize, k: Id) -> V3 {
        let mut v = self.zero();
        v[axis] = k;
        v
    }
}

/// The numbers of one link, as expressions.
struct LinkSym {
    mass: Id,
    length: Id,
    com: V3,
    inertia: V3,
}

fn link_syms(g: &mut Graph, chain: &ir::Chain) -> Vec<LinkSym> {
    chain
        .links
        .iter()
        .map(|l| LinkSym {
            mass: g.from_ir(&l.mass, &ir_leaf),
            length: g.from_ir(&l.length, &ir_leaf),
            com: [0, 1, 2].map(|k| g.from_ir(&l.com[k], &ir_leaf)),
            inertia: [0, 1, 2].map(|k| g.from_ir(&l.inertia[k], &ir_leaf)),
        })
        .collect()
}

/// Joint torques τ(q, q̇, q̈) of the chain by recursive Newton–Euler, in Coord/Vel/Acc symbols.
/// `external` adds a force (base frame) at a point of a link: (link, point, force) in symbols.
pub fn rnea(g: &mut Graph, chain: &ir::Chain) -> Vec<Id> {
    let links = link_syms(g, chain);
    let n = chain.joints.len();
    let mut o = Ops { g };
    let (mut w, mut dw) = (o.zero(), o.zero());
    let gravity = chain.gravity.map(|x| o.g.num(-x));
    let mut a = gravity;
    let mut frames = Vec::with_capacity(n);
    let mut forces: Vec<(V3, V3)> = Vec::with_capacity(n);
    for (i, joint) in chain.joints.iter().enumerate() {
        let axis = joint.axis;
        let q = o.g.var(Var::Coord(i as u32));
        let (c, s) = (o.g.call(Func::Cos, q), o.g.call(Func::Sin, q));
        let qd = o.g.var(Var::Vel(i as u32));
        let qdd = o.g.var(Var::Acc(i as u32));
        // Origin of this joint in the parent frame: the tip of the parent link.
        let p = if i == 0 {
            o.zero()
        } else {
            o.unit(2, links[i - 1].length)
        };
        // Linear acceleration of this frame's origin, still in the parent frame.
        let wp = o.cross(w, p);
        let wwp = o.cross(w, wp);
        let dwp = o.cross(dw, p);
        let a_parent = o.add(a, dwp);
        let a_parent = o.add(a_parent, wwp);
        a = o.rotate(axis, c, s, a_parent, true);
        let w_in = o.rotate(axis, c, s, w, true);
        let dw_in = o.rotate(axis, c, s, dw, true);
        let z_qd = o.unit(axis, qd);
        let z_qdd = o.unit(axis, qdd);
        w = o.add(w_in, z_qd);
        let coriolis = o.cross(w_in, z_qd);
        dw = o.add(dw_in, coriolis);
        dw = o.add(dw, z_qdd);
        let l = &links[i];
        let dwc = o.cross(dw, l.com);
        let wc = o.cross(w, l.com);
        let wwc = o.cross(w, wc);
        let ac = o.add(a, dwc);
        let ac = o.add(ac, wwc);
        let force = o.scale(l.mass, ac);
        let iw = o.inertia(l.inertia, w);
        let idw = o.inertia(l.inertia, dw);
        let gyro = o.cross(w, iw);
        let torque = o.add(idw, gyro);
        forces.push((force, torque));
        frames.push((axis, c, s));
    }
    let mut tau = vec![o.g.num(0.0); n];
    let (mut f_next, mut n_next) = (o.zero(), o.zero());
    for i in (0..n).rev() {
        let (force, torque) = forces[i];
        let l = &links[i];
        // The child's wrench, expressed in this frame.
        let (f_child, n_child) = if i + 1 < n {
            let (axis, c, s) = frames[i + 1];
            (
                o.rotate(axis, c, s, f_next, false),
                o.rotate(axis, c, s, n_next, false),
            )
        } else {
            (o.zero(), o.zero())
        };
        let f_i = o.add(f_child, force);
        let tip = o.unit(2, l.length);
        let c_f = o.cross(l.com, force);
        let p_f = o.cross(tip, f_child);
        let n_i = o.add(torque, n_child);
        let n_i = o.add(n_i, c_f);
        let n_i = o.add(n_i, p_f);
        let (axis, _, _) = frames[i];
        let one = o.g.num(1.0);
        let z = o.unit(axis, one);
        tau[i] = o.dot(n_i, z);
        f_next = f_i;
        n_next = n_i;
    }
    tau
}

/// M q̈ = B u − (C q̇ + G): M_ij = ∂τ_i/∂q̈_j, bias = τ(q, q̇, 0), G = τ(q, 0, 0).
pub(crate) fn chain_mechanics(g: &mut Graph, chain: &ir::Chain, n_inputs: usize) -> Mechanical {
    let n = chain.joints.len();
    let tau = rnea(g, chain);
    let acc: Vec<Var> = (0..n as u32).map(Var::Acc).collect();
    let mass = g.jacobian(&tau, &acc);
    let zero = g.num(0.0);
    let no_acc: HashMap<Var, Id> = acc.iter().map(|&a| (a, zero)).collect();
    let bias = g.subst_many(&tau, &no_acc);
    let mut at_rest = no_acc.clone();
    for i in 0..n as u32 {
        at_rest.insert(Var::Vel(i), zero);
    }
    let gravity = g.subst_many(&tau, &at_rest);
    let coriolis: Vec<Id> = bias
        .iter()
        .zip(&gravity)
        .map(|(&b, &gr)| g.sub(b, gr))
        .collect();
    let mut forces = vec![zero; n];
    for (k, &joint) in chain.actuated.iter().enumerate().take(n_inputs) {
        forces[joint] = g.var(Var::Input(k as u32));
    }
    let rhs = (0..n).map(|i| g.sub(forces[i], bias[i])).collect();
    Mechanical {
        n,
        mass,
        coriolis,
        gravity,
        forces,
        rhs,
    }
}

/// Forward kinematics: for every link, its frame's origin and axes (the columns of R_0i) in the
/// base frame, as expressions of the joint coordinates.
fn link_frames(o: &mut Ops<'_>, chain: &ir::Chain, links: &[LinkSym]) -> Vec<(V3, [V3; 3])> {
    let one = o.g.num(1.0);
    let mut cols: [V3; 3] = [o.unit(0, one), o.unit(1, one), o.unit(2, one)];
    let mut origin = o.zero();
    let mut frames = Vec::with_capacity(chain.joints.len());
    for (i, joint) in chain.joints.iter().enumerate() {
        if i > 0 {
            let step = o.scale(links[i - 1].length, cols[2]);
            origin = o.add(origin, step);
        }
        let axis = joint.axis;
        let q = o.g.var(Var::Coord(i as u32));
        let (c, s) = (o.g.call(Func::Cos, q), o.g.call(Func::Sin, q));
        // New axes: columns of R_0(i-1) · R_axis(q).
        let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
        let (ca, sb) = (o.scale(c, cols[a]), o.scale(s, cols[b]));
        let (sa, cb) = (o.scale(s, cols[a]), o.scale(c, cols[b]));
        let new_a = o.add(ca, sb);
        let m1 = o.g.num(-1.0);
        let nsa = o.scale(m1, sa);
        let new_b = o.add(nsa, cb);
        cols[a] = new_a;
        cols[b] = new_b;
        frames.push((origin, cols));
    }
    frames
}

/// The generalised forces Jᵀ F of a force F (base frame) at `point` of link `link` (link
/// frame): τ_j = Σ_k ∂p_k/∂q_j F_k, by virtual work, in Coord symbols.
pub fn point_force_torques(
    g: &mut Graph,
    chain: &ir::Chain,
    link: usize,
    point: [f64; 3],
    force: [f64; 3],
) -> Vec<Id> {
    let links = link_syms(g, chain);
    let mut o = Ops { g };
    let frames = link_frames(&mut o, chain, &links);
    let (origin, cols) = frames[link];
    let mut p = origin;
    for k in 0..3 {
        let c = o.g.num(point[k]);
        let part = o.scale(c, cols[k]);
        p = o.add(p, part);
    }
    (0..chain.joints.len() as u32)
        .map(|j| {
            let terms: Vec<Id> = (0..3)
                .map(|k| {
                    let d = o.g.diff(p[k], Var::Coord(j));
                    let f = o.g.num(force[k]);
                    o.g.mul2(d, f)
                })
                .collect();
            o.g.add(&terms)
        })
        .collect()
}

/// The same chain through its energies and Euler–Lagrange (an independent derivation, used to
/// cross-check [`rnea`] and to compare derivation costs).
pub fn chain_lagrangian(g: &mut Graph, chain: &ir::Chain) -> Mechanical {
    let links = link_syms(g, chain);
    let n = chain.joints.len();
    let mut o = Ops { g };
    let frames = link_frames(&mut o, chain, &links);
    let mut w = o.zero();
    let mut kinetic = Vec::new();
    let mut potential = Vec::new();
    let gravity = chain.gravity.map(|x| o.g.num(x));
    let qs: Vec<Var> = (0..n as u32).map(Var::Coord).collect();
    for (i, joint) in chain.joints.iter().enumerate() {
        let (origin, cols) = frames[i];
        let axis = joint.axis;
        let q = o.g.var(Var::Coord(i as u32));
        let (c, s) = (o.g.call(Func::Cos, q), o.g.call(Func::Sin, q));
        // Angular velocity in the link frame.
        let w_in = o.rotate(axis, c, s, w, true);
        let qd = o.g.var(Var::Vel(i as u32));
        let z_qd = o.unit(axis, qd);
        w = o.add(w_in, z_qd);
        let l = &links[i];
        // CoM in the base frame and its velocity by differentiation.
        let mut com = origin;
        for k in 0..3 {
            let part = o.scale(l.com[k], cols[k]);
            com = o.add(com, part);
        }
        let vel: Vec<Id> = (0..3)
            .map(|k| {
                let terms: Vec<Id> = qs
                    .iter()
                    .enumerate()
                    .map(|(j, &qj)| {
                        let d = o.g.diff(com[k], qj);
                        let v = o.g.var(Var::Vel(j as u32));
                        o.g.mul2(d, v)
                    })
                    .collect();
                o.g.add(&terms)
            })
            .collect();
        let v2 = o.dot([vel[0], vel[1], vel[2]], [vel[0], vel[1], vel[2]]);
        let iw = o.inertia(l.inertia, w);
        let wiw = o.dot(w, iw);
        let half = o.g.num(0.5);
        let e = o.g.mul(&[half, l.mass, v2]);
        let r = o.g.mul2(half, wiw);
        kinetic.push(o.g.add2(e, r));
        let gh = o.dot(gravity, com);
        let m1 = o.g.num(-1.0);
        potential.push(o.g.mul(&[m1, l.mass, gh]));
    }
    let t = o.g.add(&kinetic);
    let v = o.g.add(&potential);
    let zero = o.g.num(0.0);
    let mut forces = vec![zero; n];
    for (k, &joint) in chain.actuated.iter().enumerate() {
        forces[joint] = o.g.var(Var::Input(k as u32));
    }
    energy_to_mechanical(o.g, n, t, v, forces)
}
