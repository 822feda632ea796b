//! Ground-truth error of a **dense** map (one target vertex for every
//! source vertex) over all source vertices whose true target is known:
//! the Princeton measures (Kim, Lipman, Funkhouser 2011) and D_grd, as
//! for the sparse maps, but per vertex instead of per base.
//!
//! **Direction.** A dense map is `target_of[source_vertex] =
//! target_vertex`, one entry per source vertex (the layout of
//! `maps.dense` in result.json and of `--dense MAP.csv`). pyFM's `p2p_21`
//! is indexed the other way round: it gives, for each vertex of its mesh
//! 2, a vertex of its mesh 1; so a pyFM map from source to target is the
//! `p2p_21` of a model built as `FunctionalMapping(target, source)`.
//!
//! **The error** of source vertex v is the geodesic distance on the target,
//! under the truth solver, from v's true target t*(v) to its matched
//! vertex `target_of[v]`, measured from t*(v) (fast marching is not
//! exactly symmetric; any all-fields computation of the same quantity
//! agrees bit for bit).
//!
//! **Exact and affordable.** One full field per vertex would cost V full
//! runs (minutes on a 25K mesh). A good map's errors are small, so each
//! error is found by a truncated run from t*(v) that stops when the
//! matched vertex is accepted ([`GeodesicSolver::distance_within`]), at the
//! cost of a ball of that radius. Runs are cut at the near radius
//! [`PRINCETON_CURVE_MAX`] · √area: every vertex not reached by then
//! (a *far* vertex) has an error above every threshold of the Princeton
//! curve, so the curve and the ≤ 0.05/0.10/0.25 shares are exact whatever
//! happens next. Far errors (a flipped map has thousands) each need a ball
//! about as large as the mesh; up to [`DenseMeasureOptions::max_far_fields`]
//! of them are measured exactly, beyond that a deterministic uniform
//! subsample of that many stands for them in the mean and the maximum
//! ([`DenseMeasures::far_sampled`] < [`DenseMeasures::far_vertices`] says
//! so, and the maximum is then a lower bound).

use super::{GroundTruth, GroundTruthMeasures, PRINCETON_CURVE_MAX};
use crate::geodesic::{GeodesicSolver, Method};
use crate::mesh::{TriMesh, VertexId};
use crate::Parallelism;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// How [`dense_measures`] spends its time on far vertices.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DenseMeasureOptions {
    /// Far vertices (error above `PRINCETON_CURVE_MAX` · √area) measured
    /// exactly at most; when more are far, this many, spread uniformly over
    /// them in source order, stand for all in the mean and the maximum.
    /// `None`: every far vertex exactly. Default 2000, measured on a
    /// flipped map of TOSCA cat0 → cat2 (27 894 vertices, 13 602 far;
    /// bench `dense_measures`): 32 CPU s instead of 89 exactly, the same
    /// Princeton mean to four digits (0.2852). A good map has no far
    /// vertex and costs well under a second (0.05 s for the truth moved
    /// one edge).
    pub max_far_fields: Option<usize>,
}

impl Default for DenseMeasureOptions {
    fn default() -> Self {
        DenseMeasureOptions {
            max_far_fields: Some(2000),
        }
    }
}

/// The target side a dense map is measured on.
#[derive(Debug, Clone, Copy)]
pub struct DenseTruth<'a> {
    /// The target mesh (its positions bound errors from below).
    pub target: &'a TriMesh,
    /// The truth solver on `target` (its method is recorded).
    pub solver: &'a GeodesicSolver<'a>,
    /// The true target of each source vertex.
    pub truth: &'a GroundTruth,
    /// The target's surface area (Princeton errors are divided by its
    /// square root).
    pub target_area: f64,
    /// The target diameter D_grd is divided by (the method's diameter of
    /// the target, so that dense and sparse D_grd share units).
    pub target_diameter: f64,
    /// Sampling radius r as a fraction of the diameter (D_grd_r = D_grd / r).
    pub radius: f64,
}

