//! `condition`: the nominal conditioned on the task (start, goal, via-points).
//!
//! The demos show how a movement changes with where it starts and ends. With `N` demos resampled
//! to the nominal's `T` samples, demo `i`'s deviation from the nominal is `D_i = x_i - xN`, a
//! vector of `T p` values (time-major; the task model takes each demo's detour around its own
//! obstacles out first, [`crate::task::TaskModel::fit`]). Their second moment about the nominal,
//! shrunk toward the mean variance,
//!
//! ```text
//! S = (1/N) sum_i D_i D_i^T,   nu = tr(S) / (T p),   Sigma = (1 - lambda) S + lambda nu I,
//! ```
//!
//! is the prior of a new movement's deviation `D ~ N(0, Sigma)`. An observation is the deviation
//! at normalised time `u` (a start at `u = 0`, a goal at `u = 1`, a via-point between), the linear
//! interpolation `L D` between the two samples around `u(T - 1)`. Given the observed deviations
//! `o = L D` (`m` values), Gaussian conditioning splits the deviation into
//!
//! ```text
//! w = A^-1 o,   A = (1 - lambda) L S L^T + lambda nu I        (m x m)
//! D_s = (1 - lambda) S L^T w                                   (the part the demos explain)
//! r = o - L D_s = lambda nu w                                  (the part they do not)
//! ```
//!
//! The first is correlated across time in the demos, so it is smooth along the whole movement; the
//! second is the isotropic part of the prior, which the demos say nothing about: the caller carries
//! it with its own rule (the DMP for the start and goal, a clamped cubic spline for via-points,
//! [`crate::task::TaskModel::nominal_for`]). `lambda = 1` is the DMP alone; `lambda = 0` plain
//! conditioning on the demos' scatter (singular for few demos: a tiny jitter `1e-10 nu` keeps `A`
//! positive definite). The band is the conditioned covariance of the smooth part at each sample,
//!
//! ```text
//! C_t = D_t^T M D_t,   M = (1 - lambda)/N I - (1 - lambda)^2/N^2 Z A^-1 Z^T,   Z = D L^T,
//! ```
//!
//! with `D` the `N x T p` matrix of the deviations and `D_t` its `p` columns at sample `t`.
//!
//! Offsets beyond the demos' spread are not theirs to explain: with
//! `m = sqrt(mean_j o_j^2 / s_jj)` (rms standard deviations per observed value, `s_jj` the demos'
//! second moment of observed value `j`), `D_s` is scaled by `1 - smoothstep((m - 2) / 2)`, all of
//! it within 2, none beyond 4; the caller's rule carries the rest.
//!
//! The deviations are first projected onto a smooth basis ([`smooth`]): their sample-to-sample
//! noise says nothing of how the movement changes with its start and goal.
//!
//! `lambda` is chosen at fit time by leave-one-demo-out over [`SHRINKAGE_GRID`] (each demo's
//! deviation predicted from the others' scatter and its own first and last point, the residual
//! carried by the caller's rule; the least mean squared error wins), so the demos decide how much
//! of a new start and goal they explain. Six demos estimate few directions: on LASA the choice is
//! mostly 0.05-0.7, on the dVRK's 39 trials 0-0.1; on the built-in scenarios, whose demos differ
//! by noise only, mostly 0.5-1 (docs/real-data.md).

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::{LfdError, Result};

/// A choice leaves its prior only if the candidate's per-demo errors beat the prior's by a paired
/// t-statistic above this...
pub(crate) const CHOICE_T: f64 = 2.0;
/// ... and its mean is below `1 - CHOICE_MARGIN` times the prior's: on the built-in scenarios
/// (noise-only differences between the demos' starts and goals) the candidates' means lie within
/// 0.92-1.16 of the prior's, on LASA and the dVRK trials (starts and goals that really vary) the
/// best candidate's at 0.1-0.9 (docs/real-data.md).
pub(crate) const CHOICE_MARGIN: f64 = 0.1;

