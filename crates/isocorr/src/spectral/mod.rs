//! Spectral initialisation (SPEC §6): each mesh's bases are embedded by the
//! leading eigenvectors of its normalised Gaussian geodesic affinity
//! (Jain & Zhang), the eigenvector signs of the source are aligned to the
//! target, and the embedding distance is the initial cost d⁰.

use crate::assign::CostMatrix;
use crate::geodesic::BaseGeodesics;
use faer::{Mat, Side};

/// Options of the spectral embedding.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SpectralOptions {
    /// Gaussian width σ of the affinity, in normalised geodesic units
    /// (the paper: half the maximum geodesic distance, i.e. 0.5).
    pub sigma: f64,
    /// Embedding dimension M (the paper: 6). All 2^M sign patterns are tried.
    pub dims: usize,
}

impl Default for SpectralOptions {
    fn default() -> Self {
        SpectralOptions {
            sigma: 0.5,
            dims: 6,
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
    let evd = b
        .self_adjoint_eigen(Side::Lower)
        .map_err(|_| SpectralError::NoConvergence)?;
    let s = evd.S().column_vector();
    let u = evd.U();
    // faer sorts eigenvalues in nondecreasing order: the largest is last.
    // Skip it (its φ is constant), take the next M.
    let ks: Vec<usize> = (0..m).map(|k| n - 2 - k).collect();
    let eigenvalues: Vec<f64> = ks.iter().map(|&k| s[k]).collect();
    let mut coords = vec![0.0; n * m];
    for i in 0..n {
        for (c, &k) in ks.iter().enumerate() {
            coords[i * m + c] = d_inv_sqrt[i] * u[(i, k)] * s[k].max(0.0).sqrt();
        }
    }
    Ok(Embedding {
        n,
        dims: m,
        coords,
        eigenvalues,
    })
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

/// Try all 2^M sign patterns on the source embedding; keep the cheapest.
pub fn align_signs(source: &Embedding, target: &Embedding) -> SignAlignment {
    let m = source.dims.min(target.dims);
    let mut ranked: Vec<(u32, f64)> = (0..1u32 << m)
        .map(|p| {
            let signs = pattern_signs(p, m);
            let cost = (0..source.n)
                .map(|i| {
                    (0..target.n)
                        .map(|j| dist(source.point(i), target.point(j), &signs))
                        .fold(f64::INFINITY, f64::min)
                })
                .sum();
            (p, cost)
        })
        .collect();
    ranked.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
    SignAlignment {
        signs: pattern_signs(ranked[0].0, m),
        cost: ranked[0].1,
        ranked,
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
    use crate::pipeline::PreparedMesh;
    use crate::sampling::Spacing;
    use crate::synth;
    use crate::Parallelism;

    fn geodesics(pose: u32) -> BaseGeodesics {
        let p = PreparedMesh::new(synth::creature(&synth::Pose::numbered(pose)));
        let s = p.sample(Spacing::Radius(0.1)).unwrap();
        p.base_geodesics(&s, false, Parallelism::Rayon)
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
    fn sign_alignment_is_the_cheapest_pattern() {
        let (gs, gt) = (geodesics(1), geodesics(2));
        let (es, et) = (
            embed(&gs, &Default::default()).unwrap(),
            embed(&gt, &Default::default()).unwrap(),
        );
        let al = align_signs(&es, &et);
        assert_eq!(al.ranked.len(), 64);
        assert!(al.ranked.iter().all(|&(_, c)| c >= al.cost));
        let c0 = initial_cost(&es, &et, &al.signs);
        let recomputed: f64 = (0..c0.rows)
            .map(|i| c0.row(i).iter().copied().fold(f64::INFINITY, f64::min))
            .sum();
        assert!((recomputed - al.cost).abs() < 1e-9);
    }
}
