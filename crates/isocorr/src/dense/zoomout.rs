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
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{Accum, Mat, MatMut, MatRef, Par};
use pulp::{Arch, Simd, WithSimd};
use rayon::prelude::*;

/// Row-major copy of the first `k` columns of `phi`: row r at
/// `[r * k .. (r + 1) * k]`.
///
/// A transpose by tiles of `TILE` rows: column by column over all n
/// rows, every write lands on another cache line of `out` (rows are
/// k · 8 bytes apart), and at n = 25K, k = 110 that plain loop was ≈ 3 %
/// of all CPU time of `match --dense`; a tile's part of `out` (TILE × k
/// doubles) stays in L1 while the k columns are read into it.
pub fn rows_of(phi: MatRef<'_, f64>, k: usize) -> Vec<f64> {
    let n = phi.nrows();
    let mut out = vec![0.0; n * k];
    if k == 0 {
        return out;
    }
    for (t, tile) in out.chunks_mut(TILE * k).enumerate() {
        let r0 = t * TILE;
        let rows = tile.len() / k;
        for j in 0..k {
            let c = phi.col(j).subrows(r0, rows);
            for (i, &x) in c.iter().enumerate() {
                tile[i * k + j] = x;
            }
        }
    }
    out
}

/// Rows per tile of [`rows_of`]: 32 rows of k ≤ 150 doubles is ≤ 38 KB.
const TILE: usize = 32;

/// [`rows_of`] written plainly (the reference in tests).
#[cfg(test)]
fn rows_of_plain(phi: MatRef<'_, f64>, k: usize) -> Vec<f64> {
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
    fit_rows(a.as_ref(), b.as_ref(), lambda_s, lambda_t, mu * ns as f64)
}

/// The k0 × k0 map (k0 = the rows' width) of least squares `a C ≈ b` over
/// the rows of `a` and `b` (pairs of source / target coefficient rows:
/// seeds, descriptors) plus the commutativity penalty `penalty · Σ_ij
/// C_ij² ((λS_i − λT_j) / λ_k0)²`; [`fit_from_seeds`] with penalty μ ·
/// n_seeds.
pub fn fit_rows(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    lambda_s: &[f64],
    lambda_t: &[f64],
    penalty: f64,
) -> Mat<f64> {
    let k0 = a.ncols();
    let mut ata = Mat::<f64>::zeros(k0, k0);
    matmul(
        ata.as_mut(),
        Accum::Replace,
        a.transpose(),
        a,
        1.0,
        Par::Seq,
    );
    let mut atb = Mat::<f64>::zeros(k0, k0);
    matmul(
        atb.as_mut(),
        Accum::Replace,
        a.transpose(),
        b,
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
                penalty * ((lambda_s[r] - lambda_t[j]) / scale).powi(2)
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
/// Brute force by blocks of a matrix product: ‖t‖² − 2 y·t, then the
/// argmin of each row's m values by [`argmin_sum`].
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
    let arch = Arch::new();
    // the two per-chunk matrices are kept per thread (`for_each_init`):
    // m × CHUNK f32 is 2 MB at m = 2000, and a fresh one per chunk was
    // page-faulted in afresh on every call
    let new_buffers = || (Mat::<f32>::zeros(k, CHUNK), Mat::<f32>::zeros(m, CHUNK));
    let work = |(ym, s): &mut (Mat<f32>, Mat<f32>), (ci, out): (usize, &mut [u32])| {
        let r0 = ci * CHUNK;
        let rows = out.len();
        let mut ym = ym.as_mut().get_mut(.., ..rows);
        for i in 0..rows {
            for j in 0..k {
                ym[(j, i)] = y[(r0 + i) * k + j] as f32;
            }
        }
        // m × rows, so that each row's m products are one contiguous
        // column (the argmin below streams it; row-major access strode by
        // `rows` and was most of this function's time)
        let mut s = s.as_mut().get_mut(.., ..rows);
        matmul(
            s.rb_mut(),
            Accum::Replace,
            cm.transpose(),
            ym.rb(),
            -2.0f32,
            Par::Seq,
        );
        for (i, o) in out.iter_mut().enumerate() {
            let col = s
                .rb()
                .col(i)
                .try_as_col_major()
                .expect("column-major")
                .as_slice();
            *o = argmin_sum(arch, col, &norms);
        }
    };
    let mut out = vec![0u32; n];
    match par {
        crate::Parallelism::Sequential => {
            let mut buf = new_buffers();
            out.chunks_mut(CHUNK)
                .enumerate()
                .for_each(|c| work(&mut buf, c))
        }
        crate::Parallelism::Rayon => out
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each_init(new_buffers, work),
    }
    out
}

/// The index t of the smallest `p[t] + q[t]` (f32 sums), the lowest index
/// on a tie; NaN sums are never chosen, and 0 is returned when no sum is
/// below +∞ — exactly what the plain loop [`argmin_sum_scalar`] returns.
///
/// Why a kernel: the plain loop (a compare and a data-dependent branch per
/// candidate) took longer than the f32 matrix product feeding it (3.5 % vs
/// 2 % of all CPU time of `match --dense` on dog0→dog3). Here each SIMD
/// lane keeps its own running minimum and index (a strict `<`, so each
/// lane keeps its first occurrence), four such accumulators side by side
/// to hide the compare–select latency, and the lanes are combined by
/// (value, index) at the end: the same index as the sequential loop.
pub fn argmin_sum(arch: Arch, p: &[f32], q: &[f32]) -> u32 {
    arch.dispatch(ArgminSum { p, q })
}

/// Reference for [`argmin_sum`]: the sequential loop.
pub fn argmin_sum_scalar(p: &[f32], q: &[f32]) -> u32 {
    let mut best = f32::INFINITY;
    let mut arg = 0u32;
    for (t, (&a, &b)) in p.iter().zip(q).enumerate() {
        let d = a + b;
        if d < best {
            best = d;
            arg = t as u32;
        }
    }
    arg
}

struct ArgminSum<'a> {
    p: &'a [f32],
    q: &'a [f32],
}

