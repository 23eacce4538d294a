//! The IOC optimisation: L-BFGS over log-parameters from seeded starts, with recovery from failed
//! line searches, and the best start chosen.
//!
//! ```text
//! theta_0   = init, or the clearance-based start:  r_c = kappa / c_c^2,
//!             q = geomean_c(r_c) e^-kappa,  kappa = 3   (from r c^2 = ln(r / q))
//! theta_s   = theta_0 + start_spread * N(0, I)          s = 1 .. n_starts - 1 (seeded)
//! F_s       = (first_step / |grad F(theta_s)|) F        so the first step has length first_step
//! stop      |grad F| < gtol |grad F(theta_s)|,  max_iter iterations, or the callback
//! best      argmin_s F(theta_s*)
//! ```
//!
//! `c_c` is the smallest distance between a class-`c` obstacle and its demo (floored at
//! `5e-3 l`). Without any class (demos without obstacles) `q = 1 / l^2`: no demo determines `Q`
//! then, the gradient is zero at the start and the fit ends there ([`Termination::ZeroGradient`]). A trial point that cannot be evaluated (a forward solve or its sensitivity fails,
//! or `|theta_k| > 300`) and a line search without descent are failed steps: L-BFGS restarts
//! from the best point with fresh memory and a first step ten times shorter, at most
//! [`MAX_RESTARTS`] times and while that improves `F`. Each start ends with a [`Termination`].
//!
//! The argmin objective and observer of a run are in `objective.rs`. The steps, in the order
//! [`fit`] runs them: [`start_points`], `run_start` per start (its
//! `lbfgs_run`s, with the `recover` step between restarts), `select_best`, then the report.

use super::loss::{evaluate_data, Data, Prior};
use super::objective::{FitState, LossFn, Observer, StopReason};
use super::params::IocParams;
use super::report::{IocReport, Iteration, Outcome, StartReport, Termination};
use crate::data::Demo;
use crate::error::{LfdError, Result};
use crate::numeric::build_pool;
use crate::numeric::SplitMix64;
use crate::reward::Reward;
use nalgebra::{DMatrix, DVector};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Instant;

/// Restarts of L-BFGS from the best point, with a first step ten times shorter each, after a
/// line search that failed.
pub(crate) const MAX_RESTARTS: usize = 3;
/// A trial point with a log-parameter beyond this (a weight beyond `e^300`) counts as failed.
pub(super) const LOG_LIMIT: f64 = 300.0;
/// `kappa = r c^2` of the clearance-based start.
const KAPPA: f64 = 3.0;

/// Progress callback: called after every L-BFGS iteration on the fitting thread. Return
/// `Ok(true)` to stop the fit (it then returns the best point so far, with
/// [`Termination::Callback`]), or an error (e.g. [`LfdError::Interrupted`]) to abort it.
pub type Progress = Box<dyn FnMut(&Iteration) -> Result<bool> + Send>;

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
    let init = initial_point(&data, params)?;
    let extent = data.extent();
    let prior = Prior {
        center: init.clone(),
        lambda: params.prior_weight * extent * extent,
    };
    let pool = build_pool(params.n_threads)?;
    let state = Arc::new(FitState::new(&init, progress));
    let ctx = Context {
        data: &data,
        params,
        prior: &prior,
        pool: pool.as_ref(),
        state: &state,
    };
    let mut starts = Vec::with_capacity(params.n_starts);
    for (s, theta0) in start_points(&init, params).into_iter().enumerate() {
        let report = run_start(&ctx, s, theta0)?;
        let stopped = report.status == Termination::Callback;
        starts.push(report);
        if stopped {
            break;
        }
    }
    let best_start = select_best(&starts);
    // Gauss-Newton matrix of the data term at the solution (exact sensitivities unless FD was
    // asked for).
    let theta = &starts[best_start].theta;
    let (ev, nf) = evaluate_data(&data, theta, params, pool.as_ref())?;
    state.n_forward.fetch_add(nf, Ordering::SeqCst);
    let reward = data.reward(theta)?;
    let outcome = Outcome {
        components: data.components(),
        iterations: state.records.lock().map(|r| r.clone()).unwrap_or_default(),
        starts,
        best_start,
        n_forward: state.n_forward.load(Ordering::SeqCst),
        prior_weight: params.prior_weight,
        identifiability_threshold: params.identifiability_threshold,
        wall_time: state.t0.elapsed().as_secs_f64(),
    };
    Ok((reward, IocReport::assemble(outcome, &ev, &prior)))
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

