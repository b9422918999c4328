//! A loop with limits honoured by design: [`Bounded`] wraps a [`Loop`] and shapes its law's hold
//! by the event QP of [`crate::constrained`] — at each event of an intermittent law (constrained
//! IC), at every sample of a continuous one (linear MPC over the law's closed-loop future, the
//! baseline that solves a QP every sample). Everything else is the loop's own: it dereferences
//! to it, and without an active limit it steps exactly as the loop does.

use core::ops::{Deref, DerefMut};

use nalgebra::SVector;

use super::adaptive::{Loop, Report};
use super::constrained::{EventQp, Limit};
use super::estimate::Model;
use super::Real;

/// A loop `C` with limits, whose event QP has L design states, H hold states, V variables, R
/// rows and a workspace of K entries (`constrained::{slacks, rows, work}` of its limits).
#[derive(Clone, Copy, Debug)]
pub struct Bounded<
    C,
    const L: usize,
    const H: usize,
    const V: usize,
    const R: usize,
    const K: usize,
> {
    /// The loop.
    pub inner: C,
    /// The limits.
    pub limits: &'static [Limit<'static>],
    /// The event QP.
    pub qp: EventQp<L, H, V, R, K>,
}

impl<C, const L: usize, const H: usize, const V: usize, const R: usize, const K: usize> Deref
    for Bounded<C, L, H, V, R, K>
{
    type Target = C;
    fn deref(&self) -> &C {
        &self.inner
    }
}

impl<C, const L: usize, const H: usize, const V: usize, const R: usize, const K: usize> DerefMut
    for Bounded<C, L, H, V, R, K>
{
    fn deref_mut(&mut self) -> &mut C {
        &mut self.inner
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
        const V: usize,
        const R: usize,
        const K: usize,
    > Bounded<Loop<Mo, N, NA, M, P, H, D, S, L, W>, L, H, V, R, K>
where
    Mo: Model<NA, M, P>,
{
    /// The loop with `limits` enforced at `points` grid points `stride` samples apart after
    /// each event.
    pub fn new(
        inner: Loop<Mo, N, NA, M, P, H, D, S, L, W>,
        limits: &'static [Limit<'static>],
        (points, stride): (usize, usize),
    ) -> Self {
        Bounded {
            inner,
            limits,
            qp: EventQp::new(points, stride),
        }
    }

    /// One sample, as [`Loop::step`], with the hold shaped by the event QP; the report says
    /// what the QP did (`constraint`).
    pub fn step(&mut self, t: Real, y: &SVector<Real, P>, w: &SVector<Real, P>) -> Report<M> {
        let (qp, limits) = (&mut self.qp, self.limits);
        let mut status = None;
        let mut report = self
            .inner
            .step_shaped(t, y, w, &mut |context, held, x_p, z| {
                status = Some(qp.shape(limits, context, held, x_p, z));
            });
        report.constraint = status;
        report
    }

    /// [`Loop::retune`], after which the event QP is rebuilt from the retuned hold at the next
    /// event.
    pub fn retune(
        &mut self,
        threshold: Option<Real>,
        min_interval: Option<Real>,
        hold: (Option<Real>, Option<Real>),
    ) -> super::Result<()> {
        let result = self.inner.retune(threshold, min_interval, hold);
        if result.is_ok() {
            self.qp.invalidate();
        }
        result
    }

    /// The firmware entry: measurement and reference as arrays, the command as an array.
    pub fn step_array(&mut self, t: Real, y: &[Real; P], w: &[Real; P]) -> [Real; M] {
        self.step(t, &SVector::from(*y), &SVector::from(*w))
            .output
            .u
            .into()
    }
}
