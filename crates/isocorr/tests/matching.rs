//! The whole method on the built-in creature (always) and on real pairs
//! (when `ISOCORR_DATA` is present).

mod common;

use isocorr::eval::{index_pairs, total_distortion, GroundTruth};
use isocorr::geodesic::dijkstra::single_source;
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::LoadOptions;
use isocorr::pipeline::{match_meshes, Match, MatchOptions, PreparedMesh};
use isocorr::synth::{creature, Pose};
use isocorr::Parallelism;

fn run(ps: &PreparedMesh, pt: &PreparedMesh) -> Match {
    let opts = MatchOptions {
        keep_target_fields: true,
        ..Default::default()
    };
    match_meshes(ps, pt, &opts, Parallelism::Rayon, &mut |_| {}).unwrap()
}

fn creature_pair(a: u32, b: u32) -> (PreparedMesh, PreparedMesh) {
    (
        PreparedMesh::new(creature(&Pose::numbered(a))),
        PreparedMesh::new(creature(&Pose::numbered(b))),
    )
}

#[test]
fn creature_pair_is_matched_below_half_r() {
    for (a, b) in [(1, 4), (2, 5), (0, 3)] {
        let (ps, pt) = creature_pair(a, b);
        let m = run(&ps, &pt);
        let meas = m.measures(&ps, &pt, Some(&GroundTruth::Identity), None);
        let g = meas.many_to_one.ground_truth.as_ref().unwrap();
        eprintln!(
            "creature {a}→{b}: D_grd {:.3} r, D_iso {:.3} r",
            g.D_grd_r, meas.many_to_one.D_iso_r
        );
        assert!(g.D_grd_r < 0.5, "creature {a}→{b}: D_grd = {} r", g.D_grd_r);
        assert!(m.em.one_to_one.is_one_to_one() && m.em.initial_one_to_one.is_one_to_one());
        assert_eq!(m.em.many_to_one.len(), m.source_sample.len());
    }
}

#[test]
fn d_iso_falls_from_initial_to_final_many_to_one() {
    let (ps, pt) = creature_pair(1, 4);
    let m = run(&ps, &pt);
    let d = |map| total_distortion(&m.source_geodesics, &m.target_geodesics, &index_pairs(map));
    // With |S| ≤ |T| the greedy start is the assignment itself, so greedy and
    // EM can only lower D_iso from there.
    if m.source_sample.len() <= m.target_sample.len() {
        assert!(d(&m.em.many_to_one) <= d(&m.em.initial_one_to_one) + 1e-12);
    }
    let it = &m.em.iterations;
    let accepted: Vec<f64> = it
        .iter()
        .filter(|i| i.accepted)
        .map(|i| i.D_iso_many_to_one)
        .collect();
    assert!(accepted.windows(2).all(|w| w[1] < w[0]), "{it:?}");
    assert!((accepted.last().unwrap() - d(&m.em.many_to_one)).abs() < 1e-12);
}

#[test]
fn identical_output_for_one_and_two_threads() {
    let (ps, pt) = creature_pair(2, 6);
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| run(&ps, &pt));
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
        .install(|| run(&ps, &pt));
    assert_eq!(one.em, two.em);
    assert_eq!(one.source_sample, two.source_sample);
    assert_eq!(
        one.target_geodesics.normalised,
        two.target_geodesics.normalised
    );
    let seq = match_meshes(
        &ps,
        &pt,
        &MatchOptions::default(),
        Parallelism::Sequential,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(one.em, seq.em);
}

/// D_grd and D_iso recomputed from the output vertex map alone, with fresh
/// Dijkstra runs (not the pipeline's fields or matrices).
fn independent_measures(ps: &PreparedMesh, pt: &PreparedMesh, m: &Match) -> (f64, f64) {
    let vm = m.vertex_map(&m.em.many_to_one);
    let fs: Vec<Vec<f64>> = vm
        .pairs
        .iter()
        .map(|p| single_source(&ps.adjacency, p.0 .0))
        .collect();
    let ft: Vec<Vec<f64>> = vm
        .pairs
        .iter()
        .map(|p| single_source(&pt.adjacency, p.1 .0))
        .collect();
    let diam = |f: &[Vec<f64>]| {
        f.iter()
            .flatten()
            .copied()
            .filter(|d| d.is_finite())
            .fold(0.0, f64::max)
    };
    let (ds, dt) = (
        diam(&fs).max(ps.diameter_estimate),
        diam(&ft).max(pt.diameter_estimate),
    );
    let n = vm.pairs.len();
    let mut d_iso = 0.0;
    let mut d_grd = 0.0;
    for i in 0..n {
        let mut s = 0.0;
        for l in 0..n {
            if l != i {
                s += (fs[i][vm.pairs[l].0.idx()] / ds - ft[i][vm.pairs[l].1.idx()] / dt).abs();
            }
        }
        d_iso += s / (n - 1) as f64;
        d_grd += ft[i][vm.pairs[i].0.idx()] / dt; // identity truth: true target = source index
    }
    (d_iso / n as f64, d_grd / n as f64)
}

#[test]
fn measures_agree_with_an_independent_recomputation() {
    let (ps, pt) = creature_pair(1, 4);
    let m = run(&ps, &pt);
    let meas = m
        .measures(&ps, &pt, Some(&GroundTruth::Identity), None)
        .many_to_one;
    let (d_iso, d_grd) = independent_measures(&ps, &pt, &m);
    let g = meas.ground_truth.unwrap();
    assert!(
        (meas.D_iso - d_iso).abs() <= 0.02 * d_iso,
        "D_iso {} vs {d_iso}",
        meas.D_iso
    );
    assert!(
        (g.D_grd - d_grd).abs() <= 0.02 * d_grd + 1e-6,
        "D_grd {} vs {d_grd}",
        g.D_grd
    );
}

