//! `isocorr._isocorr`: the native half of the Python package. The Python
//! half (`python/isocorr/__init__.py`) turns whatever the caller passed
//! (arrays, lists, a trimesh mesh) into numpy arrays of the dtypes read
//! here and checks their shapes; this half checks their content with the
//! library's own rules and messages and runs the library with the GIL
//! released.
//!
//! Conventions (as in the library and `result.json`): vertex ids are
//! 0-based; every map runs source → target; sparse maps are `(k, 2)` int64
//! arrays of `[source_vertex, target_vertex]` rows; the dense map is a
//! `(#V1,)` int64 array indexed by source vertex.

use isocorr::em::EmOptions;
use isocorr::eval::GroundTruth;
use isocorr::geodesic::{distance_fields_with, Method};
use isocorr::mesh::io::{mesh_from_arrays, read_mesh, LoadedMesh};
use isocorr::mesh::{LoadOptions, MeshWarning, TriMesh, VertexId, VertexMap};
use isocorr::pipeline::{match_meshes, Match, MatchError, MatchOptions, PreparedMesh};
use isocorr::sampling::Spacing;
use isocorr::spectral::{SpectralOptions, MAX_DIMS};
use isocorr::Parallelism;
use numpy::ndarray::{Array1, Array2, ArrayView2};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::path::PathBuf;
use std::time::Instant;

/// Which exception of `isocorr._errors` a failure raises.
#[derive(Debug, Clone, Copy)]
enum Kind {
    /// `BadInputError` (also a `ValueError`): bad arrays, files or options.
    BadInput,
    /// `ResourceLimitError`: more bases or memory than allowed.
    ResourceLimit,
    /// `IsocorrError`: a bug in isocorr (the CLI's exit code 1).
    Internal,
}

/// A failure, raised in Python once the GIL is held again.
#[derive(Debug)]
struct Failure {
    kind: Kind,
    message: String,
}

impl Failure {
    fn bad(message: impl Into<String>) -> Self {
        Failure {
            kind: Kind::BadInput,
            message: message.into(),
        }
    }

    fn into_py(self, py: Python<'_>) -> PyErr {
        let name = match self.kind {
            Kind::BadInput => "BadInputError",
            Kind::ResourceLimit => "ResourceLimitError",
            Kind::Internal => "IsocorrError",
        };
        // the classes are Python's (BadInputError is also a ValueError,
        // which a class made in Rust cannot be)
        match py
            .import("isocorr._errors")
            .and_then(|m| m.getattr(name))
            .and_then(|cls| cls.call1((self.message,)))
        {
            Ok(e) => PyErr::from_value(e),
            Err(e) => e,
        }
    }
}

type Outcome<T> = Result<T, Failure>;

/// The kind of a failed match, decided per library error as the CLI's
/// `match_cmd::failure_of` does (bad options and bad input both raise
/// `BadInputError`; too many bases and the memory limit raise
/// `ResourceLimitError`).
fn kind_of(e: &MatchError) -> Kind {
    use isocorr::dense::DenseError;
    use isocorr::sampling::SamplingError;
    use isocorr::spectral::SpectralError;
    match e {
        MatchError::Sampling { source, .. } => match source {
            SamplingError::TooManyBases { .. } => Kind::ResourceLimit,
            SamplingError::BadRadius(_) | SamplingError::TooFewBases(_) => Kind::BadInput,
        },
        MatchError::Spectral { source, .. } => match source {
            SpectralError::TooFewBases { .. } | SpectralError::BadDims(_) => Kind::BadInput,
            SpectralError::NoConvergence => Kind::Internal,
        },
        MatchError::Assign(_) => Kind::Internal,
        MatchError::ResourceLimit { .. } => Kind::ResourceLimit,
        MatchError::Steering { .. } => Kind::BadInput,
        MatchError::Dense(d) => match d {
            DenseError::EmptyMesh { .. }
            | DenseError::TooFewSeeds { .. }
            | DenseError::Options(_) => Kind::BadInput,
            DenseError::SeedOutOfRange { .. } | DenseError::Eigen { .. } => Kind::Internal,
        },
    }
}

