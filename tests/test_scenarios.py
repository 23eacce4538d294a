"""lfd.paper.scenarios: the generators of the paper's two experiments, checked against the model
that made them."""

from functools import lru_cache

import numpy as np
import pytest

import lfd
from lfd.paper import scenarios


@lru_cache(maxsize=None)
def _scen(name, seed=0, noise=0.002, mismatch=False):
    return getattr(scenarios, name)(seed, noise=noise, mismatch=mismatch)


def _offsets(path, nominal):
    """Signed offset along the left normal (2-D) of each point of a path from its nominal."""
    n = np.asarray(lfd.path_normals(nominal))[:, :, 0]
    return np.sum((path - nominal) * n, axis=1)


def _side(point, nominal):
    """Signed normal offset of a point from the nearest sample of the nominal path."""
    n = np.asarray(lfd.path_normals(nominal))[:, :, 0]
    k = int(np.argmin(np.linalg.norm(nominal - point, axis=1)))
    return float((point - nominal[k]) @ n[k])


def _nominals(sc):
    return [sc.nominal] * len(sc.train) + list(sc.test_nominals)


@pytest.mark.parametrize("name", ["corridor", "sweep"])
def test_sizes_classes_and_truth(name):
    sc = _scen(name)
    assert len(sc.train) == 8 and len(sc.test) == 4
    T = sc.n_samples
    assert 100 <= T <= 200
    assert all(d.points.shape == (T, 2) for d in sc.train + sc.test)
    assert sc.nominal.shape == (T, 2) and len(sc.test_nominals) == 4
    np.testing.assert_array_equal(sc.nominal[0], sc.start)
    assert sc.reward is not None and list(sc.reward.classes) == list(sc.classes)
    if name == "corridor":
        assert sc.classes == ("marker",)
        np.testing.assert_allclose(np.diag(np.atleast_2d(sc.reward.Q)) if np.ndim(sc.reward.Q) == 2
                                   else sc.reward.Q, [200.0, 200.0])  # fmt: skip
        np.testing.assert_allclose(np.ravel(sc.reward.R_inv["marker"])[[0, -1]], [475.8, 8576.3])
        assert all(len(d.obstacles) == 1 and d.obstacles[0].cls == "marker" for d in sc.train + sc.test)
        # about 20 cm along x, gently curved, from the start to the goal
        ext = np.ptp(sc.nominal, axis=0)
        assert 0.2 <= ext[0] <= 0.3 and ext[1] <= 0.01
        for tn in sc.test_nominals:
            np.testing.assert_array_equal(tn, sc.nominal)
    else:
        assert sc.classes == ("marker", "cup")
        counts = {"train": {"marker": 0, "cup": 0}, "test": {"marker": 0, "cup": 0}}
        for which, demos in (("train", sc.train), ("test", sc.test)):
            for d in demos:
                assert len(d.obstacles) in (1, 2)
                for o in d.obstacles:
                    counts[which][o.cls] += 1
        assert min(counts["train"].values()) >= 3 and min(counts["test"].values()) >= 1, counts
        assert any(len(d.obstacles) == 2 for d in sc.train)
        # the test dustpans moved (by at least 5 mm), the training goal did not
        for g, tn in zip(sc.test_goals, sc.test_nominals):
            assert np.linalg.norm(g - sc.goal) > 5e-3
            np.testing.assert_allclose(tn, scenarios.goal_scaled(sc.nominal, g), rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", ["corridor", "sweep"])
def test_noise_free_demos_are_the_true_model_paths(name):
    sc = _scen(name, noise=0.0)
    envs = sc.environments("train") + sc.environments("test")
    plans = lfd.plan_batch(_nominals(sc), envs, sc.reward, sc.mpc)
    for d, p, c in zip(sc.train + sc.test, plans, sc.train_paths + sc.test_paths):
        np.testing.assert_array_equal(d.points, c)
        np.testing.assert_allclose(d.points, p.path, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["corridor", "sweep"])
def test_deterministic_and_layouts_independent_of_noise(name):
    a = _scen(name)
    b = getattr(scenarios, name)(0)
    for x, y in zip(a.train + a.test, b.train + b.test):
        np.testing.assert_array_equal(x.points, y.points)
        assert list(x.obstacles) == list(y.obstacles)
    clean = _scen(name, noise=0.0)
    mis = _scen(name, mismatch=True)
    other = _scen(name, seed=1)
    for x, y, z in zip(a.train + a.test, clean.train + clean.test, mis.train + mis.test):
        assert list(x.obstacles) == list(y.obstacles) == list(z.obstacles)
    assert [list(d.obstacles) for d in other.train] != [list(d.obstacles) for d in a.train]


@pytest.mark.parametrize("name", ["corridor", "sweep"])
def test_human_like_noise(name):
    sc = _scen(name)
    meta = sc.metadata
    T = sc.n_samples
    for k, (d, c) in enumerate(zip(sc.train + sc.test, sc.train_paths + sc.test_paths)):
        e = d.points - c
        off = meta["demo_offsets"][k]
        # the whole-demo offset is the mean error (the smooth part has zero mean per coordinate)
        np.testing.assert_allclose(e.mean(axis=0), off, rtol=0, atol=1e-15)
        smooth = e - off
        rms = np.sqrt(np.mean(np.sum(smooth**2, axis=1)))
        np.testing.assert_allclose(rms, meta["noise_rms"][k], rtol=1e-12)
        assert 1e-3 <= meta["noise_rms"][k] <= 3e-3
        # equal share per coordinate; a small offset of the whole demo
        np.testing.assert_allclose(np.sqrt(np.mean(smooth**2, axis=0)), rms / np.sqrt(2), rtol=1e-12)
        assert np.all(np.abs(off) < 2.5e-3)
        # time-correlated: the lag-1 autocorrelation of each coordinate is close to 1
        for j in range(2):
            s = smooth[:, j]
            assert np.corrcoef(s[:-1], s[1:])[0, 1] > 0.95
        assert T == d.points.shape[0]


def test_corridor_marker_deflects_substantially_and_returns():
    sc = _scen("corridor", noise=0.0)
    lo, hi = sc.metadata["walls"]
    x_obs = []
    for d, c in zip(sc.train + sc.test, sc.train_paths + sc.test_paths):
        off = _offsets(c, sc.nominal)
        o = d.obstacles[0].position
        x_obs.append(o[0])
        # substantial: 9 to 20 mm, away from the obstacle (the side it is not on)
        side = np.sign(_side(o, sc.nominal))
        k = int(np.argmax(np.abs(off)))
        assert 9e-3 <= abs(off[k]) <= 20e-3 + 1e-12
        assert np.sign(off[k]) == -side
        # the deflection is wide: more than 1 mm over at least 6 cm either side of the marker ...
        wide = sc.nominal[np.abs(off) > 1e-3, 0]
        assert wide.min() < o[0] - 0.06 and wide.max() > o[0] + 0.06
        # ... and the path is back on the nominal before the end, and starts without a kink
        assert np.linalg.norm(c[-1] - sc.nominal[-1]) <= 0.25e-3
        assert np.max(np.abs(off[:5])) < 1e-3
        # within the walls (offset bounds) and no side switch (no jump of several mm in one step)
        assert off.min() >= lo - 1e-12 and off.max() <= hi + 1e-12
        # (the acceptance allows jumps up to 5 mm; the corridor's paths stay far below)
        assert np.max(np.abs(np.diff(off))) <= 2.5e-3


def test_corridor_influence_radius_closed_form():
    # the paper's "up to about 9 cm along x": for an obstacle on a straight path the nominal point
    # stops being a minimum of the cost along the normal where 2 q_y < 2 r_y exp(-r_x dx^2)
    q_y, (r_x, r_y) = scenarios.CORRIDOR_Q[1], scenarios.CORRIDOR_R_INV["marker"]
    radius = np.sqrt(np.log(r_y / q_y) / r_x)
    assert 0.085 < radius < 0.092
    reward = lfd.Reward(Q=list(scenarios.CORRIDOR_Q), R_inv=scenarios.CORRIDOR_R_INV)
    obs = [lfd.Obstacle([0.0, 0.0], "marker")]
    for dx, sign in ((radius - 2e-3, -1.0), (radius + 2e-3, 1.0)):
        hess = np.asarray(reward.hessian(np.array([dx, 0.0]), np.array([dx, 0.0]), obs))
        # the second derivative of the reward along y: negative (a maximum) only outside the radius
        assert np.sign(-hess[1, 1]) == sign


def test_sweep_cup_passes_closer_than_marker():
    sc = _scen("sweep", noise=0.0)
    clear = {"marker": [], "cup": []}
    for d, c in zip(sc.train + sc.test, sc.train_paths + sc.test_paths):
        for o in d.obstacles:
            clear[o.cls].append(np.min(np.linalg.norm(c - o.position, axis=1)))
    assert max(clear["cup"]) < min(clear["marker"]), clear
    for c, nom in zip(sc.train_paths + sc.test_paths, _nominals(sc)):
        dev = np.linalg.norm(c - nom, axis=1)
        assert 5e-3 <= dev.max() <= 0.06
        assert dev[-1] <= 0.25e-3 and dev[:5].max() < 1e-3
        assert np.max(np.abs(np.diff(_offsets(c, nom)))) <= sc.metadata["acceptance"]["jump_tol"]


@pytest.mark.parametrize("name", ["corridor", "sweep"])
def test_accepted_sides_are_stable(name):
    # moving every obstacle by 1 mm either way along the normal moves the path by less than 4 mm
    sc = _scen(name, noise=0.0)
    noms = _nominals(sc)
    envs, bases, ref = [], [], []
    for d, c, nom in zip(sc.train + sc.test, sc.train_paths + sc.test_paths, noms):
        n = np.asarray(lfd.path_normals(nom))[:, :, 0]
        for delta in (1e-3, -1e-3):
            moved = []
            for o in d.obstacles:
                k = int(np.argmin(np.linalg.norm(nom - o.position, axis=1)))
                moved.append(lfd.Obstacle(o.position + delta * n[k], o.cls))
            envs.append(moved)
            bases.append(nom)
            ref.append(c)
    plans = lfd.plan_batch(bases, envs, sc.reward, sc.mpc)
    for p, c in zip(plans, ref):
        assert np.max(np.linalg.norm(p.path - c, axis=1)) < 4e-3


@pytest.mark.parametrize("name", ["corridor", "sweep"])
def test_mismatch_demos_are_class_specific_detours(name):
    sc = _scen(name, noise=0.0, mismatch=True)
    model = _scen(name, noise=0.0)
    assert sc.reward is None and sc.metadata["mismatch"]
    table = scenarios.CORRIDOR_DETOUR if name == "corridor" else scenarios.SWEEP_DETOUR
    for d, c, m, nom in zip(sc.train + sc.test, sc.train_paths + sc.test_paths,
                            model.train_paths + model.test_paths, _nominals(sc)):  # fmt: skip
        # not the model's path
        assert np.max(np.linalg.norm(c - m, axis=1)) > 1e-3
        np.testing.assert_array_equal(c[0], nom[0])
        # passes each obstacle at its class's clearance (unless the obstacle is already that far)
        for o in d.obstacles:
            clearance = table[o.cls][0]
            k = int(np.argmin(np.linalg.norm(nom - o.position, axis=1)))
            dist = np.linalg.norm(c[k] - o.position)
            far = np.linalg.norm(nom[k] - o.position)
            assert dist >= min(clearance, far) - 1.5e-3


def test_goal_scaled_is_what_a_2002_dmp_does():
    pydmps = pytest.importorskip("pydmps")
    sc = _scen("sweep", noise=0.0)
    T = sc.n_samples
    dmp = pydmps.dmp_discrete.DMPs_discrete(n_dmps=2, n_bfs=50, dt=1.0 / T)
    dmp.imitate_path(y_des=sc.nominal.T.copy())
    y0, _, _ = dmp.rollout(timesteps=T)
    ends = (sc.nominal[:1], sc.nominal[-1:])  # the DMP's start and goal
    for g in sc.test_goals:
        dmp.reset_state()
        dmp.goal = np.array(g, dtype=float)
        y, _, _ = dmp.rollout(timesteps=T)
        # the DMP's rollout to the new goal is its own reproduction scaled from its start and goal
        scaled = scenarios.goal_scaled(np.vstack([ends[0], y0, ends[1]]), g)[1:-1]
        np.testing.assert_allclose(y, scaled, rtol=0, atol=1e-12)
    np.testing.assert_allclose(scenarios.goal_scaled(sc.nominal, sc.goal), sc.nominal, rtol=0, atol=1e-15)


def test_bad_input():
    with pytest.raises(ValueError, match="seed"):
        scenarios.corridor(-1)
    with pytest.raises(ValueError, match="seed"):
        scenarios.corridor(1.5)
    with pytest.raises(ValueError, match="n_samples"):
        scenarios.corridor(n_samples=20)
    with pytest.raises(ValueError, match="noise"):
        scenarios.sweep(noise=-1e-3)
    with pytest.raises(ValueError, match="noise"):
        scenarios.sweep(noise=float("nan"))
    with pytest.raises(ValueError, match="n_train"):
        scenarios.sweep(n_train=0)
    with pytest.raises(ValueError, match="goal"):
        scenarios.sweep(goal=(0.4, 0.0))
    with pytest.raises(ValueError, match="walls"):
        scenarios.corridor(walls=0.0)
    with pytest.raises(ValueError, match="which"):
        _scen("corridor").environments("validation")
    with pytest.raises(ValueError, match="path"):
        scenarios.goal_scaled(np.zeros((5, 2)), [1.0, 1.0])
