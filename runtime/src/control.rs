//! The controllers, in discrete time at the sample period with a zero-order hold: continuous
//! LQR with a predictor for the delay (CC, (3.8), (5.19)), and the intermittent controller with
//! its time frames (3.25)–(3.29), generalised hold (3.30)–(3.31), intermittent predictor
//! (3.52)–(3.61) and event trigger (3.62)–(3.65). No heap; every step is bounded.
//!
//! Everything here is in deviations from the operating point (x_eq, u_eq, y_eq): the estimate
//! x̃ = x̂ − x_eq, the reference w̃ = w − y_eq and the command ũ = u − u_eq. The laws regulate
//! x_w = x̃ − x_ss·w̃ to zero and return ũ; [`crate::adaptive::Loop`] converts the absolute
//! signals a user sees to and from these.

use super::Real;
use nalgebra::{SMatrix, SVector};

use super::design::SizedProblem;
use super::operating::OperatingPoint;
use super::{Error, Result};

/// The law whose hold a hook shapes (constrained control): an intermittent law's design at an
/// event, or a continuous law at every sample.
#[derive(Clone, Copy, Debug)]
pub enum Held<'a, const N: usize, const M: usize, const P: usize, const H: usize, const D: usize> {
    /// The intermittent law's design in force.
    Intermittent(&'a Matrices<N, M, P, H>),
    /// The continuous law.
    Continuous(&'a Continuous<N, M, P, D>),
}

/// A hook that shapes the hold: given the law, the predicted state x_p the hold starts from
/// (deviation) and the hold's initial state as the law chose it (the H hold states of an
/// intermittent law, k_h x_p; the N states a continuous law's gain acts on, x_p), it may change
/// the latter. Without one (or with one that changes nothing) the law is unchanged, bit for
/// bit.
pub type Shape<'h, const N: usize, const M: usize, const P: usize, const H: usize, const D: usize> =
    &'h mut dyn FnMut(Held<'_, N, M, P, H, D>, &SVector<Real, N>, &mut [Real]);

/// A loop's hook on its law's hold: [`Shape`] with the loop's [`HoldContext`] first.
pub type LoopShape<
    'h,
    const N: usize,
    const M: usize,
    const P: usize,
    const L: usize,
    const H: usize,
    const D: usize,
> = &'h mut dyn FnMut(
    &HoldContext<N, M, P, L>,
    Held<'_, L, M, P, H, D>,
    &SVector<Real, L>,
    &mut [Real],
);

/// What a loop tells a hook besides the law (constrained control works in absolute limits):
/// the operating point in force, the design problem, the reference's deviation w̃ and the
/// absolute command of a zero law output (u_eq less the estimated input disturbances).
#[derive(Clone, Copy, Debug)]
pub struct HoldContext<'a, const N: usize, const M: usize, const P: usize, const L: usize> {
    /// The operating point.
    pub op: &'a OperatingPoint<N, M, P>,
    /// The design problem (its Q, R and C).
    pub problem: &'a SizedProblem<L, M, P>,
    /// w̃ = w − y_eq.
    pub w: SVector<Real, P>,
    /// The command for ũ = 0.
    pub u_base: SVector<Real, M>,
    /// Whether the design was redone at this sample (before the law's step).
    pub redesigned: bool,
    /// The sample period h, s.
    pub sample: Real,
}

/// What the trigger compares (3.62)–(3.64).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Trigger {
    /// e = x_p − x_w: the open-loop model prediction against the estimate (for the SMH).
    PredictionError,
    /// e = x_c − x_w with ẋ_c = A_c x_c (for the tapping hold).
    ClosedLoopError,
}

/// Timing of the intermittent controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timing {
    /// Sample period h, s.
    pub sample: Real,
    /// Minimum open-loop interval Δmin, in samples (≥ 1).
    pub min_steps: u32,
    /// Threshold q; 0 gives clock-driven IC (an event every Δmin).
    pub threshold: Real,
    /// Delay t_d, in samples.
    pub delay_steps: usize,
    /// Sampling delay Δs (3.26), in samples: at an event the estimate taken Δs earlier is used
    /// and predicted over Δs + t_d. The design's predictor must span `delay_steps +
    /// sampling_delay_steps` samples, and their sum must not exceed the delay-line capacity `D`.
    pub sampling_delay_steps: usize,
    /// Which error triggers events.
    pub trigger: Trigger,
}

