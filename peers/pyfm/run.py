#!/usr/bin/env python3
"""Run pyFM (pyfmaps) on the pairs of an isocorr eval manifest that have
ground truth, writing per pair

    OUT/<name>/dense.csv   `source_vertex,target_vertex`, one line per source
                           vertex in source order (isocorr's dense-map layout)
    OUT/<name>/peer.json   seconds, versions, parameters

for `isocorr eval MANIFEST --out DIR --peer pyfm=OUT` to score with the same
measures as isocorr's own maps. Use peers/pyfm/run.sh, which sets up the
pinned virtual environment first.

The pipeline is pyFM's own (its README's quickstart): both meshes loaded as
they are (no normalisation: the map does not depend on scale or position),
Laplace-Beltrami spectrum on an intrinsic triangulation (k = 150), WKS
descriptors, a functional map fitted with the orientation-preserving term
on, ZoomOut, then the point-to-point map.

Direction: pyFM's `p2p_21` gives, for each vertex of its mesh 2, a vertex of
its mesh 1. isocorr's dense map gives, for each SOURCE vertex, a TARGET
vertex; so the model is built as FunctionalMapping(target, source) (mesh 1 =
target, mesh 2 = source), and its p2p_21 is written as is.

A pair already done (its peer.json records the same meshes and parameters)
is skipped; a pair whose meshes another row already ran is copied, not run
again (e.g. the Table 1 rows repeat one pair at several base counts).
"""

import argparse
import csv
import json
import os
import shutil
import sys
import time
from pathlib import Path

# What the run used; recorded in every peer.json, and a change of any of
# them reruns the pairs.
PARAMS = {
    "process": {"k": 150, "intrinsic": True},
    "preprocess": {"n_descr": 100, "descr_type": "WKS", "subsample_step": 1, "k_process": 150},
    "fit": {"K": 30, "w_descr": 1.0, "w_lap": 0.1, "w_dcomm": 1.0, "w_orient": 1.0},
    "zoomout_refine": {"nit": 16, "step": 5},
    "model": "FunctionalMapping(target, source); dense map = p2p_21 of the ZoomOut map",
}