/// `init` (checked against `p (1 + K)`) or the clearance-based start.
fn initial_point(data: &Data<'_>, params: &IocParams) -> Result<Vec<f64>> {
    let nt = data.n_theta();
    match &params.init {
        Some(v) if v.len() != nt => Err(LfdError::shape(
            "init",
            format!("({nt},) = p * (1 + number of classes)"),
            format!("({},)", v.len()),
        )),
        Some(v) => Ok(v.clone()),
        None => Ok(clearance_init(data)),
    }
}

fn clearance_init(data: &Data<'_>) -> Vec<f64> {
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
    let extent = data.extent().max(1e-9);
    let r: Vec<f64> = clearance
        .iter()
        .map(|&c| KAPPA / c.max(5e-3 * extent).powi(2))
        .collect();
    // Without any class, `Q` is not identifiable (the plans are the nominal whatever it is): one
    // over the squared extent, a unit penalty at one extent from the nominal.
    let log_q = if r.is_empty() {
        -2.0 * extent.ln()
    } else {
        r.iter().map(|v| v.ln()).sum::<f64>() / r.len() as f64 - KAPPA
    };
    let mut theta = vec![log_q; p];
    for rc in r {
        theta.resize(theta.len() + p, rc.ln());
    }
    theta
}

/// The starts: `init`, then `n_starts - 1` seeded normal perturbations of it in log space.
pub(crate) fn start_points(init: &[f64], params: &IocParams) -> Vec<Vec<f64>> {
    let mut rng = SplitMix64::new(params.seed);
    (0..params.n_starts)
        .map(|s| {
            if s == 0 {
                init.to_vec()
            } else {
                init.iter()
                    .map(|v| v + params.start_spread * rng.next_normal())
                    .collect()
            }
        })
        .collect()
}

/// The start with the lowest objective (the first of equals).
fn select_best(starts: &[StartReport]) -> usize {
    starts
        .iter()
        .enumerate()
        .fold((0, f64::INFINITY), |a, (i, s)| {
            if s.loss < a.1 {
                (i, s.loss)
            } else {
                a
            }
        })
        .0
}

/// What every step of one fit shares.
struct Context<'a> {
    data: &'a Data<'a>,
    params: &'a IocParams,
    prior: &'a Prior,
    pool: Option<&'a rayon::ThreadPool>,
    state: &'a Arc<FitState>,
}

impl Context<'_> {
    /// The objective scaled by `scale`, as argmin sees it.
    fn problem(&self, scale: f64) -> LossFn<'_> {
        LossFn {
            data: self.data,
            params: self.params,
            prior: self.prior,
            pool: self.pool,
            state: self.state.clone(),
            scale,
        }
    }

    /// `|grad F(theta)|`. An error here is about the data, not about a trial point: it
    /// propagates.
    fn gradient_norm(&self, theta: &[f64]) -> Result<f64> {
        let (_, g) = self
            .problem(1.0)
            .eval(&DVector::from_column_slice(theta))
            .map_err(|_| self.state.take_error())?;
        Ok(g.iter().map(|v| v * v).sum::<f64>().sqrt())
    }
}

/// How a run of one start ended.
struct StartRun {
    iterations: usize,
    status: Termination,
    /// What qualifies `status` (see [`Termination::describe`]).
    detail: Option<String>,
    restarts: usize,
}

