//! `mpc`: the receding-horizon planner of the emulate tier, the paper's eq. (7).
//!
//! The actor advances along the nominal path `xN` one sample per step and deviates only in the
//! normal space: `x_t = xN_t + N_t d_t` ([`crate::frame`]). The offsets follow a stable linear
//! system `d_{t+1} = A d_t + B u_t` (default: the first-order lag `A = a I`, `B = (1 - a) I`,
//! `a = 0.5`), commands are boxed (`|u_i| <= u_max`) and, with the lag, offsets too
//! (`d_min <= d <= d_max`, enforced exactly by boxing the commands in
//! `[max(-u_max, d_min), min(u_max, d_max)]`).
//!
//! At each step `t = 0 .. T-2`, with horizon `H = min(Tp, T - 1 - t)`, the planner minimises
//! `J(U) = sum_{k=1..H} (-R(x_{t+k}) + w_{t+k} |d_{t+k}|^2)` over `U = (u_t .. u_{t+H-1})` in the
//! box, applies `u_t` and repeats; step 0 starts from `U = 0`, later steps from the previous
//! solution shifted by one. The terminal weights `w_s` ([`problem`]) are zero but over the last
//! fifth of the path, where they rise to `1e6 / l^2` (`l` the path's extent) at the last sample:
//! every plan ends at the nominal's end (the goal) within about `1e-5 l`, around obstacles near
//! the goal and inside their response too.
//!
//! ## Files
//! - [`params`]: [`MpcParams`], validated once (the serde mirror of model files included).
//! - [`problem`]: one step's problem: the stage costs `c_s(d) = -R(xN_s + N_s d) + w_s |d|^2` of
//!   the reward's normal-coordinate form ([`crate::reward::NormalForm`]) and the terminal
//!   weights, the command box (walls),
//!   the horizon cut to the samples left, and the exact gradient and Hessian in `U` by backward
//!   recursions in `O(H m^2)` and `O(H^2 m^3)`.
//! - [`solvers`]: projected Newton, its negative-curvature escape, L-BFGS.
//! - [`sensitivity`]: `dx_t/dtheta` by implicit differentiation (the IOC's exact gradient).
//! - this file: the receding-horizon loop, [`Plan`], [`plan`], [`plan_batch`], [`plan_work`].
//!
//! ## How a step is solved
//! The default solver ([`StepSolver::ProjectedNewton`]) is a projected Newton method for box
//! constraints (Bertsekas 1982): Newton steps on the free variables (the Hessian shifted until its
//! Cholesky factor exists), scaled gradient steps on the variables held at a bound, an Armijo
//! search along the projection arc. It stops when the infinity norm of the projected gradient
//! `U - clip(U - grad J)` is below `tol`; at that point, if the reduced Hessian has a negative
//! eigenvalue (a saddle, e.g. an obstacle exactly on a straight path where the gradient is zero
//! by symmetry) it takes a step along that eigenvector (sign: descent, ties broken towards
//! positive offsets) and continues. [`StepSolver::Lbfgs`] runs argmin's L-BFGS (More-Thuente line
//! search) on the unconstrained problem and then projects and refines with the projected Newton
//! method, so both return the box-constrained optimum; it is several times slower (see
//! docs/emulate.md for the measurements that chose the default).
//!
//! ## Derivatives in theta
//! [`Planner::run_with_sensitivity`] also returns `dx_t/dtheta` of the closed-loop path, by
//! implicit differentiation of each step's optimality condition on the free variables
//! (`H_FF dU_F = -(d grad_F J/dtheta + d grad_F J/dd_t dd_t/dtheta)`, bounds held fixed), carried
//! forward through `dd_{t+1}/dtheta = A dd_t/dtheta + B du_t/dtheta`.

// Index loops over small fixed-size arrays mirror the formulas in the module docs.
#![allow(clippy::needless_range_loop)]
pub(crate) mod params;
pub(crate) mod problem;
pub(crate) mod sensitivity;
pub(crate) mod solvers;

pub use params::{Dynamics, MpcParams, StepSolver, MAX_HORIZON};
pub use problem::Planner;
pub use sensitivity::PathSensitivity;

use crate::error::{LfdError, Result};
use crate::numeric::small::mv;
use crate::reward::{Obstacle, Reward};
use nalgebra::DMatrix;
use problem::Work;
use sensitivity::SensWork;
use serde::{Deserialize, Serialize};

