//! `summary.json`: the metrics of one controller's trace.

use serde_json::json;

use super::trace::{Column, Trace};
use crate::ir::{ControllerId, Model, Scenario};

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

type Map = serde_json::Map<String, serde_json::Value>;

/// What the metrics are computed from, read from the trace once: the time, each output's
/// (name, y, reference) and each estimated parameter's (name, estimate, truth) where the trace
/// knows the truth (a simulation; a rig does not send it).
struct Series<'m> {
    t: Vec<f64>,
    outputs: Vec<(&'m String, Vec<f64>, Vec<f64>)>,
    params: Vec<(&'m String, Vec<f64>, Vec<f64>)>,
}

impl Series<'_> {
    /// The rows with from ≤ t < to.
    fn within(&self, from: f64, to: f64) -> Vec<usize> {
        (0..self.t.len())
            .filter(|&i| self.t[i] >= from && self.t[i] < to)
            .collect()
    }

    /// Per output, the RMS of y − w over the rows `idx`.
    fn output_rms(&self, idx: &[usize]) -> Map {
        self.outputs
            .iter()
            .map(|(o, y, r)| (o.to_string(), json!(rms(idx.iter().map(|&i| y[i] - r[i])))))
            .collect()
    }

    /// Per estimated parameter, the RMS of its estimation error over the rows `idx`.
    fn param_rms(&self, idx: &[usize]) -> Map {
        self.params
            .iter()
            .map(|(name, est, truth)| {
                let e = rms(idx.iter().map(|&i| truth[i] - est[i]));
                (name.to_string(), json!(e))
            })
            .collect()
    }

    /// Per output over a window: the mean (4.18), and the mean and variance of |y − w| ((4.20),
    /// (4.21)), the thesis' steady-state measures for the TUlip experiments.
    fn output_stats(&self, idx: &[usize]) -> Map {
        self.outputs
            .iter()
            .map(|(o, y, r)| {
                let m = idx.len() as f64;
                let mean = idx.iter().map(|&i| y[i]).sum::<f64>() / m;
                let e: Vec<f64> = idx.iter().map(|&i| (y[i] - r[i]).abs()).collect();
                let e_w = e.iter().sum::<f64>() / m;
                let var = e.iter().map(|v| (v - e_w) * (v - e_w)).sum::<f64>() / (m - 1.0);
                (
                    o.to_string(),
                    json!({"mean": mean, "mean_abs_error": e_w, "var_abs_error": var}),
                )
            })
            .collect()
    }

    /// The scenario's windows, each with its RMS errors and output statistics.
    fn windows(&self, sc: &Scenario) -> Map {
        sc.windows
            .iter()
            .map(|w| {
                let idx = self.within(w.from, w.to);
                (
                    w.name.clone(),
                    json!({"rms": self.output_rms(&idx), "rms_param": self.param_rms(&idx), "outputs": self.output_stats(&idx)}),
                )
            })
            .collect()
    }

    /// Per output, the largest |y − w| (infinite once it was NaN).
    fn max_abs_error(&self) -> Map {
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
                (o.to_string(), json!(m))
            })
            .collect()
    }

    /// After the start and after each scheduled change: how long each estimate takes to come
    /// within 5 % of the true value and stay there for a second (or until the next change).
    fn convergence(&self, sc: &Scenario) -> Map {
        let t = &self.t;
        let mut epochs: Vec<f64> = std::iter::once(0.0)
            .chain(sc.changes.iter().map(|ch| ch.time))
            .collect();
        epochs.sort_by(f64::total_cmp);
        epochs.dedup();
        self.params
            .iter()
            .map(|(name, est, truth)| {
                let list: Vec<serde_json::Value> = epochs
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
                        json!({"change_at": from, "within_5pct_after": settled.map(|s| t[idx[s]] - from)})
                    })
                    .collect();
                (name.to_string(), json!(list))
            })
            .collect()
    }
}

/// The joint-angle shift (4.19) of each output from the first window to the second.
fn shift(outputs: &[String], sc: &Scenario, windows: &Map) -> Map {
    match sc.windows.as_slice() {
        [a, b, ..] => outputs
            .iter()
            .map(|o| {
                let m = |w: &str| {
                    windows[w]["outputs"][o]["mean"]
                        .as_f64()
                        .unwrap_or(f64::NAN)
                };
                (o.clone(), json!(m(&b.name) - m(&a.name)))
            })
            .collect(),
        _ => Map::new(),
    }
}

