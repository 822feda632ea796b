"""`isocorr.eval` and `isocorr.merge`: the CLI's eval through the same
library code, in shards, and over Ray (examples/python/ray_eval.py)."""

import csv
import importlib.util
import io
import os
import subprocess
import sys

import pytest

import isocorr
from conftest import REPO, read_json

# Three built-in rows (no data folder), few starts to stay quick; one row
# without ground truth (no dense map, no D_grd), one with its own radius.
MANIFEST = """\
name,group,source,target,ground_truth,radius,starts
c1-4,creature,builtin:creature:1,builtin:creature:4,identity,,8
# a comment line is not a row
c2-5,creature,builtin:creature:2,builtin:creature:5,identity,0.1,8
c0-3,other,builtin:creature:0,builtin:creature:3,none,0.1,8
"""

ROWS = ("c1-4", "c2-5", "c0-3")


@pytest.fixture(scope="module")
def manifest(tmp_path_factory):
    p = tmp_path_factory.mktemp("manifest") / "m.csv"
    p.write_text(MANIFEST)
    return p


@pytest.fixture(scope="module")
def whole(manifest, tmp_path_factory):
    """The manifest run unsharded from Python."""
    out = tmp_path_factory.mktemp("whole")
    return isocorr.eval(manifest, out), out


def rows_but_seconds(text):
    """summary.csv's lines as dicts, without the `seconds` column (a pair's
    own time, the one cell that differs between two runs)."""
    rows = list(csv.DictReader(io.StringIO(text)))
    assert rows and "seconds" in rows[0]
    for r in rows:
        del r["seconds"]
    return rows


def pair_file(out, name):
    """A pair's result file, without what differs between two runs of it:
    its timings and the thread count."""
    v = read_json(out / "pairs" / f"{name}.json")
    del v["timings_ms"]
    del v["options"]["threads"]
    if v.get("dense"):
        del v["dense"]["timings_ms"]
    return v


def assert_same_run(got_dir, want_dir):
    """Two outputs of the manifest: the same summary.csv but for seconds,
    and the same pair files (maps, measures, confidence...) but for timings."""
    got = (got_dir / "summary.csv").read_text()
    want = (want_dir / "summary.csv").read_text()
    assert rows_but_seconds(got) == rows_but_seconds(want)
    for name in ROWS:
        g, w = pair_file(got_dir, name), pair_file(want_dir, name)
        assert g["maps"] == w["maps"], name
        assert g == w, name


def test_eval_gives_the_cli_s_summary_and_maps(manifest, whole, tmp_path, cli):
    summary, out = whole
    assert (summary.pairs, summary.failed, summary.shard) == (3, 0, None)
    assert summary.csv == (out / "summary.csv").read_text()
    assert sorted(os.listdir(out / "pairs")) == sorted(f"{n}.json" for n in ROWS)
    # the parsed rows are summary.csv's lines: 5 stages per pair, then the
    # dense rows of the two pairs with ground truth
    assert [(r["name"], r["stage"]) for r in summary.rows][:5] == [
        ("c1-4", s) for s in ("initial_one_to_one", "one_to_one", "many_to_one", "refined", "spectral_baseline")
    ]
    assert [(r["name"], r["stage"]) for r in summary.rows if r["stage"] == "dense"] == [
        ("c1-4", "dense"), ("c2-5", "dense")
    ]
    first = summary.rows[0]
    assert isinstance(first["source_bases"], int) and isinstance(first["D_iso_r"], float)
    assert [r["D_grd_r"] for r in summary.rows if r["name"] == "c0-3"] == [None] * 5
    cli("eval", manifest, "--out", tmp_path / "cli", "--quiet")
    assert_same_run(out, tmp_path / "cli")


def test_shards_through_python_merge_into_the_unsharded_run(manifest, whole, tmp_path):
    _, out = whole
    dirs = [tmp_path / f"shard-{k}" for k in (1, 2, 3)]
    for k, d in zip((1, 2, 3), dirs):
        s = isocorr.eval(manifest, d, shard=f"{k}/3" if k != 2 else (2, 3))
        assert (s.pairs, s.failed, s.shard) == (1, 0, f"{k}/3")
        # the slice rule: row i is in shard i % 3 + 1
        assert os.listdir(d / "pairs") == [f"{ROWS[k - 1]}.json"]
        assert (d / "shard.json").is_file()
    merged = isocorr.merge(list(reversed(dirs)), tmp_path / "merged")
    assert (merged.pairs, merged.failed, merged.shard) == (3, 0, None)
    assert merged.csv == (tmp_path / "merged" / "summary.csv").read_text()
    assert_same_run(tmp_path / "merged", out)
    # the merge copies the shards' pair files byte for byte
    for k, d in zip((1, 2, 3), dirs):
        name = f"{ROWS[k - 1]}.json"
        assert (tmp_path / "merged" / "pairs" / name).read_bytes() == (d / "pairs" / name).read_bytes()


