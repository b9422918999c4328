//! `icc sweep`: one scenario over a grid of run-time settings, run in parallel (rayon, one
//! process per point), with the summary metrics of every point and controller in a CSV and
//! heatmaps of the tracking error. `--shard i/N` runs every N-th point so that a batch scheduler
//! can spread a large grid over machines; every shard writes the same fixed header
//! ([`columns`]), and [`merge`] (`icc sweep --merge`) combines the shards into the whole grid's
//! CSV and figures (docs/sweeps.md).
//!
//! The settings are the ones a built runner can change without regenerating code: the trigger
//! threshold q and minimum interval Δmin, the tapping hold's pole p and horizon τ1 (redesigned
//! at start), the noise seed and the noise levels.

use crate::Failure;
use std::path::{Path, PathBuf};

use rayon::prelude::*;

mod figures;
mod merge;

pub use merge::merge;

use crate::design::Designed;
use crate::ir::{Model, Scenario};
use crate::simulate::{build_runner, execute, read_trace, summarize, trace_paths, Summary};

use crate::check::units::Dim;
use ic_host::settings::{Quantity, Setting, Target};

/// One axis of the grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// The setting it varies (one of [`ic_host::settings::ALL`] that may be swept).
    pub setting: &'static Setting,
    /// Its values, in SI units.
    pub values: Vec<f64>,
    /// The dimension of the unit its values were written in, where one was written and the
    /// setting's own dimension depends on the model (a threshold `q`: checked by [`validate`]
    /// against the state each trigger compares first).
    pub dim: Option<Dim>,
}

impl Axis {
    /// The setting's name (`q`, `min_interval`, …).
    pub fn name(&self) -> &'static str {
        self.setting.name
    }
}

/// A duration with an optional unit (`20s`, `500ms`, `3`), in seconds.
/// Bounded by [`crate::check::scenario::MAX_DURATION_S`].
pub fn duration(text: &str) -> Result<f64, String> {
    let v = quantity(text, Quantity::Time)?;
    let max = crate::check::scenario::MAX_DURATION_S;
    if v > max {
        return Err(format!("`{text}` is longer than the limit of {max:e} s"));
    }
    Ok(v)
}

/// A value with an optional unit (`0.5deg`, `10ms`, `2`) in SI, the unit read by the model
/// language's own parser ([`crate::check::units::parse_unit`]) and checked against `kind`.
pub(crate) fn quantity(text: &str, kind: Quantity) -> Result<f64, String> {
    quantity_dim(text, kind).map(|(v, _)| v)
}

/// [`quantity`] and the dimension of the unit written (none written: `None`).
fn quantity_dim(text: &str, kind: Quantity) -> Result<(f64, Option<Dim>), String> {
    use crate::check::units::unit as parse_unit;
    let t = text.trim();
    let split = t
        .find(|c: char| c.is_ascii_alphabetic() && c != 'e' && c != 'E')
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let v: f64 = num
        .trim()
        .parse()
        .map_err(|_| format!("`{t}` is not a number"))?;
    if !v.is_finite() {
        return Err(format!("`{t}` is not a finite number"));
    }
    let unit = unit.trim();
    let rate = Dim([0, 0, -1, 0]);
    let parsed = match parse_unit(unit) {
        _ if unit.is_empty() => None,
        Ok(u) => Some(u),
        Err(e) => return Err(format!("`{t}`: {e}")),
    };
    let scale = match (parsed, kind) {
        (None, _) => Some(1.0),
        (Some(u), Quantity::Threshold) => Some(u.scale),
        (Some(u), Quantity::Time) if u.dim == Dim::TIME => Some(u.scale),
        (Some(u), Quantity::Rate) if u.dim == rate => Some(u.scale),
        _ => None,
    };
    let dim = parsed.map(|u| u.dim);
    let Some(scale) = scale else {
        let expected = match kind {
            Quantity::Threshold => "a unit",
            Quantity::Time => "s, ms or us",
            Quantity::Rate => "rad/s",
            Quantity::Count | Quantity::Probability | Quantity::Plain => "no unit",
        };
        return Err(format!("unit `{unit}` in `{t}`: expected {expected}"));
    };
    let v = v * scale;
    if !v.is_finite() || v < 0.0 {
        return Err(format!("`{t}` must be a finite, non-negative value"));
    }
    Ok((v, dim))
}

