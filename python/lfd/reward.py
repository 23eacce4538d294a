r"""The learnt reward of the emulate tier, the paper's eq. (5).

.. math::

    R(x_t;\theta,E) = -(x_t - x^N_t)^\top Q (x_t - x^N_t)
                      - \sum_j \exp\!\big(-(x_t - O_j)^\top R_{c(j)}^{-1} (x_t - O_j)\big),

with :math:`Q` and every :math:`R_c^{-1}` diagonal and positive, and the parameters of inverse
optimal control :math:`\theta = \log([\mathrm{diag}\,Q, \mathrm{diag}\,R_{c_1}^{-1}, \dots])`.
The value, its derivatives and the theta packing are the core's (``lfd._core.Reward``), the same
code the planner evaluates.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from . import _check, _core
from .demo import Obstacle

__all__ = ["Reward"]


def _is_path_like(value) -> bool:
    """Whether ``value`` has two dimensions (one (T, p) path rather than a list of them)."""
    try:
        return np.ndim(value) == 2
    except (TypeError, ValueError):  # ragged nesting
        return False


def _obstacles(obstacles, name: str, p: int) -> tuple[np.ndarray, list[str]]:
    try:
        obstacles = [obstacles] if isinstance(obstacles, Obstacle) else list(obstacles)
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
        # types here; shapes and values (positive, finite, diagonal, p = 2 or 3) in the core
        q = _check.array("Q", Q)
        if R_inv is None:
            R_inv = {}
        if not isinstance(R_inv, Mapping):
            raise TypeError(f"`R_inv` must be a dict of class name -> diagonal, got {type(R_inv).__name__}")
        for c in R_inv:
            if not isinstance(c, str):
                raise TypeError(f"`R_inv` keys must be class names (str), got {type(c).__name__}")
        rows = [_check.array(f'R_inv["{c}"]', v) for c, v in R_inv.items()]
        self._set(_core.Reward(q, list(R_inv), rows))

    def _set(self, core) -> None:
        """Holds the core reward (``lfd._core.Reward``) and read-only copies of its diagonals."""
        q = core.q
        q.setflags(write=False)
        r = {}
        for c, row in zip(core.classes, core.r_inv):
            row = np.ascontiguousarray(row)
            row.setflags(write=False)
            r[c] = row
        self._q, self._r, self._obj = q, r, core

    def _core_reward(self):
        """The core reward (``lfd._core.Reward``), built and checked once."""
        return self._obj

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
        r"""Log-parameters :math:`\log([\mathrm{diag}\,Q, \mathrm{diag}\,R_c^{-1} \dots])`.

        Packed by the core (``lfd._core.Reward.theta``), the one place that packs theta.
        """
        return self._obj.theta

    @classmethod
    def from_theta(cls, theta, classes) -> Reward:
        """The reward of log-parameters ``theta`` for ``classes`` (in that order; the core unpacks).

        Parameters
        ----------
        theta : array_like, shape (p (1 + K),)
        classes : sequence of str, length K
        """
        if isinstance(classes, str) or not isinstance(classes, Sequence):
            raise TypeError("`classes` must be a sequence of class names")
        th = _check.array("theta", theta, 1)
        core = _core.Reward.from_theta(th, [str(c) for c in classes])
        return cls._wrap(core)

    @classmethod
    def _wrap(cls, core) -> Reward:
        """The reward of a core reward (``lfd._core.Reward``), without rebuilding it."""
        self = cls.__new__(cls)
        self._set(core)
        return self

    def _eval(self, what, x, nominal_point, obstacles):
        pos, cls = _obstacles(obstacles, "obstacles", self.dim)
        # the lengths: the core's check
        xn, x = _check.array("nominal_point", nominal_point, 1), _check.array("x", x, 1)
        return getattr(self._obj, what)(x, xn, pos, cls)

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
        same_classes = isinstance(other, Reward) and self.classes == other.classes  # in the same order
        return same_classes and self.to_dict() == other.to_dict()

    def __hash__(self):
        return hash((tuple(self._q.tolist()), tuple((c, tuple(v.tolist())) for c, v in self._r.items())))

    def __reduce__(self):
        return (Reward, (self._q.copy(), {c: v.copy() for c, v in self._r.items()}))

    def __repr__(self) -> str:
        r = ", ".join(f"{c!r}: {v.tolist()}" for c, v in self._r.items())
        return f"Reward(Q={self._q.tolist()}, R_inv={{{r}}})"


