"""lfd.NotFittedError follows scikit-learn's: a ValueError and an AttributeError (and a RuntimeError)."""

import numpy as np
import pytest
from sklearn.exceptions import NotFittedError as SkNotFittedError

import lfd


def test_not_fitted_error_has_scikit_learns_bases():
    for base in SkNotFittedError.__bases__:  # (ValueError, AttributeError)
        assert issubclass(lfd.NotFittedError, base), base
    assert issubclass(lfd.NotFittedError, RuntimeError)  # what lfd.DMP raised before


@pytest.mark.parametrize(
    "make, attribute",
    [
        (lambda: lfd.DMP(), "weights_"),
        (lambda: lfd.TaskModel(), "reward_"),
        (lambda: lfd.TaskModel(), "goal_"),
    ],
)
def test_a_fitted_attribute_before_fit_is_missing(make, attribute):
    model = make()
    with pytest.raises(AttributeError, match="not fitted"):
        getattr(model, attribute)
    with pytest.raises(ValueError, match="not fitted"):
        getattr(model, attribute)
    assert not hasattr(model, attribute)  # hasattr sees an AttributeError


@pytest.mark.parametrize(
    "call",
    [
        lambda: lfd.DMP().rollout(),
        lambda: lfd.GaussianMixture(2).predict(np.zeros((3, 2))),
        lambda: lfd.TaskModel().reproduce(),
    ],
)
def test_a_method_before_fit_raises_not_fitted_caught_as_attribute_error(call):
    with pytest.raises(lfd.NotFittedError, match="not fitted"):
        call()
    try:
        call()
    except AttributeError as e:  # the scikit-learn idiom
        assert isinstance(e, lfd.NotFittedError)
    else:
        pytest.fail("no AttributeError")


@pytest.mark.parametrize("name", ["A", "B"])
@pytest.mark.parametrize("bad", [np.zeros((1, 1, 1)), np.zeros((2, 1, 1, 1))])
def test_mpc_dynamics_of_a_wrong_ndim_name_the_argument_and_shape(name, bad):
    # issue 25, Deliver 9: a 3-D `A` raised "TypeError: 'ndarray' object is not an instance of
    # 'ndarray'"; it is a ValueError naming the argument and the shape
    args = {"A": 0.5 * np.eye(1), "B": 0.5 * np.eye(1), name: bad}
    shape = ", ".join(map(str, bad.shape))
    want = rf"`{name}` must be a 2-D \(m, m\) array, got ndim {bad.ndim} \(shape \({shape}\)\)"
    with pytest.raises(ValueError, match=want):
        lfd.MPC(**args).to_dict()
