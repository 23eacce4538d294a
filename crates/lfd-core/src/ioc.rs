//! `ioc`: inverse optimal control, the paper's eq. (6): learn the reward from demonstrations.
//!
//! ```text
//! L(theta) = sum_d sum_i || xbar_{theta, E_d}(i) - x_d(i) ||^2
//! ```
//!
//! `xbar` is the closed-loop MPC path ([`crate::mpc`]) in demo `d`'s environment around the
//! nominal path, `theta = log([diag Q, diag Rinv_c ...])` (classes in the order given).
//!
//! - **Loss and gradient.** The forward solves of all demos run in parallel (rayon); per-demo
//!   results are collected in order and summed serially, so serial and parallel evaluations agree
//!   bit for bit. The exact gradient comes from [`crate::mpc::Planner::run_with_sensitivity`]:
//!   implicit differentiation of each step's optimality conditions (active bounds held fixed),
//!   carried forward through the offset dynamics, so `d_t` depends on theta through all earlier
//!   steps; `dL/dtheta = sum 2 (xbar - x_d)^T dxbar/dtheta`. Central differences
//!   ([`GradientMode::FiniteDifference`]) are the alternative and the check.
//! - **Prior.** The objective minimised is
//!
//!   ```text
//!   F(theta) = L(theta) + lambda ||theta - theta_0||^2,   lambda = w l^2
//!   ```
//!
//!   with `theta_0` the start (`init` or the clearance-based one below), `l` the nominal path's
//!   largest coordinate range and `w` = `prior_weight` (`1e-6` by default, 0 turns it off): a
//!   weak Gaussian prior in log space that keeps the components the demos do not determine
//!   (`Q_x` along a corridor, `Q_z` when the demos detour only in xy) near their start. The
//!   report gives per component `prior_share = lambda / (lambda + s_k^2)` (`s_k` the profile
//!   sensitivity of the data term, below) and `prior_dominated = prior_share > 0.5`.
//! - **Optimiser.** argmin's L-BFGS (More-Thuente line search) over log-parameters, from several
//!   seeded starts; the best final objective wins. The loss has flat regions (a Gaussian that no
//!   longer reaches the path has zero gradient), so the first step is kept modest: each start
//!   scales the loss so that the first (steepest-descent) step has length `first_step` (0.3 by
//!   default) in log space. A trial point that cannot be evaluated (a forward solve or its
//!   sensitivity fails, or `|theta_k| > 300`) and a line search without descent are failed
//!   steps: L-BFGS restarts from the best point with fresh memory and a first step ten times
//!   shorter (at most 3 times, while that improves `F`); the start's [`Termination`] says how
//!   it ended.
//! - **Initialisation.** Unless `init` is given, each class starts from the clearance its demos
//!   show: `c_c` is the smallest distance between a class-`c` obstacle and its demo. With
//!   `r c^2 = ln(r / q)` (an obstacle on a straight path, isotropic `Rinv = r I`, `Q = q I`) and a
//!   fixed `kappa = r c^2 = 3`: `r_c = 3 / c_c^2` and `q = geomean_c(r_c) e^-3`. Starts after the
//!   first add seeded normal perturbations (standard deviation `start_spread = 0.5`) in log space.
//! - **Report.** Per-iteration loss, gradient norm, forward solves and time; per start the
//!   termination reason; the eigen-decomposition of the Gauss-Newton matrix `J^T J` (`J` the
//!   Jacobian of all residuals in theta) at the solution, and for each component its profile
//!   sensitivity `s_k = 1 / sqrt((J^T J)^-1_kk)` (metres of path per unit of log-parameter once
//!   the other components re-adjust). A component is flagged poorly determined when
//!   `s_k < identifiability_threshold * sqrt(lambda_max)` (default `1e-2`).

use crate::error::{check_finite, LfdError, Result};
use crate::linalg::SplitMix64;
use crate::mpc::{MpcParams, Planner};
use crate::reward::Reward;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

pub use crate::data::Demo;

/// How the gradient of the loss is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum GradientMode {
    /// Implicit differentiation of the closed-loop MPC path (default).
    Exact,
    /// Central differences in log space (`2 n_theta` forward solves per demo).
    FiniteDifference,
}

/// Validated IOC settings. Defaults (set in [`IocParams::new`]): default MPC, `n_starts = 1`,
/// `seed = 0`, `max_iter = 100`, exact gradient, `init = None` (from the clearances),
/// `fd_step = 1e-5`, `first_step = 0.3`, `start_spread = 0.5`, `gtol = 1e-9`,
/// `identifiability_threshold = 1e-2`, `prior_weight = 1e-6`, all threads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IocParams {
    classes: Vec<String>,
    mpc: MpcParams,
    n_starts: usize,
    seed: u64,
    max_iter: usize,
    gradient: GradientMode,
    init: Option<Vec<f64>>,
    fd_step: f64,
    first_step: f64,
    start_spread: f64,
    gtol: f64,
    identifiability_threshold: f64,
    #[serde(default = "default_prior_weight")]
    prior_weight: f64,
    n_threads: Option<usize>,
}

