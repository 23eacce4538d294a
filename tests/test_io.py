"""Task files (JSON and npz): round trips, the MPC settings, and clear errors."""

import json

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
