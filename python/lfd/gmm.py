"""The mimic tier: Gaussian mixtures fitted by EM, Gaussian mixture regression, the nominal path.

Ghalamzan et al. (ICRA 2015), Sec. III and V-A: the demonstrations are modelled as a Gaussian
mixture over (time, position) points, initialised by k-means with K = 4 components, and the
noise-free *nominal path* is recovered by Gaussian mixture regression (GMR) on time; points near
obstacles are left out of the fit.

- :class:`GaussianMixture`: scikit-learn's ``GaussianMixture`` surface (same EM iterates from the
  same start), plus per-sample weights (``fit(X, sample_weight)``; a weight of 0 leaves a point
  out exactly) and :meth:`GaussianMixture.regress` (GMR mean *and* covariance).
- :func:`nominal_path`: the mimic tier on :class:`lfd.Demo` objects.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from . import _check, _core
from .demo import Demo, _demo_list
from .errors import NotFittedError

__all__ = ["GaussianMixture", "NominalPath", "nominal_path"]

def _full(name: str, v, cov_type):
    """User-given covariances / precisions as (K, d, d) matrices: "diag" ones are given as (K, d)
    and laid on the diagonals (values are checked by the core)."""
    if v is None:
        return None
    a = _check.array(name, v, 2 if cov_type == "diag" else 3)
    return np.array([np.diag(r) for r in a]).reshape(a.shape + a.shape[-1:]) if cov_type == "diag" else a


def _int(name: str, v, optional: bool = False, hi: int = _check.INT_MAX):
    """The type of an integer setting, capped at the core's largest count (values are checked by
    the core)."""
    return _check.integer(name, v, None, hi, optional=optional)


class GaussianMixture(_check.Params):
    r"""A Gaussian mixture fitted by expectation-maximisation (Rust core, parallel E-step).

    The density is :math:`p(x) = \sum_{k=1}^{K} \pi_k \mathcal{N}(x; \mu_k, \Sigma_k)`. Each EM
    iteration computes the responsibilities in log space,
    :math:`\log r_{ik} = \log \pi_k + \log \mathcal{N}(x_i; \mu_k, \Sigma_k) - \log p(x_i)`
    (log-sum-exp), then the M-step with sample weights :math:`w_i`:
    :math:`N_k = \sum_i w_i r_{ik} + 10\epsilon`, :math:`\pi_k = N_k / \sum_l N_l`,
    :math:`\mu_k = \sum_i w_i r_{ik} x_i / N_k` and
    :math:`\Sigma_k = \sum_i w_i r_{ik} (x_i - \mu_k)(x_i - \mu_k)^T / N_k + \text{reg\_covar}\, I`.
    EM stops when the mean log-likelihood :math:`L = \sum_i w_i \log p(x_i) / \sum_i w_i` changes
    by less than ``tol``. These are scikit-learn's steps exactly, so that from the same start the
    iterates agree with ``sklearn.mixture.GaussianMixture`` to rounding.

    Parameters
    ----------
    n_components : int, default 4
        Number of components K (the paper uses 4).
    covariance_type : {"full", "diag"}, default "full"
        Full or diagonal covariances.
    tol : float, default 1e-3
        Convergence threshold on the change of the mean log-likelihood (0: run ``max_iter``).
    reg_covar : float, default 1e-6
        Non-negative value added to the diagonal of every covariance.
    max_iter : int, default 100
        Maximum EM iterations per initialisation (0: return the initial parameters).
    n_init : int, default 1
        Number of initialisations; the one with the highest final lower bound is kept.
    init_params : {"kmeans", "random"}, default "kmeans"
        "kmeans": hard labels of k-means (k-means++ seeding, then Lloyd iterations) and one
        M-step (the paper's initialisation); "random": random responsibilities and one M-step.
    weights_init : array_like, shape (K,), optional
        Initial weights (in [0, 1], summing to 1).
    means_init : array_like, shape (K, d), optional
        Initial means.
    precisions_init, covariances_init : array_like, optional
        Initial precisions (inverse covariances) or covariances (at most one of the two),
        shape (K, d, d) for "full" and (K, d) for "diag". When weights, means and covariances
        are all given, no initialisation method runs (as in scikit-learn).
    seed : int, default 0
        Seed of every random choice (k-means++ seeding, random responsibilities, ``sample``).
    n_threads : int, optional
        Threads of the E-step (default: all cores, or ``RAYON_NUM_THREADS``). Results do not
        depend on it.

    Attributes
    ----------
    weights_ : ndarray, shape (K,)
    means_ : ndarray, shape (K, d)
    covariances_ : ndarray, shape (K, d, d) ("full") or (K, d) ("diag")
    precisions_ : ndarray, same shape as ``covariances_``
    precisions_cholesky_ : ndarray, same shape as ``covariances_``
        Upper triangular :math:`U_k` with :math:`\Sigma_k^{-1} = U_k U_k^T` (scikit-learn's).
    converged_ : bool
    n_iter_ : int
    lower_bound_ : float
        The last iteration's lower bound (mean log-likelihood before its M-step).
    lower_bounds_ : ndarray, shape (n_iter_,)
        Every iteration's lower bound: ``lower_bounds_[t]`` is the mean log-likelihood of the
        parameters *before* the M-step of iteration ``t + 1`` (scikit-learn's convention).
    n_features_in_ : int

    References
    ----------
    A. P. Dempster, N. M. Laird, D. B. Rubin, "Maximum likelihood from incomplete data via the
    EM algorithm", J. R. Stat. Soc. B 39 (1977). S. Calinon, F. Guenter, A. Billard, "On
    learning, representing and generalizing a task in a humanoid robot", IEEE T-SMC B 37 (2007).
    """

    def __init__(
        self,
        n_components: int = 4,
        *,
        covariance_type: str = "full",
        tol: float = 1e-3,
        reg_covar: float = 1e-6,
        max_iter: int = 100,
        n_init: int = 1,
        init_params: str = "kmeans",
        weights_init=None,
        means_init=None,
        precisions_init=None,
        covariances_init=None,
        seed: int = 0,
        n_threads: Optional[int] = None,
    ):
        _check.store(self, locals())

    def __sklearn_tags__(self):
        """scikit-learn's estimator tags, read by its ``check_estimator`` (scikit-learn is an
        optional dependency of lfd, hence the import here)."""
        from sklearn.utils import Tags, TargetTags

        return Tags(
            estimator_type="density_estimator", target_tags=TargetTags(required=False),
            transformer_tags=None, classifier_tags=None, regressor_tags=None,
        )  # fmt: skip

    def _core_params(self):
        """The settings as the core's validated ``GmmParams`` (TypeError for a wrong type,
        ValueError naming the argument for a wrong value)."""
        ct = _check.string("covariance_type", self.covariance_type)
        arrays = {k: None if getattr(self, k) is None else _check.array(k, getattr(self, k), n)
                  for k, n in (("weights_init", 1), ("means_init", 2))}  # fmt: skip
        return _core.GmmParams(
            _int("n_components", self.n_components), covariance_type=ct,
            tol=_check.real("tol", self.tol, finite=False),
            reg_covar=_check.real("reg_covar", self.reg_covar, finite=False),
            max_iter=_int("max_iter", self.max_iter), n_init=_int("n_init", self.n_init),
            init_params=_check.string("init_params", self.init_params), **arrays,
            covariances_init=_full("covariances_init", self.covariances_init, ct),
            precisions_init=_full("precisions_init", self.precisions_init, ct),
            seed=_int("seed", self.seed, hi=_check.SEED_MAX),
            n_threads=_int("n_threads", self.n_threads, optional=True),
        )  # fmt: skip

    # ---- fitting ---------------------------------------------------------------------------

    def fit(self, X, sample_weight=None, y=None) -> "GaussianMixture":
        """Fits the mixture to the rows of ``X`` by EM.

        Parameters
        ----------
        X : array_like, shape (n_samples, n_features)
            The points (finite).
        sample_weight : array_like, shape (n_samples,), optional
            Non-negative frequency weights, not all 0 (default 1). Points of weight 0 are left
            out exactly: the fit equals the fit on the other points, initialisation included.
        y : ignored

        Returns
        -------
        self : GaussianMixture

        Raises
        ------
        ValueError
            Bad shapes or values (non-finite data, negative weights, more components than
            points of positive weight, fewer distinct points than components), naming the
            argument.
        lfd.LinAlgError
            A covariance is not positive definite (e.g. collinear data with ``reg_covar=0``).
        lfd.ConvergenceError
            The likelihood became non-finite.
        """
        params = self._core_params()
        X = _check.array("X", X, 2)
        w = None if sample_weight is None else _check.array("sample_weight", sample_weight, 1)
        f = params.fit(X, w)
        self._set_fitted(f.mixture, f.converged, f.n_iter, f.lower_bound, f.lower_bounds)
        return self

    def fit_predict(self, X, sample_weight=None, y=None) -> np.ndarray:
        """Fits the mixture and returns :meth:`predict` of ``X``."""
        return self.fit(X, sample_weight).predict(X)

    def _set_fitted(self, mix, converged, n_iter, lower_bound, lower_bounds) -> None:
        self._mix = mix
        self.converged_ = bool(converged)
        self.n_iter_ = int(n_iter)
        self.lower_bound_ = float(lower_bound)
        self.lower_bounds_ = np.asarray(lower_bounds, dtype=float)
        self.n_features_in_ = int(mix.dim)
        self.weights_ = mix.weights
        self.means_ = mix.means
        cov, prec, pchol = mix.covariances, mix.precisions, mix.precisions_cholesky
        if self.covariance_type == "diag":
            cov, prec, pchol = (
                np.ascontiguousarray(np.diagonal(a, axis1=1, axis2=2)) for a in (cov, prec, pchol)
            )
        self.covariances_, self.precisions_, self.precisions_cholesky_ = cov, prec, pchol

    @classmethod
    def from_parameters(cls, weights, means, covariances, covariance_type: str = "full", **kwargs):
        """A mixture with the given parameters, without fitting.

        Parameters
        ----------
        weights : array_like, shape (K,)
            Non-negative, summing to 1 (within 1e-8).
        means : array_like, shape (K, d)
        covariances : array_like, shape (K, d, d) ("full") or (K, d) ("diag")
            Symmetric positive definite.
        covariance_type : {"full", "diag"}
        **kwargs
            Other constructor parameters (e.g. ``seed`` for :meth:`sample`).

        Returns
        -------
        GaussianMixture
            With ``converged_ = False``, ``n_iter_ = 0`` and an empty ``lower_bounds_`` (no EM
            was run).
        """
        ct = _check.string("covariance_type", covariance_type)
        mix = _core.Mixture(
            _check.array("weights", weights, 1), _check.array("means", means, 2),
            _full("covariances", covariances, ct), ct,
        )  # fmt: skip
        return cls._unfitted(mix, kwargs)

    @classmethod
    def _unfitted(cls, mix, kwargs: dict) -> "GaussianMixture":
        """A mixture holding the core mixture ``mix``, as if fitted without EM."""
        gm = cls(mix.n_components, covariance_type=mix.covariance_type, **kwargs)
        gm._set_fitted(mix, False, 0, -np.inf, [])
        return gm

    # ---- using the fitted mixture -----------------------------------------------------------

    def _fitted(self):
        if getattr(self, "_mix", None) is None:
            raise NotFittedError("this GaussianMixture is not fitted yet; call fit(X) first")
        return self._mix

    def score_samples(self, X) -> np.ndarray:
        """Log-likelihood :math:`\\log p(x_i)` of every row of ``X``, shape (n_samples,)."""
        return self._fitted().score_samples(_check.array("X", X, 2), self.n_threads)

    def score(self, X, y=None) -> float:
        """Mean log-likelihood of the rows of ``X``."""
        return self._fitted().score(_check.array("X", X, 2), None, self.n_threads)

    def predict_proba(self, X) -> np.ndarray:
        """Responsibilities :math:`r_{ik}`, shape (n_samples, K); each row sums to 1."""
        return self._fitted().predict_proba(_check.array("X", X, 2), self.n_threads)

    def predict(self, X) -> np.ndarray:
        """The most probable component of every row of ``X``, shape (n_samples,)."""
        return self._fitted().predict(_check.array("X", X, 2), self.n_threads)

    def _n_parameters(self) -> int:
        return int(self._fitted().n_parameters())

    def bic(self, X) -> float:
        """Bayesian information criterion :math:`-2 n L + p \\ln n` on ``X`` (lower is better)."""
        return self._fitted().bic(_check.array("X", X, 2), self.n_threads)

    def aic(self, X) -> float:
        """Akaike information criterion :math:`-2 n L + 2 p` on ``X`` (lower is better)."""
        return self._fitted().aic(_check.array("X", X, 2), self.n_threads)

    def sample(self, n_samples: int = 1, seed: Optional[int] = None):
        """Random samples of the mixture.

        Parameters
        ----------
        n_samples : int, default 1
        seed : int, optional
            Default: the mixture's ``seed``.

        Returns
        -------
        X : ndarray, shape (n_samples, d)
            Grouped by component (as scikit-learn does).
        y : ndarray of int, shape (n_samples,)
            The component of each sample.
        """
        mix = self._fitted()
        s = self.seed if seed is None else seed
        return mix.sample(_int("n_samples", n_samples), _int("seed", s, hi=_check.SEED_MAX))

    def regress(self, X_in, in_dims=(0,)):
        r"""Gaussian mixture regression: the conditional mean and covariance of the other dimensions.

        With input dimensions :math:`I` and outputs :math:`O`, component :math:`k` gives
        :math:`m_k(x) = \mu_O + \Sigma_{OI}\Sigma_{II}^{-1}(x - \mu_I)` and
        :math:`S_k = \Sigma_{OO} - \Sigma_{OI}\Sigma_{II}^{-1}\Sigma_{IO}`, with weights
        :math:`h_k(x) \propto \pi_k \mathcal{N}(x; \mu_I, \Sigma_{II})`. The result is the mean
        :math:`m(x) = \sum_k h_k m_k` and the covariance
        :math:`C(x) = \sum_k h_k (S_k + (m_k - m)(m_k - m)^T)` of that conditional mixture.

        Parameters
        ----------
        X_in : array_like, shape (n, len(in_dims)) (or (n,) for one input dimension)
            Input values.
        in_dims : int or sequence of int, default (0,)
            The input dimensions (distinct; at least one dimension must remain as output).

        Returns
        -------
        mean : ndarray, shape (n, d_out)
        cov : ndarray, shape (n, d_out, d_out)
            The output dimensions are the others, in increasing order.

        References
        ----------
        H. G. Sung, "Gaussian mixture regression and classification", PhD thesis, Rice
        University (2004); Calinon et al. (2007).
        """
        mix = self._fitted()
        if isinstance(in_dims, (str, bytes)) or not hasattr(in_dims, "__iter__"):
            in_dims = [in_dims]  # one input dimension (an int: checked below)
        dims = [_check.integer("in_dims", v, 0) for v in in_dims]
        x = _check.array("X_in", X_in)
        if x.ndim == 1 and len(dims) == 1:
            x = x.reshape(-1, 1)
        if x.ndim != 2 or x.shape[1] != len(dims):
            raise ValueError(f"`X_in` must have shape (n, {len(dims)}), got {x.shape}")
        r = mix.regress(np.ascontiguousarray(x), dims, self.n_threads)
        return r.mean, r.cov

    # ---- persistence -------------------------------------------------------------------------

    def to_json(self) -> str:
        """The fitted mixture's parameters as JSON (``covariance_type``, ``weights``, ``means``,
        ``covariances``); :meth:`from_json` reads it back exactly."""
        return self._fitted().to_json()

    @classmethod
    def from_json(cls, s: str, **kwargs) -> "GaussianMixture":
        """A mixture from :meth:`to_json`'s output (validated); ``kwargs`` as in the constructor."""
        return cls._unfitted(_core.Mixture.from_json(_check.string("s", s)), kwargs)

    def __getstate__(self):
        state = {"params": self.get_params(), "fitted": None}
        if getattr(self, "_mix", None) is not None:
            state["fitted"] = dict(
                weights=self._mix.weights, means=self._mix.means, covariances=self._mix.covariances,
                converged=self.converged_, n_iter=self.n_iter_, lower_bound=self.lower_bound_,
                lower_bounds=self.lower_bounds_,
            )  # fmt: skip
        return state

    def __setstate__(self, state):
        self.__init__(**state["params"])
        f = state["fitted"]
        if f is not None:
            mix = _core.Mixture(f["weights"], f["means"], f["covariances"], self.covariance_type)
            self._set_fitted(mix, f["converged"], f["n_iter"], f["lower_bound"], f["lower_bounds"])

    def __repr__(self) -> str:
        fitted = ""
        if getattr(self, "_mix", None) is not None:
            fitted = f", fitted (n_iter_={self.n_iter_}, converged_={self.converged_})"
        return (
            f"GaussianMixture(n_components={self.n_components}, covariance_type={self.covariance_type!r}, "
            f"seed={self.seed}{fitted})"
        )


