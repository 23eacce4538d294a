"""The three tiers as one task model: :class:`TaskModel`."""

from __future__ import annotations

import json
import os
from typing import Callable, Optional, Sequence

import numpy as np

from . import _check, _core
from .demo import Demo, Obstacle
from .errors import NotFittedError
from .io import parse_json

__all__ = ["TaskModel"]


def _sequence(v, name: str, what: str) -> list:
    if isinstance(v, (str, bytes, Obstacle, Demo)):
        raise TypeError(f"`{name}` must be a sequence of {what}, got {type(v).__name__}")
    try:
        return list(v)
    except TypeError:
        raise TypeError(f"`{name}` must be a sequence of {what}, got {type(v).__name__}") from None


def _obstacle_arrays(obstacles, name: str, p: int):
    obstacles = _sequence(obstacles, name, "lfd.Obstacle")
    for o in obstacles:
        if not isinstance(o, Obstacle):
            raise TypeError(f"`{name}` must hold lfd.Obstacle objects, got {type(o).__name__}")
        if o.position.size != p:
            raise ValueError(
                f"`{name}`: obstacle {o!r} has {o.position.size} coordinates, the task has p = {p}"
            )
    pos = np.array([o.position for o in obstacles], dtype=float).reshape(len(obstacles), p)
    return pos, [o.cls for o in obstacles]


def _demos_arg(demos, name: str = "demos"):
    if isinstance(demos, Demo):
        raise TypeError(f"`{name}` must be a list of lfd.Demo, got a single Demo")
    try:
        demos = list(demos)
    except TypeError:
        raise TypeError(f"`{name}` must be a list of lfd.Demo, got {type(demos).__name__}") from None
    if not demos:
        raise ValueError(f"`{name}` is empty: give at least one demonstration")
    for d in demos:
        if not isinstance(d, Demo):
            raise TypeError(f"`{name}` must hold lfd.Demo objects, got {type(d).__name__}")
    p = demos[0].dim
    for i, d in enumerate(demos):
        if d.dim != p:
            raise ValueError(f"`{name}`: demo {i} has dimension {d.dim}, demo 0 has {p}")
    return demos, [(np.ascontiguousarray(d.points), *_obstacle_arrays(d.obstacles, name, p)) for d in demos]


