//! A complete controller: estimator → (re)design → control law, the self-tuning structure of
//! thesis Figs. 3.9–3.11. Generated crates instantiate it per `controller` block and expose the
//! firmware entry `step(t, y, w) -> u`.
//!
//! The signals a user sees are absolute: the measurement y, the reference w (an output value),
//! the command u, the estimate x̂ and the estimated parameters. The law, its holds, predictor and
//! trigger, and the linear estimators (Kalman, Luenberger, designed on the linearisation) work
//! in deviations from the loop's [`OperatingPoint`] (x_eq, u_eq, y_eq); the nonlinear estimators
//! (EKF, UKF) run the model in absolute coordinates. Redesign at events moves the operating
//! point with the estimated parameters (u_eq(φ̂) of a gravity-loaded joint changes with its
//! estimated mass).

use super::Real;
use nalgebra::{SMatrix, SVector};

use super::care::{NewtonSteps, Riccati};
use super::constrained::Status as QpStatus;
use super::control::{
    Continuous, Held, HoldContext, Intermittent, LoopShape, Matrices, Output, Timing,
};
use super::dense::Mat;
use super::design::{design, with_integrators, HoldSpec, Problem, ProblemRef, SizedProblem};
pub use super::estimate::Estimator;
use super::estimate::{Filter, Model, Status};
pub use super::operating::{trim, OperatingPoint, Rebuild, Rebuilt, Saturation};
use super::redesign::{redesign_into, redesign_with_lqr_into};
use super::view::{MatRef, Work};
use super::Result;

/// How often the design is redone from the estimated parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Policy {
    /// Never (a fixed design).
    Never,
    /// At each event (adaptive IC, §3.6.3).
    AtEvents,
    /// Every sample (adaptive CC (5.19)).
    EverySample,
    /// At events, spread over the open-loop interval that follows (intermittent laws): the
    /// event rebuilds A(φ̂), B(φ̂); each sample after it takes one Newton–Kleinman step of the
    /// LQR from the design in force; the next event completes the design (steady state, hold,
    /// predictor), puts it in force and starts the next. The design in force stays until the
    /// new one is complete, and no sample does more than one step of it. A redesign that cannot
    /// continue (the old gain does not stabilise the new (A, B), or no convergence) is abandoned
    /// and counted as failed, and the next event redesigns at once (as `AtEvents`, with its cold
    /// fallback): only then does one sample carry a whole redesign.
    Spread,
}

/// How to build the law from a design.
#[derive(Clone, Copy, Debug)]
pub enum LawSpec<const N: usize> {
    /// Intermittent control with this timing and trigger weight Q_t.
    Intermittent {
        /// Timing and trigger.
        timing: Timing,
        /// Q_t.
        q_t: SMatrix<Real, N, N>,
    },
    /// Continuous LQR with a predictor over this many samples of delay.
    Continuous {
        /// Delay, samples.
        delay_steps: usize,
    },
}

/// The control law of a loop.
#[derive(Clone, Copy, Debug)]
pub enum Law<const N: usize, const M: usize, const P: usize, const H: usize, const D: usize> {
    /// Intermittent control.
    Intermittent(Intermittent<N, M, P, H, D>),
    /// Continuous LQR with a predictor.
    Continuous(Continuous<N, M, P, D>),
}

/// What one step of the loop did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Report<const M: usize> {
    /// The command and event information.
    pub output: Output<M>,
    /// The estimator's status.
    pub estimator: Status,
    /// Whether the design was redone at this sample.
    pub redesigned: bool,
    /// Whether a redesign was attempted and failed (the previous design was kept).
    pub redesign_failed: bool,
    /// Whether a reference entry was not finite: the loop used the last finite one instead (the
    /// operating point's output before any), so a bad reference never enters the law's state.
    pub reference_rejected: bool,
    /// What the event QP of a loop with limits did at this sample (`None`: nothing to check).
    pub constraint: Option<QpStatus>,
}

