//! The sweep's figures: per controller, the RMS error of the first output over the grid, a
//! heatmap for two axes and a curve for one (log scale, as errors span decades when a setting
//! destabilises the loop). Drawn from the table that `sweep.csv` holds, so that a merge of
//! shards draws the same figures as the unsharded run.

use std::path::{Path, PathBuf};

use super::Axis;

/// One grid point's axis values and the value drawn there.
pub(super) type Cell = (Vec<f64>, f64);

/// What the figures are drawn from: the grid's axes, and per controller its (point's axis
/// values, RMS error of `output`) cells.
pub(super) struct Table<'a> {
    /// The scenario's name, for the titles.
    pub scenario: &'a str,
    /// The output whose RMS error is drawn.
    pub output: &'a str,
    /// The grid.
    pub axes: &'a [Axis],
    /// (controller, its cells), in the CSV's order.
    pub controllers: Vec<(String, Vec<Cell>)>,
}

/// Writes the figures of `table` into `out`.
pub(super) fn figures(table: &Table<'_>, out: &Path) -> Result<Vec<PathBuf>, crate::Failure> {
    let axes = table.axes;
    if axes.is_empty() || axes.len() > 2 {
        return Ok(Vec::new());
    }
    let output = table.output;
    let mut written = Vec::new();
    for (name, cells) in &table.controllers {
        let stem = format!("sweep_rms_{output}_{name}");
        let finite: Vec<f64> = cells
            .iter()
            .map(|c| c.1)
            .filter(|v| v.is_finite() && *v > 0.0)
            .collect();
        if finite.is_empty() {
            continue;
        }
        let lo = finite.iter().copied().fold(f64::INFINITY, f64::min).log10();
        let hi = finite
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
            .log10()
            .max(lo + 1e-9);
        let title = if axes.len() == 2 {
            format!(
                "{} — {name}: RMS error of {output}, {:.3} (dark) to {:.3} (yellow), log scale",
                table.scenario,
                10f64.powf(lo),
                10f64.powf(hi)
            )
        } else {
            format!("{} — {name}: log₁₀ RMS error of {output}", table.scenario)
        };
        let cells = Cells {
            title: &title,
            axes,
            cells,
            range: (lo, hi),
        };
        written.extend(crate::plotting::save(&cells, out, &stem, (720, 480))?);
    }
    Ok(written)
}

/// The values of one controller over the grid, ready to draw.
struct Cells<'a> {
    title: &'a str,
    axes: &'a [Axis],
    cells: &'a [(Vec<f64>, f64)],
    /// log₁₀ of the smallest and largest finite value.
    range: (f64, f64),
}

/// A curve (one axis) or a heatmap (two axes).
impl crate::plotting::Draw for Cells<'_> {
    fn draw<DB: plotters::prelude::DrawingBackend>(
        &self,
        root: plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), crate::Failure> {
        use plotters::prelude::*;
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        root.fill(&WHITE).map_err(err)?;
        if self.axes.len() == 1 {
            self.curve(&root)?;
        } else {
            self.heatmap(&root)?;
        }
        root.present().map_err(err)?;
        Ok(())
    }
}

/// An axis' name with the SI unit its values are in (`min_interval [s]`).
fn axis_label(axis: &Axis) -> String {
    use ic_host::settings::Quantity;
    let unit = match axis.setting.quantity {
        Quantity::Time => " [s]",
        Quantity::Rate => " [1/s]",
        Quantity::Threshold => " [SI: the trigger state's unit]",
        _ => "",
    };
    format!("{}{unit}", axis.name())
}

