//! The mimic tier's nominal path (paper Sec. III and V-A).
//!
//! The demonstrations are resampled to a common
//! length `T` (linear interpolation in normalised time), stacked as `(t, x)` points with
//! `t_j = j / (T - 1)`, points closer than `exclude_radius` to an obstacle of their demonstration
//! get weight 0 (they "do not represent the underlying nominal path"), a `K`-component GMM is
//! fitted (k-means initialisation) and GMR conditions it on `t` at the `T` sample times.
//! With [`NominalParams::with_soft_exclusion`] the hard radius becomes a smooth down-weighting,
//! `w = 1 - exp(-d^2 / r^2)` with `d` the distance to the nearest obstacle of the point's demo and
//! `r = exclude_radius` (weight 0.63 at `d = r`, 0.98 at `2 r`).

use nalgebra::{DMatrix, DVector};

use super::gmr::regress;
use crate::gmm::{self, GaussianMixture, GmmParams};
use crate::{LfdError, Result};

/// Resamples a path of `T_d >= 2` samples (rows of `points`, equally spaced in time) to `t >= 2`
/// samples by linear interpolation in normalised time: sample `j` sits at `s = j (T_d - 1)/(t - 1)`
/// of the original index axis. The index arithmetic is exact, so `t = T_d` returns the input.
/// `cancel` is polled every [`crate::error::POLL_ROWS`] output samples.
pub fn resample(
    points: &DMatrix<f64>,
    t: usize,
    cancel: crate::error::Cancel<'_>,
) -> Result<DMatrix<f64>> {
    let (td, p) = points.shape();
    if td < 2 {
        return Err(LfdError::shape(
            "demos",
            "(T >= 2, p)",
            format!("({td}, {p})"),
        ));
    }
    if t < 2 {
        return Err(LfdError::invalid(
            "n_samples",
            format!("must be at least 2, got {t}"),
        ));
    }
    let len = crate::error::checked_len::<f64>("n_samples", t, p)?;
    let mut out = DMatrix::from_vec(t, p, crate::error::try_zeros("n_samples", len)?);
    for j in 0..t {
        if j % crate::error::POLL_ROWS == 0 {
            crate::error::poll(cancel)?;
        }
        let num = j * (td - 1);
        let i0 = (num / (t - 1)).min(td - 1);
        let rem = num - i0 * (t - 1);
        if rem == 0 {
            for c in 0..p {
                out[(j, c)] = points[(i0, c)];
            }
        } else {
            let f = rem as f64 / (t - 1) as f64;
            for c in 0..p {
                out[(j, c)] = (1.0 - f) * points[(i0, c)] + f * points[(i0 + 1, c)];
            }
        }
    }
    Ok(out)
}

/// Validated parameters of [`nominal_path`].
///
/// Defaults (set in [`NominalParams::new`]): the GMM of [`GmmParams::new`] (k-means
/// initialisation, `reg_covar = 1e-6`, `tol = 1e-3`, `max_iter = 100`, `seed = 0`),
/// `exclude_radius = 0` (no point is left out), `n_samples = None` (the first demo's length).
#[derive(Debug, Clone, PartialEq)]
pub struct NominalParams {
    gmm: GmmParams,
    exclude_radius: f64,
    soft_exclusion: bool,
    n_samples: Option<usize>,
}

