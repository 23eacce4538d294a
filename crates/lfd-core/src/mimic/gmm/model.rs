//! A Gaussian mixture `p(x) = sum_k pi_k N(x; mu_k, Sigma_k)` and everything computed from it.
//!
//! * `ln pi_k N(x; mu_k, Sigma_k) = c_k - ||M_k (x - mu_k)||^2 / 2` with `M_k = L_k^{-1}`
//!   (`Sigma_k = L_k L_k^T`) and `c_k = ln pi_k + ln det M_k - d/2 ln 2 pi`
//!   ([`GaussianMixture::weighted_log_prob`], by the blocked kernels of [`super::kernels`]).
//! * `ln p(x) = logsumexp_k(...)` ([`GaussianMixture::score_samples`]) and the posteriors
//!   `r_k(x) = pi_k N_k(x) / p(x)` ([`GaussianMixture::predict_proba`]); a sample so far away that
//!   every density underflows is given to the component(s) nearest in Mahalanobis distance.
//! * The information criteria on `n` samples with mean log-likelihood `L` and `p` free
//!   parameters (`K - 1` weights, `K d` means, `K d (d + 1) / 2` or `K d` covariance entries):
//!   `BIC = -2 n L + p ln n`, `AIC = -2 n L + 2 p`.
//! * Samples: the count per component is multinomial with the weights, each sample
//!   `mu_k + L_k z` with `z` standard normal ([`crate::numeric::SplitMix64`], seeded).
//!
//! The mixture serialises (serde) as `{covariance_type, weights, means, covariances}`;
//! deserialising validates the parameters and rebuilds the cached factors.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::kernels::{log_prob_chunk, prepare, Prepared};
use super::params::CovarianceType;
use crate::mimic::input::check_weights;
use crate::numeric::{cholesky_checked, normalise_chunk, per_chunk, SplitMix64, CHUNK};
use crate::{LfdError, Result};

/// A fitted (or given) Gaussian mixture. Serialises (serde) as
/// `{covariance_type, weights, means, covariances}` with nested lists; deserialising validates
/// the parameters and rebuilds the cached factors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "MixtureRepr", into = "MixtureRepr")]
pub struct GaussianMixture {
    pub(super) covariance_type: CovarianceType,
    pub(super) weights: DVector<f64>,
    pub(super) means: DMatrix<f64>,
    pub(super) covariances: Vec<DMatrix<f64>>,
    pub(super) prepared: Prepared,
}

#[derive(Serialize, Deserialize)]
pub(super) struct MixtureRepr {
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

pub(super) fn matrix_from_rows(
    name: &str,
    rows: &[Vec<f64>],
    ncols: Option<usize>,
) -> Result<DMatrix<f64>> {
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
        if x.ncols() != self.dim() || x.nrows() == 0 {
            return Err(LfdError::shape(
                "X",
                format!("(n, {}) with n >= 1", self.dim()),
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
        let w = check_weights(x.nrows(), sample_weight, &crate::error::never)?;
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

    /// The work of [`GaussianMixture::sample_rows`] for `n` samples, in units of about 0.1 us
    /// (a sample costs `d^2` flops for `L z` and `d` normal draws; this counts `(d + 2)^2 / 4`
    /// units, several times the measured cost). The bindings use it to decide whether a call is
    /// long enough to watch for Ctrl-C.
    pub fn sample_work(&self, n: usize) -> usize {
        let d2 = self.dim().saturating_add(2);
        n.saturating_mul(d2.saturating_mul(d2)) / 4 + self.n_components()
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

pub(super) fn check_symmetric(name: &str, covs: &[DMatrix<f64>], t: CovarianceType) -> Result<()> {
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
pub(super) fn finite_criterion(v: f64) -> Result<f64> {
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
