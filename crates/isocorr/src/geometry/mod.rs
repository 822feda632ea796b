//! Derived geometry: vertex adjacency (CSR) with edge lengths, face areas,
//! mixed Voronoi areas, discrete Gaussian curvature (SPEC §2), boundary
//! vertices and normals.

use crate::mesh::TriMesh;
use std::f64::consts::PI;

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
/// `neighbours[offsets[v]..offsets[v+1]]`, sorted by index, and
/// `lengths` runs parallel to `neighbours`.
#[derive(Debug, Clone)]
pub struct Adjacency {
    /// #V + 1 row starts.
    pub offsets: Vec<u32>,
    /// Neighbour vertex indices, row by row.
    pub neighbours: Vec<u32>,
    /// Edge length to each neighbour.
    pub lengths: Vec<f64>,
    /// Longest edge.
    max_edge: f64,
    /// Mean edge length.
    mean_edge: f64,
    /// 5th percentile of edge lengths.
    short_edge: f64,
}

impl Adjacency {
    /// Build from a mesh's faces (each undirected edge once per direction).
    pub fn from_mesh(mesh: &TriMesh) -> Self {
        let (offsets, neighbours, _) = rows_with_face_counts(mesh);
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
            max_edge,
            mean_edge,
            short_edge,
        }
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

/// Area of each face.
pub fn face_areas(mesh: &TriMesh) -> Vec<f64> {
    mesh.faces
        .iter()
        .map(|f| 0.5 * crate::mesh::validate_double_area(&mesh.positions, f))
        .collect()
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
pub fn boundary_vertices(mesh: &TriMesh) -> Vec<bool> {
    let (offsets, _, faces) = rows_with_face_counts(mesh);
    (0..mesh.n_vertices())
        .map(|v| faces[offsets[v] as usize..offsets[v + 1] as usize].contains(&1))
        .collect()
}

/// Mixed Voronoi area of each vertex (Meyer, Desbrun, Schröder, Barr 2003):
/// the Voronoi region inside non-obtuse triangles, and for an obtuse
/// triangle half its area to the obtuse corner, a quarter to each other.
/// Zero-area faces are left out. Unreferenced vertices get 0.
pub fn mixed_voronoi_areas(mesh: &TriMesh) -> Vec<f64> {
    let zero = mesh.zero_area_faces();
    let mut area = vec![0.0; mesh.n_vertices()];
    for (fi, f) in mesh.faces.iter().enumerate() {
        if zero[fi] {
            continue;
        }
        let p = f.map(|v| mesh.positions[v as usize]);
        let a2 = norm(cross(sub(p[1], p[0]), sub(p[2], p[0])));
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
        match obtuse {
            None => {
                for k in 0..3 {
                    // corner k gets 1/8 (|e_kj|² cot(angle at l) + |e_kl|² cot(angle at j))
                    let (j, l) = ((k + 1) % 3, (k + 2) % 3);
                    let ej = sub(p[j], p[k]);
                    let el = sub(p[l], p[k]);
                    area[f[k] as usize] += (dot(ej, ej) * cot[l] + dot(el, el) * cot[j]) / 8.0;
                }
            }
            Some(o) => {
                for k in 0..3 {
                    area[f[k] as usize] += if k == o { tri / 2.0 } else { tri / 4.0 };
                }
            }
        }
    }
    area
}

/// Sum of the corner angles of the non-degenerate faces at each vertex.
pub fn angle_sums(mesh: &TriMesh) -> Vec<f64> {
    let zero = mesh.zero_area_faces();
    let mut sum = vec![0.0; mesh.n_vertices()];
    for (fi, f) in mesh.faces.iter().enumerate() {
        if zero[fi] {
            continue;
        }
        let p = f.map(|v| mesh.positions[v as usize]);
        for k in 0..3 {
            let u = sub(p[(k + 1) % 3], p[k]);
            let w = sub(p[(k + 2) % 3], p[k]);
            sum[f[k] as usize] += norm(cross(u, w)).atan2(dot(u, w));
        }
    }
    sum
}

/// Angle deficit at each vertex: `2π − Σθ` inside, `π − Σθ` on a boundary.
/// Unreferenced vertices get 0. Its sum over a closed mesh is 2πχ.
pub fn angle_deficits(mesh: &TriMesh) -> Vec<f64> {
    let sums = angle_sums(mesh);
    let boundary = boundary_vertices(mesh);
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
/// zero-area faces) get 0.
pub fn gaussian_curvature(mesh: &TriMesh) -> Vec<f64> {
    let deficit = angle_deficits(mesh);
    let area = mixed_voronoi_areas(mesh);
    deficit
        .iter()
        .zip(&area)
        .map(|(&d, &a)| if a > 0.0 { d / a } else { 0.0 })
        .collect()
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
    fn gauss_bonnet_on_closed_meshes() {
        for (name, m, chi) in [
            ("sphere", synth::uv_sphere(1.0, 20, 40), 2.0),
            ("torus", synth::torus(2.0, 0.7, 40, 24), 0.0),
            ("creature", synth::creature(&synth::Pose::rest()), 2.0),
        ] {
            let k = gaussian_curvature(&m);
            let a = mixed_voronoi_areas(&m);
            let total: f64 = k.iter().zip(&a).map(|(k, a)| k * a).sum();
            assert!(
                (total - 2.0 * PI * chi).abs() < 1e-6,
                "{name}: ΣKA = {total}, 2πχ = {}",
                2.0 * PI * chi
            );
        }
    }

    #[test]
    fn mixed_areas_sum_to_surface_area() {
        let m = synth::creature(&synth::Pose::rest());
        let a: f64 = mixed_voronoi_areas(&m).iter().sum();
        let s = surface_area(&m);
        assert!((a - s).abs() < 1e-9 * s, "{a} vs {s}");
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
