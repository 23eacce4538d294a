r"""Full pose: position and orientation on one phase (a Cartesian DMP).

The position is a :class:`lfd.DMP`; the orientation, a unit quaternion :math:`q = (w, x, y, z)`
(scalar first, as pytransform3d and movement_primitives store them), follows the quaternion DMP
of Ude et al. (2014), the rotation part of movement_primitives' ``CartesianDMP``:

.. math::

    \tau \dot s = -\alpha_s s, \qquad
    \tau^2 \dot\omega = \alpha_z (\beta_z \log(g q^*) - \tau \omega) - c\, s + F(s), \qquad
    \dot q = \tfrac12 (0, \omega)\, q,

with :math:`\log(g q^*)` the rotation vector (angle times axis) from :math:`q` to the goal
:math:`g`, :math:`\omega` the angular velocity in the world frame, :math:`c = 0` for
``formulation="plain"`` and :math:`c = \alpha_z\beta_z \log(g q_0^*)` for ``"2013"``, and the
forcing :math:`F(s) = s \sum_i \psi_i(s) w_i / \sum_i \psi_i(s)` on the position DMP's basis. Both
parts are built from one set of settings (one phase, one duration), so they move in step. The
rollout integrates :math:`\omega \mathrel{+}= h \dot\omega`, :math:`q \leftarrow \exp(h\omega) q`
(renormalised: every sample is a unit quaternion to round-off) and, with ``reach_goal``, blends
the end error :math:`e = \log(g q(\tau)^*)` out as :math:`\exp(\sigma(t) e)\, q(t)` (the position
DMP's blend), so the last sample is the goal orientation.

**Input orientations** must be finite unit quaternions (norm within ``1e-6`` of 1; normalised);
they are made sign-continuous (each sample flipped to the hemisphere of the previous one:
:math:`q` and :math:`-q` are the same rotation) before the fit.

References
----------
A. Ude, B. Nemec, T. Petric, J. Morimoto, "Orientation in Cartesian space dynamic movement
primitives", ICRA 2014.
"""

from __future__ import annotations

import numpy as np

from . import _check, _core
from .demo import Demo
from .dmp import _PARAM_NAMES, DMP
from .errors import NotFittedError

__all__ = ["CartesianDMP", "nominal_pose"]

_POSE_PARAMS = (*_PARAM_NAMES, "n_threads", "orientation_substeps")


