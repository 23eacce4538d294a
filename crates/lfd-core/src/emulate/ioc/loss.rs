//! The IOC objective: the loss over the demos, its gradient through the MPC sensitivity, and the
//! log-space prior.
//!
//! ```text
//! L(theta) = sum_d sum_i || xbar_{theta, E_d}(i) - x_d(i) ||^2
//! dL/dtheta = sum_d sum_i 2 (xbar(i) - x_d(i))^T dxbar(i)/dtheta
//! J^T J     = sum_d sum_i (dxbar(i)/dtheta)^T dxbar(i)/dtheta
//! F(theta)  = L(theta) + lambda ||theta - theta_0||^2,   lambda = w l^2
//! ```
//!
//! `xbar_{theta, E_d}` is the closed-loop MPC path of demo `d` in its environment around the
//! nominal path. In [`GradientMode::Exact`] `dxbar/dtheta` comes from
//! [`crate::mpc::Planner::run_with_sensitivity`] (implicit differentiation of each step's
//! optimality conditions, carried forward through the offset dynamics); in
//! [`GradientMode::FiniteDifference`] from central differences
//! `(xbar(theta + h e_k) - xbar(theta - h e_k)) / 2h`.
//!
//! The demos' forward solves run in parallel (rayon); each demo's share is collected in order
//! and summed serially, so the result does not depend on the thread count.

use super::params::{GradientMode, IocParams};
use crate::data::Demo;
use crate::error::{check_finite, LfdError, Result};
use crate::mpc::{MpcParams, Planner};
use crate::numeric::build_pool;
use crate::reward::Reward;
use nalgebra::DMatrix;
use rayon::prelude::*;

/// Loss, gradient and Gauss-Newton matrix at one theta.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// `L(theta)`.
    pub loss: f64,
    /// `dL/dtheta`.
    pub gradient: Vec<f64>,
    /// `J^T J` (`n_theta x n_theta`).
    pub jtj: DMatrix<f64>,
    /// Number of residual coordinates (samples times p, over all demos).
    pub n_residuals: usize,
}

impl Evaluation {
    /// Root-mean-square residual per coordinate, `sqrt(L / n_residuals)`.
    pub(crate) fn rms_residual(&self) -> f64 {
        (self.loss / self.n_residuals.max(1) as f64).sqrt()
    }
}

/// Validated problem data shared by the evaluations: the demos, one nominal path for all or
/// one per demo, the classes learnt and the dimension `p`.
pub(super) struct Data<'a> {
    pub(super) demos: &'a [Demo],
    nominals: &'a [DMatrix<f64>],
    pub(super) classes: Vec<String>,
    pub(super) p: usize,
}

impl<'a> Data<'a> {
    pub(super) fn new(
        demos: &'a [Demo],
        nominals: &'a [DMatrix<f64>],
        classes: &[String],
    ) -> Result<Self> {
        if demos.is_empty() {
            return Err(LfdError::invalid(
                "demos",
                "give at least one demonstration",
            ));
        }
        if nominals.is_empty() || (nominals.len() != 1 && nominals.len() != demos.len()) {
            return Err(LfdError::invalid(
                "nominal",
                format!(
                    "give one nominal path or one per demo ({}), got {}",
                    demos.len(),
                    nominals.len()
                ),
            ));
        }
        let p = nominals[0].ncols();
        if !(p == 2 || p == 3) {
            return Err(LfdError::shape(
                "nominal",
                "(T, p) with p = 2 or 3",
                format!("({}, {p})", nominals[0].nrows()),
            ));
        }
        for (i, n) in nominals.iter().enumerate() {
            if n.ncols() != p {
                return Err(LfdError::shape(
                    format!("nominal[{i}]"),
                    format!("(T, {p})"),
                    format!("({}, {})", n.nrows(), n.ncols()),
                ));
            }
            check_finite("nominal", n.iter())?;
        }
        let mut seen = vec![false; classes.len()];
        for (d, demo) in demos.iter().enumerate() {
            let nom = if nominals.len() == 1 {
                &nominals[0]
            } else {
                &nominals[d]
            };
            if demo.points.shape() != nom.shape() {
                return Err(LfdError::shape(
                    format!("demos[{d}]"),
                    format!("({}, {}) like the nominal path", nom.nrows(), nom.ncols()),
                    format!("({}, {})", demo.points.nrows(), demo.points.ncols()),
                ));
            }
            check_finite(&format!("demos[{d}]"), demo.points.iter())?;
            for (j, o) in demo.obstacles.iter().enumerate() {
                if o.position.len() != p {
                    return Err(LfdError::shape(
                        format!("demos[{d}].obstacles[{j}]"),
                        format!("({p},)"),
                        format!("({},)", o.position.len()),
                    ));
                }
                check_finite(&format!("demos[{d}].obstacles"), &o.position)?;
                match classes.iter().position(|c| c == &o.class) {
                    Some(c) => seen[c] = true,
                    None => {
                        return Err(LfdError::invalid(
                            format!("demos[{d}].obstacles"),
                            format!(
                                "obstacle {j} has class {:?}, which is not among the classes \
                                 learnt ({classes:?}); add it to `classes`",
                                o.class
                            ),
                        ))
                    }
                }
            }
        }
        if let Some(c) = seen.iter().position(|s| !s) {
            return Err(LfdError::invalid(
                "classes",
                format!(
                    "no demo has an obstacle of class {:?}: its R_inv is not identifiable from \
                     these demos; drop it from `classes` or add demos with such obstacles",
                    classes[c]
                ),
            ));
        }
        Ok(Data {
            demos,
            nominals,
            classes: classes.to_vec(),
            p,
        })
    }

