//! Intrinsic Delaunay Laplacian: the cotangent Laplacian of the intrinsic
//! Delaunay triangulation of a mesh (Bobenko & Springborn 2007; the flip
//! algorithm as in Sharp, Soliman & Crane, "Navigating intrinsic
//! triangulations", 2019 — read, not copied).
//!
//! The surface is kept (same vertices, same metric), only its triangulation
//! changes: every interior edge whose two opposite corners have
//! cot α + cot β < 0 is flipped, the new edge's length taken from the quad
//! unfolded into the plane, until no such edge is left. The result is
//! Delaunay, so every cotangent weight is ≥ 0 (a maximum principle the
//! extrinsic cotan Laplacian lacks on meshes with obtuse triangles: FAUST
//! has ≈ 9 % negative-weight edges), while the Dirichlet energy is still
//! that of a piecewise-linear finite element on the same surface. No
//! signposts (tangent directions) are tracked: the Laplacian needs only
//! edge lengths and connectivity.
//!
//! Conventions and active vertices are those of [`super::laplacian`]:
//! rows = vertices of the non-degenerate faces, increasing; stiffness
//! positive semi-definite with zero row sums; lumped mass = mixed Voronoi
//! areas, here of the intrinsic triangles (computed from edge lengths).
//! Boundary edges are never flipped. A mesh that is not edge-manifold or not
//! consistently oriented (an undirected edge in more than two faces, or a
//! directed edge twice) cannot carry the halfedge structure: it falls back
//! to the plain cotan Laplacian and says why.

use super::laplacian::{cotan_laplacian, Laplacian};
use crate::mesh::{TriMesh, VertexId};

const NONE: u32 = u32::MAX;

/// An edge is flipped when cot α + cot β is below −this: a small margin
/// keeps (nearly) cocircular quads, whose sum rounds to ±0, from being
/// flipped back and forth.
const DELAUNAY_EPS: f64 = 1e-12;

/// The flip loop gives up after this many flips per edge (measured on the
/// data meshes: at most 0.25 per edge, horse-gallop's 6185 on 25274 edges).
pub const MAX_FLIPS_PER_EDGE: usize = 20;

/// A triangulation by edge lengths and halfedges. Edge e owns halfedges
/// 2e and 2e + 1 (twins); a halfedge without a face (the outside of a
/// boundary edge) has `next == NONE`.
#[derive(Debug, Clone)]
pub struct IntrinsicMesh {
    /// #H tail vertex of each halfedge.
    pub tail: Vec<u32>,
    /// #H next halfedge around its face, `NONE` outside the surface.
    pub next: Vec<u32>,
    /// #E length of each edge (mesh units).
    pub length: Vec<f64>,
    /// Number of mesh vertices (including inactive ones).
    pub n_vertices: usize,
}

/// What [`intrinsic_delaunay_laplacian`] did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct IntrinsicStats {
    /// Edges flipped.
    pub flips: usize,
    /// Edges of the triangulation.
    pub edges: usize,
    /// Why the plain cotan Laplacian was used instead, if it was.
    pub fallback: Option<String>,
}

