//! Straight-line Rust from symbolic expressions: shared subexpressions become `let` bindings
//! (the CSE schedule), integer powers become products, structural zeros are never computed.

use std::cell::RefCell;
use std::collections::HashMap;

use proc_macro2::{Literal, TokenStream};
use quote::{format_ident, quote};

use super::products::{pair, Factor, Pairing};
use crate::sym::{schedule, Func, Graph, Id, Node, Var};

/// Turns a symbol into the expression that reads it (`x[2]`, `u[0]`, `p.m_p`).
pub type Leaf<'a> = &'a dyn Fn(Var) -> TokenStream;

/// A number literal; negative numbers are parenthesised.
///
/// A non-finite value (which `design::sanity` keeps out of checked models) is spelled as the
/// `f64` constant rather than panicking in the printer; `codegen::generate` refuses a crate
/// that contains one.
pub fn number(v: f64) -> TokenStream {
    if v.is_nan() {
        return quote!(f64::NAN);
    }
    if v.is_infinite() {
        return if v > 0.0 {
            quote!(f64::INFINITY)
        } else {
            quote!(f64::NEG_INFINITY)
        };
    }
    let lit = Literal::f64_unsuffixed(v.abs());
    if v < 0.0 || (v == 0.0 && v.is_sign_negative()) {
        quote!((-#lit))
    } else {
        quote!(#lit)
    }
}

/// `(a * b * c)`.
fn product(items: &[TokenStream]) -> TokenStream {
    let mut it = items.iter();
    let Some(first) = it.next() else {
        return quote!(1.0);
    };
    let mut out = first.clone();
    for x in it {
        out = quote!(#out * #x);
    }
    quote!((#out))
}

struct Emitter<'a> {
    graph: &'a Graph,
    leaf: Leaf<'a>,
    temps: HashMap<Id, proc_macro2::Ident>,
    /// Bases whose reciprocal 1/b is already a temporary: b⁻ᵏ becomes a product of it, with no
    /// further division.
    reciprocals: HashMap<Id, proc_macro2::Ident>,
    /// Shared sub-products (`codegen::products`).
    pairing: Pairing,
    /// The names of the pairs bound so far.
    pair_names: RefCell<HashMap<u32, proc_macro2::Ident>>,
    /// `let`s of pairs bound while building the current expression, to go before it.
    pending: RefCell<Vec<TokenStream>>,
}

impl<'a> Emitter<'a> {
    /// An emitter for the schedule `steps`, with its products' shared pairs planned.
    fn new(graph: &'a Graph, leaf: Leaf<'a>, steps: &[crate::sym::Step]) -> Emitter<'a> {
        let muls: Vec<Id> = steps
            .iter()
            .map(|s| s.id)
            .filter(|&id| matches!(graph.node(id), Node::Mul(_)))
            .collect();
        // Numbers stay the coefficient; negative powers stay the emitter's reciprocals.
        let pairable = |f: Id| match graph.node(f) {
            Node::Num(_) => false,
            Node::Pow(_, e) => !graph.as_num(*e).is_some_and(|k| k < 0.0),
            _ => true,
        };
        Emitter {
            graph,
            leaf,
            temps: HashMap::new(),
            reciprocals: HashMap::new(),
            pairing: pair(graph, &muls, &pairable),
            pair_names: RefCell::new(HashMap::new()),
            pending: RefCell::new(Vec::new()),
        }
    }

    fn expr(&self, id: Id) -> TokenStream {
        if let Some(t) = self.temps.get(&id) {
            return quote!(#t);
        }
        self.build(id)
    }

    /// The expression of a node, its children through `expr`.
    fn build(&self, id: Id) -> TokenStream {
        let g = self.graph;
        match g.node(id) {
            Node::Num(bits) => number(f64::from_bits(*bits)),
            Node::Var(v) => (self.leaf)(*v),
            Node::Add(ts) => {
                let mut out = TokenStream::new();
                for (k, &t) in ts.iter().enumerate() {
                    match self.negated(t) {
                        Some(body) if k > 0 => out.extend(quote!(- #body)),
                        _ => {
                            let e = self.expr(t);
                            if k == 0 {
                                out.extend(e);
                            } else {
                                out.extend(quote!(+ #e));
                            }
                        }
                    }
                }
                quote!((#out))
            }
            Node::Mul(fs) => self.product_expr(id, fs),
            Node::Pow(b, e) => match g.as_num(*e) {
                Some(k) if k.fract() == 0.0 && k.abs() <= 4.0 => {
                    if let Some(p) = (k < 0.0).then(|| self.reciprocal_power(*b, -k)).flatten() {
                        p
                    } else if k < 0.0 {
                        let d = self.int_pow(*b, -k);
                        quote!((1.0 / #d))
                    } else {
                        self.int_pow(*b, k)
                    }
                }
                Some(0.5) => {
                    let b = self.expr(*b);
                    quote!(ic_runtime::math::sqrt(#b))
                }
                _ => {
                    let (b, e) = (self.expr(*b), self.expr(*e));
                    quote!(ic_runtime::libm::pow(#b, #e))
                }
            },
            Node::Call(f, x) => {
                let x = self.expr(*x);
                let name = format_ident!(
                    "{}",
                    match f {
                        Func::Sin => "sin",
                        Func::Cos => "cos",
                        Func::Tan => "tan",
                        Func::Exp => "exp",
                        Func::Log => "log",
                        Func::Sqrt => "sqrt",
                        Func::Abs => "fabs",
                    }
                );
                quote!(ic_runtime::libm::#name(#x))
            }
        }
    }

    /// A product: its factors (as rewritten over the bound pairs), with negative integer
    /// powers as a denominator or as factors of a bound reciprocal.
    fn product_expr(&self, id: Id, fs: &[Id]) -> TokenStream {
        let g = self.graph;
        let (mut num, mut den) = (Vec::new(), Vec::new());
        for f in self.factors(id, fs) {
            let f = match f {
                Factor::Pair(k) => {
                    num.push(self.pair_expr(k));
                    continue;
                }
                Factor::Node(f) => f,
            };
            match g.node(f) {
                Node::Pow(..) if self.temps.contains_key(&f) => num.push(self.expr(f)),
                Node::Pow(b, e) if g.as_num(*e).is_some_and(|k| k < 0.0 && k.fract() == 0.0) => {
                    let k = -g.as_num(*e).unwrap_or(-1.0);
                    match self.reciprocal_power(*b, k) {
                        Some(p) => num.push(p),
                        None => den.push(self.int_pow(*b, k)),
                    }
                }
                _ => num.push(self.expr(f)),
            }
        }
        let num = if num.is_empty() {
            quote!(1.0)
        } else {
            product(&num)
        };
        if den.is_empty() {
            quote!((#num))
        } else {
            {
                let den = product(&den);
                quote!((#num / #den))
            }
        }
    }

    /// A product's factors: as rewritten over the bound pairs, else the node's own.
    fn factors(&self, id: Id, fs: &[Id]) -> Vec<Factor> {
        match self.pairing.products.get(&id) {
            Some(list) => list.clone(),
            None => fs.iter().map(|&f| Factor::Node(f)).collect(),
        }
    }

    /// The name of pair k, binding it (and the pairs it is made of) on first use.
    fn pair_expr(&self, k: u32) -> TokenStream {
        if let Some(name) = self.pair_names.borrow().get(&k) {
            return quote!(#name);
        }
        let (a, b) = self.pairing.pairs[k as usize];
        let factor = |f: Factor| match f {
            Factor::Pair(j) => self.pair_expr(j),
            Factor::Node(id) => self.expr(id),
        };
        let (a, b) = (factor(a), factor(b));
        let name = format_ident!("pr{}", k);
        self.pending.borrow_mut().push(quote!(let #name = #a * #b;));
        self.pair_names.borrow_mut().insert(k, name.clone());
        quote!(#name)
    }

    /// b^(−k) as k factors of the temporary 1/b, if there is one.
    fn reciprocal_power(&self, b: Id, k: f64) -> Option<TokenStream> {
        let r = self.reciprocals.get(&b)?;
        let parts: Vec<TokenStream> = (0..k as usize).map(|_| quote!(#r)).collect();
        Some(product(&parts))
    }

    /// b^k for a positive integer k as a product (the base is a temporary or a leaf).
    fn int_pow(&self, b: Id, k: f64) -> TokenStream {
        let base = self.expr(b);
        let parts: Vec<TokenStream> = (0..k as usize).map(|_| base.clone()).collect();
        product(&parts)
    }

    /// If `t` is −1 · rest, the expression of rest.
    fn negated(&self, t: Id) -> Option<TokenStream> {
        if self.temps.contains_key(&t) {
            return None;
        }
        let Node::Mul(fs) = self.graph.node(t) else {
            return None;
        };
        if !self.graph.is_num(fs[0], -1.0) {
            return None;
        }
        let rest: Vec<TokenStream> = self
            .factors(t, fs)
            .into_iter()
            .filter(|&f| f != Factor::Node(fs[0]))
            .map(|f| match f {
                Factor::Pair(k) => self.pair_expr(k),
                Factor::Node(f) => self.expr(f),
            })
            .collect();
        Some(product(&rest))
    }
}

/// The post-order of a depth-first walk from `roots` in turn: every node after its children,
/// each node at its first visit.
fn first_use_order(graph: &Graph, roots: &[Id]) -> HashMap<Id, usize> {
    let mut rank = HashMap::new();
    let mut stack: Vec<(Id, bool)> = roots.iter().rev().map(|&r| (r, false)).collect();
    while let Some((id, children_done)) = stack.pop() {
        if rank.contains_key(&id) {
            continue;
        }
        if children_done {
            let next = rank.len();
            rank.insert(id, next);
            continue;
        }
        stack.push((id, true));
        for c in graph.children(id).into_iter().rev() {
            if !rank.contains_key(&c) {
                stack.push((c, false));
            }
        }
    }
    rank
}

/// `let` bindings for the shared subexpressions of `roots`, and one expression per root.
pub fn block(graph: &Graph, roots: &[Id], leaf: Leaf<'_>) -> (Vec<TokenStream>, Vec<TokenStream>) {
    let plan = schedule(graph, roots);
    let mut em = Emitter::new(graph, leaf, &plan.steps);
    // Bases of small integer powers are bound too, so that x^2 → t * t evaluates x once.
    let mut bind: Vec<Id> = plan
        .steps
        .iter()
        .filter(|s| s.shared)
        .map(|s| s.id)
        .collect();
    for s in &plan.steps {
        if let Node::Pow(b, e) = graph.node(s.id) {
            let leafish = matches!(graph.node(*b), Node::Var(_) | Node::Num(_));
            if !leafish
                && graph
                    .as_num(*e)
                    .is_some_and(|k| k.fract() == 0.0 && k.abs() <= 4.0)
            {
                bind.push(*b);
            }
        }
    }
    // sin x and cos x of the same argument come from one `sincos` (one range reduction).
    let mut trig: HashMap<Id, (Option<Id>, Option<Id>)> = HashMap::new();
    for s in &plan.steps {
        match graph.node(s.id) {
            Node::Call(Func::Sin, x) => trig.entry(*x).or_default().0 = Some(s.id),
            Node::Call(Func::Cos, x) => trig.entry(*x).or_default().1 = Some(s.id),
            _ => {}
        }
    }
    let mut partner: HashMap<Id, (Id, Id)> = HashMap::new();
    for (&x, &(sin, cos)) in &trig {
        if let (Some(sin), Some(cos)) = (sin, cos) {
            bind.push(sin);
            bind.push(cos);
            partner.insert(sin, (x, cos));
            partner.insert(cos, (x, sin));
        }
    }
    // Each temporary is computed when the roots first need it, depth first, root after root:
    // its value then lives from just before its first use, not from wherever it happens to
    // sit in the graph (which in a long routine such as the fused EKF prediction keeps
    // hundreds of values alive at once).
    let rank = first_use_order(graph, roots);
    bind.sort_unstable_by_key(|id| (rank.get(id).copied().unwrap_or(usize::MAX), *id));
    bind.dedup();
    let mut lets = Vec::new();
    for (k, id) in bind.into_iter().enumerate() {
        let name = format_ident!("t{}", k);
        if let Some(&(x, other)) = partner.get(&id) {
            // The first of the pair binds both: `t<k>` for this one, `t<k>_` for its partner.
            if em.temps.contains_key(&id) {
                continue;
            }
            let arg = em.expr(x);
            lets.append(&mut em.pending.borrow_mut());
            let twin = format_ident!("t{}_", k);
            let (s_name, c_name) = if matches!(graph.node(id), Node::Call(Func::Sin, _)) {
                (name.clone(), twin.clone())
            } else {
                (twin.clone(), name.clone())
            };
            lets.push(quote!(let (#s_name, #c_name) = ic_runtime::libm::sincos(#arg);));
            em.temps.insert(id, name);
            em.temps.insert(other, twin);
            continue;
        }
        let e = em.build(id);
        lets.append(&mut em.pending.borrow_mut());
        lets.push(quote!(let #name = #e;));
        if let Node::Pow(b, x) = graph.node(id) {
            if graph.is_num(*x, -1.0) {
                em.reciprocals.insert(*b, name.clone());
            }
        }
        em.temps.insert(id, name);
    }
    let exprs = roots.iter().map(|&r| em.expr(r)).collect();
    lets.append(&mut em.pending.borrow_mut());
    (lets, exprs)
}

/// `pub const NAME: [[f64; cols]; rows]` holding `m`, with `doc` as its rustdoc.
pub(super) fn matrix_const(name: &str, doc: &str, m: &crate::ir::Mat) -> TokenStream {
    let name = format_ident!("{}", name);
    let (r, c) = (m.len(), m.first().map_or(0, Vec::len));
    let rows = m.iter().map(|row| {
        let vals = row.iter().map(|&v| number(v));
        quote!([#(#vals),*])
    });
    quote!(#[doc = #doc] pub const #name: [[f64; #c]; #r] = [#(#rows),*];)
}
