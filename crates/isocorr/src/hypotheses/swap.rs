//! Part swaps: a local search after the choice that repairs a map whose
//! left and right limbs are exchanged while the rest of it is right.
//!
//! A whole-body mirror image is one of the starts ([`super::starts`]) and
//! orientation sends it away, but a map that swaps only the two hind legs
//! keeps orientation almost everywhere (TOSCA horse14 → horse17:
//! handedness 0.909, correct maps 0.84–0.97), and its runner-up is the
//! whole-body flip, so the choice cannot mend it. The move, on the chosen
//! many-to-one map φ:
//!
//! 1. **Centre pairs**: source bases a, b whose images lie more than
//!    [`SwapOptions::apart_r`] r apart, ranked by what exchanging their two
//!    images costs in the E-step cost C under φ,
//!    C(a, φ(b)) + C(b, φ(a)) − C(a, φ(a)) − C(b, φ(b)) (then by (a, b)); the
//!    best [`SwapOptions::centre_pairs`]. Two swapped limbs' tips cost
//!    little to exchange back (isometry cannot tell them apart, which is
//!    how they got swapped), as do the tips of two right ones.
//! 2. **Candidates**: for each centre pair and radius ρ in
//!    [`SwapOptions::radii_r`] (× r), the source balls A, B of radius ρ about
//!    a and b (disjoint, together at most half the bases) exchange their
//!    image regions: each s in A goes to the target base within ρ + r of
//!    φ(b) of least d_iso against the bases outside A ∪ B, and B likewise
//!    about φ(a). No symmetry of either mesh is needed (the target's own
//!    mirror found by EM target → target keeps horse17's hind legs in place,
//!    so composing with it cannot undo the swap: tried first). Repeats are
//!    left out; the rest are ranked by D_iso (then by order) and the best
//!    [`SwapOptions::em_runs`] run EM from their map.
//! 3. **Acceptance** (strict and deterministic), for the best EM result
//!    (least D_iso, then candidate order) that preserves orientation,
//!    differs from φ and contradicts no anchor, and whose D_iso is less than
//!    [`SwapOptions::margin_r`] above φ's: with a vertex-level judge (the
//!    refinement of [`crate::refine`], run whenever the match refines: the
//!    same objective without the quantisation to target bases, and the map
//!    the result reports — except with a dense map, whose refined map is
//!    read from the dense map instead, so the judge's values then differ
//!    from the reported refinement), accepted when the judge's D_iso of its map is
//!    below the judge's D_iso of φ by more than [`SwapOptions::judge_gain`]
//!    of it; without one (no refinement),
//!    when its D_iso is strictly below φ's. (Accepting on a lower base D_iso
//!    alone even with a judge was measured and dropped: on cat1 → cat3 and
//!    victoria0 → victoria2 it made the refined map worse, docs/right-map.md.)
//!
//! Why a judge: the base-to-base D_iso cannot tell the swapped hind legs of
//! horse14 → horse17 from the right map (EM from the truth reaches 0.2997 r,
//! the swapped map 0.2989 r, while the true vertices themselves score
//! 0.249 r), because each base can only land on one of the target's bases,
//! about r apart; refined to mesh vertices the right map scores 0.1769 r and
//! the swapped one 0.1835 r. Measurements: docs/right-map.md.
//!
//! Cost: one E-step, the centre pairs (O(N²)), each candidate's placement
//! (O(|A ∪ B| · |region| · N)) and D_iso (O(N²)), one EM per kept
//! candidate, and, only when a candidate comes within the margin, two
//! refinements.

use super::{handedness, Problem};
use crate::assign::AssignError;
use crate::distortion::total_distortion;
use crate::em::{distortion_cost, EmOptions, EmResult, EmStart};
use crate::Parallelism;
use rayon::prelude::*;

