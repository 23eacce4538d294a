//! `params`: the MPC's settings, validated once.
//!
//! [`MpcParams`] holds the prediction horizon `1 <= Tp <= MAX_HORIZON`, the offset dynamics
//! `d_{t+1} = A d_t + B u_t` ([`Dynamics`]: the first-order lag `A = a I`, `B = (1 - a) I` with
//! `0 <= a < 1`, or user matrices with spectral radius `rho(A) < 1` and `B` invertible), the
//! command bound `|u_i| <= u_max`, the offset bounds `d_min < 0 < d_max` (lag dynamics only),
//! the per-step iteration cap and tolerance and the [`StepSolver`]. Every `with_*` setter checks
//! its value; a model file's `params.mpc` deserialises through the same setters
//! ([`MpcParamsRepr`], the serde mirror), so a file holds nothing a builder would refuse.
//!
//! At planning time [`MpcParams::check`] resolves the settings for the path's normal dimension
//! `m = p - 1` into the planner's fixed-size form: `A`, `B` (`m x m`, stride 2) and the command
//! box `[max(-u_max, d_min), min(u_max, d_max)]`, which with the lag keeps every offset inside
//! the walls exactly (each offset is a convex combination of the previous one and the command).

// Index loops over small fixed-size arrays mirror the formulas in the module docs.
#![allow(clippy::needless_range_loop)]
use crate::error::{check_finite, LfdError, Result};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// The largest prediction horizon accepted by [`MpcParams::with_horizon`].
pub const MAX_HORIZON: usize = 1000;

/// How each step's box-constrained problem is solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum StepSolver {
    /// Projected Newton with the exact Hessian (default).
    ProjectedNewton,
    /// argmin's L-BFGS (More-Thuente) on the unconstrained problem, then projection and
    /// projected-Newton refinement.
    Lbfgs,
}

impl StepSolver {
    /// The solver of an option string: `"newton"` or `"lbfgs"` (errors name `solver`).
    pub fn from_name(name: &str) -> Result<Self> {
        match name {
            "newton" => Ok(StepSolver::ProjectedNewton),
            "lbfgs" => Ok(StepSolver::Lbfgs),
            other => Err(LfdError::invalid(
                "solver",
                format!("expected \"newton\" or \"lbfgs\", got {other:?}"),
            )),
        }
    }

    /// The option string of the solver (inverse of [`StepSolver::from_name`]).
    pub fn name(self) -> &'static str {
        match self {
            StepSolver::ProjectedNewton => "newton",
            StepSolver::Lbfgs => "lbfgs",
        }
    }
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
        crate::error::check_at_most("horizon", horizon, MAX_HORIZON)?;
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
    /// Offset bounds.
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
    pub(super) fn check(&self, m: usize) -> Result<Checked> {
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

/// The settings resolved for one path: `A`, `B` (stride 2), the command box, the rest as is.
#[derive(Debug, Clone)]
pub(crate) struct Checked {
    pub(crate) m: usize,
    pub(crate) a: [f64; 4],
    pub(crate) b: [f64; 4],
    pub(crate) lo: [f64; 2],
    pub(crate) hi: [f64; 2],
    pub(crate) horizon: usize,
    pub(crate) max_iter: usize,
    pub(crate) tol: f64,
    pub(crate) solver: StepSolver,
}
