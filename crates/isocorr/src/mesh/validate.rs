//! Topological validation (SPEC §1): refuse non-manifold edges and several
//! components, warn about pinched vertices and zero-area faces, and count
//! what `isocorr info` reports.

use super::io::MeshErrorKind;
use super::TriMesh;
use crate::Parallelism;
use std::fmt;

/// How to treat inputs that can be repaired while loading.
#[derive(Debug, Clone, Default)]
pub struct LoadOptions {
    /// Keep only the largest connected component (by face count) instead of
    /// refusing a mesh with several. Dropped vertices keep their index and
    /// become unreferenced. Default: `false` (refuse), as the paper drops
    /// shapes with disconnected parts.
    pub largest_component: bool,
}

/// A problem that does not stop the method (SPEC §1).
#[derive(Debug, Clone, PartialEq)]
pub enum MeshWarning {
    /// Vertices whose faces form two or more fans (a pinched, non-manifold
    /// vertex). Edge-graph geodesics are unaffected.
    PinchedVertices {
        /// The vertices (0-based).
        vertices: Vec<u32>,
    },
    /// Faces of (numerically) zero area, left out of areas and curvature.
    ZeroAreaFaces {
        /// How many.
        count: usize,
        /// The first few (0-based triangle indices).
        first: Vec<u32>,
    },
    /// `--largest-component` dropped the other components.
    DroppedComponents {
        /// How many components were dropped.
        components: usize,
        /// How many vertices they held (now unreferenced).
        vertices: usize,
    },
    /// Vertices that no face uses; they keep their index and are ignored.
    UnreferencedVertices {
        /// How many.
        count: usize,
    },
    /// Edges whose two faces run through them in the same direction: the
    /// face orientation is not consistent (or the surface is not orientable).
    InconsistentOrientation {
        /// How many edges.
        edges: usize,
    },
    /// Faces whose vertex order was reversed so that every component is
    /// consistently oriented, outward where closed (done after loading,
    /// by `geometry::orient_faces`; this type only carries the message).
    FacesReoriented {
        /// How many faces.
        count: usize,
        /// The first few (0-based triangle indices).
        first: Vec<u32>,
        /// Components that cannot be oriented at all (non-orientable).
        non_orientable: usize,
    },
    /// The file goes on after everything its header announced (OFF: lines
    /// after the last face; PLY: lines or bytes after the last element).
    /// They are ignored, but often mean the header's counts are wrong.
    TrailingData {
        /// How much is left over.
        amount: usize,
        /// "line(s)" (text) or "byte(s)" (binary PLY).
        unit: &'static str,
        /// 1-based line where it starts (text formats).
        first_line: Option<usize>,
    },
}

impl fmt::Display for MeshWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MeshWarning::PinchedVertices { vertices } => write!(
                f,
                "{} pinched (non-manifold) vertex/vertices: {:?}; edge-graph geodesics are unaffected, going on",
                vertices.len(),
                &vertices[..vertices.len().min(10)]
            ),
            MeshWarning::ZeroAreaFaces { count, first } => write!(
                f,
                "{count} zero-area face(s) (first: {first:?}); left out of areas and curvature"
            ),
            MeshWarning::DroppedComponents { components, vertices } => write!(
                f,
                "kept the largest component; dropped {components} other component(s) with {vertices} vertices"
            ),
            MeshWarning::UnreferencedVertices { count } => {
                write!(f, "{count} vertex/vertices used by no face; ignored (their indices are kept)")
            }
            MeshWarning::InconsistentOrientation { edges } => write!(
                f,
                "face orientation is inconsistent across {edges} edge(s); normals may point both ways"
            ),
            MeshWarning::FacesReoriented { count, first, non_orientable } => {
                write!(f, "{count} face(s) reversed to orient the surface consistently and outward (first: {first:?})")?;
                if *non_orientable > 0 {
                    write!(f, "; {non_orientable} component(s) cannot be oriented (non-orientable): their normals, and the left/right test of the match, are unreliable")?;
                }
                Ok(())
            }
            MeshWarning::TrailingData { amount, unit, first_line } => {
                write!(f, "{amount} {unit} of data after the last element the header announces")?;
                if let Some(l) = first_line {
                    write!(f, " (from line {l})")?;
                }
                write!(f, " ignored; are the header's counts right?")
            }
        }
    }
}