/// Estimator, law and redesign, for N plant states, NA augmented states, M inputs, P outputs
/// (and references), H hold states, delay-line capacity D, design capacity S and L design
/// states: the plant's N and, with integral action, L − N integrals of output errors, which the
/// loop accumulates itself (z += h·(y − w) for each integrated output, every sample with a
/// finite measurement).
#[derive(Clone, Copy, Debug)]
pub struct Loop<
    Mo,
    const N: usize,
    const NA: usize,
    const M: usize,
    const P: usize,
    const H: usize,
    const D: usize,
    const S: usize,
    const L: usize,
    const W: usize,
> {
    /// The estimation model.
    pub model: Mo,
    /// The filter state (for `Estimator::None` only `x` is used).
    pub filter: Filter<NA, P>,
    /// Which estimator.
    pub estimator: Estimator<NA, M, P>,
    /// The law.
    pub law: Law<L, M, P, H, D>,
    /// The design state's integrators: entry N + k is the integral of output
    /// `integral_outputs[N + k]`'s error, s × its unit (the first N entries are unused).
    pub integral: SVector<Real, L>,
    /// Which output each integrator integrates (entries below N, and any beyond P, none).
    pub integral_outputs: [usize; L],
    /// The actuator's saturation, when the loop models it (integral action with anti-windup):
    /// the estimator is given the saturated input, and an integrator step that would drive a
    /// saturated input further into its limit is skipped (conditional integration).
    pub saturation: Option<Saturation<N, M>>,
    /// The last command before saturation (equal to the applied one without a model of it).
    last_command: SVector<Real, M>,
    /// The last finite reference (absolute), the fallback for a non-finite one.
    last_w: SVector<Real, P>,
    /// For each augmented state that estimates a constant input disturbance, the input it
    /// disturbs (others, none): the loop subtracts the estimate from that input's command, so
    /// the plant receives what the law asked for (offset-free control).
    pub disturbance_inputs: [usize; NA],
    /// The design problem (weights, hold, delay) in storage of its size; A and B are replaced at
    /// redesign.
    pub problem: SizedProblem<L, M, P>,
    /// Redesign policy.
    pub policy: Policy,
    /// Redesign is enabled from this time (`adapt from`), s.
    pub adapt_from: Real,
    /// A(φ̂), B(φ̂) and the operating point from the estimate.
    pub rebuild: Option<Rebuild<NA, N, M, P, S>>,
    /// The operating point of the design in force.
    pub op: OperatingPoint<N, M, P>,
    /// Sample period, s.
    pub sample: Real,
    /// Number of successful redesigns.
    pub redesigns: u64,
    /// Number of failed redesigns.
    pub redesign_failures: u64,
    /// A redesign in progress (`Policy::Spread`): the new (A, B) and its LQR, step by step, and
    /// the operating point it was rebuilt with.
    staged: Option<(NewtonSteps<L, M>, OperatingPoint<N, M, P>)>,
    /// The last spread redesign was abandoned: the next event redesigns at once.
    catch_up: bool,
    /// The last command (absolute), which the plant receives over the next sample: the laws
    /// emulate the loop's delay t_d themselves (their output is the command issued t_d ago), so
    /// this is already the delayed one.
    last_u: SVector<Real, M>,
    /// The workspace of its redesigns, [`crate::redesign::redesign_work`] entries for its
    /// sizes (the generated crate declares it; 0 for a controller that never redesigns): the
    /// matrices of a redesign live here, not on the stack.
    work: [Real; W],
}

