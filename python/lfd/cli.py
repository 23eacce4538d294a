"""The ``lfd`` command line (docs/cli.md).

Commands
--------
``lfd demo [corridor|sweep]``
    The whole pipeline on built-in scenario data (:mod:`lfd.paper.scenarios`): fits a task model on
    the training demos, prints the results (training and test ``MSE_R``, ``MSE_av``, ``Pr``, the
    learnt theta against the truth, the fit time, the tiers side by side on the test environments)
    and writes a figure (``--figure PATH``, default ``lfd-demo-<scenario>.png``); ``--save-task FILE``
    also writes the training demos with their walls as a task file and prints the ``lfd fit``
    command line that fits the same model from it.
``lfd fit DEMOS -o MODEL``
    Fit a task model on a task file (JSON or ``.npz``), a folder of CSV demos, a glob or CSV files
    (:mod:`lfd.io`) and save it (JSON). The task file's MPC settings (its walls) are used where the
    command line gives none.
``lfd reproduce MODEL [--start X,Y] [--goal X,Y] [--obstacle CLASS:X,Y ...] [--via T,X,Y ...] -o CSV``
    Plan the task for a new start, goal and obstacles and write the path as CSV (with
    ``--duration`` a time column, velocities and accelerations too, the timing stretched when needed
    to meet ``--max-speed`` / ``--max-accel``). A pose model (fitted on demos with orientations,
    docs/pose.md) adds ``qw,qx,qy,qz`` (with ``--duration`` then ``wx,wy,wz``), carried to
    ``--start-orientation`` / ``--goal-orientation`` when given.
``lfd plot MODEL [-o PNG]``
    Draw what a model learnt: its nominal path with the GMR band and its reward around obstacles.
``lfd simulate MODEL [--obstacle CLASS:X,Y --velocity VX,VY ...] [-o CSV|GIF]``
    Run the task online around obstacles moving at constant velocity (the same start, goal, via,
    orientation and limit options as ``reproduce``); a pose model's CSV adds ``qw,qx,qy,qz``.
``lfd tune DEMOS --grid GRID.json -o MODEL``
    Cross-validate a settings grid over the demos (:mod:`lfd.model_selection`) and save the best.

One voice: every length printed is in the task's unit, named (:data:`UNIT`; squared lengths in
``UNIT^2``, speeds in ``UNIT/s``). Every warning (lfd's and any other Python warning raised
during a command) prints as one line ``lfd: warning: ...`` on stderr. Long fits show a progress bar
on stderr (a few lines only when stderr is not a terminal); Ctrl-C stops them cleanly (exit status
130). Every error prints one line ``lfd: error: ...`` on stderr and exits with status 1 (2 for bad
arguments), without a traceback. Bare ``lfd`` prints the commands, one line each, and exits 0.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import re
import shlex
import sys
import time
import warnings
from types import SimpleNamespace
from typing import Optional, Sequence

import numpy as np

from . import io, plot
from ._core import __version__
from .demo import Obstacle
from .errors import LfdError, LfdWarning
from .mpc import MPC, path_normals
from .paper import experiments
from .paper.experiments import _legend_below, fit_summary, theta_lines, theta_table
from .task import TaskModel

__all__ = ["main", "build_parser", "UNIT"]

EXIT_ERROR = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130

#: The length unit of the tasks: lfd's scenarios, defaults (walls, exclusion radius) and limits are
#: in metres, and neither task files nor model files carry another unit.
UNIT = "m"



class _UsageError(Exception):
    """A bad command line (argparse's errors, raised instead of printing usage and exiting)."""


class _Interrupted(Exception):
    """Ctrl-C during a long computation (exit status 130)."""


class _Parser(argparse.ArgumentParser):
    """argparse's parser, its errors raised; a value starting with ``-`` and a digit (``--start
    -0.1,0.2``, ``--goal-orientation -1,0,0,0``) is a value, not an option."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-\.?[0-9]")

    def error(self, message):  # noqa: D401 - argparse's hook
        raise _UsageError(f"{message} (see '{self.prog} --help')")


class _Progress:
    """A progress bar on stderr for ``fit(callback=...)``: iteration, loss and elapsed time.

    On a terminal the bar is redrawn in place. Otherwise (a log file, a pipe) a few lines only:
    the first iteration, each quarter of ``total`` (or iterations 10, 100, 1000, ... without a
    total), and the last iteration when the fit ends (:meth:`close`).
    """

    def __init__(self, total: Optional[int], stream=None, enabled: bool = True, width: int = 24,
                 label: str = "fit", unit: str = "iteration", value: str = "loss"):  # fmt: skip
        self.total, self.enabled, self.width = total, enabled, width
        self.label, self.unit, self.value = label, unit, value
        self.stream = sys.stderr if stream is None else stream
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.iteration, self.loss, self.t0 = 0, float("nan"), time.perf_counter()
        self._printed, self._text = 0, ""  # the last iteration written without a terminal; the bar

    def _milestone(self, it: int) -> bool:
        if it <= 1:
            return True
        if self.total:
            return it % max(1, -(-self.total // 4)) == 0 or it == self.total
        return it >= 10 and str(it).rstrip("0") == "1"

    def _write(self, text: str) -> None:
        self.stream.write(text)
        self.stream.flush()
        self._printed = self.iteration

    def __call__(self, iteration, loss):
        self.iteration, self.loss = int(iteration), float(loss)
        if self.enabled:
            bar, count = "", f"{self.unit} {self.iteration}"
            if self.total:
                filled = int(round(self.width * min(self.iteration, self.total) / self.total))
                bar, count = "[" + "#" * filled + "." * (self.width - filled) + "] ", f"{count}/{self.total}"
            elapsed = time.perf_counter() - self.t0
            self._text = f"{self.label} {bar}{count}  {self.value} {self.loss:.6g}  {elapsed:.1f} s"
            if self.tty:
                self._write("\r" + self._text + "\033[K")
            elif self._milestone(self.iteration):
                self._write(self._text + "\n")

    def close(self):
        """Ends the bar: a new line on a terminal, else the last iteration if not yet written."""
        if self.enabled and self._text and (self.tty or self._printed != self.iteration):
            self._write("\n" if self.tty else self._text + "\n")
            self._text = "" if self.tty else self._text


@contextlib.contextmanager
def _running(progress: _Progress, stopped: Optional[str] = None):
    """Closes ``progress`` however the block ends; Ctrl-C becomes :class:`_Interrupted` with the
    message ``stopped`` (formatted with ``p``, the progress)."""
    try:
        yield progress
    except KeyboardInterrupt:
        if stopped is None:
            raise
        raise _Interrupted(stopped.format(p=progress)) from None
    finally:
        progress.close()


# --------------------------------------------------------------------------------------------------
# the one voice: units, warnings, output files


def _length(value: float, suffix: str = "") -> str:
    """A length (``suffix`` "^2", "/s", "/s^2" for the derived units) with the task's unit named."""
    return f"{value:.4g} {UNIT}{suffix}"


def _one_line(text) -> str:
    return " ".join(str(text).split())


def _warn(message) -> None:
    """The one warning format of the command line: ``lfd: warning: <message>`` on stderr."""
    print(f"lfd: warning: {_one_line(message)}", file=sys.stderr, flush=True)


def _writable(path: str) -> str:
    """``path`` if a file can be written there (its folder exists, it is no folder); checked before
    the work, not after it."""
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"{path}: the folder {folder} does not exist")
    if os.path.isdir(path):
        raise IsADirectoryError(f"{path}: is a folder, not a file to write")
    return path


