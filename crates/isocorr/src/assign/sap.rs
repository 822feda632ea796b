//! The shortest-augmenting-path assignment of SciPy's
//! `linear_sum_assignment` (Crouse 2016), which the `lsap` crate ports,
//! rewritten so that its inner loop runs in SIMD — bit for bit the same
//! duals, the same paths and so the same assignment, ties included.
//!
//! Why not the crate itself: at thousands of bases the assignments are a
//! fifth of the EM's time (issue 12), and `lsap`'s inner loop visits the
//! columns not yet reached through a `remaining` index list (swap-removed
//! as columns are reached), one gathered, bounds-checked scalar element at
//! a time. Here every step of a Dijkstra scans *all* columns of the row in
//! order (contiguous, four per register); columns already reached have
//! their final path cost and predecessor saved when they are reached, so
//! the scan may overwrite them, and they are kept out of the minimum by an
//! infinite penalty. Which column the step takes depends on the order of
//! `remaining` only when several share the minimum; that order is kept
//! (`pos`, O(1) per step) and the tie resolved as `lsap`'s loop resolves
//! it. Each cost the scan computes is `min_val + c − u − v`, added in
//! `lsap`'s order, so every dual is the same float. `tests` compares with
//! `lsap::solve` on tie-heavy integer, random and E-step matrices.

use pulp::{Arch, Simd, WithSimd};

/// Minimum-cost assignment of the `nr` × `nc` row-major `cost` (finite
/// entries), as `lsap::solve(nr, nc, cost, false)` computes it: every row
/// of the smaller side matched to a distinct column. Returns the
/// (row, column) pairs sorted by row.
pub fn solve(nr: usize, nc: usize, cost: &[f64]) -> Vec<(usize, usize)> {
    if nr == 0 || nc == 0 {
        return Vec::new();
    }
    // a tall matrix is solved transposed, as lsap does
    let mut pairs = if nc < nr {
        let mut t = vec![0.0; nr * nc];
        for i in 0..nr {
            for j in 0..nc {
                t[j * nr + i] = cost[i * nc + j];
            }
        }
        solve_wide(nc, nr, &t)
            .into_iter()
            .enumerate()
            .map(|(col, row)| (row, col))
            .collect::<Vec<_>>()
    } else {
        solve_wide(nr, nc, cost).into_iter().enumerate().collect()
    };
    pairs.sort_unstable();
    pairs
}

