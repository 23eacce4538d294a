"""lfd.IOC on the scenarios: recovery of the true reward (issue 5, must-show 2) and the behaviour when
the demos do not come from the model (must-show 3).

Identifiability is judged independently of lfd.IOC's report: the Jacobian J of all path residuals
with respect to log theta by central differences of lfd.plan_batch at the truth, then the profile
sensitivity s_k = 1 / sqrt((J^T J)^-1_kk) of each component relative to sqrt(lambda_max(J^T J)).
A component is well determined when that ratio is at least 1e-2 (the paths move by at least 1% of
what the best-determined direction moves them, per unit change of log theta_k once the others
re-adjust); the report must flag exactly the same components.

Numbers printed with ``python -m pytest tests/test_ioc_recovery.py -s`` are recorded in
docs/scenarios.md.
"""

from functools import lru_cache

import numpy as np
import pytest

import lfd
from lfd import metrics
from lfd.paper import scenarios

#: Relative profile sensitivity below which a component counts as poorly determined.
IDENT_THRESHOLD = 1e-2
#: Largest mean squared reproduction error on noise-free demos: 0.01 mm^2.
REPRO_TOL = 0.01e-6
#: Well-determined components must be within this relative error of the truth (noise-free).
THETA_RTOL = 0.05


@lru_cache(maxsize=None)
def _scen(name, noise=0.002, mismatch=False, seed=0):
    return getattr(scenarios, name)(seed, noise=noise, mismatch=mismatch)


def _paths(theta, classes, nominals, demos, mpc):
    reward = lfd.Reward.from_theta(np.asarray(theta, dtype=float), list(classes))
    envs = [list(d.obstacles) for d in demos]
    return [np.asarray(p.path) for p in lfd.plan_batch(list(nominals), envs, reward, mpc)]


def _identifiability(sc, theta, h=1e-5):
    """Relative profile sensitivity of each component at theta (independent of lfd.IOC)."""
    noms = [sc.nominal] * len(sc.train)
    cols = []
    for k in range(theta.size):
        e = np.zeros_like(theta)
        e[k] = h
        plus = _paths(theta + e, sc.classes, noms, sc.train, sc.mpc)
        minus = _paths(theta - e, sc.classes, noms, sc.train, sc.mpc)
        cols.append(np.concatenate([((a - b) / (2 * h)).ravel() for a, b in zip(plus, minus)]))
    J = np.column_stack(cols)
    G = J.T @ J
    lam_max = np.linalg.eigvalsh(G)[-1]
    s = 1.0 / np.sqrt(np.diag(np.linalg.pinv(G, rcond=1e-14, hermitian=True)))
    return s / np.sqrt(lam_max)


def _start_off_by_3(reward, classes):
    q = np.asarray(reward.Q, dtype=float) / 3.0
    return lfd.Reward(Q=q, R_inv={c: np.asarray(reward.R_inv[c], dtype=float) * 3.0 for c in classes})


@pytest.mark.parametrize("name", ["corridor", "sweep"])
def test_noise_free_recovery_from_a_start_off_by_3(name):
    sc = _scen(name, noise=0.0)
    truth = np.asarray(sc.reward.theta, dtype=float)
    init = _start_off_by_3(sc.reward, sc.classes)
    assert np.all(np.abs(np.asarray(init.theta) - truth) >= np.log(3.0) - 1e-12)
    ioc = lfd.IOC(classes=list(sc.classes), mpc=sc.mpc, init=init, max_iter=200)
    fitted = ioc.fit(list(sc.train), sc.nominal)
    rep = ioc.report_
    theta = np.asarray(fitted.theta, dtype=float)

    # the demos are reproduced: mean squared error per demo below 0.01 mm^2, the loss ~0
    repro = _paths(theta, sc.classes, [sc.nominal] * len(sc.train), sc.train, sc.mpc)
    mse = metrics.mse(repro, list(sc.train))
    start_loss = rep.loss_history[0]
    print(f"\n{name}: loss {start_loss:.3g} -> {rep.loss:.3g} m^2 in {rep.n_iterations} iterations, "
          f"{rep.n_forward} forward solves, {rep.wall_time:.3f} s; "
          f"max MSE {mse.max() * 1e6:.2e} mm^2")  # fmt: skip
    assert np.all(mse < REPRO_TOL)
    # loss ~0: below 1e-6 mm^2 per sample and a millionth of the start's (a poorly determined
    # component may stay where it started: the loss hardly depends on it)
    n_pts = sum(d.points.shape[0] for d in sc.train)
    assert rep.loss / n_pts < 1e-12 and rep.loss < 1e-6 * start_loss

    # identifiability: independent analysis at the truth, and the report's flags agree
    rel = _identifiability(sc, truth)
    well = rel >= IDENT_THRESHOLD
    err = np.exp(theta - truth) - 1.0
    for k, comp in enumerate(rep.components):
        print(f"  {comp:16s} truth {np.exp(truth[k]):9.2f} fitted {np.exp(theta[k]):11.2f} "
              f"rel.err {err[k]:+.2e}  rel.sensitivity {rel[k]:.2e} "
              f"{'well determined' if well[k] else 'POORLY DETERMINED (flagged)'}")  # fmt: skip
    np.testing.assert_array_equal(np.asarray(rep.well_determined, dtype=bool), well)
    assert np.all(np.abs(err[well]) < THETA_RTOL)
    if name == "corridor":
        # the path runs along x, its normal is nearly y: Q_x hardly matters and is flagged
        assert list(well) == [False, True, True, True]
    else:
        assert well.sum() >= 5


