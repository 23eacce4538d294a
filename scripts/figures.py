"""The paper's figures for both experiments, written to docs/figures/ (PNG).

    python scripts/figures.py [--out docs/figures] [--seed 0]

For each scenario (``corridor``: the da Vinci pick and place; ``sweep``: the UR5 sweep), fits the
task model as ``python -m lfd.experiments`` does and draws

- ``<scenario>_demos.png``: the demonstrations (training red, test blue dashed), their obstacles and
  the GMR nominal path (the paper's Fig. 4a);
- ``<scenario>_reward.png``: the learnt reward as a contour map in a test environment, with the
  optimal (MPC) path and the demonstration (Fig. 4b);
- ``<scenario>_precision.png``: the precision Pr of every reproduced training and test demo (Fig. 5);
- ``<scenario>_generated.png``: paths generated for the test environments' goals and obstacles, each
  with its DMP nominal path (Fig. 7c-d); in the sweep the goal (the dustpan) has moved.

Needs matplotlib (``pip install 'lfd[plot]'``).
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import lfd  # noqa: E402
from lfd import experiments, plot  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parent.parent
TITLES = {"corridor": "corridor (da Vinci pick and place)", "sweep": "sweep (UR5 sweeping into a dustpan)"}
#: Figure size of the path plots (the corridor is long and narrow).
SIZES = {"corridor": (10.0, 3.6), "sweep": (8.0, 4.8)}


def _legend_below(ax, ncol: int = 5) -> None:
    """The legend under the axes, so that it hides no path or obstacle."""
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=ncol, fontsize=8, frameon=False)


def _walls(ax, sc) -> None:
    """The corridor's walls: the MPC's offset bounds about the true nominal path."""
    walls = sc.metadata.get("walls")
    if walls is None:
        return
    nominal = np.asarray(sc.nominal, dtype=float)
    normal = lfd.path_normals(nominal)[:, :, 0] if nominal.shape[1] == 2 else None
    if normal is None:
        return
    for k, w in enumerate(walls):
        edge = (nominal + w * normal) * 100
        ax.plot(*edge.T, "-", color="dimgrey", lw=2.5, label="walls" if k == 0 else None)


def _save(fig, path: pathlib.Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    print(
        f"{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}: {path.stat().st_size // 1024} KB"
    )


def figures(name: str, out: pathlib.Path, seed: int = 0) -> None:
    exp = experiments.run(name, seed=seed, baselines=False)
    sc, model = exp.scenario, exp.model
    print(experiments.format_results(exp))

    size = SIZES[name]
    fig, ax = plt.subplots(figsize=size)
    plot.demos_and_nominal(sc.train, sc.test, model.nominal_, ax=ax)
    _walls(ax, sc)
    _legend_below(ax)
    ax.set_title(f"{TITLES[name]}: demonstrations and GMR nominal path")
    _save(fig, out / f"{name}_demos.png")

    k = int(np.argmax([len(d.obstacles) for d in sc.test]))  # the richest test environment
    env = list(sc.test[k].obstacles)
    fig, ax = plt.subplots(figsize=size)
    nominal_k = model.nominal_for(model.start_, exp.test_goals[k])
    plot.reward_map(model.reward_, nominal_k, env, path=exp.test_paths[k], ax=ax)
    ax.plot(*(sc.test[k].points * 100).T, "--", color="tab:blue", lw=1.2, label="test demo")
    _walls(ax, sc)
    _legend_below(ax)
    ax.set_title(f"{name}: learnt reward, optimal path (test environment {k + 1})")
    _save(fig, out / f"{name}_reward.png")

    fig, ax = plt.subplots(figsize=(7, 3.6))
    plot.precision_bars(exp.train["pr"], exp.test["pr"], ax=ax)
    ax.set_title(f"{name}: precision of the reproduced paths")
    _save(fig, out / f"{name}_precision.png")

    fig, ax = plt.subplots(figsize=size)
    cases = [
        (path, model.nominal_for(model.start_, g), model.goal_ if g is None else g, list(d.obstacles))
        for path, g, d in zip(exp.test_paths, exp.test_goals, sc.test)
    ]
    plot.generated_paths(cases, ax=ax)
    _walls(ax, sc)
    _legend_below(ax, ncol=7)
    what = "new goals and obstacles" if name == "sweep" else "new obstacles"
    ax.set_title(f"{name}: generated paths for {what} (dotted: DMP nominal)")
    _save(fig, out / f"{name}_generated.png")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=pathlib.Path, default=ROOT / "docs" / "figures")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("scenarios", nargs="*", default=list(experiments.SCENARIOS))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"lfd {lfd.__version__}")
    for name in args.scenarios:
        figures(name, args.out, seed=args.seed)
    return 0


if __name__ == "__main__":
    sys.exit(main())
