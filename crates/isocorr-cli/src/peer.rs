//! Dense maps in `isocorr eval`: scoring another method's maps (a *peer*,
//! e.g. pyFM written by `peers/pyfm/run.sh`) with the same measures as
//! ours, and their rows in summary.csv, summary.md and princeton.png.
//!
//! `--peer NAME=DIR` reads `DIR/<pair>/dense.csv` (`source_vertex,
//! target_vertex`, one line per source vertex in source order) and,
//! optionally, `DIR/<pair>/peer.json` (its `seconds`) for every manifest
//! pair with ground truth. Every table here takes a list of
//! [`DenseRows`], one per method, so isocorr's own dense maps slot in
//! beside the peers'.

use isocorr::eval::{
    dense_measures, read_dense_map, DenseMeasureOptions, DenseMeasures, DenseTruth, GroundTruth,
};
use isocorr::geodesic::{first_connected_vertex, two_sweep_diameter_with, GeodesicSolver, Method};
use isocorr::geometry::{surface_area, Adjacency};
use isocorr::mesh::TriMesh;
use isocorr::Parallelism;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A `--peer NAME=DIR` argument.
#[derive(Debug, Clone)]
pub struct PeerArg {
    /// The method's name in the tables (`pyfm`).
    pub name: String,
    /// Its output folder: `DIR/<pair>/dense.csv`.
    pub dir: PathBuf,
}

/// Parse `NAME=DIR` (clap value parser).
pub fn parse_peer(s: &str) -> Result<PeerArg, String> {
    let (name, dir) = s
        .split_once('=')
        .ok_or_else(|| format!("expected NAME=DIR (e.g. pyfm=/work/peer-out/pyfm), got {s:?}"))?;
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
    {
        return Err(format!(
            "peer name {name:?} may hold only letters, digits, '-', '_' and '.'"
        ));
    }
    if name == "isocorr" {
        return Err("the peer name 'isocorr' is taken by isocorr's own rows".into());
    }
    if dir.is_empty() {
        return Err(format!("no folder after '{name}='"));
    }
    Ok(PeerArg {
        name: name.to_string(),
        dir: PathBuf::from(dir),
    })
}

/// The meshes and truth of one manifest pair, as `eval` loads them.
pub struct LoadedPair {
    pub source: TriMesh,
    pub target: TriMesh,
    pub truth: GroundTruth,
}

/// One manifest pair with ground truth, for scoring dense maps on it.
pub struct PairSpec<'a> {
    pub name: &'a str,
    pub group: &'a str,
    /// Loads the meshes and truth (or says why not).
    pub load: Box<dyn Fn() -> Result<LoadedPair, String> + Sync + 'a>,
    /// The pair's isocorr result file, whose target diameter and r give
    /// D_grd its units (the same as the sparse maps').
    pub result_file: PathBuf,
    /// The row's `radius`, for when that file is missing.
    pub radius: Option<f64>,
}

/// A dense map's score on one pair.
#[derive(Debug, Clone)]
pub struct DenseScore {
    pub measures: DenseMeasures,
    /// The method's own time for the pair, when it says.
    pub seconds: Option<f64>,
}

/// One pair's row of one method.
#[derive(Debug, Clone)]
pub struct DensePair {
    pub name: String,
    pub group: String,
    pub result: Result<DenseScore, String>,
}

/// One method's dense maps on the manifest's pairs with ground truth.
#[derive(Debug, Clone)]
pub struct DenseRows {
    pub method: String,
    pub pairs: Vec<DensePair>,
}

/// Target diameter and r of a pair: from its isocorr result file when it
/// is there, else the two-sweep estimate under `method` and the row's r
/// (default 0.07).
fn units(spec: &PairSpec, target: &TriMesh, adj: &Adjacency, method: Method) -> (f64, f64) {
    let from_file = std::fs::read(&spec.result_file)
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .and_then(|v| Some((v["target"]["diameter"].as_f64()?, v["radius"].as_f64()?)));
    from_file.unwrap_or_else(|| {
        let solver = GeodesicSolver::new(method, target, adj);
        let d = first_connected_vertex(adj)
            .map(|s| two_sweep_diameter_with(&solver, s).2)
            .unwrap_or(1.0);
        (d, spec.radius.unwrap_or(0.07))
    })
}

fn peer_seconds(file: &Path) -> Option<f64> {
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(file).ok()?).ok()?;
    v["seconds"].as_f64()
}

