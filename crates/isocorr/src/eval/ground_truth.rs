//! Ground truth: which target vertex each source vertex truly corresponds
//! to, and the errors of a map against it.

use crate::geodesic::BaseGeodesics;
use crate::mesh::{BaseMap, VertexId};
use crate::sampling::Sample;
use std::path::{Path, PathBuf};

/// The true target vertex of each source vertex.
#[derive(Debug, Clone, PartialEq)]
pub enum GroundTruth {
    /// Vertex i of the source is vertex i of the target (same vertex order).
    Identity,
    /// `truth[i]` for source vertex i (`None` when the file does not say).
    Table(Vec<Option<VertexId>>),
}

/// A ground-truth file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum GroundTruthError {
    /// Unreadable file.
    #[error("{}: cannot read ground-truth file: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A line is not two vertex indices.
    #[error("{}: line {line}: expected 'source_vertex target_vertex', found {text:?}", path.display())]
    BadLine {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// The line.
        text: String,
    },
    /// An index is beyond its mesh.
    #[error("{}: line {line}: vertex {vertex} is out of range for the {side} mesh ({n} vertices)", path.display())]
    OutOfRange {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// "source" or "target".
        side: &'static str,
        /// The index.
        vertex: u64,
        /// Vertices of that mesh.
        n: usize,
    },
    /// Identity needs every source vertex to exist on the target.
    #[error("identity ground truth needs the same vertex order, but the source has {source_vertices} vertices and the target {target_vertices}")]
    IdentityMismatch {
        /// Source vertices.
        source_vertices: usize,
        /// Target vertices.
        target_vertices: usize,
    },
}

impl GroundTruth {
    /// Read a file of `source_vertex target_vertex` lines (0-based; commas
    /// or whitespace between; `#` comments and a non-numeric header line
    /// are skipped).
    pub fn from_file(
        path: &Path,
        n_source: usize,
        n_target: usize,
    ) -> Result<Self, GroundTruthError> {
        let text = std::fs::read_to_string(path).map_err(|source| GroundTruthError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut table = vec![None; n_source];
        for (i, l) in text.lines().enumerate() {
            let content = l.split('#').next().unwrap_or("").replace(',', " ");
            let toks: Vec<&str> = content.split_whitespace().collect();
            if toks.is_empty() {
                continue;
            }
            let parsed: Option<(u64, u64)> = match toks.as_slice() {
                [a, b, ..] => a.parse().ok().zip(b.parse().ok()),
                _ => None,
            };
            let Some((s, t)) = parsed else {
                if i == 0 {
                    continue; // a header line
                }
                return Err(GroundTruthError::BadLine {
                    path: path.to_path_buf(),
                    line: i + 1,
                    text: l.to_string(),
                });
            };
            for (side, v, n) in [("source", s, n_source), ("target", t, n_target)] {
                if v >= n as u64 {
                    return Err(GroundTruthError::OutOfRange {
                        path: path.to_path_buf(),
                        line: i + 1,
                        side,
                        vertex: v,
                        n,
                    });
                }
            }
            table[s as usize] = Some(VertexId(t as u32));
        }
        Ok(GroundTruth::Table(table))
    }

    /// Check identity ground truth against the vertex counts.
    pub fn check_identity(n_source: usize, n_target: usize) -> Result<Self, GroundTruthError> {
        if n_source > n_target {
            return Err(GroundTruthError::IdentityMismatch {
                source_vertices: n_source,
                target_vertices: n_target,
            });
        }
        Ok(GroundTruth::Identity)
    }

    /// True target of source vertex `v`.
    pub fn target_of(&self, v: VertexId) -> Option<VertexId> {
        match self {
            GroundTruth::Identity => Some(v),
            GroundTruth::Table(t) => t.get(v.idx()).copied().flatten(),
        }
    }
}

/// Largest x of the Princeton curve.
pub const PRINCETON_CURVE_MAX: f64 = 0.25;

/// Errors of a map against the ground truth.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[allow(non_snake_case)]
pub struct GroundTruthMeasures {
    /// Pairs whose source has a known true target.
    pub evaluated_pairs: usize,
    /// D_grd: mean geodesic distance on the target between the matched and
    /// the true target vertex, divided by the target's diameter.
    pub D_grd: f64,
    /// d_grd†: the largest such distance.
    pub d_grd_max: f64,
    /// D_grd / r.
    pub D_grd_r: f64,
    /// d_grd† / r.
    pub d_grd_max_r: f64,
    /// Mean geodesic error divided by sqrt(target surface area) (Kim,
    /// Lipman, Funkhouser 2011).
    pub princeton_mean: f64,
    /// Share of pairs with Princeton error ≤ 0.05.
    #[serde(rename = "princeton_le_0.05")]
    pub princeton_le_005: f64,
    /// … ≤ 0.10.
    #[serde(rename = "princeton_le_0.10")]
    pub princeton_le_010: f64,
    /// … ≤ 0.25.
    #[serde(rename = "princeton_le_0.25")]
    pub princeton_le_025: f64,
    /// Cumulative curve: share of pairs with error ≤ x for x = 0, 0.01, …, 0.25.
    pub princeton_curve: Vec<(f64, f64)>,
}

/// Per-pair ground-truth error of `map`, in the map's order: the geodesic
/// distance on the target (raw, not normalised) from the matched to the
/// true target vertex; `None` where the truth is unknown. Empty when the
/// target fields were not kept.
pub fn pair_errors(
    map: &BaseMap,
    source: &Sample,
    target_geodesics: &BaseGeodesics,
    truth: &GroundTruth,
) -> Vec<Option<f64>> {
    let Some(fields) = target_geodesics.fields.as_ref() else {
        return Vec::new();
    };
    map.pairs
        .iter()
        .map(|&(s, t)| {
            truth
                .target_of(source.vertex(s))
                .map(|tt| fields[t.idx()][tt.idx()] as f64)
        })
        .collect()
}

/// Ground-truth errors of `map`. `target_geodesics` must hold the full
/// fields from the target bases; `radius` is r; `target_area` the target's
/// surface area. `None` when no source base has a known true target.
pub fn ground_truth_measures(
    map: &BaseMap,
    source: &Sample,
    target_geodesics: &BaseGeodesics,
    truth: &GroundTruth,
    radius: f64,
    target_area: f64,
) -> Option<GroundTruthMeasures> {
    let errors: Vec<f64> = pair_errors(map, source, target_geodesics, truth)
        .into_iter()
        .flatten()
        .collect();
    if errors.is_empty() {
        return None;
    }
    let n = errors.len() as f64;
    let diam = target_geodesics.diameter;
    let mean = errors.iter().sum::<f64>() / n;
    let max = errors.iter().copied().fold(0.0, f64::max);
    let scale = target_area.sqrt();
    let share = |x: f64| errors.iter().filter(|&&e| e / scale <= x).count() as f64 / n;
    Some(GroundTruthMeasures {
        evaluated_pairs: errors.len(),
        D_grd: mean / diam,
        d_grd_max: max / diam,
        D_grd_r: mean / diam / radius,
        d_grd_max_r: max / diam / radius,
        princeton_mean: mean / scale,
        princeton_le_005: share(0.05),
        princeton_le_010: share(0.10),
        princeton_le_025: share(0.25),
        princeton_curve: (0..=25)
            .map(|k| (k as f64 / 100.0, share(k as f64 / 100.0)))
            .collect(),
    })
}