    /// Largest coordinate range `l` of the (first) nominal path.
    pub(super) fn extent(&self) -> f64 {
        self.nominals[0]
            .column_iter()
            .map(|c| c.max() - c.min())
            .fold(0.0, f64::max)
    }

    /// `p (1 + K)`.
    pub(super) fn n_theta(&self) -> usize {
        self.p * (1 + self.classes.len())
    }

    fn nominal(&self, d: usize) -> &DMatrix<f64> {
        if self.nominals.len() == 1 {
            &self.nominals[0]
        } else {
            &self.nominals[d]
        }
    }

    pub(super) fn reward(&self, theta: &[f64]) -> Result<Reward> {
        Reward::from_theta(theta, &self.classes, self.p)
    }

    /// Names of the components of theta: `Q[0]`, ..., `R_inv["<class>"][0]`, ...
    pub(super) fn components(&self) -> Vec<String> {
        let mut components: Vec<String> = (0..self.p).map(|i| format!("Q[{i}]")).collect();
        for c in &self.classes {
            components.extend((0..self.p).map(|i| format!("R_inv[{c:?}][{i}]")));
        }
        components
    }

    /// The closed-loop path of demo `d` (one forward solve).
    fn path(&self, d: usize, reward: &Reward, mpc: &MpcParams) -> Result<DMatrix<f64>> {
        let demo = &self.demos[d];
        Ok(Planner::new(self.nominal(d), &demo.obstacles, reward, mpc)?
            .run(&crate::error::never)?
            .path)
    }
}

/// The log-space prior `lambda ||theta - center||^2`.
pub(super) struct Prior {
    pub(super) center: Vec<f64>,
    pub(super) lambda: f64,
}

impl Prior {
    /// `lambda ||theta - center||^2`.
    pub(super) fn value(&self, theta: &[f64]) -> f64 {
        self.lambda
            * theta
                .iter()
                .zip(&self.center)
                .map(|(t, c)| (t - c) * (t - c))
                .sum::<f64>()
    }

    /// Adds the prior's gradient `2 lambda (theta - center)` to `grad`.
    pub(super) fn add_gradient<'t>(
        &self,
        theta: impl IntoIterator<Item = &'t f64>,
        grad: &mut [f64],
    ) {
        for (g, (t, c)) in grad.iter_mut().zip(theta.into_iter().zip(&self.center)) {
            *g += 2.0 * self.lambda * (t - c);
        }
    }
}

/// One demo's share: loss, gradient, `J^T J`, forward solves.
struct Share {
    loss: f64,
    grad: Vec<f64>,
    jtj: Vec<f64>,
    n_forward: usize,
}

/// Sum of squared residuals, in the same order (samples, then coordinates) as the exact mode.
fn residual_loss(path: &DMatrix<f64>, demo: &DMatrix<f64>) -> f64 {
    let mut loss = 0.0;
    for t in 0..path.nrows() {
        for i in 0..path.ncols() {
            let r = path[(t, i)] - demo[(t, i)];
            loss += r * r;
        }
    }
    loss
}

