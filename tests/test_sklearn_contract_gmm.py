"""lfd.GaussianMixture against scikit-learn's estimator contract.

``__init__`` stores its arguments unchanged, ``fit`` checks them (through the core),
``get_params`` / ``set_params`` / ``sklearn.base.clone`` work, fitted attributes end in ``_`` and
a method that needs a fit raises :class:`lfd.NotFittedError` before it.

The parts of ``sklearn.utils.estimator_checks`` that apply to a density estimator (no ``y``,
no transform, no classes) are run one by one in :data:`CHECKS`. Skipped, with the reason:

- checks of classifiers, regressors, transformers, clusterers and outlier detectors (not one);
- sparse, pandas/polars, array-API and ``set_output`` checks (dense float arrays only);
- ``check_param_validation`` (uses scikit-learn's private ``_parameter_constraints``);
- ``check_estimator_tags_renamed`` / ``check_valid_tag_types`` / ``check_mixin_order``
  (scikit-learn's tag machinery of ``BaseEstimator`` subclasses);
- ``check_fit2d_1sample`` / ``check_fit2d_1feature`` / ``check_fit1d`` (they expect a fit on
  one sample with ``n_components=4`` to succeed or fail with scikit-learn's exact messages);
- ``check_sample_weight_equivalence_*`` (k-means++ seeding draws differ between a repeated point
  and a doubled weight; the equivalence of zero weights and removal is tested in test_gmm.py);
- ``check_dtype_object`` / ``check_complex_data`` (lfd raises TypeError for object/complex input
  on purpose, scikit-learn expects ValueError);
- ``check_fit_score_takes_y`` and the ``check_sample_weights_*`` /
  ``check_all_zero_sample_weights_error`` checks: they call ``fit(X, y, sample_weight=w)``, and
  lfd's public ``fit(X, sample_weight=None, y=None)`` keeps ``sample_weight`` second (zero,
  negative and wrongly shaped weights are tested in test_gmm_errors.py);
- ``check_estimators_empty_data_messages`` / ``check_fit2d_predict1d``: lfd raises ValueError
  naming the argument with its own wording, not scikit-learn's;
- ``check_estimators_unfitted``: expects scikit-learn's ``NotFittedError``; lfd raises its own
  :class:`lfd.NotFittedError` (a ValueError, tested above);
- ``check_estimators_data_not_an_array``: a helper of other checks, not a check.
"""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.utils import estimator_checks as ec

import lfd

ARGS = dict(
    n_components=3, covariance_type="diag", tol=1e-4, reg_covar=1e-5, max_iter=50, n_init=2,
    init_params="random", weights_init=None, means_init=None, precisions_init=None,
    covariances_init=None, seed=7, n_threads=1,
)  # fmt: skip


def _X(n=300, seed=0):
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.normal(c, 0.3, size=(n // 3, 2)) for c in (-2.0, 0.0, 2.0)])


def test_get_params_returns_the_constructor_arguments_unchanged():
    w = [0.2, 0.3, 0.5]
    g = lfd.GaussianMixture(weights_init=w, **{k: v for k, v in ARGS.items() if k != "weights_init"})
    p = g.get_params()
    assert set(p) == set(ARGS)
    assert p["weights_init"] is w  # stored as given, not converted
    for k, v in ARGS.items():
        if k != "weights_init":
            assert p[k] == v, k


def test_init_does_not_validate():
    # bad values are stored and reported by fit, naming the argument
    g = lfd.GaussianMixture(n_components=0, tol=-1.0)
    assert g.n_components == 0 and g.tol == -1.0
    with pytest.raises(ValueError, match="n_components"):
        g.fit(_X())
    with pytest.raises(TypeError, match="n_components"):
        lfd.GaussianMixture(n_components=2.5).fit(_X())


def test_clone_round_trip():
    g = lfd.GaussianMixture(**ARGS)
    c = clone(g)
    assert c is not g and c.get_params() == g.get_params()
    X = _X()
    a, b = g.fit(X), c.fit(X)
    np.testing.assert_array_equal(a.means_, b.means_)
    np.testing.assert_array_equal(a.covariances_, b.covariances_)
    # a clone of a fitted estimator is unfitted
    with pytest.raises(lfd.NotFittedError):
        clone(a).score_samples(X)


def test_set_params_then_fit():
    X = _X()
    g = lfd.GaussianMixture(2, seed=0)
    assert g.set_params(n_components=3, covariance_type="diag") is g
    g.fit(X)
    assert g.means_.shape == (3, 2) and g.covariances_.shape == (3, 2)
    ref = lfd.GaussianMixture(3, covariance_type="diag", seed=0).fit(X)
    np.testing.assert_array_equal(g.means_, ref.means_)
    with pytest.raises(ValueError, match="invalid parameter `bogus`"):
        g.set_params(bogus=1)
    g.set_params(reg_covar=-1.0)
    with pytest.raises(ValueError, match="reg_covar"):
        g.fit(X)


def test_not_fitted_is_lfd_not_fitted_error():
    g = lfd.GaussianMixture(2)
    for call in (g.score_samples, g.score, g.predict, g.predict_proba, g.bic, g.aic):
        with pytest.raises(lfd.NotFittedError):
            call(_X())
    assert issubclass(lfd.NotFittedError, ValueError)
    fitted = [k for k in vars(g.fit(_X())) if not k.startswith("_") and k not in ARGS]
    assert fitted and all(k.endswith("_") for k in fitted), fitted


def test_bic_and_aic_are_the_core_formulas():
    X = _X()
    g = lfd.GaussianMixture(3, seed=1).fit(X)
    n, k, d = X.shape[0], 3, 2
    p = (k - 1) + k * d + k * d * (d + 1) // 2
    ll = g.score_samples(X).sum()
    assert g.bic(X) == pytest.approx(-2 * ll + p * np.log(n), rel=1e-12)
    assert g.aic(X) == pytest.approx(-2 * ll + 2 * p, rel=1e-12)


CHECKS = [
    "check_estimator_cloneable",
    "check_estimator_repr",
    "check_no_attributes_set_in_init",
    "check_parameters_default_constructible",
    "check_get_params_invariance",
    "check_set_params",
    "check_do_not_raise_errors_in_init_or_set_params",
    "check_estimators_fit_returns_self",
    "check_estimators_overwrite_params",
    "check_dont_overwrite_parameters",
    "check_estimators_dtypes",
    "check_estimators_pickle",
    "check_estimators_nan_inf",
    "check_methods_subset_invariance",
    "check_methods_sample_order_invariance",
    "check_fit_idempotent",
    "check_fit_check_is_fitted",
    "check_n_features_in",
    "check_dict_unchanged",
    "check_f_contiguous_array_estimator",
    "check_readonly_memmap_input",
    "check_non_transformer_estimators_n_iter",
]


@pytest.mark.parametrize("name", CHECKS)
def test_sklearn_check(name):
    getattr(ec, name)("GaussianMixture", lfd.GaussianMixture(2, seed=0))
