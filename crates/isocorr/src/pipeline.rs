//! The stages strung together for the common case: one mesh prepared
//! (adjacency, curvature, diameter), sampled (COES) and measured
//! (base-to-base geodesics). [`crate::em`] and [`crate::eval`] take it from
//! there; `isocorr match` is [`match_meshes`].

use crate::em::{EmOptions, EmResult};
use crate::eval::{
    distortion_measures, flip_check, ground_truth_measures, GroundTruth, Landmarks, MapMeasures,
};
use crate::geodesic::{
    first_connected_vertex, two_sweep_diameter, two_sweep_diameter_with, BaseGeodesics,
    GeodesicSolver, KnownFields, Measured, Method,
};
use crate::geometry::{Adjacency, SurfaceMeasures};
use crate::mesh::BaseMap;
use crate::mesh::TriMesh;
use crate::sampling::{Sample, SamplingError, Spacing};
use crate::spectral::{
    align_signs, embed, initial_cost, nearest_neighbour_map, SpectralError, SpectralOptions,
};
use crate::Parallelism;
use std::time::Instant;

/// One mesh with the per-vertex data every later stage needs.
#[derive(Debug, Clone)]
pub struct PreparedMesh {
    /// The mesh.
    pub mesh: TriMesh,
    /// Edge graph with Euclidean lengths.
    pub adjacency: Adjacency,
    /// Discrete Gaussian curvature per vertex (SPEC §2).
    pub curvature: Vec<f64>,
    /// `true` for vertices used by a face.
    pub referenced: Vec<bool>,
    /// Two-sweep estimate of the geodesic diameter (SPEC §3).
    pub diameter_estimate: f64,
    /// Total surface area.
    pub area: f64,
}

impl PreparedMesh {
    /// Compute adjacency, curvature, area and the diameter estimate (the
    /// diameter and the curvature on two threads when rayon has them; the
    /// curvature reuses the adjacency's boundary flags). Same result for
    /// either `par`.
    pub fn new(mesh: TriMesh, par: Parallelism) -> Self {
        let adjacency = Adjacency::from_mesh(&mesh);
        let (
            diameter_estimate,
            SurfaceMeasures {
                curvature, area, ..
            },
        ) = par.join(
            || {
                first_connected_vertex(&adjacency)
                    .map(|s| two_sweep_diameter(&adjacency, s).2)
                    .unwrap_or(0.0)
            },
            || SurfaceMeasures::new(&mesh, adjacency.boundary()),
        );
        let referenced = mesh.referenced();
        PreparedMesh {
            mesh,
            adjacency,
            curvature,
            referenced,
            diameter_estimate,
            area,
        }
    }

    /// COES sampling at `spacing` (SPEC §4), the radius a fraction of the
    /// two-sweep diameter estimate.
    pub fn sample(&self, spacing: Spacing) -> Result<Sample, SamplingError> {
        self.sample_at(spacing, self.diameter_estimate)
    }

    /// COES sampling at `spacing`, the radius a fraction of `diameter`.
    pub fn sample_at(&self, spacing: Spacing, diameter: f64) -> Result<Sample, SamplingError> {
        Sample::new(
            &self.adjacency,
            &self.curvature,
            &self.referenced,
            diameter,
            spacing,
        )
    }

    /// Base-to-base edge-graph geodesics for `sample` (SPEC §5), keeping
    /// the full field from each base when `keep_fields`. Normalised by the
    /// larger of `sample.diameter` and the longest distance any base's
    /// field saw.
    pub fn base_geodesics(
        &self,
        sample: &Sample,
        keep_fields: bool,
        par: Parallelism,
    ) -> BaseGeodesics {
        BaseGeodesics::compute(
            &self.adjacency,
            &sample.bases,
            sample.diameter,
            keep_fields,
            par,
        )
    }

    /// A geodesic solver for this mesh (fast marching builds its per-face
    /// tables here, once per call).
    pub fn solver(&self, method: Method) -> GeodesicSolver<'_> {
        GeodesicSolver::new(method, &self.mesh, &self.adjacency)
    }

    /// Two-sweep diameter estimate under `method` (SPEC §3): the stored
    /// edge-graph one for Dijkstra; two fast-marching sweeps otherwise.
    pub fn diameter_estimate_with(&self, solver: &GeodesicSolver) -> f64 {
        match solver.method() {
            Method::EdgeDijkstra => self.diameter_estimate,
            Method::FastMarching => first_connected_vertex(&self.adjacency)
                .map(|s| two_sweep_diameter_with(solver, s).2)
                .unwrap_or(0.0),
        }
    }

    /// Sample and measure with **one diameter** for both (SPEC §3–§5): r is
    /// a fraction of the same diameter that normalises every geodesic.
    ///
    /// The two-sweep estimate can fall short of the true diameter (by 5 % on
    /// TOSCA dog0), and the fields from the bases then see farther. When they
    /// do, the mesh is sampled again at the refined diameter and measured
    /// again, until the fields see nothing farther (the diameter only grows
    /// and is bounded, so this ends; in practice after one extra round).
    /// On return `sample.diameter == geodesics.diameter`. `before_measuring`
    /// sees each sample before its geodesics are computed (a memory check
    /// can refuse it there); `mesh` names the mesh in errors.
    pub fn sample_and_measure(
        &self,
        mesh: &'static str,
        spacing: Spacing,
        method: Method,
        keep_fields: bool,
        par: Parallelism,
        before_measuring: &mut dyn FnMut(&Sample) -> Result<(), MatchError>,
    ) -> Result<SampledMesh, MatchError> {
        let solver = self.solver(method);
        let diameter_estimate = self.diameter_estimate_with(&solver);
        let mut diameter = diameter_estimate;
        let (mut rounds, mut sampling_ms, mut geodesics_ms) = (0, 0.0, 0.0);
        // a discarded round's fields, for the bases the next round shares
        let mut known = KnownFields::default();
        loop {
            rounds += 1;
            let t = Instant::now();
            let sample = self
                .sample_at(spacing, diameter)
                .map_err(|source| MatchError::Sampling { mesh, source })?;
            sampling_ms += ms(t);
            before_measuring(&sample)?;
            let t = Instant::now();
            // A cap on rounds guards against a pathological sequence of
            // ever-longer fields: the last sample then keeps its absolute
            // spacing, expressed as a fraction of the diameter now known.
            let geodesics = if rounds == MAX_DIAMETER_ROUNDS {
                BaseGeodesics::compute_with(
                    &solver,
                    &sample.bases,
                    sample.diameter,
                    keep_fields,
                    par,
                )
            } else {
                // a round whose fields see farther is only asked for the
                // diameter they see (see `compute_unless_beyond`)
                match BaseGeodesics::compute_unless_beyond_reusing(
                    &solver,
                    &sample.bases,
                    sample.diameter,
                    keep_fields,
                    par,
                    &mut known,
                ) {
                    Measured::Within(g) => g,
                    Measured::Beyond {
                        diameter: longer, ..
                    } => {
                        geodesics_ms += ms(t);
                        diameter = longer;
                        continue;
                    }
                }
            };
            geodesics_ms += ms(t);
            if geodesics.diameter <= diameter || rounds == MAX_DIAMETER_ROUNDS {
                let mut sample = sample;
                if geodesics.diameter > diameter {
                    sample.radius *= diameter / geodesics.diameter;
                    sample.diameter = geodesics.diameter;
                }
                return Ok(SampledMesh {
                    sample,
                    geodesics,
                    rounds,
                    diameter_estimate,
                    sampling_ms,
                    geodesics_ms,
                });
            }
            diameter = geodesics.diameter;
        }
    }
}

/// Most rounds of [`PreparedMesh::sample_and_measure`].
const MAX_DIAMETER_ROUNDS: usize = 4;

/// One mesh's bases and their geodesics, under one diameter.
#[derive(Debug, Clone)]
pub struct SampledMesh {
    /// The bases (`sample.diameter` is the mesh's diameter).
    pub sample: Sample,
    /// Their geodesics, normalised by the same diameter.
    pub geodesics: BaseGeodesics,
    /// Sampling rounds run (1 when the two-sweep estimate was the diameter).
    pub rounds: usize,
    /// The two-sweep estimate the first round started from, under the
    /// method's solver.
    pub diameter_estimate: f64,
    /// Wall time of the sampling rounds, ms.
    pub sampling_ms: f64,
    /// Wall time of the geodesic rounds, ms.
    pub geodesics_ms: f64,
}

/// Every option of a match, with the paper's defaults.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MatchOptions {
    /// Sampling density. With a target N, r is searched on the source and
    /// the target is sampled at the same r (so both are in units of one r).
    pub spacing: Spacing,
    /// Geodesic solver of the method itself (base-to-base distances; the
    /// paper: Dijkstra on the edge graph). COES always samples with
    /// edge-graph balls, as in the paper.
    pub geodesic: Method,
    /// Geodesic solver of the ground-truth measures (D_grd, Princeton
    /// error, flip check). Default fast marching: published Princeton
    /// curves use (near-)exact surface geodesics, which edge-graph Dijkstra
    /// over-estimates (by up to √2 on a grid).
    pub truth_geodesic: Method,
    /// Spectral initialisation.
    pub spectral: SpectralOptions,
    /// EM iterations.
    pub em: EmOptions,
    /// EM from many starts and the choice among them (issue 10).
    pub hypotheses: crate::hypotheses::HypothesisOptions,
    /// Keep the full geodesic field from every target base (needed for the
    /// ground-truth measures; N × V × 4 bytes).
    pub keep_target_fields: bool,
    /// Refuse a run whose distance fields and base matrices would need more
    /// than this many bytes (`None`: no limit).
    pub memory_limit: Option<usize>,
    /// Vertex-level refinement of the result after EM (issue 11, map
    /// `refined`); `None`: the paper's maps only.
    pub refine: Option<crate::refine::RefineOptions>,
    /// The dense map (every source vertex, issue 11, map `dense`), seeded by
    /// the EM many-to-one map; with it, the refined map is the dense map at
    /// the source bases, polished up to the EM map's D_iso
    /// ([`crate::refine::adopt`]), else the distortion search. `None`: no
    /// dense map.
    pub dense: Option<crate::dense::DenseOptions>,
    /// When to make a second dense map from the runner-up hypothesis and
    /// let the dense maps decide between it and the sparse choice (see
    /// [`DenseTieBreak`]); only with `dense`.
    pub dense_tie_break: DenseTieBreak,
}

