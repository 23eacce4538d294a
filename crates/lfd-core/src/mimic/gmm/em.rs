//! Fitting a mixture by expectation-maximisation (Dempster, Laird and Rubin 1977).
//!
//! * **Initialisation** (unless weights, means and covariances are all given): responsibilities
//!   from k-means labels ([`crate::kmeans`], seeded) or drawn at random and normalised per
//!   sample, then one two-pass M-step ([`mstep_from_resp`]); given parts replace the computed
//!   ones.
//! * **E-step** ([`super::kernels::estep`]): `L = sum_i w_i ln p(x_i) / sum_i w_i`, the
//!   iteration's lower bound (of the parameters *before* the M-step, scikit-learn's
//!   `lower_bound_`), and the statistics `R_k`, `S1_k`, `S2_k` around the current means.
//! * **M-step** ([`mstep_from_stats`]): `N_k = R_k + 10 eps`, `pi_k = N_k / sum_l N_l`,
//!   `mu_k = mu_k^old + S1_k / N_k`, and with `e = mu_k - mu_k^old`,
//!   `Sigma_k = (S2_k - e S1_k^T - S1_k e^T + R_k e e^T) / N_k + reg_covar I` (the diagonal only
//!   for `"diag"`).
//! * Stop when `|L_t - L_{t-1}| < tol` or after `max_iter` iterations; of `n_init` runs keep the
//!   highest final `L`. A non-finite `L` is a [`LfdError::Convergence`], a covariance that is not
//!   positive definite a [`LfdError::LinAlg`], both with advice.
//!
//! Points of weight 0 are removed before anything else (the fit equals the fit on the others).

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::kernels::{estep, n_stats, prepare};
use super::model::{check_symmetric, GaussianMixture};
use super::params::{init_cov_parts, CovarianceType, GmmParams, InitCovariances, InitMethod};
use crate::kmeans::{kmeans, KMeansParams};
use crate::mimic::input::{check_points, check_weights};
use crate::numeric::{cholesky_checked, SplitMix64};
use crate::{LfdError, Result};

