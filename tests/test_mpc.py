"""lfd.plan / lfd.plan_batch / lfd.MPC: the receding-horizon planner (issue 4, must-show 2-5)."""

import pickle
import sys
import threading

import numpy as np
import pytest
from scipy.optimize import minimize

import lfd

REWARD = lfd.Reward(Q=[200.0, 200.0], R_inv={"marker": [475.8, 8576.3]})


def straight(T=300, length=0.4):
    return np.column_stack([np.linspace(0.0, length, T), np.zeros(T)])


def curved(T=150):
    x = np.linspace(0.0, 0.2, T)
    return np.column_stack([x, 0.01 * np.sin(10 * x)])


def helix(T=200, turns=3.0):
    s = np.linspace(0.0, turns, T)
    return np.column_stack([0.05 * np.cos(s), 0.05 * np.sin(s), 0.02 * s])


def marker(x, y):
    return lfd.Obstacle([x, y], "marker")


def min_distance(path, o):
    return np.min(np.linalg.norm(path - np.asarray(o), axis=1))


def test_no_obstacles_gives_the_nominal_exactly():
    for nom, rw in [
        (curved(), REWARD),
        (helix(), lfd.Reward(Q=[1.0, 2.0, 3.0], R_inv={"cup": [1e3, 1e3, 1e3]})),
    ]:
        p = lfd.plan(nom, [], rw)
        np.testing.assert_array_equal(p.path, nom)
        np.testing.assert_array_equal(p.offsets, 0.0)
        assert p.offsets.shape == (nom.shape[0], nom.shape[1] - 1)
        assert p.commands.shape == (nom.shape[0] - 1, nom.shape[1] - 1)
        assert p.converged.all() and p.iterations.shape == (nom.shape[0] - 1,)


def test_obstacle_deflects_smoothly_to_the_free_side_and_returns():
    nom = straight()
    p = lfd.plan(nom, [marker(0.2, 0.004)], REWARD)
    d = p.offsets[:, 0]
    assert d.max() <= 1e-15  # the obstacle is on the + side: never goes there
    assert d.min() < -0.015  # a clear deflection (about 17.5 mm)
    steps = np.abs(np.diff(d))
    assert steps.max() < 0.05 * abs(d.min())  # smooth: < 0.9 mm per 1.3 mm sample
    k = int(np.argmin(d))
    assert np.all(np.diff(d[: k + 1]) <= 1e-15) and np.all(np.diff(d[k:]) >= -1e-15)  # one dip
    assert abs(d[-1]) < 1e-6  # back on the nominal after the obstacle
    assert min_distance(p.path, [0.2, 0.004]) > 0.015
    mirrored = lfd.plan(nom, [marker(0.2, -0.004)], REWARD)
    np.testing.assert_allclose(mirrored.offsets, -p.offsets, rtol=0, atol=1e-12)


def test_bounds_are_never_crossed():
    nom = curved()
    mpc = lfd.MPC(d_bounds=(-0.008, 0.02), u_max=0.012)
    p = lfd.plan(nom, [marker(0.07, 0.01)], REWARD, mpc)
    assert p.offsets.min() >= -0.008
    assert p.offsets.min() < -0.008 + 1e-6  # the wall is reached
    assert np.abs(p.commands).max() <= 0.012
    assert p.converged.all()
    assert lfd.plan(nom, [marker(0.07, 0.01)], REWARD).offsets.min() < -0.012


def test_narrower_response_gives_smaller_clearance():
    nom = straight(150, 0.2)
    o = [0.07, 0.002]
    devs, dists = [], []
    for f in [0.5, 1, 2, 4, 8, 16]:
        rw = lfd.Reward(Q=[200, 200], R_inv={"marker": [475.8 * f, 8576.3 * f]})
        p = lfd.plan(nom, [marker(*o)], rw)
        devs.append(np.abs(p.offsets).max())
        dists.append(min_distance(p.path, o))
    assert np.all(np.diff(devs) < 0), devs
    assert np.all(np.diff(dists) < 0), dists


def _normals_2d(nom):
    tan = np.empty_like(nom)
    tan[1:-1] = nom[2:] - nom[:-2]
    tan[0] = nom[1] - nom[0]
    tan[-1] = nom[-1] - nom[-2]
    tan /= np.linalg.norm(tan, axis=1, keepdims=True)
    return np.column_stack([-tan[:, 1], tan[:, 0]])


