r"""The planner stepped one control tick at a time, around obstacles that move (issue 12).

:func:`lfd.plan` plans a whole path at once around obstacles that stand still.
:class:`OnlinePlanner` holds the same planner's state between control ticks and solves one MPC
step per tick around the obstacles as they are now, predicted over the horizon at constant
velocity, :math:`O_j(t + k\,dt) = O_j + k\,dt\,v_j`. Progress along the nominal is a phase
:math:`\sigma` (in samples) with phase stopping (Ijspeert et al. 2013): it advances by
:math:`1 / (1 + \alpha_{err} \lVert y_{actual} - y_{planned}\rVert^2)` per tick, and a tick that
does not reach the next sample holds the command. With obstacles that do not move, ticking through
the path gives :func:`lfd.plan`'s path. The equations are in ``crates/lfd-core/src/emulate/online.rs``
and ``docs/online.md``.
"""

from __future__ import annotations

import numpy as np

from . import _check, _core
from .demo import _path
from .limits import _given
from .mpc import MPC, Reward, _mpc, _reward

__all__ = ["OnlinePlanner"]


class OnlinePlanner:
    r"""The receding-horizon MPC run one control tick at a time around moving obstacles.

    Parameters
    ----------
    nominal : array_like, shape (T, p)
        The nominal path, one sample per tick (e.g. :meth:`lfd.TaskModel.nominal_for`).
    reward : lfd.Reward
    mpc : lfd.MPC, optional
        Planner settings (default ``lfd.MPC()``): horizon, dynamics, walls and bounds as in
        :func:`lfd.plan`.
    max_obstacles : int, default 16
        The most obstacles a tick takes (every buffer is allocated once, for this many).
    dt : float, default 1.0
        Time between samples (ticks); it scales the obstacles' velocities.
    phase_gain : float, default 1e4
        Phase-stopping gain :math:`\alpha_{err}` (per squared length unit; 0: no phase stopping).
    max_speed, max_accel : float, optional
        Limits on the commands, :math:`v_{max}` in path units per second (m/s) and :math:`a_{max}`
        per second squared, finite and > 0; both or neither (default: the MPC's commands as they
        are; :meth:`lfd.TaskModel.online` gives the demos' limits). Each tick's command
        :math:`y_{t+1}` goes through a rate limiter after the MPC step: with :math:`S = v_{max}\,dt`,
        :math:`h = a_{max}\,dt^2`, the previous step :math:`w = y_t - y_{t-1}` (0 at the start:
        the actor starts at rest), the MPC's step :math:`f = r_{t+1} - r_t` and lag
        :math:`g = r_t - y_t`,

        .. math::

            c = g \min(1, \sigma(\lVert g\rVert) / \lVert g\rVert), \quad
            \sigma(e) = \tfrac{h}{2}\left(\sqrt{1 + 8 e / h} - 1\right), \quad s^* = f + c

        then :math:`s^*` is moved towards :math:`w` until :math:`\lVert s - w\rVert \le h` and
        :math:`\lVert s\rVert \le S`, and :math:`y_{t+1} = y_t + s` (:math:`= r_{t+1}` when no
        limit acted). :math:`\sigma(e)` is the step from which braking by :math:`h` per tick
        stops within :math:`e`, so the command catches up with the MPC over the next ticks and
        brakes onto the goal. So :math:`\lVert y_{t+1} - y_t\rVert \le v_{max}\,dt` and
        :math:`\lVert (y_{t+1} - y_t) - (y_t - y_{t-1})\rVert \le a_{max}\,dt^2` at every tick.

    Attributes
    ----------
    done : bool
        Whether the last sample has been reached (with limits: and the command has settled there,
        at rest; a limited run takes a few more ticks than samples).
    sample : int
        The current sample index.
    ticks : int
        Ticks (calls of :meth:`step`) since the start or the last :meth:`reset`.
    limits : lfd.Limits or None
    phase : float
        The phase :math:`\sigma` in samples.
    position : ndarray (p,)
        The commanded position at the current sample (with limits: the limited command).

    Examples
    --------
    >>> import numpy as np, lfd
    >>> nominal = np.c_[np.linspace(0, 0.2, 101), np.zeros(101)]
    >>> reward = lfd.Reward(Q=[200, 200], R_inv={"marker": [475.8, 8576.3]})
    >>> op = lfd.OnlinePlanner(nominal, reward, dt=0.01)
    >>> while not op.done:
    ...     x = op.step(np.array([[0.1, -0.05 + 0.05 * op.sample * 0.01]]), np.array([[0.0, 0.05]]))
    >>> x.round(6).tolist()
    [0.2, 0.0]
    """

    def __init__(self, nominal, reward: Reward, mpc: MPC | None = None, max_obstacles: int = 16,
                 dt: float = 1.0, phase_gain: float = 1e4, max_speed=None, max_accel=None):  # fmt: skip
        reward = _reward(reward)
        mpc = _mpc(mpc)
        nom = _path(nominal, "nominal", reward.dim)
        self.limits = _given(max_speed, max_accel, None)
        self._inner = _core.OnlinePlanner(
            nom,
            reward._core_reward(),
            mpc._params(),
            _check.integer("max_obstacles", max_obstacles, None),
            _check.real("dt", dt, finite=False),
            _check.real("phase_gain", phase_gain, finite=False),
            None if self.limits is None else self.limits._inner,
        )
        # set by TaskModel.online: the core model, the start, and the goal and via-points given
        self._task = None

    def step(self, obstacles, velocities=None, actual=None, classes=None, trajectory=None) -> np.ndarray:
        """One control tick: the position commanded for the next tick.

        Parameters
        ----------
        obstacles : ndarray, shape (n, p), float64
            The obstacles' positions now (``np.empty((0, p))`` for none), n <= ``max_obstacles``.
        velocities : ndarray, shape (n, p), float64, optional
            Their velocities (per unit of ``dt``); default: they stand still.
        actual : ndarray, shape (p,), float64, optional
            The actor's measured position, for phase stopping; default: on its command.
        classes : sequence of str, optional
            Each obstacle's class (default: the reward's first class).
        trajectory : ndarray, shape (K, n, p), float64, optional
            Instead of ``velocities``: the obstacles' predicted positions at the next K samples,
            ``trajectory[k - 1, j]`` obstacle j at sample ``t + k`` (the last one held beyond K;
            only the first ``min(K, horizon)`` are read). Not together with ``velocities``.

        Returns
        -------
        ndarray (p,)
            The commanded position: the next sample's after an MPC step, the current one's when
            the tick held (phase stopping) or the path is done; with limits, the rate limiter's
            command towards it.

        Raises
        ------
        ValueError
            Naming ``obstacles``, ``velocities``, ``trajectory``, ``actual`` or ``classes`` (shape,
            NaN, too many obstacles, unknown class, both predictions given); the state is then
            unchanged.
        TypeError
            For arrays that are not float64 numpy arrays.
        """
        return self._inner.step(obstacles, velocities, actual, classes, trajectory)

    def _bind_task(self, core, start, goal, via) -> None:
        """Attach the task model the nominal was conditioned with (:meth:`TaskModel.online`)."""
        self._task = core
        self._start, self._goal0 = start, goal
        self._via0 = list(via)
        self._goal, self._via = goal, list(via)
        self._nominal0 = self._inner.nominal

    def set_nominal(self, nominal) -> None:
        r"""Replace the nominal's samples ahead of the current one (the low-level form of
        :meth:`retarget`, for a nominal of your own).

        Samples :math:`t + 1 .. T - 1` become ``nominal``'s; its rows :math:`0 .. t` are not
        read (the past and the present sample stay). The frame, the reward's constants and the
        terminal weights are recomputed along the new path; the sample, phase and warm start
        continue, and the offset is re-expressed in the new frame, :math:`d_t' = N_t'^T (x_t -
        x^N_t)`. For a command without a jump, ``nominal[t + 1]`` should continue from
        ``self.nominal[t]``.

        Parameters
        ----------
        nominal : array_like, shape (T, p)
            As many samples as the planner's (:attr:`n_samples`).

        Raises
        ------
        ValueError
            Naming ``nominal``: shape, NaN, repeated points, or the planner at its last sample.
        """
        nom = _check.array("nominal", nominal, 2, finite=True)
        self._inner.set_nominal(nom)

    def retarget(self, goal=None, via=None) -> None:
        r"""Re-condition the motion ahead on a new goal and/or new via-points, mid-motion.

        Only for a planner made by :meth:`lfd.TaskModel.online`. The present state is an
        observation of the new path: at sample :math:`t` of :math:`T` (normalised time
        :math:`u_t = t / (T - 1)`) the model's :meth:`~lfd.TaskModel.nominal_for` is asked for a
        path from the motion's start to the goal that passes through the planner's nominal at
        :math:`u_t` and one sample earlier, :math:`u_t - \delta` (:math:`\delta` one sample of
        the coarser of the planner's and the model's), and through the via-points still ahead:

        .. math::

            x^{N\prime} = \mathrm{nominal\_for}ig(s,\ g',\ [(u_t - \delta, x^N(u_t - \delta)),
            (u_t, x^N_t)] + \mathrm{via}ig)

        resampled to the planner's :math:`T` samples; samples :math:`t + 1 ..` are replaced
        (:meth:`set_nominal`). The first pin keeps the position, the second the velocity, so the
        command continues without a jump; sample, phase, offset and the rate limiter continue.

        Parameters
        ----------
        goal : array_like, shape (p,), optional
            The new goal (default: keep the current one).
        via : sequence of (t, point), optional
            New via-points: ``t`` the normalised time in (0, 1) of the whole motion (seconds
            divided by ``duration``), increasing and ahead of the present (``t > sample / (T -
            1)``), ``point`` of shape (p,). They are added to the via-points still ahead (one at
            the same time as an earlier one replaces it); those whose time has passed are
            dropped.

        Raises
        ------
        ValueError
            Naming ``goal`` (shape, NaN, the motion done) or ``via[k]`` (shape, NaN, a time not in
            (0, 1), not increasing, or passed); and for a planner not made by
            :meth:`lfd.TaskModel.online`. The planner is then unchanged.
        TypeError
            For a ``via`` that is not a sequence of (t, point) pairs.
        """
        from .task import _point, _via

        if self._task is None:
            raise ValueError(
                "`retarget` needs the task model the nominal came from: make the planner with "
                "TaskModel.online (or give a new nominal with set_nominal)"
            )
        g = self._goal if goal is None else _check.array("goal", goal, 1)
        times, points = _via(via, self._task.dim())
        now = self.sample / (self.n_samples - 1)
        new = []
        if times is not None:
            for k, (t, x) in enumerate(zip(times, points)):
                if not 0.0 < t < 1.0:
                    raise ValueError(f"`via[{k}]` time must lie strictly between 0 and 1, got {t}")
                if t <= now:
                    raise ValueError(
                        f"`via[{k}]` time {t} has passed: the planner is at normalised time {now:.6g}"
                        f" (sample {self.sample} of {self.n_samples - 1})"
                    )
                if k > 0 and t <= times[k - 1]:
                    raise ValueError(f"`via[{k}]` times must increase, got {t} after {times[k - 1]}")
                new.append((float(t), x))
        kept = [v for v in self._via if v[0] > now and all(v[0] != t for t, _ in new)]
        ahead = sorted(kept + new, key=lambda v: v[0])
        vt = np.array([t for t, _ in ahead], dtype=float) if ahead else None
        vx = np.ascontiguousarray(np.vstack([x for _, x in ahead])) if ahead else None
        self._inner.retarget(self._task, _point(self._start, "start"), g, vt, vx)
        self._goal, self._via = g, ahead

    def set_goal(self, goal) -> None:
        """A new goal mid-motion: :meth:`retarget` ``(goal=goal)`` (the via-points ahead kept).

        Parameters
        ----------
        goal : array_like, shape (p,)
        """
        self.retarget(goal=goal)

    def add_via(self, t, point) -> None:
        """A new via-point mid-motion: :meth:`retarget` ``(via=[(t, point)])``.

        Parameters
        ----------
        t : float
            Normalised time in (0, 1) of the whole motion, ahead of the present.
        point : array_like, shape (p,)
        """
        self.retarget(via=[(t, point)])

    @property
    def goal(self) -> np.ndarray:
        """The goal now, shape (p,): the nominal's last sample."""
        return self._inner.nominal[-1]

    @property
    def via(self) -> list:
        """The via-points given (to :meth:`lfd.TaskModel.online` or :meth:`retarget`) still
        ahead, ``[(t, point), ...]``."""
        now = self.sample / (self.n_samples - 1)
        return [(t, x.copy()) for t, x in getattr(self, "_via", ()) if t > now]

    @property
    def nominal(self) -> np.ndarray:
        """The nominal path (T, p), with the samples ahead as the last re-conditioning left them."""
        return self._inner.nominal

    def reset(self) -> None:
        """Back to the start: sample 0, phase 0, no warm start; a planner made by
        :meth:`lfd.TaskModel.online` gets its first nominal, goal and via-points back."""
        self._inner.reset()
        if self._task is not None:
            self._inner.set_nominal(self._nominal0)
            self._goal, self._via = self._goal0, list(self._via0)

    done = property(lambda self: self._inner.done, doc="Whether the motion is done.")
    sample = property(lambda self: self._inner.sample, doc="The current sample index.")
    ticks = property(lambda self: self._inner.ticks, doc="Ticks since the start or the last reset.")
    phase = property(lambda self: self._inner.phase, doc="The phase in samples.")
    position = property(lambda self: self._inner.position, doc="The commanded position (p,).")
    n_samples = property(lambda self: self._inner.n_samples, doc="Number of samples T of the nominal path.")

    def __repr__(self) -> str:
        lim = "" if self.limits is None else f", {self.limits!r}"
        return f"OnlinePlanner(sample={self.sample} of {self.n_samples - 1}, done={self.done}{lim})"
