r"""Settings chosen from the demos: cross-validation and grid search, on one machine or a Ray cluster.

A user with a few demonstrations does not know which number of components, exclusion radius, DMP
form or MPC horizon suits the task. Cross-validation over demos answers it: split the demos
:math:`\mathcal D` into folds :math:`(\mathcal D \setminus V_f,\ V_f)`, fit a model on the
training part, reproduce every held-out demo in its own environment and score the reproduction.

Scores of a held-out demo
-------------------------
For a demo :math:`d \in V_f` with points :math:`x_{d,1..T_d}` and obstacles :math:`O_d`, the model
:math:`M_f` fitted on :math:`\mathcal D \setminus V_f` reproduces it from the demo's own start and
goal around its own obstacles, and the path is resampled to the demo's own number of samples
:math:`T_d` (linear interpolation in normalised time; no resampling when :math:`T_d` is the
model's T):

.. math::

    x^R_d = \mathrm{resample}_{T_d}\bigl(M_f.\mathrm{reproduce}(x_{d,1},\ x_{d,T_d},\ O_d)\bigr),
    \qquad
    x^N_d = \mathrm{resample}_{T_d}\bigl(M_f.\mathrm{nominal\_for}(x_{d,1},\ x_{d,T_d})\bigr),

    \mathrm{MSE}_{R,d} = \frac{1}{T_d} \sum_{i=1}^{T_d} \lVert x_{d,i} - x^R_{d,i} \rVert^2,
    \qquad
    Pr_d = \frac{\mathrm{MSE}_{av,d} - \mathrm{MSE}_{R,d}}{\mathrm{MSE}_{av,d}} \times 100

with :math:`\mathrm{MSE}_{av,d}` the same mean for :math:`x^N_d` (:func:`lfd.metrics.mse_r`,
:func:`lfd.metrics.mse_av`, :func:`lfd.metrics.precision`). A fold's score is, as in
scikit-learn, *greater is better*:

- ``scoring="mse_r"``: :math:`-\frac{1}{|V_f|} \sum_{d \in V_f} \mathrm{MSE}_{R,d}` (the negated
  mean, like scikit-learn's ``neg_mean_squared_error``; :func:`mse_r_scorer`),
- ``scoring="pr"``: :math:`\frac{1}{|V_f|} \sum_{d \in V_f} Pr_d` (:func:`pr_scorer`),
- a callable ``scoring(model, demos) -> float`` (a scikit-learn scorer ``(estimator, X, y)``
  works too).

With a string scoring the fold's mean :math:`\mathrm{MSE}_R` and :math:`Pr` are reported as well
(``test_mse_r``, ``test_pr``). :class:`lfd.LfdWarning` (a held-out start beyond the training demos'
coverage, a missed goal) is silenced while scoring: extrapolating a little is what a held-out demo
asks.

Folds
-----
``cv="loo"``: one fold per demo (leave one out). ``cv=k``: k folds of a permutation of the demos
drawn with ``seed`` (``numpy.random.default_rng(seed)``), sizes differing by at most one
(:func:`numpy.array_split`), indices sorted within each fold. A scikit-learn splitter (an object
with ``split(X)``, e.g. ``KFold(5, shuffle=True, random_state=0)``) or an iterable of
``(train, test)`` index arrays is used as given.

Grid search
-----------
:class:`GridSearch` scores every candidate (every combination of ``param_grid``'s values) on the
same folds; the candidate's score is the mean over folds, its spread the population standard
deviation (``ddof=0``, as scikit-learn). The best candidate has the highest mean (ties: the first
in grid order); ``best_model_`` is it refitted on all demos.

Backends
--------
Every (candidate, fold) pair is one independent task: fit then score.

- ``"serial"``: one after the other in this process.
- ``"threads"``: a :class:`concurrent.futures.ThreadPoolExecutor` of ``n_jobs`` threads (default:
  the number of CPUs); every fit and plan releases the GIL.
- ``"ray"``: each task a ``ray.remote`` task (``pip install 'lfd[ray]'``); the model, its settings
  and the scorer travel pickled, the demos once through ``ray.put``, and the scores (and with
  ``return_models`` the fitted models) come back pickled. Without a running Ray, ``ray.init()``
  starts a local one (``num_cpus=n_jobs`` when given); to use a cluster call
  ``ray.init(address="auto")`` first. ``n_jobs`` caps the tasks in flight.

Every task is deterministic (the model's ``seed``), so the scores are the same on every backend.
Inside a task the model's own ``n_threads`` applies: with several tasks at once, ``n_threads=1``
avoids oversubscribing the cores.

Settings
--------
Settings are the model's constructor arguments; nested ones use scikit-learn's ``<arg>__<name>``
(``dmp__formulation``, ``mpc__horizon``). A model with ``set_params`` (scikit-learn's estimator
contract) is configured with it; otherwise (a :class:`lfd.TaskModel` before the contract) a
candidate is built as ``type(model)(**arguments)`` from the attributes named by the constructor's
signature, and a nested setting rebuilds that argument the same way (e.g. a new
``lfd.DMP(**its arguments, formulation=...)``).
"""

