//! Redesign at events into the controller's exact-size [`Matrices`]: the warm-started LQR,
//! steady state and hold (`design.rs`), then the ZOH discretisation and the intermittent
//! predictor (`discretise`), all on views in the workspace the controller keeps; the capacity
//! forms ([`redesign`], [`redesign_with_lqr`]) run the same code in a stack [`Scratch`].

use super::Real;
use nalgebra::SMatrix;

use super::control::Matrices;
use super::dense::{Mat, Scratch};
use super::design::{Design, HoldSpec, Problem};
use super::expm::{expm_into, zoh_into};
use super::view::{mul_into, MatMut, MatRef, Work};
use super::{Error, Result};

/// The matrices of [`Matrices`] in dense form, before their sizes are fixed: what a design
/// discretises to. [`Matrices::from_design`] forms them at run time; icc forms them offline with
/// the same routine (at its own capacity: every operation here reads only the matrices' own
/// rows and columns, so the numbers do not depend on `S`) and emits them as constants.
#[derive(Clone, Copy, Debug)]
pub struct Discrete<const S: usize> {
    /// State feedback gain k.
    pub k: Mat<S>,
    /// Φ = e^{Ah}.
    pub phi: Mat<S>,
    /// Γ = ∫ e^{As} ds B.
    pub gamma: Mat<S>,
    /// Φ − Γk.
    pub phi_c: Mat<S>,
    /// Hold dynamics per sample.
    pub phi_h: Mat<S>,
    /// Hold gain K_h.
    pub k_h: Mat<S>,
    /// Hold output.
    pub hold_out: Mat<S>,
    /// Discrete predictor, state block.
    pub e_pp: Mat<S>,
    /// Discrete predictor, hold block.
    pub e_ph: Mat<S>,
    /// Steady state per reference.
    pub x_ss: Mat<S>,
    /// Steady-state input per reference.
    pub u_ss: Mat<S>,
    /// Riccati solution.
    pub p: Mat<S>,
}

impl<const S: usize> Discrete<S> {
    /// Discretises a design: Φ, Γ by ZOH, the hold per sample (Φ − Γk for the system-matched
    /// hold, so that SMH without disturbance reproduces discrete CC exactly; e^{A_h h} for the
    /// tapping hold) and the predictor over `delay_steps` samples of the ZOH model.
    pub fn from_design(
        d: &Design<S>,
        a: &Mat<S>,
        b: &Mat<S>,
        sample: Real,
        delay_steps: usize,
        system_matched: bool,
    ) -> Result<Self> {
        let mut scratch = Scratch::<S>::new();
        let mut w = scratch.work();
        let held = Held {
            k: d.lqr.k.view(),
            a_h: d.a_h.view(),
            hold_out: d.hold_out.view(),
        };
        let timing = (sample, delay_steps, system_matched);
        let [phi, gamma, phi_c, phi_h, e_pp, e_ph] =
            discretise(a.view(), b.view(), held, timing, &mut w)?;
        let copy = |m: &MatMut| Mat::<S>::from_view(m.as_ref());
        Ok(Discrete {
            k: d.lqr.k,
            phi: copy(&phi)?,
            gamma: copy(&gamma)?,
            phi_c: copy(&phi_c)?,
            phi_h: copy(&phi_h)?,
            k_h: d.k_h,
            hold_out: d.hold_out,
            e_pp: copy(&e_pp)?,
            e_ph: copy(&e_ph)?,
            x_ss: d.x_ss,
            u_ss: d.u_ss,
            p: d.lqr.p,
        })
    }
}

impl<const N: usize, const M: usize, const P: usize, const H: usize> Matrices<N, M, P, H> {
    /// Discretises a design ([`Discrete::from_design`]) into matrices of these sizes.
    pub fn from_design<const S: usize>(
        d: &Design<S>,
        a: &Mat<S>,
        b: &Mat<S>,
        sample: Real,
        delay_steps: usize,
        system_matched: bool,
    ) -> Result<Self> {
        Self::from_discrete(&Discrete::from_design(
            d,
            a,
            b,
            sample,
            delay_steps,
            system_matched,
        )?)
    }

