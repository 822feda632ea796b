//! User steering (issue 10, item 4): a whole map to refine (`--init`) and a
//! few landmark pairs to hold fixed (`--anchors`), both given as mesh
//! vertex pairs and carried here to the bases the method works on.
//!
//! "Nearest" is geodesic on the edge graph (the sampling's own metric):
//! geodesic Voronoi cells from one multi-source Dijkstra per mesh.

use crate::geodesic::dijkstra::multi_source;
use crate::geometry::Adjacency;
use crate::mesh::VertexId;

/// One `source_vertex target_vertex` line of a vertex-pair file (see
/// [`crate::eval::read_vertex_pairs`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct VertexPair {
    /// 1-based line it came from (for error messages).
    pub line: usize,
    /// Source vertex.
    pub source: VertexId,
    /// Target vertex.
    pub target: VertexId,
}

/// A user's steering carried to the bases.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Steering {
    /// The `--init` map on the bases: target base of every source base.
    pub init: Option<Vec<usize>>,
    /// The anchors on the bases: (source base, target base), each source
    /// and each target at most once, sorted by source base.
    pub anchors: Vec<(usize, usize)>,
}

/// The steering cannot be carried to the bases.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SteeringError {
    /// Two anchors fall on the same source base with different targets, or
    /// on the same target base from different sources: at this sampling
    /// they cannot both hold in a one-to-one assignment.
    #[error("anchors at lines {first_line} and {line} fall on the same {side} base (vertex {base_vertex}) at this sampling radius; give anchors farther apart than r, or sample more densely")]
    AnchorsCollide {
        /// 1-based line of the earlier anchor.
        first_line: usize,
        /// 1-based line of the later one.
        line: usize,
        /// "source" or "target".
        side: &'static str,
        /// The base's mesh vertex.
        base_vertex: u32,
    },
    /// A vertex lies in a part of its mesh that holds no base (or no
    /// vertex of the init map).
    #[error("{what} line {line}: {side} vertex {vertex} lies in a part of the mesh with no {of}, so it cannot be carried to a base")]
    Unreachable {
        /// "anchors" or "init map".
        what: &'static str,
        /// 1-based line.
        line: usize,
        /// "source" or "target".
        side: &'static str,
        /// The vertex.
        vertex: u32,
        /// What is missing there: "bases" or "init-map vertices".
        of: &'static str,
    },
}

/// The geodesic Voronoi cell (index into `seeds`) of every vertex;
/// `u32::MAX` where no seed is reachable.
fn cells(adj: &Adjacency, seeds: &[VertexId]) -> Vec<u32> {
    let s: Vec<u32> = seeds.iter().map(|v| v.0).collect();
    multi_source(adj, &s).1
}

/// Carry anchors (vertex pairs) to the nearest bases: each source vertex to
/// the source base nearest to it, each target vertex to the target base
/// nearest to it. Two anchors on the same base pair are one; two that would
/// pin one base twice are refused ([`SteeringError::AnchorsCollide`]).
pub fn carry_anchors(
    source_adj: &Adjacency,
    target_adj: &Adjacency,
    source_bases: &[VertexId],
    target_bases: &[VertexId],
    anchors: &[VertexPair],
) -> Result<Vec<(usize, usize)>, SteeringError> {
    if anchors.is_empty() {
        return Ok(Vec::new());
    }
    let (cs, ct) = (
        cells(source_adj, source_bases),
        cells(target_adj, target_bases),
    );
    // (source base, target base, line), in file order
    let mut out: Vec<(usize, usize, usize)> = Vec::new();
    for a in anchors {
        let unreachable = |side, vertex: VertexId| SteeringError::Unreachable {
            what: "anchors",
            line: a.line,
            side,
            vertex: vertex.0,
            of: "bases",
        };
        let s = cs[a.source.idx()];
        if s == u32::MAX {
            return Err(unreachable("source", a.source));
        }
        let t = ct[a.target.idx()];
        if t == u32::MAX {
            return Err(unreachable("target", a.target));
        }
        let (s, t) = (s as usize, t as usize);
        if out.iter().any(|&(s0, t0, _)| s0 == s && t0 == t) {
            continue;
        }
        if let Some(&(s0, _, l0)) = out.iter().find(|&&(s0, t0, _)| s0 == s || t0 == t) {
            let (side, base_vertex) = if s0 == s {
                ("source", source_bases[s].0)
            } else {
                ("target", target_bases[t].0)
            };
            return Err(SteeringError::AnchorsCollide {
                first_line: l0,
                line: a.line,
                side,
                base_vertex,
            });
        }
        out.push((s, t, a.line));
    }
    let mut pairs: Vec<(usize, usize)> = out.into_iter().map(|(s, t, _)| (s, t)).collect();
    pairs.sort_unstable();
    Ok(pairs)
}

