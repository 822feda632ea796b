//! Derived geometry: vertex adjacency (CSR) with edge lengths, face areas,
//! mixed Voronoi areas, discrete Gaussian curvature (SPEC §2), boundary
//! vertices and normals.

use crate::mesh::TriMesh;
use std::f64::consts::PI;

mod orientation;
pub use orientation::{orient_faces, oriented_vertex_normals, OrientationReport};

type V3 = [f64; 3];

#[inline]
pub(crate) fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub(crate) fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub(crate) fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
#[inline]
pub(crate) fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}

/// Vertex adjacency of the edge graph in compressed rows, with Euclidean
/// edge lengths: the neighbours of `v` are
/// `neighbours[offsets[v]..offsets[v+1]]`, sorted by index (except in a
/// [`CacheOrder`]'s graph, whose rows keep the original rows' order), and
/// `lengths` runs parallel to `neighbours`.
#[derive(Debug, Clone)]
pub struct Adjacency {
    /// #V + 1 row starts.
    pub offsets: Vec<u32>,
    /// Neighbour vertex indices, row by row.
    pub neighbours: Vec<u32>,
    /// Edge length to each neighbour.
    pub lengths: Vec<f64>,
    /// #V flags: `true` for a vertex on a boundary edge (an edge with one
    /// face). Kept because the rows are built from face counts anyway, so
    /// curvature need not enumerate the edges a second time.
    boundary: Vec<bool>,
    /// Longest edge.
    max_edge: f64,
    /// Mean edge length.
    mean_edge: f64,
    /// 5th percentile of edge lengths.
    short_edge: f64,
    /// The same graph renumbered for the geodesic kernels' locality
    /// ([`Adjacency::cache_order`]), made on first use; `None` when the
    /// graph is small enough to be left as it is (or is itself one).
    cache: std::sync::OnceLock<Option<Box<CacheOrder>>>,
}

/// Graphs with at least this many vertices, numbered far from locally
/// ([`MAX_LOCAL_EDGE_GAP`]), run their full distance fields in
/// [`Adjacency::cache_order`]'s numbering. Below it the graph and its
/// distances (≈ 90 B per vertex) stay in a core's L2 cache (2 MiB here)
/// whatever the numbering, and the map back would be overhead.
pub const MIN_CACHE_ORDER_VERTICES: usize = 16_384;

/// A graph whose edges join vertices at most this far apart in number on
/// average (mean |i − j| over the edges) is left in its own order: a
/// vertex's neighbours' data then lie within ≈ 4096 × 90 B of its own,
/// inside a core's L2 cache, and renumbering measured no faster (TOSCA
/// dog0: 307, michael0: 1292; after reverse Cuthill–McKee 128 and 240).
/// Midpoint subdivision (new vertices after the old, in edge order: 53166
/// on michael0 subdivided) and shuffled files (≈ #V / 3) are far above.
pub const MAX_LOCAL_EDGE_GAP: f64 = 4096.0;

/// An edge graph renumbered so that neighbours lie close in memory
/// (reverse Cuthill–McKee, [`rcm_order`]): `graph` is the same graph with
/// vertex `order[i]` numbered `i`, and `rank` is `order`'s inverse. Each
/// row keeps its edges (with their lengths, the same f64s) in the
/// original row's order.
#[derive(Debug, Clone)]
pub struct CacheOrder {
    /// The renumbered graph (its own `cache_order` is `None`).
    pub graph: Adjacency,
    /// `order[i]`: the original vertex numbered `i` in `graph`.
    pub order: Vec<u32>,
    /// `rank[v]`: the number of original vertex `v` in `graph`.
    pub rank: Vec<u32>,
}

