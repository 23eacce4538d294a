"""Task files (JSON and npz): round trips and clear errors."""

import json

import numpy as np
import pytest

import lfd
from lfd.io import load_demos, save_demos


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
