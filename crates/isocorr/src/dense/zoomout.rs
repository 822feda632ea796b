//! Functional map from sparse seeds, ZoomOut (Melzi et al. 2019), and the
//! final point map by nearest neighbour in the spectral embedding.
//!
//! Convention: Φ_S (#A_S × K) and Φ_T (#A_T × K) are the two meshes'
//! M-orthonormal eigenvectors, rows = active vertices (see
//! [`super::laplacian::Laplacian`]). A point map sends source row s to
//! target row t(s); its functional map C (k × k) is fitted so that
//! `Φ_S[s, ..k] · C ≈ Φ_T[t(s), ..k]` (C takes a source vertex's spectral
//! coordinates to its image's), and a point map is read back from C by
//! `t(s) = argmin_t ‖Φ_S[s, ..k] C − Φ_T[t, ..k]‖`. (This C is the
//! transpose of the textbook C_{ST} that maps coefficient vectors of
//! functions.)
//!
//! All loops are sequential or split by rows with results written per row,
//! so the output does not depend on the thread count.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;

/// Row-major copy of the first `k` columns of `phi`: row r at
/// `[r * k .. (r + 1) * k]`.
pub fn rows_of(phi: MatRef<'_, f64>, k: usize) -> Vec<f64> {
    let n = phi.nrows();
    let mut out = vec![0.0; n * k];
    for j in 0..k {
        let c = phi.col(j);
        for i in 0..n {
            out[i * k + j] = c[i];
        }
    }
    out
}

/// Solve `G X = R` for a small symmetric positive (semi-)definite G
/// (k × k) by Cholesky, adding a ridge of 1e-10 · trace / k when the
/// factorisation fails (a rank-deficient fit: too few distinct points).
fn spd_solve(g: MatRef<'_, f64>, r: MatRef<'_, f64>) -> Mat<f64> {
    let k = g.nrows();
    let trace: f64 = (0..k)
        .map(|i| g[(i, i)])
        .sum::<f64>()
        .max(f64::MIN_POSITIVE);
    let mut ridge = 0.0;
    for _ in 0..8 {
        let mut l = Mat::from_fn(k, k, |i, j| g[(i, j)] + if i == j { ridge } else { 0.0 });
        let par = Par::Seq;
        let mut mem = MemBuffer::new(
            faer::linalg::cholesky::llt::factor::cholesky_in_place_scratch::<f64>(
                k,
                par,
                Default::default(),
            ),
        );
        let ok = faer::linalg::cholesky::llt::factor::cholesky_in_place(
            l.as_mut(),
            Default::default(),
            par,
            MemStack::new(&mut mem),
            Default::default(),
        )
        .is_ok();
        if ok {
            let mut x = r.to_owned();
            faer::linalg::cholesky::llt::solve::solve_in_place(
                l.as_ref(),
                x.as_mut(),
                par,
                MemStack::new(&mut MemBuffer::new(faer::dyn_stack::StackReq::EMPTY)),
            );
            return x;
        }
        ridge = if ridge == 0.0 {
            1e-10 * trace / k as f64
        } else {
            ridge * 100.0
        };
    }
    Mat::zeros(k, r.ncols())
}

/// The initial k0 × k0 functional map fitted to `seeds` (source row, target
/// row): least squares `Φ_S[seeds, ..k0] C ≈ Φ_T[seeds, ..k0]` plus the
/// Laplacian-commutativity penalty `μ · n_seeds · Σ_ij C_ij² ((λS_i −
/// λT_j) / λ_k0)²` (λ of unit-area meshes), which keeps C close to
/// diagonal in the eigenvalue sense where the seeds say little.
pub fn fit_from_seeds(
    phi_s: MatRef<'_, f64>,
    phi_t: MatRef<'_, f64>,
    lambda_s: &[f64],
    lambda_t: &[f64],
    seeds: &[(u32, u32)],
    k0: usize,
    mu: f64,
) -> Mat<f64> {
    let ns = seeds.len();
    let a = Mat::from_fn(ns, k0, |r, j| phi_s[(seeds[r].0 as usize, j)]);
    let b = Mat::from_fn(ns, k0, |r, j| phi_t[(seeds[r].1 as usize, j)]);
    let mut ata = Mat::<f64>::zeros(k0, k0);
    matmul(
        ata.as_mut(),
        Accum::Replace,
        a.transpose(),
        a.as_ref(),
        1.0,
        Par::Seq,
    );
    let mut atb = Mat::<f64>::zeros(k0, k0);
    matmul(
        atb.as_mut(),
        Accum::Replace,
        a.transpose(),
        b.as_ref(),
        1.0,
        Par::Seq,
    );
    let scale = lambda_s[k0 - 1]
        .abs()
        .max(lambda_t[k0 - 1].abs())
        .max(f64::MIN_POSITIVE);
    let mut c = Mat::<f64>::zeros(k0, k0);
    for j in 0..k0 {
        let g = Mat::from_fn(k0, k0, |r, q| {
            let d = if r == q {
                mu * ns as f64 * ((lambda_s[r] - lambda_t[j]) / scale).powi(2)
            } else {
                0.0
            };
            ata[(r, q)] + d
        });
        let x = spd_solve(g.as_ref(), atb.as_ref().get(.., j..j + 1));
        for r in 0..k0 {
            c[(r, j)] = x[(r, 0)];
        }
    }
    c
}

