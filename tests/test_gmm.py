"""lfd.GaussianMixture against scikit-learn on the LASA data, and its invariants.

References: scikit-learn's ``GaussianMixture`` (same EM steps, same lower-bound convention);
closed forms (a one-component fit is the weighted sample Gaussian); invariants of EM.
"""

import json
import pickle
import warnings

import numpy as np
import pytest
from sklearn.cluster import KMeans
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture as SkGMM
from threadpoolctl import threadpool_limits

import lfd
from conftest import lasa_txy

SHAPES = ("GShape", "Sshape", "Worm")


@pytest.fixture(autouse=True)
def _one_blas_thread():
    """scikit-learn's BLAS threads are erratic on small shared machines (timing only)."""
    with threadpool_limits(1):
        yield


def _close(a, b, rtol):
    """|a - b| <= rtol * (|b| + max|b|): relative, with a floor at the array's scale."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    err = np.abs(a - b) / (np.abs(b) + np.abs(b).max())
    assert err.max() <= rtol, f"max scaled error {err.max():.3e} > {rtol:.0e}"


def _start(X, k, cov_type="full"):
    """A common start: lfd's k-means initialisation (one M-step from the k-means labels)."""
    g0 = lfd.GaussianMixture(k, covariance_type=cov_type, max_iter=0, seed=3).fit(X)
    assert g0.n_iter_ == 0 and np.isneginf(g0.lower_bound_)
    return dict(weights_init=g0.weights_, means_init=g0.means_, precisions_init=g0.precisions_)


def _sk_fit(X, k, n_iter, cov_type="full", **start):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return SkGMM(k, covariance_type=cov_type, max_iter=n_iter, tol=0.0, **start).fit(X)


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("k", [4, 8])
def test_em_equals_sklearn_step_by_step(shape, k):
    """Must-show 1: from the same start, 20 EM iterations agree with scikit-learn: every lower
    bound within 1e-9 relative, final weights, means and covariances within 1e-8."""
    X = lasa_txy(shape)
    start = _start(X, k)
    sk = _sk_fit(X, k, 20, **start)
    lf = lfd.GaussianMixture(k, max_iter=20, tol=0.0, **start).fit(X)
    assert lf.n_iter_ == sk.n_iter_ == 20
    assert lf.lower_bounds_.shape == (20,)
    np.testing.assert_allclose(lf.lower_bounds_, sk.lower_bounds_, rtol=1e-9, atol=0)
    assert lf.lower_bound_ == lf.lower_bounds_[-1]
    np.testing.assert_allclose(lf.lower_bound_, sk.lower_bound_, rtol=1e-9)
    _close(lf.weights_, sk.weights_, 1e-8)
    _close(lf.means_, sk.means_, 1e-8)
    _close(lf.covariances_, sk.covariances_, 1e-8)
    _close(lf.precisions_, sk.precisions_, 1e-8)
    _close(lf.precisions_cholesky_, sk.precisions_cholesky_, 1e-8)


def test_em_equals_sklearn_diag_and_covariances_init():
    """The diagonal model, started from covariances instead of precisions."""
    X = lasa_txy("Angle")
    g0 = lfd.GaussianMixture(5, covariance_type="diag", max_iter=0).fit(X)
    assert g0.covariances_.shape == (5, 3)
    sk = _sk_fit(X, 5, 20, "diag", weights_init=g0.weights_, means_init=g0.means_,
                 precisions_init=1.0 / g0.covariances_)  # fmt: skip
    lf = lfd.GaussianMixture(5, covariance_type="diag", max_iter=20, tol=0.0, weights_init=g0.weights_,
                             means_init=g0.means_, covariances_init=g0.covariances_).fit(X)  # fmt: skip
    np.testing.assert_allclose(lf.lower_bounds_, sk.lower_bounds_, rtol=1e-9, atol=0)
    _close(lf.means_, sk.means_, 1e-8)
    _close(lf.covariances_, sk.covariances_, 1e-8)


def test_partial_init_follows_sklearn():
    """Only means given: weights and covariances come from the k-means labels' M-step, in both
    libraries, so the first M-step differs only through k-means; with the same labels (one
    cluster: K=1) the whole sequence agrees."""
    X = lasa_txy("CShape")
    m0 = X.mean(axis=0, keepdims=True) + 1.0
    sk = _sk_fit(X, 1, 5, means_init=m0)
    lf = lfd.GaussianMixture(1, max_iter=5, tol=0.0, means_init=m0).fit(X)
    np.testing.assert_allclose(lf.lower_bounds_, sk.lower_bounds_, rtol=1e-9)
    _close(lf.covariances_, sk.covariances_, 1e-8)