/// One start from `theta0`: its run with restarts, reported.
fn run_start(ctx: &Context<'_>, s: usize, theta0: Vec<f64>) -> Result<StartReport> {
    let t_start = Instant::now();
    let nf_before = ctx.state.n_forward.load(Ordering::SeqCst);
    ctx.state.begin_start(s, &theta0);
    let run = run_with_restarts(ctx, &theta0)?;
    let (loss, theta) = ctx.state.best_or(&theta0);
    Ok(StartReport {
        init: theta0,
        theta,
        loss,
        iterations: run.iterations,
        n_forward: ctx.state.n_forward.load(Ordering::SeqCst) - nf_before,
        termination: run.status.describe(run.detail.as_deref(), run.restarts),
        status: run.status,
        restarts: run.restarts,
        wall_time: t_start.elapsed().as_secs_f64(),
    })
}

/// L-BFGS from `theta0`; after a failed line search (a trial point that could not be
/// evaluated, or no descent along the search direction), `recover` and run again, at most
/// [`MAX_RESTARTS`] times and only while the runs improve the objective.
fn run_with_restarts(ctx: &Context<'_>, theta0: &[f64]) -> Result<StartRun> {
    let g0norm = ctx.gradient_norm(theta0)?;
    if !(g0norm > 0.0 && g0norm.is_finite()) {
        return Ok(StartRun {
            iterations: 0,
            status: Termination::ZeroGradient,
            detail: None,
            restarts: 0,
        });
    }
    let mut x = theta0.to_vec();
    let mut gnorm = g0norm;
    let mut first_step = ctx.params.first_step;
    let mut iterations = 0usize;
    let mut restarts = 0usize;
    loop {
        let before = ctx.state.best_loss();
        let (total, status, detail) = lbfgs_run(ctx, &x, first_step / gnorm, g0norm, iterations)?;
        iterations = total;
        let (best_loss, best_theta) = ctx.state.best_or(&x);
        let improved = best_loss < before;
        if !status.is_line_search_failure()
            || restarts >= MAX_RESTARTS
            || iterations >= ctx.params.max_iter
            || !improved
        {
            return Ok(StartRun {
                iterations,
                status,
                detail,
                restarts,
            });
        }
        restarts += 1;
        first_step *= 0.1;
        match recover(ctx, best_theta)? {
            Some((theta, g)) => {
                x = theta;
                gnorm = g;
            }
            None => {
                return Ok(StartRun {
                    iterations,
                    status: Termination::Converged,
                    detail: Some("zero gradient".into()),
                    restarts,
                })
            }
        }
    }
}

/// Line-search recovery: step back to the best point and take its gradient norm afresh (the
/// caller shrinks the first step). `None` if the gradient vanishes there (converged).
fn recover(ctx: &Context<'_>, best_theta: Vec<f64>) -> Result<Option<(Vec<f64>, f64)>> {
    let gnorm = ctx.gradient_norm(&best_theta)?;
    if gnorm > 0.0 && gnorm.is_finite() {
        Ok(Some((best_theta, gnorm)))
    } else {
        Ok(None)
    }
}