#[test]
fn real_pairs_reach_the_papers_level() {
    // (source, target): nearly isometric pairs that the method does not flip
    for (a, b) in [
        ("tosca/wolf0.off", "tosca/wolf1.off"),
        (
            "horse_gallop/horse-gallop-0006.obj",
            "horse_gallop/horse-gallop-0031.obj",
        ),
        ("faust/tr_reg_000.off", "faust/tr_reg_004.off"),
    ] {
        let (Some(pa), Some(pb)) = (common::data_file(a), common::data_file(b)) else {
            continue;
        };
        let ps = PreparedMesh::new(read_mesh(&pa, &LoadOptions::default()).unwrap().mesh);
        let pt = PreparedMesh::new(read_mesh(&pb, &LoadOptions::default()).unwrap().mesh);
        let m = run(&ps, &pt);
        let meas = m.measures(&ps, &pt, Some(&GroundTruth::Identity), None);
        let g = meas.many_to_one.ground_truth.as_ref().unwrap();
        eprintln!(
            "{a} → {b}: N = {}, D_iso {:.3} r, D_grd {:.3} r",
            m.source_sample.len(),
            meas.many_to_one.D_iso_r,
            g.D_grd_r
        );
        // the paper's Table 2: final many-to-one D_grd 0.35–0.40 r
        assert!(g.D_grd_r <= 0.40, "{a} → {b}: D_grd {} r", g.D_grd_r);
        assert!(meas.many_to_one.D_iso <= meas.initial_one_to_one.D_iso);
        let (d_iso, d_grd) = independent_measures(&ps, &pt, &m);
        assert!((meas.many_to_one.D_iso - d_iso).abs() <= 0.03 * d_iso);
        assert!((g.D_grd - d_grd).abs() <= 0.03 * d_grd);
    }
}

/// Degenerate but valid inputs: boundaries, genus, isolated vertices,
/// duplicate positions, slivers, a shape far from isometric. Each gives a
/// result whose measures are all finite.
#[test]
fn degenerate_but_valid_inputs_give_finite_results() {
    use isocorr::mesh::{validate, LoadOptions, TriMesh};
    use isocorr::synth;
    let creature = creature(&Pose::numbered(2));
    let mut isolated = creature.clone();
    isolated
        .positions
        .extend([[5.0, 5.0, 5.0], [f64::MAX.sqrt() / 1e10, 0.0, 0.0]]);
    let mut duplicate = creature.clone();
    // vertex 10 moved onto a neighbour: a zero-length edge and zero-area faces
    let (a, b) = (
        duplicate.faces[0][0] as usize,
        duplicate.faces[0][1] as usize,
    );
    duplicate.positions[a] = duplicate.positions[b];
    let mut slivers = creature.clone();
    for f in slivers.faces.iter().step_by(50) {
        let (p, q) = (f[0] as usize, f[1] as usize);
        let m = [0, 1, 2].map(|k| 0.5 * (slivers.positions[p][k] + slivers.positions[q][k]));
        slivers.positions[p] = [0, 1, 2].map(|k| m[k] + 1e-9 * (slivers.positions[p][k] - m[k]));
    }
    let cases: Vec<(&str, TriMesh, TriMesh, bool)> = vec![
        (
            "plane (boundary)",
            synth::plane_grid(40, 30, 2.0, 1.5),
            synth::plane_grid(40, 30, 2.0, 1.5),
            true,
        ),
        (
            "cylinder (two boundaries)",
            synth::cylinder(1.0, 3.0, 40, 30),
            synth::cylinder(1.0, 3.0, 40, 30),
            true,
        ),
        (
            "torus (genus 1)",
            synth::torus(2.0, 0.7, 60, 30),
            synth::torus(2.0, 0.7, 60, 30),
            true,
        ),
        ("isolated vertices", isolated, creature.clone(), true),
        ("duplicate position", duplicate, creature.clone(), true),
        ("slivers", slivers, creature.clone(), true),
        (
            "far from isometric",
            creature.clone(),
            synth::uv_sphere(1.0, 30, 60),
            false,
        ),
    ];
    for (name, a, b, truth) in cases {
        let (a, wa, _) =
            validate(a, &LoadOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        let (b, _, _) =
            validate(b, &LoadOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        let (ps, pt) = (PreparedMesh::new(a), PreparedMesh::new(b));
        let m = run(&ps, &pt);
        let gt = truth.then_some(GroundTruth::Identity);
        let meas = m.measures(&ps, &pt, gt.as_ref(), None);
        for (stage, mm) in meas.stages() {
            assert!(
                mm.D_iso.is_finite() && mm.d_iso_max.is_finite(),
                "{name} {stage}: {mm:?}"
            );
            if let Some(g) = &mm.ground_truth {
                assert!(
                    g.D_grd.is_finite() && g.princeton_mean.is_finite(),
                    "{name} {stage}: {g:?}"
                );
            }
        }
        eprintln!(
            "{name}: {} warning(s), many-to-one D_iso {:.3} r",
            wa.len(),
            meas.many_to_one.D_iso_r
        );
    }
}