impl WithSimd for ArgminSum<'_> {
    type Output = u32;

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> u32 {
        let ArgminSum { p, q } = self;
        let len = p.len().min(q.len());
        let (p, q) = (&p[..len], &q[..len]);
        let lanes = S::F32_LANES;
        const ACC: usize = 4;
        // the SIMD head covers whole groups of ACC vectors; the rest goes
        // through the scalar loop below, which continues the sequential
        // order (every tail index is above every head index)
        let head = len / (lanes * ACC) * (lanes * ACC);
        let (ph, _) = S::as_simd_f32s(&p[..head]);
        let (qh, _) = S::as_simd_f32s(&q[..head]);
        let iota: Vec<u32> = (0..(lanes * ACC) as u32).collect();
        let mut idx: [S::u32s; ACC] =
            std::array::from_fn(|a| simd.partial_load_u32s(&iota[a * lanes..(a + 1) * lanes]));
        let step = simd.splat_u32s((lanes * ACC) as u32);
        let mut best = [simd.splat_f32s(f32::INFINITY); ACC];
        let mut arg = [simd.splat_u32s(0); ACC];
        for (pv, qv) in ph.chunks_exact(ACC).zip(qh.chunks_exact(ACC)) {
            for a in 0..ACC {
                let d = simd.add_f32s(pv[a], qv[a]);
                let lt = simd.less_than_f32s(d, best[a]);
                best[a] = simd.select_f32s(lt, d, best[a]);
                arg[a] = simd.select_u32s(lt, idx[a], arg[a]);
                idx[a] = simd.add_u32s(idx[a], step);
            }
        }
        let (mut b, mut t) = (f32::INFINITY, 0u32);
        let mut bv = vec![0f32; lanes];
        let mut av = vec![0u32; lanes];
        for a in 0..ACC {
            simd.partial_store_f32s(&mut bv, best[a]);
            simd.partial_store_u32s(&mut av, arg[a]);
            for (&x, &i) in bv.iter().zip(&av) {
                // a lane that never found a value below +∞ holds (∞, 0),
                // which can only tie the initial (∞, 0)
                if x < b || (x == b && i < t) {
                    (b, t) = (x, i);
                }
            }
        }
        for (i, (&x, &y)) in p[head..].iter().zip(&q[head..]).enumerate() {
            let d = x + y;
            if d < b {
                (b, t) = (d, (head + i) as u32);
            }
        }
        t
    }
}

/// `Y = rows(Φ[rows, ..k]) · C` as a row-major n × k' block (C is k × k').
///
/// The product is written straight into the row-major result, and when
/// `rows` is every row in order (the full-vertex steps) Φ is read in place
/// instead of gathered: at 25K rows each skipped copy was an n × k matrix
/// (22 MB at k 110) allocated, page-faulted in and transposed.
pub fn embed_rows(phi_rows: &[f64], kk: usize, rows: &[u32], c: MatRef<'_, f64>) -> Vec<f64> {
    let (k, k2) = (c.nrows(), c.ncols());
    let n = rows.len();
    let mut out = vec![0.0; n * k2];
    let dst = MatMut::from_row_major_slice_mut(&mut out, n, k2);
    let all = n * kk == phi_rows.len() && rows.iter().enumerate().all(|(i, &r)| r as usize == i);
    if all {
        let a = MatRef::from_row_major_slice(phi_rows, n, kk.max(1)).get(.., ..k);
        matmul(dst, Accum::Replace, a, c, 1.0, Par::Seq);
    } else {
        let a = gather(phi_rows, kk, rows, k);
        let a = MatRef::from_row_major_slice(&a, n, k);
        matmul(dst, Accum::Replace, a, c, 1.0, Par::Seq);
    }
    out
}

