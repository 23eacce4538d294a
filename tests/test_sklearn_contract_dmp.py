"""lfd.DMP follows scikit-learn's estimator contract.

``__init__`` stores its arguments unchanged, ``fit`` checks them (through the core),
``get_params`` / ``set_params`` / ``sklearn.base.clone`` work, fitted attributes end in ``_`` and
a DMP that is not fitted raises :class:`lfd.NotFittedError`. A version 1 model file written by an
earlier lfd still loads.
"""

from __future__ import annotations

import json
import math
import pathlib

import numpy as np
import pytest
from sklearn.base import clone

import lfd

DATA = pathlib.Path(__file__).resolve().parent / "data"

ARGS = dict(
    n_basis=17, formulation="2002", alpha_z=30.0, beta_z=None, alpha_s=None, regression="lwr",
    ridge=1e-5, n_threads=1,
)  # fmt: skip


def _path(n=200):
    t = np.linspace(0.0, 1.0, n)
    return np.column_stack([np.sin(3 * t) + 0.5 * t, t**2 + np.cos(5 * t)]), float(t[1])


def test_get_params_equals_the_constructor_arguments():
    m = lfd.DMP(**ARGS)
    assert m.get_params() == ARGS
    assert m.get_params()["beta_z"] is None and m.get_params()["alpha_s"] is None
    assert lfd.DMP().get_params()["beta_z"] is None
    # fit resolves them for the core, without touching the arguments
    path, dt = _path()
    m.fit(path, dt)
    assert m.get_params() == ARGS


def test_clone_round_trip():
    m = lfd.DMP(**ARGS)
    c = clone(m)
    assert c is not m and type(c) is lfd.DMP
    assert c.get_params() == m.get_params()
    path, dt = _path()
    fitted = lfd.DMP(**ARGS).fit(path, dt)
    c2 = clone(fitted)  # a clone is not fitted
    assert not c2.is_fitted
    with pytest.raises(lfd.NotFittedError):
        c2.rollout()
    np.testing.assert_array_equal(c2.fit(path, dt).rollout()[0], fitted.rollout()[0])


def test_set_params_then_fit_equals_constructing_with_them():
    path, dt = _path()
    new = dict(n_basis=23, formulation="invariant", beta_z=5.0, regression="ls")
    a = lfd.DMP(**ARGS)
    assert a.set_params(**new) is a
    a.fit(path, dt)
    b = lfd.DMP(**{**ARGS, **new}).fit(path, dt)
    assert a.get_params() == b.get_params()
    np.testing.assert_array_equal(a.weights_, b.weights_)
    for x, y in zip(a.rollout(), b.rollout()):
        np.testing.assert_array_equal(x, y)
    with pytest.raises(ValueError, match="`n_bases`"):
        a.set_params(n_bases=3)


@pytest.mark.parametrize(
    "kw, name, exc",
    [
        (dict(n_basis=0), "n_basis", ValueError),
        (dict(n_basis=2.5), "n_basis", TypeError),
        (dict(formulation="1999"), "formulation", ValueError),
        (dict(regression="svm"), "regression", ValueError),
        (dict(alpha_z=-1.0), "alpha_z", ValueError),
        (dict(beta_z=0.0), "beta_z", ValueError),
        (dict(alpha_s=math.inf), "alpha_s", ValueError),
        (dict(ridge=-1.0), "ridge", ValueError),
        (dict(regression="rollout"), "regression", ValueError),
        (dict(formulation=2013), "formulation", TypeError),
        (dict(n_threads=0), "n_threads", ValueError),
    ],
)
def test_bad_params_are_stored_and_raise_at_fit_naming_the_argument(kw, name, exc):
    m = lfd.DMP(**kw)  # __init__ does not check
    assert m.get_params()[name] == kw[name]
    with pytest.raises(exc, match=f"`{name}`"):
        m.fit(*_path())
    assert not m.is_fitted


def test_fitted_attributes_end_in_underscore_and_need_fit():
    m = lfd.DMP(12)
    for attr in ("weights_", "centers_", "widths_", "start_", "goal_", "dt_", "n_samples_"):
        with pytest.raises(lfd.NotFittedError):
            getattr(m, attr)
    for call in (m.rollout, lambda: m.forcing([0.5]), lambda: m.phase([0.0])):
        with pytest.raises(lfd.NotFittedError):
            call()
    path, dt = _path()
    m.fit(path, dt)
    assert m.weights_.shape == (2, 12)
    # the estimator's own state holds only its arguments and private fitted state
    public = {k for k in vars(m) if not k.startswith("_")}
    assert public == set(m.get_params())


def test_phase_uses_the_resolved_alpha_s():
    path, dt = _path()
    m = lfd.DMP(10).fit(path, dt)
    np.testing.assert_allclose(m.phase([m.duration_]), [0.01], rtol=1e-12)


def test_version_1_file_saved_by_an_earlier_lfd_loads():
    # lfd.DMP(n_basis=12, formulation="2002", regression="lwr").fit(path, t[1]).to_dict() with
    # t = linspace(0, 1, 60), path = (sin 3t, t^2), written before the DMP's redesign.
    d = json.loads((DATA / "dmp_v1_lwr.json").read_text())
    m = lfd.DMP.from_dict(d)
    assert m.regression == "lwr" and m.beta_z == 6.25
    t = np.linspace(0.0, 1.0, 60)
    path = np.column_stack([np.sin(3 * t), t**2])
    # (the file predates the start compensation: it loads with it off)
    assert len(m.compensation_gains_) == 0
    fresh = lfd.DMP(n_basis=12, formulation="2002", regression="lwr")
    fresh.fit(path, t[1])
    assert len(fresh.compensation_gains_) == 6
    # A few ulp (weights up to 2.5e4; the exponential is the kernels' one since issue 11).
    np.testing.assert_allclose(m.weights_, fresh.weights_, rtol=2e-15, atol=0)
    # started as the demonstration does, the compensation is zero: the same rollout
    learnt = dict(start_velocity="learnt")
    np.testing.assert_allclose(m.rollout(**learnt)[0], fresh.rollout(**learnt)[0], rtol=0, atol=1e-12)
    # written back unchanged (the core writes the compensation's flag only when on)
    assert m.to_dict() == d
    # and kept through pickling, though not a setting
    import pickle

    again = pickle.loads(pickle.dumps(m))
    np.testing.assert_array_equal(again.rollout()[0], m.rollout()[0])
    assert again.to_dict() == d
