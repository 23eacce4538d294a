"""Speed and acceleration limits (issue 23): lfd.Limits, reproduce(duration=) stretched to meet
them, the online planner's rate limiter, the defaults from the demos, the CLI options."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import lfd
from lfd.paper import scenarios


@pytest.fixture(scope="module")
def corridor():
    sc = scenarios.corridor(seed=0)
    return sc, lfd.TaskModel(mpc=sc.mpc, max_iter=5).fit(sc.train)


def _fd_peaks(x, t):
    """Largest speed and acceleration by numpy's finite differences of the samples."""
    xd = np.gradient(x, t, axis=0, edge_order=2)
    dt = t[1] - t[0]
    xdd = np.empty_like(x)
    xdd[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) / dt**2
    xdd[0] = (2 * x[0] - 5 * x[1] + 4 * x[2] - x[3]) / dt**2
    xdd[-1] = (2 * x[-1] - 5 * x[-2] + 4 * x[-3] - x[-4]) / dt**2
    return np.linalg.norm(xd, axis=1).max(), np.linalg.norm(xdd, axis=1).max()


def test_defaults_are_the_demos_peaks_times_the_margin(corridor):
    sc, model = corridor
    v1 = a1 = 0.0
    for d in sc.train:
        x = np.asarray(d.points, dtype=float)
        v, a = _fd_peaks(x, np.linspace(0.0, 1.0, x.shape[0]))
        v1, a1 = max(v1, v), max(a1, a)
    for duration in (1.0, 2.5):
        lim = model.limits_for(duration)
        np.testing.assert_allclose(lim.max_speed, 1.5 * v1 / duration, rtol=1e-12)
        np.testing.assert_allclose(lim.max_accel, 1.5 * a1 / duration**2, rtol=1e-12)
    # kept by the model file
    again = lfd.TaskModel.from_json(model.to_json())
    assert again.limits_for(2.0) == model.limits_for(2.0)


def test_reproduce_with_tight_limits_keeps_the_geometry_and_meets_them(corridor):
    sc, model = corridor
    obstacles = list(sc.test[0].obstacles)
    free = model.reproduce(obstacles=obstacles, duration=2.0, max_speed=100.0, max_accel=1e4)
    assert free.t[-1] == 2.0
    v2, a2 = _fd_peaks(free.x, free.t)
    for vmax, amax in ((0.5 * v2, 1e4), (1e3, 0.3 * a2), (0.7 * v2, 0.7 * a2)):
        with pytest.warns(lfd.LfdWarning, match="stretched"):
            tr = model.reproduce(obstacles=obstacles, duration=2.0, max_speed=vmax, max_accel=amax)
        np.testing.assert_allclose(tr.x, free.x, rtol=0, atol=1e-12)
        assert tr.t[-1] > 2.0
        np.testing.assert_allclose(np.diff(tr.t), tr.t[-1] / (len(tr.t) - 1), rtol=1e-12)
        v, a = _fd_peaks(tr.x, tr.t)
        assert v <= vmax * (1 + 1e-9) and a <= amax * (1 + 1e-9)
        # the smallest such duration: one of the two is at its limit
        assert abs(v / vmax - 1) < 1e-9 or abs(a / amax - 1) < 1e-9
        np.testing.assert_allclose(np.linalg.norm(tr.xd, axis=1).max(), v, rtol=1e-9)
    # within the limits: no warning, the duration asked for
    with warnings.catch_warnings():
        warnings.simplefilter("error", lfd.LfdWarning)
        assert model.reproduce(duration=2.0, max_speed=2 * v2, max_accel=2 * a2).t[-1] == 2.0
    with pytest.raises(ValueError, match="duration"):
        model.reproduce(max_speed=1.0)


