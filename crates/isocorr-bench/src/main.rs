//! Benchmarks that print tables (not tests: nothing here asserts a time).
//!
//! ```text
//! cargo run --release -p isocorr-bench -- geodesics   # sampling + geodesics per real mesh
//! cargo run --release -p isocorr-bench -- match       # the whole match, stage by stage; EM from 1 start vs the default
//! cargo run --release -p isocorr-bench -- queues      # Dijkstra's priority queues
//! cargo run --release -p isocorr-bench -- fmm         # fast marching vs Dijkstra per field
//! cargo run --release -p isocorr-bench -- dense_measures  # cost of scoring a dense map, good and flipped
//! cargo run --release -p isocorr-bench -- perf        # every stage and the whole match over sizes and N,
//!                                                     # peers in the same run; writes docs/performance.md
//! cargo run --release -p isocorr-bench -- orders      # Dijkstra per field in several vertex orders
//! cargo run --release -p isocorr-bench -- renumber IN OUT [subdivide] [shuffle]
//!                                                     # writes a mesh subdivided 1 → 4 and/or shuffled
//! ```
//! Real meshes come from `ISOCORR_DATA` (default `../shared/data`).
//! Times are the median of several runs, on the machine's thread pool.

mod dense_measures;
mod orders;
mod perf;

use isocorr::geodesic::{distance_fields, distance_fields_with, BaseGeodesics};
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
        let t_prep = time_ms(3, || {
            PreparedMesh::new(mesh.clone(), isocorr::Parallelism::Rayon)
        });
        let p = PreparedMesh::new(mesh, isocorr::Parallelism::Rayon);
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

/// Dijkstra's priority queues on meshes that stress them and on real
/// meshes: ms per field (mean over three sources: the first, a middle and
/// the last vertex), one thread, median of 9 runs; with how
/// many times a vertex was processed per vertex reached (1.00: never twice).
fn queues() {
    use isocorr::geodesic::dijkstra::{DijkstraWorkspace, Queue};
    use isocorr::geometry::Adjacency;
    use isocorr::mesh::TriMesh;
    use isocorr::synth;
    let scaled = |mut m: TriMesh, s: f64| {
        for p in m.positions.iter_mut() {
            *p = p.map(|x| x * s);
        }
        m
    };
    let mut meshes: Vec<(String, TriMesh)> = vec![
        (
            "grid 100×100, cells 100:1".into(),
            synth::plane_grid(100, 100, 100.0, 1.0),
        ),
        (
            "grid 100×100, cells 10:1".into(),
            synth::plane_grid(100, 100, 10.0, 1.0),
        ),
        (
            "grid 1000×10, cells 1:100".into(),
            synth::plane_grid(1000, 10, 1.0, 1.0),
        ),
        (
            "thin torus 100×100, 1000:1".into(),
            synth::torus(1.0, 0.001, 100, 100),
        ),
        (
            "thin torus 200×200, 1000:1".into(),
            synth::torus(1.0, 0.001, 200, 200),
        ),
        (
            "grid 100×100 ×1e40".into(),
            scaled(synth::plane_grid(100, 100, 1.0, 1.0), 1e40),
        ),
        ("creature".into(), synth::creature(&synth::Pose::rest())),
    ];
    for rel in MESHES {
        let path = data_dir().join(rel);
        if path.is_file() {
            meshes.push((
                rel.to_string(),
                read_mesh(&path, &LoadOptions::default()).unwrap().mesh,
            ));
        } else {
            eprintln!("skipped {} (not found)", path.display());
        }
    }
    println!("| mesh | V | chosen | chosen ms | heap ms | heap, unscaled keys ms | buckets mean/5 ms | processed per vertex (chosen / heap / unscaled / mean/5) |");
    println!("|---|---|---|---|---|---|---|---|");
    for (name, m) in &meshes {
        let adj = Adjacency::from_mesh(m);
        let mut ws = DijkstraWorkspace::new(adj.n_vertices());
        let chosen = Queue::for_graph(&adj);
        let qs = [
            chosen,
            Queue::heap(&adj),
            Queue::Heap { scale: 1.0 },
            Queue::Buckets {
                width: 0.2 * adj.mean_edge_length(),
            },
        ];
        let mut ms = Vec::new();
        let mut per = Vec::new();
        for q in qs {
            let n = adj.n_vertices() as u32;
            let sources = [0, n / 2 + 7, n - 1];
            ms.push(
                time_ms(9, || {
                    sources
                        .iter()
                        .map(|&s| ws.field_with(&adj, s, q)[0])
                        .sum::<f64>()
                }) / sources.len() as f64,
            );
            let (mut done, mut reached) = (0, 0);
            for s in sources {
                reached += ws
                    .field_with(&adj, s, q)
                    .iter()
                    .filter(|d| d.is_finite())
                    .count();
                done += ws.processed();
            }
            per.push(done as f64 / reached as f64);
        }
        let kind = match chosen {
            Queue::Heap { .. } => "heap".to_string(),
            Queue::Buckets { width } => {
                format!("buckets {:.3}·mean", width / adj.mean_edge_length())
            }
        };
        println!(
            "| {name} | {} | {kind} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} / {:.2} / {:.2} / {:.2} |",
            adj.n_vertices(), ms[0], ms[1], ms[2], ms[3], per[0], per[1], per[2], per[3]
        );
    }
}

