//! The event QP of constrained intermittent control (Gawthrop and Wang, "Constrained
//! intermittent model predictive control", Int. J. Control 82, 2009), in the discrete time the
//! law runs in.
//!
//! Between events the hold runs open loop: x_h(j+1) = Φ_h x_h(j), u(j) = u_b − K_o x_h(j) (K_o
//! the hold's output, u_b the command of a zero law output and the reference's steady input),
//! and the plant's design state follows the ZOH model x(j+1) = Φ x(j) + Γ(u(j) − u_b) from the
//! predicted state x_p. At an event the law sets the hold's initial state to z₀ = K_h x_p; the
//! event QP chooses z instead, the closest to z₀ in the metric of the thesis' cost over a
//! horizon of J samples with the LQR solution P as terminal weight,
//!
//! min (z − z₀)ᵀ W (z − z₀) + Σ ρ_i s_i²,  W = Σ_{j<J} h (Z_jᵀ Q Z_j + Ψ_jᵀ K_oᵀ R K_o Ψ_j) + Z_Jᵀ P Z_J,
//!
//! where x(j) = X_j x_p + Z_j z and x_h(j) = Ψ_j z, subject to each limit at every sample of
//! the horizon: an input's u(j), a state's or an output's linearisation about the operating
//! point, both absolute; soft limits (states and outputs) by a slack s_i ≥ 0 per limit with
//! weight ρ_i, so a disturbance never makes the problem infeasible. The rows are the law's own
//! discrete trajectory, so a limit that holds in the QP holds at the samples the law runs.
//!
//! When z₀ (with no slack) satisfies every row, the event keeps it as it is: an inactive
//! constraint changes nothing, bit for bit. Otherwise the dual active-set solver of
//! [`crate::qp`] solves it, warm-started from the last event's working set; a hard problem that
//! is infeasible falls back to the input limits alone (the closest command the actuator can
//! give), and reports so. The matrices depend only on the design: they are built when the
//! law is (and again after each redesign), not at events.

use nalgebra::{SMatrix, SVector};

use super::control::{Held, HoldContext};
use super::qp::{factor, factor_work, solve, solve_work, Factors, Options, Outcome, Working};
use super::view::{MatMut, MatRef, Work};
use super::Real;
use super::{Error, Result};

/// One limit on an affine function of the plant's absolute state and input, q = c + xᵀx +
/// uᵀu (a state: x = e_i; an input: u = e_i; an output or an actuator's command: its
/// linearisation at the design's operating point), with absolute bounds (±∞ for none). A limit
/// whose quantity involves an input is hard; another is soft with weight ρ when `soft` is
/// positive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limit<'a> {
    /// The coefficients of the plant's N states (empty: none).
    pub x: &'a [Real],
    /// The coefficients of its M inputs (empty: none).
    pub u: &'a [Real],
    /// c.
    pub offset: Real,
    /// Lower bound (absolute).
    pub lo: Real,
    /// Upper bound (absolute).
    pub hi: Real,
    /// ρ > 0 for a soft limit, 0 for a hard one.
    pub soft: Real,
}

impl Limit<'_> {
    /// Whether an input enters it (an input's limit is hard, and kept when the others are
    /// infeasible).
    const fn on_input(&self) -> bool {
        let mut i = 0;
        while i < self.u.len() {
            if self.u[i] != 0.0 {
                return true;
            }
            i += 1;
        }
        false
    }

    fn is_soft(&self) -> bool {
        self.width() == 2
    }

    /// Its rows at one sample: two for a soft limit (each side with its slack), one for a hard.
    const fn width(&self) -> usize {
        if self.soft > 0.0 && !self.on_input() {
            2
        } else {
            1
        }
    }

    /// qᵀ-weighted sum over a state-like vector (its first N entries) and an input-like one.
    fn apply(&self, x: impl Iterator<Item = Real>, u: impl Iterator<Item = Real>) -> Real {
        let sx: Real = self.x.iter().zip(x).map(|(c, v)| c * v).sum();
        let su: Real = self.u.iter().zip(u).map(|(c, v)| c * v).sum();
        sx + su
    }
}

