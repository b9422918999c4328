//! The offline design of a controller block, computed by the runtime's own routines (the same
//! numerics the controller runs at events).

use ic_runtime::dense::Mat;
use ic_runtime::design::{design, luenberger_discrete, observer_gain, HoldSpec, Problem};
use ic_runtime::expm::zoh;
use serde_json::{json, Value};

use super::{linearize, Linearization};
use crate::derive::Derived;
use crate::ir::{self, EstimatorKind, Hold, HoldCost, Law};

/// Capacity of the dense matrices of a small offline design (a rotary pendulum's, with room
/// for the Hamiltonian of 8 states): designs that fit run on the stack of the calling thread.
pub const CAPACITY: usize = 16;
/// The largest capacity an offline design may need ([`capacity`]); designs above
/// [`CAPACITY`] run on a thread of their own with a stack sized for the larger matrices. A
/// generated crate sizes its own matrices per model; this bounds what icc designs at build time.
pub const MAX_CAPACITY: usize = 128;

// Every design matrix's eigenvalues have the fallback routine behind them.
const _: () = assert!(crate::linalg::FALLBACK_ORDER >= MAX_CAPACITY);

/// The parameter values `c` is designed at: its own (set and overrides applied), or, with a
/// `design_model`, that plant's values in the same parameter set.
pub fn design_params(model: &ir::Model, c: &ir::Controller) -> Vec<f64> {
    if c.design_plant == c.plant {
        c.params.clone()
    } else {
        model.plants[c.design_plant].param_values(c.param_set.as_deref())
    }
}

/// Hold states n_h of `c`'s law (the system-matched hold and CC hold the n plant states).
pub fn hold_states(model: &ir::Model, c: &ir::Controller) -> usize {
    let plant = &model.plants[c.design_plant];
    let n = design_states(model, c);
    c.law.hold().map_or(n, |h| h.states(plant.inputs.len(), n))
}

/// The states of `c`'s design system: the design plant's and one integrator per integrated
/// output.
pub fn design_states(model: &ir::Model, c: &ir::Controller) -> usize {
    model.plants[c.design_plant].states.len() + c.integral.outputs.len()
}

/// The LQR state weight of `c`'s design system: Q_c, then the integrators' weights on the
/// diagonal.
pub fn design_weight(c: &ir::Controller) -> ir::Mat {
    let (n, ni) = (c.lqr_q.len(), c.integral.outputs.len());
    (0..n + ni)
        .map(|i| {
            (0..n + ni)
                .map(
                    |j| match (c.lqr_q.get(i), c.integral.outputs.get(i.wrapping_sub(n))) {
                        (Some(row), _) => row.get(j).copied().unwrap_or(0.0),
                        (None, Some(&(_, w))) if i == j => w,
                        _ => 0.0,
                    },
                )
                .collect()
        })
        .collect()
}

/// The matrix capacity `c`'s design routines need: the Hamiltonian (2n), the hold and
/// predictor blocks (n + n_h), the ZOH exponential (n + m), the outputs, and for a tapping hold
/// with the full cost (3.41) the Van Loan gramian (2(n + n_h)).
pub fn capacity(model: &ir::Model, c: &ir::Controller) -> usize {
    let plant = &model.plants[c.design_plant];
    let (n, m, nh) = (
        design_states(model, c),
        plant.inputs.len(),
        hold_states(model, c),
    );
    let full_tapping = c.law.hold().is_some_and(ir::Hold::needs_gramian);
    (2 * n)
        .max(n + nh)
        .max(n + m)
        .max(model.plant_of(c).outputs.len())
        .max(if full_tapping { 2 * (n + nh) } else { 0 })
}

