//! The control-theoretic checks of `icc check`, at each controller's design point: every
//! unstable mode reachable from the inputs (stabilisability) and, for a controller with an
//! estimator, visible in the outputs (detectability), both by the PBH test; the offline design
//! itself, exactly as the generated `new()` runs it; and the warnings a control engineer wants
//! before a simulation says it (a poorly controllable or unobservable mode, a sample period slow
//! against the closed loop, an interval longer than the scenario, a threshold below the noise).

use nalgebra::{Complex, DMatrix};

use crate::design::Linearization;
use crate::diag::Diagnostic;
use crate::ir::{self, Model};
use crate::linalg;

/// A mode whose PBH margin (the smallest singular value of [A − λI, B], relative to ‖[A, B]‖)
/// is below this is taken as uncontrollable (or, on the dual, unobservable).
pub const UNREACHABLE: f64 = 1e-9;
/// A margin below this (and above [`UNREACHABLE`]) is reported as poorly conditioned.
pub const POORLY_CONDITIONED: f64 = 1e-6;
/// A mode with a real part above `−STABILITY_MARGIN · ‖A‖` counts as unstable (marginal modes
/// — integrators, undamped oscillations — must be reachable and visible too).
pub const STABILITY_MARGIN: f64 = 1e-9;
/// The sample period should be at most this fraction of the fastest closed-loop time constant.
pub const SAMPLE_FRACTION: f64 = 0.1;

/// One eigenvalue λ of A with its PBH margin and the direction it lives in.
#[derive(Clone, Debug)]
pub struct Mode {
    /// λ = (re, im).
    pub eigenvalue: (f64, f64),
    /// σ_min([A − λI, B]) / ‖[A, B]‖_F.
    pub margin: f64,
    /// |w_i| of the unit left singular vector for σ_min: the state combination the inputs
    /// reach least.
    pub direction: Vec<f64>,
}

/// The PBH margins of every eigenvalue of `a` with respect to `b` (n × m). For observability,
/// pass Aᵀ and Cᵀ. `None` if the eigenvalues or singular values could not be computed.
///
/// The margin does not depend on the units of the states, the inputs or time: A is balanced
/// first (a diagonal similarity D⁻¹AD in powers of two, as LAPACK's `gebal`, so that a stiff
/// spring's k = 1e12 does not dwarf its unit entries), and each column of D⁻¹B is scaled to the
/// norm of the balanced A (a change of input units), before σ_min([Ã − λI, B̃]) is taken relative
/// to ‖[Ã, B̃]‖. None of these changes which modes the inputs reach.
pub fn pbh(a: &DMatrix<f64>, b: &DMatrix<f64>) -> Option<Vec<Mode>> {
    let n = a.nrows();
    if !a.iter().chain(b.iter()).all(|v| v.is_finite()) {
        return None;
    }
    let (a, b, d) = balanced(a, b);
    let eig = linalg::eigenvalues(&a)?;
    let scale = a.norm().hypot(b.norm());
    let mut modes = Vec::with_capacity(n);
    for &(re, im) in &eig {
        if im < 0.0 {
            continue; // its conjugate gives the same margin
        }
        let m = DMatrix::from_fn(n, n + b.ncols(), |i, j| {
            if j < n {
                Complex::new(
                    a[(i, j)] - if i == j { re } else { 0.0 },
                    if i == j { -im } else { 0.0 },
                )
            } else {
                Complex::new(b[(i, j - n)], 0.0)
            }
        });
        if !m.iter().all(|z| z.re.is_finite() && z.im.is_finite()) {
            return None;
        }
        let svd = m.try_svd(true, false, f64::EPSILON, linalg::MAX_ITERATIONS)?;
        let (at, smin) =
            svd.singular_values
                .iter()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |acc, (i, &s)| if s < acc.1 { (i, s) } else { acc },
                );
        let u = svd.u?;
        // The left vector in the original coordinates: wᵀ = w̃ᵀ D⁻¹, normalised.
        let w: Vec<f64> = (0..n).map(|i| u[(i, at)].norm() / d[i]).collect();
        let top = w.iter().fold(0.0f64, |a, &x| a.max(x));
        let direction = w
            .iter()
            .map(|x| if top > 0.0 { x / top } else { 0.0 })
            .collect();
        let margin = if scale > 0.0 { smin / scale } else { 0.0 };
        modes.push(Mode {
            eigenvalue: (re, im),
            margin,
            direction,
        });
    }
    Some(modes)
}

