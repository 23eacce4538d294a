"""Task files (JSON, npz and CSV demos): round trips, the MPC settings, and clear errors."""

import json
import pathlib

import numpy as np
import pytest

import lfd
from lfd.io import Task, load_demos, load_task, save_demos, save_task


def _demos():
    rng = np.random.default_rng(0)
    return [
        lfd.Demo(rng.normal(size=(20, 2)), [lfd.Obstacle([0.1, 0.2], "marker")]),
        lfd.Demo(
            rng.normal(size=(20, 2)), [lfd.Obstacle([0.3, -0.2], "cup"), lfd.Obstacle([0, 0], "marker")]
        ),
        lfd.Demo(rng.normal(size=(20, 2))),
    ]


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_round_trip_is_exact(tmp_path, suffix):
    demos = _demos()
    path = tmp_path / f"demos{suffix}"
    save_demos(path, demos)
    back = load_demos(path)
    assert len(back) == len(demos)
    for a, b in zip(demos, back):
        np.testing.assert_array_equal(a.points, b.points)  # JSON floats round-trip exactly (repr)
        assert list(a.obstacles) == list(b.obstacles)


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"):
        load_demos(tmp_path / "nope.json")


def test_bad_json(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_demos(p)


def test_wrong_format_and_version(tmp_path):
    p = tmp_path / "a.json"
    p.write_text(json.dumps({"format": "other", "version": 1, "demos": []}))
    with pytest.raises(ValueError, match="not an lfd task file"):
        load_demos(p)
    p.write_text(json.dumps({"format": "lfd-demos", "version": 99, "demos": []}))
    with pytest.raises(ValueError, match="version 99"):
        load_demos(p)


def test_bad_shapes_name_the_demo(tmp_path):
    p = tmp_path / "a.json"
    p.write_text(json.dumps({"format": "lfd-demos", "version": 1, "demos": [{"points": [1, 2, 3]}]}))
    with pytest.raises(ValueError, match="demo 0: .*points"):
        load_demos(p)
    p.write_text(json.dumps({"format": "lfd-demos", "version": 1,
                             "demos": [{"points": [[0, 0], [1, 1]], "obstacles": [{"position": [0, 0]}]}]}))
    with pytest.raises(ValueError, match="demo 0, obstacle 0"):
        load_demos(p)


def test_corrupt_npz(tmp_path):
    p = tmp_path / "a.npz"
    p.write_bytes(b"garbage")
    with pytest.raises(ValueError, match="npz"):
        load_demos(p)


# --------------------------------------------------------------------------------------------------
# the task file's MPC settings (the walls the demos were recorded between)


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_the_mpc_settings_survive_save_and_load(tmp_path, suffix):
    demos = _demos()
    mpc = lfd.MPC(horizon=6, lag=0.4, d_bounds=(-0.02, 0.03), u_max=0.5)
    path = tmp_path / f"task{suffix}"
    save_demos(path, demos, mpc=mpc)
    task = load_task(path)
    assert isinstance(task, Task) and task.files == (str(path),)
    assert task.mpc == mpc and task.mpc.to_dict() == mpc.to_dict()
    assert task.d_bounds == [[-0.02], [0.03]]
    back = load_demos(path)  # still the list of demos
    assert isinstance(back, list) and len(back) == len(demos)
    for a, b in zip(demos, back):
        np.testing.assert_array_equal(a.points, b.points)
        assert list(a.obstacles) == list(b.obstacles)
    save_task(tmp_path / f"again{suffix}", task)
    assert load_task(tmp_path / f"again{suffix}").mpc == mpc


def test_the_version_is_2_with_mpc_settings_and_1_without(tmp_path):
    save_demos(tmp_path / "plain.json", _demos())
    save_demos(tmp_path / "walls.json", _demos(), mpc=lfd.MPC(d_bounds=(-0.02, 0.02)))
    plain = json.loads((tmp_path / "plain.json").read_text())
    walls = json.loads((tmp_path / "walls.json").read_text())
    assert plain["version"] == 1 and "mpc" not in plain
    assert walls["version"] == 2 and walls["mpc"]["d_bounds"] == [[-0.02], [0.02]]
    task = load_task(tmp_path / "plain.json")
    assert task.mpc is None and task.d_bounds is None
    assert lfd.io.DEMOS_VERSION == 2 and lfd.io.DEMOS_VERSIONS == (1, 2)
    save_demos(tmp_path / "plain.npz", _demos())
    with np.load(tmp_path / "plain.npz") as z:
        assert "mpc" not in z.files and "version" not in z.files  # as an older lfd wrote it


def test_a_hand_written_mpc_entry_reads_in_versions_1_and_2(tmp_path):
    p = tmp_path / "a.json"
    for version in (1, 2):
        p.write_text(json.dumps({"format": "lfd-demos", "version": version,
                                 "mpc": {"d_bounds": [-0.01, 0.01]},
                                 "demos": [{"points": [[0, 0], [1, 1]]}]}))  # fmt: skip
        mpc = load_task(p).mpc
        assert mpc.horizon == 10 and mpc.d_bounds == [-0.01, 0.01]  # the others at their defaults
    p.write_text(json.dumps({"format": "lfd-demos", "version": 2, "mpc": None,
                             "demos": [{"points": [[0, 0], [1, 1]]}]}))  # fmt: skip
    assert load_task(p).mpc is None


@pytest.mark.parametrize(
    "mpc, needle",
    [
        ([1, 2], "'mpc' must be an object"),
        ({"walls": 0.02}, "unknown setting(s) 'walls'"),
        ({"horizon": 0}, "horizon"),
        ({"horizon": "ten"}, "horizon"),
        ({"d_bounds": [0.02, -0.02]}, "d_bounds"),
        ({"d_bounds": 0.02}, "d_bounds"),
        ({"lag": 1.5}, "lag"),
    ],
)
def test_bad_mpc_entries_name_the_file_and_the_setting(tmp_path, mpc, needle):
    p = tmp_path / "bad.json"
    demos = [{"points": [[0, 0], [1, 1]]}]
    p.write_text(json.dumps({"format": "lfd-demos", "version": 2, "mpc": mpc, "demos": demos}))
    with pytest.raises(ValueError) as e:
        load_task(p)
    assert str(e.value).startswith(f"{p}: 'mpc'") and needle in str(e.value), str(e.value)


def test_bad_npz_settings(tmp_path):
    pts = np.zeros((3, 2))
    np.savez(tmp_path / "v.npz", points_0=pts, version=np.array(7))
    with pytest.raises(ValueError, match="v.npz: task archive version 7"):
        load_task(tmp_path / "v.npz")
    np.savez(tmp_path / "m.npz", points_0=pts, mpc=np.array(3.0))
    with pytest.raises(ValueError, match="m.npz: 'mpc' must be a 0-d string"):
        load_task(tmp_path / "m.npz")
    np.savez(tmp_path / "j.npz", points_0=pts, mpc=np.array('{"horizon": '))
    with pytest.raises(ValueError, match="j.npz: 'mpc': not valid JSON"):
        load_task(tmp_path / "j.npz")


def test_wrong_types(tmp_path):
    with pytest.raises(TypeError, match="`mpc` must be an lfd.MPC"):
        save_demos(tmp_path / "a.json", _demos(), mpc={"d_bounds": [-0.02, 0.02]})
    with pytest.raises(TypeError, match="`path`"):
        load_task(3)
    with pytest.raises(TypeError, match="`task`"):
        save_task(tmp_path / "a.json", _demos())
    with pytest.raises(ValueError, match="at least one"):
        save_demos(tmp_path / "a.json", [])


# --------------------------------------------------------------------------------------------------
# CSV demos


def _write_csv(path, header, rows):
    lines = [",".join(header)]
    lines += [",".join(c if isinstance(c, str) else repr(float(c)) for c in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def _recorded(rng, n, jitter=0.4):
    """Sample times of a recording: increasing, unevenly spaced (steps 1 +- jitter of the mean)."""
    steps = 0.01 * (1.0 + jitter * rng.uniform(-1, 1, n - 1))
    return np.concatenate([[0.3], 0.3 + np.cumsum(steps)])


def test_a_csv_folder_with_uneven_times_is_resampled_uniformly(tmp_path):
    rng = np.random.default_rng(3)
    want = []
    for name, n in (("trial_b", 41), ("trial_a", 33)):
        t = _recorded(rng, n)
        x, y = np.cos(3 * t), t**2 + 0.1 * np.sin(7 * t)
        grip = rng.integers(0, 2, n)
        rows = [(ti, f"{'open' if g else 'closed'}", xi, yi, 0.1 * g) for ti, g, xi, yi in zip(t, grip, x, y)]
        _write_csv(tmp_path / f"{name}.csv", [" T", "gripper", "X ", " y ", "Force"], rows)
        tu = np.linspace(t[0], t[-1], n)
        want.append((name, np.column_stack([np.interp(tu, t, x), np.interp(tu, t, y)])))
    task = load_task(tmp_path)
    assert [pathlib.Path(f).name for f in task.files] == ["trial_a.csv", "trial_b.csv"]  # sorted by name
    assert task.mpc is None
    want.sort()
    for d, (_, pts) in zip(task.demos, want):
        assert d.obstacles == () and d.orientations is None
        np.testing.assert_allclose(d.points, pts, rtol=0, atol=1e-15)
    # the uneven times matter: the rows as they are differ from the resampled demo
    raw = np.loadtxt(tmp_path / "trial_a.csv", delimiter=",", skiprows=1, usecols=(2, 3))
    assert np.abs(raw - task.demos[0].points).max() > 1e-4


def test_csv_without_t_takes_the_rows_as_uniform_and_reads_3d(tmp_path):
    pts = np.random.default_rng(0).normal(size=(7, 3))
    _write_csv(tmp_path / "one.csv", ["note", "z", "y", "x"], [('"a, b"', r[2], r[1], r[0]) for r in pts])
    (d,) = load_demos(tmp_path / "one.csv")
    np.testing.assert_array_equal(d.points, pts)  # repr round-trips exactly


def test_glob_patterns_and_lists_of_files(tmp_path):
    for i in (2, 1, 3):
        _write_csv(tmp_path / f"run{i}.csv", ["x", "y"], [(i, 0), (i, 1)])
    _write_csv(tmp_path / "other.csv", ["x", "y"], [(9, 0), (9, 1)])
    got = load_demos(str(tmp_path / "run*.csv"))
    assert [d.points[0, 0] for d in got] == [1.0, 2.0, 3.0]
    assert len(load_demos(tmp_path)) == 4
    listed = load_demos([tmp_path / "run3.csv", tmp_path / "other.csv"])  # the order given
    assert [d.points[0, 0] for d in listed] == [3.0, 9.0]


def test_csv_orientations_are_normalised_sign_continuous_and_slerped(tmp_path):
    rng = np.random.default_rng(5)
    n = 50
    t = _recorded(rng, n)
    angle = 2.0 * (t - t[0])  # a constant rate about a fixed axis: slerp between samples is exact
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    q = np.column_stack([np.cos(angle / 2), np.sin(angle / 2)[:, None] * axis])
    stored = q * (1.0 + 0.004 * rng.uniform(-1, 1, (n, 1)))  # not quite unit, as recorded values
    stored[1::4] *= -1.0  # q and -q: the same rotation
    pts = np.column_stack([t, 2 * t])
    _write_csv(tmp_path / "pose.csv", ["t", "x", "y", "qx", "qw", "qz", "qy"],
               [(ti, p[0], p[1], s[1], s[0], s[3], s[2]) for ti, p, s in zip(t, pts, stored)])  # fmt: skip
    (d,) = load_demos(tmp_path / "pose.csv")
    tu = np.linspace(t[0], t[-1], n)
    au = 2.0 * (tu - t[0])
    want = np.column_stack([np.cos(au / 2), np.sin(au / 2)[:, None] * axis])
    np.testing.assert_allclose(d.orientations, want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d.points, np.column_stack([tu, 2 * tu]), rtol=0, atol=1e-15)
    # without t: the rows as they are, normalised and made sign-continuous
    _write_csv(tmp_path / "rows.csv", ["qw", "qx", "qy", "qz", "x", "y"],
               [(*s, p[0], p[1]) for p, s in zip(pts, stored)])  # fmt: skip
    (d,) = load_demos(tmp_path / "rows.csv")
    np.testing.assert_allclose(d.orientations, q, rtol=0, atol=1e-15)
    assert np.all(np.abs(np.linalg.norm(d.orientations, axis=1) - 1) < 1e-15)


@pytest.mark.parametrize(
    "text, needle",
    [
        ("x,y\n0,0\n", "at least 2 rows"),
        ("y,z\n0,0\n1,1\n", "no 'x' column"),
        ("x,gripper\n0,0\n1,1\n", "no 'y' column in the header (columns: 'x', 'gripper')"),
        ("0.1,0.2\n0.3,0.4\n", "the first row must be a header"),
        ("x,y\n0,0\n1,abc\n", "line 3, column 'y': 'abc' is not a number"),
        ("x,y\n0,0\n,1\n", "line 3, column 'x': an empty cell is not a number"),
        ("x,y\n0,0\n1,nan\n", "line 3, column 'y': nan is not finite"),
        ("x,y\n0,0\n1,inf\n", "line 3, column 'y': inf is not finite"),
        ("x,y\n0,0,0\n1,1\n", "line 2: 3 cells, the header has 2 columns"),
        ("t,x,y\n0,0,0\n0.2,1,1\n0.2,2,2\n", "line 4, column 't': t = 0.20000000000000001 is not after"),
        ("t,x,y\n0,0,0\n-1,1,1\n", "line 3, column 't'"),
        ("x,y,qw,qx\n0,0,1,0\n1,1,1,0\n", "qw, qx but not qy, qz"),
        ("x,y,qw,qx,qy,qz\n0,0,1,0,0,0\n1,1,0,0,0,0\n", "line 3, columns qw,qx,qy,qz: the quaternion has"),
        ("x,X,y\n0,0,0\n1,1,1\n", "the column 'x' twice"),
        ("", "empty file"),
    ],
)
def test_bad_csv_demos_name_the_file_line_and_column(tmp_path, text, needle):
    p = tmp_path / "trial.csv"
    p.write_text(text)
    with pytest.raises(ValueError) as e:
        load_demos(p)
    assert str(e.value).startswith(f"{p}: ") and needle in str(e.value), str(e.value)


def test_bad_csv_sources(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.txt").write_text("x,y\n")
    with pytest.raises(ValueError, match="a folder without CSV demo files"):
        load_demos(tmp_path / "empty")
    with pytest.raises(ValueError, match=r"trials/\*\.csv: the pattern matches no file"):
        load_demos(str(tmp_path / "trials" / "*.csv"))
    with pytest.raises(FileNotFoundError, match="no such file"):
        load_demos(tmp_path / "trial.csv")
    _write_csv(tmp_path / "a.csv", ["x", "y"], [(0, 0), (1, 1)])
    _write_csv(tmp_path / "b.csv", ["x", "y", "z"], [(0, 0, 0), (1, 1, 1)])
    with pytest.raises(ValueError, match="mix dimensions: .*a.csv has 2-D positions, .*b.csv 3-D"):
        load_demos(tmp_path)
    with pytest.raises(ValueError, match="not a .csv file"):
        load_demos([tmp_path / "a.csv", tmp_path / "empty" / "notes.txt"])
    (tmp_path / "c.csv").write_bytes(b"x,y\n0,\xff\n1,1\n")
    with pytest.raises(ValueError, match="c.csv: not a CSV demo: not UTF-8"):
        load_demos(tmp_path / "c.csv")
    (tmp_path / "bom.csv").write_bytes(b"\xef\xbb\xbfX,Y\n0,0\n1,1\n")  # a byte-order mark (Excel)
    assert load_demos(tmp_path / "bom.csv")[0].points.tolist() == [[0, 0], [1, 1]]


def test_obstacles_csv_gives_the_csv_demos_their_obstacles(tmp_path):
    for name in ("trial01", "trial02", "trial03"):
        _write_csv(tmp_path / f"{name}.csv", ["x", "y"], [(0, 0), (1, 1)])
    (tmp_path / "obstacles.csv").write_text(
        "Demo , Class,x,y,radius\ntrial02,marker,0.5,0.1,0.01\n0,cup,0.2,-0.1,0.02\ntrial02, cup ,0.7,0,0\n"
    )
    task = load_task(tmp_path)
    assert len(task.demos) == 3  # obstacles.csv is not a demo
    assert task.demos[0].obstacles == (lfd.Obstacle([0.2, -0.1], "cup"),)
    assert task.demos[1].obstacles == (lfd.Obstacle([0.5, 0.1], "marker"), lfd.Obstacle([0.7, 0.0], "cup"))
    assert task.demos[2].obstacles == ()
    # a glob picking some files: the rows of the others are skipped, and the index counts the loaded ones
    picked = load_demos(str(tmp_path / "trial0[13].csv"))
    assert [d.obstacles for d in picked] == [(lfd.Obstacle([0.2, -0.1], "cup"),), ()]
    (tmp_path / "obstacles.csv").write_text("demo,class,x,y\ntrial9,marker,0,0\n")
    with pytest.raises(ValueError, match="obstacles.csv: line 2, column 'demo': 'trial9' is neither"):
        load_demos(tmp_path)
    (tmp_path / "obstacles.csv").write_text("demo,class,x,y,z\n0,marker,0,0,0\n")
    with pytest.raises(ValueError, match="obstacles.csv: a 'z' column, but the demos are 2-D"):
        load_demos(tmp_path)
    (tmp_path / "obstacles.csv").write_text("demo,x,y\n0,0,0\n")
    with pytest.raises(ValueError, match="obstacles.csv: no 'class' column"):
        load_demos(tmp_path)
    (tmp_path / "obstacles.csv").write_text("demo,class,x,y\n0,,0,0\n")
    with pytest.raises(ValueError, match="obstacles.csv: line 2: .*cls"):
        load_demos(tmp_path)
    with pytest.raises(ValueError, match="holds the obstacles"):
        load_demos(tmp_path / "obstacles.csv")
    sub = tmp_path / "more"
    sub.mkdir()
    _write_csv(sub / "trial04.csv", ["x", "y"], [(0, 0), (1, 1)])
    with pytest.raises(ValueError, match="from 2 folders"):
        load_demos([tmp_path / "trial01.csv", sub / "trial04.csv"])