    /// The matrices of a discretised design, or `BadDimensions` if its sizes are not N, M, P, H.
    pub fn from_discrete<const S: usize>(x: &Discrete<S>) -> Result<Self> {
        Ok(Matrices {
            k: x.k.to_matrix()?,
            phi: x.phi.to_matrix()?,
            gamma: x.gamma.to_matrix()?,
            phi_c: x.phi_c.to_matrix()?,
            phi_h: x.phi_h.to_matrix()?,
            k_h: x.k_h.to_matrix()?,
            hold_out: x.hold_out.to_matrix()?,
            e_pp: x.e_pp.to_matrix()?,
            e_ph: x.e_ph.to_matrix()?,
            x_ss: x.x_ss.to_matrix()?,
            u_ss: x.u_ss.to_matrix()?,
            p: x.p.to_matrix()?,
        })
    }
}

/// Redesign at an event (adaptive IC, §3.6.3): LQR warm-started from the previous P, steady
/// state, hold and predictor for the new (A, B). On any failure the caller keeps the old design.
pub fn redesign<const S: usize, const N: usize, const M: usize, const P: usize, const H: usize>(
    problem: &Problem<S>,
    previous: &Matrices<N, M, P, H>,
    sample: Real,
    delay_steps: usize,
) -> Result<Matrices<N, M, P, H>> {
    let mut scratch = Scratch::<S>::new();
    let mut out = *previous;
    let timing = (sample, delay_steps);
    redesign_into::<S, N, M, P, H>(problem.view(), previous, timing, &mut out, scratch.work())?;
    Ok(out)
}

/// Entries of [`redesign_into`]'s workspace for n (design) states, m inputs, p outputs and the
/// hold `hold` (a continuous law's is the system-matched one): the previous P, the new P and K,
/// then the warm-started CARE, or the design and its discretisation.
pub const fn redesign_work(n: usize, m: usize, p: usize, hold: HoldSpec) -> usize {
    let (care, rest) = (
        super::care::care_warm_work(n, m),
        redesign_with_lqr_work(n, m, p, hold),
    );
    2 * n * n + m * n + if care > rest { care } else { rest }
}

/// [`redesign`] of the problem `pr` into `out`, with a workspace of at least [`redesign_work`]
/// entries; `timing` is (sample, delay_steps). A failure may leave `out` partly written (as
/// [`redesign_with_lqr_into`]). `S` is the capacity of the cold CARE a failed warm start falls
/// back on.
pub fn redesign_into<
    const S: usize,
    const N: usize,
    const M: usize,
    const P: usize,
    const H: usize,
>(
    pr: super::design::ProblemRef,
    previous: &Matrices<N, M, P, H>,
    timing: (Real, usize),
    out: &mut Matrices<N, M, P, H>,
    mut w: Work,
) -> Result<()> {
    let mut p0 = w.mat(N, N)?;
    for i in 0..N {
        for j in 0..N {
            p0.set(i, j, previous.p.get((i, j)).copied().unwrap_or(0.0));
        }
    }
    let (mut p, mut k) = (w.mat(N, N)?, w.mat(M, N)?);
    super::care::care_warm_into::<S>(
        [pr.a, pr.b, pr.q, pr.r],
        p0.as_ref(),
        &mut p,
        &mut k,
        w.share(),
    )?;
    redesign_with_lqr_into(pr, [p.as_ref(), k.as_ref()], timing, out, w.share())
}

/// The last part of a redesign spread over samples: steady state, hold and predictor for the
/// new (A, B) of `problem`, whose LQR `lqr` was solved step by step.
pub fn redesign_with_lqr<
    const S: usize,
    const N: usize,
    const M: usize,
    const P: usize,
    const H: usize,
>(
    problem: &Problem<S>,
    lqr: super::care::Riccati<S>,
    sample: Real,
    delay_steps: usize,
) -> Result<Matrices<N, M, P, H>> {
    let mut scratch = Scratch::<S>::new();
    let mut out = Matrices::<N, M, P, H>::zeros();
    redesign_with_lqr_into(
        problem.view(),
        [lqr.p.view(), lqr.k.view()],
        (sample, delay_steps),
        &mut out,
        scratch.work(),
    )?;
    Ok(out)
}

