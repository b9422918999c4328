//! Continuous algebraic Riccati and Lyapunov equations for small dense systems, by the matrix
//! sign function (no reordered Schur form needed), with a warm-started Newton–Kleinman
//! refinement for redesign at events. Every iteration is capped, so the work is bounded.

use super::balance::{balancing_power_of_two, Balance};
pub use super::dare::dare;
use super::dense::{Mat, Scratch};
use super::view::{mul_into, mul_tn_into, solve_in_place, transpose_into, MatMut, MatRef, Work};
use super::Real;
use super::{Error, Result};

pub use super::lyapunov::{lyapunov, lyapunov_direct, lyapunov_sign, sign, DIRECT_LYAPUNOV_MAX};

/// Cap on Newton–Kleinman steps.
const MAX_NEWTON_STEPS: usize = 30;

/// The stabilising solution of Aᵀ P + P A − P B R⁻¹ Bᵀ P + Q = 0 and the gain K = R⁻¹ Bᵀ P.
#[derive(Clone, Copy, Debug)]
pub struct Riccati<const S: usize> {
    /// P.
    pub p: Mat<S>,
    /// K = R⁻¹ Bᵀ P.
    pub k: Mat<S>,
}

/// Relative residual ‖AᵀP + PA − PBR⁻¹BᵀP + Q‖₁ / (‖Q‖₁ + ‖AᵀP‖₁).
pub fn residual<const S: usize>(
    a: &Mat<S>,
    b: &Mat<S>,
    q: &Mat<S>,
    r: &Mat<S>,
    p: &Mat<S>,
) -> Result<Real> {
    let mut scratch = Scratch::<S>::new();
    residual_of(
        a.view(),
        b.view(),
        q.view(),
        r.view(),
        p.view(),
        scratch.work(),
    )
}

/// Entries of [`residual_of`]'s workspace for n states and m inputs.
pub const fn residual_work(n: usize, m: usize) -> usize {
    // Bᵀ, R's copy and R⁻¹Bᵀ; G; then AᵀP, the residual, PG and PGP.
    2 * m * n + m * m + n * n + 4 * n * n
}

/// [`residual`] on views, with a workspace of at least [`residual_work`] entries.
pub fn residual_of(
    a: MatRef,
    b: MatRef,
    q: MatRef,
    r: MatRef,
    p: MatRef,
    mut w: Work,
) -> Result<Real> {
    let (n, m) = (a.rows(), b.cols());
    let mut bt = w.mat(m, n)?;
    transpose_into(b, &mut bt)?;
    let mut rc = w.copy(r)?;
    solve_in_place(&mut rc, &mut bt)?;
    let mut g = w.mat(n, n)?;
    mul_into(b, bt.as_ref(), &mut g)?;
    let (res, atp) = residual_matrix(a, g.as_ref(), q, p, &mut w)?;
    let (res, atp) = (res.as_ref().norm1(), atp.as_ref().norm1());
    Ok(res / (q.norm1() + atp).max(Real::MIN_POSITIVE))
}

