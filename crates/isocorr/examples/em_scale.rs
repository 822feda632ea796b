//! The large-N start screening against the exhaustive multi-start run
//! (issue 12, docs/scale.md): the same pair matched twice at the same N,
//! every start at full N and screened, with the EM map's D_iso and (same
//! vertex order: identity ground truth) D_grd.
//!
//! ```text
//! cargo run --release -p isocorr --example em_scale -- SOURCE TARGET BASES
//! ```
//!
//! Both runs skip the vertex-level refinement: what is compared is the
//! EM stage's choice.

use isocorr::eval::GroundTruth;
use isocorr::hypotheses::ScreenOptions;
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::LoadOptions;
use isocorr::pipeline::{match_meshes, MatchOptions, PreparedMesh};
use isocorr::sampling::Spacing;
use isocorr::Parallelism;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [a, b, n] = args.as_slice() else {
        eprintln!("usage: em_scale SOURCE TARGET BASES");
        std::process::exit(2);
    };
    let n: usize = n.parse().expect("BASES is a number");
    let load = |p: &str| {
        let m = read_mesh(p.as_ref(), &LoadOptions::default())
            .unwrap_or_else(|e| {
                eprintln!("{e}");
                std::process::exit(3)
            })
            .mesh;
        PreparedMesh::new(m, Parallelism::Rayon)
    };
    let (ps, pt) = (load(a), load(b));
    let truth = (ps.mesh.n_vertices() == pt.mesh.n_vertices()).then_some(GroundTruth::Identity);
    let mut rows = Vec::new();
    for (name, above) in [("exhaustive", usize::MAX), ("screened", 0)] {
        let mut opts = MatchOptions {
            spacing: Spacing::Bases(n),
            keep_target_fields: truth.is_some(),
            refine: None,
            ..Default::default()
        };
        opts.hypotheses.screen = ScreenOptions {
            above_bases: above,
            ..opts.hypotheses.screen
        };
        let m = match_meshes(&ps, &pt, &opts, Parallelism::Rayon, &mut |_| {}).expect("match");
        let meas = m.measure(&m.em.many_to_one, &ps, &pt, truth.as_ref(), None);
        let c = &m.confidence;
        println!(
            "{name:<10} N {}/{}  EM {:>8.0} ms  start {:?}  D_iso {:.4} r  D_grd {}  handedness {:.2}  {:?}  hypotheses {}  screening {:?}",
            m.source_sample.len(),
            m.target_sample.len(),
            m.timings.em,
            (c.chosen_start.pattern, c.chosen_start.exchange),
            meas.D_iso_r,
            meas.ground_truth
                .as_ref()
                .map_or("-".into(), |g| format!("{:.4} r", g.D_grd_r)),
            c.handedness.unwrap_or(f64::NAN),
            c.verdict,
            c.hypotheses,
            c.screening.as_ref().map(|s| (s.coarse_bases, s.kept.clone(), s.distinct_coarse_maps)),
        );
        rows.push(m.em.many_to_one.clone());
    }
    println!("same EM map: {}", rows[0] == rows[1]);
}
