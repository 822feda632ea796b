//! One E-step and one assignment at a given N on a real pair (issue 12):
//! the blocked SIMD E-step against the plain one (same result, checked),
//! on one thread and on all, and the assignment of that cost matrix, which
//! is written to OUT (raw little-endian f64, row-major, rows × cols after
//! two u64) for SciPy's `linear_sum_assignment` to solve the same matrix.
//!
//! ```text
//! cargo run --release -p isocorr --example em_probe -- SOURCE TARGET BASES OUT
//! cargo run --release -p isocorr --example em_probe -- --e-step NS NT REPS
//! ```
//!
//! `--e-step` times only the E-step, on one thread, on random planar
//! geodesics of NS and NT points under a complete many-to-one map (the
//! shape of EM's E-steps at NS bases, without preparing a mesh pair):
//! best of REPS, and the plain E-step once to check the result.

use isocorr::assign::min_cost_assignment;
use isocorr::em::{distortion_cost, distortion_cost_plain, refine_fixed, Sums};
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::LoadOptions;
use isocorr::pipeline::PreparedMesh;
use isocorr::sampling::Spacing;
use isocorr::spectral::{align_signs, embed, initial_cost, nearest_neighbour_map};
use isocorr::Parallelism;
use std::io::Write;
use std::time::Instant;

