//! Cotangent Laplace–Beltrami operator and lumped mass matrix of a mesh.
//!
//! Conventions (libigl's sign flipped to make the operator positive):
//! the **stiffness** `W` is #A × #A, symmetric positive semi-definite,
//! `W_ij = −(cot α_ij + cot β_ij) / 2` for an edge ij (α, β the corners
//! opposite it), `W_ii = −Σ_j W_ij`, so every row sums to zero and
//! `xᵀ W x` is the Dirichlet energy of the piecewise-linear function x.
//! The **mass** is lumped (diagonal): each vertex's mixed Voronoi area
//! ([`crate::geometry::mixed_voronoi_areas`]), in squared mesh units.
//!
//! Only the *active* vertices enter: those of positive mass, i.e. used by
//! at least one face that is not zero-area. Zero-area faces
//! ([`TriMesh::zero_area_faces`]) are left out of both matrices — their
//! cotangents are unbounded and their area is nil, so they carry no
//! Dirichlet energy a finite element could see. Unreferenced vertices and
//! vertices of zero-area faces only get no row; [`Laplacian::vertices`]
//! maps a row back to its mesh vertex.
//!
//! Why mixed Voronoi rather than barycentric (a third of each face) areas:
//! both are positive and sum to the surface area, and converge to the same
//! spectrum; the mixed Voronoi area is the one the crate already uses for
//! curvature, and on the irregular meshes we meet (SCAPE, remeshed
//! targets) it follows the cotangent weights' own dual cells, which gives
//! eigenvalues a little closer to the sphere's (measured in the unit test
//! `sphere_spectrum_*`: both within the stated tolerance).
//!
//! Boundary edges (one face) simply get one cotangent: that is the natural
//! (Neumann) boundary condition of the finite-element Laplacian.

use crate::mesh::{TriMesh, VertexId};
use faer::sparse::{SparseColMat, Triplet};

/// The cotangent stiffness and lumped mass of a mesh's active vertices.
#[derive(Debug, Clone)]
pub struct Laplacian {
    /// #A × #A cotangent stiffness (CSC, u32 indices), symmetric positive
    /// semi-definite, rows summing to 0. Row/column a is mesh vertex
    /// `vertices[a]`. Scale-free (cotangents do not change with size).
    pub stiffness: SparseColMat<u32, f64>,
    /// #A lumped masses (mixed Voronoi areas, squared mesh units), all > 0.
    pub mass: Vec<f64>,
    /// #A mesh vertex of each row, increasing.
    pub vertices: Vec<VertexId>,
    /// #V row of each mesh vertex, `None` for an inactive vertex.
    pub row_of: Vec<Option<u32>>,
}

impl Laplacian {
    /// Number of active vertices (rows).
    pub fn n_active(&self) -> usize {
        self.vertices.len()
    }

    /// Total mass: the surface area of the non-degenerate faces.
    pub fn area(&self) -> f64 {
        self.mass.iter().sum()
    }

    /// The mass as a diagonal sparse matrix (#A × #A, CSC).
    pub fn mass_matrix(&self) -> SparseColMat<u32, f64> {
        let t: Vec<Triplet<u32, u32, f64>> = self
            .mass
            .iter()
            .enumerate()
            .map(|(a, &m)| Triplet::new(a as u32, a as u32, m))
            .collect();
        SparseColMat::try_new_from_triplets(self.n_active(), self.n_active(), &t)
            .expect("diagonal triplets are valid")
    }
}

/// Which triangulation the Laplacian is built on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LaplacianKind {
    /// The mesh's own triangles ([`cotan_laplacian`]).
    #[default]
    Cotan,
    /// The intrinsic Delaunay triangulation of the same surface
    /// ([`super::intrinsic::intrinsic_delaunay_laplacian`]): all weights
    /// ≥ 0; falls back to [`LaplacianKind::Cotan`] on a mesh that is not
    /// edge-manifold and consistently oriented.
    IntrinsicDelaunay,
    /// [`LaplacianKind::IntrinsicDelaunay`] on a mesh whose cotan weights
    /// are often negative, the plain cotan one otherwise
    /// ([`super::intrinsic::auto_laplacian`]).
    Auto,
}