/// (D⁻¹AD, D⁻¹B with each column scaled to ‖D⁻¹AD‖, D) for [`pbh`]; where balancing or the
/// scaling would overflow (entries near the range of f64), the unscaled (A, B) and D = I.
fn balanced(a: &DMatrix<f64>, b: &DMatrix<f64>) -> (DMatrix<f64>, DMatrix<f64>, Vec<f64>) {
    let n = a.nrows();
    let (ab, d) = balance(a);
    let mut bb = DMatrix::from_fn(n, b.ncols(), |i, j| b[(i, j)] / d[i]);
    let target = ab.norm();
    for mut col in bb.column_iter_mut() {
        let norm = col.norm();
        if norm > 0.0 && target > 0.0 {
            col *= target / norm;
        }
    }
    let finite = |m: &DMatrix<f64>| m.iter().all(|v| v.is_finite());
    if finite(&ab) && finite(&bb) && target.is_finite() {
        (ab, bb, d)
    } else {
        (a.clone(), b.clone(), vec![1.0; n])
    }
}

/// Balances a square matrix by a diagonal similarity in powers of two (Parlett and Reinsch,
/// the scheme of LAPACK's `gebal` without the permutation): returns D⁻¹AD and D, with each
/// state's off-diagonal row and column norms brought within a factor of two of each other.
/// Exact in floating point (only exponents change), so the eigenvalues are untouched.
pub fn balance(a: &DMatrix<f64>) -> (DMatrix<f64>, Vec<f64>) {
    const SWEEPS: usize = 200;
    let n = a.nrows();
    let mut a = a.clone();
    let mut d = vec![1.0; n];
    for _ in 0..SWEEPS {
        let mut changed = false;
        for i in 0..n {
            let c: f64 = (0..n).filter(|&j| j != i).map(|j| a[(j, i)].abs()).sum();
            let r: f64 = (0..n).filter(|&j| j != i).map(|j| a[(i, j)].abs()).sum();
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let (mut f, mut cc) = (1.0, c);
            while cc < r / 2.0 && f < 1e150 {
                f *= 2.0;
                cc *= 4.0;
            }
            while cc >= r * 2.0 && f > 1e-150 {
                f /= 2.0;
                cc /= 4.0;
            }
            if (cc + r) / f < 0.95 * (c + r) {
                changed = true;
                d[i] *= f;
                for j in 0..n {
                    a[(i, j)] /= f;
                    a[(j, i)] *= f;
                }
            }
        }
        if !changed {
            break;
        }
    }
    (a, d)
}

fn to_dmatrix(m: &ir::Mat, rows: usize, cols: usize) -> DMatrix<f64> {
    DMatrix::from_fn(rows, cols, |i, j| m[i][j])
}

fn show_eigenvalue((re, im): (f64, f64)) -> String {
    if im == 0.0 {
        format!("{re:.4}")
    } else {
        format!("{re:.4} ± {im:.4}i")
    }
}

/// The states a mode's direction mostly lives in.
fn living_in(states: &[String], direction: &[f64]) -> String {
    let top = direction.iter().fold(0.0f64, |a, &x| a.max(x));
    let names: Vec<&str> = direction
        .iter()
        .enumerate()
        .filter(|&(_, &v)| v >= 0.1 * top && v > 0.0)
        .map(|(i, _)| states.get(i).map_or("?", String::as_str))
        .collect();
    names.join(", ")
}

