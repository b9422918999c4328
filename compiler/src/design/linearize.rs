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
    /// y_eq = h(x_eq, u_eq).
    pub y: Vec<f64>,
    /// The largest entry of the residual f(x_eq, u_eq) (rhs for a mechanical plant) relative to
    /// the size of its terms: zero at an equilibrium, up to rounding ([`EQUILIBRIUM_TOLERANCE`]).
    pub residual: f64,
    /// The residual's largest entry: the state whose derivative (the coordinate whose
    /// generalised force) the inputs cannot cancel.
    pub worst: usize,
    /// Whether the trim's solution is unique: the Jacobian of the residual in the unknowns
    /// (the inputs, and a state-space plant's undeclared states) has full column rank. Inputs
    /// that share a column (redundant actuators) take the least-norm split.
    pub unique: bool,
}

/// How far from zero the relative residual of an operating point may be ([`Equilibrium`]):
/// `icc check` refuses a declared equilibrium that the inputs cannot hold beyond it.
pub const EQUILIBRIUM_TOLERANCE: f64 = 1e-8;

/// Newton steps of the trim at most, from each start.
const TRIM_STEPS: usize = 30;

/// The operating point at `params`: x_eq as declared, and the trim — u_eq (and a state-space
/// plant's undeclared states) solving f(x_eq, u_eq) = 0, or rhs(q_eq, 0, u_eq) = 0 for a
/// mechanical plant — by Newton's method with least-squares steps (exact in one step where the
/// equations are linear in the unknowns, as they are in the inputs for every mechanical plant
/// the language writes), from u = 0 and, if that fails (a Jacobian singular at zero, as for a
/// force quadratic in a current), from u = ±1.
pub fn equilibrium(plant: &ir::Plant, dynamics: &Dynamics, params: &[f64]) -> Equilibrium {
    let trim = Trim::new(plant, dynamics, params);
    let m = plant.inputs.len();
    let mut best: Option<(Vec<f64>, Vec<f64>, f64)> = None;
    for u0 in [0.0, 1.0, -1.0] {
        let Some((x, u)) = trim.solve(vec![u0; m]) else {
            continue;
        };
        let res = trim.relative(&x, &u);
        if best.as_ref().is_none_or(|b| res < b.2) {
            best = Some((x, u, res));
        }
        if res <= EQUILIBRIUM_TOLERANCE {
            break;
        }
    }
    let (x, u, residual) =
        best.unwrap_or((trim.declared.clone(), vec![f64::NAN; m], f64::INFINITY));
    let (r, jac) = trim.at(&x, &u);
    let worst = r
        .iter()
        .enumerate()
        .fold(
            (0, 0.0f64),
            |a, (i, e)| if e.abs() > a.1 { (i, e.abs()) } else { a },
        )
        .0;
    let y = dynamics.graph.eval_many(&dynamics.h, &trim.values(&x, &u));
    Equilibrium {
        x,
        u,
        y,
        residual,
        // A mechanical plant's residual is per coordinate: the state is its velocity.
        worst: trim.k + worst,
        unique: trim.vars.is_empty() || jac.as_ref().is_some_and(|j| rank(j) == trim.vars.len()),
    }
}

/// The trim's equations: the residual's roots in the plant's graph and the unknowns.
struct Trim<'a> {
    dynamics: &'a Dynamics,
    params: &'a [f64],
    declared: Vec<f64>,
    roots: Vec<Id>,
    /// What each root must equal: 0 for f, the declared value for a fixed output.
    targets: Vec<f64>,
    vars: Vec<Var>,
    /// The declared states the residual depends on (coordinates of a mechanical plant), with
    /// their values: their terms are part of what the inputs balance.
    fixed: Vec<(Var, f64)>,
    /// Coordinates of a mechanical plant (0 otherwise).
    k: usize,
}

