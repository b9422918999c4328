//! The numeric sanity of a plant at its operating point, checked before anything is designed or
//! emitted: the mass matrix at the equilibrium is finite and invertible, and the linearisation,
//! the equilibrium input and the output map are finite. A zero mass, a length in the wrong unit
//! or an expression that overflows ends here as a diagnostic at the plant, never as a panic in
//! an SVD or in the code printer, or as an SVD that never converges.

use crate::derive::Derived;
use crate::design::{linearize, Design, Equations, Linearization};
use crate::diag::Diagnostic;
use crate::ir;
use crate::mechanics::Dynamics;
use crate::sym::Values;

/// Relative size of the smallest eigenvalue of M(q_eq) below which it counts as singular.
pub const SINGULAR_MASS: f64 = 1e-12;

/// Checks every plant at its nominal parameters and at each named set, and each controller's
/// design plant at the controller's own design parameters; then each controller's
/// control-theoretic checks and offline design ([`crate::design::verify`]). Errors and
/// warnings come together ([`crate::load`] separates them), with each controller's design
/// (by controller index) where it succeeded.
pub fn check_model(model: &Derived) -> (Vec<Diagnostic>, Vec<Option<Design>>, Vec<Equations>) {
    let mut diags = Vec::new();
    let mut designs: Vec<Option<Design>> = vec![None; model.controllers.len()];
    let mut all = Vec::new();
    for (pi, plant) in model.plant_ids().zip(&model.plants) {
        if model.dynamics(pi).graph.exhausted() {
            // An error: the model is not designed, and needs no equations.
            diags.push(budget_exceeded(plant, "derive its equations of motion"));
            continue;
        }
        let mut equations = Equations::new(model, pi);
        if check_plant(model, pi, &mut equations, &mut diags) {
            design_controllers(model, pi, &mut equations, &mut diags, &mut designs);
        }
        all.push(equations);
    }
    diags.extend(crate::design::verify::scenarios(model));
    (diags, designs, all)
}

/// Checks plant `pi` at each of its operating points, linearising it there once on
/// `equations` (the nominal point first, then its estimators' augmented models, so that the
/// crate prints them in this order); false, with a diagnostic, if one is unusable.
fn check_plant(
    model: &Derived,
    pi: ir::PlantId,
    equations: &mut Equations,
    diags: &mut Vec<Diagnostic>,
) -> bool {
    let plant = &model.plants[pi];
    for (k, (what, params)) in operating_points(model, pi).iter().enumerate() {
        let found = equations.linearize(plant, params, Some(&check_point));
        if let Some(d) = found
            .as_ref()
            .ok()
            .and_then(|lin| operating_point(plant, lin, what))
        {
            diags.push(d);
            return false;
        }
        if let Err(problem) = found {
            diags.push(
                Diagnostic::error(
                    plant.span,
                    format!("plant `{}` has no usable operating point at {what}", plant.name),
                    "this plant",
                )
                .with_note(problem)
                .with_note(
                    "check the parameter values and their units (a zero mass or inertia, a length in degrees?)",
                ),
            );
            return false;
        }
        if k == 0 {
            equations.add_estimations(model, pi);
        }
    }
    true
}

/// Designs each controller whose design plant is `pi` at its design point, and linearises
/// `pi` at each scenario's true parameters (its runner's step size and trimmed initial state)
/// and each controller's parameters (`icc run`'s bare scenario).
fn design_controllers(
    model: &Derived,
    pi: ir::PlantId,
    equations: &mut Equations,
    diags: &mut Vec<Diagnostic>,
    designs: &mut [Option<Design>],
) {
    let plant = &model.plants[pi];
    for (ci, c) in model.controllers.iter().enumerate() {
        if c.design_plant != pi {
            continue;
        }
        let params = crate::design::design_params(model, c);
        let Ok(linearization) = equations.linearize(plant, &params, None).cloned() else {
            continue;
        };
        let (found, offline) = crate::design::verify::controller(model, c, &linearization);
        diags.extend(found);
        let design = offline.map(|offline| Design::new(model, c, linearization, offline));
        if let Some(d) = &design {
            diags.extend(crate::design::limits::verify(
                c,
                &d.limits,
                &d.operating_point,
            ));
        }
        designs[ci] = design;
    }
    let scenarios = model
        .scenarios
        .iter()
        .filter(|sc| sc.controllers.first().map(|&c| model.controllers[c].plant) == Some(pi));
    for sc in scenarios {
        if sc.params.len() == plant.params.len() {
            let _ = equations.linearize(plant, &sc.params, None);
        }
        equations.add_pulls(plant, sc);
    }
    for c in model.controllers.iter().filter(|c| c.plant == pi) {
        if c.params.len() == plant.params.len() {
            let _ = equations.linearize(plant, &c.params, None);
        }
    }
}

