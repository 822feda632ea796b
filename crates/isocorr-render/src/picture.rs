//! Software rendering of a correspondence: source and target side by side,
//! shaded with a z-buffer, matched bases as discs in colours shared with
//! their partners, and the worst matches as bold lines. No GPU, no display.
//!
//! Hand-written rather than a 3D engine crate: the job is a few hundred
//! thousand triangles into one orthographic image, and the engines need a
//! window or a GPU.

type V3 = [f64; 3];

/// How to look at each mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum View {
    /// Along the mesh's axis of least extent (principal axes), the longest
    /// axis horizontal: a side view of an animal, a lying human.
    #[default]
    Auto,
    /// Along −z, y up.
    Front,
    /// Along −x, y up.
    Side,
    /// Along −y, z up.
    Top,
    /// Along +z, y up.
    Back,
}

/// A triangle mesh to draw: #V × 3 positions, #F × 3 indices.
pub struct MeshRef<'a> {
    /// Vertex positions.
    pub positions: &'a [[f64; 3]],
    /// Triangles.
    pub faces: &'a [[u32; 3]],
}

/// What to draw of a correspondence.
pub struct PairPicture<'a> {
    /// Left panel.
    pub source: MeshRef<'a>,
    /// Right panel.
    pub target: MeshRef<'a>,
    /// (source vertex, target vertex, colour) of each matched pair, drawn as
    /// a disc on both sides.
    pub pairs: Vec<(u32, u32, [u8; 3])>,
    /// (source vertex, target vertex, colour) drawn as bold lines across.
    pub lines: Vec<(u32, u32, [u8; 3])>,
    /// Image size.
    pub width: u32,
    /// Image size.
    pub height: u32,
    /// Camera.
    pub view: View,
    /// When given, a panel is added below (the image grows by half its
    /// height): the target coloured by these per-vertex errors (any unit;
    /// `label` names it), with a colour bar.
    pub error_panel: Option<ErrorPanel>,
}

/// The target coloured by ground-truth error.
pub struct ErrorPanel {
    /// Error at each target vertex (NaN where unknown: drawn grey).
    pub vertex_error: Vec<f64>,
    /// Largest value of the colour scale.
    pub max: f64,
    /// Unit shown on the colour bar, e.g. "r".
    pub label: String,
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

/// Camera axes (right, up, towards the viewer) for a mesh seen in `view`:
/// camera coordinates of a point p are (right·p, up·p, towards·p).
pub fn camera(positions: &[[f64; 3]], view: View) -> [V3; 3] {
    match view {
        View::Front => [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        View::Back => [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]],
        View::Side => [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]],
        View::Top => [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
        View::Auto => principal_axes(positions),
    }
}

/// Principal axes by power iteration on the 3 × 3 covariance (no linear
/// algebra dependency for a 3 × 3 matrix): longest → right, middle → up
/// (signed to point along +y or +z of the file, whichever it follows most),
/// and the cross product towards the viewer.
fn principal_axes(p: &[[f64; 3]]) -> [V3; 3] {
    let n = p.len().max(1) as f64;
    let mut c = [0.0; 3];
    for q in p {
        for k in 0..3 {
            c[k] += q[k] / n;
        }
    }
    let mut cov = [[0.0; 3]; 3];
    for q in p {
        let d = sub(*q, c);
        for i in 0..3 {
            for j in 0..3 {
                cov[i][j] += d[i] * d[j] / n;
            }
        }
    }
    let mul = |m: &[[f64; 3]; 3], v: V3| [dot(m[0], v), dot(m[1], v), dot(m[2], v)];
    let power = |m: &[[f64; 3]; 3], seed: V3| {
        let mut v = normalise(seed);
        for _ in 0..200 {
            v = normalise(mul(m, v));
        }
        v
    };
    let a1 = power(&cov, [1.0, 0.7, 0.3]);
    let l1 = dot(a1, mul(&cov, a1));
    // deflate and find the second axis
    let mut cov2 = cov;
    for i in 0..3 {
        for j in 0..3 {
            cov2[i][j] -= l1 * a1[i] * a1[j];
        }
    }
    let seed = if a1[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let mut a2 = power(&cov2, sub(seed, scale(a1, dot(seed, a1))));
    a2 = normalise(sub(a2, scale(a1, dot(a2, a1))));
    let up_file = if a2[1].abs() >= a2[2].abs() { 1 } else { 2 };
    if a2[up_file] < 0.0 {
        a2 = scale(a2, -1.0);
    }
    let mut right = a1;
    let dominant = (0..3)
        .max_by(|&i, &j| right[i].abs().total_cmp(&right[j].abs()))
        .unwrap_or(0);
    if right[dominant] < 0.0 {
        right = scale(right, -1.0);
    }
    [right, a2, cross(right, a2)]
}

fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// One panel: the mesh projected into its rectangle of the image.
struct Projected {
    /// Screen x, y (pixels) and depth (larger = nearer) per vertex.
    xyz: Vec<V3>,
    /// Camera axes, for shading.
    axes: [V3; 3],
}

fn project(mesh: &MeshRef, view: View, x0: f64, y0: f64, w: f64, h: f64) -> Projected {
    let axes = camera(mesh.positions, view);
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

    fn triangle(&mut self, p: [V3; 3], c: [u8; 3]) {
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
        for y in miny..=maxy {
            for x in minx..=maxx {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let w0 = ((p[1][0] - px) * (p[2][1] - py) - (p[2][0] - px) * (p[1][1] - py)) / area;
                let w1 = ((p[2][0] - px) * (p[0][1] - py) - (p[0][0] - px) * (p[2][1] - py)) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0 {
                    let z = w0 * p[0][2] + w1 * p[1][2] + w2 * p[2][2];
                    self.put(x, y, z, c, true);
                }
            }
        }
    }

    /// A disc drawn where the point is not hidden by the surface.
    fn disc(&mut self, q: V3, r: f64, c: [u8; 3], depth_slack: f64) {
        let (cx, cy) = (q[0], q[1]);
        let (x, y) = (cx.round() as i64, cy.round() as i64);
        if x < 0 || y < 0 || x >= self.w as i64 || y >= self.h as i64 {
            return;
        }
        let visible = q[2] + depth_slack >= self.depth[y as usize * self.w + x as usize];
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

    fn line(&mut self, a: V3, b: V3, width: f64, c: [u8; 3]) {
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let steps = (len * 2.0).ceil().max(1.0) as usize;
        for k in 0..=steps {
            let t = k as f64 / steps as f64;
            let (x, y) = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]));
            let ri = (width / 2.0).ceil() as i64;
            for dy in -ri..=ri {
                for dx in -ri..=ri {
                    if ((dx * dx + dy * dy) as f64) <= (width / 2.0).powi(2) {
                        self.put(x.round() as i64 + dx, y.round() as i64 + dy, 0.0, c, false);
                    }
                }
            }
        }
    }
}

