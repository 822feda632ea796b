//! Test support: a mesh prepared from the layers up to sampling only
//! (geometry, geodesic, sampling), so that the unit tests of sampling and of
//! the layers above it (spectral, em) need not import [`crate::pipeline`].

use super::{Sample, Spacing};
use crate::geodesic::{first_connected_vertex, two_sweep_diameter, BaseGeodesics};
use crate::geometry::{Adjacency, SurfaceMeasures};
use crate::mesh::TriMesh;
use crate::synth;
use crate::Parallelism;

/// One mesh with what sampling needs.
pub(crate) struct Prepared {
    /// The mesh.
    pub mesh: TriMesh,
    /// Its edge graph.
    pub adjacency: Adjacency,
    /// #V Gaussian curvatures.
    pub curvature: Vec<f64>,
    /// #V flags: used by a face.
    pub referenced: Vec<bool>,
    /// Two-sweep diameter estimate, in mesh units.
    pub diameter: f64,
}

impl Prepared {
    pub fn new(mesh: TriMesh) -> Self {
        let adjacency = Adjacency::from_mesh(&mesh);
        let curvature = SurfaceMeasures::new(&mesh, adjacency.boundary()).curvature;
        let diameter = first_connected_vertex(&adjacency)
            .map(|s| two_sweep_diameter(&adjacency, s).2)
            .unwrap_or(0.0);
        let referenced = mesh.referenced();
        Prepared {
            mesh,
            adjacency,
            curvature,
            referenced,
            diameter,
        }
    }

    /// The procedural creature in pose `pose` (see [`synth::Pose::numbered`]).
    pub fn creature(pose: u32) -> Self {
        Prepared::new(synth::creature(&synth::Pose::numbered(pose)))
    }

    /// COES at `spacing`; panics when sampling fails.
    pub fn sample(&self, spacing: Spacing) -> Sample {
        Sample::new(
            &self.adjacency,
            &self.curvature,
            &self.referenced,
            self.diameter,
            spacing,
        )
        .unwrap()
    }

    /// Base-to-base geodesics of `sample`, normalised by the refined diameter.
    pub fn base_geodesics(&self, sample: &Sample) -> BaseGeodesics {
        BaseGeodesics::compute(
            &self.adjacency,
            &sample.bases,
            self.diameter,
            false,
            Parallelism::Sequential,
        )
    }
}