/// Rows `rows` of a row-major K-wide matrix, first k columns, row i
/// scaled by √w_i: row-major (rows.len() × k).
fn weighted_rows(phi_rows: &[f64], kk: usize, rows: &[u32], w: &[f64], k: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(rows.len() * k);
    for (&r, &wi) in rows.iter().zip(w) {
        let s = wi.sqrt();
        out.extend(
            phi_rows[r as usize * kk..r as usize * kk + k]
                .iter()
                .map(|x| x * s),
        );
    }
    out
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
        if k >= k_final {
            return c;
        }
        let (y, cand) =
            sample_embeddings(phi_s_rows, phi_t_rows, kk, samples_s, samples_t, c.as_ref());
        let nn = nearest_rows(&y, &cand, k, par);
        let k2 = (k + step.max(1)).min(k_final);
        let targets: Vec<u32> = nn.iter().map(|&i| samples_t[i as usize]).collect();
        let b = weighted_rows(phi_t_rows, kk, &targets, weights_s, k2);
        let mut atb = Mat::<f64>::zeros(k2, k2);
        matmul(
            atb.as_mut(),
            Accum::Replace,
            a_full.as_ref().get(.., ..k2).transpose(),
            MatRef::from_row_major_slice(&b, targets.len(), k2),
            1.0,
            Par::Seq,
        );
        c = spd_solve(gram.as_ref().get(..k2, ..k2), atb.as_ref());
    }
}

/// The map of size `k` (k × k) of the samples' point map read from `c`:
/// each source sample's nearest target sample by the adjoint read-out,
/// then the weighted least squares `Σ_q w_q ‖Φ_S[q, ..k] C − Φ_T[t(q),
/// ..k]‖²`. With k below c's size this is ZoomOut's restart: the point
/// map of a large C summarised by a small one.
#[allow(clippy::too_many_arguments)]
pub fn project_on_samples(
    phi_s_rows: &[f64],
    phi_t_rows: &[f64],
    kk: usize,
    (samples_s, weights_s): (&[u32], &[f64]),
    samples_t: &[u32],
    c: MatRef<'_, f64>,
    k: usize,
    par: crate::Parallelism,
) -> Mat<f64> {
    let k = k.min(kk);
    let (y, cand) = sample_embeddings(phi_s_rows, phi_t_rows, kk, samples_s, samples_t, c);
    let nn = nearest_rows(&y, &cand, c.nrows(), par);
    let targets: Vec<u32> = nn.iter().map(|&i| samples_t[i as usize]).collect();
    let (gram, a) = weighted_block(phi_s_rows, kk, samples_s, weights_s, k);
    refit_samples(
        gram.as_ref(),
        a.as_ref(),
        phi_t_rows,
        kk,
        &targets,
        weights_s,
        k,
    )
}

/// Row-major side-by-side `[a | b]` of two n × k row-major blocks.
fn side_by_side(a: &[f64], b: &[f64], k: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(a.len() + b.len());
    for (ra, rb) in a.chunks_exact(k.max(1)).zip(b.chunks_exact(k.max(1))) {
        out.extend_from_slice(ra);
        out.extend_from_slice(rb);
    }
    out
}

/// The embeddings of the **bijective** read-out of the map S → T from the
/// forward map C (Φ_S C ≈ Φ_T ∘ t) and the backward map D (Φ_T D ≈ Φ_S ∘
/// u), both k × k: t(s) = argmin_τ ‖Φ_S\[s\] − Φ_T\[τ\] Cᵀ‖² + ‖Φ_S\[s\] −
/// Φ_T\[τ\] D‖², i.e. queries `[Φ_S[s] | Φ_S[s]]` against candidates
/// `[Φ_T[τ] Cᵀ | Φ_T[τ] D]` (2k wide). The first term is the adjoint
/// read-out of [`sample_embeddings`]; the second asks that τ go back to s
/// under the backward map (the bijectivity term of Ren et al. 2021,
/// "Discrete optimization for shape matching"). The map T → S is the
/// same call with the meshes and maps swapped.
pub fn bijective_embeddings(
    phi_s_rows: &[f64],
    phi_t_rows: &[f64],
    kk: usize,
    rows_s: &[u32],
    rows_t: &[u32],
    c: MatRef<'_, f64>,
    d: MatRef<'_, f64>,
) -> (Vec<f64>, Vec<f64>) {
    let k = c.nrows();
    let y = gather(phi_s_rows, kk, rows_s, k);
    let z1 = embed_rows(phi_t_rows, kk, rows_t, c.transpose());
    let z2 = embed_rows(phi_t_rows, kk, rows_t, d);
    (side_by_side(&y, &y, k), side_by_side(&z1, &z2, k))
}

