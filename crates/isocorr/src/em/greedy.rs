//! Greedy many-to-one refinement (SPEC §7, M-step part 2).

use crate::distortion::d_iso;
use crate::geodesic::BaseGeodesics;
use crate::mesh::BaseId;

/// Refine a complete map (`target_of[s]` for every source base s) in place
/// and return the number of sweeps run.
///
/// For each source s_i (in order) with target t_j, the candidates are the
/// target neighbourhoods W(t_r) of the targets of its source neighbours
/// W(s_i); the best candidate t_n replaces t_j when its d_iso is lower, and
/// then every other source matched to t_n takes the freed t_j if that
/// lowers its d_iso. d_iso always uses the current map. Each accepted move
/// lowers D_iso (it changes D_iso by 2/|φ| times the change of that pair's
/// d_iso), so sweeps stop as soon as one changes nothing.
pub fn refine(
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    source_nbhd: &[Vec<BaseId>],
    target_nbhd: &[Vec<BaseId>],
    target_of: &mut [usize],
    max_sweeps: usize,
) -> usize {
    refine_fixed(gs, gt, source_nbhd, target_nbhd, target_of, &[], max_sweeps)
}

/// [`refine`] that never moves a source s with `fixed[s]` (user anchors):
/// it is neither refined itself nor handed a freed target by the swap-back
/// rule, though it still shapes everyone else's d_iso. `fixed` may be
/// shorter than the map (missing entries: free).
pub fn refine_fixed(
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    source_nbhd: &[Vec<BaseId>],
    target_nbhd: &[Vec<BaseId>],
    target_of: &mut [usize],
    fixed: &[bool],
    max_sweeps: usize,
) -> usize {
    let is_fixed = |s: usize| fixed.get(s).copied().unwrap_or(false);
    let ns = target_of.len();
    let mut pairs: Vec<(usize, usize)> = target_of.iter().copied().enumerate().collect();
    let mut candidates: Vec<usize> = Vec::new();
    let mut sweeps = 0;
    // A move must win by more than rounding noise, so sweeps terminate.
    const EPS: f64 = 1e-13;
    while sweeps < max_sweeps {
        sweeps += 1;
        let mut changed = false;
        for i in 0..ns {
            if is_fixed(i) {
                continue;
            }
            let tj = pairs[i].1;
            candidates.clear();
            for sp in &source_nbhd[i] {
                let tr = pairs[sp.idx()].1;
                candidates.extend(target_nbhd[tr].iter().map(|t| t.idx()));
            }
            candidates.sort_unstable();
            candidates.dedup();
            let current = d_iso(gs, gt, &pairs, i, tj);
            let mut best = (tj, current);
            for &t in &candidates {
                let d = d_iso(gs, gt, &pairs, i, t);
                if d < best.1 {
                    best = (t, d);
                }
            }
            let (tn, dn) = best;
            if tn == tj || dn >= current - EPS {
                continue;
            }
            pairs[i].1 = tn;
            changed = true;
            for sp in 0..ns {
                if sp != i
                    && !is_fixed(sp)
                    && pairs[sp].1 == tn
                    && d_iso(gs, gt, &pairs, sp, tj) < d_iso(gs, gt, &pairs, sp, tn) - EPS
                {
                    pairs[sp].1 = tj;
                }
            }
        }
        if !changed {
            break;
        }
    }
    for (t, p) in target_of.iter_mut().zip(&pairs) {
        *t = p.1;
    }
    sweeps
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::testing::Prepared;
    use crate::sampling::Spacing;

    /// D_iso of a complete map `target_of` (paper eq. 1).
    fn total(gs: &BaseGeodesics, gt: &BaseGeodesics, target_of: &[usize]) -> f64 {
        let pairs: Vec<(usize, usize)> = target_of.iter().copied().enumerate().collect();
        let sum: f64 = pairs
            .iter()
            .map(|&(s, t)| d_iso(gs, gt, &pairs, s, t))
            .sum();
        sum / pairs.len() as f64
    }

    /// Six bases evenly spaced on a segment, 0.2 apart: g(a, b) = |a − b|/5.
    fn segment() -> BaseGeodesics {
        let n = 6;
        BaseGeodesics {
            n,
            normalised: (0..n * n)
                .map(|k| (k / n).abs_diff(k % n) as f64 / 5.0)
                .collect(),
            diameter: 1.0,
            fields: None,
        }
    }

    /// Neighbourhoods along the segment ({b−1, b, b+1}), then `overrides`.
    fn nbhd(overrides: &[(usize, &[u32])]) -> Vec<Vec<BaseId>> {
        let mut w: Vec<Vec<BaseId>> = (0..6u32)
            .map(|b| (b.saturating_sub(1)..=(b + 1).min(5)).map(BaseId).collect())
            .collect();
        for &(b, list) in overrides {
            w[b] = list.iter().copied().map(BaseId).collect();
        }
        w
    }

    #[test]
    fn greedy_follows_the_candidate_set_and_the_swap_back_rule() {
        // Source and target are the same segment, so the identity has
        // D_iso = 0; each case starts from a map that is wrong in one place
        // and restricts W so that SPEC §7's rule leads to one outcome.
        let g = segment();
        let d = |map: &[usize], s: usize, t: usize| {
            let pairs: Vec<(usize, usize)> = map.iter().copied().enumerate().collect();
            d_iso(&g, &g, &pairs, s, t)
        };
        struct Case {
            name: &'static str,
            ws: Vec<Vec<BaseId>>,
            wt: Vec<Vec<BaseId>>,
            start: Vec<usize>,
            want: Vec<usize>,
        }
        let cases = [
            // s1 and s2 swapped. W(s2) = {s2} and W(t1) = {t1}: s2 alone can
            // never leave t1. s1 takes t1 (candidate through W(t2) ∋ t1),
            // and only the swap-back hands the freed t2 to s2.
            Case {
                name: "swap-back",
                ws: nbhd(&[(2, &[2])]),
                wt: nbhd(&[(1, &[1])]),
                start: vec![0, 2, 1, 3, 4, 5],
                want: vec![0, 1, 2, 3, 4, 5],
            },
            // s3 on t5 (shared with s5; t3 free). T'(s3) = W(t5) = {t4, t5}:
            // t3 (d_iso 0) is no candidate, so s3 takes t4, the best of T'.
            // s4, matched to t4, is offered t5 and declines (t5 is worse
            // for it), so the map stays many-to-one.
            Case {
                name: "restricted candidates, swap-back declined",
                ws: nbhd(&[(3, &[3])]),
                wt: nbhd(&[(4, &[4, 5]), (5, &[4, 5])]),
                start: vec![0, 1, 2, 5, 4, 5],
                want: vec![0, 1, 2, 4, 4, 5],
            },
            // s3 on t5 with W(t5) = {t5}: the way out is the target of its
            // neighbour s2, whose W(t2) = {t2, t3} holds t3.
            Case {
                name: "candidates through a neighbour's target",
                ws: nbhd(&[(3, &[2, 3])]),
                wt: nbhd(&[(5, &[5]), (2, &[2, 3])]),
                start: vec![0, 1, 2, 5, 4, 5],
                want: vec![0, 1, 2, 3, 4, 5],
            },
        ];
        // The premises the outcomes rest on, from d_iso itself.
        let s1_moved = [0, 1, 1, 3, 4, 5];
        assert!(
            d(&s1_moved, 2, 2) < d(&s1_moved, 2, 1),
            "s2 prefers the freed t2"
        );
        let s3_moved = [0, 1, 2, 4, 4, 5];
        assert!(d(&s3_moved, 4, 5) > d(&s3_moved, 4, 4), "s4 keeps t4");
        let start = [0, 1, 2, 5, 4, 5];
        assert!(d(&start, 3, 4) < d(&start, 3, 5) && d(&start, 3, 3) < d(&start, 3, 4));
        for c in cases {
            let mut map = c.start.clone();
            let sweeps = refine(&g, &g, &c.ws, &c.wt, &mut map, 100);
            assert_eq!(map, c.want, "{}", c.name);
            assert!(
                sweeps >= 2,
                "{}: the last sweep must find nothing to do",
                c.name
            );
            assert!(total(&g, &g, &map) < total(&g, &g, &c.start), "{}", c.name);
        }
    }

    /// T'(s_i) of SPEC §7 under the map `target_of`, written out from the
    /// definition: ∪ { W(t_r) : (s_p, t_r) ∈ φ, s_p ∈ W(s_i) }.
    fn candidate_set(
        i: usize,
        target_of: &[usize],
        ws: &[Vec<BaseId>],
        wt: &[Vec<BaseId>],
    ) -> std::collections::BTreeSet<usize> {
        (0..target_of.len())
            .filter(|p| ws[i].contains(&BaseId(*p as u32)))
            .flat_map(|p| wt[target_of[p]].iter().map(|t| t.idx()))
            .collect()
    }

    #[test]
    fn greedy_converges_to_a_local_optimum_and_never_raises_d_iso() {
        let (ps, pt) = (Prepared::creature(1), Prepared::creature(3));
        let (ss, st) = (
            ps.sample(Spacing::Radius(0.1)),
            pt.sample(Spacing::Radius(0.1)),
        );
        let (gs, gt) = (ps.base_geodesics(&ss), pt.base_geodesics(&st));
        let mut seed = 11u64;
        let mut moved = 0;
        for trial in 0..12 {
            // random starting maps, from nonsense to nearly right
            let start: Vec<usize> = (0..ss.len())
                .map(|i| {
                    seed = seed
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    if trial % 2 == 0 {
                        (seed >> 33) as usize % st.len()
                    } else {
                        i % st.len()
                    }
                })
                .collect();
            let mut map = start.clone();
            let mut before = total(&gs, &gt, &map);
            // one sweep at a time: D_iso must not rise after any sweep
            let mut converged = false;
            for _ in 0..100 {
                let last = map.clone();
                assert_eq!(
                    refine(
                        &gs,
                        &gt,
                        &ss.neighbourhoods,
                        &st.neighbourhoods,
                        &mut map,
                        1
                    ),
                    1
                );
                let after = total(&gs, &gt, &map);
                assert!(
                    after <= before + 1e-12,
                    "trial {trial}: D_iso rose from {before} to {after}"
                );
                before = after;
                if map == last {
                    converged = true;
                    break;
                }
            }
            assert!(converged, "trial {trial}: no convergence in 100 sweeps");
            moved += (0..map.len()).filter(|&i| map[i] != start[i]).count();
            // local optimality: no candidate of T' lowers any pair's d_iso
            let pairs: Vec<(usize, usize)> = map.iter().copied().enumerate().collect();
            for (i, &tj) in map.iter().enumerate() {
                let here = d_iso(&gs, &gt, &pairs, i, tj);
                for t in candidate_set(i, &map, &ss.neighbourhoods, &st.neighbourhoods) {
                    let there = d_iso(&gs, &gt, &pairs, i, t);
                    assert!(
                        there >= here - 1e-12,
                        "trial {trial}: source {i} on {tj} (d_iso {here}) would do better on {t} ({there})"
                    );
                }
            }
        }
        assert!(moved > 0, "the greedy step moved nothing");
    }
}