/// The numbers of one controller's design.
#[derive(Clone, Debug)]
pub struct Offline {
    /// State names.
    pub states: Vec<String>,
    /// The linear design model.
    pub a: ir::Mat,
    /// Input matrix.
    pub b: ir::Mat,
    /// Output matrix.
    pub c: ir::Mat,
    /// State feedback gain k (m × n).
    pub k: ir::Mat,
    /// Riccati solution P.
    pub p: ir::Mat,
    /// Steady state per output reference (n × p) and input (m × p).
    pub x_ss: ir::Mat,
    /// Steady-state input.
    pub u_ss: ir::Mat,
    /// Input at the equilibrium (gravity compensation for chains).
    pub u_eq: Vec<f64>,
    /// The operating point's state, about which the law works in deviations.
    pub x_eq: Vec<f64>,
    /// The outputs there: the reference that regulates to the operating point.
    pub y_eq: Vec<f64>,
    /// Observer (Luenberger) or steady-state Kalman gain, when the controller has a linear estimator.
    pub l: Option<ir::Mat>,
    /// Hold matrix, gain and output (u = −hold_out x_h).
    pub a_h: ir::Mat,
    /// Hold gain.
    pub k_h: ir::Mat,
    /// Hold output.
    pub hold_out: ir::Mat,
    /// Predictor blocks of E = e^{A_ph t_d}.
    pub e_pp: ir::Mat,
    /// Predictor hold block.
    pub e_ph: ir::Mat,
    /// Closed-loop poles of A − Bk (re, im).
    pub poles: Vec<(f64, f64)>,
    /// The design discretised as the controller runs it: the generated `new()` starts from
    /// these constants, so a fixed design is computed here, in f64, not on the target.
    pub discrete: DiscreteDesign,
    /// A Luenberger observer or linear Kalman filter discretised as the controller runs it (the
    /// generated `OBSERVER_*` constants), when the controller has one.
    pub observer: Option<Observer>,
}

/// A linear estimator's discrete matrices: the model is fixed, so they are computed here, in
/// f64, by the runtime's own routines, and the generated `new()` only copies them.
#[derive(Clone, Debug)]
pub enum Observer {
    /// x̂⁺ = Φ_o x̂ + Γ_u u + Γ_y y ([`ic_runtime::design::luenberger_discrete`]).
    Luenberger {
        /// Φ_o = e^{(A−LC)h}.
        phi: ir::Mat,
        /// Input gain Γ_u.
        gamma_u: ir::Mat,
        /// Output gain Γ_y.
        gamma_y: ir::Mat,
    },
    /// The Kalman filter's ZOH model (Φ, Γ) (3.16)–(3.17).
    Kalman {
        /// Φ = e^{Ah}.
        phi: ir::Mat,
        /// Γ = ∫₀ʰ e^{As} ds B.
        gamma: ir::Mat,
    },
}

/// The discretised design of [`ic_runtime::redesign::Discrete`], in the order of
/// [`DiscreteDesign::FIELDS`].
#[derive(Clone, Debug)]
pub struct DiscreteDesign(pub Vec<ir::Mat>);

impl DiscreteDesign {
    /// The matrices' names (the runtime's `Matrices` fields) and what they are.
    pub const FIELDS: [(&'static str, &'static str); 12] = [
        ("k", "state feedback gain k"),
        ("phi", "Φ = e^{Ah}"),
        ("gamma", "Γ = ∫₀ʰ e^{As} ds B"),
        ("phi_c", "Φ − Γk"),
        ("phi_h", "hold dynamics per sample"),
        ("k_h", "hold gain K_h"),
        ("hold_out", "hold output (u = −hold_out·x_h)"),
        ("e_pp", "discrete predictor over the delay, state block"),
        ("e_ph", "discrete predictor, hold block"),
        ("x_ss", "steady state per reference"),
        ("u_ss", "steady-state input per reference"),
        ("p", "Riccati solution (the warm start of a redesign)"),
    ];

    fn new<const S: usize>(d: &ic_runtime::redesign::Discrete<S>) -> DiscreteDesign {
        DiscreteDesign(
            [
                &d.k,
                &d.phi,
                &d.gamma,
                &d.phi_c,
                &d.phi_h,
                &d.k_h,
                &d.hold_out,
                &d.e_pp,
                &d.e_ph,
                &d.x_ss,
                &d.u_ss,
                &d.p,
            ]
            .into_iter()
            .map(from_mat)
            .collect(),
        )
    }
}

