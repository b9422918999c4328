//! Continuous algebraic Riccati and Lyapunov equations for small dense systems, by the matrix
//! sign function (no reordered Schur form needed), with a warm-started Newton–Kleinman
//! refinement for redesign at events. Every iteration is capped, so the work is bounded.

use super::balance::{balancing_power_of_two, Balance};
pub use super::dare::dare;
use super::dense::{Mat, Scratch};
use super::lyapunov;
use super::newton::{newton_kleinman, newton_kleinman_into, newton_kleinman_work, unbalanced};
pub use super::newton::{residual, residual_of, residual_work, NewtonSteps, Riccati};
use super::view::{cholesky_in_place, mul_into, mul_tn_into, solve_in_place, transpose_into};
use super::view::{MatMut, MatRef, Work};
use super::Real;
use super::{Error, Result};

pub use super::lyapunov::{lyapunov, lyapunov_direct, lyapunov_sign, sign, DIRECT_LYAPUNOV_MAX};

/// The Hamiltonian of the CARE, shared with its Schur fallback (which owns it, so that the
/// two solvers' modules import in one direction only).
pub use super::schur::hamiltonian;

/// Cold-start CARE by the sign function of the Hamiltonian
/// H = [[A, −BR⁻¹Bᵀ], [−Q, −Aᵀ]], then Newton–Kleinman polishing, on the balanced system
/// ([`Balance`]).
pub fn care<const S: usize>(a: &Mat<S>, b: &Mat<S>, q: &Mat<S>, r: &Mat<S>) -> Result<Riccati<S>> {
    let d = Balance::of(a);
    let sol = care_unbalanced(&d.a(a)?, &d.b(b)?, &d.q(q)?, r)?;
    unbalanced(&d, sol)
}

fn care_unbalanced<const S: usize>(
    a: &Mat<S>,
    b: &Mat<S>,
    q: &Mat<S>,
    r: &Mat<S>,
) -> Result<Riccati<S>> {
    let mut scratch = Scratch::<S>::new();
    let (mut p, mut k) = (
        Mat::<S>::zeros(a.rows(), a.rows())?,
        Mat::<S>::zeros(b.cols(), a.rows())?,
    );
    care_cold_into::<S>(
        [a.view(), b.view(), q.view(), r.view()],
        &mut p.view_mut(),
        &mut k.view_mut(),
        scratch.work(),
    )?;
    Ok(Riccati { p, k })
}

/// The largest relative residual ([`residual`]) a Newton-polished solution may keep.
pub const ACCEPTED_RESIDUAL: Real = super::tol::ACCEPTED_RESIDUAL;
/// The largest relative residual of an ordered-Schur solution that Newton–Kleinman could not
/// polish (its closed loop too close to marginal for the Lyapunov steps): the best solution
/// there is (CAREX 17 ends at 4.7e-7, where scipy's residual is as large in absolute terms).
pub const SCHUR_ACCEPTED_RESIDUAL: Real = super::tol::SCHUR_ACCEPTED_RESIDUAL;

/// Entries of [`care_cold_into`]'s workspace for n states and m inputs.
pub const fn care_cold_work(n: usize, m: usize) -> usize {
    let h = 2 * n;
    // G; then Bᵀ and R's copies, or the Hamiltonian with its sign function and then the
    // normal equations of P, or Newton–Kleinman.
    let gain = 2 * m * n + m * m;
    let sign = h * h + max(lyapunov::sign_work(h), 2 * h * n + 2 * n * n);
    n * n + max(gain, max(sign, newton_kleinman_work(n, m)))
}

const fn max(a: usize, b: usize) -> usize {
    if a > b {
        a
    } else {
        b
    }
}

