//! Replays the fuzz corpus seeds and every crash reproducer kept in
//! `fuzz/regressions/` through the same checks as the fuzz targets, so a
//! bug found once by fuzzing stays fixed.

use isocorr::mesh::io::{parse_bytes, Format};
use isocorr::mesh::{validate, LoadOptions};
use isocorr::pipeline::PreparedMesh;
use isocorr::sampling::Spacing;
use std::path::PathBuf;

/// The `load_and_prepare` target's body.
fn load_and_prepare(data: &[u8]) {
    let Some((&pick, rest)) = data.split_first() else {
        return;
    };
    let format = [Format::Off, Format::Obj, Format::Ply][pick as usize % 3];
    let Ok(mesh) = parse_bytes(rest, format) else {
        return;
    };
    let Ok((mesh, _, _)) = validate(
        mesh,
        &LoadOptions {
            largest_component: pick & 4 != 0,
        },
    ) else {
        return;
    };
    if mesh.n_vertices() > 20_000 {
        return;
    }
    let p = PreparedMesh::new(mesh);
    assert!(p.diameter_estimate.is_finite() && p.area.is_finite());
    assert!(p.curvature.iter().all(|k| k.is_finite()));
    if let Ok(s) = p.sample(Spacing::Radius(0.25)) {
        let g = p.base_geodesics(&s, false, isocorr::Parallelism::Sequential);
        assert!(g.normalised.iter().all(|d| d.is_finite()));
    }
}

fn reader(format: Format, data: &[u8]) {
    if let Ok(mesh) = parse_bytes(data, format) {
        let _ = validate(mesh, &LoadOptions::default());
    }
}

#[test]
fn corpus_and_regressions_replay_without_panic() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fuzz");
    let mut replayed = 0;
    for dir in ["corpus", "regressions"] {
        for (target, run) in [
            ("off", (|d: &[u8]| reader(Format::Off, d)) as fn(&[u8])),
            ("obj", |d| reader(Format::Obj, d)),
            ("ply", |d| reader(Format::Ply, d)),
            ("load_and_prepare", load_and_prepare),
        ] {
            let Ok(entries) = std::fs::read_dir(root.join(dir).join(target)) else {
                continue;
            };
            let mut files: Vec<PathBuf> = entries
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.is_file())
                .collect();
            files.sort();
            for f in files {
                let data = std::fs::read(&f).unwrap();
                let ok = std::panic::catch_unwind(|| run(&data));
                assert!(ok.is_ok(), "{} panics", f.display());
                replayed += 1;
            }
        }
    }
    assert!(
        replayed >= 6,
        "the seed corpus is missing ({replayed} files)"
    );
}
