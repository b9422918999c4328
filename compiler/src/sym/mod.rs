//! The symbolic core: a hash-consed expression DAG with canonical constructors.
//!
//! Nodes live in one [`Graph`] and are addressed by [`Id`]; a node's children always have smaller
//! ids than the node, so the id order is a topological order. The constructors [`Graph::add`],
//! [`Graph::mul`], [`Graph::pow`] and [`Graph::call`] simplify as they build: sums and products
//! are flattened and sorted, constants folded, like terms and like factors collected, `x^0`,
//! `x^1`, `0·x`, `1·x` removed, and `c·sin²x + c·cos²x` rewritten to `c`.

mod cse;
mod diff;
mod eval;
mod print;

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

pub use crate::ir::Func;
pub use cse::{op_count, schedule, Schedule, Step};
pub use eval::Values;

/// A node handle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Id(pub u32);

/// A leaf symbol.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Var {
    /// Parameter φ_i.
    Param(u32),
    /// Generalised coordinate q_i.
    Coord(u32),
    /// Generalised velocity q̇_i.
    Vel(u32),
    /// Generalised acceleration q̈_i.
    Acc(u32),
    /// State x_i.
    State(u32),
    /// Input u_i.
    Input(u32),
    /// The i-th auxiliary argument of a generated routine that reads more than x, u and φ (the
    /// fused EKF prediction's step size and covariance entries, `design::fused`).
    Aux(u32),
}

/// One node of the DAG.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum Node {
    /// A number, stored as its bits (−0 is normalised to +0).
    Num(u64),
    /// A symbol.
    Var(Var),
    /// A sum of at least two terms, constant first, then by id.
    Add(Box<[Id]>),
    /// A product of at least two factors, coefficient first, then by id.
    Mul(Box<[Id]>),
    /// base ^ exponent.
    Pow(Id, Id),
    /// f(argument).
    Call(Func, Id),
}

/// Sums with more terms than this are kept as one term when they appear inside another sum, so
/// that incremental constructions (Newton–Euler recursions) grow linearly, not quadratically.
const FLATTEN_LIMIT: usize = 6;

/// The arena of hash-consed nodes.
#[derive(Clone, Debug, Default)]
pub struct Graph {
    nodes: Vec<Node>,
    index: FastMap<Node, Id>,
    /// Set once a construction would pass the budget; from then on new nodes are NaN.
    exhausted: bool,
    /// The budget, if not [`MAX_NODES`] (tests).
    limit: Option<usize>,
}

/// The derivation budget: a graph holds at most this many distinct nodes (about 0.5 GB). Past
/// it every new node is NaN and [`Graph::exhausted`] is set, which the pipeline turns into a
/// diagnostic naming this limit instead of growing without bound.
pub const MAX_NODES: usize = 4_000_000;

/// A multiply-rotate hasher (the scheme of rustc's FxHasher): hash-consing and memo tables hash
/// small integer keys millions of times, where SipHash's DoS resistance buys nothing (keys are
/// node ids, not user strings) and costs a third of the derivation time.
#[derive(Default, Clone, Copy)]
pub struct FastHasher(u64);

impl Hasher for FastHasher {
    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(8) {
            let mut word = [0u8; 8];
            word[..chunk.len()].copy_from_slice(chunk);
            self.write_u64(u64::from_le_bytes(word));
        }
    }
    fn write_u8(&mut self, i: u8) {
        self.write_u64(u64::from(i));
    }
    fn write_u32(&mut self, i: u32) {
        self.write_u64(u64::from(i));
    }
    fn write_usize(&mut self, i: usize) {
        self.write_u64(i as u64);
    }
    fn write_u64(&mut self, i: u64) {
        self.0 = (self.0.rotate_left(5) ^ i).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
    fn finish(&self) -> u64 {
        self.0
    }
}

/// A `HashMap` with [`FastHasher`]. Never iterated into any output.
pub type FastMap<K, V> = HashMap<K, V, BuildHasherDefault<FastHasher>>;

impl Graph {
    /// An empty graph.
    pub fn new() -> Graph {
        Graph::default()
    }

    /// An empty graph with a smaller budget than [`MAX_NODES`].
    pub fn with_limit(limit: usize) -> Graph {
        Graph {
            limit: Some(limit.min(MAX_NODES)),
            ..Graph::default()
        }
    }

    /// The node behind an id.
    pub fn node(&self, id: Id) -> &Node {
        &self.nodes[id.0 as usize]
    }

    /// Number of distinct nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether the graph holds no node.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Whether a construction ran past [`MAX_NODES`] (its results are then meaningless).
    pub fn exhausted(&self) -> bool {
        self.exhausted
    }