/// Soft limits among `limits`: one slack variable each.
pub const fn slacks(limits: &[Limit]) -> usize {
    let (mut i, mut k) = (0, 0);
    while i < limits.len() {
        if limits[i].width() == 2 {
            k += 1;
        }
        i += 1;
    }
    k
}

/// Rows of the QP: (J + 1) × the rows of each limit at a sample, and one s ≥ 0 per slack.
pub const fn rows(limits: &[Limit], points: usize) -> usize {
    let (mut i, mut per) = (0, 0);
    while i < limits.len() {
        per += limits[i].width();
        i += 1;
    }
    (points + 1) * per + slacks(limits)
}

/// Entries of the workspace of an [`EventQp`] with V variables and R rows: the larger of
/// building it and solving an event.
pub const fn work(v: usize, r: usize) -> usize {
    // The rows A and U = AR⁻¹, the Hessian and R⁻¹, and the factorisation's (the recursion
    // itself runs on fixed-size matrices of the law's sizes).
    let build = 2 * r * v + 2 * v * v + factor_work(v);
    let event = solve_work(v) + 3 * v + 2 * r;
    if build > event {
        build
    } else {
        event
    }
}

/// What an event's QP did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// The law's own hold satisfied every limit: no QP.
    Inactive,
    /// Solved to optimality in this many iterations.
    Solved(usize),
    /// The iteration bound was reached: the last iterate's hold was used.
    IterationLimit,
    /// The hard limits admit no hold: the input limits alone were used (or, if they too are
    /// infeasible, the law's own hold).
    Infeasible,
    /// The QP's matrices could not be built for the design in force (the law's own hold).
    Failed,
}

impl Status {
    /// Its code in a trace's `qp` column: 0 no QP (inactive), 1 solved, 2 the iteration
    /// bound, 3 infeasible, 4 not built.
    pub fn code(&self) -> u8 {
        match self {
            Status::Inactive => 0,
            Status::Solved(_) => 1,
            Status::IterationLimit => 2,
            Status::Infeasible => 3,
            Status::Failed => 4,
        }
    }

    /// The iterations of a solve that ended at the optimum (0 otherwise).
    pub fn iterations(&self) -> usize {
        match self {
            Status::Solved(i) => *i,
            _ => 0,
        }
    }
}

/// Counts over a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    /// Events (or samples, for a continuous law) whose hold was checked.
    pub checked: u64,
    /// QP solves.
    pub solves: u64,
    /// Iterations over all solves.
    pub iterations: u64,
    /// The most iterations of one solve.
    pub max_iterations: u64,
    /// Solves that hit the iteration bound.
    pub iteration_limits: u64,
    /// Infeasible hard problems.
    pub infeasible: u64,
    /// Builds that failed.
    pub failed: u64,
}

/// The event QP of a law with L design states, H hold states (L for a continuous law), V = H +
/// slacks variables and R rows, in storage of its size, with a workspace of K entries
/// ([`work`]).
#[derive(Clone, Copy, Debug)]
pub struct EventQp<const L: usize, const H: usize, const V: usize, const R: usize, const K: usize> {
    parts: Parts<L, H, V, R>,
    built: bool,
    /// Why the last build failed (`None` after one that did not).
    pub build_error: Option<Error>,
    /// Iteration bound of a solve.
    pub max_iterations: usize,
    /// What it did over the run.
    pub counts: Counts,
    work: [Real; K],
}

/// An [`EventQp`]'s matrices and working set.
#[derive(Clone, Copy, Debug)]
struct Parts<const L: usize, const H: usize, const V: usize, const R: usize> {
    /// J: grid points after the event's.
    points: usize,
    /// Samples per grid step.
    stride: usize,
    /// W (H × H), the cost's metric.
    cost: [[Real; H]; H],
    /// R⁻¹ of the QP's Hessian (V × V).
    r_inv: [[Real; V]; V],
    /// U = A R⁻¹ (R × V).
    u: [[Real; V]; R],
    /// Each row's terms in x_p (R × L).
    offset: [[Real; L]; R],
    working: Working<V>,
}

