"""lfd.MPC follows scikit-learn's estimator contract: ``__init__`` stores its arguments unchanged,
``get_params`` / ``set_params`` / ``sklearn.base.clone`` work, and the settings are checked once, by
the core, when they are first used (the bad argument named in the ValueError)."""

import numpy as np
import pytest
import sklearn.base

import lfd

NOM = np.column_stack([np.linspace(0.0, 0.2, 30), np.zeros(30)])
REWARD = lfd.Reward([200.0, 200.0], {"marker": [475.8, 8576.3]})
OBS = [lfd.Obstacle([0.1, 0.004], "marker")]

ARGS = dict(
    horizon=7,
    lag=0.4,
    u_max=0.05,
    d_bounds=(-0.02, [0.03]),
    A=None,
    B=None,
    max_iter=50,
    tol=1e-9,
    solver="lbfgs",
)


def test_get_params_equals_the_constructor_arguments():
    m = lfd.MPC(**ARGS)
    params = m.get_params()
    assert set(params) == set(ARGS)
    for k, v in ARGS.items():
        assert params[k] is v, k  # stored unchanged, not converted
    assert lfd.MPC().get_params() == dict(
        horizon=10, lag=0.5, u_max=None, d_bounds=None, A=None, B=None, max_iter=100, tol=1e-8,
        solver="newton",
    )


def test_clone_round_trip_plans_the_same_path():
    m = lfd.MPC(**ARGS)
    c = sklearn.base.clone(m)
    assert c is not m and c.get_params() == m.get_params()
    a = lfd.plan(NOM, OBS, REWARD, m)
    b = lfd.plan(NOM, OBS, REWARD, c)
    np.testing.assert_array_equal(a.path, b.path)
    # user dynamics (arrays) clone too
    d = lfd.MPC(A=np.eye(1) * 0.3, B=np.eye(1) * 0.7)
    e = sklearn.base.clone(d)
    np.testing.assert_array_equal(e.A, d.A)
    np.testing.assert_array_equal(lfd.plan(NOM, OBS, REWARD, d).path, lfd.plan(NOM, OBS, REWARD, e).path)


def test_set_params_takes_effect_at_the_next_use():
    m = lfd.MPC(horizon=3)
    short = lfd.plan(NOM, OBS, REWARD, m).path
    assert m.set_params(horizon=12) is m and m.horizon == 12
    long = lfd.plan(NOM, OBS, REWARD, m).path
    np.testing.assert_array_equal(long, lfd.plan(NOM, OBS, REWARD, lfd.MPC(horizon=12)).path)
    assert np.abs(long - short).max() > 0.0
    with pytest.raises(ValueError, match="nope"):
        m.set_params(nope=1)


@pytest.mark.parametrize(
    "name, value, error",
    [
        ("horizon", 0, ValueError),
        ("horizon", 1001, ValueError),
        ("horizon", -1, ValueError),
        ("horizon", 2.5, TypeError),
        ("lag", 1.0, ValueError),
        ("lag", float("nan"), ValueError),
        ("u_max", 0.0, ValueError),
        ("d_bounds", (0.01, 0.02), ValueError),
        ("max_iter", 0, ValueError),
        ("tol", -1.0, ValueError),
        ("solver", "bfgs", ValueError),
        ("solver", 3, TypeError),
    ],
)
def test_a_bad_value_is_stored_and_named_at_first_use(name, value, error):
    m = lfd.MPC(**{name: value})  # constructing never raises
    assert m.get_params()[name] is value
    sklearn.base.clone(m)  # nor does cloning
    with pytest.raises(error, match=f"`{name}`"):
        lfd.plan(NOM, OBS, REWARD, m)
    with pytest.raises(error, match=f"`{name}`"):
        lfd.plan_batch(NOM, [OBS], REWARD, m)
