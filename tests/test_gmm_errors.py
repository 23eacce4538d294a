"""Must-show 4: bad input gets a clear exception naming the argument, never a panic.

ValueError for values and shapes, TypeError for types, lfd.LinAlgError for numerical failure.
(A Rust panic would surface as pyo3's PanicException, which is not a ValueError.)
"""

import numpy as np
import pytest

import lfd
from conftest import lasa_txy


@pytest.fixture(scope="module")
def X():
    return lasa_txy("GShape")[::10].copy()


@pytest.fixture(scope="module")
def fitted(X):
    return lfd.GaussianMixture(3, seed=0).fit(X)


def test_nan_in_X(X):
    Y = X.copy()
    Y[5, 1] = np.nan
    with pytest.raises(ValueError, match="`X` contains NaN or infinite"):
        lfd.GaussianMixture(2).fit(Y)


def test_inf_in_X(X):
    Y = X.copy()
    Y[0, 0] = -np.inf
    with pytest.raises(ValueError, match="`X` contains NaN or infinite"):
        lfd.GaussianMixture(2).fit(Y)


def test_nan_in_X_of_score_samples(fitted, X):
    Y = X[:10].copy()
    Y[3, 2] = np.nan
    with pytest.raises(ValueError, match="`X`"):
        fitted.score_samples(Y)


def test_wrong_ndim_of_X(X):
    with pytest.raises(ValueError, match="`X` must be a 2-D array"):
        lfd.GaussianMixture(2).fit(X[:, 0])
    with pytest.raises(ValueError, match="`X` must be a 2-D array"):
        lfd.GaussianMixture(2).fit(X[None])


def test_empty_X():
    with pytest.raises(ValueError, match=r"`X` has shape \(0, 3\), expected \(n >= 1, d >= 1\)"):
        lfd.GaussianMixture(1).fit(np.zeros((0, 3)))


def test_wrong_number_of_features(fitted, X):
    with pytest.raises(ValueError, match=r"`X` has shape \(700, 2\), expected \(n, 3\)"):
        fitted.predict(X[:, :2])


def test_non_numeric_X():
    with pytest.raises(TypeError, match="`X`"):
        lfd.GaussianMixture(1).fit([["a", "b"], ["c", "d"]])


def test_n_components_below_one(X):
    with pytest.raises(ValueError, match="invalid `n_components`: must be at least 1"):
        lfd.GaussianMixture(0).fit(X)


def test_n_components_not_an_int(X):
    with pytest.raises(TypeError, match="`n_components` must be an int"):
        lfd.GaussianMixture(2.5).fit(X)


def test_n_components_above_positive_weight_points(X):
    w = np.zeros(len(X))
    w[:3] = 1.0
    with pytest.raises(ValueError, match="n_components.*4 components need at least 4 points .* got 3"):
        lfd.GaussianMixture(4).fit(X, sample_weight=w)


def test_n_components_above_samples(X):
    with pytest.raises(ValueError, match="n_components"):
        lfd.GaussianMixture(5).fit(X[:4])


def test_negative_weights(X):
    w = np.ones(len(X))
    w[7] = -0.5
    with pytest.raises(ValueError, match="`sample_weight`.*>= 0"):
        lfd.GaussianMixture(2).fit(X, sample_weight=w)


def test_all_zero_weights(X):
    with pytest.raises(ValueError, match="`sample_weight`.*all weights are 0"):
        lfd.GaussianMixture(2).fit(X, sample_weight=np.zeros(len(X)))


def test_nan_weights(X):
    w = np.ones(len(X))
    w[0] = np.nan
    with pytest.raises(ValueError, match="`sample_weight` contains NaN"):
        lfd.GaussianMixture(2).fit(X, sample_weight=w)


def test_weights_of_wrong_shape(X):
    with pytest.raises(ValueError, match="`sample_weight` has shape"):
        lfd.GaussianMixture(2).fit(X, sample_weight=np.ones(len(X) - 1))


def test_negative_reg_covar(X):
    with pytest.raises(ValueError, match="invalid `reg_covar`: must be finite and >= 0"):
        lfd.GaussianMixture(2, reg_covar=-1e-6).fit(X)