def test_the_ray_example_gives_the_single_machine_run(manifest, whole, tmp_path):
    """examples/python/ray_eval.py on a local Ray cluster it starts itself
    (2 CPUs): one task per row, then the merge."""
    if importlib.util.find_spec("ray") is None:
        msg = "ray is not installed (pip install ray)"
        if os.environ.get("ISOCORR_REQUIRE_RAY") == "1":
            pytest.fail(msg + " but ISOCORR_REQUIRE_RAY=1")
        pytest.skip("SKIPPED: " + msg)
    _, out = whole
    ray_out = tmp_path / "ray"
    p = subprocess.run(
        [sys.executable, str(REPO / "examples" / "python" / "ray_eval.py"), str(manifest), str(ray_out),
         "--num-cpus", "2"],
        capture_output=True, text=True, timeout=600,
    )
    assert p.returncode == 0, p.stderr
    assert "3 pair(s) over 3 task(s), 0 failed" in p.stdout
    assert sorted(os.listdir(ray_out / "shards")) == ["1", "2", "3"]
    assert_same_run(ray_out, out)


def test_bad_manifest_shard_and_output_raise(manifest, tmp_path):
    with pytest.raises(isocorr.BadInputError, match="missing.csv"):
        isocorr.eval(tmp_path / "missing.csv", tmp_path / "o")
    with pytest.raises(isocorr.BadInputError, match="missing.csv"):
        isocorr.manifest_rows(tmp_path / "missing.csv")
    bad = tmp_path / "bad.csv"
    bad.write_text("name,source\na,builtin:creature:1\n")
    with pytest.raises(isocorr.BadInputError, match="bad.csv"):
        isocorr.eval(bad, tmp_path / "o")
    for shard, why in [("4/3", "does not exist"), ("0/3", "does not exist"), ("x", "expected K/N"),
                       ((1, 0), "does not exist"), ([1, 2, 3], "expected")]:
        with pytest.raises(isocorr.BadInputError, match=why):
            isocorr.eval(manifest, tmp_path / "o", shard=shard)
    with pytest.raises(isocorr.BadInputError, match="jobs must be at least 1"):
        isocorr.eval(manifest, tmp_path / "o", jobs=0)
    # nothing was run or written by a refused call
    assert not (tmp_path / "o" / "summary.csv").exists()
    assert isocorr.manifest_rows(manifest) == list(ROWS)
    # an output folder below a file cannot be made
    (tmp_path / "file").write_text("")
    with pytest.raises(isocorr.OutputError, match="cannot create") as e:
        isocorr.eval(manifest, tmp_path / "file" / "out")
    assert isinstance(e.value, OSError)


def test_bad_merges_raise(manifest, tmp_path):
    with pytest.raises(isocorr.BadInputError, match="not the output of"):
        isocorr.merge([tmp_path], tmp_path / "m")
    with pytest.raises(isocorr.BadInputError, match="no shard folders"):
        isocorr.merge([], tmp_path / "m")
    with pytest.raises(isocorr.BadInputError, match="a list of folders"):
        isocorr.merge(str(tmp_path), tmp_path / "m")
    one = manifest.parent / "one.csv"
    one.write_text("name,source,target,ground_truth\nbroken,builtin:creature:x,builtin:creature:1,none\n"
                   "also,builtin:creature:y,builtin:creature:1,none\n")
    isocorr.eval(one, tmp_path / "s1", shard="1/2")
    with pytest.raises(isocorr.BadInputError, match=r"shard\(s\) 2 of 2 missing"):
        isocorr.merge([tmp_path / "s1"], tmp_path / "m")


def test_a_failed_pair_is_its_row_s_outcome(tmp_path):
    m = tmp_path / "m.csv"
    m.write_text("name,source,target,ground_truth\nbroken,builtin:creature:x,builtin:creature:1,none\n")
    s = isocorr.eval(m, tmp_path / "o")
    assert (s.pairs, s.failed) == (1, 1)
    assert [(r["name"], r["stage"]) for r in s.rows] == [("broken", "failed")]
    assert "pose of a built-in creature must be a number" in s.rows[0]["error"]