/// What validation counted (for `isocorr info` and later stages).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Topology {
    /// Vertices used by at least one face.
    pub referenced_vertices: usize,
    /// Distinct undirected edges.
    pub edges: usize,
    /// Edges on exactly one face.
    pub boundary_edges: usize,
    /// Closed loops of boundary edges.
    pub boundary_loops: usize,
    /// Connected components (after `largest_component`, if asked).
    pub components: usize,
    /// V − E + F over referenced vertices.
    pub euler_characteristic: i64,
    /// Genus of a connected manifold orientable surface,
    /// `(2 − χ − boundary_loops) / 2`; `None` when that formula does not apply
    /// (pinched vertices, inconsistent orientation).
    pub genus: Option<i64>,
    /// Pinched vertices found.
    pub pinched_vertices: usize,
    /// Zero-area faces found.
    pub zero_area_faces: usize,
    /// Edges with inconsistent face orientation.
    pub inconsistent_edges: usize,
}

/// Disjoint sets with path halving; hand-written because it is ten lines.
pub(crate) struct DisjointSets {
    parent: Vec<u32>,
}

impl DisjointSets {
    pub fn new(n: usize) -> Self {
        DisjointSets {
            parent: (0..n as u32).collect(),
        }
    }
    pub fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let p = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = p;
            x = p;
        }
        x
    }
    /// Union; the smaller root wins, so results do not depend on call order.
    pub fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
            self.parent[hi as usize] = lo;
        }
    }
}

/// Every half-edge as `(min vertex, max vertex, face, forward)` sorted by
/// edge then face; `forward` says the face runs min → max.
///
/// Sorted by counting on the min vertex, then each vertex's few
/// half-edges by the rest of the key: the same order as sorting the whole
/// list (the key is lexicographic); with it TOSCA dog0 validates in 11 ms
/// instead of 16 (150K half-edges; busy 2-core machine, same run).
pub(crate) fn sorted_half_edges(faces: &[[u32; 3]]) -> Vec<(u32, u32, u32, bool)> {
    let nv = faces
        .iter()
        .flatten()
        .map(|&v| v as usize + 1)
        .max()
        .unwrap_or(0);
    let start = half_edge_row_starts(nv, faces);
    let mut he = vec![(0, 0, 0, false); faces.len() * 3];
    let mut fill = start.clone();
    for (fi, f) in faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            let slot = &mut fill[a.min(b) as usize];
            he[*slot as usize] = (a.min(b), a.max(b), fi as u32, a < b);
            *slot += 1;
        }
    }
    for v in 0..nv {
        he[start[v] as usize..start[v + 1] as usize].sort_unstable();
    }
    he
}

/// Where each vertex's row of half-edges starts when they are grouped by
/// their smaller vertex (a counting sort's prefix sums; #V + 1 entries).
fn half_edge_row_starts(nv: usize, faces: &[[u32; 3]]) -> Vec<u32> {
    let mut start = vec![0u32; nv + 1];
    for f in faces {
        for k in 0..3 {
            start[f[k].min(f[(k + 1) % 3]) as usize + 1] += 1;
        }
    }
    for v in 0..nv {
        start[v + 1] += start[v];
    }
    start
}