/// Face rows as signed indices, from any of the integer dtypes the Python
/// side passes (int64, int32, uint32, uint64), read in place whatever the
/// strides. A uint64 beyond i64 becomes i64::MAX: out of range either way.
fn faces_from(f: &Bound<'_, PyAny>) -> PyResult<Vec<[i64; 3]>> {
    fn rows<T: Copy + TryInto<i64>>(a: ArrayView2<'_, T>) -> Vec<[i64; 3]> {
        let c = |x: T| x.try_into().unwrap_or(i64::MAX);
        a.rows()
            .into_iter()
            .map(|r| [c(r[0]), c(r[1]), c(r[2])])
            .collect()
    }
    if let Ok(a) = f.extract::<PyReadonlyArray2<'_, i64>>() {
        return Ok(rows(a.as_array()));
    }
    if let Ok(a) = f.extract::<PyReadonlyArray2<'_, i32>>() {
        return Ok(rows(a.as_array()));
    }
    if let Ok(a) = f.extract::<PyReadonlyArray2<'_, u32>>() {
        return Ok(rows(a.as_array()));
    }
    let a = f.extract::<PyReadonlyArray2<'_, u64>>()?;
    Ok(rows(a.as_array()))
}

/// #V × 3 positions, read in place whatever the strides (one copy: the
/// mesh's own).
fn positions_from(v: &PyReadonlyArray2<'_, f64>) -> Vec<[f64; 3]> {
    // as_slice also takes a Fortran-ordered array, whose memory runs by
    // column: only C order is rows of three
    match v.as_slice().ok().filter(|_| v.is_c_contiguous()) {
        Some(s) => s.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect(),
        None => v
            .as_array()
            .rows()
            .into_iter()
            .map(|r| [r[0], r[1], r[2]])
            .collect(),
    }
}

/// An array mesh, validated as a file would be; `name` starts messages.
struct ArrayMesh {
    name: &'static str,
    positions: Vec<[f64; 3]>,
    triangles: Vec<[i64; 3]>,
}

impl ArrayMesh {
    fn new(
        name: &'static str,
        v: &PyReadonlyArray2<'_, f64>,
        f: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let triangles = faces_from(f)?;
        let positions = positions_from(v);
        Ok(ArrayMesh {
            name,
            positions,
            triangles,
        })
    }

    /// The library's checks ([`mesh_from_arrays`]), then the CLI's
    /// orientation repair (`commands::orient`: the match's left/right test
    /// reads normals of consistently oriented faces), with its warnings.
    fn load(self, opts: &LoadOptions) -> Outcome<LoadedMesh> {
        let mut l = mesh_from_arrays(self.positions, &self.triangles, opts)
            .map_err(|e| Failure::bad(format!("{}: {e}", self.name)))?;
        orient(&mut l.mesh, &mut l.warnings);
        Ok(l)
    }
}

/// `commands::orient` of the CLI, for arrays: orient the faces
/// consistently (outward where closed) and replace the loader's
/// inconsistent-orientation warning by what was done.
// The CLI's copy is in the binary crate, which a library cannot import.
fn orient(mesh: &mut TriMesh, warnings: &mut Vec<MeshWarning>) {
    let r = isocorr::geometry::orient_faces(mesh);
    if r.flipped.is_empty() && r.non_orientable == 0 {
        return;
    }
    if r.non_orientable == 0 {
        warnings.retain(|w| !matches!(w, MeshWarning::InconsistentOrientation { .. }));
    }
    warnings.push(MeshWarning::FacesReoriented {
        count: r.flipped.len(),
        first: r.flipped.iter().take(10).copied().collect(),
        non_orientable: r.non_orientable,
    });
}

/// Run `f` on `threads` rayon threads (`None`: rayon's global pool, all
/// cores). Results do not depend on the count.
fn with_threads<T: Send>(threads: Option<usize>, f: impl FnOnce() -> T + Send) -> Outcome<T> {
    match threads {
        None => Ok(f()),
        Some(0) => Err(Failure::bad("threads must be at least 1")),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map(|pool| pool.install(f))
            .map_err(|e| Failure {
                kind: Kind::Internal,
                message: format!("cannot start {n} threads: {e}"),
            }),
    }
}

