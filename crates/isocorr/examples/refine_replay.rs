//! Time the vertex-level refinement of a recorded match without running
//! its EM again: the samples and base geodesics are made as `match` makes
//! them, the start is the result's `maps.many_to_one`, and the refined map
//! is compared with the result's `maps.refined` (the distortion search;
//! not for a result made with `--dense`).
//!
//! ```text
//! cargo run --release -p isocorr --example refine_replay -- SOURCE TARGET RESULT.json [--bases N]
//! ```
//!
//! Prints the refinement's wall time, fields computed, rounds and whether
//! the map equals the recorded one (exit code 1 when not).

use isocorr::mesh::io::read_mesh;
use isocorr::mesh::{LoadOptions, VertexId};
use isocorr::pipeline::PreparedMesh;
use isocorr::refine::{refine, RefineInput, RefineOptions};
use isocorr::sampling::Spacing;
use isocorr::Parallelism;
use std::path::Path;

fn pairs(v: &serde_json::Value) -> Vec<(u32, u32)> {
    v.as_array()
        .expect("a list of pairs")
        .iter()
        .map(|p| (p[0].as_u64().unwrap() as u32, p[1].as_u64().unwrap() as u32))
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let spacing = match args.iter().position(|a| a == "--bases") {
        Some(k) => Spacing::Bases(args[k + 1].parse().expect("--bases N")),
        None => Spacing::Radius(0.07),
    };
    let par = Parallelism::Rayon;
    let load = |p: &str| {
        let m = read_mesh(Path::new(p), &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        PreparedMesh::new(m.mesh, par)
    };
    let (ps, pt) = (load(&args[0]), load(&args[1]));
    let result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&args[2]).expect("result")).expect("json");
    let method = isocorr::geodesic::Method::EdgeDijkstra;
    let s = ps
        .sample_and_measure("source", spacing, method, false, par, &mut |_| Ok(()))
        .expect("source sample");
    let t = pt
        .sample_and_measure(
            "target",
            Spacing::Radius(s.sample.radius),
            method,
            true,
            par,
            &mut |_| Ok(()),
        )
        .expect("target sample");
    let start: Vec<VertexId> = pairs(&result["maps"]["many_to_one"])
        .into_iter()
        .map(|(_, v)| VertexId(v))
        .collect();
    let recorded: Vec<VertexId> = pairs(&result["maps"]["refined"])
        .into_iter()
        .map(|(_, v)| VertexId(v))
        .collect();
    let solver = pt.solver(method);
    let input = RefineInput {
        solver: &solver,
        target_bases: &t.sample.bases,
        target_geodesics: &t.geodesics,
        source_geodesics: &s.geodesics,
        start: &start,
        radius: s.sample.radius,
    };
    let r = refine(input, &RefineOptions::default(), par);
    let same = r.target_vertices == recorded;
    println!(
        "N {} refine {:.1} ms, {} fields, rounds {}/{}, moved {}, map {}",
        start.len(),
        r.time_ms,
        r.fields_computed,
        r.rounds,
        r.rounds_run,
        r.moved,
        if same { "as recorded" } else { "DIFFERS" }
    );
    std::process::exit(if same { 0 } else { 1 });
}
