//! Fast marching on triangle meshes (Kimmel & Sethian, "Computing geodesic
//! paths on manifolds", PNAS 1998): Dijkstra's order of acceptance, but a
//! vertex is also updated across each triangle whose two other corners are
//! accepted, so distances follow the surface instead of the edges.
//!
//! **Triangle update.** For a triangle (p, q, c) with p and q accepted, the
//! triangle is laid flat with c above the edge pq, and the virtual source s
//! is the point below pq at distance d(p) from p and d(q) from q; the
//! candidate for c is |s − c| when the straight line from s to c crosses the
//! edge pq (the wave enters the triangle through that edge), else none (the
//! edge updates d(p) + |pc| and d(q) + |qc| cover it). This is the
//! circular-wavefront form of the planar update (as in Novotni & Klein 2002)
//! rather than Kimmel & Sethian's plane-wave quadratic: it costs the same,
//! is exact for a point source on a developable surface (plane, unrolled
//! cylinder) instead of first-order accurate there, and converges like the
//! plane-wave form on curved surfaces.
//!
//! **Monotone by construction.** A triangle candidate below max(d(p), d(q))
//! is rejected. Every candidate is then at least the distance of the vertex
//! just accepted, so vertices are accepted in non-decreasing order as in
//! Dijkstra; with the edge updates always applied, the result satisfies
//! d(v) ≤ d(u) + |uv| on every edge, hence never exceeds edge-graph Dijkstra
//! (bit for bit: the same floating-point sums bound it).
//!
//! **Obtuse triangles.** An update across a triangle obtuse at c is not
//! causal: the wave can reach c before p or q. As Kimmel & Sethian do, the
//! obtuse angle is split by unfolding the neighbouring triangles across pq
//! into the plane of (p, q, c) until a vertex d is found whose direction
//! from c makes both parts (p, d, c) and (d, q, c) non-obtuse at c; the two
//! virtual triangles then update c like real ones, and the straight
//! segment d–c in the unfolded strip (a path on the surface) acts as an
//! extra edge: accepting d relaxes c by d(d) + |dc|. The search stops after
//! [`MAX_UNFOLD_STEPS`] triangles, at a boundary, or when the unfolded
//! vertex is farther than [`MAX_UNFOLD_REACH`] times the longer edge at c; c
//! then keeps only the update across (p, q, c) (still subject to the check
//! above) and the edge updates: locally no better than Dijkstra, never
//! worse. On the TOSCA, FAUST, SCAPE and Horse Gallop meshes 4–19 % of the
//! corners are obtuse and 97–100 % of those are split (geodesics bench,
//! `fmm`); on a sheared grid whose every triangle is obtuse the result is
//! exact to rounding.
//!
//! Hand-written: no maintained Rust crate computes geodesics on triangle
//! meshes by fast marching (on crates.io, `geodesic` builds ray-tracing
//! scenes and `fmm` manages Factorio mods).

use crate::geometry::Adjacency;
use crate::mesh::TriMesh;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Triangles crossed at most while unfolding around an obtuse corner.
pub const MAX_UNFOLD_STEPS: usize = 10;
/// An unfolded vertex farther from the obtuse corner than this many times
/// the corner's longer edge is not used (the unfolded strip has drifted
/// from the surface).
pub const MAX_UNFOLD_REACH: f64 = 4.0;

/// One (real or virtual) triangle update: vertex `c` from `p` and `q`, in
/// the flattened triangle's frame p = (0, 0), q = (pq, 0), c = (cx, cy)
/// with cy > 0 (precomputed so that an update needs two square roots).
#[derive(Debug, Clone, Copy)]
struct Update {
    c: u32,
    p: u32,
    q: u32,
    /// The end (`p` or `q`) that is an unfolded vertex, whose straight
    /// line to `c` is no mesh edge, or `u32::MAX`.
    unfolded: u32,
    pq: f64,
    cx: f64,
    cy: f64,
    /// Length of that straight line (0 when none).
    unfolded_edge: f64,
}

