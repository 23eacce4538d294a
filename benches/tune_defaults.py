"""Which settings does cross-validation pick on the scenarios, and are they TaskModel's defaults?

``python benches/tune_defaults.py [--json FILE] [--seeds 0,1,2] [--scenarios corridor,sweep]``

For each scenario and seed: a grid of n_components x exclude_radius x DMP formulation x MPC
horizon, leave-one-out over the 8 training demos (:func:`lfd.model_selection.grid_search`,
threads backend), the base model being ``lfd.TaskModel(mpc=scenario.mpc, classes=...)`` (the
scenario's walls and lag; every other setting TaskModel's default). Prints per scenario the
candidates ranked by their mean LOO MSE_R over the seeds and where the defaults stand.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

import lfd
from lfd import model_selection as ms
from lfd.paper import scenarios

GRID = {
    "n_components": [3, 4, 5, 6, 8],
    "exclude_radius": [0.0, 0.03],
    "dmp__formulation": ["invariant", "2013"],
    "mpc__horizon": [5, 10],
}
#: TaskModel's documented defaults on these settings (the horizon is lfd.MPC's and the scenarios').
DEFAULTS = {"n_components": 5, "exclude_radius": 0.0, "dmp__formulation": "invariant", "mpc__horizon": 10}
MM2 = 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", help="write the per-seed results here")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--scenarios", default="corridor,sweep")
    ap.add_argument("--jobs", type=int, default=os.cpu_count())
    ap.add_argument("--horizons", default="5,10", help="the MPC horizons of the grid (default 5,10)")
    ap.add_argument("--ks", default="3,4,5,6,8", help="the n_components of the grid (default 3,4,5,6,8)")
    ap.add_argument("--radii", default="0,0.03", help="the exclude_radius values (default 0,0.03)")
    ap.add_argument("--forms", default="invariant,2013", help="the DMP forms (default invariant,2013)")
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    grid = dict(
        GRID,
        n_components=[int(k) for k in args.ks.split(",")],
        exclude_radius=[float(r) for r in args.radii.split(",")],
        dmp__formulation=args.forms.split(","),
        mpc__horizon=[int(h) for h in args.horizons.split(",")],
    )
    out = {"grid": grid, "defaults": DEFAULTS, "runs": []}
    from sklearn.model_selection import ParameterGrid

    candidates = list(ParameterGrid(grid))
    default_index = candidates.index(DEFAULTS) if DEFAULTS in candidates else -1
    for name in args.scenarios.split(","):
        per_seed = []
        for seed in seeds:
            sc = getattr(scenarios, name)(seed)
            model = lfd.TaskModel(mpc=sc.mpc, classes=list(sc.classes), n_threads=1,
                                  dmp=lfd.DMP(formulation="invariant"))  # the default DMP, given  # fmt: skip
            t0 = time.perf_counter()
            s = ms.grid_search(model, grid, list(sc.train), cv="loo", backend="threads", n_jobs=args.jobs)
            secs = time.perf_counter() - t0
            r = s.cv_results_
            mse = (-r["mean_test_neg_mse_r"]).tolist()
            pr = r["mean_test_pr"].tolist()
            n_folds = len(sc.train)
            per_seed.append((mse, pr))
            folds = np.array([-r[f"split{f}_test_neg_mse_r"] for f in range(n_folds)]).T
            out["runs"].append({"scenario": name, "seed": seed, "seconds": secs, "best": s.best_params_,
                                "mean_mse_r": mse, "mean_pr": pr, "mse_r": folds.tolist()})  # fmt: skip
            print(f"{name} seed {seed}: {len(candidates)} x {s.n_splits_} fits in {secs:.0f} s; "
                  f"best {s.best_params_} MSE_R {min(mse) * MM2:.3f} mm^2; "
                  f"defaults {mse[default_index] * MM2 if default_index >= 0 else float('nan'):.3f} mm^2",
                  flush=True)  # fmt: skip
            if args.json:
                with open(args.json, "w") as f:
                    json.dump(out, f, indent=1)
        mse = np.mean([m for m, _ in per_seed], axis=0)
        pr = np.mean([p for _, p in per_seed], axis=0)
        order = np.argsort(mse, kind="stable")
        print(f"\n{name}, seeds {args.seeds}: mean LOO MSE_R [mm^2] and Pr [%] per candidate, best first")
        for rank, i in enumerate(order, 1):
            mark = "  <- TaskModel defaults" if i == default_index else ""
            print(f"{rank:3d}  {mse[i] * MM2:8.3f}  {pr[i]:6.1f}  {candidates[i]}{mark}")
        print(flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