class CartesianDMP:
    r"""Position and orientation DMP on one phase (scikit-learn style estimator).

    The constructor stores its arguments unchanged; :meth:`fit` checks them (TypeError /
    ValueError naming the argument, values by the core); :meth:`get_params`, :meth:`set_params`
    and ``sklearn.base.clone`` work; fitted attributes end in ``_`` and raise
    :class:`lfd.NotFittedError` before :meth:`fit`.

    Parameters
    ----------
    n_basis, formulation, alpha_z, beta_z, alpha_s, regression, ridge, n_threads
        As for :class:`lfd.DMP`, shared by the position and the orientation (``formulation`` must
        be ``"2013"`` or ``"plain"``; the position's integrator and start compensation do not
        apply to the orientation, which starts with the learnt angular velocity or from rest as
        asked, uncompensated).
    orientation_substeps : int, optional
        Euler sub-steps of the orientation per output step (default: at least one, more when the
        output step is coarse, :math:`h \max(\alpha_z, \sqrt{\alpha_z\beta_z}) / \tau \le 0.5`).
        movement_primitives integrates with ``int_dt = 1 ms``: ``dt / int_dt`` sub-steps.

    Attributes
    ----------
    position_ : DMP
        The fitted position DMP.
    weights_ : ndarray, shape (d, n_basis)
        Position forcing weights.
    orientation_weights_ : ndarray, shape (3, n_basis)
        Orientation forcing weights (one row per rotation-vector coordinate).
    start_, goal_ : ndarray, shape (d,)
    start_orientation_, goal_orientation_ : ndarray, shape (4,)
        Demonstrated start and goal (first and last samples, after the sign continuity).
    dt_, duration_ : float
    n_samples_ : int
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
        orientation_substeps=None,
    ):
        # as DMP: the arguments stored unchanged, checked by fit (scikit-learn's contract)
        _check.store(self, locals())

    @classmethod
    def movement_primitives_compatible(cls, n_basis=10, smooth_scaling=False, orientation_substeps=10):
        """movement_primitives' ``CartesianDMP`` (v0.9) with its defaults.

        The position as :meth:`lfd.DMP.movement_primitives_compatible`; the orientation with the
        same gains, basis and fit, integrated by Euler with ``orientation_substeps`` sub-steps per
        output step (its ``int_dt = 0.001`` at ``dt = 0.01``: 10). ``rollout()`` equals its
        ``open_loop()`` after ``imitate(T, Y)`` with ``T = arange(n) * dt`` and
        ``execution_time = T[-1]``.
        """
        pos = DMP.movement_primitives_compatible(n_basis, smooth_scaling)
        obj = cls(**pos.get_params(), orientation_substeps=orientation_substeps)
        obj._base = pos._base  # the fixed settings (see DMP.movement_primitives_compatible)
        return obj

    def get_params(self, deep: bool = True) -> dict:
        """The constructor's arguments, as given (``deep`` is unused)."""
        return {k: getattr(self, k) for k in _POSE_PARAMS}

    def set_params(self, **params) -> CartesianDMP:
        """Set constructor arguments (checked at the next :meth:`fit`); returns ``self``."""
        for k, v in params.items():
            if k not in _POSE_PARAMS:
                raise ValueError(
                    f"invalid parameter `{k}` for CartesianDMP; valid parameters: {', '.join(_POSE_PARAMS)}"
                )
            setattr(self, k, v)
        return self

    def fit(self, points, orientations, dt) -> CartesianDMP:
        """Learn position and orientation from a pose path sampled every ``dt``.

        Parameters
        ----------
        points : array_like, shape (n, d)
            Positions at :math:`t_k = k\\,dt`, :math:`n \\ge 2`.
        orientations : array_like, shape (n, 4)
            Unit quaternions :math:`(w, x, y, z)` at the same times (see the module docstring).
        dt : float
            Sample spacing (> 0).

        Returns
        -------
        self
        """
        pos = DMP(**{k: getattr(self, k) for k in (*_PARAM_NAMES, "n_threads")})
        pos._base = self.__dict__.get("_base")
        _check.integer("orientation_substeps", self.orientation_substeps, 1, optional=True)
        p = _check.array("points", points, 2)
        q = _check.array("orientations", orientations, 2)
        if q.shape[0] != p.shape[0]:
            raise ValueError(
                f"`orientations` must have one row per point: {p.shape[0]} points, {q.shape[0]} orientations"
            )
        pos.fit(p, dt)
        self._orientation = _core.qdmp_fit(q, float(dt), pos._core_params())
        self._position = pos
        return self

    def _fitted(self):
        if getattr(self, "_position", None) is None:
            raise NotFittedError(
                "this CartesianDMP is not fitted yet: call fit(points, orientations, dt) first"
            )
        return self._position, self._orientation

    @property
    def is_fitted(self) -> bool:
        """Whether :meth:`fit` has been called."""
        return getattr(self, "_position", None) is not None

    def rollout(
        self, start=None, goal=None, start_orientation=None, goal_orientation=None, duration=None,
        n_steps=None, *, return_times=False, return_velocities=False,
    ):  # fmt: skip
        r"""Integrate position and orientation to a new start / goal pose over ``duration``.

        Parameters
        ----------
        start, goal : array_like, shape (d,), optional
            New start and goal positions (default: the demonstrated ones).
        start_orientation, goal_orientation : array_like, shape (4,), optional
            New start and goal orientations, unit quaternions (default: the demonstrated ones).
        duration : float, optional
            Movement duration :math:`\tau` (default: the demonstration's).
        n_steps : int, optional
            Samples on :math:`[0, \tau]` (default: ``n_samples_``).
        return_times : bool, default False
            Also return the sample times (first).
        return_velocities : bool, default False
            Also return the position velocities ``yd`` (n, d) and angular velocities
            :math:`\omega` (n, 3) (last).

        Returns
        -------
        y : ndarray, shape (n_steps, d)
            Positions.
        q : ndarray, shape (n_steps, 4)
            Unit quaternions, sign-continuous, in step with ``y`` (one phase).
        """
        pos, rot = self._fitted()
        t, y, yd, _ = pos.rollout(start, goal, duration, n_steps, return_times=True)
        sub = _check.integer("orientation_substeps", self.orientation_substeps, 1, optional=True)
        s = None if start_orientation is None else _check.array("start_orientation", start_orientation, 1)
        g = None if goal_orientation is None else _check.array("goal_orientation", goal_orientation, 1)
        dur = None if duration is None else _check.real("duration", duration, finite=False)
        q, omega, _ = rot.rollout(s, g, dur, len(t), sub)
        out = (y, q)
        if return_times:
            out = (t, *out)
        if return_velocities:
            out = (*out, yd, omega)
        return out

    position_ = property(lambda self: self._fitted()[0], doc="The fitted position DMP.")
    weights_ = property(lambda self: self._fitted()[0].weights_, doc="Position weights (d, n_basis).")
    orientation_weights_ = property(
        lambda self: self._fitted()[1].weights, doc="Orientation weights (3, n_basis)."
    )
    start_ = property(lambda self: self._fitted()[0].start_, doc="Demonstrated start position.")
    goal_ = property(lambda self: self._fitted()[0].goal_, doc="Demonstrated goal position.")
    start_orientation_ = property(lambda self: self._fitted()[1].start, doc="Demonstrated start orientation.")
    goal_orientation_ = property(lambda self: self._fitted()[1].goal, doc="Demonstrated goal orientation.")
    dt_ = property(lambda self: self._fitted()[1].dt, doc="Demonstrated sample spacing.")
    duration_ = property(lambda self: self._fitted()[1].duration, doc="Demonstrated duration.")
    n_samples_ = property(lambda self: self._fitted()[1].n_samples, doc="Demonstrated sample count.")

    def __repr__(self) -> str:
        state = "fitted" if self.is_fitted else "not fitted"
        return f"CartesianDMP(n_basis={self.n_basis}, formulation={self.formulation!r}; {state})"


