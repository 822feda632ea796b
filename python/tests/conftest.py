"""Shared helpers: the CLI binary and the data folder."""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]


def cli_path() -> Path:
    """The `isocorr` binary: $ISOCORR_CLI, else target/release/isocorr."""
    return Path(os.environ.get("ISOCORR_CLI", REPO / "target" / "release" / "isocorr"))


@pytest.fixture(scope="session")
def cli():
    """Run the CLI; returns a function(args...) -> CompletedProcess (checked)."""
    exe = cli_path()
    if not exe.exists():
        # CI builds it first; a missing binary there is a failure, not a skip
        if os.environ.get("ISOCORR_REQUIRE_CLI") == "1":
            pytest.fail(f"CLI binary {exe} not found (set ISOCORR_CLI)")
        pytest.skip(f"SKIPPED: CLI binary {exe} not found (cargo build --release -p isocorr-cli, or set ISOCORR_CLI)")

    def run(*args):
        return subprocess.run(
            [str(exe), *map(str, args)], check=True, capture_output=True, text=True
        )

    return run


@pytest.fixture(scope="session")
def data_dir():
    """$ISOCORR_DATA (default ../shared/data beside the repo); skipped with a
    visible message when absent, unless ISOCORR_REQUIRE_DATA=1 (then a failure)."""
    d = Path(os.environ.get("ISOCORR_DATA", REPO.parent / "shared" / "data"))
    if not d.is_dir():
        msg = f"data folder {d} not found (set ISOCORR_DATA)"
        if os.environ.get("ISOCORR_REQUIRE_DATA") == "1":
            pytest.fail(msg + " but ISOCORR_REQUIRE_DATA=1")
        pytest.skip("SKIPPED: " + msg)
    return d


def read_json(path):
    with open(path) as f:
        return json.load(f)


def cli_maps(result_json):
    """result.json's maps as numpy arrays, the absent (null) ones left out."""
    return {
        k: np.asarray(v, dtype=np.int64)
        for k, v in result_json["maps"].items()
        if v is not None
    }


def plain(x):
    """Tuples to lists, recursively, so that Python values compare with JSON's."""
    if isinstance(x, dict):
        return {k: plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    return x
