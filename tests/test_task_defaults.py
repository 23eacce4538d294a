"""The task model's defaults end to end (issue 9, Deliver 1 and 2): the DMP carries the nominal
with its learnt start velocity, so at the demonstrated start and goal it returns the GMR nominal;
and every DMP form reaches the requested goal."""

import json

import numpy as np
import pytest

import lfd
from lfd.paper import scenarios

SCENARIOS = {"corridor": scenarios.corridor, "sweep": scenarios.sweep, "reach3d": scenarios.reach3d}


def _fit(sc, **kw):
    # With no obstacles the MPC's optimum is the nominal whatever the reward, so a short IOC
    # (max_iter=2) checks the same thing as a full fit, in a fraction of the time.
    return lfd.TaskModel(mpc=sc.mpc, exclude_radius=0.03, max_iter=2, seed=0, **kw).fit(list(sc.train))


def _rule_only(model):
    """The model without its conditioning (as a file written before it reads): its nominal_for is
    the DMP rule alone, which the tests of the start rule below check."""
    data = json.loads(model.to_json())
    data.pop("conditioning")
    return lfd.TaskModel.from_json(json.dumps(data))


def _rms(a, b):
    return float(np.sqrt(np.mean(np.sum((np.asarray(a) - np.asarray(b)) ** 2, axis=1))))


def test_default_dmp_is_the_hybrid_form():
    assert lfd.TaskModel().dmp is None  # stored as given (scikit-learn's contract); fit uses:
    assert _fit(SCENARIOS["corridor"](0)).dmp_.formulation == "hybrid"


@pytest.mark.parametrize("name", sorted(SCENARIOS))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reproduce_at_the_demonstrated_start_and_goal_is_the_gmr_nominal(name, seed):
    sc = SCENARIOS[name](seed)
    model = _fit(sc)
    nominal = model.nominal_
    # a start and a goal 1e-9 m off the nominal's: past nominal_for's 1e-12 shortcut, so the DMP
    # carries the nominal (with its learnt start velocity) to the goal, the start's offset is a
    # perturbation (test_start_within_the_demos_spread_is_a_perturbation), and the MPC plans on
    # the carried path
    start, goal = model.start_ + 1e-9, model.goal_ + 1e-9
    path = model.reproduce(start=start, goal=goal)
    assert path.shape == nominal.shape
    assert _rms(path, nominal) < 2e-4  # issue 9: within 0.2 mm rms
    carried = model.nominal_for(start, goal)
    assert _rms(carried, nominal) < 2e-4
    # from rest without the start compensation (the old behaviour) the carried path is measurably
    # worse, so the check above is the learnt start velocity's doing, not a tolerance too loose to
    # fail; from rest with it (the DMP's default) it is as close
    kw = dict(start=start, goal=goal, duration=1.0, n_steps=len(nominal))
    rest, _, _ = model.dmp_.rollout(**kw)
    assert _rms(rest, nominal) < 2e-4
    fitted = {k: v for k, v in model.dmp_.to_dict()["params"].items() if k != "n_threads"}
    lag = lfd.DMP._from_params({**fitted, "start_compensation": False})  # a fixed field (issue 25)
    lag.fit(nominal, 1.0 / (len(nominal) - 1))
    assert _rms(lag.rollout(**kw)[0], nominal) > 2.0 * _rms(carried, nominal)


@pytest.mark.parametrize("formulation", ["2002", "2013", "plain", "invariant", "hybrid"])
def test_reproduced_path_ends_at_the_requested_goal_for_every_form(formulation):
    sc = scenarios.sweep(0)
    model = _fit(sc, dmp=lfd.DMP(formulation=formulation))
    envs = sc.environments("test")
    goals = np.asarray(sc.test_goals)
    starts = np.asarray([d.points[0] for d in sc.test])
    # the test scenes (moved goals, their obstacles) from each demo's own start, and one goal
    # moved 2 cm further with no obstacle
    paths = model.reproduce_batch(starts, goals, envs)
    paths.append(model.reproduce(goal=model.goal_ + 0.02))
    goals = np.vstack([goals, model.goal_ + 0.02])
    for path, g in zip(paths, goals):
        extent = float(np.max(np.ptp(path, axis=0)))
        assert np.linalg.norm(path[-1] - g) <= 1e-3 * extent


def _offset_response(n):
    """``(e(t) - e(1)) / (1 - e(1))`` with ``e(t) = (1 + 12.5 t) exp(-12.5 t)``: the default DMP
    gains' return from an offset start over a unit duration (crates/lfd-core's
    imitate/dmp/perturbation.rs), written out here independently."""
    t = np.linspace(0.0, 1.0, n)
    e = (1.0 + 12.5 * t) * np.exp(-12.5 * t)
    end = 13.5 * np.exp(-12.5)
    return (e - end) / (1.0 - end)


def _mahalanobis(model, delta):
    s0 = model.nominal_cov_[0]
    return float(np.sqrt(delta @ np.linalg.solve(s0, delta)))


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_start_within_the_demos_spread_is_a_perturbation(name):
    """A start within 3 standard deviations of the demos' starts (GMR covariance at t = 0): the
    DMP's frame stays at the nominal's start and the offset decays as the transformation system
    returns from it, ``nominal_for(s0 + d, g) = nominal_for(s0, g) + d e(t)`` (1e-12)."""
    sc = SCENARIOS[name](0)
    model = _rule_only(_fit(sc))
    s0, T = model.start_, len(model.nominal_)
    sd = np.sqrt(np.diag(model.nominal_cov_[0]))
    goal = model.goal_ + 0.01
    for k, direction in enumerate(np.eye(len(s0))):
        delta = (0.5 + 0.5 * k) * sd * direction
        assert _mahalanobis(model, delta) < 3.0
        got = model.nominal_for(s0 + delta, goal)
        want = model.nominal_for(s0, goal) + delta[None, :] * _offset_response(T)[:, None]
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(got[0], s0 + delta)
        np.testing.assert_allclose(got[-1], goal, rtol=0, atol=1e-12)
        # with the default goal as well: the GMR nominal plus the decaying offset
        np.testing.assert_allclose(model.nominal_for(s0 + delta), model.nominal_
                                   + delta[None, :] * _offset_response(T)[:, None], rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_start_beyond_the_demos_spread_moves_the_frame(name):
    """Beyond 6 standard deviations the start is a new one: the DMP's rollout from it (1e-14);
    in between the path changes continuously with the start (no jump along a ray of starts)."""
    sc = SCENARIOS[name](0)
    model = _rule_only(_fit(sc))
    s0, T = model.start_, len(model.nominal_)
    goal = model.goal_ + 0.01
    u = np.ones(len(s0)) / np.sqrt(len(s0))
    unit = _mahalanobis(model, u)
    far = s0 + 7.0 / unit * u
    y, _, _ = model.dmp_.rollout(start=far, goal=goal, duration=1.0, n_steps=T, start_velocity="learnt")
    np.testing.assert_allclose(model.nominal_for(far, goal), y, rtol=0, atol=1e-14)
    # along the ray m = 0 .. 8 in steps of 0.05: each step moves the path by at most 2x the
    # step's length (the frame's move alone is up to 1x, the blend adds the rest)
    ms = np.arange(0.0, 8.0001, 0.05)
    paths = [model.nominal_for(s0 + m / unit * u + 1e-15, goal) for m in ms]
    step = 0.05 / unit
    worst = max(float(np.abs(b - a).max()) for a, b in zip(paths, paths[1:]))
    assert worst < 2.0 * step, (worst, step)
