//! `online`: the receding-horizon planner run one control tick at a time, around obstacles that
//! move.
//!
//! [`crate::mpc::plan`] plans a whole path at once around obstacles that stand still. The
//! [`OnlinePlanner`] holds the same planner's state between ticks and solves one MPC step per
//! tick, around the obstacles as they are *now*, so it can react to obstacles that move. It is
//! the same planner: the same nominal path `xN`, frame `N_t`, reward, dynamics, command box and
//! walls ([`crate::mpc::MpcParams`]), the same per-step problem and solver
//! ([`crate::mpc::Planner`]); only the obstacle records of the horizon are rebuilt every tick.
//!
//! ## One tick
//! At sample `t` with offset `d_t`, given the obstacles' positions `O_j` now and (optionally)
//! their velocities `v_j`, the obstacles are predicted at constant velocity over the horizon,
//!
//! ```text
//! O_j(t + k) = O_j + k dt v_j,   k = 1 .. H,   H = min(Tp, T - 1 - t)
//! ```
//!
//! (`dt` the time between samples; no velocities: `O_j(t + k) = O_j`), or, given a predicted
//! trajectory `P_j(1), ..., P_j(K)` ([`OnlinePlanner::step_with_trajectory`]),
//!
//! ```text
//! O_j(t + k) = P_j(min(k, K))     (the last prediction held beyond K)
//! ```
//!
//! and the stage costs
//! `c_{t+k}(d) = -R(xN_{t+k} + N_{t+k} d; O(t + k)) + w_{t+k} |d|^2` are rebuilt for those `H`
//! samples (the reward's part; the terminal weights `w_s` are the plan's,
//! [`crate::mpc::problem`]: zero but over the last fifth of the path, so the last ticks end at
//! the nominal's end, the goal, around obstacles that stand next to it or move onto it too), and
//!
//! ```text
//! U* = argmin_{lo <= U <= hi} J(U) = sum_{k=1..H} c_{t+k}(D_k),  D_k = A D_{k-1} + B u_{t+k-1}, D_0 = d_t
//! d_{t+1} = A d_t + B u*_t,   x_{t+1} = xN_{t+1} + N_{t+1} d_{t+1}
//! ```
//!
//! is solved from the previous tick's solution shifted by one command (the last repeated; zeros
//! at `t = 0`), exactly as [`crate::mpc::plan`] does. The tick returns `x_{t+1}`, the position
//! the actor is commanded to reach by the next tick. With obstacles that do not move, ticking
//! through the whole path gives `plan`'s path (the same operations in the same order).
//!
//! ## Phase and phase stopping
//! Progress along the nominal is a phase `sigma` counted in samples (the discrete form of the
//! DMP's canonical system `tau s' = -alpha s`, which advances by one sample per `dt`). Phase
//! stopping (Ijspeert et al. 2013, Neural Computation 25(2), sec. 3.3), there
//! `tau s' = -alpha s / (1 + alpha_err |y_actual - y_planned|^2)`, slows the phase when the
//! actor falls behind its command. Its discrete equivalent, with `y_planned` the position the
//! previous tick commanded and `y_actual` the measured one:
//!
//! ```text
//! sigma <- sigma + 1 / (1 + alpha_err |y_actual - y_planned|^2)
//! ```
//!
//! A tick whose `sigma` crosses the next integer `t + 1` solves the MPC step above and advances;
//! a tick that does not holds the command `x_t` (the reference waits for the actor). Without a
//! measured position (or with one on the command), `sigma` advances one sample per tick. The
//! gain `alpha_err` (default 1e4 per squared length unit: a 1 cm lag in metres halves the speed)
//! is set with [`OnlinePlanner::with_phase_gain`].
//!
//! ## Memory
//! Every buffer (the solver's work space, the warm start, the obstacle records of a horizon for
//! `max_obstacles` obstacles) is allocated by [`OnlinePlanner::new`]; a tick allocates nothing
//! with the projected-Newton solver (the default). Two paths do allocate and are not taken in
//! normal running: the negative-curvature escape at a saddle of the step problem (an
//! eigen-decomposition; an obstacle exactly on a straight path) and the L-BFGS solver (argmin).

// Index loops over small fixed-size arrays mirror the formulas in the module docs.
#![allow(clippy::needless_range_loop)]
use crate::error::{LfdError, Result};
use crate::mpc::problem::Work;
use crate::mpc::{MpcParams, Planner};
use crate::numeric::small::mv;
use crate::reward::{Prediction, Resolved, Reward};
use nalgebra::DMatrix;

