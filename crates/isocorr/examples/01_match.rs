//! Match two meshes with the library API and read the measures.
//!
//! ```text
//! cargo run --release -p isocorr --example 01_match                 # built-in creature poses
//! cargo run --release -p isocorr --example 01_match -- A.off B.off  # your meshes (same vertex order)
//! ```
//!
//! Conventions: vertex ids are 0-based as in the files; every map runs
//! source → target; geodesic distances are divided by each mesh's geodesic
//! diameter, and the paper reports errors in multiples of the sampling
//! radius r (also a fraction of the diameter).

use isocorr::eval::GroundTruth;
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::{LoadOptions, TriMesh};
use isocorr::pipeline::{match_meshes, MatchOptions, PreparedMesh};
use isocorr::sampling::Spacing;
use isocorr::synth::{creature, Pose};
use isocorr::Parallelism;

fn load(path: &str) -> TriMesh {
    match read_mesh(path.as_ref(), &LoadOptions::default()) {
        Ok(loaded) => loaded.mesh,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(3);
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    // 1. Two meshes: #V × 3 positions, #F × 3 triangles each.
    let (source, target) = match args.as_slice() {
        [a, b] => (load(a), load(b)),
        _ => (creature(&Pose::numbered(1)), creature(&Pose::numbered(4))),
    };
    // 2. Per-mesh preparation: edge graph, curvature, diameter estimate.
    let (ps, pt) = (
        PreparedMesh::new(source, isocorr::Parallelism::Rayon),
        PreparedMesh::new(target, isocorr::Parallelism::Rayon),
    );
    // 3. The paper's method with its defaults (r = 0.07, M = 6, ≤ 20 EM
    //    iterations); keep target fields so ground-truth errors can be measured.
    let opts = MatchOptions {
        spacing: Spacing::Radius(0.07),
        keep_target_fields: true,
        ..Default::default()
    };
    let m = match_meshes(&ps, &pt, &opts, Parallelism::Rayon, &mut |stage| {
        eprintln!("… {}", stage.name())
    })
    .expect("match");
    // 4. Maps are between bases; turn one into mesh vertex pairs.
    let map = m.vertex_map(&m.em.many_to_one);
    println!(
        "{} pairs; first: source vertex {} → target vertex {}",
        map.pairs.len(),
        map.pairs[0].0,
        map.pairs[0].1
    );
    // 5. Measures (identity ground truth: same vertex order).
    let truth = (ps.mesh.n_vertices() == pt.mesh.n_vertices()).then_some(GroundTruth::Identity);
    let meas = m.measures(&ps, &pt, truth.as_ref(), None);
    for (name, mm) in [
        ("initial 1-1", &meas.initial_one_to_one),
        ("final 1-1", &meas.one_to_one),
        ("final many-1", &meas.many_to_one),
    ] {
        print!("{name:<13} D_iso = {:.3} r", mm.D_iso_r);
        if let Some(g) = &mm.ground_truth {
            print!(
                "   D_grd = {:.3} r   Princeton mean = {:.4}",
                g.D_grd_r, g.princeton_mean
            );
        }
        println!();
    }
}
