//! Which model names a generated crate can carry. The checker asks here before it accepts a
//! name, so every model that checks generates a crate that compiles: a name is emitted as a
//! raw identifier if it is a keyword (`r#type`), and refused if Rust cannot spell it at all or
//! if it would collide with an item the crate defines itself.

/// Rust's keywords, strict and reserved (2021 edition and later), emitted as raw identifiers.
pub const KEYWORDS: &[&str] = &[
    "as", "break", "const", "continue", "crate", "else", "enum", "extern", "false", "fn", "for",
    "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub", "ref", "return",
    "self", "Self", "static", "struct", "super", "trait", "true", "type", "unsafe", "use", "where",
    "while", "async", "await", "dyn", "abstract", "become", "box", "do", "final", "macro",
    "override", "priv", "typeof", "unsized", "virtual", "yield", "try", "gen", "_",
];

/// Keywords that cannot be raw identifiers either.
pub const UNSPELLABLE: &[&str] = &["crate", "self", "super", "Self", "_"];

/// Type-namespace items at the crate root besides the controllers' modules (a controller
/// `mod NAME` beside one of these is E0428).
pub const ROOT_TYPES: &[&str] = &["Params", "Model", "model"];

/// The modules of the plant's index constants (`state::THETA`), at the crate root too; small,
/// they stay in `src/model.rs` rather than a file each.
pub const INDEX_MODULES: &[&str] = &["state", "input", "output"];

/// Prefix of the generated estimation modules (`estimation_0`, …) at the crate root.
pub const ESTIMATION_PREFIX: &str = "estimation_";

/// Prefix of the generated modules of shared offline designs (`design_0`, …) at the crate root.
pub const DESIGN_PREFIX: &str = "design_";

/// Prefix of the generated modules of shared design models and weights (`linear_0`, …).
pub const LINEAR_PREFIX: &str = "linear_";

/// Names a root module would shadow in the paths and types the generated code uses.
pub const PATH_ROOTS: &[&str] = &[
    "core",
    "std",
    "alloc",
    "ic_runtime",
    "nalgebra",
    "libm",
    "bool",
    "char",
    "str",
    "f32",
    "f64",
    "i8",
    "i16",
    "i32",
    "i64",
    "i128",
    "isize",
    "u8",
    "u16",
    "u32",
    "u64",
    "u128",
    "usize",
];

/// Associated constants of `Params` besides the parameter sets (`Params::NOMINAL`, …).
pub const PARAMS_CONSTS: &[&str] = &["NOMINAL"];

/// A Rust identifier for a model name (raw if it is a keyword). Names were vetted by
/// [`refusal`] when the model was checked.
pub fn ident(name: &str) -> proc_macro2::Ident {
    if KEYWORDS.contains(&name) && !UNSPELLABLE.contains(&name) {
        proc_macro2::Ident::new_raw(name, proc_macro2::Span::call_site())
    } else {
        quote::format_ident!("{}", name)
    }
}

/// What a name becomes in the generated crate.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// A controller: a module at the crate root.
    Controller,
    /// A parameter set: an associated constant `Params::<NAME in capitals>`.
    ParamSet,
    /// Anything else (parameters become fields; states, inputs, outputs are strings).
    Other,
}

/// Why `name` cannot be used in `role`, or `None` if it can.
pub fn refusal(name: &str, role: Role) -> Option<String> {
    if UNSPELLABLE.contains(&name) {
        return Some(format!(
            "`{name}` is a Rust keyword that the generated crate cannot use as a name, even as `r#{name}`"
        ));
    }
    match role {
        Role::Controller => {
            let numbered = |prefix: &str| {
                name.strip_prefix(prefix).is_some_and(|rest| {
                    !rest.is_empty() && rest.bytes().all(|b| b.is_ascii_digit())
                })
            };
            let estimation =
                numbered(ESTIMATION_PREFIX) || numbered(DESIGN_PREFIX) || numbered(LINEAR_PREFIX);
            if ROOT_TYPES.contains(&name) || INDEX_MODULES.contains(&name) || estimation {
                Some(format!(
                    "the generated crate defines its own `{name}` beside the controllers' modules"
                ))
            } else if PATH_ROOTS.contains(&name) {
                Some(format!(
                    "a controller module named `{name}` would hide the crate or type `{name}` the generated code uses"
                ))
            } else {
                None
            }
        }
        Role::ParamSet => {
            let upper = name.to_uppercase();
            PARAMS_CONSTS.contains(&upper.as_str()).then(|| {
                format!(
                    "the set becomes `Params::{upper}`, which the generated crate defines itself"
                )
            })
        }
        Role::Other => None,
    }
}

