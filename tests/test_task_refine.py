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


@pytest.mark.parametrize("name, bound", [("corridor", 1.0), ("sweep", 0.5)])
def test_refined_nominal_is_closer_to_the_true_one(name, bound):
    # seeds 8 and 9: not among the seeds 0-7 the defaults were measured on. Measured rms distance
    # to the true nominal (mm), GMR -> refined: corridor 1.41 -> 1.52, 1.84 -> 1.45 (the demos'
    # mean noise, ~1.4 mm, is the limit there); sweep 1.93 -> 0.72, 2.55 -> 0.79
    e_gmr, e_ref = [], []
    for seed in (8, 9):
        sc = getattr(scenarios, name)(seed)
        m = _fit(sc)
        gmr = lfd.nominal_path(list(sc.train), n_components=5, seed=0)
        e_gmr.append(_rms(gmr.mean, sc.nominal))
        e_ref.append(_rms(m.nominal_, sc.nominal))
        # the rounds settle: the second moves the nominal far less than the first (measured
        # 0.27-0.49 mm against 0.87-1.85 mm)
        m1 = _fit(sc, refine_rounds=1)
        assert _rms(m.nominal_, m1.nominal_) < 0.5 * _rms(m1.nominal_, gmr.mean)
    assert np.mean(e_ref) < bound * np.mean(e_gmr), (name, e_ref, e_gmr)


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
    # measured (benches/accuracy.py --first-seed 8): corridor 1.07, 1.42; sweep 1.21, 1.03 (the
    # issue's target: 2 on average)
    assert np.mean(ratios) < 2.0, ratios


def _resampled(x, n):
    t0, t1 = np.linspace(0.0, 1.0, len(x)), np.linspace(0.0, 1.0, n)
    return np.column_stack([np.interp(t1, t0, x[:, j]) for j in range(x.shape[1])])


def test_a_plan_that_jumps_predicts_no_detour():
    """reach3d seed 1 with a 2-iteration IOC: one training demo's plan switches sides in a step
    (its detour's largest step is 12x the demo's own); the round's mean leaves that demo out."""
    sc = scenarios.reach3d(1)
    m0 = _fit(sc, max_iter=2, refine_rounds=0)
    m1 = _fit(sc, max_iter=2, refine_rounds=1)
    nom, T = m0.nominal_, m0.nominal_.shape[0]
    demos = [_resampled(d.points, T) for d in sc.train]
    plans = [lfd.plan(nom, d.obstacles, m0.reward_, sc.mpc).path for d in sc.train]

    def step(x):
        return np.linalg.norm(np.diff(x - nom, axis=0), axis=1).max()

    ratios = np.array([step(p) / step(x) for p, x in zip(plans, demos)])
    keep = ratios <= 4.0
    assert keep.sum() == len(demos) - 1 and ratios.max() > 8, ratios
    want = np.mean([x - (p - nom) for x, p, k in zip(demos, plans, keep) if k], axis=0)
    np.testing.assert_allclose(m1.nominal_, want, rtol=0, atol=1e-15)
    # the kink it would have put in the nominal: second differences 8x the GMR's (measured 4.2
    # against 0.5 mm with it); without it, about the GMR's
    rough = lambda x: np.abs(np.diff(x, 2, axis=0)).max()  # noqa: E731
    assert rough(m1.nominal_) < 3 * rough(nom)


def test_hybrid_dmp_file_round_trip():
    t = np.linspace(0.0, 1.0, 80)
    pos = np.column_stack([t**2 * (3 - 2 * t), 0.2 * np.sin(np.pi * t) + 0.05 * t])
    m = lfd.DMP(30, formulation="hybrid").fit(pos, t[1])
    d = m.to_dict()
    assert len(d["model"]["scale_weights"]) == 2  # saved with the model
    back = lfd.DMP.from_dict(d)
    goal = pos[-1] + [0.1, 0.2]
    np.testing.assert_array_equal(back.rollout(goal=goal)[0], m.rollout(goal=goal)[0])
    d["model"]["scale_weights"] = [2.0, 0.0]
    with pytest.raises(ValueError, match="scale_weights"):
        lfd.DMP.from_dict(d)


def test_a_callback_stop_ends_the_refinement():
    sc = scenarios.corridor(0)
    calls = []

    def stop(i, loss):
        calls.append(i)
        return True

    m = lfd.TaskModel(mpc=sc.mpc, seed=0).fit(list(sc.train), callback=stop)
    assert m.report_["status"] == "callback" and calls == [1]  # no refinement round after it
    gmr = lfd.nominal_path(list(sc.train), n_components=5, seed=0)
    np.testing.assert_array_equal(m.nominal_, np.asarray(gmr.mean))
    # the callback sees every round's iterations, each numbered from 1
    seen = []
    lfd.TaskModel(mpc=sc.mpc, seed=0, max_iter=3).fit(list(sc.train), callback=lambda i, loss: seen.append(i))
    assert seen == [1, 2, 3] * 3, seen
