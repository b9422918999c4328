//! What is printed of a plant, built once by the design stage on a copy of its derived graph:
//! f's Jacobians, a chain's unrolled RNEA and ABA, the actuator map, the linearisation at every
//! operating point the stage checks (the nominal one's A(φ), B(φ) for the crate, a scenario's for
//! its runner), each nonlinear estimator's augmented model with its fused EKF prediction, and
//! the torques of a scenario's pulls. Codegen, the runner generator and the reports print these
//! and derive nothing (compiler/tests/architecture.rs).

use crate::derive::Derived;
use crate::design::{augment, fused, linearize, Augmented, Linearization};
use crate::ir::{self, ParamReading};
use crate::mechanics::Dynamics;
use crate::sym::{Graph, Id, Var};

/// A matrix of expressions, row by row.
pub type Matrix = Vec<Vec<Id>>;

/// How a point is checked as it is linearised ([`crate::design::sanity::check_point`]).
pub(crate) type Check = dyn Fn(&ir::Plant, &mut Dynamics, &[f64]) -> Result<Linearization, String>;

/// Expressions kept apart from the plant's graph (in a copy of it, or a graph of their own), so
/// that the plant's functions print as they would without them.
#[derive(Clone, Debug)]
pub struct Apart {
    /// The graph holding `roots`.
    pub graph: Graph,
    /// The expressions.
    pub roots: Vec<Id>,
}

/// One augmented model and its fused EKF prediction, shared by the controllers whose estimators
/// agree on it ([`Equations::estimation_of`]); in the plant's graph.
#[derive(Clone, Debug)]
pub struct Estimation {
    /// The augmented model (3.76)–(3.77).
    pub augmented: Augmented,
    /// RK4 of f_aug and F P Fᵀ in one straight-line block.
    pub prediction: fused::Prediction,
}

/// A plant's printed equations (see the module's documentation).
#[derive(Clone, Debug)]
pub struct Equations {
    /// The derived equations, their graph extended by the Jacobians, the linearisations' A(φ),
    /// B(φ) and the augmented models.
    pub dynamics: Dynamics,
    /// ∂f/∂x and ∂f/∂u where f is differentiated symbolically.
    pub jacobians: Option<(Matrix, Matrix)>,
    /// A chain's τ(q, q̇, q̈) by the RNEA over `Var::Coord`, `Var::Vel` and `Var::Acc`.
    pub rnea: Option<Apart>,
    /// A chain's q̈(q, q̇, τ) by the ABA, the efforts as `Var::Acc`.
    pub aba: Option<Apart>,
    /// The actuator's physical command over `Var::State` and `Var::Input`.
    pub actuator: Option<Apart>,
    /// The augmented models, in the order of their first controller.
    pub estimations: Vec<Estimation>,
    /// Each of the model's controllers' index into `estimations` (controllers of this plant with
    /// a nonlinear estimator).
    estimation_of: Vec<Option<usize>>,
    /// The linearisation at each parameter vector checked, the nominal one first.
    points: Vec<(Vec<f64>, Linearization)>,
    /// Each scenario's pulls (by scenario name), as torques over `Var::Coord`.
    pulls: Vec<(String, Vec<Apart>)>,
}

impl Equations {
    /// Plant `pi`'s equations with the Jacobians, chain functions and actuator map; no
    /// linearisation yet.
    pub(crate) fn new(model: &Derived, pi: ir::PlantId) -> Equations {
        let plant = &model.plants[pi];
        let mut dynamics = model.graph_of(pi);
        let chain = plant.chain();
        let apart = |build: &dyn Fn(&mut Graph) -> Vec<Id>| {
            let mut graph = dynamics.graph.clone();
            let roots = build(&mut graph);
            Apart { graph, roots }
        };
        let rnea = chain.map(|chain| apart(&|g| crate::mechanics::rnea(g, chain)));
        let aba = chain.map(|chain| {
            apart(&|g| {
                let tau: Vec<Id> = (0..chain.joints.len() as u32)
                    .map(|i| g.var(Var::Acc(i)))
                    .collect();
                crate::mechanics::aba(g, chain, &tau)
            })
        });
        let (n, m) = (plant.states.len(), plant.inputs.len());
        let jacobians = dynamics.differentiable_f().cloned().map(|f| {
            let xs: Vec<Var> = (0..n as u32).map(Var::State).collect();
            let us: Vec<Var> = (0..m as u32).map(Var::Input).collect();
            (
                dynamics.graph.jacobian(&f, &xs),
                dynamics.graph.jacobian(&f, &us),
            )
        });
        let actuator = plant.actuator.as_ref().map(|act| {
            let mut graph = dynamics.graph.clone();
            let map = |e: &ir::Expr| match e {
                ir::Expr::Coord(i) => Var::State(*i as u32),
                ir::Expr::Vel(i) => Var::State((n / 2 + i) as u32),
                other => crate::sym::ir_leaf(other),
            };
            let root = graph.from_ir(&act.expr, &map);
            Apart {
                graph,
                roots: vec![root],
            }
        });
        Equations {
            dynamics,
            jacobians,
            rnea,
            aba,
            actuator,
            estimations: Vec::new(),
            estimation_of: vec![None; model.controllers.len()],
            points: Vec::new(),
            pulls: Vec::new(),
        }
    }