fn best_of(reps: usize, mut f: impl FnMut()) -> f64 {
    (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .fold(f64::INFINITY, f64::min)
}

/// Distances between `n` pseudo-random points of the unit square, over
/// 1.5 (in [0, 1], like normalised geodesics).
fn planar_geodesics(n: usize, seed: u64) -> isocorr::geodesic::BaseGeodesics {
    let mut s = seed;
    let mut rnd = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let pts: Vec<[f64; 2]> = (0..n).map(|_| [rnd(), rnd()]).collect();
    let normalised = pts
        .iter()
        .flat_map(|p| {
            pts.iter()
                .map(move |q| (p[0] - q[0]).hypot(p[1] - q[1]) / 1.5)
        })
        .collect();
    isocorr::geodesic::BaseGeodesics {
        n,
        normalised,
        diameter: 1.0,
        fields: None,
    }
}

fn e_step_only(args: &[String]) {
    let [ns, nt, reps] = args else {
        eprintln!("usage: em_probe --e-step NS NT REPS");
        std::process::exit(2);
    };
    let (ns, nt, reps): (usize, usize, usize) = (
        ns.parse().expect("NS"),
        nt.parse().expect("NT"),
        reps.parse().expect("REPS"),
    );
    let (gs, gt) = (planar_geodesics(ns, 1), planar_geodesics(nt, 2));
    let pairs: Vec<(usize, usize)> = (0..ns).map(|i| (i, (i * 7 + 3) % nt)).collect();
    let mut cost = None;
    let ms = best_of(reps, || {
        cost = Some(distortion_cost(&gs, &gt, &pairs, Parallelism::Sequential))
    });
    let terms = (ns * nt * ns) as f64;
    println!(
        "E-step {ns} x {nt}, |phi| {ns}: {ms:.0} ms on one thread ({:.2e} |a - b| per second)",
        terms / ms * 1e3
    );
    if std::env::var_os("EM_PROBE_CHECK").is_some() {
        let plain = distortion_cost_plain(&gs, &gt, &pairs);
        assert_eq!(cost.as_ref(), Some(&plain), "fast and plain E-steps differ");
        println!("same as the plain E-step");
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("--e-step") {
        return e_step_only(&args[1..]);
    }
    let [a, b, n, out] = args.as_slice() else {
        eprintln!("usage: em_probe SOURCE TARGET BASES OUT");
        std::process::exit(2);
    };
    let n: usize = n.parse().expect("BASES is a number");
    let load = |p: &str| {
        let m = read_mesh(p.as_ref(), &LoadOptions::default())
            .expect("mesh")
            .mesh;
        PreparedMesh::new(m, Parallelism::Rayon)
    };
    let (ps, pt) = (load(a), load(b));
    let ss = ps.sample(Spacing::Bases(n)).expect("sample");
    let st = pt.sample(Spacing::Radius(ss.radius)).expect("sample");
    let (gs, gt) = (
        ps.base_geodesics(&ss, false, Parallelism::Rayon),
        pt.base_geodesics(&st, false, Parallelism::Rayon),
    );
    let opts = Default::default();
    let (es, et) = (embed(&gs, &opts).unwrap(), embed(&gt, &opts).unwrap());
    let t = Instant::now();
    let al = align_signs(&es, &et);
    let t_align = t.elapsed().as_secs_f64() * 1e3;
    let map = nearest_neighbour_map(&initial_cost(&es, &et, &al.signs));
    let pairs: Vec<(usize, usize)> = map.iter().copied().enumerate().collect();
    let mut cost = None;
    let fast1 = best_of(3, || {
        cost = Some(distortion_cost(&gs, &gt, &pairs, Parallelism::Sequential))
    });
    let fast2 = best_of(3, || {
        cost = Some(distortion_cost(&gs, &gt, &pairs, Parallelism::Rayon))
    });
    let mut plain = None;
    let plain1 = best_of(1, || plain = Some(distortion_cost_plain(&gs, &gt, &pairs)));
    let cost = cost.unwrap();
    assert_eq!(Some(&cost), plain.as_ref(), "fast and plain E-steps differ");
    let terms = (gs.n * gt.n * pairs.len()) as f64;
    let mut ours = Vec::new();
    let lsap = best_of(3, || {
        ours = min_cost_assignment(&cost).unwrap();
    });
    // the crate our solver reproduces, on the same matrix
    let mut theirs = Vec::new();
    let lsap_crate = best_of(3, || {
        let (r, c) = lsap::solve(cost.rows, cost.cols, &cost.data, false).unwrap();
        theirs = r.into_iter().zip(c).collect();
    });
    theirs.sort_unstable();
    assert_eq!(ours, theirs, "the assignment differs from lsap's");
    println!(
        "N {}×{}  E-step: plain 1 thread {plain1:.1} ms, blocked SIMD 1 thread {fast1:.1} ms ({:.2} G|a-b|/s), all threads {fast2:.1} ms; assignment {lsap:.1} ms (the lsap crate {lsap_crate:.1} ms, same pairs); align_signs (64 patterns) {t_align:.1} ms",
        gs.n,
        gt.n,
        terms / fast1 / 1e6
    );
    // the greedy refinement from the E-step cost's row minima, the SIMD
    // sums against the scalar loop
    let start: Vec<usize> = (0..cost.rows).map(|i| cost.argmin_in_row(i)).collect();
    let greedy = |simd: bool| {
        let mut map = start.clone();
        let t = Instant::now();
        let sums = if simd { Sums::Simd } else { Sums::Scalar };
        let sweeps = refine_fixed(
            &gs,
            &gt,
            &ss.neighbourhoods,
            &st.neighbourhoods,
            &mut map,
            &[],
            100,
            sums,
        );
        (t.elapsed().as_secs_f64() * 1e3, map, sweeps)
    };
    let mut times = [f64::INFINITY; 2];
    for _ in 0..3 {
        let (a, ma, sa) = greedy(true);
        let (b, mb, sb) = greedy(false);
        assert_eq!((ma, sa), (mb, sb), "the greedy maps differ");
        times = [times[0].min(a), times[1].min(b)];
    }
    println!(
        "greedy from the row minima: SIMD sums {:.1} ms, scalar loop {:.1} ms (same map and sweeps)",
        times[0], times[1]
    );
    let mut f = std::io::BufWriter::new(std::fs::File::create(out).expect("OUT"));
    f.write_all(&(cost.rows as u64).to_le_bytes()).unwrap();
    f.write_all(&(cost.cols as u64).to_le_bytes()).unwrap();
    for x in &cost.data {
        f.write_all(&x.to_le_bytes()).unwrap();
    }
}