/// AᵀP + PA − PGP + Q (G = BR⁻¹Bᵀ), with AᵀP, in the workspace.
fn residual_matrix<'w>(
    a: MatRef,
    g: MatRef,
    q: MatRef,
    p: MatRef,
    w: &mut Work<'w>,
) -> Result<(MatMut<'w>, MatMut<'w>)> {
    let n = a.rows();
    let mut atp = w.mat(n, n)?;
    mul_tn_into(a, p, &mut atp)?;
    let mut res = w.mat(n, n)?;
    for i in 0..n {
        for j in 0..n {
            res.set(i, j, atp.at(i, j) + atp.at(j, i));
        }
    }
    let mut pg = w.mat(n, n)?;
    mul_into(p, g, &mut pg)?;
    let mut pgp = w.mat(n, n)?;
    mul_into(pg.as_ref(), p, &mut pgp)?;
    res.sub(pgp.as_ref())?;
    res.add(q)?;
    Ok((res, atp))
}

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
    let n = a.rows();
    if a.cols() != n || b.rows() != n || q.rows() != n || r.rows() != b.cols() {
        return Err(Error::BadDimensions);
    }
    r.cholesky()?;
    let g = b.mul(&r.solve(&b.transpose())?)?;
    // The Hamiltonian is solved for P̃ = P/γ, whose equation has G̃ = γG and Q̃ = Q/γ: with γ
    // the power of two nearest √(‖Q‖/‖G‖) its blocks are of one size (a motor's B makes ‖G‖
    // ~1e5 × ‖Q‖ for the pendulum, beyond the sign function's inverses in f32).
    let gamma = balancing_power_of_two(q.norm1(), g.norm1());
    let (g_s, q_s) = (g.scale(gamma), q.scale(1.0 / gamma));
    match care_sign(a, b, q, r, &g, gamma, &g_s, &q_s) {
        Ok(sol) => Ok(sol),
        Err(Error::NotConverged | Error::NotStabilizable | Error::Singular) => {
            // The sign function stalls near the imaginary axis: the ordered Schur method does
            // not. Newton–Kleinman then polishes (a step can only lower the residual), and the
            // Schur solution stands where Newton cannot run (a loop too close to marginal).
            let p = super::schur::care_schur(a, &g_s, &q_s)?.scale(gamma);
            match newton_kleinman(a, b, q, r, &p, Some(&g)) {
                Ok(sol) => Ok(sol),
                Err(_) if residual(a, b, q, r, &p)? <= SCHUR_ACCEPTED_RESIDUAL => {
                    let k = r.solve(&b.transpose().mul(&p)?)?.finite()?;
                    Ok(Riccati { p, k })
                }
                Err(e) => Err(e),
            }
        }
        Err(e) => Err(e),
    }
}

/// The largest relative residual ([`residual`]) a Newton-polished solution may keep.
pub const ACCEPTED_RESIDUAL: Real = super::tol::ACCEPTED_RESIDUAL;
/// The largest relative residual of an ordered-Schur solution that Newton–Kleinman could not
/// polish (its closed loop too close to marginal for the Lyapunov steps): the best solution
/// there is (CAREX 17 ends at 4.7e-7, where scipy's residual is as large in absolute terms).
pub const SCHUR_ACCEPTED_RESIDUAL: Real = super::tol::SCHUR_ACCEPTED_RESIDUAL;

/// The sign-function path of [`care`] (G = B R⁻¹ Bᵀ), on the Hamiltonian of the scaled
/// equation (`g_s` = γG, `q_s` = Q/γ, solved for P/γ); Newton–Kleinman polishes P itself.
#[allow(clippy::too_many_arguments)]
fn care_sign<const S: usize>(
    a: &Mat<S>,
    b: &Mat<S>,
    q: &Mat<S>,
    r: &Mat<S>,
    g: &Mat<S>,
    gamma: Real,
    g_s: &Mat<S>,
    q_s: &Mat<S>,
) -> Result<Riccati<S>> {
    let n = a.rows();
    let w = sign(&hamiltonian(a, g_s, q_s)?).map_err(|e| {
        if e == Error::NotConverged {
            Error::NotStabilizable
        } else {
            e
        }
    })?;
    // [W12; W22 + I] P = −[W11 + I; W21], solved in the least-squares sense.
    let id = Mat::<S>::identity(n)?;
    let mut lhs = Mat::<S>::zeros(2 * n, n)?;
    lhs.set_block(0, 0, &w.block(0, n, n, n)?)?;
    lhs.set_block(n, 0, &w.block(n, n, n, n)?.add(&id)?)?;
    let mut rhs = Mat::<S>::zeros(2 * n, n)?;
    rhs.set_block(0, 0, &w.block(0, 0, n, n)?.add(&id)?.scale(-1.0))?;
    rhs.set_block(n, 0, &w.block(n, 0, n, n)?.scale(-1.0))?;
    let lt = lhs.transpose();
    let p = lt
        .mul(&lhs)?
        .solve(&lt.mul(&rhs)?)
        .map_err(|_| Error::NotStabilizable)?
        .symmetrize()
        .scale(gamma);
    newton_kleinman(a, b, q, r, &p, Some(g))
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

/// Entries of [`care_warm_into`]'s workspace for n states and m inputs (the warm path; the
/// cold fallback works on capacity-`S` matrices of its own).
pub const fn care_warm_work(n: usize, m: usize) -> usize {
    2 * n * n + n * m + newton_kleinman_work(n, m)
}

/// [`care_warm`] on views (`abqr` = (A, B, Q, R)): P into `p` (n × n) and K into `k` (m × n),
/// with a workspace of at least [`care_warm_work`] entries. `S` is the capacity of the cold
/// solve it falls back on, which runs in a frame of its own.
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
            cold_care::<S>(balanced, p, k)?;
        }
        Err(e) => return Err(e),
    }
    d.unbalance(p, k);
    Ok(())
}

