"""lfd.model_selection: scikit-learn's cross-validation and grid search over demos, three backends, the CLI.

Tiny IOC settings (a few iterations, T = 40) keep every fit well under a second. The reference is a
plain loop: fit a fresh model on each fold's training demos, score it on the held-out demos with
:meth:`lfd.TaskModel.score` (the one score, from each demo's own start) and average; every backend
must give it at 1e-12. The setting names are read from the model's own ``get_params``
(``..n_components``), whatever its parts.
"""

from __future__ import annotations

import json
import os
import pickle
import re
import subprocess
import sys
import warnings

import numpy as np
import pytest

import lfd
from lfd import io
from lfd import model_selection as ms
from lfd.paper import scenarios

RAY = os.environ.get("LFD_TEST_RAY", "1") != "0"


@pytest.fixture(scope="module")
def sc():
    return scenarios.corridor(0, n_train=5, n_test=1)


@pytest.fixture(scope="module")
def demos(sc):
    return list(sc.train)


def tiny(sc, **kw):
    """A TaskModel that fits in a fraction of a second (T = 40, 3 IOC iterations, one thread)."""
    settings = dict(n_components=3, n_samples=40, mpc=sc.mpc, max_iter=3, n_threads=1, exclude_radius=0.01,
                    dmp=lfd.DMP(formulation="invariant"))  # fmt: skip
    settings.update(kw)
    return lfd.TaskModel(**settings)


def key(model, name: str) -> str:
    """The model's setting whose name is or ends with ``name`` (``n_components``, ``gmm__n_components``)."""
    (k,) = [k for k in model.get_params(deep=True) if k == name or k.endswith("__" + name)][:1]
    return k


def grid(model) -> dict:
    return {key(model, "n_components"): [2, 3], key(model, "formulation"): ["invariant", "2013"]}


def loop(model, params, demos, splits) -> tuple:
    """The reference: per fold, fit a fresh copy on the training demos and score the held-out ones."""
    from sklearn.base import clone

    mse, pr = [], []
    for train, test in splits:
        m = clone(model).set_params(**params).fit([demos[i] for i in train])
        s = m.score([demos[i] for i in test], start="demo")
        mse.append(-np.mean(s["mse_r"]))
        pr.append(np.nanmean(s["pr"]) if np.any(np.isfinite(s["pr"])) else np.nan)
    return np.array(mse), np.array(pr)


def kfold(n, k, seed):
    perm = np.random.default_rng(seed).permutation(n)
    return [(np.setdiff1d(np.arange(n), f), np.sort(f)) for f in np.array_split(perm, k)]


def held_out_reference(model, demos) -> dict:
    """The held-out score re-derived in numpy (as model selection scored before it moved to the core):
    each demo reproduced from its own first to its own last point around its own obstacles, the path
    and the nominal for that start and goal resampled (linearly in normalised time) to the demo's
    samples, then MSE_R, MSE_av and Pr (NaN without obstacles) per demo."""

    def resample(path, n):
        src, dst = np.linspace(0.0, 1.0, len(path)), np.linspace(0.0, 1.0, n)
        return np.column_stack([np.interp(dst, src, path[:, j]) for j in range(path.shape[1])])

    out = {"mse_r": [], "mse_av": [], "pr": []}
    for d in demos:
        x = d.points
        start, goal = x[0], x[-1]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", lfd.LfdWarning)
            path = resample(model.reproduce(start=start, goal=goal, obstacles=list(d.obstacles)), len(x))
        nominal = resample(model.nominal_for(start, goal), len(x))
        r = np.mean(np.sum((path - x) ** 2, axis=1))
        av = np.mean(np.sum((nominal - x) ** 2, axis=1))
        out["mse_r"].append(r)
        out["mse_av"].append(av)
        out["pr"].append((av - r) / av * 100.0 if d.obstacles else np.nan)
    return {k: np.array(v) for k, v in out.items()}


def test_held_out_score_starts_from_each_demos_own_ends(sc, demos):
    """``score(start="demo")``, model selection's score, is the numpy re-derivation at 1e-9, on demos
    of another length than the model's T; the DMP forms then score apart (from the nominal's start
    they tie: the regression this fixes)."""
    held_out = list(sc.test) + demos[:1]
    short = [lfd.Demo(d.points[::2], list(d.obstacles)) for d in held_out]
    by_form = {}
    for form in ("invariant", "2013"):
        m = tiny(sc, dmp=lfd.DMP(formulation=form)).fit(demos[1:])
        for ds in (held_out, short):
            got = m.score(ds, start="demo")
            ref = held_out_reference(m, ds)
            for k in ("mse_r", "mse_av", "pr"):
                np.testing.assert_allclose(got[k], ref[k], rtol=1e-9, atol=0)
        by_form[form] = (m.score(held_out, start="demo")["mse_r"], m.score(held_out)["mse_r"])
        assert ms.scores(m, held_out)["neg_mse_r"] == -np.mean(by_form[form][0])
    assert not np.allclose(by_form["invariant"][0], by_form["2013"][0], rtol=1e-3)
    with pytest.raises(ValueError, match="start"):
        m.score(held_out, start="own")
    with pytest.raises(TypeError, match="start"):
        m.score(held_out, start=1)
    with pytest.raises(ValueError, match="goals"):
        m.score(held_out, goals=[m.goal_] * len(held_out), start="demo")


