//! Learning a DMP: the target forcing term and its regression onto the basis.
//!
//! From the demonstration `y_k` at `t_k = k dt` (`tau = (n - 1) dt`, phase `s_k = s(t_k)`), with
//! velocities and accelerations given or by finite differences (central inside, one-sided at the
//! ends, like `numpy.gradient`), the target forcing is
//!
//! ```text
//! f_k = tau^2 ydd_k - alpha_z (beta_z (g - y_k) - tau yd_k)
//!       (+ alpha_z beta_z (g - y0) s_k for 2013;  / (g - y0) for 2002, non-degenerate dimensions)
//! ```
//!
//! and the weights fit `f_k ~ s_k sum_i psi_i(s_k) w_i / sum_i psi_i(s_k)` by
//!
//! * locally weighted regression ([`ForcingRegression::Lwr`], Schaal et al. 2002), each weight its own
//!   weighted fit `w_i = sum_k psi_i s_k f_k / (sum_k psi_i s_k^2 + ridge)`;
//! * global ridge least squares on the normalised features ([`ForcingRegression::LeastSquares`], as
//!   movement_primitives does), `w = (X^T X + ridge I)^-1 X^T f` with
//!   `x_ki = s_k psi_i(s_k) / sum_j psi_j(s_k)` (pseudo-inverse when singular);
//!
//! **The end of the demonstration** (`rest_at_end`, default off): the finite-difference
//! velocity and acceleration at the last sample are kept (one-sided). A demonstration that arrives
//! moving (a GMR nominal path, LASA demos) is then fitted as it is; with `rest_at_end` (as
//! movement_primitives and pydmps do, and as models saved before the option existed were fitted)
//! they are set to zero and the rollout lags the demonstration over its last samples.

use super::basis::{phase, Basis, EXP_CUTOFF};
use super::{hybrid_weights, Dmp, DmpParams, ForcingRegression, Formulation, DEGENERATE_AMPLITUDE};
use crate::numeric::exp_neg;
use crate::{LfdError, Result};

/// `numpy.gradient` of a column sampled at `dt`: central differences inside, first-order
/// one-sided differences at the two ends. `x` is row-major `(n, dim)`.
fn gradient(x: &[f64], n: usize, dim: usize, dt: f64) -> Vec<f64> {
    let mut g = vec![0.0; n * dim];
    for d in 0..dim {
        g[d] = (x[dim + d] - x[d]) / dt;
        g[(n - 1) * dim + d] = (x[(n - 1) * dim + d] - x[(n - 2) * dim + d]) / dt;
        for k in 1..n - 1 {
            g[k * dim + d] = (x[(k + 1) * dim + d] - x[(k - 1) * dim + d]) / 2.0 / dt;
        }
    }
    g
}

/// The demonstration [`Dmp::fit`] learns from: `path` row-major `(n, dim)` sampled
/// every `dt`, optionally with its velocities and accelerations (same shape).
#[derive(Debug, Clone, Copy)]
pub struct FitData<'a> {
    pub path: &'a [f64],
    pub n: usize,
    pub dim: usize,
    pub dt: f64,
    pub velocities: Option<&'a [f64]>,
    pub accelerations: Option<&'a [f64]>,
}

impl<'a> FitData<'a> {
    /// A path alone (no demonstrated velocities or accelerations: finite differences).
    pub fn new(path: &'a [f64], n: usize, dim: usize, dt: f64) -> Self {
        FitData {
            path,
            n,
            dim,
            dt,
            velocities: None,
            accelerations: None,
        }
    }
}

impl DmpParams {
    /// A rough worst-case cost of [`Dmp::fit`] on an `n x dim` path, in units of about 0.1 us
    /// (the bindings run calls below a threshold without a Ctrl-C watcher): the passes over the
    /// samples plus, for least squares, the `n_basis^3` solve.
    pub fn fit_work(&self, n: usize, dim: usize) -> usize {
        let nb = self.n_basis();
        let passes = n.saturating_mul(dim.saturating_add(4)).saturating_mul(4);
        let solve = match self.regression {
            ForcingRegression::LeastSquares => nb.saturating_mul(nb).saturating_mul(nb) / 30,
            ForcingRegression::Lwr => nb,
        };
        passes.saturating_add(solve)
    }
}

