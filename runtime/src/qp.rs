//! A small dense strictly convex quadratic programme,
//!
//! min ½ xᵀHx + fᵀx  subject to  lo ≤ Ax ≤ hi,
//!
//! solved by a dual active-set method: Goldfarb and Idnani's dual (Math. Programming 27, 1983),
//! in the form DAQP gives it (Arnström, Bemporad and Axehill, IEEE TAC 67, 2022). With H = RᵀR
//! the dual is min ½λᵀMλ + dᵀλ over λ ≥ 0, M = UUᵀ, U = AR⁻¹: a working set W of constraints
//! held at a bound grows by the most violated one while its multipliers stay non-negative, and
//! loses the one whose multiplier reaches zero first when they would not. Only rows of U and
//! the |W| × |W| block of M are ever formed, so the storage is the problem's own: R⁻¹ and U
//! (which do not change between events and which icc computes offline where the design is
//! fixed), the working set a controller keeps to start the next solve from, and a workspace.
//!
//! Every solve is bounded (`max_iterations`), allocation-free and deterministic; the same code
//! runs in f64 and f32. docs/numerics.md says why this method.

use super::view::{cholesky_in_place, MatMut, MatRef, Work};
use super::Real;
use super::{Error, Result};

/// Constraint i held at its upper (`upper`) or lower bound.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Active {
    /// The row of A.
    pub row: usize,
    /// At hi (else at lo).
    pub upper: bool,
}

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Optimal: every constraint holds to the tolerance, every multiplier is non-negative.
    Solved,
    /// The iteration bound was reached: `x` is the last dual-feasible iterate's primal.
    IterationLimit,
    /// No x satisfies the constraints (a dual direction along which no multiplier falls).
    Infeasible,
}

/// The working set of a solve, kept between solves to warm-start the next: at most N entries
/// (linearly independent active constraints are at most as many as the variables), with their
/// multipliers.
#[derive(Clone, Copy, Debug)]
pub struct Working<const N: usize> {
    set: [Active; N],
    lambda: [Real; N],
    len: usize,
}

impl<const N: usize> Default for Working<N> {
    fn default() -> Self {
        Working {
            set: [Active {
                row: 0,
                upper: false,
            }; N],
            lambda: [0.0; N],
            len: 0,
        }
    }
}

impl<const N: usize> Working<N> {
    /// The active constraints.
    pub fn active(&self) -> &[Active] {
        self.set.get(..self.len).unwrap_or(&[])
    }

    /// Their multipliers (≥ 0), in the same order.
    pub fn multipliers(&self) -> &[Real] {
        self.lambda.get(..self.len).unwrap_or(&[])
    }

    /// Empties it (a cold start).
    pub fn clear(&mut self) {
        self.len = 0;
    }

    fn push(&mut self, a: Active, lambda: Real) -> bool {
        match (self.set.get_mut(self.len), self.lambda.get_mut(self.len)) {
            (Some(s), Some(l)) => {
                (*s, *l) = (a, lambda);
                self.len += 1;
                true
            }
            _ => false,
        }
    }

    /// λ += α p over the working set, then entry j (whose multiplier reached zero) leaves.
    fn step(&mut self, p: &MatMut, alpha: Real, j: usize) {
        for (idx, l) in self.lambda.iter_mut().enumerate().take(self.len) {
            *l += alpha * p.at(idx, 0);
        }
        self.remove(j);
    }

    fn remove(&mut self, j: usize) {
        if j >= self.len {
            return;
        }
        for k in j..self.len - 1 {
            if let (Some(&s), Some(&l)) = (self.set.get(k + 1), self.lambda.get(k + 1)) {
                if let (Some(sk), Some(lk)) = (self.set.get_mut(k), self.lambda.get_mut(k)) {
                    (*sk, *lk) = (s, l);
                }
            }
        }
        self.len -= 1;
    }
}

/// The parts of a QP that do not change between solves: R⁻¹ (n × n, upper triangular, H =
/// RᵀR) and U = AR⁻¹ (m × n).
#[derive(Clone, Copy, Debug)]
pub struct Factors<'a> {
    /// R⁻¹.
    pub r_inv: MatRef<'a>,
    /// U = AR⁻¹.
    pub u: MatRef<'a>,
}

/// Entries of [`factor`]'s workspace for n variables.
pub const fn factor_work(n: usize) -> usize {
    n * n
}

