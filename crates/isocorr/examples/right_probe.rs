//! Diagnosis of the choice among EM hypotheses (helper RIGHT, issue 11):
//! every hypothesis with its base D_iso, handedness, distance from the
//! chosen map, and — refined to mesh vertices by `refine::refine` — its
//! refined D_iso, with ground-truth D_grd of both (edge-graph Dijkstra from
//! each source base's true target vertex, / r).
//!
//! ```text
//! cargo run --release -p isocorr --example right_probe -- SOURCE TARGET [GT|identity]
//! ```

use isocorr::distortion::total_distortion;
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::{LoadOptions, VertexId};
use isocorr::pipeline::{match_meshes, MatchOptions, PreparedMesh};
use isocorr::Parallelism;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (a, b, gt_arg) = match args.as_slice() {
        [a, b] => (a, b, "identity".to_string()),
        [a, b, g] => (a, b, g.clone()),
        _ => {
            eprintln!("usage: right_probe SOURCE TARGET [GT|identity]");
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
    let truth_of: Vec<usize> = if gt_arg == "identity" {
        (0..ps.mesh.n_vertices()).collect()
    } else {
        let pairs =
            isocorr::eval::read_vertex_pairs(gt_arg.as_ref(), &ps.mesh, &pt.mesh, "ground-truth")
                .expect("ground truth");
        let mut t = vec![usize::MAX; ps.mesh.n_vertices()];
        for p in pairs {
            t[p.source.idx()] = p.target.idx();
        }
        t
    };
    let opts = MatchOptions {
        refine: None,
        keep_target_fields: true,
        truth_geodesic: isocorr::geodesic::Method::EdgeDijkstra,
        // GEO=fmm: the method's own geodesics by fast marching
        geodesic: if std::env::var("GEO").is_ok_and(|g| g == "fmm") {
            isocorr::geodesic::Method::FastMarching
        } else {
            isocorr::geodesic::Method::EdgeDijkstra
        },
        ..Default::default()
    };
    let m = match_meshes(&ps, &pt, &opts, Parallelism::Rayon, &mut |_| {}).expect("match");
    let r = m.radius();
    let tf = m.truth_geodesics.as_ref().unwrap();
    let diam = tf.diameter;
    let (gs, gt) = (&m.source_geodesics, &m.target_geodesics);
    println!(
        "orientation reports: source {} flipped / {} turned outward / {} components / {} non-orientable; target {} / {} / {} / {}",
        m.orientation[0].flipped.len(),
        m.orientation[0].turned_outward,
        m.orientation[0].components,
        m.orientation[0].non_orientable,
        m.orientation[1].flipped.len(),
        m.orientation[1].turned_outward,
        m.orientation[1].components,
        m.orientation[1].non_orientable,
    );
    // a field from each source base's true target vertex
    let true_vertices: Vec<VertexId> = m
        .source_sample
        .bases
        .iter()
        .map(|v| VertexId(truth_of[v.idx()] as u32))
        .collect();
    let fields =
        isocorr::geodesic::distance_fields(&pt.adjacency, &true_vertices, Parallelism::Rayon);
    let tb = &m.target_sample.bases;
    let dgrd_v = |t: &[VertexId]| {
        t.iter()
            .enumerate()
            .map(|(s, v)| fields[s][v.idx()] / diam / r)
            .sum::<f64>()
            / t.len() as f64
    };
    let at = |t: &[usize]| t.iter().map(|&b| tb[b]).collect::<Vec<_>>();
    let diso = |t: &[usize]| {
        let p: Vec<(usize, usize)> = t.iter().copied().enumerate().collect();
        total_distortion(gs, gt, &p) / r
    };
    let frames = |pm: &PreparedMesh, bases: &[VertexId]| {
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
    // the truth on the bases: each base to the target base nearest its true vertex
    let truth: Vec<usize> = (0..gs.n)
        .map(|s| {
            (0..tb.len())
                .min_by(|&x, &y| fields[s][tb[x].idx()].total_cmp(&fields[s][tb[y].idx()]))
                .unwrap()
        })
        .collect();
    let solver = pt.solver(opts.geodesic);
    let refined = |start: &[VertexId]| {
        let input = isocorr::refine::RefineInput {
            solver: &solver,
            target_bases: tb,
            target_geodesics: tf,
            source_geodesics: gs,
            start,
            radius: r,
        };
        let rm = isocorr::refine::refine(input, &Default::default(), Parallelism::Rayon);
        (rm.d_iso() / r, dgrd_v(&rm.target_vertices))
    };
    let chosen: Vec<usize> = m.em.many_to_one.pairs.iter().map(|q| q.1.idx()).collect();
    println!(
        "N {} / {}, r {r:.4}; chosen #{}; verdict {:?}: {}",
        gs.n, gt.n, m.confidence.chosen, m.confidence.verdict, m.confidence.reason
    );
    let (rt, gtr) = refined(&at(&truth));
    println!(
        "truth bases: D_iso {:.4} hand {:.3} D_grd {:.3} refined D_iso {rt:.4} D_grd {gtr:.3}",
        diso(&truth),
        hand(&truth),
        dgrd_v(&at(&truth))
    );
    let (rv, gv) = refined(&true_vertices);
    println!("true vertices: refined D_iso {rv:.4} D_grd {gv:.3}");
    let em = isocorr::em::run_steered(
        gs,
        gt,
        &m.source_sample.neighbourhoods,
        &m.target_sample.neighbourhoods,
        isocorr::em::EmStart::Map(&truth),
        &[],
        &opts.em,
        Parallelism::Sequential,
    )
    .unwrap();
    let t2: Vec<usize> = em.many_to_one.pairs.iter().map(|q| q.1.idx()).collect();
    let (r2, g2) = refined(&at(&t2));
    println!(
        "EM from truth: D_iso {:.4} hand {:.3} D_grd {:.3} refined D_iso {r2:.4} D_grd {g2:.3}",
        diso(&t2),
        hand(&t2),
        dgrd_v(&at(&t2))
    );
    if std::env::var("BASES").is_ok() {
        for (s, &t) in chosen.iter().enumerate() {
            let e = fields[s][tb[t].idx()] / diam / r;
            let p = ps.mesh.positions[m.source_sample.bases[s].idx()];
            println!(
                "  base {s:2} at ({:6.3} {:6.3} {:6.3}) error {e:.2} r",
                p[0], p[1], p[2]
            );
        }
    }
    {
        // the chosen map with its grossly wrong bases (> 3 r) put at the truth
        let fixed: Vec<usize> = (0..gs.n)
            .map(|s| {
                if fields[s][tb[chosen[s]].idx()] / diam / r > 3.0 {
                    truth[s]
                } else {
                    chosen[s]
                }
            })
            .collect();
        let (rf, gf) = refined(&at(&fixed));
        println!(
            "chosen, gross errors put right: D_iso {:.4} hand {:.3} D_grd {:.3} refined D_iso {rf:.4} D_grd {gf:.3}",
            diso(&fixed),
            hand(&fixed),
            dgrd_v(&at(&fixed))
        );
        let e = isocorr::em::run_steered(
            gs,
            gt,
            &m.source_sample.neighbourhoods,
            &m.target_sample.neighbourhoods,
            isocorr::em::EmStart::Map(&fixed),
            &[],
            &opts.em,
            Parallelism::Sequential,
        )
        .unwrap();
        let t3: Vec<usize> = e.many_to_one.pairs.iter().map(|q| q.1.idx()).collect();
        let (r3, g3) = refined(&at(&t3));
        println!(
            "  then EM: D_iso {:.4} hand {:.3} D_grd {:.3} refined D_iso {r3:.4} D_grd {g3:.3}{}",
            diso(&t3),
            hand(&t3),
            dgrd_v(&at(&t3)),
            if t3 == chosen { " (= chosen)" } else { "" }
        );
    }
    let order = isocorr::hypotheses::ranking(&m.hypotheses, false);
    let mut seen: Vec<Vec<usize>> = Vec::new();
    println!("rank  #   start          D_iso    hand   dist   D_grd | refined D_iso  D_grd");
    for (k, &i) in order.iter().enumerate() {
        let h = &m.hypotheses[i];
        let t: Vec<usize> = h.em.many_to_one.pairs.iter().map(|q| q.1.idx()).collect();
        if seen.contains(&t) {
            continue;
        }
        seen.push(t.clone());
        let dist = isocorr::hypotheses::map_distance(gt, &m.em.many_to_one, &h.em.many_to_one) / r;
        let (rd, rg) = refined(&at(&t));
        println!(
            "{k:3} {i:3}  p{:<3}{:<8} {:.4}  {:.3}  {:5.2}  {:5.3} | {rd:.4}  {rg:.3}{}",
            h.start.pattern,
            h.start.exchange.map_or(String::new(), |e| format!("x{e}")),
            h.D_iso / r,
            h.handedness.unwrap_or(f64::NAN),
            dist,
            dgrd_v(&at(&t)),
            if t == chosen { "  <- chosen" } else { "" }
        );
    }
}