/// Options of the part-swap search.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SwapOptions {
    /// Run it (default `true`).
    pub enabled: bool,
    /// Centre pairs tried (default 8).
    pub centre_pairs: usize,
    /// Centres' images at least this many r apart (default 3: an exchange
    /// of neighbours is a local reshuffle EM does itself).
    pub apart_r: f64,
    /// Ball radii, in r (default 2, 3, 4, 6).
    pub radii_r: Vec<f64>,
    /// Candidates that run EM (default 4).
    pub em_runs: usize,
    /// A candidate whose D_iso exceeds the chosen map's by less than this
    /// many r goes to the vertex-level judge (default 0.02, the choice's
    /// own ambiguity margin [`super::AMBIGUOUS_MARGIN_R`]).
    pub margin_r: f64,
    /// The judge must find the candidate's refined D_iso lower than the
    /// chosen map's by more than this fraction of it (default 0.01): a gain
    /// the refinement's own start-dependence could give is no evidence (on
    /// dog0 → dog4 a candidate refined 0.08 % lower had D_grd 0.230 → 0.258
    /// r; the accepted gains on the manifest are 3–13 %).
    pub judge_gain: f64,
    /// Skip the search when either mesh has more bases than this (EM per
    /// candidate grows as N³; default 300, where screening starts).
    pub up_to_bases: usize,
}

impl Default for SwapOptions {
    fn default() -> Self {
        SwapOptions {
            enabled: true,
            centre_pairs: 8,
            apart_r: 3.0,
            radii_r: vec![2.0, 3.0, 4.0, 6.0],
            em_runs: 4,
            margin_r: super::AMBIGUOUS_MARGIN_R,
            judge_gain: 0.01,
            up_to_bases: 300,
        }
    }
}

/// The vertex-level D_iso of a many-to-one base map (`target_of[s]`,
/// normalised units): the refinement's final D_iso from that map.
pub type Judge<'a> = &'a (dyn Fn(&[usize]) -> f64 + Sync);

/// What the search did (recorded in the result's confidence).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[allow(non_snake_case)]
pub struct SwapReport {
    /// Why it did not run, when it did not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub skipped: Option<&'static str>,
    /// Distinct candidates built.
    pub candidates: usize,
    /// EM runs from candidates.
    pub em_runs: usize,
    /// The best EM result's centres (source bases), radius / r and bases
    /// re-placed.
    pub best: Option<((usize, usize), f64, usize)>,
    /// Its D_iso / r.
    pub best_D_iso_r: Option<f64>,
    /// The chosen map's D_iso / r.
    pub chosen_D_iso_r: f64,
    /// The judge's D_iso / r of (chosen, best) when it was asked.
    pub judged_r: Option<(f64, f64)>,
    /// Whether the best candidate replaced the chosen map.
    pub accepted: bool,
    /// The rule that accepted it, or why nothing was.
    pub reason: String,
}

/// A candidate that ran EM.
#[derive(Debug, Clone)]
pub struct Swapped {
    /// Its EM result.
    pub em: EmResult,
    /// D_iso of its many-to-one map.
    pub d_iso: f64,
    /// Its handedness.
    pub handedness: Option<f64>,
    /// Centres, radius (r) and bases re-placed.
    pub cluster: ((usize, usize), f64, usize),
}

/// One exchange candidate: the chosen map with the images of the source
/// balls of radius `radius_r` r around bases `a` and `b` exchanged.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// The two centres (source bases), a < b.
    pub centres: (usize, usize),
    /// The balls' radius, in r.
    pub radius_r: f64,
    /// Source bases re-placed (both balls).
    pub moved: usize,
    /// Its map (target base of every source base) before EM.
    pub start: Vec<usize>,
    /// D_iso of `start`.
    pub d_iso: f64,
}

