//! Issue 10: the right map. A mirror image is matched without a flip by
//! default and with one under `allow_reflection`; a pair whose single start
//! flips comes out right from many starts; the choice is the same for any
//! thread count.

mod common;

use common::data_file;
use isocorr::eval::GroundTruth;
use isocorr::hypotheses::HypothesisOptions;
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::{LoadOptions, TriMesh, VertexId};
use isocorr::pipeline::{match_meshes, Match, MatchOptions, PreparedMesh};
use isocorr::synth::{creature, Pose};
use isocorr::Parallelism;

/// The paper's single start (`--starts 1`).
fn single_start() -> MatchOptions {
    options(HypothesisOptions {
        sign_patterns: 1,
        exchange_patterns: 0,
        ..Default::default()
    })
}

fn options(hypotheses: HypothesisOptions) -> MatchOptions {
    MatchOptions {
        keep_target_fields: true,
        hypotheses,
        ..Default::default()
    }
}

fn run(ps: &PreparedMesh, pt: &PreparedMesh, opts: &MatchOptions, par: Parallelism) -> Match {
    match_meshes(ps, pt, opts, par, &mut |_| {}).unwrap()
}

/// D_grd of the result map, in r, against the identity ground truth.
fn d_grd_r(m: &Match, ps: &PreparedMesh, pt: &PreparedMesh) -> f64 {
    let meas = m.measures(ps, pt, Some(&GroundTruth::Identity), None);
    meas.many_to_one.ground_truth.unwrap().D_grd_r
}

/// Matching a mesh to its mirror image: the identity vertex map is an exact
/// isometry but reverses orientation. By default the result must preserve
/// orientation, so it is the shape's left/right symmetry (far from the
/// identity); with `allow_reflection` it is the identity.
fn check_mirror(source: TriMesh, what: &str) {
    let target = isocorr::synth::mirrored(&source, 0);
    let ps = PreparedMesh::new(source, Parallelism::Rayon);
    let pt = PreparedMesh::new(target, Parallelism::Rayon);
    let default = run(&ps, &pt, &options(Default::default()), Parallelism::Rayon);
    let chosen = &default.hypotheses[default.confidence.chosen];
    assert!(
        chosen.preserves_orientation(),
        "{what}: default choice has handedness {:?}",
        chosen.handedness
    );
    let flip_default = d_grd_r(&default, &ps, &pt);
    assert!(
        flip_default > 1.5,
        "{what}: default map is {flip_default:.2} r from the mirror identity: it reflects"
    );
    let refl = run(
        &ps,
        &pt,
        &options(HypothesisOptions {
            allow_reflection: true,
            ..Default::default()
        }),
        Parallelism::Rayon,
    );
    let h = &refl.hypotheses[refl.confidence.chosen];
    assert!(
        !h.preserves_orientation(),
        "{what}: allow_reflection chose handedness {:?}",
        h.handedness
    );
    let d = d_grd_r(&refl, &ps, &pt);
    assert!(
        d < 0.5,
        "{what}: allow_reflection map is {d:.2} r from the identity"
    );
}

#[test]
fn a_creature_is_matched_to_its_mirror_image_without_a_flip_unless_reflection_is_allowed() {
    check_mirror(creature(&Pose::numbered(0)), "creature");
}

#[test]
fn a_real_mesh_is_matched_to_its_mirror_image_without_a_flip_unless_reflection_is_allowed() {
    let Some(p) = data_file("tosca/wolf0.off") else {
        return;
    };
    let m = read_mesh(&p, &LoadOptions::default()).unwrap().mesh;
    check_mirror(m, "tosca/wolf0");
}

