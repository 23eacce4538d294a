"""Must-show 2: GMR equals gmr's ``GMM.predict`` and the closed forms.

References: the ``gmr`` package (means via ``predict``, per-component conditionals via
``condition``), the conditional of a single Gaussian, and the law of total covariance.
"""

import numpy as np
import pytest
from gmr import GMM
from threadpoolctl import threadpool_limits

import lfd
from conftest import lasa_txy


@pytest.fixture(autouse=True)
def _one_blas_thread():
    """numpy's BLAS threads are erratic on small shared machines (timing only)."""
    with threadpool_limits(1):
        yield


def _fit(shape, k, seed=0):
    return lfd.GaussianMixture(k, seed=seed).fit(lasa_txy(shape))


def _gmr_of(g):
    return GMM(n_components=g.n_components, priors=g.weights_, means=g.means_, covariances=g.covariances_)


@pytest.mark.parametrize("shape,k", [("GShape", 4), ("Sshape", 8), ("Worm", 16)])
def test_means_equal_gmr_predict(shape, k):
    """On 1000 times (inside and a little outside [0, 1]) the means agree within 1e-10."""
    g = _fit(shape, k)
    t = np.linspace(-0.05, 1.05, 1000)
    mean, cov = g.regress(t[:, None], in_dims=[0])
    ref = _gmr_of(g).predict(np.array([0]), t[:, None])
    assert mean.shape == (1000, 2) and cov.shape == (1000, 2, 2)
    np.testing.assert_allclose(mean, ref, rtol=0, atol=1e-10)


def test_means_equal_gmr_predict_two_inputs():
    """Conditioning on (t, x) and predicting y, and on y predicting (t, x)."""
    X = lasa_txy("Angle")
    g = lfd.GaussianMixture(6, seed=1).fit(X)
    q = X[::11, :2] + 0.1
    mean, cov = g.regress(q, in_dims=[0, 1])
    np.testing.assert_allclose(mean, _gmr_of(g).predict(np.array([0, 1]), q), rtol=0, atol=1e-10)
    assert cov.shape == (len(q), 1, 1)
    mean2, cov2 = g.regress(X[::11, 2], in_dims=2)
    np.testing.assert_allclose(mean2, _gmr_of(g).predict(np.array([2]), X[::11, 2:]), rtol=0, atol=1e-10)
    assert cov2.shape == (len(q), 2, 2)


def test_covariance_is_the_law_of_total_covariance_of_gmr_conditionals():
    """cov = sum_k h_k (S_k + (m_k - m)(m_k - m)^T) with h_k, m_k, S_k from gmr's ``condition``."""
    g = _fit("Leaf_1", 8, seed=2)
    ref_model = _gmr_of(g)
    t = np.array([0.0, 0.013, 0.2, 0.5, 0.77, 0.999, 1.0])
    mean, cov = g.regress(t)
    for i, ti in enumerate(t):
        c = ref_model.condition(np.array([0]), np.array([ti]))
        m = c.priors @ c.means
        C = sum(h * (S + np.outer(mk - m, mk - m)) for h, mk, S in zip(c.priors, c.means, c.covariances))
        np.testing.assert_allclose(mean[i], m, rtol=0, atol=1e-10)
        np.testing.assert_allclose(cov[i], C, rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(cov[i], cov[i].T)
        assert np.all(np.linalg.eigvalsh(cov[i]) > 0)


def test_single_gaussian_is_the_closed_form():
    """K = 1: the conditional mean is linear and the covariance the Schur complement."""
    rng = np.random.default_rng(4)
    A = rng.normal(size=(4, 4))
    S = A @ A.T + 0.5 * np.eye(4)
    mu = rng.normal(size=4)
    g = lfd.GaussianMixture.from_parameters([1.0], mu[None], S[None])
    x = rng.normal(size=(50, 2))
    mean, cov = g.regress(x, in_dims=[3, 1])
    ins, outs = [3, 1], [0, 2]
    gain = S[np.ix_(outs, ins)] @ np.linalg.inv(S[np.ix_(ins, ins)])
    np.testing.assert_allclose(mean, mu[outs] + (x - mu[ins]) @ gain.T, rtol=1e-12, atol=1e-12)
    schur = S[np.ix_(outs, outs)] - gain @ S[np.ix_(ins, outs)]
    np.testing.assert_allclose(cov, np.broadcast_to(schur, (50, 2, 2)), rtol=1e-12, atol=1e-13)


def test_far_from_every_component_stays_finite():
    """Far outside the data one component dominates: no NaN, the covariance stays PSD."""
    g = _fit("JShape", 4)
    mean, cov = g.regress(np.array([-50.0, 80.0]))
    assert np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))
    ref = _gmr_of(g).predict(np.array([0]), np.array([[-50.0], [80.0]]))
    np.testing.assert_allclose(mean, ref, rtol=1e-10, atol=1e-8)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