fn default_prior_weight() -> f64 {
    DEFAULT_PRIOR_WEIGHT
}

/// Default of [`IocParams::with_prior_weight`].
pub const DEFAULT_PRIOR_WEIGHT: f64 = 1e-6;
/// Restarts of L-BFGS from the best point, with a first step ten times shorter each, after a
/// line search that failed.
const MAX_RESTARTS: usize = 3;
/// A trial point with a log-parameter beyond this (a weight beyond `e^300`) counts as failed.
const LOG_LIMIT: f64 = 300.0;

fn positive(name: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(LfdError::invalid(
            name,
            format!("must be positive and finite, got {v}"),
        ))
    }
}

impl IocParams {
    /// Settings for learning one `Rinv` per class of `classes` (non-empty, unique names).
    pub fn new(classes: Vec<String>) -> Result<Self> {
        if classes.is_empty() {
            return Err(LfdError::invalid(
                "classes",
                "give at least one obstacle class to learn",
            ));
        }
        for (i, c) in classes.iter().enumerate() {
            if c.is_empty() {
                return Err(LfdError::invalid(
                    "classes",
                    "class names must be non-empty",
                ));
            }
            if classes[..i].contains(c) {
                return Err(LfdError::invalid(
                    "classes",
                    format!("class {c:?} given twice"),
                ));
            }
        }
        Ok(IocParams {
            classes,
            mpc: MpcParams::default(),
            n_starts: 1,
            seed: 0,
            max_iter: 100,
            gradient: GradientMode::Exact,
            init: None,
            fd_step: 1e-5,
            first_step: 0.3,
            start_spread: 0.5,
            gtol: 1e-9,
            identifiability_threshold: 1e-2,
            prior_weight: DEFAULT_PRIOR_WEIGHT,
            n_threads: None,
        })
    }

    /// MPC settings of the forward solves.
    pub fn with_mpc(mut self, mpc: MpcParams) -> Self {
        self.mpc = mpc;
        self
    }
    /// Number of seeded starts (`>= 1`).
    pub fn with_n_starts(mut self, n: usize) -> Result<Self> {
        crate::error::check_at_least("n_starts", n, 1)?;
        self.n_starts = n;
        Ok(self)
    }
    /// Seed of the start perturbations.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
    /// L-BFGS iteration cap per start (`>= 1`).
    pub fn with_max_iter(mut self, n: usize) -> Result<Self> {
        crate::error::check_at_least("max_iter", n, 1)?;
        self.max_iter = n;
        Ok(self)
    }
    /// Gradient mode.
    pub fn with_gradient(mut self, g: GradientMode) -> Self {
        self.gradient = g;
        self
    }
    /// Initial log-parameters (`p (1 + K)` values), or `None` for the clearance-based start.
    pub fn with_init(mut self, init: Option<Vec<f64>>) -> Result<Self> {
        if let Some(v) = &init {
            check_finite("init", v)?;
        }
        self.init = init;
        Ok(self)
    }
    /// Step of the central differences in log space (`> 0`).
    pub fn with_fd_step(mut self, h: f64) -> Result<Self> {
        self.fd_step = positive("fd_step", h)?;
        Ok(self)
    }
    /// Length of the first L-BFGS step in log space (`> 0`).
    pub fn with_first_step(mut self, s: f64) -> Result<Self> {
        self.first_step = positive("first_step", s)?;
        Ok(self)
    }
    /// Standard deviation of the start perturbations in log space (`>= 0`).
    pub fn with_start_spread(mut self, s: f64) -> Result<Self> {
        if !(s.is_finite() && s >= 0.0) {
            return Err(LfdError::invalid(
                "start_spread",
                format!("must be >= 0, got {s}"),
            ));
        }
        self.start_spread = s;
        Ok(self)
    }
    /// Gradient tolerance relative to the first step's gradient (`> 0`).
    pub fn with_gtol(mut self, g: f64) -> Result<Self> {
        self.gtol = positive("gtol", g)?;
        Ok(self)
    }
    /// Relative profile sensitivity below which a component is flagged (`> 0`).
    pub fn with_identifiability_threshold(mut self, t: f64) -> Result<Self> {
        self.identifiability_threshold = positive("identifiability_threshold", t)?;
        Ok(self)
    }
    /// Weight `w` of the log-space prior (`>= 0`; 0 turns it off): the objective is
    /// `L(theta) + w l^2 ||theta - theta_0||^2`, `l` the largest coordinate range of the nominal
    /// path, `theta_0` the initial log-parameters (see the module docs).
    pub fn with_prior_weight(mut self, w: f64) -> Result<Self> {
        if !(w.is_finite() && w >= 0.0) {
            return Err(LfdError::invalid(
                "prior_weight",
                format!("must be >= 0 and finite, got {w}"),
            ));
        }
        self.prior_weight = w;
        Ok(self)
    }
    /// Threads of the parallel forward solves (`None`: all cores).
    pub fn with_n_threads(mut self, n: Option<usize>) -> Result<Self> {
        crate::error::check_threads(n)?;
        self.n_threads = n;
        Ok(self)
    }
    /// The classes learnt.
    pub fn classes(&self) -> &[String] {
        &self.classes
    }
    /// MPC settings.
    pub fn mpc(&self) -> &MpcParams {
        &self.mpc
    }
}

