"""The three tiers as one task model: :class:`TaskModel`."""

from __future__ import annotations

import os
import warnings
from typing import Callable, NamedTuple, Optional, Sequence

import numpy as np

from . import _check, _core
from .demo import Demo, Obstacle
from .dmp import DMP
from .errors import LfdWarning, NotFittedError
from .gmm import GaussianMixture
from .ioc import IOCReport
from .limits import MARGIN as _MARGIN
from .limits import Limits, _given
from .mpc import MPC, Plan, Reward

__all__ = ["TaskModel", "Trajectory", "OrientationTrajectory", "select_n_components", "AUTO_COMPONENTS"]

#: The constructor's arguments (scikit-learn's ``get_params``), in its order.
_PARAM_NAMES = (
    "n_components", "exclude_radius", "n_samples", "dmp", "mpc", "classes", "n_starts", "max_iter",
    "seed", "n_threads", "soft_exclusion", "refine_rounds",
)  # fmt: skip

#: The range of K that ``n_components="auto"`` searches (:func:`select_n_components`).
# The core's private ``task::AUTO_CANDIDATES`` (1..=10) has no binding: keep the two in step.
AUTO_COMPONENTS = range(1, 11)


class Trajectory(NamedTuple):
    r"""A timed path a robot can run: :meth:`TaskModel.reproduce` with a ``duration``.

    Attributes
    ----------
    t : ndarray (T,)
        Sample times :math:`t_j = j D / (T - 1)`, from 0 to the duration :math:`D`.
    x : ndarray (T, p)
        Positions (the planned path).
    xd : ndarray (T, p)
        Velocities: second-order finite differences of ``x`` at the times ``t`` (central inside,
        one-sided at the ends; equal to ``numpy.gradient(x, t, axis=0, edge_order=2)``).
    xdd : ndarray (T, p)
        Accelerations: second differences :math:`(x_{j+1} - 2 x_j + x_{j-1}) / \Delta t^2`
        inside, the second-order one-sided stencil :math:`(2 x_0 - 5 x_1 + 4 x_2 - x_3) /
        \Delta t^2` at the ends (the linear extrapolation of the inner ones). The
        accelerations are exact for cubic paths, the velocities for quadratic ones (errors
        :math:`O(\Delta t^2)` otherwise).
    """

    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray


def _duration(duration) -> float:
    if isinstance(duration, bool) or not isinstance(duration, (int, float, np.integer, np.floating)):
        raise TypeError(f"`duration` must be a number of seconds, got {type(duration).__name__}")
    return float(duration)


class OrientationTrajectory(NamedTuple):
    r"""The orientations of a pose model run in a duration: :meth:`TaskModel.reproduce_orientations`
    with a ``duration``.

    Attributes
    ----------
    t : ndarray (T,)
        Sample times :math:`t_j = j D / (T - 1)` (those of :class:`Trajectory`).
    q : ndarray (T, 4)
        Unit quaternions (w, x, y, z), sign-continuous, one per planned point.
    omega : ndarray (T, 3)
        Angular velocities (world frame, rad/s): the quaternion DMP's, :math:`\omega_D(t) =
        \omega_1(t / D) / D`.
    """

    t: np.ndarray
    q: np.ndarray
    omega: np.ndarray


def timed(x, duration: float) -> Trajectory:
    """The :class:`Trajectory` of a path ``x`` (T >= 3 samples, equally spaced) run in ``duration``.

    Computed by the core (``trajectory::timed``, equations in :class:`Trajectory`). With T = 3 the
    acceleration is the one second difference at every sample.
    """
    tr = _core.timed(_check.array("x", x, 2), _duration(duration))
    return Trajectory(tr.t, tr.x, tr.xd, tr.xdd)


# ---- n_components="auto": the BIC over K ---------------------------------------------------------


def select_n_components(
    demos: Sequence[Demo],
    exclude_radius: float = 0.0,
    n_samples: Optional[int] = None,
    seed: int = 0,
    candidates=AUTO_COMPONENTS,
    n_threads: Optional[int] = None,
    soft_exclusion: bool = False,
) -> tuple:
    r"""The number of GMM components of the nominal path chosen by the BIC.

    For each :math:`K` in ``candidates`` (default 1 to 10) the mixture of the task model's
    mimic tier is fitted (:func:`lfd.nominal_path`'s resampling, exclusion and ``seed``) and
    scored by :math:`\mathrm{BIC}(K) = -2 \sum_i w_i \log p(t_i, x_i) + n_K \log \sum_i w_i`
    with the points' weights :math:`w_i` (1, or 0 for points within ``exclude_radius`` of an
    obstacle of their demo; with ``soft_exclusion`` :math:`1 - \exp(-d_i^2 / r^2)`) and
    :math:`n_K` free parameters. The smallest BIC wins (ties: the smaller K). Candidates with more
    components than points are skipped.

    Returns
    -------
    k : int
        The chosen number of components.
    bic : dict
        ``{K: BIC}`` for every candidate tried.
    """
    demos, _ = _demos_arg(demos)
    params = _core.NominalParams(
        1,
        exclude_radius=_check.real("exclude_radius", exclude_radius, finite=False),
        soft_exclusion=bool(soft_exclusion),
        n_samples=_check.integer("n_samples", n_samples, None, optional=True),
        seed=_check.seed("seed", seed),
        n_threads=_check.threads("n_threads", n_threads),
    )
    # K < 1 is skipped, as 0 is by the core
    ks = [max(int(_check.integer("candidates", k, None)), 0) for k in candidates]
    points = [np.ascontiguousarray(d.points) for d in demos]
    obstacles = [[o.position for o in d.obstacles] for d in demos]
    sel = _core.select_n_components(points, obstacles, params, ks)
    return int(sel.n_components), dict(zip(sel.candidates.tolist(), sel.bic.tolist()))


