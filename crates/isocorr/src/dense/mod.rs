//! Dense maps: every source vertex → a target vertex, by spectral
//! upsampling of a sparse map.
//!
//! Stages ([`dense_map`]): the cotangent Laplacian and lumped mass of each
//! mesh ([`laplacian`]; on the intrinsic Delaunay triangulation when many
//! cotan weights are negative, [`intrinsic::auto_laplacian`]); their k
//! smallest generalised eigenpairs ([`eigen`]); a small functional map
//! fitted to the seed pairs, grown by a first ZoomOut pass on a few
//! thousand sampled vertices and summarised back to a 30 × 30 map (the
//! restart), grown again by ZoomOut on the samples and, for the last
//! steps, on all vertices; then every source vertex's nearest target
//! vertex in the spectral embedding, found by descent on the target's edge
//! graph from where its nearest sample went ([`zoomout`]).
//!
//! Direction: [`DenseMap::target_of`]`[source vertex] = target vertex`, one
//! entry per source vertex. (pyFM's `p2p_21` indexes the other way: entry
//! i is the vertex of mesh 1 that vertex i of mesh 2 goes to.)

pub mod coarse;
pub mod descriptors;
pub mod eigen;
pub mod intrinsic;
pub mod laplacian;
pub mod select;
pub mod zoomout;

use crate::geometry::Adjacency;
use crate::mesh::{TriMesh, VertexId};
use crate::Parallelism;
use eigen::{smallest_eigenpairs, EigenError, EigenMethod, EigenOptions, Eigenpairs};
use laplacian::{laplacian_of, Laplacian, LaplacianKind};
use std::time::Instant;

/// Options of the dense map. `Default` is what `match --dense` uses.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct DenseOptions {
    /// Size k0 of the functional map fitted to the seeds. Default 20.
    pub k_init: usize,
    /// Size of the last ZoomOut map, = the number of eigenpairs computed
    /// per mesh. Default 110 (measured in docs/dense.md, session 7: over
    /// the 52 pairs of manifests/paper.csv the median Princeton mean and
    /// the pairs at least as good as pyFM's both improve on k 100, and
    /// with the tolerance below the eigen-solve's basis is no larger).
    pub k_final: usize,
    /// ZoomOut's growth per iteration. Default 5.
    pub step: usize,
    /// About this many vertices per mesh carry the ZoomOut iterations
    /// (a grid subsample, one vertex per occupied cell). Default 2000.
    pub samples: usize,
    /// The last this many ZoomOut iterations run on **all** vertices (the
    /// point map of every source vertex by descent, warm-started from the
    /// previous iteration's map, then C refitted with the full mass)
    /// instead of the samples. Default 2 (3 before session 10: with the
    /// restart below a third step buys little, and dropping it pays for
    /// most of the restart's first pass; docs/dense.md, session 10). Full
    /// steps were measured in docs/dense.md (helper ACC): over the 52 pairs
    /// of manifests/paper.csv 3 of them took the median Princeton mean
    /// 0.0152 → 0.0149 and ours ≤ pyFM's from 14 to 19 pairs.
    pub full_steps: usize,
    /// ZoomOut restart: when > 0, a first ZoomOut on the samples runs from
    /// the seed fit up to `restart_top`, its samples' point map is
    /// projected back onto a map of this size (the weighted least-squares
    /// fit at `restart_k`), and the ZoomOut proper starts again from that
    /// map instead of the seed fit. The first pass's map is a band-limited
    /// summary of a whole-surface map, a better start than a fit to the
    /// sparse seeds (measured in docs/dense.md, session 9). 0: no restart.
    /// Default 30, with `restart_top` 80 and `full_steps` 2 (session 10:
    /// over the 52 rows of manifests/paper.csv, with the `Auto` Laplacian,
    /// median 0.01305 → 0.01265 and at least as good as pyFM on 37 instead
    /// of 29; no pair worse by more than 7 %; ≈ +0.1 s CPU on a 25K pair).
    /// A first pass up to 110 with 3 full steps is a little more accurate
    /// (session 9) but costs ≈ 0.38 s more CPU.
    pub restart_k: usize,
    /// The size the first (restart) ZoomOut pass grows to before it is
    /// projected back to `restart_k`; clamped to `k_final`. Default 80.
    pub restart_top: usize,
    /// The first (restart) pass's growth per iteration. Default 5.
    pub restart_step: usize,
    /// About this many vertices per mesh carry the first (restart) pass
    /// (its own grid sample); 0: the `samples` of the ZoomOut proper.
    /// Default 0. Fewer (600, 1000) cost a tenth to a quarter of a
    /// 2000-sample pass but made single pairs much worse (remeshed-cat
    /// +43 %, pjump1-pjump100 +30 %; docs/dense.md, session 9).
    pub restart_samples: usize,
    /// Read every point map with the bijective term too and run ZoomOut
    /// in both directions ([`zoomout::bijective_embeddings`]). Default
    /// false.
    pub bijective: bool,
    /// Weight μ of the Laplacian-commutativity penalty in the seed fit
    /// (see [`zoomout::fit_from_seeds`]). Default 0.1.
    pub commutativity: f64,
    /// Per-vertex wave kernel signatures in the seed fit
    /// ([`descriptors::wks_coefficients`], `descriptor_energies` of them
    /// from all k_final eigenpairs, pyFM's descriptors): their rows' total
    /// squared norm is this times the seed rows'. Default 0: the seeds
    /// alone. 100 (the descriptors decide the start's shape, the seeds its
    /// symmetry) measured best in session 11 (docs/dense.md: over the 52
    /// rows of manifests/paper.csv median 0.01264 → 0.01253, at least as
    /// good as pyFM on 39 instead of 37) but is not the default: one pair,
    /// remeshed-faust, is 22 % worse (0.0587 → 0.0717).
    pub descriptor_weight: f64,
    /// Wave kernels centred at the seeds in the seed fit
    /// ([`descriptors::landmark_coefficients`], `descriptor_energies` per
    /// seed, energies within the k_init band): their rows' total squared
    /// norm is this times the seed rows'. 0 (default): none.
    pub landmark_weight: f64,
    /// Energies of the descriptors above. Default 20.
    pub descriptor_energies: usize,
    /// When > 0, a second dense map runs from the same eigenpairs beside
    /// the first (side by side under `Parallelism::Rayon`), its seed fit
    /// with `descriptor_weight` = this (the other options alike), and the
    /// map whose image edges change length least
    /// ([`select::mean_edge_length_change`], no ground truth) is kept; ties
    /// keep the first. [`DenseMap::two_starts`] records which won. Default
    /// 0: one start. 100 measured best in session 11 (docs/dense.md, "two
    /// starts"): over the 52 rows of manifests/paper.csv median 0.01264 →
    /// 0.01254, at least as good as pyFM on 39 instead of 37, no pair worse
    /// by more than 0.7 %; it costs one more ZoomOut and read-out.
    pub second_start_descriptor_weight: f64,
    /// Propagation sweeps of the final nearest-neighbour descent (each
    /// source vertex also tries its neighbours' targets). Default 2.
    pub sweeps: usize,
    /// How the final point map finds each source vertex's nearest target
    /// vertex in the embedding. Default [`Nearest::Descent`].
    pub nearest: Nearest,
    /// Which triangulation the Laplacian and mass are built on. Default
    /// [`LaplacianKind::Auto`] (session 10): the intrinsic Delaunay one on
    /// meshes with many negative cotan weights (Horse Gallop, pdance), the
    /// cotan one elsewhere, where the two measured alike.
    pub laplacian: LaplacianKind,
    /// The eigen-solver's tuning. Default [`EigenOptions::default`] with
    /// tolerance 1e-5 instead of 1e-8: the dense maps of 56 measured runs
    /// had the same Princeton means to four digits, and the Krylov basis
    /// on dog0 at k 110 is 300 vectors instead of 332 (k 100 at 1e-8: 308).
    pub eigen: EigenOptions,
}