/// For each row of `y` (n × k, row-major), the row of `cand` (m × k,
/// row-major) nearest in Euclidean distance (lowest index on a tie).
/// Brute force by blocks of a matrix product: ‖t‖² − 2 y·t.
pub fn nearest_rows(y: &[f64], cand: &[f64], k: usize, par: crate::Parallelism) -> Vec<u32> {
    let n = y.len() / k.max(1);
    let m = cand.len() / k.max(1);
    if k == 0 || m == 0 {
        return vec![0; n];
    }
    // f32 products: the argmin only needs the distances' order, and f32
    // gemm is about twice as fast (measured in docs/dense.md)
    let cm = Mat::<f32>::from_fn(k, m, |j, t| cand[t * k + j] as f32);
    let norms: Vec<f32> = (0..m)
        .map(|t| cand[t * k..(t + 1) * k].iter().map(|x| x * x).sum::<f64>() as f32)
        .collect();
    const CHUNK: usize = 256;
    let work = |(ci, out): (usize, &mut [u32])| {
        let r0 = ci * CHUNK;
        let rows = out.len();
        let ym = Mat::<f32>::from_fn(rows, k, |i, j| y[(r0 + i) * k + j] as f32);
        let mut s = Mat::<f32>::zeros(rows, m);
        matmul(
            s.as_mut(),
            Accum::Replace,
            ym.as_ref(),
            cm.as_ref(),
            -2.0f32,
            Par::Seq,
        );
        for (i, o) in out.iter_mut().enumerate() {
            let mut best = f32::INFINITY;
            let mut arg = 0u32;
            for t in 0..m {
                let d = s[(i, t)] + norms[t];
                if d < best {
                    best = d;
                    arg = t as u32;
                }
            }
            *o = arg;
        }
    };
    let mut out = vec![0u32; n];
    match par {
        crate::Parallelism::Sequential => out.chunks_mut(CHUNK).enumerate().for_each(work),
        crate::Parallelism::Rayon => out.par_chunks_mut(CHUNK).enumerate().for_each(work),
    }
    out
}

/// `Y = rows(Φ[rows, ..k]) · C` as a row-major n × k' block (C is k × k').
pub fn embed_rows(phi_rows: &[f64], kk: usize, rows: &[u32], c: MatRef<'_, f64>) -> Vec<f64> {
    let (k, k2) = (c.nrows(), c.ncols());
    let a = Mat::from_fn(rows.len(), k, |i, j| phi_rows[rows[i] as usize * kk + j]);
    let mut y = Mat::<f64>::zeros(rows.len(), k2);
    matmul(y.as_mut(), Accum::Replace, a.as_ref(), c, 1.0, Par::Seq);
    rows_of(y.as_ref(), k2)
}

/// Gather rows `rows` of a row-major K-wide matrix, first k columns.
pub fn gather(phi_rows: &[f64], kk: usize, rows: &[u32], k: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(rows.len() * k);
    for &r in rows {
        out.extend_from_slice(&phi_rows[r as usize * kk..r as usize * kk + k]);
    }
    out
}

/// The query (source) and candidate (target) embeddings compared by the
/// point-map read-out from C (k × k): source rows as they are,
/// `Φ_S[s, ..k]`, against target rows mapped back by the adjoint,
/// `Φ_T[t, ..k] Cᵀ`. For an orthogonal C this is the same as comparing
/// `Φ_S[s] C` with `Φ_T[t]`; for the C of an imperfect map it is the
/// better-behaved read-out (Ezuz & Ben-Chen 2017; pyFM's `FM_to_p2p` and
/// ZoomOut use it), measured in docs/dense.md.
pub fn sample_embeddings(
    phi_s_rows: &[f64],
    phi_t_rows: &[f64],
    kk: usize,
    samples_s: &[u32],
    samples_t: &[u32],
    c: MatRef<'_, f64>,
) -> (Vec<f64>, Vec<f64>) {
    let k = c.nrows();
    (
        gather(phi_s_rows, kk, samples_s, k),
        embed_rows(phi_t_rows, kk, samples_t, c.transpose()),
    )
}

