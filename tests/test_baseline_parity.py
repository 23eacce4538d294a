"""lfd.plan against the independent numpy/scipy implementation of the spec (benches/baseline_mpc.py).

Both solve every MPC step to a projected gradient below 1e-8 (lfd with argmin's L-BFGS and its own
box handling, the baseline with scipy's L-BFGS-B); the closed-loop paths agree to PATH_TOL metres.
"""

import pathlib
import sys

import numpy as np
import pytest

import lfd
from lfd.paper import scenarios

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benches"))
import baseline_mpc  # noqa: E402


@pytest.fixture(autouse=True)
def _one_blas_thread():
    # scipy's L-BFGS-B calls BLAS on tiny vectors: with several BLAS threads on a busy machine it
    # runs many times slower (the results are the same)
    threadpoolctl = pytest.importorskip("threadpoolctl")
    with threadpoolctl.threadpool_limits(1):
        yield


#: Largest distance allowed between lfd's and the baseline's closed-loop path points (metres).
PATH_TOL = 1e-7


def _gap(a, b):
    return float(np.max(np.linalg.norm(np.asarray(a) - np.asarray(b), axis=1)))


@pytest.mark.parametrize("name", ["corridor", "sweep"])
def test_plan_equals_baseline_on_the_scenarios(name):
    sc = getattr(scenarios, name)(0, noise=0.0)
    # every demo of the scenario: one or two obstacles, training and test environments
    picks = [(sc.nominal, d) for d in sc.train] + list(zip(sc.test_nominals, sc.test))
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


def test_plan_equals_baseline_at_a_saddle():
    # an obstacle exactly on a straight path: the gradient vanishes by symmetry at d = 0, and both
    # leave the saddle along the negative curvature, towards positive offsets (the spec's tie-break)
    T = 60
    nominal = np.column_stack([np.linspace(0.0, 0.2, T), np.zeros(T)])
    obs = [lfd.Obstacle([0.1, 0.0], "marker")]
    reward = lfd.Reward(Q=list(scenarios.CORRIDOR_Q), R_inv=scenarios.CORRIDOR_R_INV)
    ours = lfd.plan(nominal, obs, reward, lfd.MPC())
    base = baseline_mpc.plan(nominal, obs, reward, lfd.MPC())
    assert _gap(ours.path, base["path"]) < PATH_TOL
    assert base["offsets"].max() > 0.015 and base["offsets"].min() > -1e-9


def test_baseline_steps_are_box_constrained_optima():
    # the reference must itself be right: with 1-D offsets and horizon 1 each step's optimum is at
    # least as good as the best point of a fine grid over the box, and next to it
    rng = np.random.default_rng(5)
    T = 30
    nominal = np.column_stack([np.linspace(0.0, 0.1, T), np.zeros(T)])
    reward = baseline_mpc.TrueReward(Q=np.array([200.0, 200.0]), R_inv={"marker": np.array([900.0, 6000.0])})
    at_bound = 0
    for _ in range(12):
        obs = [lfd.Obstacle([rng.uniform(0.03, 0.07), rng.uniform(-0.01, 0.01)], "marker")]
        lim = rng.uniform(0.005, 0.03)
        st = baseline_mpc.Settings(horizon=1, lag=0.5, d_bounds=(-lim, lim))
        pb = baseline_mpc._Problem(nominal, obs, reward, st)
        t = int(rng.integers(5, T - 3))
        d_t = np.array([rng.uniform(-lim, lim)])
        U, _, ok = baseline_mpc.mpc_step(nominal, obs, reward, st, t=t, d_t=d_t)
        g = np.linspace(-lim, lim, 4001)
        J = np.array([pb.cost_grad(np.array([u]), t, d_t)[0] for u in g])
        best = int(np.argmin(J))
        assert pb.cost_grad(U.ravel(), t, d_t)[0] <= J[best] + 1e-12
        assert abs(U[0, 0] - g[best]) <= g[1] - g[0]
        assert -lim <= U[0, 0] <= lim
        at_bound += bool(np.isclose(abs(U[0, 0]), lim))
    assert 0 < at_bound < 12  # both interior optima and optima on the box were checked