# --------------------------------------------------------------------------------------------------
# folds, settings, bad input (no fits)


def test_demo_kfold_is_the_seeded_permutation_split():
    x = np.arange(8)
    got = list(ms.DemoKFold(3, seed=1).split(x))
    ref = kfold(8, 3, 1)
    assert [te.tolist() for _, te in got] == [te.tolist() for _, te in ref]
    assert sorted(len(te) for _, te in got) == [2, 3, 3]
    assert sorted(i for _, te in got for i in te) == list(range(8))  # a partition
    for (tr, te), (rtr, _) in zip(got, ref):
        assert tr.tolist() == rtr.tolist() and not set(tr) & set(te)
    assert [te.tolist() for _, te in ms.DemoKFold(3, seed=2).split(x)] != [te.tolist() for _, te in got]
    assert ms.DemoKFold(3).get_n_splits() == 3
    from sklearn.model_selection import KFold, LeaveOneOut

    assert isinstance(ms.folds("loo"), LeaveOneOut)
    kf = KFold(2)
    assert ms.folds(kf) is kf and ms.folds(4, seed=5).seed == 5


def test_task_model_is_a_scikit_learn_estimator(sc):
    from sklearn.base import clone

    m = tiny(sc)
    c = clone(m)
    assert c is not m and not c.is_fitted
    k = key(m, "formulation")
    c.set_params(**{k: "2013", key(m, "horizon"): 4})
    assert c.get_params()[k] == "2013" and m.get_params()[k] == "invariant"  # nested parts are copies
    assert m.get_params()[key(m, "horizon")] == sc.mpc.horizon


@pytest.mark.parametrize(
    "kw, exc, needle",
    [({"cv": "lo"}, ValueError, "`cv`"), ({"cv": 1}, ValueError, "`cv`"), ({"cv": 6}, ValueError, "[2, 5]"),
     ({"cv": 2.0}, TypeError, "`cv`"), ({"cv": True}, TypeError, "`cv`"),
     ({"cv": 2, "seed": -1}, ValueError, "`seed`"), ({"cv": 2, "seed": "0"}, TypeError, "`seed`"),
     ({"backend": "dask"}, ValueError, "`backend`"),
     ({"backend": "threads", "n_jobs": 0}, ValueError, "`n_jobs`"),
     ({"backend": "threads", "n_jobs": 1.5}, TypeError, "`n_jobs`"),
     ({"scoring": "mse"}, ValueError, "`scoring`"), ({"scoring": 3}, TypeError, "`scoring`"),
     ({"refit": 1}, TypeError, "`refit`")],
)  # fmt: skip
def test_bad_arguments(sc, demos, kw, exc, needle):
    with pytest.raises(exc, match=re.escape(needle)):
        ms.grid_search(tiny(sc), {key(tiny(sc), "seed"): [0]}, demos, **kw)


def test_bad_demos_and_settings(sc, demos):
    m = tiny(sc)
    bad_demos = [(demos[0], TypeError, "single Demo"), ([np.zeros((5, 2))], TypeError, "lfd.Demo"),
                 (3, TypeError, "`demos`"), ([], ValueError, "`demos` is empty")]  # fmt: skip
    for bad, exc, needle in bad_demos:
        with pytest.raises(exc, match=re.escape(needle)):
            ms.cross_validate(m, bad)
        with pytest.raises(exc, match=re.escape(needle)):
            ms.grid_search(m, {key(m, "seed"): [0]}, bad)
    with pytest.raises(ValueError, match="horizon"):
        ms.grid_search(m, {"horizon": [3]}, demos)
    plain = [lfd.Demo(d.points) for d in demos]
    with pytest.raises(ValueError, match="`scoring`: 'pr' is undefined"):
        ms.grid_search(m, {key(m, "seed"): [0]}, plain, scoring="pr")


# --------------------------------------------------------------------------------------------------
# cross-validation against the plain loop


