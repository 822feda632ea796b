"""The Python API: arrays in and out, the CLI's maps, errors, the GIL."""

import threading
import time

import numpy as np
import pytest

import isocorr
from conftest import cli_maps, plain, read_json

SPARSE = ("initial_one_to_one", "one_to_one", "many_to_one", "spectral_baseline", "refined")


@pytest.fixture(scope="module")
def poses():
    """Poses 1 and 4 of the built-in creature (what `isocorr demo` matches)."""
    return isocorr.creature(1), isocorr.creature(4)


@pytest.fixture(scope="module")
def demo_match(poses):
    """The demo's match through Python: identity ground truth, dense map."""
    (v1, f1), (v2, f2) = poses
    return isocorr.match(v1, f1, v2, f2, ground_truth="identity", dense=True)


def write_off(path, v, f):
    # repr() of a float is its shortest exact decimal: the file is exact
    with open(path, "w") as out:
        out.write(f"OFF\n{len(v)} {len(f)} 0\n")
        out.writelines(f"{x!r} {y!r} {z!r}\n" for x, y, z in v.tolist())
        out.writelines(f"3 {a} {b} {c}\n" for a, b, c in f.tolist())


def test_load_mesh_round_trips_arrays(tmp_path, poses):
    (v, f), _ = poses
    p = tmp_path / "creature.off"
    write_off(p, v, f)
    v2, f2 = isocorr.load_mesh(p)
    assert v2.dtype == np.float64 and v2.shape == v.shape
    assert f2.dtype == np.int64 and f2.shape == f.shape
    np.testing.assert_array_equal(v2, v)
    np.testing.assert_array_equal(f2, f)
    # a quad is fanned into two triangles, as the CLI reads it
    q = tmp_path / "quad.obj"
    q.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    vq, fq = isocorr.load_mesh(str(q))
    assert vq.shape == (4, 3)
    np.testing.assert_array_equal(fq, [[0, 1, 2], [0, 2, 3]])


def test_load_mesh_of_a_cli_file(tmp_path, cli, poses):
    p = tmp_path / "pose1.ply"
    cli("synth", "creature", "--pose", 1, "--out", p)
    v, f = isocorr.load_mesh(p)
    np.testing.assert_array_equal(v, poses[0][0])
    np.testing.assert_array_equal(f, poses[0][1])


def test_match_on_the_creature(poses, demo_match):
    (v1, _), (v2, _) = poses
    r = demo_match
    assert isinstance(r, isocorr.Result)
    assert set(r.maps) == set(SPARSE) | {"dense"}
    assert r.result_map == "refined"
    for name in SPARSE:
        m = r.maps[name]
        assert m.dtype == np.int64 and m.ndim == 2 and m.shape[1] == 2, name
        assert m.shape[0] >= 2
        assert (m[:, 0] >= 0).all() and (m[:, 0] < len(v1)).all(), name
        assert (m[:, 1] >= 0).all() and (m[:, 1] < len(v2)).all(), name
    # sources of the many-to-one maps are the source bases, in order
    np.testing.assert_array_equal(r.maps["many_to_one"][:, 0], r.source_bases)
    d = r.maps["dense"]
    assert d.dtype == np.int64 and d.shape == (len(v1),)
    assert (d >= 0).all() and (d < len(v2)).all()
    # the refined map is the result: it must match most vertices well
    # (identity ground truth on this easy pair; the demo has 0.01)
    g = r.measures["refined"]
    assert g["pairs"] == len(r.source_bases)
    assert 0 <= g["princeton_mean"] < 0.05
    assert r.measures["dense"]["princeton_mean"] < 0.05
    assert set(r.measures) == set(SPARSE) | {"dense"}
    assert r.confidence["verdict"] in ("confident", "ambiguous")
    for stage in ("sampling", "geodesics", "spectral", "em", "refine", "dense", "total"):
        assert r.timings[stage] >= 0
    assert r.timings["total"] >= r.timings["em"] + r.timings["dense"]
    assert isinstance(r.warnings, list)
    assert 0 < r.radius <= 1


def test_same_maps_as_the_cli_demo(tmp_path, cli, demo_match):
    cli("demo", "--out", tmp_path / "demo", "--quiet")
    want = read_json(tmp_path / "demo" / "result.json")
    got = demo_match.maps
    assert set(got) == set(cli_maps(want))
    for name, m in cli_maps(want).items():
        np.testing.assert_array_equal(got[name], m, err_msg=name)
    assert plain(demo_match.measures) == want["measures"]
    assert plain(demo_match.confidence) == want["confidence"]


