"""The experiments' baseline table (lfd.paper.experiments) and its baselines (lfd.paper.baselines)."""

from __future__ import annotations

import numpy as np
import pytest

import lfd
from lfd.paper import baselines

mp = pytest.importorskip("movement_primitives")

T = 150


def _sweep_nominal(n=T):
    tau = np.linspace(0.0, 1.0, n)
    h = tau - np.sin(2.0 * np.pi * tau) / (4.0 * np.pi)
    return np.column_stack([0.34 * h, 0.11 * h**2])


# --------------------------------------------------------------------------------------------------
# lfd.paper.baselines on their own (no task model)


def test_coupling_dmp_without_obstacles_follows_the_nominal():
    nom = _sweep_nominal()
    base = baselines.CouplingDMP(nom)
    y = base.rollout()
    assert y.shape == nom.shape
    np.testing.assert_array_equal(y[0], nom[0])
    # movement_primitives' Euler stepper started at the path's velocity: within 1 mm everywhere
    assert np.max(np.linalg.norm(y - nom, axis=1)) < 1.0e-3


def test_coupling_pushes_the_path_away_from_an_obstacle():
    nom = _sweep_nominal()
    base = baselines.CouplingDMP(nom)
    k = 70
    normal = np.array([-(nom[k + 1] - nom[k - 1])[1], (nom[k + 1] - nom[k - 1])[0]])
    normal /= np.linalg.norm(normal)
    o = lfd.Obstacle(nom[k] + 0.01 * normal, "marker")
    free = base.rollout()
    coupled = base.rollout(obstacles=[o], gamma=100.0, beta=20.0 / np.pi)
    clearance_free = np.min(np.linalg.norm(free - o.position, axis=1))
    clearance = np.min(np.linalg.norm(coupled - o.position, axis=1))
    assert clearance_free < 0.0105
    assert clearance > clearance_free + 2.0e-3
    # the path leaves on the side away from the obstacle
    side = (coupled[k] - nom[k]) @ normal
    assert side < -1.0e-3


def test_summed_coupling_is_the_sum_of_the_terms():
    from movement_primitives.dmp import CouplingTermObstacleAvoidance2D as C

    a = C(np.array([0.1, 0.02]), gamma=50.0, beta=3.0, fast=True)
    b = C(np.array([0.2, -0.01]), gamma=50.0, beta=3.0, fast=True)
    y, yd = np.array([0.12, 0.0]), np.array([0.3, 0.05])
    _, cdd = baselines._Summed([a, b]).coupling(y, yd)
    np.testing.assert_allclose(cdd, a.coupling(y, yd)[1] + b.coupling(y, yd)[1], rtol=1e-14, atol=0)


def test_tune_coupling_recovers_the_parameters_that_made_the_demos():
    nom = _sweep_nominal(100)
    base = baselines.CouplingDMP(nom)
    envs = [[lfd.Obstacle(nom[40] + [0.0, 0.012], "marker")], [lfd.Obstacle(nom[60] + [0.0, -0.01], "cup")]]
    demos = [lfd.Demo(base.rollout(obstacles=e, gamma=30.0, beta=2.0), e) for e in envs]
    out = baselines.tune_coupling(base, demos, gammas=(10.0, 30.0, 100.0), betas=(2.0, 6.0))
    assert (out["gamma"], out["beta"]) == (30.0, 2.0)
    assert out["mse"] == 0.0
    assert len(out["grid"]) == 6 and all(m > 1e-10 for g, b, m in out["grid"] if (g, b) != (30.0, 2.0))


def test_baseline_bad_input():
    with pytest.raises(ValueError, match="nominal"):
        baselines.CouplingDMP(np.zeros((5, 4)))
    base = baselines.CouplingDMP(_sweep_nominal(50))
    with pytest.raises(ValueError, match="gamma"):
        base.rollout(gamma=-1.0)
    with pytest.raises(ValueError, match="goal"):
        base.rollout(goal=[0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="demos"):
        baselines.tune_coupling(base, [])
    with pytest.raises(ValueError, match="paths"):
        baselines.mean_mse([np.zeros((50, 2))], [])


# --------------------------------------------------------------------------------------------------
# the experiments: the baseline table on both scenarios


@pytest.fixture(scope="module", params=["corridor", "sweep"])
def experiment(request):
    from lfd.paper import experiments

    return experiments.run(request.param, seed=0, quick=True)


def _rows(exp):
    return {r["method"].split(" (")[0]: r for r in exp.baselines}


def test_table_has_every_method(experiment):
    rows = _rows(experiment)
    assert list(rows) == ["GMR nominal", "DMP", "DMP + coupling", "lfd"]
    for r in experiment.baselines:
        assert np.isfinite(r["mse_r"]) and r["mse_r"] > 0
        assert r["mse_r_demo"].shape == (len(experiment.scenario.test),)


def test_lfd_is_best_on_the_test_environments(experiment):
    """Every test environment has obstacles; lfd's full model must have the lowest test MSE_R."""
    assert all(len(d.obstacles) > 0 for d in experiment.scenario.test)
    rows = _rows(experiment)
    best = min(rows.values(), key=lambda r: r["mse_r"])
    assert best is rows["lfd"], {k: round(r["mse_r"], 4) for k, r in rows.items()}


def test_table_agrees_with_the_model_scores(experiment):
    rows = _rows(experiment)
    # the lfd row is model.score's MSE_R; the DMP row is its MSE_av (so its Pr is 0)
    np.testing.assert_allclose(rows["lfd"]["mse_r"], np.mean(experiment.test["mse_r"]) * 1e6, rtol=1e-12)
    np.testing.assert_allclose(rows["DMP"]["mse_r"], np.mean(experiment.test["mse_av"]) * 1e6, rtol=1e-12)
    assert abs(rows["DMP"]["pr"]) < 1e-9
    np.testing.assert_allclose(rows["lfd"]["pr"], np.mean(experiment.test["pr"]), rtol=1e-9)


def test_the_dmp_follows_a_moved_goal_and_the_nominal_does_not(experiment):
    rows = _rows(experiment)
    dmp, gmr = rows["DMP"]["mse_r"], rows["GMR nominal"]["mse_r"]
    if experiment.name == "sweep":
        # the dustpan moved by up to 3 cm: the DMP carries the nominal there, the GMR path cannot
        assert dmp < gmr
    else:
        # the corridor's start and goal do not move: the DMP path is the GMR path (within 5%)
        assert abs(dmp - gmr) < 0.05 * gmr


def test_formatted_tables(experiment):
    from lfd.paper import experiments

    text = experiments.format_baselines(experiment)
    assert "lowest test MSE_R: lfd" in text
    res = experiments.format_results(experiment)
    assert "MSE_R [mm^2]" in res and "R_inv[marker]_x" in res