/// The discrete-time matrices one design gives the controller (N states, M inputs, P
/// references, H hold states).
#[derive(Clone, Copy, Debug)]
pub struct Matrices<const N: usize, const M: usize, const P: usize, const H: usize> {
    /// State feedback gain k.
    pub k: SMatrix<Real, M, N>,
    /// Φ = e^{Ah}.
    pub phi: SMatrix<Real, N, N>,
    /// Γ = ∫ e^{As} ds B.
    pub gamma: SMatrix<Real, N, M>,
    /// Discrete closed loop Φ − Γk (the SMH's hold dynamics in discrete time).
    pub phi_c: SMatrix<Real, N, N>,
    /// Hold dynamics per sample.
    pub phi_h: SMatrix<Real, H, H>,
    /// Hold gain K_h.
    pub k_h: SMatrix<Real, H, N>,
    /// Hold output: u = −hold_out·x_h.
    pub hold_out: SMatrix<Real, M, H>,
    /// Discrete predictor over the delay: x_p = E_pp x_w + E_ph x_h.
    pub e_pp: SMatrix<Real, N, N>,
    /// Predictor hold block.
    pub e_ph: SMatrix<Real, N, H>,
    /// Steady state per reference.
    pub x_ss: SMatrix<Real, N, P>,
    /// Steady-state input per reference.
    pub u_ss: SMatrix<Real, M, P>,
    /// Riccati solution, kept for warm starts.
    pub p: SMatrix<Real, N, N>,
}

impl<const N: usize, const M: usize, const P: usize, const H: usize> Matrices<N, M, P, H> {
    /// All zero.
    pub fn zeros() -> Self {
        Matrices {
            k: SMatrix::zeros(),
            phi: SMatrix::zeros(),
            gamma: SMatrix::zeros(),
            phi_c: SMatrix::zeros(),
            phi_h: SMatrix::zeros(),
            k_h: SMatrix::zeros(),
            hold_out: SMatrix::zeros(),
            e_pp: SMatrix::zeros(),
            e_ph: SMatrix::zeros(),
            x_ss: SMatrix::zeros(),
            u_ss: SMatrix::zeros(),
            p: SMatrix::zeros(),
        }
    }
}

/// The result of one controller step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Output<const M: usize> {
    /// The command to apply now: from a law its deviation ũ from u_eq, from a
    /// [`crate::adaptive::Loop`] (its [`crate::adaptive::Report`]) the absolute command.
    pub u: SVector<Real, M>,
    /// Whether an event happened at this sample.
    pub event: bool,
    /// The current open-loop interval τ (time since the last event), s.
    pub open_loop_interval: Real,
}

/// The intermittent controller. `D` is the capacity of the delay line, in samples.
#[derive(Clone, Copy, Debug)]
pub struct Intermittent<
    const N: usize,
    const M: usize,
    const P: usize,
    const H: usize,
    const D: usize,
> {
    /// The current design.
    pub m: Matrices<N, M, P, H>,
    /// Timing and trigger.
    pub timing: Timing,
    /// Trigger weight Q_t.
    pub q_t: SMatrix<Real, N, N>,
    x_h: SVector<Real, H>,
    x_cl: SVector<Real, N>,
    steps_since_event: u32,
    samples_seen: usize,
    started: bool,
    /// Delay line of hold states: `hold_line[(head + D − d) % D]` is x_h d samples ago.
    hold_line: [SVector<Real, H>; D],
    /// Delay line of commands (deviations from u_eq).
    u_line: [SVector<Real, M>; D],
    /// Delay line of estimates x_w, for the sampling delay.
    xw_line: [SVector<Real, N>; D],
    /// Delay line of the closed-loop reference x_c.
    xcl_line: [SVector<Real, N>; D],
    head: usize,
    /// Number of events so far.
    pub events: u64,
}

