//! `summary.json`: the metrics of one controller's trace, as one typed [`Summary`] that the
//! simulation and the rig run write and the sweep, the reports and the tests read.

use std::collections::BTreeMap;

use serde::{Deserialize, Deserializer, Serialize};

use super::trace::{Column, Trace};
use crate::ir::{ControllerId, Model, Scenario};
use crate::Failure;

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for x in v {
        s += x * x;
        n += 1;
    }
    if n == 0 {
        f64::NAN
    } else {
        (s / n as f64).sqrt()
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// A metric: a number, written as JSON `null` when it is not finite (JSON has no infinity: an
/// RMS that overflowed, a median of nothing) and read back from `null` as NaN.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Metric(pub f64);

impl<'de> Deserialize<'de> for Metric {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Metric(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN)))
    }
}

impl Metric {
    /// Whether the metric is a finite number.
    pub fn is_finite(self) -> bool {
        self.0.is_finite()
    }
}

/// A metric per name (an output, an estimated parameter), in name order.
pub type Metrics = BTreeMap<String, Metric>;

/// The summary of one controller's run: `summary.json` (docs/cli.md), an object per controller.
/// Its fields are in name order, as the file has them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The controller's step time (ns), from the trace's `compute_ns`.
    pub compute_ns_per_step: Spread,
    /// Σ u² h over the inputs.
    pub control_energy: Metric,
    /// The controller's name.
    pub controller: String,
    /// Per estimated parameter whose truth the trace knows: after the start and after each
    /// scheduled change, how long the estimate took to settle within 5 %.
    pub convergence: BTreeMap<String, Vec<Settling>>,
    /// How many events.
    pub events: usize,
    /// How the run failed, when the simulated plant went non-finite (`icc sim`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failed: Option<String>,
    /// The loop statistics of a rig run (`icc run`: `loop.json`).
    #[serde(default, rename = "loop", skip_serializing_if = "Option::is_none")]
    pub loop_stats: Option<serde_json::Value>,
    /// Per output, the largest |y − w| (infinite, so `null`, once it was NaN).
    pub max_abs_error: Metrics,
    /// Measurements the estimator rejected (status 1).
    pub measurements_rejected: usize,
    /// An output went non-finite, or a metric overflowed.
    pub non_finite: bool,
    /// The time between events, s.
    pub open_loop_interval: Intervals,
    /// What the event QP did, for a controller with limits.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub qp: Option<QpStats>,
    /// `icc sim`: simulated seconds per wall-clock second (`null` when too short to time);
    /// absent from a rig run's summary.
    #[serde(
        default,
        deserialize_with = "present",
        skip_serializing_if = "Option::is_none"
    )]
    pub realtime_factor: Option<Option<f64>>,
    /// Redesigns that failed (the previous design kept).
    pub redesign_failures: usize,
    /// Redesigns.
    pub redesigns: usize,
    /// Per output, the RMS of y − w over the run.
    pub rms: Metrics,
    /// Per estimated parameter whose truth the trace knows, the RMS of its estimation error.
    pub rms_param: Metrics,
    /// The scenario's name.
    pub scenario: String,
    /// Per output, the mean's shift (4.19) from the first window to the second.
    pub shift: Metrics,
    /// How the run stopped early, at a `stop when` of the scenario (`icc sim`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stopped: Option<String>,
    /// The scenario's windows by name.
    pub windows: BTreeMap<String, Window>,
}

/// The event QP of a controller with limits over a run (the trace's `qp` and `qp_iterations`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct QpStats {
    /// Samples where a hard limit admitted no plan (the input limits alone were kept).
    pub infeasible: usize,
    /// Solves that reached the iteration bound.
    pub iteration_limits: usize,
    /// The most iterations of a solve.
    pub iterations_max: usize,
    /// The median iterations of a solve.
    pub iterations_median: f64,
    /// Samples where the QP could not be built for the design in force.
    pub not_built: usize,
    /// QP solves (events whose law's plan violated a limit; every such sample of a continuous
    /// law).
    pub solves: usize,
}

