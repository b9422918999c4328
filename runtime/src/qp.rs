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

    /// λ += α p over the working set.
    fn step(&mut self, p: &[Real], alpha: Real) {
        for (l, d) in self.lambda.iter_mut().zip(p).take(self.len) {
            *l += alpha * d;
        }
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
    // v, ζ, λ*, the step, d_W; M_WW and its Cholesky factor.
    5 * n + 2 * n * n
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
    let v = w.vec(n)?;
    for (c, vc) in v.iter_mut().enumerate() {
        *vc = f
            .iter()
            .enumerate()
            .take(c + 1)
            .map(|(k, fk)| r_inv.at(k, c) * fk)
            .sum();
    }
    let mut it = Iteration {
        u,
        lo,
        hi,
        v,
        zeta: w.vec(n)?,
        target: w.vec(N)?,
        step: w.vec(N)?,
        dw: w.vec(N)?,
        g: w.mat(N, N)?,
        l: w.mat(N, N)?,
        k: 0,
        scale: 0.0,
    };
    let mut iterations = 0;
    let outcome = match it.warm_start(ws, &mut iterations, options.max_iterations) {
        Some(end) => end,
        None => it.iterate(ws, &mut iterations, options),
    };
    it.primal(ws);
    for (i, xi) in x.iter_mut().enumerate() {
        let s: Real = it
            .zeta
            .iter()
            .enumerate()
            .skip(i)
            .map(|(c, z)| r_inv.at(i, c) * z)
            .sum();
        *xi = -s;
    }
    if x.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite);
    }
    Ok((outcome, iterations))
}

/// One solve's state: the problem in the scaled variables, the working set's Gram matrix
/// M_WW and its Cholesky factor L (kept as constraints enter and leave), and vectors.
struct Iteration<'a, 'w> {
    u: MatRef<'a>,
    lo: &'a [Real],
    hi: &'a [Real],
    /// R⁻ᵀ f.
    v: &'w mut [Real],
    /// v + Σ_W λ s u: z = −ζ.
    zeta: &'w mut [Real],
    /// λ* = −M_WW⁻¹ d_W, or L⁻¹ of a Gram column.
    target: &'w mut [Real],
    /// A step of the multipliers.
    step: &'w mut [Real],
    /// d_W: the dual's linear term over the working set.
    dw: &'w mut [Real],
    g: MatMut<'w>,
    l: MatMut<'w>,
    /// Entries of the working set factored so far.
    k: usize,
    /// The largest Gram entry seen (the scale of the dependence test).
    scale: Real,
}

/// What adding a constraint to the factor found.
enum Added {
    Independent,
    /// Its Gram column depends on the working set's (L⁻¹ of it is in `target`).
    Dependent,
}

impl Iteration<'_, '_> {
    /// Factors a warm start's working set, at multipliers 0 (dual feasible), dropping what no
    /// longer applies (rows outside A, infinite bounds) and what depends on what came before.
    fn warm_start<const N: usize>(
        &mut self,
        ws: &mut Working<N>,
        iterations: &mut usize,
        max: usize,
    ) -> Option<Outcome> {
        let start = *ws;
        ws.clear();
        for a in start.active() {
            if *iterations >= max {
                return Some(Outcome::IterationLimit);
            }
            let applies = a.row < self.u.rows() && bound(a, self.lo, self.hi).is_finite();
            if applies {
                *iterations += 1;
                if let Added::Independent = self.add(ws, *a) {
                    ws.push(*a, 0.0);
                    self.k += 1;
                }
            }
        }
        None
    }

    /// The iterations from a factored, dual-feasible working set to the end.
    fn iterate<const N: usize>(
        &mut self,
        ws: &mut Working<N>,
        iterations: &mut usize,
        options: Options,
    ) -> Outcome {
        while *iterations < options.max_iterations {
            *iterations += 1;
            let k = self.k;
            for (t, d) in self.target.iter_mut().zip(self.dw.iter()).take(k) {
                *t = -d;
            }
            solve_factored(&self.l, self.target, k);
            if self.target.iter().take(k).all(|&t| t >= 0.0) {
                for (l, t) in ws.lambda.iter_mut().zip(self.target.iter()).take(k) {
                    *l = *t;
                }
                let Some(a) = self.most_violated(ws, options.feasibility) else {
                    return Outcome::Solved;
                };
                if let Some(end) = self.enter(ws, a, iterations, options.max_iterations) {
                    return end;
                }
                continue;
            }
            // Step from λ (dual feasible) towards λ*, up to the first multiplier reaching 0
            // (some component of the step is negative, so one does).
            for ((s, t), l) in self
                .step
                .iter_mut()
                .zip(self.target.iter())
                .zip(ws.multipliers())
            {
                *s = t - l;
            }
            match blocking(ws, self.step, k) {
                Some((j, alpha)) => {
                    ws.step(self.step, alpha);
                    self.remove(ws, j);
                }
                None => return Outcome::Infeasible,
            }
        }
        Outcome::IterationLimit
    }