/// The checks of controller `c` at its design point, whose linearisation is `lin`: errors stop
/// the model; warnings go with it. The offline design runs only when no error was found; it is
/// returned when it succeeded.
pub fn controller(
    model: &Model,
    c: &ir::Controller,
    lin: &Linearization,
) -> (Vec<Diagnostic>, Option<crate::design::Offline>) {
    let plant = &model.plants[c.design_plant];
    let (n, m, p) = (plant.states.len(), plant.inputs.len(), plant.outputs.len());
    if let Some(too_large) = capacity(model, c) {
        return (vec![too_large], None);
    }
    let (a, b, cm) = (
        to_dmatrix(&lin.a, n, n),
        to_dmatrix(&lin.b, n, m),
        to_dmatrix(&lin.c, p, n),
    );
    let Some(reach) = pbh(&a, &b) else {
        let d = Diagnostic::error(
            c.span,
            format!(
                "the modes of controller `{}`'s design model could not be computed",
                c.name
            ),
            "this controller",
        )
        .with_note("A or B is not finite, or the eigenvalue iteration did not converge");
        return (vec![d], None);
    };
    let at = DesignPoint {
        c,
        plant,
        point: match &c.param_set {
            Some(set) => format!("at its design parameters (set `{set}`)"),
            None => "at its design parameters".to_string(),
        },
        scale: a.norm().max(1e-300),
    };
    let mut diags = at.modes(&reach, Side::Inputs);
    if c.estimator.is_some() {
        let Some(see) = pbh(&a.transpose(), &cm.transpose()) else {
            return (diags, None);
        };
        diags.extend(at.modes(&see, Side::Outputs));
    }
    diags.extend(integral_holdable(c, plant, &a, &b, &cm));
    diags.extend(offsets_detectable(c, plant, &a, &b, &cm));
    if diags.iter().any(|d| !d.is_warning()) {
        return (diags, None);
    }
    let design = designed(model, c, lin, &mut diags);
    if let Some(design) = &design {
        untracked_references(model, c, lin, design, &mut diags);
    }
    (diags, design)
}

/// The offline design, exactly as the generated `new()` runs it, into `diags` if it fails
/// (with the Hamiltonian's eigenvalue nearest the imaginary axis, where that is the cause), and
/// a warning if the sample period is slow against the closed loop.
fn designed(
    model: &Model,
    c: &ir::Controller,
    lin: &Linearization,
    diags: &mut Vec<Diagnostic>,
) -> Option<crate::design::Offline> {
    let design = match crate::design::offline_at(model, c, lin) {
        Err(why) => {
            let mut d = design_failed(c, why);
            if let Some((re, im, rel)) = nearest_axis(lin, c) {
                if rel < 1e-8 {
                    d = d.with_note(format!(
                        "the LQR Hamiltonian has an eigenvalue {} within {:.1e} of the imaginary axis ({rel:.1e} of ‖H‖): a mode that Q does not weight sits on (or next to) the axis, so no stabilising solution can be told apart from a marginal one",
                        show_eigenvalue((re, im.abs())),
                        re.abs()
                    ));
                }
            }
            diags.push(d);
            return None;
        }
        Ok(design) => design,
    };
    let fastest = design
        .poles
        .iter()
        .map(|&(re, im)| re.hypot(im))
        .fold(0.0f64, f64::max);
    if fastest > 0.0 && c.sample > SAMPLE_FRACTION / fastest {
        diags.push(
            Diagnostic::warning(
                c.span,
                format!(
                    "controller `{}` samples every {} but its fastest closed-loop pole has a time constant of {}",
                    c.name,
                    seconds(c.sample),
                    seconds(1.0 / fastest)
                ),
                "this controller",
            )
            .with_note(format!(
                "the sample period should be at most a tenth of it ({}): sample faster, or weight the inputs more (larger R)",
                seconds(SAMPLE_FRACTION / fastest)
            )),
        );
    }
    Some(design)
}

/// An error if controller `c`'s design needs blocks beyond the runtime's fixed capacity.
fn capacity(model: &Model, c: &ir::Controller) -> Option<Diagnostic> {
    let need = crate::design::capacity(model, c);
    if need <= crate::design::MAX_CAPACITY {
        return None;
    }
    let plant = &model.plants[c.design_plant];
    let (n, m) = (plant.states.len(), plant.inputs.len());
    Some(
        Diagnostic::error(
            c.span,
            format!(
                "controller `{}` is too large for icc's offline design: it needs matrices of {need} rows, the limit is {}",
                c.name,
                crate::design::MAX_CAPACITY
            ),
            "this controller",
        )
        .with_note(format!(
            "with n = {n} states, m = {m} inputs and n_h = {} hold states the design forms blocks of max(2n, n + n_h, n + m, 2(n + n_h) for a full-cost tapping hold) rows; the limit is `icc::design::MAX_CAPACITY` (docs/language.md, Limits) — reduce the model or the tapping hold's N",
            crate::design::hold_states(model, c)
        )),
    )
}

/// Which PBH test a mode comes from: (A, B), reachability from the inputs, or (A, C),
/// visibility in the outputs (the estimator's).
#[derive(Clone, Copy)]
enum Side {
    Inputs,
    Outputs,
}