impl<const N: usize, const M: usize, const P: usize, const H: usize, const D: usize>
    Law<N, M, P, H, D>
{
    /// Designs `problem` (LQR, steady state, hold, predictor) and builds the law around it; the
    /// predictor spans the delay and, for IC, the sampling delay.
    pub fn designed<const S: usize>(
        problem: &Problem<S>,
        spec: LawSpec<N>,
        sample: Real,
    ) -> Result<Self> {
        let d = design(problem, None)?;
        let delay_steps = match spec {
            LawSpec::Intermittent { timing, .. } => {
                timing.delay_steps + timing.sampling_delay_steps
            }
            LawSpec::Continuous { delay_steps } => delay_steps,
        };
        // A continuous law's predictor runs the closed loop Φ − Γk (the system-matched form).
        let system_matched = matches!(problem.hold, HoldSpec::SystemMatched)
            || matches!(spec, LawSpec::Continuous { .. });
        let m = Matrices::from_design(
            &d,
            &problem.a,
            &problem.b,
            sample,
            delay_steps,
            system_matched,
        )?;
        Self::from_matrices(m, spec)
    }

    /// The law around a design already discretised (by [`Matrices::from_design`] at run time,
    /// or offline: icc emits a fixed design's matrices as constants, so that `new()` designs
    /// nothing on the target).
    pub fn from_matrices(m: Matrices<N, M, P, H>, spec: LawSpec<N>) -> Result<Self> {
        match spec {
            LawSpec::Intermittent { timing, q_t } => {
                Ok(Law::Intermittent(Intermittent::new(m, timing, q_t)?))
            }
            LawSpec::Continuous { delay_steps } => {
                Ok(Law::Continuous(Continuous::new(&m, delay_steps)?))
            }
        }
    }

    /// Whether it is intermittent (open loop between events).
    pub fn is_intermittent(&self) -> bool {
        match self {
            Law::Intermittent(_) => true,
            Law::Continuous(_) => false,
        }
    }
}

impl<
        Mo,
        const N: usize,
        const NA: usize,
        const M: usize,
        const P: usize,
        const H: usize,
        const D: usize,
        const S: usize,
        const L: usize,
        const W: usize,
    > Loop<Mo, N, NA, M, P, H, D, S, L, W>
