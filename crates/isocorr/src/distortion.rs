//! Isometric distortion of a map between base sets (paper eqs. 1–2, SPEC
//! §7): the objective that EM minimises and that [`crate::eval`] reports.
//! It sits below both so that neither imports the other.

use crate::geodesic::BaseGeodesics;

/// Isometric distortion of pairing source base `s` with target base `t`
/// under the map `pairs` (paper eq. 2): the mean over the other pairs
/// `(l, m)`, `l ≠ s`, of `|g_S(s, l) − g_T(t, m)|` (normalised geodesics).
/// `pairs` are `(source base, target base)`; 0 when there is no other pair.
pub fn d_iso(
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    pairs: &[(usize, usize)],
    s: usize,
    t: usize,
) -> f64 {
    let (rs, rt) = (gs.row(s), gt.row(t));
    let mut sum = 0.0;
    let mut count = 0usize;
    for &(l, m) in pairs {
        if l != s {
            sum += (rs[l] - rt[m]).abs();
            count += 1;
        }
    }
    if count == 0 {
        0.0
    } else {
        sum / count as f64
    }
}

/// d_iso of every pair of the map, in the map's order.
pub fn pair_distortions(
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    pairs: &[(usize, usize)],
) -> Vec<f64> {
    pairs
        .iter()
        .map(|&(s, t)| d_iso(gs, gt, pairs, s, t))
        .collect()
}

/// D_iso (paper eq. 1): the mean of d_iso over the map's pairs.
pub fn total_distortion(gs: &BaseGeodesics, gt: &BaseGeodesics, pairs: &[(usize, usize)]) -> f64 {
    let d = pair_distortions(gs, gt, pairs);
    d.iter().sum::<f64>() / d.len().max(1) as f64
}
