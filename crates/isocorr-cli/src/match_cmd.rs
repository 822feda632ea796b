//! `isocorr match` and `isocorr demo`: run the pipeline, write RESULT.json
//! (and the CSV map), print a one-screen summary.

use crate::commands::{check_outputs, print_stdout, read, warn, write_json, LoadArgs, SpacingArgs};
use crate::result_file::ResultFile;
use crate::{CliError, CliResult, Failure};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use isocorr::em::EmOptions;
use isocorr::eval::{read_vertex_pairs, GroundTruth, Landmarks, MapMeasures};
use isocorr::geodesic::Method;
use isocorr::mesh::io::{write_atomic, write_mesh};
use isocorr::mesh::{BaseMap, LoadOptions, MeshWarning, TriMesh, VertexMap};
use isocorr::pipeline::{
    match_meshes, Match, MatchError, MatchMeasures, MatchOptions, PreparedMesh, Stage,
};
use isocorr::spectral::{SpectralError, SpectralOptions, MAX_DIMS};
use isocorr::Parallelism;
use serde_json::json;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options shared by `match` and `demo`.
#[derive(Args, Debug, Clone)]
pub struct MethodArgs {
    #[command(flatten)]
    pub(crate) spacing: SpacingArgs,
    /// Spectral embedding dimension M, at most 20 (2^M sign patterns are tried).
    #[arg(long, default_value_t = 6)]
    pub(crate) dims: usize,
    /// Most EM iterations after the spectral start.
    #[arg(long, default_value_t = 20)]
    pub(crate) max_iters: usize,
    /// Accept mirror-image (orientation-reversing) maps: choose among the
    /// EM hypotheses by D_iso alone. By default orientation-preserving maps
    /// come first, so that left stays left.
    #[arg(long)]
    pub(crate) allow_reflection: bool,
    /// EM starts from sign patterns of the spectral alignment, best-ranked
    /// first (at most 2^dims; exchanges of close eigenvectors come on top).
    /// 1 is the paper's single start.
    #[arg(long, default_value_t = 64)]
    pub(crate) starts: usize,
    /// Geodesics of the method itself: `dijkstra` (edge graph, the paper)
    /// or `fmm` (fast marching: closer to surface geodesics, slower).
    #[arg(long, default_value = "dijkstra", value_parser = parse_method)]
    pub(crate) geodesics: Method,
    /// Geodesics of the ground-truth measures (D_grd, Princeton error, flip
    /// check): `fmm` (default, as published curves use) or `dijkstra`.
    #[arg(long, default_value = "fmm", value_parser = parse_method)]
    pub(crate) truth_geodesics: Method,
    /// Skip the vertex-level refinement after EM: the result is then the
    /// paper's many-to-one map between bases.
    #[arg(long)]
    pub(crate) no_refine: bool,
    /// No progress display.
    #[arg(long, short)]
    pub(crate) quiet: bool,
    /// Refuse runs needing more memory than this many MiB for distance
    /// fields and base matrices (exit code 5).
    #[arg(long, default_value_t = 16384)]
    pub(crate) memory_limit_mib: usize,
}

#[derive(Args, Debug)]
pub struct MatchArgs {
    /// Source mesh (.off, .obj, .ply).
    source: PathBuf,
    /// Target mesh (.off, .obj, .ply).
    target: PathBuf,
    /// Output JSON with the maps and measures.
    #[arg(long)]
    out: PathBuf,
    /// Ground truth: `identity` (same vertex order) or a file of
    /// `source_vertex target_vertex` lines (0-based).
    #[arg(long)]
    ground_truth: Option<String>,
    /// Also write the result map (see `result_map` in the JSON) as
    /// `source_vertex,target_vertex` lines.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Also compute the dense map (every source vertex → a target vertex:
    /// Laplace–Beltrami eigenpairs and ZoomOut seeded by the refined map)
    /// and write it here as `source_vertex,target_vertex` lines, one per
    /// source vertex in source order (also `maps.dense` in the JSON).
    #[arg(long)]
    dense: Option<PathBuf>,
    /// Also draw the many-to-one map as a PNG (like `isocorr render`).
    #[arg(long)]
    png: Option<PathBuf>,
    /// Also write the interactive 3D page (like `isocorr render --html`).
    #[arg(long)]
    html: Option<PathBuf>,
    /// Source landmarks (`.pid`: a 0-based vertex id first on each line), for the flip check.
    #[arg(long, requires = "symmetry", requires = "ground_truth")]
    landmarks: Option<PathBuf>,
    /// Their left/right symmetry (`.sym.info`: `i j` lines swap landmarks i and j).
    #[arg(long, requires = "landmarks")]
    symmetry: Option<PathBuf>,
    /// Refine this map (`source_vertex target_vertex` lines, as for
    /// --ground-truth; e.g. another tool's output): carried to the bases, it
    /// is one more EM start competing with the others; the result says
    /// whether it won (`confidence.init_won`).
    #[arg(long)]
    init: Option<PathBuf>,
    /// Landmark pairs to hold fixed (`source_vertex target_vertex` lines,
    /// e.g. nose, hands, feet): carried to the nearest bases, never moved
    /// by EM; hypotheses that contradict them are discarded. Anchors
    /// overrule handedness: with them, a low-handedness (e.g. mirror-image)
    /// map is not called ambiguous, since the anchors chose it.
    #[arg(long)]
    anchors: Option<PathBuf>,
    #[command(flatten)]
    method: MethodArgs,
    #[command(flatten)]
    load: LoadArgs,
}

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "isocorr-demo")]
    out: PathBuf,
    /// Source pose of the built-in creature.
    #[arg(long, default_value_t = 1)]
    source_pose: u32,
    /// Target pose of the built-in creature.
    #[arg(long, default_value_t = 4)]
    target_pose: u32,
    #[command(flatten)]
    method: MethodArgs,
}

