"""isocorr: isometric shape correspondence (Sahillioglu & Yemez, TPAMI 2012,
and beyond), numpy in and out.

Conventions: a mesh is ``V`` (#V, 3) float64 positions and ``F`` (#F, 3)
integer vertex indices, 0-based, or any object with ``.vertices`` and
``.faces`` (a trimesh mesh). Every map runs source -> target (mesh 1 ->
mesh 2). Sparse maps are (k, 2) int64 arrays of ``[source_vertex,
target_vertex]`` rows; the dense map is a (#V1,) int64 array indexed by
source vertex: ``dense[i]`` is the target vertex of source vertex ``i``
(pyFM's ``p2p_21`` is indexed the other way round: by a vertex of its mesh
2, valued on its mesh 1; so our ``dense`` is pyFM's ``p2p_21`` with pyFM's
mesh 2 = our source and mesh 1 = our target).

The computation runs with the GIL released, on ``threads`` rayon threads
(default: all cores); results are the same for any thread count, and equal
the ``isocorr match`` CLI's on the same input.
"""

from __future__ import annotations

import csv as _csv
import io as _io
import os
import warnings as _warnings
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _isocorr
from ._errors import BadInputError, IsocorrError, OutputError, ResourceLimitError
from ._isocorr import Result

__version__ = _isocorr.__version__
__all__ = [
    "BadInputError",
    "EvalSummary",
    "IsocorrError",
    "OutputError",
    "ResourceLimitError",
    "Result",
    "creature",
    "eval",
    "geodesics",
    "load_mesh",
    "manifest_rows",
    "match",
    "merge",
    "sample",
]

# Face dtypes the native module reads in place; other integer dtypes are
# converted to int64 once.
_NATIVE_INDEX = (np.int64, np.int32, np.uint32, np.uint64)


def _vertices(v: Any, what: str) -> np.ndarray:
    """(n, 3) float64, without a copy when ``v`` already is float64 (any strides)."""
    a = np.asarray(v)
    if a.dtype.kind not in "fiu":
        raise BadInputError(
            f"{what}: vertex positions must be a float (or integer) array, got dtype {a.dtype}"
        )
    if a.ndim != 2 or a.shape[1] != 3:
        raise BadInputError(
            f"{what}: vertex positions must have shape (n, 3), got {a.shape}"
        )
    return a if a.dtype == np.float64 else a.astype(np.float64)


def _faces(f: Any, what: str) -> np.ndarray:
    """(m, 3) integer indices, without a copy for int64/int32/uint32/uint64."""
    a = np.asarray(f)
    if a.dtype.kind not in "iu":
        raise BadInputError(
            f"{what}: faces must be an integer array of vertex indices, got dtype {a.dtype}"
        )
    if a.ndim != 2 or a.shape[1] != 3:
        raise BadInputError(
            f"{what}: faces must have shape (m, 3) (triangles), got {a.shape}"
        )
    return a if a.dtype.type in _NATIVE_INDEX else a.astype(np.int64)


def _mesh(v: Any, f: Any, what: str) -> Tuple[np.ndarray, np.ndarray]:
    """(V, F) from arrays, or from one object with ``.vertices``/``.faces``."""
    if f is None and hasattr(v, "vertices") and hasattr(v, "faces"):
        v, f = v.vertices, v.faces
    if f is None:
        raise BadInputError(
            f"{what}: give V and F, or one object with .vertices and .faces"
        )
    return _vertices(v, what), _faces(f, what)


def _indices(x: Any, what: str, ndim: Sequence[int]) -> np.ndarray:
    a = np.asarray(x)
    if a.dtype.kind not in "iu" or a.ndim not in ndim:
        raise BadInputError(
            f"{what}: expected an integer array with {' or '.join(map(str, ndim))} dimension(s), "
            f"got dtype {a.dtype} and shape {a.shape}"
        )
    return np.ascontiguousarray(a, dtype=np.int64)


MeshLike = Any  # (V, F) arrays, or an object with .vertices and .faces


def load_mesh(
    path: Union[str, "os.PathLike[str]"], *, largest_component: bool = False
) -> Tuple[np.ndarray, np.ndarray]:
    """Read and validate a mesh file (.off, .obj, .ply) as the CLI does.

    Returns ``(V, F)``: V (#V, 3) float64 positions, F (#F, 3) int64 vertex
    indices (0-based), in the file's vertex order (polygons fanned into
    triangles). Non-fatal problems (pinched vertices, zero-area faces...)
    are issued as ``UserWarning``s naming the file. ``largest_component``
    keeps the largest connected component instead of refusing a mesh with
    several. Raises ``BadInputError`` with the CLI's message (file, line,
    what is wrong).
    """
    v, f, found = _isocorr.load_mesh(path, largest_component)
    for w in found:
        _warnings.warn(f"{path}: {w}", stacklevel=2)
    return v, f


