//! Vertex-level refinement of the sparse map (issue 11) and the measures
//! of a vertex map.

use isocorr::distortion::total_distortion;
use isocorr::eval::{
    index_pairs, vertex_map_measures, GroundTruth, Landmarks, MapMeasures, VertexMapInput,
    VertexMapTruth,
};
use isocorr::geodesic::{BaseGeodesics, GeodesicSolver, Method};
use isocorr::geometry::Adjacency;
use isocorr::mesh::{BaseId, TriMesh, VertexId};
use isocorr::pipeline::{match_meshes, Match, MatchOptions, PreparedMesh};
use isocorr::refine::{
    map_d_iso, map_distances, refine, RefineInput, RefineOptions, RefinedMap, Schedule, Weighting,
};
use isocorr::synth::{creature, plane_grid, Pose};
use isocorr::Parallelism;

fn creature_match(a: u32, b: u32) -> (PreparedMesh, PreparedMesh, Match) {
    let ps = PreparedMesh::new(creature(&Pose::numbered(a)), Parallelism::Rayon);
    let pt = PreparedMesh::new(creature(&Pose::numbered(b)), Parallelism::Rayon);
    let opts = MatchOptions {
        keep_target_fields: true,
        ..Default::default()
    };
    let m = match_meshes(&ps, &pt, &opts, Parallelism::Rayon, &mut |_| {}).unwrap();
    (ps, pt, m)
}

/// The many-to-one map's target vertex per source base.
fn em_start(m: &Match) -> Vec<VertexId> {
    m.em.many_to_one
        .pairs
        .iter()
        .map(|&(_, t)| m.target_sample.vertex(t))
        .collect()
}

fn run(
    pt: &PreparedMesh,
    m: &Match,
    start: &[VertexId],
    opts: &RefineOptions,
    par: Parallelism,
) -> RefinedMap {
    let solver = pt.solver(Method::EdgeDijkstra);
    refine(
        RefineInput {
            solver: &solver,
            target_bases: &m.target_sample.bases,
            target_geodesics: &m.target_geodesics,
            source_geodesics: &m.source_geodesics,
            start,
            radius: m.radius(),
        },
        opts,
        par,
    )
}

/// `k` steps from `v` along the edge graph, each to the neighbour that is
/// farthest (by the field from `v`) so far: a vertex about `k` edges away.
fn walk(adj: &Adjacency, v: VertexId, k: usize) -> VertexId {
    let field = isocorr::geodesic::dijkstra::single_source(adj, v.0);
    let mut cur = v.0;
    for _ in 0..k {
        let (nb, _) = adj.row(cur as usize);
        cur = *nb
            .iter()
            .max_by(|a, b| {
                field[**a as usize]
                    .total_cmp(&field[**b as usize])
                    .then(b.cmp(a))
            })
            .unwrap();
    }
    VertexId(cur)
}

/// Vertex-map measures of `points` on the match `(source, target, match)`.
fn measures(
    (ps, pt, m): (&PreparedMesh, &PreparedMesh, &Match),
    points: &[VertexId],
    distances: &[f64],
    truth: &GroundTruth,
    landmarks: Option<&Landmarks>,
    par: Parallelism,
) -> MapMeasures {
    let truth_solver = pt.solver(Method::FastMarching);
    vertex_map_measures(
        &VertexMapInput {
            source_sample: &m.source_sample,
            source_geodesics: &m.source_geodesics,
            target_vertices: points,
            target_distances: distances,
            radius: m.radius(),
        },
        Some(&VertexMapTruth {
            truth,
            target_bases: &m.target_sample.bases,
            truth_geodesics: m.truth_geodesics.as_ref().unwrap(),
            truth_solver: &truth_solver,
            target_area: pt.area,
            landmarks: landmarks.map(|l| (&ps.adjacency, l)),
        }),
        par,
    )
}

fn assert_never_raised(r: &RefinedMap, start_d_iso: f64, what: &str) {
    assert_eq!(
        r.d_iso_history[0], start_d_iso,
        "{what}: history starts at the start's D_iso"
    );
    assert!(
        r.d_iso_history.windows(2).all(|w| w[1] <= w[0]),
        "{what}: D_iso rose: {:?}",
        r.d_iso_history
    );
    assert!(
        r.objective_history.windows(2).all(|w| w[1] < w[0]),
        "{what}: a kept round did not lower the objective: {:?}",
        r.objective_history
    );
    assert_eq!(r.objective_history.len(), r.d_iso_history.len(), "{what}");
    assert!(
        r.d_iso() <= start_d_iso,
        "{what}: {} > {start_d_iso}",
        r.d_iso()
    );
}