def test_same_maps_as_cli_match_on_files(tmp_path, cli):
    """Files written by the CLI, read by load_mesh and matched from Python
    (no ground truth, no dense map) equal `isocorr match` on the files."""
    a, b = tmp_path / "a.off", tmp_path / "b.off"
    cli("synth", "creature", "--pose", 2, "--out", a)
    cli("synth", "creature", "--pose", 5, "--out", b)
    cli("match", a, b, "--out", tmp_path / "r.json", "--quiet")
    want = read_json(tmp_path / "r.json")
    r = isocorr.match(*isocorr.load_mesh(a), *isocorr.load_mesh(b))
    assert set(r.maps) == set(cli_maps(want))
    for name, m in cli_maps(want).items():
        np.testing.assert_array_equal(r.maps[name], m, err_msg=name)
    assert plain(r.measures) == want["measures"]


def test_faces_are_oriented_as_the_cli_orients_them(tmp_path, cli, poses):
    """A mesh with some faces reversed: the CLI orients faces on load (the
    left/right test reads normals); the arrays get the same repair."""
    (v1, f1), (v2, f2) = poses
    f1 = f1.copy()
    f1[::7] = f1[::7, ::-1]
    a, b = tmp_path / "a.off", tmp_path / "b.off"
    write_off(a, v1, f1)
    write_off(b, v2, f2)
    cli("match", a, b, "--out", tmp_path / "r.json", "--quiet", "--starts", 16)
    want = read_json(tmp_path / "r.json")
    r = isocorr.match(v1, f1, v2, f2, starts=16)
    for name, m in cli_maps(want).items():
        np.testing.assert_array_equal(r.maps[name], m, err_msg=name)
    assert plain(r.confidence) == want["confidence"]
    assert [w for w in r.warnings if "reversed to orient" in w] == [
        "source mesh: " + w.split(": ", 1)[1] for w in want["warnings"] if "reversed to orient" in w
    ]
    assert len(r.warnings) == len(want["warnings"]) == 1


def test_same_maps_as_the_cli_on_real_data(tmp_path, cli, data_dir):
    """A real pair with a remeshed target and a ground-truth file."""
    d = data_dir / "remeshed" / "hg"
    src, tgt, gt = d / "source.off", d / "target.off", d / "gt.txt"
    cli("match", src, tgt, "--ground-truth", gt, "--out", tmp_path / "r.json", "--quiet")
    want = read_json(tmp_path / "r.json")
    truth = np.loadtxt(gt, dtype=np.int64, comments="#", ndmin=2)
    r = isocorr.match(*isocorr.load_mesh(src), *isocorr.load_mesh(tgt), ground_truth=truth)
    assert set(r.maps) == set(cli_maps(want))
    for name, m in cli_maps(want).items():
        np.testing.assert_array_equal(r.maps[name], m, err_msg=name)
    assert plain(r.measures) == want["measures"]
    # the CLI's warnings name the files, ours the meshes: same count
    assert len(r.warnings) == len(want["warnings"])


def test_screen_false_runs_every_start_as_the_cli_no_screen(tmp_path, cli, poses):
    """Above 300 bases the starts are screened unless screen=False, which
    is the CLI's --no-screen: the same maps and confidence as the CLI."""
    (v1, f1), (v2, f2) = poses
    a, b = tmp_path / "a.off", tmp_path / "b.off"
    write_off(a, v1, f1)
    write_off(b, v2, f2)
    opts = dict(bases=320, starts=6, refine=False)
    screened = isocorr.match(v1, f1, v2, f2, **opts)
    every = isocorr.match(v1, f1, v2, f2, screen=False, **opts)
    assert screened.confidence["screening"]["starts"] == 6
    kept = screened.confidence["screening"]["kept"]
    assert 0 < len(kept) <= 4 and screened.confidence["hypotheses"] == len(kept)
    assert every.confidence.get("screening") is None
    assert every.confidence["hypotheses"] == 6
    for flags, r in ((["--no-screen"], every), ([], screened)):
        out = tmp_path / f"r{len(flags)}.json"
        cli("match", a, b, "--bases", 320, "--starts", 6, "--no-refine", *flags,
            "--out", out, "--quiet")
        want = read_json(out)
        for name, m in cli_maps(want).items():
            np.testing.assert_array_equal(r.maps[name], m, err_msg=f"{flags} {name}")
        assert plain(r.confidence) == want["confidence"]


def test_threads_do_not_change_the_maps(poses):
    (v1, f1), (v2, f2) = poses
    one = isocorr.match(v1, f1, v2, f2, threads=1, starts=8)
    two = isocorr.match(v1, f1, v2, f2, threads=2, starts=8)
    for name in one.maps:
        np.testing.assert_array_equal(one.maps[name], two.maps[name], err_msg=name)


