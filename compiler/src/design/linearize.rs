//! Linearisation ẋ ≈ A(φ)(x − x_eq) + B(φ)(u − u_eq) about the declared equilibrium.

use std::collections::HashMap;

use crate::ir::{self, Mat};
use crate::mechanics::Dynamics;
use crate::sym::{Id, Values, Var};

/// The operating point.
#[derive(Clone, Debug, PartialEq)]
pub struct Equilibrium {
    /// x_eq.
    pub x: Vec<f64>,
    /// u_eq: the input that holds x_eq (e.g. gravity-compensating torques (4.14)).
    pub u: Vec<f64>,
}

/// A, B, C, D at the equilibrium: numbers at the given parameters, and the symbolic A(φ), B(φ)
/// (entries over parameter symbols) when they can be written out.
#[derive(Clone, Debug)]
pub struct Linearization {
    /// The operating point.
    pub equilibrium: Equilibrium,
    /// Numeric matrices.
    pub a: Mat,
    /// Input matrix.
    pub b: Mat,
    /// Output matrix.
    pub c: Mat,
    /// Feed-through.
    pub d: Mat,
    /// A(φ) in the dynamics' graph.
    pub a_sym: Option<Vec<Vec<Id>>>,
    /// B(φ) in the dynamics' graph.
    pub b_sym: Option<Vec<Vec<Id>>>,
}

/// x_eq from the plant and u_eq solving rhs(x_eq, u) = 0 (rhs is affine in u for every plant
/// the language can express; the least-squares solution is taken).
pub fn equilibrium(plant: &ir::Plant, dynamics: &Dynamics, params: &[f64]) -> Equilibrium {
    let m = plant.inputs.len();
    let x = plant.equilibrium_state();
    let Some(mech) = &dynamics.mechanical else {
        return Equilibrium { x, u: vec![0.0; m] };
    };
    let k = mech.n;
    let values = |u: Vec<f64>| Values {
        params: params.to_vec(),
        coords: x[..k].to_vec(),
        vels: vec![0.0; k],
        inputs: u,
        ..Values::default()
    };
    let at_zero = values(vec![0.0; m]);
    let r0 = dynamics.graph.eval_many(&mech.rhs, &at_zero);
    // rhs is affine in u: its Jacobian in u, by one forward-mode pass per input over rhs's own
    // subgraph (an evaluation per input walked the whole graph each time).
    let inputs: Vec<Var> = (0..m as u32).map(Var::Input).collect();
    let ju = dynamics.graph.eval_jacobian(&mech.rhs, &inputs, &at_zero);
    let bmat = nalgebra::DMatrix::from_fn(k, m, |i, j| ju[i][j]);
    if m == 0 || k == 0 {
        return Equilibrium { x, u: vec![0.0; m] };
    }
    if r0.iter().chain(bmat.iter()).any(|v| !v.is_finite()) {
        // An SVD of non-finite numbers need not terminate; design::sanity reports this.
        return Equilibrium {
            x,
            u: vec![f64::NAN; m],
        };
    }
    let rhs = nalgebra::DVector::from_iterator(k, r0.iter().map(|v| -v));
    let u = super::linalg::svd_solve(&bmat, &rhs, 1e-12)
        .map_or(vec![f64::NAN; m], |v| v.iter().copied().collect());
    Equilibrium { x, u }
}

/// Linearises the plant about its equilibrium at parameters `params`.
pub fn linearize(plant: &ir::Plant, dynamics: &mut Dynamics, params: &[f64]) -> Linearization {
    let eq = equilibrium(plant, dynamics, params);
    let (n, m) = (plant.states.len(), plant.inputs.len());
    let f_diff = dynamics.differentiable_f().cloned();
    let g = &mut dynamics.graph;
    // The operating point as a substitution: states and inputs become numbers.
    let mut at: HashMap<Var, Id> = HashMap::new();
    for (i, &v) in eq.x.iter().enumerate() {
        at.insert(Var::State(i as u32), g.num(v));
    }
    for (j, &v) in eq.u.iter().enumerate() {
        at.insert(Var::Input(j as u32), g.num(v));
    }
    let states: Vec<Var> = (0..n as u32).map(Var::State).collect();
    let inputs: Vec<Var> = (0..m as u32).map(Var::Input).collect();
    let (a_sym, b_sym) = match (f_diff, &dynamics.mechanical) {
        (Some(f), _) => {
            let ja = g.jacobian(&f, &states);
            let jb = g.jacobian(&f, &inputs);
            let a: Vec<Vec<Id>> = ja.iter().map(|r| g.subst_many(r, &at)).collect();
            let b: Vec<Vec<Id>> = jb.iter().map(|r| g.subst_many(r, &at)).collect();
            (Some(a), Some(b))
        }
        (None, Some(mech)) => {
            let (a, b) = mass_matrix_linearization(g, mech, &eq, params);
            let (c, d) = numeric_output(dynamics, &eq, params, n, m);
            return Linearization {
                equilibrium: eq,
                a,
                b,
                c,
                d,
                a_sym: None,
                b_sym: None,
            };
        }
        _ => (None, None),
    };
    let values = Values {
        params: params.to_vec(),
        ..Values::default()
    };
    let num = |g: &crate::sym::Graph, rows: &Option<Vec<Vec<Id>>>| -> Mat {
        rows.as_ref().map_or(Vec::new(), |r| {
            r.iter().map(|row| g.eval_many(row, &values)).collect()
        })
    };
    let a = num(&dynamics.graph, &a_sym);
    let b = num(&dynamics.graph, &b_sym);
    let (c, d) = numeric_output(dynamics, &eq, params, n, m);
    Linearization {
        equilibrium: eq,
        a,
        b,
        c,
        d,
        a_sym,
        b_sym,
    }
}