def test_cross_validate_loo_is_the_plain_loop(sc, demos):
    model = tiny(sc)
    cv = ms.cross_validate(model, demos, cv="loo", return_models=True)
    assert set(cv) >= {"test_neg_mse_r", "test_pr", "fit_time", "score_time", "estimator"}
    assert not model.is_fitted  # the folds fit copies
    mse, pr = loop(model, {}, demos, [(np.delete(np.arange(5), i), [i]) for i in range(5)])
    np.testing.assert_allclose(cv["test_neg_mse_r"], mse, rtol=1e-12, atol=0)
    np.testing.assert_allclose(cv["test_pr"], pr, rtol=1e-12, atol=1e-12)
    # a held-out demo is reproduced worse than the training demos are, but far better than chance
    assert 0 < -np.mean(cv["test_neg_mse_r"]) < 1e-3
    fold0 = cv["estimator"][0]
    ref = tiny(sc).fit(demos[1:])
    np.testing.assert_array_equal(fold0.nominal_, ref.nominal_)


def test_kfold_scorers_and_a_sklearn_scorer(sc, demos):
    from sklearn.model_selection import cross_val_score

    model = tiny(sc)
    a = ms.cross_validate(model, demos, cv=2, seed=3)
    mse, pr = loop(model, {}, demos, kfold(5, 2, 3))
    np.testing.assert_allclose(a["test_neg_mse_r"], mse, rtol=1e-12, atol=0)
    np.testing.assert_allclose(a["test_pr"], pr, rtol=1e-12, atol=1e-12)
    # the single scorers, in scikit-learn's own cross_val_score on a list of demos
    b = cross_val_score(model, demos, scoring=ms.mse_r_scorer, cv=ms.DemoKFold(2, 3))
    np.testing.assert_array_equal(b, a["test_neg_mse_r"])
    c = ms.cross_validate(model, demos, cv=2, seed=3, scoring=ms.pr_scorer)
    np.testing.assert_array_equal(c["test_score"], a["test_pr"])


def test_pr_scorer_needs_an_obstacle(sc, demos):
    m = tiny(sc).fit(demos)
    with pytest.raises(ValueError, match="scoring='pr' is undefined"):
        ms.pr_scorer(m, [lfd.Demo(d.points) for d in demos])


@pytest.mark.filterwarnings("ignore:One or more of the test scores are non-finite")
def test_a_failing_candidate_scores_error_score(sc, demos):
    from sklearn.exceptions import FitFailedWarning

    m = tiny(sc)
    k = key(m, "n_components")
    with pytest.warns(FitFailedWarning):
        s = ms.grid_search(m, {k: [3, 400]}, demos, cv=2)  # 400 components > the points: every fit fails
    assert np.isnan(s.cv_results_["mean_test_neg_mse_r"][1]) and s.best_params_ == {k: 3}
    with pytest.raises((ValueError, lfd.LfdError)):
        ms.cross_validate(tiny(sc, n_components=400), demos, cv=2)


# --------------------------------------------------------------------------------------------------
# grid search on three backends, against the plain loop


@pytest.fixture(scope="module")
def reference(sc, demos):
    """The plain loop's fold scores of every candidate (grid order) on 2 folds with seed 3."""
    from sklearn.model_selection import ParameterGrid

    model = tiny(sc)
    return [loop(model, p, demos, kfold(5, 2, 3)) for p in ParameterGrid(grid(model))]


def check_search(s, reference, model):
    from sklearn.model_selection import ParameterGrid

    r = s.cv_results_
    assert r["params"] == list(ParameterGrid(grid(model)))
    for i, (mse, pr) in enumerate(reference):
        got = [r[f"split{f}_test_neg_mse_r"][i] for f in range(2)]
        np.testing.assert_allclose(got, mse, rtol=1e-12, atol=0)
        np.testing.assert_allclose([r[f"split{f}_test_pr"][i] for f in range(2)], pr, rtol=1e-12, atol=1e-12)
    means = [np.mean(m) for m, _ in reference]
    assert s.best_index_ == int(np.argmax(means))
    assert s.best_score_ == pytest.approx(max(means), rel=1e-12)


@pytest.fixture(scope="module")
def serial_search(sc, demos):
    return ms.grid_search(tiny(sc), grid(tiny(sc)), demos, cv=2, seed=3)


def test_grid_search_is_the_plain_loop_and_refits_the_best(sc, demos, serial_search, reference):
    s = serial_search
    check_search(s, reference, tiny(sc))
    ref = tiny(sc).set_params(**s.best_params_).fit(demos)
    np.testing.assert_array_equal(s.best_estimator_.reproduce(), ref.reproduce())
    table = ms.format_results(s, unit="m")
    lines = table.splitlines()
    assert lines[0].split()[:3] == ["rank", "mean", "score"] and "MSE_R [m^2]" in lines[0] and len(lines) == 5
    assert lines[1].split()[0] == "1" and f"{-s.best_score_:.4g}" in lines[1]
    assert key(tiny(sc), "formulation") in lines[0]


