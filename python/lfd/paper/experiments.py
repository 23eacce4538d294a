r"""The paper's two experiments (section V), reproduced on the built-in scenarios, with baselines.

``python -m lfd.paper.experiments corridor`` (the da Vinci pick and place between two walls) or
``python -m lfd.paper.experiments sweep`` (the UR5 sweep into a moved dustpan around markers and cups)
generates the scenario's demonstrations (:mod:`lfd.paper.scenarios`), fits :class:`lfd.TaskModel` on the
training demos, and prints

1. the results table: :math:`\mathrm{MSE}_R`, :math:`\mathrm{MSE}_{av}` and :math:`Pr` (section V)
   on the training and the test demos, the learnt :math:`\theta` against the truth that made the
   demos, and the fit time;
2. the baseline table: on the held-out *test* environments, the test :math:`\mathrm{MSE}_R` and mean
   :math:`Pr` of the GMR nominal path alone, the DMP alone, a DMP with movement_primitives'
   obstacle-avoidance coupling term (tuned on the training demos), and lfd's full model
   (:mod:`lfd.paper.baselines`).

Errors are in mm² (the scenarios are in metres). For each test demo :math:`d` the reference start is
the model's (the GMR path's) start and the goal is the environment's: the moved dustpan in the sweep,
the learnt goal in the corridor (whose goal does not move). :math:`Pr_d = (\mathrm{MSE}_{av,d} -
\mathrm{MSE}_d) / \mathrm{MSE}_{av,d} \times 100` with :math:`\mathrm{MSE}_{av,d}` the error of the DMP
nominal path for that start and goal (so the DMP row has Pr = 0 by definition); a table entry is the
mean over the demos.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from .. import metrics, plot
from ..dmp import DMP
from ..mpc import path_normals
from ..task import TaskModel
from . import baselines as bl
from . import scenarios

__all__ = [
    "SCENARIOS",
    "MODEL_SETTINGS",
    "Experiment",
    "make_scenario",
    "fit_model",
    "fit_options",
    "run",
    "baseline_table",
    "format_results",
    "format_baselines",
    "theta_table",
    "theta_lines",
    "fit_summary",
    "draw_demos",
    "draw_reward",
    "draw_precision",
    "draw_generated",
    "summary_figure",
    "main",
]

#: The scenarios of :mod:`lfd.paper.scenarios` that the experiments know.
SCENARIOS = ("corridor", "sweep")

#: TaskModel settings of each experiment (the MPC comes from the scenario: its walls are known).
#: The DMP has the TaskModel's default form, ``lfd.DMP(formulation="hybrid")`` (the paper's
#: form, Ijspeert et al. 2002, its reference [1], scales the forcing term with ``g - y0`` per
#: coordinate and blows up from a start level with the goal; the hybrid form scales only the
#: coordinates the start-to-goal amplitude spans, see docs/accuracy.md), and the TaskModel's
#: refinement of the nominal (``refine_rounds=2``); K = 4 as in the paper; points within 3 cm of
#: an obstacle are left out of the GMM (section V-A).
MODEL_SETTINGS = {
    "corridor": {"n_components": 4, "exclude_radius": 0.03, "dmp_formulation": "hybrid"},
    "sweep": {"n_components": 4, "exclude_radius": 0.03, "dmp_formulation": "hybrid"},
}

MM2 = 1.0e6  # m^2 -> mm^2


@dataclass
class Experiment:
    """The outcome of :func:`run`.

    Attributes
    ----------
    name : str
    scenario : lfd.paper.scenarios.Scenario
    model : lfd.TaskModel
        Fitted on ``scenario.train``.
    fit_seconds : float
        Wall time of ``model.fit``.
    train_goals, test_goals : list
        The goal given for each demo (``None``: the model's).
    train, test : dict
        ``model.score`` of the training and test demos: ``mse_r``, ``mse_av``, ``pr`` (per demo,
        m² and %).
    test_paths : list of numpy.ndarray (T, p)
        lfd's reproduction of each test environment.
    baselines : list of dict
        Rows of the baseline table (see :func:`baseline_table`); empty if not computed.
    coupling : dict or None
        The coupling baseline's grid search (:func:`lfd.paper.baselines.tune_coupling`), or ``None``.
    notes : list of str
    """

    name: str
    scenario: object
    model: object
    fit_seconds: float
    train_goals: list
    test_goals: list
    train: dict
    test: dict
    test_paths: list
    baselines: list = field(default_factory=list)
    coupling: Optional[dict] = None
    notes: list = field(default_factory=list)


def _check_name(name) -> str:
    if not isinstance(name, str):
        raise TypeError(f"`name` must be a str, got {type(name).__name__}")
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}: expected one of {', '.join(SCENARIOS)}")
    return name


def make_scenario(name: str, seed: int = 0):
    """The built-in scenario ``name`` (``"corridor"`` or ``"sweep"``) with its default sizes."""
    return getattr(scenarios, _check_name(name))(seed)


def fit_model(scenario, seed: int = 0, callback: Optional[Callable] = None, **overrides):
    """Fit :class:`lfd.TaskModel` on the scenario's training demos with :data:`MODEL_SETTINGS`.

    Parameters
    ----------
    scenario : lfd.paper.scenarios.Scenario
    seed : int, default 0
    callback : callable, optional
        ``callback(iteration, loss)`` of :meth:`lfd.TaskModel.fit` (a progress bar).
    **overrides
        Other TaskModel settings (they replace the defaults).

    Returns
    -------
    (lfd.TaskModel, float)
        The fitted model and the fit's wall time in seconds.
    """
    settings = dict(MODEL_SETTINGS[_check_name(scenario.name)])
    settings["dmp"] = DMP(formulation=settings.pop("dmp_formulation"))
    settings.update(mpc=scenario.mpc, classes=list(scenario.classes), seed=seed)
    settings.update(overrides)
    model = TaskModel(**settings)
    t0 = time.perf_counter()
    model.fit(list(scenario.train), callback=callback)
    return model, time.perf_counter() - t0


def fit_options(scenario, seed: int = 0) -> list:
    """The ``lfd fit`` options that fit :func:`fit_model`'s model on the scenario's saved training demos.

    With the task file written by ``lfd demo --save-task FILE`` (the training demos and
    ``scenario.mpc``, whose horizon, lag and walls ``lfd fit`` reads from the file),
    ``lfd fit FILE -o MODEL <options>`` fits the model ``fit_model(scenario, seed)`` fits: the
    settings of :data:`MODEL_SETTINGS` where ``lfd fit``'s defaults differ, the classes in the
    scenario's order (theta's order) and the seed.

    Parameters
    ----------
    scenario : lfd.paper.scenarios.Scenario
    seed : int, default 0

    Returns
    -------
    list of str
        E.g. ``["--components", "4", "--exclude-radius", "0.03", "--classes", "marker"]``.
    """
    settings = MODEL_SETTINGS[_check_name(scenario.name)]
    if settings["dmp_formulation"] != "hybrid":  # lfd fit's DMP is the TaskModel's default, the hybrid form
        form = settings["dmp_formulation"]
        raise ValueError(f"{scenario.name}: lfd fit has no option for the DMP form {form!r}")
    options = [
        "--components", str(settings["n_components"]),
        "--exclude-radius", repr(float(settings["exclude_radius"])),
        "--classes", ",".join(scenario.classes),
    ]  # fmt: skip
    if seed:
        options += ["--seed", str(int(seed))]
    return options


def _goals(scenario, which: str) -> list:
    demos = scenario.train if which == "train" else scenario.test
    if which == "test" and scenario.name == "sweep":
        return [np.asarray(g, dtype=float) for g in scenario.test_goals]
    return [None] * len(demos)


def run(
    name: str,
    seed: int = 0,
    *,
    baselines: bool = True,
    coupling: bool = True,
    quick: bool = False,
    callback: Optional[Callable] = None,
) -> Experiment:
    """Reproduce one experiment: scenario, fit, scores, and (optionally) the baseline table.

    Parameters
    ----------
    name : {"corridor", "sweep"}
    seed : int, default 0
        Seed of the scenario and of the model.
    baselines : bool, default True
        Compute the baseline table.
    coupling : bool, default True
        Include the DMP + coupling baseline (skipped with a note if movement_primitives is missing).
    quick : bool, default False
        A smaller grid for the coupling baseline's search (:data:`lfd.paper.baselines.QUICK_GAMMAS` and
        ``QUICK_BETAS`` instead of ``COUPLING_GAMMAS`` and ``COUPLING_BETAS``).
    callback : callable, optional
        Passed to :meth:`lfd.TaskModel.fit`.

    Returns
    -------
    Experiment
    """
    sc = make_scenario(name, seed)
    model, seconds = fit_model(sc, seed=seed, callback=callback)
    train_goals = _goals(sc, "train")
    test_goals = _goals(sc, "test")
    train = model.score(list(sc.train))
    given = [g for g in test_goals if g is not None]
    test = model.score(list(sc.test), goals=np.array(given) if given else None)
    paths = model.reproduce_batch(
        [model.start_] * len(sc.test),
        [model.goal_ if g is None else g for g in test_goals],
        sc.environments("test"),
    )
    exp = Experiment(
        name=sc.name,
        scenario=sc,
        model=model,
        fit_seconds=seconds,
        train_goals=train_goals,
        test_goals=test_goals,
        train={k: np.asarray(v, dtype=float) for k, v in train.items()},
        test={k: np.asarray(v, dtype=float) for k, v in test.items()},
        test_paths=[np.asarray(p, dtype=float) for p in paths],
    )
    if baselines:
        exp.baselines = baseline_table(exp, coupling=coupling, quick=quick)
    return exp


def baseline_table(exp: Experiment, coupling: bool = True, quick: bool = False) -> list:
    """The baseline table of an experiment, on its test environments.

    Returns
    -------
    list of dict
        One row per method, in the order GMR nominal, DMP, DMP + coupling (if available), lfd, with
        ``method``, ``mse_r`` (mean test MSE, mm²), ``pr`` (mean test Pr, %), ``mse_r_demo`` (per
        demo, mm²), ``train_mse_r`` (mean training MSE, mm²) and ``note``.
    """
    sc, model = exp.scenario, exp.model
    test, train = list(sc.test), list(sc.train)
    starts_te = [model.start_] * len(test)
    goals_te = [model.goal_ if g is None else g for g in exp.test_goals]
    starts_tr = [model.start_] * len(train)
    goals_tr = [model.goal_] * len(train)
    mse_av_te = exp.test["mse_av"]
    mse_av_tr = exp.train["mse_av"]

    def row(method, te_paths, tr_paths, note=""):
        te = metrics.mse(te_paths, test)
        tr = metrics.mse(tr_paths, train)
        return {
            "method": method,
            "mse_r": float(np.mean(te)) * MM2,
            "pr": float(np.mean(metrics.precision_from_mse(te, mse_av_te))),
            "mse_r_demo": te * MM2,
            "train_mse_r": float(np.mean(tr)) * MM2,
            "train_pr": float(np.mean(metrics.precision_from_mse(tr, mse_av_tr))),
            "note": note,
        }

    rows = [
        row(
            "GMR nominal (mimic)",
            bl.nominal_paths(model.nominal_, len(test)),
            bl.nominal_paths(model.nominal_, len(train)),
            "the same path everywhere",
        )
    ]
    dmp_te = bl.dmp_paths(model, starts_te, goals_te)
    dmp_tr = bl.dmp_paths(model, starts_tr, goals_tr)
    rows.append(row("DMP (mimic + imitate)", dmp_te, dmp_tr, "new start/goal, no obstacles"))
    if coupling and bl.coupling_available():
        # the coupled DMP imitates the same DMP nominal path as lfd plans around, per environment
        base_tr = bl.CouplingDMP(dmp_tr[0])
        bases_te = [bl.CouplingDMP(y) for y in dmp_te]
        grid = (
            {"gammas": bl.QUICK_GAMMAS, "betas": bl.QUICK_BETAS}
            if quick
            else {"gammas": bl.COUPLING_GAMMAS, "betas": bl.COUPLING_BETAS}
        )
        tuned = bl.tune_coupling(base_tr, train, **grid)
        exp.coupling = tuned
        te_paths = [
            b.rollout(obstacles=d.obstacles, gamma=tuned["gamma"], beta=tuned["beta"])
            for b, d in zip(bases_te, test)
        ]
        tr_paths = [
            base_tr.rollout(obstacles=d.obstacles, gamma=tuned["gamma"], beta=tuned["beta"]) for d in train
        ]
        rows.append(
            row(
                "DMP + coupling (movement_primitives)",
                te_paths,
                tr_paths,
                f"gamma={tuned['gamma']:g}, beta={tuned['beta']:.3g} (grid search on training)",
            )
        )
    elif coupling:
        exp.notes.append("DMP + coupling row skipped: movement_primitives is not installed")
    lfd_tr = model.reproduce_batch(starts_tr, goals_tr, sc.environments("train"))
    rows.append(row("lfd (GMR + DMP + IOC/MPC)", exp.test_paths, lfd_tr, "learnt reward, MPC"))
    return rows


def theta_table(model, truth=None) -> list:
    """(name, learnt, true, well determined) for every component of theta: Q, then each R_c^-1.

    Parameters
    ----------
    model : lfd.TaskModel
    truth : lfd.Reward, optional
        The reward that made the demos (``None``: the true column is left empty).

    Returns
    -------
    list of (str, float, float or None, bool or None)
        The last entry is the IOC report's ``well_determined`` flag of the component (``None`` if
        the report has none): ``False`` when the loss barely depends on it (e.g. ``Q_x`` on a path
        along x, whose offsets are all along y).
    """
    axes = "xyz"
    r = model.reward_
    rep = getattr(model, "report_", None) or {}
    flags = list(rep.get("well_determined", []))
    out = []
    for i, v in enumerate(np.asarray(r.Q, dtype=float)):
        t = None if truth is None else float(np.asarray(truth.Q, dtype=float)[i])
        out.append([f"Q_{axes[i]}", float(v), t])
    for c in r.classes:
        for i, v in enumerate(np.asarray(r.R_inv[c], dtype=float)):
            t = None
            if truth is not None and c in truth.R_inv:
                t = float(np.asarray(truth.R_inv[c], dtype=float)[i])
            out.append([f"R_inv[{c}]_{axes[i]}", float(v), t])
    for k, row in enumerate(out):
        row.append(bool(flags[k]) if len(flags) == len(out) else None)
    return [tuple(row) for row in out]


def theta_lines(rows) -> list:
    """The theta table as text lines (learnt, truth if known, determined if known)."""
    has_truth = any(t is not None for _, _, t, _ in rows)
    has_flag = any(f is not None for _, _, _, f in rows)
    head = f"{'theta':20} {'learnt':>10}" + (f" {'truth':>10}" if has_truth else "")
    lines = [head + ("  determined" if has_flag else "")]
    for name, v, t, f in rows:
        line = f"{name:20} {v:10.4g}" if abs(v) < 0.1 else f"{name:20} {v:10.1f}"
        if has_truth:
            line += f" {'' if t is None else f'{t:10.1f}':>10}"
        if has_flag:
            line += "  " + ("yes" if f else "no (the loss hardly depends on it)" if f is not None else "")
        lines.append(line)
    return lines


def fit_summary(report) -> str:
    """``"71 IOC iterations, 1234 forward solves, converged"`` from a TaskModel's ``report_``."""
    rep = report or {}
    parts = []
    its = rep.get("iterations")
    if its is not None:
        parts.append(f"{len(its) if isinstance(its, (list, tuple)) else int(its)} IOC iterations")
    if "n_forward" in rep:
        parts.append(f"{int(rep['n_forward'])} forward solves")
    if "termination" in rep:
        parts.append(str(rep["termination"]))
    return ", ".join(parts)