/// One L-BFGS iteration of one start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Iteration {
    /// Start index.
    pub start: usize,
    /// Iteration within the start (1-based).
    pub iteration: usize,
    /// Loss `L(theta)` (unscaled).
    pub loss: f64,
    /// Euclidean norm of `dL/dtheta` (unscaled).
    pub grad_norm: f64,
    /// Forward solves (MPC plans of one demo) so far, over all starts.
    pub n_forward: usize,
    /// Seconds since the fit started.
    pub elapsed: f64,
    /// Current log-parameters.
    pub theta: Vec<f64>,
}

/// Why a start of the fit stopped (the human-readable text is [`StartReport::termination`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// The gradient norm fell below `gtol` times the start's.
    Converged,
    /// `max_iter` iterations done.
    MaxIterations,
    /// The progress callback asked to stop.
    Callback,
    /// The gradient was exactly zero at the start (nothing to do).
    ZeroGradient,
    /// The line search could not make progress, also after restarting L-BFGS from the best point
    /// with shorter steps; the fit ends at the best point found (usually near a minimum where the
    /// loss is flat to rounding).
    LineSearchFailed,
    /// A trial point of the line search could not be evaluated (e.g. a forward solve failed
    /// there), also after restarting with shorter steps; the fit ends at the best point found,
    /// which may not be a minimum.
    TrialPointFailed,
}

impl Termination {
    /// Whether the fit ended in a way the user should be warned about.
    pub fn is_failure(self) -> bool {
        matches!(self, Termination::TrialPointFailed)
    }
}

/// Outcome of one start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartReport {
    /// Log-parameters it started from.
    pub init: Vec<f64>,
    /// Best log-parameters it reached.
    pub theta: Vec<f64>,
    /// Loss there.
    pub loss: f64,
    /// L-BFGS iterations.
    pub iterations: usize,
    /// Forward solves of this start.
    pub n_forward: usize,
    /// Why it stopped.
    pub termination: String,
    /// Why it stopped, as a status.
    pub status: Termination,
    /// Restarts of L-BFGS from the best point after a failed line search.
    pub restarts: usize,
    /// Seconds.
    pub wall_time: f64,
}

/// What a fit did and how well each parameter is determined.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IocReport {
    /// Component names: `Q[0]`, `Q[1]`, ..., `R_inv[<class>][0]`, ...
    pub components: Vec<String>,
    /// Every iteration of every start, in order.
    pub iterations: Vec<Iteration>,
    /// One entry per start.
    pub starts: Vec<StartReport>,
    /// Index of the start that won.
    pub best_start: usize,
    /// The fitted log-parameters.
    pub theta: Vec<f64>,
    /// The loss there.
    pub loss: f64,
    /// Norm of the gradient there.
    pub grad_norm: f64,
    /// Forward solves in total.
    pub n_forward: usize,
    /// Termination reason of the winning start.
    pub termination: String,
    /// Termination status of the winning start.
    pub status: Termination,
    /// The prior's weight `w` as given.
    pub prior_weight: f64,
    /// Its curvature scale `lambda = w l^2` (`l` the nominal's largest coordinate range).
    pub prior_lambda: f64,
    /// The prior's centre `theta_0` (the initial log-parameters).
    pub prior_center: Vec<f64>,
    /// The prior term `lambda ||theta - theta_0||^2` at the solution (`loss` is the data term).
    pub prior_loss: f64,
    /// Per component, the prior's share of the curvature in that direction,
    /// `lambda / (lambda + s_k^2)` with `s_k` the profile sensitivity of the data term.
    pub prior_share: Vec<f64>,
    /// Components whose value the prior rather than the demos sets (`prior_share > 0.5`).
    pub prior_dominated: Vec<bool>,
    /// Seconds for the whole fit.
    pub wall_time: f64,
    /// Root-mean-square residual per coordinate at the solution (metres).
    pub rms_residual: f64,
    /// Eigenvalues of `J^T J` at the solution, descending.
    pub gn_eigenvalues: Vec<f64>,
    /// Matching unit eigenvectors (columns).
    pub gn_eigenvectors: DMatrix<f64>,
    /// Profile sensitivity `1 / sqrt((J^T J)^-1_kk)` per component.
    pub sensitivity: Vec<f64>,
    /// `sensitivity / sqrt(lambda_max)`.
    pub relative_sensitivity: Vec<f64>,
    /// Approximate standard error of each log-parameter, `rms_residual sqrt((J^T J)^-1_kk)`.
    pub std_error: Vec<f64>,
    /// Whether each component is well determined by the data.
    pub well_determined: Vec<bool>,
}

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