impl IntrinsicMesh {
    /// The halfedge structure of `mesh`'s non-degenerate faces, lengths
    /// from the vertex positions. Err: why the mesh cannot carry one.
    pub fn from_mesh(mesh: &TriMesh) -> Result<IntrinsicMesh, String> {
        let zero = mesh.zero_area_faces();
        // directed edges (a, b, face, corner), sorted by undirected key so
        // that twins are adjacent; a fixed order keeps edge ids deterministic
        let mut dir: Vec<(u32, u32, u32, u8)> = Vec::with_capacity(3 * mesh.n_faces());
        for (fi, f) in mesh.faces.iter().enumerate() {
            if zero[fi] {
                continue;
            }
            for k in 0..3 {
                dir.push((f[k], f[(k + 1) % 3], fi as u32, k as u8));
            }
        }
        dir.sort_unstable_by_key(|&(a, b, fi, k)| (a.min(b), a.max(b), a > b, fi, k));
        let mut tail = Vec::with_capacity(2 * dir.len());
        let mut length = Vec::with_capacity(dir.len());
        // halfedge of each (face, corner): the edge from corner k to k + 1
        let mut he_of = vec![NONE; 3 * mesh.n_faces()];
        let len = |a: u32, b: u32| {
            let (p, q) = (mesh.positions[a as usize], mesh.positions[b as usize]);
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
        };
        let mut i = 0;
        while i < dir.len() {
            let (a, b, fi, k) = dir[i];
            let key = (a.min(b), a.max(b));
            let mut j = i + 1;
            while j < dir.len() && (dir[j].0.min(dir[j].1), dir[j].0.max(dir[j].1)) == key {
                j += 1;
            }
            let e = length.len() as u32;
            match j - i {
                1 => {
                    he_of[3 * fi as usize + k as usize] = 2 * e;
                    tail.extend([a, b]);
                }
                2 => {
                    let (a2, _, fi2, k2) = dir[i + 1];
                    if a2 == a {
                        return Err(format!(
                            "edge {}–{} runs the same way in two faces (inconsistent orientation or a duplicate face)",
                            key.0, key.1
                        ));
                    }
                    he_of[3 * fi as usize + k as usize] = 2 * e;
                    he_of[3 * fi2 as usize + k2 as usize] = 2 * e + 1;
                    tail.extend([a, b]);
                }
                n => {
                    return Err(format!(
                        "edge {}–{} is shared by {n} faces (not edge-manifold)",
                        key.0, key.1
                    ))
                }
            }
            length.push(len(a, b));
            i = j;
        }
        let mut next = vec![NONE; tail.len()];
        for (fi, z) in zero.iter().enumerate() {
            if *z {
                continue;
            }
            for k in 0..3 {
                next[he_of[3 * fi + k] as usize] = he_of[3 * fi + (k + 1) % 3];
            }
        }
        Ok(IntrinsicMesh {
            tail,
            next,
            length,
            n_vertices: mesh.n_vertices(),
        })
    }

    /// Number of edges.
    pub fn n_edges(&self) -> usize {
        self.length.len()
    }

    fn len_of(&self, h: u32) -> f64 {
        self.length[(h / 2) as usize]
    }

    /// cot of the corner opposite halfedge h in its face (h must have one).
    fn cot_opposite(&self, h: u32) -> f64 {
        let h1 = self.next[h as usize];
        let h2 = self.next[h1 as usize];
        let (a, b, c) = (self.len_of(h), self.len_of(h1), self.len_of(h2));
        (b * b + c * c - a * a) / (4.0 * triangle_area(a, b, c))
    }

    /// Flips every interior non-Delaunay edge until none is left; returns
    /// the number of flips. Edges are visited from a queue seeded in edge
    /// order, each flip re-queueing its quad's four sides: deterministic.
    /// Err after more than [`MAX_FLIPS_PER_EDGE`] × #E flips: in exact
    /// arithmetic the algorithm terminates, so this only guards against
    /// rounding making it cycle (the triangulation is then unusable).
    pub fn flip_to_delaunay(&mut self) -> Result<usize, String> {
        let ne = self.n_edges();
        let mut queued = vec![true; ne];
        let mut queue: std::collections::VecDeque<u32> = (0..ne as u32).collect();
        let mut flips = 0;
        while let Some(e) = queue.pop_front() {
            queued[e as usize] = false;
            let (h, t) = (2 * e, 2 * e + 1);
            if self.next[h as usize] == NONE || self.next[t as usize] == NONE {
                continue; // boundary: never flipped
            }
            if self.cot_opposite(h) + self.cot_opposite(t) >= -DELAUNAY_EPS {
                continue;
            }
            if let Some(sides) = self.flip(e) {
                flips += 1;
                if flips > MAX_FLIPS_PER_EDGE * ne.max(1) {
                    return Err(format!(
                        "edge flips did not terminate ({flips} on {ne} edges)"
                    ));
                }
                for s in sides {
                    let se = (s / 2) as usize;
                    if !queued[se] {
                        queued[se] = true;
                        queue.push_back(se as u32);
                    }
                }
            }
        }
        Ok(flips)
    }

