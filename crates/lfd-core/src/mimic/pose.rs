//! `pose`: a Riemannian Gaussian mixture over `(t, x, q)` points, with the orientation `q` on the
//! unit-quaternion sphere `S^3`, and its regression on `t`: the nominal pose path (Zeestraten et
//! al. 2017; Calinon 2020, "Gaussians on Riemannian manifolds").
//!
//! Each component `k` has a weight `pi_k`, a mean `(mu_t, mu_x, mu_q)` with `mu_q` a unit
//! quaternion, and a covariance `S_k` of dimension `D = 1 + p + 3` over the coordinates
//!
//! ```text
//! u_ik = (t_i, x_i, log(q_i mu_q,k*))        (the orientation in the tangent space at mu_q,k)
//! p(t, x, q) = sum_k pi_k N(u_ik; (mu_t,k, mu_x,k, 0), S_k)
//! ```
//!
//! **EM** (log maps taken at the current means):
//!
//! ```text
//! E   h_ik = pi_k N(u_ik; m_k, S_k) / sum_j pi_j N(u_ij; m_j, S_j)
//! M   N_k = sum_i h_ik,  pi_k = N_k / n,  mu_t,k, mu_x,k = sum_i h_ik (t_i, x_i) / N_k
//!     mu_q,k = argmin_m sum_i h_ik |log(q_i m*)|^2           (weighted Karcher mean, numeric::quat)
//!     S_k = sum_i h_ik (u_ik - m_k)(u_ik - m_k)^T / N_k + reg_covar I,  u_ik at the new mu_q,k
//! ```
//!
//! (at the Karcher mean the weighted mean of the logs is zero, so the tangent part of `m_k` is 0;
//! recomputing `u_ik` at the new mean replaces the parallel transport of Zeestraten et al.). It is
//! initialised from `K` segments of equal counts in time order and stops when the mean
//! log-likelihood changes by less than `tol`.
//!
//! **GMR** at time `t`, with output `o = (x, r)`:
//!
//! ```text
//! h_k(t) = pi_k N(t; mu_t,k, S_tt,k) / sum_j ...
//! o_k(t) = (mu_x,k, 0) + S_ot,k S_tt,k^-1 (t - mu_t,k),   C_k = S_oo,k - S_ot,k S_tt,k^-1 S_to,k
//! x(t) = sum_k h_k x_k(t),          cov_x = sum_k h_k (C_xx,k + x_k x_k^T) - x x^T
//! q_k(t) = exp(r_k(t)) mu_q,k,      q(t) = the Karcher mean of the q_k(t) with weights h_k(t)
//! cov_r = sum_k h_k (C_rr,k + d_k d_k^T),   d_k = log(q_k(t) q(t)*)
//! ```
//!
//! `cov_r` neglects the transport of `C_rr,k` from the tangent space at `mu_q,k` to that at `q(t)`
//! (a rotation by the small angle between them); with one component everything is exact: `q(t)`
//! is `exp(beta (t - t_bar)) q_bar` with `q_bar` the Karcher mean of all samples and `beta` the
//! least-squares slope of their logs at `q_bar` on `t` (tested), and at `t = t_bar` it is the
//! Karcher mean itself.

use nalgebra::{DMatrix, DVector};

use crate::numeric::quat::{self, Quat};
use crate::{LfdError, Result};

/// A fitted Riemannian mixture over `(t, x, q)`.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseGmm {
    /// Position dimension `p`.
    pub p: usize,
    /// Component weights `pi_k`.
    pub weights: Vec<f64>,
    /// Means over `(t, x)`, one row of `1 + p` per component.
    pub means: Vec<Vec<f64>>,
    /// Mean orientations `mu_q,k`.
    pub mean_orientations: Vec<Quat>,
    /// Covariances over `(t, x, r)`, `D x D`, `D = 1 + p + 3`.
    pub covariances: Vec<DMatrix<f64>>,
    /// Mean log-likelihood per point at the end of EM, and the iterations taken.
    pub log_likelihood: f64,
    /// EM iterations taken.
    pub n_iter: usize,
}

/// The nominal pose path of [`PoseGmm::regress`].
#[derive(Debug, Clone, PartialEq)]
pub struct PosePath {
    /// Positions, row-major `(n, p)`.
    pub x: Vec<f64>,
    /// Unit quaternions, row-major `(n, 4)`, sign-continuous.
    pub q: Vec<f64>,
    /// Position covariances, `n` blocks of `p x p` (row-major).
    pub x_cov: Vec<f64>,
    /// Orientation covariances in the tangent space at `q(t)`, `n` blocks of `3 x 3`.
    pub r_cov: Vec<f64>,
}