/// Weighted Gram matrix `Σ_q w_q Φ[q, ..k]ᵀ Φ[q, ..k]` of sample rows and
/// the weighted sample block itself (rows scaled by √w).
fn weighted_block(
    phi_rows: &[f64],
    kk: usize,
    rows: &[u32],
    w: &[f64],
    k: usize,
) -> (Mat<f64>, Mat<f64>) {
    let a = Mat::from_fn(rows.len(), k, |i, j| {
        phi_rows[rows[i] as usize * kk + j] * w[i].sqrt()
    });
    let mut gram = Mat::<f64>::zeros(k, k);
    matmul(
        gram.as_mut(),
        Accum::Replace,
        a.transpose(),
        a.as_ref(),
        1.0,
        Par::Seq,
    );
    (gram, a)
}

/// Weighted least-squares refit at size k2 of the map sending sample i
/// (row `a` of the weighted block) to target row `targets[i]`.
fn refit_samples(
    gram: MatRef<'_, f64>,
    a: MatRef<'_, f64>,
    phi_t_rows: &[f64],
    kk: usize,
    targets: &[u32],
    w: &[f64],
    k2: usize,
) -> Mat<f64> {
    let b = weighted_rows(phi_t_rows, kk, targets, w, k2);
    let mut atb = Mat::<f64>::zeros(k2, k2);
    matmul(
        atb.as_mut(),
        Accum::Replace,
        a.get(.., ..k2).transpose(),
        MatRef::from_row_major_slice(&b, targets.len(), k2),
        1.0,
        Par::Seq,
    );
    spd_solve(gram.get(..k2, ..k2), atb.as_ref())
}

/// [`zoomout_on_samples`] with the bijective read-out
/// ([`bijective_embeddings`]) in both directions: each step reads the
/// source samples' map from (C, D) and the target samples' map from
/// (D, C), then refits C from the first (source cell weights) and D from
/// the second (target cell weights) one size up. Returns (C, D) at
/// k_final.
#[allow(clippy::too_many_arguments)]
pub fn zoomout_on_samples_bijective(
    phi_s_rows: &[f64],
    phi_t_rows: &[f64],
    kk: usize,
    (samples_s, weights_s): (&[u32], &[f64]),
    (samples_t, weights_t): (&[u32], &[f64]),
    c0: Mat<f64>,
    d0: Mat<f64>,
    k_final: usize,
    step: usize,
    par: crate::Parallelism,
) -> (Mat<f64>, Mat<f64>) {
    let k_final = k_final.min(kk);
    let (gram_s, a_s) = weighted_block(phi_s_rows, kk, samples_s, weights_s, k_final);
    let (gram_t, a_t) = weighted_block(phi_t_rows, kk, samples_t, weights_t, k_final);
    let (mut c, mut d) = (c0, d0);
    loop {
        let k = c.nrows();
        if k >= k_final {
            return (c, d);
        }
        let (y, z) = bijective_embeddings(
            phi_s_rows,
            phi_t_rows,
            kk,
            samples_s,
            samples_t,
            c.as_ref(),
            d.as_ref(),
        );
        let nn_f = nearest_rows(&y, &z, 2 * k, par);
        let (y, z) = bijective_embeddings(
            phi_t_rows,
            phi_s_rows,
            kk,
            samples_t,
            samples_s,
            d.as_ref(),
            c.as_ref(),
        );
        let nn_b = nearest_rows(&y, &z, 2 * k, par);
        let k2 = (k + step.max(1)).min(k_final);
        let t_f: Vec<u32> = nn_f.iter().map(|&i| samples_t[i as usize]).collect();
        let t_b: Vec<u32> = nn_b.iter().map(|&i| samples_s[i as usize]).collect();
        c = refit_samples(
            gram_s.as_ref(),
            a_s.as_ref(),
            phi_t_rows,
            kk,
            &t_f,
            weights_s,
            k2,
        );
        d = refit_samples(
            gram_t.as_ref(),
            a_t.as_ref(),
            phi_s_rows,
            kk,
            &t_b,
            weights_t,
            k2,
        );
    }
}

/// [`point_map_all_rows`] with the bijective read-out from (C, D).
#[allow(clippy::too_many_arguments)]
pub fn point_map_all_rows_bijective(
    phi_s_rows: &[f64],
    phi_t_rows: &[f64],
    kk: usize,
    c: MatRef<'_, f64>,
    d: MatRef<'_, f64>,
    start: &[u32],
    source_nbrs: (&[u32], &[u32]),
    target_nbrs: (&[u32], &[u32]),
    sweeps: usize,
    par: crate::Parallelism,
) -> Vec<u32> {
    let k = c.nrows();
    let n_t = phi_t_rows.len() / kk.max(1);
    let all_s: Vec<u32> = (0..start.len() as u32).collect();
    let all_t: Vec<u32> = (0..n_t as u32).collect();
    let (y, z) = bijective_embeddings(phi_s_rows, phi_t_rows, kk, &all_s, &all_t, c, d);
    spread_by_descent(
        &y,
        &z,
        2 * k,
        2 * k,
        start,
        source_nbrs,
        target_nbrs,
        sweeps,
        par,
    )
}

