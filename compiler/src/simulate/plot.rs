//! The figures of a run: one SVG and PNG per quantity, all controllers overlaid.

use std::path::{Path, PathBuf};

use super::trace::{Column, Trace};
use crate::ir::{self, Model, Scenario};
use crate::Failure;

/// One figure to draw: its file stem, its y-axis label, and its series (legend label, column).
type Spec = (String, String, Vec<(String, Column)>);

/// One SVG per quantity, all controllers overlaid: outputs with references and event marks,
/// inputs, estimated vs true parameters, open-loop intervals.
pub fn plot(
    model: &Model,
    sc: &Scenario,
    traces: &[(ir::ControllerId, Trace)],
    out: &Path,
) -> Result<Vec<PathBuf>, Failure> {
    let p = model.scenario_plant(sc);
    let mut figures: Vec<Spec> = Vec::new();
    let axis = |name: &str, unit: Option<&String>| match unit.filter(|u| !u.is_empty()) {
        Some(u) => format!("{name} [{u}]"),
        None => name.to_string(),
    };
    for (i, o) in p.outputs.iter().enumerate() {
        figures.push((
            format!("output_{o}"),
            axis(o, p.units.outputs.get(i)),
            vec![
                ("reference".into(), Column::Reference(i)),
                ("".into(), Column::Output(i)),
            ],
        ));
    }
    for (j, u) in p.inputs.iter().enumerate() {
        figures.push((
            format!("input_{u}"),
            axis(u, p.units.inputs.get(j)),
            vec![("".into(), Column::Input(j))],
        ));
    }
    let estimated: Vec<usize> = sc
        .controllers
        .iter()
        .flat_map(|&ci| {
            model.controllers[ci]
                .estimator
                .iter()
                .flat_map(|e| e.estimated.clone())
        })
        .collect();
    let mut seen = Vec::new();
    for pi in estimated {
        if seen.contains(&pi) {
            continue;
        }
        seen.push(pi);
        let name = &p.params[pi].name;
        figures.push((
            format!("param_{name}"),
            axis(name, p.units.params.get(pi)),
            vec![
                ("true".into(), Column::ParamTruth(pi)),
                ("".into(), Column::ParamEstimate(pi)),
            ],
        ));
    }
    figures.push((
        "open_loop_interval".into(),
        "open-loop interval [s]".into(),
        vec![("".into(), Column::OpenLoopInterval)],
    ));
    // The figures are independent: drawn in parallel, listed in their fixed order.
    use rayon::prelude::*;
    let drawn: Vec<Result<Vec<PathBuf>, Failure>> = figures
        .par_iter()
        .map(|(stem, y_label, series)| {
            let mut lo = f64::INFINITY;
            let mut hi = f64::NEG_INFINITY;
            for (_, tr) in traces {
                for &(_, col) in series.iter().filter(|(_, col)| tr.has(*col)) {
                    for v in tr.get(col)? {
                        if v.is_finite() {
                            lo = lo.min(v);
                            hi = hi.max(v);
                        }
                    }
                }
            }
            if !lo.is_finite() {
                return Ok(Vec::new());
            }
            let figure = Figure {
                title: format!("{} — {stem}", sc.name),
                y_label,
                duration: sc.duration,
                range: (lo, hi),
                series,
                traces,
                model,
                event_marks: stem.starts_with("output_"),
            };
            crate::plotting::save(&figure, out, stem, (900, 420)).map(Vec::from)
        })
        .collect();
    let mut written = Vec::new();
    for d in drawn {
        written.extend(d?);
    }
    // Box plots of |y − w| per output over each named window, one box per controller and
    // window (the steady-state error distributions of Figs. 4.17–4.19).
    if !sc.windows.is_empty() {
        for (oi, o) in p.outputs.iter().enumerate() {
            let mut boxes = Vec::new();
            for (ci, tr) in traces {
                let t = tr.get(Column::Time)?;
                let (y, r) = tr.output(oi)?;
                for w in &sc.windows {
                    let e: Vec<f64> = (0..t.len())
                        .filter(|&i| t[i] >= w.from && t[i] < w.to)
                        .map(|i| (y[i] - r[i]).abs())
                        .filter(|v| v.is_finite())
                        .collect();
                    if let Some(q) = Spread::of(e) {
                        boxes.push((format!("{} {}", model.controllers[*ci].name, w.name), q));
                    }
                }
            }
            if boxes.is_empty() {
                continue;
            }
            let chart = BoxChart {
                title: format!("{} — |{o} − reference| per window", sc.name),
                boxes: &boxes,
            };
            written.extend(crate::plotting::save(
                &chart,
                out,
                &format!("box_{o}"),
                (900, 420),
            )?);
        }
    }
    Ok(written)
}