    /// Flips edge e inside its quad; None (nothing changed) when it cannot
    /// be flipped (both halfedges in one face, or the new triangles would
    /// be degenerate). Returns the quad's four side halfedges.
    pub fn flip(&mut self, e: u32) -> Option<[u32; 4]> {
        let (h, t) = (2 * e, 2 * e + 1);
        // h: a→b, h1: b→c, h2: c→a;  t: b→a, t1: a→d, t2: d→b
        let h1 = self.next[h as usize];
        let h2 = self.next[h1 as usize];
        let t1 = self.next[t as usize];
        let t2 = self.next[t1 as usize];
        if h1 == t || h2 == t {
            return None;
        }
        let (l, l1, l2) = (self.length[e as usize], self.len_of(h1), self.len_of(h2));
        let (m1, m2) = (self.len_of(t1), self.len_of(t2));
        // unfold: a at the origin, b on +x, c above, d below
        let xc = (l * l + l2 * l2 - l1 * l1) / (2.0 * l);
        let yc = 2.0 * triangle_area(l, l1, l2) / l;
        let xd = (l * l + m1 * m1 - m2 * m2) / (2.0 * l);
        let yd = -2.0 * triangle_area(l, m1, m2) / l;
        let new = ((xc - xd).powi(2) + (yc - yd).powi(2)).sqrt();
        // the new triangles (c, a, d) and (d, b, c) must be proper
        if !(new > 0.0 && new.is_finite())
            || triangle_area(new, l2, m1) <= 0.0
            || triangle_area(new, m2, l1) <= 0.0
        {
            return None;
        }
        let c = self.tail[h2 as usize];
        let d = self.tail[t2 as usize];
        // h: c→d in (h, t2, h1); t: d→c in (t, h2, t1)
        self.tail[h as usize] = c;
        self.tail[t as usize] = d;
        self.next[h as usize] = t2;
        self.next[t2 as usize] = h1;
        self.next[h1 as usize] = h;
        self.next[t as usize] = h2;
        self.next[h2 as usize] = t1;
        self.next[t1 as usize] = t;
        self.length[e as usize] = new;
        Some([h1, h2, t1, t2])
    }

    /// Sum of the face areas (from the edge lengths).
    pub fn area(&self) -> f64 {
        let mut s = 0.0;
        for h in 0..self.tail.len() as u32 {
            let h1 = self.next[h as usize];
            // one halfedge per face: the one of smallest id
            if h1 == NONE || h > h1 || h > self.next[h1 as usize] {
                continue;
            }
            let h2 = self.next[h1 as usize];
            s += triangle_area(self.len_of(h), self.len_of(h1), self.len_of(h2));
        }
        s
    }

    /// Cotangent weight of each edge, w_e = (cot α + cot β) / 2 (one term
    /// on a boundary edge).
    pub fn edge_weights(&self) -> Vec<f64> {
        let mut w = vec![0.0; self.n_edges()];
        for h in 0..self.tail.len() as u32 {
            if self.next[h as usize] != NONE {
                w[(h / 2) as usize] += 0.5 * self.cot_opposite(h);
            }
        }
        w
    }