def nominal_pose(demos, n_components=4, n_steps=None, *, max_iter=100, tol=1e-6, reg_covar=1e-6):
    r"""The nominal pose path of a set of pose demonstrations (mimic on :math:`S^3`).

    A Riemannian Gaussian mixture over :math:`(t, x, q)` (Zeestraten et al. 2017; Calinon 2020):
    each component holds the orientation in the tangent space at its own mean quaternion
    :math:`\mu_{q,k}`, :math:`u = (t, x, \log(q \mu_{q,k}^*))`; EM takes the log maps at the
    current means and the M step's mean orientation is the responsibility-weighted Karcher mean.
    GMR on :math:`t` gives each component's conditional :math:`(x_k(t), r_k(t))`; the position is
    :math:`\sum_k h_k(t) x_k(t)` and the orientation the Karcher mean of
    :math:`\exp(r_k(t)) \mu_{q,k}` with weights :math:`h_k(t)` (exact for one component).

    Parameters
    ----------
    demos : sequence of lfd.Demo with orientations, or of (points, orientations) pairs
        Each demo's positions, shape (T_d, p), and unit quaternions (w, x, y, z), shape (T_d, 4),
        timed :math:`t = k / (T_d - 1)` on [0, 1].
    n_components : int, default 4
    n_steps : int, optional
        Samples of the nominal on [0, 1] (default: the longest demo's length).
    max_iter, tol, reg_covar
        EM iterations, tolerance on the mean log-likelihood, covariance regularisation.

    Returns
    -------
    x : ndarray, shape (n_steps, p)
    q : ndarray, shape (n_steps, 4)
        Unit quaternions, sign-continuous.
    x_cov : ndarray, shape (n_steps, p, p)
    r_cov : ndarray, shape (n_steps, 3, 3)
        Orientation covariance in the tangent space at ``q`` (rotation vectors, rad^2).
    """
    if isinstance(demos, (str, bytes)) or not hasattr(demos, "__len__") or len(demos) == 0:
        raise ValueError("`demos` must be a non-empty sequence of (points, orientations) pairs")
    ts, xs, qs = [], [], []
    for i, d in enumerate(demos):
        if isinstance(d, Demo):
            if d.orientations is None:
                raise ValueError(f"`demos[{i}]` has no orientations")
            d = (d.points, d.orientations)
        if not (isinstance(d, (tuple, list)) and len(d) == 2):
            raise TypeError(f"`demos[{i}]` must be a (points, orientations) pair")
        x = _check.array(f"demos[{i}] points", d[0], 2)
        q = _check.array(f"demos[{i}] orientations", d[1], 2)
        if len(q) != len(x) or len(x) < 2:
            raise ValueError(f"`demos[{i}]`: orientations must have one row per point (>= 2)")
        ts.append(np.linspace(0.0, 1.0, len(x)))
        xs.append(x)
        qs.append(q)
    n = _check.integer("n_steps", n_steps, 2, optional=True)
    n = max(len(x) for x in xs) if n is None else n
    m = _core.PoseGmm.fit(
        np.concatenate(ts), np.concatenate(xs), np.concatenate(qs),
        _check.integer("n_components", n_components, 1), _check.integer("max_iter", max_iter, 0),
        _check.real("tol", tol), _check.real("reg_covar", reg_covar),
    )  # fmt: skip
    return m.regress(np.linspace(0.0, 1.0, n))

