"""Task files: demonstrations with their obstacles and walls, as JSON, ``.npz`` or CSV files.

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

CSV demos
---------
``load_demos`` also reads demonstrations as they are recorded: CSV files, one demo per file, given
as a folder (every ``*.csv`` file in it, sorted by file name: name them ``trial01.csv``,
``trial02.csv``, ... to keep the order), a glob pattern (``"trials/*.csv"``, the matching files
sorted by path), one ``.csv`` file, or a list of ``.csv`` files (in the given order). Each file
starts with a header row naming its columns (case-insensitive, surrounding whitespace ignored):

``t``
    optional: the sample times in seconds, finite and strictly increasing. The demo is resampled
    uniformly in time to its own number of rows, from the first to the last time (linear
    interpolation for the positions, slerp for the orientations): recorded data are often not
    evenly sampled, and lfd takes a demo's samples as equally spaced in time. Without ``t`` the
    rows are taken as equally spaced.
``x``, ``y``, ``z``
    the positions: ``x`` and ``y`` required, ``z`` optional (3-D demos); every file of a task has
    the same dimension.
``qw``, ``qx``, ``qy``, ``qz``
    optional (all four or none): the orientations, quaternions scalar first. Each row is
    normalised (recorded values rounded to a few digits are not exactly unit; a row whose norm is
    off by more than 1% is an error, usually a wrong column) and the rows are made
    sign-continuous (q and -q are the same rotation; each row is flipped to the hemisphere of the
    previous one) before the resampling.

Other columns (``gripper``, ``force``, ...) are ignored and may hold anything. Cells are numbers
(``float`` syntax); NaN, infinities, empty cells and rows with another number of cells than the
header are errors; blank lines are skipped. The file is UTF-8 (a byte-order mark is allowed),
comma-separated.

CSV demos have no obstacles, unless their folder holds an ``obstacles.csv`` (never read as a
demo): a header row with the columns ``demo``, ``class``, ``x``, ``y`` (and ``z`` for 3-D demos),
one row per obstacle. ``demo`` names the demo by its file's stem (``trial01``) or by its 0-based
index in the loaded order; rows naming another CSV file of the folder that was not loaded (a glob
picked some files) are skipped. With demo files from several folders, an ``obstacles.csv`` in any
of them is an error (give one folder). CSV demos carry no MPC settings (give ``lfd fit --walls``).

Errors
------
A missing file raises FileNotFoundError; a damaged or invalid file raises ValueError naming the
file and, for CSV files, the line and column (``trial3.csv: line 7, column 'y': 'abc' is not a
number``); a ``path`` of a wrong type raises TypeError.
"""

from __future__ import annotations

import csv
import glob
import io as _stdio
import json
import os
from dataclasses import dataclass
from typing import Optional, Sequence, Union

import numpy as np

from . import _core
from .demo import Demo, Obstacle, _demo_list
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
        The demonstrations, in the file's order (CSV files: see the module docs).
    mpc : lfd.MPC or None
        The task file's MPC settings (``"mpc"``: e.g. the walls ``d_bounds``), unset ones at
        :class:`lfd.MPC`'s defaults; ``None`` when the file has none (CSV demos never have).
    files : tuple of str
        The files read: the task file, or the CSV file of each demo (one per demo, in order).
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
    for key, what in (("obstacles", "objects"), ("points", "points"), ("orientations", "rows")):
        v = d.get(key, [])
        if not isinstance(v, list) and not (v is None and key == "orientations"):
            raise ValueError(f"demo {i}: {key!r} must be a list of {what}, got {type(v).__name__}")
    obstacles = []
    for j, o in enumerate(d.get("obstacles", [])):
        if not isinstance(o, dict) or "position" not in o or "class" not in o:
            raise ValueError(f"demo {i}, obstacle {j}: expected an object with 'class' and 'position'")
        obstacles.append(_obstacle(f"demo {i}, obstacle {j}", o["position"], o["class"]))
    try:
        return Demo(d["points"], obstacles, orientations=d.get("orientations"))
    except (TypeError, ValueError) as e:
        raise ValueError(f"demo {i}: {e}") from None