/// Whether the per-demo errors `cand` beat `prior` significantly ([`CHOICE_T`], [`CHOICE_MARGIN`]):
/// `t = mean(d) / (sd(d) / sqrt(N)) > CHOICE_T` with `d_i = prior_i - cand_i`, and
/// `mean(cand) < (1 - CHOICE_MARGIN) mean(prior)`. Fewer than 3 demos: never.
pub(crate) fn significant(prior: &[f64], cand: &[f64]) -> bool {
    let n = prior.len() as f64;
    if prior.len() < 3 || cand.len() != prior.len() {
        return false;
    }
    let diff: Vec<f64> = prior.iter().zip(cand).map(|(b, c)| b - c).collect();
    let mean_d = diff.iter().sum::<f64>() / n;
    let var = diff.iter().map(|d| (d - mean_d).powi(2)).sum::<f64>() / (n - 1.0);
    let t_stat = mean_d / (var / n).sqrt().max(f64::MIN_POSITIVE);
    let mean_p = prior.iter().sum::<f64>() / n;
    let mean_c = cand.iter().sum::<f64>() / n;
    t_stat > CHOICE_T && mean_c < (1.0 - CHOICE_MARGIN) * mean_p
}

/// The shrinkage values [`Conditioning::fit`] chooses among (1: no conditioning).
const SHRINKAGE_GRID: [f64; 9] = [0.0, 0.02, 0.05, 0.1, 0.2, 0.35, 0.5, 0.7, 1.0];

/// The offsets the demos' scatter explains, in rms standard deviations per observed value
/// ([`Conditioning::spread_distance`]): all of `D_s` up to the first, none beyond the second, a
/// smoothstep between (the caller's rule carries the rest). A held-out demo lies at 0.74 (median),
/// 2.27 (99th percentile) and 4.65 (largest) on LASA's 210 folds, at most 2.27 on the dVRK
/// trials (arm 1) and 2.55 on the corridor scenario; the sweep scenario's test goals, which move
/// beyond the demos' noise, at 1.0-30 (median 8.3), where the scatter (noise only) extrapolates
/// noise: a goal at 4.5 conditioned doubles the test error (13.6 mm^2 against 5.1). Chosen on
/// those cases (benches/accuracy.py, benches/real_data.py; docs/real-data.md).
const SPREAD_RADII: (f64, f64) = (2.0, 4.0);

/// Gaussian basis functions (plus a constant and a linear term) that the demos' deviations are
/// projected onto before conditioning ([`smooth`]): the deviations' sample-to-sample noise is no
/// part of how the movement changes with its start and goal, and conditioned on raw deviations
/// the nominal would carry it (a jagged path). 20 functions keep features down to a twentieth of
/// the motion; on the dVRK trials 15, 30 or 60 functions (or none) change the held-out error by
/// under 1 %.
const SMOOTH_BASIS: usize = 20;

/// The least-squares projection of each column of `d` (`T x p`) onto [`SMOOTH_BASIS`] Gaussians
/// `exp(-(u - c_k)^2 / (2 h^2))` (centres `c_k` evenly on `[0, 1]`, `h` their spacing), a
/// constant and `u`, at the normalised times `u = k / (T - 1)`; `d` itself when `T` is at most
/// the basis' size.
pub(crate) fn smooth(d: &DMatrix<f64>) -> DMatrix<f64> {
    let t = d.nrows();
    let nb = SMOOTH_BASIS + 2;
    if t <= nb {
        return d.clone();
    }
    let h = 1.0 / (SMOOTH_BASIS - 1) as f64;
    let phi = DMatrix::from_fn(t, nb, |k, j| {
        let u = k as f64 / (t - 1) as f64;
        match j {
            0 => 1.0,
            1 => u,
            _ => {
                let c = (j - 2) as f64 * h;
                (-(u - c) * (u - c) / (2.0 * h * h)).exp()
            }
        }
    });
    let gram = phi.transpose() * &phi;
    let ridge = 1e-10 * gram.trace() / nb as f64;
    let Some(chol) = (gram + DMatrix::identity(nb, nb) * ridge).cholesky() else {
        return d.clone();
    };
    &phi * chol.solve(&(phi.transpose() * d))
}

