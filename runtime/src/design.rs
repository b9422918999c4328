//! The offline (and at-event) design of an intermittent controller: LQR, steady state, observer
//! gain, hold (system-matched or tapping) and intermittent predictor, thesis §3.2 and §3.6.

use super::care::{care, care_warm, Riccati};
use super::dense::{Mat, Scratch};
use super::expm::expm;
use super::view::{mul_into, mul_tn_into, solve_in_place, MatMut, MatRef, Work};
use super::Real;
use super::{Error, Result};

/// Which generalised hold.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HoldSpec {
    /// A_h = A − Bk, K_h = I (3.32)–(3.34).
    SystemMatched,
    /// Laguerre hold (3.35)–(3.40) with K_h from (3.41) (`full`) or (3.42).
    Tapping {
        /// Laguerre pole p.
        pole: Real,
        /// Functions per input N.
        n: usize,
        /// Horizon τ1, s.
        horizon: Real,
        /// Include the integral term of (3.41).
        full: bool,
    },
}

/// A linear design problem: ẋ = Ax + Bu, y = Cx, with LQR weights. With integral action the
/// last `integrators` states are the integrals of output errors, ż = C_I x − w_I
/// ([`with_integrators`]), and A, B, C, Q are those of the augmented system.
#[derive(Clone, Copy, Debug)]
pub struct Problem<const S: usize> {
    /// A.
    pub a: Mat<S>,
    /// B.
    pub b: Mat<S>,
    /// C.
    pub c: Mat<S>,
    /// Q_c.
    pub q: Mat<S>,
    /// R_c.
    pub r: Mat<S>,
    /// The hold.
    pub hold: HoldSpec,
    /// Delay t_d, s.
    pub delay: Real,
    /// How many of the last states are output integrators (0 without integral action).
    pub integrators: usize,
}

/// The system augmented with the integrals of the outputs `outputs` (indices into C's rows):
/// [ẋ; ż] = [[A, 0], [C_I, 0]] [x; z] + [B; 0] u, y = [C, 0] [x; z] — the design system of
/// integral action. Without outputs it is (A, B, C) itself.
pub fn with_integrators<const S: usize>(
    a: &Mat<S>,
    b: &Mat<S>,
    c: &Mat<S>,
    outputs: &[usize],
) -> Result<(Mat<S>, Mat<S>, Mat<S>)> {
    let (n, m, p, ni) = (a.rows(), b.cols(), c.rows(), outputs.len());
    let (mut aa, mut ba, mut ca) = (
        Mat::<S>::zeros(n + ni, n + ni)?,
        Mat::<S>::zeros(n + ni, m)?,
        Mat::<S>::zeros(p, n + ni)?,
    );
    aa.set_block(0, 0, a)?;
    ba.set_block(0, 0, b)?;
    ca.set_block(0, 0, c)?;
    for (k, &o) in outputs.iter().enumerate() {
        if o >= p {
            return Err(Error::BadDimensions);
        }
        aa.set_block(n + k, 0, &c.block(o, 0, 1, n)?)?;
    }
    Ok((aa, ba, ca))
}

/// Everything the controller needs from one design.
#[derive(Clone, Copy, Debug)]
pub struct Design<const S: usize> {
    /// Riccati solution and state feedback gain k (3.10)–(3.11).
    pub lqr: Riccati<S>,
    /// Steady state per reference: x_ss (n × p) and u_ss (m × p) of (3.6).
    pub x_ss: Mat<S>,
    /// Steady-state input.
    pub u_ss: Mat<S>,
    /// Hold matrix A_h (n_h × n_h).
    pub a_h: Mat<S>,
    /// Hold gain K_h (n_h × n): x_h(t_i) = K_h x_p.
    pub k_h: Mat<S>,
    /// Hold output: u = −hold_out · x_h (k for the SMH, ones per input for tapping).
    pub hold_out: Mat<S>,
}

/// k and P of the LQR (3.9)–(3.11).
pub fn lqr<const S: usize>(a: &Mat<S>, b: &Mat<S>, q: &Mat<S>, r: &Mat<S>) -> Result<Riccati<S>> {
    care(a, b, q, r)
}

