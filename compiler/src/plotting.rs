//! The font every figure uses. Plotters lays text out with a TrueType font; icc embeds DejaVu
//! Sans (`compiler/assets/`, under its own free licence) so that SVG and PNG figures render the
//! same on a machine without any fonts installed.

use std::sync::Once;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the embedded font as plotters' `sans-serif` (once per process).
fn register_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        for style in [
            plotters::style::FontStyle::Normal,
            plotters::style::FontStyle::Bold,
        ] {
            // The bytes are a valid TrueType font, so registration cannot fail; if it ever did,
            // figures would report the error when they lay out their first label.
            let _ = plotters::style::register_font("sans-serif", style, FONT);
        }
    });
}

/// A figure that draws itself on any plotters backend (so SVG and PNG share one drawing).
pub trait Draw {
    /// Draws on `root`.
    fn draw<DB: plotters::prelude::DrawingBackend>(
        &self,
        root: plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<(), crate::Failure>;
}

/// Writes `figure` as `<stem>.svg` and `<stem>.png` in `out`; returns both paths.
pub fn save(
    figure: &impl Draw,
    out: &std::path::Path,
    stem: &str,
    size: (u32, u32),
) -> Result<[std::path::PathBuf; 2], crate::Failure> {
    use plotters::prelude::{BitMapBackend, IntoDrawingArea, SVGBackend};
    register_fonts();
    let svg = out.join(format!("{stem}.svg"));
    figure
        .draw(SVGBackend::new(&svg, size).into_drawing_area())
        .map_err(|e| format!("{}: {e}", svg.display()))?;
    let png = out.join(format!("{stem}.png"));
    figure
        .draw(BitMapBackend::new(&png, size).into_drawing_area())
        .map_err(|e| format!("{}: {e}", png.display()))?;
    Ok([svg, png])
}
