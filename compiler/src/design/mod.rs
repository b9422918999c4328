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
pub mod verify;
pub use offline::{
    capacity, design_params, hold_states, offline, offline_at, Offline, CAPACITY, MAX_CAPACITY,
};