/// Entries of [`redesign_with_lqr_into`]'s workspace.
pub const fn redesign_with_lqr_work(n: usize, m: usize, p: usize, hold: HoldSpec) -> usize {
    let nh = hold.states(n, m);
    let (design, discrete) = (
        super::design::design_with_lqr_work(n, m, p, hold),
        discretise_work(n, m, nh),
    );
    n * p + m * p + nh * nh + nh * n + m * nh + if design > discrete { design } else { discrete }
}

/// [`redesign_with_lqr`] of the problem `pr` and its LQR (P, K) into `out`, with a workspace of
/// at least [`redesign_with_lqr_work`] entries; `timing` is (sample, delay_steps). Every size
/// is checked before anything is written; a failure may leave `out` partly written, so a caller
/// keeping the design in force passes a copy of it.
pub fn redesign_with_lqr_into<const N: usize, const M: usize, const P: usize, const H: usize>(
    pr: super::design::ProblemRef,
    lqr: [MatRef; 2],
    timing: (Real, usize),
    out: &mut Matrices<N, M, P, H>,
    mut w: Work,
) -> Result<()> {
    let (n, m, p) = (pr.a.rows(), pr.b.cols(), pr.c.rows());
    let nh = pr.hold.states(n, m);
    if (n, m, p, nh) != (N, M, P, H) {
        return Err(Error::BadDimensions);
    }
    let (mut x_ss, mut u_ss) = (w.mat(n, p)?, w.mat(m, p)?);
    let (mut a_h, mut k_h, mut hold_out) = (w.mat(nh, nh)?, w.mat(nh, n)?, w.mat(m, nh)?);
    super::design::design_with_lqr_into(
        pr,
        lqr,
        [&mut x_ss, &mut u_ss, &mut a_h, &mut k_h, &mut hold_out],
        w.share(),
    )?;
    let system_matched = matches!(pr.hold, super::design::HoldSpec::SystemMatched);
    let held = Held {
        k: lqr[1],
        a_h: a_h.as_ref(),
        hold_out: hold_out.as_ref(),
    };
    let mut inner = w.share();
    let [phi, gamma, phi_c, phi_h, e_pp, e_ph] = discretise(
        pr.a,
        pr.b,
        held,
        (timing.0, timing.1, system_matched),
        &mut inner,
    )?;
    store(&mut out.k, lqr[1])?;
    store(&mut out.phi, phi.as_ref())?;
    store(&mut out.gamma, gamma.as_ref())?;
    store(&mut out.phi_c, phi_c.as_ref())?;
    store(&mut out.phi_h, phi_h.as_ref())?;
    store(&mut out.k_h, k_h.as_ref())?;
    store(&mut out.hold_out, hold_out.as_ref())?;
    store(&mut out.e_pp, e_pp.as_ref())?;
    store(&mut out.e_ph, e_ph.as_ref())?;
    store(&mut out.x_ss, x_ss.as_ref())?;
    store(&mut out.u_ss, u_ss.as_ref())?;
    store(&mut out.p, lqr[0])
}

/// What [`discretise`] needs of a design: the gain, the hold's matrix and its output.
#[derive(Clone, Copy)]
struct Held<'a> {
    k: MatRef<'a>,
    a_h: MatRef<'a>,
    hold_out: MatRef<'a>,
}

/// Entries of `discretise`'s workspace for n states, m inputs and nh hold states.
pub const fn discretise_work(n: usize, m: usize, nh: usize) -> usize {
    let big = (n + nh) * (n + nh);
    let (zoh, hold) = (
        super::expm::zoh_work(n, m),
        nh * nh + super::expm::expm_work(nh),
    );
    4 * n * n + n * m + nh * nh + 2 * n * nh + 3 * big + if zoh > hold { zoh } else { hold }
}