impl<const L: usize, const H: usize, const V: usize, const R: usize, const K: usize>
    EventQp<L, H, V, R, K>
{
    /// Unbuilt, for limits at `points` grid points after the event's, `stride` samples apart
    /// (the horizon is points × stride samples): the first event (or sample) builds it from
    /// the law in force.
    pub fn new(points: usize, stride: usize) -> Self {
        EventQp {
            parts: Parts {
                points,
                stride: stride.max(1),
                cost: [[0.0; H]; H],
                r_inv: [[0.0; V]; V],
                u: [[0.0; V]; R],
                offset: [[0.0; L]; R],
                working: Working::default(),
            },
            built: false,
            build_error: None,
            // Every iteration adds or drops one row: rows and variables bound the active sets
            // a solve can pass through in practice (docs/numerics.md).
            max_iterations: 4 * (V + R),
            counts: Counts::default(),
            work: [0.0; K],
        }
    }

    /// Whether its matrices are those of the design in force.
    pub fn is_built(&self) -> bool {
        self.built
    }

    /// Marks its matrices stale (the law changed outside a redesign): the next event rebuilds.
    pub fn invalidate(&mut self) {
        self.built = false;
    }

    /// The QP an event with these arguments solves (`z0` the law's hold), written out in the
    /// textbook form min ½vᵀHv + fᵀv subject to lo ≤ Av ≤ hi for other solvers (benchmarks):
    /// H (V × V) and A (R × V) row-major, rebuilt from R⁻¹ and U (H = RᵀR, A = UR). `false`
    /// when it is not built or a slice has the wrong length.
    #[allow(clippy::too_many_arguments)]
    pub fn export<const N: usize, const M: usize, const P: usize, const D: usize>(
        &mut self,
        limits: &[Limit],
        context: &HoldContext<N, M, P, L>,
        held: Held<L, M, P, H, D>,
        x_p: &SVector<Real, L>,
        z0: &[Real],
        (h, f, a): (&mut [Real], &mut [Real], &mut [Real]),
        (lo, hi): (&mut [Real], &mut [Real]),
    ) -> bool {
        if !self.built || h.len() != V * V || f.len() != V || a.len() != R * V {
            return false;
        }
        if lo.len() != R || hi.len() != R || z0.len() != H {
            return false;
        }
        self.parts.bounds(limits, (context, held), x_p, (lo, hi));
        // R = (R⁻¹)⁻¹, upper triangular, column by column: R⁻¹ r_j = e_j.
        let mut r = [[0.0; V]; V];
        for j in 0..V {
            let mut e = [0.0; V];
            if let Some(ej) = e.get_mut(j) {
                *ej = 1.0;
            }
            let mut col = [0.0; V];
            self.parts.apply_r(&e, &mut col);
            for (i, c) in col.iter().enumerate() {
                if let Some(ri) = r.get_mut(i).and_then(|row| row.get_mut(j)) {
                    *ri = *c;
                }
            }
        }
        for i in 0..V {
            for j in 0..V {
                let v: Real = (0..V).map(|k| r[k][i] * r[k][j]).sum();
                if let Some(x) = h.get_mut(i * V + j) {
                    *x = v;
                }
            }
        }
        for (i, row) in self.parts.u.iter().enumerate() {
            for j in 0..V {
                let v: Real = (0..V).map(|k| row[k] * r[k][j]).sum();
                if let Some(x) = a.get_mut(i * V + j) {
                    *x = v;
                }
            }
        }
        for (i, fi) in f.iter_mut().enumerate() {
            *fi = if i < H {
                let row = self.parts.cost.get(i).map_or(&[][..], |r| &r[..]);
                -row.iter().zip(z0).map(|(c, z)| c * z).sum::<Real>()
            } else {
                0.0
            };
        }
        true
    }

    /// The hook's work: (re)builds after a redesign, then shapes the hold's initial state `z`
    /// (z₀ in, z out) for the predicted state `x_p`.
    pub fn shape<const N: usize, const M: usize, const P: usize, const D: usize>(
        &mut self,
        limits: &[Limit],
        context: &HoldContext<N, M, P, L>,
        held: Held<L, M, P, H, D>,
        x_p: &SVector<Real, L>,
        z: &mut [Real],
    ) -> Status {
        self.counts.checked += 1;
        if !self.built || context.redesigned {
            let w = Work::new(&mut self.work);
            let built = self.parts.build(limits, context, held, w);
            self.build_error = built.err();
            self.built = built.is_ok();
            self.parts.working.clear();
            if !self.built {
                self.counts.failed += 1;
                return Status::Failed;
            }
        }
        let w = Work::new(&mut self.work);
        let options = Options {
            feasibility: super::tol::QP_FEASIBLE,
            max_iterations: self.max_iterations,
        };
        let status = self
            .parts
            .event(limits, (context, held), (x_p, z), options, w);
        match status {
            Status::Solved(i) => {
                self.counts.solves += 1;
                self.counts.iterations += i as u64;
                self.counts.max_iterations = self.counts.max_iterations.max(i as u64);
            }
            Status::IterationLimit => {
                self.counts.solves += 1;
                self.counts.iteration_limits += 1;
            }
            Status::Infeasible => {
                self.counts.solves += 1;
                self.counts.infeasible += 1;
            }
            Status::Failed => self.counts.failed += 1,
            Status::Inactive => {}
        }
        status
    }
}