def test_objects_with_vertices_and_faces(poses):
    class Mesh:  # what a trimesh.Trimesh offers
        def __init__(self, v, f):
            self.vertices, self.faces = v, f

    (v1, f1), (v2, f2) = poses
    a = isocorr.match(Mesh(v1, f1), Mesh(v2, f2), starts=4)
    b = isocorr.match(v1, f1, v2, f2, starts=4)
    for name in a.maps:
        np.testing.assert_array_equal(a.maps[name], b.maps[name], err_msg=name)
    np.testing.assert_array_equal(isocorr.sample(Mesh(v1, f1)), isocorr.sample(v1, f1))
    np.testing.assert_array_equal(
        isocorr.geodesics(Mesh(v1, f1), sources=[3]), isocorr.geodesics(v1, f1, [3])
    )


def test_any_layout_and_dtype_gives_the_same_maps(poses):
    """Fortran order, a strided view, float32-exact coordinates and int32
    faces are read as the same mesh."""
    (v1, f1), (v2, f2) = poses
    base = isocorr.match(v1, f1, v2, f2, starts=4)
    wide = np.zeros((len(v1), 6))
    wide[:, ::2] = v1
    other = isocorr.match(
        wide[:, ::2], np.asfortranarray(f1.astype(np.int32)),
        np.asfortranarray(v2), f2.astype(np.uint32), starts=4,
    )
    for name in base.maps:
        np.testing.assert_array_equal(base.maps[name], other.maps[name], err_msg=name)


def test_sample_and_geodesics(poses):
    (v, f), _ = poses
    b = isocorr.sample(v, f)
    assert b.dtype == np.int64 and b.ndim == 1 and len(b) > 10
    assert len(set(b.tolist())) == len(b) and (b >= 0).all() and (b < len(v)).all()
    # a larger radius gives fewer bases; bases=N is met (roughly) by searching r
    assert len(isocorr.sample(v, f, radius=0.15)) < len(b)
    g = isocorr.geodesics(v, f, b[:3])
    assert g.dtype == np.float64 and g.shape == (3, len(v))
    assert (g[np.arange(3), b[:3]] == 0).all() and np.isfinite(g).all()
    # edge-graph distances are symmetric; fast marching is shorter
    np.testing.assert_allclose(g[0, b[1]], g[1, b[0]])
    fmm = isocorr.geodesics(v, f, b[:3], method="fmm")
    assert (fmm <= g + 1e-9).all() and (fmm < g).any()
    # the geodesic from one vertex to another is at least the straight line
    straight = np.linalg.norm(v - v[b[0]], axis=1)
    assert (g[0] >= straight - 1e-9).all()


TET_V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
TET_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])


@pytest.mark.parametrize(
    "v, f, message",
    [
        (TET_V[:, :2], TET_F, "vertex positions must have shape (n, 3), got (4, 2)"),
        (TET_V, TET_F[:, :2], "faces must have shape (m, 3) (triangles), got (4, 2)"),
        (TET_V.ravel(), TET_F, "vertex positions must have shape (n, 3), got (12,)"),
        (TET_V.astype(str), TET_F, "vertex positions must be a float (or integer) array, got dtype <U"),
        (TET_V.astype(complex), TET_F, "must be a float (or integer) array, got dtype complex128"),
        (TET_V, TET_F.astype(float), "faces must be an integer array of vertex indices, got dtype float64"),
        (np.where(np.eye(4, 3, k=1) > 0, np.nan, TET_V), TET_F, "vertex 0 has a non-finite coordinate (NaN)"),
        (np.where(np.eye(4, 3) > 0, np.inf, TET_V), TET_F, "vertex 0 has a non-finite coordinate (inf)"),
        (TET_V, np.where(TET_F == 3, 4, TET_F), "face 1 refers to vertex 4, but the vertices are numbered 0..4"),
        (TET_V, -TET_F, "face 0 refers to vertex -2"),
        (TET_V, np.array([[0, 0, 1]]), "face 0 uses vertex 0 more than once"),
        (np.zeros((0, 3)), np.zeros((0, 3), dtype=int), "the mesh has 0 vertices and 0 faces; at least one triangle is needed"),
        (TET_V, np.zeros((0, 3), dtype=int), "at least one triangle is needed"),
    ],
)
def test_bad_arrays_are_refused_with_the_library_message(v, f, message):
    for call in (
        lambda: isocorr.match(v, f, TET_V, TET_F),
        lambda: isocorr.sample(v, f),
        lambda: isocorr.geodesics(v, f, [0]),
    ):
        with pytest.raises(isocorr.BadInputError) as e:
            call()
        assert message in str(e.value)
        assert "mesh (V" in str(e.value)  # names which mesh
        assert isinstance(e.value, ValueError) and isinstance(e.value, isocorr.IsocorrError)


def test_bad_target_names_the_target(poses):
    (v1, f1), (v2, f2) = poses
    bad = v2.copy()
    bad[7, 2] = np.nan
    with pytest.raises(isocorr.BadInputError, match=r"^target mesh \(V2, F2\): vertex 7 has a non-finite"):
        isocorr.match(v1, f1, bad, f2)


