//! Measurement probe for the vertex-level refinement (issue 11): match each
//! pair of an eval manifest that has ground truth, refine the chosen
//! many-to-one map, and print D_iso, D_grd (multiples of r), Princeton mean
//! and the flip verdict before and after, with the refinement's time.
//!
//! ```text
//! cargo run --release -p isocorr --example refine_probe -- [MANIFEST] [options] [NAME ...]
//!   --schedule jacobi|gauss_seidel   --search R (multiples of r)   --rounds K
//!   --gain G (min relative gain)     --method dijkstra|fmm         --threads T
//! ```
//!
//! NAMEs keep only the pairs whose name contains one of them; the table1
//! group (the same pair at other N) is skipped unless named.

use isocorr::eval::{
    vertex_map_measures, GroundTruth, Landmarks, MapMeasures, VertexMapInput, VertexMapTruth,
};
use isocorr::geodesic::{BaseGeodesics, Method};
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::{LoadOptions, VertexId};
use isocorr::pipeline::{match_meshes, MatchOptions, PreparedMesh};
use isocorr::refine::{refine, RefineInput, RefineOptions, Schedule};
use isocorr::Parallelism;
use std::path::PathBuf;
use std::time::Instant;

fn data_dir() -> String {
    std::env::var("ISOCORR_DATA").unwrap_or_else(|_| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data").to_string()
    })
}

fn path(cell: &str) -> PathBuf {
    PathBuf::from(cell.replace("$ISOCORR_DATA", &data_dir()))
}

struct Row {
    name: String,
    group: String,
    cells: Vec<String>,
}

fn read_manifest(file: &str) -> Vec<Row> {
    let text = std::fs::read_to_string(file).unwrap_or_else(|e| panic!("{file}: {e}"));
    let mut lines = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty());
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let (cn, cg) = (col("name"), col("group"));
    lines
        .map(|l| {
            let cells: Vec<String> = l.split(',').map(str::to_string).collect();
            Row {
                name: cells[cn].clone(),
                group: cells[cg].clone(),
                cells,
            }
        })
        .collect()
}

