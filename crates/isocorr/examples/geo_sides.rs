//! Scratch probe (Session 11): each side's sampling + geodesics in process
//! CPU time on one thread, as the side-by-side join runs them (source's
//! fields not kept, target's kept). `cargo run --release -p isocorr --example geo_sides -- SRC TGT [ROUNDS]`
use isocorr::geodesic::Method;
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::LoadOptions;
use isocorr::pipeline::PreparedMesh;
use isocorr::sampling::Spacing;
use isocorr::Parallelism;

fn cpu() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap();
    let f: Vec<&str> = s.rsplit(')').next().unwrap().split_whitespace().collect();
    (f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap()) / 100.0
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let load = |p: &str| {
        PreparedMesh::new(
            read_mesh(p.as_ref(), &LoadOptions::default()).unwrap().mesh,
            Parallelism::Rayon,
        )
    };
    let (s, t) = (load(&args[0]), load(&args[1]));
    let rounds: usize = args.get(2).map_or(5, |r| r.parse().unwrap());
    let par = if isocorr::geodesic::lanes::batch_lanes(s.mesh.n_vertices()) == 0 {
        Parallelism::Rayon
    } else {
        Parallelism::Sequential
    };
    let (mut cs, mut ct) = (Vec::new(), Vec::new());
    for _ in 0..rounds {
        for (side, keep, out) in [(&s, false, &mut cs), (&t, true, &mut ct)] {
            let c = cpu();
            let m = side
                .sample_and_measure(
                    "m",
                    Spacing::Radius(0.07),
                    Method::EdgeDijkstra,
                    keep,
                    par,
                    &mut |_| Ok(()),
                )
                .unwrap();
            out.push((cpu() - c) * 1e3);
            std::hint::black_box(m);
        }
    }
    cs.sort_by(f64::total_cmp);
    ct.sort_by(f64::total_cmp);
    println!(
        "{} → {}: CPU ms per side, median of {rounds}: source {:.0}, target {:.0} ({par:?})",
        args[0],
        args[1],
        cs[rounds / 2],
        ct[rounds / 2]
    );
}