fn parse_method(s: &str) -> Result<Method, String> {
    s.parse::<Method>().map_err(|e| e.to_string())
}

impl MethodArgs {
    pub(crate) fn options(&self, keep_target_fields: bool) -> CliResult<MatchOptions> {
        if self.dims == 0 || self.dims > MAX_DIMS {
            return Err(CliError::new(
                Failure::BadOptions,
                anyhow::anyhow!(
                    "--dims must be between 1 and {MAX_DIMS} (2^dims sign patterns are tried), got {}",
                    self.dims
                ),
            ));
        }
        if self.starts == 0 {
            return Err(CliError::new(
                Failure::BadOptions,
                anyhow::anyhow!("--starts must be at least 1 (1 is the paper's single start)"),
            ));
        }
        Ok(MatchOptions {
            spacing: self.spacing.validated()?,
            hypotheses: isocorr::hypotheses::HypothesisOptions {
                sign_patterns: self.starts,
                // the paper's single start means no exchange starts either
                exchange_patterns: if self.starts == 1 { 0 } else { 8 },
                allow_reflection: self.allow_reflection,
                ..Default::default()
            },
            spectral: SpectralOptions {
                dims: self.dims,
                ..Default::default()
            },
            em: EmOptions {
                max_iters: self.max_iters,
                ..Default::default()
            },
            geodesic: self.geodesics,
            truth_geodesic: self.truth_geodesics,
            keep_target_fields,
            memory_limit: Some(self.memory_limit_mib << 20),
            refine: (!self.no_refine).then(Default::default),
            dense: None,
            dense_tie_break: Default::default(),
        })
    }
}

/// The exit code of a failed match. Written out per kind, with no
/// catch-all, so that a new kind of failure needs a decision here.
pub(crate) fn failure_of(e: &MatchError) -> Failure {
    use isocorr::assign::AssignError;
    use isocorr::sampling::SamplingError;
    match e {
        // the options asked for what these meshes cannot give
        MatchError::Sampling { source, .. } => match source {
            SamplingError::BadRadius(_)
            | SamplingError::TooManyBases { .. }
            | SamplingError::TooFewBases(_) => Failure::BadOptions,
        },
        MatchError::Spectral { source, .. } => match source {
            SpectralError::TooFewBases { .. } | SpectralError::BadDims(_) => Failure::BadOptions,
            // valid input should always decompose: a bug
            SpectralError::NoConvergence => Failure::Internal,
        },
        // costs come from finite geodesics: a NaN is a bug
        MatchError::Assign(AssignError::NonFinite { .. }) => Failure::Internal,
        MatchError::ResourceLimit { .. } => Failure::ResourceLimit,
        // the user's init map or anchors do not fit these meshes' bases
        MatchError::Steering { .. } => Failure::BadInput,
        MatchError::Dense(d) => match d {
            isocorr::dense::DenseError::EmptyMesh { .. } => Failure::BadInput,
            isocorr::dense::DenseError::TooFewSeeds { .. }
            | isocorr::dense::DenseError::Options(_) => Failure::BadOptions,
            // seeds come from the pipeline and factorisations of valid
            // meshes succeed: a bug
            isocorr::dense::DenseError::SeedOutOfRange { .. }
            | isocorr::dense::DenseError::Eigen { .. } => Failure::Internal,
        },
    }
}

/// One mesh to match: its file (or built-in name), the mesh, the warnings
/// its loading gave.
pub struct Input<'a> {
    pub path: &'a Path,
    pub mesh: TriMesh,
    pub warnings: Vec<MeshWarning>,
}

/// A mesh as the run saw it.
struct Side<'a> {
    /// Its file.
    path: &'a Path,
    /// The mesh, prepared.
    prepared: PreparedMesh,
    /// Its loading warnings, as text.
    warnings: Vec<String>,
}

fn pairs_json(map: &VertexMap) -> serde_json::Value {
    json!(map
        .pairs
        .iter()
        .map(|(s, t)| [s.0, t.0])
        .collect::<Vec<_>>())
}

