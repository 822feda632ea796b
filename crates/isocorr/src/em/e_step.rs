//! E-step (SPEC §7): `C[i][j] = d_iso(s_i, t_j | φ)` for every source base i
//! and target base j — O(|S|·|T|·|φ|), the hot loop of the method.

use crate::cost::CostMatrix;
use crate::geodesic::BaseGeodesics;
use crate::Parallelism;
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
/// (`g_S(i, i) = 0`, so that term is `b[j][p_i]`). Rows are computed in
/// parallel; each entry's arithmetic is the same for any thread count.
pub fn distortion_cost(
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    pairs: &[(usize, usize)],
    par: Parallelism,
) -> CostMatrix {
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
    // the pair index whose source is i, if any
    let mut own = vec![usize::MAX; ns];
    for (p, &(l, _)) in pairs.iter().enumerate() {
        own[l] = p;
    }
    let fill_row = |i: usize, out: &mut [f64]| {
        let ai = &a[i * k..(i + 1) * k];
        let others = if own[i] == usize::MAX { k } else { k - 1 };
        for (j, c) in out.iter_mut().enumerate() {
            let bj = &b[j * k..(j + 1) * k];
            let mut s = l1(ai, bj);
            if own[i] != usize::MAX {
                s -= bj[own[i]];
            }
            *c = if others == 0 {
                0.0
            } else {
                s.max(0.0) / others as f64
            };
        }
    };
    let mut data = vec![0.0; ns * nt];
    match par {
        Parallelism::Sequential => data
            .chunks_mut(nt.max(1))
            .enumerate()
            .for_each(|(i, r)| fill_row(i, r)),
        Parallelism::Rayon => data
            .par_chunks_mut(nt.max(1))
            .enumerate()
            .for_each(|(i, r)| fill_row(i, r)),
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
