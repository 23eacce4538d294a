"""Issue 10, the compiled core's side: corrupted model files, panics, allocation failures,
thread and horizon caps, ints out of range and finite results far from the data.

The memory-limit cases run in a subprocess. Ctrl-C: tests/test_ctrl_c.py.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import lfd
from lfd import _core

# ---- model files ----------------------------------------------------------------------------


def _demos(n=3, T=40, seed=0):
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, T)
    base = np.column_stack([0.2 * s, 0.015 * np.sin(np.pi * s)])
    return [
        lfd.Demo(
            base + 0.0005 * rng.normal(size=base.shape), [lfd.Obstacle([0.05 + 0.03 * i, 0.0], "marker")]
        )
        for i in range(n)
    ]


@pytest.fixture(scope="module")
def model_json():
    return lfd.TaskModel(max_iter=2).fit(_demos()).to_json()


def _edit(s, path, value):
    d = json.loads(s)
    node = d
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return json.dumps(d)


@pytest.mark.parametrize(
    "path, value, field",
    [
        (("params", "mpc", "horizon"), 0, "horizon"),
        (("params", "mpc", "horizon"), 10_001, "horizon"),
        (("params", "mpc", "tol"), -1.0, "tol"),
        (("params", "mpc", "d_bounds"), [[0.02], [-0.02]], "d_bounds"),
        (("params", "mpc", "dynamics"), {"Lag": 1.0}, "lag"),
        (("params", "mpc", "max_iter"), 0, "max_iter"),
        (("params", "max_iter"), 0, "max_iter"),
        (("params", "n_components"), 0, "n_components"),
        (("params", "n_threads"), 100_000, "n_threads"),
        (("nominal_cov", 2), [[1e-4, 0.0], [0.0, -1e-4]], "nominal_cov"),
    ],
)
def test_corrupted_params_are_refused_naming_the_field(model_json, tmp_path, path, value, field):
    bad = _edit(model_json, path, value)
    with pytest.raises(ValueError, match=field):
        lfd.TaskModel.from_json(bad)
    f = tmp_path / "model.json"
    f.write_text(bad)
    with pytest.raises(ValueError, match="model.json") as e:
        lfd.TaskModel.load(f)
    assert field in str(e.value)


def test_a_valid_edit_is_read_through_the_same_checks(model_json):
    core = _core.TaskModelCore.from_json(_edit(model_json, ("params", "mpc", "horizon"), 3))
    assert json.loads(core.to_json())["params"]["mpc"]["horizon"] == 3


# ---- caps and ints out of range ---------------------------------------------------------------


def test_thread_count_is_capped():
    X = np.random.default_rng(0).normal(size=(50, 2))
    with pytest.raises(ValueError, match="n_threads"):
        lfd.GaussianMixture(2, n_threads=10_000).fit(X)
    g = lfd.GaussianMixture(2, seed=0, n_threads=2).fit(X)
    with pytest.raises(ValueError, match="n_threads"):
        _core.GmmParams(2, n_threads=257)
    assert g.converged_


def test_horizon_is_capped():
    with pytest.raises(ValueError, match="horizon"):
        lfd.MPC(horizon=10_000)._params()
    lfd.MPC(horizon=1000)._params()


@pytest.mark.parametrize("big", [2**64, 2**70, -1])
def test_ints_out_of_range_are_value_errors_at_the_binding(big):
    X = np.random.default_rng(0).normal(size=(50, 2))
    g = lfd.GaussianMixture(2, seed=0).fit(X)
    m = g._mix
    calls = [
        (
            "max_iter",
            lambda: _core.GmmParams(2, max_iter=big),
        ),
        (
            "seed",
            lambda: _core.GmmParams(2, seed=big),
        ),
        (
            "n_components",
            lambda: _core.GmmParams(big),
        ),
        ("n_samples", lambda: _core.NominalParams(2, n_samples=big)),
    ]
    calls.append(("n_samples", lambda: m.sample(big, 0)))
    for name, call in calls:
        with pytest.raises(ValueError, match=name):
            call()


def test_negative_and_huge_ints_in_the_mpc_settings_are_value_errors():
    for v in (2**64, -1):
        with pytest.raises(ValueError, match="horizon"):
            lfd.MPC(horizon=v)._params()


# ---- finite results far from the data -------------------------------------------------------


def test_predict_proba_and_regress_far_away_are_finite():
    X = np.random.default_rng(0).normal(size=(50, 2))
    g = lfd.GaussianMixture(2, seed=0).fit(X)
    p = g.predict_proba([[1e155, 0.0]])
    assert np.all(np.isfinite(p)) and p.sum() == 1.0
    # The component nearest in Mahalanobis distance takes it all (distances compared at a scale
    # where they do not overflow: they grow as |x|^2).
    x = np.array([1.0, 0.0])
    d = [x @ np.linalg.inv(c) @ x for c in g.covariances_]
    assert p[0, int(np.argmin(d))] == 1.0
    r = g._mix.regress(np.array([[1e155]]), [0])
    mean, cov = r.mean, r.cov
    assert np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))


def test_precision_overflow_is_a_linalg_error():
    with pytest.raises(lfd.LinAlgError, match="overflow"):
        lfd.GaussianMixture.from_parameters([1.0], [[0.0]], [[5e-324]], covariance_type="diag")


def test_forcing_far_outside_the_phase_range_is_finite():
    t = np.linspace(0, 1, 200)
    d = lfd.DMP().fit(np.column_stack([t * t * (3 - 2 * t), np.sin(np.pi * t)]), dt=0.005)
    assert np.all(np.isfinite(d.forcing([1e300])))


def test_log_likelihood_below_the_float_range_is_a_value_error_naming_the_row():
    X = np.random.default_rng(0).normal(size=(50, 2))
    g = lfd.GaussianMixture(2, seed=0).fit(X)
    far = np.array([[0.5, 0.0], [1e155, 0.0]])
    for f in (g.score_samples, g.score, g.bic):
        with pytest.raises(ValueError, match="row 1|total log-likelihood"):
            f(far)
    assert np.all(np.isfinite(g.score_samples(far[:1])))
    assert np.all(np.isfinite(g.predict_proba(far)))  # responsibilities stay defined


def test_reward_overflow_far_from_the_nominal_is_a_value_error_naming_x():
    rw = lfd.Reward([200.0, 200.0], {"marker": [475.8, 8576.3]})
    obs = [lfd.Obstacle([0.0, 0.0], "marker")]
    for f in (rw.value, rw.theta_gradient):
        with pytest.raises(ValueError, match="`x`"):
            f([1e200, 0.0], [0.0, 0.0], obs)
    assert rw.gradient([1e200, 0.0], [0.0, 0.0], obs)[0] == -400.0 * 1e200


def test_a_horizon_beyond_the_cap_is_refused_before_planning():
    # The audit's case: horizon 10 000 on a 20 000-sample nominal ran for over 120 s.
    s = np.linspace(0.0, 1.0, 20_000)
    nom = np.column_stack([s, 0.01 * np.sin(3 * s)])
    # Refused by the check, before any step is solved: the message names the cap (no timing).
    with pytest.raises(ValueError, match="horizon.*at most 1000") as e:
        lfd.plan(nom, [], lfd.Reward([200.0, 200.0], {}), lfd.MPC(horizon=10_000))
    print(e.value)


# ---- panics and allocation ------------------------------------------------------------------


def test_lfd_error_is_an_exception():
    assert issubclass(lfd.LfdError, Exception)
    assert issubclass(lfd.LinAlgError, lfd.LfdError)


def test_sample_too_large_is_a_memory_error():
    X = np.random.default_rng(0).normal(size=(50, 2))
    g = lfd.GaussianMixture(2, seed=0).fit(X)
    with pytest.raises(MemoryError, match="n_samples"):
        g._mix.sample(2**40, 0)


def _run(code: str, timeout=120):
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=timeout
    )


@pytest.mark.skipif(sys.platform != "linux", reason="RLIMIT_AS semantics")
def test_allocation_failures_under_a_memory_limit_are_memory_errors():
    r = _run(
        """
        import resource
        resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))
        import numpy as np, lfd
        X = np.random.default_rng(0).normal(size=(50, 2))
        g = lfd.GaussianMixture(2, seed=0).fit(X)
        t = np.linspace(0, 1, 1000)
        path = np.column_stack([t * t * (3 - 2 * t), np.sin(np.pi * t)])
        path3 = np.column_stack([path, t])
        cases = {
            "sample": lambda: g.sample(200_000_000),
            "dmp_ls": lambda: lfd.DMP(n_basis=100_000, regression="ls").fit(path, dt=0.001),
            "rollout3d": lambda: lfd.DMP().fit(path3, dt=0.001).rollout(n_steps=100_000_000),
        }
        for name, f in cases.items():
            try:
                f()
                print(name, "no error")
            except MemoryError as e:
                print(name, "MemoryError", e)
        """
    )
    assert r.returncode == 0, r.stderr
    lines = dict(line.split(" ", 1) for line in r.stdout.strip().splitlines())
    assert set(lines) == {"sample", "dmp_ls", "rollout3d"}
    assert lines["sample"].startswith("MemoryError") and "n_samples" in lines["sample"]
    assert lines["dmp_ls"].startswith("MemoryError") and "n_basis" in lines["dmp_ls"]
    assert lines["rollout3d"].startswith("MemoryError") and "n_steps" in lines["rollout3d"]
