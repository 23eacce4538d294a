"""lfd.TaskModel: the three tiers together, persistence and errors."""

import json
import pickle

import numpy as np
import pytest

import lfd
import lfd.paper.scenarios


def _demos(n=4, T=80, seed=0):
    """Demos of a gently curved 20 cm path with one marker each, plus small noise."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, T)
    base = np.column_stack([0.2 * s, 0.015 * np.sin(np.pi * s)])
    demos = []
    for i in range(n):
        pts = base + 0.0005 * rng.normal(size=base.shape)
        demos.append(lfd.Demo(pts, [lfd.Obstacle([0.05 + 0.03 * i, 0.0], "marker")]))
    return demos


@pytest.fixture(scope="module")
def fitted():
    demos = _demos()
    # refine_rounds=0: the paper's pipeline, whose tiers are compared with the standalone pieces
    # here (the refinement: test_task_refine.py)
    return demos, lfd.TaskModel(max_iter=5, refine_rounds=0).fit(demos)


def test_mimic_and_imitate_tiers_equal_the_standalone_pieces(fitted):
    demos, m = fitted
    nom, cov = lfd.nominal_path(demos, n_components=m.n_components_, exclude_radius=0.0, seed=0)
    assert m.n_components_ == 5  # the default (docs/model-selection.md)
    np.testing.assert_array_equal(m.nominal_, nom)
    np.testing.assert_array_equal(m.nominal_cov_, cov)
    T = nom.shape[0]
    # the TaskModel's DMP: the hybrid form, rolled out with the learnt start velocity
    dmp = lfd.DMP(formulation="hybrid").fit(nom, 1.0 / (T - 1))
    goal = m.goal_ + np.array([0.01, -0.02])
    y, _, _ = dmp.rollout(start=m.start_, goal=goal, duration=1.0, n_steps=T, start_velocity="learnt")
    np.testing.assert_allclose(m.nominal_for(goal=goal), y, rtol=0, atol=1e-14)
    # With its own start and goal the nominal is the GMR path itself, not the DMP's rollout.
    np.testing.assert_array_equal(m.nominal_for(), nom)
    assert m.classes_ == ("marker",)


def test_reproduce_is_the_mpc_plan_with_the_learnt_reward(fitted):
    _, m = fitted
    obs = [lfd.Obstacle([0.1, 0.012], "marker")]
    goal = m.goal_ + np.array([0.0, 0.01])
    expected = lfd.plan(m.nominal_for(goal=goal), obs, m.reward_, m.mpc).path
    np.testing.assert_array_equal(m.reproduce(goal=goal, obstacles=obs), expected)
    batch = m.reproduce_batch(m.start_, np.array([goal, m.goal_]), [obs, []])
    np.testing.assert_array_equal(batch[0], expected)
    np.testing.assert_array_equal(batch[1], lfd.plan(m.nominal_, [], m.reward_, m.mpc).path)


def test_score_follows_section_v(fitted):
    demos, m = fitted
    s = m.score(demos)
    for i, d in enumerate(demos):
        rep = m.reproduce(obstacles=d.obstacles)
        mse_r = np.mean(np.sum((rep - d.points) ** 2, axis=1))
        mse_av = np.mean(np.sum((m.nominal_ - d.points) ** 2, axis=1))
        assert s["mse_r"][i] == pytest.approx(mse_r, rel=1e-12)
        assert s["mse_av"][i] == pytest.approx(mse_av, rel=1e-12)
        assert s["pr"][i] == pytest.approx((mse_av - mse_r) / mse_av * 100, rel=1e-12)


def test_save_load_and_pickle_reproduce_bit_for_bit(fitted, tmp_path):
    _, m = fitted
    obs = [lfd.Obstacle([0.08, 0.01], "marker"), lfd.Obstacle([0.15, 0.02], "marker")]
    goal = m.goal_ + np.array([0.02, 0.01])
    ref = m.reproduce(goal=goal, obstacles=obs)
    path = tmp_path / "model.json"
    m.save(path)
    loaded = lfd.TaskModel.load(path)
    assert np.array_equal(loaded.reproduce(goal=goal, obstacles=obs), ref)
    assert loaded.reward_ == m.reward_
    assert loaded.report_ == m.report_
    assert np.array_equal(pickle.loads(pickle.dumps(m)).reproduce(goal=goal, obstacles=obs), ref)
    data = json.loads(path.read_text())
    assert data["format"] == "lfd-task-model" and data["version"] == 2  # version 2: issue 13


def test_corrupted_or_foreign_model_files(fitted, tmp_path):
    _, m = fitted
    good = json.loads(m.to_json())
    p = tmp_path / "m.json"
    p.write_text(m.to_json()[:-50])
    with pytest.raises(ValueError, match="not valid JSON"):
        lfd.TaskModel.load(p)
    bad = dict(good, version=7)
    p.write_text(json.dumps(bad))
    with pytest.raises(ValueError, match="version 7"):
        lfd.TaskModel.load(p)
    bad = dict(good, format="something-else")
    p.write_text(json.dumps(bad))
    with pytest.raises(ValueError, match="not an lfd task model"):
        lfd.TaskModel.load(p)
    bad = json.loads(m.to_json())
    bad["nominal"] = bad["nominal"][:-1]
    p.write_text(json.dumps(bad))
    with pytest.raises(ValueError, match="nominal"):
        lfd.TaskModel.load(p)
    bad = json.loads(m.to_json())
    del bad["dmp"]
    p.write_text(json.dumps(bad))
    with pytest.raises(ValueError, match="corrupted"):
        lfd.TaskModel.load(p)
    p.write_text(m.to_json())
    with pytest.raises(ValueError, match="classes"):
        lfd.TaskModel.load(p, classes=["marker", "cup"])
    assert lfd.TaskModel.load(p, classes=["marker"]).classes_ == ("marker",)
    with pytest.raises(FileNotFoundError):
        lfd.TaskModel.load(tmp_path / "missing.json")


def test_bad_arguments(fitted):
    demos, m = fitted
    with pytest.raises(ValueError, match="not fitted"):
        lfd.TaskModel().reproduce()
    with pytest.raises(ValueError, match="cup"):
        m.reproduce(obstacles=[lfd.Obstacle([0.1, 0.0], "cup")])
    with pytest.raises(ValueError, match="goal"):
        m.reproduce(goal=[0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="start"):
        m.nominal_for(start=[np.nan, 0.0])
    with pytest.raises(ValueError, match="demos"):
        lfd.TaskModel().fit([])
    with pytest.raises(TypeError, match="demos"):
        lfd.TaskModel().fit([np.zeros((10, 2))])
    with pytest.raises(ValueError, match="n_components"):
        lfd.TaskModel(n_components=0).fit(demos)  # the constructor only stores; fit checks
    with pytest.raises(ValueError, match="exclude_radius"):
        lfd.TaskModel(exclude_radius=-1.0).fit(demos)  # the constructor only stores; fit checks
    with pytest.raises(TypeError, match="mpc"):
        lfd.TaskModel(mpc="fast").fit(demos)  # the constructor only stores; fit checks
    with pytest.raises(ValueError, match="environments"):
        m.reproduce_batch(m.start_, m.goal_, [[lfd.Obstacle([0.1, 0.0], "cup")]])


def test_a_model_saved_in_python_plans_identically_in_rust(fitted, tmp_path):
    """The Rust core reads the Python-saved file and plans bit for bit the same path."""
    import os
    import shutil
    import subprocess

    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    if shutil.which("cargo") is None or not os.path.exists(os.path.join(root, "Cargo.toml")):
        pytest.skip("needs cargo and the source tree")
    _, m = fitted
    path = tmp_path / "model.json"
    m.save(path)
    goal = m.goal_ + np.array([0.01, 0.005])
    obs = [lfd.Obstacle([0.09, 0.01], "marker")]
    args = ["--goal", ",".join(repr(float(v)) for v in goal), "--obstacle", "marker:0.09,0.01"]
    out = subprocess.run(
        ["cargo", "run", "-q", "-p", "lfd-core", "--example", "reproduce", "--", str(path), *args],
        cwd=root, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    rust = np.array([[float(v) for v in line.split(",")] for line in out.stdout.strip().splitlines()])
    assert np.array_equal(rust, m.reproduce(goal=goal, obstacles=obs))


@pytest.fixture(scope="module")
def corridor_model():
    sc = lfd.paper.scenarios.corridor(seed=0)
    return sc, lfd.TaskModel(mpc=sc.mpc, exclude_radius=0.03).fit(sc.train)


def test_corridor_model_beats_the_nominal_path_on_unseen_environments(corridor_model):
    """Section V on the paper's first experiment: precision on the held-out test demos."""
    sc, m = corridor_model
    assert m.classes_ == ("marker",)
    test = m.score(sc.test)
    assert np.all(test["pr"] > 0), test["pr"]
    assert test["pr"].mean() > 50.0, test["pr"]
    # The reproduction error is a fraction of the nominal path's own error on every demo.
    assert np.all(test["mse_r"] < 0.5 * test["mse_av"])
    # The learnt response to the marker is within a factor 1.5 of the truth in the
    # well-determined component (across the path: y), the one the demos constrain.
    assert m.reward_.R_inv["marker"][1] == pytest.approx(sc.reward.R_inv["marker"][1], rel=0.5)


