//! Issue 10, item 4: users steer the search. `init` refines a given map as
//! one more hypothesis; `anchors` are held fixed through EM and overrule
//! the hypotheses that contradict them.

mod common;

use common::{data_file, visible};
use isocorr::eval::{GroundTruth, VertexPair};
use isocorr::hypotheses::{carry_anchors, carry_init, HypothesisOptions, StartFrom};
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::{LoadOptions, TriMesh, VertexId};
use isocorr::pipeline::{match_meshes, Match, MatchOptions, PreparedMesh};
use isocorr::synth::{creature, Pose};
use isocorr::Parallelism;

fn options(hypotheses: HypothesisOptions) -> MatchOptions {
    MatchOptions {
        keep_target_fields: true,
        hypotheses,
        ..Default::default()
    }
}

fn run(ps: &PreparedMesh, pt: &PreparedMesh, h: HypothesisOptions) -> Match {
    match_meshes(ps, pt, &options(h), Parallelism::Rayon, &mut |_| {}).unwrap()
}

/// D_grd / r of the result map against the identity ground truth.
fn d_grd_r(m: &Match, ps: &PreparedMesh, pt: &PreparedMesh) -> f64 {
    let meas = m.measures(ps, pt, Some(&GroundTruth::Identity), None);
    meas.many_to_one.ground_truth.unwrap().D_grd_r
}

/// Identity pairs at the vertices extreme along ±x, ±y and +z (a user's
/// landmarks: tips of limbs, head, tail), the first `n` distinct ones.
fn extreme_identity_pairs(m: &TriMesh, n: usize) -> Vec<VertexPair> {
    let used = m.referenced();
    let p = &m.positions;
    let mut out: Vec<VertexPair> = Vec::new();
    for (k, sign) in [
        (0, 1.0),
        (0, -1.0),
        (1, 1.0),
        (1, -1.0),
        (2, 1.0),
        (2, -1.0),
    ] {
        let v = (0..p.len())
            .filter(|&v| used[v])
            .max_by(|&a, &b| (sign * p[a][k]).total_cmp(&(sign * p[b][k])))
            .unwrap() as u32;
        if out.len() < n && !out.iter().any(|q| q.source.0 == v) {
            out.push(VertexPair {
                line: out.len() + 1,
                source: VertexId(v),
                target: VertexId(v),
            });
        }
    }
    out
}

/// The anchors on the bases, as the match carried them.
fn anchor_bases(
    m: &Match,
    ps: &PreparedMesh,
    pt: &PreparedMesh,
    a: &[VertexPair],
) -> Vec<(usize, usize)> {
    carry_anchors(
        &ps.adjacency,
        &pt.adjacency,
        &m.source_sample.bases,
        &m.target_sample.bases,
        a,
    )
    .unwrap()
}

/// Every anchor is in the result's maps, exactly.
fn assert_anchors_fixed(m: &Match, anchors: &[(usize, usize)], what: &str) {
    for &(s, t) in anchors {
        assert_eq!(
            m.em.many_to_one.pairs[s].1.idx(),
            t,
            "{what}: many-to-one moved anchor base {s}"
        );
        assert!(
            m.em.one_to_one
                .pairs
                .iter()
                .any(|q| q.0.idx() == s && q.1.idx() == t),
            "{what}: one-to-one lost anchor base {s}"
        );
    }
}

fn check_anchors_fix_a_wrong_pair(ps: &PreparedMesh, pt: &PreparedMesh, n: usize, what: &str) {
    let default = run(ps, pt, Default::default());
    let before = d_grd_r(&default, ps, pt);
    let anchors = extreme_identity_pairs(&ps.mesh, n);
    let steered = run(
        ps,
        pt,
        HypothesisOptions {
            anchors: anchors.clone(),
            ..Default::default()
        },
    );
    let after = d_grd_r(&steered, ps, pt);
    let c = &steered.confidence;
    visible(&format!(
        "{what}: D_grd default {before:.2} r, with {n} anchors {after:.2} r; chosen #{} {:?}, {} of {} discarded; {:?}: {}",
        c.chosen, c.chosen_start.from, c.discarded_by_anchors, c.hypotheses, c.verdict, c.reason
    ));
    assert!(
        before > 1.5,
        "{what}: the default is not wrong ({before:.2} r)"
    );
    assert!(after < 1.0, "{what}: with anchors D_grd is {after:.2} r");
    assert_anchors_fixed(&steered, &anchor_bases(&steered, ps, pt, &anchors), what);
}

#[test]
fn anchors_turn_a_creature_matched_to_its_mirror_into_the_mirror_identity() {
    // By default the map to a mirror image keeps orientation, so it is the
    // shape's left/right symmetry, far from the identity; three anchors on
    // the identity overrule that.
    let source = creature(&Pose::numbered(0));
    let target = isocorr::synth::mirrored(&source, 0);
    let ps = PreparedMesh::new(source, Parallelism::Rayon);
    let pt = PreparedMesh::new(target, Parallelism::Rayon);
    check_anchors_fix_a_wrong_pair(&ps, &pt, 3, "creature → mirror");
}