# ---- argument conversion -------------------------------------------------------------------------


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
    # each Demo's obstacles have its dimension; the core checks that the demos agree
    core = [d._to_core() for d in demos]
    return demos, core


def _orientations(demos) -> Optional[list]:
    """The demos' orientations when every demo has them (the pose tier), else None (with an
    :class:`LfdWarning` when only some have them: the model learns positions only)."""
    have = sum(d.orientations is not None for d in demos)
    if have == len(demos):
        return [d.orientations for d in demos]
    if have:
        warnings.warn(
            f"only {have} of {len(demos)} demos have orientations: the model learns positions only "
            "(give orientations for every demo to learn the pose)",
            LfdWarning,
            stacklevel=3,
        )
    return None


def _point(v, name: str):
    """A start or goal as a 1-D array (its length and values are checked by the core)."""
    return None if v is None else _check.array(name, v, 1)


def _points(v, name: str, n: int):
    """Starts or goals: ``(n, p)``, or one ``(p,)`` point for all (the shapes checked by the
    core; the values here too, so that an empty batch still rejects NaN)."""
    a = _check.array(name, v, (1, 2), finite=True)
    return np.ascontiguousarray(np.broadcast_to(a, (n, a.shape[0]))) if a.ndim == 1 else a


def _via(via, p: int, name: str = "via"):
    """Via-points ``[(t, x), ...]`` as times (k,) and points (k, p), or (None, None)."""
    if via is None:
        return None, None
    if isinstance(via, (str, bytes)) or not hasattr(via, "__len__"):
        raise TypeError(f"`{name}` must be a sequence of (t, point) pairs, got {type(via).__name__}")
    times, points = [], []
    for k, item in enumerate(via):
        if isinstance(item, (str, bytes)) or not hasattr(item, "__len__") or len(item) != 2:
            raise TypeError(f"`{name}[{k}]` must be a (t, point) pair, got {item!r}")
        times.append(_check.real(f"{name}[{k}] time", item[0]))
        points.append(_check.array(f"{name}[{k}] point", item[1], 1, finite=True))
        if points[-1].shape != (p,):
            raise ValueError(f"`{name}[{k}] point` must have shape ({p},), got {points[-1].shape}")
    if not times:
        return None, None
    return np.array(times, dtype=float), np.ascontiguousarray(np.vstack(points))


