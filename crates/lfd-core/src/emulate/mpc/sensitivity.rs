//! `sensitivity`: the derivative of the closed-loop path in the reward's log-parameters, by
//! implicit differentiation, used by inverse optimal control's exact gradient.
//!
//! At step `t` the solution `U*` satisfies `grad_F J(U*; theta, d_t) = 0` on its free variables
//! `F` (those not at a bound; the bounds are held fixed). Differentiating,
//!
//! ```text
//! H_FF dU_F/dtheta = -(d grad_F J / dtheta + d grad_F J / dd_t  dd_t/dtheta)
//! d grad J / dtheta            = M^T Gtheta,  Gtheta_k = d grad_d c_{t+k+1} / dtheta
//!                                (the reward's normal form, [`crate::reward::NormalForm`])
//! d grad J / dd_t dd_t/dtheta  = M^T (G_k A^{k+1} dd_t/dtheta)_k
//! ```
//!
//! with `M` the block lower-triangular map `dD/dU` (`M^T` applied by the backward recursion
//! `r_k = delta_k + A^T r_{k+1}`, block `B^T r_k`) and `G_k` the stage Hessians, the terminal
//! term's `2 w_s I` included (its weights do not depend on theta, so `Gtheta_k` is the reward's
//! alone; [`super::problem`]). Only the first
//! command moves the actor: `dd_{t+1}/dtheta = A dd_t/dtheta + B du_t/dtheta`, and
//! `dx_{t+1}/dtheta = N_{t+1} dd_{t+1}/dtheta`. A reduced Hessian that is not positive definite at
//! the solution (an optimum that is not strict) makes the derivative undefined:
//! [`LfdError::LinAlg`].

// Index loops over small fixed-size arrays mirror the formulas in the module docs.
#![allow(clippy::needless_range_loop)]
use super::problem::{at_bound, Planner, Work};
use crate::error::{LfdError, Result};
use crate::numeric::small::{cholesky, cholesky_solve};

/// Derivatives of a closed-loop path with respect to the reward's log-parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct PathSensitivity {
    pub(super) p: usize,
    pub(super) n_theta: usize,
    /// `dx_t/dtheta`, flat: `[(t * p + i) * n_theta + k]`.
    pub(super) data: Vec<f64>,
}

impl PathSensitivity {
    /// `dx_t/dtheta` at sample `t` (`p x n_theta`).
    #[cfg(test)]
    pub(crate) fn at(&self, t: usize) -> nalgebra::DMatrix<f64> {
        let (p, n) = (self.p, self.n_theta);
        nalgebra::DMatrix::from_fn(p, n, |i, k| self.data[(t * p + i) * n + k])
    }

    /// Row `i` of `dx_t/dtheta` (`n_theta` values).
    pub(crate) fn row(&self, t: usize, i: usize) -> &[f64] {
        let (p, n) = (self.p, self.n_theta);
        &self.data[(t * p + i) * n..(t * p + i + 1) * n]
    }
}

/// Scratch buffers of the sensitivity pass.
#[derive(Debug, Clone)]
pub(super) struct SensWork {
    pub(super) mixed: Vec<f64>,
    delta: Vec<f64>,
    rhs: Vec<f64>,
}

impl SensWork {
    pub(super) fn new(n_max: usize, _h_max: usize, nt: usize) -> Self {
        SensWork {
            mixed: vec![0.0; 2 * nt],
            delta: vec![0.0; n_max * nt],
            rhs: vec![0.0; n_max * nt],
        }
    }
}

impl Planner {
    /// row-major) to `dd_{t+1}/dtheta`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn step_sensitivity(
        &self,
        t: usize,
        h: usize,
        dt: &[f64; 2],
        u: &[f64],
        ws: &mut Work,
        sw: &mut SensWork,
        dd: &mut [f64],
    ) -> Result<()> {
        let m = self.cfg.m;
        let nt = self.reward.n_theta();
        let n = h * m;
        let (a, b) = (&self.cfg.a, &self.cfg.b);
        self.eval(t, h, dt, u, ws, 2);
        // delta_k = Gtheta_k + G_k A^{k+1} dd  (m x P per k)
        let mut phi = vec![0.0; m * nt];
        phi.copy_from_slice(dd);
        for k in 0..h {
            // phi <- A phi
            let mut nphi = vec![0.0; m * nt];
            for i in 0..m {
                for j in 0..m {
                    let aij = a[i * 2 + j];
                    for c in 0..nt {
                        nphi[i * nt + c] += aij * phi[j * nt + c];
                    }
                }
            }
            phi = nphi;
            self.form.mixed(t + k + 1, &ws.dk[k], &mut sw.mixed);
            let hk = &ws.hk[k];
            for i in 0..m {
                for c in 0..nt {
                    let mut v = sw.mixed[i * nt + c];
                    for j in 0..m {
                        v += hk[i * 2 + j] * phi[j * nt + c];
                    }
                    sw.delta[(k * m + i) * nt + c] = v;
                }
            }
        }
        // rhs = M^T delta by the backward recursion, per column
        let mut r = vec![0.0; m * nt];
        for k in (0..h).rev() {
            let mut nr = vec![0.0; m * nt];
            for i in 0..m {
                for c in 0..nt {
                    let mut v = sw.delta[(k * m + i) * nt + c];
                    for j in 0..m {
                        v += a[j * 2 + i] * r[j * nt + c];
                    }
                    nr[i * nt + c] = v;
                }
            }
            r = nr;
            for i in 0..m {
                for c in 0..nt {
                    sw.rhs[(k * m + i) * nt + c] =
                        (0..m).map(|j| b[j * 2 + i] * r[j * nt + c]).sum();
                }
            }
        }
        // free variables: not at a bound
        ws.free.clear();
        for (i, &ui) in u.iter().enumerate().take(n) {
            let (lo, hi) = self.bounds(i);
            let at = at_bound(ui, lo, 1e-13) || at_bound(ui, hi, 1e-13);
            if !at {
                ws.free.push(i);
            }
        }
        let nf = ws.free.len();
        let mut du0 = vec![0.0; m * nt];
        if nf > 0 {
            for (x, &i) in ws.free.iter().enumerate() {
                for (y, &j) in ws.free.iter().enumerate() {
                    ws.hff[x * nf + y] = ws.h[i * n + j];
                }
            }
            if !cholesky(&mut ws.hff[..nf * nf], nf) {
                return Err(LfdError::linalg(
                    format!("MPC sensitivity at step {t}"),
                    "the reduced Hessian of the step is not positive definite at its solution \
                     (the optimum is not strict); the path's derivative is undefined here",
                ));
            }
            let mut col = vec![0.0; nf];
            for c in 0..nt {
                for (x, &i) in ws.free.iter().enumerate() {
                    col[x] = -sw.rhs[i * nt + c];
                }
                cholesky_solve(&ws.hff[..nf * nf], nf, &mut col);
                for (x, &i) in ws.free.iter().enumerate() {
                    if i < m {
                        du0[i * nt + c] = col[x];
                    }
                }
            }
        }
        // dd_{t+1} = A dd_t + B du_t
        let mut ndd = vec![0.0; m * nt];
        for i in 0..m {
            for c in 0..nt {
                ndd[i * nt + c] = (0..m)
                    .map(|j| a[i * 2 + j] * dd[j * nt + c] + b[i * 2 + j] * du0[j * nt + c])
                    .sum();
            }
        }
        dd.copy_from_slice(&ndd);
        Ok(())
    }
}
