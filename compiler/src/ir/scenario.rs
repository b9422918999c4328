//! Scenarios: the signals, schedules, noise and disturbances of a simulated run, as checked.

use super::ControllerId;
use crate::diag::Span;

/// A scalar signal of time.
#[derive(Clone, Debug, PartialEq)]
pub enum Signal {
    /// The output at the controller's operating point, y_eq (a reference the scenario does not
    /// give: regulate to the operating point).
    Operating,
    /// A constant.
    Constant(f64),
    /// `before` until `at`, then `after`.
    Step {
        /// Value before.
        before: f64,
        /// Value after.
        after: f64,
        /// Switch time, s.
        at: f64,
    },
    /// A square wave starting at `low`.
    Square {
        /// First level.
        low: f64,
        /// Second level.
        high: f64,
        /// Period, s.
        period: f64,
    },
    /// A sine `amplitude·sin(2π·frequency·t)`.
    Sine {
        /// Amplitude.
        amplitude: f64,
        /// Frequency, Hz.
        frequency: f64,
    },
    /// Zero-mean Gaussian noise drawn every sample.
    Noise {
        /// Standard deviation.
        sigma: f64,
    },
}

/// How a scheduled change acts on a parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChangeOp {
    /// `=`
    Set,
    /// `*=`
    Scale,
    /// `+=`
    Add,
}

/// `at T set p op v`.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamChange {
    /// When, s.
    pub time: f64,
    /// Which parameter of the true plant.
    pub param: usize,
    /// How.
    pub op: ChangeOp,
    /// By what.
    pub value: f64,
}

/// A rectangular pulse on an input.
#[derive(Clone, Debug, PartialEq)]
pub struct Pulse {
    /// Which input.
    pub input: usize,
    /// Amplitude.
    pub value: f64,
    /// Start, s.
    pub from: f64,
    /// Length, s.
    pub duration: f64,
}

/// A force pulse at a point of a chain link.
#[derive(Clone, Debug, PartialEq)]
pub struct Pull {
    /// Which link.
    pub link: usize,
    /// Point in the link frame, m.
    pub point: [f64; 3],
    /// Force in the base frame, N.
    pub force: [f64; 3],
    /// Start, s.
    pub from: f64,
    /// Length, s.
    pub duration: f64,
}

/// Measurement and actuation noise (a missing per-channel entry is 0).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Noise {
    /// Input noise standard deviation per input, on the model input u.
    pub input: Vec<f64>,
    /// Noise standard deviation on the physical actuator command (the plant's `actuator` map,
    /// e.g. the motor voltage of (5.13)), in that command's units.
    pub actuator: f64,
    /// Output noise standard deviation per output.
    pub output: Vec<f64>,
    /// Seed of the generator.
    pub seed: u64,
}

/// `stop when |STATE| > VALUE`: the user's envelope; the run ends at the first sample outside.
#[derive(Clone, Debug, PartialEq)]
pub struct Stop {
    /// The plant state compared.
    pub state: usize,
    /// Whether its magnitude is compared.
    pub abs: bool,
    /// `>` (else `<`).
    pub above: bool,
    /// The bound, SI.
    pub value: f64,
    /// The statement as written, for the message.
    pub text: String,
}

/// A named analysis window.
#[derive(Clone, Debug, PartialEq)]
pub struct Window {
    /// Its name.
    pub name: String,
    /// Start, s.
    pub from: f64,
    /// End, s.
    pub to: f64,
}

/// A scenario block.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Its name.
    pub name: String,
    /// The controllers it runs (compared when several).
    pub controllers: Vec<ControllerId>,
    /// Run length, s.
    pub duration: f64,
    /// True plant parameter values at t = 0.
    pub params: Vec<f64>,
    /// The reference for each output.
    pub references: Vec<Signal>,
    /// Scheduled changes of the true plant, sorted by time.
    pub changes: Vec<ParamChange>,
    /// Noise.
    pub noise: Noise,
    /// Additive input disturbances per input.
    pub disturbances: Vec<(usize, Signal)>,
    /// Input pulses.
    pub pulses: Vec<Pulse>,
    /// Force pulls on chain links.
    pub pulls: Vec<Pull>,
    /// Redesign is enabled from this time (default 0).
    pub adapt_from: f64,
    /// Initial true state.
    pub initial: Vec<f64>,
    /// Which entries of `initial` the scenario gives; the others are the plant's equilibrium at
    /// the scenario's parameters (a state the trim solves for takes its solved value).
    pub initial_given: Vec<bool>,
    /// Analysis windows.
    pub windows: Vec<Window>,
    /// Coulomb friction torque per state-coordinate (index, value).
    pub friction: Vec<(usize, f64)>,
    /// Backlash width per coordinate (index, value).
    pub backlash: Vec<(usize, f64)>,
    /// `stop when` conditions: the run of a controller ends at the first that holds.
    pub stops: Vec<Stop>,
    /// The declaration.
    pub span: Span,
}
