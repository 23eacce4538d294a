"""lfd.DMP: the API, generalisation properties (must-show 3) and bad input (must-show 4)."""

from __future__ import annotations

import itertools
import json
import math
import pickle

import numpy as np
import pytest

import lfd
from conftest import lasa_demos


@pytest.fixture(scope="module")
def demo():
    pos, _, dt = lasa_demos("Sshape")[0]
    return pos, dt


def fitted(demo, **kw):
    pos, dt = demo
    return lfd.DMP(**kw).fit(pos, dt)


def fixed(n_basis=100, **fields):
    """An unfitted DMP whose fixed core fields (overlap, widths, integrator, substeps, reach_goal,
    rest_at_end, start_compensation) are set as a model file may record them."""
    params = {**json.loads(lfd._core.DmpParams(n_basis=n_basis).to_json()), **fields}
    return lfd.DMP._from_params(params)


def loop_path(n=400):
    """A 2-D path whose y coordinate returns to its start (g == y0 in dimension 1)."""
    t = np.linspace(0.0, 1.0, n)
    smooth = t * t * (3 - 2 * t)
    return np.column_stack([2.0 * smooth, np.sin(np.pi * smooth) ** 2]), t[1]


# ---- API ---------------------------------------------------------------------------------------


def test_fit_exposes_weights_and_parameters(demo):
    pos, dt = demo
    m = fixed(40, formulation="2002", overlap=0.6).fit(pos, dt)
    assert m.weights_.shape == (2, 40) and np.all(np.isfinite(m.weights_))
    assert m.centers_.shape == (40,) and m.centers_[0] == 1.0
    assert math.isclose(m.centers_[-1], 0.01, rel_tol=1e-12)
    np.testing.assert_allclose(np.exp(-m.widths_[:-1] * np.diff(m.centers_) ** 2), 0.6, rtol=1e-12)
    np.testing.assert_array_equal(m.start_, pos[0])
    np.testing.assert_array_equal(m.goal_, pos[-1])
    assert (m.n_samples_, m.n_dims_, m.dt_) == (1000, 2, dt)
    assert math.isclose(m.duration_, 999 * dt, rel_tol=1e-15)
    assert (m.n_basis, m.formulation, m.alpha_z, m.beta_z) == (40, "2002", 25.0, 6.25)
    assert m.to_dict()["params"]["overlap"] == 0.6
    y, yd, ydd = m.rollout()
    assert y.shape == yd.shape == ydd.shape == (1000, 2)
    t, *_ = m.rollout(return_times=True)
    np.testing.assert_allclose(t, np.arange(1000) * dt, rtol=1e-12, atol=1e-15)


def test_one_dimensional_path_and_given_derivatives():
    t = np.linspace(0, 1, 300)
    y = t**3 * (10 - 15 * t + 6 * t**2)  # minimum-jerk 0 -> 1: exact derivatives known
    yd = 30 * t**2 * (1 - t) ** 2
    ydd = 60 * t * (1 - t) * (1 - 2 * t)
    m = lfd.DMP(60, regression="ls").fit(y, t[1], velocities=yd, accelerations=ydd)
    assert m.n_dims_ == 1
    out, vel, acc = m.rollout()
    assert out.shape == (300, 1)
    assert np.abs(out[:, 0] - y).max() < 1e-4
    assert np.abs(vel[:, 0] - yd).max() < 1e-3


def compensation_forcing(m, t, tau, start, goal, v=0.0):
    """The documented start compensation h_c = (tau_d v_ref - tau v) sum_i k_i phi_i(t / tau), the
    six Gaussian kicks phi_i(u) = exp(-(u - i sigma)^2 / (2 sigma^2)), sigma = max(0.01, 2 / (n - 1)),
    v_ref the learnt start velocity carried to (start, goal), tau_d the demonstrated duration."""
    sigma = max(0.01, 2.0 / (m.n_samples_ - 1))
    d = (t[:, None] / tau - sigma * np.arange(6)[None, :]) / sigma
    c = np.where(np.abs(d) <= 8.0, np.exp(-0.5 * d**2), 0.0) @ m.compensation_gains_
    return np.outer(c, m.duration_ * m.transformed_start_velocity(start, goal) - tau * v)


