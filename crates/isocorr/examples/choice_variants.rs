//! The choice's vertex-level judges compared (helper RIGHT, issue 11): one
//! pair matched with the near-tie judge and the part-swap search each on or
//! off, D_grd (FMM truth, / r) of the many-to-one and refined maps, and the
//! chosen hypothesis.
//!
//! ```text
//! cargo run --release -p isocorr --example choice_variants -- SOURCE TARGET [GT|identity]
//! ```

use isocorr::eval::GroundTruth;
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::{LoadOptions, VertexId};
use isocorr::pipeline::{match_meshes, MatchOptions, PreparedMesh};
use isocorr::Parallelism;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (a, b, g) = match args.as_slice() {
        [a, b] => (a, b, "identity".to_string()),
        [a, b, g] => (a, b, g.clone()),
        _ => {
            eprintln!("usage: choice_variants SOURCE TARGET [GT|identity]");
            std::process::exit(2);
        }
    };
    let load = |p: &str| {
        let m = read_mesh(p.as_ref(), &LoadOptions::default())
            .expect("mesh")
            .mesh;
        PreparedMesh::new(m, Parallelism::Rayon)
    };
    let (ps, pt) = (load(a), load(b));
    let truth = if g == "identity" {
        GroundTruth::Identity
    } else {
        let pairs =
            isocorr::eval::read_vertex_pairs(g.as_ref(), &ps.mesh, &pt.mesh, "ground-truth")
                .expect("ground truth");
        let mut t: Vec<Option<VertexId>> = vec![None; ps.mesh.n_vertices()];
        for p in pairs {
            t[p.source.idx()] = Some(p.target);
        }
        GroundTruth::Table(t)
    };
    for (near, swap) in [(false, true), (true, true), (true, false), (false, false)] {
        let mut opts = MatchOptions {
            keep_target_fields: true,
            ..Default::default()
        };
        opts.hypotheses.near_ties.enabled = near;
        opts.hypotheses.swap.enabled = swap;
        let m = match_meshes(&ps, &pt, &opts, Parallelism::Rayon, &mut |_| {}).expect("match");
        let meas = m.measures(&ps, &pt, Some(&truth), None);
        let d = |x: &isocorr::eval::MapMeasures| {
            x.ground_truth.as_ref().map_or(f64::NAN, |g| g.D_grd_r)
        };
        println!(
            "near_ties {near:5} swap {swap:5}: chosen #{:3} many-1 D_grd {:.3} refined D_grd {:.3} refined D_iso {:.4} EM {:.0} ms refine {:.0} ms",
            m.confidence.chosen,
            d(&meas.many_to_one),
            meas.refined.as_ref().map_or(f64::NAN, d),
            m.refined.as_ref().map_or(f64::NAN, |r| r.d_iso() / m.radius()),
            m.timings.em,
            m.timings.refine,
        );
    }
}
