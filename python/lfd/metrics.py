r"""The error measures of the paper's section V.

For demonstrations :math:`x_{d,i}` (d = 1..D, i = 1..T) and a path :math:`y_{d,i}` for each of them:

.. math::

    \mathrm{MSE} = \frac{1}{D\,T} \sum_{d=1}^{D} \sum_{i=1}^{T} \lVert x_{d,i} - y_{d,i} \rVert^2 .

- :math:`\mathrm{MSE}_R`: :math:`y` is the reproduced path (the MPC path with the learnt reward in
  demo d's environment),
- :math:`\mathrm{MSE}_{av}`: :math:`y` is the average (GMR nominal) path,
- the precision of each demo, :math:`Pr_d = (\mathrm{MSE}_{av,d} - \mathrm{MSE}_{R,d}) /
  \mathrm{MSE}_{av,d} \times 100`: the percentage of the error of the nominal path that the
  learnt obstacle response removes (100 = perfect, 0 = no better than the nominal, negative =
  worse than the nominal).

Units are those of the data squared (the scenarios are in metres; multiply by 1e6 for mm^2).

References
----------
A. M. Ghalamzan E., C. Paxton, G. D. Hager, L. Bascetta, "An Incremental Approach to Learning
Generalizable Robot Tasks from Human Demonstration", ICRA 2015, section V.
"""

from __future__ import annotations

import numpy as np

from . import _check, _core
from .demo import Demo

__all__ = ["mse", "mse_r", "mse_av", "precision", "precision_from_mse", "MSE_R", "MSE_av"]


