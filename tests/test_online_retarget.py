"""OnlinePlanner.retarget / set_goal / add_via (issue 24): a planner made by TaskModel.online takes
a new goal or via-point mid-motion, re-conditioned from the present state, and the command goes on
without a jump.

The scenario is the corridor (metres, a 0.26 m reach). "No jump": the command's steps
|x_{k+1} - x_k| over the five ticks around the switch are at most 1.05 times the usual step (the
largest, in that window, of the same run without the switch and of the re-conditioned nominal,
or of the new motion's next five steps; 5 % tolerance), and its change of step (the velocity's
jump) there is no larger than the largest change of step of the run without the switch.
"""

import numpy as np
import pytest

import lfd
import lfd.paper.scenarios as scenarios

NONE = np.empty((0, 2))
MARKER = np.array([[0.13, 0.008]])


@pytest.fixture(scope="module")
def corridor():
    sc = scenarios.corridor(seed=0, n_train=4, n_test=1)
    return sc, lfd.TaskModel(mpc=sc.mpc, max_iter=3).fit(sc.train)


def _run(op, obstacles, at=None, change=None):
    """Tick to the end; call ``change(op)`` once, before the tick at sample ``at``."""
    xs = [op.position]
    while not op.done:
        if change is not None and op.sample == at:
            change(op)
            change = None
        xs.append(op.step(obstacles))
    return np.array(xs)


def _steps(x):
    return np.linalg.norm(np.diff(x, axis=0), axis=1)


def _assert_no_jump(got, ref, nominal, k):
    """The step at the switch (sample k to k + 1) and the two either side of it against the usual
    steps there: the run without the switch, the new nominal, and the new motion's own steps
    after the window (with an obstacle's offset of ~17 mm the new motion is faster than its
    nominal: the frame turns with the new nominal's bend)."""
    w = slice(k - 2, k + 3)
    after = _steps(got)[k + 3 : k + 8].max()
    usual = max(_steps(ref)[w].max(), _steps(nominal)[w].max(), after)
    assert _steps(got)[w].max() <= 1.05 * usual
    # the change of step (velocity) at the switch: no larger than the run's own largest
    acc = np.linalg.norm(np.diff(got, 2, axis=0), axis=1)
    assert acc[k - 2 : k + 2].max() <= np.linalg.norm(np.diff(ref, 2, axis=0), axis=1).max()


@pytest.mark.parametrize("obstacles", [NONE, MARKER], ids=["free", "marker"])
@pytest.mark.parametrize("dt", [None, 0.002], ids=["T120", "T501"])
def test_new_goal_mid_motion(corridor, obstacles, dt):
    sc, model = corridor
    ref = _run(model.online(sc.start, sc.goal, dt=dt), obstacles)
    op = model.online(sc.start, sc.goal, dt=dt)
    k = int(0.4 * (op.n_samples - 1))
    goal = sc.goal + np.array([0.01, 0.015])
    got = _run(op, obstacles, k, lambda o: o.set_goal(goal))
    extent = np.ptp(ref, axis=0).max()
    assert np.linalg.norm(got[-1] - goal) <= 1e-3 * extent
    np.testing.assert_allclose(op.goal, goal, atol=1e-12)
    # the past is untouched and the command continues from it
    np.testing.assert_array_equal(got[: k + 1], ref[: k + 1])
    _assert_no_jump(got, ref, op.nominal, k)


@pytest.mark.parametrize("obstacles", [NONE, MARKER], ids=["free", "marker"])
def test_new_via_point_mid_motion(corridor, obstacles):
    sc, model = corridor
    ref = _run(model.online(sc.start, sc.goal), obstacles)
    op = model.online(sc.start, sc.goal)
    n = op.n_samples
    k, kv = int(0.4 * (n - 1)), int(0.75 * (n - 1))
    point = op.nominal[kv] + np.array([0.0, 0.01])
    got = _run(op, obstacles, k, lambda o: o.add_via(kv / (n - 1), point))
    # the re-conditioned nominal passes through the via-point at its time; without obstacles the
    # command is the nominal, with the marker it keeps the MPC's offset from it (the via-point
    # conditions the nominal, the obstacles still bend the command)
    assert np.linalg.norm(op.nominal[kv] - point) <= 1e-4
    if obstacles is NONE:
        assert np.linalg.norm(got[kv] - point) <= 1e-4
    assert np.linalg.norm(got[-1] - sc.goal) <= 1e-3 * np.ptp(ref, axis=0).max()
    _assert_no_jump(got, ref, op.nominal, k)