/// Fast marching against Dijkstra per field on real meshes: one thread, ms
/// per field (median over 9 runs of 8 sources spread over the mesh), the
/// one-off table build, how much shorter fast-marching distances are, and
/// the obtuse corners split by unfolding.
fn fmm() {
    use isocorr::geodesic::{GeodesicSolver, Method};
    use isocorr::geometry::Adjacency;
    println!("| mesh | V | F | Dijkstra ms/field | FMM ms/field | FMM / Dijkstra | FMM tables ms | FMM shorter: mean / max % | obtuse corners | split by unfolding |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for rel in MESHES {
        let path = data_dir().join(rel);
        if !path.is_file() {
            eprintln!("skipped {} (not found)", path.display());
            continue;
        }
        let mesh = read_mesh(&path, &LoadOptions::default()).unwrap().mesh;
        let adj = Adjacency::from_mesh(&mesh);
        let nv = mesh.n_vertices();
        let sources: Vec<VertexId> = (0..8).map(|k| VertexId((k * nv / 8) as u32)).collect();
        let t_tables = time_ms(5, || GeodesicSolver::new(Method::FastMarching, &mesh, &adj));
        let mut ms = Vec::new();
        let mut fields = Vec::new();
        for method in Method::ALL {
            let solver = GeodesicSolver::new(method, &mesh, &adj);
            let mut ws = solver.workspace();
            ms.push(
                time_ms(9, || {
                    sources
                        .iter()
                        .map(|&s| solver.field(&mut ws, s)[0])
                        .sum::<f64>()
                }) / sources.len() as f64,
            );
            fields.push(distance_fields_with(
                &solver,
                &sources,
                Parallelism::Sequential,
            ));
        }
        let (mut sum, mut count, mut max) = (0.0, 0usize, 0.0f64);
        for (fd, ff) in fields[0].iter().zip(&fields[1]) {
            for (&d, &f) in fd.iter().zip(ff) {
                if d > 0.0 && d.is_finite() {
                    let r = 1.0 - f / d;
                    sum += r;
                    count += 1;
                    max = max.max(r);
                }
            }
        }
        let (obtuse, split) = isocorr::geodesic::FastMarching::new(&mesh).obtuse_corners();
        println!(
            "| {rel} | {nv} | {} | {:.2} | {:.2} | {:.2} | {t_tables:.1} | {:.1} / {:.1} | {obtuse} ({:.1} %) | {split} ({:.0} %) |",
            mesh.n_faces(),
            ms[0],
            ms[1],
            ms[1] / ms[0],
            100.0 * sum / count as f64,
            100.0 * max,
            100.0 * obtuse as f64 / (3 * mesh.n_faces()) as f64,
            100.0 * split as f64 / obtuse.max(1) as f64,
        );
    }
}