def test_the_transformation_system_holds_at_every_sample(demo):
    """ydd = (alpha_z (beta_z (g - y) - tau yd) + h(s) + h_c(s)) / tau^2 with the documented h per
    form and the start compensation h_c (a rollout from rest; zero in a file fitted without it)."""
    pos, dt = demo
    start, goal, tau = pos[0] + [2.0, -1.0], pos[-1] + [5.0, 3.0], 1.7
    u, w = pos[-1] - pos[0], goal - start
    ang = math.atan2(w[1], w[0]) - math.atan2(u[1], u[0])
    rot = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
    sim = np.linalg.norm(w) / np.linalg.norm(u) * rot
    for form, comp in itertools.product(("2013", "2002", "plain", "invariant"), (True, False)):
        m = fixed(30, formulation=form, reach_goal=False, start_compensation=comp).fit(pos, dt)
        assert len(m.compensation_gains_) == (6 if comp else 0)
        t, y, yd, ydd = m.rollout(start, goal, duration=tau, return_times=True)
        s = m.phase(t, duration=tau)
        f = m.forcing(s)
        h = {
            "2013": f - 25.0 * 6.25 * (goal - start) * s[:, None],
            "2002": f * (goal - start),
            "plain": f,
            "invariant": f @ sim.T,
        }[form]
        if comp:
            without = (25.0 * (6.25 * (goal - y) - tau * yd) + h) / tau**2
            h = h + compensation_forcing(m, t, tau, start, goal)
        expect = (25.0 * (6.25 * (goal - y) - tau * yd) + h) / tau**2
        if comp:  # the compensation is far above the tolerance below
            assert np.abs(ydd - without).max() > 1e-3 * np.abs(expect).max()
        np.testing.assert_allclose(ydd, expect, rtol=1e-9, atol=1e-9 * np.abs(expect).max())


def test_batch_equals_single_rollouts_and_thread_counts_agree(demo):
    rng = np.random.default_rng(3)
    starts = demo[0][0] + rng.normal(0, 5, size=(37, 2))
    goals = demo[0][-1] + rng.normal(0, 5, size=(37, 2))
    outs = []
    for n_threads in (1, 2):
        m = fitted(demo, n_basis=50, n_threads=n_threads)
        outs.append(m.rollout_batch(starts, goals, duration=2.0, n_steps=300))
    for a, b in zip(*outs):
        np.testing.assert_array_equal(a, b)
    y, yd, ydd = outs[0]
    assert y.shape == (37, 300, 2)
    for i in (0, 17, 36):
        single = m.rollout(starts[i], goals[i], duration=2.0, n_steps=300)
        for a, b in zip(single, (y[i], yd[i], ydd[i])):
            np.testing.assert_array_equal(a, b)


def test_euler_with_substeps_converges_to_rk4(demo):
    ref = fitted(demo, n_basis=50).rollout()[0]
    errs = [np.abs(fixed(50, integrator="euler", substeps=k).fit(*demo).rollout()[0] - ref).max()
            for k in (1, 4, 16)]  # fmt: skip
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 0.25 * errs[0] and errs[2] < 0.05  # mm: first order in the step


def test_pickle_and_dict_round_trip(demo):
    m = fixed(25, formulation="2002", widths=[900.0] * 25, ridge=1e-3).fit(*demo)
    y = m.rollout(goal=[1.0, 2.0])[0]
    for other in (pickle.loads(pickle.dumps(m)), lfd.DMP.from_dict(json.loads(json.dumps(m.to_dict())))):
        assert other.to_dict()["params"] == m.to_dict()["params"]
        np.testing.assert_array_equal(other.weights_, m.weights_)
        np.testing.assert_array_equal(other.rollout(goal=[1.0, 2.0])[0], y)
    d = m.to_dict()
    assert (d["format"], d["version"]) == ("lfd.DMP", 1)
    assert np.array_equal(np.array(d["model"]["weights"]), m.weights_)
    unfitted = lfd.DMP.from_dict(lfd.DMP(7).to_dict())
    assert not unfitted.is_fitted and unfitted.n_basis == 7


def test_from_dict_rejects_malformed_input(demo):
    d = fitted(demo, n_basis=12).to_dict()
    with pytest.raises(ValueError, match="format"):
        lfd.DMP.from_dict({**d, "format": "other"})
    with pytest.raises(ValueError, match="version"):
        lfd.DMP.from_dict({**d, "version": 99})
    with pytest.raises(ValueError, match="other parameters"):
        lfd.DMP.from_dict({**d, "params": {**d["params"], "alpha_z": 30.0}})
    # a file fitted with the removed rollout-matched regression fails, naming the value
    with pytest.raises(ValueError, match="unknown variant `rollout`"):
        lfd.DMP.from_dict({**d, "params": {**d["params"], "regression": "rollout"}})
    bad = json.loads(json.dumps(d))
    bad["model"]["weights"][0] = bad["model"]["weights"][0][:-1]
    with pytest.raises(ValueError, match="weights"):
        lfd.DMP.from_dict(bad)


# ---- generalisation (must-show 3) --------------------------------------------------------------


