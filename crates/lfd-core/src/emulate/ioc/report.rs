//! What an IOC fit reports: its iterations, each start's [`Termination`], and how well the demos
//! determine each component of theta ([`Identifiability`]).
//!
//! At the solution, with `J` the Jacobian of all residuals in theta and `J^T J = V diag(mu) V^T`
//! (eigenvalues descending):
//!
//! ```text
//! s_k             = 1 / sqrt((J^T J)^-1_kk)          profile sensitivity (metres of path per unit
//!                                                    of log-parameter, the others re-adjusting)
//! relative_k      = s_k / sqrt(mu_max)               flagged when < identifiability_threshold
//! std_error_k     = rms_residual sqrt((J^T J)^-1_kk)
//! prior_share_k   = lambda / (lambda + s_k^2)        prior-dominated when > 0.5
//! ```
//!
//! `(J^T J)^-1` is taken from the eigen-decomposition with `mu_j + 1e-14 mu_max` in place of
//! `mu_j`, so that exactly flat directions stay finite.

use super::loss::{Evaluation, Prior};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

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

    /// Whether the line search stopped the run (so that a restart from the best point with a
    /// shorter first step may help).
    pub fn is_line_search_failure(self) -> bool {
        matches!(
            self,
            Termination::TrialPointFailed | Termination::LineSearchFailed
        )
    }

    /// The status's name (as serialised): `"converged"`, `"max_iterations"`, `"callback"`,
    /// `"zero_gradient"`, `"line_search_failed"`, `"trial_point_failed"`.
    pub fn name(self) -> &'static str {
        match self {
            Termination::Converged => "converged",
            Termination::MaxIterations => "max_iterations",
            Termination::Callback => "callback",
            Termination::ZeroGradient => "zero_gradient",
            Termination::LineSearchFailed => "line_search_failed",
            Termination::TrialPointFailed => "trial_point_failed",
        }
    }

    /// The human-readable reason of a start that ended this way after `restarts` restarts;
    /// `detail` qualifies it (the error of the failed trial point, the line search's reason).
    pub fn describe(self, detail: Option<&str>, restarts: usize) -> String {
        let text = match (self, detail) {
            (Termination::Converged, None) => "converged".to_string(),
            (Termination::Converged, Some(d)) => format!("converged ({d})"),
            (Termination::MaxIterations, _) => "maximum iterations reached".to_string(),
            (Termination::Callback, _) => "stopped by the callback".to_string(),
            (Termination::ZeroGradient, _) => "zero gradient at the start".to_string(),
            (Termination::LineSearchFailed, None) => "stopped".to_string(),
            (Termination::LineSearchFailed, Some(d)) => d.to_string(),
            (Termination::TrialPointFailed, d) => format!(
                "a trial point of the line search could not be evaluated ({})",
                d.unwrap_or("unknown error")
            ),
        };
        if self.is_line_search_failure() && restarts > 0 {
            format!(
                "{text}; stopped at the best point after {restarts} restart(s) with shorter steps"
            )
        } else {
            text
        }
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
    /// Why it stopped ([`Termination::describe`] of `status`).
    pub termination: String,
    /// Why it stopped, as a status.
    pub status: Termination,
    /// Restarts of L-BFGS from the best point after a failed line search.
    pub restarts: usize,
    /// Seconds.
    pub wall_time: f64,
}

/// How well the data determine each component: the eigen-decomposition of `J^T J` and the
/// profile sensitivities (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Identifiability {
    /// Eigenvalues of `J^T J`, descending (negative rounding clipped to 0).
    pub eigenvalues: Vec<f64>,
    /// Matching unit eigenvectors (columns).
    pub eigenvectors: DMatrix<f64>,
    /// Profile sensitivity `s_k = 1 / sqrt((J^T J)^-1_kk)`.
    pub sensitivity: Vec<f64>,
    /// `s_k / sqrt(mu_max)`.
    pub relative_sensitivity: Vec<f64>,
    /// `sqrt((J^T J)^-1_kk)`: the standard error per unit rms residual.
    pub unit_std_error: Vec<f64>,
    /// `relative_sensitivity >= threshold`.
    pub well_determined: Vec<bool>,
}

