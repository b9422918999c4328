//! Straight-line Rust from symbolic expressions: shared subexpressions become `let` bindings
//! (the CSE schedule), integer powers become products, structural zeros are never computed.

use std::cell::RefCell;
use std::collections::HashMap;

use proc_macro2::{Literal, TokenStream};
use quote::{format_ident, quote};

use super::products::{pair, Factor, Pairing};
use super::scalar::Spelling;
use crate::sym::{schedule, Func, Graph, Id, Node, Var};

/// Turns a symbol into the expression that reads it (`x[2]`, `u[0]`, `p.m_p`).
pub type Leaf<'a> = &'a dyn Fn(Var) -> TokenStream;

/// A number literal, `-1.5` for a negative one (unary minus binds tighter than any operator
/// the generated code applies to a number, and a constant's or an argument's position needs no
/// group).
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
        quote!(-#lit)
    } else {
        quote!(#lit)
    }
}

/// How tightly an emitted expression binds, for parenthesising only where Rust's precedence
/// and left associativity would read the tokens as another tree: `a + b * c`, `a - (b + c)`,
/// `a * (b * c)`, `x / (y * z)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Prec {
    /// `a + b - c`.
    Sum,
    /// `a * b / c`.
    Product,
    /// `-a`, `-1.5`.
    Unary,
    /// A name, a literal, an index, a call, a parenthesised group.
    Atom,
}

/// An emitted expression and how tightly it binds.
#[derive(Clone)]
struct Emitted {
    tokens: TokenStream,
    prec: Prec,
}

impl Emitted {
    fn atom(tokens: TokenStream) -> Emitted {
        Emitted {
            tokens,
            prec: Prec::Atom,
        }
    }

