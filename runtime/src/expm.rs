//! The matrix exponential by scaling and squaring with the [13/13] Padé approximant
//! (Higham 2005), and the block exponentials built on it (Van Loan integrals, ZOH discretisation).

use super::dense::Mat;
use super::Real;
use super::{Error, Result};

const B: [Real; 14] = [
    64764752532480000.0,
    32382376266240000.0,
    7771770303897600.0,
    1187353796428800.0,
    129060195264000.0,
    10559470521600.0,
    670442572800.0,
    33522128640.0,
    1323241920.0,
    40840800.0,
    960960.0,
    16380.0,
    182.0,
    1.0,
];
const THETA_13: Real = 5.371920351148152;
/// Cap on the squarings: ‖A‖₁ up to θ₁₃·2⁶⁰.
const MAX_SQUARINGS: i32 = 60;

/// The lower-degree [m/m] Padé approximants and the largest ‖A‖₁ for which each is accurate to
/// double precision without scaling (Higham 2005, Table 2.3): m = 3, 5, 7, 9.
const LOW_DEGREES: [(Real, &[Real]); 4] = [
    (1.495585217958292e-2, &[120.0, 60.0, 12.0, 1.0]),
    (
        2.53939833006323e-1,
        &[30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0],
    ),
    (
        9.504178996162932e-1,
        &[
            17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0,
        ],
    ),
    (
        2.097847961257068,
        &[
            17643225600.0,
            8821612800.0,
            2075673600.0,
            302702400.0,
            30270240.0,
            2162160.0,
            110880.0,
            3960.0,
            90.0,
            1.0,
        ],
    ),
];

/// e^A by the Padé degree Higham's algorithm picks for ‖A‖₁ (3, 5, 7, 9, or 13 with scaling and
/// squaring): the small exponentials of a redesign (A·t_d, A·Δmin) need only degree 5–9.
pub fn expm<const S: usize>(a: &Mat<S>) -> Result<Mat<S>> {
    let n = a.rows();
    if a.cols() != n {
        return Err(Error::BadDimensions);
    }
    let norm = a.norm1();
    if !norm.is_finite() {
        return Err(Error::NonFinite);
    }
    for (theta, b) in LOW_DEGREES {
        if norm <= theta {
            return pade_low(a, b);
        }
    }
    expm13(a, norm)
}

/// The [m/m] approximant for m ≤ 9 from the even powers A², A⁴, A⁶, A⁸.
fn pade_low<const S: usize>(a: &Mat<S>, b: &[Real]) -> Result<Mat<S>> {
    let n = a.rows();
    let m = b.len() - 1;
    let mut power = Mat::<S>::identity(n)?;
    let a2 = a.mul(a)?;
    let mut u_inner = Mat::<S>::zeros(n, n)?;
    let mut v = Mat::<S>::zeros(n, n)?;
    for k in 0..=m / 2 {
        if k > 0 {
            power = power.mul(&a2)?;
        }
        let coefficient = |i: usize| b.get(i).copied().unwrap_or(0.0);
        v.add_scaled(coefficient(2 * k), &power)?;
        if 2 * k < m {
            u_inner.add_scaled(coefficient(2 * k + 1), &power)?;
        }
    }
    let u = a.mul(&u_inner)?;
    v.sub(&u)?.solve(&v.add(&u)?)?.finite()
}

/// The squarings s = max(0, ⌈log₂(norm / θ₁₃)⌉) and the factor 2⁻ˢ, both by exact halvings (no
/// log2, ceil or exp2: exp2's 4 KB table is a sixteenth of a firmware's budget for one
/// controller); `None` above [`MAX_SQUARINGS`]. A NaN norm gives s = 0 (the approximant then
/// returns the NaN, which the caller's finiteness check refuses).
fn squarings(norm: Real) -> Option<(i32, Real)> {
    let (mut s, mut ratio, mut factor) = (0, norm / THETA_13, 1.0 as Real);
    while ratio > 1.0 {
        if s == MAX_SQUARINGS {
            return None;
        }
        ratio *= 0.5;
        factor *= 0.5;
        s += 1;
    }
    Some((s, factor))
}