def test_convergence_rule_matches_sklearn():
    """With tol > 0 both stop at the same iteration (|L_t - L_{t-1}| < tol)."""
    X = lasa_txy("JShape")
    start = _start(X, 4)
    sk = SkGMM(4, max_iter=500, tol=1e-4, **start).fit(X)
    lf = lfd.GaussianMixture(4, max_iter=500, tol=1e-4, **start).fit(X)
    assert lf.converged_ and sk.converged_
    assert lf.n_iter_ == sk.n_iter_
    np.testing.assert_allclose(lf.lower_bound_, sk.lower_bound_, rtol=1e-9)


def test_prediction_surface_equals_sklearn():
    """score_samples, score, predict_proba, predict, bic and aic on the same parameters."""
    X = lasa_txy("Leaf_1")
    start = _start(X, 6)
    sk = _sk_fit(X, 6, 10, **start)
    lf = lfd.GaussianMixture(6, max_iter=10, tol=0.0, **start).fit(X)
    Xq = np.vstack([X[::13], X[::17] + 0.5])
    np.testing.assert_allclose(lf.score_samples(Xq), sk.score_samples(Xq), rtol=1e-9)
    np.testing.assert_allclose(lf.score(Xq), sk.score(Xq), rtol=1e-9)
    np.testing.assert_allclose(lf.predict_proba(Xq), sk.predict_proba(Xq), rtol=1e-7, atol=1e-12)
    np.testing.assert_array_equal(lf.predict(Xq), sk.predict(Xq))
    np.testing.assert_allclose(lf.bic(Xq), sk.bic(Xq), rtol=1e-9)
    np.testing.assert_allclose(lf.aic(Xq), sk.aic(Xq), rtol=1e-9)
    assert lf._n_parameters() == sk._n_parameters()


