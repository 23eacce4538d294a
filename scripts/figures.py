"""The paper's figures for both experiments, written to docs/figures/ (PNG).

    python scripts/figures.py [--out docs/figures] [--seed 0] [corridor] [sweep]

For each scenario (``corridor``: the da Vinci pick and place; ``sweep``: the UR5 sweep), fits the
task model as ``python -m lfd.paper.experiments`` does and draws (:mod:`lfd.paper.experiments`' ``draw_*``)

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

import lfd  # noqa: E402
from lfd.paper import experiments  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parent.parent
#: Figure size of the path plots (the corridor is long and narrow).
SIZES = {"corridor": (10.0, 3.6), "sweep": (8.0, 4.8)}


def _save(fig, path: pathlib.Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    shown = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
    print(f"{shown}: {path.stat().st_size // 1024} KB")


def figures(name: str, out: pathlib.Path, seed: int = 0) -> None:
    exp = experiments.run(name, seed=seed, baselines=False)
    print(experiments.format_results(exp))
    size = SIZES[name]
    for what, draw, figsize in (
        ("demos", experiments.draw_demos, size),
        ("reward", experiments.draw_reward, size),
        ("precision", experiments.draw_precision, (7.0, 3.6)),
        ("generated", experiments.draw_generated, size),
    ):
        fig, ax = plt.subplots(figsize=figsize)
        draw(exp, ax)
        _save(fig, out / f"{name}_{what}.png")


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