/// The exchange candidates of the module docs, in order (centre pairs by
/// their exchange cost, then radius), repeats left out.
pub fn exchange_candidates(p: &Problem, chosen: &[usize], opts: &SwapOptions) -> Vec<Candidate> {
    let (gs, gt, r) = (p.gs, p.gt, p.radius);
    let ns = gs.n;
    let pairs: Vec<(usize, usize)> = chosen.iter().copied().enumerate().collect();
    let cost = distortion_cost(gs, gt, &pairs, Parallelism::Sequential);
    // the cost of exchanging two bases' images, against the rest of the map
    let mut centre_pairs: Vec<(f64, usize, usize)> = Vec::new();
    for a in 0..ns {
        for b in a + 1..ns {
            let (ta, tb) = (chosen[a], chosen[b]);
            if gt.get(ta, tb) <= opts.apart_r * r {
                continue;
            }
            let delta = cost.get(a, tb) + cost.get(b, ta) - cost.get(a, ta) - cost.get(b, tb);
            centre_pairs.push((delta, a, b));
        }
    }
    centre_pairs.sort_by(|x, y| x.0.total_cmp(&y.0).then((x.1, x.2).cmp(&(y.1, y.2))));
    centre_pairs.truncate(opts.centre_pairs);
    let mut seen = std::collections::HashSet::new();
    let mut out = Vec::new();
    for &(_, a, b) in &centre_pairs {
        for &rho in &opts.radii_r {
            let d = rho * r;
            let ball = |c: usize| (0..ns).filter(|&s| gs.get(c, s) <= d).collect::<Vec<_>>();
            let (ba, bb) = (ball(a), ball(b));
            if ba.iter().any(|s| bb.contains(s)) || 2 * (ba.len() + bb.len()) > ns {
                continue;
            }
            let mut inside = vec![false; ns];
            ba.iter().chain(&bb).for_each(|&s| inside[s] = true);
            let rest: Vec<(usize, usize)> =
                pairs.iter().copied().filter(|q| !inside[q.0]).collect();
            // each ball re-placed inside the other's image region by d_iso
            // against the bases outside both
            let place = |s: usize, around: usize| {
                (0..gt.n)
                    .filter(|&t| gt.get(t, around) <= d + r)
                    .map(|t| {
                        let (rs, rt) = (gs.row(s), gt.row(t));
                        let c: f64 = rest.iter().map(|&(l, m)| (rs[l] - rt[m]).abs()).sum();
                        (c, t)
                    })
                    .min_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)))
                    .map_or(chosen[s], |(_, t)| t)
            };
            let mut start = chosen.to_vec();
            for &s in &ba {
                start[s] = place(s, chosen[b]);
            }
            for &s in &bb {
                start[s] = place(s, chosen[a]);
            }
            if !seen.insert(start.clone()) {
                continue;
            }
            let sp: Vec<(usize, usize)> = start.iter().copied().enumerate().collect();
            out.push(Candidate {
                centres: (a, b),
                radius_r: rho,
                moved: ba.len() + bb.len(),
                d_iso: total_distortion(gs, gt, &sp),
                start,
            });
        }
    }
    out
}