impl Update {
    /// From the side lengths; `None` for a degenerate triangle.
    fn new(c: u32, p: u32, q: u32, pq: f64, pc: f64, qc: f64) -> Option<Self> {
        let cx = (pc * pc - qc * qc + pq * pq) / (2.0 * pq);
        let cy = (pc * pc - cx * cx).sqrt();
        // NaN fails the test too
        (cy > 0.0 && pq > 0.0).then_some(Update {
            c,
            p,
            q,
            unfolded: u32::MAX,
            pq,
            cx,
            cy,
            unfolded_edge: 0.0,
        })
    }
}

/// Precomputed triangle updates of one mesh, built once and used for any
/// number of sources.
#[derive(Debug, Clone)]
pub struct FastMarching {
    n: usize,
    updates: Vec<Update>,
    /// Row v: the updates in which v is `p` or `q`,
    /// `by_vertex[offsets[v]..offsets[v + 1]]`.
    offsets: Vec<u32>,
    by_vertex: Vec<u32>,
    /// Obtuse corners, and how many of them were split by unfolding.
    obtuse: usize,
    split: usize,
}

type V2 = [f64; 2];

fn dist3(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn cross2(a: V2, b: V2) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

fn len2(a: V2) -> f64 {
    a[0].hypot(a[1])
}

/// Vertex → incident faces, in compressed rows.
fn vertex_faces(mesh: &TriMesh) -> (Vec<u32>, Vec<u32>) {
    let n = mesh.n_vertices();
    let mut offsets = vec![0u32; n + 1];
    for f in &mesh.faces {
        for &v in f {
            offsets[v as usize + 1] += 1;
        }
    }
    for v in 0..n {
        offsets[v + 1] += offsets[v];
    }
    let mut fill = offsets.clone();
    let mut faces = vec![0u32; offsets[n] as usize];
    for (fi, f) in mesh.faces.iter().enumerate() {
        for &v in f {
            faces[fill[v as usize] as usize] = fi as u32;
            fill[v as usize] += 1;
        }
    }
    (offsets, faces)
}

impl FastMarching {
    /// Precompute the triangle updates of `mesh` (#V × 3 positions, #F × 3
    /// faces), splitting obtuse corners by unfolding. Zero-area faces (SPEC
    /// §1) give no triangle update; their edges still give edge updates.
    pub fn new(mesh: &TriMesh) -> Self {
        let n = mesh.n_vertices();
        let zero = mesh.zero_area_faces();
        let (vf_off, vf) = vertex_faces(mesh);
        let pos = &mesh.positions;
        let len = |a: u32, b: u32| dist3(pos[a as usize], pos[b as usize]);
        // the face other than `f` holding edge (a, b), if any
        let across = |f: usize, a: u32, b: u32| -> Option<usize> {
            vf[vf_off[a as usize] as usize..vf_off[a as usize + 1] as usize]
                .iter()
                .map(|&g| g as usize)
                .find(|&g| g != f && mesh.faces[g].contains(&b))
        };
        let mut updates = Vec::with_capacity(3 * mesh.n_faces());
        let (mut obtuse, mut split) = (0, 0);
        for (fi, f) in mesh.faces.iter().enumerate() {
            if zero[fi] {
                continue;
            }
            for k in 0..3 {
                let (c, p, q) = (f[k], f[(k + 1) % 3], f[(k + 2) % 3]);
                let (pq, pc, qc) = (len(p, q), len(p, c), len(q, c));
                updates.extend(Update::new(c, p, q, pq, pc, qc));
                // (a right angle computed as slightly obtuse needs no split)
                if pc * pc + qc * qc >= pq * pq * (1.0 - 1e-9) {
                    continue; // not obtuse at c
                }
                obtuse += 1;
                // c at the origin, p on the +x axis, q at angle θ > 90°
                let cos = (pc * pc + qc * qc - pq * pq) / (2.0 * pc * qc);
                let sin = (1.0 - cos * cos).max(0.0).sqrt();
                let p2 = [pc, 0.0];
                let q2 = [qc * cos, qc * sin];
                // directions that leave both parts non-obtuse at c lie
                // between `lo` (90° before q) and `hi` (90° after p)
                let lo = [sin, -cos];
                let hi = [0.0, 1.0];
                let reach = MAX_UNFOLD_REACH * pc.max(qc);
                let (mut a, mut b, mut a2, mut b2, mut face) = (p, q, p2, q2, fi);
                let mut found = None;
                for _ in 0..MAX_UNFOLD_STEPS {
                    let Some(g) = across(face, a, b) else { break };
                    if zero[g] {
                        break;
                    }
                    let d = mesh.faces[g]
                        .into_iter()
                        .find(|&v| v != a && v != b)
                        .expect("a face has three distinct corners");
                    if d == c {
                        break;
                    }
                    // lay d flat across the edge (a, b), away from c
                    let e = [b2[0] - a2[0], b2[1] - a2[1]];
                    let l = len2(e);
                    let u = [e[0] / l, e[1] / l];
                    let mut nrm = [-u[1], u[0]];
                    if nrm[0] * a2[0] + nrm[1] * a2[1] < 0.0 {
                        nrm = [-nrm[0], -nrm[1]];
                    }
                    let (ad, bd) = (len(a, d), len(b, d));
                    let x = (ad * ad - bd * bd + l * l) / (2.0 * l);
                    let h = (ad * ad - x * x).max(0.0).sqrt();
                    let d2 = [a2[0] + x * u[0] + h * nrm[0], a2[1] + x * u[1] + h * nrm[1]];
                    if len2(d2) > reach {
                        break;
                    }
                    if cross2(lo, d2) < 0.0 {
                        (a, a2) = (d, d2); // d is on p's side of the cone
                    } else if cross2(hi, d2) > 0.0 {
                        (b, b2) = (d, d2); // on q's side
                    } else {
                        found = Some((d, d2));
                        break;
                    }
                    face = g;
                }
                if let Some((d, d2)) = found {
                    split += 1;
                    let cd = len2(d2);
                    let pd = len2([d2[0] - p2[0], d2[1] - p2[1]]);
                    let qd = len2([d2[0] - q2[0], d2[1] - q2[1]]);
                    for (a, b, ab, ac, bc) in [(p, d, pd, pc, cd), (d, q, qd, cd, qc)] {
                        updates.extend(Update::new(c, a, b, ab, ac, bc).map(|u| Update {
                            unfolded: d,
                            unfolded_edge: cd,
                            ..u
                        }));
                    }
                }
            }
        }
        let mut offsets = vec![0u32; n + 1];
        for u in &updates {
            offsets[u.p as usize + 1] += 1;
            offsets[u.q as usize + 1] += 1;
        }
        for v in 0..n {
            offsets[v + 1] += offsets[v];
        }
        let mut fill = offsets.clone();
        let mut by_vertex = vec![0u32; offsets[n] as usize];
        for (i, u) in updates.iter().enumerate() {
            for v in [u.p, u.q] {
                by_vertex[fill[v as usize] as usize] = i as u32;
                fill[v as usize] += 1;
            }
        }
        FastMarching {
            n,
            updates,
            offsets,
            by_vertex,
            obtuse,
            split,
        }
    }

    /// Number of vertices of the mesh this was built for.
    pub fn n_vertices(&self) -> usize {
        self.n
    }

    /// `(obtuse corners, of which split by unfolding)`.
    pub fn obtuse_corners(&self) -> (usize, usize) {
        (self.obtuse, self.split)
    }

    /// Distances from `source` to every vertex (`INFINITY` if unreachable),
    /// in the mesh's length unit. `adj` is the edge graph of the same mesh
    /// (for the edge updates). The slice is valid until the next call.
    pub fn field<'w>(&self, adj: &Adjacency, ws: &'w mut FmmWorkspace, source: u32) -> &'w [f64] {
        assert_eq!(adj.n_vertices(), self.n, "adjacency of another mesh");
        ws.dist.clear();
        ws.dist.resize(self.n, f64::INFINITY);
        ws.alive.clear();
        ws.alive.resize(self.n, false);
        ws.heap.clear();
        let FmmWorkspace { dist, alive, heap } = ws;
        // non-negative f64s order like their bits; ties by vertex
        let relax = |dist: &mut [f64], heap: &mut BinaryHeap<_>, v: u32, d: f64| {
            if d < dist[v as usize] {
                dist[v as usize] = d;
                heap.push(Reverse((d.to_bits(), v)));
            }
        };
        relax(dist, heap, source, 0.0);
        while let Some(Reverse((_, u))) = heap.pop() {
            if alive[u as usize] {
                continue; // a stale entry: u was accepted at a lower key
            }
            alive[u as usize] = true;
            self.accept(adj, u, dist, alive, heap, relax);
        }
        &ws.dist
    }
}