def _ref_terminal_weight(s, nom):
    """docs/emulate-spec.md's terminal weight at sample s: 1e6 / l^2 at the last sample, falling
    by 12 decades over the last 20% of the samples, zero before."""
    T = nom.shape[0]
    tau = (T - 1 - s) / (T - 1)
    return 1e6 / np.ptp(nom, axis=0).max() ** 2 * 10.0 ** (-12.0 * tau / 0.2) if tau <= 0.2 else 0.0


def _ref_step_cost(U, t, d_t, a, nom, N, q, rinv, obs):
    """The per-step cost of docs/emulate-spec.md in plain numpy (lag dynamics, 2-D)."""
    d, J = d_t, 0.0
    for k, u in enumerate(U):
        d = a * d + (1 - a) * u
        s = t + k + 1
        x = nom[s] + N[s] * d
        J += q @ (N[s] * d) ** 2 + _ref_terminal_weight(s, nom) * d**2
        for o in obs:
            J += np.exp(-np.sum(rinv * (x - o) ** 2))
    return J


@pytest.mark.parametrize("bounded", [False, True])
def test_steps_are_the_optima_of_an_independent_formulation(bounded):
    """Every 6th step: scipy's L-BFGS-B on a numpy transcription of the spec's step problem,
    started at lfd's applied command, returns lfd's command (1e-6 m). Where the horizon reaches
    the terminal span the start is the commands lfd applies over the horizon (the terminal
    weights make a constant start a poor one); the terminal term pulls the path back across the
    second marker's response there, and the step whose horizon holds that jump (more than 5 mm
    in one sample) has its optimum on the other side of the response, which the closed-loop
    commands do not start in: it is left out (one step of 20)."""
    nom = curved(120)
    obs = [marker(0.06, 0.012), marker(0.13, -0.006)]
    mpc = lfd.MPC(horizon=6, lag=0.4, d_bounds=(-0.006, 0.01)) if bounded else lfd.MPC(horizon=6, lag=0.4)
    p = lfd.plan(nom, obs, REWARD, mpc)
    N = _normals_2d(nom)
    np.testing.assert_allclose(lfd.path_normals(nom)[:, :, 0], N, rtol=0, atol=1e-15)
    lo, hi = (-0.006, 0.01) if bounded else (None, None)
    q, rinv = REWARD.Q, REWARD.R_inv["marker"]
    obs_pos = [o.position for o in obs]
    T = nom.shape[0]
    n_active, skipped, terminal = 0, 0, 0
    for t in range(0, T - 1, 6):
        H = min(6, T - 1 - t)
        d_t = p.offsets[t, 0]
        u_lfd = p.commands[t, 0]
        start = np.full(H, u_lfd)
        if _ref_terminal_weight(t + H, nom) > 0.0:
            if np.abs(np.diff(p.offsets[t : t + H + 1, 0])).max() > 5e-3:
                skipped += 1
                continue
            terminal += 1
            start = p.commands[t : t + H, 0]
        res = minimize(
            _ref_step_cost, start, args=(t, d_t, 0.4, nom, N, q, rinv, obs_pos),
            method="L-BFGS-B", bounds=[(lo, hi)] * H, options={"ftol": 1e-16, "gtol": 1e-12, "maxiter": 500},
        )  # fmt: skip
        assert abs(res.x[0] - u_lfd) < 1e-6, (t, res.x[0], u_lfd)
        # lfd's next offset follows the lag from its command
        assert p.offsets[t + 1, 0] == pytest.approx(0.4 * d_t + 0.6 * u_lfd, abs=1e-15)
        n_active += bounded and np.isclose(u_lfd, lo, atol=1e-12)
    assert not bounded or n_active >= 2
    assert skipped <= 1 and terminal >= 3, (skipped, terminal)