/// Observer gain by LQR on the dual (3.12)–(3.15): L = P Cᵀ R_o⁻¹ with P from CARE(Aᵀ, Cᵀ, Q_o, R_o).
pub fn observer_gain<const S: usize>(
    a: &Mat<S>,
    c: &Mat<S>,
    q_o: &Mat<S>,
    r_o: &Mat<S>,
) -> Result<Mat<S>> {
    let dual = care(&a.transpose(), &c.transpose(), q_o, r_o)?;
    Ok(dual.k.transpose())
}

/// The Luenberger observer of gain `l` (from [`observer_gain`], (3.12)–(3.15)) on (A, B, C),
/// discretised exactly under ZOH: x̂⁺ = Φ_o x̂ + Γ_u u + Γ_y y with Φ_o = e^{(A−LC)h}. Returns
/// (Φ_o, Γ_u, Γ_y). icc computes it offline for a fixed model;
/// [`crate::adaptive::Estimator::luenberger`] at run time.
pub fn luenberger_discrete<const S: usize>(
    a: &Mat<S>,
    b: &Mat<S>,
    c: &Mat<S>,
    l: &Mat<S>,
    sample: Real,
) -> Result<[Mat<S>; 3]> {
    let (n, m, p) = (a.rows(), b.cols(), c.rows());
    let a_o = a.sub(&l.mul(c)?)?;
    let mut inputs = Mat::<S>::zeros(n, m + p)?;
    inputs.set_block(0, 0, b)?;
    inputs.set_block(0, m, l)?;
    let (phi, gamma) = super::expm::zoh(&a_o, &inputs, sample)?;
    Ok([phi, gamma.block(0, 0, n, m)?, gamma.block(0, m, n, p)?])
}

/// Steady state (3.5)–(3.8), MIMO form (4.11)–(4.13): [[A, B], [C, 0]] [X; U] = [0; I].
/// With as many inputs as outputs the whole system is solved at once. A single-input plant with
/// several outputs (the rotational pendulum tracks θ while α is regulated) gets one column per
/// output from that output's row alone; an output that no constant input can hold (a singular
/// system, such as α ≠ 0 for the pendulum) gets a zero column, so its reference is not followed.
/// With several inputs and more outputs than inputs, the first m outputs are tracked jointly and
/// the others get zero columns (their references are not followed). Where the joint system is
/// singular, every column is zero: the controller regulates to the equilibrium.
pub fn steady_state<const S: usize>(
    a: &Mat<S>,
    b: &Mat<S>,
    c: &Mat<S>,
) -> Result<(Mat<S>, Mat<S>)> {
    let mut scratch = Scratch::<S>::new();
    let (n, m, p) = (a.rows(), b.cols(), c.rows());
    let (mut xs, mut us) = (Mat::<S>::zeros(n, p)?, Mat::<S>::zeros(m, p)?);
    steady_state_into(
        [a.view(), b.view(), c.view()],
        [&mut xs.view_mut(), &mut us.view_mut()],
        scratch.work(),
    )?;
    Ok((xs, us))
}

/// Entries of [`steady_state_into`]'s workspace for n states, m inputs and p outputs.
pub const fn steady_state_work(n: usize, m: usize, p: usize) -> usize {
    (n + m) * (n + m + p)
}