def _f1(v: float, width: int) -> str:
    """``v`` with one decimal, never ``-0.0`` (a value that rounds to zero prints as 0.0)."""
    r = round(float(v), 1)
    return f"{(0.0 if r == 0 else r):{width}.1f}"


def format_results(exp: Experiment) -> str:
    """The results table: train/test MSE_R, MSE_av, Pr; learnt theta against the truth; fit time."""
    sc, model = exp.scenario, exp.model
    rep = getattr(model, "report_", None) or {}
    lines = [
        f"{exp.name}: {len(sc.train)} training and {len(sc.test)} test demos, T = {sc.n_samples}, "
        f"classes {', '.join(sc.classes)}, seed {sc.metadata.get('seed', 0)}",
        f"fit: {exp.fit_seconds:.2f} s" + (f" ({fit_summary(rep)})" if fit_summary(rep) else ""),
        "",
        f"{'demos':10} {'MSE_R [mm^2]':>13} {'MSE_av [mm^2]':>14} {'Pr [%]':>8}",
    ]
    for label, s in (("training", exp.train), ("test", exp.test)):
        lines.append(
            f"{label:10} {np.mean(s['mse_r']) * MM2:13.3f} {np.mean(s['mse_av']) * MM2:14.3f} "
            f"{_f1(np.mean(s['pr']), 8)}"
        )
    lines += [""] + theta_lines(theta_table(model, sc.reward))
    return "\n".join(lines)


