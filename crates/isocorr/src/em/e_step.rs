//! E-step (SPEC §7): `C[i][j] = d_iso(s_i, t_j | φ)` for every source base i
//! and target base j — O(|S|·|T|·|φ|), the hot loop of the method.

use crate::cost::CostMatrix;
use crate::geodesic::BaseGeodesics;
use crate::Parallelism;
use pulp::{Arch, Simd, WithSimd};
use rayon::prelude::*;

/// Σ_k |a_k − b_k| with eight independent accumulators, so that the
/// compiler can vectorise it (a single running sum is a serial chain of
/// floating-point adds, which it may not reorder).
#[inline]
fn l1(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += (x[k] - y[k]).abs();
        }
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail += (x - y).abs();
    }
    acc.iter().sum::<f64>() + tail
}

/// The |S| × |T| cost of d_iso under the map `pairs` ((source base, target
/// base) pairs, each source at most once). Row = source base.
///
/// Layout: the map's columns are gathered once into `a` (|S| × |φ|,
/// `a[i][p] = g_S(i, l_p)`) and `b` (|T| × |φ|, `b[j][p] = g_T(j, m_p)`),
/// so each entry is one contiguous L1 distance between a row of `a` and a
/// row of `b`, minus the term of the pair whose source is i itself
/// (`g_S(i, i) = 0`, so that term is `b[j][p_i]`). The L1 distances are
/// computed by `L1Block` (SIMD, cache-blocked), bit for bit the sums of
/// `l1`; rows are computed in parallel in blocks of `ROW_BLOCK`; each
/// entry's arithmetic is the same for any thread count.
pub fn distortion_cost(
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    pairs: &[(usize, usize)],
    par: Parallelism,
) -> CostMatrix {
    let (ns, nt, k) = (gs.n, gt.n, pairs.len());
    let (a, b, own) = gather(gs, gt, pairs);
    let mut data = vec![0.0; ns * nt];
    let arch = Arch::new();
    let fill_block = |i0: usize, out: &mut [f64]| {
        let rows = out.len() / nt.max(1);
        arch.dispatch(L1Block {
            a: &a[i0 * k..(i0 + rows) * k],
            b: &b,
            k,
            out,
        });
        for (r, row) in out.chunks_mut(nt.max(1)).enumerate() {
            finish_row(row, &b, k, own[i0 + r]);
        }
    };
    let chunk = (ROW_BLOCK * nt).max(1);
    match par {
        Parallelism::Sequential => data
            .chunks_mut(chunk)
            .enumerate()
            .for_each(|(c, r)| fill_block(c * ROW_BLOCK, r)),
        Parallelism::Rayon => data
            .par_chunks_mut(chunk)
            .enumerate()
            .for_each(|(c, r)| fill_block(c * ROW_BLOCK, r)),
    }
    CostMatrix {
        rows: ns,
        cols: nt,
        data,
    }
}

/// Source rows per parallel task of [`distortion_cost`]: their gathered
/// rows (`ROW_BLOCK` × |φ| doubles, 256 KiB at |φ| = 1000) stay in L2
/// while a block of target rows streams past them.
const ROW_BLOCK: usize = 32;

/// Target rows whose gathered rows are kept in cache together in
/// [`L1Block`] (`COL_BLOCK` × |φ| doubles, 1 MiB at |φ| = 1000; L2 is
/// 2 MiB per core here).
const COL_BLOCK: usize = 128;

/// Chunks of eight pairs per slice of [`L1Block`]: a slice of a target
/// row is 4 KiB, of [`COL_BLOCK`] target rows 512 KiB (in L2 for any |φ|;
/// without slices, at |φ| = 3000, the 128 rows were 3 MiB and streamed
/// from L3 for every pair of source rows).
const K_BLOCK: usize = 64;

/// The gathered tables of [`distortion_cost`]: `a` (|S| × |φ|), `b`
/// (|T| × |φ|) and, per source base, the index of its own pair
/// (`usize::MAX` when it has none).
fn gather(
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    pairs: &[(usize, usize)],
) -> (Vec<f64>, Vec<f64>, Vec<usize>) {
    let (ns, nt, k) = (gs.n, gt.n, pairs.len());
    let mut a = vec![0.0; ns * k];
    for i in 0..ns {
        let row = gs.row(i);
        for (p, &(l, _)) in pairs.iter().enumerate() {
            a[i * k + p] = row[l];
        }
    }
    let mut b = vec![0.0; nt * k];
    for j in 0..nt {
        let row = gt.row(j);
        for (p, &(_, m)) in pairs.iter().enumerate() {
            b[j * k + p] = row[m];
        }
    }
    let mut own = vec![usize::MAX; ns];
    for (p, &(l, _)) in pairs.iter().enumerate() {
        own[l] = p;
    }
    (a, b, own)
}

