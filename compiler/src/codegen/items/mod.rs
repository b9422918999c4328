//! The items of a generated crate, one fragment each.

use proc_macro2::{TokenStream, TokenTree};
use quote::{format_ident, quote};

mod designs;
mod doc;
mod estimator;
mod indices;

use super::emit_expr::{block, number, Leaf};
use super::scalar::Spelling;
use crate::design::{Apart, Designed, Equations};
use crate::ir;
use crate::sym::{Graph, Id, Var};
use designs::Family;

use crate::names::ident;

fn names(list: &[String]) -> TokenStream {
    quote!([#(#list),*])
}

/// The signature of a generated function.
struct Sig<'a> {
    name: &'a str,
    doc: &'a str,
    args: &'a TokenStream,
    /// The crate's scalar.
    sp: Spelling,
}

impl Sig<'_> {
    /// The documented, inlined function returning `ret` by `body`, its unread arguments marked.
    fn function(&self, ret: TokenStream, body: TokenStream) -> TokenStream {
        let (name, doc) = (ident(self.name), self.doc);
        let args = mark_unused(self.args, &body);
        quote! {
            #[doc = #doc]
            #[inline]
            pub fn #name(#args) -> #ret {
                #body
            }
        }
    }
}

/// `args` with each parameter that `body` does not read spelled `_name`, as Rust marks an
/// argument a function does not need (a plant's functions share one signature).
pub(super) fn mark_unused(args: &TokenStream, body: &TokenStream) -> TokenStream {
    let mut at_start = true;
    let mut out = TokenStream::new();
    for t in args.clone() {
        let next_starts = matches!(&t, TokenTree::Punct(p) if p.as_char() == ',');
        match t {
            TokenTree::Ident(id) if at_start && !reads(body, &id) => {
                out.extend([TokenTree::Ident(format_ident!("_{}", id))]);
            }
            other => out.extend([other]),
        }
        at_start = next_starts;
    }
    out
}

/// Whether `body` reads the variable `name`: the identifier, not after a `.` (`p.x` is a field).
pub(super) fn reads(body: &TokenStream, name: &proc_macro2::Ident) -> bool {
    let mut after_dot = false;
    for t in body.clone() {
        let hit = match &t {
            TokenTree::Ident(id) => !after_dot && id == name,
            TokenTree::Group(g) => reads(&g.stream(), name),
            TokenTree::Punct(_) | TokenTree::Literal(_) => false,
        };
        if hit {
            return true;
        }
        after_dot = matches!(&t, TokenTree::Punct(p) if p.as_char() == '.');
    }
    false
}