/// The parameter values plant `pi` is checked at, each once and named by its first use: the
/// nominal values, each parameter set, each design point of a controller designed on it.
fn operating_points(model: &Derived, pi: ir::PlantId) -> Vec<(String, Vec<f64>)> {
    let plant = &model.plants[pi];
    let sets = plant.param_sets.keys().map(|set| {
        (
            format!("parameter set `{set}`"),
            plant.param_values(Some(set)),
        )
    });
    let designs = model
        .controllers
        .iter()
        .filter(|c| c.design_plant == pi)
        .map(|c| {
            let what = format!("the design parameters of controller `{}`", c.name);
            (what, crate::design::design_params(model, c))
        });
    let nominal = (
        "the nominal parameters".to_string(),
        plant.param_values(None),
    );
    let mut points: Vec<(String, Vec<f64>)> = Vec::new();
    for (what, params) in std::iter::once(nominal).chain(sets).chain(designs) {
        if points.iter().all(|(_, p)| *p != params) {
            points.push((what, params));
        }
    }
    points
}

/// A diagnostic at the `equilibrium` statement if the operating point found at `what` is not
/// an equilibrium (the inputs cannot hold it) or, where the trim solves for states, not the
/// only one.
fn operating_point(plant: &ir::Plant, lin: &Linearization, what: &str) -> Option<Diagnostic> {
    let eq = &lin.equilibrium;
    let span = plant.equilibrium_span.unwrap_or(plant.span);
    let state = |i: usize| plant.states.get(i).map_or("?", String::as_str);
    let held = plant.outputs_fixed();
    if eq.residual > crate::design::EQUILIBRIUM_TOLERANCE {
        let trimmed = plant.trimmed_states().iter().any(|&t| t);
        return Some(
            Diagnostic::error(
                span,
                format!("plant `{}` cannot be held at this operating point at {what}", plant.name),
                "not an equilibrium",
            )
            .with_note(format!(
                "no input{} makes f(x_eq, u_eq) = 0{}: {} stays {:.1e} of the size of its terms (the tolerance is {:.0e})",
                if trimmed { " and no value of the undeclared states" } else { "" },
                if held.is_empty() { "" } else { " with the declared outputs" },
                match eq.worst.checked_sub(plant.states.len()).and_then(|k| held.get(k)) {
                    Some(&(o, _)) => format!("the error of output `{}`", plant.outputs[o]),
                    None => format!("the derivative of `{}`", state(eq.worst)),
                },
                eq.residual,
                crate::design::EQUILIBRIUM_TOLERANCE
            ))
            .with_note(match (plant.state_space().is_some(), trimmed) {
                (true, true) => {
                    "declare the states that fix the operating point, or check that the inputs reach the others"
                }
                (true, false) => {
                    "the inputs cannot cancel this state's derivative: declare only the states that fix the point (the trim solves for the others), or check the values"
                }
                (false, _) => "an unactuated coordinate must be at rest by itself (zero generalised force there), or be actuated",
            }),
        );
    }
    let free: Vec<&str> = plant
        .trimmed_states()
        .iter()
        .enumerate()
        .filter(|(_, &t)| t)
        .map(|(i, _)| state(i))
        .collect();
    if !eq.unique && !free.is_empty() {
        return Some(
            Diagnostic::error(
                span,
                format!("the operating point of plant `{}` is not unique at {what}", plant.name),
                "many equilibria",
            )
            .with_note(format!(
                "f(x, u) = 0 has a family of solutions in the undeclared states ({}) and the inputs",
                free.join(", ")
            ))
            .with_note("declare more states in the `equilibrium` statement"),
        );
    }
    None
}

/// The diagnostic for a plant whose `what` needs more than the symbolic budget.
pub fn budget_exceeded(plant: &ir::Plant, what: &str) -> Diagnostic {
    Diagnostic::error(
        plant.span,
        format!(
            "plant `{}` is too large to {what}: it needs more than {} symbolic nodes",
            plant.name,
            crate::sym::MAX_NODES
        ),
        "this plant",
    )
    .with_note("the derivation budget is `icc::sym::MAX_NODES` (docs/language.md, Limits); split the model or reduce its size")
}