/// Score every peer's dense map on every pair: meshes loaded once per
/// pair, errors under `truth_method` on the target (the run's truth
/// solver), D_grd in units of the method's (`method`) target diameter.
pub fn score_peers(
    peers: &[PeerArg],
    pairs: &[PairSpec],
    method: Method,
    truth_method: Method,
) -> Vec<DenseRows> {
    let mut rows: Vec<DenseRows> = peers
        .iter()
        .map(|p| DenseRows {
            method: p.name.clone(),
            pairs: Vec::new(),
        })
        .collect();
    for spec in pairs {
        let loaded = (spec.load)();
        let prepared = loaded.map(|l| {
            let adj = Adjacency::from_mesh(&l.target);
            let area = surface_area(&l.target);
            let (diameter, radius) = units(spec, &l.target, &adj, method);
            (l, adj, area, diameter, radius)
        });
        for (peer, out) in peers.iter().zip(&mut rows) {
            let result = match &prepared {
                Err(e) => Err(e.clone()),
                Ok((l, adj, area, diameter, radius)) => {
                    let solver = GeodesicSolver::new(truth_method, &l.target, adj);
                    let dir = peer.dir.join(spec.name);
                    score_one(
                        &dir,
                        l,
                        &DenseTruth {
                            target: &l.target,
                            solver: &solver,
                            truth: &l.truth,
                            target_area: *area,
                            target_diameter: *diameter,
                            radius: *radius,
                        },
                    )
                }
            };
            out.pairs.push(DensePair {
                name: spec.name.to_string(),
                group: spec.group.to_string(),
                result: result.map_err(|e| format!("peer {}: {e}", peer.name)),
            });
        }
    }
    rows
}

fn score_one(dir: &Path, l: &LoadedPair, on: &DenseTruth) -> Result<DenseScore, String> {
    let file = dir.join("dense.csv");
    let map = read_dense_map(&file, l.source.n_vertices(), l.target.n_vertices())
        .map_err(|e| e.to_string())?;
    let measures = dense_measures(
        &map,
        &l.source,
        on,
        &DenseMeasureOptions::default(),
        Parallelism::Rayon,
    )
    .map_err(|e| format!("{}: {e}", file.display()))?
    .ok_or_else(|| {
        format!(
            "{}: no source vertex has a known true target",
            file.display()
        )
    })?;
    Ok(DenseScore {
        measures,
        seconds: peer_seconds(&dir.join("peer.json")),
    })
}

fn cell(x: Option<f64>) -> String {
    x.map(|v| format!("{v:.6}")).unwrap_or_default()
}

/// summary.csv lines (its columns, `method` last) of every method's dense
/// rows: stage `dense`; the base, distortion, flip and verdict cells are
/// empty (a dense map has none of them).
pub fn csv_rows(s: &mut String, methods: &[DenseRows]) {
    for m in methods {
        for p in &m.pairs {
            let g = p.result.as_ref().ok().map(|r| &r.measures.ground_truth);
            let err = p.result.as_ref().err().map(String::as_str).unwrap_or("");
            let _ = writeln!(
                s,
                "{},{},dense,,,,,{},{},{},{},,,,,,,{},{},{}",
                p.name,
                p.group,
                cell(g.map(|g| g.D_grd_r)),
                cell(g.map(|g| g.d_grd_max_r)),
                cell(g.map(|g| g.princeton_mean)),
                cell(g.map(|g| g.princeton_le_025)),
                p.result
                    .as_ref()
                    .ok()
                    .and_then(|r| r.seconds)
                    .map(|x| format!("{x:.3}"))
                    .unwrap_or_default(),
                err.replace([',', '\n'], ";"),
                m.method,
            );
        }
    }
}

fn median(mut xs: Vec<f64>) -> Option<f64> {
    if xs.is_empty() {
        return None;
    }
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    Some(if n % 2 == 1 {
        xs[n / 2]
    } else {
        0.5 * (xs[n / 2 - 1] + xs[n / 2])
    })
}