/// Carry a map (vertex pairs, not necessarily covering every vertex) to the
/// bases: each source base takes the target base nearest to the given
/// target of the source vertex nearest to it among those the map covers
/// (the base's own vertex when covered). Returns the target base of every
/// source base.
pub fn carry_init(
    source_adj: &Adjacency,
    target_adj: &Adjacency,
    source_bases: &[VertexId],
    target_bases: &[VertexId],
    map: &[VertexPair],
) -> Result<Vec<usize>, SteeringError> {
    let covered: Vec<VertexId> = map.iter().map(|p| p.source).collect();
    let (cs, ct) = (cells(source_adj, &covered), cells(target_adj, target_bases));
    source_bases
        .iter()
        .map(|b| {
            let k = cs[b.idx()];
            if k == u32::MAX {
                return Err(SteeringError::Unreachable {
                    what: "init map",
                    line: 0,
                    side: "source",
                    vertex: b.0,
                    of: "init-map vertices",
                });
            }
            let p = &map[k as usize];
            match ct[p.target.idx()] {
                u32::MAX => Err(SteeringError::Unreachable {
                    what: "init map",
                    line: p.line,
                    side: "target",
                    vertex: p.target.0,
                    of: "bases",
                }),
                t => Ok(t as usize),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::plane_grid;

    fn pair(line: usize, s: u32, t: u32) -> VertexPair {
        VertexPair {
            line,
            source: VertexId(s),
            target: VertexId(t),
        }
    }

    /// A 5 × 5 grid of vertices (ids row-major) with bases at two corners.
    fn grid() -> (Adjacency, Vec<VertexId>) {
        let m = plane_grid(4, 4, 1.0, 1.0);
        (Adjacency::from_mesh(&m), vec![VertexId(0), VertexId(24)])
    }

    #[test]
    fn anchors_go_to_the_nearest_bases_and_may_not_pin_a_base_twice() {
        let (adj, bases) = grid();
        // vertex 1 is next to base 0 (vertex 0); 23 next to base 1 (24)
        let a = carry_anchors(
            &adj,
            &adj,
            &bases,
            &bases,
            &[pair(3, 23, 1), pair(4, 1, 23)],
        );
        assert_eq!(a, Ok(vec![(0, 1), (1, 0)]));
        // the same base pair twice is one anchor
        let a = carry_anchors(&adj, &adj, &bases, &bases, &[pair(1, 1, 1), pair(2, 5, 5)]);
        assert_eq!(a, Ok(vec![(0, 0)]));
        // source vertices 1 and 5 share base 0 but ask for different targets
        let e = carry_anchors(&adj, &adj, &bases, &bases, &[pair(2, 1, 1), pair(7, 5, 23)]);
        assert!(
            matches!(
                e,
                Err(SteeringError::AnchorsCollide {
                    first_line: 2,
                    line: 7,
                    side: "source",
                    ..
                })
            ),
            "{e:?}"
        );
        let e = carry_anchors(&adj, &adj, &bases, &bases, &[pair(2, 1, 1), pair(9, 23, 5)]);
        assert!(
            matches!(
                e,
                Err(SteeringError::AnchorsCollide {
                    first_line: 2,
                    line: 9,
                    side: "target",
                    ..
                })
            ),
            "{e:?}"
        );
    }

    #[test]
    fn init_uses_the_nearest_covered_source_vertex() {
        let (adj, bases) = grid();
        // base 0 (vertex 0) is covered; base 1 (vertex 24) is not, and the
        // covered vertex nearest to it is 18, whose target 2 is nearest base 0
        let map = [pair(1, 0, 24), pair(2, 18, 2), pair(3, 6, 24)];
        assert_eq!(carry_init(&adj, &adj, &bases, &bases, &map), Ok(vec![1, 0]));
    }
}
