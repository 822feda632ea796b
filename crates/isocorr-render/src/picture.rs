//! Software rendering of a correspondence: source and target side by side,
//! shaded with a z-buffer, matched bases as discs in colours shared with
//! their partners, and the worst matches as bold lines. No GPU, no display.
//!
//! Hand-written rather than a 3D engine crate: the job is a few hundred
//! thousand triangles into one orthographic image, and the engines need a
//! window or a GPU.

type V3 = [f64; 3];

pub use crate::frame::View;

/// A triangle mesh to draw: #V × 3 positions, #F × 3 indices.
pub struct MeshRef<'a> {
    /// Vertex positions.
    pub positions: &'a [[f64; 3]],
    /// Triangles.
    pub faces: &'a [[u32; 3]],
}

/// What to draw of a correspondence. The target's positions should already
/// be moved onto the source (see [`crate::align_target`]): one camera,
/// chosen on the source, shows both.
pub struct PairPicture<'a> {
    /// Left panel.
    pub source: MeshRef<'a>,
    /// Right panel.
    pub target: MeshRef<'a>,
    /// (source vertex, target vertex, colour) of each matched pair, drawn as
    /// a disc on both sides.
    pub pairs: Vec<(u32, u32, [u8; 3])>,
    /// Per pair (empty: none), a number written beside both discs, so that
    /// a base and its partner can be named even where colours repeat;
    /// target discs matched by several sources list all their numbers.
    pub pair_labels: Vec<u32>,
    /// (source vertex, target vertex, colour) drawn as bold lines across.
    /// They pass behind both figures (drawn on the background only), so a
    /// line never hides a shape.
    pub lines: Vec<(u32, u32, [u8; 3])>,
    /// Per-vertex surface colours (a dense map's picture) instead of grey.
    pub surface_colours: Option<SurfaceColours>,
    /// Image size.
    pub width: u32,
    /// Image size.
    pub height: u32,
    /// Camera (one for both panels, chosen on the source).
    pub view: View,
    /// The up direction (unit, in the source's coordinates); `None`: the
    /// rule of [`crate::up_axis`] on the source.
    pub up: Option<[f64; 3]>,
    /// Lines of text in a band along the bottom of the picture (inside
    /// `height`): what the colours, discs and lines mean.
    pub legend: Vec<String>,
    /// When given, a panel is added below (the image grows by half its
    /// height): one mesh coloured by these per-vertex errors (any unit;
    /// `label` names it), with a colour bar.
    pub error_panel: Option<ErrorPanel>,
}

/// Per-vertex RGB colours of both meshes (`source.len()` = source vertex
/// count, `target.len()` = target vertex count), interpolated across faces.
#[derive(Debug, Clone)]
pub struct SurfaceColours {
    /// Source vertex colours.
    pub source: Vec<[u8; 3]>,
    /// Target vertex colours.
    pub target: Vec<[u8; 3]>,
}

/// Which mesh an error panel colours.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PanelMesh {
    /// Errors indexed by source vertex (a dense map's per-vertex error).
    Source,
    /// Errors indexed by target vertex.
    Target,
}

/// A mesh coloured by ground-truth error.
pub struct ErrorPanel {
    /// Error at each vertex of `mesh` (NaN where unknown: drawn grey).
    pub vertex_error: Vec<f64>,
    /// The mesh the errors belong to.
    pub mesh: PanelMesh,
    /// Largest value of the colour scale.
    pub max: f64,
    /// Unit shown on the colour bar, e.g. "r".
    pub label: String,
    /// What is shown, written above the panel.
    pub title: String,
}

/// Blue → cyan → yellow → red colour scale for t in [0, 1].
fn heat(t: f64) -> [u8; 3] {
    const STOPS: [[f64; 3]; 5] = [
        [40.0, 60.0, 200.0],
        [40.0, 190.0, 220.0],
        [120.0, 210.0, 80.0],
        [250.0, 210.0, 40.0],
        [210.0, 40.0, 30.0],
    ];
    let t = t.clamp(0.0, 1.0) * 4.0;
    let (i, f) = ((t.floor() as usize).min(3), t - (t.floor()).min(3.0));
    [0, 1, 2].map(|k| (STOPS[i][k] + f * (STOPS[i + 1][k] - STOPS[i][k])).round() as u8)
}

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn normalise(a: V3) -> V3 {
    let l = dot(a, a).sqrt();
    if l > 0.0 {
        [a[0] / l, a[1] / l, a[2] / l]
    } else {
        a
    }
}

