"""Threads against serial results, and memory limits in subprocesses (Ctrl-C: tests/test_ctrl_c.py).

- The same call from 4 threads at once returns results bit-identical to the serial call.
- Under ``RLIMIT_AS`` (3 GB) a huge request raises MemoryError or ValueError: the interpreter
  must not abort. Every request needs more than the limit, so each is refused before any work on
  every machine (the subprocess's 120 s timeout is a hang guard, not a timing).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import lfd

NOM = np.column_stack([np.linspace(0, 0.26, 25), 0.006 * np.sin(np.linspace(0, np.pi, 25))])
REWARD = lfd.Reward([200.0, 200.0], {"marker": [475.8, 8576.3]})
OBS = [lfd.Obstacle(NOM[12] + [0.0, 0.004], "marker")]
X = np.random.default_rng(0).normal(size=(400, 3))


def _calls():
    sc = lfd.paper.scenarios.corridor(seed=0)
    model = lfd.TaskModel(mpc=sc.mpc, max_iter=2, exclude_radius=0.04).fit(sc.train)
    dmp = lfd.DMP(n_basis=20).fit(NOM, dt=0.04)
    gmm = lfd.GaussianMixture(3, seed=1).fit(X)
    return {
        "gmm_fit": lambda: lfd.GaussianMixture(4, seed=3, n_init=2).fit(X).means_,
        "gmm_sample": lambda: gmm.sample(500, seed=7)[0],
        "gmm_regress": lambda: gmm.regress(np.linspace(-2, 2, 50), (0,)),
        "nominal_path": lambda: lfd.nominal_path(sc.train, seed=2).mean,
        "dmp_rollout": lambda: dmp.rollout(goal=[0.3, 0.01], n_steps=300),
        "plan": lambda: lfd.plan(NOM, OBS, REWARD, lfd.MPC(horizon=8)).path,
        "plan_batch": lambda: [p.path for p in lfd.plan_batch(NOM, [OBS, []], REWARD, n_threads=2)],
        "reproduce": lambda: model.reproduce(obstacles=sc.test[0].obstacles),
    }


CALLS = _calls()


def _same(a, b):
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return np.array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.parametrize("name", sorted(CALLS))
def test_four_threads_give_the_serial_result_bit_for_bit(name):
    f = CALLS[name]
    serial = f()
    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(lambda _: f(), range(8)))
    for r in results:
        assert _same(r, serial)


# ---- memory limits -------------------------------------------------------------------------------

_HUGE = {
    "dmp_ls_basis": "lfd.DMP(n_basis=100_000, regression='ls').fit(np.zeros((1000, 2)) + "
    "np.linspace(0, 1, 1000)[:, None], dt=0.001)",
    "dmp_rollout_3d": "lfd.DMP(n_basis=10).fit(np.linspace(0, 1, 30)[:, None] * [1., 2., 3.], dt=0.01)"
    ".rollout(n_steps=100_000_000)",
    "gmm_sample": "lfd.GaussianMixture(2, seed=0).fit(np.random.default_rng(0).normal(size=(50, 2)))"
    ".sample(200_000_000)",
    "gmm_fit_huge_k": "lfd.GaussianMixture(10**9).fit(np.zeros((10, 2)))",
    "demo_points": "lfd.Demo(np.zeros((400_000_000, 2)))",
}


@pytest.mark.skipif(sys.platform != "linux", reason="RLIMIT_AS semantics")
@pytest.mark.parametrize("name", sorted(_HUGE))
def test_huge_requests_under_a_memory_limit_raise(name):
    script = textwrap.dedent(
        f"""
        import resource
        resource.setrlimit(resource.RLIMIT_AS, (3 * 2**30, 3 * 2**30))
        import numpy as np, lfd
        try:
            {_HUGE[name]}
            print("ok")
        except (MemoryError, ValueError) as e:
            print(type(e).__name__, str(e)[:200])
        """
    )
    env = dict(os.environ, RAYON_NUM_THREADS="2")
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120, env=env
    )
    assert proc.returncode == 0, (proc.returncode, proc.stdout, proc.stderr[-2000:])
    assert proc.stdout.split()[0] in ("MemoryError", "ValueError"), proc.stdout