/// Jitter of `A` (in units of `nu`) that keeps unshrunk conditioning on few demos solvable.
const JITTER: f64 = 1e-10;

/// The demos' deviations from the nominal and the shrinkage of their scatter (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ConditioningRepr", into = "ConditioningRepr")]
pub struct Conditioning {
    /// `N x (T p)`: row `i` is demo `i`'s deviation, time-major.
    deviations: DMatrix<f64>,
    dim: usize,
    shrinkage: f64,
}

#[derive(Serialize, Deserialize)]
struct ConditioningRepr {
    dim: usize,
    shrinkage: f64,
    deviations: Vec<Vec<f64>>,
}

impl TryFrom<ConditioningRepr> for Conditioning {
    type Error = LfdError;
    fn try_from(r: ConditioningRepr) -> Result<Self> {
        let bad = |m: String| Err(LfdError::Format(format!("`conditioning`: {m}")));
        if !(0.0..=1.0).contains(&r.shrinkage) {
            return bad(format!(
                "`shrinkage` must be in [0, 1], got {}",
                r.shrinkage
            ));
        }
        let n = r.deviations.len();
        let cols = r.deviations.first().map_or(0, |d| d.len());
        if r.dim == 0 || n == 0 || cols == 0 || !cols.is_multiple_of(r.dim) {
            return bad("`deviations` must be N >= 1 rows of T x dim values".into());
        }
        if r.deviations.iter().any(|d| d.len() != cols) {
            return bad("every row of `deviations` must have the same length".into());
        }
        if r.deviations.iter().flatten().any(|v| !v.is_finite()) {
            return bad("`deviations` must be finite".into());
        }
        let flat: Vec<f64> = r.deviations.into_iter().flatten().collect();
        Ok(Conditioning {
            deviations: DMatrix::from_row_slice(n, cols, &flat),
            dim: r.dim,
            shrinkage: r.shrinkage,
        })
    }
}

impl From<Conditioning> for ConditioningRepr {
    fn from(c: Conditioning) -> Self {
        ConditioningRepr {
            dim: c.dim,
            shrinkage: c.shrinkage,
            deviations: c
                .deviations
                .row_iter()
                .map(|r| r.iter().cloned().collect())
                .collect(),
        }
    }
}

/// An observed deviation `value` (`p` values) at normalised time `time` in `[0, 1]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    pub time: f64,
    pub value: Vec<f64>,
}

/// The result of [`Conditioning::condition`].
#[derive(Debug, Clone, PartialEq)]
pub struct Conditioned {
    /// `T x p`: the smooth part of the deviation `D_s`.
    pub deviation: DMatrix<f64>,
    /// Per observation, the part the demos do not explain, `o - L D_s` (`p` values).
    pub residuals: Vec<Vec<f64>>,
}

/// The two samples around normalised time `u` of a path of `t` samples and the share of the second.
pub(crate) fn bracket(u: f64, t: usize) -> (usize, usize, f64) {
    let x = u.clamp(0.0, 1.0) * (t - 1) as f64;
    let k0 = (x.floor() as usize).min(t - 1);
    let k1 = (k0 + 1).min(t - 1);
    (k0, k1, if k1 == k0 { 0.0 } else { x - k0 as f64 })
}

