//! Identity tables and finite-difference checks for the symbolic core.

use super::*;
use crate::ir;

/// Builds expressions written in .icm syntax over params x, y, z and coordinate q (with q').
struct Fixture {
    graph: Graph,
}

impl Fixture {
    fn new() -> Fixture {
        Fixture {
            graph: Graph::new(),
        }
    }

    fn expr(&mut self, src: &str) -> Id {
        let text = format!("plant p {{ param x = 1; param y = 2; param z = 3; coord q; kinetic = {src}; output q }}");
        // The checker alone: these energies are expressions to lower, not plants to run.
        let mut map = crate::SourceMap::default();
        let model = crate::check::check_bytes_with(
            &mut map,
            std::path::Path::new("t.icm"),
            text.into_bytes(),
            false,
        );
        let model = model.unwrap_or_else(|e| panic!("{src}: {e:?}"));
        let ir::PlantKind::Lagrangian(l) = &model.plants[0].kind else {
            panic!()
        };
        self.graph.from_ir(&l.kinetic, &ir_leaf)
    }

    fn show(&self, id: Id) -> String {
        let name = |v: Var| match v {
            Var::Param(0) => "x".into(),
            Var::Param(1) => "y".into(),
            Var::Param(2) => "z".into(),
            Var::Coord(0) => "q".into(),
            Var::Vel(0) => "q'".into(),
            other => format!("{other:?}"),
        };
        self.graph.display(id, &name)
    }
}

#[test]
fn identity_table() {
    let mut f = Fixture::new();
    for (lhs, rhs) in [
        ("x + x", "2*x"),
        ("x - x", "0"),
        ("x * x", "x^2"),
        ("x / x", "1"),
        ("x^0", "1"),
        ("x^1", "x"),
        ("0 * x", "0"),
        ("1 * x", "x"),
        ("x + 0", "x"),
        ("(x^2)^3", "x^6"),
        ("x^2 * x^3", "x^5"),
        ("2 * 3 * x", "6*x"),
        ("x + y - x", "y"),
        ("y + x", "x + y"),
        ("x*y - y*x", "0"),
        ("(x*y)^2", "x^2*y^2"),
        ("sin(q)^2 + cos(q)^2", "1"),
        ("x*sin(q)^2 + x*cos(q)^2", "x"),
        ("3*x*y*sin(q)^2 + 3*y*x*cos(q)^2 + 1", "3*x*y + 1"),
        ("sqrt(x)^2", "x"),
        ("exp(log(x))", "x"),
        ("sin(0)", "0"),
        ("-(-x)", "x"),
        ("2^3", "8"),
        ("x - 2*x", "-x"),
    ] {
        let (a, b) = (f.expr(lhs), f.expr(rhs));
        assert_eq!(
            a,
            b,
            "{lhs} = {} but expected {rhs} = {}",
            f.show(a),
            f.show(b)
        );
    }
}

#[test]
fn derivative_table() {
    let mut f = Fixture::new();
    let x = Var::Param(0);
    for (e, d) in [
        ("x^2", "2*x"),
        ("x*y", "y"),
        ("sin(x)", "cos(x)"),
        ("cos(x)", "-sin(x)"),
        ("exp(2*x)", "2*exp(2*x)"),
        ("log(x)", "1/x"),
        ("y", "0"),
        ("x^3 + 2*x", "3*x^2 + 2"),
    ] {
        let (e_id, d_id) = (f.expr(e), f.expr(d));
        let got = f.graph.diff(e_id, x);
        assert_eq!(got, d_id, "d/dx {e} = {} but expected {d}", f.show(got));
    }
}

/// SplitMix64 for reproducible random points.
pub(crate) fn random_points(
    seed: u64,
    count: usize,
    dims: usize,
    lo: f64,
    hi: f64,
) -> Vec<Vec<f64>> {
    let mut s = seed;
    let mut next = move || {
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..count)
        .map(|_| (0..dims).map(|_| lo + (hi - lo) * next()).collect())
        .collect()
}

fn slot(vals: &mut Values, v: Var) -> &mut f64 {
    match v {
        Var::Param(i) => &mut vals.params[i as usize],
        Var::Coord(i) => &mut vals.coords[i as usize],
        Var::Vel(i) => &mut vals.vels[i as usize],
        Var::Acc(i) => &mut vals.accs[i as usize],
        Var::State(i) => &mut vals.states[i as usize],
        Var::Input(i) => &mut vals.inputs[i as usize],
        Var::Aux(i) => &mut vals.aux[i as usize],
    }
}

/// Central difference of `e` along symbol `v` at `values`.
pub(crate) fn central_difference(g: &Graph, e: Id, v: Var, values: &Values) -> f64 {
    let h = 1e-6;
    let mut plus = values.clone();
    let mut minus = values.clone();
    *slot(&mut plus, v) += h;
    *slot(&mut minus, v) -= h;
    (g.eval(e, &plus) - g.eval(e, &minus)) / (2.0 * h)
}

