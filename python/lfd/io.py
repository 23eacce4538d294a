"""Task files: demonstrations with their obstacles, as JSON or ``.npz``.

JSON task file (``format`` and ``version`` are required)::

    {
      "format": "lfd-demos",
      "version": 1,
      "demos": [
        {"points": [[x, y], ...],                       # (T, p), p = 2 or 3
         "obstacles": [{"class": "marker", "position": [x, y]}, ...],
         "orientations": [[w, x, y, z], ...]},          # optional: (T, 4) unit quaternions
        ...
      ]
    }

``.npz`` task file: for demo ``i`` (0, 1, ...), the arrays ``points_i`` (T, p), and if it has obstacles
``obstacles_i`` (n, p) with ``classes_i`` (n,) (strings), and if it has orientations
``orientations_i`` (T, 4).

Orientations (full pose, docs/pose.md) are optional in both forms; files without them read as
before (still version 1: the key is an addition an older lfd ignores).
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
    raw = d.get("obstacles", [])
    if not isinstance(raw, list):
        raise ValueError(f"demo {i}: 'obstacles' must be a list of objects, got {type(raw).__name__}")
    obstacles = []
    for j, o in enumerate(raw):
        if not isinstance(o, dict) or "position" not in o or "class" not in o:
            raise ValueError(f"demo {i}, obstacle {j}: expected an object with 'class' and 'position'")
        try:
            obstacles.append(Obstacle(o["position"], o["class"]))
        except (TypeError, ValueError) as e:
            raise ValueError(f"demo {i}, obstacle {j}: {e}") from None
    if not isinstance(d["points"], list):
        raise ValueError(f"demo {i}: 'points' must be a list of points, got {type(d['points']).__name__}")
    quats = d.get("orientations")
    if quats is not None and not isinstance(quats, list):
        raise ValueError(f"demo {i}: 'orientations' must be a list of rows, got {type(quats).__name__}")
    try:
        return Demo(d["points"], obstacles, orientations=quats)
    except (TypeError, ValueError) as e:
        raise ValueError(f"demo {i}: {e}") from None


def read_json(path: str, what: str):
    """The JSON document in the file ``path`` (``what`` names it in messages).

    Every way a file can be damaged (not UTF-8, truncated, bit flips, nesting too deep for the
    parser, numbers too long) raises ValueError naming the file.
    """
    with open(path, "rb") as f:
        raw = f.read()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not a {what}: not UTF-8 text (byte {e.start})") from None
    return parse_json(text, f"{path}: ")


def parse_json(text, prefix: str = ""):
    """``json.loads(text)``, with ValueError (starting with ``prefix``) for every malformed input."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"{prefix}not valid JSON ({e.msg} at line {e.lineno}, column {e.colno})") from None
    except RecursionError:
        raise ValueError(f"{prefix}not valid JSON (nested too deeply)") from None
    except ValueError as e:  # e.g. an integer literal longer than Python's digit limit
        raise ValueError(f"{prefix}not valid JSON ({e})") from None


def _load_json(path: str) -> list[Demo]:
    data = read_json(path, "task file")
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
    try:
        return [_demo_from_json(i, d) for i, d in enumerate(demos)]
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None


def _read_npz(path: str) -> dict:
    """Every array of the archive, read now (``np.load`` is lazy: damage shows when reading)."""
    try:
        z = np.load(path, allow_pickle=False)
        if not hasattr(z, "files"):
            raise ValueError("a single .npy array, not an archive")
        with z:
            return {name: np.asarray(z[name]) for name in z.files}
    except Exception as e:  # zipfile.BadZipFile, EOFError, zlib.error, OSError, ValueError, ...
        raise ValueError(f"{path}: not a readable .npz archive ({type(e).__name__}: {e})") from None


def _load_npz(path: str) -> list[Demo]:
    z = _read_npz(path)
    demos = []
    i = 0
    while f"points_{i}" in z:
        obstacles = []
        try:
            if f"obstacles_{i}" in z:
                pos = np.atleast_2d(z[f"obstacles_{i}"])
                if f"classes_{i}" not in z:
                    raise ValueError(f"'obstacles_{i}' has no matching 'classes_{i}'")
                cls = np.atleast_1d(z[f"classes_{i}"])
                if cls.ndim != 1 or cls.dtype.kind not in "US":
                    raise ValueError(
                        f"'classes_{i}' must be a 1-D array of strings, got {cls.dtype} {cls.shape}"
                    )
                if pos.ndim != 2 or len(cls) != len(pos):
                    raise ValueError(
                        f"'classes_{i}' has {len(cls)} entries, 'obstacles_{i}' has shape {pos.shape}"
                    )
                for j, (p, c) in enumerate(zip(pos, cls)):
                    try:
                        obstacles.append(Obstacle(p, str(c)))
                    except (TypeError, ValueError) as e:
                        raise ValueError(f"obstacle {j}: {e}") from None
            demos.append(Demo(z[f"points_{i}"], obstacles, orientations=z.get(f"orientations_{i}")))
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
            if d.orientations is not None:
                arrays[f"orientations_{i}"] = np.asarray(d.orientations)
        np.savez(path, **arrays)
        return
    def entry(d):
        e = {
            "points": np.asarray(d.points).tolist(),
            "obstacles": [{"class": o.cls, "position": o.position.tolist()} for o in d.obstacles],
        }
        if d.orientations is not None:
            e["orientations"] = np.asarray(d.orientations).tolist()
        return e

    data = {"format": DEMOS_FORMAT, "version": DEMOS_VERSION, "demos": [entry(d) for d in demos]}
    with open(path, "w", encoding="utf-8") as f:
        json.dump(data, f)
