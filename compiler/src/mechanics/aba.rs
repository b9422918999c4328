//! Featherstone's articulated-body algorithm (Rigid Body Dynamics Algorithms, 2008, §7.3),
//! unrolled into the graph: q̈ = ABA(q, q̇, τ) for chains and trees of revolute and prismatic
//! joints in O(N) nodes, with no mass matrix and no solve. Its derivatives are the graph's
//! derivatives of the recursion, so f, its Jacobian and the augmented models of a chain of any
//! length come from here.
//!
//! Spatial vectors are pairs of 3-vectors in each link's frame: motion [ω; v] (v of the point at
//! the frame's origin) and force [n; f] (n about the origin). Structural zeros are numbers in
//! the graph, so products with them vanish as the recursion is built.

use super::chain::{joint_syms, link_syms, JointSym, LinkSym, Ops, V3};
use crate::ir::{self, JointKind};
use crate::sym::{Graph, Id, Var};

/// A 3×3 matrix, by rows.
type M3 = [V3; 3];
/// A spatial vector: motion [ω; v] or force [n; f].
type Sv = (V3, V3);

/// An articulated-body inertia [A B; Bᵀ C] (A, C symmetric), acting on motion [ω; v].
#[derive(Clone, Copy)]
struct Inertia {
    a: M3,
    b: M3,
    c: M3,
}

