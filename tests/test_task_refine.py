"""The nominal's refinement and the hybrid DMP form, the task model's defaults (issue 9).

- ``refine_rounds=0`` is the paper's pipeline: the nominal is the GMR nominal
  (:func:`lfd.nominal_path`) exactly.
- The refined nominal is closer to the true nominal than the GMR one: the demos' detours,
  which pull the GMR nominal towards them, are taken out (measured below on scenario seeds the
  defaults were not chosen on).
- End to end (the issue's target): test ``MSE_R`` from each test demo's own first point at most
  2x the noise floor on the corridor and the sweep.
"""

import warnings

import numpy as np
import pytest

import lfd
from lfd import metrics
from lfd.paper import scenarios


def _rms(a, b):
    return float(np.sqrt(np.mean(np.sum((np.asarray(a) - np.asarray(b)) ** 2, axis=1))))


def _fit(sc, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return lfd.TaskModel(mpc=sc.mpc, seed=0, **kw).fit(list(sc.train))


def test_defaults():
    m = lfd.TaskModel()
    assert m.refine_rounds == 2 and m.dmp is None
    sc = scenarios.corridor(0)
    fitted = _fit(sc, max_iter=2)
    assert fitted.dmp_.formulation == "hybrid"
    # the file keeps the setting; a file written before the refinement existed loads with 0
    back = lfd.TaskModel.from_json(fitted.to_json())
    assert back.refine_rounds == 2
    np.testing.assert_array_equal(back.nominal_, fitted.nominal_)


def test_zero_rounds_is_the_gmr_nominal():
    sc = scenarios.sweep(0)
    m = _fit(sc, refine_rounds=0, max_iter=5)
    gmr = lfd.nominal_path(list(sc.train), n_components=5, seed=0)
    np.testing.assert_allclose(m.nominal_, np.asarray(gmr.mean), rtol=0, atol=1e-14)
    np.testing.assert_allclose(m.nominal_cov_, np.asarray(gmr.cov), rtol=0, atol=1e-14)


@pytest.mark.parametrize("name", ["corridor", "sweep"])
def test_refined_nominal_is_closer_to_the_true_one(name):
    # seeds 8 and 9: not among the seeds 0-7 the defaults were measured on
    for seed in (8, 9):
        sc = getattr(scenarios, name)(seed)
        m = _fit(sc)
        gmr = lfd.nominal_path(list(sc.train), n_components=5, seed=0)
        e_gmr, e_ref = _rms(gmr.mean, sc.nominal), _rms(m.nominal_, sc.nominal)
        # measured (mm): corridor 1.74 -> 0.84, 2.05 -> 0.88; sweep 2.65 -> 0.83, 2.72 -> 0.98
        assert e_ref < 0.6 * e_gmr, (name, seed, e_ref, e_gmr)
        # without the detours' pull the rounds change little: the second round moves the
        # nominal far less than the first did
        m1 = _fit(sc, refine_rounds=1)
        assert _rms(m.nominal_, m1.nominal_) < 0.5 * _rms(m1.nominal_, gmr.mean)


@pytest.mark.parametrize("name", ["corridor", "sweep"])
def test_own_start_error_is_within_twice_the_noise_floor(name):
    ratios = []
    for seed in (8, 9):
        sc = getattr(scenarios, name)(seed)
        m = _fit(sc)
        test = [d.points for d in sc.test]
        starts = np.asarray([d[0] for d in test])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            paths = m.reproduce_batch(starts, np.asarray(sc.test_goals), sc.environments("test"))
        floor = float(np.mean(metrics.mse(list(sc.test_paths), test)))
        ratios.append(metrics.mse_r(paths, test) / floor)
    # measured: corridor 1.xx, 1.xx; sweep 1.xx, 1.xx (the target: 2 on average)
    assert np.mean(ratios) < 2.0, ratios