/// The cold solve of [`care_warm_into`]'s fallback, on capacity matrices, in a frame of its own
/// (only a redesign whose warm start fails pays for its stack).
#[inline(never)]
#[cold]
fn cold_care<const S: usize>(abqr: [MatRef; 4], p: &mut MatMut, k: &mut MatMut) -> Result<()> {
    let [a, b, q, r] = abqr.map(Mat::<S>::from_view);
    let sol = care_unbalanced(&a?, &b?, &q?, &r?)?;
    p.copy_from(sol.p.view())?;
    k.copy_from(sol.k.view())
}

/// P = D⁻¹P̃D⁻¹ and K = K̃D⁻¹ of the balanced system's solution.
fn unbalanced<const S: usize>(d: &Balance<S>, sol: Riccati<S>) -> Result<Riccati<S>> {
    let (p, k) = (sol.p, sol.k);
    Ok(Riccati {
        p: Mat::from_fn(p.rows(), p.cols(), |i, j| p.at(i, j) / (d.at(i) * d.at(j)))?,
        k: Mat::from_fn(k.rows(), k.cols(), |i, j| k.at(i, j) / d.at(j))?,
    })
}

/// Newton–Kleinman from `p0`: each step solves the Lyapunov equation of the closed loop. With
/// `line_search` = Some(G), G = BR⁻¹Bᵀ (cold starts), the step N is scaled by the exact line search of Benner & Byers
/// (1998): R(P + tN) = (1 − t) R(P) − t² N G N, so ‖R(P + tN)‖_F² is a quartic in t, minimised
/// over [0, 2]; far from the solution this keeps a first step from overshooting, near it t → 1
/// and the convergence stays quadratic (steps below [`LINE_SEARCH_FROM`] of P are not searched).
/// Warm starts at events take the plain step.
fn newton_kleinman<const S: usize>(
    a: &Mat<S>,
    b: &Mat<S>,
    q: &Mat<S>,
    r: &Mat<S>,
    p0: &Mat<S>,
    line_search: Option<&Mat<S>>,
) -> Result<Riccati<S>> {
    let mut scratch = Scratch::<S>::new();
    let (mut p, mut k) = (*p0, Mat::<S>::zeros(b.cols(), a.rows())?);
    newton_kleinman_into(
        [a.view(), b.view(), q.view(), r.view()],
        &mut p.view_mut(),
        &mut k.view_mut(),
        line_search.map(|g| g.view()),
        scratch.work(),
    )?;
    Ok(Riccati { p, k })
}

/// Entries of `newton_kleinman_into`'s workspace for n states and m inputs.
pub const fn newton_kleinman_work(n: usize, m: usize) -> usize {
    let (step, search, accept) = (
        newton_step_work(n, m),
        residual_work(n, m) + 2 * n * n,
        m * n + m * m + residual_work(n, m),
    );
    let most = if step > search { step } else { search };
    2 * n * n + if most > accept { most } else { accept }
}

