//! Pictures and plots of isocorr results. Kept out of the core library so
//! that its users do not compile a plotting stack.
//!
//! Text is set in DejaVu Sans, embedded in the binary (the `dejavu`
//! crate), so labels look the same on every machine and need no system
//! font. PNGs are returned as bytes: the caller writes them (atomically).
#![warn(missing_docs)]

mod dense;
mod frame;
mod html;
mod picture;

pub use dense::{dense_colours, position_colours, DenseColours};
pub use frame::{camera, kabsch, up_axis, Rigid, View};
pub use html::{pair_html, HtmlDense, HtmlMap, HtmlPage};
pub use picture::{
    graph_colours, pair_png, render_pair, spread_colours, ErrorPanel, MeshRef, PairPicture,
    PanelMesh, SurfaceColours,
};

/// The rigid motion (rotation and translation, no mirror) that moves the
/// target onto the source by matched points: a Kabsch fit of the target
/// vertices of `pairs` (source vertex, target vertex) to their source
/// vertices. Pictures apply it to the target so that one camera shows both
/// shapes from the same side. `None` when the pairs do not fix a rotation
/// (fewer than 3, or all on a line); ids must index the positions.
pub fn align_target(
    source: &[[f64; 3]],
    target: &[[f64; 3]],
    pairs: &[(u32, u32)],
) -> Option<Rigid> {
    let from: Vec<[f64; 3]> = pairs.iter().map(|p| target[p.1 as usize]).collect();
    let to: Vec<[f64; 3]> = pairs.iter().map(|p| source[p.0 as usize]).collect();
    kabsch(&from, &to)
}

use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use std::sync::OnceLock;

/// A picture or plot could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The embedded label font could not be registered (a bug).
    #[error("cannot use the embedded label font: {0}")]
    Font(String),
    /// Drawing or encoding failed.
    #[error("cannot draw {what}: {message}")]
    Draw {
        /// What was being drawn.
        what: &'static str,
        /// Why.
        message: String,
    },
}

/// PNG bytes of a `width × height` RGB image (row-major, 3 bytes a pixel).
pub(crate) fn encode_png(
    what: &'static str,
    width: u32,
    height: u32,
    rgb: Vec<u8>,
) -> Result<Vec<u8>, RenderError> {
    let err = |message: String| RenderError::Draw { what, message };
    let img = image::RgbImage::from_raw(width, height, rgb)
        .ok_or_else(|| err("image buffer of the wrong size".into()))?;
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| err(e.to_string()))?;
    Ok(png)
}

/// Register the embedded label font as plotters' "sans-serif", once per
/// process.
pub(crate) fn ensure_font() -> Result<(), RenderError> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
            .map_err(|_| "DejaVu Sans is not a font ab_glyph can read".to_string())
    })
    .clone()
    .map_err(RenderError::Font)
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
/// [0, 0.25], y = % of correspondences with at most that error. Returns a
/// `width × height` PNG.
pub fn princeton_png(
    title: &str,
    series: &[Series],
    width: u32,
    height: u32,
) -> Result<Vec<u8>, RenderError> {
    ensure_font()?;
    let err = |e: &dyn std::fmt::Display| RenderError::Draw {
        what: "the Princeton plot",
        message: e.to_string(),
    };
    let mut rgb = vec![0u8; 3 * width as usize * height as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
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
    }
    encode_png("the Princeton plot", width, height, rgb)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Decode a PNG into (width, height, RGB bytes).
    pub(crate) fn decode(png: &[u8]) -> (u32, u32, Vec<u8>) {
        let img = image::load_from_memory_with_format(png, image::ImageFormat::Png)
            .unwrap()
            .to_rgb8();
        (img.width(), img.height(), img.into_raw())
    }

    /// Dark pixels (all channels below 100) in rows `rows` of an RGB image.
    pub(crate) fn dark_pixels(w: u32, rgb: &[u8], rows: std::ops::Range<u32>) -> usize {
        rows.flat_map(|y| (0..w).map(move |x| 3 * (y * w + x) as usize))
            .filter(|&k| rgb[k..k + 3].iter().all(|&c| c < 100))
            .count()
    }

    #[test]
    fn plot_has_labels_without_any_system_font() {
        // no skip: the font is embedded, so this holds on any machine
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
        let png = princeton_png("t", &[s, b], 640, 420).unwrap();
        let (w, h, rgb) = decode(&png);
        assert_eq!((w, h), (640, 420));
        // the x-axis description sits in the bottom 25 rows, below the
        // axis and its tick marks: only text draws black there
        assert!(
            dark_pixels(w, &rgb, h - 25..h) > 50,
            "no text under the x axis"
        );
    }

    #[test]
    fn one_image_crate_in_the_build() {
        // plotters' own PNG encoder pulled a second `image` (0.24) into the
        // build; we encode with ours. Read the lock file of the workspace.
        let lock =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../Cargo.lock"))
                .unwrap();
        let images = lock.matches("\nname = \"image\"\n").count();
        assert_eq!(images, 1, "versions of the image crate in Cargo.lock");
    }
}