impl Ops<'_> {
    fn m3(&mut self, f: impl Fn(&mut Self, usize, usize) -> Id) -> M3 {
        let mut m = [[Id(0); 3]; 3];
        for (r, row) in m.iter_mut().enumerate() {
            for (c, e) in row.iter_mut().enumerate() {
                *e = f(self, r, c);
            }
        }
        m
    }
    fn mat_mul(&mut self, a: &M3, b: &M3) -> M3 {
        self.m3(|o, r, c| {
            let t: Vec<Id> = (0..3).map(|k| o.g.mul2(a[r][k], b[k][c])).collect();
            o.g.add(&t)
        })
    }
    fn mat_add(&mut self, a: &M3, b: &M3) -> M3 {
        self.m3(|o, r, c| o.g.add2(a[r][c], b[r][c]))
    }
    fn mat_sub(&mut self, a: &M3, b: &M3) -> M3 {
        self.m3(|o, r, c| o.g.sub(a[r][c], b[r][c]))
    }
    fn transpose(&mut self, a: &M3) -> M3 {
        self.m3(|_, r, c| a[c][r])
    }
    /// The upper triangle of a matrix known to be symmetric, mirrored (its lower triangle is
    /// the same expressions, so the two are one node each).
    fn symmetric(&mut self, a: &M3) -> M3 {
        self.m3(|_, r, c| if r <= c { a[r][c] } else { a[c][r] })
    }
    fn mat_vec(&mut self, a: &M3, v: V3) -> V3 {
        [0, 1, 2].map(|r| self.dot(a[r], v))
    }
    fn mat_t_vec(&mut self, a: &M3, v: V3) -> V3 {
        [0, 1, 2].map(|c| self.dot([a[0][c], a[1][c], a[2][c]], v))
    }
    /// [r×], the cross-product matrix.
    fn skew(&mut self, r: V3) -> M3 {
        let z = self.g.num(0.0);
        let (x, y, w) = (r[0], r[1], r[2]);
        let (nx, ny, nw) = (self.g.neg(x), self.g.neg(y), self.g.neg(w));
        [[z, nw, y], [w, z, nx], [ny, x, z]]
    }
    fn sv_add(&mut self, a: Sv, b: Sv) -> Sv {
        (self.add(a.0, b.0), self.add(a.1, b.1))
    }
    /// Motion cross product v ×m m = [ω × ω₂; ω × v₂ + v × ω₂].
    fn cross_motion(&mut self, v: Sv, m: Sv) -> Sv {
        let ang = self.cross(v.0, m.0);
        let (wv, vw) = (self.cross(v.0, m.1), self.cross(v.1, m.0));
        (ang, self.add(wv, vw))
    }
    /// Force cross product v ×f f = [ω × n + v × f; ω × f].
    fn cross_force(&mut self, v: Sv, f: Sv) -> Sv {
        let (wn, vf) = (self.cross(v.0, f.0), self.cross(v.1, f.1));
        (self.add(wn, vf), self.cross(v.0, f.1))
    }
    /// I m = [A ω + B v; Bᵀ ω + C v].
    fn inertia_times(&mut self, i: &Inertia, m: Sv) -> Sv {
        let (aw, bv) = (self.mat_vec(&i.a, m.0), self.mat_vec(&i.b, m.1));
        let (btw, cv) = (self.mat_t_vec(&i.b, m.0), self.mat_vec(&i.c, m.1));
        (self.add(aw, bv), self.add(btw, cv))
    }
    /// A link's rigid-body inertia about its frame's origin: C = m 1, B = m [c×],
    /// A = I_c − m [c×][c×].
    fn rigid(&mut self, l: &LinkSym) -> Inertia {
        let cx = self.skew(l.com);
        let b = self.m3(|o, r, c| o.g.mul2(l.mass, cx[r][c]));
        let cxcx = self.mat_mul(&cx, &cx);
        let a = self.m3(|o, r, c| {
            let shift = o.g.mul2(l.mass, cxcx[r][c]);
            let own = if r == c { l.inertia[r] } else { o.g.num(0.0) };
            o.g.sub(own, shift)
        });
        let a = self.symmetric(&a);
        let c = self.m3(|o, r, c| if r == c { l.mass } else { o.g.num(0.0) });
        Inertia { a, b, c }
    }
    /// A parent-frame motion vector in the link's frame: X m = [E ω; E (v − r × ω)].
    fn motion_to_child(&mut self, j: &JointSym, m: Sv) -> Sv {
        let rw = self.cross(j.r, m.0);
        let m1 = self.g.num(-1.0);
        let nrw = self.scale(m1, rw);
        let v = self.add(m.1, nrw);
        (j.to_child(self, m.0), j.to_child(self, v))
    }
    /// A force of the link's frame in its parent's frame: Xᵀ f = [Eᵀ n + r × Eᵀ f; Eᵀ f].
    fn force_to_parent(&mut self, j: &JointSym, f: Sv) -> Sv {
        let fp = j.to_parent(self, f.1);
        let np = j.to_parent(self, f.0);
        let rf = self.cross(j.r, fp);
        (self.add(np, rf), fp)
    }
    /// Xᵀ I X: the link's articulated inertia in its parent's frame, rotated (Eᵀ · E blockwise)
    /// and then moved by r: A' = A − B[r×] + [r×]Bᵀ − [r×]C[r×], B' = B + [r×]C, C' = C.
    fn inertia_to_parent(&mut self, j: &JointSym, i: &Inertia) -> Inertia {
        let mut i = *i;
        if j.cs.is_some() {
            let one = self.g.num(1.0);
            let cols = [0, 1, 2].map(|k| {
                let e = self.unit(k, one);
                j.to_child(self, e)
            });
            // E by rows from its columns E e_k.
            let e = self.m3(|_, r, c| cols[c][r]);
            let et = self.transpose(&e);
            let rotate = |o: &mut Self, m: &M3| {
                let me = o.mat_mul(m, &e);
                o.mat_mul(&et, &me)
            };
            let a = rotate(self, &i.a);
            let b = rotate(self, &i.b);
            let c = rotate(self, &i.c);
            i = Inertia {
                a: self.symmetric(&a),
                b,
                c: self.symmetric(&c),
            };
        }
        let rx = self.skew(j.r);
        // [r×]Bᵀ = −(B[r×])ᵀ, as [r×] is skew: one product serves both terms.
        let b_rx = self.mat_mul(&i.b, &rx);
        let b_rx_t = self.transpose(&b_rx);
        let rx_c = self.mat_mul(&rx, &i.c);
        let rx_c_rx = self.mat_mul(&rx_c, &rx);
        let a = self.mat_sub(&i.a, &b_rx);
        let a = self.mat_sub(&a, &b_rx_t);
        let a = self.mat_sub(&a, &rx_c_rx);
        Inertia {
            a: self.symmetric(&a),
            b: self.mat_add(&i.b, &rx_c),
            c: i.c,
        }
    }
    fn inertia_add(&mut self, x: &Inertia, y: &Inertia) -> Inertia {
        Inertia {
            a: self.mat_add(&x.a, &y.a),
            b: self.mat_add(&x.b, &y.b),
            c: self.mat_add(&x.c, &y.c),
        }
    }
}

/// The motion subspace S of a joint times k: [e k; 0] (revolute) or [0; e k] (prismatic).
fn subspace(o: &mut Ops<'_>, j: &JointSym, k: Id) -> Sv {
    let (e, z) = (o.unit(j.axis, k), o.zero());
    match j.kind {
        JointKind::Revolute => (e, z),
        JointKind::Prismatic => (z, e),
    }
}

/// Sᵀ f: the component of a spatial vector along the joint's axis.
fn along(j: &JointSym, f: Sv) -> Id {
    match j.kind {
        JointKind::Revolute => f.0[j.axis],
        JointKind::Prismatic => f.1[j.axis],
    }
}

/// What the outward pass leaves per link: velocity v, velocity-product acceleration c,
/// articulated inertia I^A and bias force p^A (rigid until the inward pass adds the children).
struct Body {
    v: Sv,
    c: Sv,
    inertia: Inertia,
    force: Sv,
}

