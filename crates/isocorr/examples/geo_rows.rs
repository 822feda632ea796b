//! Scratch probe (Session 11): base geodesics of one mesh with whole fields
//! (kept) against rows run only to the later bases (not kept), alternated,
//! in process CPU time. `cargo run --release -p isocorr --example geo_rows -- MESH [ROUNDS]`
use isocorr::geodesic::{BaseGeodesics, Measured, Method};
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::LoadOptions;
use isocorr::pipeline::PreparedMesh;
use isocorr::sampling::Spacing;
use isocorr::Parallelism;
use std::time::Instant;

/// user + system CPU seconds of this process so far
fn cpu() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap();
    let f: Vec<&str> = s.rsplit(')').next().unwrap().split_whitespace().collect();
    (f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap()) / 100.0
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mesh = read_mesh(args[0].as_ref(), &LoadOptions::default())
        .unwrap()
        .mesh;
    let rounds: usize = args.get(1).map_or(3, |r| r.parse().unwrap());
    let p = PreparedMesh::new(mesh, Parallelism::Rayon);
    let sm = p
        .sample_and_measure(
            "m",
            Spacing::Radius(0.07),
            Method::EdgeDijkstra,
            false,
            Parallelism::Rayon,
            &mut |_| Ok(()),
        )
        .unwrap();
    let bases = &sm.sample.bases;
    let solver = p.solver(Method::EdgeDijkstra);
    let mut want = None;
    for round in 0..rounds {
        for keep in [true, false] {
            for par in [Parallelism::Sequential, Parallelism::Rayon] {
                let (c, t) = (cpu(), Instant::now());
                let g = match BaseGeodesics::compute_unless_beyond(
                    &solver,
                    bases,
                    sm.sample.diameter,
                    keep,
                    par,
                ) {
                    Measured::Within(g) => g,
                    Measured::Beyond { .. } => panic!("beyond"),
                };
                let (c, t) = (cpu() - c, t.elapsed().as_secs_f64());
                let w = want.get_or_insert_with(|| (g.normalised.clone(), g.diameter));
                assert!(w.0 == g.normalised && w.1 == g.diameter, "differs");
                println!(
                    "round {round} {} {par:?}: CPU {:.0} ms, wall {:.0} ms",
                    if keep { "whole fields" } else { "rows only  " },
                    c * 1e3,
                    t * 1e3
                );
            }
        }
    }
}