impl<const N: usize, const M: usize, const P: usize, const H: usize, const D: usize>
    Intermittent<N, M, P, H, D>
{
    /// A controller with no event yet (the first step is always an event).
    pub fn new(m: Matrices<N, M, P, H>, timing: Timing, q_t: SMatrix<Real, N, N>) -> Result<Self> {
        if timing.delay_steps + timing.sampling_delay_steps > D
            || timing.min_steps == 0
            || timing.threshold.is_nan()
            || timing.threshold < 0.0
        {
            return Err(Error::BadDimensions);
        }
        Ok(Intermittent {
            m,
            timing,
            q_t,
            x_h: SVector::zeros(),
            x_cl: SVector::zeros(),
            steps_since_event: 0,
            samples_seen: 0,
            started: false,
            hold_line: [SVector::zeros(); D],
            u_line: [SVector::zeros(); D],
            xw_line: [SVector::zeros(); D],
            xcl_line: [SVector::zeros(); D],
            head: 0,
            events: 0,
        })
    }

    /// The hold state `lag` samples ago (the current one for `lag = 0`).
    fn hold_ago(&self, lag: usize) -> SVector<Real, H> {
        if lag == 0 || D == 0 {
            return self.x_h;
        }
        self.hold_line[(self.head + D - lag) % D]
    }

    /// The estimate `lag` samples ago (the current one for `lag = 0`).
    fn estimate_ago(&self, lag: usize, now: &SVector<Real, N>) -> SVector<Real, N> {
        if lag == 0 || D == 0 {
            return *now;
        }
        self.xw_line[(self.head + D - lag) % D]
    }

    /// The current hold state x_h (for SMH: the predicted state the hold tracks).
    pub fn hold_state(&self) -> SVector<Real, H> {
        self.x_h
    }

    /// The trigger error e_x at the current sample. Prediction error (3.62), for the
    /// system-matched hold: the hold state issued t_d ago — the state the plant should be in
    /// now — minus the estimate. Closed-loop error (3.63)–(3.64), and the fallback for holds whose
    /// states are not plant states: the closed-loop reference x_c (reset to x_p at events and
    /// advanced by the closed loop), also read t_d ago.
    pub fn error(&self, x_w: &SVector<Real, N>) -> SVector<Real, N> {
        let d = self.timing.delay_steps;
        if self.timing.trigger == Trigger::PredictionError && H == N {
            let xh = self.hold_ago(d);
            return SVector::<Real, N>::from_fn(|i, _| xh[i]) - x_w;
        }
        let xc = if d == 0 || D == 0 {
            self.x_cl
        } else {
            self.xcl_line[(self.head + D - d) % D]
        };
        xc - x_w
    }

    /// Whether [`Intermittent::step`] with these arguments takes an event.
    pub fn would_trigger(&self, x_hat: &SVector<Real, N>, w: &SVector<Real, P>) -> bool {
        let x_w = x_hat - self.m.x_ss * w;
        let usable = x_w.iter().all(|v| v.is_finite()) && w.iter().all(|v| v.is_finite());
        let e = self.error(&x_w);
        let big =
            (e.transpose() * self.q_t * e)[0] >= self.timing.threshold * self.timing.threshold;
        // The first sample is usable Δs after the start (there is no older estimate to use).
        let sampled_yet = self.samples_seen >= self.timing.sampling_delay_steps;
        usable
            && sampled_yet
            && (!self.started || (self.steps_since_event >= self.timing.min_steps && big))
    }

    /// One sample: the estimate's and the reference's deviations x̃, w̃ in, the command's
    /// deviation ũ out. A non-finite estimate makes the controller hold its open-loop trajectory
    /// (no event) — the hold is still defined.
    pub fn step(&mut self, x_hat: &SVector<Real, N>, w: &SVector<Real, P>) -> Output<M> {
        let event = self.would_trigger(x_hat, w);
        self.step_with_event(x_hat, w, event)
    }

    /// [`Intermittent::step`] with the event already decided by [`Intermittent::would_trigger`]
    /// (the adaptive loop decides first, to redesign before the event uses the design).
    pub fn step_with_event(
        &mut self,
        x_hat: &SVector<Real, N>,
        w: &SVector<Real, P>,
        event: bool,
    ) -> Output<M> {
        self.step_shaped(x_hat, w, event, &mut |_, _, _| {})
    }

    /// [`Intermittent::step_with_event`] with a hook that may change the hold's initial state
    /// at an event (after the law set it to k_h x_p).
    pub fn step_shaped(
        &mut self,
        x_hat: &SVector<Real, N>,
        w: &SVector<Real, P>,
        event: bool,
        shape: Shape<'_, N, M, P, H, D>,
    ) -> Output<M> {
        let x_w = x_hat - self.m.x_ss * w;
        if event {
            // (3.26), (3.59): from the estimate sampled Δs ago, predict Δs + t_d ahead, starting
            // from the hold state that drove the input applied at that time.
            let s = self.timing.sampling_delay_steps;
            let sampled = self.estimate_ago(s, &x_w);
            let x_p =
                self.m.e_pp * sampled + self.m.e_ph * self.hold_ago(s + self.timing.delay_steps);
            self.x_h = self.m.k_h * x_p; // (3.33)–(3.34)
            shape(Held::Intermittent(&self.m), &x_p, self.x_h.as_mut_slice());
            self.x_cl = x_p;
            self.steps_since_event = 0;
            self.started = true;
            self.events += 1;
        }
        let w_term = if w.iter().all(|v| v.is_finite()) {
            self.m.u_ss * w
        } else {
            SVector::zeros()
        };
        let u_now = -self.m.hold_out * self.x_h + w_term;
        let u_applied = self.push(u_now, x_w);
        let interval = (self.steps_since_event as Real) * self.timing.sample;
        // Advance to the next sample: hold and closed-loop reference.
        self.x_cl = self.m.phi_c * self.x_cl;
        self.x_h = self.m.phi_h * self.x_h;
        self.steps_since_event = self.steps_since_event.saturating_add(1);
        self.samples_seen = self.samples_seen.saturating_add(1);
        Output {
            u: u_applied,
            event,
            open_loop_interval: interval,
        }
    }

    /// Pushes the new command, hold state, estimate and closed-loop reference into the delay
    /// lines and returns the command `d` samples old (before the line fills, zero: the
    /// equilibrium input).
    fn push(&mut self, u_now: SVector<Real, M>, x_w: SVector<Real, N>) -> SVector<Real, M> {
        let d = self.timing.delay_steps;
        if D == 0 {
            return u_now;
        }
        // `% D`: the head is always below D; the compiler cannot see that a field is, and
        // would keep a bounds check (a panic path) on each store.
        let head = self.head % D;
        let u_old = if d == 0 {
            u_now
        } else {
            self.u_line[(head + D - d) % D]
        };
        self.u_line[head] = u_now;
        self.hold_line[head] = self.x_h;
        self.xw_line[head] = x_w;
        self.xcl_line[head] = self.x_cl;
        self.head = (head + 1) % D;
        u_old
    }

    /// Replaces the design (adaptive IC, at an event). The old one stays if `m` is `Err`.
    pub fn set_design(&mut self, m: Result<Matrices<N, M, P, H>>) -> Result<()> {
        self.m = m?;
        Ok(())
    }
}