@pytest.mark.parametrize("form", ["2013", "2002", "plain"])
def test_translation_equivariance(demo, form):
    m = fitted(demo, n_basis=50, formulation=form)
    shift = np.array([12.5, -7.25])
    start, goal = demo[0][0] + [1.0, 2.0], demo[0][-1] + [-3.0, 4.0]
    y, yd, ydd = m.rollout(start, goal)
    y2, yd2, ydd2 = m.rollout(start + shift, goal + shift)
    np.testing.assert_allclose(y2, y + shift, rtol=0, atol=1e-10)
    np.testing.assert_allclose(yd2, yd, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ydd2, ydd, rtol=0, atol=1e-7)


def test_temporal_scaling_gives_the_same_path_at_another_speed(demo):
    m = fitted(demo, n_basis=50)
    tau = m.duration_
    y, yd, ydd = m.rollout()
    for k in (0.5, 3.0):
        ys, yds, ydds = m.rollout(duration=k * tau)  # same number of samples
        np.testing.assert_allclose(ys, y, rtol=0, atol=1e-9)
        np.testing.assert_allclose(yds * k, yd, rtol=0, atol=1e-8)
        np.testing.assert_allclose(ydds * k * k, ydd, rtol=0, atol=1e-6)
    # Twice as slow at the demo's sample spacing: twice the samples, every other one on the path.
    slow = m.rollout(duration=2 * tau, n_steps=1999)[0]
    assert np.abs(slow[::2] - y).max() < 1e-4 * np.ptp(y, axis=0).max()


def test_2002_scales_the_forcing_term_by_goal_minus_start(demo):
    """With f = F(s) (g - y0) the system is linear in (y - y0): a new start and goal map the path
    by y' = y0' + D (y - y0) with D = diag((g' - y0') / (g - y0))."""
    m = fitted(demo, n_basis=50, formulation="2002")
    y0, g = m.start_, m.goal_
    y, yd, _ = m.rollout()
    start, goal = np.array([3.0, -4.0]), np.array([-20.0, 10.0])
    D = (goal - start) / (g - y0)
    y2, yd2, _ = m.rollout(start, goal)
    np.testing.assert_allclose(y2, start + (y - y0) * D, rtol=0, atol=1e-9 * np.abs(y2).max())
    np.testing.assert_allclose(yd2, yd * D, rtol=0, atol=1e-9 * np.abs(yd2).max())
    # The 2013 form does not scale the shape that way (so the check above is not vacuous).
    m13 = fitted(demo, n_basis=50, formulation="2013")
    y13 = m13.rollout(start, goal)[0]
    assert np.abs(y13 - (start + (m13.rollout()[0] - y0) * D)).max() > 1.0


