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
//! `J(U) = -sum_{k=1..H} R(x_{t+k})` over `U = (u_t .. u_{t+H-1})` in the box, applies `u_t` and
//! repeats; step 0 starts from `U = 0`, later steps from the previous solution shifted by one.
//!
//! ## How a step is solved
//! In normal coordinates the stage cost at sample `s` is
//! `c_s(d) = d^T Qn_s d + sum_j exp(-(a_js + 2 b_js^T d + d^T C_js d))` with constants computed
//! once per plan (`Qn_s = N_s^T Q N_s`, `a_js = w^T Rinv w`, `b_js = N_s^T Rinv w`,
//! `C_js = N_s^T Rinv N_s`, `w = xN_s - O_j`); an obstacle whose exponent stays above 80 on the
//! whole normal line (`a - b^T C^-1 b > 80`, a contribution below `1e-34`) is dropped for that
//! sample. The offsets over the horizon are a block lower-triangular linear map of the commands
//! (`dD_k/du_i = A^{k-i} B`), so the gradient and the Hessian in `U` are exact closed forms,
//! computed by backward recursions in `O(H m^2)` and `O(H^2 m^3)`.
//!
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
use crate::error::{check_finite, LfdError, Result};
use crate::frame::Frame;
use crate::reward::{Obstacle, Reward};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Obstacles whose exponent exceeds this on the whole normal line are dropped for that sample.
const PRUNE_EXPONENT: f64 = 80.0;
/// Armijo constant of the line searches.
const ARMIJO: f64 = 1e-4;
/// The largest prediction horizon accepted by [`MpcParams::with_horizon`].
pub const MAX_HORIZON: usize = 1000;
/// At most this many negative-curvature escapes per step.
const MAX_ESCAPES: usize = 4;

/// How each step's box-constrained problem is solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum StepSolver {
    /// Projected Newton with the exact Hessian (default).
    ProjectedNewton,
    /// argmin's L-BFGS (More-Thuente) on the unconstrained problem, then projection and
    /// projected-Newton refinement.
    Lbfgs,
}

/// Offset dynamics `d_{t+1} = A d_t + B u_t`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Dynamics {
    /// First-order lag `A = a I`, `B = (1 - a) I`, `0 <= a < 1`.
    Lag(f64),
    /// User matrices (`k x k`, row-major), spectral radius of `A` below 1, `B` invertible.
    Linear {
        /// Size `k` (must equal the normal dimension `m = p - 1` at planning time).
        k: usize,
        /// `A`, row-major.
        a: Vec<f64>,
        /// `B`, row-major.
        b: Vec<f64>,
    },
}

/// Validated MPC settings. Defaults (set in [`MpcParams::default`]): `horizon = 10`,
/// lag `a = 0.5`, no command or offset bounds, `max_iter = 100`, `tol = 1e-8`, projected Newton.
///
/// Deserialisation (a model file's `params.mpc`) goes through the same `with_*` setters, so a
/// file can hold nothing a builder would refuse (e.g. `horizon = 0`, `tol = -1`, `d_min > d_max`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "MpcParamsRepr")]
pub struct MpcParams {
    horizon: usize,
    dynamics: Dynamics,
    u_max: Option<f64>,
    d_bounds: Option<(Vec<f64>, Vec<f64>)>,
    max_iter: usize,
    tol: f64,
    solver: StepSolver,
}

impl Default for MpcParams {
    fn default() -> Self {
        MpcParams {
            horizon: 10,
            dynamics: Dynamics::Lag(0.5),
            u_max: None,
            d_bounds: None,
            max_iter: 100,
            tol: 1e-8,
            solver: StepSolver::ProjectedNewton,
        }
    }
}

/// The serialised form of [`MpcParams`], checked by [`MpcParams::try_from`].
#[derive(Deserialize)]
struct MpcParamsRepr {
    horizon: usize,
    dynamics: Dynamics,
    u_max: Option<f64>,
    d_bounds: Option<(Vec<f64>, Vec<f64>)>,
    max_iter: usize,
    tol: f64,
    solver: StepSolver,
}

impl TryFrom<MpcParamsRepr> for MpcParams {
    type Error = LfdError;
    fn try_from(r: MpcParamsRepr) -> Result<Self> {
        let p = MpcParams::default()
            .with_horizon(r.horizon)?
            .with_u_max(r.u_max)?
            .with_d_bounds(r.d_bounds)?
            .with_max_iter(r.max_iter)?
            .with_tol(r.tol)?
            .with_solver(r.solver);
        match r.dynamics {
            Dynamics::Lag(lag) => p.with_lag(lag),
            Dynamics::Linear { k, a, b } => {
                let n = k.checked_mul(k).filter(|&n| n > 0);
                if n.is_none() || n != Some(a.len()) || n != Some(b.len()) {
                    return Err(LfdError::invalid(
                        "dynamics",
                        format!(
                            "A and B must hold k * k values for k = {k}, got {} and {}",
                            a.len(),
                            b.len()
                        ),
                    ));
                }
                p.with_linear(
                    &DMatrix::from_row_slice(k, k, &a),
                    &DMatrix::from_row_slice(k, k, &b),
                )
            }
        }
    }
}

