//! Symbolic differentiation, memoised per call.

use super::{Func, Graph, Id, Node, Var};

impl Graph {
    /// ∂e/∂v.
    pub fn diff(&mut self, e: Id, v: Var) -> Id {
        let mut memo = super::FastMap::default();
        self.diff_memo(e, v, &mut memo)
    }

    /// ∂e_i/∂v_j for every pair: the Jacobian, by rows.
    pub fn jacobian(&mut self, exprs: &[Id], vars: &[Var]) -> Vec<Vec<Id>> {
        let mut memos: Vec<super::FastMap<Id, Id>> =
            vars.iter().map(|_| super::FastMap::default()).collect();
        exprs
            .iter()
            .map(|&e| {
                vars.iter()
                    .zip(memos.iter_mut())
                    .map(|(&v, memo)| self.diff_memo(e, v, memo))
                    .collect()
            })
            .collect()
    }

    fn diff_memo(&mut self, e: Id, v: Var, memo: &mut super::FastMap<Id, Id>) -> Id {
        if let Some(&d) = memo.get(&e) {
            return d;
        }
        let d = match self.node(e).clone() {
            Node::Num(_) => self.num(0.0),
            Node::Var(w) => self.num(if w == v { 1.0 } else { 0.0 }),
            Node::Add(ts) => {
                let ds: Vec<Id> = ts.iter().map(|&t| self.diff_memo(t, v, memo)).collect();
                self.add(&ds)
            }
            Node::Mul(fs) => {
                let mut terms = Vec::new();
                for (k, &f) in fs.iter().enumerate() {
                    let df = self.diff_memo(f, v, memo);
                    if self.is_num(df, 0.0) {
                        continue;
                    }
                    let mut parts: Vec<Id> = fs
                        .iter()
                        .enumerate()
                        .filter(|&(j, _)| j != k)
                        .map(|(_, &x)| x)
                        .collect();
                    parts.push(df);
                    terms.push(self.mul(&parts));
                }
                self.add(&terms)
            }
            Node::Pow(b, x) => {
                let db = self.diff_memo(b, v, memo);
                let dx = self.diff_memo(x, v, memo);
                let mut terms = Vec::new();
                if !self.is_num(db, 0.0) {
                    // x · b^(x−1) · b'
                    let m1 = self.num(-1.0);
                    let xm1 = self.add(&[x, m1]);
                    let p = self.pow(b, xm1);
                    terms.push(self.mul(&[x, p, db]));
                }
                if !self.is_num(dx, 0.0) {
                    // b^x · log(b) · x'
                    let lb = self.call(Func::Log, b);
                    terms.push(self.mul(&[e, lb, dx]));
                }
                self.add(&terms)
            }
            Node::Call(f, x) => {
                let dx = self.diff_memo(x, v, memo);
                if self.is_num(dx, 0.0) {
                    dx
                } else {
                    let outer = self.outer_derivative(f, x, e);
                    self.mul(&[outer, dx])
                }
            }
        };
        memo.insert(e, d);
        d
    }

    /// f'(x) where `fx` is f(x).
    fn outer_derivative(&mut self, f: Func, x: Id, fx: Id) -> Id {
        match f {
            Func::Sin => self.call(Func::Cos, x),
            Func::Cos => {
                let s = self.call(Func::Sin, x);
                self.neg(s)
            }
            Func::Tan => {
                // 1 + tan²x
                let one = self.num(1.0);
                let t2 = self.powi(fx, 2.0);
                self.add(&[one, t2])
            }
            Func::Exp => fx,
            Func::Log => self.powi(x, -1.0),
            Func::Sqrt => {
                let half = self.num(0.5);
                let inv = self.powi(fx, -1.0);
                self.mul(&[half, inv])
            }
            // d|x|/dx = x/|x| (undefined at 0, where it evaluates to NaN and is reported).
            Func::Abs => {
                let inv = self.powi(fx, -1.0);
                self.mul(&[x, inv])
            }
        }
    }
}
