"""How far the planned paths end from their goal: ``python benches/goal_miss.py [--markers 100]``.

Two fitted task models, each reproducing its task around one random marker at a time, placed
within 1 cm of the model's nominal path (``--markers`` of them, seeded):

- ``reach``: a hand-made 3-D reach (:func:`reach_demos`: 5 demos of a reach 260 mm long in x that
  rises in z, each detouring in the xy plane around one marker), ``lfd.TaskModel(exclude_radius=0.03)``;
- ``corridor``: ``lfd.paper.scenarios.corridor(seed=0)``'s training demos, with its walls.

Printed per task: the extent (the nominal's largest coordinate range), and the miss ``|x_{T-1} -
goal|`` of the plans, all of them and split by the marker's learnt reward term at the goal,
``exp(-(g - O)^T R_inv (g - O))`` (above 1/2: the goal lies inside the marker's response): how many
plans end farther than 0.1% of the extent from the goal, the largest miss and quartiles (mm).
``tests/test_goal.py`` asserts the same on the same markers. See docs/emulate.md ("The goal").
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

import lfd
from lfd.paper import scenarios

#: The largest miss allowed, relative to the path's extent.
GOAL_TOLERANCE = 1e-3


def reach_demos(n_demos: int = 5, n_samples: int = 100, seed: int = 0) -> list:
    """A hand-made 3-D reach: from the origin to (0.26, 0.06, 0.10) m, bending in xy and rising in
    z, each demo the MPC path of a reward ``Q = 200 I``, ``R_inv = diag(500, 700, 600)`` around one
    marker 8-20 mm off the path along its horizontal normal (sides alternating, at 35-65% of the
    samples), plus smooth noise of about 1 mm; deterministic in ``seed``."""
    rng = np.random.default_rng(seed)
    h = scenarios.time_profile(n_samples)
    nominal = np.column_stack([0.26 * h, 0.06 * np.sin(0.5 * np.pi * h), 0.10 * h])
    tangent = np.gradient(nominal[:, :2], axis=0)
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0], np.zeros(n_samples)])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    truth = lfd.Reward(Q=[200.0] * 3, R_inv={"marker": [500.0, 700.0, 600.0]})
    demos = []
    for i in range(n_demos):
        k = int(rng.uniform(0.35, 0.65) * (n_samples - 1))
        side = 1.0 if i % 2 == 0 else -1.0
        marker = nominal[k] + side * rng.uniform(0.008, 0.020) * normal[k]
        obstacles = [lfd.Obstacle(marker, "marker")]
        path = lfd.plan(nominal, obstacles, truth, lfd.MPC(horizon=10, lag=0.5)).path
        s = np.linspace(0.0, 1.0, n_samples)
        noise = sum(
            rng.normal(0.0, 4e-4, 3) * np.sin((j + 1) * np.pi * s + rng.uniform(0, np.pi))[:, None]
            for j in range(3)
        )
        demos.append(lfd.Demo(path + noise, obstacles))
    return demos


def near(path: np.ndarray, n: int, radius: float, seed: int, tail: float = 1.0) -> np.ndarray:
    """``n`` points within ``radius`` of random samples of ``path`` (seeded), of its last ``tail``
    fraction of samples (1: all of them)."""
    rng = np.random.default_rng(seed)
    first = int(round((1.0 - tail) * (path.shape[0] - 1)))
    idx = rng.integers(first, path.shape[0], size=n)
    v = rng.standard_normal((n, path.shape[1]))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return path[idx] + v * rng.uniform(0.0, radius, size=(n, 1))


def models() -> dict:
    """The two fitted task models of the module doc, by name."""
    sc = scenarios.corridor(0)
    return {
        "reach": lfd.TaskModel(exclude_radius=0.03, seed=0).fit(reach_demos()),
        "corridor": lfd.TaskModel(mpc=sc.mpc, exclude_radius=0.03, seed=0).fit(list(sc.train)),
    }


def misses(model, n_markers: int = 100, seed: int = 0, tail: float = 1.0) -> dict:
    """The plans' misses (m) around one marker at a time within 1 cm of the model's nominal path
    (of its last ``tail`` fraction), the markers' reward terms at the goal and the extent (m)."""
    nominal = model.nominal_
    goal = model.goal_
    cls = model.classes_[0]
    markers = near(nominal, n_markers, 0.01, seed, tail)
    r_inv = np.asarray(model.reward_.R_inv[cls], dtype=float)
    r_inv = np.diag(r_inv) if r_inv.ndim == 2 else r_inv
    term = np.exp(-np.sum(r_inv * (goal - markers) ** 2, axis=1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", lfd.LfdWarning)
        paths = model.reproduce_batch(model.start_, goal, [[lfd.Obstacle(o, cls)] for o in markers])
    miss = np.array([np.linalg.norm(p[-1] - goal) for p in paths])
    return {"miss": miss, "term": term, "extent": float(np.ptp(nominal, axis=0).max())}


def _row(label: str, miss: np.ndarray, limit: float) -> str:
    if miss.size == 0:
        return f"  {label:<14} {0:>5}"
    q = np.percentile(miss, [50, 75, 90]) * 1e3
    return (
        f"  {label:<14} {miss.size:>5} {int(np.sum(miss > limit)):>8} {miss.max() * 1e3:>10.4g} "
        f"{q[0]:>10.3g} {q[1]:>10.3g} {q[2]:>10.3g}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--markers", type=int, default=100, help="random markers per task (default 100)")
    ap.add_argument("--seed", type=int, default=0, help="the markers' seed (default 0)")
    args = ap.parse_args()
    for name, model in models().items():
        r = misses(model, args.markers, args.seed)
        limit = GOAL_TOLERANCE * r["extent"]
        print(f"{name}: extent {r['extent'] * 1e3:.1f} mm, tolerance {limit * 1e3:.3f} mm (0.1%)")
        print(
            f"  {'marker term':<14} {'plans':>5} {'> tol':>8} {'max [mm]':>10} {'median':>10} {'75%':>10} "
            f"{'90%':>10}"
        )
        miss, term = r["miss"], r["term"]
        print(_row("all", miss, limit))
        print(_row("above 1/2", miss[term > 0.5], limit))
        print(_row("below 1/2", miss[term <= 0.5], limit))
        print(_row("below 0.1", miss[term < 0.1], limit))


if __name__ == "__main__":
    main()
