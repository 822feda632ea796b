//! Spectral initialisation (SPEC §6): each mesh's bases are embedded by the
//! leading eigenvectors of its normalised Gaussian geodesic affinity
//! (Jain & Zhang), the eigenvector signs of the source are aligned to the
//! target, and the embedding distance is the initial cost d⁰.

use crate::cost::CostMatrix;
use crate::geodesic::BaseGeodesics;
use faer::Mat;

/// Options of the spectral embedding.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SpectralOptions {
    /// Gaussian width σ of the affinity, in normalised geodesic units
    /// (the paper: half the maximum geodesic distance, i.e. 0.5).
    pub sigma: f64,
    /// Embedding dimension M (the paper: 6). All 2^M sign patterns are tried.
    pub dims: usize,
    /// Up to this many bases the eigenvectors come from the full dense
    /// eigendecomposition; above it from a partial solve of the M + 1
    /// leading ones (`leading_partial`: the same vectors to about 1e-10,
    /// up to sign, at a fraction of the cost; docs/scale.md). Default 300,
    /// the start screening's threshold: the default radius (N ≈ 90) always
    /// takes the full solve.
    pub full_solve_up_to: usize,
}

impl Default for SpectralOptions {
    fn default() -> Self {
        SpectralOptions {
            sigma: 0.5,
            dims: 6,
            full_solve_up_to: 300,
        }
    }
}

/// Largest embedding dimension M: 2^M sign patterns are tried, so each
/// step up doubles the cost of the sign alignment.
pub const MAX_DIMS: usize = 20;

/// Why the embedding could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpectralError {
    /// M must be at least 1 and below the number of bases.
    #[error("embedding dimension {dims} needs at least {} bases, but a mesh has {bases}; lower --dims or sample more bases", dims + 2)]
    TooFewBases {
        /// Requested M.
        dims: usize,
        /// Bases available.
        bases: usize,
    },
    /// M = 0 or M > [`MAX_DIMS`] (2^M sign patterns are tried).
    #[error("embedding dimension must be between 1 and {MAX_DIMS}, got {0}")]
    BadDims(usize),
    /// The eigensolver failed.
    #[error("the eigendecomposition did not converge")]
    NoConvergence,
}

/// Spectral embedding of one mesh's bases.
#[derive(Debug, Clone, PartialEq)]
pub struct Embedding {
    /// Number of bases.
    pub n: usize,
    /// Dimension M.
    pub dims: usize,
    /// n × M row-major coordinates: row i is base i's embedding
    /// `(√λ_k · φ_k(i))`, k = 2..M+1.
    pub coords: Vec<f64>,
    /// λ_2 … λ_{M+1}, largest first.
    pub eigenvalues: Vec<f64>,
}

impl Embedding {
    /// Row i.
    pub fn point(&self, i: usize) -> &[f64] {
        &self.coords[i * self.dims..(i + 1) * self.dims]
    }
}

/// Embed a mesh's bases (SPEC §6.1–2).
pub fn embed(g: &BaseGeodesics, opts: &SpectralOptions) -> Result<Embedding, SpectralError> {
    let (n, m) = (g.n, opts.dims);
    if m == 0 || m > MAX_DIMS {
        return Err(SpectralError::BadDims(m));
    }
    if n < m + 2 {
        return Err(SpectralError::TooFewBases { dims: m, bases: n });
    }
    let two_s2 = 2.0 * opts.sigma * opts.sigma;
    let a = Mat::from_fn(n, n, |i, j| (-(g.get(i, j).powi(2)) / two_s2).exp());
    let d_inv_sqrt: Vec<f64> = (0..n)
        .map(|i| 1.0 / (0..n).map(|j| a[(i, j)]).sum::<f64>().sqrt())
        .collect();
    let b = Mat::from_fn(n, n, |i, j| d_inv_sqrt[i] * a[(i, j)] * d_inv_sqrt[j]);
    let (eigenvalues, vectors) = if n > opts.full_solve_up_to {
        leading_partial(b, m)?
    } else {
        leading_full(&b, m)?
    };
    let mut coords = vec![0.0; n * m];
    for i in 0..n {
        for c in 0..m {
            coords[i * m + c] = d_inv_sqrt[i] * vectors[(i, c)] * eigenvalues[c].max(0.0).sqrt();
        }
    }
    Ok(Embedding {
        n,
        dims: m,
        coords,
        eigenvalues,
    })
}