/// Ground-truth measures of a dense map, and how they were computed.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DenseMeasures {
    /// The measures, over all evaluated source vertices
    /// (`evaluated_pairs` = vertices).
    #[serde(flatten)]
    pub ground_truth: GroundTruthMeasures,
    /// Source vertices (the map's length).
    pub source_vertices: usize,
    /// Source vertices used by faces with a known true target, whose
    /// matched vertex is reachable from it (estimated from the sample when
    /// far vertices were sampled; else exact).
    pub evaluated_vertices: usize,
    /// Of those with a known truth, vertices whose matched vertex lies in
    /// another component of the target (no error; counted in the sample
    /// only, when far vertices were sampled).
    pub unreachable_vertices: usize,
    /// The truth solver.
    pub truth_geodesic: Method,
    /// Near radius, as a Princeton error (error / √area): errors up to it
    /// come from truncated runs, and the curve and shares are exact.
    pub near_radius: f64,
    /// Vertices whose error is above the near radius.
    pub far_vertices: usize,
    /// Far vertices whose error was measured: all of them (`far_exact`),
    /// or a uniform subsample that stands for the rest in the mean and the
    /// maximum (then `d_grd_max` is a lower bound).
    pub far_sampled: usize,
    /// `far_sampled == far_vertices`: every measure is exact.
    pub far_exact: bool,
}

/// A dense map that does not fit its meshes.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DenseMapError {
    /// Not one entry per source vertex.
    #[error("the dense map has {found} entries, the source has {expected} vertices (one target vertex per source vertex, in source order)")]
    Length {
        /// Source vertices.
        expected: usize,
        /// Entries of the map.
        found: usize,
    },
    /// A target vertex beyond the target mesh.
    #[error("source vertex {source_vertex} is mapped to target vertex {target_vertex}, but the target has {n} vertices")]
    OutOfRange {
        /// The source vertex.
        source_vertex: usize,
        /// Its target.
        target_vertex: usize,
        /// Target vertices.
        n: usize,
    },
    /// A target vertex that no face of the target uses: not a point of the
    /// surface (e.g. of a component dropped on load), so no geodesic error.
    #[error("source vertex {source_vertex} is mapped to target vertex {target_vertex}, which no face of the target uses")]
    Unreferenced {
        /// The source vertex.
        source_vertex: usize,
        /// Its target.
        target_vertex: usize,
    },
}

/// A dense map file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum DenseMapFileError {
    /// Unreadable file.
    #[error("{}: cannot read dense map: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A line is not `source_vertex,target_vertex` with the next source.
    #[error("{}: line {line}: {what}, found {text:?}", path.display())]
    BadLine {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What rule broke.
        what: String,
        /// The line.
        text: String,
    },
    /// The map does not fit the meshes.
    #[error("{}: {error}", path.display())]
    Map {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        error: DenseMapError,
    },
}

/// Check that `target_of` has one target vertex per source vertex, each
/// within the target's `n_target` vertices.
pub fn check_dense_map(
    target_of: &[VertexId],
    n_source: usize,
    n_target: usize,
) -> Result<(), DenseMapError> {
    if target_of.len() != n_source {
        return Err(DenseMapError::Length {
            expected: n_source,
            found: target_of.len(),
        });
    }
    match target_of.iter().position(|t| t.idx() >= n_target) {
        Some(v) => Err(DenseMapError::OutOfRange {
            source_vertex: v,
            target_vertex: target_of[v].idx(),
            n: n_target,
        }),
        None => Ok(()),
    }
}

