//! The simulated rig: the nonlinear plant integrated with RK4 sub-steps between samples, a
//! zero-order hold on the command, input and output noise from a seeded generator, input
//! saturation, and scheduled parameter changes. It is a [`Backend`], so any controller runs
//! against it exactly as against hardware. Deterministic: the same seed gives the same run.

use super::backend::Backend;
use super::Real;

/// SplitMix64 with Box–Muller Gaussians: small, fast and reproducible on every platform.
#[derive(Clone, Copy, Debug)]
pub struct Rng {
    state: u64,
    spare: Option<Real>,
}

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Rng {
        Rng {
            state: seed ^ 0x5DEE_CE66_D1CE_4E5B,
            spare: None,
        }
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> Real {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as Real / (1u64 << 53) as Real
    }

    /// Standard normal.
    pub fn gaussian(&mut self) -> Real {
        if let Some(v) = self.spare.take() {
            return v;
        }
        let u1 = self.uniform().max(Real::MIN_POSITIVE);
        let u2 = self.uniform();
        let r = super::math::sqrt(-2.0 * super::libm::log(u1));
        let (s, c) = (
            super::libm::sin(super::TAU * u2),
            super::libm::cos(super::TAU * u2),
        );
        self.spare = Some(r * s);
        r * c
    }
}

/// A simulated plant behind the [`Backend`] interface.
pub struct Rig<Pa, F, H, S, const N: usize, const M: usize, const P: usize>
where
    F: Fn(&[Real; N], &[Real; M], &Pa) -> [Real; N],
    H: Fn(&[Real; N], &[Real; M], &Pa) -> [Real; P],
    S: FnMut(Real, &mut Pa),
{
    /// ẋ = f(x, u, φ) of the true plant.
    pub f: F,
    /// y = h(x, u, φ).
    pub h: H,
    /// Applies scheduled parameter changes at time t.
    pub schedule: S,
    /// True parameters.
    pub params: Pa,
    /// True state.
    pub x: [Real; N],
    /// Command being held (after noise and saturation).
    pub u: [Real; M],
    /// Time of the current sample, s.
    pub t: Real,
    /// Sample period, s.
    pub sample: Real,
    /// RK4 sub-steps per sample.
    pub substeps: usize,
    /// End time, s.
    pub end: Real,
    /// Input noise standard deviation per input.
    pub input_noise: [Real; M],
    /// Output noise standard deviation per output.
    pub output_noise: [Real; P],
    /// Input saturation per channel.
    pub limits: [(Real, Real); M],
    /// The noise generator.
    pub rng: Rng,
    /// The last measurement handed out.
    pub last_y: [Real; P],
    started: bool,
}

impl<Pa, F, H, S, const N: usize, const M: usize, const P: usize> Rig<Pa, F, H, S, N, M, P>
where
    F: Fn(&[Real; N], &[Real; M], &Pa) -> [Real; N],
    H: Fn(&[Real; N], &[Real; M], &Pa) -> [Real; P],
    S: FnMut(Real, &mut Pa),
{
    /// A rig at state `x0`, running until `end`, without noise or limits.
    pub fn new(
        f: F,
        h: H,
        schedule: S,
        params: Pa,
        x0: [Real; N],
        sample: Real,
        end: Real,
    ) -> Self {
        Rig {
            f,
            h,
            schedule,
            params,
            x: x0,
            u: [0.0; M],
            t: 0.0,
            sample,
            substeps: 10,
            end,
            input_noise: [0.0; M],
            output_noise: [0.0; P],
            limits: [(Real::NEG_INFINITY, Real::INFINITY); M],
            rng: Rng::new(0),
            last_y: [0.0; P],
            started: false,
        }
    }

    fn integrate(&mut self) {
        let dt = self.sample / self.substeps.max(1) as Real;
        let add = |a: &[Real; N], b: &[Real; N], k: Real| -> [Real; N] {
            core::array::from_fn(|i| a[i] + k * b[i])
        };
        for _ in 0..self.substeps.max(1) {
            let x = self.x;
            let k1 = (self.f)(&x, &self.u, &self.params);
            let k2 = (self.f)(&add(&x, &k1, dt / 2.0), &self.u, &self.params);
            let k3 = (self.f)(&add(&x, &k2, dt / 2.0), &self.u, &self.params);
            let k4 = (self.f)(&add(&x, &k3, dt), &self.u, &self.params);
            self.x = core::array::from_fn(|i| {
                x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            });
        }
    }
}

impl<Pa, F, H, S, const N: usize, const M: usize, const P: usize> Backend<M, P>
    for Rig<Pa, F, H, S, N, M, P>
