//! How the emitted items become the crate's source files: the plant's items (parameters,
//! equations, Jacobians) in `src/model.rs`, and each module at its root (a controller, a
//! shared estimation model) in a file of its own, `src/model/<name>.rs`, so that a reader
//! opens the controller they use rather than one file of every controller.

use std::path::PathBuf;

/// `file` as `src/model.rs` declaring its modules, and one file per module but those named
/// in `inline`. A module's doc moves inside its file as `//!` (rustdoc shows the same page);
/// the declaration keeps its other attributes and is `#[rustfmt::skip]`, as the files are
/// prettyplease's layout.
pub fn split(file: syn::File, inline: &[&str]) -> (syn::File, Vec<(PathBuf, syn::File)>) {
    let mut modules = Vec::new();
    let mut items = Vec::with_capacity(file.items.len());
    for item in file.items {
        let syn::Item::Mod(mut m) = item else {
            items.push(item);
            continue;
        };
        if inline.iter().any(|name| m.ident == name) {
            items.push(syn::Item::Mod(m));
            continue;
        }
        let Some((_, content)) = m.content.take() else {
            items.push(syn::Item::Mod(m));
            continue;
        };
        let (docs, mut kept): (Vec<syn::Attribute>, Vec<syn::Attribute>) = m
            .attrs
            .drain(..)
            .partition(|a| matches!(a.style, syn::AttrStyle::Outer) && a.path().is_ident("doc"));
        let inner = docs
            .into_iter()
            .map(|mut a| {
                a.style = syn::AttrStyle::Inner(Default::default());
                a
            })
            .collect();
        kept.push(syn::parse_quote!(#[rustfmt::skip]));
        m.attrs = kept;
        m.semi = Some(Default::default());
        // A raw identifier's file drops the `r#` (`mod r#type;` is `type.rs`).
        let name = syn::ext::IdentExt::unraw(&m.ident).to_string();
        modules.push((
            PathBuf::from(format!("src/model/{name}.rs")),
            syn::File {
                shebang: None,
                attrs: inner,
                items: content,
            },
        ));
        items.push(syn::Item::Mod(m));
    }
    (
        syn::File {
            shebang: file.shebang,
            attrs: file.attrs,
            items,
        },
        modules,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modules_move_to_their_files_with_their_docs_inside() {
        let file: syn::File = syn::parse_quote! {
            /// The parameters.
            pub struct Params;
            /// A controller.
            #[allow(dead_code)]
            pub mod r#type {
                pub const K: f64 = 1.0;
            }
            mod declared;
            /// Small.
            pub mod state {
                pub const Q: usize = 0;
            }
        };
        let (root, modules) = split(file, &["state"]);
        let root = prettyplease::unparse(&root);
        assert!(root.contains("#[allow(dead_code)]\n#[rustfmt::skip]\npub mod r#type;"));
        assert!(root.contains("mod declared;") && !root.contains("A controller"));
        assert!(root.contains("pub mod state {"), "{root}");
        assert_eq!(modules.len(), 1);
        assert_eq!(modules[0].0, PathBuf::from("src/model/type.rs"));
        let text = prettyplease::unparse(&modules[0].1);
        assert!(text.starts_with("//! A controller.\n"), "{text}");
        assert!(text.contains("pub const K: f64 = 1.0;"));
    }
}
