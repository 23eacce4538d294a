//! Gaussian mixture models fitted by expectation-maximisation (the mimic tier's density model).
//!
//! A mixture of `K` Gaussians in `R^d`,
//!
//! ```text
//! p(x) = sum_k pi_k N(x; mu_k, Sigma_k),
//! ```
//!
//! is fitted to points `x_i` with sample weights `w_i >= 0` by EM (Dempster, Laird and Rubin
//! 1977; Calinon's GMM/GMR, the paper's reference [3]):
//!
//! * **E-step**, in log space: `log r_ik = log pi_k + log N(x_i; mu_k, Sigma_k) - log p(x_i)` with
//!   `log p(x_i) = logsumexp_k(...)`. The mean log-likelihood `L = sum_i w_i log p(x_i) / sum_i w_i`
//!   of the parameters *before* the M-step is the iteration's lower bound (scikit-learn's
//!   `lower_bound_` convention).
//! * **M-step**: `N_k = sum_i w_i r_ik + 10 eps`, `pi_k = N_k / sum_l N_l`,
//!   `mu_k = sum_i w_i r_ik x_i / N_k`,
//!   `Sigma_k = sum_i w_i r_ik (x_i - mu_k)(x_i - mu_k)^T / N_k + reg_covar I` (`"diag"`: the diagonal
//!   only).
//! * Stop when `|L_t - L_{t-1}| < tol` or after `max_iter` iterations.
//!
//! This matches scikit-learn's `GaussianMixture` step for step (the same `10 eps`, the same
//! placement of `reg_covar`, the same lower bound sequence), so that a fit started from the same
//! parameters follows the same iterates.
//!
//! **Sample weights** act as frequency weights; a weight of 0 leaves a point out exactly (the
//! points are removed before anything else happens, so even the seeded k-means initialisation
//! sees exactly the remaining points in their order).
//!
//! **Parallelism and determinism**: the E-step and the sufficient statistics of the M-step are
//! computed over fixed chunks of [`CHUNK`] samples in parallel (rayon); the per-chunk results are
//! collected in order and reduced serially, so results do not depend on the number of threads.
//! The covariance statistics are accumulated around the current means, which keeps the one-pass
//! accumulation as accurate as a two-pass one.

// The kernels index several fixed-size arrays with the same loop counters, SIMD-style.
#![allow(clippy::needless_range_loop)]

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::kmeans::{kmeans_with_cancel, KMeansParams};
use crate::numeric::exp::ln_pos_g as fln_pos_g;
#[cfg(target_arch = "x86_64")]
pub(crate) use crate::numeric::simd::has_avx2_fma;
#[cfg(all(target_arch = "x86_64", lfd_avx512))]
pub(crate) use crate::numeric::simd::has_avx512;
pub(crate) use crate::numeric::{
    cholesky_checked, exp::exp_neg as fexp_neg, lanes, madd, normalise_chunk, store, Lanes, LANES,
};
use crate::numeric::{per_chunk, sum_lanes, SplitMix64};
pub use crate::numeric::{simd_kernels, CHUNK};
use crate::{LfdError, Result};

/// Largest dimension with a specialised (unrolled) kernel; larger ones use a generic kernel.
const MAX_FIXED_DIM: usize = 8;
const MAX_STATS: usize = 1 + MAX_FIXED_DIM + MAX_FIXED_DIM * (MAX_FIXED_DIM + 1) / 2;
const LN_2PI: f64 = 1.837_877_066_409_345_3;

// ---------------------------------------------------------------------------------------------
// Parameters
// ---------------------------------------------------------------------------------------------

/// Shape of the component covariances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CovarianceType {
    /// A full `d x d` covariance per component.
    Full,
    /// A diagonal covariance per component.
    Diag,
}

impl CovarianceType {
    /// `"full"` or `"diag"`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "full" => Ok(CovarianceType::Full),
            "diag" => Ok(CovarianceType::Diag),
            _ => Err(LfdError::invalid(
                "covariance_type",
                format!("must be \"full\" or \"diag\", got {s:?}"),
            )),
        }
    }
    /// The name used by [`CovarianceType::parse`].
    pub fn as_str(&self) -> &'static str {
        match self {
            CovarianceType::Full => "full",
            CovarianceType::Diag => "diag",
        }
    }
}

/// How the responsibilities of the first M-step are chosen (when not all of weights, means and
/// covariances are given).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InitMethod {
    /// Hard labels of k-means (k-means++ seeding, Lloyd iterations): the paper's initialisation.
    KMeans,
    /// Responsibilities drawn uniformly at random and normalised per sample.
    Random,
}

impl InitMethod {
    /// `"kmeans"` or `"random"`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "kmeans" => Ok(InitMethod::KMeans),
            "random" => Ok(InitMethod::Random),
            _ => Err(LfdError::invalid(
                "init_params",
                format!("must be \"kmeans\" or \"random\", got {s:?}"),
            )),
        }
    }
}

/// User-given initial covariances, either directly or as precisions (inverse covariances).
#[derive(Debug, Clone, PartialEq)]
pub enum InitCovariances {
    /// `K` covariance matrices `d x d`.
    Covariances(Vec<DMatrix<f64>>),
    /// `K` precision matrices `d x d` (scikit-learn's `precisions_init`).
    Precisions(Vec<DMatrix<f64>>),
}

/// Validated parameters of a Gaussian mixture fit.
///
/// Defaults (set in [`GmmParams::new`]): `covariance_type = Full`, `tol = 1e-3`,
/// `reg_covar = 1e-6`, `max_iter = 100`, `n_init = 1`, `init = KMeans`, no user-given initial
/// parameters, `seed = 0`, `n_threads = None` (rayon's global pool), `kmeans_max_iter = 300`.
#[derive(Debug, Clone, PartialEq)]
pub struct GmmParams {
    n_components: usize,
    covariance_type: CovarianceType,
    tol: f64,
    reg_covar: f64,
    max_iter: usize,
    n_init: usize,
    init: InitMethod,
    weights_init: Option<DVector<f64>>,
    means_init: Option<DMatrix<f64>>,
    covariances_init: Option<InitCovariances>,
    seed: u64,
    n_threads: Option<usize>,
    kmeans_max_iter: usize,
}

impl GmmParams {
    /// Parameters for `n_components >= 1` components with the defaults above.
    pub fn new(n_components: usize) -> Result<Self> {
        if n_components < 1 {
            return Err(LfdError::invalid("n_components", "must be at least 1"));
        }
        Ok(GmmParams {
            n_components,
            covariance_type: CovarianceType::Full,
            tol: 1e-3,
            reg_covar: 1e-6,
            max_iter: 100,
            n_init: 1,
            init: InitMethod::KMeans,
            weights_init: None,
            means_init: None,
            covariances_init: None,
            seed: 0,
            n_threads: None,
            kmeans_max_iter: 300,
        })
    }

    /// Full or diagonal covariances.
    pub fn with_covariance_type(mut self, t: CovarianceType) -> Self {
        self.covariance_type = t;
        self
    }

    /// Convergence threshold on the change of the mean log-likelihood (finite, `>= 0`; 0 runs
    /// all `max_iter` iterations unless the change is exactly 0).
    pub fn with_tol(mut self, tol: f64) -> Result<Self> {
        if !(tol.is_finite() && tol >= 0.0) {
            return Err(LfdError::invalid(
                "tol",
                format!("must be finite and >= 0, got {tol}"),
            ));
        }
        self.tol = tol;
        Ok(self)
    }

    /// Non-negative value added to the diagonal of every covariance (finite, `>= 0`).
    pub fn with_reg_covar(mut self, reg_covar: f64) -> Result<Self> {
        if !(reg_covar.is_finite() && reg_covar >= 0.0) {
            return Err(LfdError::invalid(
                "reg_covar",
                format!("must be finite and >= 0, got {reg_covar}"),
            ));
        }
        self.reg_covar = reg_covar;
        Ok(self)
    }

    /// Maximum number of EM iterations per initialisation (0 returns the initial parameters).
    pub fn with_max_iter(mut self, max_iter: usize) -> Self {
        self.max_iter = max_iter;
        self
    }

    /// Number of initialisations (`>= 1`); the fit with the highest final lower bound is kept.
    pub fn with_n_init(mut self, n_init: usize) -> Result<Self> {
        crate::error::check_at_least("n_init", n_init, 1)?;
        self.n_init = n_init;
        Ok(self)
    }

    /// Initialisation method of the responsibilities.
    pub fn with_init(mut self, init: InitMethod) -> Self {
        self.init = init;
        self
    }