/// The spacing the CLI's `SpacingArgs::validated` accepts, with the
/// Python argument names in messages.
fn spacing(radius: Option<f64>, bases: Option<usize>) -> Outcome<Spacing> {
    match (radius, bases) {
        (Some(_), Some(_)) => Err(Failure::bad(
            "give radius or bases, not both (bases searches over r)",
        )),
        (Some(r), None) if !(r.is_finite() && r > 0.0 && r <= 1.0) => Err(Failure::bad(format!(
            "radius must be in (0, 1] (a fraction of the geodesic diameter), got {r}"
        ))),
        (Some(r), None) => Ok(Spacing::Radius(r)),
        (None, Some(n)) if n < 2 => Err(Failure::bad(format!("bases must be at least 2, got {n}"))),
        (None, Some(n)) => Ok(Spacing::Bases(n)),
        (None, None) => Ok(Spacing::default()),
    }
}

fn method(name: &str, arg: &str) -> Outcome<Method> {
    name.parse::<Method>()
        .map_err(|e| Failure::bad(format!("{arg}: {e}")))
}

/// Ground truth given from Python: "identity", or an int64 array, `(n,)`
/// (entry i = true target of source vertex i, negative = unknown) or
/// `(k, 2)` rows `[source_vertex, target_vertex]`.
enum TruthInput {
    Identity,
    Table(Vec<i64>),
    Pairs(Vec<[i64; 2]>),
}

/// The library's ground truth from [`TruthInput`], checked as a
/// ground-truth file is (`eval::read_vertex_pairs`: in range, used by a
/// face, a source vertex at most once, at least one pair).
fn ground_truth(t: TruthInput, source: &TriMesh, target: &TriMesh) -> Outcome<GroundTruth> {
    let pairs: Vec<(usize, i64, i64)> = match t {
        TruthInput::Identity => {
            return GroundTruth::check_identity(source, target)
                .map_err(|e| Failure::bad(format!("ground_truth: {e}")))
        }
        TruthInput::Table(t) => {
            if t.len() != source.n_vertices() {
                return Err(Failure::bad(format!(
                    "ground_truth: a table has one entry per source vertex ({}), got {}",
                    source.n_vertices(),
                    t.len()
                )));
            }
            t.iter()
                .enumerate()
                .filter(|&(_, &x)| x >= 0)
                .map(|(i, &x)| (i, i as i64, x))
                .collect()
        }
        TruthInput::Pairs(p) => p.iter().enumerate().map(|(i, r)| (i, r[0], r[1])).collect(),
    };
    let (used_s, used_t) = (source.referenced(), target.referenced());
    let mut table = vec![None; source.n_vertices()];
    for (row, s, t) in pairs {
        for (side, v, used) in [("source", s, &used_s), ("target", t, &used_t)] {
            if v < 0 || v as u64 >= used.len() as u64 {
                return Err(Failure::bad(format!(
                    "ground_truth: entry {row}: vertex {v} is out of range for the {side} mesh ({} vertices)",
                    used.len()
                )));
            }
            if !used[v as usize] {
                return Err(Failure::bad(format!(
                    "ground_truth: entry {row}: {side} vertex {v} is used by no face, so it has no geodesic distances"
                )));
            }
        }
        if table[s as usize].replace(VertexId(t as u32)).is_some() {
            return Err(Failure::bad(format!(
                "ground_truth: entry {row}: source vertex {s} already has a true target"
            )));
        }
    }
    if table.iter().all(Option::is_none) {
        return Err(Failure::bad("ground_truth: no pair given"));
    }
    Ok(GroundTruth::Table(table))
}