def _write_csv(path: str, columns: list, header: list) -> None:
    """The columns as CSV (17 significant digits: they read back bit for bit); ``-`` is stdout."""
    out = sys.stdout if path == "-" else _writable(path)
    np.savetxt(out, np.column_stack(columns), delimiter=",", header=",".join(header), comments="",
               fmt="%.17g")  # fmt: skip


def _written(args, text: str) -> None:
    """What a command wrote to ``args.output``, on stdout (nothing when the output is stdout)."""
    if args.output != "-":
        print(f"{text} written to {args.output}")


def _info(args):
    """Where a command's messages go: stderr when its output (CSV) goes to stdout."""
    return sys.stderr if args.output == "-" else sys.stdout


def _save(plt, fig, path: str, stream=None) -> None:
    fig.savefig(_writable(path), dpi=100, bbox_inches="tight")
    plt.close(fig)
    print(f"figure: {path}", file=stream or sys.stdout)


def _table(rows: list, align: str) -> list:
    """Rows of cells (the first the header) as aligned lines; ``align`` one of ``<>`` per column."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(align))]
    return ["  ".join(f"{c:{a}{w}}" for c, a, w in zip(r, align, widths)).rstrip() for r in rows]


def _pct(v: float) -> str:
    """A percentage with one decimal, never ``-0.0``."""
    return f"{round(float(v), 1) + 0.0:.1f}"


# --------------------------------------------------------------------------------------------------
# argument values


def _typed(name: str, convert, what: str, ok=lambda v: True, word: Optional[str] = None):
    """An argparse ``type``: ``convert(text)`` (or ``word`` itself), a usage error (exit 2) saying
    ``what`` was expected when it fails or ``ok`` rejects the value. The range of each setting (e.g.
    ``--components`` >= 1) is the library's to check (exit 1, naming the setting)."""

    def parse(text: str):
        if word is not None and str(text).strip().lower() == word:
            return word
        try:
            v = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not ok(v):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
        return v

    parse.__name__ = name
    return parse


def _positive(v: float) -> bool:
    return math.isfinite(v) and v > 0


_INT = _typed("int", int, "an integer in the 64-bit range", lambda v: -(2**63) <= v < 2**63)
_SEED = _typed("int", int, "an integer from 0 to 2**64 - 1", lambda v: 0 <= v < 2**64)
_components = _typed("auto", int, "a number of components or 'auto'", word="auto")
_cv_arg = _typed("loo", int, "a number of folds or 'loo'", word="loo")
_duration_arg = _typed("duration", float, "a positive number of seconds", _positive)
_limit_arg = _typed("limit", float, "a positive finite number", _positive)
_length_arg = _typed("length", float, f"a positive length in {UNIT}", _positive)
_classes = _typed("classes", lambda t: [c.strip() for c in t.split(",") if c.strip()],
                  "comma-separated class names", bool)  # fmt: skip


def _numbers(text: str, what: str, n: int, form: str) -> np.ndarray:
    """``n`` comma-separated finite numbers; ``form`` describes them in the messages."""
    try:
        v = np.array([float(p) for p in str(text).split(",")], dtype=float)
    except ValueError:
        raise ValueError(f"{what}: expected {form}, got {text!r}") from None
    if v.size != n:
        raise ValueError(f"{what}: expected {form}, got {v.size} numbers in {text!r}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{what}: the numbers must be finite, got {text!r}")
    return v


