//! The rollout-matched regression: weights fitted to the rollout itself, not to the forcing.
//!
//! [`ForcingRegression::Rollout`] (`"rollout"`) and [`ForcingRegression::RolloutLearnt`]
//! (`"rollout-learnt"`). Given the phase, the transformation system is linear and time-invariant,
//! and so is one step of each integrator: with the state `x = (y, v)` and the input
//! `u(t) = alpha_z beta_z g + h(s(t))` (`h` the formulation's forcing, linear in the weights),
//!
//! ```text
//! ydd = (alpha_z (beta_z (g - y) - tau yd) + h(s)) / tau^2 = (-alpha_z beta_z y - alpha_z tau yd + u) / tau^2
//! x_{k+1} = A x_k + sum_m b_m u(t_k + m h / per)          (m = 0..per; per = 1 Euler, 2 RK4)
//! ```
//!
//! where `A` and `b_m` are one step of the rollout's own integrator (Euler, RK4 or
//! movement_primitives' late RK4, with the rollout's step `h` and sub-steps) applied to unit
//! states and inputs. The default rollout (the demonstrated start, goal and duration, on the
//! demonstration's samples) is therefore affine in the weights of each dimension `d`:
//!
//! ```text
//! y_d = y_free,d + k_d S w_d,    S[k, i] = response at sample k to the input x_i(s) = s psi_i(s) / sum_j psi_j(s) alone
//! ```
//!
//! from the zero state, with `y_free` the rollout with zero weights (from `(y0, v0)`, with the goal
//! term and the 2013 goal-shift term `-alpha_z beta_z (g - y0) s`) and `k_d` the forcing scale
//! (`g - y0` for a non-degenerate 2002 dimension, else 1). The goal correction of `reach_goal`,
//! `y + sigma (g - y(tau))`, is affine too: it replaces `S` by `S - sigma S[tau, :]` and `y_free`
//! by `y_free + sigma (g - y_free(tau))`. One pass of the integrator over the samples, with the
//! `n_basis` responses as lanes, gives `S` a block of samples at a time, folded into `S^T S` as
//! it is made (memory `O(n_basis^2)`, not `O(n n_basis)`; the goal correction is a rank-2 update
//! of it); the weights solve, per dimension,
//!
//! ```text
//! min_w  || S w - (y_demo,d - y_free,d) / k_d ||^2 + ridge (tr(S^T S) / tr(X^T X)) ||w||^2
//! ```
//!
//! (`S` shared by the dimensions; `X` the features `x_i(s_k)` at the samples, the matrix of
//! `"ls"`: the ridge in the units of that problem; as the responses damp the basis functions'
//! fast variations it still regularises more than there, the weights come out a few times
//! smaller), by Cholesky (pseudo-inverse when singular).
//! The fit is exact for the discrete rollout: the default rollout of the fitted model is the
//! least-squares closest to the demonstration (up to rounding). `"rollout"` matches the rollout
//! from rest (`v0 = 0`, the default rollout); `"rollout-learnt"` the one started with the
//! demonstration's start velocity (`rollout(start_velocity="learnt")`).
//!
//! Cost: `O(n n_basis)` for `S`, `O(n n_basis^2)` for its dense Gram matrix (the responses do not
//! decay within the movement), `O(n_basis^3)` for the solve.

use super::basis::{phase, Basis};
use super::integrate::goal_blend;
use super::{DmpParams, Integrator};
use crate::Result;

/// Samples per block of the Gram accumulation.
const BLOCK: usize = 128;

/// One integration step of `ydd = (-alpha_z beta_z y - alpha_z tau yd + u) / tau^2` from `(y, v)`
/// with the inputs `u` at the step's grid points, with the same operations as the rollout's loop.
#[derive(Debug, Clone, Copy)]
pub(super) struct Step {
    pub(super) integrator: Integrator,
    pub(super) h: f64,
    pub(super) az: f64,
    pub(super) bz: f64,
    pub(super) tau: f64,
}

