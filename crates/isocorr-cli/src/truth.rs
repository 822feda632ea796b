//! How much of a match the ground truth covers, said out loud: a file that
//! names the truth of 100 of 9971 source vertices still gives a D_grd, but
//! over a handful of pairs, and the reader must know.

use isocorr::eval::GroundTruth;
use isocorr::mesh::TriMesh;
use isocorr::pipeline::MatchMeasures;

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