def _obstacle(where: str, position, cls) -> Obstacle:
    """``Obstacle(position, cls)``, its TypeError or ValueError a ValueError starting with ``where``."""
    try:
        return Obstacle(position, cls)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where}: {e}") from None


def _text(path: str, what: str, encoding: str = "utf-8") -> str:
    """The text of the file ``path``; ValueError naming the file (a ``what``) when it is not UTF-8."""
    with open(path, "rb") as f:
        raw = f.read()
    try:
        return raw.decode(encoding)
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not a {what}: not UTF-8 text (byte {e.start})") from None


def _version(v, what: str, newer: str = "", ok: bool = True) -> int:
    """``v`` if it is a task file version this lfd reads (and ``ok``); ValueError otherwise."""
    if not ok or type(v) is not int or v not in DEMOS_VERSIONS:
        raise ValueError(
            f"{what} version {v!r} is not supported "
            f"(this lfd reads versions {' and '.join(map(str, DEMOS_VERSIONS))}{newer})"
        )
    return v


def read_json(path: str, what: str):
    """The JSON document in the file ``path`` (``what`` names it in messages).

    Every way a file can be damaged (not UTF-8, truncated, bit flips, nesting too deep for the
    parser, numbers too long) raises ValueError naming the file.
    """
    return parse_json(_text(path, what), f"{path}: ")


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
    unknown = sorted(set(d) - set(MPC._param_names()))
    if unknown:
        names = ", ".join(map(repr, unknown))
        raise ValueError(f"'mpc': unknown setting(s) {names} (lfd.MPC has {', '.join(MPC._param_names())})")
    try:
        mpc = MPC(**d)
        mpc.to_dict()  # checks every setting
    except (TypeError, ValueError, LfdError, OverflowError, RecursionError) as e:
        raise ValueError(f"'mpc': {e}") from None
    return mpc


def _load_json(path: str) -> Task:
    data = read_json(path, "task file")
    if not isinstance(data, dict) or data.get("format") != DEMOS_FORMAT:
        raise ValueError(f"{path}: not an lfd task file (expected \"format\": \"{DEMOS_FORMAT}\")")
    _version(data.get("version"), f"{path}: task file", "; a newer lfd may read it")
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
        _version(v.tolist(), "task archive", ok=v.shape == () and v.dtype.kind in "iu")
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
                obstacles = [_obstacle(f"obstacle {j}", p, str(c)) for j, (p, c) in enumerate(zip(pos, cls))]
            demos.append(Demo(z[f"points_{i}"], obstacles, orientations=z.get(f"orientations_{i}")))
        except (TypeError, ValueError) as e:
            raise ValueError(f"{path}: demo {i}: {e}") from None
        i += 1
    if not demos:
        raise ValueError(f"{path}: no 'points_0' array: not an lfd task archive")
    return Task(demos, mpc, (path,))


# --------------------------------------------------------------------------------------------------
# CSV

_OBSTACLES_CSV = "obstacles.csv"
_QUAT_COLUMNS = ("qw", "qx", "qy", "qz")
_QUAT_NORM_TOL = 0.01


def _is_csv(path: str) -> bool:
    return path.lower().endswith(".csv")


def _is_obstacles_file(path: str) -> bool:
    return os.path.basename(path).lower() == _OBSTACLES_CSV


def _read_csv_table(path: str, what: str):
    """The header (stripped, lower-case names) and the data rows ``(line, cells)`` of a CSV file."""
    reader = csv.reader(_stdio.StringIO(_text(path, what, "utf-8-sig"), newline=""))
    header, rows = None, []
    try:
        for cells in reader:
            if not any(c.strip() for c in cells):
                continue  # blank line
            if header is None:
                header = [c.strip().lower() for c in cells]
            else:
                rows.append((reader.line_num, cells))
    except csv.Error as e:
        raise ValueError(f"{path}: line {reader.line_num}: not valid CSV ({e})") from None
    if header is None:
        raise ValueError(f"{path}: empty file: a {what} starts with a header row naming its columns")
    return header, rows


