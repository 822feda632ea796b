//! Coarse-space eigen-solve (in the spirit of Nasikun, Brandt &
//! Hildebrandt 2018, "Fast approximation of Laplace–Beltrami
//! eigenproblems"): a smooth partition-of-unity prolongation P (#A × m)
//! from m grid-sampled vertices, the Galerkin problem Pᵀ W P u = μ Pᵀ M P u
//! solved on the coarse space, then shift-invert subspace iterations with
//! Rayleigh–Ritz on the full mesh, started from P U, until every wanted
//! pair's true relative residual is at most the tolerance.
//!
//! Why: the block Lanczos of [`super::eigen`] needs a basis of ≈ 3k
//! vectors and so ≈ 18·n·k² flops of orthogonalisation; a subspace
//! iteration on p ≈ k + k/4 vectors costs ≈ 6·n·p² per step, so it wins
//! only when a good start needs very few steps. Measured (docs/dense.md):
//! it does not — the prolonged start needs ≈ 5 steps for the dense map's
//! accuracy, which is slower than the Lanczos on 25K meshes — so this is an
//! option ([`super::eigen::EigenMethod::Coarse`]), not the default.

use super::eigen::{sym_evd, EigenError, EigenTimings, Eigenpairs, ShiftInvert};
use super::laplacian::Laplacian;
use faer::linalg::matmul::matmul;
use faer::reborrow::ReborrowMut;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Accum, Mat, Par};
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::time::Instant;

/// Tuning of the coarse-space solve.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct CoarseOptions {
    /// About this many coarse sample vertices (grid sample). Default 1500.
    pub samples: usize,
    /// Support radius of each sample's weight, in grid cells
    /// (sqrt(area / samples)). Default 2.
    pub radius: f64,
    /// Extra subspace columns beyond k, as a fraction of k (at least 8).
    /// Default 0.25.
    pub extra: f64,
    /// Stop when every wanted pair's relative residual
    /// ‖Wφ − λMφ‖_{M⁻¹} / max(λ, 4π/area) is at most this. Default 1e-5.
    pub tolerance: f64,
    /// At most this many fine subspace iterations. Default 30.
    pub max_iterations: usize,
}

