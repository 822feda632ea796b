//! Dense-level scores that tell two candidate dense maps apart, for the
//! pipeline's tie-break between the chosen hypothesis and its runner-up
//! when the sparse verdict is `ambiguous` (issue 11).
//!
//! The sparse choice is ambiguous exactly when the two maps distort about
//! equally at the bases; a dense map sees far more of the surface, so a
//! wrong placement of parts shows there even when 60–100 bases cannot tell.
//! Two scores, both free of ground truth:
//! - [`dense_handedness`]: the share of source faces whose image keeps its
//!   orientation (a mirror image reverses nearly all of them; a map with
//!   swapped parts folds many);
//! - [`sampled_distortion`]: the mean |g_S − g_T| over pairs of source
//!   bases and their dense images, in r.
//!
//! And [`mean_edge_length_change`], the score that picks between the dense
//! maps of two starts ([`super::DenseOptions::second_start_descriptor_weight`]).

use crate::geodesic::{distance_fields_with, BaseGeodesics, GeodesicSolver};
use crate::geometry::{cross, dot, sub};
use crate::mesh::{TriMesh, VertexId};
use crate::Parallelism;

/// Sign of triangle (a, b, c) of `positions` about the sum of its corners'
/// unit `normals`: +1, −1, or 0 when degenerate.
fn orientation(positions: &[[f64; 3]], normals: &[[f64; 3]], t: [usize; 3]) -> i8 {
    let [a, b, c] = t.map(|i| positions[i]);
    let n = [0, 1, 2].map(|k| normals[t[0]][k] + normals[t[1]][k] + normals[t[2]][k]);
    let v = dot(cross(sub(b, a), sub(c, a)), n);
    if v > 0.0 {
        1
    } else if v < 0.0 {
        -1
    } else {
        0
    }
}

/// Share of the `source` faces whose image triangle
/// (f(a), f(b), f(c)) under `target_of` (one target vertex per source
/// vertex) has the same orientation, about the mean vertex normal of its
/// corners, as the face itself. `source_normals` / `target_normals`: unit
/// vertex normals from consistently oriented faces
/// ([`crate::geometry::oriented_vertex_normals`]), one per vertex. Faces
/// whose image collapses (two corners on one target vertex) or either
/// triangle is degenerate are not counted. ≈ 1 for a correct map, ≈ 0 for
/// its mirror image; `None` when no face counts.
///
/// Panics when `target_of` is not one target vertex per source vertex.
pub fn dense_handedness(
    source: &TriMesh,
    source_normals: &[[f64; 3]],
    target: &TriMesh,
    target_normals: &[[f64; 3]],
    target_of: &[VertexId],
) -> Option<f64> {
    assert_eq!(target_of.len(), source.positions.len());
    let (mut kept, mut counted) = (0usize, 0usize);
    for f in &source.faces {
        let s = f.map(|v| v as usize);
        let t = s.map(|v| target_of[v].idx());
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            continue;
        }
        let so = orientation(&source.positions, source_normals, s);
        let to = orientation(&target.positions, target_normals, t);
        if so == 0 || to == 0 {
            continue;
        }
        counted += 1;
        kept += usize::from(so == to);
    }
    (counted > 0).then(|| kept as f64 / counted as f64)
}

/// Most target fields [`sampled_distortion`] computes: the rows are every
/// ⌈N / this⌉-th base, so the cost stays a few dozen geodesic fields on
/// the target however dense the sampling.
pub const DISTORTION_ROWS: usize = 48;

/// Mean |g_S(b_i, b_j) − g_T(f(b_i), f(b_j))| / `radius` over source
/// bases b_i (every ⌈N / [`DISTORTION_ROWS`]⌉-th) and b_j (all, j ≠ i),
/// f = `target_of` (one target vertex per source vertex). g_S from
/// `source_geodesics` (normalised by the source diameter); g_T from
/// `solver`'s fields on the target divided by `target_diameter` (the
/// target's one diameter, as the method's own geodesics use). Unreachable
/// images count as a distance of one diameter. 0 for a perfect isometry.
pub fn sampled_distortion(
    source_bases: &[VertexId],
    source_geodesics: &BaseGeodesics,
    solver: &GeodesicSolver,
    target_diameter: f64,
    target_of: &[VertexId],
    radius: f64,
    par: Parallelism,
) -> f64 {
    let n = source_bases.len();
    if n < 2 || target_diameter <= 0.0 || radius <= 0.0 {
        return 0.0;
    }
    let stride = n.div_ceil(DISTORTION_ROWS);
    let rows: Vec<usize> = (0..n).step_by(stride).collect();
    let images: Vec<VertexId> = source_bases.iter().map(|b| target_of[b.idx()]).collect();
    let sources: Vec<VertexId> = rows.iter().map(|&i| images[i]).collect();
    let fields = distance_fields_with(solver, &sources, par);
    let (mut sum, mut count) = (0.0, 0usize);
    for (&i, field) in rows.iter().zip(&fields) {
        for (j, img) in images.iter().enumerate() {
            if j == i {
                continue;
            }
            let d = field[img.idx()];
            let gt = if d.is_finite() {
                d / target_diameter
            } else {
                1.0
            };
            sum += (source_geodesics.get(i, j) - gt).abs();
            count += 1;
        }
    }
    sum / count as f64 / radius
}

