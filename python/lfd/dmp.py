r"""The imitate tier: discrete Dynamic Movement Primitives.

A DMP learnt from a (nominal) path carries it to a new start, goal and duration. For every
dimension, with phase :math:`s`, position :math:`y` and scaled velocity :math:`z = \tau \dot y`:

.. math::

    \tau \dot s = -\alpha_s s, \qquad
    \tau \dot z = \alpha_z (\beta_z (g - y) - z) + h(s), \qquad
    \tau \dot y = z,

    F(s) = s \, \frac{\sum_i \psi_i(s) w_i}{\sum_i \psi_i(s)}, \qquad
    \psi_i(s) = \exp(-h_i (s - c_i)^2),

and the forcing :math:`h(s)` of the chosen formulation:

- ``"2013"`` (Pastor et al. 2009; Ijspeert et al. 2013): :math:`h = F(s) - \alpha_z\beta_z (g - y_0) s`.
  Well behaved when the goal moves close to the start. The default.
- ``"2002"`` (Ijspeert, Nakanishi and Schaal 2002, the paper's): :math:`h = F(s)\,(g - y_0)`.
  A dimension whose demonstrated :math:`|g - y_0|` is at most ``1e-6`` times the path's extent is
  *degenerate* (``degenerate_``): its forcing is learnt and applied unscaled, so its demonstrated
  excursion is kept (translated with the start) instead of dividing by zero. A new goal equal to
  the new start in a regular dimension gives :math:`h = 0` there (a straight move).
- ``"plain"``: :math:`h = F(s)` (movement_primitives' default, ``smooth_scaling=False``).
- ``"invariant"``: :math:`h = s R\,F(s)`, the similarity (rotation and uniform scale; the minimal
  rotation between the two directions in 3-D) that maps the demonstrated :math:`g - y_0` to the new
  :math:`g' - y_0'`. No per-coordinate amplitude, so start and goal level in a coordinate are
  harmless: moving the start or goal by :math:`\delta` moves the path by about :math:`\delta`.
- ``"hybrid"``: :math:`h = A\,F(s)` with :math:`A` built row by row, row :math:`d` being
  :math:`w_d D_d e_d^T + (1 - w_d) (s R)_d`: the ``"2002"`` scaling
  :math:`D_d = (g' - y_0')_d / (g - y_0)_d` blended with the similarity's row. The weight
  :math:`w_d = \mathrm{smoothstep}((\rho_d - 1/4) / (1/4))` grows with
  :math:`\rho_d = |g - y_0|_d / \mathrm{range}_d`, the demonstrated amplitude over the
  coordinate's range along the path (1 for a monotone coordinate). A coordinate the start-to-goal
  amplitude spans (:math:`\rho_d \ge 1/2`) is stretched to a moved goal as in the 2002 form
  (moving the goal by :math:`\delta` moves it by at most :math:`\delta / \rho_d`); a coordinate
  whose start and goal are level (:math:`\rho_d \le 1/4`, e.g. a bend that returns) follows the
  similarity, without the 2002 form's blow-up. Every row maps :math:`g - y_0` to :math:`g' - y_0'`.
  The weights are fixed at fit time. The task model's default (:class:`lfd.TaskModel`).

**Images of the learnt rollout.** With ``start_velocity="learnt"`` a rollout starts with the
demonstrated start velocity carried to the new start and goal. For ``"2002"``
(:math:`D = \mathrm{diag}((g' - y_0') / (g - y_0))`), ``"invariant"`` (:math:`A = s R`) and
``"hybrid"`` (its :math:`A`; any map with :math:`A (g - y_0) = g' - y_0'` would do) the rollout
to :math:`(y_0', g')` is then exactly :math:`y_0' + A (y - y_0)`, the image of the rollout to the
demonstrated start and goal; ``"2013"`` and ``"plain"`` keep the velocity unchanged.

**Reaching the goal** (``reach_goal=True``, the default). The end error
:math:`e = g - y(\tau)` of the integration is blended out over the second half of the movement
(:math:`y + \sigma(t) e` with the quintic :math:`\sigma` from 0 at :math:`\tau/2` to 1 at
:math:`\tau`, zero slope and curvature at both ends), and past :math:`\tau` the correction and the
forcing decay together at the system's own rate; the last sample is the goal to round-off.

**The end of the demonstration** (``rest_at_end=False``, the default): the one-sided differences
at the last sample are kept, so a path that arrives moving is fitted as it is.

References
----------
A. J. Ijspeert, J. Nakanishi, S. Schaal, "Movement imitation with nonlinear dynamical systems in
humanoid robots", ICRA 2002. P. Pastor, H. Hoffmann, T. Asfour, S. Schaal, "Learning and
generalization of motor skills by learning from demonstration", ICRA 2009. A. J. Ijspeert et al.,
"Dynamical movement primitives: learning attractor models for motor behaviors", Neural
Computation 25(2), 2013.
"""

