"""Task files: demonstrations with their obstacles and walls, as JSON or ``.npz``.

:func:`load_demos` returns the demonstrations (a list of :class:`lfd.Demo`); :func:`load_task`
returns them with the task-level settings a task file may carry (a :class:`Task`: today the MPC
settings the demos were recorded under, e.g. the walls of a corridor); :func:`save_demos` and
:func:`save_task` write a JSON or ``.npz`` task file.

JSON task file
--------------
``format`` and ``version`` are required::

    {
      "format": "lfd-demos",
      "version": 2,                                     # 1 without "mpc", 2 with it
      "mpc": {"d_bounds": [[-0.02], [0.02]],            # optional: lfd.MPC settings (see below)
              "horizon": 10, "lag": 0.5},
      "demos": [
        {"points": [[x, y], ...],                       # (T, p), p = 2 or 3
         "obstacles": [{"class": "marker", "position": [x, y]}, ...],
         "orientations": [[w, x, y, z], ...]},          # optional: (T, 4) unit quaternions
        ...
      ]
    }

``"mpc"`` (optional) holds :class:`lfd.MPC` settings, any subset of its constructor's arguments as
:meth:`lfd.MPC.to_dict` writes them (``horizon``, ``lag``, ``u_max``, ``d_bounds``, ``A``, ``B``,
``max_iter``, ``tol``, ``solver``; ``null`` is the default). Its main use is the walls the demos
were recorded between: ``d_bounds`` = ``[d_min, d_max]``, the offset bounds about the nominal path
(scalars, or one value per normal direction), which the inverse optimal control must know to learn
the reward that made the demos. ``lfd fit`` uses these settings where its command line gives none.

Versions: a file with ``"mpc"`` is written as version 2, one without as version 1 (readable by
every lfd). The version changes because an lfd that reads version 1 only would ignore the key and
silently fit without the walls (another reward); it refuses version 2 instead. This lfd reads
both, and ``"mpc"`` in a version 1 file too.

Orientations (full pose, docs/pose.md) are optional in every form; files without them read as
before (the key is an addition an older lfd ignores, which then fits the positions alone).

``.npz`` task file
------------------
For demo ``i`` (0, 1, ...), the arrays ``points_i`` (T, p), and if it has obstacles
``obstacles_i`` (n, p) with ``classes_i`` (n,) (strings), and if it has orientations
``orientations_i`` (T, 4). With MPC settings, ``mpc`` holds the ``"mpc"`` object above as JSON
text (a 0-d string array) and ``version`` the number 2 (an older lfd, which did not look for a
version in archives, reads such an archive without its walls).

Errors
------
A missing file raises FileNotFoundError; a damaged or invalid file raises ValueError naming the
file; a ``path`` of a wrong type raises TypeError.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Optional, Sequence, Union

import numpy as np

from .demo import Demo, Obstacle
from .errors import LfdError
from .mpc import MPC

__all__ = [
    "Task",
    "load_task",
    "load_demos",
    "save_demos",
    "save_task",
    "DEMOS_FORMAT",
    "DEMOS_VERSION",
    "DEMOS_VERSIONS",
]

DEMOS_FORMAT = "lfd-demos"
#: The newest task file version this lfd writes (2: with the task-level ``"mpc"``).
DEMOS_VERSION = 2
#: The task file versions this lfd reads.
DEMOS_VERSIONS = (1, 2)

PathLike = Union[str, "os.PathLike[str]"]


@dataclass(frozen=True)
class Task:
    """A task as a task file describes it: the demonstrations and the settings they were made with.

    Attributes
    ----------
    demos : list of lfd.Demo
        The demonstrations, in the file's order.
    mpc : lfd.MPC or None
        The task file's MPC settings (``"mpc"``: e.g. the walls ``d_bounds``), unset ones at
        :class:`lfd.MPC`'s defaults; ``None`` when the file has none.
    files : tuple of str
        The files read: the task file.
    """

    demos: list
    mpc: Optional[MPC] = None
    files: tuple = ()

    @property
    def d_bounds(self):
        """The walls, ``(d_min, d_max)`` of :attr:`mpc`, or ``None`` without MPC settings or bounds."""
        return None if self.mpc is None else self.mpc.d_bounds


# --------------------------------------------------------------------------------------------------
# JSON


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


def _mpc_from_data(d) -> MPC:
    """The ``"mpc"`` entry of a task file as an :class:`lfd.MPC` (its settings checked now)."""
    if not isinstance(d, dict):
        raise ValueError(f"'mpc' must be an object of lfd.MPC settings, got {type(d).__name__}")
    unknown = sorted(set(d) - set(MPC._PARAMS))
    if unknown:
        names = ", ".join(map(repr, unknown))
        raise ValueError(f"'mpc': unknown setting(s) {names} (lfd.MPC has {', '.join(MPC._PARAMS)})")
    try:
        mpc = MPC(**d)
        mpc.to_dict()  # checks every setting
    except (TypeError, ValueError, LfdError, OverflowError, RecursionError) as e:
        raise ValueError(f"'mpc': {e}") from None
    return mpc


def _mpc_to_data(mpc: MPC) -> dict:
    return {k: v for k, v in mpc.to_dict().items() if v is not None}


def _load_json(path: str) -> Task:
    data = read_json(path, "task file")
    if not isinstance(data, dict) or data.get("format") != DEMOS_FORMAT:
        raise ValueError(f"{path}: not an lfd task file (expected \"format\": \"{DEMOS_FORMAT}\")")
    version = data.get("version")
    if type(version) is not int or version not in DEMOS_VERSIONS:
        raise ValueError(
            f"{path}: task file version {version!r} is not supported "
            f"(this lfd reads versions {' and '.join(map(str, DEMOS_VERSIONS))}; a newer lfd may read it)"
        )
    demos = data.get("demos")
    if not isinstance(demos, list) or not demos:
        raise ValueError(f"{path}: 'demos' must be a non-empty list")
    try:
        mpc = _mpc_from_data(data["mpc"]) if data.get("mpc") is not None else None
        return Task([_demo_from_json(i, d) for i, d in enumerate(demos)], mpc, (path,))
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None


# --------------------------------------------------------------------------------------------------
# npz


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


def _npz_settings(z: dict) -> Optional[MPC]:
    if "version" in z:
        v = z["version"]
        if v.shape != () or v.dtype.kind not in "iu" or int(v) not in DEMOS_VERSIONS:
            raise ValueError(
                f"task archive version {v.tolist()!r} is not supported "
                f"(this lfd reads versions {' and '.join(map(str, DEMOS_VERSIONS))})"
            )
    if "mpc" not in z:
        return None
    text = z["mpc"]
    if text.shape != () or text.dtype.kind != "U":
        raise ValueError(f"'mpc' must be a 0-d string array holding JSON, got {text.dtype} {text.shape}")
    data = parse_json(str(text), "'mpc': ")
    return None if data is None else _mpc_from_data(data)


def _load_npz(path: str) -> Task:
    z = _read_npz(path)
    try:
        mpc = _npz_settings(z)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None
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
    return Task(demos, mpc, (path,))


# --------------------------------------------------------------------------------------------------
# the public functions


def _path(name: str, path) -> str:
    if isinstance(path, (str, bytes)) or hasattr(path, "__fspath__"):
        return os.fsdecode(os.fspath(path))
    raise TypeError(f"`{name}` must be a path (str or os.PathLike), got {type(path).__name__}")


def load_task(path) -> Task:
    """Read a task: demonstrations and the task file's MPC settings (see the module docs).

    Parameters
    ----------
    path : str or os.PathLike
        A JSON task file or an ``.npz`` task archive.

    Returns
    -------
    Task
        ``demos`` (list of :class:`lfd.Demo`, each (T, p) points), ``mpc`` (:class:`lfd.MPC` or
        ``None``) and ``files``.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If the file is not a valid task file; the message says where it is wrong.
    TypeError
        If ``path`` is not a path.
    """
    path = _path("path", path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no such file")
    if path.endswith(".npz"):
        return _load_npz(path)
    return _load_json(path)


def load_demos(path) -> list[Demo]:
    """Read demonstrations: ``load_task(path).demos`` (see :func:`load_task` and the module docs).

    Parameters
    ----------
    path : str or os.PathLike
        A JSON or ``.npz`` task file.

    Returns
    -------
    list of lfd.Demo
        Each with points (T, p), its obstacles and, if given, orientations (T, 4).

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If the file is not a valid task file; the message says where it is wrong.
    """
    return load_task(path).demos


def save_demos(path: PathLike, demos: Sequence[Demo], *, mpc: Optional[MPC] = None) -> None:
    """Write demonstrations as a JSON task file (or ``.npz`` if ``path`` ends with ``.npz``).

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    demos : sequence of lfd.Demo
        Points (T, p), obstacles and orientations (T, 4) are written.
    mpc : lfd.MPC, optional (keyword)
        The MPC settings the demos were recorded under (the walls ``d_bounds`` above all), written
        as the task-level ``"mpc"`` (then the file is version 2; without it, version 1).

    Raises
    ------
    TypeError
        If ``demos`` holds something else than :class:`lfd.Demo` or ``mpc`` is not an
        :class:`lfd.MPC`.
    ValueError
        If ``demos`` is empty or ``mpc`` has invalid settings.
    """
    path = _path("path", path)
    demos = list(demos)
    for d in demos:
        if not isinstance(d, Demo):
            raise TypeError(f"`demos` must hold lfd.Demo objects, got {type(d).__name__}")
    if not demos:
        raise ValueError("`demos` must hold at least one lfd.Demo")
    if mpc is not None and not isinstance(mpc, MPC):
        raise TypeError(f"`mpc` must be an lfd.MPC or None, got {type(mpc).__name__}")
    settings = None if mpc is None else _mpc_to_data(mpc)
    if path.endswith(".npz"):
        arrays = {}
        if settings is not None:
            arrays["version"] = np.array(2)
            arrays["mpc"] = np.array(json.dumps(settings))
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

    data = {"format": DEMOS_FORMAT, "version": 1 if settings is None else 2}
    if settings is not None:
        data["mpc"] = settings
    data["demos"] = [entry(d) for d in demos]
    with open(path, "w", encoding="utf-8") as f:
        json.dump(data, f)


def save_task(path: PathLike, task: Task) -> None:
    """Write a :class:`Task` (its demos and MPC settings): ``save_demos(path, task.demos, mpc=task.mpc)``."""
    if not isinstance(task, Task):
        raise TypeError(f"`task` must be an lfd.io.Task, got {type(task).__name__}")
    save_demos(path, task.demos, mpc=task.mpc)