/// Twice the area of a triangle.
pub(crate) fn double_area(p: &[[f64; 3]], f: &[u32; 3]) -> f64 {
    let a = p[f[0] as usize];
    let b = p[f[1] as usize];
    let c = p[f[2] as usize];
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let n = [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ];
    (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
}

/// Relative threshold below which a face counts as zero-area:
/// area ≤ `ZERO_AREA_REL` × (bounding-box diagonal)².
pub(crate) const ZERO_AREA_REL: f64 = 1e-14;

/// Check a parsed mesh (SPEC §1); returns it (possibly reduced to its
/// largest component), the warnings, and the counts found.
///
/// A mesh that passes with one component (the usual case) is checked in
/// one pass over its edges ([`validate_fast`]); any other goes through
/// [`validate_plain`], which names what is wrong. Both give the same
/// result on every mesh (tests compare them).
pub fn validate(
    mesh: TriMesh,
    opts: &LoadOptions,
) -> Result<(TriMesh, Vec<MeshWarning>, Topology), MeshErrorKind> {
    match validate_fast(&mesh, Parallelism::Rayon) {
        Some((warnings, topology)) => Ok((mesh, warnings, topology)),
        None => validate_plain(mesh, opts),
    }
}

/// Half-edges as `u64` keys, sorted, in rows by their smaller vertex:
/// row `v` is `keys[start[v]..start[v + 1]]`, and a key is
/// `max vertex << 32 | face << 3 | forward << 2 | k` for the edge from
/// corner `k` to corner `k + 1` of `face` (`forward`: that runs from the
/// smaller vertex to the larger). Sorting a row sorts by (max vertex,
/// face), the order of [`sorted_half_edges`]. Needs fewer than 2^29 faces.
fn half_edge_rows(nv: usize, faces: &[[u32; 3]]) -> (Vec<u32>, Vec<u64>) {
    let start = half_edge_row_starts(nv, faces);
    let mut keys = vec![0u64; faces.len() * 3];
    let mut fill = start.clone();
    for (fi, f) in faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            let slot = &mut fill[a.min(b) as usize];
            keys[*slot as usize] =
                (a.max(b) as u64) << 32 | (fi as u64) << 3 | ((a < b) as u64) << 2 | k as u64;
            *slot += 1;
        }
    }
    for v in 0..nv {
        keys[start[v] as usize..start[v + 1] as usize].sort_unstable();
    }
    (start, keys)
}

/// [`validate`] for a mesh with no non-manifold edge, one component and a
/// face of positive area, in one pass over the sorted half-edges; `None`
/// for any other mesh (or 2^29 faces or more), left to [`validate_plain`].
///
/// Why a second path: the plain one walks the edges twice and finds each
/// corner by searching its face; this one reads the corners from the
/// half-edge keys, refuses early what it does not handle, and does the
/// edge work and the vertex/face work (components, zero-area faces) on two
/// threads when `par` has them. The result does not depend on `par`.
pub fn validate_fast(mesh: &TriMesh, par: Parallelism) -> Option<(Vec<MeshWarning>, Topology)> {
    let faces = &mesh.faces;
    if faces.len() >= 1 << 29 || faces.is_empty() {
        return None;
    }
    let (edges, vertices) = par.join(|| edge_checks(mesh), || vertex_checks(mesh));
    let (edges, vertices) = (edges?, vertices?);
    let mut warnings = Vec::new();
    let n_ref = vertices.referenced;
    if n_ref < mesh.n_vertices() {
        warnings.push(MeshWarning::UnreferencedVertices {
            count: mesh.n_vertices() - n_ref,
        });
    }
    let zero = vertices.zero_area;
    if !zero.is_empty() {
        warnings.push(MeshWarning::ZeroAreaFaces {
            count: zero.len(),
            first: zero.iter().take(10).copied().collect(),
        });
    }
    let pinched = edges.pinched;
    if !pinched.is_empty() {
        warnings.push(MeshWarning::PinchedVertices {
            vertices: pinched.clone(),
        });
    }
    let inconsistent = edges.inconsistent;
    if inconsistent > 0 {
        warnings.push(MeshWarning::InconsistentOrientation {
            edges: inconsistent,
        });
    }
    let chi = n_ref as i64 - edges.edges as i64 + faces.len() as i64;
    let genus = (pinched.is_empty() && inconsistent == 0)
        .then(|| (2 - chi - edges.boundary_loops as i64) / 2);
    let topology = Topology {
        referenced_vertices: n_ref,
        edges: edges.edges,
        boundary_edges: edges.boundary_edges,
        boundary_loops: edges.boundary_loops,
        components: 1,
        euler_characteristic: chi,
        genus,
        pinched_vertices: pinched.len(),
        zero_area_faces: zero.len(),
        inconsistent_edges: inconsistent,
    };
    Some((warnings, topology))
}

/// What [`edge_checks`] counts.
struct EdgeFindings {
    edges: usize,
    boundary_edges: usize,
    boundary_loops: usize,
    inconsistent: usize,
    pinched: Vec<u32>,
}