impl<const L: usize, const H: usize, const V: usize, const R: usize> Parts<L, H, V, R> {
    /// W, the rows in z and x_p, and the QP's factors for the law `held`. The recursion runs
    /// on fixed-size matrices of the law's own sizes.
    fn build<const N: usize, const M: usize, const P: usize, const D: usize>(
        &mut self,
        limits: &[Limit],
        context: &HoldContext<N, M, P, L>,
        held: Held<L, M, P, H, D>,
        mut w: Work,
    ) -> Result<()> {
        if rows(limits, self.points) != R || H + slacks(limits) != V || N > L {
            return Err(Error::BadDimensions);
        }
        let law = LawMats::of(held);
        let q = SMatrix::<Real, L, L>::from_fn(|i, j| cell(&context.problem.q, i, j));
        let r = SMatrix::<Real, M, M>::from_fn(|i, j| cell(&context.problem.r, i, j));
        let h = context.sample;
        // X_j, Z_j, Ψ_j: x(j) = X_j x_p + Z_j z, u(j) − u_b = −K_o Ψ_j z.
        let mut x = SMatrix::<Real, L, L>::identity();
        let mut zj = SMatrix::<Real, L, H>::zeros();
        let mut psi = SMatrix::<Real, H, H>::identity();
        let mut cost = SMatrix::<Real, H, H>::zeros();
        let mut a = w.mat(R, V)?;
        a.fill(0.0);
        let (stride, last) = (self.stride.max(1), self.points * self.stride.max(1));
        for j in 0..=last {
            let kp = law.k_o * psi;
            if j % stride == 0 {
                let at = Trajectory {
                    x: &x,
                    z: &zj,
                    u: &kp,
                };
                self.grid_rows(limits, at, j / stride, &mut a)?;
            }
            // The cost: the terminal weight at J, the stage cost before.
            if j == last {
                cost += zj.transpose() * (law.p * zj);
                break;
            }
            cost += (zj.transpose() * (q * zj) + kp.transpose() * (r * kp)) * h;
            // Advance: Z ← ΦZ − ΓK_oΨ, X ← ΦX, Ψ ← Φ_hΨ.
            zj = law.phi * zj - law.gamma * kp;
            x = law.phi * x;
            psi = law.phi_h * psi;
        }
        // The slack rows s ≥ 0.
        for (k, row) in (R - (V - H)..R).enumerate() {
            a.set(row, H + k, 1.0);
            if let Some(o) = self.offset.get_mut(row) {
                o.fill(0.0);
            }
        }
        let mut hess = w.mat(V, V)?;
        self.hessian(limits, &cost, &mut hess);
        let (mut r_inv, mut u) = (w.mat(V, V)?, w.mat(R, V)?);
        factor(hess.as_ref(), a.as_ref(), &mut r_inv, &mut u, w.share())?;
        for (i, row) in self.r_inv.iter_mut().enumerate() {
            row.iter_mut()
                .zip(r_inv.as_ref().row(i))
                .for_each(|(d, s)| *d = *s);
        }
        for (i, row) in self.u.iter_mut().enumerate() {
            row.iter_mut()
                .zip(u.as_ref().row(i))
                .for_each(|(d, s)| *d = *s);
        }
        Ok(())
    }