/// Cold-start CARE on views, of a balanced system (`abqr` = (A, B, Q, R)): the sign function of
/// the Hamiltonian, then Newton–Kleinman polishing, into `p` (n × n) and `k` (m × n), with a
/// workspace of at least [`care_cold_work`] entries. Only its ordered-Schur fallback, for
/// Hamiltonians the sign function stalls on (eigenvalues near the imaginary axis), works on
/// capacity-`S` matrices, in a frame of its own.
pub fn care_cold_into<const S: usize>(
    abqr: [MatRef; 4],
    p: &mut MatMut,
    k: &mut MatMut,
    mut w: Work,
) -> Result<()> {
    let [a, b, q, r] = abqr;
    let (n, m) = (a.rows(), b.cols());
    if a.cols() != n || b.rows() != n || q.rows() != n || q.cols() != n || r.rows() != m {
        return Err(Error::BadDimensions);
    }
    let mut g = w.mat(n, n)?;
    {
        let mut ws = w.share();
        cholesky_in_place(&mut ws.copy(r)?)?;
        let mut bt = ws.mat(m, n)?;
        transpose_into(b, &mut bt)?;
        solve_in_place(&mut ws.copy(r)?, &mut bt)?;
        mul_into(b, bt.as_ref(), &mut g)?;
    }
    // The Hamiltonian is solved for P̃ = P/γ, whose equation has G̃ = γG and Q̃ = Q/γ: with γ
    // the power of two nearest √(‖Q‖/‖G‖) its blocks are of one size (a motor's B makes ‖G‖
    // ~1e5 × ‖Q‖ for the pendulum, beyond the sign function's inverses in f32).
    let gamma = balancing_power_of_two(q.norm1(), g.as_ref().norm1());
    match care_sign_into(abqr, g.as_ref(), gamma, (p, k), w.share()) {
        Err(Error::NotConverged | Error::NotStabilizable | Error::Singular) => {
            care_schur_polished::<S>(abqr, g.as_ref(), gamma, p, k)
        }
        done => done,
    }
}

/// The sign-function path of [`care_cold_into`] (G = B R⁻¹ Bᵀ), on the Hamiltonian of the
/// scaled equation (γG, Q/γ, solved for P/γ); Newton–Kleinman polishes P itself.
fn care_sign_into(
    abqr: [MatRef; 4],
    g: MatRef,
    gamma: Real,
    (p, k): (&mut MatMut, &mut MatMut),
    mut w: Work,
) -> Result<()> {
    let [a, _, q, _] = abqr;
    let n = a.rows();
    let mut h = w.mat(2 * n, 2 * n)?;
    super::schur::hamiltonian_into(a, g, q, [gamma, 1.0 / gamma], &mut h)?;
    lyapunov::sign_in_place(&mut h, w.share()).map_err(|e| {
        if e == Error::NotConverged {
            Error::NotStabilizable
        } else {
            e
        }
    })?;
    // [W12; W22 + I] P = −[W11 + I; W21], solved in the least-squares sense.
    let (mut lhs, mut rhs) = (w.mat(2 * n, n)?, w.mat(2 * n, n)?);
    for i in 0..n {
        for j in 0..n {
            let id = if i == j { 1.0 } else { 0.0 };
            lhs.set(i, j, h.at(i, n + j));
            lhs.set(n + i, j, h.at(n + i, n + j) + id);
            rhs.set(i, j, -(h.at(i, j) + id));
            rhs.set(n + i, j, -h.at(n + i, j));
        }
    }
    let (mut normal, mut solution) = (w.mat(n, n)?, w.mat(n, n)?);
    mul_tn_into(lhs.as_ref(), lhs.as_ref(), &mut normal)?;
    mul_tn_into(lhs.as_ref(), rhs.as_ref(), &mut solution)?;
    solve_in_place(&mut normal, &mut solution).map_err(|_| Error::NotStabilizable)?;
    solution.symmetrize();
    solution.scale(gamma);
    p.copy_from(solution.as_ref())?;
    newton_kleinman_into(abqr, p, k, Some(g), w.share())
}