    /// The cotan stiffness and mixed Voronoi mass of this triangulation, in
    /// [`Laplacian`]'s conventions. Err when a weight or mass is not finite
    /// (a triangle degenerate beyond what the flips could repair).
    pub fn laplacian(&self) -> Result<Laplacian, String> {
        let nv = self.n_vertices;
        let mut area = vec![0.0; nv];
        for h in 0..self.tail.len() as u32 {
            let h1 = self.next[h as usize];
            if h1 == NONE {
                continue;
            }
            // the mixed Voronoi share (Meyer et al. 2003) of h's tail vertex
            // in h's face, from lengths: a = |h|, b = |h1|, c = |h2| (c is the
            // side through the tail vertex, with a)
            let h2 = self.next[h1 as usize];
            let (a, b, c) = (self.len_of(h), self.len_of(h1), self.len_of(h2));
            let at = triangle_area(a, b, c);
            // cos of the angle at the tail vertex (between a and c), at the
            // head of h (between a and b), and at the third corner
            let obtuse_here = a * a + c * c < b * b;
            let obtuse_other = a * a + b * b < c * c || b * b + c * c < a * a;
            let share = if obtuse_here {
                0.5 * at
            } else if obtuse_other {
                0.25 * at
            } else {
                // (|a|² cot(opposite a) + |c|² cot(opposite c)) / 8
                let cot_a = (b * b + c * c - a * a) / (4.0 * at);
                let cot_c = (a * a + b * b - c * c) / (4.0 * at);
                (a * a * cot_a + c * c * cot_c) / 8.0
            };
            area[self.tail[h as usize] as usize] += share;
        }
        let mut row_of = vec![None; nv];
        let mut vertices = Vec::new();
        let mut mass = Vec::new();
        for (v, &a) in area.iter().enumerate() {
            if !a.is_finite() {
                return Err(format!("vertex {v} has a non-finite intrinsic area"));
            }
            if a > 0.0 {
                row_of[v] = Some(vertices.len() as u32);
                vertices.push(VertexId(v as u32));
                mass.push(a);
            }
        }
        let w = self.edge_weights();
        let mut half: Vec<(u32, u32, f64)> = Vec::with_capacity(w.len());
        for (e, &we) in w.iter().enumerate() {
            if !we.is_finite() {
                return Err(format!("edge {e} has a non-finite cotan weight"));
            }
            let (i, j) = (self.tail[2 * e], self.tail[2 * e + 1]);
            // a self-loop (possible in an intrinsic triangulation) carries no
            // energy: w (x_i − x_i)² = 0
            let (Some(ri), Some(rj)) = (row_of[i as usize], row_of[j as usize]) else {
                return Err(format!("edge {e} has an endpoint of zero area"));
            };
            if ri != rj {
                half.push((ri.min(rj), ri.max(rj), we));
            }
        }
        // parallel edges (also intrinsic-only) are summed in a fixed order
        let n = vertices.len();
        let stiffness = super::laplacian::stiffness_from_edge_weights(n, half);
        Ok(Laplacian {
            stiffness,
            mass,
            vertices,
            row_of,
        })
    }
}

/// Area of a triangle with sides a, b, c (Kahan's stable Heron formula);
/// 0 when the sides violate the triangle inequality.
pub fn triangle_area(a: f64, b: f64, c: f64) -> f64 {
    // sort descending: a ≥ b ≥ c
    let (mut a, mut b, mut c) = (a, b, c);
    if a < b {
        std::mem::swap(&mut a, &mut b);
    }
    if b < c {
        std::mem::swap(&mut b, &mut c);
    }
    if a < b {
        std::mem::swap(&mut a, &mut b);
    }
    let p = (a + (b + c)) * (c - (a - b)) * (c + (a - b)) * (a + (b - c));
    if p > 0.0 {
        0.25 * p.sqrt()
    } else {
        0.0
    }
}

/// The intrinsic Delaunay Laplacian of `mesh`, or the plain cotan one when
/// the mesh cannot carry it (`stats.fallback` says why).
pub fn intrinsic_delaunay_laplacian(mesh: &TriMesh) -> (Laplacian, IntrinsicStats) {
    let result = IntrinsicMesh::from_mesh(mesh).and_then(|mut im| {
        let flips = im.flip_to_delaunay()?;
        let lap = im.laplacian()?;
        Ok((lap, flips, im.n_edges()))
    });
    match result {
        Ok((lap, flips, edges)) => (
            lap,
            IntrinsicStats {
                flips,
                edges,
                fallback: None,
            },
        ),
        Err(why) => (
            cotan_laplacian(mesh),
            IntrinsicStats {
                fallback: Some(why),
                ..Default::default()
            },
        ),
    }
}