fn real_pair(a: &str, b: &str) -> Option<(PreparedMesh, PreparedMesh)> {
    let (a, b) = (data_file(a)?, data_file(b)?);
    let load = |p| read_mesh(p, &LoadOptions::default()).unwrap().mesh;
    Some((
        PreparedMesh::new(load(&a), Parallelism::Rayon),
        PreparedMesh::new(load(&b), Parallelism::Rayon),
    ))
}

#[test]
fn five_anchors_fix_faust_012_to_063() {
    let Some((ps, pt)) = real_pair("faust/tr_reg_012.off", "faust/tr_reg_063.off") else {
        return;
    };
    check_anchors_fix_a_wrong_pair(&ps, &pt, 5, "faust 012 → 063");
}

/// The identity vertex map of every vertex a face uses (the ground truth
/// of two meshes that share their vertex order), as a user's init map.
fn identity_map(ps: &PreparedMesh) -> Vec<VertexPair> {
    (0..ps.mesh.n_vertices() as u32)
        .filter(|&v| ps.referenced[v as usize])
        .map(|v| VertexPair {
            line: v as usize + 1,
            source: VertexId(v),
            target: VertexId(v),
        })
        .collect()
}

/// `init` with the ground-truth map itself. Returns the match, whether the
/// init hypothesis won, after checking what holds either way: the report
/// names the init hypothesis, EM from the truth carried to the bases ends
/// at a map that distorts no more than that carried map, without a gross
/// error, and the report's `init_won` says whether it was chosen.
fn check_init_with_the_truth(ps: &PreparedMesh, pt: &PreparedMesh, what: &str) -> (Match, bool) {
    let truth = identity_map(ps);
    let m = run(
        ps,
        pt,
        HypothesisOptions {
            init: Some(truth.clone()),
            ..Default::default()
        },
    );
    let carried = carry_init(
        &ps.adjacency,
        &pt.adjacency,
        &m.source_sample.bases,
        &m.target_sample.bases,
        &truth,
    )
    .unwrap();
    let measure = |map| m.measure(map, ps, pt, Some(&GroundTruth::Identity), None);
    let c = &m.confidence;
    let init = c.init_hypothesis.expect("an init hypothesis");
    let h = &m.hypotheses[init];
    assert_eq!(h.start.from, StartFrom::Init);
    let carried_map = isocorr::mesh::BaseMap::from_targets(&carried);
    let (before, after) = (measure(&carried_map), measure(&h.em.many_to_one));
    let (g0, g1) = (
        before.ground_truth.as_ref().unwrap().D_grd_r,
        after.ground_truth.as_ref().unwrap().D_grd_r,
    );
    let chosen = measure(&m.em.many_to_one);
    visible(&format!(
        "{what}: truth carried to the bases D_iso {:.3} r, D_grd {g0:.3} r; EM from it D_iso {:.3} r, D_grd {g1:.3} r, handedness {:.2}; chosen #{} D_iso {:.3} r, D_grd {:.3} r; init won {:?}; {:?}: {}",
        before.D_iso_r, after.D_iso_r, h.handedness.unwrap_or(f64::NAN), c.chosen, chosen.D_iso_r,
        chosen.ground_truth.as_ref().unwrap().D_grd_r, c.init_won, c.verdict, c.reason
    ));
    assert!(
        after.D_iso_r <= before.D_iso_r,
        "{what}: EM from the truth raised D_iso from {:.3} to {:.3} r",
        before.D_iso_r,
        after.D_iso_r
    );
    assert!(g1 < 1.0, "{what}: EM from the truth ends {g1:.2} r off");
    let won = c.chosen == init;
    assert_eq!(c.init_won, Some(won));
    (m, won)
}

#[test]
fn init_with_the_truth_is_chosen_and_no_worse_on_a_creature_pair() {
    let ps = PreparedMesh::new(creature(&Pose::numbered(1)), Parallelism::Rayon);
    let pt = PreparedMesh::new(creature(&Pose::numbered(4)), Parallelism::Rayon);
    let (_, won) = check_init_with_the_truth(&ps, &pt, "creature 1 → 4");
    assert!(won, "the init hypothesis lost");
}

#[test]
fn init_with_the_truth_refines_without_a_gross_error_on_faust_012_to_063() {
    // Reported, not asserted, whether it wins: here the default's flipped
    // map distorts less than the truth refined (D_iso alone cannot tell
    // them apart), so under the one choice rule the init may lose, and the
    // report must say so.
    let Some((ps, pt)) = real_pair("faust/tr_reg_012.off", "faust/tr_reg_063.off") else {
        return;
    };
    check_init_with_the_truth(&ps, &pt, "faust 012 → 063");
}
