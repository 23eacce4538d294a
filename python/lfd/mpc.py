r"""The emulate tier's forward problem: the learnt reward and the receding-horizon MPC.

The reward is the paper's eq. (5),

.. math::

    R(x_t;\theta,E) = -(x_t - x^N_t)^\top Q (x_t - x^N_t)
                      - \sum_j \exp\!\big(-(x_t - O_j)^\top R_{c(j)}^{-1} (x_t - O_j)\big),

with :math:`Q` and every :math:`R_c^{-1}` diagonal and positive. The MPC (eq. 7) lets the actor
advance along the nominal path one sample per step and deviate only in the normal space,
:math:`x_t = x^N_t + N_t d_t`, with offsets following :math:`d_{t+1} = A d_t + B u_t` (default: the
lag :math:`A = a I`, :math:`B = (1 - a) I`, :math:`a = 0.5`) under boxed commands and offsets. At
each step it maximises :math:`\sum_{k=1}^{T_p} R(x_{t+k})` over the next commands and applies the
first. The exact formulation is in ``docs/emulate-spec.md``.

Reference: Ghalamzan, Paxton, Hager, Bascetta, "An Incremental Approach to Learning Generalizable
Robot Tasks from Human Demonstration", ICRA 2015, sections III-A and IV.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from . import _check, _core
from .demo import Obstacle

__all__ = ["Reward", "MPC", "Plan", "plan", "plan_batch", "path_normals"]


def _diagonal(value, name: str, p: int | None = None) -> np.ndarray:
    """A positive diagonal given as shape (p,) or as a diagonal (p, p) matrix."""
    arr = _check.array(name, value)
    if arr.ndim == 2:
        if arr.shape[0] != arr.shape[1]:
            raise ValueError(f"`{name}` must be (p,) or a diagonal (p, p) matrix, got shape {arr.shape}")
        off = arr - np.diag(np.diag(arr))
        if np.any(off != 0.0):
            raise ValueError(f"`{name}` must be diagonal (lfd's Q and R_inv are diagonal)")
        arr = np.diag(arr).copy()
    elif arr.ndim != 1:
        raise ValueError(f"`{name}` must be (p,) or a diagonal (p, p) matrix, got ndim {arr.ndim}")
    if arr.shape[0] not in (2, 3):
        raise ValueError(f"`{name}` must have p = 2 or 3 entries, got {arr.shape[0]}")
    if p is not None and arr.shape[0] != p:
        raise ValueError(f"`{name}` has {arr.shape[0]} entries, but Q has p = {p}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"`{name}` contains NaN or infinite values")
    if np.any(arr <= 0.0):
        raise ValueError(f"`{name}` entries must be positive, got {arr.tolist()}")
    arr = np.ascontiguousarray(arr)
    arr.setflags(write=False)
    return arr


def _point(value, name: str, p: int) -> np.ndarray:
    arr = _check.array(name, value)
    if arr.shape != (p,):
        raise ValueError(f"`{name}` must have shape ({p},), got {arr.shape}")
    return np.ascontiguousarray(arr)


def _path(value, name: str, p: int | None = None) -> np.ndarray:
    arr = _check.array(name, value)
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise ValueError(f"`{name}` must be a (T, p) array with p = 2 or 3, got shape {arr.shape}")
    if p is not None and arr.shape[1] != p:
        raise ValueError(f"`{name}` has p = {arr.shape[1]} columns, but the reward has p = {p}")
    if arr.shape[0] < 2:
        raise ValueError(f"`{name}` needs at least 2 samples, got {arr.shape[0]}")
    return np.ascontiguousarray(arr)


def _is_path_like(value) -> bool:
    """Whether ``value`` has two dimensions (one (T, p) path rather than a list of them)."""
    try:
        return np.ndim(value) == 2
    except (TypeError, ValueError):  # ragged nesting
        return False


def _obstacles(obstacles, name: str, p: int) -> tuple[np.ndarray, list[str]]:
    if isinstance(obstacles, Obstacle):
        obstacles = [obstacles]
    if isinstance(obstacles, (str, bytes)) or not isinstance(obstacles, (Sequence, tuple, list)):
        try:
            obstacles = list(obstacles)
        except TypeError:
            raise TypeError(f"`{name}` must be a sequence of lfd.Obstacle") from None
    pos = np.zeros((len(obstacles), p))
    cls = []
    for j, o in enumerate(obstacles):
        if not isinstance(o, Obstacle):
            raise TypeError(f"`{name}` must hold lfd.Obstacle objects, got {type(o).__name__} at {j}")
        if o.position.size != p:
            raise ValueError(f"`{name}`: obstacle {j} has {o.position.size} coordinates, expected p = {p}")
        pos[j] = o.position
        cls.append(o.cls)
    return pos, cls


class Reward:
    r"""The learnt reward of eq. (5): a diagonal :math:`Q` and one diagonal :math:`R_c^{-1}` per class.

    Parameters
    ----------
    Q : array_like, shape (p,) or (p, p)
        Diagonal of :math:`Q` (or the diagonal matrix itself), positive, p = 2 or 3. It weighs the
        deviation from the nominal path.
    R_inv : dict of str to array_like, shape (p,) or (p, p)
        Diagonal of :math:`R_c^{-1}` for each obstacle class :math:`c`, positive. Larger entries
        give a narrower Gaussian, hence a smaller clearance. Class order is the dict's order.

    Attributes
    ----------
    Q : ndarray, shape (p,)
    R_inv : dict of str to ndarray, shape (p,)
    classes : tuple of str
    theta : ndarray, shape (p (1 + K),)
        :math:`\log([\mathrm{diag}\,Q, \mathrm{diag}\,R_{c_1}^{-1}, \dots])`, the parameters of
        inverse optimal control.

    Examples
    --------
    >>> import lfd
    >>> r = lfd.Reward(Q=[200, 200], R_inv={"marker": [475.8, 8576.3]})
    >>> round(r.value([0.0, 0.01], [0.0, 0.0], [lfd.Obstacle([0.0, 0.02], "marker")]), 4)
    -0.4442
    """

    def __init__(self, Q, R_inv: Mapping | None = None):
        q = _diagonal(Q, "Q")
        if R_inv is None:
            R_inv = {}
        if not isinstance(R_inv, Mapping):
            raise TypeError(f"`R_inv` must be a dict of class name -> diagonal, got {type(R_inv).__name__}")
        r = {}
        for c, v in R_inv.items():
            if not isinstance(c, str):
                raise TypeError(f"`R_inv` keys must be class names (str), got {type(c).__name__}")
            if not c:
                raise ValueError("`R_inv` class names must be non-empty")
            r[c] = _diagonal(v, f"R_inv[{c!r}]", q.shape[0])
        self._q = q
        self._r = r
        _core.reward_check(*self._core())

    def _core(self):
        p = self._q.shape[0]
        rm = np.array([self._r[c] for c in self._r], dtype=float).reshape(len(self._r), p)
        return self._q, list(self._r), rm

    @property
    def Q(self) -> np.ndarray:
        """Diagonal of :math:`Q`, shape (p,)."""
        return self._q

    @property
    def R_inv(self) -> dict:
        """Diagonals of :math:`R_c^{-1}` by class."""
        return dict(self._r)

    @property
    def classes(self) -> tuple:
        """Class names in order."""
        return tuple(self._r)

    @property
    def dim(self) -> int:
        """Spatial dimension p."""
        return self._q.shape[0]

    @property
    def theta(self) -> np.ndarray:
        r"""Log-parameters :math:`\log([\mathrm{diag}\,Q, \mathrm{diag}\,R_c^{-1} \dots])`."""
        return np.log(np.concatenate([self._q, *self._r.values()]))

    @classmethod
    def from_theta(cls, theta, classes) -> Reward:
        """The reward of log-parameters ``theta`` for ``classes`` (in that order).

        Parameters
        ----------
        theta : array_like, shape (p (1 + K),)
        classes : sequence of str, length K
        """
        if isinstance(classes, str) or not isinstance(classes, Sequence):
            raise TypeError("`classes` must be a sequence of class names")
        th = _check.array("theta", theta)
        if th.ndim != 1:
            raise ValueError(f"`theta` must be 1-D, got shape {th.shape}")
        k = len(classes)
        if th.size % (k + 1) or th.size // (k + 1) not in (2, 3):
            raise ValueError(f"`theta` must have p (1 + {k}) entries with p = 2 or 3, got {th.size}")
        if not np.all(np.isfinite(th)):
            raise ValueError("`theta` contains NaN or infinite values")
        p = th.size // (k + 1)
        ex = np.exp(th)
        return cls(ex[:p], {c: ex[p * (i + 1): p * (i + 2)] for i, c in enumerate(classes)})

    def _eval(self, what, x, nominal_point, obstacles):
        p = self.dim
        pos, cls = _obstacles(obstacles, "obstacles", p)
        return _core.reward_eval(
            *self._core(), _point(x, "x", p), _point(nominal_point, "nominal_point", p), pos, cls, what
        )

    def value(self, x, nominal_point, obstacles=()) -> float:
        """:math:`R(x)` at a point ``x`` (p,) with nominal point ``nominal_point`` (p,)."""
        return float(self._eval("value", x, nominal_point, obstacles))

    def gradient(self, x, nominal_point, obstacles=()) -> np.ndarray:
        r""":math:`\nabla_x R = -2 Q (x - x^N) + 2 \sum_j e_j R^{-1} (x - O_j)`, shape (p,)."""
        return self._eval("gradient", x, nominal_point, obstacles)

    def hessian(self, x, nominal_point, obstacles=()) -> np.ndarray:
        r""":math:`\nabla^2_x R = -2 Q + \sum_j e_j (2 R^{-1} - 4 R^{-1}\delta_j \delta_j^\top R^{-1})`.

        Shape (p, p), with :math:`\delta_j = x - O_j`.
        """
        return self._eval("hessian", x, nominal_point, obstacles)

    def theta_gradient(self, x, nominal_point, obstacles=()) -> np.ndarray:
        r""":math:`\partial R / \partial \theta` in the log-parameters, shape (p (1 + K),)."""
        return self._eval("theta_gradient", x, nominal_point, obstacles)

    def mixed(self, x, nominal_point, obstacles=()) -> np.ndarray:
        r""":math:`\partial (\nabla_x R) / \partial \theta`, shape (p, p (1 + K))."""
        return self._eval("mixed", x, nominal_point, obstacles)

    def to_dict(self) -> dict:
        """Plain-data form (lists), for model files."""
        return {"Q": self._q.tolist(), "R_inv": {c: v.tolist() for c, v in self._r.items()}}

    @classmethod
    def from_dict(cls, d: Mapping) -> Reward:
        """Inverse of :meth:`to_dict`."""
        if not isinstance(d, Mapping) or "Q" not in d:
            raise ValueError("`d` must be a dict with keys 'Q' and 'R_inv'")
        return cls(d["Q"], d.get("R_inv", {}))

    def __eq__(self, other) -> bool:
        return (
            isinstance(other, Reward)
            and np.array_equal(self._q, other._q)
            and list(self._r) == list(other._r)
            and all(np.array_equal(self._r[c], other._r[c]) for c in self._r)
        )

    def __hash__(self):
        return hash((tuple(self._q.tolist()), tuple((c, tuple(v.tolist())) for c, v in self._r.items())))

    def __reduce__(self):
        return (Reward, (self._q.copy(), {c: v.copy() for c, v in self._r.items()}))

    def __repr__(self) -> str:
        r = ", ".join(f"{c!r}: {v.tolist()}" for c, v in self._r.items())
        return f"Reward(Q={self._q.tolist()}, R_inv={{{r}}})"


_SOLVERS = ("newton", "lbfgs")


class MPC:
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
        horizon = _check.integer("horizon", horizon, 1)
        lag = _check.real("lag", lag, finite=False)  # its range is the core's check
        u_max = _check.real("u_max", u_max, optional=True, finite=False)
        max_iter = _check.integer("max_iter", max_iter, 1)
        tol = _check.real("tol", tol, finite=False)
        solver = _check.choice("solver", solver, _SOLVERS)
        if d_bounds is not None:
            if isinstance(d_bounds, (str, bytes)) or not isinstance(d_bounds, Sequence) or len(d_bounds) != 2:
                raise TypeError("`d_bounds` must be a pair (d_min, d_max)")
            lo = np.atleast_1d(_check.array("d_bounds", d_bounds[0])).astype(float)
            hi = np.atleast_1d(_check.array("d_bounds", d_bounds[1])).astype(float)
            if lo.ndim != 1 or hi.ndim != 1:
                raise ValueError("`d_bounds`: d_min and d_max must be scalars or 1-D sequences")
            d_bounds = (lo, hi)
        if (A is None) != (B is None):
            missing = "A" if A is None else "B"
            raise ValueError(f"`{missing}` is required: give `A` and `B` together")
        if A is not None:
            A = np.atleast_2d(_check.array("A", A))
            B = np.atleast_2d(_check.array("B", B))
        self.horizon = int(horizon)
        self.lag = float(lag)
        self.u_max = None if u_max is None else float(u_max)
        self.d_bounds = d_bounds
        self.A = A
        self.B = B
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.solver = solver
        _core.mpc_check(self._core())

    def _core(self) -> dict:
        d = {
            "horizon": self.horizon,
            "lag": self.lag,
            "u_max": self.u_max,
            "max_iter": self.max_iter,
            "tol": self.tol,
            "solver": self.solver,
        }
        if self.A is not None:
            d["A"] = np.ascontiguousarray(self.A)
            d["B"] = np.ascontiguousarray(self.B)
        if self.d_bounds is not None:
            d["d_min"] = [float(v) for v in self.d_bounds[0]]
            d["d_max"] = [float(v) for v in self.d_bounds[1]]
        return d

    def to_dict(self) -> dict:
        """Plain-data form (lists), for model files."""
        return {
            "horizon": self.horizon,
            "lag": self.lag,
            "u_max": self.u_max,
            "d_bounds": None if self.d_bounds is None else [v.tolist() for v in self.d_bounds],
            "A": None if self.A is None else self.A.tolist(),
            "B": None if self.B is None else self.B.tolist(),
            "max_iter": self.max_iter,
            "tol": self.tol,
            "solver": self.solver,
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> MPC:
        """Inverse of :meth:`to_dict`."""
        if not isinstance(d, Mapping):
            raise TypeError("`d` must be a dict")
        return cls(**dict(d))

    def __eq__(self, other) -> bool:
        return isinstance(other, MPC) and self.to_dict() == other.to_dict()

    def __reduce__(self):
        return (MPC.from_dict, (self.to_dict(),))

    def __repr__(self) -> str:
        items = ", ".join(f"{k}={v!r}" for k, v in self.to_dict().items() if v is not None)
        return f"MPC({items})"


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
    """

    __slots__ = ("path", "offsets", "commands", "iterations", "converged")

    def __init__(self, path, offsets, commands, iterations, converged):
        self.path = path
        self.offsets = offsets
        self.commands = commands
        self.iterations = iterations
        self.converged = converged

    @classmethod
    def _from_core(cls, d: dict) -> Plan:
        return cls(d["path"], d["offsets"], d["commands"], d["iterations"], d["converged"])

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
    nom = _path(nominal, "nominal", reward.dim)
    pos, cls = _obstacles(obstacles, "obstacles", reward.dim)
    return Plan._from_core(_core.plan(nom, pos, cls, *reward._core(), mpc._core()))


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
    if isinstance(nominal, (list, tuple)) and len(nominal) > 0 and _is_path_like(nominal[0]):
        noms = [_path(n, f"nominal[{i}]", reward.dim) for i, n in enumerate(nominal)]
        if len(noms) != len(environments):
            raise ValueError(
                f"`nominal`: give one path or one per environment ({len(environments)}), got {len(noms)}"
            )
    else:
        noms = [_path(nominal, "nominal", reward.dim)]
    envs = [_obstacles(e, f"environments[{i}]", reward.dim) for i, e in enumerate(environments)]
    out = _core.plan_batch(noms, envs, *reward._core(), mpc._core(), n_threads)
    return [Plan._from_core(d) for d in out]


def path_normals(nominal) -> np.ndarray:
    """The normal bases :math:`N_t` along a path, shape (T, p, m).

    2-D: the left normal of the unit tangent; 3-D: a rotation-minimising frame (double
    reflection). Tangents are central differences inside, one-sided at the ends.
    """
    return _core.path_normals(_path(nominal, "nominal"))