/// The linearisation of M(q) q̈ = rhs where f is not explicit: q̈ = M⁻¹ rhs and rhs = 0 at the
/// equilibrium, so ∂q̈/∂z = M⁻¹ ∂rhs/∂z, with ∂rhs/∂z by forward-mode evaluation at the
/// equilibrium (no symbolic Jacobian, so no A(φ), B(φ)): A and B.
fn mass_matrix_linearization(
    g: &crate::sym::Graph,
    mech: &crate::mechanics::Mechanical,
    eq: &Equilibrium,
    params: &[f64],
) -> (Mat, Mat) {
    let (n, m) = (eq.x.len(), eq.u.len());
    let inputs: Vec<Var> = (0..m as u32).map(Var::Input).collect();
    let k = mech.n;
    let values = Values {
        params: params.to_vec(),
        coords: eq.x[..k].to_vec(),
        vels: vec![0.0; k],
        inputs: eq.u.clone(),
        ..Values::default()
    };
    let z: Vec<Var> = (0..k as u32)
        .map(Var::Coord)
        .chain((0..k as u32).map(Var::Vel))
        .collect();
    let jr = g.eval_jacobian(&mech.rhs, &z, &values);
    let ju = g.eval_jacobian(&mech.rhs, &inputs, &values);
    let flat: Vec<Id> = mech.mass.iter().flatten().copied().collect();
    let mv = g.eval_many(&flat, &values);
    let dm =
        |rows: &Vec<Vec<f64>>, cols: usize| nalgebra::DMatrix::from_fn(k, cols, |i, j| rows[i][j]);
    let minv = nalgebra::DMatrix::from_fn(k, k, |i, j| mv[i * k + j])
        .try_inverse()
        .unwrap_or_else(|| nalgebra::DMatrix::from_element(k, k, f64::NAN));
    let lower_a = &minv * dm(&jr, n);
    let lower_b = &minv * dm(&ju, m);
    let mut a = vec![vec![0.0; n]; n];
    let mut b = vec![vec![0.0; m]; n];
    for i in 0..k {
        a[i][k + i] = 1.0;
        for j in 0..n {
            a[k + i][j] = lower_a[(i, j)];
        }
        for j in 0..m {
            b[k + i][j] = lower_b[(i, j)];
        }
    }
    (a, b)
}

fn numeric_output(
    dynamics: &mut Dynamics,
    eq: &Equilibrium,
    params: &[f64],
    n: usize,
    m: usize,
) -> (Mat, Mat) {
    let g = &mut dynamics.graph;
    let states: Vec<Var> = (0..n as u32).map(Var::State).collect();
    let inputs: Vec<Var> = (0..m as u32).map(Var::Input).collect();
    let jc = g.jacobian(&dynamics.h, &states);
    let jd = g.jacobian(&dynamics.h, &inputs);
    let values = Values {
        params: params.to_vec(),
        states: eq.x.clone(),
        inputs: eq.u.clone(),
        ..Values::default()
    };
    let ev = |rows: &[Vec<Id>]| -> Mat { rows.iter().map(|r| g.eval_many(r, &values)).collect() };
    (ev(&jc), ev(&jd))
}

/// Numerical rank by SVD with a tolerance relative to the largest singular value.
/// A matrix with a non-finite entry has rank 0 (its SVD need not terminate).
pub fn rank(m: &nalgebra::DMatrix<f64>) -> usize {
    let Some(sv) = super::linalg::singular_values(m) else {
        return 0;
    };
    let max = sv.iter().fold(0.0f64, |a, &x| a.max(x));
    let tol = max * 1e-10 * (m.nrows().max(m.ncols()) as f64);
    sv.iter().filter(|&&s| s > tol).count()
}