impl Conditioning {
    /// Deviations (`N` matrices `T x p`) with shrinkage `lambda` in `[0, 1]`.
    pub(crate) fn new(deviations: &[DMatrix<f64>], shrinkage: f64) -> Result<Conditioning> {
        let first = deviations
            .first()
            .ok_or_else(|| LfdError::invalid("deviations", "give at least one deviation"))?;
        let (t, p) = first.shape();
        if deviations.iter().any(|d| d.shape() != (t, p)) || t < 2 || p == 0 {
            return Err(LfdError::invalid(
                "deviations",
                "every deviation must be T x p with T >= 2",
            ));
        }
        if !(0.0..=1.0).contains(&shrinkage) {
            return Err(LfdError::invalid(
                "shrinkage",
                format!("must be in [0, 1], got {shrinkage}"),
            ));
        }
        let mut m = DMatrix::zeros(deviations.len(), t * p);
        for (i, d) in deviations.iter().enumerate() {
            for k in 0..t {
                for j in 0..p {
                    m[(i, k * p + j)] = d[(k, j)];
                }
            }
        }
        Ok(Conditioning {
            deviations: m,
            dim: p,
            shrinkage,
        })
    }

    /// [`Conditioning::new`] of the [`smooth`]ed deviations with the shrinkage chosen by
    /// leave-one-demo-out over
    /// [`SHRINKAGE_GRID`] (module docs). Fold `i` takes the others' mean deviation as its
    /// nominal and centres the others and demo `i` on it. `carry(i, start, goal)` is the caller's
    /// response (`T x p`, a deviation from the nominal) to the residual offsets `start` and
    /// `goal` (`p` values each; taken at the full nominal, the same for every fold up to the
    /// fold's shift); the error is the mean squared distance of `carry + D_s` to demo `i`'s
    /// centred deviation. Fewer than 3 demos: no conditioning (`lambda = 1`).
    /// The shrinkage of least total error is kept only if it beats `lambda = 1` (no conditioning,
    /// the prior) [`significant`]ly, as the task's choice of DMP form does. Also returns each
    /// demo's leave-one-out error at the chosen shrinkage (empty for fewer than 3 demos).
    pub fn fit<F>(deviations: &[DMatrix<f64>], carry: F) -> Result<(Conditioning, Vec<f64>)>
    where
        F: Fn(usize, &[f64], &[f64]) -> Result<DMatrix<f64>>,
    {
        let smoothed: Vec<DMatrix<f64>> = deviations.iter().map(smooth).collect();
        let deviations = &smoothed[..];
        let n = deviations.len();
        if n < 3 {
            return Ok((Conditioning::new(deviations, 1.0)?, Vec::new()));
        }
        let (t, p) = deviations[0].shape();
        let mut per = vec![[0.0; SHRINKAGE_GRID.len()]; n];
        for i in 0..n {
            // The fold's nominal is the others' mean: centre them and the left-out demo on it.
            let centre = (0..n)
                .filter(|&j| j != i)
                .fold(DMatrix::zeros(t, p), |a, j| a + &deviations[j])
                / (n - 1) as f64;
            let others: Vec<DMatrix<f64>> = (0..n)
                .filter(|&j| j != i)
                .map(|j| &deviations[j] - &centre)
                .collect();
            let d = &deviations[i] - &centre;
            let ends = [
                Observation {
                    time: 0.0,
                    value: d.row(0).iter().cloned().collect(),
                },
                Observation {
                    time: 1.0,
                    value: d.row(t - 1).iter().cloned().collect(),
                },
            ];
            let mut fold = Conditioning::new(&others, 1.0)?;
            for (g, &lambda) in SHRINKAGE_GRID.iter().enumerate() {
                fold.shrinkage = lambda;
                let c = fold.condition(&ends)?;
                let path = carry(i, &c.residuals[0], &c.residuals[1])? + &c.deviation;
                let e = (&path - &d).map(|v| v * v).sum() / (t * p) as f64;
                per[i][g] = if e.is_finite() { e } else { f64::INFINITY };
            }
        }
        // Summed in the demos' order.
        let err: Vec<f64> = (0..SHRINKAGE_GRID.len())
            .map(|g| per.iter().map(|e| e[g]).sum())
            .collect();
        let none = SHRINKAGE_GRID.len() - 1; // lambda = 1: the caller's rule alone
        let mut best = (0..SHRINKAGE_GRID.len())
            .min_by(|&a, &b| err[a].total_cmp(&err[b]))
            .unwrap_or(none);
        let column = |g: usize| -> Vec<f64> { per.iter().map(|e| e[g]).collect() };
        if best != none && !significant(&column(none), &column(best)) {
            best = none;
        }
        Ok((
            Conditioning::new(deviations, SHRINKAGE_GRID[best])?,
            per.iter().map(|e| e[best]).collect(),
        ))
    }

