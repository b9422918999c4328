//! The font every figure uses. Plotters lays text out with a TrueType font; icc embeds DejaVu
//! Sans (`compiler/assets/`, under its own free licence) so that SVG and PNG figures render the
//! same on a machine without any fonts installed.

use std::sync::Once;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the embedded font as plotters' `sans-serif` (once per process).
pub fn register_fonts() {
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