/// When the dense maps decide between the sparse choice and its runner-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DenseTieBreak {
    /// Never: the dense map follows the sparse choice.
    Off,
    /// When the sparse verdict is `ambiguous` and there is a runner-up
    /// (costs a second refinement and dense map on those pairs only).
    #[default]
    Ambiguous,
    /// Whenever there is a runner-up (a diagnostic: on confident pairs it
    /// should keep the sparse choice).
    Always,
}

impl Default for MatchOptions {
    fn default() -> Self {
        MatchOptions {
            spacing: Spacing::default(),
            geodesic: Method::EdgeDijkstra,
            truth_geodesic: Method::FastMarching,
            spectral: SpectralOptions::default(),
            em: EmOptions::default(),
            hypotheses: Default::default(),
            keep_target_fields: false,
            memory_limit: None,
            refine: Some(Default::default()),
            dense: None,
            dense_tie_break: DenseTieBreak::default(),
        }
    }
}

/// Why a match could not run.
#[derive(Debug, thiserror::Error)]
pub enum MatchError {
    /// Sampling failed on one mesh.
    #[error("{mesh} mesh: {source}")]
    Sampling {
        /// "source" or "target".
        mesh: &'static str,
        /// Why.
        source: SamplingError,
    },
    /// The spectral embedding failed on one mesh.
    #[error("{mesh} mesh: {source}")]
    Spectral {
        /// "source" or "target".
        mesh: &'static str,
        /// Why.
        source: SpectralError,
    },
    /// The user's init map or anchors cannot be carried to the bases.
    #[error("{file}: {source}")]
    Steering {
        /// The file they came from (or "init map" / "anchors").
        file: String,
        /// Why.
        source: crate::hypotheses::SteeringError,
    },
    /// The assignment failed (a non-finite cost).
    #[error("assignment: {0}")]
    Assign(#[from] crate::assign::AssignError),
    /// The dense map could not be made.
    #[error("dense map: {0}")]
    Dense(crate::dense::DenseError),
    /// The run would need more memory than allowed.
    #[error("{}", resource_limit_message(*.needed_mib, *.limit_mib, *.source_bases, *.target_bases))]
    ResourceLimit {
        /// Estimated need.
        needed_mib: usize,
        /// The limit.
        limit_mib: usize,
        /// |S|.
        source_bases: usize,
        /// |T|.
        target_bases: usize,
    },
}

/// A stage of [`match_meshes`], reported to the progress callback as it
/// starts (and, within sampling, the memory estimate once it is known).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// COES and base-to-base geodesics on both meshes (they alternate while
    /// the diameter is refined).
    Sampling,
    /// Spectral embedding and sign alignment.
    Spectral,
    /// EM iterations.
    Em,
    /// Vertex-level refinement of the chosen map.
    Refine,
    /// The dense map (Laplacians, eigenpairs, ZoomOut).
    Dense,
    /// Not a stage: within sampling, once the target's bases are known and
    /// before its fields and the base matrices are allocated, what the run's
    /// large buffers will need (again if a diameter round changes it). When
    /// the meshes are measured side by side, once the source's bases are
    /// known, for each of the target's rounds in order (the target's fields
    /// were then checked against its own part of the estimate before they
    /// were allocated).
    Memory(MemoryEstimate),
}

impl Stage {
    /// A short name for progress displays.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Sampling => "sampling bases (COES) and geodesics between them",
            Stage::Spectral => "spectral initialisation",
            Stage::Em => "EM iterations",
            Stage::Refine => "vertex-level refinement",
            Stage::Dense => "dense map (Laplace–Beltrami eigenpairs, ZoomOut)",
            Stage::Memory(_) => "sampling bases (COES) and geodesics between them",
        }
    }
}

/// Wall time of each stage, in milliseconds.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct StageTimings {
    /// COES on both meshes. When the meshes run side by side, this and
    /// `geodesics` split the wall time of both stages in proportion to the
    /// time the two threads spent on each (so stages still add up).
    pub sampling: f64,
    /// Base geodesics on both meshes (see `sampling` when side by side).
    pub geodesics: f64,
    /// Embedding, sign search, d⁰.
    pub spectral: f64,
    /// EM iterations.
    pub em: f64,
    /// Vertex-level refinement (0 when not asked).
    pub refine: f64,
    /// The dense map (0 when not asked); its sub-stages are in
    /// `Match::dense`'s timings. Includes `dense_tie_break`.
    pub dense: f64,
    /// Of `dense`: the runner-up's dense map and the scoring of both, when
    /// the tie-break ran (0 otherwise).
    pub dense_tie_break: f64,
    /// Ground-truth fields from the target bases under the truth solver,
    /// when it differs from the method's (0 otherwise): measurement, not
    /// part of the method.
    pub truth_fields: f64,
}

/// Everything a match computed.
#[derive(Debug, Clone)]
pub struct Match {
    /// Source bases.
    pub source_sample: Sample,
    /// Target bases.
    pub target_sample: Sample,
    /// Source base geodesics.
    pub source_geodesics: BaseGeodesics,
    /// Target base geodesics (the method's; no fields).
    pub target_geodesics: BaseGeodesics,
    /// The target bases' full fields under the ground-truth solver
    /// (`MatchOptions::truth_geodesic`), when `keep_target_fields` was
    /// asked; normalised by the target's one diameter (that of
    /// `target_geodesics`), so ground-truth errors are in units of it.
    pub truth_geodesics: Option<BaseGeodesics>,
    /// The sign pattern chosen (±1 per embedding coordinate) and its cost.
    pub signs: Vec<f64>,
    /// Cost of the chosen sign pattern, `Σ_i min_j ‖ŝ_i − t̂_j‖`.
    pub sign_cost: f64,
    /// The chosen hypothesis's maps and iteration history (its many-to-one
    /// map is the result).
    pub em: EmResult,
    /// Every EM run, in start order (see [`crate::hypotheses`]).
    pub hypotheses: Vec<crate::hypotheses::Hypothesis>,
    /// Which one was chosen, and how sure the choice is.
    pub confidence: crate::hypotheses::Confidence,
    /// What orienting each mesh's faces for the normals did (source, target).
    pub orientation: [crate::geometry::OrientationReport; 2],
    /// The spectral baseline of Jain & Zhang: each source base to its
    /// nearest target base in the aligned embedding (many-to-one).
    pub spectral_baseline: BaseMap,
    /// Stage timings.
    pub timings: StageTimings,
    /// Sampling rounds on (source, target): more than 1 when the bases'
    /// fields showed the two-sweep diameter estimate short, and the mesh
    /// was sampled again at the refined diameter.
    pub sampling_rounds: [usize; 2],
    /// Two-sweep diameter estimates (source, target) under the method's
    /// solver, where the sampling rounds started.
    pub diameter_estimates: [f64; 2],
    /// The chosen many-to-one map refined to mesh vertices (one target
    /// vertex per source base), when `MatchOptions::refine` asked for it.
    pub refined: Option<crate::refine::RefinedMap>,
    /// The solver of the ground-truth measures (`MatchOptions::truth_geodesic`).
    pub truth_geodesic: Method,
    /// The dense map, when `MatchOptions::dense` asked for it:
    /// `target_of[source_vertex] = target_vertex`.
    pub dense: Option<crate::dense::DenseMap>,
}

/// The measures of a match and, with ground truth, per-pair errors of its
/// vertex-level maps ([`Match::evaluate`]).
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// Every map's measures.
    pub measures: MatchMeasures,
    /// The refined map's error per source base (raw target geodesic
    /// distance; `None` where unknown).
    pub refined_errors: Option<Vec<Option<f64>>>,
    /// The dense map's error per source vertex (raw; `None` where unknown
    /// or, for far vertices beyond the sample, not measured).
    pub dense_errors: Option<Vec<Option<f64>>>,
}

/// Measures of the three maps of a match.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MatchMeasures {
    /// φ₀⁽⁰⁾, the assignment on the spectral cost.
    pub initial_one_to_one: MapMeasures,
    /// φ₀*, the final assignment.
    pub one_to_one: MapMeasures,
    /// φ*, the final many-to-one map.
    pub many_to_one: MapMeasures,
    /// The spectral baseline (Jain & Zhang).
    pub spectral_baseline: MapMeasures,
    /// The refined map (vertex level), when it was computed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refined: Option<MapMeasures>,
    /// The dense map over all source vertices, when it was computed and
    /// the ground truth is known (only ground-truth measures: a dense map
    /// has no base-to-base distortion).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dense: Option<crate::eval::DenseMeasures>,
}

impl MatchMeasures {
    /// The paper's three maps and the spectral baseline (the columns of its
    /// tables), in pipeline order.
    pub fn paper_stages(&self) -> [(&'static str, &MapMeasures); 4] {
        [
            ("initial_one_to_one", &self.initial_one_to_one),
            ("one_to_one", &self.one_to_one),
            ("many_to_one", &self.many_to_one),
            ("spectral_baseline", &self.spectral_baseline),
        ]
    }

    /// (stage name, measures) in pipeline order, baseline last; `refined`
    /// after `many_to_one` when it was computed.
    pub fn stages(&self) -> Vec<(&'static str, &MapMeasures)> {
        let mut v = vec![
            ("initial_one_to_one", &self.initial_one_to_one),
            ("one_to_one", &self.one_to_one),
            ("many_to_one", &self.many_to_one),
        ];
        if let Some(r) = &self.refined {
            v.push(("refined", r));
        }
        v.push(("spectral_baseline", &self.spectral_baseline));
        v
    }
}

/// What a match's large buffers will need, by part, in bytes: the
/// estimate [`match_meshes`] checks against [`MatchOptions::memory_limit`]
/// and reports as [`Stage::Memory`] before the target's fields and the
/// base matrices are allocated (side by side: see [`Stage::Memory`]). The program's own footprint (≈ 5 MiB) is
/// not counted; the bench prints this estimate beside the measured peak.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct MemoryEstimate {
    /// |S|.
    pub source_bases: usize,
    /// |T|.
    pub target_bases: usize,
    /// Source and target vertex counts.
    pub vertices: (usize, usize),
    /// Both base matrices (|S|², |T|²), f64.
    pub matrices: usize,
    /// EM's working set at its largest: for each start in flight
    /// ([`em_starts_in_flight`]) [`EM_MATRICES_PER_START`] |S| × |T| f64
    /// matrices. Freed before the refinement and the dense map allocate,
    /// so [`Self::bytes`] counts the larger of the two, not both.
    pub em: usize,
    /// The full f64 fields a sampling round holds for the next one when the
    /// diameter grows ([`crate::geodesic::KnownFields`]): per mesh, one
    /// field per base up to [`crate::geodesic::REUSE_BYTES`]; both meshes
    /// are sampled at once. Freed when sampling ends, before EM's matrices
    /// exist (michael `--bases 300 --no-refine`: 108–125 MiB peak against
    /// a 42 MiB estimate without this part, ≈ 2 × 64 MiB held).
    pub sampling: usize,
    /// The kept fields of the target bases (|T|·V_T f32; twice when both
    /// the refinement and the ground-truth measures keep them).
    pub target_fields: usize,
    /// The refinement's exact f64 fields of the points off the target's
    /// bases: 2·|S| of them (a round's moves beside the current points;
    /// at most 3·|S| + 2 are held at once, ≈ 1.2–2·|S| measured).
    pub refinement: usize,
    /// Both meshes as loaded, validated and prepared (positions, faces,
    /// edge graph, curvature, normals) with the loader's text and the
    /// per-thread Dijkstra buffers: [`MESH_BYTES_PER_VERTEX`] per vertex.
    pub meshes: usize,
    /// The dense map's Krylov bases (f64, both meshes at once) and its
    /// eigenvectors, k per vertex per mesh, twice (the eigenpairs and
    /// ZoomOut's embeddings; f64). Measured against the peak of `match
    /// --dense`: 0.82 on dog0→dog3, 0.81–0.95 on michael0→michael2 (the
    /// Krylov bases alone: 0.59 and 0.68).
    pub dense: usize,
}

