"""lfd.model_selection: cross-validation over demos, grid search, the three backends, scikit-learn, the CLI.

Tiny IOC settings (a few iterations, T = 40) keep every fit well under a second; the references are
hand-made folds (fit, reproduce in the demo's own environment, numpy MSE), scikit-learn's own
``cross_val_score`` and ``GridSearchCV``, and the serial backend for the threads and Ray ones.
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
from lfd import io, scenarios  # the paper's scenarios: lfd.paper.scenarios after issue 11
from lfd import model_selection as ms

RAY = os.environ.get("LFD_TEST_RAY", "1") != "0"


@pytest.fixture(scope="module")
def sc():
    return scenarios.corridor(0, n_train=5, n_test=1)


@pytest.fixture(scope="module")
def demos(sc):
    return list(sc.train)


def tiny(sc, **kw):
    """A TaskModel that fits in a fraction of a second (T = 40, 3 IOC iterations, one thread)."""
    # dmp given (not None): its settings are nested parameters (dmp__formulation) with or without set_params
    settings = dict(n_components=3, n_samples=40, mpc=sc.mpc, max_iter=3, n_threads=1, exclude_radius=0.01,
                    dmp=lfd.DMP(formulation="invariant"))  # fmt: skip
    settings.update(kw)
    return lfd.TaskModel(**settings)


def _interp(path, n):
    t = np.linspace(0.0, 1.0, path.shape[0])
    s = np.linspace(0.0, 1.0, n)
    return np.column_stack([np.interp(s, t, path[:, j]) for j in range(path.shape[1])])


# --------------------------------------------------------------------------------------------------
# folds and settings (no fits)


def test_loo_and_kfold_splits():
    loo = ms._splits("loo", 5, 0)
    assert [te.tolist() for _, te in loo] == [[0], [1], [2], [3], [4]]
    assert all(sorted(tr.tolist() + te.tolist()) == list(range(5)) for tr, te in loo)
    a = ms._splits(3, 8, seed=1)
    tests = [te.tolist() for _, te in a]
    assert sorted(i for t in tests for i in t) == list(range(8))  # a partition
    assert sorted(len(t) for t in tests) == [2, 3, 3]
    assert all(t == sorted(t) for t in tests)
    perm = np.random.default_rng(1).permutation(8)
    assert tests == [sorted(f.tolist()) for f in np.array_split(perm, 3)]
    assert [te.tolist() for _, te in ms._splits(3, 8, seed=1)] == tests  # deterministic
    assert [te.tolist() for _, te in ms._splits(3, 8, seed=2)] != tests
    for tr, te in a:
        assert not set(tr.tolist()) & set(te.tolist())


def test_sklearn_splitter_and_pairs_are_used_as_given():
    from sklearn.model_selection import KFold

    kf = KFold(3, shuffle=True, random_state=4)
    ours = ms._splits(kf, 7, 0)
    ref = list(kf.split(np.zeros((7, 1))))
    assert all(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) for a, b in zip(ours, ref))
    pairs = [([0, 1], [2]), ([1, 2], [0])]
    assert [te.tolist() for _, te in ms._splits(pairs, 3, 0)] == [[2], [0]]


@pytest.mark.parametrize(
    "cv, exc, needle",
    [("lo", ValueError, "loo"), (1, ValueError, "[2, 4]"), (5, ValueError, "[2, 4]"),
     (2.0, TypeError, "cv"), (True, TypeError, "cv"), ([([0], [])], ValueError, "non-empty"),
     ([([0], [7])], ValueError, "[0, 4)"), ([], ValueError, "no folds"), (object(), TypeError, "splitter")],
)  # fmt: skip
def test_bad_cv(cv, exc, needle):
    with pytest.raises(exc, match=re.escape(needle)):
        ms._splits(cv, 4, 0)


def test_parameter_grid_order_and_errors():
    g = ms.parameter_grid({"n_components": [2, 3], "dmp__formulation": ["invariant", "2013"]})
    assert g == [
        {"n_components": 2, "dmp__formulation": "invariant"},
        {"n_components": 2, "dmp__formulation": "2013"},
        {"n_components": 3, "dmp__formulation": "invariant"},
        {"n_components": 3, "dmp__formulation": "2013"},
    ]
    assert ms.parameter_grid([{"a": [1]}, {"b": [2, 3]}]) == [{"a": 1}, {"b": 2}, {"b": 3}]
    with pytest.raises(TypeError, match="must be a list"):
        ms.parameter_grid({"dmp__formulation": "2013"})
    with pytest.raises(ValueError, match="no values"):
        ms.parameter_grid({"n_components": []})
    with pytest.raises(TypeError, match="dict or a list"):
        ms.parameter_grid("n_components")


def test_with_params_top_level_and_nested(sc):
    base = tiny(sc)
    m = ms.with_params(base, {"n_components": 5, "dmp__formulation": "2013", "mpc__horizon": 4})
    assert type(m) is lfd.TaskModel and m is not base
    assert m.n_components == 5 and m.dmp.formulation == "2013" and m.mpc.horizon == 4
    # everything else is kept: the scenario's walls and lag, the tiny IOC settings
    assert m.mpc.to_dict() == {**sc.mpc.to_dict(), "horizon": 4}
    assert (m.max_iter, m.n_samples, m.n_threads, m.exclude_radius) == (3, 40, 1, 0.01)
    assert base.n_components == 3 and base.dmp.formulation == "invariant"
    assert base.mpc.horizon == sc.mpc.horizon
    assert m.dmp is not base.dmp and m.mpc is not base.mpc
    c = ms._clone(base)
    assert c is not base and _same_params(c, base) and not c.is_fitted
    assert c.dmp is not base.dmp and c.dmp.get_params() == base.dmp.get_params()
    with pytest.raises(ValueError, match="'n_comp'"):
        ms.with_params(base, {"n_comp": 2})
    with pytest.raises(ValueError, match="not an object with settings"):
        ms.with_params(base, {"exclude_radius__x": 2})
    with pytest.raises(ValueError, match="horizon"):
        ms.with_params(base, {"mpc__horizon": 0}).mpc._params()  # checked by lfd.MPC at first use


def test_bad_arguments(sc, demos):
    m = tiny(sc)
    with pytest.raises(ValueError, match="backend"):
        ms.cross_validate(m, demos, backend="dask")
    with pytest.raises(ValueError, match="n_jobs"):
        ms.cross_validate(m, demos, backend="threads", n_jobs=0)
    with pytest.raises(ValueError, match="scoring"):
        ms.cross_validate(m, demos, scoring="mse")
    with pytest.raises(TypeError, match="scoring"):
        ms.cross_validate(m, demos, scoring=3)
    with pytest.raises(TypeError, match="lfd.Demo"):
        ms.cross_validate(m, [np.zeros((5, 2))])
    with pytest.raises(TypeError, match="single Demo"):
        ms.cross_validate(m, demos[0])
    with pytest.raises(ValueError, match="error_score"):
        ms.cross_validate(m, demos, error_score="ignore")
    with pytest.raises(ValueError, match="'horizon'"):
        ms.GridSearch(m, {"horizon": [3]}).fit(demos)  # before any fit


# --------------------------------------------------------------------------------------------------
# cross-validation against hand-made folds


def test_loo_scores_are_the_held_out_demos_reproduced_in_their_own_environment(sc, demos):
    model = tiny(sc)
    cv = ms.cross_validate(model, demos, cv="loo", return_models=True)
    keys = {"test_score", "fit_time", "score_time", "test_mse_r", "test_pr", "train", "test", "models"}
    assert set(cv) >= keys
    assert cv["test_score"].shape == (5,) and np.all(cv["fit_time"] > 0) and np.all(cv["score_time"] > 0)
    np.testing.assert_array_equal(cv["test_score"], -cv["test_mse_r"])
    assert not model.is_fitted  # the folds fit copies
    for i in (0, 3):  # two folds by hand: fit on the others, reproduce demo i from its own start to its goal
        d = demos[i]
        ref = tiny(sc).fit([demos[j] for j in range(5) if j != i])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", lfd.LfdWarning)
            path = ref.reproduce(start=d.points[0], goal=d.points[-1], obstacles=list(d.obstacles))
        assert path.shape == (40, 2) and d.points.shape == (120, 2)  # resampled to the demo's own T
        x = _interp(path, 120)
        nominal = _interp(ref.nominal_for(d.points[0], d.points[-1]), 120)
        mse_r = np.mean(np.sum((d.points - x) ** 2, axis=1))
        mse_av = np.mean(np.sum((d.points - nominal) ** 2, axis=1))
        assert cv["test_mse_r"][i] == pytest.approx(mse_r, rel=1e-12, abs=0)
        assert cv["test_pr"][i] == pytest.approx((mse_av - mse_r) / mse_av * 100, rel=1e-10, abs=1e-10)
        np.testing.assert_array_equal(cv["models"][i].nominal_, ref.nominal_)
    # a held-out demo is reproduced worse than the training demos are, but far better than chance
    assert 0 < np.mean(cv["test_mse_r"]) < 1e-3


def test_pr_and_callable_scorings_agree_with_mse_r(sc, demos):
    folds = [([0, 1, 2], [3, 4]), ([2, 3, 4], [0, 1])]
    a = ms.cross_validate(tiny(sc), demos, cv=folds, scoring="pr")
    np.testing.assert_array_equal(a["test_score"], a["test_pr"])
    def neg_mse(m, held):
        return -ms.held_out_scores(m, held)["mse_r"].mean()

    b = ms.cross_validate(tiny(sc), demos, cv=folds, scoring=neg_mse)
    np.testing.assert_array_equal(b["test_score"], -a["test_mse_r"])
    assert np.all(np.isnan(b["test_mse_r"]))
    # the same folds scored by the scorer function (the fold's mean over its two demos)
    c = ms.cross_validate(tiny(sc), demos, cv=folds, scoring=ms.mse_r_scorer)
    np.testing.assert_array_equal(c["test_score"], -a["test_mse_r"])


def test_a_failing_fold_scores_error_score(sc, demos):
    m = tiny(sc, n_components=400)  # more components than the 5 x 40 points minus 4: the fit fails
    with pytest.warns(RuntimeWarning, match="2 of 2 folds failed"):
        r = ms.cross_validate(m, demos, cv=2, error_score=np.nan)
    assert np.all(np.isnan(r["test_score"]))
    with pytest.raises((ValueError, lfd.LfdError)):
        ms.cross_validate(m, demos, cv=2)


# --------------------------------------------------------------------------------------------------
# grid search on three backends


GRID = {"n_components": [2, 3], "dmp__formulation": ["invariant", "2013"]}


@pytest.fixture(scope="module")
def serial_search(sc, demos):
    return ms.GridSearch(tiny(sc), GRID, cv=2, seed=3).fit(demos)


def test_grid_search_picks_the_best_mean_and_refits_it(sc, demos, serial_search):
    s = serial_search
    assert isinstance(s.results_, list) and len(s.results_) == 4 and s.n_splits_ == 2
    means = [r["mean_score"] for r in s.results_]
    assert s.best_index_ == int(np.argmax(means)) and s.best_score_ == max(means)
    assert s.best_params_ == ms.parameter_grid(GRID)[s.best_index_]
    assert sorted(r["rank"] for r in s.results_) == [1, 2, 3, 4]
    for r, params in zip(s.results_, ms.parameter_grid(GRID)):
        assert r["params"] == params and r["scores"].shape == (2,) and r["fit_time"].shape == (2,)
        assert r["mean_score"] == pytest.approx(np.mean(r["scores"]), rel=1e-15)
        assert r["std_score"] == pytest.approx(np.std(r["scores"]), rel=1e-12, abs=1e-300)
        assert r["mean_mse_r"] == pytest.approx(-r["mean_score"], rel=1e-15)
    # each candidate's folds are cross_validate's folds with the same seed
    cv = ms.cross_validate(ms.with_params(tiny(sc), s.results_[1]["params"]), demos, cv=2, seed=3)
    np.testing.assert_array_equal(cv["test_score"], s.results_[1]["scores"])
    ref = ms.with_params(tiny(sc), s.best_params_).fit(demos)
    np.testing.assert_array_equal(s.best_model_.reproduce(), ref.reproduce())
    table = s.format_results()
    assert table.splitlines()[0].split()[:3] == ["rank", "mean", "score"] and "dmp__formulation" in table
    assert len(table.splitlines()) == 5


def test_threads_backend_gives_the_serial_scores(sc, demos, serial_search):
    calls = []
    s = ms.GridSearch(tiny(sc), GRID, cv=2, seed=3, backend="threads", n_jobs=2).fit(
        demos, callback=lambda done, total: calls.append((done, total))
    )
    assert calls == [(i, 8) for i in range(1, 9)]
    for a, b in zip(serial_search.results_, s.results_):
        np.testing.assert_allclose(b["scores"], a["scores"], rtol=1e-12, atol=0)
    assert s.best_params_ == serial_search.best_params_


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    if not RAY:
        pytest.skip("LFD_TEST_RAY=0")
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    if started:
        ray.shutdown()


def test_ray_backend_gives_the_serial_scores_and_pickled_models(sc, demos, serial_search, local_ray):
    s = ms.GridSearch(tiny(sc), GRID, cv=2, seed=3, backend="ray").fit(demos)
    for a, b in zip(serial_search.results_, s.results_):
        np.testing.assert_allclose(b["scores"], a["scores"], rtol=1e-12, atol=0)
    assert s.best_params_ == serial_search.best_params_
    # the fold models come back pickled from the workers and plan as the ones fitted here
    folds = [([0, 1, 2, 3], [4])]
    here = ms.cross_validate(tiny(sc), demos, cv=folds, return_models=True)
    there = ms.cross_validate(tiny(sc), demos, cv=folds, return_models=True, backend="ray", n_jobs=1)
    assert there["test_score"][0] == pytest.approx(here["test_score"][0], rel=1e-12)
    obs = list(demos[4].obstacles)
    np.testing.assert_allclose(there["models"][0].reproduce(obstacles=obs),
                               here["models"][0].reproduce(obstacles=obs), rtol=0, atol=1e-12)  # fmt: skip


def _same_params(a, b) -> bool:
    """Equal settings, nested ones included (``dmp__*``); the nested estimators themselves are
    compared through those, not by identity."""
    def plain(m):
        return {k: v for k, v in m.get_params().items() if not hasattr(v, "get_params")}

    return plain(a) == plain(b)


def test_models_pickle(serial_search, sc):
    m = serial_search.best_model_
    back = pickle.loads(pickle.dumps(m))
    obs = [lfd.Obstacle([0.13, 0.01], "marker")]
    np.testing.assert_array_equal(back.reproduce(obstacles=obs), m.reproduce(obstacles=obs))
    assert _same_params(back, m)
    unfitted = pickle.loads(pickle.dumps(tiny(sc)))
    assert not unfitted.is_fitted and _same_params(unfitted, tiny(sc))


# --------------------------------------------------------------------------------------------------
# scikit-learn's own cross_val_score and GridSearchCV


def _sklearn_models(sc):
    models = [ms.TaskEstimator(tiny(sc))]
    if ms._has_contract(tiny(sc)):  # TaskModel with scikit-learn's contract (issue 11)
        models.append(tiny(sc))
    return models


def test_sklearn_cross_val_score_matches_cross_validate(sc, demos):
    from sklearn.model_selection import KFold, cross_val_score

    kf = KFold(2, shuffle=True, random_state=0)
    ours = ms.cross_validate(tiny(sc), demos, cv=kf)["test_score"]
    for est in _sklearn_models(sc):
        for x in (demos, ms.demos_array(demos)):
            theirs = cross_val_score(est, x, scoring=ms.mse_r_scorer, cv=kf)
            np.testing.assert_array_equal(theirs, ours)


def test_sklearn_grid_search_cv_matches_grid_search(sc, demos):
    from sklearn.model_selection import GridSearchCV, KFold

    kf = KFold(2, shuffle=True, random_state=0)
    grid = {"exclude_radius": [0.0, 0.02]}
    ours = ms.GridSearch(tiny(sc), grid, cv=kf).fit(demos)
    gs = GridSearchCV(ms.TaskEstimator(tiny(sc)), {"model__exclude_radius": grid["exclude_radius"]},
                      scoring=ms.mse_r_scorer, cv=kf)  # fmt: skip
    gs.fit(demos)
    for i in range(2):
        theirs = [gs.cv_results_[f"split{f}_test_score"][i] for f in range(2)]
        np.testing.assert_array_equal(theirs, ours.results_[i]["scores"])
    assert gs.best_params_ == {"model__exclude_radius": ours.best_params_["exclude_radius"]}
    np.testing.assert_array_equal(gs.best_estimator_.model_.reproduce(), ours.best_model_.reproduce())


def test_task_estimator_params():
    from sklearn.base import clone

    est = ms.TaskEstimator(lfd.TaskModel(n_components=2, dmp=lfd.DMP(formulation="invariant"), mpc=lfd.MPC()))
    p = est.get_params()
    assert p["model__n_components"] == 2 and p["model__dmp__formulation"] == "invariant"
    est.set_params(model__mpc__horizon=7, model__n_components=3)
    assert est.model.mpc.horizon == 7 and est.model.n_components == 3
    c = clone(est)
    assert c is not est and c.model is not est.model and _same_params(c.model, est.model)
    with pytest.raises(ValueError, match="no setting"):
        est.set_params(n_components=2)


# --------------------------------------------------------------------------------------------------
# lfd tune


def test_cli_tune(tmp_path, demos):
    io.save_demos(tmp_path / "demos.json", demos)
    base = {"n_samples": 40, "max_iter": 3, "n_threads": 1, "mpc__d_bounds": [-0.02, 0.02]}
    grid = {"grid": {"n_components": [2, 3]}, "model": base}
    (tmp_path / "grid.json").write_text(json.dumps(grid))
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "lfd.cli", "tune", str(tmp_path / "demos.json"),
           "--grid", str(tmp_path / "grid.json"), "--cv", "2", "--backend", "threads",
           "-o", str(tmp_path / "model.json")]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert "2 candidates x 2 folds" in out and "best: {'n_components':" in out and "rank" in out
    # the progress bar: not a terminal, so a few lines (the first fit, each quarter), not one per fit
    bar = [ln for ln in res.stderr.splitlines() if ln.startswith("tune [")]
    assert 1 <= len(bar) <= 4 and bar[-1].startswith("tune [########################] fit 4/4"), res.stderr
    # the saved model is the best candidate refitted on all demos
    search = ms.GridSearch(
        ms.with_params(lfd.TaskModel(dmp=lfd.DMP(formulation="invariant"), mpc=lfd.MPC()), grid["model"]),
        grid["grid"], cv=2
    ).fit(demos)
    assert f"best: {search.best_params_}" in out
    saved = lfd.TaskModel.load(tmp_path / "model.json")
    np.testing.assert_array_equal(saved.reproduce(), search.best_model_.reproduce())
    # a bad grid is one error line
    (tmp_path / "bad.json").write_text(json.dumps({"horizon": [3]}))
    res = subprocess.run(cmd[:6] + [str(tmp_path / "bad.json"), "-o", str(tmp_path / "m2.json")],
                         capture_output=True, text=True, env=env, timeout=120)  # fmt: skip
    assert res.returncode == 1 and res.stderr.startswith("lfd: error: ") and "horizon" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


class _Inner:
    def __init__(self, a=1, b=2):
        self.a, self.b = a, b


class _Outer:
    """An estimator with scikit-learn's contract holding an object without set_params."""

    def __init__(self, x=0, inner=None):
        self.x, self.inner = x, inner

    def get_params(self, deep=True):
        return {"x": self.x, "inner": self.inner}

    def set_params(self, **params):
        for k, v in params.items():
            assert "__" not in k, k
            setattr(self, k, v)
        return self


def test_with_params_on_an_estimator_with_set_params():
    o = _Outer(1, _Inner(3, 4))
    m = ms.with_params(o, {"x": 5, "inner__b": 9})
    assert (m.x, m.inner.a, m.inner.b) == (5, 3, 9)
    assert (o.x, o.inner.b) == (1, 4) and m.inner is not o.inner
