//! The one interface between a controller and the world — wait for the tick, read y, write u —
//! so the same controller runs against the simulator, a device protocol or firmware peripherals.

use super::adaptive::Loop;
use super::estimate::Model;
use super::Real;

/// Where measurements come from and commands go.
pub trait Backend<const M: usize, const P: usize> {
    /// Waits for the next sample and returns its time, or `None` to stop.
    fn tick(&mut self) -> Option<Real>;
    /// The latest measurement; channels that are missing or stale are NaN (the estimators reject
    /// them).
    fn read(&mut self) -> [Real; P];
    /// Applies a command.
    fn write(&mut self, u: &[Real; M]);
}

/// A discrete-time controller: one command per sample.
pub trait Controller<const M: usize, const P: usize> {
    /// The command for time `t`, measurement `y` and reference `w`.
    fn control(&mut self, t: Real, y: &[Real; P], w: &[Real; P]) -> [Real; M];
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
    > Controller<M, P> for Loop<Mo, N, NA, M, P, H, D, S, L, W>
where
    Mo: Model<NA, M, P>,
{
    fn control(&mut self, t: Real, y: &[Real; P], w: &[Real; P]) -> [Real; M] {
        self.step_array(t, y, w)
    }
}

/// Drives `controller` against `backend` until the backend stops; returns the number of samples.
pub fn run<const M: usize, const P: usize>(
    controller: &mut impl Controller<M, P>,
    backend: &mut impl Backend<M, P>,
    mut reference: impl FnMut(Real) -> [Real; P],
) -> u64 {
    let mut samples = 0;
    while let Some(t) = backend.tick() {
        let y = backend.read();
        let u = controller.control(t, &y, &reference(t));
        backend.write(&u);
        samples += 1;
    }
    samples
}
