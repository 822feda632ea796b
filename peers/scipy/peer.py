#!/usr/bin/env python3
"""The numpy/scipy peers of `isocorr-bench perf`, timed in the same run on the same input.

The bench writes the input (raw little-endian arrays, shapes in meta.json) into DIR and runs:

  peer.py dijkstra DIR REPS   scipy.sparse.csgraph.dijkstra from every source over the edge graph
                              (graph_offsets.u32, graph_neighbours.u32, graph_lengths.f64, sources.u32);
                              compares the source-to-source distances with ours (ours_bases.f64)
  peer.py lsap DIR REPS       scipy.optimize.linear_sum_assignment on cost.f64 (rows x cols)
  peer.py estep DIR REPS      a plain numpy E-step (SPEC 7: C[i, j] = mean over pairs (l, m), l != i, of
                              |g_S(i, l) - g_T(j, m)|) from gs.f64, gt.f64, pairs.u32; compares with cost.f64

Each prints one JSON line: {"seconds": [per repeat], ...check values}. Only the work is timed
(not reading the files), as the bench times its own side.
"""
import json
import sys
import time
from pathlib import Path

import numpy as np
import scipy
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial.distance import cdist


def timed(reps, f):
    seconds, out = [], None
    for _ in range(reps):
        t = time.perf_counter()
        out = f()
        seconds.append(time.perf_counter() - t)
    return seconds, out


def run_dijkstra(d, meta, reps):
    n = meta["vertices"]
    offsets = np.fromfile(d / "graph_offsets.u32", dtype="<u4").astype(np.int64)
    neighbours = np.fromfile(d / "graph_neighbours.u32", dtype="<u4")
    lengths = np.fromfile(d / "graph_lengths.f64", dtype="<f8")
    sources = np.fromfile(d / "sources.u32", dtype="<u4").astype(np.int64)
    g = csr_matrix((lengths, neighbours, offsets), shape=(n, n))
    seconds, fields = timed(reps, lambda: dijkstra(g, directed=True, indices=sources))
    ours = np.fromfile(d / "ours_bases.f64", dtype="<f8").reshape(len(sources), len(sources))
    theirs = fields[:, sources]
    return {"seconds": seconds, "max_abs_diff": float(np.max(np.abs(theirs - ours)))}


def run_lsap(d, meta, reps):
    rows, cols = meta["rows"], meta["cols"]
    cost = np.fromfile(d / "cost.f64", dtype="<f8").reshape(rows, cols)
    seconds, (r, c) = timed(reps, lambda: linear_sum_assignment(cost))
    return {"seconds": seconds, "total_cost": float(cost[r, c].sum())}


def e_step(gs, gt, pairs):
    """The E-step as a scipy user writes it: gather the map's columns, then the L1 distance of
    every source row to every target row with scipy's C `cdist(..., "cityblock")` (one thread;
    1.8x faster than a blocked numpy broadcast at N = 1000, measured by the review)."""
    ls, ms = pairs[:, 0], pairs[:, 1]
    a = gs[:, ls]  # |S| x k
    b = gt[:, ms]  # |T| x k
    ns, k = a.shape[0], len(ls)
    c = cdist(a, b, "cityblock")
    own = np.full(ns, -1)
    own[ls] = np.arange(k)
    has = own >= 0
    # g_S(i, i) = 0: the pair whose source is i adds |0 - b[j, p_i]|, which d_iso leaves out
    c[has] -= b[:, own[has]].T
    others = np.where(has, k - 1, k)
    return np.where(others[:, None] > 0, np.maximum(c, 0.0) / np.maximum(others, 1)[:, None], 0.0)


def run_estep(d, meta, reps):
    ns, nt, k = meta["source_bases"], meta["target_bases"], meta["pairs"]
    gs = np.fromfile(d / "gs.f64", dtype="<f8").reshape(ns, ns)
    gt = np.fromfile(d / "gt.f64", dtype="<f8").reshape(nt, nt)
    pairs = np.fromfile(d / "pairs.u32", dtype="<u4").astype(np.int64).reshape(k, 2)
    seconds, c = timed(reps, lambda: e_step(gs, gt, pairs))
    ours = np.fromfile(d / "cost.f64", dtype="<f8").reshape(ns, nt)
    return {"seconds": seconds, "max_abs_diff": float(np.max(np.abs(c - ours)))}


def main():
    if len(sys.argv) != 4 or sys.argv[1] not in ("dijkstra", "lsap", "estep"):
        sys.exit(__doc__)
    what, d, reps = sys.argv[1], Path(sys.argv[2]), int(sys.argv[3])
    meta = json.loads((d / "meta.json").read_text())
    run = {"dijkstra": run_dijkstra, "lsap": run_lsap, "estep": run_estep}[what]
    out = run(d, meta, reps)
    out["versions"] = {"numpy": np.__version__, "scipy": scipy.__version__}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