impl NominalParams {
    /// Parameters with a `n_components`-component mixture (the paper uses 4).
    pub fn new(n_components: usize) -> Result<Self> {
        Ok(NominalParams {
            gmm: GmmParams::new(n_components)?,
            exclude_radius: 0.0,
            soft_exclusion: false,
            n_samples: None,
        })
    }
    /// Points closer than this (Euclidean) to an obstacle of their demo get weight 0
    /// (finite, `>= 0`).
    pub fn with_exclude_radius(mut self, r: f64) -> Result<Self> {
        crate::error::check_non_negative("exclude_radius", r)?;
        self.exclude_radius = r;
        Ok(self)
    }
    /// Down-weight points near obstacles smoothly, `w = 1 - exp(-d^2 / exclude_radius^2)`,
    /// instead of leaving out those within `exclude_radius` (see the module docs).
    pub fn with_soft_exclusion(mut self, soft: bool) -> Self {
        self.soft_exclusion = soft;
        self
    }
    /// Common length `T` of the resampled demos (`>= 2`; `None`: the first demo's length).
    pub fn with_n_samples(mut self, n: Option<usize>) -> Result<Self> {
        if let Some(t) = n {
            if t < 2 {
                return Err(LfdError::invalid(
                    "n_samples",
                    format!("must be at least 2, got {t}"),
                ));
            }
        }
        self.n_samples = n;
        Ok(self)
    }
    /// Seed of the GMM fit.
    pub(crate) fn with_seed(mut self, seed: u64) -> Self {
        self.gmm = self.gmm.with_seed(seed);
        self
    }
    /// Replaces the GMM parameters (the number of components included).
    pub fn with_gmm(mut self, gmm: GmmParams) -> Self {
        self.gmm = gmm;
        self
    }
    /// GMM parameters.
    pub fn gmm(&self) -> &GmmParams {
        &self.gmm
    }
    /// Exclusion radius.
    pub fn exclude_radius(&self) -> f64 {
        self.exclude_radius
    }
    /// Common length, if fixed.
    pub fn n_samples(&self) -> Option<usize> {
        self.n_samples
    }
    /// The worst-case work of [`nominal_path`] on demos of the given lengths in dimension `p`,
    /// in units of about 0.1 us: stacking (`T (1 + p)` values per demo), the mixture's
    /// [`GmmParams::fit_work`] on the `D T` stacked points and GMR at the `T` times. `T` is
    /// `n_samples` or the first demo's length. The bindings use it to decide whether a call is
    /// long enough to watch for Ctrl-C.
    pub fn work(&self, demo_lengths: &[usize], p: usize) -> usize {
        let t = self
            .n_samples
            .unwrap_or(demo_lengths.first().copied().unwrap_or(0));
        let read: usize = demo_lengths.iter().fold(0, |a, &l| a.saturating_add(l));
        let points = t.saturating_mul(demo_lengths.len());
        let d1 = p.saturating_add(2);
        let stack = read.saturating_add(points).saturating_mul(d1) / 10;
        let gmr = t
            .saturating_mul(self.gmm.n_components())
            .saturating_mul(d1.saturating_mul(d1))
            / 10;
        stack
            .saturating_add(self.gmm.fit_work(points, p.saturating_add(1)))
            .saturating_add(gmr)
    }
    /// Whether points near obstacles are down-weighted smoothly rather than left out.
    pub fn soft_exclusion(&self) -> bool {
        self.soft_exclusion
    }
}

/// The mimic tier's result.
#[derive(Debug, Clone, PartialEq)]
pub struct NominalPath {
    /// Normalised sample times `t_j = j / (T - 1)`, length `T`.
    pub times: DVector<f64>,
    /// GMR mean at each time, `T x p`.
    pub mean: DMatrix<f64>,
    /// GMR covariance at each time, `T` matrices `p x p`.
    pub cov: Vec<DMatrix<f64>>,
    /// The fitted mixture over `(t, x)`, dimension `1 + p`.
    pub mixture: GaussianMixture,
    /// Whether EM converged.
    pub converged: bool,
    /// EM iterations.
    pub n_iter: usize,
    /// The EM lower bounds (mean log-likelihood before each M-step), see [`gmm::GmmFit`].
    pub lower_bounds: Vec<f64>,
    /// Points left out (weight 0) because they were near an obstacle (with soft exclusion: only
    /// points on an obstacle's centre).
    pub n_excluded: usize,
    /// All stacked points (`number of demos * T`).
    pub n_points: usize,
}