/// q̈ of a chain or tree under joint efforts `tau` (torques at revolute joints, forces at
/// prismatic ones), in Coord/Vel symbols and whatever `tau` holds.
pub fn aba(g: &mut Graph, chain: &ir::Chain, tau: &[Id]) -> Vec<Id> {
    let links = link_syms(g, chain);
    let mut o = Ops { g };
    let joints = joint_syms(&mut o, chain);
    let mut bodies = outward(&mut o, &joints, &links);
    let solved = inward(&mut o, &joints, &mut bodies, tau);
    // Pass 3, outwards: accelerations from the base's (gravity as a base acceleration of −g).
    let base = (o.zero(), chain.gravity.map(|x| o.g.num(-x)));
    let mut acc: Vec<Sv> = Vec::with_capacity(joints.len());
    let mut qdd = Vec::with_capacity(joints.len());
    for (i, j) in joints.iter().enumerate() {
        let ap = j.parent.map_or(base, |p| acc[p]);
        let a = o.motion_to_child(j, ap);
        let a = o.sv_add(a, bodies[i].c);
        let (u_col, d_inv, u) = solved[i];
        let (ua, ub) = (o.dot(u_col.0, a.0), o.dot(u_col.1, a.1));
        let ua = o.g.add2(ua, ub);
        let r = o.g.sub(u, ua);
        let qdd_i = o.g.mul2(r, d_inv);
        let s = subspace(&mut o, j, qdd_i);
        acc.push(o.sv_add(a, s));
        qdd.push(qdd_i);
    }
    qdd
}

/// Pass 1, outwards: velocities, velocity-product accelerations, rigid inertias and bias
/// forces v ×f I v.
fn outward(o: &mut Ops<'_>, joints: &[JointSym], links: &[LinkSym]) -> Vec<Body> {
    let mut bodies: Vec<Body> = Vec::with_capacity(joints.len());
    for (i, j) in joints.iter().enumerate() {
        let qd = o.g.var(Var::Vel(i as u32));
        let s_qd = subspace(o, j, qd);
        let v = match j.parent {
            Some(p) => {
                let vp = o.motion_to_child(j, bodies[p].v);
                o.sv_add(vp, s_qd)
            }
            None => s_qd,
        };
        let inertia = o.rigid(&links[i]);
        let h = o.inertia_times(&inertia, v);
        bodies.push(Body {
            v,
            c: o.cross_motion(v, s_qd),
            inertia,
            force: o.cross_force(v, h),
        });
    }
    bodies
}

/// Pass 2, inwards: per link U = I^A S, 1/D = 1/(Sᵀ U) and u = τ − Sᵀ p^A, and the articulated
/// inertia and bias force it passes to its parent.
fn inward(
    o: &mut Ops<'_>,
    joints: &[JointSym],
    bodies: &mut [Body],
    tau: &[Id],
) -> Vec<(Sv, Id, Id)> {
    let n = joints.len();
    // Filled from the tip inwards, reversed at the end.
    let mut solved: Vec<(Sv, Id, Id)> = Vec::with_capacity(n);
    for i in (0..n).rev() {
        let j = &joints[i];
        let ia = bodies[i].inertia;
        let one = o.g.num(1.0);
        let s = subspace(o, j, one);
        let u_col = o.inertia_times(&ia, s);
        let d_inv = o.g.powi(along(j, u_col), -1.0);
        let u = o.g.sub(tau[i], along(j, bodies[i].force));
        solved.push((u_col, d_inv, u));
        let Some(p) = j.parent else { continue };
        let k = (o.scale(d_inv, u_col.0), o.scale(d_inv, u_col.1));
        let outer = |o: &mut Ops<'_>, m: &M3, x: V3, y: V3| {
            o.m3(|o, r, c| {
                let xy = o.g.mul2(x[r], y[c]);
                o.g.sub(m[r][c], xy)
            })
        };
        let ia_a = outer(o, &ia.a, u_col.0, k.0);
        let ia_b = outer(o, &ia.b, u_col.0, k.1);
        let ia_c = outer(o, &ia.c, u_col.1, k.1);
        let articulated = Inertia {
            a: o.symmetric(&ia_a),
            b: ia_b,
            c: o.symmetric(&ia_c),
        };
        let ic = o.inertia_times(&articulated, bodies[i].c);
        let uu = o.g.mul2(u, d_inv);
        let push = (o.scale(uu, u_col.0), o.scale(uu, u_col.1));
        let pa = o.sv_add(bodies[i].force, ic);
        let pa = o.sv_add(pa, push);
        let moved = o.inertia_to_parent(j, &articulated);
        bodies[p].inertia = o.inertia_add(&bodies[p].inertia, &moved);
        let pa = o.force_to_parent(j, pa);
        bodies[p].force = o.sv_add(bodies[p].force, pa);
    }
    solved.reverse();
    solved
}