/// The part-swap search (module docs) on the chosen map `chosen_em` whose
/// D_iso is `chosen_d_iso`: the accepted candidate (`None` when none was)
/// and the report. Deterministic for any thread count.
pub fn part_swap(
    p: &Problem,
    chosen_em: &EmResult,
    chosen_d_iso: f64,
    em: &EmOptions,
    opts: &SwapOptions,
    judge: Option<Judge>,
    par: Parallelism,
) -> Result<(Option<Swapped>, SwapReport), AssignError> {
    let r = p.radius;
    let mut report = SwapReport {
        skipped: None,
        candidates: 0,
        em_runs: 0,
        best: None,
        best_D_iso_r: None,
        chosen_D_iso_r: chosen_d_iso / r,
        judged_r: None,
        accepted: false,
        reason: String::new(),
    };
    if p.gs.n.max(p.gt.n) > opts.up_to_bases {
        report.skipped = Some("more bases than the part-swap search's limit");
        report.reason = "not run".into();
        return Ok((None, report));
    }
    let targets = |m: &crate::mesh::BaseMap| m.pairs.iter().map(|q| q.1.idx()).collect::<Vec<_>>();
    let chosen = targets(&chosen_em.many_to_one);
    let mut cands = exchange_candidates(p, &chosen, opts);
    report.candidates = cands.len();
    // stable: ties keep the candidates' order
    cands.sort_by(|x, y| x.d_iso.total_cmp(&y.d_iso));
    cands.truncate(opts.em_runs);
    report.em_runs = cands.len();
    let triangles = super::base_triangles(p.source_nbhd);
    let anchors = &p.steering.anchors;
    let one = |c: &Candidate| -> Result<Swapped, AssignError> {
        let e = crate::em::run_steered(
            p.gs,
            p.gt,
            p.source_nbhd,
            p.target_nbhd,
            EmStart::Map(&c.start),
            anchors,
            em,
            Parallelism::Sequential,
        )?;
        let t = targets(&e.many_to_one);
        let pairs: Vec<(usize, usize)> = t.iter().copied().enumerate().collect();
        Ok(Swapped {
            d_iso: total_distortion(p.gs, p.gt, &pairs),
            handedness: handedness(&triangles, p.source_frames, p.target_frames, &t),
            cluster: (c.centres, c.radius_r, c.moved),
            em: e,
        })
    };
    let runs: Vec<Swapped> = match par {
        Parallelism::Sequential => cands.iter().map(one).collect::<Result<_, _>>()?,
        Parallelism::Rayon => cands.par_iter().map(one).collect::<Result<_, _>>()?,
    };
    let best = runs
        .into_iter()
        .filter(|s| {
            s.handedness.is_some_and(|h| h > 0.5)
                && s.em.many_to_one != chosen_em.many_to_one
                && super::anchor_conflicts(p.gs, p.gt, &targets(&s.em.many_to_one), anchors, r) == 0
        })
        .reduce(|a, b| if b.d_iso < a.d_iso { b } else { a });
    let Some(best) = best else {
        report.reason = if report.candidates == 0 {
            "no candidate: no two regions' images could be exchanged".into()
        } else {
            "no candidate's EM kept orientation and left the chosen map".into()
        };
        return Ok((None, report));
    };
    report.best = Some(best.cluster);
    report.best_D_iso_r = Some(best.d_iso / r);
    if best.d_iso >= chosen_d_iso + opts.margin_r * r {
        report.reason = format!(
            "its D_iso exceeds the chosen map's by {:.4} r, not less than {} r",
            (best.d_iso - chosen_d_iso) / r,
            opts.margin_r
        );
        return Ok((None, report));
    }
    let Some(judge) = judge else {
        report.accepted = best.d_iso < chosen_d_iso;
        report.reason = if report.accepted {
            "no vertex-level judge (no refinement), and its D_iso is below the chosen map's".into()
        } else {
            "no vertex-level judge (no refinement), and its D_iso is not below the chosen map's"
                .into()
        };
        return Ok((report.accepted.then_some(best), report));
    };
    let t = targets(&best.em.many_to_one);
    let (jc, jb) = par.join(|| judge(&chosen), || judge(&t));
    report.judged_r = Some((jc / r, jb / r));
    let accepted = jb < jc * (1.0 - opts.judge_gain);
    let verdict = if accepted {
        "less".to_string()
    } else {
        format!("not {} % less", 100.0 * opts.judge_gain)
    };
    report.reason = format!(
        "D_iso {:+.4} r against the chosen map's (within {} r); refined to vertices it distorts {verdict} ({:.4} r against {:.4} r)",
        (best.d_iso - chosen_d_iso) / r,
        opts.margin_r,
        jb / r,
        jc / r
    );
    report.accepted = accepted;
    Ok((report.accepted.then_some(best), report))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::geodesic::{BaseGeodesics, GeodesicSolver};
    use crate::hypotheses::{BaseFrames, Steering};
    use crate::mesh::VertexId;
    use crate::sampling::testing::Prepared;
    use crate::sampling::{Sample, Spacing};
    use crate::spectral::{embed, Embedding};

    /// The creature in two poses, sampled and measured as a match does,
    /// with the target bases' fields kept (ground truth and the judge).
    pub(crate) struct Fixture {
        pub(crate) pt: Prepared,
        pub(crate) ss: Sample,
        pub(crate) st: Sample,
        pub(crate) gs: BaseGeodesics,
        pub(crate) gt: BaseGeodesics,
        es: Embedding,
        et: Embedding,
        pub(crate) sf: BaseFrames,
        pub(crate) tf: BaseFrames,
        steering: Steering,
    }

    impl Fixture {
        pub(crate) fn new(a: u32, b: u32) -> Self {
            let (ps, pt) = (Prepared::creature(a), Prepared::creature(b));
            let ss = ps.sample(Spacing::Radius(0.07));
            let st = pt.sample(Spacing::Radius(ss.radius));
            let gs = ps.base_geodesics(&ss);
            let gt = BaseGeodesics::compute(
                &pt.adjacency,
                &st.bases,
                pt.diameter,
                true,
                Parallelism::Rayon,
            );
            let opts = Default::default();
            let (es, et) = (embed(&gs, &opts).unwrap(), embed(&gt, &opts).unwrap());
            let frames = |p: &Prepared, s: &Sample| {
                let (n, _) = crate::geometry::oriented_vertex_normals(&p.mesh);
                BaseFrames {
                    points: s.bases.iter().map(|b| p.mesh.positions[b.idx()]).collect(),
                    normals: s.bases.iter().map(|b| n[b.idx()]).collect(),
                }
            };
            let (sf, tf) = (frames(&ps, &ss), frames(&pt, &st));
            Fixture {
                pt,
                ss,
                st,
                gs,
                gt,
                es,
                et,
                sf,
                tf,
                steering: Steering::default(),
            }
        }

        pub(crate) fn problem(&self) -> Problem<'_> {
            Problem {
                gs: &self.gs,
                gt: &self.gt,
                source_nbhd: &self.ss.neighbourhoods,
                target_nbhd: &self.st.neighbourhoods,
                es: &self.es,
                et: &self.et,
                source_frames: &self.sf,
                target_frames: &self.tf,
                radius: self.ss.radius,
                steering: &self.steering,
            }
        }

        /// The target base nearest (geodesically) to target vertex `v`.
        pub(crate) fn nearest_base(&self, v: usize) -> usize {
            let f = self.gt.fields.as_ref().unwrap();
            (0..f.len())
                .min_by(|&x, &y| f[x][v].total_cmp(&f[y][v]).then(x.cmp(&y)))
                .unwrap()
        }

        /// Mean ground-truth error of a many-to-one base map, in r (the
        /// identity is the true vertex map).
        pub(crate) fn d_grd_r(&self, target_of: &[usize]) -> f64 {
            let f = self.gt.fields.as_ref().unwrap();
            let sum: f64 = target_of
                .iter()
                .zip(&self.ss.bases)
                .map(|(&t, v)| f[t][v.idx()] as f64 / self.gt.diameter)
                .sum();
            sum / target_of.len() as f64 / self.ss.radius
        }

        pub(crate) fn em_from(&self, start: &[usize], em: &EmOptions) -> EmResult {
            crate::em::run_steered(
                &self.gs,
                &self.gt,
                &self.ss.neighbourhoods,
                &self.st.neighbourhoods,
                EmStart::Map(start),
                &[],
                em,
                Parallelism::Sequential,
            )
            .unwrap()
        }

        /// The refinement's final D_iso of a base map (the pipeline's judge).
        pub(crate) fn judge(&self, target_of: &[usize]) -> f64 {
            let solver = GeodesicSolver::dijkstra(&self.pt.adjacency);
            let start: Vec<VertexId> = target_of.iter().map(|&t| self.st.bases[t]).collect();
            let input = crate::refine::RefineInput {
                solver: &solver,
                target_bases: &self.st.bases,
                target_geodesics: &self.gt,
                source_geodesics: &self.gs,
                start: &start,
                radius: self.ss.radius,
            };
            let r = crate::refine::refine(input, &Default::default(), Parallelism::Sequential);
            *r.d_iso_history.last().unwrap()
        }
    }

    pub(crate) fn targets(m: &crate::mesh::BaseMap) -> Vec<usize> {
        m.pairs.iter().map(|q| q.1.idx()).collect()
    }

    /// The creature's rest pose: hind legs at x ≈ −0.42, y = ±0.15, below
    /// the body (z < 0.75); a base's side is the sign of y there.
    fn hind_leg_side(v: usize) -> Option<bool> {
        let rest = crate::synth::creature(&crate::synth::Pose::rest());
        let [x, y, z] = rest.positions[v];
        (x < -0.25 && z < 0.75).then_some(y > 0.0)
    }

    /// EM that keeps its start: on the creature (nearly isometric, hind legs
    /// 0.3 apart) full EM from a map with swapped hind legs puts them back
    /// by itself, so the tests hold EM still to see what the candidates
    /// alone repair; on horse14 → horse17 EM keeps the swap (the real-data
    /// test in tests/right_map.rs).
    pub(crate) fn still() -> EmOptions {
        EmOptions {
            max_iters: 0,
            ..Default::default()
        }
    }

    /// The right map (EM from the truth) and the same map with the two hind
    /// legs exchanged by the creature's mirror (y → −y in the rest pose),
    /// as the EM result of that start under [`still`].
    pub(crate) fn right_and_swapped(fx: &Fixture) -> (EmResult, EmResult) {
        let truth: Vec<usize> = fx
            .ss
            .bases
            .iter()
            .map(|v| fx.nearest_base(v.idx()))
            .collect();
        let right = fx.em_from(&truth, &EmOptions::default());
        let rest = crate::synth::creature(&crate::synth::Pose::rest());
        let mirror_vertex = |v: usize| {
            let [x, y, z] = rest.positions[v];
            let d = |q: &[f64; 3]| (q[0] - x).powi(2) + (q[1] + y).powi(2) + (q[2] - z).powi(2);
            (0..rest.positions.len())
                .min_by(|&a, &b| d(&rest.positions[a]).total_cmp(&d(&rest.positions[b])))
                .unwrap()
        };
        let mut swapped = targets(&right.many_to_one);
        for (s, v) in fx.ss.bases.iter().enumerate() {
            if hind_leg_side(v.idx()).is_some() {
                swapped[s] = fx.nearest_base(mirror_vertex(v.idx()));
            }
        }
        (right, fx.em_from(&swapped, &still()))
    }

    #[test]
    fn the_part_swap_repairs_swapped_hind_legs() {
        let fx = Fixture::new(1, 4);
        let p = fx.problem();
        let (right, swapped) = right_and_swapped(&fx);
        let (dr, ds) = (
            fx.d_grd_r(&targets(&right.many_to_one)),
            fx.d_grd_r(&targets(&swapped.many_to_one)),
        );
        // the case: the legs are swapped, and EM (held still) keeps them so:
        // what the choice hands over without the move
        assert!(
            ds > dr + 0.3,
            "not swapped: D_grd {ds:.3} r against {dr:.3} r"
        );
        assert_eq!(
            fx.em_from(&targets(&swapped.many_to_one), &still())
                .many_to_one,
            swapped.many_to_one
        );
        let pairs: Vec<(usize, usize)> = targets(&swapped.many_to_one)
            .into_iter()
            .enumerate()
            .collect();
        let d_iso = total_distortion(&fx.gs, &fx.gt, &pairs);
        let judge = |t: &[usize]| fx.judge(t);
        let (fixed, report) = part_swap(
            &p,
            &swapped,
            d_iso,
            &still(),
            &SwapOptions::default(),
            Some(&judge),
            Parallelism::Rayon,
        )
        .unwrap();
        let fixed = fixed.unwrap_or_else(|| panic!("not repaired: {report:?}"));
        assert!(report.accepted);
        let df = fx.d_grd_r(&targets(&fixed.em.many_to_one));
        assert!(
            df < dr + 0.1,
            "D_grd {df:.3} r after the move, the right map's {dr:.3} r ({report:?})"
        );
        // no hind-leg base left on the other leg
        let f = fx.gt.fields.as_ref().unwrap();
        for (s, &t) in targets(&fixed.em.many_to_one).iter().enumerate() {
            let v = fx.ss.bases[s].idx();
            if hind_leg_side(v).is_some() {
                let err = f[t][v] as f64 / fx.gt.diameter / fx.ss.radius;
                assert!(err < 3.0, "base {s} still {err:.2} r off ({report:?})");
            }
        }
    }

    #[test]
    fn the_part_swap_is_the_same_for_any_thread_count_and_keeps_a_right_map() {
        let fx = Fixture::new(1, 4);
        let p = fx.problem();
        let (right, swapped) = right_and_swapped(&fx);
        let judge = |t: &[usize]| fx.judge(t);
        for em in [&swapped, &right] {
            let pairs: Vec<(usize, usize)> =
                targets(&em.many_to_one).into_iter().enumerate().collect();
            let d_iso = total_distortion(&fx.gs, &fx.gt, &pairs);
            let run = |par| {
                let (s, r) = part_swap(
                    &p,
                    em,
                    d_iso,
                    &still(),
                    &SwapOptions::default(),
                    Some(&judge),
                    par,
                )
                .unwrap();
                (s.map(|s| (s.em, s.d_iso, s.handedness, s.cluster)), r)
            };
            let (a, b) = (run(Parallelism::Sequential), run(Parallelism::Rayon));
            assert_eq!(a, b);
        }
        // from the right map, nothing is accepted that is worse
        let pairs: Vec<(usize, usize)> = targets(&right.many_to_one)
            .into_iter()
            .enumerate()
            .collect();
        let d_iso = total_distortion(&fx.gs, &fx.gt, &pairs);
        let (s, report) = part_swap(
            &p,
            &right,
            d_iso,
            &EmOptions::default(),
            &SwapOptions::default(),
            Some(&judge),
            Parallelism::Rayon,
        )
        .unwrap();
        if let Some(s) = s {
            let d = fx.d_grd_r(&targets(&s.em.many_to_one));
            assert!(
                d < fx.d_grd_r(&targets(&right.many_to_one)) + 0.1,
                "{report:?}"
            );
        }
    }
}
