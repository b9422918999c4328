//! The event QP of constrained intermittent control with the system-matched hold (Gawthrop and
//! Wang, "Constrained intermittent model predictive control", Int. J. Control 82, 2009).
//!
//! Between events the hold runs open loop: ẋ_h = A_h x_h, A_h = A − BK, u = −K x_h. At an event
//! the hold starts from η instead of the estimate x̂, chosen to minimise the cost of the plant
//! and hold together, ξ = [x; x_h], ξ̇ = Fξ, F = [[A, −BK], [0, A_h]], over a horizon T with the
//! LQR solution P as terminal weight:
//!
//! J(η) = ∫₀ᵀ (xᵀQx + uᵀRu) dτ + x(T)ᵀP x(T) = [x̂; η]ᵀ W [x̂; η],
//! W = ∫₀ᵀ e^{Fᵀτ} diag(Q, KᵀRK) e^{Fτ} dτ + e^{FᵀT} diag(P, 0) e^{FT},
//!
//! subject to bounds on the inputs u(τ_j) and on outputs C_c x(τ_j) at the grid τ_j = jδ,
//! j = 0…J. Along η = x̂ the plant follows the hold, x = x_h, and J is x̂ᵀPx̂, the cost of the
//! unconstrained optimum over all inputs: η = x̂ is the QP's unconstrained minimiser, and when
//! it satisfies the constraints the event uses it as it is, so an inactive constraint changes
//! nothing, bit for bit. Everything but the terms in x̂ is fixed by the design: [`build`] runs
//! offline (or at a redesign), [`EventQp::data`] at each event. Signals are deviations from
//! the operating point, as the law's are.

use super::view::{mul_into, MatMut, MatRef, Work};
use super::Real;
use super::{Error, Result};

/// The design the event QP is built from (deviation variables, n states, m inputs).
#[derive(Clone, Copy, Debug)]
pub struct HoldDesign<'a> {
    /// A (n × n).
    pub a: MatRef<'a>,
    /// B (n × m).
    pub b: MatRef<'a>,
    /// The LQR gain K (m × n).
    pub k: MatRef<'a>,
    /// The LQR solution P (n × n).
    pub p: MatRef<'a>,
    /// Q (n × n).
    pub q: MatRef<'a>,
    /// R (m × m).
    pub r: MatRef<'a>,
}

/// The grid and the constrained outputs: J + 1 points τ_j = jδ over the horizon T = Jδ, and
/// C_c (c × n) with the outputs' bounds; the inputs' bounds are `u_lo`, `u_hi` (m each).
#[derive(Clone, Copy, Debug)]
pub struct Constraints<'a> {
    /// δ, s.
    pub step: Real,
    /// J.
    pub points: usize,
    /// The inputs' bounds (deviations; ±∞ for none).
    pub u: (&'a [Real], &'a [Real]),
    /// C_c.
    pub c: MatRef<'a>,
    /// The outputs' bounds (deviations; ±∞ for none).
    pub y: (&'a [Real], &'a [Real]),
}

/// Rows of the event QP's constraint matrix: (J + 1)(m + c).
pub const fn rows(m: usize, c: usize, points: usize) -> usize {
    (points + 1) * (m + c)
}

/// The fixed part of an event QP, as views: the cost's blocks and the constraint rows.
#[derive(Clone, Copy, Debug)]
pub struct EventQp<'a> {
    /// H = W_ηη (n × n).
    pub h: MatRef<'a>,
    /// W_ηx (n × n): f = W_ηx x̂.
    pub w_hx: MatRef<'a>,
    /// The constraint rows in η (rows × n).
    pub a: MatRef<'a>,
    /// The rows' terms in x̂ (rows × n): a row's bound at an event is its bound − offset·x̂.
    pub offset: MatRef<'a>,
    /// The rows' bounds.
    pub lo: &'a [Real],
    /// The rows' bounds.
    pub hi: &'a [Real],
}

/// Entries of [`build`]'s workspace for n states.
pub const fn build_work(n: usize) -> usize {
    let big = 2 * n;
    6 * big * big + super::expm::gramian_work(big)
}