    fn intern(&mut self, node: Node) -> Id {
        if let Some(&id) = self.index.get(&node) {
            return id;
        }
        if self.nodes.len() >= self.limit.unwrap_or(MAX_NODES) && !matches!(node, Node::Num(_)) {
            self.exhausted = true;
            return self.intern(Node::Num(f64::NAN.to_bits()));
        }
        let id = Id(self.nodes.len() as u32);
        self.nodes.push(node.clone());
        self.index.insert(node, id);
        id
    }

    /// A number.
    pub fn num(&mut self, v: f64) -> Id {
        let v = if v == 0.0 { 0.0 } else { v };
        self.intern(Node::Num(v.to_bits()))
    }

    /// A symbol.
    pub fn var(&mut self, v: Var) -> Id {
        self.intern(Node::Var(v))
    }

    /// The value of a number node.
    pub fn as_num(&self, id: Id) -> Option<f64> {
        match self.node(id) {
            Node::Num(bits) => Some(f64::from_bits(*bits)),
            _ => None,
        }
    }

    /// Whether `id` is the number `v`.
    pub fn is_num(&self, id: Id, v: f64) -> bool {
        self.as_num(id) == Some(v)
    }

    /// a + b.
    pub fn add2(&mut self, a: Id, b: Id) -> Id {
        self.add(&[a, b])
    }

    /// a − b.
    pub fn sub(&mut self, a: Id, b: Id) -> Id {
        let nb = self.neg(b);
        self.add(&[a, nb])
    }

    /// −a.
    pub fn neg(&mut self, a: Id) -> Id {
        let m1 = self.num(-1.0);
        self.mul(&[m1, a])
    }

    /// a · b.
    pub fn mul2(&mut self, a: Id, b: Id) -> Id {
        self.mul(&[a, b])
    }

    /// a / b.
    pub fn div(&mut self, a: Id, b: Id) -> Id {
        let m1 = self.num(-1.0);
        let inv = self.pow(b, m1);
        self.mul(&[a, inv])
    }

    /// a ^ k for a number k.
    pub fn powi(&mut self, a: Id, k: f64) -> Id {
        let e = self.num(k);
        self.pow(a, e)
    }

    /// Splits a term into (coefficient, rest).
    fn split_coeff(&mut self, t: Id) -> (f64, Option<Id>) {
        match self.node(t).clone() {
            Node::Num(bits) => (f64::from_bits(bits), None),
            Node::Mul(fs) => match self.as_num(fs[0]) {
                Some(c) => {
                    let rest = if fs.len() == 2 {
                        fs[1]
                    } else {
                        self.intern(Node::Mul(fs[1..].into()))
                    };
                    (c, Some(rest))
                }
                None => (1.0, Some(t)),
            },
            _ => (1.0, Some(t)),
        }
    }

    /// The sum of `terms`, simplified.
    pub fn add(&mut self, terms: &[Id]) -> Id {
        let mut flat = Vec::with_capacity(terms.len());
        for &t in terms {
            match self.node(t).clone() {
                Node::Add(ts) if ts.len() <= FLATTEN_LIMIT || terms.len() == 1 => {
                    flat.extend(ts.iter().copied())
                }
                // c·(a + b) inside a sum is distributed, so that −(a + b) cancels against a and b.
                Node::Mul(fs) if fs.len() == 2 && self.as_num(fs[0]).is_some() => {
                    match self.node(fs[1]).clone() {
                        Node::Add(ts) if ts.len() <= FLATTEN_LIMIT => {
                            for x in ts.iter() {
                                flat.push(self.mul(&[fs[0], *x]));
                            }
                        }
                        _ => flat.push(t),
                    }
                }
                _ => flat.push(t),
            }
        }
        let mut constant = 0.0;
        let mut collected: Vec<(Id, f64)> = Vec::new();
        for t in flat {
            let (c, rest) = self.split_coeff(t);
            match rest {
                None => constant += c,
                Some(r) => match collected.iter_mut().find(|(x, _)| *x == r) {
                    Some(entry) => entry.1 += c,
                    None => collected.push((r, c)),
                },
            }
        }
        self.pythagoras(&mut collected);
        let mut out: Vec<Id> = Vec::with_capacity(collected.len() + 1);
        for (r, c) in collected {
            if c != 0.0 {
                let term = if c == 1.0 {
                    r
                } else {
                    let k = self.num(c);
                    self.mul(&[k, r])
                };
                out.push(term);
            }
        }
        out.sort_unstable();
        if constant != 0.0 || out.is_empty() {
            let k = self.num(constant);
            out.insert(0, k);
        }
        match out.len() {
            1 => out[0],
            _ => self.intern(Node::Add(out.into())),
        }
    }

