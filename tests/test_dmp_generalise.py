"""Rollouts that start as the demonstration does, reach their goal, and generalise (issue 9).

- ``start_velocity="learnt"``: at the demonstrated start and goal, the default DMP reproduces the
  corridor scenario's GMR nominal within 0.2 mm rms (seeds 0-2, every form); to a new start and
  goal the 2002 rollout is exactly the image ``y0' + D (y - y0)`` and the invariant one
  ``y0' + s R (y - y0)`` (2-D and 3-D, 1e-10 of the extent).
- the goal correction: the last sample is the goal to round-off, for every form, integrator (the
  fixed RK4 and a file's Euler) and output grid.
- The hybrid form (the task model's default) is the documented row-by-row blend of the 2002
  scaling and the similarity, and its rollout to a new start and goal is the exact image.
- Moving the start or goal by delta moves the invariant, hybrid and 2013 rollouts by about delta (rms),
  also when the demonstrated start and goal are level in a coordinate; the 2002 form's
  ``(g - y0)`` scaling explodes there (its documented caveat).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import lfd

FORMS = ("2002", "2013", "plain", "invariant", "hybrid")



def fixed(n_basis=100, **fields):
    """An unfitted DMP whose fixed core fields (not settings: integrator, reach_goal, rest_at_end,
    start_compensation, ...) are set as a model file may record them."""
    kw = {k: fields.pop(k) for k in ("formulation", "regression", "ridge") if k in fields}
    params = {**json.loads(lfd._core.DmpParams(n_basis=n_basis, **kw).to_json()), **fields}
    return lfd.DMP._from_params(params)

def rms(a, b):
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def corridor_nominal(seed):
    sc = lfd.paper.scenarios.corridor(seed=seed)
    nom = lfd.nominal_path(sc.train, n_components=4, exclude_radius=0.03)
    t = np.asarray(nom.times)
    return np.asarray(nom.mean), float(t[1] - t[0])


def curve(dim=2, n=300, level=False):
    """A smooth path that starts and ends moving; ``level``: start and goal level in y."""
    t = np.linspace(0.0, 1.0, n)
    x = t + 0.2 * np.sin(2 * np.pi * t)
    y = 0.3 * np.sin(np.pi * t) + (0.0 if level else 0.4 * t)
    cols = [x, y] if dim == 2 else [x, y, 0.2 * np.sin(3 * np.pi * t) + 0.1 * t]
    return np.column_stack(cols), float(t[1])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_learnt_start_velocity_reproduces_the_corridor_nominal(seed):
    y, dt = corridor_nominal(seed)
    for form in FORMS:
        m = lfd.DMP(formulation=form).fit(y, dt)
        np.testing.assert_array_equal(m.transformed_start_velocity(), m.start_velocity_)
        out = m.rollout(start_velocity="learnt")[0]
        assert rms(out, y) < 2e-4, (form, rms(out, y))  # metres: 0.2 mm
        # From rest it catches up at the start of the movement (the start compensation);
        # without the compensation it lags the nominal, which starts at ~0.17 m/s.
        assert rms(m.rollout()[0], y) < 2e-4, (form, rms(m.rollout()[0], y))
        lag = fixed(formulation=form, start_compensation=False).fit(y, dt).rollout()[0]
        assert rms(lag, y) > 5 * rms(out, y)


def test_every_form_reaches_the_requested_goal():
    pos, dt = curve()
    extent = np.ptp(pos, axis=0).max()
    start, goal = pos[0] + [0.05, -0.1], pos[-1] + [0.2, 0.1]
    for form in FORMS:
        for integrator in ("rk4", "euler"):
            m = fixed(50, formulation=form, integrator=integrator).fit(pos, dt)
            for kw in (dict(), dict(start=start, goal=goal), dict(start=start, goal=goal, n_steps=7),
                       dict(goal=goal, duration=2.5, start_velocity="learnt")):  # fmt: skip
                y, yd, _ = m.rollout(**kw)
                g = kw.get("goal", pos[-1])
                assert np.abs(y[-1] - g).max() < 1e-12 * extent + 1e-15, (form, integrator, kw)
            # A grid that does not hold tau (t_end = 2 tau, 50 samples): the end error at tau
            # comes from a probe rollout; it ends where a rollout on a grid holding tau does.
            # (This path arrives moving: past tau it overshoots and settles back.)
            coarse = m.rollout(goal=goal, t_end=2 * m.duration_, n_steps=50)[0]
            fine = m.rollout(goal=goal, t_end=2 * m.duration_, n_steps=599)[0]
            tol = 1e-5 if integrator == "rk4" else 1e-3  # euler: first order in the step
            assert np.abs(coarse[-1] - fine[-1]).max() < tol * extent, (form, integrator)
            late = m.rollout(goal=goal, t_end=3 * m.duration_)[0]
            assert np.abs(late[-1] - goal).max() < 1e-5 * extent
    # Without it the plain DMP stops short of its goal (the 1.37 mm).
    m = fixed(50, reach_goal=False, rest_at_end=True, regression="lwr", ridge=0.0).fit(pos, dt)
    assert np.abs(m.rollout()[0][-1] - pos[-1]).max() > 1e-3 * extent


def test_goal_correction_is_the_documented_blend():
    """y = y_raw + sigma(t) e with e = g - y_raw(tau) (y_raw: the rollout without the correction,
    whose forcing is also switched off past tau), sigma the quintic over the second half."""
    pos, dt = curve()
    goal = pos[-1] + [0.1, -0.05]
    m = lfd.DMP(40).fit(pos, dt)
    raw = fixed(40, reach_goal=False).fit(pos, dt)
    # (started with the learnt velocity: no start compensation, whose gains depend on reach_goal)
    t, y, yd, ydd = m.rollout(goal=goal, return_times=True, start_velocity="learnt")
    _, y0, yd0, ydd0 = raw.rollout(goal=goal, return_times=True, start_velocity="learnt")
    e = goal - y0[-1]
    w = np.clip((t / t[-1] - 0.5) / 0.5, 0.0, 1.0)
    sig = w**3 * (10 - 15 * w + 6 * w**2)
    np.testing.assert_allclose(y, y0 + sig[:, None] * e, rtol=0, atol=1e-13)
    assert np.array_equal(y[: len(y) // 2], y0[: len(y) // 2])  # the first half is untouched


def test_2002_rollout_is_the_image_of_the_learnt_one():
    pos, dt = curve()
    extent = np.ptp(pos, axis=0).max()
    m = lfd.DMP(60, formulation="2002").fit(pos, dt)
    y, yd, _ = m.rollout(start_velocity="learnt")
    for start, goal in ((pos[0] + [0.3, -0.2], pos[-1] + [-0.4, 0.5]), (pos[0], pos[-1] + [1.0, -2.0])):
        d = (goal - start) / (pos[-1] - pos[0])
        v = m.transformed_start_velocity(start, goal)
        np.testing.assert_allclose(v, d * m.start_velocity_, rtol=1e-14)
        y2, yd2, _ = m.rollout(start, goal, start_velocity="learnt")
        np.testing.assert_allclose(y2, start + d * (y - pos[0]), rtol=0, atol=1e-10 * extent)
        np.testing.assert_allclose(yd2, d * yd, rtol=0, atol=1e-10 * np.abs(d * yd).max())


def rodrigues(u, w):
    """The minimal rotation taking the direction of u to that of w (axis u x w), times |w| / |u|."""
    a, b = u / np.linalg.norm(u), w / np.linalg.norm(w)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(a @ b)
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.linalg.norm(w) / np.linalg.norm(u) * (np.eye(3) + s * K + (1 - c) * K @ K)


@pytest.mark.parametrize("dim", [2, 3])
def test_invariant_form_is_rotation_and_scale_equivariant(dim):
    pos, dt = curve(dim)
    extent = np.ptp(pos, axis=0).max()
    u = pos[-1] - pos[0]
    m = lfd.DMP(60, formulation="invariant").fit(pos, dt)
    y, yd, ydd = m.rollout(start_velocity="learnt")
    rng = np.random.default_rng(dim)
    for _ in range(3):
        start = pos[0] + rng.normal(0, 0.5, dim)
        if dim == 2:
            ang, scale = rng.uniform(-math.pi, math.pi), rng.uniform(0.3, 3.0)
            A = scale * np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
            goal = start + A @ u
        else:
            goal = start + rng.normal(0, 1.0, 3)
            A = rodrigues(u, goal - start)
        np.testing.assert_allclose(A @ u, goal - start, atol=1e-12)
        v = m.transformed_start_velocity(start, goal)
        np.testing.assert_allclose(v, A @ m.start_velocity_, atol=1e-12)
        y2, yd2, ydd2 = m.rollout(start, goal, start_velocity="learnt")
        np.testing.assert_allclose(y2, start + (y - pos[0]) @ A.T, rtol=0, atol=1e-10 * extent)
        np.testing.assert_allclose(yd2, yd @ A.T, rtol=0, atol=1e-10 * np.abs(yd).max())
        np.testing.assert_allclose(ydd2, ydd @ A.T, rtol=0, atol=1e-9 * np.abs(ydd).max())
    # Opposite direction (a half turn) and a batch give the same images.
    goal = pos[0] - u
    y2 = m.rollout(pos[0], goal, start_velocity="learnt")[0]
    np.testing.assert_allclose(np.linalg.norm(y2 - pos[0], axis=1), np.linalg.norm(y - pos[0], axis=1),
                               atol=1e-10 * extent)  # fmt: skip
    Y = m.rollout_batch(np.stack([pos[0], pos[0]]), np.stack([pos[-1], goal]), start_velocity="learnt")[0]
    np.testing.assert_array_equal(Y[1], y2)
    np.testing.assert_array_equal(Y[0], y)


def similarity2(u, w):
    """The 2-D rotation and scale taking u to w."""
    ang = math.atan2(w[1], w[0]) - math.atan2(u[1], u[0])
    s = np.linalg.norm(w) / np.linalg.norm(u)
    return s * np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])


@pytest.mark.parametrize("slope", [0.0, 0.12, 0.4])
def test_hybrid_form_is_the_documented_map(slope):
    """Row d of A: w_d D_d e_d + (1 - w_d) (s R)_d, w_d the smoothstep of |g - y0|_d / range_d
    between 1/4 and 1/2; a rollout to a new start and goal is y0' + A (y - y0)."""
    pos, dt = curve()
    pos[:, 1] = 0.3 * np.sin(np.pi * np.linspace(0, 1, len(pos))) + slope * np.linspace(0, 1, len(pos))
    extent = np.ptp(pos, axis=0).max()
    u = pos[-1] - pos[0]
    rho = np.abs(u) / np.ptp(pos, axis=0)
    x = np.clip((rho - 0.25) / 0.25, 0, 1)
    w = x * x * (3 - 2 * x)
    # x spans its range; y: level (weight 0), a blend (rho = 0.33: weight 0.25) or spanned
    assert w[0] == 1.0 and {0.0: w[1] == 0, 0.12: 0 < w[1] < 1, 0.4: w[1] == 1}[slope]
    m = lfd.DMP(60, formulation="hybrid").fit(pos, dt)
    y, yd, _ = m.rollout(start_velocity="learnt")
    for start, goal in ((pos[0] + [0.3, -0.2], pos[-1] + [-0.4, 0.5]), (pos[0], pos[-1] + [0.2, -0.1])):
        v = goal - start
        A = (1 - w)[:, None] * similarity2(u, v) + np.diag(w * v / np.where(u == 0, 1, u))
        np.testing.assert_allclose(A @ u, v, atol=1e-12)
        v0 = m.transformed_start_velocity(start, goal)
        np.testing.assert_allclose(v0, A @ m.start_velocity_, atol=1e-12)
        y2, yd2, _ = m.rollout(start, goal, start_velocity="learnt")
        np.testing.assert_allclose(y2, start + (y - pos[0]) @ A.T, rtol=0, atol=1e-10 * extent)
    # the 2002 and invariant forms are its two ends
    if slope == 0.4:
        m2 = lfd.DMP(60, formulation="2002").fit(pos, dt)
        y1 = m.rollout(start, goal, start_velocity="learnt")[0]
        y2002 = m2.rollout(start, goal, start_velocity="learnt")[0]
        np.testing.assert_allclose(y1, y2002, atol=1e-3 * extent)