from __future__ import annotations

import contextlib
import copy
import inspect
import itertools
import math
import numbers
import os
import time
import warnings
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from typing import Callable, Optional, Sequence

import numpy as np

from . import metrics
from .demo import Demo
from .task import LfdWarning, TaskModel

__all__ = [
    "cross_validate",
    "GridSearch",
    "TaskEstimator",
    "mse_r_scorer",
    "pr_scorer",
    "held_out_scores",
    "demos_array",
    "parameter_grid",
    "with_params",
    "BACKENDS",
    "SCORINGS",
]

#: The backends of :func:`cross_validate` and :class:`GridSearch`.
BACKENDS = ("serial", "threads", "ray")
#: The named scorings.
SCORINGS = ("mse_r", "pr")


# --------------------------------------------------------------------------------------------------
# settings: cloning and configuring a model


def _has_contract(obj) -> bool:
    """Whether ``obj`` has scikit-learn's estimator contract (``get_params(deep=...)``, ``set_params``)."""
    if not hasattr(obj, "set_params") or not hasattr(obj, "get_params"):
        return False
    try:
        obj.get_params(deep=False)
    except TypeError:
        return False
    return True


def _init_args(obj) -> dict:
    """The constructor's arguments of ``obj``: ``get_params(deep=False)`` or the attributes named
    by the constructor's signature."""
    if _has_contract(obj):
        return dict(obj.get_params(deep=False))
    sig = inspect.signature(type(obj).__init__)
    names = [
        n for n, p in sig.parameters.items()
        if n != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    ]  # fmt: skip
    missing = [n for n in names if not hasattr(obj, n)]
    if missing:
        raise TypeError(
            f"cannot clone {type(obj).__name__}: it neither has get_params(deep=...) nor stores the "
            f"constructor's argument(s) {', '.join(missing)} as attributes"
        )
    return {n: getattr(obj, n) for n in names}


def _copy_param(v):
    if hasattr(v, "get_params") and not isinstance(v, type):
        return _clone(v)
    return copy.deepcopy(v)


def _clone(model):
    """An unfitted copy of ``model`` with the same settings: ``type(model)(**arguments)``."""
    return type(model)(**{k: _copy_param(v) for k, v in _init_args(model).items()})


def with_params(obj, params: dict):
    """An unfitted copy of ``obj`` (e.g. a :class:`lfd.TaskModel`) with ``params`` changed.

    ``params`` maps constructor arguments (``"n_components"``) or nested ones
    (``"dmp__formulation"``, ``"mpc__horizon"``) to values; ``obj`` itself is unchanged. With
    ``set_params`` (scikit-learn's contract) it is ``clone(obj).set_params(**params)``.
    """
    if not params:
        return _clone(obj)
    if _has_contract(obj):
        out = _clone(obj)
        args = _init_args(out)
        direct, rebuilt = {}, {}
        for key, value in params.items():
            head, sep, rest = key.partition("__")
            inner = args.get(head)
            if sep and isinstance(inner, (numbers.Number, str, bytes, tuple, list, dict)):
                raise ValueError(
                    f"`param_grid`: {head!r} of {type(obj).__name__} is {inner!r}, not an object with "
                    f"settings; {key!r} cannot be set"
                )
            if sep and inner is not None and not hasattr(inner, "set_params"):
                rebuilt.setdefault(head, {})[rest] = value  # a nested object without set_params
            else:
                direct[key] = value
        for head, sub in rebuilt.items():
            direct[head] = with_params(args[head], sub)
        out.set_params(**direct)
        return out
    args = _init_args(obj)
    top, nested = {}, {}
    for key, value in params.items():
        head, sep, rest = key.partition("__")
        if head not in args:
            raise ValueError(
                f"`param_grid`: {type(obj).__name__} has no setting {head!r} (valid: {', '.join(args)})"
            )
        if sep:
            nested.setdefault(head, {})[rest] = value
        else:
            top[head] = value
    for head in nested:
        if head in top:
            raise ValueError(f"`param_grid`: {head!r} and {head}__... given together")
    out = {k: _copy_param(v) for k, v in args.items()}
    out.update(top)
    for head, sub in nested.items():
        inner = out[head]
        if inner is None or isinstance(inner, (numbers.Number, str, bytes, tuple, list, dict)):
            raise ValueError(
                f"`param_grid`: {head!r} of {type(obj).__name__} is {inner!r}, not an object with settings; "
                f"give {head!r} itself"
            )
        out[head] = with_params(inner, sub)
    return type(obj)(**out)