impl Adjacency {
    /// Build from a mesh's faces (each undirected edge once per direction).
    pub fn from_mesh(mesh: &TriMesh) -> Self {
        let (offsets, neighbours, faces) = rows_with_face_counts(mesh);
        let boundary = boundary_from_rows(&offsets, &faces);
        let lengths = (0..mesh.n_vertices())
            .flat_map(|a| {
                let (s, e) = (offsets[a] as usize, offsets[a + 1] as usize);
                neighbours[s..e].iter().map(move |&b| (a, b))
            })
            .map(|(a, b)| norm(sub(mesh.positions[a], mesh.positions[b as usize])))
            .collect::<Vec<f64>>();
        let max_edge = lengths.iter().copied().fold(0.0, f64::max);
        let mean_edge = lengths.iter().sum::<f64>() / lengths.len().max(1) as f64;
        // the geodesic module chooses its priority queue from these
        let mut sorted = lengths.clone();
        let short_edge = if sorted.is_empty() {
            0.0
        } else {
            let k = sorted.len() / 20;
            *sorted.select_nth_unstable_by(k, f64::total_cmp).1
        };
        Adjacency {
            offsets,
            neighbours,
            lengths,
            boundary,
            max_edge,
            mean_edge,
            short_edge,
            cache: std::sync::OnceLock::new(),
        }
    }

    /// This graph renumbered for locality, made on first call (so a mesh
    /// whose geodesics are never asked for never pays for it), or `None`
    /// when it has fewer than [`MIN_CACHE_ORDER_VERTICES`] vertices or is
    /// numbered locally already ([`MAX_LOCAL_EDGE_GAP`]).
    pub fn cache_order(&self) -> Option<&CacheOrder> {
        self.cache
            .get_or_init(|| {
                (self.n_vertices() >= MIN_CACHE_ORDER_VERTICES
                    && self.mean_edge_gap() > MAX_LOCAL_EDGE_GAP)
                    .then(|| Box::new(self.renumbered(rcm_order(self))))
            })
            .as_deref()
    }

    /// Mean |i − j| over the edges (i, j) (0 without edges): how far
    /// apart in memory a vertex's neighbours lie.
    pub fn mean_edge_gap(&self) -> f64 {
        let mut sum = 0u64;
        for v in 0..self.n_vertices() {
            for &u in self.row(v).0 {
                sum += (u as i64 - v as i64).unsigned_abs();
            }
        }
        sum as f64 / self.neighbours.len().max(1) as f64
    }

    /// A copy of this graph whose [`cache_order`](Self::cache_order) is
    /// `None`: the geodesic kernels run it in its own numbering (to
    /// compare against, in tests and benchmarks).
    pub fn in_own_order(&self) -> Adjacency {
        let mut a = self.without_cache();
        a.cache = std::sync::OnceLock::from(None);
        a
    }

    /// A copy of this graph whose [`cache_order`](Self::cache_order) is
    /// [`renumbered(order)`](Self::renumbered), whatever its size.
    pub fn with_cache_order(&self, order: Vec<u32>) -> Adjacency {
        let mut a = self.without_cache();
        a.cache = std::sync::OnceLock::from(Some(Box::new(self.renumbered(order))));
        a
    }

    fn without_cache(&self) -> Adjacency {
        Adjacency {
            offsets: self.offsets.clone(),
            neighbours: self.neighbours.clone(),
            lengths: self.lengths.clone(),
            boundary: self.boundary.clone(),
            max_edge: self.max_edge,
            mean_edge: self.mean_edge,
            short_edge: self.short_edge,
            cache: std::sync::OnceLock::new(),
        }
    }

    /// This graph with vertex `order[i]` numbered `i` (`order` a
    /// permutation of the vertices); the edge statistics are copied, not
    /// recomputed, so that they are the same floats.
    pub fn renumbered(&self, order: Vec<u32>) -> CacheOrder {
        let n = self.n_vertices();
        assert_eq!(order.len(), n, "an order names every vertex");
        let mut rank = vec![u32::MAX; n];
        for (i, &v) in order.iter().enumerate() {
            assert_eq!(rank[v as usize], u32::MAX, "vertex {v} named twice");
            rank[v as usize] = i as u32;
        }
        let mut offsets = Vec::with_capacity(n + 1);
        let mut neighbours = Vec::with_capacity(self.neighbours.len());
        let mut lengths = Vec::with_capacity(self.lengths.len());
        offsets.push(0);
        for &v in &order {
            let (nb, len) = self.row(v as usize);
            neighbours.extend(nb.iter().map(|&u| rank[u as usize]));
            lengths.extend_from_slice(len);
            offsets.push(neighbours.len() as u32);
        }
        let graph = Adjacency {
            offsets,
            neighbours,
            lengths,
            boundary: order.iter().map(|&v| self.boundary[v as usize]).collect(),
            max_edge: self.max_edge,
            mean_edge: self.mean_edge,
            short_edge: self.short_edge,
            cache: std::sync::OnceLock::from(None),
        };
        CacheOrder { graph, order, rank }
    }