/// The ordered-Schur fallback of [`care_cold_into`]: the sign function stalls near the
/// imaginary axis, the ordered Schur method does not. Newton–Kleinman then polishes (a step can
/// only lower the residual), and the Schur solution stands where Newton cannot run (a loop too
/// close to marginal). On capacity matrices, in a frame of its own (only a Hamiltonian the sign
/// function fails on pays for its stack).
#[inline(never)]
#[cold]
fn care_schur_polished<const S: usize>(
    abqr: [MatRef; 4],
    g: MatRef,
    gamma: Real,
    p: &mut MatMut,
    k: &mut MatMut,
) -> Result<()> {
    let [a, b, q, r] = abqr.map(Mat::<S>::from_view);
    let (a, b, q, r, g) = (a?, b?, q?, r?, Mat::<S>::from_view(g)?);
    let schur = super::schur::care_schur(&a, &g.scale(gamma), &q.scale(1.0 / gamma))?.scale(gamma);
    let sol = match newton_kleinman(&a, &b, &q, &r, &schur, Some(&g)) {
        Ok(sol) => sol,
        Err(_) if residual(&a, &b, &q, &r, &schur)? <= SCHUR_ACCEPTED_RESIDUAL => {
            let k = r.solve(&b.transpose().mul(&schur)?)?.finite()?;
            Riccati { p: schur, k }
        }
        Err(e) => return Err(e),
    };
    p.copy_from(sol.p.view())?;
    k.copy_from(sol.k.view())
}

/// CARE from a previous solution `p0` (the last event's design): Newton–Kleinman steps, each a
/// Lyapunov solve; falls back to [`care`] if `p0` does not stabilise the new (A, B).
pub fn care_warm<const S: usize>(
    a: &Mat<S>,
    b: &Mat<S>,
    q: &Mat<S>,
    r: &Mat<S>,
    p0: &Mat<S>,
) -> Result<Riccati<S>> {
    let mut scratch = Scratch::<S>::new();
    let (mut p, mut k) = (*p0, Mat::<S>::zeros(b.cols(), a.rows())?);
    care_warm_into::<S>(
        [a.view(), b.view(), q.view(), r.view()],
        p0.view(),
        &mut p.view_mut(),
        &mut k.view_mut(),
        scratch.work(),
    )?;
    Ok(Riccati { p, k })
}

/// Entries of [`care_warm_into`]'s workspace for n states and m inputs: the balanced system,
/// then Newton–Kleinman or its cold fallback.
pub const fn care_warm_work(n: usize, m: usize) -> usize {
    2 * n * n + n * m + max(newton_kleinman_work(n, m), care_cold_work(n, m))
}