def parameter_grid(param_grid) -> list:
    """The candidates of ``param_grid``: a list of settings dicts, in grid order.

    ``param_grid`` is a dict ``{setting: [values]}`` (every combination, the last setting varying
    fastest) or a list of such dicts (their candidates one after the other).
    """
    grids = [param_grid] if isinstance(param_grid, dict) else param_grid
    if isinstance(grids, (str, bytes)) or not isinstance(grids, Sequence):
        raise TypeError(f"`param_grid` must be a dict or a list of dicts, got {type(param_grid).__name__}")
    out = []
    for g in grids:
        if not isinstance(g, dict):
            raise TypeError(f"`param_grid` must be a dict or a list of dicts, got an item {type(g).__name__}")
        keys = list(g)
        values = []
        for k in keys:
            if not isinstance(k, str):
                raise TypeError(f"`param_grid`: setting names must be str, got {k!r}")
            v = g[k]
            if isinstance(v, (str, bytes, dict)) or not isinstance(v, (Sequence, np.ndarray)):
                raise TypeError(
                    f"`param_grid`: the values of {k!r} must be a list, got {type(v).__name__} (wrap one "
                    f"value as [{v!r}])"
                )
            if len(v) == 0:
                raise ValueError(f"`param_grid`: {k!r} has no values")
            values.append(list(v))
        out.extend(dict(zip(keys, combo)) for combo in itertools.product(*values))
    if not out:
        raise ValueError("`param_grid` is empty")
    return out


# --------------------------------------------------------------------------------------------------
# scores


def _resample(path: np.ndarray, n: int) -> np.ndarray:
    """``path`` (T, p) at ``n`` samples, linear in normalised time (itself when T = n)."""
    path = np.asarray(path, dtype=float)
    t = path.shape[0]
    if t == n:
        return path
    src, dst = np.linspace(0.0, 1.0, t), np.linspace(0.0, 1.0, n)
    return np.column_stack([np.interp(dst, src, path[:, j]) for j in range(path.shape[1])])


def held_out_scores(model, demos: Sequence[Demo]) -> dict:
    r"""``{"mse_r", "mse_av", "pr"}`` (arrays (D,)) of a fitted model on held-out demos.

    Each demo is reproduced from its own first point to its own last point around its own
    obstacles, and the path (and the DMP-carried nominal for ``mse_av``) resampled to the demo's
    own number of samples; see the module's equations. ``pr`` is NaN for a demo without
    obstacles (there is no obstacle response to measure). Warns (:class:`lfd.LfdWarning`) as
    :meth:`lfd.TaskModel.reproduce` does.
    """
    demos = _demo_list(demos)
    reps, noms = [], []
    for d in demos:
        start, goal = d.points[0], d.points[-1]
        path = model.reproduce(start=start, goal=goal, obstacles=list(d.obstacles))
        reps.append(_resample(path, d.n_samples))
        noms.append(_resample(model.nominal_for(start, goal), d.n_samples))
    mse_r = metrics.mse_r(reps, demos, per_demo=True)
    mse_av = metrics.mse_av(noms, demos, per_demo=True)
    # Pr measures the obstacle response: undefined (NaN) for a demo without obstacles
    pr = np.where([len(d.obstacles) > 0 for d in demos], metrics.precision_from_mse(mse_r, mse_av), np.nan)
    return {"mse_r": mse_r, "mse_av": mse_av, "pr": pr}


def _mean_pr(pr) -> float:
    """The mean Pr of the demos where it is defined (those with obstacles); NaN if none is."""
    pr = np.asarray(pr, dtype=float)
    defined = pr[~np.isnan(pr)]
    return float(np.mean(defined)) if defined.size else math.nan