def _point_parser(dim: int):
    """The parser of a ``dim``-D point option (``X,Y`` or ``X,Y,Z``)."""
    form = f"{','.join('XYZ'[:dim])} (the model is {dim}-D)"
    return lambda text, what: None if text is None else _numbers(text, what, dim, form)


def _obstacles(texts: Sequence[str], dim: int) -> list:
    point, out = _point_parser(dim), []
    for text in texts:
        cls, sep, coords = str(text).rpartition(":")
        if not sep or not cls:
            raise ValueError(f"--obstacle: expected CLASS:X,Y (e.g. marker:0.1,0.02), got {text!r}")
        out.append(Obstacle(point(coords, f"--obstacle {text!r}"), cls))
    return out


def _plan_inputs(args, model) -> SimpleNamespace:
    """The start, goal, obstacles, via-points and orientations of ``reproduce`` and ``simulate``."""
    dim = int(np.asarray(model.nominal_).shape[1])
    point = _point_parser(dim)
    form = f"T,{','.join('XYZ'[:dim])} (a time in (0, 1) and a point; the model is {dim}-D)"
    via = [_numbers(text, "--via", dim + 1, form) for text in args.via]  # the times are the core's to check
    q = {}
    for name in ("start_orientation", "goal_orientation"):
        option, text = "--" + name.replace("_", "-"), getattr(args, name)
        q[name] = None if text is None else _numbers(text, option, 4, "a quaternion W,X,Y,Z like 1,0,0,0")
        if text is not None and not model.has_pose_:
            raise ValueError(f"{option}: the model was fitted on demos without orientations")
    return SimpleNamespace(dim=dim, point=point, start=point(args.start, "--start"),
                           goal=point(args.goal, "--goal"), obstacles=_obstacles(args.obstacle, dim),
                           via=[(v[0], v[1:]) for v in via] or None, **q)  # fmt: skip


def _read_task(paths: Sequence[str]) -> io.Task:
    """The task of the DEMOS arguments: one path (file, folder, glob) or several CSV files."""
    return io.load_task(paths[0] if len(paths) == 1 else list(paths))


def _source(paths: Sequence[str], task: io.Task) -> str:
    """Where the demos came from, for the messages (CSV files: how many, in which order)."""
    if not all(f.lower().endswith(".csv") for f in task.files):
        return paths[0]
    names = [os.path.basename(f) for f in task.files]
    shown = names if len(names) <= 4 else [*names[:2], "...", names[-1]]
    order = "in the order given" if len(paths) > 1 else "sorted by name"
    where = " ".join(paths) if len(paths) <= 2 else f"{paths[0]} ..."
    n = len(names)
    return f"{where} ({n} CSV file{'s' if n > 1 else ''}, {order}: {', '.join(shown)})"


# --------------------------------------------------------------------------------------------------
# commands


def _cmd_demo(args: argparse.Namespace) -> int:
    t_start = time.perf_counter()
    figure = None if args.no_figure else _writable(args.figure or f"lfd-demo-{args.scenario}.png")
    if args.save_task is not None:
        _writable(args.save_task)
    with _running(_Progress(None, enabled=not args.quiet)) as progress:
        exp = experiments.run(args.scenario, seed=args.seed, coupling=False, callback=progress)
    sc, model, sq = exp.scenario, exp.model, f"[{UNIT}^2]"
    print(f"lfd demo (lfd {__version__}): the whole pipeline on the built-in {args.scenario} scenario")
    print(f"{exp.name}: {len(sc.train)} training and {len(sc.test)} test demos, T = {sc.n_samples}, "
          f"classes {', '.join(sc.classes)}, seed {args.seed}; lengths in {UNIT}")  # fmt: skip
    print(f"fit: {exp.fit_seconds:.2f} s ({fit_summary(model.report_)})\n")
    rows = [[name, f"{np.mean(s['mse_r']):.4g}", f"{np.mean(s['mse_av']):.4g}", _pct(np.mean(s["pr"]))]
            for name, s in (("training", exp.train), ("test", exp.test))]  # fmt: skip
    print("\n".join(_table([["demos", f"MSE_R {sq}", f"MSE_av {sq}", "Pr [%]"], *rows], "<>>>")))
    print("\n" + "\n".join(theta_lines(theta_table(model, sc.reward))))
    print(f"\n{exp.name}: test environments ({len(sc.test)} demos, all with obstacles)")
    mm2 = experiments.MM2  # the baseline rows are in mm^2
    rows = [[r["method"], f"{r['mse_r'] / mm2:.4g}", _pct(r["pr"]), f"{r['train_mse_r'] / mm2:.4g}",
             r["note"]] for r in exp.baselines]  # fmt: skip
    head = ["method", f"test MSE_R {sq}", "test Pr [%]", f"train MSE_R {sq}", "note"]
    print("\n".join(_table([head, *rows], "<>>><")))
    print(f"lowest test MSE_R: {min(exp.baselines, key=lambda r: r['mse_r'])['method']}")
    print(f"(the movement_primitives coupling baseline: python -m lfd.paper.experiments {args.scenario})")
    if figure is not None:
        try:
            plt = plot._plt("the figure needs")
            _save(plt, experiments.summary_figure(exp), figure)
        except ImportError as e:
            _warn(f"{e}; no figure written")
    if args.save_task is not None:
        io.save_demos(args.save_task, sc.train, mpc=sc.mpc)
        walls = "" if sc.mpc.d_bounds is None else ", the walls"
        command = ["lfd", "fit", args.save_task, "-o", "model.json", *experiments.fit_options(sc, args.seed)]
        print(f"task file: {args.save_task} ({len(sc.train)} training demos and their MPC settings{walls})")
        print(f"the same model from it: {shlex.join(command)}")
    print(f"total time: {time.perf_counter() - t_start:.1f} s")
    return 0