/// Edges, boundary edges and loops, orientation and pinched vertices, from
/// the sorted half-edges; `None` at a non-manifold edge.
fn edge_checks(mesh: &TriMesh) -> Option<EdgeFindings> {
    let nv = mesh.n_vertices();
    let faces = &mesh.faces;
    let (start, keys) = half_edge_rows(nv, faces);
    let mut corners = DisjointSets::new(faces.len() * 3);
    let mut boundary = DisjointSets::new(nv);
    let mut on_boundary = vec![false; nv];
    let (mut edges, mut boundary_edges, mut inconsistent) = (0usize, 0usize, 0usize);
    // the corners of a half-edge's smaller and larger vertex
    let ends = |key: u64| -> (u32, u32) {
        let (f, k) = ((key >> 3) as u32 & ((1 << 29) - 1), (key & 3) as u32);
        let (here, next) = (3 * f + k, 3 * f + (k + 1) % 3);
        if key & 4 != 0 {
            (here, next)
        } else {
            (next, here)
        }
    };
    for a in 0..nv {
        let row = &keys[start[a] as usize..start[a + 1] as usize];
        let mut i = 0;
        while i < row.len() {
            let b = (row[i] >> 32) as u32;
            let mut j = i + 1;
            while j < row.len() && (row[j] >> 32) as u32 == b {
                j += 1;
            }
            edges += 1;
            match j - i {
                1 => {
                    boundary_edges += 1;
                    boundary.union(a as u32, b);
                    on_boundary[a] = true;
                    on_boundary[b as usize] = true;
                }
                2 => {
                    if (row[i] ^ row[i + 1]) & 4 == 0 {
                        inconsistent += 1;
                    }
                    let (a1, b1) = ends(row[i]);
                    let (a2, b2) = ends(row[i + 1]);
                    corners.union(a1, a2);
                    corners.union(b1, b2);
                }
                _ => return None, // non-manifold: the plain path names it
            }
            i = j;
        }
    }
    let mut fans = vec![0u32; nv];
    for (f, face) in faces.iter().enumerate() {
        for (k, &v) in face.iter().enumerate() {
            let c = 3 * f as u32 + k as u32;
            fans[v as usize] += (corners.find(c) == c) as u32;
        }
    }
    let pinched = (0..nv as u32).filter(|&v| fans[v as usize] > 1).collect();
    let boundary_loops = (0..nv as u32)
        .filter(|&v| on_boundary[v as usize] && boundary.find(v) == v)
        .count();
    Some(EdgeFindings {
        edges,
        boundary_edges,
        boundary_loops,
        inconsistent,
        pinched,
    })
}

/// What [`vertex_checks`] finds.
struct VertexFindings {
    /// Vertices faces use.
    referenced: usize,
    /// The zero-area faces.
    zero_area: Vec<u32>,
}

