//! The k smallest generalised eigenpairs `W φ = λ M φ` of a [`Laplacian`]
//! (W the cotangent stiffness, M the lumped mass), M-orthonormal.
//!
//! Method: shift-invert block Krylov (block Lanczos with full
//! reorthogonalisation and no restart) on the symmetric operator
//! `Op = M^{1/2} (W + σM)^{-1} M^{1/2}` (eigenvalues θ = 1/(λ + σ), the
//! largest θ being the wanted smallest λ), one sparse Cholesky factor of
//! `W + σM` from faer (AMD ordering, supernodal), Rayleigh–Ritz with faer's
//! dense self-adjoint EVD. `φ = M^{-1/2} ψ` for each Ritz vector ψ, so
//! `φᵀ M φ = I` holds to rounding.
//!
//! Why hand-written rather than faer's `matrix_free::eigen::
//! partial_self_adjoint_eigen` (Krylov–Schur): that one applies the
//! operator to one vector at a time and reorthogonalises with vector–vector
//! products; a block of b vectors turns the triangular solves and the
//! reorthogonalisation into matrix–matrix products. Timed on the same
//! shift-invert operator (TOSCA dog0, 25K vertices, `dense_probe faer`):
//! faer's takes 3.3 s for k = 50 and 13–14 s for k = 100, this one
//! 0.55–1.0 s and 1.2–1.9 s (docs/dense.md). No restart: the basis grows by
//! one block until every wanted pair has converged, which at these k takes
//! a basis of ≈ 3k vectors (n × m doubles: 52K × 400 ≈ 170 MB at most).
//! The cost is dominated by orthogonalising each new block against that
//! basis (≈ 2·n·m² flops, two reads of V per block), then the m/b solves.
//! The eigen crates on crates.io we looked at are dense-only or unmaintained.
//!
//! Every faer call runs with `Par::Seq`, so the result does not depend on
//! the thread count; the start block is a fixed pseudo-random sequence.

mod ortho;
mod solve;

use super::laplacian::Laplacian;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::matmul::matmul;
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, LltRef, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::SparseColMat;
use faer::{Accum, Conj, Mat, MatMut, MatRef, Par};
use std::time::Instant;

/// Tuning of the eigen-solve. Defaults are what `match --dense` uses.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct EigenOptions {
    /// Krylov block size b (vectors per sparse solve). Default 4.
    pub block_size: usize,
    /// Converged when every wanted pair's residual estimate
    /// ‖Op ψ − θ ψ‖ / θ is at most this. Default 1e-8.
    pub tolerance: f64,
    /// The shift σ in units of 4π / area (Weyl's law: λ_k ≈ 4π k / area),
    /// so σ = 1 sits one eigenvalue-spacing above the kernel. Default 1.
    pub shift: f64,
    /// Give up when the basis reaches this many times k (at least
    /// 2k + 100, + a block) and some pair is still unconverged. Default 4.
    pub max_basis_factor: f64,
    /// Which solver (with its own tuning). Default [`EigenMethod::Lanczos`].
    pub method: EigenMethod,
    /// When > 0, only the lowest this many of the k pairs must meet the
    /// tolerance; the pairs above them are returned as accurate as they
    /// are by then (the highest pairs converge last, so they set the basis
    /// size). 0: all k. Default 0.
    pub strict_pairs: usize,
}

/// Which eigen-solver [`super::dense_map`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EigenMethod {
    /// Shift-invert block Lanczos ([`smallest_eigenpairs`]) with the
    /// block size, tolerance and basis cap above.
    #[default]
    Lanczos,
    /// Coarse-space start + shift-invert subspace iteration
    /// ([`super::coarse::coarse_eigenpairs`]); uses only the shift above.
    Coarse(super::coarse::CoarseOptions),
}

impl Default for EigenOptions {
    fn default() -> Self {
        EigenOptions {
            block_size: 4,
            tolerance: 1e-8,
            shift: 1.0,
            max_basis_factor: 4.0,
            method: EigenMethod::Lanczos,
            strict_pairs: 0,
        }
    }
}