def _fit_mpc(args: argparse.Namespace, task: io.Task) -> tuple:
    """The MPC of ``lfd fit``: the task file's settings, those given on the command line replacing them."""
    given = {o: (k, v) for o, k, v in (("--horizon", "horizon", args.horizon), ("--lag", "lag", args.lag),
                                       ("--u-max", "u_max", args.u_max)) if v is not None}  # fmt: skip
    if args.walls is not None:
        given["--walls"] = ("d_bounds", (-args.walls, args.walls))
    elif args.d_bounds is not None:
        bounds = _numbers(args.d_bounds, "--d-bounds", 2, "D_MIN,D_MAX (e.g. -0.02,0.02)")
        given["--d-bounds"] = ("d_bounds", tuple(bounds))
    mpc = MPC() if task.mpc is None else task.mpc
    mpc.set_params(**dict(given.values()))
    d = mpc.to_dict()  # checks the settings
    text = f"mpc: horizon {d['horizon']}, lag {d['lag']:g}"
    if d["d_bounds"] is not None:
        lo, hi = (f"{v[0]:g}" if len(v) == 1 else "[" + ", ".join(map("{:g}".format, v)) + "]"
                  for v in d["d_bounds"])  # fmt: skip
        text += f", walls (offset bounds) {lo} to {hi} {UNIT}"
    if d["u_max"] is not None:
        text += f", u_max {_length(d['u_max'])}"
    if task.mpc is not None:
        text += " (the task file's" + (f"; the command line's {', '.join(given)}" if given else "") + ")"
    return mpc, text


def _cmd_fit(args: argparse.Namespace) -> int:
    task = _read_task(args.demos)
    mpc, mpc_text = _fit_mpc(args, task)
    model = TaskModel(  # the command line's one TaskModel
        n_components=args.components, exclude_radius=args.exclude_radius, soft_exclusion=args.soft_exclusion,
        refine_rounds=args.refine_rounds, n_samples=args.samples, mpc=mpc, classes=args.classes,
        n_starts=args.starts, max_iter=args.max_iter, seed=args.seed, n_threads=args.threads,
    )  # fmt: skip
    _writable(args.output)
    print(f"fitting {len(task.demos)} demos ({sum(len(d.obstacles) for d in task.demos)} obstacles) "
          f"from {_source(args.demos, task)}\n{mpc_text}")  # fmt: skip
    stopped = "the fit was stopped at IOC iteration {p.iteration} (loss {p.loss:.6g}); no model written"
    t0 = time.perf_counter()
    with _running(_Progress(args.max_iter, enabled=not args.quiet), stopped) as progress:
        model.fit(task.demos, callback=progress)
    seconds = time.perf_counter() - t0
    if model.hold_failure_ is not None and not args.force:
        raise ValueError(f"{model.hold_failure_}; no model written (--force writes it all the same)")
    model.save(args.output)
    rep = model.report_ or {}
    if model.n_components == "auto":
        print(f"components: {model.n_components_} (auto: the lowest BIC of K = 1 to 10)")
    print(f"classes: {', '.join(model.classes_)}" if model.classes_ else "classes: (none: the demos show no "
          "obstacle, so there is no obstacle response to learn; Q is not determined and plans follow the "
          "nominal path)")  # fmt: skip
    if model.has_pose_:
        print("orientations: learnt (full pose: lfd reproduce and lfd simulate write qw,qx,qy,qz)")
    print("\n".join(theta_lines(theta_table(model))))
    loss = f", loss {float(rep['loss']):.6g}" if "loss" in rep else ""
    print(f"fit time {seconds:.2f} s ({fit_summary(rep)}{loss})")
    if rep.get("status") == "trial_point_failed":
        _warn(f"the IOC stopped early ({rep.get('termination')}); the learnt reward may not be optimal "
              "(more demos or other --starts/--max-iter may help)")  # fmt: skip
    print(f"model written to {args.output}")
    return 0


def _tune_grid(path: str):
    """The grid file: ``{"grid": {...} or [...], "model": {...}}``, or the grid alone."""
    data = io.read_json(path, "grid file")
    if isinstance(data, dict) and "grid" in data:
        unknown = set(data) - {"grid", "model"}
        if unknown:
            keys = ", ".join(sorted(unknown))
            raise ValueError(f"{path}: unknown key(s) {keys} (expected 'grid' and 'model')")
        base = data.get("model", {})
        if not isinstance(base, dict):
            raise ValueError(f"{path}: 'model' must be an object of TaskModel settings")
        return data["grid"], base
    return data, {}