/// One panel: the mesh projected into its rectangle of the image.
struct Projected {
    /// Screen x, y (pixels) and depth (larger = nearer) per vertex.
    xyz: Vec<V3>,
    /// Camera axes, for shading.
    axes: [V3; 3],
}

/// Project `mesh` with camera `axes` so that it fills the rectangle
/// (x0, y0, w, h) less a margin, centred.
fn project(mesh: &MeshRef, axes: [V3; 3], x0: f64, y0: f64, w: f64, h: f64) -> Projected {
    let used: Vec<bool> = {
        let mut u = vec![false; mesh.positions.len()];
        for f in mesh.faces {
            for &v in f {
                u[v as usize] = true;
            }
        }
        u
    };
    let cam: Vec<V3> = mesh
        .positions
        .iter()
        .map(|&p| [dot(p, axes[0]), dot(p, axes[1]), dot(p, axes[2])])
        .collect();
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for (q, _) in cam.iter().zip(&used).filter(|(_, &u)| u) {
        for k in 0..3 {
            lo[k] = lo[k].min(q[k]);
            hi[k] = hi[k].max(q[k]);
        }
    }
    let margin = 0.06;
    let s = ((w * (1.0 - 2.0 * margin)) / (hi[0] - lo[0]).max(1e-12))
        .min((h * (1.0 - 2.0 * margin)) / (hi[1] - lo[1]).max(1e-12));
    let (cx, cy) = ((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0);
    let xyz = cam
        .iter()
        .map(|q| {
            [
                x0 + w / 2.0 + (q[0] - cx) * s,
                y0 + h / 2.0 - (q[1] - cy) * s,
                q[2] * s,
            ]
        })
        .collect();
    Projected { xyz, axes }
}

/// The frame: RGB pixels and a depth buffer.
struct Frame {
    w: usize,
    h: usize,
    rgb: Vec<[u8; 3]>,
    depth: Vec<f64>,
}

impl Frame {
    fn new(w: usize, h: usize) -> Frame {
        Frame {
            w,
            h,
            rgb: vec![[255, 255, 255]; w * h],
            depth: vec![f64::NEG_INFINITY; w * h],
        }
    }

    fn put(&mut self, x: i64, y: i64, z: f64, c: [u8; 3], test: bool) {
        if x < 0 || y < 0 || x >= self.w as i64 || y >= self.h as i64 {
            return;
        }
        let i = y as usize * self.w + x as usize;
        if !test || z >= self.depth[i] {
            if test {
                self.depth[i] = z;
            }
            self.rgb[i] = c;
        }
    }

    /// A pixel of the background only (no surface drawn there).
    fn put_behind(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x < 0 || y < 0 || x >= self.w as i64 || y >= self.h as i64 {
            return;
        }
        let i = y as usize * self.w + x as usize;
        if self.depth[i] == f64::NEG_INFINITY {
            self.rgb[i] = c;
        }
    }

    /// A triangle with a colour per corner, interpolated, times `light`.
    fn triangle(&mut self, p: [V3; 3], c: [[u8; 3]; 3], light: f64) {
        let minx = p
            .iter()
            .map(|q| q[0])
            .fold(f64::INFINITY, f64::min)
            .floor()
            .max(0.0) as i64;
        let maxx = p
            .iter()
            .map(|q| q[0])
            .fold(f64::NEG_INFINITY, f64::max)
            .ceil()
            .min(self.w as f64 - 1.0) as i64;
        let miny = p
            .iter()
            .map(|q| q[1])
            .fold(f64::INFINITY, f64::min)
            .floor()
            .max(0.0) as i64;
        let maxy = p
            .iter()
            .map(|q| q[1])
            .fold(f64::NEG_INFINITY, f64::max)
            .ceil()
            .min(self.h as f64 - 1.0) as i64;
        let area =
            (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]);
        if area.abs() < 1e-12 {
            return;
        }
        let flat = c[0] == c[1] && c[1] == c[2];
        for y in miny..=maxy {
            for x in minx..=maxx {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let w0 = ((p[1][0] - px) * (p[2][1] - py) - (p[2][0] - px) * (p[1][1] - py)) / area;
                let w1 = ((p[2][0] - px) * (p[0][1] - py) - (p[0][0] - px) * (p[2][1] - py)) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0 {
                    let z = w0 * p[0][2] + w1 * p[1][2] + w2 * p[2][2];
                    let col = if flat {
                        c[0].map(|x| (x as f64 * light).min(255.0) as u8)
                    } else {
                        [0, 1, 2].map(|k| {
                            ((w0 * c[0][k] as f64 + w1 * c[1][k] as f64 + w2 * c[2][k] as f64)
                                * light)
                                .clamp(0.0, 255.0) as u8
                        })
                    };
                    self.put(x, y, z, col, true);
                }
            }
        }
    }

    /// Is the point (screen x, y, depth) within `slack` of the nearest
    /// surface at its pixel?
    fn visible(&self, q: V3, slack: f64) -> bool {
        let (x, y) = (q[0].round() as i64, q[1].round() as i64);
        x >= 0
            && y >= 0
            && x < self.w as i64
            && y < self.h as i64
            && q[2] + slack >= self.depth[y as usize * self.w + x as usize]
    }

    /// A disc; pale where the point is hidden by the surface.
    fn disc(&mut self, q: V3, r: f64, c: [u8; 3], visible: bool) {
        let (x, y) = (q[0].round() as i64, q[1].round() as i64);
        if x < 0 || y < 0 || x >= self.w as i64 || y >= self.h as i64 {
            return;
        }
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                let d2 = (dx * dx + dy * dy) as f64;
                if d2 <= r * r {
                    let edge = d2 > (r - 1.5).max(0.0).powi(2);
                    let col = if edge {
                        [20, 20, 20]
                    } else if visible {
                        c
                    } else {
                        mix(c, [255, 255, 255], 0.6)
                    };
                    self.put(x + dx, y + dy, 0.0, col, false);
                }
            }
        }
    }

    /// A bold line on the background only: it passes behind every surface.
    fn line_behind(&mut self, a: V3, b: V3, width: f64, c: [u8; 3]) {
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let steps = (len * 2.0).ceil().max(1.0) as usize;
        let ri = (width / 2.0).ceil() as i64;
        for k in 0..=steps {
            let t = k as f64 / steps as f64;
            let (x, y) = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]));
            for dy in -ri..=ri {
                for dx in -ri..=ri {
                    if ((dx * dx + dy * dy) as f64) <= (width / 2.0).powi(2) {
                        self.put_behind(x.round() as i64 + dx, y.round() as i64 + dy, c);
                    }
                }
            }
        }
    }
}