impl MemoryEstimate {
    /// The sum of the parts, in bytes.
    pub fn bytes(&self) -> usize {
        // the sampling's held fields are dropped before EM starts, and EM's
        // matrices when its runs end, before the refinement's fields and
        // the dense map's bases exist: only the largest of the three phases
        // counts
        let after_em = self.refinement.saturating_add(self.dense);
        let phase = self.sampling.max(self.em).max(after_em);
        [self.target_fields, self.meshes, phase]
            .iter()
            .fold(self.matrices, |a, &b| a.saturating_add(b))
    }

    /// [`Self::bytes`] in MiB, rounded up.
    pub fn mib(&self) -> usize {
        self.bytes().div_ceil(1 << 20)
    }
}

impl std::fmt::Display for MemoryEstimate {
    /// `about 910 MiB for 1001 × 1155 bases on 52565 + 52565 vertices
    /// (meshes 33, matrices 19, sampling 128, EM 89, target fields 232,
    /// refinement 803, dense 0 MiB)`: the sampling's, EM's and the
    /// refinement's + dense map's parts are not added to each other (see
    /// [`MemoryEstimate::bytes`]).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mib = |b: usize| b.div_ceil(1 << 20);
        write!(
            f,
            "about {} MiB for {} × {} bases on {} + {} vertices (meshes {}, matrices {}, sampling {}, EM {}, target fields {}, refinement {}, dense {} MiB)",
            self.mib(),
            self.source_bases,
            self.target_bases,
            self.vertices.0,
            self.vertices.1,
            mib(self.meshes),
            mib(self.matrices),
            mib(self.sampling),
            mib(self.em),
            mib(self.target_fields),
            mib(self.refinement),
            mib(self.dense),
        )
    }
}

/// What a loaded and prepared mesh holds per vertex, in bytes, measured
/// (the peak of `isocorr match` less the other parts of its estimate, on
/// TOSCA dog 25K and michael 52K at the default N: 300 and 320 B): the
/// counted structures (positions 24, faces ≈ 24, edge graph ≈ 76,
/// curvature, normals, orientation ≈ 40, two threads' Dijkstra buffers
/// ≈ 60) and the loader's text and transient vectors.
pub const MESH_BYTES_PER_VERTEX: usize = 320;

/// |S| × |T| f64 matrices one running EM start holds at once: its starting
/// cost d⁰ (kept for the whole run by `hypotheses::run_all`), the E-step's
/// cost and its two gathered tables, and the greedy step's table (measured
/// on michael0→michael2 at `--bases 3000 --no-refine`: peak 985–1057 MiB
/// with two starts running, ≈ 2 × 5 × 79 MiB beside the base matrices).
pub const EM_MATRICES_PER_START: usize = 5;

/// EM starts that may hold their matrices at once: one per thread of the
/// current rayon pool (the starts run in parallel, each sequentially; a
/// `Sequential` match runs one, so this over-states it).
pub fn em_starts_in_flight() -> usize {
    rayon::current_num_threads().max(1)
}

/// The memory a match with `ns` source and `nt` target bases on meshes of
/// `vertices` (source, target) vertices will need for its large buffers
/// under `opts` (see [`MemoryEstimate`] for what is counted). Saturates
/// instead of overflowing. EM's part counts [`em_starts_in_flight`] of the
/// pool this is called on.
pub fn memory_estimate(
    ns: usize,
    nt: usize,
    vertices: (usize, usize),
    opts: &MatchOptions,
) -> MemoryEstimate {
    memory_estimate_for(ns, nt, vertices, opts, em_starts_in_flight())
}

/// [`memory_estimate`] with EM's starts in flight given: a match counts
/// those of its own pool once, before its stages run parts of their work on
/// smaller pools (each side of [`sample_and_measure_both`] on one thread),
/// so that every estimate it reports is the same wherever it is computed.
fn memory_estimate_for(
    ns: usize,
    nt: usize,
    vertices: (usize, usize),
    opts: &MatchOptions,
    em_in_flight: usize,
) -> MemoryEstimate {
    let (source_vertices, target_vertices) = vertices;
    let refine = opts.refine.is_some();
    let mul = |xs: &[usize]| xs.iter().fold(1usize, |a, &x| a.saturating_mul(x));
    let field = mul(&[nt, target_vertices, 4]);
    let copies = usize::from(opts.keep_target_fields || refine)
        + usize::from(opts.keep_target_fields && refine);
    let dense = opts.dense.as_ref().map_or(0, |d| {
        let basis =
            ((d.eigen.max_basis_factor * d.k_final as f64) as usize).max(2 * d.k_final + 100);
        let both = source_vertices.saturating_add(target_vertices);
        mul(&[8, basis, both]).saturating_add(mul(&[2, 8, d.k_final, both]))
    });
    MemoryEstimate {
        source_bases: ns,
        target_bases: nt,
        vertices,
        matrices: mul(&[ns, ns, 8]).saturating_add(mul(&[nt, nt, 8])),
        sampling: if opts.geodesic == Method::EdgeDijkstra {
            let held = |n: usize, nv: usize| mul(&[n, nv, 8]).min(crate::geodesic::REUSE_BYTES);
            held(ns, source_vertices).saturating_add(held(nt, target_vertices))
        } else {
            0
        },
        em: mul(&[EM_MATRICES_PER_START, em_in_flight, ns, nt, 8]),
        target_fields: field.saturating_mul(copies),
        refinement: if refine {
            mul(&[2, ns, target_vertices, 8])
        } else {
            0
        },
        dense,
        meshes: mul(&[
            source_vertices.saturating_add(target_vertices),
            MESH_BYTES_PER_VERTEX,
        ]),
    }
}

/// Refuse a run whose [`memory_estimate`] is over `limit` bytes.
fn check_memory(estimate: &MemoryEstimate, limit: usize) -> Result<(), MatchError> {
    if estimate.bytes() > limit {
        return Err(MatchError::ResourceLimit {
            needed_mib: estimate.mib(),
            limit_mib: limit >> 20,
            source_bases: estimate.source_bases,
            target_bases: estimate.target_bases,
        });
    }
    Ok(())
}