from __future__ import annotations

import json
import math

import numpy as np

from . import _check, _core
from .errors import NotFittedError

__all__ = ["DMP"]

_FORMAT = "lfd.DMP"
_VERSION = 1
_PARAM_NAMES = (
    "n_basis", "formulation", "alpha_z", "beta_z", "alpha_s", "overlap", "widths",
    "integrator", "substeps", "regression", "ridge", "reach_goal", "rest_at_end",
    "start_compensation",
)  # fmt: skip
#: Parameters added after version 1 files were first written, with the value such files get
#: (their models were fitted with the final velocity set to zero, and rolled out without the
#: start compensation).
_LATER_PARAMS = {"reach_goal": True, "rest_at_end": True, "start_compensation": False}


def _real(name, v, optional=False):
    # type only: range and finiteness are the core's checks, with its messages
    return _check.real(name, v, optional=optional, finite=False)


def _flag(name, v):
    if not isinstance(v, (bool, np.bool_)):
        raise TypeError(f"`{name}` must be a bool, got {type(v).__name__}")
    return bool(v)


class DMP:
    r"""Discrete Dynamic Movement Primitive for any number of dimensions.

    A scikit-learn style estimator: the constructor stores its arguments unchanged
    (:meth:`get_params` returns them as given, ``beta_z=None`` included), :meth:`fit` checks them
    (TypeError / ValueError naming the argument; the values by the core) and resolves the
    defaults; :meth:`set_params` and ``sklearn.base.clone`` work; a DMP that is not fitted raises
    :class:`lfd.NotFittedError` from its fitted attributes (ending in ``_``) and rollouts.

    Parameters
    ----------
    n_basis : int, default 100
        Gaussian basis functions per dimension (>= 1). Centres :math:`c_i = e^{-\alpha_s i/(n-1)}`
        are the phases of equally spaced times.
    formulation : {"2013", "2002", "plain", "invariant", "hybrid"}, default "2013"
        Transformation system (see the module docstring).
    alpha_z : float, default 25
        Spring gain :math:`\alpha_z > 0`.
    beta_z : float, optional
        Damper gain :math:`\beta_z > 0`; default :math:`\alpha_z / 4` (critically damped).
    alpha_s : float, optional
        Phase decay :math:`\alpha_s > 0`; default :math:`-\ln 0.01` (the phase is 0.01 at the end).
    overlap : float, default 0.5
        Value in (0, 1) each Gaussian takes at its neighbour's centre; sets the widths
        :math:`h_i = -\ln(\text{overlap}) / (c_{i+1} - c_i)^2` (the last copies its neighbour).
    widths : array_like, shape (n_basis,), optional
        Explicit widths :math:`h_i > 0` instead of ``overlap``.
    integrator : {"rk4", "euler", "rk4-mp"}, default "rk4"
        Classical RK4; semi-implicit Euler (phase at the end of each sub-step); or
        movement_primitives' RK4 step, which evaluates the forcing term one step late (parity only).
    substeps : int, default 1
        Minimum integration sub-steps per output step. ``"rk4"`` and ``"euler"`` take more when
        needed for :math:`h \max(\alpha_z, \sqrt{\alpha_z\beta_z}) / \tau \le 0.5`
        (:math:`h \le \tau / 50` with the default gains); ``"rk4-mp"`` takes exactly ``substeps``.
    regression : {"ls", "lwr", "rollout", "rollout-learnt"}, default "ls"
        Global ridge least squares on the normalised features (close fits), or locally weighted
        regression (each weight its own weighted fit,
        :math:`w_i = \sum_k \psi_i s_k f_k / (\sum_k \psi_i s_k^2 + \text{ridge})`; smoother but
        10-30x further from the demonstration), or the rollout-matched least squares: the rollout
        is affine in the weights, :math:`y_d = y_{\text{free},d} + k_d S w_d` (:math:`S_{ki}` the
        response of the discrete rollout, with this integrator and goal correction, to basis
        :math:`i` alone; :math:`k_d` the form's forcing scale), and
        :math:`w_d = \arg\min \lVert S w - (y_d - y_{\text{free},d}) / k_d \rVert^2 +
        \text{ridge}\, \frac{\operatorname{tr} S^T S}{\operatorname{tr} X^T X} \lVert w \rVert^2`
        (:math:`X` the features of ``"ls"``), so that the default rollout itself is the
        closest to the demonstration. ``"rollout"`` matches the rollout from rest (the default
        :meth:`rollout`), ``"rollout-learnt"`` the one with ``start_velocity="learnt"``. It costs
        :math:`O(n\,n_{\text{basis}}^2)`.
    ridge : float, default 1e-6
        Ridge coefficient (>= 0).
    n_threads : int, optional
        Threads for :meth:`rollout_batch` (default: all cores, or ``RAYON_NUM_THREADS``).
    reach_goal : bool, default True
        Blend the integration's end error out so that rollouts end at their goal (module docstring).
    rest_at_end : bool, default False
        Set the final finite-difference velocity and acceleration to zero when fitting (as
        movement_primitives and pydmps do); by default a path that arrives moving is fitted as is.
    start_compensation : bool, default True
        A rollout started at another velocity than its weights were fitted for (from rest, the
        default, for ``"ls"`` and ``"lwr"``, which fit the demonstration's own start velocity)
        catches up at the start of the movement instead of lagging the demonstration at the
        system's slow rate: the forcing gets the term
        :math:`h_c = (\tau_d v_{\text{ref}} - \tau v) \sum_{i<6} k_i \phi_i(t/\tau)`, six
        Gaussian kicks :math:`\phi_i(u) = e^{-(u - i\sigma)^2 / 2\sigma^2}`,
        :math:`\sigma = \max(0.01, 2/(n-1))` (zero beyond :math:`8\sigma`), with
        :math:`k = \arg\min \lVert S k - E \rVert^2`, :math:`E` the discrete rollout's response
        to a unit start velocity (in normalised time) and :math:`S` its responses to the kicks.
        :math:`v_{\text{ref}}` is ``start_velocity="learnt"``'s velocity (zero for
        ``"rollout"``) and :math:`\tau_d` the demonstrated duration, so a rollout started so is
        unchanged. See docs/imitate.md.

    Attributes
    ----------
    weights_ : ndarray, shape (d, n_basis)
    centers_, widths_ : ndarray, shape (n_basis,)
    start_, goal_ : ndarray, shape (d,)
        Demonstrated start :math:`y_0` and goal :math:`g` (first and last samples).
    start_velocity_ : ndarray, shape (d,)
        The demonstration's initial velocity.
    compensation_gains_ : ndarray, shape (6,)
        Gains :math:`k_i` of the start compensation's kicks (empty with
        ``start_compensation=False``).
    degenerate_ : ndarray of bool, shape (d,)
        2002 form: dimensions whose forcing is unscaled because the demo has :math:`g = y_0`.
    dt_, duration_ : float
        Demonstrated sample spacing and duration :math:`(n - 1)\,dt`.
    n_samples_, n_dims_ : int
    """

    def __init__(
        self,
        n_basis=100,
        formulation="2013",
        alpha_z=25.0,
        beta_z=None,
        alpha_s=None,
        overlap=0.5,
        widths=None,
        integrator="rk4",
        substeps=1,
        regression="ls",
        ridge=1e-6,
        n_threads=None,
        reach_goal=True,
        rest_at_end=False,
        start_compensation=True,
    ):
        # scikit-learn's contract: store the arguments unchanged; fit() checks them (the core).
        _check.store(self, locals())

    @classmethod
    def movement_primitives_compatible(cls, n_basis=10, smooth_scaling=False, n_threads=None):
        """The DMP of ``movement_primitives.dmp.DMP`` (v0.9) with its defaults.

        Its formulation (``"2013"`` with ``smooth_scaling``, else ``"plain"``), gains
        (:math:`\\alpha_z = 25, \\beta_z = 6.25`, :math:`\\alpha_s = -\\ln 0.01`), basis (overlap 0.8),
        fit (ridge least squares, pseudo-inverse) and RK4 step (``"rk4-mp"``), without lfd's goal
        correction (``reach_goal=False``): ``rollout()`` equals its ``open_loop()`` after
        ``imitate(T, Y)`` with ``T = arange(n) * dt``.
        """
        return cls(
            n_basis=n_basis,
            formulation="2013" if smooth_scaling else "plain",
            alpha_z=25.0,
            beta_z=6.25,
            alpha_s=-math.log(0.01),
            overlap=0.8,
            integrator="rk4-mp",
            substeps=1,
            regression="ls",
            ridge=0.0,
            n_threads=n_threads,
            reach_goal=False,
            rest_at_end=True,
            start_compensation=False,
        )

    def _core_params(self):
        """The core settings (``lfd._core.DmpParams``), built and checked once by the core.

        Types are checked here (TypeError naming the argument), values by the core's setters
        (ValueError naming the argument). Rebuilt only when an argument changed (``set_params``
        or attribute assignment).
        """
        return self._built()[1]

    def _settings(self) -> dict:
        """The resolved settings (``beta_z`` and ``alpha_s`` filled in) as plain data, checked
        by the core first: what a model file records."""
        return dict(self._built()[0])

    def _built(self):
        args = tuple(getattr(self, k) for k in _PARAM_NAMES)
        key = tuple(map(id, args))
        cached = self.__dict__.get("_core_params_cache")
        if cached is not None and cached[0] == key:
            return cached[2]
        alpha_z = _real("alpha_z", self.alpha_z)
        beta_z = _real("beta_z", self.beta_z, optional=True)
        alpha_s = _real("alpha_s", self.alpha_s, optional=True)
        widths = self.widths
        p = dict(
            n_basis=_check.integer("n_basis", self.n_basis, None),
            formulation=_check.string("formulation", self.formulation),
            alpha_z=alpha_z,
            beta_z=alpha_z / 4.0 if beta_z is None else beta_z,
            alpha_s=-math.log(0.01) if alpha_s is None else alpha_s,
            overlap=_real("overlap", self.overlap),
            widths=None if widths is None else [float(x) for x in _check.array("widths", widths, 1)],
            integrator=_check.string("integrator", self.integrator),
            substeps=_check.integer("substeps", self.substeps, None),
            regression=_check.string("regression", self.regression),
            ridge=_real("ridge", self.ridge),
            reach_goal=_flag("reach_goal", self.reach_goal),
            rest_at_end=_flag("rest_at_end", self.rest_at_end),
            start_compensation=_flag("start_compensation", self.start_compensation),
        )
        built = (p, _core.DmpParams(**p))
        # the arguments are kept alive with their ids, so an id cannot be reused by another value
        self.__dict__["_core_params_cache"] = (key, args, built)
        return built

    def _n_threads(self):
        return _check.threads("n_threads", self.n_threads)

    def get_params(self, deep: bool = True) -> dict:
        """The constructor's arguments, as given (scikit-learn's contract; ``deep`` is unused)."""
        return {k: getattr(self, k) for k in (*_PARAM_NAMES, "n_threads")}

    def set_params(self, **params) -> DMP:
        """Set constructor arguments (checked at the next :meth:`fit`); returns ``self``."""
        valid = (*_PARAM_NAMES, "n_threads")
        for k, v in params.items():
            if k not in valid:
                raise ValueError(f"invalid parameter `{k}` for DMP; valid parameters: {', '.join(valid)}")
            setattr(self, k, v)
        return self

    # ---- learning ------------------------------------------------------------------------

    def fit(self, path, dt, velocities=None, accelerations=None) -> DMP:
        """Learn the weights from a path sampled every ``dt``.

        Parameters
        ----------
        path : array_like, shape (n, d) or (n,)
            Positions at times :math:`t_k = k\\,dt`, :math:`n \\ge 2`; the first sample is the start
            :math:`y_0`, the last the goal :math:`g`.
        dt : float
            Sample spacing (> 0).
        velocities, accelerations : array_like, shape like ``path``, optional
            Replace the finite differences (central inside, one-sided at the ends; the final
            velocity and acceleration are set to zero).

        Returns
        -------
        self
        """
        settings, params = self._built()
        self._n_threads()
        p = self._path("path", path)
        dt = _real("dt", dt)
        v = None if velocities is None else self._path("velocities", velocities)
        a = None if accelerations is None else self._path("accelerations", accelerations)
        self._model = _core.dmp_fit(p, dt, params, v, a)
        self._model_params = dict(settings)
        return self

    @staticmethod
    def _path(name, x):
        a = _check.array(name, x, (1, 2))
        return a.reshape(-1, 1) if a.ndim == 1 else a

    def _fitted(self):
        if getattr(self, "_model", None) is None:
            raise NotFittedError("this DMP is not fitted yet: call fit(path, dt) first")
        return self._model

    # ---- rollouts ------------------------------------------------------------------------

    def _spec(self, duration, n_steps, t_end, start_velocity):
        learnt = isinstance(start_velocity, str)
        if learnt and start_velocity != "learnt":
            raise ValueError(f'`start_velocity` must be an array, None or "learnt", got {start_velocity!r}')
        return dict(
            duration=_real("duration", duration, optional=True),
            n_steps=_check.integer("n_steps", n_steps, 1, optional=True),
            t_end=_real("t_end", t_end, optional=True),
            start_velocity=None
            if start_velocity is None or learnt
            else _check.array("start_velocity", start_velocity, 1),
            learnt_start_velocity=learnt,
        )

    def rollout(
        self, start=None, goal=None, duration=None, n_steps=None, *, t_end=None, start_velocity=None,
        return_times=False,
    ):  # fmt: skip
        r"""Integrate the DMP from ``start`` to ``goal`` over ``duration``.

        Parameters
        ----------
        start, goal : array_like, shape (d,), optional
            New :math:`y_0` and :math:`g` (default: the demonstrated ones).
        duration : float, optional
            Movement duration :math:`\tau > 0` (default: the demonstration's); a new value
            replays the same path at another speed.
        n_steps : int, optional
            Samples on :math:`[0, t_{end}]` (>= 2; default: the demonstration's spacing scaled by
            :math:`\tau / \tau_{demo}`, i.e. ``n_samples_`` when ``t_end == duration``).
        t_end : float, optional
            End of the integration (default: ``duration``); later values let the system settle
            at the goal.
        start_velocity : array_like, shape (d,), or "learnt", optional
            Initial velocity (default: zero, a start from rest). ``"learnt"``: the demonstrated
            start velocity carried to the new start and goal like the path
            (:meth:`transformed_start_velocity`), so that a rollout to the demonstrated start and
            goal starts as the demonstration does and, for the ``"2002"``, ``"invariant"`` and
            ``"hybrid"`` forms, a rollout to a new start and goal is the exact image of the learnt one.
        return_times : bool, default False
            Also return the sample times (as the first element).

        Returns
        -------
        y, yd, ydd : ndarray, shape (n_steps, d)
            Positions, velocities and accelerations (the transformation system evaluated at each
            sample's state and time, plus the goal correction's derivatives when ``reach_goal``).
        """
        m = self._fitted()
        s = None if start is None else _check.array("start", start, 1)
        g = None if goal is None else _check.array("goal", goal, 1)
        y, yd, ydd, t = m.rollout(s, g, **self._spec(duration, n_steps, t_end, start_velocity))
        return (t, y, yd, ydd) if return_times else (y, yd, ydd)

    def rollout_batch(self, starts, goals, duration=None, n_steps=None, *, t_end=None, start_velocity=None):
        """Roll out one trajectory per (start, goal) row, in parallel (the GIL released).

        Parameters
        ----------
        starts, goals : array_like, shape (batch, d)
        duration, n_steps, t_end, start_velocity
            As in :meth:`rollout`, shared by every rollout (``"learnt"``: each rollout gets the
            learnt start velocity carried to its own start and goal).

        Returns
        -------
        y, yd, ydd : ndarray, shape (batch, n_steps, d)
            Equal to the single rollouts, whatever the thread count.
        """
        m = self._fitted()
        s = _check.array("starts", starts, 2)
        g = _check.array("goals", goals, 2)
        y, yd, ydd, _ = m.rollout_batch(
            s, g, **self._spec(duration, n_steps, t_end, start_velocity), n_threads=self._n_threads()
        )
        return y, yd, ydd

    def transformed_start_velocity(self, start=None, goal=None):
        r"""The demonstrated start velocity carried to a new ``start`` and ``goal``.

        ``"2002"``: :math:`D \dot y_0` with :math:`D = \mathrm{diag}((g' - y_0') / (g - y_0))` (1 in
        degenerate dimensions); ``"invariant"``: :math:`s R \dot y_0` (the similarity taking
        :math:`g - y_0` to :math:`g' - y_0'`); ``"hybrid"``: :math:`A \dot y_0` (its map, see the
        module docstring); ``"2013"`` and ``"plain"``: :math:`\dot y_0` unchanged.

        Parameters
        ----------
        start, goal : array_like, shape (d,), optional
            Default: the demonstrated ones (then the result is ``start_velocity_``).

        Returns
        -------
        ndarray, shape (d,)
        """
        m = self._fitted()
        s = None if start is None else _check.array("start", start, 1)
        g = None if goal is None else _check.array("goal", goal, 1)
        return m.transformed_start_velocity(s, g)

    def forcing(self, s):
        r"""The learnt, unscaled forcing :math:`F_d(s) = s \sum_i \psi_i w_{di} / \sum_i \psi_i`.

        Parameters
        ----------
        s : array_like, shape (m,)
            Phases.

        Returns
        -------
        ndarray, shape (m, d)
        """
        return self._fitted().forcing(_check.array("s", s, 1))

    def phase(self, t, duration=None):
        r"""The phase :math:`s(t) = \exp(-\alpha_s t / \tau)` (``duration`` defaults to the demo's).

        ``t`` must be finite; ValueError when :math:`-\alpha_s t / \tau` is too large for the
        phase to be a float (a negative ``t`` with a tiny ``duration``).
        """
        tau = self._fitted().duration if duration is None else _real("duration", duration)
        alpha_s = self._model_params["alpha_s"]
        if not (tau > 0 and np.isfinite(tau)):
            raise ValueError(f"`duration` must be finite and > 0, got {tau}")
        t = _check.array("t", t, finite=True)
        with np.errstate(over="ignore"):
            s = np.exp(-alpha_s * t / tau)
        if not np.all(np.isfinite(s)):
            raise ValueError(
                f"`t` / `duration`: the phase exp(-alpha_s t / duration) overflows at "
                f"t = {float(t.min())!r}, duration = {tau!r} (give t >= 0 or a longer duration)"
            )
        return s

    # ---- fitted attributes ---------------------------------------------------------------

    weights_ = property(lambda self: self._fitted().weights, doc="Weights, shape (d, n_basis).")
    centers_ = property(lambda self: self._fitted().centers, doc="Basis centres in phase.")
    widths_ = property(lambda self: self._fitted().widths, doc="Basis widths h_i.")
    start_ = property(lambda self: self._fitted().start, doc="Demonstrated start y0.")
    goal_ = property(lambda self: self._fitted().goal, doc="Demonstrated goal g.")
    start_velocity_ = property(lambda self: self._fitted().start_velocity, doc="Demo initial velocity.")
    compensation_gains_ = property(
        lambda self: self._fitted().compensation,
        doc="Gains k_i of the start compensation's kicks, shape (6,) (empty with start_compensation=False).",
    )
    degenerate_ = property(
        lambda self: np.array(self._fitted().degenerate, dtype=bool),
        doc="2002 form: dimensions with demonstrated g == y0 (unscaled forcing).",
    )
    dt_ = property(lambda self: self._fitted().dt, doc="Demonstrated sample spacing.")
    duration_ = property(lambda self: self._fitted().duration, doc="Demonstrated duration (n - 1) dt.")
    n_samples_ = property(lambda self: self._fitted().n_samples, doc="Demonstrated sample count.")
    n_dims_ = property(lambda self: self._fitted().dim, doc="Number of dimensions d.")

    @property
    def is_fitted(self) -> bool:
        """Whether :meth:`fit` has been called."""
        return getattr(self, "_model", None) is not None

    # ---- persistence ---------------------------------------------------------------------

    def to_dict(self) -> dict:
        """A stable, JSON-able form: ``{"format", "version", "params", "model"}``.

        ``model`` is ``None`` before :meth:`fit`; otherwise it holds the weights, demonstrated
        start, goal, start velocity, degenerate flags, ``dt`` and ``n_samples`` (and the
        parameters the model was fitted with).
        """
        model = None if not self.is_fitted else json.loads(self._model.to_json())
        # the file records the resolved settings (beta_z, alpha_s), as version 1 files always did
        params = {**self._settings(), "n_threads": self._n_threads()}
        return {"format": _FORMAT, "version": _VERSION, "params": params, "model": model}

    @classmethod
    def from_dict(cls, d) -> DMP:
        """Rebuild a DMP from :meth:`to_dict`'s form (ValueError if it is malformed)."""
        if not isinstance(d, dict):
            raise TypeError(f"`d` must be a dict, got {type(d).__name__}")
        if d.get("format") != _FORMAT:
            raise ValueError(f"`d` is not an lfd.DMP dict (format {d.get('format')!r})")
        if d.get("version") != _VERSION:
            raise ValueError(f"`d` has unsupported version {d.get('version')!r} (expected {_VERSION})")
        params = d.get("params")
        if isinstance(params, dict):
            params = {**{k: v for k, v in _LATER_PARAMS.items() if k not in params}, **params}
        if not isinstance(params, dict) or set(params) != {*_PARAM_NAMES, "n_threads"}:
            raise ValueError(f"`d['params']` must hold exactly the keys {[*_PARAM_NAMES, 'n_threads']}")
        obj = cls(**params)
        core = obj._settings()  # a file's settings are checked on load, fitted or not
        obj._n_threads()
        model = d.get("model")
        if model is not None:
            obj._model = _core.DmpModel.from_json(json.dumps(model))
            obj._model_params = core
            # the core writes `start_compensation` only when on
            fitted = {"start_compensation": False, **json.loads(obj._model.to_json())["params"]}
            if fitted != core:
                raise ValueError("`d['model']` was fitted with other parameters than `d['params']`")
        return obj

    def __reduce__(self):
        # the constructor's arguments as given (``beta_z=None`` stays None), and the fit if any
        return (DMP._restore, (self.get_params(), self.to_dict() if self.is_fitted else None))

    @classmethod
    def _restore(cls, params: dict, fitted) -> DMP:
        obj = cls(**params)
        if fitted is not None:
            done = cls.from_dict(fitted)
            obj._model, obj._model_params = done._model, done._model_params
        return obj

    def __repr__(self) -> str:
        state = "fitted" if self.is_fitted else "not fitted"
        return (
            f"DMP(n_basis={self.n_basis}, formulation={self.formulation!r}, "
            f"integrator={self.integrator!r}, regression={self.regression!r}; {state})"
        )
