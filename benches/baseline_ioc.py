"""A straightforward numpy/scipy implementation of lfd's inverse optimal control (the paper's eq. 6).

The baseline that ``lfd.IOC`` is timed against (``benches/compare_ioc.py``), built on the MPC
baseline ``baseline_mpc.plan``. As in ``docs/emulate-spec.md``:

- ``theta = log([diag Q, diag Rinv_c for each class in the order given])``;
- ``L(theta) = sum_d sum_i ||xbar_{theta, E_d}(i) - x_d(i)||^2`` with ``xbar`` the closed-loop MPC
  path in demo d's environment around the nominal path;
- minimised by scipy's L-BFGS-B (unbounded) over theta, the gradient by central finite differences
  of the loss (``2 * len(theta)`` extra loss evaluations per gradient), the demos' forward solves
  one after the other.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import minimize

from baseline_mpc import TrueReward, plan

__all__ = ["theta_of", "reward_of", "loss", "fit"]


def theta_of(reward, classes) -> np.ndarray:
    """``log([Q, Rinv_c ...])`` of a reward-like object (``Q``, ``R_inv`` diagonals)."""
    q = np.asarray(reward.Q, dtype=float)
    q = np.diag(q) if q.ndim == 2 else q
    parts = [q]
    for c in classes:
        r = np.asarray(reward.R_inv[c], dtype=float)
        parts.append(np.diag(r) if r.ndim == 2 else r)
    return np.log(np.concatenate(parts))


def reward_of(theta, classes, p: int) -> TrueReward:
    """The reward of a theta vector (inverse of :func:`theta_of`)."""
    v = np.exp(np.asarray(theta, dtype=float))
    return TrueReward(Q=v[:p], R_inv={c: v[p * (k + 1) : p * (k + 2)] for k, c in enumerate(classes)})


def _points(d) -> np.ndarray:
    return np.asarray(getattr(d, "points", d), dtype=float)


def loss(theta, demos, nominal, classes, mpc=None) -> float:
    """The IOC loss of eq. 6 (one forward solve per demo)."""
    pts = [_points(d) for d in demos]
    noms = nominal if isinstance(nominal, (list, tuple)) else [nominal] * len(pts)
    rw = reward_of(theta, classes, pts[0].shape[1])
    total = 0.0
    for x, nom, d in zip(pts, noms, demos):
        path = plan(nom, d.obstacles, rw, mpc)["path"]
        total += float(np.sum((path - x) ** 2))
    return total


def fit(demos, nominal, classes, init, mpc=None, max_iter: int = 100, fd_step: float = 1e-5,
        max_time: float | None = None, gtol: float = 1e-10, ftol: float = 1e-12) -> dict:  # fmt: skip
    """Fit theta by L-BFGS-B with central finite-difference gradients.

    Parameters
    ----------
    demos : sequence of lfd.Demo
    nominal : (T, p) array or a sequence of them (one per demo)
    classes : sequence of str
    init : reward-like object or theta vector
        The starting point.
    max_time : float, optional
        Stop after the first iteration that ends past this many seconds (the benchmark extrapolates
        the time per iteration).

    Returns
    -------
    dict with ``theta``, ``loss``, ``iterations``, ``loss_evals``, ``forward_solves``,
    ``history`` (loss per iteration), ``seconds``, ``message``, ``stopped_early``.
    """
    classes = list(classes)
    theta0 = np.asarray(init, dtype=float) if not hasattr(init, "Q") else theta_of(init, classes)
    n_demos = len(demos)
    counter = {"loss": 0}

    def f(th):
        counter["loss"] += 1
        return loss(th, demos, nominal, classes, mpc)

    last = {"x": None, "val": None}

    def fg(th):
        val = f(th)
        last["x"], last["val"] = np.array(th), val
        g = np.empty_like(th)
        for k in range(th.size):
            e = np.zeros_like(th)
            e[k] = fd_step
            g[k] = (f(th + e) - f(th - e)) / (2.0 * fd_step)
        return val, g

    history = []
    t0 = time.perf_counter()

    class _Stop(Exception):
        pass

    state = {"x": theta0.copy()}

    def cb(xk):
        state["x"] = np.array(xk)
        same = last["x"] is not None and np.array_equal(last["x"], xk)
        history.append(last["val"] if same else f(np.asarray(xk)))
        if max_time is not None and time.perf_counter() - t0 > max_time:
            raise _Stop

    stopped = False
    try:
        res = minimize(fg, theta0, jac=True, method="L-BFGS-B", callback=cb,
                       options={"maxiter": max_iter, "gtol": gtol, "ftol": ftol})  # fmt: skip
        theta, message, nit = res.x, str(res.message), int(res.nit)
    except _Stop:
        stopped = True
        theta, message, nit = state["x"], "stopped after max_time", len(history)
    seconds = time.perf_counter() - t0
    return {
        "theta": theta,
        "loss": history[-1] if history else f(theta),
        "iterations": nit,
        "loss_evals": counter["loss"],
        "forward_solves": counter["loss"] * n_demos,
        "history": history,
        "seconds": seconds,
        "message": message,
        "stopped_early": stopped,
    }