/// A field that may be `null` when present: `Some(None)`, where a missing one is `None`.
fn present<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Option<f64>>, D::Error> {
    Option::<f64>::deserialize(d).map(Some)
}

/// The median and the largest of a series.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// The largest value.
    pub max: Metric,
    /// The median of the finite values.
    pub median: Metric,
}

/// The open-loop intervals: the time between consecutive events.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Intervals {
    /// The longest (`null` with fewer than two events).
    pub max: Metric,
    /// The median.
    pub median: Metric,
    /// The shortest.
    pub min: Metric,
}

/// An estimate's settling after the start or a change.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Settling {
    /// When the epoch began, s.
    pub change_at: f64,
    /// Seconds until the estimate came within 5 % and stayed for a second (`None`: never).
    pub within_5pct_after: Option<f64>,
}

/// One window's metrics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Window {
    /// Per output: the mean (4.18) and the mean and variance of |y − w| ((4.20), (4.21)).
    pub outputs: BTreeMap<String, OutputStats>,
    /// Per output, the RMS of y − w in the window.
    pub rms: Metrics,
    /// Per estimated parameter, the RMS of its estimation error in the window.
    pub rms_param: Metrics,
}

/// An output's steady-state measures over a window.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OutputStats {
    /// The mean of y (4.18).
    pub mean: Metric,
    /// The mean of |y − w| (4.20).
    pub mean_abs_error: Metric,
    /// The variance of |y − w| (4.21).
    pub var_abs_error: Metric,
}

impl Intervals {
    /// The intervals between consecutive `events` (times, s).
    fn between(events: &[f64]) -> Intervals {
        let intervals: Vec<f64> = events.windows(2).map(|w| w[1] - w[0]).collect();
        Intervals {
            max: Metric(intervals.iter().copied().fold(f64::NEG_INFINITY, f64::max)),
            min: Metric(intervals.iter().copied().fold(f64::INFINITY, f64::min)),
            median: Metric(median(intervals)),
        }
    }
}

impl Summary {
    /// A rig run's loop statistics (`null` for a simulation's summary), read by key.
    pub fn loop_json(&self) -> &serde_json::Value {
        self.loop_stats.as_ref().unwrap_or(&serde_json::Value::Null)
    }

    /// `summary.json`'s text: one summary, or an array of several.
    pub fn file_text(summaries: &[Summary]) -> String {
        let text = match summaries {
            [one] => serde_json::to_string_pretty(one),
            many => serde_json::to_string_pretty(many),
        };
        text.unwrap_or_default() + "\n"
    }
}

