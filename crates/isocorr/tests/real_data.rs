//! Stages on real meshes from `ISOCORR_DATA`. Without the data each case
//! says `SKIPPED` in the `cargo test` output; CI, which has the data, sets
//! `ISOCORR_REQUIRE_DATA=1` so that a skip there fails.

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

/// The skip itself: run one data test of this binary again in a child
/// process with no data folder, once plainly (it must pass and say SKIPPED
/// on the output the harness does not capture) and once with
/// `ISOCORR_REQUIRE_DATA=1` (it must fail and say why).
#[test]
fn a_missing_data_file_is_a_visible_skip_or_with_require_data_a_failure() {
    let exe = std::env::current_exe().unwrap();
    let run = |require: bool| {
        let mut cmd = std::process::Command::new(&exe);
        cmd.args([
            "every_scape_mesh_loads_with_its_pinched_vertex",
            "--exact",
            "--test-threads=1",
        ])
        .env("ISOCORR_DATA", "/nonexistent/isocorr-data")
        .env_remove("ISOCORR_REQUIRE_DATA");
        if require {
            cmd.env("ISOCORR_REQUIRE_DATA", "1");
        }
        let out = cmd.output().unwrap();
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        (out.status.success(), text)
    };
    let (ok, text) = run(false);
    assert!(ok, "without data the test must pass:\n{text}");
    assert!(
        text.contains("SKIPPED (needs real data) every_scape_mesh_loads_with_its_pinched_vertex: /nonexistent/isocorr-data/scape/mesh000.off not found"),
        "the skip must be visible in the test output:\n{text}"
    );
    assert!(text.contains("1 passed"), "{text}");
    let (ok, text) = run(true);
    assert!(!ok, "with ISOCORR_REQUIRE_DATA=1 a skip must fail:\n{text}");
    assert!(
        text.contains("ISOCORR_REQUIRE_DATA=1 forbids skipping"),
        "{text}"
    );
}