impl FastMarching {
    /// The step after `u` is accepted (its distance final), shared by
    /// [`field`](Self::field) and the truncated runs so that both accept
    /// vertices in the same order with the same values: offer every
    /// neighbour not yet accepted its edge path, and the far corner of
    /// every triangle update whose two near corners are now accepted its
    /// triangle (or unfolded-edge) value. `relax` lowers a vertex's
    /// tentative distance and queues it (the truncated runs also cut at
    /// their radius there).
    fn accept<H>(
        &self,
        adj: &Adjacency,
        u: u32,
        dist: &mut [f64],
        alive: &[bool],
        heap: &mut H,
        mut relax: impl FnMut(&mut [f64], &mut H, u32, f64),
    ) {
        let ui = u as usize;
        let du = dist[ui];
        let (nb, len) = adj.row(ui);
        for (&v, &w) in nb.iter().zip(len) {
            if !alive[v as usize] {
                relax(dist, heap, v, du + w);
            }
        }
        let rows = &self.by_vertex[self.offsets[ui] as usize..self.offsets[ui + 1] as usize];
        for &i in rows {
            let t = &self.updates[i as usize];
            if alive[t.c as usize] {
                continue;
            }
            if t.unfolded == u {
                // the split's new edge, straight across the unfolded
                // triangles: a surface path of that length
                relax(dist, heap, t.c, du + t.unfolded_edge);
            }
            let other = if t.p == u { t.q } else { t.p };
            if !alive[other as usize] {
                continue;
            }
            let (dp, dq) = (dist[t.p as usize], dist[t.q as usize]);
            if let Some(d) = triangle_update(dp, dq, t) {
                relax(dist, heap, t.c, d);
            }
        }
    }
}