    /// Rewrites `c·R·sin²x + c·R·cos²x` to `c·R` among collected terms (rest, coefficient).
    fn pythagoras(&mut self, terms: &mut Vec<(Id, f64)>) {
        let mut i = 0;
        while i < terms.len() {
            let (rest, c) = terms[i];
            if let Some((others, arg)) = self.strip_square(rest, Func::Sin) {
                let partner = (0..terms.len()).find(|&j| {
                    j != i
                        && terms[j].1 == c
                        && self
                            .strip_square(terms[j].0, Func::Cos)
                            .is_some_and(|(o, a)| o == others && a == arg)
                });
                if let Some(j) = partner {
                    let replacement = match others {
                        Some(o) => o,
                        None => self.num(1.0),
                    };
                    let (hi, lo) = (i.max(j), i.min(j));
                    terms.remove(hi);
                    terms.remove(lo);
                    match self.as_num(replacement) {
                        Some(v) => {
                            let k = self.num(v * c);
                            terms.push((k, 1.0));
                        }
                        None => terms.push((replacement, c)),
                    }
                    i = 0;
                    continue;
                }
            }
            i += 1;
        }
        // Numbers produced above are folded back into plain terms by the caller's loop.
        let mut constant = 0.0;
        terms.retain(|&(r, c)| match self.as_num(r) {
            Some(v) => {
                constant += v * c;
                false
            }
            None => true,
        });
        if constant != 0.0 {
            let k = self.num(constant);
            terms.push((k, 1.0));
        }
    }

    /// If `t` is `f(x)^2 · others`, returns (others, x).
    fn strip_square(&mut self, t: Id, f: Func) -> Option<(Option<Id>, Id)> {
        let is_sq = |g: &Graph, id: Id| match g.node(id) {
            Node::Pow(b, e) if g.is_num(*e, 2.0) => match g.node(*b) {
                Node::Call(h, x) if *h == f => Some(*x),
                _ => None,
            },
            _ => None,
        };
        if let Some(x) = is_sq(self, t) {
            return Some((None, x));
        }
        let Node::Mul(fs) = self.node(t).clone() else {
            return None;
        };
        let pos = fs.iter().position(|&x| is_sq(self, x).is_some())?;
        let x = is_sq(self, fs[pos])?;
        let others: Vec<Id> = fs
            .iter()
            .enumerate()
            .filter(|&(k, _)| k != pos)
            .map(|(_, &v)| v)
            .collect();
        let rest = if others.len() == 1 {
            others[0]
        } else {
            self.intern(Node::Mul(others.into()))
        };
        Some((Some(rest), x))
    }

    /// The product of `factors`, simplified.
    pub fn mul(&mut self, factors: &[Id]) -> Id {
        let mut flat = Vec::with_capacity(factors.len());
        for &f in factors {
            match self.node(f) {
                Node::Mul(fs) => flat.extend(fs.iter().copied()),
                _ => flat.push(f),
            }
        }
        let mut coeff = 1.0;
        let mut bases: Vec<(Id, Vec<Id>)> = Vec::new();
        for f in flat {
            match self.node(f).clone() {
                Node::Num(bits) => coeff *= f64::from_bits(bits),
                Node::Pow(b, e) => match bases.iter_mut().find(|(x, _)| *x == b) {
                    Some(entry) => entry.1.push(e),
                    None => bases.push((b, vec![e])),
                },
                _ => {
                    let one = self.num(1.0);
                    match bases.iter_mut().find(|(x, _)| *x == f) {
                        Some(entry) => entry.1.push(one),
                        None => bases.push((f, vec![one])),
                    }
                }
            }
        }
        // 0·x → 0 only for a finite coefficient: 0·∞ is NaN, and NaN absorbs every factor.
        if coeff == 0.0 || coeff.is_nan() {
            return self.num(coeff);
        }
        let mut out = Vec::with_capacity(bases.len() + 1);
        for (b, exps) in bases {
            let e = self.add(&exps);
            let p = self.pow(b, e);
            match self.as_num(p) {
                Some(v) => coeff *= v,
                None => out.push(p),
            }
        }
        if coeff == 0.0 || coeff.is_nan() {
            return self.num(coeff);
        }
        out.sort_unstable();
        if coeff != 1.0 || out.is_empty() {
            let k = self.num(coeff);
            out.insert(0, k);
        }
        match out.len() {
            1 => out[0],
            _ => self.intern(Node::Mul(out.into())),
        }
    }

