//! The checks the fuzz targets run (in `fuzz/`) and the regression test
//! replays (`tests/fuzz_regressions.rs`), kept here so both run the same
//! code. Not part of the stable API.

use crate::geodesic::{first_connected_vertex, two_sweep_diameter, BaseGeodesics};
use crate::geometry::{Adjacency, SurfaceMeasures};
use crate::mesh::io::{parse_bytes, Format};
use crate::mesh::{validate, LoadOptions};
use crate::sampling::{Sample, Spacing};

/// A reader plus validation on arbitrary bytes: a mesh or an error.
pub fn check_reader(format: Format, data: &[u8]) {
    if let Ok(mesh) = parse_bytes(data, format) {
        let _ = validate(mesh, &LoadOptions::default());
    }
}

/// The whole load path on arbitrary bytes (the first byte picks the format
/// and `largest_component`); whatever loads must prepare and sample with
/// finite numbers. Panics when it does not.
pub fn check_load_and_prepare(data: &[u8]) {
    let Some((&pick, rest)) = data.split_first() else {
        return;
    };
    let format = [Format::Off, Format::Obj, Format::Ply][pick as usize % 3];
    let Ok(mesh) = parse_bytes(rest, format) else {
        return;
    };
    let opts = LoadOptions {
        largest_component: pick & 4 != 0,
    };
    let Ok((mesh, _, _)) = validate(mesh, &opts) else {
        return;
    };
    if mesh.n_vertices() > 20_000 {
        return;
    }
    // The stages below sampling, called one by one (as `pipeline` calls
    // them) so that this module depends on no higher layer.
    let adjacency = Adjacency::from_mesh(&mesh);
    let surface = SurfaceMeasures::new(&mesh, adjacency.boundary());
    let diameter = first_connected_vertex(&adjacency)
        .map(|s| two_sweep_diameter(&adjacency, s).2)
        .unwrap_or(0.0);
    assert!(diameter.is_finite() && surface.area.is_finite());
    assert!(surface.curvature.iter().all(|k| k.is_finite()));
    let referenced = mesh.referenced();
    let sample = Sample::new(
        &adjacency,
        &surface.curvature,
        &referenced,
        diameter,
        Spacing::Radius(0.25),
    );
    if let Ok(s) = sample {
        let g = BaseGeodesics::compute(
            &adjacency,
            &s.bases,
            diameter,
            false,
            crate::Parallelism::Sequential,
        );
        assert!(g.normalised.iter().all(|d| d.is_finite()));
    }
}
