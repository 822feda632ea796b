//! The whole method on the built-in creature (always) and on real pairs
//! (when `ISOCORR_DATA` is present).

mod common;

use isocorr::assign::{assignment_cost, min_cost_assignment, CostMatrix};
use isocorr::em::{EmOptions, EmResult};
use isocorr::eval::{index_pairs, total_distortion, GroundTruth};
use isocorr::geodesic::dijkstra::single_source;
use isocorr::geodesic::{fast_marching, BaseGeodesics};
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::BaseId;
use isocorr::mesh::LoadOptions;
use isocorr::pipeline::{match_meshes, Match, MatchOptions, PreparedMesh};
use isocorr::sampling::{Sample, Spacing};
use isocorr::spectral::{align_signs, embed, initial_cost, SpectralOptions};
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
        PreparedMesh::new(creature(&Pose::numbered(a)), isocorr::Parallelism::Rayon),
        PreparedMesh::new(creature(&Pose::numbered(b)), isocorr::Parallelism::Rayon),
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

/// SPEC §7's E-step cost written out plainly: `C[i][j] = d_iso(s_i, t_j | φ)`
/// with the mean over the pairs of φ whose source is not s_i.
fn plain_e_step(gs: &BaseGeodesics, gt: &BaseGeodesics, phi: &[(usize, usize)]) -> CostMatrix {
    CostMatrix::from_fn(gs.n, gt.n, |i, j| {
        let others: Vec<f64> = phi
            .iter()
            .filter(|&&(l, _)| l != i)
            .map(|&(l, m)| (gs.get(i, l) - gt.get(j, m)).abs())
            .collect();
        others.iter().sum::<f64>() / others.len().max(1) as f64
    })
}

/// The EM outputs checked against SPEC §7's definitions, not against the
/// driver's own bookkeeping: φ₀⁽⁰⁾ is the assignment on d⁰; φ* is a
/// complete many-to-one map, the last greedy result that lowered D_iso, and
/// a fixed point of the greedy step; φ₀* is the minimum-cost assignment on
/// the E-step cost of φ* (not the assignment that preceded φ*).
fn check_em_against_spec(
    em: &EmResult,
    gs: &BaseGeodesics,
    gt: &BaseGeodesics,
    source_nbhd: &[Vec<BaseId>],
    target_nbhd: &[Vec<BaseId>],
    d0: &CostMatrix,
    max_iters: usize,
) {
    let (ns, nt) = (gs.n, gt.n);
    let m2o = index_pairs(&em.many_to_one);
    // φ*: every source exactly once.
    assert_eq!(m2o.len(), ns);
    assert!(m2o.iter().enumerate().all(|(k, &(s, t))| s == k && t < nt));
    // One-to-one maps cover the smaller side, no target twice.
    for map in [&em.initial_one_to_one, &em.one_to_one] {
        assert!(map.is_one_to_one());
        assert_eq!(map.len(), ns.min(nt));
    }
    // φ₀⁽⁰⁾ is an optimal assignment on d⁰.
    let optimal = |cost: &CostMatrix, map: &isocorr::mesh::BaseMap| {
        let got = assignment_cost(cost, &index_pairs(map));
        let best = assignment_cost(cost, &min_cost_assignment(cost).unwrap());
        (got - best).abs() <= 1e-9 * best.max(1.0)
    };
    assert!(
        optimal(d0, &em.initial_one_to_one),
        "φ₀⁽⁰⁾ is not the assignment on d⁰"
    );
    // φ₀* is an optimal assignment on the E-step cost of the final φ*.
    let c_final = plain_e_step(gs, gt, &m2o);
    assert!(
        optimal(&c_final, &em.one_to_one),
        "φ₀* is not the assignment on the E-step cost of φ*: cost {} vs optimum {}",
        assignment_cost(&c_final, &index_pairs(&em.one_to_one)),
        assignment_cost(&c_final, &min_cost_assignment(&c_final).unwrap())
    );
    // Iteration history: accepted iterations strictly lower D_iso; EM stops
    // at the first that does not, or at the cap; φ* is the last accepted.
    let it = &em.iterations;
    assert!(it[0].accepted);
    let accepted: Vec<f64> = it
        .iter()
        .take_while(|i| i.accepted)
        .map(|i| i.D_iso_many_to_one)
        .collect();
    assert!(accepted.windows(2).all(|w| w[1] < w[0]), "{it:?}");
    if accepted.len() < it.len() {
        assert_eq!(
            accepted.len() + 1,
            it.len(),
            "iterations after a rejected one: {it:?}"
        );
        assert!(it.last().unwrap().D_iso_many_to_one >= *accepted.last().unwrap());
    } else {
        assert_eq!(it.len(), max_iters + 1);
    }
    let d_final = total_distortion(gs, gt, &m2o);
    assert!((accepted.last().unwrap() - d_final).abs() < 1e-12);
    // φ* is a fixed point of the greedy step: within SPEC §7's candidate set
    // T' = ∪ { W(t_r) : (s_p, t_r) ∈ φ*, s_p ∈ W(s_i) } no target lowers the
    // pair's d_iso (C_final[i][t] is d_iso(s_i, t | φ*)) beyond rounding.
    for (i, &(_, tj)) in m2o.iter().enumerate() {
        let current = c_final.get(i, tj);
        let best = source_nbhd[i]
            .iter()
            .flat_map(|sp| target_nbhd[m2o[sp.idx()].1].iter())
            .map(|t| c_final.get(i, t.idx()))
            .fold(f64::INFINITY, f64::min);
        assert!(
            current <= best + 1e-12,
            "pair {i}: d_iso {current}, a candidate has {best}"
        );
    }
}