/// R⁻¹ (n × n) and U = AR⁻¹ (m × n) of H (n × n, symmetric positive definite) and A (m × n),
/// into `r_inv` and `u`. `NotPositiveDefinite` unless H is.
pub fn factor(h: MatRef, a: MatRef, r_inv: &mut MatMut, u: &mut MatMut, mut w: Work) -> Result<()> {
    let n = h.rows();
    if h.cols() != n || a.cols() != n || (r_inv.rows(), r_inv.cols()) != (n, n) {
        return Err(Error::BadDimensions);
    }
    if (u.rows(), u.cols()) != (a.rows(), n) {
        return Err(Error::BadDimensions);
    }
    // H = LLᵀ, so R = Lᵀ and R⁻¹ = L⁻ᵀ (upper triangular): row j of R⁻¹ is column j of L⁻¹,
    // found by forward substitution in L y = e_j.
    let mut l = w.copy(h)?;
    cholesky_in_place(&mut l)?;
    r_inv.fill(0.0);
    for j in 0..n {
        for i in j..n {
            let mut s = if i == j { 1.0 } else { 0.0 };
            for k in j..i {
                s -= l.at(i, k) * r_inv.at(j, k);
            }
            r_inv.set(j, i, s / l.at(i, i));
        }
    }
    // U = A R⁻¹, R⁻¹ upper triangular.
    for i in 0..a.rows() {
        for c in 0..n {
            let mut s = 0.0;
            for k in 0..=c {
                s += a.at(i, k) * r_inv.at(k, c);
            }
            u.set(i, c, s);
        }
    }
    if !r_inv.as_ref().is_finite() || !u.as_ref().is_finite() {
        return Err(Error::NonFinite);
    }
    Ok(())
}

/// Entries of [`solve`]'s workspace for a working set of N (the variables).
pub const fn solve_work(n: usize) -> usize {
    // v, ζ, λ*, the step; M_WW and its factor.
    4 * n + 2 * n * n
}

/// Options of a solve.
#[derive(Clone, Copy, Debug)]
pub struct Options {
    /// A constraint is violated when it is beyond its bound by more than this (absolute).
    pub feasibility: Real,
    /// Bound on the iterations (each adds or removes one constraint): the solve's worst case.
    pub max_iterations: usize,
}

/// Solves the QP of `factors` with linear term `f` (n) and bounds `lo`, `hi` (m each, ±∞ for
/// none) into `x` (n), starting from the working set `ws` (a warm start: the last solve's; it is
/// updated to this solve's). Returns how it ended and the iterations taken.
pub fn solve<const N: usize>(
    factors: Factors,
    f: &[Real],
    bounds: (&[Real], &[Real]),
    x: &mut [Real],
    ws: &mut Working<N>,
    options: Options,
    mut w: Work,
) -> Result<(Outcome, usize)> {
    let (r_inv, u) = (factors.r_inv, factors.u);
    let (n, m) = (r_inv.rows(), u.rows());
    let (lo, hi) = bounds;
    if n > N || u.cols() != n || f.len() != n || x.len() != n || lo.len() != m || hi.len() != m {
        return Err(Error::BadDimensions);
    }
    if f.iter().any(|v| !v.is_finite()) || lo.iter().chain(hi).any(|v| v.is_nan()) {
        return Err(Error::NonFinite);
    }
    // v = R⁻ᵀ f: the linear term in the scaled variables z = Rx (x = R⁻¹z).
    let mut v = w.mat(n, 1)?;
    for c in 0..n {
        v.set(
            c,
            0,
            f.iter()
                .enumerate()
                .take(c + 1)
                .map(|(k, fk)| r_inv.at(k, c) * fk)
                .sum(),
        );
    }
    let mut it = Iteration {
        u,
        lo,
        hi,
        v: v.as_ref(),
        zeta: w.mat(n, 1)?,
        target: w.mat(N, 1)?,
        step: w.mat(N, 1)?,
        mww: w.mat(N, N)?,
        chol: w.mat(N, N)?,
    };
    it.keep_what_applies(ws);
    let mut iterations = 0;
    let mut outcome = Outcome::IterationLimit;
    while iterations < options.max_iterations {
        iterations += 1;
        if let Some(end) = it.iterate(ws, options.feasibility)? {
            outcome = end;
            break;
        }
    }
    scaled_primal(u, it.v, ws, &mut it.zeta);
    for (i, xi) in x.iter_mut().enumerate() {
        let s: Real = (i..n).map(|c| r_inv.at(i, c) * it.zeta.at(c, 0)).sum();
        *xi = -s;
    }
    if x.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite);
    }
    Ok((outcome, iterations))
}

/// One solve's state: the problem in the scaled variables and its workspace's vectors.
struct Iteration<'a, 'w> {
    u: MatRef<'a>,
    lo: &'a [Real],
    hi: &'a [Real],
    /// R⁻ᵀ f.
    v: MatRef<'w>,
    /// v + Σ_W λ s u: z = −ζ.
    zeta: MatMut<'w>,
    /// −d_W, then λ* = −M_WW⁻¹ d_W.
    target: MatMut<'w>,
    /// A step of the multipliers.
    step: MatMut<'w>,
    mww: MatMut<'w>,
    chol: MatMut<'w>,
}