/// What the metrics are computed from, read from the trace once: the time, each output's
/// (name, y, reference) and each estimated parameter's (name, estimate, truth) where the trace
/// knows the truth (a simulation; a rig does not send it).
struct Series<'m> {
    t: Vec<f64>,
    outputs: Vec<(&'m String, Vec<f64>, Vec<f64>)>,
    params: Vec<(&'m String, Vec<f64>, Vec<f64>)>,
}

impl<'m> Series<'m> {
    /// The series of controller `c` of plant `p` from its trace.
    fn read(
        p: &'m crate::ir::Plant,
        c: &crate::ir::Controller,
        trace: &Trace,
    ) -> Result<Self, Failure> {
        Ok(Series {
            t: trace.get(Column::Time)?,
            outputs: p
                .outputs
                .iter()
                .enumerate()
                .map(|(i, o)| {
                    let (y, r) = trace.output(i)?;
                    Ok((o, y, r))
                })
                .collect::<Result<_, Failure>>()?,
            params: c
                .estimator
                .iter()
                .flat_map(|e| e.estimated.iter())
                .filter(|&&pi| trace.has(Column::ParamTruth(pi)))
                .map(|&pi| {
                    let est = trace.get(Column::ParamEstimate(pi))?;
                    let truth = trace.get(Column::ParamTruth(pi))?;
                    Ok((&p.params[pi].name, est, truth))
                })
                .collect::<Result<_, Failure>>()?,
        })
    }
}

impl Series<'_> {
    /// The rows with from ≤ t < to.
    fn within(&self, from: f64, to: f64) -> Vec<usize> {
        (0..self.t.len())
            .filter(|&i| self.t[i] >= from && self.t[i] < to)
            .collect()
    }

    /// Per output, the RMS of y − w over the rows `idx`.
    fn output_rms(&self, idx: &[usize]) -> Metrics {
        self.outputs
            .iter()
            .map(|(o, y, r)| {
                let e = rms(idx.iter().map(|&i| y[i] - r[i]));
                (o.to_string(), Metric(e))
            })
            .collect()
    }

    /// Per estimated parameter, the RMS of its estimation error over the rows `idx`.
    fn param_rms(&self, idx: &[usize]) -> Metrics {
        self.params
            .iter()
            .map(|(name, est, truth)| {
                let e = rms(idx.iter().map(|&i| truth[i] - est[i]));
                (name.to_string(), Metric(e))
            })
            .collect()
    }

    /// Per output over a window: the mean (4.18), and the mean and variance of |y − w| ((4.20),
    /// (4.21)), the thesis' steady-state measures for the TUlip experiments.
    fn output_stats(&self, idx: &[usize]) -> BTreeMap<String, OutputStats> {
        self.outputs
            .iter()
            .map(|(o, y, r)| {
                let m = idx.len() as f64;
                let mean = idx.iter().map(|&i| y[i]).sum::<f64>() / m;
                let e: Vec<f64> = idx.iter().map(|&i| (y[i] - r[i]).abs()).collect();
                let e_w = e.iter().sum::<f64>() / m;
                let var = e.iter().map(|v| (v - e_w) * (v - e_w)).sum::<f64>() / (m - 1.0);
                let stats = OutputStats {
                    mean: Metric(mean),
                    mean_abs_error: Metric(e_w),
                    var_abs_error: Metric(var),
                };
                (o.to_string(), stats)
            })
            .collect()
    }

    /// The scenario's windows, each with its RMS errors and output statistics.
    fn windows(&self, sc: &Scenario) -> BTreeMap<String, Window> {
        sc.windows
            .iter()
            .map(|w| {
                let idx = self.within(w.from, w.to);
                let window = Window {
                    outputs: self.output_stats(&idx),
                    rms: self.output_rms(&idx),
                    rms_param: self.param_rms(&idx),
                };
                (w.name.clone(), window)
            })
            .collect()
    }

    /// Per output, the largest |y − w| (infinite once it was NaN).
    fn max_abs_error(&self) -> Metrics {
        self.outputs
            .iter()
            .map(|(o, y, r)| {
                let m = y
                    .iter()
                    .zip(r)
                    .map(|(a, b)| (a - b).abs())
                    .fold(
                        0.0f64,
                        |m, e| if e.is_nan() { f64::INFINITY } else { m.max(e) },
                    );
                (o.to_string(), Metric(m))
            })
            .collect()
    }

    /// After the start and after each scheduled change: how long each estimate takes to come
    /// within 5 % of the true value and stay there for a second (or until the next change).
    fn convergence(&self, sc: &Scenario) -> BTreeMap<String, Vec<Settling>> {
        let t = &self.t;
        let mut epochs: Vec<f64> = std::iter::once(0.0)
            .chain(sc.changes.iter().map(|ch| ch.time))
            .collect();
        epochs.sort_by(f64::total_cmp);
        epochs.dedup();
        self.params
            .iter()
            .map(|(name, est, truth)| {
                let list: Vec<Settling> = epochs
                    .iter()
                    .enumerate()
                    .map(|(k, &from)| {
                        let until = epochs.get(k + 1).copied().unwrap_or(f64::INFINITY);
                        let close = |i: usize| (est[i] - truth[i]).abs() <= 0.05 * truth[i].abs();
                        let idx = self.within(from, until);
                        let settled = idx.iter().position(|&i| {
                            let hold_to = (t[i] + 1.0).min(until);
                            idx.iter()
                                .filter(|&&j| t[j] >= t[i] && t[j] < hold_to)
                                .all(|&j| close(j))
                        });
                        Settling {
                            change_at: from,
                            within_5pct_after: settled.map(|s| t[idx[s]] - from),
                        }
                    })
                    .collect();
                (name.to_string(), list)
            })
            .collect()
    }
}