/// λ_2 … λ_{M+1} of the normalised affinity `b` (largest first) and their
/// unit eigenvectors (n × M), from the full dense eigendecomposition.
fn leading_full(b: &Mat<f64>, m: usize) -> Result<(Vec<f64>, Mat<f64>), SpectralError> {
    let n = b.nrows();
    // Always sequential: faer's parallel tridiagonalisation splits the work
    // by thread count, which changes the last bits of the eigenvectors (and
    // a near-tie can then change a map).
    let mut s = faer::diag::Diag::<f64>::zeros(n);
    let mut u = Mat::<f64>::zeros(n, n);
    let par = faer::Par::Seq;
    let params = Default::default();
    let mut mem =
        faer::dyn_stack::MemBuffer::new(faer::linalg::evd::self_adjoint_evd_scratch::<f64>(
            n,
            faer::linalg::evd::ComputeEigenvectors::Yes,
            par,
            params,
        ));
    faer::linalg::evd::self_adjoint_evd(
        b.as_ref(),
        s.as_mut(),
        Some(u.as_mut()),
        par,
        faer::dyn_stack::MemStack::new(&mut mem),
        params,
    )
    .map_err(|_| SpectralError::NoConvergence)?;
    let s = s.column_vector();
    // faer sorts eigenvalues in nondecreasing order: the largest is last.
    // Skip it (its φ is constant), take the next M.
    let ks: Vec<usize> = (0..m).map(|k| n - 2 - k).collect();
    Ok((
        ks.iter().map(|&k| s[k]).collect(),
        Mat::from_fn(n, m, |i, c| u[(i, ks[c])]),
    ))
}

/// Residual bound at which [`leading_partial`] takes an eigenpair as
/// converged (absolute, on `B + I`, whose eigenvalues lie in [0, 2]).
const PARTIAL_TOLERANCE: f64 = 1e-12;

