"""Stubs of the native module ``isocorr._isocorr`` (the public API and its
docs are in ``isocorr/__init__.py``; call that, not this)."""

from typing import Any, Dict, List, Optional, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

class Result:
    """What :func:`isocorr.match` computed."""

    maps: Dict[str, npt.NDArray[np.int64]]
    """Map name -> vertex map, as ``result.json``'s ``maps``:
    "initial_one_to_one", "one_to_one", "many_to_one", "spectral_baseline"
    and, when computed, "refined": (k, 2) int64 rows ``[source_vertex,
    target_vertex]``; "dense" (with ``dense=True``): (#V1,) int64,
    ``dense[i]`` = target vertex of source vertex i (pyFM's ``p2p_21``
    with its mesh 2 = our source)."""
    result_map: str
    """The key of ``maps`` to use: "refined", or "many_to_one" with ``refine=False``."""
    measures: Dict[str, Any]
    """Map name -> measures, as ``result.json``'s ``measures`` (D_iso,
    d_iso_max and in multiples of r; with ground truth, ``ground_truth``:
    D_grd, Princeton mean and curve...)."""
    timings: Dict[str, float]
    """Stage -> wall time in ms: prepare, sampling, geodesics, spectral,
    em, refine, dense, truth_fields, measures, total."""
    warnings: List[str]
    """Non-fatal problems (each mesh's, then the match's), as the CLI words them."""
    confidence: Optional[Dict[str, Any]]
    """Which EM hypothesis was chosen and how sure (``result.json``'s ``confidence``)."""
    radius: float
    """The sampling radius r, as a fraction of the source's geodesic diameter."""
    source_bases: npt.NDArray[np.int64]
    """(N1,) source base vertices, in sampling order."""
    target_bases: npt.NDArray[np.int64]
    """(N2,) target base vertices, in sampling order."""

def match_arrays(
    v1: npt.NDArray[np.float64],
    f1: npt.NDArray[Any],
    v2: npt.NDArray[np.float64],
    f2: npt.NDArray[Any],
    radius: Optional[float],
    bases: Optional[int],
    ground_truth: Union[None, str, npt.NDArray[np.int64]],
    dense: bool,
    starts: int,
    dims: int,
    max_iters: int,
    allow_reflection: bool,
    refine: bool,
    geodesics: str,
    truth_geodesics: str,
    memory_limit_mib: int,
    largest_component: bool,
    threads: Optional[int],
    screen: bool,
) -> Result: ...
def load_mesh(
    path: Any, largest_component: bool = False
) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.int64], List[str]]: ...
def creature(pose: int) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]: ...
def sample(
    v: npt.NDArray[np.float64],
    f: npt.NDArray[Any],
    radius: Optional[float],
    bases: Optional[int],
    largest_component: bool,
    threads: Optional[int],
) -> npt.NDArray[np.int64]: ...
def geodesics(
    v: npt.NDArray[np.float64],
    f: npt.NDArray[Any],
    sources: npt.NDArray[np.int64],
    method: str,
    largest_component: bool,
    threads: Optional[int],
    memory_limit_mib: int,
) -> npt.NDArray[np.float64]: ...
def eval_manifest(
    manifest: str,
    out_dir: str,
    shard: Optional[str],
    jobs: int,
    resume: bool,
    data_dir: Optional[str],
    dense: bool,
    geodesics: str,
    truth_geodesics: str,
    threads: Optional[int],
) -> Tuple[str, int, int, Optional[str], List[str]]:
    """(summary.csv text, rows run, rows failed, "K/N" or None, warnings)."""
    ...
def merge_shards(
    shard_dirs: List[str], out_dir: str
) -> Tuple[str, int, int, Optional[str], List[str]]:
    """As :func:`eval_manifest`'s."""
    ...
def manifest_rows(manifest: str) -> List[str]: ...
