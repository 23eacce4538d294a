r"""Settings chosen from the demos: scikit-learn's cross-validation and grid search over demos.

A user with a few demonstrations does not know which number of components, exclusion radius, DMP
form or MPC horizon suits the task. Cross-validation over demos answers it: split the demos
:math:`\mathcal D` into folds :math:`(\mathcal D \setminus V_f,\ V_f)`, fit a model on the
training part and score it on the held-out demos.

A :class:`lfd.TaskModel` is a scikit-learn estimator (``get_params``, ``set_params`` with nested
``<part>__<name>`` settings, ``fit(demos)``), so scikit-learn's own
:func:`sklearn.model_selection.cross_validate` and :class:`sklearn.model_selection.GridSearchCV`
take it, the demos being ``X`` (:func:`demos_array`) and there being no ``y``. lfd adds what is
specific to demos: the scorers, the K-fold split of the demos and the backends;
:func:`cross_validate` and :func:`grid_search` wire them together (``lfd tune`` runs the latter).

Scores of a fold
----------------
The fitted model :math:`M_f` scores the held-out demos itself (:meth:`lfd.TaskModel.score`
with ``start="demo"``: each demo reproduced from its own first point to its own last point,
section V's :math:`\mathrm{MSE}_{R,d}` and :math:`Pr_d` per demo :math:`d \in V_f`, the one
definition of the scores). A fold's scores are, as in scikit-learn, *greater is better*:

.. math::

    \mathrm{neg\_mse\_r}_f = -\frac{1}{|V_f|} \sum_{d \in V_f} \mathrm{MSE}_{R,d},
    \qquad
    \mathrm{pr}_f = \frac{1}{|V_f^O|} \sum_{d \in V_f^O} Pr_d

with :math:`V_f^O` the held-out demos with obstacles (:math:`Pr` measures the obstacle response;
``pr`` is NaN for a fold without such a demo). :func:`scores` returns both (scikit-learn's
multi-metric scoring), :func:`mse_r_scorer` and :func:`pr_scorer` one each. :class:`lfd.LfdWarning`
(a held-out start beyond the training demos' coverage, a missed goal) is silenced while scoring:
extrapolating a little is what a held-out demo asks.

Folds
-----
``cv="loo"``: one fold per demo (scikit-learn's ``LeaveOneOut``). ``cv=k``: :class:`DemoKFold`,
k folds of a permutation of the demos drawn with ``numpy.random.default_rng(seed)``, sizes
differing by at most one (:func:`numpy.array_split`), indices sorted within each fold. Any
scikit-learn splitter or iterable of ``(train, test)`` index arrays is used as given.

Backends
--------
Every (candidate, fold) pair is one independent fit and score, run by joblib (:func:`parallel`):
``"serial"`` one after the other, ``"threads"`` joblib's threads (every fit and plan releases the
GIL), ``"ray"`` Ray's joblib backend (``ray.util.joblib``; ``pip install 'lfd[ray]'``): without a
running Ray a local one is started (``num_cpus=n_jobs`` when given); for a cluster call
``ray.init(address="auto")`` first. Every fit is deterministic (the model's ``seed``), so the
scores are the same on every backend. Inside a task the model's own ``n_threads`` applies: with
several tasks at once, ``n_threads=1`` avoids oversubscribing the cores.
"""

from __future__ import annotations

import contextlib
import math
import numbers
import threading
import warnings

import numpy as np

from .demo import Demo
from .task import LfdWarning

__all__ = ["cross_validate", "grid_search", "scores", "mse_r_scorer", "pr_scorer", "demos_array",
           "DemoKFold", "folds", "parallel", "format_results", "BACKENDS", "SCORINGS"]  # fmt: skip

#: The backends of :func:`parallel`.
BACKENDS = ("serial", "threads", "ray")
#: The named scorings of :func:`grid_search`, and the key of each in :func:`scores`.
SCORINGS = {"mse_r": "neg_mse_r", "pr": "pr"}