def test_threads_backend_gives_the_loop_scores(sc, demos, reference):
    calls = []
    s = ms.grid_search(tiny(sc), grid(tiny(sc)), demos, cv=2, seed=3, backend="threads", n_jobs=2,
                       callback=lambda done, total: calls.append((done, total)))  # fmt: skip
    assert calls == [(i, 8) for i in range(1, 9)]
    check_search(s, reference, tiny(sc))


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    if not RAY:
        pytest.skip("LFD_TEST_RAY=0")
    started = not ray.is_initialized()
    if started:  # a loaded machine starts Ray's agents slowly: give them two minutes, not Ray's default
        os.environ.setdefault("RAY_agent_register_timeout_ms", "120000")
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    if started:
        ray.shutdown()


def test_ray_backend_gives_the_loop_scores_and_pickled_models(sc, demos, reference, local_ray):
    s = ms.grid_search(tiny(sc), grid(tiny(sc)), demos, cv=2, seed=3, backend="ray", n_jobs=2)
    check_search(s, reference, tiny(sc))
    # the fold models come back pickled from the workers and plan as the ones fitted here
    folds = [([0, 1, 2, 3], [4])]
    here = ms.cross_validate(tiny(sc), demos, cv=folds, return_models=True)
    # n_jobs=2: with one worker joblib would run the fold in this process
    there = ms.cross_validate(tiny(sc), demos, cv=folds, return_models=True, backend="ray", n_jobs=2)
    assert there["test_neg_mse_r"][0] == pytest.approx(here["test_neg_mse_r"][0], rel=1e-12)
    obs = list(demos[4].obstacles)
    np.testing.assert_allclose(there["estimator"][0].reproduce(obstacles=obs),
                               here["estimator"][0].reproduce(obstacles=obs), rtol=0, atol=1e-12)  # fmt: skip


def test_models_pickle(serial_search, sc):
    m = serial_search.best_estimator_
    back = pickle.loads(pickle.dumps(m))
    obs = [lfd.Obstacle([0.13, 0.01], "marker")]
    np.testing.assert_array_equal(back.reproduce(obstacles=obs), m.reproduce(obstacles=obs))
    unfitted = pickle.loads(pickle.dumps(tiny(sc)))
    assert not unfitted.is_fitted
    assert unfitted.get_params(deep=False).keys() == tiny(sc).get_params(deep=False).keys()


# --------------------------------------------------------------------------------------------------
# lfd tune


def test_cli_tune(tmp_path, demos):
    io.save_demos(tmp_path / "demos.json", demos)
    default = lfd.TaskModel(dmp=lfd.DMP(formulation="hybrid"), mpc=lfd.MPC())
    base = {key(default, "n_samples"): 40, key(default, "max_iter"): 3, key(default, "n_threads"): 1,
            key(default, "d_bounds"): [-0.02, 0.02]}  # fmt: skip
    spec = {"grid": {key(default, "n_components"): [2, 3]}, "model": base}
    (tmp_path / "grid.json").write_text(json.dumps(spec))
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "lfd.cli", "tune", str(tmp_path / "demos.json"),
           "--grid", str(tmp_path / "grid.json"), "--cv", "2", "--backend", "threads",
           "-o", str(tmp_path / "model.json")]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert "2 candidates x 2 folds" in out and "rank" in out and "MSE_R [m^2]" in out
    # the progress bar: not a terminal, so a few lines (the first fit, each quarter), not one per fit
    bar = [ln for ln in res.stderr.splitlines() if ln.startswith("tune [")]
    assert 1 <= len(bar) <= 4 and bar[-1].startswith("tune [########################] fit 4/4"), res.stderr
    # the saved model is the best candidate refitted on all demos
    search = ms.grid_search(default.set_params(**base), spec["grid"], demos, cv=2)
    assert f"best: {search.best_params_}" in out and "m^2" in out.split("best: ")[1]
    saved = lfd.TaskModel.load(tmp_path / "model.json")
    np.testing.assert_array_equal(saved.reproduce(), search.best_estimator_.reproduce())
    # a bad grid is one error line
    (tmp_path / "bad.json").write_text(json.dumps({"horizon": [3]}))
    res = subprocess.run(cmd[:6] + [str(tmp_path / "bad.json"), "-o", str(tmp_path / "m2.json")],
                         capture_output=True, text=True, env=env, timeout=120)  # fmt: skip
    assert res.returncode == 1 and res.stderr.startswith("lfd: error: ") and "horizon" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