/// Turn a row of L1 sums into d_iso: drop the own pair's term, divide by
/// the number of other pairs.
#[inline]
fn finish_row(row: &mut [f64], b: &[f64], k: usize, own: usize) {
    let others = if own == usize::MAX { k } else { k - 1 };
    for (j, c) in row.iter_mut().enumerate() {
        let mut s = *c;
        if own != usize::MAX {
            s -= b[j * k + own];
        }
        *c = if others == 0 {
            0.0
        } else {
            s.max(0.0) / others as f64
        };
    }
}

/// `out[r][j] = l1(a[r], b[j])` for every row r of `a` and j of `b`
/// (rows of length `k`), bit for bit: eight accumulators per entry, lane q
/// summing the elements q, q + 8, q + 16, … in order, then added up
/// lane 0 first, then the tail of k mod 8 elements in order. The SIMD
/// registers hold those eight lanes (two vectors on AVX2), so no sum is
/// reordered; what changes is that 2 × 2 entries share every load and the
/// target rows are visited in blocks of [`COL_BLOCK`] that stay in cache.
/// A `pulp` kernel, not a closure: closures do not inherit the target
/// features (see `dense::zoomout::Descend`).
struct L1Block<'a> {
    a: &'a [f64],
    b: &'a [f64],
    k: usize,
    out: &'a mut [f64],
}

impl WithSimd for L1Block<'_> {
    type Output = ();

    // the 2 × 2 accumulators are indexed by lane group h in step
    #[allow(clippy::needless_range_loop)]
    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        let L1Block { a, b, k, out } = self;
        let lanes = S::F64_LANES;
        if k == 0 || lanes > 8 || 8 % lanes != 0 {
            // no exact layout for this register width: the plain sums
            return plain_block(a, b, k, out);
        }
        let per = 8 / lanes; // vectors per chunk of eight
        let chunks = k / 8;
        let (ra, rb) = (a.len() / k, b.len() / k);
        // Σ|x − y| of four (row of a, row of b) entries over the chunks,
        // then the exact lane order; a macro so that it inlines into the
        // target-feature context.
        macro_rules! lanes_of {
            ($acc:expr) => {{
                let mut l = [0.0f64; 8];
                let (lh, _) = S::as_mut_simd_f64s(&mut l);
                lh.copy_from_slice(&$acc[..per]);
                l
            }};
        }
        let finish = |l: [f64; 8], x: &[f64], y: &[f64]| -> f64 {
            let mut tail = 0.0;
            for (p, q) in x[chunks * 8..].iter().zip(&y[chunks * 8..]) {
                tail += (p - q).abs();
            }
            l.iter().sum::<f64>() + tail
        };
        let zero = simd.splat_f64s(0.0);
        // The accumulators of a row block × column block of entries, kept
        // between slices of K_BLOCK chunks: each lane still adds its terms
        // in order (a slice ends, its partial sums wait here, the next
        // slice adds on), but the slice of the target rows being read
        // (COL_BLOCK × 8 · K_BLOCK doubles) stays in L2 and the two source
        // rows' slices in L1 whatever |φ|. Rows and columns are padded by
        // one for the duplicate entries of an odd row or column count.
        let kb = K_BLOCK;
        let tw = COL_BLOCK.min(rb) + 1;
        let mut tile = vec![zero; (ra + 1) * tw * per];
        for j0 in (0..rb).step_by(COL_BLOCK) {
            let j1 = (j0 + COL_BLOCK).min(rb);
            tile.iter_mut().for_each(|v| *v = zero);
            for c0 in (0..chunks).step_by(kb) {
                let c1 = (c0 + kb).min(chunks);
                let mut i = 0;
                while i < ra {
                    let i1 = i + (i + 1 < ra) as usize;
                    let (x0h, _) = S::as_simd_f64s(&a[i * k..][c0 * 8..c1 * 8]);
                    let (x1h, _) = S::as_simd_f64s(&a[i1 * k..][c0 * 8..c1 * 8]);
                    let mut j = j0;
                    while j < j1 {
                        let jn = j + (j + 1 < j1) as usize;
                        let (y0h, _) = S::as_simd_f64s(&b[j * k..][c0 * 8..c1 * 8]);
                        let (y1h, _) = S::as_simd_f64s(&b[jn * k..][c0 * 8..c1 * 8]);
                        let at = |r: usize, q: usize| (r * tw + q) * per;
                        let cells = [
                            at(i, j - j0),
                            at(i, j - j0 + 1),
                            at(i + 1, j - j0),
                            at(i + 1, j - j0 + 1),
                        ];
                        let mut acc = [[zero; 8]; 4];
                        for (e, &o) in cells.iter().enumerate() {
                            acc[e][..per].copy_from_slice(&tile[o..o + per]);
                        }
                        for c in 0..c1 - c0 {
                            for h in 0..per {
                                let v = c * per + h;
                                let (p0, p1, q0, q1) = (x0h[v], x1h[v], y0h[v], y1h[v]);
                                acc[0][h] =
                                    simd.add_f64s(acc[0][h], simd.abs_f64s(simd.sub_f64s(p0, q0)));
                                acc[1][h] =
                                    simd.add_f64s(acc[1][h], simd.abs_f64s(simd.sub_f64s(p0, q1)));
                                acc[2][h] =
                                    simd.add_f64s(acc[2][h], simd.abs_f64s(simd.sub_f64s(p1, q0)));
                                acc[3][h] =
                                    simd.add_f64s(acc[3][h], simd.abs_f64s(simd.sub_f64s(p1, q1)));
                            }
                        }
                        for (e, &o) in cells.iter().enumerate() {
                            tile[o..o + per].copy_from_slice(&acc[e][..per]);
                        }
                        j += 2;
                    }
                    i += 2;
                }
            }
            for i in 0..ra {
                let x = &a[i * k..(i + 1) * k];
                for j in j0..j1 {
                    let o = (i * tw + j - j0) * per;
                    out[i * rb + j] =
                        finish(lanes_of!(tile[o..o + per]), x, &b[j * k..(j + 1) * k]);
                }
            }
        }
    }
}