def _columns(path: str, header: list, required: Sequence[str], optional: Sequence[str], what: str) -> dict:
    """Index of each required / present optional column; ValueError naming the first missing one."""
    where = {}
    for k, name in enumerate(header):
        if name in where and name in (*required, *optional):
            raise ValueError(f"{path}: the header names the column {name!r} twice")
        where.setdefault(name, k)
    for name in required:
        if name not in where:
            try:
                [float(c) for c in header]
                hint = "; the first row must be a header naming the columns"
            except ValueError:
                hint = ""
            found = ", ".join(repr(c) for c in header)
            raise ValueError(f"{path}: no {name!r} column in the header (columns: {found}){hint} ({what})")
    return {name: where[name] for name in (*required, *optional) if name in where}


def _numbers(path: str, header: list, rows: list, columns: dict) -> dict:
    """The named columns as float arrays; ValueError naming the line and column of a bad cell."""
    out = {name: np.empty(len(rows)) for name in columns}
    for r, (line, cells) in enumerate(rows):
        if len(cells) != len(header):
            raise ValueError(f"{path}: line {line}: {len(cells)} cells, the header has {len(header)} columns")
        for name, k in columns.items():
            cell = cells[k].strip()
            try:
                v = float(cell)
            except ValueError:
                shown = "an empty cell" if not cell else repr(cell)
                raise ValueError(f"{path}: line {line}, column {name!r}: {shown} is not a number") from None
            if not np.isfinite(v):
                raise ValueError(f"{path}: line {line}, column {name!r}: {cell} is not finite")
            out[name][r] = v
    return out


def _unit_continuous(path: str, q: np.ndarray, lines: list) -> np.ndarray:
    """Rows normalised (norm within 1% of 1) and flipped to the hemisphere of the previous row."""
    norm = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(np.abs(norm - 1.0) > _QUAT_NORM_TOL)
    if bad.size:
        k = int(bad[0])
        raise ValueError(
            f"{path}: line {lines[k]}, columns qw,qx,qy,qz: the quaternion has norm {norm[k]:.6g}, not 1 "
            f"(within {_QUAT_NORM_TOL:g}): not a unit quaternion (w, x, y, z)"
        )
    return _core.unit_quaternions(q / norm[:, None])


def _slerp(t: np.ndarray, q: np.ndarray, tu: np.ndarray) -> np.ndarray:
    """Unit quaternions ``q`` (n, 4) at the times ``t``, sign-continuous, slerped to the times ``tu``."""
    k = np.clip(np.searchsorted(t, tu, side="right") - 1, 0, len(t) - 2)
    u = np.clip((tu - t[k]) / (t[k + 1] - t[k]), 0.0, 1.0)[:, None]
    a, b = q[k], q[k + 1]
    # half the angle between a and b, accurate for small angles too (a . b >= 0: continuous)
    theta = 2.0 * np.arctan2(np.linalg.norm(a - b, axis=1), np.linalg.norm(a + b, axis=1))[:, None]
    small = theta < 1e-6
    s = np.sin(np.where(small, 1.0, theta))
    wa = np.where(small, 1.0 - u, np.sin((1.0 - u) * theta) / s)
    wb = np.where(small, u, np.sin(u * theta) / s)
    out = wa * a + wb * b
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _demo_from_csv(path: str) -> Demo:
    header, rows = _read_csv_table(path, "CSV demo")
    present = [c for c in _QUAT_COLUMNS if c in header]
    if present and len(present) != 4:
        missing = [c for c in _QUAT_COLUMNS if c not in header]
        raise ValueError(
            f"{path}: the header has the orientation column(s) {', '.join(present)} but not "
            f"{', '.join(missing)}: give all four of qw, qx, qy, qz or none"
        )
    columns = _columns(path, header, ("x", "y"), ("z", "t", *_QUAT_COLUMNS), "a CSV demo has x, y[, z]")
    if len(rows) < 2:
        raise ValueError(f"{path}: a demo needs at least 2 rows of samples, got {len(rows)}")
    v = _numbers(path, header, rows, columns)
    lines = [line for line, _ in rows]
    points = np.column_stack([v[c] for c in "xyz" if c in v])
    quats = None
    if present:
        quats = _unit_continuous(path, np.column_stack([v[c] for c in _QUAT_COLUMNS]), lines)
    if "t" in v:
        t = v["t"]
        steps = np.diff(t)
        if not np.all(steps > 0):
            k = int(np.flatnonzero(~(steps > 0))[0]) + 1
            raise ValueError(
                f"{path}: line {lines[k]}, column 't': t = {t[k]:.17g} is not after the previous row's "
                f"{t[k - 1]:.17g} (the times must be strictly increasing)"
            )
        tu = np.linspace(t[0], t[-1], len(t))
        points = np.column_stack([np.interp(tu, t, points[:, j]) for j in range(points.shape[1])])
        if quats is not None:
            quats = _slerp(t, quats, tu)
    try:
        return Demo(points, orientations=quats)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{path}: {e}") from None