    /// The rows of grid point `g` (sample `at`): each limit's coefficients in z into `a`, in
    /// x_p into the offsets, and the slacks of the soft ones.
    fn grid_rows<const M: usize>(
        &mut self,
        limits: &[Limit],
        at: Trajectory<L, H, M>,
        g: usize,
        a: &mut MatMut,
    ) -> Result<()> {
        let per: usize = limits.iter().map(Limit::width).sum();
        let mut row = g * per;
        let mut slack = H;
        for lim in limits {
            for side in 0..lim.width() {
                for col in 0..H {
                    let v = lim.apply(
                        at.z.column(col).iter().copied(),
                        at.u.column(col).iter().map(|u| -u),
                    );
                    a.set(row, col, v);
                }
                let offset = self.offset.get_mut(row).ok_or(Error::BadDimensions)?;
                for (col, o) in offset.iter_mut().enumerate() {
                    *o = lim.apply(at.x.column(col).iter().copied(), core::iter::empty());
                }
                if lim.width() == 2 {
                    // Upper side: row − s ≤ hi; lower side: row + s ≥ lo.
                    a.set(row, slack, if side == 0 { -1.0 } else { 1.0 });
                }
                row += 1;
            }
            if lim.width() == 2 {
                slack += 1;
            }
        }
        Ok(())
    }

    /// The QP's Hessian from the cost W: W with a tiny ridge (which keeps it definite where
    /// the horizon sees a direction only faintly) and the slacks' weights; W is kept.
    fn hessian(&mut self, limits: &[Limit], cost: &SMatrix<Real, H, H>, hess: &mut MatMut) {
        let cost = (cost + cost.transpose()) * 0.5;
        let trace = cost.trace() / H.max(1) as Real;
        hess.fill(0.0);
        for i in 0..H {
            for j in 0..H {
                hess.set(i, j, cost[(i, j)]);
            }
            hess.set(i, i, cost[(i, i)] + super::tol::QP_RIDGE * trace);
        }
        for (s, lim) in (H..).zip(limits.iter().filter(|l| l.is_soft())) {
            hess.set(s, s, lim.soft);
        }
        for (i, row) in self.cost.iter_mut().enumerate() {
            for (j, c) in row.iter_mut().enumerate() {
                *c = hess.at(i, j);
            }
        }
    }

    /// One event: the rows' bounds less their fixed terms, the no-QP test of z₀, the solve.
    fn event<const N: usize, const M: usize, const P: usize, const D: usize>(
        &mut self,
        limits: &[Limit],
        (context, held): (&HoldContext<N, M, P, L>, Held<L, M, P, H, D>),
        (x_p, z): (&SVector<Real, L>, &mut [Real]),
        options: Options,
        mut w: Work,
    ) -> Status {
        if z.len() != H || !x_p.iter().all(|v| v.is_finite()) || !z.iter().all(|v| v.is_finite()) {
            return Status::Inactive;
        }
        let (Ok(lo), Ok(hi), Ok(f), Ok(v), Ok(y)) =
            (w.vec(R), w.vec(R), w.vec(V), w.vec(V), w.vec(V))
        else {
            return Status::Failed;
        };
        self.bounds(limits, (context, held), x_p, (lo, hi));
        // v₀ = [z₀; 0]; A v₀ = U (R v₀), R v₀ by back substitution in R⁻¹.
        for (i, vi) in v.iter_mut().enumerate() {
            *vi = z.get(i).copied().unwrap_or(0.0);
        }
        self.apply_r(v, y);
        let feasible = (0..R).all(|r| {
            let at: Real = self
                .u
                .get(r)
                .map_or(0.0, |u| u.iter().zip(y.iter()).map(|(a, b)| a * b).sum());
            let (l, h) = (
                lo.get(r).copied().unwrap_or(0.0),
                hi.get(r).copied().unwrap_or(0.0),
            );
            let tol = |b: Real| {
                super::tol::QP_FEASIBLE * (1.0 + if b.is_finite() { b.abs() } else { 0.0 })
            };
            at >= l - tol(l) && at <= h + tol(h)
        });
        if feasible {
            return Status::Inactive;
        }
        // f = −W z₀ over the hold's variables, 0 over the slacks.
        for (i, fi) in f.iter_mut().enumerate() {
            *fi = if i < H {
                let row = self.cost.get(i).map_or(&[][..], |r| &r[..]);
                -row.iter().zip(z.iter()).map(|(c, z)| c * z).sum::<Real>()
            } else {
                0.0
            };
        }
        let mut status = self.solve_into(f, (lo, hi), y, options, w.share());
        if status == Status::Infeasible {
            // The hard limits on states and outputs admit no hold: keep the input limits.
            self.free_all_but_inputs(limits, (lo, hi));
            self.working.clear();
            if self.solve_into(f, (lo, hi), y, options, w.share()) == Status::Infeasible {
                return Status::Infeasible;
            }
            status = Status::Infeasible;
        }
        for (zi, yi) in z.iter_mut().zip(y.iter()) {
            *zi = *yi;
        }
        status
    }