def _cmd_tune(args: argparse.Namespace) -> int:
    from sklearn.base import clone
    from sklearn.model_selection import ParameterGrid

    import lfd

    from . import model_selection

    task = _read_task(args.demos)
    demos = task.demos
    grid, base = _tune_grid(args.grid)
    try:
        # the defaults given explicitly, so that dmp__<name> and mpc__<name> have objects to set;
        # the task file's MPC settings (its walls) are the base the grid file's mpc__<name> change
        mpc = lfd.MPC() if task.mpc is None else task.mpc
        model = lfd.TaskModel(dmp=lfd.DMP(formulation="hybrid"), mpc=mpc).set_params(**base)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{args.grid}: 'model': {_one_line(e)}") from None
    try:
        candidates = list(ParameterGrid(grid))
        for c in candidates:  # a bad setting name fails here, before any fit
            clone(model).set_params(**c)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{args.grid}: {_one_line(e)}") from None
    _writable(args.output)
    n_folds = len(demos) if args.cv == "loo" else args.cv
    print(f"tuning on {len(demos)} demos from {_source(args.demos, task)}: {len(candidates)} candidates x "
          f"{n_folds} folds ({args.backend})")  # fmt: skip
    bar = _Progress(len(candidates) * n_folds, enabled=not args.quiet, label="tune", unit="fit",
                    value="fits/s")  # fmt: skip
    t0 = time.perf_counter()
    with _running(bar, "the search was stopped after {p.iteration} fits; no model written") as progress:
        search = model_selection.grid_search(
            model, grid, demos, cv=args.cv, scoring=args.scoring, backend=args.backend, n_jobs=args.jobs,
            seed=args.seed, callback=lambda done, total: progress(done, done / (time.perf_counter() - t0)),
        )
        if progress.iteration < progress.total:  # a Ray search (or a failed fit) reports at the end
            progress(progress.total, progress.total / (time.perf_counter() - t0))
    seconds = time.perf_counter() - t0
    print(model_selection.format_results(search, unit=UNIT))
    r, i = search.cv_results_, search.best_index_
    pr = r["mean_test_pr"][i]
    pr_text = "Pr undefined: no obstacles" if math.isnan(pr) else f"Pr {pr:.1f} %"
    print(f"best: {search.best_params_} (mean score {search.best_score_:.6g}, "
          f"MSE_R {_length(-r['mean_test_neg_mse_r'][i], '^2')}, {pr_text})")  # fmt: skip
    search.best_estimator_.save(args.output)
    print(f"search time {seconds:.1f} s; best model (refitted on all demos) written to {args.output}")
    return 0


def _orientation_columns(model, p, duration: Optional[float] = None, phase=None) -> tuple:
    """A pose model's orientation columns and their names: ``qw,qx,qy,qz`` in step with the points
    (with ``duration`` then ``wx,wy,wz``; with ``phase``, the online ticks' normalised phases, the
    orientations there); empty for a position-only model."""
    if not model.has_pose_:
        return [], []
    names = ["qw", "qx", "qy", "qz"]
    if duration is not None:
        rot = model.reproduce_orientations(p.start_orientation, p.goal_orientation, duration=duration)
        return [rot.q, rot.omega], [*names, "wx", "wy", "wz"]
    q = np.asarray(model.reproduce_orientations(p.start_orientation, p.goal_orientation), dtype=float)
    if phase is not None:  # the orientation follows the progress along the nominal
        q = io._slerp(np.linspace(0.0, 1.0, len(q)), q, np.asarray(phase, dtype=float))
    return [q], names


def _cmd_reproduce(args: argparse.Namespace) -> int:
    model = TaskModel.load(args.model)
    p = _plan_inputs(args, model)
    plt = None if args.plot is None else plot._plt("--plot needs")
    result = model.reproduce(start=p.start, goal=p.goal, obstacles=p.obstacles, duration=args.duration,
                             max_speed=args.max_speed, max_accel=args.max_accel, via=p.via)  # fmt: skip
    names = list("xyz"[: p.dim])
    if args.duration is None:
        path = np.asarray(result, dtype=float)
        columns, header, what = [path], names, f"path of {len(path)} points"
    else:
        path, end = np.asarray(result.x, dtype=float), float(result.t[-1])
        columns = [result.t, path, result.xd, result.xdd]
        header = ["t", *names, *(c + "d" for c in names), *(c + "dd" for c in names)]
        what = f"trajectory of {len(path)} points over {end:g} s"
    rot, rot_names = _orientation_columns(model, p, None if args.duration is None else end)
    _write_csv(args.output, columns + rot, header + rot_names)
    _written(args, what)
    if plt is not None:
        s = model.start_ if p.start is None else p.start
        g = model.goal_ if p.goal is None else p.goal
        nominal = np.asarray(model.nominal_for(s, g, via=p.via), dtype=float)
        views = [(0, 1)] if p.dim == 2 else [(0, 1), (0, 2)]
        # each panel about as tall as the view's aspect needs, plus room for the legend
        span = [np.ptp(nominal[:, list(v)], axis=0) + 0.06 for v in views]
        heights = [float(np.clip(8.0 * e[1] / max(e[0], 1e-12), 2.0, 7.0)) + 1.8 for e in span]
        fig, axes = plt.subplots(len(views), 1, figsize=(9, sum(heights)), squeeze=False,
                                 gridspec_kw={"height_ratios": heights})  # fmt: skip
        for ax, view in zip(axes[:, 0], views):
            plot.reward_map(model.reward_, nominal, p.obstacles, path=path, ax=ax, axes=view, start=s, goal=g)
            _legend_below(ax)
            ax.set_title("reproduced path on the learnt reward" + _view_name(view, p.dim))
        fig.tight_layout()
        _save(plt, fig, args.plot, _info(args))
    return 0


def _view_name(view, dim: int) -> str:
    return "" if dim == 2 else f" ({'xyz'[view[0]]}-{'xyz'[view[1]]} view)"


def _example_obstacles(model) -> list:
    """One obstacle of each learnt class beside the nominal path (for ``lfd plot``), alternately on
    either side along the path's first normal."""
    nominal = np.asarray(model.nominal_, dtype=float)
    normals, n = path_normals(nominal)[:, :, 0], len(model.classes_)
    extent = float(np.max(np.ptp(nominal, axis=0)))
    out = []
    for i, c in enumerate(model.classes_):
        k = min(max(int(round((i + 1) / (n + 1) * (len(nominal) - 1))), 1), len(nominal) - 2)
        out.append(Obstacle(nominal[k] + (-1) ** i * 0.02 * extent * normals[k], c))
    return out