@contextlib.contextmanager
def _quiet():
    """:class:`lfd.LfdWarning` silenced (the filter is process-wide: enter it in one thread only)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LfdWarning)
        yield


def _model_of(estimator):
    """The fitted TaskModel behind ``estimator`` (itself, or a :class:`TaskEstimator`'s ``model_``)."""
    return estimator.model_ if isinstance(estimator, TaskEstimator) else estimator


def mse_r_scorer(estimator, demos, y=None) -> float:
    r"""Minus the mean :math:`\mathrm{MSE}_R` of ``estimator`` (fitted) on held-out ``demos``.

    A scikit-learn scorer (``scoring=mse_r_scorer`` in ``cross_val_score`` or ``GridSearchCV``;
    ``y`` is ignored): greater is better. :class:`lfd.LfdWarning` is silenced.
    """
    with _quiet():
        return -float(np.mean(held_out_scores(_model_of(estimator), _demo_list(demos))["mse_r"]))


def pr_scorer(estimator, demos, y=None) -> float:
    """The mean precision :math:`Pr` (percent) of ``estimator`` (fitted) on held-out ``demos``, over
    the demos with obstacles (ValueError if none has: Pr is undefined without an obstacle)."""
    with _quiet():
        pr = _mean_pr(held_out_scores(_model_of(estimator), _demo_list(demos))["pr"])
    if math.isnan(pr):
        raise ValueError("scoring='pr' is undefined: no held-out demo has obstacles (use 'mse_r')")
    return pr


def _demo_list(demos) -> list:
    if isinstance(demos, Demo):
        raise TypeError("`demos` must be a list of lfd.Demo, got a single Demo")
    try:
        out = list(demos)
    except TypeError:
        raise TypeError(f"`demos` must be a list of lfd.Demo, got {type(demos).__name__}") from None
    for d in out:
        if not isinstance(d, Demo):
            raise TypeError(f"`demos` must hold lfd.Demo objects, got {type(d).__name__}")
    if not out:
        raise ValueError("`demos` is empty")
    return out


def _scoring(scoring):
    if scoring is mse_r_scorer:
        return "mse_r"
    if scoring is pr_scorer:
        return "pr"
    if isinstance(scoring, str):
        if scoring not in SCORINGS:
            raise ValueError(f"`scoring` must be one of {', '.join(SCORINGS)} or a callable, got {scoring!r}")
        return scoring
    if not callable(scoring):
        raise TypeError(f"`scoring` must be 'mse_r', 'pr' or a callable, got {type(scoring).__name__}")
    return scoring


# --------------------------------------------------------------------------------------------------
# folds


def _splits(cv, n: int, seed) -> list:
    """The folds as a list of (train, test) sorted int arrays."""
    if isinstance(cv, str):
        if cv != "loo":
            raise ValueError(f"`cv` must be 'loo', a number of folds or a splitter, got {cv!r}")
        if n < 2:
            raise ValueError(f"`cv='loo'` needs at least 2 demos, got {n}")
        idx = np.arange(n)
        return [(np.delete(idx, i), np.array([i])) for i in range(n)]
    if isinstance(cv, (numbers.Integral, np.integer)) and not isinstance(cv, (bool, np.bool_)):
        k = int(cv)
        if not 2 <= k <= n:
            raise ValueError(f"`cv` must be a number of folds in [2, {n}] (the number of demos), got {k}")
        if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (numbers.Integral, np.integer)):
            raise TypeError(f"`seed` must be an int, got {type(seed).__name__}")
        if seed < 0:
            raise ValueError(f"`seed` must be >= 0, got {seed}")
        perm = np.random.default_rng(int(seed)).permutation(n)
        folds = [np.sort(f) for f in np.array_split(perm, k)]
        idx = np.arange(n)
        return [(np.setdiff1d(idx, f), f) for f in folds]
    if isinstance(cv, (bool, np.bool_, float)):
        raise TypeError(f"`cv` must be 'loo', an int or a splitter, got {type(cv).__name__}")
    if hasattr(cv, "split"):
        pairs = cv.split(_index_column(n))
    else:
        try:
            pairs = iter(cv)
        except TypeError:
            raise TypeError(
                f"`cv` must be 'loo', an int, a splitter with split(X) or (train, test) pairs, "
                f"got {type(cv).__name__}"
            ) from None
    out = []
    for i, pair in enumerate(pairs):
        try:
            train, test = pair
        except (TypeError, ValueError):
            raise TypeError(f"`cv`: fold {i} is not a (train, test) pair") from None
        train, test = np.asarray(train), np.asarray(test)
        for what, a in (("train", train), ("test", test)):
            if a.ndim != 1 or a.size == 0 or a.dtype.kind not in "iu":
                raise ValueError(f"`cv`: fold {i}'s {what} indices must be a non-empty 1-D int array")
            if a.min() < 0 or a.max() >= n:
                raise ValueError(f"`cv`: fold {i}'s {what} indices must be in [0, {n}), got {a.tolist()}")
        out.append((train.astype(np.intp), test.astype(np.intp)))
    if not out:
        raise ValueError("`cv` gave no folds")
    return out


def _index_column(n: int) -> np.ndarray:
    return np.arange(n).reshape(n, 1)


def demos_array(demos) -> np.ndarray:
    """The demos as a 1-D object array (for scikit-learn's indexing: ``X[train]``)."""
    demos = _demo_list(demos)
    out = np.empty(len(demos), dtype=object)
    out[:] = demos
    return out


# --------------------------------------------------------------------------------------------------
# one task: fit on the training demos, score the held-out ones