def parse_manifest(path):
    """Rows of an isocorr manifest (header with name, source, target,
    ground_truth; '#' comments and blank lines skipped; no quoting)."""
    rows = []
    header = None
    with open(path) as f:
        for n, line in enumerate(f, 1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            cells = [c.strip() for c in s.split(",")]
            if header is None:
                header = cells
                for col in ("name", "source", "target", "ground_truth"):
                    if col not in header:
                        sys.exit(f"{path}: line {n}: the header needs a '{col}' column")
                continue
            if len(cells) != len(header):
                sys.exit(f"{path}: line {n}: {len(cells)} cells, the header has {len(header)}")
            rows.append(dict(zip(header, cells), line=n))
    return rows


def resolve(cell, manifest_dir, data):
    """A manifest path as `isocorr eval` resolves it."""
    prefix = "$ISOCORR_DATA/"
    if cell.startswith(prefix):
        return data / cell[len(prefix):]
    return manifest_dir / cell


def write_atomic(path, text):
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def versions():
    from importlib.metadata import version

    return {p: version(p) for p in ("pyfmaps", "numpy", "scipy", "potpourri3d", "robust_laplacian")} | {
        "python": sys.version.split()[0]
    }


def run_pair(source, target):
    """pyFM's pipeline; returns (target vertex per source vertex, timings s)."""
    from pyFM.functional import FunctionalMapping
    from pyFM.mesh import TriMesh

    t = {}
    cpu = time.process_time()
    start = time.perf_counter()
    mesh_t = TriMesh.load(str(target))
    mesh_s = TriMesh.load(str(source))
    t["load"] = time.perf_counter() - start
    s = time.perf_counter()
    for m in (mesh_t, mesh_s):
        m.process(**PARAMS["process"])
    t["spectrum"] = time.perf_counter() - s
    # mesh 1 = target, mesh 2 = source: p2p_21[source vertex] = target vertex
    model = FunctionalMapping(mesh_t, mesh_s)
    s = time.perf_counter()
    model.preprocess(**PARAMS["preprocess"])
    t["descriptors"] = time.perf_counter() - s
    s = time.perf_counter()
    model.fit(**PARAMS["fit"])
    t["fit"] = time.perf_counter() - s
    s = time.perf_counter()
    fm_zo = model.zoomout_refine(**PARAMS["zoomout_refine"])
    p2p_21 = model.get_p2p(fm_zo)
    t["zoomout"] = time.perf_counter() - s
    t["total"] = time.perf_counter() - start
    # all threads' CPU time: unlike the wall time, not inflated when the
    # machine is shared
    t["cpu"] = time.process_time() - cpu
    if len(p2p_21) != mesh_s.n_vertices:
        raise RuntimeError(f"pyFM gave {len(p2p_21)} entries for {mesh_s.n_vertices} source vertices")
    return p2p_21, t, (mesh_s.n_vertices, mesh_t.n_vertices)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("manifest", type=Path)
    ap.add_argument("--out", type=Path, required=True, help="output folder: OUT/<name>/dense.csv, peer.json")
    ap.add_argument("--data", type=Path, help="data folder for $ISOCORR_DATA/ paths [default: $ISOCORR_DATA, else ../shared/data]")
    ap.add_argument("--only", help="comma-separated pair names to run (default: every pair with ground truth)")
    ap.add_argument("--force", action="store_true", help="run again pairs already done")
    ap.add_argument(
        "--smallest-first",
        action="store_true",
        help="run the pairs in order of their mesh files' size (most pairs done soonest)",
    )
    a = ap.parse_args()
    data = a.data or Path(os.environ.get("ISOCORR_DATA", "../shared/data"))
    rows = parse_manifest(a.manifest)
    only = set(a.only.split(",")) if a.only else None
    if only:
        unknown = only - {r["name"] for r in rows}
        if unknown:
            sys.exit(f"{a.manifest}: no pair named {sorted(unknown)}")
    if a.smallest_first:
        def size(r):
            try:
                return sum(resolve(r[c], a.manifest.parent, data).stat().st_size for c in ("source", "target"))
            except OSError:
                return 0
        rows.sort(key=size)  # stable: manifest order among equals
    a.out.mkdir(parents=True, exist_ok=True)
    vers = versions()
    done_by_key = {}
    failed = 0
    for r in rows:
        name = r["name"]
        if only and name not in only:
            continue
        if r["ground_truth"] in ("", "none"):
            continue  # nothing to score it against
        if r["source"].startswith("builtin:") or r["target"].startswith("builtin:"):
            print(f"  {name:<22} skipped: built-in shapes exist only inside isocorr")
            continue
        if r.get("largest_component", "") == "true":
            print(f"  {name:<22} skipped: largest_component renumbers vertices, which pyFM does not do")
            continue
        manifest_dir = a.manifest.parent
        src = resolve(r["source"], manifest_dir, data)
        tgt = resolve(r["target"], manifest_dir, data)
        key = {"source": r["source"], "target": r["target"], "params": PARAMS, "versions": vers}
        pair_dir = a.out / name
        meta_path = pair_dir / "peer.json"
        csv_path = pair_dir / "dense.csv"
        if not a.force and meta_path.is_file() and csv_path.is_file():
            try:
                old = json.loads(meta_path.read_text())
            except ValueError:
                old = {}
            if old.get("key") == key:
                print(f"  {name:<22} already done ({old.get('seconds', float('nan')):.1f} s)")
                done_by_key.setdefault(json.dumps(key, sort_keys=True), pair_dir)
                continue
        pair_dir.mkdir(parents=True, exist_ok=True)
        same = done_by_key.get(json.dumps(key, sort_keys=True))
        if same is not None:
            shutil.copyfile(same / "dense.csv", csv_path.with_name("dense.csv.tmp"))
            os.replace(csv_path.with_name("dense.csv.tmp"), csv_path)
            meta = json.loads((same / "peer.json").read_text())
            meta["copied_from"] = same.name
            write_atomic(meta_path, json.dumps(meta, indent=2) + "\n")
            print(f"  {name:<22} same meshes as {same.name}: copied")
            continue
        try:
            p2p, t, (ns, nt) = run_pair(src, tgt)
        except Exception as e:  # one pair's failure is that pair's
            failed += 1
            print(f"  {name:<22} FAILED: {type(e).__name__}: {e}")
            continue
        lines = ["source_vertex,target_vertex"] + [f"{v},{int(w)}" for v, w in enumerate(p2p)]
        # the map first, then the record that marks the pair done
        write_atomic(csv_path, "\n".join(lines) + "\n")
        meta = {
            "peer": "pyfm",
            "name": name,
            "source": str(src),
            "target": str(tgt),
            "source_vertices": ns,
            "target_vertices": nt,
            "seconds": t["total"],
            "cpu_seconds": t["cpu"],
            "threads": {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")},
            "timings_s": t,
            "parameters": PARAMS,
            "versions": vers,
            "direction": "dense.csv: target vertex of each source vertex, in source order (pyFM p2p_21 of FunctionalMapping(target, source))",
            "key": key,
        }
        write_atomic(meta_path, json.dumps(meta, indent=2) + "\n")
        done_by_key[json.dumps(key, sort_keys=True)] = pair_dir
        print(f"  {name:<22} {t['total']:.1f} s wall, {t['cpu']:.1f} s CPU ({ns} -> {nt} vertices)", flush=True)
    if failed:
        sys.exit(f"{failed} pair(s) failed")


if __name__ == "__main__":
    main()
