//! Ground truth: which target vertex each source vertex truly corresponds
//! to, and the errors of a map against it.

use crate::geodesic::BaseGeodesics;
// the pair type lives with its main user, the steering (a lower layer)
pub use crate::hypotheses::steer::VertexPair;
use crate::mesh::{BaseMap, TriMesh, VertexId};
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
    #[error("{}: cannot read {kind} file: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What file it is ("ground-truth", "init map", "anchors").
        kind: &'static str,
        /// Why.
        source: std::io::Error,
    },
    /// A line is not exactly two vertex indices.
    #[error("{}: line {line}: expected exactly two vertex indices 'source_vertex target_vertex', found {text:?}", path.display())]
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
    /// An index names a vertex no face uses.
    #[error("{}: line {line}: {side} vertex {vertex} is used by no face (an unreferenced vertex, or one in a component dropped by --largest-component), so it has no geodesic distances; remove the line or fix the mesh", path.display())]
    Unreferenced {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// "source" or "target".
        side: &'static str,
        /// The index.
        vertex: u64,
    },
    /// A source vertex is given two targets.
    #[error("{}: line {line}: source vertex {vertex} already has a true target (line {first_line})", path.display())]
    Duplicate {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// The source vertex.
        vertex: usize,
        /// 1-based line of its first pair.
        first_line: usize,
    },
    /// No pair at all.
    #[error("{}: the {kind} file holds no 'source_vertex target_vertex' pair", path.display())]
    Empty {
        /// The file.
        path: PathBuf,
        /// What file it is ("ground-truth", "init map", "anchors").
        kind: &'static str,
    },
    /// Identity names target vertices no face uses.
    #[error("identity ground truth: {count} source vertex/vertices used by faces are used by no face on the target (first: vertex {first}), so they have no geodesic distances there; the meshes do not share their vertex order, or --largest-component dropped different parts")]
    IdentityUnreferenced {
        /// How many.
        count: usize,
        /// The first such vertex.
        first: usize,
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
    /// Read a file of `source_vertex target_vertex` lines with
    /// [`read_vertex_pairs`] (its rules and refusals).
    pub fn from_file(
        path: &Path,
        source: &TriMesh,
        target: &TriMesh,
    ) -> Result<Self, GroundTruthError> {
        let pairs = read_vertex_pairs(path, source, target, "ground-truth")?;
        let mut table = vec![None; source.n_vertices()];
        for p in pairs {
            table[p.source.idx()] = Some(p.target);
        }
        Ok(GroundTruth::Table(table))
    }

    /// Check identity ground truth against the two meshes: every source
    /// vertex a face uses must exist on the target and be used by a face
    /// there too (else its distances would be infinite).
    pub fn check_identity(source: &TriMesh, target: &TriMesh) -> Result<Self, GroundTruthError> {
        let (n_source, n_target) = (source.n_vertices(), target.n_vertices());
        if n_source > n_target {
            return Err(GroundTruthError::IdentityMismatch {
                source_vertices: n_source,
                target_vertices: n_target,
            });
        }
        let used_target = target.referenced();
        let unusable: Vec<usize> = source
            .referenced()
            .iter()
            .zip(&used_target)
            .enumerate()
            .filter(|&(_, (&s, &t))| s && !t)
            .map(|(v, _)| v)
            .collect();
        if let Some(&first) = unusable.first() {
            return Err(GroundTruthError::IdentityUnreferenced {
                count: unusable.len(),
                first,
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

    /// How many of the source vertices that faces use have a known true
    /// target: `(covered, referenced)`.
    pub fn coverage(&self, source: &TriMesh) -> (usize, usize) {
        let used = source.referenced();
        let total = used.iter().filter(|&&u| u).count();
        let covered = used
            .iter()
            .enumerate()
            .filter(|&(v, &u)| u && self.target_of(VertexId(v as u32)).is_some())
            .count();
        (covered, total)
    }
}

/// Read a file of `source_vertex target_vertex` lines, in file order: the
/// one parser of ground-truth, `--init` and `--anchors` files, so that all
/// three take and refuse the same things. `kind` names the file in errors
/// ("ground-truth", "init map", "anchors").
///
/// Indices are 0-based; commas or whitespace between; `#` comments, blank
/// lines and a non-numeric header line are skipped. `source` and `target`
/// are the meshes the indices refer to (as loaded, after any
/// `largest_component`). Refused, with the file and line: a line that is
/// not exactly two vertex indices (a stray third column is more likely a
/// wrong file than a comment), an index beyond its mesh, an index no face
/// uses (its distances would be infinite), a source vertex given twice, and
/// a file without any pair.
pub fn read_vertex_pairs(
    path: &Path,
    source: &TriMesh,
    target: &TriMesh,
    kind: &'static str,
) -> Result<Vec<VertexPair>, GroundTruthError> {
    let text = std::fs::read_to_string(path).map_err(|source| GroundTruthError::Io {
        path: path.to_path_buf(),
        kind,
        source,
    })?;
    let (n_source, n_target) = (source.n_vertices(), target.n_vertices());
    let (used_source, used_target) = (source.referenced(), target.referenced());
    // line of the first pair naming each source vertex (0: none yet)
    let mut first_line = vec![0usize; n_source];
    let mut header_allowed = true;
    let mut pairs = Vec::new();
    for (i, l) in text.lines().enumerate() {
        let line = i + 1;
        let content = l.split('#').next().unwrap_or("").replace(',', " ");
        let toks: Vec<&str> = content.split_whitespace().collect();
        if toks.is_empty() {
            continue;
        }
        let numeric = toks.iter().all(|t| t.parse::<u64>().is_ok());
        if header_allowed && !toks.iter().any(|t| t.parse::<u64>().is_ok()) {
            header_allowed = false;
            continue; // a header line such as `source,target`
        }
        header_allowed = false;
        let (s, t) = match (numeric, toks.as_slice()) {
            (true, [a, b]) => (
                a.parse::<u64>().expect("checked numeric"),
                b.parse::<u64>().expect("checked numeric"),
            ),
            _ => {
                return Err(GroundTruthError::BadLine {
                    path: path.to_path_buf(),
                    line,
                    text: l.to_string(),
                })
            }
        };
        for (side, v, n, used) in [
            ("source", s, n_source, &used_source),
            ("target", t, n_target, &used_target),
        ] {
            if v >= n as u64 {
                return Err(GroundTruthError::OutOfRange {
                    path: path.to_path_buf(),
                    line,
                    side,
                    vertex: v,
                    n,
                });
            }
            if !used[v as usize] {
                return Err(GroundTruthError::Unreferenced {
                    path: path.to_path_buf(),
                    line,
                    side,
                    vertex: v,
                });
            }
        }
        let s = s as usize;
        if first_line[s] != 0 {
            return Err(GroundTruthError::Duplicate {
                path: path.to_path_buf(),
                line,
                vertex: s,
                first_line: first_line[s],
            });
        }
        first_line[s] = line;
        pairs.push(VertexPair {
            line,
            source: VertexId(s as u32),
            target: VertexId(t as u32),
        });
    }
    if pairs.is_empty() {
        return Err(GroundTruthError::Empty {
            path: path.to_path_buf(),
            kind,
        });
    }
    Ok(pairs)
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
/// true target vertex; `None` where the truth is unknown or unreachable
/// from the matched vertex (another component), so that no measure is ever
/// infinite. Empty when the target fields were not kept.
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
                .filter(|e| e.is_finite())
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
    Some(GroundTruthMeasures::from_errors(
        errors.len(),
        (mean, max),
        (diam, radius, scale),
        share,
    ))
}

impl GroundTruthMeasures {
    /// The measures from a map's error statistics, one formula for the base
    /// maps and the dense maps: `mean` and `max` error (raw, in the mesh's
    /// length unit), the target's `diameter`, r (`radius`, a fraction of the
    /// diameter) and `scale` = √area; `share(x)` = the share of evaluated
    /// vertices whose error / scale is ≤ x.
    pub(crate) fn from_errors(
        evaluated_pairs: usize,
        (mean, max): (f64, f64),
        (diameter, radius, scale): (f64, f64, f64),
        share: impl Fn(f64) -> f64,
    ) -> Self {
        GroundTruthMeasures {
            evaluated_pairs,
            D_grd: mean / diameter,
            d_grd_max: max / diameter,
            D_grd_r: mean / diameter / radius,
            d_grd_max_r: max / diameter / radius,
            princeton_mean: mean / scale,
            princeton_le_005: share(0.05),
            princeton_le_010: share(0.10),
            princeton_le_025: share(0.25),
            princeton_curve: (0..=25)
                .map(|k| (k as f64 / 100.0, share(k as f64 / 100.0)))
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Adjacency;
    use crate::mesh::BaseId;
    use crate::synth::plane_grid;

    /// A 2 × 2-cell grid (9 vertices, all used) plus vertex 9, which no
    /// face uses.
    fn grid_with_loose_vertex() -> TriMesh {
        let mut m = plane_grid(2, 2, 1.0, 1.0);
        m.positions.push([5.0, 5.0, 0.0]);
        m
    }

    /// Write `text` to a file of its own and read it as ground truth.
    fn read(
        name: &str,
        text: &str,
        s: &TriMesh,
        t: &TriMesh,
    ) -> Result<GroundTruth, GroundTruthError> {
        let dir = std::env::temp_dir().join(format!("isocorr-gt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let r = GroundTruth::from_file(&path, s, t);
        let _ = std::fs::remove_file(&path);
        r
    }

    #[test]
    fn a_good_file_reads_with_header_comments_and_commas() {
        let m = grid_with_loose_vertex();
        let g = read(
            "good.txt",
            "source,target\n# a comment\n0,8\n\n3 5 # trailing\n",
            &m,
            &m,
        )
        .unwrap();
        assert_eq!(g.target_of(VertexId(0)), Some(VertexId(8)));
        assert_eq!(g.target_of(VertexId(3)), Some(VertexId(5)));
        assert_eq!(g.target_of(VertexId(1)), None);
        assert_eq!(g.coverage(&m), (2, 9));
    }

    #[test]
    fn an_unreferenced_vertex_on_either_side_is_refused_with_its_line() {
        let m = grid_with_loose_vertex();
        for (text, want_side) in [("0 1\n1 9\n", "target"), ("0 1\n9 2\n", "source")] {
            match read("loose.txt", text, &m, &m) {
                Err(GroundTruthError::Unreferenced {
                    line, side, vertex, ..
                }) => {
                    assert_eq!((line, side, vertex), (2, want_side, 9));
                }
                other => panic!("{text:?}: expected Unreferenced, got {other:?}"),
            }
        }
    }

    #[test]
    fn an_empty_file_is_refused() {
        let m = grid_with_loose_vertex();
        for text in ["", "# only a comment\n\n", "source target\n"] {
            assert!(
                matches!(
                    read("empty.txt", text, &m, &m),
                    Err(GroundTruthError::Empty { .. })
                ),
                "{text:?}"
            );
        }
    }

    #[test]
    fn a_stray_third_column_is_refused() {
        let m = grid_with_loose_vertex();
        match read("three.txt", "0 1\n1 2 7\n", &m, &m) {
            Err(GroundTruthError::BadLine { line, .. }) => assert_eq!(line, 2),
            other => panic!("expected BadLine, got {other:?}"),
        }
        // on the first line too: a numeric line is not a header
        assert!(matches!(
            read("three0.txt", "0 1 2\n1 2\n", &m, &m),
            Err(GroundTruthError::BadLine { line: 1, .. })
        ));
    }

    #[test]
    fn a_source_vertex_given_twice_is_refused() {
        let m = grid_with_loose_vertex();
        assert!(matches!(
            read("dup.txt", "0 1\n2 2\n0 3\n", &m, &m),
            Err(GroundTruthError::Duplicate {
                line: 3,
                vertex: 0,
                first_line: 1,
                ..
            })
        ));
    }

    #[test]
    fn identity_onto_an_unreferenced_target_vertex_is_refused() {
        let s = grid_with_loose_vertex();
        let mut t = s.clone();
        // the target drops the faces around vertex 8 (the grid's corner)
        t.faces.retain(|f| !f.contains(&8));
        match GroundTruth::check_identity(&s, &t) {
            Err(GroundTruthError::IdentityUnreferenced { count, first }) => {
                assert_eq!((count, first), (1, 8))
            }
            other => panic!("expected IdentityUnreferenced, got {other:?}"),
        }
        // the loose source vertex 9 itself is harmless: no base can sit there
        assert!(GroundTruth::check_identity(&s, &s).is_ok());
    }

    #[test]
    fn truth_in_another_component_gives_no_error_rather_than_infinity() {
        // target: two grids side by side, not connected; the truth of every
        // source vertex lies in the second one, out of the matched base's reach
        let a = plane_grid(2, 2, 1.0, 1.0);
        let mut t = a.clone();
        let off = a.n_vertices() as u32;
        t.positions
            .extend(a.positions.iter().map(|p| [p[0] + 3.0, p[1], p[2]]));
        t.faces.extend(a.faces.iter().map(|f| f.map(|v| v + off)));
        let truth = GroundTruth::Table(
            (0..a.n_vertices())
                .map(|v| Some(VertexId(v as u32 + off)))
                .collect(),
        );
        let sample = Sample {
            bases: vec![VertexId(0), VertexId(8)],
            radius: 0.5,
            diameter: 2f64.sqrt(),
            neighbourhoods: vec![vec![BaseId(0), BaseId(1)]; 2],
        };
        let adj = Adjacency::from_mesh(&t);
        let tg = BaseGeodesics::compute(
            &adj,
            &[VertexId(0), VertexId(8)],
            2f64.sqrt(),
            true,
            crate::Parallelism::Sequential,
        );
        let map = BaseMap::new(vec![(BaseId(0), BaseId(0)), (BaseId(1), BaseId(1))]);
        let errors = pair_errors(&map, &sample, &tg, &truth);
        assert_eq!(errors, vec![None, None]);
        assert!(ground_truth_measures(&map, &sample, &tg, &truth, 0.5, 2.0).is_none());
    }
}