/// [`newton_kleinman`] on views: `p` holds the start and receives the solution, `k` the gain;
/// `abqr` is (A, B, Q, R).
fn newton_kleinman_into(
    abqr: [MatRef; 4],
    p: &mut MatMut,
    k: &mut MatMut,
    line_search: Option<MatRef>,
    mut w: Work,
) -> Result<()> {
    let [a, _, q, _] = abqr;
    let n = a.rows();
    let (mut next, mut step) = (w.mat(n, n)?, w.mat(n, n)?);
    // The previous plain step's change relative to P (warm starts only): with it the rate of
    // the quadratic convergence is estimated (below).
    let mut previous: Option<Real> = None;
    for _ in 0..MAX_NEWTON_STEPS {
        newton_step_into(abqr, p.as_ref(), &mut next, w.share())?;
        step.copy_from(next.as_ref())?;
        step.sub(p.as_ref())?;
        let mut change = step.as_ref().norm1();
        // Near the solution the optimal t is 1 to first order: the search is skipped there, so
        // a start that is already accurate (the sign function's, usually) costs nothing extra.
        if let Some(g) = line_search.filter(|_| change > LINE_SEARCH_FROM * p.as_ref().norm1()) {
            let mut ws = w.share();
            let (res, _) = residual_matrix(a, g, q, p.as_ref(), &mut ws)?;
            let (mut sg, mut v) = (ws.mat(n, n)?, ws.mat(n, n)?);
            mul_into(step.as_ref(), g, &mut sg)?;
            mul_into(sg.as_ref(), step.as_ref(), &mut v)?;
            let t = exact_line_search(res.as_ref(), v.as_ref())?;
            if t != 1.0 {
                next.copy_from(p.as_ref())?;
                next.add_scaled(t, step.as_ref())?;
                next.symmetrize();
                change *= super::libm::fabs(t);
            }
        }
        p.copy_from(next.as_ref())?;
        let norm = p.as_ref().norm1().max(super::tol::TINY);
        let relative = change / norm;
        if newton_converged(change, norm)
            || line_search.is_none() && quadratic_tail(previous, relative)
        {
            return accept_into(abqr, p.as_ref(), k, ACCEPTED_RESIDUAL, w.share());
        }
        previous = Some(relative);
    }
    Err(Error::NotConverged)
}

/// Whether the plain Newton steps of relative size `previous`, then `relative`, converge
/// quadratically so fast that the next step would change P by less than one rounding (ε,
/// relative): with ‖e_{k+1}‖ ≈ C ‖e_k‖², the rate estimated from the two steps (C ≈ δ_k /
/// δ_{k−1}², Kelley, *Solving Nonlinear Equations with Newton's Method*, 2003, §1.7) predicts the
/// next step C·δ_k² = δ_k³ / δ_{k−1}². The iterate is then exact to rounding, and the Lyapunov
/// solve that would only confirm it is skipped; [`accept_into`]'s residual check still guards
/// the result. A warm start at an event (a small parameter change: steps of 1e-6, then 1e-12)
/// ends after two solves instead of three.
fn quadratic_tail(previous: Option<Real>, relative: Real) -> bool {
    previous
        .is_some_and(|d| relative < d && relative * relative * relative <= Real::EPSILON * d * d)
}

/// Entries of `newton_step_into`'s workspace for n states and m inputs.
pub const fn newton_step_work(n: usize, m: usize) -> usize {
    2 * m * n + m * m + 4 * n * n + super::lyapunov::lyapunov_work(n)
}

/// One plain Newton–Kleinman step from `p`: the closed loop of p's gain, its Lyapunov
/// equation, solved into `next`.
fn newton_step_into(abqr: [MatRef; 4], p: MatRef, next: &mut MatMut, mut w: Work) -> Result<()> {
    let [a, b, q, r] = abqr;
    let (n, m) = (a.rows(), b.cols());
    let mut k = w.mat(m, n)?;
    mul_tn_into(b, p, &mut k)?;
    let mut rc = w.copy(r)?;
    solve_in_place(&mut rc, &mut k)?;
    let mut bk = w.mat(n, n)?;
    mul_into(b, k.as_ref(), &mut bk)?;
    let mut ac = w.copy(a)?;
    ac.sub(bk.as_ref())?;
    let mut rk = w.mat(m, n)?;
    mul_into(r, k.as_ref(), &mut rk)?;
    let mut ktrk = w.mat(n, n)?;
    mul_tn_into(k.as_ref(), rk.as_ref(), &mut ktrk)?;
    let mut rhs = w.copy(q)?;
    rhs.add(ktrk.as_ref())?;
    super::lyapunov::lyapunov_into(ac.as_ref(), rhs.as_ref(), next, w.share())
}

/// Whether a Newton step of 1-norm `change` ends the iteration at an iterate of 1-norm `norm` (at
/// least `tol::TINY`).
fn newton_converged(change: Real, norm: Real) -> bool {
    change <= super::tol::NEWTON_CONVERGED * norm
}

