//! A readable infix rendering of expressions, for `icc linearize` and snapshots.

use super::{Graph, Id, Node, Var};

impl Graph {
    /// Renders `id` with `name` naming the symbols.
    pub fn display(&self, id: Id, name: &dyn Fn(Var) -> String) -> String {
        self.fmt(id, name, 0)
    }

    /// `prec`: 0 = sum context, 1 = product, 2 = power base.
    fn fmt(&self, id: Id, name: &dyn Fn(Var) -> String, prec: u8) -> String {
        let wrap = |s: String, own: u8| if own < prec { format!("({s})") } else { s };
        match self.node(id) {
            Node::Num(bits) => {
                let v = f64::from_bits(*bits);
                let s = format_number(v);
                if v < 0.0 && prec > 0 {
                    format!("({s})")
                } else {
                    s
                }
            }
            Node::Var(v) => name(*v),
            Node::Add(ts) => {
                let mut s = String::new();
                for (k, &t) in ts.iter().enumerate() {
                    let (neg, body) = self.signed(t, name);
                    if k == 0 {
                        s.push_str(if neg { "-" } else { "" });
                    } else {
                        s.push_str(if neg { " - " } else { " + " });
                    }
                    s.push_str(&body);
                }
                wrap(s, 0)
            }
            Node::Mul(_) => {
                let (neg, body) = self.signed(id, name);
                if neg {
                    format!("(-{body})")
                } else {
                    wrap(body, 1)
                }
            }
            Node::Pow(b, e) => {
                if self.is_num(*e, 0.5) {
                    return format!("sqrt({})", self.fmt(*b, name, 0));
                }
                let base = self.fmt(*b, name, 2);
                let exp = self.fmt(*e, name, 2);
                wrap(format!("{base}^{exp}"), 2)
            }
            Node::Call(f, x) => format!("{}({})", f.name(), self.fmt(*x, name, 0)),
        }
    }

    /// A product as (negative?, "a*b/c"), with a leading −1 coefficient pulled out.
    fn signed(&self, id: Id, name: &dyn Fn(Var) -> String) -> (bool, String) {
        let Node::Mul(fs) = self.node(id) else {
            if let Some(v) = self.as_num(id) {
                return (v < 0.0, format_number(v.abs()));
            }
            return (false, self.fmt(id, name, 1));
        };
        let mut neg = false;
        let mut num = Vec::new();
        let mut den = Vec::new();
        for &f in fs.iter() {
            if let Some(c) = self.as_num(f) {
                neg = c < 0.0;
                if c.abs() != 1.0 {
                    num.push(format_number(c.abs()));
                }
                continue;
            }
            match self.node(f) {
                Node::Pow(b, e) if self.as_num(*e).is_some_and(|x| x < 0.0) => {
                    let k = -self.as_num(*e).unwrap_or(-1.0);
                    let base = self.fmt(*b, name, 2);
                    den.push(if k == 1.0 {
                        base
                    } else {
                        format!("{base}^{}", format_number(k))
                    });
                }
                _ => num.push(self.fmt(f, name, 1)),
            }
        }
        let mut s = if num.is_empty() {
            "1".to_string()
        } else {
            num.join("*")
        };
        if !den.is_empty() {
            if den.len() == 1 {
                s = format!("{s}/{}", den[0]);
            } else {
                s = format!("{s}/({})", den.join("*"));
            }
        }
        (neg, s)
    }
}

/// Shortest round-trip formatting, with integers shown without a fraction.
pub fn format_number(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{}", v as i64)
    } else {
        format!("{v}")
    }
}