def test_3d_paths_and_a_frame_that_does_not_twist():
    nom = helix(400, 3.0)
    N = lfd.path_normals(nom)
    assert N.shape == (400, 3, 2)
    tan = np.gradient(nom, axis=0)
    tan /= np.linalg.norm(tan, axis=1, keepdims=True)
    gram = np.einsum("tpi,tpj->tij", N, N)
    np.testing.assert_allclose(gram, np.broadcast_to(np.eye(2), gram.shape), atol=1e-13)
    np.testing.assert_allclose(np.einsum("tpi,tp->ti", N, tan), 0.0, atol=1e-13)
    # discrete twist about the tangent, (r_{t+1}.s_t - s_{t+1}.r_t)/2 summed along the path: ~0 for
    # a rotation-minimising frame; the same measure on the Frenet frame gives its total twist,
    # torsion * length = b / sqrt(a^2 + b^2) * 3 = 1.114 rad
    def twist(r, s):
        return np.sum(0.5 * (np.sum(r[1:] * s[:-1], axis=1) - np.sum(s[1:] * r[:-1], axis=1)))

    acc = np.gradient(tan, axis=0)
    nf = acc - np.sum(acc * tan, axis=1, keepdims=True) * tan
    nf /= np.linalg.norm(nf, axis=1, keepdims=True)
    bf = np.cross(tan, nf)
    frenet = twist(nf[5:-5], bf[5:-5])
    expected = 0.02 / np.hypot(0.05, 0.02) * 3.0 * 389 / 399  # 389 of the 399 intervals
    assert abs(frenet) == pytest.approx(expected, rel=1e-3)
    assert abs(twist(N[:, :, 0], N[:, :, 1])) < 1e-4
    # a plan around an obstacle beside the helix moves away from it, in the normal planes
    o = nom[200] * [1.08, 1.08, 1.0]
    rw = lfd.Reward(Q=[200, 200, 200], R_inv={"cup": [3000, 3000, 3000]})
    p = lfd.plan(nom, [lfd.Obstacle(o, "cup")], rw)
    assert p.converged.all() and p.offsets.shape == (400, 2)
    assert min_distance(p.path, o) > min_distance(nom, o) + 0.004
    np.testing.assert_allclose(np.einsum("tp,tp->t", p.path - nom, tan), 0.0, atol=1e-6)


def test_plan_batch_equals_plan_in_order_for_any_thread_count():
    nom = curved(100)
    envs = [[marker(0.03 + 0.025 * i, 0.01 * (i - 2.5) / 2.5)] for i in range(6)]
    one = lfd.plan_batch(nom, envs, REWARD, n_threads=1)
    two = lfd.plan_batch(nom, envs, REWARD, n_threads=2)
    for env, a, b in zip(envs, one, two):
        ref = lfd.plan(nom, env, REWARD)
        np.testing.assert_array_equal(a.path, ref.path)
        np.testing.assert_array_equal(b.path, ref.path)
        np.testing.assert_array_equal(b.iterations, ref.iterations)
    # one nominal per environment
    noms = [curved(100) + [0.0, 0.001 * i] for i in range(6)]
    per = lfd.plan_batch(noms, envs, REWARD)
    np.testing.assert_array_equal(per[4].path, lfd.plan(noms[4], envs[4], REWARD).path)
    with pytest.raises(ValueError, match="nominal"):
        lfd.plan_batch(noms[:2], envs, REWARD)
    bad = list(envs)
    bad[3] = [lfd.Obstacle([0.1, 0.0], "cup")]
    with pytest.raises(ValueError, match=r"environments\[3\]"):
        lfd.plan_batch(nom, bad, REWARD)


def test_plan_batch_releases_the_gil():
    # No timing: with a switch interval of 100 s the interpreter never takes the GIL from a thread,
    # so the main thread, waiting for the worker to enter its calls, can run again before the
    # worker's last call returns only if a call releases the GIL. The worker's 200 calls are far
    # more than the main thread needs to be scheduled on any machine.
    nom = straight(300, 0.4)
    envs = [[marker(0.1 + 0.01 * i, 0.004)] for i in range(20)]
    n_calls = 200
    started = threading.Event()
    done = []

    def work():
        started.set()
        for _ in range(n_calls):
            if stop.is_set():
                break
            lfd.plan_batch(nom, envs, REWARD, n_threads=1)
            done.append(1)

    stop = threading.Event()
    th = threading.Thread(target=work)
    interval = sys.getswitchinterval()
    sys.setswitchinterval(100.0)
    try:
        th.start()
        started.wait()
        seen = len(done)
        stop.set()
    finally:
        sys.setswitchinterval(interval)
        th.join()
    # with the GIL held by every call, the main thread could run again only after all of them
    assert seen < n_calls, seen


def test_newton_and_lbfgs_solvers_agree():
    nom = curved(150)
    obs = [marker(0.06, 0.015), marker(0.15, -0.01)]
    for kw in [{}, {"d_bounds": (-0.005, 0.005)}]:
        a = lfd.plan(nom, obs, REWARD, lfd.MPC(**kw))
        b = lfd.plan(nom, obs, REWARD, lfd.MPC(solver="lbfgs", **kw))
        assert b.converged.all()
        np.testing.assert_allclose(a.path, b.path, rtol=0, atol=1e-9)