    /// Each row's bounds at an event, less its terms in x_p and the limit's value for a zero
    /// law state (absolute: the plant at x_eq + x_ss w̃, the command at u_b + u_ss w̃); the
    /// slack rows' 0 ≤ s.
    fn bounds<const N: usize, const M: usize, const P: usize, const D: usize>(
        &self,
        limits: &[Limit],
        (context, held): (&HoldContext<N, M, P, L>, Held<L, M, P, H, D>),
        x_p: &SVector<Real, L>,
        (lo, hi): (&mut [Real], &mut [Real]),
    ) {
        let (x_ss, u_ss) = match held {
            Held::Intermittent(m) => (m.x_ss, m.u_ss),
            Held::Continuous(cc) => (cc.x_ss, cc.u_ss),
        };
        let (xw, uw) = (x_ss * context.w, u_ss * context.w);
        let base = |lim: &Limit| -> Real {
            let x = context.op.x.iter().zip(xw.iter()).map(|(e, s)| e + s);
            let u = context.u_base.iter().zip(uw.iter()).map(|(b, s)| b + s);
            lim.offset + lim.apply(x, u)
        };
        let mut row = 0;
        for _ in 0..=self.points {
            for lim in limits {
                let b = base(lim);
                for side in 0..lim.width() {
                    let shift: Real = self
                        .offset
                        .get(row)
                        .map_or(0.0, |o| o.iter().zip(x_p.iter()).map(|(a, x)| a * x).sum());
                    let (l, h) = (lim.lo - b - shift, lim.hi - b - shift);
                    let (l, h) = match (lim.width(), side) {
                        (2, 0) => (Real::NEG_INFINITY, h),
                        (2, _) => (l, Real::INFINITY),
                        _ => (l, h),
                    };
                    if let (Some(a), Some(bb)) = (lo.get_mut(row), hi.get_mut(row)) {
                        (*a, *bb) = (l, h);
                    }
                    row += 1;
                }
            }
        }
        for r in row..R {
            if let (Some(a), Some(bb)) = (lo.get_mut(r), hi.get_mut(r)) {
                (*a, *bb) = (0.0, Real::INFINITY);
            }
        }
    }

    /// Frees every row of a limit no input enters (the fallback of an infeasible problem).
    fn free_all_but_inputs(&self, limits: &[Limit], (lo, hi): (&mut [Real], &mut [Real])) {
        let per: usize = limits.iter().map(Limit::width).sum();
        for (i, lim) in limits.iter().enumerate() {
            if lim.on_input() {
                continue;
            }
            let first = limits.iter().take(i).map(Limit::width).sum::<usize>();
            for j in 0..=self.points {
                for s in 0..lim.width() {
                    let r = j * per + first + s;
                    if let (Some(a), Some(b)) = (lo.get_mut(r), hi.get_mut(r)) {
                        (*a, *b) = (Real::NEG_INFINITY, Real::INFINITY);
                    }
                }
            }
        }
    }

