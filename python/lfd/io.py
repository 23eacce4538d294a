"""Task files: demonstrations with their obstacles, as JSON or ``.npz``.

JSON task file (``format`` and ``version`` are required)::

    {
      "format": "lfd-demos",
      "version": 1,
      "demos": [
        {"points": [[x, y], ...],                       # (T, p), p = 2 or 3
         "obstacles": [{"class": "marker", "position": [x, y]}, ...]},
        ...
      ]
    }

``.npz`` task file: for demo ``i`` (0, 1, ...), the arrays ``points_i`` (T, p), and if it has obstacles
``obstacles_i`` (n, p) with ``classes_i`` (n,) (strings).
"""

from __future__ import annotations

import json
import os
from typing import Sequence

import numpy as np

from .demo import Demo, Obstacle

__all__ = ["load_demos", "save_demos", "DEMOS_FORMAT", "DEMOS_VERSION"]

DEMOS_FORMAT = "lfd-demos"
DEMOS_VERSION = 1


def _demo_from_json(i: int, d) -> Demo:
    if not isinstance(d, dict) or "points" not in d:
        raise ValueError(f"demo {i}: expected an object with a 'points' list")
    obstacles = []
    for j, o in enumerate(d.get("obstacles", [])):
        if not isinstance(o, dict) or "position" not in o or "class" not in o:
            raise ValueError(f"demo {i}, obstacle {j}: expected an object with 'class' and 'position'")
        try:
            obstacles.append(Obstacle(o["position"], o["class"]))
        except (TypeError, ValueError) as e:
            raise ValueError(f"demo {i}, obstacle {j}: {e}") from None
    try:
        return Demo(d["points"], obstacles)
    except (TypeError, ValueError) as e:
        raise ValueError(f"demo {i}: {e}") from None


def _load_json(path: str) -> list[Demo]:
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e.msg} at line {e.lineno}, column {e.colno})") from None
    if not isinstance(data, dict) or data.get("format") != DEMOS_FORMAT:
        raise ValueError(f"{path}: not an lfd task file (expected \"format\": \"{DEMOS_FORMAT}\")")
    if data.get("version") != DEMOS_VERSION:
        raise ValueError(
            f"{path}: task file version {data.get('version')!r} is not supported "
            f"(this lfd reads version {DEMOS_VERSION})"
        )
    demos = data.get("demos")
    if not isinstance(demos, list) or not demos:
        raise ValueError(f"{path}: 'demos' must be a non-empty list")
    return [_demo_from_json(i, d) for i, d in enumerate(demos)]


def _load_npz(path: str) -> list[Demo]:
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as e:  # numpy raises several types for corrupt archives
        raise ValueError(f"{path}: not a readable .npz archive ({e})") from None
    with z:
        demos = []
        i = 0
        while f"points_{i}" in z.files:
            obstacles = []
            if f"obstacles_{i}" in z.files:
                pos = np.atleast_2d(z[f"obstacles_{i}"])
                if f"classes_{i}" not in z.files:
                    raise ValueError(f"{path}: 'obstacles_{i}' has no matching 'classes_{i}'")
                cls = np.atleast_1d(z[f"classes_{i}"])
                if len(cls) != len(pos):
                    raise ValueError(
                        f"{path}: 'classes_{i}' has {len(cls)} entries, 'obstacles_{i}' has {len(pos)}"
                    )
                obstacles = [Obstacle(p, str(c)) for p, c in zip(pos, cls)]
            try:
                demos.append(Demo(z[f"points_{i}"], obstacles))
            except (TypeError, ValueError) as e:
                raise ValueError(f"{path}: demo {i}: {e}") from None
            i += 1
    if not demos:
        raise ValueError(f"{path}: no 'points_0' array: not an lfd task archive")
    return demos


def load_demos(path: str | os.PathLike) -> list[Demo]:
    """Read demonstrations from a JSON task file or an ``.npz`` archive (see the module docs).

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If the file is not a valid task file; the message says where it is wrong.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no such file")
    if path.endswith(".npz"):
        return _load_npz(path)
    return _load_json(path)


def save_demos(path: str | os.PathLike, demos: Sequence[Demo]) -> None:
    """Write demonstrations as a JSON task file (or ``.npz`` if ``path`` ends with ``.npz``)."""
    path = os.fspath(path)
    demos = list(demos)
    for d in demos:
        if not isinstance(d, Demo):
            raise TypeError(f"`demos` must hold lfd.Demo objects, got {type(d).__name__}")
    if path.endswith(".npz"):
        arrays = {}
        for i, d in enumerate(demos):
            arrays[f"points_{i}"] = np.asarray(d.points)
            if d.obstacles:
                arrays[f"obstacles_{i}"] = np.array([o.position for o in d.obstacles])
                arrays[f"classes_{i}"] = np.array([o.cls for o in d.obstacles])
        np.savez(path, **arrays)
        return
    data = {
        "format": DEMOS_FORMAT,
        "version": DEMOS_VERSION,
        "demos": [
            {
                "points": np.asarray(d.points).tolist(),
                "obstacles": [{"class": o.cls, "position": o.position.tolist()} for o in d.obstacles],
            }
            for d in demos
        ],
    }
    with open(path, "w", encoding="utf-8") as f:
        json.dump(data, f)