/// Parses `NAME=LO..HI:COUNT` (COUNT values, evenly spaced, ends included) or `NAME=A,B,C`.
pub fn parse_axis(spec: &str) -> Result<Axis, String> {
    let (name, range) = spec
        .split_once('=')
        .ok_or_else(|| format!("`{spec}`: expected NAME=LO..HI:COUNT or NAME=A,B,C"))?;
    let name = name.trim();
    let sweepable = || ic_host::settings::ALL.into_iter().filter(|s| s.sweep);
    let Some(setting) = sweepable().find(|s| s.name == name) else {
        let names: Vec<&str> = sweepable().map(|s| s.name).collect();
        let hint = crate::diag::suggest(name, names.iter().copied())
            .map_or(String::new(), |s| format!(" — did you mean `{s}`?"));
        return Err(format!(
            "`{name}` cannot be swept{hint}; the settings are {}",
            names.join(", ")
        ));
    };
    let kind = setting.quantity;
    let mut dims = Vec::new();
    let values = if let Some((lo, rest)) = range.split_once("..") {
        let (hi, count) = rest
            .split_once(':')
            .ok_or_else(|| format!("`{spec}`: a range needs a count, as in LO..HI:10"))?;
        let ((lo, d1), (hi, d2)) = (quantity_dim(lo, kind)?, quantity_dim(hi, kind)?);
        dims.extend([d1, d2]);
        let count: usize = count
            .trim()
            .parse()
            .map_err(|_| format!("`{count}` is not a whole number of points"))?;
        if count == 0 || count > 10_000 {
            return Err(format!("`{spec}`: between 1 and 10,000 points per axis"));
        }
        if count == 1 {
            vec![lo]
        } else {
            (0..count)
                .map(|k| lo + (hi - lo) * k as f64 / (count - 1) as f64)
                .collect()
        }
    } else {
        let mut values = Vec::new();
        for v in range.split(',') {
            let (v, d) = quantity_dim(v, kind)?;
            values.push(v);
            dims.push(d);
        }
        values
    };
    let written: Vec<Dim> = dims.into_iter().flatten().collect();
    if written.windows(2).any(|w| w[0] != w[1]) {
        return Err(format!(
            "`{spec}`: the values are written in units of different dimensions"
        ));
    }
    if let Some(e) = values.iter().find_map(|&v| setting.admits(v).err()) {
        let hint = if kind == Quantity::Count && range.contains("..") {
            " (choose LO, HI and COUNT so that the step is whole)"
        } else {
            ""
        };
        return Err(format!("`{spec}`: {e}{hint}"));
    }
    Ok(Axis {
        setting,
        values,
        dim: written
            .first()
            .copied()
            .filter(|_| kind == Quantity::Threshold),
    })
}

/// Most worker threads a sweep starts (each runs one runner process at a time).
pub const MAX_JOBS: usize = 256;

/// The worker threads for `points` points: `--jobs` (1 … [`MAX_JOBS`]) or one per core, never
/// more than there are points.
fn threads(jobs: Option<usize>, points: usize) -> Result<usize, String> {
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get);
    let wanted = match jobs {
        Some(j) if j == 0 || j > MAX_JOBS => {
            return Err(format!("--jobs {j}: between 1 and {MAX_JOBS}"))
        }
        Some(j) => j,
        None => cores,
    };
    Ok(wanted.min(points.max(1)))
}

/// Shows `done` of `total` points: redrawn in place on a terminal; otherwise (a log, a pipe)
/// a plain line at each tenth, never a `\r` frame.
fn progress(done: usize, total: usize) {
    if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        eprint!("\r  {done}/{total} points");
    } else if done == total || (done * 10 / total.max(1)) > ((done - 1) * 10 / total.max(1)) {
        eprintln!("  {done}/{total} points");
    }
}