/// ZoomOut on samples: from the initial map `c0` (k0 × k0), alternately
/// read the point map from C (each source sample to its nearest target
/// sample) and refit C one size up (k += step) by weighted least squares
/// `Σ_q w_q ‖Φ_S[q, ..k] C − Φ_T[t(q), ..k]‖²`, until k = k_final. Returns
/// the final C (k_final × k_final). `phi_*_rows` are row-major K-wide.
#[allow(clippy::too_many_arguments)]
pub fn zoomout_on_samples(
    phi_s_rows: &[f64],
    phi_t_rows: &[f64],
    kk: usize,
    samples_s: &[u32],
    weights_s: &[f64],
    samples_t: &[u32],
    c0: Mat<f64>,
    k_final: usize,
    step: usize,
    par: crate::Parallelism,
) -> Mat<f64> {
    let k_final = k_final.min(kk);
    // weighted Gram matrix of the source samples at full size; every fit
    // uses its leading block
    let a_full = Mat::from_fn(samples_s.len(), k_final, |i, j| {
        phi_s_rows[samples_s[i] as usize * kk + j] * weights_s[i].sqrt()
    });
    let mut gram = Mat::<f64>::zeros(k_final, k_final);
    matmul(
        gram.as_mut(),
        Accum::Replace,
        a_full.transpose(),
        a_full.as_ref(),
        1.0,
        Par::Seq,
    );
    let mut c = c0;
    loop {
        let k = c.nrows();
        let (y, cand) =
            sample_embeddings(phi_s_rows, phi_t_rows, kk, samples_s, samples_t, c.as_ref());
        let nn = nearest_rows(&y, &cand, k, par);
        if k >= k_final {
            return c;
        }
        let k2 = (k + step.max(1)).min(k_final);
        let targets: Vec<u32> = nn.iter().map(|&i| samples_t[i as usize]).collect();
        let b = Mat::from_fn(samples_s.len(), k2, |i, j| {
            phi_t_rows[targets[i] as usize * kk + j] * weights_s[i].sqrt()
        });
        let mut atb = Mat::<f64>::zeros(k2, k2);
        matmul(
            atb.as_mut(),
            Accum::Replace,
            a_full.as_ref().get(.., ..k2).transpose(),
            b.as_ref(),
            1.0,
            Par::Seq,
        );
        c = spd_solve(gram.as_ref().get(..k2, ..k2), atb.as_ref());
    }
}

