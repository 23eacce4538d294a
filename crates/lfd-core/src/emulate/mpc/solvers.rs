//! `solvers`: the three ways a step's box-constrained problem is solved.
//!
//! - **Projected Newton** ([`StepSolver::ProjectedNewton`], the default; Bertsekas 1982): at
//!   `U`, the epsilon-active set holds the variables within `eps` of a bound with the gradient
//!   pushing out (`eps = min(1e-6, ||U - clip(U - g / diag H)||_inf)`); they take scaled gradient
//!   steps `-g_i / H_ii`, the free variables the Newton step `H_FF s_F = -g_F` (the Hessian
//!   shifted by `tau I`, `tau = 1e-8 max|H_ii|` growing tenfold, until its Cholesky factor
//!   exists), and an Armijo search (`f(U(alpha)) <= f + 1e-4 g^T (U(alpha) - U)`) runs along the
//!   projection arc `U(alpha) = clip(U + alpha s)`. It stops when the projected gradient
//!   `||U - clip(U - g)||_inf < tol` or after `max_iter` iterations.
//! - **Negative-curvature escape**: at a stationary point whose reduced Hessian has an eigenvalue
//!   `lambda_min < -1e-10 max|lambda|` (a saddle, e.g. an obstacle exactly on a straight path), a
//!   step of length `2 / sqrt(-lambda_min)` (halved until `f` drops by `1e-4 |lambda_min| |step|^2`)
//!   along its eigenvector (sign: descent, ties broken towards positive offsets); at most
//!   [`MAX_ESCAPES`] per step.
//! - **L-BFGS** ([`StepSolver::Lbfgs`]): argmin's L-BFGS (memory 7, More-Thuente line search) on
//!   the unconstrained problem in scaled variables `v_i = sqrt(H_ii) u_i`, then projection into
//!   the box and the projected-Newton refinement, so both return the box-constrained optimum.
//!
//! Every Newton iteration and every Cholesky factorisation polls the cancellation hook (a
//! factorisation every 16 columns once `n > 64`): with the longest horizon one step's system has
//! up to 2000 unknowns and its factorisation alone takes a second or more.

// Index loops over small fixed-size arrays mirror the formulas in the module docs.
#![allow(clippy::needless_range_loop)]
use super::params::StepSolver;
use super::problem::{at_bound, Planner, Work};
use super::StepSolution;
use crate::error::{LfdError, Result};
use crate::numeric::small::{cholesky_solve, cholesky_with_cancel};
use nalgebra::{DMatrix, DVector};

/// Armijo constant of the line searches.
const ARMIJO: f64 = 1e-4;

/// The escape's eigen-decomposition of at least this many free variables runs on a helper
/// thread while the step polls its cancel hook (one of 500 takes ~0.3 s, of 1000 ~3 s, of 2000
/// ~60 s on a loaded machine; below 256, tens of milliseconds at most).
const EIGEN_THREAD_MIN: usize = 256;

/// `m.symmetric_eigen()`, the same bits, answering `cancel` while it runs: a large matrix is
/// decomposed on a helper thread ([`crate::numeric::pool::cancellable`]).
fn symmetric_eigen_with_cancel(
    m: DMatrix<f64>,
    cancel: crate::error::Cancel<'_>,
) -> Result<nalgebra::SymmetricEigen<f64, nalgebra::Dyn>> {
    if m.nrows() < EIGEN_THREAD_MIN {
        return Ok(m.symmetric_eigen());
    }
    crate::numeric::pool::cancellable("MPC escape", move || m.symmetric_eigen(), cancel)
}
/// At most this many negative-curvature escapes per step.
pub(super) const MAX_ESCAPES: usize = 4;