/// The k smallest eigenpairs.
#[derive(Debug, Clone)]
pub struct Eigenpairs {
    /// k eigenvalues λ, ascending, in 1 / (squared mesh units).
    pub values: Vec<f64>,
    /// #A × k eigenvectors φ (rows = the Laplacian's active vertices),
    /// M-orthonormal: φᵀ M φ = I.
    pub vectors: Mat<f64>,
    /// Size of the Krylov basis it took.
    pub basis_dim: usize,
    /// Largest residual estimate ‖Op ψ − θ ψ‖ / θ over the k pairs.
    pub residual_estimate: f64,
    /// Where the time went (wall clock, milliseconds).
    pub timings_ms: EigenTimings,
}

/// Wall-clock milliseconds of the eigen-solve's parts.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct EigenTimings {
    /// Sparse Cholesky factorisation of W + σM (symbolic and numeric).
    pub factor: f64,
    /// Applying the shift-invert operator (triangular solves).
    pub solves: f64,
    /// Orthogonalising each new block against the basis.
    pub orthogonalisation: f64,
    /// Rayleigh–Ritz (dense EVD of the projection) and convergence checks.
    pub rayleigh_ritz: f64,
    /// Forming the Ritz vectors V Q.
    pub ritz_vectors: f64,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Why an eigen-solve failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EigenError {
    /// More pairs asked for than the mesh has active vertices.
    #[error("asked for {k} eigenpairs of a Laplacian with only {n} active vertices")]
    TooFewVertices {
        /// pairs asked for
        k: usize,
        /// active vertices
        n: usize,
    },
    /// The sparse Cholesky factorisation of W + σM failed (not positive
    /// definite numerically: a mesh with extreme slivers).
    #[error("sparse Cholesky factorisation of W + σM failed: {0}")]
    Factorisation(String),
    /// The dense eigen-decomposition of the projected problem failed.
    #[error("dense eigen-decomposition of the projected problem did not converge")]
    DenseEvd,
    /// The basis reached its cap before every pair converged.
    #[error("eigen-solve did not converge: residual {residual:.2e} with a basis of {basis_dim}")]
    NoConvergence {
        /// largest residual estimate at the cap
        residual: f64,
        /// basis size at the cap
        basis_dim: usize,
    },
}

/// `(W + σM)^{-1}` as a sparse Cholesky factor, with `M^{1/2}` beside it:
/// applies the shift-invert operator to a block of vectors.
pub struct ShiftInvert {
    symbolic: SymbolicCholesky<u32>,
    values: Vec<f64>,
    sqrt_mass: Vec<f64>,
    /// The interleaved solve ([`solve`]) when faer chose a simplicial
    /// factor (a supernodal one goes through faer's own solve).
    interleaved: Option<solve::Interleaved>,
    /// The shift σ (1 / squared mesh units).
    pub sigma: f64,
}

impl std::fmt::Debug for ShiftInvert {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ShiftInvert")
            .field("n", &self.sqrt_mass.len())
            .field("sigma", &self.sigma)
            .finish()
    }
}