def _obstacles_from_csv(path: str, files: list, demos: list, folder_files: list) -> None:
    """Adds the obstacles of ``obstacles.csv`` (``path``) to ``demos`` (read from ``files``), in place."""
    dim = demos[0].dim
    header, rows = _read_csv_table(path, "obstacles file")
    names = ("x", "y", "z")[:dim]
    columns = _columns(path, header, ("demo", "class", *names), ("z",), "columns demo, class, x, y[, z]")
    if dim == 2 and "z" in columns:
        raise ValueError(f"{path}: a 'z' column, but the demos are 2-D (x, y)")
    stems = {os.path.splitext(os.path.basename(f))[0]: i for i, f in enumerate(files)}
    others = {os.path.splitext(os.path.basename(f))[0] for f in folder_files} - set(stems)
    numeric = {name: k for name, k in columns.items() if name in names}
    v = _numbers(path, header, rows, numeric)
    extra = [[] for _ in demos]
    for r, (line, cells) in enumerate(rows):
        ref = cells[columns["demo"]].strip()
        if ref in stems:
            i = stems[ref]
        elif ref in others:
            continue  # a demo of the folder that was not loaded
        else:
            try:
                i = int(ref)
            except ValueError:
                i = -1
            if not 0 <= i < len(demos):
                known = ", ".join(sorted(stems))
                raise ValueError(
                    f"{path}: line {line}, column 'demo': {ref!r} is neither the stem of a demo file "
                    f"({known}) nor an index 0 to {len(demos) - 1}"
                )
        position, cls = [v[c][r] for c in names], cells[columns["class"]].strip()
        extra[i].append(_obstacle(f"{path}: line {line}", position, cls))
    for i, obs in enumerate(extra):
        if obs:
            d = demos[i]
            demos[i] = Demo(d.points, (*d.obstacles, *obs), orientations=d.orientations)


def _csv_folder_files(folder: str) -> list:
    names = sorted(n for n in os.listdir(folder) if _is_csv(n) and not _is_obstacles_file(n))
    return [os.path.join(folder, n) for n in names if os.path.isfile(os.path.join(folder, n))]