/// Validated problem data shared by the evaluations.
struct Data<'a> {
    demos: &'a [Demo],
    nominals: &'a [DMatrix<f64>],
    classes: Vec<String>,
    p: usize,
}

impl<'a> Data<'a> {
    fn new(demos: &'a [Demo], nominals: &'a [DMatrix<f64>], classes: &[String]) -> Result<Self> {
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

    /// Largest coordinate range of the (first) nominal path.
    fn extent(&self) -> f64 {
        self.nominals[0]
            .column_iter()
            .map(|c| c.max() - c.min())
            .fold(0.0, f64::max)
    }

    fn n_theta(&self) -> usize {
        self.p * (1 + self.classes.len())
    }

    fn nominal(&self, d: usize) -> &DMatrix<f64> {
        if self.nominals.len() == 1 {
            &self.nominals[0]
        } else {
            &self.nominals[d]
        }
    }

    fn reward(&self, theta: &[f64]) -> Result<Reward> {
        Reward::from_theta(theta, &self.classes, self.p)
    }

    /// The closed-loop path of demo `d` (one forward solve).
    fn path(&self, d: usize, reward: &Reward, mpc: &MpcParams) -> Result<DMatrix<f64>> {
        let demo = &self.demos[d];
        Ok(Planner::new(self.nominal(d), &demo.obstacles, reward, mpc)?
            .run()?
            .path)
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

fn evaluate_data(
    data: &Data<'_>,
    theta: &[f64],
    mpc: &MpcParams,
    mode: GradientMode,
    fd_step: f64,
    pool: Option<&rayon::ThreadPool>,
) -> Result<(Evaluation, usize)> {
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

fn build_pool(n_threads: Option<usize>) -> Result<Option<rayon::ThreadPool>> {
    n_threads
        .map(|n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| LfdError::invalid("n_threads", e.to_string()))
        })
        .transpose()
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
    Ok(evaluate_data(
        &data,
        theta,
        &params.mpc,
        params.gradient,
        params.fd_step,
        pool.as_ref(),
    )?
    .0)
}

/// The clearance-based start (see the module docs).
pub fn initial_theta(
    demos: &[Demo],
    nominals: &[DMatrix<f64>],
    classes: &[String],
) -> Result<Vec<f64>> {
    let data = Data::new(demos, nominals, classes)?;
    Ok(clearance_init(&data))
}

fn clearance_init(data: &Data<'_>) -> Vec<f64> {
    const KAPPA: f64 = 3.0;
    let p = data.p;
    let mut clearance = vec![f64::INFINITY; data.classes.len()];
    for demo in data.demos {
        for o in &demo.obstacles {
            let c = data.classes.iter().position(|c| c == &o.class).unwrap_or(0);
            let dist = (0..demo.points.nrows())
                .map(|t| {
                    (0..p)
                        .map(|i| (demo.points[(t, i)] - o.position[i]).powi(2))
                        .sum::<f64>()
                        .sqrt()
                })
                .fold(f64::INFINITY, f64::min);
            clearance[c] = clearance[c].min(dist);
        }
    }
    // Guard against an obstacle sitting on a demo (no clearance information): 1 mm floor
    // relative to the path's extent.
    let extent = data.nominals[0]
        .column_iter()
        .map(|c| c.max() - c.min())
        .fold(0.0, f64::max)
        .max(1e-9);
    let r: Vec<f64> = clearance
        .iter()
        .map(|&c| KAPPA / c.max(5e-3 * extent).powi(2))
        .collect();
    let log_q = r.iter().map(|v| v.ln()).sum::<f64>() / r.len() as f64 - KAPPA;
    let mut theta = vec![log_q; p];
    for rc in r {
        theta.resize(theta.len() + p, rc.ln());
    }
    theta
}

/// Progress callback: called after every L-BFGS iteration on the fitting thread. Return
/// `Ok(true)` to stop the fit (it then returns the best point so far), or an error (e.g.
/// [`LfdError::Interrupted`]) to abort it.
pub type Progress = Box<dyn FnMut(&Iteration) -> Result<bool> + Send>;

/// The last evaluation: theta's bits, loss, gradient.
type Cache = Option<(Vec<u64>, f64, Vec<f64>)>;

/// State shared by the loss wrapper and the observer of one fit.
struct FitState {
    n_forward: AtomicUsize,
    /// Best evaluated point of the current start: (loss, theta).
    best: Mutex<(f64, Vec<f64>)>,
    /// Last evaluation: theta bits, loss, gradient.
    cache: Mutex<Cache>,
    records: Mutex<Vec<Iteration>>,
    callback: Mutex<Option<Progress>>,
    stop: Mutex<Option<StopReason>>,
    start: Mutex<usize>,
    /// Iterations of the current start before its latest restart.
    iter_offset: AtomicUsize,
    t0: Instant,
}

/// The log-space prior: `lambda ||theta - center||^2`.
struct Prior {
    center: Vec<f64>,
    lambda: f64,
}

impl Prior {
    fn value(&self, theta: &[f64]) -> f64 {
        self.lambda
            * theta
                .iter()
                .zip(&self.center)
                .map(|(t, c)| (t - c) * (t - c))
                .sum::<f64>()
    }
}

#[derive(Debug, Clone)]
enum StopReason {
    Callback,
    Error(LfdError),
}

struct LossFn<'a> {
    data: &'a Data<'a>,
    params: &'a IocParams,
    prior: &'a Prior,
    pool: Option<&'a rayon::ThreadPool>,
    state: Arc<FitState>,
    scale: f64,
}

impl LossFn<'_> {
    fn eval(
        &self,
        theta: &DVector<f64>,
    ) -> std::result::Result<(f64, Vec<f64>), argmin::core::Error> {
        let key: Vec<u64> = theta.iter().map(|v| v.to_bits()).collect();
        if let Ok(cache) = self.state.cache.lock() {
            if let Some((k, l, g)) = cache.as_ref() {
                if *k == key {
                    return Ok((*l, g.clone()));
                }
            }
        }
        let result = if theta.iter().all(|v| v.abs() <= LOG_LIMIT) {
            evaluate_data(
                self.data,
                theta.as_slice(),
                &self.params.mpc,
                self.params.gradient,
                self.params.fd_step,
                self.pool,
            )
        } else {
            Err(LfdError::Convergence {
                context: "IOC".into(),
                iterations: 0,
                reason: format!("a log-parameter of the trial point is beyond +-{LOG_LIMIT}"),
            })
        };
        let (mut ev, nf) = match result {
            Ok(v) => v,
            Err(e) => {
                if let Ok(mut s) = self.state.stop.lock() {
                    *s = Some(StopReason::Error(e.clone()));
                }
                return Err(argmin::core::Error::msg(e.to_string()));
            }
        };
        self.state.n_forward.fetch_add(nf, Ordering::SeqCst);
        if self.prior.lambda > 0.0 {
            ev.loss += self.prior.value(theta.as_slice());
            for (g, (t, c)) in ev
                .gradient
                .iter_mut()
                .zip(theta.iter().zip(&self.prior.center))
            {
                *g += 2.0 * self.prior.lambda * (t - c);
            }
        }
        if let Ok(mut best) = self.state.best.lock() {
            if ev.loss < best.0 {
                *best = (ev.loss, theta.as_slice().to_vec());
            }
        }
        if let Ok(mut cache) = self.state.cache.lock() {
            *cache = Some((key, ev.loss, ev.gradient.clone()));
        }
        Ok((ev.loss, ev.gradient))
    }
}