impl ShiftInvert {
    /// Factor `W + σM` for the Laplacian `lap`.
    pub fn new(lap: &Laplacian, sigma: f64) -> Result<Self, EigenError> {
        let n = lap.n_active();
        let w = lap.stiffness.as_ref();
        // W + σM: W has every diagonal entry stored (see cotan_laplacian),
        // so the pattern is W's and only the diagonal values change.
        let mut shifted: SparseColMat<u32, f64> = lap.stiffness.clone();
        {
            let col_ptr: Vec<u32> = w.col_ptr().to_vec();
            let row_idx: Vec<u32> = w.row_idx().to_vec();
            let vals = shifted.val_mut();
            for j in 0..n {
                for p in col_ptr[j] as usize..col_ptr[j + 1] as usize {
                    if row_idx[p] as usize == j {
                        vals[p] += sigma * lap.mass[j];
                    }
                }
            }
        }
        let err = |e: &dyn std::fmt::Display| EigenError::Factorisation(e.to_string());
        let symbolic = factorize_symbolic_cholesky(
            shifted.symbolic(),
            faer::Side::Lower,
            SymmetricOrdering::Amd,
            Default::default(),
        )
        .map_err(|e| err(&e))?;
        let mut values = vec![0.0; symbolic.len_val()];
        let par = Par::Seq;
        let mut mem =
            MemBuffer::new(symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()));
        symbolic
            .factorize_numeric_llt(
                &mut values,
                shifted.as_ref(),
                faer::Side::Lower,
                Default::default(),
                par,
                MemStack::new(&mut mem),
                Default::default(),
            )
            .map_err(|e| err(&e))?;
        let interleaved = match symbolic.raw() {
            faer::sparse::linalg::cholesky::SymbolicCholeskyRaw::Simplicial(s) => {
                let f = s.factor();
                Some(solve::Interleaved::new(
                    f.col_ptr(),
                    f.row_idx(),
                    &values,
                    symbolic.perm().map(|p| p.arrays().0),
                ))
            }
            faer::sparse::linalg::cholesky::SymbolicCholeskyRaw::Supernodal(_) => None,
        };
        Ok(ShiftInvert {
            symbolic,
            values,
            sqrt_mass: lap.mass.iter().map(|m| m.sqrt()).collect(),
            interleaved,
            sigma,
        })
    }

    /// Number of stored values of the Cholesky factor.
    pub fn factor_len(&self) -> usize {
        self.values.len()
    }

    /// `x ← M^{1/2} (W + σM)^{-1} M^{1/2} x`, for an #A × b block.
    pub fn apply_in_place(&self, x: MatMut<'_, f64>, mem: &mut MemBuffer) {
        let d = &self.sqrt_mass;
        if let Some(fast) = self
            .interleaved
            .as_ref()
            .filter(|_| x.ncols() <= solve::MAX_BLOCK && x.row_stride() == 1)
        {
            let mut cols: Vec<&mut [f64]> = x
                .col_iter_mut()
                .map(|c| {
                    c.try_as_col_major_mut()
                        .expect("row stride 1")
                        .as_slice_mut()
                })
                .collect();
            fast.apply(&self.values, d, &mut cols);
        } else {
            self.apply_with_faer(x, mem);
        }
    }

    /// [`Self::apply_in_place`] through faer's own sparse solve (blocks
    /// the interleaved solve does not take; the reference in tests).
    fn apply_with_faer(&self, mut x: MatMut<'_, f64>, mem: &mut MemBuffer) {
        let d = &self.sqrt_mass;
        for j in 0..x.ncols() {
            for (i, &di) in d.iter().enumerate() {
                x[(i, j)] *= di;
            }
        }
        LltRef::new(&self.symbolic, &self.values).solve_in_place_with_conj(
            Conj::No,
            x.rb_mut(),
            Par::Seq,
            MemStack::new(mem),
        );
        for j in 0..x.ncols() {
            for (i, &di) in d.iter().enumerate() {
                x[(i, j)] *= di;
            }
        }
    }

    /// Workspace for [`Self::apply_in_place`] on `cols` columns.
    pub fn workspace(&self, cols: usize) -> MemBuffer {
        MemBuffer::new(self.symbolic.solve_in_place_scratch::<f64>(cols, Par::Seq))
    }
}