def _load_csv(files: list, source: str) -> Task:
    """The CSV demo ``files`` (in this order), with the ``obstacles.csv`` of their folder."""
    if not files:
        raise ValueError(f"{source}: no CSV demo file")
    demos = [_demo_from_csv(f) for f in files]
    k = next((i for i, d in enumerate(demos) if d.dim != demos[0].dim), None)
    if k is not None:
        raise ValueError(
            f"{source}: the demos mix dimensions: {files[0]} has {demos[0].dim}-D positions, "
            f"{files[k]} {demos[k].dim}-D (a z column in some files only)"
        )
    folders = sorted({os.path.dirname(os.path.abspath(f)) for f in files})
    with_obstacles = [d for d in folders if os.path.isfile(os.path.join(d, _OBSTACLES_CSV))]
    if with_obstacles and len(folders) > 1:
        raise ValueError(
            f"{source}: the demo files come from {len(folders)} folders and "
            f"{os.path.join(with_obstacles[0], _OBSTACLES_CSV)} applies to the files of its folder only: "
            "give the demo files of one folder"
        )
    if with_obstacles:
        obstacles = os.path.join(os.path.dirname(files[0]), _OBSTACLES_CSV)
        _obstacles_from_csv(obstacles, files, demos, _csv_folder_files(with_obstacles[0]))
    return Task(demos, None, tuple(files))


def _load_csv_files(paths: list) -> Task:
    """The CSV demo files ``paths``, given one by one (in this order)."""
    for p in paths:
        if not _is_csv(p):
            raise ValueError(f"{p}: not a .csv file (several files are read as CSV demos, one per file)")
        if not os.path.exists(p):
            raise FileNotFoundError(f"{p}: no such file")
        if _is_obstacles_file(p):
            raise ValueError(f"{p}: holds the obstacles of the CSV demos of its folder, not a demo")
    return _load_csv(paths, paths[0])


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
    path : str or os.PathLike, or a sequence of them
        A JSON task file, an ``.npz`` task archive, a folder of CSV demo files, a glob pattern
        matching CSV demo files (``"trials/*.csv"``; used when no file has that name), one CSV
        file, or a list of CSV files.

    Returns
    -------
    Task
        ``demos`` (list of :class:`lfd.Demo`, each (T, p) points), ``mpc`` (:class:`lfd.MPC` or
        ``None``) and ``files``.

    Raises
    ------
    FileNotFoundError
        If ``path`` (without glob characters) does not exist.
    ValueError
        If a file is not a valid task file or CSV demo (the message names the file and, in CSV
        files, the line and column), a folder holds no CSV file, a glob matches no file, or the
        CSV demos mix 2-D and 3-D positions.
    TypeError
        If ``path`` is not a path or a sequence of paths.
    """
    if isinstance(path, (list, tuple)):
        paths = [_path("path", p) for p in path]
        if not paths:
            raise ValueError("`path`: an empty list of files")
        if len(paths) > 1:
            return _load_csv_files(paths)
        path = paths[0]
    path = _path("path", path)
    if os.path.isdir(path):
        files = _csv_folder_files(path)
        if not files:
            raise ValueError(f"{path}: a folder without CSV demo files (*.csv, one demo per file)")
        return _load_csv(files, path)
    if not os.path.exists(path):
        if any(c in path for c in "*?["):  # a glob pattern
            files = sorted(f for f in glob.glob(path) if os.path.isfile(f) and not _is_obstacles_file(f))
            if not files:
                raise ValueError(f"{path}: the pattern matches no file")
            return _load_csv(files, path)
        raise FileNotFoundError(f"{path}: no such file")
    if path.endswith(".npz"):
        return _load_npz(path)
    return _load_csv_files([path]) if _is_csv(path) else _load_json(path)


def load_demos(path) -> list[Demo]:
    """Read demonstrations: ``load_task(path).demos`` (see :func:`load_task` and the module docs).

    Parameters
    ----------
    path : str or os.PathLike, or a sequence of them
        A JSON or ``.npz`` task file, a folder of CSV files, a glob pattern, a CSV file or a list
        of CSV files.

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
    demos = _demo_list(demos)
    if mpc is not None and not isinstance(mpc, MPC):
        raise TypeError(f"`mpc` must be an lfd.MPC or None, got {type(mpc).__name__}")
    settings = None if mpc is None else {k: v for k, v in mpc.to_dict().items() if v is not None}
    if path.endswith(".npz"):
        arrays = {} if settings is None else {"version": np.array(2), "mpc": np.array(json.dumps(settings))}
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
