"""lfd.metrics: the MSE and precision of the paper's section V against direct computations."""

import numpy as np
import pytest

import lfd
from lfd import metrics


def _paths(seed=0, n=4, T=50, p=2):
    rng = np.random.default_rng(seed)
    return [rng.normal(size=(T, p)) for _ in range(n)]


def test_mse_is_the_papers_double_sum():
    demos = _paths(0)
    repro = _paths(1)
    D, T = len(demos), demos[0].shape[0]
    direct = sum(float(np.sum((x - y) ** 2)) for x, y in zip(demos, repro)) / (D * T)
    per = metrics.mse(repro, demos)
    assert per.shape == (D,)
    for k in range(D):
        np.testing.assert_allclose(per[k], np.mean(np.sum((demos[k] - repro[k]) ** 2, axis=1)), rtol=1e-14)
    np.testing.assert_allclose(metrics.mse_r(repro, demos), direct, rtol=1e-14)
    np.testing.assert_allclose(metrics.MSE_R(repro, demos, per_demo=True), per, rtol=0)


def test_constant_offset_gives_its_squared_norm():
    nominal = np.column_stack([np.linspace(0, 0.2, 30), np.zeros(30)])
    c = np.array([0.003, -0.004])
    demos = [lfd.Demo(nominal + c), lfd.Demo(nominal - 2 * c)]
    # one nominal path is compared with every demo
    np.testing.assert_allclose(metrics.mse_av(nominal, demos, per_demo=True), [25e-6, 100e-6], rtol=1e-12)
    np.testing.assert_allclose(metrics.MSE_av(nominal, demos), 62.5e-6, rtol=1e-12)


def test_precision_closed_forms():
    nominal = np.zeros((40, 2))
    demos = [lfd.Demo(p) for p in _paths(3, n=3, T=40)]
    pts = [d.points for d in demos]
    # exact reproduction: 100; the nominal itself: 0; halfway: MSE_R = MSE_av / 4, so 75
    np.testing.assert_allclose(metrics.precision(pts, nominal, demos), 100.0, atol=1e-12)
    np.testing.assert_allclose(metrics.precision([nominal] * 3, nominal, demos), 0.0, atol=1e-12)
    half = [0.5 * p for p in pts]
    np.testing.assert_allclose(metrics.precision(half, nominal, demos), 75.0, rtol=1e-12)
    # twice as far from the demo as the nominal: MSE_R = 4 MSE_av -> -300 (worse than the nominal)
    np.testing.assert_allclose(metrics.precision([-p for p in pts], nominal, demos), -300.0, rtol=1e-12)


def test_inputs_plans_demos_and_stacked_arrays():
    demos = _paths(4, n=3)
    repro = _paths(5, n=3)

    class _PlanLike:  # anything with a .path, as lfd.Plan
        def __init__(self, path):
            self.path = path

    a = metrics.mse(repro, [lfd.Demo(d) for d in demos])
    b = metrics.mse([_PlanLike(r) for r in repro], np.stack(demos))
    c = metrics.mse(np.stack(repro), [d.tolist() for d in demos])
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    # a nominal given as nested lists is one path, not T points
    np.testing.assert_array_equal(
        metrics.mse(np.zeros((50, 2)).tolist(), demos), metrics.mse(np.zeros((50, 2)), demos)
    )
    # 3-D paths
    d3 = _paths(6, n=2, p=3)
    assert metrics.mse(d3, d3).tolist() == [0.0, 0.0]


def test_bad_input_names_the_argument():
    demos = _paths(7, n=2)
    with pytest.raises(ValueError, match="paths"):
        metrics.mse(_paths(8, n=3), demos)  # 3 paths for 2 demos
    with pytest.raises(ValueError, match=r"paths.*shape"):
        metrics.mse([np.zeros((49, 2)), np.zeros((50, 2))], demos)
    bad = [demos[0].copy(), demos[1]]
    bad[0][3, 1] = np.nan
    with pytest.raises(ValueError, match="demos"):
        metrics.mse(demos, bad)
    with pytest.raises(ValueError, match="demos"):
        metrics.mse(demos, [])
    with pytest.raises(ValueError, match="demos"):
        metrics.mse(demos, [np.zeros((50, 4)), np.zeros((50, 4))])
    with pytest.raises(TypeError, match="demos"):
        metrics.mse(demos, 3.0)
    with pytest.raises(TypeError, match="paths"):
        metrics.mse([object(), object()], demos)
    with pytest.raises(ValueError, match="nominal"):
        metrics.precision(demos, demos[0], [lfd.Demo(demos[0]), lfd.Demo(demos[1])])