    /// The linearisation at `params`, if the design stage made it.
    pub fn at(&self, params: &[f64]) -> Option<&Linearization> {
        self.points
            .iter()
            .find(|(p, _)| p == params)
            .map(|(_, l)| l)
    }

    /// The linearisation at the nominal parameters (A(φ), B(φ) of the crate).
    pub fn nominal(&self) -> Option<&Linearization> {
        self.points.first().map(|(_, l)| l)
    }

    /// The linearisation at `params`, made once (`check` makes it, if given, and says what
    /// makes it unusable).
    pub(crate) fn linearize(
        &mut self,
        plant: &ir::Plant,
        params: &[f64],
        check: Option<&Check>,
    ) -> Result<&Linearization, String> {
        let i = match self.points.iter().position(|(p, _)| p == params) {
            Some(i) => i,
            None => {
                let lin = match check {
                    Some(check) => check(plant, &mut self.dynamics, params)?,
                    None => linearize(plant, &mut self.dynamics, params),
                };
                self.points.push((params.to_vec(), lin));
                self.points.len() - 1
            }
        };
        Ok(&self.points[i].1)
    }

    /// The augmented model of every nonlinear estimator of the plant's controllers, one per
    /// distinct [`shared_key`], in controller order. The checker refuses a nonlinear estimator
    /// where f is not differentiated symbolically, so none is missing for a checked model.
    pub(crate) fn add_estimations(&mut self, model: &Derived, pi: ir::PlantId) {
        let mut keys: Vec<String> = Vec::new();
        for (ci, c) in model.controllers.iter().enumerate() {
            let Some(e) = c.estimator.as_ref().filter(|_| c.plant == pi) else {
                continue;
            };
            if !e.kind.is_nonlinear() {
                continue;
            }
            let Some(augmented) = augment(&mut self.dynamics, e, &c.params) else {
                continue;
            };
            let key = shared_key(c, e);
            let k = match keys.iter().position(|k| *k == key) {
                Some(k) => k,
                None => {
                    let prediction = fused::ekf_prediction(&mut self.dynamics.graph, &augmented);
                    self.estimations.push(Estimation {
                        augmented,
                        prediction,
                    });
                    keys.push(key);
                    keys.len() - 1
                }
            };
            self.estimation_of[ci] = Some(k);
        }
    }

    /// Controller `c`'s augmented model and its index among the plant's.
    pub fn estimation_of(&self, c: ir::ControllerId) -> Option<(usize, &Estimation)> {
        let k = (*self.estimation_of.get(c.0)?)?;
        Some((k, &self.estimations[k]))
    }

    /// The torques of each pull of scenario `sc` on a chain, Jᵀ F (virtual work).
    pub(crate) fn add_pulls(&mut self, plant: &ir::Plant, sc: &ir::Scenario) {
        let Some(chain) = plant.chain() else {
            return;
        };
        let pulls = sc
            .pulls
            .iter()
            .map(|pl| {
                let mut graph = Graph::new();
                let roots = crate::mechanics::point_force_torques(
                    &mut graph, chain, pl.link, pl.point, pl.force,
                );
                Apart { graph, roots }
            })
            .collect();
        self.pulls.push((sc.name.clone(), pulls));
    }

    /// The torques of scenario `sc`'s pulls (none for a scenario without pulls).
    pub fn pulls(&self, sc: &ir::Scenario) -> Option<&[Apart]> {
        match sc.pulls.is_empty() {
            true => Some(&[]),
            false => self
                .pulls
                .iter()
                .find(|(name, _)| *name == sc.name)
                .map(|(_, p)| p.as_slice()),
        }
    }
}

/// What makes two controllers' augmented models one: the same estimated parameters, held the
/// same way (and, as factors, of the same design values), disturbances and biases.
fn shared_key(c: &ir::Controller, e: &ir::Estimator) -> String {
    format!(
        "{:?}|{:?}|{:?}|{:?}|{}",
        e.estimated,
        e.reading,
        e.disturbances,
        e.biases,
        if e.reading == ParamReading::Factor {
            format!("{:?}", c.params)
        } else {
            String::new()
        }
    )
}