/// [`MatchError::ResourceLimit`]'s message. With no target bases yet the
/// refusal came from the source's own matrices, before the target was
/// sampled: the figure is then only a lower bound of the run's need.
fn resource_limit_message(needed: usize, limit: usize, ns: usize, nt: usize) -> String {
    let need = if nt == 0 {
        format!("at least {needed} MiB for the source's {ns} bases alone (the target is not sampled yet)")
    } else {
        format!("about {needed} MiB for {ns} × {nt} bases (meshes, distance fields, base matrices, refinement, dense map)")
    };
    format!("this run needs {need}, over the limit of {limit} MiB; sample fewer bases (a smaller --bases or a larger --radius) or raise the limit (--memory-limit-mib)")
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Both meshes sampled and measured ([`PreparedMesh::sample_and_measure`]).
struct BothSides {
    source_side: SampledMesh,
    target_side: SampledMesh,
    /// The stage times of both meshes (see [`sample_and_measure_both`]).
    sampling_ms: f64,
    geodesics_ms: f64,
}

/// The source sampled and measured, then the target at the source's
/// radius, as [`match_meshes`] needs them: the source's memory check (its
/// own matrices) before the target's, and the target's estimate reported
/// (`Stage::Memory`) and checked for each of its rounds, as if the target
/// were sampled after the source.
///
/// At a fixed radius (`Spacing::Radius`) the target's sampling does not
/// depend on the source's result, so under rayon the two run side by
/// side, each with its fields in full lanes batches (rather than one mesh
/// after the other, each over all threads in small batches). The target's rounds are then checked when it is measured
/// against the part of the estimate the target alone makes (its fields
/// and matrix: below the whole estimate whatever the source's bases), and
/// once the source is done its estimates are reported and checked in
/// order exactly as one after the other would; a refused run may so have
/// allocated the target's fields (under the limit) before it is refused.
/// The source's radius differs from the one asked for only when its last
/// diameter round rescaled it (`MAX_DIAMETER_ROUNDS`): the target is then
/// sampled and measured again at that radius. With `--bases N` the
/// target's radius is the one the source's search found: one after the
/// other.
///
/// Each side runs over the whole pool, so that the thread done first
/// takes fields (one scalar field per task above the lanes' size limit,
/// e.g. 210K vertices) or whole lanes batches (a batch always runs on one
/// thread: `BaseGeodesics::compute_unless_beyond`) from the other side
/// rather than idle while the mesh with more work finishes (michael0 →
/// michael2: 220 against 350 ms of CPU per side on one thread; results
/// identical: every field is the same whatever thread runs it).
///
/// Stage times: one after the other, the sums of both meshes'. Side by
/// side, the two stages' wall time together (the join's) is split between
/// sampling and geodesics in proportion to the time both threads spent on
/// each, so that the stages still add up to the wall time.
fn sample_and_measure_both(
    source: &PreparedMesh,
    target: &PreparedMesh,
    opts: &MatchOptions,
    par: Parallelism,
    progress: &mut dyn FnMut(Stage),
) -> Result<BothSides, MatchError> {
    let nv = (source.mesh.n_vertices(), target.mesh.n_vertices());
    // counted on the match's pool, not on a side's one-thread pool
    let in_flight = em_starts_in_flight();
    let estimate_of = |ns: usize, nt: usize, nv| memory_estimate_for(ns, nt, nv, opts, in_flight);
    // the source's own matrices, before the target's size is known
    let source_check = |s: &Sample| {
        opts.memory_limit.map_or(Ok(()), |limit| {
            check_memory(&estimate_of(s.len(), 0, (0, 0)), limit)
        })
    };
    // refinement starts from the method's fields of the target bases
    let keep_target =
        (opts.keep_target_fields && opts.truth_geodesic == opts.geodesic) || opts.refine.is_some();
    // the join's wall split by the time both threads spent on each stage
    let split = |wall: f64, sampling: f64, geodesics: f64| {
        let work = sampling + geodesics;
        let s = if work > 0.0 {
            wall * sampling / work
        } else {
            0.0
        };
        (s, wall - s)
    };
    let mut side_by_side = None;
    // stage times so far: (sampling, geodesics)
    let mut times;
    let source_side = match (opts.spacing, par) {
        (Spacing::Radius(r), Parallelism::Rayon) => {
            let t0 = Instant::now();
            let mut target_rounds: Vec<usize> = Vec::new();
            let (s, t) = par.join(
                || {
                    source.sample_and_measure(
                        "source",
                        opts.spacing,
                        opts.geodesic,
                        false,
                        par,
                        &mut |s| source_check(s),
                    )
                },
                || {
                    target.sample_and_measure(
                        "target",
                        Spacing::Radius(r),
                        opts.geodesic,
                        keep_target,
                        par,
                        &mut |s| {
                            target_rounds.push(s.len());
                            opts.memory_limit.map_or(Ok(()), |limit| {
                                check_memory(&estimate_of(0, s.len(), nv), limit)
                            })
                        },
                    )
                },
            );
            let wall = ms(t0);
            let s = s?;
            // a target that failed (or was refused) spent its time too
            let (ts, tg) = t
                .as_ref()
                .map_or((0.0, 0.0), |t| (t.sampling_ms, t.geodesics_ms));
            times = split(wall, s.sampling_ms + ts, s.geodesics_ms + tg);
            if s.sample.radius.to_bits() == r.to_bits() {
                side_by_side = Some((target_rounds, t));
            }
            s
        }
        _ => {
            let s = source.sample_and_measure(
                "source",
                opts.spacing,
                opts.geodesic,
                false,
                par,
                &mut |s| source_check(s),
            )?;
            times = (s.sampling_ms, s.geodesics_ms);
            s
        }
    };
    let ns = source_side.sample.len();
    let mut reported = None;
    let mut target_check = |nt: usize| {
        let estimate = estimate_of(ns, nt, nv);
        // told before the check, so that a refusal's caller has seen it
        // too; again only when a new diameter round changed it
        if reported != Some(estimate) {
            progress(Stage::Memory(estimate));
            reported = Some(estimate);
        }
        opts.memory_limit
            .map_or(Ok(()), |limit| check_memory(&estimate, limit))
    };
    let target_side = match side_by_side {
        Some((target_rounds, target_side)) => {
            // (a round refused on the target's part alone is refused here)
            for nt in target_rounds {
                target_check(nt)?;
            }
            target_side?
        }
        None => {
            // one after the other, or a side-by-side target measured at a
            // radius the source's last round changed (its time counted)
            let t = target.sample_and_measure(
                "target",
                Spacing::Radius(source_side.sample.radius),
                opts.geodesic,
                keep_target,
                par,
                &mut |s| target_check(s.len()),
            )?;
            times.0 += t.sampling_ms;
            times.1 += t.geodesics_ms;
            t
        }
    };
    let (sampling_ms, geodesics_ms) = times;
    Ok(BothSides {
        source_side,
        target_side,
        sampling_ms,
        geodesics_ms,
    })
}

/// Match `source` to `target` (SPEC §4–§7). `progress` is told each stage
/// as it starts. Deterministic for any thread count.
pub fn match_meshes(
    source: &PreparedMesh,
    target: &PreparedMesh,
    opts: &MatchOptions,
    par: Parallelism,
    progress: &mut dyn FnMut(Stage),
) -> Result<Match, MatchError> {
    // Sampling and base geodesics alternate while the diameter is refined
    // (see `sample_and_measure`): one stage for both.
    progress(Stage::Sampling);
    let BothSides {
        source_side,
        target_side,
        sampling_ms: t_sampling,
        geodesics_ms: t_geodesics,
    } = sample_and_measure_both(source, target, opts, par, progress)?;
    let sampling_rounds = [source_side.rounds, target_side.rounds];
    let diameter_estimates = [source_side.diameter_estimate, target_side.diameter_estimate];
    let (source_sample, source_geodesics) = (source_side.sample, source_side.geodesics);
    let (target_sample, mut target_geodesics) = (target_side.sample, target_side.geodesics);
    // Ground-truth fields from every target base, under the truth method:
    // the method's own fields when the solvers agree, else computed here.
    let t = Instant::now();
    let truth_geodesics = opts.keep_target_fields.then(|| {
        if opts.truth_geodesic == opts.geodesic {
            BaseGeodesics {
                // refinement still needs them: a copy then
                fields: if opts.refine.is_some() {
                    target_geodesics.fields.clone()
                } else {
                    target_geodesics.fields.take()
                },
                ..target_geodesics.clone()
            }
        } else {
            // The truth solver measures the errors; the mesh keeps its one
            // diameter (the method's), so that D_grd / r is in units of the
            // same r the bases were spaced with.
            let solver = target.solver(opts.truth_geodesic);
            let mut g = BaseGeodesics::compute_with(&solver, &target_sample.bases, 0.0, true, par);
            let scale = g.diameter / target_geodesics.diameter;
            g.normalised.iter_mut().for_each(|d| *d *= scale);
            g.diameter = target_geodesics.diameter;
            g
        }
    });
    let t_truth = ms(t);

    progress(Stage::Spectral);
    let t = Instant::now();
    // the two embeddings side by side (each solve is sequential, so this
    // does not change a bit)
    let (es, et) = par.join(
        || embed(&source_geodesics, &opts.spectral),
        || embed(&target_geodesics, &opts.spectral),
    );
    let es = es.map_err(|e| MatchError::Spectral {
        mesh: "source",
        source: e,
    })?;
    let et = et.map_err(|e| MatchError::Spectral {
        mesh: "target",
        source: e,
    })?;
    let alignment = align_signs(&es, &et);
    let d0 = initial_cost(&es, &et, &alignment.signs);
    let spectral_baseline = BaseMap::from_targets(&nearest_neighbour_map(&d0));
    let t_spectral = ms(t);

    progress(Stage::Em);
    let t = Instant::now();
    // ---- issue 10: EM from many starts, chosen by orientation and D_iso ----
    let multi = multi_start(
        source,
        target,
        MultiStartInput {
            source_sample: &source_sample,
            target_sample: &target_sample,
            source_geodesics: &source_geodesics,
            target_geodesics: &target_geodesics,
            es: &es,
            et: &et,
        },
        opts,
        par,
    )?;
    let mut multi = multi;
    let em = multi.hypotheses[multi.confidence.chosen].em.clone();
    let signs = {
        let st = multi.confidence.chosen_start;
        crate::spectral::pattern_signs(st.pattern, alignment.signs.len())
    };
    // ---- end of issue 10's call site ----
    // the vertex-level judges' refinements ran inside the search: their
    // time is booked under refinement (below), not EM
    let t_em = (ms(t) - multi.judge_ms).max(0.0);

    let t = Instant::now();
    let mut t_tie_break = 0.0;
    let (em, dense, signs) = match &opts.dense {
        None => (em, None, signs),
        Some(dopts) => {
            progress(Stage::Dense);
            // kept for a runner-up's dense map (the tie-break below)
            let spectra = crate::dense::spectra(&source.mesh, &target.mesh, dopts, par)
                .map_err(MatchError::Dense)?;
            let tie = TieInput {
                source,
                target,
                source_sample: &source_sample,
                target_sample: &target_sample,
                source_geodesics: &source_geodesics,
                target_geodesics: &target_geodesics,
                dense: dopts,
                spectra: &spectra,
            };
            let d = dense_from(&tie, &em, par)?;
            // ---- issue 11 (TIE): an ambiguous sparse choice decided by dense maps ----
            let t_tie = Instant::now();
            let (em, d, flipped) = dense_tie_break(&tie, &mut multi, em, d, opts, par)?;
            if multi.confidence.dense_decision.is_some() {
                t_tie_break = ms(t_tie);
            }
            let signs = match flipped {
                Some(st) => crate::spectral::pattern_signs(st.pattern, signs.len()),
                None => signs,
            };
            // ---- end of TIE's block ----
            (em, Some(d), signs)
        }
    };
    let t_dense = ms(t);

    progress(Stage::Refine);
    let t = Instant::now();
    // the part-swap judge's refinement of the chosen map, when there is no
    // dense map (which the refinement would read instead)
    let judged = multi.refined_by_judge.take().filter(|_| dense.is_none());
    let refined = judged.or_else(|| {
        refine_map(
            target,
            (&source_sample, &target_sample),
            (&source_geodesics, &target_geodesics),
            &em,
            dense.as_ref(),
            opts,
            par,
        )
    });
    // the method's fields served refinement only
    target_geodesics.fields = None;
    let t_refine = ms(t) + multi.judge_ms;
    Ok(Match {
        source_sample,
        target_sample,
        source_geodesics,
        target_geodesics,
        truth_geodesics,
        signs,
        sign_cost: multi.hypotheses[multi.confidence.chosen].sign_cost,
        em,
        hypotheses: multi.hypotheses,
        confidence: multi.confidence,
        orientation: multi.orientation,
        spectral_baseline,
        sampling_rounds,
        diameter_estimates,
        refined,
        dense,
        truth_geodesic: opts.truth_geodesic,
        timings: StageTimings {
            sampling: t_sampling,
            geodesics: t_geodesics,
            spectral: t_spectral,
            em: t_em,
            refine: t_refine,
            dense: t_dense,
            dense_tie_break: t_tie_break,
            truth_fields: t_truth,
        },
    })
}

/// What the dense map ([`dense_from`]) and [`dense_tie_break`] read.
struct TieInput<'a> {
    source: &'a PreparedMesh,
    target: &'a PreparedMesh,
    source_sample: &'a Sample,
    target_sample: &'a Sample,
    source_geodesics: &'a BaseGeodesics,
    /// The method's target geodesics.
    target_geodesics: &'a BaseGeodesics,
    dense: &'a crate::dense::DenseOptions,
    /// The sparse choice's dense map was made from these: the runner-up's
    /// reuses them.
    spectra: &'a crate::dense::Spectra,
}