def delta_ratio(m, y, start, goal, delta, which, axis):
    s, g = start.copy(), goal.copy()
    (s if which == "start" else g)[axis] += delta
    return rms(m.rollout(s, g, start_velocity="learnt")[0], y) / delta


def test_moving_start_or_goal_by_delta_moves_the_path_by_about_delta():
    """Corridor nominal: start and goal level in y (|g_y - y0_y| ~ 1e-3 of the extent)."""
    y0, dt = corridor_nominal(0)
    start, goal = y0[0], y0[-1]
    assert abs(goal[1] - start[1]) < 5e-3 * np.ptp(y0[:, 0])
    for form in ("invariant", "2013", "hybrid"):
        m = lfd.DMP(formulation=form).fit(y0, dt)
        y = m.rollout(start_velocity="learnt")[0]
        for delta in (1e-3, 5e-3, 2e-2):
            for which in ("start", "goal"):
                for axis in (0, 1):
                    r = delta_ratio(m, y, start, goal, delta, which, axis)
                    assert 0.2 < r < 1.5, (form, delta, which, axis, r)
    # The 2002 form divides by g_y - y0_y (0.9 mm here): a 1 mm move of the goal in y scales the
    # path's y excursion (5 mm) by 2.1, a displacement five times the move.
    m = lfd.DMP(formulation="2002").fit(y0, dt)
    y = m.rollout(start_velocity="learnt")[0]
    assert delta_ratio(m, y, start, goal, 1e-3, "goal", 1) > 3