/// The fixed part of the event QP of `design` and `constraints` into `out` (each of its
/// matrices and bounds of the sizes [`EventQp`] gives), with a workspace of at least
/// [`build_work`] entries.
pub fn build(
    design: HoldDesign,
    constraints: Constraints,
    out: (
        &mut MatMut,
        &mut MatMut,
        &mut MatMut,
        &mut MatMut,
        &mut [Real],
        &mut [Real],
    ),
    mut w: Work,
) -> Result<()> {
    let HoldDesign { a, b, k, p, q, r } = design;
    let (n, m, c) = (a.rows(), b.cols(), constraints.c.rows());
    let (h, w_hx, rows_a, offset, lo, hi) = out;
    let total = rows(m, c, constraints.points);
    let sized = |x: &MatMut, r: usize, cc: usize| x.rows() == r && x.cols() == cc;
    if !sized(h, n, n) || !sized(w_hx, n, n) || !sized(rows_a, total, n) || !sized(offset, total, n)
    {
        return Err(Error::BadDimensions);
    }
    if lo.len() != total || hi.len() != total || constraints.c.cols() != n {
        return Err(Error::BadDimensions);
    }
    let (u_lo, u_hi) = constraints.u;
    let (y_lo, y_hi) = constraints.y;
    if u_lo.len() != m || u_hi.len() != m || y_lo.len() != c || y_hi.len() != c {
        return Err(Error::BadDimensions);
    }
    let horizon = constraints.step * constraints.points as Real;
    if !(constraints.step > 0.0 && horizon.is_finite()) {
        return Err(Error::NonFinite);
    }
    // F = [[A, −BK], [0, A − BK]] and diag(Q, KᵀRK).
    let big = 2 * n;
    let mut bk = w.mat(n, n)?;
    mul_into(b, k, &mut bk)?;
    let (mut f, mut qt) = (w.mat(big, big)?, w.mat(big, big)?);
    let mut rk = w.mat(m, n)?;
    mul_into(r, k, &mut rk)?;
    for i in 0..n {
        for j in 0..n {
            f.set(i, j, a.at(i, j));
            f.set(i, n + j, -bk.at(i, j));
            f.set(n + i, n + j, a.at(i, j) - bk.at(i, j));
            qt.set(i, j, q.at(i, j));
            let ktrk: Real = (0..m).map(|s| k.at(s, i) * rk.at(s, j)).sum();
            qt.set(n + i, n + j, ktrk);
        }
    }
    cost_blocks(f.as_ref(), qt.as_ref(), (p, horizon), (h, w_hx), w.share())?;
    grid_rows(
        f.as_ref(),
        k,
        constraints,
        (rows_a, offset, lo, hi),
        w.share(),
    )?;
    let finite = [h.as_ref(), w_hx.as_ref(), rows_a.as_ref(), offset.as_ref()];
    if finite.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(Error::NonFinite)
    }
}

impl EventQp<'_> {
    /// The event's data for the estimate `x_hat` (n): f = W_ηx x̂ and the rows' bounds less
    /// their terms in x̂, into `f`, `lo`, `hi`; and whether η = x̂ (the unconstrained hold)
    /// satisfies every row to `tolerance`, in which case the event needs no QP.
    pub fn data(
        &self,
        x_hat: &[Real],
        f: &mut [Real],
        (lo, hi): (&mut [Real], &mut [Real]),
        tolerance: Real,
    ) -> Result<bool> {
        let (n, total) = (self.h.rows(), self.a.rows());
        if x_hat.len() != n || f.len() != n || lo.len() != total || hi.len() != total {
            return Err(Error::BadDimensions);
        }
        for (i, fi) in f.iter_mut().enumerate() {
            *fi = self.w_hx.row(i).iter().zip(x_hat).map(|(w, x)| w * x).sum();
        }
        let mut feasible = true;
        for (i, ((l, h), (l0, h0))) in lo
            .iter_mut()
            .zip(hi.iter_mut())
            .zip(self.lo.iter().zip(self.hi))
            .enumerate()
        {
            let shift: Real = self
                .offset
                .row(i)
                .iter()
                .zip(x_hat)
                .map(|(o, x)| o * x)
                .sum();
            (*l, *h) = (l0 - shift, h0 - shift);
            let at: Real = self.a.row(i).iter().zip(x_hat).map(|(a, x)| a * x).sum();
            feasible &= at >= *l - tolerance && at <= *h + tolerance;
        }
        Ok(feasible)
    }

    /// J(η) − x̂ᵀ W_xx x̂ for the event's f: ½-free quadratic ηᵀHη + 2 fᵀη.
    pub fn cost(&self, eta: &[Real], f: &[Real]) -> Real {
        let quad: Real = (0..self.h.rows())
            .map(|i| {
                let hi: Real = self.h.row(i).iter().zip(eta).map(|(h, e)| h * e).sum();
                eta.get(i).copied().unwrap_or(0.0) * hi
            })
            .sum();
        quad + 2.0 * f.iter().zip(eta).map(|(a, b)| a * b).sum::<Real>()
    }
}

