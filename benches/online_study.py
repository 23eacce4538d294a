"""Moving markers: online replanning against plan-once and movement_primitives' coupled DMP.

``python benches/online_study.py [--seeds 0 1 2]``

The scenario is :func:`lfd.paper.scenarios.conveyor`: the corridor task, a reward learnt (IOC,
``lfd.TaskModel``) from its static training demos only, tested on demos made by the true model
replanning online around a marker on a conveyor crossing the path and another moving along it.
For each test demo three executions of the learnt task:

- **online**: ``TaskModel.online`` (the learnt reward, the markers' positions and velocities at
  every tick);
- **plan-once**: ``TaskModel.reproduce`` around the markers' positions at t = 0;
- **mp coupled DMP**: movement_primitives' DMP fitted to the learnt nominal, with one
  ``CouplingTermObstacleAvoidance2D`` per marker (default gains) moved to the marker every step.

Printed per method: the smallest distance to a marker over the test demos (at every sample's
time), and the test MSE_R against the (noisy) moving demos, in mm^2; also the true model's own
clearance in the demos.
"""

from __future__ import annotations

import argparse

import numpy as np

import lfd
from lfd.paper import scenarios


def clearance(sc, k, path) -> float:
    return float(min(np.min(np.linalg.norm(path[i] - sc.positions(k, i), axis=1)) for i in range(len(path))))


def mp_coupled(sc, nominal, k) -> np.ndarray:
    from movement_primitives.dmp import DMP, CouplingTermObstacleAvoidance2D

    T = nominal.shape[0]
    dmp = DMP(n_dims=2, execution_time=(T - 1) * sc.dt, dt=sc.dt, n_weights_per_dim=50, int_dt=sc.dt / 10)
    dmp.imitate(np.arange(T) * sc.dt, nominal)
    dmp.configure(start_y=nominal[0], goal_y=nominal[-1])
    terms = [CouplingTermObstacleAvoidance2D(np.zeros(2)) for _ in range(len(sc.markers[k][0]))]

    class Coupled:
        def coupling(self, y, yd):
            cd, cdd = np.zeros(2), np.zeros(2)
            for term in terms:
                a, b = term.coupling(y, yd)
                cd += a
                cdd += b
            return cd, cdd

    coupled = Coupled()
    y, yd = nominal[0].copy(), np.zeros(2)
    path = [y.copy()]
    for i in range(T - 1):
        for term, p in zip(terms, sc.positions(k, i)):
            term.obstacle_position = p
        y, yd = dmp.step(y, yd, coupling_term=coupled)
        path.append(y.copy())
    return np.array(path)


def study(seed: int) -> dict:
    sc = scenarios.conveyor(seed)
    model = lfd.TaskModel(mpc=sc.mpc, exclude_radius=0.04, seed=seed).fit(sc.train)
    duration = sc.dt * (sc.nominal.shape[0] - 1)
    out = {"online": [], "plan-once": [], "mp coupled DMP": []}
    for k, demo in enumerate(sc.test):
        op = model.online(duration=duration)
        p0, v = sc.markers[k]
        path = [op.position]
        while not op.done:
            path.append(op.step(np.ascontiguousarray(sc.positions(k, op.sample)), v))
        out["online"].append(np.array(path))
        out["plan-once"].append(model.reproduce(obstacles=list(demo.obstacles)))
        out["mp coupled DMP"].append(mp_coupled(sc, model.nominal_, k))
    rows = {}
    for name, paths in out.items():
        rows[name] = (
            min(clearance(sc, k, p) for k, p in enumerate(paths)),
            lfd.metrics.mse_r(paths, sc.test),
        )
    rows["true model (demos)"] = (
        min(clearance(sc, k, p) for k, p in enumerate(sc.test_paths)),
        lfd.metrics.mse_r(list(sc.test_paths), sc.test),
    )
    rows["_theta"] = model.reward_.theta
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="*", default=[0, 1, 2])
    args = ap.parse_args(argv)
    print(f"{'seed':>4} {'method':20} {'min clearance':>14} {'test MSE_R':>12}")
    for seed in args.seeds:
        rows = study(seed)
        theta = rows.pop("_theta")
        for name, (clear, mse) in rows.items():
            print(f"{seed:4d} {name:20} {clear * 1e3:11.1f} mm {mse * 1e6:9.2f} mm^2")
        print(f"     learnt theta {np.round(theta, 2).tolist()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