impl Step {
    fn apply(&self, y: f64, v: f64, u: [f64; 3]) -> (f64, f64) {
        let (az, bz, tau, h) = (self.az, self.bz, self.tau, self.h);
        let inv_tau2 = 1.0 / (tau * tau);
        let acc = |yy: f64, vv: f64, uu: f64| (az * (bz * (-yy) - tau * vv) + uu) * inv_tau2;
        match self.integrator {
            Integrator::Euler => {
                let vn = v + h * acc(y, v, u[1]);
                (y + h * vn, vn)
            }
            Integrator::Rk4 | Integrator::Rk4Mp => {
                let (hh, h6) = (0.5 * h, h / 6.0);
                let k0 = acc(y, v, u[0]);
                let c1 = v + hh * k0;
                let k1 = acc(y + hh * v, c1, u[1]);
                let c2 = v + hh * k1;
                let k2 = acc(y + hh * c1, c2, u[1]);
                let c3 = v + h * k2;
                let k3 = acc(y + h * c2, c3, u[2]);
                (
                    y + h * (v + h6 * (k0 + k1 + k2)),
                    v + h6 * (k0 + 2.0 * k1 + 2.0 * k2 + k3),
                )
            }
        }
    }

    /// The step as `x' = A x + sum_m b_m u_m`: `A` row-major 2 x 2, `b_m` as (y, v) pairs.
    pub(super) fn linear(&self) -> ([f64; 4], [[f64; 2]; 3]) {
        let (a0, a1) = (
            self.apply(1.0, 0.0, [0.0; 3]),
            self.apply(0.0, 1.0, [0.0; 3]),
        );
        let mut b = [[0.0; 2]; 3];
        for (m, bm) in b.iter_mut().enumerate() {
            let mut u = [0.0; 3];
            u[m] = 1.0;
            let r = self.apply(0.0, 0.0, u);
            *bm = [r.0, r.1];
        }
        ([a0.0, a1.0, a0.1, a1.1], b)
    }
}

/// What the rollout-matched fit needs of the demonstration, row-major `(n, dim)` where it applies.
pub(super) struct Matched<'a> {
    pub(super) params: &'a DmpParams,
    pub(super) path: &'a [f64],
    pub(super) n: usize,
    pub(super) dim: usize,
    pub(super) tau: f64,
    pub(super) start: &'a [f64],
    pub(super) goal: &'a [f64],
    /// The start velocity of the rollout matched (zero, or the learnt one).
    pub(super) v0: &'a [f64],
    /// Forcing scale `k_d` and goal-shift coefficient `c_d` (`h = k_d F - c_d s`).
    pub(super) scale: &'a [f64],
    pub(super) shift: &'a [f64],
}

/// The integration grid of the default rollout: sub-steps per sample, step, grid points per step,
/// offset of the first grid point a step reads, and the phase on the grid.
struct Grid {
    substeps: usize,
    per: usize,
    off: usize,
    s: Vec<f64>,
}

fn grid(params: &DmpParams, n: usize, tau: f64) -> (Grid, f64) {
    let substeps = params.min_substeps(1.0 / (n - 1) as f64);
    let total = (n - 1) * substeps;
    let h = tau / (n - 1) as f64 / substeps as f64;
    let (per, extra, off) = params.integrator.grid_layout();
    let len = total * per + 1 + extra;
    let s = (0..len)
        .map(|j| phase(params.alpha_s, j as f64 * h / per as f64, tau))
        .collect();
    (
        Grid {
            substeps,
            per,
            off,
            s,
        },
        h,
    )
}