/// Spectral radius of a square matrix (None if the Schur decomposition fails).
fn spectral_radius(a: &DMatrix<f64>) -> Option<f64> {
    let schur = a.clone().try_schur(f64::EPSILON, 10_000)?;
    Some(
        schur
            .complex_eigenvalues()
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max),
    )
}

impl MpcParams {
    /// Prediction horizon `1 <= Tp <= MAX_HORIZON` (1000). Each step's Newton system has
    /// `Tp m` unknowns (dense `(Tp m)^2` Hessian, cubic factorisation), so longer horizons
    /// cost memory and time without changing the plan of any path lfd targets; the horizon is
    /// also cut to the samples left (`min(Tp, T - 1 - t)`).
    pub fn with_horizon(mut self, horizon: usize) -> Result<Self> {
        crate::error::check_at_least("horizon", horizon, 1)?;
        if horizon > MAX_HORIZON {
            return Err(LfdError::invalid(
                "horizon",
                format!("must be at most {MAX_HORIZON}, got {horizon}"),
            ));
        }
        self.horizon = horizon;
        Ok(self)
    }

    /// First-order lag `0 <= lag < 1` (replaces user dynamics).
    pub fn with_lag(mut self, lag: f64) -> Result<Self> {
        if !(lag.is_finite() && (0.0..1.0).contains(&lag)) {
            return Err(LfdError::invalid(
                "lag",
                format!("must lie in [0, 1), got {lag}"),
            ));
        }
        self.dynamics = Dynamics::Lag(lag);
        Ok(self)
    }

    /// User dynamics: `A` with spectral radius below 1 and an invertible `B`, both `k x k`.
    /// Offset bounds cannot be combined with user dynamics (checked at planning time).
    pub fn with_linear(mut self, a: &DMatrix<f64>, b: &DMatrix<f64>) -> Result<Self> {
        let k = a.nrows();
        if k == 0 || a.ncols() != k {
            return Err(LfdError::shape(
                "A",
                "(m, m)",
                format!("({}, {})", a.nrows(), a.ncols()),
            ));
        }
        if b.shape() != (k, k) {
            return Err(LfdError::shape(
                "B",
                format!("({k}, {k}) like A"),
                format!("({}, {})", b.nrows(), b.ncols()),
            ));
        }
        check_finite("A", a.iter())?;
        check_finite("B", b.iter())?;
        let rho = spectral_radius(a)
            .ok_or_else(|| LfdError::invalid("A", "its eigenvalues could not be computed"))?;
        if rho >= 1.0 {
            return Err(LfdError::invalid(
                "A",
                format!("the dynamics must be stable (spectral radius < 1), got {rho}"),
            ));
        }
        let scale = b.amax().max(f64::MIN_POSITIVE);
        let svd = b.clone().svd(false, false);
        if svd.singular_values.min() <= 1e-12 * scale {
            return Err(LfdError::invalid(
                "B",
                "must be invertible (otherwise commands have no unique optimum)",
            ));
        }
        let row = |m: &DMatrix<f64>| -> Vec<f64> {
            (0..k)
                .flat_map(|i| (0..k).map(move |j| (i, j)))
                .map(|(i, j)| m[(i, j)])
                .collect()
        };
        self.dynamics = Dynamics::Linear {
            k,
            a: row(a),
            b: row(b),
        };
        Ok(self)
    }

    /// Command bound `|u_i| <= u_max` (`None`: unbounded); `u_max > 0`.
    pub fn with_u_max(mut self, u_max: Option<f64>) -> Result<Self> {
        if let Some(u) = u_max {
            if u.is_nan() || u <= 0.0 {
                return Err(LfdError::invalid(
                    "u_max",
                    format!("must be positive, got {u}"),
                ));
            }
        }
        self.u_max = u_max;
        Ok(self)
    }