/// [`care_warm`] on views (`abqr` = (A, B, Q, R)): P into `p` (n × n) and K into `k` (m × n),
/// with a workspace of at least [`care_warm_work`] entries. `S` is the capacity of the cold
/// solve's ordered-Schur fallback ([`care_cold_into`]), which runs in a frame of its own.
pub fn care_warm_into<const S: usize>(
    abqr: [MatRef; 4],
    p0: MatRef,
    p: &mut MatMut,
    k: &mut MatMut,
    mut w: Work,
) -> Result<()> {
    let [a, b, q, r] = abqr;
    let d = Balance::<S>::of_view(a);
    let (n, m) = (a.rows(), b.cols());
    let (mut ab, mut bb, mut qb) = (w.mat(n, n)?, w.mat(n, m)?, w.mat(n, n)?);
    d.balance_a(a, &mut ab)?;
    d.balance_b(b, &mut bb)?;
    d.balance_q(q, &mut qb)?;
    d.balance_q(p0, p)?;
    let balanced = [ab.as_ref(), bb.as_ref(), qb.as_ref(), r];
    match newton_kleinman_into(balanced, p, k, None, w.share()) {
        Ok(()) => {}
        Err(Error::NotStabilizable) | Err(Error::NotConverged) | Err(Error::Singular) => {
            care_cold_into::<S>(balanced, p, k, w.share())?;
        }
        Err(e) => return Err(e),
    }
    d.unbalance(p, k);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::newton::{exact_line_search, quadratic_tail};
    use super::*;
    use crate::dense::rows as m;
    type M = Mat<16>;

    #[test]
    fn exact_line_search_minimises_the_quartic() {
        // R = V = 1: f(t) = ((1 − t) − t²)², zero at t² + t − 1 = 0, t = (√5 − 1)/2.
        let t = exact_line_search(m(&[&[1.0]]).view(), m(&[&[1.0]]).view()).unwrap();
        assert!((t - (libm::sqrt(5.0) - 1.0) / 2.0).abs() < 1e-12, "{t}");
        // V = 0 (a linear problem): the full Newton step.
        assert_eq!(
            exact_line_search(m(&[&[2.0]]).view(), m(&[&[0.0]]).view()).unwrap(),
            1.0
        );
    }

    /// One step at a time reaches the one-shot warm start's solution, and a scalar's is the
    /// closed form: for ẋ = ax + bu with cost q x² + r u², p = r(a + √(a² + b²q/r))/b².
    #[test]
    fn newton_steps_one_at_a_time_reach_the_warm_solution() {
        let (a, b, q, r) = (
            m(&[&[0.0, 1.0], &[9.0, -0.5]]),
            m(&[&[0.0], &[2.0]]),
            M::identity(2).unwrap(),
            m(&[&[0.1]]),
        );
        let start = care(&a, &b, &q, &r).unwrap();
        // The plant changes by 5 %: both solvers start from the old solution.
        let a2 = m(&[&[0.0, 1.0], &[9.45, -0.5]]);
        let warm = care_warm(&a2, &b, &q, &r, &start.p).unwrap();
        let mut steps = NewtonSteps::<2, 1>::new(a2.view(), b.view(), start.p.view()).unwrap();
        while !steps
            .advance(q.view(), r.view(), Scratch::<16>::new().work())
            .unwrap()
        {}
        assert!(steps.steps() > 1 && steps.steps() < 10, "{}", steps.steps());
        let got = steps.solution::<16>().unwrap();
        let err = got.p.sub(&warm.p).unwrap().norm1() / warm.p.norm1();
        assert!(err < 1e-12, "{err}");
        // A scalar plant against the closed form.
        let (a, b, q, r) = (1.5, 0.5, 2.0, 0.25);
        let exact = r * (a + libm::sqrt(a * a + b * b * q / r)) / (b * b);
        let (a1, b1, p1) = (m(&[&[a]]), m(&[&[b]]), m(&[&[1.2 * exact]]));
        let mut steps = NewtonSteps::<1, 1>::new(a1.view(), b1.view(), p1.view()).unwrap();
        while !steps
            .advance(
                m(&[&[q]]).view(),
                m(&[&[r]]).view(),
                Scratch::<16>::new().work(),
            )
            .unwrap()
        {}
        let p = steps.solution::<16>().unwrap().p.at(0, 0);
        assert!((p - exact).abs() < 1e-12 * exact, "{p} against {exact}");
    }

    /// A start whose gain does not stabilise the new plant ends in an error (no cold
    /// fallback), as a spread redesign must: the caller keeps its design.
    #[test]
    fn newton_steps_from_a_destabilising_start_fail() {
        let (a1, b1, p1) = (m(&[&[3.0]]), m(&[&[1.0]]), m(&[&[0.1]]));
        let mut steps = NewtonSteps::<1, 1>::new(a1.view(), b1.view(), p1.view()).unwrap();
        // k = p·b/r = 0.1 leaves a − bk = 2.9 > 0: the Lyapunov equation has no solution.
        let r = (0..5).try_for_each(|_| {
            steps
                .advance(
                    m(&[&[1.0]]).view(),
                    m(&[&[1.0]]).view(),
                    Scratch::<16>::new().work(),
                )
                .map(|_| ())
        });
        assert!(r.is_err());
    }

    #[test]
    fn double_integrator_closed_form() {
        // A = [[0,1],[0,0]], B = [0;1], Q = I, R = 1: P = [[√3, 1], [1, √3]], K = [1, √3].
        let sol = care(
            &m(&[&[0.0, 1.0], &[0.0, 0.0]]),
            &m(&[&[0.0], &[1.0]]),
            &M::identity(2).unwrap(),
            &m(&[&[1.0]]),
        )
        .unwrap();
        let s3 = libm::sqrt(3.0);
        assert!(sol.p.sub(&m(&[&[s3, 1.0], &[1.0, s3]])).unwrap().max_abs() < 1e-12);
        assert!(sol.k.sub(&m(&[&[1.0, s3]])).unwrap().max_abs() < 1e-12);
    }

    #[test]
    fn scalar_closed_form_for_unstable_plant() {
        // 2aP − b²P²/r + q = 0 → P = r(a + √(a² + b²q/r))/b².
        let (a, b, q, r) = (3.0, 0.5, 2.0, 0.1);
        let sol = care(&m(&[&[a]]), &m(&[&[b]]), &m(&[&[q]]), &m(&[&[r]])).unwrap();
        let want = r * (a + libm::sqrt(a * a + b * b * q / r)) / (b * b);
        assert!((sol.p.at(0, 0) - want).abs() < 1e-10 * want);
    }

    /// The early end of a quadratically converging warm start: steps 1e-6 then 1e-12 predict a
    /// next step of 1e-24 (end), a linear rate or a growing step does not; and the warm
    /// solution it returns is the closed form's, from starts near and far.
    #[test]
    fn a_quadratic_tail_ends_the_warm_start_at_the_closed_form() {
        assert!(quadratic_tail(Some(1e-6), 1e-12));
        assert!(!quadratic_tail(None, 1e-12));
        assert!(!quadratic_tail(Some(1e-3), 5e-4));
        assert!(
            !quadratic_tail(Some(1e-3), 1e-6),
            "a predicted 1e-12 is not yet a rounding"
        );
        assert!(!quadratic_tail(Some(1e-6), 2e-6));
        // ẋ = ax + bu, cost q x² + r u²: p = r(a + √(a² + b²q/r))/b².
        let (a, b, q, r) = (1.5, 0.5, 2.0, 0.25);
        let exact = r * (a + libm::sqrt(a * a + b * b * q / r)) / (b * b);
        for start in [1.0 + 1e-6, 1.0 + 1e-3, 1.5, 4.0] {
            let p = care_warm(
                &m(&[&[a]]),
                &m(&[&[b]]),
                &m(&[&[q]]),
                &m(&[&[r]]),
                &m(&[&[start * exact]]),
            )
            .unwrap()
            .p
            .at(0, 0);
            assert!(
                (p - exact).abs() <= 4.0 * Real::EPSILON * exact,
                "{start}: {p} against {exact}"
            );
        }
    }

    #[test]
    fn warm_start_agrees_with_cold_start() {
        let a = m(&[
            &[0.0, 0.0, 1.0, 0.0],
            &[0.0, 0.0, 0.0, 1.0],
            &[0.0, 97.77, -0.645, -0.325],
            &[0.0, 72.15, -0.325, -0.24],
        ]);
        let b = m(&[&[0.0], &[0.0], &[268.76], &[135.42]]);
        let q = M::from_fn(4, 4, |i, j| if i == j && i < 2 { 1.0 } else { 0.0 }).unwrap();
        let r = m(&[&[1.0]]);
        let cold = care(&a, &b, &q, &r).unwrap();
        assert!(residual(&a, &b, &q, &r, &cold.p).unwrap() < 1e-10);
        let a2 = a.scale(1.01);
        let warm = care_warm(&a2, &b, &q, &r, &cold.p).unwrap();
        let cold2 = care(&a2, &b, &q, &r).unwrap();
        assert!(warm.p.sub(&cold2.p).unwrap().max_abs() < 1e-8 * cold2.p.max_abs());
    }

    #[test]
    fn uncontrollable_unstable_mode_is_reported() {
        // The unstable mode x2 is not reachable from u.
        let a = m(&[&[-1.0, 0.0], &[0.0, 2.0]]);
        let b = m(&[&[1.0], &[0.0]]);
        let got = care(&a, &b, &M::identity(2).unwrap(), &m(&[&[1.0]]));
        assert!(
            matches!(got, Err(Error::NotStabilizable) | Err(Error::Singular)),
            "{got:?}"
        );
    }

    #[test]
    fn lyapunov_closed_form_and_unstable_rejected() {
        // Scalar: 2fX + q = 0 → X = −q/(2f).
        let x = lyapunov(&m(&[&[-2.0]]), &m(&[&[3.0]])).unwrap();
        assert!((x.at(0, 0) - 0.75).abs() < 1e-14);
        assert_eq!(
            lyapunov(&m(&[&[1.0]]), &m(&[&[1.0]])),
            Err(Error::NotStabilizable)
        );
    }

    #[test]
    fn direct_and_sign_lyapunov_agree() {
        // Two algorithms on random Hurwitz matrices (shifted left of their spectral bound) of
        // every size the direct method takes.
        let mut seed = 7u64;
        let mut rand = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        for n in 1..=DIRECT_LYAPUNOV_MAX {
            let mut raw = M::zeros(n, n).unwrap();
            let mut g = M::zeros(n, n).unwrap();
            for i in 0..n {
                for j in 0..n {
                    raw.set(i, j, rand());
                    g.set(i, j, rand());
                }
            }
            let shift = raw.norm1() + 0.5;
            let f = raw.sub(&M::identity(n).unwrap().scale(shift)).unwrap();
            let q = g.mul(&g.transpose()).unwrap();
            let direct = lyapunov_direct(&f, &q).unwrap();
            let sign = lyapunov_sign(&f, &q).unwrap();
            assert!(
                direct.sub(&sign).unwrap().max_abs() < 1e-10 * (1.0 + sign.max_abs()),
                "n = {n}"
            );
            // And the residual of the equation itself.
            let res = f
                .transpose()
                .mul(&direct)
                .unwrap()
                .add(&direct.mul(&f).unwrap())
                .unwrap()
                .add(&q)
                .unwrap();
            assert!(res.max_abs() < 1e-11 * (1.0 + q.max_abs()), "n = {n}");
        }
    }

    #[test]
    fn direct_lyapunov_rejects_unstable_and_marginal() {
        // Unstable but with a unique (indefinite) solution: rejected by the certificate.
        let f = m(&[&[1.0, 0.0], &[0.0, -2.0]]);
        assert_eq!(
            lyapunov_direct(&f, &M::identity(2).unwrap()),
            Err(Error::NotStabilizable)
        );
        // λ₁ + λ₂ = 0: singular operator.
        let f = m(&[&[1.0, 0.0], &[0.0, -1.0]]);
        assert_eq!(
            lyapunov_direct(&f, &M::identity(2).unwrap()),
            Err(Error::NotStabilizable)
        );
    }

    #[test]
    fn bad_weights_are_errors() {
        let a = m(&[&[0.0]]);
        assert_eq!(
            care(&a, &a, &a, &m(&[&[-1.0]])).map(|_| ()),
            Err(Error::NotPositiveDefinite)
        );
        assert_eq!(
            care(&a, &a, &m(&[&[f64::NAN]]), &m(&[&[1.0]])).map(|_| ()),
            Err(Error::NonFinite)
        );
    }
}
