//! The ready controller type of a `controller` block: constants for the design problem, the
//! estimator and the law, a `new()` that assembles the offline design (`DESIGN_*`, and a linear
//! estimator's `OBSERVER_*`) with the runtime's types, a
//! `rebuild` that turns the estimated parameters into A(φ̂), B(φ̂) for redesign at events, and the
//! firmware entry `step(t, y, w) -> u`.

use proc_macro2::TokenStream;
use quote::{format_ident, quote};

use super::emit_expr::{matrix_const, number};
use crate::codegen::scalar::Spelling;
use crate::design::{Designed, Observer};
use crate::ir::{self, EstimatorKind, Law, ParamReading, Redesign, TriggerKind};
use ic_runtime::design::HoldSpec;

/// A controller module's items, in three parts.
pub struct Parts {
    /// The public surface: the operating point, `Controller`, `new()`, `step()` and their
    /// private helpers.
    pub items: TokenStream,
    /// The constants of the module's `design` submodule (sizes, design model, trigger weight,
    /// linear estimator).
    pub design: TokenStream,
    /// The offline design's `DESIGN_*` constants, which controllers with the same design share
    /// (the caller puts them in a module `design` re-exports).
    pub discrete: Vec<TokenStream>,
    /// The LQR weights and the design model, shared likewise.
    pub linear: Vec<TokenStream>,
}