/// Where refinement starts: the target vertex of each source base under
/// `em`'s many-to-one map (also what an adopted map's D_iso is held to).
fn em_start(em: &EmResult, target_sample: &Sample) -> Vec<crate::mesh::VertexId> {
    em.many_to_one
        .pairs
        .iter()
        .map(|&(_, tb)| target_sample.bases[tb.idx()])
        .collect()
}

/// The refined map of `em`'s many-to-one map from the samples and base
/// geodesics of (source, target); `None` without refinement. With a dense
/// map (and `adopt_dense`), its points at the source bases, polished up to
/// the start's D_iso ([`crate::refine::adopt`]); the distortion search
/// ([`crate::refine::refine`]) otherwise, or when that fails.
fn refine_map(
    target: &PreparedMesh,
    (source_sample, target_sample): (&Sample, &Sample),
    (source_geodesics, target_geodesics): (&BaseGeodesics, &BaseGeodesics),
    em: &EmResult,
    dense: Option<&crate::dense::DenseMap>,
    opts: &MatchOptions,
    par: Parallelism,
) -> Option<crate::refine::RefinedMap> {
    opts.refine.as_ref().map(|ro| {
        let solver = target.solver(opts.geodesic);
        let start = em_start(em, target_sample);
        let input = crate::refine::RefineInput {
            solver: &solver,
            target_bases: &target_sample.bases,
            target_geodesics,
            source_geodesics,
            start: &start,
            radius: source_sample.radius,
        };
        let adopted = dense.filter(|_| ro.adopt_dense).and_then(|d| {
            let at: Vec<crate::mesh::VertexId> = source_sample
                .bases
                .iter()
                .map(|&v| d.target_of[v.idx()])
                .collect();
            crate::refine::adopt(input, &at, ro, par)
        });
        adopted.unwrap_or_else(|| crate::refine::refine(input, ro, par))
    })
}

/// The dense map's seeds: `em`'s many-to-one map at the bases. Measured
/// against the refined points as seeds (docs/dense.md): as good or better
/// (evenly spread points; the distortion search's are not), and the
/// refinement can then start from the dense map.
fn em_seeds(
    em: &EmResult,
    source_sample: &Sample,
    target_sample: &Sample,
) -> Vec<(crate::mesh::VertexId, crate::mesh::VertexId)> {
    em.many_to_one
        .to_vertices(&source_sample.bases, &target_sample.bases)
        .pairs
}

/// The dense map of `em` (seeded by its many-to-one map) from the
/// sparse choice's eigenpairs.
fn dense_from(
    t: &TieInput,
    em: &EmResult,
    par: Parallelism,
) -> Result<crate::dense::DenseMap, MatchError> {
    crate::dense::dense_map_from(
        t.spectra,
        &t.source.mesh,
        &t.target.mesh,
        &em_seeds(em, t.source_sample, t.target_sample),
        t.dense,
        par,
    )
    .map_err(MatchError::Dense)
}

/// The rule that decides between two dense maps, as recorded.
const TIE_CRITERION: &str = "the runner-up's dense map must both distort less (sampled dense distortion) and keep orientation on more faces (dense handedness)";

/// Issue 11: when the sparse choice is ambiguous (or always, under
/// [`DenseTieBreak::Always`]) and has a runner-up, make the runner-up's
/// dense map too, score both dense maps ([`crate::dense::select`]) and
/// keep the better; the decision goes into `multi.confidence`. Returns the
/// EM result and dense map to use (the runner-up's when it won) and, when
/// it won, its start. Refinement runs after, on the winner.
#[allow(clippy::type_complexity)]
fn dense_tie_break(
    t: &TieInput,
    multi: &mut MultiStart,
    em: EmResult,
    dense: crate::dense::DenseMap,
    opts: &MatchOptions,
    par: Parallelism,
) -> Result<
    (
        EmResult,
        crate::dense::DenseMap,
        Option<crate::hypotheses::Start>,
    ),
    MatchError,
> {
    use crate::dense::select::{dense_handedness, sampled_distortion};
    use crate::hypotheses::{DenseDecision, DenseScores, Verdict};
    let run = match opts.dense_tie_break {
        DenseTieBreak::Off => false,
        DenseTieBreak::Ambiguous => multi.confidence.verdict == Verdict::Ambiguous,
        DenseTieBreak::Always => true,
    };
    let Some(ru) = multi.confidence.runner_up.as_ref().filter(|_| run) else {
        return Ok((em, dense, None));
    };
    let (ci, ri) = (multi.confidence.chosen, ru.index);
    let ru_em = multi.hypotheses[ri].em.clone();
    let ru_dense = dense_from(t, &ru_em, par)?;
    let ((ns, _), (nt, _)) = par.join(
        || crate::geometry::oriented_vertex_normals(&t.source.mesh),
        || crate::geometry::oriented_vertex_normals(&t.target.mesh),
    );
    let solver = t.target.solver(opts.geodesic);
    let score = |hypothesis: usize, d: &crate::dense::DenseMap| DenseScores {
        hypothesis,
        handedness: dense_handedness(&t.source.mesh, &ns, &t.target.mesh, &nt, &d.target_of),
        distortion_r: sampled_distortion(
            &t.source_sample.bases,
            t.source_geodesics,
            &solver,
            t.target_geodesics.diameter,
            &d.target_of,
            t.source_sample.radius,
            par,
        ),
    };
    let (sc, sr) = (score(ci, &dense), score(ri, &ru_dense));
    // ties keep the sparse choice
    // Both scores must prefer the runner-up: one metric, one orientation
    // test, so one fooled score alone does not overturn (docs/dense-tie-break.md
    // has the measurements); ties and unscored maps keep the sparse choice.
    let overturned = sr.distortion_r < sc.distortion_r
        && matches!((sr.handedness, sc.handedness), (Some(r), Some(c)) if r > c);
    let decision = DenseDecision {
        criterion: TIE_CRITERION,
        sparse_choice: sc,
        runner_up: sr,
        winner: if overturned { ri } else { ci },
        overturned,
    };
    multi
        .confidence
        .record_dense_decision(&multi.hypotheses, decision);
    Ok(if overturned {
        multi.confidence.base_margins_r = crate::hypotheses::margins_of(
            t.source_geodesics,
            t.target_geodesics,
            t.source_sample.radius,
            &ru_em.many_to_one,
            par,
        );
        let start = multi.hypotheses[ri].start;
        (ru_em, ru_dense, Some(start))
    } else {
        (em, dense, None)
    })
}

/// The samples, geodesics and embeddings the starts share.
struct MultiStartInput<'a> {
    source_sample: &'a Sample,
    target_sample: &'a Sample,
    source_geodesics: &'a BaseGeodesics,
    target_geodesics: &'a BaseGeodesics,
    es: &'a crate::spectral::Embedding,
    et: &'a crate::spectral::Embedding,
}

/// What [`multi_start`] gives back.
struct MultiStart {
    hypotheses: Vec<crate::hypotheses::Hypothesis>,
    confidence: crate::hypotheses::Confidence,
    orientation: [crate::geometry::OrientationReport; 2],
    /// The chosen map's refinement when a vertex-level judge computed it.
    refined_by_judge: Option<crate::refine::RefinedMap>,
    /// Time the judges' refinements took, ms (booked under refinement).
    judge_ms: f64,
}

