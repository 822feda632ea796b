//! Measurements behind docs/dense.md (not a tutorial).
//!
//! ```text
//! cargo run --release -p isocorr --example dense_probe -- eigen MESH K [K…]
//! cargo run --release -p isocorr --example dense_probe -- dense SOURCE TARGET [GT]
//! ```
//!
//! `dense` seeds the dense map with the EM's many-to-one map and prints its
//! Princeton error on ≈ NEVAL (300) source vertices (fast marching), beside
//! the sparse map spread by nearest base. Options by environment: K0, K,
//! STEP, SAMPLES, MU, SWEEPS, B, RK, RTOP, RSTEP, RSAMPLES (the ZoomOut
//! restart), TOL, B, SHIFT, STRICT (the eigen-solve: tolerance, block,
//! shift, pairs held to the tolerance), LAP (cotan | idt | auto: the
//! Laplacian; also read by `eigen`).
//!
//! ```text
//! cargo run --release -p isocorr --example dense_probe -- sweep SUBSET.csv [PEER_DIR]
//! ```
//!
//! `sweep` runs the dense map (options from the environment, as `dense`)
//! on every row of an eval manifest (name, source, target, ground_truth;
//! `$ISOCORR_DATA/` resolved as `isocorr eval` does), seeded exactly as
//! `match --dense` seeds it (the EM many-to-one map after the dense
//! tie-break; SEEDS=refined | runner-up for the others), cached in
//! SEEDS_DIR (default /tmp/dense_probe_seeds7) so that variants are
//! compared on the same seeds, and prints its Princeton mean over all
//! vertices (the eval's `dense_measures`, fast-marching truth) beside a
//! peer's map from PEER_DIR/<name>/dense.csv and the number of vertices
//! where it differs from the pipeline's own dense map (0 at the defaults),
//! then the medians. VARIANTS="refined,em/k0=15,…" (seed kind, then
//! `/key=value` overrides: k0, full, bij, mu, step, samples, sweeps, and
//! the ZoomOut restart's rk, rtop, rstep, rsamples; the descriptor fit's
//! wks, lmk, ne, wks2, also env WKS, LMK, NE, WKS2; the seed kind `self`
//! seeds every vertex with the default run's dense map) also
//! runs those dense maps from the same spectra and prints each one's score
//! with three unsupervised criteria (target area covered, faces keeping
//! their orientation, mean edge-length change).

use isocorr::dense::coarse::{coarse_eigenpairs, CoarseOptions};
use isocorr::dense::eigen::{relative_residuals, smallest_eigenpairs, EigenMethod, EigenOptions};
use isocorr::dense::laplacian::{laplacian_of, LaplacianKind};
use isocorr::dense::{dense_map, DenseOptions, Nearest};
use isocorr::eval::GroundTruth;
use isocorr::geometry::Adjacency;
use isocorr::mesh::io::read_mesh;
use isocorr::mesh::VertexId;
use isocorr::mesh::{LoadOptions, TriMesh};
use isocorr::pipeline::{match_meshes, MatchOptions, PreparedMesh};
use isocorr::Parallelism;
use rayon::prelude::*;
use std::time::Instant;

fn load(path: &str) -> TriMesh {
    match read_mesh(path.as_ref(), &LoadOptions::default()) {
        Ok(loaded) => loaded.mesh,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(3);
        }
    }
}