/// Minimum, quartiles and maximum of a sample.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Spread {
    min: f64,
    q1: f64,
    median: f64,
    q3: f64,
    max: f64,
}

impl Spread {
    /// Of a non-empty sample (linear interpolation between order statistics).
    fn of(mut v: Vec<f64>) -> Option<Spread> {
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let at = |p: f64| {
            let x = p * (v.len() - 1) as f64;
            let (i, f) = (x.floor() as usize, x.fract());
            v[i] + f * (v[(i + 1).min(v.len() - 1)] - v[i])
        };
        Some(Spread {
            min: v[0],
            q1: at(0.25),
            median: at(0.5),
            q3: at(0.75),
            max: v[v.len() - 1],
        })
    }
}

/// Box plots side by side: box from Q1 to Q3, a line at the median, whiskers to min and max.
struct BoxChart<'a> {
    title: String,
    boxes: &'a [(String, Spread)],
}

impl crate::plotting::Draw for BoxChart<'_> {
    fn draw<DB: plotters::prelude::DrawingBackend>(
        &self,
        root: plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), Failure> {
        use plotters::prelude::*;
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        root.fill(&WHITE).map_err(err)?;
        let top = self
            .boxes
            .iter()
            .map(|b| b.1.max)
            .fold(0.0f64, f64::max)
            .max(1e-12)
            * 1.05;
        let n = self.boxes.len();
        let labels: Vec<String> = self.boxes.iter().map(|b| b.0.clone()).collect();
        let mut chart = ChartBuilder::on(&root)
            .caption(&self.title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(-0.5..n as f64 - 0.5, 0.0..top * 1.08)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_label_formatter(&|_| String::new())
            .draw()
            .map_err(err)?;
        // Each box's name above it.
        chart
            .draw_series(labels.iter().enumerate().map(|(k, l)| {
                Text::new(
                    l.clone(),
                    (k as f64 - 0.45, top * 1.06),
                    ("sans-serif", 12).into_font(),
                )
            }))
            .map_err(err)?;
        let blue = RGBColor(0, 114, 178);
        for (k, (_, q)) in self.boxes.iter().enumerate() {
            let (l, c, r) = (k as f64 - 0.25, k as f64, k as f64 + 0.25);
            chart
                .draw_series([
                    Rectangle::new([(l, q.q1), (r, q.q3)], blue.mix(0.3).filled()),
                    Rectangle::new([(l, q.q1), (r, q.q3)], blue.stroke_width(1)),
                ])
                .map_err(err)?;
            chart
                .draw_series([
                    PathElement::new(vec![(l, q.median), (r, q.median)], BLACK.stroke_width(2)),
                    PathElement::new(vec![(c, q.q3), (c, q.max)], BLACK.stroke_width(1)),
                    PathElement::new(vec![(c, q.q1), (c, q.min)], BLACK.stroke_width(1)),
                ])
                .map_err(err)?;
        }
        root.present().map_err(err)?;
        Ok(())
    }
}

/// Each controller's line style: solid, then dashes of (length, gap) pixels.
const DASHES: [Option<(i32, i32)>; 6] = [
    None,
    Some((6, 3)),
    Some((2, 2)),
    Some((10, 3)),
    Some((6, 2)),
    Some((3, 5)),
];

/// A tick label for `v` on an axis whose ticks are about `step` apart: as many decimals as the
/// step needs, and a value that rounds to zero is `0`, never `-0.0`.
fn tick(v: f64, step: f64) -> String {
    let decimals = if step > 0.0 && step.is_finite() {
        (-step.log10().floor()).clamp(0.0, 9.0) as usize
    } else {
        3
    };
    let text = format!("{v:.decimals$}");
    if text
        .trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        text.trim_start_matches('-').to_string()
    } else {
        text
    }
}

/// One figure: every controller's trace of the given columns over the scenario.
struct Figure<'a> {
    title: String,
    /// The quantity and its unit, on the y axis.
    y_label: &'a str,
    duration: f64,
    range: (f64, f64),
    series: &'a [(String, Column)],
    traces: &'a [(ir::ControllerId, Trace)],
    model: &'a Model,
    /// Whether to mark each controller's events along the bottom.
    event_marks: bool,
}