def test_online_limited_around_a_marker_appearing_mid_motion(corridor):
    sc, model = corridor
    duration, dt = 2.0, 0.005
    free = model.online(duration=duration, dt=dt)
    lim = model.limits_for(duration)
    assert free.limits == lim
    marker = np.array([[0.12, 0.0]])
    none = np.empty((0, 2))
    runs = {}
    for name, kw in (("unlimited", {"max_speed": 1e6, "max_accel": 1e9}), ("default", {})):
        op = model.online(duration=duration, dt=dt, **kw)
        path = [op.position]
        while not op.done:
            # the marker appears on the path when the actor is a third of the way
            obs = marker if op.ticks > op.n_samples // 3 else none
            path.append(op.step(obs, classes=["marker"] if len(obs) else None))
            assert op.ticks < 10 * op.n_samples
        runs[name] = (np.array(path), op)
    x, op = runs["default"]
    steps = np.diff(x, axis=0)
    assert np.linalg.norm(steps, axis=1).max() <= lim.max_speed * dt + 1e-12
    assert np.linalg.norm(np.diff(steps, axis=0), axis=1).max() <= lim.max_accel * dt**2 + 1e-12
    goal = model.nominal_for()[-1]
    assert op.done
    # the limited command ends on the MPC's last command, at the goal (the planner's end offset)
    xu, _ = runs["unlimited"]
    np.testing.assert_array_equal(x[-1], xu[-1])
    np.testing.assert_allclose(x[-1], goal, rtol=0, atol=1e-5)
    # without the limits the jump around the marker is faster than the limit allows
    assert np.linalg.norm(np.diff(xu, axis=0), axis=1).max() > 1.5 * lim.max_speed * dt
    # tighter limits given explicitly
    op = model.online(duration=duration, dt=dt, max_speed=0.5 * lim.max_speed, max_accel=0.5 * lim.max_accel)
    path = [op.position]
    while not op.done:
        path.append(op.step(none))
    steps = np.diff(np.array(path), axis=0)
    assert np.linalg.norm(steps, axis=1).max() <= 0.5 * lim.max_speed * dt + 1e-12
    np.testing.assert_allclose(path[-1], goal, rtol=0, atol=1e-5)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
@pytest.mark.parametrize("name", ["max_speed", "max_accel"])
def test_bad_limits_name_the_argument(corridor, name, bad):
    _, model = corridor
    kw = {"max_speed": 1.0, "max_accel": 1.0, name: bad}
    with pytest.raises(ValueError, match=name):
        lfd.Limits(**kw)
    with pytest.raises(ValueError, match=name):
        model.reproduce(duration=1.0, **kw)
    with pytest.raises(ValueError, match=name):
        model.online(**kw)


@pytest.mark.parametrize("name", ["max_speed", "max_accel"])
def test_limits_of_a_wrong_type_name_the_argument(corridor, name):
    _, model = corridor
    with pytest.raises(TypeError, match=name):
        lfd.Limits(**{"max_speed": 1.0, "max_accel": 1.0, name: "fast"})
    with pytest.raises(TypeError, match=name):
        model.online(**{name: "fast"})
    nominal = np.c_[np.linspace(0, 0.2, 11), np.zeros(11)]
    reward = lfd.Reward(Q=[200, 200], R_inv={"marker": [475.8, 8576.3]})
    with pytest.raises(ValueError, match="both"):
        lfd.OnlinePlanner(nominal, reward, max_speed=1.0)


def test_cli_limits(corridor, tmp_path, capsys):
    from lfd import cli

    _, model = corridor
    path = tmp_path / "model.json"
    model.save(path)
    csv = tmp_path / "p.csv"
    lim = model.limits_for(1.0)
    vmax = f"{0.5 * lim.max_speed!r}"
    args = ["reproduce", str(path), "--duration", "1", "--max-speed", vmax, "-o", str(csv)]
    assert cli.main(args) == 0
    assert "stretched" in capsys.readouterr().err
    got = np.loadtxt(csv, delimiter=",", skiprows=1)
    v, _ = _fd_peaks(got[:, 1:3], got[:, 0])
    assert v <= 0.5 * lim.max_speed * (1 + 1e-9) and got[-1, 0] > 1.0
    args = ["simulate", str(path), "--obstacle", "marker:0.13,-0.08", "--velocity", "0,0.15", "--dt", "0.005"]
    assert cli.main([*args, "--max-speed", "0.3", "-o", str(csv)]) == 0
    assert "limits: max speed 0.3 m/s" in capsys.readouterr().out
    got = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert np.linalg.norm(np.diff(got[:, 1:], axis=0), axis=1).max() <= 0.3 * 0.005 + 1e-12
    for opt in ("--max-speed", "--max-accel"):
        assert cli.main([*args, opt, "0", "-o", str(csv)]) == 2
        assert opt in capsys.readouterr().err
    assert cli.main(["reproduce", str(path), "--max-accel", "1", "-o", str(csv)]) == 1
    assert "`max_accel` limits a timed reproduction: give `duration` too" in capsys.readouterr().err
