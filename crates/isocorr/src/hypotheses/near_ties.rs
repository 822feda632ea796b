//! Near ties judged at vertex level: the choice among orientation-preserving
//! hypotheses whose base-to-base D_iso is all but equal (issue 11).
//!
//! The ranking ([`super::ranking`]) picks the least D_iso, but between two
//! maps within a few thousandths of r of each other that difference is
//! noise of the sampling: every base must land on one of the target's
//! bases, about r apart. On TOSCA horse14 → horse17 the right map was
//! hypotheses #1, #5, #11, #40 at 0.29966 r against the chosen (hind legs
//! swapped) 0.29891 r, within 1 r mean distance of it, so the runner-up
//! rule ([`super::DIFFERENT_MAPS_R`]) did not even report it.
//!
//! The rule, after the choice and before the part-swap search:
//!
//! 1. **Contenders**: down the ranking, the hypotheses that preserve
//!    orientation (unless reflections are allowed), contradict no anchor,
//!    have D_iso less than [`NearTieOptions::margin_r`] r above the chosen
//!    one's, whose many-to-one map sends some base more than
//!    [`NearTieOptions::apart_r`] r from the chosen map's image (another
//!    placement of a part, not a reshuffle of neighbouring bases) while
//!    lying within [`DIFFERENT_MAPS_R`] r of it on average (a part, not the
//!    whole body: a substantially different map is the runner-up, which
//!    makes the verdict `ambiguous` and goes to the dense tie-break), and
//!    that differ from every contender before them; at most
//!    [`NearTieOptions::most`].
//!
//! Judging the far maps too was measured and dropped (docs/right-map.md):
//! it mended faust012 → faust063 and scape000 → scape020 (whole-body turns
//! and flips, 4.2 r away) but turned remeshed-faust, FAUST 017 → 020 and
//! TOSCA gorilla1 → gorilla14 into whole-body flips (refined D_grd 1.1 →
//! 4.2, 0.53 → 4.87 and 0.42 → 5.46 r), each by a judged gain of 4–14 %.
//! 2. **Judge**: each contender's map and the chosen map are refined to
//!    mesh vertices (the refinement of [`crate::refine`], which the match
//!    runs on the winner anyway: the same objective without the
//!    quantisation) and scored by the refinement's final D_iso.
//! 3. **Choice**: the contender of least refined D_iso (ties by ranking)
//!    replaces the chosen map when its refined D_iso is below the chosen
//!    map's by more than [`NearTieOptions::gain`] of it; otherwise nothing
//!    changes. Without refinement (no judge) nothing is judged.
//!
//! Deterministic for any thread count: the contenders are judged one after
//! the other in ranking order (each refinement is itself deterministic).

use super::{map_distance, Hypothesis, Problem, DIFFERENT_MAPS_R};
use crate::hypotheses::swap::Judge;

/// Options of the near-tie judge.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NearTieOptions {
    /// Run it (default `true`).
    pub enabled: bool,
    /// A hypothesis is a contender when its D_iso exceeds the chosen map's
    /// by less than this many r (default 0.02, the choice's own ambiguity
    /// margin [`super::AMBIGUOUS_MARGIN_R`]).
    pub margin_r: f64,
    /// The winner's refined D_iso must be lower than the chosen map's by
    /// more than this fraction of it (default 0.01, as the part-swap
    /// judge's [`super::swap::SwapOptions::judge_gain`]).
    pub gain: f64,
    /// A contender's map must send some source base more than this many r
    /// (target geodesic) from where the chosen map sends it (default 3, as
    /// the part-swap search's [`super::swap::SwapOptions::apart_r`]): maps
    /// that differ only by neighbouring bases are a local reshuffle, whose
    /// refined values differ by the refinement's own start-dependence.
    /// Measured on manifests/paper.csv (docs/right-map.md): reshuffles move
    /// no base more than 1.0–3.0 r, swapped limbs and turned bodies 8–14 r,
    /// and judging reshuffles changed 9 pairs, 2 for the worse by 0.05 and
    /// 0.10 r refined D_grd.
    pub apart_r: f64,
    /// Most contenders judged (default 4): each costs one refinement.
    pub most: usize,
}

impl Default for NearTieOptions {
    fn default() -> Self {
        NearTieOptions {
            enabled: true,
            margin_r: super::AMBIGUOUS_MARGIN_R,
            gain: 0.01,
            apart_r: 3.0,
            most: 4,
        }
    }
}