/// LAP=cotan or LAP=idt (intrinsic Delaunay); unset: the default.
fn lap_kind() -> LaplacianKind {
    match std::env::var("LAP").as_deref() {
        Ok("cotan") => LaplacianKind::Cotan,
        Ok("idt") => LaplacianKind::IntrinsicDelaunay,
        Ok("auto") => LaplacianKind::Auto,
        _ => DenseOptions::default().laplacian,
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

fn eigen(args: &[String]) {
    let mesh = load(&args[0]);
    let t = Instant::now();
    let lap = laplacian_of(&mesh, lap_kind());
    let t_lap = ms(t);
    let b: usize = env("B", EigenOptions::default().block_size);
    for k in args[1..].iter().map(|s| s.parse::<usize>().unwrap()) {
        let opts = EigenOptions {
            block_size: b,
            tolerance: env("TOL", EigenOptions::default().tolerance),
            shift: env("SHIFT", EigenOptions::default().shift),
            strict_pairs: env("STRICT", 0),
            ..Default::default()
        };
        let t = Instant::now();
        let e = if env("COARSE", 0) == 1 {
            let pos: Vec<[f64; 3]> = lap
                .vertices
                .iter()
                .map(|v| mesh.positions[v.idx()])
                .collect();
            coarse_eigenpairs(&lap, &pos, k, opts.shift, &coarse_opts()).unwrap()
        } else {
            smallest_eigenpairs(&lap, k, &opts).unwrap()
        };
        let t_e = ms(t);
        let worst = relative_residuals(&lap, &e)
            .into_iter()
            .fold(0.0f64, f64::max);
        let mut ortho: f64 = 0.0;
        for a in 0..k {
            for c in 0..=a {
                let g: f64 = (0..lap.n_active())
                    .map(|i| e.vectors[(i, a)] * lap.mass[i] * e.vectors[(i, c)])
                    .sum();
                ortho = ortho.max((g - if a == c { 1.0 } else { 0.0 }).abs());
            }
        }
        eprintln!("M-orthonormality error {ortho:.1e}");
        println!(
            "{} V={} k={k} b={b}: laplacian {t_lap:.0} ms, eigen {t_e:.0} ms {:.0?}, basis {}, est {:.1e}, true residual {worst:.1e}, λ·A/4π [1]={:.3} [k-1]={:.3}",
            args[0],
            mesh.n_vertices(),
            e.timings_ms,
            e.basis_dim,
            e.residual_estimate,
            e.values[1] * lap.area() / (4.0 * std::f64::consts::PI),
            e.values[k - 1] * lap.area() / (4.0 * std::f64::consts::PI),
        );
    }
}

/// Princeton error (geodesic on the target / sqrt(target area)) of `map`
/// on a deterministic subsample of about `n` source vertices with truth.
fn princeton(
    source: &TriMesh,
    target: &TriMesh,
    truth: &GroundTruth,
    maps: &[&[VertexId]],
    n: usize,
) -> Vec<f64> {
    let adj = Adjacency::from_mesh(target);
    let area = isocorr::geometry::surface_area(target);
    let referenced = source.referenced();
    let picks: Vec<usize> = (0..source.n_vertices())
        .filter(|&v| referenced[v] && truth.target_of(VertexId(v as u32)).is_some())
        .collect();
    let stride = (picks.len() / n).max(1);
    let picks: Vec<usize> = picks.into_iter().step_by(stride).collect();
    let fm = isocorr::geodesic::fast_marching::FastMarching::new(target);
    let sums: Vec<Vec<f64>> = picks
        .par_iter()
        .map_init(
            isocorr::geodesic::fast_marching::FmmWorkspace::new,
            |ws, &v| {
                let t = truth.target_of(VertexId(v as u32)).unwrap();
                let f = fm.field(&adj, ws, t.0);
                maps.iter().map(|m| f[m[v].idx()]).collect()
            },
        )
        .collect();
    for i in 0..maps.len() {
        let mut e: Vec<f64> = sums.iter().map(|s| s[i] / area.sqrt()).collect();
        e.sort_by(f64::total_cmp);
        eprintln!(
            "map {i}: median {:.4}, p90 {:.4}, share > 0.1: {:.3}, max {:.3}",
            e[e.len() / 2],
            e[e.len() * 9 / 10],
            e.iter().filter(|&&x| x > 0.1).count() as f64 / e.len() as f64,
            e[e.len() - 1]
        );
    }
    (0..maps.len())
        .map(|i| sums.iter().map(|s| s[i]).sum::<f64>() / sums.len() as f64 / area.sqrt())
        .collect()
}

fn env<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// Coarse-space options from the environment (CS, CR, CX, CTOL, CIT).
fn coarse_opts() -> CoarseOptions {
    let d = CoarseOptions::default();
    CoarseOptions {
        samples: env("CS", d.samples),
        radius: env("CR", d.radius),
        extra: env("CX", d.extra),
        tolerance: env("CTOL", d.tolerance),
        max_iterations: env("CIT", d.max_iterations),
    }
}

fn dense(args: &[String]) {
    let (source, target) = (load(&args[0]), load(&args[1]));
    let truth = match args.get(2) {
        Some(gt) => GroundTruth::from_file(gt.as_ref(), &source, &target).unwrap(),
        None => GroundTruth::Identity,
    };
    let t = Instant::now();
    let (ps, pt) = (
        PreparedMesh::new(source.clone(), Parallelism::Rayon),
        PreparedMesh::new(target.clone(), Parallelism::Rayon),
    );
    let m = match_meshes(
        &ps,
        &pt,
        &MatchOptions::default(),
        Parallelism::Rayon,
        &mut |_| {},
    )
    .expect("match");
    let match_ms = ms(t);
    let seeds = m.vertex_map(&m.em.many_to_one).pairs;
    let d = DenseOptions::default();
    let opts = DenseOptions {
        full_steps: env("FULL", d.full_steps),
        restart_k: env("RK", d.restart_k),
        restart_top: env("RTOP", d.restart_top),
        restart_step: env("RSTEP", d.restart_step),
        restart_samples: env("RSAMPLES", d.restart_samples),
        bijective: env("BIJ", 0) == 1,
        k_init: env("K0", d.k_init),
        k_final: env("K", d.k_final),
        step: env("STEP", d.step),
        samples: env("SAMPLES", d.samples),
        commutativity: env("MU", d.commutativity),
        descriptor_weight: env("WKS", d.descriptor_weight),
        landmark_weight: env("LMK", d.landmark_weight),
        descriptor_energies: env("NE", d.descriptor_energies),
        second_start_descriptor_weight: env("WKS2", d.second_start_descriptor_weight),
        sweeps: env("SWEEPS", d.sweeps),
        laplacian: lap_kind(),
        nearest: if env("EXACT", 0) == 1 {
            Nearest::Exact
        } else {
            Nearest::Descent
        },
        eigen: EigenOptions {
            block_size: env("B", d.eigen.block_size),
            shift: env("SHIFT", d.eigen.shift),
            tolerance: env("TOL", d.eigen.tolerance),
            strict_pairs: env("STRICT", d.eigen.strict_pairs),
            method: if env("COARSE", 0) == 1 {
                EigenMethod::Coarse(coarse_opts())
            } else {
                EigenMethod::Lanczos
            },
            ..d.eigen
        },
    };
    let t = Instant::now();
    let dm = dense_map(&source, &target, &seeds, &opts, Parallelism::Rayon).expect("dense");
    let dense_ms = ms(t);
    // baseline: each source vertex takes the target of its nearest source
    // base's match (nearest on the edge graph)
    let adj_s = Adjacency::from_mesh(&source);
    let bases: Vec<u32> = seeds.iter().map(|p| p.0 .0).collect();
    let (_, label) = isocorr::geodesic::dijkstra::multi_source(&adj_s, &bases);
    let baseline: Vec<VertexId> = label
        .iter()
        .map(|&l| seeds.get(l as usize).map_or(VertexId(0), |p| p.1))
        .collect();
    let n_eval = env("NEVAL", 300usize);
    let err = princeton(
        &source,
        &target,
        &truth,
        &[&dm.target_of, &baseline],
        n_eval,
    );
    let tm = dm.timings_ms;
    println!(
        "{} -> {}: seeds {} k {}..{} step {} samples {} mu {}: dense {:.4} (nearest-base {:.4}) | match {match_ms:.0} ms, dense {dense_ms:.0} ms = lap {:.0} + eigen {:.0} (basis {:?}) + zoomout {:.0} + nearest {:.0}",
        args[0], args[1], dm.seeds_used, opts.k_init, opts.k_final, opts.step, opts.samples, opts.commutativity,
        err[0], err[1], tm.laplacian, tm.eigen, dm.eigen_basis, tm.zoomout, tm.nearest
    );
}

/// faer's own Krylov–Schur (`matrix_free::eigen::partial_self_adjoint_eigen`)
/// on the same shift-invert operator, for the eigen table in docs/dense.md.
#[derive(Debug)]
struct FaerOp(isocorr::dense::eigen::ShiftInvert, usize);

impl faer::matrix_free::LinOp<f64> for FaerOp {
    fn apply_scratch(&self, _cols: usize, _par: faer::Par) -> faer::dyn_stack::StackReq {
        faer::dyn_stack::StackReq::EMPTY
    }
    fn nrows(&self) -> usize {
        self.1
    }
    fn ncols(&self) -> usize {
        self.1
    }
    fn apply(
        &self,
        mut out: faer::MatMut<'_, f64>,
        rhs: faer::MatRef<'_, f64>,
        _par: faer::Par,
        _stack: &mut faer::dyn_stack::MemStack,
    ) {
        out.copy_from(rhs);
        let mut mem = self.0.workspace(rhs.ncols());
        self.0.apply_in_place(out, &mut mem);
    }
    fn conj_apply(
        &self,
        out: faer::MatMut<'_, f64>,
        rhs: faer::MatRef<'_, f64>,
        par: faer::Par,
        stack: &mut faer::dyn_stack::MemStack,
    ) {
        self.apply(out, rhs, par, stack)
    }
}

fn faer_eigen(args: &[String]) {
    use faer::matrix_free::eigen::{
        partial_self_adjoint_eigen, partial_self_adjoint_eigen_scratch, PartialEigenParams,
    };
    let mesh = load(&args[0]);
    let lap = laplacian_of(&mesh, lap_kind());
    let n = lap.n_active();
    for k in args[1..].iter().map(|s| s.parse::<usize>().unwrap()) {
        let t = Instant::now();
        let sigma = 4.0 * std::f64::consts::PI / lap.area();
        let op = FaerOp(
            isocorr::dense::eigen::ShiftInvert::new(&lap, sigma).unwrap(),
            n,
        );
        let mut vecs = faer::Mat::<f64>::zeros(n, k);
        let mut vals = vec![0.0; k];
        let v0 = faer::Col::<f64>::from_fn(n, |i| ((i * 7919) % 1000) as f64 / 1000.0 - 0.5);
        let params = PartialEigenParams {
            max_dim: env("MAXDIM", 2 * k),
            ..Default::default()
        };
        let mut mem = faer::dyn_stack::MemBuffer::new(partial_self_adjoint_eigen_scratch(
            &op,
            k,
            faer::Par::Seq,
            params,
        ));
        let info = partial_self_adjoint_eigen(
            vecs.as_mut(),
            &mut vals,
            &op,
            v0.as_ref(),
            env("TOL", 1e-8),
            faer::Par::Seq,
            faer::dyn_stack::MemStack::new(&mut mem),
            params,
        );
        let t_e = ms(t);
        // back to W φ = λ M φ, ascending, for the residual check
        let mut order: Vec<usize> = (0..k).collect();
        order.sort_by(|&a, &b| vals[b].total_cmp(&vals[a]));
        let values: Vec<f64> = order.iter().map(|&j| 1.0 / vals[j] - sigma).collect();
        let vectors = faer::Mat::from_fn(n, k, |i, j| vecs[(i, order[j])] / lap.mass[i].sqrt());
        let e = isocorr::dense::eigen::Eigenpairs {
            values,
            vectors,
            basis_dim: params.max_dim,
            residual_estimate: 0.0,
            timings_ms: Default::default(),
        };
        let worst = relative_residuals(&lap, &e)
            .into_iter()
            .fold(0.0f64, f64::max);
        println!(
            "faer Krylov–Schur {} k={k} max_dim={}: {t_e:.0} ms, converged {}, true residual {worst:.1e}, λ·A/4π [k-1]={:.3}",
            args[0],
            params.max_dim,
            info.n_converged_eigen,
            e.values[k - 1] * lap.area() / (4.0 * std::f64::consts::PI),
        );
    }
}

/// The pipeline's dense-map seeds of a pair, cached in SEEDS_DIR (default
/// /tmp/dense_probe_seeds7): `match --dense` with default options, then
/// the EM many-to-one map it seeded the dense map with (after the dense
/// tie-break), as `match` does. SEEDS=refined reads the refined points
/// instead (the dense map at the bases, polished), SEEDS=runner-up the
/// runner-up hypothesis' EM map (the chosen one's when there is none).
/// The pipeline's own dense map is cached beside (`NAME.pipe.txt`).
fn pipeline_seeds(name: &str, source: &TriMesh, target: &TriMesh) -> Vec<(VertexId, VertexId)> {
    let dir = std::path::PathBuf::from(env("SEEDS_DIR", "/tmp/dense_probe_seeds7".to_string()));
    let kind = env("SEEDS", "em".to_string());
    let file = |k: &str| dir.join(format!("{name}.{k}.txt"));
    let read = |path: &std::path::Path| -> Option<Vec<(VertexId, VertexId)>> {
        let text = std::fs::read_to_string(path).ok()?;
        Some(
            text.lines()
                .map(|l| {
                    let mut it = l.split_whitespace().map(|x| x.parse::<u32>().unwrap());
                    (VertexId(it.next().unwrap()), VertexId(it.next().unwrap()))
                })
                .collect(),
        )
    };
    if let Some(s) = read(&file(&kind)) {
        return s;
    }
    let (ps, pt) = (
        PreparedMesh::new(source.clone(), Parallelism::Rayon),
        PreparedMesh::new(target.clone(), Parallelism::Rayon),
    );
    let opts = MatchOptions {
        dense: Some(DenseOptions::default()),
        ..MatchOptions::default()
    };
    let m = match_meshes(&ps, &pt, &opts, Parallelism::Rayon, &mut |_| {}).expect("match");
    let em = m.vertex_map(&m.em.many_to_one).pairs;
    let refined: Vec<(VertexId, VertexId)> = match &m.refined {
        Some(r) => m
            .source_sample
            .bases
            .iter()
            .copied()
            .zip(r.target_vertices.iter().copied())
            .collect(),
        None => em.clone(),
    };
    let runner = m.confidence.runner_up.as_ref().map_or(em.clone(), |r| {
        m.vertex_map(&m.hypotheses[r.index].em.many_to_one).pairs
    });
    let pipe: Vec<(VertexId, VertexId)> = m
        .dense
        .as_ref()
        .unwrap()
        .target_of
        .iter()
        .enumerate()
        .map(|(s, &t)| (VertexId(s as u32), t))
        .collect();
    std::fs::create_dir_all(&dir).unwrap();
    for (k, seeds) in [
        ("em", &em),
        ("refined", &refined),
        ("runner-up", &runner),
        ("pipe", &pipe),
    ] {
        let text: String = seeds
            .iter()
            .map(|(s, t)| format!("{} {}\n", s.0, t.0))
            .collect();
        std::fs::write(file(k), text).unwrap();
    }
    read(&file(&kind)).unwrap()
}

fn dense_options() -> DenseOptions {
    let d = DenseOptions::default();
    DenseOptions {
        k_init: env("K0", d.k_init),
        k_final: env("K", d.k_final),
        step: env("STEP", d.step),
        samples: env("SAMPLES", d.samples),
        full_steps: env("FULL", d.full_steps),
        restart_k: env("RK", d.restart_k),
        restart_top: env("RTOP", d.restart_top),
        restart_step: env("RSTEP", d.restart_step),
        restart_samples: env("RSAMPLES", d.restart_samples),
        bijective: env("BIJ", 0) == 1,
        commutativity: env("MU", d.commutativity),
        descriptor_weight: env("WKS", d.descriptor_weight),
        landmark_weight: env("LMK", d.landmark_weight),
        descriptor_energies: env("NE", d.descriptor_energies),
        second_start_descriptor_weight: env("WKS2", d.second_start_descriptor_weight),
        sweeps: env("SWEEPS", d.sweeps),
        laplacian: lap_kind(),
        nearest: if env("EXACT", 0) == 1 {
            Nearest::Exact
        } else {
            Nearest::Descent
        },
        eigen: EigenOptions {
            block_size: env("B", d.eigen.block_size),
            shift: env("SHIFT", d.eigen.shift),
            tolerance: env("TOL", d.eigen.tolerance),
            strict_pairs: env("STRICT", d.eigen.strict_pairs),
            ..d.eigen
        },
    }
}

fn sweep(args: &[String]) {
    use isocorr::eval::{dense_evaluation, read_dense_map, DenseMeasureOptions, DenseTruth};
    use isocorr::geodesic::{GeodesicSolver, Method};
    let manifest = std::path::Path::new(&args[0]);
    let peer = args.get(1).map(std::path::PathBuf::from);
    let data = std::path::PathBuf::from(
        std::env::var("ISOCORR_DATA").unwrap_or_else(|_| "../shared/data".to_string()),
    );
    let resolve = |cell: &str| match cell.strip_prefix("$ISOCORR_DATA/") {
        Some(rest) => data.join(rest),
        None => manifest.parent().unwrap().join(cell),
    };
    let text = std::fs::read_to_string(manifest).unwrap();
    let mut lines = text
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'));
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (cn, cs, ct, cg) = (
        col("name"),
        col("source"),
        col("target"),
        col("ground_truth"),
    );
    let opts = dense_options();
    eprintln!("{opts:?}");
    let (mut ours, mut theirs) = (Vec::new(), Vec::new());
    let mut cpu_total = 0.0;
    for line in lines {
        let cells: Vec<&str> = line.split(',').collect();
        let name = cells[cn];
        let (source, target) = (
            load(resolve(cells[cs]).to_str().unwrap()),
            load(resolve(cells[ct]).to_str().unwrap()),
        );
        let truth = match cells[cg] {
            "identity" => GroundTruth::Identity,
            f => GroundTruth::from_file(&resolve(f), &source, &target).unwrap(),
        };
        let mut seeds = pipeline_seeds(name, &source, &target);
        if env("PEER_SEEDS", 0) == 1 {
            // every source vertex with the peer's target: how well our
            // spectra reproduce the peer's map (K0 = K, MU = 0)
            let map = read_dense_map(
                &peer.as_ref().unwrap().join(name).join("dense.csv"),
                source.n_vertices(),
                target.n_vertices(),
            )
            .unwrap();
            seeds = map
                .iter()
                .enumerate()
                .map(|(s, &t)| (VertexId(s as u32), t))
                .collect();
        }
        let cpu0 = cpu_seconds();
        let t = Instant::now();
        let dm = dense_map(&source, &target, &seeds, &opts, Parallelism::Rayon).expect("dense");
        let dense_ms = ms(t);
        let cpu = cpu_seconds() - cpu0;
        cpu_total += cpu;
        // VARIANTS="em/k0=30,refined,…": more dense maps from the same
        // spectra, each scored and printed with the unsupervised criteria
        let variants = env("VARIANTS", String::new());
        let variant_maps: Vec<(String, Vec<VertexId>)> = if variants.is_empty() {
            Vec::new()
        } else {
            let sp = isocorr::dense::spectra(&source, &target, &opts, Parallelism::Rayon).unwrap();
            variants
                .split(',')
                .map(|v| {
                    let mut parts = v.split('/');
                    let kind = parts.next().unwrap();
                    let mut o = opts;
                    for kv in parts {
                        let (key, val) = kv.split_once('=').unwrap_or((kv, "1"));
                        match key {
                            "k0" => o.k_init = val.parse().unwrap(),
                            "full" => o.full_steps = val.parse().unwrap(),
                            "rk" => o.restart_k = val.parse().unwrap(),
                            "rtop" => o.restart_top = val.parse().unwrap(),
                            "rstep" => o.restart_step = val.parse().unwrap(),
                            "rsamples" => o.restart_samples = val.parse().unwrap(),
                            "bij" => o.bijective = val == "1",
                            "mu" => o.commutativity = val.parse().unwrap(),
                            "wks" => o.descriptor_weight = val.parse().unwrap(),
                            "lmk" => o.landmark_weight = val.parse().unwrap(),
                            "ne" => o.descriptor_energies = val.parse().unwrap(),
                            "wks2" => o.second_start_descriptor_weight = val.parse().unwrap(),
                            "step" => o.step = val.parse().unwrap(),
                            "samples" => o.samples = val.parse().unwrap(),
                            "sweeps" => o.sweeps = val.parse().unwrap(),
                            _ => panic!("variant key {key}"),
                        }
                    }
                    // "self": every vertex with the base run's dense map
                    // (a second ZoomOut from the first one's result)
                    let seeds = if kind == "self" {
                        dm.target_of
                            .iter()
                            .enumerate()
                            .map(|(s, &t)| (VertexId(s as u32), t))
                            .collect()
                    } else {
                        std::env::set_var("SEEDS", kind);
                        let s = pipeline_seeds(name, &source, &target);
                        std::env::remove_var("SEEDS");
                        s
                    };
                    let d = isocorr::dense::dense_map_from(
                        &sp,
                        &source,
                        &target,
                        &seeds,
                        &o,
                        Parallelism::Rayon,
                    )
                    .unwrap();
                    (v.to_string(), d.target_of)
                })
                .collect()
        };
        let adj = Adjacency::from_mesh(&target);
        let solver = GeodesicSolver::new(Method::FastMarching, &target, &adj);
        let on = DenseTruth {
            target: &target,
            solver: &solver,
            truth: &truth,
            target_area: isocorr::geometry::surface_area(&target),
            target_diameter: 1.0,
            radius: 1.0,
        };
        let quiet = env("HIST", 0) == 0;
        let score = |map: &[VertexId]| {
            let (m, errs) = dense_evaluation(
                map,
                &source,
                &on,
                &DenseMeasureOptions::default(),
                Parallelism::Rayon,
            )
            .unwrap();
            if !quiet {
                // the error's shape: quantiles of error / sqrt(area)
                let a = on.target_area.sqrt();
                let mut e: Vec<f64> = errs.iter().flatten().map(|x| x / a).collect();
                e.sort_by(f64::total_cmp);
                let q = |f: f64| e[((e.len() - 1) as f64 * f) as usize];
                eprintln!(
                    "  {name}: q25 {:.4} median {:.4} q75 {:.4} q90 {:.4} q99 {:.4} max {:.3}; share 0: {:.3}",
                    q(0.25),
                    q(0.5),
                    q(0.75),
                    q(0.9),
                    q(0.99),
                    q(1.0),
                    e.iter().filter(|&&x| x == 0.0).count() as f64 / e.len() as f64
                );
            }
            m.unwrap().ground_truth.princeton_mean
        };
        let e = score(&dm.target_of);
        // the pipeline's own dense map (cached with the seeds): the probe
        // reproduces it when the options are the defaults
        let same_as_pipe = {
            let dir =
                std::path::PathBuf::from(env("SEEDS_DIR", "/tmp/dense_probe_seeds7".to_string()));
            std::fs::read_to_string(dir.join(format!("{name}.pipe.txt")))
                .ok()
                .map(|t| {
                    t.lines()
                        .zip(&dm.target_of)
                        .filter(|(l, v)| l.split_whitespace().nth(1) != Some(&v.0.to_string()))
                        .count()
                })
        };
        let p = peer.as_ref().and_then(|dir| {
            // the peer's score, cached beside the seeds
            let cache =
                std::path::PathBuf::from(env("SEEDS_DIR", "/tmp/dense_probe_seeds".to_string()))
                    .join(format!("{name}.peer"));
            if let Some(v) = std::fs::read_to_string(&cache)
                .ok()
                .and_then(|s| s.trim().parse::<f64>().ok())
                .filter(|_| quiet)
            {
                return Some(v);
            }
            // no peer map for this pair: no score
            let map = read_dense_map(
                &dir.join(name).join("dense.csv"),
                source.n_vertices(),
                target.n_vertices(),
            )
            .ok()?;
            let v = score(&map);
            std::fs::write(&cache, format!("{v}\n")).unwrap();
            Some(v)
        });
        let tm = dm.timings_ms;
        println!(
            "{name:20} V {:6} seeds {:3} ours {e:.4} peer {} (≠pipe {}) | dense {dense_ms:.0} ms (cpu {cpu:.2} s) = lap {:.0} + eigen {:.0} + zoomout {:.0} + nearest {:.0}",
            source.n_vertices(),
            dm.seeds_used,
            p.map_or("-".to_string(), |p| format!("{p:.4}{}", if e <= p { " WIN" } else { "" })),
            same_as_pipe.map_or("-".to_string(), |n| n.to_string()),
            tm.laplacian,
            tm.eigen,
            tm.zoomout,
            tm.nearest
        );
        if let Some(two) = dm.two_starts {
            println!(
                "  START {name} {:?} edge {:.6} {:.6}",
                two.start, two.edge_change[0], two.edge_change[1]
            );
        }
        for (v, map) in
            std::iter::once(("base".to_string(), dm.target_of.clone())).chain(variant_maps)
        {
            if variants.is_empty() {
                break;
            }
            let e = score(&map);
            let c = criteria(&source, &target, &map);
            println!(
                "  VAR {name} {v} {e:.5} coverage {:.4} handed {:.4} edge {:.4}",
                c.0, c.1, c.2
            );
        }
        ours.push(e);
        if let Some(p) = p {
            theirs.push(p);
        }
    }
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        }
    };
    let wins = ours.iter().zip(&theirs).filter(|(a, b)| a <= b).count();
    println!(
        "median ours {:.4} peer {:.4}; ours <= peer on {wins}/{}; mean ours {:.4}; dense cpu total {cpu_total:.1} s",
        median(&ours),
        if theirs.is_empty() { f64::NAN } else { median(&theirs) },
        ours.len(),
        ours.iter().sum::<f64>() / ours.len() as f64
    );
}