/// Σ u² h over the inputs: the control energy.
fn control_energy(trace: &Trace, inputs: usize, h: f64) -> Result<f64, String> {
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
) -> Result<serde_json::Value, String> {
    let c = &model.controllers[ci];
    let p = model.plant_of(c);
    let series = Series {
        t: trace.get(Column::Time)?,
        outputs: p
            .outputs
            .iter()
            .enumerate()
            .map(|(i, o)| {
                let (y, r) = trace.output(i)?;
                Ok((o, y, r))
            })
            .collect::<Result<_, String>>()?,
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
            .collect::<Result<_, String>>()?,
    };
    let t = &series.t;
    let all: Vec<usize> = (0..t.len()).collect();
    let windows = series.windows(sc);
    let shift = shift(&p.outputs, sc, &windows);
    let events = trace.get(Column::Event)?;
    let event_times: Vec<f64> = (0..t.len())
        .filter(|&i| events[i] > 0.5)
        .map(|i| t[i])
        .collect();
    let intervals: Vec<f64> = event_times.windows(2).map(|w| w[1] - w[0]).collect();
    let energy = control_energy(trace, p.inputs.len(), c.sample)?;
    let ns = trace.get(Column::ComputeNs)?;
    let count = |column| -> Result<usize, String> {
        Ok(trace.get(column)?.iter().filter(|&&v| v > 0.5).count())
    };
    let mut summary = json!({
        "shift": shift,
        "max_abs_error": series.max_abs_error(),
        "convergence": series.convergence(sc),
        "controller": c.name,
        "scenario": sc.name,
        "rms": series.output_rms(&all),
        "rms_param": series.param_rms(&all),
        "windows": windows,
        "events": event_times.len(),
        "redesigns": count(Column::Redesign)?,
        "redesign_failures": count(Column::RedesignFailed)?,
        "measurements_rejected": trace.get(Column::EstimatorStatus)?.iter().filter(|&&v| v == 1.0).count(),
        "open_loop_interval": {
            "min": intervals.iter().copied().fold(f64::INFINITY, f64::min),
            "median": median(intervals.clone()),
            "max": intervals.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        },
        "control_energy": energy,
        "compute_ns_per_step": {"median": median(ns.clone()), "max": ns.iter().copied().fold(0.0, f64::max)},
        "non_finite": t.is_empty() || series.outputs.iter().any(|(_, y, _)| y.iter().any(|v| !v.is_finite())),
    });
    mark_overflow(&mut summary);
    Ok(summary)
}

/// A metric that overflowed (a reference of 1e300 squares to infinity) is JSON null: says so
/// in `non_finite`.
fn mark_overflow(summary: &mut serde_json::Value) {
    let overflowed = |v: &serde_json::Value| {
        v.as_object()
            .is_some_and(|o| o.values().any(|x| !x.as_f64().is_some_and(f64::is_finite)))
    };
    if overflowed(&summary["rms"])
        || !summary["control_energy"]
            .as_f64()
            .is_some_and(f64::is_finite)
    {
        summary["non_finite"] = json!(true);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An RMS or energy that overflowed to JSON null marks the run non-finite; finite metrics
    /// leave the flag as the trace set it.
    #[test]
    fn an_overflowed_metric_marks_the_run_non_finite() {
        let base = |rms: serde_json::Value, energy: serde_json::Value| json!({"rms": rms, "control_energy": energy, "non_finite": false});
        let squared = 1e300f64 * 1e300;
        for (mut s, flagged) in [
            (base(json!({"theta": 0.1}), json!(2.0)), false),
            (base(json!({"theta": null}), json!(2.0)), true),
            (base(json!({"theta": 0.1}), json!(squared)), true),
            (base(json!({"theta": 0.1, "alpha": null}), json!(1.0)), true),
        ] {
            mark_overflow(&mut s);
            assert_eq!(s["non_finite"], json!(flagged), "{s}");
        }
    }
}