/// Per pair of a map, in the map's order: `d_iso` (normalised) and, with
/// ground truth, `d_grd` (normalised by the target diameter; null where
/// unknown). The pictures draw the worst of them.
fn pair_errors_json(m: &Match, map: &BaseMap, truth: Option<&GroundTruth>) -> serde_json::Value {
    let pairs = isocorr::eval::index_pairs(map);
    let d_iso = isocorr::eval::pair_distortions(&m.source_geodesics, &m.target_geodesics, &pairs);
    let d_grd: Option<Vec<Option<f64>>> = truth.zip(m.truth_geodesics.as_ref()).map(|(t, g)| {
        isocorr::eval::pair_errors(map, &m.source_sample, g, t)
            .into_iter()
            .map(|e| e.map(|e| e / g.diameter))
            .collect()
    });
    json!({ "d_iso": d_iso, "d_grd": d_grd })
}

/// The map a match gives as its answer (a key of `maps`): the chosen
/// hypothesis's many-to-one map refined to mesh vertices, or that
/// many-to-one map itself when refinement was skipped (`--no-refine`).
pub fn result_map(m: &Match) -> &'static str {
    if m.refined.is_some() {
        "refined"
    } else {
        "many_to_one"
    }
}

/// The result map as mesh vertex pairs (see [`result_map`]).
pub fn result_vertex_map(m: &Match) -> VertexMap {
    match &m.refined {
        Some(r) => m.refined_vertex_map(r),
        None => m.vertex_map(&m.em.many_to_one),
    }
}

/// Refined points that are not target bases.
fn off_bases(m: &Match, r: &isocorr::refine::RefinedMap) -> usize {
    let bases: std::collections::BTreeSet<_> = m.target_sample.bases.iter().collect();
    r.target_vertices
        .iter()
        .filter(|v| !bases.contains(v))
        .count()
}

/// The dense map as vertex pairs, one per source vertex in source order.
fn dense_vertex_map(d: &isocorr::dense::DenseMap) -> VertexMap {
    VertexMap {
        pairs: d
            .target_of
            .iter()
            .enumerate()
            .map(|(s, &t)| (isocorr::mesh::VertexId(s as u32), t))
            .collect(),
    }
}

/// `pair_errors` of the refined map: d_iso per source base and, with
/// ground truth, the error normalised by the target diameter (null where
/// unknown), as its measures computed it.
fn refined_pair_errors_json(
    m: &Match,
    r: &isocorr::refine::RefinedMap,
    errors: Option<&[Option<f64>]>,
) -> serde_json::Value {
    let d_iso = isocorr::refine::map_pair_distortions(&m.source_geodesics, &r.target_distances);
    let d_grd: Option<Vec<Option<f64>>> = errors
        .zip(m.truth_geodesics.as_ref())
        .map(|(e, g)| e.iter().map(|e| e.map(|e| e / g.diameter)).collect());
    json!({ "d_iso": d_iso, "d_grd": d_grd })
}

/// One line per EM hypothesis, in start order.
fn hypotheses_json(m: &Match) -> serde_json::Value {
    let r = m.radius();
    json!(m
        .hypotheses
        .iter()
        .map(|h| json!({
            "start": h.start,
            "sign_cost": h.sign_cost,
            "D_iso_r": h.D_iso / r,
            "handedness": h.handedness,
            "anchor_conflicts": h.anchor_conflicts,
            "iterations": h.em.iterations.len(),
        }))
        .collect::<Vec<_>>())
}

fn side_json(
    side: &Side,
    sample: &isocorr::sampling::Sample,
    diameter: f64,
    diameter_estimate: f64,
    sampling_rounds: usize,
) -> serde_json::Value {
    json!({
        "path": side.path.display().to_string(),
        "vertices": side.prepared.mesh.n_vertices(),
        "faces": side.prepared.mesh.n_faces(),
        "surface_area": side.prepared.area,
        "diameter": diameter,
        // one diameter for r and for every normalised distance; when the
        // bases' fields saw farther than the two-sweep estimate, the mesh
        // was sampled again at the refined diameter (sampling_rounds > 1)
        "diameter_two_sweep": diameter_estimate,
        "sampling_rounds": sampling_rounds,
        "warnings": side.warnings,
        "bases": sample.bases,
        // W(s) minus s itself, as mesh vertex ids, per base
        "neighbours": sample
            .neighbourhoods
            .iter()
            .enumerate()
            .map(|(b, w)| w.iter().filter(|x| x.idx() != b).map(|&x| sample.vertex(x).0).collect::<Vec<u32>>())
            .collect::<Vec<_>>(),
    })
}

pub struct Timing {
    /// Reading and validating both meshes (in parallel), in ms.
    pub load: f64,
    /// When the pair started.
    pub total: Instant,
}