/// A controller at its design point, as the mode checks describe it.
struct DesignPoint<'m> {
    c: &'m ir::Controller,
    plant: &'m ir::Plant,
    /// "at its design parameters (set `…`)".
    point: String,
    /// ‖A‖, the scale of the stability margin.
    scale: f64,
}

impl DesignPoint<'_> {
    /// The diagnostics of the modes of one PBH test: an error for an unstable mode that the
    /// inputs do not reach (or the outputs do not see), warnings for a stable such mode and
    /// for one that is barely reached (seen).
    fn modes(&self, modes: &[Mode], side: Side) -> Vec<Diagnostic> {
        let (c, plant, point) = (self.c, self.plant, &self.point);
        let mut diags = Vec::new();
        for mode in modes {
            let ev = show_eigenvalue(mode.eigenvalue);
            let states = living_in(&plant.states, &mode.direction);
            let margin = mode.margin;
            let unstable = mode.eigenvalue.0 >= -STABILITY_MARGIN * self.scale;
            let d = match side {
                _ if margin < UNREACHABLE && unstable => self.undetermined(mode, side, &ev, &states),
                Side::Inputs if margin < UNREACHABLE => Diagnostic::warning(
                    c.span,
                    format!("plant `{}` has a stable mode λ = {ev} that no input reaches", plant.name),
                    "this controller",
                )
                .with_note(format!(
                    "the mode lives in {states}; the controller cannot change how it decays (PBH margin {margin:.1e})",
                )),
                Side::Outputs if margin < UNREACHABLE => Diagnostic::warning(
                    c.span,
                    format!("plant `{}` has a stable mode λ = {ev} that no output sees", plant.name),
                    "this controller",
                )
                .with_note(format!(
                    "the estimator runs open loop on {states} (PBH margin {margin:.1e})",
                )),
                Side::Inputs if margin < POORLY_CONDITIONED => Diagnostic::warning(
                    c.span,
                    format!(
                        "the mode λ = {ev} of plant `{}` is barely reachable from the inputs {point}",
                        plant.name
                    ),
                    "this controller",
                )
                .with_note(format!(
                    "PBH margin σ_min[A − λI, B] / ‖[A, B]‖ = {margin:.1e}, below {POORLY_CONDITIONED:.0e}: the gains for {states} will be large and sensitive to model error",
                )),
                Side::Outputs if margin < POORLY_CONDITIONED => Diagnostic::warning(
                    c.span,
                    format!(
                        "the mode λ = {ev} of plant `{}` is barely visible in the outputs {point}",
                        plant.name
                    ),
                    "this controller",
                )
                .with_note(format!(
                    "PBH margin on (A, C) = {margin:.1e}, below {POORLY_CONDITIONED:.0e}: the estimate of {states} will be noisy and slow",
                )),
                _ => continue,
            };
            diags.push(d);
        }
        diags
    }

    /// The error for an unstable mode that the inputs do not reach (the outputs do not see): no
    /// gain (no estimator gain) can determine it.
    fn undetermined(&self, mode: &Mode, side: Side, ev: &str, states: &str) -> Diagnostic {
        let (c, plant, point) = (self.c, self.plant, &self.point);
        let margin = mode.margin;
        match side {
            Side::Inputs => Diagnostic::error(
                c.span,
                format!(
                    "controller `{}` cannot stabilise plant `{}` {point}: the mode λ = {ev} is not reachable from the inputs",
                    c.name, plant.name
                ),
                "this controller",
            )
            .with_label(plant.span, "the plant")
            .with_note(format!(
                "the mode lives in {states}; no input ({}) moves it (PBH test: σ_min[A − λI, B] / ‖[A, B]‖ = {margin:.1e} < {UNREACHABLE:.0e}), so no gain makes the loop stable",
                plant.inputs.join(", "),
            ))
            .with_note("check the force or B entries that should connect the inputs to these states, and the parameter values"),
            Side::Outputs => Diagnostic::error(
                c.span,
                format!(
                    "the estimator of controller `{}` cannot track plant `{}` {point}: the mode λ = {ev} is not visible in the outputs",
                    c.name, plant.name
                ),
                "this controller",
            )
            .with_label(plant.span, "the plant")
            .with_note(format!(
                "the mode moves {states}, which no output ({}) sees (PBH test on (A, C): margin {margin:.1e} < {UNREACHABLE:.0e}); an estimate of it drifts without bound",
                plant.outputs.join(", "),
            ))
            .with_note("measure one of these states (add it to `output`) or remove the mode from the model"),
        }
    }
}