/// The `k` smallest eigenpairs of `lap` (see the module docs).
pub fn smallest_eigenpairs(
    lap: &Laplacian,
    k: usize,
    opts: &EigenOptions,
) -> Result<Eigenpairs, EigenError> {
    let n = lap.n_active();
    let b = opts.block_size.max(1);
    if k == 0 {
        return Ok(Eigenpairs {
            values: Vec::new(),
            vectors: Mat::zeros(n, 0),
            basis_dim: 0,
            residual_estimate: 0.0,
            timings_ms: EigenTimings::default(),
        });
    }
    if k + b > n {
        return Err(EigenError::TooFewVertices { k, n });
    }
    let area = lap.area();
    let sigma = opts.shift * 4.0 * std::f64::consts::PI / area;
    let mut timings = EigenTimings::default();
    let t_f = Instant::now();
    let op = ShiftInvert::new(lap, sigma)?;
    timings.factor = ms(t_f);
    // small k needs proportionally more room (clusters of near-equal
    // eigenvalues, e.g. the sphere's 2l+1-fold ones)
    let cap =
        (((opts.max_basis_factor * k as f64) as usize).max(2 * k + 100) + b).min(n - b) / b * b;
    let cap = cap.max(b);
    // zero-initialised by the allocator (`vec!` of 0.0 asks for zeroed
    // memory: fresh pages the kernel maps in only when first written), so
    // the columns of the cap that the solve never reaches cost nothing;
    // `Mat::zeros` wrote every page of all cap + b columns (≈ 90 MB on a
    // 25K mesh at k 110, a third of it never used) before the first solve
    // Columns start on 64-byte boundaries (the stride rounded up to 8
    // doubles, the start offset to the first aligned element), as faer's
    // own `Mat` lays them out: the SIMD kernels then never split a load
    // across two cache lines.
    let stride = n.div_ceil(8) * 8;
    let mut v_store = vec![0.0f64; stride * (cap + b) + 8];
    let skip = v_store.as_ptr().align_offset(64).min(7);
    let mut v = MatMut::from_column_major_slice_with_stride_mut(
        &mut v_store[skip..skip + stride * (cap + b)],
        n,
        cap + b,
        stride,
    );
    // H = Vᵀ Op V, block upper Hessenberg (block tridiagonal in exact
    // arithmetic) from the Gram–Schmidt coefficients.
    let mut h = Mat::<f64>::zeros(cap + b, cap);
    let mut mem = op.workspace(b);
    // fixed pseudo-random start block (splitmix64), never the constant
    // vector (the kernel's eigenvector: a one-dimensional Krylov space)
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut rand = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    for j in 0..b {
        for i in 0..n {
            v[(i, j)] = rand();
        }
    }
    let mut r0 = Mat::<f64>::zeros(b, b);
    orthonormalise_block(v.rb_mut(), 0, b, r0.as_mut(), &mut rand);
    let mut m = 0; // columns of V whose Op image has been taken
    let mut result = None;
    let mut last_res = f64::INFINITY;
    let mut next_check = 0;
    while m < cap {
        // Y = Op V_j, into the next block's slot
        let (done, mut next) = v.rb_mut().split_at_col_mut(m + b);
        let mut y = next.rb_mut().get_mut(.., ..b);
        y.copy_from(done.rb().get(.., m..m + b));
        let t_s = Instant::now();
        op.apply_in_place(y.rb_mut(), &mut mem);
        timings.solves += ms(t_s);
        let t_o = Instant::now();
        // Orthogonalise against V[:, ..m+b]. First the block Lanczos
        // recurrence (the current and previous block: by Op's symmetry the
        // only ones Y has components along in exact arithmetic), then one
        // full classical Gram–Schmidt pass against the whole basis, which
        // removes the O(ε‖Op‖) rounding components; a second full pass only
        // when that one cancelled much of Y (the DGKS criterion ‖after‖ <
        // ‖before‖/√2). Each full pass reads all of V twice, and V (n × m)
        // is the dominant memory traffic of the solve: measured, this halves
        // the time against two unconditional full passes (CGS2).
        let basis = done.rb();
        let mut c = Mat::<f64>::zeros(m + b, b);
        let lo = m.saturating_sub(b);
        gram_schmidt_pass(
            basis.get(.., lo..),
            y.rb_mut(),
            c.as_mut().get_mut(lo.., ..),
        );
        for pass in 0..2 {
            let before = max_col_norm(y.rb());
            gram_schmidt_pass(basis, y.rb_mut(), c.as_mut());
            let after = min_col_norm(y.rb());
            if pass == 1 || after >= before * std::f64::consts::FRAC_1_SQRT_2 {
                break;
            }
        }
        let mut r = Mat::<f64>::zeros(b, b);
        orthonormalise_block(
            v.rb_mut().get_mut(.., ..m + 2 * b),
            m + b,
            b,
            r.as_mut(),
            &mut rand,
        );
        timings.orthogonalisation += ms(t_o);
        h.as_mut().get_mut(..m + b, m..m + b).copy_from(&c);
        h.as_mut().get_mut(m + b..m + 2 * b, m..m + b).copy_from(&r);
        m += b;
        // Rayleigh–Ritz costs O(m³): try it first at 2k (measured: k = 50,
        // 100, 150 converge at ≈ 3.2k, 3k, 2.7k with b = 4), then every k/8
        if m < (2 * k).max(k + b) || (m < cap && m < next_check) {
            continue;
        }
        next_check = m + (k / 8).max(b);
        let t_r = Instant::now();
        // Rayleigh–Ritz on the m × m projection
        let t = Mat::from_fn(m, m, |i, j| 0.5 * (h[(i, j)] + h[(j, i)]));
        let (theta, q) = sym_evd(t.as_ref())?;
        // largest θ last: the wanted k are columns m-1, m-2, …, m-k
        let last_rows = h.as_ref().get(m..m + b, m - b..m);
        let strict = match opts.strict_pairs {
            0 => k,
            p => p.min(k),
        };
        let (mut worst, mut worst_strict): (f64, f64) = (0.0, 0.0);
        for i in 0..k {
            let col = m - 1 - i;
            let qi = q.as_ref().get(m - b..m, col);
            let mut s2 = 0.0;
            for a in 0..b {
                let mut s = 0.0;
                for c2 in 0..b {
                    s += last_rows[(a, c2)] * qi[c2];
                }
                s2 += s * s;
            }
            let r = s2.sqrt() / theta[col].abs();
            worst = worst.max(r);
            if i < strict {
                worst_strict = worst_strict.max(r);
            }
        }
        last_res = worst;
        timings.rayleigh_ritz += ms(t_r);
        if worst_strict <= opts.tolerance {
            result = Some((theta, q, m));
            break;
        }
    }
    let Some((theta, q, m)) = result else {
        return Err(EigenError::NoConvergence {
            residual: last_res,
            basis_dim: m,
        });
    };
    // Ritz vectors ψ = V Q (wanted columns, ascending λ), φ = M^{-1/2} ψ
    let t_v = Instant::now();
    let qk = Mat::from_fn(m, k, |i, j| q[(i, m - 1 - j)]);
    let mut phi = Mat::<f64>::zeros(n, k);
    matmul(
        phi.as_mut(),
        Accum::Replace,
        v.rb().get(.., ..m),
        qk.as_ref(),
        1.0,
        Par::Seq,
    );
    let sqrt_mass: Vec<f64> = lap.mass.iter().map(|x| x.sqrt()).collect();
    for j in 0..k {
        for (x, &d) in phi.col_mut(j).iter_mut().zip(&sqrt_mass) {
            *x /= d;
        }
    }
    let values = (0..k).map(|j| 1.0 / theta[m - 1 - j] - sigma).collect();
    timings.ritz_vectors = ms(t_v);
    Ok(Eigenpairs {
        values,
        vectors: phi,
        basis_dim: m,
        residual_estimate: last_res,
        timings_ms: timings,
    })
}