/// The closed-loop result of a plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Positions `x_0 .. x_{T-1}` (`T x p`), `x_0 = xN_0`.
    pub path: DMatrix<f64>,
    /// Offsets `d_0 .. d_{T-1}` (`T x m`), `d_0 = 0`.
    pub offsets: DMatrix<f64>,
    /// Applied commands `u_0 .. u_{T-2}` (`(T-1) x m`).
    pub commands: DMatrix<f64>,
    /// Solver iterations of each step (`T - 1`).
    pub iterations: Vec<usize>,
    /// Whether each step met the projected-gradient tolerance (`T - 1`).
    pub converged: Vec<bool>,
    /// What a task model's reproduction warns of (a start or goal beyond the demos' coverage,
    /// a missed goal: [`crate::task::TaskModel::reproduce`]); empty from the MPC alone.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

/// Outcome of one step's solve.
#[derive(Debug, Clone, PartialEq)]
pub struct StepSolution {
    /// The commands `U` (`H m` values, command-major).
    pub commands: Vec<f64>,
    /// The cost `J(U)`.
    pub cost: f64,
    /// Infinity norm of the projected gradient at `U`.
    pub projected_gradient: f64,
    /// Iterations used.
    pub iterations: usize,
    /// Whether the projected gradient met the tolerance.
    pub converged: bool,
}

impl Planner {
    /// The closed-loop plan; `cancel` is polled once per MPC step.
    pub fn run(&self, cancel: crate::error::Cancel<'_>) -> Result<Plan> {
        Ok(self.run_inner(false, None, cancel)?.0)
    }

    /// The closed-loop plan and every step's full solution (`d_t` is `plan.offsets[t]`).
    pub fn run_detailed(&self) -> Result<(Plan, Vec<StepSolution>)> {
        let mut steps = Vec::with_capacity(self.len() - 1);
        let plan = self
            .run_inner(false, Some(&mut steps), &crate::error::never)?
            .0;
        Ok((plan, steps))
    }

    /// The closed-loop plan and `dx_t/dtheta` (theta the reward's log-parameters).
    ///
    /// # Errors
    /// [`LfdError::LinAlg`] if a step's reduced Hessian is not positive definite at the
    /// solution (the step's optimum is not strict, so its derivative is undefined).
    pub(crate) fn run_with_sensitivity(&self) -> Result<(Plan, PathSensitivity)> {
        let (plan, sens) = self.run_inner(true, None, &crate::error::never)?;
        let sens = sens.ok_or_else(|| LfdError::linalg("MPC sensitivity", "not computed"))?;
        Ok((plan, sens))
    }