fn mix(a: [u8; 3], b: [u8; 3], t: f64) -> [u8; 3] {
    [0, 1, 2].map(|k| (a[k] as f64 * (1.0 - t) + b[k] as f64 * t).round() as u8)
}

fn shade_mesh(frame: &mut Frame, mesh: &MeshRef, proj: &Projected, base: [u8; 3]) {
    shade_mesh_with(frame, mesh, proj, |_| base);
}

/// Shade each face with its own base colour.
fn shade_mesh_with(
    frame: &mut Frame,
    mesh: &MeshRef,
    proj: &Projected,
    colour: impl Fn(&[u32; 3]) -> [u8; 3],
) {
    let light = normalise([0.35, 0.55, 1.0]);
    for f in mesh.faces {
        let base = colour(f);
        let p = f.map(|v| mesh.positions[v as usize]);
        let n = normalise(cross(sub(p[1], p[0]), sub(p[2], p[0])));
        // in camera coordinates; two-sided, so a mis-oriented face is lit too
        let nc = [
            dot(n, proj.axes[0]),
            dot(n, proj.axes[1]),
            dot(n, proj.axes[2]),
        ];
        let lambert = dot(nc, light).abs();
        let c = base.map(|x| (x as f64 * (0.30 + 0.70 * lambert)).min(255.0) as u8);
        frame.triangle(f.map(|v| proj.xyz[v as usize]), c);
    }
}

/// Render the picture into RGB bytes (row-major, `width × height × 3`).
pub fn render_pair(pic: &PairPicture) -> Vec<u8> {
    let (w, h) = (pic.width as usize, pic.height as usize);
    let mut frame = Frame {
        w,
        h,
        rgb: vec![[255, 255, 255]; w * h],
        depth: vec![f64::NEG_INFINITY; w * h],
    };
    let half = w as f64 / 2.0;
    let ps = project(&pic.source, pic.view, 0.0, 0.0, half, h as f64);
    let pt = project(&pic.target, pic.view, half, 0.0, half, h as f64);
    shade_mesh(&mut frame, &pic.source, &ps, [200, 200, 205]);
    shade_mesh(&mut frame, &pic.target, &pt, [200, 200, 205]);
    let r = (h.min(w) as f64 / 110.0).max(2.5);
    // A disc counts as visible when its vertex lies within about one disc
    // radius (in pixels of depth) of the nearest surface at that pixel;
    // hidden ones are drawn pale.
    let slack = 1.5 * r;
    for &(s, t, c) in &pic.pairs {
        frame.disc(ps.xyz[s as usize], r, c, slack);
        frame.disc(pt.xyz[t as usize], r, c, slack);
    }
    for &(s, t, c) in &pic.lines {
        frame.line(
            ps.xyz[s as usize],
            pt.xyz[t as usize],
            (r * 0.6).max(2.0),
            c,
        );
    }
    let mut out: Vec<u8> = frame.rgb.into_iter().flatten().collect();
    if let Some(panel) = &pic.error_panel {
        out.extend(render_error_panel(pic, panel));
    }
    out
}

/// The error panel: `width × height/2` pixels, the target coloured by
/// error on the left four fifths, a colour bar on the right.
fn render_error_panel(pic: &PairPicture, panel: &ErrorPanel) -> Vec<u8> {
    let (w, h) = (pic.width as usize, (pic.height / 2) as usize);
    let mut frame = Frame {
        w,
        h,
        rgb: vec![[255, 255, 255]; w * h],
        depth: vec![f64::NEG_INFINITY; w * h],
    };
    let pw = 0.8 * w as f64;
    let proj = project(&pic.target, pic.view, 0.0, 0.0, pw, h as f64);
    let max = if panel.max > 0.0 { panel.max } else { 1.0 };
    shade_mesh_with(&mut frame, &pic.target, &proj, |f| {
        let e: Vec<f64> = f
            .iter()
            .map(|&v| panel.vertex_error[v as usize])
            .filter(|e| e.is_finite())
            .collect();
        if e.is_empty() {
            [200, 200, 205]
        } else {
            heat(e.iter().sum::<f64>() / e.len() as f64 / max)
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
        let _ = root.draw_text(
            "ground-truth error of the matched base nearest each vertex",
            &style,
            (10, 6),
        );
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
                lines: vec![(5, 9, [0, 0, 255])],
                width: 400,
                height: 200,
                view,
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