/// [`steady_state`] of (A, B, C) into (x_ss (n × p), u_ss (m × p)), with a workspace of at
/// least [`steady_state_work`] entries.
pub fn steady_state_into(abc: [MatRef; 3], out: [&mut MatMut; 2], mut w: Work) -> Result<()> {
    let [a, b, c] = abc;
    let [xs, us] = out;
    let (n, m, p) = (a.rows(), b.cols(), c.rows());
    if xs.rows() != n || xs.cols() != p || us.rows() != m || us.cols() != p {
        return Err(Error::BadDimensions);
    }
    xs.fill(0.0);
    us.fill(0.0);
    // The steady states of the outputs `rows` holds jointly, into columns `col..` of x_ss and
    // u_ss; where no constant input can hold them (a singular system), zero columns: their
    // references are not followed, and the regulator is designed all the same.
    let mut solve = |rows: MatRef, col: usize, xs: &mut MatMut, us: &mut MatMut| -> Result<()> {
        let k = rows.rows();
        let mut w = w.share();
        let mut big = w.mat(n + m, n + m)?;
        big.block_mut(0, 0, n, n)?.copy_from(a)?;
        big.block_mut(0, n, n, m)?.copy_from(b)?;
        big.block_mut(n, 0, k, n)?.copy_from(rows)?;
        let mut sol = w.mat(n + m, k)?;
        sol.block_mut(n, 0, k, k)?.set_identity();
        match solve_in_place(&mut big, &mut sol) {
            Ok(()) => {
                xs.block_mut(0, col, n, k)?
                    .copy_from(sol.as_ref().block(0, 0, n, k)?)?;
                us.block_mut(0, col, m, k)?
                    .copy_from(sol.as_ref().block(n, 0, m, k)?)
            }
            Err(Error::Singular) => Ok(()),
            Err(e) => Err(e),
        }
    };
    if m == p {
        return solve(c, 0, xs, us);
    }
    if m == 0 || (m > 1 && p < m) {
        return Err(Error::BadDimensions);
    }
    // More outputs than inputs: with several inputs (a full-state output of a mechanical plant:
    // positions, then velocities) the first m outputs are tracked together, the rest get zero
    // columns; with one input, each output on its own row.
    let groups = if m > 1 { 1 } else { p };
    for j in 0..groups {
        solve(c.block(j, 0, m, n)?, j, xs, us)?;
    }
    Ok(())
}

/// The Laguerre matrix A_p of (3.39): −p on the diagonal, −2p below it.
pub fn laguerre<const S: usize>(pole: Real, n: usize) -> Result<Mat<S>> {
    Mat::from_fn(n, n, |i, j| {
        if i == j {
            -pole
        } else if i > j {
            -2.0 * pole
        } else {
            0.0
        }
    })
}

/// The tapping hold for m inputs: A_h = blockdiag(A_p), hold output blockdiag(1ᵀ), and
/// K_h = J_UU⁻¹ J_Ux (3.51) from J_XX of (3.49) (terminal cost) or with the integral of (3.41)
/// added by a Van Loan block exponential (full cost).
pub fn tapping<const S: usize>(
    a: &Mat<S>,
    b: &Mat<S>,
    lqr: &Riccati<S>,
    q: &Mat<S>,
    r: &Mat<S>,
    spec: HoldSpec,
) -> Result<(Mat<S>, Mat<S>, Mat<S>)> {
    let HoldSpec::Tapping { n: nl, .. } = spec else {
        return Err(Error::BadDimensions);
    };
    let mut scratch = Scratch::<S>::new();
    let (n, nh) = (a.rows(), b.cols() * nl);
    let (mut a_h, mut k_h, mut out) = (
        Mat::<S>::zeros(nh, nh)?,
        Mat::<S>::zeros(nh, n)?,
        Mat::<S>::zeros(b.cols(), nh)?,
    );
    tapping_into(
        [a.view(), b.view(), lqr.p.view(), q.view(), r.view()],
        spec,
        [
            &mut a_h.view_mut(),
            &mut k_h.view_mut(),
            &mut out.view_mut(),
        ],
        scratch.work(),
    )?;
    Ok((a_h, k_h, out))
}

/// Entries of [`tapping_into`]'s workspace for n states, m inputs and a hold of nh states, with
/// the full cost (3.41) or the terminal one.
pub const fn tapping_work(n: usize, m: usize, nh: usize, full: bool) -> usize {
    let k = n + nh;
    let exponential = if full {
        super::expm::gramian_work(k)
    } else {
        super::expm::expm_work(k)
    };
    7 * k * k + m * nh + nh * nh + exponential
}