#[test]
fn refinement_never_raises_d_iso_from_good_and_bad_starts() {
    for (a, b) in [(1, 4), (2, 5)] {
        let (_, pt, m) = creature_match(a, b);
        let solver = pt.solver(Method::EdgeDijkstra);
        let n = m.source_sample.len();
        let nt = m.target_sample.len();
        let bases = &m.target_sample.bases;
        let starts: Vec<(&str, Vec<VertexId>)> = vec![
            ("EM map", em_start(&m)),
            // every source base on one target vertex
            ("all on one vertex", vec![bases[0]; n]),
            // source base i on target base (i · 7) mod N_T: scrambled
            ("scrambled", (0..n).map(|i| bases[(i * 7) % nt]).collect()),
            // off the bases: the EM map's points, each walked 2 edges away
            (
                "EM map moved off the bases",
                em_start(&m)
                    .iter()
                    .map(|&v| walk(&pt.adjacency, v, 2))
                    .collect(),
            ),
        ];
        let weightings = [Weighting::Uniform, Weighting::Local { width: 1.5 }];
        for (schedule, weighting) in [Schedule::Jacobi, Schedule::GaussSeidel]
            .into_iter()
            .flat_map(|s| weightings.map(|w| (s, w)))
        {
            let opts = RefineOptions {
                schedule,
                weighting,
                ..Default::default()
            };
            for (what, start) in &starts {
                let what = format!("creature {a}→{b}, {schedule:?}, {weighting:?}, {what}");
                let d0 = map_d_iso(
                    &m.source_geodesics,
                    &map_distances(
                        &solver,
                        bases,
                        &m.target_geodesics,
                        start,
                        Parallelism::Rayon,
                    ),
                );
                let r = run(&pt, &m, start, &opts, Parallelism::Rayon);
                assert_never_raised(&r, d0, &what);
                // the returned distances are those of the returned map, from scratch
                let fresh = map_distances(
                    &solver,
                    bases,
                    &m.target_geodesics,
                    &r.target_vertices,
                    Parallelism::Rayon,
                );
                assert_eq!(r.target_distances, fresh, "{what}");
                assert_eq!(r.d_iso(), map_d_iso(&m.source_geodesics, &fresh), "{what}");
            }
        }
        // the EM start's D_iso is exactly the base map's
        let base = total_distortion(
            &m.source_geodesics,
            &m.target_geodesics,
            &index_pairs(&m.em.many_to_one),
        );
        let r = run(
            &pt,
            &m,
            &em_start(&m),
            &Default::default(),
            Parallelism::Rayon,
        );
        assert_eq!(r.d_iso_history[0], base);
        assert!(
            r.d_iso() < base,
            "the EM map is improved: {:?}",
            r.d_iso_history
        );
    }
}

#[test]
fn refinement_lowers_the_ground_truth_error_on_the_creature() {
    let (ps, pt, m) = creature_match(1, 4);
    let truth = GroundTruth::Identity;
    let solver = pt.solver(Method::EdgeDijkstra);
    let bases = &m.target_sample.bases;
    // identity truth: the true target of a source base is the same vertex id
    let perturbed: Vec<VertexId> = m
        .source_sample
        .bases
        .iter()
        .map(|&v| walk(&pt.adjacency, v, 4))
        .collect();
    for (what, start) in [("EM map", em_start(&m)), ("perturbed truth", perturbed)] {
        let d_start = map_distances(
            &solver,
            bases,
            &m.target_geodesics,
            &start,
            Parallelism::Rayon,
        );
        let before = measures(
            (&ps, &pt, &m),
            &start,
            &d_start,
            &truth,
            None,
            Parallelism::Rayon,
        );
        let r = run(&pt, &m, &start, &Default::default(), Parallelism::Rayon);
        let after = measures(
            (&ps, &pt, &m),
            &r.target_vertices,
            &r.target_distances,
            &truth,
            None,
            Parallelism::Rayon,
        );
        let (gb, ga) = (
            before.ground_truth.unwrap().D_grd_r,
            after.ground_truth.unwrap().D_grd_r,
        );
        eprintln!(
            "creature 1→4, {what}: D_grd {gb:.3} r → {ga:.3} r, {} rounds",
            r.rounds
        );
        assert!(ga < gb, "{what}: D_grd {gb} r → {ga} r");
        assert!(after.D_iso < before.D_iso);
    }
}