def test_2002_with_goal_equal_to_start_in_a_dimension():
    """Documented behaviour: a demo dimension with g == y0 is degenerate, its forcing unscaled
    (exactly the 'plain' form in that dimension); a new goal equal to the new start in a regular
    dimension zeroes the forcing there. Nothing blows up."""
    path, dt = loop_path()
    m = lfd.DMP(60, formulation="2002").fit(path, dt)
    plain = lfd.DMP(60, formulation="plain").fit(path, dt)
    np.testing.assert_array_equal(m.degenerate_, [False, True])
    np.testing.assert_allclose(m.weights_[1], plain.weights_[1], rtol=1e-12)
    assert np.all(np.isfinite(m.weights_))
    y = m.rollout()[0]
    assert np.sqrt(np.mean(np.sum((y - path) ** 2, 1))) < 0.005 * 2.0  # reproduces the loop (extent 2)
    start, goal = np.array([1.0, 2.0]), np.array([4.0, 2.5])  # moves the degenerate dim's goal
    y2 = m.rollout(start, goal)[0]
    y_plain = plain.rollout(start, goal)[0]
    np.testing.assert_allclose(y2[:, 1], y_plain[:, 1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(y2[:, 0], start[0] + (y[:, 0] - path[0, 0]) * 3.0 / 2.0, atol=1e-9)
    # New goal == new start in the regular dimension: zero forcing, the coordinate stays put.
    y3 = m.rollout([1.0, 2.0], [1.0, 2.5])[0]
    np.testing.assert_allclose(y3[:, 0], 1.0, rtol=0, atol=1e-12)
    settled = m.rollout(start, goal, t_end=4 * m.duration_)[0][-1]
    np.testing.assert_allclose(settled, goal, atol=1e-4)


def test_2013_is_well_behaved_when_the_goal_meets_the_start(demo):
    """The 2013 form keeps the demonstrated shape when g' -> y0' (no division, no blow-up)."""
    m = fitted(demo, n_basis=50)
    extent = np.ptp(demo[0], axis=0).max()
    start = demo[0][0]
    for eps in (1e-3, 0.0):
        y = m.rollout(start, start + eps)[0]
        assert np.all(np.isfinite(y)) and np.ptp(y, axis=0).max() < 2 * extent


# ---- bad input (must-show 4): ValueError naming the argument -----------------------------------


def test_nan_in_path(demo):
    p = demo[0].copy()
    p[10, 1] = np.nan
    with pytest.raises(ValueError, match="`path`"):
        lfd.DMP().fit(p, demo[1])


def test_inf_in_path(demo):
    p = demo[0].copy()
    p[0, 0] = np.inf
    with pytest.raises(ValueError, match="`path`"):
        lfd.DMP().fit(p, demo[1])


@pytest.mark.parametrize("n", [0, 1])
def test_fewer_than_two_samples(n):
    with pytest.raises(ValueError, match="`path`.*at least 2 samples"):
        lfd.DMP().fit(np.zeros((n, 2)), 0.01)


@pytest.mark.parametrize("dt", [0.0, -0.01, np.nan, np.inf])
def test_non_positive_dt(demo, dt):
    with pytest.raises(ValueError, match="`dt`"):
        lfd.DMP().fit(demo[0], dt)


@pytest.mark.parametrize("n_basis", [0, -3])
def test_n_basis_below_one(n_basis, demo):
    with pytest.raises(ValueError, match="`n_basis`"):
        lfd.DMP(n_basis=n_basis).fit(*demo)


def test_start_of_wrong_dimension(demo):
    with pytest.raises(ValueError, match="`start`"):
        fitted(demo, n_basis=10).rollout(start=[1.0, 2.0, 3.0])


def test_goal_of_wrong_dimension(demo):
    with pytest.raises(ValueError, match="`goal`"):
        fitted(demo, n_basis=10).rollout(goal=[1.0])


@pytest.mark.parametrize("duration", [0.0, -1.0, np.nan])
def test_non_positive_duration(demo, duration):
    with pytest.raises(ValueError, match="`duration`"):
        fitted(demo, n_basis=10).rollout(duration=duration)


def test_other_rollout_arguments(demo):
    m = fitted(demo, n_basis=10)
    with pytest.raises(ValueError, match="`n_steps`"):
        m.rollout(n_steps=1)
    with pytest.raises(ValueError, match="`t_end`"):
        m.rollout(t_end=-2.0)
    with pytest.raises(ValueError, match="`start_velocity`"):
        m.rollout(start_velocity=[1.0])
    with pytest.raises(ValueError, match="`goal`"):
        m.rollout(goal=[np.nan, 0.0])
    with pytest.raises(ValueError, match="`goals`"):
        m.rollout_batch(np.zeros((4, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="`starts`"):
        m.rollout_batch(np.zeros((4, 3)), np.zeros((4, 3)))
    with pytest.raises(TypeError, match="`n_steps`"):
        m.rollout(n_steps=10.5)


def test_bad_parameters_and_derivatives(demo):
    for kw, name in [
        (dict(formulation="1999"), "formulation"), (dict(regression="svm"), "regression"),
        (dict(regression="rollout"), "regression"),
        (dict(alpha_z=0.0), "alpha_z"), (dict(beta_z=-1.0), "beta_z"), (dict(alpha_s=np.inf), "alpha_s"),
        (dict(ridge=-1.0), "ridge"), (dict(n_threads=0), "n_threads"),
    ]:  # fmt: skip
        with pytest.raises(ValueError, match=f"`{name}`"):
            lfd.DMP(**kw).fit(*demo)
    with pytest.raises(TypeError, match="`n_basis`"):
        lfd.DMP(n_basis=2.5).fit(*demo)
    with pytest.raises(ValueError, match="`velocities`"):
        lfd.DMP(10).fit(demo[0], demo[1], velocities=np.zeros((5, 2)))


def test_coarse_output_steps_are_refined(demo):
    """rk4 / euler take enough sub-steps for h <= tau / 50 (default gains): a 3-sample rollout
    ends where the 1000-sample one does. rk4-mp keeps one step, and far too coarse a step
    diverges: lfd.ConvergenceError, never inf/NaN."""
    m = fitted(demo, n_basis=10)
    fine = m.rollout(n_steps=1001, t_end=2 * m.duration_)[0]
    coarse = m.rollout(n_steps=3, t_end=2 * m.duration_)[0]
    # 1e-5 of the path's units (extent ~1): past tau the forcing is switched off within ~tau / 6,
    # which the coarse grid's sub-steps (h = tau / 50) resolve to a few 1e-6.
    np.testing.assert_allclose(coarse[-1], fine[-1], rtol=0, atol=1e-5)
    mp = lfd.DMP.movement_primitives_compatible(10).fit(*demo)
    with pytest.raises(lfd.ConvergenceError):
        mp.rollout(n_steps=200, t_end=1e5)


def test_not_fitted():
    with pytest.raises(RuntimeError, match="not fitted"):
        lfd.DMP().rollout()