where
    F: Fn(&[Real; N], &[Real; M], &Pa) -> [Real; N],
    H: Fn(&[Real; N], &[Real; M], &Pa) -> [Real; P],
    S: FnMut(Real, &mut Pa),
{
    fn tick(&mut self) -> Option<Real> {
        if self.started {
            self.integrate();
            self.t += self.sample;
        }
        self.started = true;
        (self.schedule)(self.t, &mut self.params);
        (self.t < self.end - 0.5 * self.sample).then_some(self.t)
    }

    fn read(&mut self) -> [Real; P] {
        let y = (self.h)(&self.x, &self.u, &self.params);
        // A draw only for a noisy channel: the generator's sequence depends on which are.
        self.last_y = core::array::from_fn(|i| {
            let sigma = self.output_noise[i];
            y[i] + if sigma > 0.0 {
                sigma * self.rng.gaussian()
            } else {
                0.0
            }
        });
        self.last_y
    }

    fn write(&mut self, u: &[Real; M]) {
        self.u = core::array::from_fn(|j| {
            let sigma = self.input_noise[j];
            let v = u[j]
                + if sigma > 0.0 {
                    sigma * self.rng.gaussian()
                } else {
                    0.0
                };
            let (lo, hi) = self.limits[j];
            // A non-finite command is not applied: the rig holds the previous one.
            if v.is_finite() {
                v.clamp(lo, hi)
            } else {
                self.u[j]
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_has_unit_variance_and_is_reproducible() {
        let (mut a, mut b) = (Rng::new(7), Rng::new(7));
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let v = a.gaussian();
            assert_eq!(v, b.gaussian());
            s += v;
            s2 += v * v;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(
            mean.abs() < 0.01 && (var - 1.0).abs() < 0.01,
            "mean {mean}, var {var}"
        );
    }

    #[test]
    fn noise_is_per_channel() {
        // A plant at rest with two outputs, noise only on the second: the first reads the state
        // exactly, the second scatters with the given σ.
        let mut rig: Rig<(), _, _, _, 1, 1, 2> = Rig::new(
            |_x: &[f64; 1], _u: &[f64; 1], _: &()| [0.0],
            |x, _, _| [x[0], 2.0 * x[0]],
            |_, _| {},
            (),
            [0.5],
            1e-3,
            1e9,
        );
        rig.output_noise = [0.0, 0.25];
        let n = 50_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let y = rig.read();
            assert_eq!(y[0], 0.5);
            let e = y[1] - 1.0;
            s += e;
            s2 += e * e;
        }
        let sd = (s2 / n as f64 - (s / n as f64).powi(2)).sqrt();
        assert!((sd - 0.25).abs() < 0.005, "σ = {sd}");
    }

    #[test]
    fn rk4_substeps_follow_a_harmonic_oscillator() {
        // ẍ = −ω²x: x(t) = cos ωt exactly.
        let w = 3.0;
        let mut rig: Rig<f64, _, _, _, 2, 1, 1> = Rig::new(
            |x: &[f64; 2], _u: &[f64; 1], w: &f64| [x[1], -w * w * x[0]],
            |x, _, _| [x[0]],
            |_, _| {},
            w,
            [1.0, 0.0],
            0.01,
            10.0,
        );
        while rig.tick().is_some() {
            let y = rig.read();
            assert!((y[0] - libm::cos(w * rig.t)).abs() < 1e-9, "t = {}", rig.t);
            rig.write(&[0.0]);
        }
        // The final tick integrates the last sample's interval and stops at the end time.
        assert!((rig.t - 10.0).abs() < 1e-9 && (rig.x[0] - libm::cos(w * 10.0)).abs() < 1e-9);
    }

    #[test]
    fn saturation_schedule_and_bad_commands() {
        let mut rig: Rig<f64, _, _, _, 1, 1, 1> = Rig::new(
            |_x: &[f64; 1], u: &[f64; 1], k: &f64| [*k * u[0]],
            |x, _, _| [x[0]],
            |t, k: &mut f64| {
                if t >= 0.5 {
                    *k = 2.0
                }
            },
            1.0,
            [0.0],
            0.1,
            1.0,
        );
        rig.limits = [(-1.0, 1.0)];
        let mut times = 0;
        while rig.tick().is_some() {
            rig.write(&[if times == 3 { f64::NAN } else { 5.0 }]);
            assert_eq!(
                rig.u[0], 1.0,
                "saturated, and a NaN command keeps the previous one"
            );
            times += 1;
        }
        assert_eq!(times, 10);
        // ẋ = k·1 over ten 0.1 s intervals: five at k = 1, then the change at 0.5 s, five at k = 2.
        assert!((rig.x[0] - (0.5 + 2.0 * 0.5)).abs() < 1e-9, "{}", rig.x[0]);
    }
}
