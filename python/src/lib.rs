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

use isocorr::eval::GroundTruth;
use isocorr::geodesic::{distance_fields_with, Method};
use isocorr::harness::{
    failure_kind, match_pair, FailureKind, HarnessError, Manifest, MethodSettings, PairInput,
    PairRequest, RunOptions, Shard, Summary, Timing,
};
use isocorr::mesh::io::{mesh_from_arrays, read_mesh, LoadedMesh};
use isocorr::mesh::{LoadOptions, TriMesh, VertexId, VertexMap};
use isocorr::pipeline::{Match, MatchError, MatchMeasures, PreparedMesh};
use isocorr::sampling::Spacing;
use isocorr::Parallelism;
use numpy::ndarray::{Array1, Array2, ArrayView2};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

/// Which exception of `isocorr._errors` a failure raises.
#[derive(Debug, Clone, Copy)]
enum Kind {
    /// `BadInputError` (also a `ValueError`): bad arrays, files or options.
    BadInput,
    /// `ResourceLimitError`: more memory than allowed.
    ResourceLimit,
    /// `OutputError` (also an `OSError`): an output cannot be written.
    Output,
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
            Kind::Output => "OutputError",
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

/// A failed match as the exception of its kind ([`failure_kind`], the
/// table the CLI's exit codes come from too): bad options and bad input
/// both raise `BadInputError`.
fn match_failure(e: &MatchError, message: String) -> Failure {
    let kind = match failure_kind(e) {
        FailureKind::BadOptions | FailureKind::BadInput => Kind::BadInput,
        FailureKind::ResourceLimit => Kind::ResourceLimit,
        FailureKind::Internal => Kind::Internal,
    };
    Failure { kind, message }
}

/// A run or merge that could not start or finish, as the exception the
/// CLI's exit code stands for (3, 2 → `BadInputError`, 4 → `OutputError`),
/// with the library's message.
fn harness_failure(e: HarnessError) -> Failure {
    let kind = match &e {
        HarnessError::Manifest(_) | HarnessError::Merge(_) | HarnessError::Options(_) => {
            Kind::BadInput
        }
        HarnessError::CreateDir { .. } | HarnessError::Write { .. } => Kind::Output,
    };
    Failure {
        kind,
        message: e.to_string(),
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

    /// The library's checks ([`mesh_from_arrays`]), then the orientation
    /// repair a mesh file gets on load ([`isocorr::harness::orient`]: the
    /// match's left/right test reads normals of consistently oriented
    /// faces), with its warnings.
    fn load(self, opts: &LoadOptions) -> Outcome<LoadedMesh> {
        let mut l = mesh_from_arrays(self.positions, &self.triangles, opts)
            .map_err(|e| Failure::bad(format!("{}: {e}", self.name)))?;
        isocorr::harness::orient(&mut l.mesh, &mut l.warnings);
        Ok(l)
    }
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

/// The spacing `radius` or `bases` ask for, checked by the library
/// ([`isocorr::harness::options::spacing`]); giving both is refused here,
/// as the CLI's argument parser refuses `--radius` with `--bases`.
fn spacing(radius: Option<f64>, bases: Option<usize>) -> Outcome<Spacing> {
    if radius.is_some() && bases.is_some() {
        return Err(Failure::bad(
            "give radius or bases, not both (bases searches over r)",
        ));
    }
    isocorr::harness::options::spacing(radius, bases).map_err(|e| Failure::bad(e.0))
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
            // BadInputError (a ValueError too), as every other bad input
            _ => Err(Failure::bad(format!(
                "ground_truth: expected None, \"identity\" or an integer array, got {s:?}"
            ))
            .into_py(t.py())),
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

/// Everything of a match the Python result shows, made without the GIL.
struct Computed {
    m: Match,
    measures: MatchMeasures,
    warnings: Vec<String>,
    timings: Vec<(String, f64)>,
}

/// Load both meshes and run [`match_pair`], the function `isocorr match`
/// runs: the same options ([`MethodSettings::match_options`]), maps,
/// measures and warnings (worded with "source mesh"/"target mesh" where
/// the CLI names the files). Its result JSON is dropped but for the
/// warnings and timings (building it costs little beside the match).
fn compute(
    source: ArrayMesh,
    target: ArrayMesh,
    truth: Option<TruthInput>,
    settings: &MethodSettings,
    dense: bool,
    load: LoadOptions,
) -> Outcome<Computed> {
    let start = Instant::now();
    let (s, t) = rayon::join(|| source.load(&load), || target.load(&load));
    let (s, t) = (s?, t?);
    let truth = truth
        .map(|x| ground_truth(x, &s.mesh, &t.mesh))
        .transpose()?;
    let opts = isocorr::pipeline::MatchOptions {
        dense: dense.then(Default::default),
        ..settings
            .match_options(truth.is_some())
            .map_err(|e| Failure::bad(e.0))?
    };
    let (source_name, target_name) = (Path::new("source mesh"), Path::new("target mesh"));
    let run = match_pair(
        PairRequest {
            source: PairInput {
                path: source_name,
                mesh: s.mesh,
                warnings: s.warnings,
            },
            target: PairInput {
                path: target_name,
                mesh: t.mesh,
                warnings: t.warnings,
            },
            load,
            truth,
            truth_label: "arrays",
            landmarks: None,
            options: &opts,
            timing: Timing {
                load: 0.0,
                total: start,
            },
        },
        &mut |_| {},
    )
    .map_err(|e| match_failure(&e.error, e.error.to_string()))?;
    let warnings = run.value["warnings"]
        .as_array()
        .map(|w| {
            w.iter()
                .filter_map(|x| x.as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default();
    // result.json's timings_ms but its `load` (arrays are not loaded)
    let timings = run.value["timings_ms"]
        .as_object()
        .map(|t| {
            t.iter()
                .filter(|(k, _)| k.as_str() != "load")
                .filter_map(|(k, v)| Some((k.clone(), v.as_f64()?)))
                .collect()
        })
        .unwrap_or_default();
    Ok(Computed {
        m: run.matched,
        measures: run.measures,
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

/// The result of `isocorr.match` (see `isocorr/_isocorr.pyi`).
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
                    largest_component, threads, screen))]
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
    screen: bool,
) -> PyResult<MatchResult> {
    let prepared = (|| -> Outcome<MethodSettings> {
        Ok(MethodSettings {
            radius,
            bases,
            dims,
            max_iters,
            allow_reflection,
            starts,
            geodesics: method(geodesics, "geodesics")?,
            truth_geodesics: method(truth_geodesics, "truth_geodesics")?,
            refine,
            memory_limit_mib,
            screen,
        })
        .and_then(|s| spacing(s.radius, s.bases).map(|_| s))
    })();
    let settings = prepared.map_err(|e| e.into_py(py))?;
    let truth = truth_input(ground_truth)?;
    let source = ArrayMesh::new("source mesh (V1, F1)", &v1, f1)?;
    let target = ArrayMesh::new("target mesh (V2, F2)", &v2, f2)?;
    let load = LoadOptions { largest_component };
    let c = py
        .detach(|| {
            with_threads(threads, || {
                compute(source, target, truth, &settings, dense, load)
            })
            .and_then(|r| r)
        })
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
        result_map: isocorr::harness::result_map(m).to_string(),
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
        // errors read "the mesh: …" ("{name} mesh: …")
        p.sample_and_measure(
            "the",
            spacing,
            Method::EdgeDijkstra,
            false,
            Parallelism::Rayon,
            &mut |_| Ok(()),
        )
        .map(|s| s.sample.bases)
        .map_err(|e| match_failure(&e, e.to_string()))
    };
    let bases = py
        .detach(|| with_threads(threads, run).and_then(|r| r))
        .map_err(|e| e.into_py(py))?;
    Ok(ids_array(py, &bases))
}

/// Native `geodesics`: `(len(sources), #V)` float64 distances in mesh
/// units (`inf` where unreachable).
#[pyfunction]
#[pyo3(signature = (v, f, sources, method, largest_component, threads, memory_limit_mib))]
#[allow(clippy::too_many_arguments)]
fn geodesics<'py>(
    py: Python<'py>,
    v: PyReadonlyArray2<'_, f64>,
    f: &Bound<'_, PyAny>,
    sources: PyReadonlyArray1<'_, i64>,
    method: &str,
    largest_component: bool,
    threads: Option<usize>,
    memory_limit_mib: usize,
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
        // the fields and their concatenation: twice s × n doubles, refused
        // before allocating (an allocation failure would abort Python)
        let needed_mib = (ids.len() as u128 * n as u128 * 16) >> 20;
        if needed_mib > memory_limit_mib as u128 {
            return Err(Failure {
                kind: Kind::ResourceLimit,
                message: format!(
                    "geodesics from {} sources on {n} vertices need about {needed_mib} MiB, over the limit of {memory_limit_mib} MiB (memory_limit_mib); ask for fewer sources at a time",
                    ids.len()
                ),
            });
        }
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

/// A run's or a merge's [`Summary`] as Python gets it: summary.csv's
/// text (its rows are parsed on the Python side), the rows run, the rows
/// failed, the shard ("K/N" or None), and the warnings the run gave.
type SummaryParts = (String, usize, usize, Option<String>, Vec<String>);

fn summary_parts(s: &Summary, warnings: Vec<String>) -> SummaryParts {
    (
        s.csv(),
        s.outcomes.len(),
        s.failed(),
        s.shard.map(|k| k.to_string()),
        warnings,
    )
}

/// Native `eval`: [`isocorr::harness::run_manifest`], as `isocorr eval`
/// runs it (summary.md and princeton.png are the CLI's).
#[pyfunction]
#[pyo3(signature = (manifest, out_dir, shard, jobs, resume, data_dir, dense, geodesics,
                    truth_geodesics, threads))]
#[allow(clippy::too_many_arguments)]
fn eval_manifest(
    py: Python<'_>,
    manifest: PathBuf,
    out_dir: PathBuf,
    shard: Option<String>,
    jobs: usize,
    resume: bool,
    data_dir: Option<PathBuf>,
    dense: bool,
    geodesics: &str,
    truth_geodesics: &str,
    threads: Option<usize>,
) -> PyResult<SummaryParts> {
    let opts = (|| -> Outcome<RunOptions> {
        Ok(RunOptions {
            jobs,
            data_dir: data_dir.unwrap_or_else(isocorr::harness::default_data_dir),
            resume,
            geodesics: method(geodesics, "geodesics")?,
            truth_geodesics: method(truth_geodesics, "truth_geodesics")?,
            dense,
            shard: shard
                .as_deref()
                .map(|s| {
                    s.parse::<Shard>()
                        .map_err(|e| Failure::bad(format!("shard: {e}")))
                })
                .transpose()?,
            peers: Vec::new(),
        })
    })()
    .map_err(|e| e.into_py(py))?;
    let run = || -> Outcome<SummaryParts> {
        let manifest =
            Manifest::read(&manifest).map_err(|e| harness_failure(HarnessError::from(e)))?;
        let warnings = Mutex::new(Vec::new());
        let summary = isocorr::harness::run_manifest(&manifest, &opts, &out_dir, &|p| {
            if let isocorr::harness::Progress::Warning { pair, text } = p {
                // a poisoned lock only means another row panicked (that
                // row's failure, caught by the runner): keep its warnings
                let mut w = warnings.lock().unwrap_or_else(|e| e.into_inner());
                w.push(format!("{pair}: {text}"));
            }
        })
        .map_err(harness_failure)?;
        let warnings = warnings.into_inner().unwrap_or_else(|e| e.into_inner());
        Ok(summary_parts(&summary, warnings))
    };
    py.detach(|| with_threads(threads, run).and_then(|r| r))
        .map_err(|e| e.into_py(py))
}

/// Native `manifest_rows`: the names of a manifest's rows, in order
/// (row i is in shard `i % N + 1`), read and checked by the library.
#[pyfunction]
fn manifest_rows(py: Python<'_>, manifest: PathBuf) -> PyResult<Vec<String>> {
    Manifest::read(&manifest)
        .map(|m| m.rows.into_iter().map(|r| r.name).collect())
        .map_err(|e| harness_failure(HarnessError::from(e)).into_py(py))
}

/// Native `merge`: [`isocorr::harness::merge_shards`], as `isocorr
/// eval-merge` runs it.
#[pyfunction]
fn merge_shards(
    py: Python<'_>,
    shard_dirs: Vec<PathBuf>,
    out_dir: PathBuf,
) -> PyResult<SummaryParts> {
    py.detach(|| isocorr::harness::merge_shards(&shard_dirs, &out_dir))
        .map(|s| summary_parts(&s, Vec::new()))
        .map_err(|e| harness_failure(e).into_py(py))
}

/// The native module; the public API is `isocorr/__init__.py`.
#[pymodule]
fn _isocorr(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(match_arrays, m)?)?;
    m.add_function(wrap_pyfunction!(load_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(creature, m)?)?;
    m.add_function(wrap_pyfunction!(sample, m)?)?;
    m.add_function(wrap_pyfunction!(geodesics, m)?)?;
    m.add_function(wrap_pyfunction!(eval_manifest, m)?)?;
    m.add_function(wrap_pyfunction!(merge_shards, m)?)?;
    m.add_function(wrap_pyfunction!(manifest_rows, m)?)?;
    m.add_class::<MatchResult>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