    /// The tokens, parenthesised unless they bind at least as tightly as `min`.
    fn at_least(&self, min: Prec) -> TokenStream {
        let t = &self.tokens;
        if self.prec >= min {
            t.clone()
        } else {
            quote!((#t))
        }
    }
}

/// A number inside an expression, binding as a unary minus where it is negative.
fn number_in(v: f64) -> Emitted {
    let negative = v.is_finite() && (v < 0.0 || (v == 0.0 && v.is_sign_negative()));
    Emitted {
        tokens: number(v),
        prec: if negative { Prec::Unary } else { Prec::Atom },
    }
}

/// `a * b * c`, left to right (a later factor that is itself a product is parenthesised, as
/// floating-point products do not associate).
fn product(items: &[Emitted]) -> Emitted {
    let Some((first, rest)) = items.split_first() else {
        return Emitted::atom(quote!(1.0));
    };
    if rest.is_empty() {
        return first.clone();
    }
    let mut out = first.at_least(Prec::Product);
    for x in rest {
        let x = x.at_least(Prec::Unary);
        out = quote!(#out * #x);
    }
    Emitted {
        tokens: out,
        prec: Prec::Product,
    }
}

/// A product whose first factor is −1 written as a negation: `-a * b` for `-1.0 * a * b`
/// (the same number: negation is exact, and (−a)·b = −(a·b) = (−1·a)·b in IEEE arithmetic).
fn signed_product(items: &[Emitted], minus_one: bool) -> Emitted {
    match items.split_first() {
        Some((first, rest)) if minus_one && first.prec == Prec::Atom => {
            let t = &first.tokens;
            let mut all = vec![Emitted {
                tokens: quote!(-#t),
                prec: Prec::Unary,
            }];
            all.extend(rest.iter().cloned());
            product(&all)
        }
        _ if minus_one => {
            let mut all = vec![number_in(-1.0)];
            all.extend(items.iter().cloned());
            product(&all)
        }
        _ => product(items),
    }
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
    /// The runtime whose `libm` and `math` the expressions call.
    rt: TokenStream,
}

impl<'a> Emitter<'a> {
    /// An emitter for the schedule `steps`, with its products' shared pairs planned.
    fn new(
        graph: &'a Graph,
        leaf: Leaf<'a>,
        steps: &[crate::sym::Step],
        sp: Spelling,
    ) -> Emitter<'a> {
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
            rt: sp.rt(),
        }
    }

    fn expr(&self, id: Id) -> Emitted {
        if let Some(t) = self.temps.get(&id) {
            return Emitted::atom(quote!(#t));
        }
        self.build(id)
    }

    /// The expression of a node, its children through `expr`.
    fn build(&self, id: Id) -> Emitted {
        let (g, rt) = (self.graph, &self.rt);
        match g.node(id) {
            Node::Num(bits) => number_in(f64::from_bits(*bits)),
            Node::Var(v) => Emitted::atom((self.leaf)(*v)),
            Node::Add(ts) => self.sum(ts),
            Node::Mul(fs) => self.product_expr(id, fs),
            Node::Pow(b, e) => match g.as_num(*e) {
                Some(k) if k.fract() == 0.0 && k.abs() <= 4.0 => {
                    if let Some(p) = (k < 0.0).then(|| self.reciprocal_power(*b, -k)).flatten() {
                        p
                    } else if k < 0.0 {
                        let d = self.int_pow(*b, -k).at_least(Prec::Unary);
                        Emitted {
                            tokens: quote!(1.0 / #d),
                            prec: Prec::Product,
                        }
                    } else {
                        self.int_pow(*b, k)
                    }
                }
                Some(0.5) => {
                    let b = self.expr(*b).tokens;
                    Emitted::atom(quote!(#rt::math::sqrt(#b)))
                }
                _ => {
                    let (b, e) = (self.expr(*b).tokens, self.expr(*e).tokens);
                    Emitted::atom(quote!(#rt::libm::pow(#b, #e)))
                }
            },
            Node::Call(f, x) => {
                let x = self.expr(*x).tokens;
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
                Emitted::atom(quote!(#rt::libm::#name(#x)))
            }
        }
    }

    /// `a + b - c`, left to right: a later term that is a sum is parenthesised; a term that is
    /// −1 · rest or a negative number is subtracted (x + (−y) and x − y are the same number).
    fn sum(&self, ts: &[Id]) -> Emitted {
        if let [only] = ts {
            return self.expr(*only);
        }
        let mut out = TokenStream::new();
        for (k, &t) in ts.iter().enumerate() {
            if k == 0 {
                out.extend(self.expr(t).tokens);
                continue;
            }
            if let Some(body) = self.negated(t) {
                let body = body.at_least(Prec::Product);
                out.extend(quote!(- #body));
                continue;
            }
            match self
                .graph
                .as_num(t)
                .filter(|_| !self.temps.contains_key(&t))
            {
                Some(v) if v.is_finite() && v < 0.0 => {
                    let lit = Literal::f64_unsuffixed(-v);
                    out.extend(quote!(- #lit));
                }
                _ => {
                    let e = self.expr(t).at_least(Prec::Product);
                    out.extend(quote!(+ #e));
                }
            }
        }
        Emitted {
            tokens: out,
            prec: Prec::Sum,
        }
    }

    /// A product: its factors (as rewritten over the bound pairs), with negative integer
    /// powers as a denominator or as factors of a bound reciprocal.
    fn product_expr(&self, id: Id, fs: &[Id]) -> Emitted {
        let g = self.graph;
        let (mut num, mut den) = (Vec::new(), Vec::new());
        let mut minus_one = false;
        for (k, f) in self.factors(id, fs).into_iter().enumerate() {
            let f = match f {
                Factor::Pair(k) => {
                    num.push(self.pair_expr(k));
                    continue;
                }
                Factor::Node(f) => f,
            };
            match g.node(f) {
                Node::Num(_) if k == 0 && g.is_num(f, -1.0) && !self.temps.contains_key(&f) => {
                    minus_one = true;
                }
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
        let num = signed_product(&num, minus_one);
        if den.is_empty() {
            return num;
        }
        let (n, d) = (
            num.at_least(Prec::Product),
            product(&den).at_least(Prec::Unary),
        );
        Emitted {
            tokens: quote!(#n / #d),
            prec: Prec::Product,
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
    fn pair_expr(&self, k: u32) -> Emitted {
        if let Some(name) = self.pair_names.borrow().get(&k) {
            return Emitted::atom(quote!(#name));
        }
        let (a, b) = self.pairing.pairs[k as usize];
        let factor = |f: Factor| match f {
            Factor::Pair(j) => self.pair_expr(j),
            Factor::Node(id) => self.expr(id),
        };
        let e = product(&[factor(a), factor(b)]).tokens;
        let name = format_ident!("pr{}", k);
        self.pending.borrow_mut().push(quote!(let #name = #e;));
        self.pair_names.borrow_mut().insert(k, name.clone());
        Emitted::atom(quote!(#name))
    }

    /// b^(−k) as k factors of the temporary 1/b, if there is one.
    fn reciprocal_power(&self, b: Id, k: f64) -> Option<Emitted> {
        let r = self.reciprocals.get(&b)?;
        let parts: Vec<Emitted> = (0..k as usize).map(|_| Emitted::atom(quote!(#r))).collect();
        Some(product(&parts))
    }

    /// b^k for a positive integer k as a product (the base is a temporary or a leaf).
    fn int_pow(&self, b: Id, k: f64) -> Emitted {
        let base = self.expr(b);
        let parts: Vec<Emitted> = (0..k as usize).map(|_| base.clone()).collect();
        product(&parts)
    }

    /// If `t` is −1 · rest, the expression of rest.
    fn negated(&self, t: Id) -> Option<Emitted> {
        if self.temps.contains_key(&t) {
            return None;
        }
        let Node::Mul(fs) = self.graph.node(t) else {
            return None;
        };
        if !self.graph.is_num(fs[0], -1.0) {
            return None;
        }
        let rest: Vec<Emitted> = self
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
pub fn block(
    graph: &Graph,
    roots: &[Id],
    leaf: Leaf<'_>,
    sp: Spelling,
) -> (Vec<TokenStream>, Vec<TokenStream>) {
    let plan = schedule(graph, roots);
    let mut em = Emitter::new(graph, leaf, &plan.steps, sp);
    let rt = sp.rt();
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
            let arg = em.expr(x).tokens;
            lets.append(&mut em.pending.borrow_mut());
            let twin = format_ident!("t{}_", k);
            let (s_name, c_name) = if matches!(graph.node(id), Node::Call(Func::Sin, _)) {
                (name.clone(), twin.clone())
            } else {
                (twin.clone(), name.clone())
            };
            lets.push(quote!(let (#s_name, #c_name) = #rt::libm::sincos(#arg);));
            em.temps.insert(id, name);
            em.temps.insert(other, twin);
            continue;
        }
        let e = em.build(id).tokens;
        lets.append(&mut em.pending.borrow_mut());
        lets.push(quote!(let #name = #e;));
        if let Node::Pow(b, x) = graph.node(id) {
            if graph.is_num(*x, -1.0) {
                em.reciprocals.insert(*b, name.clone());
            }
        }
        em.temps.insert(id, name);
    }
    let exprs = roots.iter().map(|&r| em.expr(r).tokens).collect();
    lets.append(&mut em.pending.borrow_mut());
    (lets, exprs)
}

/// `pub const NAME: [[f64; cols]; rows]` holding `m`, with `doc` as its rustdoc.
pub(super) fn matrix_const(name: &str, doc: &str, m: &crate::ir::Mat, sp: Spelling) -> TokenStream {
    let real = sp.real();
    let name = format_ident!("{}", name);
    let (r, c) = (m.len(), m.first().map_or(0, Vec::len));
    let rows = m.iter().map(|row| {
        let vals = row.iter().map(|&v| number(v));
        quote!([#(#vals),*])
    });
    quote!(#[doc = #doc] pub const #name: [[#real; #c]; #r] = [#(#rows),*];)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ir::Scalar;

    const F64: Spelling = Spelling(Scalar::F64);
    use crate::sym::Values;
    use std::collections::HashMap;

    /// The value of printed Rust as Rust parses it (syn's tree follows Rust's precedence and
    /// associativity): the names bound so far, `x[i]`, literals, `+ - * /`, unary `-`, groups
    /// and the libm calls the emitter writes.
    fn value(e: &syn::Expr, env: &HashMap<String, f64>, x: &[f64]) -> f64 {
        use syn::{BinOp, Expr, Lit};
        match e {
            Expr::Paren(p) => value(&p.expr, env, x),
            Expr::Group(g) => value(&g.expr, env, x),
            Expr::Lit(l) => match &l.lit {
                Lit::Float(f) => f.base10_parse().expect("a float"),
                Lit::Int(i) => i.base10_parse::<i64>().expect("an integer") as f64,
                other => panic!("literal {}", quote!(#other)),
            },
            Expr::Path(p) => env[&quote!(#p).to_string()],
            Expr::Index(i) => {
                let Expr::Lit(syn::ExprLit {
                    lit: Lit::Int(k), ..
                }) = &*i.index
                else {
                    panic!("index {}", quote!(#i));
                };
                x[k.base10_parse::<usize>().expect("an index")]
            }
            Expr::Unary(u) => -value(&u.expr, env, x),
            Expr::Binary(b) => {
                let (l, r) = (value(&b.left, env, x), value(&b.right, env, x));
                match b.op {
                    BinOp::Add(_) => l + r,
                    BinOp::Sub(_) => l - r,
                    BinOp::Mul(_) => l * r,
                    BinOp::Div(_) => l / r,
                    ref op => panic!("operator {}", quote!(#op)),
                }
            }
            Expr::Call(c) => {
                let Expr::Path(f) = &*c.func else {
                    panic!("call {}", quote!(#c))
                };
                let name = f.path.segments.last().expect("a name").ident.to_string();
                let args: Vec<f64> = c.args.iter().map(|a| value(a, env, x)).collect();
                match (name.as_str(), args.as_slice()) {
                    ("sin", [a]) => a.sin(),
                    ("cos", [a]) => a.cos(),
                    ("tan", [a]) => a.tan(),
                    ("exp", [a]) => a.exp(),
                    ("log", [a]) => a.ln(),
                    ("sqrt", [a]) => a.sqrt(),
                    ("fabs", [a]) => a.abs(),
                    ("pow", [a, b]) => a.powf(*b),
                    other => panic!("function {other:?}"),
                }
            }
            other => panic!("expression {}", quote!(#other)),
        }
    }

    /// Runs a printed block: its `let`s in order (`sincos` binds two names), then the roots.
    fn run(lets: &[TokenStream], exprs: &[TokenStream], x: &[f64]) -> Vec<f64> {
        let mut env = HashMap::new();
        for l in lets {
            let syn::Stmt::Local(local) = syn::parse2::<syn::Stmt>(l.clone()).expect("a let")
            else {
                panic!("not a let: {l}");
            };
            let init = &local.init.as_ref().expect("an initialiser").expr;
            match &local.pat {
                syn::Pat::Ident(p) => {
                    let v = value(init, &env, x);
                    env.insert(p.ident.to_string(), v);
                }
                syn::Pat::Tuple(t) => {
                    let syn::Expr::Call(c) = &**init else {
                        panic!("{l}")
                    };
                    let a = value(&c.args[0], &env, x);
                    let names: Vec<String> =
                        t.elems.iter().map(|p| quote!(#p).to_string()).collect();
                    env.insert(names[0].clone(), a.sin());
                    env.insert(names[1].clone(), a.cos());
                }
                other => panic!("pattern {}", quote!(#other)),
            }
        }
        exprs
            .iter()
            .map(|e| value(&syn::parse2(e.clone()).expect("an expression"), &env, x))
            .collect()
    }

    /// A random expression over x[0..4] of the shapes the printer must group: sums and
    /// differences of products, negations, quotients, integer powers (negative too), calls.
    fn random_expr(g: &mut Graph, seed: &mut u64, depth: u32) -> Id {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let pick = (*seed >> 33) % if depth == 0 { 3 } else { 11 };
        let sub = |g: &mut Graph, seed: &mut u64| random_expr(g, seed, depth.saturating_sub(1));
        match pick {
            0 | 1 => g.var(Var::State(((*seed >> 40) % 4) as u32)),
            2 => g.num([-1.0, 2.5, -0.75, 3.0][((*seed >> 45) % 4) as usize]),
            3 => {
                let (a, b) = (sub(g, seed), sub(g, seed));
                g.add2(a, b)
            }
            4 => {
                let (a, b) = (sub(g, seed), sub(g, seed));
                g.sub(a, b)
            }
            5 => {
                let a = sub(g, seed);
                g.neg(a)
            }
            6 | 7 => {
                let (a, b) = (sub(g, seed), sub(g, seed));
                g.mul2(a, b)
            }
            8 => {
                let (a, b) = (sub(g, seed), sub(g, seed));
                let seven = g.num(7.0);
                let b = g.add2(b, seven);
                g.div(a, b)
            }
            9 => {
                let a = sub(g, seed);
                g.powi(a, [2.0, 3.0, -2.0, -1.0][((*seed >> 50) % 4) as usize])
            }
            _ => {
                let a = sub(g, seed);
                g.call(
                    [Func::Sin, Func::Cos, Func::Exp][((*seed >> 52) % 3) as usize],
                    a,
                )
            }
        }
    }

    /// Where floating-point association matters the printed code keeps the derivation's:
    /// a·b² is a·(b·b) and a/(b·c) divides once, bit for bit, at points where the other
    /// grouping gives another number.
    #[test]
    fn printed_products_keep_their_association() {
        let leaf = |v: Var| match v {
            Var::State(i) => {
                let i = Literal::usize_unsuffixed(i as usize);
                quote!(x[#i])
            }
            _ => quote!(0.0),
        };
        let mut g = Graph::new();
        let [a, b, c] = [0, 1, 2].map(|i| g.var(Var::State(i)));
        let b2 = g.powi(b, 2.0);
        let square = g.mul2(a, b2);
        let bc = g.mul2(b, c);
        let quotient = g.div(a, bc);
        let (lets, exprs) = block(&g, &[square, quotient], &leaf, F64);
        let mut differs = [false; 2];
        for k in 1..200 {
            let x = [
                0.1 * k as f64 + 0.37,
                1.0 / (k as f64 + 0.3),
                3.3 - 0.01 * k as f64,
            ];
            let want = [x[0] * (x[1] * x[1]), x[0] / (x[1] * x[2])];
            let other = [x[0] * x[1] * x[1], x[0] / x[1] / x[2]];
            let got = run(&lets, &exprs, &x);
            for i in 0..2 {
                assert_eq!(got[i].to_bits(), want[i].to_bits(), "{}", exprs[i]);
                differs[i] |= other[i] != want[i];
            }
        }
        assert_eq!(differs, [true; 2], "the points tell the groupings apart");
    }

    /// The printed code, read back as Rust reads it, computes the graph's expressions: a
    /// parenthesis left out where precedence needs it changes a value by far more than the
    /// rounding of the shared sub-products the printer binds.
    #[test]
    fn printed_code_parses_back_to_the_same_expressions() {
        let x = [0.3, -1.7, 2.2, 0.9];
        let values = Values {
            states: x.to_vec(),
            ..Values::default()
        };
        let leaf = |v: Var| match v {
            Var::State(i) => {
                let i = Literal::usize_unsuffixed(i as usize);
                quote!(x[#i])
            }
            _ => quote!(0.0),
        };
        let mut seed = 7;
        let mut checked = 0;
        for _ in 0..300 {
            let mut g = Graph::new();
            let roots: Vec<Id> = (0..3).map(|_| random_expr(&mut g, &mut seed, 5)).collect();
            let want = g.eval_many(&roots, &values);
            let (lets, exprs) = block(&g, &roots, &leaf, F64);
            let got = run(&lets, &exprs, &x);
            for ((w, v), e) in want.iter().zip(&got).zip(&exprs) {
                if w.is_finite() && w.abs() < 1e6 {
                    let close = (w - v).abs() <= 1e-9 * (1.0 + w.abs());
                    assert!(close, "{e}: {v} printed, {w} in the graph");
                    checked += 1;
                }
            }
        }
        assert!(checked > 500, "{checked} expressions checked");
    }
}
