//! Named indices: `state::ALPHA`, `input::TAU`, `output::THETA`, so that the emitted arithmetic
//! reads `x[state::ALPHA_DOT]` and a user indexes `X_OP[state::ALPHA]` rather than counting.

use proc_macro2::{Ident, Literal, TokenStream};
use quote::{format_ident, quote};

use crate::ir;

/// The index constant of each of `names` (the name in capitals), or `None` for the whole list
/// where two names would spell the same constant (`a` and `A`) or one would not be an
/// identifier: then the list is indexed by number, as before.
pub(super) fn constants(names: &[String]) -> Option<Vec<Ident>> {
    let upper: Vec<String> = names.iter().map(|n| n.to_ascii_uppercase()).collect();
    let distinct = upper
        .iter()
        .enumerate()
        .all(|(i, a)| upper[..i].iter().all(|b| b != a));
    let spellable = upper.iter().all(|n| {
        n.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_')
            && n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
            && n != "_"
    });
    (distinct && spellable).then(|| upper.iter().map(|n| format_ident!("{}", n)).collect())
}

/// The modules `state`, `input` and `output` of the plant's index constants (a list whose
/// names cannot all be spelled has no module).
pub(super) fn modules(plant: &ir::Plant) -> TokenStream {
    let lists = [
        ("state", "states", &plant.states),
        ("input", "inputs", &plant.inputs),
        ("output", "outputs", &plant.outputs),
    ];
    lists
        .into_iter()
        .map(|(module, what, names)| {
            let doc =
                format!(" The index of each of the plant's {what} in `x`-like arrays, by name.");
            module_of(module, &doc, names, 0)
        })
        .collect()
}

/// The module `module` of the index constants of `names`, the first at `offset` (nothing where
/// the names cannot all be spelled in capitals).
pub(super) fn module_of(module: &str, doc: &str, names: &[String], offset: usize) -> TokenStream {
    let Some(consts) = constants(names) else {
        return TokenStream::new();
    };
    let module = format_ident!("{}", module);
    let items = consts.iter().zip(names).enumerate().map(|(i, (c, name))| {
        let i = Literal::usize_unsuffixed(offset + i);
        let doc = format!(" `{name}`.");
        quote!(#[doc = #doc] pub const #c: usize = #i;)
    });
    quote! {
        #[doc = #doc]
        pub mod #module {
            #(#items)*
        }
    }
}

/// How emitted code reads entry `k` of `array` whose entries `consts` names: `x[state::THETA]`
/// (`module` is the path to the index module, `state::` at the crate's root, `super::state::`
/// inside a module), or `x[2]` where they are not named or `k` is past them (an augmented
/// state's parameters).
pub(super) fn at(
    consts: Option<&[Ident]>,
    module: &TokenStream,
    array: &str,
    k: usize,
) -> TokenStream {
    let array = format_ident!("{}", array);
    match consts.and_then(|s| s.get(k)) {
        Some(c) => quote!(#array[#module #c]),
        None => {
            let k = Literal::usize_unsuffixed(k);
            quote!(#array[#k])
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_become_capitals_unless_two_would_collide() {
        let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let got = constants(&names(&["theta", "alpha_dot", "x2"])).expect("spellable");
        assert_eq!(
            got.iter().map(Ident::to_string).collect::<Vec<_>>(),
            ["THETA", "ALPHA_DOT", "X2"]
        );
        assert!(constants(&names(&["a", "A"])).is_none());
        assert!(constants(&names(&["r#type"])).is_none());
        let module = quote!(state::);
        let states = constants(&names(&["q"]));
        assert_eq!(
            at(states.as_deref(), &module, "x", 0).to_string(),
            "x [state :: Q]"
        );
        assert_eq!(at(states.as_deref(), &module, "x", 1).to_string(), "x [1]");
    }
}