impl argmin::core::CostFunction for LossFn<'_> {
    type Param = DVector<f64>;
    type Output = f64;
    fn cost(&self, theta: &DVector<f64>) -> std::result::Result<f64, argmin::core::Error> {
        Ok(self.eval(theta)?.0 * self.scale)
    }
}

impl argmin::core::Gradient for LossFn<'_> {
    type Param = DVector<f64>;
    type Gradient = DVector<f64>;
    fn gradient(
        &self,
        theta: &DVector<f64>,
    ) -> std::result::Result<DVector<f64>, argmin::core::Error> {
        let g = self.eval(theta)?.1;
        Ok(DVector::from_iterator(
            g.len(),
            g.into_iter().map(|v| v * self.scale),
        ))
    }
}

type State = argmin::core::IterState<DVector<f64>, DVector<f64>, (), (), (), f64>;

struct Observer {
    state: Arc<FitState>,
    scale: f64,
}

impl argmin::core::observers::Observe<State> for Observer {
    fn observe_iter(
        &mut self,
        st: &State,
        _kv: &argmin::core::KV,
    ) -> std::result::Result<(), argmin::core::Error> {
        use argmin::core::State as _;
        let theta = st
            .get_param()
            .map(|p| p.as_slice().to_vec())
            .unwrap_or_default();
        let grad_norm = st
            .get_gradient()
            .map(|g| g.norm() / self.scale)
            .unwrap_or(f64::NAN);
        let rec = Iteration {
            start: self.state.start.lock().map(|s| *s).unwrap_or(0),
            iteration: self.state.iter_offset.load(Ordering::SeqCst) + st.get_iter() as usize + 1,
            loss: st.get_cost() / self.scale,
            grad_norm,
            n_forward: self.state.n_forward.load(Ordering::SeqCst),
            elapsed: self.state.t0.elapsed().as_secs_f64(),
            theta,
        };
        let verdict = match self.state.callback.lock() {
            Ok(mut cb) => match cb.as_mut() {
                Some(f) => f(&rec),
                None => Ok(false),
            },
            Err(_) => Ok(false),
        };
        if let Ok(mut r) = self.state.records.lock() {
            r.push(rec);
        }
        let stop = match verdict {
            Ok(false) => return Ok(()),
            Ok(true) => StopReason::Callback,
            Err(e) => StopReason::Error(e),
        };
        if let Ok(mut s) = self.state.stop.lock() {
            *s = Some(stop);
        }
        Err(argmin::core::Error::msg("stopped"))
    }
}