#[test]
fn derivatives_match_finite_differences() {
    let mut f = Fixture::new();
    let exprs = [
        "x^2*sin(q)*q'^2 + y*cos(q)^3",
        "exp(x*q)/(1 + y^2) - log(z + q^2)",
        "tan(q/3)*sqrt(x + y) + abs(q - 5)",
        "(x + q')^-2 * (y*q - z)^3",
    ];
    let vars = [
        Var::Param(0),
        Var::Param(1),
        Var::Param(2),
        Var::Coord(0),
        Var::Vel(0),
    ];
    for src in exprs {
        let e = f.expr(src);
        let jac = f.graph.jacobian(&[e], &vars);
        for p in random_points(7, 50, 5, 0.2, 1.5) {
            let values = Values {
                params: p[0..3].to_vec(),
                coords: vec![p[3]],
                vels: vec![p[4]],
                ..Values::default()
            };
            for (k, &v) in vars.iter().enumerate() {
                let exact = f.graph.eval(jac[0][k], &values);
                let fd = central_difference(&f.graph, e, v, &values);
                let scale = 1.0 + exact.abs();
                assert!(
                    (exact - fd).abs() < 1e-6 * scale,
                    "{src} d/d{v:?} at {p:?}: {exact} vs {fd}"
                );
            }
        }
    }
}

#[test]
fn cse_schedule_shares_repeated_subexpressions() {
    let mut f = Fixture::new();
    let a = f.expr("sin(x*y)^2 + sin(x*y)");
    let b = f.expr("sin(x*y)*z");
    let s = schedule(&f.graph, &[a, b]);
    let shared: Vec<String> = s
        .steps
        .iter()
        .filter(|st| st.shared)
        .map(|st| f.show(st.id))
        .collect();
    assert!(shared.contains(&"sin(x*y)".to_string()), "{shared:?}");
    // Children come before parents.
    for (k, st) in s.steps.iter().enumerate() {
        for c in f.graph.children(st.id) {
            if let Some(pos) = s.steps.iter().position(|x| x.id == c) {
                assert!(pos < k);
            }
        }
    }
}

#[test]
fn substitution_rebuilds_canonically() {
    let mut f = Fixture::new();
    let e = f.expr("x*q + y");
    let minus_y = {
        let y = f.graph.var(Var::Param(1));
        f.graph.neg(y)
    };
    let x = f.graph.var(Var::Param(0));
    let qx = f.graph.div(minus_y, x);
    let map = std::collections::HashMap::from([(Var::Coord(0), qx)]);
    let r = f.graph.subst(e, &map);
    assert!(f.graph.is_num(r, 0.0), "{}", f.show(r));
}

/// Past its budget a graph stops growing: new nodes are NaN and the graph says it is exhausted.
#[test]
fn the_node_budget_ends_growth() {
    let mut g = Graph::with_limit(50);
    let q = g.var(Var::Coord(0));
    let mut sum = g.num(0.0);
    for k in 1..200 {
        let c = g.num(k as f64);
        let term = g.mul(&[c, q]);
        let sin = g.call(Func::Sin, term);
        sum = g.add(&[sum, sin]);
    }
    assert!(g.exhausted());
    assert!(
        g.len() <= 50 + 200,
        "only numbers may pass the budget: {}",
        g.len()
    );
    let v = g.eval(
        sum,
        &Values {
            coords: vec![0.3],
            ..Values::default()
        },
    );
    assert!(v.is_nan());
    let mut fresh = Graph::new();
    let q = fresh.var(Var::Coord(0));
    let _ = fresh.call(Func::Sin, q);
    assert!(!fresh.exhausted());
}

/// Non-finite numbers are not folded away (#40): 0·(1/0), (1/0)/(1/0), 0/0 and −1 + 0·(1/0) are
/// NaN as f64 says, while 0·x of a symbol still simplifies to 0.
#[test]
fn non_finite_numbers_survive_simplification() {
    let mut g = Graph::new();
    let (zero, one, m1) = (g.num(0.0), g.num(1.0), g.num(-1.0));
    let inf = g.div(one, zero);
    assert_eq!(g.as_num(inf), Some(f64::INFINITY));
    let nan = g.div(zero, zero);
    assert!(g.as_num(nan).is_some_and(f64::is_nan));
    let zero_inf = g.mul(&[zero, inf]);
    assert!(g.as_num(zero_inf).is_some_and(f64::is_nan));
    let sum = g.add(&[m1, zero_inf]);
    assert!(g.as_num(sum).is_some_and(f64::is_nan));
    let ratio = g.div(inf, inf);
    let scaled = g.mul(&[m1, ratio]);
    assert!(g.as_num(scaled).is_some_and(f64::is_nan));
    let root = g.call(Func::Sqrt, m1);
    assert!(g.eval(root, &Values::default()).is_nan());
    let log0 = g.call(Func::Log, zero);
    assert_eq!(g.as_num(log0), Some(f64::NEG_INFINITY));
    let q = g.var(Var::Coord(0));
    let zq = g.mul(&[zero, q]);
    assert!(g.is_num(zq, 0.0));
}
