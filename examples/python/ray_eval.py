#!/usr/bin/env python3
"""Run an isocorr manifest on a Ray cluster: one Ray task per manifest row,
then one merge, giving the summary.csv and pairs/ of one unsharded
``isocorr eval`` run.

    pip install ./python ray
    python examples/python/ray_eval.py manifests/creature.csv out/ray                  # a local Ray started here
    python examples/python/ray_eval.py manifests/paper.csv out/ray --address auto      # a running cluster (ray start --head)
    python examples/python/ray_eval.py manifests/paper.csv out/ray --address ray://head:10001 --data /shared/data

Row i (0-based) is shard i+1 of N = the number of rows (``isocorr.eval(...,
shard=(i + 1, N))``, so shard K holds exactly row K-1); its task writes
OUT/shards/K/ (pairs/NAME.json, summary.csv, shard.json), and
``isocorr.merge`` joins every OUT/shards/K into OUT (pairs/ copied byte for
byte, summary.csv as the unsharded run writes it). Every worker must see
OUT, the manifest and the data at the same paths (a shared file system);
the manifest's relative paths are read from its own folder. A task that
fails (a worker lost) is retried by Ray; a pair that fails is its row's
outcome, reported in summary.csv, as in ``isocorr eval``. Rerun with
``--resume`` to keep the pairs already finished.

Exit code: 0, or 3 when a pair failed (as ``isocorr eval``), 2 on bad
arguments or a bad manifest.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import List, Optional


def run_row(manifest: str, shard_dir: str, k: int, n: int, options: dict) -> dict:
    """The Ray task: shard k of n (one row) into shard_dir."""
    import isocorr

    s = isocorr.eval(manifest, shard_dir, shard=(k, n), **options)
    return {"shard": s.shard, "pairs": s.pairs, "failed": s.failed}


def main(argv: Optional[List[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("manifest", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--address", default=None,
                   help="Ray cluster to join (auto, ray://HOST:10001); default: start a local one")
    p.add_argument("--num-cpus", type=int, default=None,
                   help="CPUs of the local Ray started without --address (default: all)")
    p.add_argument("--cpus-per-task", type=float, default=1,
                   help="CPUs Ray reserves per row (each row's match uses that many threads)")
    p.add_argument("--data", default=None, help="folder of $ISOCORR_DATA/ paths, as seen by the workers")
    p.add_argument("--resume", action="store_true", help="keep pairs already finished")
    p.add_argument("--no-dense", action="store_true", help="no dense maps")
    a = p.parse_args(argv)

    import ray

    import isocorr

    manifest = a.manifest.resolve()
    out = a.out.resolve()
    try:
        # read and checked here, before any task: a bad manifest is refused
        # with the library's message
        n = len(isocorr.manifest_rows(manifest))
    except isocorr.BadInputError as e:
        print(f"ray_eval: error: {e}", file=sys.stderr)
        return 2
    if n == 0:
        print(f"ray_eval: error: {manifest}: no rows", file=sys.stderr)
        return 2
    options = {
        "resume": a.resume,
        "dense": not a.no_dense,
        # each task's match uses the CPUs Ray reserved for it
        "threads": max(int(a.cpus_per_task), 1),
        "data_dir": None if a.data is None else os.fspath(Path(a.data).resolve()),
    }
    if a.address is None:
        ray.init(num_cpus=a.num_cpus, include_dashboard=False)
    else:
        ray.init(address=a.address)
    try:
        task = ray.remote(num_cpus=a.cpus_per_task, max_retries=2)(run_row)
        dirs = [out / "shards" / str(k) for k in range(1, n + 1)]
        refs = [task.remote(os.fspath(manifest), os.fspath(d), k, n, options)
                for k, d in zip(range(1, n + 1), dirs)]
        try:
            ray.get(refs)
        except ray.exceptions.RayTaskError as e:
            # a bad manifest or options: the library's message, as from the CLI
            cause = e.as_instanceof_cause()
            print(f"ray_eval: error: {cause}", file=sys.stderr)
            return 2 if isinstance(cause, isocorr.BadInputError) else 1
    finally:
        ray.shutdown()
    summary = isocorr.merge(dirs, out)
    print(f"ray_eval: {summary.pairs} pair(s) over {n} task(s), {summary.failed} failed; "
          f"wrote {out}/summary.csv and pairs/")
    return 3 if summary.failed else 0


if __name__ == "__main__":
    sys.exit(main())
