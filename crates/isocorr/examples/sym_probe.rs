//! Diagnosis of partial symmetric flips (helper SYM): on a pair with
//! identity ground truth, D_iso of the truth base map against the chosen
//! map, and EM from the truth.
//!
//! ```text
//! cargo run --release -p isocorr --example sym_probe -- SOURCE TARGET
//! ```

use isocorr::distortion::total_distortion;
use isocorr::em::{run_steered, EmStart};
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::LoadOptions;
use isocorr::pipeline::{match_meshes, MatchOptions, PreparedMesh};
use isocorr::Parallelism;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [a, b] = args.as_slice() else {
        eprintln!("usage: sym_probe SOURCE TARGET");
        std::process::exit(2);
    };
    let load = |p: &str| {
        let m = read_mesh(p.as_ref(), &LoadOptions::default())
            .expect("mesh")
            .mesh;
        PreparedMesh::new(m, Parallelism::Rayon)
    };
    let (ps, pt) = (load(a), load(b));
    let opts = MatchOptions {
        refine: None,
        keep_target_fields: true,
        truth_geodesic: isocorr::geodesic::Method::EdgeDijkstra,
        ..Default::default()
    };
    let m = match_meshes(&ps, &pt, &opts, Parallelism::Rayon, &mut |_| {}).expect("match");
    let r = m.radius();
    let tf = m.truth_geodesics.as_ref().unwrap();
    let fields = tf.fields.as_ref().unwrap();
    let diam = tf.diameter;
    let (gs, gt) = (&m.source_geodesics, &m.target_geodesics);
    let truth: Vec<usize> = m
        .source_sample
        .bases
        .iter()
        .map(|v| {
            (0..fields.len())
                .min_by(|&x, &y| fields[x][v.idx()].total_cmp(&fields[y][v.idx()]))
                .unwrap()
        })
        .collect();
    let dgrd = |t: &[usize]| {
        t.iter()
            .zip(&m.source_sample.bases)
            .map(|(&b, v)| fields[b][v.idx()] as f64 / diam / r)
            .sum::<f64>()
            / t.len() as f64
    };
    let diso = |t: &[usize]| {
        let p: Vec<(usize, usize)> = t.iter().copied().enumerate().collect();
        total_distortion(gs, gt, &p) / r
    };
    let frames = |pm: &PreparedMesh, bases: &[isocorr::mesh::VertexId]| {
        let (n, _) = isocorr::geometry::oriented_vertex_normals(&pm.mesh);
        isocorr::hypotheses::BaseFrames {
            points: bases.iter().map(|b| pm.mesh.positions[b.idx()]).collect(),
            normals: bases.iter().map(|b| n[b.idx()]).collect(),
        }
    };
    let (sf, tfr) = (
        frames(&ps, &m.source_sample.bases),
        frames(&pt, &m.target_sample.bases),
    );
    let tris = isocorr::hypotheses::base_triangles(&m.source_sample.neighbourhoods);
    let hand =
        |t: &[usize]| isocorr::hypotheses::handedness(&tris, &sf, &tfr, t).unwrap_or(f64::NAN);
    let chosen: Vec<usize> = m.em.many_to_one.pairs.iter().map(|q| q.1.idx()).collect();
    println!("N {} / {}, r {r:.4}", gs.n, gt.n);
    println!(
        "part swap: {}",
        serde_json::to_string(&m.confidence.part_swap).unwrap()
    );
    println!("EM {:.1} ms", m.timings.em);
    println!(
        "truth map:  D_iso {:.4} r  D_grd {:.3} r hand {:.3}",
        diso(&truth),
        dgrd(&truth),
        hand(&truth)
    );
    println!(
        "chosen:     D_iso {:.4} r  D_grd {:.3} r hand {:.3} (#{})",
        diso(&chosen),
        dgrd(&chosen),
        hand(&chosen),
        m.confidence.chosen
    );
    let em = run_steered(
        gs,
        gt,
        &m.source_sample.neighbourhoods,
        &m.target_sample.neighbourhoods,
        EmStart::Map(&truth),
        &[],
        &opts.em,
        Parallelism::Sequential,
    )
    .unwrap();
    let t2: Vec<usize> = em.many_to_one.pairs.iter().map(|q| q.1.idx()).collect();
    println!(
        "EM(truth):  D_iso {:.4} r  D_grd {:.3} r hand {:.3}",
        diso(&t2),
        dgrd(&t2),
        hand(&t2)
    );
    let solver = pt.solver(opts.geodesic);
    let refined = |start: Vec<isocorr::mesh::VertexId>| {
        let input = isocorr::refine::RefineInput {
            solver: &solver,
            target_bases: &m.target_sample.bases,
            target_geodesics: tf,
            source_geodesics: gs,
            start: &start,
            radius: r,
        };
        let rm = isocorr::refine::refine(input, &Default::default(), Parallelism::Rayon);
        let h = &rm.d_iso_history;
        (h[0] / r, h[h.len() - 1] / r)
    };
    let at = |t: &[usize]| {
        t.iter()
            .map(|&b| m.target_sample.bases[b])
            .collect::<Vec<_>>()
    };
    println!("refined D_iso (start -> end) / r: chosen {:?}  EM(truth) {:?}  truth-bases {:?}  true vertices {:?}",
        refined(at(&chosen)), refined(at(&t2)), refined(at(&truth)), refined(m.source_sample.bases.clone()));
    if std::env::var("ALL").is_ok() {
        let sp = Default::default();
        let (es, et) = (
            isocorr::spectral::embed(gs, &sp).unwrap(),
            isocorr::spectral::embed(gt, &sp).unwrap(),
        );
        let steering = isocorr::hypotheses::Steering::default();
        let p = isocorr::hypotheses::Problem {
            gs,
            gt,
            source_nbhd: &m.source_sample.neighbourhoods,
            target_nbhd: &m.target_sample.neighbourhoods,
            es: &es,
            et: &et,
            source_frames: &sf,
            target_frames: &tfr,
            radius: r,
            steering: &steering,
        };
        let so = isocorr::hypotheses::swap::SwapOptions {
            centre_pairs: std::env::var("PAIRS").map_or(8, |v| v.parse().unwrap()),
            ..Default::default()
        };
        let best = (0..5)
            .map(|_| {
                let t = std::time::Instant::now();
                let _ = isocorr::hypotheses::swap::part_swap(
                    &p,
                    &m.em,
                    m.hypotheses[m.confidence.chosen].D_iso,
                    &opts.em,
                    &so,
                    None,
                    Parallelism::Sequential,
                )
                .unwrap();
                t.elapsed().as_secs_f64() * 1e3
            })
            .fold(f64::INFINITY, f64::min);
        println!("part_swap without the judge, one thread: best of 5 {best:.2} ms");
        let cands = isocorr::hypotheses::swap::exchange_candidates(&p, &chosen, &so);
        println!("{} candidates", cands.len());
        for c in &cands {
            let e = run_steered(
                gs,
                gt,
                &m.source_sample.neighbourhoods,
                &m.target_sample.neighbourhoods,
                EmStart::Map(&c.start),
                &[],
                &opts.em,
                Parallelism::Sequential,
            )
            .unwrap();
            let t3: Vec<usize> = e.many_to_one.pairs.iter().map(|q| q.1.idx()).collect();
            println!(
                "c {:?} rho {} |U| {:3} raw {:.4} D_grd {:.3} EM {:.4} hand {:.3} D_grd {:.3}{}",
                c.centres,
                c.radius_r,
                c.moved,
                c.d_iso / r,
                dgrd(&c.start),
                diso(&t3),
                hand(&t3),
                dgrd(&t3),
                if t3 == chosen { " =chosen" } else { "" }
            );
        }
    }
    let wrong: Vec<usize> = (0..chosen.len())
        .filter(|&s| fields[chosen[s]][m.source_sample.bases[s].idx()] as f64 / diam > 3.0 * r)
        .collect();
    println!("chosen wrong (> 3 r) at bases {wrong:?}");
    let mut idx: Vec<usize> = (0..m.hypotheses.len()).collect();
    idx.sort_by(|&x, &y| m.hypotheses[x].D_iso.total_cmp(&m.hypotheses[y].D_iso));
    for &i in idx.iter().take(12) {
        let h = &m.hypotheses[i];
        let t: Vec<usize> = h.em.many_to_one.pairs.iter().map(|q| q.1.idx()).collect();
        println!(
            "  #{i:3} D_iso {:.4} r  hand {:.3}  D_grd {:.3} r",
            h.D_iso / r,
            h.handedness.unwrap_or(f64::NAN),
            dgrd(&t)
        );
    }
}