/// Samples of `c`'s loop delay t_d and of its sampling delay Δs (intermittent laws only).
pub fn delay_samples(c: &ir::Controller) -> (usize, usize) {
    let steps = |t: f64| (t / c.sample).round() as usize;
    let sampling = match &c.law {
        Law::Intermittent { trigger, .. } => steps(trigger.sampling_delay),
        Law::Continuous => 0,
    };
    (steps(c.delay), sampling)
}

/// Samples of `c`'s minimum open-loop interval Δmin, at least one (intermittent laws; 1 for a
/// continuous one, which has no trigger).
pub fn min_steps(c: &ir::Controller) -> u32 {
    match &c.law {
        Law::Intermittent { trigger, .. } => {
            ((trigger.min_interval / c.sample).round() as u32).max(1)
        }
        Law::Continuous => 1,
    }
}

fn to_mat<const S: usize>(m: &ir::Mat) -> Result<Mat<S>, String> {
    let cols = m.first().map_or(0, Vec::len);
    Mat::<S>::from_fn(m.len(), cols, |i, j| m[i][j]).map_err(|e| format!("{e}"))
}

fn from_mat<const S: usize>(m: &Mat<S>) -> ir::Mat {
    (0..m.rows())
        .map(|i| (0..m.cols()).map(|j| m.at(i, j)).collect())
        .collect()
}

fn err(what: &str) -> impl Fn(ic_runtime::Error) -> String + '_ {
    move |e| format!("{what}: {e}")
}

/// Designs `controller` at its design parameters.
pub fn offline(model: &Derived, controller: &ir::Controller) -> Result<Offline, String> {
    let plant = &model.plants[controller.design_plant];
    let mut dynamics = model.graph_of(controller.design_plant);
    let lin = linearize(plant, &mut dynamics, &design_params(model, controller));
    offline_at(model, controller, &lin)
}

/// Designs `controller` on `lin`, the linearisation of its design plant at its design
/// parameters, with the smallest capacity that holds it.
pub fn offline_at(
    model: &ir::Model,
    controller: &ir::Controller,
    lin: &Linearization,
) -> Result<Offline, String> {
    let need = capacity(model, controller);
    if need <= CAPACITY {
        return design_with::<CAPACITY>(model, controller, lin);
    }
    if need > MAX_CAPACITY {
        return Err(format!(
            "the design needs matrices of {need} rows, more than icc's offline design holds ({MAX_CAPACITY}, `icc::design::MAX_CAPACITY`)"
        ));
    }
    // The routines' temporaries are matrices of the full capacity, on the stack (up to 128²
    // doubles, 128 KiB, each): they get a stack of their own.
    let (stack, run): (usize, fn(&_, &_, &_) -> _) = if need <= 48 {
        (64 << 20, design_with::<48>)
    } else {
        (256 << 20, design_with::<MAX_CAPACITY>)
    };
    std::thread::scope(|scope| {
        std::thread::Builder::new()
            .stack_size(stack)
            .spawn_scoped(scope, || run(model, controller, lin))
            .map_err(|e| format!("cannot start the design thread: {e}"))?
            .join()
            .unwrap_or_else(|_| Err("internal error: the offline design panicked".into()))
    })
}