fn truth_input(t: Option<&Bound<'_, PyAny>>) -> PyResult<Option<TruthInput>> {
    let Some(t) = t else { return Ok(None) };
    if let Ok(s) = t.extract::<String>() {
        return match s.as_str() {
            "identity" => Ok(Some(TruthInput::Identity)),
            _ => Err(pyo3::exceptions::PyValueError::new_err(format!(
                "ground_truth: expected None, \"identity\" or an integer array, got {s:?}"
            ))),
        };
    }
    if let Ok(a) = t.extract::<PyReadonlyArray1<'_, i64>>() {
        return Ok(Some(TruthInput::Table(a.as_array().to_vec())));
    }
    let a = t.extract::<PyReadonlyArray2<'_, i64>>()?;
    Ok(Some(TruthInput::Pairs(
        a.as_array()
            .rows()
            .into_iter()
            .map(|r| [r[0], r[1]])
            .collect(),
    )))
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Everything of a match the Python result shows, made without the GIL.
struct Computed {
    m: Match,
    measures: isocorr::pipeline::MatchMeasures,
    warnings: Vec<String>,
    timings: Vec<(&'static str, f64)>,
}

/// The options of a match, as the CLI's `MethodArgs::options` builds them
/// from its flags (same defaults), so that maps equal the CLI's.
struct MatchArgs {
    spacing: Spacing,
    dims: usize,
    max_iters: usize,
    starts: usize,
    allow_reflection: bool,
    geodesic: Method,
    truth_geodesic: Method,
    refine: bool,
    dense: bool,
    memory_limit_mib: usize,
    load: LoadOptions,
}

impl MatchArgs {
    fn options(&self, keep_target_fields: bool) -> Outcome<MatchOptions> {
        if self.dims == 0 || self.dims > MAX_DIMS {
            return Err(Failure::bad(format!(
                "dims must be between 1 and {MAX_DIMS} (2^dims sign patterns are tried), got {}",
                self.dims
            )));
        }
        if self.starts == 0 {
            return Err(Failure::bad(
                "starts must be at least 1 (1 is the paper's single start)",
            ));
        }
        Ok(MatchOptions {
            spacing: self.spacing,
            hypotheses: isocorr::hypotheses::HypothesisOptions {
                sign_patterns: self.starts,
                // the paper's single start means no exchange starts either
                exchange_patterns: if self.starts == 1 { 0 } else { 8 },
                allow_reflection: self.allow_reflection,
                ..Default::default()
            },
            spectral: SpectralOptions {
                dims: self.dims,
                ..Default::default()
            },
            em: EmOptions {
                max_iters: self.max_iters,
                ..Default::default()
            },
            geodesic: self.geodesic,
            truth_geodesic: self.truth_geodesic,
            keep_target_fields,
            memory_limit: Some(self.memory_limit_mib << 20),
            refine: self.refine.then(Default::default),
            dense: self.dense.then(Default::default),
            dense_tie_break: Default::default(),
        })
    }
}

/// Load both meshes, match, measure: the CLI's `run_match` without the
/// JSON (same preparation, options and measures).
fn compute(
    source: ArrayMesh,
    target: ArrayMesh,
    truth: Option<TruthInput>,
    args: &MatchArgs,
) -> Outcome<Computed> {
    let start = Instant::now();
    let (s, t) = rayon::join(|| source.load(&args.load), || target.load(&args.load));
    let (s, t) = (s?, t?);
    let truth = truth
        .map(|x| ground_truth(x, &s.mesh, &t.mesh))
        .transpose()?;
    let opts = args.options(truth.is_some())?;
    let mut warnings: Vec<String> = [("source", &s), ("target", &t)]
        .iter()
        .flat_map(|(name, l)| l.warnings.iter().map(move |w| format!("{name} mesh: {w}")))
        .collect();
    let t_prep = Instant::now();
    let (ps, pt) = rayon::join(
        || PreparedMesh::new(s.mesh, Parallelism::Rayon),
        || PreparedMesh::new(t.mesh, Parallelism::Rayon),
    );
    let prepare = ms(t_prep);
    let m =
        match_meshes(&ps, &pt, &opts, Parallelism::Rayon, &mut |_| {}).map_err(|e| Failure {
            kind: kind_of(&e),
            message: e.to_string(),
        })?;
    let (ns, nt) = (m.source_sample.len(), m.target_sample.len());
    let gap = ns.abs_diff(nt) as f64 / ns.max(nt) as f64;
    // the CLI's warning (match_cmd::run_match), worded the same
    if gap > 0.25 {
        warnings.push(format!(
            "source and target bases differ by {:.0} % ({ns} vs {nt} at the same r): the shapes may be far from isometric, or differently scaled in a way the diameter does not absorb",
            100.0 * gap
        ));
    }
    let t_measures = Instant::now();
    let measures = m.evaluate(&ps, &pt, truth.as_ref(), None).measures;
    let measures_ms = ms(t_measures);
    let tm = &m.timings;
    let timings = vec![
        ("prepare", prepare),
        ("sampling", tm.sampling),
        ("geodesics", tm.geodesics),
        ("spectral", tm.spectral),
        ("em", tm.em),
        ("refine", tm.refine),
        ("dense", tm.dense),
        ("truth_fields", tm.truth_fields),
        ("measures", measures_ms),
        ("total", ms(start)),
    ];
    Ok(Computed {
        m,
        measures,
        warnings,
        timings,
    })
}

fn pairs_array<'py>(py: Python<'py>, map: &VertexMap) -> Bound<'py, PyArray2<i64>> {
    let flat: Vec<i64> = map
        .pairs
        .iter()
        .flat_map(|(s, t)| [i64::from(s.0), i64::from(t.0)])
        .collect();
    Array2::from_shape_vec((map.pairs.len(), 2), flat)
        .expect("k × 2 values")
        .into_pyarray(py)
}