/// The C functions each controller of the C ABI defines, `icc_<plant>_<controller>_<suffix>`.
pub const C_FUNCTIONS: &[&str] = &[
    "init",
    "reset",
    "step",
    "set_state",
    "state",
    "parameters",
    "operating_point",
    "context_size",
    "context_align",
    "init_in",
    "step_in",
    "state_in",
    "parameters_in",
];

/// The crate-private helpers of the C ABI per controller, `icc_<plant>_<controller>_<suffix>`
/// too (a C name of another controller must not equal one of them either).
pub const C_HELPERS: &[&str] = &["step_on", "state_on", "parameters_on"];

/// The header macros each controller defines, `ICC_<PLANT>_<CONTROLLER>_<suffix>`.
pub const C_MACROS: &[&str] = &["SAMPLE", "N_PARAMETERS"];

/// Every symbol controller `ctrl` of plant `plant` puts into the C ABI's one namespace: its
/// functions and header macros, and its static instance `SLOT_<CONTROLLER>` in the `capi`
/// crate. Two controllers of one plant must not share one (`c` + `c_set` both define
/// `icc_p_c_set_state`; `c` + `C` both `ICC_P_C_SAMPLE`).
pub fn c_symbols(plant: &str, ctrl: &str) -> Vec<String> {
    let (up, cu) = (plant.to_uppercase(), ctrl.to_uppercase());
    let mut out: Vec<String> = C_FUNCTIONS
        .iter()
        .chain(C_HELPERS)
        .map(|f| format!("icc_{plant}_{ctrl}_{f}"))
        .collect();
    out.extend(C_MACROS.iter().map(|m| format!("ICC_{up}_{cu}_{m}")));
    out.push(format!("SLOT_{cu}"));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_keyword_is_raw_or_refused() {
        for &k in KEYWORDS {
            let refused = refusal(k, Role::Other).is_some();
            assert_eq!(refused, UNSPELLABLE.contains(&k), "{k}");
            if !refused {
                let id = ident(k);
                let parsed: syn::Ident = syn::parse_quote!(#id);
                assert_eq!(parsed, id, "{k}");
            }
        }
    }

    /// Every item the checked-in crates define beside the user's names is refused as a user
    /// name in the namespace it occupies (read from the crates themselves, so a new generated
    /// item that is not listed here fails this test).
    #[test]
    fn generated_items_are_reserved() {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../generated");
        let mut seen = 0;
        for entry in std::fs::read_dir(root).expect("generated/") {
            let dir = entry.expect("entry").path();
            for file in ["src/model.rs", "src/lib.rs"] {
                let Ok(text) = std::fs::read_to_string(dir.join(file)) else {
                    continue;
                };
                let parsed = syn::parse_file(&text).expect("generated code parses");
                for item in &parsed.items {
                    let (name, is_type) = match item {
                        syn::Item::Mod(m) => {
                            // A module's items are inline (`mod name { … }`, an icc::Builder
                            // file) or in its own file (`src/model/<name>.rs`, a crate).
                            let own = dir.join(format!("src/model/{}.rs", m.ident));
                            let items = match &m.content {
                                Some((_, items)) => items.clone(),
                                None => std::fs::read_to_string(&own)
                                    .map(|t| syn::parse_file(&t).expect("module parses").items)
                                    .unwrap_or_default(),
                            };
                            let is_controller = items.iter().any(
                                |i| matches!(i, syn::Item::Type(t) if t.ident == "Controller"),
                            );
                            if is_controller {
                                continue;
                            }
                            (m.ident.to_string(), true)
                        }
                        syn::Item::Struct(s) => (s.ident.to_string(), true),
                        syn::Item::Enum(e) => (e.ident.to_string(), true),
                        syn::Item::Type(t) => (t.ident.to_string(), true),
                        syn::Item::Trait(t) => (t.ident.to_string(), true),
                        syn::Item::Impl(i) => {
                            for c in &i.items {
                                if let syn::ImplItem::Const(c) = c {
                                    let name = c.ident.to_string();
                                    let is_set = c.attrs.iter().any(|a| {
                                        quote::quote!(#a).to_string().contains("Parameter set")
                                    });
                                    if !is_set {
                                        assert!(
                                            PARAMS_CONSTS.contains(&name.as_str()),
                                            "{name} in {}",
                                            dir.display()
                                        );
                                        seen += 1;
                                    }
                                }
                            }
                            continue;
                        }
                        _ => continue,
                    };
                    assert!(is_type);
                    assert!(
                        refusal(&name, Role::Controller).is_some(),
                        "`{name}` in {} is not reserved for controllers",
                        dir.display()
                    );
                    seen += 1;
                }
            }
        }
        assert!(seen > 10, "read the generated crates");
    }
}