    /// Brings the violated constraint `a` into the working set. If it depends on the others it
    /// first moves along the null direction of M_WW (its multiplier up, the others as
    /// M_WW p = 0 says; the dual objective falls along it at the rate of the violation) until
    /// one of theirs reaches 0 and leaves; none does only if the constraints contradict each
    /// other. `Some` when the solve has ended.
    fn enter<const N: usize>(
        &mut self,
        ws: &mut Working<N>,
        a: Active,
        iterations: &mut usize,
        max: usize,
    ) -> Option<Outcome> {
        let mut lambda_a = 0.0;
        loop {
            match self.add(ws, a) {
                Added::Independent => {
                    if !ws.push(a, lambda_a) {
                        return Some(Outcome::Infeasible);
                    }
                    self.k += 1;
                    return None;
                }
                Added::Dependent => {
                    let k = self.k;
                    // p_W = −L⁻ᵀ (L⁻¹ M_Wa).
                    back_substitute(&self.l, self.target, k);
                    for (s, t) in self.step.iter_mut().zip(self.target.iter()).take(k) {
                        *s = -t;
                    }
                    let Some((j, alpha)) = blocking(ws, self.step, k) else {
                        return Some(Outcome::Infeasible);
                    };
                    ws.step(self.step, alpha);
                    lambda_a += alpha;
                    self.remove(ws, j);
                    if *iterations >= max {
                        return Some(Outcome::IterationLimit);
                    }
                    *iterations += 1;
                }
            }
        }
    }

    /// Extends M_WW and L by constraint `a` (as entry k); `Dependent` (nothing kept but L⁻¹ of
    /// its Gram column, in `target`) if its pivot is (numerically) zero.
    fn add<const N: usize>(&mut self, ws: &Working<N>, a: Active) -> Added {
        let k = self.k;
        let ua = self.u.row(a.row);
        let column = ws.active().iter().zip(self.target.iter_mut()).take(k);
        for (p, (b, t)) in column.enumerate() {
            let s = dot(ua, self.u.row(b.row)) * sign(&a) * sign(b);
            self.g.set(k, p, s);
            self.g.set(p, k, s);
            *t = s;
        }
        let diag = dot(ua, ua);
        self.g.set(k, k, diag);
        self.scale = self
            .target
            .iter()
            .take(k)
            .map(|t| super::libm::fabs(*t))
            .fold(self.scale.max(diag), Real::max);
        forward_substitute(&self.l, self.target, k);
        let rest = diag - self.target.iter().take(k).map(|y| y * y).sum::<Real>();
        if rest <= super::tol::QP_DEPENDENT * self.scale.max(super::tol::TINY) {
            return Added::Dependent;
        }
        for (p, t) in self.target.iter().enumerate().take(k) {
            self.l.set(k, p, *t);
        }
        self.l.set(k, k, super::math::sqrt(rest));
        if let Some(d) = self.dw.get_mut(k) {
            *d = sign(&a) * bound(&a, self.lo, self.hi) + sign(&a) * dot(ua, self.v);
        }
        Added::Independent
    }

    /// Removes working-set entry j: its row and column leave M_WW and d_W, and L is refactored
    /// from row j on (the rows before it are unchanged).
    fn remove<const N: usize>(&mut self, ws: &mut Working<N>, j: usize) {
        let k = self.k;
        if j >= k {
            return;
        }
        ws.remove(j);
        if let Some(tail) = self.dw.get_mut(j..k) {
            tail.rotate_left(1);
        }
        for p in j..k - 1 {
            for q in 0..k {
                let below = self.g.at(p + 1, q);
                self.g.set(p, q, below);
            }
        }
        for p in 0..k - 1 {
            for q in j..k - 1 {
                let right = self.g.at(p, q + 1);
                self.g.set(p, q, right);
            }
        }
        self.k = k - 1;
        for p in j..self.k {
            for q in 0..=p {
                let mut s = self.g.at(p, q);
                for r in 0..q {
                    s -= self.l.at(p, r) * self.l.at(q, r);
                }
                let v = if p == q {
                    super::math::sqrt(s.max(0.0))
                } else {
                    s / self.l.at(q, q)
                };
                self.l.set(p, q, v);
            }
        }
    }