/// The [13/13] approximant with scaling and squaring.
fn expm13<const S: usize>(a: &Mat<S>, norm: Real) -> Result<Mat<S>> {
    let n = a.rows();
    let (s, factor) = squarings(norm).ok_or(Error::NonFinite)?;
    let a = a.scale(factor);
    let id = Mat::<S>::identity(n)?;
    let a2 = a.mul(&a)?;
    let a4 = a2.mul(&a2)?;
    let a6 = a4.mul(&a2)?;
    let lin = |c: [Real; 4]| -> Result<Mat<S>> {
        // c0·A6 + c1·A4 + c2·A2 + c3·I
        let mut out = id.scale(c[3]);
        out.add_scaled(c[0], &a6)?;
        out.add_scaled(c[1], &a4)?;
        out.add_scaled(c[2], &a2)?;
        Ok(out)
    };
    let u_inner = a6
        .mul(&lin([B[13], B[11], B[9], 0.0])?)?
        .add(&lin([B[7], B[5], B[3], B[1]])?)?;
    let u = a.mul(&u_inner)?;
    let v = a6
        .mul(&lin([B[12], B[10], B[8], 0.0])?)?
        .add(&lin([B[6], B[4], B[2], B[0]])?)?;
    let mut r = v.sub(&u)?.solve(&v.add(&u)?)?;
    for _ in 0..s {
        r = r.mul(&r)?;
    }
    r.finite()
}

/// (Φ, Γ) of the zero-order-hold discretisation: Φ = e^{Ah}, Γ = ∫₀ʰ e^{As} ds B, from one
/// exponential of [[A, B], [0, 0]]·h.
pub fn zoh<const S: usize>(a: &Mat<S>, b: &Mat<S>, h: Real) -> Result<(Mat<S>, Mat<S>)> {
    let (n, m) = (a.rows(), b.cols());
    let mut big = Mat::<S>::zeros(n + m, n + m)?;
    big.set_block(0, 0, &a.scale(h))?;
    big.set_block(0, n, &b.scale(h))?;
    let e = expm(&big)?;
    Ok((e.block(0, 0, n, n)?, e.block(0, n, n, m)?))
}

/// ∫₀ᵀ e^{Fᵀs} Q e^{Fs} ds by Van Loan's block exponential: with
/// G = exp([[−Fᵀ, Q], [0, F]]·T), the integral is G₂₂ᵀ G₁₂.
pub fn gramian<const S: usize>(f: &Mat<S>, q: &Mat<S>, t: Real) -> Result<Mat<S>> {
    Ok(gramian_and_exp(f, q, t)?.0)
}