/// Fits the reward to the demos (see the module docs). Returns the reward and the report.
///
/// # Errors
/// `InvalidParameter`/`Shape`/`NonFinite` for bad demos (empty list, lengths that differ from the
/// nominal's, NaN), a class without any obstacle in the demos (not identifiable), obstacles of
/// classes not learnt or a bad `init`; errors of the forward solves; whatever the progress
/// callback returns (e.g. [`LfdError::Interrupted`]).
pub fn fit(
    demos: &[Demo],
    nominals: &[DMatrix<f64>],
    params: &IocParams,
    progress: Option<Progress>,
) -> Result<(Reward, IocReport)> {
    let data = Data::new(demos, nominals, &params.classes)?;
    let nt = data.n_theta();
    let init = match &params.init {
        Some(v) => {
            if v.len() != nt {
                return Err(LfdError::shape(
                    "init",
                    format!("({nt},) = p * (1 + number of classes)"),
                    format!("({},)", v.len()),
                ));
            }
            v.clone()
        }
        None => clearance_init(&data),
    };
    let extent = data.extent();
    let prior = Prior {
        center: init.clone(),
        lambda: params.prior_weight * extent * extent,
    };
    let pool = build_pool(params.n_threads)?;
    let state = Arc::new(FitState {
        n_forward: AtomicUsize::new(0),
        best: Mutex::new((f64::INFINITY, init.clone())),
        cache: Mutex::new(None),
        records: Mutex::new(Vec::new()),
        callback: Mutex::new(progress),
        stop: Mutex::new(None),
        start: Mutex::new(0),
        iter_offset: AtomicUsize::new(0),
        t0: Instant::now(),
    });
    let mut rng = SplitMix64::new(params.seed);
    let mut starts = Vec::with_capacity(params.n_starts);
    for s in 0..params.n_starts {
        let theta0: Vec<f64> = if s == 0 {
            init.clone()
        } else {
            init.iter()
                .map(|v| v + params.start_spread * rng.next_normal())
                .collect()
        };
        let t_start = Instant::now();
        let nf_before = state.n_forward.load(Ordering::SeqCst);
        if let Ok(mut st) = state.start.lock() {
            *st = s;
        }
        if let Ok(mut b) = state.best.lock() {
            *b = (f64::INFINITY, theta0.clone());
        }
        state.iter_offset.store(0, Ordering::SeqCst);
        let run = run_start(&data, params, &prior, pool.as_ref(), &state, &theta0)?;
        let (loss, theta) = state
            .best
            .lock()
            .map(|b| b.clone())
            .unwrap_or((f64::INFINITY, theta0.clone()));
        starts.push(StartReport {
            init: theta0,
            theta,
            loss,
            iterations: run.iterations,
            n_forward: state.n_forward.load(Ordering::SeqCst) - nf_before,
            termination: run.text,
            status: run.status,
            restarts: run.restarts,
            wall_time: t_start.elapsed().as_secs_f64(),
        });
        if run.status == Termination::Callback {
            break;
        }
    }
    let best_start = starts
        .iter()
        .enumerate()
        .fold((0, f64::INFINITY), |a, (i, s)| {
            if s.loss < a.1 {
                (i, s.loss)
            } else {
                a
            }
        })
        .0;
    let theta = starts[best_start].theta.clone();
    // Gauss-Newton matrix of the data term at the solution (exact sensitivities unless FD was
    // asked for).
    let (ev, nf) = evaluate_data(
        &data,
        &theta,
        &params.mpc,
        params.gradient,
        params.fd_step,
        pool.as_ref(),
    )?;
    state.n_forward.fetch_add(nf, Ordering::SeqCst);
    let report_id = identifiability(&ev, params.identifiability_threshold);
    let reward = data.reward(&theta)?;
    let mut components: Vec<String> = (0..data.p).map(|i| format!("Q[{i}]")).collect();
    for c in &data.classes {
        components.extend((0..data.p).map(|i| format!("R_inv[{c:?}][{i}]")));
    }
    let records = state.records.lock().map(|r| r.clone()).unwrap_or_default();
    let prior_share: Vec<f64> = report_id
        .2
        .iter()
        .map(|s| {
            if prior.lambda > 0.0 {
                prior.lambda / (prior.lambda + s * s)
            } else {
                0.0
            }
        })
        .collect();
    let mut grad = ev.gradient.clone();
    for (g, (t, c)) in grad.iter_mut().zip(theta.iter().zip(&prior.center)) {
        *g += 2.0 * prior.lambda * (t - c);
    }
    let report = IocReport {
        components,
        iterations: records,
        best_start,
        loss: ev.loss,
        grad_norm: grad.iter().map(|v| v * v).sum::<f64>().sqrt(),
        n_forward: state.n_forward.load(Ordering::SeqCst),
        termination: starts[best_start].termination.clone(),
        status: starts[best_start].status,
        prior_weight: params.prior_weight,
        prior_lambda: prior.lambda,
        prior_loss: prior.value(&theta),
        prior_center: prior.center.clone(),
        prior_dominated: prior_share.iter().map(|&r| r > 0.5).collect(),
        prior_share,
        theta,
        wall_time: state.t0.elapsed().as_secs_f64(),
        rms_residual: (ev.loss / ev.n_residuals.max(1) as f64).sqrt(),
        gn_eigenvalues: report_id.0,
        gn_eigenvectors: report_id.1,
        sensitivity: report_id.2,
        relative_sensitivity: report_id.3,
        std_error: report_id
            .4
            .iter()
            .map(|v| v * (ev.loss / ev.n_residuals.max(1) as f64).sqrt())
            .collect(),
        well_determined: report_id.5,
        starts,
    };
    Ok((reward, report))
}