/// Unsupervised scores of a dense map (no ground truth): the share of the
/// target area its image covers (mixed Voronoi areas of the distinct
/// targets hit), the share of source faces keeping their orientation, and
/// the mean |image edge length − edge length| over source edges / mean
/// source edge length.
fn criteria(source: &TriMesh, target: &TriMesh, map: &[VertexId]) -> (f64, f64, f64) {
    let at = isocorr::geometry::mixed_voronoi_areas(target);
    let mut hit = vec![false; target.n_vertices()];
    for t in map {
        hit[t.idx()] = true;
    }
    let cover = at
        .iter()
        .zip(&hit)
        .filter(|(_, &h)| h)
        .map(|(a, _)| a)
        .sum::<f64>()
        / at.iter().sum::<f64>();
    let (ns, _) = isocorr::geometry::oriented_vertex_normals(source);
    let (nt, _) = isocorr::geometry::oriented_vertex_normals(target);
    let handed =
        isocorr::dense::select::dense_handedness(source, &ns, target, &nt, map).unwrap_or(0.0);
    let edge = isocorr::dense::select::mean_edge_length_change(source, target, map);
    (cover, handed, edge)
}

/// User + system CPU seconds of this process so far (all threads).
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // fields after the parenthesised command: utime is the 14th field
    let rest = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