/// Run one pair and build its RESULT.json value.
#[allow(clippy::too_many_arguments)]
pub fn run_match(
    source: Input,
    target: Input,
    load: &LoadOptions,
    truth: Option<GroundTruth>,
    truth_label: &str,
    landmarks: Option<&Landmarks>,
    opts: &MatchOptions,
    quiet: bool,
    timing: Timing,
) -> CliResult<(serde_json::Value, Match, MatchMeasures)> {
    // adjacency, curvature and diameter estimate of both meshes, in parallel
    let t_prep = Instant::now();
    let texts = |w: &[MeshWarning]| w.iter().map(|w| w.to_string()).collect::<Vec<_>>();
    let (sw, tw) = (texts(&source.warnings), texts(&target.warnings));
    // faces the loader reversed (`commands::orient`), before the pipeline
    // saw the mesh: the pipeline's own orientation record starts after it
    let reoriented = |w: &[MeshWarning]| {
        w.iter()
            .map(|w| match w {
                MeshWarning::FacesReoriented { count, .. } => *count,
                _ => 0,
            })
            .sum::<usize>()
    };
    let reoriented_on_load = [reoriented(&source.warnings), reoriented(&target.warnings)];
    let (ps, pt) = rayon::join(
        || PreparedMesh::new(source.mesh, isocorr::Parallelism::Rayon),
        || PreparedMesh::new(target.mesh, isocorr::Parallelism::Rayon),
    );
    let prepare_ms = t_prep.elapsed().as_secs_f64() * 1e3;
    let source = Side {
        path: source.path,
        prepared: ps,
        warnings: sw,
    };
    let target = Side {
        path: target.path,
        prepared: pt,
        warnings: tw,
    };
    let bar = if quiet || !std::io::stderr().is_terminal() {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new_spinner();
        b.set_style(
            ProgressStyle::with_template("{spinner} {elapsed_precise} {msg}")
                .expect("valid template"),
        );
        b.enable_steady_tick(std::time::Duration::from_millis(100));
        b
    };
    let result = match_meshes(
        &source.prepared,
        &target.prepared,
        opts,
        Parallelism::Rayon,
        &mut |stage: Stage| bar.set_message(stage.name()),
    );
    bar.finish_and_clear();
    let m = result.map_err(|e| {
        CliError::new(
            failure_of(&e),
            anyhow::anyhow!(
                "{e} (source {}, target {})",
                source.path.display(),
                target.path.display()
            ),
        )
    })?;
    // the meshes' own warnings first, each naming its file
    let mut warnings: Vec<String> = [&source, &target]
        .iter()
        .flat_map(|side| {
            side.warnings
                .iter()
                .map(move |w| format!("{}: {w}", side.path.display()))
        })
        .collect();
    let (ns, nt) = (m.source_sample.len(), m.target_sample.len());
    let gap = ns.abs_diff(nt) as f64 / ns.max(nt) as f64;
    if gap > 0.25 {
        warnings.push(format!(
            "source and target bases differ by {:.0} % ({ns} vs {nt} at the same r): the shapes may be far from isometric, or differently scaled in a way the diameter does not absorb",
            100.0 * gap
        ));
    }
    let t_measures = Instant::now();
    let isocorr::pipeline::Evaluation {
        measures,
        refined_errors,
        dense_errors,
    } = m.evaluate(
        &source.prepared,
        &target.prepared,
        truth.as_ref(),
        landmarks,
    );
    let measures_ms = t_measures.elapsed().as_secs_f64() * 1e3;
    if let Some(w) = truth
        .as_ref()
        .and_then(|t| crate::truth::coverage_warning(t, &source.prepared.mesh, &measures))
    {
        eprintln!("isocorr: warning: {truth_label}: {w}");
        warnings.push(w);
    }
    let vmap = |b: &BaseMap| m.vertex_map(b);
    let t = &m.timings;
    let value = json!({
        "isocorr_version": env!("CARGO_PKG_VERSION"),
        "source": side_json(&source, &m.source_sample, m.source_geodesics.diameter, m.diameter_estimates[0], m.sampling_rounds[0]),
        "target": side_json(&target, &m.target_sample, m.target_geodesics.diameter, m.diameter_estimates[1], m.sampling_rounds[1]),
        "radius": m.radius(),
        "ground_truth": truth_label,
        "options": {
            "spacing": opts.spacing,
            // null: skipped (`--no-refine`; no `--dense`)
            "refine": opts.refine,
            "dense": opts.dense,
            // the dense tie-break on ambiguous verdicts (library default)
            "dense_tie_break": opts.dense_tie_break,
            "geodesic": opts.geodesic,
            // the solver of D_grd, the Princeton error and the flip check
            "truth_geodesic": opts.truth_geodesic,
            "spectral": opts.spectral,
            "em": opts.em,
            "hypotheses": opts.hypotheses,
            "largest_component": load.largest_component,
            "threads": rayon::current_num_threads(),
            "memory_limit_bytes": opts.memory_limit,
        },
        "signs": m.signs,
        // the map to use; the others are kept for study
        "result_map": result_map(&m),
        "confidence": m.confidence,
        "hypotheses": hypotheses_json(&m),
        // `faces_reversed_on_load`: what the loader repaired; the rest is the
        // pipeline's check of the mesh it was given (already repaired)
        "orientation": {
            "source": m.orientation[0],
            "target": m.orientation[1],
            "faces_reversed_on_load": { "source": reoriented_on_load[0], "target": reoriented_on_load[1] },
        },
        "maps": {
            "initial_one_to_one": pairs_json(&vmap(&m.em.initial_one_to_one)),
            "one_to_one": pairs_json(&vmap(&m.em.one_to_one)),
            "many_to_one": pairs_json(&vmap(&m.em.many_to_one)),
            "spectral_baseline": pairs_json(&vmap(&m.spectral_baseline)),
            "refined": m.refined.as_ref().map(|r| pairs_json(&m.refined_vertex_map(r))),
            // indexed by source vertex: maps.dense[v] = target vertex of v
            "dense": m.dense.as_ref().map(|d| d.target_of.iter().map(|t| t.0).collect::<Vec<u32>>()),
        },
        "dense": m.dense.as_ref().map(|d| json!({
            "timings_ms": d.timings_ms,
            "seeds_used": d.seeds_used,
            "k_schedule": d.k_schedule,
            "eigen_basis": d.eigen_basis,
        })),
        "measures": measures,
        "pair_errors": {
            "initial_one_to_one": pair_errors_json(&m, &m.em.initial_one_to_one, truth.as_ref()),
            "one_to_one": pair_errors_json(&m, &m.em.one_to_one, truth.as_ref()),
            "many_to_one": pair_errors_json(&m, &m.em.many_to_one, truth.as_ref()),
            "spectral_baseline": pair_errors_json(&m, &m.spectral_baseline, truth.as_ref()),
            "refined": m.refined.as_ref().map(|r| refined_pair_errors_json(&m, r, refined_errors.as_deref())),
            // per source vertex, normalised by the target diameter; null
            // where unknown (or a far vertex beyond the measured sample)
            "dense": dense_errors.map(|e| json!({
                "d_grd": e.iter().map(|x| x.map(|x| x / m.target_geodesics.diameter)).collect::<Vec<_>>(),
            })),
        },
        "refinement": m.refined.as_ref().map(|r| json!({
            // true: the points are the dense map's at the source bases (the
            // rounds and objective_history[0] are of the distortion search
            // they replaced; D_iso_r_history is [start, adopted])
            "adopted": r.adopted,
            "rounds": r.rounds,
            "rounds_run": r.rounds_run,
            "moved": r.moved,
            "off_bases": off_bases(&m, r),
            "D_iso_r_history": r.d_iso_history.iter().map(|d| d / m.radius()).collect::<Vec<_>>(),
            "objective_history": r.objective_history,
            "fields_computed": r.fields_computed,
        })),
        "warnings": warnings,
        "iterations": m.em.iterations,
        "timings_ms": {
            "load": timing.load,
            "prepare": prepare_ms,
            "sampling": t.sampling,
            "geodesics": t.geodesics,
            "spectral": t.spectral,
            "em": t.em,
            "refine": t.refine,
            "dense": t.dense,
            "truth_fields": t.truth_fields,
            // computing the measures (ground-truth fields of the refined
            // points, the dense map's errors): measurement, not method
            "measures": measures_ms,
            "total": timing.total.elapsed().as_secs_f64() * 1e3,
        },
    });
    Ok((value, m, measures))
}

