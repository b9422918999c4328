//! The firmware shape against the simulated pendulum: mock encoders (4096 counts/rev) read the
//! true plant, a mock PWM (1000 steps) and direction pin drive it through the true actuator map,
//! and the plant is integrated with RK4 between timer interrupts.

use std::cell::RefCell;
use std::convert::Infallible;
use std::rc::Rc;

use embedded_hal::digital::{ErrorType as PinErrorType, OutputPin};
use embedded_hal::pwm::{ErrorKind, ErrorType as PwmErrorType, SetDutyCycle};
use firmware_example::{Board, Calibration, Encoder, Fault, Firmware};
use icc_gen_rotpen as g;

struct Plant {
    x: [f64; 4],
    duty: u16,
    forward: bool,
    pwm_fails: bool,
}

type Shared = Rc<RefCell<Plant>>;

struct Enc(Shared, usize);
impl Encoder for Enc {
    fn count(&mut self) -> i32 {
        let c = Calibration::SRV02;
        let angle = self.0.borrow().x[self.1];
        let zero = if self.1 == 1 { c.alpha_at_zero } else { 0.0 };
        ((angle - zero) / c.rad_per_count).floor() as i32
    }
}

struct Pwm(Shared);
impl PwmErrorType for Pwm {
    type Error = ErrorKind;
}
impl SetDutyCycle for Pwm {
    fn max_duty_cycle(&self) -> u16 {
        1000
    }
    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), ErrorKind> {
        let mut p = self.0.borrow_mut();
        if p.pwm_fails {
            return Err(ErrorKind::Other);
        }
        p.duty = duty;
        Ok(())
    }
}

struct Dir(Shared);
impl PinErrorType for Dir {
    type Error = Infallible;
}
impl OutputPin for Dir {
    fn set_low(&mut self) -> Result<(), Infallible> {
        self.0.borrow_mut().forward = false;
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Infallible> {
        self.0.borrow_mut().forward = true;
        Ok(())
    }
}

fn square(t: f64) -> [f64; 2] {
    let level = if ((t / 5.0) as u64).is_multiple_of(2) {
        -10.0
    } else {
        10.0
    };
    [f64::to_radians(level), 0.0]
}

/// One millisecond of the true plant under the bridge's output.
fn advance(plant: &Shared) {
    let p = g::Params::REALTIME;
    let mut s = plant.borrow_mut();
    let volts =
        f64::from(s.duty) / 1000.0 * Calibration::SRV02.supply * if s.forward { 1.0 } else { -1.0 };
    // The actuator map is affine in the torque: invert it at the true state.
    let v0 = g::actuator(&s.x, &[0.0], &p)[0];
    let v1 = g::actuator(&s.x, &[1.0], &p)[0];
    let u = [(volts - v0) / (v1 - v0)];
    let h = 1e-4;
    for _ in 0..10 {
        let x = s.x;
        let k1 = g::f(&x, &u, &p);
        let at = |k: &[f64; 4], c: f64| std::array::from_fn(|i| x[i] + c * k[i]);
        let k2 = g::f(&at(&k1, h / 2.0), &u, &p);
        let k3 = g::f(&at(&k2, h / 2.0), &u, &p);
        let k4 = g::f(&at(&k3, h), &u, &p);
        s.x = std::array::from_fn(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
    }
}

fn board(plant: &Shared) -> Board<Enc, Enc, Pwm, Dir> {
    Board {
        base: Enc(plant.clone(), 0),
        pendulum: Enc(plant.clone(), 1),
        pwm: Pwm(plant.clone()),
        direction: Dir(plant.clone()),
    }
}

#[test]
fn the_firmware_balances_the_pendulum_and_tracks_the_square_wave() {
    let plant: Shared = Rc::new(RefCell::new(Plant {
        x: [0.0, 3f64.to_radians(), 0.0, 0.0],
        duty: 0,
        forward: true,
        pwm_fails: false,
    }));
    let mut fw = Firmware::new(board(&plant), Calibration::SRV02, square).expect("designs");
    fw.controller.filter.x[1] = 3f64.to_radians();
    let (mut max_alpha, mut err2, mut n, mut events, mut max_volts) = (0.0f64, 0.0, 0, 0, 0.0f64);
    for _ in 0..20_000 {
        let tick = fw.on_tick();
        assert_eq!(tick.fault, None);
        events += usize::from(tick.event);
        max_volts = max_volts.max(tick.volts.abs());
        advance(&plant);
        let x = plant.borrow().x;
        max_alpha = max_alpha.max(x[1].abs());
        if tick.t > 1.0 {
            err2 += (x[0] - square(tick.t)[0]).powi(2);
            n += 1;
        }
    }
    let rms = (err2 / n as f64).sqrt();
    println!(
        "firmware: max |α| {:.2}°, rms θ error {rms:.4} rad, {events} events, max |V| {max_volts:.2}",
        max_alpha.to_degrees()
    );
    assert!(max_alpha < 10f64.to_radians(), "|α| reached {max_alpha}");
    // The ±10° steps every 5 s dominate: the base must follow them (zero tracking would
    // give an RMS error of 10° = 0.175 rad).
    assert!(rms < 0.12, "rms θ error {rms}");
    // Intermittent: events, but far fewer than samples (no noise here, so the trigger fires
    // mostly at the reference steps and the minimum interval bounds the rate).
    assert!((20..2_000).contains(&events), "{events} events");
    assert!(max_volts <= 10.0 + 1e-12);
}

#[test]
fn a_failing_bridge_or_a_non_finite_command_puts_out_zero_volts() {
    let plant: Shared = Rc::new(RefCell::new(Plant {
        x: [0.0, 0.05, 0.0, 0.0],
        duty: 0,
        forward: true,
        pwm_fails: false,
    }));
    let mut fw = Firmware::new(board(&plant), Calibration::SRV02, |_| [0.0, 0.0]).expect("designs");
    // The law emulates the loop's 3 ms delay: its first commands are the equilibrium's.
    for _ in 0..5 {
        assert_eq!(fw.on_tick().fault, None);
    }
    assert!(plant.borrow().duty > 0, "α = 0.05 rad asks for a push");
    plant.borrow_mut().pwm_fails = true;
    let tick = fw.on_tick();
    assert_eq!(tick.fault, Some(Fault::Peripheral));
    assert_eq!(tick.volts, 0.0);
    plant.borrow_mut().pwm_fails = false;
    // A corrupted estimate makes the command NaN: 0 V, reported, and the duty follows.
    fw.controller.filter.x[2] = f64::NAN;
    let tick = fw.on_tick();
    assert_eq!(tick.fault, Some(Fault::NonFinite));
    assert_eq!(tick.volts, 0.0);
    assert_eq!(plant.borrow().duty, 0);
}
