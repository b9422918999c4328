//! Offline designs that controllers share: the `DESIGN_*` constants of every controller designed
//! alike (the same law, weights and parameters) are emitted once, in a module `design_K` at the
//! crate root that each of them re-exports.

use proc_macro2::TokenStream;
use quote::{format_ident, quote};

use super::Ctx;

/// One shared design: its constants, their text (what two designs are compared by) and the
/// controllers that use it.
pub(super) struct Shared {
    key: String,
    consts: Vec<TokenStream>,
    users: Vec<String>,
}

/// The `use` of controller `name`'s offline design: the module `design_K` of the first
/// controller with the same `DESIGN_*` constants, or a new one.
pub(super) fn shared(ctx: &mut Ctx<'_>, name: &str, consts: Vec<TokenStream>) -> TokenStream {
    let key: String = consts.iter().map(|c| c.to_string() + "\n").collect();
    let k = match ctx.designs.iter().position(|d| d.key == key) {
        Some(k) => k,
        None => {
            ctx.designs.push(Shared {
                key,
                consts,
                users: Vec::new(),
            });
            ctx.designs.len() - 1
        }
    };
    ctx.designs[k].users.push(name.to_string());
    let module = format_ident!("{}{}", crate::names::DESIGN_PREFIX, k);
    quote!(pub use super::super::#module::*;)
}

/// The module `design_K` of a shared offline design, naming the controllers that use it.
pub(super) fn module((k, design): (usize, &Shared)) -> TokenStream {
    let module = format_ident!("{}{}", crate::names::DESIGN_PREFIX, k);
    let consts = &design.consts;
    let users: Vec<String> = design.users.iter().map(|u| format!("`{u}`")).collect();
    let doc = format!(
        " The offline design (icc's, in f64, at the design parameters) of the controllers {}: the discrete matrices their `new()` assembles.",
        users.join(", ")
    );
    quote! {
        #[doc = #doc]
        pub mod #module {
            #(#consts)*
        }
    }
}