/// EM from every start of [`crate::hypotheses::starts`], each result scored
/// by handedness against normals of consistently oriented faces, and the
/// choice among them (issue 10).
fn multi_start(
    source: &PreparedMesh,
    target: &PreparedMesh,
    input: MultiStartInput,
    opts: &MatchOptions,
    par: Parallelism,
) -> Result<MultiStart, MatchError> {
    use crate::hypotheses::{
        all_starts, carry_anchors, carry_init, choose, run_all, BaseFrames, Problem, Steering,
    };
    let frames = |mesh: &TriMesh, sample: &Sample| {
        let (normals, report) = crate::geometry::oriented_vertex_normals(mesh);
        let f = BaseFrames {
            points: sample
                .bases
                .iter()
                .map(|b| mesh.positions[b.idx()])
                .collect(),
            normals: sample.bases.iter().map(|b| normals[b.idx()]).collect(),
        };
        (f, report)
    };
    let ((sf, so), (tf, to)) = par.join(
        || frames(&source.mesh, input.source_sample),
        || frames(&target.mesh, input.target_sample),
    );
    let (source_bases, target_bases) = (&input.source_sample.bases, &input.target_sample.bases);
    let h = &opts.hypotheses;
    let named = |file: &Option<std::path::PathBuf>, what: &str| {
        let file = file
            .as_ref()
            .map_or(what.to_string(), |f| f.display().to_string());
        move |source| MatchError::Steering { file, source }
    };
    let steering = Steering {
        init: h
            .init
            .as_deref()
            .map(|m| {
                carry_init(
                    &source.adjacency,
                    &target.adjacency,
                    source_bases,
                    target_bases,
                    m,
                )
            })
            .transpose()
            .map_err(named(&h.init_file, "init map"))?,
        anchors: carry_anchors(
            &source.adjacency,
            &target.adjacency,
            source_bases,
            target_bases,
            &h.anchors,
        )
        .map_err(named(&h.anchors_file, "anchors"))?,
    };
    let problem = Problem {
        gs: input.source_geodesics,
        gt: input.target_geodesics,
        source_nbhd: &input.source_sample.neighbourhoods,
        target_nbhd: &input.target_sample.neighbourhoods,
        es: input.es,
        et: input.et,
        source_frames: &sf,
        target_frames: &tf,
        radius: input.source_sample.radius,
        steering: &steering,
    };
    let list = all_starts(input.es, input.et, &opts.hypotheses, &steering);
    // issue 12: at large N only the best starts on coarse bases run at full N
    let (list, screening) = if crate::hypotheses::screen::applies(&problem, &list, h) {
        let (kept, record) = crate::hypotheses::screen::screen(
            &problem,
            [&source.adjacency, &target.adjacency],
            [source_bases, target_bases],
            &list,
            &opts.em,
            h,
            par,
        )?;
        (kept, Some(record))
    } else {
        (list, None)
    };
    let mut hypotheses = run_all(&problem, &list, &opts.em, par)?;
    let mut choice = choose(&problem, &hypotheses, opts.hypotheses.allow_reflection, par);
    // ---- SYM and RIGHT: vertex-level judges after the choice ----
    // the refinement as the vertex-level judge (only with refinement: it
    // needs the target bases' fields, kept for it); each map is refined
    // once, however many judges ask, and the winner's refinement is kept
    let solver = target.solver(opts.geodesic);
    // each judged map, its refinement and when that ran (the swap's judge
    // refines two maps side by side, so the wall time is the union)
    type Judged = (Vec<usize>, crate::refine::RefinedMap, [Instant; 2]);
    let judged = std::sync::Mutex::new(Vec::<Judged>::new());
    let judge = |target_of: &[usize]| {
        let done = |list: &[Judged]| {
            list.iter()
                .find(|(t, _, _)| t.as_slice() == target_of)
                .map(|(_, r, _)| r.d_iso_history.last().copied().unwrap_or(f64::INFINITY))
        };
        if let Some(d) = done(&judged.lock().unwrap()) {
            return d;
        }
        let ro = opts.refine.as_ref().expect("judge only with refinement");
        let start: Vec<crate::mesh::VertexId> =
            target_of.iter().map(|&t| target_bases[t]).collect();
        let input = crate::refine::RefineInput {
            solver: &solver,
            target_bases,
            target_geodesics: input.target_geodesics,
            source_geodesics: input.source_geodesics,
            start: &start,
            radius: input.source_sample.radius,
        };
        let began = Instant::now();
        let r = crate::refine::refine(input, ro, par);
        let d = r.d_iso_history.last().copied().unwrap_or(f64::INFINITY);
        judged
            .lock()
            .unwrap()
            .push((target_of.to_vec(), r, [began, Instant::now()]));
        d
    };
    let judge: Option<crate::hypotheses::swap::Judge> =
        (opts.refine.is_some() && input.target_geodesics.fields.is_some() && screening.is_none())
            .then_some(&judge);
    // RIGHT: near-tied hypotheses judged at vertex level (hypotheses::near_ties)
    if let (true, Some(j)) = (h.near_ties.enabled, judge) {
        let order = crate::hypotheses::ranking(&hypotheses, h.allow_reflection);
        if let Some((winner, report)) = crate::hypotheses::near_ties::judge_near_ties(
            &problem,
            &hypotheses,
            &order,
            h.allow_reflection,
            &h.near_ties,
            j,
        ) {
            if report.replaced {
                choice = crate::hypotheses::choose_given(
                    &problem,
                    &hypotheses,
                    winner,
                    h.allow_reflection,
                    par,
                );
                // the verdict stays the base-level one (docs/right-map.md);
                // the reason says the vertex level decided
                choice.confidence.reason += &format!(
                    "; chosen over the near tie #{} at vertex level ({:.1} % lower refined D_iso)",
                    report.chosen_before,
                    100.0 * report.gain
                );
            }
            choice.confidence.near_ties = Some(report);
        }
    }
    // SYM: the part-swap search after the choice (hypotheses::swap)
    if h.swap.enabled && screening.is_none() {
        let c = choice.chosen;
        let near_ties = choice.confidence.near_ties.take();
        let (swapped, report) = crate::hypotheses::swap::part_swap(
            &problem,
            &hypotheses[c].em,
            hypotheses[c].D_iso,
            &opts.em,
            &h.swap,
            judge,
            par,
        )?;
        if let Some(sw) = swapped {
            hypotheses.push(crate::hypotheses::Hypothesis {
                start: crate::hypotheses::Start {
                    from: crate::hypotheses::StartFrom::PartSwap,
                    pattern: hypotheses[c].start.pattern,
                    exchange: hypotheses[c].start.exchange,
                },
                sign_cost: hypotheses[c].sign_cost,
                D_iso: sw.d_iso,
                handedness: sw.handedness,
                anchor_conflicts: 0,
                em: sw.em,
            });
            choice = crate::hypotheses::choose_given(
                &problem,
                &hypotheses,
                hypotheses.len() - 1,
                opts.hypotheses.allow_reflection,
                par,
            );
            // the swap repaired the init start's map: the init found it
            if hypotheses[c].start.from == crate::hypotheses::StartFrom::Init {
                choice.confidence.init_won = Some(true);
            }
        }
        choice.confidence.near_ties = near_ties;
        choice.confidence.part_swap = Some(report);
    }
    // the judges refined the winner exactly as the refinement stage would
    // (same inputs, options and threads): kept, not redone; the judges'
    // time is the refinement's, not EM's
    let won: Vec<usize> = hypotheses[choice.chosen]
        .em
        .many_to_one
        .pairs
        .iter()
        .map(|q| q.1.idx())
        .collect();
    let judged = judged.into_inner().unwrap();
    let judge_ms = {
        let mut spans: Vec<[Instant; 2]> = judged.iter().map(|j| j.2).collect();
        spans.sort();
        let mut total = 0.0;
        let mut open: Option<[Instant; 2]> = None;
        for [a, b] in spans {
            open = match open {
                Some([s, e]) if a <= e => Some([s, e.max(b)]),
                Some([s, e]) => {
                    total += (e - s).as_secs_f64();
                    Some([a, b])
                }
                None => Some([a, b]),
            };
        }
        total += open.map_or(0.0, |[s, e]| (e - s).as_secs_f64());
        total * 1e3
    };
    let refined_by_judge = judged
        .into_iter()
        .find(|(t, _, _)| *t == won)
        .map(|(_, r, _)| r);
    // ---- end of SYM's block ----
    choice.confidence.screening = screening;
    Ok(MultiStart {
        hypotheses,
        confidence: choice.confidence,
        orientation: [so, to],
        refined_by_judge,
        judge_ms,
    })
}

impl Match {
    /// The sampling radius r (fraction of the diameter) both meshes used.
    pub fn radius(&self) -> f64 {
        self.source_sample.radius
    }

    /// A map of this match as mesh vertex pairs (source → target).
    pub fn vertex_map(&self, map: &BaseMap) -> crate::mesh::VertexMap {
        map.to_vertices(&self.source_sample.bases, &self.target_sample.bases)
    }

    /// Measures of one map: distortion always; ground-truth errors when
    /// `truth` is given and the target fields were kept; the flip verdict
    /// when `landmarks` are given too. `source` and `target` are the meshes
    /// the match ran on.
    pub fn measure(
        &self,
        map: &BaseMap,
        source: &PreparedMesh,
        target: &PreparedMesh,
        truth: Option<&GroundTruth>,
        landmarks: Option<&Landmarks>,
    ) -> MapMeasures {
        let mut m = distortion_measures(
            &self.source_geodesics,
            &self.target_geodesics,
            map,
            self.radius(),
        );
        if let (Some(truth), Some(truth_fields)) = (truth, self.truth_geodesics.as_ref()) {
            m.ground_truth = ground_truth_measures(
                map,
                &self.source_sample,
                truth_fields,
                truth,
                self.radius(),
                target.area,
            );
            m.flip = landmarks.and_then(|l| {
                flip_check(
                    map,
                    &source.adjacency,
                    &self.source_sample,
                    truth_fields,
                    truth,
                    l,
                )
            });
        }
        m
    }

    /// Measures of the three maps and the spectral baseline.
    pub fn measures(
        &self,
        source: &PreparedMesh,
        target: &PreparedMesh,
        truth: Option<&GroundTruth>,
        landmarks: Option<&Landmarks>,
    ) -> MatchMeasures {
        self.evaluate(source, target, truth, landmarks).measures
    }

    /// [`Match::measures`] and, with ground truth, the per-pair errors of
    /// the refined and dense maps, from the same fields.
    pub fn evaluate(
        &self,
        source: &PreparedMesh,
        target: &PreparedMesh,
        truth: Option<&GroundTruth>,
        landmarks: Option<&Landmarks>,
    ) -> Evaluation {
        let f = |map| self.measure(map, source, target, truth, landmarks);
        let (refined, refined_errors) = match &self.refined {
            Some(r) => {
                let (m, e) = self.evaluate_refined(r, source, target, truth, landmarks);
                (Some(m), e)
            }
            None => (None, None),
        };
        let (dense, dense_errors) = match self.dense.as_ref().zip(truth) {
            Some((d, truth)) => {
                let solver = target.solver(self.truth_geodesic);
                let on = crate::eval::DenseTruth {
                    target: &target.mesh,
                    solver: &solver,
                    truth,
                    target_area: target.area,
                    target_diameter: self.target_geodesics.diameter,
                    radius: self.radius(),
                };
                let (m, e) = crate::eval::dense_evaluation(
                    &d.target_of,
                    &source.mesh,
                    &on,
                    &Default::default(),
                    Parallelism::Rayon,
                )
                .expect("the pipeline's dense map has one target on the surface per source vertex");
                (m, Some(e))
            }
            None => (None, None),
        };
        let measures = MatchMeasures {
            dense,
            initial_one_to_one: f(&self.em.initial_one_to_one),
            one_to_one: f(&self.em.one_to_one),
            many_to_one: f(&self.em.many_to_one),
            spectral_baseline: f(&self.spectral_baseline),
            refined,
        };
        Evaluation {
            measures,
            refined_errors,
            dense_errors,
        }
    }

    /// The refined map as mesh vertex pairs (source base vertex → target
    /// vertex), in source-base order.
    pub fn refined_vertex_map(
        &self,
        refined: &crate::refine::RefinedMap,
    ) -> crate::mesh::VertexMap {
        crate::mesh::VertexMap {
            pairs: self
                .source_sample
                .bases
                .iter()
                .copied()
                .zip(refined.target_vertices.iter().copied())
                .collect(),
        }
    }

