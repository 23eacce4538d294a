r"""Baselines for the experiments: each tier alone, and a classic obstacle-avoiding DMP.

The experiments (:mod:`lfd.paper.experiments`) compare, on the held-out test environments, the paths of

- **GMR nominal** (:func:`nominal_paths`): the mimic tier alone, the GMM/GMR mean path
  :math:`\zeta^N`, the same path in every environment (it knows neither the new goal nor the
  obstacles);
- **DMP** (:func:`dmp_paths`): mimic + imitate, the DMP that carries :math:`\zeta^N` to the start
  and goal of each environment, ignoring its obstacles;
- **DMP + coupling** (:class:`CouplingDMP`): a ``movement_primitives.dmp.DMP`` that imitates the
  same DMP nominal path as lfd plans around (the model's path for the environment's start and
  goal), with one ``CouplingTermObstacleAvoidance2D`` (Hoffmann et al. 2009's steering angle term;
  ``...3D`` for 3-D data) per obstacle, summed: the two differ only in how they respond to the
  obstacles. Its ``gamma`` and ``beta`` are chosen by a grid search on the *training*
  demonstrations (:func:`tune_coupling`), the way lfd's reward is learnt from them, to be fair;
- **lfd**: the full model (:class:`lfd.TaskModel`: the DMP nominal path, then the MPC with the
  reward learnt by inverse optimal control).

``movement_primitives`` is an optional dependency: :func:`coupling_available` tells whether the
coupling baseline can run.

The coupled DMP steps movement_primitives' semi-implicit Euler integrator (``"euler-cython"``,
internal step ``int_dt = 1 ms``, the package's default) from the start *velocity* of lfd's DMP
path (``DMP.open_loop`` starts at rest, and its RK4 stepper drifts from the learnt path by several
millimetres on the scenarios; the Euler stepper started at the path's velocity reproduces
:math:`\zeta^N` within about 0.6 mm).

References
----------
H. Hoffmann, P. Pastor, D.-H. Park, S. Schaal, "Biologically-inspired dynamical systems for movement
generation: automatic real-time goal adaptation and obstacle avoidance", ICRA 2009.
"""

from __future__ import annotations

import importlib.util
from typing import Sequence

import numpy as np

from ..demo import Demo, Obstacle
from ..errors import ConvergenceError

__all__ = [
    "mean_mse",
    "nominal_paths",
    "dmp_paths",
    "coupling_available",
    "CouplingDMP",
    "tune_coupling",
    "COUPLING_GAMMAS",
    "COUPLING_BETAS",
    "QUICK_GAMMAS",
    "QUICK_BETAS",
]

#: Default grid of the coupling term's gain ``gamma`` (movement_primitives' default is 1000).
COUPLING_GAMMAS = (3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)
#: Default grid of the coupling term's angular decay ``beta`` (movement_primitives' default 20/pi).
COUPLING_BETAS = (1.0, 2.0, 4.0, 20.0 / np.pi, 12.0)
#: The small grid of ``quick`` runs (the tests).
QUICK_GAMMAS = (10.0, 30.0, 100.0)
QUICK_BETAS = (2.0, 4.0)


def coupling_available() -> bool:
    """Whether ``movement_primitives`` (the DMP + coupling baseline) is installed."""
    return importlib.util.find_spec("movement_primitives") is not None