/// The linearisation at `params`, or what makes it unusable.
pub fn check_point(
    plant: &ir::Plant,
    dynamics: &mut Dynamics,
    params: &[f64],
) -> Result<Linearization, String> {
    if let Some(i) = params.iter().position(|v| !v.is_finite()) {
        return Err(format!(
            "parameter `{}` is not finite",
            plant.params[i].name
        ));
    }
    // The linearisation holds the equilibrium; M(q) is checked there first, since a singular
    // M makes A non-finite and the mass matrix is the clearer message.
    let lin = linearize(plant, dynamics, params);
    if let Some(mech) = &dynamics.mechanical {
        mass_matrix_regular(plant, &dynamics.graph, mech, &lin.equilibrium, params)?;
    }
    let named = |what: &str, m: &ir::Mat, rows: &[String], cols: &[String]| {
        first_non_finite_rows(m).map(|(i, j)| {
            format!(
                "{what} at the equilibrium has a non-finite entry ({}, {}) = {}",
                rows.get(i).map_or("?", String::as_str),
                cols.get(j).map_or("?", String::as_str),
                m[i][j]
            )
        })
    };
    let (x, u, y) = (&plant.states, &plant.inputs, &plant.outputs);
    let checks = [
        named("A = ∂f/∂x", &lin.a, x, x),
        named("B = ∂f/∂u", &lin.b, x, u),
        named("C = ∂h/∂x", &lin.c, y, x),
        named("D = ∂h/∂u", &lin.d, y, u),
    ];
    if let Some(problem) = checks.into_iter().flatten().next() {
        return Err(problem);
    }
    if let Some(j) = lin.equilibrium.u.iter().position(|v| !v.is_finite()) {
        return Err(format!(
            "the input `{}` that holds the equilibrium is not finite",
            u[j]
        ));
    }
    Ok(lin)
}

/// M(q) at the equilibrium is finite and positive definite (to [`SINGULAR_MASS`] of its
/// largest eigenvalue); otherwise, which motion carries no kinetic energy.
fn mass_matrix_regular(
    plant: &ir::Plant,
    graph: &crate::sym::Graph,
    mech: &crate::mechanics::Mechanical,
    eq: &crate::design::Equilibrium,
    params: &[f64],
) -> Result<(), String> {
    let k = mech.n;
    // M(q) is over the coordinates: evaluate it there, nothing substituted.
    let values = Values {
        params: params.to_vec(),
        coords: eq.x[..k].to_vec(),
        ..Values::default()
    };
    let flat: Vec<_> = mech.mass.iter().flatten().copied().collect();
    let v = graph.eval_many(&flat, &values);
    let m = nalgebra::DMatrix::from_fn(k, k, |i, j| v[i * k + j]);
    if let Some((i, j)) = first_non_finite(&m) {
        return Err(format!(
            "the mass matrix M(q) at the equilibrium has a non-finite entry ({}, {})",
            i + 1,
            j + 1
        ));
    }
    let Some(eig) = crate::linalg::symmetric_eigen(&m) else {
        return Err(
            "the eigenvalues of the mass matrix M(q) at the equilibrium could not be computed"
                .into(),
        );
    };
    let scale = eig.eigenvalues.iter().fold(0.0f64, |a, &x| a.max(x.abs()));
    let (at, min) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .fold(
            (0, f64::INFINITY),
            |a, (i, &x)| if x < a.1 { (i, x) } else { a },
        );
    if scale == 0.0 || min <= SINGULAR_MASS * scale {
        let v = eig.eigenvectors.column(at);
        let along: Vec<String> = (0..k)
            .filter(|&i| v[i].abs() > 1e-6)
            .map(|i| format!("{} {:+.3}", plant.states[i], v[i]))
            .collect();
        return Err(format!(
            "the mass matrix M(q) at the equilibrium is singular (smallest eigenvalue {min:.3e}, largest {scale:.3e}): the motion ({}) carries no kinetic energy",
            along.join(", ")
        ));
    }
    Ok(())
}

fn first_non_finite(m: &nalgebra::DMatrix<f64>) -> Option<(usize, usize)> {
    (0..m.nrows())
        .flat_map(|i| (0..m.ncols()).map(move |j| (i, j)))
        .find(|&(i, j)| !m[(i, j)].is_finite())
}

fn first_non_finite_rows(m: &ir::Mat) -> Option<(usize, usize)> {
    m.iter()
        .enumerate()
        .find_map(|(i, r)| r.iter().position(|v| !v.is_finite()).map(|j| (i, j)))
}