def demos_array(demos) -> np.ndarray:
    """The demos as an object array, which scikit-learn indexes as ``X[train]``.

    Parameters
    ----------
    demos : sequence of lfd.Demo, length D

    Returns
    -------
    ndarray of object, shape (D,)
    """
    if isinstance(demos, Demo):
        raise TypeError("`demos` must be a list of lfd.Demo, got a single Demo")
    try:
        items = list(demos)
    except TypeError:
        raise TypeError(f"`demos` must be a list of lfd.Demo, got {type(demos).__name__}") from None
    for d in items:
        if not isinstance(d, Demo):
            raise TypeError(f"`demos` must hold lfd.Demo objects, got {type(d).__name__}")
    if not items:
        raise ValueError("`demos` is empty")
    out = np.empty(len(items), dtype=object)
    out[:] = items
    return out


def scores(model, demos, y=None) -> dict:
    """A fitted model's fold scores on held-out demos (see the module): scikit-learn's multi-metric scorer.

    Parameters
    ----------
    model : lfd.TaskModel
        Fitted (on the fold's training demos).
    demos : sequence of lfd.Demo, length D
        The held-out demos (a list or :func:`demos_array`'s array).
    y : None
        Ignored (scikit-learn's scorer signature).

    Returns
    -------
    dict
        ``neg_mse_r``: minus the mean of ``model.score(demos, start="demo")["mse_r"]`` (D,);
        ``pr``: the mean of its ``pr`` over the demos with obstacles (NaN if none has one).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LfdWarning)
        s = model.score(list(demos), start="demo")
    pr = np.asarray(s["pr"], dtype=float)
    pr = pr[~np.isnan(pr)]
    return {"neg_mse_r": -float(np.mean(s["mse_r"])), "pr": float(np.mean(pr)) if pr.size else math.nan}


def mse_r_scorer(model, demos, y=None) -> float:
    r"""Minus the mean :math:`\mathrm{MSE}_R` of a fitted model on held-out ``demos`` (a scorer)."""
    return scores(model, demos)["neg_mse_r"]


def pr_scorer(model, demos, y=None) -> float:
    """The mean :math:`Pr` (percent) of a fitted model on the held-out ``demos`` with obstacles
    (a scorer; ValueError if none has one)."""
    pr = scores(model, demos)["pr"]
    if math.isnan(pr):
        raise ValueError("scoring='pr' is undefined: no held-out demo has obstacles (use 'mse_r')")
    return pr


def _int(name: str, value, low: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"`{name}` must be an int, got {type(value).__name__}")
    if value < low:
        raise ValueError(f"`{name}` must be >= {low}, got {value}")
    return int(value)


class DemoKFold:
    """K folds of a permutation of the demos drawn with ``numpy.random.default_rng(seed)``.

    A scikit-learn splitter (``split(X)``, ``get_n_splits()``): fold sizes differ by at most one,
    the indices are sorted within each fold.

    Parameters
    ----------
    n_splits : int
        K >= 2 (and at most the number of demos, checked by :meth:`split`).
    seed : int, default 0
        Seed (>= 0) of the permutation.
    """

    def __init__(self, n_splits: int, seed: int = 0):
        self.n_splits = _int("cv", n_splits, 2)
        self.seed = _int("seed", seed, 0)

    def get_n_splits(self, X=None, y=None, groups=None) -> int:
        return self.n_splits

    def split(self, X, y=None, groups=None):
        n = len(X)
        if self.n_splits > n:
            raise ValueError(f"`cv` must be a number of folds in [2, {n}] (the number of demos), "
                             f"got {self.n_splits}")  # fmt: skip
        idx = np.arange(n)
        for fold in np.array_split(np.random.default_rng(self.seed).permutation(n), self.n_splits):
            fold = np.sort(fold)
            yield np.setdiff1d(idx, fold), fold

    def __repr__(self) -> str:
        return f"DemoKFold(n_splits={self.n_splits}, seed={self.seed})"


def folds(cv="loo", seed: int = 0):
    """The splitter of ``cv``: ``"loo"`` (scikit-learn's LeaveOneOut), an int K
    (:class:`DemoKFold` ``(K, seed)``), or ``cv`` as given (a scikit-learn splitter or an iterable
    of (train, test) index arrays)."""
    if isinstance(cv, str):
        if cv != "loo":
            raise ValueError(f"`cv` must be 'loo', a number of folds or a splitter, got {cv!r}")
        from sklearn.model_selection import LeaveOneOut

        return LeaveOneOut()
    if isinstance(cv, (numbers.Integral, bool, np.bool_, float)):
        return DemoKFold(cv, seed)
    return cv


@contextlib.contextmanager
def parallel(name: str = "serial", n_jobs=None):
    """A context in which scikit-learn's searches run on a backend, :class:`lfd.LfdWarning` silenced.

    Parameters
    ----------
    name : {"serial", "threads", "ray"}, default "serial"
        joblib's ``sequential``, ``threading`` or Ray's backend (``ray.util.joblib``; a local Ray
        is started when none is running).
    n_jobs : int, optional
        Workers (>= 1; default: every CPU, or the Ray cluster's). Ignored by ``"serial"``; with
        ``n_jobs=1`` joblib runs the fits in this process whatever the backend.
    """
    import joblib

    if not isinstance(name, str) or name not in BACKENDS:
        raise ValueError(f"`backend` must be one of {', '.join(BACKENDS)}, got {name!r}")
    if n_jobs is not None:
        n_jobs = _int("n_jobs", n_jobs, 1)
    if name == "ray":
        try:
            import ray
            from ray.util.joblib import register_ray
        except ImportError:
            raise ImportError("backend='ray' needs ray: pip install 'lfd[ray]'") from None
        if not ray.is_initialized():
            ray.init(include_dashboard=False, **({} if n_jobs is None else {"num_cpus": n_jobs}))
        register_ray()
    kind = {"serial": "sequential", "threads": "threading", "ray": "ray"}[name]
    jobs = 1 if name == "serial" else n_jobs or -1
    with warnings.catch_warnings(), joblib.parallel_backend(kind, n_jobs=jobs):
        warnings.simplefilter("ignore", LfdWarning)
        yield


def cross_validate(model, demos, cv="loo", scoring=scores, backend: str = "serial", n_jobs=None,
                   seed: int = 0, error_score="raise", return_models: bool = False) -> dict:  # fmt: skip
    """Cross-validate ``model`` over ``demos`` (scikit-learn's ``cross_validate``).

    Parameters
    ----------
    model : lfd.TaskModel
        The settings to score (unfitted; each fold fits a clone).
    demos : sequence of lfd.Demo, length D
    cv : "loo", int or splitter, default "loo"
        See :func:`folds`.
    scoring : callable, default :func:`scores`
        Any scikit-learn scoring.
    backend, n_jobs
        See :func:`parallel`.
    seed : int, default 0
        Seed of the K-fold permutation.
    error_score : "raise" or float, default "raise"
        scikit-learn's: a failing fold raises, or scores this number.
    return_models : bool, default False
        Also return the fitted fold models (``estimator``).

    Returns
    -------
    dict of arrays, shape (F,) for F folds
        ``test_neg_mse_r``, ``test_pr`` (with :func:`scores`), ``fit_time``, ``score_time``
        (seconds) and ``estimator`` with ``return_models``.
    """
    from sklearn import model_selection

    x = demos_array(demos)
    with parallel(backend, n_jobs):
        return model_selection.cross_validate(model, x, cv=folds(cv, seed), scoring=scoring,
                                              error_score=error_score,
                                              return_estimator=return_models)  # fmt: skip


class _Reporting:
    """A scorer that calls ``callback(done, total)`` after each score in this process (a pickled
    copy, in a Ray worker, reports nothing)."""

    def __init__(self, scorer, callback, total: int):
        self.scorer, self.callback, self.total, self.done = scorer, callback, total, 0
        self._lock = threading.Lock()

    def __call__(self, model, demos, y=None):
        out = self.scorer(model, demos, y)
        if self.callback is not None:
            with self._lock:
                self.done += 1
                self.callback(self.done, self.total)
        return out

    def __getstate__(self):
        return {"scorer": self.scorer, "callback": None, "total": self.total, "done": 0}

    def __setstate__(self, state):
        self.__dict__.update(state, _lock=threading.Lock())


def grid_search(model, param_grid, demos, cv="loo", scoring="mse_r", backend: str = "serial", n_jobs=None,
                seed: int = 0, error_score=math.nan, refit: bool = True, callback=None):  # fmt: skip
    """Every candidate of ``param_grid`` cross-validated over ``demos``; the best refitted.

    Parameters
    ----------
    model : lfd.TaskModel
        The base settings (unfitted; every candidate is a clone with its settings).
    param_grid : dict or list of dicts
        scikit-learn's ``{setting: [values]}``, nested settings as ``<part>__<name>``.
    demos : sequence of lfd.Demo, length D
    cv, seed
        See :func:`folds`; every candidate uses the same folds.
    scoring : "mse_r", "pr" or callable, default "mse_r"
        What the best maximises: :func:`scores`' ``neg_mse_r`` or ``pr``, or a scikit-learn scorer.
    backend, n_jobs
        See :func:`parallel`.
    error_score : float, default nan
        The score of a failing (candidate, fold).
    refit : bool, default True
        Fit the best candidate on all demos (``best_estimator_``).
    callback : callable, optional
        ``callback(done, total)`` after each fold scored in this process (serial, threads).

    Returns
    -------
    sklearn.model_selection.GridSearchCV
        Fitted: ``cv_results_`` (``mean_test_neg_mse_r``, ``split0_test_pr``, ... per candidate),
        ``best_index_``, ``best_params_``, ``best_score_``, ``best_estimator_``.
    """
    from sklearn.model_selection import GridSearchCV, ParameterGrid

    x = demos_array(demos)
    if isinstance(scoring, str):
        if scoring not in SCORINGS:
            raise ValueError(f"`scoring` must be one of {', '.join(SCORINGS)} or a callable, got {scoring!r}")
        if scoring == "pr" and not any(d.obstacles for d in x):
            raise ValueError("`scoring`: 'pr' is undefined: no demo has obstacles (use 'mse_r')")
        scorer, key = scores, SCORINGS[scoring]
    elif callable(scoring):
        scorer, key = scoring, True
    else:
        raise TypeError(f"`scoring` must be 'mse_r', 'pr' or a callable, got {type(scoring).__name__}")
    if not isinstance(refit, (bool, np.bool_)):
        raise TypeError(f"`refit` must be a bool, got {type(refit).__name__}")
    splitter = folds(cv, seed)
    if callback is not None:
        scorer = _Reporting(scorer, callback, len(ParameterGrid(param_grid)) * splitter.get_n_splits(x))
    search = GridSearchCV(model, param_grid, scoring=scorer, cv=splitter, refit=key if refit else False,
                          error_score=error_score)  # fmt: skip
    with parallel(backend, n_jobs):
        return search.fit(x)


def format_results(search, unit: str = "units") -> str:
    """A fitted :func:`grid_search`'s candidates as a text table, best first.

    Columns: rank, mean score and its spread over the folds, mean MSE_R (in ``unit`` squared, the
    demos' length unit), mean Pr, mean fit time, the settings.
    """
    r = search.cv_results_
    key = search.refit if isinstance(search.refit, str) else "score"
    key = "neg_mse_r" if key == "score" and "rank_test_neg_mse_r" in r else key
    names = list(dict.fromkeys(k for p in r["params"] for k in p))
    head = ["rank", "mean score", "std", f"MSE_R [{unit}^2]", "Pr %", "fit s", *names]
    rows = []
    for i in np.argsort(r[f"rank_test_{key}"], kind="stable"):
        mse = f"{-r['mean_test_neg_mse_r'][i]:.4g}" if "mean_test_neg_mse_r" in r else ""
        pr = f"{r['mean_test_pr'][i]:.1f}" if "mean_test_pr" in r else ""
        values = (r["params"][i].get(k, "") for k in names)
        rows.append([str(r[f"rank_test_{key}"][i]), f"{r[f'mean_test_{key}'][i]:.6g}",
                     f"{r[f'std_test_{key}'][i]:.3g}", mse, pr, f"{r['mean_fit_time'][i]:.2f}",
                     *(f"{v:g}" if isinstance(v, float) else str(v) for v in values)])  # fmt: skip
    widths = [max(len(h), *(len(c[j]) for c in rows)) for j, h in enumerate(head)]
    fmt = "  ".join(f"{{:>{w}}}" for w in widths)
    return "\n".join([fmt.format(*head), *(fmt.format(*c) for c in rows)])