/// Integral action needs the inputs to hold the integrated outputs at any constant value: the
/// integrators are stabilisable exactly when [[A, B], [C_I, 0]] has full row rank (no
/// transmission zero at s = 0 for those outputs). An error at the controller otherwise.
fn integral_holdable(
    c: &ir::Controller,
    plant: &ir::Plant,
    a: &nalgebra::DMatrix<f64>,
    b: &nalgebra::DMatrix<f64>,
    cm: &nalgebra::DMatrix<f64>,
) -> Option<Diagnostic> {
    let (n, m, ni) = (a.nrows(), b.ncols(), c.integral.outputs.len());
    if ni == 0 {
        return None;
    }
    let mut big = nalgebra::DMatrix::zeros(n + ni, n + m);
    big.view_mut((0, 0), (n, n)).copy_from(a);
    big.view_mut((0, n), (n, m)).copy_from(b);
    for (k, &(o, _)) in c.integral.outputs.iter().enumerate() {
        big.view_mut((n + k, 0), (1, n)).copy_from(&cm.row(o));
    }
    if crate::design::rank(&big) == n + ni {
        return None;
    }
    let outputs: Vec<String> = c
        .integral
        .outputs
        .iter()
        .map(|&(o, _)| format!("`{}`", plant.outputs[o]))
        .collect();
    Some(
        Diagnostic::error(
            c.span,
            format!(
                "controller `{}` integrates {} but its inputs cannot hold {} at a constant value",
                c.name,
                outputs.join(", "),
                if ni == 1 { "it" } else { "them" }
            ),
            "this controller",
        )
        .with_note(format!(
            "[[A, B], [C_I, 0]] has rank {} below {} (a transmission zero at s = 0, or more integrated outputs than inputs): the integrator can never settle; integrate fewer or other outputs",
            crate::design::rank(&big),
            n + ni
        )),
    )
}

/// Estimated input disturbances and output biases must be told apart from the state and from
/// each other by the outputs at steady state: the augmented system stays detectable exactly
/// when [[A, B_d, 0], [C, 0, I_b]] has full column rank n + n_d + n_b (Pannocchia & Rawlings
/// 2003, in continuous time). An error at the controller otherwise.
fn offsets_detectable(
    c: &ir::Controller,
    plant: &ir::Plant,
    a: &nalgebra::DMatrix<f64>,
    b: &nalgebra::DMatrix<f64>,
    cm: &nalgebra::DMatrix<f64>,
) -> Option<Diagnostic> {
    let e = c.estimator.as_ref()?;
    let (n, p, nd, nb) = (a.nrows(), cm.nrows(), e.disturbances.len(), e.biases.len());
    if nd + nb == 0 {
        return None;
    }
    let mut big = nalgebra::DMatrix::zeros(n + p, n + nd + nb);
    big.view_mut((0, 0), (n, n)).copy_from(a);
    big.view_mut((n, 0), (p, n)).copy_from(cm);
    for (k, &j) in e.disturbances.iter().enumerate() {
        big.view_mut((0, n + k), (n, 1)).copy_from(&b.column(j));
    }
    for (k, &o) in e.biases.iter().enumerate() {
        big[(n + o, n + nd + k)] = 1.0;
    }
    let rank = crate::design::rank(&big);
    if rank == n + nd + nb {
        return None;
    }
    let names: Vec<String> = (e
        .disturbances
        .iter()
        .map(|&j| format!("disturbance on `{}`", plant.inputs[j])))
    .chain(
        e.biases
            .iter()
            .map(|&o| format!("bias on `{}`", plant.outputs[o])),
    )
    .collect();
    Some(
        Diagnostic::error(
            c.span,
            format!(
                "controller `{}`'s estimator cannot tell its {} apart from the state",
                c.name,
                names.join(" and ")
            ),
            "this controller",
        )
        .with_note(format!(
            "[[A, B_d, 0], [C, 0, I_b]] has rank {rank} below {}: the augmented model is not detectable (at most as many disturbances and biases as outputs, and none the outputs cannot see at steady state); estimate fewer",
            n + nd + nb
        )),
    )
}