/// The whole `match` on real pairs, stage by stage (median of 5 runs).
fn match_pairs() {
    use isocorr::eval::GroundTruth;
    use isocorr::pipeline::{match_meshes, MatchOptions};
    println!("threads: {}", rayon::current_num_threads());
    println!("| pair | V | N (S/T) | load ms | prepare ms | sampling ms | geodesics ms | spectral ms | EM ms | total ms | starts | EM ms, 1 start | total ms, 1 start | EM iters | D_iso r (init 1-1 / 1-1 / many-1) | D_grd r (init 1-1 / 1-1 / many-1) | d_grd† r many-1 | D_grd r many-1, 1 start | verdict |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (a, b) in PAIRS {
        let (pa, pb) = (data_dir().join(a), data_dir().join(b));
        if !pa.is_file() || !pb.is_file() {
            eprintln!("skipped {a} → {b} (not found)");
            continue;
        }
        // both meshes at once, as `isocorr match` does
        let read = |p: &std::path::Path| read_mesh(p, &LoadOptions::default()).unwrap().mesh;
        let t_load = time_ms(5, || rayon::join(|| read(&pa), || read(&pb)));
        let (ma, mb) = rayon::join(|| read(&pa), || read(&pb));
        let t_prep = time_ms(5, || {
            rayon::join(
                || PreparedMesh::new(ma.clone(), isocorr::Parallelism::Rayon),
                || PreparedMesh::new(mb.clone(), isocorr::Parallelism::Rayon),
            )
        });
        let (ps, pt) = (
            PreparedMesh::new(ma, isocorr::Parallelism::Rayon),
            PreparedMesh::new(mb, isocorr::Parallelism::Rayon),
        );
        let opts = MatchOptions {
            keep_target_fields: true,
            ..Default::default()
        };
        let mut runs: Vec<_> = (0..5)
            .map(|_| match_meshes(&ps, &pt, &opts, Parallelism::Rayon, &mut |_| {}).unwrap())
            .collect();
        let total = |m: &isocorr::pipeline::Match| {
            m.timings.sampling + m.timings.geodesics + m.timings.spectral + m.timings.em
        };
        runs.sort_by(|x, y| total(x).total_cmp(&total(y)));
        let m = &runs[2];
        // the paper's single start (as `--starts 1`), timed alone; its maps
        // are those of the default run's first start, measured from there
        let single_opts = MatchOptions {
            keep_target_fields: false,
            hypotheses: isocorr::hypotheses::HypothesisOptions {
                sign_patterns: 1,
                exchange_patterns: 0,
                ..Default::default()
            },
            ..Default::default()
        };
        let mut single: Vec<_> = (0..5)
            .map(|_| {
                match_meshes(&ps, &pt, &single_opts, Parallelism::Rayon, &mut |_| {})
                    .unwrap()
                    .timings
            })
            .collect();
        single.sort_by(|x, y| x.em.total_cmp(&y.em));
        let em_single = single[2].em;
        single.sort_by(|x, y| {
            (x.sampling + x.geodesics + x.spectral + x.em)
                .total_cmp(&(y.sampling + y.geodesics + y.spectral + y.em))
        });
        let ts = &single[2];
        let total_single = t_load + t_prep + ts.sampling + ts.geodesics + ts.spectral + ts.em;
        let first = m.measure(
            &m.hypotheses[0].em.many_to_one,
            &ps,
            &pt,
            Some(&GroundTruth::Identity),
            None,
        );
        let t = &m.timings;
        let all = m.measures(&ps, &pt, Some(&GroundTruth::Identity), None);
        let g = |x: &isocorr::eval::MapMeasures| {
            x.ground_truth
                .as_ref()
                .map(|g| g.D_grd_r)
                .unwrap_or(f64::NAN)
        };
        let meas = &all.many_to_one;
        println!(
            "| {a} → {b} | {} | {}/{} | {t_load:.0} | {t_prep:.0} | {:.1} | {:.1} | {:.1} | {:.1} | {:.0} | {} | {em_single:.1} | {total_single:.0} | {} | {:.2} / {:.2} / {:.2} | {:.2} / {:.2} / {:.2} | {:.2} | {:.2} | {} |",
            ps.mesh.n_vertices(),
            m.source_sample.len(),
            m.target_sample.len(),
            t.sampling,
            t.geodesics,
            t.spectral,
            t.em,
            t_load + t_prep + total(m),
            m.hypotheses.len(),
            m.em.iterations.iter().filter(|i| i.accepted).count() - 1,
            all.initial_one_to_one.D_iso_r,
            all.one_to_one.D_iso_r,
            meas.D_iso_r,
            g(&all.initial_one_to_one),
            g(&all.one_to_one),
            g(meas),
            meas.ground_truth.as_ref().map(|g| g.d_grd_max_r).unwrap_or(f64::NAN),
            g(&first),
            match m.confidence.verdict {
                isocorr::hypotheses::Verdict::Confident => "confident",
                isocorr::hypotheses::Verdict::Ambiguous => "ambiguous",
            }
        );
    }
}