/// One classical Gram–Schmidt pass of the block `y` against the orthonormal
/// columns of `basis`: `c1 = basisᵀ y`, `y ← y − basis c1`, `c += c1`.
/// Blocks up to [`ortho::MAX_SIMD_BLOCK`] wide use the streaming kernels of
/// [`ortho`] (each basis column read once per product); wider ones faer's
/// gemm.
fn gram_schmidt_pass(basis: MatRef<'_, f64>, mut y: MatMut<'_, f64>, mut c: MatMut<'_, f64>) {
    let (m, b) = (basis.ncols(), y.ncols());
    let mut c1 = Mat::<f64>::zeros(m, b);
    if b <= ortho::MAX_SIMD_BLOCK {
        let cols: Vec<&[f64]> = (0..m).map(|i| col_slice(basis, i)).collect();
        let mut flat = vec![0.0; m * b];
        {
            let yr: Vec<&[f64]> = (0..b).map(|a| col_slice(y.rb(), a)).collect();
            ortho::dots(&cols, &yr, &mut flat);
        }
        let mut ym: Vec<&mut [f64]> = y
            .rb_mut()
            .col_iter_mut()
            .map(|col| {
                col.try_as_col_major_mut()
                    .expect("the Krylov basis is column-major")
                    .as_slice_mut()
            })
            .collect();
        ortho::subtract(&cols, &flat, &mut ym);
        for a in 0..b {
            for i in 0..m {
                c1[(i, a)] = flat[i + a * m];
            }
        }
    } else {
        matmul(
            c1.as_mut(),
            Accum::Replace,
            basis.transpose(),
            y.rb(),
            1.0,
            Par::Seq,
        );
        matmul(y.rb_mut(), Accum::Add, basis, c1.as_ref(), -1.0, Par::Seq);
    }
    c += &c1;
}