/// One L-BFGS run from `x` with the objective scaled by `scale`, after `done` iterations of
/// this start. Returns the start's iterations so far and how the run ended.
fn lbfgs_run(
    ctx: &Context<'_>,
    x: &[f64],
    scale: f64,
    g0norm: f64,
    done: usize,
) -> Result<(usize, Termination, Option<String>)> {
    use argmin::core::observers::ObserverMode;
    use argmin::core::{Executor, State as _, TerminationReason};
    use argmin::solver::linesearch::MoreThuenteLineSearch;
    use argmin::solver::quasinewton::LBFGS;

    let state = ctx.state;
    let budget = ctx.params.max_iter - done;
    let linesearch = MoreThuenteLineSearch::new()
        .with_bounds(f64::EPSILON.sqrt(), 20.0)
        .map_err(|_| LfdError::invalid("first_step", "gives no valid line-search step bounds"))?;
    // The tolerance stays relative to the start's gradient across restarts.
    let solver = LBFGS::new(linesearch, 7)
        .with_tolerance_grad(ctx.params.gtol * g0norm * scale)
        .map_err(|_| LfdError::invalid("gtol", "must be finite and >= 0"))?;
    let observer = Observer {
        state: state.clone(),
        scale,
    };
    state.iter_offset.store(done, Ordering::SeqCst);
    let res = Executor::new(ctx.problem(scale), solver)
        .configure(|st| {
            st.param(DVector::from_column_slice(x))
                .max_iters(budget as u64)
        })
        .add_observer(observer, ObserverMode::Always)
        .run();
    match res {
        Ok(r) => {
            let total = done + r.state().get_iter() as usize;
            let (status, detail) = match (state.take_stop(), r.state().get_termination_reason()) {
                (Some(StopReason::Error(e)), _) => {
                    (Termination::TrialPointFailed, Some(e.to_string()))
                }
                (Some(StopReason::Callback), _) => (Termination::Callback, None),
                (None, Some(TerminationReason::SolverConverged)) => (Termination::Converged, None),
                (None, Some(TerminationReason::MaxItersReached)) => {
                    (Termination::MaxIterations, None)
                }
                (None, Some(t)) => (Termination::LineSearchFailed, Some(solver_reason(t.text()))),
                (None, None) => (Termination::LineSearchFailed, None),
            };
            Ok((total, status, detail))
        }
        Err(e) => {
            // The run aborted (the observer or a cost evaluation returned an error): count the
            // iterations this start recorded.
            let this = state.start.load(Ordering::SeqCst);
            let total = state
                .records
                .lock()
                .map(|r| r.iter().filter(|i| i.start == this).count())
                .unwrap_or(done);
            match state.take_stop() {
                Some(StopReason::Callback) => Ok((total, Termination::Callback, None)),
                Some(StopReason::Error(e)) => Err(e),
                None => Ok((
                    total,
                    Termination::LineSearchFailed,
                    Some(solver_reason(&e.to_string())),
                )),
            }
        }
    }
}

/// lfd's wording of why argmin's L-BFGS or its More-Thuente line search stopped (`raw`, argmin's
/// own text, names solver internals): what failed and what to try.
fn solver_reason(raw: &str) -> String {
    let what = if raw.contains("descent direction") {
        "the line search stopped: L-BFGS's direction no longer decreased the loss (its curvature \
         memory no longer fits the loss, usually near a minimum where the loss is flat to rounding)"
    } else {
        "the line search stopped: no step along L-BFGS's direction decreased the loss"
    };
    format!(
        "{what}; the fit keeps the best point found. If it is poor, try more starts (n_starts), \
         another init or seed, or a larger gtol"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmins_line_search_errors_read_in_lfds_words() {
        // the texts argmin 0.11 gives: the error of the line search and L-BFGS's exit reason
        let err = argmin::core::Error::from(argmin::core::ArgminError::ConditionViolated {
            text: "`MoreThuenteLineSearch`: Search direction must be a descent direction.".into(),
        });
        let exit = argmin::core::TerminationReason::SolverExit(format!(
            "Line search terminated with: '{err}'"
        ));
        for raw in [err.to_string(), exit.text().to_string()] {
            assert!(raw.contains("MoreThuenteLineSearch"), "{raw}");
            let text = solver_reason(&raw);
            assert!(!text.contains("MoreThuente") && !text.contains("Condition violated"));
            assert!(
                text.starts_with("the line search stopped: L-BFGS's direction"),
                "{text}"
            );
            assert!(text.contains("n_starts"), "{text}");
            // still read back as a line search that stopped
            assert_eq!(
                Termination::of_description(
                    &Termination::LineSearchFailed.describe(Some(&text), 0)
                ),
                Termination::LineSearchFailed
            );
        }
        let other = solver_reason("Line search terminated with: 'something else'");
        assert!(
            other.starts_with("the line search stopped: no step") && !other.contains("something")
        );
    }
}