    /// Initial mixture weights (`K`, in `[0, 1]`, summing to 1 within `1e-8`; checked at fit).
    pub fn with_weights_init(mut self, w: Option<DVector<f64>>) -> Result<Self> {
        if let Some(w) = &w {
            if w.len() != self.n_components {
                return Err(LfdError::shape(
                    "weights_init",
                    format!("({},)", self.n_components),
                    format!("({},)", w.len()),
                ));
            }
            crate::error::check_finite("weights_init", w.iter())?;
            if w.iter().any(|&v| !(0.0..=1.0).contains(&v)) {
                return Err(LfdError::invalid(
                    "weights_init",
                    "weights must lie in [0, 1]",
                ));
            }
            let s: f64 = w.iter().sum();
            if (s - 1.0).abs() > 1e-8 {
                return Err(LfdError::invalid(
                    "weights_init",
                    format!("weights must sum to 1, got {s}"),
                ));
            }
        }
        self.weights_init = w;
        Ok(self)
    }

    /// Initial means (`K x d`; the dimension is checked at fit).
    pub fn with_means_init(mut self, m: Option<DMatrix<f64>>) -> Result<Self> {
        if let Some(m) = &m {
            if m.nrows() != self.n_components {
                return Err(LfdError::shape(
                    "means_init",
                    format!("({}, d)", self.n_components),
                    format!("({}, {})", m.nrows(), m.ncols()),
                ));
            }
            crate::error::check_finite("means_init", m.iter())?;
        }
        self.means_init = m;
        Ok(self)
    }

    /// Initial covariances or precisions (`K` symmetric positive definite `d x d` matrices;
    /// checked at fit).
    pub fn with_covariances_init(mut self, c: Option<InitCovariances>) -> Result<Self> {
        if let Some(c) = &c {
            let (name, mats) = init_cov_parts(c);
            if mats.len() != self.n_components {
                return Err(LfdError::shape(
                    name,
                    format!("({}, d, d)", self.n_components),
                    format!("({}, ...)", mats.len()),
                ));
            }
            for m in mats {
                crate::error::check_finite(name, m.iter())?;
            }
        }
        self.covariances_init = c;
        Ok(self)
    }

    /// Seed of every random choice of the fit (k-means++ seeding, random responsibilities).
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// Threads of the fit (`None`: rayon's global pool; `Some(0)` is rejected).
    pub fn with_n_threads(mut self, n_threads: Option<usize>) -> Result<Self> {
        crate::error::check_threads(n_threads)?;
        self.n_threads = n_threads;
        Ok(self)
    }

    /// Maximum Lloyd iterations of the k-means initialisation (`>= 1`).
    pub fn with_kmeans_max_iter(mut self, it: usize) -> Result<Self> {
        crate::error::check_at_least("kmeans_max_iter", it, 1)?;
        self.kmeans_max_iter = it;
        Ok(self)
    }

    /// Number of components `K`.
    pub fn n_components(&self) -> usize {
        self.n_components
    }
    /// Covariance type.
    pub fn covariance_type(&self) -> CovarianceType {
        self.covariance_type
    }
    /// Convergence threshold.
    pub fn tol(&self) -> f64 {
        self.tol
    }
    /// Diagonal regularisation.
    pub fn reg_covar(&self) -> f64 {
        self.reg_covar
    }
    /// Maximum EM iterations.
    pub fn max_iter(&self) -> usize {
        self.max_iter
    }
    /// Number of initialisations.
    pub fn n_init(&self) -> usize {
        self.n_init
    }
    /// Initialisation method.
    pub fn init(&self) -> InitMethod {
        self.init
    }
    /// Seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }
    /// Threads.
    pub fn n_threads(&self) -> Option<usize> {
        self.n_threads
    }

    /// Fits a mixture to the rows of `x` (`n x d`) with optional sample weights; see [`fit`].
    pub fn fit(&self, x: &DMatrix<f64>, sample_weight: Option<&[f64]>) -> Result<GmmFit> {
        fit(x, sample_weight, self)
    }

    /// [`GmmParams::fit`] with a cancellation hook polled once per EM iteration (see
    /// [`fit_with_cancel`]).
    pub fn fit_with_cancel(
        &self,
        x: &DMatrix<f64>,
        sample_weight: Option<&[f64]>,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<GmmFit> {
        fit_with_cancel(x, sample_weight, self, cancel)
    }
}

fn init_cov_parts(c: &InitCovariances) -> (&'static str, &Vec<DMatrix<f64>>) {
    match c {
        InitCovariances::Covariances(m) => ("covariances_init", m),
        InitCovariances::Precisions(m) => ("precisions_init", m),
    }
}

// ---------------------------------------------------------------------------------------------
// The fitted mixture
// ---------------------------------------------------------------------------------------------

/// Per-component quantities used by every density evaluation: the means, the inverse
/// `M_k = L_k^{-1}` of the Cholesky factor of `Sigma_k` (lower triangular, row-major) and
/// `c_k = ln pi_k + ln det M_k - d/2 ln 2 pi`, so that
/// `ln pi_k N(x; mu_k, Sigma_k) = c_k - ||M_k (x - mu_k)||^2 / 2`.
#[derive(Debug, Clone, PartialEq)]
struct Prepared {
    d: usize,
    k: usize,
    mu: Vec<f64>,
    prec: Vec<f64>,
    cst: Vec<f64>,
}

fn prepare(
    weights: &DVector<f64>,
    means: &DMatrix<f64>,
    covs: &[DMatrix<f64>],
    context: &dyn Fn(usize) -> String,
    advice: &str,
) -> Result<Prepared> {
    let (k, d) = means.shape();
    let mut mu = vec![0.0; k * d];
    let mut prec = vec![0.0; k * d * d];
    let mut cst = vec![0.0; k];
    for c in 0..k {
        let l = cholesky_checked(&covs[c])
            .map_err(|r| LfdError::linalg(context(c), format!("{r}; {advice}")))?;
        let m = l
            .solve_lower_triangular(&DMatrix::identity(d, d))
            .ok_or_else(|| {
                LfdError::linalg(context(c), format!("singular Cholesky factor; {advice}"))
            })?;
        let mmax = m.amax();
        if !(mmax * mmax * d as f64).is_finite() {
            return Err(LfdError::linalg(
                context(c),
                format!(
                    "the precision (inverse covariance) overflows: the covariance is too close \
                     to singular for double precision; {advice}"
                ),
            ));
        }
        let mut logdet = 0.0;
        for j in 0..d {
            mu[c * d + j] = means[(c, j)];
            logdet += m[(j, j)].ln();
            for l2 in 0..=j {
                prec[c * d * d + j * d + l2] = m[(j, l2)];
            }
        }
        cst[c] = weights[c].ln() + logdet - 0.5 * d as f64 * LN_2PI;
    }
    Ok(Prepared {
        d,
        k,
        mu,
        prec,
        cst,
    })
}

/// A fitted (or given) Gaussian mixture. Serialises (serde) as
/// `{covariance_type, weights, means, covariances}` with nested lists; deserialising validates
/// the parameters and rebuilds the cached factors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "MixtureRepr", into = "MixtureRepr")]
pub struct GaussianMixture {
    covariance_type: CovarianceType,
    weights: DVector<f64>,
    means: DMatrix<f64>,
    covariances: Vec<DMatrix<f64>>,
    prepared: Prepared,
}

#[derive(Serialize, Deserialize)]
struct MixtureRepr {
    covariance_type: CovarianceType,
    weights: Vec<f64>,
    means: Vec<Vec<f64>>,
    covariances: Vec<Vec<Vec<f64>>>,
}

impl From<GaussianMixture> for MixtureRepr {
    fn from(g: GaussianMixture) -> Self {
        let rows = |m: &DMatrix<f64>| -> Vec<Vec<f64>> {
            m.row_iter().map(|r| r.iter().cloned().collect()).collect()
        };
        MixtureRepr {
            covariance_type: g.covariance_type,
            weights: g.weights.iter().cloned().collect(),
            means: rows(&g.means),
            covariances: g.covariances.iter().map(rows).collect(),
        }
    }
}

fn matrix_from_rows(name: &str, rows: &[Vec<f64>], ncols: Option<usize>) -> Result<DMatrix<f64>> {
    let nr = rows.len();
    let nc = ncols.unwrap_or_else(|| rows.first().map_or(0, |r| r.len()));
    if rows.iter().any(|r| r.len() != nc) {
        return Err(LfdError::Format(format!(
            "`{name}`: rows of unequal length"
        )));
    }
    Ok(DMatrix::from_fn(nr, nc, |i, j| rows[i][j]))
}

impl TryFrom<MixtureRepr> for GaussianMixture {
    type Error = LfdError;
    fn try_from(r: MixtureRepr) -> Result<Self> {
        let means = matrix_from_rows("means", &r.means, None)?;
        let d = means.ncols();
        let covs = r
            .covariances
            .iter()
            .map(|c| matrix_from_rows("covariances", c, Some(d)))
            .collect::<Result<Vec<_>>>()?;
        GaussianMixture::new(DVector::from_vec(r.weights), means, covs, r.covariance_type)
    }
}

impl GaussianMixture {
    /// A mixture from its parameters: `weights` (`K`, `>= 0`, summing to 1 within `1e-8`),
    /// `means` (`K x d`), `covariances` (`K` symmetric positive definite `d x d` matrices;
    /// diagonal ones for [`CovarianceType::Diag`]).
    pub fn new(
        weights: DVector<f64>,
        means: DMatrix<f64>,
        covariances: Vec<DMatrix<f64>>,
        covariance_type: CovarianceType,
    ) -> Result<Self> {
        let (k, d) = means.shape();
        if k == 0 || d == 0 {
            return Err(LfdError::shape(
                "means",
                "(K >= 1, d >= 1)",
                format!("({k}, {d})"),
            ));
        }
        if weights.len() != k {
            return Err(LfdError::shape(
                "weights",
                format!("({k},)"),
                format!("({},)", weights.len()),
            ));
        }
        if covariances.len() != k || covariances.iter().any(|c| c.shape() != (d, d)) {
            return Err(LfdError::shape(
                "covariances",
                format!("({k}, {d}, {d})"),
                format!(
                    "({}, {:?})",
                    covariances.len(),
                    covariances.first().map(|c| c.shape())
                ),
            ));
        }
        crate::error::check_finite("weights", weights.iter())?;
        crate::error::check_finite("means", means.iter())?;
        for c in &covariances {
            crate::error::check_finite("covariances", c.iter())?;
        }
        if weights.iter().any(|&w| w < 0.0) {
            return Err(LfdError::invalid("weights", "weights must be >= 0"));
        }
        let s: f64 = weights.iter().sum();
        if (s - 1.0).abs() > 1e-8 {
            return Err(LfdError::invalid(
                "weights",
                format!("weights must sum to 1, got {s}"),
            ));
        }
        check_symmetric("covariances", &covariances, covariance_type)?;
        let prepared = prepare(
            &weights,
            &means,
            &covariances,
            &|c| format!("covariances[{c}]"),
            "give a symmetric positive definite covariance",
        )?;
        Ok(GaussianMixture {
            covariance_type,
            weights,
            means,
            covariances,
            prepared,
        })
    }