/// The gain of a converged `p` into `k`, if its residual is at most `accepted`.
fn accept_into(
    abqr: [MatRef; 4],
    p: MatRef,
    k: &mut MatMut,
    accepted: Real,
    mut w: Work,
) -> Result<()> {
    let [a, b, q, r] = abqr;
    let (n, m) = (a.rows(), b.cols());
    let mut gain = w.mat(m, n)?;
    mul_tn_into(b, p, &mut gain)?;
    let mut rc = w.copy(r)?;
    solve_in_place(&mut rc, &mut gain)?;
    if residual_of(a, b, q, r, p, w.share())? > accepted {
        return Err(Error::NotConverged);
    }
    if !gain.as_ref().is_finite() {
        return Err(Error::NonFinite);
    }
    k.copy_from(gain.as_ref())
}

/// A warm-started CARE solved one Newton–Kleinman step at a time, so that a redesign can be
/// spread over the samples of an open-loop interval (`Policy::Spread`): [`NewtonSteps::advance`]
/// does one step (one Lyapunov solve) per call. Unlike [`care_warm`] it has no cold fallback
/// (a Schur solve is not divisible): a start that does not stabilise the new (A, B), or that
/// does not converge within the step limit, ends in an error and the caller keeps its design.
#[derive(Clone, Copy, Debug)]
pub struct NewtonSteps<const S: usize> {
    /// The balancing of the new A ([`Balance`]): a, b and p are of the balanced system.
    balance: Balance<S>,
    a: Mat<S>,
    b: Mat<S>,
    p: Mat<S>,
    k: Option<Mat<S>>,
    steps: usize,
}

impl<const S: usize> NewtonSteps<S> {
    /// Starts from the previous solution `p0` for the new (A, B).
    pub fn new(a: Mat<S>, b: Mat<S>, p0: Mat<S>) -> Result<Self> {
        let balance = Balance::of(&a);
        Ok(NewtonSteps {
            balance,
            a: balance.a(&a)?,
            b: balance.b(&b)?,
            p: balance.q(&p0)?,
            k: None,
            steps: 0,
        })
    }

    /// The new (A, B) the steps solve for.
    pub fn plant(&self) -> Result<(Mat<S>, Mat<S>)> {
        let d = &self.balance;
        let a = Mat::from_fn(self.a.rows(), self.a.cols(), |i, j| {
            self.a.at(i, j) * d.at(i) / d.at(j)
        })?;
        let b = Mat::from_fn(self.b.rows(), self.b.cols(), |i, j| {
            self.b.at(i, j) * d.at(i)
        })?;
        Ok((a, b))
    }

    /// One step, unless already solved; whether solved (converged and accepted) now.
    pub fn advance(&mut self, q: &Mat<S>, r: &Mat<S>, mut w: Work) -> Result<bool> {
        if self.k.is_some() {
            return Ok(true);
        }
        if self.steps >= MAX_NEWTON_STEPS {
            return Err(Error::NotConverged);
        }
        self.steps += 1;
        let q = self.balance.q(q)?;
        let mut next = Mat::<S>::zeros(self.p.rows(), self.p.cols())?;
        let abqr = [self.a.view(), self.b.view(), q.view(), r.view()];
        newton_step_into(abqr, self.p.view(), &mut next.view_mut(), w.share())?;
        let step = next.sub(&self.p)?;
        self.p = next;
        if newton_converged(step.norm1(), self.p.norm1().max(super::tol::TINY)) {
            // Accepted as a cold solve would be ([`SCHUR_ACCEPTED_RESIDUAL`]): there is no cold
            // fallback here, and a converged Newton iterate refines such a solution. (In f32 a
            // well-converged iterate's residual can exceed [`ACCEPTED_RESIDUAL`]: the rounding
            // of the residual's own terms.)
            let mut k = Mat::<S>::zeros(self.b.cols(), self.a.rows())?;
            let abqr = [self.a.view(), self.b.view(), q.view(), r.view()];
            let accepted = SCHUR_ACCEPTED_RESIDUAL;
            accept_into(abqr, self.p.view(), &mut k.view_mut(), accepted, w.share())?;
            self.k = Some(k);
        }
        Ok(self.k.is_some())
    }