/// How one start ended.
struct StartRun {
    iterations: usize,
    status: Termination,
    text: String,
    restarts: usize,
}

/// One start: L-BFGS from `theta0`; after a failed line search (a trial point that could not be
/// evaluated, or no descent along the search direction), L-BFGS restarts from the best point
/// found with fresh memory and a first step ten times shorter, at most [`MAX_RESTARTS`] times
/// and only while the restarts improve the objective.
fn run_start(
    data: &Data<'_>,
    params: &IocParams,
    prior: &Prior,
    pool: Option<&rayon::ThreadPool>,
    state: &Arc<FitState>,
    theta0: &[f64],
) -> Result<StartRun> {
    use argmin::core::observers::ObserverMode;
    use argmin::core::{Executor, State as _, TerminationReason};
    use argmin::solver::linesearch::MoreThuenteLineSearch;
    use argmin::solver::quasinewton::LBFGS;

    let probe = LossFn {
        data,
        params,
        prior,
        pool,
        state: state.clone(),
        scale: 1.0,
    };
    // Errors at the start itself are about the data: they propagate.
    let (_, g0) = probe
        .eval(&DVector::from_column_slice(theta0))
        .map_err(|_| take_error(state))?;
    let g0norm = g0.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !(g0norm > 0.0 && g0norm.is_finite()) {
        return Ok(StartRun {
            iterations: 0,
            status: Termination::ZeroGradient,
            text: "zero gradient at the start".into(),
            restarts: 0,
        });
    }
    let mut x = theta0.to_vec();
    let mut gnorm = g0norm;
    let mut first_step = params.first_step;
    let mut iterations = 0usize;
    let mut restarts = 0usize;
    loop {
        let budget = params.max_iter - iterations;
        let scale = first_step / gnorm;
        let problem = LossFn {
            data,
            params,
            prior,
            pool,
            state: state.clone(),
            scale,
        };
        let linesearch = MoreThuenteLineSearch::new()
            .with_bounds(f64::EPSILON.sqrt(), 20.0)
            .map_err(|e| LfdError::invalid("first_step", e.to_string()))?;
        // The tolerance stays relative to the start's gradient across restarts.
        let solver = LBFGS::new(linesearch, 7)
            .with_tolerance_grad(params.gtol * g0norm * scale)
            .map_err(|e| LfdError::invalid("gtol", e.to_string()))?;
        let observer = Observer {
            state: state.clone(),
            scale,
        };
        state.iter_offset.store(iterations, Ordering::SeqCst);
        let before = state.best.lock().map(|b| b.0).unwrap_or(f64::INFINITY);
        let res = Executor::new(problem, solver)
            .configure(|st| {
                st.param(DVector::from_column_slice(&x))
                    .max_iters(budget as u64)
            })
            .add_observer(observer, ObserverMode::Always)
            .run();
        let (status, text) = match res {
            Ok(r) => {
                iterations += r.state().get_iter() as usize;
                let failed = state.stop.lock().ok().and_then(|mut s| s.take());
                match (failed, r.state().get_termination_reason()) {
                    (Some(StopReason::Error(e)), _) => (
                        Termination::TrialPointFailed,
                        format!("a trial point of the line search could not be evaluated ({e})"),
                    ),
                    (Some(StopReason::Callback), _) => {
                        (Termination::Callback, "stopped by the callback".into())
                    }
                    (None, Some(TerminationReason::SolverConverged)) => {
                        (Termination::Converged, "converged".into())
                    }
                    (None, Some(TerminationReason::MaxItersReached)) => (
                        Termination::MaxIterations,
                        "maximum iterations reached".into(),
                    ),
                    (None, Some(t)) => (Termination::LineSearchFailed, t.text().to_string()),
                    (None, None) => (Termination::LineSearchFailed, "stopped".into()),
                }
            }
            Err(e) => {
                let this = state.start.lock().map(|s| *s).unwrap_or(0);
                iterations = state
                    .records
                    .lock()
                    .map(|r| r.iter().filter(|i| i.start == this).count())
                    .unwrap_or(iterations);
                match state.stop.lock().ok().and_then(|mut s| s.take()) {
                    Some(StopReason::Callback) => {
                        (Termination::Callback, "stopped by the callback".into())
                    }
                    Some(StopReason::Error(e)) => return Err(e),
                    None => (
                        Termination::LineSearchFailed,
                        format!("line search failed: {e}"),
                    ),
                }
            }
        };
        let failed = matches!(
            status,
            Termination::TrialPointFailed | Termination::LineSearchFailed
        );
        let (best_loss, best_theta) = state
            .best
            .lock()
            .map(|b| b.clone())
            .unwrap_or((f64::INFINITY, x.clone()));
        let improved = best_loss < before;
        if !failed || restarts >= MAX_RESTARTS || iterations >= params.max_iter || !improved {
            let text = if failed && restarts > 0 {
                format!(
                    "{text}; stopped at the best point after {restarts} restart(s) with shorter \
                     steps"
                )
            } else {
                text
            };
            return Ok(StartRun {
                iterations,
                status,
                text,
                restarts,
            });
        }
        // Step back to the best point and shrink the first step.
        restarts += 1;
        first_step *= 0.1;
        let (_, g) = probe
            .eval(&DVector::from_column_slice(&best_theta))
            .map_err(|_| take_error(state))?;
        gnorm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
        x = best_theta;
        if !(gnorm > 0.0 && gnorm.is_finite()) {
            return Ok(StartRun {
                iterations,
                status: Termination::Converged,
                text: "converged (zero gradient)".into(),
                restarts,
            });
        }
    }
}