    /// y = R v for R⁻¹ upper triangular: solve R⁻¹ y = v from the bottom.
    fn apply_r(&self, v: &[Real], y: &mut [Real]) {
        for i in (0..V).rev() {
            let (Some(row), Some(&vi)) = (self.r_inv.get(i), v.get(i)) else {
                continue;
            };
            let s: Real = row
                .iter()
                .zip(y.iter())
                .skip(i + 1)
                .map(|(r, y)| r * y)
                .sum();
            let d = row.get(i).copied().unwrap_or(0.0);
            if let Some(yi) = y.get_mut(i) {
                *yi = if d != 0.0 { (vi - s) / d } else { 0.0 };
            }
        }
    }

    /// The QP with linear term `f` and bounds into `x`, warm-started.
    fn solve_into(
        &mut self,
        f: &[Real],
        (lo, hi): (&[Real], &[Real]),
        x: &mut [Real],
        options: Options,
        w: Work,
    ) -> Status {
        let (Ok(r_inv), Ok(u)) = (
            MatRef::new(V, V, V, self.r_inv.as_flattened()),
            MatRef::new(R, V, V, self.u.as_flattened()),
        ) else {
            return Status::Failed;
        };
        match solve(
            Factors { r_inv, u },
            f,
            (lo, hi),
            x,
            &mut self.working,
            options,
            w,
        ) {
            Ok((Outcome::Solved, i)) => Status::Solved(i),
            Ok((Outcome::IterationLimit, _)) => Status::IterationLimit,
            Ok((Outcome::Infeasible, _)) => Status::Infeasible,
            Err(_) => Status::Failed,
        }
    }
}

/// The law's matrices: Φ, Γ, the hold's output K_o and dynamics Φ_h (a continuous law's
/// closed loop Φ − Γk, its hold the L design states), and P.
struct LawMats<const L: usize, const M: usize, const H: usize> {
    phi: SMatrix<Real, L, L>,
    gamma: SMatrix<Real, L, M>,
    k_o: SMatrix<Real, M, H>,
    phi_h: SMatrix<Real, H, H>,
    p: SMatrix<Real, L, L>,
}

impl<const L: usize, const M: usize, const H: usize> LawMats<L, M, H> {
    fn of<const P: usize, const D: usize>(held: Held<L, M, P, H, D>) -> Self {
        match held {
            Held::Intermittent(m) => LawMats {
                phi: m.phi,
                gamma: m.gamma,
                k_o: m.hold_out,
                phi_h: m.phi_h,
                p: m.p,
            },
            Held::Continuous(cc) => {
                let closed = cc.phi - cc.gamma * cc.k;
                let at = |m: &SMatrix<Real, L, L>, i: usize, j: usize| {
                    m.get((i, j)).copied().unwrap_or(0.0)
                };
                LawMats {
                    phi: cc.phi,
                    gamma: cc.gamma,
                    k_o: SMatrix::from_fn(|i, j| cc.k.get((i, j)).copied().unwrap_or(0.0)),
                    phi_h: SMatrix::from_fn(|i, j| at(&closed, i, j)),
                    p: cc.p,
                }
            }
        }
    }
}

/// The law's trajectory at one sample: X_j, Z_j (x = X_j x_p + Z_j z) and K_o Ψ_j (u − u_b =
/// −K_o Ψ_j z).
#[derive(Clone, Copy)]
struct Trajectory<'a, const L: usize, const H: usize, const M: usize> {
    x: &'a SMatrix<Real, L, L>,
    z: &'a SMatrix<Real, L, H>,
    u: &'a SMatrix<Real, M, H>,
}

/// Entry (i, j) of a row-major array (0 outside it).
fn cell<const C: usize, const RR: usize>(a: &[[Real; C]; RR], i: usize, j: usize) -> Real {
    a.get(i).and_then(|r| r.get(j)).copied().unwrap_or(0.0)
}