/// The joint-angle shift (4.19) of each output from the first window to the second.
fn shift(outputs: &[String], sc: &Scenario, windows: &BTreeMap<String, Window>) -> Metrics {
    match sc.windows.as_slice() {
        [a, b, ..] => outputs
            .iter()
            .map(|o| {
                let m = |w: &str| {
                    windows
                        .get(w)
                        .and_then(|w| w.outputs.get(o))
                        .map_or(f64::NAN, |s| s.mean.0)
                };
                (o.clone(), Metric(m(&b.name) - m(&a.name)))
            })
            .collect(),
        _ => Metrics::new(),
    }
}

/// Σ u² h over the inputs: the control energy.
fn control_energy(trace: &Trace, inputs: usize, h: f64) -> Result<f64, Failure> {
    let mut energy = 0.0;
    for j in 0..inputs {
        energy += trace
            .get(Column::Input(j))?
            .iter()
            .map(|v| v * v * h)
            .sum::<f64>();
    }
    Ok(energy)
}

/// The summary of one controller's trace, read against its [`super::trace::Schema`] (the
/// `summary.json` contract of docs/cli.md).
pub fn summarize(
    model: &Model,
    sc: &Scenario,
    ci: ControllerId,
    trace: &Trace,
) -> Result<Summary, Failure> {
    let c = &model.controllers[ci];
    let p = model.plant_of(c);
    let series = Series::read(p, c, trace)?;
    let t = &series.t;
    let all: Vec<usize> = (0..t.len()).collect();
    let windows = series.windows(sc);
    let shift = shift(&p.outputs, sc, &windows);
    let events = trace.get(Column::Event)?;
    let event_times: Vec<f64> = (0..t.len())
        .filter(|&i| events[i] > 0.5)
        .map(|i| t[i])
        .collect();
    let energy = control_energy(trace, p.inputs.len(), c.sample)?;
    let ns = trace.get(Column::ComputeNs)?;
    let count = |column| -> Result<usize, Failure> {
        Ok(trace.get(column)?.iter().filter(|&&v| v > 0.5).count())
    };
    let non_finite = t.is_empty()
        || series
            .outputs
            .iter()
            .any(|(_, y, _)| y.iter().any(|v| !v.is_finite()));
    let mut summary = Summary {
        compute_ns_per_step: Spread {
            max: Metric(ns.iter().copied().fold(0.0, f64::max)),
            median: Metric(median(ns)),
        },
        control_energy: Metric(energy),
        controller: c.name.clone(),
        convergence: series.convergence(sc),
        events: event_times.len(),
        failed: None,
        loop_stats: None,
        max_abs_error: series.max_abs_error(),
        measurements_rejected: trace
            .get(Column::EstimatorStatus)?
            .iter()
            .filter(|&&v| v == 1.0)
            .count(),
        non_finite,
        open_loop_interval: Intervals::between(&event_times),
        qp: qp_stats(c, trace)?,
        realtime_factor: None,
        redesign_failures: count(Column::RedesignFailed)?,
        redesigns: count(Column::Redesign)?,
        rms: series.output_rms(&all),
        rms_param: series.param_rms(&all),
        scenario: sc.name.clone(),
        shift,
        stopped: None,
        windows,
    };
    mark_overflow(&mut summary);
    Ok(summary)
}