    /// base ^ exponent, simplified.
    pub fn pow(&mut self, base: Id, exp: Id) -> Id {
        if self.is_num(exp, 0.0) {
            return self.num(1.0);
        }
        if self.is_num(exp, 1.0) || self.is_num(base, 1.0) {
            return base;
        }
        // Numbers fold to what f64 says, non-finite included: a NaN or infinity must stay in
        // the graph as a number so that `0·(1/0)` is NaN, not 0 (the check refuses such
        // constants where they are written; this keeps the graph honest behind it).
        if let (Some(b), Some(e)) = (self.as_num(base), self.as_num(exp)) {
            return self.num(b.powf(e));
        }
        match self.node(base).clone() {
            // (b^e1)^e2 = b^(e1·e2) for integer e2 (exact for all real b).
            Node::Pow(b, e1) if self.as_num(exp).is_some_and(|e| e.fract() == 0.0) => {
                let e = self.mul(&[e1, exp]);
                self.pow(b, e)
            }
            // (c·x·y)^k = c^k·x^k·y^k for integer k.
            Node::Mul(fs) if self.as_num(exp).is_some_and(|e| e.fract() == 0.0) => {
                let parts: Vec<Id> = fs.iter().map(|&f| self.pow(f, exp)).collect();
                self.mul(&parts)
            }
            _ => self.intern(Node::Pow(base, exp)),
        }
    }

    /// f(x), folding numbers and a few identities.
    pub fn call(&mut self, f: Func, x: Id) -> Id {
        if let Some(v) = self.as_num(x) {
            return self.num(f.apply(v));
        }
        match (f, self.node(x).clone()) {
            (Func::Sqrt, _) => {
                let half = self.num(0.5);
                self.pow(x, half)
            }
            (Func::Exp, Node::Call(Func::Log, y)) => y,
            _ => self.intern(Node::Call(f, x)),
        }
    }

    /// Lowers a checked IR expression; `map` says what each IR leaf becomes.
    pub fn from_ir(&mut self, e: &crate::ir::Expr, map: &dyn Fn(&crate::ir::Expr) -> Var) -> Id {
        use crate::ir::Expr as E;
        match e {
            E::Num(v) => self.num(*v),
            E::Neg(a) => {
                let a = self.from_ir(a, map);
                self.neg(a)
            }
            E::Add(a, b) | E::Sub(a, b) | E::Mul(a, b) | E::Div(a, b) | E::Pow(a, b) => {
                let (a2, b2) = (self.from_ir(a, map), self.from_ir(b, map));
                match e {
                    E::Add(..) => self.add2(a2, b2),
                    E::Sub(..) => self.sub(a2, b2),
                    E::Mul(..) => self.mul2(a2, b2),
                    E::Div(..) => self.div(a2, b2),
                    _ => self.pow(a2, b2),
                }
            }
            E::Call(f, a) => {
                let a = self.from_ir(a, map);
                self.call(*f, a)
            }
            leaf => {
                let v = map(leaf);
                self.var(v)
            }
        }
    }

    /// The number of distinct nodes reachable from `roots` (the size of the emitted DAG).
    pub fn dag_size(&self, roots: &[Id]) -> usize {
        let mut seen = vec![false; self.nodes.len()];
        let mut stack: Vec<Id> = roots.to_vec();
        let mut count = 0;
        while let Some(id) = stack.pop() {
            if std::mem::replace(&mut seen[id.0 as usize], true) {
                continue;
            }
            count += 1;
            stack.extend(self.children(id));
        }
        count
    }

    /// The children of a node.
    pub fn children(&self, id: Id) -> Vec<Id> {
        match self.node(id) {
            Node::Num(_) | Node::Var(_) => Vec::new(),
            Node::Add(ts) | Node::Mul(ts) => ts.to_vec(),
            Node::Pow(a, b) => vec![*a, *b],
            Node::Call(_, a) => vec![*a],
        }
    }
}

/// The default IR → symbol mapping: IR leaves map one-to-one onto symbols.
pub fn ir_leaf(e: &crate::ir::Expr) -> Var {
    use crate::ir::Expr as E;
    match e {
        E::Param(i) => Var::Param(*i as u32),
        E::Coord(i) => Var::Coord(*i as u32),
        E::Vel(i) => Var::Vel(*i as u32),
        E::State(i) => Var::State(*i as u32),
        E::Input(i) => Var::Input(*i as u32),
        _ => Var::Param(u32::MAX),
    }
}

#[cfg(test)]
mod tests;

/// Random points and finite differences for tests across modules.
#[cfg(test)]
pub(crate) mod tests_support {
    pub(crate) use super::tests::random_points;
}