/// Mean |image edge length − edge length| over the edges of the `source`
/// faces (each face's three, so an interior edge counts twice), divided by
/// the mean source edge length; the image of edge (a, b) is the segment
/// between `target_of[a]` and `target_of[b]`. 0 for a map that keeps every
/// edge's length; a map that tears or folds the surface stretches many.
/// Free of ground truth and O(#faces). Session 11 (docs/dense.md, "two
/// starts"): between the maps of the default start and the
/// descriptor-weighted one it picked the more accurate on 29 of the 35
/// pairs where they differ by more than 0.1 %. 0 when the source has no
/// edge of positive length.
///
/// Panics when `target_of` is not one target vertex per source vertex.
pub fn mean_edge_length_change(source: &TriMesh, target: &TriMesh, target_of: &[VertexId]) -> f64 {
    assert_eq!(target_of.len(), source.positions.len());
    let len = |p: [f64; 3], q: [f64; 3]| dot(sub(p, q), sub(p, q)).sqrt();
    let (mut change, mut total) = (0.0, 0.0);
    for f in &source.faces {
        for (a, b) in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])] {
            let (a, b) = (a as usize, b as usize);
            let ls = len(source.positions[a], source.positions[b]);
            let lt = len(
                target.positions[target_of[a].idx()],
                target.positions[target_of[b].idx()],
            );
            change += (lt - ls).abs();
            total += ls;
        }
    }
    if total > 0.0 {
        change / total
    } else {
        0.0
    }
}

/// Which of two maps to keep given their [`mean_edge_length_change`]: 1
/// (the second) when its change is strictly smaller, else 0 (ties and NaN
/// keep the first).
pub fn less_edge_change(first: f64, second: f64) -> usize {
    usize::from(second < first)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{oriented_vertex_normals, Adjacency};
    use crate::synth::{self, Pose};

    fn identity(n: usize) -> Vec<VertexId> {
        (0..n as u32).map(VertexId).collect()
    }

    /// Creature pose 1 → pose 4 and → the mirror image of pose 4, both
    /// under the identity (the mirror keeps vertex ids): the first map
    /// keeps orientation, the second is a reflection.
    #[test]
    fn dense_handedness_tells_the_true_map_from_a_mirror_image() {
        let src = synth::creature(&Pose::numbered(1));
        let tgt = synth::creature(&Pose::numbered(4));
        let mirror = synth::mirrored(&tgt, 0);
        let id = identity(src.positions.len());
        let (ns, _) = oriented_vertex_normals(&src);
        let (nt, _) = oriented_vertex_normals(&tgt);
        let (nm, _) = oriented_vertex_normals(&mirror);
        let right = dense_handedness(&src, &ns, &tgt, &nt, &id).unwrap();
        let mirrored = dense_handedness(&src, &ns, &mirror, &nm, &id).unwrap();
        assert!(right > 0.95, "true map handedness {right}");
        assert!(mirrored < 0.05, "mirror-image handedness {mirrored}");
    }

    /// Collapsed images are not counted; a map onto one vertex counts none.
    #[test]
    fn dense_handedness_of_a_collapsed_map_is_none() {
        let m = synth::creature(&Pose::numbered(1));
        let (n, _) = oriented_vertex_normals(&m);
        let all_to_0 = vec![VertexId(0); m.positions.len()];
        assert_eq!(dense_handedness(&m, &n, &m, &n, &all_to_0), None);
    }

    /// The identity between a mesh and itself distorts nothing; a map that
    /// sends every base's image elsewhere (a cyclic shift of the source
    /// vertices) distorts a lot.
    #[test]
    fn sampled_distortion_is_zero_for_the_identity_and_large_for_a_scramble() {
        let m = synth::creature(&Pose::numbered(1));
        let adj = Adjacency::from_mesh(&m);
        let nv = m.positions.len();
        let bases: Vec<VertexId> = (0..nv as u32).step_by(97).map(VertexId).collect();
        let solver = GeodesicSolver::dijkstra(&adj);
        let diameter = crate::geodesic::two_sweep_diameter(&adj, VertexId(0)).2;
        let gs = BaseGeodesics::compute(&adj, &bases, diameter, false, Parallelism::Sequential);
        let r = 0.05;
        let id = identity(nv);
        let zero = sampled_distortion(
            &bases,
            &gs,
            &solver,
            gs.diameter,
            &id,
            r,
            Parallelism::Sequential,
        );
        let shifted: Vec<VertexId> = (0..nv)
            .map(|v| VertexId(((v + nv / 2) % nv) as u32))
            .collect();
        let bad = sampled_distortion(
            &bases,
            &gs,
            &solver,
            gs.diameter,
            &shifted,
            r,
            Parallelism::Sequential,
        );
        assert!(zero < 1e-9, "identity distortion {zero}");
        assert!(bad > 1.0, "scrambled distortion {bad} r");
    }

    /// The identity of a mesh onto itself keeps every edge; a cyclic
    /// shift of the vertices does not. Ties and NaN keep the first map.
    #[test]
    fn edge_length_change_and_the_choice_between_two_maps() {
        let m = synth::creature(&Pose::numbered(1));
        let nv = m.positions.len();
        assert_eq!(mean_edge_length_change(&m, &m, &identity(nv)), 0.0);
        let shifted: Vec<VertexId> = (0..nv)
            .map(|v| VertexId(((v + nv / 2) % nv) as u32))
            .collect();
        let bad = mean_edge_length_change(&m, &m, &shifted);
        assert!(bad > 1.0, "shifted map edge change {bad}");
        assert_eq!(less_edge_change(0.2, 0.1), 1);
        assert_eq!(less_edge_change(0.1, 0.2), 0);
        assert_eq!(less_edge_change(0.1, 0.1), 0);
        assert_eq!(less_edge_change(f64::NAN, 0.1), 0);
    }
}