pub fn fmt_measures(name: &str, m: &MapMeasures) -> String {
    let mut s = format!(
        "  {name:<20} {:>5} pairs  D_iso {:.3} r  d_iso† {:.3} r",
        m.pairs, m.D_iso_r, m.d_iso_max_r
    );
    if let Some(g) = &m.ground_truth {
        s += &format!(
            "  D_grd {:.3} r  d_grd† {:.3} r  Princeton {:.4} (≤0.25: {:.0} %) over {} of {} pairs",
            g.D_grd_r,
            g.d_grd_max_r,
            g.princeton_mean,
            100.0 * g.princeton_le_025,
            g.evaluated_pairs,
            m.pairs
        );
    }
    if let Some(f) = &m.flip {
        s += &format!("  {}", if f.flip { "FLIPPED" } else { "not flipped" });
    }
    s + "\n"
}

fn summary(value: &serde_json::Value, m: &Match, measures: &MatchMeasures, out: &Path) -> String {
    let mut s = String::new();
    s += &format!(
        "isocorr match: {} → {}\n",
        value["source"]["path"].as_str().unwrap_or(""),
        value["target"]["path"].as_str().unwrap_or("")
    );
    s += &format!(
        "  bases                {} source, {} target at r = {:.4}\n",
        m.source_sample.len(),
        m.target_sample.len(),
        m.radius()
    );
    let c = &m.confidence;
    let (result_name, result_measures) = match &measures.refined {
        Some(r) => ("the refined many-to-one map", r),
        None => ("the many-to-one map", &measures.many_to_one),
    };
    s += &format!(
        "  RESULT               {result_name} (\"result_map\": \"{}\"): {} — {}\n",
        result_map(m),
        match c.verdict {
            isocorr::hypotheses::Verdict::Confident => "confident",
            isocorr::hypotheses::Verdict::Ambiguous => "AMBIGUOUS",
        },
        c.reason
    );
    s += &fmt_measures(
        if measures.refined.is_some() {
            "result (refined)"
        } else {
            "result (many-to-one)"
        },
        result_measures,
    );
    s += &format!(
        "  hypotheses           {} EM start(s), {} distinct map(s), {} orientation-preserving; chosen #{} (D_iso {:.3} r, handedness {}); {}\n",
        c.hypotheses,
        c.distinct_maps,
        c.orientation_preserving,
        c.chosen,
        c.D_iso_r,
        c.handedness.map_or("n/a".into(), |h| format!("{h:.2}")),
        match &c.runner_up {
            Some(ru) => format!(
                "runner-up #{} D_iso {:.3} r, handedness {}, {:.1} r away",
                ru.index,
                ru.D_iso_r,
                ru.handedness.map_or("n/a".into(), |h| format!("{h:.2}")),
                ru.distance_r
            ),
            None => "no substantially different runner-up".into(),
        }
    );
    if let Some(won) = c.init_won {
        s += &format!(
            "  init map             hypothesis #{}: {}\n",
            c.init_hypothesis.unwrap_or(0),
            if won {
                "chosen (EM from it found the best map)"
            } else {
                "not chosen (another hypothesis ranked better)"
            }
        );
    }
    if c.anchors > 0 {
        s += &format!(
            "  anchors              {} held fixed; {} of {} hypotheses discarded for contradicting them\n",
            c.anchors, c.discarded_by_anchors, c.hypotheses
        );
    }
    let shaky = c.base_margins_r.iter().filter(|&&x| x < 0.1).count();
    s += &format!(
        "  per-base confidence  {shaky} of {} base(s) have an alternative target within 0.1 r of d_iso (base_margins_r in the result)\n",
        c.base_margins_r.len()
    );
    let tried = m.em.iterations.len() - 1;
    let kept =
        m.em.iterations
            .iter()
            .skip(1)
            .filter(|i| i.accepted)
            .count();
    s += &format!(
        "  EM (chosen start)    {tried} iteration(s) after its start, {kept} kept (EM stops when D_iso of the many-to-one map no longer falls)\n"
    );
    if let Some(d) = &m.dense {
        s += &match &measures.dense {
            Some(dm) => format!(
                "  dense map            {} source vertices  Princeton {:.4} (≤0.25: {:.0} %)  D_grd {:.3} r over {} vertices{}\n",
                d.target_of.len(),
                dm.ground_truth.princeton_mean,
                100.0 * dm.ground_truth.princeton_le_025,
                dm.ground_truth.D_grd_r,
                dm.evaluated_vertices,
                if dm.far_exact {
                    String::new()
                } else {
                    format!(
                        " ({} far vertices, their mean estimated from {} sampled)",
                        dm.far_vertices, dm.far_sampled
                    )
                }
            ),
            None => format!(
                "  dense map            {} source vertices (no ground truth to measure it)\n",
                d.target_of.len()
            ),
        };
    }
    if let Some(r) = &m.refined {
        // adopted: the points are the dense map's at the source bases
        let how = if r.adopted {
            ", taken from the dense map".to_string()
        } else {
            format!(" in {} round(s)", r.rounds)
        };
        s += &format!(
            "  refinement           {} of {} point(s) moved ({} now off the target's bases){}; D_iso {:.3} → {:.3} r\n",
            r.moved,
            r.target_vertices.len(),
            off_bases(m, r),
            how,
            r.d_iso_history.first().copied().unwrap_or(0.0) / m.radius(),
            r.d_iso_history.last().copied().unwrap_or(0.0) / m.radius(),
        );
    }
    s += "  other maps (for study):\n";
    s += &fmt_measures("initial one-to-one", &measures.initial_one_to_one);
    s += &fmt_measures("final one-to-one", &measures.one_to_one);
    s += &fmt_measures("final many-to-one", &measures.many_to_one);
    s += &fmt_measures("spectral baseline", &measures.spectral_baseline);
    let t = &value["timings_ms"];
    s += &format!(
        "  time                 {:.0} ms (load {:.0}, prepare {:.0}, sampling {:.0}, geodesics {:.0}, spectral {:.0}, EM {:.0} for all starts, refine {:.0}{}{})\n",
        t["total"].as_f64().unwrap_or(0.0),
        t["load"].as_f64().unwrap_or(0.0),
        t["prepare"].as_f64().unwrap_or(0.0),
        t["sampling"].as_f64().unwrap_or(0.0),
        t["geodesics"].as_f64().unwrap_or(0.0),
        t["spectral"].as_f64().unwrap_or(0.0),
        t["em"].as_f64().unwrap_or(0.0),
        t["refine"].as_f64().unwrap_or(0.0),
        match (&m.dense, t["dense"].as_f64()) {
            (Some(_), Some(f)) => format!(", dense {f:.0}"),
            _ => String::new(),
        },
        match (t["truth_fields"].as_f64(), t["measures"].as_f64()) {
            (Some(f), Some(me)) if f + me > 0.0 => format!(
                "; measuring against the ground truth by {} {:.0}",
                value["options"]["truth_geodesic"].as_str().unwrap_or("?"),
                f + me
            ),
            _ => String::new(),
        }
    );
    for w in value["warnings"].as_array().into_iter().flatten() {
        s += &format!("  WARNING              {}\n", w.as_str().unwrap_or(""));
    }
    s += &format!("  wrote                {}\n", out.display());
    s
}