/// Source base → its true target under the half-turn of an nx × ny grid
/// about its centre: vertex (i, j) ↦ (nx − i, ny − j), an isometry of the
/// grid's edge graph onto itself (the diagonals keep their direction).
fn half_turn(nx: usize, ny: usize, v: VertexId) -> VertexId {
    let (i, j) = (v.idx() % (nx + 1), v.idx() / (nx + 1));
    VertexId(((ny - j) * (nx + 1) + (nx - i)) as u32)
}

#[test]
fn a_displaced_start_on_a_turned_grid_returns_to_the_true_vertices() {
    let (nx, ny) = (40, 24);
    let mesh: TriMesh = plane_grid(nx, ny, 2.0, 1.2);
    let p = PreparedMesh::new(mesh, Parallelism::Rayon);
    let sampled = p
        .sample_and_measure(
            "grid",
            isocorr::sampling::Spacing::Radius(0.1),
            Method::EdgeDijkstra,
            false,
            Parallelism::Rayon,
            &mut |_| Ok(()),
        )
        .unwrap();
    let (sample, gs) = (&sampled.sample, &sampled.geodesics);
    let n = sample.len();
    assert!(n >= 20, "{n} bases");
    let truth: Vec<VertexId> = sample.bases.iter().map(|&v| half_turn(nx, ny, v)).collect();
    // the target is the same grid, with the same bases
    let solver = GeodesicSolver::dijkstra(&p.adjacency);
    // every start 3 edges off its true vertex (not on a base)
    let start: Vec<VertexId> = truth.iter().map(|&v| walk(&p.adjacency, v, 3)).collect();
    let field = |v: VertexId| isocorr::geodesic::dijkstra::single_source(&p.adjacency, v.0);
    let edge = 2.0 / nx as f64;
    for (s, t) in start.iter().zip(&truth) {
        assert!(field(*t)[s.idx()] >= 2.5 * edge, "start not displaced");
    }
    // Uniform weights under both schedules, and the default (Jacobi, local
    // weights). Gauss–Seidel with local weights ends two diagonal steps off
    // here: near matches alone leave a group's common shift free.
    for (schedule, weighting) in [
        (Schedule::Jacobi, Weighting::Uniform),
        (Schedule::GaussSeidel, Weighting::Uniform),
        (Schedule::Jacobi, Weighting::Local { width: 1.5 }),
    ] {
        let opts = RefineOptions {
            schedule,
            weighting,
            max_rounds: 20,
            min_relative_gain: 0.0,
            ..Default::default()
        };
        let r = refine(
            RefineInput {
                solver: &solver,
                target_bases: &sample.bases,
                target_geodesics: gs,
                source_geodesics: gs,
                start: &start,
                radius: sample.radius,
            },
            &opts,
            Parallelism::Rayon,
        );
        let errors: Vec<f64> = r
            .target_vertices
            .iter()
            .zip(&truth)
            .map(|(v, t)| field(*t)[v.idx()] / edge)
            .collect();
        let exact = errors.iter().filter(|&&e| e == 0.0).count();
        eprintln!("{schedule:?}, {weighting:?}: {exact}/{n} exact, errors (edges) {errors:?}");
        assert!(
            errors.iter().all(|&e| e <= 1.5),
            "{schedule:?}, {weighting:?}: a point is more than one edge off: {errors:?}"
        );
        // a translation of every point by one step keeps the distances
        // between interior points: next to the truth is as good as it gets
        let h = &r.objective_history;
        assert!(
            h[h.len() - 1] < 0.1 * h[0],
            "{schedule:?}, {weighting:?}: {h:?}"
        );
    }
}

