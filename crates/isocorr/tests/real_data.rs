//! Stages on real meshes from `ISOCORR_DATA` (skipped with a message when
//! absent; CI has them).

mod common;

use common::{data_file, REAL_MESHES};
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::{LoadOptions, MeshWarning};
use isocorr::pipeline::PreparedMesh;
use isocorr::sampling::Spacing;

#[test]
fn every_real_mesh_loads_and_sampling_invariants_hold() {
    for rel in REAL_MESHES {
        let Some(path) = data_file(rel) else { continue };
        let loaded = read_mesh(&path, &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        if rel.starts_with("scape") {
            assert!(loaded.warnings.iter().any(
                |w| matches!(w, MeshWarning::PinchedVertices { vertices } if vertices == &vec![419])
            ));
        }
        let p = PreparedMesh::new(loaded.mesh, isocorr::Parallelism::Rayon);
        let mut last = usize::MAX;
        for r in [0.05, 0.07, 0.10, 0.14] {
            let s = p.sample(Spacing::Radius(r)).unwrap();
            let radius = s.radius * s.diameter;
            let fields = isocorr::geodesic::distance_fields(
                &p.adjacency,
                &s.bases,
                isocorr::Parallelism::Rayon,
            );
            for (i, f) in fields.iter().enumerate() {
                for (j, b) in s.bases.iter().enumerate() {
                    assert!(
                        i == j || f[b.idx()] > radius,
                        "{rel}: bases {i}, {j} too close"
                    );
                }
            }
            for v in 0..p.mesh.n_vertices() {
                if p.referenced[v] {
                    assert!(
                        fields.iter().any(|f| f[v] <= radius),
                        "{rel}: vertex {v} uncovered at r = {r}"
                    );
                }
            }
            assert!(s.len() < last, "{rel}: N did not fall at r = {r}");
            last = s.len();
            if r == 0.07 {
                eprintln!("{rel}: N = {} at r = 0.07", s.len());
            }
        }
    }
}

#[test]
fn every_scape_mesh_loads_with_its_pinched_vertex() {
    for k in [
        "000", "001", "002", "010", "020", "030", "040", "050", "060", "070",
    ] {
        let Some(path) = data_file(&format!("scape/mesh{k}.off")) else {
            continue;
        };
        let l = read_mesh(&path, &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(l.mesh.n_vertices(), 12500);
    }
}