impl FastMarching {
    /// Truncated fast marching: the vertices within `radius` of `source`
    /// (inclusive), with their distances, in order of acceptance. Each
    /// distance equals [`field`](Self::field)'s bit for bit: vertices are
    /// accepted in the same exact order, and a candidate above `radius` can
    /// never become the value of a vertex accepted within it. Costs time
    /// in proportion to the ball, not the mesh (only touched entries of
    /// `ws` are reset).
    pub fn ball(
        &self,
        adj: &Adjacency,
        ws: &mut FmmBallWorkspace,
        source: u32,
        radius: f64,
    ) -> Vec<(u32, f64)> {
        self.grow(adj, ws, source, radius, None);
        ws.accepted.clone()
    }

    /// Distance from `source` to `target` if it is at most `limit`: the
    /// run stops as soon as `target` is accepted (so a near target costs a
    /// small ball), or when the front passes `limit` (`None`; also `None`
    /// when `target` is unreachable). Equal to `field(source)[target]`
    /// whenever that is ≤ `limit`.
    pub fn distance_within(
        &self,
        adj: &Adjacency,
        ws: &mut FmmBallWorkspace,
        source: u32,
        target: u32,
        limit: f64,
    ) -> Option<f64> {
        self.grow(adj, ws, source, limit, Some(target))
    }

    /// Core of [`ball`](Self::ball) and
    /// [`distance_within`](Self::distance_within): the loop of
    /// [`field`](Self::field), stopped at `radius` or at `stop_at`.
    fn grow(
        &self,
        adj: &Adjacency,
        ws: &mut FmmBallWorkspace,
        source: u32,
        radius: f64,
        stop_at: Option<u32>,
    ) -> Option<f64> {
        assert_eq!(adj.n_vertices(), self.n, "adjacency of another mesh");
        ws.reset(self.n);
        let FmmBallWorkspace {
            dist,
            alive,
            touched,
            accepted,
            heap,
        } = ws;
        let mut relax = |dist: &mut [f64], heap: &mut BinaryHeap<_>, v: u32, d: f64| {
            if d <= radius && d < dist[v as usize] {
                if dist[v as usize] == f64::INFINITY {
                    touched.push(v);
                }
                dist[v as usize] = d;
                heap.push(Reverse((d.to_bits(), v)));
            }
        };
        relax(dist, heap, source, 0.0);
        while let Some(Reverse((_, u))) = heap.pop() {
            if alive[u as usize] {
                continue; // stale entry
            }
            alive[u as usize] = true;
            accepted.push((u, dist[u as usize]));
            if stop_at == Some(u) {
                return Some(dist[u as usize]);
            }
            self.accept(adj, u, dist, alive, heap, &mut relax);
        }
        None
    }
}

