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
//!
//! Model files keep the report ([`IocReport::from_stored`]). Those written before the prior and
//! the termination status (still format version 1) lack `status`, `restarts` and the `prior_*`
//! fields; they read as a fit without a prior (`prior_weight = prior_lambda = prior_loss = 0`,
//! `prior_share = 0`, not prior-dominated, `prior_center` the winning start's `init`), no
//! restarts, and the status the termination text names ([`Termination::of_description`]).
//! A non-finite value is written as `null` (JSON has no NaN or infinity) and reads back as NaN.

use super::loss::{Evaluation, Prior};
use nalgebra::DMatrix;
use serde::{Deserialize, Deserializer, Serialize};
use serde_json::{json, Value};

/// A float written as `null` (non-finite) reads back as NaN.
fn nan_if_null<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// [`nan_if_null`] for each entry.
fn nans_if_null<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    let v = Vec::<Option<f64>>::deserialize(d)?;
    Ok(v.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect())
}

/// One L-BFGS iteration of one start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Iteration {
    /// Start index.
    pub start: usize,
    /// Iteration within the start (1-based).
    pub iteration: usize,
    /// Loss `L(theta)` (unscaled).
    #[serde(deserialize_with = "nan_if_null")]
    pub loss: f64,
    /// Euclidean norm of `dL/dtheta` (unscaled).
    #[serde(deserialize_with = "nan_if_null")]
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
    pub(crate) fn is_line_search_failure(self) -> bool {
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

    /// The status a termination text of a report written before the status existed names:
    /// the texts of [`Termination::describe`] and the older ones (`"line search stopped: a
    /// trial point failed (...)"`); any other text was a line search that stopped.
    pub(crate) fn of_description(text: &str) -> Self {
        if text.starts_with("converged") {
            Termination::Converged
        } else if text == "maximum iterations reached" {
            Termination::MaxIterations
        } else if text == "stopped by the callback" {
            Termination::Callback
        } else if text == "zero gradient at the start" {
            Termination::ZeroGradient
        } else if text.starts_with("a trial point")
            || text.starts_with("line search stopped: a trial point failed")
        {
            Termination::TrialPointFailed
        } else {
            Termination::LineSearchFailed
        }
    }

    /// The human-readable reason of a start that ended this way after `restarts` restarts;
    /// `detail` qualifies it (the error of the failed trial point, the line search's reason).
    pub(crate) fn describe(self, detail: Option<&str>, restarts: usize) -> String {
        let text = match (self, detail) {
            (Termination::Converged, None) => "converged".to_string(),
            (Termination::Converged, Some(d)) => format!("converged ({d})"),
            (Termination::MaxIterations, _) => "maximum iterations reached".to_string(),
            (Termination::Callback, _) => "stopped by the callback".to_string(),
            (Termination::ZeroGradient, _) => "zero gradient at the start".to_string(),
            (Termination::LineSearchFailed, None) => "stopped: no step along the search direction \
                lowers the loss (more starts or more demos may help)"
                .to_string(),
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
    #[serde(deserialize_with = "nan_if_null")]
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
    pub(crate) fn of(jtj: &DMatrix<f64>, threshold: f64) -> Self {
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
    #[serde(deserialize_with = "nan_if_null")]
    pub loss: f64,
    /// Norm of the gradient there.
    #[serde(deserialize_with = "nan_if_null")]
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
    #[serde(deserialize_with = "nans_if_null")]
    pub prior_share: Vec<f64>,
    /// Components whose value the prior rather than the demos sets (`prior_share > 0.5`).
    pub prior_dominated: Vec<bool>,
    /// Seconds for the whole fit.
    pub wall_time: f64,
    /// Root-mean-square residual per coordinate at the solution (metres).
    #[serde(deserialize_with = "nan_if_null")]
    pub rms_residual: f64,
    /// Eigenvalues of `J^T J` at the solution, descending.
    #[serde(deserialize_with = "nans_if_null")]
    pub gn_eigenvalues: Vec<f64>,
    /// Matching unit eigenvectors (columns).
    pub gn_eigenvectors: DMatrix<f64>,
    /// Profile sensitivity `1 / sqrt((J^T J)^-1_kk)` per component.
    #[serde(deserialize_with = "nans_if_null")]
    pub sensitivity: Vec<f64>,
    /// `sensitivity / sqrt(lambda_max)`.
    #[serde(deserialize_with = "nans_if_null")]
    pub relative_sensitivity: Vec<f64>,
    /// Approximate standard error of each log-parameter, `rms_residual sqrt((J^T J)^-1_kk)`.
    #[serde(deserialize_with = "nans_if_null")]
    pub std_error: Vec<f64>,
    /// Whether each component is well determined by the data.
    pub well_determined: Vec<bool>,
}

/// Fills in, in place, the fields a report written before the prior and the termination status
/// lacks (see the module docs); a report of today's form is left as is.
fn upgrade(v: &mut Value) {
    let Some(r) = v.as_object_mut() else { return };
    let mut best_init = None;
    if let Some(Value::Array(starts)) = r.get_mut("starts") {
        for st in starts.iter_mut().filter_map(Value::as_object_mut) {
            st.entry("restarts").or_insert(json!(0));
            if !st.contains_key("status") {
                if let Some(t) = st.get("termination").and_then(Value::as_str) {
                    let status = Termination::of_description(t).name();
                    st.insert("status".into(), json!(status));
                }
            }
        }
        let best = r.get("best_start").and_then(Value::as_u64).unwrap_or(0) as usize;
        if let Some(Value::Array(starts)) = r.get("starts") {
            best_init = starts.get(best).and_then(|st| st.get("init")).cloned();
        }
    }
    if !r.contains_key("status") {
        if let Some(t) = r.get("termination").and_then(Value::as_str) {
            let status = Termination::of_description(t).name();
            r.insert("status".into(), json!(status));
        }
    }
    let n = r
        .get("components")
        .and_then(Value::as_array)
        .map_or(0, Vec::len);
    for key in ["prior_weight", "prior_lambda", "prior_loss"] {
        r.entry(key).or_insert(json!(0.0));
    }
    r.entry("prior_share").or_insert(json!(vec![0.0; n]));
    r.entry("prior_dominated").or_insert(json!(vec![false; n]));
    if !r.contains_key("prior_center") {
        let center = best_init.unwrap_or_else(|| r.get("theta").cloned().unwrap_or(json!([])));
        r.insert("prior_center".into(), center);
    }
}

impl IocReport {
    /// A report read from its stored form (a model file's `"report"`), of today's form or an
    /// older one (the module docs say how the missing fields read).
    pub(crate) fn from_stored(mut v: Value) -> Result<Self, serde_json::Error> {
        upgrade(&mut v);
        serde_json::from_value(v)
    }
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

    const ALL: [Termination; 6] = [
        Termination::Converged,
        Termination::MaxIterations,
        Termination::Callback,
        Termination::ZeroGradient,
        Termination::LineSearchFailed,
        Termination::TrialPointFailed,
    ];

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
        for t in ALL {
            let json = serde_json::to_string(&t).unwrap();
            assert_eq!(json, format!("\"{}\"", t.name()));
        }
    }

    /// A report of the form written before the prior and the status (format version 1).
    fn old_report() -> Value {
        json!({
            "components": ["Q[0]", "R_inv[\"m\"][0]"],
            "iterations": [{"start": 0, "iteration": 1, "loss": 2.0, "grad_norm": 0.5,
                            "n_forward": 3, "elapsed": 0.1, "theta": [1.0, 2.0]}],
            "starts": [
                {"init": [0.0, 0.0], "theta": [1.0, 2.0], "loss": 2.0, "iterations": 1,
                 "n_forward": 3, "termination": "maximum iterations reached", "wall_time": 0.1},
                {"init": [0.5, -0.5], "theta": [1.5, 2.5], "loss": 1.0, "iterations": 4,
                 "n_forward": 9, "termination": "line search stopped: a trial point failed (x)",
                 "wall_time": 0.2}
            ],
            "best_start": 1, "theta": [1.5, 2.5], "loss": 1.0, "grad_norm": 0.25,
            "n_forward": 12, "termination": "line search stopped: a trial point failed (x)",
            "wall_time": 0.3, "rms_residual": 0.01,
            "gn_eigenvalues": [4.0, 1.0], "gn_eigenvectors": [[1.0, 0.0, 0.0, 1.0], 2, 2],
            "sensitivity": [2.0, 1.0], "relative_sensitivity": [1.0, 0.5],
            "std_error": [0.005, null], "well_determined": [true, true]
        })
    }

    #[test]
    fn a_report_without_the_prior_and_the_status_reads_as_a_fit_without_a_prior() {
        let v = old_report();
        assert!(serde_json::from_value::<IocReport>(v.clone()).is_err());
        let r = IocReport::from_stored(v).unwrap();
        assert_eq!(r.status, Termination::TrialPointFailed);
        assert_eq!(r.starts[0].status, Termination::MaxIterations);
        assert_eq!(r.starts[1].status, Termination::TrialPointFailed);
        assert!(r.starts.iter().all(|s| s.restarts == 0));
        assert_eq!(
            (r.prior_weight, r.prior_lambda, r.prior_loss),
            (0.0, 0.0, 0.0)
        );
        assert_eq!(r.prior_center, vec![0.5, -0.5]); // the winning start's init
        assert_eq!(r.prior_share, vec![0.0, 0.0]);
        assert_eq!(r.prior_dominated, vec![false, false]);
        assert_eq!(r.std_error[0], 0.005);
        assert!(r.std_error[1].is_nan()); // written as null
        assert_eq!(r.gn_eigenvectors, DMatrix::<f64>::identity(2, 2));
        // Written back in today's form, it reads again unchanged (NaN aside).
        let again = IocReport::from_stored(serde_json::to_value(&r).unwrap()).unwrap();
        assert_eq!(again.prior_center, r.prior_center);
        assert_eq!(again.status, r.status);
        assert_eq!(again.std_error[0], r.std_error[0]);
    }

    #[test]
    fn a_report_of_todays_form_is_read_as_written() {
        let mut v = old_report();
        let r0 = IocReport::from_stored(v.clone()).unwrap();
        let o = v.as_object_mut().unwrap();
        o.insert("status".into(), json!("callback"));
        o.insert("prior_weight".into(), json!(1e-6));
        o.insert("prior_lambda".into(), json!(2e-8));
        o.insert("prior_loss".into(), json!(3e-9));
        o.insert("prior_center".into(), json!([7.0, 8.0]));
        o.insert("prior_share".into(), json!([0.9, 0.1]));
        o.insert("prior_dominated".into(), json!([true, false]));
        let r = IocReport::from_stored(v).unwrap();
        assert_eq!(r.status, Termination::Callback);
        assert_eq!(
            (r.prior_weight, r.prior_lambda, r.prior_loss),
            (1e-6, 2e-8, 3e-9)
        );
        assert_eq!(r.prior_center, vec![7.0, 8.0]);
        assert_eq!(r.prior_share, vec![0.9, 0.1]);
        assert_eq!(r.prior_dominated, vec![true, false]);
        assert_eq!(r.starts, r0.starts);
    }

    #[test]
    fn termination_of_description_inverts_describe() {
        for t in ALL {
            for (detail, restarts) in [(None, 0), (Some("why"), 2)] {
                let text = t.describe(detail, restarts);
                if t == Termination::LineSearchFailed && detail.is_some() {
                    continue; // the line search's own reason: any text
                }
                assert_eq!(Termination::of_description(&text), t, "{text}");
            }
        }
        assert_eq!(
            Termination::of_description("line search failed: no descent"),
            Termination::LineSearchFailed
        );
    }

    #[test]
    fn a_failed_line_search_reads_in_lfds_words() {
        // what failed and what to try, no solver internals (argmin's line-search names)
        let text = Termination::LineSearchFailed.describe(None, 1);
        assert!(text.starts_with("stopped: no step along the search direction lowers the loss"));
        assert!(
            text.contains("more starts or more demos may help"),
            "{text}"
        );
        assert!(!text.contains("MoreThuente") && !text.contains("Condition violated"));
    }
}
