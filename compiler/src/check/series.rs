//! Series connection of two state-space plants (thesis (3.66)–(3.72)): the outputs of the
//! first drive the inputs of the second.

use crate::ir::{self, Expr, PlantKind, StateSpace};

type SymMat = Vec<Vec<Expr>>;

fn remap(e: &Expr, param_offset: usize, state_offset: usize) -> Expr {
    let r = |a: &Expr| Box::new(remap(a, param_offset, state_offset));
    match e {
        Expr::Param(i) => Expr::Param(i + param_offset),
        Expr::State(i) => Expr::State(i + state_offset),
        Expr::Neg(a) => Expr::Neg(r(a)),
        Expr::Call(f, a) => Expr::Call(*f, r(a)),
        Expr::Add(a, b) => Expr::Add(r(a), r(b)),
        Expr::Sub(a, b) => Expr::Sub(r(a), r(b)),
        Expr::Mul(a, b) => Expr::Mul(r(a), r(b)),
        Expr::Div(a, b) => Expr::Div(r(a), r(b)),
        Expr::Pow(a, b) => Expr::Pow(r(a), r(b)),
        leaf => leaf.clone(),
    }
}

fn remap_mat(m: &SymMat, param_offset: usize) -> SymMat {
    m.iter()
        .map(|row| row.iter().map(|e| remap(e, param_offset, 0)).collect())
        .collect()
}

fn is_zero(e: &Expr) -> bool {
    matches!(e, Expr::Num(v) if *v == 0.0)
}

/// Symbolic product that skips structural zeros and unit factors.
fn mat_mul(a: &SymMat, b: &SymMat) -> SymMat {
    let (r, k, c) = (a.len(), b.len(), b.first().map_or(0, Vec::len));
    (0..r)
        .map(|i| {
            (0..c)
                .map(|j| {
                    let mut terms = (0..k)
                        .filter(|&t| !is_zero(&a[i][t]) && !is_zero(&b[t][j]))
                        .map(|t| match (&a[i][t], &b[t][j]) {
                            (Expr::Num(x), e) | (e, Expr::Num(x)) if *x == 1.0 => e.clone(),
                            (x, y) => Expr::Mul(Box::new(x.clone()), Box::new(y.clone())),
                        });
                    let first = terms.next().unwrap_or(Expr::Num(0.0));
                    terms.fold(first, |acc, t| Expr::Add(Box::new(acc), Box::new(t)))
                })
                .collect()
        })
        .collect()
}

fn zeros(r: usize, c: usize) -> SymMat {
    vec![vec![Expr::Num(0.0); c]; r]
}

fn blocks(top: [&SymMat; 2], bottom: [&SymMat; 2]) -> SymMat {
    let mut out = Vec::new();
    for [l, r] in [top, bottom] {
        for (a, b) in l.iter().zip(r.iter()) {
            out.push(a.iter().chain(b.iter()).cloned().collect());
        }
    }
    out
}

/// x = [x1; x2]: ẋ1 = A1x1 + B1u, ẋ2 = A2x2 + B2(C1x1 + D1u), y = C2x2 + D2(C1x1 + D1u).
/// Returns `None` if state or parameter names clash.
pub fn connect(first: &ir::Plant, second: &ir::Plant, name: &str) -> Option<ir::Plant> {
    let (Some(s1), Some(s2)) = (first.state_space(), second.state_space()) else {
        return None;
    };
    let clash = |a: &[String], b: &[String]| a.iter().any(|x| b.contains(x));
    let p1: Vec<String> = first.params.iter().map(|p| p.name.clone()).collect();
    let p2: Vec<String> = second.params.iter().map(|p| p.name.clone()).collect();
    if clash(&first.states, &second.states) || clash(&p1, &p2) {
        return None;
    }
    let off = first.params.len();
    let (a2, b2, c2, d2) = (
        remap_mat(&s2.a, off),
        remap_mat(&s2.b, off),
        remap_mat(&s2.c, off),
        remap_mat(&s2.d, off),
    );
    let (n1, n2) = (first.states.len(), second.states.len());
    let a = blocks([&s1.a, &zeros(n1, n2)], [&mat_mul(&b2, &s1.c), &a2]);
    let b: SymMat = s1.b.iter().cloned().chain(mat_mul(&b2, &s1.d)).collect();
    let c_left = mat_mul(&d2, &s1.c);
    let c: SymMat = c_left
        .iter()
        .zip(&c2)
        .map(|(l, r)| l.iter().chain(r.iter()).cloned().collect())
        .collect();
    let d = mat_mul(&d2, &s1.d);
    let mut params = first.params.clone();
    params.extend(second.params.iter().cloned());
    let mut param_sets = first.param_sets.clone();
    for (k, v) in &second.param_sets {
        param_sets
            .entry(k.clone())
            .or_default()
            .extend(v.iter().map(|&(i, x)| (i + off, x)));
    }
    Some(ir::Plant {
        name: name.to_string(),
        params,
        param_sets,
        states: first.states.iter().chain(&second.states).cloned().collect(),
        inputs: first.inputs.clone(),
        outputs: second.outputs.clone(),
        kind: PlantKind::StateSpace(StateSpace {
            a,
            b,
            c,
            d,
            equilibrium: [first, second]
                .iter()
                .flat_map(|p| match p.state_space() {
                    Some(s) => s.equilibrium.clone(),
                    None => vec![Some(0.0); p.states.len()],
                })
                .collect(),
            outputs_fixed: Vec::new(),
        }),
        actuator: None,
        span: first.span,
        equilibrium_span: None,
        units: ir::Units::default(),
    })
}

/// Reorders states: new state k is old state `perm[k]`.
pub fn permute(plant: ir::Plant, perm: &[usize]) -> ir::Plant {
    let Some(s) = plant.state_space() else {
        return plant;
    };
    let a = perm
        .iter()
        .map(|&i| perm.iter().map(|&j| s.a[i][j].clone()).collect())
        .collect();
    let b = perm.iter().map(|&i| s.b[i].clone()).collect();
    let c =
        s.c.iter()
            .map(|row| perm.iter().map(|&j| row[j].clone()).collect())
            .collect();
    let states = perm.iter().map(|&i| plant.states[i].clone()).collect();
    let mut units = plant.units.clone();
    if units.states.len() == perm.len() {
        units.states = perm
            .iter()
            .map(|&i| plant.units.states[i].clone())
            .collect();
    }
    ir::Plant {
        states,
        units,
        kind: PlantKind::StateSpace(StateSpace {
            a,
            b,
            c,
            d: s.d.clone(),
            equilibrium: perm.iter().map(|&i| s.equilibrium[i]).collect(),
            outputs_fixed: s.outputs_fixed.clone(),
        }),
        ..plant
    }
}