    fn run_inner(
        &self,
        want_sens: bool,
        mut steps: Option<&mut Vec<StepSolution>>,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<(Plan, Option<PathSensitivity>)> {
        let m = self.cfg.m;
        let p = self.p;
        let t_len = self.len();
        let h_max = self.cfg.horizon.min(t_len - 1);
        let n_max = h_max * m;
        let mut ws = Work::new(n_max, h_max);
        let mut u = vec![0.0; n_max];
        let mut next = vec![0.0; n_max];
        let mut d = [0.0; 2];
        let mut offsets = DMatrix::zeros(t_len, m);
        let mut commands = DMatrix::zeros(t_len - 1, m);
        let mut iterations = Vec::with_capacity(t_len - 1);
        let mut converged = Vec::with_capacity(t_len - 1);
        let n_theta = self.reward.n_theta();
        let mut dd = vec![0.0; if want_sens { m * n_theta } else { 0 }];
        let mut sens = if want_sens {
            vec![0.0; t_len * p * n_theta]
        } else {
            Vec::new()
        };
        let mut sens_ws = if want_sens {
            Some(SensWork::new(n_max, h_max, n_theta))
        } else {
            None
        };
        let mut n_prev = 0;
        for t in 0..t_len - 1 {
            crate::error::poll(cancel)?;
            let h = self.step_horizon(t);
            let n = h * m;
            if t > 0 {
                warm_start(&mut u, &mut next, n, n_prev, m);
            }
            let (it, conv, pg) = self.solve(t, h, &d, &mut u[..n], &mut ws, cancel)?;
            iterations.push(it);
            if let Some(steps) = steps.as_deref_mut() {
                steps.push(StepSolution {
                    commands: u[..n].to_vec(),
                    cost: self.eval(t, h, &d, &u[..n], &mut ws, 0),
                    projected_gradient: pg,
                    iterations: it,
                    converged: conv,
                });
            }
            converged.push(conv);
            if let Some(sw) = sens_ws.as_mut() {
                self.step_sensitivity(t, h, &d, &u[..n], &mut ws, sw, &mut dd)?;
            }
            let mut ut = [0.0; 2];
            ut[..m].copy_from_slice(&u[..m]);
            let ad = mv(&self.cfg.a, &d, m);
            let bu = mv(&self.cfg.b, &ut, m);
            for i in 0..m {
                d[i] = ad[i] + bu[i];
                commands[(t, i)] = ut[i];
                offsets[(t + 1, i)] = d[i];
            }
            if want_sens {
                let cols = self.frame.columns(t + 1);
                for i in 0..p {
                    for k in 0..n_theta {
                        sens[((t + 1) * p + i) * n_theta + k] =
                            (0..m).map(|l| cols[l][i] * dd[l * n_theta + k]).sum();
                    }
                }
            }
            n_prev = n;
        }
        let path = DMatrix::from_fn(t_len, p, |t, i| {
            let cols = self.frame.columns(t);
            self.nominal[t][i] + (0..m).map(|l| cols[l][i] * offsets[(t, l)]).sum::<f64>()
        });
        let plan = Plan {
            path,
            offsets,
            commands,
            iterations,
            converged,
            warnings: Vec::new(),
        };
        let sens = want_sens.then_some(PathSensitivity {
            p,
            n_theta,
            data: sens,
        });
        Ok((plan, sens))
    }
}

/// The work of planning a `t_len`-sample nominal around `n_obstacles` obstacles, in units of
/// about 0.1 us: steps times the horizon's Newton system (`h^2`) times the reward's terms, times
/// the Newton iterations a step may take (`max_iter`; a few in practice) / 1000. The bindings use
/// it to decide whether a call is long enough to watch for Ctrl-C.
/// The warm start of the next step's `n` commands from the previous step's first `n_prev`
/// (`m` per step): the first command dropped, the last repeated. `next` is scratch of at least
/// `n` values.
#[inline]
pub(crate) fn warm_start(u: &mut [f64], next: &mut [f64], n: usize, n_prev: usize, m: usize) {
    for (i, v) in next.iter_mut().enumerate().take(n) {
        let src = if i + m < n_prev {
            i + m
        } else {
            n_prev - m + i % m
        };
        *v = u[src];
    }
    u[..n].copy_from_slice(&next[..n]);
}

pub fn plan_work(t_len: usize, n_obstacles: usize, params: &MpcParams) -> usize {
    let h = params.horizon().min(t_len);
    t_len
        .saturating_mul(h.saturating_mul(h))
        .saturating_mul(1 + n_obstacles)
        .saturating_mul(params.max_iter())
        / 1000
}

/// The closed-loop MPC path around `nominal` (`T x p`) in the environment `obstacles`;
/// `cancel` is polled once per MPC step.
pub fn plan(
    nominal: &DMatrix<f64>,
    obstacles: &[Obstacle],
    reward: &Reward,
    params: &MpcParams,
    cancel: crate::error::Cancel<'_>,
) -> Result<Plan> {
    Planner::new(nominal, obstacles, reward, params)?.run(cancel)
}

/// Plans for many environments in parallel (rayon; `n_threads = None`: the global pool).
/// `nominals` holds one path shared by all environments or one per environment. Results are in
/// the order of `environments`; the first failing environment (in that order) gives the error.
/// `cancel` is polled once per MPC step by every plan.
pub fn plan_batch(
    nominals: &[DMatrix<f64>],
    environments: &[Vec<Obstacle>],
    reward: &Reward,
    params: &MpcParams,
    n_threads: Option<usize>,
    cancel: crate::error::Cancel<'_>,
) -> Result<Vec<Plan>> {
    use rayon::prelude::*;
    if nominals.len() != 1 && nominals.len() != environments.len() {
        return Err(LfdError::invalid(
            "nominal",
            format!(
                "give one nominal path or one per environment ({}), got {}",
                environments.len(),
                nominals.len()
            ),
        ));
    }
    let results: Vec<Result<Plan>> = crate::numeric::with_threads(n_threads, || {
        environments
            .par_iter()
            .enumerate()
            .map(|(i, env)| {
                // Once cancelled, the plans not yet started fail at once, before their setup.
                crate::error::poll(cancel)?;
                let nom = if nominals.len() == 1 {
                    &nominals[0]
                } else {
                    &nominals[i]
                };
                plan(nom, env, reward, params, cancel).map_err(|e| match e {
                    LfdError::InvalidParameter { name, reason } if name == "obstacles" => {
                        LfdError::invalid(format!("environments[{i}]"), reason)
                    }
                    e => e,
                })
            })
            .collect()
    })?;
    results.into_iter().collect()
}

// The planner's behaviour (must-show 2-5, path derivatives), tested through its internals.
#[cfg(test)]
mod behaviour;

#[cfg(test)]
mod tests {
    use super::*;
    use problem::{TERMINAL_DECADES, TERMINAL_SPAN, TERMINAL_WEIGHT};