where
    Mo: Model<NA, M, P>,
{
    /// Assembles a loop about the operating point `op`; the filter's initial estimate is
    /// absolute (a Luenberger observer's state is set from it). `integrated` lists the outputs
    /// whose errors the L − N integrators accumulate, in the order of the design's integrator
    /// states (extra entries are ignored; an integrator without one stays zero).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        model: Mo,
        filter: Filter<NA, P>,
        mut estimator: Estimator<NA, M, P>,
        law: Law<L, M, P, H, D>,
        problem: Problem<S>,
        policy: Policy,
        rebuild: Option<Rebuild<NA, N, M, P, S>>,
        sample: Real,
        op: OperatingPoint<N, M, P>,
        integrated: &[usize],
    ) -> Self {
        if let Estimator::Luenberger(obs, _) = &mut estimator {
            obs.x = shifted(&filter.x, &op.x, -1.0);
        }
        let mut integral_outputs = [usize::MAX; L];
        for (slot, &o) in integral_outputs.iter_mut().skip(N).zip(integrated) {
            *slot = o;
        }
        Loop {
            model,
            filter,
            estimator,
            law,
            integral: SVector::zeros(),
            integral_outputs,
            saturation: None,
            last_command: op.u,
            disturbance_inputs: [usize::MAX; NA],
            last_w: op.y,
            problem: SizedProblem::from_problem(&problem),
            policy,
            adapt_from: 0.0,
            rebuild,
            op,
            sample,
            redesigns: 0,
            redesign_failures: 0,
            staged: None,
            catch_up: false,
            last_u: op.u,
            work: [0.0; W],
        }
    }

    /// The firmware entry: measurement and reference as arrays, the command as an array.
    pub fn step_array(&mut self, t: Real, y: &[Real; P], w: &[Real; P]) -> [Real; M] {
        self.step(t, &SVector::from(*y), &SVector::from(*w))
            .output
            .u
            .into()
    }

    /// The plant-state part of the estimate.
    pub fn state(&self) -> SVector<Real, N> {
        SVector::<Real, N>::from_fn(|i, _| self.filter.x[i])
    }

    /// Sets the plant-state part of the estimate x̂ (absolute: the initial estimate, or after a
    /// reset): the augmented parameter states, the covariance and the law are left alone. With
    /// a Luenberger observer its state is set too; with full state feedback the next
    /// measurement overwrites it.
    pub fn set_state(&mut self, x: &[Real; N]) {
        for (i, &v) in x.iter().enumerate().take(NA) {
            self.filter.x[i] = v;
        }
        if let Estimator::Luenberger(obs, _) = &mut self.estimator {
            obs.x = shifted(&self.filter.x, &self.op.x, -1.0);
        }
    }

    /// The estimated parameters θ̂: the augmented states after the plant's N (as the model
    /// reads them, a value or a factor of the nominal); empty without joint estimation.
    pub fn parameter_estimates(&self) -> &[Real] {
        self.filter.x.as_slice().get(N..).unwrap_or(&[])
    }

    /// One sample at time `t`: measurement `y` and reference `w` in, command out (all
    /// absolute).
    pub fn step(&mut self, t: Real, y: &SVector<Real, P>, w: &SVector<Real, P>) -> Report<M> {
        self.step_shaped(t, y, w, &mut |_, _, _, _| {})
    }

    /// [`Loop::step`] with a hook on the law's hold (constrained control, `crate::bounded`),
    /// given the loop's [`HoldContext`] too.
    pub fn step_shaped(
        &mut self,
        t: Real,
        y: &SVector<Real, P>,
        w: &SVector<Real, P>,
        hook: LoopShape<N, M, P, L, H, D>,
    ) -> Report<M> {
        let (y, w, reference_rejected) = self.screened(y, w);
        let (y, w) = (&y, &w);
        let status = self.estimate(y);
        if status != Status::MeasurementRejected {
            self.integrate(y, w);
        }
        let (x, dw) = (self.design_state(), w - self.op.y);
        let event_now = match &self.law {
            Law::Intermittent(ic) => ic.would_trigger(&x, &dw),
            Law::Continuous(_) => true,
        };
        let wants = match self.policy {
            Policy::Never | Policy::Spread => false,
            Policy::AtEvents => event_now,
            Policy::EverySample => true,
        };
        let (mut redesigned, mut failed) = (false, false);
        if wants && t >= self.adapt_from {
            match self.redesign_now() {
                Ok(()) => redesigned = true,
                Err(_) => failed = true,
            }
        }
        if self.policy == Policy::Spread && t >= self.adapt_from {
            match self.spread(event_now) {
                Ok(done) => redesigned = done,
                Err(_) => failed = true,
            }
        }
        // A redesign may have moved the operating point.
        let (x, dw) = (self.design_state(), w - self.op.y);
        // The hook's context is formed only when the law calls it (at events for IC).
        let (op, problem, sample) = (&self.op, &self.problem, self.sample);
        let (inputs, estimate) = (&self.disturbance_inputs, &self.filter.x);
        let mut shape = |held: Held<L, M, P, H, D>, x_p: &SVector<Real, L>, z: &mut [Real]| {
            let context = HoldContext {
                op,
                problem,
                w: dw,
                u_base: less_disturbances(op.u, inputs, estimate.as_slice()),
                redesigned,
                sample,
            };
            hook(&context, held, x_p, z)
        };
        let mut output = match &mut self.law {
            // The event was decided above (before a redesign changed x_ss), so it is not recomputed.
            Law::Intermittent(ic) => ic.step_shaped(&x, &dw, event_now, &mut shape),
            Law::Continuous(cc) => cc.step_shaped(&x, &dw, &mut shape),
        };
        let (inputs, estimate) = (&self.disturbance_inputs, self.filter.x.as_slice());
        output.u = less_disturbances(output.u + self.op.u, inputs, estimate);
        self.last_command = output.u;
        self.last_u = match self.saturation {
            Some(saturate) => saturate(&self.state(), &output.u),
            None => output.u,
        };
        Report {
            output,
            estimator: status,
            redesigned,
            redesign_failed: failed,
            reference_rejected,
            constraint: None,
        }
    }

    /// The measurement and the reference as the loop uses them, and whether the reference was
    /// rejected: a non-finite reference entry is replaced by the last finite one; a
    /// measurement beyond MEASUREMENT_LIMIT is corrupt, not a reading, and goes in as a
    /// non-finite one, which every estimator rejects (prediction only) and the integrators
    /// skip (the Kalman-type filters also gate a finite innovation, estimate::Status).
    fn screened(
        &mut self,
        y: &SVector<Real, P>,
        w: &SVector<Real, P>,
    ) -> (SVector<Real, P>, SVector<Real, P>, bool) {
        let reference_rejected = !w.iter().all(|v| v.is_finite());
        for (last, &v) in self.last_w.iter_mut().zip(w.iter()) {
            if v.is_finite() {
                *last = v;
            }
        }
        let plausible = y
            .iter()
            .all(|v| super::libm::fabs(*v) <= super::tol::MEASUREMENT_LIMIT);
        let y = if plausible {
            *y
        } else {
            SVector::from_element(Real::NAN)
        };
        (y, self.last_w, reference_rejected)
    }

    /// The law's state: the estimate's deviation from the operating point, then the integrators.
    fn design_state(&self) -> SVector<Real, L> {
        let mut xi = self.integral;
        for (v, (x, e)) in xi
            .iter_mut()
            .zip(self.filter.x.iter().zip(self.op.x.iter()))
        {
            *v = x - e;
        }
        xi
    }

    /// Accumulates each integrated output's error y − w over the sample (a non-finite
    /// measurement or reference adds nothing). Anti-windup by conditional integration: while
    /// the last command was saturated, a step whose effect on that input through the gain,
    /// −k_z·h·e, would push it further past its limit is skipped.
    fn integrate(&mut self, y: &SVector<Real, P>, w: &SVector<Real, P>) {
        if L == N {
            return;
        }
        let h = self.sample;
        let excess = self.last_command - self.last_u;
        let k = match &self.law {
            Law::Intermittent(ic) => ic.m.k,
            Law::Continuous(cc) => cc.k,
        };
        let states = self.integral.iter_mut().zip(self.integral_outputs.iter());
        for (i, (z, &o)) in states.enumerate().skip(N) {
            let (Some(yv), Some(wv)) = (y.get(o), w.get(o)) else {
                continue;
            };
            let dz = h * (yv - wv);
            let winds = (0..M).any(|j| {
                let push = -k.get((j, i)).copied().unwrap_or(0.0) * dz;
                excess.get(j).is_some_and(|&x| x * push > 0.0)
            });
            if dz.is_finite() && !winds {
                *z += dz;
            }
        }
    }

    /// The design system (A, B) for the plant's (A, B): augmented with the integrators of
    /// integral action ([`with_integrators`]) from the output rows of the problem's C.
    fn design_system(&self, a: Mat<S>, b: Mat<S>) -> Result<(Mat<S>, Mat<S>)> {
        if L == N {
            return Ok((a, b));
        }
        let c = Mat::<S>::from_view(self.problem.view().c.block(0, 0, P, N)?)?;
        let outputs = self.integral_outputs.get(N..).unwrap_or(&[]);
        let (aa, ba, _) = with_integrators(&a, &b, &c, outputs)?;
        Ok((aa, ba))
    }

    fn estimate(&mut self, y: &SVector<Real, P>) -> Status {
        let u = self.last_u;
        match &mut self.estimator {
            Estimator::None => {
                if y.iter().all(|v| v.is_finite()) {
                    for i in 0..NA.min(P) {
                        self.filter.x[i] = y[i];
                    }
                    Status::Ok
                } else {
                    Status::MeasurementRejected
                }
            }
            Estimator::Measured(order) => {
                if y.iter().all(|v| v.is_finite()) {
                    for (i, &s) in order.iter().enumerate() {
                        if s < NA {
                            self.filter.x[s] = y[i];
                        }
                    }
                    Status::Ok
                } else {
                    Status::MeasurementRejected
                }
            }
            Estimator::Ekf => self.filter.ekf_step(&self.model, &u, y, self.sample),
            Estimator::Ukf(params) => {
                let params = *params;
                self.filter
                    .ukf_step(&self.model, &u, y, self.sample, &params)
            }
            // The linear estimators work on the linearisation: in deviations.
            Estimator::Kalman(lin) => {
                let lin = *lin;
                let op = self.op;
                self.filter.x = shifted(&self.filter.x, &op.x, -1.0);
                let s = self.filter.kalman_step(&lin, &(u - op.u), &(y - op.y));
                self.filter.x = shifted(&self.filter.x, &op.x, 1.0);
                s
            }
            Estimator::Luenberger(obs, c) => {
                let s = obs.step(&(u - self.op.u), &(y - self.op.y), c);
                self.filter.x = shifted(&obs.x, &self.op.x, 1.0);
                s
            }
        }
    }

    /// Retunes an intermittent law at run time (for sweeps and tuning on the rig): the trigger
    /// threshold q, the minimum open-loop interval Δmin (s, rounded to whole samples, at least
    /// one) and, for a tapping hold, its Laguerre pole p and horizon τ1 (s), which redesign the
    /// hold from the current (A, B). `None` leaves a setting alone. A continuous law, or a hold
    /// change asked of a system-matched hold, is `BadDimensions`; bad numbers are `NonFinite`;
    /// on any error nothing changes.
    pub fn retune(
        &mut self,
        threshold: Option<Real>,
        min_interval: Option<Real>,
        hold: (Option<Real>, Option<Real>),
    ) -> Result<()> {
        let sample = self.sample;
        let Law::Intermittent(ic) = &mut self.law else {
            return Err(super::Error::BadDimensions);
        };
        let finite = |v: Option<Real>| v.is_none_or(|v| v.is_finite() && v >= 0.0);
        if !finite(threshold) || !finite(min_interval) || !finite(hold.0) || !finite(hold.1) {
            return Err(super::Error::NonFinite);
        }
        if hold.0.is_some() || hold.1.is_some() {
            let mut problem = self.problem;
            match &mut problem.hold {
                HoldSpec::Tapping { pole, horizon, .. } => {
                    *pole = hold.0.unwrap_or(*pole);
                    *horizon = hold.1.unwrap_or(*horizon);
                }
                HoldSpec::SystemMatched => return Err(super::Error::BadDimensions),
            }
            let timing = (
                sample,
                ic.timing.delay_steps + ic.timing.sampling_delay_steps,
            );
            let mut next = ic.m;
            let work = Work::new(&mut self.work);
            let solved =
                redesign_into::<S, L, M, P, H>(problem.view(), &ic.m, timing, &mut next, work);
            ic.set_design(solved.map(|()| next))?;
            self.problem = problem;
        }
        if let Some(q) = threshold {
            ic.timing.threshold = q;
        }
        if let Some(d) = min_interval {
            ic.timing.min_steps = (super::libm::round(d / sample) as u32).max(1);
        }
        Ok(())
    }

    /// Whether its redesigns could be spread over the open-loop intervals instead
    /// (`Policy::Spread`): an intermittent law that redesigns at events.
    pub fn can_spread(&self) -> bool {
        self.policy == Policy::AtEvents && self.law.is_intermittent()
    }

    /// Redesigns now from the current estimate (what the loop does at an event under
    /// `redesign at_events`): A(φ̂), B(φ̂), then LQR warm-started from the last P, steady state,
    /// hold and predictor. On failure the previous design stays and the error is returned.
    // Never inlined: a redesign's frame is on the stack only while it runs, not in every
    // sample's.
    #[inline(never)]
    pub fn redesign_now(&mut self) -> Result<()> {
        let Some(rebuild) = self.rebuild else {
            return Ok(());
        };
        let Some(next) = rebuild(&self.filter.x).filter(|r| r.op.is_finite()) else {
            self.redesign_failures += 1;
            return Err(super::Error::NonFinite);
        };
        let (a, b) = self.design_system(next.a, next.b)?;
        self.install([&a, &b], next.op, How::Warm)
    }

    /// One sample's share of a spread redesign (`Policy::Spread`): at an event, complete and
    /// install a solved one (then `Ok(true)`) and start the next; between events, one
    /// Newton–Kleinman step. A failure abandons the redesign in progress.
    // Never inlined: a redesign's frame is on the stack only while it runs.
    #[inline(never)]
    fn spread(&mut self, event: bool) -> Result<bool> {
        let Some(rebuild) = self.rebuild else {
            return Ok(false);
        };
        if !event {
            let Some((staged, _)) = &mut self.staged else {
                return Ok(false);
            };
            let work = Work::new(&mut self.work);
            let pr = self.problem.view();
            return match staged.advance(pr.q, pr.r, work) {
                Ok(_) => Ok(false),
                Err(e) => {
                    self.staged = None;
                    self.catch_up = true;
                    self.redesign_failures += 1;
                    Err(e)
                }
            };
        }
        if self.catch_up {
            // The last spread redesign could not continue from the design in force: this event
            // redesigns at once, with the cold solve to fall back on.
            self.catch_up = false;
            return self.redesign_now().map(|()| true);
        }
        let installed = self.install_staged()?;
        if self.staged.is_none() {
            self.stage_next(rebuild)?;
        }
        installed
    }

    /// Installs the staged redesign if solved: `Ok` of the install (`Ok(true)`: installed);
    /// `Err` if its plant cannot be read back. Not inlined, nor [`Self::stage_next`]: one depth.
    #[inline(never)]
    fn install_staged(&mut self) -> Result<Result<bool>> {
        let Some((staged, op)) = &self.staged else {
            return Ok(Ok(false));
        };
        let Some(lqr) = staged.solution() else {
            return Ok(Ok(false));
        };
        let (plant, op) = (staged.plant(), *op);
        self.staged = None;
        let (a, b) = plant?;
        Ok(self.install([&a, &b], op, How::Solved(lqr)).map(|()| true))
    }

    /// Starts the next spread redesign from the current estimate and the design in force.
    #[inline(never)]
    fn stage_next(&mut self, rebuild: Rebuild<NA, N, M, P, S>) -> Result<()> {
        let Some(next) = rebuild(&self.filter.x).filter(|r| r.op.is_finite()) else {
            self.redesign_failures += 1;
            return Err(super::Error::NonFinite);
        };
        let p = match &self.law {
            Law::Intermittent(ic) => &ic.m.p,
            Law::Continuous(cc) => &cc.p,
        };
        let p0: [[Real; L]; L] = core::array::from_fn(|i| {
            core::array::from_fn(|j| p.get((i, j)).copied().unwrap_or(0.0))
        });
        let p0 = MatRef::clamped(L, L, L, p0.as_flattened());
        let (a, b) = self.design_system(next.a, next.b)?;
        self.staged = Some((NewtonSteps::new(a.view(), b.view(), p0)?, next.op));
        Ok(())
    }

    /// Puts the design for `problem` about `op` in force (its LQR found as `how` says), or keeps
    /// the old one on failure.
    // Never inlined: a redesign's frame is on the stack only while it runs, not in every
    // sample's.
    #[inline(never)]
    fn install(
        &mut self,
        ab: [&Mat<S>; 2],
        op: OperatingPoint<N, M, P>,
        how: How<S>,
    ) -> Result<()> {
        let work = Work::new(&mut self.work);
        // The problem in force with the new (A, B): its weights, hold and delay stay.
        let problem = ProblemRef {
            a: ab[0].view(),
            b: ab[1].view(),
            ..self.problem.view()
        };
        let result = match &mut self.law {
            Law::Intermittent(ic) => {
                let delay = ic.timing.delay_steps + ic.timing.sampling_delay_steps;
                let mut next = ic.m;
                how.design(problem, &ic.m, (self.sample, delay), &mut next, work)
                    .and_then(|()| ic.set_design(Ok(next)))
            }
            Law::Continuous(cc) => {
                let fake: Matrices<L, M, P, L> = super::control::matrices_for_continuous(cc);
                let mut next = fake;
                let timing = (self.sample, cc.delay_steps);
                how.design(problem, &fake, timing, &mut next, work)
                    .map(|()| cc.set_design(&next))
            }
        };
        match result {
            Ok(()) => {
                self.problem.set_plant(ab[0].view(), ab[1].view())?;
                self.op = op;
                self.redesigns += 1;
                Ok(())
            }
            Err(e) => {
                self.redesign_failures += 1;
                Err(e)
            }
        }
    }
}

