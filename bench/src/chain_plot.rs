//! The figure of the generated RNEA's cost against chain length (`icc-bench --plot`).

/// The median cost of `chainN.rnea` against N, with the least-squares line through the origin
/// (the linear growth the unrolled RNEA should show); written as `PATH` (SVG) and beside it as
/// PNG.
pub fn plot_chains(
    results: &serde_json::Map<String, serde_json::Value>,
    path: &std::path::Path,
) -> Result<(), String> {
    let points: Vec<(f64, f64)> = [3, 6, 12, 24]
        .iter()
        .filter_map(|n| {
            let t = results.get(&format!("chain{n}.rnea"))?["median_ns"].as_f64()?;
            Some((f64::from(*n), t))
        })
        .collect();
    if points.is_empty() {
        return Err("no chainN.rnea ops ran (check --filter)".into());
    }
    let slope = points.iter().map(|(n, t)| n * t).sum::<f64>()
        / points.iter().map(|(n, _)| n * n).sum::<f64>();
    let dir = path.parent().unwrap_or(std::path::Path::new("."));
    let stem = path.file_stem().map_or("chain_rnea_cost".into(), |s| {
        s.to_string_lossy().into_owned()
    });
    icc::plotting::save(&ChainCost { points, slope }, dir, &stem, (640, 400))?;
    Ok(())
}

/// The figure of [`plot_chains`].
struct ChainCost {
    points: Vec<(f64, f64)>,
    slope: f64,
}

impl icc::plotting::Draw for ChainCost {
    fn draw<DB: plotters::prelude::DrawingBackend>(
        &self,
        root: plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), icc::Failure> {
        use plotters::prelude::*;
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let top = self.points.iter().map(|p| p.1).fold(0.0, f64::max) * 1.15;
        root.fill(&WHITE).map_err(err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "generated RNEA: time per call against chain length",
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..26.0, 0.0..top)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("links N")
            .y_desc("median ns per call")
            .draw()
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                [(0.0, 0.0), (26.0, 26.0 * self.slope)],
                BLACK.stroke_width(1),
            ))
            .map_err(err)?
            .label(format!("{:.1} ns per link", self.slope))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], BLACK));
        let blue = RGBColor(0, 114, 178);
        chart
            .draw_series(
                self.points
                    .iter()
                    .map(|&p| Circle::new(p, 4, blue.filled())),
            )
            .map_err(err)?
            .label("measured")
            .legend(move |(x, y)| Circle::new((x + 7, y), 4, blue.filled()));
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
