//! The operating point a loop works about (x_eq, u_eq, y_eq), what a redesign rebuilds from the
//! estimated parameters, and the trim that moves the point with them at run time.

use super::Real;
use nalgebra::{SMatrix, SVector};

use super::dense::Mat;

/// The operating point a loop works about: the state x_eq, the input u_eq that holds it there
/// and the output y_eq = h(x_eq, u_eq), all absolute.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OperatingPoint<const N: usize, const M: usize, const P: usize> {
    /// x_eq.
    pub x: SVector<Real, N>,
    /// u_eq.
    pub u: SVector<Real, M>,
    /// y_eq.
    pub y: SVector<Real, P>,
}

impl<const N: usize, const M: usize, const P: usize> OperatingPoint<N, M, P> {
    /// From arrays (the generated crates' `X_OP`, `U_OP`, `Y_OP`).
    pub fn new(x: &[Real; N], u: &[Real; M], y: &[Real; P]) -> Self {
        OperatingPoint {
            x: SVector::from(*x),
            u: SVector::from(*u),
            y: SVector::from(*y),
        }
    }

    /// Whether every entry is finite.
    pub fn is_finite(&self) -> bool {
        let all = |v: &[Real]| v.iter().all(|e| e.is_finite());
        all(self.x.as_slice()) && all(self.u.as_slice()) && all(self.y.as_slice())
    }
}

/// What a redesign starts from: (A, B) of the design model and its operating point at the
/// estimated parameters (3.104).
#[derive(Clone, Copy, Debug)]
pub struct Rebuilt<const N: usize, const M: usize, const P: usize, const S: usize> {
    /// A(φ̂).
    pub a: Mat<S>,
    /// B(φ̂).
    pub b: Mat<S>,
    /// The operating point at φ̂.
    pub op: OperatingPoint<N, M, P>,
}

/// The input the plant receives for the command `u` at the estimate `x` (absolute): the
/// actuator's saturation, as the generated crate models it.
pub type Saturation<const N: usize, const M: usize> =
    fn(&SVector<Real, N>, &SVector<Real, M>) -> SVector<Real, M>;

/// Rebuilds the design model and its operating point from the augmented estimate; `None` keeps
/// the current design.
pub type Rebuild<const NA: usize, const N: usize, const M: usize, const P: usize, const S: usize> =
    fn(&SVector<Real, NA>) -> Option<Rebuilt<N, M, P, S>>;

/// The trim at run time: the operating point (x, u) with f(x, u) = 0 near (x0, u0), for the
/// states marked `free` and every input, the other states held at x0. It returns at once if
/// (x0, u0) already is the point; otherwise chord Newton with the Jacobian [A_free, B] of the
/// linearisation at the parameters being trimmed (a redesign's A(φ̂), B(φ̂): exact in one step
/// for a plant that is linear in the unknowns, as every plant is in its inputs), least squares
/// through the normal equations with columns scaled to a largest entry of one, at most 8 steps.
/// `None` if a number is not finite, the Jacobian has no full column rank, the unknowns do not
/// fit the design capacity S, or the residual does not fall below 1e-9 of the terms' scale.
pub fn trim<const N: usize, const M: usize, const S: usize>(
    f: impl Fn(&SVector<Real, N>, &SVector<Real, M>) -> SVector<Real, N>,
    a: &SMatrix<Real, N, N>,
    b: &SMatrix<Real, N, M>,
    free: &[bool; N],
    x0: &SVector<Real, N>,
    u0: &SVector<Real, M>,
) -> Option<(SVector<Real, N>, SVector<Real, M>)> {
    let within = |x: &SVector<Real, N>, u: &SVector<Real, M>, r: &SVector<Real, N>| {
        let size = (a * x).abs() + (b * u).abs();
        let tol = 1e-9 * size.iter().fold(0.0, |m: Real, v| m.max(*v));
        r.iter().all(|v| v.abs() <= tol)
    };
    // At the point it starts from already (every redesign of a plant whose operating point does
    // not move with its parameters): nothing to solve.
    if within(x0, u0, &f(x0, u0)) {
        return Some((*x0, *u0));
    }
    trim_newton::<N, M, S>(f, a, b, free, (x0, u0), within)
}