fn col_slice(a: MatRef<'_, f64>, j: usize) -> &[f64] {
    a.col(j)
        .try_as_col_major()
        .expect("the Krylov basis is column-major")
        .as_slice()
}

fn max_col_norm(y: MatRef<'_, f64>) -> f64 {
    (0..y.ncols())
        .map(|j| ortho::norm(col_slice(y, j)))
        .fold(0.0, f64::max)
}

fn min_col_norm(y: MatRef<'_, f64>) -> f64 {
    (0..y.ncols())
        .map(|j| ortho::norm(col_slice(y, j)))
        .fold(f64::INFINITY, f64::min)
}

/// Orthonormalise columns `from..from+b` of `v` in place by modified
/// Gram–Schmidt, twice, within the block (columns before `from` must be
/// orthonormal and already projected out), writing the coefficients into the b × b upper
/// triangle `r` (so that old block = new block · r). A column that
/// vanishes (the Krylov space closed) is replaced by a fresh pseudo-random
/// one, orthogonalised against everything, with a zero coefficient.
fn orthonormalise_block(
    mut v: MatMut<'_, f64>,
    from: usize,
    b: usize,
    mut r: MatMut<'_, f64>,
    rand: &mut impl FnMut() -> f64,
) {
    for j in 0..b {
        let cj = from + j;
        let before = ortho::norm(col_slice(v.rb(), cj));
        for _ in 0..2 {
            for i in 0..j {
                let ci = from + i;
                let d = v.rb().col(ci).transpose() * v.rb().col(cj);
                let (a, mut bcol) = v.rb_mut().two_cols_mut(ci, cj);
                bcol += faer::Scale(-d) * a;
                r[(i, j)] += d;
            }
        }
        let norm = ortho::norm(col_slice(v.rb(), cj));
        if norm > 1e-10 * before.max(f64::MIN_POSITIVE) && norm > 0.0 {
            r[(j, j)] = norm;
            let mut c = v.rb_mut().col_mut(cj);
            c *= faer::Scale(1.0 / norm);
        } else {
            // breakdown: continue the basis with a fresh direction
            for i in 0..v.nrows() {
                v[(i, cj)] = rand();
            }
            let (prev, mut rest) = v.rb_mut().split_at_col_mut(cj);
            let mut c = rest.rb_mut().col_mut(0);
            for _ in 0..2 {
                for i in 0..cj {
                    let d = prev.rb().col(i).transpose() * c.rb();
                    c += faer::Scale(-d) * prev.rb().col(i);
                }
            }
            let nn = c.norm_l2();
            c *= faer::Scale(1.0 / nn);
            r[(j, j)] = 0.0;
        }
    }
}

/// Eigen-decomposition of a small symmetric matrix, eigenvalues ascending.
pub(crate) fn sym_evd(a: MatRef<'_, f64>) -> Result<(Vec<f64>, Mat<f64>), EigenError> {
    let n = a.nrows();
    let mut s = faer::diag::Diag::<f64>::zeros(n);
    let mut u = Mat::<f64>::zeros(n, n);
    let par = Par::Seq;
    let params = Default::default();
    let mut mem = MemBuffer::new(faer::linalg::evd::self_adjoint_evd_scratch::<f64>(
        n,
        faer::linalg::evd::ComputeEigenvectors::Yes,
        par,
        params,
    ));
    faer::linalg::evd::self_adjoint_evd(
        a,
        s.as_mut(),
        Some(u.as_mut()),
        par,
        MemStack::new(&mut mem),
        params,
    )
    .map_err(|_| EigenError::DenseEvd)?;
    let s = s.column_vector();
    Ok(((0..n).map(|i| s[i]).collect(), u))
}