impl Dmp {
    /// Learns a DMP from `data.path` (row-major `(n, dim)`, `n >= 2`) sampled every `dt`;
    /// `velocities` / `accelerations` (same shape) replace the finite differences. Polls `cancel`
    /// between blocks of samples, between basis functions and around the least-squares solve:
    /// [`LfdError::Interrupted`] when it returns true.
    #[allow(clippy::needless_range_loop)]
    pub fn fit(
        params: &DmpParams,
        data: FitData<'_>,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<Dmp> {
        let FitData {
            path,
            n,
            dim,
            dt,
            velocities,
            accelerations,
        } = data;
        params.validate()?;
        if dim < 1 {
            return Err(LfdError::shape(
                "path",
                "(n, d) with d >= 1",
                format!("({n}, 0)"),
            ));
        }
        if n < 2 {
            return Err(LfdError::invalid(
                "path",
                format!("needs at least 2 samples, got {n}"),
            ));
        }
        if path.len() != n * dim {
            return Err(LfdError::shape(
                "path",
                format!("({n}, {dim})"),
                format!("{} values", path.len()),
            ));
        }
        crate::error::check_finite_polled("path", path, cancel)?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(LfdError::invalid(
                "dt",
                format!("must be a finite number > 0, got {dt}"),
            ));
        }
        let tau = (n - 1) as f64 * dt;
        if !(tau.is_finite() && tau > 0.0) {
            return Err(LfdError::invalid(
                "dt",
                "the path's duration (n - 1) * dt overflows",
            ));
        }
        for (name, v) in [("velocities", velocities), ("accelerations", accelerations)] {
            if let Some(v) = v {
                if v.len() != n * dim {
                    return Err(LfdError::shape(
                        name,
                        format!("({n}, {dim})"),
                        format!("{} values", v.len()),
                    ));
                }
                crate::error::check_finite_polled(name, v, cancel)?;
            }
        }
        let vel = match velocities {
            Some(v) => v.to_vec(),
            None => {
                let mut v = gradient(path, n, dim, dt);
                if params.rest_at_end {
                    v[(n - 1) * dim..].iter_mut().for_each(|x| *x = 0.0);
                }
                v
            }
        };
        let acc = match accelerations {
            Some(a) => a.to_vec(),
            None => {
                let mut a = gradient(&vel, n, dim, dt);
                if params.rest_at_end {
                    a[(n - 1) * dim..].iter_mut().for_each(|x| *x = 0.0);
                }
                a
            }
        };
        let start: Vec<f64> = path[..dim].to_vec();
        let goal: Vec<f64> = path[(n - 1) * dim..].to_vec();
        // Each coordinate's range along the path; the extent is the largest.
        let range: Vec<f64> = (0..dim)
            .map(|d| {
                let (lo, hi) = (0..n).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), k| {
                    let x = path[k * dim + d];
                    (lo.min(x), hi.max(x))
                });
                hi - lo
            })
            .collect();
        let extent = range.iter().copied().fold(0.0, f64::max);
        let span = (0..dim)
            .map(|d| (goal[d] - start[d]).powi(2))
            .sum::<f64>()
            .sqrt();
        let degenerate: Vec<bool> = (0..dim)
            .map(|d| match params.formulation {
                Formulation::Ijspeert2002 => {
                    (goal[d] - start[d]).abs() <= DEGENERATE_AMPLITUDE * extent
                }
                Formulation::Invariant | Formulation::Hybrid => {
                    span <= DEGENERATE_AMPLITUDE * extent
                }
                _ => false,
            })
            .collect();

        let scale_weights = if params.formulation == Formulation::Hybrid {
            let amp: Vec<f64> = (0..dim).map(|d| goal[d] - start[d]).collect();
            hybrid_weights(&amp, &range, DEGENERATE_AMPLITUDE * extent)
        } else {
            Vec::new()
        };
        let (az, bz) = (params.alpha_z, params.beta_z);
        let phase: Vec<f64> = (0..n)
            .map(|k| phase(params.alpha_s, k as f64, (n - 1) as f64))
            .collect();
        // Target forcing, row-major (n, dim).
        crate::error::poll(cancel)?;
        let mut target = vec![0.0; n * dim];
        for k in 0..n {
            if k % crate::error::POLL_ROWS == 0 {
                crate::error::poll(cancel)?;
            }
            for d in 0..dim {
                let i = k * dim + d;
                let mut f = tau * tau * acc[i] - az * (bz * (goal[d] - path[i]) - tau * vel[i]);
                match params.formulation {
                    Formulation::Pastor2013 => f += az * bz * (goal[d] - start[d]) * phase[k],
                    Formulation::Ijspeert2002 if !degenerate[d] => f /= goal[d] - start[d],
                    _ => {}
                }
                target[i] = f;
            }
        }
        let basis = Basis {
            c: params.centers(),
            h: params.basis_widths(),
        };
        let weights = match params.regression {
            ForcingRegression::Lwr => lwr(&basis, &phase, &target, dim, params.ridge, cancel)?,
            ForcingRegression::LeastSquares => {
                least_squares(&basis, &phase, &target, dim, params.ridge, cancel)?
            }
        };
        if weights.iter().flatten().any(|w| !w.is_finite()) {
            return Err(LfdError::linalg(
                "DMP weight regression",
                "the weights are not finite; set ridge > 0 or use fewer basis functions",
            ));
        }
        Ok(Dmp {
            params: params.clone(),
            weights,
            start_velocity: vel[..dim].to_vec(),
            start,
            goal,
            degenerate,
            dt,
            n_samples: n,
            scale_weights,
            compensation: Default::default(),
        })
    }
}