/// Read a dense map file: `source_vertex,target_vertex` lines (0-based;
/// commas or whitespace), one per source vertex in source order (line k
/// names source vertex k); a non-numeric header line, `#` comments and
/// blank lines are skipped. Refused, naming the file and line: a line that
/// is not two indices, a source vertex out of order, and a map whose
/// length or target vertices do not fit (`n_source`, `n_target`).
pub fn read_dense_map(
    path: &Path,
    n_source: usize,
    n_target: usize,
) -> Result<Vec<VertexId>, DenseMapFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| DenseMapFileError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |line: usize, what: String, text: &str| DenseMapFileError::BadLine {
        path: path.to_path_buf(),
        line,
        what,
        text: text.to_string(),
    };
    let mut map = Vec::with_capacity(n_source);
    let mut header_allowed = true;
    for (i, l) in text.lines().enumerate() {
        let content = l.split('#').next().unwrap_or("").replace(',', " ");
        let toks: Vec<&str> = content.split_whitespace().collect();
        if toks.is_empty() {
            continue;
        }
        let nums: Vec<Option<u64>> = toks.iter().map(|t| t.parse::<u64>().ok()).collect();
        if header_allowed && nums.iter().all(Option::is_none) {
            header_allowed = false;
            continue;
        }
        header_allowed = false;
        let [Some(s), Some(t)] = nums[..] else {
            return Err(bad(
                i + 1,
                "expected two vertex indices 'source_vertex,target_vertex'".into(),
                l,
            ));
        };
        if s != map.len() as u64 {
            return Err(bad(
                i + 1,
                format!(
                    "source vertex {s} where {} was expected (one line per source vertex, in source order)",
                    map.len()
                ),
                l,
            ));
        }
        if t > u32::MAX as u64 {
            return Err(DenseMapFileError::Map {
                path: path.to_path_buf(),
                error: DenseMapError::OutOfRange {
                    source_vertex: s as usize,
                    target_vertex: t as usize,
                    n: n_target,
                },
            });
        }
        map.push(VertexId(t as u32));
    }
    check_dense_map(&map, n_source, n_target).map_err(|error| DenseMapFileError::Map {
        path: path.to_path_buf(),
        error,
    })?;
    Ok(map)
}

/// The error of one vertex, as far as it is known after its truncated run.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Near {
    /// Unknown truth or a vertex no face uses: not evaluated.
    Skip,
    /// Error within the near radius (raw length).
    Error(f64),
    /// Beyond the near radius.
    Far,
}

/// Ground-truth measures of the dense map `target_of` (length =
/// `source.n_vertices()`, `target_of[v]` = target vertex of source vertex
/// v) over every source vertex used by faces with a known true target, in
/// the units of [`GroundTruthMeasures`] (see the module doc for how).
/// `Ok(None)` when no vertex could be evaluated. Identical for any thread
/// count.
pub fn dense_measures(
    target_of: &[VertexId],
    source: &TriMesh,
    on: &DenseTruth,
    opts: &DenseMeasureOptions,
    par: Parallelism,
) -> Result<Option<DenseMeasures>, DenseMapError> {
    dense_evaluation(target_of, source, on, opts, par).map(|e| e.0)
}

