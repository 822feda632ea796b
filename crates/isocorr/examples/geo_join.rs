//! Scratch probe (Session 11): both sides sampled and measured side by side
//! (as `sample_and_measure_both` at a fixed radius), each side on one
//! thread (`Sequential`, its fields in lanes batches) or over the pool
//! (`Rayon`: the thread done first takes the other side's batches);
//! alternated, wall and process CPU. `cargo run --release -p isocorr --example geo_join -- SRC TGT [ROUNDS]`
use isocorr::geodesic::Method;
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::LoadOptions;
use isocorr::pipeline::PreparedMesh;
use isocorr::sampling::Spacing;
use isocorr::Parallelism;
use std::time::Instant;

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
    let mut res: Vec<(Vec<f64>, Vec<f64>)> = vec![(vec![], vec![]), (vec![], vec![])];
    let mut want = None;
    for _ in 0..rounds {
        for (k, inner) in [Parallelism::Sequential, Parallelism::Rayon]
            .into_iter()
            .enumerate()
        {
            let (c, w) = (cpu(), Instant::now());
            let side = |m: &PreparedMesh, keep| {
                m.sample_and_measure(
                    "m",
                    Spacing::Radius(0.07),
                    Method::EdgeDijkstra,
                    keep,
                    inner,
                    &mut |_| Ok(()),
                )
                .unwrap()
            };
            let (a, b) = rayon::join(|| side(&s, false), || side(&t, true));
            res[k].0.push(w.elapsed().as_secs_f64() * 1e3);
            res[k].1.push((cpu() - c) * 1e3);
            let got = (
                a.geodesics.normalised,
                b.geodesics.normalised,
                b.geodesics.fields,
            );
            assert!(want.get_or_insert_with(|| got.clone()) == &got, "differs");
        }
    }
    for (k, name) in ["each side on one thread", "each side over the pool"]
        .iter()
        .enumerate()
    {
        let (w, c) = &mut res[k];
        w.sort_by(f64::total_cmp);
        c.sort_by(f64::total_cmp);
        println!(
            "{name}: wall {:?} ms, CPU {:?} ms",
            w.iter().map(|x| x.round()).collect::<Vec<_>>(),
            c.iter().map(|x| x.round()).collect::<Vec<_>>()
        );
    }
}