fn ids_array<'py>(py: Python<'py>, ids: &[VertexId]) -> Bound<'py, PyArray1<i64>> {
    Array1::from_iter(ids.iter().map(|v| i64::from(v.0))).into_pyarray(py)
}

/// The result of `isocorr.match` (see `isocorr/__init__.pyi`).
#[pyclass(frozen, get_all, module = "isocorr", name = "Result")]
struct MatchResult {
    maps: Py<PyDict>,
    result_map: String,
    measures: Py<PyAny>,
    timings: Py<PyDict>,
    warnings: Py<PyList>,
    confidence: Py<PyAny>,
    radius: f64,
    source_bases: Py<PyArray1<i64>>,
    target_bases: Py<PyArray1<i64>>,
}

#[pymethods]
impl MatchResult {
    fn __repr__(&self, py: Python<'_>) -> String {
        let names: Vec<String> = self
            .maps
            .bind(py)
            .keys()
            .iter()
            .map(|k| k.to_string())
            .collect();
        format!(
            "isocorr.Result(result_map={:?}, maps=[{}], radius={}, {} source and {} target bases)",
            self.result_map,
            names.join(", "),
            self.radius,
            self.source_bases.bind(py).len(),
            self.target_bases.bind(py).len(),
        )
    }
}

fn to_py<'py, T: serde::Serialize>(py: Python<'py>, v: &T) -> PyResult<Bound<'py, PyAny>> {
    pythonize::pythonize(py, v).map_err(PyErr::from)
}

/// Native `match`: the arrays are as `isocorr.match` prepared them.
#[pyfunction]
#[pyo3(signature = (v1, f1, v2, f2, radius, bases, ground_truth, dense, starts, dims, max_iters,
                    allow_reflection, refine, geodesics, truth_geodesics, memory_limit_mib,
                    largest_component, threads))]