impl Cells<'_> {
    /// The log₁₀ RMS over the one axis.
    fn curve<DB: plotters::prelude::DrawingBackend>(
        &self,
        root: &plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), crate::Failure> {
        use plotters::prelude::*;
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let (lo, hi) = self.range;
        let xs = &self.axes[0].values;
        let (x0, x1) = (xs[0].min(xs[xs.len() - 1]), xs[0].max(xs[xs.len() - 1]));
        let mut chart = ChartBuilder::on(root)
            .caption(self.title, ("sans-serif", 16))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1.max(x0 + 1e-12), (lo - 0.1)..(hi + 0.1))
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(axis_label(&self.axes[0]))
            .y_desc("log10 rms")
            .draw()
            .map_err(err)?;
        let pts: Vec<(f64, f64)> = self
            .cells
            .iter()
            .filter(|c| c.1.is_finite() && c.1 > 0.0)
            .map(|c| (c.0[0], c.1.log10()))
            .collect();
        let blue = RGBColor(0, 114, 178);
        chart
            .draw_series(LineSeries::new(pts.clone(), blue))
            .map_err(err)?;
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 3, blue.filled())))
            .map_err(err)?;
        Ok(())
    }

    /// The cells over two axes, ticks at the cells' centres, with a colour bar of log₁₀ RMS.
    fn heatmap<DB: plotters::prelude::DrawingBackend>(
        &self,
        root: &plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), crate::Failure> {
        use plotters::prelude::*;
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let (lo, hi) = self.range;
        let (width, _) = root.dim_in_pixel();
        let (main, bar) = root.split_horizontally(width.saturating_sub(110));
        let (ax, ay) = (&self.axes[0].values, &self.axes[1].values);
        let (nx, ny) = (ax.len(), ay.len());
        let mut chart = ChartBuilder::on(&main)
            .caption(self.title, ("sans-serif", 14))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(-0.5..nx as f64 - 0.5, -0.5..ny as f64 - 0.5)
            .map_err(err)?;
        // Ticks at whole positions are the cells' centres; a label only where one falls.
        let at = |values: &[f64], v: f64| {
            let k = v.round();
            ((v - k).abs() < 1e-6 && k >= 0.0)
                .then(|| values.get(k as usize).map(|x| format!("{x:.3}")))
                .flatten()
                .unwrap_or_default()
        };
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(axis_label(&self.axes[0]))
            .y_desc(axis_label(&self.axes[1]))
            .x_labels(nx.min(10) + 1)
            .y_labels(ny.min(10) + 1)
            .x_label_formatter(&|v| at(ax, *v))
            .y_label_formatter(&|v| at(ay, *v))
            .draw()
            .map_err(err)?;
        chart
            .draw_series(self.cells.iter().enumerate().map(|(idx, c)| {
                let (ix, iy) = ((idx / ny) as f64, (idx % ny) as f64);
                let colour = if c.1.is_finite() && c.1 > 0.0 {
                    ramp((c.1.log10() - lo) / (hi - lo))
                } else {
                    RGBColor(120, 120, 120)
                };
                Rectangle::new(
                    [(ix - 0.5, iy - 0.5), (ix + 0.5, iy + 0.5)],
                    colour.filled(),
                )
            }))
            .map_err(err)?;
        let mut scale = ChartBuilder::on(&bar)
            .margin_top(40)
            .margin_bottom(52)
            .margin_right(10)
            .y_label_area_size(55)
            .build_cartesian_2d(0.0..1.0, lo..hi)
            .map_err(err)?;
        scale
            .configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc("log10 rms")
            .draw()
            .map_err(err)?;
        let steps = 64;
        scale
            .draw_series((0..steps).map(|k| {
                let (a, b) = (k as f64 / steps as f64, (k + 1) as f64 / steps as f64);
                let (ya, yb) = (lo + a * (hi - lo), lo + b * (hi - lo));
                Rectangle::new([(0.0, ya), (1.0, yb)], ramp((a + b) / 2.0).filled())
            }))
            .map_err(err)?;
        Ok(())
    }
}

/// A perceptually ordered ramp from dark blue (0) through green to yellow (1).
fn ramp(t: f64) -> plotters::style::RGBColor {
    let t = t.clamp(0.0, 1.0);
    let stops = [
        (68.0, 1.0, 84.0),
        (33.0, 145.0, 140.0),
        (253.0, 231.0, 37.0),
    ];
    let (a, b, f) = if t < 0.5 {
        (stops[0], stops[1], t * 2.0)
    } else {
        (stops[1], stops[2], (t - 0.5) * 2.0)
    };
    let mix = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
    plotters::style::RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}
