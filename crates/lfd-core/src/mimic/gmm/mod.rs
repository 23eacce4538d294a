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
//!
//! Files: [`params`] (the validated settings, [`GmmParams`]), [`model`] (the mixture,
//! [`GaussianMixture`]: densities, posteriors, sampling, BIC/AIC), [`kernels`] (the blocked,
//! vectorised log-density and E-step kernels), [`em`] (initialisation and the EM loop, [`fit`]).

pub(crate) mod em;
pub(crate) mod kernels;
pub(crate) mod model;
pub(crate) mod params;

pub use em::{fit, GmmFit};
pub use model::{GaussianMixture, SAMPLE_BLOCK};
pub use params::{CovarianceType, GmmParams, InitCovariances, InitMethod};

#[cfg(test)]
mod tests;
