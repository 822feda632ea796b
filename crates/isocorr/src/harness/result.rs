//! One pair's result, the JSON value that `isocorr match` writes as
//! RESULT.json and `eval` as `pairs/NAME.json`: [`match_pair`] runs the
//! pipeline on two loaded meshes and builds it. Both commands (and the
//! Python bindings) call this one function, so their files agree byte for
//! byte on the same input (timings and `options.threads` aside).

use crate::eval::{GroundTruth, Landmarks};
use crate::mesh::{BaseMap, LoadOptions, MeshWarning, TriMesh, VertexMap};
use crate::pipeline::{
    match_meshes, Match, MatchError, MatchMeasures, MatchOptions, PreparedMesh, Stage,
};
use crate::Parallelism;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// One mesh to match: its file (or built-in name), the mesh, the warnings
/// its loading gave.
pub struct PairInput<'a> {
    /// Its file, or a built-in name (recorded as the side's `path`).
    pub path: &'a Path,
    /// The mesh as loaded (and oriented).
    pub mesh: TriMesh,
    /// What its loading warned about (recorded under `warnings`).
    pub warnings: Vec<MeshWarning>,
}

/// Everything a pair's result is made from.
pub struct PairRequest<'a> {
    /// The source mesh.
    pub source: PairInput<'a>,
    /// The target mesh.
    pub target: PairInput<'a>,
    /// How the meshes were loaded (recorded: readers load them the same way).
    pub load: LoadOptions,
    /// The ground truth, when known.
    pub truth: Option<GroundTruth>,
    /// How the truth was given (`identity`, `none`, a file name), as recorded.
    pub truth_label: &'a str,
    /// Source landmarks and their symmetry, for the flip check.
    pub landmarks: Option<&'a Landmarks>,
    /// The method's options.
    pub options: &'a MatchOptions,
    /// Time already spent loading, and when the pair started.
    pub timing: Timing,
}

/// When a pair started, and the part of its time spent loading.
#[derive(Debug, Clone, Copy)]
pub struct Timing {
    /// Reading and validating both meshes (in parallel), in ms.
    pub load: f64,
    /// When the pair started (`timings_ms.total` runs from here).
    pub total: Instant,
}

/// A finished pair.
pub struct PairRun {
    /// The result file's JSON value.
    pub value: serde_json::Value,
    /// The match itself.
    pub matched: Match,
    /// Measures of its maps (also under `measures` in `value`).
    pub measures: MatchMeasures,
    /// When the ground truth does not cover the whole match, what it
    /// misses (also among `value`'s `warnings`): for the caller to show.
    pub coverage_warning: Option<String>,
    /// The source and target as the match prepared them, for measuring
    /// other maps of the match (the eval's single start) without
    /// preparing the meshes again.
    pub prepared: (PreparedMesh, PreparedMesh),
}