/// [`tapping`] of (A, B, P, Q, R) into (A_h, K_h, hold output), with a workspace of at least
/// [`tapping_work`] entries.
pub fn tapping_into(
    abpqr: [MatRef; 5],
    spec: HoldSpec,
    out: [&mut MatMut; 3],
    mut w: Work,
) -> Result<()> {
    let HoldSpec::Tapping {
        pole,
        n: nl,
        horizon,
        full,
    } = spec
    else {
        return Err(Error::BadDimensions);
    };
    let [a, b, p, q, r] = abpqr;
    let [a_h, k_h, hold] = out;
    let (n, m) = (a.rows(), b.cols());
    let nh = m * nl;
    if a_h.rows() != nh || a_h.cols() != nh || hold.rows() != m || hold.cols() != nh {
        return Err(Error::BadDimensions);
    }
    a_h.fill(0.0);
    hold.fill(0.0);
    for k in 0..m {
        // The Laguerre matrix A_p of (3.39) on the diagonal.
        for i in 0..nl {
            for j in 0..=i {
                let v = if i == j { -pole } else { -2.0 * pole };
                a_h.set(k * nl + i, k * nl + j, v);
            }
            hold.set(k, k * nl + i, 1.0);
        }
    }
    // A_xu = [[A, B·out], [0, A_h]] (3.44); P_xu = blockdiag(P, 0) (3.47).
    let (mut axu, mut pxu) = (w.mat(n + nh, n + nh)?, w.mat(n + nh, n + nh)?);
    axu.block_mut(0, 0, n, n)?.copy_from(a)?;
    mul_into(b, hold.as_ref(), &mut axu.block_mut(0, n, n, nh)?)?;
    axu.block_mut(n, n, nh, nh)?.copy_from(a_h.as_ref())?;
    pxu.block_mut(0, 0, n, n)?.copy_from(p)?;
    // J_xx = e^{A_xuᵀτ} P_xu e^{A_xu τ} (+ the running cost's gramian for (3.41)); the full cost's
    // block exponential already contains e^{A_xu τ}.
    let (mut e, mut running) = (w.mat(n + nh, n + nh)?, w.mat(n + nh, n + nh)?);
    if full {
        let mut qx = w.mat(n + nh, n + nh)?;
        qx.block_mut(0, 0, n, n)?.copy_from(q)?;
        let mut outr = w.mat(nh, m)?;
        mul_tn_into(hold.as_ref(), r, &mut outr)?;
        mul_into(
            outr.as_ref(),
            hold.as_ref(),
            &mut qx.block_mut(n, n, nh, nh)?,
        )?;
        super::expm::gramian_and_exp_into(
            axu.as_ref(),
            qx.as_ref(),
            horizon,
            [&mut running, &mut e],
            w.share(),
        )?;
    } else {
        axu.scale(horizon);
        super::expm::expm_into(axu.as_ref(), &mut e, w.share())?;
    }
    let (mut etp, mut jxx) = (w.mat(n + nh, n + nh)?, w.mat(n + nh, n + nh)?);
    mul_tn_into(e.as_ref(), pxu.as_ref(), &mut etp)?;
    mul_into(etp.as_ref(), e.as_ref(), &mut jxx)?;
    if full {
        jxx.add(running.as_ref())?;
    }
    let mut juu = w.copy(jxx.as_ref().block(n, n, nh, nh)?)?;
    k_h.copy_from(jxx.as_ref().block(n, 0, nh, n)?)?;
    solve_in_place(&mut juu, k_h)
}

/// E = e^{A_ph t_d} with A_ph = [[A, −B·hold_out], [0, A_h]] (3.57), (3.61).
pub fn predictor<const S: usize>(
    a: &Mat<S>,
    b: &Mat<S>,
    hold_out: &Mat<S>,
    a_h: &Mat<S>,
    delay: Real,
) -> Result<Mat<S>> {
    let (n, nh) = (a.rows(), a_h.rows());
    let mut aph = Mat::<S>::zeros(n + nh, n + nh)?;
    aph.set_block(0, 0, a)?;
    aph.set_block(0, n, &b.mul(hold_out)?.scale(-1.0))?;
    aph.set_block(n, n, a_h)?;
    expm(&aph.scale(delay))
}

/// The whole design; with `warm` the Riccati equation starts from a previous P (at events).
pub fn design<const S: usize>(pr: &Problem<S>, warm: Option<&Mat<S>>) -> Result<Design<S>> {
    let lqr = match warm {
        Some(p0) => care_warm(&pr.a, &pr.b, &pr.q, &pr.r, p0)?,
        None => care(&pr.a, &pr.b, &pr.q, &pr.r)?,
    };
    design_with_lqr(pr, lqr)
}