/// One judged map.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[allow(non_snake_case)]
pub struct Judged {
    /// Its hypothesis index.
    pub hypothesis: usize,
    /// Its many-to-one D_iso / r.
    pub D_iso_r: f64,
    /// Its refined D_iso / r (the judge's value).
    pub refined_D_iso_r: f64,
    /// Mean target geodesic between its many-to-one map and the chosen
    /// one's, / r (0 for the chosen map itself).
    pub distance_r: f64,
    /// The largest target geodesic between the two maps' images of one
    /// source base, / r (0 for the chosen map itself).
    pub max_displacement_r: f64,
}

/// What the near-tie judge did (recorded in the result's confidence).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NearTieReport {
    /// The choice before the judge (hypothesis index).
    pub chosen_before: usize,
    /// The chosen map as judged (before the judge).
    pub chosen: Judged,
    /// The contenders as judged, in ranking order.
    pub contenders: Vec<Judged>,
    /// The hypothesis now chosen (== `chosen_before` unless replaced).
    pub winner: usize,
    /// Whether a contender replaced the choice.
    pub replaced: bool,
    /// The judged gain of the winner, a fraction of the chosen map's
    /// refined D_iso (0 when nothing replaced it).
    pub gain: f64,
    /// The rule that decided, in words.
    pub reason: String,
}

/// The many-to-one map of `h` as the target base of each source base.
fn targets(h: &Hypothesis) -> Vec<usize> {
    h.em.many_to_one.pairs.iter().map(|q| q.1.idx()).collect()
}

/// The largest target geodesic (normalised) between the images `a` and
/// `b` give one source base.
fn max_displacement(p: &Problem, a: &Hypothesis, b: &Hypothesis) -> f64 {
    a.em.many_to_one
        .pairs
        .iter()
        .zip(&b.em.many_to_one.pairs)
        .map(|(x, y)| p.gt.get(x.1.idx(), y.1.idx()))
        .fold(0.0, f64::max)
}

/// The contenders of the module docs, in ranking order (`order`: a
/// ranking of `hyps` whose first entry is the chosen hypothesis).
pub fn contenders(
    p: &Problem,
    hyps: &[Hypothesis],
    order: &[usize],
    allow_reflection: bool,
    opts: &NearTieOptions,
) -> Vec<usize> {
    let Some(&c) = order.first() else {
        return Vec::new();
    };
    let limit = hyps[c].D_iso + opts.margin_r * p.radius;
    let mut maps = vec![&hyps[c].em.many_to_one];
    let mut out = Vec::new();
    for &i in &order[1..] {
        if out.len() >= opts.most {
            break;
        }
        let h = &hyps[i];
        // (skipped, not a stop: the ranking puts reversing and
        // anchor-contradicting maps after the rest whatever their D_iso)
        if h.D_iso >= limit
            || (!allow_reflection && !h.preserves_orientation())
            || h.anchor_conflicts > 0
            || max_displacement(p, &hyps[c], h) <= opts.apart_r * p.radius
            || map_distance(p.gt, &hyps[c].em.many_to_one, &h.em.many_to_one)
                > DIFFERENT_MAPS_R * p.radius
            || maps.contains(&&h.em.many_to_one)
        {
            continue;
        }
        maps.push(&h.em.many_to_one);
        out.push(i);
    }
    out
}