/// [`L1Block`]'s result from [`l1`] itself (also the reference its tests
/// compare with).
fn plain_block(a: &[f64], b: &[f64], k: usize, out: &mut [f64]) {
    if k == 0 {
        out.iter_mut().for_each(|c| *c = 0.0);
        return;
    }
    let rb = b.len() / k;
    for (r, x) in a.chunks_exact(k).enumerate() {
        for (j, y) in b.chunks_exact(k).enumerate() {
            out[r * rb + j] = l1(x, y);
        }
    }
}

/// [`distortion_cost`] written plainly, sequentially: one `l1` per
/// entry. The reference the blocked SIMD version must reproduce bit for
/// bit (and the bench's baseline).
pub fn distortion_cost_plain(
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    pairs: &[(usize, usize)],
) -> CostMatrix {
    let (ns, nt, k) = (gs.n, gt.n, pairs.len());
    let (a, b, own) = gather(gs, gt, pairs);
    let mut data = vec![0.0; ns * nt];
    for (i, row) in data.chunks_mut(nt.max(1)).enumerate().take(ns) {
        for (j, c) in row.iter_mut().enumerate() {
            *c = l1(&a[i * k..(i + 1) * k], &b[j * k..(j + 1) * k]);
        }
        finish_row(row, &b, k, own[i]);
    }
    CostMatrix {
        rows: ns,
        cols: nt,
        data,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::distortion::d_iso;
    use crate::sampling::testing::Prepared;
    use crate::sampling::Spacing;

    fn random_geodesics(n: usize, seed: u64) -> BaseGeodesics {
        let mut s = seed;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let pts: Vec<[f64; 2]> = (0..n).map(|_| [rnd(), rnd()]).collect();
        let mut m = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                m[i * n + j] = ((pts[i][0] - pts[j][0]).powi(2) + (pts[i][1] - pts[j][1]).powi(2))
                    .sqrt()
                    / 1.5;
            }
        }
        BaseGeodesics {
            n,
            normalised: m,
            diameter: 1.0,
            fields: None,
        }
    }

    #[test]
    fn matches_the_naive_triple_loop() {
        for (ns, nt) in [(13, 13), (20, 17), (17, 23), (2, 3)] {
            let (gs, gt) = (random_geodesics(ns, 1), random_geodesics(nt, 2));
            // a many-to-one map and a partial one-to-one map
            let m2o: Vec<(usize, usize)> = (0..ns).map(|i| (i, (i * 7 + 3) % nt)).collect();
            let partial: Vec<(usize, usize)> = (0..ns.min(nt))
                .step_by(2)
                .map(|i| (i, nt - 1 - i))
                .collect();
            for pairs in [m2o, partial] {
                let c = distortion_cost(&gs, &gt, &pairs, Parallelism::Rayon);
                for i in 0..ns {
                    for j in 0..nt {
                        let naive = d_iso(&gs, &gt, &pairs, i, j);
                        assert!(
                            (c.get(i, j) - naive).abs() < 1e-12,
                            "({i},{j}): {} vs {naive}",
                            c.get(i, j)
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn blocked_simd_sums_equal_the_plain_ones_bit_for_bit() {
        // sizes around the register pairs (odd counts), the chunk of eight
        // (|φ| mod 8 from 0 to 7, |φ| < 8) and the row/column blocks
        for (ns, nt) in [(1, 1), (3, 2), (9, 7), (37, 41), (70, 140), (140, 131)] {
            let (gs, gt) = (random_geodesics(ns, 5), random_geodesics(nt, 6));
            for k in [1usize, 2, 5, 8, 13, 16, 23, 31] {
                let k = k.min(ns);
                let pairs: Vec<(usize, usize)> =
                    (0..k).map(|p| ((p * 3) % ns, (p * 11 + 1) % nt)).collect();
                let mut seen = vec![false; ns];
                let pairs: Vec<(usize, usize)> = pairs
                    .into_iter()
                    .filter(|&(s, _)| !std::mem::replace(&mut seen[s], true))
                    .collect();
                let plain = distortion_cost_plain(&gs, &gt, &pairs);
                for par in [Parallelism::Sequential, Parallelism::Rayon] {
                    let fast = distortion_cost(&gs, &gt, &pairs, par);
                    let same = fast
                        .data
                        .iter()
                        .zip(&plain.data)
                        .all(|(x, y)| x.to_bits() == y.to_bits());
                    assert!(same, "{ns}×{nt}, |φ| = {}: not bit-identical", pairs.len());
                }
            }
        }
        // complete maps with |φ| over several slices of K_BLOCK chunks
        // (a partial last slice, a tail of |φ| mod 8), across a column
        // block, odd row and column counts
        for (ns, nt) in [
            (2 * K_BLOCK * 8 + 8 * 5 + 3, 3),
            (K_BLOCK * 8 + 9, COL_BLOCK + 5),
        ] {
            let (gs, gt) = (random_geodesics(ns, 7), random_geodesics(nt, 8));
            let pairs: Vec<(usize, usize)> = (0..ns).map(|i| (i, (i * 5 + 1) % nt)).collect();
            let plain = distortion_cost_plain(&gs, &gt, &pairs);
            let fast = distortion_cost(&gs, &gt, &pairs, Parallelism::Rayon);
            let same = fast
                .data
                .iter()
                .zip(&plain.data)
                .all(|(x, y)| x.to_bits() == y.to_bits());
            assert!(same, "{ns}×{nt}, |φ| = {ns}: not bit-identical");
        }
        // a complete many-to-one map on a built-in pair
        let (ps, pt) = (Prepared::creature(1), Prepared::creature(3));
        let (ss, st) = (
            ps.sample(Spacing::Radius(0.1)),
            pt.sample(Spacing::Radius(0.1)),
        );
        let (gs, gt) = (ps.base_geodesics(&ss), pt.base_geodesics(&st));
        let pairs: Vec<(usize, usize)> = (0..gs.n).map(|i| (i, (i * 7) % gt.n)).collect();
        assert_eq!(
            distortion_cost(&gs, &gt, &pairs, Parallelism::Rayon),
            distortion_cost_plain(&gs, &gt, &pairs)
        );
    }

    #[test]
    fn identical_for_any_thread_count() {
        let (gs, gt) = (random_geodesics(90, 3), random_geodesics(85, 4));
        let pairs: Vec<(usize, usize)> = (0..90).map(|i| (i, i * 5 % 85)).collect();
        let seq = distortion_cost(&gs, &gt, &pairs, Parallelism::Sequential);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let par = pool.install(|| distortion_cost(&gs, &gt, &pairs, Parallelism::Rayon));
        assert_eq!(seq, par);
    }
}