fn mix(a: [u8; 3], b: [u8; 3], t: f64) -> [u8; 3] {
    [0, 1, 2].map(|k| (a[k] as f64 * (1.0 - t) + b[k] as f64 * t).round() as u8)
}

const GREY: [u8; 3] = [200, 200, 205];

/// Shade each face, its corners coloured by `colour(vertex)`.
fn shade_mesh(
    frame: &mut Frame,
    mesh: &MeshRef,
    proj: &Projected,
    colour: impl Fn(u32) -> [u8; 3],
) {
    let light = normalise([0.35, 0.55, 1.0]);
    for f in mesh.faces {
        let p = f.map(|v| mesh.positions[v as usize]);
        let n = normalise(cross(sub(p[1], p[0]), sub(p[2], p[0])));
        // in camera coordinates; two-sided, so a mis-oriented face is lit too
        let nc = [
            dot(n, proj.axes[0]),
            dot(n, proj.axes[1]),
            dot(n, proj.axes[2]),
        ];
        let lambert = dot(nc, light).abs();
        frame.triangle(
            f.map(|v| proj.xyz[v as usize]),
            f.map(&colour),
            0.30 + 0.70 * lambert,
        );
    }
}

/// The camera of a picture: chosen on the source, used for both.
fn picture_camera(pic: &PairPicture) -> [V3; 3] {
    let up = pic
        .up
        .unwrap_or_else(|| crate::frame::up_axis(pic.source.positions));
    crate::frame::camera(pic.source.positions, up, pic.view)
}

/// Height in pixels of the legend band for `lines` lines in a picture of
/// height `h`, and its font size.
fn legend_band(lines: usize, h: u32) -> (u32, u32) {
    if lines == 0 {
        return (0, 0);
    }
    let font = (h / 48).clamp(11, 22);
    ((lines as u32 * (font + 4) + 10).min(h / 3), font)
}