/// Parses `i/N` (0 ≤ i < N).
pub fn parse_shard(spec: &str) -> Result<(usize, usize), String> {
    let (i, n) = spec
        .split_once('/')
        .ok_or_else(|| format!("`{spec}`: expected i/N"))?;
    let (i, n): (usize, usize) = (
        i.trim()
            .parse()
            .map_err(|_| format!("`{i}` is not a shard index"))?,
        n.trim()
            .parse()
            .map_err(|_| format!("`{n}` is not a shard count"))?,
    );
    if n == 0 || i >= n {
        return Err(format!("shard {i}/{n}: need 0 ≤ i < N"));
    }
    Ok((i, n))
}

/// Most points a sweep's grid may have (all shards together).
pub const MAX_POINTS: usize = 1_000_000;

/// The grid of `axes`, addressed by index without materialising it.
#[derive(Clone, Debug)]
pub struct Grid<'a> {
    axes: &'a [Axis],
    /// Number of points.
    pub len: usize,
}

impl<'a> Grid<'a> {
    /// The grid, or why it cannot be run: a repeated axis, or more than [`MAX_POINTS`] points.
    pub fn new(axes: &'a [Axis]) -> Result<Grid<'a>, String> {
        for (i, a) in axes.iter().enumerate() {
            if axes[..i].iter().any(|b| b.setting == a.setting) {
                return Err(format!(
                    "`{}` is varied twice; give one --vary per setting",
                    a.name()
                ));
            }
        }
        let len = axes
            .iter()
            .try_fold(1usize, |n, a| n.checked_mul(a.values.len()))
            .filter(|&n| n <= MAX_POINTS)
            .ok_or_else(|| format!("the grid has more than {MAX_POINTS} points"))?;
        Ok(Grid { axes, len })
    }

    /// Point `k` (the last axis varies fastest).
    pub fn point(&self, mut k: usize) -> Vec<f64> {
        let mut values = vec![0.0; self.axes.len()];
        for (v, axis) in values.iter_mut().zip(self.axes).rev() {
            let n = axis.values.len();
            *v = axis.values[k % n];
            k /= n;
        }
        values
    }
}

/// Whether `setting` changes anything in controller `c`.
fn applies(setting: &Setting, c: &crate::ir::Controller) -> bool {
    use crate::ir::TriggerKind;
    match setting.target {
        Target::Trigger => c
            .law
            .trigger()
            .is_some_and(|t| t.kind != TriggerKind::Clock),
        Target::Intermittent => c.law.is_intermittent(),
        Target::TappingHold => c.law.hold().is_some_and(|h| h.is_tapping()),
        Target::Estimator => c.estimator.as_ref().is_some_and(|e| e.kind.is_stochastic()),
        Target::Plant => true,
        // The link's settings are the rig's, not a controller's.
        Target::Link => false,
    }
}

/// Refuses an axis that changes none of the scenario's controllers, and values that `check`
/// would refuse in the model (Δmin below a controller's sample period or not above its delay, a
/// non-positive pole or horizon).
pub fn validate(model: &Model, sc: &Scenario, axes: &[Axis]) -> Result<(), String> {
    let controllers: Vec<&crate::ir::Controller> = sc
        .controllers
        .iter()
        .map(|&c| &model.controllers[c])
        .collect();
    for axis in axes {
        let users: Vec<&&crate::ir::Controller> = controllers
            .iter()
            .filter(|c| applies(axis.setting, c))
            .collect();
        if users.is_empty() {
            let names: Vec<&str> = controllers.iter().map(|c| c.name.as_str()).collect();
            return Err(format!(
                "`{}` changes none of the scenario's controllers ({}): {}",
                axis.name(),
                names.join(", "),
                match axis.setting.target {
                    Target::Trigger => "it needs an event trigger",
                    Target::Intermittent => "it needs an intermittent controller",
                    Target::TappingHold => "it needs a tapping hold",
                    _ => "it needs a Kalman, EKF or UKF estimator",
                }
            ));
        }
        if let Some(written) = axis.dim {
            for c in &users {
                threshold_unit(model, c, written)?;
            }
        }
        for &v in &axis.values {
            for c in &users {
                let bad = match axis.name() {
                    "min_interval" if v < c.sample * (1.0 - 1e-9) => Some(format!(
                        "Δmin = {v} s is shorter than the sample period {} s of `{}`",
                        c.sample, c.name
                    )),
                    "min_interval" if v <= c.delay => Some(format!(
                        "Δmin = {v} s is not longer than the delay {} s of `{}`",
                        c.delay, c.name
                    )),
                    "pole" | "horizon" if v <= 0.0 => {
                        Some(format!("{} = {v} must be positive", axis.name()))
                    }
                    _ => None,
                };
                if let Some(why) = bad {
                    return Err(format!("--vary {}: {why}", axis.name()));
                }
            }
        }
    }
    Ok(())
}

/// A threshold written in a unit of `written`'s dimension fits the state `c`'s trigger
/// compares first (the one whose unit the threshold q is in).
fn threshold_unit(model: &Model, c: &crate::ir::Controller, written: Dim) -> Result<(), String> {
    let Some(t) = c.law.trigger() else {
        return Ok(());
    };
    let plant = model.plant_of(c);
    let Some(first) =
        (0..t.weights.len()).find(|&i| t.weights[i].get(i).is_some_and(|w| *w != 0.0))
    else {
        return Ok(());
    };
    let unit = plant.units.states.get(first).map_or("", String::as_str);
    match crate::check::units::parse_unit(unit) {
        Some(u) if u.dim != written => Err(format!(
            "--vary q: the threshold of `{}` is in the unit of `{}` ({unit}), not a unit of dimension {written}",
            c.name, plant.states[first]
        )),
        _ => Ok(()),
    }
}

/// The result of a sweep.
#[derive(Debug)]
pub struct Report {
    /// The CSV written.
    pub csv: PathBuf,
    /// Figures written.
    pub figures: Vec<PathBuf>,
    /// Points run (this shard's).
    pub points: usize,
}

/// The CSV's header: `point`, the axes, `controller`, then the metrics of every controller of
/// the scenario (their union: a settling time per estimated parameter and epoch, for the
/// controllers that estimate it). Fixed by the model, the scenario and the axes, so every
/// shard of a sweep writes the same one.
pub fn columns(model: &Model, sc: &Scenario, axes: &[Axis]) -> Vec<String> {
    let p = model.scenario_plant(sc);
    let mut cols = vec!["point".to_string()];
    cols.extend(axes.iter().map(|a| a.name().to_string()));
    cols.push("controller".into());
    cols.extend(p.outputs.iter().map(|o| format!("rms.{o}")));
    cols.extend(p.outputs.iter().map(|o| format!("max_abs_error.{o}")));
    cols.extend(["min", "median", "max"].map(|k| format!("interval_{k}")));
    // The summary's convergence: per estimated parameter (by name, as its JSON object is
    // ordered), one epoch from the start and one after each distinct change time.
    let mut estimated: Vec<&str> = sc
        .controllers
        .iter()
        .flat_map(|&ci| model.controllers[ci].estimator.iter())
        .flat_map(|e| e.estimated.iter().map(|&pi| p.params[pi].name.as_str()))
        .collect();
    estimated.sort_unstable();
    estimated.dedup();
    let mut epochs: Vec<f64> = sc.changes.iter().map(|ch| ch.time).collect();
    epochs.push(0.0);
    epochs.sort_by(f64::total_cmp);
    epochs.dedup();
    for name in estimated {
        cols.extend((0..epochs.len()).map(|k| format!("settle.{name}.{k}")));
    }
    cols.extend(["events", "redesigns", "control_energy", "non_finite"].map(String::from));
    // The whole grid's size, on every row of every shard: `--merge` refuses shards that do
    // not cover it (a lost shard can take an axis value with it, which the rows cannot show).
    cols.push("grid_points".into());
    cols
}

/// The metric columns of the CSV for one controller's summary.
fn metrics(model: &Model, sc: &Scenario, s: &Summary) -> Vec<(String, f64)> {
    let p = model.scenario_plant(sc);
    let of = |m: &crate::simulate::Metrics, o: &str| m.get(o).map_or(f64::NAN, |v| v.0);
    let mut out = Vec::new();
    for o in &p.outputs {
        out.push((format!("rms.{o}"), of(&s.rms, o)));
    }
    for o in &p.outputs {
        out.push((format!("max_abs_error.{o}"), of(&s.max_abs_error, o)));
    }
    let i = &s.open_loop_interval;
    for (key, v) in [("min", i.min), ("median", i.median), ("max", i.max)] {
        out.push((format!("interval_{key}"), v.0));
    }
    // Seconds each estimate took to settle within 5 % after the start and after each change
    // (NaN: it did not).
    for (param, list) in &s.convergence {
        for (k, e) in list.iter().enumerate() {
            let after = e.within_5pct_after.unwrap_or(f64::NAN);
            out.push((format!("settle.{param}.{k}"), after));
        }
    }
    out.push(("events".into(), s.events as f64));
    out.push(("redesigns".into(), s.redesigns as f64));
    out.push(("control_energy".into(), s.control_energy.0));
    out.push(("non_finite".into(), if s.non_finite { 1.0 } else { 0.0 }));
    out
}

/// Runs the sweep and writes `sweep.csv` (or `sweep.shard-i-of-N.csv`) and the figures.
#[allow(clippy::too_many_arguments)]
pub fn run(
    model: &Designed,
    sc: &Scenario,
    source: &Path,
    axes: &[Axis],
    shard: Option<(usize, usize)>,
    out: &Path,
    jobs: Option<usize>,
    quiet: bool,
) -> Result<Report, Failure> {
    let grid = Grid::new(axes)?;
    validate(model, sc, axes)?;
    let (i, n) = shard.unwrap_or((0, 1));
    // This shard's point indices i, i + n, i + 2n, …, decoded one at a time.
    let indices: Vec<usize> = (i..grid.len).step_by(n).collect();
    let workers = threads(jobs, indices.len())?;
    let binary = build_runner(model, sc, source, quiet)?;
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(workers)
        .build()
        .map_err(|e| format!("cannot start the worker threads: {e}"))?;
    if !quiet {
        eprintln!(
            "running {} point(s) × {} controller(s) on {} thread(s)…",
            indices.len(),
            sc.controllers.len(),
            pool.current_num_threads()
        );
    }
    let done = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<Result<Row, Failure>> = pool.install(|| {
        indices
            .par_iter()
            .map(|&k| {
                let values = grid.point(k);
                let dir = out.join(format!("point-{k}"));
                let mut settings = ic_host::settings::Values::default();
                for (a, &v) in axes.iter().zip(&values) {
                    settings.set(a.setting, v)?;
                }
                execute(&binary, &dir, &settings, false)
                    .map_err(|e| format!("point {k} ({settings}): {e}"))?;
                if let Some(why) = crate::simulate::ended_early(model, sc, &dir) {
                    return Err(format!("point {k} ({settings}): {why}").into());
                }
                let mut summaries = Vec::new();
                for (&ci, path) in sc.controllers.iter().zip(trace_paths(model, sc, &dir)) {
                    let trace = read_trace(model, sc, ci, &path, true)?;
                    summaries.push(summarize(model, sc, ci, &trace)?);
                }
                let _ = std::fs::remove_dir_all(&dir);
                let finished = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                if !quiet {
                    progress(finished, indices.len());
                }
                Ok((k, values, summaries))
            })
            .collect()
    });
    if !quiet && std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        eprintln!();
    }
    let mut rows = Vec::new();
    for r in results {
        rows.push(r?);
    }
    rows.sort_by_key(|r| r.0);
    let name = match shard {
        Some((i, n)) => format!("sweep.shard-{i}-of-{n}.csv"),
        None => "sweep.csv".into(),
    };
    let csv = out.join(name);
    let header = columns(model, sc, axes);
    let metric_columns = &header[axes.len() + 2..];
    let mut text = header.join(",");
    text.push('\n');
    for (k, values, summaries) in &rows {
        for s in summaries {
            let mut m: std::collections::HashMap<String, f64> =
                metrics(model, sc, s).into_iter().collect();
            m.insert("grid_points".into(), grid.len as f64);
            let mut cells = vec![k.to_string()];
            cells.extend(values.iter().map(|v| format!("{v}")));
            cells.push(s.controller.clone());
            // A metric the controller does not have (an estimate's settling time for a
            // controller that estimates nothing) is an empty cell.
            cells.extend(
                metric_columns
                    .iter()
                    .map(|col| m.get(col).map_or(String::new(), |v| format!("{v}"))),
            );
            text.push_str(&cells.join(","));
            text.push('\n');
        }
    }
    std::fs::write(&csv, text).map_err(|e| format!("cannot write {}: {e}", csv.display()))?;
    let p = model.scenario_plant(sc);
    let figures = match p.outputs.first() {
        Some(output) if !rows.is_empty() => {
            let value = |s: &Summary| s.rms.get(output).map_or(f64::NAN, |v| v.0);
            let table = figures::Table {
                scenario: &sc.name,
                output,
                axes,
                controllers: sc
                    .controllers
                    .iter()
                    .enumerate()
                    .map(|(k, &ci)| {
                        let cells = rows
                            .iter()
                            .map(|(_, v, s)| (v.clone(), s.get(k).map_or(f64::NAN, value)))
                            .collect();
                        (model.controllers[ci].name.clone(), cells)
                    })
                    .collect(),
            };
            figures::figures(&table, out)?
        }
        _ => Vec::new(),
    };
    Ok(Report {
        csv,
        figures,
        points: rows.len(),
    })
}