    /// Offset bounds `d_min <= d <= d_max` componentwise (`None`: unbounded). Each is one value
    /// (all components) or `m` values; `d_min < 0 < d_max` (infinities allowed).
    pub fn with_d_bounds(mut self, bounds: Option<(Vec<f64>, Vec<f64>)>) -> Result<Self> {
        if let Some((lo, hi)) = &bounds {
            if lo.is_empty() || hi.is_empty() || lo.len() > 2 || hi.len() > 2 {
                return Err(LfdError::invalid(
                    "d_bounds",
                    "d_min and d_max must be scalars or have m = p - 1 entries",
                ));
            }
            if lo.iter().chain(hi).any(|v| v.is_nan()) {
                return Err(LfdError::non_finite("d_bounds"));
            }
            if lo.iter().any(|&v| v >= 0.0) || hi.iter().any(|&v| v <= 0.0) {
                return Err(LfdError::invalid(
                    "d_bounds",
                    format!(
                        "need d_min < 0 < d_max (the nominal path must be feasible), got \
                         d_min = {lo:?}, d_max = {hi:?}"
                    ),
                ));
            }
        }
        self.d_bounds = bounds;
        Ok(self)
    }

    /// Iteration cap of each step's solver (`>= 1`).
    pub fn with_max_iter(mut self, max_iter: usize) -> Result<Self> {
        crate::error::check_at_least("max_iter", max_iter, 1)?;
        self.max_iter = max_iter;
        Ok(self)
    }

    /// Convergence tolerance on the infinity norm of the projected gradient (`> 0`).
    pub fn with_tol(mut self, tol: f64) -> Result<Self> {
        if !(tol.is_finite() && tol > 0.0) {
            return Err(LfdError::invalid(
                "tol",
                format!("must be positive, got {tol}"),
            ));
        }
        self.tol = tol;
        Ok(self)
    }

    /// Step solver.
    pub fn with_solver(mut self, solver: StepSolver) -> Self {
        self.solver = solver;
        self
    }

    /// Prediction horizon.
    pub fn horizon(&self) -> usize {
        self.horizon
    }
    /// Dynamics.
    pub fn dynamics(&self) -> &Dynamics {
        &self.dynamics
    }
    /// Command bound.
    pub fn u_max(&self) -> Option<f64> {
        self.u_max
    }
    /// Offset bounds.
    pub fn d_bounds(&self) -> Option<&(Vec<f64>, Vec<f64>)> {
        self.d_bounds.as_ref()
    }
    /// Iteration cap per step.
    pub fn max_iter(&self) -> usize {
        self.max_iter
    }
    /// Tolerance.
    pub fn tol(&self) -> f64 {
        self.tol
    }
    /// Step solver.
    pub fn solver(&self) -> StepSolver {
        self.solver
    }

    /// The settings resolved for normal dimension `m`.
    fn check(&self, m: usize) -> Result<Checked> {
        let mut a = [0.0; 4];
        let mut b = [0.0; 4];
        let umax = self.u_max.unwrap_or(f64::INFINITY);
        let mut lo = [-umax; 2];
        let mut hi = [umax; 2];
        match &self.dynamics {
            Dynamics::Lag(lag) => {
                for i in 0..m {
                    a[i * 2 + i] = *lag;
                    b[i * 2 + i] = 1.0 - lag;
                }
                if let Some((dl, dh)) = &self.d_bounds {
                    for (name, v) in [("d_bounds (d_min)", dl), ("d_bounds (d_max)", dh)] {
                        if v.len() != 1 && v.len() != m {
                            return Err(LfdError::invalid(
                                name,
                                format!("has {} entries, expected 1 or m = {m}", v.len()),
                            ));
                        }
                    }
                    for i in 0..m {
                        let l = if dl.len() == 1 { dl[0] } else { dl[i] };
                        let h = if dh.len() == 1 { dh[0] } else { dh[i] };
                        lo[i] = lo[i].max(l);
                        hi[i] = hi[i].min(h);
                    }
                }
            }
            Dynamics::Linear { k, a: ua, b: ub } => {
                if *k != m {
                    return Err(LfdError::shape(
                        "A",
                        format!("({m}, {m}) for paths in {} dimensions", m + 1),
                        format!("({k}, {k})"),
                    ));
                }
                if self.d_bounds.is_some() {
                    return Err(LfdError::invalid(
                        "d_bounds",
                        "offset bounds are only supported with the lag dynamics (with user A, B \
                         a boxed command does not keep the offset boxed)",
                    ));
                }
                for i in 0..m {
                    for j in 0..m {
                        a[i * 2 + j] = ua[i * m + j];
                        b[i * 2 + j] = ub[i * m + j];
                    }
                }
            }
        }
        Ok(Checked {
            m,
            a,
            b,
            lo,
            hi,
            horizon: self.horizon,
            max_iter: self.max_iter,
            tol: self.tol,
            solver: self.solver,
        })
    }
}

#[derive(Debug, Clone)]
struct Checked {
    m: usize,
    a: [f64; 4],
    b: [f64; 4],
    lo: [f64; 2],
    hi: [f64; 2],
    horizon: usize,
    max_iter: usize,
    tol: f64,
    solver: StepSolver,
}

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
}

