//! The typed model (IR) that `check` produces and every later stage consumes. All numbers are
//! SI (angles in rad, times in s); all names are resolved to indices.

mod chain;
mod law;
mod scenario;

pub use chain::{Chain, Joint, JointKind, Link};
pub use law::{Hold, HoldCost, Law, Limit, LimitOn, Limits};
pub use scenario::{ChangeOp, Noise, ParamChange, Pull, Pulse, Scenario, Signal, Stop, Window};

use std::collections::BTreeMap;

use crate::diag::Span;

/// A dense matrix of numbers, by rows.
pub type Mat = Vec<Vec<f64>>;

/// The most coordinates for which f's Jacobian is derived symbolically (for A(φ), B(φ), f_x,
/// f_u and the estimators' augmented models): its code grows like N² (about 19,000 lines at
/// 12 links, 87,000 at 24). Larger chains still have f by the articulated-body algorithm,
/// and are linearised numerically.
/// (The limit is the language's, so that `check` refuses what `mechanics` cannot derive without
/// importing it.)
pub const MAX_SYMBOLIC_JACOBIAN: usize = 12;

/// Elementary functions of the expression language.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[allow(missing_docs)]
pub enum Func {
    Sin,
    Cos,
    Tan,
    Exp,
    Log,
    Sqrt,
    Abs,
}

impl Func {
    /// The function's name in the language.
    pub fn name(self) -> &'static str {
        match self {
            Func::Sin => "sin",
            Func::Cos => "cos",
            Func::Tan => "tan",
            Func::Exp => "exp",
            Func::Log => "log",
            Func::Sqrt => "sqrt",
            Func::Abs => "abs",
        }
    }

    /// Looks a function up by name.
    pub fn from_name(name: &str) -> Option<Func> {
        Some(match name {
            "sin" => Func::Sin,
            "cos" => Func::Cos,
            "tan" => Func::Tan,
            "exp" => Func::Exp,
            "log" => Func::Log,
            "sqrt" => Func::Sqrt,
            "abs" => Func::Abs,
            _ => return None,
        })
    }

    /// Evaluates the function.
    pub fn apply(self, x: f64) -> f64 {
        match self {
            Func::Sin => x.sin(),
            Func::Cos => x.cos(),
            Func::Tan => x.tan(),
            Func::Exp => x.exp(),
            Func::Log => x.ln(),
            Func::Sqrt => x.sqrt(),
            Func::Abs => x.abs(),
        }
    }
}

/// A resolved scalar expression of a plant: constants are folded to numbers, names are indices.
#[derive(Clone, Debug, PartialEq)]
#[allow(missing_docs)]
pub enum Expr {
    Num(f64),
    /// Parameter φ_i of the plant.
    Param(usize),
    /// Generalised coordinate q_i (Lagrangian plants and chains).
    Coord(usize),
    /// Generalised velocity q̇_i.
    Vel(usize),
    /// State x_i (state-space plants).
    State(usize),
    /// Input u_i.
    Input(usize),
    Neg(Box<Expr>),
    Add(Box<Expr>, Box<Expr>),
    Sub(Box<Expr>, Box<Expr>),
    Mul(Box<Expr>, Box<Expr>),
    Div(Box<Expr>, Box<Expr>),
    Pow(Box<Expr>, Box<Expr>),
    Call(Func, Box<Expr>),
}

/// Values of the leaves an [`Expr`] may refer to, for numeric evaluation.
#[derive(Clone, Copy, Debug, Default)]
pub struct Env<'a> {
    /// Parameters φ.
    pub params: &'a [f64],
    /// Coordinates q.
    pub coords: &'a [f64],
    /// Velocities q̇.
    pub vels: &'a [f64],
    /// States x.
    pub states: &'a [f64],
    /// Inputs u.
    pub inputs: &'a [f64],
}