/// Locally weighted regression, one independent weighted fit per basis function and dimension.
/// The activations of each basis are rescaled to peak 1 over the samples (which leaves the
/// weights unchanged for `ridge = 0` and keeps the denominator away from underflow).
#[allow(clippy::needless_range_loop)]
fn lwr(
    basis: &Basis,
    s: &[f64],
    target: &[f64],
    dim: usize,
    ridge: f64,
    cancel: crate::error::Cancel<'_>,
) -> Result<Vec<Vec<f64>>> {
    // The phases decrease strictly along the samples, so the samples near a centre are found by
    // binary search: the smallest exponent is at one of the two samples around the centre and
    // the samples within the cut-off form one contiguous range.
    let nb = basis.c.len();
    let mut w = vec![vec![0.0; nb]; dim];
    let mut num = vec![0.0; dim];
    let sq = |x: f64| x * x;
    for i in 0..nb {
        crate::error::poll(cancel)?;
        let (c, h) = (basis.c[i], basis.h[i]);
        let at = s.partition_point(|&v| v > c);
        let emin = [at.wrapping_sub(1), at]
            .iter()
            .filter_map(|&k| s.get(k))
            .map(|&sk| h * sq(sk - c))
            .fold(f64::INFINITY, f64::min);
        let r = ((EXP_CUTOFF + emin) / h).sqrt();
        let k_lo = s.partition_point(|&v| v > c + r);
        let k_hi = s.partition_point(|&v| v >= c - r);
        num.iter_mut().for_each(|x| *x = 0.0);
        let mut den = 0.0;
        for k in k_lo..k_hi {
            let sk = s[k];
            let x = h * sq(sk - c) - emin;
            if x > EXP_CUTOFF {
                continue;
            }
            let p = exp_neg(-x) * sk;
            den += p * sk;
            for (nd, &t) in num.iter_mut().zip(&target[k * dim..(k + 1) * dim]) {
                *nd += p * t;
            }
        }
        for d in 0..dim {
            w[d][i] = num[d] / (den + ridge);
        }
    }
    Ok(w)
}