/// Render the picture into RGB bytes (row-major, `width × height × 3`).
pub fn render_pair(pic: &PairPicture) -> Vec<u8> {
    let (w, h) = (pic.width as usize, pic.height as usize);
    let (band, font) = legend_band(pic.legend.len(), pic.height);
    let mut frame = Frame::new(w, h);
    let axes = picture_camera(pic);
    let half = w as f64 / 2.0;
    let hm = (h - band as usize) as f64;
    let ps = project(&pic.source, axes, 0.0, 0.0, half, hm);
    let pt = project(&pic.target, axes, half, 0.0, half, hm);
    match &pic.surface_colours {
        Some(c) => {
            shade_mesh(&mut frame, &pic.source, &ps, |v| c.source[v as usize]);
            shade_mesh(&mut frame, &pic.target, &pt, |v| c.target[v as usize]);
        }
        None => {
            shade_mesh(&mut frame, &pic.source, &ps, |_| GREY);
            shade_mesh(&mut frame, &pic.target, &pt, |_| GREY);
        }
    }
    let r = (h.min(w) as f64 / 110.0).max(2.5);
    // lines first, on the background only: discs then sit on top of them
    for &(s, t, c) in &pic.lines {
        frame.line_behind(
            ps.xyz[s as usize],
            pt.xyz[t as usize],
            (r * 0.6).max(2.0),
            c,
        );
    }
    // A disc counts as visible when its vertex lies within about one disc
    // radius (in pixels of depth) of the nearest surface at that pixel;
    // hidden ones are drawn pale.
    let slack = 1.5 * r;
    let mut labels: Vec<(V3, String, bool)> = Vec::new();
    let mut target_labels: std::collections::BTreeMap<u32, Vec<u32>> = Default::default();
    for (k, &(s, t, c)) in pic.pairs.iter().enumerate() {
        let (qs, qt) = (ps.xyz[s as usize], pt.xyz[t as usize]);
        let (vs, vt) = (frame.visible(qs, slack), frame.visible(qt, slack));
        frame.disc(qs, r, c, vs);
        frame.disc(qt, r, c, vt);
        if let Some(&n) = pic.pair_labels.get(k) {
            labels.push((qs, n.to_string(), vs));
            target_labels.entry(t).or_default().push(n);
        }
    }
    for (t, mut ns) in target_labels {
        ns.sort_unstable();
        ns.dedup();
        let q = pt.xyz[t as usize];
        let text = ns.iter().map(u32::to_string).collect::<Vec<_>>().join(",");
        labels.push((q, text, frame.visible(q, slack)));
    }
    let mut out: Vec<u8> = frame.rgb.into_iter().flatten().collect();
    if crate::ensure_font().is_ok() {
        draw_labels(&mut out, pic.width, pic.height, &labels, r);
        draw_legend(&mut out, pic.width, pic.height, band, font, &pic.legend);
    }
    if let Some(panel) = &pic.error_panel {
        out.extend(render_error_panel(pic, panel, axes));
    }
    out
}

/// Numbers beside the discs: dark on a white halo where visible, grey
/// where the disc is hidden behind the surface.
fn draw_labels(rgb: &mut [u8], w: u32, h: u32, labels: &[(V3, String, bool)], r: f64) {
    use plotters::prelude::*;
    let size = (r * 2.2).clamp(9.0, 18.0) as u32;
    let root = BitMapBackend::with_buffer(rgb, (w, h)).into_drawing_area();
    let halo = ("sans-serif", size).into_font().color(&WHITE);
    for (q, text, visible) in labels {
        let (x, y) = (
            (q[0] + r + 1.0) as i32,
            (q[1] - r - size as f64 * 0.6) as i32,
        );
        for (dx, dy) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
            let _ = root.draw_text(text, &halo, (x + dx, y + dy));
        }
        let ink = if *visible {
            RGBColor(15, 15, 15)
        } else {
            RGBColor(150, 150, 150)
        };
        let _ = root.draw_text(text, &("sans-serif", size).into_font().color(&ink), (x, y));
    }
    let _ = root.present();
}