/// The QP statistics of a controller with limits, from its trace.
fn qp_stats(c: &crate::ir::Controller, trace: &Trace) -> Result<Option<QpStats>, Failure> {
    if c.limits.is_none() {
        return Ok(None);
    }
    let status = trace.get(Column::Qp)?;
    let iterations = trace.get(Column::QpIterations)?;
    let is = |code: f64| status.iter().filter(|&&v| v == code).count();
    let solved: Vec<f64> = status
        .iter()
        .zip(iterations)
        .filter(|(s, _)| **s == 1.0)
        .map(|(_, i)| i)
        .collect();
    Ok(Some(QpStats {
        infeasible: is(3.0),
        iteration_limits: is(2.0),
        iterations_max: solved.iter().copied().fold(0.0, f64::max) as usize,
        iterations_median: if solved.is_empty() {
            0.0
        } else {
            median(solved)
        },
        not_built: is(4.0),
        solves: is(1.0) + is(2.0) + is(3.0),
    }))
}

/// A metric that overflowed (a reference of 1e300 squares to infinity, written as JSON null)
/// says so in `non_finite`.
fn mark_overflow(summary: &mut Summary) {
    if summary.rms.values().any(|m| !m.is_finite()) || !summary.control_energy.is_finite() {
        summary.non_finite = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An RMS or energy that overflowed marks the run non-finite; finite metrics leave the flag
    /// as the trace set it.
    #[test]
    fn an_overflowed_metric_marks_the_run_non_finite() {
        let squared = 1e300f64 * 1e300;
        for (rms, energy, flagged) in [
            (vec![("theta", 0.1)], 2.0, false),
            (vec![("theta", f64::NAN)], 2.0, true),
            (vec![("theta", 0.1)], squared, true),
            (vec![("theta", 0.1), ("alpha", squared)], 1.0, true),
        ] {
            let mut s = example();
            s.rms = rms
                .iter()
                .map(|(k, v)| (k.to_string(), Metric(*v)))
                .collect();
            s.control_energy = Metric(energy);
            mark_overflow(&mut s);
            assert_eq!(s.non_finite, flagged, "{s:?}");
        }
    }

    fn example() -> Summary {
        let nan = Metric(f64::NAN);
        Summary {
            compute_ns_per_step: Spread {
                max: Metric(2.0),
                median: Metric(1.0),
            },
            control_energy: Metric(0.5),
            controller: "c".into(),
            convergence: [(
                "m".to_string(),
                vec![Settling {
                    change_at: 0.0,
                    within_5pct_after: None,
                }],
            )]
            .into(),
            events: 3,
            failed: None,
            loop_stats: None,
            max_abs_error: [("y".to_string(), Metric(f64::INFINITY))].into(),
            measurements_rejected: 0,
            non_finite: false,
            open_loop_interval: Intervals {
                max: nan,
                median: Metric(0.25),
                min: Metric(0.125),
            },
            qp: None,
            realtime_factor: Some(None),
            redesign_failures: 0,
            redesigns: 1,
            rms: [("y".to_string(), Metric(0.1))].into(),
            rms_param: Metrics::new(),
            scenario: "s".into(),
            shift: Metrics::new(),
            stopped: Some("at t = 1 s".into()),
            windows: BTreeMap::new(),
        }
    }

    /// `summary.json` read back is the summary written, a metric that was not finite as NaN,
    /// a `realtime_factor` of `null` as present and unknown, and the file's keys are in name
    /// order (as `serde_json`'s maps wrote them before the type).
    #[test]
    fn a_summary_reads_back_as_written() {
        let s = example();
        let text = Summary::file_text(std::slice::from_ref(&s));
        let back: Summary = serde_json::from_str(&text).unwrap();
        assert!(back.max_abs_error["y"].0.is_nan() && back.open_loop_interval.max.0.is_nan());
        assert_eq!(back.realtime_factor, Some(None));
        assert_eq!(back.stopped, s.stopped);
        assert_eq!(Summary::file_text(&[back]), text);
        let value: serde_json::Value = serde_json::from_str(&text).unwrap();
        let keys: Vec<&String> = value.as_object().unwrap().keys().collect();
        let mut sorted = keys.clone();
        sorted.sort();
        assert_eq!(keys, sorted);
        assert_eq!(text, format!("{value:#}\n"));
        let rig = Summary {
            realtime_factor: None,
            ..example()
        };
        assert!(!Summary::file_text(&[rig]).contains("realtime_factor"));
    }
}