/// Continuous (every-sample) LQR with a predictor over the delay: ũ = −k x_p + u_ss w̃, x_p the
/// ZOH model's prediction t_d ahead from the commands already in the delay line (all in
/// deviations from the operating point).
#[derive(Clone, Copy, Debug)]
pub struct Continuous<const N: usize, const M: usize, const P: usize, const D: usize> {
    /// Gains and discrete model (the hold fields are unused).
    pub k: SMatrix<Real, M, N>,
    /// Φ.
    pub phi: SMatrix<Real, N, N>,
    /// Γ.
    pub gamma: SMatrix<Real, N, M>,
    /// Steady state.
    pub x_ss: SMatrix<Real, N, P>,
    /// Steady-state input.
    pub u_ss: SMatrix<Real, M, P>,
    /// Delay in samples.
    pub delay_steps: usize,
    /// Riccati solution of the current design (for warm starts).
    pub p: SMatrix<Real, N, N>,
    line: [SVector<Real, M>; D],
    head: usize,
}

impl<const N: usize, const M: usize, const P: usize, const D: usize> Continuous<N, M, P, D> {
    /// From the discrete matrices of a design.
    pub fn new<const H: usize>(m: &Matrices<N, M, P, H>, delay_steps: usize) -> Result<Self> {
        if delay_steps > D {
            return Err(Error::BadDimensions);
        }
        Ok(Continuous {
            k: m.k,
            phi: m.phi,
            gamma: m.gamma,
            x_ss: m.x_ss,
            u_ss: m.u_ss,
            delay_steps,
            p: m.p,
            line: [SVector::zeros(); D],
            head: 0,
        })
    }