/// Reusable buffers for truncated fast-marching runs
/// ([`FastMarching::ball`], [`FastMarching::distance_within`]): between
/// runs only the entries the last run touched are reset, so a small ball
/// costs time in proportion to its size.
#[derive(Debug, Clone, Default)]
pub struct FmmBallWorkspace {
    dist: Vec<f64>,
    alive: Vec<bool>,
    touched: Vec<u32>,
    accepted: Vec<(u32, f64)>,
    heap: BinaryHeap<Reverse<(u64, u32)>>,
}

impl FmmBallWorkspace {
    /// Empty buffers (sized on first use).
    pub fn new() -> Self {
        Self::default()
    }

    fn reset(&mut self, n: usize) {
        if self.dist.len() != n {
            self.dist.clear();
            self.dist.resize(n, f64::INFINITY);
            self.alive.clear();
            self.alive.resize(n, false);
        } else {
            for &v in &self.touched {
                self.dist[v as usize] = f64::INFINITY;
                self.alive[v as usize] = false;
            }
        }
        self.touched.clear();
        self.accepted.clear();
        self.heap.clear();
    }
}

/// Candidate distance of `t.c` from `t.p` and `t.q` at distances `dp`,
/// `dq` across the flattened triangle (see the module doc), or `None` when
/// the wave does not enter through pq or the candidate would not be causal.
#[inline]
fn triangle_update(dp: f64, dq: f64, t: &Update) -> Option<f64> {
    let (pq, cx, cy) = (t.pq, t.cx, t.cy);
    // virtual source s = (sx, sy), sy ≤ 0
    let sx = (dp * dp - dq * dq + pq * pq) / (2.0 * pq);
    let sy = -(dp * dp - sx * sx).sqrt();
    // the segment s → c crosses the line pq at x = (sx·cy − sy·cx) / (cy − sy);
    // 0 ≤ x ≤ pq, multiplied by cy − sy > 0 (NaN fails the test)
    let cross = sx * cy - sy * cx;
    if !(cross >= 0.0 && cross <= pq * (cy - sy)) {
        return None;
    }
    let d = ((cx - sx) * (cx - sx) + (cy - sy) * (cy - sy)).sqrt();
    (d >= dp.max(dq)).then_some(d)
}

/// Reusable buffers for fast-marching runs on one mesh.
#[derive(Debug, Clone, Default)]
pub struct FmmWorkspace {
    dist: Vec<f64>,
    alive: Vec<bool>,
    /// Exact keys (f64 bits, vertex): unlike Dijkstra's label-correcting
    /// queues, fast marching must accept vertices in exact order, because a
    /// triangle update reads its two accepted corners' final values.
    heap: BinaryHeap<Reverse<(u64, u32)>>,
}

impl FmmWorkspace {
    /// Empty buffers (sized on first use).
    pub fn new() -> Self {
        Self::default()
    }
}