impl crate::plotting::Draw for Figure<'_> {
    fn draw<DB: plotters::prelude::DrawingBackend>(
        &self,
        root: plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), Failure> {
        use plotters::prelude::*;
        let colours = [
            RGBColor(0, 114, 178),
            RGBColor(213, 94, 0),
            RGBColor(0, 158, 115),
            RGBColor(204, 121, 167),
            RGBColor(230, 159, 0),
            RGBColor(86, 180, 233),
        ];
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        root.fill(&WHITE).map_err(err)?;
        let (lo, hi) = self.range;
        let pad = ((hi - lo) * 0.05).max(1e-9);
        let mut chart = ChartBuilder::on(&root)
            .caption(&self.title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(75)
            .build_cartesian_2d(0.0..self.duration, (lo - pad)..(hi + pad))
            .map_err(err)?;
        let step = (hi - lo + 2.0 * pad) / 10.0;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc(self.y_label)
            .y_label_formatter(&|v| tick(*v, step))
            .draw()
            .map_err(err)?;
        for (k, (ci, tr)) in self.traces.iter().enumerate() {
            let t = tr.get(Column::Time)?;
            // At most ~2,000 points per series keep the figures small and readable.
            let stride = (t.len() / 2000).max(1);
            let colour = colours[k % colours.len()];
            // Okabe–Ito colours, and a line style per controller as well, so that the curves
            // stay apart in grey print and for every colour vision.
            let dash = DASHES[k % DASHES.len()];
            for (label, col) in self.series {
                // A labelled series (the reference, the true parameter) is common to every
                // controller of the scenario: drawn once, in black, from the first trace that
                // has it. A controller without the column (an estimate of a controller that
                // estimates nothing) is neither drawn nor listed in the legend.
                let first = self.traces.iter().position(|(_, tr)| tr.has(*col));
                if (!label.is_empty() && first != Some(k)) || !tr.has(*col) {
                    continue;
                }
                let v = tr.get(*col)?;
                let points = t
                    .iter()
                    .zip(&v)
                    .step_by(stride)
                    .filter(|(_, y)| y.is_finite())
                    .map(|(&a, &b)| (a, b));
                if !label.is_empty() {
                    chart
                        .draw_series(LineSeries::new(points, BLACK.stroke_width(1)))
                        .map_err(err)?
                        .label(label.clone())
                        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], BLACK));
                    continue;
                }
                let name = self.model.controllers[*ci].name.clone();
                let style = colour.stroke_width(1);
                match dash {
                    None => {
                        chart
                            .draw_series(LineSeries::new(points, style))
                            .map_err(err)?
                            .label(name)
                            .legend(move |(x, y)| {
                                PathElement::new(vec![(x, y), (x + 15, y)], colour)
                            });
                    }
                    Some((on, off)) => {
                        chart
                            .draw_series(DashedLineSeries::new(points, on, off, style))
                            .map_err(err)?
                            .label(name)
                            .legend(move |(x, y)| {
                                plotters::element::DashedPathElement::new(
                                    vec![(x, y), (x + 18, y)],
                                    on,
                                    off,
                                    style,
                                )
                            });
                    }
                }
            }
            // Event marks: a short tick at the bottom per event (not for CC, whose every sample
            // is an event).
            let events = tr.get(Column::Event)?;
            let count = events.iter().filter(|&&e| e > 0.5).count();
            if self.event_marks && count > 0 && count < 2000 {
                let (y0, h) = (lo - pad, (hi - lo + 2.0 * pad) * 0.04);
                let y0 = y0 + h * k as f64 * 0.5;
                chart
                    .draw_series(
                        t.iter()
                            .zip(&events)
                            .filter(|(_, &e)| e > 0.5)
                            .map(|(&te, _)| {
                                PathElement::new(
                                    vec![(te, y0), (te, y0 + h)],
                                    colour.stroke_width(1),
                                )
                            }),
                    )
                    .map_err(err)?;
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
        root.present().map_err(err)?;
        Ok(())
    }
}

#[cfg(test)]
mod tick_tests {
    use super::tick;

    #[test]
    fn ticks_have_no_negative_zero_and_enough_decimals() {
        assert_eq!(tick(-0.0, 0.1), "0.0");
        assert_eq!(tick(-1e-17, 0.05), "0.00");
        assert_eq!(tick(-0.25, 0.05), "-0.25");
        assert_eq!(tick(12.0, 5.0), "12");
        assert_eq!(tick(0.1234, 0.001), "0.123");
    }
}

#[cfg(test)]
mod tests {
    use super::Spread;

    #[test]
    fn quartiles_of_a_known_sample() {
        // 1..=9: median 5, quartiles at positions 2 and 6 of 0..8, i.e. 3 and 7.
        let q = Spread::of((1..=9).map(f64::from).collect()).unwrap();
        assert_eq!(
            (q.min, q.q1, q.median, q.q3, q.max),
            (1.0, 3.0, 5.0, 7.0, 9.0)
        );
        // Interpolated: 1, 2, 3, 4 → Q1 = 1.75, median 2.5, Q3 = 3.25.
        let q = Spread::of(vec![4.0, 1.0, 3.0, 2.0]).unwrap();
        assert_eq!((q.q1, q.median, q.q3), (1.75, 2.5, 3.25));
        assert!(Spread::of(Vec::new()).is_none());
    }
}