    /// The shrinkage `lambda`.
    pub fn shrinkage(&self) -> f64 {
        self.shrinkage
    }

    /// The number of samples `T`.
    pub(crate) fn n_samples(&self) -> usize {
        self.deviations.ncols() / self.dim
    }

    /// The number of demos `N`.
    pub(crate) fn n_demos(&self) -> usize {
        self.deviations.nrows()
    }

    /// Checks a conditioning read from a file against a model of `t` samples in `p` dimensions.
    pub(crate) fn validate(&self, t: usize, p: usize) -> Result<()> {
        if self.dim != p || self.n_samples() != t {
            return Err(LfdError::Format(format!(
                "`conditioning` is for {} samples in {} dimensions, the model has {t} in {p}",
                self.n_samples(),
                self.dim
            )));
        }
        Ok(())
    }

    /// `Z = D L^T` (`N x m`) for observations at `times`.
    fn observed(&self, times: &[f64]) -> DMatrix<f64> {
        let (t, p) = (self.n_samples(), self.dim);
        let mut z = DMatrix::zeros(self.n_demos(), times.len() * p);
        for (k, &u) in times.iter().enumerate() {
            let (k0, k1, f) = bracket(u, t);
            for i in 0..self.n_demos() {
                for j in 0..p {
                    z[(i, k * p + j)] = (1.0 - f) * self.deviations[(i, k0 * p + j)]
                        + f * self.deviations[(i, k1 * p + j)];
                }
            }
        }
        z
    }

    /// How far the observed offsets `o` lie from the demos' own, in rms standard deviations per
    /// observed value: `sqrt(mean_j o_j^2 / (s_jj + eps))`, `s_jj` the demos' second moment of
    /// observed value `j` (`eps = 1e-9` of their mean, so that a value the demos never vary and
    /// the request keeps adds nothing).
    fn spread_distance(&self, z: &DMatrix<f64>, obs: &DVector<f64>) -> f64 {
        let n = self.n_demos() as f64;
        let var: Vec<f64> = (0..z.ncols())
            .map(|j| z.column(j).norm_squared() / n)
            .collect();
        let eps = 1e-9 * var.iter().sum::<f64>() / var.len().max(1) as f64 + f64::MIN_POSITIVE;
        let sum: f64 = obs.iter().zip(&var).map(|(o, v)| o * o / (v + eps)).sum();
        (sum / obs.len().max(1) as f64).sqrt()
    }

    /// The mean variance `nu` of the deviations.
    fn mean_variance(&self) -> f64 {
        self.deviations.norm_squared() / (self.n_demos() * self.deviations.ncols()) as f64
    }

    /// `A` of the module docs (`m x m`) and its Cholesky factor; None when the demos carry no
    /// information (`lambda = 1` or no scatter).
    fn system(&self, z: &DMatrix<f64>) -> Option<nalgebra::Cholesky<f64, nalgebra::Dyn>> {
        let (lambda, nu) = (self.shrinkage, self.mean_variance());
        if lambda >= 1.0 || nu.is_nan() || nu <= 0.0 || !nu.is_finite() {
            return None;
        }
        let m = z.ncols();
        let a = z.transpose() * z * ((1.0 - lambda) / self.n_demos() as f64)
            + DMatrix::identity(m, m) * ((lambda + JITTER) * nu);
        a.cholesky()
    }