impl Identifiability {
    /// The decomposition of the Gauss-Newton matrix `jtj`, flagging components whose relative
    /// sensitivity is below `threshold`.
    pub fn of(jtj: &DMatrix<f64>, threshold: f64) -> Self {
        let n = jtj.nrows();
        let eig = jtj.clone().symmetric_eigen();
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let values: Vec<f64> = order.iter().map(|&k| eig.eigenvalues[k].max(0.0)).collect();
        let vectors = DMatrix::from_fn(n, n, |i, j| eig.eigenvectors[(i, order[j])]);
        let lmax = values
            .first()
            .cloned()
            .unwrap_or(0.0)
            .max(f64::MIN_POSITIVE);
        // (J^T J + eps I)^-1 from the eigen-decomposition; eps keeps exactly flat directions
        // finite.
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
        let unit_std_error: Vec<f64> = inv_diag.iter().map(|v| v.sqrt()).collect();
        let well_determined = relative.iter().map(|&r| r >= threshold).collect();
        Identifiability {
            eigenvalues: values,
            eigenvectors: vectors,
            sensitivity,
            relative_sensitivity: relative,
            unit_std_error,
            well_determined,
        }
    }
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

/// What the driver hands over to build the report.
pub(super) struct Outcome {
    pub(super) components: Vec<String>,
    pub(super) iterations: Vec<Iteration>,
    pub(super) starts: Vec<StartReport>,
    pub(super) best_start: usize,
    pub(super) n_forward: usize,
    pub(super) prior_weight: f64,
    pub(super) identifiability_threshold: f64,
    pub(super) wall_time: f64,
}

impl IocReport {
    /// The report of a fit whose winning start is `out.best_start`, with `ev` the data term's
    /// evaluation at its theta.
    pub(super) fn assemble(out: Outcome, ev: &Evaluation, prior: &Prior) -> Self {
        let id = Identifiability::of(&ev.jtj, out.identifiability_threshold);
        let best = &out.starts[out.best_start];
        let theta = best.theta.clone();
        let prior_share: Vec<f64> = id
            .sensitivity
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
        prior.add_gradient(&theta, &mut grad);
        let rms = ev.rms_residual();
        IocReport {
            components: out.components,
            iterations: out.iterations,
            best_start: out.best_start,
            loss: ev.loss,
            grad_norm: grad.iter().map(|v| v * v).sum::<f64>().sqrt(),
            n_forward: out.n_forward,
            termination: best.termination.clone(),
            status: best.status,
            prior_weight: out.prior_weight,
            prior_lambda: prior.lambda,
            prior_loss: prior.value(&theta),
            prior_center: prior.center.clone(),
            prior_dominated: prior_share.iter().map(|&r| r > 0.5).collect(),
            prior_share,
            theta,
            wall_time: out.wall_time,
            rms_residual: rms,
            gn_eigenvalues: id.eigenvalues,
            gn_eigenvectors: id.eigenvectors,
            sensitivity: id.sensitivity,
            relative_sensitivity: id.relative_sensitivity,
            std_error: id.unit_std_error.iter().map(|v| v * rms).collect(),
            well_determined: id.well_determined,
            starts: out.starts,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identifiability_of_a_diagonal_matrix() {
        // J^T J = diag(4, 1e-6): s_k = sqrt(mu_k); the second is flagged at 1e-2.
        let m = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![4.0, 1e-6]));
        let id = Identifiability::of(&m, 1e-2);
        assert_eq!(id.eigenvalues, vec![4.0, 1e-6]);
        assert!((id.sensitivity[0] - 2.0).abs() < 1e-12);
        // eps = 1e-14 mu_max shifts the small one by 4e-14, a relative 2e-8.
        assert!((id.sensitivity[1] / 1e-3 - 1.0).abs() < 1e-7);
        assert!((id.relative_sensitivity[1] / 5e-4 - 1.0).abs() < 1e-7);
        assert!((id.unit_std_error[0] - 0.5).abs() < 1e-12);
        assert_eq!(id.well_determined, vec![true, false]);
    }

    #[test]
    fn termination_texts() {
        assert_eq!(Termination::Converged.describe(None, 0), "converged");
        assert_eq!(
            Termination::Callback.describe(None, 2),
            "stopped by the callback"
        );
        let t = Termination::TrialPointFailed.describe(Some("boom"), 1);
        assert!(t.starts_with("a trial point") && t.contains("boom") && t.contains("1 restart"));
        for t in [
            Termination::Converged,
            Termination::MaxIterations,
            Termination::Callback,
            Termination::ZeroGradient,
            Termination::LineSearchFailed,
            Termination::TrialPointFailed,
        ] {
            let json = serde_json::to_string(&t).unwrap();
            assert_eq!(json, format!("\"{}\"", t.name()));
        }
    }
}
