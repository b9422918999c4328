//! `icc sweep --merge A.csv B.csv … -o DIR`: the shards of a sweep, run on different machines,
//! combined into one `sweep.csv` with its figures, as if the sweep had run in one place.
//!
//! The shards must have the same header (the same model, scenario and axes: the header is fixed
//! by them, [`super::columns`]) and together hold every point of the grid exactly once, each
//! with the same controllers; the grid is read back from the axis columns.

use std::path::{Path, PathBuf};

use super::figures::{figures, Table};
use super::{Axis, Report};
use crate::Failure;

/// Most controllers a sweep's point may have (each draws figures of its own).
const MAX_CONTROLLERS: usize = 64;

/// Most rows the shards may hold together: every point of the largest grid with
/// [`MAX_CONTROLLERS`] controllers.
const MAX_ROWS: usize = super::MAX_POINTS * MAX_CONTROLLERS;

/// Most bytes read from one shard CSV, and from one of its lines: a file past them is not a
/// shard icc wrote (a row is a few hundred bytes).
const MAX_SHARD_BYTES: u64 = 4 << 30;
const MAX_LINE_BYTES: usize = 1 << 20;

/// Most values an axis may have, as `--vary` allows.
const MAX_AXIS_VALUES: usize = 10_000;

/// One shard's CSV: its header line and rows (split into cells), from `path`, a regular file
/// (never a device or FIFO, which could block or never end), read line by line.
fn read(path: &Path) -> Result<(String, Vec<Vec<String>>), String> {
    use std::io::BufRead;
    let shown = path.display();
    let meta = std::fs::metadata(path).map_err(|e| format!("{shown}: {e}"))?;
    if !meta.is_file() {
        return Err(format!("{shown}: not a regular file"));
    }
    if meta.len() > MAX_SHARD_BYTES {
        return Err(format!(
            "{shown}: {} bytes, more than a shard holds ({MAX_SHARD_BYTES})",
            meta.len()
        ));
    }
    let file = std::fs::File::open(path).map_err(|e| format!("{shown}: {e}"))?;
    use std::io::Read;
    let mut lines = std::io::BufReader::new(file.take(MAX_SHARD_BYTES))
        .lines()
        .take(MAX_ROWS + 2)
        .map(|l| {
            let l = l.map_err(|e| format!("{shown}: {e}"))?;
            if l.len() > MAX_LINE_BYTES {
                return Err(format!(
                    "{shown}: a line of {} bytes is not a sweep row",
                    l.len()
                ));
            }
            Ok(l)
        });
    let header = lines
        .next()
        .transpose()?
        .filter(|h| h.starts_with("point,"))
        .ok_or_else(|| format!("{shown}: not a sweep CSV (no `point,…` header)"))?;
    let width = header.split(',').count();
    let rows: Vec<Vec<String>> = lines
        .enumerate()
        .filter(|(_, l)| l.as_ref().map_or(true, |l| !l.is_empty()))
        .map(|(i, l)| {
            let l = l?;
            let cells: Vec<String> = l.split(',').map(String::from).collect();
            if cells.len() == width {
                Ok(cells)
            } else {
                Err(format!(
                    "{}:{}: {} cells where the header has {width}",
                    path.display(),
                    i + 2,
                    cells.len()
                ))
            }
        })
        .collect::<Result<_, String>>()?;
    if rows.len() > MAX_ROWS {
        return Err(format!("{shown}: more than {MAX_ROWS} rows"));
    }
    Ok((header, rows))
}