/// The nominal path of a set of demonstrations (see the module docs).
///
/// `demos`: `D >= 1` paths, each `T_d x p` (`T_d >= 2`, the same `p` for all). `obstacles`:
/// either empty (no obstacles) or one list per demo of obstacle positions (length `p`). `cancel`
/// is polled between EM iterations. The stacked `(t, x)` points (`D T (1 + p)` values) are
/// reserved up front: a `n_samples` that cannot be allocated fails with [`LfdError::Memory`].
pub fn nominal_path(
    demos: &[DMatrix<f64>],
    obstacles: &[Vec<DVector<f64>>],
    params: &NominalParams,
    cancel: crate::error::Cancel<'_>,
) -> Result<NominalPath> {
    let st = stack(demos, obstacles, params, cancel)?;

    crate::error::poll(cancel)?;
    let fit = fit_stacked(&st, &params.gmm, cancel)?;
    let (times, n_excluded, n_points, t) = (st.times, st.n_excluded, st.n_points, st.t);
    let tq = DMatrix::from_column_slice(t, 1, times.as_slice());
    let reg =
        crate::numeric::with_threads(params.gmm.n_threads(), || regress(&fit.mixture, &[0], &tq))??;
    Ok(NominalPath {
        times,
        mean: reg.mean_matrix(),
        cov: (0..t).map(|i| reg.cov_matrix(i)).collect(),
        mixture: fit.mixture,
        converged: fit.converged,
        n_iter: fit.n_iter,
        lower_bounds: fit.lower_bounds,
        n_excluded,
        n_points,
    })
}

/// The stacked `(t, x)` points of all demos and their weights (see the module docs).
pub(crate) struct Stacked {
    /// `(D T) x (1 + p)`: row `d T + j` is `(t_j, x_d(t_j))`.
    pub x: DMatrix<f64>,
    /// Weight of every row (1; 0 or `1 - exp(-d^2 / r^2)` near obstacles).
    pub w: Vec<f64>,
    /// `t_j = j / (T - 1)`.
    pub times: DVector<f64>,
    /// Rows of weight 0.
    pub n_excluded: usize,
    /// All rows, `D T`.
    pub n_points: usize,
    /// Common length `T`.
    pub t: usize,
}