/// The Laplacian of `mesh` of the given kind.
pub fn laplacian_of(mesh: &TriMesh, kind: LaplacianKind) -> Laplacian {
    match kind {
        LaplacianKind::Cotan => cotan_laplacian(mesh),
        LaplacianKind::IntrinsicDelaunay => super::intrinsic::intrinsic_delaunay_laplacian(mesh).0,
        LaplacianKind::Auto => super::intrinsic::auto_laplacian(mesh).0,
    }
}

/// The cotangent Laplacian and mixed Voronoi mass of `mesh` (see the module
/// docs for the conventions). An empty or fully degenerate mesh gives a
/// 0 × 0 Laplacian.
pub fn cotan_laplacian(mesh: &TriMesh) -> Laplacian {
    let zero = mesh.zero_area_faces();
    let area = crate::geometry::mixed_voronoi_areas(mesh);
    let nv = mesh.n_vertices();
    // Active = positive mass. mixed_voronoi_areas skips exactly the
    // zero-area faces too, and every non-degenerate face gives each of its
    // corners a positive share, so a vertex has a stiffness entry iff it is
    // active.
    let mut row_of = vec![None; nv];
    let mut vertices = Vec::new();
    let mut mass = Vec::new();
    for (v, &a) in area.iter().enumerate() {
        if a > 0.0 {
            row_of[v] = Some(vertices.len() as u32);
            vertices.push(VertexId(v as u32));
            mass.push(a);
        }
    }
    // Half-cotangent of each corner, onto the opposite edge (lower row
    // first); duplicates (the two faces of an edge) summed after a sort so
    // that the order of additions is fixed.
    let mut half: Vec<(u32, u32, f64)> = Vec::with_capacity(3 * mesh.n_faces());
    for (fi, f) in mesh.faces.iter().enumerate() {
        if zero[fi] {
            continue;
        }
        let p = f.map(|v| mesh.positions[v as usize]);
        // every corner of a non-degenerate face has a positive mixed
        // Voronoi share; the check only guards against a future change there
        let [Some(r0), Some(r1), Some(r2)] = f.map(|v| row_of[v as usize]) else {
            continue;
        };
        let r = [r0, r1, r2];
        let a2 = norm(cross(sub(p[1], p[0]), sub(p[2], p[0])));
        for k in 0..3 {
            let (j, l) = ((k + 1) % 3, (k + 2) % 3);
            let cot = dot(sub(p[j], p[k]), sub(p[l], p[k])) / a2;
            let (a, b) = (r[j].min(r[l]), r[j].max(r[l]));
            if a != b {
                half.push((a, b, 0.5 * cot));
            }
        }
    }
    let n = vertices.len();
    let stiffness = stiffness_from_edge_weights(n, half);
    Laplacian {
        stiffness,
        mass,
        vertices,
        row_of,
    }
}