def test_bad_files_options_and_limits(tmp_path, poses):
    (v1, f1), (v2, f2) = poses
    p = tmp_path / "broken.off"
    p.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n")
    with pytest.raises(isocorr.BadInputError, match="broken.off: face 0 .*refers to vertex 7"):
        isocorr.load_mesh(p)
    with pytest.raises(isocorr.BadInputError, match="cannot read file"):
        isocorr.load_mesh(tmp_path / "missing.off")
    with pytest.raises(isocorr.BadInputError, match=r"radius must be in \(0, 1\]"):
        isocorr.match(v1, f1, v2, f2, radius=1.5)
    with pytest.raises(isocorr.BadInputError, match="not both"):
        isocorr.match(v1, f1, v2, f2, radius=0.1, bases=50)
    with pytest.raises(isocorr.BadInputError, match="dims must be between 1 and 20"):
        isocorr.match(v1, f1, v2, f2, dims=0)
    with pytest.raises(isocorr.BadInputError, match="unknown geodesic method|geodesics"):
        isocorr.match(v1, f1, v2, f2, geodesics="exact")
    with pytest.raises(isocorr.BadInputError, match="identity ground truth needs the same vertex order"):
        isocorr.match(v1, f1, TET_V, TET_F, ground_truth="identity")
    with pytest.raises(isocorr.BadInputError, match="out of range for the target mesh"):
        isocorr.match(v1, f1, v2, f2, ground_truth=[[0, 0], [1, len(v2)]])
    with pytest.raises(isocorr.BadInputError, match="already has a true target"):
        isocorr.match(v1, f1, v2, f2, ground_truth=[[0, 0], [0, 1]])
    # a misspelt keyword is a bad input like any other (it was a bare ValueError)
    with pytest.raises(isocorr.BadInputError, match='expected None, "identity"'):
        isocorr.match(v1, f1, v2, f2, ground_truth="Identity")
    with pytest.raises(isocorr.ResourceLimitError, match="over the limit of 0 MiB"):
        isocorr.match(v1, f1, v2, f2, memory_limit_mib=0)
    # options these meshes cannot meet, as the CLI's exit code 2 says
    # (harness::failure is the one table for both)
    with pytest.raises(isocorr.BadInputError, match="asked for 10 bases but the mesh has only 4"):
        isocorr.sample(TET_V, TET_F, bases=10)
    with pytest.raises(isocorr.BadInputError, match="threads must be at least 1"):
        isocorr.match(v1, f1, v2, f2, threads=0)
    # refused before allocating, not an abort of the interpreter
    with pytest.raises(isocorr.ResourceLimitError, match="over the limit of 0 MiB"):
        isocorr.geodesics(v1, f1, np.arange(len(v1)), memory_limit_mib=0)
    # counts past what Rust takes are bad input, not an OverflowError
    with pytest.raises(isocorr.BadInputError, match="below 2\\*\\*63"):
        isocorr.match(v1, f1, v2, f2, bases=2**70)


def test_ground_truth_as_a_table_equals_identity(poses):
    (v1, f1), (v2, f2) = poses
    a = isocorr.match(v1, f1, v2, f2, ground_truth="identity", starts=4)
    b = isocorr.match(v1, f1, v2, f2, ground_truth=np.arange(len(v1)), starts=4)
    assert a.measures == b.measures
    assert "princeton_mean" in a.measures["refined"]
    assert "princeton_mean" not in isocorr.match(v1, f1, v2, f2, starts=4).measures["refined"]


def test_the_gil_is_released_during_a_match(poses):
    """A second Python thread makes progress while a match runs: it records
    when it ran, and some of those moments fall in the middle of the match."""
    (v1, f1), (v2, f2) = poses
    ticks, stop = [], threading.Event()

    def count():
        n = 0
        while not stop.is_set():
            n += 1
            if n % 1000 == 0:
                ticks.append(time.perf_counter())

    t = threading.Thread(target=count)
    t.start()
    try:
        time.sleep(0.05)
        t0 = time.perf_counter()
        # with the dense map, so the match lasts long enough to tell (the
        # sparse match alone is now ≈ 0.2 s on a quiet machine: session 9's
        # CI failed the guard below at 0.19 s; with dense ≈ 0.7 s)
        isocorr.match(v1, f1, v2, f2, threads=1, dense=True)
        t1 = time.perf_counter()
    finally:
        stop.set()
        t.join()
    middle = [x for x in ticks if t0 + 0.25 * (t1 - t0) < x < t1 - 0.25 * (t1 - t0)]
    assert t1 - t0 > 0.2, "the match was too quick to tell"
    assert len(middle) > 10, f"the other thread ran {len(middle)} times in the middle half of a {t1 - t0:.2f} s match"