/// Warns about a scenario reference that controller `c` will not follow: an output whose steady
/// state no constant input holds (its column of x_ss and u_ss is zero, docs/language.md), given
/// a reference other than its operating point's value.
fn untracked_references(
    model: &Model,
    c: &ir::Controller,
    linearization: &crate::design::Linearization,
    design: &crate::design::Offline,
    diags: &mut Vec<Diagnostic>,
) {
    let Some(ci) = model.controller_id(&c.name) else {
        return;
    };
    let plant = model.plant_of(c);
    let y_eq = &linearization.equilibrium.y;
    let zero_column = |j: usize| {
        design
            .x_ss
            .iter()
            .chain(&design.u_ss)
            .all(|row| row.get(j).is_none_or(|v| *v == 0.0))
    };
    let (m, p) = (plant.inputs.len(), plant.outputs.len());
    let why = |j: usize| {
        let y = &plant.outputs[j];
        if m > 1 && p > m && j >= m {
            format!(
                "with {m} inputs the first {m} outputs are tracked, and `{y}` is not among them"
            )
        } else {
            format!(
                "no constant input holds `{y}` at a constant value ([A B; C 0] is singular for it)"
            )
        }
    };
    for sc in model
        .scenarios
        .iter()
        .filter(|s| s.controllers.contains(&ci))
    {
        for (j, r) in sc.references.iter().enumerate() {
            let at_operating_point = match r {
                ir::Signal::Operating => true,
                ir::Signal::Constant(v) => y_eq.get(j) == Some(v),
                _ => false,
            };
            if !at_operating_point && zero_column(j) {
                diags.push(
                    scenario_warning(
                        sc,
                        c,
                        format!(
                            "scenario `{}` gives output `{}` a reference that controller `{}` does not follow",
                            sc.name, plant.outputs[j], c.name
                        ),
                    )
                    .with_note(format!(
                        "{}: the controller regulates it to the equilibrium",
                        why(j)
                    )),
                );
            }
        }
    }
}

/// A warning at scenario `sc` about controller `c`, labelled at both.
fn scenario_warning(sc: &ir::Scenario, c: &ir::Controller, message: String) -> Diagnostic {
    Diagnostic::warning(sc.span, message, "this scenario").with_label(c.span, "the controller")
}

/// A time for messages: `3 ms`, `0.25 s`.
fn seconds(t: f64) -> String {
    if t < 1e-3 {
        format!("{:.3} ms", t * 1e3)
    } else if t < 1.0 {
        format!("{:.3} ms", t * 1e3).replace(".000 ms", " ms")
    } else {
        format!("{t:.3} s")
    }
}

/// The eigenvalue of the LQR Hamiltonian [[A, −B R⁻¹ Bᵀ], [−Q, −Aᵀ]] nearest the imaginary
/// axis, with its distance relative to ‖H‖ (for the message of a failed design).
fn nearest_axis(lin: &Linearization, c: &ir::Controller) -> Option<(f64, f64, f64)> {
    let n = lin.a.len();
    let m = lin.b.first().map_or(0, Vec::len);
    let a = to_dmatrix(&lin.a, n, n);
    let b = to_dmatrix(&lin.b, n, m);
    let q = to_dmatrix(&c.lqr_q, n, n);
    let r = to_dmatrix(&c.lqr_r, m, m);
    let g = &b * r.lu().solve(&b.transpose())?;
    let mut h = DMatrix::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n)).copy_from(&a);
    h.view_mut((0, n), (n, n)).copy_from(&(-g));
    h.view_mut((n, 0), (n, n)).copy_from(&(-q));
    h.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));
    let norm = h.norm();
    let eig = linalg::eigenvalues(&h)?;
    eig.into_iter()
        .map(|(re, im)| (re, im, re.abs() / norm.max(f64::MIN_POSITIVE)))
        .min_by(|x, y| x.2.total_cmp(&y.2))
}