    /// Measures of a refined (vertex-level) map, as [`Match::measure`] gives
    /// them for base maps; ground-truth fields from target vertices that are
    /// not bases are computed here under the truth solver.
    pub fn measure_refined(
        &self,
        refined: &crate::refine::RefinedMap,
        source: &PreparedMesh,
        target: &PreparedMesh,
        truth: Option<&GroundTruth>,
        landmarks: Option<&Landmarks>,
    ) -> MapMeasures {
        self.evaluate_refined(refined, source, target, truth, landmarks)
            .0
    }

    fn evaluate_refined(
        &self,
        refined: &crate::refine::RefinedMap,
        source: &PreparedMesh,
        target: &PreparedMesh,
        truth: Option<&GroundTruth>,
        landmarks: Option<&Landmarks>,
    ) -> (MapMeasures, Option<Vec<Option<f64>>>) {
        use crate::eval::{vertex_map_evaluation, VertexMapInput, VertexMapTruth};
        let input = VertexMapInput {
            source_sample: &self.source_sample,
            source_geodesics: &self.source_geodesics,
            target_vertices: &refined.target_vertices,
            target_distances: &refined.target_distances,
            radius: self.radius(),
        };
        let solver = target.solver(self.truth_geodesic);
        let vt = truth
            .zip(self.truth_geodesics.as_ref())
            .map(|(truth, truth_geodesics)| VertexMapTruth {
                truth,
                target_bases: &self.target_sample.bases,
                truth_geodesics,
                truth_solver: &solver,
                target_area: target.area,
                landmarks: landmarks.map(|l| (&source.adjacency, l)),
            });
        vertex_map_evaluation(&input, vt.as_ref(), Parallelism::Rayon)
    }
}

#[cfg(test)]
mod tie_break_tests {
    use super::*;
    use crate::hypotheses::{RunnerUp, Verdict};
    use crate::synth::{creature, Pose};

    fn small_dense() -> crate::dense::DenseOptions {
        crate::dense::DenseOptions {
            k_final: 40,
            samples: 600,
            ..Default::default()
        }
    }

    /// Mean target distance (mesh units) of the dense map from the
    /// identity, the creature's ground truth, over every 11th vertex.
    fn dense_error(d: &crate::dense::DenseMap, t: &PreparedMesh) -> f64 {
        let vs: Vec<usize> = (0..d.target_of.len()).step_by(11).collect();
        vs.iter()
            .map(|&v| {
                let (a, b) = (t.mesh.positions[v], t.mesh.positions[d.target_of[v].idx()]);
                let e = crate::geometry::sub(a, b);
                crate::geometry::dot(e, e).sqrt()
            })
            .sum::<f64>()
            / vs.len() as f64
    }

    /// The overturn path: creature pose 1 → pose 4, with the record made to
    /// say that a wrong hypothesis (one whose map lies far from the true
    /// one) was the ambiguous choice and the true map its runner-up. The
    /// tie-break must hand back the true hypothesis's maps, record that it
    /// overturned the choice, and make `chosen` index the true hypothesis.
    /// Fails if the rule keeps the sparse choice or compares the wrong way.
    #[test]
    fn an_ambiguous_wrong_choice_is_overturned_by_the_true_runner_up() {
        let ps = PreparedMesh::new(creature(&Pose::numbered(1)), Parallelism::Rayon);
        let pt = PreparedMesh::new(creature(&Pose::numbered(4)), Parallelism::Rayon);
        let opts = MatchOptions {
            dense: Some(small_dense()),
            dense_tie_break: DenseTieBreak::Off,
            ..Default::default()
        };
        let m = match_meshes(&ps, &pt, &opts, Parallelism::Rayon, &mut |_| {}).unwrap();
        let truth = m.confidence.chosen;
        let right_error = dense_error(m.dense.as_ref().unwrap(), &pt);
        let r = m.radius();
        // the farthest hypothesis from the true one plays the wrong choice
        let (wrong, far) = (0..m.hypotheses.len())
            .map(|i| {
                let d = crate::hypotheses::map_distance(
                    &m.target_geodesics,
                    &m.hypotheses[i].em.many_to_one,
                    &m.hypotheses[truth].em.many_to_one,
                );
                (i, d / r)
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        assert!(far > 2.0, "no hypothesis far from the true one ({far} r)");
        let mut confidence = m.confidence.clone();
        let h = &m.hypotheses;
        confidence.chosen = wrong;
        confidence.chosen_start = h[wrong].start;
        confidence.D_iso_r = h[wrong].D_iso / r;
        confidence.handedness = h[wrong].handedness;
        confidence.verdict = Verdict::Ambiguous;
        confidence.base_margins_r = crate::hypotheses::margins_of(
            &m.source_geodesics,
            &m.target_geodesics,
            r,
            &h[wrong].em.many_to_one,
            Parallelism::Rayon,
        );
        confidence.runner_up = Some(RunnerUp {
            index: truth,
            start: h[truth].start,
            D_iso_r: h[truth].D_iso / r,
            handedness: h[truth].handedness,
            distance_r: far,
        });
        let mut multi = MultiStart {
            hypotheses: m.hypotheses.clone(),
            confidence,
            orientation: m.orientation.clone(),
            refined_by_judge: None,
            judge_ms: 0.0,
        };
        let spectra = crate::dense::spectra(
            &ps.mesh,
            &pt.mesh,
            opts.dense.as_ref().unwrap(),
            Parallelism::Rayon,
        )
        .unwrap();
        let tie = TieInput {
            source: &ps,
            target: &pt,
            source_sample: &m.source_sample,
            target_sample: &m.target_sample,
            source_geodesics: &m.source_geodesics,
            target_geodesics: &m.target_geodesics,
            dense: opts.dense.as_ref().unwrap(),
            spectra: &spectra,
        };
        let wrong_em = h[wrong].em.clone();
        let wrong_dense = dense_from(&tie, &wrong_em, Parallelism::Rayon).unwrap();
        assert!(
            dense_error(&wrong_dense, &pt) > 2.0 * right_error,
            "the wrong hypothesis's dense map is not clearly wrong"
        );
        let tie_opts = MatchOptions {
            dense_tie_break: DenseTieBreak::Ambiguous,
            ..opts.clone()
        };
        let (em, dense, flipped) = dense_tie_break(
            &tie,
            &mut multi,
            wrong_em,
            wrong_dense,
            &tie_opts,
            Parallelism::Rayon,
        )
        .unwrap();
        let d = multi
            .confidence
            .dense_decision
            .as_ref()
            .expect("a decision");
        assert!(d.overturned, "kept the wrong choice: {d:?}");
        assert_eq!(d.winner, truth);
        assert_eq!(multi.confidence.chosen, truth);
        assert_eq!(multi.confidence.runner_up.as_ref().unwrap().index, wrong);
        // the reason names the roles after the swap (a review found it
        // saying "decided for the runner-up" when the runner-up was the loser)
        let said = format!("#{wrong} (now the runner-up) was overturned for #{truth}");
        assert!(
            multi.confidence.reason.contains(&said),
            "reason: {}",
            multi.confidence.reason
        );
        assert_eq!(flipped, Some(h[truth].start));
        assert_eq!(em, h[truth].em);
        assert_eq!(
            multi.confidence.base_margins_r, m.confidence.base_margins_r,
            "the per-base margins are not the new choice's"
        );
        assert!(dense_error(&dense, &pt) <= right_error * 1.0001);
    }

    /// A confident choice runs no second dense map under the default.
    #[test]
    fn a_confident_choice_is_left_alone() {
        let ps = PreparedMesh::new(creature(&Pose::numbered(1)), Parallelism::Rayon);
        let pt = PreparedMesh::new(creature(&Pose::numbered(4)), Parallelism::Rayon);
        let opts = MatchOptions {
            dense: Some(small_dense()),
            ..Default::default()
        };
        let m = match_meshes(&ps, &pt, &opts, Parallelism::Rayon, &mut |_| {}).unwrap();
        assert_eq!(m.confidence.verdict, Verdict::Confident);
        assert_eq!(m.confidence.dense_decision, None);
        assert_eq!(m.timings.dense_tie_break, 0.0);
        // forced, the tie-break runs, and its time is part of the dense stage's
        let forced = MatchOptions {
            dense_tie_break: DenseTieBreak::Always,
            ..opts
        };
        let m = match_meshes(&ps, &pt, &forced, Parallelism::Rayon, &mut |_| {}).unwrap();
        assert!(m.confidence.dense_decision.is_some());
        let t = &m.timings;
        assert!(
            t.dense_tie_break > 0.0 && t.dense_tie_break < t.dense,
            "{} of {}",
            t.dense_tie_break,
            t.dense
        );
    }
}

#[cfg(test)]
mod memory_tests {
    use super::*;
    use crate::synth::{creature, Pose};

    /// The estimate `match_meshes` reports is the one it refuses by: the
    /// last reported estimate is for the bases the match used, a limit of
    /// exactly the largest reported bytes runs and one byte less is refused
    /// (exit code 5's error, naming the same bases).
    #[test]
    fn the_reported_estimate_is_the_refusal_threshold() {
        let p = PreparedMesh::new(creature(&Pose::numbered(1)), Parallelism::Rayon);
        let mut seen = Vec::new();
        let m = match_meshes(
            &p,
            &p,
            &MatchOptions::default(),
            Parallelism::Rayon,
            &mut |s| {
                if let Stage::Memory(e) = s {
                    seen.push(e);
                }
            },
        )
        .unwrap();
        let e = *seen.last().expect("an estimate was reported");
        let nv = p.mesh.n_vertices();
        assert_eq!(
            e,
            memory_estimate(
                m.source_sample.len(),
                m.target_sample.len(),
                (nv, nv),
                &MatchOptions::default()
            )
        );
        assert!(e.refinement > 0 && e.target_fields > 0 && e.dense == 0);
        // a diameter round may resample: the largest estimate is the threshold
        let e = *seen.iter().max_by_key(|e| e.bytes()).unwrap();
        let with_limit = |limit| MatchOptions {
            memory_limit: Some(limit),
            ..Default::default()
        };
        let run = |opts: &MatchOptions| match_meshes(&p, &p, opts, Parallelism::Rayon, &mut |_| {});
        assert!(run(&with_limit(e.bytes())).is_ok());
        match run(&with_limit(e.bytes() - 1)) {
            Err(MatchError::ResourceLimit {
                needed_mib,
                source_bases,
                target_bases,
                ..
            }) => {
                assert_eq!((needed_mib, source_bases), (e.mib(), e.source_bases));
                assert_eq!(target_bases, e.target_bases);
            }
            other => panic!("expected a refusal, got {:?}", other.map(|_| ())),
        }
    }

    /// Each option adds its own part: no refinement, no refinement table;
    /// kept fields twice with refinement and ground truth; dense bases.
    #[test]
    fn each_option_adds_its_part() {
        let base = MatchOptions::default();
        let e = memory_estimate(100, 120, (5000, 6000), &base);
        assert_eq!(e.matrices, 8 * (100 * 100 + 120 * 120));
        assert_eq!(
            e.em,
            EM_MATRICES_PER_START * em_starts_in_flight() * 100 * 120 * 8
        );
        assert_eq!(e.target_fields, 120 * 6000 * 4);
        assert_eq!(e.refinement, 2 * 100 * 6000 * 8);
        assert_eq!(e.meshes, 11000 * MESH_BYTES_PER_VERTEX);
        let kept = MatchOptions {
            keep_target_fields: true,
            ..base.clone()
        };
        assert_eq!(
            memory_estimate(100, 120, (5000, 6000), &kept).target_fields,
            2 * e.target_fields
        );
        let plain = MatchOptions {
            refine: None,
            ..base.clone()
        };
        let p = memory_estimate(100, 120, (5000, 6000), &plain);
        assert_eq!((p.refinement, p.target_fields, p.meshes), (0, 0, e.meshes));
        let dense = MatchOptions {
            dense: Some(Default::default()),
            ..base
        };
        assert!(memory_estimate(100, 120, (5000, 6000), &dense).dense > 0);
        // saturates instead of overflowing
        assert_eq!(
            memory_estimate(usize::MAX, 2, (1, 1), &plain).bytes(),
            usize::MAX
        );
    }

    /// EM's matrices are counted, for every start in flight, but not beside
    /// the refinement's fields and the dense map's bases, which are made
    /// after EM's runs have dropped them: without refinement at 3000 bases
    /// EM's part is most of the estimate (it was left out, and the printed
    /// figure was under half the measured peak).
    #[test]
    fn em_is_counted_per_start_in_flight_and_not_beside_the_refinement() {
        let nv = (52_565, 52_565);
        let plain = MatchOptions {
            refine: None,
            ..MatchOptions::default()
        };
        let e = memory_estimate(3000, 3300, nv, &plain);
        let em = EM_MATRICES_PER_START * em_starts_in_flight() * 3000 * 3300 * 8;
        assert_eq!(e.em, em);
        assert_eq!(
            e.bytes(),
            e.meshes + e.matrices + e.target_fields + em,
            "{e:?}"
        );
        let refined = memory_estimate(3000, 3300, nv, &MatchOptions::default());
        assert!(refined.refinement > refined.em, "{refined:?}");
        assert_eq!(
            refined.bytes(),
            refined.meshes + refined.matrices + refined.target_fields + refined.refinement,
            "{refined:?}"
        );
        // small N: EM's part is the larger when there is no refinement
        let small = memory_estimate(100, 120, (5000, 6000), &plain);
        assert!(small.bytes() >= small.matrices + small.em, "{small:?}");
    }

    /// The fields a sampling round holds for the next (per mesh one per
    /// base, at most `REUSE_BYTES`) are counted in their own phase, before
    /// EM: without refinement at a few hundred bases on a 52K mesh they are
    /// the largest part (the printed estimate was a third of the peak).
    #[test]
    fn the_sampling_rounds_held_fields_are_a_phase_of_their_own() {
        use crate::geodesic::REUSE_BYTES;
        let nv = (52_565, 52_565);
        let plain = MatchOptions {
            refine: None,
            ..MatchOptions::default()
        };
        let e = memory_estimate(300, 353, nv, &plain);
        assert_eq!(e.sampling, 2 * REUSE_BYTES, "{e:?}");
        assert!(e.sampling > e.em, "{e:?}");
        assert_eq!(
            e.bytes(),
            e.meshes + e.matrices + e.target_fields + e.sampling,
            "{e:?}"
        );
        // below the cap: one f64 field per base on each mesh
        let small = memory_estimate(100, 120, (5000, 6000), &plain);
        assert_eq!(small.sampling, 8 * (100 * 5000 + 120 * 6000));
        // fast marching holds none
        let fmm = MatchOptions {
            geodesic: Method::FastMarching,
            ..plain
        };
        assert_eq!(memory_estimate(300, 353, nv, &fmm).sampling, 0);
        // with refinement its fields are the largest phase at 1000 bases
        let refined = memory_estimate(1000, 1150, nv, &MatchOptions::default());
        assert!(refined.refinement > refined.sampling, "{refined:?}");
    }
}

#[cfg(test)]
mod side_by_side_tests {
    use super::*;
    use crate::synth::{creature, Pose};

    /// Source/target pairs: two creature poses as prepared, the same with
    /// two-sweep estimates lowered so that both meshes take a diameter
    /// round, and TOSCA dog0 → dog3 (its source takes one).
    fn pairs() -> Vec<(String, PreparedMesh, PreparedMesh)> {
        let prep = |m| PreparedMesh::new(m, Parallelism::Rayon);
        let (a, b) = (
            prep(creature(&Pose::numbered(1))),
            prep(creature(&Pose::numbered(4))),
        );
        let (mut a2, mut b2) = (a.clone(), b.clone());
        a2.diameter_estimate *= 0.85;
        b2.diameter_estimate *= 0.9;
        let mut out = vec![
            ("creature 1 → 4".to_string(), a, b),
            ("creature, short estimates".to_string(), a2, b2),
        ];
        let dir = std::env::var_os("ISOCORR_DATA")
            .map(std::path::PathBuf::from)
            .unwrap_or_else(|| {
                std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data")
            });
        let (s, t) = (dir.join("tosca/dog0.off"), dir.join("tosca/dog3.off"));
        if !(s.is_file() && t.is_file()) {
            eprintln!(
                "SKIPPED: real data {} not found (set ISOCORR_DATA)",
                s.display()
            );
            return out;
        }
        let read = |p: &std::path::Path| {
            crate::mesh::io::read_mesh(p, &Default::default())
                .unwrap()
                .mesh
        };
        out.push(("dog0 → dog3".to_string(), prep(read(&s)), prep(read(&t))));
        out
    }

    /// What a run of `sample_and_measure_both` shows: the estimates it
    /// reported, in order, and its result (the error's text when refused).
    type Seen = (Vec<MemoryEstimate>, Result<BothSides, String>);

    fn run(s: &PreparedMesh, t: &PreparedMesh, opts: &MatchOptions, par: Parallelism) -> Seen {
        let mut seen = Vec::new();
        let r = sample_and_measure_both(s, t, opts, par, &mut |st| {
            if let Stage::Memory(e) = st {
                seen.push(e);
            }
        })
        .map_err(|e| format!("{e:?}"));
        (seen, r)
    }

    fn assert_same_side(case: &str, a: &SampledMesh, b: &SampledMesh) {
        assert_eq!(a.sample, b.sample, "{case}");
        assert_eq!(a.rounds, b.rounds, "{case}");
        assert_eq!(
            a.diameter_estimate.to_bits(),
            b.diameter_estimate.to_bits(),
            "{case}"
        );
        let (g, h) = (&a.geodesics, &b.geodesics);
        assert_eq!(g.diameter.to_bits(), h.diameter.to_bits(), "{case}");
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&g.normalised), bits(&h.normalised), "{case}");
        assert_eq!(g.fields, h.fields, "{case}");
    }