def _fit_and_score(model, params, demos, train, test, scoring, error_score, return_model) -> dict:
    """Fit ``model`` with ``params`` on ``demos[train]`` and score it on ``demos[test]``."""
    out = {"score": math.nan, "mse_r": math.nan, "pr": math.nan, "fit_time": 0.0, "score_time": 0.0,
           "error": None, "model": None}  # fmt: skip
    t0 = time.perf_counter()
    stage = "fit"
    try:
        m = with_params(model, params)
        m.fit([demos[i] for i in train])
        t1 = time.perf_counter()
        out["fit_time"] = t1 - t0
        stage = "score"
        held = [demos[i] for i in test]
        if isinstance(scoring, str):
            s = held_out_scores(m, held)
            out["mse_r"] = float(np.mean(s["mse_r"]))
            out["pr"] = _mean_pr(s["pr"])
            if scoring == "pr" and math.isnan(out["pr"]):
                raise ValueError("scoring='pr' is undefined: no held-out demo has obstacles (use 'mse_r')")
            out["score"] = -out["mse_r"] if scoring == "mse_r" else out["pr"]
        else:
            out["score"] = float(scoring(m, held))
        out["score_time"] = time.perf_counter() - t1
    except Exception as e:
        if isinstance(error_score, str):  # "raise"
            raise
        out["score"] = float(error_score)
        out["error"] = f"{stage}: {type(e).__name__}: {e}"
        if stage == "fit":
            out["fit_time"] = time.perf_counter() - t0
        return out
    if return_model:
        out["model"] = m
    return out


def _ray_task(model, params, demos, train, test, scoring, error_score, return_model) -> dict:
    """:func:`_fit_and_score` in a Ray worker (one task per thread there: warnings silenced here)."""
    with _quiet():
        return _fit_and_score(model, params, demos, train, test, scoring, error_score, return_model)


_REMOTE = {}


def _ray():
    try:
        import ray
    except ImportError:
        raise ImportError("backend='ray' needs ray: pip install 'lfd[ray]'") from None
    return ray


def ray_task_function():
    """The ``ray.remote`` wrapper of one (candidate, fold) task (created once per process)."""
    ray = _ray()
    if "task" not in _REMOTE:
        _REMOTE["task"] = ray.remote(_ray_task)
    return _REMOTE["task"]


def _check_backend(backend, n_jobs):
    if not isinstance(backend, str) or backend not in BACKENDS:
        raise ValueError(f"`backend` must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if n_jobs is not None:
        if isinstance(n_jobs, (bool, np.bool_)) or not isinstance(n_jobs, (numbers.Integral, np.integer)):
            raise TypeError(f"`n_jobs` must be an int or None, got {type(n_jobs).__name__}")
        if n_jobs < 1:
            raise ValueError(f"`n_jobs` must be >= 1 or None, got {n_jobs}")
        n_jobs = int(n_jobs)
    return backend, n_jobs


def _run_tasks(model, tasks, demos, scoring, error_score, return_model, backend, n_jobs, callback) -> list:
    """Run the (params, train, test) ``tasks``; results in the tasks' order whatever the backend."""
    n = len(tasks)
    results = [None] * n
    done = 0

    def report():
        if callback is not None:
            callback(done, n)

    if backend == "ray":
        ray = _ray()
        if not ray.is_initialized():
            kw = {} if n_jobs is None else {"num_cpus": n_jobs}
            ray.init(include_dashboard=False, **kw)
        remote = ray_task_function()
        demos_ref = ray.put(list(demos))
        model_ref = ray.put(model)
        scoring_ref = ray.put(scoring)
        limit = n if n_jobs is None else n_jobs
        pending, index, nxt = [], {}, 0
        try:
            while nxt < n or pending:
                while nxt < n and len(pending) < limit:
                    params, train, test = tasks[nxt]
                    ref = remote.remote(model_ref, params, demos_ref, train, test, scoring_ref, error_score,
                                        return_model)  # fmt: skip
                    index[ref] = nxt
                    pending.append(ref)
                    nxt += 1
                ready, pending = ray.wait(pending, num_returns=1)
                for ref in ready:
                    results[index.pop(ref)] = ray.get(ref)
                    done += 1
                    report()
        except BaseException:
            for ref in pending:
                ray.cancel(ref)
            raise
        return results

    with _quiet():  # the filter is process-wide: set once here, not in each thread
        if backend == "serial":
            for i, (params, train, test) in enumerate(tasks):
                results[i] = _fit_and_score(model, params, demos, train, test, scoring, error_score,
                                            return_model)  # fmt: skip
                done += 1
                report()
            return results
        workers = n_jobs if n_jobs is not None else (os.cpu_count() or 1)
        pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="lfd-cv")
        try:
            futures = {
                pool.submit(_fit_and_score, model, params, demos, train, test, scoring, error_score,
                            return_model): i
                for i, (params, train, test) in enumerate(tasks)
            }  # fmt: skip
            pending = set(futures)
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in sorted(finished, key=futures.get):
                    results[futures[f]] = f.result()
                    done += 1
                    report()
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
        return results