const PAIRS: &[(&str, &str)] = &[
    ("tosca/wolf0.off", "tosca/wolf1.off"),
    ("faust/tr_reg_000.off", "faust/tr_reg_004.off"),
    ("faust/tr_reg_012.off", "faust/tr_reg_018.off"),
    ("pdance/pdance-001.obj", "pdance/pdance-100.obj"),
    (
        "horse_gallop/horse-gallop-0001.obj",
        "horse_gallop/horse-gallop-0021.obj",
    ),
    (
        "horse_gallop/horse-gallop-0006.obj",
        "horse_gallop/horse-gallop-0031.obj",
    ),
    (
        "horse_gallop/horse-gallop-0011.obj",
        "horse_gallop/horse-gallop-0041.obj",
    ),
    ("scape/mesh000.off", "scape/mesh020.off"),
    ("pjump/pjump-001.obj", "pjump/pjump-100.obj"),
    ("tosca/centaur0.off", "tosca/centaur3.off"),
    ("tosca/horse0.off", "tosca/horse7.off"),
    ("tosca/dog0.off", "tosca/dog3.off"),
    ("tosca/gorilla1.off", "tosca/gorilla8.off"),
    ("tosca/cat0.off", "tosca/cat2.off"),
    ("tosca/victoria0.off", "tosca/victoria1.off"),
    ("tosca/michael0.off", "tosca/michael2.off"),
];

/// `match --dense` stage by stage (issue 11): the paper's stages, the
/// refinement and the dense map's sub-stages, on TOSCA and remeshed pairs,
/// median of 3 runs by total; the dense Princeton error over all vertices
/// (fast-marching truth) measured once.
fn dense_pairs() {
    use isocorr::eval::GroundTruth;
    use isocorr::pipeline::{match_meshes, MatchOptions};
    const DENSE_PAIRS: &[(&str, &str, Option<&str>)] = &[
        ("tosca/dog0.off", "tosca/dog3.off", None),
        ("tosca/centaur0.off", "tosca/centaur3.off", None),
        ("tosca/cat0.off", "tosca/cat2.off", None),
        ("tosca/michael0.off", "tosca/michael2.off", None),
        (
            "remeshed/hg/source.off",
            "remeshed/hg/target.off",
            Some("remeshed/hg/gt.txt"),
        ),
    ];
    println!("threads: {}", rayon::current_num_threads());
    println!("| pair | V (S/T) | load+prepare ms | paper's stages ms | refine ms | laplacian ms | eigen ms | zoomout ms | nearest ms | dense ms | total ms | dense Princeton | peak MiB |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for &(a, b, gt) in DENSE_PAIRS {
        let (pa, pb) = (data_dir().join(a), data_dir().join(b));
        if !pa.is_file() || !pb.is_file() {
            eprintln!("skipped {a} → {b} (not found)");
            continue;
        }
        let read = |p: &std::path::Path| read_mesh(p, &LoadOptions::default()).unwrap().mesh;
        let t = std::time::Instant::now();
        let (ma, mb) = rayon::join(|| read(&pa), || read(&pb));
        let (ps, pt) = rayon::join(
            || PreparedMesh::new(ma, isocorr::Parallelism::Rayon),
            || PreparedMesh::new(mb, isocorr::Parallelism::Rayon),
        );
        let t_prep = t.elapsed().as_secs_f64() * 1e3;
        let truth = match gt {
            None => GroundTruth::Identity,
            Some(f) => GroundTruth::from_file(&data_dir().join(f), &ps.mesh, &pt.mesh).unwrap(),
        };
        let opts = MatchOptions {
            keep_target_fields: true,
            dense: Some(Default::default()),
            ..Default::default()
        };
        let total = |m: &isocorr::pipeline::Match| {
            let t = &m.timings;
            t.sampling + t.geodesics + t.spectral + t.em + t.refine + t.dense
        };
        let mut runs: Vec<_> = (0..3)
            .map(|_| match_meshes(&ps, &pt, &opts, Parallelism::Rayon, &mut |_| {}).unwrap())
            .collect();
        runs.sort_by(|x, y| total(x).total_cmp(&total(y)));
        let m = &runs[1];
        let t = &m.timings;
        let d = m.dense.as_ref().expect("dense asked");
        let dm = m.measures(&ps, &pt, Some(&truth), None).dense;
        println!(
            "| {a} → {b} | {}/{} | {t_prep:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {} | {:.0} |",
            ps.mesh.n_vertices(),
            pt.mesh.n_vertices(),
            t.sampling + t.geodesics + t.spectral + t.em,
            t.refine,
            d.timings_ms.laplacian,
            d.timings_ms.eigen,
            d.timings_ms.zoomout,
            d.timings_ms.nearest,
            t.dense,
            t_prep + total(m),
            dm.map_or("—".into(), |x| format!("{:.4}", x.ground_truth.princeton_mean)),
            peak_mib(),
        );
    }
}