/// [`leading_full`] by a partial solve: faer's Krylov–Schur
/// (`matrix_free::eigen::partial_self_adjoint_eigen`, sequential, a fixed
/// start vector) for the M + 1 leading eigenpairs only, each step one
/// n × n matrix–vector product instead of the O(n³) full decomposition
/// (at n = 3000: ≈ 6 s → well under a second). It finds the eigenvalues of
/// largest magnitude, so it runs on `B + I` (eigenvalues in [0, 2], as
/// B's lie in [−1, 1]): there the largest magnitudes are B's largest
/// eigenvalues. The eigenvectors agree with the full solve's to about
/// [`PARTIAL_TOLERANCE`] / (eigen-gap) up to sign; the sign is fixed here
/// by making each vector's largest-magnitude entry positive (the full
/// solve's is arbitrary too: the sign search makes either equivalent).
fn leading_partial(mut b: Mat<f64>, m: usize) -> Result<(Vec<f64>, Mat<f64>), SpectralError> {
    use faer::matrix_free::eigen::{
        partial_self_adjoint_eigen, partial_self_adjoint_eigen_scratch, PartialEigenParams,
    };
    let n = b.nrows();
    // two more than used, so the last one used is not at the subspace's edge
    let k = m + 3;
    // the subspace faer's Krylov–Schur works in (it raises a smaller one
    // to 64 and needs it below n); a problem too small for that is solved
    // in full
    let max_dim = (4 * k).max(64);
    if max_dim >= n {
        return leading_full(&b, m);
    }
    for i in 0..n {
        b[(i, i)] += 1.0;
    }
    let par = faer::Par::Seq;
    let params = PartialEigenParams {
        max_dim,
        ..Default::default()
    };
    let mut vecs = Mat::<f64>::zeros(n, k);
    let mut vals = vec![0.0; k];
    // a fixed start vector (not constant: that is the trivial eigenvector's
    // direction only when all degrees are equal, but keep it generic)
    let v0 = faer::Col::<f64>::from_fn(n, |i| 1.0 + ((i * 7919) % 1009) as f64 / 1009.0);
    let mut mem =
        faer::dyn_stack::MemBuffer::new(partial_self_adjoint_eigen_scratch(&b, k, par, params));
    let info = partial_self_adjoint_eigen(
        vecs.as_mut(),
        &mut vals,
        &b,
        v0.as_ref(),
        PARTIAL_TOLERANCE,
        par,
        faer::dyn_stack::MemStack::new(&mut mem),
        params,
    );
    if info.n_converged_eigen < m + 1 {
        return Err(SpectralError::NoConvergence);
    }
    let mut order: Vec<usize> = (0..info.n_converged_eigen).collect();
    order.sort_by(|&x, &y| vals[y].total_cmp(&vals[x]).then(x.cmp(&y)));
    // order[0] is the trivial eigenvalue 1 (+ 1); take the next M
    let ks = &order[1..=m];
    let mut out = Mat::from_fn(n, m, |i, c| vecs[(i, ks[c])]);
    for c in 0..m {
        let col = out.col(c);
        let big = (0..n).fold(0, |a, i| if col[i].abs() > col[a].abs() { i } else { a });
        if col[big] < 0.0 {
            for i in 0..n {
                out[(i, c)] = -out[(i, c)];
            }
        }
    }
    Ok((ks.iter().map(|&k| vals[k] - 1.0).collect(), out))
}

