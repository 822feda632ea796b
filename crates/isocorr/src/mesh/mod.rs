//! Triangle meshes, typed indices, correspondence maps, file formats and
//! input validation.
//!
//! Connectivity and positions are plain arrays: `positions` is #V × 3,
//! `faces` is #F × 3 vertex indices (0-based, in the order of the input
//! file). Derived data (adjacency, areas, curvature) lives in
//! [`crate::geometry`].

pub mod io;
mod map;
mod validate;

pub use map::{BaseMap, VertexMap};
pub(crate) use validate::double_area as validate_double_area;
use validate::ZERO_AREA_REL;
pub use validate::{validate, validate_fast, validate_plain, LoadOptions, MeshWarning, Topology};

use std::fmt;

/// Index of a mesh vertex (0-based, as in the input file).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(transparent)]
pub struct VertexId(pub u32);

/// Index of a base vertex within one mesh's sample (row/column of its
/// base-to-base geodesic matrix). Never a mesh vertex index: use
/// [`crate::sampling::Sample::vertex`] to turn it into one.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(transparent)]
pub struct BaseId(pub u32);

impl VertexId {
    /// The index as `usize`, for indexing per-vertex arrays.
    #[inline]
    pub fn idx(self) -> usize {
        self.0 as usize
    }
}

impl BaseId {
    /// The index as `usize`, for indexing per-base arrays.
    #[inline]
    pub fn idx(self) -> usize {
        self.0 as usize
    }
}

impl fmt::Display for VertexId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// A triangle mesh: #V × 3 positions and #F × 3 vertex indices.
///
/// Faces are oriented as in the input file (counter-clockwise seen from
/// outside, for a consistently oriented closed mesh). Vertices that no face
/// references are allowed; they keep their index and are ignored by every
/// algorithm.
#[derive(Debug, Clone, PartialEq)]
pub struct TriMesh {
    /// #V × 3 vertex positions.
    pub positions: Vec<[f64; 3]>,
    /// #F × 3 vertex indices into `positions`.
    pub faces: Vec<[u32; 3]>,
}

impl TriMesh {
    /// Number of vertices (including unreferenced ones).
    pub fn n_vertices(&self) -> usize {
        self.positions.len()
    }

    /// Number of triangles.
    pub fn n_faces(&self) -> usize {
        self.faces.len()
    }

    /// `true` for every vertex used by at least one face.
    pub fn referenced(&self) -> Vec<bool> {
        let mut used = vec![false; self.positions.len()];
        for f in &self.faces {
            for &v in f {
                used[v as usize] = true;
            }
        }
        used
    }

    /// Axis-aligned bounding box (min, max) over the vertices that faces
    /// use (unreferenced vertices, which every algorithm ignores, could be
    /// anywhere). Infinite bounds when no face exists.
    pub fn bounding_box(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        // each used vertex once, in index order, rather than once per
        // corner in face order: min and max do not depend on the order or
        // on repeats, and the positions are read in sequence
        for (p, used) in self.positions.iter().zip(self.referenced()) {
            if used {
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
        }
        (lo, hi)
    }

    /// `true` for each face counted as zero-area (SPEC §1): area at most
    /// 1e-14 × (bounding-box diagonal)². Such faces are left out of areas and
    /// curvature.
    pub fn zero_area_faces(&self) -> Vec<bool> {
        let threshold = self.zero_area_threshold();
        self.faces
            .iter()
            .map(|f| 0.5 * validate::double_area(&self.positions, f) <= threshold)
            .collect()
    }

    /// The area at or below which a face counts as zero-area:
    /// 1e-14 × (bounding-box diagonal)², in squared mesh units.
    pub fn zero_area_threshold(&self) -> f64 {
        let (lo, hi) = self.bounding_box();
        let diag2: f64 = (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum();
        ZERO_AREA_REL * diag2
    }
}