/// The functional map (k2 × k2) of a point map over **all** source rows,
/// `target_rows[s]` = the target row of source row s: the mass-weighted
/// least squares `Σ_s m_s ‖Φ_S[s, ..k2] C − Φ_T[t(s), ..k2]‖²`. The rows
/// are M-orthonormal eigenvectors scaled to unit area (Φᵀ M Φ = area · I),
/// so the normal equations are diagonal and C = Φ_Sᵀ M Φ_T\[t\] / area
/// (pyFM's `p2p_to_FM` with the mass does the same), computed without
/// the n × k2² Gram matrix.
///
/// The sum over rows runs in fixed chunks added in chunk order, so the
/// result does not depend on the thread count.
#[allow(clippy::too_many_arguments)]
pub fn refit_all_rows(
    phi_s_rows: &[f64],
    phi_t_rows: &[f64],
    kk: usize,
    mass_s: &[f64],
    target_rows: &[u32],
    k2: usize,
    par: crate::Parallelism,
) -> Mat<f64> {
    let n = target_rows.len();
    let area: f64 = mass_s.iter().sum();
    const CHUNK: usize = 4096;
    let part = |c0: usize| -> Mat<f64> {
        let rows = CHUNK.min(n - c0);
        // both blocks gathered row by row (contiguous runs of Φ's rows; a
        // column-major fill read Φ k·8 bytes apart) and handed to the
        // product as row-major views: the same numbers, the same product
        let mut a = Vec::with_capacity(rows * k2);
        for (r, &m) in mass_s[c0..c0 + rows].iter().enumerate() {
            let row = &phi_s_rows[(c0 + r) * kk..(c0 + r) * kk + k2];
            a.extend(row.iter().map(|x| x * m));
        }
        let b = gather(phi_t_rows, kk, &target_rows[c0..c0 + rows], k2);
        let mut atb = Mat::<f64>::zeros(k2, k2);
        matmul(
            atb.as_mut(),
            Accum::Replace,
            MatRef::from_row_major_slice(&a, rows, k2).transpose(),
            MatRef::from_row_major_slice(&b, rows, k2),
            1.0,
            Par::Seq,
        );
        atb
    };
    let starts: Vec<usize> = (0..n).step_by(CHUNK).collect();
    let parts: Vec<Mat<f64>> = match par {
        crate::Parallelism::Sequential => starts.iter().map(|&c0| part(c0)).collect(),
        crate::Parallelism::Rayon => starts.par_iter().map(|&c0| part(c0)).collect(),
    };
    let mut c = Mat::<f64>::zeros(k2, k2);
    for p in &parts {
        c += p;
    }
    c * faer::Scale(1.0 / area)
}

/// The point map over all source rows read from C (k × k) by the adjoint
/// read-out (see [`sample_embeddings`]): each source row's target found by
/// [`spread_by_descent`] from `start[s]`.
#[allow(clippy::too_many_arguments)]
pub fn point_map_all_rows(
    phi_s_rows: &[f64],
    phi_t_rows: &[f64],
    kk: usize,
    c: MatRef<'_, f64>,
    start: &[u32],
    source_nbrs: (&[u32], &[u32]),
    target_nbrs: (&[u32], &[u32]),
    sweeps: usize,
    par: crate::Parallelism,
) -> Vec<u32> {
    let k = c.nrows();
    let n_t = phi_t_rows.len() / kk.max(1);
    let all_t: Vec<u32> = (0..n_t as u32).collect();
    // the queries are Φ_S's own rows (first k of kk columns), read in place
    let z = embed_rows(phi_t_rows, kk, &all_t, c.transpose());
    descend_all(
        (phi_s_rows, kk),
        &z,
        k,
        k,
        start,
        source_nbrs,
        target_nbrs,
        sweeps,
        par,
    )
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
    descend_all(
        (y_rows, k),
        phi_t_rows,
        kk,
        k,
        start,
        source_nbrs,
        target_nbrs,
        sweeps,
        par,
    )
}