type Row = (usize, Vec<f64>, Vec<Summary>);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_parse_with_units_counts_and_lists() {
        let a = parse_axis("q=0.1deg..2deg:20").unwrap();
        assert_eq!(a.values.len(), 20);
        assert!((a.values[0] - 0.1f64.to_radians()).abs() < 1e-15);
        assert!((a.values[19] - 2f64.to_radians()).abs() < 1e-15);
        let d = parse_axis("min_interval=10ms..100ms:10").unwrap();
        assert!((d.values[1] - 0.02).abs() < 1e-15);
        assert_eq!(
            parse_axis("seed=1..5:5").unwrap().values,
            [1.0, 2.0, 3.0, 4.0, 5.0]
        );
        assert_eq!(
            parse_axis("pole=5,10,15").unwrap().values,
            [5.0, 10.0, 15.0]
        );
        assert!(parse_axis("qq=1..2:3")
            .unwrap_err()
            .contains("did you mean `q`"));
        // A threshold may be written in any unit; `validate` checks it against the trigger.
        assert_eq!(
            parse_axis("q=1mm..3mm:3").unwrap().values,
            [1e-3, 2e-3, 3e-3]
        );
        assert!(parse_axis("q=1mm,2deg")
            .unwrap_err()
            .contains("different dimensions"));
        // Rates and times in any unit of the model language with the right dimension.
        assert_eq!(
            parse_axis("pole=2Hz,3rad/s,4s^-1").unwrap().values,
            [2.0, 3.0, 4.0]
        );
        assert!((parse_axis("horizon=1min").unwrap().values[0] - 60.0).abs() < 1e-12);
        assert!(parse_axis("pole=2m").unwrap_err().contains("rad/s"));
        assert!(parse_axis("seed=2s").unwrap_err().contains("no unit"));
        assert!(parse_axis("q=1..2").unwrap_err().contains("count"));
        assert!(parse_axis("q=-1..2:3").is_err());
        assert!(parse_axis("q").is_err());
    }

    #[test]
    fn grid_and_shards_cover_every_point_once() {
        let axes = [
            parse_axis("q=1,2,3").unwrap(),
            parse_axis("seed=1..4:4").unwrap(),
        ];
        let g = Grid::new(&axes).unwrap();
        let all: Vec<(usize, Vec<f64>)> = (0..g.len).map(|k| (k, g.point(k))).collect();
        assert_eq!(all.len(), 12);
        assert_eq!(all[1].1, [1.0, 2.0]);
        let mut seen = [0; 12];
        for i in 0..5 {
            for (k, _) in all.iter().filter(|(k, _)| k % 5 == i) {
                seen[*k] += 1;
            }
        }
        assert!(seen.iter().all(|&c| c == 1));
        assert_eq!(parse_shard("2/5").unwrap(), (2, 5));
        assert!(
            parse_shard("5/5").is_err() && parse_shard("1/0").is_err() && parse_shard("x").is_err()
        );
    }

    /// Indexing agrees with nested loops (last axis fastest); a grid too large to hold is refused
    /// by arithmetic alone; a repeated axis is refused.
    #[test]
    fn grids_are_indexed_lazily_and_bounded() {
        let axes = [
            parse_axis("q=1,2,3").unwrap(),
            parse_axis("seed=1..4:4").unwrap(),
            parse_axis("input_noise=0,0.5").unwrap(),
        ];
        let g = Grid::new(&axes).unwrap();
        let mut k = 0;
        for a in &axes[0].values {
            for b in &axes[1].values {
                for c in &axes[2].values {
                    assert_eq!(g.point(k), [*a, *b, *c]);
                    k += 1;
                }
            }
        }
        assert_eq!(g.len, k);
        let huge = [
            parse_axis("q=0..1:10000").unwrap(),
            parse_axis("seed=0..9999:10000").unwrap(),
            parse_axis("input_noise=0..1:10000").unwrap(),
        ];
        assert!(Grid::new(&huge).unwrap_err().contains("more than"));
        let twice = [parse_axis("q=1,2").unwrap(), parse_axis("q=3").unwrap()];
        assert!(Grid::new(&twice).unwrap_err().contains("twice"));
    }

    /// An axis must change a controller of the scenario, and its values must pass `check`.
    #[test]
    fn axes_are_validated_against_the_controllers() {
        let (_, model) = crate::load(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../models/rotpen.icm"
        )));
        let model = model.expect("rotpen checks");
        let sc = |name: &str| model.scenario(name).expect("scenario");
        let axis = |spec: &str| vec![parse_axis(spec).unwrap()];
        let fixed = sc("fixed_model"); // CC, SMH and ITC
        assert!(validate(&model, fixed, &axis("q=1deg,2deg")).is_ok());
        assert!(validate(&model, fixed, &axis("pole=5,15")).is_ok());
        let err = validate(&model, fixed, &axis("min_interval=0ms,10ms")).unwrap_err();
        assert!(err.contains("shorter than the sample period"), "{err}");
        assert!(validate(&model, fixed, &axis("pole=0,5"))
            .unwrap_err()
            .contains("positive"));
        // The fixed-model controllers have no stochastic estimator to scale.
        let tracking = sc("tracking");
        assert!(validate(&model, tracking, &axis("process_noise_scale=1,10")).is_ok());
        let err = validate(&model, fixed, &axis("process_noise_scale=1,10"));
        let has_filter = fixed.controllers.iter().any(|&c| {
            model.controllers[c]
                .estimator
                .as_ref()
                .is_some_and(|e| !matches!(e.kind, crate::ir::EstimatorKind::Luenberger))
        });
        assert_eq!(err.is_ok(), has_filter, "{err:?}");
        // A threshold's unit must be one of the dimension of the state the trigger compares
        // first: rotpen's is an angle, the tank's a level in metres.
        let err = validate(&model, fixed, &axis("q=1mm,2mm")).unwrap_err();
        assert!(err.contains("alpha") || err.contains("theta"), "{err}");
        let (_, tank) = crate::load(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../models/tank.icm"
        )));
        let tank = tank.expect("tank checks");
        let level = tank.scenario("level").expect("scenario");
        assert!(validate(&tank, level, &axis("q=1mm..5mm:3")).is_ok());
        assert!(validate(&tank, level, &axis("q=0.001,0.002")).is_ok());
        assert!(validate(&tank, level, &axis("q=1deg"))
            .unwrap_err()
            .contains("`h` (m)"));
    }

    /// A count takes whole numbers within what an f64 holds exactly, as `check` demands of a
    /// seed; a probability at most 1.
    #[test]
    fn counts_and_probabilities_are_refused_not_rounded() {
        for spec in ["seed=1.5,2.5", "seed=1..1e30:2", "seed=1..4:3", "seed=-1"] {
            assert!(parse_axis(spec).is_err(), "{spec}");
        }
        assert!(parse_axis("seed=1..4:3")
            .unwrap_err()
            .contains("step is whole"));
        assert_eq!(parse_axis("seed=0..9e15:2").unwrap().values, [0.0, 9e15]);
    }
}