def _cmd_plot(args: argparse.Namespace) -> int:
    model = TaskModel.load(args.model)
    nominal, cov = np.asarray(model.nominal_, dtype=float), np.asarray(model.nominal_cov_, dtype=float)
    dim = nominal.shape[1]
    plt = plot._plt("lfd plot needs")
    out = _writable(args.output or (os.path.splitext(args.model)[0] + ".png"))
    demos = io.load_demos(args.demos) if args.demos else []
    obstacles = _obstacles(args.obstacle, dim) if args.obstacle else _example_obstacles(model)
    path = np.asarray(model.reproduce(obstacles=obstacles), dtype=float)
    extent = np.ptp(nominal[:, :2], axis=0)
    narrow = max(extent) > 5.0 * max(min(extent), 1e-12)
    if dim == 3:  # one column per view (x-y, x-z), one row per panel
        fig, grid = plt.subplots(3, 2, figsize=(17, 11.5 if narrow else 16))
        rows = [list(grid[:, c]) for c in range(2)]
    else:  # long and narrow: the panels one above the other
        fig, grid = plt.subplots(3, 1, figsize=(10, 10)) if narrow else plt.subplots(1, 3, figsize=(20, 6.2))
        rows = [list(grid)]
    names = ", ".join(o.cls for o in obstacles) or "none"
    for row, view in zip(rows, [(0, 1)] if dim == 2 else [(0, 1), (0, 2)]):
        v, suffix = list(view), _view_name(view, dim)
        plot.demos_and_nominal(demos, [], nominal, ax=row[0], axes=view)
        # the GMR spread across the path in this view: +-2 sigma along the in-view normal
        pn = nominal[:, v]
        normal = path_normals(pn)[:, :, 0]
        sd = np.sqrt(np.maximum(np.einsum("ti,tij,tj->t", normal, cov[:, v][:, :, v], normal), 0.0))
        band = np.vstack([pn + 2 * sd[:, None] * normal, (pn - 2 * sd[:, None] * normal)[::-1]])
        row[0].fill(*(band * 100).T, color="grey", alpha=0.35, lw=0, label="GMR ±2σ across the path")
        row[0].set_title("nominal path (mimic)" + suffix)
        reward = f"learnt reward, {'given' if args.obstacle else 'example'} obstacles: {names}"
        for ax, show, title in ((row[1], "total", reward), (row[2], "obstacles", "its obstacle terms alone")):
            plot.reward_map(model.reward_, nominal, obstacles, path=path, ax=ax, axes=view, show=show,
                            start=model.start_ if show == "total" else None,
                            goal=model.goal_ if show == "total" else None)  # fmt: skip
            ax.set_title(title + suffix)
        for ax in row:
            _legend_below(ax)
    fig.tight_layout()
    _save(plt, fig, out)
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    model = TaskModel.load(args.model)
    p = _plan_inputs(args, model)
    n = len(p.obstacles)
    if len(args.velocity) > n:
        raise ValueError(f"--velocity: {len(args.velocity)} velocities for {n} obstacles")
    vel = np.zeros((n, p.dim))
    for j, text in enumerate(args.velocity):
        vel[j] = p.point(text, f"--velocity {text!r}")
    gif = args.output.lower().endswith(".gif")
    if gif:
        plot._plt("lfd simulate -o GIF needs")
    duration = 1.0 if args.duration is None else args.duration
    op = model.online(p.start, p.goal, duration=duration, dt=args.dt, max_obstacles=max(n, 1),
                      max_speed=args.max_speed, max_accel=args.max_accel, via=p.via)  # fmt: skip
    dt = duration / (op.n_samples - 1)
    p0 = np.array([o.position for o in p.obstacles], dtype=float).reshape(n, p.dim)
    classes = [o.cls for o in p.obstacles]
    path, where, phase = [op.position], [p0.copy()], [op.phase]
    while not op.done:
        now = np.ascontiguousarray(p0 + vel * (op.ticks * dt))
        path.append(op.step(now, vel, classes=classes))
        where.append(p0 + vel * (op.ticks * dt))
        phase.append(op.phase)
    path, where = np.array(path), np.array(where)
    info = _info(args)
    fastest = float(np.max(np.linalg.norm(np.diff(path, axis=0), axis=1))) / dt if len(path) > 1 else 0.0
    print(f"limits: max speed {_length(op.limits.max_speed, '/s')}, max accel "
          f"{_length(op.limits.max_accel, '/s^2')}; fastest tick {_length(fastest, '/s')}",
          file=info)  # fmt: skip
    if n:
        clear = float(np.min(np.linalg.norm(path[:, None, :] - where, axis=2)))
        print(f"{len(path)} ticks of {dt * 1e3:.3g} ms; smallest distance to an obstacle {_length(clear)}",
              file=info)  # fmt: skip
    if gif:
        nominal = model.nominal_for(p.start, p.goal, via=p.via)
        plot.animate_online(path, nominal, where, classes, filename=args.output, dt=dt)
        print(f"animation: {args.output}", file=info)
        return 0
    rot, rot_names = _orientation_columns(model, p, phase=np.array(phase) / (op.n_samples - 1))
    _write_csv(args.output, [np.arange(len(path)) * dt, path, *rot], ["t", *"xyz"[: p.dim], *rot_names])
    _written(args, f"path of {len(path)} points")
    return 0


