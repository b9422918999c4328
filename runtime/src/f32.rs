//! The runtime in single precision: the same source as the crate root, compiled with
//! [`Real`] = `f32`, for cores whose FPU has no double precision (Cortex-M4F, M33). Crates built
//! with `icc build --scalar f32` call it as `ic_runtime::f32::…`.
//!
//! Every tolerance of the numerics is written in units of `Real::EPSILON` (or its square root),
//! so each solver asks of `f32` what it asks of `f64` relative to the precision it has. The wire
//! protocol and the C API stay in `f64` (they are the crate root's).

/// The scalar of this instance of the runtime.
pub type Real = f32;
/// 2π in [`Real`].
const TAU: Real = core::f32::consts::TAU;

/// The crate root's tolerances ([`crate::tol`]) in single precision: ε-multiples scaled by
/// ε₃₂/ε₆₄, √ε-multiples by √(ε₃₂/ε₆₄) ≈ 2.3e4, rounded to a decade or a half.
mod tol {
    use super::Real;
    pub const SIGN_CONVERGED: Real = 5e-5;
    pub const PIVOT: Real = 5e-5;
    pub const LU_PIVOT: Real = 5e-6;
    pub const SIGN_SQUARED: Real = 2e-2;
    pub const ACCEPTED_RESIDUAL: Real = 2e-4;
    pub const SCHUR_ACCEPTED_RESIDUAL: Real = 2e-2;
    pub const NEWTON_CONVERGED: Real = 5e-4;
    pub const LINE_SEARCH_FROM: Real = 2e-2;
    pub const DOUBLING_CONVERGED: Real = 5e-7;
    pub const TINY: Real = 1e-30;
    pub const DIFFERENCE_STEP: Real = 1e-3;
    pub const JITTER: Real = 1e-5;
    pub const BOUND_MARGIN: Real = 1e-5;
    pub const INNOVATION_GATE: Real = 1e16;
    pub const MEASUREMENT_LIMIT: Real = 1e15;
    pub const QP_DEPENDENT: Real = 5e-4;
    /// The event QP's ridge on W, relative to its mean diagonal.
    pub const QP_RIDGE: Real = 1e-6;
    /// A row of the event QP holds within this fraction of 1 + |bound|.
    pub const QP_FEASIBLE: Real = 2e-4;
}

pub use super::{nalgebra, Error, Result, VERSION};

/// The [`libm`](::libm) functions the runtime and the generated code call, under their `f64`
/// names, in `f32` (so `ic_runtime::f32::libm::sin` is `libm::sinf`).
pub mod libm {
    macro_rules! unary {
        ($($name:ident => $f:ident),* $(,)?) => {$(
            #[doc = concat!("`libm::", stringify!($f), "`.")]
            #[inline]
            pub fn $name(x: f32) -> f32 {
                ::libm::$f(x)
            }
        )*};
    }
    unary!(sin => sinf, cos => cosf, tan => tanf, exp => expf, exp2 => exp2f, log => logf,
        log2 => log2f, sqrt => sqrtf, fabs => fabsf, ceil => ceilf, round => roundf);

    /// `libm::powf`.
    #[inline]
    pub fn pow(x: f32, y: f32) -> f32 {
        ::libm::powf(x, y)
    }
    /// `libm::hypotf`.
    #[inline]
    pub fn hypot(x: f32, y: f32) -> f32 {
        ::libm::hypotf(x, y)
    }
    /// `libm::sincosf`: (sin x, cos x).
    #[inline]
    pub fn sincos(x: f32) -> (f32, f32) {
        ::libm::sincosf(x)
    }
}

/// Scalar functions in `f32` (see the crate root's [`math`](crate::math)).
pub mod math {
    /// √x (NaN for x < 0, as IEEE 754 requires).
    #[inline]
    pub fn sqrt(x: f32) -> f32 {
        #[cfg(target_arch = "x86_64")]
        {
            use core::arch::x86_64::{_mm_cvtss_f32, _mm_set_ss, _mm_sqrt_ss};
            // SAFETY: the intrinsics need SSE, part of every x86-64 processor's baseline; they
            // touch no memory.
            unsafe { _mm_cvtss_f32(_mm_sqrt_ss(_mm_set_ss(x))) }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            ::libm::sqrtf(x)
        }
    }
}

#[path = "adaptive.rs"]
pub mod adaptive;
#[path = "backend.rs"]
pub mod backend;
#[path = "balance.rs"]
pub mod balance;
#[path = "bounded.rs"]
pub mod bounded;
#[path = "care.rs"]
pub mod care;
#[path = "constrained.rs"]
pub mod constrained;
#[path = "control.rs"]
pub mod control;
#[path = "dare.rs"]
pub mod dare;
#[path = "dense.rs"]
pub mod dense;
#[path = "design.rs"]
pub mod design;
#[path = "estimate.rs"]
pub mod estimate;
#[path = "expm.rs"]
pub mod expm;
#[path = "lyapunov.rs"]
pub mod lyapunov;
#[path = "newton.rs"]
pub mod newton;
#[path = "operating.rs"]
pub mod operating;
#[path = "qp.rs"]
pub mod qp;
#[path = "redesign.rs"]
pub mod redesign;
#[path = "schur.rs"]
pub mod schur;
#[path = "sim.rs"]
pub mod sim;
#[path = "view.rs"]
pub mod view;