def _path2d(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 2 or a.shape[1] not in (2, 3) or a.shape[0] < 2:
        raise ValueError(f"`{name}` must have shape (T, p) with T >= 2 and p = 2 or 3, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"`{name}` contains NaN or infinite values")
    return a


def mean_mse(paths: Sequence, demos: Sequence[Demo]) -> float:
    r"""The paper's :math:`\mathrm{MSE}_R = \frac{1}{D T} \sum_d \sum_i \lVert x_{d,i} - y_{d,i} \rVert^2`.

    Parameters
    ----------
    paths : sequence of array_like (T, p)
        One path per demo.
    demos : sequence of lfd.Demo
        Each with the T samples of its path.
    """
    if len(paths) != len(demos):
        raise ValueError(f"`paths` has {len(paths)} paths but `demos` has {len(demos)}")
    out = []
    for i, (y, d) in enumerate(zip(paths, demos)):
        y = np.asarray(y, dtype=float)
        if y.shape != d.points.shape:
            raise ValueError(f"`paths`[{i}] has shape {y.shape} but `demos`[{i}] has {d.points.shape}")
        out.append(np.mean(np.sum((y - d.points) ** 2, axis=1)))
    return float(np.mean(out))


def nominal_paths(nominal, n: int) -> list:
    """The mimic tier alone: the GMR nominal path, once for each of ``n`` environments.

    Parameters
    ----------
    nominal : array_like, shape (T, p)
    n : int

    Returns
    -------
    list of numpy.ndarray (T, p)
    """
    y = _path2d(nominal, "nominal")
    return [y.copy() for _ in range(int(n))]


def dmp_paths(model, starts: Sequence, goals: Sequence) -> list:
    """Mimic + imitate: the model's DMP nominal path for each start and goal, ignoring obstacles.

    Parameters
    ----------
    model : lfd.TaskModel
        A fitted task model (:meth:`lfd.TaskModel.nominal_for` is used).
    starts, goals : sequence of array_like (p,) or None
        One start and one goal per environment (``None``: the model's own).

    Returns
    -------
    list of numpy.ndarray (T, p)
    """
    if len(starts) != len(goals):
        raise ValueError(f"`starts` has {len(starts)} entries but `goals` has {len(goals)}")
    return [np.asarray(model.nominal_for(start=s, goal=g), dtype=float) for s, g in zip(starts, goals)]


class _Summed:
    """A movement_primitives coupling term: the sum of several (one per obstacle)."""

    def __init__(self, terms):
        self.terms = terms

    def coupling(self, y, yd):
        cd = np.zeros_like(y)
        cdd = np.zeros_like(y)
        for t in self.terms:
            a, b = t.coupling(y, yd)
            cd += a
            cdd += b
        return cd, cdd


class CouplingDMP:
    r"""A movement_primitives DMP with an obstacle-avoidance coupling term per obstacle.

    The DMP (``movement_primitives.dmp.DMP``, execution time 1, ``dt = 1 / (T - 1)``,
    ``n_weights_per_dim`` basis functions) imitates the nominal path. A rollout adds, for each
    obstacle at :math:`o`, the acceleration of Hoffmann et al. (2009)

    .. math:: \ddot y \mathrel{+}= \gamma\, R\, \dot y\; \varphi\, e^{-\beta \varphi},

    with :math:`\varphi` the angle between the velocity :math:`\dot y` and the direction to the
    obstacle :math:`o - y`, and :math:`R` the rotation by :math:`\pi/2` about
    :math:`(o - y) \times \dot y` (``CouplingTermObstacleAvoidance2D``, or ``...3D`` when p = 3).

    Parameters
    ----------
    nominal : array_like, shape (T, p)
        The path to imitate (the GMR nominal path), sampled at T equally spaced times on [0, 1].
    n_weights_per_dim : int, default 50
    int_dt : float, default 0.001
        Internal Euler step (seconds, for an execution time of 1 s).
    smooth_scaling : bool, default True
        movement_primitives' Pastor et al. (2009) form, the same as lfd.DMP's default
        ``formulation="2013"`` (``False``: its plain form, lfd's ``"plain"``).

    Raises
    ------
    ImportError
        If movement_primitives is not installed.
    """

    def __init__(
        self, nominal, n_weights_per_dim: int = 50, int_dt: float = 0.001, smooth_scaling: bool = True
    ):
        if not coupling_available():
            raise ImportError(
                "the DMP + coupling baseline needs movement_primitives: pip install movement-primitives"
            )
        from movement_primitives.dmp import DMP

        y = _path2d(nominal, "nominal")
        if isinstance(n_weights_per_dim, bool) or not isinstance(n_weights_per_dim, (int, np.integer)):
            raise TypeError(f"`n_weights_per_dim` must be an int, got {type(n_weights_per_dim).__name__}")
        if n_weights_per_dim < 2:
            raise ValueError(f"`n_weights_per_dim` must be >= 2, got {n_weights_per_dim}")
        if not np.isfinite(int_dt) or not 0.0 < float(int_dt) <= 0.01:
            raise ValueError(f"`int_dt` must be in (0, 0.01], got {int_dt!r}")
        self.n_samples = int(y.shape[0])
        self.dim = int(y.shape[1])
        self.dt = 1.0 / (self.n_samples - 1)
        self._dmp = DMP(
            n_dims=self.dim,
            execution_time=1.0,
            dt=self.dt,
            n_weights_per_dim=int(n_weights_per_dim),
            int_dt=float(int_dt),
            smooth_scaling=bool(smooth_scaling),
        )
        self._dmp.imitate(np.linspace(0.0, 1.0, self.n_samples), y)
        self.start = y[0].copy()
        self.goal = y[-1].copy()
        self.start_velocity = (y[1] - y[0]) / self.dt

    def _terms(self, obstacles: Sequence[Obstacle], gamma: float, beta: float):
        from movement_primitives.dmp import (
            CouplingTermObstacleAvoidance2D,
            CouplingTermObstacleAvoidance3D,
        )

        terms = []
        for o in obstacles:
            pos = np.asarray(o.position, dtype=float)
            if pos.shape != (self.dim,):
                raise ValueError(f"`obstacles`: {o!r} has {pos.size} coordinates, the path has {self.dim}")
            if self.dim == 2:
                terms.append(CouplingTermObstacleAvoidance2D(pos, gamma=gamma, beta=beta, fast=True))
            else:
                terms.append(CouplingTermObstacleAvoidance3D(pos, gamma=gamma, beta=beta))
        if not terms:
            return None
        return terms[0] if len(terms) == 1 else _Summed(terms)

    def rollout(
        self,
        start=None,
        goal=None,
        obstacles: Sequence[Obstacle] = (),
        gamma: float = 1000.0,
        beta: float = 20.0 / np.pi,
        start_velocity=None,
    ) -> np.ndarray:
        """The coupled DMP path from ``start`` to ``goal`` around ``obstacles``.

        Parameters
        ----------
        start, goal : array_like (p,), optional
            Default: the nominal path's own.
        obstacles : sequence of lfd.Obstacle
            Each adds one coupling term (their class is ignored: the term has no notion of it).
        gamma, beta : float
            The coupling term's gain and angular decay (both > 0).
        start_velocity : array_like (p,), optional
            Default: the nominal path's start velocity.

        Returns
        -------
        numpy.ndarray, shape (T, p)
        """
        for name, v in (("gamma", gamma), ("beta", beta)):
            if not np.isfinite(v) or float(v) <= 0.0:
                raise ValueError(f"`{name}` must be a positive number, got {v!r}")
        y0 = self.start if start is None else np.asarray(start, dtype=float).reshape(-1)
        g = self.goal if goal is None else np.asarray(goal, dtype=float).reshape(-1)
        v0 = self.start_velocity if start_velocity is None else np.asarray(start_velocity, float).reshape(-1)
        for name, v in (("start", y0), ("goal", g), ("start_velocity", v0)):
            if v.shape != (self.dim,) or not np.all(np.isfinite(v)):
                raise ValueError(f"`{name}` must be {self.dim} finite coordinates, got {v!r}")
        coupling = self._terms(list(obstacles), float(gamma), float(beta))
        dmp = self._dmp
        dmp.configure(start_y=y0.copy(), goal_y=g.copy(), start_yd=v0.copy())
        dmp.reset()
        out = np.empty((self.n_samples, self.dim))
        out[0] = y0
        y, yd = y0.copy(), v0.copy()
        for i in range(1, self.n_samples):
            y, yd = dmp.step(y, yd, coupling_term=coupling, step_function="euler-cython")
            out[i] = y
        if not np.all(np.isfinite(out)):
            raise ConvergenceError(f"the coupled DMP diverged (gamma={gamma}, beta={beta})")
        return out


def tune_coupling(
    baseline,
    demos: Sequence[Demo],
    gammas: Sequence[float] = COUPLING_GAMMAS,
    betas: Sequence[float] = COUPLING_BETAS,
) -> dict:
    """Choose the coupling term's ``gamma`` and ``beta`` by a grid search on training demos.

    Every (gamma, beta) of the grid is scored by the mean MSE (:func:`mean_mse`) of the coupled
    DMP paths in the demos' environments against the demos; the lowest wins (ties: the first in
    grid order, gamma-major). A pair whose rollout diverges scores infinity.

    Parameters
    ----------
    baseline : CouplingDMP or sequence of CouplingDMP
        The coupled DMP, or one per demo (e.g. each imitating the nominal path of its demo's start
        and goal); each rolls out from its own start to its own goal.
    demos : sequence of lfd.Demo
        The training demonstrations (their points have the baseline's T samples).
    gammas, betas : sequence of float
        The grid.

    Returns
    -------
    dict
        ``gamma``, ``beta``, ``mse`` (the best score) and ``grid``: a list of (gamma, beta, mse).
    """
    demos = list(demos)
    if not demos:
        raise ValueError("`demos` is empty")
    n = len(demos)
    bases = [baseline] * n if isinstance(baseline, CouplingDMP) else list(baseline)
    if len(bases) != n or not all(isinstance(b, CouplingDMP) for b in bases):
        raise ValueError(f"`baseline` must be a CouplingDMP or {n} of them (one per demo)")
    if not len(gammas) or not len(betas):
        raise ValueError("the grid (`gammas`, `betas`) is empty")
    grid = []
    best = None
    for gamma in gammas:
        for beta in betas:
            try:
                paths = [
                    b.rollout(obstacles=d.obstacles, gamma=gamma, beta=beta) for b, d in zip(bases, demos)
                ]
                score = mean_mse(paths, demos)
            except ConvergenceError:
                score = float("inf")
            grid.append((float(gamma), float(beta), score))
            if best is None or score < best[2]:
                best = grid[-1]
    return {"gamma": best[0], "beta": best[1], "mse": best[2], "grid": grid}
