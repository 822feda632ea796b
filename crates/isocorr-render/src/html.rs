//! A self-contained HTML page showing a correspondence in 3D: both meshes
//! (the target moved onto the source by the caller, one camera for both),
//! rotate and zoom with the mouse, matched bases in shared colours with
//! their numbers on hover, the worst pairs as lines, each map's headline
//! numbers in the bar, a map selector, and a toggle to a dense map's
//! colours. Plain WebGL 1 written for this page (no script library, so
//! nothing to inline or license); the data sit in the page as JSON, so it
//! works offline.

use crate::{MeshRef, SurfaceColours};
use std::fmt::Write as _;

/// One sparse map the page can show.
pub struct HtmlMap<'a> {
    /// Key, e.g. `one_to_one`.
    pub name: &'a str,
    /// Button text.
    pub label: &'a str,
    /// (source vertex, target vertex) pairs.
    pub pairs: &'a [(u32, u32)],
    /// d_iso of each pair in multiples of r.
    pub d_iso_r: &'a [f64],
    /// Ground-truth error of each pair in multiples of r (`None`: unknown);
    /// empty without ground truth.
    pub d_grd_r: &'a [Option<f64>],
    /// Colour index of each pair (pairs sharing a source share a colour).
    pub colour: &'a [usize],
    /// Number of each pair's source base (its index among the source
    /// bases), shown on hover beside both discs.
    pub number: &'a [u32],
    /// Headline measures, e.g. `D_iso 0.378 r · D_grd 0.294 r · Princeton 0.027`.
    pub headline: String,
}

/// A dense map's view: surface colours and what they mean.
pub struct HtmlDense<'a> {
    /// Per-vertex colours (source by position, target through the map).
    pub colours: &'a SurfaceColours,
    /// Per source vertex, the ground-truth error in r (NaN unknown); empty
    /// without one.
    pub error_r: &'a [f64],
    /// Headline measures of the dense map.
    pub headline: String,
    /// What the colours mean (the fill rule for unhit target vertices).
    pub legend: String,
}

/// Everything the page shows.
pub struct HtmlPage<'a> {
    /// Page title.
    pub title: &'a str,
    /// Left mesh.
    pub source: MeshRef<'a>,
    /// Right mesh, already moved onto the source.
    pub target: MeshRef<'a>,
    /// The starting camera (right, up, towards), as in the PNG.
    pub camera: [[f64; 3]; 3],
    /// What the alignment did, for the legend.
    pub alignment: String,
    /// The sparse maps, in selector order; the first is shown first.
    pub maps: Vec<HtmlMap<'a>>,
    /// The dense map, when the result has one.
    pub dense: Option<HtmlDense<'a>>,
}

const TEMPLATE: &str = include_str!("viewer.html");

fn mesh_json(s: &mut String, m: &MeshRef) {
    s.push_str("{\"positions\":[");
    for (i, p) in m.positions.iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        // 7 significant digits: below a pixel at any zoom we allow
        let _ = write!(
            s,
            "{:.6e},{:.6e},{:.6e}",
            p[0] as f32, p[1] as f32, p[2] as f32
        );
    }
    s.push_str("],\"faces\":[");
    for (i, f) in m.faces.iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        let _ = write!(s, "{},{},{}", f[0], f[1], f[2]);
    }
    s.push_str("]}");
}

/// A JSON string literal (quotes, backslashes, control characters and `<`
/// escaped: the data sit inside a `<script>` element).
fn json_str(t: &str) -> String {
    let mut s = String::from("\"");
    for c in t.chars() {
        match c {
            '"' => s.push_str("\\\""),
            '\\' => s.push_str("\\\\"),
            '<' => s.push_str("\\u003c"),
            c if (c as u32) < 0x20 => {
                let _ = write!(s, "\\u{:04x}", c as u32);
            }
            c => s.push(c),
        }
    }
    s.push('"');
    s
}

fn list<T>(s: &mut String, items: impl IntoIterator<Item = T>, f: impl Fn(&mut String, T)) {
    s.push('[');
    for (i, x) in items.into_iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        f(s, x);
    }
    s.push(']');
}

fn finite_or_null(s: &mut String, x: f64) {
    if x.is_finite() {
        let _ = write!(s, "{x:.5}");
    } else {
        s.push_str("null");
    }
}

fn escape(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The page, as one string.
pub fn pair_html(page: &HtmlPage) -> String {
    let mut d = String::from("{\"view\":");
    list(&mut d, page.camera.iter().flatten(), |s, x| {
        let _ = write!(s, "{x:.6}");
    });
    let _ = write!(d, ",\"alignment\":{}", json_str(&page.alignment));
    d.push_str(",\"source\":");
    mesh_json(&mut d, &page.source);
    d.push_str(",\"target\":");
    mesh_json(&mut d, &page.target);
    d.push_str(",\"maps\":");
    list(&mut d, &page.maps, |d, m| {
        let _ = write!(
            d,
            "{{\"name\":{},\"label\":{},\"headline\":{},\"pairs\":",
            json_str(m.name),
            json_str(m.label),
            json_str(&m.headline)
        );
        list(d, m.pairs, |s, (a, b)| {
            let _ = write!(s, "[{a},{b}]");
        });
        d.push_str(",\"d_iso\":");
        list(d, m.d_iso_r, |s, x| finite_or_null(s, *x));
        d.push_str(",\"d_grd\":");
        if m.d_grd_r.is_empty() {
            d.push_str("null");
        } else {
            list(d, m.d_grd_r, |s, x| {
                finite_or_null(s, x.unwrap_or(f64::NAN))
            });
        }
        d.push_str(",\"rank\":");
        list(d, m.colour, |s, c| {
            let _ = write!(s, "{c}");
        });
        d.push_str(",\"number\":");
        list(d, m.number, |s, c| {
            let _ = write!(s, "{c}");
        });
        d.push('}');
    });
    d.push_str(",\"dense\":");
    match &page.dense {
        None => d.push_str("null"),
        Some(x) => {
            let _ = write!(
                d,
                "{{\"headline\":{},\"legend\":{},\"source\":",
                json_str(&x.headline),
                json_str(&x.legend)
            );
            list(&mut d, x.colours.source.iter().flatten(), |s, c| {
                let _ = write!(s, "{c}");
            });
            d.push_str(",\"target\":");
            list(&mut d, x.colours.target.iter().flatten(), |s, c| {
                let _ = write!(s, "{c}");
            });
            d.push_str(",\"error\":");
            if x.error_r.is_empty() {
                d.push_str("null");
            } else {
                list(&mut d, x.error_r, |s, e| finite_or_null(s, *e));
            }
            d.push('}');
        }
    }
    d.push('}');
    // data first: JSON strings escape '<', so no "TITLE" or "</script>" can
    // appear where the title goes
    TEMPLATE
        .replacen("DATA", &d, 1)
        .replacen("TITLE", &escape(page.title), 1)
}