/// Merges the shard CSVs `inputs` into `out/sweep.csv` and draws the figures there.
pub fn merge(inputs: &[PathBuf], out: &Path) -> Result<Report, Failure> {
    let Some(first) = inputs.first() else {
        return Err("--merge needs at least one shard CSV".into());
    };
    let (header, mut rows) = read(first)?;
    for path in &inputs[1..] {
        let (h, r) = read(path)?;
        if h != header {
            return Err(format!(
                "{} has the columns {h} where {} has {header}: shards of different sweeps",
                path.display(),
                first.display()
            )
            .into());
        }
        rows.extend(r);
    }
    let cols: Vec<&str> = header.split(',').collect();
    let Some(controller_col) = cols.iter().position(|c| *c == "controller") else {
        return Err(format!("{}: no `controller` column", first.display()).into());
    };
    let point = |r: &[String]| -> Result<usize, String> {
        r[0].parse()
            .map_err(|_| format!("`{}` is not a point index", r[0]))
    };
    let mut keyed: Vec<(usize, Vec<String>)> = rows
        .into_iter()
        .map(|r| Ok((point(&r)?, r)))
        .collect::<Result<_, String>>()?;
    // Stable: each point's rows keep their shard's (the scenario's) controller order.
    keyed.sort_by_key(|(k, _)| *k);
    if keyed.is_empty() {
        return Err(
            "the shards hold no point: nothing to merge (an empty shard alone is not a sweep)"
                .into(),
        );
    }
    let axes = grid(&cols[1..controller_col], &keyed)?;
    let (controllers, points) = check_complete(&keyed, controller_col, &axes)?;
    whole_grid(&cols, &keyed, points)?;
    let csv = out.join("sweep.csv");
    let mut text = header.clone();
    text.push('\n');
    for (_, r) in &keyed {
        text.push_str(&r.join(","));
        text.push('\n');
    }
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    std::fs::write(&csv, text).map_err(|e| format!("cannot write {}: {e}", csv.display()))?;
    let rms = cols.iter().position(|c| c.starts_with("rms."));
    let figures = match rms {
        Some(col) => {
            let value = |r: &[String]| r[col].parse().unwrap_or(f64::NAN);
            let table = Table {
                scenario: "merged sweep",
                output: &cols[col]["rms.".len()..],
                axes: &axes,
                controllers: controllers
                    .iter()
                    .map(|name| {
                        let cells = keyed
                            .iter()
                            .filter(|(_, r)| r[controller_col] == *name)
                            .map(|(_, r)| (axis_values(r, axes.len()), value(r)))
                            .collect();
                        (name.clone(), cells)
                    })
                    .collect(),
            };
            figures(&table, out)?
        }
        None => Vec::new(),
    };
    Ok(Report {
        csv,
        figures,
        // Complete: every point once, each with every controller.
        points: keyed.len() / controllers.len().max(1),
    })
}

/// The grid read back from the rows is the whole grid every shard was cut from (its
/// `grid_points` column): shards 0–2 of four on a one-axis grid hold a complete-looking grid of
/// three points, and only the recorded size shows the fourth is missing.
fn whole_grid(cols: &[&str], rows: &[(usize, Vec<String>)], read: usize) -> Result<(), String> {
    let Some(col) = cols.iter().position(|c| *c == "grid_points") else {
        return Err(
            "the shards have no `grid_points` column: written by an older icc, run them again"
                .into(),
        );
    };
    for (k, r) in rows {
        let whole: usize = r[col]
            .parse()
            .map_err(|_| format!("point {k}: `{}` is not a number of grid points", r[col]))?;
        if whole != read {
            return Err(format!(
                "the shards were cut from a grid of {whole} points but hold {read}: a shard is missing (give every `--shard i/N` of the sweep)"
            ));
        }
    }
    Ok(())
}

/// A row's axis values (the cells after `point`).
fn axis_values(r: &[String], n: usize) -> Vec<f64> {
    r[1..=n]
        .iter()
        .map(|v| v.parse().unwrap_or(f64::NAN))
        .collect()
}

/// The grid's axes, read back from the rows: each axis' values in the order the points (sorted
/// by index, the last axis fastest) first show them.
fn grid(names: &[&str], rows: &[(usize, Vec<String>)]) -> Result<Vec<Axis>, String> {
    names
        .iter()
        .enumerate()
        .map(|(a, name)| {
            let setting = ic_host::settings::ALL
                .into_iter()
                .find(|s| s.name == *name && s.sweep)
                .ok_or_else(|| format!("`{name}` is not a setting a sweep varies"))?;
            let mut values: Vec<f64> = Vec::new();
            let mut seen = std::collections::HashSet::new();
            for (_, r) in rows {
                let v: f64 = r[1 + a]
                    .parse()
                    .map_err(|_| format!("`{}` is not a value of {name}", r[1 + a]))?;
                if seen.insert(v.to_bits()) {
                    values.push(v);
                    if values.len() > MAX_AXIS_VALUES {
                        return Err(format!(
                            "axis `{name}` has more than {MAX_AXIS_VALUES} values: not a sweep icc ran"
                        ));
                    }
                }
            }
            Ok(Axis {
                setting,
                values,
                dim: None,
            })
        })
        .collect()
}