/// `orders`: one field's cost in several vertex orders (orders.rs) on
/// dog0, michael0, michael0 subdivided 1 → 4 and dog0 shuffled.
fn orders_bench() {
    let load = |rel: &str| {
        read_mesh(&data_dir().join(rel), &LoadOptions::default())
            .unwrap()
            .mesh
    };
    let dog = load("tosca/dog0.off");
    let michael = load("tosca/michael0.off");
    let sub = perf::subdivide(&michael);
    let shuffled = orders::renumbered(&dog, &orders::random_order(dog.n_vertices(), 7));
    let sub_shuffled = orders::renumbered(&sub, &orders::random_order(sub.n_vertices(), 7));
    orders::run(vec![
        ("dog0".into(), dog),
        ("dog0 shuffled".into(), shuffled),
        ("michael0".into(), michael),
        ("michael0 subdivided".into(), sub),
        ("michael0 subdivided, shuffled".into(), sub_shuffled),
    ]);
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let what = args.get(1).cloned().unwrap_or_else(|| "geodesics".into());
    let rest = args.get(2..).unwrap_or(&[]);
    match what.as_str() {
        "perf" => perf::run(rest),
        // one stage alone, run by `perf` as a child process
        "perf-child" => perf::child(rest),
        "geodesics" => geodesics(),
        "match" => match_pairs(),
        "queues" => queues(),
        "fmm" => fmm(),
        "dense_measures" => dense_measures::run(),
        "dense" => dense_pairs(),
        "orders" => orders_bench(),
        // `renumber IN OUT [subdivide] [shuffle]`: the bench's 1 → 4
        // subdivision of a mesh and/or its vertices shuffled, for probes
        "renumber" => {
            let [input, output, rest @ ..] = rest else {
                eprintln!("usage: isocorr-bench renumber IN OUT [subdivide] [shuffle]");
                std::process::exit(2);
            };
            let m = read_mesh(std::path::Path::new(input), &LoadOptions::default())
                .unwrap_or_else(|e| {
                    eprintln!("{input}: {e}");
                    std::process::exit(1)
                })
                .mesh;
            let mut s = m;
            if rest.iter().any(|x| x == "subdivide") {
                s = perf::subdivide(&s);
            }
            if rest.iter().any(|x| x == "shuffle") {
                s = orders::renumbered(&s, &orders::random_order(s.n_vertices(), 7));
            }
            if let Err(e) = isocorr::mesh::io::write_mesh(std::path::Path::new(output), &s) {
                eprintln!("{output}: {e}");
                std::process::exit(1);
            }
        }
        other => {
            eprintln!(
                "unknown benchmark {other:?}; try: perf, geodesics, match, dense, queues, fmm, \
                 dense_measures, orders, renumber IN OUT [subdivide] [shuffle]"
            );
            std::process::exit(2);
        }
    }
}