impl Expr {
    /// Evaluates numerically; a leaf missing from `env` counts as 0.
    pub fn eval(&self, env: &Env<'_>) -> f64 {
        let get = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(0.0);
        match self {
            Expr::Num(v) => *v,
            Expr::Param(i) => get(env.params, *i),
            Expr::Coord(i) => get(env.coords, *i),
            Expr::Vel(i) => get(env.vels, *i),
            Expr::State(i) => get(env.states, *i),
            Expr::Input(i) => get(env.inputs, *i),
            Expr::Neg(a) => -a.eval(env),
            Expr::Add(a, b) => a.eval(env) + b.eval(env),
            Expr::Sub(a, b) => a.eval(env) - b.eval(env),
            Expr::Mul(a, b) => a.eval(env) * b.eval(env),
            Expr::Div(a, b) => a.eval(env) / b.eval(env),
            Expr::Pow(a, b) => a.eval(env).powf(b.eval(env)),
            Expr::Call(f, a) => f.apply(a.eval(env)),
        }
    }

    /// Calls `visit` on every leaf.
    pub fn for_each_leaf(&self, visit: &mut impl FnMut(&Expr)) {
        match self {
            Expr::Neg(a) | Expr::Call(_, a) => a.for_each_leaf(visit),
            Expr::Add(a, b)
            | Expr::Sub(a, b)
            | Expr::Mul(a, b)
            | Expr::Div(a, b)
            | Expr::Pow(a, b) => {
                a.for_each_leaf(visit);
                b.for_each_leaf(visit);
            }
            leaf => visit(leaf),
        }
    }

    /// Whether parameter `i` occurs in the expression.
    pub fn mentions_param(&self, i: usize) -> bool {
        let mut found = false;
        self.for_each_leaf(&mut |e| found |= *e == Expr::Param(i));
        found
    }
}

/// The whole checked model: every plant, controller and scenario of a file and its imports.
#[derive(Clone, Debug, Default)]
pub struct Model {
    /// Plants in source order.
    pub plants: Vec<Plant>,
    /// Controllers in source order.
    pub controllers: Vec<Controller>,
    /// Scenarios in source order.
    pub scenarios: Vec<Scenario>,
    /// What the checks accepted but a control engineer should look at (the model is valid;
    /// `--deny-warnings` refuses it).
    pub warnings: Vec<crate::diag::Diagnostic>,
}

/// Which plant of [`Model::plants`]: typed, so that it is never mixed up with the index of a
/// controller, a state or a parameter. `model.plants[id]` reads it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct PlantId(pub usize);

/// Which controller of [`Model::controllers`]; `model.controllers[id]` reads it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ControllerId(pub usize);

impl std::ops::Index<PlantId> for Vec<Plant> {
    type Output = Plant;
    fn index(&self, id: PlantId) -> &Plant {
        &self[id.0]
    }
}

impl std::ops::Index<ControllerId> for Vec<Controller> {
    type Output = Controller;
    fn index(&self, id: ControllerId) -> &Controller {
        &self[id.0]
    }
}

/// The floating-point type a generated crate computes in (`scalar` in a controller,
/// `icc build --scalar`): one per crate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Scalar {
    /// Double precision (the default).
    #[default]
    F64,
    /// Single precision, for cores whose FPU has no double (Cortex-M4F, M33).
    F32,
}

impl Scalar {
    /// The scalar named `name` (`f64`, `f32`).
    pub fn from_name(name: &str) -> Option<Scalar> {
        [Scalar::F64, Scalar::F32]
            .into_iter()
            .find(|s| s.name() == name)
    }
    /// Its Rust name.
    pub fn name(self) -> &'static str {
        match self {
            Scalar::F64 => "f64",
            Scalar::F32 => "f32",
        }
    }
}