def _point(v, name: str, p: int):
    if v is None:
        return None
    a = _check.array(name, v)
    if a.shape != (p,):
        raise ValueError(f"`{name}` must have shape ({p},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"`{name}` contains NaN or infinite values")
    return np.ascontiguousarray(a)


def _points(v, name: str, p: int, n: int):
    a = _check.array(name, v)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"`{name}` contains NaN or infinite values")
    if a.ndim == 1:
        a = np.broadcast_to(a, (n, a.shape[0]))
    if a.shape != (n, p):
        raise ValueError(f"`{name}` must have shape ({n}, {p}) or ({p},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"`{name}` contains NaN or infinite values")
    return np.ascontiguousarray(a)


def _why(e: BaseException) -> str:
    return f"missing key {e}" if isinstance(e, KeyError) else str(e) or type(e).__name__


def _settings_from_core(params) -> dict:
    """The constructor's arguments from the core's ``params`` section of a model file."""
    from .dmp import DMP
    from .mpc import MPC

    if not isinstance(params, dict) or not isinstance(params.get("mpc"), dict):
        raise TypeError("'params' and 'params.mpc' must be objects")
    mpc = params["mpc"]
    solvers = {"ProjectedNewton": "newton", "Lbfgs": "lbfgs"}
    if mpc["solver"] not in solvers:
        raise ValueError(f"unknown solver {mpc['solver']!r}")
    kw = dict(
        horizon=mpc["horizon"], u_max=mpc["u_max"], d_bounds=mpc["d_bounds"],
        max_iter=mpc["max_iter"], tol=mpc["tol"], solver=solvers[mpc["solver"]],
    )  # fmt: skip
    dyn = mpc["dynamics"]
    if not isinstance(dyn, dict) or len(dyn) != 1:
        raise TypeError("'params.mpc.dynamics' must be {\"Lag\": a} or {\"Linear\": {...}}")
    if "Lag" in dyn:
        kw["lag"] = dyn["Lag"]
    else:
        lin = dyn["Linear"]
        k = _check.integer("params.mpc.dynamics.Linear.k", lin["k"], 1, 3)
        kw["A"] = np.reshape(_check.array("A", lin["a"]), (k, k))
        kw["B"] = np.reshape(_check.array("B", lin["b"]), (k, k))
    if not isinstance(params["dmp"], dict):
        raise TypeError("'params.dmp' must be an object")
    return dict(
        n_components=params["n_components"], exclude_radius=params["exclude_radius"],
        n_samples=params["n_samples"], dmp=DMP(**params["dmp"]), mpc=MPC(**kw),
        classes=params["classes"], n_starts=params["n_starts"], max_iter=params["max_iter"],
        seed=params["seed"], n_threads=params["n_threads"],
    )  # fmt: skip


def _comparable(settings: dict) -> dict:
    """``get_params()`` without what a model file's core section does not record."""
    out = dict(settings)
    out["dmp"] = {k: v for k, v in settings["dmp"]["params"].items() if k != "n_threads"}
    mpc = dict(settings["mpc"])
    if mpc.get("A") is not None:
        mpc.pop("lag")  # ignored with user dynamics
    out["mpc"] = mpc
    return out


def _first_difference(a, b, where: str = "") -> Optional[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            d = _first_difference(a.get(k), b.get(k), f"{where}.{k}" if where else k)
            if d is not None:
                return d
        return None
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return f"{where} ({list(a)!r} != {list(b)!r})"
        for i, (x, y) in enumerate(zip(a, b)):
            d = _first_difference(x, y, f"{where}[{i}]")
            if d is not None:
                return d
        return None
    return None if a == b else f"{where} ({a!r} != {b!r})"


class TaskModel:
    r"""A task learnt from demonstrations in three tiers (Ghalamzan et al., ICRA 2015).

    1. **Mimic**: a GMM over the (time, position) points of all demos, leaving out points closer
       than ``exclude_radius`` to an obstacle of their demo; GMR gives the nominal path
       :math:`x^N` (T, p) (:func:`lfd.nominal_path`).
    2. **Imitate**: a DMP learnt from :math:`x^N` (sampled at :math:`dt = 1/(T-1)`, duration 1)
       carries it to a new start and goal (:class:`lfd.DMP`).
    3. **Emulate**: inverse optimal control (:class:`lfd.IOC`) learns the reward of eq. (5),
       :math:`R(x) = -(x - x^N)^T Q (x - x^N) - \sum_j \exp(-(x - O_j)^T R_{c(j)}^{-1} (x - O_j))`,
       so that the receding-horizon MPC (:class:`lfd.MPC`) reproduces the demos.

    Parameters
    ----------
    n_components : int, default 4
        GMM components (the paper's K).
    exclude_radius : float, default 0.0
        Demo points closer than this to an obstacle of their demo are left out of the GMM.
    n_samples : int, optional
        Common length T of the resampled demos (default: the first demo's length).
    dmp : lfd.DMP, optional
        DMP settings (an unfitted :class:`lfd.DMP`; default ``lfd.DMP()``).
    mpc : lfd.MPC, optional
        MPC settings (default ``lfd.MPC()``).
    classes : sequence of str, optional
        Object classes to learn a response for (default: every class in the demos, sorted).
    n_starts : int, default 1
        IOC starting points (the first from the demos' clearances, the others seeded around it).
    max_iter : int, default 100
        IOC iterations per start.
    seed : int, default 0
        Seed of every random choice.
    n_threads : int, optional
        Threads of the parallel parts (default: all cores).

    Attributes
    ----------
    nominal_ : ndarray (T, p)
        The GMR nominal path.
    nominal_cov_ : ndarray (T, p, p)
        The GMR covariance at each sample.
    mixture_ : lfd.GaussianMixture
        The mixture over (t, x).
    dmp_ : lfd.DMP
        The DMP learnt from the nominal path.
    reward_ : lfd.Reward
        The learnt reward.
    classes_ : tuple of str
        The learnt classes, in the order of ``reward_.theta``.
    report_ : dict
        The IOC report (loss per iteration, forward solves, termination, wall time, ...).
    start_, goal_ : ndarray (p,)
        Start and goal of the nominal path.

    Examples
    --------
    >>> import lfd
    >>> sc = lfd.scenarios.corridor(seed=0)
    >>> model = lfd.TaskModel(mpc=sc.mpc, exclude_radius=0.04).fit(sc.train)   # doctest: +SKIP
    >>> path = model.reproduce(obstacles=[lfd.Obstacle([0.1, 0.01], "marker")])  # doctest: +SKIP
    """

    def __init__(
        self,
        n_components: int = 4,
        exclude_radius: float = 0.0,
        n_samples: Optional[int] = None,
        dmp=None,
        mpc=None,
        classes: Optional[Sequence[str]] = None,
        n_starts: int = 1,
        max_iter: int = 100,
        seed: int = 0,
        n_threads: Optional[int] = None,
    ):
        from .dmp import DMP
        from .mpc import MPC

        n_components = _check.integer("n_components", n_components, 1)
        exclude_radius = _check.real("exclude_radius", exclude_radius, 0.0)
        n_samples = _check.integer("n_samples", n_samples, 3, optional=True)
        dmp = DMP() if dmp is None else dmp
        if not isinstance(dmp, DMP):
            raise TypeError(f"`dmp` must be an lfd.DMP, got {type(dmp).__name__}")
        mpc = MPC() if mpc is None else mpc
        if not isinstance(mpc, MPC):
            raise TypeError(f"`mpc` must be an lfd.MPC, got {type(mpc).__name__}")
        if classes is not None:
            classes = _sequence(classes, "classes", "class names (str)")
            if not all(isinstance(c, str) for c in classes):
                raise TypeError("`classes` must be a sequence of class names (str)")
            classes = tuple(classes)
        n_starts = _check.integer("n_starts", n_starts, 1)
        max_iter = _check.integer("max_iter", max_iter, 1)
        seed = _check.seed("seed", seed)
        n_threads = _check.threads("n_threads", n_threads)
        self.n_components = int(n_components)
        self.exclude_radius = exclude_radius
        self.n_samples = None if n_samples is None else int(n_samples)
        self.dmp = dmp
        self.mpc = mpc
        self.classes = classes
        self.n_starts = int(n_starts)
        self.max_iter = int(max_iter)
        self.seed = int(seed)
        self.n_threads = n_threads
        self._core = None

    # ---- fitting --------------------------------------------------------------------------

    def _ioc_settings(self) -> dict:
        return {"n_starts": self.n_starts, "max_iter": self.max_iter, "n_threads": self.n_threads}

    def fit(
        self, demos: Sequence[Demo], callback: Optional[Callable[[int, float], object]] = None
    ) -> TaskModel:
        """Learn the task from demonstrations (mimic, imitate, emulate).

        Parameters
        ----------
        demos : sequence of lfd.Demo
            Demonstrations with the obstacles of their environments; different lengths are
            resampled to a common T by linear interpolation in normalised time.
        callback : callable, optional
            ``callback(iteration, loss)`` after each IOC iteration, with the GIL held only for
            the call; return ``False`` to stop the fit there (the best point so far is kept). An
            exception in it propagates; Ctrl-C raises :class:`KeyboardInterrupt`.

        Returns
        -------
        self
        """
        if callback is not None and not callable(callback):
            raise TypeError("`callback` must be callable")
        _, core_demos = _demos_arg(demos)
        self._core = _core.task_fit(
            core_demos,
            n_components=self.n_components,
            exclude_radius=self.exclude_radius,
            n_samples=self.n_samples,
            seed=self.seed,
            dmp=self.dmp._core_params(),
            mpc=self.mpc._core(),
            classes=None if self.classes is None else list(self.classes),
            ioc=self._ioc_settings(),
            callback=callback,
        )
        return self

    def _fitted(self):
        if self._core is None:
            raise NotFittedError("this TaskModel is not fitted yet: call fit first")
        return self._core

    # ---- fitted attributes ----------------------------------------------------------------

    @property
    def is_fitted(self) -> bool:
        """Whether :meth:`fit` (or :meth:`load`) has run."""
        return self._core is not None

    @property
    def nominal_(self) -> np.ndarray:
        return self._fitted().nominal()

    @property
    def nominal_cov_(self) -> np.ndarray:
        return self._fitted().nominal_cov()

    @property
    def start_(self) -> np.ndarray:
        return self._fitted().start()

    @property
    def goal_(self) -> np.ndarray:
        return self._fitted().goal()

    @property
    def reward_(self):
        from .mpc import Reward

        q, classes, r_inv = self._fitted().reward()
        return Reward(q, {c: r for c, r in zip(classes, r_inv)})

    @property
    def classes_(self) -> tuple:
        return tuple(self._fitted().reward()[1])

    @property
    def report_(self) -> dict:
        return json.loads(self._fitted().report_json())

    @property
    def mixture_(self):
        from .gmm import GaussianMixture

        m = json.loads(self._fitted().mixture_json())
        return GaussianMixture._from_core_dict(m) if hasattr(GaussianMixture, "_from_core_dict") else m

    @property
    def dmp_(self):
        from .dmp import DMP

        d = self.dmp.to_dict()
        d["model"] = json.loads(self._fitted().dmp_json())
        d["params"]["n_threads"] = self.dmp.n_threads
        return DMP.from_dict(d)

    # ---- using the model ------------------------------------------------------------------

    def nominal_for(self, start=None, goal=None) -> np.ndarray:
        """The nominal path carried to ``start`` and ``goal`` by the DMP, shape (T, p).

        With neither given (or both equal to the nominal's own) it is :attr:`nominal_` itself.
        """
        core = self._fitted()
        p = core.dim()
        return core.nominal_for(_point(start, "start", p), _point(goal, "goal", p))

    def reproduce(self, start=None, goal=None, obstacles: Sequence[Obstacle] = (), return_plan: bool = False):
        """Plan the task from ``start`` to ``goal`` around ``obstacles``.

        The DMP carries the nominal path to the new start and goal (:meth:`nominal_for`); the MPC
        with the learnt reward plans around the obstacles.

        Parameters
        ----------
        start, goal : array_like (p,), optional
            Default: the nominal path's own.
        obstacles : sequence of lfd.Obstacle
            Every class must be one the model learnt (``classes_``).
        return_plan : bool, default False
            Return the whole :class:`lfd.Plan` (offsets, commands, solver status) instead of the path.

        Returns
        -------
        path : ndarray (T, p), or lfd.Plan
        """
        from .mpc import Plan

        core = self._fitted()
        p = core.dim()
        pos, cls = _obstacle_arrays(obstacles, "obstacles", p)
        d = core.reproduce(_point(start, "start", p), _point(goal, "goal", p), pos, cls)
        return Plan._from_core(d) if return_plan else d["path"]

    def reproduce_batch(self, starts, goals, environments) -> list:
        """:meth:`reproduce` for many (start, goal, obstacles) in parallel; a list of (T, p) paths.

        ``starts`` and ``goals`` are (n, p) arrays or one (p,) point for all; ``environments`` a
        list of n obstacle lists.
        """
        core = self._fitted()
        p = core.dim()
        environments = _sequence(environments, "environments", "obstacle lists")
        n = len(environments)
        envs = [_obstacle_arrays(e, f"environments[{i}]", p) for i, e in enumerate(environments)]
        plans = core.reproduce_batch(
            _points(starts, "starts", p, n), _points(goals, "goals", p, n), envs, self.n_threads
        )
        return [d["path"] for d in plans]

    def score(self, demos: Sequence[Demo], goals=None) -> dict:
        """Section V's scores per demo: ``{"mse_r", "mse_av", "pr"}``, arrays of shape (D,).

        Each demo (resampled to T) is reproduced in its environment from the nominal's start to
        ``goals[i]`` (default: the nominal's goal). ``MSE_R`` is the mean squared distance of the
        reproduction to the demo, ``MSE_av`` that of the nominal path for that goal, and
        ``Pr = (MSE_av - MSE_R) / MSE_av * 100``.
        """
        core = self._fitted()
        demos, core_demos = _demos_arg(demos)
        if goals is not None:
            goals = _points(goals, "goals", core.dim(), len(demos))
        r, av, pr = core.score(core_demos, goals)
        return {"mse_r": np.array(r), "mse_av": np.array(av), "pr": np.array(pr)}

    # ---- persistence ----------------------------------------------------------------------

    def get_params(self) -> dict:
        """The constructor's settings as a JSON-able dict."""
        return {
            "n_components": self.n_components,
            "exclude_radius": self.exclude_radius,
            "n_samples": self.n_samples,
            "dmp": self.dmp.to_dict(),
            "mpc": self.mpc.to_dict(),
            "classes": None if self.classes is None else list(self.classes),
            "n_starts": self.n_starts,
            "max_iter": self.max_iter,
            "seed": self.seed,
            "n_threads": self.n_threads,
        }

    def to_json(self) -> str:
        """The fitted model in lfd's versioned JSON format (``"format": "lfd-task-model"``)."""
        core = json.loads(self._fitted().to_json())
        core["python"] = self.get_params()
        return json.dumps(core)

    @classmethod
    def from_json(cls, s: str, classes: Optional[Sequence[str]] = None) -> TaskModel:
        """Read a model from :meth:`to_json`'s string; ``classes`` checks the learnt classes."""
        from .dmp import DMP
        from .mpc import MPC

        if isinstance(s, (bytes, bytearray)):
            try:
                s = bytes(s).decode("utf-8")
            except UnicodeDecodeError as e:
                raise ValueError(f"model format: not UTF-8 text (byte {e.start})") from None
        if not isinstance(s, str):
            raise TypeError(f"`s` must be a str, got {type(s).__name__}")
        data = parse_json(s, "model format: ")
        if not isinstance(data, dict):
            raise ValueError("model format: not an lfd task model")
        py = data.pop("python", None)
        try:
            core_json = json.dumps(data)
        except (RecursionError, ValueError) as e:
            raise ValueError(f"model format: not an lfd task model ({type(e).__name__})") from None
        core = _core.TaskModelCore.from_json(core_json, None if classes is None else list(classes))
        # The core's "params" are the settings the model plans with; the "python" section (the
        # constructor's arguments) must agree with them.
        try:
            obj = cls(**_settings_from_core(data["params"]))
        except (KeyError, TypeError, IndexError, ValueError) as e:
            raise ValueError(f"model format: corrupted 'params' ({_why(e)})") from None
        if py is not None:
            try:
                given = cls(
                    n_components=py["n_components"],
                    exclude_radius=py["exclude_radius"],
                    n_samples=py["n_samples"],
                    dmp=DMP.from_dict(py["dmp"]),
                    mpc=MPC.from_dict(py["mpc"]),
                    classes=py["classes"],
                    n_starts=py["n_starts"],
                    max_iter=py["max_iter"],
                    seed=py["seed"],
                    n_threads=py["n_threads"],
                )
            except (KeyError, TypeError, IndexError, ValueError) as e:
                raise ValueError(f"model format: corrupted settings ({_why(e)})") from None
            where = _first_difference(_comparable(given.get_params()), _comparable(obj.get_params()))
            if where is not None:
                raise ValueError(
                    "model format: corrupted settings: the 'python' section disagrees with 'params' "
                    f"at {where}"
                )
            obj = given
        obj._core = core
        return obj

    def save(self, path) -> None:
        """Write the fitted model to ``path`` (JSON, see :meth:`to_json`)."""
        s = self.to_json()
        with open(os.fspath(path), "w", encoding="utf-8") as f:
            f.write(s)

    @classmethod
    def load(cls, path, classes: Optional[Sequence[str]] = None) -> TaskModel:
        """Read a model written by :meth:`save` (``ValueError`` for a corrupted or foreign file)."""
        path = os.fspath(path)
        if not os.path.exists(path):
            raise FileNotFoundError(f"{path}: no such file")
        with open(path, "rb") as f:
            s = f.read()
        try:
            return cls.from_json(s, classes)
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None

    def __reduce__(self):
        if self._core is None:
            return (TaskModel._from_params, (self.get_params(),))
        return (TaskModel.from_json, (self.to_json(),))

    @classmethod
    def _from_params(cls, params: dict) -> TaskModel:
        from .dmp import DMP
        from .mpc import MPC

        p = dict(params)
        p["dmp"] = DMP.from_dict(p["dmp"])
        p["mpc"] = MPC.from_dict(p["mpc"])
        return cls(**p)

    def __repr__(self) -> str:
        state = f"fitted, classes={self.classes_!r}" if self.is_fitted else "not fitted"
        return f"TaskModel(n_components={self.n_components}, exclude_radius={self.exclude_radius}; {state})"