/// Default phase-stopping gain `alpha_err`.
pub(crate) const DEFAULT_PHASE_GAIN: f64 = 1e4;

/// The outcome of one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OnlineStep {
    /// The commanded position (`p` entries of 3 used): `x_{t+1}` after an MPC step, `x_t` when
    /// the tick held (phase stopping) or the path is done.
    pub position: [f64; 3],
    /// The normal offset `d` of `position` (`m` entries of 2 used).
    pub offset: [f64; 2],
    /// The sample index of `position`.
    pub sample: usize,
    /// Whether the tick solved an MPC step and advanced one sample.
    pub advanced: bool,
    /// Solver iterations (0 when the tick held).
    pub iterations: usize,
    /// Whether the step met the projected-gradient tolerance (true when the tick held).
    pub converged: bool,
}

/// The receding-horizon planner of [`crate::mpc`], stepped one control tick at a time around
/// obstacles given at every tick (see the module doc).
#[derive(Debug, Clone)]
pub struct OnlinePlanner {
    planner: Planner,
    max_obstacles: usize,
    dt: f64,
    phase_gain: f64,
    ws: Work,
    u: Vec<f64>,
    next: Vec<f64>,
    n_prev: usize,
    t: usize,
    phase: f64,
    d: [f64; 2],
    obs: Vec<Resolved>,
    disp: Vec<[f64; 3]>,
    /// A predicted trajectory's first `traj_steps` steps, `k`-major (`traj[(k - 1) n + j]`).
    traj: Vec<[f64; 3]>,
    traj_steps: usize,
    h_max: usize,
    /// Samples whose obstacle records are set (the last horizon).
    window: std::ops::Range<usize>,
}

