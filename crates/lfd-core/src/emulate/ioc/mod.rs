//! `ioc`: inverse optimal control, the paper's eq. (6): learn the reward from demonstrations.
//!
//! ```text
//! L(theta) = sum_d sum_i || xbar_{theta, E_d}(i) - x_d(i) ||^2
//! ```
//!
//! `xbar` is the closed-loop MPC path ([`crate::mpc`]) in demo `d`'s environment around the
//! nominal path, `theta = log([diag Q, diag Rinv_c ...])` (classes in the order given).
//!
//! - **Loss and gradient** ([`loss`]). The forward solves of all demos run in parallel (rayon);
//!   per-demo results are collected in order and summed serially, so serial and parallel
//!   evaluations agree bit for bit. The exact gradient comes from
//!   [`crate::mpc::Planner::run_with_sensitivity`]: implicit differentiation of each step's
//!   optimality conditions (active bounds held fixed), carried forward through the offset
//!   dynamics, so `d_t` depends on theta through all earlier steps;
//!   `dL/dtheta = sum 2 (xbar - x_d)^T dxbar/dtheta`. Central differences
//!   ([`GradientMode::FiniteDifference`]) are the alternative and the check.
//! - **Prior** ([`loss`]). The objective minimised is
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
//! - **Optimiser** ([`driver`]; its argmin objective and observer in `objective.rs`). argmin's
//!   L-BFGS (More-Thuente line search) over
//!   log-parameters, from several seeded starts; the best final objective wins. The loss has
//!   flat regions (a Gaussian that no longer reaches the path has zero gradient), so the first
//!   step is kept modest: each start scales the loss so that the first (steepest-descent) step
//!   has length `first_step` (0.3 by default) in log space. A trial point that cannot be
//!   evaluated (a forward solve or its sensitivity fails, or `|theta_k| > 300`) and a line
//!   search without descent are failed steps: L-BFGS restarts from the best point with fresh
//!   memory and a first step ten times shorter (at most 3 times, while that improves `F`); the
//!   start's [`Termination`] says how it ended.
//! - **Initialisation** ([`driver`]). Unless `init` is given, each class starts from the
//!   clearance its demos show: `c_c` is the smallest distance between a class-`c` obstacle and
//!   its demo. With `r c^2 = ln(r / q)` (an obstacle on a straight path, isotropic
//!   `Rinv = r I`, `Q = q I`) and a fixed `kappa = r c^2 = 3`: `r_c = 3 / c_c^2` and
//!   `q = geomean_c(r_c) e^-3`. Starts after the first add seeded normal perturbations
//!   (standard deviation `start_spread = 0.5`) in log space.
//! - **Report** ([`report`]). Per-iteration loss, gradient norm, forward solves and time; per
//!   start the [`Termination`]; the eigen-decomposition of the Gauss-Newton matrix `J^T J`
//!   (`J` the Jacobian of all residuals in theta) at the solution, and for each component its
//!   profile sensitivity `s_k = 1 / sqrt((J^T J)^-1_kk)` (metres of path per unit of
//!   log-parameter once the other components re-adjust), as an [`Identifiability`]. A component
//!   is flagged poorly determined when `s_k < identifiability_threshold * sqrt(lambda_max)`
//!   (default `1e-2`).
//!
//! Settings are [`IocParams`] ([`params`]), checked once by their setters.

pub(crate) mod driver;
pub(crate) mod loss;
mod objective;
pub(crate) mod params;
pub(crate) mod report;

pub use crate::data::Demo;
pub use driver::{fit, initial_theta, Progress};
pub use loss::{evaluate, Evaluation};
pub use params::{reward_theta, GradientMode, IocParams};
pub use report::{Identifiability, IocReport, Iteration, StartReport, Termination};