def creature(pose: int = 0) -> Tuple[np.ndarray, np.ndarray]:
    """Pose ``pose`` of the built-in four-legged creature (about 4.9K
    vertices; 0 is the rest pose): ``(V (#V, 3) float64, F (#F, 3) int64)``.
    All poses share the vertex order, so the ground truth between two
    poses is ``"identity"``. ``isocorr demo`` matches poses 1 and 4."""
    if isinstance(pose, bool) or not isinstance(pose, (int, np.integer)) or not 0 <= pose < 2**32:
        raise BadInputError(f"pose must be a non-negative integer, got {pose!r}")
    return _isocorr.creature(int(pose))


def match(
    v1: MeshLike,
    f1: Optional[Any] = None,
    v2: Optional[MeshLike] = None,
    f2: Optional[Any] = None,
    *,
    radius: Optional[float] = None,
    bases: Optional[int] = None,
    ground_truth: Union[None, str, Any] = None,
    dense: bool = False,
    starts: int = 64,
    dims: int = 6,
    max_iters: int = 20,
    allow_reflection: bool = False,
    refine: bool = True,
    geodesics: str = "dijkstra",
    truth_geodesics: str = "fmm",
    memory_limit_mib: int = 16384,
    largest_component: bool = False,
    threads: Optional[int] = None,
    screen: bool = True,
) -> Result:
    """Match the source mesh (V1, F1) to the target mesh (V2, F2): the
    paper's method with the ``isocorr match`` CLI's defaults; the maps equal
    the CLI's on the same meshes.

    Meshes: ``match(V1, F1, V2, F2)`` with arrays, or ``match(mesh1,
    mesh2)`` with objects that have ``.vertices`` and ``.faces``.

    Options (the CLI flag of the same name says more):
      radius: sampling radius r as a fraction of the geodesic diameter, in
        (0, 1]; None means 0.07 (the paper's) unless ``bases`` is given.
      bases: a target number of bases N instead (searches over r).
      ground_truth: None; "identity" (same vertex order); an int array
        (#V1,) of true target vertices (negative: unknown); or (k, 2) rows
        ``[source_vertex, target_vertex]``. Adds D_grd and Princeton
        errors to the measures.
      dense: also make the dense map (every source vertex; ``maps["dense"]``).
      starts: EM starts from spectral sign patterns (1: the paper's single start).
      dims: spectral embedding dimension M, 1..20.
      max_iters: most EM iterations after the spectral start.
      allow_reflection: accept mirror-image maps (choose by D_iso alone).
      refine: refine the result to mesh vertices (``maps["refined"]``).
      geodesics: "dijkstra" (the paper's edge graph) or "fmm" (fast marching).
      truth_geodesics: solver of the ground-truth measures, "fmm" or "dijkstra".
      memory_limit_mib: refuse runs needing more memory (ResourceLimitError).
      largest_component: keep each mesh's largest component instead of refusing.
      threads: worker threads (None: all cores); results do not depend on it.
      screen: above 300 bases, screen the EM starts on coarse bases and run
        only the best 4 at full size (docs/scale.md); False runs every start
        at full size (the CLI's ``--no-screen``).

    Returns a :class:`Result`. Raises ``BadInputError`` (bad arrays or
    options), ``ResourceLimitError`` (too many bases, memory) or
    ``IsocorrError`` (a bug).
    """
    if v2 is None and f1 is not None and hasattr(f1, "vertices"):
        # match(mesh1, mesh2)
        v2, f1 = f1, None
    if v2 is None:
        raise BadInputError("match needs two meshes: match(V1, F1, V2, F2) or match(mesh1, mesh2)")
    V1, F1 = _mesh(v1, f1, "source mesh (V1, F1)")
    V2, F2 = _mesh(v2, f2, "target mesh (V2, F2)")
    truth = ground_truth
    if truth is not None and not isinstance(truth, str):
        truth = _indices(truth, "ground_truth", (1, 2))
        if truth.ndim == 2 and truth.shape[1] != 2:
            raise BadInputError(
                f"ground_truth: pairs must have shape (k, 2), got {truth.shape}"
            )
    return _isocorr.match_arrays(
        V1, F1, V2, F2,
        _opt_float(radius, "radius"), _opt_count(bases, "bases"), truth, bool(dense),
        _count(starts, "starts"), _count(dims, "dims"), _count(max_iters, "max_iters"),
        bool(allow_reflection), bool(refine), str(geodesics), str(truth_geodesics),
        _count(memory_limit_mib, "memory_limit_mib"), bool(largest_component),
        _opt_count(threads, "threads"), bool(screen),
    )