/// The final nearest-neighbour search over all vertices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Nearest {
    /// Descent on the target's edge graph from where the nearest sample
    /// went, with neighbour propagation ([`zoomout::spread_by_descent`]).
    #[default]
    Descent,
    /// Brute force over every target vertex (a #V_S × #V_T × k product:
    /// the reference the descent is measured against).
    Exact,
}

impl Default for DenseOptions {
    fn default() -> Self {
        DenseOptions {
            k_init: 20,
            k_final: 110,
            step: 5,
            samples: 2000,
            full_steps: 2,
            restart_k: 30,
            restart_top: 80,
            restart_step: 5,
            restart_samples: 0,
            bijective: false,
            commutativity: 0.1,
            descriptor_weight: 0.0,
            landmark_weight: 0.0,
            descriptor_energies: 20,
            second_start_descriptor_weight: 0.0,
            sweeps: 2,
            nearest: Nearest::Descent,
            laplacian: LaplacianKind::Auto,
            eigen: EigenOptions {
                tolerance: DENSE_EIGEN_TOLERANCE,
                ..EigenOptions::default()
            },
        }
    }
}

/// Wall-clock time of each stage, milliseconds (both meshes together).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DenseTimings {
    /// Both Laplacians and masses.
    pub laplacian: f64,
    /// Both eigen-solves (run side by side under `Parallelism::Rayon`).
    pub eigen: f64,
    /// Sampling, the seed fit and the ZoomOut iterations.
    pub zoomout: f64,
    /// The final point map over all source vertices.
    pub nearest: f64,
}

/// A dense map and how it was made.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseMap {
    /// #V_source target vertices: `target_of[v]` is where source vertex v
    /// goes. Complete: every source vertex has one, a valid target vertex
    /// used by a non-degenerate face.
    pub target_of: Vec<VertexId>,
    /// Stage timings (with two starts, the kept start's own: the two ran
    /// side by side).
    pub timings_ms: DenseTimings,
    /// Seed pairs used (after dropping seeds on inactive vertices and
    /// duplicates).
    pub seeds_used: usize,
    /// The k schedule actually run: k_init, k_init + step, …, k_final.
    pub k_schedule: Vec<usize>,
    /// Krylov basis size of the (source, target) eigen-solves.
    pub eigen_basis: (usize, usize),
    /// Which of two starts this map came from, when
    /// [`DenseOptions::second_start_descriptor_weight`] ran a second one;
    /// `None` for one start.
    pub two_starts: Option<TwoStarts>,
}

/// The start a dense map came from when two ran
/// ([`DenseOptions::second_start_descriptor_weight`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DenseStart {
    /// The first start: the seed fit of the options as given (the seeds
    /// alone unless `descriptor_weight` > 0).
    Seeds,
    /// The second start: the seed fit with `descriptor_weight` =
    /// `second_start_descriptor_weight`.
    Descriptors,
}

/// The choice between two starts' dense maps.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TwoStarts {
    /// The start whose map was kept.
    pub start: DenseStart,
    /// [`select::mean_edge_length_change`] of the first and the second
    /// start's map; the smaller one won (ties: the first).
    pub edge_change: [f64; 2],
}

/// Why a dense map could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DenseError {
    /// A mesh has no face of positive area.
    #[error("the {mesh} mesh has no face of positive area")]
    EmptyMesh {
        /// "source" or "target"
        mesh: &'static str,
    },
    /// Too few usable seed pairs to fit a functional map.
    #[error("{usable} usable seed pairs (of {given}); at least {needed} are needed (seeds on unreferenced or degenerate vertices are dropped)")]
    TooFewSeeds {
        /// seeds given
        given: usize,
        /// seeds on active vertices, distinct
        usable: usize,
        /// the minimum
        needed: usize,
    },
    /// A seed names a vertex the mesh does not have.
    #[error("seed {index} names {mesh} vertex {vertex}, but the {mesh} mesh has {n} vertices")]
    SeedOutOfRange {
        /// position in the seed list
        index: usize,
        /// "source" or "target"
        mesh: &'static str,
        /// the vertex named
        vertex: u32,
        /// vertices of that mesh
        n: usize,
    },
    /// Invalid options.
    #[error("dense options: {0}")]
    Options(String),
    /// An eigen-solve failed.
    #[error("eigen-solve of the {mesh} mesh: {source}")]
    Eigen {
        /// "source" or "target"
        mesh: &'static str,
        /// what went wrong
        source: EigenError,
    },
}

/// The eigen-solve's convergence tolerance in [`DenseOptions::default`]
/// (see [`DenseOptions::eigen`]).
pub const DENSE_EIGEN_TOLERANCE: f64 = 1e-5;

/// Fewest seed pairs accepted.
pub const MIN_SEEDS: usize = 3;

/// One mesh's spectral data, rows = active vertices, scaled to unit area.
struct Spectrum {
    lap: Laplacian,
    /// λ · area (unit-area eigenvalues), ascending.
    values: Vec<f64>,
    /// row-major #A × K eigenvectors · sqrt(area) (unit-area M-orthonormal).
    rows: Vec<f64>,
    basis: usize,
}

fn spectrum(
    mesh: &TriMesh,
    lap: Laplacian,
    k: usize,
    opts: &EigenOptions,
) -> Result<Spectrum, EigenError> {
    let e: Eigenpairs = match opts.method {
        EigenMethod::Lanczos => smallest_eigenpairs(&lap, k, opts)?,
        EigenMethod::Coarse(coarse_opts) => {
            let pos: Vec<[f64; 3]> = lap
                .vertices
                .iter()
                .map(|v| mesh.positions[v.idx()])
                .collect();
            coarse::coarse_eigenpairs(&lap, &pos, k, opts.shift, &coarse_opts)?
        }
    };
    let area = lap.area();
    let mut rows = zoomout::rows_of(e.vectors.as_ref(), k);
    let s = area.sqrt();
    for x in &mut rows {
        *x *= s;
    }
    Ok(Spectrum {
        values: e.values.iter().map(|l| l * area).collect(),
        rows,
        basis: e.basis_dim,
        lap,
    })
}

/// One mesh's Laplacian and eigenpairs ([`mesh_spectrum`]); two of them
/// make [`Spectra`].
pub struct MeshSpectrum {
    spectrum: Spectrum,
    n_vertices: usize,
    k: usize,
    /// Wall time of the Laplacian, ms.
    pub laplacian_ms: f64,
    /// Wall time of the eigen-solve, ms.
    pub eigen_ms: f64,
}