/// Column of each row, `nr` ≤ `nc`.
fn solve_wide(nr: usize, nc: usize, cost: &[f64]) -> Vec<usize> {
    const NONE: usize = usize::MAX;
    let arch = Arch::new();
    let mut u = vec![0.0; nr];
    let mut v = vec![0.0; nc];
    let mut col4row = vec![NONE; nr];
    let mut row4col = vec![NONE; nc];
    // per column, over one augmentation: the running path cost and
    // predecessor (overwritten by the scan once the column is reached),
    // their values when it was reached, and the penalty keeping reached
    // columns out of the minimum (0 or +∞)
    let mut spc = vec![f64::INFINITY; nc];
    let mut path = vec![0u64; nc];
    let mut fin_spc = vec![0.0; nc];
    let mut fin_path = vec![0usize; nc];
    let mut pen = vec![0.0; nc];
    // lsap's `remaining` list and each column's position in it
    let mut remaining: Vec<usize> = vec![0; nc];
    let mut pos: Vec<usize> = vec![0; nc];
    let mut reached_rows: Vec<usize> = Vec::new();
    let mut reached_cols: Vec<usize> = Vec::new();
    let mut ties: Vec<usize> = Vec::new();
    for cur_row in 0..nr {
        spc.fill(f64::INFINITY);
        pen.fill(0.0);
        // lsap fills `remaining` in reverse, so that a constant matrix
        // gives the identity
        for (it, r) in remaining.iter_mut().enumerate() {
            *r = nc - it - 1;
            pos[*r] = it;
        }
        let mut num_remaining = nc;
        reached_rows.clear();
        reached_cols.clear();
        let mut min_val = 0.0;
        let mut i = cur_row;
        let sink = loop {
            reached_rows.push(i);
            arch.dispatch(Scan {
                row: &cost[i * nc..(i + 1) * nc],
                v: &v,
                pen: &pen,
                spc: &mut spc,
                path: &mut path,
                min_val,
                ui: u[i],
                i: i as u64,
                ties: &mut ties,
            });
            // `ties`: the columns at the minimum (usually one). lsap's
            // choice among them: scanning `remaining` in order it takes the
            // first at the minimum, then any later one at it that is
            // unassigned
            let first = *ties.iter().min_by_key(|&&j| pos[j]).expect("finite costs");
            let j = ties
                .iter()
                .copied()
                .filter(|&j| pos[j] > pos[first] && row4col[j] == NONE)
                .max_by_key(|&j| pos[j])
                .unwrap_or(first);
            min_val = spc[j];
            fin_spc[j] = spc[j];
            fin_path[j] = path[j] as usize;
            pen[j] = f64::INFINITY;
            reached_cols.push(j);
            // swap-remove j from `remaining`, as lsap does
            let index = pos[j];
            num_remaining -= 1;
            let last = remaining[num_remaining];
            remaining[index] = last;
            pos[last] = index;
            if row4col[j] == NONE {
                break j;
            }
            i = row4col[j];
        };
        // dual update, then the augmentation, in lsap's arithmetic
        u[cur_row] += min_val;
        for &r in &reached_rows {
            if r != cur_row {
                u[r] += min_val - fin_spc[col4row[r]];
            }
        }
        for &c in &reached_cols {
            v[c] -= min_val - fin_spc[c];
        }
        let mut j = sink;
        loop {
            let r = fin_path[j];
            row4col[j] = r;
            std::mem::swap(&mut col4row[r], &mut j);
            if r == cur_row {
                break;
            }
        }
    }
    col4row
}

/// One Dijkstra step of [`solve_wide`] from row `i`: for every column j,
/// `r = min_val + row[j] − ui − v[j]` (lsap's order of operations), and
/// where `r < spc[j]`, `spc[j] = r` and `path[j] = i`; then `ties` = the
/// columns j at the lowest `spc[j] + pen[j]` (ascending). A `pulp` kernel: closures do not inherit the target
/// features (see `dense::zoomout::Descend`).
struct Scan<'a> {
    row: &'a [f64],
    v: &'a [f64],
    pen: &'a [f64],
    spc: &'a mut [f64],
    path: &'a mut [u64],
    min_val: f64,
    ui: f64,
    i: u64,
    ties: &'a mut Vec<usize>,
}

