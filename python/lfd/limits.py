r"""Speed and acceleration limits in the user's units (issue 23): :class:`Limits`.

The MPC's command box bounds the offset change per *sample*; how fast that is depends on the
duration and the control period. :class:`Limits` states what the robot can do per second,
:math:`\lVert\dot x\rVert \le v_{max}` and :math:`\lVert\ddot x\rVert \le a_{max}` (Euclidean norms
over the coordinates, in path units per second and per second squared: m/s and m/s^2 for paths in
metres).

- :meth:`lfd.TaskModel.reproduce` with a ``duration`` :math:`D` keeps the planned geometry and
  stretches the timing uniformly to the smallest duration meeting both limits,

  .. math:: D' = \max\left(D,\; D\,\frac{v_{path}(D)}{v_{max}},\; D\sqrt{\frac{a_{path}(D)}{a_{max}}}\right)

  (velocities scale as :math:`1/D`, accelerations as :math:`1/D^2`; :math:`v_{path}`,
  :math:`a_{path}` the peaks of :func:`peaks`), with an :class:`lfd.LfdWarning` when
  :math:`D' > D`.
- :class:`lfd.OnlinePlanner` passes each tick's MPC command through a rate limiter: the commanded
  step stays within :math:`v_{max}\,dt` and its change between ticks within :math:`a_{max}\,dt^2`,
  braking onto the reference; the planner is done once the path's end is reached and the command
  has settled on it at rest.
- Defaults (:meth:`lfd.TaskModel.limits_for`): the demos' own largest speed and acceleration had
  they taken :math:`D` seconds, times ``MARGIN`` = 1.5:
  :math:`v_{max}(D) = 1.5\, v_1 / D`, :math:`a_{max}(D) = 1.5\, a_1 / D^2`, with :math:`v_1`,
  :math:`a_1` the demos' peaks over a unit duration (:func:`demo_peaks`).

The equations are in ``crates/lfd-core/src/limits.rs``; see docs/online.md and docs/task-spec.md.
"""

from __future__ import annotations

import numpy as np

from . import _check, _core

__all__ = ["Limits"]

#: The default limits' margin over the demos' peaks (``crates/lfd-core/src/limits.rs``).
MARGIN = 1.5


class Limits:
    r"""Speed and acceleration limits: :math:`\lVert\dot x\rVert \le v_{max}` and
    :math:`\lVert\ddot x\rVert \le a_{max}` (Euclidean norms).

    Parameters
    ----------
    max_speed : float
        :math:`v_{max}` in path units per second (m/s for paths in metres), finite and > 0.
    max_accel : float
        :math:`a_{max}` in path units per second squared (m/s^2), finite and > 0.

    Raises
    ------
    ValueError
        Naming ``max_speed`` or ``max_accel`` when it is not finite and > 0.
    TypeError
        When it is not a real number.

    Examples
    --------
    >>> import lfd
    >>> lfd.Limits(0.5, 2.0)
    Limits(max_speed=0.5, max_accel=2.0)
    """

    __slots__ = ("_inner",)

    def __init__(self, max_speed: float, max_accel: float):
        v = _check.real("max_speed", max_speed, finite=False)
        self._inner = _core.Limits(v, _check.real("max_accel", max_accel, finite=False))

    max_speed = property(lambda self: self._inner.max_speed, doc=":math:`v_{max}`.")
    max_accel = property(lambda self: self._inner.max_accel, doc=":math:`a_{max}`.")

    def __iter__(self):
        return iter((self.max_speed, self.max_accel))

    def __eq__(self, other) -> bool:
        return isinstance(other, Limits) and tuple(self) == tuple(other)

    def __hash__(self) -> int:
        return hash(tuple(self))

    def __repr__(self) -> str:
        return f"Limits(max_speed={self.max_speed:.6g}, max_accel={self.max_accel:.6g})"


def peaks(x, duration: float) -> tuple:
    r"""The largest speed and acceleration of a path ``x`` (T, p) run in ``duration`` seconds.

    :math:`v_{path} = \max_j \lVert\dot x_j\rVert`, :math:`a_{path} = \max_j \lVert\ddot x_j\rVert`
    with the finite differences of :class:`lfd.Trajectory` (T = 2: the one step over ``duration``,
    acceleration 0).
    """
    return _core.path_peaks(_check.array("x", x, 2), _check.real("duration", duration, finite=False))


def demo_peaks(demos) -> tuple:
    r"""The demos' peaks per unit duration :math:`(v_1, a_1)`: the largest :func:`peaks` of each
    demo's points over :math:`t \in [0, 1]` (its samples equally spaced)."""
    return _core.demo_peaks([_check.array("demos", np.asarray(d.points, dtype=float), 2) for d in demos])


def _given(max_speed, max_accel, default) -> Limits:
    """``Limits`` from the arguments, each None taking ``default``'s (a ``Limits`` or None)."""
    if max_speed is None and max_accel is None:
        return default
    if default is None and (max_speed is None or max_accel is None):
        raise ValueError("give both `max_speed` and `max_accel` (or neither: no limits)")
    v = default.max_speed if max_speed is None else max_speed
    a = default.max_accel if max_accel is None else max_accel
    return Limits(v, a)
