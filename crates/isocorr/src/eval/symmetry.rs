//! Symmetric-flip detection from landmarks and their left/right symmetry
//! (TOSCA/SCAPE-style `.pid` and `.sym.info` files).
//!
//! Each landmark is carried through the map by its nearest mapped source
//! base (geodesically); the map is called flipped when most asymmetric
//! landmarks land nearer the true position of their mirror partner than
//! their own.

use crate::geodesic::dijkstra::multi_source;
use crate::geodesic::BaseGeodesics;
use crate::geometry::Adjacency;
use crate::mesh::{BaseMap, VertexId};
use crate::sampling::Sample;
use std::path::{Path, PathBuf};

use super::GroundTruth;

/// Landmark vertices on the source and their symmetry.
#[derive(Debug, Clone, PartialEq)]
pub struct Landmarks {
    /// Source vertex of each landmark.
    pub vertices: Vec<VertexId>,
    /// `mirror[k]`: the landmark symmetric to landmark k (k itself when
    /// self-symmetric).
    pub mirror: Vec<usize>,
}

/// A landmark or symmetry file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum LandmarkError {
    /// Unreadable file.
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A line is not what the format needs.
    #[error("{}: line {line}: {message}", path.display())]
    Bad {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

impl Landmarks {
    /// Read a `.pid` file (first column: 0-based vertex id) and a
    /// `.sym.info` file (lines `i j`: landmarks i and j are mirror images,
    /// 0-based line indices into the `.pid`; lines `k`: self-symmetric).
    pub fn from_files(pid: &Path, sym: &Path, n_vertices: usize) -> Result<Self, LandmarkError> {
        let read = |p: &Path| {
            std::fs::read_to_string(p).map_err(|source| LandmarkError::Io {
                path: p.to_path_buf(),
                source,
            })
        };
        let bad = |p: &Path, line: usize, message: String| LandmarkError::Bad {
            path: p.to_path_buf(),
            line,
            message,
        };
        let mut vertices = Vec::new();
        for (i, l) in read(pid)?.lines().enumerate() {
            let Some(tok) = l.split_whitespace().next() else {
                continue;
            };
            let v: f64 = tok.parse().map_err(|_| {
                bad(
                    pid,
                    i + 1,
                    format!("expected a vertex index, found {tok:?}"),
                )
            })?;
            if v < 0.0 || v.fract() != 0.0 || v as usize >= n_vertices {
                return Err(bad(
                    pid,
                    i + 1,
                    format!("vertex {v} is not a vertex of a {n_vertices}-vertex mesh"),
                ));
            }
            vertices.push(VertexId(v as u32));
        }
        let n = vertices.len();
        let mut mirror: Vec<usize> = (0..n).collect();
        for (i, l) in read(sym)?.lines().enumerate() {
            let toks: Vec<usize> = l
                .split_whitespace()
                .map(|t| t.parse::<usize>())
                .collect::<Result<_, _>>()
                .map_err(|_| {
                    bad(
                        sym,
                        i + 1,
                        format!("expected landmark indices, found {l:?}"),
                    )
                })?;
            if toks.iter().any(|&k| k >= n) {
                return Err(bad(
                    sym,
                    i + 1,
                    format!("landmark index out of range (there are {n})"),
                ));
            }
            if let [a, b] = toks[..] {
                mirror[a] = b;
                mirror[b] = a;
            }
        }
        Ok(Landmarks { vertices, mirror })
    }
}

/// The flip verdict of one map.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FlipVerdict {
    /// Landmarks with a distinct mirror partner.
    pub landmarks_asym: usize,
    /// How many of them land nearer their mirror's true position.
    pub landmarks_closer_to_mirror: usize,
    /// More than half of them do.
    pub flip: bool,
    /// Mean geodesic distance (normalised by the target diameter) from each
    /// carried landmark to its true position.
    pub landmark_err_mean: f64,
}

/// Check `map` for a symmetric flip. `target_geodesics` must hold the
/// fields from the target bases. `None` when the truth of a landmark (or of
/// its mirror) is unknown, or the map or fields are missing.
pub fn flip_check(
    map: &BaseMap,
    source_adjacency: &Adjacency,
    source: &Sample,
    target_geodesics: &BaseGeodesics,
    truth: &GroundTruth,
    landmarks: &Landmarks,
) -> Option<FlipVerdict> {
    let fields = target_geodesics.fields.as_ref()?;
    if map.is_empty() || landmarks.vertices.is_empty() {
        return None;
    }
    // the mapped source bases (first pair of each) and their Voronoi cells
    let mut mapped: Vec<(u32, usize)> = Vec::new();
    for &(s, t) in &map.pairs {
        if mapped.last().map(|m| m.0) != Some(s.0) {
            mapped.push((s.0, t.idx()));
        }
    }
    let seeds: Vec<u32> = mapped
        .iter()
        .map(|&(s, _)| source.vertex(crate::mesh::BaseId(s)).0)
        .collect();
    let (_, label) = multi_source(source_adjacency, &seeds);
    let true_pos: Vec<VertexId> = landmarks
        .vertices
        .iter()
        .map(|&v| truth.target_of(v))
        .collect::<Option<_>>()?;
    let mut direct = Vec::new();
    let mut asym = 0;
    let mut closer = 0;
    for (k, &v) in landmarks.vertices.iter().enumerate() {
        let cell = label[v.idx()];
        if cell == u32::MAX {
            return None;
        }
        let f = &fields[mapped[cell as usize].1];
        let d_own = f[true_pos[k].idx()] as f64;
        if !d_own.is_finite() {
            return None; // the truth lies in another component: no verdict, never ∞
        }
        direct.push(d_own / target_geodesics.diameter);
        let m = landmarks.mirror[k];
        if m != k {
            asym += 1;
            if (f[true_pos[m].idx()] as f64) + 1e-12 < d_own {
                closer += 1;
            }
        }
    }
    Some(FlipVerdict {
        landmarks_asym: asym,
        landmarks_closer_to_mirror: closer,
        flip: asym > 0 && 2 * closer > asym,
        landmark_err_mean: direct.iter().sum::<f64>() / direct.len() as f64,
    })
}