/// [`dense_measures`] and the error of every source vertex (raw geodesic
/// distance on the target; `None` where the truth is unknown, the matched
/// vertex unreachable, or a far vertex was not among those sampled).
#[allow(clippy::type_complexity)]
pub fn dense_evaluation(
    target_of: &[VertexId],
    source: &TriMesh,
    on: &DenseTruth,
    opts: &DenseMeasureOptions,
    par: Parallelism,
) -> Result<(Option<DenseMeasures>, Vec<Option<f64>>), DenseMapError> {
    let n_target = on.solver.n_vertices();
    assert_eq!(
        on.target.n_vertices(),
        n_target,
        "the truth solver is of another mesh"
    );
    check_dense_map(target_of, source.n_vertices(), n_target)?;
    let used_by_faces = on.target.referenced();
    if let Some(v) = target_of.iter().position(|t| !used_by_faces[t.idx()]) {
        return Err(DenseMapError::Unreferenced {
            source_vertex: v,
            target_vertex: target_of[v].idx(),
        });
    }
    let scale = on.target_area.sqrt();
    // a hair above the curve's end so that rounding cannot call a vertex
    // with error / scale ≤ PRINCETON_CURVE_MAX far
    let near_limit = PRINCETON_CURVE_MAX * scale * (1.0 + 1e-9);
    let used = source.referenced();
    let truth_of = |v: usize| {
        on.truth
            .target_of(VertexId(v as u32))
            .filter(|t| used[v] && t.idx() < n_target)
    };
    let pos = &on.target.positions;
    let near = |ws: &mut _, v: usize| match truth_of(v) {
        None => Near::Skip,
        // both solvers are never below the straight line (to rounding, see
        // fast_marching's tests), so a vertex that far away in space is far
        // without a run: a flipped map's far vertices cost nothing here
        Some(t) if straight(pos[t.idx()], pos[target_of[v].idx()]) * (1.0 - 1e-9) > near_limit => {
            Near::Far
        }
        Some(t) => match on.solver.distance_within(ws, t, target_of[v], near_limit) {
            Some(d) => Near::Error(d),
            None => Near::Far,
        },
    };
    let near: Vec<Near> = map_vertices(on.solver, (0..target_of.len()).collect(), par, near);
    let far: Vec<usize> = (0..near.len()).filter(|&v| near[v] == Near::Far).collect();
    let sampled: Vec<usize> = match opts.max_far_fields {
        Some(cap) if far.len() > cap => (0..cap).map(|i| far[i * far.len() / cap]).collect(),
        _ => far.clone(),
    };
    let far_errors: Vec<Option<f64>> = map_vertices(on.solver, sampled.clone(), par, |ws, v| {
        let t = truth_of(v).expect("a far vertex has a truth");
        on.solver
            .distance_within(ws, t, target_of[v], f64::INFINITY)
    });
    let near_errors: Vec<f64> = near
        .iter()
        .filter_map(|n| match n {
            Near::Error(e) => Some(*e),
            _ => None,
        })
        .collect();
    let far_found: Vec<f64> = far_errors.iter().flatten().copied().collect();
    // each sampled far vertex stands for `weight` far vertices
    let weight = if far_errors.is_empty() {
        0.0
    } else {
        far.len() as f64 / far_errors.len() as f64
    };
    let mut per_vertex: Vec<Option<f64>> = near
        .iter()
        .map(|n| match n {
            Near::Error(e) => Some(*e),
            _ => None,
        })
        .collect();
    for (&v, e) in sampled.iter().zip(&far_errors) {
        per_vertex[v] = *e;
    }
    let evaluated = near_errors.len() as f64 + weight * far_found.len() as f64;
    if evaluated == 0.0 {
        return Ok((None, per_vertex));
    }
    let mean =
        (near_errors.iter().sum::<f64>() + weight * far_found.iter().sum::<f64>()) / evaluated;
    let max = near_errors
        .iter()
        .chain(&far_found)
        .copied()
        .fold(0.0, f64::max);
    // far errors are above every threshold of the curve
    let share = |x: f64| near_errors.iter().filter(|&&e| e / scale <= x).count() as f64 / evaluated;
    let diam = on.target_diameter;
    let ground_truth = GroundTruthMeasures::from_errors(
        evaluated.round() as usize,
        (mean, max),
        (diam, on.radius, scale),
        share,
    );
    Ok((
        Some(DenseMeasures {
            ground_truth,
            source_vertices: target_of.len(),
            evaluated_vertices: evaluated.round() as usize,
            unreachable_vertices: far_errors.len() - far_found.len(),
            truth_geodesic: on.solver.method(),
            near_radius: PRINCETON_CURVE_MAX,
            far_vertices: far.len(),
            far_sampled: far_errors.len(),
            far_exact: far_errors.len() == far.len(),
        }),
        per_vertex,
    ))
}