fn demo_share(
    data: &Data<'_>,
    d: usize,
    theta: &[f64],
    mpc: &MpcParams,
    mode: GradientMode,
    fd_step: f64,
) -> Result<Share> {
    let nt = theta.len();
    let reward = data.reward(theta)?;
    let demo = &data.demos[d].points;
    let (t_len, p) = demo.shape();
    match mode {
        GradientMode::Exact => {
            let planner = Planner::new(data.nominal(d), &data.demos[d].obstacles, &reward, mpc)?;
            let (plan, sens) = planner.run_with_sensitivity()?;
            let mut loss = 0.0;
            let mut grad = vec![0.0; nt];
            let mut jtj = vec![0.0; nt * nt];
            for t in 0..t_len {
                for i in 0..p {
                    let r = plan.path[(t, i)] - demo[(t, i)];
                    loss += r * r;
                    let row = sens.row(t, i);
                    for k in 0..nt {
                        grad[k] += 2.0 * r * row[k];
                        for l in 0..nt {
                            jtj[k * nt + l] += row[k] * row[l];
                        }
                    }
                }
            }
            Ok(Share {
                loss,
                grad,
                jtj,
                n_forward: 1,
            })
        }
        GradientMode::FiniteDifference => {
            let path = data.path(d, &reward, mpc)?;
            let loss = residual_loss(&path, demo);
            let mut grad = vec![0.0; nt];
            let mut cols = Vec::with_capacity(nt);
            for k in 0..nt {
                let mut plus = theta.to_vec();
                let mut minus = theta.to_vec();
                plus[k] += fd_step;
                minus[k] -= fd_step;
                let pp = data.path(d, &data.reward(&plus)?, mpc)?;
                let pm = data.path(d, &data.reward(&minus)?, mpc)?;
                grad[k] = (residual_loss(&pp, demo) - residual_loss(&pm, demo)) / (2.0 * fd_step);
                cols.push((pp - pm) / (2.0 * fd_step));
            }
            let mut jtj = vec![0.0; nt * nt];
            for k in 0..nt {
                for l in 0..nt {
                    jtj[k * nt + l] = cols[k].dot(&cols[l]);
                }
            }
            Ok(Share {
                loss,
                grad,
                jtj,
                n_forward: 1 + 2 * nt,
            })
        }
    }
}

/// Runs `f` on `pool` if given, else on the caller's (global) pool.
fn on_pool<R: Send>(pool: Option<&rayon::ThreadPool>, f: impl FnOnce() -> R + Send) -> R {
    match pool {
        Some(p) => p.install(f),
        None => f(),
    }
}

/// The data term `L`, its gradient and `J^T J` at `theta`, and the forward solves it took.
pub(super) fn evaluate_data(
    data: &Data<'_>,
    theta: &[f64],
    params: &IocParams,
    pool: Option<&rayon::ThreadPool>,
) -> Result<(Evaluation, usize)> {
    let (mpc, mode, fd_step) = (&params.mpc, params.gradient, params.fd_step);
    let nt = data.n_theta();
    if theta.len() != nt {
        return Err(LfdError::shape(
            "theta",
            format!("({nt},) = p * (1 + number of classes)"),
            format!("({},)", theta.len()),
        ));
    }
    check_finite("theta", theta)?;
    let shares: Vec<Result<Share>> = on_pool(pool, || {
        (0..data.demos.len())
            .into_par_iter()
            .map(|d| demo_share(data, d, theta, mpc, mode, fd_step))
            .collect()
    });
    // Fixed-order reduction: the result does not depend on the thread count.
    let mut loss = 0.0;
    let mut grad = vec![0.0; nt];
    let mut jtj = DMatrix::zeros(nt, nt);
    let mut n_forward = 0;
    let mut n_residuals = 0;
    for (d, s) in shares.into_iter().enumerate() {
        let s = s?;
        loss += s.loss;
        for k in 0..nt {
            grad[k] += s.grad[k];
            for l in 0..nt {
                jtj[(k, l)] += s.jtj[k * nt + l];
            }
        }
        n_forward += s.n_forward;
        n_residuals += data.demos[d].points.len();
    }
    Ok((
        Evaluation {
            loss,
            gradient: grad,
            jtj,
            n_residuals,
        },
        n_forward,
    ))
}

/// Loss, gradient (exact or central differences) and `J^T J` at log-parameters `theta`.
///
/// `nominals` holds one path for all demos or one per demo.
pub fn evaluate(
    theta: &[f64],
    demos: &[Demo],
    nominals: &[DMatrix<f64>],
    params: &IocParams,
) -> Result<Evaluation> {
    let data = Data::new(demos, nominals, &params.classes)?;
    let pool = build_pool(params.n_threads)?;
    Ok(evaluate_data(&data, theta, params, pool.as_ref())?.0)
}