/// Fast-marching distances from one source (builds the tables each call;
/// reuse a [`FastMarching`] for many sources).
pub fn single_source(mesh: &TriMesh, adj: &Adjacency, source: u32) -> Vec<f64> {
    FastMarching::new(mesh)
        .field(adj, &mut FmmWorkspace::new(), source)
        .to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geodesic::dijkstra;
    use crate::synth;

    /// Largest |computed − exact| over the vertices, for fast marching and
    /// for Dijkstra, from `source`.
    fn max_errors(m: &TriMesh, source: u32, exact: impl Fn(usize) -> f64) -> (f64, f64) {
        let adj = Adjacency::from_mesh(m);
        let f = single_source(m, &adj, source);
        let d = dijkstra::single_source(&adj, source);
        (0..m.n_vertices()).fold((0.0, 0.0), |(ef, ed), v| {
            let e = exact(v);
            (ef.max((f[v] - e).abs()), ed.max((d[v] - e).abs()))
        })
    }

    /// A grid sheared along x by 0.9 × y: every cell is split along its
    /// long diagonal, so every triangle has a 132° corner.
    fn sheared_grid() -> TriMesh {
        let mut m = synth::plane_grid(30, 30, 1.0, 1.0);
        for p in m.positions.iter_mut() {
            p[0] += 0.9 * p[1];
        }
        m
    }

    #[test]
    fn plane_grids_are_exact_where_dijkstra_is_not() {
        let sheared = sheared_grid();
        let (obtuse, split) = FastMarching::new(&sheared).obtuse_corners();
        assert!(obtuse >= 1800 && split == obtuse, "{obtuse} {split}");
        let cases = [
            (synth::plane_grid(30, 20, 3.0, 1.6), 31, [0, 228, 650, 108]),
            (sheared, 31, [0, 480, 960, 29]),
        ];
        for (m, row, sources) in cases {
            assert_eq!(m.n_vertices() % row, 0);
            for s in sources {
                let p = &m.positions;
                let (fmm, dij) = max_errors(&m, s, |v| dist3(p[v], p[s as usize]));
                // Dijkstra is off by 0.04–0.67 here
                assert!(fmm < 1e-12, "source {s}: fast marching off by {fmm}");
                assert!(dij > 0.03, "source {s}: Dijkstra off by only {dij}");
            }
        }
    }

    #[test]
    fn cylinder_is_exact_once_unrolled() {
        let (r, height, n, rings) = (1.0, 3.0, 40usize, 25usize);
        let m = synth::cylinder(r, height, n, rings);
        // the prism of flat rectangles unrolls to a periodic strip: a
        // circumferential step is the chord c, a vertical step dz
        let c = 2.0 * r * (std::f64::consts::PI / n as f64).sin();
        let dz = height / rings as f64;
        for (i0, j0) in [(0usize, 0usize), (13, 12), (39, 25)] {
            let exact = |v: usize| {
                let (i, j) = (v % n, v / n);
                let k1 = (i + n - i0) % n;
                let k = k1.min(n - k1) as f64;
                ((k * c).powi(2) + ((j as f64 - j0 as f64) * dz).powi(2)).sqrt()
            };
            let (fmm, dij) = max_errors(&m, (j0 * n + i0) as u32, exact);
            assert!(fmm < 1e-12, "({i0}, {j0}): fast marching off by {fmm}");
            assert!(dij > 0.1, "({i0}, {j0}): Dijkstra off by only {dij}");
        }
    }

    #[test]
    fn sphere_error_is_below_dijkstra_and_falls_with_refinement() {
        // great-circle distance on the unit sphere from an equator vertex;
        // the error also holds the polyhedron's own O(h²) shortfall
        let mut last = f64::INFINITY;
        for (n_lat, n_lon) in [(16, 32), (32, 64), (64, 128)] {
            let m = synth::uv_sphere(1.0, n_lat, n_lon);
            let s = 1 + (n_lat / 2 - 1) * n_lon;
            let p = &m.positions;
            let great = |v: usize| {
                let d: f64 = (0..3).map(|k| p[v][k] * p[s][k]).sum();
                d.clamp(-1.0, 1.0).acos()
            };
            let (fmm, dij) = max_errors(&m, s as u32, great);
            // measured: fast marching 0.129, 0.076, 0.045; Dijkstra 0.345–0.349
            assert!(fmm < 0.4 * dij, "{n_lat}×{n_lon}: {fmm} vs Dijkstra {dij}");
            assert!(fmm < 0.7 * last, "{n_lat}×{n_lon}: {fmm} after {last}");
            last = fmm;
        }
        assert!(last < 0.05);
    }

    /// Fast marching never above edge-graph Dijkstra, never (beyond
    /// rounding) below the straight-line distance.
    fn check_bounds(name: &str, m: &TriMesh) {
        let adj = Adjacency::from_mesh(m);
        let fm = FastMarching::new(m);
        let mut ws = FmmWorkspace::new();
        let n = m.n_vertices();
        let mut below = 0.0f64;
        for s in (0..n as u32).step_by(n / 5 + 1) {
            let f = fm.field(&adj, &mut ws, s).to_vec();
            let d = dijkstra::single_source(&adj, s);
            let ps = m.positions[s as usize];
            for v in 0..n {
                assert!(
                    f[v] <= d[v],
                    "{name}: {s} → {v}: {} > Dijkstra {}",
                    f[v],
                    d[v]
                );
                let e = dist3(m.positions[v], ps);
                assert!(
                    f[v] >= e * (1.0 - 1e-12),
                    "{name}: {s} → {v}: {} < {e}",
                    f[v]
                );
                if d[v] > 0.0 {
                    below = below.max(1.0 - f[v] / d[v]);
                }
            }
        }
        // and it is not Dijkstra in disguise
        assert!(below > 0.05, "{name}: at most {below} below Dijkstra");
    }

    #[test]
    fn between_euclidean_and_dijkstra_on_the_creature_and_a_real_mesh() {
        check_bounds("creature", &synth::creature(&synth::Pose::numbered(3)));
        check_bounds("torus", &synth::torus(1.0, 0.3, 60, 20));
        let dir = std::env::var_os("ISOCORR_DATA")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(|| {
                std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data")
            });
        let path = dir.join("tosca/cat0.off");
        if !path.is_file() {
            eprintln!(
                "SKIPPED: real data {} not found (set ISOCORR_DATA)",
                path.display()
            );
            return;
        }
        let m = crate::mesh::io::read_mesh(&path, &Default::default())
            .unwrap()
            .mesh;
        check_bounds("cat0", &m);
        eprintln!("cat0: checked {} vertices", m.n_vertices());
    }

    #[test]
    fn truncated_runs_equal_the_full_field_inside_the_ball() {
        let m = synth::creature(&synth::Pose::numbered(2));
        let adj = Adjacency::from_mesh(&m);
        let fm = FastMarching::new(&m);
        let (mut ws, mut bws) = (FmmWorkspace::new(), FmmBallWorkspace::new());
        for (s, radius) in [(0u32, 0.3), (1234, 0.05), (3000, 1.0), (77, 0.0)] {
            let full = fm.field(&adj, &mut ws, s).to_vec();
            let ball = fm.ball(&adj, &mut bws, s, radius);
            let inside: Vec<usize> = (0..full.len()).filter(|&v| full[v] <= radius).collect();
            assert_eq!(ball.len(), inside.len(), "source {s}, radius {radius}");
            assert!(ball.len() > 1 || radius == 0.0, "a trivial ball: {radius}");
            for &(v, d) in &ball {
                assert_eq!(d.to_bits(), full[v as usize].to_bits(), "{s} → {v}");
            }
            // acceptance order is non-decreasing, as in the full run
            assert!(ball.windows(2).all(|w| w[0].1 <= w[1].1));
            // distance_within: exact inside, None beyond, early stop
            for v in (0..full.len() as u32).step_by(97) {
                let got = fm.distance_within(&adj, &mut bws, s, v, radius);
                let want = (full[v as usize] <= radius).then_some(full[v as usize]);
                assert_eq!(got.map(f64::to_bits), want.map(f64::to_bits), "{s} → {v}");
            }
        }
        // unbounded: every vertex, exactly the full field
        let full = fm.field(&adj, &mut ws, 500).to_vec();
        let d = fm.distance_within(&adj, &mut bws, 500, 4321, f64::INFINITY);
        assert_eq!(d, Some(full[4321]));
    }

    #[test]
    fn unreferenced_and_isolated_sources() {
        // a triangle plus an unreferenced vertex
        let m = TriMesh {
            positions: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [5.0; 3]],
            faces: vec![[0, 1, 2]],
        };
        let adj = Adjacency::from_mesh(&m);
        let f = single_source(&m, &adj, 3);
        assert_eq!(f, vec![f64::INFINITY, f64::INFINITY, f64::INFINITY, 0.0]);
        let f = single_source(&m, &adj, 1);
        assert_eq!(f[..3], [1.0, 0.0, 2f64.sqrt()]);
        assert_eq!(f[3], f64::INFINITY);
    }
}
