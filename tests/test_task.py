"""lfd.TaskModel: the three tiers together, persistence and errors."""

import json
import pickle

import numpy as np
import pytest

import lfd
import lfd.scenarios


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
    return demos, lfd.TaskModel(max_iter=5).fit(demos)


def test_mimic_and_imitate_tiers_equal_the_standalone_pieces(fitted):
    demos, m = fitted
    nom, cov = lfd.nominal_path(demos, n_components=4, exclude_radius=0.0, seed=0)
    np.testing.assert_array_equal(m.nominal_, nom)
    np.testing.assert_array_equal(m.nominal_cov_, cov)
    T = nom.shape[0]
    dmp = lfd.DMP().fit(nom, 1.0 / (T - 1))
    goal = m.goal_ + np.array([0.01, -0.02])
    y, _, _ = dmp.rollout(start=m.start_, goal=goal, duration=1.0, n_steps=T)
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
    assert data["format"] == "lfd-task-model" and data["version"] == 1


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
        lfd.TaskModel(n_components=0)
    with pytest.raises(ValueError, match="exclude_radius"):
        lfd.TaskModel(exclude_radius=-1.0)
    with pytest.raises(TypeError, match="mpc"):
        lfd.TaskModel(mpc="fast")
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
    sc = lfd.scenarios.corridor(seed=0)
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


def test_fit_reports_progress_and_a_false_callback_stops(corridor_model):
    sc, m = corridor_model
    assert len(m.report_["iterations"]) > 5
    seen = []
    model = lfd.TaskModel(mpc=sc.mpc, exclude_radius=0.03)
    model.fit(sc.train[:4], callback=lambda i, loss: seen.append(loss))
    assert len(seen) > 1 and seen[-1] <= seen[0]
    calls = []

    def stop_at_3(i, loss):
        calls.append(i)
        return i < 3

    stopped = lfd.TaskModel(mpc=sc.mpc).fit(sc.train[:4], callback=stop_at_3)
    assert calls == [1, 2, 3]
    assert len(stopped.report_["iterations"]) == 3  # stopped there, keeping the best point so far
    with pytest.raises(ZeroDivisionError):
        lfd.TaskModel(mpc=sc.mpc).fit(sc.train[:4], callback=lambda i, loss: 1 / 0)
