//! How a controller's law runs: continuous, or intermittent with a hold and a trigger; each
//! answers for itself the questions later stages ask (exhaustive matches only).

use super::Trigger;

/// How the control law runs.
#[derive(Clone, Debug, PartialEq)]
pub enum Law {
    /// Continuous (every-sample) LQR with a predictor for the delay: CC.
    Continuous,
    /// Intermittent control with a hold and a trigger.
    Intermittent {
        /// The generalised hold.
        hold: Hold,
        /// The event trigger.
        trigger: Trigger,
    },
}

impl Law {
    /// The hold of an intermittent law (CC has none).
    pub fn hold(&self) -> Option<&Hold> {
        match self {
            Law::Continuous => None,
            Law::Intermittent { hold, .. } => Some(hold),
        }
    }

    /// The event trigger of an intermittent law (CC has none).
    pub fn trigger(&self) -> Option<&Trigger> {
        match self {
            Law::Continuous => None,
            Law::Intermittent { trigger, .. } => Some(trigger),
        }
    }

    /// Whether the law runs open loop between events (IC), as against every sample (CC).
    pub fn is_intermittent(&self) -> bool {
        match self {
            Law::Continuous => false,
            Law::Intermittent { .. } => true,
        }
    }
}

/// The generalised hold (3.30)–(3.31).
#[derive(Clone, Debug, PartialEq)]
pub enum Hold {
    /// System-matched hold (3.32)–(3.34).
    SystemMatched,
    /// Tapping hold with Laguerre basis (3.35)–(3.40).
    Tapping {
        /// Laguerre pole p.
        p: f64,
        /// Number of Laguerre functions per input.
        n: usize,
        /// Optimisation horizon τ1, s.
        horizon: f64,
        /// Which cost gives K_h.
        cost: HoldCost,
    },
}

impl Hold {
    /// Whether it is parameterised by taps (a tapping hold's `p`, `N` and horizon, which a
    /// sweep may vary), as opposed to the system-matched hold's free response.
    pub fn is_tapping(&self) -> bool {
        match self {
            Hold::SystemMatched => false,
            Hold::Tapping { .. } => true,
        }
    }

    /// The hold states n_h, for a plant with `inputs` inputs whose design system has
    /// `design_states` states: the system-matched hold holds those, a tapping hold N taps per
    /// input.
    pub fn states(&self, inputs: usize, design_states: usize) -> usize {
        match self {
            Hold::SystemMatched => design_states,
            Hold::Tapping { n, .. } => inputs * n,
        }
    }

    /// Whether its gain needs the Van Loan gramian: a tapping hold with the full cost (3.41).
    pub fn needs_gramian(&self) -> bool {
        match self {
            Hold::SystemMatched => false,
            Hold::Tapping { cost, .. } => match cost {
                HoldCost::Full => true,
                HoldCost::Terminal => false,
            },
        }
    }
}

/// The hold-gain cost.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HoldCost {
    /// Terminal cost only (3.42).
    Terminal,
    /// Terminal plus integral cost (3.41).
    Full,
}

/// What a `constrain` statement limits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LimitOn {
    /// Plant input i (hard).
    Input(usize),
    /// Plant state i.
    State(usize),
    /// Output i.
    Output(usize),
    /// The actuator's physical command (hard), by its map linearised at the operating point.
    Actuator,
}

/// One `constrain NAME in (LO, HI) [soft WEIGHT]`, in SI units, absolute.
#[derive(Clone, Debug, PartialEq)]
pub struct Limit {
    /// What it limits.
    pub on: LimitOn,
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
    /// The weight ρ of a soft limit (0: hard).
    pub soft: f64,
    /// The statement.
    pub span: crate::diag::Span,
}

/// A controller's limits and where they hold: at `points` grid points `stride` samples apart
/// after each event (every sample for a continuous law).
#[derive(Clone, Debug, PartialEq)]
pub struct Limits {
    /// The limits.
    pub limits: Vec<Limit>,
    /// Grid points after the event's.
    pub points: usize,
    /// Samples per grid step.
    pub stride: usize,
}
