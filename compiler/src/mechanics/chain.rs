//! Kinematic chains and trees of revolute and prismatic joints: the recursive Newton–Euler
//! algorithm (thesis App. B, after Featherstone and Craig) for inverse dynamics, and the
//! energies for the Lagrangian cross-check.

use std::collections::HashMap;

use super::lagrange::energy_to_mechanical;
use super::Mechanical;
use crate::ir::{self, Func, JointKind};
use crate::sym::{ir_leaf, Graph, Id, Var};

pub(super) type V3 = [Id; 3];

/// 3-vector algebra over graph expressions.
pub(super) struct Ops<'g> {
    pub g: &'g mut Graph,
}

impl Ops<'_> {
    pub fn zero(&mut self) -> V3 {
        let z = self.g.num(0.0);
        [z, z, z]
    }
    pub fn add(&mut self, a: V3, b: V3) -> V3 {
        [
            self.g.add2(a[0], b[0]),
            self.g.add2(a[1], b[1]),
            self.g.add2(a[2], b[2]),
        ]
    }
    pub fn scale(&mut self, k: Id, a: V3) -> V3 {
        [
            self.g.mul2(k, a[0]),
            self.g.mul2(k, a[1]),
            self.g.mul2(k, a[2]),
        ]
    }
    pub fn cross(&mut self, a: V3, b: V3) -> V3 {
        let mut c = |i: usize, j: usize| {
            let p = self.g.mul2(a[i], b[j]);
            let q = self.g.mul2(a[j], b[i]);
            self.g.sub(p, q)
        };
        [c(1, 2), c(2, 0), c(0, 1)]
    }
    pub fn dot(&mut self, a: V3, b: V3) -> Id {
        let t: Vec<Id> = (0..3).map(|i| self.g.mul2(a[i], b[i])).collect();
        self.g.add(&t)
    }
    /// R v, where R rotates by angle (cos c, sin s) about `axis`; `transpose` gives Rᵀ v.
    pub fn rotate(&mut self, axis: usize, c: Id, s: Id, v: V3, transpose: bool) -> V3 {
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
    pub fn inertia(&mut self, inertia: V3, w: V3) -> V3 {
        [
            self.g.mul2(inertia[0], w[0]),
            self.g.mul2(inertia[1], w[1]),
            self.g.mul2(inertia[2], w[2]),
        ]
    }
    pub fn unit(&mut self, axis: usize, k: Id) -> V3 {
        let mut v = self.zero();
        v[axis] = k;
        v
    }
}

/// The numbers of one link, as expressions.
pub(super) struct LinkSym {
    pub mass: Id,
    pub com: V3,
    pub inertia: V3,
}

pub(super) fn link_syms(g: &mut Graph, chain: &ir::Chain) -> Vec<LinkSym> {
    chain
        .links
        .iter()
        .map(|l| LinkSym {
            mass: g.from_ir(&l.mass, &ir_leaf),
            com: [0, 1, 2].map(|k| g.from_ir(&l.com[k], &ir_leaf)),
            inertia: [0, 1, 2].map(|k| g.from_ir(&l.inertia[k], &ir_leaf)),
        })
        .collect()
}

/// How joint i places link i in its parent's frame: the link frame's origin `r` in parent
/// coordinates, and its orientation, E = R_axis(q)ᵀ for a revolute joint and I for a
/// prismatic one (whose origin moves along the axis by q).
pub(super) struct JointSym {
    pub kind: JointKind,
    pub axis: usize,
    /// cos q, sin q (revolute joints).
    pub cs: Option<(Id, Id)>,
    pub r: V3,
    pub parent: Option<usize>,
}

impl JointSym {
    /// E v: a parent-frame vector in this link's frame.
    pub fn to_child(&self, o: &mut Ops<'_>, v: V3) -> V3 {
        match self.cs {
            Some((c, s)) => o.rotate(self.axis, c, s, v, true),
            None => v,
        }
    }
    /// Eᵀ v: a vector of this link's frame in the parent's frame.
    pub fn to_parent(&self, o: &mut Ops<'_>, v: V3) -> V3 {
        match self.cs {
            Some((c, s)) => o.rotate(self.axis, c, s, v, false),
            None => v,
        }
    }
}

pub(super) fn joint_syms(o: &mut Ops<'_>, chain: &ir::Chain) -> Vec<JointSym> {
    chain
        .joints
        .iter()
        .zip(&chain.links)
        .enumerate()
        .map(|(i, (joint, link))| {
            let q = o.g.var(Var::Coord(i as u32));
            let mut r = [0, 1, 2].map(|k| o.g.from_ir(&link.origin[k], &ir_leaf));
            let cs = match joint.kind {
                JointKind::Revolute => Some((o.g.call(Func::Cos, q), o.g.call(Func::Sin, q))),
                JointKind::Prismatic => {
                    r[joint.axis] = o.g.add2(r[joint.axis], q);
                    None
                }
            };
            JointSym {
                kind: joint.kind,
                axis: joint.axis,
                cs,
                r,
                parent: link.parent,
            }
        })
        .collect()
}