#[test]
fn vertex_map_measures_equal_base_map_measures_when_no_point_moved() {
    for (a, b) in [(1, 4), (0, 3)] {
        let (ps, pt, m) = creature_match(a, b);
        let truth = GroundTruth::Identity;
        // landmarks: six source vertices in three mirror pairs (the verdict
        // itself does not matter here, only that both paths agree)
        let nv = ps.mesh.n_vertices() as u32;
        let landmarks = Landmarks {
            vertices: (0..6).map(|k| VertexId(k * (nv / 7) + 3)).collect(),
            mirror: vec![1, 0, 3, 2, 5, 4],
        };
        for map in [&m.em.many_to_one, &m.em.one_to_one, &m.spectral_baseline] {
            let base = m.measure(map, &ps, &pt, Some(&truth), Some(&landmarks));
            let points: Vec<VertexId> = map
                .pairs
                .iter()
                .map(|&(_, t)| m.target_sample.vertex(t))
                .collect();
            if map
                .pairs
                .iter()
                .enumerate()
                .any(|(k, p)| p.0 != BaseId(k as u32))
            {
                continue; // not one pair per source base in order (a one-to-one map with |S| > |T|)
            }
            let solver = pt.solver(Method::EdgeDijkstra);
            let d = map_distances(
                &solver,
                &m.target_sample.bases,
                &m.target_geodesics,
                &points,
                Parallelism::Rayon,
            );
            let vm = measures(
                (&ps, &pt, &m),
                &points,
                &d,
                &truth,
                Some(&landmarks),
                Parallelism::Rayon,
            );
            assert!(base.ground_truth.is_some() && base.flip.is_some());
            assert_eq!(vm, base, "creature {a}→{b}");
        }
        // and a refined map with no round (max_rounds 0) is its start
        let start = em_start(&m);
        let r = run(
            &pt,
            &m,
            &start,
            &RefineOptions {
                max_rounds: 0,
                ..Default::default()
            },
            Parallelism::Rayon,
        );
        assert_eq!(r.target_vertices, start);
        let vm = measures(
            (&ps, &pt, &m),
            &start,
            &r.target_distances,
            &truth,
            Some(&landmarks),
            Parallelism::Rayon,
        );
        assert_eq!(
            vm,
            m.measure(&m.em.many_to_one, &ps, &pt, Some(&truth), Some(&landmarks))
        );
    }
}

#[test]
fn refinement_and_its_measures_are_deterministic_for_1_and_2_threads() {
    let (ps, pt, m) = creature_match(2, 5);
    let start = em_start(&m);
    // the method's fields from the target bases, as the pipeline can keep them
    let solver = pt.solver(Method::EdgeDijkstra);
    let kept = BaseGeodesics {
        fields: BaseGeodesics::compute_with(
            &solver,
            &m.target_sample.bases,
            0.0,
            true,
            Parallelism::Rayon,
        )
        .fields,
        ..m.target_geodesics.clone()
    };
    for schedule in [Schedule::Jacobi, Schedule::GaussSeidel] {
        let opts = RefineOptions {
            schedule,
            ..Default::default()
        };
        let reference = run(&pt, &m, &start, &opts, Parallelism::Sequential);
        let ref_measures = measures(
            (&ps, &pt, &m),
            &reference.target_vertices,
            &reference.target_distances,
            &GroundTruth::Identity,
            None,
            Parallelism::Sequential,
        );
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let (r, meas, with_kept) = pool.install(|| {
                let r = run(&pt, &m, &start, &opts, Parallelism::Rayon);
                let meas = measures(
                    (&ps, &pt, &m),
                    &r.target_vertices,
                    &r.target_distances,
                    &GroundTruth::Identity,
                    None,
                    Parallelism::Rayon,
                );
                let with_kept = refine(
                    RefineInput {
                        solver: &solver,
                        target_bases: &m.target_sample.bases,
                        target_geodesics: &kept,
                        source_geodesics: &m.source_geodesics,
                        start: &start,
                        radius: m.radius(),
                    },
                    &opts,
                    Parallelism::Rayon,
                );
                (r, meas, with_kept)
            });
            let same = |a: &RefinedMap, b: &RefinedMap| {
                a.target_vertices == b.target_vertices
                    && a.d_iso_history == b.d_iso_history
                    && a.target_distances == b.target_distances
                    && a.rounds == b.rounds
            };
            assert!(same(&r, &reference), "{schedule:?}, {threads} threads");
            assert_eq!(meas, ref_measures, "{schedule:?}, {threads} threads");
            // kept base fields give the same map as computed ones, with fewer fields
            assert!(same(&with_kept, &reference), "{schedule:?}: kept fields");
            assert!(with_kept.fields_computed < reference.fields_computed);
        }
        assert!(reference.moved > 0, "{schedule:?}: nothing moved");
    }
}

/// D_grd (multiples of r) of a vertex map on a creature match (identity
/// truth).
fn d_grd(ps: &PreparedMesh, pt: &PreparedMesh, m: &Match, r: &RefinedMap) -> f64 {
    measures(
        (ps, pt, m),
        &r.target_vertices,
        &r.target_distances,
        &GroundTruth::Identity,
        None,
        Parallelism::Rayon,
    )
    .ground_truth
    .unwrap()
    .D_grd_r
}