impl Model {
    /// The scalar the model's crate computes in: what its controllers state (the checker
    /// makes them agree), f64 when none does.
    pub fn scalar(&self) -> Scalar {
        self.controllers
            .iter()
            .find_map(|c| c.scalar)
            .unwrap_or_default()
    }
    /// The ids of the plants, in order.
    pub fn plant_ids(&self) -> impl Iterator<Item = PlantId> {
        (0..self.plants.len()).map(PlantId)
    }
    /// The ids of the model's controllers, in order.
    pub fn controller_ids(&self) -> impl Iterator<Item = ControllerId> {
        (0..self.controllers.len()).map(ControllerId)
    }
    /// The plant controller `c` controls.
    pub fn plant_of(&self, c: &Controller) -> &Plant {
        &self.plants[c.plant]
    }
    /// The plant of scenario `sc` (its controllers all control one plant).
    pub fn scenario_plant(&self, sc: &Scenario) -> &Plant {
        self.plant_of(&self.controllers[sc.controllers[0]])
    }
    /// The id of the plant named `name`.
    pub fn plant_id(&self, name: &str) -> Option<PlantId> {
        self.plants.iter().position(|p| p.name == name).map(PlantId)
    }
    /// The id of the controller named `name`.
    pub fn controller_id(&self, name: &str) -> Option<ControllerId> {
        self.controllers
            .iter()
            .position(|c| c.name == name)
            .map(ControllerId)
    }
    /// Finds a plant by name.
    pub fn plant(&self, name: &str) -> Option<&Plant> {
        self.plants.iter().find(|p| p.name == name)
    }
    /// Finds a controller by name.
    pub fn controller(&self, name: &str) -> Option<&Controller> {
        self.controllers.iter().find(|c| c.name == name)
    }
    /// Finds a scenario by name.
    pub fn scenario(&self, name: &str) -> Option<&Scenario> {
        self.scenarios.iter().find(|s| s.name == name)
    }
}

/// A parameter φ_i.
#[derive(Clone, Debug, PartialEq)]
pub struct Param {
    /// Its name.
    pub name: String,
    /// Nominal value, SI.
    pub value: f64,
    /// Marked `estimate`: may be joint-estimated by a filter.
    pub estimable: bool,
    /// Declared open bounds `in (lo, hi)`.
    pub bounds: Option<(f64, f64)>,
    /// Where it was declared.
    pub span: Span,
}

/// A plant: parameters, signals and one of three kinds of dynamics.
#[derive(Clone, Debug, PartialEq)]
pub struct Plant {
    /// Its name.
    pub name: String,
    /// Parameters φ (constants are already folded into expressions).
    pub params: Vec<Param>,
    /// Named parameter sets: overrides of nominal values.
    pub param_sets: BTreeMap<String, Vec<(usize, f64)>>,
    /// State names in order. Lagrangian plants and chains: coordinates, then `<coord>_dot`.
    pub states: Vec<String>,
    /// Input names.
    pub inputs: Vec<String>,
    /// Output names.
    pub outputs: Vec<String>,
    /// The dynamics.
    pub kind: PlantKind,
    /// The optional actuator map (5.13): the physical command as a function of the input.
    pub actuator: Option<Actuator>,
    /// The declaration.
    pub span: Span,
    /// The `equilibrium` statement (its first name), if there is one.
    pub equilibrium_span: Option<Span>,
    /// The SI unit of each quantity as `check` found it (for the generated docs).
    pub units: Units,
}

/// The SI units of a plant's quantities, one string per quantity in order: a dimensionless
/// signal is `"rad"` (icc does not tell an angle from a ratio), a dimensionless parameter
/// `"1"`, and `""` is an unknown dimension. Empty for a plant whose dimensions were not checked.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Units {
    /// Per state.
    pub states: Vec<String>,
    /// Per input.
    pub inputs: Vec<String>,
    /// Per output.
    pub outputs: Vec<String>,
    /// Per parameter.
    pub params: Vec<String>,
    /// The actuator command.
    pub actuator: String,
}

