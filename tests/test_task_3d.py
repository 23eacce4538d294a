"""3-D end to end (issue 9): the reach3d scenario, a TaskModel fitted on it, the CLI on a 3-D task
file, and a seeded fuzz of the planner around random obstacles near 2-D and 3-D paths."""

import numpy as np
import pytest

import lfd
from lfd import io
from lfd.paper import scenarios
from test_cli import run


@pytest.fixture(scope="module")
def reach():
    return scenarios.reach3d(0)


@pytest.fixture(scope="module")
def model(reach):
    return lfd.TaskModel(mpc=reach.mpc, exclude_radius=0.03, seed=0).fit(list(reach.train))


def test_reach3d_demos_are_3d_of_different_lengths_with_xy_detours(reach):
    lengths = [d.n_samples for d in reach.train + reach.test]
    assert len(set(lengths)) > 1
    assert all(90 <= n <= 150 for n in lengths)
    assert reach.nominal.shape == (120, 3)
    for d, clean in zip(reach.train + reach.test, reach.train_paths + reach.test_paths):
        assert d.points.shape == clean.shape and d.dim == 3
        (marker,) = d.obstacles
        # the marker sits at the height of the nominal path where it is closest in xy
        k = int(np.argmin(np.linalg.norm(reach.nominal[:, :2] - marker.position[:2], axis=1)))
        assert abs(marker.position[2] - reach.nominal[k, 2]) < 2e-3
        # the clean path detours in xy (mm to cm) and hardly in z
        nom = reach.nominal
        t = np.linspace(0, 1, clean.shape[0])
        nom_d = np.column_stack([np.interp(t, np.linspace(0, 1, 120), nom[:, j]) for j in range(3)])
        dev = clean - nom_d
        assert np.max(np.linalg.norm(dev[:, :2], axis=1)) > 5e-3
        assert np.max(np.abs(dev[:, 2])) < 0.5 * np.max(np.linalg.norm(dev[:, :2], axis=1))
    # deterministic
    again = scenarios.reach3d(0)
    np.testing.assert_array_equal(again.train[3].points, reach.train[3].points)


@pytest.mark.parametrize("n_train", [5, 8])
def test_fitted_3d_weights_stay_sensible(n_train):
    # seed 0 with 5 demos drove Q_z to 1e9 and R_inv_x to 3e-5 without the prior
    sc = scenarios.reach3d(0, n_train=n_train)
    m = lfd.TaskModel(mpc=sc.mpc, exclude_radius=0.03, seed=0).fit(list(sc.train))
    rep = m.report_
    w = np.exp(rep["theta"])
    assert np.all(np.isfinite(w)) and np.all((w >= 1e-6) & (w <= 1e9)), w
    assert rep["status"] in ("converged", "max_iterations", "line_search_failed"), rep["termination"]
    assert len(rep["prior_share"]) == 6 and all(0.0 <= s <= 1.0 for s in rep["prior_share"])


def test_3d_test_mse_r_is_within_a_few_times_the_noise_floor(reach, model):
    pairs = zip(reach.test, reach.test_paths)
    floor = np.mean([np.mean(np.sum((d.points - c) ** 2, axis=1)) for d, c in pairs])
    mse_r = float(np.mean(model.score(list(reach.test))["mse_r"]))
    # measured 14.2 mm^2 against a floor of 6.5 mm^2 (seed 0)
    assert np.isfinite(mse_r) and mse_r < 5.0 * floor, (mse_r, floor)


def _near(path, rng, n, radius):
    """n points within `radius` of random samples of `path`."""
    idx = rng.integers(0, path.shape[0], size=n)
    v = rng.standard_normal((n, path.shape[1]))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return path[idx] + v * rng.uniform(0.0, radius, size=(n, 1))


def test_reproduce_around_100_markers_near_the_3d_path_never_panics(model):
    rng = np.random.default_rng(0)
    path = model.nominal_
    markers = _near(path, rng, 100, 0.01)
    envs = [[lfd.Obstacle(m, "marker")] for m in markers]
    out = model.reproduce_batch(model.start_, model.goal_, envs)
    assert len(out) == 100
    for p in out:
        assert p.shape == path.shape and np.all(np.isfinite(p))
    for m in markers[:5]:  # the single call too
        assert np.all(np.isfinite(model.reproduce(obstacles=[lfd.Obstacle(m, "marker")])))


@pytest.mark.parametrize("dim", [2, 3])
def test_fuzz_planning_around_random_obstacles_near_paths(dim):
    # random obstacles (1 to 3, up to 1 cm from the path), random horizons and tight tolerances,
    # the settings of the short-horizon panic fixed in the planner
    rng = np.random.default_rng(100 + dim)
    h = scenarios.time_profile(60)
    nominal = np.column_stack([0.3 * h, 0.08 * h**2, 0.1 * h][:dim])
    reward = lfd.Reward(Q=[200.0] * dim, R_inv={"marker": [500.0, 700.0, 600.0][:dim]})
    for case in range(40):
        k = int(rng.integers(1, 4))
        obs = [lfd.Obstacle(o, "marker") for o in _near(nominal, rng, k, 0.01)]
        mpc = lfd.MPC(horizon=int(rng.integers(1, 15)), tol=float(10.0 ** rng.uniform(-14, -6)))
        plan = lfd.plan(nominal, obs, reward, mpc)
        assert np.all(np.isfinite(plan.path)), case
        assert plan.path.shape == nominal.shape


def _xyz(path):
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return data[:, [header.index(c) for c in "xyz"]]


def test_cli_fit_and_reproduce_a_3d_task(tmp_path, reach):
    io.save_demos(tmp_path / "demos.json", reach.train)
    res = run("fit", tmp_path / "demos.json", "-o", tmp_path / "model.json", "--exclude-radius", "0.03")
    assert res.returncode == 0, res.stderr
    assert "warning" not in res.stderr
    m = lfd.TaskModel.load(tmp_path / "model.json")
    assert m.nominal_.shape[1] == 3
    model_file, out = tmp_path / "model.json", tmp_path / "path.csv"
    res = run("reproduce", model_file, "--obstacle", "marker:0.15,0.03,0.05", "-o", out)
    assert res.returncode == 0, res.stderr
    want = m.reproduce(obstacles=[lfd.Obstacle([0.15, 0.03, 0.05], "marker")])
    np.testing.assert_array_equal(_xyz(tmp_path / "path.csv"), want)


def test_single_demo_fit_reports_no_internal_message(tmp_path):
    sc = scenarios.corridor(0)
    m = lfd.TaskModel(mpc=sc.mpc, exclude_radius=0.03, seed=0).fit([sc.train[2]])
    rep = m.report_
    w = np.exp(rep["theta"])
    assert np.all((w >= 1e-6) & (w <= 1e9)), w
    assert "NaN" not in rep["termination"] and "clean or drop" not in rep["termination"]
    io.save_demos(tmp_path / "one.json", [sc.train[2]])
    res = run("fit", tmp_path / "one.json", "-o", tmp_path / "m.json", "--walls", "0.02")
    assert res.returncode == 0, res.stderr
    assert "NaN" not in res.stdout + res.stderr