/// [`auto_laplacian`] switches to the intrinsic Delaunay Laplacian when
/// more than this share of a mesh's edges has a negative cotan weight.
/// Chosen from the data (docs/dense.md, session 10): on the meshes of
/// manifests/paper.csv the share is ≤ 0.8 % (TOSCA, SCAPE, remeshed
/// targets), 1.5–9 % (pjump, FAUST) or 18–20 % (Horse Gallop, pdance), and
/// the intrinsic Laplacian changed the dense maps of the first group by
/// noise only, of the second by ≤ 3 % either way, and of the third by up
/// to −16 % (hg6-hg31, the five Table 1 rows): the threshold sits in the
/// gap between the last two groups, so the flips are paid only there.
pub const AUTO_NEGATIVE_SHARE: f64 = 0.12;

/// The share of `lap`'s edges (off-diagonal stiffness pairs) whose cotan
/// weight cot α + cot β is negative (stiffness entry > 0); 0 for a
/// Laplacian without edges.
pub fn negative_weight_share(lap: &Laplacian) -> f64 {
    let w = lap.stiffness.as_ref();
    let (mut edges, mut negative) = (0usize, 0usize);
    for j in 0..lap.n_active() {
        for (i, v) in w.row_idx_of_col(j).zip(w.val_of_col(j)) {
            // each edge once: the upper triangle
            if i < j {
                edges += 1;
                negative += (*v > 0.0) as usize;
            }
        }
    }
    if edges == 0 {
        0.0
    } else {
        negative as f64 / edges as f64
    }
}

