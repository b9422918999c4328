//! The matrix exponential by scaling and squaring with the [13/13] Padé approximant
//! (Higham 2005), and the block exponentials built on it (Van Loan integrals, ZOH discretisation).

use super::dense::{Mat, Scratch};
use super::view::{mul_into, mul_tn_into, solve_in_place, transpose_into, MatMut, MatRef, Work};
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
    let mut scratch = Scratch::<S>::new();
    let mut e = Mat::<S>::zeros(a.rows(), a.rows())?;
    expm_into(a.view(), &mut e.view_mut(), scratch.work())?;
    Ok(e)
}

/// Entries of [`expm_into`]'s workspace for a k × k matrix.
pub const fn expm_work(k: usize) -> usize {
    9 * k * k
}

/// [`expm`] into `e`, with a workspace of at least [`expm_work`] entries.
pub fn expm_into(a: MatRef, e: &mut MatMut, w: Work) -> Result<()> {
    let n = a.rows();
    if a.cols() != n || e.rows() != n || e.cols() != n {
        return Err(Error::BadDimensions);
    }
    let norm = a.norm1();
    if !norm.is_finite() {
        return Err(Error::NonFinite);
    }
    for (theta, b) in LOW_DEGREES {
        if norm <= theta {
            return pade_low(a, b, e, w);
        }
    }
    expm13(a, norm, e, w)
}

/// (V − U)⁻¹ (V + U) into `e`, finite, from U and V of a Padé approximant.
fn pade_quotient(u: MatRef, v: MatRef, e: &mut MatMut, w: &mut Work) -> Result<()> {
    let mut lhs = w.copy(v)?;
    lhs.sub(u)?;
    e.copy_from(v)?;
    e.add(u)?;
    solve_in_place(&mut lhs, e)
}