    /// Number of components `K`.
    pub fn n_components(&self) -> usize {
        self.weights.len()
    }
    /// Dimension `d`.
    pub fn dim(&self) -> usize {
        self.means.ncols()
    }
    /// Covariance type.
    pub fn covariance_type(&self) -> CovarianceType {
        self.covariance_type
    }
    /// Mixture weights `pi_k`.
    pub fn weights(&self) -> &DVector<f64> {
        &self.weights
    }
    /// Means, `K x d`.
    pub fn means(&self) -> &DMatrix<f64> {
        &self.means
    }
    /// Covariances (`K` matrices `d x d`, diagonal for [`CovarianceType::Diag`]).
    pub fn covariances(&self) -> &[DMatrix<f64>] {
        &self.covariances
    }

    /// Precision matrices `Sigma_k^{-1} = M_k^T M_k`.
    pub fn precisions(&self) -> Vec<DMatrix<f64>> {
        (0..self.n_components())
            .map(|c| {
                let m = self.inv_chol(c);
                m.transpose() * m
            })
            .collect()
    }

    /// The inverse `L_k^{-1}` of the lower Cholesky factor of `Sigma_k`.
    pub fn inv_chol(&self, c: usize) -> DMatrix<f64> {
        let d = self.dim();
        DMatrix::from_fn(d, d, |j, l| self.prepared.prec[c * d * d + j * d + l])
    }

    /// Number of free parameters: `K - 1` weights, `K d` means, and `K d (d + 1) / 2` (full) or
    /// `K d` (diag) covariance entries.
    pub fn n_parameters(&self) -> usize {
        let (k, d) = (self.n_components(), self.dim());
        let cov = match self.covariance_type {
            CovarianceType::Full => k * d * (d + 1) / 2,
            CovarianceType::Diag => k * d,
        };
        cov + k * d + k - 1
    }

    fn check_x(&self, x: &DMatrix<f64>) -> Result<()> {
        if x.ncols() != self.dim() {
            return Err(LfdError::shape(
                "X",
                format!("(n, {})", self.dim()),
                format!("({}, {})", x.nrows(), x.ncols()),
            ));
        }
        crate::error::check_finite("X", x.iter())
    }

    /// `ln pi_k N(x_i; mu_k, Sigma_k)` for every sample and component, `n x K`.
    pub fn weighted_log_prob(&self, x: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        self.check_x(x)?;
        let (n, k) = (x.nrows(), self.n_components());
        let chunks = per_chunk(n, |c0, c1| {
            let mut lp = vec![[0.0; CHUNK]; k];
            log_prob_chunk(&self.prepared, x, c0, c1, &mut lp);
            let mut out = vec![0.0; (c1 - c0) * k];
            for i in 0..c1 - c0 {
                for c in 0..k {
                    out[i * k + c] = lp[c][i];
                }
            }
            out
        });
        let flat: Vec<f64> = chunks.into_iter().flatten().collect();
        Ok(DMatrix::from_row_slice(n, k, &flat))
    }

    /// Log-likelihood `ln p(x_i)` of every sample (scikit-learn's `score_samples`).
    pub fn score_samples(&self, x: &DMatrix<f64>) -> Result<DVector<f64>> {
        self.check_x(x)?;
        let n = x.nrows();
        let chunks = per_chunk(n, |c0, c1| {
            let mut lp = vec![[0.0; CHUNK]; self.n_components()];
            let m = c1 - c0;
            let nb = log_prob_chunk(&self.prepared, x, c0, c1, &mut lp);
            let mut mx = [0.0; CHUNK];
            let mut s = [0.0; CHUNK];
            normalise_chunk::<false>(nb, &mut lp, &mut mx, &mut s);
            (0..m).map(|i| mx[i] + s[i].ln()).collect::<Vec<f64>>()
        });
        let ll = DVector::from_iterator(n, chunks.into_iter().flatten());
        // A sample so far from every component that the squared Mahalanobis distance overflows
        // has a log-likelihood below the float range: an error naming the row, not `-inf`.
        if let Some(i) = ll.iter().position(|v| !v.is_finite()) {
            return Err(LfdError::invalid(
                "X",
                format!(
                    "row {i} is so far from every component that its log-likelihood is below \
                     the float range (-1.8e308)"
                ),
            ));
        }
        Ok(ll)
    }

    /// Posterior probabilities (responsibilities) `r_ik`, `n x K`; each row sums to 1.
    pub fn predict_proba(&self, x: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        self.check_x(x)?;
        let (n, k) = (x.nrows(), self.n_components());
        let chunks = per_chunk(n, |c0, c1| {
            let mut lp = vec![[0.0; CHUNK]; k];
            let m = c1 - c0;
            let nb = log_prob_chunk(&self.prepared, x, c0, c1, &mut lp);
            let mut mx = [0.0; CHUNK];
            let mut s = [0.0; CHUNK];
            normalise_chunk::<false>(nb, &mut lp, &mut mx, &mut s);
            let mut out = vec![0.0; m * k];
            for i in 0..m {
                let inv = 1.0 / s[i];
                for c in 0..k {
                    out[i * k + c] = lp[c][i] * inv;
                }
            }
            out
        });
        let mut flat: Vec<f64> = chunks.into_iter().flatten().collect();
        for i in 0..n {
            let row = &mut flat[i * k..(i + 1) * k];
            if row.iter().any(|v| v.is_nan()) {
                self.far_proba(x, i, row);
            }
        }
        Ok(DMatrix::from_row_slice(n, k, &flat))
    }