/// The legend: `lines` in a band of `band` pixels at the bottom of a
/// `w × h` image, above a thin rule.
fn draw_legend(rgb: &mut [u8], w: u32, h: u32, band: u32, font: u32, lines: &[String]) {
    use plotters::prelude::*;
    if band == 0 {
        return;
    }
    let root = BitMapBackend::with_buffer(rgb, (w, h)).into_drawing_area();
    let top = (h - band) as i32;
    let _ = root.draw(&PathElement::new(
        vec![(8, top + 2), (w as i32 - 8, top + 2)],
        RGBColor(180, 180, 180),
    ));
    let style = ("sans-serif", font).into_font().color(&BLACK);
    for (k, text) in lines.iter().enumerate() {
        let y = top + 6 + k as i32 * (font as i32 + 4);
        if y + font as i32 > h as i32 {
            break;
        }
        let _ = root.draw_text(text, &style, (10, y));
    }
    let _ = root.present();
}

/// The error panel: `width × height/2` pixels, one mesh coloured by
/// error on the left four fifths, a colour bar on the right.
fn render_error_panel(pic: &PairPicture, panel: &ErrorPanel, axes: [V3; 3]) -> Vec<u8> {
    let (w, h) = (pic.width as usize, (pic.height / 2) as usize);
    let mut frame = Frame::new(w, h);
    let pw = 0.8 * w as f64;
    let mesh = match panel.mesh {
        PanelMesh::Source => &pic.source,
        PanelMesh::Target => &pic.target,
    };
    let proj = project(mesh, axes, 0.0, 0.0, pw, h as f64);
    let max = if panel.max > 0.0 { panel.max } else { 1.0 };
    shade_mesh(&mut frame, mesh, &proj, |v| {
        let e = panel.vertex_error[v as usize];
        if e.is_finite() {
            heat(e / max)
        } else {
            GREY
        }
    });
    // colour bar: bottom = 0, top = max
    let (x0, x1) = ((0.86 * w as f64) as usize, (0.89 * w as f64) as usize);
    let (y0, y1) = ((0.1 * h as f64) as usize, (0.9 * h as f64) as usize);
    for y in y0..y1 {
        let c = heat(1.0 - (y - y0) as f64 / (y1 - y0) as f64);
        for x in x0..x1 {
            frame.rgb[y * w + x] = c;
        }
    }
    let mut bytes: Vec<u8> = frame.rgb.into_iter().flatten().collect();
    // labels (the font is embedded; were it unusable, the bar alone)
    if crate::ensure_font().is_ok() {
        use plotters::prelude::*;
        let root = BitMapBackend::with_buffer(&mut bytes, (w as u32, h as u32)).into_drawing_area();
        let style = ("sans-serif", (h as f64 / 18.0).max(12.0) as u32)
            .into_font()
            .color(&BLACK);
        let x = x1 as i32 + 8;
        let _ = root.draw_text(
            &format!("{:.2} {}", max, panel.label),
            &style,
            (x, y0 as i32 - 6),
        );
        let _ = root.draw_text(
            &format!("{:.2} {}", max / 2.0, panel.label),
            &style,
            (x, ((y0 + y1) / 2) as i32 - 6),
        );
        let _ = root.draw_text(&format!("0 {}", panel.label), &style, (x, y1 as i32 - 12));
        let _ = root.draw_text(&panel.title, &style, (10, 6));
        let _ = root.present();
    }
    bytes
}

/// Render a picture as PNG bytes (`width × height`, plus half the height
/// for the error panel).
pub fn pair_png(pic: &PairPicture) -> Result<Vec<u8>, crate::RenderError> {
    let bytes = render_pair(pic);
    let height = pic.height
        + if pic.error_panel.is_some() {
            pic.height / 2
        } else {
            0
        };
    crate::encode_png("the picture", pic.width, height, bytes)
}

/// `n` colours, spread so that consecutive ones differ strongly (hues by
/// the golden ratio, alternating lightness).
pub fn spread_colours(n: usize) -> Vec<[u8; 3]> {
    (0..n)
        .map(|k| {
            let hue = (k as f64 * 0.618_033_988_75).fract();
            let light = if k % 2 == 0 { 0.50 } else { 0.38 };
            hsl(hue, 0.85, light)
        })
        .collect()
}

fn hsl(h: f64, s: f64, l: f64) -> [u8; 3] {
    let c = (1.0 - (2.0 * l - 1.0).abs()) * s;
    let hp = h * 6.0;
    let x = c * (1.0 - (hp % 2.0 - 1.0).abs());
    let (r, g, b) = match hp as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = l - c / 2.0;
    [r, g, b].map(|v| ((v + m) * 255.0).round().clamp(0.0, 255.0) as u8)
}