/// Warnings about scenarios: an intermittent controller whose Δmin is at least the scenario's
/// duration (it never leaves its first interval), and a trigger threshold below the output
/// noise (events come from the noise, not from the plant).
pub fn scenarios(model: &Model) -> Vec<Diagnostic> {
    let mut diags = Vec::new();
    for sc in &model.scenarios {
        for &ci in &sc.controllers {
            let c = &model.controllers[ci];
            let Some(trigger) = c.law.trigger() else {
                continue;
            };
            if trigger.min_interval >= sc.duration {
                diags.push(
                    scenario_warning(
                        sc,
                        c,
                        format!(
                            "scenario `{}` lasts {}, no longer than controller `{}`'s minimum open-loop interval Δmin = {}",
                            sc.name,
                            seconds(sc.duration),
                            c.name,
                            seconds(trigger.min_interval)
                        ),
                    )
                    .with_note("the controller cannot act on an event before the run ends: lengthen the scenario or shorten Δmin"),
                );
            }
            // The threshold in each output's units, through C: the largest change of y_j a
            // state error inside the threshold ellipsoid eᵀ Q_t e ≤ q² makes, q·√(Σ C_ji²/w_ii)
            // over the compared states (w_ii > 0). Noise σ_j above it alone looks like an
            // error the size of the threshold; an output of uncompared states is not compared.
            let plant = model.plant_of(c);
            let cm = plant.output_matrix(&sc.params);
            let below = sc.noise.output.iter().enumerate().find_map(|(j, &sigma)| {
                let row = cm.get(j)?;
                let spread: f64 = row
                    .iter()
                    .enumerate()
                    .filter_map(|(i, &cji)| {
                        let w = trigger.weights.get(i).and_then(|r| r.get(i)).copied()?;
                        (w > 0.0).then(|| cji * cji / w)
                    })
                    .sum();
                let q = trigger.threshold * spread.sqrt();
                (q > 0.0 && sigma > 0.0 && q < sigma).then_some((j, q, sigma))
            });
            if let Some((j, q, sigma)) = below {
                diags.push(
                    scenario_warning(
                        sc,
                        c,
                        format!(
                            "controller `{}`'s event threshold, seen through C on output `{}` ({q:.4e}), is below scenario `{}`'s noise on that output, σ = {sigma:.4e}",
                            c.name, plant.outputs[j], sc.name
                        ),
                    )
                    .with_note("events will be triggered by measurement noise at nearly every Δmin: raise the threshold above the noise level, or lower the noise"),
                );
            }
        }
    }
    diags
}

/// The diagnostic for a controller whose offline design failed with `why`.
pub fn design_failed(c: &ir::Controller, why: String) -> Diagnostic {
    Diagnostic::error(
        c.span,
        format!("controller `{}` cannot be designed", c.name),
        "this controller",
    )
    .with_note(why)
    .with_note("check the weights, the sample period and whether every unstable mode is reachable from the inputs and visible in the outputs")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Closed forms: a double integrator driven at its velocity is controllable; with the input
    /// on a decoupled third state it is not, and the unreachable modes are λ = 0 in (x, v).
    #[test]
    fn pbh_against_closed_forms() {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let modes = pbh(&a, &b).unwrap();
        assert!(modes.iter().all(|m| m.margin > 1e-3), "{modes:?}");
        // Input on the position only of x'' = 0 is still controllable; B = 0 is not.
        let none = pbh(&a, &DMatrix::zeros(2, 1)).unwrap();
        assert!(none.iter().all(|m| m.margin < UNREACHABLE));
        // A diagonal system with an input on the first state: λ = 2 (second state) unreachable,
        // living in that state only.
        let a = DMatrix::from_row_slice(2, 2, &[-1.0, 0.0, 0.0, 2.0]);
        let b = DMatrix::from_row_slice(2, 1, &[1.0, 0.0]);
        let modes = pbh(&a, &b).unwrap();
        let bad: Vec<&Mode> = modes.iter().filter(|m| m.margin < UNREACHABLE).collect();
        assert_eq!(bad.len(), 1);
        assert!((bad[0].eigenvalue.0 - 2.0).abs() < 1e-12);
        assert!(bad[0].direction[1] > 0.99 && bad[0].direction[0] < 1e-9);
        // An oscillator ±i reached by its input: complex modes are tested once (conjugates
        // give the same margin).
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -1.0, 0.0]);
        let modes = pbh(&a, &DMatrix::from_row_slice(2, 1, &[0.0, 1.0])).unwrap();
        assert_eq!(modes.len(), 1);
        assert!((modes[0].eigenvalue.1 - 1.0).abs() < 1e-12 && modes[0].margin > 1e-3);
    }
}