/// Referenced vertices and zero-area faces; `None` unless the faces form
/// one component and one has positive area.
fn vertex_checks(mesh: &TriMesh) -> Option<VertexFindings> {
    let (nv, faces) = (mesh.n_vertices(), &mesh.faces);
    let mut comps = DisjointSets::new(nv);
    let mut referenced = vec![false; nv];
    for f in faces {
        comps.union(f[0], f[1]);
        comps.union(f[1], f[2]);
        for &v in f {
            referenced[v as usize] = true;
        }
    }
    let (mut components, mut n_ref) = (0, 0);
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for (v, (&used, &p)) in referenced.iter().zip(&mesh.positions).enumerate() {
        if used {
            n_ref += 1;
            components += (comps.find(v as u32) == v as u32) as usize;
            // the bounding box of TriMesh::bounding_box: over the vertices
            // faces use (min and max do not depend on the order)
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
    }
    if components != 1 {
        return None;
    }
    // TriMesh::zero_area_faces, with the same bounding box
    let diag2: f64 = (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum();
    let threshold = ZERO_AREA_REL * diag2;
    let zero_area: Vec<u32> = (0..faces.len() as u32)
        .filter(|&f| 0.5 * double_area(&mesh.positions, &faces[f as usize]) <= threshold)
        .collect();
    (zero_area.len() < faces.len()).then_some(VertexFindings {
        referenced: n_ref,
        zero_area,
    })
}

/// [`validate`] the plain way, for every mesh: the checks one after the
/// other, each naming what it finds. The same result as [`validate`],
/// slower on the meshes [`validate_fast`] takes.
pub fn validate_plain(
    mut mesh: TriMesh,
    opts: &LoadOptions,
) -> Result<(TriMesh, Vec<MeshWarning>, Topology), MeshErrorKind> {
    let nv = mesh.n_vertices();
    let mut warnings = Vec::new();

    // Non-manifold edges: three or more faces on one edge.
    let he = sorted_half_edges(&mesh.faces);
    let mut i = 0;
    while i < he.len() {
        let mut j = i;
        while j < he.len() && he[j].0 == he[i].0 && he[j].1 == he[i].1 {
            j += 1;
        }
        if j - i > 2 {
            return Err(MeshErrorKind::NonManifoldEdge {
                a: he[i].0 as usize,
                b: he[i].1 as usize,
                n_faces: j - i,
                faces: he[i..j].iter().take(6).map(|h| h.2 as usize).collect(),
            });
        }
        i = j;
    }

    // Connected components over faces.
    let comps = |faces: &[[u32; 3]]| {
        let mut ds = DisjointSets::new(nv);
        for f in faces {
            ds.union(f[0], f[1]);
            ds.union(f[1], f[2]);
        }
        ds
    };
    let mut ds = comps(&mesh.faces);
    // Vertices no face used in the input (dropped components' vertices are
    // counted in their own warning, not again as unreferenced).
    let referenced = mesh.referenced();
    let unreferenced_in_input = referenced.iter().filter(|&&u| !u).count();
    // (vertices, faces) per component, indexed by its root (a vector, not
    // a map: one entry per vertex was the costliest part of validation)
    let mut face_count = vec![(0usize, 0usize); nv];
    for (v, &used) in referenced.iter().enumerate() {
        if used {
            face_count[ds.find(v as u32) as usize].0 += 1;
        }
    }
    for f in &mesh.faces {
        face_count[ds.find(f[0]) as usize].1 += 1;
    }
    // components in order of their roots, as a sorted map would give them
    let face_count: Vec<(u32, (usize, usize))> = face_count
        .into_iter()
        .enumerate()
        .filter(|(_, c)| c.1 > 0)
        .map(|(r, c)| (r as u32, c))
        .collect();
    if face_count.len() > 1 {
        let mut sizes: Vec<(usize, usize, u32)> =
            face_count.iter().map(|&(r, (v, f))| (f, v, r)).collect();
        // Largest by faces; ties by the component's smallest vertex (its root).
        sizes.sort_by(|a, b| b.0.cmp(&a.0).then(a.2.cmp(&b.2)));
        if !opts.largest_component {
            let mut by_vertices: Vec<usize> = sizes.iter().map(|s| s.1).collect();
            by_vertices.sort_unstable_by(|a, b| b.cmp(a));
            by_vertices.truncate(10);
            return Err(MeshErrorKind::SeveralComponents {
                count: sizes.len(),
                sizes: by_vertices,
            });
        }
        let keep = sizes[0].2;
        let dropped_vertices: usize = sizes[1..].iter().map(|s| s.1).sum();
        mesh.faces.retain(|f| ds.find(f[0]) == keep);
        warnings.push(MeshWarning::DroppedComponents {
            components: sizes.len() - 1,
            vertices: dropped_vertices,
        });
        ds = comps(&mesh.faces);
    }
    let n_ref = mesh.referenced().iter().filter(|&&u| u).count();
    if unreferenced_in_input > 0 {
        warnings.push(MeshWarning::UnreferencedVertices {
            count: unreferenced_in_input,
        });
    }

    // Zero-area faces.
    let zero: Vec<u32> = mesh
        .zero_area_faces()
        .iter()
        .enumerate()
        .filter(|(_, &z)| z)
        .map(|(i, _)| i as u32)
        .collect();
    if zero.len() == mesh.faces.len() {
        return Err(MeshErrorKind::NoPositiveArea);
    }
    if !zero.is_empty() {
        warnings.push(MeshWarning::ZeroAreaFaces {
            count: zero.len(),
            first: zero.iter().take(10).copied().collect(),
        });
    }

    // Edges, boundary, orientation, and corner fans for pinched vertices.
    let he = if warnings
        .iter()
        .any(|w| matches!(w, MeshWarning::DroppedComponents { .. }))
    {
        sorted_half_edges(&mesh.faces)
    } else {
        he
    };
    let mut corners = DisjointSets::new(mesh.faces.len() * 3);
    let corner = |f: u32, v: u32, faces: &[[u32; 3]]| -> u32 {
        let k = faces[f as usize].iter().position(|&x| x == v).unwrap_or(0);
        f * 3 + k as u32
    };
    let mut edges = 0;
    let mut boundary = DisjointSets::new(nv);
    let mut boundary_edges = 0;
    let mut on_boundary = vec![false; nv];
    let mut inconsistent = 0;
    let mut i = 0;
    while i < he.len() {
        let (a, b) = (he[i].0, he[i].1);
        let mut j = i;
        while j < he.len() && he[j].0 == a && he[j].1 == b {
            j += 1;
        }
        edges += 1;
        if j - i == 1 {
            boundary_edges += 1;
            boundary.union(a, b);
            on_boundary[a as usize] = true;
            on_boundary[b as usize] = true;
        } else {
            let (f1, f2) = (he[i].2, he[i + 1].2);
            if he[i].3 == he[i + 1].3 {
                inconsistent += 1;
            }
            for v in [a, b] {
                corners.union(corner(f1, v, &mesh.faces), corner(f2, v, &mesh.faces));
            }
        }
        i = j;
    }
    let mut fans = vec![0u32; nv];
    for f in 0..mesh.faces.len() as u32 {
        for k in 0..3u32 {
            if corners.find(f * 3 + k) == f * 3 + k {
                fans[mesh.faces[f as usize][k as usize] as usize] += 1;
            }
        }
    }
    let pinched: Vec<u32> = (0..nv as u32).filter(|&v| fans[v as usize] > 1).collect();
    if !pinched.is_empty() {
        warnings.push(MeshWarning::PinchedVertices {
            vertices: pinched.clone(),
        });
    }
    if inconsistent > 0 {
        warnings.push(MeshWarning::InconsistentOrientation {
            edges: inconsistent,
        });
    }
    let boundary_loops = (0..nv as u32)
        .filter(|&v| on_boundary[v as usize] && boundary.find(v) == v)
        .count();
    let components = (0..nv as u32)
        .filter(|&v| referenced[v as usize] && ds.find(v) == v)
        .count();
    let chi = n_ref as i64 - edges as i64 + mesh.faces.len() as i64;
    let genus = (pinched.is_empty() && inconsistent == 0 && components == 1)
        .then(|| (2 - chi - boundary_loops as i64) / 2);
    let topology = Topology {
        referenced_vertices: n_ref,
        edges,
        boundary_edges,
        boundary_loops,
        components,
        euler_characteristic: chi,
        genus,
        pinched_vertices: pinched.len(),
        zero_area_faces: zero.len(),
        inconsistent_edges: inconsistent,
    };
    Ok((mesh, warnings, topology))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth;

    #[test]
    fn counted_half_edges_equal_the_plain_sort() {
        let plain = |faces: &[[u32; 3]]| {
            let mut he = Vec::new();
            for (fi, f) in faces.iter().enumerate() {
                for k in 0..3 {
                    let (a, b) = (f[k], f[(k + 1) % 3]);
                    he.push((a.min(b), a.max(b), fi as u32, a < b));
                }
            }
            he.sort_unstable();
            he
        };
        let creature = synth::creature(&synth::Pose::numbered(1)).faces;
        // shuffled and with repeated and flipped faces: a non-manifold
        // edge, edges on three faces, an isolated high vertex
        let mut odd: Vec<[u32; 3]> = creature.iter().rev().step_by(3).copied().collect();
        odd.push(creature[5]);
        odd.push([creature[5][1], creature[5][0], creature[5][2]]);
        odd.push([0, 1, 9999]);
        for faces in [creature, odd, vec![]] {
            assert_eq!(sorted_half_edges(&faces), plain(&faces));
        }
    }

    /// Meshes with what validation reports: boundaries, pinched vertices,
    /// zero-area faces, flipped faces, unused vertices.
    fn odd_meshes() -> Vec<(&'static str, TriMesh)> {
        let mut out = vec![
            ("creature", synth::creature(&synth::Pose::numbered(1))),
            ("sphere", synth::uv_sphere(1.0, 12, 16)),
            ("torus", synth::torus(2.0, 0.7, 20, 12)),
            ("grid", synth::plane_grid(6, 5, 1.0, 1.0)),
            ("cylinder", synth::cylinder(1.0, 2.0, 12, 4)),
        ];
        let mut flipped = synth::uv_sphere(1.0, 8, 10);
        flipped.faces[3].swap(0, 1);
        flipped.faces[17].swap(1, 2);
        out.push(("flipped faces", flipped));
        let mut unused = synth::torus(2.0, 0.7, 10, 8);
        unused.positions.push([5.0, 5.0, 5.0]);
        unused.positions.insert(0, [0.0; 3]);
        unused.faces.iter_mut().flatten().for_each(|v| *v += 1);
        out.push(("unused vertices", unused));
        // two tetrahedra sharing vertex 0 (two closed fans), and a grid
        // with a zero-area sliver and a pinch of two open fans
        let tet = |o: [f64; 3], s: f64| -> Vec<[f64; 3]> {
            vec![
                [o[0] + s, o[1], o[2]],
                [o[0], o[1] + s, o[2]],
                [o[0], o[1], o[2] + s],
            ]
        };
        let mut pos = vec![[0.0; 3]];
        pos.extend(tet([0.0; 3], 1.0));
        pos.extend(tet([0.0; 3], -1.0));
        let faces = vec![
            [0, 2, 1],
            [0, 1, 3],
            [0, 3, 2],
            [1, 2, 3],
            [0, 5, 4],
            [0, 4, 6],
            [0, 6, 5],
            [4, 5, 6],
        ];
        out.push((
            "pinched tetrahedra",
            TriMesh {
                positions: pos,
                faces,
            },
        ));
        let mut sliver = synth::plane_grid(4, 4, 1.0, 1.0);
        let a = sliver.positions.len() as u32;
        sliver.positions.push([0.5, 0.0, 0.0]);
        sliver.positions.push([0.25, 0.0, 0.0]);
        sliver.positions.push([2.0, 2.0, 0.0]);
        sliver.faces.push([0, a, a + 1]); // collinear: zero area
        sliver.faces.push([0, a + 2, a + 1]);
        out.push(("sliver and pinch", sliver));
        out
    }

    #[test]
    fn fast_validation_finds_what_the_plain_one_finds() {
        let mut meshes = odd_meshes();
        let dog = std::env::var_os("ISOCORR_DATA")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(|| {
                std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data")
            })
            .join("tosca/dog0.off");
        if dog.is_file() {
            let m = crate::mesh::io::read_mesh(&dog, &LoadOptions::default()).unwrap();
            meshes.push(("dog0", m.mesh));
        } else {
            eprintln!("SKIPPED: {} not found (set ISOCORR_DATA)", dog.display());
        }
        let mut seen = [false; 5];
        let runs = meshes.iter().flat_map(|(name, m)| {
            [Parallelism::Sequential, Parallelism::Rayon].map(|par| (*name, m, par))
        });
        for (name, m, par) in runs {
            let m = m.clone();
            let (warnings, topology) = validate_fast(&m, par)
                .unwrap_or_else(|| panic!("{name}: the fast path refused it"));
            let (kept, plain_warnings, plain_topology) =
                validate_plain(m.clone(), &LoadOptions::default()).unwrap();
            assert_eq!(kept, m, "{name}");
            assert_eq!(warnings, plain_warnings, "{name}");
            assert_eq!(topology, plain_topology, "{name}");
            for w in &warnings {
                let k = match w {
                    MeshWarning::UnreferencedVertices { .. } => 0,
                    MeshWarning::ZeroAreaFaces { .. } => 1,
                    MeshWarning::PinchedVertices { .. } => 2,
                    MeshWarning::InconsistentOrientation { .. } => 3,
                    _ => continue,
                };
                seen[k] = true;
            }
            seen[4] |= topology.boundary_loops > 1;
        }
        // every kind of finding was there to be found
        assert_eq!(seen, [true; 5]);
    }

    #[test]
    fn fast_validation_leaves_every_refusal_to_the_plain_one() {
        let tri = |faces: Vec<[u32; 3]>, n: usize| TriMesh {
            positions: (0..n)
                .map(|i| [i as f64, (i * i % 7) as f64, (i % 3) as f64])
                .collect(),
            faces,
        };
        let cases = [
            (
                "non-manifold edge",
                tri(vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]], 5),
            ),
            ("two components", tri(vec![[0, 1, 2], [3, 4, 5]], 6)),
            (
                "no positive area",
                TriMesh {
                    positions: vec![[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]],
                    faces: vec![[0, 1, 2]],
                },
            ),
        ];
        for (name, m) in cases {
            assert!(validate_fast(&m, Parallelism::Rayon).is_none(), "{name}");
            assert!(validate(m, &LoadOptions::default()).is_err(), "{name}");
        }
    }
}