/// The Laplacian and the `opts.k_final` smallest eigenpairs of one mesh
/// (stages 1–2 of the module docs), on the calling thread; `which`
/// ("source" or "target") names the mesh in errors.
pub fn mesh_spectrum(
    mesh: &TriMesh,
    opts: &DenseOptions,
    which: &'static str,
) -> Result<MeshSpectrum, DenseError> {
    check_options(opts)?;
    let t0 = Instant::now();
    let lap = laplacian_of(mesh, opts.laplacian);
    if lap.n_active() == 0 {
        return Err(DenseError::EmptyMesh { mesh: which });
    }
    let laplacian_ms = ms(t0);
    let t0 = Instant::now();
    let spectrum =
        spectrum(mesh, lap, opts.k_final, &opts.eigen).map_err(|source| DenseError::Eigen {
            mesh: which,
            source,
        })?;
    Ok(MeshSpectrum {
        spectrum,
        n_vertices: mesh.n_vertices(),
        k: opts.k_final,
        laplacian_ms,
        eigen_ms: ms(t0),
    })
}

/// Both meshes' Laplacians and eigenpairs: the part of the dense map that
/// does not depend on the seeds, so that the pipeline can compute it while
/// the sparse stages run, and a second dense map from other seeds (a
/// runner-up hypothesis) reuses it. Made by [`spectra`] or
/// [`Spectra::new`].
pub struct Spectra {
    source: Spectrum,
    target: Spectrum,
    /// Wall time of the Laplacians, ms (the longer one: they run side by
    /// side).
    pub laplacian_ms: f64,
    /// Wall time of the eigen-solves, ms (likewise).
    pub eigen_ms: f64,
    /// The meshes' vertex counts, to refuse use with other meshes.
    n_vertices: (usize, usize),
    k: usize,
}

impl Spectra {
    /// The pair of two meshes' spectra (source first). Panics when they
    /// were made with another `k_final` each.
    pub fn new(source: MeshSpectrum, target: MeshSpectrum) -> Self {
        assert_eq!(source.k, target.k, "spectra of another k_final");
        Spectra {
            laplacian_ms: source.laplacian_ms.max(target.laplacian_ms),
            eigen_ms: source.eigen_ms.max(target.eigen_ms),
            n_vertices: (source.n_vertices, target.n_vertices),
            k: source.k,
            source: source.spectrum,
            target: target.spectrum,
        }
    }
}

impl std::fmt::Debug for Spectra {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Spectra")
            .field("n_vertices", &self.n_vertices)
            .field("k", &self.k)
            .field("laplacian_ms", &self.laplacian_ms)
            .field("eigen_ms", &self.eigen_ms)
            .finish_non_exhaustive()
    }
}

fn check_options(opts: &DenseOptions) -> Result<(), DenseError> {
    let w = opts.second_start_descriptor_weight;
    if !(w.is_finite() && w >= 0.0) {
        return Err(DenseError::Options(format!(
            "need a finite second_start_descriptor_weight ≥ 0 (got {w})"
        )));
    }
    if opts.restart_k > 0 && (opts.restart_top <= opts.restart_k || opts.restart_step == 0) {
        return Err(DenseError::Options(format!(
            "need restart_top > restart_k and restart_step > 0 when restarting (got restart_k {}, restart_top {}, restart_step {})",
            opts.restart_k, opts.restart_top, opts.restart_step
        )));
    }
    if opts.k_init == 0 || opts.k_final < opts.k_init || opts.step == 0 || opts.samples == 0 {
        return Err(DenseError::Options(format!(
            "need 0 < k_init ≤ k_final, step > 0, samples > 0 (got k_init {}, k_final {}, step {}, samples {})",
            opts.k_init, opts.k_final, opts.step, opts.samples
        )));
    }
    Ok(())
}

/// Both meshes' [`mesh_spectrum`], side by side under `par`.
pub fn spectra(
    source: &TriMesh,
    target: &TriMesh,
    opts: &DenseOptions,
    par: Parallelism,
) -> Result<Spectra, DenseError> {
    let (s, t) = par.join(
        || mesh_spectrum(source, opts, "source"),
        || mesh_spectrum(target, opts, "target"),
    );
    Ok(Spectra::new(s?, t?))
}

/// The dense map from `source` to `target` seeded by `seeds` (source
/// vertex, target vertex) pairs — in the pipeline the refined sparse map.
/// See the module docs for the stages and the direction convention.
/// [`spectra`] then [`dense_map_from`].
pub fn dense_map(
    source: &TriMesh,
    target: &TriMesh,
    seeds: &[(VertexId, VertexId)],
    opts: &DenseOptions,
    par: Parallelism,
) -> Result<DenseMap, DenseError> {
    check_options(opts)?;
    check_seeds(source, target, seeds)?;
    let sp = spectra(source, target, opts, par)?;
    dense_map_from(&sp, source, target, seeds, opts, par)
}

fn check_seeds(
    source: &TriMesh,
    target: &TriMesh,
    seeds: &[(VertexId, VertexId)],
) -> Result<(), DenseError> {
    for (index, &(s, t)) in seeds.iter().enumerate() {
        for (mesh, v, n) in [
            ("source", s, source.n_vertices()),
            ("target", t, target.n_vertices()),
        ] {
            if v.idx() >= n {
                return Err(DenseError::SeedOutOfRange {
                    index,
                    mesh,
                    vertex: v.0,
                    n,
                });
            }
        }
    }
    Ok(())
}

/// The dense map (stages 3–4 of the module docs) from spectra made by
/// [`spectra`] for the same meshes and options (`k_final`); its timings
/// repeat the spectra's Laplacian and eigen times. With
/// [`DenseOptions::second_start_descriptor_weight`] > 0, two maps from two
/// seed fits, side by side under `par`, and the one of least
/// [`select::mean_edge_length_change`] is returned.
///
/// Panics when `spectra` was made for meshes of other sizes or another
/// `k_final` (a programming error, not an input error).
pub fn dense_map_from(
    spectra: &Spectra,
    source: &TriMesh,
    target: &TriMesh,
    seeds: &[(VertexId, VertexId)],
    opts: &DenseOptions,
    par: Parallelism,
) -> Result<DenseMap, DenseError> {
    check_options(opts)?;
    if opts.second_start_descriptor_weight == 0.0 {
        return one_start(spectra, source, target, seeds, opts, par);
    }
    let second = DenseOptions {
        descriptor_weight: opts.second_start_descriptor_weight,
        second_start_descriptor_weight: 0.0,
        ..*opts
    };
    let (first, second) = par.join(
        || one_start(spectra, source, target, seeds, opts, par),
        || one_start(spectra, source, target, seeds, &second, par),
    );
    let (first, second) = (first?, second?);
    let (e1, e2) = par.join(
        || select::mean_edge_length_change(source, target, &first.target_of),
        || select::mean_edge_length_change(source, target, &second.target_of),
    );
    let (start, mut kept) = match select::less_edge_change(e1, e2) {
        0 => (DenseStart::Seeds, first),
        _ => (DenseStart::Descriptors, second),
    };
    kept.two_starts = Some(TwoStarts {
        start,
        edge_change: [e1, e2],
    });
    Ok(kept)
}

