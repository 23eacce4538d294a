"""A new goal and a new via-point mid-motion on the online planner (issue 24, docs/online.md).

    python benches/online_retarget.py [--seed 0]

The corridor task (metres) is fitted as the tests do (4 demos, 3 IOC iterations); a planner from
``TaskModel.online`` (the default limits) ticks to the end, free or around the marker, once
without a change and once with ``set_goal`` (goal moved by (10, 15) mm) or ``add_via`` (10 mm off
the nominal at 75 % of the motion) at 40 % of it. Printed per case: the largest step of the
command over the five ticks around the switch against the run without it, the largest change of
step there against the run's own largest, and the miss of the goal or via-point.
"""

import argparse

import numpy as np

import lfd
import lfd.paper.scenarios as scenarios


def run(op, obstacles, at=None, change=None):
    xs = [op.position]
    while not op.done:
        if change is not None and op.sample == at:
            change(op)
            change = None
        xs.append(op.step(obstacles))
    return np.array(xs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    sc = scenarios.corridor(seed=args.seed, n_train=4, n_test=1)
    model = lfd.TaskModel(mpc=sc.mpc, max_iter=3).fit(sc.train)
    steps = lambda x: np.linalg.norm(np.diff(x, axis=0), axis=1)  # noqa: E731
    accel = lambda x: np.linalg.norm(np.diff(x, 2, axis=0), axis=1)  # noqa: E731
    for name, obstacles in (("free", np.empty((0, 2))), ("marker", np.array([[0.13, 0.008]]))):
        ref = run(model.online(sc.start, sc.goal), obstacles)
        for what in ("goal", "via"):
            op = model.online(sc.start, sc.goal)
            n = op.n_samples
            k, kv = int(0.4 * (n - 1)), int(0.75 * (n - 1))
            if what == "goal":
                target = sc.goal + np.array([0.01, 0.015])
                got = run(op, obstacles, k, lambda o, g=target: o.set_goal(g))
                miss = np.linalg.norm(got[-1] - target)
            else:
                target = op.nominal[kv] + np.array([0.0, 0.01])
                got = run(op, obstacles, k, lambda o, t=kv / (n - 1), x=target: o.add_via(t, x))
                miss = np.linalg.norm(got[kv] - target)
            w = slice(k - 2, k + 3)
            print(
                f"{name:6s} new {what}: step around the switch {steps(got)[w].max() * 1e3:.3f} mm "
                f"(without it {steps(ref)[w].max() * 1e3:.3f} mm), change of step "
                f"{accel(got)[k - 2 : k + 2].max() * 1e3:.4f} mm (run's largest "
                f"{accel(ref).max() * 1e3:.4f} mm), {what} missed by {miss * 1e3:.2e} mm"
            )


if __name__ == "__main__":
    main()