#[test]
fn with_a_dense_map_the_refined_map_is_read_from_it_without_raising_d_iso() {
    for (a, b) in [(1, 4), (2, 5)] {
        let ps = PreparedMesh::new(creature(&Pose::numbered(a)), Parallelism::Rayon);
        let pt = PreparedMesh::new(creature(&Pose::numbered(b)), Parallelism::Rayon);
        let run_with = |dense: bool| {
            let opts = MatchOptions {
                keep_target_fields: true,
                dense: dense.then(Default::default),
                ..Default::default()
            };
            match_meshes(&ps, &pt, &opts, Parallelism::Rayon, &mut |_| {}).unwrap()
        };
        let (sparse, with_dense) = (run_with(false), run_with(true));
        let (r0, r1) = (
            sparse.refined.as_ref().unwrap(),
            with_dense.refined.as_ref().unwrap(),
        );
        let what = format!("creature {a}→{b}");
        // the distortion refinement is the same either way; only the dense
        // map's points replace it
        assert!(!r0.adopted, "{what}: no dense map, nothing to adopt");
        assert_eq!(r0.d_iso_history[0], r1.d_iso_history[0], "{what}");
        let dense = with_dense.dense.as_ref().unwrap();
        let at: Vec<VertexId> = with_dense
            .source_sample
            .bases
            .iter()
            .map(|&v| dense.target_of[v.idx()])
            .collect();
        assert!(
            r1.adopted,
            "{what}: the dense map's points were not adopted"
        );
        // the dense map's points, but for one point per polish move
        let differ = r1
            .target_vertices
            .iter()
            .zip(&at)
            .filter(|(a, b)| a != b)
            .count();
        assert!(differ <= r1.rounds, "{what}: {differ} > {}", r1.rounds);
        assert!(r1.d_iso() <= r1.d_iso_history[0], "{what}: {r1:?}");
        // its distances are the map's own, from scratch
        let solver = pt.solver(Method::EdgeDijkstra);
        let fresh = map_distances(
            &solver,
            &with_dense.target_sample.bases,
            &with_dense.target_geodesics,
            &r1.target_vertices,
            Parallelism::Rayon,
        );
        assert_eq!(r1.target_distances, fresh, "{what}");
        assert_eq!(
            r1.d_iso(),
            map_d_iso(&with_dense.source_geodesics, &fresh),
            "{what}"
        );
        // Not asserted: which is nearer the truth. On real pairs the dense
        // map's points are (docs/refine.md: D_grd median 0.153 r against
        // 0.334 r on 14 pairs); on this synthetic creature it goes both
        // ways (1→4 0.144 → 0.106 r, 2→5 0.110 → 0.129 r).
        let (g0, g1) = (
            d_grd(&ps, &pt, &sparse, r0),
            d_grd(&ps, &pt, &with_dense, r1),
        );
        eprintln!("{what}: refined D_grd {g0:.3} r, read from the dense map {g1:.3} r");
    }
}

/// `refine::adopt` of `candidate` from the EM start of `m`.
fn adopt_from_em(pt: &PreparedMesh, m: &Match, candidate: &[VertexId]) -> Option<RefinedMap> {
    let solver = pt.solver(Method::EdgeDijkstra);
    let start = em_start(m);
    let input = RefineInput {
        solver: &solver,
        target_bases: &m.target_sample.bases,
        target_geodesics: &m.target_geodesics,
        source_geodesics: &m.source_geodesics,
        start: &start,
        radius: m.radius(),
    };
    isocorr::refine::adopt(
        input,
        candidate,
        &RefineOptions::default(),
        Parallelism::Rayon,
    )
}

/// D_iso of one target point per source base of `m`, and the distances.
fn d_iso_of(pt: &PreparedMesh, m: &Match, points: &[VertexId]) -> (f64, Vec<f64>) {
    let solver = pt.solver(Method::EdgeDijkstra);
    let d = map_distances(
        &solver,
        &m.target_sample.bases,
        &m.target_geodesics,
        points,
        Parallelism::Rayon,
    );
    (map_d_iso(&m.source_geodesics, &d), d)
}

