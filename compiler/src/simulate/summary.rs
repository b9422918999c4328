//! `summary.json`: the metrics of one controller's trace.

use super::trace::{Column, Trace};
use crate::ir::{Model, Scenario};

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

/// The summary of one controller's trace, read against its [`super::trace::Schema`] (the
/// `summary.json` contract of docs/cli.md).
pub fn summarize(
    model: &Model,
    sc: &Scenario,
    ci: usize,
    trace: &Trace,
) -> Result<serde_json::Value, String> {
    use serde_json::json;
    let c = &model.controllers[ci];
    let p = model.plant_of(c);
    let t = trace.get(Column::Time)?;
    let within = |from: f64, to: f64| -> Vec<usize> {
        (0..t.len())
            .filter(|&i| t[i] >= from && t[i] < to)
            .collect()
    };
    let all: Vec<usize> = (0..t.len()).collect();
    // Each output's (name, y, reference), read from the trace once.
    let outputs: Vec<(&String, Vec<f64>, Vec<f64>)> = p
        .outputs
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let (y, r) = trace.output(i)?;
            Ok((o, y, r))
        })
        .collect::<Result<_, String>>()?;
    // Each estimated parameter's (name, estimate, truth) where the trace knows the truth (a
    // simulation; a rig does not send it).
    let params: Vec<(&String, Vec<f64>, Vec<f64>)> = c
        .estimator
        .iter()
        .flat_map(|e| e.estimated.iter())
        .filter(|&&pi| trace.has(Column::ParamTruth(pi)))
        .map(|&pi| {
            let est = trace.get(Column::ParamEstimate(pi))?;
            let truth = trace.get(Column::ParamTruth(pi))?;
            Ok((&p.params[pi].name, est, truth))
        })
        .collect::<Result<_, String>>()?;
    let output_rms = |idx: &[usize]| -> serde_json::Map<String, serde_json::Value> {
        outputs
            .iter()
            .map(|(o, y, r)| (o.to_string(), json!(rms(idx.iter().map(|&i| y[i] - r[i])))))
            .collect()
    };
    let param_rms = |idx: &[usize]| -> serde_json::Map<String, serde_json::Value> {
        params
            .iter()
            .map(|(name, est, truth)| {
                (
                    name.to_string(),
                    json!(rms(idx.iter().map(|&i| truth[i] - est[i]))),
                )
            })
            .collect()
    };
    // Per output over a window: the mean (4.18), and the mean and variance of |y − w| ((4.20),
    // (4.21)), the thesis' steady-state measures for the TUlip experiments.
    let output_stats = |idx: &[usize]| -> serde_json::Map<String, serde_json::Value> {
        outputs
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
    };
    let windows: serde_json::Map<String, serde_json::Value> = sc
        .windows
        .iter()
        .map(|w| {
            let idx = within(w.from, w.to);
            (
                w.name.clone(),
                json!({"rms": output_rms(&idx), "rms_param": param_rms(&idx), "outputs": output_stats(&idx)}),
            )
        })
        .collect();
    // The joint-angle shift (4.19) from the first window to the second.
    let shift: serde_json::Map<String, serde_json::Value> = match sc.windows.as_slice() {
        [a, b, ..] => p
            .outputs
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
        _ => serde_json::Map::new(),
    };
    let events = trace.get(Column::Event)?;
    let event_times: Vec<f64> = (0..t.len())
        .filter(|&i| events[i] > 0.5)
        .map(|i| t[i])
        .collect();
    let intervals: Vec<f64> = event_times.windows(2).map(|w| w[1] - w[0]).collect();
    let h = c.sample;
    let mut energy = 0.0;
    for j in 0..p.inputs.len() {
        energy += trace
            .get(Column::Input(j))?
            .iter()
            .map(|v| v * v * h)
            .sum::<f64>();
    }
    let ns = trace.get(Column::ComputeNs)?;
    let count = |column| -> Result<usize, String> {
        Ok(trace.get(column)?.iter().filter(|&&v| v > 0.5).count())
    };
    let max_abs_error: serde_json::Map<String, serde_json::Value> = outputs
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
        .collect();
    // After the start and after each scheduled change: how long each estimate takes to come
    // within 5 % of the true value and stay there for a second (or until the next change).
    let mut epochs: Vec<f64> = std::iter::once(0.0)
        .chain(sc.changes.iter().map(|ch| ch.time))
        .collect();
    epochs.sort_by(f64::total_cmp);
    epochs.dedup();
    let convergence: serde_json::Map<String, serde_json::Value> = params
        .iter()
        .map(|(name, est, truth)| {
            let list: Vec<serde_json::Value> = epochs
                .iter()
                .enumerate()
                .map(|(k, &from)| {
                    let until = epochs.get(k + 1).copied().unwrap_or(f64::INFINITY);
                    let close = |i: usize| (est[i] - truth[i]).abs() <= 0.05 * truth[i].abs();
                    let idx: Vec<usize> = (0..t.len()).filter(|&i| t[i] >= from && t[i] < until).collect();
                    let settled = idx.iter().position(|&i| {
                        let hold_to = (t[i] + 1.0).min(until);
                        idx.iter().filter(|&&j| t[j] >= t[i] && t[j] < hold_to).all(|&j| close(j))
                    });
                    json!({"change_at": from, "within_5pct_after": settled.map(|s| t[idx[s]] - from)})
                })
                .collect();
            (name.to_string(), json!(list))
        })
        .collect();
    let mut summary = json!({
        "shift": shift,
        "max_abs_error": max_abs_error,
        "convergence": convergence,
        "controller": c.name,
        "scenario": sc.name,
        "rms": output_rms(&all),
        "rms_param": param_rms(&all),
        "windows": windows,
        "events": event_times.len(),
        "redesigns": count(Column::Redesign)?,
        "redesign_failures": count(Column::RedesignFailed)?,
        "open_loop_interval": {
            "min": intervals.iter().copied().fold(f64::INFINITY, f64::min),
            "median": median(intervals.clone()),
            "max": intervals.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        },
        "control_energy": energy,
        "compute_ns_per_step": {"median": median(ns.clone()), "max": ns.iter().copied().fold(0.0, f64::max)},
        "non_finite": t.is_empty() || outputs.iter().any(|(_, y, _)| y.iter().any(|v| !v.is_finite())),
    });
    // A metric that overflowed (a reference of 1e300 squares to infinity) is JSON null: say so.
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
    Ok(summary)
}