/// Checks that the rows hold every point of the grid once, each point with the same
/// controllers and the axis values its index decodes to; returns the controllers and the
/// number of points.
fn check_complete(
    rows: &[(usize, Vec<String>)],
    controller_col: usize,
    axes: &[Axis],
) -> Result<(Vec<String>, usize), String> {
    let grid = super::Grid::new(axes)?;
    let mut controllers: Vec<String> = Vec::new();
    for (_, r) in rows.iter().take_while(|(k, _)| *k == rows[0].0) {
        controllers.push(r[controller_col].clone());
    }
    if controllers.len() > MAX_CONTROLLERS {
        return Err(format!(
            "point {} has {} controllers, more than a sweep runs ({MAX_CONTROLLERS})",
            rows[0].0,
            controllers.len()
        ));
    }
    let per_point = controllers.len().max(1);
    if rows.len() != grid.len * per_point {
        let mut present: Vec<usize> = rows.iter().map(|(k, _)| *k).collect();
        present.dedup();
        let missing: Vec<String> = (0..grid.len)
            .filter(|k| present.binary_search(k).is_err())
            .take(5)
            .map(|k| k.to_string())
            .collect();
        return Err(format!(
            "the shards hold {} rows where the grid of {} points × {per_point} controller(s) has {}{}",
            rows.len(),
            grid.len,
            grid.len * per_point,
            if missing.is_empty() {
                " (a point appears twice: the same shard given twice?)".to_string()
            } else {
                format!("; missing points {}", missing.join(", "))
            }
        ));
    }
    for (chunk, k) in rows.chunks(per_point).zip(0..) {
        let names: Vec<&String> = chunk.iter().map(|(_, r)| &r[controller_col]).collect();
        if chunk.iter().any(|(p, _)| *p != k)
            || names.iter().zip(&controllers).any(|(a, b)| *a != b)
        {
            return Err(format!(
                "point {k} is missing, repeated or has other controllers than point 0"
            ));
        }
        let decoded = grid.point(k);
        if axis_values(&chunk[0].1, axes.len())
            .iter()
            .zip(&decoded)
            .any(|(a, b)| a.to_bits() != b.to_bits())
        {
            return Err(format!(
                "point {k}'s settings are not the grid's: shards of different sweeps"
            ));
        }
    }
    Ok((controllers, grid.len))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Writes a shard CSV of a one-axis grid of `whole` points holding `points`.
    fn shard(dir: &Path, name: &str, whole: usize, points: &[usize]) -> PathBuf {
        let mut text = String::from("point,q,controller,rms.y,grid_points\n");
        for &k in points {
            text.push_str(&format!("{k},{},c,0.5,{whole}\n", 0.01 * (k + 1) as f64));
        }
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        path
    }

    /// A merge is refused unless the shards cover the grid they were cut from: shards 0–2 of
    /// a four-point, one-axis sweep (`--shard i/4`) look like a complete grid of three points;
    /// an empty shard alone holds nothing.
    #[test]
    fn shards_that_do_not_cover_the_grid_are_refused() {
        let dir = std::env::temp_dir().join(format!("icc-merge-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let parts: Vec<PathBuf> = (0..4)
            .map(|i| shard(&dir, &format!("s{i}.csv"), 4, &[i]))
            .collect();
        let out = dir.join("out");
        let err = merge(&parts[..3], &out).unwrap_err();
        assert_eq!(err.exit_code(), 1, "the user's shards");
        assert!(
            err.to_string().contains("grid of 4 points but hold 3"),
            "{err}"
        );
        let empty = shard(&dir, "empty.csv", 2, &[]);
        let err = merge(&[empty], &out).unwrap_err().to_string();
        assert!(err.contains("no point"), "{err}");
        let report = merge(&parts, &out).unwrap();
        assert_eq!(report.points, 4);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