impl Plant {
    /// The declared operating point as a state (coordinates at their equilibrium, velocities
    /// zero; a state-space plant's declared states, zero where the trim solves for one: the
    /// design stage's `design::equilibrium` has the solved point).
    pub fn equilibrium_state(&self) -> Vec<f64> {
        let mut x = vec![0.0; self.states.len()];
        let eq = match &self.kind {
            PlantKind::Lagrangian(l) => &l.equilibrium,
            PlantKind::Chain(c) => &c.equilibrium,
            PlantKind::StateSpace(s) => {
                for (x, e) in x.iter_mut().zip(&s.equilibrium) {
                    *x = e.unwrap_or(0.0);
                }
                return x;
            }
        };
        x[..eq.len()].copy_from_slice(eq);
        x
    }

    /// Which states the trim solves for (only a state-space plant's undeclared ones).
    pub fn trimmed_states(&self) -> Vec<bool> {
        match &self.kind {
            PlantKind::StateSpace(s) => s.equilibrium.iter().map(Option::is_none).collect(),
            PlantKind::Lagrangian(_) | PlantKind::Chain(_) => vec![false; self.states.len()],
        }
    }

    /// Generalised coordinates (joints) of a mechanical plant; the states of a state-space one.
    pub fn coord_count(&self) -> usize {
        match &self.kind {
            PlantKind::Lagrangian(l) => l.coords.len(),
            PlantKind::Chain(c) => c.joints.len(),
            PlantKind::StateSpace(_) => self.states.len(),
        }
    }

    /// Nominal parameter values, optionally with a named set and overrides applied.
    pub fn param_values(&self, set: Option<&str>) -> Vec<f64> {
        let mut values: Vec<f64> = self.params.iter().map(|p| p.value).collect();
        if let Some(overrides) = set.and_then(|s| self.param_sets.get(s)) {
            for &(i, v) in overrides {
                values[i] = v;
            }
        }
        values
    }

    /// Index of a parameter by name.
    pub fn param_index(&self, name: &str) -> Option<usize> {
        self.params.iter().position(|p| p.name == name)
    }

    /// For each output, the state it measures when its row of C is a unit vector (and D's row is
    /// zero); `None` for an output that mixes states or inputs.
    pub fn state_of_outputs(&self, params: &[f64]) -> Vec<Option<usize>> {
        let Some(ss) = self.state_space() else {
            // Lagrangian plants and chains measure coordinates: C's rows are unit rows.
            return self
                .output_matrix(params)
                .iter()
                .map(|row| row.iter().position(|&v| v == 1.0))
                .collect();
        };
        let env = Env {
            params,
            ..Default::default()
        };
        self.output_matrix(params)
            .iter()
            .zip(&ss.d)
            .map(|(v, drow)| {
                let ones: Vec<usize> = (0..v.len()).filter(|&j| v[j] == 1.0).collect();
                let rest_zero = v.iter().filter(|&&x| x != 0.0).count() == 1;
                let d_zero = drow.iter().all(|e| e.eval(&env) == 0.0);
                (ones.len() == 1 && rest_zero && d_zero).then(|| ones[0])
            })
            .collect()
    }

    /// The output matrix C at `params` (each output's row over the states): unit rows for
    /// the measured coordinates of Lagrangian plants and chains, C of a state-space plant.
    pub fn output_matrix(&self, params: &[f64]) -> Vec<Vec<f64>> {
        let n = self.states.len();
        let unit = |i: usize| (0..n).map(|j| if i == j { 1.0 } else { 0.0 }).collect();
        match &self.kind {
            PlantKind::Lagrangian(l) => l.output_coords.iter().map(|&i| unit(i)).collect(),
            PlantKind::Chain(c) => c.output_joints.iter().map(|&i| unit(i)).collect(),
            PlantKind::StateSpace(ss) => {
                let env = Env {
                    params,
                    ..Default::default()
                };
                ss.c.iter()
                    .map(|row| row.iter().map(|e| e.eval(&env)).collect())
                    .collect()
            }
        }
    }

