//! Spectral descriptors for the seed fit (session 11): the wave kernel
//! signature (Aubry et al. 2011), per vertex and centred at the seeds,
//! computed from the eigenpairs the dense map already has.
//!
//! The seed fit ([`super::zoomout::fit_rows`]) asks `a C ≈ b` of pairs of
//! source / target coefficient rows (a seed's rows are Φ_S\[s\] and Φ_T\[t\]).
//! A descriptor f_S on the source and its counterpart f_T on the target give
//! one more such pair: their spectral coefficients α = Φ_Sᵀ M_S f_S and
//! β = Φ_Tᵀ M_T f_T. Descriptor preservation is `C β ≈ α` in this module's C
//! (which pulls target coefficients back to the source), and for the
//! near-orthogonal C of a near-isometry that is `αᵀ C ≈ βᵀ`: the seeds'
//! form, so the fit stays one small solve per column.
//!
//! All spectra here are of unit-area meshes (see `Spectrum` in the parent
//! module): eigenvalues λ·area, eigenvectors M/area-orthonormal.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};

/// WKS band-pass filters: `n` log-energies evenly spaced in
/// `[ln lo + 2σ, ln hi − 2σ]` with σ = 0.07 (ln hi − ln lo): the width of
/// pyFM's `mesh_WKS` at its 100 energies (σ = 7 × the spacing), whatever
/// `n` (at n = 20 pyFM's own rule would make the 2σ margins cross).
pub fn wks_energies(lo: f64, hi: f64, n: usize) -> (Vec<f64>, f64) {
    let (a, b) = (lo.max(f64::MIN_POSITIVE).ln(), hi.max(lo).ln());
    let sigma = (0.07 * (b - a)).max(1e-12);
    let (a, b) = (a + 2.0 * sigma, b - 2.0 * sigma);
    let e = (0..n)
        .map(|i| {
            if n == 1 {
                0.5 * (a + b)
            } else {
                a + (b - a) * i as f64 / (n - 1) as f64
            }
        })
        .collect();
    (e, sigma)
}

/// The filter of energy `e`: exp(−(e − ln λ)² / 2σ²), 0 for λ ≤ 0 (the
/// constant eigenfunction carries no wave).
fn filter(e: f64, sigma: f64, lambda: f64) -> f64 {
    if lambda <= 0.0 {
        0.0
    } else {
        (-(e - lambda.ln()).powi(2) / (2.0 * sigma * sigma)).exp()
    }
}

/// E × kk matrix of the filters, each row normalised to sum 1 (the WKS's
/// normalisation by Σ_i filter).
fn filters(values: &[f64], energies: &[f64], sigma: f64) -> Mat<f64> {
    let kk = values.len();
    let mut g = Mat::from_fn(energies.len(), kk, |e, i| {
        filter(energies[e], sigma, values[i])
    });
    for e in 0..energies.len() {
        let s: f64 = (0..kk).map(|i| g[(e, i)]).sum();
        if s > 0.0 {
            for i in 0..kk {
                g[(e, i)] /= s;
            }
        }
    }
    g
}

/// Spectral coefficients (E × k0) of one mesh's per-vertex WKS descriptors
/// `f_e(x) = Σ_i g_e(λ_i) φ_i(x)²` (all `kk` eigenpairs, the filters of
/// [`wks_energies`]), each descriptor scaled to unit L2 norm on its mesh.
/// `rows`: row-major #A × kk unit-area eigenvectors; `mass`: the lumped
/// mass (any scale: it is normalised to unit total).
pub fn wks_coefficients(
    values: &[f64],
    rows: &[f64],
    kk: usize,
    mass: &[f64],
    energies: &[f64],
    sigma: f64,
    k0: usize,
) -> Mat<f64> {
    let n = mass.len();
    let area: f64 = mass.iter().sum();
    let g = filters(&values[..kk], energies, sigma);
    let sq: Vec<f64> = rows.iter().map(|x| x * x).collect();
    // F = (Φ ⊙ Φ) Gᵀ: n × E descriptor values
    let mut f = Mat::<f64>::zeros(n, energies.len());
    matmul(
        f.as_mut(),
        Accum::Replace,
        MatRef::from_row_major_slice(&sq, n, kk),
        g.transpose(),
        1.0,
        Par::Seq,
    );
    drop(sq);
    let w: Vec<f64> = mass.iter().map(|m| m / area).collect();
    let mf = Mat::from_fn(n, energies.len(), |x, e| w[x] * f[(x, e)]);
    // α = Fᵀ (M/area) Φ[.., ..k0]: E × k0
    let mut alpha = Mat::<f64>::zeros(energies.len(), k0);
    matmul(
        alpha.as_mut(),
        Accum::Replace,
        mf.transpose(),
        MatRef::from_row_major_slice(rows, n, kk).get(.., ..k0),
        1.0,
        Par::Seq,
    );
    for e in 0..energies.len() {
        let norm2: f64 = (0..n).map(|x| w[x] * f[(x, e)] * f[(x, e)]).sum();
        let s = if norm2 > 0.0 { 1.0 / norm2.sqrt() } else { 0.0 };
        for j in 0..k0 {
            alpha[(e, j)] *= s;
        }
    }
    alpha
}

/// Coefficients (E × k0) of the wave kernels centred at one vertex, row
/// `phi_row` (its kk eigenvector values): `f_e(x) = Σ_i g_e(λ_i) φ_i(p)
/// φ_i(x)`, whose coefficients are `g_e(λ_i) φ_i(p)` exactly; each scaled to
/// unit L2 norm (over all kk coefficients).
pub fn landmark_coefficients(
    values: &[f64],
    phi_row: &[f64],
    energies: &[f64],
    sigma: f64,
    k0: usize,
) -> Mat<f64> {
    let kk = phi_row.len();
    let g = filters(&values[..kk], energies, sigma);
    let mut out = Mat::<f64>::zeros(energies.len(), k0);
    for e in 0..energies.len() {
        let norm2: f64 = (0..kk).map(|i| (g[(e, i)] * phi_row[i]).powi(2)).sum();
        let s = if norm2 > 0.0 { 1.0 / norm2.sqrt() } else { 0.0 };
        for j in 0..k0 {
            out[(e, j)] = g[(e, j)] * phi_row[j] * s;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn energies_span_the_log_spectrum_inside_two_sigmas() {
        let (e, s) = wks_energies(1.0, std::f64::consts::E.powi(10), 20);
        assert_eq!(e.len(), 20);
        assert!((s - 0.7).abs() < 1e-12);
        assert!((e[0] - 1.4).abs() < 1e-12 && (e[19] - 8.6).abs() < 1e-12);
    }

    #[test]
    fn a_landmark_descriptor_is_the_filtered_eigenvector_row() {
        let values = [0.0, 1.0, 2.0, 4.0, 8.0];
        let row = [1.0, 0.5, -0.25, 2.0, 1.0];
        let (e, s) = wks_energies(1.0, 8.0, 3);
        let c = landmark_coefficients(&values, &row, &e, s, 4);
        for r in 0..3 {
            // the constant eigenfunction gets no weight
            assert_eq!(c[(r, 0)], 0.0);
            let ratio = c[(r, 1)] / row[1];
            let g = filter(e[r], s, 1.0);
            let g2 = filter(e[r], s, 2.0);
            let want = g2 / g;
            assert!(
                (c[(r, 2)] / row[2] / ratio - want).abs() <= 1e-9 * want.abs(),
                "energy {r}: {} vs {want}",
                c[(r, 2)] / row[2] / ratio
            );
        }
    }
}