# --------------------------------------------------------------------------------------------------
# parser and entry point


_DEMOS_HELP = (
    "task file: JSON (format lfd-demos) or .npz; or CSV demos, one per file with a header row (t, x, y[, z], "
    "qw, qx, qy, qz; other columns ignored): a folder (its *.csv sorted by name, with an optional "
    "obstacles.csv), a quoted glob like 'trials/*.csv', or CSV files"
)
_SPEED = f"{UNIT}/s"


def _group(*arguments) -> argparse.ArgumentParser:
    """Options shared by several commands, defined once: ``(flags, settings)`` pairs."""
    g = _Parser(add_help=False)
    for flags, kw in arguments:
        g.add_argument(*flags, **kw)
    return g


#: The option groups several commands share (argparse parents).
_QUIET = (["--quiet"], dict(action="store_true", help="no progress bar"))
_DEMOS = (["demos"], dict(metavar="DEMOS", nargs="+", help=_DEMOS_HELP))
_MODEL = (["model"], dict(metavar="MODEL", help="model file (from lfd fit)"))
_OBSTACLE = (["--obstacle"], dict(action="append", default=[], metavar="CLASS:X,Y",
                                  help="an obstacle of a learnt class (simulate: at t = 0; repeat for more)"))
_PLAN = (
    (["--start"], dict(metavar="X,Y", help="start point (default: the model's)")),
    (["--goal"], dict(metavar="X,Y", help="goal point (default: the model's)")),
    (["--via"], dict(action="append", default=[], metavar="T,X,Y",
                     help="a via-point: the path passes through X,Y[,Z] at normalised time T in (0, 1) "
                     "(repeat for more, in increasing T)")),
    (["--start-orientation"], dict(metavar="W,X,Y,Z", help="unit quaternion (pose model; default: its own)")),
    (["--goal-orientation"], dict(metavar="W,X,Y,Z", help="unit quaternion (pose model; default: its own)")),
    (["--duration"], dict(type=_duration_arg, metavar="D", help="seconds the motion takes (reproduce: the "
                          "CSV gets columns t, positions, velocities, accelerations; simulate: default 1)")),
    (["--max-speed"], dict(type=_limit_arg, metavar="V", help=f"the largest speed ({_SPEED}; default: the "
                           "demos' peak at D x 1.5; reproduce: with --duration)")),
    (["--max-accel"], dict(type=_limit_arg, metavar="A", help=f"the largest acceleration ({_SPEED}^2; "
                           "default: the demos' peak at D x 1.5; reproduce: with --duration)")),
)  # fmt: skip
_COMMANDS = {  # name: (function, one-line help, description, shared groups)
    "demo": (_cmd_demo, "run the whole pipeline on built-in data and print the results",
             "Fit a task model on a built-in scenario and print the results table.", [_QUIET]),
    "fit": (_cmd_fit, "fit a task model on a task file or CSV demos and save it",
            "Fit a task model (mimic, imitate, emulate) on demonstrations. The MPC settings of the task file "
            '(its "mpc": the walls d_bounds, horizon, lag) are used where the command line gives none; an '
            "option given on the command line wins.", [_DEMOS, _QUIET]),
    "reproduce": (_cmd_reproduce, "plan the task for a new start, goal and obstacles",
                  "Plan a path with a saved model and write it as CSV.", [_MODEL, *_PLAN, _OBSTACLE]),
    "plot": (_cmd_plot, "draw what a model learnt", "Draw a model's nominal path and reward.",
             [_MODEL, _OBSTACLE]),
    "simulate": (_cmd_simulate, "run the task online around moving obstacles (CSV or GIF)",
                 "Replan at every control tick around obstacles moving at constant velocity; write the path "
                 "as CSV (a pose model's with its orientations), or an animation with -o RUN.gif.",
                 [_MODEL, *_PLAN, _OBSTACLE]),
    "tune": (_cmd_tune, "choose settings by cross-validation over the demos",
             "Cross-validate a grid of TaskModel settings over the demos; save the best refitted.",
             [_DEMOS, _QUIET]),
}  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    """The ``lfd`` argument parser (its errors raise instead of exiting; see :func:`main`)."""
    p = _Parser(prog="lfd", description="Learning from demonstration (mimic, imitate, emulate).",
                epilog="'lfd COMMAND --help' describes a command; docs/cli.md has examples.")  # fmt: skip
    p.add_argument("--version", action="store_true", help="print lfd's version and exit")
    p.add_argument("--traceback", action="store_true", help="show the traceback of unexpected errors")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    c = {}
    for name, (func, help, description, groups) in _COMMANDS.items():
        c[name] = sub.add_parser(name, help=help, description=description, parents=[_group(*groups)])
        c[name].set_defaults(func=func)
    d, f, r, g, s, t = (c[n].add_argument for n in _COMMANDS)
    d("scenario", nargs="?", default="corridor", choices=experiments.SCENARIOS,
      help="corridor (da Vinci pick and place, default) or sweep (UR5 sweeping)")
    d("--figure", metavar="PATH", help="figure file (default lfd-demo-<scenario>.png)")
    d("--no-figure", action="store_true", help="do not write the figure")
    d("--seed", type=_SEED, default=0, help="seed of the scenario and the model (default 0)")
    d("--save-task", metavar="FILE", help="also write the training demos with their walls as a task file "
      "(JSON, or .npz) and print the lfd fit command line that fits the same model from it")
    f("-o", "--output", required=True, metavar="MODEL", help="model file to write (JSON)")
    f("--components", type=_components, default=5, metavar="K",
      help="GMM components, or 'auto' for the K in 1-10 with the lowest BIC (default 5)")
    f("--exclude-radius", type=float, default=0.0, metavar="R",
      help=f"leave demo points closer than R ({UNIT}) to their obstacles out of the GMM (default 0)")
    f("--soft-exclusion", action="store_true",
      help="down-weight points near obstacles by 1 - exp(-d^2/R^2) instead of leaving out those within R")
    f("--refine-rounds", type=_INT, default=2, help="rounds of the nominal's refinement: the demos minus the "
      "learnt detours, IOC again (default 2; 0: the paper's pipeline)")
    f("--samples", type=_INT, help="common length T (default: the first demo's)")
    f("--classes", type=_classes, metavar="A,B", help="obstacle classes to learn (default all)")
    f("--horizon", type=_INT, help="MPC horizon (default: the task file's, else 10)")
    f("--lag", type=float, help="MPC first-order lag (default: the task file's, else 0.5)")
    walls = c["fit"].add_mutually_exclusive_group()
    walls.add_argument("--walls", type=_length_arg, metavar="W", help=f"offset bounds +-W ({UNIT}) about the "
                       "nominal path (default: the task file's walls, else none)")
    walls.add_argument("--d-bounds", metavar="LO,HI",
                       help=f"offset bounds (d_min, d_max) ({UNIT}; default: the task file's, else none)")
    f("--u-max", type=float, help="command bound (default: the task file's, else unbounded)")
    f("--starts", type=_INT, default=1, help="IOC starts (default 1)")
    f("--max-iter", type=_INT, default=100, help="IOC iterations (default 100)")
    f("--seed", type=_SEED, default=0, help="seed (default 0)")
    f("--threads", type=_INT, help="threads (default: all cores)")
    f("--force", action="store_true", help="write the model even if its reward cannot hold the path near "
      "the nominal")
    r("-o", "--output", default="-", metavar="PATH.csv", help="CSV file (default: stdout)")
    r("--plot", metavar="PNG", help="also draw the path on the learnt reward")
    g("-o", "--output", metavar="PNG", help="figure file (default: MODEL with .png)")
    g("--demos", metavar="DEMOS", help="also draw these demonstrations (task file)")
    s("--velocity", action="append", default=[], metavar="VX,VY",
      help=f"velocity of the obstacle given in the same position ({_SPEED}; default 0)")
    s("--dt", type=_duration_arg, metavar="DT", help="control period, seconds (default: the model's samples)")
    s("-o", "--output", default="-", metavar="PATH.csv|RUN.gif", help="CSV file (default: stdout) or a GIF")
    t("--grid", required=True, metavar="GRID.json", help='settings grid: {"n_components": [2, 4], '
      '"dmp__formulation": ["hybrid", "invariant"]}, or {"grid": {...}, "model": {base settings, e.g. '
      '"max_iter": 30, "mpc__d_bounds": [-0.02, 0.02]}}')
    t("-o", "--output", required=True, metavar="MODEL", help="model file to write (JSON)")
    t("--cv", type=_cv_arg, default="loo", help="'loo' (default) or a number of folds K")
    t("--scoring", choices=("mse_r", "pr"), default="mse_r", help="score (default mse_r)")
    t("--backend", choices=("serial", "threads", "ray"), default="serial", help="default serial")
    t("--jobs", type=_INT, help="threads or Ray tasks at once (default: all)")
    t("--seed", type=_SEED, default=0, help="seed of the K-fold split (default 0)")
    return p  # fmt: skip