/// The chord Newton iteration of [`trim`], in a frame of its own: a redesign whose operating
/// point does not move returns before it, without its matrices on the stack.
#[inline(never)]
fn trim_newton<const N: usize, const M: usize, const S: usize>(
    f: impl Fn(&SVector<Real, N>, &SVector<Real, M>) -> SVector<Real, N>,
    a: &SMatrix<Real, N, N>,
    b: &SMatrix<Real, N, M>,
    free: &[bool; N],
    start: (&SVector<Real, N>, &SVector<Real, M>),
    within: impl Fn(&SVector<Real, N>, &SVector<Real, M>, &SVector<Real, N>) -> bool,
) -> Option<(SVector<Real, N>, SVector<Real, M>)> {
    let (x0, u0) = start;
    // The unknowns in order, (whether a state, index): the free states, then the inputs.
    let mut unknowns = [(false, 0usize); S];
    let mut k = 0;
    let free_states = free
        .iter()
        .enumerate()
        .filter(|(_, &f)| f)
        .map(|(j, _)| (true, j));
    for c in free_states.chain((0..M).map(|j| (false, j))) {
        *unknowns.get_mut(k)? = c;
        k += 1;
    }
    let unknowns = unknowns.get(..k)?;
    let entry = |(state, j): (bool, usize), i: usize| -> Real {
        let e = if state { a.get((i, j)) } else { b.get((i, j)) };
        e.copied().unwrap_or(0.0)
    };
    let mut scale = [0.0; S];
    for (c, s) in unknowns.iter().zip(scale.iter_mut()) {
        let n = (0..N).fold(0.0, |m: Real, i| m.max(entry(*c, i).abs()));
        if !(n > 0.0 && n.is_finite()) {
            return None;
        }
        *s = 1.0 / n;
    }
    let jac = Mat::<S>::from_fn(N, k, |i, c| match (unknowns.get(c), scale.get(c)) {
        (Some(&u), Some(&s)) => entry(u, i) * s,
        _ => 0.0,
    })
    .ok()?;
    let normal = jac.transpose().mul(&jac).ok()?;
    let (mut x, mut u) = (*x0, *u0);
    for _ in 0..8 {
        let r = f(&x, &u);
        if !r.iter().all(|v| v.is_finite()) {
            return None;
        }
        if within(&x, &u, &r) {
            return Some((x, u));
        }
        let r = Mat::<S>::from_fn(N, 1, |i, _| r.get(i).copied().unwrap_or(0.0)).ok()?;
        let z = normal.solve(&jac.transpose().mul(&r).ok()?).ok()?;
        for (c, (&(state, j), s)) in unknowns.iter().zip(scale.iter()).enumerate() {
            let d = z.at(c, 0) * s;
            let slot = if state { x.get_mut(j) } else { u.get_mut(j) };
            if let Some(v) = slot {
                *v -= d;
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pendulum held at q = 0.5 by u = m g l sin q: from the nominal mass's input, the trim
    /// finds another mass's, given B at that mass as a redesign gives B(φ̂) (one Newton step:
    /// f is affine in u).
    #[test]
    fn the_trim_finds_the_holding_torque_of_another_mass() {
        let (l, g, q) = (0.5, 9.81, 0.5);
        let f = |m: Real| {
            move |x: &SVector<Real, 2>, u: &SVector<Real, 1>| {
                SVector::<Real, 2>::new(x[1], (u[0] - m * g * l * libm::sin(x[0])) / (m * l * l))
            }
        };
        let a = SMatrix::<Real, 2, 2>::new(0.0, 1.0, -g * libm::cos(q) / l, 0.0);
        let x0 = SVector::<Real, 2>::new(q, 0.0);
        let u0 = SVector::<Real, 1>::new(g * l * libm::sin(q));
        for m in [1.0, 1.3, 0.4] {
            let b = SMatrix::<Real, 2, 1>::new(0.0, 1.0 / (m * l * l));
            let (x, u) = trim::<2, 1, 4>(f(m), &a, &b, &[false; 2], &x0, &u0).expect("trims");
            assert_eq!(x, x0);
            let want = m * g * l * libm::sin(q);
            assert!(
                (u[0] - want).abs() < 1e-9 * want,
                "m = {m}: {} vs {want}",
                u[0]
            );
        }
    }

    /// A motor at ω = 20 rad/s: the trim solves the current i = bω/K (a free state) and the
    /// voltage v = R i + K ω.
    #[test]
    fn the_trim_solves_free_states_with_the_inputs() {
        let (r, l, k, j, b) = (1.0, 0.5, 0.5, 0.01, 0.1);
        let a = SMatrix::<Real, 2, 2>::new(-r / l, -k / l, k / j, -b / j);
        let bm = SMatrix::<Real, 2, 1>::new(1.0 / l, 0.0);
        let f = |x: &SVector<Real, 2>, u: &SVector<Real, 1>| a * x + bm * u;
        let x0 = SVector::<Real, 2>::new(0.0, 20.0);
        let u0 = SVector::<Real, 1>::new(0.0);
        let (x, u) = trim::<2, 1, 4>(f, &a, &bm, &[true, false], &x0, &u0).expect("trims");
        let i = b * 20.0 / k;
        assert!((x[0] - i).abs() < 1e-9 && x[1] == 20.0, "{x:?}");
        assert!((u[0] - (r * i + k * 20.0)).abs() < 1e-9, "{u:?}");
        // Nothing free and an input that cannot reach the residual: no operating point.
        let unreachable = SMatrix::<Real, 2, 1>::zeros();
        assert!(trim::<2, 1, 4>(f, &a, &unreachable, &[false; 2], &x0, &u0).is_none());
    }
}
