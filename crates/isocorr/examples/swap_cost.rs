//! What the part-swap search (`hypotheses::swap`) costs: default matches
//! with it and without it, alternated, EM stage time (which holds it) and
//! CPU time of the whole match.
//!
//! ```text
//! cargo run --release -p isocorr --example swap_cost -- SOURCE TARGET [REPEATS]
//! ```

use isocorr::mesh::io::read_mesh;
use isocorr::mesh::LoadOptions;
use isocorr::pipeline::{match_meshes, MatchOptions, PreparedMesh};
use isocorr::Parallelism;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (a, b) = match args.as_slice() {
        [a, b, ..] => (a, b),
        _ => {
            eprintln!("usage: swap_cost SOURCE TARGET [REPEATS]");
            std::process::exit(2);
        }
    };
    let reps: usize = args
        .get(2)
        .map_or(3, |r| r.parse().expect("REPEATS is a number"));
    let load = |p: &str| {
        let m = read_mesh(p.as_ref(), &LoadOptions::default())
            .expect("mesh")
            .mesh;
        PreparedMesh::new(m, Parallelism::Rayon)
    };
    let (ps, pt) = (load(a), load(b));
    for _ in 0..reps {
        for enabled in [false, true] {
            let mut opts = MatchOptions::default();
            opts.hypotheses.swap.enabled = enabled;
            let m = match_meshes(&ps, &pt, &opts, Parallelism::Rayon, &mut |_| {}).expect("match");
            let judged = m
                .confidence
                .part_swap
                .as_ref()
                .is_some_and(|r| r.judged_r.is_some());
            println!(
                "swap {:5}  EM {:7.1} ms  refine {:6.1} ms  judged {judged}",
                enabled, m.timings.em, m.timings.refine
            );
        }
    }
}