/// [`gramian`] and e^{FT} together: the block exponential's G₂₂ is e^{FT}, so a caller that
/// needs both computes one exponential, not two.
pub fn gramian_and_exp<const S: usize>(
    f: &Mat<S>,
    q: &Mat<S>,
    t: Real,
) -> Result<(Mat<S>, Mat<S>)> {
    let n = f.rows();
    let mut big = Mat::<S>::zeros(2 * n, 2 * n)?;
    big.set_block(0, 0, &f.transpose().scale(-t))?;
    big.set_block(0, n, &q.scale(t))?;
    big.set_block(n, n, &f.scale(t))?;
    let g = expm(&big)?;
    let g12 = g.block(0, n, n, n)?;
    let g22 = g.block(n, n, n, n)?;
    Ok((g22.transpose().mul(&g12)?.symmetrize(), g22))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dense::rows as m;
    type M = Mat<16>;

    #[test]
    fn squarings_are_the_ceiling_of_the_log() {
        // Against the closed form ⌈log₂(norm/θ)⌉, at, just above and just below each power of
        // two times θ (where a rounded log2 could land on either side).
        for k in 0..MAX_SQUARINGS {
            let at = THETA_13 * libm::exp2(k as f64) as Real;
            let below = at * (1.0 - 4.0 * Real::EPSILON);
            for (norm, want) in [
                (below, k),
                (at, k),
                (at * (1.0 + 4.0 * Real::EPSILON), k + 1),
            ] {
                let (s, factor) = squarings(norm).unwrap();
                assert_eq!(s, want, "{norm:e}");
                assert_eq!(factor, libm::exp2(-(want as f64)) as Real);
                assert!(norm * factor <= THETA_13 && (s == 0 || 2.0 * norm * factor > THETA_13));
            }
        }
        assert_eq!(squarings(0.5 * THETA_13), Some((0, 1.0)));
        assert_eq!(squarings(Real::NAN), Some((0, 1.0)));
        assert_eq!(squarings(THETA_13 * libm::exp2(60.5) as Real), None);
        assert_eq!(squarings(Real::INFINITY), None);
    }

    #[test]
    fn rotation_generator_gives_cos_sin() {
        for t in [0.1, 1.0, 3.0, 40.0] {
            let e = expm(&m(&[&[0.0, -t], &[t, 0.0]])).unwrap();
            let want = m(&[
                &[libm::cos(t), -libm::sin(t)],
                &[libm::sin(t), libm::cos(t)],
            ]);
            assert!(
                e.sub(&want).unwrap().max_abs() < 1e-12 * (1.0 + t),
                "t = {t}"
            );
        }
    }

    #[test]
    fn nilpotent_and_diagonal_closed_forms() {
        // exp([[0,1,0],[0,0,1],[0,0,0]]) = [[1,1,1/2],[0,1,1],[0,0,1]]
        let e = expm(&m(&[&[0.0, 1.0, 0.0], &[0.0, 0.0, 1.0], &[0.0, 0.0, 0.0]])).unwrap();
        let want = m(&[&[1.0, 1.0, 0.5], &[0.0, 1.0, 1.0], &[0.0, 0.0, 1.0]]);
        assert!(e.sub(&want).unwrap().max_abs() < 1e-15);
        let e = expm(&m(&[&[-30.0, 0.0], &[0.0, 2.5]])).unwrap();
        assert!((e.at(0, 0) - libm::exp(-30.0)).abs() < 1e-25);
        assert!((e.at(1, 1) / libm::exp(2.5) - 1.0).abs() < 1e-14);
    }

    #[test]
    fn agrees_with_a_long_taylor_series_at_every_degree() {
        // Norms inside each band of the degree selection (m = 3, 5, 7, 9, 13), against a Taylor
        // series summed far past convergence (a second algorithm; the squaring path is checked
        // by the closed forms above, where a long Taylor sum would lose digits to cancellation).
        let base = m(&[&[-0.3, 1.2, 0.1], &[-0.7, 0.2, 0.5], &[0.05, -0.4, -1.1]]);
        for target in [0.01, 0.2, 0.9, 2.0, 4.0] {
            let a = base.scale(target / base.norm1());
            let mut term = M::identity(3).unwrap();
            let mut sum = term;
            for k in 1..80 {
                term = term.mul(&a).unwrap().scale(1.0 / k as f64);
                sum = sum.add(&term).unwrap();
            }
            let err = expm(&a).unwrap().sub(&sum).unwrap().max_abs();
            assert!(err < 2e-14 * sum.max_abs(), "‖A‖₁ = {target}: {err:e}");
        }
    }

    #[test]
    fn non_finite_input_is_reported() {
        assert_eq!(expm(&m(&[&[f64::NAN]])), Err(Error::NonFinite));
        assert_eq!(expm(&m(&[&[1e300]])), Err(Error::NonFinite));
    }

    #[test]
    fn zoh_of_a_double_integrator() {
        let h = 0.01;
        let (phi, gamma) = zoh(&m(&[&[0.0, 1.0], &[0.0, 0.0]]), &m(&[&[0.0], &[1.0]]), h).unwrap();
        assert!(phi.sub(&m(&[&[1.0, h], &[0.0, 1.0]])).unwrap().max_abs() < 1e-15);
        assert!(gamma.sub(&m(&[&[h * h / 2.0], &[h]])).unwrap().max_abs() < 1e-15);
    }

    #[test]
    fn van_loan_gramian_of_a_scalar() {
        // ∫₀ᵀ e^{2as} q ds = q (e^{2aT} − 1)/(2a)
        let (a, q, t) = (-1.7, 3.0, 0.8);
        let g = gramian(&m(&[&[a]]), &m(&[&[q]]), t).unwrap();
        let want = q * (libm::exp(2.0 * a * t) - 1.0) / (2.0 * a);
        assert!((g.at(0, 0) - want).abs() < 1e-14);
    }
}
