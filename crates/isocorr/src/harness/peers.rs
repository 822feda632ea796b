//! Dense maps in `eval`: scoring another method's maps (a *peer*, e.g.
//! pyFM written by `peers/pyfm/run.sh`) with the same measures as ours,
//! and their rows in summary.csv (summary.md and the plot are the
//! caller's: the CLI's `peer.rs`).
//!
//! `--peer NAME=DIR` reads `DIR/<pair>/dense.csv` (`source_vertex,
//! target_vertex`, one line per source vertex in source order) and,
//! optionally, `DIR/<pair>/peer.json` (its `seconds`) for every manifest
//! pair with ground truth. Every table here takes a list of
//! [`DenseRows`], one per method, so isocorr's own dense maps slot in
//! beside the peers'.

use crate::eval::{
    dense_measures, read_dense_map, DenseMeasureOptions, DenseMeasures, DenseTruth, GroundTruth,
};
use crate::geodesic::{first_connected_vertex, two_sweep_diameter_with, GeodesicSolver, Method};
use crate::geometry::{surface_area, Adjacency};
use crate::mesh::TriMesh;
use crate::Parallelism;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A peer method's output (`--peer NAME=DIR`).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Peer {
    /// The method's name in the tables (`pyfm`).
    pub name: String,
    /// Its output folder: `DIR/<pair>/dense.csv`.
    pub dir: PathBuf,
}

/// Parse `NAME=DIR`.
pub fn parse_peer(s: &str) -> Result<Peer, String> {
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
    Ok(Peer {
        name: name.to_string(),
        dir: PathBuf::from(dir),
    })
}

/// The meshes and truth of one manifest pair, as `eval` loads them.
pub(crate) struct LoadedPair {
    pub source: TriMesh,
    pub target: TriMesh,
    pub truth: GroundTruth,
}

/// One manifest pair with ground truth, for scoring dense maps on it.
pub(crate) struct PairSpec<'a> {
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
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DenseScore {
    /// Its measures over all source vertices with a known true target.
    pub measures: DenseMeasures,
    /// The method's own time for the pair, when it says.
    pub seconds: Option<f64>,
}

/// One pair's row of one method.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DensePair {
    /// The manifest row's name.
    pub name: String,
    /// Its group.
    pub group: String,
    /// The score, or why there is none.
    pub result: Result<DenseScore, String>,
}

/// One method's dense maps on the manifest's pairs with ground truth.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DenseRows {
    /// `isocorr`, or the peer's name.
    pub method: String,
    /// Its pairs, in manifest order.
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
pub(crate) fn score_peers(
    peers: &[Peer],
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
pub(crate) fn csv_rows(s: &mut String, methods: &[DenseRows]) {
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