fn row(q: &[f64], i: usize) -> Quat {
    [q[4 * i], q[4 * i + 1], q[4 * i + 2], q[4 * i + 3]]
}

/// `log N(u; 0, S)` for a centred `u`, from the Cholesky factor of `S`.
fn log_normal(
    chol: &nalgebra::Cholesky<f64, nalgebra::Dyn>,
    log_det: f64,
    u: &DVector<f64>,
) -> f64 {
    let z = chol
        .l()
        .solve_lower_triangular(u)
        .unwrap_or_else(|| u.clone());
    -0.5 * (z.norm_squared() + log_det + u.len() as f64 * (2.0 * std::f64::consts::PI).ln())
}

impl PoseGmm {
    /// The tangent coordinates `u_ik - m_k` of point `i` for component `k`.
    fn centred(&self, k: usize, t: f64, x: &[f64], q: &Quat) -> DVector<f64> {
        let p = self.p;
        let mut u = DVector::zeros(p + 4);
        u[0] = t - self.means[k][0];
        for j in 0..p {
            u[1 + j] = x[j] - self.means[k][1 + j];
        }
        let r = quat::difference(q, &self.mean_orientations[k]);
        u[1 + p] = r[0];
        u[2 + p] = r[1];
        u[3 + p] = r[2];
        u
    }

