"""The task model's defaults end to end (issue 9, Deliver 1 and 2): the DMP carries the nominal
with its learnt start velocity, so at the demonstrated start and goal it returns the GMR nominal;
and every DMP form reaches the requested goal."""

import numpy as np
import pytest

import lfd
from lfd.paper import scenarios

SCENARIOS = {"corridor": scenarios.corridor, "sweep": scenarios.sweep, "reach3d": scenarios.reach3d}


def _fit(sc, **kw):
    # With no obstacles the MPC's optimum is the nominal whatever the reward, so a short IOC
    # (max_iter=2) checks the same thing as a full fit, in a fraction of the time.
    return lfd.TaskModel(mpc=sc.mpc, exclude_radius=0.03, max_iter=2, seed=0, **kw).fit(list(sc.train))


def _rms(a, b):
    return float(np.sqrt(np.mean(np.sum((np.asarray(a) - np.asarray(b)) ** 2, axis=1))))


def test_default_dmp_is_the_invariant_form():
    assert lfd.TaskModel().dmp is None  # stored as given (scikit-learn's contract); fit uses:
    assert _fit(SCENARIOS["corridor"](0)).dmp_.formulation == "invariant"


@pytest.mark.parametrize("name", sorted(SCENARIOS))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reproduce_at_the_demonstrated_start_and_goal_is_the_gmr_nominal(name, seed):
    sc = SCENARIOS[name](seed)
    model = _fit(sc)
    nominal = model.nominal_
    # a start 1e-9 m off the nominal's: past nominal_for's 1e-12 shortcut, so the DMP carries
    # the nominal (with its learnt start velocity) and the MPC plans on the carried path
    start = model.start_ + 1e-9
    path = model.reproduce(start=start, goal=model.goal_)
    assert path.shape == nominal.shape
    assert _rms(path, nominal) < 2e-4  # issue 9: within 0.2 mm rms
    carried = model.nominal_for(start, model.goal_)
    assert _rms(carried, nominal) < 2e-4
    # from rest (the old behaviour) the carried path is measurably worse, so the check above is
    # the learnt start velocity's doing, not a tolerance too loose to fail
    rest, _, _ = model.dmp_.rollout(start=start, goal=model.goal_, duration=1.0, n_steps=len(nominal))
    assert _rms(rest, nominal) > 2.0 * _rms(carried, nominal)


@pytest.mark.parametrize("formulation", ["2002", "2013", "plain", "invariant"])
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