    /// The solution, once solved.
    pub fn solution(&self) -> Option<Riccati<S>> {
        let k = self.k?;
        unbalanced(&self.balance, Riccati { p: self.p, k }).ok()
    }

    /// Steps taken so far.
    pub fn steps(&self) -> usize {
        self.steps
    }
}

/// The t in [0, 2] minimising f(t) = ‖(1 − t) R − t² V‖_F² = α(1 − t)² − 2β(1 − t)t² + γt⁴
/// (α = ‖R‖², β = ⟨R, V⟩, γ = ‖V‖²): the best of a grid, refined by Newton steps on f′.
fn exact_line_search(res: MatRef, v: MatRef) -> Result<Real> {
    let (mut alpha, mut beta, mut gamma) = (0.0, 0.0, 0.0);
    for i in 0..res.rows() {
        for j in 0..res.cols() {
            let (x, y) = (res.at(i, j), v.at(i, j));
            alpha += x * x;
            beta += x * y;
            gamma += y * y;
        }
    }
    if !(alpha.is_finite() && beta.is_finite() && gamma.is_finite()) {
        return Err(Error::NonFinite);
    }
    let f = |t: Real| {
        alpha * (1.0 - t) * (1.0 - t) - 2.0 * beta * (1.0 - t) * t * t + gamma * t * t * t * t
    };
    let df = |t: Real| {
        -2.0 * alpha * (1.0 - t) - 2.0 * beta * (2.0 * t - 3.0 * t * t) + 4.0 * gamma * t * t * t
    };
    let ddf = |t: Real| 2.0 * alpha - 2.0 * beta * (2.0 - 6.0 * t) + 12.0 * gamma * t * t;
    let mut best = 1.0;
    for i in 0..=64 {
        let t = 2.0 * i as Real / 64.0;
        if f(t) < f(best) {
            best = t;
        }
    }
    for _ in 0..8 {
        let curv = ddf(best);
        if curv <= 0.0 {
            break;
        }
        let t = (best - df(best) / curv).clamp(0.0, 2.0);
        if f(t) <= f(best) {
            best = t;
        } else {
            break;
        }
    }
    // A step of (nearly) nothing would stall the iteration: keep some progress.
    Ok(if best < 1e-3 { 1.0 } else { best })
}

/// A Newton step larger than this fraction of P (1-norms) is line-searched on cold starts.
const LINE_SEARCH_FROM: Real = super::tol::LINE_SEARCH_FROM;

#[cfg(test)]
mod tests {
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
        let mut steps = NewtonSteps::new(a2, b, start.p).unwrap();
        while !steps.advance(&q, &r, Scratch::<16>::new().work()).unwrap() {}
        assert!(steps.steps() > 1 && steps.steps() < 10, "{}", steps.steps());
        let got = steps.solution().unwrap();
        let err = got.p.sub(&warm.p).unwrap().norm1() / warm.p.norm1();
        assert!(err < 1e-12, "{err}");
        // A scalar plant against the closed form.
        let (a, b, q, r) = (1.5, 0.5, 2.0, 0.25);
        let exact = r * (a + libm::sqrt(a * a + b * b * q / r)) / (b * b);
        let mut steps = NewtonSteps::new(m(&[&[a]]), m(&[&[b]]), m(&[&[1.2 * exact]])).unwrap();
        while !steps
            .advance(&m(&[&[q]]), &m(&[&[r]]), Scratch::<16>::new().work())
            .unwrap()
        {}
        let p = steps.solution().unwrap().p.at(0, 0);
        assert!((p - exact).abs() < 1e-12 * exact, "{p} against {exact}");
    }

    /// A start whose gain does not stabilise the new plant ends in an error (no cold
    /// fallback), as a spread redesign must: the caller keeps its design.
    #[test]
    fn newton_steps_from_a_destabilising_start_fail() {
        let mut steps = NewtonSteps::new(m(&[&[3.0]]), m(&[&[1.0]]), m(&[&[0.1]])).unwrap();
        // k = p·b/r = 0.1 leaves a − bk = 2.9 > 0: the Lyapunov equation has no solution.
        let r = (0..5).try_for_each(|_| {
            steps
                .advance(&m(&[&[1.0]]), &m(&[&[1.0]]), Scratch::<16>::new().work())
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