def sample(
    v: MeshLike,
    f: Optional[Any] = None,
    *,
    radius: Optional[float] = None,
    bases: Optional[int] = None,
    largest_component: bool = False,
    threads: Optional[int] = None,
) -> np.ndarray:
    """COES base vertices of a mesh, as ``match`` and ``isocorr sample``
    pick them (highest curvature first, at least r apart along the
    surface): an int64 array (N,) of vertex indices. ``radius``/``bases``
    as for :func:`match`."""
    V, F = _mesh(v, f, "mesh (V, F)")
    return _isocorr.sample(
        V, F, _opt_float(radius, "radius"), _opt_count(bases, "bases"),
        bool(largest_component), _opt_count(threads, "threads"),
    )


def geodesics(
    v: MeshLike,
    f: Optional[Any] = None,
    sources: Any = None,
    *,
    method: str = "dijkstra",
    largest_component: bool = False,
    threads: Optional[int] = None,
    memory_limit_mib: int = 16384,
) -> np.ndarray:
    """Geodesic distances from each of ``sources`` (int array (s,) of
    vertex indices) to every vertex: float64 (s, #V), in the mesh's length
    unit (not normalised), ``inf`` where unreachable. ``method``:
    "dijkstra" (the edge graph, the method's own) or "fmm" (fast marching).
    ``geodesics(mesh, sources=...)`` takes a trimesh mesh. Raises
    ``ResourceLimitError`` before allocating when the result would need
    more than ``memory_limit_mib`` (≈ 16 · s · #V bytes at the peak)."""
    if sources is None and f is not None and hasattr(v, "vertices"):
        sources, f = f, None
    if sources is None:
        raise BadInputError("geodesics needs sources: an int array of vertex indices")
    V, F = _mesh(v, f, "mesh (V, F)")
    src = _indices(sources, "sources", (0, 1)).reshape(-1)
    return _isocorr.geodesics(
        V,
        F,
        src,
        str(method),
        bool(largest_component),
        _opt_count(threads, "threads"),
        _count(memory_limit_mib, "memory_limit_mib"),
    )


def _count(x: Any, what: str) -> int:
    # below 2**63: larger ones would be an OverflowError on the Rust side
    if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or not 0 <= x < 2**63:
        raise BadInputError(f"{what} must be a non-negative integer below 2**63, got {x!r}")
    return int(x)


def _opt_count(x: Any, what: str) -> Optional[int]:
    return None if x is None else _count(x, what)


def _opt_float(x: Any, what: str) -> Optional[float]:
    if x is None:
        return None
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise BadInputError(f"{what} must be a number, got {x!r}")
    return float(x)


# summary.csv columns kept as text; the others are numbers (empty: None)
_TEXT_COLUMNS = {"name", "group", "stage", "flip", "verdict", "single_start_flip", "error", "method"}


def _cell(column: str, text: str) -> Any:
    if column in _TEXT_COLUMNS:
        return text
    if text == "":
        return None
    try:
        return int(text)
    except ValueError:
        return float(text)


@dataclass(frozen=True)
class EvalSummary:
    """What :func:`eval` or :func:`merge` wrote into ``out_dir``.

    ``rows``: summary.csv's lines as dicts keyed by its header (``name``,
    ``group``, ``stage``, ``source_bases``, ..., ``seconds``, ``error``,
    ``method``): one line per map stage of each finished pair (a ``failed``
    line for a failed one), then the dense rows; numbers as int/float,
    empty cells as None, ``flip``/``verdict``/``error`` as text.
    ``pairs``: manifest rows run (or merged); ``failed``: those that
    failed (their ``error`` says why; the run itself did not fail);
    ``shard``: "K/N" for a shard's run, else None; ``csv``: summary.csv's
    text; ``warnings``: warnings the run gave (also in the pairs' files).
    """

    out_dir: str
    pairs: int
    failed: int
    shard: Optional[str]
    csv: str = field(repr=False)
    rows: List[Dict[str, Any]] = field(repr=False)
    warnings: List[str] = field(default_factory=list, repr=False)