fn design_with<const S: usize>(
    model: &ir::Model,
    controller: &ir::Controller,
    lin: &Linearization,
) -> Result<Offline, String> {
    let plant = &model.plants[controller.design_plant];
    let (a, b, c) = (
        to_mat::<S>(&lin.a)?,
        to_mat::<S>(&lin.b)?,
        to_mat::<S>(&lin.c)?,
    );
    let hold = hold_spec(&controller.law);
    let integrated: Vec<usize> = controller.integral.outputs.iter().map(|i| i.0).collect();
    let (da, db, dc) = ic_runtime::design::with_integrators(&a, &b, &c, &integrated)
        .map_err(err("the integral action"))?;
    let problem = Problem {
        a: da,
        b: db,
        c: dc,
        q: to_mat(&design_weight(controller))?,
        r: to_mat(&controller.lqr_r)?,
        hold,
        delay: controller.delay,
        integrators: integrated.len(),
    };
    let d = design(&problem, None).map_err(err("the design failed"))?;
    let (e_pp, e_ph) = d.e_blocks(&problem).map_err(err("predictor"))?;
    // As the runtime's `Law::designed` discretises it: the predictor spans t_d + Δs; a
    // continuous law's runs the closed loop (the system-matched form).
    let (delay, sampling) = delay_samples(controller);
    let discrete = ic_runtime::redesign::Discrete::from_design(
        &d,
        &problem.a,
        &problem.b,
        controller.sample,
        delay + sampling,
        matches!(hold, HoldSpec::SystemMatched),
    )
    .map_err(err("the discretisation failed"))?;
    let (l, observer) = linear_estimator::<S>(controller, &a, &b, &c)?.unzip();
    let n = problem.a.rows();
    let closed = nalgebra::DMatrix::from_fn(n, n, |i, j| {
        problem.a.at(i, j)
            - (0..plant.inputs.len())
                .map(|k| problem.b.at(i, k) * d.lqr.k.at(k, j))
                .sum::<f64>()
    });
    let poles = crate::linalg::eigenvalues(&closed)
        .ok_or("the closed-loop poles could not be computed (the loop matrix is not finite, or its eigenvalue iteration did not converge)")?;
    let integrators = controller.integral.outputs.iter();
    Ok(Offline {
        states: (plant.states.iter().cloned())
            .chain(integrators.map(|&(o, _)| format!("∫{}", plant.outputs[o])))
            .collect(),
        a: lin.a.clone(),
        b: lin.b.clone(),
        c: lin.c.clone(),
        k: from_mat(&d.lqr.k),
        p: from_mat(&d.lqr.p),
        x_ss: from_mat(&d.x_ss),
        u_ss: from_mat(&d.u_ss),
        u_eq: lin.equilibrium.u.clone(),
        x_eq: lin.equilibrium.x.clone(),
        y_eq: lin.equilibrium.y.clone(),
        l,
        a_h: from_mat(&d.a_h),
        k_h: from_mat(&d.k_h),
        hold_out: from_mat(&d.hold_out),
        e_pp: from_mat(&e_pp),
        e_ph: from_mat(&e_ph),
        poles,
        discrete: DiscreteDesign::new(&discrete),
        observer,
    })
}

/// The runtime's specification of the controller's hold (a continuous law's predictor uses
/// the system-matched form).
pub fn hold_spec(law: &Law) -> HoldSpec {
    match law {
        Law::Continuous => HoldSpec::SystemMatched,
        Law::Intermittent {
            hold: Hold::SystemMatched,
            ..
        } => HoldSpec::SystemMatched,
        Law::Intermittent {
            hold:
                Hold::Tapping {
                    p,
                    n,
                    horizon,
                    cost,
                },
            ..
        } => HoldSpec::Tapping {
            pole: *p,
            n: *n,
            horizon: *horizon,
            full: *cost == HoldCost::Full,
        },
    }
}

/// A Luenberger observer's or a Kalman filter's gain on (A, B, C), and its discrete matrices as
/// [`ic_runtime::adaptive::Estimator::luenberger`] and `::kalman` compute them at run time (the
/// gain and the ZOH model computed once for both), if the controller has a linear estimator.
fn linear_estimator<const S: usize>(
    controller: &ir::Controller,
    a: &Mat<S>,
    b: &Mat<S>,
    c: &Mat<S>,
) -> Result<Option<(ir::Mat, Observer)>, String> {
    let Some(est) = controller.estimator.as_ref() else {
        return Ok(None);
    };
    let (q, r, h) = (to_mat(&est.q)?, to_mat(&est.r)?, controller.sample);
    Ok(Some(match est.kind {
        EstimatorKind::Luenberger => {
            let l = observer_gain(a, c, &q, &r).map_err(err("the observer design failed"))?;
            let [phi, gamma_u, gamma_y] = luenberger_discrete(a, b, c, &l, h)
                .map_err(err("the observer's discretisation"))?;
            let observer = Observer::Luenberger {
                phi: from_mat(&phi),
                gamma_u: from_mat(&gamma_u),
                gamma_y: from_mat(&gamma_y),
            };
            (from_mat(&l), observer)
        }
        EstimatorKind::Kalman => {
            let (phi, gamma) = zoh(a, b, h).map_err(err("discretisation"))?;
            let gain = kalman_gain(&phi, c, &q, &r)?;
            let observer = Observer::Kalman {
                phi: from_mat(&phi),
                gamma: from_mat(&gamma),
            };
            (gain, observer)
        }
        EstimatorKind::Ekf | EstimatorKind::Ukf { .. } => return Ok(None),
    }))
}

