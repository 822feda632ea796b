//! Greedy many-to-one refinement (SPEC §7, M-step part 2).

use crate::eval::d_iso;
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
    use crate::eval::total_distortion;
    use crate::pipeline::PreparedMesh;
    use crate::sampling::Spacing;
    use crate::synth;
    use crate::Parallelism;

    #[test]
    fn greedy_never_increases_d_iso() {
        let ps = PreparedMesh::new(
            synth::creature(&synth::Pose::numbered(1)),
            crate::Parallelism::Rayon,
        );
        let pt = PreparedMesh::new(
            synth::creature(&synth::Pose::numbered(3)),
            crate::Parallelism::Rayon,
        );
        let (ss, st) = (
            ps.sample(Spacing::Radius(0.1)).unwrap(),
            pt.sample(Spacing::Radius(0.1)).unwrap(),
        );
        let (gs, gt) = (
            ps.base_geodesics(&ss, false, Parallelism::Rayon),
            pt.base_geodesics(&st, false, Parallelism::Rayon),
        );
        let mut seed = 11u64;
        for trial in 0..20 {
            // random starting maps, from nonsense to nearly right
            let mut target_of: Vec<usize> = (0..ss.len())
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
            let pairs = |t: &[usize]| t.iter().copied().enumerate().collect::<Vec<_>>();
            let mut before = total_distortion(&gs, &gt, &pairs(&target_of));
            // one sweep at a time: D_iso must not rise after any sweep
            for _ in 0..30 {
                let sweeps = refine(
                    &gs,
                    &gt,
                    &ss.neighbourhoods,
                    &st.neighbourhoods,
                    &mut target_of,
                    1,
                );
                assert_eq!(sweeps, 1);
                let after = total_distortion(&gs, &gt, &pairs(&target_of));
                assert!(
                    after <= before + 1e-12,
                    "trial {trial}: D_iso rose from {before} to {after}"
                );
                before = after;
            }
        }
    }
}