/// Derivatives of a closed-loop path with respect to the reward's log-parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct PathSensitivity {
    p: usize,
    n_theta: usize,
    /// `dx_t/dtheta`, flat: `[(t * p + i) * n_theta + k]`.
    data: Vec<f64>,
}

impl PathSensitivity {
    /// Number of parameters.
    pub fn n_theta(&self) -> usize {
        self.n_theta
    }

    /// `dx_t/dtheta` at sample `t` (`p x n_theta`).
    pub fn at(&self, t: usize) -> DMatrix<f64> {
        let (p, n) = (self.p, self.n_theta);
        DMatrix::from_fn(p, n, |i, k| self.data[(t * p + i) * n + k])
    }

    /// Row `i` of `dx_t/dtheta` (`n_theta` values).
    pub fn row(&self, t: usize, i: usize) -> &[f64] {
        let (p, n) = (self.p, self.n_theta);
        &self.data[(t * p + i) * n..(t * p + i + 1) * n]
    }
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

/// Per-sample constants: `Qn_s` and the range of its obstacle records.
#[derive(Debug, Clone, Copy)]
struct Stage {
    qn: [f64; 4],
    start: usize,
    end: usize,
}

/// One obstacle's constants at one sample.
#[derive(Debug, Clone, Copy)]
struct ObsConst {
    a: f64,
    b: [f64; 2],
    c: [f64; 4],
    /// `w = xN_s - O_j`.
    w: [f64; 3],
    class: usize,
}

/// Scratch buffers of a plan (allocated once, reused by every step).
#[derive(Debug, Clone)]
struct Work {
    dk: Vec<[f64; 2]>,
    gk: Vec<[f64; 2]>,
    hk: Vec<[f64; 4]>,
    sk: Vec<[f64; 4]>,
    g: Vec<f64>,
    h: Vec<f64>,
    hff: Vec<f64>,
    step: Vec<f64>,
    trial: Vec<f64>,
    rhs: Vec<f64>,
    free: Vec<usize>,
}

impl Work {
    fn new(n_max: usize, h_max: usize) -> Self {
        Work {
            dk: vec![[0.0; 2]; h_max],
            gk: vec![[0.0; 2]; h_max],
            hk: vec![[0.0; 4]; h_max],
            sk: vec![[0.0; 4]; h_max],
            g: vec![0.0; n_max],
            h: vec![0.0; n_max * n_max],
            hff: vec![0.0; n_max * n_max],
            step: vec![0.0; n_max],
            trial: vec![0.0; n_max],
            rhs: vec![0.0; n_max],
            free: Vec::with_capacity(n_max),
        }
    }
}

// ---- small m x m helpers (m <= 2, row-major with stride 2) ------------------------------------

#[inline]
fn mv(a: &[f64; 4], x: &[f64; 2], m: usize) -> [f64; 2] {
    let mut y = [0.0; 2];
    for i in 0..m {
        for j in 0..m {
            y[i] += a[i * 2 + j] * x[j];
        }
    }
    y
}

#[inline]
fn mtv(a: &[f64; 4], x: &[f64; 2], m: usize) -> [f64; 2] {
    let mut y = [0.0; 2];
    for i in 0..m {
        for j in 0..m {
            y[j] += a[i * 2 + j] * x[i];
        }
    }
    y
}

#[inline]
fn mm(a: &[f64; 4], b: &[f64; 4], m: usize) -> [f64; 4] {
    let mut c = [0.0; 4];
    for i in 0..m {
        for j in 0..m {
            for k in 0..m {
                c[i * 2 + j] += a[i * 2 + k] * b[k * 2 + j];
            }
        }
    }
    c
}

#[inline]
fn mtm(a: &[f64; 4], b: &[f64; 4], m: usize) -> [f64; 4] {
    let mut c = [0.0; 4];
    for i in 0..m {
        for j in 0..m {
            for k in 0..m {
                c[i * 2 + j] += a[k * 2 + i] * b[k * 2 + j];
            }
        }
    }
    c
}

/// Whether `u` sits on the (finite) bound `b`, within `rel (1 + |b|)`.
#[inline]
fn at_bound(u: f64, b: f64, rel: f64) -> bool {
    b.is_finite() && (u - b).abs() <= rel * (1.0 + b.abs())
}

/// In-place Cholesky factorisation (lower, row-major `n x n`); false if not positive definite.
fn cholesky(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    true
}

/// Solves `L L^T x = b` in place given the factor from [`cholesky`].
fn cholesky_solve(l: &[f64], n: usize, x: &mut [f64]) {
    for i in 0..n {
        let mut s = x[i];
        for k in 0..i {
            s -= l[i * n + k] * x[k];
        }
        x[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = x[i];
        for k in i + 1..n {
            s -= l[k * n + i] * x[k];
        }
        x[i] = s / l[i * n + i];
    }
}

/// A prepared planning problem: one nominal path, one environment, one reward.
#[derive(Debug, Clone)]
pub struct Planner {
    reward: Reward,
    frame: Frame,
    nominal: Vec<[f64; 3]>,
    p: usize,
    cfg: Checked,
    stages: Vec<Stage>,
    obs: Vec<ObsConst>,
}

impl Planner {
    /// Validates the inputs and precomputes the per-sample constants.
    ///
    /// # Errors
    /// `ValueError`-class errors naming `nominal` (shape, NaN, repeated points), `obstacles`
    /// (dimension, NaN, a class the reward has no `R_inv` for), `A`/`d_bounds` (incompatible
    /// with the path's dimension).
    pub fn new(
        nominal: &DMatrix<f64>,
        obstacles: &[Obstacle],
        reward: &Reward,
        params: &MpcParams,
    ) -> Result<Self> {
        let p = reward.dim();
        if nominal.ncols() != p {
            return Err(LfdError::shape(
                "nominal",
                format!("(T, {p}) like the reward's Q"),
                format!("({}, {})", nominal.nrows(), nominal.ncols()),
            ));
        }
        let frame = Frame::new(nominal)?;
        let resolved = reward.resolve("obstacles", obstacles)?;
        let m = p - 1;
        let cfg = params.check(m)?;
        let t_len = nominal.nrows();
        let pts: Vec<[f64; 3]> = (0..t_len)
            .map(|t| {
                let mut v = [0.0; 3];
                for (i, vi) in v.iter_mut().enumerate().take(p) {
                    *vi = nominal[(t, i)];
                }
                v
            })
            .collect();
        let q = reward.q();
        let mut stages = Vec::with_capacity(t_len);
        let mut obs = Vec::new();
        for (s, xn) in pts.iter().enumerate() {
            let n = frame.columns(s);
            let mut qn = [0.0; 4];
            for k in 0..m {
                for l in 0..m {
                    qn[k * 2 + l] = (0..p).map(|i| q[i] * n[k][i] * n[l][i]).sum();
                }
            }
            let start = obs.len();
            for o in &resolved {
                let r = reward.r_inv(o.class);
                let mut w = [0.0; 3];
                let mut a = 0.0;
                for i in 0..p {
                    w[i] = xn[i] - o.pos[i];
                    a += r[i] * w[i] * w[i];
                }
                let mut b = [0.0; 2];
                let mut c = [0.0; 4];
                for k in 0..m {
                    b[k] = (0..p).map(|i| n[k][i] * r[i] * w[i]).sum();
                    for l in 0..m {
                        c[k * 2 + l] = (0..p).map(|i| r[i] * n[k][i] * n[l][i]).sum();
                    }
                }
                let min_exponent = if m == 1 {
                    a - b[0] * b[0] / c[0]
                } else {
                    let det = c[0] * c[3] - c[1] * c[2];
                    a - (c[3] * b[0] * b[0] - 2.0 * c[1] * b[0] * b[1] + c[0] * b[1] * b[1]) / det
                };
                if min_exponent <= PRUNE_EXPONENT {
                    obs.push(ObsConst {
                        a,
                        b,
                        c,
                        w,
                        class: o.class,
                    });
                }
            }
            stages.push(Stage {
                qn,
                start,
                end: obs.len(),
            });
        }
        Ok(Planner {
            reward: reward.clone(),
            frame,
            nominal: pts,
            p,
            cfg,
            stages,
            obs,
        })
    }

    /// Number of samples `T`.
    pub fn len(&self) -> usize {
        self.nominal.len()
    }

    /// Always false.
    pub fn is_empty(&self) -> bool {
        self.nominal.is_empty()
    }

    /// Normal dimension `m`.
    pub fn normal_dim(&self) -> usize {
        self.cfg.m
    }

    /// The frame along the nominal path.
    pub fn frame(&self) -> &Frame {
        &self.frame
    }

    /// Horizon of step `t`: `min(Tp, T - 1 - t)`.
    pub fn step_horizon(&self, t: usize) -> usize {
        self.cfg.horizon.min(self.len() - 1 - t)
    }

    /// Lower and upper bound of command component `i`.
    pub fn command_bounds(&self, i: usize) -> (f64, f64) {
        (self.cfg.lo[i], self.cfg.hi[i])
    }

    /// Stage cost `c_s(d) = -R(xN_s + N_s d)` with gradient and (optionally) Hessian in `d`.
    #[inline]
    fn stage(&self, s: usize, d: &[f64; 2], g: &mut [f64; 2], h: Option<&mut [f64; 4]>) -> f64 {
        let m = self.cfg.m;
        let st = &self.stages[s];
        let qd = mv(&st.qn, d, m);
        let mut f = 0.0;
        for i in 0..m {
            f += d[i] * qd[i];
            g[i] = 2.0 * qd[i];
        }
        let mut hh = [0.0; 4];
        let want_h = h.is_some();
        if want_h {
            for i in 0..m * 2 {
                hh[i] = 2.0 * st.qn[i];
            }
        }
        for o in &self.obs[st.start..st.end] {
            let cd = mv(&o.c, d, m);
            let mut ex = o.a;
            let mut de = [0.0; 2];
            for i in 0..m {
                ex += 2.0 * o.b[i] * d[i] + d[i] * cd[i];
                de[i] = 2.0 * (o.b[i] + cd[i]);
            }
            let e = (-ex).exp();
            f += e;
            for i in 0..m {
                g[i] -= e * de[i];
            }
            if want_h {
                for i in 0..m {
                    for j in 0..m {
                        hh[i * 2 + j] += e * (de[i] * de[j] - 2.0 * o.c[i * 2 + j]);
                    }
                }
            }
        }
        if let Some(h) = h {
            *h = hh;
        }
        f
    }

    /// Cost of step `t` (`order` 0), plus its gradient in `ws.g` (1) and Hessian in `ws.h` (2).
    fn eval(&self, t: usize, h: usize, dt: &[f64; 2], u: &[f64], ws: &mut Work, order: u8) -> f64 {
        let m = self.cfg.m;
        let (a, b) = (&self.cfg.a, &self.cfg.b);
        let mut d = *dt;
        let mut f = 0.0;
        for k in 0..h {
            let ad = mv(a, &d, m);
            let mut uk = [0.0; 2];
            uk[..m].copy_from_slice(&u[k * m..k * m + m]);
            let bu = mv(b, &uk, m);
            for i in 0..m {
                d[i] = ad[i] + bu[i];
            }
            ws.dk[k] = d;
            let mut gk = [0.0; 2];
            if order >= 2 {
                let mut hk = [0.0; 4];
                f += self.stage(t + k + 1, &d, &mut gk, Some(&mut hk));
                ws.hk[k] = hk;
            } else {
                f += self.stage(t + k + 1, &d, &mut gk, None);
            }
            ws.gk[k] = gk;
        }
        if order == 0 {
            return f;
        }
        // gradient: r_{H-1} = gD_{H-1}, r_i = gD_i + A^T r_{i+1}, g_i = B^T r_i
        let n = h * m;
        let mut r = [0.0; 2];
        for i in (0..h).rev() {
            let ar = mtv(a, &r, m);
            for l in 0..m {
                r[l] = ws.gk[i][l] + ar[l];
            }
            let gi = mtv(b, &r, m);
            ws.g[i * m..i * m + m].copy_from_slice(&gi[..m]);
        }
        if order < 2 {
            return f;
        }
        // Hessian: S_{H-1} = G_{H-1}, S_j = G_j + A^T S_{j+1} A;
        // H_ij (i <= j) = B^T (A^T)^{j-i} S_j B.
        let mut s = [0.0; 4];
        for j in (0..h).rev() {
            let asa = mtm(a, &mm(&s, a, m), m);
            for l in 0..4 {
                s[l] = ws.hk[j][l] + asa[l];
            }
            ws.sk[j] = s;
        }
        for j in 0..h {
            let mut w = mm(&ws.sk[j], b, m); // (A^T)^{j-i} S_j B, starting at i = j
            for i in (0..=j).rev() {
                let blk = mtm(b, &w, m);
                for k in 0..m {
                    for l in 0..m {
                        let v = blk[k * 2 + l];
                        ws.h[(i * m + k) * n + (j * m + l)] = v;
                        ws.h[(j * m + l) * n + (i * m + k)] = v;
                    }
                }
                w = mtm(a, &w, m);
            }
        }
        f
    }

    /// Cost `J(U)` of step `t` from offset `d_t` (for checks; `u` has `H m` entries).
    pub fn step_cost(&self, t: usize, d_t: &[f64], u: &[f64]) -> Result<f64> {
        let (h, dt) = self.check_step(t, d_t, u)?;
        let mut ws = Work::new(h * self.cfg.m, h);
        Ok(self.eval(t, h, &dt, u, &mut ws, 0))
    }

    /// Gradient of `J` in `U` at step `t`.
    pub fn step_gradient(&self, t: usize, d_t: &[f64], u: &[f64]) -> Result<Vec<f64>> {
        let (h, dt) = self.check_step(t, d_t, u)?;
        let n = h * self.cfg.m;
        let mut ws = Work::new(n, h);
        self.eval(t, h, &dt, u, &mut ws, 1);
        Ok(ws.g[..n].to_vec())
    }

    /// Hessian of `J` in `U` at step `t` (`n x n`).
    pub fn step_hessian(&self, t: usize, d_t: &[f64], u: &[f64]) -> Result<DMatrix<f64>> {
        let (h, dt) = self.check_step(t, d_t, u)?;
        let n = h * self.cfg.m;
        let mut ws = Work::new(n, h);
        self.eval(t, h, &dt, u, &mut ws, 2);
        Ok(DMatrix::from_row_slice(n, n, &ws.h[..n * n]))
    }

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

    fn check_step(&self, t: usize, d_t: &[f64], u: &[f64]) -> Result<(usize, [f64; 2])> {
        let m = self.cfg.m;
        if t + 1 >= self.len() {
            return Err(LfdError::invalid(
                "t",
                format!("steps run from 0 to T - 2 = {}", self.len() - 2),
            ));
        }
        let h = self.step_horizon(t);
        if d_t.len() != m {
            return Err(LfdError::shape(
                "d_t",
                format!("({m},)"),
                format!("({},)", d_t.len()),
            ));
        }
        if u.len() != h * m {
            return Err(LfdError::shape(
                "u",
                format!("({},) = horizon * m", h * m),
                format!("({},)", u.len()),
            ));
        }
        check_finite("d_t", d_t)?;
        check_finite("u", u)?;
        let mut dt = [0.0; 2];
        dt[..m].copy_from_slice(d_t);
        Ok((h, dt))
    }

    #[inline]
    fn bounds(&self, i: usize) -> (f64, f64) {
        let c = i % self.cfg.m;
        (self.cfg.lo[c], self.cfg.hi[c])
    }

    fn projected_gradient(&self, u: &[f64], g: &[f64]) -> f64 {
        let mut pg = 0.0f64;
        for i in 0..u.len() {
            let (lo, hi) = self.bounds(i);
            let v = (u[i] - (u[i] - g[i]).clamp(lo, hi)).abs();
            pg = pg.max(v);
        }
        pg
    }

    /// Solves one step in place: returns (iterations, converged, projected gradient).
    fn solve(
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
                    && self.escape(t, h, dt, u, ws, f)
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
                    if cholesky(&mut ws.hff[..nf * nf], nf) {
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
    fn escape(
        &self,
        t: usize,
        h: usize,
        dt: &[f64; 2],
        u: &mut [f64],
        ws: &mut Work,
        f: f64,
    ) -> bool {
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
            return false;
        }
        for (a, &i) in ws.free.iter().enumerate() {
            for (b, &j) in ws.free.iter().enumerate() {
                ws.hff[a * nf + b] = ws.h[i * n + j];
            }
        }
        if cholesky(&mut ws.hff[..nf * nf], nf) {
            return false;
        }
        let hff = DMatrix::from_fn(nf, nf, |a, b| ws.h[ws.free[a] * n + ws.free[b]]);
        let eig = hff.symmetric_eigen();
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
            return false;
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
                return true;
            }
            alpha *= 0.5;
        }
        false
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

    /// The closed-loop plan.
    pub fn run(&self) -> Result<Plan> {
        Ok(self.run_inner(false, None, &crate::error::never)?.0)
    }

    /// [`Planner::run`] with a cancellation hook, polled once per MPC step.
    pub fn run_with_cancel(&self, cancel: crate::error::Cancel<'_>) -> Result<Plan> {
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
    pub fn run_with_sensitivity(&self) -> Result<(Plan, PathSensitivity)> {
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
                // warm start: drop the first command, repeat the last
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
        };
        let sens = want_sens.then_some(PathSensitivity {
            p,
            n_theta,
            data: sens,
        });
        Ok((plan, sens))
    }

    /// `d grad_D c_s / dtheta` at offset `d` (`m x n_theta`, row-major into `out`).
    fn stage_mixed(&self, s: usize, d: &[f64; 2], out: &mut [f64]) {
        let m = self.cfg.m;
        let p = self.p;
        let nt = self.reward.n_theta();
        out.iter_mut().for_each(|v| *v = 0.0);
        let cols = self.frame.columns(s);
        let q = self.reward.q();
        // N d
        let mut nd = [0.0; 3];
        for (i, v) in nd.iter_mut().enumerate().take(p) {
            *v = (0..m).map(|l| cols[l][i] * d[l]).sum();
        }
        for i in 0..p {
            // column log q_i: 2 q_i (N d)_i N[i, :]^T
            for l in 0..m {
                out[l * nt + i] += 2.0 * q[i] * nd[i] * cols[l][i];
            }
        }
        let st = &self.stages[s];
        for o in &self.obs[st.start..st.end] {
            let r = self.reward.r_inv(o.class);
            let mut delta = [0.0; 3];
            let mut rd = [0.0; 3];
            let mut ex = 0.0;
            for i in 0..p {
                delta[i] = o.w[i] + nd[i];
                rd[i] = r[i] * delta[i];
                ex += delta[i] * rd[i];
            }
            let e = (-ex).exp();
            // N^T Rinv delta
            let mut nrd = [0.0; 2];
            for (l, v) in nrd.iter_mut().enumerate().take(m) {
                *v = (0..p).map(|i| cols[l][i] * rd[i]).sum();
            }
            let base = p * (1 + o.class);
            for i in 0..p {
                // 2 e r_i delta_i (delta_i N^T Rinv delta - N[i, :]^T)
                let s2 = 2.0 * e * rd[i];
                for l in 0..m {
                    out[l * nt + base + i] += s2 * (delta[i] * nrd[l] - cols[l][i]);
                }
            }
        }
    }

    /// Implicit differentiation of step `t`'s optimum; updates `dd = dd_t/dtheta` (`m x P`,
    /// row-major) to `dd_{t+1}/dtheta`.
    #[allow(clippy::too_many_arguments)]
    fn step_sensitivity(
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
            self.stage_mixed(t + k + 1, &ws.dk[k], &mut sw.mixed);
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

/// Scratch buffers of the sensitivity pass.
#[derive(Debug, Clone)]
struct SensWork {
    mixed: Vec<f64>,
    delta: Vec<f64>,
    rhs: Vec<f64>,
}

impl SensWork {
    fn new(n_max: usize, _h_max: usize, nt: usize) -> Self {
        SensWork {
            mixed: vec![0.0; 2 * nt],
            delta: vec![0.0; n_max * nt],
            rhs: vec![0.0; n_max * nt],
        }
    }
}

/// The closed-loop MPC path around `nominal` (`T x p`) in the environment `obstacles`.
/// The work of planning a `t_len`-sample nominal around `n_obstacles` obstacles, in units of
/// about 0.1 us: steps times the horizon's Newton system (`h^2`) times the reward's terms, times
/// the Newton iterations a step may take (`max_iter`; a few in practice) / 1000. The bindings use
/// it to decide whether a call is long enough to watch for Ctrl-C.
pub fn plan_work(t_len: usize, n_obstacles: usize, params: &MpcParams) -> usize {
    let h = params.horizon().min(t_len);
    t_len
        .saturating_mul(h.saturating_mul(h))
        .saturating_mul(1 + n_obstacles)
        .saturating_mul(params.max_iter())
        / 1000
}

pub fn plan(
    nominal: &DMatrix<f64>,
    obstacles: &[Obstacle],
    reward: &Reward,
    params: &MpcParams,
) -> Result<Plan> {
    Planner::new(nominal, obstacles, reward, params)?.run()
}

/// [`plan`] with a cancellation hook, polled once per MPC step.
pub fn plan_with_cancel(
    nominal: &DMatrix<f64>,
    obstacles: &[Obstacle],
    reward: &Reward,
    params: &MpcParams,
    cancel: crate::error::Cancel<'_>,
) -> Result<Plan> {
    Planner::new(nominal, obstacles, reward, params)?.run_with_cancel(cancel)
}

/// Plans for many environments in parallel (rayon; `n_threads = None`: the global pool).
/// `nominals` holds one path shared by all environments or one per environment. Results are in
/// the order of `environments`; the first failing environment (in that order) gives the error.
pub fn plan_batch(
    nominals: &[DMatrix<f64>],
    environments: &[Vec<Obstacle>],
    reward: &Reward,
    params: &MpcParams,
    n_threads: Option<usize>,
) -> Result<Vec<Plan>> {
    plan_batch_with_cancel(
        nominals,
        environments,
        reward,
        params,
        n_threads,
        &crate::error::never,
    )
}

/// [`plan_batch`] with a cancellation hook, polled once per MPC step by every plan.
pub fn plan_batch_with_cancel(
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
    let results: Vec<Result<Plan>> = crate::linalg::with_threads(n_threads, || {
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
                plan_with_cancel(nom, env, reward, params, cancel).map_err(|e| match e {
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

#[cfg(test)]
mod tests {
    use super::*;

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
        let plan = plan(&nom, &[], &marker(), &MpcParams::default()).unwrap();
        assert!(plan.offsets.iter().all(|&v| v == 0.0));
        assert_eq!(plan.path, nom);
        assert!(plan.converged.iter().all(|&c| c));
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
            let t = 10;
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
                let fd = (pl.step_cost(t, &dt, &a).unwrap() - pl.step_cost(t, &dt, &b).unwrap())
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
