//! Screening the EM starts at large N (issue 12).
//!
//! Every start of [`super::starts`] runs a full EM, and at N ≈ 1000 bases
//! one EM costs about a second (each E-step is N³ absolute differences), so
//! 64 starts cost a minute. Which start wins is decided by the coarse
//! shape of the map — which limb goes where, which way round — not by the
//! last base, so the starts are first compared on a coarse subset of the
//! bases, and only the few best run at full N:
//!
//! 1. The coarse subset of each mesh is COES run on its own bases
//!    ([`coarse_subset`]): walk the bases in sampling order and keep each
//!    one farther than a coarse radius r_c from every base already kept;
//!    r_c is chosen so that the source keeps about
//!    [`ScreenOptions::coarse_bases`] bases, and the target uses the same
//!    r_c (as the target uses the source's r in the pipeline). So the
//!    coarse problem is the one a match at radius r_c would see: the
//!    restricted geodesics, embeddings (the full embedding's rows, so each
//!    start's signs and exchanges mean the same), frames, and W of the
//!    coarse bases' own Voronoi cells.
//! 2. Every start runs EM on the coarse problem; the results are ranked as
//!    the final choice ranks them ([`super::ranking`]).
//! 3. Down that ranking, the starts whose coarse many-to-one map differs
//!    from every start already kept are kept, up to [`ScreenOptions::keep`]
//!    ([`pick`]); only they run at full N, and the choice is made among
//!    them as usual.
//!
//! Screening is active only above [`ScreenOptions::above_bases`] bases
//! (default 300; the default radius gives N ≈ 90, so default matches are
//! untouched) and without user steering (an init map or anchors: those runs
//! are the user's and are never screened away). What it changes is recorded
//! in [`Screening`] and measured against the exhaustive run in
//! docs/scale.md.

use super::{ranking, run_all, BaseFrames, Hypothesis, HypothesisOptions, Problem, Start};
use crate::assign::AssignError;
use crate::em::EmOptions;
use crate::geodesic::BaseGeodesics;
use crate::geometry::Adjacency;
use crate::mesh::VertexId;
use crate::spectral::Embedding;
use crate::Parallelism;

/// When and how to screen the starts.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ScreenOptions {
    /// Screen only when either mesh has more bases than this (default 300;
    /// `usize::MAX`: never).
    pub above_bases: usize,
    /// Bases of the coarse source subset (about; default 100, near the
    /// default N at which the multi-start choice was tuned).
    pub coarse_bases: usize,
    /// Starts kept for the full-N EM (default 4).
    pub keep: usize,
}

impl Default for ScreenOptions {
    fn default() -> Self {
        ScreenOptions {
            above_bases: 300,
            coarse_bases: 100,
            keep: 4,
        }
    }
}

/// What screening did (recorded in the result's confidence).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Screening {
    /// Starts screened.
    pub starts: usize,
    /// Coarse bases, [source, target].
    pub coarse_bases: [usize; 2],
    /// Coarse radius r_c (fraction of each mesh's diameter).
    pub coarse_radius: f64,
    /// Index in the screened start list of each start kept (ascending);
    /// hypothesis k of the result ran from start `kept[k]`.
    pub kept: Vec<usize>,
    /// Distinct coarse many-to-one maps among all screened starts.
    pub distinct_coarse_maps: usize,
}

/// Whether the starts of `list` are screened for the problem `p` (see the
/// module documentation).
pub fn applies(p: &Problem, list: &[(Start, f64)], opts: &HypothesisOptions) -> bool {
    let sc = &opts.screen;
    p.steering.init.is_none()
        && p.steering.anchors.is_empty()
        && p.gs.n.max(p.gt.n) > sc.above_bases
        && list.len() > sc.keep.max(1)
}

/// Screen `list` (steps 1–3 of the module documentation): the starts to
/// run at full N, in list order, and the record. `adjacency` and `bases`
/// are [source, target]'s edge graph and base vertices (for the coarse
/// bases' W).
pub fn screen(
    p: &Problem,
    adjacency: [&Adjacency; 2],
    bases: [&[VertexId]; 2],
    list: &[(Start, f64)],
    em: &EmOptions,
    opts: &HypothesisOptions,
    par: Parallelism,
) -> Result<(Vec<(Start, f64)>, Screening), AssignError> {
    let sc = &opts.screen;
    let rc = coarse_radius(p.gs, p.radius, sc.coarse_bases);
    let (cs, ct) = (coarse_subset(p.gs, rc), coarse_subset(p.gt, rc));
    let w = |k: usize, idx: &[usize]| {
        let v: Vec<VertexId> = idx.iter().map(|&i| bases[k][i]).collect();
        crate::sampling::base_neighbourhoods(adjacency[k], &v)
    };
    let (ws, wt) = par.join(|| w(0, &cs), || w(1, &ct));
    let (gs, gt) = (restrict_geodesics(p.gs, &cs), restrict_geodesics(p.gt, &ct));
    let (es, et) = (restrict_embedding(p.es, &cs), restrict_embedding(p.et, &ct));
    let (sf, tf) = (
        restrict_frames(p.source_frames, &cs),
        restrict_frames(p.target_frames, &ct),
    );
    let coarse = Problem {
        gs: &gs,
        gt: &gt,
        source_nbhd: &ws,
        target_nbhd: &wt,
        es: &es,
        et: &et,
        source_frames: &sf,
        target_frames: &tf,
        radius: rc,
        steering: p.steering,
    };
    let hyps = run_all(&coarse, list, em, par)?;
    let kept = pick(&hyps, opts.allow_reflection, sc.keep);
    let record = Screening {
        starts: list.len(),
        coarse_bases: [cs.len(), ct.len()],
        coarse_radius: rc,
        kept: kept.clone(),
        distinct_coarse_maps: distinct_maps(&hyps),
    };
    Ok((kept.iter().map(|&k| list[k]).collect(), record))
}

