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
use faer::sparse::{SparseColMat, Triplet};

const NONE: u32 = u32::MAX;

/// An edge is flipped when cot α + cot β is below −this: a small margin
/// keeps (nearly) cocircular quads, whose sum rounds to ±0, from being
/// flipped back and forth.
const DELAUNAY_EPS: f64 = 1e-12;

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
    pub fn flip_to_delaunay(&mut self) -> usize {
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
                for s in sides {
                    let se = (s / 2) as usize;
                    if !queued[se] {
                        queued[se] = true;
                        queue.push_back(se as u32);
                    }
                }
            }
        }
        flips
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
        half.sort_by_key(|x| (x.0, x.1));
        let n = vertices.len();
        let mut diag = vec![0.0; n];
        let mut t: Vec<Triplet<u32, u32, f64>> = Vec::with_capacity(2 * half.len() + n);
        let mut i = 0;
        while i < half.len() {
            let (a, b) = (half[i].0, half[i].1);
            let mut s = 0.0;
            while i < half.len() && half[i].0 == a && half[i].1 == b {
                s += half[i].2;
                i += 1;
            }
            t.push(Triplet::new(a, b, -s));
            t.push(Triplet::new(b, a, -s));
            diag[a as usize] += s;
            diag[b as usize] += s;
        }
        for (a, &d) in diag.iter().enumerate() {
            t.push(Triplet::new(a as u32, a as u32, d));
        }
        let stiffness =
            SparseColMat::try_new_from_triplets(n, n, &t).expect("edge triplets are in range");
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
        let flips = im.flip_to_delaunay();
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