/// The steady-state gain of the discrete Kalman filter (3.18)–(3.22) on the ZOH model: the
/// predicted covariance P⁻ is the stabilising solution of the filter's discrete Riccati equation,
/// P⁻ = Φ P⁻ Φᵀ − Φ P⁻ Cᵀ (C P⁻ Cᵀ + R)⁻¹ C P⁻ Φᵀ + Q, i.e. [`ic_runtime::care::dare`] on the
/// dual pair (Φᵀ, Cᵀ); the a-posteriori gain is K = P⁻ Cᵀ (C P⁻ Cᵀ + R)⁻¹.
fn kalman_gain<const S: usize>(
    phi: &Mat<S>,
    c: &Mat<S>,
    q: &Mat<S>,
    r: &Mat<S>,
) -> Result<ir::Mat, String> {
    let p = ic_runtime::care::dare(&phi.transpose(), &c.transpose(), q, r).map_err(|e| {
        format!(
            "the Kalman filter's discrete Riccati equation has no stabilising solution ({e}): the pair (A, C) is probably not detectable — an unstable mode the outputs cannot see"
        )
    })?;
    let gain = c
        .mul(&p)
        .and_then(|cp| cp.mul(&c.transpose())?.add(r)?.solve(&cp))
        .map(|k| k.transpose())
        .map_err(err("Kalman gain"))?;
    Ok(from_mat(&gain))
}

impl Offline {
    /// The JSON contract of `icc design --json`.
    pub fn json(&self, controller: &ir::Controller) -> Value {
        json!({
            "controller": controller.name,
            "states": self.states,
            "A": self.a, "B": self.b, "C": self.c,
            "k": self.k,
            "P": self.p,
            "x_ss": self.x_ss,
            "u_ss": self.u_ss,
            "u_eq": self.u_eq,
            "x_eq": self.x_eq,
            "y_eq": self.y_eq,
            "L": self.l,
            "A_h": self.a_h,
            "K_h": self.k_h,
            "hold_output": self.hold_out,
            "E_pp": self.e_pp,
            "E_ph": self.e_ph,
            "poles": self.poles.iter().map(|(r, i)| [r, i]).collect::<Vec<_>>(),
        })
    }

    /// The human format.
    pub fn text(&self, controller: &ir::Controller) -> String {
        let mut s = format!(
            "controller {} — states {}\noperating point: x_eq = {:?}, u_eq = {:?}, y_eq = {:?}\n",
            controller.name,
            self.states.join(", "),
            self.x_eq,
            self.u_eq,
            self.y_eq
        );
        let mut mat = |name: &str, m: &ir::Mat| {
            s.push_str(&format!("{name}:\n"));
            for row in m {
                let cells: Vec<String> = row.iter().map(|v| format!("{v:>12.6}")).collect();
                s.push_str(&format!("  [{}]\n", cells.join(" ")));
            }
        };
        mat("k", &self.k);
        mat("x_ss", &self.x_ss);
        mat("u_ss", &self.u_ss);
        if let Some(l) = &self.l {
            mat("L", l);
        }
        mat("A_h", &self.a_h);
        mat("K_h", &self.k_h);
        mat("E_pp", &self.e_pp);
        mat("E_ph", &self.e_ph);
        let poles: Vec<String> = self
            .poles
            .iter()
            .map(|(r, i)| {
                if *i == 0.0 {
                    format!("{r:.4}")
                } else {
                    format!("{r:.4}{i:+.4}i")
                }
            })
            .collect();
        s.push_str(&format!("closed-loop poles: {}\n", poles.join(", ")));
        s
    }
}