/// Colour each node of a graph with one of `n_colours` colours so that
/// neighbours differ where that many colours allow (greedy, in node order,
/// trying colours from a node-dependent start so the palette is used
/// evenly): `neighbours[i]` lists node i's neighbours; returns colour indices.
pub fn graph_colours(neighbours: &[Vec<usize>], n_colours: usize) -> Vec<usize> {
    let n_colours = n_colours.max(1);
    let mut colour = vec![usize::MAX; neighbours.len()];
    for i in 0..neighbours.len() {
        let taken: Vec<usize> = neighbours[i]
            .iter()
            .map(|&j| colour[j])
            .filter(|&c| c != usize::MAX)
            .collect();
        colour[i] = (0..n_colours)
            .map(|c| (i + c) % n_colours)
            .find(|c| !taken.contains(c))
            .unwrap_or(i % n_colours);
    }
    colour
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A UV sphere stretched along x (so the principal axes are defined).
    fn ellipsoid(n: usize) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
        let mut p = vec![[0.0, 0.0, 1.0]];
        for k in 1..n {
            let th = std::f64::consts::PI * k as f64 / n as f64;
            for i in 0..2 * n {
                let ph = std::f64::consts::PI * i as f64 / n as f64;
                p.push([
                    3.0 * th.sin() * ph.cos(),
                    1.5 * th.sin() * ph.sin(),
                    th.cos(),
                ]);
            }
        }
        p.push([0.0, 0.0, -1.0]);
        let ring = |k: usize, i: usize| (1 + (k - 1) * 2 * n + i % (2 * n)) as u32;
        let mut f = Vec::new();
        for i in 0..2 * n {
            f.push([0, ring(1, i), ring(1, i + 1)]);
            f.push([(p.len() - 1) as u32, ring(n - 1, i + 1), ring(n - 1, i)]);
        }
        for k in 1..n - 1 {
            for i in 0..2 * n {
                f.push([ring(k, i), ring(k + 1, i), ring(k + 1, i + 1)]);
                f.push([ring(k, i), ring(k + 1, i + 1), ring(k, i + 1)]);
            }
        }
        (p, f)
    }

    #[test]
    fn both_shapes_fill_their_half_and_nothing_is_cut_off() {
        let (p, f) = ellipsoid(24);
        for view in [View::Auto, View::Front, View::Side, View::Top, View::Back] {
            let pic = PairPicture {
                source: MeshRef {
                    positions: &p,
                    faces: &f,
                },
                target: MeshRef {
                    positions: &p,
                    faces: &f,
                },
                pairs: vec![(0, 0, [255, 0, 0]), (100, 100, [0, 255, 0])],
                pair_labels: Vec::new(),
                lines: vec![(5, 9, [0, 0, 255])],
                surface_colours: None,
                width: 400,
                height: 200,
                view,
                up: None,
                legend: Vec::new(),
                error_panel: None,
            };
            let rgb = render_pair(&pic);
            assert_eq!(rgb.len(), 400 * 200 * 3);
            let inked = |x0: usize, x1: usize| {
                let mut n = 0;
                for y in 0..200 {
                    for x in x0..x1 {
                        let i = 3 * (y * 400 + x);
                        n += usize::from(rgb[i..i + 3] != [255, 255, 255]);
                    }
                }
                n as f64 / ((x1 - x0) * 200) as f64
            };
            let (left, right) = (inked(0, 200), inked(200, 400));
            assert!(
                left > 0.08 && right > 0.08,
                "{view:?}: shapes cover {left:.2} and {right:.2} of their halves"
            );
            // the outer frame stays background: nothing drawn off the edge
            for x in 0..400 {
                for y in [0, 199] {
                    let i = 3 * (y * 400 + x);
                    assert_eq!(
                        &rgb[i..i + 3],
                        &[255, 255, 255],
                        "{view:?}: ink at the border ({x}, {y})"
                    );
                }
            }
        }
    }

    fn picture<'a>(p: &'a [[f64; 3]], f: &'a [[u32; 3]]) -> PairPicture<'a> {
        PairPicture {
            source: MeshRef {
                positions: p,
                faces: f,
            },
            target: MeshRef {
                positions: p,
                faces: f,
            },
            pairs: vec![(0, 0, [255, 0, 0]), (100, 100, [0, 255, 0])],
            pair_labels: vec![7, 12],
            lines: Vec::new(),
            surface_colours: None,
            width: 600,
            height: 300,
            view: View::Auto,
            up: None,
            legend: Vec::new(),
            error_panel: None,
        }
    }

    /// Pixels that are not background white in rows `rows`, columns `cols`.
    fn inked(
        rgb: &[u8],
        w: usize,
        rows: std::ops::Range<usize>,
        cols: std::ops::Range<usize>,
    ) -> usize {
        rows.flat_map(|y| cols.clone().map(move |x| 3 * (y * w + x)))
            .filter(|&i| rgb[i..i + 3] != [255, 255, 255])
            .count()
    }

    #[test]
    fn the_legend_is_written_in_a_band_below_both_shapes() {
        let (p, f) = ellipsoid(24);
        let mut pic = picture(&p, &f);
        let bare = render_pair(&pic);
        pic.legend = vec![
            "red lines: the worst pairs by d_iso".into(),
            "blue lines: the worst pairs by ground-truth error".into(),
        ];
        let (band, _) = legend_band(2, 300);
        assert!(band >= 20);
        let rgb = render_pair(&pic);
        assert_eq!(rgb.len(), 600 * 300 * 3);
        let top = 300 - band as usize;
        // the band is empty without a legend, and holds dark text with one
        assert_eq!(inked(&bare, 600, top + 4..300, 0..600), 0);
        let dark = crate::tests::dark_pixels(600, &rgb, top as u32 + 4..300);
        assert!(dark > 100, "{dark} dark pixels in the legend band");
        // both shapes are still drawn, above the band
        let (l, r) = (
            inked(&rgb, 600, 0..top, 0..300),
            inked(&rgb, 600, 0..top, 300..600),
        );
        assert!(l > 5000 && r > 5000, "halves inked {l} and {r}");
    }

    #[test]
    fn lines_pass_behind_the_shapes_and_discs_carry_numbers() {
        let (p, f) = ellipsoid(24);
        let mut pic = picture(&p, &f);
        let plain = render_pair(&pic);
        // a line across both figures, black so that it shows
        pic.lines = vec![(0, 0, [0, 0, 0])];
        let with_line = render_pair(&pic);
        // every pixel the line changed was background in the plain picture
        let mut changed = 0;
        for i in (0..plain.len()).step_by(3) {
            if plain[i..i + 3] != with_line[i..i + 3] {
                changed += 1;
                assert_eq!(
                    &plain[i..i + 3],
                    &[255, 255, 255],
                    "the line drew over a shape at pixel {}",
                    i / 3
                );
            }
        }
        assert!(changed > 20, "the line is drawn ({changed} pixels)");
        // the numbers are written beside the discs: removing them changes pixels
        pic.pair_labels.clear();
        let unlabelled = render_pair(&pic);
        assert_ne!(unlabelled, with_line);
    }

    #[test]
    fn dense_colours_paint_the_surfaces() {
        let (p, f) = ellipsoid(24);
        let mut pic = picture(&p, &f);
        pic.pairs.clear();
        pic.pair_labels.clear();
        let n = p.len();
        pic.surface_colours = Some(SurfaceColours {
            source: vec![[250, 0, 0]; n],
            target: vec![[0, 0, 250]; n],
        });
        let rgb = render_pair(&pic);
        let reddish = |x0: usize, x1: usize| {
            (0..300)
                .flat_map(|y| (x0..x1).map(move |x| 3 * (y * 600 + x)))
                .filter(|&i| rgb[i] > 60 && rgb[i + 1] < 20 && rgb[i + 2] < 20)
                .count()
        };
        assert!(reddish(0, 300) > 5000);
        assert_eq!(reddish(300, 600), 0, "the target is blue");
    }

    #[test]
    fn colours_are_spread_and_graph_colouring_separates_neighbours() {
        let c = spread_colours(40);
        assert!(c.windows(2).all(|w| w[0] != w[1]));
        let ring: Vec<Vec<usize>> = (0..10).map(|i| vec![(i + 9) % 10, (i + 1) % 10]).collect();
        let g = graph_colours(&ring, 4);
        for (i, n) in ring.iter().enumerate() {
            assert!(n.iter().all(|&j| g[j] != g[i]));
        }
    }
}