impl Matched<'_> {
    /// The weights, one row of `n_basis` per dimension (see the module docs).
    #[allow(clippy::needless_range_loop)]
    pub(super) fn fit(
        &self,
        basis: &Basis,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<Vec<Vec<f64>>> {
        let p = self.params;
        let (n, dim, tau) = (self.n, self.dim, self.tau);
        let nb = basis.c.len();
        let (az, bz) = (p.alpha_z, p.beta_z);
        let (gr, h) = grid(p, n, tau);
        let step = Step {
            integrator: p.integrator,
            h,
            az,
            bz,
            tau,
        };
        let (a, b) = step.linear();
        let what = "n_basis (the rollout-matched least squares)";
        crate::error::check_alloc(
            what,
            crate::error::checked_len::<f64>(what, nb, nb + 2 * BLOCK + 8)?.saturating_mul(8),
        )?;
        // The features x_i(s_j) on the grid, stored sparsely: index range and values per point.
        crate::error::poll(cancel)?;
        let mut ranges = Vec::with_capacity(gr.s.len());
        let mut vals = Vec::new();
        let (mut e, mut psi) = (vec![0.0; nb], vec![0.0; nb]);
        for (j, &sj) in gr.s.iter().enumerate() {
            if j % 4096 == 0 {
                crate::error::poll(cancel)?;
            }
            let (lo, hi) = basis.normalised(sj, &mut e, &mut psi);
            ranges.push((lo, hi, vals.len()));
            vals.extend(psi[lo..hi].iter().map(|&x| x * sj));
        }
        // The free rollout (zero weights), one lane per dimension: u = alpha_z beta_z g - c s.
        let mut free = vec![0.0; n * dim];
        for d in 0..dim {
            let (mut yy, mut vv) = (self.start[d], self.v0[d]);
            free[d] = yy;
            let input = |j: usize| az * bz * self.goal[d] - self.shift[d] * gr.s[j];
            for k in 1..n {
                for m in 0..gr.substeps {
                    let j0 = ((k - 1) * gr.substeps + m) * gr.per + gr.off;
                    let mut uu = [0.0; 3];
                    for q in 0..=gr.per {
                        uu[q] = input(j0 + q);
                    }
                    let ru = b[0][0] * uu[0] + b[1][0] * uu[1] + b[2][0] * uu[2];
                    let rv = b[0][1] * uu[0] + b[1][1] * uu[1] + b[2][1] * uu[2];
                    (yy, vv) = (a[0] * yy + a[1] * vv + ru, a[2] * yy + a[3] * vv + rv);
                }
                free[k * dim + d] = yy;
            }
        }
        // The goal correction y + sigma (g - y(tau)) of the free rollout (tau the last sample).
        let sigma: Vec<f64> = (0..n)
            .map(|k| match p.reach_goal {
                true => goal_blend(k as f64 * tau / (n - 1) as f64, tau, az)[0],
                false => 0.0,
            })
            .collect();
        let e_free: Vec<f64> = (0..dim)
            .map(|d| self.goal[d] - free[(n - 1) * dim + d])
            .collect();
        // The residual targets (n x dim), in the forcing scale of each dimension.
        let mut r = nalgebra::DMatrix::<f64>::zeros(n, dim);
        for k in 0..n {
            for d in 0..dim {
                let y_free = free[k * dim + d] + sigma[k] * e_free[d];
                r[(k, d)] = (self.path[k * dim + d] - y_free) / self.scale[d];
            }
        }
        let sig = nalgebra::DMatrix::from_column_slice(n, 1, &sigma);
        // The responses S (from the zero state; only lanes whose input has started, 0..active,
        // are stepped), a block of samples at a time (one column per sample), folded into
        // G = S^T S, S^T r and S^T sigma as it is made.
        let mut gram = nalgebra::DMatrix::<f64>::zeros(nb, nb);
        let mut rhs = nalgebra::DMatrix::<f64>::zeros(nb, dim);
        let mut s_sig = nalgebra::DMatrix::<f64>::zeros(nb, 1);
        let mut blk = nalgebra::DMatrix::<f64>::zeros(nb, BLOCK);
        let (mut y, mut v) = (vec![0.0; nb], vec![0.0; nb]);
        let mut u = vec![[0.0; 3]; nb];
        let mut active = 0;
        let mut k0 = 0; // the first sample of the block
        for k in 0..n {
            if k > 0 {
                for m in 0..gr.substeps {
                    let j0 = ((k - 1) * gr.substeps + m) * gr.per + gr.off;
                    for q in 0..=gr.per {
                        let (lo, hi, at) = ranges[j0 + q];
                        active = active.max(hi);
                        for i in lo..hi {
                            u[i][q] = vals[at + i - lo];
                        }
                    }
                    for i in 0..active {
                        let ui = &mut u[i];
                        let uu = b[0][0] * ui[0] + b[1][0] * ui[1] + b[2][0] * ui[2];
                        let uv = b[0][1] * ui[0] + b[1][1] * ui[1] + b[2][1] * ui[2];
                        *ui = [0.0; 3];
                        let (yy, vv) = (y[i], v[i]);
                        y[i] = a[0] * yy + a[1] * vv + uu;
                        v[i] = a[2] * yy + a[3] * vv + uv;
                    }
                }
            }
            blk.column_mut(k - k0).copy_from_slice(&y);
            if k + 1 - k0 == BLOCK || k + 1 == n {
                crate::error::poll(cancel)?;
                let bs = k + 1 - k0;
                let xs = blk.view((0, 0), (nb, bs));
                gram.gemm(1.0, &xs, &xs.transpose(), 1.0);
                rhs.gemm(1.0, &xs, &r.view((k0, 0), (bs, dim)), 1.0);
                s_sig.gemm(1.0, &xs, &sig.view((k0, 0), (bs, 1)), 1.0);
                k0 = k + 1;
            }
        }
        // The goal correction replaces S by S - sigma l^T, l = S[tau, :] (the last state):
        // G - a l^T - l a^T + (sigma^T sigma) l l^T with a = S^T sigma, and S^T r - l sigma^T r.
        if p.reach_goal {
            let l = nalgebra::DVector::from_column_slice(&y);
            let a_v = s_sig.column(0).clone_owned();
            let ss: f64 = sigma.iter().map(|x| x * x).sum();
            gram.ger(-1.0, &a_v, &l, 1.0);
            gram.ger(-1.0, &l, &a_v, 1.0);
            gram.ger(ss, &l, &l, 1.0);
            for d in 0..dim {
                let sr: f64 = (0..n).map(|k| sigma[k] * r[(k, d)]).sum();
                rhs.column_mut(d).axpy(-sr, &l, 1.0);
            }
        }
        // The ridge relative to the problem's scale, as for "ls": ridge tr(S^T S) / tr(X^T X).
        let tr_x: f64 = (0..n)
            .map(|k| {
                let (lo, hi, at) = ranges[k * gr.substeps * gr.per];
                vals[at..at + hi - lo].iter().map(|x| x * x).sum::<f64>()
            })
            .sum();
        let tr_s: f64 = (0..nb).map(|i| gram[(i, i)]).sum();
        let reg = if tr_x > 0.0 && tr_s > 0.0 {
            p.ridge * tr_s / tr_x
        } else {
            p.ridge / (az * bz).powi(2)
        };
        for i in 0..nb {
            gram[(i, i)] += reg;
        }
        super::fit::solve_gram(gram, rhs, "DMP rollout-matched least squares", cancel)
    }
}

