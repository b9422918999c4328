//! Newton–Kleinman for the CARE Aᵀ P + P A − P B R⁻¹ Bᵀ P + Q = 0 from a start that stabilises
//! the plant: each step solves the Lyapunov equation of the closed loop of the current gain.
//! The solvers of [`super::care`] polish with it (cold starts, with an exact line search) and
//! warm-start redesigns at events run on it alone, at once or one step per sample
//! ([`NewtonSteps`], `redesign spread`); the residual that accepts a solution is here too.

use super::balance::Balance;
use super::dense::{Mat, Scratch};
use super::tol::{ACCEPTED_RESIDUAL, SCHUR_ACCEPTED_RESIDUAL};
use super::view::{mul_into, mul_tn_into, solve_in_place, transpose_into, MatMut, MatRef, Work};
use super::Real;
use super::{Error, Result};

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

/// P = D⁻¹P̃D⁻¹ and K = K̃D⁻¹ of the balanced system's solution.
pub(crate) fn unbalanced<const S: usize>(d: &Balance<S>, sol: Riccati<S>) -> Result<Riccati<S>> {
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
pub(crate) fn newton_kleinman<const S: usize>(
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
pub(crate) fn newton_kleinman_into(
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
pub(crate) fn quadratic_tail(previous: Option<Real>, relative: Real) -> bool {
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
    let k = gain_of(b, r, p, &mut w)?;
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

/// The gain K = R⁻¹BᵀP of `p`, in the workspace.
fn gain_of<'w>(b: MatRef, r: MatRef, p: MatRef, w: &mut Work<'w>) -> Result<MatMut<'w>> {
    let mut k = w.mat(b.cols(), p.rows())?;
    mul_tn_into(b, p, &mut k)?;
    let mut rc = w.copy(r)?;
    solve_in_place(&mut rc, &mut k)?;
    Ok(k)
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
    let gain = gain_of(b, r, p, &mut w)?;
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
pub struct NewtonSteps<const N: usize, const M: usize> {
    /// The balancing of the new A ([`Balance`]): a, b and p are of the balanced system.
    balance: Balance<N>,
    a: [[Real; N]; N],
    b: [[Real; M]; N],
    p: [[Real; N]; N],
    k: Option<[[Real; N]; M]>,
    steps: usize,
}

/// An R × C array as a view.
fn view<const R: usize, const C: usize>(d: &[[Real; C]; R]) -> MatRef<'_> {
    MatRef::clamped(R, C, C, d.as_flattened())
}

/// An R × C array as a writable view.
fn view_mut<const R: usize, const C: usize>(d: &mut [[Real; C]; R]) -> MatMut<'_> {
    MatMut::clamped(R, C, C, d.as_flattened_mut())
}

impl<const N: usize, const M: usize> NewtonSteps<N, M> {
    /// Starts from the previous solution `p0` (N × N) for the new (A, B) (N × N, N × M).
    pub fn new(a: MatRef, b: MatRef, p0: MatRef) -> Result<Self> {
        let square = |m: MatRef| (m.rows(), m.cols()) == (N, N);
        if !square(a) || !square(p0) || (b.rows(), b.cols()) != (N, M) {
            return Err(Error::BadDimensions);
        }
        let balance = Balance::<N>::of_view(a);
        let mut steps = NewtonSteps {
            balance,
            a: [[0.0; N]; N],
            b: [[0.0; M]; N],
            p: [[0.0; N]; N],
            k: None,
            steps: 0,
        };
        balance.balance_a(a, &mut view_mut(&mut steps.a))?;
        balance.balance_b(b, &mut view_mut(&mut steps.b))?;
        balance.balance_q(p0, &mut view_mut(&mut steps.p))?;
        Ok(steps)
    }

    /// The new (A, B) the steps solve for.
    pub fn plant<const S: usize>(&self) -> Result<(Mat<S>, Mat<S>)> {
        let (d, a, b) = (&self.balance, view(&self.a), view(&self.b));
        let a = Mat::from_fn(N, N, |i, j| a.at(i, j) * d.at(i) / d.at(j))?;
        let b = Mat::from_fn(N, M, |i, j| b.at(i, j) * d.at(i))?;
        Ok((a, b))
    }

    /// One step, unless already solved; whether solved (converged and accepted) now.
    pub fn advance(&mut self, q: MatRef, r: MatRef, mut w: Work) -> Result<bool> {
        if self.k.is_some() {
            return Ok(true);
        }
        if self.steps >= MAX_NEWTON_STEPS {
            return Err(Error::NotConverged);
        }
        self.steps += 1;
        let (mut qb, mut next) = (w.mat(N, N)?, w.mat(N, N)?);
        self.balance.balance_q(q, &mut qb)?;
        let q = qb.as_ref();
        let abqr = [view(&self.a), view(&self.b), q, r];
        newton_step_into(abqr, view(&self.p), &mut next, w.share())?;
        let mut step = w.copy(next.as_ref())?;
        step.sub(view(&self.p))?;
        view_mut(&mut self.p).copy_from(next.as_ref())?;
        let norm = view(&self.p).norm1().max(super::tol::TINY);
        if newton_converged(step.as_ref().norm1(), norm) {
            // Accepted as a cold solve would be ([`SCHUR_ACCEPTED_RESIDUAL`]): there is no cold
            // fallback here, and a converged Newton iterate refines such a solution. (In f32 a
            // well-converged iterate's residual can exceed [`ACCEPTED_RESIDUAL`]: the rounding
            // of the residual's own terms.)
            let mut k = [[0.0; N]; M];
            let abqr = [view(&self.a), view(&self.b), q, r];
            let accepted = SCHUR_ACCEPTED_RESIDUAL;
            accept_into(
                abqr,
                view(&self.p),
                &mut view_mut(&mut k),
                accepted,
                w.share(),
            )?;
            self.k = Some(k);
        }
        Ok(self.k.is_some())
    }

    /// The solution, once solved.
    pub fn solution<const S: usize>(&self) -> Option<Riccati<S>> {
        let k = self.k.as_ref()?;
        let (mut p, mut k) = (
            Mat::from_view(view(&self.p)).ok()?,
            Mat::from_view(view(k)).ok()?,
        );
        self.balance.unbalance(&mut p.view_mut(), &mut k.view_mut());
        Some(Riccati { p, k })
    }

    /// Steps taken so far.
    pub fn steps(&self) -> usize {
        self.steps
    }
}

/// The t in [0, 2] minimising f(t) = ‖(1 − t) R − t² V‖_F² = α(1 − t)² − 2β(1 − t)t² + γt⁴
/// (α = ‖R‖², β = ⟨R, V⟩, γ = ‖V‖²): the best of a grid, refined by Newton steps on f′.
pub(crate) fn exact_line_search(res: MatRef, v: MatRef) -> Result<Real> {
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
