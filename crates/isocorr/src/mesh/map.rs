//! Correspondence maps, source → target. They live beside the mesh types so
//! that measures, pictures and the command line read maps without depending
//! on the EM code that made them.

use super::{BaseId, VertexId};

/// A map between the base vertices of a source and a target sample,
/// source → target: `pairs[k] = (s, t)` pairs source base `s` with target
/// base `t`.
///
/// One-to-one when no target repeats; many-to-one when every source base
/// appears exactly once and targets may repeat.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BaseMap {
    /// Pairs (source base, target base), sorted by source base.
    pub pairs: Vec<(BaseId, BaseId)>,
}

impl BaseMap {
    /// Build from pairs, sorting them by source base.
    pub fn new(mut pairs: Vec<(BaseId, BaseId)>) -> Self {
        pairs.sort();
        BaseMap { pairs }
    }

    /// A many-to-one map from `target_of[s]` = target base of source base `s`.
    pub fn from_targets(target_of: &[usize]) -> Self {
        BaseMap {
            pairs: target_of
                .iter()
                .enumerate()
                .map(|(s, &t)| (BaseId(s as u32), BaseId(t as u32)))
                .collect(),
        }
    }

    /// Number of pairs.
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    /// `true` when the map has no pair.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }

    /// `true` when no target base appears twice.
    pub fn is_one_to_one(&self) -> bool {
        let mut t: Vec<_> = self.pairs.iter().map(|p| p.1).collect();
        t.sort();
        t.windows(2).all(|w| w[0] != w[1])
    }

    /// Translate base ids into mesh vertex ids, given each sample's base
    /// vertices (`source_bases[s]` is the mesh vertex of source base `s`).
    pub fn to_vertices(&self, source_bases: &[VertexId], target_bases: &[VertexId]) -> VertexMap {
        VertexMap {
            pairs: self
                .pairs
                .iter()
                .map(|&(s, t)| (source_bases[s.idx()], target_bases[t.idx()]))
                .collect(),
        }
    }
}

/// A map between mesh vertices, source → target: `pairs[k] = (s, t)`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VertexMap {
    /// Pairs (source vertex, target vertex).
    pub pairs: Vec<(VertexId, VertexId)>,
}