/// The creature's left/right symmetry as a vertex map, from the rest pose
/// (symmetric about y = 0 up to its triangulation, which marching
/// tetrahedra need not make symmetric): vertex i to the vertex nearest to
/// i mirrored.
fn creature_symmetry() -> Vec<u32> {
    let rest = creature(&Pose::rest());
    let p = &rest.positions;
    let (lo, hi) = rest.bounding_box();
    let diag = (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f64>().sqrt();
    (0..p.len())
        .map(|i| {
            let q = [p[i][0], -p[i][1], p[i][2]];
            let d = |j: usize| (0..3).map(|k| (p[j][k] - q[k]).powi(2)).sum::<f64>();
            let j = (0..p.len()).min_by(|&a, &b| d(a).total_cmp(&d(b))).unwrap();
            // within a few edge lengths: far below r
            assert!(
                d(j).sqrt() < 0.02 * diag,
                "rest pose not symmetric at vertex {i}"
            );
            j as u32
        })
        .collect()
}

#[test]
fn a_pair_whose_single_start_flips_comes_out_right() {
    // Pose 1 against pose 4 seen in a mirror (faces reversed, so still
    // outward). The mirrored target is intrinsically the same surface as
    // pose 4, so the paper's single start finds what it finds on 1 → 4:
    // the identity vertex map, which here is a reflection. The true
    // (orientation-preserving) map sends vertex i to sym(i).
    let sym = creature_symmetry();
    let truth = GroundTruth::Table(sym.iter().map(|&j| Some(VertexId(j))).collect());
    let ps = PreparedMesh::new(creature(&Pose::numbered(1)), Parallelism::Rayon);
    let pt = PreparedMesh::new(
        isocorr::synth::mirrored(&creature(&Pose::numbered(4)), 1),
        Parallelism::Rayon,
    );
    let d_grd = |m: &Match| {
        let meas = m.measures(&ps, &pt, Some(&truth), None);
        meas.many_to_one.ground_truth.unwrap().D_grd_r
    };
    let single = run(&ps, &pt, &single_start(), Parallelism::Rayon);
    let before = d_grd(&single);
    assert!(
        before > 1.5,
        "the single start does not flip: {before:.2} r"
    );
    let many = run(&ps, &pt, &options(Default::default()), Parallelism::Rayon);
    let after = d_grd(&many);
    assert!(
        after < 1.0 && after < before / 2.0,
        "many starts: D_grd {after:.2} r (single start: {before:.2} r)"
    );
    assert_eq!(
        many.confidence.verdict,
        isocorr::hypotheses::Verdict::Confident,
        "{}",
        many.confidence.reason
    );
}

#[test]
fn the_choice_and_its_report_are_identical_for_one_and_two_threads() {
    let ps = PreparedMesh::new(creature(&Pose::numbered(1)), Parallelism::Rayon);
    let pt = PreparedMesh::new(creature(&Pose::numbered(4)), Parallelism::Rayon);
    let opts = options(Default::default());
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    let one = pool(1).install(|| run(&ps, &pt, &opts, Parallelism::Rayon));
    let two = pool(2).install(|| run(&ps, &pt, &opts, Parallelism::Rayon));
    let seq = run(&ps, &pt, &opts, Parallelism::Sequential);
    for other in [&two, &seq] {
        assert_eq!(one.hypotheses, other.hypotheses);
        assert_eq!(one.confidence, other.confidence);
        assert_eq!(one.em, other.em);
    }
    let c = &one.confidence;
    assert_eq!(c.hypotheses, one.hypotheses.len());
    assert!(c.hypotheses >= 64);
    assert_eq!(c.base_margins_r.len(), one.source_sample.len());
    assert!(c.handedness.is_some() && !c.reason.is_empty());
}

/// One start is no evidence: even an orientation-preserving map (creature
/// 1 → 4, no mirror) must not read `confident` when nothing was compared.
#[test]
fn a_single_start_is_never_confident() {
    let ps = PreparedMesh::new(creature(&Pose::numbered(1)), Parallelism::Rayon);
    let pt = PreparedMesh::new(creature(&Pose::numbered(4)), Parallelism::Rayon);
    let single = run(&ps, &pt, &single_start(), Parallelism::Rayon);
    let c = &single.confidence;
    assert_eq!(c.hypotheses, 1);
    assert!(c.handedness.is_some_and(|h| h > 0.5), "{c:?}");
    assert_eq!(
        c.verdict,
        isocorr::hypotheses::Verdict::Ambiguous,
        "{}",
        c.reason
    );
}

/// TOSCA horse14 and horse17, prepared; `None` (the test skips, visibly)
/// without the data.
fn horse14_and_horse17() -> Option<(PreparedMesh, PreparedMesh)> {
    let a = data_file("tosca/horse14.off")?;
    let b = data_file("tosca/horse17.off")?;
    let load = |p: &std::path::Path| {
        PreparedMesh::new(
            read_mesh(p, &LoadOptions::default()).unwrap().mesh,
            Parallelism::Rayon,
        )
    };
    Some((load(&a), load(&b)))
}

/// Session 8 (helper SYM): TOSCA horse14 → horse17, whose chosen map used
/// to swap the left and right hind legs (D_grd 0.71 r, the hind-leg bases
/// 5 ↔ 6, 14 ↔ 15, 25 ↔ 26 each 4–8 r from their true place). The
/// vertex-level judges must put them back: D_grd below a bound the swapped
/// map exceeds, the hind-leg bases near their truth, and a report saying
/// which judge replaced the choice. Since session 9 the near-tie judge
/// (`hypotheses::near_ties`) finds the right map among the hypotheses
/// first; [`horse14_to_horse17_without_the_part_swap`] checks it alone.
#[test]
fn horse14_to_horse17_keeps_its_hind_legs_apart() {
    let Some((ps, pt)) = horse14_and_horse17() else {
        return;
    };
    hind_legs_apart(&ps, &pt, Default::default());
}

/// Session 9 (helper RIGHT): horse14 → horse17 with the part-swap search
/// off: the near-tie judge alone must choose the right map (#1, 0.0008 r
/// dearer at the bases, 3.6 % cheaper refined). Fails with the near-tie
/// judge off.
#[test]
fn horse14_to_horse17_without_the_part_swap() {
    let Some((ps, pt)) = horse14_and_horse17() else {
        return;
    };
    let mut h = HypothesisOptions::default();
    h.swap.enabled = false;
    hind_legs_apart(&ps, &pt, h);
}

/// horse14 → horse17 under `h`: D_grd, the hind-leg bases, a judge's report
/// that it replaced the choice, and the same result on one thread.
fn hind_legs_apart(ps: &PreparedMesh, pt: &PreparedMesh, h: HypothesisOptions) {
    let (ps, pt) = (ps, pt);
    let m = run(ps, pt, &options(h.clone()), Parallelism::Rayon);
    let report = (
        m.confidence.near_ties.as_ref(),
        m.confidence.part_swap.as_ref(),
    );
    let d = d_grd_r(&m, ps, pt);
    assert!(
        d < 0.5,
        "D_grd {d:.3} r (the swapped map: 0.71 r); {report:?}"
    );
    let truth = m.truth_geodesics.as_ref().unwrap();
    let fields = truth.fields.as_ref().unwrap();
    for s in [5usize, 6, 14, 15, 25, 26] {
        let v = m.source_sample.bases[s].idx();
        let t = m.em.many_to_one.pairs[s].1.idx();
        let err = fields[t][v] as f64 / truth.diameter / m.radius();
        assert!(
            err < 2.0,
            "hind-leg base {s} is {err:.2} r from its true place"
        );
    }
    assert!(
        report.0.is_some_and(|n| n.replaced) || report.1.is_some_and(|s| s.accepted),
        "{report:?}"
    );
    // the judge refined the result's map: that time is the refinement's
    // (it used to be booked under EM, with refinement at about 0)
    let refined = m.refined.as_ref().expect("a refined map");
    assert!(
        m.timings.refine >= refined.time_ms,
        "refinement booked {} ms, the refinement itself took {} ms",
        m.timings.refine,
        refined.time_ms
    );
    // and the same for one thread
    let one = run(ps, pt, &options(h), Parallelism::Sequential);
    assert_eq!(one.em, m.em);
    assert_eq!(one.confidence, m.confidence);
}

/// Session 9 (helper RIGHT): horse14 → horse17 with the hind-leg swap (the
/// choice without the judges) given as the init map and the near-tie judge
/// off: the init start reaches that map, the part swap repairs it, and the
/// report must credit the init (`init_won`; it said `false` when the chosen
/// start was the part swap's).
#[test]
fn an_init_map_the_part_swap_repaired_counts_as_won() {
    let Some((ps, pt)) = horse14_and_horse17() else {
        return;
    };
    let mut h = HypothesisOptions::default();
    h.near_ties.enabled = false;
    h.swap.enabled = false;
    let swapped = run(&ps, &pt, &options(h.clone()), Parallelism::Rayon);
    let init: Vec<isocorr::hypotheses::VertexPair> = swapped
        .vertex_map(&swapped.em.many_to_one)
        .pairs
        .iter()
        .enumerate()
        .map(|(i, &(source, target))| isocorr::hypotheses::VertexPair {
            line: i + 1,
            source,
            target,
        })
        .collect();
    h.swap.enabled = true;
    h.init = Some(init);
    let m = run(&ps, &pt, &options(h), Parallelism::Rayon);
    let c = &m.confidence;
    let i = c.init_hypothesis.expect("an init hypothesis");
    assert_eq!(
        m.hypotheses[i].em.many_to_one, swapped.em.many_to_one,
        "the init start did not keep the swapped map"
    );
    assert!(
        c.part_swap.as_ref().is_some_and(|p| p.accepted),
        "{:?}",
        c.part_swap
    );
    assert_eq!(c.init_won, Some(true), "{c:?}");
}
