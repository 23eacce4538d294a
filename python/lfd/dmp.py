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

**Reaching the goal.** The end error
:math:`e = g - y(\tau)` of the integration is blended out over the second half of the movement
(:math:`y + \sigma(t) e` with the quintic :math:`\sigma` from 0 at :math:`\tau/2` to 1 at
:math:`\tau`, zero slope and curvature at both ends), and past :math:`\tau` the correction and the
forcing decay together at the system's own rate; the last sample is the goal to round-off.

**The start.** A rollout started at another velocity than the demonstration's (from rest, the
default) catches up over the first few percent of the movement (the start compensation, see
:class:`DMP`); ``start_velocity="learnt"`` starts it as the demonstration does.

**The end of the demonstration**: the one-sided differences at the last sample are kept, so a
path that arrives moving is fitted as it is.

**Fixed settings** (issue 25). The basis overlap (0.5), the integrator (classical RK4, sub-stepped
where the output step is coarse), the goal correction, the start compensation and the end rule
above are not settings: :meth:`DMP.movement_primitives_compatible` sets them to
movement_primitives' values, and a model file keeps the ones it was fitted with.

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

import numpy as np

from . import _check, _core
from .errors import NotFittedError

__all__ = ["DMP"]

_FORMAT = "lfd.DMP"
_VERSION = 1
#: The settings (the constructor's arguments but ``n_threads``); the core holds their defaults.
_PARAM_NAMES = ("n_basis", "formulation", "alpha_z", "beta_z", "alpha_s", "regression", "ridge")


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
    regression : {"ls", "lwr"}, default "ls"
        Global ridge least squares on the normalised features (close fits), or locally weighted
        regression (each weight its own weighted fit,
        :math:`w_i = \sum_k \psi_i s_k f_k / (\sum_k \psi_i s_k^2 + \text{ridge})`; smoother but
        10-30x further from the demonstration).
    ridge : float, default 1e-6
        Ridge coefficient (>= 0).
    n_threads : int, optional
        Threads for :meth:`rollout_batch` (default: all cores, or ``RAYON_NUM_THREADS``).

    Notes
    -----
    **The start compensation.** A rollout started at another velocity than its weights were
    fitted for (the demonstration's own start velocity; from rest is the default) catches up at
    the start of the movement instead of lagging the demonstration at the system's slow rate: the
    forcing gets the term :math:`h_c = (\tau_d v_{\text{ref}} - \tau v) \sum_{i<6} k_i \phi_i(t/\tau)`,
    six Gaussian kicks :math:`\phi_i(u) = e^{-(u - i\sigma)^2 / 2\sigma^2}`,
    :math:`\sigma = \max(0.01, 2/(n-1))` (zero beyond :math:`8\sigma`), with
    :math:`k = \arg\min \lVert S k - E \rVert^2`, :math:`E` the discrete rollout's response to a
    unit start velocity (in normalised time) and :math:`S` its responses to the kicks.
    :math:`v_{\text{ref}}` is ``start_velocity="learnt"``'s velocity and :math:`\tau_d` the
    demonstrated duration, so a rollout started so is unchanged. See docs/imitate.md.

    Attributes
    ----------
    weights_ : ndarray, shape (d, n_basis)
    centers_, widths_ : ndarray, shape (n_basis,)
    start_, goal_ : ndarray, shape (d,)
        Demonstrated start :math:`y_0` and goal :math:`g` (first and last samples).
    start_velocity_ : ndarray, shape (d,)
        The demonstration's initial velocity.
    compensation_gains_ : ndarray, shape (6,)
        Gains :math:`k_i` of the start compensation's kicks (empty for
        :meth:`movement_primitives_compatible`, which has none).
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
        regression="ls",
        ridge=1e-6,
        n_threads=None,
    ):
        # scikit-learn's contract: store the arguments unchanged; fit() checks them (the core).
        _check.store(self, locals())

    @classmethod
    def movement_primitives_compatible(cls, n_basis=10, smooth_scaling=False, n_threads=None):
        """The DMP of ``movement_primitives.dmp.DMP`` (v0.9) with its defaults.

        Its formulation (``"2013"`` with ``smooth_scaling``, else ``"plain"``), gains
        (:math:`\\alpha_z = 25, \\beta_z = 6.25`, :math:`\\alpha_s = -\\ln 0.01`), basis (overlap 0.8),
        fit (ridge least squares with ``ridge=0``, pseudo-inverse), its RK4 step (which evaluates
        the forcing one step late) and its end rule (final velocity and acceleration zeroed),
        without lfd's goal correction and start compensation: ``rollout()`` equals its
        ``open_loop()`` after ``imitate(T, Y)`` with ``T = arange(n) * dt``. The fixed settings
        are the core's (``_core.DmpParams.movement_primitives_compatible``); they are kept by
        :meth:`to_dict` and pickling, not by ``sklearn.base.clone``.
        """
        base = _core.DmpParams.movement_primitives_compatible(
            _check.integer("n_basis", n_basis, None), _flag("smooth_scaling", smooth_scaling)
        )
        return cls._from_core(base, n_threads)

    @classmethod
    def _from_core(cls, core, n_threads=None) -> DMP:
        """A DMP with every setting of the core's ``core`` (a ``_core.DmpParams``), the fixed
        ones included (the task model's fitted DMP, a model file)."""
        obj = cls(**{k: getattr(core, k) for k in _PARAM_NAMES}, n_threads=n_threads)
        obj._base = core
        return obj

    @classmethod
    def _from_params(cls, params: dict, n_threads=None) -> DMP:
        """A DMP from a model file's ``params`` (every core field; fields added after a file was
        written take the values it was fitted with). ValueError when malformed."""
        if not isinstance(params, dict):
            raise TypeError(f"`params` must be a dict, got {type(params).__name__}")
        return cls._from_core(_core.DmpParams.from_json(json.dumps(params)), n_threads)

    def _core_params(self):
        """The core settings (``lfd._core.DmpParams``), built and checked once by the core.

        Types are checked here (TypeError naming the argument), values and defaults by the
        core (ValueError naming the argument). Rebuilt only when an argument changed
        (``set_params`` or attribute assignment).
        """
        args = (*(getattr(self, k) for k in _PARAM_NAMES), self.__dict__.get("_base"))
        key = tuple(map(id, args))
        cached = self.__dict__.get("_core_params_cache")
        if cached is not None and cached[0] == key:
            return cached[2]
        built = _core.DmpParams(
            n_basis=_check.integer("n_basis", self.n_basis, None),
            formulation=_check.string("formulation", self.formulation),
            alpha_z=_real("alpha_z", self.alpha_z),
            beta_z=_real("beta_z", self.beta_z, optional=True),
            alpha_s=_real("alpha_s", self.alpha_s, optional=True),
            regression=_check.string("regression", self.regression),
            ridge=_real("ridge", self.ridge),
            base=args[-1],
        )
        # the arguments are kept alive with their ids, so an id cannot be reused by another value
        self.__dict__["_core_params_cache"] = (key, args, built)
        return built

    def _settings(self) -> dict:
        """Every core setting (defaults resolved, the fixed ones included) as plain data, checked
        by the core first: what a model file records."""
        return json.loads(self._core_params().to_json())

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
            Replace the finite differences (central inside, one-sided at the ends).

        Returns
        -------
        self
        """
        params = self._core_params()
        self._n_threads()
        p = self._path("path", path)
        dt = _real("dt", dt)
        v = None if velocities is None else self._path("velocities", velocities)
        a = None if accelerations is None else self._path("accelerations", accelerations)
        self._model = _core.dmp_fit(p, dt, params, v, a)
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
            sample's state and time, plus the goal correction's derivatives).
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

        Computed by the core. ``t`` (any shape) must be finite; ValueError when
        :math:`-\alpha_s t / \tau` is too large for the phase to be a float (a negative ``t`` with
        a tiny ``duration``).

        Returns
        -------
        ndarray, shape like ``t``
        """
        m = self._fitted()
        t = _check.array("t", t)
        return m.phase(t.ravel(), _real("duration", duration, optional=True)).reshape(t.shape)

    # ---- fitted attributes ---------------------------------------------------------------

    weights_ = property(lambda self: self._fitted().weights, doc="Weights, shape (d, n_basis).")
    centers_ = property(lambda self: self._fitted().centers, doc="Basis centres in phase.")
    widths_ = property(lambda self: self._fitted().widths, doc="Basis widths h_i.")
    start_ = property(lambda self: self._fitted().start, doc="Demonstrated start y0.")
    goal_ = property(lambda self: self._fitted().goal, doc="Demonstrated goal g.")
    start_velocity_ = property(lambda self: self._fitted().start_velocity, doc="Demo initial velocity.")
    compensation_gains_ = property(
        lambda self: self._fitted().compensation,
        doc="Gains k_i of the start compensation's kicks, shape (6,) (empty: no compensation).",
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
        """Rebuild a DMP from :meth:`to_dict`'s form (ValueError if it is malformed).

        The ``params`` of every earlier file load (the core maps fields added later to the values
        those files were fitted with); a file fitted with a removed option fails with the core's
        error naming it.
        """
        if not isinstance(d, dict):
            raise TypeError(f"`d` must be a dict, got {type(d).__name__}")
        if d.get("format") != _FORMAT:
            raise ValueError(f"`d` is not an lfd.DMP dict (format {d.get('format')!r})")
        if d.get("version") != _VERSION:
            raise ValueError(f"`d` has unsupported version {d.get('version')!r} (expected {_VERSION})")
        params = d.get("params")
        if not isinstance(params, dict) or "n_threads" not in params:
            raise ValueError("`d['params']` must be a dict of the DMP's settings and `n_threads`")
        params = dict(params)
        n_threads = params.pop("n_threads")
        obj = cls._from_params(params, n_threads)
        core = obj._settings()  # a file's settings are checked on load, fitted or not
        obj._n_threads()
        model = d.get("model")
        if model is not None:
            obj._model = _core.DmpModel.from_json(json.dumps(model))
            if json.loads(obj._model.params.to_json()) != core:
                raise ValueError("`d['model']` was fitted with other parameters than `d['params']`")
        return obj

    def __reduce__(self):
        # the constructor's arguments as given (``beta_z=None`` stays None), the fixed settings
        # of movement_primitives_compatible or a file, and the fit if any
        base = self.__dict__.get("_base")
        fitted = self.to_dict() if self.is_fitted else None
        return (DMP._restore, (self.get_params(), None if base is None else base.to_json(), fitted))

    @classmethod
    def _restore(cls, params: dict, base, fitted) -> DMP:
        obj = cls(**params)
        if base is not None:
            obj._base = _core.DmpParams.from_json(base)
        if fitted is not None:
            obj._model = cls.from_dict(fitted)._model
        return obj

    def __repr__(self) -> str:
        state = "fitted" if self.is_fitted else "not fitted"
        return (
            f"DMP(n_basis={self.n_basis}, formulation={self.formulation!r}, "
            f"regression={self.regression!r}; {state})"
        )