impl Default for CoarseOptions {
    fn default() -> Self {
        CoarseOptions {
            samples: 1500,
            radius: 2.0,
            extra: 0.25,
            tolerance: 1e-5,
            max_iterations: 30,
        }
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Rows of P: for each active row, (sample index, weight) with weights
/// summing to 1.
fn prolongation(
    lap: &Laplacian,
    pos: &[[f64; 3]],
    opts: &CoarseOptions,
) -> (usize, Vec<Vec<(u32, f64)>>) {
    let n = lap.n_active();
    let m_want = opts.samples.max(1);
    let h = (lap.area() / m_want as f64).sqrt();
    // grid sample: lowest row in each occupied cell of side h
    let mut lo = [f64::INFINITY; 3];
    for p in pos {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
        }
    }
    let mut seen = std::collections::HashSet::new();
    let mut samples = Vec::new();
    for (r, p) in pos.iter().enumerate() {
        let key = [0, 1, 2].map(|a| ((p[a] - lo[a]) / h).floor() as i64);
        if seen.insert(key) {
            samples.push(r as u32);
        }
    }
    let w = lap.stiffness.as_ref();
    let dist = |i: usize, j: usize| -> f64 {
        (0..3)
            .map(|a| (pos[i][a] - pos[j][a]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let rho = opts.radius * h;
    let mut rows: Vec<Vec<(u32, f64)>> = vec![Vec::new(); n];
    let mut d = vec![f64::INFINITY; n];
    let mut touched = Vec::new();
    let mut heap = BinaryHeap::new();
    for (j, &s) in samples.iter().enumerate() {
        // Dijkstra on the edge graph (Euclidean edge lengths) within rho
        d[s as usize] = 0.0;
        touched.push(s as usize);
        heap.push(Reverse((0u64, s)));
        while let Some(Reverse((dk, u))) = heap.pop() {
            let u = u as usize;
            let du = f64::from_bits(dk);
            if du > d[u] {
                continue;
            }
            let t = 1.0 - (du / rho).powi(2);
            rows[u].push((j as u32, t * t));
            for v in w.row_idx_of_col(u) {
                if v == u {
                    continue;
                }
                let nd = du + dist(u, v);
                if nd < rho && nd < d[v] {
                    if d[v].is_infinite() {
                        touched.push(v);
                    }
                    d[v] = nd;
                    heap.push(Reverse((nd.to_bits(), v as u32)));
                }
            }
        }
        for &t in &touched {
            d[t] = f64::INFINITY;
        }
        touched.clear();
    }
    // rows no sample reaches within rho: the nearest sample in space
    for (r, row) in rows.iter_mut().enumerate() {
        if row.is_empty() {
            let j = (0..samples.len())
                .min_by(|&a, &b| {
                    dist(r, samples[a] as usize).total_cmp(&dist(r, samples[b] as usize))
                })
                .unwrap_or(0);
            row.push((j as u32, 1.0));
        }
        let s: f64 = row.iter().map(|e| e.1).sum();
        for e in row.iter_mut() {
            e.1 /= s;
        }
    }
    (samples.len(), rows)
}

/// The `k` smallest eigenpairs of `lap` by the coarse-space method
/// (module docs). `pos` gives each active row's position.
pub fn coarse_eigenpairs(
    lap: &Laplacian,
    pos: &[[f64; 3]],
    k: usize,
    sigma_units: f64,
    opts: &CoarseOptions,
) -> Result<Eigenpairs, EigenError> {
    let n = lap.n_active();
    let p = (k + ((opts.extra * k as f64) as usize).max(8)).min(n);
    if k == 0 {
        return Ok(Eigenpairs {
            values: Vec::new(),
            vectors: Mat::zeros(n, 0),
            basis_dim: 0,
            residual_estimate: 0.0,
            timings_ms: EigenTimings::default(),
        });
    }
    if k + 4 > n {
        return Err(EigenError::TooFewVertices { k, n });
    }
    let mut timings = EigenTimings::default();
    let t_c = Instant::now();
    let (m, prow) = prolongation(lap, pos, opts);
    // Galerkin stiffness Pᵀ W P (sparse, by rows of W P) and lumped mass Pᵀ M 1
    let w = lap.stiffness.as_ref();
    // (W P)_i = Σ_j w_ij P_j, row by row (sparse)
    let mut acc = vec![0.0; m];
    let mut mark = vec![false; m];
    let mut list: Vec<u32> = Vec::new();
    let mut wp: Vec<Vec<(u32, f64)>> = Vec::with_capacity(n);
    let mut mc = vec![0.0; m];
    let mut pcol: Vec<Vec<(u32, f64)>> = vec![Vec::new(); m];
    for i in 0..n {
        for (j, &wij) in w.row_idx_of_col(i).zip(w.val_of_col(i)) {
            for &(b, pb) in &prow[j] {
                if !mark[b as usize] {
                    mark[b as usize] = true;
                    list.push(b);
                }
                acc[b as usize] += wij * pb;
            }
        }
        list.sort_unstable();
        wp.push(list.iter().map(|&b| (b, acc[b as usize])).collect());
        for &b in &list {
            acc[b as usize] = 0.0;
            mark[b as usize] = false;
        }
        list.clear();
        for &(a, pa) in &prow[i] {
            mc[a as usize] += pa * lap.mass[i];
            pcol[a as usize].push((i as u32, pa));
        }
    }
    // row a of Pᵀ (W P) = Σ_i P_ia (W P)_i; keep b ≥ a and mirror, so the
    // coarse stiffness is exactly symmetric
    let mut trip2: Vec<Triplet<u32, u32, f64>> = Vec::new();
    for (a, col) in pcol.iter().enumerate() {
        for &(i, pa) in col {
            for &(b, v) in &wp[i as usize] {
                if (b as usize) < a {
                    continue;
                }
                if !mark[b as usize] {
                    mark[b as usize] = true;
                    list.push(b);
                }
                acc[b as usize] += pa * v;
            }
        }
        list.sort_unstable();
        for &b in &list {
            let v = acc[b as usize];
            trip2.push(Triplet::new(a as u32, b, v));
            if b as usize != a {
                trip2.push(Triplet::new(b, a as u32, v));
            }
            acc[b as usize] = 0.0;
            mark[b as usize] = false;
        }
        list.clear();
    }
    let coarse = Laplacian {
        stiffness: SparseColMat::try_new_from_triplets(m, m, &trip2)
            .map_err(|e| EigenError::Factorisation(format!("{e:?}")))?,
        mass: mc,
        vertices: (0..m as u32).map(crate::mesh::VertexId).collect(),
        row_of: (0..m as u32).map(Some).collect(),
    };
    let pc = p.min(m.saturating_sub(8));
    // the coarse vectors only start the fine iteration: a loose tolerance
    let coarse_opts = super::eigen::EigenOptions {
        tolerance: 1e-3,
        max_basis_factor: 8.0,
        ..Default::default()
    };
    let ec = super::eigen::smallest_eigenpairs(&coarse, pc, &coarse_opts)?;
    // start block X = M^{1/2} P U (ψ coordinates), plus random columns if
    // the coarse space is smaller than p
    let mut x = Mat::<f64>::zeros(n, p);
    for i in 0..n {
        let sm = lap.mass[i].sqrt();
        for c in 0..pc {
            let mut s = 0.0;
            for &(a, pa) in &prow[i] {
                s += pa * ec.vectors[(a as usize, c)];
            }
            x[(i, c)] = sm * s;
        }
    }
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    for c in pc..p {
        for i in 0..n {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            x[(i, c)] = (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
        }
    }
    timings.rayleigh_ritz += ms(t_c);
    let area = lap.area();
    let sigma = sigma_units * 4.0 * std::f64::consts::PI / area;
    let t_f = Instant::now();
    let op = ShiftInvert::new(lap, sigma)?;
    timings.factor = ms(t_f);
    let mut mem = op.workspace(p);
    let inv_sqrt: Vec<f64> = lap.mass.iter().map(|m| 1.0 / m.sqrt()).collect();
    let floor = 4.0 * std::f64::consts::PI / area;
    let mut worst;
    let mut values = vec![0.0; p];
    let mut iters = 0;
    // A = M^{-1/2} W M^{-1/2} applied to a block in ψ coordinates
    let apply_a = |y: &Mat<f64>| -> Mat<f64> {
        let yphi = Mat::from_fn(n, y.ncols(), |i, j| y[(i, j)] * inv_sqrt[i]);
        let mut ay = Mat::<f64>::zeros(n, y.ncols());
        faer::sparse::linalg::matmul::sparse_dense_matmul(
            ay.as_mut(),
            Accum::Replace,
            w,
            yphi.as_ref(),
            1.0,
            Par::Seq,
        );
        for j in 0..y.ncols() {
            for i in 0..n {
                ay[(i, j)] *= inv_sqrt[i];
            }
        }
        ay
    };
    // Rayleigh–Ritz of the start block first (it is already close), then
    // Y = Op X and Rayleigh–Ritz on span(Y) until converged
    let mut first = true;
    loop {
        if !first {
            let t_s = Instant::now();
            op.apply_in_place(x.as_mut(), &mut mem);
            timings.solves += ms(t_s);
            iters += 1;
        }
        first = false;
        let t_r = Instant::now();
        let ay = apply_a(&x);
        let mut g = Mat::<f64>::zeros(p, p);
        matmul(
            g.as_mut(),
            Accum::Replace,
            x.transpose(),
            x.as_ref(),
            1.0,
            Par::Seq,
        );
        let mut hm = Mat::<f64>::zeros(p, p);
        matmul(
            hm.as_mut(),
            Accum::Replace,
            x.transpose(),
            ay.as_ref(),
            1.0,
            Par::Seq,
        );
        // G^{-1/2} by G's EVD (G is p × p and well-conditioned enough:
        // Op's eigenvalue spread over the block is ≈ (λ_p + σ)/σ)
        let (gs, gv) = sym_evd(Mat::from_fn(p, p, |i, j| 0.5 * (g[(i, j)] + g[(j, i)])).as_ref())?;
        let gmax = gs.iter().copied().fold(0.0, f64::max);
        let ginv = Mat::from_fn(p, p, |i, j| {
            (0..p)
                .filter(|&l| gs[l] > 1e-14 * gmax)
                .map(|l| gv[(i, l)] * gv[(j, l)] / gs[l].sqrt())
                .sum::<f64>()
        });
        let t1 = &ginv * &hm * &ginv;
        let (lam, q) =
            sym_evd(Mat::from_fn(p, p, |i, j| 0.5 * (t1[(i, j)] + t1[(j, i)])).as_ref())?;
        let coef = &ginv * &q;
        let mut nx = Mat::<f64>::zeros(n, p);
        matmul(
            nx.as_mut(),
            Accum::Replace,
            x.as_ref(),
            coef.as_ref(),
            1.0,
            Par::Seq,
        );
        let mut nax = Mat::<f64>::zeros(n, k);
        matmul(
            nax.as_mut(),
            Accum::Replace,
            ay.as_ref(),
            coef.as_ref().get(.., ..k),
            1.0,
            Par::Seq,
        );
        x = nx;
        values.copy_from_slice(&lam[..p]);
        worst = 0.0;
        for j in 0..k {
            let mut s = 0.0;
            for i in 0..n {
                let r = nax[(i, j)] - lam[j] * x[(i, j)];
                s += r * r;
            }
            worst = f64::max(worst, s.sqrt() / lam[j].max(floor));
        }
        timings.rayleigh_ritz += ms(t_r);
        if std::env::var_os("COARSE_DEBUG").is_some() {
            eprintln!(
                "iter {iters}: worst {worst:.2e} res[k/2] ? t {:.0}",
                ms(t_c)
            );
        }
        if worst <= opts.tolerance {
            break;
        }
        if iters >= opts.max_iterations {
            // an approximate basis on purpose: residual_estimate says how far
            break;
        }
    }
    let t_v = Instant::now();
    let mut phi = x;
    let mut phi = {
        let mut out = Mat::<f64>::zeros(n, k);
        out.rb_mut().copy_from(phi.rb_mut().get(.., ..k));
        out
    };
    for j in 0..k {
        for i in 0..n {
            phi[(i, j)] *= inv_sqrt[i];
        }
    }
    timings.ritz_vectors = ms(t_v);
    Ok(Eigenpairs {
        values: values[..k].to_vec(),
        vectors: phi,
        basis_dim: p * (iters + 1),
        residual_estimate: worst,
        timings_ms: timings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dense::eigen::{relative_residuals, smallest_eigenpairs, EigenOptions};
    use crate::dense::laplacian::cotan_laplacian;
    use crate::synth::{creature, Pose};

    #[test]
    fn coarse_space_path_agrees_with_lanczos() {
        let mesh = creature(&Pose::numbered(2));
        let lap = cotan_laplacian(&mesh);
        let pos: Vec<[f64; 3]> = lap
            .vertices
            .iter()
            .map(|v| mesh.positions[v.idx()])
            .collect();
        let k = 30;
        // a coarse space a few times smaller than the mesh, so the fine
        // iterations have work to do
        let opts = CoarseOptions {
            samples: lap.n_active() / 6,
            tolerance: 1e-6,
            max_iterations: 200,
            ..Default::default()
        };
        let c = coarse_eigenpairs(&lap, &pos, k, 1.0, &opts).unwrap();
        let l = smallest_eigenpairs(&lap, k, &EigenOptions::default()).unwrap();
        let worst = relative_residuals(&lap, &c)
            .into_iter()
            .fold(0.0f64, f64::max);
        assert!(worst <= 1e-5, "coarse path residual {worst:.2e}");
        let scale = l.values[k - 1];
        for j in 0..k {
            assert!(
                (c.values[j] - l.values[j]).abs() <= 1e-8 * scale,
                "λ_{j}: coarse {} vs Lanczos {}",
                c.values[j],
                l.values[j]
            );
        }
        // same invariant subspace: Φ_cᵀ M Φ_l is orthogonal (k × k)
        let n = lap.n_active();
        let mut cross = Mat::<f64>::zeros(k, k);
        for a in 0..k {
            for b in 0..k {
                cross[(a, b)] = (0..n)
                    .map(|i| c.vectors[(i, a)] * lap.mass[i] * l.vectors[(i, b)])
                    .sum();
            }
        }
        let g = cross.transpose() * &cross;
        for a in 0..k {
            for b in 0..k {
                let want = if a == b { 1.0 } else { 0.0 };
                assert!(
                    (g[(a, b)] - want).abs() < 1e-6,
                    "(CᵀC)_{a}{b} = {}",
                    g[(a, b)]
                );
            }
        }
        // M-orthonormal
        for a in 0..k {
            for b in 0..k {
                let g: f64 = (0..n)
                    .map(|i| c.vectors[(i, a)] * lap.mass[i] * c.vectors[(i, b)])
                    .sum();
                let want = if a == b { 1.0 } else { 0.0 };
                assert!((g - want).abs() < 1e-8, "φ_{a}ᵀMφ_{b} = {g}");
            }
        }
    }
}