#[cfg(test)]
mod tests {
    use crate::dmp::*;
    use crate::LfdError;

    /// A 2-D path that starts and ends moving (sampled every `1 / (n - 1)`).
    fn moving_path(n: usize) -> (Vec<f64>, f64) {
        let dt = 1.0 / (n - 1) as f64;
        let mut p = Vec::with_capacity(2 * n);
        for k in 0..n {
            let t = k as f64 * dt;
            p.push((3.0 * t).sin() + 0.5 * t);
            p.push(t * t + (5.0 * t).cos() - 0.2 * (9.0 * t).sin());
        }
        (p, dt)
    }

    fn sq_error(y: &[f64], p: &[f64]) -> f64 {
        y.iter().zip(p).map(|(a, b)| (a - b).powi(2)).sum()
    }

    /// The rollout-matched weights satisfy the normal equations of the discrete rollout: moving
    /// any one weight changes the rollout by `k S e_i` (exactly linear), orthogonal to the
    /// rollout's residual; and no other regression's rollout is closer.
    #[test]
    fn fitted_rollout_is_the_least_squares_rollout() {
        let n = 301;
        let (p, dt) = moving_path(n);
        let forms = [
            Formulation::Pastor2013,
            Formulation::Ijspeert2002,
            Formulation::Plain,
            Formulation::Invariant,
        ];
        let integrators = [Integrator::Rk4, Integrator::Euler, Integrator::Rk4Mp];
        for (form, integ, substeps, reach, learnt) in [
            (0, 0, 1, true, false),
            (1, 0, 1, true, false),
            (2, 0, 1, false, false),
            (3, 0, 1, true, true),
            (0, 1, 1, true, false),
            (0, 2, 1, true, false),
            (1, 0, 3, false, true),
        ] {
            let reg = if learnt {
                ForcingRegression::RolloutLearnt
            } else {
                ForcingRegression::Rollout
            };
            // (without the start compensation, whose kicks are not weights: the claim is about
            // the weights alone)
            let base = DmpParams::new(25)
                .unwrap()
                .with_formulation(forms[form])
                .with_integrator(integrators[integ])
                .with_substeps(substeps)
                .unwrap()
                .with_reach_goal(reach)
                .with_start_compensation(false)
                .with_ridge(0.0)
                .unwrap();
            let m = Dmp::fit(&base.clone().with_regression(reg), &p, n, 2, dt, None, None).unwrap();
            let spec = RolloutSpec {
                learnt_start_velocity: learnt,
                ..Default::default()
            };
            let y = m.rollout(&spec).unwrap().y;
            let r: Vec<f64> = p.iter().zip(&y).map(|(a, b)| a - b).collect();
            let rn = sq_error(&y, &p).sqrt();
            for d in 0..2 {
                for i in [0, 7, 24] {
                    let mut q = m.clone();
                    q.weights[d][i] += 1.0;
                    let y1 = q.rollout(&spec).unwrap().y;
                    let dy: Vec<f64> = (0..n).map(|k| y1[k * 2 + d] - y[k * 2 + d]).collect();
                    let dn = dy.iter().map(|x| x * x).sum::<f64>().sqrt();
                    let dot: f64 = (0..n).map(|k| dy[k] * r[k * 2 + d]).sum();
                    let case = (form, integ, substeps, reach, learnt, d, i);
                    assert!(dot.abs() < 1e-6 * dn * rn, "{case:?}: {dot} vs {dn} {rn}");
                }
            }
            for other in [ForcingRegression::LeastSquares, ForcingRegression::Lwr] {
                let o = Dmp::fit(
                    &base.clone().with_regression(other),
                    &p,
                    n,
                    2,
                    dt,
                    None,
                    None,
                )
                .unwrap();
                let yo = o.rollout(&spec).unwrap().y;
                assert!(rn * rn <= sq_error(&yo, &p), "{form} {integ} {other:?}");
            }
        }
    }

    #[test]
    fn answers_cancel_and_checks_its_cost_estimate() {
        let (p, dt) = moving_path(2001);
        let params = DmpParams::new(200)
            .unwrap()
            .with_regression(ForcingRegression::Rollout);
        let data = FitData {
            path: &p,
            n: 2001,
            dim: 2,
            dt,
            velocities: None,
            accelerations: None,
        };
        let calls = std::sync::atomic::AtomicUsize::new(0);
        let late = || calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed) > 3;
        assert!(matches!(
            Dmp::fit_with_cancel(&params, data, &late),
            Err(LfdError::Interrupted)
        ));
        let ls = params
            .clone()
            .with_regression(ForcingRegression::LeastSquares);
        assert!(params.fit_work(2001, 2) > ls.fit_work(2001, 2));
    }
}
