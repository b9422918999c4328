//! Single-precision crates: the crate is emitted once, in `f64`, and its tokens retargeted to
//! `f32` — the type, the runtime (`ic_runtime::…` → `ic_runtime::f32::…`, the same numerics
//! compiled in f32, with its `libm` under the f64 names) and the documentation's code. The design
//! constants were computed offline in f64; in an f32 crate they are those numbers rounded once,
//! by the Rust compiler, to the nearest f32.

use proc_macro2::{Group, Ident, Literal, Punct, Spacing, TokenStream, TokenTree};

use crate::ir::Scalar;

/// `tokens` (emitted for f64) for `scalar`; a literal that f32 cannot hold (beyond ±3.4e38,
/// where it would round to infinity) is refused with its text.
pub fn retarget(tokens: TokenStream, scalar: Scalar) -> Result<TokenStream, String> {
    match scalar {
        Scalar::F64 => Ok(tokens),
        Scalar::F32 => to_f32(tokens),
    }
}

fn to_f32(tokens: TokenStream) -> Result<TokenStream, String> {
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
                let mut inner = Group::new(g.delimiter(), to_f32(g.stream())?);
                inner.set_span(g.span());
                out.push(TokenTree::Group(inner));
            }
            TokenTree::Literal(lit) => out.push(TokenTree::Literal(literal(lit)?)),
            other => out.push(other),
        }
    }
    Ok(out.into_iter().collect())
}

/// A string literal (documentation, with its code) says `f32` and the f32 runtime; a float
/// literal must be finite in f32.
fn literal(lit: Literal) -> Result<Literal, String> {
    let text = lit.to_string();
    if text.starts_with('"') {
        let Ok(syn::Lit::Str(s)) = syn::parse_str::<syn::Lit>(&text) else {
            return Ok(lit);
        };
        let doc = s.value();
        let new = retarget_text(&doc);
        if new == doc {
            return Ok(lit);
        }
        let mut l = Literal::string(&new);
        l.set_span(lit.span());
        return Ok(l);
    }
    let numeric = text.trim_end_matches("f64");
    let is_float = numeric.contains(['.', 'e', 'E']) && !numeric.starts_with(['\'', 'b']);
    if is_float {
        if let Ok(v) = numeric.replace('_', "").parse::<f64>() {
            if v.is_finite() && v.abs() > f64::from(f32::MAX) {
                return Err(format!(
                    "the constant {text} is beyond the range of f32 (±3.4e38); build this model in f64"
                ));
            }
        }
        if numeric.len() != text.len() {
            let mut l: Literal = format!("{numeric}f32")
                .parse()
                .map_err(|e| format!("{e}"))?;
            l.set_span(lit.span());
            return Ok(l);
        }
    }
    Ok(lit)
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
        retarget(t, Scalar::F32).unwrap().to_string()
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
        assert_eq!(
            retarget(t.clone(), Scalar::F64).unwrap().to_string(),
            t.to_string()
        );
    }

    #[test]
    fn a_constant_beyond_f32_is_refused() {
        let err = retarget(
            quote!(
                const K: f64 = 1e39;
            ),
            Scalar::F32,
        )
        .unwrap_err();
        assert!(err.contains("1e39") && err.contains("f32"), "{err}");
        assert!(retarget(
            quote!(
                const K: f64 = 3e38;
            ),
            Scalar::F32
        )
        .is_ok());
    }
}