    /// A short name for the kind of dynamics.
    pub fn kind_name(&self) -> &'static str {
        match self.kind {
            PlantKind::Lagrangian(_) => "lagrangian",
            PlantKind::StateSpace(_) => "state_space",
            PlantKind::Chain(_) => "chain",
        }
    }

    /// The chain (or tree) of a kinematic-chain plant.
    pub fn chain(&self) -> Option<&Chain> {
        match &self.kind {
            PlantKind::Chain(c) => Some(c),
            PlantKind::Lagrangian(_) | PlantKind::StateSpace(_) => None,
        }
    }

    /// The matrices of a state-space plant.
    pub fn state_space(&self) -> Option<&StateSpace> {
        match &self.kind {
            PlantKind::StateSpace(s) => Some(s),
            PlantKind::Lagrangian(_) | PlantKind::Chain(_) => None,
        }
    }

    /// The outputs the operating point holds at a declared value (a state-space plant's
    /// `equilibrium … y = …`), as (output, value); none for the other kinds.
    pub fn outputs_fixed(&self) -> &[(usize, f64)] {
        self.state_space().map_or(&[], |s| &s.outputs_fixed)
    }

    /// Whether parameter `i` occurs anywhere in the plant's dynamics.
    pub fn mentions_param(&self, i: usize) -> bool {
        match &self.kind {
            PlantKind::Lagrangian(l) => {
                l.kinetic.mentions_param(i)
                    || l.potential.mentions_param(i)
                    || l.forces.iter().any(|f| f.mentions_param(i))
            }
            PlantKind::StateSpace(s) => [&s.a, &s.b, &s.c, &s.d]
                .iter()
                .any(|m| m.iter().flatten().any(|e| e.mentions_param(i))),
            PlantKind::Chain(c) => c.links.iter().any(|l| {
                l.mass.mentions_param(i)
                    || l.length.mentions_param(i)
                    || l.com
                        .iter()
                        .chain(&l.inertia)
                        .chain(&l.origin)
                        .any(|e| e.mentions_param(i))
            }),
        }
    }
}

/// The dynamics of a plant.
#[derive(Clone, Debug, PartialEq)]
#[allow(missing_docs)]
pub enum PlantKind {
    Lagrangian(Lagrangian),
    StateSpace(StateSpace),
    Chain(Chain),
}

/// T(q, q̇), V(q) and the generalised forces Q(q, q̇, u).
#[derive(Clone, Debug, PartialEq)]
pub struct Lagrangian {
    /// Coordinate names.
    pub coords: Vec<String>,
    /// Kinetic energy T.
    pub kinetic: Expr,
    /// Potential energy V.
    pub potential: Expr,
    /// Generalised force on each coordinate (0 where none is declared).
    pub forces: Vec<Expr>,
    /// The equilibrium coordinates to linearise about.
    pub equilibrium: Vec<f64>,
    /// Output i measures coordinate `output_coords[i]`.
    pub output_coords: Vec<usize>,
}

/// ẋ = A(φ)x + B(φ)u, y = C(φ)x + D(φ)u.
#[derive(Clone, Debug, PartialEq)]
pub struct StateSpace {
    /// A(φ).
    pub a: Vec<Vec<Expr>>,
    /// B(φ).
    pub b: Vec<Vec<Expr>>,
    /// C(φ).
    pub c: Vec<Vec<Expr>>,
    /// D(φ).
    pub d: Vec<Vec<Expr>>,
    /// The operating point's states: a value where the `equilibrium` statement fixes one,
    /// `None` where the trim solves for it (with the inputs, so that f(x_eq, u_eq) = 0).
    /// Without a statement every state is fixed at zero.
    pub equilibrium: Vec<Option<f64>>,
    /// Outputs the `equilibrium` statement fixes (`equilibrium level = 4 V`): the trim also
    /// solves h(x_eq, u_eq) = value for them.
    pub outputs_fixed: Vec<(usize, f64)>,
}

/// The actuator map: the physical command `name` (e.g. motor voltage) for input `input`.
#[derive(Clone, Debug, PartialEq)]
pub struct Actuator {
    /// The physical command's name.
    pub name: String,
    /// Which input it realises.
    pub input: usize,
    /// The command as an expression of the input, states and parameters.
    pub expr: Expr,
    /// Saturation of the physical command.
    pub limit: Option<(f64, f64)>,
}