def test_level_start_and_goal_do_not_explode():
    pos, dt = curve(level=True)  # g_y == y0_y up to round-off: degenerate in 2002, not in invariant
    extent = np.ptp(pos, axis=0).max()
    for form in ("invariant", "2013", "2002", "hybrid"):
        m = lfd.DMP(50, formulation=form).fit(pos, dt)
        y = m.rollout(start_velocity="learnt")[0]
        assert rms(y, pos) < 1e-3 * extent
        for shift in ([0.0, 0.05], [0.05, 0.0], [0.03, -0.04]):
            y2 = m.rollout(goal=pos[-1] + shift, start_velocity="learnt")[0]
            assert np.abs(y2 - y).max() < 2 * np.linalg.norm(shift), form
            assert np.abs(y2[-1] - (pos[-1] + shift)).max() < 1e-12


def test_start_velocity_argument_and_old_files():
    pos, dt = curve()
    m = lfd.DMP(20).fit(pos, dt)
    with pytest.raises(ValueError, match="`start_velocity`"):
        m.rollout(start_velocity="demo")
    with pytest.raises(ValueError, match="`start`"):
        m.transformed_start_velocity(start=[1.0])
    with pytest.raises(TypeError, match="reach_goal"):
        lfd.DMP(reach_goal=True)  # not a setting (issue 25)
    # A version-1 dict from before reach_goal / rest_at_end loads, with the values such files
    # were fitted with (final velocity zeroed) and the goal correction on.
    old = fixed(20, regression="lwr", ridge=0.0, rest_at_end=True).fit(pos, dt).to_dict()
    for k in ("reach_goal", "rest_at_end"):
        del old["params"][k]
        del old["model"]["params"][k]
    back = lfd.DMP.from_dict(old)
    full = back.to_dict()["params"]
    assert full["reach_goal"] and full["rest_at_end"]
    assert np.abs(back.rollout()[0][-1] - pos[-1]).max() < 1e-12