def test_one_component_is_the_weighted_sample_gaussian():
    """Closed form: K = 1 gives the weighted mean and covariance (plus reg_covar) in one step,
    and the second lower bound is the weighted mean log-density of that Gaussian."""
    rng = np.random.default_rng(0)
    X = rng.normal(size=(300, 3)) @ np.array([[1.0, 0.3, 0.0], [0.0, 2.0, 0.5], [0.0, 0.0, 0.7]])
    w = rng.uniform(0.1, 3.0, size=300)
    g = lfd.GaussianMixture(1, reg_covar=1e-4, max_iter=2, tol=0.0).fit(X, sample_weight=w)
    mu = (w @ X) / w.sum()
    C = ((X - mu).T * w) @ (X - mu) / w.sum() + 1e-4 * np.eye(3)
    np.testing.assert_allclose(g.means_[0], mu, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(g.covariances_[0], C, rtol=1e-11, atol=1e-13)
    _, logdet = np.linalg.slogdet(C)
    d = X - mu
    ll = -0.5 * (np.einsum("ij,jk,ik->i", d, np.linalg.inv(C), d) + logdet + 3 * np.log(2 * np.pi))
    np.testing.assert_allclose(g.lower_bounds_[1], (w @ ll) / w.sum(), rtol=1e-12)
    np.testing.assert_allclose(g.score_samples(X), ll, rtol=1e-11)


@pytest.mark.parametrize("shape", ["GShape", "Worm", "Trapezoid"])
def test_invariants_responsibilities_and_monotone_likelihood(shape):
    """Must-show 3: responsibilities sum to 1; the log-likelihood never decreases."""
    X = lasa_txy(shape)
    g = lfd.GaussianMixture(8, max_iter=100, tol=0.0, init_params="random", seed=5).fit(X)
    lb = g.lower_bounds_
    assert lb.shape == (100,)
    assert np.all(np.diff(lb) >= -1e-12 * np.abs(lb[1:])), np.diff(lb).min()
    r = g.predict_proba(X)
    assert r.shape == (X.shape[0], 8) and np.all(r >= 0)
    np.testing.assert_allclose(r.sum(axis=1), 1.0, rtol=0, atol=1e-13)
    np.testing.assert_allclose(g.weights_.sum(), 1.0, rtol=0, atol=1e-14)


def test_zero_weights_equal_removing_the_points():
    """Must-show 3: weight 0 leaves points out exactly, including the seeded k-means init."""
    X = lasa_txy("GShape")
    t = X[:, 0]
    w = np.where((t > 0.3) & (t < 0.45), 0.0, 1.0)  # a band of every demo, as near an obstacle
    w[::50] = 0.0
    keep = w > 0
    for init in ("kmeans", "random"):
        a = lfd.GaussianMixture(4, init_params=init, seed=7).fit(X, sample_weight=w)
        b = lfd.GaussianMixture(4, init_params=init, seed=7).fit(X[keep])
        for attr in ("weights_", "means_", "covariances_", "lower_bounds_"):
            np.testing.assert_array_equal(getattr(a, attr), getattr(b, attr))
        assert a.n_iter_ == b.n_iter_


def test_integer_weights_equal_duplicated_points():
    """Frequency weights: weight 2 is the point twice (from the same start)."""
    X = lasa_txy("Sine")[::3]
    w = np.ones(len(X))
    w[::4] = 2.0
    Xd = np.vstack([X, X[::4]])
    start = _start(X, 4)
    a = lfd.GaussianMixture(4, max_iter=15, tol=0.0, **start).fit(X, sample_weight=w)
    b = lfd.GaussianMixture(4, max_iter=15, tol=0.0, **start).fit(Xd)
    np.testing.assert_allclose(a.lower_bounds_, b.lower_bounds_, rtol=1e-12)
    _close(a.covariances_, b.covariances_, 1e-10)
    _close(a.means_, b.means_, 1e-10)


def test_threads_give_identical_results():
    """The E-step reduces fixed chunks in order: 1 and 2 threads agree to 1e-12 (bit for bit)."""
    X = lasa_txy("Worm")
    kw = dict(max_iter=30, tol=0.0, seed=2)
    a = lfd.GaussianMixture(8, n_threads=1, **kw).fit(X)
    b = lfd.GaussianMixture(8, n_threads=2, **kw).fit(X)
    for attr in ("weights_", "means_", "covariances_", "lower_bounds_"):
        np.testing.assert_allclose(getattr(a, attr), getattr(b, attr), rtol=1e-12, atol=0)
        np.testing.assert_array_equal(getattr(a, attr), getattr(b, attr))
    np.testing.assert_array_equal(a.score_samples(X), b.score_samples(X))
    ma, ca = a.regress(np.linspace(0, 1, 20_001))  # large enough to run in parallel
    mb, cb = b.regress(np.linspace(0, 1, 20_001))
    np.testing.assert_array_equal(ma, mb)
    np.testing.assert_array_equal(ca, cb)


def test_seed_is_deterministic_and_n_init_keeps_the_best():
    X = lasa_txy("NShape")
    a = lfd.GaussianMixture(6, seed=11).fit(X)
    b = lfd.GaussianMixture(6, seed=11).fit(X)
    np.testing.assert_array_equal(a.means_, b.means_)
    # the first of n_init restarts draws what a single fit with the same seed draws, so the
    # best of 4 is at least as good, and strictly better here (random starts differ)
    one = lfd.GaussianMixture(6, init_params="random", seed=4).fit(X)
    best = lfd.GaussianMixture(6, init_params="random", n_init=4, seed=4).fit(X)
    assert best.lower_bound_ >= one.lower_bound_
    others = [lfd.GaussianMixture(6, init_params="random", seed=s).fit(X).lower_bound_ for s in (5, 6)]
    assert len({round(v, 9) for v in others + [one.lower_bound_]}) > 1


def test_kmeans_matches_sklearn_quality():
    """The k-means of the initialisation reaches scikit-learn's inertia (best of 4 inits)
    within 1% on LASA, and its labels are the nearest centres."""
    X = lasa_txy("PShape")
    km = lfd._core.kmeans(X, 6, None, 0)
    centers, labels, inertia, n_iter = km.centers, km.labels, km.inertia, km.n_iter
    sk = KMeans(6, n_init=4, random_state=0).fit(X)
    assert inertia <= sk.inertia_ * 1.01
    d2 = ((X[:, None, :] - centers[None]) ** 2).sum(-1)
    np.testing.assert_array_equal(labels, d2.argmin(1))
    np.testing.assert_allclose(inertia, d2.min(1).sum(), rtol=1e-12)
    assert 1 <= n_iter <= 300


def test_sample_follows_the_mixture():
    """Sample moments match the mixture's (5 standard errors), grouped by component."""
    X = lasa_txy("Angle")
    g = lfd.GaussianMixture(3, seed=1).fit(X)
    S, y = g.sample(60000, seed=9)
    assert S.shape == (60000, 3) and np.all(np.diff(y) >= 0)
    counts = np.bincount(y, minlength=3) / 60000
    assert np.all(np.abs(counts - g.weights_) < 5 * np.sqrt(g.weights_ * (1 - g.weights_) / 60000))
    mean = g.weights_ @ g.means_
    cov = sum(w * (C + np.outer(m - mean, m - mean)) for w, m, C in zip(g.weights_, g.means_, g.covariances_))
    se = np.sqrt(np.diag(cov) / 60000)
    assert np.all(np.abs(S.mean(0) - mean) < 5 * se)
    np.testing.assert_allclose(np.cov(S.T), cov, rtol=0.05, atol=0.02 * np.abs(cov).max())
    S2, _ = g.sample(60000, seed=9)
    np.testing.assert_array_equal(S, S2)


def test_pickle_and_json_round_trip():
    X = lasa_txy("Sshape")
    g = lfd.GaussianMixture(4, covariance_type="full", seed=3).fit(X)
    h = pickle.loads(pickle.dumps(g))
    for attr in ("weights_", "means_", "covariances_", "lower_bounds_"):
        np.testing.assert_array_equal(getattr(h, attr), getattr(g, attr))
    assert (h.n_iter_, h.converged_, h.seed) == (g.n_iter_, g.converged_, g.seed)
    np.testing.assert_array_equal(h.score_samples(X[:50]), g.score_samples(X[:50]))
    s = g.to_json()
    assert json.loads(s)["covariance_type"] == "full"
    j = lfd.GaussianMixture.from_json(s)
    np.testing.assert_array_equal(j.covariances_, g.covariances_)
    np.testing.assert_array_equal(j.means_, g.means_)
    np.testing.assert_array_equal(j.score_samples(X[:50]), g.score_samples(X[:50]))
    d = lfd.GaussianMixture(2, covariance_type="diag").fit(X)
    dj = lfd.GaussianMixture.from_json(d.to_json())
    assert dj.covariance_type == "diag"
    np.testing.assert_array_equal(dj.covariances_, d.covariances_)
    unfitted = pickle.loads(pickle.dumps(lfd.GaussianMixture(3, tol=1e-5)))
    assert unfitted.tol == 1e-5 and getattr(unfitted, "_mix", None) is None


def test_from_parameters_builds_the_given_mixture():
    w = np.array([0.25, 0.75])
    m = np.array([[0.0, 0.0], [3.0, 1.0]])
    C = np.array([[[1.0, 0.2], [0.2, 0.5]], [[0.3, 0.0], [0.0, 2.0]]])
    g = lfd.GaussianMixture.from_parameters(w, m, C)
    x = np.array([[0.5, -0.2], [2.0, 2.0]])
    from scipy.stats import multivariate_normal as mvn

    ref = np.log(w[0] * mvn(m[0], C[0]).pdf(x) + w[1] * mvn(m[1], C[1]).pdf(x))
    np.testing.assert_allclose(g.score_samples(x), ref, rtol=1e-13)
    with pytest.raises(ValueError, match="weights"):
        lfd.GaussianMixture.from_parameters([0.5, 0.6], m, C)
    with pytest.raises(ValueError, match="covariances"):
        lfd.GaussianMixture.from_parameters(w, m, C[:, :1, :1])


_SIMD_SCRIPT = """
import sys
import numpy as np
import lfd
X = np.load(sys.argv[1])
g = lfd.GaussianMixture(6, max_iter=25, tol=0.0, seed=1).fit(X)
mean, cov = g.regress(np.linspace(0.0, 1.0, 300))
np.savez(sys.argv[2], lb=g.lower_bounds_, means=g.means_, cov=g.covariances_, gm=mean, gc=cov,
         kernels=lfd._core.simd_kernels())
"""


def test_simd_code_paths_agree(tmp_path):
    """The kernels are compiled for baseline x86-64, AVX2+FMA and AVX-512 (run-time dispatch,
    capped by LFD_SIMD): AVX2 and AVX-512 give identical results, the baseline (no FMA) agrees
    to rounding."""
    import os
    import subprocess
    import sys

    X = lasa_txy("Worm")
    np.save(tmp_path / "X.npy", X)
    out = {}
    for level in ("none", "avx2", "avx512"):
        env = dict(os.environ, LFD_SIMD=level)
        subprocess.run([sys.executable, "-c", _SIMD_SCRIPT, str(tmp_path / "X.npy"), str(tmp_path / level)],
                       env=env, check=True)  # fmt: skip
        out[level] = np.load(tmp_path / f"{level}.npz")
    assert str(out["none"]["kernels"]) == "baseline"
    for key in ("lb", "means", "cov", "gm", "gc"):
        np.testing.assert_array_equal(out["avx2"][key], out["avx512"][key])
        _close(out["none"][key], out["avx512"][key], 1e-11)
    if str(out["avx2"]["kernels"]) == "avx2":  # the CPU has AVX2 + FMA: the paths really differ
        assert not np.array_equal(out["none"]["lb"], out["avx2"]["lb"])
