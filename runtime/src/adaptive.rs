//! A complete controller: estimator → (re)design → control law, the self-tuning structure of
//! thesis Figs. 3.9–3.11. Generated crates instantiate it per `controller` block and expose the
//! firmware entry `step(t, y) -> u`.

use nalgebra::{SMatrix, SVector};

use crate::control::{redesign, Continuous, Intermittent, Matrices, Output};
use crate::dense::Mat;
use crate::design::Problem;
use crate::estimate::{Filter, Linear, Luenberger, Model, Status, Ukf};
use crate::Result;

/// How often the design is redone from the estimated parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Policy {
    /// Never (a fixed design).
    Never,
    /// At each event (adaptive IC, §3.6.3).
    AtEvents,
    /// Every sample (adaptive CC (5.19)).
    EverySample,
}

/// The state estimator of a loop.
#[derive(Clone, Copy, Debug)]
pub enum Estimator<const NA: usize, const M: usize, const P: usize> {
    /// The measured output is the state (full state feedback, P = NA).
    None,
    /// Extended Kalman filter on the model.
    Ekf,
    /// Unscented Kalman filter on the model.
    Ukf(Ukf),
    /// Linear Kalman filter on a discrete model.
    Kalman(Linear<NA, M, P>),
    /// Luenberger observer (and the output matrix for its fallback).
    Luenberger(Luenberger<NA, M, P>, SMatrix<f64, P, NA>),
}

/// The control law of a loop.
#[derive(Clone, Copy, Debug)]
pub enum Law<const N: usize, const M: usize, const P: usize, const H: usize, const D: usize> {
    /// Intermittent control.
    Intermittent(Intermittent<N, M, P, H, D>),
    /// Continuous LQR with a predictor.
    Continuous(Continuous<N, M, P, D>),
}

/// Rebuilds (A, B) of the design model from the augmented estimate (3.104); `None` keeps the
/// current design.
pub type Rebuild<const NA: usize, const S: usize> =
    fn(&SVector<f64, NA>) -> Option<(Mat<S>, Mat<S>)>;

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
}

