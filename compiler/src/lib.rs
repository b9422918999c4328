//! icc compiles `.icm` controller models into specialised, fixed-size, `no_std` Rust crates.
#![deny(missing_docs)]

pub mod diag;
pub mod syntax;