/// [`dense_map_from`] from one start (the seed fit of `opts`).
fn one_start(
    spectra: &Spectra,
    source: &TriMesh,
    target: &TriMesh,
    seeds: &[(VertexId, VertexId)],
    opts: &DenseOptions,
    par: Parallelism,
) -> Result<DenseMap, DenseError> {
    assert_eq!(
        (spectra.n_vertices, spectra.k),
        ((source.n_vertices(), target.n_vertices()), opts.k_final),
        "spectra of other meshes or another k_final"
    );
    check_seeds(source, target, seeds)?;
    let (sp_s, sp_t) = (&spectra.source, &spectra.target);
    let k = spectra.k;
    // distinct seeds on active vertices, in the given order
    let mut seen = std::collections::HashSet::new();
    let rows: Vec<(u32, u32)> = seeds
        .iter()
        .filter_map(|&(s, t)| Some((sp_s.lap.row_of[s.idx()]?, sp_t.lap.row_of[t.idx()]?)))
        .filter(|p| seen.insert(*p))
        .collect();
    if rows.len() < MIN_SEEDS {
        return Err(DenseError::TooFewSeeds {
            given: seeds.len(),
            usable: rows.len(),
            needed: MIN_SEEDS,
        });
    }
    let (laplacian_ms, eigen_ms) = (spectra.laplacian_ms, spectra.eigen_ms);

    let t0 = Instant::now();
    let (adj_s, adj_t) = par.join(
        || Adjacency::from_mesh(source),
        || Adjacency::from_mesh(target),
    );
    let nb_s = active_rows(&adj_s, &sp_s.lap);
    let nb_t = active_rows(&adj_t, &sp_t.lap);
    let samples_s = grid_sample(source, &sp_s.lap, opts.samples);
    let samples_t = grid_sample(target, &sp_t.lap, opts.samples);
    // each source row's nearest sample (geodesic Voronoi cell on the edge
    // graph): the cells' masses weight the ZoomOut fits, and the final
    // descent starts where the cell's sample went
    let (cell, weights) = voronoi_cells(&adj_s, &sp_s.lap, &samples_s);
    let k0 = opts.k_init.min(k);
    let c0 = if opts.descriptor_weight > 0.0 || opts.landmark_weight > 0.0 {
        seed_fit_with_descriptors(sp_s, sp_t, k, &rows, k0, opts)
    } else {
        zoomout::fit_from_seeds(
            faer::MatRef::from_row_major_slice(&sp_s.rows, sp_s.lap.n_active(), k).get(.., ..),
            faer::MatRef::from_row_major_slice(&sp_t.rows, sp_t.lap.n_active(), k).get(.., ..),
            &sp_s.values,
            &sp_t.values,
            &rows,
            k0,
            opts.commutativity,
        )
    };
    let mut k_schedule: Vec<usize> = (k0..k).step_by(opts.step).collect();
    k_schedule.push(k);
    // the schedule's last `full_steps` growths run on all rows
    let n_full = opts.full_steps.min(k_schedule.len() - 1);
    let k_samples = k_schedule[k_schedule.len() - 1 - n_full];
    let nbrs = ((&nb_s.0[..], &nb_s.1[..]), (&nb_t.0[..], &nb_t.1[..]));
    let full_ks = &k_schedule[k_schedule.len() - n_full..];
    let (target_rows, zoomout_ms, nearest_ms) = if opts.bijective {
        let (cell_t, weights_t) = voronoi_cells(&adj_t, &sp_t.lap, &samples_t);
        let reversed: Vec<(u32, u32)> = rows.iter().map(|&(s, t)| (t, s)).collect();
        let d0 = zoomout::fit_from_seeds(
            faer::MatRef::from_row_major_slice(&sp_t.rows, sp_t.lap.n_active(), k).get(.., ..),
            faer::MatRef::from_row_major_slice(&sp_s.rows, sp_s.lap.n_active(), k).get(.., ..),
            &sp_t.values,
            &sp_s.values,
            &reversed,
            k0,
            opts.commutativity,
        );
        let (mut c, mut d) = zoomout::zoomout_on_samples_bijective(
            &sp_s.rows,
            &sp_t.rows,
            k,
            (&samples_s, &weights),
            (&samples_t, &weights_t),
            c0,
            d0,
            k_samples,
            opts.step,
            par,
        );
        // each row of either mesh starts from where its Voronoi sample goes
        let starts = |c: &faer::Mat<f64>, d: &faer::Mat<f64>| {
            let kc = c.nrows();
            let (y, z) = zoomout::bijective_embeddings(
                &sp_s.rows,
                &sp_t.rows,
                k,
                &samples_s,
                &samples_t,
                c.as_ref(),
                d.as_ref(),
            );
            let nn_f = zoomout::nearest_rows(&y, &z, 2 * kc, par);
            let (y, z) = zoomout::bijective_embeddings(
                &sp_t.rows,
                &sp_s.rows,
                k,
                &samples_t,
                &samples_s,
                d.as_ref(),
                c.as_ref(),
            );
            let nn_b = zoomout::nearest_rows(&y, &z, 2 * kc, par);
            (
                cell.iter()
                    .map(|&q| samples_t[nn_f[q as usize] as usize])
                    .collect::<Vec<u32>>(),
                cell_t
                    .iter()
                    .map(|&q| samples_s[nn_b[q as usize] as usize])
                    .collect::<Vec<u32>>(),
            )
        };
        let (mut start_f, mut start_b) = starts(&c, &d);
        for &k2 in full_ks {
            let map_f = zoomout::point_map_all_rows_bijective(
                &sp_s.rows,
                &sp_t.rows,
                k,
                c.as_ref(),
                d.as_ref(),
                &start_f,
                nbrs.0,
                nbrs.1,
                opts.sweeps,
                par,
            );
            let map_b = zoomout::point_map_all_rows_bijective(
                &sp_t.rows,
                &sp_s.rows,
                k,
                d.as_ref(),
                c.as_ref(),
                &start_b,
                nbrs.1,
                nbrs.0,
                opts.sweeps,
                par,
            );
            c = zoomout::refit_all_rows(&sp_s.rows, &sp_t.rows, k, &sp_s.lap.mass, &map_f, k2, par);
            d = zoomout::refit_all_rows(&sp_t.rows, &sp_s.rows, k, &sp_t.lap.mass, &map_b, k2, par);
            (start_f, start_b) = (map_f, map_b);
        }
        let zoomout_ms = ms(t0);
        let t0 = Instant::now();
        let target_rows = zoomout::point_map_all_rows_bijective(
            &sp_s.rows,
            &sp_t.rows,
            k,
            c.as_ref(),
            d.as_ref(),
            &start_f,
            nbrs.0,
            nbrs.1,
            opts.sweeps,
            par,
        );
        (target_rows, zoomout_ms, ms(t0))
    } else {
        // the restart: a first pass up to restart_top, projected back
        let c0 = if opts.restart_k > 0 && opts.restart_k < k {
            let top = opts.restart_top.min(k);
            let own;
            let (rs_s, rw_s, rs_t) =
                if opts.restart_samples > 0 && opts.restart_samples != opts.samples {
                    let ss = grid_sample(source, &sp_s.lap, opts.restart_samples);
                    let st = grid_sample(target, &sp_t.lap, opts.restart_samples);
                    let (_, w) = voronoi_cells(&adj_s, &sp_s.lap, &ss);
                    own = (ss, w, st);
                    (&own.0[..], &own.1[..], &own.2[..])
                } else {
                    (&samples_s[..], &weights[..], &samples_t[..])
                };
            let c1 = zoomout::zoomout_on_samples(
                &sp_s.rows,
                &sp_t.rows,
                k,
                rs_s,
                rw_s,
                rs_t,
                c0,
                top,
                opts.restart_step,
                par,
            );
            zoomout::project_on_samples(
                &sp_s.rows,
                &sp_t.rows,
                k,
                (rs_s, rw_s),
                rs_t,
                c1.as_ref(),
                opts.restart_k,
                par,
            )
        } else {
            c0
        };
        let mut c = zoomout::zoomout_on_samples(
            &sp_s.rows, &sp_t.rows, k, &samples_s, &weights, &samples_t, c0, k_samples, opts.step,
            par,
        );
        // each source row starts from where its Voronoi sample goes under C
        let mut start = {
            let kc = c.nrows();
            let (y_samples, cand) = zoomout::sample_embeddings(
                &sp_s.rows,
                &sp_t.rows,
                k,
                &samples_s,
                &samples_t,
                c.as_ref(),
            );
            let nn = zoomout::nearest_rows(&y_samples, &cand, kc, par);
            cell.iter()
                .map(|&q| samples_t[nn[q as usize] as usize])
                .collect::<Vec<u32>>()
        };
        for &k2 in full_ks {
            let map = zoomout::point_map_all_rows(
                &sp_s.rows,
                &sp_t.rows,
                k,
                c.as_ref(),
                &start,
                nbrs.0,
                nbrs.1,
                opts.sweeps,
                par,
            );
            c = zoomout::refit_all_rows(&sp_s.rows, &sp_t.rows, k, &sp_s.lap.mass, &map, k2, par);
            start = map;
        }
        let zoomout_ms = ms(t0);
        let t0 = Instant::now();
        let target_rows = match opts.nearest {
            Nearest::Descent => zoomout::point_map_all_rows(
                &sp_s.rows,
                &sp_t.rows,
                k,
                c.as_ref(),
                &start,
                nbrs.0,
                nbrs.1,
                opts.sweeps,
                par,
            ),
            Nearest::Exact => {
                let all_s: Vec<u32> = (0..sp_s.lap.n_active() as u32).collect();
                let all_t: Vec<u32> = (0..sp_t.lap.n_active() as u32).collect();
                let (y, z) = zoomout::sample_embeddings(
                    &sp_s.rows,
                    &sp_t.rows,
                    k,
                    &all_s,
                    &all_t,
                    c.as_ref(),
                );
                zoomout::nearest_rows(&y, &z, k, par)
            }
        };
        (target_rows, zoomout_ms, ms(t0))
    };
    let target_of = complete_map(source, &sp_s.lap, &sp_t.lap, &target_rows);
    Ok(DenseMap {
        target_of,
        timings_ms: DenseTimings {
            laplacian: laplacian_ms,
            eigen: eigen_ms,
            zoomout: zoomout_ms,
            nearest: nearest_ms,
        },
        seeds_used: rows.len(),
        k_schedule,
        eigen_basis: (sp_s.basis, sp_t.basis),
        two_starts: None,
    })
}

