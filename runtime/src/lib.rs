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

/// The scalar this instance of the runtime computes in. The crate root is the f64 runtime; the
/// same source compiled in single precision is [`f32`](mod@crate::f32) (its `Real` is `f32`).
pub type Real = f64;
/// 2π in [`Real`].
const TAU: Real = core::f64::consts::TAU;

/// The tolerances of the numerics, per precision: those in units of ε (≈ 2.2e-16 here) scale
/// with ε in [`f32`](mod@crate::f32) (ε ≈ 1.2e-7), those in units of √ε with √ε.
mod tol {
    use super::Real;
    /// Sign iteration: converged when a step changes Z by this fraction of it (≈ 450 ε).
    pub const SIGN_CONVERGED: Real = 1e-13;
    /// Gaussian elimination in the Lyapunov/Sylvester solves: a singular pivot (≈ 450 ε).
    pub const PIVOT: Real = 1e-13;
    /// LU of a dense matrix: a singular pivot (≈ 45 ε).
    pub const LU_PIVOT: Real = 1e-14;
    /// sign(H)² = I to this, or H has eigenvalues on the axis (≈ 70 √ε).
    pub const SIGN_SQUARED: Real = 1e-6;
    /// The largest relative residual of a Newton-polished Riccati solution (≈ 0.7 √ε).
    pub const ACCEPTED_RESIDUAL: Real = 1e-8;
    /// The same for an ordered-Schur solution Newton could not polish (≈ 70 √ε).
    pub const SCHUR_ACCEPTED_RESIDUAL: Real = 1e-6;
    /// Newton–Kleinman: converged when a step changes P by this fraction of it (≈ 4500 ε).
    pub const NEWTON_CONVERGED: Real = 1e-12;
    /// A Newton step larger than this fraction of P is line-searched (≈ 70 √ε).
    pub const LINE_SEARCH_FROM: Real = 1e-6;
    /// Doubling: converged when a step changes the sum by this fraction of it (≈ 4.5 ε).
    pub const DOUBLING_CONVERGED: Real = 1e-15;
    /// A norm below this is zero (for the convergence tests' relative terms).
    pub const TINY: Real = 1e-300;
    /// Finite-difference Jacobians: the step relative to 1 + |x| (≈ 70 √ε).
    pub const DIFFERENCE_STEP: Real = 1e-6;
    /// A covariance that fails Cholesky is retried with this fraction of its diagonal added.
    pub const JITTER: Real = 1e-9;
    /// Estimated parameters are kept this fraction of their range inside their bounds.
    pub const BOUND_MARGIN: Real = 1e-9;
    /// The innovation gate: a measurement whose normalised innovation squared νᵀS⁻¹ν exceeds
    /// this (an innovation of 10⁸ of its standard deviations: no sensor, only a corrupt value
    /// such as a finite 1e308) is rejected as a non-finite one is, so that it cannot drive the
    /// estimate to a huge finite value that takes the estimator thousands of samples to leave.
    pub const INNOVATION_GATE: Real = 1e16;
    /// A measurement of larger magnitude is corrupt (its square, or its product with a gain,
    /// would overflow): the loop takes it as non-finite.
    pub const MEASUREMENT_LIMIT: Real = 1e150;
    /// A QP's active constraint depends on the others when its Gram pivot falls below this
    /// fraction of the Gram matrix's largest entry (≈ 4500 ε).
    pub const QP_DEPENDENT: Real = 1e-12;
    /// The event QP's ridge on W, relative to its mean diagonal.
    pub const QP_RIDGE: Real = 1e-6;
    /// A row of the event QP holds within this fraction of 1 + |bound|.
    pub const QP_FEASIBLE: Real = 1e-9;
}

// The f32 instance compiles the numerics' files a second time (clippy's `duplicate_mod` is the
// point, not a mistake; the f64 constants, rounded to f32, are meant). Unit tests run against the f64 root; `tests/f32.rs` tests the f32 one.
#[cfg(not(test))]
#[allow(clippy::duplicate_mod, clippy::excessive_precision)]
pub mod f32;

pub mod adaptive;
pub mod backend;
pub mod balance;
pub mod bounded;
pub mod capi;
pub mod care;
pub mod constrained;
pub mod control;
pub mod dare;
pub mod dense;
pub mod design;
pub mod estimate;
pub mod expm;
pub mod lyapunov;
pub mod math;
pub mod newton;
pub mod operating;
pub mod protocol;
pub mod qp;
pub mod redesign;
pub mod schur;
pub mod sim;
pub mod view;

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