def _check_error_score(error_score):
    if isinstance(error_score, str):
        if error_score != "raise":
            raise ValueError(f"`error_score` must be 'raise' or a number, got {error_score!r}")
        return error_score
    if isinstance(error_score, (bool, np.bool_)) or not isinstance(error_score, numbers.Real):
        raise TypeError(f"`error_score` must be 'raise' or a number, got {type(error_score).__name__}")
    return float(error_score)


def _check_callback(callback):
    if callback is not None and not callable(callback):
        raise TypeError("`callback` must be callable")
    return callback


def _warn_failures(results, what: str) -> None:
    failed = [r["error"] for r in results if r["error"] is not None]
    if failed:
        warnings.warn(
            f"{len(failed)} of {len(results)} {what} failed and scored `error_score` (first: {failed[0]})",
            RuntimeWarning,
            stacklevel=3,
        )


# --------------------------------------------------------------------------------------------------
# public API


def cross_validate(
    model,
    demos: Sequence[Demo],
    cv="loo",
    scoring="mse_r",
    backend: str = "serial",
    n_jobs: Optional[int] = None,
    seed: int = 0,
    error_score="raise",
    return_models: bool = False,
    callback: Optional[Callable[[int, int], object]] = None,
) -> dict:
    """Cross-validate ``model`` (an unfitted :class:`lfd.TaskModel`) over ``demos``.

    Parameters
    ----------
    model : lfd.TaskModel
        The settings to score; it is not fitted itself (each fold fits a copy).
    demos : sequence of lfd.Demo
    cv : "loo", int or splitter, default "loo"
        Leave one demo out, k folds of a permutation drawn with ``seed``, a scikit-learn splitter
        (``split(X)``) or an iterable of (train, test) index arrays.
    scoring : "mse_r", "pr" or callable, default "mse_r"
        See the module's doc: ``-mean MSE_R`` or ``mean Pr`` of the held-out demos, or
        ``scoring(model, held_out_demos) -> float``; greater is better.
    backend : "serial", "threads" or "ray", default "serial"
    n_jobs : int, optional
        Threads (``"threads"``; default: the number of CPUs) or Ray tasks in flight (``"ray"``;
        default: all).
    seed : int, default 0
        Seed of the k-fold permutation.
    error_score : "raise" or float, default "raise"
        ``"raise"``: a fold whose fit or scoring fails raises. A number: that fold scores it
        (``numpy.nan``, say) and a RuntimeWarning says how many failed.
    return_models : bool, default False
        Also return each fold's fitted model (from Ray: unpickled copies).
    callback : callable, optional
        ``callback(done, total)`` in this thread after each fold.

    Returns
    -------
    dict of arrays, one entry per fold
        ``test_score``, ``fit_time``, ``score_time`` (seconds, measured where the fold ran),
        ``test_mse_r`` and ``test_pr`` (the fold's mean MSE_R and Pr; NaN with a callable
        scoring), ``train`` and ``test`` (lists of index arrays), ``models`` with
        ``return_models``.
    """
    demos = _demo_list(demos)
    scoring = _scoring(scoring)
    backend, n_jobs = _check_backend(backend, n_jobs)
    error_score = _check_error_score(error_score)
    callback = _check_callback(callback)
    splits = _splits(cv, len(demos), seed)
    tasks = [({}, tr, te) for tr, te in splits]
    res = _run_tasks(model, tasks, demos, scoring, error_score, bool(return_models), backend, n_jobs,
                     callback)  # fmt: skip
    _warn_failures(res, "folds")
    out = _table(res)
    out["train"] = [tr for tr, _ in splits]
    out["test"] = [te for _, te in splits]
    if return_models:
        out["models"] = [r["model"] for r in res]
    return out


def _table(results) -> dict:
    return {
        "test_score": np.array([r["score"] for r in results], dtype=float),
        "fit_time": np.array([r["fit_time"] for r in results], dtype=float),
        "score_time": np.array([r["score_time"] for r in results], dtype=float),
        "test_mse_r": np.array([r["mse_r"] for r in results], dtype=float),
        "test_pr": np.array([r["pr"] for r in results], dtype=float),
    }


def _nan_mean_std(a: np.ndarray):
    if np.any(np.isnan(a)):
        return math.nan, math.nan
    return float(np.mean(a)), float(np.std(a))