/// Judge the near ties of the chosen hypothesis `order[0]` (module docs):
/// the hypothesis to choose and the report. `None` when there was no
/// contender (nothing was refined).
pub fn judge_near_ties(
    p: &Problem,
    hyps: &[Hypothesis],
    order: &[usize],
    allow_reflection: bool,
    opts: &NearTieOptions,
    judge: Judge,
) -> Option<(usize, NearTieReport)> {
    let list = contenders(p, hyps, order, allow_reflection, opts);
    if list.is_empty() {
        return None;
    }
    let r = p.radius;
    let c = order[0];
    let judged = |i: usize| Judged {
        hypothesis: i,
        D_iso_r: hyps[i].D_iso / r,
        refined_D_iso_r: judge(&targets(&hyps[i])) / r,
        distance_r: map_distance(p.gt, &hyps[c].em.many_to_one, &hyps[i].em.many_to_one) / r,
        max_displacement_r: max_displacement(p, &hyps[c], &hyps[i]) / r,
    };
    let chosen = judged(c);
    let contenders: Vec<Judged> = list.into_iter().map(judged).collect();
    // least refined D_iso; ties keep the ranking's order
    let best = contenders
        .iter()
        .copied()
        .reduce(|a, b| {
            if b.refined_D_iso_r < a.refined_D_iso_r {
                b
            } else {
                a
            }
        })
        .expect("at least one contender");
    let gain = 1.0 - best.refined_D_iso_r / chosen.refined_D_iso_r;
    let replaced = best.refined_D_iso_r < chosen.refined_D_iso_r * (1.0 - opts.gain);
    let reason = if replaced {
        format!(
            "#{} (D_iso {:.4} r, {:.4} r above the chosen #{c}) refined to {:.4} r against {:.4} r: {:.1} % lower, more than {} %",
            best.hypothesis,
            best.D_iso_r,
            best.D_iso_r - chosen.D_iso_r,
            best.refined_D_iso_r,
            chosen.refined_D_iso_r,
            100.0 * gain,
            100.0 * opts.gain
        )
    } else {
        format!(
            "the best of {} contender(s), #{}, refined to {:.4} r against the chosen #{c}'s {:.4} r: not more than {} % lower",
            contenders.len(),
            best.hypothesis,
            best.refined_D_iso_r,
            chosen.refined_D_iso_r,
            100.0 * opts.gain
        )
    };
    let winner = if replaced { best.hypothesis } else { c };
    Some((
        winner,
        NearTieReport {
            chosen_before: c,
            chosen,
            contenders,
            winner,
            replaced,
            gain: if replaced { gain } else { 0.0 },
            reason,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::distortion::total_distortion;
    use crate::em::EmResult;
    use crate::hypotheses::swap::tests::{right_and_swapped, targets, Fixture};
    use crate::hypotheses::{handedness, Start, StartFrom};

    fn hypothesis(fx: &Fixture, em: &EmResult, pattern: u32) -> Hypothesis {
        let t = targets(&em.many_to_one);
        let pairs: Vec<(usize, usize)> = t.iter().copied().enumerate().collect();
        let tris = crate::hypotheses::base_triangles(&fx.ss.neighbourhoods);
        Hypothesis {
            start: Start {
                from: StartFrom::Spectral,
                pattern,
                exchange: None,
            },
            sign_cost: 0.0,
            em: em.clone(),
            D_iso: total_distortion(&fx.gs, &fx.gt, &pairs),
            handedness: handedness(&tris, &fx.sf, &fx.tf, &t),
            anchor_conflicts: 0,
        }
    }

    /// The creature with its hind legs swapped (EM held still) ranked first
    /// and the right map second, as the sampling's noise ranked them on
    /// horse14 → horse17: the right map is a contender (within the margin,
    /// its hind-leg bases far from the swapped map's) and the refinement
    /// prefers it, so it replaces the choice.
    #[test]
    fn a_near_tie_with_swapped_legs_is_decided_at_vertex_level() {
        let fx = Fixture::new(1, 4);
        let p = fx.problem();
        let (right, swapped) = right_and_swapped(&fx);
        let hyps = vec![hypothesis(&fx, &swapped, 1), hypothesis(&fx, &right, 2)];
        let r = p.radius;
        // the case: a near tie (the right map distorts less here, by less
        // than the margin, or more) between maps a part apart
        assert!(hyps[1].D_iso < hyps[0].D_iso + 0.02 * r, "{hyps:?}");
        assert!(hyps.iter().all(|h| h.preserves_orientation()));
        let opts = NearTieOptions::default();
        assert_eq!(contenders(&p, &hyps, &[0, 1], false, &opts), vec![1]);
        let judge = |t: &[usize]| fx.judge(t);
        let (winner, report) =
            judge_near_ties(&p, &hyps, &[0, 1], false, &opts, &judge).expect("a contender");
        assert!(report.replaced, "{report:?}");
        assert_eq!(winner, 1);
        assert!(report.contenders[0].max_displacement_r > opts.apart_r);
        assert!(report.gain > opts.gain);
        // and the right map, chosen, is kept against the swapped one (which
        // may not even come within the margin of it)
        let back = judge_near_ties(&p, &hyps, &[1, 0], false, &opts, &judge);
        assert_eq!(back.as_ref().map_or(1, |b| b.0), 1, "{back:?}");
    }

    /// What is not a contender: a map beyond the margin, a mirror image,
    /// one that contradicts an anchor, a reshuffle of neighbouring bases;
    /// and a judged gain of less than `gain` replaces nothing.
    #[test]
    fn contenders_are_near_orientation_keeping_part_placements() {
        let fx = Fixture::new(1, 4);
        let p = fx.problem();
        let (right, swapped) = right_and_swapped(&fx);
        let (s, r) = (hypothesis(&fx, &swapped, 1), hypothesis(&fx, &right, 2));
        let opts = NearTieOptions::default();
        let with = |f: &dyn Fn(&mut Hypothesis)| {
            let mut c = r.clone();
            f(&mut c);
            contenders(&p, &[s.clone(), c], &[0, 1], false, &opts)
        };
        assert_eq!(with(&|_| {}), vec![1]);
        assert!(with(&|c| c.D_iso = s.D_iso + 0.02 * p.radius).is_empty());
        assert!(with(&|c| c.handedness = Some(0.2)).is_empty());
        assert!(with(&|c| c.anchor_conflicts = 1).is_empty());
        // reflections allowed: a mirror image competes
        let mut m = r.clone();
        m.handedness = Some(0.2);
        assert_eq!(
            contenders(&p, &[s.clone(), m], &[0, 1], true, &opts),
            vec![1]
        );
        // the whole body mirrored (y → −y in the rest pose), its handedness
        // set high: more than DIFFERENT_MAPS_R away on average, so it is the
        // runner-up's business, not a near tie's
        let rest = crate::synth::creature(&crate::synth::Pose::rest());
        let mirrored: Vec<usize> = fx
            .ss
            .bases
            .iter()
            .map(|v| {
                let [x, y, z] = rest.positions[v.idx()];
                let d = |q: &[f64; 3]| (q[0] - x).powi(2) + (q[1] + y).powi(2) + (q[2] - z).powi(2);
                let w = (0..rest.positions.len())
                    .min_by(|&a, &b| d(&rest.positions[a]).total_cmp(&d(&rest.positions[b])))
                    .unwrap();
                fx.nearest_base(w)
            })
            .collect();
        let mut far = r.clone();
        far.em.many_to_one = crate::mesh::BaseMap::from_targets(&mirrored);
        far.handedness = Some(0.9);
        let fd = map_distance(&fx.gt, &s.em.many_to_one, &far.em.many_to_one);
        assert!(fd > DIFFERENT_MAPS_R * p.radius, "mirror only {fd}");
        assert!(contenders(&p, &[s.clone(), far], &[0, 1], false, &opts).is_empty());
        // the swapped map with one base moved to a neighbouring target base
        let mut t = targets(&swapped.many_to_one);
        let near = (0..fx.gt.n)
            .filter(|&j| j != t[0])
            .min_by(|&a, &b| fx.gt.get(t[0], a).total_cmp(&fx.gt.get(t[0], b)))
            .unwrap();
        t[0] = near;
        let mut reshuffle = s.clone();
        reshuffle.em.many_to_one = crate::mesh::BaseMap::from_targets(&t);
        assert!(contenders(&p, &[s.clone(), reshuffle], &[0, 1], false, &opts).is_empty());
        // the same map twice is judged once
        assert_eq!(
            contenders(
                &p,
                &[s.clone(), r.clone(), r.clone()],
                &[0, 1, 2],
                false,
                &opts
            ),
            vec![1]
        );
        // a judged gain of 0.5 %: kept
        let ts = targets(&swapped.many_to_one);
        let judge = |t: &[usize]| if t == ts.as_slice() { 1.0 } else { 0.995 };
        let hyps = [s.clone(), r.clone()];
        let (w, report) = judge_near_ties(&p, &hyps, &[0, 1], false, &opts, &judge).unwrap();
        assert_eq!(w, 0);
        assert!(!report.replaced && report.gain == 0.0, "{report:?}");
    }

    /// The judge's refinement on one thread and on all: the same report.
    #[test]
    fn the_near_tie_judge_is_the_same_for_any_thread_count() {
        let fx = Fixture::new(1, 4);
        let p = fx.problem();
        let (right, swapped) = right_and_swapped(&fx);
        let hyps = vec![hypothesis(&fx, &swapped, 1), hypothesis(&fx, &right, 2)];
        let fx = &fx;
        let judge_with = |par: crate::Parallelism| {
            move |t: &[usize]| {
                let solver = crate::geodesic::GeodesicSolver::dijkstra(&fx.pt.adjacency);
                let start: Vec<crate::mesh::VertexId> = t.iter().map(|&b| fx.st.bases[b]).collect();
                let input = crate::refine::RefineInput {
                    solver: &solver,
                    target_bases: &fx.st.bases,
                    target_geodesics: &fx.gt,
                    source_geodesics: &fx.gs,
                    start: &start,
                    radius: fx.ss.radius,
                };
                crate::refine::refine(input, &Default::default(), par).d_iso()
            }
        };
        let (one, all) = (
            judge_with(crate::Parallelism::Sequential),
            judge_with(crate::Parallelism::Rayon),
        );
        let opts = NearTieOptions::default();
        assert_eq!(
            judge_near_ties(&p, &hyps, &[0, 1], false, &opts, &one),
            judge_near_ties(&p, &hyps, &[0, 1], false, &opts, &all)
        );
    }
}