fn write_csv(path: &Path, map: &VertexMap) -> CliResult<()> {
    let mut s = String::from("source_vertex,target_vertex\n");
    for (a, b) in &map.pairs {
        s += &format!("{a},{b}\n");
    }
    write_atomic(path, s.as_bytes()).map_err(|e| {
        CliError::new(
            Failure::Io,
            anyhow::anyhow!("cannot write {}: {e}", path.display()),
        )
    })
}

pub fn match_command(a: MatchArgs) -> CliResult<()> {
    let start = Instant::now();
    let opts_probe = a.method.options(false)?; // validate options before loading
                                               // every output, before any work: a failure late in the run must not
                                               // leave some outputs written and others not
    let outputs: Vec<&Path> = std::iter::once(&a.out)
        .chain(&a.csv)
        .chain(&a.dense)
        .chain(&a.png)
        .chain(&a.html)
        .map(PathBuf::as_path)
        .collect();
    check_outputs(&outputs)?;
    let (source, target) = rayon::join(|| read(&a.source, &a.load), || read(&a.target, &a.load));
    // the source's error first, whichever thread finished first
    let (source, target) = (source?, target?);
    warn(&a.source, &source);
    warn(&a.target, &target);
    let (source_warnings, target_warnings) = (source.warnings, target.warnings);
    let (source, target) = (source.mesh, target.mesh);
    let truth = match a.ground_truth.as_deref() {
        None => None,
        Some("identity") => Some(
            GroundTruth::check_identity(&source, &target)
                .map_err(|e| CliError::new(Failure::BadInput, e))?,
        ),
        Some(file) => Some(
            GroundTruth::from_file(Path::new(file), &source, &target)
                .map_err(|e| CliError::new(Failure::BadInput, e))?,
        ),
    };
    let load_ms = start.elapsed().as_secs_f64() * 1e3;
    let pairs = |file: &Option<PathBuf>, kind| {
        file.as_deref()
            .map(|f| read_vertex_pairs(f, &source, &target, kind))
            .transpose()
            .map_err(|e| CliError::new(Failure::BadInput, e))
    };
    let (init, anchors) = (pairs(&a.init, "init map")?, pairs(&a.anchors, "anchors")?);
    let opts = MatchOptions {
        keep_target_fields: truth.is_some(),
        dense: a.dense.is_some().then(Default::default),
        hypotheses: isocorr::hypotheses::HypothesisOptions {
            init,
            init_file: a.init.clone(),
            anchors: anchors.unwrap_or_default(),
            anchors_file: a.anchors.clone(),
            ..opts_probe.hypotheses
        },
        ..opts_probe
    };
    let label = a.ground_truth.clone().unwrap_or_else(|| "none".into());
    let landmarks = match (&a.landmarks, &a.symmetry) {
        (Some(pid), Some(sym)) => Some(
            Landmarks::from_files(pid, sym, source.n_vertices())
                .map_err(|e| CliError::new(Failure::BadInput, e))?,
        ),
        _ => None,
    };
    let (value, m, measures) = run_match(
        Input {
            path: &a.source,
            mesh: source,
            warnings: source_warnings,
        },
        Input {
            path: &a.target,
            mesh: target,
            warnings: target_warnings,
        },
        &a.load.options(),
        truth,
        &label,
        landmarks.as_ref(),
        &opts,
        a.method.quiet,
        Timing {
            load: load_ms,
            total: start,
        },
    )?;
    write_json(&a.out, &value)?;
    if let Some(csv) = &a.csv {
        write_csv(csv, &result_vertex_map(&m))?;
    }
    if let (Some(file), Some(d)) = (&a.dense, &m.dense) {
        write_csv(file, &dense_vertex_map(d))?;
    }
    let rf = ResultFile::check(&value, &a.out)?;
    if let Some(png) = &a.png {
        use crate::render_cmd::{render_result, MapChoice, UpChoice, ViewChoice};
        // with ground truth, the error panel too
        let truth = value["pair_errors"][result_map(&m)]["d_grd"].is_array();
        render_result(
            &rf,
            &a.out,
            if m.refined.is_some() {
                MapChoice::Refined
            } else {
                MapChoice::ManyToOne
            },
            png,
            (1600, 800),
            ViewChoice::Auto,
            UpChoice::Auto,
            truth,
            None,
        )?;
    }
    if let Some(html) = &a.html {
        crate::render_cmd::render_html(&rf, &a.out, html, None)?;
    }
    print_stdout(&summary(&value, &m, &measures, &a.out))
}