/// Final point map over all source rows: for each source row s, descend
/// on the target's edge graph from `start[s]` to a vertex whose embedding
/// is nearer to `Φ_S[s] C` than any of its neighbours'; then `sweeps`
/// rounds in which each row also tries its source neighbours' current
/// targets as starts (a PatchMatch-style propagation, Jacobi order so that
/// the result does not depend on the thread count).
///
/// `source_nbrs`/`target_nbrs` are compressed rows (offsets, neighbours)
/// over active rows.
#[allow(clippy::too_many_arguments)]
pub fn spread_by_descent(
    y_rows: &[f64],
    phi_t_rows: &[f64],
    kk: usize,
    k: usize,
    start: &[u32],
    source_nbrs: (&[u32], &[u32]),
    target_nbrs: (&[u32], &[u32]),
    sweeps: usize,
    par: crate::Parallelism,
) -> Vec<u32> {
    let dist = |s: usize, t: u32| -> f64 {
        let y = &y_rows[s * k..(s + 1) * k];
        let p = &phi_t_rows[t as usize * kk..t as usize * kk + k];
        y.iter().zip(p).map(|(a, b)| (a - b) * (a - b)).sum()
    };
    let descend = |s: usize, mut t: u32| -> (u32, f64) {
        let mut d = dist(s, t);
        loop {
            let (o, nb) = target_nbrs;
            let mut best = (t, d);
            for &u in &nb[o[t as usize] as usize..o[t as usize + 1] as usize] {
                let du = dist(s, u);
                if du < best.1 || (du == best.1 && u < best.0) {
                    best = (u, du);
                }
            }
            if best.0 == t {
                return (t, d);
            }
            (t, d) = best;
        }
    };
    let n = start.len();
    let run = |f: &(dyn Fn(usize) -> (u32, f64) + Sync)| -> Vec<(u32, f64)> {
        match par {
            crate::Parallelism::Sequential => (0..n).map(f).collect(),
            crate::Parallelism::Rayon => (0..n).into_par_iter().map(f).collect(),
        }
    };
    let mut cur = run(&|s| descend(s, start[s]));
    // rows whose own or some neighbour's target changed in the last round:
    // any other row would only retry the starts it tried last round
    // (every row's first round counts as a change)
    let mut changed = vec![true; n];
    for _ in 0..sweeps {
        let prev = cur.clone();
        let (o, nb) = source_nbrs;
        let nbrs = |s: usize| &nb[o[s] as usize..o[s + 1] as usize];
        cur = run(&|s| {
            let mut best = prev[s];
            if !changed[s] && nbrs(s).iter().all(|&u| !changed[u as usize]) {
                return best;
            }
            // each distinct start once (neighbours mostly share targets)
            let mut tried: Vec<u32> = Vec::with_capacity(8);
            tried.push(best.0);
            for &u in nbrs(s) {
                let cand = prev[u as usize].0;
                if tried.contains(&cand) {
                    continue;
                }
                tried.push(cand);
                let r = descend(s, cand);
                if r.1 < best.1 || (r.1 == best.1 && r.0 < best.0) {
                    best = r;
                }
            }
            best
        });
        if cur == prev {
            break;
        }
        for (c, (a, b)) in changed.iter_mut().zip(cur.iter().zip(&prev)) {
            *c = a.0 != b.0;
        }
    }
    cur.into_iter().map(|(t, _)| t).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Adjacency;
    use crate::synth::{creature, Pose};
    use crate::Parallelism;

    /// The descent with propagation written plainly (every neighbour's
    /// target retried every sweep): the reference the skipping version
    /// must reproduce exactly.
    fn plain_descent(
        y: &[f64],
        z: &[f64],
        k: usize,
        start: &[u32],
        src: &Adjacency,
        tgt: &Adjacency,
        sweeps: usize,
    ) -> Vec<u32> {
        let dist = |s: usize, t: u32| -> f64 {
            (0..k)
                .map(|j| (y[s * k + j] - z[t as usize * k + j]).powi(2))
                .sum()
        };
        let descend = |s: usize, mut t: u32| -> (u32, f64) {
            let mut d = dist(s, t);
            loop {
                let mut best = (t, d);
                for &u in tgt.row(t as usize).0 {
                    let du = dist(s, u);
                    if du < best.1 || (du == best.1 && u < best.0) {
                        best = (u, du);
                    }
                }
                if best.0 == t {
                    return (t, d);
                }
                (t, d) = best;
            }
        };
        let mut cur: Vec<(u32, f64)> = (0..start.len()).map(|s| descend(s, start[s])).collect();
        for _ in 0..sweeps {
            let prev = cur.clone();
            cur = (0..start.len())
                .map(|s| {
                    let mut best = prev[s];
                    for &u in src.row(s).0 {
                        let r = descend(s, prev[u as usize].0);
                        if r.1 < best.1 || (r.1 == best.1 && r.0 < best.0) {
                            best = r;
                        }
                    }
                    best
                })
                .collect();
        }
        cur.into_iter().map(|(t, _)| t).collect()
    }

    #[test]
    fn descent_with_skipped_rows_equals_the_plain_propagation() {
        let (src, tgt) = (creature(&Pose::numbered(1)), creature(&Pose::numbered(4)));
        let (adj_s, adj_t) = (Adjacency::from_mesh(&src), Adjacency::from_mesh(&tgt));
        // a bumpy embedding, so that the descent stops in local minima
        // and the propagation has work to do
        let k = 5;
        let embed = |p: [f64; 3]| {
            [
                p[0],
                p[1],
                p[2],
                (7.0 * p[0]).sin() * 0.3,
                (5.0 * p[1] + 3.0 * p[2]).cos() * 0.3,
            ]
        };
        let y: Vec<f64> = src.positions.iter().flat_map(|&p| embed(p)).collect();
        let z: Vec<f64> = tgt.positions.iter().flat_map(|&p| embed(p)).collect();
        let start: Vec<u32> = (0..src.n_vertices() as u32).map(|s| (s * 7) % 5).collect();
        let rows = |a: &Adjacency| (a.offsets.clone(), a.neighbours.clone());
        let (rs, rt) = (rows(&adj_s), rows(&adj_t));
        let mut differs_from_no_sweep = false;
        let none = spread_by_descent(
            &y,
            &z,
            k,
            k,
            &start,
            (&rs.0, &rs.1),
            (&rt.0, &rt.1),
            0,
            Parallelism::Sequential,
        );
        for sweeps in [1, 2, 4] {
            let got = spread_by_descent(
                &y,
                &z,
                k,
                k,
                &start,
                (&rs.0, &rs.1),
                (&rt.0, &rt.1),
                sweeps,
                Parallelism::Rayon,
            );
            let want = plain_descent(&y, &z, k, &start, &adj_s, &adj_t, sweeps);
            let differ = got.iter().zip(&want).filter(|(a, b)| a != b).count();
            assert_eq!(differ, 0, "{sweeps} sweeps: {differ} rows differ");
            differs_from_no_sweep |= got != none;
        }
        assert!(
            differs_from_no_sweep,
            "the propagation changed nothing: a weak test"
        );
    }
}