impl<'a> Trim<'a> {
    fn new(plant: &ir::Plant, dynamics: &'a Dynamics, params: &'a [f64]) -> Self {
        let (n, m) = (plant.states.len(), plant.inputs.len());
        let trimmed = plant.trimmed_states();
        let inputs = (0..m as u32).map(Var::Input);
        // A state-space plant's fixed outputs add h_o(x, u) = value to f(x, u) = 0.
        let held_outputs = plant.outputs_fixed().to_vec();
        let (roots, vars): (Vec<Id>, Vec<Var>) = match (&dynamics.mechanical, &dynamics.f) {
            (Some(mech), _) => (mech.rhs.clone(), inputs.collect()),
            (None, Some(f)) => (
                (f.iter().copied())
                    .chain(
                        held_outputs
                            .iter()
                            .filter_map(|&(o, _)| dynamics.h.get(o).copied()),
                    )
                    .collect(),
                (0..n as u32)
                    .filter(|&i| trimmed[i as usize])
                    .map(Var::State)
                    .chain(inputs)
                    .collect(),
            ),
            (None, None) => (Vec::new(), Vec::new()),
        };
        let declared = plant.equilibrium_state();
        let k = dynamics.mechanical.as_ref().map_or(0, |m| m.n);
        let fixed = match &dynamics.mechanical {
            Some(_) => (0..k)
                .map(|i| (Var::Coord(i as u32), declared[i]))
                .collect(),
            None => (0..n)
                .filter(|&i| !trimmed[i])
                .map(|i| (Var::State(i as u32), declared[i]))
                .collect(),
        };
        let mut targets = vec![0.0; roots.len()];
        for (t, &(_, v)) in targets.iter_mut().rev().zip(held_outputs.iter().rev()) {
            *t = v;
        }
        Trim {
            dynamics,
            params,
            declared,
            roots,
            targets,
            vars,
            fixed,
            k,
        }
    }

    fn values(&self, x: &[f64], u: &[f64]) -> Values {
        Values {
            params: self.params.to_vec(),
            coords: x[..self.k].to_vec(),
            vels: x[self.k..2 * self.k].to_vec(),
            states: x.to_vec(),
            inputs: u.to_vec(),
            ..Values::default()
        }
    }

    /// The residual and its Jacobian in the unknowns at (x, u); no Jacobian where a number is
    /// not finite (an SVD of it need not terminate).
    fn at(&self, x: &[f64], u: &[f64]) -> (Vec<f64>, Option<nalgebra::DMatrix<f64>>) {
        let g = &self.dynamics.graph;
        let v = self.values(x, u);
        let r = self.residual(&v);
        let j = g.eval_jacobian(&self.roots, &self.vars, &v);
        let finite = r.iter().chain(j.iter().flatten()).all(|e| e.is_finite());
        let jm = nalgebra::DMatrix::from_fn(r.len(), self.vars.len(), |a, b| j[a][b]);
        (r, finite.then_some(jm))
    }

    /// The roots' values less their targets.
    fn residual(&self, v: &Values) -> Vec<f64> {
        let r = self.dynamics.graph.eval_many(&self.roots, v);
        r.iter().zip(&self.targets).map(|(r, t)| r - t).collect()
    }

    fn unknowns(&self, x: &[f64], u: &[f64]) -> Vec<f64> {
        self.vars
            .iter()
            .map(|v| match *v {
                Var::State(i) => x[i as usize],
                Var::Input(i) => u[i as usize],
                _ => 0.0,
            })
            .collect()
    }

    /// Newton from the declared state and `u`; `None` where a number is not finite.
    fn solve(&self, mut u: Vec<f64>) -> Option<(Vec<f64>, Vec<f64>)> {
        let mut x = self.declared.clone();
        for _ in 0..TRIM_STEPS {
            let (r, jac) = self.at(&x, &u);
            let jac = jac?;
            if self.relative_at(&x, &u, &r, &jac) <= 16.0 * f64::EPSILON {
                break;
            }
            let rhs = nalgebra::DVector::from_iterator(r.len(), r.iter().map(|e| -e));
            let step = crate::linalg::svd_solve(&jac, &rhs, 1e-12)?;
            if step.iter().all(|d| *d == 0.0) {
                break;
            }
            for (var, d) in self.vars.iter().zip(step.iter()) {
                match *var {
                    Var::State(i) => x[i as usize] += d,
                    Var::Input(i) => u[i as usize] += d,
                    _ => {}
                }
            }
        }
        Some((x, u))
    }

    /// The residual's largest entry relative to the size of the terms it balances: ‖r‖∞ over
    /// ‖|r(z = 0)| + |J|·|z| + |∂r/∂x_d|·|x_d|‖∞ for the unknowns z and the declared states
    /// x_d (a term such as m g l sin(q) is of the size of its slope times q, where sin(π)
    /// leaves a rounding residue), so zero at an equilibrium up to rounding, about one where
    /// nothing cancels, and zero for a residual of exact zeros.
    fn relative(&self, x: &[f64], u: &[f64]) -> f64 {
        match self.at(x, u) {
            (r, Some(jac)) => self.relative_at(x, u, &r, &jac),
            (_, None) => f64::INFINITY,
        }
    }