/// [`spread_by_descent`] with the queries' row stride given: query s is
/// `y_rows[s * stride..s * stride + k]`.
#[allow(clippy::too_many_arguments)]
fn descend_all(
    (y_rows, stride): (&[f64], usize),
    phi_t_rows: &[f64],
    kk: usize,
    k: usize,
    start: &[u32],
    source_nbrs: (&[u32], &[u32]),
    target_nbrs: (&[u32], &[u32]),
    sweeps: usize,
    par: crate::Parallelism,
) -> Vec<u32> {
    let arch = Arch::new();
    let descend = |s: usize, t: u32| -> (u32, f64) {
        arch.dispatch(Descend {
            y: &y_rows[s * stride..s * stride + k],
            phi_t_rows,
            kk,
            target_nbrs,
            start: t,
        })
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

/// One descent of [`spread_by_descent`]: from `start`, move to the
/// neighbour nearest `y` in the embedding while one is strictly nearer
/// (lowest index on a tie); returns the vertex and its squared distance.
/// Written as a `pulp` kernel because the squared distances of k ≈ 100
/// doubles are the descent's whole cost and a plain sum (one dependent add
/// per element) does not vectorise: four SIMD accumulators do (runtime
/// dispatch, as in the eigen-solve's kernels; the summation order depends
/// only on k and the machine's SIMD width, never on the thread count).
struct Descend<'a> {
    y: &'a [f64],
    phi_t_rows: &'a [f64],
    kk: usize,
    target_nbrs: (&'a [u32], &'a [u32]),
    start: u32,
}

impl WithSimd for Descend<'_> {
    type Output = (u32, f64);

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> (u32, f64) {
        let Descend {
            y,
            phi_t_rows,
            kk,
            target_nbrs: (o, nb),
            start,
        } = self;
        let k = y.len();
        let (yh, yt) = S::as_simd_f64s(y);
        // a macro, not a closure: closures do not inherit the target
        // features, and the intrinsics then run as calls (measured: several
        // times slower than the scalar loop)
        macro_rules! dist {
            ($t:expr) => {
                sq_dist(
                    simd,
                    (yh, yt),
                    &phi_t_rows[$t as usize * kk..$t as usize * kk + k],
                )
            };
        }
        let (mut t, mut d) = (start, dist!(start));
        loop {
            let mut best = (t, d);
            for &u in &nb[o[t as usize] as usize..o[t as usize + 1] as usize] {
                let du = dist!(u);
                if du < best.1 || (du == best.1 && u < best.0) {
                    best = (u, du);
                }
            }
            if best.0 == t {
                return (t, d);
            }
            (t, d) = best;
        }
    }
}

