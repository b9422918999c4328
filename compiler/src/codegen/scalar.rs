//! How an emitted crate spells its scalar: emission is given the crate's [`Spelling`] and writes
//! `f64` or `f32`, and the runtime or its single-precision copy (`ic_runtime::f32`, the same
//! numerics compiled in f32, with its `libm` under the f64 names), where it writes a type or a
//! runtime path. The design constants were computed offline in f64; in an f32 crate they are
//! those numbers rounded once, by the Rust compiler, to the nearest f32 (`numbers.rs` refuses
//! one beyond f32's range).

use proc_macro2::TokenStream;
use quote::quote;

use crate::ir::Scalar;

/// The scalar of the crate being emitted, as its code and documentation spell it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Spelling(pub Scalar);

impl Spelling {
    /// The scalar type: `f64` or `f32`.
    pub fn real(self) -> TokenStream {
        match self.0 {
            Scalar::F64 => quote!(f64),
            Scalar::F32 => quote!(f32),
        }
    }

    /// The runtime the crate computes with: `ic_runtime` or `ic_runtime::f32`.
    pub fn rt(self) -> TokenStream {
        match self.0 {
            Scalar::F64 => quote!(ic_runtime),
            Scalar::F32 => quote!(ic_runtime::f32),
        }
    }

    /// The type's name, for documentation: `f64` or `f32`.
    pub fn name(self) -> &'static str {
        match self.0 {
            Scalar::F64 => "f64",
            Scalar::F32 => "f32",
        }
    }

    /// The runtime's path, for documentation.
    pub fn runtime(self) -> &'static str {
        match self.0 {
            Scalar::F64 => "ic_runtime",
            Scalar::F32 => "ic_runtime::f32",
        }
    }
}