/// The rest of [`design`] once the LQR is solved: steady state and hold.
pub fn design_with_lqr<const S: usize>(pr: &Problem<S>, lqr: Riccati<S>) -> Result<Design<S>> {
    let mut scratch = Scratch::<S>::new();
    let (n, m, p) = (pr.a.rows(), pr.b.cols(), pr.c.rows());
    let nh = pr.hold.states(n, m);
    let mut d = Design {
        lqr,
        x_ss: Mat::zeros(n, p)?,
        u_ss: Mat::zeros(m, p)?,
        a_h: Mat::zeros(nh, nh)?,
        k_h: Mat::zeros(nh, n)?,
        hold_out: Mat::zeros(m, nh)?,
    };
    design_with_lqr_into(
        pr.view(),
        [lqr.p.view(), lqr.k.view()],
        [
            &mut d.x_ss.view_mut(),
            &mut d.u_ss.view_mut(),
            &mut d.a_h.view_mut(),
            &mut d.k_h.view_mut(),
            &mut d.hold_out.view_mut(),
        ],
        scratch.work(),
    )?;
    Ok(d)
}

/// A [`Problem`] as views.
#[derive(Clone, Copy, Debug)]
pub struct ProblemRef<'a> {
    /// A.
    pub a: MatRef<'a>,
    /// B.
    pub b: MatRef<'a>,
    /// C.
    pub c: MatRef<'a>,
    /// Q_c.
    pub q: MatRef<'a>,
    /// R_c.
    pub r: MatRef<'a>,
    /// The hold.
    pub hold: HoldSpec,
    /// How many of the last states are output integrators.
    pub integrators: usize,
}

/// A [`Problem`] in storage of exactly its size, row-major: L (design) states, M inputs, P
/// outputs. A controller keeps its problem so (45 entries for the pendulum rather than five
/// capacity matrices); the redesign routines read it as a [`ProblemRef`].
#[derive(Clone, Copy, Debug)]
pub struct SizedProblem<const L: usize, const M: usize, const P: usize> {
    /// A.
    pub a: [[Real; L]; L],
    /// B.
    pub b: [[Real; M]; L],
    /// C.
    pub c: [[Real; L]; P],
    /// Q_c.
    pub q: [[Real; L]; L],
    /// R_c.
    pub r: [[Real; M]; M],
    /// The hold.
    pub hold: HoldSpec,
    /// Delay t_d, s.
    pub delay: Real,
    /// How many of the last states are output integrators.
    pub integrators: usize,
}

/// The leading R × C entries of `m` (zero beyond it).
fn leading<const R: usize, const C: usize>(m: MatRef) -> [[Real; C]; R] {
    let mut out = [[0.0; C]; R];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = m.at(i, j);
        }
    }
    out
}

/// An R × C array as a view.
fn rows_view<const R: usize, const C: usize>(d: &[[Real; C]; R]) -> MatRef<'_> {
    MatRef::clamped(R, C, C, d.as_flattened())
}

impl<const L: usize, const M: usize, const P: usize> SizedProblem<L, M, P> {
    /// The leading L × L, L × M, … blocks of a capacity problem (exactly it when its sizes are
    /// L, M and P, as a generated controller's are).
    pub fn from_problem<const S: usize>(p: &Problem<S>) -> Self {
        SizedProblem {
            a: leading(p.a.view()),
            b: leading(p.b.view()),
            c: leading(p.c.view()),
            q: leading(p.q.view()),
            r: leading(p.r.view()),
            hold: p.hold,
            delay: p.delay,
            integrators: p.integrators,
        }
    }

    /// The same problem in capacity-`S` matrices (for icc's offline design and tests).
    pub fn to_problem<const S: usize>(&self) -> Result<Problem<S>> {
        let v = self.view();
        Ok(Problem {
            a: Mat::from_view(v.a)?,
            b: Mat::from_view(v.b)?,
            c: Mat::from_view(v.c)?,
            q: Mat::from_view(v.q)?,
            r: Mat::from_view(v.r)?,
            hold: self.hold,
            delay: self.delay,
            integrators: self.integrators,
        })
    }

    /// The problem as views.
    pub fn view(&self) -> ProblemRef<'_> {
        ProblemRef {
            a: rows_view(&self.a),
            b: rows_view(&self.b),
            c: rows_view(&self.c),
            q: rows_view(&self.q),
            r: rows_view(&self.r),
            hold: self.hold,
            integrators: self.integrators,
        }
    }

    /// The new (A, B) of a redesign (`BadDimensions` unless L × L and L × M).
    pub fn set_plant(&mut self, a: MatRef, b: MatRef) -> Result<()> {
        if (a.rows(), a.cols(), b.rows(), b.cols()) != (L, L, L, M) {
            return Err(Error::BadDimensions);
        }
        (self.a, self.b) = (leading(a), leading(b));
        Ok(())
    }
}

