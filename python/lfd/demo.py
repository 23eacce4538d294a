"""Demonstrations and the objects in their environments."""

from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

from . import _check, _core

__all__ = ["Obstacle", "Demo"]


def _path(value, name: str, p: int | None = None, *, finite: bool = False, copy: bool = False) -> np.ndarray:
    """``value`` as a C-contiguous float64 (T, p) array, T >= 2 and p = 2 or 3 (or the given ``p``):
    TypeError for a wrong type, ValueError naming ``name`` for a wrong shape (or, with ``finite``,
    NaN or infinite values)."""
    arr = _check.array(name, value, 2, finite=finite, copy=copy)
    if arr.shape[1] not in (2, 3) or (p is not None and arr.shape[1] != p) or arr.shape[0] < 2:
        want = "p = 2 or 3" if p is None else f"p = {p} (the reward's)"
        raise ValueError(f"`{name}` must be a (T, p) array with T >= 2 and {want}, got shape {arr.shape}")
    return arr


class Obstacle:
    """A static object of a named class in a demonstration's environment.

    Parameters
    ----------
    position : array_like, shape (p,)
        Position of the object's centre, in the same frame and units as the demonstrations.
    cls : str
        The object's class (e.g. ``"marker"``, ``"cup"``). The emulate tier learns one response
        (one diagonal :math:`R_c^{-1}`) per class.
    """

    __slots__ = ("position", "cls")

    def __init__(self, position, cls: str):
        if not isinstance(cls, str):
            raise TypeError(f"`cls` must be a str, got {type(cls).__name__}")
        if not cls:
            raise ValueError("`cls` must be a non-empty class name")
        pos = _check.array("position", position, (0, 1), finite=True, copy=True).reshape(-1)
        if pos.size not in (2, 3):
            raise ValueError(f"`position` must have 2 or 3 coordinates, got {pos.size}")
        pos.setflags(write=False)
        self.position = pos
        self.cls = cls

    def __repr__(self) -> str:
        return f"Obstacle(position={self.position.tolist()!r}, cls={self.cls!r})"

    def __eq__(self, other) -> bool:
        same_class = isinstance(other, Obstacle) and self.cls == other.cls
        return same_class and np.array_equal(self.position, other.position)

    def __hash__(self) -> int:
        return hash((self.cls, tuple(self.position.tolist())))

    def __reduce__(self):
        return (Obstacle, (self.position.copy(), self.cls))


class Demo:
    """One demonstration: a sampled path and the obstacles present while it was recorded.

    Parameters
    ----------
    points : array_like, shape (T, p)
        Positions at T equally spaced sample times, p = 2 or 3.
    obstacles : sequence of Obstacle, optional
        Objects of the demonstration's environment; each has p coordinates.
    orientations : array_like, shape (T, 4), optional (keyword)
        The tool's orientation at each sample, unit quaternions (w, x, y, z) as pytransform3d and
        movement_primitives store them: finite, norm within 1e-6 of 1 (normalised), else
        ValueError naming ``orientations``. Made sign-continuous on input: each sample is flipped
        to the hemisphere of the previous one (q and -q are the same rotation). ``None``: a
        position-only demo.
    """

    __slots__ = ("points", "obstacles", "orientations")

    def __init__(self, points, obstacles: Iterable[Obstacle] = (), *, orientations=None):
        pts = _path(points, "points", finite=True, copy=True)
        try:
            obs = tuple(obstacles)
        except TypeError:
            raise TypeError(
                f"`obstacles` must be a sequence of lfd.Obstacle, got {type(obstacles).__name__}"
            ) from None
        for o in obs:
            if not isinstance(o, Obstacle):
                raise TypeError(f"`obstacles` must hold lfd.Obstacle objects, got {type(o).__name__}")
            if o.position.size != pts.shape[1]:
                raise ValueError(
                    f"`obstacles`: obstacle {o!r} has {o.position.size} coordinates, "
                    f"the demo has p = {pts.shape[1]}"
                )
        quats = None
        if orientations is not None:
            quats = _core.unit_quaternions(_check.array("orientations", orientations, 2))
            if len(quats) != len(pts):
                raise ValueError(
                    f"`orientations` must have one row per point: {len(pts)} points, {len(quats)} rows"
                )
            quats.setflags(write=False)
        pts.setflags(write=False)
        self.points = pts
        self.obstacles: Sequence[Obstacle] = obs
        self.orientations = quats

    @property
    def n_samples(self) -> int:
        """Number of samples T."""
        return self.points.shape[0]

    @property
    def dim(self) -> int:
        """Spatial dimension p."""
        return self.points.shape[1]

    def _to_core(self) -> _core.Demo:
        """The core's Demo (points and obstacles; the orientations stay on the Python side)."""
        n = len(self.obstacles)
        pos = np.array([o.position for o in self.obstacles], dtype=float).reshape(n, self.dim)
        return _core.Demo(self.points, pos, [o.cls for o in self.obstacles])

    def __len__(self) -> int:
        return self.points.shape[0]

    def __repr__(self) -> str:
        pose = "" if self.orientations is None else ", orientations"
        return f"Demo(T={self.n_samples}, p={self.dim}, obstacles={list(self.obstacles)!r}{pose})"

    def __reduce__(self):
        if self.orientations is None:
            return (Demo, (self.points.copy(), self.obstacles))
        return (_demo_with_orientations, (self.points.copy(), self.obstacles, self.orientations.copy()))


def _demo_with_orientations(points, obstacles, orientations) -> Demo:
    return Demo(points, obstacles, orientations=orientations)


def _demo_list(demos, arrays: bool = False) -> list:
    """``demos`` as a non-empty list of :class:`Demo` (``arrays``: (T, p) arrays are made Demos).

    TypeError for a single demo, a non-sequence or an item of another type; ValueError for an
    empty sequence or (``arrays``) an invalid array, naming ``demos``.
    """
    if isinstance(demos, (Demo, str, bytes)) or (isinstance(demos, np.ndarray) and demos.ndim != 3):
        raise TypeError(f"`demos` must be a sequence of lfd.Demo, got a single {type(demos).__name__}")
    try:
        items = list(demos)
    except TypeError:
        raise TypeError(f"`demos` must be a sequence of lfd.Demo, got {type(demos).__name__}") from None
    if not items:
        raise ValueError("`demos` is empty: give at least one demonstration")
    for i, d in enumerate(items):
        if arrays and isinstance(d, (np.ndarray, list, tuple)):
            try:
                items[i] = Demo(d)
            except (TypeError, ValueError) as e:
                raise ValueError(f"`demos`[{i}]: {e}") from None
        elif not isinstance(d, Demo):
            raise TypeError(f"`demos` must hold lfd.Demo objects, got {type(d).__name__} at index {i}")
    return items
