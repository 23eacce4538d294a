r"""The emulate tier's forward problem: the learnt reward and the receding-horizon MPC.

The reward is the paper's eq. (5),

.. math::

    R(x_t;\theta,E) = -(x_t - x^N_t)^\top Q (x_t - x^N_t)
                      - \sum_j \exp\!\big(-(x_t - O_j)^\top R_{c(j)}^{-1} (x_t - O_j)\big),

with :math:`Q` and every :math:`R_c^{-1}` diagonal and positive. The MPC (eq. 7) lets the actor
advance along the nominal path one sample per step and deviate only in the normal space,
:math:`x_t = x^N_t + N_t d_t`, with offsets following :math:`d_{t+1} = A d_t + B u_t` (default: the
lag :math:`A = a I`, :math:`B = (1 - a) I`, :math:`a = 0.5`) under boxed commands and offsets. At
each step it maximises :math:`\sum_{k=1}^{T_p} \big(R(x_{t+k}) - w_{t+k} \lVert d_{t+k}\rVert^2\big)`
over the next commands and applies the first. The terminal weights :math:`w_s`, zero but over the
last fifth of the path where they rise to :math:`10^6 / l^2` at the last sample (:math:`l` the
path's extent), bring every plan back to the nominal's end (the goal), around obstacles near the
goal and inside their response too. The exact formulation is in ``docs/emulate-spec.md``.

Reference: Ghalamzan, Paxton, Hager, Bascetta, "An Incremental Approach to Learning Generalizable
Robot Tasks from Human Demonstration", ICRA 2015, sections III-A and IV.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from . import _check, _core
from .demo import _path
from .reward import Reward, _is_path_like, _obstacles

__all__ = ["Reward", "MPC", "Plan", "plan", "plan_batch", "path_normals"]




class MPC(_check.Params):
    r"""Settings of the receding-horizon planner (the paper's eq. 7).

    Parameters
    ----------
    horizon : int, default 10
        Prediction horizon :math:`T_p` in samples (shorter near the end of the path), >= 1.
    lag : float, default 0.5
        First-order lag :math:`a` of the offsets, :math:`d_{t+1} = a d_t + (1 - a) u_t`,
        :math:`0 \le a < 1`. Ignored when ``A`` and ``B`` are given.
    u_max : float, optional
        Command bound :math:`|u_i| \le u_\max` (> 0); default unbounded.
    d_bounds : (d_min, d_max), optional
        Offset bounds (the walls of a corridor), scalars or length-m sequences with
        ``d_min < 0 < d_max``; default unbounded. Only with the lag dynamics.
    A, B : array_like, shape (m, m), optional
        User dynamics :math:`d_{t+1} = A d_t + B u_t`, spectral radius of A below 1, B invertible.
    max_iter : int, default 100
        Iteration cap of each step's solver.
    tol : float, default 1e-8
        A step is converged when the infinity norm of its projected gradient is below ``tol``.
    solver : {"newton", "lbfgs"}, default "newton"
        Projected Newton with the exact Hessian, or argmin's L-BFGS followed by a projected-Newton
        refinement (slower; both return the box-constrained optimum).

    Notes
    -----
    Every plan ends at its nominal path's end (the goal): the step problem carries a terminal term
    :math:`w_s \lVert d_s\rVert^2` on the offsets of the last fifth of the path, rising to
    :math:`10^6 / l^2` at the last sample (:math:`l` the path's largest coordinate range), so the
    end is within about :math:`10^{-5} l` of the goal, also when the goal lies inside an obstacle's
    learnt response. It has no setting (``docs/emulate.md``, "The goal").
    """

    def __init__(
        self,
        horizon: int = 10,
        lag: float = 0.5,
        u_max: float | None = None,
        d_bounds=None,
        A=None,
        B=None,
        max_iter: int = 100,
        tol: float = 1e-8,
        solver: str = "newton",
    ):
        _check.store(self, locals())

    def _bounds(self):
        """``d_bounds`` as two 1-D float arrays (or ``None``); the values are the core's to check."""
        if self.d_bounds is None:
            return None
        d = self.d_bounds
        if isinstance(d, (str, bytes)) or not isinstance(d, Sequence) or len(d) != 2:
            raise TypeError("`d_bounds` must be a pair (d_min, d_max)")
        lo, hi = (np.atleast_1d(_check.array("d_bounds", v)) for v in d)
        if lo.ndim != 1 or hi.ndim != 1:
            raise ValueError("`d_bounds`: d_min and d_max must be scalars or 1-D sequences")
        return lo, hi

    def _dynamics(self):
        """``A``, ``B`` as 2-D float arrays (or ``None``; both or neither: the core's check)."""
        return tuple(None if getattr(self, k) is None else np.atleast_2d(_check.array(k, getattr(self, k)))
                     for k in "AB")  # fmt: skip

    def _params(self):
        """The core settings (``lfd._core.Mpc``), built and checked once by the core.

        Rebuilt only when an argument changed (``set_params`` or attribute assignment); the
        argument at fault is named in the ValueError (TypeError for a wrong type).
        """
        key = tuple(id(getattr(self, k)) for k in self._param_names())
        cached = self.__dict__.get("_core_params")
        if cached is not None and cached[0] == key:
            return cached[1]
        bounds = self._bounds()
        a, b = self._dynamics()
        obj = _core.Mpc(
            horizon=_check.integer("horizon", self.horizon, None),
            lag=_check.real("lag", self.lag, finite=False),
            u_max=_check.real("u_max", self.u_max, optional=True, finite=False),
            d_min=None if bounds is None else bounds[0].tolist(),
            d_max=None if bounds is None else bounds[1].tolist(), a=a, b=b,
            max_iter=_check.integer("max_iter", self.max_iter, None),
            tol=_check.real("tol", self.tol, finite=False), solver=_check.string("solver", self.solver),
        )  # fmt: skip
        self.__dict__["_core_params"] = (key, obj)
        return obj

    def to_dict(self) -> dict:
        """Plain-data form (lists), for model files (the settings are checked first)."""
        c = self._params()
        bounds, (a, b) = self._bounds(), self._dynamics()
        return {
            "horizon": c.horizon, "lag": float(self.lag), "u_max": c.u_max,
            "d_bounds": None if bounds is None else [v.tolist() for v in bounds],
            "A": None if a is None else a.tolist(), "B": None if b is None else b.tolist(),
            "max_iter": c.max_iter, "tol": c.tol, "solver": c.solver,
        }  # fmt: skip

    @classmethod
    def from_dict(cls, d: Mapping) -> MPC:
        """Inverse of :meth:`to_dict`."""
        if not isinstance(d, Mapping):
            raise TypeError("`d` must be a dict")
        return cls(**dict(d))

    def __eq__(self, other) -> bool:
        return isinstance(other, MPC) and self.to_dict() == other.to_dict()

    def __reduce__(self):
        # the constructor's arguments as given (scikit-learn's contract survives a pickle)
        return (_restore, (self.get_params(),))

    def __repr__(self) -> str:
        items = ", ".join(f"{k}={v!r}" for k, v in self.to_dict().items() if v is not None)
        return f"MPC({items})"


def _restore(params: dict) -> MPC:
    return MPC(**params)


class Plan:
    """The closed-loop result of :func:`plan`.

    Attributes
    ----------
    path : ndarray, shape (T, p)
        Positions :math:`x_0 \\dots x_{T-1}`, ``path[0]`` is the nominal's first point.
    offsets : ndarray, shape (T, m)
        Normal offsets :math:`d_t` (m = p - 1), ``offsets[0] = 0``.
    commands : ndarray, shape (T - 1, m)
        Applied commands :math:`u_t`.
    iterations : ndarray of int, shape (T - 1,)
        Solver iterations of each step.
    converged : ndarray of bool, shape (T - 1,)
        Whether each step met the projected-gradient tolerance.
    warnings : list of str
        What :meth:`lfd.TaskModel.reproduce` warned of (empty from :func:`plan`).
    """

    __slots__ = ("path", "offsets", "commands", "iterations", "converged", "warnings")

    def __init__(self, path, offsets, commands, iterations, converged, warnings=()):
        self.path = path
        self.offsets = offsets
        self.commands = commands
        self.iterations = iterations
        self.converged = converged
        self.warnings = list(warnings)

    @classmethod
    def _from_core(cls, d) -> Plan:
        """From a core plan (``lfd._core.Plan``)."""
        return cls(d.path, d.offsets, d.commands, d.iterations, d.converged, d.warnings)

    def __repr__(self) -> str:
        t, p = self.path.shape
        dmax = np.abs(self.offsets).max()
        return f"Plan(T={t}, p={p}, max |offset|={dmax:.4g}, converged={bool(self.converged.all())})"


def _mpc(mpc) -> MPC:
    if mpc is None:
        return MPC()
    if not isinstance(mpc, MPC):
        raise TypeError(f"`mpc` must be an lfd.MPC or None, got {type(mpc).__name__}")
    return mpc


def _paths(nominal, n: int, per: str, p: int | None = None) -> list:
    """``nominal`` as a list of (T, p) paths: one path, or a list of ``n`` (one per ``per``)."""
    if isinstance(nominal, (list, tuple)) and len(nominal) > 0 and _is_path_like(nominal[0]):
        noms = [_path(x, f"nominal[{i}]", p) for i, x in enumerate(nominal)]
        if len(noms) != n:
            raise ValueError(f"`nominal`: give one path or one per {per} ({n}), got {len(noms)}")
        return noms
    return [_path(nominal, "nominal", p)]


def _reward(reward) -> Reward:
    if not isinstance(reward, Reward):
        raise TypeError(f"`reward` must be an lfd.Reward, got {type(reward).__name__}")
    return reward


def plan(nominal, obstacles, reward: Reward, mpc: MPC | None = None) -> Plan:
    """The closed-loop MPC path around ``nominal`` in an environment with ``obstacles``.

    Parameters
    ----------
    nominal : array_like, shape (T, p)
        The nominal path (e.g. from GMR or a DMP), one sample per MPC step. Repeated consecutive
        points (an undefined normal) are rejected with ValueError.
    obstacles : sequence of lfd.Obstacle
        The environment; every class needs an entry in ``reward.R_inv``.
    reward : lfd.Reward
    mpc : lfd.MPC, optional
        Planner settings (default ``lfd.MPC()``).

    Returns
    -------
    lfd.Plan
    """
    reward = _reward(reward)
    mpc = _mpc(mpc)
    nom = _check.array("nominal", nominal, 2)  # its shape: the core's check
    pos, cls = _obstacles(obstacles, "obstacles", reward.dim)
    return Plan._from_core(_core.plan(nom, pos, cls, reward._core_reward(), mpc._params()))


def plan_batch(nominal, environments, reward: Reward, mpc: MPC | None = None, n_threads: int | None = None):
    """Plans for many environments at once, in parallel (rayon) with the GIL released.

    Parameters
    ----------
    nominal : array_like (T, p), or a list of them (one per environment)
    environments : sequence of sequences of lfd.Obstacle
    reward : lfd.Reward
    mpc : lfd.MPC, optional
    n_threads : int, optional
        Threads to use (default: all cores, or ``RAYON_NUM_THREADS``). Results do not depend on it.

    Returns
    -------
    list of lfd.Plan, in the order of ``environments``.
    """
    reward = _reward(reward)
    mpc = _mpc(mpc)
    n_threads = _check.threads("n_threads", n_threads)
    if isinstance(environments, (str, bytes)) or not isinstance(environments, Sequence):
        raise TypeError("`environments` must be a sequence of obstacle lists")
    noms = _paths(nominal, len(environments), "environment", reward.dim)
    envs = [_obstacles(e, f"environments[{i}]", reward.dim) for i, e in enumerate(environments)]
    out = _core.plan_batch(noms, envs, reward._core_reward(), mpc._params(), n_threads)
    return [Plan._from_core(d) for d in out]


def path_normals(nominal) -> np.ndarray:
    """The normal bases :math:`N_t` along a path, shape (T, p, m).

    2-D: the left normal of the unit tangent; 3-D: a rotation-minimising frame (double
    reflection). Tangents are central differences inside, one-sided at the ends.
    """
    return _core.path_normals(_path(nominal, "nominal"))
