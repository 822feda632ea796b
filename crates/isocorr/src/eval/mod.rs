//! Measures of a map (SPEC §8): isometric distortion D_iso and d_iso†, and
//! with ground truth D_grd, d_grd† and the Princeton (Kim–Lipman–
//! Funkhouser) error curve. Everything here scores the map that comes out;
//! the EM stage minimises the same [`d_iso`] (from [`crate::distortion`],
//! the layer both share).

mod dense;
mod ground_truth;
mod symmetry;
mod vertex_map;

pub use dense::{
    check_dense_map, dense_evaluation, dense_measures, read_dense_map, DenseMapError,
    DenseMapFileError, DenseMeasureOptions, DenseMeasures, DenseTruth,
};
pub use ground_truth::{
    ground_truth_measures, pair_errors, read_vertex_pairs, GroundTruth, GroundTruthError,
    GroundTruthMeasures, VertexPair, PRINCETON_CURVE_MAX,
};
pub use symmetry::{flip_check, FlipVerdict, LandmarkError, Landmarks};
pub use vertex_map::{vertex_map_evaluation, vertex_map_measures, VertexMapInput, VertexMapTruth};

pub use crate::distortion::{d_iso, pair_distortions, total_distortion};
use crate::geodesic::BaseGeodesics;
use crate::mesh::BaseMap;

/// Plain index pairs of a [`BaseMap`].
pub fn index_pairs(map: &BaseMap) -> Vec<(usize, usize)> {
    map.pairs.iter().map(|&(s, t)| (s.idx(), t.idx())).collect()
}

/// The measures of one map, in normalised units and in multiples of the
/// sampling radius r.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[allow(non_snake_case)]
pub struct MapMeasures {
    /// Number of pairs.
    pub pairs: usize,
    /// Distinct target bases used.
    pub distinct_targets: usize,
    /// D_iso: mean d_iso (normalised geodesic units).
    pub D_iso: f64,
    /// d_iso†: largest d_iso.
    pub d_iso_max: f64,
    /// D_iso / r.
    pub D_iso_r: f64,
    /// d_iso† / r.
    pub d_iso_max_r: f64,
    /// Ground-truth measures, when the truth is known.
    #[serde(flatten)]
    pub ground_truth: Option<GroundTruthMeasures>,
    /// Symmetric-flip verdict, when landmarks and their symmetry are known.
    #[serde(flatten)]
    pub flip: Option<FlipVerdict>,
}

/// D_iso and d_iso† of a map; `radius` is r (fraction of the diameter).
pub fn distortion_measures(
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    map: &BaseMap,
    radius: f64,
) -> MapMeasures {
    let pairs = index_pairs(map);
    let d = pair_distortions(gs, gt, &pairs);
    let mean = d.iter().sum::<f64>() / d.len().max(1) as f64;
    let max = d.iter().copied().fold(0.0, f64::max);
    let mut t: Vec<usize> = pairs.iter().map(|p| p.1).collect();
    t.sort_unstable();
    t.dedup();
    MapMeasures {
        pairs: pairs.len(),
        distinct_targets: t.len(),
        D_iso: mean,
        d_iso_max: max,
        D_iso_r: mean / radius,
        d_iso_max_r: max / radius,
        ground_truth: None,
        flip: None,
    }
}
