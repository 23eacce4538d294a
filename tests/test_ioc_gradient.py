"""lfd.IOC: exact gradient of the closed-loop loss, determinism, callback, interruption, bad input.

The cases are small synthetic versions of the paper's two experiments built directly on lfd.plan
with a known reward: a corridor (one class, walls) and a two-class sweep, plus a 3-D case.
"""

import _thread
import threading

import numpy as np
import pytest

import lfd
from conftest import sigint_raises

CORRIDOR_TRUTH = lfd.Reward(Q=[200.0, 200.0], R_inv={"marker": [475.8, 8576.3]})
SWEEP_TRUTH = lfd.Reward(Q=[150.0, 250.0], R_inv={"marker": [600.0, 6000.0], "cup": [2500.0, 20000.0]})


def _accept(p):
    return np.abs(np.diff(p.offsets, axis=0)).max() < 3e-3  # no side switch


def corridor(n, seed=0, walls=0.03, T=150):
    x = np.linspace(0.0, 0.2, T)
    nom = np.column_stack([x, 0.01 * np.sin(10 * x)])
    mpc = lfd.MPC(d_bounds=(-walls, walls))
    rng = np.random.default_rng(seed)
    demos = []
    while len(demos) < n:
        ox = rng.uniform(0.06, 0.14)
        oy = 0.01 * np.sin(10 * ox) + rng.choice([-1, 1]) * rng.uniform(0.004, 0.016)
        obs = [lfd.Obstacle([ox, oy], "marker")]
        p = lfd.plan(nom, obs, CORRIDOR_TRUTH, mpc)
        if _accept(p):
            demos.append(lfd.Demo(p.path, obs))
    return nom, demos, mpc


def sweep(n, seed=0, T=140):
    s = np.linspace(0.0, 1.0, T)
    nom = np.column_stack([0.25 * s, 0.04 * s * s])
    rng = np.random.default_rng(seed)
    demos = []
    while len(demos) < n:
        obs = []
        for j in range(1 + int(rng.integers(2))):
            u = rng.uniform(0.25, 0.75)
            cls = "marker" if (len(demos) + j) % 2 == 0 else "cup"
            side = rng.choice([-1, 1])
            obs.append(lfd.Obstacle([0.25 * u, 0.04 * u * u + side * rng.uniform(0.004, 0.014)], cls))
        p = lfd.plan(nom, obs, SWEEP_TRUTH)
        if _accept(p):
            demos.append(lfd.Demo(p.path, obs))
    return nom, demos, lfd.MPC()