    /// Responsibilities of a sample so far from every component that all its log-densities
    /// underflow to `-inf` (the squared Mahalanobis distance overflows): there the terms that
    /// do not grow with the distance are negligible, so the component(s) with the smallest
    /// distance, compared through `ln` of the distance computed with scaling, take all the
    /// probability (shared equally between exact ties).
    fn far_proba(&self, x: &DMatrix<f64>, i: usize, out: &mut [f64]) {
        let (k, d) = (self.n_components(), self.dim());
        let p = &self.prepared;
        let mut ln_dist = vec![f64::INFINITY; k];
        for (c, ld) in ln_dist.iter_mut().enumerate() {
            if self.weights[c] <= 0.0 || self.weights[c].is_nan() {
                continue;
            }
            // y = L^{-1} (x - mu), then ln |y|^2 with the largest |y_j| factored out
            let y: Vec<f64> = (0..d)
                .map(|j| {
                    (0..=j)
                        .map(|l| p.prec[c * d * d + j * d + l] * (x[(i, l)] - p.mu[c * d + l]))
                        .sum::<f64>()
                })
                .collect();
            let big = y.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            if big.is_finite() && big > 0.0 {
                let s: f64 = y.iter().map(|v| (v / big) * (v / big)).sum();
                *ld = 2.0 * big.ln() + s.ln();
            }
        }
        let best = ln_dist.iter().cloned().fold(f64::INFINITY, f64::min);
        let ties = ln_dist.iter().filter(|&&v| v == best).count();
        for (c, o) in out.iter_mut().enumerate() {
            *o = if ln_dist[c] == best {
                1.0 / ties as f64
            } else {
                0.0
            };
        }
    }

    /// The most probable component of every sample.
    pub fn predict(&self, x: &DMatrix<f64>) -> Result<Vec<usize>> {
        let lp = self.weighted_log_prob(x)?;
        Ok((0..lp.nrows())
            .map(|i| {
                let mut best = 0;
                for c in 1..lp.ncols() {
                    if lp[(i, c)] > lp[(i, best)] {
                        best = c;
                    }
                }
                best
            })
            .collect())
    }

    /// Mean log-likelihood `sum_i w_i ln p(x_i) / sum_i w_i` (weights default to 1).
    pub fn score(&self, x: &DMatrix<f64>, sample_weight: Option<&[f64]>) -> Result<f64> {
        let w = check_weights(x.nrows(), sample_weight)?;
        let ll = self.score_samples(x)?;
        finite_criterion(match &w {
            Some(w) => {
                ll.iter()
                    .zip(w.iter())
                    .map(|(l, w)| if *w > 0.0 { l * w } else { 0.0 })
                    .sum::<f64>()
                    / w.iter().sum::<f64>()
            }
            None => ll.mean(),
        })
    }

    /// Bayesian information criterion `-2 n L + p ln n` (`L` the mean log-likelihood of `x`,
    /// `p` = [`GaussianMixture::n_parameters`]).
    pub fn bic(&self, x: &DMatrix<f64>) -> Result<f64> {
        let n = x.nrows() as f64;
        finite_criterion(-2.0 * self.score(x, None)? * n + self.n_parameters() as f64 * n.ln())
    }

    /// Akaike information criterion `-2 n L + 2 p`.
    pub fn aic(&self, x: &DMatrix<f64>) -> Result<f64> {
        let n = x.nrows() as f64;
        finite_criterion(-2.0 * self.score(x, None)? * n + 2.0 * self.n_parameters() as f64)
    }

    /// `n` samples of the mixture and their components, grouped by component (as scikit-learn
    /// does): the number per component is multinomial with the weights, each sample
    /// `mu_k + L_k z` with `z` standard normal. Deterministic given `seed`.
    pub fn sample(&self, n: usize, seed: u64) -> Result<(DMatrix<f64>, Vec<usize>)> {
        let (x, labels) = self.sample_rows(n, seed, &crate::error::never)?;
        Ok((DMatrix::from_row_slice(n, self.dim(), &x), labels))
    }