/// The summary.md section of the dense maps: per pair and method, the
/// Princeton mean over all vertices, the share ≤ 0.25 and the seconds;
/// medians last. Empty when there are none.
pub fn markdown_section(methods: &[DenseRows]) -> String {
    let mut s = String::new();
    let Some(first) = methods.first() else {
        return s;
    };
    let _ = writeln!(s, "\n## Dense maps, over all vertices\n");
    let _ = writeln!(
        s,
        "Every source vertex with a known true target, its error the geodesic distance on the target \
         (truth solver) from the true to the matched vertex; Princeton = mean error / √area. \
         Peers' maps come from their own runs (`--peer`); seconds are their own timings.\n"
    );
    let mut head = String::from("| pair | group |");
    let mut rule = String::from("|---|---|");
    for m in methods {
        let _ = write!(head, " {0} Princeton | {0} ≤ 0.25 | {0} s |", m.method);
        rule.push_str("---:|---:|---:|");
    }
    let _ = writeln!(s, "{head}\n{rule}");
    let mut sampled = false;
    let mut errors = Vec::new();
    for (k, p) in first.pairs.iter().enumerate() {
        let mut line = format!("| {} | {} |", p.name, p.group);
        for m in methods {
            match m.pairs.get(k).map(|q| &q.result) {
                Some(Ok(r)) => {
                    let g = &r.measures.ground_truth;
                    let mark = if r.measures.far_exact {
                        ""
                    } else {
                        sampled = true;
                        "≈"
                    };
                    let secs = r.seconds.map(|x| format!("{x:.1}")).unwrap_or_default();
                    let _ = write!(
                        line,
                        " {mark}{:.4} | {:.1} % | {secs} |",
                        g.princeton_mean,
                        100.0 * g.princeton_le_025
                    );
                }
                Some(Err(e)) => {
                    errors.push(e.clone());
                    line.push_str(" failed | | |");
                }
                None => line.push_str(" | | |"),
            }
        }
        let _ = writeln!(s, "{line}");
    }
    // medians over the pairs every method scored, so that they compare
    let shared: Vec<&str> = methods
        .first()
        .map(|m| {
            m.pairs
                .iter()
                .filter(|p| p.result.is_ok())
                .map(|p| p.name.as_str())
                .filter(|n| {
                    methods
                        .iter()
                        .all(|o| o.pairs.iter().any(|q| q.name == *n && q.result.is_ok()))
                })
                .collect()
        })
        .unwrap_or_default();
    let mut line = format!(
        "| **median over the {} pairs every method scored** | |",
        shared.len()
    );
    for m in methods {
        let ok: Vec<&DenseScore> = m
            .pairs
            .iter()
            .filter(|p| shared.contains(&p.name.as_str()))
            .filter_map(|p| p.result.as_ref().ok())
            .collect();
        let f = |x: Option<f64>, w: &dyn Fn(f64) -> String| x.map(w).unwrap_or_default();
        let _ = write!(
            line,
            " {} | {} | {} |",
            f(
                median(
                    ok.iter()
                        .map(|r| r.measures.ground_truth.princeton_mean)
                        .collect()
                ),
                &|x| format!("{x:.4}")
            ),
            f(
                median(
                    ok.iter()
                        .map(|r| r.measures.ground_truth.princeton_le_025)
                        .collect()
                ),
                &|x| format!("{:.1} %", 100.0 * x)
            ),
            f(
                median(ok.iter().filter_map(|r| r.seconds).collect()),
                &|x| format!("{x:.1}")
            ),
        );
    }
    let _ = writeln!(s, "{line}");
    // the first method (isocorr's own, when it ran) against each other one
    if let Some((first, others)) = methods.split_first() {
        for o in others {
            let score = |m: &DenseRows, n: &str| {
                m.pairs
                    .iter()
                    .find(|p| p.name == n)
                    .and_then(|p| p.result.as_ref().ok())
                    .map(|r| r.measures.ground_truth.princeton_mean)
            };
            let both: Vec<(f64, f64)> = shared
                .iter()
                .filter_map(|n| Some((score(first, n)?, score(o, n)?)))
                .collect();
            let at_least = both.iter().filter(|(a, b)| a <= b).count();
            let _ = writeln!(
                s,
                "\n{} is at least as good as {} (Princeton mean over all vertices) on {at_least} of {} shared pairs.",
                first.method,
                o.method,
                both.len()
            );
        }
    }
    if sampled {
        let _ = writeln!(
            s,
            "\n≈: more vertices were far (error above 0.25) than were measured exactly; a uniform \
             sample of them stands for the rest in the mean (the ≤ 0.25 share and the curve are exact)."
        );
    }
    for e in errors {
        let _ = writeln!(s, "\n- {e}");
    }
    s
}

/// princeton.png series: per method, the mean cumulative curve over its
/// scored pairs.
pub fn plot_series(methods: &[DenseRows]) -> Vec<isocorr_render::Series> {
    methods
        .iter()
        .filter_map(|m| {
            let curves: Vec<&Vec<(f64, f64)>> = m
                .pairs
                .iter()
                .filter_map(|p| p.result.as_ref().ok())
                .map(|r| &r.measures.ground_truth.princeton_curve)
                .collect();
            let first = curves.first()?;
            let points = (0..first.len())
                .map(|k| {
                    let mean = curves.iter().map(|c| c[k].1).sum::<f64>() / curves.len() as f64;
                    (first[k].0, mean)
                })
                .collect();
            Some(isocorr_render::Series {
                label: format!("{}: dense, all vertices ({} pairs)", m.method, curves.len()),
                points,
                dashed: false,
            })
        })
        .collect()
}

/// Lines of the run's stdout report for the dense rows.
pub fn stdout_lines(methods: &[DenseRows]) -> String {
    let mut s = String::new();
    for m in methods {
        for p in &m.pairs {
            match &p.result {
                Ok(r) => {
                    let d = &r.measures;
                    let far = if d.far_exact {
                        format!("{} far, all exact", d.far_vertices)
                    } else {
                        format!(
                            "{} far, mean estimated from {} sampled",
                            d.far_vertices, d.far_sampled
                        )
                    };
                    let _ = writeln!(
                        s,
                        "  {:<20} {} dense: Princeton {:.4} (≤0.25: {:.1} %) over {} vertices, {far}{}",
                        p.name,
                        m.method,
                        d.ground_truth.princeton_mean,
                        100.0 * d.ground_truth.princeton_le_025,
                        d.evaluated_vertices,
                        r.seconds
                            .map(|x| format!(", {x:.1} s"))
                            .unwrap_or_default()
                    );
                }
                Err(e) => {
                    let _ = writeln!(s, "  {:<20} {} dense FAILED: {e}", p.name, m.method);
                }
            }
        }
    }
    s
}
