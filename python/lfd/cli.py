"""The ``lfd`` command line.

Commands
--------
``lfd demo [corridor|sweep]``
    The whole pipeline on built-in scenario data (:mod:`lfd.paper.scenarios`): fits a task model on the
    training demos, prints the results table (training and test ``MSE_R``, ``MSE_av``, ``Pr``, the
    learnt theta against the truth, the fit time, and the tiers side by side on the test
    environments) and writes a figure (``--figure PATH``, default ``lfd-demo-<scenario>.png``).
``lfd demo ... --save-task FILE``
    Also write the scenario's training demos with their walls as a task file, and print the
    ``lfd fit`` command line that fits the same model from it.
``lfd fit DEMOS -o MODEL``
    Fit a task model on a task file (JSON or ``.npz``), a folder of CSV demos, a glob or CSV files
    (see :mod:`lfd.io`) and save it (JSON). The task file's MPC settings (its walls) are used where
    the command line gives none.
``lfd reproduce MODEL --start X,Y --goal X,Y --obstacle CLASS:X,Y ... -o CSV [--duration D] [--plot PNG]``
    Plan the task for a new start, goal and obstacles (``--via T,X,Y[,Z]``, repeatable: through the
    point at normalised time ``T`` in (0, 1), the times increasing; also for ``lfd simulate``);
    write the path as CSV (with ``--duration`` a time column, velocities and accelerations too, the
    timing stretched when needed to meet ``--max-speed`` / ``--max-accel``, default the demos' peaks
    at that duration times 1.5). A model fitted on demos with orientations (full pose, docs/pose.md)
    adds the columns ``qw,qx,qy,qz`` (unit quaternions, sign-continuous,
    in step with the points; with ``--duration`` after the accelerations, followed by the angular
    velocities ``wx,wy,wz``), carried to ``--start-orientation`` / ``--goal-orientation W,X,Y,Z``
    when given. Warnings (a start or goal far outside the
    demos, a path that misses its goal) print as ``lfd: warning: ...`` on stderr.
``lfd plot MODEL [-o PNG]``
    Draw what a model learnt: its nominal path and its reward around example obstacles.
``lfd tune DEMOS --grid GRID.json [--cv loo|K] [--backend serial|threads|ray] -o MODEL``
    Cross-validate every candidate of a settings grid over the demos (:mod:`lfd.model_selection`),
    print the candidates' table and the best, and save the best refitted on all demos.

Warnings (:class:`LfdWarning`: a start or goal far outside the demos, a path that misses its
goal) print as one line ``lfd: warning: ...`` on stderr. Long fits show a progress bar on stderr
(a few lines only when stderr is not a terminal); Ctrl-C stops a fit cleanly (exit status 130).
Every error (missing file, bad JSON, wrong shapes, unknown class, bad arguments) prints one line
``lfd: error: ...`` on stderr and exits with status 1 (2 for bad arguments), without a traceback.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import shlex
import sys
import time
from typing import Optional, Sequence

import numpy as np

from . import io, plot
from ._core import __version__
from .demo import Obstacle
from .errors import LfdError, LfdWarning
from .mpc import MPC
from .paper import experiments
from .paper.experiments import _legend_below, fit_summary, summary_figure, theta_lines, theta_table
from .task import TaskModel

__all__ = ["main", "build_parser"]

EXIT_ERROR = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130

_POINT_OPTIONS = (
    "--start", "--goal", "--obstacle", "--velocity", "--start-orientation", "--goal-orientation",
    "--d-bounds", "--via",
)  # fmt: skip
_NEGATIVE = re.compile(r"^-[0-9.]")


class _UsageError(Exception):
    """A bad command line (argparse's errors, raised instead of printing usage and exiting)."""


class _Parser(argparse.ArgumentParser):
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
        self.label, self.unit, self.value = label, unit, value
        self.total = total
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.width = width
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.iteration = 0
        self.loss = float("nan")
        self.t0 = time.perf_counter()
        self._drawn = False
        self._printed = 0  # the last iteration written without a terminal
        self._text = ""

    def _milestone(self, it: int) -> bool:
        if it <= 1:
            return True
        if self.total:
            quarter = max(1, -(-self.total // 4))
            return it % quarter == 0 or it == self.total
        return it >= 10 and str(it).rstrip("0") == "1"

    def __call__(self, iteration, loss):
        self.iteration = int(iteration)
        self.loss = float(loss)
        if not self.enabled:
            return None
        elapsed = time.perf_counter() - self.t0
        if self.total:
            done = min(self.iteration, self.total)
            filled = int(round(self.width * done / self.total))
            bar = "[" + "#" * filled + "." * (self.width - filled) + "] "
            count = f"{self.unit} {self.iteration}/{self.total}"
        else:
            bar, count = "", f"{self.unit} {self.iteration}"
        text = f"{self.label} {bar}{count}  {self.value} {self.loss:.6g}  {elapsed:.1f} s"
        self._text = text
        if self.tty:
            self.stream.write("\r" + text + "\033[K")
        elif self._milestone(self.iteration):
            self.stream.write(text + "\n")
            self._printed = self.iteration
        else:
            return None
        self.stream.flush()
        self._drawn = True
        return None

    def close(self):
        if self.enabled and self.tty and self._drawn:
            self.stream.write("\n")
            self.stream.flush()
        elif self.enabled and not self.tty and self._text and self._printed != self.iteration:
            self.stream.write(self._text + "\n")
            self.stream.flush()
            self._printed = self.iteration
        self._drawn = False


# --------------------------------------------------------------------------------------------------
# argument values


def _int_arg(lo: int = -(2**63), hi: int = 2**63 - 1):
    """An argparse ``type``: an integer literal in the 64-bit range ``[lo, hi]``.

    Out of it (or not an integer) is a usage error (exit 2); the range of each setting (e.g.
    ``--components`` >= 1) is checked by the library (exit 1, naming the setting).
    """

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be between {lo} and {hi}, got {v}")
        return v

    parse.__name__ = "int"
    return parse


_INT = _int_arg()
_SEED = _int_arg(0, 2**64 - 1)


def _point(text: str, what: str, dim: Optional[int] = None) -> np.ndarray:
    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = np.array([float(p) for p in parts], dtype=float)
    except ValueError:
        raise ValueError(f"{what}: expected comma-separated numbers like 0.1,0.2, got {text!r}") from None
    if values.size not in (2, 3):
        raise ValueError(f"{what}: expected 2 or 3 coordinates, got {values.size} in {text!r}")
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{what}: coordinates must be finite, got {text!r}")
    if dim is not None and values.size != dim:
        raise ValueError(f"{what}: the model is {dim}-D, got {values.size} coordinates in {text!r}")
    return values


def _quaternion(text: str, what: str) -> np.ndarray:
    """``W,X,Y,Z``: four finite numbers (the unit norm is checked by the core)."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = np.array([float(p) for p in parts], dtype=float)
    except ValueError:
        raise ValueError(f"{what}: expected a quaternion W,X,Y,Z like 1,0,0,0, got {text!r}") from None
    if values.size != 4 or not np.all(np.isfinite(values)):
        raise ValueError(f"{what}: expected 4 finite numbers W,X,Y,Z, got {text!r}")
    return values


def _obstacles(texts: Sequence[str], dim: Optional[int] = None) -> list:
    out = []
    for text in texts or ():
        cls, sep, coords = str(text).rpartition(":")
        if not sep or not cls:
            raise ValueError(f"--obstacle: expected CLASS:X,Y (e.g. marker:0.1,0.02), got {text!r}")
        out.append(Obstacle(_point(coords, f"--obstacle {text!r}", dim), cls))
    return out


def _via(texts: Sequence[str], dim: Optional[int] = None) -> Optional[list]:
    """``--via T,X,Y[,Z]`` (repeatable) as ``[(t, point), ...]`` for ``reproduce(via=...)``; None
    without any. ``t`` is the normalised time, strictly inside (0, 1) and increasing."""
    out = []
    for text in texts or ():
        parts = [p.strip() for p in str(text).split(",")]
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise ValueError(f"--via: expected T,X,Y[,Z] (e.g. 0.5,0.1,0.02), got {text!r}") from None
        if len(values) not in (3, 4):
            raise ValueError(f"--via: expected T,X,Y[,Z] (a time and 2 or 3 coordinates), got {text!r}")
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"--via: values must be finite, got {text!r}")
        t, point = values[0], np.array(values[1:], dtype=float)
        if not 0.0 < t < 1.0:
            raise ValueError(f"--via: the time T must be strictly between 0 and 1, got {t:g} in {text!r}")
        if dim is not None and point.size != dim:
            raise ValueError(f"--via: the model is {dim}-D, got {point.size} coordinates in {text!r}")
        if out and t <= out[-1][0]:
            raise ValueError(f"--via: the times must increase in the order given, got {t:g} after "
                             f"{out[-1][0]:g} in {text!r}")  # fmt: skip
        out.append((t, point))
    return out or None


def _names(text: Optional[str]) -> Optional[list]:
    if text is None:
        return None
    names = [c.strip() for c in text.split(",") if c.strip()]
    if not names:
        raise ValueError(f"--classes: expected comma-separated class names, got {text!r}")
    return names


def _bounds(text: Optional[str]):
    if text is None:
        return None
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--d-bounds: expected D_MIN,D_MAX (e.g. -0.02,0.02), got {text!r}") from None
    return (lo, hi)


def _load_model(path: str):
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no such model file")
    if os.path.isdir(path):
        raise IsADirectoryError(f"{path}: is a directory, not a model file")
    return TaskModel.load(path)


def _plt():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    return plt


def _need_plt(what: str):
    plt = _plt()
    if plt is None:
        raise ImportError(f"{what} needs matplotlib: pip install 'lfd[plot]'")
    return plt


def _save(fig, path: str) -> None:
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise FileNotFoundError(f"{path}: the folder {directory} does not exist")
    fig.savefig(path, dpi=100, bbox_inches="tight")


# --------------------------------------------------------------------------------------------------
# commands


def lfd_version() -> str:
    return f"lfd {__version__}"


def _cmd_demo(args: argparse.Namespace) -> int:
    t_start = time.perf_counter()
    figure = None if args.no_figure else (args.figure or f"lfd-demo-{args.scenario}.png")
    if figure is not None:
        folder = os.path.dirname(os.path.abspath(figure))
        if not os.path.isdir(folder):  # before the fit, not after it
            raise FileNotFoundError(f"{figure}: the folder {folder} does not exist")
    if args.save_task is not None:  # before the fit, not after it
        folder = os.path.dirname(os.path.abspath(args.save_task))
        if not os.path.isdir(folder):
            raise FileNotFoundError(f"{args.save_task}: the folder {folder} does not exist")
        if os.path.isdir(args.save_task):
            raise IsADirectoryError(f"{args.save_task}: is a folder, not a task file to write")
    progress = _Progress(None, enabled=not args.quiet)
    try:
        exp = experiments.run(args.scenario, seed=args.seed, coupling=False, callback=progress)
    finally:
        progress.close()
    print(f"lfd demo ({lfd_version()}): the whole pipeline on the built-in {args.scenario} scenario")
    print(experiments.format_results(exp))
    print()
    print(experiments.format_baselines(exp))
    print(f"(the movement_primitives coupling baseline: python -m lfd.paper.experiments {args.scenario})")
    if figure is not None:
        path = figure
        plt = _plt()
        if plt is None:
            print("note: matplotlib is not installed, no figure written (pip install 'lfd[plot]')")
        else:
            fig = demo_figure(exp)
            _save(fig, path)
            plt.close(fig)
            print(f"figure: {path}")
    if args.save_task is not None:
        sc = exp.scenario
        io.save_demos(args.save_task, sc.train, mpc=sc.mpc)
        walls = "" if sc.mpc.d_bounds is None else ", the walls"
        command = ["lfd", "fit", args.save_task, "-o", "model.json", *experiments.fit_options(sc, args.seed)]
        print(f"task file: {args.save_task} ({len(sc.train)} training demos and their MPC settings{walls})")
        print(f"the same model from it: {shlex.join(command)}")
    print(f"total time: {time.perf_counter() - t_start:.1f} s")
    return 0


def demo_figure(exp):
    """The demo's figure: the paper's Fig. 4a, 4b, 5 and 7c-d for one experiment, in one image."""
    _need_plt("the demo figure")
    return summary_figure(exp)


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


def _fit_mpc(args: argparse.Namespace, task: io.Task) -> tuple:
    """The MPC of ``lfd fit``: the task file's settings, those given on the command line replacing them."""
    given = {}
    if args.horizon is not None:
        given["--horizon"] = ("horizon", args.horizon)
    if args.lag is not None:
        given["--lag"] = ("lag", args.lag)
    if args.u_max is not None:
        given["--u-max"] = ("u_max", args.u_max)
    if args.walls is not None and args.d_bounds is not None:
        raise _UsageError("give --walls or --d-bounds, not both (see 'lfd fit --help')")
    if args.walls is not None:
        if not args.walls > 0:
            raise ValueError(f"--walls: must be a positive distance, got {args.walls}")
        given["--walls"] = ("d_bounds", (-args.walls, args.walls))
    elif args.d_bounds is not None:
        given["--d-bounds"] = ("d_bounds", _bounds(args.d_bounds))
    mpc = MPC() if task.mpc is None else task.mpc
    mpc.set_params(**dict(given.values()))
    d = mpc.to_dict()  # checks the settings
    text = f"mpc: horizon {d['horizon']}, lag {d['lag']:g}"
    if d["d_bounds"] is not None:
        lo, hi = (f"{v[0]:g}" if len(v) == 1 else "[" + ", ".join(map("{:g}".format, v)) + "]"
                  for v in d["d_bounds"])  # fmt: skip
        text += f", walls (offset bounds) {lo} to {hi}"
    if d["u_max"] is not None:
        text += f", u_max {d['u_max']:g}"
    if task.mpc is not None:
        text += " (the task file's" + (f"; the command line's {', '.join(given)}" if given else "") + ")"
    return mpc, text


def _cmd_fit(args: argparse.Namespace) -> int:
    task = _read_task(args.demos)
    demos = task.demos
    mpc, mpc_text = _fit_mpc(args, task)
    model = TaskModel(
        n_components=args.components,
        exclude_radius=args.exclude_radius,
        soft_exclusion=args.soft_exclusion,
        refine_rounds=args.refine_rounds,
        n_samples=args.samples,
        mpc=mpc,
        classes=_names(args.classes),
        n_starts=args.starts,
        max_iter=args.max_iter,
        seed=args.seed,
        n_threads=args.threads,
    )
    out_dir = os.path.dirname(os.path.abspath(args.output))
    if not os.path.isdir(out_dir):
        raise FileNotFoundError(f"{args.output}: the folder {out_dir} does not exist")
    n_obs = sum(len(d.obstacles) for d in demos)
    print(f"fitting {len(demos)} demos ({n_obs} obstacles) from {_source(args.demos, task)}")
    print(mpc_text)
    progress = _Progress(args.max_iter, enabled=not args.quiet)
    t0 = time.perf_counter()
    try:
        model.fit(demos, callback=progress)
    except KeyboardInterrupt:
        progress.close()
        raise _Interrupted(
            f"the fit was stopped at IOC iteration {progress.iteration} (loss {progress.loss:.6g}); "
            f"no model written"
        ) from None
    progress.close()
    seconds = time.perf_counter() - t0
    if model.hold_failure_ is not None and not args.force:
        raise ValueError(f"{model.hold_failure_}; no model written (--force writes it all the same)")
    model.save(args.output)
    rep = getattr(model, "report_", None) or {}
    if model.n_components == "auto":
        print(f"components: {model.n_components_} (auto: the lowest BIC of K = 1 to 10)")
    if model.classes_:
        print(f"classes: {', '.join(model.classes_)}")
    else:
        print("classes: (none: the demos show no obstacle, so there is no obstacle response to learn; "
              "Q is not determined and plans follow the nominal path)")
    if model.has_pose_:
        print("orientations: learnt (full pose: lfd reproduce writes qw,qx,qy,qz)")
    for line in theta_lines(theta_table(model)):
        print(line)
    loss = f", loss {float(rep['loss']):.6g}" if "loss" in rep else ""
    print(f"fit time {seconds:.2f} s ({fit_summary(rep)}{loss})")
    if rep.get("status") == "trial_point_failed":
        print(f"warning: the IOC stopped early ({rep.get('termination')}); the learnt reward may not be "
              "optimal (more demos or other --starts/--max-iter may help)", file=sys.stderr)
    print(f"model written to {args.output}")
    return 0


def _tune_grid(path: str):
    """The grid file: ``{"grid": {...} or [...], "model": {...}}``, or the grid alone."""
    from . import io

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


def _cv_arg(text: str):
    if str(text).strip().lower() == "loo":
        return "loo"
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'loo' or a number of folds, got {text!r}") from None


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
    out_dir = os.path.dirname(os.path.abspath(args.output))
    if not os.path.isdir(out_dir):
        raise FileNotFoundError(f"{args.output}: the folder {out_dir} does not exist")
    n_folds = len(demos) if args.cv == "loo" else args.cv
    print(f"tuning on {len(demos)} demos from {_source(args.demos, task)}: {len(candidates)} candidates x "
          f"{n_folds} folds ({args.backend})")  # fmt: skip
    progress = _Progress(len(candidates) * n_folds, enabled=not args.quiet, label="tune", unit="fit",
                         value="fits/s")  # fmt: skip
    t0 = time.perf_counter()
    try:
        search = model_selection.grid_search(
            model, grid, demos, cv=args.cv, scoring=args.scoring, backend=args.backend, n_jobs=args.jobs,
            seed=args.seed, callback=lambda done, total: progress(done, done / (time.perf_counter() - t0)),
        )
    except KeyboardInterrupt:
        progress.close()
        stopped = f"the search was stopped after {progress.iteration} fits; no model written"
        raise _Interrupted(stopped) from None
    if progress.iteration < progress.total:  # a Ray search (or a failed fit) reports at the end
        progress(progress.total, progress.total / (time.perf_counter() - t0))
    progress.close()
    seconds = time.perf_counter() - t0
    print(model_selection.format_results(search, unit="units"))
    r, i = search.cv_results_, search.best_index_
    pr = r["mean_test_pr"][i]
    pr_text = "Pr undefined: no obstacles" if math.isnan(pr) else f"Pr {pr:.1f} %"
    print(f"best: {search.best_params_} (mean score {search.best_score_:.6g}, "
          f"MSE_R {-r['mean_test_neg_mse_r'][i]:.4g} units^2, {pr_text})")  # fmt: skip
    search.best_estimator_.save(args.output)
    print(f"search time {seconds:.1f} s; best model (refitted on all demos) written to {args.output}")
    return 0


class _Interrupted(Exception):
    """Ctrl-C during a long computation (exit status 130)."""


def _write_csv(path: str, points: np.ndarray, header: Optional[str] = None) -> None:
    header = ",".join("xyz"[: points.shape[1]]) if header is None else header
    if path == "-":
        np.savetxt(sys.stdout, points, delimiter=",", header=header, comments="", fmt="%.17g")
        return
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise FileNotFoundError(f"{path}: the folder {directory} does not exist")
    np.savetxt(path, points, delimiter=",", header=header, comments="", fmt="%.17g")


def _components(text: str):
    if str(text).strip().lower() == "auto":
        return "auto"
    try:
        k = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of components or 'auto', got {text!r}") from None
    return k


def _positive_arg(name: str, what: str, unit: str):
    """The parser of a positive finite number (``what``, e.g. "a duration in seconds") for ``name``."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not (np.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"must be a positive {unit}, got {text!r}")
        return v

    parse.__name__ = name
    return parse


#: Durations (``--duration``, ``--dt``) and limits (``--max-speed``, ``--max-accel``).
_duration_arg = _positive_arg("duration", "a duration in seconds", "number of seconds")


def _limit_arg(option: str):
    """The parser of a speed or acceleration limit (finite, > 0) for ``option``."""
    return _positive_arg(option, "a number", "finite number")


def _views(dim: int) -> list:
    """The 2-D views drawn of a task: (x, y), and (x, z) too in 3-D."""
    return [(0, 1)] if dim == 2 else [(0, 1), (0, 2)]


def _cmd_reproduce(args: argparse.Namespace) -> int:
    model = _load_model(args.model)
    dim = int(np.asarray(model.nominal_).shape[1])
    start = None if args.start is None else _point(args.start, "--start", dim)
    goal = None if args.goal is None else _point(args.goal, "--goal", dim)
    obstacles = _obstacles(args.obstacle, dim)
    via = _via(args.via, dim)
    so, go = (None if text is None else _quaternion(text, what)
              for text, what in ((args.start_orientation, "--start-orientation"),
                                 (args.goal_orientation, "--goal-orientation")))  # fmt: skip
    if (so is not None or go is not None) and not model.has_pose_:
        raise ValueError(
            f"{'--start-orientation' if so is not None else '--goal-orientation'}: the model was fitted on "
            "demos without orientations"
        )
    if args.plot is not None:
        plt = _need_plt("--plot")
    if args.duration is None and (args.max_speed is not None or args.max_accel is not None):
        raise ValueError(f"{'--max-speed' if args.max_speed is not None else '--max-accel'} needs --duration")
    result = model.reproduce(start=start, goal=goal, obstacles=obstacles, duration=args.duration,
                             max_speed=args.max_speed, max_accel=args.max_accel, via=via)  # fmt: skip
    names = list("xyz"[:dim])
    if args.duration is None:
        path = np.asarray(result, dtype=float)
        columns = [path]
        header = names
    else:
        path = np.asarray(result.x, dtype=float)
        columns = [result.t, result.x, result.xd, result.xdd]
        header = ["t", *names, *(c + "d" for c in names), *(c + "dd" for c in names)]
    if model.has_pose_:  # full pose: the orientations in step with the points (one per planned point)
        header += ["qw", "qx", "qy", "qz"]
        if args.duration is None:
            columns.append(model.reproduce_orientations(so, go))
        else:
            rot = model.reproduce_orientations(so, go, duration=float(result.t[-1]))
            columns += [rot.q, rot.omega]
            header += ["wx", "wy", "wz"]
    _write_csv(args.output, np.column_stack(columns), ",".join(header))
    info = sys.stderr if args.output == "-" else sys.stdout
    if args.output != "-":
        what = f"path of {path.shape[0]} points"
        if args.duration is not None:
            what = f"trajectory of {path.shape[0]} points over {float(result.t[-1]):g} s"
        print(f"{what} written to {args.output}", file=info)
    if args.plot is not None:
        s = model.start_ if start is None else start
        g = model.goal_ if goal is None else goal
        views = _views(dim)
        nominal = np.asarray(model.nominal_for(s, g, via=via), dtype=float)
        # each panel about as tall as the view's aspect needs, plus room for the legend
        span = [np.ptp(nominal[:, list(v)], axis=0) + 0.06 for v in views]
        heights = [float(np.clip(8.0 * e[1] / max(e[0], 1e-12), 2.0, 7.0)) + 1.8 for e in span]
        fig, axes = plt.subplots(len(views), 1, figsize=(9, sum(heights)), squeeze=False,
                                 gridspec_kw={"height_ratios": heights})
        for ax, view in zip(axes[:, 0], views):
            plot.reward_map(model.reward_, nominal, obstacles, path=path, ax=ax, axes=view, start=s, goal=g)
            _legend_below(ax)
            suffix = "" if dim == 2 else f" ({_view_name(view)})"
            ax.set_title("reproduced path on the learnt reward" + suffix)
        fig.tight_layout()
        _save(fig, args.plot)
        plt.close(fig)
        print(f"figure: {args.plot}", file=info)
    return 0


def _view_name(view) -> str:
    return "xyz"[view[0]] + "-" + "xyz"[view[1]] + " view"


def _example_obstacles(model) -> list:
    """One obstacle of each learnt class beside the nominal path (for ``lfd plot``)."""
    nominal = np.asarray(model.nominal_, dtype=float)
    classes = list(model.classes_)
    if not classes:
        return []
    extent = float(np.max(np.ptp(nominal, axis=0)))
    out = []
    for i, c in enumerate(classes):
        k = int(round((i + 1) / (len(classes) + 1) * (nominal.shape[0] - 1)))
        k = min(max(k, 1), nominal.shape[0] - 2)
        tangent = nominal[k + 1] - nominal[k - 1]
        tangent = tangent / max(np.linalg.norm(tangent), 1e-300)
        if nominal.shape[1] == 2:
            normal = np.array([-tangent[1], tangent[0]])
        else:
            axis = np.eye(3)[int(np.argmin(np.abs(tangent)))]
            normal = axis - tangent * float(axis @ tangent)
            normal /= np.linalg.norm(normal)
        side = 1.0 if i % 2 == 0 else -1.0
        out.append(Obstacle(nominal[k] + side * 0.02 * extent * normal, c))
    return out


def _cmd_plot(args: argparse.Namespace) -> int:
    model = _load_model(args.model)
    dim = int(np.asarray(model.nominal_).shape[1])
    plt = _need_plt("lfd plot")
    demos = io.load_demos(args.demos) if args.demos else []
    obstacles = _obstacles(args.obstacle, dim) if args.obstacle else _example_obstacles(model)
    path = np.asarray(model.reproduce(obstacles=obstacles), dtype=float)
    nominal = np.asarray(model.nominal_, dtype=float)
    views = _views(dim)
    extent = np.ptp(nominal[:, :2], axis=0)
    narrow = max(extent) > 5.0 * max(min(extent), 1e-12)
    if dim == 3:  # one column per view (x-y, x-z), one row per panel
        fig, grid = plt.subplots(3, 2, figsize=(17, 11.5 if narrow else 16))
        rows = [list(grid[:, c]) for c in range(2)]
    elif narrow:  # long and narrow: the panels one above the other
        fig, grid = plt.subplots(3, 1, figsize=(10, 10))
        rows = [list(grid)]
    else:
        fig, grid = plt.subplots(1, 3, figsize=(20, 6.2))
        rows = [list(grid)]
    cov = getattr(model, "nominal_cov_", None)
    where = "given" if args.obstacle else "example"
    names = ", ".join(o.cls for o in obstacles) or "none"
    for row, view in zip(rows, views):
        v = list(view)
        suffix = "" if dim == 2 else f" ({_view_name(view)})"
        ax = row[0]
        if demos:
            plot.demos_and_nominal(demos, [], nominal, ax=ax, axes=view)
        else:
            ax.plot(*(nominal[:, v] * 100).T, "-", color="black", lw=3, label="GMR nominal")
            ax.set_aspect("equal")
            ax.set_xlabel(f"{'xyz'[v[0]]} [cm]")
            ax.set_ylabel(f"{'xyz'[v[1]]} [cm]")
        if cov is not None:
            # the GMR spread across the path in this view: +-2 sigma along the in-view normal
            pn = nominal[:, v]
            cv = np.asarray(cov, dtype=float)[:, v][:, :, v]
            tangent = np.gradient(pn, axis=0)
            tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-300)
            normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
            sd = np.sqrt(np.maximum(np.einsum("ti,tij,tj->t", normal, cv, normal), 0.0))
            band = np.vstack([pn + 2 * sd[:, None] * normal, (pn - 2 * sd[:, None] * normal)[::-1]])
            ax.fill(*(band * 100).T, color="grey", alpha=0.35, lw=0, label="GMR ±2σ across the path")
        _legend_below(ax)
        ax.set_title("nominal path (mimic)" + suffix)
        plot.reward_map(model.reward_, nominal, obstacles, path=path, ax=row[1], axes=view,
                        start=model.start_, goal=model.goal_)
        _legend_below(row[1])
        row[1].set_title(f"learnt reward, {where} obstacles: {names}" + suffix)
        plot.reward_map(model.reward_, nominal, obstacles, path=path, ax=row[2], axes=view, show="obstacles")
        _legend_below(row[2])
        row[2].set_title("its obstacle terms alone" + suffix)
    fig.tight_layout()
    out = args.output or (os.path.splitext(args.model)[0] + ".png")
    _save(fig, out)
    plt.close(fig)
    print(f"figure: {out}")
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    model = _load_model(args.model)
    dim = int(np.asarray(model.nominal_).shape[1])
    start = None if args.start is None else _point(args.start, "--start", dim)
    goal = None if args.goal is None else _point(args.goal, "--goal", dim)
    obstacles = _obstacles(args.obstacle, dim)
    via = _via(args.via, dim)
    if len(args.velocity) > len(obstacles):
        raise ValueError(f"--velocity: {len(args.velocity)} velocities for {len(obstacles)} obstacles")
    vel = np.zeros((len(obstacles), dim))
    for j, text in enumerate(args.velocity):
        vel[j] = _point(text, f"--velocity {text!r}", dim)
    gif = args.output.lower().endswith(".gif")
    if gif:
        _need_plt("lfd simulate -o GIF")
    duration = 1.0 if args.duration is None else args.duration
    op = model.online(start, goal, duration=duration, dt=args.dt, max_obstacles=max(len(obstacles), 1),
                      max_speed=args.max_speed, max_accel=args.max_accel, via=via)  # fmt: skip
    dt = duration / (op.n_samples - 1)
    p0 = np.array([o.position for o in obstacles], dtype=float).reshape(len(obstacles), dim)
    classes = [o.cls for o in obstacles]
    path, where = [op.position], [p0.copy()]
    while not op.done:
        now = np.ascontiguousarray(p0 + vel * (op.ticks * dt))
        path.append(op.step(now, vel, classes=classes))
        where.append(p0 + vel * (op.ticks * dt))
    path, where = np.array(path), np.array(where)
    info = sys.stderr if args.output == "-" else sys.stdout
    fastest = float(np.max(np.linalg.norm(np.diff(path, axis=0), axis=1))) / dt if len(path) > 1 else 0.0
    print(f"limits: max speed {op.limits.max_speed:.4g}/s, max accel {op.limits.max_accel:.4g}/s^2; "
          f"fastest tick {fastest:.4g}/s", file=info)  # fmt: skip
    if len(obstacles):
        clear = float(np.min(np.linalg.norm(path[:, None, :] - where, axis=2)))
        print(f"{path.shape[0]} ticks of {dt * 1e3:.3g} ms; smallest distance to an obstacle {clear:.4g}",
              file=info)  # fmt: skip
    if gif:
        from . import plot

        nominal = model.nominal_for(start, goal, via=via)
        plot.animate_online(path, nominal, where, classes, filename=args.output, dt=dt)
        print(f"animation: {args.output}", file=info)
    else:
        names = "xyz"[:dim]
        t = np.arange(path.shape[0]) * dt
        _write_csv(args.output, np.column_stack([t, path]), ",".join(["t", *names]))
        if args.output != "-":
            print(f"path of {path.shape[0]} points written to {args.output}", file=info)
    return 0


# --------------------------------------------------------------------------------------------------
# parser and entry point


_DEMOS_HELP = (
    "task file: JSON (format lfd-demos) or .npz; or CSV demos, one per file with a header row (t, x, y[, z], "
    "qw, qx, qy, qz; other columns ignored): a folder (its *.csv sorted by name, with an optional "
    "obstacles.csv), a quoted glob like 'trials/*.csv', or CSV files"
)


def build_parser() -> argparse.ArgumentParser:
    """The ``lfd`` argument parser (its errors raise instead of exiting; see :func:`main`)."""
    p = _Parser(prog="lfd", description="Learning from demonstration (mimic, imitate, emulate).")
    p.add_argument("--version", action="store_true", help="print lfd's version and exit")
    p.add_argument("--traceback", action="store_true", help="show the traceback of unexpected errors")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    d = sub.add_parser(
        "demo",
        help="run the whole pipeline on built-in data and print the results",
        description="Fit a task model on a built-in scenario and print the results table.",
    )
    d.add_argument(
        "scenario",
        nargs="?",
        default="corridor",
        choices=("corridor", "sweep"),
        help="corridor (da Vinci pick and place, default) or sweep (UR5 sweeping)",
    )
    d.add_argument("--figure", metavar="PATH", help="figure file (default lfd-demo-<scenario>.png)")
    d.add_argument("--no-figure", action="store_true", help="do not write the figure")
    d.add_argument("--seed", type=_SEED, default=0, help="seed of the scenario and the model (default 0)")
    d.add_argument("--save-task", metavar="FILE", default=None,
                   help="also write the training demos with their walls as a task file (JSON, or .npz) and "
                   "print the lfd fit command line that fits the same model from it")  # fmt: skip
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.set_defaults(func=_cmd_demo)

    f = sub.add_parser(
        "fit",
        help="fit a task model on a task file or CSV demos and save it",
        description="Fit a task model (mimic, imitate, emulate) on demonstrations. The MPC settings of "
        'the task file (its "mpc": the walls d_bounds, horizon, lag) are used where the command line '
        "gives none; an option given on the command line wins.",
    )
    f.add_argument("demos", metavar="DEMOS", nargs="+", help=_DEMOS_HELP)
    f.add_argument("-o", "--output", required=True, metavar="MODEL", help="model file to write (JSON)")
    f.add_argument(
        "--components",
        type=_components,
        default=5,
        metavar="K",
        help="GMM components, or 'auto' for the K in 1-10 with the lowest BIC (default 5)",
    )
    f.add_argument(
        "--exclude-radius",
        type=float,
        default=0.0,
        help="leave demo points closer than this to their obstacles out of the GMM (default 0)",
    )
    f.add_argument(
        "--soft-exclusion",
        action="store_true",
        help="down-weight points near obstacles by 1 - exp(-d^2/R^2) instead of leaving out those within R",
    )
    f.add_argument(
        "--refine-rounds",
        type=_INT,
        default=2,
        help="rounds of the nominal's refinement: the demos minus the learnt detours, IOC again (default 2; "
        "0: the paper's pipeline)",
    )
    f.add_argument("--samples", type=_INT, default=None, help="common length T (default: the first demo's)")
    f.add_argument("--classes", default=None, help="obstacle classes to learn, comma-separated (default all)")
    f.add_argument("--horizon", type=_INT, default=None,
                   help="MPC horizon (default: the task file's, else 10)")  # fmt: skip
    f.add_argument("--lag", type=float, default=None,
                   help="MPC first-order lag (default: the task file's, else 0.5)")  # fmt: skip
    f.add_argument("--walls", type=float, default=None,
                   help="offset bounds +-W about the nominal path (default: the task file's walls, else "
                   "none; given here, they replace the task file's)")  # fmt: skip
    f.add_argument("--d-bounds", default=None, metavar="LO,HI",
                   help="offset bounds (d_min, d_max) (default: the task file's, else none)")  # fmt: skip
    f.add_argument("--u-max", type=float, default=None,
                   help="command bound (default: the task file's, else unbounded)")  # fmt: skip
    f.add_argument("--starts", type=_INT, default=1, help="IOC starts (default 1)")
    f.add_argument("--max-iter", type=_INT, default=100, help="IOC iterations (default 100)")
    f.add_argument("--seed", type=_SEED, default=0, help="seed (default 0)")
    f.add_argument("--threads", type=_INT, default=None, help="threads (default: all cores)")
    f.add_argument("--quiet", action="store_true", help="no progress bar")
    f.add_argument("--force", action="store_true",
                   help="write the model even if its reward cannot hold the path near the nominal")
    f.set_defaults(func=_cmd_fit)

    r = sub.add_parser(
        "reproduce",
        help="plan the task for a new start, goal and obstacles",
        description="Plan a path with a saved model and write it as CSV.",
    )
    r.add_argument("model", metavar="MODEL", help="model file (from lfd fit)")
    r.add_argument("--start", metavar="X,Y", help="start point (default: the model's)")
    r.add_argument("--goal", metavar="X,Y", help="goal point (default: the model's)")
    r.add_argument(
        "--obstacle",
        action="append",
        default=[],
        metavar="CLASS:X,Y",
        help="an obstacle of a learnt class (repeat for more)",
    )
    r.add_argument("--via", action="append", default=[], metavar="T,X,Y",
                     help="a via-point: the path passes through X,Y[,Z] at normalised time T in (0, 1) "
                     "(repeat for more, in increasing T)")
    r.add_argument("-o", "--output", default="-", metavar="PATH.csv", help="CSV file (default: stdout)")
    r.add_argument(
        "--duration",
        type=_duration_arg,
        default=None,
        metavar="D",
        help="seconds the motion takes: the CSV gets columns t, positions, velocities, accelerations",
    )
    r.add_argument("--max-speed", type=_limit_arg("--max-speed"), default=None, metavar="V",
                   help="with --duration: the largest speed (units/s; default: the demos' peak at D x 1.5)")
    r.add_argument("--max-accel", type=_limit_arg("--max-accel"), default=None, metavar="A",
                   help="with --duration: the largest acceleration (units/s^2; default: the demos' x 1.5)")
    r.add_argument("--start-orientation", metavar="W,X,Y,Z",
                   help="start orientation, a unit quaternion (pose models; default: the model's)")
    r.add_argument("--goal-orientation", metavar="W,X,Y,Z",
                   help="goal orientation, a unit quaternion (pose models; default: the model's)")
    r.add_argument("--plot", metavar="PNG", help="also draw the path on the learnt reward")
    r.set_defaults(func=_cmd_reproduce)

    g = sub.add_parser(
        "plot", help="draw what a model learnt", description="Draw a model's nominal path and reward."
    )
    g.add_argument("model", metavar="MODEL", help="model file (from lfd fit)")
    g.add_argument("-o", "--output", metavar="PNG", help="figure file (default: MODEL with .png)")
    g.add_argument("--demos", metavar="DEMOS", help="also draw these demonstrations (task file)")
    g.add_argument(
        "--obstacle",
        action="append",
        default=[],
        metavar="CLASS:X,Y",
        help="obstacles of the reward map (default: one example per learnt class)",
    )
    g.set_defaults(func=_cmd_plot)

    sim = sub.add_parser(
        "simulate",
        help="run the task online around moving obstacles (CSV or GIF)",
        description="Replan at every control tick around obstacles moving at constant velocity; "
        "write the path as CSV, or an animation with -o RUN.gif.",
    )
    sim.add_argument("model", metavar="MODEL", help="model file (from lfd fit)")
    sim.add_argument("--start", metavar="X,Y", help="start point (default: the model's)")
    sim.add_argument("--goal", metavar="X,Y", help="goal point (default: the model's)")
    sim.add_argument("--obstacle", action="append", default=[], metavar="CLASS:X,Y",
                     help="an obstacle of a learnt class at t = 0 (repeat for more)")
    sim.add_argument("--via", action="append", default=[], metavar="T,X,Y",
                     help="a via-point: the path passes through X,Y[,Z] at normalised time T in (0, 1) "
                     "(repeat for more, in increasing T)")
    sim.add_argument("--velocity", action="append", default=[], metavar="VX,VY",
                     help="velocity of the obstacle given in the same position (m/s; default 0)")
    sim.add_argument("--duration", type=_duration_arg, default=None, metavar="D",
                     help="seconds the motion takes (default 1)")
    sim.add_argument("--dt", type=_duration_arg, default=None, metavar="DT",
                     help="control period in seconds (default: the model's samples)")
    sim.add_argument("--max-speed", type=_limit_arg("--max-speed"), default=None, metavar="V",
                     help="the largest commanded speed (units/s; default: the demos' peak at D x 1.5)")
    sim.add_argument("--max-accel", type=_limit_arg("--max-accel"), default=None, metavar="A",
                     help="the largest commanded acceleration (units/s^2; default: the demos' x 1.5)")
    sim.add_argument("-o", "--output", default="-", metavar="PATH.csv|RUN.gif",
                     help="CSV file (default: stdout) or a GIF animation")
    sim.set_defaults(func=_cmd_simulate)  # fmt: skip

    t = sub.add_parser(
        "tune",
        help="choose settings by cross-validation over the demos",
        description="Cross-validate a grid of TaskModel settings over the demos; save the best refitted.",
    )
    t.add_argument("demos", metavar="DEMOS", nargs="+", help=_DEMOS_HELP + " (its MPC settings are the base)")
    t.add_argument(
        "--grid",
        required=True,
        metavar="GRID.json",
        help='settings grid: {"n_components": [2, 4], "dmp__formulation": ["hybrid", "invariant"]}, or '
        '{"grid": {...}, "model": {base settings, e.g. "max_iter": 30, "mpc__d_bounds": [-0.02, 0.02]}}',
    )
    t.add_argument("-o", "--output", required=True, metavar="MODEL", help="model file to write (JSON)")
    t.add_argument("--cv", type=_cv_arg, default="loo", help="'loo' (default) or a number of folds K")
    t.add_argument("--scoring", choices=("mse_r", "pr"), default="mse_r", help="score (default mse_r)")
    t.add_argument("--backend", choices=("serial", "threads", "ray"), default="serial", help="default serial")
    t.add_argument("--jobs", type=_INT, default=None, help="threads or Ray tasks at once (default: all)")
    t.add_argument("--seed", type=_SEED, default=0, help="seed of the K-fold split (default 0)")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(func=_cmd_tune)
    return p


def _join_negative_points(argv: list) -> list:
    """``--start -0.1,0.2`` -> ``--start=-0.1,0.2`` (argparse would take the value for an option)."""
    out = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a in _POINT_OPTIONS and i + 1 < len(argv) and _NEGATIVE.match(argv[i + 1]):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _message(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        return f"{exc.filename}: {exc.strerror}"
    text = str(exc)
    if isinstance(exc, KeyError):
        text = f"missing key {text}"
    return text or type(exc).__name__


def _run_command(args) -> int:
    """Runs a command; lfd's warnings (:class:`LfdWarning`) print as one ``lfd: warning:`` line."""
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("always", LfdWarning)
        default = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, LfdWarning):
                print(f"lfd: warning: {_one_line(message)}", file=sys.stderr, flush=True)
            else:
                default(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        return int(args.func(args) or 0)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the command line; returns the exit status (0 success, 1 error, 2 bad arguments, 130 Ctrl-C)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    show_traceback = "--traceback" in argv
    try:
        args = build_parser().parse_args(_join_negative_points(argv))
        if args.version:
            print(f"lfd {__version__}")
            return 0
        if args.command is None:
            raise _UsageError("a command is required: demo, fit, reproduce, plot or tune (see 'lfd --help')")
        return _run_command(args)
    except _UsageError as e:
        print(f"lfd: error: {_one_line(e)}", file=sys.stderr)
        return EXIT_USAGE
    except _Interrupted as e:
        print(f"lfd: interrupted: {_one_line(e)}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except KeyboardInterrupt:
        print("lfd: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        return EXIT_ERROR
    except Exception as e:  # every error is one line; --traceback shows the details
        if show_traceback:
            raise
        known = (OSError, ValueError, TypeError, ImportError, LfdError)
        prefix = "" if isinstance(e, known) else f"unexpected {type(e).__name__}: "
        hint = "" if isinstance(e, known) else " (rerun with --traceback for details)"
        print(f"lfd: error: {prefix}{_one_line(_message(e))}{hint}", file=sys.stderr)
        return EXIT_ERROR
    except BaseException as e:  # a Rust panic (pyo3's PanicException is a BaseException)
        if show_traceback or isinstance(e, (SystemExit, GeneratorExit)):
            raise
        print(
            f"lfd: error: internal error ({type(e).__name__}: {_one_line(_message(e))}); "
            "please report it (rerun with --traceback for details)",
            file=sys.stderr,
        )
        return EXIT_ERROR


if __name__ == "__main__":
    sys.exit(main())
