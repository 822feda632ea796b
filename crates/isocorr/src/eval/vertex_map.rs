//! Measures of a vertex-level sparse map: one target **vertex** (not
//! necessarily a target base) per source base, such as the refined map of
//! [`crate::refine`].
//!
//! The measures are those of a base map ([`super::MapMeasures`]), computed
//! by the same functions: the vertex map is presented to them as a base map
//! onto a pseudo-sample whose "bases" are its distinct target vertices, with
//! the fields of those vertices. Where a target vertex is a target base its
//! values are the base's own (its row of the method's base matrix, its kept
//! ground-truth field), so a vertex map that equals a base map has exactly
//! that base map's measures.

use super::{flip_check, ground_truth_measures, GroundTruth, Landmarks, MapMeasures};
use crate::geodesic::{distance_fields_with, BaseGeodesics, GeodesicSolver};
use crate::geometry::Adjacency;
use crate::mesh::{BaseMap, VertexId};
use crate::refine::map_pair_distortions;
use crate::sampling::Sample;
use crate::Parallelism;

/// A vertex-level sparse map and the source side it maps from.
#[derive(Debug, Clone, Copy)]
pub struct VertexMapInput<'a> {
    /// The source bases.
    pub source_sample: &'a Sample,
    /// Their geodesics (N_S × N_S, normalised by the source's diameter).
    pub source_geodesics: &'a BaseGeodesics,
    /// Target vertex of each source base, in source-base order (N_S).
    pub target_vertices: &'a [VertexId],
    /// N_S × N_S row-major normalised target distances between the target
    /// vertices under the method's solver, by the convention of
    /// [`crate::refine::map_distances`] (`RefinedMap::target_distances`).
    pub target_distances: &'a [f64],
    /// The sampling radius r (fraction of the diameter).
    pub radius: f64,
}

/// What the ground-truth measures of a vertex map need.
#[derive(Debug, Clone, Copy)]
pub struct VertexMapTruth<'a> {
    /// The true target of each source vertex.
    pub truth: &'a GroundTruth,
    /// Mesh vertex of each target base.
    pub target_bases: &'a [VertexId],
    /// The target bases' full fields under the ground-truth solver
    /// (`Match::truth_geodesics`: raw distances, `diameter` the method's
    /// target diameter, which the errors are divided by). Without `fields`
    /// there are no ground-truth measures.
    pub truth_geodesics: &'a BaseGeodesics,
    /// The ground-truth solver on the target (fields from the target
    /// vertices that are not bases).
    pub truth_solver: &'a GeodesicSolver<'a>,
    /// Target surface area (Princeton errors are divided by its root).
    pub target_area: f64,
    /// Landmarks on the source and the source's edge graph, for the flip
    /// verdict.
    pub landmarks: Option<(&'a Adjacency, &'a Landmarks)>,
}

/// Measures of a vertex-level sparse map: D_iso and d_iso† always (from
/// `input.target_distances`); with `truth` (and its fields), D_grd, d_grd†
/// and the Princeton error under the truth solver, and the flip verdict
/// when landmarks are given. Equal, field for field, to the measures of a
/// base map (`Match::measure`) when every target vertex is the target base
/// that map names. Deterministic for any thread count.
///
/// Panics when `target_vertices` and `target_distances` do not match the
/// number of source bases.
pub fn vertex_map_measures(
    input: &VertexMapInput,
    truth: Option<&VertexMapTruth>,
    par: Parallelism,
) -> MapMeasures {
    vertex_map_evaluation(input, truth, par).0
}

/// [`vertex_map_measures`] and, with ground truth (and its fields), the
/// error of each pair in source-base order (raw geodesic distance on the
/// target, as [`super::pair_errors`] gives it; `None` where unknown), from
/// the same fields.
pub fn vertex_map_evaluation(
    input: &VertexMapInput,
    truth: Option<&VertexMapTruth>,
    par: Parallelism,
) -> (MapMeasures, Option<Vec<Option<f64>>>) {
    let n = input.source_geodesics.n;
    assert_eq!(
        input.target_vertices.len(),
        n,
        "one target vertex per source base"
    );
    let d = map_pair_distortions(input.source_geodesics, input.target_distances);
    let mean = d.iter().sum::<f64>() / d.len().max(1) as f64;
    let max = d.iter().copied().fold(0.0, f64::max);
    let mut distinct = input.target_vertices.to_vec();
    distinct.sort_unstable();
    distinct.dedup();
    let mut m = MapMeasures {
        pairs: n,
        distinct_targets: distinct.len(),
        D_iso: mean,
        d_iso_max: max,
        D_iso_r: mean / input.radius,
        d_iso_max_r: max / input.radius,
        ground_truth: None,
        flip: None,
    };
    let Some(t) = truth else {
        return (m, None);
    };
    let Some(kept) = t.truth_geodesics.fields.as_ref() else {
        return (m, None);
    };
    // the pseudo-sample: distinct target vertices, each with its truth field
    let mut base_of = vec![None; t.truth_solver.n_vertices()];
    for (b, v) in t.target_bases.iter().enumerate() {
        base_of[v.idx()].get_or_insert(b);
    }
    let off: Vec<VertexId> = distinct
        .iter()
        .copied()
        .filter(|v| base_of[v.idx()].is_none())
        .collect();
    let mut computed = distance_fields_with(t.truth_solver, &off, par).into_iter();
    let fields: Vec<Vec<f32>> = distinct
        .iter()
        .map(|v| match base_of[v.idx()] {
            Some(b) => kept[b].clone(),
            // fields are kept as f32, like the bases' (the same rounding)
            None => computed
                .next()
                .expect("one field per vertex off the bases")
                .into_iter()
                .map(|d| d as f32)
                .collect(),
        })
        .collect();
    let k = distinct.len();
    let pseudo = BaseGeodesics {
        n: k,
        // not read by the ground-truth measures: only fields and diameter
        normalised: vec![0.0; k * k],
        diameter: t.truth_geodesics.diameter,
        fields: Some(fields),
    };
    let map = BaseMap::from_targets(
        &input
            .target_vertices
            .iter()
            .map(|v| distinct.binary_search(v).expect("listed"))
            .collect::<Vec<_>>(),
    );
    m.ground_truth = ground_truth_measures(
        &map,
        input.source_sample,
        &pseudo,
        t.truth,
        input.radius,
        t.target_area,
    );
    m.flip = t
        .landmarks
        .and_then(|(adj, l)| flip_check(&map, adj, input.source_sample, &pseudo, t.truth, l));
    let errors = super::pair_errors(&map, input.source_sample, &pseudo, t.truth);
    (m, Some(errors))
}