    /// Fits `n_components` components to the points `(t_i, x_i, q_i)` (`x` row-major `(n, p)`,
    /// `q` row-major `(n, 4)` unit quaternions) by EM (see the module docs).
    #[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
    pub fn fit(
        t: &[f64],
        x: &[f64],
        p: usize,
        q: &[f64],
        n_components: usize,
        max_iter: usize,
        tol: f64,
        reg_covar: f64,
    ) -> Result<PoseGmm> {
        let n = t.len();
        crate::error::check_at_least("n_components", n_components, 1)?;
        if x.len() != n * p {
            return Err(LfdError::shape(
                "x",
                format!("({n}, {p})"),
                format!("{} values", x.len()),
            ));
        }
        let mut q = q.to_vec();
        quat::check_unit_rows("orientations", &mut q)?;
        if q.len() != 4 * n {
            return Err(LfdError::shape(
                "orientations",
                format!("({n}, 4)"),
                format!("({}, 4)", q.len() / 4),
            ));
        }
        crate::error::check_finite("t", t)?;
        crate::error::check_finite("x", x)?;
        if n < n_components {
            return Err(LfdError::invalid(
                "n_components",
                format!("must be at most the number of points ({n}), got {n_components}"),
            ));
        }
        if !(reg_covar.is_finite() && reg_covar >= 0.0) {
            return Err(LfdError::invalid(
                "reg_covar",
                format!("must be >= 0, got {reg_covar}"),
            ));
        }
        let d = 4 + p;
        // Initialisation: K segments of equal counts in time order.
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| t[a].total_cmp(&t[b]).then(a.cmp(&b)));
        let mut resp = vec![0.0; n * n_components];
        for (rank, &i) in order.iter().enumerate() {
            resp[i * n_components + rank * n_components / n] = 1.0;
        }
        let mut m = PoseGmm {
            p,
            weights: vec![0.0; n_components],
            means: vec![vec![0.0; 1 + p]; n_components],
            mean_orientations: vec![quat::IDENTITY; n_components],
            covariances: vec![DMatrix::zeros(d, d); n_components],
            log_likelihood: f64::NEG_INFINITY,
            n_iter: 0,
        };
        let mut prev = f64::NEG_INFINITY;
        for it in 0..=max_iter {
            // M step from the responsibilities.
            for k in 0..n_components {
                let w: Vec<f64> = (0..n).map(|i| resp[i * n_components + k]).collect();
                let nk: f64 = w.iter().sum::<f64>().max(1e-300);
                m.weights[k] = nk / n as f64;
                for j in 0..=p {
                    m.means[k][j] = (0..n)
                        .map(|i| w[i] * if j == 0 { t[i] } else { x[i * p + j - 1] })
                        .sum::<f64>()
                        / nk;
                }
                m.mean_orientations[k] = quat::karcher_mean(&q, &w);
                let mut s = DMatrix::<f64>::zeros(d, d);
                for i in 0..n {
                    if w[i] == 0.0 {
                        continue;
                    }
                    let u = m.centred(k, t[i], &x[i * p..(i + 1) * p], &row(&q, i));
                    s.ger(w[i] / nk, &u, &u, 1.0);
                }
                for j in 0..d {
                    s[(j, j)] += reg_covar;
                }
                m.covariances[k] = s;
            }
            // E step.
            let mut chols = Vec::with_capacity(n_components);
            for k in 0..n_components {
                let c = m.covariances[k].clone().cholesky().ok_or_else(|| {
                    LfdError::linalg(
                        "pose GMM covariance",
                        format!("component {k} is not positive definite; raise reg_covar"),
                    )
                })?;
                let log_det = 2.0 * c.l().diagonal().iter().map(|v| v.ln()).sum::<f64>();
                chols.push((c, log_det));
            }
            let mut ll = 0.0;
            let mut lp = vec![0.0; n_components];
            for i in 0..n {
                let (xi, qi) = (&x[i * p..(i + 1) * p], row(&q, i));
                for k in 0..n_components {
                    let u = m.centred(k, t[i], xi, &qi);
                    lp[k] = m.weights[k].ln() + log_normal(&chols[k].0, chols[k].1, &u);
                }
                let lse = crate::numeric::log_sum_exp(&lp);
                ll += lse;
                for k in 0..n_components {
                    resp[i * n_components + k] = (lp[k] - lse).exp();
                }
            }
            ll /= n as f64;
            m.log_likelihood = ll;
            m.n_iter = it;
            if !ll.is_finite() {
                return Err(LfdError::linalg(
                    "pose GMM",
                    "the log-likelihood is not finite",
                ));
            }
            if (ll - prev).abs() < tol {
                break;
            }
            prev = ll;
        }
        Ok(m)
    }

    /// The nominal pose path at the times `ts` (see the module docs).
    #[allow(clippy::needless_range_loop)]
    pub fn regress(&self, ts: &[f64]) -> Result<PosePath> {
        crate::error::check_finite("t", ts)?;
        let (p, kk) = (self.p, self.weights.len());
        let mut out = PosePath {
            x: Vec::with_capacity(ts.len() * p),
            q: Vec::with_capacity(ts.len() * 4),
            x_cov: Vec::with_capacity(ts.len() * p * p),
            r_cov: Vec::with_capacity(ts.len() * 9),
        };
        let mut lh = vec![0.0; kk];
        for &t in ts {
            let mut o = Vec::with_capacity(kk);
            let mut c = Vec::with_capacity(kk);
            for k in 0..kk {
                let s = &self.covariances[k];
                let stt = s[(0, 0)];
                let dt = t - self.means[k][0];
                lh[k] = self.weights[k].ln()
                    - 0.5 * (dt * dt / stt + stt.ln() + (2.0 * std::f64::consts::PI).ln());
                let sot = s.view((1, 0), (p + 3, 1)).into_owned();
                let mut ok = sot.column(0) * (dt / stt);
                for j in 0..p {
                    ok[j] += self.means[k][1 + j];
                }
                let ck = s.view((1, 1), (p + 3, p + 3)) - &sot * sot.transpose() / stt;
                o.push(ok);
                c.push(ck);
            }
            let lse = crate::numeric::log_sum_exp(&lh);
            let h: Vec<f64> = lh.iter().map(|v| (v - lse).exp()).collect();
            let mut xm = DVector::<f64>::zeros(p);
            let mut xc = DMatrix::<f64>::zeros(p, p);
            let mut qk = Vec::with_capacity(4 * kk);
            for k in 0..kk {
                let xk = o[k].rows(0, p);
                xm += h[k] * xk;
                xc += h[k] * (c[k].view((0, 0), (p, p)) + xk * xk.transpose());
                let r = [o[k][p], o[k][p + 1], o[k][p + 2]];
                qk.extend_from_slice(&quat::mul(&quat::exp(&r), &self.mean_orientations[k]));
            }
            xc -= &xm * xm.transpose();
            let qm = quat::karcher_mean(&qk, &h);
            let mut rc = DMatrix::<f64>::zeros(3, 3);
            for k in 0..kk {
                let dk = quat::difference(&row(&qk, k), &qm);
                let dk = DVector::from_column_slice(&dk);
                rc += h[k] * (c[k].view((p, p), (3, 3)) + &dk * dk.transpose());
            }
            out.x.extend(xm.iter());
            out.q.extend_from_slice(&qm);
            out.x_cov.extend(xc.transpose().iter());
            out.r_cov.extend(rc.transpose().iter());
        }
        quat::make_continuous(&mut out.q);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numeric::quat::{angle, exp, mul};
    use crate::numeric::SplitMix64;

    /// `n_demos` noisy demos of a pose path, pooled: (t, x (n, 2), q (n, 4)).
    fn demos(n_demos: usize, len: usize, noise: f64, rot: Quat) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let mut rng = SplitMix64::new(1);
        let q0 = quat::normalize(&[0.8, 0.2, -0.4, 0.3]);
        let (mut t, mut x, mut q) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..n_demos {
            for k in 0..len {
                let s = k as f64 / (len - 1) as f64;
                t.push(s);
                x.push(s + noise * rng.next_normal());
                x.push((3.0 * s).sin() + noise * rng.next_normal());
                let r = [
                    1.0 * s + noise * rng.next_normal(),
                    0.5 * (3.0 * s).sin() + noise * rng.next_normal(),
                    -0.4 * s * s + noise * rng.next_normal(),
                ];
                q.extend_from_slice(&mul(&rot, &mul(&exp(&r), &q0)));
            }
        }
        (t, x, q)
    }

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn one_component_is_the_karcher_mean_and_its_least_squares_slope() {
        let (t, x, q) = demos(3, 40, 0.02, quat::IDENTITY);
        let m = PoseGmm::fit(&t, &x, 2, &q, 1, 50, 1e-12, 1e-12).unwrap();
        let n = t.len();
        let qbar = quat::karcher_mean(&q, &vec![1.0; n]);
        let tbar = t.iter().sum::<f64>() / n as f64;
        let stt: f64 = t.iter().map(|v| (v - tbar).powi(2)).sum();
        let mut beta = [0.0; 3];
        for i in 0..n {
            let r = quat::difference(&row(&q, i), &qbar);
            for j in 0..3 {
                beta[j] += (t[i] - tbar) * r[j] / stt;
            }
        }
        let ts: Vec<f64> = (0..11).map(|k| k as f64 / 10.0).chain([tbar]).collect();
        let path = m.regress(&ts).unwrap();
        for (k, &tk) in ts.iter().enumerate() {
            let want = mul(&exp(&beta.map(|b| b * (tk - tbar))), &qbar);
            let e = angle(&row(&path.q, k), &want);
            assert!(e < 1e-9, "t = {tk}: {e}");
            assert!((quat::norm(&row(&path.q, k)) - 1.0).abs() < 1e-12);
        }
        // At t = t_bar: the Karcher mean of all samples.
        assert!(angle(&row(&path.q, 11), &qbar) < 1e-9);
    }

    #[test]
    fn several_components_follow_the_path_and_rotate_with_the_data() {
        let (t, x, q) = demos(5, 60, 0.01, quat::IDENTITY);
        let m = PoseGmm::fit(&t, &x, 2, &q, 5, 100, 1e-9, 1e-6).unwrap();
        let (tc, _, qc) = demos(1, 60, 0.0, quat::IDENTITY);
        let path = m.regress(&tc).unwrap();
        let err = (0..60)
            .map(|k| angle(&row(&path.q, k), &row(&qc, k)))
            .fold(0.0, f64::max);
        assert!(err < 0.05, "{err}");
        // Rotating every orientation (q -> r q) rotates the nominal.
        let r = quat::normalize(&[0.3, -0.6, 0.5, 0.4]);
        let (_, _, q2) = demos(5, 60, 0.01, r);
        let m2 = PoseGmm::fit(&t, &x, 2, &q2, 5, 100, 1e-9, 1e-6).unwrap();
        let path2 = m2.regress(&tc).unwrap();
        let e = (0..60)
            .map(|k| angle(&row(&path2.q, k), &mul(&r, &row(&path.q, k))))
            .fold(0.0, f64::max);
        assert!(e < 1e-8, "{e}");
        // Positions are unchanged (to round-off: the Karcher means differ in the last bits).
        assert!(path2
            .x
            .iter()
            .zip(&path.x)
            .all(|(a, b)| (a - b).abs() < 1e-9));
    }

    #[test]
    fn bad_input_names_the_argument() {
        let (t, x, mut q) = demos(1, 10, 0.0, quat::IDENTITY);
        q[5] = 3.0;
        let e = PoseGmm::fit(&t, &x, 2, &q, 2, 10, 1e-6, 1e-6).unwrap_err();
        assert!(e.to_string().contains("`orientations`"));
        let (t, x, q) = demos(1, 10, 0.0, quat::IDENTITY);
        assert!(PoseGmm::fit(&t, &x[..10], 2, &q, 2, 10, 1e-6, 1e-6).is_err());
        assert!(PoseGmm::fit(&t, &x, 2, &q, 0, 10, 1e-6, 1e-6).is_err());
    }
}