#[allow(clippy::too_many_arguments)]
fn match_arrays(
    py: Python<'_>,
    v1: PyReadonlyArray2<'_, f64>,
    f1: &Bound<'_, PyAny>,
    v2: PyReadonlyArray2<'_, f64>,
    f2: &Bound<'_, PyAny>,
    radius: Option<f64>,
    bases: Option<usize>,
    ground_truth: Option<&Bound<'_, PyAny>>,
    dense: bool,
    starts: usize,
    dims: usize,
    max_iters: usize,
    allow_reflection: bool,
    refine: bool,
    geodesics: &str,
    truth_geodesics: &str,
    memory_limit_mib: usize,
    largest_component: bool,
    threads: Option<usize>,
) -> PyResult<MatchResult> {
    let prepared = (|| -> Outcome<MatchArgs> {
        Ok(MatchArgs {
            spacing: spacing(radius, bases)?,
            dims,
            max_iters,
            starts,
            allow_reflection,
            geodesic: method(geodesics, "geodesics")?,
            truth_geodesic: method(truth_geodesics, "truth_geodesics")?,
            refine,
            dense,
            memory_limit_mib,
            load: LoadOptions { largest_component },
        })
    })();
    let args = prepared.map_err(|e| e.into_py(py))?;
    let truth = truth_input(ground_truth)?;
    let source = ArrayMesh::new("source mesh (V1, F1)", &v1, f1)?;
    let target = ArrayMesh::new("target mesh (V2, F2)", &v2, f2)?;
    let c = py
        .detach(|| with_threads(threads, || compute(source, target, truth, &args)).and_then(|r| r))
        .map_err(|e| e.into_py(py))?;
    let m = &c.m;
    let maps = PyDict::new(py);
    let vmap = |b| m.vertex_map(b);
    maps.set_item(
        "initial_one_to_one",
        pairs_array(py, &vmap(&m.em.initial_one_to_one)),
    )?;
    maps.set_item("one_to_one", pairs_array(py, &vmap(&m.em.one_to_one)))?;
    maps.set_item("many_to_one", pairs_array(py, &vmap(&m.em.many_to_one)))?;
    maps.set_item(
        "spectral_baseline",
        pairs_array(py, &vmap(&m.spectral_baseline)),
    )?;
    if let Some(r) = &m.refined {
        maps.set_item("refined", pairs_array(py, &m.refined_vertex_map(r)))?;
    }
    if let Some(d) = &m.dense {
        maps.set_item("dense", ids_array(py, &d.target_of))?;
    }
    let timings = PyDict::new(py);
    for (k, v) in &c.timings {
        timings.set_item(k, v)?;
    }
    Ok(MatchResult {
        maps: maps.unbind(),
        result_map: if m.refined.is_some() {
            "refined"
        } else {
            "many_to_one"
        }
        .to_string(),
        measures: to_py(py, &c.measures)?.unbind(),
        timings: timings.unbind(),
        warnings: PyList::new(py, &c.warnings)?.unbind(),
        confidence: to_py(py, &m.confidence)?.unbind(),
        radius: m.radius(),
        source_bases: ids_array(py, &m.source_sample.bases).unbind(),
        target_bases: ids_array(py, &m.target_sample.bases).unbind(),
    })
}

/// Native `load_mesh`: `(V (n, 3) float64, F (m, 3) int64, warnings)`,
/// the file's faces as read (the CLI orients them only for a match).
#[pyfunction]
#[pyo3(signature = (path, largest_component=false))]
#[allow(clippy::type_complexity)]
fn load_mesh<'py>(
    py: Python<'py>,
    path: PathBuf,
    largest_component: bool,
) -> PyResult<(
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<i64>>,
    Vec<String>,
)> {
    let l = py
        .detach(|| read_mesh(&path, &LoadOptions { largest_component }))
        .map_err(|e| Failure::bad(e.to_string()).into_py(py))?;
    let warnings = l.warnings.iter().map(|w| w.to_string()).collect();
    Ok((
        vertices_array(py, &l.mesh),
        faces_array(py, &l.mesh),
        warnings,
    ))
}

fn vertices_array<'py>(py: Python<'py>, m: &TriMesh) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_vec((m.n_vertices(), 3), m.positions.concat())
        .expect("n × 3 values")
        .into_pyarray(py)
}

fn faces_array<'py>(py: Python<'py>, m: &TriMesh) -> Bound<'py, PyArray2<i64>> {
    let flat = m.faces.iter().flatten().map(|&i| i64::from(i)).collect();
    Array2::from_shape_vec((m.n_faces(), 3), flat)
        .expect("m × 3 values")
        .into_pyarray(py)
}