def test_user_dynamics():
    nom = straight(80, 0.2)
    mpc = lfd.MPC(A=[[0.3]], B=[[0.6]], u_max=0.02)
    p = lfd.plan(nom, [marker(0.08, 0.003)], REWARD, mpc)
    np.testing.assert_allclose(p.offsets[1:, 0], 0.3 * p.offsets[:-1, 0] + 0.6 * p.commands[:, 0], atol=1e-15)
    assert np.abs(p.commands).max() <= 0.02 and p.offsets.min() < -0.005


def test_mpc_serialisation():
    m = lfd.MPC(horizon=7, lag=0.3, u_max=0.02, d_bounds=(-0.01, [0.02]), tol=1e-9)
    assert lfd.MPC.from_dict(m.to_dict()) == m
    assert pickle.loads(pickle.dumps(m)) == m
    m2 = lfd.MPC(A=np.eye(2) * 0.5, B=np.eye(2))
    assert lfd.MPC.from_dict(m2.to_dict()) == m2
    assert "horizon=7" in repr(m)


def test_bad_input_names_the_argument():
    nom = straight(20, 0.2)
    with pytest.raises(ValueError, match="`obstacles`.*cup"):
        lfd.plan(nom, [lfd.Obstacle([0.1, 0.0], "cup")], REWARD)
    with pytest.raises(ValueError, match="`obstacles`"):
        lfd.plan(nom, [lfd.Obstacle([0.1, 0.0, 0.0], "marker")], REWARD)
    with pytest.raises(TypeError, match="`obstacles`"):
        lfd.plan(nom, [(0.1, 0.0)], REWARD)
    with pytest.raises(ValueError, match="`horizon`"):
        lfd.plan(nom, [], REWARD, lfd.MPC(horizon=0))
    with pytest.raises(TypeError, match="`horizon`"):
        lfd.plan(nom, [], REWARD, lfd.MPC(horizon=2.5))
    for lag in [1.0, -0.1, 1.5, float("nan")]:
        with pytest.raises(ValueError, match="`lag`"):
            lfd.plan(nom, [], REWARD, lfd.MPC(lag=lag))
    with pytest.raises(ValueError, match="`A`"):
        lfd.plan(nom, [], REWARD, lfd.MPC(A=[[1.0]], B=[[1.0]]))
    with pytest.raises(ValueError, match="`A`"):
        lfd.plan(nom, [], REWARD, lfd.MPC(A=[[0.0, -1.0], [1.0, 0.0]], B=np.eye(2)))
    with pytest.raises(ValueError, match="`B`"):
        lfd.plan(nom, [], REWARD, lfd.MPC(A=[[0.5]], B=[[0.0]]))
    with pytest.raises(ValueError, match="`B`"):
        lfd.plan(nom, [], REWARD, lfd.MPC(A=[[0.5]]))
    with pytest.raises(ValueError, match="`A`"):
        lfd.plan(nom, [], REWARD, lfd.MPC(A=np.eye(2) * 0.5, B=np.eye(2)))
    with pytest.raises(ValueError, match="`d_bounds`"):
        lfd.plan(nom, [], REWARD, lfd.MPC(A=[[0.5]], B=[[0.5]], d_bounds=(-0.01, 0.01)))
    with pytest.raises(ValueError, match="`d_bounds`"):
        lfd.plan(nom, [], REWARD, lfd.MPC(d_bounds=(0.01, 0.02)))
    for u in [0.0, -1.0, float("nan")]:
        with pytest.raises(ValueError, match="`u_max`"):
            lfd.plan(nom, [], REWARD, lfd.MPC(u_max=u))
    with pytest.raises(ValueError, match="`tol`"):
        lfd.plan(nom, [], REWARD, lfd.MPC(tol=0.0))
    with pytest.raises(ValueError, match="`solver`"):
        lfd.plan(nom, [], REWARD, lfd.MPC(solver="bfgs"))
    with pytest.raises(TypeError, match="`mpc`"):
        lfd.plan(nom, [], REWARD, mpc={"horizon": 3})
    with pytest.raises(TypeError, match="`reward`"):
        lfd.plan(nom, [], {"Q": [1, 1]})
    rep = nom.copy()
    rep[1] = rep[0]
    with pytest.raises(ValueError, match="`nominal`.*repeated"):
        lfd.plan(rep, [], REWARD)
    with pytest.raises(ValueError, match="`nominal`"):
        lfd.plan(np.zeros((20, 3)), [], REWARD)
    with pytest.raises(ValueError, match="`nominal`"):
        lfd.plan(np.zeros(20), [], REWARD)
    bad = nom.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="`nominal`"):
        lfd.plan(bad, [], REWARD)