fn straight(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// `f(workspace, v)` for each of `vertices`, in their order, on one thread
/// or on rayon's pool (each thread its own workspace): the same values
/// either way, since each is computed alone.
fn map_vertices<T: Send>(
    solver: &GeodesicSolver,
    vertices: Vec<usize>,
    par: Parallelism,
    f: impl Fn(&mut crate::geodesic::BallWorkspace, usize) -> T + Sync,
) -> Vec<T> {
    match par {
        Parallelism::Sequential => {
            let mut ws = solver.ball_workspace();
            vertices.into_iter().map(|v| f(&mut ws, v)).collect()
        }
        Parallelism::Rayon => vertices
            .into_par_iter()
            .map_init(|| solver.ball_workspace(), |ws, v| f(ws, v))
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geodesic::distance_fields_with;
    use crate::geometry::{surface_area, Adjacency};
    use crate::synth;

    /// A deterministic pseudo-random sequence (splitmix64).
    fn random(seed: u64, n: usize, below: usize) -> Vec<usize> {
        let mut x = seed;
        (0..n)
            .map(|_| {
                x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
                let mut z = x;
                z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
                z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
                ((z ^ (z >> 31)) % below as u64) as usize
            })
            .collect()
    }

    /// The measures the slow way: one full field from every true target.
    fn brute_force(
        map: &[VertexId],
        mesh: &TriMesh,
        solver: &GeodesicSolver,
        truth: &GroundTruth,
        diam: f64,
        radius: f64,
    ) -> GroundTruthMeasures {
        let used = mesh.referenced();
        let vs: Vec<usize> = (0..map.len())
            .filter(|&v| used[v] && truth.target_of(VertexId(v as u32)).is_some())
            .collect();
        let sources: Vec<VertexId> = vs
            .iter()
            .map(|&v| truth.target_of(VertexId(v as u32)).unwrap())
            .collect();
        let fields = distance_fields_with(solver, &sources, Parallelism::Rayon);
        let errors: Vec<f64> = vs
            .iter()
            .zip(&fields)
            .map(|(&v, f)| f[map[v].idx()])
            .collect();
        let scale = surface_area(mesh).sqrt();
        let n = errors.len() as f64;
        let mean = errors.iter().sum::<f64>() / n;
        let max = errors.iter().copied().fold(0.0, f64::max);
        let share = |x: f64| errors.iter().filter(|&&e| e / scale <= x).count() as f64 / n;
        GroundTruthMeasures {
            evaluated_pairs: errors.len(),
            D_grd: mean / diam,
            d_grd_max: max / diam,
            D_grd_r: mean / diam / radius,
            d_grd_max_r: max / diam / radius,
            princeton_mean: mean / scale,
            princeton_le_005: share(0.05),
            princeton_le_010: share(0.10),
            princeton_le_025: share(0.25),
            princeton_curve: (0..=25)
                .map(|k| (k as f64 / 100.0, share(k as f64 / 100.0)))
                .collect(),
        }
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
    }

    fn assert_close(got: &GroundTruthMeasures, want: &GroundTruthMeasures, what: &str) {
        assert_eq!(got.evaluated_pairs, want.evaluated_pairs, "{what}");
        for (name, g, w) in [
            ("D_grd", got.D_grd, want.D_grd),
            ("d_grd_max", got.d_grd_max, want.d_grd_max),
            ("D_grd_r", got.D_grd_r, want.D_grd_r),
            ("princeton_mean", got.princeton_mean, want.princeton_mean),
        ] {
            assert!(close(g, w), "{what}: {name} {g} vs {w}");
        }
        // the shares are counts over the same exact errors
        assert_eq!(got.princeton_le_005, want.princeton_le_005, "{what}");
        assert_eq!(got.princeton_le_010, want.princeton_le_010, "{what}");
        assert_eq!(got.princeton_le_025, want.princeton_le_025, "{what}");
        assert_eq!(got.princeton_curve, want.princeton_curve, "{what}");
    }

    /// A map: every third vertex random, the others the
    /// truth moved along a few edges (so both near and far vertices).
    fn mixed_map(mesh: &TriMesh, adj: &Adjacency) -> Vec<VertexId> {
        let n = mesh.n_vertices();
        let r = random(7, n, n);
        (0..n)
            .map(|v| {
                if v % 3 == 0 {
                    return VertexId(r[v] as u32);
                }
                let mut u = v;
                for step in 0..(v % 4) {
                    let (nb, _) = adj.row(u);
                    u = nb[(r[v] + step) % nb.len()] as usize;
                }
                VertexId(u as u32)
            })
            .collect()
    }

    #[test]
    fn equals_one_full_field_per_vertex_for_both_solvers() {
        // (small: the brute force runs one full field per vertex)
        let mesh = synth::uv_sphere(1.0, 20, 40);
        let adj = Adjacency::from_mesh(&mesh);
        let map = mixed_map(&mesh, &adj);
        let truth = GroundTruth::Identity;
        let area = surface_area(&mesh);
        for method in Method::ALL {
            let solver = GeodesicSolver::new(method, &mesh, &adj);
            let on = DenseTruth {
                target: &mesh,
                solver: &solver,
                truth: &truth,
                target_area: area,
                target_diameter: std::f64::consts::PI,
                radius: 0.07,
            };
            let exact = DenseMeasureOptions {
                max_far_fields: None,
            };
            let got = dense_measures(&map, &mesh, &on, &exact, Parallelism::Rayon)
                .unwrap()
                .unwrap();
            let want = brute_force(&map, &mesh, &solver, &truth, std::f64::consts::PI, 0.07);
            assert_close(&got.ground_truth, &want, method.name());
            assert!(got.far_exact && got.far_sampled == got.far_vertices);
            // a third of the map is random: many far vertices, many near
            assert!(
                got.far_vertices > mesh.n_vertices() / 6,
                "{}",
                got.far_vertices
            );
            assert!(got.ground_truth.princeton_le_025 > 0.5);
            assert_eq!(got.truth_geodesic, method);
            assert_eq!(
                (got.source_vertices, got.evaluated_vertices),
                (mesh.n_vertices(), mesh.n_vertices())
            );
        }
    }

    #[test]
    fn sampling_far_vertices_keeps_the_curve_exact_and_says_so() {
        let mesh = synth::uv_sphere(1.0, 30, 60);
        let adj = Adjacency::from_mesh(&mesh);
        let map = mixed_map(&mesh, &adj);
        let solver = GeodesicSolver::new(Method::FastMarching, &mesh, &adj);
        let truth = GroundTruth::Identity;
        let on = DenseTruth {
            target: &mesh,
            solver: &solver,
            truth: &truth,
            target_area: surface_area(&mesh),
            target_diameter: 2.5,
            radius: 0.07,
        };
        let exact = dense_measures(
            &map,
            &mesh,
            &on,
            &DenseMeasureOptions {
                max_far_fields: None,
            },
            Parallelism::Rayon,
        )
        .unwrap()
        .unwrap();
        let opts = DenseMeasureOptions {
            max_far_fields: Some(200),
        };
        let sampled = dense_measures(&map, &mesh, &on, &opts, Parallelism::Rayon)
            .unwrap()
            .unwrap();
        assert_eq!(sampled.far_vertices, exact.far_vertices);
        assert_eq!((sampled.far_sampled, sampled.far_exact), (200, false));
        let (g, e) = (&sampled.ground_truth, &exact.ground_truth);
        assert_eq!(g.princeton_curve, e.princeton_curve);
        assert_eq!(g.princeton_le_025, e.princeton_le_025);
        assert!(g.d_grd_max <= e.d_grd_max);
        // the sampled mean is an estimate of the exact one (measured: within 1 %)
        let rel = (g.princeton_mean - e.princeton_mean).abs() / e.princeton_mean;
        assert!(rel < 0.05, "{} vs {}", g.princeton_mean, e.princeton_mean);
        assert!(rel > 0.0, "the sample was not used");
        // and deterministic for any thread count
        for threads in [1, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let again =
                pool.install(|| dense_measures(&map, &mesh, &on, &opts, Parallelism::Rayon));
            assert_eq!(again.unwrap().unwrap(), sampled, "{threads} threads");
        }
        let seq = dense_measures(&map, &mesh, &on, &opts, Parallelism::Sequential);
        assert_eq!(seq.unwrap().unwrap(), sampled);
    }

    #[test]
    fn the_truth_itself_scores_zero() {
        let mesh = synth::uv_sphere(1.0, 16, 32);
        let adj = Adjacency::from_mesh(&mesh);
        let solver = GeodesicSolver::new(Method::FastMarching, &mesh, &adj);
        // a table truth: vertex v ↔ the vertex opposite in longitude order
        let n = mesh.n_vertices();
        let t: Vec<usize> = (0..n).map(|v| (v * 7 + 3) % n).collect();
        let truth = GroundTruth::Table(t.iter().map(|&x| Some(VertexId(x as u32))).collect());
        let map: Vec<VertexId> = t.iter().map(|&x| VertexId(x as u32)).collect();
        let on = DenseTruth {
            target: &mesh,
            solver: &solver,
            truth: &truth,
            target_area: surface_area(&mesh),
            target_diameter: std::f64::consts::PI,
            radius: 0.07,
        };
        let m = dense_measures(&map, &mesh, &on, &Default::default(), Parallelism::Rayon)
            .unwrap()
            .unwrap();
        assert_eq!(m.ground_truth.princeton_mean, 0.0);
        assert_eq!(m.ground_truth.d_grd_max, 0.0);
        assert_eq!(m.ground_truth.princeton_le_005, 1.0);
        assert!(m.ground_truth.princeton_curve.iter().all(|p| p.1 == 1.0));
        assert_eq!((m.far_vertices, m.evaluated_vertices), (0, n));
        // unknown truth is left out, and no truth at all gives None
        let mut partial = truth.clone();
        if let GroundTruth::Table(tab) = &mut partial {
            tab[5] = None;
        }
        let on_partial = DenseTruth {
            truth: &partial,
            ..on
        };
        let m = dense_measures(
            &map,
            &mesh,
            &on_partial,
            &Default::default(),
            Parallelism::Rayon,
        );
        assert_eq!(m.unwrap().unwrap().evaluated_vertices, n - 1);
        let none = GroundTruth::Table(vec![None; n]);
        let on_none = DenseTruth { truth: &none, ..on };
        let m = dense_measures(
            &map,
            &mesh,
            &on_none,
            &Default::default(),
            Parallelism::Rayon,
        );
        assert_eq!(m.unwrap(), None);
    }

    #[test]
    fn a_shift_on_a_plane_grid_gives_the_closed_form_error() {
        // cells cx × cy; each vertex (i, j) is sent k columns to the right,
        // clamped at the last column: error (min(i + k, nx) − i) · cx
        // exactly, as fast marching is exact on a plane
        let (nx, ny, w, h, k) = (50usize, 10usize, 4.0, 1.0, 3usize);
        let mesh = synth::plane_grid(nx, ny, w, h);
        let adj = Adjacency::from_mesh(&mesh);
        let solver = GeodesicSolver::new(Method::FastMarching, &mesh, &adj);
        let idx = |i: usize, j: usize| j * (nx + 1) + i;
        let mut map = vec![VertexId(0); mesh.n_vertices()];
        for j in 0..=ny {
            for i in 0..=nx {
                map[idx(i, j)] = VertexId(idx((i + k).min(nx), j) as u32);
            }
        }
        let cx = w / nx as f64;
        let per_row: f64 = (0..=nx).map(|i| ((i + k).min(nx) - i) as f64 * cx).sum();
        let mean = per_row / (nx + 1) as f64;
        let truth = GroundTruth::Identity;
        let on = DenseTruth {
            target: &mesh,
            solver: &solver,
            truth: &truth,
            target_area: w * h,
            target_diameter: (w * w + h * h).sqrt(),
            radius: 0.1,
        };
        let m = dense_measures(&map, &mesh, &on, &Default::default(), Parallelism::Rayon)
            .unwrap()
            .unwrap();
        let g = &m.ground_truth;
        let scale = (w * h).sqrt();
        assert!((g.princeton_mean - mean / scale).abs() < 1e-12, "{g:?}");
        assert!((g.d_grd_max - k as f64 * cx / on.target_diameter).abs() < 1e-12);
        assert!((g.D_grd_r - mean / on.target_diameter / 0.1).abs() < 1e-12);
        // errors are 0, cx, 2cx or 3cx (Princeton 0, 0.04, 0.08, 0.12):
        // the shares count the columns within each
        let share = |e: usize| {
            (0..=nx).filter(|&i| (i + k).min(nx) - i <= e).count() as f64 / (nx + 1) as f64
        };
        assert_eq!(g.princeton_le_005, share(1));
        assert_eq!(g.princeton_le_010, share(2));
        assert_eq!(g.princeton_le_025, 1.0);
        assert_eq!(m.far_vertices, 0);
    }

    #[test]
    fn a_map_that_does_not_fit_is_refused() {
        let mesh = synth::plane_grid(3, 3, 1.0, 1.0);
        let adj = Adjacency::from_mesh(&mesh);
        let solver = GeodesicSolver::new(Method::FastMarching, &mesh, &adj);
        let truth = GroundTruth::Identity;
        let on = DenseTruth {
            target: &mesh,
            solver: &solver,
            truth: &truth,
            target_area: 1.0,
            target_diameter: 1.5,
            radius: 0.1,
        };
        let short = vec![VertexId(0); 15];
        assert_eq!(
            dense_measures(&short, &mesh, &on, &Default::default(), Parallelism::Rayon),
            Err(DenseMapError::Length {
                expected: 16,
                found: 15
            })
        );
        let mut far = vec![VertexId(0); 16];
        far[9] = VertexId(16);
        assert_eq!(
            dense_measures(&far, &mesh, &on, &Default::default(), Parallelism::Rayon),
            Err(DenseMapError::OutOfRange {
                source_vertex: 9,
                target_vertex: 16,
                n: 16
            })
        );
    }

    #[test]
    fn a_target_vertex_no_face_uses_is_refused() {
        // the grid plus a loose vertex 16 on the target side: a map onto it
        // has no geodesic error, so it must not vanish from the mean
        let source = synth::plane_grid(3, 3, 1.0, 1.0);
        let mut target = source.clone();
        target.positions.push([9.0, 9.0, 0.0]);
        let adj = Adjacency::from_mesh(&target);
        let solver = GeodesicSolver::new(Method::FastMarching, &target, &adj);
        let truth = GroundTruth::Identity;
        let on = DenseTruth {
            target: &target,
            solver: &solver,
            truth: &truth,
            target_area: 1.0,
            target_diameter: 1.5,
            radius: 0.1,
        };
        let mut map: Vec<VertexId> = (0..16).map(VertexId).collect();
        assert!(
            dense_measures(&map, &source, &on, &Default::default(), Parallelism::Rayon).is_ok()
        );
        map[5] = VertexId(16);
        assert_eq!(
            dense_measures(&map, &source, &on, &Default::default(), Parallelism::Rayon),
            Err(DenseMapError::Unreferenced {
                source_vertex: 5,
                target_vertex: 16
            })
        );
    }

    #[test]
    fn dense_map_files_are_read_in_source_order_and_refused_with_their_line() {
        let dir = std::env::temp_dir().join(format!("isocorr-dense-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let read = |name: &str, text: &str| {
            let p = dir.join(name);
            std::fs::write(&p, text).unwrap();
            read_dense_map(&p, 3, 5)
        };
        let ok = read(
            "ok.csv",
            "source_vertex,target_vertex\n0,4\n# c\n1,0\n2 2\n",
        )
        .unwrap();
        assert_eq!(ok, vec![VertexId(4), VertexId(0), VertexId(2)]);
        let err = |name: &str, text: &str| read(name, text).unwrap_err().to_string();
        let e = err("order.csv", "0,1\n2,1\n1,1\n");
        assert!(
            e.contains("order.csv: line 2: source vertex 2 where 1"),
            "{e}"
        );
        let e = err("bad.csv", "0,1\n1,x\n2,1\n");
        assert!(
            e.contains("bad.csv: line 2: expected two vertex indices"),
            "{e}"
        );
        let e = err("short.csv", "0,1\n1,1\n");
        assert!(
            e.contains("short.csv: the dense map has 2 entries, the source has 3"),
            "{e}"
        );
        let e = err("range.csv", "0,1\n1,5\n2,1\n");
        assert!(
            e.contains("source vertex 1 is mapped to target vertex 5"),
            "{e}"
        );
        let e = err("three.csv", "0,1,2\n");
        assert!(e.contains("line 1: expected two"), "{e}");
        assert!(read_dense_map(&dir.join("missing.csv"), 3, 5)
            .unwrap_err()
            .to_string()
            .contains("missing.csv: cannot read dense map"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
