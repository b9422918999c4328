//! Run-time settings: what a built runner can change without regenerating code. One table
//! ([`ALL`]) names each setting, the quantity its values are, what it changes and whether
//! `icc sweep` may vary it; `icc sweep`, `icc run`/`serve-plant`, the runner and docs/cli.md all
//! read it. Values travel to the runner as `name=value,…` in [`ENV`], SI numbers only.

use std::fmt;
use std::sync::OnceLock;

/// The environment variable that carries the values to a runner.
pub const ENV: &str = "ICC_SIM_SET";

/// The kind of quantity a setting takes: the units a command-line value may carry.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quantity {
    /// A trigger threshold: in the unit of the first state the trigger compares, written in
    /// any unit of that state's dimension (`deg`, `mm`; SI: rad, m, …).
    Threshold,
    /// A time: `s`, `ms`, `us` (SI: s).
    Time,
    /// A rate: `rad/s`, `Hz`, `s^-1` (SI: 1/s).
    Rate,
    /// A whole number, no unit.
    Count,
    /// A probability in [0, 1], no unit.
    Probability,
    /// A plain number, no unit.
    Plain,
}

/// What a setting changes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    /// Controllers with an event trigger.
    Trigger,
    /// Intermittent controllers.
    Intermittent,
    /// Controllers with a tapping hold (redesigned at start).
    TappingHold,
    /// Controllers with a Kalman filter, EKF or UKF.
    Estimator,
    /// The simulated plant and its noise.
    Plant,
    /// A device link (`icc run`, `icc serve-plant`).
    Link,
}

/// One setting.
#[derive(Debug, PartialEq, Eq)]
pub struct Setting {
    /// Its name on the command line and in [`ENV`].
    pub name: &'static str,
    /// The quantity its values are.
    pub quantity: Quantity,
    /// What it is, for messages and docs.
    pub what: &'static str,
    /// What it changes.
    pub target: Target,
    /// Whether `icc sweep --vary` may vary it.
    pub sweep: bool,
}

/// The largest count a setting takes: every whole number up to it is exact in an `f64` (and
/// the model language refuses larger seeds the same way).
pub const MAX_COUNT: f64 = 9.0e15;

impl Setting {
    /// Whether `value` (SI) is one this setting can take: finite and non-negative; a count
    /// whole and at most [`MAX_COUNT`]; a probability at most 1. The message names the setting.
    pub fn admits(&self, value: f64) -> Result<(), String> {
        let why = if !value.is_finite() || value < 0.0 {
            "a finite, non-negative value"
        } else if self.quantity == Quantity::Count && (value.fract() != 0.0 || value > MAX_COUNT) {
            "a whole number at most 9e15"
        } else if self.quantity == Quantity::Probability && value > 1.0 {
            "a probability, at most 1"
        } else {
            return Ok(());
        };
        Err(format!(
            "{} ({}) = {value}: expected {why}",
            self.name, self.what
        ))
    }
}

const fn setting(
    name: &'static str,
    quantity: Quantity,
    target: Target,
    sweep: bool,
    what: &'static str,
) -> Setting {
    Setting {
        name,
        quantity,
        what,
        target,
        sweep,
    }
}

