"""The goal reached around obstacles (issue 23): the MPC's terminal cost brings every plan back to
the nominal's end, around random markers near 2-D and 3-D paths, near the goal and inside a
marker's learnt response included; the online planner's last ticks too. The misses are measured
against the goal itself, to 0.1% of the path's extent (the target; the docs' bound is about
1e-5 of it for these rewards). ``benches/goal_miss.py`` prints the same markers' misses."""

import pathlib
import sys

import numpy as np
import pytest

import lfd
from lfd.paper import scenarios

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benches"))
import goal_miss  # noqa: E402

#: The largest miss allowed, relative to the nominal path's extent.
TOL = 1e-3


@pytest.fixture(scope="module")
def models():
    return goal_miss.models()


@pytest.mark.parametrize("name", ["reach", "corridor"])
def test_plans_end_at_the_goal_around_random_markers(models, name):
    model = models[name]
    assert model.nominal_.shape[1] == (3 if name == "reach" else 2)
    # 100 markers within 1 cm of the whole path, 30 within 1 cm of its last 10%
    for n, seed, tail in ((100, 0, 1.0), (30, 1, 0.1)):
        r = goal_miss.misses(model, n, seed, tail)
        limit = TOL * r["extent"]
        assert r["extent"] > 0.25  # the hand-made reach and the corridor are both 26 cm long
        worst = int(np.argmax(r["miss"]))
        assert np.all(r["miss"] <= limit), (name, tail, r["miss"][worst], limit, r["term"][worst])
        # the goal lies inside some markers' learnt response (their term at the goal above 1/2)
        assert np.sum(r["term"] > 0.5) >= (10 if tail < 1.0 else 5), r["term"]


def test_the_hand_made_reach_detours_in_xy_around_its_markers():
    demos = goal_miss.reach_demos()
    assert len(demos) == 5
    for d in demos:
        assert d.points.shape == (100, 3) and len(d.obstacles) == 1
        (o,) = d.obstacles
        k = int(np.argmin(np.linalg.norm(d.points - o.position, axis=1)))
        assert 0.25 < k / 99 < 0.75
        # the detour is in the xy plane: the marker at the path's height
        assert abs(o.position[2] - d.points[k, 2]) < 3e-3
    assert np.ptp(demos[0].points, axis=0).max() == pytest.approx(0.26, abs=3e-3)


@pytest.mark.parametrize("dim", [2, 3])
def test_the_online_planners_last_ticks_end_at_the_goal(dim):
    # a marker next to the goal (inside its response) and one moving onto it, both predicted at
    # constant velocity; and the same through a predicted trajectory
    T, dt = 120, 0.01
    h = scenarios.time_profile(T)
    nominal = np.column_stack([0.26 * h, 0.06 * np.sin(0.5 * np.pi * h), 0.10 * h][:dim])
    reward = lfd.Reward(Q=[200.0] * dim, R_inv={"marker": [500.0, 700.0, 600.0][:dim]})
    goal, extent = nominal[-1], np.ptp(nominal, axis=0).max()
    side = np.zeros(dim)
    side[1] = 1.0
    still = goal + 0.004 * side - 0.003 * np.eye(dim)[0]
    assert np.exp(-np.sum(reward.R_inv["marker"] * (goal - still) ** 2)) > 0.5
    v = -0.03 * side / ((T - 1) * dt)
    start = goal + 0.033 * side
    for how in ("velocities", "trajectory"):
        op = lfd.OnlinePlanner(nominal, reward, lfd.MPC(), max_obstacles=2, dt=dt)
        path = [op.position]
        while not op.done:
            moving = start + v * (op.sample * dt)
            obs = np.ascontiguousarray([still, moving])
            vel = np.ascontiguousarray([np.zeros(dim), v])
            if how == "velocities":
                path.append(op.step(obs, vel))
            else:
                k = np.arange(1, 11)[:, None, None]
                traj = np.ascontiguousarray(obs[None] + k * dt * vel[None])
                path.append(op.step(obs, trajectory=traj))
        path = np.array(path)
        miss = np.linalg.norm(path[-1] - goal)
        assert miss <= TOL * extent, (how, miss)
        # the markers did push the actor off the nominal near the end
        assert np.linalg.norm(path[-25:] - nominal[-25:], axis=1).max() > 2e-3