/// ‖y − p‖² with four SIMD accumulators (`y` already split by
/// `S::as_simd_f64s`).
#[inline(always)]
fn sq_dist<S: Simd>(simd: S, (yh, yt): (&[S::f64s], &[f64]), p: &[f64]) -> f64 {
    let (ph, pt) = S::as_simd_f64s(p);
    let mut acc = [simd.splat_f64s(0.0); 4];
    let mut it = yh.chunks_exact(4).zip(ph.chunks_exact(4));
    for (a, b) in &mut it {
        for l in 0..4 {
            let d = simd.sub_f64s(a[l], b[l]);
            acc[l] = simd.mul_add_f64s(d, d, acc[l]);
        }
    }
    let rest = yh.len() / 4 * 4;
    for (l, (&a, &b)) in yh[rest..].iter().zip(&ph[rest..]).enumerate() {
        let d = simd.sub_f64s(a, b);
        acc[l] = simd.mul_add_f64s(d, d, acc[l]);
    }
    let v = simd.add_f64s(simd.add_f64s(acc[0], acc[1]), simd.add_f64s(acc[2], acc[3]));
    simd.reduce_sum_f64s(v)
        + yt.iter()
            .zip(pt)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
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
        // the same descent kernel: what is checked is the skipping
        let descend = |s: usize, t: u32| -> (u32, f64) {
            Arch::new().dispatch(Descend {
                y: &y[s * k..(s + 1) * k],
                phi_t_rows: z,
                kk: k,
                target_nbrs: (&tgt.offsets[..], &tgt.neighbours[..]),
                start: t,
            })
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

    /// Unit-area spectrum rows (#A × k, row-major) and masses of a mesh.
    fn unit_spectrum(mesh: &crate::mesh::TriMesh, k: usize) -> (Vec<f64>, Vec<f64>) {
        let lap = crate::dense::laplacian::cotan_laplacian(mesh);
        let e = crate::dense::eigen::smallest_eigenpairs(&lap, k, &Default::default()).unwrap();
        let s = lap.area().sqrt();
        let rows = rows_of(e.vectors.as_ref(), k)
            .iter()
            .map(|x| x * s)
            .collect();
        (rows, lap.mass)
    }

    #[test]
    fn refit_over_all_rows_is_the_mass_weighted_least_squares_fit() {
        let (src, tgt) = (creature(&Pose::numbered(1)), creature(&Pose::numbered(4)));
        let k = 12;
        let (phi_s, mass_s) = unit_spectrum(&src, k);
        let (phi_t, _) = unit_spectrum(&tgt, k);
        let n_s = mass_s.len();
        let n_t = phi_t.len() / k;
        // a scrambled map, so that C is far from the identity
        let map: Vec<u32> = (0..n_s as u32)
            .map(|s| (s * 37 + 11) % n_t as u32)
            .collect();
        let k2 = 9;
        let got = refit_all_rows(&phi_s, &phi_t, k, &mass_s, &map, k2, Parallelism::Rayon);
        // the normal equations written out: (Aᵀ M A) C = Aᵀ M B
        let a = Mat::from_fn(n_s, k2, |i, j| phi_s[i * k + j] * mass_s[i].sqrt());
        let b = Mat::from_fn(n_s, k2, |i, j| {
            phi_t[map[i] as usize * k + j] * mass_s[i].sqrt()
        });
        let gram = a.transpose() * &a;
        let atb = a.transpose() * &b;
        let want = spd_solve(gram.as_ref(), atb.as_ref());
        let scale = (0..k2)
            .flat_map(|i| (0..k2).map(move |j| (i, j)))
            .map(|(i, j)| want[(i, j)].abs())
            .fold(0.0f64, f64::max);
        assert!(scale > 0.05, "a weak test: C is nearly zero ({scale})");
        for i in 0..k2 {
            for j in 0..k2 {
                assert!(
                    (got[(i, j)] - want[(i, j)]).abs() < 1e-6 * scale,
                    "C[{i},{j}]: {} vs {}",
                    got[(i, j)],
                    want[(i, j)]
                );
            }
        }
        // the identity map of a mesh to itself is the identity
        let id: Vec<u32> = (0..n_s as u32).collect();
        let c = refit_all_rows(&phi_s, &phi_s, k, &mass_s, &id, k, Parallelism::Sequential);
        for i in 0..k {
            for j in 0..k {
                let e = if i == j { 1.0 } else { 0.0 };
                assert!(
                    (c[(i, j)] - e).abs() < 1e-6,
                    "identity C[{i},{j}] = {}",
                    c[(i, j)]
                );
            }
        }
        // the same bits for any thread count
        let seq = refit_all_rows(
            &phi_s,
            &phi_t,
            k,
            &mass_s,
            &map,
            k2,
            Parallelism::Sequential,
        );
        assert_eq!(seq, got);
    }

    #[test]
    fn bijective_read_out_of_the_identity_is_the_identity_and_penalises_a_bad_backward_map() {
        let src = creature(&Pose::numbered(2));
        let k = 10;
        let (phi, _) = unit_spectrum(&src, k);
        let n = phi.len() / k;
        let rows: Vec<u32> = (0..n as u32).collect();
        let eye = Mat::<f64>::identity(k, k);
        let (y, z) = bijective_embeddings(&phi, &phi, k, &rows, &rows, eye.as_ref(), eye.as_ref());
        assert_eq!((y.len(), z.len()), (n * 2 * k, n * 2 * k));
        let nn = nearest_rows(&y, &z, 2 * k, Parallelism::Rayon);
        // each row goes to itself, or to a row whose embedding is as near
        // (f32 distances: within their rounding)
        let dist = |a: usize, b: usize| -> f64 {
            (0..2 * k)
                .map(|j| (y[a * 2 * k + j] - z[b * 2 * k + j]).powi(2))
                .sum()
        };
        let norm2 = |a: usize| -> f64 { (0..2 * k).map(|j| y[a * 2 * k + j].powi(2)).sum() };
        for (s, &t) in nn.iter().enumerate() {
            assert!(
                dist(s, t as usize) <= 1e-5 * norm2(s),
                "row {s} sent to {t} at {:.2e} (own distance 0)",
                dist(s, t as usize)
            );
        }
        // a backward map that negates the non-constant functions moves the
        // candidates' second half, and with it the read-out
        let flip = Mat::<f64>::from_fn(k, k, |i, j| match (i == j, i) {
            (true, 0) => 1.0,
            (true, _) => -1.0,
            _ => 0.0,
        });
        let (y, z) = bijective_embeddings(&phi, &phi, k, &rows, &rows, eye.as_ref(), flip.as_ref());
        let nn2 = nearest_rows(&y, &z, 2 * k, Parallelism::Rayon);
        assert_ne!(nn, nn2, "the backward map did not enter the read-out");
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
    /// The SIMD argmin against the sequential loop, on lengths that leave
    /// every kind of tail (below one SIMD group, not a multiple of the
    /// lane count), with many exact ties (small integers), the minimum in
    /// the head, in the tail and repeated across lanes, and NaN / ∞ sums.
    /// Fails if a lane, an accumulator or the tail is dropped, or if a tie
    /// goes to a higher index.
    #[test]
    fn simd_argmin_is_the_sequential_argmin() {
        let arch = Arch::new();
        let mut s = 12345u64;
        let mut next = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 33) as u32
        };
        let mut checked_tail_min = false;
        for len in [0usize, 1, 7, 31, 32, 33, 95, 200, 1999, 2048] {
            for trial in 0..40 {
                let mut p: Vec<f32> = (0..len).map(|_| (next() % 9) as f32).collect();
                let q: Vec<f32> = (0..len).map(|_| (next() % 5) as f32 * 0.5).collect();
                match trial % 5 {
                    // a unique minimum at a random place
                    1 if len > 0 => p[next() as usize % len] = -3.0,
                    // NaN and ∞ sprinkled in
                    2 if len > 0 => {
                        for _ in 0..len / 3 + 1 {
                            p[next() as usize % len] = f32::NAN;
                            p[next() as usize % len] = f32::INFINITY;
                        }
                    }
                    // nothing below ∞
                    3 => p.iter_mut().for_each(|x| *x = f32::NAN),
                    // the minimum only in the last element (the tail)
                    4 if len > 0 => {
                        p[len - 1] = -5.0;
                        checked_tail_min |= len % 32 != 0;
                    }
                    _ => {}
                }
                let want = argmin_sum_scalar(&p, &q);
                assert_eq!(argmin_sum(arch, &p, &q), want, "len {len}, trial {trial}");
            }
        }
        assert!(checked_tail_min);
    }

    /// The tiled transpose and the in-place product against the plain
    /// copies: the same numbers (the transpose bit for bit), at row counts
    /// that are not a multiple of the tile.
    #[test]
    fn row_major_copies_and_embeddings_match_the_plain_ones() {
        for (n, k) in [(1usize, 1usize), (33, 5), (100, 110), (65, 0)] {
            let phi =
                Mat::<f64>::from_fn(n, k.max(1), |i, j| ((i * 31 + j * 17) % 23) as f64 - 11.0);
            let phi = phi.as_ref().get(.., ..k);
            assert_eq!(rows_of(phi, k), rows_of_plain(phi, k), "n {n}, k {k}");
        }
        let (n, kk, k) = (301usize, 12usize, 9usize);
        let phi = rows_of(
            Mat::<f64>::from_fn(n, kk, |i, j| (0.37 * (i * kk + j) as f64).sin()).as_ref(),
            kk,
        );
        let c = Mat::<f64>::from_fn(k, k, |i, j| (1.3 * (i + 2 * j) as f64).cos());
        let all: Vec<u32> = (0..n as u32).collect();
        let some: Vec<u32> = (0..n as u32).rev().step_by(3).collect();
        for rows in [&all, &some] {
            let got = embed_rows(&phi, kk, rows, c.as_ref());
            for (i, &r) in rows.iter().enumerate() {
                for j in 0..k {
                    let want: f64 = (0..k).map(|q| phi[r as usize * kk + q] * c[(q, j)]).sum();
                    assert!(
                        (got[i * k + j] - want).abs() <= 1e-12 * k as f64,
                        "row {r}, column {j}: {} vs {want}",
                        got[i * k + j]
                    );
                }
            }
        }
    }

    /// The SIMD descent against scalar distances: at widths that leave
    /// tails (k = 1, 3, 37, 100, 101) it stops at a vertex no neighbour of
    /// which is nearer, and reports that vertex's squared distance. Fails
    /// if a lane or the tail is dropped from the sum.
    #[test]
    fn the_simd_descent_stops_at_a_scalar_local_minimum_with_its_distance() {
        let tgt = creature(&Pose::numbered(4));
        let adj = Adjacency::from_mesh(&tgt);
        let n = tgt.n_vertices();
        for k in [1usize, 3, 37, 100, 101] {
            // smooth functions of position, so the descent travels far
            let z: Vec<f64> = (0..n)
                .flat_map(|v| {
                    let p = tgt.positions[v];
                    (0..k).map(move |j| ((j + 1) as f64 * 0.7 * p[j % 3] + j as f64).sin())
                })
                .collect();
            let scalar = |y: &[f64], t: u32| -> f64 {
                (0..k).map(|j| (y[j] - z[t as usize * k + j]).powi(2)).sum()
            };
            for probe in [0usize, n / 3, n - 1] {
                let y: Vec<f64> = z[probe * k..(probe + 1) * k]
                    .iter()
                    .map(|x| x + 0.01)
                    .collect();
                let (t, d) = Arch::new().dispatch(Descend {
                    y: &y,
                    phi_t_rows: &z,
                    kk: k,
                    target_nbrs: (&adj.offsets, &adj.neighbours),
                    start: ((probe + n / 2) % n) as u32,
                });
                let want = scalar(&y, t);
                assert!(
                    (d - want).abs() <= 1e-12 * want.max(1.0),
                    "k {k}: {d} vs {want}"
                );
                for &u in adj.row(t as usize).0 {
                    assert!(
                        scalar(&y, u) >= want - 1e-12 * want.max(1.0),
                        "k {k}: neighbour {u} is nearer than the stop {t}"
                    );
                }
            }
        }
    }
}