/// The stiffness of `n` rows from edge weights `(a, b, w)` with a < b, one
/// entry per face an edge is in (or per parallel intrinsic edge): entries of
/// one edge are summed in a fixed order (sorted, then in the given order),
/// so the matrix is exactly symmetric and the same for any thread count;
/// off-diagonal −w, diagonal the row's sum of w, so rows sum to zero.
pub(crate) fn stiffness_from_edge_weights(
    n: usize,
    mut half: Vec<(u32, u32, f64)>,
) -> SparseColMat<u32, f64> {
    half.sort_by_key(|x| (x.0, x.1));
    let mut diag = vec![0.0; n];
    let mut t: Vec<Triplet<u32, u32, f64>> = Vec::with_capacity(2 * half.len() + n);
    let mut i = 0;
    while i < half.len() {
        let (a, b) = (half[i].0, half[i].1);
        let mut w = 0.0;
        while i < half.len() && half[i].0 == a && half[i].1 == b {
            w += half[i].2;
            i += 1;
        }
        t.push(Triplet::new(a, b, -w));
        t.push(Triplet::new(b, a, -w));
        diag[a as usize] += w;
        diag[b as usize] += w;
    }
    for (a, &d) in diag.iter().enumerate() {
        t.push(Triplet::new(a as u32, a as u32, d));
    }
    SparseColMat::try_new_from_triplets(n, n, &t).expect("edge triplets are in range")
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // index loops read as the matrix formulas
pub(crate) mod tests {
    use super::*;
    use crate::synth::{creature, uv_sphere, Pose};

    /// The stiffness as a dense n × n matrix (also the intrinsic
    /// Laplacian's tests).
    pub(crate) fn dense_of(lap: &Laplacian) -> Vec<Vec<f64>> {
        let n = lap.n_active();
        let mut d = vec![vec![0.0; n]; n];
        let w = lap.stiffness.as_ref();
        for j in 0..n {
            for (i, v) in w.row_idx_of_col(j).zip(w.val_of_col(j)) {
                d[i][j] += *v;
            }
        }
        d
    }

    #[test]
    fn textbook_checks_on_sphere_and_creature() {
        for mesh in [uv_sphere(1.3, 12, 24), creature(&Pose::numbered(2))] {
            let lap = cotan_laplacian(&mesh);
            assert_eq!(lap.n_active(), mesh.n_vertices());
            let w = lap.stiffness.as_ref();
            // rows (= columns: symmetric) sum to zero: constants in the kernel
            let scale = (0..lap.n_active())
                .map(|j| w.val_of_col(j).iter().map(|v| v.abs()).sum::<f64>())
                .fold(0.0, f64::max);
            for j in 0..lap.n_active() {
                let s: f64 = w.val_of_col(j).iter().sum();
                assert!(s.abs() <= 1e-12 * scale, "column {j} sums to {s}");
            }
            // exactly symmetric, positive diagonal
            let n = lap.n_active();
            if n < 2000 {
                let d = dense_of(&lap);
                for i in 0..n {
                    assert!(d[i][i] > 0.0);
                    for j in 0..n {
                        assert_eq!(d[i][j], d[j][i], "W[{i},{j}] ≠ W[{j},{i}]");
                    }
                }
            } else {
                let t = w.to_row_major().unwrap();
                for j in 0..n {
                    let (a, b) = (w.row_idx_of_col(j), t.as_ref().col_idx_of_row(j));
                    assert!(a.eq(b));
                    assert_eq!(w.val_of_col(j), t.as_ref().val_of_row(j));
                }
            }
            // positive masses summing to the surface area
            assert!(lap.mass.iter().all(|&m| m > 0.0));
            let area = crate::geometry::surface_area(&mesh);
            assert!(
                (lap.area() - area).abs() <= 1e-12 * area,
                "{} vs {area}",
                lap.area()
            );
        }
    }

    #[test]
    fn positive_semi_definite_on_a_random_vector() {
        // xᵀ W x = ½ Σ_edges w_ij (x_i − x_j)² ≥ 0 even with obtuse
        // (negative-weight) corners: it is a finite element's energy
        let mesh = creature(&Pose::numbered(5));
        let lap = cotan_laplacian(&mesh);
        let w = lap.stiffness.as_ref();
        for seed in 1..4u64 {
            let x: Vec<f64> = (0..lap.n_active() as u64)
                .map(|i| ((i * 2654435761 * seed) % 1000) as f64 / 1000.0)
                .collect();
            let mut e = 0.0;
            for j in 0..lap.n_active() {
                for (i, v) in w.row_idx_of_col(j).zip(w.val_of_col(j)) {
                    e += x[i] * v * x[j];
                }
            }
            assert!(e > 0.0, "xᵀWx = {e}");
        }
    }

    #[test]
    fn degenerate_faces_and_unreferenced_vertices_are_left_out() {
        let mut mesh = uv_sphere(1.0, 8, 12);
        let n = mesh.n_vertices() as u32;
        // an unreferenced vertex, and a zero-area face on two new vertices
        // (collinear with an existing one)
        mesh.positions.push([5.0, 5.0, 5.0]);
        mesh.positions.push([0.0, 0.0, 2.0]);
        mesh.positions.push([0.0, 0.0, 3.0]);
        mesh.faces.push([0, n + 1, n + 2]);
        let lap = cotan_laplacian(&mesh);
        assert_eq!(lap.n_active(), n as usize);
        for v in n..n + 3 {
            assert_eq!(lap.row_of[v as usize], None);
        }
        assert!(lap.stiffness.as_ref().val().iter().all(|v| v.is_finite()));
    }
}