/// What the trigger compares with the threshold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TriggerKind {
    /// Prediction error (3.62).
    PredictionError,
    /// Closed-loop error, for the tapping hold.
    ClosedLoopError,
    /// Clock-driven: an event every Δmin (q = 0).
    Clock,
}

/// Event condition eᵀQ_t e ≥ q² and τ ≥ Δmin (3.62)–(3.65).
#[derive(Clone, Debug, PartialEq)]
pub struct Trigger {
    /// What is compared.
    pub kind: TriggerKind,
    /// Q_t, n×n.
    pub weights: Mat,
    /// Threshold q (0 for clock-driven).
    pub threshold: f64,
    /// Minimum open-loop interval Δmin, s.
    pub min_interval: f64,
    /// Sampling delay Δs, s.
    pub sampling_delay: f64,
}

/// When the controller redesigns itself.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Redesign {
    /// Never: a fixed design.
    Never,
    /// At each event, from the estimated parameters (adaptive IC).
    AtEvents,
    /// Every sample (adaptive CC baseline).
    EverySample,
    /// At each event, spread over the open-loop interval that follows (one Newton–Kleinman
    /// step of the LQR per sample; the new design is put in force at the next event).
    Spread,
}

impl Redesign {
    /// The keyword.
    pub fn name(self) -> &'static str {
        match self {
            Redesign::Never => "never",
            Redesign::AtEvents => "at_events",
            Redesign::EverySample => "every_sample",
            Redesign::Spread => "spread",
        }
    }
}

/// Which filter estimates the state (and parameters).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EstimatorKind {
    /// Luenberger observer, gain by LQR on the dual (3.12)–(3.15).
    Luenberger,
    /// Linear Kalman filter (3.16)–(3.23).
    Kalman,
    /// Extended Kalman filter (3.78)–(3.84).
    Ekf,
    /// Unscented Kalman filter (3.85)–(3.99).
    Ukf {
        /// Spread α.
        alpha: f64,
        /// Prior β.
        beta: f64,
        /// Secondary scaling κ.
        kappa: f64,
    },
}

impl EstimatorKind {
    /// Whether it is a stochastic filter (Kalman, EKF, UKF) with a process noise Q, as
    /// opposed to a Luenberger observer.
    pub fn is_stochastic(&self) -> bool {
        match self {
            EstimatorKind::Luenberger => false,
            EstimatorKind::Kalman | EstimatorKind::Ekf | EstimatorKind::Ukf { .. } => true,
        }
    }

    /// Whether the estimator runs on the nonlinear model (augmented with what it estimates):
    /// the EKF and the UKF. The Luenberger observer and the linear Kalman filter run on the
    /// design model's linearisation with gains designed offline. Exhaustive, so that a new kind
    /// says which it is.
    pub fn is_nonlinear(self) -> bool {
        match self {
            EstimatorKind::Luenberger | EstimatorKind::Kalman => false,
            EstimatorKind::Ekf | EstimatorKind::Ukf { .. } => true,
        }
    }

    /// The sigma points' spread α of a sigma-point filter (the UKF), `None` for the others.
    pub fn sigma_spread(self) -> Option<f64> {
        match self {
            EstimatorKind::Ukf { alpha, .. } => Some(alpha),
            EstimatorKind::Luenberger | EstimatorKind::Kalman | EstimatorKind::Ekf => None,
        }
    }

    /// The keyword.
    pub fn name(&self) -> &'static str {
        match self {
            EstimatorKind::Luenberger => "luenberger",
            EstimatorKind::Kalman => "kalman",
            EstimatorKind::Ekf => "ekf",
            EstimatorKind::Ukf { .. } => "ukf",
        }
    }
}

/// How an estimated parameter is held in the augmented state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParamReading {
    /// In physical units.
    Value,
    /// As a factor of its nominal value (the filter starts at 1 for the nominal).
    Factor,
}