fn em_inputs(
    ps: &PreparedMesh,
    pt: &PreparedMesh,
    rs: f64,
    rt: f64,
) -> (Sample, Sample, BaseGeodesics, BaseGeodesics, CostMatrix) {
    let (ss, st) = (
        ps.sample(Spacing::Radius(rs)).unwrap(),
        pt.sample(Spacing::Radius(rt)).unwrap(),
    );
    let gs = ps.base_geodesics(&ss, false, Parallelism::Rayon);
    let gt = pt.base_geodesics(&st, false, Parallelism::Rayon);
    let opts = SpectralOptions::default();
    let (es, et) = (embed(&gs, &opts).unwrap(), embed(&gt, &opts).unwrap());
    let d0 = initial_cost(&es, &et, &align_signs(&es, &et).signs);
    (ss, st, gs, gt, d0)
}

#[test]
fn em_outputs_follow_spec_section_7() {
    // (pair, source r, target r): equal radii (|S| ≤ |T| here), and a target
    // sampled more coarsely so that |S| > |T| (rectangular assignment,
    // unmatched sources completed by their cheapest target).
    let (mut tall, mut wide) = (0, 0);
    for (a, b, rs, rt) in [
        (1, 4, 0.07, 0.07),
        (2, 5, 0.07, 0.07),
        (0, 3, 0.08, 0.11),
        (1, 4, 0.07, 0.10),
    ] {
        let (ps, pt) = creature_pair(a, b);
        let (ss, st, gs, gt, d0) = em_inputs(&ps, &pt, rs, rt);
        if ss.len() > st.len() {
            tall += 1;
        } else {
            wide += 1;
        }
        for max_iters in [0, 1, 20] {
            let opts = EmOptions {
                max_iters,
                ..Default::default()
            };
            let em = isocorr::em::run(
                &gs,
                &gt,
                &ss.neighbourhoods,
                &st.neighbourhoods,
                &d0,
                &opts,
                Parallelism::Rayon,
            )
            .unwrap();
            check_em_against_spec(
                &em,
                &gs,
                &gt,
                &ss.neighbourhoods,
                &st.neighbourhoods,
                &d0,
                max_iters,
            );
        }
    }
    assert!(
        tall >= 1 && wide >= 1,
        "cases |S| > |T|: {tall}, |S| ≤ |T|: {wide}"
    );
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
    let fields = |m: &Match| m.truth_geodesics.as_ref().unwrap().fields.clone();
    assert_eq!(
        fields(&one),
        fields(&two),
        "ground-truth (fast-marching) fields differ"
    );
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
/// solver runs (not the pipeline's fields or matrices): D_iso with Dijkstra
/// (the method's geodesics), D_grd with fast marching (the default
/// ground-truth geodesics), each normalised by the longest distance seen or
/// a two-sweep estimate under the same solver.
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
    let fmm = |v: u32| fast_marching::single_source(&pt.mesh, &pt.adjacency, v);
    let ft_fmm: Vec<Vec<f64>> = vm.pairs.iter().map(|p| fmm(p.1 .0)).collect();
    let far = |f: &[f64]| {
        (0..f.len())
            .filter(|&v| f[v].is_finite())
            .max_by(|&a, &b| f[a].total_cmp(&f[b]))
            .unwrap()
    };
    let start = (0..pt.mesh.n_vertices())
        .find(|&v| pt.referenced[v])
        .unwrap() as u32;
    let a = far(&fmm(start));
    let sweep = fmm(a as u32);
    let dt_fmm = diam(&ft_fmm).max(sweep[far(&sweep)]);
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
        d_grd += ft_fmm[i][vm.pairs[i].0.idx()] / dt_fmm; // identity truth: true target = source index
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
        let ps = PreparedMesh::new(
            read_mesh(&pa, &LoadOptions::default()).unwrap().mesh,
            isocorr::Parallelism::Rayon,
        );
        let pt = PreparedMesh::new(
            read_mesh(&pb, &LoadOptions::default()).unwrap().mesh,
            isocorr::Parallelism::Rayon,
        );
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
        let (ps, pt) = (
            PreparedMesh::new(a, isocorr::Parallelism::Rayon),
            PreparedMesh::new(b, isocorr::Parallelism::Rayon),
        );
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

/// The eigen-solve must not depend on the thread count: faer parallelises by
/// default, and its parallel reductions change the last bits (a near-tie in
/// d⁰ can then change a map). Dense sampling makes the matrix large enough
/// for faer to split the work.
#[test]
fn spectral_embedding_is_bit_identical_for_one_and_two_threads() {
    let p = PreparedMesh::new(creature(&Pose::numbered(3)), isocorr::Parallelism::Rayon);
    for r in [0.07, 0.025] {
        let s = p.sample(Spacing::Radius(r)).unwrap();
        let g = p.base_geodesics(&s, false, Parallelism::Sequential);
        let in_pool = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| embed(&g, &SpectralOptions::default()).unwrap())
        };
        let (one, two) = (in_pool(1), in_pool(2));
        let differ = one
            .coords
            .iter()
            .zip(&two.coords)
            .filter(|(a, b)| a.to_bits() != b.to_bits())
            .count();
        assert_eq!(differ, 0, "N = {}: {differ} coordinates differ", s.len());
    }
}