/// The trigger threshold q.
pub const Q: Setting = setting(
    "q",
    Quantity::Threshold,
    Target::Trigger,
    true,
    "trigger threshold q",
);
/// The minimum open-loop interval Δmin.
pub const MIN_INTERVAL: Setting = setting(
    "min_interval",
    Quantity::Time,
    Target::Intermittent,
    true,
    "minimum open-loop interval Δmin",
);
/// The tapping hold's Laguerre pole p.
pub const POLE: Setting = setting(
    "pole",
    Quantity::Rate,
    Target::TappingHold,
    true,
    "tapping-hold Laguerre pole p",
);
/// The tapping hold's horizon τ1.
pub const HORIZON: Setting = setting(
    "horizon",
    Quantity::Time,
    Target::TappingHold,
    true,
    "tapping-hold horizon τ1",
);
/// The noise seed.
pub const SEED: Setting = setting("seed", Quantity::Count, Target::Plant, true, "noise seed");
/// The input noise σ.
pub const INPUT_NOISE: Setting = setting(
    "input_noise",
    Quantity::Plain,
    Target::Plant,
    true,
    "input noise σ",
);
/// The actuator noise σ.
pub const ACTUATOR_NOISE: Setting = setting(
    "actuator_noise",
    Quantity::Plain,
    Target::Plant,
    true,
    "actuator noise σ",
);
/// The output noise σ.
pub const OUTPUT_NOISE: Setting = setting(
    "output_noise",
    Quantity::Plain,
    Target::Plant,
    true,
    "output noise σ",
);
/// A factor on the estimators' process noise Q.
pub const PROCESS_NOISE_SCALE: Setting = setting(
    "process_noise_scale",
    Quantity::Plain,
    Target::Estimator,
    true,
    "factor on the estimators' process noise Q",
);
/// Probability a frame is dropped.
pub const LOSS: Setting = setting(
    "loss",
    Quantity::Probability,
    Target::Link,
    false,
    "probability a frame is dropped",
);
/// Probability a frame has a bit flipped.
pub const CORRUPT: Setting = setting(
    "corrupt",
    Quantity::Probability,
    Target::Link,
    false,
    "probability a frame is corrupted",
);
/// Probability a frame is sent twice.
pub const DUPLICATE: Setting = setting(
    "duplicate",
    Quantity::Probability,
    Target::Link,
    false,
    "probability a frame is sent twice",
);
/// Probability a frame is overtaken by later ones.
pub const REORDER: Setting = setting(
    "reorder",
    Quantity::Probability,
    Target::Link,
    false,
    "probability a frame is reordered",
);
/// How long a reordered frame is held back.
pub const REORDER_LAG: Setting = setting(
    "reorder_lag",
    Quantity::Time,
    Target::Link,
    false,
    "how long a reordered frame is held back",
);
/// Extra latency on every frame.
pub const DELAY: Setting = setting(
    "delay",
    Quantity::Time,
    Target::Link,
    false,
    "extra latency on every frame",
);
/// When an outage starts.
pub const OUTAGE_AT: Setting = setting(
    "outage_at",
    Quantity::Time,
    Target::Link,
    false,
    "when a link outage starts",
);
/// How long an outage lasts.
pub const OUTAGE_FOR: Setting = setting(
    "outage_for",
    Quantity::Time,
    Target::Link,
    false,
    "how long a link outage lasts",
);
/// Data older than this is stale.
pub const WATCHDOG: Setting = setting(
    "watchdog",
    Quantity::Time,
    Target::Link,
    false,
    "age after which data is stale",
);
/// The seed of the fault generator.
pub const FAULT_SEED: Setting = setting(
    "fault_seed",
    Quantity::Count,
    Target::Link,
    false,
    "seed of the fault generator",
);
/// How long a plant server waits for its first command.
pub const WAIT: Setting = setting(
    "wait",
    Quantity::Time,
    Target::Link,
    false,
    "how long a served plant waits for a controller",
);
/// After stale data of this length, a controller restarts when the data returns.
pub const RESET_AFTER: Setting = setting(
    "reset_after",
    Quantity::Time,
    Target::Link,
    false,
    "stale time after which a controller restarts",
);

/// Every setting.
pub const ALL: [&Setting; 21] = [
    &Q,
    &MIN_INTERVAL,
    &POLE,
    &HORIZON,
    &SEED,
    &INPUT_NOISE,
    &ACTUATOR_NOISE,
    &OUTPUT_NOISE,
    &PROCESS_NOISE_SCALE,
    &LOSS,
    &CORRUPT,
    &DUPLICATE,
    &REORDER,
    &REORDER_LAG,
    &DELAY,
    &OUTAGE_AT,
    &OUTAGE_FOR,
    &WATCHDOG,
    &FAULT_SEED,
    &WAIT,
    &RESET_AFTER,
];

/// The setting called `name`.
pub fn find(name: &str) -> Option<&'static Setting> {
    ALL.iter().copied().find(|s| s.name == name)
}

/// Values of some settings, in SI units.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Values(Vec<(&'static Setting, f64)>);