/// The k0 seed fit with descriptor rows beside the seeds' (the options
/// `descriptor_weight`, `landmark_weight`; see [`descriptors`]): each block
/// of rows scaled so that its total squared norm is its weight times the
/// seed rows', and the commutativity penalty μ · n_seeds scaled by the
/// same total, so that it keeps its share of the fit.
fn seed_fit_with_descriptors(
    sp_s: &Spectrum,
    sp_t: &Spectrum,
    k: usize,
    rows: &[(u32, u32)],
    k0: usize,
    opts: &DenseOptions,
) -> faer::Mat<f64> {
    let ne = opts.descriptor_energies.max(1);
    let seed_a: Vec<&[f64]> = rows
        .iter()
        .map(|&(s, _)| &sp_s.rows[s as usize * k..s as usize * k + k0])
        .collect();
    let seed_b: Vec<&[f64]> = rows
        .iter()
        .map(|&(_, t)| &sp_t.rows[t as usize * k..t as usize * k + k0])
        .collect();
    let seed_norm2: f64 = seed_a.iter().flat_map(|r| r.iter()).map(|x| x * x).sum();
    let mut blocks: Vec<(faer::Mat<f64>, faer::Mat<f64>, f64)> = Vec::new();
    // both meshes' descriptors on the same energies: the overlap of their
    // (unit-area) spectra, without the constant pair
    let band = |top: usize| {
        let lo = sp_s.values[1].max(sp_t.values[1]);
        let hi = sp_s.values[top - 1].min(sp_t.values[top - 1]).max(lo);
        descriptors::wks_energies(lo, hi, ne)
    };
    if opts.descriptor_weight > 0.0 && k > 2 {
        let (e, sigma) = band(k);
        let a = descriptors::wks_coefficients(
            &sp_s.values,
            &sp_s.rows,
            k,
            &sp_s.lap.mass,
            &e,
            sigma,
            k0,
        );
        let b = descriptors::wks_coefficients(
            &sp_t.values,
            &sp_t.rows,
            k,
            &sp_t.lap.mass,
            &e,
            sigma,
            k0,
        );
        blocks.push((a, b, opts.descriptor_weight));
    }
    if opts.landmark_weight > 0.0 && k0 > 2 {
        let (e, sigma) = band(k0);
        let (mut a, mut b) = (
            faer::Mat::<f64>::zeros(rows.len() * ne, k0),
            faer::Mat::<f64>::zeros(rows.len() * ne, k0),
        );
        for (i, &(s, t)) in rows.iter().enumerate() {
            let ls = descriptors::landmark_coefficients(
                &sp_s.values,
                &sp_s.rows[s as usize * k..(s as usize + 1) * k],
                &e,
                sigma,
                k0,
            );
            let lt = descriptors::landmark_coefficients(
                &sp_t.values,
                &sp_t.rows[t as usize * k..(t as usize + 1) * k],
                &e,
                sigma,
                k0,
            );
            for r in 0..ne {
                for j in 0..k0 {
                    a[(i * ne + r, j)] = ls[(r, j)];
                    b[(i * ne + r, j)] = lt[(r, j)];
                }
            }
        }
        blocks.push((a, b, opts.landmark_weight));
    }
    let n_rows = rows.len() + blocks.iter().map(|b| b.0.nrows()).sum::<usize>();
    let (mut a, mut b) = (
        faer::Mat::<f64>::zeros(n_rows, k0),
        faer::Mat::<f64>::zeros(n_rows, k0),
    );
    for (i, (ra, rb)) in seed_a.iter().zip(&seed_b).enumerate() {
        for j in 0..k0 {
            a[(i, j)] = ra[j];
            b[(i, j)] = rb[j];
        }
    }
    let mut at = rows.len();
    let mut total = 1.0;
    for (da, db, w) in &blocks {
        let norm2: f64 = (0..da.nrows())
            .flat_map(|r| (0..k0).map(move |j| (r, j)))
            .map(|(r, j)| da[(r, j)] * da[(r, j)])
            .sum();
        let scale = if norm2 > 0.0 {
            (w * seed_norm2 / norm2).sqrt()
        } else {
            0.0
        };
        for r in 0..da.nrows() {
            for j in 0..k0 {
                a[(at + r, j)] = da[(r, j)] * scale;
                b[(at + r, j)] = db[(r, j)] * scale;
            }
        }
        at += da.nrows();
        total += w;
    }
    zoomout::fit_rows(
        a.as_ref(),
        b.as_ref(),
        &sp_s.values,
        &sp_t.values,
        opts.commutativity * rows.len() as f64 * total,
    )
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// The edge graph restricted to active rows, as compressed rows.
fn active_rows(adj: &Adjacency, lap: &Laplacian) -> (Vec<u32>, Vec<u32>) {
    let mut offsets = vec![0u32];
    let mut nbrs = Vec::new();
    for v in &lap.vertices {
        for &u in adj.row(v.idx()).0 {
            if let Some(r) = lap.row_of[u as usize] {
                nbrs.push(r);
            }
        }
        offsets.push(nbrs.len() as u32);
    }
    (offsets, nbrs)
}

/// About `n` active rows spread over the surface: one per occupied cell of
/// a cubic grid of side sqrt(area / n) (the lowest-numbered vertex in each
/// cell), in increasing row order.
fn grid_sample(mesh: &TriMesh, lap: &Laplacian, n: usize) -> Vec<u32> {
    if n >= lap.n_active() {
        return (0..lap.n_active() as u32).collect();
    }
    let h = (lap.area() / n as f64).sqrt();
    let (lo, _) = mesh.bounding_box();
    let mut seen = std::collections::HashSet::new();
    let mut out = Vec::new();
    for (r, v) in lap.vertices.iter().enumerate() {
        let p = mesh.positions[v.idx()];
        let key = [0, 1, 2].map(|a| ((p[a] - lo[a]) / h).floor() as i64);
        if seen.insert(key) {
            out.push(r as u32);
        }
    }
    out
}

/// Each active row's nearest sample on the edge graph (index into
/// `samples`; a row the samples cannot reach gets sample 0) and each
/// sample's cell mass.
fn voronoi_cells(adj: &Adjacency, lap: &Laplacian, samples: &[u32]) -> (Vec<u32>, Vec<f64>) {
    let sources: Vec<u32> = samples
        .iter()
        .map(|&r| lap.vertices[r as usize].0)
        .collect();
    let (_, label) = crate::geodesic::dijkstra::multi_source(adj, &sources);
    let mut weights = vec![0.0; samples.len()];
    let cell: Vec<u32> = lap
        .vertices
        .iter()
        .enumerate()
        .map(|(r, v)| {
            let l = label[v.idx()];
            let q = if (l as usize) < samples.len() { l } else { 0 };
            weights[q as usize] += lap.mass[r];
            q
        })
        .collect();
    (cell, weights)
}

/// Mesh-vertex map from the active-row map: inactive source vertices
/// (unreferenced, or only in zero-area faces) take the target of the
/// nearest active source vertex in space.
fn complete_map(
    source: &TriMesh,
    lap_s: &Laplacian,
    lap_t: &Laplacian,
    target_rows: &[u32],
) -> Vec<VertexId> {
    let active_target: Vec<VertexId> = target_rows
        .iter()
        .map(|&t| lap_t.vertices[t as usize])
        .collect();
    (0..source.n_vertices())
        .map(|v| match lap_s.row_of[v] {
            Some(r) => active_target[r as usize],
            None => {
                let p = source.positions[v];
                let mut best = (f64::INFINITY, 0usize);
                for (r, u) in lap_s.vertices.iter().enumerate() {
                    let q = source.positions[u.idx()];
                    let d = (0..3).map(|a| (p[a] - q[a]).powi(2)).sum::<f64>();
                    if d < best.0 {
                        best = (d, r);
                    }
                }
                active_target[best.1]
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{creature, Pose};

    /// Creature poses 1 → 4 (identity truth) and seeds: the true pairs at
    /// COES bases (r = 0.07 of the diameter), every other target moved to
    /// a neighbouring vertex so that the seeds are not exact.
    fn creature_pair() -> (TriMesh, TriMesh, Vec<(VertexId, VertexId)>) {
        let (s, t) = (creature(&Pose::numbered(1)), creature(&Pose::numbered(4)));
        let adj_s = Adjacency::from_mesh(&s);
        let adj_t = Adjacency::from_mesh(&t);
        let start = crate::geodesic::first_connected_vertex(&adj_s).unwrap();
        let (_, _, diam) = crate::geodesic::two_sweep_diameter(&adj_s, start);
        let bases = crate::sampling::coes(
            &adj_s,
            &vec![0.0; s.n_vertices()],
            &s.referenced(),
            0.07 * diam,
        )
        .unwrap();
        let seeds = bases
            .iter()
            .enumerate()
            .map(|(i, &b)| {
                let t_of = if i % 2 == 0 {
                    b
                } else {
                    VertexId(adj_t.row(b.idx()).0[0])
                };
                (b, t_of)
            })
            .collect();
        (s, t, seeds)
    }

    /// Mean geodesic error (fast marching on the target, / sqrt(area)) of
    /// each map over every 7th source vertex, identity truth.
    fn errors(target: &TriMesh, maps: &[&[VertexId]]) -> Vec<f64> {
        let adj = Adjacency::from_mesh(target);
        let area = crate::geometry::surface_area(target);
        let mut sums = vec![0.0; maps.len()];
        let mut count = 0;
        for v in (0..target.n_vertices()).step_by(7) {
            let f = crate::geodesic::fast_marching::single_source(target, &adj, v as u32);
            for (s, m) in sums.iter_mut().zip(maps) {
                *s += f[m[v].idx()];
            }
            count += 1;
        }
        sums.iter()
            .map(|s| s / count as f64 / area.sqrt())
            .collect()
    }

    fn small_opts() -> DenseOptions {
        DenseOptions {
            k_final: 40,
            samples: 600,
            ..Default::default()
        }
    }

    #[test]
    fn dense_map_beats_the_sparse_map_spread_by_nearest_base() {
        let (s, t, seeds) = creature_pair();
        let dm = dense_map(&s, &t, &seeds, &small_opts(), Parallelism::Rayon).unwrap();
        // complete and valid
        assert_eq!(dm.target_of.len(), s.n_vertices());
        let used = t.referenced();
        assert!(dm
            .target_of
            .iter()
            .all(|v| v.idx() < t.n_vertices() && used[v.idx()]));
        // baseline: each source vertex takes the target of its nearest
        // (edge-graph) source base
        let adj_s = Adjacency::from_mesh(&s);
        let bases: Vec<u32> = seeds.iter().map(|p| p.0 .0).collect();
        let (_, label) = crate::geodesic::dijkstra::multi_source(&adj_s, &bases);
        let baseline: Vec<VertexId> = label.iter().map(|&l| seeds[l as usize].1).collect();
        let e = errors(&t, &[&dm.target_of, &baseline]);
        eprintln!(
            "creature: dense {:.4}, nearest base {:.4}, {} seeds, {} vertices",
            e[0],
            e[1],
            seeds.len(),
            s.n_vertices()
        );
        assert!(
            e[0] < 0.8 * e[1],
            "dense {:.4} vs nearest base {:.4}",
            e[0],
            e[1]
        );
    }

    #[test]
    fn dense_map_is_the_same_for_one_and_two_threads() {
        let (s, t, seeds) = creature_pair();
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| dense_map(&s, &t, &seeds, &small_opts(), Parallelism::Rayon).unwrap())
        };
        let (a, b) = (run(1), run(2));
        assert_eq!(a.target_of, b.target_of);
        let seq = dense_map(&s, &t, &seeds, &small_opts(), Parallelism::Sequential).unwrap();
        assert_eq!(a.target_of, seq.target_of);
    }

    /// The variants with ZoomOut steps over all vertices (forward only and
    /// bijective): the same map for 1 and 2 threads and sequentially,
    /// complete, and better than the sparse map spread by nearest base.
    #[test]
    fn full_resolution_steps_are_deterministic_complete_and_accurate() {
        let (s, t, seeds) = creature_pair();
        let adj_s = Adjacency::from_mesh(&s);
        let bases: Vec<u32> = seeds.iter().map(|p| p.0 .0).collect();
        let (_, label) = crate::geodesic::dijkstra::multi_source(&adj_s, &bases);
        let baseline: Vec<VertexId> = label.iter().map(|&l| seeds[l as usize].1).collect();
        let samples_only = DenseOptions {
            full_steps: 0,
            ..small_opts()
        };
        let samples_only = dense_map(&s, &t, &seeds, &samples_only, Parallelism::Rayon).unwrap();
        for bijective in [false, true] {
            let o = DenseOptions {
                full_steps: 3,
                bijective,
                ..small_opts()
            };
            let run = |threads: usize| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap()
                    .install(|| dense_map(&s, &t, &seeds, &o, Parallelism::Rayon).unwrap())
            };
            let (a, b) = (run(1), run(2));
            assert_eq!(a.target_of, b.target_of, "bijective {bijective}");
            let seq = dense_map(&s, &t, &seeds, &o, Parallelism::Sequential).unwrap();
            assert_eq!(a.target_of, seq.target_of, "bijective {bijective}");
            assert_eq!(a.target_of.len(), s.n_vertices());
            let used = t.referenced();
            assert!(a.target_of.iter().all(|v| used[v.idx()]));
            assert_eq!(a.k_schedule.last(), Some(&o.k_final));
            assert_ne!(
                a.target_of, samples_only.target_of,
                "bijective {bijective}: the full-resolution steps changed nothing"
            );
            let e = errors(&t, &[&a.target_of, &baseline, &samples_only.target_of]);
            eprintln!(
                "creature, full steps, bijective {bijective}: {:.4} (samples only {:.4}, nearest base {:.4})",
                e[0], e[2], e[1]
            );
            assert!(e[0] < 0.8 * e[1], "{:.4} vs nearest base {:.4}", e[0], e[1]);
        }
    }

    /// The ZoomOut restart (a first pass to k_final on the samples,
    /// projected back to a small map, then ZoomOut again): deterministic
    /// for 1 and 2 threads and sequentially, complete, a different map,
    /// and more accurate on the creature than the same options without it.
    #[test]
    fn the_zoomout_restart_is_deterministic_and_improves_the_creature() {
        let (s, t, seeds) = creature_pair();
        // k 60 restarted at 30, as the defaults' 110 at 30 (at k 40 the
        // creature's plain map is already as good: measured 0.0204 plain,
        // 0.0207–0.0211 restarted at 10–25)
        let plain = DenseOptions {
            k_final: 60,
            restart_k: 0,
            ..small_opts()
        };
        let restarted = DenseOptions {
            restart_k: 30,
            restart_top: 60,
            ..plain
        };
        let run = |o: &DenseOptions, threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| dense_map(&s, &t, &seeds, o, Parallelism::Rayon).unwrap())
        };
        let (a, b) = (run(&restarted, 1), run(&restarted, 2));
        assert_eq!(a.target_of, b.target_of);
        let seq = dense_map(&s, &t, &seeds, &restarted, Parallelism::Sequential).unwrap();
        assert_eq!(a.target_of, seq.target_of);
        assert_eq!(a.target_of.len(), s.n_vertices());
        let p = run(&plain, 2);
        assert_ne!(a.target_of, p.target_of, "the restart changed nothing");
        // the first pass on its own, smaller sample: deterministic too
        let own = DenseOptions {
            restart_samples: 300,
            ..restarted
        };
        let (c, d) = (run(&own, 1), run(&own, 2));
        assert_eq!(c.target_of, d.target_of);
        assert_ne!(c.target_of, a.target_of, "restart_samples was ignored");
        let e = errors(&t, &[&a.target_of, &p.target_of]);
        eprintln!("creature: restarted {:.5}, plain {:.5}", e[0], e[1]);
        assert!(
            e[0] < 0.95 * e[1],
            "restarted {:.5} vs plain {:.5}",
            e[0],
            e[1]
        );
    }

    /// The dense defaults' looser eigen tolerance gives the map of a tight
    /// solve: nearly every vertex the same, and no worse on the creature.
    #[test]
    fn the_dense_eigen_tolerance_gives_the_map_of_a_tight_solve() {
        let (s, t, seeds) = creature_pair();
        let loose = small_opts();
        assert_eq!(loose.eigen.tolerance, DENSE_EIGEN_TOLERANCE);
        let tight = DenseOptions {
            eigen: EigenOptions {
                tolerance: 1e-10,
                ..loose.eigen
            },
            ..loose
        };
        let a = dense_map(&s, &t, &seeds, &loose, Parallelism::Rayon).unwrap();
        let b = dense_map(&s, &t, &seeds, &tight, Parallelism::Rayon).unwrap();
        assert!(a.eigen_basis.0 <= b.eigen_basis.0 && a.eigen_basis.1 <= b.eigen_basis.1);
        let same = a
            .target_of
            .iter()
            .zip(&b.target_of)
            .filter(|(x, y)| x == y)
            .count() as f64
            / s.n_vertices() as f64;
        let e = errors(&t, &[&a.target_of, &b.target_of]);
        eprintln!(
            "creature: loose {:.5} tight {:.5}, same target on {:.4}, bases {:?} vs {:?}",
            e[0], e[1], same, a.eigen_basis, b.eigen_basis
        );
        assert!(same >= 0.995, "only {same:.4} of the vertices agree");
        assert!(
            e[0] <= 1.02 * e[1],
            "loose {:.5} vs tight {:.5}",
            e[0],
            e[1]
        );
    }

    /// The descriptor-aided seed fit (session 11) on the creature with only
    /// every 6th seed: closer to the functional map of the true (identity)
    /// map than the fit to those seeds alone, and the dense map made from it
    /// the same for 1 and 2 threads and sequentially.
    #[test]
    fn the_descriptor_fit_is_closer_to_the_true_map_and_deterministic() {
        let (s, t, seeds) = creature_pair();
        let few: Vec<(VertexId, VertexId)> = seeds.iter().copied().step_by(6).collect();
        let o = DenseOptions {
            descriptor_weight: 0.0,
            landmark_weight: 0.0,
            ..small_opts()
        };
        let sp = spectra(&s, &t, &o, Parallelism::Rayon).unwrap();
        let (sp_s, sp_t) = (&sp.source, &sp.target);
        let k = sp.k;
        let rows: Vec<(u32, u32)> = few
            .iter()
            .map(|&(a, b)| {
                (
                    sp_s.lap.row_of[a.idx()].unwrap(),
                    sp_t.lap.row_of[b.idx()].unwrap(),
                )
            })
            .collect();
        let k0 = 20;
        // the true map's functional map (same mesh: row r → row r)
        let identity: Vec<u32> = (0..sp_s.lap.n_active() as u32).collect();
        assert_eq!(sp_s.lap.vertices, sp_t.lap.vertices);
        let truth = zoomout::refit_all_rows(
            &sp_s.rows,
            &sp_t.rows,
            k,
            &sp_s.lap.mass,
            &identity,
            k0,
            Parallelism::Sequential,
        );
        let dist = |c: &faer::Mat<f64>| (c - &truth).norm_l2() / truth.norm_l2();
        let plain = zoomout::fit_from_seeds(
            faer::MatRef::from_row_major_slice(&sp_s.rows, sp_s.lap.n_active(), k),
            faer::MatRef::from_row_major_slice(&sp_t.rows, sp_t.lap.n_active(), k),
            &sp_s.values,
            &sp_t.values,
            &rows,
            k0,
            o.commutativity,
        );
        let with = DenseOptions {
            k_init: k0,
            descriptor_weight: 1.0,
            landmark_weight: 1.0,
            ..o
        };
        let fitted = seed_fit_with_descriptors(sp_s, sp_t, k, &rows, k0, &with);
        let (dp, dd) = (dist(&plain), dist(&fitted));
        eprintln!(
            "creature, {} seeds: ‖C − C_true‖/‖C_true‖ seeds alone {dp:.4}, with descriptors {dd:.4}",
            rows.len()
        );
        // measured 0.187 against 0.296; with the descriptor rows zeroed (only
        // the commutativity penalty's larger share left) 0.263
        assert!(
            dd < 0.75 * dp,
            "with descriptors {dd:.4} vs seeds alone {dp:.4}"
        );
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| dense_map(&s, &t, &few, &with, Parallelism::Rayon).unwrap())
        };
        let (a, b) = (run(1), run(2));
        assert_eq!(a.target_of, b.target_of);
        let seq = dense_map(&s, &t, &few, &with, Parallelism::Sequential).unwrap();
        assert_eq!(a.target_of, seq.target_of);
        let plain_map = dense_map(&s, &t, &few, &o, Parallelism::Rayon).unwrap();
        assert_ne!(
            a.target_of, plain_map.target_of,
            "the descriptors changed nothing"
        );
    }

    /// Two starts: the map kept is the one of the smaller edge-length
    /// change of the two single-start maps (made here separately), the
    /// choice is recorded, and the result is the same for 1 and 2 threads
    /// and sequentially.
    #[test]
    fn two_starts_keep_the_map_of_less_edge_change_for_any_thread_count() {
        let (s, t, seeds) = creature_pair();
        let few: Vec<(VertexId, VertexId)> = seeds.iter().copied().step_by(6).collect();
        let one = small_opts();
        let two = DenseOptions {
            second_start_descriptor_weight: 100.0,
            ..one
        };
        let first = dense_map(&s, &t, &few, &one, Parallelism::Rayon).unwrap();
        let second_opts = DenseOptions {
            descriptor_weight: 100.0,
            ..one
        };
        let second = dense_map(&s, &t, &few, &second_opts, Parallelism::Rayon).unwrap();
        assert_eq!(first.two_starts, None);
        assert_ne!(first.target_of, second.target_of, "the two starts agree");
        let e = [&first, &second].map(|m| select::mean_edge_length_change(&s, &t, &m.target_of));
        eprintln!("creature, two starts: edge change {e:?}");
        assert_ne!(e[0], e[1]);
        let (want, start) = if e[1] < e[0] {
            (&second, DenseStart::Descriptors)
        } else {
            (&first, DenseStart::Seeds)
        };
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| dense_map(&s, &t, &few, &two, Parallelism::Rayon).unwrap())
        };
        let (a, b) = (run(1), run(2));
        let seq = dense_map(&s, &t, &few, &two, Parallelism::Sequential).unwrap();
        assert_eq!(
            a.two_starts,
            Some(TwoStarts {
                start,
                edge_change: e
            })
        );
        assert_eq!(a.target_of, want.target_of);
        for m in [&b, &seq] {
            assert_eq!(m.target_of, a.target_of);
            assert_eq!(m.two_starts, a.two_starts);
        }
    }

    #[test]
    fn complete_with_unreferenced_and_degenerate_source_vertices() {
        let (mut s, t, seeds) = creature_pair();
        let n = s.n_vertices() as u32;
        s.positions.push([0.0, 0.0, 0.0]); // unreferenced
        let v = n / 2;
        let p = s.positions[v as usize];
        s.positions.push(p); // a zero-area face: two copies of vertex v
        s.positions.push(p);
        s.faces.push([v, n + 1, n + 2]);
        let dm = dense_map(&s, &t, &seeds, &small_opts(), Parallelism::Rayon).unwrap();
        assert_eq!(dm.target_of.len(), s.n_vertices());
        let used = t.referenced();
        assert!(dm.target_of.iter().all(|v| used[v.idx()]));
        // the copies of vertex v go where vertex v goes
        assert_eq!(dm.target_of[n as usize + 1], dm.target_of[v as usize]);
        assert_eq!(dm.target_of[n as usize + 2], dm.target_of[v as usize]);
    }

    #[test]
    fn bad_seeds_and_options_are_errors() {
        let (s, t, seeds) = creature_pair();
        let o = small_opts();
        let far = vec![(VertexId(0), VertexId(t.n_vertices() as u32))];
        assert!(matches!(
            dense_map(&s, &t, &far, &o, Parallelism::Rayon),
            Err(DenseError::SeedOutOfRange { mesh: "target", .. })
        ));
        assert!(matches!(
            dense_map(&s, &t, &seeds[..2], &o, Parallelism::Rayon),
            Err(DenseError::TooFewSeeds { usable: 2, .. })
        ));
        for bad in [
            DenseOptions { step: 0, ..o },
            DenseOptions {
                restart_k: 30,
                restart_top: 30,
                ..o
            },
            DenseOptions {
                restart_k: 10,
                restart_step: 0,
                ..o
            },
        ] {
            assert!(matches!(
                dense_map(&s, &t, &seeds, &bad, Parallelism::Rayon),
                Err(DenseError::Options(_))
            ));
        }
    }
}
