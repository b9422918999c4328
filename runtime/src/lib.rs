//! ic-runtime: what runs on the target. Numerics for design at events (matrix exponential,
//! Riccati and Lyapunov solvers), estimators (Luenberger, Kalman, EKF, UKF) and the
//! (adaptive) intermittent controller. `#![no_std]`, no heap, no panicking arithmetic: every
//! fallible routine returns a [`Error`] and NaN/∞ are detected.
#![no_std]
#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

/// This runtime's version: generated crates require its major.minor.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

pub use libm;
pub use nalgebra;

pub mod adaptive;
pub mod backend;
pub mod capi;
pub mod care;
pub mod control;
pub mod dense;
pub mod design;
pub mod estimate;
pub mod expm;
pub mod math;
pub mod protocol;
pub mod schur;
pub mod sim;

/// Why a numeric routine could not deliver its result.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Error {
    /// An input or intermediate value was NaN or infinite.
    NonFinite,
    /// A matrix that must be inverted is singular to working precision.
    Singular,
    /// An iteration hit its cap without converging.
    NotConverged,
    /// The pair (A, B) is not stabilisable or (A, C) not detectable: no stabilising solution.
    NotStabilizable,
    /// A covariance or weight that must be positive definite is not.
    NotPositiveDefinite,
    /// Sizes do not fit the fixed capacity or each other.
    BadDimensions,
}

impl core::fmt::Display for Error {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Error::NonFinite => "a value became NaN or infinite",
            Error::Singular => "a matrix that must be inverted is singular",
            Error::NotConverged => "an iteration did not converge",
            Error::NotStabilizable => {
                "no stabilising solution: a mode is not stabilisable from the inputs (or not detectable from the outputs)"
            }
            Error::NotPositiveDefinite => "a weight or covariance is not positive definite",
            Error::BadDimensions => {
                "the sizes exceed the capacity the matrices were generated with, or do not fit each other"
            }
        })
    }
}

/// Result of a runtime routine.
pub type Result<T> = core::result::Result<T, Error>;
