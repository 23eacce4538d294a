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