class TaskModel:
    r"""A task learnt from demonstrations in three tiers (Ghalamzan et al., ICRA 2015).

    1. **Mimic**: a GMM over the (time, position) points of all demos, leaving out points closer
       than ``exclude_radius`` to an obstacle of their demo; GMR gives the nominal path
       :math:`x^N` (T, p) (:func:`lfd.nominal_path`).
    2. **Emulate**: inverse optimal control (:class:`lfd.IOC`) learns the reward of eq. (5),
       :math:`R(x) = -(x - x^N)^T Q (x - x^N) - \sum_j \exp(-(x - O_j)^T R_{c(j)}^{-1} (x - O_j))`,
       so that the receding-horizon MPC (:class:`lfd.MPC`) reproduces the demos.
    3. **Refinement** (``refine_rounds`` times; not in the paper): the demos' detours around their
       obstacles pull the GMR nominal towards them. With the learnt reward, the MPC's plans
       :math:`p_i` around :math:`x^N` in the demos' environments give each demo's detour
       :math:`p_i - x^N`; the nominal becomes the mean of the demos with their detours taken out,
       :math:`x^N \leftarrow \frac1N \sum_i (x_i - (p_i - x^N))` (sample by sample), and the IOC
       is fitted again from the previous reward (its start and prior centre). At a fixed point
       the model's plans average to the demos' average. ``nominal_cov_`` and ``mixture_`` stay
       the GMR's (the demos' spread).
    4. **Imitate**: a DMP learnt from :math:`x^N` (sampled at :math:`dt = 1/(T-1)`, duration 1)
       carries it to a new start and goal (:class:`lfd.DMP`; by default the hybrid form, which
       scales each coordinate whose motion the start-to-goal amplitude spans as the paper's 2002
       form does and rotates and scales the others with the start-to-goal vector, started with
       the nominal's start velocity and reaching the goal).

    **Demos without obstacles** (most recordings: handwriting, surgical trials) fit as well, and so
    do demos with obstacles in some only. With no obstacle class in the demos the emulate tier has
    nothing to learn: ``classes_`` is empty, the reward is :math:`Q = I / l^2` (:math:`l` the
    nominal's largest coordinate range; no demo determines it, since every plan without obstacles
    is the nominal path itself) and ``report_["status"]`` is ``"zero_gradient"``. The refinement
    then makes the nominal the demos' pointwise mean (their detours are zero). :meth:`reproduce`
    refuses an obstacle of a class the model never saw (ValueError naming it), and :meth:`score`
    gives ``pr`` NaN for a demo without obstacles.

    Parameters
    ----------
    n_components : int or "auto", default 5
        GMM components (the paper's K; the paper used 4, 5 is what leave-one-out cross-validation
        picks on the corridor, sweep and reach3d scenarios, docs/model-selection.md). ``"auto"``:
        the K in 1 to 10 with the smallest BIC of the mixture over the demos' points
        (:func:`select_n_components`, seeded with ``seed``);
        the chosen K is ``n_components_`` after the fit.
    exclude_radius : float, default 0.0
        Demo points closer than this to an obstacle of their demo are left out of the GMM.
    soft_exclusion : bool, default False
        Down-weight demo points near obstacles smoothly instead: weight
        :math:`1 - \exp(-d^2 / r^2)` at distance :math:`d` from the nearest obstacle of their demo,
        :math:`r` = ``exclude_radius`` (measured on the corridor and sweep scenarios, seeds 0-7,
        ``exclude_radius=0.03``, ``n_components="auto"``: mean rms distance of the nominal to the
        true one 1.47 -> 1.16 mm and 2.15 -> 2.11 mm; the end-to-end test MSE_R is mixed, so the
        default stays the paper's hard radius).
    n_samples : int, optional
        Common length T of the resampled demos (default: the first demo's length).
    dmp : lfd.DMP, optional
        DMP settings (an unfitted :class:`lfd.DMP`, used as given). Default None: **the demos
        choose** the form and how a new start carries the nominal (``start_rule_``). Each of the
        forms ``"hybrid"``, ``"2013"`` and ``"invariant"`` (the DMP's other settings its defaults),
        with either start rule and with the conditioning on the demos (:meth:`nominal_for`, its
        shrinkage chosen for the candidate), predicts each demo left out from the others and its
        own first and last point; the prior (hybrid, ``"perturbation"``) stays unless a
        candidate's leave-one-out error is lower by a paired t-statistic above 2 over the demos
        and by at least 10% on the mean, and then the lowest wins (see the core's ``task`` module
        docs). Demos that differ by noise only (the built-in scenarios) keep the prior. A DMP given
        keeps its form; the start rule is chosen either way.
        The hybrid form scales each coordinate whose demonstrated start-to-goal amplitude spans
        its range as the paper's ``"2002"`` form does and rotates and scales the others with the
        start-to-goal vector as ``"invariant"`` does (chosen from ``benches/accuracy.py``, see
        docs/accuracy.md). Rollouts start with the nominal's start velocity carried to the new
        start and goal (``start_velocity="learnt"``) and reach the goal (the DMP's goal correction).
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
    refine_rounds : int, default 2
        Rounds of the nominal's refinement (step 3 above; 0 to 10, 0 is the paper's pipeline).
        Each round costs one more IOC fit (started from the last reward). Measured with
        ``benches/accuracy.py`` (seeds 0-7): see docs/accuracy.md.

    Attributes
    ----------
    nominal_ : ndarray (T, p)
        The nominal path: the GMR nominal, refined ``refine_rounds`` times.
    nominal_cov_ : ndarray (T, p, p)
        The GMR covariance at each sample.
    mixture_ : lfd.GaussianMixture
        The mixture over (t, x).
    dmp_ : lfd.DMP
        The DMP learnt from the nominal path (in the chosen form when ``dmp`` is None).
    start_rule_ : str
        ``"perturbation"``: a start within the demos' spread of the nominal's is a perturbation
        the DMP returns from (:meth:`nominal_for`); ``"frame"``: every start moves the DMP's
        frame (the learnt shape carried to the new start). Chosen from the demos at fit time.
    reward_ : lfd.Reward
        The learnt reward.
    classes_ : tuple of str
        The learnt classes, in the order of ``reward_.theta``.
    report_ : dict
        The IOC report as a plain dict, :meth:`lfd.IOCReport.to_dict` (loss per iteration,
        forward solves, termination, wall time, ...).
    start_, goal_ : ndarray (p,)
        Start and goal of the nominal path.
    n_components_ : int
        The number of GMM components used (``n_components``, or the one ``"auto"`` chose).
    coverage_ : dict or None
        ``{"starts": (D, p), "goals": (D, p)}``: the demos' first and last points, against which
        :meth:`reproduce` checks a requested start and goal (``None`` for a model saved by an
        lfd that did not record them; then the nominal's own start and goal are used).

    Examples
    --------
    >>> import lfd
    >>> sc = lfd.paper.scenarios.corridor(seed=0)
    >>> model = lfd.TaskModel(mpc=sc.mpc, exclude_radius=0.04).fit(sc.train)   # doctest: +SKIP
    >>> path = model.reproduce(obstacles=[lfd.Obstacle([0.1, 0.01], "marker")])  # doctest: +SKIP
    """

    def __init__(
        self,
        n_components=5,
        exclude_radius: float = 0.0,
        n_samples: Optional[int] = None,
        dmp=None,
        mpc=None,
        classes: Optional[Sequence[str]] = None,
        n_starts: int = 1,
        max_iter: int = 100,
        seed: int = 0,
        n_threads: Optional[int] = None,
        soft_exclusion: bool = False,
        refine_rounds: int = 2,
    ):
        self.n_components = n_components
        self.exclude_radius = exclude_radius
        self.n_samples = n_samples
        self.dmp = dmp
        self.mpc = mpc
        self.classes = classes
        self.n_starts = n_starts
        self.max_iter = max_iter
        self.seed = seed
        self.n_threads = n_threads
        self.soft_exclusion = soft_exclusion
        self.refine_rounds = refine_rounds
        self._core = None

    # ---- scikit-learn's estimator contract --------------------------------------------------

    def get_params(self, deep: bool = True) -> dict:
        """The constructor's arguments, as given (scikit-learn's contract).

        With ``deep``, the nested estimators' parameters too (``dmp__<name>``, where ``dmp``
        has a ``get_params``).
        """
        out = {k: getattr(self, k) for k in _PARAM_NAMES}
        if deep:
            for name in ("dmp", "mpc"):
                est = out[name]
                if est is not None and hasattr(est, "get_params"):
                    out.update({f"{name}__{k}": v for k, v in est.get_params().items()})
        return out

    def set_params(self, **params) -> TaskModel:
        """Set constructor arguments (``name=value``, or ``dmp__<name>=value`` for a nested
        estimator's); checked by the next :meth:`fit`. Returns ``self``."""
        nested: dict = {}
        for key, value in params.items():
            name, sep, sub = key.partition("__")
            if name not in _PARAM_NAMES:
                raise ValueError(f"invalid parameter {name!r} for TaskModel: expected one of {_PARAM_NAMES}")
            if sep:
                nested.setdefault(name, {})[sub] = value
            else:
                setattr(self, name, value)
        for name, sub in nested.items():
            est = getattr(self, name)
            if est is None or not hasattr(est, "set_params"):
                raise ValueError(f"`{name}` has no nested parameters to set ({sorted(sub)})")
            est.set_params(**sub)
        return self

    def __sklearn_tags__(self):
        """scikit-learn's estimator tags: unsupervised (no target), fitted on a list of demos
        rather than a 2-D array (scikit-learn is optional for lfd, hence the import here)."""
        from sklearn.utils import InputTags, Tags, TargetTags

        return Tags(
            estimator_type=None, target_tags=TargetTags(required=False), transformer_tags=None,
            classifier_tags=None, regressor_tags=None, input_tags=InputTags(two_d_array=False),
            no_validation=True,
        )  # fmt: skip

    def _dmp(self):
        """The DMP settings given (``dmp``), or None: the form the demos support best (the core's
        choice at fit time)."""
        if self.dmp is None:
            return None
        if not isinstance(self.dmp, DMP):
            raise TypeError(f"`dmp` must be an lfd.DMP, got {type(self.dmp).__name__}")
        return self.dmp

    def _mpc(self):
        """The MPC settings the model plans with (``mpc``, default ``lfd.MPC()``)."""
        if self.mpc is None:
            return MPC()
        if not isinstance(self.mpc, MPC):
            raise TypeError(f"`mpc` must be an lfd.MPC, got {type(self.mpc).__name__}")
        return self.mpc

    def _classes(self):
        if self.classes is None:
            return None
        classes = _sequence(self.classes, "classes", "class names (str)")
        if not all(isinstance(c, str) for c in classes):
            raise TypeError("`classes` must be a sequence of class names (str)")
        return classes

    def _params(self):
        """The settings of :meth:`fit` as the core's ``TaskParams``: the types checked here
        (TypeError naming the argument), the values by the core (ValueError naming it)."""
        k = self.n_components
        if not isinstance(k, str):
            k = _check.integer("n_components", k, None)
        if not isinstance(self.soft_exclusion, (bool, np.bool_)):
            raise TypeError(f"`soft_exclusion` must be a bool, got {type(self.soft_exclusion).__name__}")
        dmp = self._dmp()
        return _core.TaskParams(
            n_components=k,
            exclude_radius=_check.real("exclude_radius", self.exclude_radius, finite=False),
            soft_exclusion=bool(self.soft_exclusion),
            n_samples=_check.integer("n_samples", self.n_samples, None, optional=True),
            seed=_check.integer("seed", self.seed, None),
            dmp=None if dmp is None else dmp._core_params(),
            mpc=self._mpc()._params(),
            classes=self._classes(),
            n_starts=_check.integer("n_starts", self.n_starts, None),
            max_iter=_check.integer("max_iter", self.max_iter, None),
            n_threads=_check.integer("n_threads", self.n_threads, None, optional=True),
            refine_rounds=_check.integer("refine_rounds", self.refine_rounds, None),
        )

    # ---- fitting --------------------------------------------------------------------------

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
            the call (the iterations of the first IOC fit, then of each refinement round's, each
            numbered from 1). As for :func:`scipy.optimize.minimize` (and :meth:`lfd.IOC.fit`), returning
            True stops the fit after that iteration (the best point so far is kept and the
            report's ``status`` is ``"callback"``); None or False goes on. An exception raised in
            it stops the fit and propagates; so does Ctrl-C (:class:`KeyboardInterrupt`).

        Returns
        -------
        self
        """
        if callback is not None and not callable(callback):
            raise TypeError("`callback` must be callable")
        params = self._params()
        demos, core_demos = _demos_arg(demos)
        self._core = _core.task_fit(
            core_demos, params, callback=callback,
            # full pose (docs/pose.md): the orientation tier when every demo has orientations
            orientations=_orientations(demos),
        )  # fmt: skip
        failure = self._core.hold_failure()
        if failure is not None:
            warnings.warn(failure, LfdWarning, stacklevel=2)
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
    def n_components_(self) -> int:
        return int(self._fitted().mixture().n_components)

    @property
    def coverage_(self):
        cov = self._fitted().coverage()
        return None if cov is None else {"starts": cov[0], "goals": cov[1]}

    @property
    def bic_(self) -> Optional[dict]:
        """``{K: BIC}`` of every candidate ``n_components="auto"`` tried (None with a K given)."""
        return self._fitted().bic()

    @property
    def reward_(self):
        return Reward._wrap(self._fitted().reward())

    @property
    def classes_(self) -> tuple:
        return tuple(self._fitted().reward().classes)

    @property
    def report_(self) -> dict:
        return IOCReport(self._fitted().report()).to_dict()

    @property
    def mixture_(self) -> GaussianMixture:
        mix = self._fitted().mixture()
        gm = GaussianMixture(mix.n_components, covariance_type=mix.covariance_type, seed=self.seed,
                             n_threads=self.n_threads)  # fmt: skip
        gm._set_fitted(mix, False, 0, -np.inf, [])  # as GaussianMixture.from_json: no EM was run here
        return gm

    @property
    def offset_bound_(self) -> Optional[float]:
        r"""The largest offset of any plan from its (carried) nominal, per normal coordinate: twice
        the largest distance of a training demo from the nominal plus a quarter of the nominal's extent
        (the demos' workspace; intersected with ``mpc``'s own ``d_bounds``; lag dynamics only).
        None for a model file written before it (unbounded)."""
        return self._fitted().offset_bound()

    @property
    def hold_failure_(self) -> Optional[str]:
        """Why the learnt reward cannot hold the path near the nominal (an obstacle of a learnt
        class on the nominal pushes the unbounded plan beyond :attr:`offset_bound_`), or None.
        :meth:`fit` warns with it; ``lfd fit`` refuses such a model unless ``--force``."""
        return self._fitted().hold_failure()

    def _planning_mpc(self):
        """``mpc`` with the offsets bounded by :attr:`offset_bound_` (the core's, as its
        reproduce plans)."""
        return MPC(**self._fitted().planning_mpc_args())

    @property
    def start_rule_(self) -> str:
        """How a new start carries the nominal, chosen at fit time from the demos (see
        :meth:`nominal_for`): ``"perturbation"`` or ``"frame"``."""
        return self._fitted().start_rule()

    @property
    def dmp_(self):
        model = self._fitted().dmp()
        fitted = model.params  # the settings it was fitted with, resolved (beta_z, alpha_s)
        given = self._dmp()
        dmp = DMP._from_core(fitted, given and given.n_threads)
        dmp._n_threads()
        dmp._model = model
        return dmp

    # ---- using the model ------------------------------------------------------------------

    def nominal_for(self, start=None, goal=None, via=None) -> np.ndarray:
        r"""The nominal path conditioned on ``start``, ``goal`` and ``via``, shape (T, p).

        **Conditioning** (the core's ``mimic::condition``). The demos' deviations from the
        nominal :math:`D_i` (their detours around obstacles taken out), flattened to :math:`T p`
        values, give the prior :math:`\Sigma = (1 - \lambda) S + \lambda \nu I` of a new
        deviation (:math:`S = \frac1N \sum_i D_i D_i^T`, :math:`\nu = \operatorname{tr} S /
        (T p)`, the shrinkage :math:`\lambda` = :attr:`shrinkage_`, chosen by leave-one-demo-out at
        fit time). The requested offsets :math:`o` (start, goal and each via-point minus the
        nominal there) split into the part the demos explain,

        .. math:: D_s = (1 - \lambda) S L^T A^{-1} o, \qquad A = (1 - \lambda) L S L^T + \lambda \nu I,

        smooth along the whole path, and a residual :math:`o - L D_s` that the DMP carries (start
        and goal, the rule below) and a clamped cubic spline takes through (via-points: start,
        goal and their velocities unchanged):
        :math:`x' = \mathrm{DMP}(x^N \to s - D_s(0),\, g - D_s(1)) + D_s + \mathrm{spline}`.
        ``via`` is a sequence of ``(t, x)`` pairs, ``t`` strictly inside (0, 1) and increasing,
        ``x`` of shape (p,); the path passes through ``x`` at normalised time ``t`` (linear
        interpolation between samples, within 1e-9 of the extent).

        **The DMP rule** for the residual:

        With neither given (or both equal to the nominal's own) it is :attr:`nominal_` itself.
        Otherwise the DMP's rollout starts with the nominal's start velocity carried to the new
        start and goal (``start_velocity="learnt"`` of :meth:`lfd.DMP.rollout`), not from rest:
        at the demonstrated start and goal (a start 1e-9 m off) it is 0.03-0.05 mm rms from the
        nominal on corridor, sweep and reach3d seeds 0-2 (from rest: 1.8-2.7 mm), and it ends at
        ``goal``.

        A ``start`` whose offset :math:`\delta` from the nominal's start lies within the demos'
        spread there is a perturbation, not a new start: with :math:`m = \sqrt{\delta^T S_0^{-1}
        \delta}` the Mahalanobis distance under the GMR covariance at the first sample and
        :math:`w = \mathrm{smoothstep}((m - 3) / 3)`,

        .. math:: x^{N\prime}(t) = \mathrm{DMP}(x^N_0 + w \delta \to g)(t) + (1 - w)\, e(t)\, \delta,

        where :math:`e(t) = (1 + 12.5 t) e^{-12.5 t}` (the default gains; ended at zero at
        :math:`t = 1`) is the transformation system's return from an offset start. A robot
        started a few millimetres off the nominal's start thus rejoins the learnt path within the
        first tenth of the motion; beyond 6 standard deviations the learnt shape moves with the
        start. See docs/accuracy.md.
        """
        core = self._fitted()
        vt, vx = _via(via, core.dim())
        return core.nominal_for(_point(start, "start"), _point(goal, "goal"), vt, vx)

    def nominal_band(self, via_times=()) -> Optional[np.ndarray]:
        """The conditioned nominal's band: the covariance (T, p, p) of the deviation the demos
        explain at each sample, given a start, a goal and via-points at ``via_times`` (its value
        does not depend on where they are, only when; zero at the observed times up to the
        shrinkage's share). None for a model read from a file without conditioning."""
        times = [_check.real(f"via_times[{k}]", t) for k, t in enumerate(via_times)]
        return self._fitted().nominal_band(times)

    @property
    def shrinkage_(self) -> Optional[float]:
        """The shrinkage :math:`\\lambda` of the demos' scatter chosen at fit time (1: the demos
        explain nothing of a new start and goal, the DMP alone; None: a model file without
        conditioning)."""
        return self._fitted().shrinkage()

    @staticmethod
    def _warn(plans) -> None:
        """The core's warnings of each plan (coverage, missed goal) as :class:`lfd.LfdWarning`."""
        for plan in plans:
            for text in plan.warnings:
                warnings.warn(text, LfdWarning, stacklevel=3)

    def reproduce(
        self,
        start=None,
        goal=None,
        obstacles: Sequence[Obstacle] = (),
        return_plan: bool = False,
        duration=None,
        max_speed=None,
        max_accel=None,
        via=None,
    ):
        r"""Plan the task from ``start`` to ``goal`` (through ``via``) around ``obstacles``.

        The nominal conditioned on the start, goal and via-points (:meth:`nominal_for`); the MPC
        with the learnt reward plans around the obstacles. Without obstacles the plan passes through
        each via-point; with obstacles the plan's detour is added on top of the conditioned nominal,
        so it misses a via-point by the detour there (0.6-3.2 mm for a via-point 3 mm off the plan on
        the corridor scenario), and it keeps at least the clearance it has without the via-point.

        Parameters
        ----------
        start, goal : array_like (p,), optional
            Default: the nominal path's own.
        via : sequence of (t, array_like (p,)), optional
            Via-points: the path passes through each point at normalised time ``t`` in (0, 1).
        obstacles : sequence of lfd.Obstacle
            Every class must be one the model learnt (``classes_``).
        return_plan : bool, default False
            Return the whole :class:`lfd.Plan` (offsets, commands, solver status) instead of the path.
        duration : float, optional
            Seconds the motion takes. Given, the result is a :class:`Trajectory` ``(t, x, xd,
            xdd)``: the planned path at the times :math:`t_j = j D / (T - 1)` (the DMP's
            timing, learnt over a unit duration, scaled to ``D``) with its velocities and
            accelerations by finite differences, so that velocities scale as :math:`1/D` and
            accelerations as :math:`1/D^2`. Not with ``return_plan``. The timing meets the speed
            and acceleration limits (below): when the path at ``D`` would exceed them, the
            duration is stretched uniformly to the smallest :math:`D'` meeting both,

            .. math:: D' = \max\left(D,\; D\,\frac{v_{path}(D)}{v_{max}},\;
                      D\sqrt{\frac{a_{path}(D)}{a_{max}}}\right)

            (:math:`v_{path}(D)`, :math:`a_{path}(D)` the largest norms of ``xd`` and ``xdd``
            at ``D``), with an :class:`lfd.LfdWarning`; ``t`` then ends at :math:`D'` and the
            geometry ``x`` is the same.
        max_speed, max_accel : float, optional
            With ``duration``: the limits :math:`v_{max}` (path units per second, m/s) and
            :math:`a_{max}` (per second squared), finite and > 0. Default: :meth:`limits_for`
            ``(D)``, the demos' own largest speed and acceleration at ``D`` times 1.5.

        Returns
        -------
        path : ndarray (T, p); lfd.Plan with ``return_plan``; Trajectory with ``duration``

        Warns
        -----
        LfdWarning
            The core's warnings (``lfd_core::task``): when ``start`` (``goal``) is farther from
            the demos' mean start (goal) than 3 times the demos' spread (their largest distance
            from that mean) plus 0.25 times the nominal's extent (its largest coordinate range);
            and when the path's last sample is farther from the goal than 0.001 of the path's
            extent. And when the duration is stretched
            to meet the limits.
        """
        core = self._fitted()
        p = core.dim()
        if duration is not None:
            duration = _duration(duration)
            if return_plan:
                raise ValueError("give `duration` or `return_plan`, not both")
            limits = _given(max_speed, max_accel, self.limits_for(duration))
        elif max_speed is not None or max_accel is not None:
            raise ValueError(f"`{'max_speed' if max_speed is not None else 'max_accel'}` limits a timed "
                             "reproduction: give `duration` too")  # fmt: skip
        pos, cls = _obstacle_arrays(obstacles, "obstacles", p)
        s, g = _point(start, "start"), _point(goal, "goal")
        vt, vx = _via(via, p)
        plan = core.reproduce(s, g, pos, cls, vt, vx)
        path = plan.path
        self._warn([plan])
        if duration is not None:
            return self._timed_within(path, duration, limits)
        return Plan._from_core(plan) if return_plan else path

    def _timed_within(self, path, duration: float, limits: Limits) -> Trajectory:
        """``timed(path, D')``, ``D'`` the smallest duration >= ``duration`` meeting ``limits``."""
        stretched = _core.limited_duration(path, duration, limits._inner)
        if stretched > duration:
            v, a = _core.path_peaks(path, duration)
            warnings.warn(
                f"the path in {duration:g} s would reach {v:.4g}/s and {a:.4g}/s^2, beyond the limits "
                f"max_speed={limits.max_speed:.4g}, max_accel={limits.max_accel:.4g}: stretched to "
                f"{stretched:.6g} s",
                LfdWarning,
                stacklevel=3,
            )
        return timed(path, stretched)

    def limits_for(self, duration: float = 1.0) -> Limits:
        r"""The default speed and acceleration limits of the task run in ``duration`` seconds.

        .. math:: v_{max}(D) = m\,\frac{v_1}{D}, \qquad a_{max}(D) = m\,\frac{a_1}{D^2},
                  \qquad m = 1.5

        with :math:`v_1 = \max_{d, j} \lVert\dot x_{d,j}\rVert`, :math:`a_1 = \max_{d, j}
        \lVert\ddot x_{d,j}\rVert` the demos' largest speed and acceleration over the unit
        duration the model learns in (each demo's points equally spaced over :math:`t \in [0, 1]`,
        the finite differences of :class:`Trajectory`): the demonstrator's own peaks had the
        demos taken ``D`` seconds, with a 50 % margin for new starts, goals and detours. Models
        read from files written before the limits (no ``"peaks"``) take the nominal path's peaks.

        Parameters
        ----------
        duration : float, default 1
            Seconds the motion takes (:meth:`reproduce`'s and :meth:`online`'s ``duration``).

        Returns
        -------
        lfd.Limits
        """
        core = self._fitted()
        d = _check.real("duration", duration, 0.0, lo_open=True)
        peaks = core.peaks()
        peaks = peaks if peaks is not None else _core.path_peaks(core.nominal(), 1.0)
        return Limits(_MARGIN * peaks[0] / d, _MARGIN * peaks[1] / (d * d))

    def reproduce_pose(
        self, start=None, goal=None, obstacles: Sequence[Obstacle] = (), start_orientation=None,
        goal_orientation=None, via=None, via_orientations=None,
    ):  # fmt: skip
        """Plan the positions as :meth:`reproduce` does, with the orientation in step (full pose).

        The orientation follows the nominal orientation (Riemannian GMR over the demos' poses)
        carried by a quaternion DMP on the position DMP's phase to ``start_orientation`` /
        ``goal_orientation``; sample ``i`` goes with planned point ``i``, which lies on the normal
        line at nominal point ``i`` (the same progress along the nominal). See docs/pose.md.

        Parameters
        ----------
        start, goal, obstacles
            As for :meth:`reproduce`.
        start_orientation, goal_orientation : array_like (4,), optional
            Unit quaternions (w, x, y, z); default: the nominal orientation's own.
        via : sequence of (t, array_like (p,)), optional
            Via-points of the positions (:meth:`reproduce`).
        via_orientations : sequence of (t, array_like (4,)), optional
            Via orientations: unit quaternions the orientation passes through at normalised time
            ``t`` in (0, 1), conditioned as the positions are, in the tangent space of the
            nominal orientation (:meth:`reproduce_orientations`).

        Returns
        -------
        path : ndarray (T, p)
        orientations : ndarray (T, 4)
            Unit quaternions, sign-continuous.
        """
        core = self._fitted()
        if not core.has_pose():
            raise ValueError("this TaskModel was fitted on demos without orientations: no pose to reproduce")
        path = self.reproduce(start, goal, obstacles, via=via)
        return path, self.reproduce_orientations(start_orientation, goal_orientation,
                                                 via_orientations=via_orientations)  # fmt: skip

    def reproduce_orientations(self, start_orientation=None, goal_orientation=None, duration=None,
                               via_orientations=None):  # fmt: skip
        r"""The orientations of :meth:`reproduce_pose` alone: the nominal orientation carried to
        ``start_orientation`` / ``goal_orientation`` (unit quaternions (w, x, y, z); default: the
        nominal's own), one per planned point of :meth:`reproduce` (T, 4), whatever its start,
        goal and obstacles (the orientation follows the progress along the nominal, which the
        planner keeps). ValueError for a model fitted without orientations.

        With ``duration`` (seconds, as for :meth:`reproduce`), an :class:`OrientationTrajectory`
        ``(t, q, omega)``: the same quaternions at the times :math:`t_j = j D / (T - 1)` with the
        quaternion DMP's angular velocities (world frame, rad/s) divided by :math:`D`.

        **Conditioning**: the demos' orientation deviations from the nominal in its tangent space,
        :math:`\delta_i(t) = \log(q^N(t)^{-1} q_i(t))`, condition it on the start, goal and
        ``via_orientations`` (``(t, q)`` pairs) as :meth:`nominal_for` conditions the positions:
        :math:`q(t) = c(t) \exp(\delta_s(t))` with :math:`c` the quaternion DMP carrying the
        nominal to :math:`q_s \exp(-\delta_s(0))`, :math:`q_g \exp(-\delta_s(1))`, then a clamped
        spline of the via residuals; the angular velocities are then finite differences.
        """
        core = self._fitted()
        if not core.has_pose():
            raise ValueError("this TaskModel was fitted on demos without orientations: no pose to reproduce")
        so = None if start_orientation is None else _check.array("start_orientation", start_orientation, 1)
        go = None if goal_orientation is None else _check.array("goal_orientation", goal_orientation, 1)
        vt, vq = _via(via_orientations, 4, "via_orientations")
        if duration is None:
            return core.reproduce_orientations(so, go, None, vt, vq)[0]
        q, omega, t = core.reproduce_orientations(so, go, _duration(duration), vt, vq)
        return OrientationTrajectory(t, q, omega)

    @property
    def has_pose_(self) -> bool:
        """Whether the model learnt orientations (fitted on demos that all have them)."""
        return self._fitted().has_pose()

    @property
    def nominal_orientations_(self) -> Optional[np.ndarray]:
        """The nominal orientation (T, 4) (None for a model fitted without orientations)."""
        return self._fitted().pose_nominal()

    @property
    def nominal_orientation_cov_(self) -> Optional[np.ndarray]:
        """The nominal orientation's covariance (T, 3, 3) in the tangent space at each sample
        (rotation vectors, rad^2); None without orientations or for a model file of an older lfd
        that did not keep it."""
        return self._fitted().pose_nominal_cov()

    def reproduce_batch(self, starts, goals, environments) -> list:
        """:meth:`reproduce` for many (start, goal, obstacles) in parallel; a list of (T, p) paths.

        ``starts`` and ``goals`` are (n, p) arrays or one (p,) point for all; ``environments`` a
        list of n obstacle lists. Warns as :meth:`reproduce` does, naming the index.
        """
        core = self._fitted()
        p = core.dim()
        environments = _sequence(environments, "environments", "obstacle lists")
        n = len(environments)
        envs = [_obstacle_arrays(e, f"environments[{i}]", p) for i, e in enumerate(environments)]
        s, g = _points(starts, "starts", n), _points(goals, "goals", n)
        plans = core.reproduce_batch(s, g, envs, self.n_threads)
        self._warn(plans)
        return [plan.path for plan in plans]

    def score(self, demos: Sequence[Demo], goals=None, start: str = "nominal") -> dict:
        r"""Section V's scores per demo: ``{"mse_r", "mse_av", "pr"}``, arrays of shape (D,).

        Each demo :math:`x` is reproduced in its own environment: with ``start="nominal"`` from
        the nominal's start to ``goals[i]`` (default: the nominal's goal), the demo resampled to
        the model's T samples; with ``start="demo"`` from the demo's own first point to its own
        last point (no ``goals``), the reproduction :math:`y^R` and the nominal :math:`y^{av}`
        conditioned on that start and goal resampled to the demo's own :math:`T_d` samples
        (linear in normalised time; model selection's held-out score). Then

        .. math::

            \mathrm{MSE}_R = \frac{1}{T}\sum_i \lVert x_i - y^R_i\rVert^2, \qquad
            \mathrm{MSE}_{av} = \frac{1}{T}\sum_i \lVert x_i - y^{av}_i\rVert^2, \qquad
            Pr = \frac{\mathrm{MSE}_{av} - \mathrm{MSE}_R}{\mathrm{MSE}_{av}} \times 100,

        ``Pr`` NaN for a demo without obstacles (it measures the learnt obstacle response;
        without an obstacle it is undefined) and 0 when :math:`\mathrm{MSE}_{av} = 0`.

        Parameters
        ----------
        demos : sequence of lfd.Demo, length D
        goals : array_like (D, p), optional
            With ``start="nominal"`` only.
        start : {"nominal", "demo"}, default "nominal"
        """
        core = self._fitted()
        demos, core_demos = _demos_arg(demos)
        if goals is not None:
            goals = _points(goals, "goals", len(demos))
        if not isinstance(start, str):
            raise TypeError(f"`start` must be a str, got {type(start).__name__}")
        s = core.score(core_demos, goals, start)
        return {"mse_r": s.mse_r, "mse_av": s.mse_av, "pr": s.pr}

    # ---- persistence ----------------------------------------------------------------------

    def to_json(self) -> str:
        """The fitted model in lfd's versioned JSON format (``"format": "lfd-task-model"``)."""
        return self._fitted().to_json()

    @classmethod
    def from_json(cls, s: str, classes: Optional[Sequence[str]] = None) -> TaskModel:
        """Read a model from :meth:`to_json`'s string; ``classes`` checks the learnt classes.

        The settings are the file's ``params`` (the core reads every format version and
        migrates older files, ``lfd_core::io``)."""
        if isinstance(s, (bytes, bytearray)):
            try:
                s = bytes(s).decode("utf-8")
            except UnicodeDecodeError as e:
                raise ValueError(f"model format: not UTF-8 text (byte {e.start})") from None
        if not isinstance(s, str):
            raise TypeError(f"`s` must be a str, got {type(s).__name__}")
        if classes is not None:
            classes = _sequence(classes, "classes", "class names (str)")
        core = _core.TaskModelCore.from_json(s, classes)
        p = core.params()
        dmp = p.dmp
        obj = cls(
            n_components=p.n_components, exclude_radius=p.exclude_radius, n_samples=p.n_samples,
            dmp=None if dmp is None else DMP._from_core(dmp),
            mpc=MPC(**p.mpc_args()), classes=p.classes, n_starts=p.n_starts, max_iter=p.max_iter,
            seed=p.seed, n_threads=p.n_threads, soft_exclusion=p.soft_exclusion,
            refine_rounds=p.refine_rounds,
        )  # fmt: skip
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
            return (TaskModel._from_params, (self.get_params(deep=False),))
        return (TaskModel._restore, (self.get_params(deep=False), self.to_json()))

    @classmethod
    def _restore(cls, params: dict, model_json: str) -> TaskModel:
        # the fitted model from its file form, with the constructor's arguments as they were given
        obj = cls.from_json(model_json)
        for name, value in params.items():
            setattr(obj, name, value)
        return obj

    @classmethod
    def _from_params(cls, params: dict) -> TaskModel:
        return cls(**params)

    def __repr__(self) -> str:
        state = f"fitted, classes={self.classes_!r}" if self.is_fitted else "not fitted"
        soft = ", soft_exclusion=True" if self.soft_exclusion else ""
        settings = f"n_components={self.n_components!r}, exclude_radius={self.exclude_radius}{soft}"
        return f"TaskModel({settings}; {state})"

    def online(self, start=None, goal=None, duration=None, dt=None, max_obstacles: int = 16,
               phase_gain: float = 1e4, max_speed=None, max_accel=None, via=None):  # fmt: skip
        """An :class:`lfd.OnlinePlanner` for the task from ``start`` to ``goal``: replanning at
        every control tick around obstacles that move, with the learnt reward and the model's MPC.

        The DMP carries the nominal path to ``start`` and ``goal`` (through ``via``,
        :meth:`nominal_for`), timed over ``duration`` seconds (default 1, the DMP's learnt timing)
        and resampled in time to one sample per control period ``dt`` (default: the nominal's own
        ``duration / (T - 1)``).

        Parameters
        ----------
        start, goal : array_like (p,), optional
            Default: the nominal path's own.
        duration : float, optional
            Seconds the motion takes (default 1).
        via : sequence of (t, array_like (p,)), optional
            Via-points of the nominal (:meth:`nominal_for`).
        dt : float, optional
            Control period in seconds; the planner has ``round(duration / dt) + 1`` samples.
        max_obstacles : int, default 16
        phase_gain : float, default 1e4
            See :class:`lfd.OnlinePlanner`.
        max_speed, max_accel : float, optional
            Limits on the commands (path units per second, per second squared; see
            :class:`lfd.OnlinePlanner`). Default: :meth:`limits_for` ``(duration)``, the demos'
            own largest speed and acceleration at ``duration`` times 1.5.
        via : sequence of (t, point), optional
            Via-points as in :meth:`nominal_for` (``t`` normalised time in (0, 1)).

        Returns
        -------
        lfd.OnlinePlanner
            Its :meth:`~lfd.OnlinePlanner.retarget` (``set_goal``, ``add_via``) re-conditions the
            motion ahead on a new goal or via-points mid-motion with this model.
        """
        from .online import OnlinePlanner

        nominal = self.nominal_for(start, goal, via)
        duration = 1.0 if duration is None else _check.real("duration", duration, 0.0, lo_open=True)
        limits = _given(max_speed, max_accel, self.limits_for(duration))
        if dt is None:
            step = duration / (nominal.shape[0] - 1)
        else:
            step = _check.real("dt", dt, 0.0, lo_open=True)
            n = int(round(duration / step)) + 1
            if n < 2:
                raise ValueError(f"`dt` must be at most `duration` ({duration}), got {step}")
            if n > 10_000_000:
                raise ValueError(f"`dt` gives {n} samples over `duration`; at most 10 000 000")
            nominal = _core.resample(nominal, n)
        op = OnlinePlanner(nominal, self.reward_, self._planning_mpc(), max_obstacles=max_obstacles,
                           dt=step, phase_gain=phase_gain, max_speed=limits.max_speed,
                           max_accel=limits.max_accel)  # fmt: skip
        vt, vx = _via(via, self._fitted().dim())
        vias = [] if vt is None else [(float(t), x) for t, x in zip(vt, vx)]
        op._bind_task(self._fitted(), _point(start, "start"), _point(goal, "goal"), vias)
        return op