impl Planner {
    /// Solves step `t` from offset `d_t`, starting from `start` (clipped into the box).
    pub fn solve_step(&self, t: usize, d_t: &[f64], start: &[f64]) -> Result<StepSolution> {
        let (h, dt) = self.check_step(t, d_t, start)?;
        let n = h * self.cfg.m;
        let mut ws = Work::new(n, h);
        let mut u = start.to_vec();
        let (iterations, converged, pg) =
            self.solve(t, h, &dt, &mut u, &mut ws, &crate::error::never)?;
        let cost = self.eval(t, h, &dt, &u, &mut ws, 0);
        Ok(StepSolution {
            commands: u,
            cost,
            projected_gradient: pg,
            iterations,
            converged,
        })
    }

    /// Solves one step in place: returns (iterations, converged, projected gradient).
    pub(crate) fn solve(
        &self,
        t: usize,
        h: usize,
        dt: &[f64; 2],
        u: &mut [f64],
        ws: &mut Work,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<(usize, bool, f64)> {
        for i in 0..u.len() {
            let (lo, hi) = self.bounds(i);
            u[i] = u[i].clamp(lo, hi);
        }
        let mut iters = 0;
        if self.cfg.solver == StepSolver::Lbfgs {
            iters += self.lbfgs(t, h, dt, u)?;
            for i in 0..u.len() {
                let (lo, hi) = self.bounds(i);
                u[i] = u[i].clamp(lo, hi);
            }
        }
        let (it, conv, pg) = self.newton(t, h, dt, u, ws, cancel)?;
        Ok((iters + it, conv, pg))
    }

    /// Projected Newton (Bertsekas 1982) with negative-curvature escapes. Polls `cancel` before
    /// every iteration: with a long horizon (hundreds of samples) one step takes seconds.
    fn newton(
        &self,
        t: usize,
        h: usize,
        dt: &[f64; 2],
        u: &mut [f64],
        ws: &mut Work,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<(usize, bool, f64)> {
        let n = u.len();
        let tol = self.cfg.tol;
        let mut f = self.eval(t, h, dt, u, ws, 2);
        let mut escapes = 0;
        let mut iter = 0;
        loop {
            crate::error::poll(cancel)?;
            if !f.is_finite() {
                return Err(LfdError::Convergence {
                    context: format!("MPC step {t}"),
                    iterations: iter,
                    reason: "the cost is not finite (check the reward's scale)".into(),
                });
            }
            let pg = self.projected_gradient(u, &ws.g[..n]);
            if pg < tol {
                if escapes < MAX_ESCAPES
                    && iter < self.cfg.max_iter
                    && self.escape(t, h, dt, u, ws, f, cancel)?
                {
                    escapes += 1;
                    iter += 1;
                    f = self.eval(t, h, dt, u, ws, 2);
                    continue;
                }
                return Ok((iter, true, pg));
            }
            if iter >= self.cfg.max_iter {
                return Ok((iter, false, pg));
            }
            iter += 1;
            // epsilon-active set: at (or within eps of) a bound with the gradient pushing out.
            let mut eps = 0.0f64;
            for i in 0..n {
                let (lo, hi) = self.bounds(i);
                let hii = ws.h[i * n + i].abs().max(1e-12);
                eps = eps.max((u[i] - (u[i] - ws.g[i] / hii).clamp(lo, hi)).abs());
            }
            let eps = eps.min(1e-6);
            ws.free.clear();
            for i in 0..n {
                let (lo, hi) = self.bounds(i);
                let g = ws.g[i];
                let active = (u[i] - lo <= eps && g > 0.0) || (hi - u[i] <= eps && g < 0.0);
                if active {
                    let hii = ws.h[i * n + i].abs().max(1e-12);
                    ws.step[i] = -g / hii;
                } else {
                    ws.free.push(i);
                }
            }
            let nf = ws.free.len();
            if nf > 0 {
                let mut max_diag = 0.0f64;
                for &i in &ws.free {
                    max_diag = max_diag.max(ws.h[i * n + i].abs());
                }
                let mut shift = 0.0;
                loop {
                    for (a, &i) in ws.free.iter().enumerate() {
                        for (b, &j) in ws.free.iter().enumerate() {
                            ws.hff[a * nf + b] = ws.h[i * n + j] + if a == b { shift } else { 0.0 };
                        }
                    }
                    if cholesky_with_cancel(&mut ws.hff[..nf * nf], nf, cancel)? {
                        break;
                    }
                    shift = if shift > 0.0 {
                        shift * 10.0
                    } else {
                        (1e-8 * max_diag).max(1e-12)
                    };
                    if !shift.is_finite() || shift > 1e300 {
                        return Err(LfdError::Convergence {
                            context: format!("MPC step {t}"),
                            iterations: iter,
                            reason: "the Hessian could not be made positive definite".into(),
                        });
                    }
                }
                for (a, &i) in ws.free.iter().enumerate() {
                    ws.rhs[a] = -ws.g[i];
                }
                cholesky_solve(&ws.hff[..nf * nf], nf, &mut ws.rhs[..nf]);
                for (a, &i) in ws.free.iter().enumerate() {
                    ws.step[i] = ws.rhs[a];
                }
            }
            // Armijo search along the projection arc.
            let mut alpha = 1.0;
            let mut accepted = false;
            // Below this, cost differences are rounding noise.
            let flat = 64.0 * f64::EPSILON * (1.0 + f.abs());
            for ls in 0..60 {
                let mut decrease = 0.0;
                for i in 0..n {
                    let (lo, hi) = self.bounds(i);
                    ws.trial[i] = (u[i] + alpha * ws.step[i]).clamp(lo, hi);
                    decrease += ws.g[i] * (ws.trial[i] - u[i]);
                }
                let trial = std::mem::take(&mut ws.trial);
                let ft = self.eval(t, h, dt, &trial[..n], ws, 0);
                ws.trial = trial;
                if ft <= f + ARMIJO * decrease.min(0.0) && (decrease < 0.0 || ft < f) {
                    accepted = true;
                    break;
                }
                if ls == 0 && decrease.abs() <= flat && (ft - f).abs() <= flat {
                    // The full Newton step's decrease is below the cost's rounding: it cannot
                    // be verified on the cost; accept it if it reduces the projected gradient.
                    let trial = std::mem::take(&mut ws.trial);
                    let mut g_old = std::mem::take(&mut ws.step);
                    g_old[..n].copy_from_slice(&ws.g[..n]);
                    self.eval(t, h, dt, &trial[..n], ws, 1);
                    let pg_new = self.projected_gradient(&trial[..n], &ws.g[..n]);
                    ws.trial = trial;
                    if pg_new < pg {
                        accepted = true;
                    } else {
                        ws.g[..n].copy_from_slice(&g_old[..n]);
                    }
                    ws.step = g_old;
                    break;
                }
                alpha *= 0.5;
            }
            if !accepted {
                // No decrease possible at machine precision: report the stationarity reached.
                return Ok((iter, pg < tol, pg));
            }
            u.copy_from_slice(&ws.trial[..n]);
            f = self.eval(t, h, dt, u, ws, 2);
        }
    }

    /// At a stationary point, a step along a direction of negative curvature of the free
    /// variables if there is one that decreases the cost; true if taken.
    #[allow(clippy::too_many_arguments)]
    fn escape(
        &self,
        t: usize,
        h: usize,
        dt: &[f64; 2],
        u: &mut [f64],
        ws: &mut Work,
        f: f64,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<bool> {
        let n = u.len();
        ws.free.clear();
        for i in 0..n {
            let (lo, hi) = self.bounds(i);
            let g = ws.g[i];
            let at_lo = at_bound(u[i], lo, 1e-12) && g > 0.0;
            let at_hi = at_bound(u[i], hi, 1e-12) && g < 0.0;
            if !(at_lo || at_hi) {
                ws.free.push(i);
            }
        }
        let nf = ws.free.len();
        if nf == 0 {
            return Ok(false);
        }
        for (a, &i) in ws.free.iter().enumerate() {
            for (b, &j) in ws.free.iter().enumerate() {
                ws.hff[a * nf + b] = ws.h[i * n + j];
            }
        }
        if cholesky_with_cancel(&mut ws.hff[..nf * nf], nf, cancel)? {
            return Ok(false);
        }
        let hff = DMatrix::from_fn(nf, nf, |a, b| ws.h[ws.free[a] * n + ws.free[b]]);
        let eig = symmetric_eigen_with_cancel(hff, cancel)?;
        let (kmin, lmin) =
            eig.eigenvalues
                .iter()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |acc, (k, &l)| if l < acc.1 { (k, l) } else { acc },
                );
        let scale = eig.eigenvalues.amax();
        if lmin.is_nan() || lmin >= -1e-10 * scale {
            return Ok(false);
        }
        let mut v: Vec<f64> = eig.eigenvectors.column(kmin).iter().cloned().collect();
        let gv: f64 = ws.free.iter().zip(&v).map(|(&i, vi)| ws.g[i] * vi).sum();
        let sum: f64 = v.iter().sum();
        let gnorm: f64 = ws.free.iter().map(|&i| ws.g[i].abs()).fold(0.0, f64::max);
        let flip = if gv.abs() > 1e-12 * (1.0 + gnorm) {
            gv > 0.0
        } else {
            sum < 0.0
        };
        if flip {
            v.iter_mut().for_each(|x| *x = -*x);
        }
        let mut alpha = 2.0 / (-lmin).sqrt();
        for _ in 0..40 {
            ws.trial[..n].copy_from_slice(u);
            let mut moved = 0.0;
            for (a, &i) in ws.free.iter().enumerate() {
                let (lo, hi) = self.bounds(i);
                ws.trial[i] = (u[i] + alpha * v[a]).clamp(lo, hi);
                moved += (ws.trial[i] - u[i]).powi(2);
            }
            let trial = std::mem::take(&mut ws.trial);
            let ft = self.eval(t, h, dt, &trial[..n], ws, 0);
            ws.trial = trial;
            if ft < f - ARMIJO * (-lmin) * moved {
                u.copy_from_slice(&ws.trial[..n]);
                return Ok(true);
            }
            alpha *= 0.5;
        }
        Ok(false)
    }

    /// argmin's L-BFGS on the unconstrained step problem; returns the iterations used.
    ///
    /// It works on scaled variables `v_i = s_i u_i`, `s_i = sqrt(H_ii)` of the Hessian at the
    /// start, so that its first (steepest-descent) step has a Newton-like length and stays in
    /// the warm start's basin.
    fn lbfgs(&self, t: usize, h: usize, dt: &[f64; 2], u: &mut [f64]) -> Result<usize> {
        use argmin::core::{CostFunction, Executor, Gradient, State};
        use argmin::solver::linesearch::MoreThuenteLineSearch;
        use argmin::solver::quasinewton::LBFGS;
        use std::cell::{Cell, RefCell};

        struct StepFn<'a> {
            pl: &'a Planner,
            t: usize,
            h: usize,
            dt: [f64; 2],
            scale: Vec<f64>,
            ws: RefCell<(Work, Vec<f64>)>,
            /// Evaluations left (argmin's inner line search has no iteration cap of its own).
            budget: &'a Cell<usize>,
            /// Best point seen, in u (kept even when the run is cut short).
            best: &'a RefCell<(f64, Vec<f64>)>,
        }
        impl StepFn<'_> {
            fn eval(
                &self,
                v: &DVector<f64>,
                order: u8,
            ) -> std::result::Result<f64, argmin::core::Error> {
                let mut guard = self.ws.borrow_mut();
                let (ws, u) = &mut *guard;
                for i in 0..v.len() {
                    u[i] = v[i] / self.scale[i];
                }
                let f = self.pl.eval(self.t, self.h, &self.dt, u, ws, order);
                let mut best = self.best.borrow_mut();
                if f < best.0 {
                    best.0 = f;
                    best.1.copy_from_slice(u);
                }
                let left = self.budget.get();
                if left == 0 || !f.is_finite() {
                    return Err(argmin::core::Error::msg("evaluation budget exhausted"));
                }
                self.budget.set(left - 1);
                Ok(f)
            }
        }
        impl CostFunction for StepFn<'_> {
            type Param = DVector<f64>;
            type Output = f64;
            fn cost(&self, v: &DVector<f64>) -> std::result::Result<f64, argmin::core::Error> {
                self.eval(v, 0)
            }
        }
        impl Gradient for StepFn<'_> {
            type Param = DVector<f64>;
            type Gradient = DVector<f64>;
            fn gradient(
                &self,
                v: &DVector<f64>,
            ) -> std::result::Result<DVector<f64>, argmin::core::Error> {
                self.eval(v, 1)?;
                let guard = self.ws.borrow();
                Ok(DVector::from_fn(v.len(), |i, _| {
                    guard.0.g[i] / self.scale[i]
                }))
            }
        }
        let n = u.len();
        let mut ws = Work::new(n, h);
        let f0 = self.eval(t, h, dt, u, &mut ws, 2);
        let scale: Vec<f64> = (0..n)
            .map(|i| ws.h[i * n + i].abs().max(1e-12).sqrt())
            .collect();
        let budget = Cell::new(20 * self.cfg.max_iter);
        let best = RefCell::new((f0, u.to_vec()));
        let start = DVector::from_fn(n, |i, _| u[i] * scale[i]);
        // The gradient in v is grad_u / s: the same projected-gradient scale up to s.
        let tol_v = self.cfg.tol / scale.iter().cloned().fold(0.0, f64::max).max(1e-300);
        let problem = StepFn {
            pl: self,
            t,
            h,
            dt: *dt,
            scale,
            ws: RefCell::new((ws, vec![0.0; n])),
            budget: &budget,
            best: &best,
        };
        let solver = LBFGS::new(MoreThuenteLineSearch::new(), 7)
            .with_tolerance_grad(tol_v)
            .map_err(|e| LfdError::invalid("tol", e.to_string()))?;
        let res = Executor::new(problem, solver)
            .configure(|s| s.param(start).max_iters(self.cfg.max_iter as u64))
            .run();
        // A run cut short (budget, failed line search) still leaves its best point: the
        // projected Newton refinement takes over from there.
        let iters = match res {
            Ok(res) => res.state().get_iter() as usize,
            Err(_) => self.cfg.max_iter,
        };
        u.copy_from_slice(&best.borrow().1);
        Ok(iters)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    fn indefinite(n: usize) -> DMatrix<f64> {
        let a = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 13) % 31) as f64 / 31.0 - 0.5);
        &a + a.transpose()
    }

    #[test]
    fn escape_eigen_answers_cancel_and_keeps_the_bits() {
        // Large: on a helper thread, the same bits as nalgebra's; small: inline.
        for n in [EIGEN_THREAD_MIN - 1, EIGEN_THREAD_MIN + 44] {
            let m = indefinite(n);
            let want = m.clone().symmetric_eigen();
            let got = symmetric_eigen_with_cancel(m, &crate::error::never).unwrap();
            assert_eq!(got.eigenvalues, want.eigenvalues);
            assert_eq!(got.eigenvectors, want.eigenvectors);
        }
        // A hook that turns true while the decomposition runs stops the wait (a 700 x 700
        // decomposition takes about a second: it is still running at the second poll).
        let polls = AtomicUsize::new(0);
        let hook = || polls.fetch_add(1, Ordering::Relaxed) >= 1;
        let r = symmetric_eigen_with_cancel(indefinite(700), &hook);
        assert!(matches!(r, Err(LfdError::Interrupted)));
        assert_eq!(polls.load(Ordering::Relaxed), 2);
    }
}
