"""The package's public surface: exceptions, Demo and Obstacle validation."""

import pickle

import numpy as np
import pytest

import lfd


def test_exception_hierarchy():
    assert issubclass(lfd.LinAlgError, lfd.LfdError)
    assert issubclass(lfd.ConvergenceError, lfd.LfdError)
    assert not issubclass(lfd.LfdError, ValueError)


def test_obstacle_validates_and_pickles():
    o = lfd.Obstacle([0.1, 0.2], "marker")
    assert o.position.tolist() == [0.1, 0.2] and o.cls == "marker"
    assert pickle.loads(pickle.dumps(o)) == o
    with pytest.raises(ValueError, match="position"):
        lfd.Obstacle([0.1], "marker")
    with pytest.raises(ValueError, match="position"):
        lfd.Obstacle([np.nan, 0.0], "marker")
    with pytest.raises(TypeError, match="cls"):
        lfd.Obstacle([0.0, 0.0], 3)


def test_demo_validates():
    d = lfd.Demo(np.zeros((5, 2)), [lfd.Obstacle([0, 0], "cup")])
    assert d.n_samples == 5 and d.dim == 2 and len(d.obstacles) == 1
    d2 = pickle.loads(pickle.dumps(d))
    np.testing.assert_array_equal(d2.points, d.points)
    with pytest.raises(ValueError, match="points"):
        lfd.Demo(np.zeros(5))
    with pytest.raises(ValueError, match="points"):
        lfd.Demo(np.zeros((5, 4)))
    with pytest.raises(ValueError, match="points"):
        lfd.Demo(np.full((5, 2), np.inf))
    with pytest.raises(ValueError, match="obstacles"):
        lfd.Demo(np.zeros((5, 2)), [lfd.Obstacle([0, 0, 0], "cup")])
    with pytest.raises(TypeError, match="obstacles"):
        lfd.Demo(np.zeros((5, 2)), [(0, 0)])