    /// ζ = v + Σ_W λ_k s_k u_k.
    fn primal<const N: usize>(&mut self, ws: &Working<N>) {
        for (z, v) in self.zeta.iter_mut().zip(self.v.iter()) {
            *z = *v;
        }
        for (a, &l) in ws.active().iter().zip(ws.multipliers()) {
            let k = l * sign(a);
            for (z, x) in self.zeta.iter_mut().zip(self.u.row(a.row)) {
                *z += k * x;
            }
        }
    }

    /// With the working set's multipliers optimal: the most violated constraint, if any.
    fn most_violated<const N: usize>(
        &mut self,
        ws: &Working<N>,
        feasibility: Real,
    ) -> Option<Active> {
        self.primal(ws);
        let mut worst: Option<(Active, Real)> = None;
        for (i, (&lo, &hi)) in self.lo.iter().zip(self.hi).enumerate() {
            let ax = -dot(self.u.row(i), self.zeta);
            for (upper, slack) in [(true, hi - ax), (false, ax - lo)] {
                if slack < -feasibility && worst.is_none_or(|(_, s)| slack < s) {
                    let a = Active { row: i, upper };
                    if !ws.active().contains(&a) {
                        worst = Some((a, slack));
                    }
                }
            }
        }
        worst.map(|(a, _)| a)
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

/// u · v, in four interleaved partial sums (independent additions the processor overlaps).
#[inline]
fn dot(u: &[Real], v: &[Real]) -> Real {
    let n = u.len().min(v.len());
    let (u, v) = (u.get(..n).unwrap_or(&[]), v.get(..n).unwrap_or(&[]));
    let mut acc = [0.0 as Real; 4];
    let (uc, vc) = (u.chunks_exact(4), v.chunks_exact(4));
    let tail: Real = uc
        .remainder()
        .iter()
        .zip(vc.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (a, b) in uc.zip(vc) {
        for ((s, x), y) in acc.iter_mut().zip(a).zip(b) {
            *s += x * y;
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// t ← L⁻¹ t over the leading k entries (L lower triangular, in `l`).
fn forward_substitute(l: &MatMut, t: &mut [Real], k: usize) {
    for p in 0..k.min(t.len()) {
        let (done, rest) = t.split_at_mut(p);
        if let Some(tp) = rest.first_mut() {
            let s = *tp
                - done
                    .iter()
                    .enumerate()
                    .map(|(q, x)| l.at(p, q) * x)
                    .sum::<Real>();
            *tp = s / l.at(p, p);
        }
    }
}

/// t ← L⁻ᵀ t over the leading k entries.
fn back_substitute(l: &MatMut, t: &mut [Real], k: usize) {
    let k = k.min(t.len());
    for p in (0..k).rev() {
        let (head, done) = t.split_at_mut(p + 1);
        let later = done.iter().take(k - p - 1).enumerate();
        let s: Real = later.map(|(q, x)| l.at(p + 1 + q, p) * x).sum();
        if let Some(tp) = head.last_mut() {
            *tp = (*tp - s) / l.at(p, p);
        }
    }
}

/// t ← (LLᵀ)⁻¹ t over the leading k entries.
fn solve_factored(l: &MatMut, t: &mut [Real], k: usize) {
    forward_substitute(l, t, k);
    back_substitute(l, t, k);
}

/// The first multiplier the step `p` brings to zero: its index and the step length (≤ 1 when
/// p is the step towards λ*, unbounded along a null direction), or None when none falls.
fn blocking<const N: usize>(ws: &Working<N>, p: &[Real], k: usize) -> Option<(usize, Real)> {
    let mut best: Option<(usize, Real)> = None;
    for (idx, (&l, &d)) in ws.multipliers().iter().zip(p).enumerate().take(k) {
        if d < 0.0 {
            let alpha = -l / d;
            if best.is_none_or(|(_, b)| alpha < b) {
                best = Some((idx, alpha));
            }
        }
    }
    best.map(|(j, a)| (j, a.max(0.0)))
}