def _as_points(x, name: str, index: int) -> np.ndarray:
    if isinstance(x, Demo):
        a = x.points
    else:
        pts = getattr(x, "path", x)  # an lfd.Plan gives its path
        a = _check.array(f"{name}[{index}]", pts)
    if a.ndim != 2 or a.shape[1] not in (2, 3) or a.shape[0] < 1:
        raise ValueError(f"`{name}`[{index}] must have shape (T, p) with p = 2 or 3, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"`{name}`[{index}] contains NaN or infinite values")
    return a


def _as_list(x, name: str) -> list:
    """One path (a Demo, a Plan, a (T, p) array) -> [it]; a (D, T, p) array or a sequence -> list."""
    if isinstance(x, Demo) or hasattr(x, "path"):
        return [x]
    if not isinstance(x, np.ndarray):
        try:
            arr = np.asarray(x)
        except (TypeError, ValueError):
            arr = None  # a ragged sequence or a sequence of objects
        if arr is not None and arr.dtype.kind in "biufc" and arr.ndim in (2, 3):
            x = arr
    if isinstance(x, np.ndarray):
        if x.ndim == 2:
            return [x]
        if x.ndim == 3 and x.shape[0] > 0:
            return list(x)
        if x.ndim == 3:
            raise ValueError(f"`{name}` is empty")
        raise ValueError(f"`{name}` must be a (T, p) path or a sequence of them, got ndim {x.ndim}")
    try:
        out = list(x)
    except TypeError as exc:
        raise TypeError(f"`{name}` must be a sequence of paths or Demo objects") from exc
    if not out:
        raise ValueError(f"`{name}` is empty")
    return out


def mse(paths, demos) -> np.ndarray:
    r"""Mean squared distance between each demo and its path, per demo.

    Parameters
    ----------
    paths : sequence of array_like (T, p) or lfd.Plan, or one (T, p) array
        One path per demo; a single (T, p) array (e.g. the nominal path) is compared with every
        demo.
    demos : sequence of lfd.Demo or array_like (T, p)
        The demonstrations, each with the same T and p as its path.

    Returns
    -------
    numpy.ndarray, shape (D,)
        :math:`\frac{1}{T} \sum_i \lVert x_{d,i} - y_{d,i} \rVert^2` for each demo d.
    """
    return _mse(paths, demos, "paths")


def _mse(paths, demos, pname: str) -> np.ndarray:
    dl = _as_list(demos, "demos")
    d_pts = [_as_points(d, "demos", i) for i, d in enumerate(dl)]
    pl = _as_list(paths, pname)
    if len(pl) == 1 and len(d_pts) > 1:
        pl = pl * len(d_pts)
    if len(pl) != len(d_pts):
        raise ValueError(f"`{pname}` has {len(pl)} paths but `demos` has {len(d_pts)} demos")
    ys = []
    for i, (p, d) in enumerate(zip(pl, d_pts)):
        y = _as_points(p, pname, i)
        if y.shape != d.shape:
            raise ValueError(f"`{pname}`[{i}] has shape {y.shape} but `demos`[{i}] has shape {d.shape}")
        ys.append(np.ascontiguousarray(y, dtype=float))
    return _core.scores_mse(ys, [np.ascontiguousarray(d, dtype=float) for d in d_pts])


def mse_r(reproductions, demos, per_demo: bool = False):
    r""":math:`\mathrm{MSE}_R`: error of the reproduced paths against the demos.

    Parameters
    ----------
    reproductions : sequence of array_like (T, p) or lfd.Plan
        The MPC path with the learnt reward in each demo's environment.
    demos : sequence of lfd.Demo or array_like (T, p)
    per_demo : bool, default False
        Return the (D,) per-demo values instead of their mean.

    Returns
    -------
    float or numpy.ndarray of shape (D,)
        :math:`\frac{1}{D T} \sum_d \sum_i \lVert x_{d,i} - x^R_{d,i} \rVert^2` (the mean over demos
        of :func:`mse`; all demos have the same T).
    """
    v = _mse(reproductions, demos, "reproductions")
    return v if per_demo else float(np.mean(v))


def mse_av(nominal, demos, per_demo: bool = False):
    r""":math:`\mathrm{MSE}_{av}`: error of the average (GMR nominal) path against the demos.

    Parameters
    ----------
    nominal : array_like (T, p), or a sequence of them (one per demo)
        The average path; one per demo when the demos' environments have different goals.
    demos : sequence of lfd.Demo or array_like (T, p)
    per_demo : bool, default False
        Return the (D,) per-demo values instead of their mean.

    Returns
    -------
    float or numpy.ndarray of shape (D,)
    """
    v = _mse(nominal, demos, "nominal")
    return v if per_demo else float(np.mean(v))


def precision(reproductions, nominal, demos) -> np.ndarray:
    r"""The precision of each reproduced path, in percent (the paper's Fig. 5).

    .. math:: Pr_d = \frac{\mathrm{MSE}_{av,d} - \mathrm{MSE}_{R,d}}{\mathrm{MSE}_{av,d}} \times 100

    Parameters
    ----------
    reproductions : sequence of array_like (T, p) or lfd.Plan
        The reproduced path of each demo.
    nominal : array_like (T, p), or a sequence of them (one per demo)
        The average (GMR nominal) path.
    demos : sequence of lfd.Demo or array_like (T, p)

    Returns
    -------
    numpy.ndarray, shape (D,)
        100 for an exact reproduction, 0 when the reproduction is no better than the nominal path.

    Raises
    ------
    ValueError
        If a demo coincides with the nominal path (:math:`\mathrm{MSE}_{av,d} = 0`: the precision is
        undefined).
    """
    r = _mse(reproductions, demos, "reproductions")
    a = _mse(nominal, demos, "nominal")
    tiny = np.finfo(float).tiny
    bad = np.flatnonzero(a <= tiny)
    if bad.size:
        raise ValueError(
            f"`nominal` coincides with `demos`[{int(bad[0])}] (MSE_av = 0): the precision is undefined"
        )
    return precision_from_mse(r, a)


def precision_from_mse(mse_r, mse_av) -> np.ndarray:
    r"""The precision :math:`Pr_d` (percent) from per-demo :math:`\mathrm{MSE}_{R,d}` and
    :math:`\mathrm{MSE}_{av,d}` (arrays of shape (D,)); 0 where :math:`\mathrm{MSE}_{av,d} = 0`.

    The core's ``scores::precision``, as :meth:`lfd.TaskModel.score` computes it.
    """
    r = np.ascontiguousarray(_check.array("mse_r", mse_r), dtype=float).reshape(-1)
    a = np.ascontiguousarray(_check.array("mse_av", mse_av), dtype=float).reshape(-1)
    if r.shape != a.shape:
        raise ValueError(f"`mse_r` has shape {r.shape} but `mse_av` has shape {a.shape}")
    return _core.scores_precision(r, a)


#: The paper's names.
MSE_R = mse_r
MSE_av = mse_av