/// COES on the bases themselves: in base order, each base farther than
/// `radius` (normalised geodesic) from every base already kept is kept.
/// Returns the kept base indices, ascending.
pub fn coarse_subset(g: &BaseGeodesics, radius: f64) -> Vec<usize> {
    let mut nearest = vec![f64::INFINITY; g.n];
    let mut kept = Vec::new();
    for b in 0..g.n {
        if nearest[b] > radius {
            kept.push(b);
            for (d, &x) in nearest.iter_mut().zip(g.row(b)) {
                *d = d.min(x);
            }
        }
    }
    kept
}

/// The coarse radius (≥ `radius`, the fine one) at which
/// [`coarse_subset`] of `g` keeps about `count` bases (bisection; the
/// count falls as the radius grows, though not strictly).
pub fn coarse_radius(g: &BaseGeodesics, radius: f64, count: usize) -> f64 {
    let (mut lo, mut hi) = (radius, 1.0f64);
    let mut best = (usize::MAX, hi);
    for _ in 0..40 {
        let r = 0.5 * (lo + hi);
        let n = coarse_subset(g, r).len();
        if n.abs_diff(count) < best.0 {
            best = (n.abs_diff(count), r);
        }
        if n == count {
            break;
        }
        if n > count {
            lo = r;
        } else {
            hi = r;
        }
    }
    best.1
}

/// The geodesics among the bases `idx` (same diameter).
pub fn restrict_geodesics(g: &BaseGeodesics, idx: &[usize]) -> BaseGeodesics {
    BaseGeodesics {
        n: idx.len(),
        normalised: idx
            .iter()
            .flat_map(|&i| idx.iter().map(move |&j| g.get(i, j)))
            .collect(),
        diameter: g.diameter,
        fields: None,
    }
}

/// The embedding's rows of the bases `idx`.
pub fn restrict_embedding(e: &Embedding, idx: &[usize]) -> Embedding {
    Embedding {
        n: idx.len(),
        dims: e.dims,
        coords: idx.iter().flat_map(|&i| e.point(i).to_vec()).collect(),
        eigenvalues: e.eigenvalues.clone(),
    }
}

/// The frames of the bases `idx`.
pub fn restrict_frames(f: &BaseFrames, idx: &[usize]) -> BaseFrames {
    BaseFrames {
        points: idx.iter().map(|&i| f.points[i]).collect(),
        normals: idx.iter().map(|&i| f.normals[i]).collect(),
    }
}

/// The starts to keep from their coarse hypotheses (in start order):
/// down [`ranking`], each whose many-to-one map differs from those of the
/// starts already kept, up to `keep`. Ascending start indices.
pub fn pick(coarse: &[Hypothesis], allow_reflection: bool, keep: usize) -> Vec<usize> {
    let mut kept: Vec<usize> = Vec::new();
    for i in ranking(coarse, allow_reflection) {
        if kept.len() >= keep {
            break;
        }
        if kept
            .iter()
            .all(|&k| coarse[k].em.many_to_one != coarse[i].em.many_to_one)
        {
            kept.push(i);
        }
    }
    kept.sort_unstable();
    kept
}

/// Distinct many-to-one maps among `hyps`.
pub fn distinct_maps(hyps: &[Hypothesis]) -> usize {
    let mut maps: Vec<_> = hyps.iter().map(|h| &h.em.many_to_one.pairs).collect();
    maps.sort();
    maps.dedup();
    maps.len()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::testing::Prepared;
    use crate::sampling::Spacing;

    #[test]
    fn the_coarse_subset_is_a_coes_of_the_bases() {
        let p = Prepared::creature(2);
        let s = p.sample(Spacing::Radius(0.05));
        let g = p.base_geodesics(&s);
        let rc = coarse_radius(&g, 0.05, g.n / 3);
        assert!(rc > 0.05);
        let c = coarse_subset(&g, rc);
        assert!(c.len() < g.n && c.len() > 2);
        assert_eq!(c[0], 0, "the first base is always kept");
        // kept bases are farther than r_c apart, and every base lies
        // within r_c of a kept one
        for (x, &a) in c.iter().enumerate() {
            for &b in &c[x + 1..] {
                assert!(g.get(a, b) > rc, "kept {a}, {b} are {} apart", g.get(a, b));
            }
        }
        for b in 0..g.n {
            assert!(c.iter().any(|&k| g.get(b, k) <= rc), "base {b} uncovered");
        }
        let sub = restrict_geodesics(&g, &c);
        assert_eq!(sub.get(1, 2), g.get(c[1], c[2]));
    }
}