/// The M-step from the statistics around the previous means `mu_old` (see the module docs).
pub(super) fn mstep_from_stats(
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

/// An M-step's `(N_k or weights, means, covariances)`.
type MStep = (DVector<f64>, DMatrix<f64>, Vec<DMatrix<f64>>);

/// The M-step from explicit responsibilities (`n x K`, row-major), two-pass (used for the
/// initialisation). Returns `(N_k, means, covariances)`; both passes poll `cancel` every
/// [`crate::error::POLL_ROWS`] points.
pub(super) fn mstep_from_resp(
    x: &DMatrix<f64>,
    w: Option<&[f64]>,
    resp: &[f64],
    k: usize,
    reg: f64,
    t: CovarianceType,
    cancel: crate::error::Cancel<'_>,
) -> Result<MStep> {
    let (n, d) = x.shape();
    let wi = |i: usize| w.map_or(1.0, |w| w[i]);
    let mut nk = DVector::from_element(k, 0.0);
    let mut means = DMatrix::zeros(k, d);
    for i in 0..n {
        if i % crate::error::POLL_ROWS == 0 {
            crate::error::poll(cancel)?;
        }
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
        if i % crate::error::POLL_ROWS == 0 {
            crate::error::poll(cancel)?;
        }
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
    Ok((nk, means, covs))
}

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

pub(super) fn advice(reg: f64) -> String {
    format!(
        "the data may be degenerate (collinear or repeated points) or a component collapsed; \
         increase reg_covar (now {reg:e}), lower n_components, or rescale the data"
    )
}

/// Fits a Gaussian mixture to the rows of `x` (`n x d`) by EM, see the module docs.
///
/// `sample_weight` (length `n`, finite, `>= 0`, not all 0) default to 1; points of weight 0 are
/// removed first. `cancel` is polled before every EM iteration (one poll per pass over the data,
/// nothing inside the E-step). Errors: [`LfdError::Shape`] / [`LfdError::NonFinite`] /
/// [`LfdError::InvalidParameter`] for bad input (naming the argument), [`LfdError::LinAlg`] when a
/// covariance is not positive definite, [`LfdError::Convergence`] when the likelihood becomes
/// non-finite, [`LfdError::Interrupted`] when `cancel` returns true.
pub fn fit(
    x: &DMatrix<f64>,
    sample_weight: Option<&[f64]>,
    params: &GmmParams,
    cancel: crate::error::Cancel<'_>,
) -> Result<GmmFit> {
    check_points(x, cancel)?;
    let (n, d) = x.shape();
    let w = check_weights(n, sample_weight, cancel)?;
    crate::error::poll(cancel)?;
    // leave out the points of weight 0, keeping the order of the others
    let (xc, wc): (std::borrow::Cow<DMatrix<f64>>, Option<Vec<f64>>) = match w {
        Some(w) if w.iter().any(|&v| v <= 0.0) => {
            let keep: Vec<usize> = (0..n).filter(|&i| w[i] > 0.0).collect();
            let xs = select_rows(x, &keep, cancel)?;
            (
                std::borrow::Cow::Owned(xs),
                Some(keep.iter().map(|&i| w[i]).collect()),
            )
        }
        other => (std::borrow::Cow::Borrowed(x), other),
    };
    crate::error::poll(cancel)?;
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

/// The rows `keep` of `x`, in order, polling `cancel` every [`crate::error::POLL_ROWS`] rows.
pub(crate) fn select_rows(
    x: &DMatrix<f64>,
    keep: &[usize],
    cancel: crate::error::Cancel<'_>,
) -> Result<DMatrix<f64>> {
    let d = x.ncols();
    let mut data = Vec::new();
    let len = crate::error::checked_len::<f64>("X", keep.len(), d)?;
    crate::error::try_reserve_for(&mut data, "X", len)?;
    for j in 0..d {
        let col = x.column(j);
        for rows in keep.chunks(crate::error::POLL_ROWS) {
            crate::error::poll(cancel)?;
            data.extend(rows.iter().map(|&i| col[i]));
        }
    }
    Ok(DMatrix::from_vec(keep.len(), d, data))
}

pub(super) fn init_covariances(
    c: &InitCovariances,
    d: usize,
    t: CovarianceType,
) -> Result<Vec<DMatrix<f64>>> {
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

pub(super) fn fit_inner(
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

            let (nk, m, c) = mstep_from_resp(
                x,
                w,
                &resp,
                k,
                params.reg_covar,
                params.covariance_type,
                cancel,
            )?;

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

pub(super) fn initial_resp(
    x: &DMatrix<f64>,
    w: Option<&[f64]>,
    params: &GmmParams,
    rng: &mut SplitMix64,
    cancel: crate::error::Cancel<'_>,
) -> Result<Vec<f64>> {
    let n = x.nrows();
    let k = params.n_components;
    let len = crate::error::checked_len::<f64>("n_components", n, k)?;
    let mut resp = crate::error::try_zeros("n_components", len)?;
    match params.init {
        InitMethod::KMeans => {
            let kp = KMeansParams::new(k)
                .map_err(|_| LfdError::invalid("n_components", "must be at least 1"))?
                .with_max_iter(params.kmeans_max_iter)?
                .with_seed(rng.next_u64());
            let km = kmeans(x, w, &kp, cancel).map_err(|e| match e {
                LfdError::InvalidParameter { name, reason } if name == "n_clusters" => {
                    LfdError::invalid("n_components", reason)
                }
                other => other,
            })?;
            for (i, &l) in km.labels.iter().enumerate() {
                if i % crate::error::POLL_ROWS == 0 {
                    crate::error::poll(cancel)?;
                }
                resp[i * k + l] = 1.0;
            }
        }
        InitMethod::Random => {
            for i in 0..n {
                if i % crate::error::POLL_ROWS == 0 {
                    crate::error::poll(cancel)?;
                }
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