/// H = W_ηη and W_ηx of W = ∫₀ᵀ e^{Fᵀτ} Q̃ e^{Fτ} dτ + e^{FᵀT} diag(P, 0) e^{FT}, for P and
/// the horizon T.
fn cost_blocks(
    f: MatRef,
    qt: MatRef,
    (p, horizon): (MatRef, Real),
    (h, w_hx): (&mut MatMut, &mut MatMut),
    mut w: Work,
) -> Result<()> {
    let (big, n) = (f.rows(), p.rows());
    let (mut wm, mut et) = (w.mat(big, big)?, w.mat(big, big)?);
    super::expm::gramian_and_exp_into(f, qt, horizon, [&mut wm, &mut et], w.share())?;
    for i in 0..big {
        for j in 0..big {
            let mut s = 0.0;
            for (s1, s2) in (0..n).flat_map(|s1| (0..n).map(move |s2| (s1, s2))) {
                s += et.at(s1, i) * p.at(s1, s2) * et.at(s2, j);
            }
            wm.set(i, j, wm.at(i, j) + s);
        }
    }
    wm.symmetrize();
    for i in 0..n {
        for j in 0..n {
            h.set(i, j, wm.at(n + i, n + j));
            w_hx.set(i, j, wm.at(n + i, j));
        }
    }
    Ok(())
}

/// The rows at τ_j = jδ: −K e^{A_h τ_j} η for the inputs and C_c [I 0] e^{Fτ_j} [x̂; η] for the
/// outputs (the x̂ part into `offset`), with their bounds.
fn grid_rows(
    f: MatRef,
    k: MatRef,
    constraints: Constraints,
    (rows_a, offset, lo, hi): (&mut MatMut, &mut MatMut, &mut [Real], &mut [Real]),
    mut w: Work,
) -> Result<()> {
    let (big, m, c) = (f.rows(), k.rows(), constraints.c.rows());
    let n = big / 2;
    let (u_lo, u_hi) = constraints.u;
    let (y_lo, y_hi) = constraints.y;
    let (mut e_step, mut e_j, mut next) = (w.mat(big, big)?, w.mat(big, big)?, w.mat(big, big)?);
    let mut fd = w.copy(f)?;
    fd.scale(constraints.step);
    super::expm::expm_into(fd.as_ref(), &mut e_step, w.share())?;
    e_j.set_identity();
    for jp in 0..=constraints.points {
        if jp > 0 {
            mul_into(e_j.as_ref(), e_step.as_ref(), &mut next)?;
            e_j.copy_from(next.as_ref())?;
        }
        let base = jp * (m + c);
        for s in 0..m {
            let row = base + s;
            for col in 0..n {
                let v: Real = (0..n).map(|t| -k.at(s, t) * e_j.at(n + t, n + col)).sum();
                rows_a.set(row, col, v);
                offset.set(row, col, 0.0);
            }
            if let (Some(l), Some(hh)) = (lo.get_mut(row), hi.get_mut(row)) {
                let bound = |v: &[Real], inf: Real| v.get(s).copied().unwrap_or(inf);
                (*l, *hh) = (bound(u_lo, Real::NEG_INFINITY), bound(u_hi, Real::INFINITY));
            }
        }
        for s in 0..c {
            let row = base + m + s;
            for col in 0..n {
                let cc = constraints.c;
                let eta: Real = (0..n).map(|t| cc.at(s, t) * e_j.at(t, n + col)).sum();
                let xhat: Real = (0..n).map(|t| cc.at(s, t) * e_j.at(t, col)).sum();
                rows_a.set(row, col, eta);
                offset.set(row, col, xhat);
            }
            if let (Some(l), Some(hh)) = (lo.get_mut(row), hi.get_mut(row)) {
                let bound = |v: &[Real], inf: Real| v.get(s).copied().unwrap_or(inf);
                (*l, *hh) = (bound(y_lo, Real::NEG_INFINITY), bound(y_hi, Real::INFINITY));
            }
        }
    }
    Ok(())
}