impl Values {
    /// Parses `name=value,…` (empty: none). An unknown name, a value that is not a finite
    /// number, or a setting given twice is an error.
    pub fn parse(text: &str) -> Result<Values, String> {
        let mut values = Values::default();
        for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (name, value) = item
                .split_once('=')
                .ok_or_else(|| format!("setting `{item}`: say NAME=VALUE"))?;
            let setting = find(name.trim())
                .ok_or_else(|| format!("unknown setting `{}` in {ENV}", name.trim()))?;
            let v: f64 = value
                .trim()
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| format!("setting `{item}`: not a finite number"))?;
            values.set(setting, v)?;
        }
        Ok(values)
    }

    /// Sets `setting` to `value`; a setting set twice is an error.
    pub fn set(&mut self, setting: &'static Setting, value: f64) -> Result<(), String> {
        if self.get(setting).is_some() {
            return Err(format!("setting `{}` is given twice", setting.name));
        }
        setting.admits(value)?;
        self.0.push((setting, value));
        Ok(())
    }

    /// The value of `setting`, if set.
    pub fn get(&self, setting: &Setting) -> Option<f64> {
        self.0
            .iter()
            .find(|(s, _)| s.name == setting.name)
            .map(|&(_, v)| v)
    }

    /// Whether nothing is set.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

impl fmt::Display for Values {
    /// `name=value,…`, the form [`Values::parse`] reads (values exactly, in Rust's shortest
    /// round-trip form).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, (s, v)) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(",")?;
            }
            write!(f, "{}={v}", s.name)?;
        }
        Ok(())
    }
}

static CURRENT: OnceLock<Values> = OnceLock::new();

/// Reads this process's values from [`ENV`] once; malformed values are an error.
pub fn init() -> Result<(), String> {
    let text = std::env::var(ENV).unwrap_or_default();
    let values = Values::parse(&text).map_err(|e| format!("{ENV}: {e}"))?;
    let _ = CURRENT.set(values);
    Ok(())
}

/// This process's value of `setting` (see [`init`]; `None` before it).
pub fn get(setting: &Setting) -> Option<f64> {
    CURRENT.get().and_then(|v| v.get(setting))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_round_trip_and_refuse_duplicates_and_strangers() {
        let mut v = Values::default();
        v.set(&Q, 0.1 + 0.2).unwrap();
        v.set(&SEED, 7.0).unwrap();
        assert_eq!(Values::parse(&v.to_string()).unwrap(), v);
        assert_eq!(v.get(&Q), Some(0.1 + 0.2));
        assert!(v.set(&Q, 1.0).is_err());
        assert!(Values::parse("q=1,q=2").unwrap_err().contains("twice"));
        assert!(Values::parse("qq=1").unwrap_err().contains("unknown"));
        assert!(Values::parse("q=abc").is_err());
        assert!(Values::parse("q=inf").is_err());
        assert!(Values::parse("").unwrap().is_empty());
    }

    #[test]
    fn values_a_setting_cannot_take_are_refused() {
        for bad in [
            "seed=1.5",
            "seed=1e30",
            "seed=-1",
            "loss=1.5",
            "q=-0.1",
            "fault_seed=0.5",
        ] {
            assert!(Values::parse(bad).is_err(), "{bad}");
        }
        for good in ["seed=9e15", "loss=1", "loss=0", "q=0"] {
            assert!(Values::parse(good).is_ok(), "{good}");
        }
    }

    #[test]
    fn docs_cli_md_lists_every_setting_as_the_table_has_it() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/cli.md");
        let docs = std::fs::read_to_string(path).expect("docs/cli.md");
        let rows: Vec<&str> = docs.lines().filter(|l| l.starts_with("| `")).collect();
        for s in ALL {
            let row = rows
                .iter()
                .find(|r| r.starts_with(&format!("| `{}` |", s.name)))
                .unwrap_or_else(|| panic!("docs/cli.md has no row for `{}`", s.name));
            let sweep = if s.sweep { "| yes |" } else { "| no |" };
            assert!(row.ends_with(sweep), "`{}`: --vary column: {row}", s.name);
        }
    }

    #[test]
    fn every_name_is_unique() {
        for (i, a) in ALL.iter().enumerate() {
            assert!(ALL[i + 1..].iter().all(|b| b.name != a.name), "{}", a.name);
        }
    }
}