    /// #V flags: `true` for each vertex on a boundary edge (an edge with one
    /// face); the same as [`boundary_vertices`].
    pub fn boundary(&self) -> &[bool] {
        &self.boundary
    }

    /// The longest edge.
    pub fn max_edge_length(&self) -> f64 {
        self.max_edge
    }

    /// The 5th percentile of edge lengths (one edge in twenty is shorter).
    pub fn short_edge_length(&self) -> f64 {
        self.short_edge
    }

    /// Number of vertices.
    pub fn n_vertices(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Neighbours of `v` and the lengths of the edges to them.
    #[inline]
    pub fn row(&self, v: usize) -> (&[u32], &[f64]) {
        let (a, b) = (self.offsets[v] as usize, self.offsets[v + 1] as usize);
        (&self.neighbours[a..b], &self.lengths[a..b])
    }

    /// Mean edge length.
    pub fn mean_edge_length(&self) -> f64 {
        self.mean_edge
    }
}

/// Breadth-first order of the edge graph's vertices: component by
/// component (each started at its lowest vertex), neighbours in row order.
/// `order[i]` is the vertex numbered `i`.
pub fn bfs_order(adj: &Adjacency) -> Vec<u32> {
    graph_order(adj, false)
}

/// Reverse Cuthill–McKee order: breadth-first from a pseudo-peripheral
/// vertex of each component (the last one a search from the component's
/// lowest vertex reaches), neighbours by increasing degree, the whole
/// sequence reversed. `order[i]` is the vertex numbered `i`.
pub fn rcm_order(adj: &Adjacency) -> Vec<u32> {
    let mut o = graph_order(adj, true);
    o.reverse();
    o
}

fn graph_order(adj: &Adjacency, rcm: bool) -> Vec<u32> {
    let n = adj.n_vertices();
    let degree = |v: u32| adj.offsets[v as usize + 1] - adj.offsets[v as usize];
    let mut seen = vec![false; n];
    let mut order = Vec::with_capacity(n);
    let mut nbrs: Vec<u32> = Vec::new();
    for start in 0..n as u32 {
        if seen[start as usize] {
            continue;
        }
        let first = order.len();
        let mut search = |root: u32, order: &mut Vec<u32>, seen: &mut Vec<bool>| {
            order.truncate(first);
            seen[root as usize] = true;
            order.push(root);
            let mut qi = first;
            while qi < order.len() {
                let u = order[qi];
                qi += 1;
                nbrs.clear();
                nbrs.extend(adj.row(u as usize).0.iter().filter(|&&v| !seen[v as usize]));
                if rcm {
                    nbrs.sort_by_key(|&v| (degree(v), v));
                }
                for &v in &nbrs {
                    seen[v as usize] = true;
                    order.push(v);
                }
            }
        };
        search(start, &mut order, &mut seen);
        if rcm {
            let far = *order.last().unwrap();
            for &v in &order[first..] {
                seen[v as usize] = false;
            }
            search(far, &mut order, &mut seen);
        }
    }
    order
}

/// Area of each face.
pub fn face_areas(mesh: &TriMesh) -> Vec<f64> {
    mesh.faces
        .iter()
        .map(|f| 0.5 * crate::mesh::validate_double_area(&mesh.positions, f))
        .collect()
}

/// Twice the area of each face and the zero-area flags of
/// [`TriMesh::zero_area_faces`], from one evaluation of each face's area.
fn double_areas_and_zero(mesh: &TriMesh) -> (Vec<f64>, Vec<bool>) {
    let threshold = mesh.zero_area_threshold();
    let double: Vec<f64> = mesh
        .faces
        .iter()
        .map(|f| crate::mesh::validate_double_area(&mesh.positions, f))
        .collect();
    let zero = double.iter().map(|&d| 0.5 * d <= threshold).collect();
    (double, zero)
}

/// Total surface area.
pub fn surface_area(mesh: &TriMesh) -> f64 {
    face_areas(mesh).iter().sum()
}

/// Vertex rows of the edge graph, built by counting (no global sort):
/// `(offsets, neighbours, faces)` where row v is
/// `neighbours[offsets[v]..offsets[v+1]]`, sorted and distinct, and
/// `faces[k]` is how many faces hold the edge to `neighbours[k]`.
fn rows_with_face_counts(mesh: &TriMesh) -> (Vec<u32>, Vec<u32>, Vec<u8>) {
    let nv = mesh.n_vertices();
    let mut start = vec![0u32; nv + 1];
    for f in &mesh.faces {
        for &v in f {
            start[v as usize + 1] += 2;
        }
    }
    for v in 0..nv {
        start[v + 1] += start[v];
    }
    let mut fill = start.clone();
    let mut raw = vec![0u32; start[nv] as usize];
    for f in &mesh.faces {
        for k in 0..3 {
            let (a, b, c) = (f[k], f[(k + 1) % 3], f[(k + 2) % 3]);
            for n in [b, c] {
                raw[fill[a as usize] as usize] = n;
                fill[a as usize] += 1;
            }
        }
    }
    let mut offsets = Vec::with_capacity(nv + 1);
    offsets.push(0u32);
    let mut neighbours = Vec::with_capacity(raw.len() / 2);
    let mut faces = Vec::with_capacity(raw.len() / 2);
    for v in 0..nv {
        let row = &mut raw[start[v] as usize..start[v + 1] as usize];
        row.sort_unstable();
        let mut i = 0;
        while i < row.len() {
            let mut j = i + 1;
            while j < row.len() && row[j] == row[i] {
                j += 1;
            }
            neighbours.push(row[i]);
            faces.push((j - i).min(255) as u8);
            i = j;
        }
        offsets.push(neighbours.len() as u32);
    }
    (offsets, neighbours, faces)
}

/// `true` for each vertex on a boundary edge (an edge with one face).
/// [`Adjacency::boundary`] has the same flags without a second pass.
pub fn boundary_vertices(mesh: &TriMesh) -> Vec<bool> {
    let (offsets, _, faces) = rows_with_face_counts(mesh);
    boundary_from_rows(&offsets, &faces)
}

/// Boundary flags from the rows of [`rows_with_face_counts`].
fn boundary_from_rows(offsets: &[u32], faces: &[u8]) -> Vec<bool> {
    offsets
        .windows(2)
        .map(|w| faces[w[0] as usize..w[1] as usize].contains(&1))
        .collect()
}

/// Mixed Voronoi area of each vertex (Meyer, Desbrun, Schröder, Barr 2003):
/// the Voronoi region inside non-obtuse triangles, and for an obtuse
/// triangle half its area to the obtuse corner, a quarter to each other.
/// Zero-area faces are left out. Unreferenced vertices get 0.
pub fn mixed_voronoi_areas(mesh: &TriMesh) -> Vec<f64> {
    let (double, zero) = double_areas_and_zero(mesh);
    mixed_voronoi_areas_of(mesh, &double, &zero)
}

/// [`mixed_voronoi_areas`] given each face's double area and zero flag.
fn mixed_voronoi_areas_of(mesh: &TriMesh, double: &[f64], zero: &[bool]) -> Vec<f64> {
    let mut area = vec![0.0; mesh.n_vertices()];
    for (fi, f) in mesh.faces.iter().enumerate() {
        if zero[fi] {
            continue;
        }
        let p = f.map(|v| mesh.positions[v as usize]);
        let share = voronoi_shares(p, double[fi]);
        for k in 0..3 {
            area[f[k] as usize] += share[k];
        }
    }
    area
}

/// Each corner's share of a non-degenerate triangle `p` (double area
/// `a2`) in the mixed Voronoi area.
fn voronoi_shares(p: [[f64; 3]; 3], a2: f64) -> [f64; 3] {
    let tri = 0.5 * a2;
    // cot of the angle at corner k, and whether it is obtuse
    let mut cot = [0.0; 3];
    let mut obtuse = None;
    for k in 0..3 {
        let u = sub(p[(k + 1) % 3], p[k]);
        let w = sub(p[(k + 2) % 3], p[k]);
        let d = dot(u, w);
        cot[k] = d / a2;
        if d < 0.0 {
            obtuse = Some(k);
        }
    }
    std::array::from_fn(|k| match obtuse {
        // corner k gets 1/8 (|e_kj|² cot(angle at l) + |e_kl|² cot(angle at j))
        None => {
            let (j, l) = ((k + 1) % 3, (k + 2) % 3);
            let ej = sub(p[j], p[k]);
            let el = sub(p[l], p[k]);
            (dot(ej, ej) * cot[l] + dot(el, el) * cot[j]) / 8.0
        }
        Some(o) if k == o => tri / 2.0,
        Some(_) => tri / 4.0,
    })
}

/// The angle of triangle `p` at corner `k`.
fn corner_angle(p: [[f64; 3]; 3], k: usize) -> f64 {
    let u = sub(p[(k + 1) % 3], p[k]);
    let w = sub(p[(k + 2) % 3], p[k]);
    norm(cross(u, w)).atan2(dot(u, w))
}

/// [`mixed_voronoi_areas_of`] and [`angle_sums_of`] in one pass over the
/// faces: each face's corners are read once for both. The same operations
/// in the same order per vertex, so the same bits (tested against the two
/// functions).
fn areas_and_angle_sums(mesh: &TriMesh, double: &[f64], zero: &[bool]) -> (Vec<f64>, Vec<f64>) {
    let mut area = vec![0.0; mesh.n_vertices()];
    let mut sum = vec![0.0; mesh.n_vertices()];
    for (fi, f) in mesh.faces.iter().enumerate() {
        if zero[fi] {
            continue;
        }
        let p = f.map(|v| mesh.positions[v as usize]);
        let share = voronoi_shares(p, double[fi]);
        for k in 0..3 {
            sum[f[k] as usize] += corner_angle(p, k);
            area[f[k] as usize] += share[k];
        }
    }
    (area, sum)
}

/// Sum of the corner angles of the non-degenerate faces at each vertex.
pub fn angle_sums(mesh: &TriMesh) -> Vec<f64> {
    angle_sums_of(mesh, &mesh.zero_area_faces())
}

/// [`angle_sums`] given each face's zero-area flag.
fn angle_sums_of(mesh: &TriMesh, zero: &[bool]) -> Vec<f64> {
    let mut sum = vec![0.0; mesh.n_vertices()];
    for (fi, f) in mesh.faces.iter().enumerate() {
        if zero[fi] {
            continue;
        }
        let p = f.map(|v| mesh.positions[v as usize]);
        for k in 0..3 {
            sum[f[k] as usize] += corner_angle(p, k);
        }
    }
    sum
}

/// Angle deficit at each vertex: `2π − Σθ` inside, `π − Σθ` on a boundary.
/// Unreferenced vertices get 0. Its sum over a closed mesh is 2πχ.
pub fn angle_deficits(mesh: &TriMesh) -> Vec<f64> {
    deficits_of(mesh, &angle_sums(mesh), &boundary_vertices(mesh))
}

/// [`angle_deficits`] from the angle sums and boundary flags.
fn deficits_of(mesh: &TriMesh, sums: &[f64], boundary: &[bool]) -> Vec<f64> {
    let used = mesh.referenced();
    (0..mesh.n_vertices())
        .map(|v| {
            if !used[v] {
                0.0
            } else if boundary[v] {
                PI - sums[v]
            } else {
                2.0 * PI - sums[v]
            }
        })
        .collect()
}

/// Discrete Gaussian curvature at each vertex (SPEC §2): angle deficit over
/// mixed Voronoi area. Vertices with no area (unreferenced, or only
/// zero-area faces) get 0. [`SurfaceMeasures::new`] gives the same numbers
/// together with the areas, reusing an adjacency's boundary flags.
pub fn gaussian_curvature(mesh: &TriMesh) -> Vec<f64> {
    SurfaceMeasures::new(mesh, &boundary_vertices(mesh)).curvature
}

/// Areas and curvature of one mesh, from one evaluation of each face's
/// area (and so one zero-area test per face).
#[derive(Debug, Clone, PartialEq)]
pub struct SurfaceMeasures {
    /// #V mixed Voronoi areas (as [`mixed_voronoi_areas`]), in squared
    /// mesh units.
    pub vertex_areas: Vec<f64>,
    /// #V discrete Gaussian curvatures (as [`gaussian_curvature`]), in
    /// inverse squared mesh units.
    pub curvature: Vec<f64>,
    /// Total surface area, the sum of every face's area (as
    /// [`surface_area`]).
    pub area: f64,
}

impl SurfaceMeasures {
    /// Compute them; `boundary` is #V flags as [`Adjacency::boundary`] or
    /// [`boundary_vertices`] give them.
    pub fn new(mesh: &TriMesh, boundary: &[bool]) -> Self {
        let (double, zero) = double_areas_and_zero(mesh);
        let area = double.iter().map(|&d| 0.5 * d).sum();
        let (vertex_areas, sums) = areas_and_angle_sums(mesh, &double, &zero);
        let deficit = deficits_of(mesh, &sums, boundary);
        let curvature = deficit
            .iter()
            .zip(&vertex_areas)
            .map(|(&d, &a)| if a > 0.0 { d / a } else { 0.0 })
            .collect();
        SurfaceMeasures {
            vertex_areas,
            curvature,
            area,
        }
    }
}

/// Area-weighted unit vertex normals (zero vector where undefined). They
/// point outward for a consistently, counter-clockwise oriented mesh.
pub fn vertex_normals(mesh: &TriMesh) -> Vec<[f64; 3]> {
    let mut n = vec![[0.0; 3]; mesh.n_vertices()];
    for f in &mesh.faces {
        let p = f.map(|v| mesh.positions[v as usize]);
        let fnrm = cross(sub(p[1], p[0]), sub(p[2], p[0]));
        for &v in f {
            for k in 0..3 {
                n[v as usize][k] += fnrm[k];
            }
        }
    }
    for v in &mut n {
        let l = norm(*v);
        if l > 0.0 {
            *v = [v[0] / l, v[1] / l, v[2] / l];
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth;

    #[test]
    fn sphere_curvature_is_one_over_r_squared_away_from_poles() {
        let r = 2.0;
        let m = synth::uv_sphere(r, 48, 96);
        let k = gaussian_curvature(&m);
        let mut checked = 0;
        for (v, p) in m.positions.iter().enumerate() {
            // away from the poles of the triangulation
            if p[2].abs() < 0.7 * r {
                assert!(
                    (k[v] * r * r - 1.0).abs() < 0.02,
                    "vertex {v}: K r² = {}",
                    k[v] * r * r
                );
                checked += 1;
            }
        }
        assert!(checked > 1000);
    }

    #[test]
    fn angle_deficits_sum_to_two_pi_chi_on_closed_meshes() {
        for (name, m, chi) in [
            ("sphere", synth::uv_sphere(1.0, 20, 40), 2.0),
            ("torus", synth::torus(2.0, 0.7, 40, 24), 0.0),
            ("creature", synth::creature(&synth::Pose::rest()), 2.0),
        ] {
            let total: f64 = angle_deficits(&m).iter().sum();
            assert!(
                (total - 2.0 * PI * chi).abs() < 1e-6,
                "{name}: Σ deficit = {total}, 2πχ = {}",
                2.0 * PI * chi
            );
        }
    }

    /// Twice the signed area of the 2-D polygon `p` (shoelace).
    fn shoelace(p: &[[f64; 2]]) -> f64 {
        (0..p.len())
            .map(|k| {
                let (a, b) = (p[k], p[(k + 1) % p.len()]);
                a[0] * b[1] - a[1] * b[0]
            })
            .sum()
    }

    /// A one-triangle mesh in the plane z = 0.
    fn triangle(p: [[f64; 2]; 3]) -> TriMesh {
        TriMesh {
            positions: p.map(|q| [q[0], q[1], 0.0]).to_vec(),
            faces: vec![[0, 1, 2]],
        }
    }

    #[test]
    fn mixed_areas_of_single_triangles_follow_meyer() {
        // Non-obtuse: each corner's area is its true Voronoi region, the
        // quadrilateral (corner, mid-edge, circumcentre, mid-edge), computed
        // here from the circumcentre directly rather than by cotangents.
        for p in [
            [[0.0, 0.0], [4.0, 0.0], [1.0, 3.0]],
            [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]],
            [[0.0, 0.0], [2.0, 0.0], [1.0, 3f64.sqrt()]],
        ] {
            let [a, b, c] = p;
            let d = 2.0 * (a[0] * (b[1] - c[1]) + b[0] * (c[1] - a[1]) + c[0] * (a[1] - b[1]));
            let sq = |q: [f64; 2]| q[0] * q[0] + q[1] * q[1];
            let o = [
                (sq(a) * (b[1] - c[1]) + sq(b) * (c[1] - a[1]) + sq(c) * (a[1] - b[1])) / d,
                (sq(a) * (c[0] - b[0]) + sq(b) * (a[0] - c[0]) + sq(c) * (b[0] - a[0])) / d,
            ];
            let mid = |u: [f64; 2], v: [f64; 2]| [(u[0] + v[0]) / 2.0, (u[1] + v[1]) / 2.0];
            let area = mixed_voronoi_areas(&triangle(p));
            for k in 0..3 {
                let (q, r, t) = (p[k], p[(k + 1) % 3], p[(k + 2) % 3]);
                let voronoi = 0.5 * shoelace(&[q, mid(q, r), o, mid(q, t)]);
                assert!(
                    (area[k] - voronoi).abs() < 1e-12,
                    "{p:?}, corner {k}: {} vs Voronoi {voronoi}",
                    area[k]
                );
            }
        }
        // Obtuse at corner 2: half the area there, a quarter at each other
        // corner (the Voronoi region would leave the triangle).
        let area = mixed_voronoi_areas(&triangle([[0.0, 0.0], [4.0, 0.0], [2.0, 0.5]]));
        for (k, want) in [0.25, 0.25, 0.5].into_iter().enumerate() {
            assert!(
                (area[k] - want).abs() < 1e-12,
                "obtuse triangle, corner {k}: {} vs {want}",
                area[k]
            );
        }
        // The obtuse corner may come first in the face too.
        let area = mixed_voronoi_areas(&triangle([[2.0, 0.5], [0.0, 0.0], [4.0, 0.0]]));
        assert!((area[0] - 0.5).abs() < 1e-12 && (area[1] - 0.25).abs() < 1e-12);
    }

    /// A plane grid sheared so that half its triangles are obtuse.
    fn sheared_grid() -> TriMesh {
        let mut m = synth::plane_grid(12, 9, 1.0, 1.0);
        for p in &mut m.positions {
            p[0] += 1.5 * p[1];
        }
        m
    }

    /// Corners with an obtuse angle.
    fn obtuse_corners(m: &TriMesh) -> usize {
        m.faces
            .iter()
            .flat_map(|f| {
                let p = f.map(|v| m.positions[v as usize]);
                (0..3).map(move |k| dot(sub(p[(k + 1) % 3], p[k]), sub(p[(k + 2) % 3], p[k])))
            })
            .filter(|&d| d < 0.0)
            .count()
    }

    #[test]
    fn mixed_areas_sum_to_surface_area() {
        for (name, m) in [
            ("sphere", synth::uv_sphere(1.5, 20, 40)),
            ("torus", synth::torus(2.0, 0.7, 40, 24)),
            ("creature", synth::creature(&synth::Pose::rest())),
            ("sheared grid", sheared_grid()),
        ] {
            let area = mixed_voronoi_areas(&m);
            assert!(
                area.iter().all(|&a| a > 0.0),
                "{name}: an area is not positive"
            );
            let a: f64 = area.iter().sum();
            let s = surface_area(&m);
            assert!((a - s).abs() < 1e-9 * s, "{name}: {a} vs {s}");
        }
        assert!(obtuse_corners(&sheared_grid()) >= 12 * 9);
    }

    #[test]
    fn sphere_vertex_areas_times_k_match_angle_deficits() {
        // On a sphere K = 1/R², so each vertex's K·A = A/R² must match its
        // angle deficit; this checks each area, not only their sum.
        let r = 1.7;
        let m = synth::uv_sphere(r, 36, 72);
        assert!(obtuse_corners(&m) > 0, "the test wants obtuse triangles");
        let (area, deficit) = (mixed_voronoi_areas(&m), angle_deficits(&m));
        for v in 0..m.n_vertices() {
            let ka = area[v] / (r * r);
            assert!(
                (ka - deficit[v]).abs() < 0.02 * deficit[v],
                "vertex {v} at z = {:.3}: K·A = {ka}, deficit = {}",
                m.positions[v][2],
                deficit[v]
            );
        }
    }

    /// A grid with a boundary, one zero-area sliver (along a boundary
    /// edge; its corner angles are not 0 or π, so leaving it out shows in
    /// the angle sums) and one unreferenced vertex.
    fn grid_with_defects() -> TriMesh {
        let mut m = synth::plane_grid(6, 5, 3.0, 2.0);
        let mid = m.positions.len() as u32;
        m.positions.push([0.25, -1e-15, 0.0]);
        m.faces.push([0, 1, mid]);
        m.positions.push([9.0, 9.0, 9.0]);
        m
    }

    /// Boundary flags by counting each undirected edge's faces in a map.
    fn boundary_by_edge_map(m: &TriMesh) -> Vec<bool> {
        let mut count = std::collections::BTreeMap::<(u32, u32), usize>::new();
        for f in &m.faces {
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                *count.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        let mut on = vec![false; m.n_vertices()];
        for ((a, b), n) in count {
            if n == 1 {
                on[a as usize] = true;
                on[b as usize] = true;
            }
        }
        on
    }

    #[test]
    fn one_pass_measures_equal_the_separate_functions_bit_for_bit() {
        let defects = grid_with_defects();
        assert_eq!(defects.zero_area_faces().iter().filter(|&&z| z).count(), 1);
        for (name, m) in [
            ("defects", defects),
            ("sheared grid", sheared_grid()),
            ("cylinder", synth::cylinder(1.0, 3.0, 24, 10)),
            ("creature", synth::creature(&synth::Pose::numbered(2))),
        ] {
            let adj = Adjacency::from_mesh(&m);
            assert_eq!(adj.boundary(), &boundary_by_edge_map(&m)[..], "{name}");
            assert_eq!(boundary_vertices(&m), adj.boundary(), "{name}");
            let one = SurfaceMeasures::new(&m, adj.boundary());
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&one.vertex_areas),
                bits(&mixed_voronoi_areas(&m)),
                "{name}"
            );
            assert_eq!(
                bits(&one.curvature),
                bits(&gaussian_curvature(&m)),
                "{name}"
            );
            assert_eq!(one.area.to_bits(), surface_area(&m).to_bits(), "{name}");
            let (double, zero) = double_areas_and_zero(&m);
            let (areas, sums) = areas_and_angle_sums(&m, &double, &zero);
            assert_eq!(bits(&areas), bits(&mixed_voronoi_areas(&m)), "{name}");
            assert_eq!(bits(&sums), bits(&angle_sums(&m)), "{name}");
            // and the curvature is deficit over area, with the deficits
            // computed on their own (their zero-area flags from the mesh)
            let (deficit, area) = (angle_deficits(&m), mixed_voronoi_areas(&m));
            for v in 0..m.n_vertices() {
                let k = if area[v] > 0.0 {
                    deficit[v] / area[v]
                } else {
                    0.0
                };
                assert_eq!(
                    one.curvature[v].to_bits(),
                    k.to_bits(),
                    "{name}, vertex {v}"
                );
            }
        }
    }

    #[test]
    fn adjacency_is_symmetric_and_sorted() {
        let m = synth::plane_grid(5, 4, 1.0, 1.0);
        let adj = Adjacency::from_mesh(&m);
        for v in 0..adj.n_vertices() {
            let (nb, len) = adj.row(v);
            assert!(nb.windows(2).all(|w| w[0] < w[1]));
            for (&u, &l) in nb.iter().zip(len) {
                let (nb2, len2) = adj.row(u as usize);
                let k = nb2.iter().position(|&x| x as usize == v).unwrap();
                assert_eq!(len2[k], l);
            }
        }
    }
}
