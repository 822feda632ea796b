//! Pictures and plots of isocorr results. Kept out of the core library so
//! that its users do not compile a plotting stack.
//!
//! Text needs a TrueType font: `ISOCORR_FONT` if set, else DejaVu Sans
//! from the usual system places (Debian: `fonts-dejavu-core`).
#![warn(missing_docs)]

mod html;
mod picture;

pub use html::{pair_html, HtmlMap};

pub use picture::{
    camera, graph_colours, render_pair, spread_colours, write_pair_png, ErrorPanel, MeshRef,
    PairPicture, View,
};

use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// A plot could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No font for the labels.
    #[error("no TrueType font found for plot labels (looked at {0:?}); install fonts-dejavu-core or set ISOCORR_FONT")]
    NoFont(Vec<PathBuf>),
    /// Drawing or encoding failed.
    #[error("cannot draw {path}: {message}")]
    Draw {
        /// The output.
        path: PathBuf,
        /// Why.
        message: String,
    },
}

const FONT_PLACES: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/Library/Fonts/Arial.ttf",
];

/// Register the label font once per process. `register_font` needs the
/// bytes for the whole program's life, so they are leaked, once.
pub(crate) fn ensure_font() -> Result<(), RenderError> {
    static DONE: OnceLock<Result<(), Vec<PathBuf>>> = OnceLock::new();
    DONE.get_or_init(|| {
        let mut places: Vec<PathBuf> = std::env::var_os("ISOCORR_FONT")
            .map(PathBuf::from)
            .into_iter()
            .collect();
        places.extend(FONT_PLACES.iter().map(PathBuf::from));
        for p in &places {
            if let Ok(bytes) = std::fs::read(p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return Ok(());
                }
            }
        }
        Err(places)
    })
    .clone()
    .map_err(RenderError::NoFont)
}

/// One curve of a plot.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// (x, y) points, x increasing.
    pub points: Vec<(f64, f64)>,
    /// Draw dashed (e.g. a baseline).
    pub dashed: bool,
}

/// Cumulative Princeton error curves: x = geodesic error / sqrt(area) in
/// [0, 0.25], y = % of correspondences with at most that error. Writes a
/// `width × height` PNG.
pub fn princeton_plot(
    path: &Path,
    title: &str,
    series: &[Series],
    width: u32,
    height: u32,
) -> Result<(), RenderError> {
    ensure_font()?;
    let err = |e: &dyn std::fmt::Display| RenderError::Draw {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..0.25, 0.0..100.0)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc("geodesic error / sqrt(area)")
        .y_desc("% of correspondences")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| err(&e))?;
    for (k, s) in series.iter().enumerate() {
        let colour = Palette99::pick(k).to_rgba();
        let style = ShapeStyle::from(colour).stroke_width(2);
        let pts: Vec<(f64, f64)> = s.points.iter().map(|&(x, y)| (x, 100.0 * y)).collect();
        let drawn = if s.dashed {
            chart.draw_series(DashedLineSeries::new(pts, 6, 4, style))
        } else {
            chart.draw_series(LineSeries::new(pts, style))
        }
        .map_err(|e| err(&e))?;
        drawn.label(s.label.clone()).legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
        });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_a_png_of_the_asked_size() {
        if ensure_font().is_err() {
            eprintln!("SKIPPED: no font for plot labels (install fonts-dejavu-core)");
            return;
        }
        let p = std::env::temp_dir().join(format!("isocorr-plot-{}.png", std::process::id()));
        let s = Series {
            label: "test".into(),
            points: (0..=25)
                .map(|k| (k as f64 / 100.0, (k as f64 / 25.0).sqrt()))
                .collect(),
            dashed: false,
        };
        let b = Series {
            dashed: true,
            label: "baseline".into(),
            ..s.clone()
        };
        princeton_plot(&p, "t", &[s, b], 640, 420).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        // IHDR width and height, big-endian, at bytes 16..24
        assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 640);
        assert_eq!(u32::from_be_bytes(bytes[20..24].try_into().unwrap()), 420);
    }
}
