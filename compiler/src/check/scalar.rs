//! What the scalar type a crate computes in refuses, checked where the model is and again
//! when `icc build --scalar` overrides it.

use crate::diag::Diagnostic;
use crate::ir::{Model, Scalar};

/// The smallest UKF spread α an f32 crate takes. The sigma points sit α·√(n+κ) standard
/// deviations from the mean and the sums weigh their differences by 1/(2α²(n+κ)): with
/// α = 1e-4 that is ~10⁷ times f32's rounding of the states (ε ≈ 1.2e-7), and the mean is noise.
/// At 1e-2 the §5.3/§5.4 UKF controllers in f32 match f64 to a few per cent.
pub const F32_MIN_UKF_ALPHA: f64 = 1e-2;

/// Why `model`'s controllers cannot compute in `scalar`: a UKF whose α f32 cannot resolve.
pub fn scalar_refusal(model: &Model, scalar: Scalar) -> Option<Diagnostic> {
    if scalar != Scalar::F32 {
        return None;
    }
    model.controllers.iter().find_map(|c| {
        let est = c.estimator.as_ref()?;
        let alpha = est.kind.sigma_spread()?;
        (alpha < F32_MIN_UKF_ALPHA).then(|| {
            Diagnostic::error(
                c.span,
                format!("controller `{}`: a UKF with alpha = {alpha:e} cannot compute in f32", c.name),
                "its estimator's sigma points are too close to resolve in single precision",
            )
            .with_note(format!(
                "the sigma-point sums weigh differences of the states by 1/(2·alpha²·(n+kappa)): \
                 below alpha = {F32_MIN_UKF_ALPHA:e} that amplifies f32's rounding beyond the spread; \
                 use alpha ≥ {F32_MIN_UKF_ALPHA:e} in f32, or scalar f64"
            ))
        })
    })
}