/// The relative residual of each pair, computed afresh from the matrices:
/// `‖W φ − λ M φ‖_{M⁻¹} / max(λ, 4π / area)` (‖M φ‖_{M⁻¹} = 1 for an
/// M-normalised φ; the floor keeps the kernel's λ ≈ 0 from dividing by 0).
pub fn relative_residuals(lap: &Laplacian, pairs: &Eigenpairs) -> Vec<f64> {
    let n = lap.n_active();
    let k = pairs.values.len();
    let mut wphi = Mat::<f64>::zeros(n, k);
    faer::sparse::linalg::matmul::sparse_dense_matmul(
        wphi.as_mut(),
        Accum::Replace,
        lap.stiffness.as_ref(),
        pairs.vectors.as_ref(),
        1.0,
        Par::Seq,
    );
    let floor = 4.0 * std::f64::consts::PI / lap.area();
    (0..k)
        .map(|j| {
            let lam = pairs.values[j];
            let s: f64 = (0..n)
                .map(|i| {
                    let r = wphi[(i, j)] - lam * lap.mass[i] * pairs.vectors[(i, j)];
                    r * r / lap.mass[i]
                })
                .sum();
            s.sqrt() / lam.max(floor)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dense::laplacian::cotan_laplacian;
    use crate::synth::{creature, torus, uv_sphere, Pose};

    #[test]
    fn sphere_spectrum_has_the_textbook_values_and_multiplicities() {
        // Δ on a sphere of radius R: λ = l(l+1)/R², multiplicity 2l+1.
        let r = 2.0;
        let lap = cotan_laplacian(&uv_sphere(r, 40, 80));
        let e = smallest_eigenpairs(&lap, 16, &EigenOptions::default()).unwrap();
        let mut k = 0;
        for l in 0..4usize {
            let exact = (l * (l + 1)) as f64 / (r * r);
            for _ in 0..2 * l + 1 {
                let got = e.values[k];
                // the cotan Laplacian's error is O(h²) (h ≈ πR/40 here, a
                // mesh of 3122 vertices): measured 0.05 %, 0.23 %, 0.54 %
                // for l = 1, 2, 3; 1 % leaves room and still tells each
                // l(l+1) from the next (they differ by ≥ 50 %), so a wrong
                // multiplicity fails too
                if l == 0 {
                    assert!(got.abs() < 1e-8, "λ_0 = {got}");
                } else {
                    assert!(
                        (got - exact).abs() <= 0.01 * exact,
                        "λ_{k} = {got}, want {exact} (l = {l})"
                    );
                }
                k += 1;
            }
        }
    }

    #[test]
    fn pairs_have_small_residuals_and_are_mass_orthonormal() {
        for mesh in [creature(&Pose::numbered(3)), torus(2.0, 0.7, 60, 30)] {
            let lap = cotan_laplacian(&mesh);
            let e = smallest_eigenpairs(&lap, 40, &EigenOptions::default()).unwrap();
            assert!(e.values.windows(2).all(|w| w[0] <= w[1]));
            let res = relative_residuals(&lap, &e);
            let worst = res.iter().copied().fold(0.0, f64::max);
            assert!(worst < 1e-4, "worst relative residual {worst:.2e}");
            let k = e.values.len();
            for a in 0..k {
                for b in 0..k {
                    let g: f64 = (0..lap.n_active())
                        .map(|i| e.vectors[(i, a)] * lap.mass[i] * e.vectors[(i, b)])
                        .sum();
                    let want = if a == b { 1.0 } else { 0.0 };
                    assert!((g - want).abs() < 1e-8, "φ_{a}ᵀMφ_{b} = {g}");
                }
            }
        }
    }

    /// `strict_pairs`: the pairs held to the tolerance do meet it (true
    /// residuals as small as in the full solve's test), the solve stops
    /// no later than the full one, and the default (0) is the full solve
    /// bit for bit. Fails if the option is ignored (same basis as the full
    /// solve on this mesh, where it stops one check earlier) or if the
    /// strict pairs are not the lowest ones.
    #[test]
    fn strict_pairs_converge_the_lowest_pairs_and_stop_earlier() {
        let lap = cotan_laplacian(&torus(2.0, 0.7, 60, 30));
        let k = 40;
        let full = smallest_eigenpairs(&lap, k, &EigenOptions::default()).unwrap();
        let zero = smallest_eigenpairs(
            &lap,
            k,
            &EigenOptions {
                strict_pairs: 0,
                ..EigenOptions::default()
            },
        )
        .unwrap();
        assert_eq!(zero.values, full.values);
        assert_eq!(zero.vectors, full.vectors);
        let strict = 20;
        let part = smallest_eigenpairs(
            &lap,
            k,
            &EigenOptions {
                strict_pairs: strict,
                ..EigenOptions::default()
            },
        )
        .unwrap();
        assert!(
            part.basis_dim < full.basis_dim,
            "basis {} vs the full solve's {}",
            part.basis_dim,
            full.basis_dim
        );
        let res = relative_residuals(&lap, &part);
        let worst = res[..strict].iter().copied().fold(0.0, f64::max);
        assert!(worst < 1e-4, "worst strict relative residual {worst:.2e}");
        for j in 0..strict {
            let scale = full.values[k - 1];
            assert!(
                (part.values[j] - full.values[j]).abs() <= 1e-8 * scale,
                "λ_{j}: {} vs {}",
                part.values[j],
                full.values[j]
            );
        }
    }

    #[test]
    fn agrees_with_a_dense_generalised_evd() {
        // independent computation: M^{-1/2} W M^{-1/2} densely, all pairs
        let lap = cotan_laplacian(&creature(&Pose::numbered(1)));
        let lap = if lap.n_active() > 1500 {
            cotan_laplacian(&uv_sphere(1.0, 14, 22))
        } else {
            lap
        };
        let n = lap.n_active();
        let mut a = Mat::<f64>::zeros(n, n);
        let w = lap.stiffness.as_ref();
        for j in 0..n {
            for (i, v) in w.row_idx_of_col(j).zip(w.val_of_col(j)) {
                a[(i, j)] = v / (lap.mass[i] * lap.mass[j]).sqrt();
            }
        }
        let (dense, u) = sym_evd(a.as_ref()).unwrap();
        let k = 20;
        let e = smallest_eigenpairs(&lap, k, &EigenOptions::default()).unwrap();
        for j in 0..k {
            let scale = dense[k].abs();
            assert!(
                (e.values[j] - dense[j]).abs() <= 1e-7 * scale,
                "λ_{j}: {} vs dense {}",
                e.values[j],
                dense[j]
            );
        }
        // eigenvectors where the eigenvalue is simple: same up to sign
        for j in 1..k - 1 {
            let gap = (dense[j] - dense[j - 1]).min(dense[j + 1] - dense[j]);
            if gap < 1e-3 * dense[k] {
                continue;
            }
            let dot: f64 = (0..n)
                .map(|i| e.vectors[(i, j)] * lap.mass[i].sqrt() * u[(i, j)])
                .sum();
            assert!(
                (dot.abs() - 1.0).abs() < 1e-6,
                "φ_{j}: |cos| = {}",
                dot.abs()
            );
        }
    }

    #[test]
    fn interleaved_solve_agrees_with_faers() {
        let lap = cotan_laplacian(&creature(&Pose::numbered(2)));
        let op = ShiftInvert::new(&lap, 4.0 * std::f64::consts::PI / lap.area()).unwrap();
        assert!(
            op.interleaved.is_some(),
            "faer chose a simplicial factor here"
        );
        let n = lap.n_active();
        for b in [1, 4, 7] {
            let x0 = Mat::<f64>::from_fn(n, b, |i, j| ((i * 7 + j * 13) % 17) as f64 - 8.0);
            let (mut fast, mut reference) = (x0.clone(), x0.clone());
            let mut mem = op.workspace(b);
            op.apply_in_place(fast.as_mut(), &mut mem);
            op.apply_with_faer(reference.as_mut(), &mut mem);
            let scale = reference.norm_max();
            let diff = (&fast - &reference).norm_max();
            assert!(
                diff <= 1e-12 * scale,
                "b = {b}: differs by {diff:.2e} of {scale:.2e}"
            );
            assert!(
                (&fast - &x0).norm_max() > 1e-3 * scale,
                "the operator was applied"
            );
        }
    }

    #[test]
    fn too_many_pairs_is_an_error() {
        let lap = cotan_laplacian(&uv_sphere(1.0, 4, 6));
        assert!(matches!(
            smallest_eigenpairs(&lap, 50, &EigenOptions::default()),
            Err(EigenError::TooFewVertices { .. })
        ));
    }
}
