//! The numbers of an emitted crate, checked in its syntax tree rather than in its text: no
//! constant or function holds a non-finite number (`f64::NAN`, the infinities), and in an f32
//! crate no literal is beyond f32's range, where it would round to infinity.

use syn::visit::Visit;

use crate::ir::Scalar;

/// Why the crate `file` (for `scalar`) cannot be generated, naming the item, if it cannot.
pub(super) fn refusal(file: &syn::File, scalar: Scalar) -> Option<String> {
    let mut numbers = Numbers {
        scalar,
        items: Vec::new(),
        found: None,
    };
    numbers.visit_file(file);
    numbers.found
}

struct Numbers {
    scalar: Scalar,
    /// The names of the items being visited, innermost last.
    items: Vec<String>,
    found: Option<String>,
}

impl Numbers {
    fn item(&self) -> &str {
        self.items.last().map_or("?", String::as_str)
    }

    fn refuse(&mut self, why: String) {
        self.found.get_or_insert(why);
    }

    fn within(&mut self, name: String, visit: impl FnOnce(&mut Self)) {
        self.items.push(name);
        visit(self);
        self.items.pop();
    }
}

impl<'ast> Visit<'ast> for Numbers {
    fn visit_item_const(&mut self, c: &'ast syn::ItemConst) {
        self.within(c.ident.to_string(), |s| syn::visit::visit_item_const(s, c));
    }

    fn visit_impl_item_const(&mut self, c: &'ast syn::ImplItemConst) {
        self.within(c.ident.to_string(), |s| {
            syn::visit::visit_impl_item_const(s, c)
        });
    }

    fn visit_item_static(&mut self, c: &'ast syn::ItemStatic) {
        self.within(c.ident.to_string(), |s| syn::visit::visit_item_static(s, c));
    }

    fn visit_item_fn(&mut self, f: &'ast syn::ItemFn) {
        self.within(f.sig.ident.to_string(), |s| syn::visit::visit_item_fn(s, f));
    }

    fn visit_impl_item_fn(&mut self, f: &'ast syn::ImplItemFn) {
        self.within(f.sig.ident.to_string(), |s| {
            syn::visit::visit_impl_item_fn(s, f)
        });
    }

    fn visit_expr_path(&mut self, p: &'ast syn::ExprPath) {
        let segs: Vec<String> = p
            .path
            .segments
            .iter()
            .map(|s| s.ident.to_string())
            .collect();
        if let [ty, value] = segs.as_slice() {
            let float = ty == "f64" || ty == "f32";
            if float && matches!(value.as_str(), "NAN" | "INFINITY" | "NEG_INFINITY") {
                let item = self.item().to_string();
                self.refuse(format!(
                    "the generated `{item}` would hold a non-finite number (NaN or infinity): the model overflows at its operating point; check the parameter values and their units"
                ));
            }
        }
        syn::visit::visit_expr_path(self, p);
    }

    fn visit_lit_float(&mut self, lit: &'ast syn::LitFloat) {
        let beyond = |v: f64| v.is_finite() && v.abs() > f64::from(f32::MAX);
        if self.scalar == Scalar::F32 && lit.base10_parse::<f64>().is_ok_and(beyond) {
            let (item, text) = (self.item().to_string(), lit.to_string());
            self.refuse(format!(
                "the constant {text} of the generated `{item}` is beyond the range of f32 (±3.4e38); build this model in f64"
            ));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(code: &str, scalar: Scalar) -> Option<String> {
        refusal(&syn::parse_file(code).unwrap(), scalar)
    }

    /// A non-finite number is found in the item that holds it, not in a doc comment; a literal
    /// beyond f32 only in an f32 crate.
    #[test]
    fn numbers_are_checked_in_their_items() {
        let clean = "/// Doc with `f64::NAN` in a comment.\npub const X_EQ: [f64; 1] = [0.0];\npub fn f(x: f64) -> f64 { x * 1.5 }\n";
        assert_eq!(check(clean, Scalar::F64), None);
        let nan = format!("{clean}pub const GAIN: [f64; 2] = [1.0, f64::INFINITY];\n");
        let why = check(&nan, Scalar::F64).expect("non-finite");
        assert!(
            why.contains("`GAIN`") && why.contains("non-finite"),
            "{why}"
        );
        let f32_nan = "impl M { fn step(&self) -> f32 { -f32::NAN } }";
        assert!(check(f32_nan, Scalar::F32).is_some_and(|w| w.contains("`step`")));
        let nominal = "impl Params { pub const NOMINAL: Params = Params { z: 1e39 }; }";
        assert!(check(nominal, Scalar::F32).is_some_and(|w| w.contains("`NOMINAL`")));
        let big = "pub const K: f32 = 1e39;";
        assert_eq!(check(big, Scalar::F64), None);
        let why = check(big, Scalar::F32).expect("beyond f32");
        assert!(
            why.contains("1e39") && why.contains("`K`") && why.contains("f32"),
            "{why}"
        );
        assert_eq!(check("pub const K: f32 = 3e38;", Scalar::F32), None);
    }
}
