//! Augmented models for joint estimation (3.76)–(3.77), (5.15), (5.27): the estimated parameters
//! join the state with φ̇ = 0, and f_aug, h_aug and their Jacobians are derived symbolically.

use std::collections::HashMap;

use crate::ir::{self, ParamReading};
use crate::mechanics::Dynamics;
use crate::sym::{Id, Var};

/// x_aug = [x; φ_est; d; b]: ẋ_aug = [f(x, u + d, φ); 0], y = h(x, u + d, φ) + b (the estimated
/// parameters, input disturbances and output biases, each a random walk), all in the dynamics' graph over
/// `Var::State(0..n_aug)`, `Var::Input` and the remaining `Var::Param`.
#[derive(Clone, Debug)]
pub struct Augmented {
    /// n_aug = n + estimated parameters + disturbances + biases.
    pub n_aug: usize,
    /// Estimated parameter indices, in augmented-state order.
    pub estimated: Vec<usize>,
    /// How each is held.
    pub reading: ParamReading,
    /// f_aug, n_aug entries.
    pub f: Vec<Id>,
    /// h_aug, n_y entries.
    pub h: Vec<Id>,
    /// ∂f_aug/∂x_aug, n_aug × n_aug.
    pub f_x: Vec<Vec<Id>>,
    /// ∂f_aug/∂u, n_aug × n_u.
    pub f_u: Vec<Vec<Id>>,
    /// ∂h/∂x_aug, n_y × n_aug.
    pub h_x: Vec<Vec<Id>>,
}

/// Builds the augmented model; `nominal` are the design values (the scale of `as factor`).
/// Returns `None` when f is not differentiated symbolically (chains beyond
/// [`crate::mechanics::MAX_SYMBOLIC_JACOBIAN`]; the checker refuses their estimators).
pub fn augment(
    dynamics: &mut Dynamics,
    estimator: &ir::Estimator,
    nominal: &[f64],
) -> Option<Augmented> {
    let f = dynamics.differentiable_f()?.clone();
    let n = dynamics.sizes.states;
    let m = dynamics.sizes.inputs;
    let g = &mut dynamics.graph;
    let mut map: HashMap<Var, Id> = HashMap::new();
    for (k, &p) in estimator.estimated.iter().enumerate() {
        let x = g.var(Var::State((n + k) as u32));
        let value = match estimator.reading {
            ParamReading::Value => x,
            ParamReading::Factor => {
                let scale = g.num(nominal[p]);
                g.mul2(scale, x)
            }
        };
        map.insert(Var::Param(p as u32), value);
    }
    // A disturbance adds to its input: f(x, u + d); a bias to its output: h(x, u) + b.
    let (np, nd) = (estimator.estimated.len(), estimator.disturbances.len());
    for (k, &j) in estimator.disturbances.iter().enumerate() {
        let (u, d) = (
            g.var(Var::Input(j as u32)),
            g.var(Var::State((n + np + k) as u32)),
        );
        map.insert(Var::Input(j as u32), g.add2(u, d));
    }
    let mut f_aug = g.subst_many(&f, &map);
    let zero = g.num(0.0);
    f_aug.extend(std::iter::repeat_n(zero, estimator.extra_states()));
    let mut h = g.subst_many(&dynamics.h, &map);
    for (k, &o) in estimator.biases.iter().enumerate() {
        let b = g.var(Var::State((n + np + nd + k) as u32));
        h[o] = g.add2(h[o], b);
    }
    let n_aug = n + estimator.extra_states();
    let xs: Vec<Var> = (0..n_aug as u32).map(Var::State).collect();
    let us: Vec<Var> = (0..m as u32).map(Var::Input).collect();
    let f_x = g.jacobian(&f_aug, &xs);
    let f_u = g.jacobian(&f_aug, &us);
    let h_x = g.jacobian(&h, &xs);
    Some(Augmented {
        n_aug,
        estimated: estimator.estimated.clone(),
        reading: estimator.reading,
        f: f_aug,
        h,
        f_x,
        f_u,
        h_x,
    })
}