    fn straight(t_len: usize, length: f64) -> DMatrix<f64> {
        DMatrix::from_fn(t_len, 2, |t, k| {
            if k == 0 {
                length * t as f64 / (t_len - 1) as f64
            } else {
                0.0
            }
        })
    }

    fn marker() -> Reward {
        Reward::new(
            vec![200.0, 200.0],
            vec![("marker".into(), vec![475.8, 8576.3])],
        )
        .unwrap()
    }

    #[test]
    fn no_obstacle_gives_the_nominal_exactly() {
        let nom = straight(50, 0.2);
        let plan = plan(
            &nom,
            &[],
            &marker(),
            &MpcParams::default(),
            &crate::error::never,
        )
        .unwrap();
        assert!(plan.offsets.iter().all(|&v| v == 0.0));
        assert_eq!(plan.path, nom);
        assert!(plan.converged.iter().all(|&c| c));
    }

    /// The planner's stage cost is the public reward's value: with the lag `a = 0` and a
    /// one-sample horizon, `J(u) = c_{t+1}(u) = -R(xN_{t+1} + N_{t+1} u)`, both from the one
    /// normal-coordinate implementation (normal basis vs. the whole space); 1e-12 relative.
    #[test]
    fn stage_cost_is_the_public_reward() {
        let nom = DMatrix::from_fn(30, 2, |t, k| {
            let s = t as f64 / 29.0;
            if k == 0 {
                0.2 * s
            } else {
                0.02 * (3.0 * s).sin()
            }
        });
        let obs = [
            Obstacle::new(vec![0.08, 0.015], "marker"),
            Obstacle::new(vec![0.12, 0.0], "marker"),
        ];
        let rw = marker();
        let params = MpcParams::default()
            .with_lag(0.0)
            .unwrap()
            .with_horizon(1)
            .unwrap();
        let pl = Planner::new(&nom, &obs, &rw, &params).unwrap();
        for (t, u) in [(3, 0.004), (10, -0.01), (14, 0.002), (20, 0.0)] {
            let s = t + 1;
            let xn: Vec<f64> = (0..2).map(|i| nom[(s, i)]).collect();
            let n = pl.frame().normal(s, 0);
            let x: Vec<f64> = (0..2).map(|i| xn[i] + n[i] * u).collect();
            let r = rw.value(&x, &xn, &obs).unwrap();
            let c = pl.step_cost(t, &[0.0], &[u]).unwrap();
            assert!((c + r).abs() <= 1e-12 * r.abs(), "{c} vs {}", -r);
        }
        // in the terminal span, plus the terminal term w_s u^2 (|N u| = |u|)
        for (t, u) in [(23, 0.004), (27, -0.002), (28, 0.003)] {
            let s = t + 1;
            let xn: Vec<f64> = (0..2).map(|i| nom[(s, i)]).collect();
            let n = pl.frame().normal(s, 0);
            let x: Vec<f64> = (0..2).map(|i| xn[i] + n[i] * u).collect();
            let want = -rw.value(&x, &xn, &obs).unwrap() + pl.terminal_weight(s) * u * u;
            let c = pl.step_cost(t, &[0.0], &[u]).unwrap();
            assert!(pl.terminal_weight(s) > 0.0);
            assert!((c - want).abs() <= 1e-12 * want.abs(), "{c} vs {want}");
        }
    }

