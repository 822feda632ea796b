//! A self-contained HTML page showing a correspondence in 3D: both meshes,
//! rotate and zoom with the mouse, matched bases in shared colours, a click
//! on a base highlights its partner and shows its d_iso, buttons switch
//! between maps. Plain WebGL 1 written for this page (no script library, so
//! nothing to inline or license); the data sit in the page as JSON, so it
//! works offline.

use crate::MeshRef;
use std::fmt::Write as _;

/// One map the page can show.
pub struct HtmlMap<'a> {
    /// Key, e.g. `one_to_one`.
    pub name: &'a str,
    /// Button text.
    pub label: &'a str,
    /// (source vertex, target vertex) pairs.
    pub pairs: &'a [(u32, u32)],
    /// d_iso of each pair in multiples of r.
    pub d_iso_r: &'a [f64],
    /// Colour index of each pair (pairs sharing a source share a colour).
    pub colour: &'a [usize],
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

fn escape(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The page, as one string.
pub fn pair_html(title: &str, source: &MeshRef, target: &MeshRef, maps: &[HtmlMap]) -> String {
    // start in the source's principal-axes view (as the PNG's `auto`)
    let axes = crate::camera(source.positions, crate::View::Auto);
    let mut d = String::from("{\"view\":[");
    for (k, x) in axes.iter().flatten().enumerate() {
        let _ = write!(d, "{}{x:.6}", if k > 0 { "," } else { "" });
    }
    d.push_str("],\"source\":");
    mesh_json(&mut d, source);
    d.push_str(",\"target\":");
    mesh_json(&mut d, target);
    d.push_str(",\"maps\":[");
    for (k, m) in maps.iter().enumerate() {
        if k > 0 {
            d.push(',');
        }
        let _ = write!(
            d,
            "{{\"name\":\"{}\",\"label\":\"{}\",\"pairs\":[",
            m.name, m.label
        );
        for (i, (a, b)) in m.pairs.iter().enumerate() {
            let _ = write!(d, "{}[{a},{b}]", if i > 0 { "," } else { "" });
        }
        d.push_str("],\"d_iso\":[");
        for (i, x) in m.d_iso_r.iter().enumerate() {
            let x = if x.is_finite() { *x } else { 0.0 };
            let _ = write!(d, "{}{x:.5}", if i > 0 { "," } else { "" });
        }
        d.push_str("],\"rank\":[");
        for (i, c) in m.colour.iter().enumerate() {
            let _ = write!(d, "{}{c}", if i > 0 { "," } else { "" });
        }
        d.push_str("]}");
    }
    d.push_str("]}");
    // data first: it holds only numbers and map names, never "TITLE"
    TEMPLATE
        .replacen("DATA", &d, 1)
        .replacen("TITLE", &escape(title), 1)
}