/// Φ, Γ, Φ − Γk, the hold per sample and the predictor blocks E_pp, E_ph of a design (see
/// [`Discrete::from_design`]), in the workspace. `timing` is (sample, delay_steps,
/// system_matched).
fn discretise<'w>(
    a: MatRef,
    b: MatRef,
    d: Held,
    timing: (Real, usize, bool),
    w: &mut Work<'w>,
) -> Result<[MatMut<'w>; 6]> {
    let (sample, delay_steps, system_matched) = timing;
    let (n, m, nh) = (a.rows(), b.cols(), d.a_h.rows());
    let (mut phi, mut gamma) = (w.mat(n, n)?, w.mat(n, m)?);
    zoh_into(a, b, sample, [&mut phi, &mut gamma], w.share())?;
    let mut phi_c = w.copy(phi.as_ref())?;
    let mut gk = w.mat(n, n)?;
    mul_into(gamma.as_ref(), d.k, &mut gk)?;
    phi_c.sub(gk.as_ref())?;
    let mut phi_h = w.mat(nh, nh)?;
    if system_matched {
        phi_h.copy_from(phi_c.as_ref())?;
    } else {
        let mut inner = w.share();
        let mut ah = inner.copy(d.a_h)?;
        ah.scale(sample);
        expm_into(ah.as_ref(), &mut phi_h, inner.share())?;
    }
    // [x_p; x_h](k+1) = [[Φ, −Γ·hold_out], [0, Φ_h]] [x_p; x_h](k), raised to the delay.
    let mut step = w.mat(n + nh, n + nh)?;
    step.block_mut(0, 0, n, n)?.copy_from(phi.as_ref())?;
    let mut gh = w.mat(n, nh)?;
    mul_into(gamma.as_ref(), d.hold_out, &mut gh)?;
    gh.scale(-1.0);
    step.block_mut(0, n, n, nh)?.copy_from(gh.as_ref())?;
    step.block_mut(n, n, nh, nh)?.copy_from(phi_h.as_ref())?;
    let (mut e, mut next) = (w.mat(n + nh, n + nh)?, w.mat(n + nh, n + nh)?);
    e.set_identity();
    for _ in 0..delay_steps {
        mul_into(step.as_ref(), e.as_ref(), &mut next)?;
        core::mem::swap(&mut e, &mut next);
    }
    let (mut e_pp, mut e_ph) = (w.mat(n, n)?, w.mat(n, nh)?);
    e_pp.copy_from(e.as_ref().block(0, 0, n, n)?)?;
    e_ph.copy_from(e.as_ref().block(0, n, n, nh)?)?;
    Ok([phi, gamma, phi_c, phi_h, e_pp, e_ph])
}