def _summary(out_dir: Any, parts: Tuple[str, int, int, Optional[str], List[str]]) -> EvalSummary:
    text, pairs, failed, shard, found = parts
    rows = [
        {k: _cell(k, v) for k, v in row.items()}
        for row in _csv.DictReader(_io.StringIO(text))
    ]
    return EvalSummary(os.fspath(out_dir), pairs, failed, shard, text, rows, list(found))


def _shard(shard: Any) -> Optional[str]:
    if shard is None:
        return None
    if isinstance(shard, str):
        return shard
    if isinstance(shard, (tuple, list)) and len(shard) == 2:
        return f"{shard[0]}/{shard[1]}"
    raise BadInputError(f"shard: expected \"K/N\" or a pair (K, N), got {shard!r}")


def eval(  # noqa: A001 (the CLI's command name, on purpose)
    manifest: Union[str, "os.PathLike[str]"],
    out_dir: Union[str, "os.PathLike[str]"],
    *,
    shard: Union[None, str, Tuple[int, int]] = None,
    jobs: Optional[int] = None,
    resume: bool = False,
    data_dir: Union[None, str, "os.PathLike[str]"] = None,
    dense: bool = True,
    geodesics: str = "dijkstra",
    truth_geodesics: str = "fmm",
    threads: Optional[int] = None,
) -> EvalSummary:
    """Run every row of a manifest (the CSV ``isocorr eval`` reads; ``isocorr
    help eval`` gives its format) into ``out_dir``, as ``isocorr eval
    MANIFEST --out OUT_DIR`` does, through the same library code: the same
    ``pairs/NAME.json`` and ``summary.csv``, byte for byte but for the
    timings. summary.md and princeton.png are the CLI's alone (they need
    its renderer); make them from the pair files with ``isocorr eval-merge``
    if wanted.

    shard: ``"K/N"`` or ``(K, N)``: only the rows i (0-based) with
      ``i % N == K - 1``; ``out_dir`` then also gets ``shard.json``, and
      :func:`merge` joins the N folders into the unsharded run's output.
    jobs: pairs run at once (default 1; each pair also uses the threads).
    resume: keep pairs whose file is whole and made from the same row.
    data_dir: where ``$ISOCORR_DATA/`` paths point (default: the
      ``ISOCORR_DATA`` variable, else ``../shared/data``).
    dense: a dense map for every pair with ground truth (``--no-dense`` off).
    geodesics, truth_geodesics: as for :func:`match`.
    threads: worker threads (None: all cores); results do not depend on it.

    A pair that fails is that row's outcome (``failed`` counts them), not
    an exception. Raises ``BadInputError`` (unreadable or bad manifest, bad
    shard or options) or ``OutputError`` (``out_dir`` cannot be written).
    The GIL is released while it runs.
    """
    if jobs is None:
        jobs = 1
    parts = _isocorr.eval_manifest(
        os.fspath(manifest), os.fspath(out_dir), _shard(shard), _count(jobs, "jobs"),
        bool(resume), None if data_dir is None else os.fspath(data_dir), bool(dense),
        str(geodesics), str(truth_geodesics), _opt_count(threads, "threads"),
    )
    for w in parts[4]:
        _warnings.warn(w, stacklevel=2)
    return _summary(out_dir, parts)


def manifest_rows(manifest: Union[str, "os.PathLike[str]"]) -> List[str]:
    """The names of a manifest's rows, in manifest order (comment and empty
    lines are not rows): row i (0-based) is in shard ``i % N + 1``. The
    manifest is read and checked as :func:`eval` reads it; a bad one
    raises ``BadInputError`` with the library's message (file, line)."""
    return _isocorr.manifest_rows(os.fspath(manifest))


def merge(
    shard_dirs: Sequence[Union[str, "os.PathLike[str]"]],
    out_dir: Union[str, "os.PathLike[str]"],
) -> EvalSummary:
    """Join the output folders of ``eval(..., shard="K/N")`` for every K (any
    order) into ``out_dir``, as ``isocorr eval-merge`` does: ``pairs/`` copied
    byte for byte and the ``summary.csv`` an unsharded run writes. Raises
    ``BadInputError`` (a folder is not a shard, shards of other manifests
    or options, a shard missing or twice, a pair file lost) or
    ``OutputError``."""
    if isinstance(shard_dirs, (str, bytes, os.PathLike)):
        raise BadInputError("shard_dirs: give a list of folders, not one path")
    dirs = [os.fspath(d) for d in shard_dirs]
    return _summary(out_dir, _isocorr.merge_shards(dirs, os.fspath(out_dir)))
