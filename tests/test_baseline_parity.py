"""lfd.plan against the independent numpy/scipy implementation of the spec (benches/baseline_mpc.py).

Both solve every MPC step to a projected gradient below 1e-8 (lfd with argmin's L-BFGS and its own
box handling, the baseline with scipy's L-BFGS-B); the closed-loop paths agree to PATH_TOL metres.
"""

import pathlib
import sys

import lfd
import numpy as np
import pytest
from lfd import scenarios

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benches"))
import baseline_mpc  # noqa: E402

#: Largest distance allowed between lfd's and the baseline's closed-loop path points (metres).
PATH_TOL = 1e-7


def _gap(a, b):
    return float(np.max(np.linalg.norm(np.asarray(a) - np.asarray(b), axis=1)))


@pytest.mark.parametrize("name", ["corridor", "sweep"])
def test_plan_equals_baseline_on_the_scenarios(name):
    sc = getattr(scenarios, name)(0, noise=0.0)
    # a single-obstacle training demo, a two-obstacle one (sweep) and a test environment
    picks = [(sc.nominal, sc.train[0])]
    two = [d for d in sc.train if len(d.obstacles) == 2]
    if two:
        picks.append((sc.nominal, two[0]))
    picks.append((sc.test_nominals[0], sc.test[0]))
    for nominal, demo in picks:
        ours = lfd.plan(nominal, list(demo.obstacles), sc.reward, sc.mpc)
        base = baseline_mpc.plan(nominal, list(demo.obstacles), sc.reward, sc.mpc)
        assert _gap(ours.path, base["path"]) < PATH_TOL
        np.testing.assert_allclose(np.asarray(ours.offsets), base["offsets"], rtol=0, atol=PATH_TOL)
        # the scenario's noise-free demo is that same path
        assert _gap(ours.path, demo.points) < 1e-12


def test_plan_equals_baseline_in_3d_with_bounds_and_a_user_system():
    th = np.linspace(0.0, 2.0 * np.pi, 80)
    nominal = np.column_stack([0.1 * np.cos(th), 0.1 * np.sin(th), 0.05 * th])
    k = 40
    obs = [lfd.Obstacle(nominal[k] + np.array([0.004, 0.0, 0.003]), "cup")]
    reward = lfd.Reward(Q=[200.0, 200.0, 200.0], R_inv={"cup": [3000.0, 3000.0, 3000.0]})
    for mpc in (
        lfd.MPC(horizon=8, lag=0.3, u_max=0.02, d_bounds=(-0.015, 0.015)),
        lfd.MPC(horizon=6, A=[[0.6, 0.1], [0.0, 0.5]], B=[[0.4, 0.0], [0.1, 0.5]]),
    ):
        ours = lfd.plan(nominal, obs, reward, mpc)
        base = baseline_mpc.plan(nominal, obs, reward, mpc)
        assert _gap(ours.path, base["path"]) < PATH_TOL
        assert np.max(np.linalg.norm(base["path"] - nominal, axis=1)) > 5e-3  # the obstacle matters