/// Native `creature`: pose `pose` of the built-in creature.
#[pyfunction]
fn creature<'py>(
    py: Python<'py>,
    pose: u32,
) -> (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<i64>>) {
    let m = py.detach(|| isocorr::synth::creature(&isocorr::synth::Pose::numbered(pose)));
    (vertices_array(py, &m), faces_array(py, &m))
}

/// Native `sample`: COES bases as `isocorr sample` picks them.
#[pyfunction]
#[pyo3(signature = (v, f, radius, bases, largest_component, threads))]
fn sample<'py>(
    py: Python<'py>,
    v: PyReadonlyArray2<'_, f64>,
    f: &Bound<'_, PyAny>,
    radius: Option<f64>,
    bases: Option<usize>,
    largest_component: bool,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    let spacing = spacing(radius, bases).map_err(|e| e.into_py(py))?;
    let mesh = ArrayMesh::new("mesh (V, F)", &v, f)?;
    let run = || -> Outcome<Vec<VertexId>> {
        let l = mesh.load(&LoadOptions { largest_component })?;
        let p = PreparedMesh::new(l.mesh, Parallelism::Rayon);
        // the same sampling as `match` and `isocorr sample`: r a fraction
        // of the diameter refined by the bases' own geodesic fields
        p.sample_and_measure(
            "mesh",
            spacing,
            Method::EdgeDijkstra,
            false,
            Parallelism::Rayon,
            &mut |_| Ok(()),
        )
        .map(|s| s.sample.bases)
        .map_err(|e| Failure {
            kind: kind_of(&e),
            message: e.to_string(),
        })
    };
    let bases = py
        .detach(|| with_threads(threads, run).and_then(|r| r))
        .map_err(|e| e.into_py(py))?;
    Ok(ids_array(py, &bases))
}

/// Native `geodesics`: `(len(sources), #V)` float64 distances in mesh
/// units (`inf` where unreachable).
#[pyfunction]
#[pyo3(signature = (v, f, sources, method, largest_component, threads))]
fn geodesics<'py>(
    py: Python<'py>,
    v: PyReadonlyArray2<'_, f64>,
    f: &Bound<'_, PyAny>,
    sources: PyReadonlyArray1<'_, i64>,
    method: &str,
    largest_component: bool,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let how = self::method(method, "method").map_err(|e| e.into_py(py))?;
    let mesh = ArrayMesh::new("mesh (V, F)", &v, f)?;
    let sources = sources.as_array().to_vec();
    let run = || -> Outcome<(usize, Vec<f64>)> {
        let l = mesh.load(&LoadOptions { largest_component })?;
        let n = l.mesh.n_vertices();
        let ids = sources
            .iter()
            .enumerate()
            .map(|(k, &s)| {
                u32::try_from(s)
                    .ok()
                    .filter(|&s| (s as usize) < n)
                    .map(VertexId)
                    .ok_or_else(|| {
                        Failure::bad(format!(
                            "sources[{k}] = {s} is not a vertex of the mesh (0..{n})"
                        ))
                    })
            })
            .collect::<Outcome<Vec<_>>>()?;
        let adjacency = isocorr::geometry::Adjacency::from_mesh(&l.mesh);
        let solver = isocorr::geodesic::GeodesicSolver::new(how, &l.mesh, &adjacency);
        let fields = distance_fields_with(&solver, &ids, Parallelism::Rayon);
        Ok((n, fields.concat()))
    };
    let (n, flat) = py
        .detach(|| with_threads(threads, run).and_then(|r| r))
        .map_err(|e| e.into_py(py))?;
    Ok(Array2::from_shape_vec((flat.len() / n.max(1), n), flat)
        .expect("sources × n values")
        .into_pyarray(py))
}

/// The native module; the public API is `isocorr/__init__.py`.
#[pymodule]
fn _isocorr(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(match_arrays, m)?)?;
    m.add_function(wrap_pyfunction!(load_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(creature, m)?)?;
    m.add_function(wrap_pyfunction!(sample, m)?)?;
    m.add_function(wrap_pyfunction!(geodesics, m)?)?;
    m.add_class::<MatchResult>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
