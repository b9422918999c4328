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
    for (c, vc) in (0..n).map(|c| (c, (0..n).map(|k| r_inv.at(k, c) * f[k]).sum::<Real>())) {
        v.set(c, 0, vc);
    }
    let (mut zeta, mut target, mut step) = (w.mat(n, 1)?, w.mat(N, 1)?, w.mat(N, 1)?);
    let (mut mww, mut chol) = (w.mat(N, N)?, w.mat(N, N)?);
    // A warm start keeps only what still makes sense: rows inside A with a finite bound.
    let mut keep = 0;
    while keep < ws.len {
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
    let mut iterations = 0;
    let mut outcome = Outcome::IterationLimit;
    while iterations < options.max_iterations {
        iterations += 1;
        let k = ws.len;
        // M_WW, whose factor gives the multipliers λ* = −M_WW⁻¹ d_W of the working set.
        match gram(u, ws, &mut mww, &mut chol, k) {
            None => {}
            Some(p) if p + 1 < k => {
                // A warm start's constraint that depends on those before it: dropped.
                ws.remove(p);
                continue;
            }
            Some(_) => {
                // The newest constraint depends on the others: move along the null direction of
                // M_WW (its multiplier up, the others as M_WW p = 0 says; the dual objective
                // falls along it at the rate of the constraint's violation) until one reaches 0.
                null_direction(u, ws, &mut chol, &mut step, k)?;
                match blocking(ws, &step, k) {
                    Some((j, alpha)) => {
                        for (idx, l) in ws.lambda.iter_mut().enumerate().take(k) {
                            *l += alpha * step.at(idx, 0);
                        }
                        ws.remove(j);
                        continue;
                    }
                    None => {
                        outcome = Outcome::Infeasible;
                        break;
                    }
                }
            }
        }
        // d_W and λ*.
        for (idx, a) in ws.active().iter().enumerate() {
            let d = dual_term(u, v.as_ref(), a, lo, hi);
            target.set(idx, 0, -d);
        }
        solve_factored(&chol, &mut target, k);
        let dual_feasible = (0..k).all(|idx| target.at(idx, 0) >= 0.0);
        if dual_feasible {
            for (idx, l) in ws.lambda.iter_mut().enumerate().take(k) {
                *l = target.at(idx, 0);
            }
            // ζ = v + Σ λ_k s_k u_k; x = −R⁻¹ζ; a constraint's slack is bound − its value.
            scaled_primal(u, v.as_ref(), ws, &mut zeta);
            let mut worst: Option<(Active, Real)> = None;
            for i in 0..m {
                let ax = -dot(u.row(i), zeta.as_ref());
                for (upper, slack) in [(true, hi[i] - ax), (false, ax - lo[i])] {
                    let a = Active { row: i, upper };
                    if slack < -options.feasibility
                        && worst.is_none_or(|(_, s)| slack < s)
                        && !ws.active().contains(&a)
                    {
                        worst = Some((a, slack));
                    }
                }
            }
            match worst {
                None => {
                    outcome = Outcome::Solved;
                    break;
                }
                Some((a, _)) => {
                    if !ws.push(a, 0.0) {
                        // More active constraints than variables: they depend on each other;
                        // the next Gram factorisation would find it, but there is no room.
                        outcome = Outcome::Infeasible;
                        break;
                    }
                }
            }
        } else {
            // Step from λ (dual feasible) towards λ*, up to the first multiplier reaching 0.
            for idx in 0..k {
                let l = ws.lambda.get(idx).copied().unwrap_or(0.0);
                step.set(idx, 0, target.at(idx, 0) - l);
            }
            match blocking(ws, &step, k) {
                Some((j, alpha)) => {
                    for (idx, l) in ws.lambda.iter_mut().enumerate().take(k) {
                        *l += alpha * step.at(idx, 0);
                    }
                    ws.remove(j);
                }
                None => {
                    // Cannot happen (some component of the step is negative).
                    return Err(Error::NotConverged);
                }
            }
        }
    }
    scaled_primal(u, v.as_ref(), ws, &mut zeta);
    for (i, xi) in x.iter_mut().enumerate() {
        let mut s = 0.0;
        for c in i..n {
            s += r_inv.at(i, c) * zeta.at(c, 0);
        }
        *xi = -s;
    }
    if x.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite);
    }
    Ok((outcome, iterations))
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dense::Mat;

    /// xorshift64*: the tests' deterministic numbers in [−1, 1).
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> Real {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            let v = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11;
            (v as Real / (1u64 << 53) as Real) * 2.0 - 1.0
        }
    }

    const NMAX: usize = 12;
    const MMAX: usize = 40;

    /// A random strictly convex QP with n variables and m two-sided constraints, x = 0 inside
    /// (so feasible), some bounds infinite.
    struct Qp {
        n: usize,
        m: usize,
        h: [Real; NMAX * NMAX],
        a: [Real; MMAX * NMAX],
        f: [Real; NMAX],
        lo: [Real; MMAX],
        hi: [Real; MMAX],
    }

    fn random_qp(rng: &mut Rng, n: usize, m: usize) -> Qp {
        let mut q = Qp {
            n,
            m,
            h: [0.0; NMAX * NMAX],
            a: [0.0; MMAX * NMAX],
            f: [0.0; NMAX],
            lo: [0.0; MMAX],
            hi: [0.0; MMAX],
        };
        let mut b = [0.0; NMAX * NMAX];
        for v in b.iter_mut().take(n * n) {
            *v = rng.next();
        }
        for i in 0..n {
            for j in 0..n {
                let s: Real = (0..n).map(|k| b[k * n + i] * b[k * n + j]).sum();
                q.h[i * n + j] = s + if i == j { 0.1 } else { 0.0 };
            }
        }
        for v in q.a.iter_mut().take(m * n) {
            *v = rng.next();
        }
        for v in q.f.iter_mut().take(n) {
            *v = 3.0 * rng.next();
        }
        for i in 0..m {
            q.lo[i] = -0.2 - rng.next().abs();
            q.hi[i] = 0.2 + rng.next().abs();
            if rng.next() > 0.6 {
                q.lo[i] = Real::NEG_INFINITY;
            }
        }
        q
    }

    /// The solve of `q`, from the working set `ws`: (outcome, iterations, x).
    fn run(q: &Qp, ws: &mut Working<NMAX>) -> (Outcome, usize, [Real; NMAX]) {
        let (n, m) = (q.n, q.m);
        let h = MatRef::new(n, n, n, &q.h).unwrap();
        let a = MatRef::new(m, n, n, &q.a).unwrap();
        let (mut r_inv, mut u) = ([0.0; NMAX * NMAX], [0.0; MMAX * NMAX]);
        let mut buf = [0.0; 4 * NMAX + 2 * NMAX * NMAX];
        {
            let mut rv = MatMut::new(n, n, n, &mut r_inv).unwrap();
            let mut uv = MatMut::new(m, n, n, &mut u).unwrap();
            factor(h, a, &mut rv, &mut uv, Work::new(&mut buf)).unwrap();
        }
        let factors = Factors {
            r_inv: MatRef::new(n, n, n, &r_inv).unwrap(),
            u: MatRef::new(m, n, n, &u).unwrap(),
        };
        let mut x = [0.0; NMAX];
        let options = Options {
            feasibility: 1e-10,
            max_iterations: 200,
        };
        let (outcome, iterations) = solve(
            factors,
            &q.f[..n],
            (&q.lo[..m], &q.hi[..m]),
            &mut x[..n],
            ws,
            options,
            Work::new(&mut buf),
        )
        .unwrap();
        (outcome, iterations, x)
    }

    /// The optimum by brute force: every set of at most n constraint sides, its KKT system
    /// solved, the one whose point is feasible with non-negative multipliers.
    fn brute_force(q: &Qp) -> [Real; NMAX] {
        let mut best = None;
        let mut chosen = [0usize; NMAX];
        fn subsets(
            q: &Qp,
            start: usize,
            depth: usize,
            chosen: &mut [usize; NMAX],
            best: &mut Option<[Real; NMAX]>,
        ) {
            if best.is_some() {
                return;
            }
            if let Some(x) = kkt(q, &chosen[..depth]) {
                *best = Some(x);
                return;
            }
            if depth == q.n {
                return;
            }
            for s in start..2 * q.m {
                chosen[depth] = s;
                subsets(q, s + 1, depth + 1, chosen, best);
            }
        }
        subsets(q, 0, 0, &mut chosen, &mut best);
        best.expect("a strictly convex feasible QP has an optimum")
    }

    /// The KKT point of the constraint sides `set` (side 2i: row i at hi, 2i + 1: at lo), if it
    /// is the optimum (feasible, multipliers ≥ 0).
    fn kkt(q: &Qp, set: &[usize]) -> Option<[Real; NMAX]> {
        let (n, k) = (q.n, set.len());
        let row = |c: usize| (c / 2, if c % 2 == 0 { 1.0 as Real } else { -1.0 });
        if set.windows(2).any(|w| w[0] / 2 == w[1] / 2) {
            return None;
        }
        let mut kkt = Mat::<16>::zeros(n + k, n + k).ok()?;
        let mut rhs = Mat::<16>::zeros(n + k, 1).ok()?;
        for i in 0..n {
            for j in 0..n {
                kkt.set(i, j, q.h[i * n + j]);
            }
            rhs.set(i, 0, -q.f[i]);
        }
        for (p, &c) in set.iter().enumerate() {
            let (r, _) = row(c);
            let b = if c % 2 == 0 { q.hi[r] } else { q.lo[r] };
            if !b.is_finite() {
                return None;
            }
            for j in 0..n {
                kkt.set(n + p, j, q.a[r * n + j]);
                kkt.set(j, n + p, q.a[r * n + j]);
            }
            rhs.set(n + p, 0, b);
        }
        let sol = kkt.solve(&rhs).ok()?;
        // ν of row r: Hx + f + Σ ν a = 0; at hi λ = ν ≥ 0, at lo λ = −ν ≥ 0.
        for (p, &c) in set.iter().enumerate() {
            let (_, s) = row(c);
            if s * sol.at(n + p, 0) < -1e-9 {
                return None;
            }
        }
        let mut x = [0.0; NMAX];
        for (i, v) in x.iter_mut().enumerate().take(n) {
            *v = sol.at(i, 0);
        }
        for r in 0..q.m {
            let ax: Real = (0..n).map(|j| q.a[r * n + j] * x[j]).sum();
            if ax > q.hi[r] + 1e-9 || ax < q.lo[r] - 1e-9 {
                return None;
            }
        }
        Some(x)
    }

    #[test]
    fn small_qps_agree_with_the_brute_force_optimum() {
        let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
        let mut active_seen = 0;
        for trial in 0..300 {
            let n = 1 + trial % 4;
            let m = trial % 7;
            let q = random_qp(&mut rng, n, m);
            let mut ws = Working::default();
            let (outcome, _, x) = run(&q, &mut ws);
            assert_eq!(outcome, Outcome::Solved, "trial {trial}");
            let want = brute_force(&q);
            for i in 0..n {
                assert!(
                    (x[i] - want[i]).abs() <= 1e-8 * (1.0 + want[i].abs()),
                    "trial {trial}: x{i} {} against {}",
                    x[i],
                    want[i]
                );
            }
            active_seen += ws.active().len();
        }
        assert!(active_seen > 200, "the family exercises constraints: {active_seen}");
    }

    #[test]
    fn larger_qps_meet_the_kkt_conditions() {
        let mut rng = Rng(42);
        for trial in 0..50 {
            let q = random_qp(&mut rng, NMAX, MMAX);
            let mut ws = Working::default();
            let (outcome, iterations, x) = run(&q, &mut ws);
            assert_eq!(outcome, Outcome::Solved, "trial {trial}");
            assert!(iterations <= 200);
            let (n, m) = (q.n, q.m);
            let ax = |r: usize| (0..n).map(|j| q.a[r * n + j] * x[j]).sum::<Real>();
            // Primal feasibility.
            for r in 0..m {
                assert!(ax(r) <= q.hi[r] + 1e-9 && ax(r) >= q.lo[r] - 1e-9, "{trial}: row {r}");
            }
            // Stationarity Hx + f + Σ s λ a = 0, multipliers ≥ 0, active rows at their bound.
            let mut g = [0.0; NMAX];
            for i in 0..n {
                g[i] = (0..n).map(|j| q.h[i * n + j] * x[j]).sum::<Real>() + q.f[i];
            }
            for (a, &l) in ws.active().iter().zip(ws.multipliers()) {
                assert!(l >= 0.0);
                let b = if a.upper { q.hi[a.row] } else { q.lo[a.row] };
                assert!((ax(a.row) - b).abs() <= 1e-9 * (1.0 + b.abs()), "{trial}: complementarity");
                let s = if a.upper { 1.0 } else { -1.0 };
                for i in 0..n {
                    g[i] += s * l * q.a[a.row * n + i];
                }
            }
            let scale = q.f.iter().fold(1.0 as Real, |s, v| s.max(v.abs()));
            assert!(g.iter().all(|v| v.abs() <= 1e-9 * scale), "{trial}: stationarity {g:?}");
        }
    }

    #[test]
    fn a_warm_start_reaches_the_same_optimum_in_fewer_iterations() {
        let mut rng = Rng(7);
        let (mut cold_total, mut warm_total) = (0, 0);
        for trial in 0..30 {
            let mut q = random_qp(&mut rng, 8, 30);
            let mut ws = Working::default();
            run(&q, &mut ws);
            // The next event's QP: the linear term moved by 1 %.
            for v in q.f.iter_mut() {
                *v *= 1.01;
            }
            let (o_cold, it_cold, x_cold) = run(&q, &mut Working::default());
            let (o_warm, it_warm, x_warm) = run(&q, &mut ws);
            assert_eq!((o_cold, o_warm), (Outcome::Solved, Outcome::Solved));
            for i in 0..8 {
                assert!((x_cold[i] - x_warm[i]).abs() <= 1e-9 * (1.0 + x_cold[i].abs()), "{trial}");
            }
            cold_total += it_cold;
            warm_total += it_warm;
        }
        assert!(warm_total < cold_total, "warm {warm_total} against cold {cold_total}");
    }

    #[test]
    fn contradictory_constraints_are_infeasible_and_a_repeated_one_is_not() {
        // x₁ ≥ 1 and x₁ ≤ −1 (two rows e₁), with H = I, f = 0.
        let mut q = Qp {
            n: 2,
            m: 2,
            h: [0.0; NMAX * NMAX],
            a: [0.0; MMAX * NMAX],
            f: [0.0; NMAX],
            lo: [0.0; MMAX],
            hi: [0.0; MMAX],
        };
        (q.h[0], q.h[3]) = (1.0, 1.0);
        (q.a[0], q.a[2]) = (1.0, 1.0);
        (q.lo[0], q.hi[0]) = (1.0, Real::INFINITY);
        (q.lo[1], q.hi[1]) = (Real::NEG_INFINITY, -1.0);
        assert_eq!(run(&q, &mut Working::default()).0, Outcome::Infeasible);
        // The same row twice, x₁ ≤ 1, with the unconstrained optimum at x₁ = 2.
        (q.lo[0], q.hi[0]) = (Real::NEG_INFINITY, 1.0);
        (q.lo[1], q.hi[1]) = (Real::NEG_INFINITY, 1.0);
        q.f[0] = -2.0;
        let (outcome, _, x) = run(&q, &mut Working::default());
        assert_eq!(outcome, Outcome::Solved);
        assert!((x[0] - 1.0).abs() < 1e-12 && x[1].abs() < 1e-12, "{x:?}");
    }
}