impl Iteration<'_, '_> {
    /// A warm start keeps only what still makes sense (rows inside A with a finite bound), at
    /// multipliers 0: dual feasible.
    fn keep_what_applies<const N: usize>(&self, ws: &mut Working<N>) {
        let mut keep = 0;
        while keep < ws.len {
            let (m, lo, hi) = (self.u.rows(), self.lo, self.hi);
            let ok = ws
                .set
                .get(keep)
                .is_some_and(|a| a.row < m && bound(a, lo, hi).is_finite());
            if ok {
                if let Some(l) = ws.lambda.get_mut(keep) {
                    *l = 0.0;
                }
                keep += 1;
            } else {
                ws.remove(keep);
            }
        }
    }

    /// One iteration: adds or removes one constraint; `Some` when the solve has ended.
    fn iterate<const N: usize>(
        &mut self,
        ws: &mut Working<N>,
        feasibility: Real,
    ) -> Result<Option<Outcome>> {
        let k = ws.len;
        match gram(self.u, ws, &mut self.mww, &mut self.chol, k) {
            None => {}
            Some(p) if p + 1 < k => {
                // A warm start's constraint that depends on those before it: dropped.
                ws.remove(p);
                return Ok(None);
            }
            Some(_) => {
                // The newest constraint depends on the others: move along the null direction
                // of M_WW (its multiplier up, the others as M_WW p = 0 says; the dual
                // objective falls along it at the rate of the constraint's violation) until
                // one reaches 0; none does only if the constraints contradict each other.
                null_direction(self.u, ws, &mut self.chol, &mut self.step, k)?;
                return Ok(match blocking(ws, &self.step, k) {
                    Some((j, alpha)) => {
                        ws.step(&self.step, alpha, j);
                        None
                    }
                    None => Some(Outcome::Infeasible),
                });
            }
        }
        for (idx, a) in ws.active().iter().enumerate() {
            let d = dual_term(self.u, self.v, a, self.lo, self.hi);
            self.target.set(idx, 0, -d);
        }
        solve_factored(&self.chol, &mut self.target, k);
        if (0..k).all(|idx| self.target.at(idx, 0) >= 0.0) {
            for (idx, l) in ws.lambda.iter_mut().enumerate().take(k) {
                *l = self.target.at(idx, 0);
            }
            return Ok(self.add_most_violated(ws, feasibility));
        }
        // Step from λ (dual feasible) towards λ*, up to the first multiplier reaching 0.
        for idx in 0..k {
            let l = ws.lambda.get(idx).copied().unwrap_or(0.0);
            self.step.set(idx, 0, self.target.at(idx, 0) - l);
        }
        // Some component of the step is negative, so a multiplier blocks.
        let (j, alpha) = blocking(ws, &self.step, k).ok_or(Error::NotConverged)?;
        ws.step(&self.step, alpha, j);
        Ok(None)
    }

    /// With the working set's multipliers optimal: the end (`Solved`) if every constraint
    /// holds, else the most violated one joins the working set.
    fn add_most_violated<const N: usize>(
        &mut self,
        ws: &mut Working<N>,
        feasibility: Real,
    ) -> Option<Outcome> {
        scaled_primal(self.u, self.v, ws, &mut self.zeta);
        let mut worst: Option<(Active, Real)> = None;
        for (i, (&lo, &hi)) in self.lo.iter().zip(self.hi).enumerate() {
            let ax = -dot(self.u.row(i), self.zeta.as_ref());
            for (upper, slack) in [(true, hi - ax), (false, ax - lo)] {
                let a = Active { row: i, upper };
                if slack < -feasibility
                    && worst.is_none_or(|(_, s)| slack < s)
                    && !ws.active().contains(&a)
                {
                    worst = Some((a, slack));
                }
            }
        }
        match worst {
            None => Some(Outcome::Solved),
            // More active constraints than variables depend on each other; with no room for
            // the null-direction step they cannot all hold.
            Some((a, _)) if !ws.push(a, 0.0) => Some(Outcome::Infeasible),
            Some(_) => None,
        }
    }
}

/// The bound constraint `a` holds at.
fn bound(a: &Active, lo: &[Real], hi: &[Real]) -> Real {
    let b = if a.upper {
        hi.get(a.row)
    } else {
        lo.get(a.row)
    };
    b.copied().unwrap_or(Real::NAN)
}

/// The sign of constraint `a`'s row in the dual (+ at hi: a_iᵀx ≤ hi; − at lo: −a_iᵀx ≤ −lo).
fn sign(a: &Active) -> Real {
    if a.upper {
        1.0
    } else {
        -1.0
    }
}