def _learnt_nominal(sc):
    mean, _ = lfd.nominal_path(list(sc.train), n_components=4, seed=0)
    return np.asarray(mean)


def _test_nominals(sc, nominal):
    # the learnt nominal carried to each test goal as a 2002-form DMP does (scenarios.goal_scaled)
    if sc.name == "corridor":
        return [nominal] * len(sc.test)
    return [scenarios.goal_scaled(nominal, g) for g in sc.test_goals]


@lru_cache(maxsize=None)
def _noisy_fit(name, mismatch=False):
    sc = _scen(name, mismatch=mismatch)
    nominal = _learnt_nominal(sc)
    ioc = lfd.IOC(classes=list(sc.classes), mpc=sc.mpc, n_starts=2, seed=0, max_iter=200)
    fitted = ioc.fit(list(sc.train), nominal)
    return sc, nominal, fitted, ioc.report_


@pytest.mark.parametrize("name", ["corridor", "sweep"])
def test_noisy_demos_generalise_to_the_test_environments(name):
    sc, nominal, fitted, rep = _noisy_fit(name)
    noms = _test_nominals(sc, nominal)
    learnt = _paths(fitted.theta, sc.classes, noms, sc.test, sc.mpc)
    true = _paths(sc.reward.theta, sc.classes, noms, sc.test, sc.mpc)
    mse_learnt = metrics.mse_r(learnt, list(sc.test))
    mse_true = metrics.mse_r(true, list(sc.test))
    mse_av = metrics.mse_av(noms, list(sc.test))
    pr = metrics.precision(learnt, noms, list(sc.test))
    nom_err = np.sqrt(np.mean(np.sum((nominal - sc.nominal) ** 2, axis=1)))
    print(f"\n{name} (noise 2 mm): nominal error rms {nom_err * 1e3:.2f} mm; test MSE_R learnt "
          f"{mse_learnt * 1e6:.3f} mm^2, true theta {mse_true * 1e6:.3f} mm^2 (ratio "
          f"{mse_learnt / mse_true:.3f}); MSE_av {mse_av * 1e6:.2f} mm^2; Pr {np.round(pr, 1)} "
          f"mean {pr.mean():.1f}%; fit {rep.n_iterations} it, {rep.wall_time:.2f} s")  # fmt: skip
    for k, comp in enumerate(rep.components):
        print(f"  {comp:16s} truth {np.exp(sc.reward.theta[k]):9.2f} fitted {np.exp(fitted.theta[k]):11.2f}"
              f" {'' if rep.well_determined[k] else '(flagged: poorly determined)'}")  # fmt: skip
    assert mse_learnt <= 1.05 * mse_true
    assert pr.mean() > 50.0
    if name == "sweep":
        # distinct, correctly ordered responses: the marker is kept farther (smaller R_inv)
        rm = np.asarray(fitted.R_inv["marker"], dtype=float).reshape(-1)
        rc = np.asarray(fitted.R_inv["cup"], dtype=float).reshape(-1)
        assert np.all(rc > 2.0 * rm), (rm, rc)
        clear = {"marker": [], "cup": []}
        for d, path in zip(sc.test, learnt):
            for o in d.obstacles:
                clear[o.cls].append(np.min(np.linalg.norm(path - o.position, axis=1)))
        assert min(clear["marker"]) > max(clear["cup"]), clear


@pytest.mark.parametrize("name", ["corridor", "sweep"])
def test_model_mismatch_still_beats_the_nominal(name):
    sc, nominal, fitted, rep = _noisy_fit(name, mismatch=True)
    noms = _test_nominals(sc, nominal)
    learnt = _paths(fitted.theta, sc.classes, noms, sc.test, sc.mpc)
    pr = metrics.precision(learnt, noms, list(sc.test))
    print(f"\n{name} mismatch (detours, noise 2 mm): test Pr {np.round(pr, 1)} mean {pr.mean():.1f}%; "
          f"train rms residual {rep.rms_residual * 1e3:.2f} mm")  # fmt: skip
    assert np.all(pr > 0.0)