def rel_err(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


@pytest.mark.parametrize("case", ["corridor", "corridor_walls_active", "sweep"])
def test_exact_gradient_equals_central_differences(case):
    if case == "sweep":
        nom, demos, mpc = sweep(5, seed=1)
        truth, classes = SWEEP_TRUTH, ["marker", "cup"]
    else:
        walls = 0.006 if case == "corridor_walls_active" else 0.03
        nom, demos, mpc = corridor(5, seed=2, walls=walls)
        truth, classes = CORRIDOR_TRUTH, ["marker"]
    if case == "corridor_walls_active":
        reach = [np.abs(lfd.plan(nom, d.obstacles, truth, mpc).offsets).max() for d in demos]
        assert min(reach) >= 0.006 - 1e-12  # every demo touches a wall
    rng = np.random.default_rng(3)
    ioc = lfd.IOC(classes, mpc=mpc)
    for _ in range(2):
        theta = truth.theta + rng.normal(0.0, 0.3, truth.theta.size)
        loss, g, jtj = ioc.loss(theta, demos, nom)
        loss_fd, g_fd, _ = ioc.loss(theta, demos, nom, gradient="fd")
        assert loss == loss_fd
        assert rel_err(g, g_fd) < 1e-4, (g, g_fd)
        # every component with a non-negligible gradient also matches on its own
        big = np.abs(g_fd) > 1e-3 * np.abs(g_fd).max()
        np.testing.assert_allclose(g[big], g_fd[big], rtol=1e-4)
        assert jtj.shape == (theta.size, theta.size)
        np.testing.assert_allclose(jtj, jtj.T, rtol=1e-12, atol=0)
        assert np.all(np.linalg.eigvalsh(jtj) > -1e-12 * np.abs(jtj).max())


def test_exact_gradient_in_3d():
    T = 120
    s = np.linspace(0.0, 2.0, T)
    nom = np.column_stack([0.06 * np.cos(s), 0.06 * np.sin(s), 0.03 * s])
    truth = lfd.Reward(Q=[200, 150, 250], R_inv={"cup": [3000, 2000, 4000]})
    demos = []
    for k, t_o in enumerate([40, 70, 95]):
        o = nom[t_o] * [1.1 if k % 2 else 0.92, 1.1 if k % 2 else 0.92, 1.0]
        obs = [lfd.Obstacle(o, "cup")]
        demos.append(lfd.Demo(lfd.plan(nom, obs, truth).path, obs))
    ioc = lfd.IOC(["cup"])
    theta = truth.theta + np.array([0.2, -0.3, 0.1, 0.3, -0.2, 0.25])
    _, g, _ = ioc.loss(theta, demos, nom)
    _, g_fd, _ = ioc.loss(theta, demos, nom, gradient="fd")
    assert rel_err(g, g_fd) < 1e-4, (g, g_fd)


def test_serial_and_parallel_fits_are_equal():
    nom, demos, mpc = corridor(6, seed=4)
    start = CORRIDOR_TRUTH.theta + np.log([3.0, 1 / 3, 3.0, 1 / 3])
    kw = dict(mpc=mpc, init=start, max_iter=15, n_starts=2, seed=5)
    one = lfd.IOC(["marker"], n_threads=1, **kw)
    two = lfd.IOC(["marker"], n_threads=2, **kw)
    r1, r2 = one.fit(demos, nom), two.fit(demos, nom)
    np.testing.assert_allclose(one.report_.theta, two.report_.theta, rtol=1e-9, atol=0)
    np.testing.assert_allclose(r1.R_inv["marker"], r2.R_inv["marker"], rtol=1e-9)
    np.testing.assert_array_equal(one.report_.loss_history, two.report_.loss_history)
    assert one.report_.n_forward == two.report_.n_forward


def test_noise_free_fit_recovers_the_truth_and_flags_poorly_determined_components():
    nom, demos, mpc = corridor(6, seed=6)
    start = CORRIDOR_TRUTH.theta + np.log([3.0, 1 / 3, 3.0, 1 / 3])  # off by a factor 3 each
    # the data term's own optimum: no prior
    ioc = lfd.IOC(["marker"], mpc=mpc, init=start, max_iter=200, prior_weight=0.0)
    r = ioc.fit(demos, nom)
    rep = ioc.report_
    n_coords = sum(d.points.size for d in demos)
    assert rep.loss / n_coords < 1e-14  # mean squared residual below 1e-8 mm^2
    truth = np.exp(CORRIDOR_TRUTH.theta)
    fitted = np.exp(rep.theta)
    well = rep.well_determined
    assert well.sum() >= 3 and not well[0]  # Q_x hardly matters on a path along x: flagged
    np.testing.assert_allclose(fitted[well], truth[well], rtol=1e-3)
    assert r.Q[1] == pytest.approx(200.0, rel=1e-3)
    # the report
    assert rep.components == ("Q[0]", "Q[1]", 'R_inv["marker"][0]', 'R_inv["marker"][1]')
    assert rep.termination and rep.wall_time > 0 and rep.n_iterations == len(rep.loss_history) > 3
    assert np.all(np.diff([it.n_forward for it in rep.iterations]) > 0)
    assert rep.loss_history[-1] < 1e-6 * rep.loss_history[0]
    assert np.all(np.diff(rep.gn_eigenvalues) <= 0)
    np.testing.assert_allclose(rep.gn_eigenvectors.T @ rep.gn_eigenvectors, np.eye(4), atol=1e-10)
    assert "flagged" in rep.summary()
    assert rep.status == "converged" and not rep.failed and rep.prior_loss == 0.0

    # the default weak prior around the start: the determined components move by < 1%, Q_x (the
    # least determined) has by far the largest prior share and stays near its start
    ioc_p = lfd.IOC(["marker"], mpc=mpc, init=start, max_iter=200)
    ioc_p.fit(demos, nom)
    rp = ioc_p.report_
    assert rp.prior_weight == 1e-6 and rp.prior_lambda == pytest.approx(1e-6 * np.ptp(nom, axis=0).max() ** 2)
    np.testing.assert_allclose(np.exp(rp.theta[1:]), fitted[1:], rtol=1e-2)
    assert rp.prior_share[0] > 100 * rp.prior_share[1:].max()
    assert abs(rp.theta[0] - start[0]) < 1.0
    np.testing.assert_array_equal(rp.prior_center, start)
    assert rp.prior_loss > 0 and "prior share" in rp.summary()


def test_default_start_comes_from_the_clearance():
    nom, demos, mpc = corridor(4, seed=7)
    ioc = lfd.IOC(["marker"], mpc=mpc)
    th = ioc.initial_theta(demos, nom)
    # isotropic: r = 3 / c^2 from the smallest obstacle-demo distance c; q = r e^-3
    c = min(np.min(np.linalg.norm(d.points - d.obstacles[0].position, axis=1)) for d in demos)
    np.testing.assert_allclose(th, np.log([3 / c**2 * np.exp(-3)] * 2 + [3 / c**2] * 2), rtol=1e-12)


def test_callback_is_called_every_iteration_and_can_stop_the_fit():
    nom, demos, mpc = corridor(4, seed=8)
    seen = []

    def cb(info):
        assert threading.current_thread() is threading.main_thread()
        seen.append(info)
        return info.iteration >= 3

    ioc = lfd.IOC(["marker"], mpc=mpc, max_iter=50, n_starts=3)
    ioc.fit(demos, nom, callback=cb)
    assert [s.iteration for s in seen] == [1, 2, 3]
    assert isinstance(seen[0], lfd._core.IocIteration) and seen[0].theta.shape == (4,)
    assert len(ioc.report_.starts) == 1 and ioc.report_.termination == "stopped by the callback"
    assert ioc.report_.status == "callback"
    assert ioc.report_.loss <= seen[-1].loss * (1 + 1e-12)

    def boom(info):
        raise RuntimeError("from the callback")

    with pytest.raises(RuntimeError, match="from the callback"):
        ioc.fit(demos, nom, callback=boom)
    with pytest.raises(TypeError, match="callback"):
        ioc.fit(demos, nom, callback=3)


def test_ctrl_c_interrupts_between_iterations():
    nom, demos, mpc = corridor(4, seed=9)
    ioc = lfd.IOC(["marker"], mpc=mpc, max_iter=100, n_starts=200, gtol=1e-30)
    timer = threading.Timer(0.2, _thread.interrupt_main)
    timer.start()
    try:
        with sigint_raises(), pytest.raises(KeyboardInterrupt):
            ioc.fit(demos, nom)
    finally:
        timer.cancel()


def test_bad_input_is_rejected_clearly():
    nom, demos, mpc = corridor(3, seed=10)
    ioc = lfd.IOC(["marker"], mpc=mpc)
    with pytest.raises(ValueError, match="`demos`.*empty"):
        ioc.fit([], nom)
    with pytest.raises(TypeError, match="`demos`"):
        ioc.fit(demos[0], nom)
    # a class asked for without any obstacle of it in the demos: not identifiable
    with pytest.raises(ValueError, match="`classes`.*cup.*not identifiable"):
        lfd.IOC(["marker", "cup"], mpc=mpc).fit(demos, nom)
    # an obstacle class that is not learnt
    other = demos + [lfd.Demo(demos[0].points, [lfd.Obstacle([0.1, 0.0], "cup")])]
    with pytest.raises(ValueError, match=r"demos\[3\].*cup"):
        ioc.fit(other, nom)
    # demos of another length than the nominal path
    short = demos + [lfd.Demo(demos[0].points[:-5], demos[0].obstacles)]
    with pytest.raises(ValueError, match=r"`demos\[3\]`"):
        ioc.fit(short, nom)
    # NaN in a demo: rejected by lfd.Demo, and by the core's fit for a core Demo of raw arrays
    bad = demos[0].points.copy()
    bad[5, 1] = np.nan
    with pytest.raises(ValueError, match="`points`"):
        lfd.Demo(bad, demos[0].obstacles)
    raw = [lfd._core.Demo(bad, np.array([demos[0].obstacles[0].position]), ["marker"])]
    with pytest.raises(ValueError, match=r"demos\[0\]"):
        lfd._core.ioc_fit(raw, [nom], lfd._core.IocParams(["marker"], mpc._params()))
    with pytest.raises(ValueError, match="`nominal`"):
        ioc.fit(demos, [nom, nom])
    with pytest.raises(ValueError, match="`init`"):
        lfd.IOC(["marker"], init=[0.0, 1.0]).fit(demos, nom)
    with pytest.raises(ValueError, match="`init`"):
        lfd.IOC(["marker"], init=lfd.Reward([1, 1], {"cup": [1, 1]})).fit(demos, nom)
    # settings are stored by __init__ and checked by fit (scikit-learn's contract)
    with pytest.raises(ValueError, match="`classes`"):
        lfd.IOC([]).fit(demos, nom)
    with pytest.raises(ValueError, match="`classes`"):
        lfd.IOC(["marker", "marker"]).fit(demos, nom)
    with pytest.raises(TypeError, match="`classes`"):
        lfd.IOC("marker").fit(demos, nom)
    with pytest.raises(ValueError, match="`n_starts`"):
        lfd.IOC(["marker"], n_starts=0).fit(demos, nom)
    with pytest.raises(ValueError, match="`gradient`"):
        lfd.IOC(["marker"], gradient="numeric").fit(demos, nom)
    with pytest.raises(ValueError, match="`first_step`"):
        lfd.IOC(["marker"], first_step=0.0).fit(demos, nom)
    with pytest.raises(TypeError, match="`mpc`"):
        lfd.IOC(["marker"], mpc={}).fit(demos, nom)


@pytest.mark.parametrize("name", ["corridor", "sweep"])
@pytest.mark.parametrize("noise", [0.0, 0.002])
def test_exact_gradient_on_the_scenarios(name, noise):
    """Issue 5, must-show 1 on lfd.paper.scenarios (training demos, true nominal, start off the truth)."""
    from lfd.paper import scenarios

    sc = getattr(scenarios, name)(0, noise=noise)
    ioc = lfd.IOC(list(sc.classes), mpc=sc.mpc)
    rng = np.random.default_rng(11)
    theta = sc.reward.theta + rng.normal(0.0, 0.3, sc.reward.theta.size)
    loss, g, _ = ioc.loss(theta, list(sc.train), sc.nominal)
    loss_fd, g_fd, _ = ioc.loss(theta, list(sc.train), sc.nominal, gradient="fd")
    assert loss == loss_fd > 0
    assert rel_err(g, g_fd) < 1e-4, (g, g_fd)