def test_goal_and_via_points_kept_dropped_and_reset(corridor):
    sc, model = corridor
    n_first = model.online(sc.start, sc.goal).nominal
    u = 1.0 / (n_first.shape[0] - 1)  # one sample in normalised time
    op = model.online(sc.start, sc.goal, via=[(35 * u, n_first[35] + [0.0, 0.004])])
    assert [t for t, _ in op.via] == [35 * u]
    first = op.nominal
    for _ in range(20):
        op.step(NONE)
    op.add_via(95 * u, first[95] + [0.0, -0.005])
    assert [t for t, _ in op.via] == [35 * u, 95 * u]
    for _ in range(30):
        op.step(NONE)
    # the first via-point has passed: dropped; the second is kept through a new goal
    goal = sc.goal + np.array([-0.01, 0.01])
    op.set_goal(goal)
    assert [t for t, _ in op.via] == [95 * u]
    got = _run(op, NONE)
    np.testing.assert_allclose(got[-1], goal, atol=1e-9)
    np.testing.assert_allclose(op.nominal[95], first[95] + [0.0, -0.005], atol=1e-9)
    # a via-point at the time of an earlier one replaces it
    op.reset()
    np.testing.assert_array_equal(op.nominal, first)
    op.add_via(35 * u, first[35] + [0.0, 0.002])
    assert len(op.via) == 1
    np.testing.assert_allclose(op.nominal[35], first[35] + [0.0, 0.002], atol=1e-9)


def test_bad_input_names_the_argument(corridor):
    sc, model = corridor
    op = model.online(sc.start, sc.goal)
    for _ in range(50):
        op.step(NONE)
    before = op.nominal
    now = 50 / (op.n_samples - 1)
    bad = [
        (ValueError, "goal", dict(goal=[0.1, 0.2, 0.3])),
        (ValueError, "goal", dict(goal=[np.nan, 0.0])),
        (TypeError, "goal", dict(goal="far")),
        (ValueError, r"via\[0\]", dict(via=[(now * 0.5, [0.1, 0.0])])),
        (ValueError, r"via\[0\]", dict(via=[(now, [0.1, 0.0])])),
        (ValueError, r"via\[1\]", dict(via=[(0.8, [0.2, 0.0]), (1.0, [0.2, 0.0])])),
        (ValueError, r"via\[1\]", dict(via=[(0.8, [0.2, 0.0]), (0.7, [0.2, 0.0])])),
        (ValueError, r"via\[0\] point", dict(via=[(0.8, [0.2, 0.0, 0.0])])),
        (ValueError, r"via\[0\] point", dict(via=[(0.8, [np.inf, 0.0])])),
        (ValueError, r"via\[0\] time", dict(via=[(np.nan, [0.2, 0.0])])),
        (TypeError, "via", dict(via=0.8)),
        (TypeError, r"via\[0\]", dict(via=[0.8])),
    ]
    for exc, name, kw in bad:
        with pytest.raises(exc, match=name):
            op.retarget(**kw)
        np.testing.assert_array_equal(op.nominal, before)
    with pytest.raises(ValueError, match="nominal"):
        op.set_nominal(before[:-1])
    with pytest.raises(ValueError, match="nominal"):
        op.set_nominal(np.full_like(before, np.nan))
    with pytest.raises(ValueError, match="nominal"):
        op.set_nominal(np.ones_like(before))  # repeated points: no tangent
    np.testing.assert_array_equal(op.nominal, before)
    # the motion done: nothing ahead to re-condition
    _run(op, NONE)
    with pytest.raises(ValueError, match="goal"):
        op.set_goal(sc.goal)
    with pytest.raises(ValueError, match=r"via\[0\]"):
        op.add_via(0.9, sc.goal)
    # a planner not made by TaskModel.online has no model to re-condition with
    plain = lfd.OnlinePlanner(before, model.reward_, dt=0.01)
    with pytest.raises(ValueError, match="TaskModel.online"):
        plain.set_goal(sc.goal)
    # its set_nominal works: the same path ahead changes nothing
    plain.set_nominal(before)
    np.testing.assert_array_equal(plain.nominal, before)