/// Copies view `v` into `m`, or `BadDimensions` unless it is R × C.
fn store<const R: usize, const C: usize>(m: &mut SMatrix<Real, R, C>, v: MatRef) -> Result<()> {
    if v.rows() != R || v.cols() != C {
        return Err(Error::BadDimensions);
    }
    for i in 0..R {
        for j in 0..C {
            if let Some(e) = m.get_mut((i, j)) {
                *e = v.at(i, j);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dense::rows as m;
    use crate::design::{design, HoldSpec};

    /// The pendulum on a cart of the Riccati tests, with its LQR weights and a hold.
    fn pendulum(hold: HoldSpec) -> Problem<16> {
        Problem {
            a: m(&[
                &[0.0, 0.0, 1.0, 0.0],
                &[0.0, 0.0, 0.0, 1.0],
                &[0.0, 97.77, -0.645, -0.325],
                &[0.0, 72.15, -0.325, -0.24],
            ]),
            b: m(&[&[0.0], &[0.0], &[268.76], &[135.42]]),
            c: m(&[&[1.0, 0.0, 0.0, 0.0], &[0.0, 1.0, 0.0, 0.0]]),
            q: Mat::from_fn(4, 4, |i, j| if i == j && i < 2 { 1.0 } else { 0.0 }).unwrap(),
            r: m(&[&[1.0]]),
            hold,
            delay: 0.003,
            integrators: 0,
        }
    }

    /// Whether two designs are equal bit for bit.
    fn same<const N: usize, const M: usize, const P: usize, const H: usize>(
        a: &Matrices<N, M, P, H>,
        b: &Matrices<N, M, P, H>,
    ) -> bool {
        fn bits<const N: usize, const M: usize, const P: usize, const H: usize>(
            m: &Matrices<N, M, P, H>,
        ) -> [&[Real]; 12] {
            [
                m.k.as_slice(),
                m.phi.as_slice(),
                m.gamma.as_slice(),
                m.phi_c.as_slice(),
                m.phi_h.as_slice(),
                m.k_h.as_slice(),
                m.hold_out.as_slice(),
                m.e_pp.as_slice(),
                m.e_ph.as_slice(),
                m.x_ss.as_slice(),
                m.u_ss.as_slice(),
                m.p.as_slice(),
            ]
        }
        bits(a).iter().zip(bits(b).iter()).all(|(x, y)| {
            x.iter()
                .zip(y.iter())
                .all(|(p, q)| p.to_bits() == q.to_bits())
        })
    }

    /// The redesign of `changed` from `previous` in a workspace of `need` entries (NaN before),
    /// and how many of them it wrote.
    fn in_declared_workspace(
        changed: &Problem<16>,
        previous: &Matrices<4, 1, 2, 4>,
        need: usize,
    ) -> (Matrices<4, 1, 2, 4>, usize) {
        let mut whole = [Real::NAN; 8192];
        let buf = &mut whole[..need];
        let mut got = *previous;
        redesign_into::<16, 4, 1, 2, 4>(
            changed.view(),
            previous,
            (1e-3, 3),
            &mut got,
            Work::new(buf),
        )
        .unwrap();
        let used = buf.iter().rposition(|v| !v.is_nan()).map_or(0, |i| i + 1);
        (got, used)
    }

    /// A redesign in a workspace of exactly `redesign_work` entries succeeds for each hold, and
    /// gives the capacity wrapper's design bit for bit; one entry fewer is a `BadDimensions`
    /// error, not a panic, for every size on the way — the declared size is the exact need.
    #[test]
    fn a_redesign_needs_exactly_its_declared_workspace() {
        let holds = [
            HoldSpec::SystemMatched,
            HoldSpec::Tapping {
                pole: 20.0,
                n: 4,
                horizon: 0.05,
                full: true,
            },
            HoldSpec::Tapping {
                pole: 20.0,
                n: 4,
                horizon: 0.05,
                full: false,
            },
        ];
        for hold in holds {
            let problem = pendulum(hold);
            let start = design(&problem, None).unwrap();
            let previous = Matrices::<4, 1, 2, 4>::from_design(
                &start,
                &problem.a,
                &problem.b,
                1e-3,
                3,
                hold == HoldSpec::SystemMatched,
            )
            .unwrap();
            // The plant a redesign sees: the pendulum 5 % heavier.
            let mut changed = problem;
            changed.a = problem.a.scale(1.05);
            let want = redesign(&changed, &previous, 1e-3, 3).unwrap();
            let need = redesign_work(4, 1, 2, hold);
            let (got, used) = in_declared_workspace(&changed, &previous, need);
            assert!(same(&got, &want), "{hold:?}");
            assert!(used <= need, "{hold:?}: {used} of {need}");
            let mut short = [0.0; 8192];
            let short = &mut short[..used - 1];
            let mut out = previous;
            let r = redesign_into::<16, 4, 1, 2, 4>(
                changed.view(),
                &previous,
                (1e-3, 3),
                &mut out,
                Work::new(short),
            );
            assert_eq!(r, Err(Error::BadDimensions), "{hold:?}");
        }
    }

    /// A warm start that cannot run (P = 0: no feedback, and the pendulum is unstable) falls
    /// back on the cold CARE inside the same declared workspace, and finds the cold design's
    /// gain.
    #[test]
    fn a_failed_warm_start_solves_cold_within_the_declared_workspace() {
        let hold = HoldSpec::SystemMatched;
        let problem = pendulum(hold);
        let start = design(&problem, None).unwrap();
        let mut previous =
            Matrices::<4, 1, 2, 4>::from_design(&start, &problem.a, &problem.b, 1e-3, 3, true)
                .unwrap();
        previous.p.fill(0.0);
        let mut changed = problem;
        changed.a = problem.a.scale(1.05);
        let cold = design(&changed, None).unwrap();
        let need = redesign_work(4, 1, 2, hold);
        let (got, used) = in_declared_workspace(&changed, &previous, need);
        assert!(used <= need, "{used} of {need}");
        for j in 0..4 {
            let (k, want) = (got.k[(0, j)], cold.lqr.k.at(0, j));
            assert!(
                (k - want).abs() <= 1e-9 * want.abs().max(1.0),
                "{j}: {k} against {want}"
            );
        }
    }
}