/// Checks the demos and obstacles, resamples the demos to the common length and stacks their
/// `(t, x)` points with their weights. Fails naming `exclude_radius` when every weight is 0.
/// Every pass polls `cancel` every [`crate::error::POLL_ROWS`] rows (millions of points take a
/// noticeable time to check, resample and stack).
pub(crate) fn stack(
    demos: &[DMatrix<f64>],
    obstacles: &[Vec<DVector<f64>>],
    params: &NominalParams,
    cancel: crate::error::Cancel<'_>,
) -> Result<Stacked> {
    if demos.is_empty() {
        return Err(LfdError::invalid(
            "demos",
            "give at least one demonstration",
        ));
    }
    let p = demos[0].ncols();
    if p == 0 {
        return Err(LfdError::shape(
            "demos",
            "(T, p >= 1)",
            format!("({}, 0)", demos[0].nrows()),
        ));
    }
    for (i, d) in demos.iter().enumerate() {
        if d.ncols() != p {
            return Err(LfdError::invalid(
                "demos",
                format!("demo {i} has dimension {}, demo 0 has {p}", d.ncols()),
            ));
        }
        if d.nrows() < 2 {
            return Err(LfdError::invalid(
                "demos",
                format!("demo {i} has {} samples; at least 2 are needed", d.nrows()),
            ));
        }
        crate::error::check_finite_polled("demos", d.as_slice(), cancel)?;
    }
    if !obstacles.is_empty() && obstacles.len() != demos.len() {
        return Err(LfdError::invalid(
            "obstacles",
            format!(
                "give one obstacle list per demo ({}), got {}",
                demos.len(),
                obstacles.len()
            ),
        ));
    }
    for list in obstacles {
        for o in list {
            if o.len() != p {
                return Err(LfdError::shape(
                    "obstacles",
                    format!("({p},)"),
                    format!("({},)", o.len()),
                ));
            }
            crate::error::check_finite("obstacles", o.iter())?;
        }
    }
    let t = params.n_samples.unwrap_or(demos[0].nrows());
    let n_points = crate::error::checked_len::<f64>("n_samples", demos.len(), t)?;
    let len = crate::error::checked_len::<f64>("n_samples", n_points, 1 + p)?;
    let mut x = DMatrix::from_vec(n_points, 1 + p, crate::error::try_zeros("n_samples", len)?);
    let mut w = crate::error::try_zeros("n_samples", n_points)?;
    w.fill(1.0);
    let times = DVector::from_fn(t, |j, _| j as f64 / (t - 1) as f64);
    let r2 = params.exclude_radius * params.exclude_radius;
    for (di, demo) in demos.iter().enumerate() {
        let rs = resample(demo, t, cancel)?;
        for j in 0..t {
            if j % crate::error::POLL_ROWS == 0 {
                crate::error::poll(cancel)?;
            }
            let row = di * t + j;
            x[(row, 0)] = times[j];
            for c in 0..p {
                x[(row, 1 + c)] = rs[(j, c)];
            }
            if params.exclude_radius > 0.0 {
                if let Some(list) = obstacles.get(di) {
                    let d2 = list
                        .iter()
                        .map(|o| (0..p).map(|c| (rs[(j, c)] - o[c]).powi(2)).sum::<f64>())
                        .fold(f64::INFINITY, f64::min);
                    if params.soft_exclusion {
                        w[row] = -(-d2 / r2).exp_m1();
                    } else if d2 < r2 {
                        w[row] = 0.0;
                    }
                }
            }
        }
    }
    let n_excluded = w.iter().filter(|&&v| v <= 0.0).count();
    if n_excluded == n_points {
        return Err(LfdError::invalid(
            "exclude_radius",
            "every point is within exclude_radius of an obstacle; lower it",
        ));
    }
    Ok(Stacked {
        x,
        w,
        times,
        n_excluded,
        n_points,
        t,
    })
}

