"""End-to-end accuracy of the task model: ``python benches/accuracy.py [--seeds 8] [--scenarios ...]``.

For each scenario and seed, a :class:`lfd.TaskModel` (its defaults, the scenario's MPC settings) is
fitted on the 8 noisy training demos and reproduces each of the 4 test demos in its environment
(its obstacles, its goal). Printed per scenario, in mm^2, the mean over the test demos of:

- ``model start``: test MSE_R of the reproduction from the model's own start (the nominal's);
- ``own start``: test MSE_R of the reproduction from the test demo's own first point (what a user
  does: the robot is where it is);
- ``ratio``: own start / model start;
- ``floor``: the noise floor, the MSE between the test demo and the clean path that made it;
- ``truth``: MSE_R of the true reward planned around the true nominal of the test environment
  (the best any learnt model can do; ``nan`` in the mismatch mode, where the demos do not come from
  the model);
- ``x floor``: own start / floor (the issue's target: at most 2 on average on corridor and sweep);
- ``goal miss``: mm, the worst test demo's last sample from its goal;
- ``nominal``: mm, the rms distance of the model's nominal path to the true training nominal.

Then the mean over seeds (``--seeds N`` from ``--first-seed``). ``--formulation``,
``--n-components``, ``--soft-exclusion`` and ``--refine-rounds`` override the defaults (the
comparison that chose them: docs/accuracy.md); ``--json FILE`` also writes every number.
reach3d's demos have different lengths: every path is compared with the test demo resampled to the
model's T (linear in normalised time, as :meth:`lfd.TaskModel.score` does).
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import numpy as np

import lfd
from lfd import metrics
from lfd.paper import scenarios


def _scenario(name: str, seed: int):
    if name == "corridor":
        return scenarios.corridor(seed)
    if name == "sweep":
        return scenarios.sweep(seed)
    if name == "corridor-mismatch":
        return scenarios.corridor(seed, mismatch=True)
    if name == "sweep-mismatch":
        return scenarios.sweep(seed, mismatch=True)
    if name == "reach3d":
        return scenarios.reach3d(seed)
    raise ValueError(f"unknown scenario {name!r}")


def _model(sc, args) -> lfd.TaskModel:
    kw = {"mpc": sc.mpc, "seed": 0}
    if args.exclude_radius is not None:
        kw["exclude_radius"] = args.exclude_radius
    if args.formulation is not None:
        kw["dmp"] = lfd.DMP(formulation=args.formulation)
    if args.n_components is not None:
        kw["n_components"] = args.n_components if args.n_components == "auto" else int(args.n_components)
    if args.soft_exclusion:
        kw["soft_exclusion"] = True
    if args.refine_rounds is not None:
        kw["refine_rounds"] = args.refine_rounds
    return lfd.TaskModel(**kw)


def _resampled(paths, n: int) -> list:
    """Each path (its own length) linearly interpolated at ``n`` equally spaced normalised times,
    as :meth:`lfd.TaskModel.score` resamples demos (reach3d's demos have different lengths)."""
    out = []
    for x in paths:
        x = np.asarray(x, dtype=float)
        t0, t1 = np.linspace(0.0, 1.0, len(x)), np.linspace(0.0, 1.0, n)
        out.append(np.column_stack([np.interp(t1, t0, x[:, j]) for j in range(x.shape[1])]))
    return out


def run(name: str, seed: int, args) -> dict:
    sc = _scenario(name, seed)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = _model(sc, args).fit(list(sc.train))
    fit_time = time.perf_counter() - t0
    T = model.nominal_.shape[0]
    test = _resampled([d.points for d in sc.test], T)
    envs = sc.environments("test")
    goals = np.asarray(sc.test_goals)
    starts_model = np.repeat(model.start_[None, :], len(test), axis=0)
    starts_own = np.asarray([d[0] for d in test])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rep_model = model.reproduce_batch(starts_model, goals, envs)
        rep_own = model.reproduce_batch(starts_own, goals, envs)
    out = {
        "scenario": name,
        "seed": seed,
        "model_start": metrics.mse_r(rep_model, test) * 1e6,
        "own_start": metrics.mse_r(rep_own, test) * 1e6,
        "floor": float(np.mean(metrics.mse(_resampled(sc.test_paths, T), test))) * 1e6,
        "truth": float("nan"),
        "goal_miss_mm": float(max(np.linalg.norm(r[-1] - g) for r, g in zip(rep_own, goals)) * 1e3),
        "nominal_mm": float(np.sqrt(np.mean(np.sum((model.nominal_ - _resampled([sc.nominal], T)[0]) ** 2,
                                                   axis=1)))) * 1e3,
        "fit_s": fit_time,
        "reward": {"Q": list(map(float, model.reward_.Q)),
                   **{c: list(map(float, v)) for c, v in model.reward_.R_inv.items()}},
    }  # fmt: skip
    if sc.reward is not None:
        truth = lfd.plan_batch(list(sc.test_nominals), envs, sc.reward, sc.mpc)
        out["truth"] = metrics.mse_r(_resampled([q.path for q in truth], T), test) * 1e6
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8, help="N seeds from --first-seed (default 8)")
    ap.add_argument("--first-seed", type=int, default=0, help="the first seed (default 0)")
    ap.add_argument(
        "--scenarios",
        nargs="+",
        default=["corridor", "sweep", "corridor-mismatch", "sweep-mismatch", "reach3d"],
    )
    ap.add_argument("--formulation", default=None, help="DMP formulation (default: the TaskModel's)")
    ap.add_argument("--n-components", default=None, help="K or 'auto' (default: the TaskModel's)")
    ap.add_argument("--exclude-radius", type=float, default=None, help="default: the TaskModel's")
    ap.add_argument("--soft-exclusion", action="store_true", help="down-weight points near obstacles")
    ap.add_argument("--refine-rounds", type=int, default=None, help="default: the TaskModel's")
    ap.add_argument("--json", default=None, help="write every number to this file")
    args = ap.parse_args(argv)
    rows = []
    head = (f"{'scenario':<18} {'seed':>4} {'model start':>11} {'own start':>10} {'ratio':>6} "
            f"{'floor':>7} {'truth':>7} {'x floor':>7} {'goal miss':>9} {'nominal':>7} "
            f"{'fit s':>6}")  # fmt: skip
    print("test MSE_R in mm^2 (mean over the 4 test demos); goal miss in mm (worst test demo); "
          "nominal: rms distance of the model's nominal to the true training nominal, mm")
    print(head)
    for name in args.scenarios:
        if name == "reach3d" and not hasattr(scenarios, "reach3d"):
            print(f"{name:<18} (not available in this version)")
            continue
        mine = []
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            r = run(name, seed, args)
            mine.append(r)
            print(f"{name:<18} {seed:>4} {r['model_start']:>11.2f} {r['own_start']:>10.2f} "
                  f"{r['own_start'] / r['model_start']:>6.2f} {r['floor']:>7.2f} {r['truth']:>7.2f} "
                  f"{r['own_start'] / r['floor']:>7.2f} {r['goal_miss_mm']:>9.3f} {r['nominal_mm']:>7.2f} "
                  f"{r['fit_s']:>6.1f}",
                  flush=True)  # fmt: skip
        ms = np.mean([r["model_start"] for r in mine])
        os_ = np.mean([r["own_start"] for r in mine])
        fl = np.mean([r["floor"] for r in mine])
        tr = np.mean([r["truth"] for r in mine])
        worst = max(r["own_start"] / r["model_start"] for r in mine)
        nm = np.mean([r["nominal_mm"] for r in mine])
        print(f"{name:<18} {'mean':>4} {ms:>11.2f} {os_:>10.2f} {os_ / ms:>6.2f} {fl:>7.2f} {tr:>7.2f} "
              f"{os_ / fl:>7.2f}   worst ratio {worst:.2f} {nm:>7.2f}", flush=True)  # fmt: skip
        rows.extend(mine)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