    fn assert_same(case: &str, a: &Seen, b: &Seen) {
        assert_eq!(a.0, b.0, "{case}: reported estimates");
        match (&a.1, &b.1) {
            (Ok(x), Ok(y)) => {
                assert_same_side(&format!("{case}, source"), &x.source_side, &y.source_side);
                assert_same_side(&format!("{case}, target"), &x.target_side, &y.target_side);
            }
            (Err(x), Err(y)) => assert_eq!(x, y, "{case}"),
            _ => panic!(
                "{case}: {:?} against {:?}",
                a.1.as_ref().map(|_| ()),
                b.1.as_ref().map(|_| ())
            ),
        }
    }

    /// The two meshes measured side by side (under rayon, each on one
    /// thread) give what one after the other gives (`Sequential`): the same
    /// samples, rounds and geodesics bit for bit, the same estimates
    /// reported in the same order, and under memory limits around each
    /// threshold (the source's own, the target's part alone, the whole
    /// estimate) the same refusal; on 1, 2 and 3 threads.
    #[test]
    fn side_by_side_equals_one_after_the_other() {
        let mut rounds_seen = [false; 2];
        for (name, s, t) in pairs() {
            let opts = MatchOptions::default();
            // the thresholds: the source's first round alone, the target's
            // part alone (neither has EM's part), the largest estimate
            // reported (EM's part counts the pool's threads: per pool)
            let ns1 = crate::sampling::Sample::new(
                &s.adjacency,
                &s.curvature,
                &s.referenced,
                s.diameter_estimate,
                opts.spacing,
            )
            .unwrap()
            .len();
            let nv = (s.mesh.n_vertices(), t.mesh.n_vertices());
            for threads in [1, 2, 3] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let want = pool.install(|| run(&s, &t, &opts, Parallelism::Sequential));
                let m = want.1.as_ref().expect("runs without a limit");
                for (k, side) in [&m.source_side, &m.target_side].into_iter().enumerate() {
                    rounds_seen[k] |= side.rounds > 1;
                }
                let own = memory_estimate(ns1, 0, (0, 0), &opts).bytes();
                let part = memory_estimate(0, m.target_side.sample.len(), nv, &opts).bytes();
                let whole = want.0.iter().map(|e| e.bytes()).max().unwrap();
                assert!(own < part && part < whole, "{name}: {own} {part} {whole}");
                let limits = [
                    None,
                    Some(0),
                    Some(own),
                    Some(part - 1),
                    Some(part),
                    Some(whole - 1),
                    Some(whole),
                ];
                for limit in limits {
                    let opts = MatchOptions {
                        memory_limit: limit,
                        ..Default::default()
                    };
                    let want = pool.install(|| run(&s, &t, &opts, Parallelism::Sequential));
                    let got = pool.install(|| run(&s, &t, &opts, Parallelism::Rayon));
                    assert_same(
                        &format!("{name}, {threads} threads, limit {limit:?}"),
                        &got,
                        &want,
                    );
                }
            }
        }
        assert!(
            rounds_seen[0] && rounds_seen[1],
            "no diameter round on a side"
        );
    }
}
