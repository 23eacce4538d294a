"""lfd.TaskModel follows scikit-learn's estimator contract (clone, get_params/set_params, fitted
attributes ending in ``_``, NotFittedError), and ``mixture_`` is an lfd.GaussianMixture."""

import numpy as np
import pytest
from sklearn.base import clone

import lfd

PARAMS = ("n_components", "exclude_radius", "n_samples", "dmp", "mpc", "classes", "n_starts", "max_iter",
          "seed", "n_threads", "soft_exclusion", "refine_rounds")  # fmt: skip


def _demos(n=3, T=60, seed=0):
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, T)
    base = np.column_stack([0.2 * s, 0.015 * np.sin(np.pi * s)])
    return [
        lfd.Demo(
            base + 0.0005 * rng.normal(size=base.shape), [lfd.Obstacle([0.05 + 0.04 * i, 0.0], "marker")]
        )
        for i in range(n)
    ]


@pytest.fixture(scope="module")
def fitted():
    demos = _demos()
    return demos, lfd.TaskModel(n_components=3, max_iter=2).fit(demos)


def test_init_stores_its_arguments_unchanged():
    mpc = lfd.MPC(horizon=8)
    classes = ("marker",)
    m = lfd.TaskModel(n_components=np.int64(3), exclude_radius=1, mpc=mpc, classes=classes,
                      seed=np.uint8(4))  # fmt: skip
    p = m.get_params(deep=False)
    assert tuple(p) == PARAMS
    # the very objects given, not copies or conversions
    assert p["mpc"] is mpc and p["classes"] is classes and p["dmp"] is None
    assert type(p["n_components"]) is np.int64 and type(p["seed"]) is np.uint8 and p["exclude_radius"] == 1
    # nothing is checked before fit: bad values are stored, then refused by fit
    bad = lfd.TaskModel(n_components=0, exclude_radius=-1.0, mpc="fast")
    assert bad.n_components == 0 and bad.mpc == "fast"
    with pytest.raises(TypeError, match="mpc"):  # types are checked first (in Python)
        bad.fit(_demos())
    with pytest.raises(ValueError, match="n_components"):  # then the values (by the core)
        lfd.TaskModel(n_components=0, exclude_radius=-1.0).fit(_demos())


def test_clone_round_trip_gives_equal_unfitted_params():
    m = lfd.TaskModel(n_components="auto", exclude_radius=0.03, n_samples=50, mpc=lfd.MPC(horizon=8),
                      classes=["marker"], n_starts=2, max_iter=7, seed=3, n_threads=1,
                      soft_exclusion=True, refine_rounds=1)  # fmt: skip
    c = clone(m)
    assert c is not m and not c.is_fitted
    pc, pm = c.get_params(deep=False), m.get_params(deep=False)
    assert set(pc) == set(pm)
    for k in PARAMS:
        if k == "mpc":
            assert pc[k] is not pm[k] and pc[k] == pm[k]  # a copy of the nested settings
        else:
            assert pc[k] == pm[k], k


def test_clone_of_a_fitted_model_is_unfitted_and_refits_identically(fitted):
    demos, m = fitted
    c = clone(m)
    with pytest.raises(lfd.NotFittedError, match="not fitted"):
        _ = c.nominal_
    assert not hasattr(c, "reward_")  # NotFittedError is an AttributeError
    c.fit(demos)
    np.testing.assert_array_equal(c.nominal_, m.nominal_)
    np.testing.assert_array_equal(c.reward_.theta, m.reward_.theta)


def test_set_params_sets_and_refuses_unknown_names():
    m = lfd.TaskModel()
    assert m.set_params(n_components=2, max_iter=3) is m
    assert m.n_components == 2 and m.max_iter == 3
    with pytest.raises(ValueError, match="invalid parameter 'horizon'"):
        m.set_params(horizon=3)
    with pytest.raises(ValueError, match="dmp"):
        m.set_params(dmp__n_basis=10)  # dmp is None: no nested parameters


def test_set_params_changes_the_fit(fitted):
    demos, m = fitted
    other = clone(m).set_params(n_components=2).fit(demos)
    assert other.n_components_ == 2 and m.n_components_ == 3
    assert np.abs(other.nominal_ - m.nominal_).max() > 1e-6


def test_deep_params_hold_the_nested_dmp_parameters():
    dmp = lfd.DMP(n_basis=12, formulation="invariant")
    p = lfd.TaskModel(dmp=dmp).get_params(deep=True)
    assert p["dmp"] is dmp and p["dmp__n_basis"] == 12 and p["dmp__formulation"] == "invariant"
    assert "dmp__n_basis" not in lfd.TaskModel(dmp=dmp).get_params(deep=False)


def test_mixture_is_a_gaussian_mixture_equal_to_the_nominal_paths(fitted):
    demos, m = fitted
    mix = m.mixture_
    assert isinstance(mix, lfd.GaussianMixture)
    assert mix.n_components == m.n_components_ == 3
    # the same mixture as lfd.nominal_path's over (t, x): same weights, means, covariances
    ref = lfd.nominal_path(demos, n_components=3, seed=0).gmm
    np.testing.assert_array_equal(mix.weights_, ref.weights_)
    np.testing.assert_array_equal(mix.means_, ref.means_)
    np.testing.assert_array_equal(mix.covariances_, ref.covariances_)
    # GMR of the mixture at the sample times is the nominal path before the refinement
    t = np.linspace(0.0, 1.0, m.nominal_.shape[0])
    mean, _ = mix.regress(t[:, None], in_dims=(0,))
    m0 = lfd.TaskModel(n_components=3, max_iter=2, refine_rounds=0).fit(demos)
    np.testing.assert_allclose(mean, m0.nominal_, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(m0.mixture_.means_, mix.means_)


def test_fitted_attributes_end_in_underscore_and_need_a_fit():
    m = lfd.TaskModel()
    for name in ("nominal_", "nominal_cov_", "mixture_", "dmp_", "reward_", "classes_", "report_", "start_",
                 "goal_", "n_components_", "coverage_"):  # fmt: skip
        with pytest.raises(lfd.NotFittedError):
            getattr(m, name)
    assert not any(k.endswith("_") for k in m.get_params())