def format_baselines(exp: Experiment) -> str:
    """The baseline table (test environments) as text."""
    lines = [
        f"{exp.name}: test environments ({len(exp.scenario.test)} demos, all with obstacles)",
        f"{'method':38} {'test MSE_R [mm^2]':>18} {'test Pr [%]':>12} {'train MSE_R':>12}  note",
    ]
    for r in exp.baselines:
        lines.append(
            f"{r['method']:38} {r['mse_r']:18.3f} {_f1(r['pr'], 12)} {r['train_mse_r']:12.3f}  {r['note']}"
        )
    best = min(exp.baselines, key=lambda r: r["mse_r"]) if exp.baselines else None
    if best is not None:
        lines.append(f"lowest test MSE_R: {best['method']}")
    lines += [f"note: {n}" for n in exp.notes]
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------------
# figures (matplotlib, imported only here)

#: Titles of the scenarios in the figures.
TITLES = {"corridor": "corridor (da Vinci pick and place)", "sweep": "sweep (UR5 sweeping into a dustpan)"}


def _legend_below(ax, ncol: int = 5) -> None:
    """The legend under the axes' x label, at a fixed distance in points (whatever the axes' height)."""
    from matplotlib.transforms import offset_copy

    below = offset_copy(ax.transAxes, fig=ax.figure, y=-34, units="points")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, 0.0), bbox_transform=below, ncol=ncol, fontsize=8,
              frameon=False)


