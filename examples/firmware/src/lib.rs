//! How a generated controller goes into firmware: the §5.4 SMH/EKF controller of
//! `models/rotpen.icm` (crate `icc-gen-rotpen`) called from a timer interrupt on a board that
//! reads the SRV02's two quadrature encoders and drives its motor through an H-bridge — a PWM
//! duty cycle for |V| and a direction pin for its sign (embedded-hal 1.0 traits).
//!
//! One call of [`Firmware::on_tick`] per sample period (1 ms): encoder counts → angles
//! (y = [θ, α]) → the controller's `step` → torque u → the plant's actuator map at the estimated
//! state, `V = R_m·u/(η_g η_m K_g k_t) + K_g k_m θ̇` (5.13), limited to ±10 V → duty and direction.
//! No heap, no floating-point formatting, no panics: a non-finite command or a peripheral error
//! puts out 0 V and says so in the returned [`Tick`].
//!
//! The board part is generic: anything implementing [`Encoder`], [`SetDutyCycle`] and
//! [`OutputPin`] (an STM32 timer in encoder mode and a timer PWM channel, say). This crate builds
//! for the host as a `#![no_std]` library; `tests/closed_loop.rs` runs it against the simulated
//! pendulum through mock peripherals.
#![no_std]
#![deny(missing_docs)]

pub mod link;

use embedded_hal::digital::OutputPin;
use embedded_hal::pwm::SetDutyCycle;
use icc_gen_rotpen as g;

/// A quadrature encoder's signed count (embedded-hal 1.0 has no encoder trait; on most MCUs
/// this is a timer's counter register in encoder mode, extended to 32 bits).
pub trait Encoder {
    /// The count since power-up.
    fn count(&mut self) -> i32;
}

/// The board's peripherals.
pub struct Board<Eb, Ep, Pwm, Dir> {
    /// Encoder on the base (θ).
    pub base: Eb,
    /// Encoder on the pendulum (α).
    pub pendulum: Ep,
    /// The H-bridge's PWM: duty = |V| / supply.
    pub pwm: Pwm,
    /// The H-bridge's direction: high for V ≥ 0.
    pub direction: Dir,
}

/// Calibration of the board.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Calibration {
    /// Radians per encoder count (SRV02 and ROTPEN: 2π / 4096).
    pub rad_per_count: f64,
    /// α when the pendulum encoder reads 0 (it is zeroed hanging down: −π, so that α = 0 is
    /// upright).
    pub alpha_at_zero: f64,
    /// The H-bridge's supply, V (full duty).
    pub supply: f64,
}

impl Calibration {
    /// The Quanser SRV02 + ROTPEN with a 12 V bridge.
    pub const SRV02: Calibration = Calibration {
        rad_per_count: core::f64::consts::TAU / 4096.0,
        alpha_at_zero: -core::f64::consts::PI,
        supply: 12.0,
    };
}

/// What one tick did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tick {
    /// Time of the sample, s.
    pub t: f64,
    /// The voltage put out.
    pub volts: f64,
    /// Whether this sample was an intermittent-control event.
    pub event: bool,
    /// Why 0 V went out instead of the controller's command, if it did.
    pub fault: Option<Fault>,
}

/// Why the safe output (0 V) was applied.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fault {
    /// The controller's command was NaN or infinite.
    NonFinite,
    /// Setting the PWM or the direction pin failed.
    Peripheral,
}

/// The controller in firmware.
pub struct Firmware<Eb, Ep, Pwm, Dir> {
    /// The peripherals.
    pub board: Board<Eb, Ep, Pwm, Dir>,
    /// The calibration.
    pub calibration: Calibration,
    /// The generated controller.
    pub controller: g::rt_smh_ekf::Controller,
    /// The reference for [θ, α] at time t.
    pub reference: fn(f64) -> [f64; 2],
    k: u64,
}

impl<Eb, Ep, Pwm, Dir> Firmware<Eb, Ep, Pwm, Dir>
where
    Eb: Encoder,
    Ep: Encoder,
    Pwm: SetDutyCycle,
    Dir: OutputPin,
{
    /// Designs the controller (once, at start-up: LQR, hold and predictor) and puts out 0 V.
    pub fn new(
        board: Board<Eb, Ep, Pwm, Dir>,
        calibration: Calibration,
        reference: fn(f64) -> [f64; 2],
    ) -> ic_runtime::Result<Self> {
        let mut fw = Firmware {
            board,
            calibration,
            controller: g::rt_smh_ekf::new()?,
            reference,
            k: 0,
        };
        let _ = fw.put_out(0.0);
        Ok(fw)
    }

    /// The measured angles [θ, α], rad.
    pub fn angles(&mut self) -> [f64; 2] {
        let c = self.calibration;
        [
            f64::from(self.board.base.count()) * c.rad_per_count,
            f64::from(self.board.pendulum.count()) * c.rad_per_count + c.alpha_at_zero,
        ]
    }

    /// Call from the timer interrupt once every `g::rt_smh_ekf::SAMPLE` seconds.
    pub fn on_tick(&mut self) -> Tick {
        let t = self.k as f64 * g::rt_smh_ekf::SAMPLE;
        self.k += 1;
        let y = self.angles();
        let w = (self.reference)(t);
        let report =
            self.controller
                .step(t, &nalgebra::SVector::from(y), &nalgebra::SVector::from(w));
        let u: [f64; 1] = report.output.u.into();
        // The actuator map at the estimated state (its θ̇ is the back-EMF term).
        let x = &self.controller.filter.x;
        let xh = [x[0], x[1], x[2], x[3]];
        let v = g::actuator(&xh, &u, &g::rt_smh_ekf::DESIGN_PARAMS)[0];
        let (lo, hi) = g::ACTUATOR_LIMIT;
        let (volts, mut fault) = if v.is_finite() {
            (v.clamp(lo, hi), None)
        } else {
            (0.0, Some(Fault::NonFinite))
        };
        let volts = match self.put_out(volts) {
            Ok(()) => volts,
            Err(()) => {
                fault = Some(Fault::Peripheral);
                let _ = self.put_out(0.0);
                0.0
            }
        };
        Tick {
            t,
            volts,
            event: report.output.event,
            fault,
        }
    }

    /// Sets direction and duty for `volts`.
    fn put_out(&mut self, volts: f64) -> Result<(), ()> {
        let max = self.board.pwm.max_duty_cycle();
        let fraction = (volts.abs() / self.calibration.supply).clamp(0.0, 1.0);
        let duty = (fraction * f64::from(max) + 0.5) as u16;
        let pin = if volts >= 0.0 {
            self.board.direction.set_high()
        } else {
            self.board.direction.set_low()
        };
        pin.map_err(|_| ())?;
        self.board.pwm.set_duty_cycle(duty.min(max)).map_err(|_| ())
    }
}