pub fn demo_command(a: DemoArgs) -> CliResult<()> {
    let start = Instant::now();
    // the demo shows every map, the dense one included
    let opts = MatchOptions {
        dense: Some(Default::default()),
        ..a.method.options(true)?
    };
    std::fs::create_dir_all(&a.out).map_err(|e| {
        CliError::new(
            Failure::Io,
            anyhow::anyhow!("cannot create {}: {e}", a.out.display()),
        )
    })?;
    let build =
        |pose: u32| -> TriMesh { isocorr::synth::creature(&isocorr::synth::Pose::numbered(pose)) };
    let (source, target) = (build(a.source_pose), build(a.target_pose));
    let sp = a.out.join("source.off");
    let tp = a.out.join("target.off");
    write_mesh(&sp, &source).map_err(|e| CliError::new(Failure::Io, e))?;
    write_mesh(&tp, &target).map_err(|e| CliError::new(Failure::Io, e))?;
    let load_ms = start.elapsed().as_secs_f64() * 1e3;
    let input = |path, mesh| Input {
        path,
        mesh,
        warnings: Vec::new(),
    };
    let (value, m, measures) = run_match(
        input(&sp, source),
        input(&tp, target),
        &LoadOptions::default(),
        Some(GroundTruth::Identity),
        "identity",
        None,
        &opts,
        a.method.quiet,
        Timing {
            load: load_ms,
            total: start,
        },
    )?;
    let out = a.out.join("result.json");
    write_json(&out, &value)?;
    {
        use crate::render_cmd::{render_result, MapChoice, UpChoice, ViewChoice};
        let rf = ResultFile::check(&value, &out)?;
        render_result(
            &rf,
            &out,
            if m.refined.is_some() {
                MapChoice::Refined
            } else {
                MapChoice::ManyToOne
            },
            &a.out.join("result.png"),
            (1600, 800),
            ViewChoice::Auto,
            UpChoice::Auto,
            true,
            None,
        )?;
        crate::render_cmd::render_html(&rf, &out, &a.out.join("result.html"), None)?;
    }
    write_csv(
        &a.out.join("many_to_one.csv"),
        &m.vertex_map(&m.em.many_to_one),
    )?;
    write_csv(&a.out.join("result_map.csv"), &result_vertex_map(&m))?;
    if let Some(d) = &m.dense {
        write_csv(&a.out.join("dense.csv"), &dense_vertex_map(d))?;
    }
    print_stdout(&format!(
        "Built-in creature, pose {} → pose {} (same vertex order: ground truth = identity)\n{}",
        a.source_pose,
        a.target_pose,
        summary(&value, &m, &measures, &out)
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use isocorr::assign::AssignError;
    use isocorr::sampling::SamplingError;

    #[test]
    fn each_match_failure_has_its_exit_code() {
        let spectral = |source| MatchError::Spectral {
            mesh: "source",
            source,
        };
        let cases = [
            (
                MatchError::Assign(AssignError::NonFinite {
                    row: 0,
                    col: 1,
                    value: f64::NAN,
                }),
                Failure::Internal,
            ),
            (spectral(SpectralError::NoConvergence), Failure::Internal),
            (spectral(SpectralError::BadDims(30)), Failure::BadOptions),
            (
                spectral(SpectralError::TooFewBases { dims: 6, bases: 4 }),
                Failure::BadOptions,
            ),
            (
                MatchError::Sampling {
                    mesh: "target",
                    source: SamplingError::TooManyBases {
                        requested: 10,
                        vertices: 3,
                    },
                },
                Failure::BadOptions,
            ),
            (
                MatchError::ResourceLimit {
                    needed_mib: 2,
                    limit_mib: 1,
                    source_bases: 9,
                    target_bases: 9,
                },
                Failure::ResourceLimit,
            ),
            (
                MatchError::Steering {
                    file: "marks.txt".into(),
                    source: isocorr::hypotheses::SteeringError::AnchorsCollide {
                        first_line: 1,
                        line: 2,
                        side: "source",
                        base_vertex: 7,
                    },
                },
                Failure::BadInput,
            ),
        ];
        for (e, want) in cases {
            assert_eq!(failure_of(&e) as u8, want as u8, "{e}");
        }
    }

    #[test]
    fn dims_are_limited_by_the_library_alone() {
        let args = |dims| MethodArgs {
            spacing: SpacingArgs {
                radius: None,
                bases: None,
            },
            dims,
            max_iters: 20,
            allow_reflection: false,
            starts: 64,
            geodesics: Method::EdgeDijkstra,
            truth_geodesics: Method::FastMarching,
            no_refine: false,
            quiet: true,
            memory_limit_mib: 16384,
        };
        assert!(args(MAX_DIMS).options(false).is_ok());
        assert!(args(13).options(false).is_ok());
        assert!(args(MAX_DIMS + 1).options(false).is_err());
        assert!(args(0).options(false).is_err());
    }
}
