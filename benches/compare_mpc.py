"""Section ``mpc`` of ``benches/compare.py``: lfd.plan against the numpy/scipy baseline.

Cases: a 200-step closed-loop plan (T = 201) along the corridor's nominal path (walls of +-20 mm)
with 0, 2 and 10 obstacles, and one MPC step (the plan's time divided by its 200 steps, for both).
Before timing, each case checks that lfd and the baseline give the same path (the largest distance
between them is printed in the note).
"""

from __future__ import annotations

from functools import partial

import numpy as np

import baseline_mpc
import lfd
from compare import median_time
from lfd.paper import scenarios

T_PLAN = 201


def _problem(n_obstacles: int):
    h = scenarios.time_profile(T_PLAN)
    nominal = np.column_stack([0.26 * h, 0.006 * np.sin(np.pi * h)])
    reward = lfd.Reward(
        Q=list(scenarios.CORRIDOR_Q), R_inv={k: list(v) for k, v in scenarios.CORRIDOR_R_INV.items()}
    )
    mpc = lfd.MPC(horizon=10, lag=0.5, d_bounds=(-0.02, 0.02))
    n = scenarios._left_normals(nominal)
    if n_obstacles == 0:
        obs = []
    elif n_obstacles == 2:
        # one marker near the path (a deflection of about 16 mm) and one beyond a wall
        obs = [lfd.Obstacle(nominal[100] + 0.006 * n[100], "marker"),
               lfd.Obstacle(nominal[150] - 0.03 * n[150], "marker")]  # fmt: skip
    else:
        idx = np.linspace(20, 180, n_obstacles).round().astype(int)
        obs = [
            lfd.Obstacle(nominal[k] + (0.03 if j % 2 else -0.03) * n[k], "marker") for j, k in enumerate(idx)
        ]
    return nominal, obs, reward, mpc


def run(quick: bool) -> list:
    rows = []
    for n_obs in (0, 2, 10):
        nominal, obs, reward, mpc = _problem(n_obs)
        ours = lfd.plan(nominal, obs, reward, mpc)
        base = baseline_mpc.plan(nominal, obs, reward, mpc)
        gap = float(np.max(np.linalg.norm(np.asarray(ours.path) - base["path"], axis=1)))
        if gap > 1e-6:
            raise AssertionError(f"lfd.plan and the baseline differ by {gap:.3g} m with {n_obs} obstacles")
        t_lfd = median_time(partial(lfd.plan, nominal, obs, reward, mpc), repeat=5 if quick else 15, number=3)
        t_base = median_time(partial(baseline_mpc.plan, nominal, obs, reward, mpc), repeat=1 if quick else 3)
        iters = int(np.sum(ours.iterations))
        b_iters = int(base["iterations"].sum())
        note = f"same path: max gap {gap:.1e} m; solver iterations lfd {iters}, baseline {b_iters}"
        rows.append(dict(task="plan 200 steps", case=f"{n_obs} obstacles", lfd_s=t_lfd,
                         peer="scipy L-BFGS-B", peer_s=t_base, note=note))  # fmt: skip
        steps = T_PLAN - 1
        rows.append(dict(task="one MPC step (plan/200)", case=f"{n_obs} obstacles", lfd_s=t_lfd / steps,
                         peer="scipy L-BFGS-B", peer_s=t_base / steps))  # fmt: skip
    return rows
