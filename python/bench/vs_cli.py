"""Time a Python match against the CLI's on the same pair, alternating,
in one run (issue 13: within 10 %). Not a test: speed is measured, not
asserted.

    python python/bench/vs_cli.py [SOURCE TARGET] [--repeats N]

Default pair: TOSCA dog0 -> dog3 (25K vertices) from $ISOCORR_DATA.
CLI: wall time of `isocorr match SOURCE TARGET --out ... --quiet` (process
start, load, match, JSON). Python: `load_mesh` of both files plus `match`,
default options (no dense map), in this process.
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import isocorr

REPO = Path(__file__).resolve().parents[2]


def main():
    data = Path(os.environ.get("ISOCORR_DATA", REPO.parent / "shared" / "data"))
    ap = argparse.ArgumentParser()
    ap.add_argument("source", nargs="?", default=data / "tosca" / "dog0.off")
    ap.add_argument("target", nargs="?", default=data / "tosca" / "dog3.off")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    cli = os.environ.get("ISOCORR_CLI", REPO / "target" / "release" / "isocorr")
    times = {"cli": [], "python": []}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "r.json"
        for _ in range(a.repeats):
            t = time.perf_counter()
            subprocess.run([str(cli), "match", str(a.source), str(a.target), "--out", str(out), "--quiet"],
                           check=True, stdout=subprocess.DEVNULL)
            times["cli"].append(time.perf_counter() - t)
            t = time.perf_counter()
            isocorr.match(*isocorr.load_mesh(a.source), *isocorr.load_mesh(a.target))
            times["python"].append(time.perf_counter() - t)
    for k, v in times.items():
        print(f"{k:7s} median {statistics.median(v) * 1e3:7.0f} ms  runs " + " ".join(f"{x * 1e3:.0f}" for x in v))
    ratio = statistics.median(times["python"]) / statistics.median(times["cli"])
    print(f"python / cli = {ratio:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