def _walls(ax, sc) -> None:
    """The corridor's walls: the MPC's offset bounds about the true nominal path (2-D only)."""
    walls = sc.metadata.get("walls")
    nominal = np.asarray(sc.nominal, dtype=float)
    if walls is None or nominal.shape[1] != 2:
        return
    normal = path_normals(nominal)[:, :, 0]
    for k, w in enumerate(walls):
        edge = (nominal + w * normal) * 100
        ax.plot(*edge.T, "-", color="dimgrey", lw=2.5, label="walls" if k == 0 else None)


def draw_demos(exp: Experiment, ax) -> None:
    """The demonstrations, their obstacles and the GMR nominal path (the paper's Fig. 4a)."""
    sc = exp.scenario
    plot.demos_and_nominal(sc.train, sc.test, exp.model.nominal_, ax=ax)
    _walls(ax, sc)
    _legend_below(ax, ncol=6)
    ax.set_title(f"{exp.name}: demonstrations and GMR nominal path")


def richest_test_environment(exp: Experiment) -> int:
    """Index of the first test environment with the most obstacles."""
    return int(np.argmax([len(d.obstacles) for d in exp.scenario.test]))


def draw_reward(exp: Experiment, ax, k: Optional[int] = None) -> None:
    """The learnt reward in test environment ``k`` with the optimal path and the demo (Fig. 4b)."""
    sc, model = exp.scenario, exp.model
    k = richest_test_environment(exp) if k is None else int(k)
    nominal_k = model.nominal_for(model.start_, exp.test_goals[k])
    plot.reward_map(model.reward_, nominal_k, list(sc.test[k].obstacles), path=exp.test_paths[k], ax=ax)
    ax.plot(*(sc.test[k].points * 100).T, "--", color="tab:blue", lw=1.2, label="test demo")
    _walls(ax, sc)
    _legend_below(ax)
    ax.set_title(f"{exp.name}: learnt reward and optimal path (test environment {k + 1})")