/// The Laplacian of `LaplacianKind::Auto`: the plain cotan Laplacian,
/// unless more than [`AUTO_NEGATIVE_SHARE`] of its edges have a negative
/// weight, then the intrinsic Delaunay one ([`intrinsic_delaunay_laplacian`],
/// which itself falls back to cotan on a mesh that cannot carry it).
/// Returns the share measured and whether the intrinsic one was built.
/// Why a rule and not always one or the other: on meshes with few obtuse
/// triangles the two give the same maps to the 4th digit (session 5) but
/// single pairs moved either way, so the flips are paid only where the
/// cotan operator is measurably poor.
pub fn auto_laplacian(mesh: &TriMesh) -> (Laplacian, f64, bool) {
    let cotan = cotan_laplacian(mesh);
    let share = negative_weight_share(&cotan);
    if share > AUTO_NEGATIVE_SHARE {
        (intrinsic_delaunay_laplacian(mesh).0, share, true)
    } else {
        (cotan, share, false)
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // index loops read as the matrix formulas
mod tests {
    use super::*;
    use crate::dense::eigen::{smallest_eigenpairs, EigenOptions};
    use crate::dense::laplacian::tests::dense_of;
    use crate::synth::{creature, uv_sphere, Pose};
    use std::f64::consts::PI;

    /// A planar nx × ny grid, cells split along the diagonal, vertex (i, j)
    /// at `at(i, j)`.
    fn grid(nx: usize, ny: usize, at: impl Fn(usize, usize) -> [f64; 3]) -> TriMesh {
        let id = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
        let mut positions = Vec::new();
        for j in 0..=ny {
            for i in 0..=nx {
                positions.push(at(i, j));
            }
        }
        let mut faces = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i, j + 1), id(i + 1, j + 1));
                faces.push([a, b, c]);
                faces.push([b, d, c]);
            }
        }
        TriMesh { positions, faces }
    }

    /// A sphere whose rings are staggered by half a cell: with many rings
    /// and few segments every triangle is a sliver with an apex angle near
    /// 180° (a badly triangulated, but exact-vertex, sphere).
    fn staggered_sphere(r: f64, n_lat: usize, n_lon: usize) -> TriMesh {
        let mut positions = vec![[0.0, 0.0, r]];
        for k in 1..n_lat {
            let th = PI * k as f64 / n_lat as f64;
            for i in 0..n_lon {
                let ph = 2.0 * PI * (i as f64 + 0.5 * (k % 2) as f64) / n_lon as f64;
                positions.push([
                    r * th.sin() * ph.cos(),
                    r * th.sin() * ph.sin(),
                    r * th.cos(),
                ]);
            }
        }
        let south = positions.len() as u32;
        positions.push([0.0, 0.0, -r]);
        let ring = |k: usize, i: usize| (1 + (k - 1) * n_lon + i % n_lon) as u32;
        let mut faces = Vec::new();
        for i in 0..n_lon {
            faces.push([0, ring(1, i), ring(1, i + 1)]);
            faces.push([south, ring(n_lat - 1, i + 1), ring(n_lat - 1, i)]);
        }
        for k in 1..n_lat - 1 {
            for i in 0..n_lon {
                let (a, b, c, d) = (
                    ring(k, i),
                    ring(k, i + 1),
                    ring(k + 1, i),
                    ring(k + 1, i + 1),
                );
                if k % 2 == 0 {
                    // ring k + 1 is shifted forward: c lies between a and b
                    faces.push([a, c, b]);
                    faces.push([b, c, d]);
                } else {
                    // ring k is shifted forward: b lies between c and d
                    faces.push([a, c, d]);
                    faces.push([a, d, b]);
                }
            }
        }
        TriMesh { positions, faces }
    }

    /// Zero row sums, exact symmetry, non-negative off-diagonal (all weights
    /// ≥ 0), positive masses summing to `area`.
    fn check_laplacian(lap: &Laplacian, area: f64) {
        let d = dense_of(lap);
        let n = lap.n_active();
        let scale = (0..n).map(|i| d[i][i]).fold(0.0, f64::max);
        for i in 0..n {
            let s: f64 = d[i].iter().sum();
            assert!(s.abs() <= 1e-12 * scale, "row {i} sums to {s}");
            for j in 0..n {
                assert_eq!(d[i][j], d[j][i], "W[{i},{j}] ≠ W[{j},{i}]");
                if i != j {
                    assert!(
                        d[i][j] <= 0.0,
                        "negative weight on edge {i}–{j}: {}",
                        -d[i][j]
                    );
                }
            }
        }
        assert!(lap.mass.iter().all(|&m| m > 0.0));
        assert!(
            (lap.area() - area).abs() <= 1e-10 * area,
            "{} vs {area}",
            lap.area()
        );
    }

    #[test]
    fn a_delaunay_mesh_is_left_alone_and_gives_the_cotan_laplacian() {
        // equilateral triangles (strictly Delaunay) and right isosceles ones
        // (cocircular quads, cot α + cot β = 0: must not flip either)
        let h = 3f64.sqrt() / 2.0;
        let meshes = [
            grid(9, 7, |i, j| [i as f64 + 0.5 * j as f64, h * j as f64, 0.0]),
            grid(8, 8, |i, j| [0.3 * i as f64, 0.3 * j as f64, 0.0]),
        ];
        for mesh in meshes {
            let (lap, stats) = intrinsic_delaunay_laplacian(&mesh);
            assert_eq!(stats.fallback, None);
            assert_eq!(stats.flips, 0);
            let cot = cotan_laplacian(&mesh);
            assert_eq!(lap.vertices, cot.vertices);
            let (a, b) = (dense_of(&lap), dense_of(&cot));
            for i in 0..a.len() {
                for j in 0..a.len() {
                    assert!(
                        (a[i][j] - b[i][j]).abs() <= 1e-12,
                        "W[{i},{j}] {} vs {}",
                        a[i][j],
                        b[i][j]
                    );
                }
                assert!((lap.mass[i] - cot.mass[i]).abs() <= 1e-12 * cot.mass[i]);
            }
        }
    }

    #[test]
    fn flipped_planar_mesh_is_the_delaunay_triangulation_with_true_lengths() {
        // a planar grid sheared so that every cell's diagonal is the long
        // one (obtuse corners opposite it): each must flip, and since the
        // surface is flat the new edge's intrinsic length is the Euclidean
        // distance between its endpoints
        let mesh = grid(6, 5, |i, j| {
            let jit = 0.05 * (((i * 7 + j * 13) % 5) as f64 - 2.0);
            [i as f64 - 0.6 * j as f64 + jit, 0.7 * j as f64, 0.0]
        });
        let before = crate::geometry::surface_area(&mesh);
        let mut im = IntrinsicMesh::from_mesh(&mesh).unwrap();
        assert!(im.edge_weights().iter().any(|&w| w < 0.0));
        let flips = im.flip_to_delaunay().unwrap();
        assert!(flips >= 20, "{flips} flips");
        for e in 0..im.n_edges() {
            let (a, b) = (im.tail[2 * e] as usize, im.tail[2 * e + 1] as usize);
            let (p, q) = (mesh.positions[a], mesh.positions[b]);
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
            assert!(
                (im.length[e] - d).abs() <= 1e-12 * d,
                "edge {a}–{b}: {} vs {d}",
                im.length[e]
            );
            // Delaunay: every interior edge has cot α + cot β ≥ 0
            if im.next[2 * e] != NONE && im.next[2 * e + 1] != NONE {
                let s = im.cot_opposite(2 * e as u32) + im.cot_opposite(2 * e as u32 + 1);
                assert!(s >= -DELAUNAY_EPS, "edge {a}–{b}: cot sum {s}");
            }
        }
        assert!((im.area() - before).abs() <= 1e-12 * before);
        check_laplacian(&im.laplacian().unwrap(), before);
    }

    #[test]
    fn flipped_closed_meshes_have_nonnegative_weights_and_keep_their_area() {
        for mesh in [staggered_sphere(1.0, 30, 10), creature(&Pose::numbered(4))] {
            let mut im = IntrinsicMesh::from_mesh(&mesh).unwrap();
            let neg_before = im.edge_weights().iter().filter(|&&w| w < 0.0).count();
            let flips = im.flip_to_delaunay().unwrap();
            assert!(
                neg_before > 0 && flips > 0,
                "{neg_before} negative, {flips} flips"
            );
            assert!(im.edge_weights().iter().all(|&w| w >= -1e-12));
            let area = crate::geometry::surface_area(&mesh);
            assert!((im.area() - area).abs() <= 1e-10 * area);
            // a second pass finds nothing to flip: the result is Delaunay
            assert_eq!(im.flip_to_delaunay(), Ok(0));
            check_laplacian(&im.laplacian().unwrap(), area);
        }
    }

    #[test]
    fn the_auto_rule_flips_a_mesh_of_obtuse_triangles_and_leaves_a_delaunay_one() {
        use crate::dense::laplacian::{laplacian_of, LaplacianKind};
        // the staggered sphere: every other band of slivers, a large share
        // of negative cotan weights → the intrinsic Delaunay Laplacian
        let bad = staggered_sphere(1.0, 30, 10);
        let (lap, share, flipped) = auto_laplacian(&bad);
        assert!(share > AUTO_NEGATIVE_SHARE && flipped, "share {share}");
        let idt = intrinsic_delaunay_laplacian(&bad).0;
        assert_eq!(dense_of(&lap), dense_of(&idt));
        assert_ne!(dense_of(&lap), dense_of(&cotan_laplacian(&bad)));
        check_laplacian(&lap, crate::geometry::surface_area(&bad));
        // through the Laplacian kind too
        assert_eq!(
            dense_of(&laplacian_of(&bad, LaplacianKind::Auto)),
            dense_of(&idt)
        );
        // Delaunay meshes (equilateral triangles; right isosceles ones, whose
        // quads are cocircular) keep the plain cotan Laplacian
        let h = 3f64.sqrt() / 2.0;
        for mesh in [
            grid(9, 7, |i, j| [i as f64 + 0.5 * j as f64, h * j as f64, 0.0]),
            grid(8, 8, |i, j| [0.3 * i as f64, 0.3 * j as f64, 0.0]),
        ] {
            let (lap, share, flipped) = auto_laplacian(&mesh);
            assert!(
                share <= AUTO_NEGATIVE_SHARE && !flipped,
                "share {share} of {} vertices",
                mesh.n_vertices()
            );
            let cot = cotan_laplacian(&mesh);
            assert_eq!(dense_of(&lap), dense_of(&cot));
            assert_eq!(lap.mass, cot.mass);
            assert_eq!(
                dense_of(&laplacian_of(&mesh, LaplacianKind::Auto)),
                dense_of(&cot)
            );
        }
    }

    #[test]
    fn sphere_spectrum_survives_a_bad_triangulation() {
        // Δ on a sphere: λ·A/4π = l(l+1), multiplicity 2l+1. Normalised by
        // the mesh's own area A because the staggered polyhedron's area is
        // 0.8 % above the sphere's (its zig-zag): that is the surface's
        // error, not the Laplacian's. Same 1 % tolerance as eigen.rs's test
        // on a good uv sphere. Measured (worst over l = 1..3): intrinsic
        // 0.8 %, plain cotan 20 % (its obtuse slivers' negative weights).
        let r = 1.5;
        let mesh = staggered_sphere(r, 200, 40);
        let err = |lap: &Laplacian| {
            let e = smallest_eigenpairs(lap, 16, &EigenOptions::default()).unwrap();
            let mut worst: f64 = 0.0;
            let mut k = 1;
            for l in 1..4usize {
                let exact = (l * (l + 1)) as f64;
                for _ in 0..2 * l + 1 {
                    let got = e.values[k] * lap.area() / (4.0 * PI);
                    worst = worst.max((got - exact).abs() / exact);
                    k += 1;
                }
            }
            worst
        };
        let (lap, stats) = intrinsic_delaunay_laplacian(&mesh);
        assert!(stats.flips > 0);
        let (e_idt, e_cot) = (err(&lap), err(&cotan_laplacian(&mesh)));
        assert!(
            e_idt <= 0.01,
            "intrinsic Delaunay: worst relative error {e_idt}"
        );
        assert!(e_cot > 5.0 * e_idt, "cotan {e_cot} vs intrinsic {e_idt}");
        // and on a good mesh it stays within the tolerance too
        let e_good = err(&intrinsic_delaunay_laplacian(&uv_sphere(r, 40, 80)).0);
        assert!(e_good <= 0.01, "{e_good}");
    }

    #[test]
    fn meshes_without_a_halfedge_structure_fall_back_to_cotan() {
        // three faces on one edge
        let fin = TriMesh {
            positions: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.5, 1.0, 0.0],
                [0.5, -1.0, 0.0],
                [0.5, 0.0, 1.0],
            ],
            faces: vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]],
        };
        // two faces whose shared edge runs the same way
        let mut flipped = uv_sphere(1.0, 6, 8);
        flipped.faces[3].swap(1, 2);
        for (mesh, why) in [(fin, "not edge-manifold"), (flipped, "same way")] {
            let (lap, stats) = intrinsic_delaunay_laplacian(&mesh);
            let reason = stats.fallback.expect("a fallback");
            assert!(reason.contains(why), "{reason}");
            let cot = cotan_laplacian(&mesh);
            assert_eq!(dense_of(&lap), dense_of(&cot));
        }
    }

    #[test]
    fn degenerate_faces_are_left_out_as_in_cotan() {
        let mut mesh = uv_sphere(1.0, 8, 12);
        let n = mesh.n_vertices() as u32;
        mesh.positions.push([5.0, 5.0, 5.0]);
        mesh.positions.push([0.0, 0.0, 2.0]);
        mesh.positions.push([0.0, 0.0, 3.0]);
        mesh.faces.push([0, n + 1, n + 2]);
        let (lap, stats) = intrinsic_delaunay_laplacian(&mesh);
        assert_eq!(stats.fallback, None);
        assert_eq!(lap.vertices, cotan_laplacian(&mesh).vertices);
    }
}