    /// [`Trim::relative`] with the residual `r` and its Jacobian `jac` at (x, u) already
    /// evaluated.
    fn relative_at(&self, x: &[f64], u: &[f64], r: &[f64], jac: &nalgebra::DMatrix<f64>) -> f64 {
        let z = self.unknowns(x, u);
        let (mut x0, mut u0) = (x.to_vec(), u.to_vec());
        for v in &self.vars {
            match *v {
                Var::State(i) => x0[i as usize] = 0.0,
                Var::Input(i) => u0[i as usize] = 0.0,
                _ => {}
            }
        }
        let g = &self.dynamics.graph;
        let r0 = self.residual(&self.values(&x0, &u0));
        let vars: Vec<Var> = self.fixed.iter().map(|f| f.0).collect();
        let jd = g.eval_jacobian(&self.roots, &vars, &self.values(x, u));
        let scale = (0..r.len())
            .map(|i| {
                let unknowns: f64 = (0..z.len()).map(|c| (jac[(i, c)] * z[c]).abs()).sum();
                let declared: f64 = (self.fixed.iter().zip(&jd[i]))
                    .map(|((_, v), d)| (v * d).abs())
                    .sum();
                r0[i].abs() + unknowns + declared
            })
            .fold(0.0f64, f64::max);
        let top = r.iter().fold(0.0f64, |a, e| a.max(e.abs()));
        if top == 0.0 {
            0.0
        } else {
            top / scale.max(f64::MIN_POSITIVE)
        }
    }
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

impl Linearization {
    /// The eigenvalues of A as (re, im), `None` where they cannot be computed.
    pub fn eigenvalues(&self) -> Option<Vec<(f64, f64)>> {
        crate::linalg::eigenvalues(&dense(&self.a, self.a.len()))
    }

    /// The rank of the controllability matrix [B, AB, …, Aⁿ⁻¹B].
    pub fn controllable_rank(&self) -> usize {
        let n = self.a.len();
        let (a, b) = (
            dense(&self.a, n),
            dense(&self.b, self.b.first().map_or(0, Vec::len)),
        );
        let m = b.ncols();
        let mut ctrb = nalgebra::DMatrix::zeros(n, n * m);
        let mut ab = b;
        for k in 0..n {
            ctrb.view_mut((0, k * m), (n, m)).copy_from(&ab);
            ab = &a * ab;
        }
        rank(&ctrb)
    }

    /// The rank of the observability matrix [C; CA; …; CAⁿ⁻¹].
    pub fn observable_rank(&self) -> usize {
        let n = self.a.len();
        let (a, c) = (dense(&self.a, n), dense(&self.c, n));
        let p = c.nrows();
        let mut obsv = nalgebra::DMatrix::zeros(n * p, n);
        let mut ca = c;
        for k in 0..n {
            obsv.view_mut((k * p, 0), (p, n)).copy_from(&ca);
            ca *= &a;
        }
        rank(&obsv)
    }
}

/// `m` (rows as given, `cols` columns) as a dense matrix.
fn dense(m: &ir::Mat, cols: usize) -> nalgebra::DMatrix<f64> {
    nalgebra::DMatrix::from_fn(m.len(), cols, |i, j| m[i][j])
}

thread_local! {
    static LINEARIZATIONS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// How many linearisations [`linearize`] has made on this thread: the design stage makes one
/// per plant and operating point it checks, and shares it with the controllers designed at
/// that point; a test counts them per command.
pub fn linearizations() -> usize {
    LINEARIZATIONS.with(std::cell::Cell::get)
}

/// Linearises the plant about its equilibrium at parameters `params`.
pub fn linearize(plant: &ir::Plant, dynamics: &mut Dynamics, params: &[f64]) -> Linearization {
    LINEARIZATIONS.with(|n| n.set(n.get() + 1));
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
    let Some(sv) = crate::linalg::singular_values(m) else {
        return 0;
    };
    let max = sv.iter().fold(0.0f64, |a, &x| a.max(x));
    let tol = max * 1e-10 * (m.nrows().max(m.ncols()) as f64);
    sv.iter().filter(|&&s| s > tol).count()
}