/// The estimator block.
#[derive(Clone, Debug, PartialEq)]
pub struct Estimator {
    /// The filter.
    pub kind: EstimatorKind,
    /// Parameters joint-estimated with the state (3.76)–(3.77), in augmented-state order.
    pub estimated: Vec<usize>,
    /// How the estimated parameters are held.
    pub reading: ParamReading,
    /// Initial covariance, n_aug × n_aug.
    pub p0: Mat,
    /// Process noise covariance (Luenberger: Q_o), n_aug × n_aug.
    pub q: Mat,
    /// Measurement noise covariance (Luenberger: R_o), n_y × n_y.
    pub r: Mat,
    /// Initial estimate, n_aug (absolute).
    pub x0: Vec<f64>,
    /// Whether `x0` was written; otherwise its states are the operating point's, which the
    /// design stage solves ([`Estimator::initial`]).
    pub x0_given: bool,
    /// Inputs with an estimated constant disturbance (`estimate disturbance on u`): augmented
    /// states after the parameters, with ẋ = f(x, u + d), ḋ = 0; the loop subtracts d̂ from
    /// the command.
    pub disturbances: Vec<usize>,
    /// Outputs with an estimated constant bias (`estimate bias on y`): augmented states after
    /// the disturbances, with y = h(x, u) + b, ḃ = 0.
    pub biases: Vec<usize>,
}

impl Estimator {
    /// The initial estimate: `x0` as written, or the operating point `x_eq` followed by the
    /// default parameter entries.
    pub fn initial(&self, x_eq: &[f64]) -> Vec<f64> {
        if self.x0_given {
            return self.x0.clone();
        }
        let mut x = self.x0.clone();
        for (v, e) in x.iter_mut().zip(x_eq) {
            *v = *e;
        }
        x
    }

    /// Whether it estimates parameters jointly with the state (an augmented model (3.76)).
    pub fn is_augmented(&self) -> bool {
        !self.estimated.is_empty()
    }

    /// The augmented states beyond the plant's: parameters, disturbances, biases.
    pub fn extra_states(&self) -> usize {
        self.estimated.len() + self.disturbances.len() + self.biases.len()
    }
}

/// Integral action: the outputs whose errors are integrated, with the LQR weight of each
/// integrator, and whether the loop prevents wind-up against the actuator's limit.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Integral {
    /// (output, weight) per integrator, in the order of the design's integrator states.
    pub outputs: Vec<(usize, f64)>,
    /// Conditional integration against the actuator's saturation (`anti_windup conditional`,
    /// the default), or none.
    pub anti_windup: bool,
}

/// A controller block.
#[derive(Clone, Debug, PartialEq)]
pub struct Controller {
    /// Its name.
    pub name: String,
    /// The plant it controls.
    pub plant: PlantId,
    /// The plant used for the design (the same as `plant` unless `design_model` is given).
    pub design_plant: PlantId,
    /// The named parameter set the design starts from.
    pub param_set: Option<String>,
    /// Design parameter values φ (set and overrides applied).
    pub params: Vec<f64>,
    /// Sample period, s.
    pub sample: f64,
    /// LQR state weight Q_c.
    pub lqr_q: Mat,
    /// LQR input weight R_c.
    pub lqr_r: Mat,
    /// CC or IC.
    pub law: Law,
    /// Time delay t_d, s.
    pub delay: f64,
    /// Redesign policy.
    pub redesign: Redesign,
    /// The state (and parameter) estimator; `None` means full state feedback.
    pub estimator: Option<Estimator>,
    /// Output applied when measurements go stale.
    pub safe_output: Vec<f64>,
    /// The scalar its `scalar` statement asks for (`None`: not stated).
    pub scalar: Option<Scalar>,
    /// Integral action (none when its outputs are empty).
    pub integral: Integral,
    /// Limits the controller designs for (`constrain`), if any.
    pub limits: Option<Limits>,
    /// The declaration.
    pub span: Span,
}