/// Ridge least squares on the features `x_ki = s_k psi_i(s_k) / sum_j psi_j(s_k)`: Cholesky of
/// `X^T X + ridge I`, or its pseudo-inverse (singular values below `1e-15` of the largest
/// dropped, as `numpy.linalg.pinv`) when that is not positive definite.
fn least_squares(
    basis: &Basis,
    s: &[f64],
    target: &[f64],
    dim: usize,
    ridge: f64,
    cancel: crate::error::Cancel<'_>,
) -> Result<Vec<Vec<f64>>> {
    let nb = basis.c.len();
    // X^T X and X^T f accumulated over blocks of samples with dense matrix products
    // (matrixmultiply), each restricted to the window of basis indices active in the block.
    const BLOCK: usize = 64;
    // The Gram matrix, a copy for its Cholesky factor and (if that fails) the SVD's factors:
    // refuse a n_basis whose buffers cannot be allocated before any work.
    let what = "n_basis (the least-squares Gram matrix)";
    let nb2 = crate::error::checked_len::<f64>(what, nb, nb)?;
    crate::error::check_alloc(what, nb2.saturating_mul(8 * 4))?;
    let mut gram = nalgebra::DMatrix::from_vec(nb, nb, crate::error::try_zeros(what, nb2)?);
    let mut rhs = nalgebra::DMatrix::<f64>::zeros(nb, dim);
    let mut xt = nalgebra::DMatrix::<f64>::zeros(nb, BLOCK); // one column per sample
    let mut ft = nalgebra::DMatrix::<f64>::zeros(BLOCK, dim);
    let mut e = vec![0.0; nb];
    let mut psi = vec![0.0; nb];
    for k0 in (0..s.len()).step_by(BLOCK) {
        if k0 % (16 * BLOCK) == 0 {
            crate::error::poll(cancel)?;
        }
        let k1 = (k0 + BLOCK).min(s.len());
        let bs = k1 - k0;
        let (mut wlo, mut whi) = (nb, 0);
        xt.fill(0.0);
        for k in k0..k1 {
            let sk = s[k];
            let (lo, hi) = basis.normalised(sk, &mut e, &mut psi);
            let mut col = xt.column_mut(k - k0);
            for i in lo..hi {
                col[i] = psi[i] * sk;
            }
            wlo = wlo.min(lo);
            whi = whi.max(hi);
            for d in 0..dim {
                ft[(k - k0, d)] = target[k * dim + d];
            }
        }
        if wlo >= whi {
            continue;
        }
        let m = whi - wlo;
        let xs = xt.view((wlo, 0), (m, bs));
        let xs_t = xs.transpose();
        gram.view_mut((wlo, wlo), (m, m)).gemm(1.0, &xs, &xs_t, 1.0);
        rhs.view_mut((wlo, 0), (m, dim))
            .gemm(1.0, &xs, &ft.view((0, 0), (bs, dim)), 1.0);
    }
    for a in 0..nb {
        gram[(a, a)] += ridge;
    }
    let sol = solve_gram(gram, rhs, "DMP least squares", cancel)?;
    Ok(sol)
}

/// Solves `gram w = rhs` (`n_basis x n_basis`, one right-hand side per dimension) by Cholesky, or
/// by the pseudo-inverse (singular values below `1e-15` of the largest dropped, as
/// `numpy.linalg.pinv`) when `gram` is not positive definite; one row of weights per dimension.
pub(super) fn solve_gram(
    gram: nalgebra::DMatrix<f64>,
    rhs: nalgebra::DMatrix<f64>,
    what: &'static str,
    cancel: crate::error::Cancel<'_>,
) -> Result<Vec<Vec<f64>>> {
    let (nb, dim) = rhs.shape();
    let solve = move || match gram.clone().cholesky() {
        Some(ch) => Ok(ch.solve(&rhs)),
        None => {
            let svd = gram.svd(true, true);
            let smax = svd.singular_values.max();
            let pinv = svd
                .pseudo_inverse(1e-15 * smax)
                .map_err(|e| LfdError::linalg(what, e.to_string()))?;
            Ok(pinv * rhs)
        }
    };
    // The dense factorisation cannot poll: a large one runs on a helper thread (the same bits).
    let sol = if nb >= 256 {
        crate::numeric::pool::cancellable(what, solve, cancel)??
    } else {
        solve()?
    };
    Ok((0..dim)
        .map(|d| (0..nb).map(|i| sol[(i, d)]).collect())
        .collect())
}

#[cfg(test)]
mod tests {
    use crate::dmp::test_path as path;
    use crate::dmp::*;

    #[test]
    fn reproduces_a_smooth_path_and_reaches_the_goal() {
        let (p, dt) = path(501);
        // (regression, RMSE bound): least squares fits far closer than LWR's local averages.
        for (reg, bound) in [
            (ForcingRegression::Lwr, 1e-2),
            (ForcingRegression::LeastSquares, 1e-3),
        ] {
            let params = DmpParams::new(60).unwrap().with_regression(reg);
            let m = Dmp::fit(&params, FitData::new(&p, 501, 2, dt), &crate::error::never).unwrap();
            let tr = m
                .rollout(&RolloutSpec::default(), &crate::error::never)
                .unwrap();
            let rmse = (tr
                .y
                .iter()
                .zip(&p)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                / 501.0)
                .sqrt();
            assert!(rmse < bound, "{reg:?}: rmse {rmse}");
            let settle = m
                .rollout(
                    &RolloutSpec {
                        t_end: Some(4.0),
                        ..Default::default()
                    },
                    &crate::error::never,
                )
                .unwrap();
            let last = settle.n_steps - 1;
            for d in 0..2 {
                assert!((settle.y[last * 2 + d] - m.goal()[d]).abs() < 1e-3);
                assert!(settle.yd[last * 2 + d].abs() < 1e-2);
            }
        }
    }
}