/// Joint efforts τ(q, q̇, q̈) (torques at revolute joints, forces at prismatic ones) of the
/// chain or tree by recursive Newton–Euler, in Coord/Vel/Acc symbols.
pub fn rnea(g: &mut Graph, chain: &ir::Chain) -> Vec<Id> {
    let links = link_syms(g, chain);
    let n = chain.joints.len();
    let mut o = Ops { g };
    let joints = joint_syms(&mut o, chain);
    let base_a = chain.gravity.map(|x| o.g.num(-x));
    // Per link: ω, ω̇ and the linear acceleration of its frame's origin, in its own frame.
    let mut kin: Vec<(V3, V3, V3)> = Vec::with_capacity(n);
    // Per link: the force and the moment about its origin it needs, then (backwards) those
    // its subtree needs.
    let mut wrench: Vec<(V3, V3)> = Vec::with_capacity(n);
    for (i, j) in joints.iter().enumerate() {
        let (w_p, dw_p, a_p) = match j.parent {
            Some(p) => kin[p],
            None => (o.zero(), o.zero(), base_a),
        };
        let qd = o.g.var(Var::Vel(i as u32));
        let qdd = o.g.var(Var::Acc(i as u32));
        let z_qd = o.unit(j.axis, qd);
        let z_qdd = o.unit(j.axis, qdd);
        // The acceleration of this frame's origin, still in the parent frame.
        let wr = o.cross(w_p, j.r);
        let wwr = o.cross(w_p, wr);
        let dwr = o.cross(dw_p, j.r);
        let a_o = o.add(a_p, dwr);
        let a_o = o.add(a_o, wwr);
        let (w, dw, a) = match j.kind {
            JointKind::Revolute => {
                let a = j.to_child(&mut o, a_o);
                let w_in = j.to_child(&mut o, w_p);
                let dw_in = j.to_child(&mut o, dw_p);
                let w = o.add(w_in, z_qd);
                let coriolis = o.cross(w_in, z_qd);
                let dw = o.add(dw_in, coriolis);
                (w, o.add(dw, z_qdd), a)
            }
            JointKind::Prismatic => {
                // Parallel frames; the origin slides along the axis: 2 ω × q̇ e + q̈ e.
                let two = o.g.num(2.0);
                let slide = o.cross(w_p, z_qd);
                let coriolis = o.scale(two, slide);
                let a = o.add(a_o, coriolis);
                (w_p, dw_p, o.add(a, z_qdd))
            }
        };
        kin.push((w, dw, a));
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
        let c_f = o.cross(l.com, force);
        wrench.push((force, o.add(torque, c_f)));
    }
    let mut tau = vec![o.g.num(0.0); n];
    for i in (0..n).rev() {
        let (f_i, n_i) = wrench[i];
        let j = &joints[i];
        tau[i] = match j.kind {
            JointKind::Revolute => n_i[j.axis],
            JointKind::Prismatic => f_i[j.axis],
        };
        if let Some(p) = j.parent {
            // This subtree's wrench in the parent's frame, about the parent's origin.
            let f_p = j.to_parent(&mut o, f_i);
            let n_in = j.to_parent(&mut o, n_i);
            let r_f = o.cross(j.r, f_p);
            let n_p = o.add(n_in, r_f);
            let (pf, pn) = wrench[p];
            wrench[p] = (o.add(pf, f_p), o.add(pn, n_p));
        }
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
fn link_frames(o: &mut Ops<'_>, joints: &[JointSym]) -> Vec<(V3, [V3; 3])> {
    let one = o.g.num(1.0);
    let base: (V3, [V3; 3]) = (o.zero(), [o.unit(0, one), o.unit(1, one), o.unit(2, one)]);
    let mut frames: Vec<(V3, [V3; 3])> = Vec::with_capacity(joints.len());
    for j in joints {
        let (parent_origin, mut cols) = j.parent.map_or(base, |p| frames[p]);
        let mut origin = parent_origin;
        for k in 0..3 {
            let step = o.scale(j.r[k], cols[k]);
            origin = o.add(origin, step);
        }
        if let Some((c, s)) = j.cs {
            // New axes: columns of R_0p · R_axis(q).
            let (a, b) = ((j.axis + 1) % 3, (j.axis + 2) % 3);
            let (ca, sb) = (o.scale(c, cols[a]), o.scale(s, cols[b]));
            let (sa, cb) = (o.scale(s, cols[a]), o.scale(c, cols[b]));
            let new_a = o.add(ca, sb);
            let m1 = o.g.num(-1.0);
            let nsa = o.scale(m1, sa);
            let new_b = o.add(nsa, cb);
            cols[a] = new_a;
            cols[b] = new_b;
        }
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
    let mut o = Ops { g };
    let joints = joint_syms(&mut o, chain);
    let frames = link_frames(&mut o, &joints);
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
    let joints = joint_syms(&mut o, chain);
    let frames = link_frames(&mut o, &joints);
    let mut omega: Vec<V3> = Vec::with_capacity(n);
    let mut kinetic = Vec::new();
    let mut potential = Vec::new();
    let gravity = chain.gravity.map(|x| o.g.num(x));
    let qs: Vec<Var> = (0..n as u32).map(Var::Coord).collect();
    for (i, j) in joints.iter().enumerate() {
        let (origin, cols) = frames[i];
        // Angular velocity in the link frame.
        let w_p = j.parent.map_or_else(|| o.zero(), |p| omega[p]);
        let w = match j.kind {
            JointKind::Revolute => {
                let w_in = j.to_child(&mut o, w_p);
                let qd = o.g.var(Var::Vel(i as u32));
                let z_qd = o.unit(j.axis, qd);
                o.add(w_in, z_qd)
            }
            JointKind::Prismatic => w_p,
        };
        omega.push(w);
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
