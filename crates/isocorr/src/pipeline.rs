//! The stages strung together for the common case: one mesh prepared
//! (adjacency, curvature, diameter), sampled (COES) and measured
//! (base-to-base geodesics). [`crate::em`] and [`crate::eval`] take it from
//! there; `isocorr match` is [`match_meshes`].

use crate::geodesic::{first_connected_vertex, two_sweep_diameter, BaseGeodesics};
use crate::geometry::{gaussian_curvature, surface_area, Adjacency};
use crate::mesh::TriMesh;
use crate::sampling::{Sample, SamplingError, Spacing};
use crate::Parallelism;

/// One mesh with the per-vertex data every later stage needs.
#[derive(Debug, Clone)]
pub struct PreparedMesh {
    /// The mesh.
    pub mesh: TriMesh,
    /// Edge graph with Euclidean lengths.
    pub adjacency: Adjacency,
    /// Discrete Gaussian curvature per vertex (SPEC §2).
    pub curvature: Vec<f64>,
    /// `true` for vertices used by a face.
    pub referenced: Vec<bool>,
    /// Two-sweep estimate of the geodesic diameter (SPEC §3).
    pub diameter_estimate: f64,
    /// Total surface area.
    pub area: f64,
}

impl PreparedMesh {
    /// Compute adjacency, curvature, area and the diameter estimate.
    pub fn new(mesh: TriMesh) -> Self {
        let adjacency = Adjacency::from_mesh(&mesh);
        let curvature = gaussian_curvature(&mesh);
        let referenced = mesh.referenced();
        let diameter_estimate = first_connected_vertex(&adjacency)
            .map(|s| two_sweep_diameter(&adjacency, s).2)
            .unwrap_or(0.0);
        let area = surface_area(&mesh);
        PreparedMesh {
            mesh,
            adjacency,
            curvature,
            referenced,
            diameter_estimate,
            area,
        }
    }

    /// COES sampling at `spacing` (SPEC §4).
    pub fn sample(&self, spacing: Spacing) -> Result<Sample, SamplingError> {
        Sample::new(
            &self.adjacency,
            &self.curvature,
            &self.referenced,
            self.diameter_estimate,
            spacing,
        )
    }

    /// Base-to-base geodesics for `sample` (SPEC §5), keeping the full
    /// field from each base when `keep_fields`.
    pub fn base_geodesics(
        &self,
        sample: &Sample,
        keep_fields: bool,
        par: Parallelism,
    ) -> BaseGeodesics {
        BaseGeodesics::compute(
            &self.adjacency,
            &sample.bases,
            self.diameter_estimate,
            keep_fields,
            par,
        )
    }
}
