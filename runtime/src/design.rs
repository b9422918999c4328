//! The offline (and at-event) design of an intermittent controller: LQR, steady state, observer
//! gain, hold (system-matched or tapping) and intermittent predictor, thesis §3.2 and §3.6.

use super::care::{care, care_warm, Riccati};
use super::dense::Mat;
use super::expm::{expm, gramian_and_exp};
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
    let (n, m, p) = (a.rows(), b.cols(), c.rows());
    // The steady states of the outputs `c` holds jointly; where no constant input can hold them
    // (a singular system), zero columns: their references are not followed, and the regulator
    // is designed all the same.
    let solve = |c: &Mat<S>| -> Result<(Mat<S>, Mat<S>)> {
        let k = c.rows();
        let mut big = Mat::<S>::zeros(n + m, n + m)?;
        big.set_block(0, 0, a)?;
        big.set_block(0, n, b)?;
        big.set_block(n, 0, c)?;
        let mut rhs = Mat::<S>::zeros(n + m, k)?;
        rhs.set_block(n, 0, &Mat::identity(k)?)?;
        match big.solve(&rhs) {
            Ok(sol) => Ok((sol.block(0, 0, n, k)?, sol.block(n, 0, m, k)?)),
            Err(Error::Singular) => Ok((Mat::zeros(n, k)?, Mat::zeros(m, k)?)),
            Err(e) => Err(e),
        }
    };
    if m == p {
        return solve(c);
    }
    if m == 0 || (m > 1 && p < m) {
        return Err(Error::BadDimensions);
    }
    // More outputs than inputs: with several inputs (a full-state output of a mechanical plant:
    // positions, then velocities) the first m outputs are tracked together, the rest get zero
    // columns; with one input, each output on its own row.
    let (mut xs, mut us) = (Mat::<S>::zeros(n, p)?, Mat::<S>::zeros(m, p)?);
    let groups = if m > 1 { 1 } else { p };
    for j in 0..groups {
        let (x, u) = solve(&c.block(j, 0, m, n)?)?;
        xs.set_block(0, j, &x)?;
        us.set_block(0, j, &u)?;
    }
    Ok((xs, us))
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
    let HoldSpec::Tapping {
        pole,
        n: nl,
        horizon,
        full,
    } = spec
    else {
        return Err(Error::BadDimensions);
    };
    let (n, m) = (a.rows(), b.cols());
    let nh = m * nl;
    let ap = laguerre::<S>(pole, nl)?;
    let mut a_h = Mat::<S>::zeros(nh, nh)?;
    let mut out = Mat::<S>::zeros(m, nh)?;
    for k in 0..m {
        a_h.set_block(k * nl, k * nl, &ap)?;
        for j in 0..nl {
            out.set(k, k * nl + j, 1.0);
        }
    }
    // A_xu = [[A, B·out], [0, A_h]] (3.44); P_xu = blockdiag(P, 0) (3.47).
    let mut axu = Mat::<S>::zeros(n + nh, n + nh)?;
    axu.set_block(0, 0, a)?;
    axu.set_block(0, n, &b.mul(&out)?)?;
    axu.set_block(n, n, &a_h)?;
    let mut pxu = Mat::<S>::zeros(n + nh, n + nh)?;
    pxu.set_block(0, 0, &lqr.p)?;
    // J_xx = e^{A_xuᵀτ} P_xu e^{A_xu τ} (+ the running cost's gramian for (3.41)); the full cost's
    // block exponential already contains e^{A_xu τ}.
    let (running, e) = if full {
        let mut qx = Mat::<S>::zeros(n + nh, n + nh)?;
        qx.set_block(0, 0, q)?;
        qx.set_block(n, n, &out.transpose().mul(r)?.mul(&out)?)?;
        let (g, e) = gramian_and_exp(&axu, &qx, horizon)?;
        (Some(g), e)
    } else {
        (None, expm(&axu.scale(horizon))?)
    };
    let mut jxx = e.transpose().mul(&pxu)?.mul(&e)?;
    if let Some(g) = running {
        jxx = jxx.add(&g)?;
    }
    let juu = jxx.block(n, n, nh, nh)?;
    let jux = jxx.block(n, 0, nh, n)?;
    let k_h = juu.solve(&jux)?;
    Ok((a_h, k_h, out))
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
    let (x_ss, u_ss) = if pr.integrators == 0 {
        steady_state(&pr.a, &pr.b, &pr.c)?
    } else {
        // The plant's steady state, the integrators' zero: at [x_ss; 0]·w the law's command is
        // u_ss·w, which holds the reference; the integrators only take up what the model misses.
        let (n, m, p) = (pr.a.rows(), pr.b.cols(), pr.c.rows());
        let np = n.checked_sub(pr.integrators).ok_or(Error::BadDimensions)?;
        let (xs, us) = steady_state(
            &pr.a.block(0, 0, np, np)?,
            &pr.b.block(0, 0, np, m)?,
            &pr.c.block(0, 0, p, np)?,
        )?;
        let mut x_ss = Mat::<S>::zeros(n, xs.cols())?;
        x_ss.set_block(0, 0, &xs)?;
        (x_ss, us)
    };
    let (a_h, k_h, hold_out) = match pr.hold {
        HoldSpec::SystemMatched => {
            let a_c = pr.a.sub(&pr.b.mul(&lqr.k)?)?;
            (a_c, Mat::identity(pr.a.rows())?, lqr.k)
        }
        spec => tapping(&pr.a, &pr.b, &lqr, &pr.q, &pr.r, spec)?,
    };
    Ok(Design {
        lqr,
        x_ss,
        u_ss,
        a_h,
        k_h,
        hold_out,
    })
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
