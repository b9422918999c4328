//! The augmented estimation model of an EKF/UKF controller: f_aug, h_aug, their Jacobians and
//! the `Model` the runtime's filters step.

use proc_macro2::TokenStream;
use quote::{format_ident, quote};

use super::{matrix_fn, param_leaf, vector_fn, Ctx, Sig};
use crate::codegen::emit_expr::{block, matrix_const, number};
use crate::codegen::scalar::Spelling;
use crate::design::fused::{self, Prediction};
use crate::design::Augmented;
use crate::ir::{self, EstimatorKind, ParamReading};
use crate::sym::Var;

pub(super) fn estimator_items(
    ctx: &mut Ctx<'_>,
    ci: ir::ControllerId,
    e: &ir::Estimator,
) -> Result<(TokenStream, TokenStream), String> {
    let (model, real) = (ctx.model, ctx.sp.real());
    let c = &model.controllers[ci.0];
    // The checker refuses a nonlinear estimator on a plant whose f is not differentiated
    // symbolically, so a missing augmented model is a bug, never a silent filterless controller.
    let Some((index, estimation)) = ctx.eq.estimation_of(ci) else {
        return Err(format!(
            "controller `{}`: no augmented model for its estimator (f is not differentiated symbolically)",
            c.name
        ));
    };
    let plant = ctx.plant;
    let p0 = matrix_const("P0", " Initial covariance P0.", &e.p0, ctx.sp);
    let qn = matrix_const("Q", " Process noise covariance Q.", &e.q, ctx.sp);
    let rn = matrix_const("R", " Measurement noise covariance R.", &e.r, ctx.sp);
    let aug = &estimation.augmented;
    let op = &model.design(ci).operating_point;
    let x0 = e.initial(&op.x).into_iter().map(number);
    let estimated = estimated_names(plant, aug);
    let reading = match e.reading {
        ParamReading::Value => "value",
        ParamReading::Factor => "factor",
    };
    let ukf = ukf_const(e.kind, ctx.sp);
    // The augmented models are numbered in the order of their first controller.
    if index == ctx.shared.len() {
        let doc = augmented_doc(plant, e, &estimated, reading);
        let module = shared_module(ctx, c, aug, &estimation.prediction, &doc);
        ctx.shared.push(module);
    }
    let module = format_ident!("estimation_{}", index);
    let n_est = e.estimated.len();
    let public = quote! {
        /// The estimated parameters, in augmented-state order (as `parameter_estimates()`
        /// returns them).
        pub const ESTIMATED: [&str; #n_est] = [#(#estimated),*];
        /// How they are held: `value` (physical units) or `factor` (of the design value).
        pub const READING: &str = #reading;
    };
    let design = quote! {
        pub use super::super::#module::*;
        #p0
        #qn
        #rn
        /// Initial estimate x0 (absolute).
        pub const X0: [#real; N_AUG] = [#(#x0),*];
        #ukf
    };
    Ok((public, design))
}

/// The module `estimation_K` (K the next free index) of one augmented model: its functions and
/// the runtime `Model` over them.
fn shared_module(
    ctx: &Ctx<'_>,
    c: &ir::Controller,
    aug: &Augmented,
    prediction: &Prediction,
    doc: &str,
) -> TokenStream {
    let module = format_ident!("estimation_{}", ctx.shared.len());
    let n_aug = aug.n_aug;
    let (fns, stage_ops) = augmented_fns(ctx, aug);
    let predict = predict_fn(ctx, aug, prediction, stage_ops);
    let fused = predict.is_some();
    let model = model_impl(ctx, c, aug, fused);
    let indices = estimated_indices(ctx.plant, aug);
    quote! {
        #[doc = #doc]
        pub mod #module {
            /// Size of the augmented state [x; φ_est].
            pub const N_AUG: usize = #n_aug;
            #indices
            #fns
            #predict
            #model
        }
    }
}

/// The names of the estimated parameters, in augmented-state order after the plant's states.
fn estimated_names(plant: &ir::Plant, aug: &Augmented) -> Vec<String> {
    aug.estimated
        .iter()
        .map(|&i| plant.params[i].name.clone())
        .collect()
}

/// The module `estimated` of an augmented model: each estimated parameter's index in the
/// augmented state, by name (none where the names cannot all be spelled in capitals).
fn estimated_indices(plant: &ir::Plant, aug: &Augmented) -> TokenStream {
    super::indices::module_of(
        "estimated",
        " The index of each estimated parameter in the augmented state, by name.",
        &estimated_names(plant, aug),
        plant.states.len(),
    )
}

/// How the augmented model's functions read a symbol: states (the plant's by `super::state`,
/// the estimated parameters by `estimated`) and inputs from `x` and `u`, parameters from `p`.
fn leaf<'a>(plant: &'a ir::Plant, aug: &Augmented) -> impl Fn(Var) -> TokenStream + 'a {
    let n = plant.states.len();
    let (states, inputs, estimated) = (
        super::indices::constants(&plant.states),
        super::indices::constants(&plant.inputs),
        super::indices::constants(&estimated_names(plant, aug)),
    );
    let (s, i, e) = (
        quote!(super::state::),
        quote!(super::input::),
        quote!(estimated::),
    );
    move |v| match v {
        Var::State(k) if (k as usize) < n => {
            super::indices::at(states.as_deref(), &s, "x", k as usize)
        }
        Var::State(k) => match estimated.as_deref().and_then(|c| c.get(k as usize - n)) {
            Some(c) => quote!(x[#e #c]),
            None => super::indices::at(None, &s, "x", k as usize),
        },
        Var::Input(j) => super::indices::at(inputs.as_deref(), &i, "u", j as usize),
        Var::Param(k) => param_leaf(plant, k),
        _ => quote!(0.0),
    }
}

/// A UKF's spread, prior and scaling as the constant `UKF`; nothing for the other kinds.
fn ukf_const(kind: EstimatorKind, sp: Spelling) -> TokenStream {
    let rt = sp.rt();
    match kind {
        EstimatorKind::Ukf { alpha, beta, kappa } => {
            let (a, b, k) = (number(alpha), number(beta), number(kappa));
            quote!(
                /// UKF spread, prior and scaling (α, β, κ).
                pub const UKF: #rt::estimate::Ukf = #rt::estimate::Ukf { alpha: #a, beta: #b, kappa: #k };
            )
        }
        EstimatorKind::Ekf | EstimatorKind::Luenberger | EstimatorKind::Kalman => {
            TokenStream::new()
        }
    }
}

/// The arguments of the augmented model's functions.
fn aug_args(sp: Spelling) -> TokenStream {
    let real = sp.real();
    quote!(x: &[#real; N_AUG], u: &[#real; super::N_INPUTS], p: &super::Params)
}

/// `f_aug`, `f_aug_x`, `f_aug_and_jacobian`, `h_aug` and `h_aug_x`.
/// Also returns the arithmetic operations of one `f_aug_and_jacobian`.
fn augmented_fns(ctx: &Ctx<'_>, aug: &Augmented) -> (TokenStream, usize) {
    let args = aug_args(ctx.sp);
    let sig = |name, doc| Sig {
        sp: ctx.sp,
        name,
        doc,
        args: &args,
    };
    let leaf = leaf(ctx.plant, aug);
    let g = &ctx.eq.dynamics.graph;
    let na = quote!(N_AUG);
    let np = quote!(super::N_OUTPUTS);
    let f_fn = vector_fn(
        sig(
            "f_aug",
            " ẋ_aug = [f(x, u, φ); 0]: the augmented model (3.77) for joint estimation.",
        ),
        &na,
        g,
        &aug.f,
        &leaf,
    );
    let fx_fn = matrix_fn(
        sig(
            "f_aug_x",
            " ∂f_aug/∂x_aug, with the fixed sparsity of the augmented model.",
        ),
        (&na, &na),
        g,
        &aug.f_x,
        &leaf,
    );
    let h_fn = vector_fn(sig("h_aug", " y = h(x_aug)."), &np, g, &aug.h, &leaf);
    let hx_fn = matrix_fn(
        sig("h_aug_x", " ∂h/∂x_aug."),
        (&np, &na),
        g,
        &aug.h_x,
        &leaf,
    );
    let (fused, stage_ops) = fused_fn(ctx, aug);
    let fns = quote! {
        #f_fn
        #fx_fn
        #fused
        #h_fn
        #hx_fn
    };
    (fns, stage_ops)
}

/// `f_aug_and_jacobian`: f_aug and its Jacobian from one straight-line block, sharing every
/// subexpression; and the block's arithmetic operations.
fn fused_fn(ctx: &Ctx<'_>, aug: &Augmented) -> (TokenStream, usize) {
    let (g, real) = (&ctx.eq.dynamics.graph, ctx.sp.real());
    let mut roots = aug.f.clone();
    let mut places = Vec::new();
    for (i, row) in aug.f_x.iter().enumerate() {
        for (j, &e) in row.iter().enumerate() {
            if !g.is_num(e, 0.0) {
                places.push((i, j));
                roots.push(e);
            }
        }
    }
    let (lets, exprs) = block(g, &roots, &leaf(ctx.plant, aug), ctx.sp);
    let ops = lets.iter().chain(&exprs).map(op_count).sum();
    let (fv, jv) = exprs.split_at(aug.f.len());
    let sets = places
        .iter()
        .zip(jv)
        .map(|(&(i, j), e)| quote!(m[#i][#j] = #e;));
    let body = quote! {
        #(#lets)*
        let mut m = [[0.0; N_AUG]; N_AUG];
        #(#sets)*
        ([#(#fv),*], m)
    };
    let args = super::mark_unused(&aug_args(ctx.sp), &body);
    let tokens = quote! {
        /// f_aug and ∂f_aug/∂x_aug together, for the filters' RK4 stages.
        #[inline]
        pub fn f_aug_and_jacobian(#args) -> ([#real; N_AUG], [[#real; N_AUG]; N_AUG]) {
            #body
        }
    };
    (tokens, ops)
}

/// Arithmetic operations in emitted code (its `+ - * /` tokens).
fn op_count(ts: &TokenStream) -> usize {
    ts.clone()
        .into_iter()
        .map(|t| match t {
            proc_macro2::TokenTree::Punct(p) => usize::from("+-*/".contains(p.as_char())),
            proc_macro2::TokenTree::Group(g) => op_count(&g.stream()),
            _ => 0,
        })
        .sum()
}

/// The operations of the runtime's composed prediction over `aug`: four `f_aug_and_jacobian`
/// (`stage` operations each), three sparse products J·(I + cM), three I + cM, the weighted sum
/// of the stage Jacobians and the identity-tail propagation (`ekf_step` and
/// `propagate_identity_tail` in ic-runtime).
fn composed_op_count(ctx: &Ctx<'_>, aug: &Augmented, stage: usize) -> usize {
    let g = &ctx.eq.dynamics.graph;
    let n = aug.n_aug;
    let k = ctx.plant.states.len();
    let nnz = aug
        .f_x
        .iter()
        .flatten()
        .filter(|&&e| !g.is_num(e, 0.0))
        .count();
    4 * stage + 3 * (2 * nnz * n) + 3 * (2 * n * n) + 8 * n * n + 2 * k * n * n + 2 * k * k * n
}

/// The largest fused prediction emitted, in operations: one straight-line function beyond this
/// (a 6-link chain's is 73,000 operations in 21,000 lines, 2 % below the composition) makes
/// rustc's unoptimised build overflow its stack, for a gain that has shrunk to nothing.
const MAX_FUSED_OPS: usize = 20_000;

/// `ekf_predict`: the EKF's whole prediction from one straight-line block (`design::fused`),
/// if it takes fewer operations than the runtime's composition of the stage functions (it does
/// when the structure it folds away outweighs the loops' economy: for the rotary pendulum, not
/// for a dense 3-link chain). `None` otherwise, and the filters compose the prediction.
fn predict_fn(
    ctx: &Ctx<'_>,
    aug: &Augmented,
    prediction: &Prediction,
    stage_ops: usize,
) -> Option<TokenStream> {
    let (g, real) = (&ctx.eq.dynamics.graph, ctx.sp.real());
    let n = aug.n_aug;
    // P's entries by their auxiliary index (`fused::cov`, the one place that lays them out).
    let entries: std::collections::HashMap<u32, (usize, usize)> = (0..n)
        .flat_map(|i| (i..n).map(move |j| (fused::cov(n, i, j), (i, j))))
        .collect();
    let model_leaf = leaf(ctx.plant, aug);
    let leaf = |v: Var| match v {
        Var::Aux(fused::HALF) => quote!(h2),
        Var::Aux(fused::FULL) => quote!(h),
        Var::Aux(fused::SIXTH) => quote!(h6),
        Var::Aux(k) => match entries.get(&k) {
            Some((i, j)) => quote!(cov[#i][#j]),
            None => quote!(#real::NAN),
        },
        other => model_leaf(other),
    };
    let mut roots = prediction.x.clone();
    roots.extend(prediction.p.iter().map(|&(_, e)| e));
    let (lets, exprs) = block(g, &roots, &leaf, ctx.sp);
    let fused_ops = lets.iter().chain(&exprs).map(op_count).sum::<usize>();
    let composed_ops = composed_op_count(ctx, aug, stage_ops);
    if fused_ops >= composed_ops || fused_ops > MAX_FUSED_OPS {
        return None;
    }
    let (xs, ps) = exprs.split_at(n);
    let sets = prediction.p.iter().zip(ps).map(|(&((i, j), _), e)| {
        if i == j {
            quote!(out[#i][#j] = #e;)
        } else {
            quote!(out[#i][#j] = #e; out[#j][#i] = out[#i][#j];)
        }
    });
    let body = quote! {
        #(#lets)*
        let mut out = [[0.0; N_AUG]; N_AUG];
        #(#sets)*
        ([#(#xs),*], out)
    };
    // The half and sixth steps of RK4, where the stages read them.
    let (half, sixth) = (format_ident!("h2"), format_ident!("h6"));
    let steps = match (super::reads(&body, &half), super::reads(&body, &sixth)) {
        (true, true) => quote!(let (h2, h6) = (0.5 * h, h / 6.0);),
        (true, false) => quote!(let h2 = 0.5 * h;),
        (false, true) => quote!(let h6 = h / 6.0;),
        (false, false) => TokenStream::new(),
    };
    let args = quote!(x: &[#real; N_AUG], cov: &[[#real; N_AUG]; N_AUG], u: &[#real; super::N_INPUTS], p: &super::Params, h: #real);
    let args = super::mark_unused(&args, &quote!(#steps #body));
    let cost = format!(" {fused_ops} arithmetic operations, against about {composed_ops} for the runtime's composition of `f_aug_and_jacobian`; `Model::predict` uses it.");
    Some(quote! {
        /// The EKF prediction (3.78)–(3.80) as one straight-line routine: x⁻ = RK4(x, u, h) and
        /// F P Fᵀ for its exact Jacobian F = ∂x⁻/∂x, with every structural zero of the stages,
        /// their products and F folded away. `cov` must be symmetric: only its upper triangle
        /// is read, and the result is exactly symmetric.
        ///
        #[doc = #cost]
        #[inline]
        pub fn ekf_predict(#args) -> ([#real; N_AUG], [[#real; N_AUG]; N_AUG]) {
            #steps
            #body
        }
    })
}

/// The runtime's `Model` over the augmented functions, with the structure the filters can
/// exploit: the sparse Jacobian product, the identity tail of the parameter block, the output
/// as a state selection where it is one, and the parameters' bounds.
fn model_impl(ctx: &Ctx<'_>, c: &ir::Controller, aug: &Augmented, fused: bool) -> TokenStream {
    let (g, real, rt) = (&ctx.eq.dynamics.graph, ctx.sp.real(), ctx.sp.rt());
    let plant = ctx.plant;
    // y = x[idx]: the update can read P's columns instead of multiplying by H.
    let selection: Option<Vec<usize>> = aug
        .h
        .iter()
        .map(|&id| match g.node(id) {
            crate::sym::Node::Var(Var::State(i)) => Some(*i as usize),
            _ => None,
        })
        .collect();
    let output_states = selection.map(|idx| {
        quote! {
            fn output_states(&self) -> Option<[usize; super::N_OUTPUTS]> {
                Some([#(#idx),*])
            }
        }
    });
    let n = plant.states.len();
    let bounds = aug.estimated.iter().enumerate().filter_map(|(k, &pi)| {
        let (lo, hi) = plant.params[pi].bounds?;
        let scale = if aug.reading == ParamReading::Factor {
            c.params[pi]
        } else {
            1.0
        };
        let (lo, hi) = (number(lo / scale), number(hi / scale));
        let idx = n + k;
        Some(quote!(#idx => Some((#lo, #hi)),))
    });
    let sparse_products = sparse_products(ctx, aug);
    let predict = fused.then(|| predict_impl(ctx.sp));
    quote! {
        /// The augmented model for the runtime's EKF/UKF, with the exact Jacobians above.
        #[derive(Clone, Copy, Debug)]
        pub struct Model {
            /// Values of the parameters that are not estimated.
            pub params: super::Params,
        }
        impl #rt::estimate::Model<N_AUG, { super::N_INPUTS }, { super::N_OUTPUTS }> for Model {
            // Inlined into the runtime's RK4 on hosts (the UKF's 4 × (2n + 1) evaluations per
            // step): called, f returns its state through memory, and with AVX the stages' 32-byte
            // loads of those scalar stores cannot be forwarded (docs/performance.md, "The AVX
            // build"). On bare metal the compiler decides: there text is the budget.
            #[cfg_attr(not(target_os = "none"), inline)]
            fn f(&self, x: &nalgebra::SVector<#real, N_AUG>, u: &nalgebra::SVector<#real, { super::N_INPUTS }>) -> nalgebra::SVector<#real, N_AUG> {
                nalgebra::SVector::from(f_aug(&(*x).into(), &(*u).into(), &self.params))
            }
            fn h(&self, x: &nalgebra::SVector<#real, N_AUG>) -> nalgebra::SVector<#real, { super::N_OUTPUTS }> {
                let u = [0.0; super::N_INPUTS];
                nalgebra::SVector::from(h_aug(&(*x).into(), &u, &self.params))
            }
            fn f_x(&self, x: &nalgebra::SVector<#real, N_AUG>, u: &nalgebra::SVector<#real, { super::N_INPUTS }>) -> nalgebra::SMatrix<#real, N_AUG, N_AUG> {
                let m = f_aug_x(&(*x).into(), &(*u).into(), &self.params);
                nalgebra::SMatrix::from_fn(|i, j| m[i][j])
            }
            fn f_and_f_x(&self, x: &nalgebra::SVector<#real, N_AUG>, u: &nalgebra::SVector<#real, { super::N_INPUTS }>) -> (nalgebra::SVector<#real, N_AUG>, nalgebra::SMatrix<#real, N_AUG, N_AUG>) {
                let (f, m) = f_aug_and_jacobian(&(*x).into(), &(*u).into(), &self.params);
                (nalgebra::SVector::from(f), nalgebra::SMatrix::from_fn(|i, j| m[i][j]))
            }
            fn f_and_f_x_mul(&self, x: &nalgebra::SVector<#real, N_AUG>, u: &nalgebra::SVector<#real, { super::N_INPUTS }>, m: &nalgebra::SMatrix<#real, N_AUG, N_AUG>) -> (nalgebra::SVector<#real, N_AUG>, nalgebra::SMatrix<#real, N_AUG, N_AUG>) {
                let (f, j) = f_aug_and_jacobian(&(*x).into(), &(*u).into(), &self.params);
                let mut out = nalgebra::SMatrix::<#real, N_AUG, N_AUG>::zeros();
                for c in 0..N_AUG {
                    #(#sparse_products)*
                }
                (nalgebra::SVector::from(f), out)
            }
            #predict
            fn propagate(&self, f: &nalgebra::SMatrix<#real, N_AUG, N_AUG>, p: &nalgebra::SMatrix<#real, N_AUG, N_AUG>) -> nalgebra::SMatrix<#real, N_AUG, N_AUG> {
                #rt::estimate::propagate_identity_tail::<N_AUG, { super::N_STATES }>(f, p)
            }
            fn h_x(&self, x: &nalgebra::SVector<#real, N_AUG>) -> nalgebra::SMatrix<#real, { super::N_OUTPUTS }, N_AUG> {
                let u = [0.0; super::N_INPUTS];
                let m = h_aug_x(&(*x).into(), &u, &self.params);
                nalgebra::SMatrix::from_fn(|i, j| m[i][j])
            }
            fn bounds(&self, i: usize) -> Option<(#real, #real)> {
                match i {
                    #(#bounds)*
                    _ => None,
                }
            }
            #output_states
        }
    }
}

/// `Model::predict` over the fused `ekf_predict`.
fn predict_impl(sp: Spelling) -> TokenStream {
    let real = sp.real();
    quote! {
        fn predict(&self, x: &nalgebra::SVector<#real, N_AUG>, cov: &nalgebra::SMatrix<#real, N_AUG, N_AUG>, u: &nalgebra::SVector<#real, { super::N_INPUTS }>, h: #real) -> Option<(nalgebra::SVector<#real, N_AUG>, nalgebra::SMatrix<#real, N_AUG, N_AUG>)> {
            // nalgebra stores columns: `cov.data.0[j][i]` is P[i][j], which for a symmetric P
            // is the row-major array `ekf_predict` reads, and its symmetric result is
            // stored back the same way, without a copy in either direction.
            let (xn, pn) = ekf_predict(&(*x).into(), &cov.data.0, &(*u).into(), &self.params, h);
            Some((nalgebra::SVector::from(xn), nalgebra::SMatrix::from_data(nalgebra::ArrayStorage(pn))))
        }
    }
}

/// (∂f/∂x · m)[i][c] over the structural non-zeros of ∂f/∂x only; unit entries need no multiply.
fn sparse_products(ctx: &Ctx<'_>, aug: &Augmented) -> Vec<TokenStream> {
    let g = &ctx.eq.dynamics.graph;
    aug.f_x
        .iter()
        .enumerate()
        .filter_map(|(i, row)| {
            let terms: Vec<TokenStream> = row
                .iter()
                .enumerate()
                .filter(|(_, &e)| !g.is_num(e, 0.0))
                .map(|(k, &e)| {
                    if g.is_num(e, 1.0) {
                        quote!(m[(#k, c)])
                    } else {
                        quote!(j[#i][#k] * m[(#k, c)])
                    }
                })
                .collect();
            (!terms.is_empty()).then(|| quote!(out[(#i, c)] = #(#terms)+*;))
        })
        .collect()
}

/// The doc line of a shared augmented model: what it estimates besides the state (parameters,
/// input disturbances, output biases), each by name.
fn augmented_doc(
    plant: &crate::ir::Plant,
    e: &crate::ir::Estimator,
    estimated: &[String],
    reading: &str,
) -> String {
    let mut parts = Vec::new();
    if !estimated.is_empty() {
        parts.push(format!("{} (held as {reading})", estimated.join(", ")));
    }
    let named = |names: &[String], idx: &[usize]| -> Vec<String> {
        idx.iter()
            .map(|&i| names.get(i).map_or("?".into(), |n| format!("`{n}`")))
            .collect()
    };
    let inputs = named(&plant.inputs, &e.disturbances);
    if !inputs.is_empty() {
        parts.push(format!("a disturbance on {}", inputs.join(", ")));
    }
    let outputs = named(&plant.outputs, &e.biases);
    if !outputs.is_empty() {
        parts.push(format!("a bias on {}", outputs.join(", ")));
    }
    if parts.is_empty() {
        return " The model the estimator runs on: the plant's state alone, nothing augmented; shared by the controllers that use it.".into();
    }
    format!(
        " The augmented model (3.77) estimating {} with the state, shared by the controllers that use it.",
        parts.join("; ")
    )
}