impl<const S: usize> Problem<S> {
    /// The problem as views.
    pub fn view(&self) -> ProblemRef<'_> {
        ProblemRef {
            a: self.a.view(),
            b: self.b.view(),
            c: self.c.view(),
            q: self.q.view(),
            r: self.r.view(),
            hold: self.hold,
            integrators: self.integrators,
        }
    }
}

impl HoldSpec {
    /// The hold's states for n plant states and m inputs.
    pub const fn states(&self, n: usize, m: usize) -> usize {
        match self {
            HoldSpec::SystemMatched => n,
            HoldSpec::Tapping { n: nl, .. } => m * *nl,
        }
    }
}

/// Entries of [`design_with_lqr_into`]'s workspace for n states, m inputs, p outputs and the
/// hold `hold`.
pub const fn design_with_lqr_work(n: usize, m: usize, p: usize, hold: HoldSpec) -> usize {
    let steady = steady_state_work(n, m, p);
    let held = match hold {
        HoldSpec::SystemMatched => n * n,
        HoldSpec::Tapping { n: nl, full, .. } => tapping_work(n, m, m * nl, full),
    };
    if steady > held {
        steady
    } else {
        held
    }
}

/// [`design_with_lqr`] of `pr` and its LQR (P, K) into (x_ss, u_ss, A_h, K_h, hold output), with
/// a workspace of at least [`design_with_lqr_work`] entries.
pub fn design_with_lqr_into(
    pr: ProblemRef,
    lqr: [MatRef; 2],
    out: [&mut MatMut; 5],
    mut w: Work,
) -> Result<()> {
    let [p_lqr, k] = lqr;
    let [x_ss, u_ss, a_h, k_h, hold_out] = out;
    let (n, m, p) = (pr.a.rows(), pr.b.cols(), pr.c.rows());
    if pr.integrators == 0 {
        steady_state_into([pr.a, pr.b, pr.c], [x_ss, u_ss], w.share())?;
    } else {
        // The plant's steady state, the integrators' zero: at [x_ss; 0]·w the law's command is
        // u_ss·w, which holds the reference; the integrators only take up what the model misses.
        let np = n.checked_sub(pr.integrators).ok_or(Error::BadDimensions)?;
        x_ss.fill(0.0);
        steady_state_into(
            [
                pr.a.block(0, 0, np, np)?,
                pr.b.block(0, 0, np, m)?,
                pr.c.block(0, 0, p, np)?,
            ],
            [&mut x_ss.block_mut(0, 0, np, p)?, &mut u_ss.rb()],
            w.share(),
        )?;
    }
    match pr.hold {
        HoldSpec::SystemMatched => {
            let mut bk = w.mat(n, n)?;
            mul_into(pr.b, k, &mut bk)?;
            a_h.copy_from(pr.a)?;
            a_h.sub(bk.as_ref())?;
            k_h.set_identity();
            hold_out.copy_from(k)
        }
        spec => tapping_into(
            [pr.a, pr.b, p_lqr, pr.q, pr.r],
            spec,
            [a_h, k_h, hold_out],
            w.share(),
        ),
    }
}

impl<const S: usize> Design<S> {
    /// E_pp and E_ph of (3.59)–(3.60) from the continuous predictor E = e^{A_ph t_d} (3.61).
    /// The controller itself uses the exact discrete counterpart that
    /// [`Matrices::from_design`](super::control::Matrices::from_design) forms from Φ and Γ, so
    /// this is computed only on request (for reports).
    pub fn e_blocks(&self, pr: &Problem<S>) -> Result<(Mat<S>, Mat<S>)> {
        let e = predictor(&pr.a, &pr.b, &self.hold_out, &self.a_h, pr.delay)?;
        let (n, nh) = (self.lqr.p.rows(), self.a_h.rows());
        Ok((e.block(0, 0, n, n)?, e.block(0, n, n, nh)?))
    }
}