    /// The terminal weights follow their formula: `TERMINAL_WEIGHT / l^2` at the last sample
    /// (`l` the largest coordinate range), `10^-TERMINAL_DECADES` of that at the start of the
    /// span (`tau = TERMINAL_SPAN`), geometric in `tau` within it, zero before; to 1e-13 relative.
    #[test]
    fn terminal_weights_follow_their_formula() {
        // x range 0.2, y range 0.05: l = 0.2
        let t_len = 101;
        let nom = DMatrix::from_fn(t_len, 2, |t, k| {
            let s = t as f64 / (t_len - 1) as f64;
            if k == 0 {
                0.2 * s
            } else {
                0.05 * s * s
            }
        });
        let pl = Planner::new(&nom, &[], &marker(), &MpcParams::default()).unwrap();
        let w_end = TERMINAL_WEIGHT / (0.2 * 0.2);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-13 * b.abs();
        assert!(close(pl.terminal_weight(t_len - 1), w_end));
        // tau = 0.2 at s = 80: the span's first sample
        assert!(close(pl.terminal_weight(80), w_end * 1e-12));
        assert_eq!(pl.terminal_weight(79), 0.0);
        for s in 80..t_len {
            let tau = (t_len - 1 - s) as f64 / (t_len - 1) as f64;
            let want = w_end * 10f64.powf(-TERMINAL_DECADES * tau / TERMINAL_SPAN);
            assert!(close(pl.terminal_weight(s), want), "sample {s}");
        }
        assert!((0..80).all(|s| pl.terminal_weight(s) == 0.0));
        // scaling the path by 10 divides the weights by 100
        let big = Planner::new(&(&nom * 10.0), &[], &marker(), &MpcParams::default()).unwrap();
        for s in [80, 95, t_len - 1] {
            assert!(close(big.terminal_weight(s), pl.terminal_weight(s) / 100.0));
        }
    }

    #[test]
    fn gradient_and_hessian_match_finite_differences() {
        let nom = straight(40, 0.2);
        let obs = [
            Obstacle::new(vec![0.08, 0.004], "marker"),
            Obstacle::new(vec![0.1, -0.01], "marker"),
        ];
        for params in [
            MpcParams::default(),
            MpcParams::default()
                .with_linear(
                    &DMatrix::from_row_slice(1, 1, &[0.3]),
                    &DMatrix::from_row_slice(1, 1, &[0.9]),
                )
                .unwrap(),
        ] {
            let pl = Planner::new(&nom, &obs, &marker(), &params).unwrap();
            // t = 10: inside the path; t = 32: a horizon of 7 reaching the end, through the
            // terminal span (samples 32 to 39 carry terminal weights)
            for t in [10, 32] {
                let h = pl.step_horizon(t);
                let u: Vec<f64> = (0..h).map(|i| 0.003 * (i as f64 * 0.7).sin()).collect();
                let dt = [0.002];
                let g = pl.step_gradient(t, &dt, &u).unwrap();
                let hs = pl.step_hessian(t, &dt, &u).unwrap();
                let eps = 1e-7;
                for i in 0..h {
                    let mut a = u.clone();
                    let mut b = u.clone();
                    a[i] += eps;
                    b[i] -= eps;
                    let fd = (pl.step_cost(t, &dt, &a).unwrap()
                        - pl.step_cost(t, &dt, &b).unwrap())
                        / (2.0 * eps);
                    assert!(
                        (fd - g[i]).abs() < 1e-6 * (1.0 + g[i].abs()),
                        "{fd} vs {}",
                        g[i]
                    );
                    let ga = pl.step_gradient(t, &dt, &a).unwrap();
                    let gb = pl.step_gradient(t, &dt, &b).unwrap();
                    for j in 0..h {
                        let fd = (ga[j] - gb[j]) / (2.0 * eps);
                        assert!(
                            (fd - hs[(j, i)]).abs() < 1e-5 * (1.0 + hs[(j, i)].abs()),
                            "H({j},{i}): {fd} vs {}",
                            hs[(j, i)]
                        );
                    }
                }
            }
        }
    }
}