/// The [m/m] approximant for m ≤ 9 from the even powers A², A⁴, A⁶, A⁸.
fn pade_low(a: MatRef, b: &[Real], e: &mut MatMut, mut w: Work) -> Result<()> {
    let n = a.rows();
    let m = b.len() - 1;
    let (mut power, mut next) = (w.mat(n, n)?, w.mat(n, n)?);
    power.set_identity();
    let mut a2 = w.mat(n, n)?;
    mul_into(a, a, &mut a2)?;
    let (mut u_inner, mut v) = (w.mat(n, n)?, w.mat(n, n)?);
    for k in 0..=m / 2 {
        if k > 0 {
            mul_into(power.as_ref(), a2.as_ref(), &mut next)?;
            core::mem::swap(&mut power, &mut next);
        }
        let coefficient = |i: usize| b.get(i).copied().unwrap_or(0.0);
        v.add_scaled(coefficient(2 * k), power.as_ref())?;
        if 2 * k < m {
            u_inner.add_scaled(coefficient(2 * k + 1), power.as_ref())?;
        }
    }
    let mut u = w.mat(n, n)?;
    mul_into(a, u_inner.as_ref(), &mut u)?;
    pade_quotient(u.as_ref(), v.as_ref(), e, &mut w)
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

/// The [13/13] approximant with scaling and squaring, into `e`.
fn expm13(a: MatRef, norm: Real, e: &mut MatMut, mut w: Work) -> Result<()> {
    let n = a.rows();
    let (s, factor) = squarings(norm).ok_or(Error::NonFinite)?;
    let mut a = w.copy(a)?;
    a.scale(factor);
    let (mut a2, mut a4, mut a6) = (w.mat(n, n)?, w.mat(n, n)?, w.mat(n, n)?);
    mul_into(a.as_ref(), a.as_ref(), &mut a2)?;
    mul_into(a2.as_ref(), a2.as_ref(), &mut a4)?;
    mul_into(a4.as_ref(), a2.as_ref(), &mut a6)?;
    // c0·A6 + c1·A4 + c2·A2 + c3·I into `out`.
    let lin = |c: [Real; 4], out: &mut MatMut| -> Result<()> {
        out.set_identity();
        out.scale(c[3]);
        out.add_scaled(c[0], a6.as_ref())?;
        out.add_scaled(c[1], a4.as_ref())?;
        out.add_scaled(c[2], a2.as_ref())
    };
    let (mut l, mut u_inner, mut u, mut v) =
        (w.mat(n, n)?, w.mat(n, n)?, w.mat(n, n)?, w.mat(n, n)?);
    lin([B[13], B[11], B[9], 0.0], &mut l)?;
    mul_into(a6.as_ref(), l.as_ref(), &mut u_inner)?;
    lin([B[7], B[5], B[3], B[1]], &mut l)?;
    u_inner.add(l.as_ref())?;
    mul_into(a.as_ref(), u_inner.as_ref(), &mut u)?;
    lin([B[12], B[10], B[8], 0.0], &mut l)?;
    mul_into(a6.as_ref(), l.as_ref(), &mut v)?;
    lin([B[6], B[4], B[2], B[0]], &mut l)?;
    v.add(l.as_ref())?;
    pade_quotient(u.as_ref(), v.as_ref(), e, &mut w)?;
    for _ in 0..s {
        mul_into(e.as_ref(), e.as_ref(), &mut l)?;
        e.copy_from(l.as_ref())?;
    }
    if e.as_ref().is_finite() {
        Ok(())
    } else {
        Err(Error::NonFinite)
    }
}

/// (Φ, Γ) of the zero-order-hold discretisation: Φ = e^{Ah}, Γ = ∫₀ʰ e^{As} ds B, from one
/// exponential of [[A, B], [0, 0]]·h.
pub fn zoh<const S: usize>(a: &Mat<S>, b: &Mat<S>, h: Real) -> Result<(Mat<S>, Mat<S>)> {
    let mut scratch = Scratch::<S>::new();
    let (n, m) = (a.rows(), b.cols());
    let (mut phi, mut gamma) = (Mat::<S>::zeros(n, n)?, Mat::<S>::zeros(n, m)?);
    zoh_into(
        a.view(),
        b.view(),
        h,
        [&mut phi.view_mut(), &mut gamma.view_mut()],
        scratch.work(),
    )?;
    Ok((phi, gamma))
}

/// Entries of [`zoh_into`]'s workspace for n states and m inputs.
pub const fn zoh_work(n: usize, m: usize) -> usize {
    2 * (n + m) * (n + m) + expm_work(n + m)
}

/// [`zoh`] into (Φ, Γ), with a workspace of at least [`zoh_work`] entries.
pub fn zoh_into(a: MatRef, b: MatRef, h: Real, out: [&mut MatMut; 2], mut w: Work) -> Result<()> {
    let (n, m) = (a.rows(), b.cols());
    let mut big = w.mat(n + m, n + m)?;
    let mut ah = big.block_mut(0, 0, n, n)?;
    ah.copy_from(a)?;
    ah.scale(h);
    let mut bh = big.block_mut(0, n, n, m)?;
    bh.copy_from(b)?;
    bh.scale(h);
    let mut e = w.mat(n + m, n + m)?;
    expm_into(big.as_ref(), &mut e, w.share())?;
    let [phi, gamma] = out;
    phi.copy_from(e.as_ref().block(0, 0, n, n)?)?;
    gamma.copy_from(e.as_ref().block(0, n, n, m)?)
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
    let mut scratch = Scratch::<S>::new();
    let n = f.rows();
    let (mut g, mut e) = (Mat::<S>::zeros(n, n)?, Mat::<S>::zeros(n, n)?);
    gramian_and_exp_into(
        f.view(),
        q.view(),
        t,
        [&mut g.view_mut(), &mut e.view_mut()],
        scratch.work(),
    )?;
    Ok((g, e))
}

/// Entries of [`gramian_and_exp_into`]'s workspace for n states.
pub const fn gramian_work(n: usize) -> usize {
    2 * (2 * n) * (2 * n) + expm_work(2 * n)
}

/// [`gramian_and_exp`] into (gramian, e^{FT}), with a workspace of at least [`gramian_work`]
/// entries.
pub fn gramian_and_exp_into(
    f: MatRef,
    q: MatRef,
    t: Real,
    out: [&mut MatMut; 2],
    mut w: Work,
) -> Result<()> {
    let n = f.rows();
    let mut big = w.mat(2 * n, 2 * n)?;
    let mut ft = big.block_mut(0, 0, n, n)?;
    transpose_into(f, &mut ft)?;
    ft.scale(-t);
    let mut qt = big.block_mut(0, n, n, n)?;
    qt.copy_from(q)?;
    qt.scale(t);
    let mut fs = big.block_mut(n, n, n, n)?;
    fs.copy_from(f)?;
    fs.scale(t);
    let mut g = w.mat(2 * n, 2 * n)?;
    expm_into(big.as_ref(), &mut g, w.share())?;
    let [gramian, e] = out;
    let (g12, g22) = (g.as_ref().block(0, n, n, n)?, g.as_ref().block(n, n, n, n)?);
    mul_tn_into(g22, g12, gramian)?;
    gramian.symmetrize();
    e.copy_from(g22)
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