class NominalPath(tuple):
    """The result of :func:`nominal_path`: a ``(mean, cov)`` pair with more attributes.

    Attributes
    ----------
    mean : ndarray, shape (T, p)
        The GMR mean at the sample times: the nominal path :math:`\\zeta^N`.
    cov : ndarray, shape (T, p, p)
        The GMR covariance at the sample times.
    times : ndarray, shape (T,)
        Normalised sample times :math:`t_j = j / (T - 1)`.
    gmm : GaussianMixture
        The mixture fitted over :math:`(t, x)` (dimension 1 + p).
    n_excluded : int
        Points left out because they were within ``exclude_radius`` of an obstacle.
    """

    def __new__(cls, mean, cov, times, gmm, n_excluded):
        self = super().__new__(cls, (mean, cov))
        self.times = times
        self.gmm = gmm
        self.n_excluded = int(n_excluded)
        return self

    mean = property(lambda self: self[0], doc="The GMR mean at the sample times, (T, p).")
    cov = property(lambda self: self[1], doc="The GMR covariance at the sample times, (T, p, p).")

    def __reduce__(self):
        return (NominalPath, (self[0], self[1], self.times, self.gmm, self.n_excluded))

    def __repr__(self) -> str:
        return f"NominalPath(T={self[0].shape[0]}, p={self[0].shape[1]}, n_excluded={self.n_excluded})"