/// d_a = s·b + s·u_a·v... in the dual's convention: the constraint s a_iᵀx ≤ s b_i gives
/// d = s b_i + s u_i · v.
fn dual_term(u: MatRef, v: MatRef, a: &Active, lo: &[Real], hi: &[Real]) -> Real {
    let s = sign(a);
    s * bound(a, lo, hi) + s * dot(u.row(a.row), v)
}

/// u · v for a column vector v.
fn dot(u: &[Real], v: MatRef) -> Real {
    let mut s = 0.0;
    for (c, x) in u.iter().enumerate() {
        s += x * v.at(c, 0);
    }
    s
}

/// ζ = v + Σ_W λ_k s_k u_k.
fn scaled_primal<const N: usize>(u: MatRef, v: MatRef, ws: &Working<N>, zeta: &mut MatMut) {
    for c in 0..v.rows() {
        zeta.set(c, 0, v.at(c, 0));
    }
    for (a, &l) in ws.active().iter().zip(ws.multipliers()) {
        let k = l * sign(a);
        for (c, x) in u.row(a.row).iter().enumerate() {
            zeta.set(c, 0, zeta.at(c, 0) + k * x);
        }
    }
}

/// M_WW (k × k, M_ab = s_a s_b u_a · u_b) into `mww` and its Cholesky factor into `chol`; the
/// position of the first constraint that makes M_WW singular (its row depends on those
/// before it), then `chol` holds the factor of those before it.
fn gram<const N: usize>(
    u: MatRef,
    ws: &Working<N>,
    mww: &mut MatMut,
    chol: &mut MatMut,
    k: usize,
) -> Option<usize> {
    let set = ws.active();
    let mut scale: Real = 0.0;
    for (p, a) in set.iter().enumerate() {
        for (q, b) in set.iter().enumerate().take(p + 1) {
            let mut s = 0.0;
            for (x, y) in u.row(a.row).iter().zip(u.row(b.row)) {
                s += x * y;
            }
            let s = s * sign(a) * sign(b);
            mww.set(p, q, s);
            mww.set(q, p, s);
            scale = scale.max(super::libm::fabs(s));
        }
    }
    // Cholesky, row by row, stopping at a pivot that is (numerically) zero.
    for p in 0..k {
        for q in 0..=p {
            let mut s = mww.at(p, q);
            for r in 0..q {
                s -= chol.at(p, r) * chol.at(q, r);
            }
            if p == q {
                if s <= super::tol::QP_DEPENDENT * scale.max(super::tol::TINY) {
                    return Some(p);
                }
                chol.set(p, p, super::math::sqrt(s));
            } else {
                chol.set(p, q, s / chol.at(q, q));
            }
        }
    }
    None
}

/// Solves L Lᵀ t = t in place for the leading k entries (L in `chol`).
fn solve_factored(chol: &MatMut, t: &mut MatMut, k: usize) {
    for p in 0..k {
        let mut s = t.at(p, 0);
        for q in 0..p {
            s -= chol.at(p, q) * t.at(q, 0);
        }
        t.set(p, 0, s / chol.at(p, p));
    }
    for p in (0..k).rev() {
        let mut s = t.at(p, 0);
        for q in p + 1..k {
            s -= chol.at(q, p) * t.at(q, 0);
        }
        t.set(p, 0, s / chol.at(p, p));
    }
}

/// The null direction of a singular M_WW whose last of k constraints depends on the others:
/// p = (−M_{W'W'}⁻¹ M_{W'k}, 1), into `step`.
fn null_direction<const N: usize>(
    u: MatRef,
    ws: &Working<N>,
    chol: &mut MatMut,
    step: &mut MatMut,
    k: usize,
) -> Result<()> {
    let set = ws.active();
    let last = set.get(k.wrapping_sub(1)).ok_or(Error::BadDimensions)?;
    for (p, a) in set.iter().enumerate().take(k - 1) {
        let mut s = 0.0;
        for (x, y) in u.row(a.row).iter().zip(u.row(last.row)) {
            s += x * y;
        }
        step.set(p, 0, -s * sign(a) * sign(last));
    }
    solve_factored(chol, step, k - 1);
    step.set(k - 1, 0, 1.0);
    Ok(())
}

/// The first multiplier the step `p` brings to zero: its index and the step length (≤ 1 when
/// p is the step towards λ*, unbounded along a null direction), or None when none falls.
fn blocking<const N: usize>(ws: &Working<N>, p: &MatMut, k: usize) -> Option<(usize, Real)> {
    let mut best: Option<(usize, Real)> = None;
    for (idx, &l) in ws.multipliers().iter().enumerate().take(k) {
        let d = p.at(idx, 0);
        if d < 0.0 {
            let alpha = -l / d;
            if best.is_none_or(|(_, b)| alpha < b) {
                best = Some((idx, alpha));
            }
        }
    }
    best.map(|(j, a)| (j, a.max(0.0)))
}
