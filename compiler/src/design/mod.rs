//! From equations to design models: linearisation about the equilibrium with A(φ), B(φ) kept
//! symbolic, and the augmented models for joint state–parameter estimation.

mod augment;
pub mod linalg;
mod linearize;

pub use augment::{augment, Augmented};
pub use linearize::{equilibrium, linearize, rank, Equilibrium, Linearization};

mod offline;
pub mod sanity;
#[cfg(test)]
mod tests;
pub use offline::{offline, Offline};