fn gt_summary(m: &MapMeasures) -> (f64, f64, String) {
    match (&m.ground_truth, &m.flip) {
        (Some(g), f) => (
            g.D_grd_r,
            g.princeton_mean,
            f.as_ref().map_or(
                "-".into(),
                |f| if f.flip { "FLIP".into() } else { "no".into() },
            ),
        ),
        _ => (f64::NAN, f64::NAN, "-".into()),
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    let k = v.len();
    if k % 2 == 1 {
        v[k / 2]
    } else {
        0.5 * (v[k / 2 - 1] + v[k / 2])
    }
}

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut manifest = "manifests/paper.csv".to_string();
    let mut opts = RefineOptions::default();
    let mut method = Method::EdgeDijkstra;
    let mut threads = 0usize;
    let mut names = Vec::new();
    let mut floor = false;
    // widths of a chain of refinements, each started from the last's map
    let mut chain: Vec<f64> = Vec::new();
    // "--variants 1.5|4,2,1": chains of widths compared on each pair
    let mut variants: Vec<Vec<f64>> = Vec::new();
    // "--spectral 30,50": dense maps at these k, read at the source bases
    let mut spectral: Vec<usize> = Vec::new();
    let mut spectral_tol = 1e-8;
    while !args.is_empty() {
        let a = args.remove(0);
        let mut val = || args.remove(0);
        match a.as_str() {
            "--schedule" => {
                opts.schedule = match val().as_str() {
                    "jacobi" => Schedule::Jacobi,
                    _ => Schedule::GaussSeidel,
                }
            }
            "--weighting" => {
                let v = val();
                opts.weighting = match v.as_str() {
                    "uniform" => isocorr::refine::Weighting::Uniform,
                    "relative" => isocorr::refine::Weighting::Relative,
                    w => isocorr::refine::Weighting::Local {
                        width: w.parse().unwrap(),
                    },
                }
            }
            "--search" => opts.search_radius = val().parse().unwrap(),
            "--rounds" => opts.max_rounds = val().parse().unwrap(),
            "--gain" => opts.min_relative_gain = val().parse().unwrap(),
            "--method" => method = val().parse().unwrap(),
            "--threads" => threads = val().parse().unwrap(),
            "--floor" => floor = true,
            "--spectral" => spectral = val().split(',').map(|k| k.parse().unwrap()).collect(),
            "--spectral-tol" => spectral_tol = val().parse().unwrap(),
            "--variants" => {
                variants = val()
                    .split('|')
                    .map(|c| c.split(',').map(|w| w.parse().unwrap()).collect())
                    .collect()
            }
            "--chain" => chain = val().split(',').map(|w| w.parse().unwrap()).collect(),
            s if s.ends_with(".csv") => manifest = s.to_string(),
            s => names.push(s.to_string()),
        }
    }
    if threads > 0 {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build_global()
            .unwrap();
    }
    let rows = read_manifest(&manifest);
    println!(
        "refine options: {opts:?}, method {method}, {} threads",
        rayon::current_num_threads()
    );
    println!(
        "| pair | V_T | N | D_iso before | D_iso after | D_grd before | D_grd after | Princeton before | Princeton after | flip before/after | rounds | moved | fields | refine ms | start fields ms |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let (mut before_all, mut after_all) = (Vec::new(), Vec::new());
    let (mut time_all, mut agree_all) = (Vec::new(), true);
    let header_line = std::fs::read_to_string(&manifest).unwrap();
    let header: Vec<&str> = header_line
        .lines()
        .find(|l| !l.starts_with('#'))
        .unwrap()
        .split(',')
        .collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    for row in rows {
        let gt_cell = &row.cells[col("ground_truth")];
        if gt_cell == "none" {
            continue;
        }
        let named = names.iter().any(|n| row.name.contains(n.as_str()));
        if !names.is_empty() && !named {
            continue;
        }
        if row.group == "table1" && !named {
            continue;
        }
        let load = |c: &str| {
            read_mesh(&path(&row.cells[col(c)]), &LoadOptions::default())
                .unwrap_or_else(|e| panic!("{e}"))
                .mesh
        };
        let (sm, tm) = (load("source"), load("target"));
        let truth = if gt_cell == "identity" {
            GroundTruth::check_identity(&sm, &tm).unwrap()
        } else {
            GroundTruth::from_file(&path(gt_cell), &sm, &tm).unwrap()
        };
        let landmarks = {
            let (p, s) = (&row.cells[col("landmarks")], &row.cells[col("symmetry")]);
            (!p.is_empty() && !s.is_empty())
                .then(|| Landmarks::from_files(&path(p), &path(s), sm.n_vertices()).unwrap())
        };
        let par = Parallelism::Rayon;
        let (ps, pt) = (PreparedMesh::new(sm, par), PreparedMesh::new(tm, par));
        let mopts = MatchOptions {
            keep_target_fields: true,
            geodesic: method,
            ..Default::default()
        };
        let t = Instant::now();
        let m = match_meshes(&ps, &pt, &mopts, par, &mut |_| {}).unwrap();
        let match_ms = t.elapsed().as_secs_f64() * 1e3;
        let before = m.measure(
            &m.em.many_to_one,
            &ps,
            &pt,
            Some(&truth),
            landmarks.as_ref(),
        );
        // The method's fields from the target bases: what the pipeline keeps
        // with `sample_and_measure(.., keep_fields = true, ..)`. With the
        // truth solver equal to the method's, the match kept them already.
        let solver = pt.solver(method);
        let t = Instant::now();
        let method_geodesics = if method == mopts.truth_geodesic {
            m.truth_geodesics.clone().unwrap()
        } else {
            let g = BaseGeodesics::compute_with(&solver, &m.target_sample.bases, 0.0, true, par);
            BaseGeodesics {
                fields: g.fields,
                ..m.target_geodesics.clone()
            }
        };
        let start_fields_ms = t.elapsed().as_secs_f64() * 1e3;
        let start: Vec<VertexId> =
            m.em.many_to_one
                .pairs
                .iter()
                .map(|&(_, t)| m.target_sample.vertex(t))
                .collect();
        let input = RefineInput {
            solver: &solver,
            target_bases: &m.target_sample.bases,
            target_geodesics: &method_geodesics,
            source_geodesics: &m.source_geodesics,
            start: &start,
            radius: m.radius(),
        };
        let mut refined = refine(input, &opts, par);
        for &width in &chain {
            let o = RefineOptions {
                weighting: isocorr::refine::Weighting::Local { width },
                ..opts.clone()
            };
            let prev = refined.target_vertices.clone();
            let next = refine(
                RefineInput {
                    start: &prev,
                    ..input
                },
                &o,
                par,
            );
            refined = isocorr::refine::RefinedMap {
                time_ms: refined.time_ms + next.time_ms,
                fields_computed: refined.fields_computed + next.fields_computed,
                rounds: refined.rounds + next.rounds,
                moved: next
                    .target_vertices
                    .iter()
                    .zip(&start)
                    .filter(|(a, b)| a != b)
                    .count(),
                ..next
            };
        }
        let truth_solver = pt.solver(mopts.truth_geodesic);
        let vt = VertexMapTruth {
            truth: &truth,
            target_bases: &m.target_sample.bases,
            truth_geodesics: m.truth_geodesics.as_ref().unwrap(),
            truth_solver: &truth_solver,
            target_area: pt.area,
            landmarks: landmarks.as_ref().map(|l| (&ps.adjacency, l)),
        };
        let measure = |points: &[VertexId], distances: &[f64]| {
            vertex_map_measures(
                &VertexMapInput {
                    source_sample: &m.source_sample,
                    source_geodesics: &m.source_geodesics,
                    target_vertices: points,
                    target_distances: distances,
                    radius: m.radius(),
                },
                Some(&vt),
                par,
            )
        };
        let after = measure(&refined.target_vertices, &refined.target_distances);
        // the vertex-map measures of the unmoved start are the base map's
        let start_distances = isocorr::refine::map_distances(
            &solver,
            &m.target_sample.bases,
            &m.target_geodesics,
            &start,
            par,
        );
        let agree = measure(&start, &start_distances) == before;
        if std::env::var_os("PROBE_DIAG").is_some() {
            // where D_iso puts the truth: the true vertex of each source base
            let true_points: Option<Vec<VertexId>> = m
                .source_sample
                .bases
                .iter()
                .map(|&v| truth.target_of(v))
                .collect();
            if let Some(tp) = true_points {
                let td = isocorr::refine::map_distances(
                    &solver,
                    &m.target_sample.bases,
                    &m.target_geodesics,
                    &tp,
                    par,
                );
                let tm = measure(&tp, &td);
                let sigma = (ps.area / pt.area).sqrt() * m.target_geodesics.diameter
                    / m.source_geodesics.diameter;
                let scaled: Vec<f64> = td.iter().map(|d| d * sigma).collect();
                let truth_area_scaled =
                    isocorr::refine::map_d_iso(&m.source_geodesics, &scaled) / m.radius();
                let sd: Vec<f64> = refined.target_distances.iter().map(|d| d * sigma).collect();
                let refined_area_scaled =
                    isocorr::refine::map_d_iso(&m.source_geodesics, &sd) / m.radius();
                println!("    diag area scale sigma {sigma:.4}: truth D_iso {truth_area_scaled:.3} r, refined {refined_area_scaled:.3} r");
                let err = |pts: &[VertexId]| -> Vec<f64> {
                    let f = isocorr::geodesic::distance_fields_with(&truth_solver, pts, par);
                    f.iter()
                        .zip(&tp)
                        .map(|(f, t)| f[t.idx()] / m.target_geodesics.diameter / m.radius())
                        .collect()
                };
                let (eb, ea) = (err(&start), err(&refined.target_vertices));
                let q = |mut v: Vec<f64>, p: f64| {
                    v.sort_by(f64::total_cmp);
                    v[((v.len() - 1) as f64 * p) as usize]
                };
                println!(
                    "    diag {}: truth map D_iso {:.3} r; diam S/T {:.4}; err quantiles 50/75/90 before {:.2}/{:.2}/{:.2} after {:.2}/{:.2}/{:.2}",
                    row.name,
                    tm.D_iso_r,
                    m.source_geodesics.diameter / m.target_geodesics.diameter,
                    q(eb.clone(), 0.5), q(eb.clone(), 0.75), q(eb, 0.9),
                    q(ea.clone(), 0.5), q(ea.clone(), 0.75), q(ea, 0.9),
                );
            }
        }
        if floor {
            let true_points: Option<Vec<VertexId>> = m
                .source_sample
                .bases
                .iter()
                .map(|&v| truth.target_of(v))
                .collect();
            if let Some(tp) = true_points {
                let diam = m.target_geodesics.diameter;
                let truth_fields = isocorr::geodesic::distance_fields_with(&truth_solver, &tp, par);
                let err_r = |pts: &[VertexId]| -> f64 {
                    pts.iter()
                        .zip(&truth_fields)
                        .map(|(v, f)| f[v.idx()] / diam / m.radius())
                        .sum::<f64>()
                        / pts.len() as f64
                };
                let method_fields = isocorr::geodesic::distance_fields_with(&solver, &tp, par);
                let sigma = (ps.area / pt.area).sqrt() * diam / m.source_geodesics.diameter;
                let mut line = format!("    floor {}:", row.name);
                let q = |v: &[VertexId], p: f64| -> f64 {
                    let mut e: Vec<f64> = v
                        .iter()
                        .zip(&truth_fields)
                        .map(|(v, f)| f[v.idx()] / diam / m.radius())
                        .collect();
                    e.sort_by(f64::total_cmp);
                    e[((e.len() - 1) as f64 * p) as usize]
                };
                // least-squares scale of the true map's target distances
                let fit = {
                    let n = tp.len();
                    let (mut sgt, mut tt) = (0.0, 0.0);
                    for (i, ti) in tp.iter().enumerate() {
                        for (j, fj) in method_fields.iter().enumerate().take(n) {
                            let gt_ = fj[ti.idx()] / diam;
                            sgt += m.source_geodesics.get(i, j) * gt_;
                            tt += gt_ * gt_;
                        }
                    }
                    sgt / tt
                };
                line += &format!(" [sigma {sigma:.4} fit {fit:.4}]");
                // (name, fields, Gaussian width in r, scale of target distances, power)
                type Variant<'f> = (&'static str, &'f Vec<Vec<f64>>, Option<f64>, f64, f64);
                let variants: Vec<Variant> = vec![
                    ("edge/uni", &method_fields, None, 1.0, 1.0),
                    ("edge/uni/area", &method_fields, None, sigma, 1.0),
                    ("edge/uni/fit", &method_fields, None, fit, 1.0),
                    ("edge/w3", &method_fields, Some(3.0), 1.0, 1.0),
                    ("edge/w3/fit", &method_fields, Some(3.0), fit, 1.0),
                    ("edge/w1", &method_fields, Some(1.0), 1.0, 1.0),
                    ("edge/w1/fit", &method_fields, Some(1.0), fit, 1.0),
                    ("edge/w1.5/fit", &method_fields, Some(1.5), fit, 1.0),
                ];
                for (name, fields, width, scale, power) in variants {
                    let pts = floor_map(
                        &solver,
                        &tp,
                        fields,
                        &m.source_geodesics,
                        diam / scale,
                        m.radius(),
                        width,
                        power,
                    );
                    line += &format!(
                        " {name} {:.3} ({:.2}/{:.2})",
                        err_r(&pts),
                        q(&pts, 0.5),
                        q(&pts, 0.9)
                    );
                }
                // the objective's fixpoint near the truth: refine started there
                for (wname, w) in [
                    ("w1.5", isocorr::refine::Weighting::Local { width: 1.5 }),
                    ("w1", isocorr::refine::Weighting::Local { width: 1.0 }),
                ] {
                    let o = RefineOptions {
                        weighting: w,
                        ..opts.clone()
                    };
                    let from_truth = refine(
                        RefineInput {
                            start: &tp,
                            ..input
                        },
                        &o,
                        par,
                    );
                    line += &format!(
                        " | refine-from-truth {wname} {:.3} ({} rounds)",
                        err_r(&from_truth.target_vertices),
                        from_truth.rounds
                    );
                }
                println!("{line}");
            }
        }
        if !spectral.is_empty() {
            let tp: Vec<VertexId> = m
                .source_sample
                .bases
                .iter()
                .map(|&v| truth.target_of(v).unwrap())
                .collect();
            let diam = m.target_geodesics.diameter;
            let truth_fields = isocorr::geodesic::distance_fields_with(&truth_solver, &tp, par);
            let err_r = |pts: &[VertexId]| -> f64 {
                pts.iter()
                    .zip(&truth_fields)
                    .map(|(v, f)| f[v.idx()] / diam / m.radius())
                    .sum::<f64>()
                    / pts.len() as f64
            };
            let mut line = format!(
                "    spectral {}: refined {:.3}",
                row.name,
                err_r(&refined.target_vertices)
            );
            let seeds: Vec<(VertexId, VertexId)> = m
                .source_sample
                .bases
                .iter()
                .copied()
                .zip(refined.target_vertices.iter().copied())
                .collect();
            for &k in &spectral {
                let mut d = isocorr::dense::DenseOptions {
                    k_final: k,
                    k_init: 20.min(k),
                    ..Default::default()
                };
                d.eigen.tolerance = spectral_tol;
                let t = Instant::now();
                let dm = isocorr::dense::dense_map(&ps.mesh, &pt.mesh, &seeds, &d, par).unwrap();
                let total = t.elapsed().as_secs_f64() * 1e3;
                let at: Vec<VertexId> = m
                    .source_sample
                    .bases
                    .iter()
                    .map(|&v| dm.target_of[v.idx()])
                    .collect();
                let tm = dm.timings_ms;
                line += &format!(
                    " | k{k} {:.3} ({total:.0} ms: eigen {:.0}, zoomout {:.0}, nearest {:.0})",
                    err_r(&at),
                    tm.eigen,
                    tm.zoomout,
                    tm.nearest
                );
                // what refine::adopt costs on top of the dense map
                let t = Instant::now();
                let adopted = isocorr::refine::adopt(input, &at, &opts, par);
                line += &format!(
                    " adopt {:.0} ms ({})",
                    t.elapsed().as_secs_f64() * 1e3,
                    match &adopted {
                        Some(a) => format!("adopted after {} polish moves", a.rounds),
                        None => "kept".to_string(),
                    }
                );
                // a distortion polish of the spectral map at the bases
                for width in [1.0, 1.5] {
                    let o = RefineOptions {
                        weighting: isocorr::refine::Weighting::Local { width },
                        ..opts.clone()
                    };
                    let r = refine(
                        RefineInput {
                            start: &at,
                            ..input
                        },
                        &o,
                        par,
                    );
                    line += &format!(
                        " polish w{width} {:.3} ({:.0} ms; D_iso spectral {:.3} r, EM {:.3} r, refined {:.3} r)",
                        err_r(&r.target_vertices),
                        r.time_ms,
                        r.d_iso_history[0] / m.radius(),
                        refined.d_iso_history[0] / m.radius(),
                        refined.d_iso() / m.radius(),
                    );
                }
            }
            println!("{line}");
        }
        if !variants.is_empty() {
            let tp: Vec<VertexId> = m
                .source_sample
                .bases
                .iter()
                .map(|&v| truth.target_of(v).unwrap())
                .collect();
            let diam = m.target_geodesics.diameter;
            let truth_fields = isocorr::geodesic::distance_fields_with(&truth_solver, &tp, par);
            let err_r = |pts: &[VertexId]| -> f64 {
                pts.iter()
                    .zip(&truth_fields)
                    .map(|(v, f)| f[v.idx()] / diam / m.radius())
                    .sum::<f64>()
                    / pts.len() as f64
            };
            let mut line = format!("    variants {}: start {:.3}", row.name, err_r(&start));
            for chain in &variants {
                let mut pts = start.clone();
                let mut ms = 0.0;
                let mut d_iso = 0.0;
                for &width in chain {
                    let o = RefineOptions {
                        weighting: if width > 0.0 {
                            isocorr::refine::Weighting::Local { width }
                        } else {
                            isocorr::refine::Weighting::Uniform
                        },
                        ..opts.clone()
                    };
                    let r = refine(
                        RefineInput {
                            start: &pts,
                            ..input
                        },
                        &o,
                        par,
                    );
                    ms += r.time_ms;
                    d_iso = r.d_iso() / m.radius();
                    pts = r.target_vertices;
                }
                line += &format!(
                    " | {chain:?} {:.3} (D_iso {d_iso:.3}, {ms:.0} ms)",
                    err_r(&pts)
                );
            }
            println!("{line}");
        }
        agree_all &= agree;
        let (gb, pb, fb) = gt_summary(&before);
        let (ga, pa, fa) = gt_summary(&after);
        println!(
            "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.4} | {:.4} | {fb}/{fa} | {} | {} | {} | {:.0} | {:.0} |{}",
            row.name,
            pt.mesh.n_vertices(),
            start.len(),
            before.D_iso_r,
            after.D_iso_r,
            gb,
            ga,
            pb,
            pa,
            refined.rounds,
            refined.moved,
            refined.fields_computed,
            refined.time_ms,
            start_fields_ms,
            if agree { "" } else { " MEASURES DISAGREE" }
        );
        let _ = match_ms;
        before_all.push(gb);
        after_all.push(ga);
        time_all.push(refined.time_ms);
    }
    println!(
        "\n{} pairs: median D_grd before {:.3} r, after {:.3} r; median refine time {:.0} ms; base/vertex measures agree: {agree_all}",
        before_all.len(),
        median(before_all),
        median(after_all),
        median(time_all)
    );
}

/// The objective's floor: each base's best vertex within `ball` r of its
/// true point, scored against the TRUE points of all other bases (fields
/// from them, `fields[j]`, raw; normalised by `diam`). `width`: Gaussian
/// weights in multiples of r (`None`: uniform).
#[allow(clippy::too_many_arguments)]
fn floor_map(
    solver: &isocorr::geodesic::GeodesicSolver,
    tp: &[VertexId],
    fields: &[Vec<f64>],
    gs: &BaseGeodesics,
    diam: f64,
    radius: f64,
    width: Option<f64>,
    power: f64,
) -> Vec<VertexId> {
    let ball = 1.0;
    let n = tp.len();
    let adj = solver.adjacency();
    let mut ws = isocorr::geodesic::DijkstraWorkspace::new(solver.n_vertices());
    (0..n)
        .map(|i| {
            let row = gs.row(i);
            let w = |j: usize| match width {
                None => 1.0,
                Some(s) => {
                    let s = s * radius;
                    (-(row[j] * row[j]) / (2.0 * s * s)).exp()
                }
            };
            let score = |v: u32| -> f64 {
                (0..n)
                    .filter(|&j| j != i)
                    .map(|j| w(j) * (row[j] - fields[j][v as usize] / diam).abs().powf(power))
                    .sum()
            };
            let cand = ws.ball(adj, tp[i].0, ball * radius * diam);
            let mut best = (score(tp[i].0), tp[i].0);
            for (v, _) in cand {
                let c = score(v);
                if c < best.0 {
                    best = (c, v);
                }
            }
            VertexId(best.1)
        })
        .collect()
}