def draw_precision(exp: Experiment, ax) -> None:
    """The precision Pr of every reproduced training and test demo (Fig. 5)."""
    plot.precision_bars(exp.train["pr"], exp.test["pr"], ax=ax)
    ax.set_title(f"{exp.name}: precision Pr of the reproduced paths")


def draw_generated(exp: Experiment, ax) -> None:
    """Paths generated for the test goals and obstacles, with their DMP nominal (Fig. 7c-d)."""
    sc, model = exp.scenario, exp.model
    cases = [
        (path, model.nominal_for(model.start_, g), model.goal_ if g is None else g, list(d.obstacles))
        for path, g, d in zip(exp.test_paths, exp.test_goals, sc.test)
    ]
    plot.generated_paths(cases, ax=ax)
    _walls(ax, sc)
    _legend_below(ax, ncol=len(ax.get_legend_handles_labels()[0]))
    what = "new goals and obstacles" if exp.name == "sweep" else "new obstacles"
    ax.set_title(f"{exp.name}: generated paths for {what} (dotted: DMP nominal)")


def summary_figure(exp: Experiment):
    """Fig. 4a, 4b, 5 and 7c-d of one experiment in one figure (``lfd demo``'s figure).

    A long, narrow path (the corridor) gets four stacked panels, the others a 2 x 2 grid.
    """
    import matplotlib.pyplot as plt

    nominal = np.asarray(exp.model.nominal_, dtype=float)
    extent = np.ptp(nominal[:, :2], axis=0)
    wide = extent[0] > 5.0 * max(extent[1], 1e-12) or extent[1] > 5.0 * max(extent[0], 1e-12)
    if wide:
        fig, axes = plt.subplots(4, 1, figsize=(10, 13.5), gridspec_kw={"height_ratios": [1, 1, 1.3, 1]})
        panels = [axes[0], axes[1], axes[3], axes[2]]
    else:
        fig, axes = plt.subplots(2, 2, figsize=(14, 10))
        panels = [axes[0, 0], axes[0, 1], axes[1, 1], axes[1, 0]]
    draw_demos(exp, panels[0])
    draw_reward(exp, panels[1])
    draw_generated(exp, panels[2])
    draw_precision(exp, panels[3])
    fig.suptitle(f"lfd demo: {TITLES[exp.name]}")
    fig.tight_layout()
    return fig


def main(argv=None) -> int:
    """``python -m lfd.paper.experiments corridor|sweep [--seed N] [--quick] [--no-coupling]``."""
    ap = argparse.ArgumentParser(
        prog="python -m lfd.paper.experiments",
        description="Reproduce the paper's experiments on the built-in scenarios, with baselines.",
    )
    ap.add_argument("scenarios", nargs="*", metavar="SCENARIO", help="corridor and/or sweep (default both)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the scenario and of the model (default 0)")
    ap.add_argument("--quick", action="store_true", help="a smaller grid for the coupling baseline")
    ap.add_argument("--no-coupling", action="store_true", help="skip the movement_primitives baseline")
    args = ap.parse_args(argv)
    for name in args.scenarios:
        if name not in SCENARIOS:
            ap.error(f"unknown scenario {name!r} (choose from {', '.join(SCENARIOS)})")
    for name in args.scenarios or SCENARIOS:
        exp = run(name, seed=args.seed, coupling=not args.no_coupling, quick=args.quick)
        print(format_results(exp))
        print()
        print(format_baselines(exp))
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
