"""The experiments' methods, timed (``python benches/compare.py experiments``).

On each built-in scenario (``corridor``, ``sweep``; 8 training demos, 4 test environments), the two
methods of the baseline table that react to obstacles (``lfd.paper.experiments``):

- *learn from the training demos*: ``lfd.TaskModel.fit`` (GMM/GMR, DMP and inverse optimal control)
  against the coupling baseline's grid search (``lfd.paper.baselines.tune_coupling``: movement_primitives'
  DMP with ``CouplingTermObstacleAvoidance2D``, 30 (gamma, beta) pairs, 8 rollouts each; quick: the
  3 x 2 grid). Different work for the same purpose (fit the obstacle response to the demos);
- *plan the 4 test environments*: ``TaskModel.reproduce_batch`` (DMP nominal, then the MPC with the
  learnt reward, in parallel) against 4 coupled movement_primitives rollouts with the tuned
  parameters.
"""

from __future__ import annotations

import numpy as np

from compare import median_time
from lfd.paper import baselines, experiments


def _scenario(name: str, quick: bool) -> list[dict]:
    rep = 3 if quick else 5
    grid = (
        {"gammas": baselines.QUICK_GAMMAS, "betas": baselines.QUICK_BETAS}
        if quick
        else {"gammas": baselines.COUPLING_GAMMAS, "betas": baselines.COUPLING_BETAS}
    )
    n_grid = len(grid["gammas"]) * len(grid["betas"])
    sc = experiments.make_scenario(name)
    model, _ = experiments.fit_model(sc)
    fit_s = median_time(lambda: experiments.fit_model(sc), repeat=rep)
    train = list(sc.train)
    base = baselines.CouplingDMP(model.nominal_for(model.start_, model.goal_))
    tune_s = median_time(lambda: baselines.tune_coupling(base, train, **grid), repeat=1)
    tuned = baselines.tune_coupling(base, train, **grid)
    goals = [model.goal_ if g is None else np.asarray(g) for g in experiments._goals(sc, "test")]
    starts = [model.start_] * len(goals)
    envs = sc.environments("test")
    bases = [baselines.CouplingDMP(model.nominal_for(s, g)) for s, g in zip(starts, goals)]
    plan_s = median_time(lambda: model.reproduce_batch(starts, goals, envs), repeat=rep, number=3)
    g, b = tuned["gamma"], tuned["beta"]
    roll_s = median_time(
        lambda: [c.rollout(obstacles=e, gamma=g, beta=b) for c, e in zip(bases, envs)], repeat=rep
    )
    return [
        {
            "task": "learn from 8 demos",
            "case": name,
            "lfd_s": fit_s,
            "peer": "mp coupling grid search",
            "peer_s": tune_s,
            "note": f"lfd: GMM+DMP+IOC; peer: {n_grid} grid points x 8 rollouts",
        },
        {
            "task": "plan 4 test environments",
            "case": name,
            "lfd_s": plan_s,
            "peer": "mp DMP + coupling",
            "peer_s": roll_s,
            "note": "lfd: DMP + MPC (reproduce_batch); peer: 4 rollouts",
        },
    ]


def run(quick: bool) -> list[dict]:
    if not baselines.coupling_available():  # pragma: no cover - the bench extra installs it
        return []
    return [row for name in experiments.SCENARIOS for row in _scenario(name, quick)]
