//! Benchmarks that print tables (not tests: nothing here asserts a time).
//!
//! ```text
//! cargo run --release -p isocorr-bench -- geodesics   # sampling + geodesics per real mesh
//! cargo run --release -p isocorr-bench -- match       # the whole match, stage by stage
//! ```
//! Real meshes come from `ISOCORR_DATA` (default `../shared/data`).
//! Times are the median of several runs, on the machine's thread pool.

use isocorr::geodesic::{distance_fields, BaseGeodesics};
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::{LoadOptions, VertexId};
use isocorr::pipeline::PreparedMesh;
use isocorr::sampling::Spacing;
use isocorr::Parallelism;
use std::path::PathBuf;
use std::time::Instant;

fn data_dir() -> PathBuf {
    std::env::var_os("ISOCORR_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("../shared/data"))
}

/// Peak resident memory of this process so far, in MiB (Linux).
fn peak_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map(|kb| kb / 1024.0)
        .unwrap_or(f64::NAN)
}

/// Median wall time of `runs` calls, in milliseconds.
fn time_ms<T>(runs: usize, mut f: impl FnMut() -> T) -> f64 {
    let mut t: Vec<f64> = (0..runs)
        .map(|_| {
            let s = Instant::now();
            std::hint::black_box(f());
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

const MESHES: &[&str] = &[
    "tosca/wolf0.off",
    "faust/tr_reg_000.off",
    "horse_gallop/horse-gallop-0001.obj",
    "scape/mesh000.off",
    "pjump/pjump-001.obj",
    "tosca/dog0.off",
    "tosca/cat0.off",
    "tosca/david0.off",
];

fn geodesics() {
    println!("threads: {}", rayon::current_num_threads());
    println!(
        "| mesh | V | load ms | prepare ms | COES r=0.07 ms | N | base geodesics ms | sample+geodesics ms | 80 fields ms | 1000 fields ms | peak MiB |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for rel in MESHES {
        let path = data_dir().join(rel);
        if !path.is_file() {
            eprintln!("skipped {} (not found)", path.display());
            continue;
        }
        let t_load = time_ms(3, || read_mesh(&path, &LoadOptions::default()).unwrap());
        let mesh = read_mesh(&path, &LoadOptions::default()).unwrap().mesh;
        let t_prep = time_ms(3, || PreparedMesh::new(mesh.clone()));
        let p = PreparedMesh::new(mesh);
        let t_coes = time_ms(5, || p.sample(Spacing::Radius(0.07)).unwrap());
        let s = p.sample(Spacing::Radius(0.07)).unwrap();
        let t_geo = time_ms(5, || p.base_geodesics(&s, false, Parallelism::Rayon));
        let nv = p.mesh.n_vertices();
        let src =
            |n: usize| -> Vec<VertexId> { (0..n).map(|k| VertexId((k * nv / n) as u32)).collect() };
        let s80 = src(80);
        let t80 = time_ms(3, || {
            distance_fields(&p.adjacency, &s80, Parallelism::Rayon).len()
        });
        let s1000 = src(1000);
        let t1000 = time_ms(1, || {
            BaseGeodesics::compute(
                &p.adjacency,
                &s1000,
                p.diameter_estimate,
                false,
                Parallelism::Rayon,
            )
            .n
        });
        println!(
            "| {rel} | {nv} | {t_load:.1} | {t_prep:.1} | {t_coes:.1} | {} | {t_geo:.1} | {:.1} | {t80:.1} | {t1000:.0} | {:.0} |",
            s.len(),
            t_coes + t_geo,
            peak_mib()
        );
    }
    println!("\n'1000 fields' keeps only the 1000×1000 base matrix (full fields would need 1000·V·8 bytes).");
}

fn main() {
    let what = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "geodesics".into());
    match what.as_str() {
        "geodesics" => geodesics(),
        other => {
            eprintln!("unknown benchmark {other:?}; try: geodesics");
            std::process::exit(2);
        }
    }
}