fn dist(a: &[f64], b: &[f64], signs: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .zip(signs)
        .map(|((x, y), s)| (s * x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Result of the sign search (SPEC §6.3).
#[derive(Debug, Clone, PartialEq)]
pub struct SignAlignment {
    /// ±1 per source coordinate.
    pub signs: Vec<f64>,
    /// Its cost `Σ_i min_j ‖ŝ_i − t̂_j‖`.
    pub cost: f64,
    /// Every pattern (bit k set = flip coordinate k) with its cost, cheapest
    /// first (ties by pattern), for callers that try several.
    pub ranked: Vec<(u32, f64)>,
}

/// Signs of pattern `p`: bit k set flips coordinate k.
pub fn pattern_signs(p: u32, dims: usize) -> Vec<f64> {
    (0..dims)
        .map(|k| if p >> k & 1 == 1 { -1.0 } else { 1.0 })
        .collect()
}

/// Point pairs × patterns above which [`align_signs`] spreads the patterns
/// over threads (the default N: 90 × 90 × 64 ≈ 5 · 10⁵ stays on one).
const PARALLEL_SIGN_WORK: usize = 50_000_000;

/// Try all 2^M sign patterns on the source embedding; keep the cheapest.
///
/// Each pattern's cost is computed by `SignCost` (SIMD over target
/// points), bit for bit the sum of `dist` minima that
/// `align_signs_plain` (in the tests) writes out.
pub fn align_signs(source: &Embedding, target: &Embedding) -> SignAlignment {
    let m = source.dims.min(target.dims);
    let arch = pulp::Arch::new();
    // target coordinates by coordinate (m × np), padded with copies of the
    // last point (a repeated point leaves every minimum as it is)
    let np = target.n.div_ceil(8) * 8;
    let mut cols = vec![0.0; m * np];
    for k in 0..m {
        for j in 0..np {
            cols[k * np + j] = target.point(j.min(target.n.saturating_sub(1)))[k];
        }
    }
    let cost_of = |p: u32| {
        let signs = pattern_signs(p, m);
        let cost = if target.n == 0 || m > MAX_DIMS {
            plain_cost(source, target, &signs)
        } else {
            arch.dispatch(SignCost {
                source,
                signs: &signs,
                cols: &cols,
                np,
            })
        };
        (p, cost)
    };
    // each pattern's cost is computed alone, so the patterns may be shared
    // out among threads without changing a bit; worth it only when the
    // patterns are many and large (N ≈ 3000: ≈ 0.6 s on one thread)
    let work = (source.n * target.n) << m;
    let mut ranked: Vec<(u32, f64)> = if work > PARALLEL_SIGN_WORK {
        use rayon::prelude::*;
        (0..1u32 << m).into_par_iter().map(cost_of).collect()
    } else {
        (0..1u32 << m).map(cost_of).collect()
    };
    ranked.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
    SignAlignment {
        signs: pattern_signs(ranked[0].0, m),
        cost: ranked[0].1,
        ranked,
    }
}

/// `Σ_i min_j dist(s_i, t_j)` under `signs`, written plainly.
fn plain_cost(source: &Embedding, target: &Embedding, signs: &[f64]) -> f64 {
    (0..source.n)
        .map(|i| {
            (0..target.n)
                .map(|j| dist(source.point(i), target.point(j), signs))
                .fold(f64::INFINITY, f64::min)
        })
        .sum()
}

/// [`plain_cost`] with the squared distances of several target points in
/// one register, each lane adding the same squared terms in the same order
/// as [`dist`] (multiply, then add: no fused multiply-add), and one square
/// root per source point (√ is monotone and correctly rounded, so the root
/// of the least square is the least root, exactly). A `pulp` kernel, not a
/// closure (closures do not inherit the target features).
struct SignCost<'a> {
    source: &'a Embedding,
    signs: &'a [f64],
    /// Target coordinate k of point j at `k * np + j`.
    cols: &'a [f64],
    /// Padded target count, a multiple of 8.
    np: usize,
}

impl pulp::WithSimd for SignCost<'_> {
    type Output = f64;

    // vector v of every coordinate's column is read in step
    #[allow(clippy::needless_range_loop)]
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) -> f64 {
        let SignCost {
            source,
            signs,
            cols,
            np,
        } = self;
        let m = signs.len();
        let mut heads: [&[S::f64s]; MAX_DIMS] = [&[]; MAX_DIMS];
        for (k, h) in heads.iter_mut().enumerate().take(m) {
            *h = S::as_simd_f64s(&cols[k * np..(k + 1) * np]).0;
        }
        let vectors = heads[0].len();
        let mut total = 0.0;
        for i in 0..source.n {
            let x = source.point(i);
            let mut sx = [simd.splat_f64s(0.0); MAX_DIMS];
            for k in 0..m {
                sx[k] = simd.splat_f64s(signs[k] * x[k]);
            }
            let mut best = simd.splat_f64s(f64::INFINITY);
            for v in 0..vectors {
                let d = simd.sub_f64s(sx[0], heads[0][v]);
                let mut acc = simd.mul_f64s(d, d);
                for k in 1..m {
                    let d = simd.sub_f64s(sx[k], heads[k][v]);
                    acc = simd.add_f64s(acc, simd.mul_f64s(d, d));
                }
                best = simd.min_f64s(best, acc);
            }
            total += simd.reduce_min_f64s(best).sqrt();
        }
        // `Iterator::sum` starts from −0.0, which adds exactly like 0.0 to
        // these non-negative terms
        total
    }
}

/// Initial cost d⁰ (SPEC §6.4): |S| × |T| embedding distances with the
/// source signs applied; row = source base.
pub fn initial_cost(source: &Embedding, target: &Embedding, signs: &[f64]) -> CostMatrix {
    CostMatrix::from_fn(source.n, target.n, |i, j| {
        dist(source.point(i), target.point(j), signs)
    })
}