class GridSearch:
    """Every combination of ``param_grid`` cross-validated over the demos; the best refitted.

    Parameters
    ----------
    model : lfd.TaskModel
        The base settings (unfitted; the candidates are copies with ``param_grid``'s settings).
    param_grid : dict or list of dicts
        ``{setting: [values]}``: top-level constructor arguments (``n_components``,
        ``exclude_radius``, ``dmp``, ``mpc``, ...) or nested ones (``dmp__formulation``,
        ``mpc__horizon``), see :func:`parameter_grid`.
    cv, scoring, backend, n_jobs, seed, error_score
        As :func:`cross_validate`; every candidate uses the same folds.
    refit : bool, default True
        Fit the best candidate on all demos (``best_model_``), in this process.

    Attributes
    ----------
    results_ : list of dict, one per candidate in grid order
        ``params`` (the candidate's settings), ``mean_score``, ``std_score``, ``scores`` (per
        fold, (F,)), ``mean_mse_r``, ``mean_pr`` (means over folds of the folds' means; NaN with a
        callable scoring), ``mse_r`` and ``pr`` (per fold), ``fit_time`` and ``score_time`` (per
        fold, seconds), ``mean_fit_time``, ``rank`` (1 = best; NaN means rank last), ``errors``
        (failed folds' messages).
    best_index_ : int
    best_params_ : dict
    best_score_ : float
        The best candidate's mean score.
    best_model_ : lfd.TaskModel
        The best candidate fitted on all demos (with ``refit``).
    splits_ : list of (train, test) index arrays
    n_splits_ : int
    refit_time_ : float
    """

    def __init__(
        self,
        model,
        param_grid,
        cv="loo",
        scoring="mse_r",
        backend: str = "serial",
        n_jobs: Optional[int] = None,
        seed: int = 0,
        error_score=math.nan,
        refit: bool = True,
    ):
        self.model = model
        self.param_grid = param_grid
        self.cv = cv
        self.scoring = scoring
        self.backend = backend
        self.n_jobs = n_jobs
        self.seed = seed
        self.error_score = error_score
        self.refit = refit

    def get_params(self, deep: bool = True) -> dict:
        return {k: getattr(self, k) for k in ("model", "param_grid", "cv", "scoring", "backend", "n_jobs",
                                               "seed", "error_score", "refit")}  # fmt: skip

    def set_params(self, **params) -> GridSearch:
        valid = self.get_params()
        for k, v in params.items():
            if k not in valid:
                raise ValueError(f"GridSearch has no setting {k!r}")
            setattr(self, k, v)
        return self

    @property
    def n_candidates(self) -> int:
        return len(parameter_grid(self.param_grid))

    def fit(
        self, demos: Sequence[Demo], callback: Optional[Callable[[int, int], object]] = None
    ) -> GridSearch:
        """Score every candidate on every fold, then refit the best on all ``demos``.

        ``callback(done, total)`` runs in this thread after each (candidate, fold) task.
        """
        demos = _demo_list(demos)
        candidates = parameter_grid(self.param_grid)
        scoring = _scoring(self.scoring)
        backend, n_jobs = _check_backend(self.backend, self.n_jobs)
        error_score = _check_error_score(self.error_score)
        callback = _check_callback(callback)
        if not isinstance(self.refit, (bool, np.bool_)):
            raise TypeError(f"`refit` must be a bool, got {type(self.refit).__name__}")
        for params in candidates:  # a bad setting name or value fails here, before any fit
            with_params(self.model, params)
        splits = _splits(self.cv, len(demos), self.seed)
        tasks = [(params, tr, te) for params in candidates for tr, te in splits]
        res = _run_tasks(self.model, tasks, demos, scoring, error_score, False, backend, n_jobs, callback)
        _warn_failures(res, "fits")
        f = len(splits)
        rows = []
        for c, params in enumerate(candidates):
            t = _table(res[c * f:(c + 1) * f])
            mean, std = _nan_mean_std(t["test_score"])
            rows.append({
                "params": params,
                "mean_score": mean,
                "std_score": std,
                "scores": t["test_score"],
                "mean_mse_r": float(np.mean(t["test_mse_r"])),
                "mean_pr": _mean_pr(t["test_pr"]),
                "mse_r": t["test_mse_r"],
                "pr": t["test_pr"],
                "fit_time": t["fit_time"],
                "score_time": t["score_time"],
                "mean_fit_time": float(np.mean(t["fit_time"])),
                "errors": [r["error"] for r in res[c * f:(c + 1) * f] if r["error"] is not None],
            })  # fmt: skip
        means = np.array([r["mean_score"] for r in rows])
        if np.all(np.isnan(means)):
            raise ValueError("every candidate failed on some fold: no best settings (see results_['errors'])")
        order = sorted(range(len(rows)), key=lambda i: (np.isnan(means[i]), -np.nan_to_num(means[i]), i))
        rank = 0
        for pos, i in enumerate(order):
            if pos == 0 or means[i] != means[order[pos - 1]]:
                rank = pos + 1
            rows[i]["rank"] = rank
        self.results_ = rows
        self.splits_ = splits
        self.n_splits_ = f
        self.best_index_ = order[0]
        self.best_params_ = dict(candidates[order[0]])
        self.best_score_ = float(means[order[0]])
        if self.refit:
            t0 = time.perf_counter()
            with _quiet():
                self.best_model_ = with_params(self.model, self.best_params_).fit(demos)
            self.refit_time_ = time.perf_counter() - t0
        return self

    def format_results(self, mse_unit: float = 1.0, unit_name: str = "") -> str:
        """The candidates as a text table, best first (``mse_unit`` scales MSE_R, e.g. 1e6 for mm²)."""
        if not hasattr(self, "results_"):
            from .errors import NotFittedError

            raise NotFittedError("this GridSearch is not fitted yet: call fit first")
        names = sorted({k for r in self.results_ for k in r["params"]}, key=lambda k: list(
            dict.fromkeys(k2 for r in self.results_ for k2 in r["params"])).index(k))
        unit = f" [{unit_name}]" if unit_name else ""
        head = ["rank", "mean score", "std", f"MSE_R{unit}", "Pr %", "fit s", *names]
        lines = []
        for r in sorted(self.results_, key=lambda r: (r["rank"], self.results_.index(r))):
            cells = [str(r["rank"]), f"{r['mean_score']:.6g}", f"{r['std_score']:.3g}",
                     f"{r['mean_mse_r'] * mse_unit:.4g}", f"{r['mean_pr']:.1f}", f"{r['mean_fit_time']:.2f}"]
            cells += [_short(r["params"].get(k, "")) for k in names]
            lines.append(cells)
        widths = [max(len(h), *(len(c[i]) for c in lines)) for i, h in enumerate(head)]
        fmt = "  ".join(f"{{:>{w}}}" for w in widths)
        return "\n".join([fmt.format(*head), *(fmt.format(*c) for c in lines)])

    def __repr__(self) -> str:
        state = f"best {self.best_params_!r}" if hasattr(self, "best_params_") else "not fitted"
        what = f"{self.n_candidates} candidates, cv={self.cv!r}, backend={self.backend!r}"
        return f"GridSearch({what}; {state})"