def test_fit_reports_progress_and_a_true_callback_stops(corridor_model):
    sc, m = corridor_model
    assert len(m.report_["iterations"]) > 5
    seen = []
    model = lfd.TaskModel(mpc=sc.mpc, exclude_radius=0.03)
    model.fit(sc.train[:4], callback=lambda i, loss: seen.append(loss))
    assert len(seen) > 1 and seen[-1] <= seen[0]
    calls = []

    def stop_at_3(i, loss):
        calls.append(i)
        return i >= 3

    stopped = lfd.TaskModel(mpc=sc.mpc).fit(sc.train[:4], callback=stop_at_3)
    assert calls == [1, 2, 3]
    assert len(stopped.report_["iterations"]) == 3  # stopped there, keeping the best point so far
    assert stopped.report_["status"] == "callback"
    with pytest.raises(ZeroDivisionError):
        lfd.TaskModel(mpc=sc.mpc).fit(sc.train[:4], callback=lambda i, loss: 1 / 0)


# --------------------------------------------------------------------------------------------------
# reproduce(duration=...): a timed trajectory


def test_timed_derivatives_are_exact_on_polynomials():
    """Velocities exact for quadratics, accelerations exact for cubics (the stencils' orders)."""
    from lfd.task import timed

    s = np.linspace(0.0, 1.0, 41)
    quad = np.column_stack([0.3 * s + 0.2 * s**2, -0.1 * s**2])
    tr = timed(quad, 2.5)
    t = tr.t
    np.testing.assert_allclose(t, np.linspace(0.0, 2.5, 41), rtol=0, atol=1e-15)
    assert t[-1] == 2.5
    # x(t) = 0.3 t / D + 0.2 (t / D)^2 ...
    np.testing.assert_allclose(tr.xd[:, 0], 0.3 / 2.5 + 0.4 * t / 2.5**2, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(tr.xd[:, 1], -0.2 * t / 2.5**2, rtol=1e-12, atol=1e-14)
    cubic = np.column_stack([s**3, 1.0 - 2.0 * s**3 + s])
    tr = timed(cubic, 1.0)
    np.testing.assert_allclose(tr.xdd[:, 0], 6 * s, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(tr.xdd[:, 1], -12 * s, rtol=1e-9, atol=1e-9)
    # The velocity stencils are numpy.gradient's second-order ones.
    np.testing.assert_allclose(tr.xd, np.gradient(cubic, tr.t, axis=0, edge_order=2), rtol=1e-12, atol=1e-12)


def test_reproduce_with_a_duration_returns_a_consistent_trajectory(fitted):
    _, m = fitted
    obs = [lfd.Obstacle([0.1, 0.012], "marker")]
    goal = m.goal_ + np.array([0.0, 0.005])
    path = m.reproduce(goal=goal, obstacles=obs)
    tr = m.reproduce(goal=goal, obstacles=obs, duration=4.0)
    assert isinstance(tr, lfd.Trajectory) and tr._fields == ("t", "x", "xd", "xdd")
    T = path.shape[0]
    np.testing.assert_array_equal(tr.x, path)
    np.testing.assert_allclose(tr.t, np.linspace(0.0, 4.0, T), rtol=0, atol=1e-14)
    # Velocities and accelerations are the finite differences of the planned path at t.
    scale = np.max(np.abs(tr.xd))
    want = np.gradient(path, tr.t, axis=0, edge_order=2)
    np.testing.assert_allclose(tr.xd, want, rtol=0, atol=1e-12 * scale)
    # Accelerations: differences of the segment velocities inside, linearly extrapolated at the ends.
    dt = 4.0 / (T - 1)
    seg = np.diff(path, axis=0) / dt
    ascale = np.max(np.abs(tr.xdd))
    np.testing.assert_allclose(tr.xdd[1:-1], np.diff(seg, axis=0) / dt, rtol=0, atol=1e-9 * ascale)
    np.testing.assert_allclose(tr.xdd[0], 2 * tr.xdd[1] - tr.xdd[2], rtol=0, atol=1e-9 * ascale)
    np.testing.assert_allclose(tr.xdd[-1], 2 * tr.xdd[-2] - tr.xdd[-3], rtol=0, atol=1e-9 * ascale)
    # Integrating the velocities (trapezoid) gives the positions back to O(dt^2) (measured 1.5e-3).
    from scipy.integrate import cumulative_trapezoid

    back = path[0] + cumulative_trapezoid(tr.xd, tr.t, axis=0, initial=0.0)
    assert np.abs(back - path).max() < 3e-3 * np.ptp(path, axis=0).max()
    # A duration D scales velocities by 1/D and accelerations by 1/D^2: exactly for powers of two.
    for d in (1.0, 0.5, 8.0):
        other = m.reproduce(goal=goal, obstacles=obs, duration=d)
        np.testing.assert_array_equal(other.xd * d, tr.xd * 4.0)
        np.testing.assert_array_equal(other.xdd * d**2, tr.xdd * 16.0)
    other = m.reproduce(goal=goal, obstacles=obs, duration=3.0)
    np.testing.assert_allclose(other.xd * 3.0, tr.xd * 4.0, rtol=1e-14, atol=1e-16)


def test_reproduce_duration_bad_values(fitted):
    _, m = fitted
    for bad in (0.0, -1.0, np.nan, np.inf):
        with pytest.raises(ValueError, match="duration"):
            m.reproduce(duration=bad)
    with pytest.raises(TypeError, match="duration"):
        m.reproduce(duration="2")
    with pytest.raises(ValueError, match="duration"):
        m.reproduce(duration=1.0, return_plan=True)


# --------------------------------------------------------------------------------------------------
# warnings


def _lfd_warnings(fn):
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = fn()
    return out, [str(w.message) for w in caught if issubclass(w.category, lfd.LfdWarning)]


def test_lfd_warning_is_a_user_warning():
    assert issubclass(lfd.LfdWarning, UserWarning)


def _coverage(fn):
    """``fn()`` and its coverage warnings (the goal-miss ones left out)."""
    out, w = _lfd_warnings(fn)
    return out, [x for x in w if "from its goal" not in x]


def test_reproduce_warns_for_a_start_or_goal_outside_the_demos(fitted):
    demos, m = fitted
    cov = m.coverage_
    np.testing.assert_array_equal(cov["starts"], [d.points[0] for d in demos])
    np.testing.assert_array_equal(cov["goals"], [d.points[-1] for d in demos])
    extent = np.ptp(m.nominal_, axis=0).max()
    centre = cov["goals"].mean(axis=0)
    spread = np.linalg.norm(cov["goals"] - centre, axis=1).max()
    limit = 3.0 * spread + 0.25 * extent
    _, w = _coverage(lambda: m.reproduce())
    assert w == []
    _, w = _coverage(lambda: m.reproduce(goal=centre + [0.0, 0.95 * limit]))
    assert w == []
    _, w = _coverage(lambda: m.reproduce(goal=centre + [0.0, 1.05 * limit]))
    assert len(w) == 1 and w[0].startswith("goal") and "beyond what they cover" in w[0]
    s_centre = cov["starts"].mean(axis=0)
    _, w = _coverage(lambda: m.reproduce(start=s_centre - [2 * extent, 0.0]))
    assert len(w) == 1 and w[0].startswith("start")
    _, w = _coverage(lambda: m.reproduce_batch(m.start_, [m.goal_, centre + [0.0, 2 * limit]], [[], []]))
    assert len(w) == 1 and w[0].startswith("goal 1 ")
    # A model loaded from a file without the coverage uses the nominal's own ends.
    data = json.loads(m.to_json())
    del data["coverage"]
    old = lfd.TaskModel.from_json(json.dumps(data))
    assert old.coverage_ is None
    _, w = _coverage(lambda: old.reproduce(goal=old.goal_ + [0.0, 0.26 * extent]))
    assert len(w) == 1 and w[0].startswith("goal")
    for back in (lfd.TaskModel.from_json(m.to_json()), pickle.loads(pickle.dumps(m))):
        for k in ("starts", "goals"):
            np.testing.assert_array_equal(back.coverage_[k], cov[k])


def test_reproduce_warns_when_the_path_misses_its_goal(fitted):
    """The core warns (``Plan.warnings``, the texts of the LfdWarnings); its threshold (0.1% of the
    path's extent) and text are tested at the threshold in the core (``task::warning_tests``)."""
    _, m = fitted
    goal = m.goal_ + np.array([0.01, 0.004])
    # The DMP reaches the goal (no warning); so does the plan around an obstacle next to the
    # goal, inside its response (the MPC's terminal cost), up to a residual far below 0.1% of the
    # extent: no warning either.
    path, w = _lfd_warnings(lambda: m.reproduce(goal=goal))
    assert np.linalg.norm(path[-1] - goal) <= 1e-3 * np.ptp(path, axis=0).max()
    assert not any("from its goal" in x for x in w)
    obstacles = [lfd.Obstacle(goal + [-0.004, 0.002], m.classes_[0])]
    path, w = _lfd_warnings(lambda: m.reproduce(goal=goal, obstacles=obstacles))
    miss = np.linalg.norm(path[-1] - goal)
    extent = np.ptp(path, axis=0).max()
    assert 0.0 < miss < 1e-4 * extent
    assert not any("from its goal" in x for x in w), (miss, extent, w)
    # The warnings are the plan's: a far goal's coverage text, raised once as an LfdWarning.
    far = m.goal_ + [0.0, 10.0 * extent]
    plan, w = _lfd_warnings(lambda: m.reproduce(goal=far, return_plan=True))
    assert plan.warnings == w and len(w) >= 1 and w[0].startswith("goal [")


# --------------------------------------------------------------------------------------------------
# n_components="auto"


def test_auto_components_pick_the_smallest_bic(fitted, tmp_path):
    from scipy.stats import multivariate_normal

    demos, _ = fitted
    m = lfd.TaskModel(n_components="auto", max_iter=2, refine_rounds=0).fit(demos)
    bic = m.bic_
    assert sorted(bic) == list(range(1, 11))
    k = m.n_components_
    assert k == min(bic, key=lambda j: (bic[j], j))
    # The nominal is the one of lfd.nominal_path with that K.
    nom = lfd.nominal_path(demos, n_components=k, seed=0)
    np.testing.assert_array_equal(m.nominal_, nom.mean)
    # BIC by hand (scipy densities, full covariances: K - 1 + K d + K d (d + 1) / 2 parameters).
    x = np.vstack([np.column_stack([np.linspace(0, 1, d.n_samples), d.points]) for d in demos])
    for j in (2, k):
        g = lfd.nominal_path(demos, n_components=j, seed=0).gmm
        dens = sum(
            w * multivariate_normal(mu, c).pdf(x) for w, mu, c in zip(g.weights_, g.means_, g.covariances_)
        )
        d = x.shape[1]
        n_par = j - 1 + j * d + j * d * (d + 1) / 2
        assert bic[j] == pytest.approx(-2 * np.log(dens).sum() + n_par * np.log(x.shape[0]), rel=1e-9)
    # Saved and loaded: still "auto", with the same K and nominal.
    m.save(tmp_path / "auto.json")
    back = lfd.TaskModel.load(tmp_path / "auto.json")
    assert back.n_components == "auto" and back.n_components_ == k and back.bic_ == bic
    np.testing.assert_array_equal(back.nominal_, m.nominal_)
    with pytest.raises(ValueError, match="n_components"):
        lfd.TaskModel(n_components="many").fit(demos)  # the constructor only stores; fit checks
    with pytest.raises(TypeError, match="n_components"):
        lfd.TaskModel(n_components=2.5).fit(demos)  # the constructor only stores; fit checks


def test_timed_and_select_bad_input():
    from lfd.task import select_n_components, timed

    tr = timed(np.array([[0.0, 0.0], [1.0, 1.0], [4.0, 2.0]]), 2.0)  # T = 3: one second difference
    np.testing.assert_allclose(tr.xdd, [[2.0, 0.0]] * 3)
    np.testing.assert_allclose(tr.xd, [[0.0, 1.0], [2.0, 1.0], [4.0, 1.0]])
    with pytest.raises(ValueError, match="x"):
        timed(np.zeros((2, 2)), 1.0)
    demos = _demos()
    with pytest.raises(ValueError, match="exclude_radius"):
        select_n_components(demos, exclude_radius=-1.0)
    with pytest.raises(ValueError, match="n_samples"):
        select_n_components(demos, n_samples=1)
    with pytest.raises(TypeError, match="demos"):
        select_n_components([np.zeros((5, 2))])
    with pytest.raises(ValueError, match="candidates"):
        select_n_components(demos, candidates=[0])


def test_soft_exclusion_down_weights_points_near_obstacles(fitted, tmp_path):
    demos, hard = fitted
    r = 0.03
    m = lfd.TaskModel(exclude_radius=r, soft_exclusion=True, max_iter=2, refine_rounds=0).fit(demos)
    # The nominal is GMR of the mixture fitted with weights 1 - exp(-d^2 / r^2) (computed here).
    T = demos[0].n_samples
    t = np.linspace(0.0, 1.0, T)
    x = np.vstack([np.column_stack([t, d.points]) for d in demos])
    d2 = [np.min([np.sum((d.points - o.position) ** 2, axis=1) for o in d.obstacles], axis=0) for d in demos]
    w = np.concatenate([1 - np.exp(-v / r**2) for v in d2])
    assert 0.0 < w.min() < 0.5 and w.max() <= 1.0
    gm = lfd.GaussianMixture(m.n_components_, seed=0).fit(x, sample_weight=w)
    mean, _ = gm.regress(t[:, None], in_dims=(0,))
    np.testing.assert_allclose(m.nominal_, mean, rtol=0, atol=1e-10)
    hard_r = lfd.TaskModel(exclude_radius=r, max_iter=2, refine_rounds=0).fit(demos)
    assert np.abs(m.nominal_ - hard_r.nominal_).max() > 1e-6
    # Saved and loaded with the setting; a file written before the setting existed loads as hard.
    m.save(tmp_path / "soft.json")
    back = lfd.TaskModel.load(tmp_path / "soft.json")
    assert back.soft_exclusion and "soft_exclusion=True" in repr(back)
    np.testing.assert_array_equal(back.nominal_, m.nominal_)
    data = json.loads(hard.to_json())
    assert data["params"].pop("soft_exclusion") is False
    old = lfd.TaskModel.from_json(json.dumps(data))
    assert not old.soft_exclusion
    np.testing.assert_array_equal(old.reproduce(), hard.reproduce())
    with pytest.raises(TypeError, match="soft_exclusion"):
        lfd.TaskModel(soft_exclusion="yes").fit(demos)  # the constructor only stores; fit checks