def nominal_path(
    demos: Sequence[Demo],
    n_components: int = 4,
    exclude_radius: float = 0.0,
    seed: int = 0,
    n_samples: Optional[int] = None,
    n_threads: Optional[int] = None,
) -> NominalPath:
    r"""The mimic tier: the nominal path of a set of demonstrations by GMM/GMR.

    1. Every demo is resampled to ``T`` samples by linear interpolation in normalised time
       (sample :math:`j` of the result sits at :math:`j (T_d - 1)/(T - 1)` on the demo's index
       axis; a demo of length ``T`` is kept as is). ``T`` is ``n_samples``, or the first demo's
       length.
    2. The points :math:`(t_j, x_{d,j})`, :math:`t_j = j/(T-1)`, of all demos are stacked; a
       point closer than ``exclude_radius`` to an obstacle of *its* demo gets weight 0 (paper,
       Sec. V-A: such points "do not represent the underlying nominal path").
    3. A ``n_components``-component full-covariance mixture is fitted (k-means initialisation,
       ``reg_covar=1e-6``, ``tol=1e-3``, ``max_iter=100``, the given ``seed``).
    4. GMR on :math:`t` at the ``T`` sample times gives the mean path and its covariances.

    Parameters
    ----------
    demos : sequence of lfd.Demo (or of (T_d, p) arrays)
        At least one demonstration; all of the same dimension p.
    n_components : int, default 4
    exclude_radius : float, default 0.0
        Euclidean radius around each obstacle (0: keep every point).
    seed : int, default 0
    n_samples : int, optional
        Common length T (>= 2).
    n_threads : int, optional
        Threads of the fit (results do not depend on it).

    Returns
    -------
    NominalPath
        Unpacks as ``mean, cov = nominal_path(demos)``; also has ``times``, ``gmm`` and
        ``n_excluded``.
    """
    ds = _demo_list(demos, arrays=True)
    params = _core.NominalParams(
        _int("n_components", n_components),
        exclude_radius=_check.real("exclude_radius", exclude_radius, finite=False),
        seed=_int("seed", seed, hi=_check.SEED_MAX),
        n_samples=_int("n_samples", n_samples, optional=True),
        n_threads=_int("n_threads", n_threads, optional=True),
    )
    r = _core.nominal_path([d.points for d in ds], [[o.position for o in d.obstacles] for d in ds], params)
    lbs = r.lower_bounds
    gm = GaussianMixture(params.n_components, seed=seed, n_threads=n_threads)
    gm._set_fitted(r.mixture, r.converged, r.n_iter, lbs[-1] if len(lbs) else -np.inf, lbs)
    return NominalPath(r.mean, r.cov, r.times, gm, r.n_excluded)
