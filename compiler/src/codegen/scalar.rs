//! Single-precision crates: the crate is emitted once, in `f64`, and its tokens retargeted to
//! `f32` — the type, the runtime (`ic_runtime::…` → `ic_runtime::f32::…`, the same numerics
//! compiled in f32, with its `libm` under the f64 names) and the documentation's code. The design
//! constants were computed offline in f64; in an f32 crate they are those numbers rounded once,
//! by the Rust compiler, to the nearest f32 (`numbers.rs` refuses one beyond f32's range).

use proc_macro2::{Group, Ident, Literal, Punct, Spacing, TokenStream, TokenTree};

use crate::ir::Scalar;

/// `tokens` (emitted for f64) for `scalar`.
pub fn retarget(tokens: TokenStream, scalar: Scalar) -> TokenStream {
    match scalar {
        Scalar::F64 => tokens,
        Scalar::F32 => to_f32(tokens),
    }
}

fn to_f32(tokens: TokenStream) -> TokenStream {
    let mut out = Vec::new();
    let mut it = tokens.into_iter().peekable();
    while let Some(tt) = it.next() {
        match tt {
            TokenTree::Ident(id) if id == "f64" => {
                out.push(TokenTree::Ident(Ident::new("f32", id.span())));
            }
            TokenTree::Ident(id) if id == "ic_runtime" => {
                let span = id.span();
                out.push(TokenTree::Ident(id));
                // `ic_runtime::X` → `ic_runtime::f32::X` (a bare `ic_runtime` stays).
                let mut colons = Vec::new();
                while colons.len() < 2 {
                    match it.peek() {
                        Some(TokenTree::Punct(p)) if p.as_char() == ':' => {
                            colons.extend(it.next());
                        }
                        _ => break,
                    }
                }
                let path = colons.len() == 2;
                out.extend(colons);
                if path {
                    out.push(TokenTree::Ident(Ident::new("f32", span)));
                    out.push(TokenTree::Punct(Punct::new(':', Spacing::Joint)));
                    out.push(TokenTree::Punct(Punct::new(':', Spacing::Alone)));
                }
            }
            TokenTree::Group(g) => {
                let mut inner = Group::new(g.delimiter(), to_f32(g.stream()));
                inner.set_span(g.span());
                out.push(TokenTree::Group(inner));
            }
            TokenTree::Literal(lit) => out.push(TokenTree::Literal(literal(lit))),
            other => out.push(other),
        }
    }
    out.into_iter().collect()
}

/// A string literal (documentation, with its code) says `f32` and the f32 runtime; an
/// `f64`-suffixed literal becomes `f32`-suffixed.
fn literal(lit: Literal) -> Literal {
    let text = lit.to_string();
    if text.starts_with('"') {
        let Ok(syn::Lit::Str(s)) = syn::parse_str::<syn::Lit>(&text) else {
            return lit;
        };
        let doc = s.value();
        let new = retarget_text(&doc);
        if new == doc {
            return lit;
        }
        let mut l = Literal::string(&new);
        l.set_span(lit.span());
        return l;
    }
    match text
        .strip_suffix("f64")
        .map(|v| format!("{v}f32").parse::<Literal>())
    {
        Some(Ok(mut l)) => {
            l.set_span(lit.span());
            l
        }
        _ => lit,
    }
}

/// Prose and code in documentation, retargeted like the tokens.
pub fn retarget_text(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find("ic_runtime::") {
        out.push_str(&rest[..i]);
        out.push_str("ic_runtime::");
        rest = &rest[i + "ic_runtime::".len()..];
        if !rest.starts_with("f32::") {
            out.push_str("f32::");
        }
    }
    out.push_str(rest);
    replace_word(&out, "f64", "f32")
}

/// `text` with every whole-word `from` replaced by `to`.
fn replace_word(text: &str, from: &str, to: &str) -> String {
    let word = |c: char| c.is_alphanumeric() || c == '_';
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find(from) {
        let before = rest[..i].chars().next_back();
        let after = rest[i + from.len()..].chars().next();
        out.push_str(&rest[..i]);
        if before.is_some_and(word) || after.is_some_and(word) {
            out.push_str(from);
        } else {
            out.push_str(to);
        }
        rest = &rest[i + from.len()..];
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use quote::quote;

    use super::*;

    fn f32_of(t: TokenStream) -> String {
        retarget(t, Scalar::F32).to_string()
    }

    #[test]
    fn types_runtime_paths_and_docs_are_retargeted() {
        let t = quote! {
            #[doc = "Calls `ic_runtime::estimate::ekf` on `[f64; 4]` (not f64x)."]
            pub fn f(x: &[f64; 4]) -> f64 { ic_runtime::libm::sin(x[0]) + f64::NAN + 1.5f64 }
            pub use ic_runtime;
        };
        let s = f32_of(t);
        assert!(!s.contains("f64 ") && !s.contains("f64;"), "{s}");
        assert!(s.contains("ic_runtime :: f32 :: libm :: sin"), "{s}");
        assert!(s.contains("1.5f32"), "{s}");
        assert!(s.contains("pub use ic_runtime ;"), "{s}");
        assert!(s.contains("ic_runtime::f32::estimate::ekf"), "{s}");
        assert!(s.contains("[f32; 4]") && s.contains("f64x"), "{s}");
        // f64 is untouched.
        let t = quote!(
            pub fn f(x: f64) -> f64 {
                ic_runtime::libm::sin(x)
            }
        );
        assert_eq!(retarget(t.clone(), Scalar::F64).to_string(), t.to_string());
    }
}