    /// Conditions the deviation on `observations` (module docs): its smooth part `T x p` and the
    /// residual of each observation.
    pub(crate) fn condition(&self, observations: &[Observation]) -> Result<Conditioned> {
        let (t, p) = (self.n_samples(), self.dim);
        for (k, o) in observations.iter().enumerate() {
            if o.value.len() != p || !(0.0..=1.0).contains(&o.time) {
                return Err(LfdError::invalid(
                    "observations",
                    format!("observation {k}: give a time in [0, 1] and {p} values"),
                ));
            }
        }
        let times: Vec<f64> = observations.iter().map(|o| o.time).collect();
        let obs = DVector::from_iterator(
            observations.len() * p,
            observations.iter().flat_map(|o| o.value.iter().cloned()),
        );
        let z = self.observed(&times);
        let mut deviation = DMatrix::zeros(t, p);
        if let Some(chol) = self.system(&z) {
            let mut w = chol.solve(&obs);
            // Beyond the demos' spread their scatter is no guide: the part of the offsets it
            // explains fades out between the SPREAD_RADII, the rest is the caller's residual.
            let m = self.spread_distance(&z, &obs);
            let (lo, hi) = SPREAD_RADII;
            let u = ((m - lo) / (hi - lo)).clamp(0.0, 1.0);
            w *= 1.0 - u * u * (3.0 - 2.0 * u);
            let s = self.deviations.transpose()
                * (&z * w)
                * ((1.0 - self.shrinkage) / self.n_demos() as f64);
            for k in 0..t {
                for j in 0..p {
                    deviation[(k, j)] = s[k * p + j];
                }
            }
        }
        let residuals = observations
            .iter()
            .map(|o| {
                let (k0, k1, f) = bracket(o.time, t);
                (0..p)
                    .map(|j| o.value[j] - (1.0 - f) * deviation[(k0, j)] - f * deviation[(k1, j)])
                    .collect()
            })
            .collect();
        Ok(Conditioned {
            deviation,
            residuals,
        })
    }

    /// The band: the conditioned covariance of the smooth part at each sample (`T` matrices
    /// `p x p`, module docs); the unconditioned `(1 - lambda) S_tt` with no observation.
    pub(crate) fn band(&self, times: &[f64]) -> Vec<DMatrix<f64>> {
        let (t, p, n) = (self.n_samples(), self.dim, self.n_demos());
        let keep = 1.0 - self.shrinkage.min(1.0);
        let mut m = DMatrix::identity(n, n) * (keep / n as f64);
        if !times.is_empty() {
            let z = self.observed(times);
            if let Some(chol) = self.system(&z) {
                let ainv_zt = chol.solve(&z.transpose());
                m -= &z * ainv_zt * (keep * keep / (n * n) as f64);
            }
        }
        (0..t)
            .map(|k| {
                let dt = self.deviations.columns(k * p, p);
                dt.transpose() * &m * dt
            })
            .collect()
    }
}

