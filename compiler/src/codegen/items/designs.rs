//! Constants that controllers share, emitted once each in a module at the crate root that each
//! of the controllers' `design` submodules re-exports: the design model and weights (`A0`,
//! `B0`, `C0`, `LQR_Q`, `LQR_R`) of every controller designed on the same linearisation with
//! the same weights, in `linear_K`, and the offline design (`DESIGN_*`) of every controller
//! designed alike (the same law, weights and parameters), in `design_K`.

use proc_macro2::TokenStream;
use quote::{format_ident, quote};

/// What a family of shared modules holds.
#[derive(Clone, Copy)]
pub(super) enum Family {
    /// `linear_K`: the design model and the LQR weights.
    Linear,
    /// `design_K`: the discrete offline design.
    Design,
}

impl Family {
    fn prefix(self) -> &'static str {
        match self {
            Family::Linear => crate::names::LINEAR_PREFIX,
            Family::Design => crate::names::DESIGN_PREFIX,
        }
    }

    fn what(self) -> &'static str {
        match self {
            Family::Linear => {
                "The design model (the design plant linearised at the design parameters) and the LQR weights"
            }
            Family::Design => {
                "The offline design (icc's, in f64, at the design parameters)"
            }
        }
    }
}

/// One shared module: its constants, their text (what two are compared by) and the
/// controllers that use it.
pub(super) struct Shared {
    key: String,
    consts: Vec<TokenStream>,
    users: Vec<String>,
}

/// The `use` of controller `name`'s constants of `family`: the module of the first controller
/// with the same constants, or a new one (pushed to `modules`).
pub(super) fn shared(
    modules: &mut Vec<Shared>,
    family: Family,
    name: &str,
    consts: Vec<TokenStream>,
) -> TokenStream {
    let key: String = consts.iter().map(|c| c.to_string() + "\n").collect();
    let k = match modules.iter().position(|d| d.key == key) {
        Some(k) => k,
        None => {
            modules.push(Shared {
                key,
                consts,
                users: Vec::new(),
            });
            modules.len() - 1
        }
    };
    modules[k].users.push(name.to_string());
    let module = format_ident!("{}{}", family.prefix(), k);
    quote!(pub use super::super::#module::*;)
}

/// The shared modules of `family`, each naming the controllers that use it.
pub(super) fn modules(family: Family, modules: &[Shared]) -> Vec<TokenStream> {
    modules
        .iter()
        .enumerate()
        .map(|(k, shared)| {
            let module = format_ident!("{}{}", family.prefix(), k);
            let consts = &shared.consts;
            let users: Vec<String> = shared.users.iter().map(|u| format!("`{u}`")).collect();
            let doc = format!(
                " {} of the controllers {}: constants their `new()` assembles.",
                family.what(),
                users.join(", ")
            );
            quote! {
                #[doc = #doc]
                pub mod #module {
                    #(#consts)*
                }
            }
        })
        .collect()
}