    /// Replaces the gains and model (adaptive CC redesigns every sample).
    pub fn set_design<const H: usize>(&mut self, m: &Matrices<N, M, P, H>) {
        self.k = m.k;
        self.phi = m.phi;
        self.gamma = m.gamma;
        self.x_ss = m.x_ss;
        self.u_ss = m.u_ss;
        self.p = m.p;
    }

    /// One sample: x̃ and w̃ in, ũ out.
    pub fn step(&mut self, x_hat: &SVector<Real, N>, w: &SVector<Real, P>) -> Output<M> {
        self.step_shaped::<N>(x_hat, w, &mut |_, _, _| {})
    }

    /// [`Continuous::step`] with a hook that may change the state the gain acts on (x_p).
    pub fn step_shaped<const H: usize>(
        &mut self,
        x_hat: &SVector<Real, N>,
        w: &SVector<Real, P>,
        shape: Shape<'_, N, M, P, H, D>,
    ) -> Output<M> {
        let d = self.delay_steps;
        let mut x_p = x_hat - self.x_ss * w;
        if !x_p.iter().all(|v| v.is_finite()) {
            x_p = SVector::zeros();
        }
        // Commands issued in the last d samples reach the plant during the next d samples.
        let uw = self.u_ss * w;
        for j in 0..d {
            let idx = (self.head + D - d + j) % D.max(1);
            let past = self.line.get(idx).copied().unwrap_or(uw);
            x_p = self.phi * x_p + self.gamma * (past - uw);
        }
        let mut z = x_p;
        shape(Held::Continuous(self), &x_p, z.as_mut_slice());
        let u_now = -self.k * z + uw;
        let u_applied = if d == 0 || D == 0 {
            u_now
        } else {
            // `get`: the head is always below D; the compiler cannot see that a field is.
            let old = (self.head + D - d) % D;
            let out = self.line.get(old).copied().unwrap_or(u_now);
            if let Some(slot) = self.line.get_mut(self.head) {
                *slot = u_now;
            }
            self.head = (self.head + 1) % D;
            out
        };
        Output {
            u: u_applied,
            event: true,
            open_loop_interval: 0.0,
        }
    }
}

/// The matrices of a continuous controller in the form [`redesign`](super::redesign::redesign) takes (the hold blocks are
/// unused: CC has no hold).
pub fn matrices_for_continuous<const N: usize, const M: usize, const P: usize, const D: usize>(
    cc: &Continuous<N, M, P, D>,
) -> Matrices<N, M, P, N> {
    Matrices {
        k: cc.k,
        phi: cc.phi,
        gamma: cc.gamma,
        phi_c: cc.phi - cc.gamma * cc.k,
        phi_h: SMatrix::identity(),
        k_h: SMatrix::identity(),
        hold_out: cc.k,
        e_pp: SMatrix::identity(),
        e_ph: SMatrix::zeros(),
        x_ss: cc.x_ss,
        u_ss: cc.u_ss,
        p: cc.p,
    }
}
