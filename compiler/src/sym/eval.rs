//! Numeric evaluation and substitution.

use std::collections::HashMap;

use super::{Func, Graph, Id, Node, Var};

/// Values for the symbols of an evaluation; a missing symbol is NaN, so a forgotten input shows.
#[derive(Clone, Debug, Default)]
pub struct Values {
    /// Parameters φ.
    pub params: Vec<f64>,
    /// Coordinates q.
    pub coords: Vec<f64>,
    /// Velocities q̇.
    pub vels: Vec<f64>,
    /// Accelerations q̈.
    pub accs: Vec<f64>,
    /// States x.
    pub states: Vec<f64>,
    /// Inputs u.
    pub inputs: Vec<f64>,
    /// Auxiliary arguments ([`Var::Aux`]).
    pub aux: Vec<f64>,
}

impl Values {
    /// The value of one symbol.
    pub fn get(&self, v: Var) -> f64 {
        let (slice, i) = match v {
            Var::Param(i) => (&self.params, i),
            Var::Coord(i) => (&self.coords, i),
            Var::Vel(i) => (&self.vels, i),
            Var::Acc(i) => (&self.accs, i),
            Var::State(i) => (&self.states, i),
            Var::Input(i) => (&self.inputs, i),
            Var::Aux(i) => (&self.aux, i),
        };
        slice.get(i as usize).copied().unwrap_or(f64::NAN)
    }
}

impl Graph {
    /// Evaluates several roots at once, each shared node once.
    pub fn eval_many(&self, roots: &[Id], values: &Values) -> Vec<f64> {
        let (_, val) = self.eval_all(roots, values);
        roots.iter().map(|r| val[r.0 as usize]).collect()
    }

    /// Which nodes up to the largest root the roots need, and their values (0 where unneeded).
    fn eval_all(&self, roots: &[Id], values: &Values) -> (Vec<bool>, Vec<f64>) {
        let Some(max) = roots.iter().map(|r| r.0).max() else {
            return (Vec::new(), Vec::new());
        };
        let mut needed = vec![false; max as usize + 1];
        for r in roots {
            needed[r.0 as usize] = true;
        }
        for i in (0..=max as usize).rev() {
            if needed[i] {
                for c in self.children(Id(i as u32)) {
                    needed[c.0 as usize] = true;
                }
            }
        }
        let mut val = vec![0.0; max as usize + 1];
        for i in 0..=max as usize {
            if !needed[i] {
                continue;
            }
            val[i] = match self.node(Id(i as u32)) {
                Node::Num(bits) => f64::from_bits(*bits),
                Node::Var(v) => values.get(*v),
                Node::Add(ts) => ts.iter().map(|t| val[t.0 as usize]).sum(),
                Node::Mul(fs) => fs.iter().map(|f| val[f.0 as usize]).product(),
                Node::Pow(b, e) => pow(val[b.0 as usize], val[e.0 as usize]),
                Node::Call(f, x) => f.apply(val[x.0 as usize]),
            };
        }
        (needed, val)
    }