/// The match of a pair failed; the message names both meshes.
#[derive(Debug, thiserror::Error)]
#[error("{error} (source {}, target {})", source_path.display(), target_path.display())]
pub struct PairError {
    /// What failed (no `#[source]`: the message already holds it; boxed:
    /// a match error is large beside the result).
    pub error: Box<MatchError>,
    /// The source mesh's file or name.
    pub source_path: PathBuf,
    /// The target mesh's file or name.
    pub target_path: PathBuf,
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
    let pairs = crate::eval::index_pairs(map);
    let d_iso = crate::eval::pair_distortions(&m.source_geodesics, &m.target_geodesics, &pairs);
    let d_grd: Option<Vec<Option<f64>>> = truth.zip(m.truth_geodesics.as_ref()).map(|(t, g)| {
        crate::eval::pair_errors(map, &m.source_sample, g, t)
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
pub fn off_bases(m: &Match, r: &crate::refine::RefinedMap) -> usize {
    let bases: std::collections::BTreeSet<_> = m.target_sample.bases.iter().collect();
    r.target_vertices
        .iter()
        .filter(|v| !bases.contains(v))
        .count()
}

/// The dense map as vertex pairs, one per source vertex in source order.
pub fn dense_vertex_map(d: &crate::dense::DenseMap) -> VertexMap {
    VertexMap {
        pairs: d
            .target_of
            .iter()
            .enumerate()
            .map(|(s, &t)| (crate::mesh::VertexId(s as u32), t))
            .collect(),
    }
}

/// `pair_errors` of the refined map: d_iso per source base and, with
/// ground truth, the error normalised by the target diameter (null where
/// unknown), as its measures computed it.
fn refined_pair_errors_json(
    m: &Match,
    r: &crate::refine::RefinedMap,
    errors: Option<&[Option<f64>]>,
) -> serde_json::Value {
    let d_iso = crate::refine::map_pair_distortions(&m.source_geodesics, &r.target_distances);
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
    sample: &crate::sampling::Sample,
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

/// Run one pair and build its result value. `on_stage` hears each
/// pipeline stage as it starts (a progress display).
pub fn match_pair(
    request: PairRequest,
    on_stage: &mut dyn FnMut(Stage),
) -> Result<PairRun, PairError> {
    let PairRequest {
        source,
        target,
        load,
        truth,
        truth_label,
        landmarks,
        options: opts,
        timing,
    } = request;
    // adjacency, curvature and diameter estimate of both meshes, in parallel
    let t_prep = Instant::now();
    let texts = |w: &[MeshWarning]| w.iter().map(|w| w.to_string()).collect::<Vec<_>>();
    let (sw, tw) = (texts(&source.warnings), texts(&target.warnings));
    // faces the loader reversed ([`super::orient`]), before the pipeline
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
        || PreparedMesh::new(source.mesh, Parallelism::Rayon),
        || PreparedMesh::new(target.mesh, Parallelism::Rayon),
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
    let m = match_meshes(
        &source.prepared,
        &target.prepared,
        opts,
        Parallelism::Rayon,
        on_stage,
    )
    .map_err(|error| PairError {
        error: Box::new(error),
        source_path: source.path.to_path_buf(),
        target_path: target.path.to_path_buf(),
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
    let crate::pipeline::Evaluation {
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
    let coverage_warning = truth
        .as_ref()
        .and_then(|t| coverage_warning(t, &source.prepared.mesh, &measures));
    if let Some(w) = &coverage_warning {
        warnings.push(w.clone());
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
            // null for one start; else {"start": "seeds" | "descriptors",
            // "edge_change": [first, second]}
            "two_starts": d.two_starts,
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
            // true: the points are the dense map's at the source bases but
            // for `rounds` greedy polish moves, which bring D_iso to at most
            // the start's (refine::adopt); D_iso_r_history is [start, result]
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
            // of "dense": the runner-up's dense map when the tie-break ran
            "dense_tie_break": t.dense_tie_break,
            "truth_fields": t.truth_fields,
            // computing the measures (ground-truth fields of the refined
            // points, the dense map's errors): measurement, not method
            "measures": measures_ms,
            "total": timing.total.elapsed().as_secs_f64() * 1e3,
        },
    });
    Ok(PairRun {
        value,
        matched: m,
        measures,
        coverage_warning,
        prepared: (source.prepared, target.prepared),
    })
}

/// The method's stages in a result's `timings_ms`, in pipeline order:
/// loading to the dense map. Left out: `dense_tie_break` (part of
/// `dense`), `truth_fields` and `measures` (measuring against the ground
/// truth, not the method) and `total`. The summary's method time and the
/// bench's stage columns read these keys.
pub const METHOD_STAGES: [&str; 8] = [
    "load",
    "prepare",
    "sampling",
    "geodesics",
    "spectral",
    "em",
    "refine",
    "dense",
];

/// Readable names of the stages, in `MatchMeasures::stages` order.
fn stage_label(stage: &str) -> &str {
    match stage {
        "initial_one_to_one" => "initial one-to-one",
        "one_to_one" => "final one-to-one",
        "many_to_one" => "final many-to-one",
        "spectral_baseline" => "spectral baseline",
        other => other,
    }
}

/// A warning when the ground truth does not cover every source vertex that
/// faces use, or a map has pairs without a known (reachable) true target:
/// the source vertices covered out of all, and per map the base pairs the
/// ground-truth measures are over. `None` when the truth covers everything.
pub fn coverage_warning(
    truth: &GroundTruth,
    source: &TriMesh,
    measures: &MatchMeasures,
) -> Option<String> {
    let (covered, total) = truth.coverage(source);
    let per_map: Vec<(&str, usize, usize)> = measures
        .stages()
        .iter()
        .map(|(stage, m)| {
            let evaluated = m.ground_truth.as_ref().map_or(0, |g| g.evaluated_pairs);
            (stage_label(stage), evaluated, m.pairs)
        })
        .collect();
    if covered == total && per_map.iter().all(|&(_, e, n)| e == n) {
        return None;
    }
    let maps: Vec<String> = per_map
        .iter()
        .map(|(label, e, n)| format!("{e} of {n} pairs ({label})"))
        .collect();
    Some(format!(
        "the ground truth covers {covered} of {total} source vertices ({:.1} %); D_grd, d_grd† and the Princeton error are over {} only",
        100.0 * covered as f64 / total.max(1) as f64,
        maps.join(", ")
    ))
}