fn take_error(state: &FitState) -> LfdError {
    match state.stop.lock().ok().and_then(|mut s| s.take()) {
        Some(StopReason::Error(e)) => e,
        _ => LfdError::Convergence {
            context: "IOC".into(),
            iterations: 0,
            reason: "the loss could not be evaluated at the start".into(),
        },
    }
}

type Identifiability = (
    Vec<f64>,
    DMatrix<f64>,
    Vec<f64>,
    Vec<f64>,
    Vec<f64>,
    Vec<bool>,
);

/// Eigen-decomposition of `J^T J` and per-component profile sensitivities.
fn identifiability(ev: &Evaluation, threshold: f64) -> Identifiability {
    let g = &ev.jtj;
    let n = g.nrows();
    let eig = g.clone().symmetric_eigen();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let values: Vec<f64> = order.iter().map(|&k| eig.eigenvalues[k].max(0.0)).collect();
    let vectors = DMatrix::from_fn(n, n, |i, j| eig.eigenvectors[(i, order[j])]);
    let lmax = values
        .first()
        .cloned()
        .unwrap_or(0.0)
        .max(f64::MIN_POSITIVE);
    // (J^T J + eps I)^-1 from the eigen-decomposition; eps keeps exactly flat directions finite.
    let eps = 1e-14 * lmax;
    let inv_diag: Vec<f64> = (0..n)
        .map(|k| {
            (0..n)
                .map(|j| vectors[(k, j)].powi(2) / (values[j] + eps))
                .sum()
        })
        .collect();
    let sensitivity: Vec<f64> = inv_diag.iter().map(|v| 1.0 / v.sqrt()).collect();
    let relative: Vec<f64> = sensitivity.iter().map(|s| s / lmax.sqrt()).collect();
    let std_unit: Vec<f64> = inv_diag.iter().map(|v| v.sqrt()).collect();
    let well = relative.iter().map(|&r| r >= threshold).collect();
    (values, vectors, sensitivity, relative, std_unit, well)
}