/// SPEC §3–§5 with one diameter per mesh: the radius r is a fraction of the
/// same diameter that normalises the geodesics (so "multiples of r" mean
/// one thing), and the bases are more than r apart in those units.
#[test]
fn one_diameter_per_mesh_for_radius_and_geodesics() {
    let mut cases: Vec<(String, PreparedMesh, PreparedMesh)> = Vec::new();
    for (a, b) in [(1, 4), (0, 3)] {
        let (ps, pt) = creature_pair(a, b);
        cases.push((format!("creature {a}→{b}"), ps, pt));
    }
    // TOSCA dog0: its two-sweep estimate is 5 % short of the diameter.
    if let (Some(a), Some(b)) = (
        common::data_file("tosca/dog0.off"),
        common::data_file("tosca/dog3.off"),
    ) {
        let load = |p| {
            PreparedMesh::new(
                read_mesh(p, &LoadOptions::default()).unwrap().mesh,
                Parallelism::Rayon,
            )
        };
        cases.push(("dog0→dog3".into(), load(&a), load(&b)));
    }
    let mut refined = 0;
    for (name, ps, pt) in &cases {
        let m = run(ps, pt);
        for (side, p, s, g) in [
            ("source", ps, &m.source_sample, &m.source_geodesics),
            ("target", pt, &m.target_sample, &m.target_geodesics),
        ] {
            assert_eq!(
                s.diameter.to_bits(),
                g.diameter.to_bits(),
                "{name} {side}: sampled at diameter {} but normalised by {}",
                s.diameter,
                g.diameter
            );
            assert!(g.diameter >= p.diameter_estimate);
            refined += usize::from(g.diameter > p.diameter_estimate);
            for i in 0..g.n {
                for j in 0..i {
                    assert!(
                        g.get(i, j) > s.radius,
                        "{name} {side}: bases {i}, {j} at {} < r = {}",
                        g.get(i, j),
                        s.radius
                    );
                }
            }
        }
        assert_eq!(m.source_sample.radius, m.target_sample.radius);
    }
    eprintln!(
        "{refined} of {} meshes had their diameter refined",
        2 * cases.len()
    );
}

/// The same maps, bit for bit, for 1 and 2 threads on real pairs (cat0 is
/// where the eigen-solve used to differ between thread counts).
#[test]
fn real_pairs_give_identical_maps_for_one_and_two_threads() {
    for (a, b) in [
        ("tosca/cat0.off", "tosca/cat2.off"),
        ("tosca/wolf0.off", "tosca/wolf1.off"),
    ] {
        let (Some(pa), Some(pb)) = (common::data_file(a), common::data_file(b)) else {
            continue;
        };
        let load = |p: &std::path::Path| {
            PreparedMesh::new(
                read_mesh(p, &LoadOptions::default()).unwrap().mesh,
                Parallelism::Rayon,
            )
        };
        let (ps, pt) = (load(&pa), load(&pb));
        let in_pool = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| run(&ps, &pt))
        };
        let (one, two) = (in_pool(1), in_pool(2));
        assert_eq!(one.em, two.em, "{a} → {b}");
        assert_eq!(one.signs, two.signs, "{a} → {b}");
        assert_eq!(one.spectral_baseline, two.spectral_baseline, "{a} → {b}");
    }
}