/// The items of controller `ci`'s module. `has_aug` says whether the module already imports
/// the augmented `Model` (EKF/UKF blocks).
pub fn controller_items(
    model: &Designed,
    ci: ir::ControllerId,
    has_aug: bool,
    has_a_of_phi: bool,
    sp: Spelling,
) -> Result<Parts, String> {
    let (real, rt) = (sp.real(), sp.rt());
    let c = &model.controllers[ci.0];
    let plant = model.plant_of(c);
    // The design stage linearised the design plant at the design parameters.
    let design = model.design(ci);
    let lin = &design.linearization;
    let (l, m) = (design.states, plant.inputs.len());
    let (hold_spec, nh) = hold_spec(design.hold, l, m, sp);
    let (delay_steps, s_steps) = design.delay_samples;
    let (law_spec, trigger_weights) = law_spec(c, (delay_steps, s_steps, design.min_steps), l, sp);
    let (integral_consts, problem) = design_problem(c, &hold_spec, sp);
    let (limit_consts, wrap) = limits(c, &design.limits, sp);
    let (saturate, finish) = loop_settings(plant, c, wrap, sp);
    let linear = linear_consts(c, &design.weight, lin, sp);
    let qt = " The trigger weight Q_t (3.65).";
    let qt = matrix_const("QT", qt, &trigger_weights, sp);
    let sizes = sizes(design.capacity, nh, delay_steps + s_steps + 1);
    let work = workspace(c, &hold_spec, sp);
    let (discrete_consts, matrices) = discrete_design(&design.offline.discrete, sp);
    let op = &design.operating_point;
    let op_consts = operating_consts(op, sp);
    let observer = design.offline.observer.as_ref();
    let (model_val, estimator_consts, filter, estimator) =
        estimator_parts(plant, c, has_aug, observer, &op.x, sp)?;
    // The estimation model and its state size: the augmented model of an EKF/UKF, or none.
    let (na, model_ty) = match has_aug {
        true => (quote!(N_AUG), quote!(Model)),
        false => (quote!({ super::N_STATES }), quote!(#rt::adaptive::NoModel)),
    };
    let new_doc = new_doc(observer.is_some());
    let policy = policy(c.redesign, sp);
    let (rebuild, rebuild_arg) = rebuild_fn(model, c, has_aug && has_a_of_phi, sp);
    let design = quote!(#sizes #work #integral_consts #qt #estimator_consts #limit_consts);
    let looped = quote!(#rt::adaptive::Loop<#model_ty, { super::N_STATES }, #na, { super::N_INPUTS }, { super::N_OUTPUTS }, H, D, S, L, WORK>);
    let controller_ty = match wrap {
        true => quote!(#rt::bounded::Bounded<#looped, L, QP_Z, QP_V, QP_ROWS, QP_WORK>),
        false => looped,
    };
    let items = quote! {
        #op_consts
        /// The ready controller: estimator, design and law wired together.
        pub type Controller = #controller_ty;
        fn dense<const R: usize, const C: usize>(m: &[[#real; C]; R]) -> #rt::Result<#rt::dense::Mat<S>> {
            #rt::dense::Mat::from_fn(R, C, |i, j| m[i][j])
        }
        #rebuild
        #saturate
        #[doc = #new_doc]
        /// Redesigns at run time start from it. Every failure is an error, never a panic.
        pub fn new() -> #rt::Result<Controller> {
            #problem
            let design = #matrices;
            let law = #rt::adaptive::Law::from_matrices(design, #law_spec)?;
            #filter
            let estimator = #estimator;
            let op = #rt::adaptive::OperatingPoint::new(&X_OP, &U_OP, &Y_OP);
            let ctrl = #rt::adaptive::Loop::new(#model_val, filter, estimator, law, problem, #policy, #rebuild_arg, SAMPLE, op, &INTEGRATED);
            #finish
        }
        /// The firmware entry: call once per sample period from the timer interrupt. `y`, `w`
        /// and the command are absolute; `w = Y_OP` regulates to the operating point.
        pub fn step(controller: &mut Controller, t: #real, y: &[#real; super::N_OUTPUTS], w: &[#real; super::N_OUTPUTS]) -> [#real; super::N_INPUTS] {
            controller.step_array(t, y, w)
        }
    };
    Ok(Parts {
        items,
        design,
        discrete: discrete_consts,
        linear,
    })
}

/// The design problem's construction in `new()` and the constants of integral action: `L`
/// (the design states) and `INTEGRATED` (the integrated outputs), with the design system
/// augmented by the runtime's `with_integrators` when there are any.
fn design_problem(
    c: &ir::Controller,
    hold_spec: &TokenStream,
    sp: Spelling,
) -> (TokenStream, TokenStream) {
    let rt = sp.rt();
    let integrated: Vec<usize> = c.integral.outputs.iter().map(|i| i.0).collect();
    let (ni, l) = (integrated.len(), c.lqr_q.len() + integrated.len());
    let consts = quote! {
        /// States of the design system: the plant's, then one integrator per integrated output.
        pub const L: usize = #l;
        /// The outputs whose errors the integrators of integral action accumulate.
        pub const INTEGRATED: [usize; #ni] = [#(#integrated),*];
    };
    let system = match ni {
        0 => quote!(let (a, b, c) = (dense(&A0)?, dense(&B0)?, dense(&C0)?);),
        _ => {
            quote!(let (a, b, c) = #rt::design::with_integrators(&dense(&A0)?, &dense(&B0)?, &dense(&C0)?, &INTEGRATED)?;)
        }
    };
    let problem = quote! {
        #system
        let problem = #rt::design::Problem { a, b, c, q: dense(&LQR_Q)?, r: dense(&LQR_R)?, hold: #hold_spec, delay: DELAY, integrators: #ni };
    };
    (consts, problem)
}

/// The actuator's saturation as the loop models it — for integral action with anti-windup on a
/// plant whose actuator has a limit: the function `saturate` (the command mapped through the
/// actuator at the estimate, clamped to `ACTUATOR_LIMIT` and mapped back by the map's slope in
/// its input, exact for a map affine in it) and the statement of `new()` that installs it.
fn saturation(plant: &ir::Plant, c: &ir::Controller, sp: Spelling) -> (TokenStream, TokenStream) {
    let real = sp.real();
    let act = plant.actuator.as_ref().filter(|a| a.limit.is_some());
    let (Some(act), true) = (
        act,
        c.integral.anti_windup && !c.integral.outputs.is_empty(),
    ) else {
        return (TokenStream::new(), TokenStream::new());
    };
    let j = act.input;
    let items = quote! {
        /// The input the plant receives for the command `u` at the estimate `x`: the actuator's
        /// command clamped to `ACTUATOR_LIMIT` and mapped back (the anti-windup's and the
        /// estimator's model of the saturation).
        fn saturate(x: &nalgebra::SVector<#real, { super::N_STATES }>, u: &nalgebra::SVector<#real, { super::N_INPUTS }>) -> nalgebra::SVector<#real, { super::N_INPUTS }> {
            let (lo, hi) = super::ACTUATOR_LIMIT;
            let (xa, ua): ([#real; super::N_STATES], [#real; super::N_INPUTS]) = ((*x).into(), (*u).into());
            let [v] = super::actuator(&xa, &ua, &DESIGN_PARAMS);
            let clamped = v.max(lo).min(hi);
            let mut out = *u;
            let (Some(&uj), Some(slot)) = (ua.get(#j), out.get_mut(#j)) else { return *u };
            if clamped == v || !v.is_finite() {
                return *u;
            }
            let du = 1e-6 * (1.0 + uj.abs());
            let mut up = ua;
            if let Some(e) = up.get_mut(#j) { *e += du; }
            let [vp] = super::actuator(&xa, &up, &DESIGN_PARAMS);
            let slope = (vp - v) / du;
            if slope.is_finite() && slope != 0.0 {
                *slot += (clamped - v) / slope;
            }
            out
        }
    };
    (items, quote!(ctrl.saturation = Some(saturate);))
}

/// The items and the end of `new()` that set what `Loop::new` leaves at its default: the
/// saturation model and the disturbance compensation.
fn loop_settings(
    plant: &ir::Plant,
    c: &ir::Controller,
    bounded: bool,
    sp: Spelling,
) -> (TokenStream, TokenStream) {
    let rt = sp.rt();
    let (saturate, mut set) = saturation(plant, c, sp);
    set.extend(disturbance_compensation(plant, c));
    let done = match bounded {
        true => quote!(Ok(#rt::bounded::Bounded::new(ctrl, &LIMITS, (QP_POINTS, QP_STRIDE)))),
        false => quote!(Ok(ctrl)),
    };
    let finish = match set.is_empty() {
        true => done,
        false => quote!(let mut ctrl = ctrl; #set #done),
    };
    (saturate, finish)
}

/// The constants of a controller's limits (`LIMITS`, the event QP's grid and sizes), and
/// whether it has any: its `Controller` is then the loop wrapped in `bounded::Bounded`.
fn limits(
    c: &ir::Controller,
    limits: &[crate::design::limits::LinearLimit],
    sp: Spelling,
) -> (TokenStream, bool) {
    let Some(spec) = c.limits.as_ref().filter(|_| !limits.is_empty()) else {
        return (TokenStream::new(), false);
    };
    let rt = sp.rt();
    let vector = |v: &[f64]| v.iter().map(|&e| number(e)).collect::<Vec<_>>();
    let entries = limits.iter().map(|l| {
        let (x, u) = (vector(&l.x), vector(&l.u));
        let (offset, lo, hi, soft) = (number(l.offset), number(l.lo), number(l.hi), number(l.soft));
        quote!(#rt::constrained::Limit { x: &[#(#x),*], u: &[#(#u),*], offset: #offset, lo: #lo, hi: #hi, soft: #soft })
    });
    let k = limits.len();
    let (points, stride) = (spec.points, spec.stride);
    // The hold's initial state the QP chooses: the hold states of IC, the design state of CC.
    let z = match c.law.is_intermittent() {
        true => quote!(H),
        false => quote!(L),
    };
    let consts = quote! {
        /// The limits (`constrain`), absolute, each on q = offset + xᵀx + uᵀu (the plant's state
        /// and input); a soft one with its weight.
        pub const LIMITS: [#rt::constrained::Limit<'static>; #k] = [#(#entries),*];
        /// The limits hold at this many grid points after an event's.
        pub const QP_POINTS: usize = #points;
        /// Samples per grid step.
        pub const QP_STRIDE: usize = #stride;
        /// The event QP's hold variables.
        pub const QP_Z: usize = #z;
        /// Its variables: the hold's and one slack per soft limit.
        pub const QP_V: usize = QP_Z + #rt::constrained::slacks(&LIMITS);
        /// Its rows.
        pub const QP_ROWS: usize = #rt::constrained::rows(&LIMITS, QP_POINTS);
        /// Its workspace, entries.
        pub const QP_WORK: usize = #rt::constrained::work(QP_V, QP_ROWS);
    };
    (consts, true)
}

/// The statement of `new()` that tells the loop which augmented states estimate an input
/// disturbance (`estimate disturbance on u`), whose estimates it subtracts from the command.
fn disturbance_compensation(plant: &ir::Plant, c: &ir::Controller) -> TokenStream {
    let Some(e) = c.estimator.as_ref().filter(|e| !e.disturbances.is_empty()) else {
        return TokenStream::new();
    };
    let first = plant.states.len() + e.estimated.len();
    let sets = e.disturbances.iter().enumerate().map(|(k, &j)| {
        let at = first + k;
        quote!(ctrl.disturbance_inputs[#at] = #j;)
    });
    quote!(#(#sets)*)
}

/// The operating point's constants: `X_OP`, `U_OP`, `Y_OP` and `TRIMMED`.
fn operating_consts(op: &crate::design::Equilibrium, sp: Spelling) -> TokenStream {
    let real = sp.real();
    let vector = |v: &[f64]| v.iter().map(|&e| number(e)).collect::<Vec<_>>();
    let (x, u, y) = (vector(&op.x), vector(&op.u), vector(&op.y));
    quote! {
        /// The operating point's state x_eq at the design parameters (absolute, SI): the law,
        /// the hold and the predictor work in deviations from it.
        pub const X_OP: [#real; super::N_STATES] = [#(#x),*];
        /// The input u_eq that holds `X_OP` at the design parameters: the law's commands are
        /// deviations from it (a redesign moves it with the estimated parameters).
        pub const U_OP: [#real; super::N_INPUTS] = [#(#u),*];
        /// The outputs y_eq = h(`X_OP`, `U_OP`): the reference that regulates to the operating
        /// point.
        pub const Y_OP: [#real; super::N_OUTPUTS] = [#(#y),*];
    }
}

/// The sizes the controller's `Loop` is generic over: the design matrices' capacity `S`, the
/// hold states `H` and the delay lines' capacity `D`.
fn sizes(cap: usize, nh: usize, dcap: usize) -> TokenStream {
    quote! {
        /// Capacity of the design matrices.
        pub const S: usize = #cap;
        /// Hold states.
        pub const H: usize = #nh;
        /// Capacity of the delay lines, samples.
        pub const D: usize = #dcap;
    }
}

/// `WORK`, the entries of the controller's redesign workspace: what the runtime's
/// `redesign_work` needs for its sizes (a continuous law's hold is its design states), or none
/// for a controller that never redesigns.
fn workspace(c: &ir::Controller, hold_spec: &TokenStream, sp: Spelling) -> TokenStream {
    let rt = sp.rt();
    let value = match c.redesign {
        Redesign::Never => quote!(0),
        Redesign::AtEvents | Redesign::EverySample | Redesign::Spread => {
            quote!(#rt::redesign::redesign_work(L, super::super::N_INPUTS, super::super::N_OUTPUTS, #hold_spec))
        }
    };
    quote! {
        /// Entries of the redesign workspace the controller keeps (its redesigns' matrices live
        /// there, not on the stack).
        pub const WORK: usize = #value;
    }
}

/// The LQR weights and A0, B0, C0 of the design model, as constants (which controllers on the
/// same design model with the same weights share).
fn linear_consts(
    c: &ir::Controller,
    weight: &ir::Mat,
    lin: &crate::design::Linearization,
    sp: Spelling,
) -> Vec<TokenStream> {
    let q = " LQR state weight Q_c (with integral action: then the integrators' weights).";
    vec![
        matrix_const("LQR_Q", q, weight, sp),
        matrix_const("LQR_R", " LQR input weight R_c.", &c.lqr_r, sp),
        matrix_const(
            "A0",
            " A of the design model at the design parameters.",
            &lin.a,
            sp,
        ),
        matrix_const("B0", " B of the design model.", &lin.b, sp),
        matrix_const("C0", " C of the design model.", &lin.c, sp),
    ]
}

/// The doc of `new()`: what it assembles, naming the constants the controller has.
fn new_doc(observer: bool) -> String {
    let (parts, constants) = match observer {
        true => (
            ", the linear estimator",
            "`DESIGN_*` and `OBSERVER_*` constants of [`design`]",
        ),
        false => ("", "`DESIGN_*` constants of [`design`]"),
    };
    format!(" Assembles the controller from its design at the design parameters (LQR, steady state, hold, predictor{parts}), which icc computed offline in f64: the {constants}.")
}

/// The offline design's discrete matrices as `DESIGN_*` constants, and the expression that
/// builds the runtime's `Matrices` from them.
fn discrete_design(
    d: &crate::design::DiscreteDesign,
    sp: Spelling,
) -> (Vec<TokenStream>, TokenStream) {
    let (real, rt) = (sp.real(), sp.rt());
    use crate::design::DiscreteDesign;
    let mut consts = Vec::new();
    let mut fields = Vec::new();
    let named = |name: &str| format!("DESIGN_{}", name.to_uppercase());
    for (i, ((name, what), m)) in DiscreteDesign::FIELDS.iter().zip(&d.0).enumerate() {
        let konst = named(name);
        let doc = format!(" The design's {what}.");
        // A matrix equal to an earlier one (a system-matched hold's Φ_h is Φ − Γk) is that
        // constant again, by name: the value is printed once.
        let bits = |row: &Vec<f64>| row.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        let same = |e: &ir::Mat| e.iter().map(bits).eq(m.iter().map(bits));
        let earlier = d.0[..i].iter().position(|e| !m.is_empty() && same(e));
        consts.push(match earlier {
            Some(j) => {
                let (r, c) = (m.len(), m[0].len());
                let (name, first) = (format_ident!("{konst}"), named(DiscreteDesign::FIELDS[j].0));
                let doc = format!("{doc} Equal to [`{first}`] in value.");
                let first = format_ident!("{first}");
                quote!(#[doc = #doc] pub const #name: [[#real; #c]; #r] = #first;)
            }
            None => matrix_const(&konst, &doc, m, sp),
        });
        let (field, konst) = (
            quote::format_ident!("{}", name),
            quote::format_ident!("{}", konst),
        );
        fields.push(quote!(#field: nalgebra::SMatrix::from_fn(|i, j| #konst[i][j])));
    }
    (consts, quote!(#rt::control::Matrices { #(#fields),* }))
}

/// The hold's specification for the runtime's design and its number of states n_h.
fn hold_spec(hold: HoldSpec, n: usize, m: usize, sp: Spelling) -> (TokenStream, usize) {
    let rt = sp.rt();
    match hold {
        HoldSpec::SystemMatched => (quote!(#rt::design::HoldSpec::SystemMatched), n),
        HoldSpec::Tapping {
            pole,
            n: nl,
            horizon,
            full,
        } => {
            let (pole, horizon) = (number(pole), number(horizon));
            (
                quote!(#rt::design::HoldSpec::Tapping { pole: #pole, n: #nl, horizon: #horizon, full: #full }),
                m * nl,
            )
        }
    }
}

/// The law's specification for the runtime (the delay, sampling delay and Δmin in samples, from
/// the `Design`) and the trigger weight Q_t (zero for a continuous law).
fn law_spec(
    c: &ir::Controller,
    (delay_steps, s_steps, min_steps): (usize, usize, u32),
    n: usize,
    sp: Spelling,
) -> (TokenStream, Vec<Vec<f64>>) {
    let rt = sp.rt();
    match &c.law {
        Law::Intermittent { trigger, .. } => {
            let min_steps = proc_macro2::Literal::u32_unsuffixed(min_steps);
            let threshold = number(trigger.threshold);
            let kind = match trigger.kind {
                TriggerKind::ClosedLoopError => {
                    quote!(#rt::control::Trigger::ClosedLoopError)
                }
                _ => quote!(#rt::control::Trigger::PredictionError),
            };
            let timing = quote!(#rt::control::Timing { sample: SAMPLE, min_steps: #min_steps, threshold: #threshold, delay_steps: #delay_steps, sampling_delay_steps: #s_steps, trigger: #kind });
            // The integrators carry no trigger weight: events come from the plant's states.
            let padded = (0..n)
                .map(|i| {
                    (0..n)
                        .map(|j| {
                            trigger
                                .weights
                                .get(i)
                                .and_then(|r| r.get(j))
                                .copied()
                                .unwrap_or(0.0)
                        })
                        .collect()
                })
                .collect();
            (
                quote!(#rt::adaptive::LawSpec::Intermittent { timing: #timing, q_t: nalgebra::SMatrix::from_fn(|i, j| QT[i][j]) }),
                padded,
            )
        }
        Law::Continuous => (
            quote!(#rt::adaptive::LawSpec::Continuous { delay_steps: #delay_steps }),
            vec![vec![0.0; n]; n],
        ),
    }
}

/// The runtime's redesign policy.
fn policy(redesign: Redesign, sp: Spelling) -> TokenStream {
    let rt = sp.rt();
    match redesign {
        Redesign::Never => quote!(#rt::adaptive::Policy::Never),
        Redesign::AtEvents => quote!(#rt::adaptive::Policy::AtEvents),
        Redesign::EverySample => quote!(#rt::adaptive::Policy::EverySample),
        Redesign::Spread => quote!(#rt::adaptive::Policy::Spread),
    }
}

/// (model value, module-level constants, filter construction, estimator construction).
fn estimator_parts(
    plant: &ir::Plant,
    c: &ir::Controller,
    has_aug: bool,
    observer: Option<&Observer>,
    x_eq: &[f64],
    sp: Spelling,
) -> Result<(TokenStream, TokenStream, TokenStream, TokenStream), String> {
    let rt = sp.rt();
    let filter_from = |dim: TokenStream| {
        quote! {
            let filter = #rt::estimate::Filter::<#dim, { super::N_OUTPUTS }> {
                x: nalgebra::SVector::from(X0),
                p: nalgebra::SMatrix::from_fn(|i, j| P0[i][j]),
                q: nalgebra::SMatrix::from_fn(|i, j| Q[i][j]),
                r: nalgebra::SMatrix::from_fn(|i, j| R[i][j]),
            };
        }
    };
    Ok(match c.estimator.as_ref() {
        Some(e) if has_aug => {
            let estimator = match e.kind {
                EstimatorKind::Ukf { .. } => quote!(#rt::adaptive::Estimator::Ukf(UKF)),
                EstimatorKind::Ekf => quote!(#rt::adaptive::Estimator::Ekf),
                EstimatorKind::Luenberger | EstimatorKind::Kalman => {
                    return Err(format!(
                        "internal error: controller `{}`: a linear estimator on an augmented model",
                        c.name
                    ))
                }
            };
            (
                quote!(Model {
                    params: DESIGN_PARAMS
                }),
                TokenStream::new(),
                filter_from(quote!(N_AUG)),
                estimator,
            )
        }
        Some(e) => {
            let (observer_consts, estimator) = linear_estimator(observer, sp)?;
            let consts = linear_estimator_consts(e, plant.states.len(), x_eq, sp);
            (
                quote!(#rt::adaptive::NoModel),
                quote!(#consts #(#observer_consts)*),
                filter_from(quote!({ super::N_STATES })),
                estimator,
            )
        }
        None => {
            // The outputs are the states, possibly reordered.
            let order: Vec<usize> = plant
                .state_of_outputs(&c.params)
                .into_iter()
                .map(|o| o.unwrap_or(0))
                .collect();
            let filter = quote! {
                let filter = #rt::estimate::Filter::<{ super::N_STATES }, { super::N_OUTPUTS }> {
                    x: nalgebra::SVector::from(X_OP),
                    p: nalgebra::SMatrix::identity(),
                    q: nalgebra::SMatrix::zeros(),
                    r: nalgebra::SMatrix::identity(),
                };
            };
            (
                quote!(#rt::adaptive::NoModel),
                TokenStream::new(),
                filter,
                if order.iter().enumerate().all(|(i, &s)| i == s) {
                    quote!(#rt::adaptive::Estimator::None)
                } else {
                    quote!(#rt::adaptive::Estimator::Measured([#(#order),*]))
                },
            )
        }
    })
}

/// The constants of a Luenberger observer or a Kalman filter: P0, Q, R and X0.
fn linear_estimator_consts(e: &ir::Estimator, n: usize, x_eq: &[f64], sp: Spelling) -> TokenStream {
    let real = sp.real();
    let consts = [
        matrix_const("P0", " Initial covariance P0.", &e.p0, sp),
        matrix_const("Q", " Process noise Q (Luenberger: Q_o).", &e.q, sp),
        matrix_const("R", " Measurement noise R (Luenberger: R_o).", &e.r, sp),
    ];
    let x0 = e.initial(x_eq).into_iter().map(number);
    quote! {
        #(#consts)*
        /// Initial estimate (absolute).
        pub const X0: [#real; #n] = [#(#x0),*];
    }
}

/// A Luenberger observer or a linear Kalman filter on the design model: its `OBSERVER_*`
/// constants (computed offline, [`Observer`]) and the estimator built from them.
fn linear_estimator(
    observer: Option<&Observer>,
    sp: Spelling,
) -> Result<(Vec<TokenStream>, TokenStream), String> {
    let rt = sp.rt();
    let konst = |field: &str, what: &str, m: &ir::Mat| {
        let name = format!("OBSERVER_{}", field.to_uppercase());
        let doc = format!(" The observer's {what}, computed offline.");
        let ident = quote::format_ident!("{}", name);
        (
            matrix_const(&name, &doc, m, sp),
            quote!(nalgebra::SMatrix::from_fn(|i, j| #ident[i][j])),
        )
    };
    match observer {
        Some(Observer::Luenberger {
            phi,
            gamma_u,
            gamma_y,
        }) => {
            let (c_phi, phi) = konst("phi", "Φ_o = e^{(A−LC)h}", phi);
            let (c_u, gamma_u) = konst("gamma_u", "input gain Γ_u", gamma_u);
            let (c_y, gamma_y) = konst("gamma_y", "output gain Γ_y", gamma_y);
            Ok((
                vec![c_phi, c_u, c_y],
                quote!(#rt::adaptive::Estimator::Luenberger(
                    #rt::estimate::Luenberger { x: nalgebra::SVector::from(X0), phi: #phi, gamma_u: #gamma_u, gamma_y: #gamma_y },
                    nalgebra::SMatrix::from_fn(|i, j| C0[i][j])
                )),
            ))
        }
        Some(Observer::Kalman { phi, gamma }) => {
            let (c_phi, phi) = konst("phi", "ZOH model Φ = e^{Ah}", phi);
            let (c_g, gamma) = konst("gamma", "ZOH model Γ = ∫₀ʰ e^{As} ds B", gamma);
            Ok((
                vec![c_phi, c_g],
                quote!(#rt::adaptive::Estimator::Kalman(#rt::estimate::Linear {
                    phi: #phi, gamma: #gamma, c: nalgebra::SMatrix::from_fn(|i, j| C0[i][j])
                })),
            ))
        }
        // The offline design makes one for every Luenberger and Kalman estimator.
        None => Err("internal error: a linear estimator without its offline design".into()),
    }
}

/// The `rebuild` function of a controller that redesigns from estimated parameters, and the
/// loop's argument for it (`Some(rebuild)` or `None`). `enabled`: the module has the augmented
/// model and A(φ), B(φ); a redesign also needs the design model to be the plant itself and its
/// explicit f for the trim.
fn rebuild_fn(
    model: &Designed,
    c: &ir::Controller,
    enabled: bool,
    sp: Spelling,
) -> (TokenStream, TokenStream) {
    let (real, rt) = (sp.real(), sp.rt());
    let plant = model.plant_of(c);
    let enabled = enabled && c.design_plant == c.plant && model.dynamics(c.plant).f.is_some();
    let Some(e) = c.estimator.as_ref().filter(|e| enabled && e.is_augmented()) else {
        return (TokenStream::new(), quote!(None));
    };
    let n = plant.states.len();
    let sets = e.estimated.iter().enumerate().map(|(k, &pi)| {
        let field = crate::names::ident(&plant.params[pi].name);
        let idx = n + k;
        match e.reading {
            ParamReading::Value => quote!(p.#field = x[#idx];),
            ParamReading::Factor => quote!(p.#field = x[#idx] * DESIGN_PARAMS.#field;),
        }
    });
    // With outputs held the trim needs h too: a redesign keeps the states and re-solves the
    // inputs only.
    let trimmed = match plant.outputs_fixed().is_empty() {
        false => vec![false; plant.states.len()],
        true => plant.trimmed_states(),
    };
    let rebuild = quote! {
        /// A(φ̂), B(φ̂) and the operating point at the estimated parameters (3.104): u_eq(φ̂)
        /// (and the states the trim solves for) by the runtime's trim from `X_OP`, `U_OP`, and
        /// y_eq = h(x_eq, u_eq); `None` if a number is not finite or the trim fails.
        fn rebuild(x: &nalgebra::SVector<#real, N_AUG>) -> Option<#rt::adaptive::Rebuilt<{ super::N_STATES }, { super::N_INPUTS }, { super::N_OUTPUTS }, S>> {
            let mut p = DESIGN_PARAMS;
            #(#sets)*
            let (a, b) = (super::a_matrix(&p), super::b_matrix(&p));
            let f = |x: &nalgebra::SVector<#real, { super::N_STATES }>, u: &nalgebra::SVector<#real, { super::N_INPUTS }>| {
                nalgebra::SVector::from(super::f(&(*x).into(), &(*u).into(), &p))
            };
            let (x_eq, u_eq) = #rt::adaptive::trim::<{ super::N_STATES }, { super::N_INPUTS }, S>(
                f,
                &nalgebra::SMatrix::from_fn(|i, j| a[i][j]),
                &nalgebra::SMatrix::from_fn(|i, j| b[i][j]),
                &[#(#trimmed),*],
                &nalgebra::SVector::from(X_OP),
                &nalgebra::SVector::from(U_OP),
            )?;
            let y_eq = super::h(&x_eq.into(), &u_eq.into(), &p);
            let (a, b) = (dense(&a).ok()?.finite().ok()?, dense(&b).ok()?.finite().ok()?);
            let op = #rt::adaptive::OperatingPoint { x: x_eq, u: u_eq, y: nalgebra::SVector::from(y_eq) };
            Some(#rt::adaptive::Rebuilt { a, b, op })
        }
    };
    (rebuild, quote!(Some(rebuild)))
}