#[test]
fn a_candidate_that_would_raise_d_iso_is_not_adopted() {
    let (_, pt, m) = creature_match(1, 4);
    let start = em_start(&m);
    // scrambled: source base i on target base (i · 7) mod N_T, far above
    // the start's D_iso: no short polish reaches it
    let bases = &m.target_sample.bases;
    let scrambled: Vec<VertexId> = (0..start.len())
        .map(|i| bases[(i * 7) % bases.len()])
        .collect();
    assert!(adopt_from_em(&pt, &m, &scrambled).is_none());
    // the start itself is at most its own D_iso: adopted, nothing moved
    let same = adopt_from_em(&pt, &m, &start).unwrap();
    assert!(same.adopted);
    assert_eq!((same.moved, same.rounds), (0, 0));
    assert_eq!(same.target_vertices, start);
    assert_eq!(same.d_iso(), same.d_iso_history[0]);
}

#[test]
fn a_candidate_just_above_the_start_is_polished_under_it_by_few_moves() {
    let (_, pt, m) = creature_match(1, 4);
    let start = em_start(&m);
    let (start_d_iso, _) = d_iso_of(&pt, &m, &start);
    // the start with one point pushed a few edges away: D_iso rises a
    // little above the start's
    let adj = &pt.adjacency;
    let mut candidate = start.clone();
    let mut v = candidate[0];
    for _ in 0..3 {
        let (a, b) = (
            adj.offsets[v.idx()] as usize,
            adj.offsets[v.idx() + 1] as usize,
        );
        v = VertexId(*adj.neighbours[a..b].iter().max().unwrap());
    }
    candidate[0] = v;
    let (pushed_d_iso, _) = d_iso_of(&pt, &m, &candidate);
    assert!(
        pushed_d_iso > start_d_iso,
        "{pushed_d_iso} vs {start_d_iso}"
    );
    let r = adopt_from_em(&pt, &m, &candidate).expect("polished under the start's D_iso");
    assert!(r.adopted);
    assert!(r.d_iso() <= start_d_iso, "{} > {start_d_iso}", r.d_iso());
    assert_eq!(r.d_iso_history, vec![start_d_iso, r.d_iso()]);
    assert!(r.rounds >= 1);
    // one point per move, no more
    let differ = r
        .target_vertices
        .iter()
        .zip(&candidate)
        .filter(|(a, b)| a != b)
        .count();
    assert!(
        differ <= r.rounds,
        "{differ} points changed in {} moves",
        r.rounds
    );
    // its distances are the map's own
    assert_eq!(r.target_distances, d_iso_of(&pt, &m, &r.target_vertices).1);
}

#[test]
fn above_redo_up_to_a_refused_jacobi_round_ends_the_refinement() {
    // The same rounds as with the Gauss–Seidel redo up to the first
    // refused Jacobi round, where it stops: its histories are a prefix of
    // the redoing run's and it computes no more fields. Some start must
    // have a refused round, or the option is not exercised.
    let mut redone_somewhere = false;
    for (a, b) in [(1, 4), (2, 5)] {
        let (_, pt, m) = creature_match(a, b);
        let good = em_start(&m);
        let starts = [
            good.clone(),
            good.iter().map(|&v| walk(&pt.adjacency, v, 2)).collect(),
            good.iter().map(|&v| walk(&pt.adjacency, v, 4)).collect(),
        ];
        for weighting in [Weighting::Uniform, Weighting::Local { width: 1.5 }] {
            let always = RefineOptions {
                weighting,
                redo_up_to: usize::MAX,
                ..Default::default()
            };
            let never = RefineOptions {
                redo_up_to: 0,
                ..always.clone()
            };
            for (k, start) in starts.iter().enumerate() {
                let what = format!("creature {a}→{b}, {weighting:?}, start {k}");
                let with = run(&pt, &m, start, &always, Parallelism::Rayon);
                let without = run(&pt, &m, start, &never, Parallelism::Rayon);
                let h = without.d_iso_history.len();
                assert!(h <= with.d_iso_history.len(), "{what}");
                assert_eq!(without.d_iso_history[..], with.d_iso_history[..h], "{what}");
                assert!(without.fields_computed <= with.fields_computed, "{what}");
                // (time_ms aside)
                let key =
                    |r: &RefinedMap| (r.target_vertices.clone(), r.rounds_run, r.fields_computed);
                if key(&without) != key(&with) {
                    redone_somewhere = true;
                    assert!(
                        without.rounds < with.rounds
                            || without.fields_computed < with.fields_computed,
                        "{what}"
                    );
                }
            }
        }
    }
    assert!(redone_somewhere, "no start had a refused Jacobi round");
}