/// Estimator, law and redesign, for N plant states, NA augmented states, M inputs, P outputs
/// (and references), H hold states, delay-line capacity D and design capacity S.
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
> {
    /// The estimation model.
    pub model: Mo,
    /// The filter state (for `Estimator::None` only `x` is used).
    pub filter: Filter<NA, P>,
    /// Which estimator.
    pub estimator: Estimator<NA, M, P>,
    /// The law.
    pub law: Law<N, M, P, H, D>,
    /// The design problem (weights, hold, delay); A and B are replaced at redesign.
    pub problem: Problem<S>,
    /// Redesign policy.
    pub policy: Policy,
    /// Redesign is enabled from this time (`adapt from`), s.
    pub adapt_from: f64,
    /// A(φ̂), B(φ̂) from the estimate.
    pub rebuild: Option<Rebuild<NA, S>>,
    /// Sample period, s.
    pub sample: f64,
    /// Number of successful redesigns.
    pub redesigns: u64,
    /// Number of failed redesigns.
    pub redesign_failures: u64,
    last_u: SVector<f64, M>,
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
    > Loop<Mo, N, NA, M, P, H, D, S>
where
    Mo: Model<NA, M, P>,
{
    /// Assembles a loop; the first command is the law's equilibrium input.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        model: Mo,
        filter: Filter<NA, P>,
        estimator: Estimator<NA, M, P>,
        law: Law<N, M, P, H, D>,
        problem: Problem<S>,
        policy: Policy,
        rebuild: Option<Rebuild<NA, S>>,
        sample: f64,
    ) -> Self {
        Loop {
            model,
            filter,
            estimator,
            law,
            problem,
            policy,
            adapt_from: 0.0,
            rebuild,
            sample,
            redesigns: 0,
            redesign_failures: 0,
            last_u: SVector::zeros(),
        }
    }

    /// The firmware entry: measurement and reference as arrays, the command as an array.
    pub fn step_array(&mut self, t: f64, y: &[f64; P], w: &[f64; P]) -> [f64; M] {
        self.step(t, &SVector::from(*y), &SVector::from(*w))
            .output
            .u
            .into()
    }

    /// The plant-state part of the estimate.
    pub fn state(&self) -> SVector<f64, N> {
        SVector::<f64, N>::from_fn(|i, _| self.filter.x[i])
    }

    /// One sample at time `t`: measurement `y` and reference `w` in, command out.
    pub fn step(&mut self, t: f64, y: &SVector<f64, P>, w: &SVector<f64, P>) -> Report<M> {
        let status = self.estimate(y);
        let x = self.state();
        let event_now = match &self.law {
            Law::Intermittent(ic) => ic_would_trigger(ic, &x, w),
            Law::Continuous(_) => true,
        };
        let wants = match self.policy {
            Policy::Never => false,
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
        let output = match &mut self.law {
            Law::Intermittent(ic) => ic.step(&x, w),
            Law::Continuous(cc) => cc.step(&x, w),
        };
        self.last_u = output.u;
        Report {
            output,
            estimator: status,
            redesigned,
            redesign_failed: failed,
        }
    }

    fn estimate(&mut self, y: &SVector<f64, P>) -> Status {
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
            Estimator::Ekf => self.filter.ekf_step(&self.model, &u, y, self.sample),
            Estimator::Ukf(params) => {
                let params = *params;
                self.filter
                    .ukf_step(&self.model, &u, y, self.sample, &params)
            }
            Estimator::Kalman(lin) => {
                let lin = *lin;
                self.filter.kalman_step(&lin, &u, y)
            }
            Estimator::Luenberger(obs, c) => {
                let s = obs.step(&u, y, c);
                self.filter.x = obs.x;
                s
            }
        }
    }

    fn redesign_now(&mut self) -> Result<()> {
        let Some(rebuild) = self.rebuild else {
            return Ok(());
        };
        let Some((a, b)) = rebuild(&self.filter.x) else {
            self.redesign_failures += 1;
            return Err(crate::Error::NonFinite);
        };
        let mut problem = self.problem;
        problem.a = a;
        problem.b = b;
        let result = match &mut self.law {
            Law::Intermittent(ic) => {
                let next = redesign::<S, N, M, P, H>(
                    &problem,
                    &ic.m,
                    self.sample,
                    ic.timing.delay_steps + ic.timing.sampling_delay_steps,
                );
                ic.set_design(next)
            }
            Law::Continuous(cc) => {
                let fake: Matrices<N, M, P, N> = crate::control::matrices_for_continuous(cc);
                match redesign::<S, N, M, P, N>(&problem, &fake, self.sample, cc.delay_steps) {
                    Ok(m) => {
                        cc.set_design(&m);
                        Ok(())
                    }
                    Err(e) => Err(e),
                }
            }
        };
        match result {
            Ok(()) => {
                self.problem = problem;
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

/// Whether the intermittent controller will take an event at this sample (so the redesign can
/// happen first and the event use the new design).
fn ic_would_trigger<
    const N: usize,
    const M: usize,
    const P: usize,
    const H: usize,
    const D: usize,
>(
    ic: &Intermittent<N, M, P, H, D>,
    x: &SVector<f64, N>,
    w: &SVector<f64, P>,
) -> bool {
    ic.would_trigger(x, w)
}

/// A placeholder model for loops whose estimator is linear or absent.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoModel;

impl<const N: usize, const M: usize, const P: usize> Model<N, M, P> for NoModel {
    fn f(&self, _x: &SVector<f64, N>, _u: &SVector<f64, M>) -> SVector<f64, N> {
        SVector::zeros()
    }
    fn h(&self, _x: &SVector<f64, N>) -> SVector<f64, P> {
        SVector::zeros()
    }
}