/// The spectral baseline of Jain & Zhang (the paper's comparison): each
/// source base mapped to its nearest target base in the aligned embedding,
/// i.e. the cheapest column of each row of d⁰ (many-to-one).
pub fn nearest_neighbour_map(d0: &CostMatrix) -> Vec<usize> {
    (0..d0.rows).map(|i| d0.argmin_in_row(i)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::testing::Prepared;
    use crate::sampling::Spacing;

    /// [`align_signs`] written plainly: the reference for the kernel.
    fn align_signs_plain(source: &Embedding, target: &Embedding) -> Vec<(u32, f64)> {
        let m = source.dims.min(target.dims);
        let mut ranked: Vec<(u32, f64)> = (0..1u32 << m)
            .map(|p| (p, plain_cost(source, target, &pattern_signs(p, m))))
            .collect();
        ranked.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        ranked
    }

    #[test]
    fn the_sign_cost_kernel_equals_the_plain_sums_bit_for_bit() {
        let mut seed = 9u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        // the last is above PARALLEL_SIGN_WORK: patterns spread over threads
        for (ns, nt, dims) in [
            (1, 1, 1),
            (5, 3, 2),
            (17, 13, 6),
            (40, 33, 7),
            (9, 70, 3),
            (800, 1000, 6),
        ] {
            let mut emb = |n: usize| Embedding {
                n,
                dims,
                coords: (0..n * dims).map(|_| rnd()).collect(),
                eigenvalues: vec![1.0; dims],
            };
            let (es, et) = (emb(ns), emb(nt));
            let fast = align_signs(&es, &et).ranked;
            let plain = align_signs_plain(&es, &et);
            assert_eq!(fast.len(), plain.len());
            for (f, p) in fast.iter().zip(&plain) {
                assert_eq!(
                    (f.0, f.1.to_bits()),
                    (p.0, p.1.to_bits()),
                    "{ns}×{nt}, M = {dims}"
                );
            }
        }
        let opts = SpectralOptions::default();
        let (es, et) = (
            embed(&geodesics(1), &opts).unwrap(),
            embed(&geodesics(3), &opts).unwrap(),
        );
        assert_eq!(align_signs(&es, &et).ranked, align_signs_plain(&es, &et));
    }

    fn geodesics(pose: u32) -> BaseGeodesics {
        let p = Prepared::creature(pose);
        p.base_geodesics(&p.sample(Spacing::Radius(0.1)))
    }

    #[test]
    fn the_partial_solve_gives_the_full_solves_embedding() {
        // the partial solve (above `full_solve_up_to`) against the full
        // one on the same bases: the same eigenvalues and, up to each
        // coordinate's sign, the same coordinates
        for (pose, radius) in [(1, 0.05), (3, 0.04), (2, 0.03)] {
            let p = Prepared::creature(pose);
            let g = p.base_geodesics(&p.sample(Spacing::Radius(radius)));
            // large enough for the partial solve to run (not its fallback)
            assert!(g.n > 4 * (9 + 3), "{} bases", g.n);
            for dims in [1, 6, 9] {
                let full = SpectralOptions {
                    dims,
                    full_solve_up_to: usize::MAX,
                    ..Default::default()
                };
                let partial = SpectralOptions {
                    full_solve_up_to: 0,
                    ..full.clone()
                };
                let (f, q) = (embed(&g, &full).unwrap(), embed(&g, &partial).unwrap());
                let what = format!("creature {pose}, {} bases, M = {dims}", g.n);
                for k in 0..dims {
                    let dl = (f.eigenvalues[k] - q.eigenvalues[k]).abs();
                    assert!(dl < 1e-12, "{what}: λ_{} differs by {dl:e}", k + 2);
                    let sign = if f.point(0)[k] * q.point(0)[k] < 0.0 {
                        -1.0
                    } else {
                        1.0
                    };
                    let worst = (0..g.n)
                        .map(|i| (f.point(i)[k] - sign * q.point(i)[k]).abs())
                        .fold(0.0, f64::max);
                    assert!(worst < 1e-10, "{what}: coordinate {k} differs by {worst:e}");
                }
                // so the sign search finds the same cost
                let other = embed(&geodesics(2), &full).unwrap();
                let (af, aq) = (align_signs(&f, &other), align_signs(&q, &other));
                assert!(
                    (af.cost - aq.cost).abs() < 1e-9 * af.cost.max(1.0),
                    "{what}"
                );
            }
        }
    }

    #[test]
    fn embedding_solves_the_normalised_eigenproblem() {
        let g = geodesics(1);
        let e = embed(&g, &SpectralOptions::default()).unwrap();
        let n = g.n;
        let a = |i: usize, j: usize| (-(g.get(i, j).powi(2)) / 0.5).exp();
        let d: Vec<f64> = (0..n).map(|i| (0..n).map(|j| a(i, j)).sum()).collect();
        // φ_k = D^{-1/2} u_k satisfies A φ = λ D φ; our coordinates are √λ φ.
        for k in 0..e.dims {
            let lam = e.eigenvalues[k];
            assert!(lam > 0.0 && lam < 1.0, "λ = {lam}");
            let phi: Vec<f64> = (0..n).map(|i| e.point(i)[k] / lam.sqrt()).collect();
            for i in 0..n {
                let lhs: f64 = (0..n).map(|j| a(i, j) * phi[j]).sum();
                assert!((lhs - lam * d[i] * phi[i]).abs() < 1e-9, "row {i}, k {k}");
            }
            // orthogonal to the trivial (constant) eigenvector in the D-inner product
            let dot: f64 = (0..n).map(|i| d[i] * phi[i]).sum();
            assert!(dot.abs() < 1e-9);
        }
        assert!(e.eigenvalues.windows(2).all(|w| w[0] >= w[1]));
    }

    #[test]
    fn a_planted_sign_flip_is_recovered() {
        // The target is a known embedding; the source is the same points
        // with chosen coordinates negated, rows shuffled and each coordinate
        // moved by at most 1e-6 (far less than the gap between distinct
        // points, so nearest neighbours stay put). Undoing the flip is then
        // the only pattern whose cost is as small as the perturbation.
        let target = embed(&geodesics(2), &Default::default()).unwrap();
        let (n, m) = (target.n, target.dims);
        let mut seed = 7u64;
        let mut next = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        // a fixed shuffle: Fisher–Yates with the generator above
        let mut perm: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            perm.swap(i, (next() * (i + 1) as f64) as usize % (i + 1));
        }
        for planted in [0b000001u32, 0b000110, 0b101001, 0b011110, 0b111111, 0] {
            let signs = pattern_signs(planted, m);
            let mut coords = vec![0.0; n * m];
            for (i, &src) in perm.iter().enumerate() {
                for k in 0..m {
                    coords[i * m + k] = signs[k] * target.point(src)[k] + 1e-6 * (next() - 0.5);
                }
            }
            let source = Embedding {
                n,
                dims: m,
                coords,
                eigenvalues: target.eigenvalues.clone(),
            };
            let al = align_signs(&source, &target);
            assert_eq!(al.ranked.len(), 1 << m);
            assert_eq!(
                al.ranked[0].0, planted,
                "planted {planted:06b}, found {:06b}",
                al.ranked[0].0
            );
            // flipping the planted coordinates back is what the signs say
            assert_eq!(al.signs, signs);
            // its cost is the perturbation only: at most n·√M·1e-6/2
            assert!(
                al.cost <= n as f64 * (m as f64).sqrt() * 0.5e-6,
                "cost {}",
                al.cost
            );
            // every other pattern leaves some coordinate flipped: far costlier
            assert!(
                al.ranked[1].1 > 1e3 * al.cost.max(1e-9),
                "runner-up {:06b} costs {}, the planted one {}",
                al.ranked[1].0,
                al.ranked[1].1,
                al.cost
            );
            // d⁰ with those signs: each source row's cheapest column is the
            // row it was made from
            let d0 = initial_cost(&source, &target, &al.signs);
            assert_eq!(nearest_neighbour_map(&d0), perm);
        }
    }
}