/// A clamped cubic spline through `(0, 0)`, the `knots` and `(1, 0)` with zero slope at both ends,
/// sampled at `t` equally spaced normalised times: the smoothest (least integrated squared
/// acceleration) correction that takes a path through via-point residuals without moving its
/// start, its goal or their velocities. `knots` are `(time, value)` with times strictly inside
/// `(0, 1)` and increasing.
pub(crate) fn clamped_spline(knots: &[(f64, f64)], t: usize) -> Vec<f64> {
    let mut xs = vec![0.0];
    let mut ys = vec![0.0];
    for &(u, v) in knots {
        xs.push(u);
        ys.push(v);
    }
    xs.push(1.0);
    ys.push(0.0);
    let n = xs.len();
    let h: Vec<f64> = (0..n - 1).map(|i| xs[i + 1] - xs[i]).collect();
    // Second derivatives M_i from the tridiagonal system of a clamped spline (slopes 0 at ends).
    let mut a = vec![0.0; n];
    let mut b = vec![0.0; n];
    let mut c = vec![0.0; n];
    let mut d = vec![0.0; n];
    b[0] = 2.0 * h[0];
    c[0] = h[0];
    d[0] = 6.0 * ((ys[1] - ys[0]) / h[0]);
    for i in 1..n - 1 {
        a[i] = h[i - 1];
        b[i] = 2.0 * (h[i - 1] + h[i]);
        c[i] = h[i];
        d[i] = 6.0 * ((ys[i + 1] - ys[i]) / h[i] - (ys[i] - ys[i - 1]) / h[i - 1]);
    }
    a[n - 1] = h[n - 2];
    b[n - 1] = 2.0 * h[n - 2];
    d[n - 1] = -6.0 * ((ys[n - 1] - ys[n - 2]) / h[n - 2]);
    // Thomas algorithm.
    for i in 1..n {
        let w = a[i] / b[i - 1];
        b[i] -= w * c[i - 1];
        d[i] -= w * d[i - 1];
    }
    let mut mm = vec![0.0; n];
    mm[n - 1] = d[n - 1] / b[n - 1];
    for i in (0..n - 1).rev() {
        mm[i] = (d[i] - c[i] * mm[i + 1]) / b[i];
    }
    (0..t)
        .map(|k| {
            let x = k as f64 / (t - 1) as f64;
            let i = (0..n - 1).rfind(|&i| xs[i] <= x).unwrap_or(0).min(n - 2);
            let (x0, x1, hi) = (xs[i], xs[i + 1], h[i]);
            let (l, r) = (x1 - x, x - x0);
            mm[i] * l * l * l / (6.0 * hi)
                + mm[i + 1] * r * r * r / (6.0 * hi)
                + (ys[i] / hi - mm[i] * hi / 6.0) * l
                + (ys[i + 1] / hi - mm[i + 1] * hi / 6.0) * r
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spline_passes_through_knots_with_flat_ends() {
        let t = 1001;
        let s = clamped_spline(&[(0.3, 1.0), (0.6, -0.5)], t);
        assert!(s[0].abs() < 1e-15 && s[t - 1].abs() < 1e-12);
        assert!((s[300] - 1.0).abs() < 1e-12 && (s[600] + 0.5).abs() < 1e-12);
        // zero slope at both ends (finite difference of order dt^2)
        assert!((s[1] - s[0]).abs() < 1e-4 && (s[t - 1] - s[t - 2]).abs() < 1e-4);
    }

    #[test]
    fn full_shrinkage_explains_nothing() {
        let d: Vec<DMatrix<f64>> = (0..4)
            .map(|i| DMatrix::from_fn(5, 2, |k, j| (i * 7 + k * 3 + j) as f64 % 5.0 - 2.0))
            .collect();
        let c = Conditioning::new(&d, 1.0).unwrap();
        let o = [Observation {
            time: 0.0,
            value: vec![1.0, 2.0],
        }];
        let r = c.condition(&o).unwrap();
        assert!(r.deviation.iter().all(|v| *v == 0.0));
        assert_eq!(r.residuals[0], vec![1.0, 2.0]);
    }

    #[test]
    fn conditioning_matches_the_closed_form() {
        // lambda = 0.3, one observation at the first sample: D_s = (1 - l) S L^T A^-1 o.
        let d: Vec<DMatrix<f64>> = (0..5)
            .map(|i| DMatrix::from_fn(4, 1, |k, _| ((i + 1) * (k + 2)) as f64 % 3.0 - 1.0))
            .collect();
        let c = Conditioning::new(&d, 0.3).unwrap();
        let big = DMatrix::from_fn(5, 4, |i, k| d[i][(k, 0)]);
        let s = big.transpose() * &big / 5.0;
        let nu = s.trace() / 4.0;
        let a = 0.7 * s[(0, 0)] + (0.3 + JITTER) * nu;
        let r = c
            .condition(&[Observation {
                time: 0.0,
                value: vec![0.8],
            }])
            .unwrap();
        for k in 0..4 {
            let want = 0.7 * s[(k, 0)] * 0.8 / a;
            assert!((r.deviation[(k, 0)] - want).abs() < 1e-14, "{k}");
        }
        assert!((r.residuals[0][0] - (0.8 - 0.7 * s[(0, 0)] * 0.8 / a)).abs() < 1e-14);
    }
}