impl WithSimd for Scan<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        let Scan {
            row,
            v,
            pen,
            spc,
            path,
            min_val,
            ui,
            i,
            ties,
        } = self;
        let (rh, rt) = S::as_simd_f64s(row);
        let (vh, vt) = S::as_simd_f64s(v);
        let (ph, pt) = S::as_simd_f64s(pen);
        let (sh, st) = S::as_mut_simd_f64s(spc);
        let (qh, qt) = S::as_mut_simd_u64s(path);
        let (mv, uv, iv) = (
            simd.splat_f64s(min_val),
            simd.splat_f64s(ui),
            simd.splat_u64s(i),
        );
        let mut low = simd.splat_f64s(f64::INFINITY);
        for ((((c, vj), p), s), q) in rh.iter().zip(vh).zip(ph).zip(sh).zip(qh) {
            let r = simd.sub_f64s(simd.sub_f64s(simd.add_f64s(mv, *c), uv), *vj);
            let better = simd.less_than_f64s(r, *s);
            *s = simd.select_f64s(better, r, *s);
            *q = simd.select_u64s(better, iv, *q);
            low = simd.min_f64s(low, simd.add_f64s(*s, *p));
        }
        let mut lowest = simd.reduce_min_f64s(low);
        for ((((c, vj), p), s), q) in rt.iter().zip(vt).zip(pt).zip(st).zip(qt) {
            let r = min_val + c - ui - vj;
            if r < *s {
                *s = r;
                *q = i;
            }
            lowest = lowest.min(*s + p);
        }
        // second pass (the row's spc and pen are in L1/L2 now): where the
        // minimum is
        ties.clear();
        let lanes = S::F64_LANES;
        let (sh, st) = S::as_simd_f64s(spc);
        let lv = simd.splat_f64s(lowest);
        for (c, (s, p)) in sh.iter().zip(ph).enumerate() {
            let at = simd.equal_f64s(simd.add_f64s(*s, *p), lv);
            if simd.first_true_m64s(at) < lanes {
                let x = c * lanes;
                ties.extend((x..x + lanes).filter(|&j| spc[j] + pen[j] == lowest));
            }
        }
        let x = sh.len() * lanes;
        ties.extend(
            st.iter()
                .zip(pt)
                .enumerate()
                .filter(|&(_, (s, p))| s + p == lowest)
                .map(|(k, _)| x + k),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cost::CostMatrix;
    use crate::em::distortion_cost;
    use crate::sampling::testing::Prepared;
    use crate::sampling::Spacing;
    use crate::Parallelism;

    fn lcg(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    /// lsap's pairs, sorted by row.
    fn reference(nr: usize, nc: usize, cost: &[f64]) -> Vec<(usize, usize)> {
        let (r, c) = lsap::solve(nr, nc, &cost.to_vec(), false).unwrap();
        let mut p: Vec<(usize, usize)> = r.into_iter().zip(c).collect();
        p.sort_unstable();
        p
    }

    #[test]
    fn the_same_assignment_as_lsap_ties_included() {
        let mut s = 3u64;
        // sizes around the register width, square, wide and tall; integer
        // costs from few values (many ties, where the scan order matters),
        // constant matrices and continuous ones
        for (nr, nc) in [
            (1, 1),
            (1, 7),
            (7, 1),
            (5, 5),
            (9, 13),
            (13, 9),
            (33, 33),
            (40, 57),
            (61, 38),
            (120, 131),
        ] {
            for levels in [1.0, 3.0, 10.0, 0.0] {
                let cost: Vec<f64> = (0..nr * nc)
                    .map(|_| {
                        let x = lcg(&mut s);
                        if levels > 0.0 {
                            (x * levels).floor()
                        } else {
                            x
                        }
                    })
                    .collect();
                assert_eq!(
                    solve(nr, nc, &cost),
                    reference(nr, nc, &cost),
                    "{nr}×{nc}, {levels} levels"
                );
            }
        }
    }

    #[test]
    fn the_same_assignment_as_lsap_on_e_step_costs() {
        let (ps, pt) = (Prepared::creature(1), Prepared::creature(4));
        let (ss, st) = (
            ps.sample(Spacing::Radius(0.05)),
            pt.sample(Spacing::Radius(0.05)),
        );
        let (gs, gt) = (ps.base_geodesics(&ss), pt.base_geodesics(&st));
        for shift in [0usize, 7] {
            let pairs: Vec<(usize, usize)> = (0..gs.n).map(|i| (i, (i + shift) % gt.n)).collect();
            let c: CostMatrix = distortion_cost(&gs, &gt, &pairs, Parallelism::Sequential);
            assert!(c.rows > 100, "{} bases", c.rows);
            assert_eq!(
                solve(c.rows, c.cols, &c.data),
                reference(c.rows, c.cols, &c.data),
                "shift {shift}"
            );
            // and its transpose (the tall case)
            let t = CostMatrix::from_fn(c.cols, c.rows, |i, j| c.get(j, i));
            assert_eq!(
                solve(t.rows, t.cols, &t.data),
                reference(t.rows, t.cols, &t.data)
            );
        }
    }
}