/// `x` with `sign`·`by` added to its first N entries (the plant states of an augmented vector).
fn shifted<const NA: usize, const N: usize>(
    x: &SVector<Real, NA>,
    by: &SVector<Real, N>,
    sign: Real,
) -> SVector<Real, NA> {
    let mut out = *x;
    for (o, b) in out.iter_mut().zip(by.iter()) {
        *o += sign * b;
    }
    out
}

/// How a redesign finds its LQR.
#[derive(Clone, Copy)]
enum How<const S: usize> {
    /// Warm-started from the design in force, at once ([`redesign`]).
    Warm,
    /// Already solved, step by step (`Policy::Spread`).
    Solved(Riccati<S>),
}

impl<const S: usize> How<S> {
    /// The new design's matrices for `problem` into `out` (`previous` is the design in force;
    /// `timing` is (sample, delay_steps)).
    fn design<const N: usize, const M: usize, const P: usize, const H: usize>(
        self,
        problem: ProblemRef,
        previous: &Matrices<N, M, P, H>,
        timing: (Real, usize),
        out: &mut Matrices<N, M, P, H>,
        work: Work,
    ) -> Result<()> {
        match self {
            How::Warm => redesign_into::<S, N, M, P, H>(problem, previous, timing, out, work),
            How::Solved(lqr) => {
                let lqr = [lqr.p.view(), lqr.k.view()];
                redesign_with_lqr_into(problem, lqr, timing, out, work)
            }
        }
    }
}

/// A placeholder model for loops whose estimator is linear or absent.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoModel;

impl<const N: usize, const M: usize, const P: usize> Model<N, M, P> for NoModel {
    fn f(&self, _x: &SVector<Real, N>, _u: &SVector<Real, M>) -> SVector<Real, N> {
        SVector::zeros()
    }
    fn h(&self, _x: &SVector<Real, N>) -> SVector<Real, P> {
        SVector::zeros()
    }
}

/// The command `u` less each estimated input disturbance (`inputs[k]`: the input the augmented
/// state k disturbs) whose estimate is finite.
fn less_disturbances<const M: usize>(
    mut u: SVector<Real, M>,
    inputs: &[usize],
    estimate: &[Real],
) -> SVector<Real, M> {
    for (&j, &d) in inputs.iter().zip(estimate) {
        if let Some(v) = u.get_mut(j).filter(|_| d.is_finite()) {
            *v -= d;
        }
    }
    u
}