impl OnlinePlanner {
    /// A planner along `nominal` (`T x p`) with `reward` and `params`, for up to
    /// `max_obstacles` obstacles per tick, `dt` the time between samples (it scales the
    /// obstacles' velocities).
    ///
    /// # Errors
    /// `ValueError`-class errors naming `nominal`, `dt` (not finite and positive),
    /// `max_obstacles` (above 4096) and the parameters (as [`Planner::new`]).
    pub fn new(
        nominal: &DMatrix<f64>,
        reward: &Reward,
        params: &MpcParams,
        max_obstacles: usize,
        dt: f64,
    ) -> Result<Self> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(LfdError::invalid(
                "dt",
                format!("must be finite and > 0, got {dt}"),
            ));
        }
        if max_obstacles > 4096 {
            return Err(LfdError::invalid(
                "max_obstacles",
                format!("at most 4096, got {max_obstacles}"),
            ));
        }
        let mut planner = Planner::new(nominal, &[], reward, params)?;
        let t_len = planner.len();
        let m = planner.cfg.m;
        let h_max = planner.cfg.horizon.min(t_len - 1);
        let n_max = h_max * m;
        planner.form.reserve_obstacles(h_max * max_obstacles);
        Ok(OnlinePlanner {
            planner,
            max_obstacles,
            dt,
            phase_gain: DEFAULT_PHASE_GAIN,
            ws: Work::new(n_max, h_max),
            u: vec![0.0; n_max],
            next: vec![0.0; n_max],
            n_prev: 0,
            t: 0,
            phase: 0.0,
            d: [0.0; 2],
            obs: Vec::with_capacity(max_obstacles),
            disp: Vec::with_capacity(max_obstacles),
            traj: Vec::with_capacity(h_max * max_obstacles),
            traj_steps: 0,
            h_max,
            window: 0..0,
        })
    }

    /// Sets the phase-stopping gain `alpha_err >= 0` (0: no phase stopping).
    pub fn with_phase_gain(mut self, alpha_err: f64) -> Result<Self> {
        if !(alpha_err.is_finite() && alpha_err >= 0.0) {
            return Err(LfdError::invalid(
                "phase_gain",
                format!("must be finite and >= 0, got {alpha_err}"),
            ));
        }
        self.phase_gain = alpha_err;
        Ok(self)
    }

    /// The phase-stopping gain `alpha_err`.
    pub fn phase_gain(&self) -> f64 {
        self.phase_gain
    }

    /// Spatial dimension `p`.
    pub fn dim(&self) -> usize {
        self.planner.p
    }

    /// Number of samples `T` of the nominal path.
    pub fn len(&self) -> usize {
        self.planner.len()
    }

    /// Always false (a nominal path has at least two samples).
    pub fn is_empty(&self) -> bool {
        self.planner.len() == 0
    }

    /// The current sample `t` (0 .. T - 1).
    pub fn sample(&self) -> usize {
        self.t
    }

    /// The phase `sigma` in samples.
    pub fn phase(&self) -> f64 {
        self.phase
    }

    /// Whether the last sample has been reached.
    pub fn done(&self) -> bool {
        self.t + 1 >= self.len()
    }

    /// The commanded position at the current sample, `x_t = xN_t + N_t d_t` (`p` of 3 used).
    pub fn position(&self) -> [f64; 3] {
        self.position_at(self.t, &self.d)
    }

    /// Back to the start: sample 0, phase 0, offset 0, no warm start.
    pub fn reset(&mut self) {
        self.t = 0;
        self.phase = 0.0;
        self.d = [0.0; 2];
        self.n_prev = 0;
        self.u.iter_mut().for_each(|v| *v = 0.0);
    }

    /// The nominal path `xN` (`T x p`), with the samples ahead as the last
    /// [`OnlinePlanner::set_nominal_ahead`] left them.
    pub fn nominal(&self) -> DMatrix<f64> {
        let p = self.planner.p;
        DMatrix::from_fn(self.len(), p, |s, i| self.planner.nominal[s][i])
    }

    /// The nominal at normalised time `u` in `[0, 1]` (clamped), linear between samples:
    /// `xN(u)` at the index `u (T - 1)` (`p` of 3 used).
    pub(crate) fn nominal_at(&self, u: f64) -> [f64; 3] {
        let last = self.len() - 1;
        let s = u.clamp(0.0, 1.0) * last as f64;
        let i = (s.floor() as usize).min(last - 1);
        let f = s - i as f64;
        let (a, b) = (&self.planner.nominal[i], &self.planner.nominal[i + 1]);
        let mut x = [0.0; 3];
        for k in 0..self.planner.p {
            x[k] = (1.0 - f) * a[k] + f * b[k];
        }
        x
    }

    /// Replaces the nominal's samples ahead of the current one, `t + 1 .. T - 1`, with those of
    /// `nominal` (`T x p`, as many samples as the planner's; its rows `0 ..= t` are not read:
    /// the past and the present sample stay). The frame `N_s`, the reward's per-sample
    /// constants and the terminal weights are recomputed along the new path (as
    /// [`OnlinePlanner::new`] computes them); the sample `t`, the phase, the warm start and the
    /// commanded position stay. The tangent at `t` is a central difference, so `N_t` turns with
    /// the new sample `t + 1`: the offset is re-expressed in the new frame,
    ///
    /// ```text
    /// d_t' = N_t'^T (x_t - xN_t)        (x_t = xN_t + N_t d_t the command)
    /// ```
    ///
    /// the point of the new normal plane nearest the command (the command itself when
    /// `d_t = 0`; otherwise off it by `|tau_t'^T N_t d_t|`, the offset's part along the new
    /// tangent). For a command without a jump the new sample `t + 1` should continue from `xN_t`
    /// ([`crate::task::TaskModel::retarget`] conditions the new path on passing through it).
    /// The obstacle records are rebuilt at the next tick.
    ///
    /// Allocates (a new frame and reward constants): a call between ticks, not in one.
    ///
    /// # Errors
    /// `ValueError`-class errors naming `nominal` (shape, NaN, repeated points, or the planner
    /// at its last sample: nothing ahead to replace). After an error the planner is unchanged.
    pub fn set_nominal_ahead(&mut self, nominal: &DMatrix<f64>) -> Result<()> {
        let (t_len, p) = (self.len(), self.planner.p);
        if nominal.shape() != (t_len, p) {
            return Err(LfdError::shape(
                "nominal",
                format!("({t_len}, {p}) like the planner's nominal"),
                format!("({}, {})", nominal.nrows(), nominal.ncols()),
            ));
        }
        if self.done() {
            return Err(LfdError::invalid(
                "nominal",
                format!(
                    "the planner is at its last sample ({}): no samples ahead to replace",
                    t_len - 1
                ),
            ));
        }
        let t = self.t;
        let spliced = DMatrix::from_fn(t_len, p, |s, i| {
            if s <= t {
                self.planner.nominal[s][i]
            } else {
                nominal[(s, i)]
            }
        });
        let planner = self.planner.along(&spliced)?;
        let x = self.position();
        let m = planner.cfg.m;
        let cols = planner.frame.columns(t);
        let mut d = [0.0; 2];
        for l in 0..m {
            d[l] = (0..p)
                .map(|i| cols[l][i] * (x[i] - planner.nominal[t][i]))
                .sum();
        }
        self.planner = planner;
        self.planner
            .form
            .reserve_obstacles(self.h_max * self.max_obstacles);
        self.window = 0..0;
        self.d = d;
        Ok(())
    }

    fn position_at(&self, t: usize, d: &[f64; 2]) -> [f64; 3] {
        let cols = self.planner.frame.columns(t);
        let m = self.planner.cfg.m;
        let mut x = [0.0; 3];
        for i in 0..self.planner.p {
            x[i] = self.planner.nominal[t][i] + (0..m).map(|l| cols[l][i] * d[l]).sum::<f64>();
        }
        x
    }

    fn result(&self, advanced: bool, iterations: usize, converged: bool) -> OnlineStep {
        OnlineStep {
            position: self.position(),
            offset: self.d,
            sample: self.t,
            advanced,
            iterations,
            converged,
        }
    }

    /// Checks the shape of an array argument of [`OnlinePlanner::step`] given as an n-d array
    /// (the bindings' case): `obstacles` and `velocities` are `(n, p)` (`(0,)` for none; the
    /// velocities' shape must equal the obstacles', passed as `like`), `trajectory` is
    /// `(K, n, p)` with `K >= 1` (`like` the obstacles' shape), `actual` is `(p,)`.
    /// Returns the number of rows.
    ///
    /// # Errors
    /// A shape error naming `name`.
    pub fn check_shape(
        &self,
        name: &str,
        shape: &[usize],
        like: Option<&[usize]>,
    ) -> Result<usize> {
        let p = self.planner.p;
        let fmt = |s: &[usize]| {
            let inner: Vec<String> = s.iter().map(|v| v.to_string()).collect();
            if s.len() == 1 {
                format!("({},)", inner[0])
            } else {
                format!("({})", inner.join(", "))
            }
        };
        if name == "actual" {
            if shape != [p] {
                return Err(LfdError::shape(name, format!("({p},)"), fmt(shape)));
            }
            return Ok(1);
        }
        if name == "trajectory" {
            // (K, n, p) with (n, p) the obstacles' shape, K >= 1; anything empty with no obstacles
            let like = like.unwrap_or(&[]);
            let n_like = like.iter().product::<usize>();
            return match shape {
                [k, rest @ ..] if *k >= 1 && rest == like && n_like > 0 => Ok(*k),
                _ if n_like == 0 && shape.iter().product::<usize>() == 0 => Ok(0),
                _ => Err(LfdError::shape(
                    name,
                    format!(
                        "(K, {}) with K >= 1, like obstacles",
                        fmt(like).trim_matches(['(', ')', ','])
                    ),
                    fmt(shape),
                )),
            };
        }
        if let Some(like) = like {
            let same = shape == like
                || (shape.iter().product::<usize>() == 0 && like.iter().product::<usize>() == 0);
            if !same {
                return Err(LfdError::shape(
                    name,
                    format!("{} like obstacles", fmt(like)),
                    fmt(shape),
                ));
            }
        }
        match shape {
            [0] => Ok(0),
            [n, c] if *c == p => Ok(*n),
            _ => Err(LfdError::shape(name, format!("(n, {p})"), fmt(shape))),
        }
    }

    /// The class indices of `names` (into the reward's classes) in `out` (cleared first).
    ///
    /// # Errors
    /// `InvalidParameter` naming `classes` for a class the reward has no `R_inv` for.
    pub fn class_indices<S: AsRef<str>>(&self, names: &[S], out: &mut Vec<usize>) -> Result<()> {
        out.clear();
        let rw = &self.planner.reward;
        for (j, name) in names.iter().enumerate() {
            let name = name.as_ref();
            let c = rw.class_index(name).ok_or_else(|| {
                LfdError::invalid(
                    "classes",
                    format!(
                        "obstacle {j} has class {name:?}, for which the reward has no R_inv \
                         (classes: {:?})",
                        rw.classes()
                    ),
                )
            })?;
            out.push(c);
        }
        Ok(())
    }

    /// Checks and stores this tick's obstacles (no allocation: the buffers have room for
    /// `max_obstacles`).
    fn load_obstacles(
        &mut self,
        positions: &[f64],
        classes: Option<&[usize]>,
        velocities: Option<&[f64]>,
    ) -> Result<()> {
        let p = self.planner.p;
        if !positions.len().is_multiple_of(p) {
            return Err(LfdError::shape(
                "obstacles",
                format!("(n, {p})"),
                format!("{} values", positions.len()),
            ));
        }
        let n = positions.len() / p;
        if n > self.max_obstacles {
            return Err(LfdError::invalid(
                "obstacles",
                format!(
                    "{n} obstacles, more than max_obstacles = {}",
                    self.max_obstacles
                ),
            ));
        }
        crate::error::check_finite("obstacles", positions)?;
        let n_classes = self.planner.reward.classes().len();
        if let Some(c) = classes {
            if c.len() != n {
                return Err(LfdError::shape(
                    "classes",
                    format!("({n},) like obstacles"),
                    format!("({},)", c.len()),
                ));
            }
            if let Some(&bad) = c.iter().find(|&&c| c >= n_classes) {
                return Err(LfdError::invalid(
                    "classes",
                    format!("class index {bad}, the reward has {n_classes} classes"),
                ));
            }
        } else if n > 0 && n_classes == 0 {
            return Err(LfdError::invalid(
                "obstacles",
                "the reward has no obstacle class",
            ));
        }
        if let Some(v) = velocities {
            if v.len() != positions.len() {
                return Err(LfdError::shape(
                    "velocities",
                    format!("({n}, {p}) like obstacles"),
                    format!("{} values", v.len()),
                ));
            }
            crate::error::check_finite("velocities", v)?;
        }
        self.obs.clear();
        self.disp.clear();
        self.traj.clear();
        self.traj_steps = 0;
        for j in 0..n {
            let mut pos = [0.0; 3];
            pos[..p].copy_from_slice(&positions[j * p..j * p + p]);
            let class = classes.map_or(0, |c| c[j]);
            self.obs.push(Resolved { pos, class });
            if let Some(v) = velocities {
                let mut s = [0.0; 3];
                for i in 0..p {
                    s[i] = self.dt * v[j * p + i];
                }
                self.disp.push(s);
            }
        }
        Ok(())
    }

    /// Checks and stores a predicted trajectory of this tick's obstacles (after
    /// `load_obstacles`): `K x n x p` row-major, `K >= 1`; only the first `min(K, H)` steps are
    /// kept (no allocation).
    fn load_trajectory(&mut self, trajectory: &[f64]) -> Result<()> {
        let (p, n) = (self.planner.p, self.obs.len());
        if n == 0 {
            if !trajectory.is_empty() {
                return Err(LfdError::shape(
                    "trajectory",
                    "(K, 0, p) or empty, like obstacles".to_string(),
                    format!("{} values", trajectory.len()),
                ));
            }
            return Ok(());
        }
        let row = n * p;
        if trajectory.is_empty() || !trajectory.len().is_multiple_of(row) {
            return Err(LfdError::shape(
                "trajectory",
                format!("(K, {n}, {p}) with K >= 1"),
                format!("{} values", trajectory.len()),
            ));
        }
        crate::error::check_finite("trajectory", trajectory)?;
        let k = (trajectory.len() / row).min(self.h_max.max(1));
        for kk in 0..k {
            for j in 0..n {
                let mut pos = [0.0; 3];
                let at = kk * row + j * p;
                pos[..p].copy_from_slice(&trajectory[at..at + p]);
                self.traj.push(pos);
            }
        }
        self.traj_steps = k;
        Ok(())
    }

    /// [`OnlinePlanner::step`] with the obstacles' predicted trajectory instead of their
    /// velocities: `trajectory` holds their positions at the next `K` samples, `K x n x p`
    /// row-major (`trajectory[k - 1][j]` the position of obstacle `j` at sample `t + k`; beyond
    /// `K` the last one is held; see the module doc).
    ///
    /// # Errors
    /// As [`OnlinePlanner::step`], and shape / NaN errors naming `trajectory`.
    pub fn step_with_trajectory(
        &mut self,
        positions: &[f64],
        classes: Option<&[usize]>,
        trajectory: &[f64],
        actual: Option<&[f64]>,
    ) -> Result<OnlineStep> {
        self.step_predicted(positions, classes, None, Some(trajectory), actual)
    }

    /// One control tick (see the module doc).
    ///
    /// - `positions`: the obstacles now, `n x p` row-major (`n <= max_obstacles`);
    /// - `classes`: each obstacle's class index into the reward's classes (`None`: class 0);
    /// - `velocities`: their velocities, `n x p` (`None`: they stand still);
    /// - `actual`: the actor's measured position (`p`), for phase stopping (`None`: on the
    ///   command).
    ///
    /// # Errors
    /// `ValueError`-class errors naming `obstacles`, `classes`, `velocities` or `actual`
    /// (shape, NaN, too many obstacles, unknown class); [`LfdError::Convergence`] if the step's
    /// cost is not finite. After an error the sample, phase and offset are unchanged.
    pub fn step(
        &mut self,
        positions: &[f64],
        classes: Option<&[usize]>,
        velocities: Option<&[f64]>,
        actual: Option<&[f64]>,
    ) -> Result<OnlineStep> {
        self.step_predicted(positions, classes, velocities, None, actual)
    }

    /// [`OnlinePlanner::step`] (with `velocities`) or [`OnlinePlanner::step_with_trajectory`]
    /// (with `trajectory`), whichever prediction is given (neither: the obstacles stand still).
    ///
    /// # Errors
    /// As those two, and an `InvalidParameter` naming `trajectory` when both are given.
    pub fn step_predicted(
        &mut self,
        positions: &[f64],
        classes: Option<&[usize]>,
        velocities: Option<&[f64]>,
        trajectory: Option<&[f64]>,
        actual: Option<&[f64]>,
    ) -> Result<OnlineStep> {
        if velocities.is_some() && trajectory.is_some() {
            return Err(LfdError::invalid(
                "trajectory",
                "`trajectory` and `velocities` are two predictions of the obstacles: give one",
            ));
        }
        let p = self.planner.p;
        let mut advance = 1.0;
        if let Some(y) = actual {
            if y.len() != p {
                return Err(LfdError::shape(
                    "actual",
                    format!("({p},)"),
                    format!("({},)", y.len()),
                ));
            }
            crate::error::check_finite("actual", y)?;
            let x = self.position();
            let e2: f64 = (0..p).map(|i| (y[i] - x[i]).powi(2)).sum();
            advance = 1.0 / (1.0 + self.phase_gain * e2);
        }
        self.load_obstacles(positions, classes, velocities)?;
        if let Some(tr) = trajectory {
            if let Err(e) = self.load_trajectory(tr) {
                self.traj.clear();
                self.traj_steps = 0;
                return Err(e);
            }
        }
        if self.done() {
            return Ok(self.result(false, 0, true));
        }
        let phase = self.phase + advance;
        if phase < (self.t + 1) as f64 {
            self.phase = phase;
            return Ok(self.result(false, 0, true));
        }
        let (it, conv) = self.solve_tick()?;
        self.phase = phase;
        Ok(self.result(true, it, conv))
    }

    /// The MPC step at the current sample around the loaded obstacles; advances one sample.
    fn solve_tick(&mut self) -> Result<(usize, bool)> {
        let t = self.t;
        let m = self.planner.cfg.m;
        let h = self.planner.step_horizon(t);
        let n = h * m;
        let clear = self.window.clone();
        self.planner.form.set_window(
            &self.planner.nominal,
            clear,
            t,
            h,
            &self.obs,
            Prediction {
                step: &self.disp,
                traj: &self.traj,
                traj_steps: self.traj_steps,
            },
        );
        self.window = t + 1..t + 1 + h;
        let mut next = std::mem::take(&mut self.next);
        let mut u = std::mem::take(&mut self.u);
        if self.n_prev > 0 {
            crate::mpc::warm_start(&mut u, &mut next, n, self.n_prev, m);
        }
        let res = self.planner.solve(
            t,
            h,
            &self.d,
            &mut u[..n],
            &mut self.ws,
            &crate::error::never,
        );
        let out = match res {
            Ok((it, conv, _)) => {
                let cfg = &self.planner.cfg;
                let mut ut = [0.0; 2];
                ut[..m].copy_from_slice(&u[..m]);
                let ad = mv(&cfg.a, &self.d, m);
                let bu = mv(&cfg.b, &ut, m);
                for i in 0..m {
                    self.d[i] = ad[i] + bu[i];
                }
                self.t += 1;
                self.n_prev = n;
                Ok((it, conv))
            }
            Err(e) => Err(e),
        };
        self.u = u;
        self.next = next;
        out
    }
}