    /// [`GaussianMixture::sample`] with the samples as one row-major buffer (`n d` values)
    /// and a cancellation hook polled every [`SAMPLE_BLOCK`] samples. The buffers are reserved
    /// up front: a request that cannot be allocated fails with [`LfdError::Memory`] naming
    /// `n_samples` before any work.
    pub fn sample_rows(
        &self,
        n: usize,
        seed: u64,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<(Vec<f64>, Vec<usize>)> {
        if n < 1 {
            return Err(LfdError::invalid("n_samples", "must be at least 1"));
        }
        let (k, d) = (self.n_components(), self.dim());
        let len = crate::error::checked_len::<f64>("n_samples (the samples)", n, d)?;
        let mut x: Vec<f64> = Vec::new();
        crate::error::try_reserve_for(&mut x, "n_samples (the samples)", len)?;
        let mut labels: Vec<usize> = Vec::new();
        crate::error::try_reserve_for(&mut labels, "n_samples (the labels)", n)?;
        let chols = (0..k)
            .map(|c| {
                cholesky_checked(&self.covariances[c])
                    .map_err(|r| LfdError::linalg(format!("sample, component {c}"), r))
            })
            .collect::<Result<Vec<_>>>()?;
        let mut rng = SplitMix64::new(seed);
        let mut cum = Vec::with_capacity(k);
        let mut acc = 0.0;
        for w in self.weights.iter() {
            acc += w;
            cum.push(acc);
        }
        let mut counts = vec![0usize; k];
        for i in 0..n {
            if i.is_multiple_of(SAMPLE_BLOCK) {
                crate::error::poll(cancel)?;
            }
            let u = rng.next_f64() * acc;
            let c = cum.partition_point(|&v| v <= u).min(k - 1);
            counts[c] += 1;
        }
        // A sample costs ~d^2 flops (`L z`): poll every SAMPLE_BLOCK / d^2 samples, so that the
        // time between polls does not grow with the dimension.
        let every = (SAMPLE_BLOCK / (d * d).max(1)).max(1);
        for (c, &cnt) in counts.iter().enumerate() {
            let l = &chols[c];
            for _ in 0..cnt {
                if labels.len().is_multiple_of(every) {
                    crate::error::poll(cancel)?;
                }
                let z = DVector::from_fn(d, |_, _| rng.next_normal());
                let v = l * z;
                for j in 0..d {
                    x.push(self.means[(c, j)] + v[j]);
                }
                labels.push(c);
            }
        }
        Ok((x, labels))
    }
}

/// [`GaussianMixture::sample_rows`] polls its cancellation hook every this many samples while
/// drawing the components, then every `SAMPLE_BLOCK / d^2` samples (at least 1) while drawing
/// the `d`-dimensional points.
pub const SAMPLE_BLOCK: usize = 1 << 16;

fn check_symmetric(name: &str, covs: &[DMatrix<f64>], t: CovarianceType) -> Result<()> {
    for (c, m) in covs.iter().enumerate() {
        let d = m.nrows();
        let scale = (0..d).map(|j| m[(j, j)].abs()).fold(0.0, f64::max);
        for j in 0..d {
            for l in 0..j {
                let (a, b) = (m[(j, l)], m[(l, j)]);
                if (a - b).abs() > 1e-10 * scale {
                    return Err(LfdError::invalid(
                        name,
                        format!("matrix {c} is not symmetric"),
                    ));
                }
                if t == CovarianceType::Diag && (a.abs() > 0.0 || b.abs() > 0.0) {
                    return Err(LfdError::invalid(
                        name,
                        format!("matrix {c} is not diagonal (covariance_type \"diag\")"),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// A mean log-likelihood or an information criterion, refused when its sum leaves the float
/// range (samples finite but so far away that their log-likelihoods add up below `-1.8e308`).
fn finite_criterion(v: f64) -> Result<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(LfdError::invalid(
            "X",
            "the samples are so far from the mixture that their total log-likelihood is below \
             the float range (-1.8e308)",
        ))
    }
}

fn check_weights(n: usize, w: Option<&[f64]>) -> Result<Option<Vec<f64>>> {
    match w {
        None => Ok(None),
        Some(w) => {
            if w.len() != n {
                return Err(LfdError::shape(
                    "sample_weight",
                    format!("({n},)"),
                    format!("({},)", w.len()),
                ));
            }
            crate::error::check_finite("sample_weight", w.iter())?;
            if w.iter().any(|&v| v < 0.0) {
                return Err(LfdError::invalid("sample_weight", "weights must be >= 0"));
            }
            if w.iter().sum::<f64>() <= 0.0 {
                return Err(LfdError::invalid(
                    "sample_weight",
                    "all weights are 0; at least one must be positive",
                ));
            }
            Ok(Some(w.to_vec()))
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Kernels
// ---------------------------------------------------------------------------------------------

/// Copies rows `c0..c1` of the column-major `x` into `buf` (one row of `CHUNK` per dimension),
/// padding up to a multiple of `LANES` with the first row. Returns the number of blocks of
/// `LANES` samples.
#[inline(always)]
fn load_chunk<const D: usize>(
    x: &DMatrix<f64>,
    c0: usize,
    c1: usize,
    buf: &mut [[f64; CHUNK]; D],
) -> usize {
    let n = x.nrows();
    let data = x.as_slice();
    let m = c1 - c0;
    let mp = m.div_ceil(LANES) * LANES;
    for (j, b) in buf.iter_mut().enumerate() {
        let col = &data[j * n + c0..j * n + c1];
        b[..m].copy_from_slice(col);
        let first = col[0];
        for v in b[m..mp].iter_mut() {
            *v = first;
        }
    }
    (mp / LANES).min(CHUNK / LANES)
}

#[inline(always)]
fn comp<const D: usize>(p: &Prepared, c: usize) -> ([f64; D], [[f64; D]; D]) {
    let mut mu = [0.0; D];
    let mut m = [[0.0; D]; D];
    for j in 0..D {
        mu[j] = p.mu[c * D + j];
        for l in 0..=j {
            m[j][l] = p.prec[c * D * D + j * D + l];
        }
    }
    (mu, m)
}

/// `x - mu` for a block of lanes, per dimension.
#[inline(always)]
fn centred<const D: usize>(xb: &[[f64; CHUNK]; D], b: usize, mu: &[f64; D]) -> [Lanes; D] {
    let mut dx = [[0.0; LANES]; D];
    for j in 0..D {
        let xj = lanes(&xb[j], b);
        for t in 0..LANES {
            dx[j][t] = xj[t] - mu[j];
        }
    }
    dx
}

/// Pass 1 (fixed `D`): `lp[c][i] = c_k - ||M_k (x_i - mu_k)||^2 / 2`.
#[inline(always)]
fn log_prob_fixed<const D: usize, const F: bool>(
    p: &Prepared,
    xb: &[[f64; CHUNK]; D],
    nb: usize,
    lp: &mut [[f64; CHUNK]],
) {
    for (c, out) in lp.iter_mut().enumerate().take(p.k) {
        let (mu, m) = comp::<D>(p, c);
        let cst = p.cst[c];
        for b in 0..nb {
            let dx = centred::<D>(xb, b, &mu);
            let mut q = [0.0; LANES];
            for j in 0..D {
                let mut y = [0.0; LANES];
                for l in 0..=j {
                    for t in 0..LANES {
                        y[t] = madd::<F>(m[j][l], dx[l][t], y[t]);
                    }
                }
                for t in 0..LANES {
                    q[t] = madd::<F>(y[t], y[t], q[t]);
                }
            }
            let mut o = [0.0; LANES];
            for t in 0..LANES {
                o[t] = cst - 0.5 * q[t];
            }
            store(out, b, o);
        }
    }
}

/// Pass 1 for any dimension (rows read from `x` directly). Returns the number of blocks.
fn log_prob_dyn(
    p: &Prepared,
    x: &DMatrix<f64>,
    c0: usize,
    c1: usize,
    lp: &mut [[f64; CHUNK]],
) -> usize {
    let (n, d) = (x.nrows(), p.d);
    let data = x.as_slice();
    let m = c1 - c0;
    let mp = m.div_ceil(LANES) * LANES;
    let mut dx = vec![0.0; d];
    for (c, out) in lp.iter_mut().enumerate().take(p.k) {
        for (i, o) in out.iter_mut().enumerate().take(mp) {
            let row = c0 + if i < m { i } else { 0 };
            for j in 0..d {
                dx[j] = data[j * n + row] - p.mu[c * d + j];
            }
            let mut q = 0.0;
            for j in 0..d {
                let mut y = 0.0;
                for (l, dxl) in dx.iter().enumerate().take(j + 1) {
                    y += p.prec[c * d * d + j * d + l] * dxl;
                }
                q += y * y;
            }
            *o = p.cst[c] - 0.5 * q;
        }
    }
    mp / LANES
}

macro_rules! dispatch_dim {
    ($d:expr, $fixed:ident, $dynamic:expr, ($($arg:expr),*)) => {
        match $d {
            1 => $fixed::<1>($($arg),*),
            2 => $fixed::<2>($($arg),*),
            3 => $fixed::<3>($($arg),*),
            4 => $fixed::<4>($($arg),*),
            5 => $fixed::<5>($($arg),*),
            6 => $fixed::<6>($($arg),*),
            7 => $fixed::<7>($($arg),*),
            8 => $fixed::<8>($($arg),*),
            _ => $dynamic,
        }
    };
}

fn log_prob_chunk_fixed<const D: usize>(
    p: &Prepared,
    x: &DMatrix<f64>,
    c0: usize,
    c1: usize,
    lp: &mut [[f64; CHUNK]],
) -> usize {
    let mut xb = [[0.0; CHUNK]; D];
    let nb = load_chunk::<D>(x, c0, c1, &mut xb);
    log_prob_fixed::<D, false>(p, &xb, nb, lp);
    nb
}

/// Weighted log-probabilities of rows `c0..c1` into `lp` (one row of `CHUNK` per component);
/// returns the number of blocks of `LANES` samples.
fn log_prob_chunk(
    p: &Prepared,
    x: &DMatrix<f64>,
    c0: usize,
    c1: usize,
    lp: &mut [[f64; CHUNK]],
) -> usize {
    dispatch_dim!(
        p.d,
        log_prob_chunk_fixed,
        log_prob_dyn(p, x, c0, c1, lp),
        (p, x, c0, c1, lp)
    )
}

/// Number of statistics per component: `R`, `S1` (d) and the upper triangle of `S2`.
const fn n_stats(d: usize) -> usize {
    1 + d + d * (d + 1) / 2
}

/// `inv_i = w_i / s_i` (0 for the padding) and `sum_i w_i (mx_i + ln s_i)`.
#[inline(always)]
fn weights_and_ll<const F: bool>(
    w: Option<&[f64]>,
    c0: usize,
    c1: usize,
    nb: usize,
    mx: &[f64; CHUNK],
    s: &[f64; CHUNK],
    inv: &mut [f64; CHUNK],
) -> f64 {
    let m = c1 - c0;
    let mut wb = [0.0; CHUNK];
    match w {
        Some(w) => wb[..m].copy_from_slice(&w[c0..c1]),
        None => wb[..m].fill(1.0),
    }
    let mut ll = [0.0; LANES];
    for b in 0..nb.min(CHUNK / LANES) {
        let (sb, mb, wv) = (lanes(s, b), lanes(mx, b), lanes(&wb, b));
        let mut o = [0.0; LANES];
        for t in 0..LANES {
            o[t] = wv[t] / sb[t];
            ll[t] = madd::<F>(wv[t], mb[t] + fln_pos_g::<F>(sb[t]), ll[t]);
        }
        store(inv, b, o);
    }
    sum_lanes(&ll)
}

/// The E-step of one chunk and its sufficient statistics around the current means:
/// `[sum w ln p, then per component R, S1 (d), S2 (upper triangle)]`.
#[inline(always)]
fn estep_chunk_fixed_impl<const D: usize, const F: bool>(
    p: &Prepared,
    x: &DMatrix<f64>,
    w: Option<&[f64]>,
    c0: usize,
    c1: usize,
) -> Vec<f64> {
    let k = p.k;
    let ns = n_stats(D);
    let mut xb = [[0.0; CHUNK]; D];
    let nb = load_chunk::<D>(x, c0, c1, &mut xb);
    let mut lp = vec![[0.0; CHUNK]; k];
    log_prob_fixed::<D, F>(p, &xb, nb, &mut lp);
    let mut mx = [0.0; CHUNK];
    let mut s = [0.0; CHUNK];
    normalise_chunk::<F>(nb, &mut lp, &mut mx, &mut s);
    let mut inv = [0.0; CHUNK];
    let mut out = vec![0.0; 1 + k * ns];
    out[0] = weights_and_ll::<F>(w, c0, c1, nb, &mx, &s, &mut inv);

    for (c, e) in lp.iter().enumerate() {
        let (mu, _) = comp::<D>(p, c);
        let mut acc = [[0.0; LANES]; MAX_STATS];
        for b in 0..nb {
            let (eb, ib) = (lanes(e, b), lanes(&inv, b));
            let mut r = [0.0; LANES];
            for t in 0..LANES {
                r[t] = eb[t] * ib[t];
            }
            let dx = centred::<D>(&xb, b, &mu);
            for t in 0..LANES {
                acc[0][t] += r[t];
            }
            for j in 0..D {
                for t in 0..LANES {
                    acc[1 + j][t] = madd::<F>(r[t], dx[j][t], acc[1 + j][t]);
                }
            }
            let mut st = 1 + D;
            for j in 0..D {
                let mut rdj = [0.0; LANES];
                for t in 0..LANES {
                    rdj[t] = r[t] * dx[j][t];
                }
                for dxl in dx.iter().skip(j) {
                    for t in 0..LANES {
                        acc[st][t] = madd::<F>(rdj[t], dxl[t], acc[st][t]);
                    }
                    st += 1;
                }
            }
        }
        let o = &mut out[1 + c * ns..1 + (c + 1) * ns];
        for (t, ot) in o.iter_mut().enumerate() {
            let a = &acc[t];
            *ot = sum_lanes(a);
        }
    }
    out
}

fn estep_chunk_fixed<const D: usize>(
    p: &Prepared,
    x: &DMatrix<f64>,
    w: Option<&[f64]>,
    c0: usize,
    c1: usize,
) -> Vec<f64> {
    #[cfg(target_arch = "x86_64")]
    {
        #[cfg(lfd_avx512)]
        if has_avx512() {
            // SAFETY: as below, for AVX-512F.
            return unsafe { estep_chunk_avx512::<D>(p, x, w, c0, c1) };
        }
        if has_avx2_fma() {
            // SAFETY: the CPU supports AVX2 and FMA (checked at run time). The function performs
            // only ordinary safe operations, compiled with wider vectors and fused multiply-adds.
            return unsafe { estep_chunk_avx2::<D>(p, x, w, c0, c1) };
        }
    }
    estep_chunk_fixed_impl::<D, false>(p, x, w, c0, c1)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn estep_chunk_avx2<const D: usize>(
    p: &Prepared,
    x: &DMatrix<f64>,
    w: Option<&[f64]>,
    c0: usize,
    c1: usize,
) -> Vec<f64> {
    estep_chunk_fixed_impl::<D, true>(p, x, w, c0, c1)
}

#[cfg(all(target_arch = "x86_64", lfd_avx512))]
#[target_feature(enable = "avx512f,fma")]
unsafe fn estep_chunk_avx512<const D: usize>(
    p: &Prepared,
    x: &DMatrix<f64>,
    w: Option<&[f64]>,
    c0: usize,
    c1: usize,
) -> Vec<f64> {
    estep_chunk_fixed_impl::<D, true>(p, x, w, c0, c1)
}

/// The E-step of one chunk for any dimension (straightforward loops, the same arithmetic).
fn estep_chunk_dyn(
    p: &Prepared,
    x: &DMatrix<f64>,
    w: Option<&[f64]>,
    c0: usize,
    c1: usize,
) -> Vec<f64> {
    let (k, d, n) = (p.k, p.d, x.nrows());
    let ns = n_stats(d);
    let data = x.as_slice();
    let m = c1 - c0;
    let mut lp = vec![[0.0; CHUNK]; k];
    let nb = log_prob_dyn(p, x, c0, c1, &mut lp);
    let mut mx = [0.0; CHUNK];
    let mut s = [0.0; CHUNK];
    normalise_chunk::<false>(nb, &mut lp, &mut mx, &mut s);
    let mut inv = [0.0; CHUNK];
    let mut out = vec![0.0; 1 + k * ns];
    out[0] = weights_and_ll::<false>(w, c0, c1, nb, &mx, &s, &mut inv);
    let mut dx = vec![0.0; d];
    for (c, e) in lp.iter().enumerate() {
        let mut acc = vec![[0.0; LANES]; ns];
        for i in 0..nb * LANES {
            let row = c0 + if i < m { i } else { 0 };
            let r = e[i] * inv[i];
            for j in 0..d {
                dx[j] = data[j * n + row] - p.mu[c * d + j];
            }
            let lane = i % LANES;
            acc[0][lane] += r;
            for j in 0..d {
                acc[1 + j][lane] += r * dx[j];
            }
            let mut t = 1 + d;
            for j in 0..d {
                let rdj = r * dx[j];
                for dxl in &dx[j..] {
                    acc[t][lane] += rdj * dxl;
                    t += 1;
                }
            }
        }
        for t in 0..ns {
            let a = &acc[t];
            out[1 + c * ns + t] = sum_lanes(a);
        }
    }
    out
}

/// The E-step over all samples: `(sum_i w_i ln p(x_i), statistics per component)`, reduced in
/// chunk order. `force_dyn` selects the generic kernel (for tests).
fn estep(
    p: &Prepared,
    x: &DMatrix<f64>,
    w: Option<&[f64]>,
    force_dyn: bool,
    cancel: crate::error::Cancel<'_>,
) -> (f64, Vec<f64>) {
    let n = x.nrows();
    let chunks = per_chunk(n, |c0, c1| {
        // One poll per ESTEP_POLL chunks; a cancelled E-step returns partial statistics, which
        // the caller discards (it polls again right after).
        if (c0 / CHUNK).is_multiple_of(ESTEP_POLL) && cancel() {
            return Vec::new();
        }
        if force_dyn {
            estep_chunk_dyn(p, x, w, c0, c1)
        } else {
            dispatch_dim!(
                p.d,
                estep_chunk_fixed,
                estep_chunk_dyn(p, x, w, c0, c1),
                (p, x, w, c0, c1)
            )
        }
    });
    let mut tot = vec![0.0; 1 + p.k * n_stats(p.d)];
    for ch in &chunks {
        for (t, v) in tot.iter_mut().zip(ch) {
            *t += v;
        }
    }
    let ll = tot[0];
    tot.remove(0);
    (ll, tot)
}

/// The E-step polls its cancellation hook once every this many chunks of [`CHUNK`] samples.
const ESTEP_POLL: usize = 64;

/// The M-step from the statistics around the previous means `mu_old` (see the module docs).
fn mstep_from_stats(
    stats: &[f64],
    mu_old: &DMatrix<f64>,
    reg: f64,
    t: CovarianceType,
) -> (DVector<f64>, DMatrix<f64>, Vec<DMatrix<f64>>) {
    let (k, d) = mu_old.shape();
    let ns = n_stats(d);
    let mut nk = DVector::zeros(k);
    let mut means = DMatrix::zeros(k, d);
    let mut covs = Vec::with_capacity(k);
    for c in 0..k {
        let st = &stats[c * ns..(c + 1) * ns];
        let r = st[0];
        let nn = r + 10.0 * f64::EPSILON;
        nk[c] = nn;
        let s1 = &st[1..1 + d];
        // mean = (S1 + R mu_old) / N; e = mean - mu_old
        let mut e = vec![0.0; d];
        for j in 0..d {
            let mj = (s1[j] + r * mu_old[(c, j)]) / nn;
            means[(c, j)] = mj;
            e[j] = mj - mu_old[(c, j)];
        }
        let mut cov = DMatrix::zeros(d, d);
        let mut tt = 1 + d;
        for j in 0..d {
            for l in j..d {
                let s2 = st[tt];
                tt += 1;
                if t == CovarianceType::Diag && l != j {
                    continue;
                }
                let v = (s2 - e[j] * s1[l] - s1[j] * e[l] + r * e[j] * e[l]) / nn;
                cov[(j, l)] = v;
                cov[(l, j)] = v;
            }
            cov[(j, j)] += reg;
        }
        covs.push(cov);
    }
    let tot = nk.sum();
    (nk / tot, means, covs)
}

/// The M-step from explicit responsibilities (`n x K`, row-major), two-pass (used for the
/// initialisation). Returns `(N_k, means, covariances)`.
fn mstep_from_resp(
    x: &DMatrix<f64>,
    w: Option<&[f64]>,
    resp: &[f64],
    k: usize,
    reg: f64,
    t: CovarianceType,
) -> (DVector<f64>, DMatrix<f64>, Vec<DMatrix<f64>>) {
    let (n, d) = x.shape();
    let wi = |i: usize| w.map_or(1.0, |w| w[i]);
    let mut nk = DVector::from_element(k, 0.0);
    let mut means = DMatrix::zeros(k, d);
    for i in 0..n {
        for c in 0..k {
            let r = wi(i) * resp[i * k + c];
            nk[c] += r;
            for j in 0..d {
                means[(c, j)] += r * x[(i, j)];
            }
        }
    }
    for c in 0..k {
        nk[c] += 10.0 * f64::EPSILON;
        for j in 0..d {
            means[(c, j)] /= nk[c];
        }
    }
    let mut covs = vec![DMatrix::zeros(d, d); k];
    let mut dx = vec![0.0; d];
    for i in 0..n {
        for c in 0..k {
            let r = wi(i) * resp[i * k + c];
            if r <= 0.0 {
                continue;
            }
            for j in 0..d {
                dx[j] = x[(i, j)] - means[(c, j)];
            }
            let cov = &mut covs[c];
            for j in 0..d {
                for l in j..d {
                    if t == CovarianceType::Diag && l != j {
                        continue;
                    }
                    cov[(j, l)] += r * dx[j] * dx[l];
                }
            }
        }
    }
    for c in 0..k {
        let cov = &mut covs[c];
        for j in 0..d {
            for l in j..d {
                let v = cov[(j, l)] / nk[c];
                cov[(j, l)] = v;
                cov[(l, j)] = v;
            }
            cov[(j, j)] += reg;
        }
    }
    (nk, means, covs)
}

// ---------------------------------------------------------------------------------------------
// Fitting
// ---------------------------------------------------------------------------------------------

/// The result of a fit: the mixture and the EM diagnostics (of the best initialisation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GmmFit {
    /// The fitted mixture (parameters after the last M-step).
    pub mixture: GaussianMixture,
    /// Whether `|L_t - L_{t-1}| < tol` was reached.
    pub converged: bool,
    /// EM iterations performed.
    pub n_iter: usize,
    /// The last lower bound `L_{n_iter}` (`-inf` when `max_iter = 0`).
    pub lower_bound: f64,
    /// Every iteration's lower bound: `lower_bounds[t-1]` is the mean log-likelihood of the
    /// parameters before the M-step of iteration `t` (scikit-learn's `lower_bounds_`).
    pub lower_bounds: Vec<f64>,
}

fn advice(reg: f64) -> String {
    format!(
        "the data may be degenerate (collinear or repeated points) or a component collapsed; \
         increase reg_covar (now {reg:e}), lower n_components, or rescale the data"
    )
}

/// Fits a Gaussian mixture to the rows of `x` (`n x d`) by EM, see the module docs.
///
/// `sample_weight` (length `n`, finite, `>= 0`, not all 0) default to 1; points of weight 0 are
/// removed first. Errors: [`LfdError::Shape`] / [`LfdError::NonFinite`] /
/// [`LfdError::InvalidParameter`] for bad input (naming the argument), [`LfdError::LinAlg`] when a
/// covariance is not positive definite, [`LfdError::Convergence`] when the likelihood becomes
/// non-finite.
pub fn fit(x: &DMatrix<f64>, sample_weight: Option<&[f64]>, params: &GmmParams) -> Result<GmmFit> {
    fit_with_cancel(x, sample_weight, params, &crate::error::never)
}

/// [`fit`] with a cancellation hook, polled before every EM iteration (one poll per pass over
/// the data, nothing inside the E-step): [`LfdError::Interrupted`] when it returns true.
pub fn fit_with_cancel(
    x: &DMatrix<f64>,
    sample_weight: Option<&[f64]>,
    params: &GmmParams,
    cancel: crate::error::Cancel<'_>,
) -> Result<GmmFit> {
    let (n, d) = x.shape();
    if n == 0 || d == 0 {
        return Err(LfdError::shape(
            "X",
            "(n >= 1, d >= 1)",
            format!("({n}, {d})"),
        ));
    }
    crate::error::check_finite("X", x.iter())?;
    let w = check_weights(n, sample_weight)?;
    // leave out the points of weight 0, keeping the order of the others
    let (xc, wc): (std::borrow::Cow<DMatrix<f64>>, Option<Vec<f64>>) = match w {
        Some(w) if w.iter().any(|&v| v <= 0.0) => {
            let keep: Vec<usize> = (0..n).filter(|&i| w[i] > 0.0).collect();
            let xs = DMatrix::from_fn(keep.len(), d, |i, j| x[(keep[i], j)]);
            (
                std::borrow::Cow::Owned(xs),
                Some(keep.iter().map(|&i| w[i]).collect()),
            )
        }
        other => (std::borrow::Cow::Borrowed(x), other),
    };
    let n_pos = xc.nrows();
    let k = params.n_components;
    if n_pos < k {
        return Err(LfdError::invalid(
            "n_components",
            format!("{k} components need at least {k} points with positive weight, got {n_pos}"),
        ));
    }
    if let Some(m) = &params.means_init {
        if m.ncols() != d {
            return Err(LfdError::shape(
                "means_init",
                format!("({k}, {d})"),
                format!("({}, {})", m.nrows(), m.ncols()),
            ));
        }
    }
    let init_covs = match &params.covariances_init {
        None => None,
        Some(c) => Some(init_covariances(c, d, params.covariance_type)?),
    };
    crate::numeric::with_threads(params.n_threads, || {
        fit_inner(&xc, wc.as_deref(), params, init_covs.as_deref(), cancel)
    })?
}

fn init_covariances(c: &InitCovariances, d: usize, t: CovarianceType) -> Result<Vec<DMatrix<f64>>> {
    let (name, mats) = init_cov_parts(c);
    for m in mats {
        if m.shape() != (d, d) {
            return Err(LfdError::shape(
                name,
                format!("({}, {d}, {d})", mats.len()),
                format!("({}, {}, {})", mats.len(), m.nrows(), m.ncols()),
            ));
        }
    }
    check_symmetric(name, mats, t)?;
    let mut out = Vec::with_capacity(mats.len());
    for (i, m) in mats.iter().enumerate() {
        let l = cholesky_checked(m).map_err(|r| {
            LfdError::invalid(
                name,
                format!("matrix {i} must be symmetric positive definite: {r}"),
            )
        })?;
        match c {
            InitCovariances::Precisions(_) => {
                // covariance = P^{-1} = L^{-T} L^{-1}
                let li = l
                    .solve_lower_triangular(&DMatrix::identity(d, d))
                    .ok_or_else(|| LfdError::invalid(name, format!("matrix {i} is singular")))?;
                let cov = li.transpose() * &li;
                out.push((&cov + cov.transpose()) * 0.5);
            }
            InitCovariances::Covariances(_) => out.push(m.clone()),
        }
    }
    Ok(out)
}

fn fit_inner(
    x: &DMatrix<f64>,
    w: Option<&[f64]>,
    params: &GmmParams,
    init_covs: Option<&[DMatrix<f64>]>,
    cancel: crate::error::Cancel<'_>,
) -> Result<GmmFit> {
    let (n, d) = x.shape();
    let k = params.n_components;
    let wsum: f64 = w.map_or(n as f64, |w| w.iter().sum());
    let mut rng = SplitMix64::new(params.seed);
    let mut best: Option<GmmFit> = None;
    for _ in 0..params.n_init {
        // initial parameters
        let all_given =
            params.weights_init.is_some() && params.means_init.is_some() && init_covs.is_some();
        let (mut weights, mut means, mut covs) = if all_given {
            (DVector::zeros(k), DMatrix::zeros(k, d), Vec::new())
        } else {
            let resp = initial_resp(x, w, params, &mut rng, cancel)?;
            let (nk, m, c) =
                mstep_from_resp(x, w, &resp, k, params.reg_covar, params.covariance_type);
            (nk / wsum, m, c)
        };
        if let Some(wi) = &params.weights_init {
            weights = wi.clone();
        }
        if let Some(mi) = &params.means_init {
            means = mi.clone();
        }
        if let Some(ci) = init_covs {
            covs = ci.to_vec();
        }
        let mut prepared = prepare(
            &weights,
            &means,
            &covs,
            &|c| format!("gmm initialisation, component {c}"),
            &advice(params.reg_covar),
        )?;
        let mut lower_bound = f64::NEG_INFINITY;
        let mut lower_bounds = Vec::new();
        let mut converged = false;
        let mut n_iter = 0;
        for it in 1..=params.max_iter {
            crate::error::poll(cancel)?;
            n_iter = it;
            let prev = lower_bound;
            let (ll, stats) = estep(&prepared, x, w, false, cancel);
            crate::error::poll(cancel)?;
            lower_bound = ll / wsum;
            lower_bounds.push(lower_bound);
            if !lower_bound.is_finite() {
                return Err(LfdError::Convergence {
                    context: "gmm EM".into(),
                    iterations: it,
                    reason: format!(
                        "the log-likelihood became {lower_bound}; {}",
                        advice(params.reg_covar)
                    ),
                });
            }
            let (wn, mn, cn) =
                mstep_from_stats(&stats, &means, params.reg_covar, params.covariance_type);
            prepared = prepare(
                &wn,
                &mn,
                &cn,
                &|c| format!("gmm M-step {it}, component {c}"),
                &advice(params.reg_covar),
            )?;
            weights = wn;
            means = mn;
            covs = cn;
            if (lower_bound - prev).abs() < params.tol {
                converged = true;
                break;
            }
        }
        let fit = GmmFit {
            mixture: GaussianMixture {
                covariance_type: params.covariance_type,
                weights,
                means,
                covariances: covs,
                prepared,
            },
            converged,
            n_iter,
            lower_bound,
            lower_bounds,
        };
        let better = match &best {
            None => true,
            Some(b) => fit.lower_bound > b.lower_bound,
        };
        if better {
            best = Some(fit);
        }
    }
    Ok(best.expect("n_init >= 1"))
}

fn initial_resp(
    x: &DMatrix<f64>,
    w: Option<&[f64]>,
    params: &GmmParams,
    rng: &mut SplitMix64,
    cancel: crate::error::Cancel<'_>,
) -> Result<Vec<f64>> {
    let n = x.nrows();
    let k = params.n_components;
    let mut resp = vec![0.0; n * k];
    match params.init {
        InitMethod::KMeans => {
            let kp = KMeansParams::new(k)
                .map_err(|_| LfdError::invalid("n_components", "must be at least 1"))?
                .with_max_iter(params.kmeans_max_iter)?
                .with_seed(rng.next_u64());
            let km = kmeans_with_cancel(x, w, &kp, cancel).map_err(|e| match e {
                LfdError::InvalidParameter { name, reason } if name == "n_clusters" => {
                    LfdError::invalid("n_components", reason)
                }
                other => other,
            })?;
            for (i, &l) in km.labels.iter().enumerate() {
                resp[i * k + l] = 1.0;
            }
        }
        InitMethod::Random => {
            for i in 0..n {
                let row = &mut resp[i * k..(i + 1) * k];
                let mut s = 0.0;
                for r in row.iter_mut() {
                    *r = rng.next_f64();
                    s += *r;
                }
                for r in row.iter_mut() {
                    *r /= s;
                }
            }
        }
    }
    Ok(resp)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(seed: u64, n: usize, d: usize) -> DMatrix<f64> {
        let mut rng = SplitMix64::new(seed);
        DMatrix::from_fn(n, d, |i, j| {
            let c = (i % 3) as f64 * 4.0;
            c + (j as f64 + 1.0) * rng.next_normal() + if j == 0 { 0.5 * c } else { 0.0 }
        })
    }

    #[test]
    fn one_component_is_the_weighted_sample_gaussian() {
        let x = data(1, 500, 3);
        let w: Vec<f64> = (0..500).map(|i| 0.5 + (i % 5) as f64).collect();
        let p = GmmParams::new(1).unwrap().with_reg_covar(1e-3).unwrap();
        let f = p.fit(&x, Some(&w)).unwrap();
        let ws: f64 = w.iter().sum();
        let nn = ws + 10.0 * f64::EPSILON;
        let mean: Vec<f64> = (0..3)
            .map(|j| (0..500).map(|i| w[i] * x[(i, j)]).sum::<f64>() / nn)
            .collect();
        for j in 0..3 {
            assert!((f.mixture.means()[(0, j)] - mean[j]).abs() < 1e-12);
            for l in 0..3 {
                let c: f64 = (0..500)
                    .map(|i| w[i] * (x[(i, j)] - mean[j]) * (x[(i, l)] - mean[l]))
                    .sum::<f64>()
                    / nn
                    + if j == l { 1e-3 } else { 0.0 };
                assert!((f.mixture.covariances()[0][(j, l)] - c).abs() < 1e-11 * c.abs().max(1.0));
            }
        }
        assert!((f.mixture.weights()[0] - 1.0).abs() < 1e-15);
        // the second iteration's lower bound is the weighted mean log-density of the fit
        let ll = f.mixture.score(&x, Some(&w)).unwrap();
        assert!((f.lower_bounds[1] - ll).abs() < 1e-12 * ll.abs());
    }

    #[test]
    fn fixed_and_generic_kernels_agree() {
        for d in [1, 2, 3, 5] {
            let x = data(2, 700, d);
            let f = GmmParams::new(3)
                .unwrap()
                .with_max_iter(3)
                .fit(&x, None)
                .unwrap();
            let g = &f.mixture;
            let (ll1, s1) = estep(&g.prepared, &x, None, false, &crate::error::never);
            let (ll2, s2) = estep(&g.prepared, &x, None, true, &crate::error::never);
            assert!((ll1 - ll2).abs() < 1e-10 * ll1.abs(), "d={d}");
            for (a, b) in s1.iter().zip(&s2) {
                assert!((a - b).abs() < 1e-9 * a.abs().max(1.0), "d={d}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn threads_do_not_change_the_result() {
        let x = data(3, 3000, 3);
        let p = GmmParams::new(4)
            .unwrap()
            .with_tol(0.0)
            .unwrap()
            .with_max_iter(20);
        let a = p
            .clone()
            .with_n_threads(Some(1))
            .unwrap()
            .fit(&x, None)
            .unwrap();
        let b = p.with_n_threads(Some(2)).unwrap().fit(&x, None).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn likelihood_never_decreases_and_resp_sum_to_one() {
        let x = data(4, 2000, 2);
        let f = GmmParams::new(5)
            .unwrap()
            .with_tol(0.0)
            .unwrap()
            .with_max_iter(60)
            .with_init(InitMethod::Random)
            .fit(&x, None)
            .unwrap();
        for w in f.lower_bounds.windows(2) {
            assert!(w[1] >= w[0] - 1e-12 * w[0].abs(), "{} then {}", w[0], w[1]);
        }
        let r = f.mixture.predict_proba(&x).unwrap();
        for i in 0..r.nrows() {
            assert!((r.row(i).sum() - 1.0).abs() < 1e-13);
        }
        let ss = f.mixture.score_samples(&x).unwrap();
        let wl = f.mixture.weighted_log_prob(&x).unwrap();
        for i in 0..x.nrows() {
            let row: Vec<f64> = wl.row(i).iter().cloned().collect();
            assert!((ss[i] - crate::numeric::log_sum_exp(&row)).abs() < 1e-12);
        }
    }

    #[test]
    fn zero_weights_equal_removal() {
        let x = data(5, 900, 3);
        let mut w = vec![1.0; 900];
        for i in (0..900).step_by(7) {
            w[i] = 0.0;
        }
        let keep: Vec<usize> = (0..900).filter(|&i| w[i] > 0.0).collect();
        let xs = DMatrix::from_fn(keep.len(), 3, |i, j| x[(keep[i], j)]);
        let p = GmmParams::new(3).unwrap().with_seed(11);
        assert_eq!(p.fit(&x, Some(&w)).unwrap(), p.fit(&xs, None).unwrap());
    }

    #[test]
    fn serde_round_trip() {
        let x = data(6, 400, 2);
        let f = GmmParams::new(2).unwrap().fit(&x, None).unwrap();
        let s = serde_json::to_string(&f.mixture).unwrap();
        let g: GaussianMixture = serde_json::from_str(&s).unwrap();
        assert_eq!(g, f.mixture);
        let bad = s.replace("\"full\"", "\"spherical\"");
        assert!(serde_json::from_str::<GaussianMixture>(&bad).is_err());
    }

    #[test]
    fn bad_inputs_are_errors() {
        let mut x = data(7, 50, 2);
        let p = GmmParams::new(2).unwrap();
        assert!(matches!(
            p.fit(&x, Some(&[1.0; 3])),
            Err(LfdError::Shape { .. })
        ));
        let mut w = vec![1.0; 50];
        w[3] = -1.0;
        assert!(
            matches!(p.fit(&x, Some(&w)), Err(LfdError::InvalidParameter { ref name, .. }) if name == "sample_weight")
        );
        assert!(
            matches!(p.fit(&x, Some(&[0.0; 50])), Err(LfdError::InvalidParameter { ref name, .. }) if name == "sample_weight")
        );
        let mut w = vec![0.0; 50];
        w[0] = 1.0;
        assert!(
            matches!(p.fit(&x, Some(&w)), Err(LfdError::InvalidParameter { ref name, .. }) if name == "n_components")
        );
        assert!(GmmParams::new(0).is_err());
        assert!(GmmParams::new(1).unwrap().with_reg_covar(-1.0).is_err());
        // collinear data without regularisation
        let xl = DMatrix::from_fn(40, 2, |i, j| (i as f64) * (j as f64 + 1.0));
        let p0 = GmmParams::new(1).unwrap().with_reg_covar(0.0).unwrap();
        assert!(matches!(p0.fit(&xl, None), Err(LfdError::LinAlg { .. })));
        // all points equal
        let xe = DMatrix::from_element(30, 2, 0.5);
        assert!(
            matches!(p.fit(&xe, None), Err(LfdError::InvalidParameter { ref name, .. }) if name == "n_components")
        );
        x[(1, 1)] = f64::INFINITY;
        assert!(matches!(p.fit(&x, None), Err(LfdError::NonFinite { .. })));
    }
}