    /// ∂roots/∂vars at `values` by forward-mode differentiation: one pass over the graph per
    /// variable, creating no nodes (the symbolic Jacobian followed by substitution rebuilt the
    /// graph once per entry row, which made a chain's linearisation grow as N³ and worse).
    /// Row i, column j is ∂roots[i]/∂vars[j].
    pub fn eval_jacobian(&self, roots: &[Id], vars: &[Var], values: &Values) -> Vec<Vec<f64>> {
        let (needed, val) = self.eval_all(roots, values);
        // Only the nodes the roots need, in topological order: each pass costs the roots' own
        // subgraph, not the whole graph (which also holds, e.g., the mass matrix).
        let order: Vec<usize> = (0..val.len()).filter(|&i| needed[i]).collect();
        let mut out = vec![vec![0.0; vars.len()]; roots.len()];
        let mut dot = vec![0.0; val.len()];
        for (j, &var) in vars.iter().enumerate() {
            for &i in &order {
                let d = |k: &Id| dot[k.0 as usize];
                let v = |k: &Id| val[k.0 as usize];
                dot[i] = match self.node(Id(i as u32)) {
                    Node::Num(_) => 0.0,
                    Node::Var(x) => f64::from(u8::from(*x == var)),
                    Node::Add(ts) => ts.iter().map(d).sum(),
                    Node::Mul(fs) => {
                        // Σ_k f_k' Π_{l≠k} f_l, without dividing by a factor that may be 0.
                        let mut sum = 0.0;
                        for (k, f) in fs.iter().enumerate() {
                            let df = d(f);
                            if df != 0.0 {
                                let rest: f64 = fs
                                    .iter()
                                    .enumerate()
                                    .filter(|&(l, _)| l != k)
                                    .map(|(_, g)| v(g))
                                    .product();
                                sum += df * rest;
                            }
                        }
                        sum
                    }
                    Node::Pow(b, e) => {
                        let (db, de) = (d(b), d(e));
                        let mut r = 0.0;
                        if db != 0.0 {
                            r += v(e) * pow(v(b), v(e) - 1.0) * db;
                        }
                        if de != 0.0 {
                            r += val[i] * v(b).ln() * de;
                        }
                        r
                    }
                    Node::Call(f, x) => {
                        let dx = d(x);
                        if dx == 0.0 {
                            0.0
                        } else {
                            let x = v(x);
                            let df = match f {
                                Func::Sin => x.cos(),
                                Func::Cos => -x.sin(),
                                Func::Tan => 1.0 + x.tan() * x.tan(),
                                Func::Exp => x.exp(),
                                Func::Log => 1.0 / x,
                                Func::Sqrt => 0.5 / x.sqrt(),
                                Func::Abs => x.signum(),
                            };
                            df * dx
                        }
                    }
                };
            }
            for (r, root) in roots.iter().enumerate() {
                out[r][j] = dot[root.0 as usize];
            }
        }
        out
    }

    /// Evaluates one root.
    pub fn eval(&self, root: Id, values: &Values) -> f64 {
        self.eval_many(&[root], values)[0]
    }

    /// Replaces symbols by expressions, rebuilding through the simplifying constructors.
    pub fn subst(&mut self, root: Id, map: &HashMap<Var, Id>) -> Id {
        let mut memo = super::FastMap::default();
        self.subst_memo(root, map, &mut memo)
    }

    /// [`Graph::subst`] over several roots sharing one memo.
    pub fn subst_many(&mut self, roots: &[Id], map: &HashMap<Var, Id>) -> Vec<Id> {
        let mut memo = super::FastMap::default();
        roots
            .iter()
            .map(|&r| self.subst_memo(r, map, &mut memo))
            .collect()
    }

    fn subst_memo(
        &mut self,
        e: Id,
        map: &HashMap<Var, Id>,
        memo: &mut super::FastMap<Id, Id>,
    ) -> Id {
        if let Some(&r) = memo.get(&e) {
            return r;
        }
        let r = match self.node(e).clone() {
            Node::Num(_) => e,
            Node::Var(v) => map.get(&v).copied().unwrap_or(e),
            Node::Add(ts) => {
                let ts: Vec<Id> = ts.iter().map(|&t| self.subst_memo(t, map, memo)).collect();
                self.add(&ts)
            }
            Node::Mul(fs) => {
                let fs: Vec<Id> = fs.iter().map(|&f| self.subst_memo(f, map, memo)).collect();
                self.mul(&fs)
            }
            Node::Pow(b, x) => {
                let (b, x) = (self.subst_memo(b, map, memo), self.subst_memo(x, map, memo));
                self.pow(b, x)
            }
            Node::Call(f, x) => {
                let x = self.subst_memo(x, map, memo);
                self.call(f, x)
            }
        };
        memo.insert(e, r);
        r
    }
}

/// Power with the small integer cases exact and fast.
pub(crate) fn pow(b: f64, e: f64) -> f64 {
    if e == 2.0 {
        b * b
    } else if e == -1.0 {
        1.0 / b
    } else if e == 0.5 {
        b.sqrt()
    } else if e.fract() == 0.0 && e.abs() <= 16.0 {
        b.powi(e as i32)
    } else {
        b.powf(e)
    }
}