def test_bad_tol_and_choices(X):
    with pytest.raises(ValueError, match="`tol`"):
        lfd.GaussianMixture(2, tol=np.nan).fit(X)
    with pytest.raises(ValueError, match="`covariance_type`"):
        lfd.GaussianMixture(2, covariance_type="spherical").fit(X)
    with pytest.raises(ValueError, match="`init_params`"):
        lfd.GaussianMixture(2, init_params="k-means++").fit(X)
    with pytest.raises(ValueError, match="`n_threads`"):
        lfd.GaussianMixture(2, n_threads=0).fit(X)
    with pytest.raises(ValueError, match="`seed`"):
        lfd.GaussianMixture(2, seed=-1).fit(X)


def test_degenerate_all_points_equal():
    with pytest.raises(ValueError, match="n_components.*distinct"):
        lfd.GaussianMixture(3).fit(np.full((50, 3), 0.25))


def test_degenerate_collinear_without_regularisation():
    t = np.linspace(0.0, 1.0, 200)
    Xl = np.column_stack([t, 2.0 * t, -4.0 * t])
    with pytest.raises(lfd.LinAlgError, match="reg_covar"):
        lfd.GaussianMixture(2, reg_covar=0.0).fit(Xl)
    # the same data with the default regularisation fits
    lfd.GaussianMixture(2).fit(Xl)


def test_bad_initial_parameters(X):
    with pytest.raises(ValueError, match="`weights_init`"):
        lfd.GaussianMixture(2, weights_init=[0.5, 0.6]).fit(X)
    with pytest.raises(ValueError, match="`weights_init`"):
        lfd.GaussianMixture(2, weights_init=[1.0]).fit(X)
    with pytest.raises(ValueError, match="`means_init`"):
        lfd.GaussianMixture(2, means_init=np.zeros((2, 2))).fit(X)
    with pytest.raises(ValueError, match="`precisions_init`"):
        lfd.GaussianMixture(1, precisions_init=-np.eye(3)[None]).fit(X)
    with pytest.raises(ValueError, match="`covariances_init`"):
        lfd.GaussianMixture(1, covariances_init=np.ones((1, 3, 3))).fit(X)
    with pytest.raises(ValueError, match="at most one"):
        lfd.GaussianMixture(1, covariances_init=np.eye(3)[None], precisions_init=np.eye(3)[None]).fit(X)


def test_not_fitted(X):
    with pytest.raises(ValueError, match="not fitted"):
        lfd.GaussianMixture(2).predict(X)


def test_regress_bad_in_dims_and_inputs(fitted):
    with pytest.raises(ValueError, match="`in_dims`.*out of range"):
        fitted.regress(np.zeros((3, 1)), in_dims=[5])
    with pytest.raises(ValueError, match="`in_dims`.*repeated"):
        fitted.regress(np.zeros((3, 2)), in_dims=[0, 0])
    with pytest.raises(ValueError, match="`in_dims`.*leave at least one output"):
        fitted.regress(np.zeros((3, 3)), in_dims=[0, 1, 2])
    with pytest.raises(TypeError, match="`in_dims`"):
        fitted.regress(np.zeros(3), in_dims=["t"])
    with pytest.raises(ValueError, match="`X_in` must have shape"):
        fitted.regress(np.zeros((3, 2)), in_dims=[0])
    with pytest.raises(ValueError, match="`X_in` contains NaN"):
        fitted.regress(np.array([0.1, np.nan]), in_dims=0)


def test_sample_bad_count(fitted):
    with pytest.raises(ValueError, match="`n_samples`"):
        fitted.sample(0)


@pytest.mark.parametrize("method", ["predict", "predict_proba", "score", "score_samples", "aic", "bic"])
def test_zero_samples_raise_as_in_scikit_learn(fitted, X, method):
    # issue 25, Deliver 9: on 0 samples scikit-learn raises ValueError (check_array's
    # ensure_min_samples=1); lfd did return an empty array or NaN
    from sklearn.mixture import GaussianMixture as SkGaussianMixture

    empty = np.empty((0, X.shape[1]))
    sk = SkGaussianMixture(3, random_state=0).fit(X)
    with pytest.raises(ValueError):
        getattr(sk, method)(empty)
    with pytest.raises(ValueError, match=r"`X`.*\(0, 3\)"):
        getattr(fitted, method)(empty)