/// A function returning `[f64; len]` from symbolic roots.
fn vector_fn(
    sig: Sig<'_>,
    len: &TokenStream,
    graph: &Graph,
    roots: &[Id],
    leaf: Leaf<'_>,
) -> TokenStream {
    let real = sig.sp.real();
    let (lets, exprs) = block(graph, roots, leaf, sig.sp);
    let body = quote! {
        #(#lets)*
        [#(#exprs),*]
    };
    sig.function(quote!([#real; #len]), body)
}

/// A function returning a row-major `[[f64; cols]; rows]`; only non-zero entries are computed.
fn matrix_fn(
    sig: Sig<'_>,
    dims: (&TokenStream, &TokenStream),
    graph: &Graph,
    entries: &[Vec<Id>],
    leaf: Leaf<'_>,
) -> TokenStream {
    let (real, (rows, cols)) = (sig.sp.real(), dims);
    let mut places = Vec::new();
    let mut roots = Vec::new();
    for (i, row) in entries.iter().enumerate() {
        for (j, &e) in row.iter().enumerate() {
            if !graph.is_num(e, 0.0) {
                places.push((i, j));
                roots.push(e);
            }
        }
    }
    let (lets, exprs) = block(graph, &roots, leaf, sig.sp);
    let body = if places.is_empty() {
        quote!([[0.0; #cols]; #rows])
    } else {
        let sets = places
            .iter()
            .zip(&exprs)
            .map(|(&(i, j), e)| quote!(m[#i][#j] = #e;));
        quote! {
            let mut m = [[0.0; #cols]; #rows];
            #(#lets)*
            #(#sets)*
            m
        }
    };
    sig.function(quote!([[#real; #cols]; #rows]), body)
}

struct Ctx<'a> {
    model: &'a Designed,
    plant: &'a ir::Plant,
    /// What the design stage built of the plant for printing.
    eq: &'a Equations,
    /// The modules of the augmented models printed so far, by index in `eq.estimations`.
    shared: Vec<TokenStream>,
    /// Offline designs shared by several controllers.
    designs: Vec<designs::Shared>,
    /// Design models and weights shared by several controllers.
    linears: Vec<designs::Shared>,
    /// The crate's own name, as its doc-tested examples `use` it.
    crate_name: &'a str,
    /// The crate's scalar.
    sp: Spelling,
}

/// `array[i + offset]`, the emitted read of an indexed symbol.
fn at(array: &str, i: u32, offset: usize) -> TokenStream {
    let array = format_ident!("{}", array);
    let i = i as usize + offset;
    quote!(#array[#i])
}

/// `p.<name>`: how generated code reads parameter i.
pub fn param_leaf(plant: &ir::Plant, i: u32) -> TokenStream {
    let name = ident(&plant.params[i as usize].name);
    quote!(p.#name)
}

/// The header's account of how `f` computes q̈, with the operation count of every form
/// considered (the cheapest explicit one is used).
fn forward_note(forward: &crate::mechanics::Forward) -> String {
    let costs: Vec<String> = forward
        .costs
        .iter()
        .map(|(m, ops)| format!("{}: {ops}", m.describe()))
        .collect();
    format!(
        "\n\n `f` computes q̈ by {} (operations per call, CSE'd: {}).",
        forward.chosen.describe(),
        costs.join("; ")
    )
}

/// The crate's header text and its items (for `src/model.rs`).
pub fn crate_tokens(
    model: &Designed,
    plant_idx: ir::PlantId,
    source: &str,
    crate_name: &str,
    sp: Spelling,
) -> Result<(String, TokenStream), String> {
    let plant = &model.plants[plant_idx];
    let mut ctx = Ctx {
        model,
        plant,
        eq: model.equations(plant_idx),
        shared: Vec::new(),
        designs: Vec::new(),
        linears: Vec::new(),
        crate_name,
        sp,
    };
    let mut header = format!(
        " GENERATED by icc {} from `{source}` — DO NOT EDIT.\n\n Plant `{}` ({}): {}, {}, {}, {}.\n Regenerate with `icc build {source}`.",
        env!("CARGO_PKG_VERSION"),
        plant.name,
        plant.kind_name(),
        count(plant.states.len(), "state"),
        count(plant.inputs.len(), "input"),
        count(plant.outputs.len(), "output"),
        count(plant.params.len(), "parameter")
    );
    if let Some(forward) = &ctx.eq.dynamics.forward {
        header.push_str(&forward_note(forward));
    }
    if model.controllers.iter().any(|c| c.plant == plant_idx) {
        for line in doc::signals_and_life_cycle(plant) {
            header.push('\n');
            header.push_str(&line);
        }
    }
    let sizes = sizes(plant);
    let index_modules = indices::modules(plant);
    let params = params_struct(plant, sp);
    let dynamics = dynamics_fns(&ctx)?;
    let linear = linear_fns(&ctx)?;
    let controllers: Vec<TokenStream> = model
        .controller_ids()
        .filter(|&ci| model.controllers[ci.0].plant == plant_idx)
        .map(|ci| controller_module(&mut ctx, ci))
        .collect::<Result<_, _>>()?;
    let shared = &ctx.shared;
    let linears = designs::modules(Family::Linear, &ctx.linears);
    let designs = designs::modules(Family::Design, &ctx.designs);
    let items = quote! {
        #sizes
        #index_modules
        #params
        #dynamics
        #linear
        #(#shared)*
        #(#linears)*
        #(#designs)*
        #(#controllers)*
    };
    Ok((header, items))
}

fn sizes(plant: &ir::Plant) -> TokenStream {
    let (n, m, p, np) = (
        plant.states.len(),
        plant.inputs.len(),
        plant.outputs.len(),
        plant.params.len(),
    );
    let (sn, inn, on) = (
        names(&plant.states),
        names(&plant.inputs),
        names(&plant.outputs),
    );
    let pn = names(
        &plant
            .params
            .iter()
            .map(|q| q.name.clone())
            .collect::<Vec<_>>(),
    );
    // One unit per quantity: what `check` found, "" where the dimension is unknown.
    let units = |v: &[String], len: usize| {
        let list: Vec<String> = (0..len)
            .map(|i| v.get(i).cloned().unwrap_or_default())
            .collect();
        names(&list)
    };
    let u = &plant.units;
    let (su, iu, ou, pu) = (
        units(&u.states, n),
        units(&u.inputs, m),
        units(&u.outputs, p),
        units(&u.params, np),
    );
    quote! {
        /// Number of states.
        pub const N_STATES: usize = #n;
        /// Number of inputs.
        pub const N_INPUTS: usize = #m;
        /// Number of outputs.
        pub const N_OUTPUTS: usize = #p;
        /// Number of parameters φ.
        pub const N_PARAMS: usize = #np;
        /// State names, in order.
        pub const STATE_NAMES: [&str; #n] = #sn;
        /// Input names.
        pub const INPUT_NAMES: [&str; #m] = #inn;
        /// Output names.
        pub const OUTPUT_NAMES: [&str; #p] = #on;
        /// Parameter names.
        pub const PARAM_NAMES: [&str; #np] = #pn;
        /// The SI unit of each state, as `icc check` inferred or the model declared it ("rad"
        /// for any dimensionless signal, "" where unknown). Every value in this crate is in SI.
        pub const STATE_UNITS: [&str; #n] = #su;
        /// The SI unit of each input (the command `u` that `step` returns).
        pub const INPUT_UNITS: [&str; #m] = #iu;
        /// The SI unit of each output (the measurement `y` and the reference `w` of `step`).
        pub const OUTPUT_UNITS: [&str; #p] = #ou;
        /// The SI unit of each parameter ("1": dimensionless).
        pub const PARAM_UNITS: [&str; #np] = #pu;
    }
}

fn params_struct(plant: &ir::Plant, sp: Spelling) -> TokenStream {
    let real = sp.real();
    let fields: Vec<_> = plant.params.iter().map(|q| ident(&q.name)).collect();
    let docs: Vec<String> = plant
        .params
        .iter()
        .enumerate()
        .map(|(i, q)| {
            format!(
                "`{}`, nominal {} {}{}",
                q.name,
                q.value,
                match plant.units.params.get(i).map(String::as_str) {
                    None | Some("") => "(SI)",
                    Some("1") => "(dimensionless)",
                    Some(unit) => unit,
                },
                if q.estimable { ", estimable" } else { "" }
            )
        })
        .collect();
    let value_set = |values: &[f64]| {
        let vals = values.iter().map(|&v| number(v));
        quote!(Params { #(#fields: #vals),* })
    };
    let nominal = value_set(&plant.param_values(None));
    let sets = plant.param_sets.keys().map(|name| {
        let c = format_ident!("{}", name.to_uppercase());
        let v = value_set(&plant.param_values(Some(name)));
        let doc = format!("Parameter set `{name}`.");
        quote!(#[doc = #doc] pub const #c: Params = #v;)
    });
    let n = plant.params.len();
    let indices = (0..n).map(proc_macro2::Literal::usize_unsuffixed);
    quote! {
        /// The plant's parameters φ, in SI units.
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct Params {
            #(#[doc = #docs] pub #fields: #real,)*
        }
        impl Params {
            /// The nominal values.
            pub const NOMINAL: Params = #nominal;
            #(#sets)*
            /// The values in declaration order.
            pub fn to_array(&self) -> [#real; #n] {
                [#(self.#fields),*]
            }
            /// From values in declaration order.
            pub const fn from_array(a: &[#real; #n]) -> Params {
                let _ = a;
                Params { #(#fields: a[#indices]),* }
            }
        }
        impl Default for Params {
            fn default() -> Self {
                Self::NOMINAL
            }
        }
    }
}

fn dynamics_fns(ctx: &Ctx<'_>) -> Result<TokenStream, String> {
    let state = state_fns(ctx);
    let args = state_args(ctx.sp);
    let h = vector_fn(
        Sig {
            sp: ctx.sp,
            name: "h",
            doc: " y = h(x, u, φ): the measured outputs.",
            args: &args,
        },
        &quote!(N_OUTPUTS),
        &ctx.eq.dynamics.graph,
        &ctx.eq.dynamics.h,
        &state_leaf(ctx.plant),
    );
    let mut out = TokenStream::new();
    if let Some(mech) = &ctx.eq.dynamics.mechanical {
        out.extend(mechanical_fns(ctx, mech));
    }
    if let (Some(rnea), Some(aba)) = (&ctx.eq.rnea, &ctx.eq.aba) {
        out.extend(rnea_fn(ctx, rnea));
        out.extend(aba_fn(ctx, aba));
    }
    out.extend(state);
    out.extend(h);
    if let (Some(act), Some(map)) = (&ctx.plant.actuator, &ctx.eq.actuator) {
        out.extend(actuator_fns(ctx, act, map));
    }
    Ok(out)
}

/// The arguments of the plant's functions and their use (which silences unused ones).
fn state_args(sp: Spelling) -> TokenStream {
    let real = sp.real();
    quote!(x: &[#real; N_STATES], u: &[#real; N_INPUTS], p: &Params)
}

/// How the plant's functions read a symbol: states, inputs, parameters, and a mechanical
/// plant's coordinates and velocities as the two halves of x.
fn state_leaf(plant: &ir::Plant) -> impl Fn(Var) -> TokenStream + '_ {
    let n = plant.states.len();
    let (states, inputs) = (
        indices::constants(&plant.states),
        indices::constants(&plant.inputs),
    );
    let (s, i) = (quote!(state::), quote!(input::));
    move |v| match v {
        Var::State(k) | Var::Coord(k) => indices::at(states.as_deref(), &s, "x", k as usize),
        Var::Vel(k) => indices::at(states.as_deref(), &s, "x", k as usize + n / 2),
        Var::Input(j) => indices::at(inputs.as_deref(), &i, "u", j as usize),
        Var::Param(k) => param_leaf(plant, k),
        Var::Acc(_) | Var::Aux(_) => quote!(0.0),
    }
}

/// `mass_matrix`, `rhs` and `gravity` of M(q) q̈ = rhs.
fn mechanical_fns(ctx: &Ctx<'_>, mech: &crate::mechanics::Mechanical) -> TokenStream {
    let real = ctx.sp.real();
    let plant = ctx.plant;
    let args = state_args(ctx.sp);
    let leaf = state_leaf(plant);
    let g = &ctx.eq.dynamics.graph;
    let mut out = TokenStream::new();
    let k = mech.n;
    let kk = quote!(#k);
    let is_chain = plant.chain().is_some();
    if is_chain && k > crate::mechanics::MAX_EXPLICIT {
        // A large chain: M written out symbolically grows like N³ in code (and overflows
        // rustc's debug-info pass near N = 24); its columns from the unrolled RNEA,
        // M e_j = τ(q, 0, e_j) − G(q), keep the code linear in N at O(N²) work.
        out.extend(quote! {
            /// M(q) of M q̈ + C(q, q̇) q̇ + G(q) = 𝒯 (thesis (4.1)), column by column from the
            /// recursive Newton–Euler algorithm: M e_j = τ(q, 0, e_j) − τ(q, 0, 0).
            pub fn mass_matrix(x: &[#real; N_STATES], _u: &[#real; N_INPUTS], p: &Params) -> [[#real; #k]; #k] {
                let mut q = [0.0; #k];
                q.copy_from_slice(&x[..#k]);
                let zero = [0.0; #k];
                let g = rnea(&q, &zero, &zero, p);
                let mut m = [[0.0; #k]; #k];
                for j in 0..#k {
                    let mut e = [0.0; #k];
                    e[j] = 1.0;
                    let col = rnea(&q, &zero, &e, p);
                    for i in 0..#k {
                        m[i][j] = col[i] - g[i];
                    }
                }
                m
            }
        });
    } else {
        out.extend(matrix_fn(
            Sig {
                sp: ctx.sp,
                name: "mass_matrix",
                doc: " M(q) of M q̈ + C(q, q̇) q̇ + G(q) = 𝒯 (thesis (4.1), (5.1)).",
                args: &args,
            },
            (&kk, &kk),
            g,
            &mech.mass,
            &leaf,
        ));
    }
    out.extend(vector_fn(
        Sig {
            sp: ctx.sp,
            name: "rhs",
            doc: " 𝒯 − C(q, q̇) q̇ − G(q): the right-hand side of M q̈ = rhs.",
            args: &args,
        },
        &kk,
        g,
        &mech.rhs,
        &leaf,
    ));
    out.extend(vector_fn(
        Sig {
            sp: ctx.sp,
            name: "gravity",
            doc: " G(q), the gravity terms (4.14) with q̇ = q̈ = 0.",
            args: &args,
        },
        &kk,
        g,
        &mech.gravity,
        &leaf,
    ));
    out
}

/// `aba`: q̈(q, q̇, τ) of a chain or tree by the articulated-body algorithm, unrolled, with an
/// effort for every joint (the bench's and a user's forward dynamics, whichever form `f` uses).
fn aba_fn(ctx: &Ctx<'_>, aba: &Apart) -> TokenStream {
    let doc = " Joint accelerations q̈(q, q̇, τ) by Featherstone's articulated-body algorithm, unrolled: τ has an effort (torque or force) for every joint, actuated or not.";
    // The efforts are this function's own arguments; `Var::Acc` carries them (q̈ is the result).
    chain_fn(ctx, aba, ("aba", doc, "tau"))
}

/// `rnea`: τ(q, q̇, q̈) of a chain by the recursive Newton–Euler algorithm (App. B), unrolled.
fn rnea_fn(ctx: &Ctx<'_>, rnea: &Apart) -> TokenStream {
    let doc = " Joint torques τ(q, q̇, q̈) by the recursive Newton–Euler algorithm (thesis App. B, (B.1)–(B.4)); with q̇ = q̈ = 0 they are the gravity-compensating torques u_ss of (4.14).";
    chain_fn(ctx, rnea, ("rnea", doc, "qdd"))
}

/// A chain function `name(q, qd, x, p) -> [f64; N]` of the design stage's expressions, over
/// `Var::Coord`, `Var::Vel` and, for its third argument `x`, `Var::Acc`.
fn chain_fn(ctx: &Ctx<'_>, values: &Apart, (name, doc, x): (&str, &str, &str)) -> TokenStream {
    let real = ctx.sp.real();
    let plant = ctx.plant;
    let k = values.roots.len();
    let leaf = |v: Var| -> TokenStream {
        match v {
            Var::Coord(i) => at("q", i, 0),
            Var::Vel(i) => at("qd", i, 0),
            Var::Acc(i) => at(x, i, 0),
            Var::Param(j) => param_leaf(plant, j),
            _ => quote!(0.0),
        }
    };
    let third = format_ident!("{}", x);
    let args = quote!(q: &[#real; #k], qd: &[#real; #k], #third: &[#real; #k], p: &Params);
    vector_fn(
        Sig {
            sp: ctx.sp,
            name,
            doc,
            args: &args,
        },
        &quote!(#k),
        &values.graph,
        &values.roots,
        &leaf,
    )
}

/// `f`, `f_x` and `f_u` where f is explicit; otherwise `f` by an LU solve of M(q) q̈ = rhs.
fn state_fns(ctx: &Ctx<'_>) -> TokenStream {
    let real = ctx.sp.real();
    let n = ctx.plant.states.len();
    let args = state_args(ctx.sp);
    let leaf = state_leaf(ctx.plant);
    let g = &ctx.eq.dynamics.graph;
    let ns = quote!(N_STATES);
    let mut out = TokenStream::new();
    match &ctx.eq.dynamics.f {
        Some(f) => {
            out.extend(vector_fn(
                Sig {
                    sp: ctx.sp,
                    name: "f",
                    doc: " ẋ = f(x, u, φ): the equations of motion in state form.",
                    args: &args,
                },
                &ns,
                g,
                f,
                &leaf,
            ));
            if let Some((fx, fu)) = &ctx.eq.jacobians {
                out.extend(matrix_fn(
                    Sig {
                        sp: ctx.sp,
                        name: "f_x",
                        doc: " ∂f/∂x, row-major; structural zeros are not computed.",
                        args: &args,
                    },
                    (&ns, &ns),
                    g,
                    fx,
                    &leaf,
                ));
                out.extend(matrix_fn(
                    Sig {
                        sp: ctx.sp,
                        name: "f_u",
                        doc: " ∂f/∂u, row-major.",
                        args: &args,
                    },
                    (&ns, &quote!(N_INPUTS)),
                    g,
                    fu,
                    &leaf,
                ));
            }
        }
        None => {
            let k = n / 2;
            out.extend(quote! {
                /// ẋ = f(x, u, φ): q̈ from M(q) q̈ = rhs by a fixed-size LU solve. Returns `None`
                /// if M is singular at x.
                pub fn f(x: &[#real; N_STATES], u: &[#real; N_INPUTS], p: &Params) -> Option<[#real; N_STATES]> {
                    let m = mass_matrix(x, u, p);
                    let r = rhs(x, u, p);
                    let mm = nalgebra::SMatrix::<#real, #k, #k>::from_fn(|i, j| m[i][j]);
                    let acc = mm.lu().solve(&nalgebra::SVector::<#real, #k>::from(r))?;
                    let mut out = [0.0; N_STATES];
                    for i in 0..#k {
                        out[i] = x[#k + i];
                        out[#k + i] = acc[i];
                    }
                    Some(out)
                }
            });
        }
    }
    out
}

/// `actuator`, the map from the model input to the physical command, and its limits.
fn actuator_fns(ctx: &Ctx<'_>, act: &ir::Actuator, map: &Apart) -> TokenStream {
    let real = ctx.sp.real();
    let plant = ctx.plant;
    let args = state_args(ctx.sp);
    let leaf = state_leaf(plant);
    let mut out = TokenStream::new();
    let doc = format!(
        " The actuator map: the physical command `{}` that realises input `{}` (thesis (5.13)).",
        act.name, plant.inputs[act.input]
    );
    out.extend(vector_fn(
        Sig {
            sp: ctx.sp,
            name: "actuator",
            doc: &doc,
            args: &args,
        },
        &quote!(1),
        &map.graph,
        &map.roots,
        &leaf,
    ));
    if let Some((lo, hi)) = act.limit {
        let (lo, hi) = (number(lo), number(hi));
        out.extend(quote! {
            /// Saturation limits of the actuator command.
            pub const ACTUATOR_LIMIT: (#real, #real) = (#lo, #hi);
        });
    }
    out
}

fn linear_fns(ctx: &Ctx<'_>) -> Result<TokenStream, String> {
    let real = ctx.sp.real();
    let plant = ctx.plant;
    let lin = ctx
        .eq
        .nominal()
        .ok_or_else(|| format!("internal error: plant `{}` was not linearised", plant.name))?;
    let xeq: Vec<TokenStream> = lin.equilibrium.x.iter().map(|&v| number(v)).collect();
    let ueq: Vec<TokenStream> = lin.equilibrium.u.iter().map(|&v| number(v)).collect();
    let yeq: Vec<TokenStream> = lin.equilibrium.y.iter().map(|&v| number(v)).collect();
    let mut out = quote! {
        /// The equilibrium state x_eq at the nominal parameters (as declared, with the states
        /// the trim solves for).
        pub const X_EQ: [#real; N_STATES] = [#(#xeq),*];
        /// The input that holds x_eq at the nominal parameters (u_ss of (4.14) for chains).
        pub const U_EQ: [#real; N_INPUTS] = [#(#ueq),*];
        /// The outputs at the equilibrium, h(x_eq, u_eq), at the nominal parameters.
        pub const Y_EQ: [#real; N_OUTPUTS] = [#(#yeq),*];
    };
    let args = quote!(p: &Params);
    let leaf = |v: Var| match v {
        Var::Param(k) => param_leaf(plant, k),
        _ => quote!(0.0),
    };
    if let (Some(a), Some(b)) = (&lin.a_sym, &lin.b_sym) {
        let g = &ctx.eq.dynamics.graph;
        out.extend(matrix_fn(Sig { sp: ctx.sp, name: "a_matrix", doc: " A(φ) at the equilibrium, rebuilt at each event from the estimated parameters (3.104).", args: &args }, (&quote!(N_STATES), &quote!(N_STATES)), g, a, &leaf));
        out.extend(matrix_fn(
            Sig {
                sp: ctx.sp,
                name: "b_matrix",
                doc: " B(φ) at the equilibrium (3.104).",
                args: &args,
            },
            (&quote!(N_STATES), &quote!(N_INPUTS)),
            g,
            b,
            &leaf,
        ));
    }
    Ok(out)
}

/// The Cargo package name of a plant's generated crate (`icc-gen-rotpen`).
pub fn package_name(plant: &ir::Plant) -> String {
    format!("icc-gen-{}", plant.name.replace('_', "-"))
}

/// `1 input`, `2 inputs`.
fn count(n: usize, noun: &str) -> String {
    format!("{n} {noun}{}", if n == 1 { "" } else { "s" })
}

/// The Rust name of the generated crate (`icc-gen-rotpen` → `icc_gen_rotpen`).
pub fn crate_name(plant: &ir::Plant) -> String {
    package_name(plant).replace('-', "_")
}

fn controller_module(ctx: &mut Ctx<'_>, ci: ir::ControllerId) -> Result<TokenStream, String> {
    let real = ctx.sp.real();
    let model = ctx.model;
    let c = &model.controllers[ci.0];
    let name = ident(&c.name);
    let sample = number(c.sample);
    let delay = number(c.delay);
    let design = model.design(ci);
    let observer = design.offline.observer.is_some();
    let doc = doc::controller_doc(
        ctx.plant,
        c,
        doc::Facts {
            explicit_f: ctx.eq.dynamics.f.is_some(),
            observer,
            sp: ctx.sp,
        },
        ctx.crate_name,
    );
    let safe = c.safe_output.iter().map(|&v| number(v));
    let design_params = {
        let vals = c.params.iter().map(|&v| number(v));
        quote!(super::Params::from_array(&[#(#vals),*]))
    };
    let (estimated, estimation) = match &c.estimator {
        Some(e) if e.kind.is_nonlinear() => estimator::estimator_items(ctx, ci, e)?,
        _ => (TokenStream::new(), TokenStream::new()),
    };
    let has_aug = !estimation.is_empty();
    let has_a_of_phi = ctx.eq.dynamics.differentiable_f().is_some();
    let parts =
        crate::codegen::controller::controller_items(ctx.model, ci, has_aug, has_a_of_phi, ctx.sp)?;
    let linear = designs::shared(&mut ctx.linears, Family::Linear, &c.name, parts.linear);
    let shared = designs::shared(&mut ctx.designs, Family::Design, &c.name, parts.discrete);
    let (ready, constants) = (parts.items, parts.design);
    let design_doc = format!(
        " The design of `{}` and its estimator's constants: what [`new`] assembles, computed offline by icc in f64 at [`DESIGN_PARAMS`].",
        c.name
    );
    Ok(quote! {
        #(#[doc = #doc])*
        pub mod #name {
            /// Sample period, s.
            pub const SAMPLE: #real = #sample;
            /// The command to apply when measurements stop or a command is not finite (the
            /// model's `safe_output`, in the units of `super::INPUT_UNITS`).
            pub const SAFE_OUTPUT: [#real; super::N_INPUTS] = [#(#safe),*];
            /// The parameters the design starts from.
            pub const DESIGN_PARAMS: super::Params = #design_params;
            #estimated
            #[doc = #design_doc]
            pub mod design {
                /// Delay t_d, s.
                pub const DELAY: #real = #delay;
                #linear
                #estimation
                #shared
                #constants
            }
            use design::*;
            #ready
        }
    })
}
