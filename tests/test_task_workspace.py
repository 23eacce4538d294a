"""A model that cannot send a robot away (issue 23): every plan stays within the demos' workspace.

``offset_bound_`` is twice the largest distance of a training demo from the nominal plus a quarter of the
nominal's extent (recomputed here in numpy); every plan's offset from its nominal stays within it
per normal coordinate, whatever the obstacles. A reward that cannot hold the path near the
nominal (the real case: dVRK needle trials fitted with a far-away marker, the only way to fit
them before demos without obstacles did) is flagged at fit time (``hold_failure_``, an
LfdWarning), and ``lfd fit`` refuses it unless ``--force``.
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys
import warnings

import numpy as np
import pytest

import lfd

DATA = pathlib.Path(__file__).parent / "data" / "dvrk-needle" / "trials-01-40.npz"


def _resampled(p, n):
    s, d = np.linspace(0, 1, len(p)), np.linspace(0, 1, n)
    return np.column_stack([np.interp(d, s, p[:, j]) for j in range(p.shape[1])])


def _far_marker_demos(n=8):
    d = np.load(DATA)
    pts = [d[f"arm1_pos_{k}"] for k in range(1, n + 1)]
    ext = np.ptp(np.vstack(pts), axis=0).max()
    return [lfd.Demo(p, [lfd.Obstacle(p.mean(axis=0) + 100 * ext, "marker")]) for p in pts]


@pytest.mark.parametrize("name", ["corridor", "reach3d"])
def test_offset_bound_is_the_documented_formula_and_holds_every_plan(name):
    sc = getattr(lfd.paper.scenarios, name)(seed=1)
    m = lfd.TaskModel(mpc=sc.mpc, max_iter=20, n_threads=1).fit(sc.train)
    t = m.nominal_.shape[0]
    dev = max(np.linalg.norm(_resampled(d.points, t) - m.nominal_, axis=1).max() for d in sc.train)
    want = 2.0 * dev + 0.25 * np.ptp(m.nominal_, axis=0).max()
    np.testing.assert_allclose(m.offset_bound_, want, rtol=1e-12)
    assert m.hold_failure_ is None
    # markers right on the nominal, at many places: the plans' offsets stay within the bound
    # (per normal coordinate: a norm of at most sqrt(p - 1) times it)
    rng = np.random.default_rng(0)
    envs = [[lfd.Obstacle(m.nominal_[k], "marker")] for k in rng.integers(5, t - 5, size=20)]
    for path in m.reproduce_batch([m.start_] * 20, [m.goal_] * 20, envs):
        off = np.linalg.norm(path - m.nominal_, axis=1).max()
        assert off <= np.sqrt(m.nominal_.shape[1] - 1) * m.offset_bound_ * (1 + 1e-9)


def test_a_reward_that_cannot_hold_the_path_is_flagged_and_held_at_the_bound():
    demos = _far_marker_demos()
    with pytest.warns(lfd.LfdWarning, match="does not hold the path near the nominal"):
        m = lfd.TaskModel(n_threads=1).fit(demos)
    assert m.hold_failure_ is not None
    path = m.reproduce(obstacles=[lfd.Obstacle(m.nominal_[70], "marker")])
    # before the bound this plan went metres away from a 30 mm task
    assert np.linalg.norm(path - m.nominal_, axis=1).max() <= np.sqrt(2) * m.offset_bound_ * (1 + 1e-9)
    # the file keeps both
    back = lfd.TaskModel.from_json(m.to_json())
    assert back.offset_bound_ == m.offset_bound_ and back.hold_failure_ == m.hold_failure_


def test_lfd_fit_refuses_such_a_model_unless_forced(tmp_path):
    lfd.io.save_demos(tmp_path / "d.json", _far_marker_demos())
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    cmd = [sys.executable, "-m", "lfd.cli", "fit", str(tmp_path / "d.json"), "-o", str(tmp_path / "m.json"),
           "--quiet"]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 1 and "does not hold the path" in r.stderr and "--force" in r.stderr, r.stderr
    assert not (tmp_path / "m.json").exists()
    r = subprocess.run(cmd + ["--force"], capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert lfd.TaskModel.load(tmp_path / "m.json").hold_failure_ is not None


def test_model_files_without_the_bound_load_unbounded():
    sc = lfd.paper.scenarios.corridor(seed=0)
    m = lfd.TaskModel(mpc=sc.mpc, max_iter=3, n_threads=1).fit(sc.train)
    import json

    d = json.loads(m.to_json())
    d.pop("offset_bound")
    old = lfd.TaskModel.from_json(json.dumps(d))
    assert old.offset_bound_ is None and old.hold_failure_ is None
    d["offset_bound"] = -1.0
    with pytest.raises(ValueError, match="offset_bound"):
        lfd.TaskModel.from_json(json.dumps(d))