/// Fits the mixture of `gmm_params` to stacked points (weights passed only when some is
/// below 1, so that an unweighted fit is bit-identical to a fit without weights).
pub(crate) fn fit_stacked(
    st: &Stacked,
    gmm_params: &GmmParams,
    cancel: crate::error::Cancel<'_>,
) -> Result<gmm::GmmFit> {
    let weighted = st.w.iter().any(|&v| v < 1.0);
    gmm::fit(
        &st.x,
        if weighted { Some(&st.w) } else { None },
        gmm_params,
        cancel,
    )
    .map_err(|e| match e {
        LfdError::InvalidParameter { name, reason }
            if name == "n_components" && st.n_excluded > 0 =>
        {
            LfdError::invalid(
                "n_components",
                format!(
                    "{reason} (after leaving out {} points within exclude_radius)",
                    st.n_excluded
                ),
            )
        }
        other => other,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gmr::regress;

    #[test]
    fn resample_is_exact_on_equal_length_and_linear_otherwise() {
        let pts = DMatrix::from_fn(11, 2, |i, j| (i * i) as f64 + j as f64);
        assert_eq!(resample(&pts, 11, &crate::error::never).unwrap(), pts);
        let r = resample(&pts, 21, &crate::error::never).unwrap();
        for j in 0..21 {
            let s = j as f64 / 2.0;
            let (i0, f) = (s.floor() as usize, s - s.floor());
            let v = if f > 0.0 {
                (1.0 - f) * pts[(i0, 0)] + f * pts[(i0 + 1, 0)]
            } else {
                pts[(i0, 0)]
            };
            assert!((r[(j, 0)] - v).abs() < 1e-12);
        }
        assert_eq!(r[(20, 1)], pts[(10, 1)]);
    }

    #[test]
    fn nominal_of_identical_straight_demos_is_the_line() {
        let demos: Vec<DMatrix<f64>> = (0..3)
            .map(|k| {
                DMatrix::from_fn(50 + 10 * k, 2, |i, j| {
                    let s = i as f64 / (49 + 10 * k) as f64;
                    if j == 0 {
                        2.0 * s
                    } else {
                        1.0 - s
                    }
                })
            })
            .collect();
        let np = nominal_path(
            &demos,
            &[],
            &NominalParams::new(3).unwrap(),
            &crate::error::never,
        )
        .unwrap();
        assert_eq!(np.mean.nrows(), 50);
        for j in 0..50 {
            let s = j as f64 / 49.0;
            assert!(
                (np.mean[(j, 0)] - 2.0 * s).abs() < 1e-3,
                "{j}: {}",
                np.mean[(j, 0)]
            );
            assert!((np.mean[(j, 1)] - (1.0 - s)).abs() < 1e-3);
        }
        // exclusion: an obstacle near the middle of demo 0 leaves its points out
        let obs = vec![vec![DVector::from_vec(vec![1.0, 0.5])], vec![], vec![]];
        let np2 = nominal_path(
            &demos,
            &obs,
            &NominalParams::new(3)
                .unwrap()
                .with_exclude_radius(0.1)
                .unwrap(),
            &crate::error::never,
        )
        .unwrap();
        assert!(np2.n_excluded > 0 && np2.n_excluded < 50);
        let all = nominal_path(
            &demos,
            &obs,
            &NominalParams::new(3)
                .unwrap()
                .with_exclude_radius(100.0)
                .unwrap(),
            &crate::error::never,
        );
        assert!(all.is_ok(), "only demo 0 has the obstacle");
        let obs_all = vec![vec![DVector::from_vec(vec![1.0, 0.5])]; 3];
        let e = nominal_path(
            &demos,
            &obs_all,
            &NominalParams::new(3)
                .unwrap()
                .with_exclude_radius(100.0)
                .unwrap(),
            &crate::error::never,
        );
        assert!(
            matches!(e, Err(LfdError::InvalidParameter { ref name, .. }) if name == "exclude_radius")
        );
        // soft exclusion: the mixture fitted with the weights 1 - exp(-d^2 / r^2) of each point
        let r = 0.1;
        let soft = nominal_path(
            &demos,
            &obs,
            &NominalParams::new(3)
                .unwrap()
                .with_exclude_radius(r)
                .unwrap()
                .with_soft_exclusion(true),
            &crate::error::never,
        )
        .unwrap();
        assert_eq!(soft.n_excluded, 0);
        let t = 50;
        let mut x = DMatrix::zeros(3 * t, 3);
        let mut w = vec![1.0; 3 * t];
        for (di, demo) in demos.iter().enumerate() {
            let d = resample(demo, t, &crate::error::never).unwrap();
            for j in 0..t {
                x[(di * t + j, 0)] = j as f64 / (t - 1) as f64;
                x[(di * t + j, 1)] = d[(j, 0)];
                x[(di * t + j, 2)] = d[(j, 1)];
                if di == 0 {
                    let d2 = (d[(j, 0)] - 1.0).powi(2) + (d[(j, 1)] - 0.5).powi(2);
                    w[j] = 1.0 - (-d2 / (r * r)).exp();
                }
            }
        }
        assert!(w.iter().any(|&v| v < 0.5));
        let direct = gmm::fit(
            &x,
            Some(&w),
            NominalParams::new(3).unwrap().gmm(),
            &crate::error::never,
        )
        .unwrap();
        let tq = DMatrix::from_fn(t, 1, |j, _| j as f64 / (t - 1) as f64);
        let want = regress(&direct.mixture, &[0], &tq).unwrap().mean_matrix();
        assert!((&soft.mean - &want).abs().max() < 1e-12);
        assert!(
            (&soft.mean - &np2.mean).abs().max() > 1e-9,
            "soft differs from hard"
        );
    }
}