/// `idt MESH…`: edges with a negative cotan weight before and after the
/// intrinsic Delaunay flips, the flip count and both Laplacians' times.
fn idt(args: &[String]) {
    use isocorr::dense::intrinsic::IntrinsicMesh;
    for path in args {
        let mesh = load(path);
        let t = Instant::now();
        let _ = laplacian_of(&mesh, LaplacianKind::Cotan);
        let t_cot = ms(t);
        let t = Instant::now();
        let (_, stats) = isocorr::dense::intrinsic::intrinsic_delaunay_laplacian(&mesh);
        let t_idt = ms(t);
        let t = Instant::now();
        let (_, share, flipped) = isocorr::dense::intrinsic::auto_laplacian(&mesh);
        let t_auto = ms(t);
        // negative weights on interior edges (a boundary edge has one
        // cotangent and is never flipped, so it may stay negative)
        let neg = |m: &IntrinsicMesh| {
            let mut sides = vec![0u8; m.n_edges()];
            for h in 0..m.tail.len() {
                if m.next[h] != u32::MAX {
                    sides[h / 2] += 1;
                }
            }
            let w = m.edge_weights();
            (0..m.n_edges())
                .filter(|&e| w[e] < 0.0 && sides[e] == 2)
                .count()
        };
        let (before, after) = match IntrinsicMesh::from_mesh(&mesh) {
            Ok(mut m) => {
                let b = neg(&m);
                let _ = m.flip_to_delaunay();
                (b, neg(&m))
            }
            Err(_) => (0, 0),
        };
        println!(
            "{path} V={} E={} negative weights (interior edges) {before} -> {after}, flips {}, fallback {:?}; laplacian cotan {t_cot:.1} ms, intrinsic {t_idt:.1} ms; negative share {share:.4}, auto {} {t_auto:.1} ms",
            mesh.n_vertices(),
            stats.edges,
            stats.flips,
            stats.fallback,
            if flipped { "intrinsic" } else { "cotan" }
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("eigen") => eigen(&args[1..]),
        Some("dense") => dense(&args[1..]),
        Some("faer") => faer_eigen(&args[1..]),
        Some("sweep") => sweep(&args[1..]),
        Some("idt") => idt(&args[1..]),
        _ => {
            eprintln!("usage: dense_probe eigen MESH K [K…]");
            std::process::exit(2);
        }
    }
}