def _short(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


# --------------------------------------------------------------------------------------------------
# scikit-learn's view of a TaskModel


class TaskEstimator:
    """A :class:`lfd.TaskModel` as scikit-learn's ``cross_val_score`` and ``GridSearchCV`` take it.

    ``TaskEstimator(model)`` follows scikit-learn's estimator contract whatever ``model``
    supports: ``get_params(deep=True)`` gives ``model`` and its settings as ``model__<name>``
    (nested: ``model__dmp__formulation``), ``set_params`` rebuilds ``model`` with them,
    ``fit(demos, y=None)`` fits an unfitted copy into ``model_``, and ``score(demos)`` is
    :func:`mse_r_scorer`. ``demos`` may be a list of :class:`lfd.Demo` or an object array of them
    (:func:`demos_array`).
    """

    def __init__(self, model=None):
        self.model = model

    def get_params(self, deep: bool = True) -> dict:
        out = {"model": self.model}
        if deep and self.model is not None:
            for k, v in _init_args(self.model).items():
                out[f"model__{k}"] = v
                if hasattr(v, "__dict__") and not isinstance(v, type) and not isinstance(v, np.ndarray):
                    try:
                        sub = _init_args(v)
                    except TypeError:
                        continue
                    out.update({f"model__{k}__{s}": w for s, w in sub.items()})
        return out

    def set_params(self, **params) -> TaskEstimator:
        if "model" in params:
            self.model = params.pop("model")
        inner = {}
        for k, v in params.items():
            head, sep, rest = k.partition("__")
            if head != "model" or not sep:
                raise ValueError(f"TaskEstimator has no setting {k!r} (it has model and model__<name>)")
            inner[rest] = v
        if inner:
            self.model = with_params(self.model, inner)
        return self

    def fit(self, demos, y=None) -> TaskEstimator:
        model = TaskModel() if self.model is None else self.model
        self.model_ = _clone(model).fit(_demo_list(demos))
        return self

    def __sklearn_tags__(self):
        """scikit-learn's tags (>= 1.6 asks every estimator): no target, demos rather than a 2-D array."""
        from sklearn.utils import InputTags, Tags, TargetTags  # only scikit-learn calls this

        return Tags(estimator_type=None, target_tags=TargetTags(required=False),
                    input_tags=InputTags(two_d_array=False), no_validation=True)  # fmt: skip

    def __sklearn_clone__(self) -> TaskEstimator:
        """scikit-learn's ``clone``: an unfitted copy (whether or not ``model`` has ``get_params(deep=)``)."""
        return TaskEstimator(None if self.model is None else _clone(self.model))

    def score(self, demos, y=None) -> float:
        """:func:`mse_r_scorer`: minus the mean MSE_R of the held-out ``demos``."""
        return mse_r_scorer(self, demos)

    def __repr__(self) -> str:
        return f"TaskEstimator({self.model!r})"