def _message(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        return f"{exc.filename}: {exc.strerror}"
    text = f"missing key {exc}" if isinstance(exc, KeyError) else str(exc)
    return text or type(exc).__name__


def _run_command(args) -> int:
    """Runs a command; every Python warning it raises prints as one ``lfd: warning:`` line."""
    with warnings.catch_warnings():
        warnings.simplefilter("always", LfdWarning)
        warnings.showwarning = lambda message, *rest, **kw: _warn(message)
        return int(args.func(args) or 0)


def _fail(kind: str, text, code: int) -> int:
    print(f"lfd: {kind}" + (f": {_one_line(text)}" if str(text) else ""), file=sys.stderr)
    return code


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the command line; returns the exit status (0 success, 1 error, 2 bad arguments, 130 Ctrl-C)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    show_traceback = "--traceback" in argv
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.version:
            print(f"lfd {__version__}")
        elif args.command is None:  # bare lfd: the commands, one line each
            parser.print_help()
        else:
            return _run_command(args)
        return 0
    except _UsageError as e:
        return _fail("error", e, EXIT_USAGE)
    except (_Interrupted, KeyboardInterrupt) as e:
        return _fail("interrupted", e, EXIT_INTERRUPTED)
    except BrokenPipeError:
        return EXIT_ERROR
    except Exception as e:  # every error is one line; --traceback shows the details
        if show_traceback:
            raise
        if isinstance(e, (OSError, ValueError, TypeError, ImportError, LfdError)):
            return _fail("error", _message(e), EXIT_ERROR)
        return _fail("error", f"unexpected {type(e).__name__}: {_message(e)} (rerun with --traceback for "
                     "details)", EXIT_ERROR)  # fmt: skip
    except BaseException as e:  # a Rust panic (pyo3's PanicException is a BaseException)
        if show_traceback or isinstance(e, (SystemExit, GeneratorExit)):
            raise
        return _fail("error", f"internal error ({type(e).__name__}: {_message(e)}); please report it (rerun "
                     "with --traceback for details)", EXIT_ERROR)  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
