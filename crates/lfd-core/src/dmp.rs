//! `dmp`: discrete Dynamic Movement Primitives, the imitate tier.
//!
//! A DMP carries a demonstrated path to a new start, goal and duration. For every dimension
//! `d` (the dimensions are independent, coupled only through the shared phase):
//!
//! ```text
//! canonical system   tau * ds/dt = -alpha_s * s,           s(0) = 1
//! transformation     tau * dz/dt = alpha_z * (beta_z * (g - y) - z) + h(s),   tau * dy/dt = z
//! forcing            F(s) = s * sum_i psi_i(s) w_i / sum_i psi_i(s),   psi_i(s) = exp(-h_i (s - c_i)^2)
//! ```
//!
//! with `h(s)` chosen by the [`Formulation`]:
//!
//! * [`Formulation::Ijspeert2002`] (`"2002"`, the paper's): `h(s) = F(s) * (g - y0)`;
//! * [`Formulation::Pastor2013`] (`"2013"`, Pastor et al. 2009 / Ijspeert et al. 2013 with the
//!   goal-shift term): `h(s) = F(s) - alpha_z * beta_z * (g - y0) * s`, well behaved when the goal
//!   moves close to the start;
//! * [`Formulation::Plain`] (`"plain"`, movement_primitives' default): `h(s) = F(s)`;
//! * [`Formulation::Invariant`] (`"invariant"`): `h(s) = A F(s)` with the similarity `A = s R`
//!   ([`similarity`]) that maps the demonstrated start-to-goal vector `g - y0` to the new one
//!   `g' - y0'`: `s = |g' - y0'| / |g - y0|` and `R` the minimal rotation between the two
//!   directions (the rotation in the plane they span; in 2-D simply the rotation, in 3-D the one
//!   about `(g - y0) x (g' - y0')`; in 1-D `A = (g' - y0') / (g - y0)`, the 2002 form). The
//!   forcing is learnt unscaled (as `plain`). Unlike the 2002 form it does not depend on each
//!   coordinate's amplitude, so start and goal level in a coordinate are harmless. A demo with
//!   `|g - y0| <= 1e-6` times its extent has `A = I` (all of `degenerate()` set).
//!
//! **Images of the learnt rollout.** The transformation system is linear, so with
//! `y = y0' + A u`: for `A = D = diag((g' - y0') / (g - y0))` (2002, 1 in degenerate dimensions)
//! or `A = s R` (invariant), a rollout to `(y0', g')` started with velocity `A v0` is exactly
//! `y0' + A (y - y0)` where `y` is the rollout to `(y0, g)` started with `v0`. The learnt start
//! velocity carried so ([`Dmp::transformed_start_velocity`], `RolloutSpec::learnt_start_velocity`)
//! makes every rollout start as the demonstration does; `2013` and `plain` keep `v0` unchanged
//! (they commute with translations of start and goal, and have no other exact image).
//!
//! **Reaching the goal** (`reach_goal`, default on). Integrated for the duration `tau`, a DMP stops
//! short of its goal (its phase is still `0.01` and the learnt forcing is not exact). With
//! `e = g - y(tau)` the end error of the integration, the rollout returned is
//! `y(t) + sigma(t) e` (and `sigma' e`, `sigma'' e` added to the velocity and acceleration), with
//! `sigma = 0` on the first half of the movement, the quintic `10 x^3 - 15 x^4 + 6 x^5` of
//! `x = (t - tau/2) / (tau/2)` on the second half, and past `tau`
//! `(1 + a x + a^2 x^2 / 2) exp(-a x)`, `x = (t - tau) / tau`, `a = alpha_z / 2` (C2 at `tau/2`
//! and `tau`). The forcing term is switched off past `tau` with the same factor, so the system
//! settles at `g` with its own critically damped rate. The rollout is therefore at `g` at
//! `t = tau` to round-off; the shape changes by at most `|e|` (a few 1e-4 of the extent), the first
//! half not at all. `e` is transformed like the path (`A e`), so the images above stay exact.
//! When the output grid does not hold `t = tau` a probe rollout on the default grid gives `e`.
//!
//! **The end of the demonstration** (`rest_at_end`, default off): the finite-difference
//! velocity and acceleration at the last sample are kept (one-sided). A demonstration that arrives
//! moving (a GMR nominal path, LASA demos) is then fitted as it is; with `rest_at_end` (as
//! movement_primitives and pydmps do, and as models saved before the option existed were fitted)
//! they are set to zero and the rollout lags the demonstration over its last samples.
//!
//! The phase is integrated in closed form, `s(t) = exp(-alpha_s t / tau)`. Centres `c_i` are the
//! phases of `n_basis` equally spaced times in `[0, tau]`; widths follow from `overlap` (each
//! Gaussian has the value `overlap` at its neighbour's centre) unless given.
//!
//! **Learning** ([`Dmp::fit`]): the target forcing `tau^2 ydd - alpha_z (beta_z (g - y) - tau yd)`
//! (plus `alpha_z beta_z (g - y0) s` for 2013, divided by `g - y0` for 2002) is fitted by locally
//! weighted regression ([`Regression::Lwr`], Schaal et al. 2002) or by global ridge least squares
//! on the normalised features ([`Regression::LeastSquares`], as movement_primitives does).
//! Velocities and accelerations default to finite differences (central inside, one-sided at the
//! ends, like `numpy.gradient`), the final ones set to zero only with `rest_at_end`.
//!
//! **The 2002 form when `g == y0`**: a dimension whose demonstrated amplitude `|g - y0|` is at most
//! `1e-6` times the path's extent (its largest per-dimension range) is *degenerate*: its forcing is
//! learnt and applied unscaled (factor 1 instead of `g - y0`), so the demonstrated excursion is
//! reproduced as is in that dimension (translated with the start) instead of dividing by zero.
//! A new goal equal to the new start in a non-degenerate dimension gives a zero forcing term
//! there (the dimension moves straight to its goal), as the 2002 definition says.
//!
//! **Rollout** ([`Dmp::rollout`]): Euler (semi-implicit, the phase taken at the end of each
//! sub-step, like pydmps and movement_primitives) or classical RK4, with `substeps` equal
//! sub-steps per output step (more when the output step is coarse, so that the step stays below
//! `tau / 50` with the default gains). [`Integrator::Rk4Mp`] reproduces movement_primitives' RK4 step
//! exactly, including its evaluation of the forcing term one step late (at `t_{k+1}`,
//! `t_{k+1} + h/2`, `t_{k+1} + h` for the step from `t_k` to `t_{k+1}`); it exists for parity only.
//! Many rollouts sharing a duration and step share one forcing profile and run in parallel
//! ([`Dmp::rollout_batch`]).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::{LfdError, Result};

/// Basis activations whose exponent exceeds the smallest one by more than this contribute less
/// than `exp(-40) ~ 4e-18` relative to the largest and are skipped.
const EXP_CUTOFF: f64 = 40.0;

/// A 2002 dimension is degenerate when `|g - y0| <= DEGENERATE_AMPLITUDE * extent`.
pub const DEGENERATE_AMPLITUDE: f64 = 1e-6;

/// Rollouts of a batch integrated together as interleaved lanes.
const CHUNK: usize = 8;

/// Largest number of integration sub-steps of one rollout (guards against absurd allocations).
pub const MAX_TOTAL_SUBSTEPS: usize = 100_000_000;

/// Which transformation system (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Formulation {
    /// Ijspeert, Nakanishi and Schaal 2002: the forcing term scaled by `g - y0` (the paper's).
    #[serde(rename = "2002")]
    Ijspeert2002,
    /// Pastor et al. 2009 / Ijspeert et al. 2013: unscaled forcing and the `-alpha_z beta_z (g - y0) s` term.
    #[serde(rename = "2013")]
    Pastor2013,
    /// Unscaled forcing, no goal-shift term (movement_primitives with `smooth_scaling=False`).
    #[serde(rename = "plain")]
    Plain,
    /// Frame-invariant: the forcing vector transformed by the rotation and uniform scale `s R`
    /// that maps the demonstrated start-to-goal vector to the new one.
    #[serde(rename = "invariant")]
    Invariant,
}

impl Formulation {
    /// Parses `"2002"`, `"2013"`, `"plain"` or `"invariant"`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "2002" => Ok(Formulation::Ijspeert2002),
            "2013" => Ok(Formulation::Pastor2013),
            "plain" => Ok(Formulation::Plain),
            "invariant" => Ok(Formulation::Invariant),
            _ => Err(LfdError::invalid(
                "formulation",
                format!("must be \"2013\", \"2002\", \"plain\" or \"invariant\", got {s:?}"),
            )),
        }
    }

    /// The name accepted by [`Formulation::parse`].
    pub fn as_str(&self) -> &'static str {
        match self {
            Formulation::Ijspeert2002 => "2002",
            Formulation::Pastor2013 => "2013",
            Formulation::Plain => "plain",
            Formulation::Invariant => "invariant",
        }
    }
}

/// How the transformation system is integrated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Integrator {
    /// Semi-implicit Euler: `v += h a(t + h)`, then `y += h v`.
    #[serde(rename = "euler")]
    Euler,
    /// Classical fourth-order Runge-Kutta.
    #[serde(rename = "rk4")]
    Rk4,
    /// movement_primitives' RK4 step (forcing evaluated one step late); for parity only.
    #[serde(rename = "rk4-mp")]
    Rk4Mp,
}

impl Integrator {
    /// Parses `"euler"`, `"rk4"` or `"rk4-mp"`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "euler" => Ok(Integrator::Euler),
            "rk4" => Ok(Integrator::Rk4),
            "rk4-mp" => Ok(Integrator::Rk4Mp),
            _ => Err(LfdError::invalid(
                "integrator",
                format!("must be \"euler\", \"rk4\" or \"rk4-mp\", got {s:?}"),
            )),
        }
    }

    /// The name accepted by [`Integrator::parse`].
    pub fn as_str(&self) -> &'static str {
        match self {
            Integrator::Euler => "euler",
            Integrator::Rk4 => "rk4",
            Integrator::Rk4Mp => "rk4-mp",
        }
    }
}

/// How the weights are learnt.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Regression {
    /// Locally weighted regression: each weight its own weighted fit,
    /// `w_i = sum_k psi_i s_k f_k / (sum_k psi_i s_k^2 + ridge)`.
    #[serde(rename = "lwr")]
    Lwr,
    /// Global ridge least squares on the normalised features:
    /// `w = (X^T X + ridge I)^-1 X^T f` (pseudo-inverse when singular).
    #[serde(rename = "ls")]
    LeastSquares,
}

impl Regression {
    /// Parses `"lwr"` or `"ls"`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "lwr" => Ok(Regression::Lwr),
            "ls" => Ok(Regression::LeastSquares),
            _ => Err(LfdError::invalid(
                "regression",
                format!("must be \"lwr\" or \"ls\", got {s:?}"),
            )),
        }
    }

    /// The name accepted by [`Regression::parse`].
    pub fn as_str(&self) -> &'static str {
        match self {
            Regression::Lwr => "lwr",
            Regression::LeastSquares => "ls",
        }
    }
}

/// Validated DMP hyper-parameters. Build with [`DmpParams::default`] or [`DmpParams::new`] and
/// the `with_*` setters; every setter checks its value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DmpParams {
    n_basis: usize,
    formulation: Formulation,
    alpha_z: f64,
    beta_z: f64,
    alpha_s: f64,
    overlap: f64,
    widths: Option<Vec<f64>>,
    integrator: Integrator,
    substeps: usize,
    regression: Regression,
    ridge: f64,
    /// Blend the end error of the integration out over the movement (see the module docs).
    /// Absent in files written before it existed: on.
    #[serde(default = "default_true")]
    reach_goal: bool,
    /// Set the demonstration's final velocity and acceleration to zero when fitting.
    /// Absent in files written before it existed: on (those models were fitted so).
    #[serde(default = "default_true")]
    rest_at_end: bool,
}

fn default_true() -> bool {
    true
}

impl Default for DmpParams {
    /// The defaults: `n_basis = 100`, `formulation = 2013`, `alpha_z = 25`,
    /// `beta_z = alpha_z / 4 = 6.25` (critically damped), `alpha_s = -ln(0.01)` (the phase falls to
    /// 0.01 at the end of the movement), `overlap = 0.5`, widths from the overlap,
    /// `integrator = rk4`, `substeps = 1`, `regression = ls`, `ridge = 1e-6`, `reach_goal = true`,
    /// `rest_at_end = false`.
    fn default() -> Self {
        DmpParams {
            n_basis: 100,
            formulation: Formulation::Pastor2013,
            alpha_z: 25.0,
            beta_z: 6.25,
            alpha_s: -(0.01f64.ln()),
            overlap: 0.5,
            widths: None,
            integrator: Integrator::Rk4,
            substeps: 1,
            regression: Regression::LeastSquares,
            ridge: 1e-6,
            reach_goal: true,
            rest_at_end: false,
        }
    }
}

fn positive(name: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(LfdError::invalid(
            name,
            format!("must be a finite number > 0, got {v}"),
        ))
    }
}

impl DmpParams {
    /// The defaults with `n_basis` basis functions.
    pub fn new(n_basis: usize) -> Result<Self> {
        DmpParams::default().with_n_basis(n_basis)
    }

    /// Number of Gaussian basis functions per dimension (>= 1). Resets explicit widths whose
    /// length no longer matches.
    pub fn with_n_basis(mut self, n_basis: usize) -> Result<Self> {
        crate::error::check_at_least("n_basis", n_basis, 1)?;
        if n_basis > 100_000 {
            return Err(LfdError::invalid(
                "n_basis",
                format!("must be at most 100000, got {n_basis}"),
            ));
        }
        if self.widths.as_ref().is_some_and(|w| w.len() != n_basis) {
            self.widths = None;
        }
        self.n_basis = n_basis;
        Ok(self)
    }

    /// The transformation system.
    pub fn with_formulation(mut self, f: Formulation) -> Self {
        self.formulation = f;
        self
    }

    /// Spring gain `alpha_z > 0`.
    pub fn with_alpha_z(mut self, v: f64) -> Result<Self> {
        self.alpha_z = positive("alpha_z", v)?;
        Ok(self)
    }

    /// Damping ratio gain `beta_z > 0` (`alpha_z / 4` is critically damped).
    pub fn with_beta_z(mut self, v: f64) -> Result<Self> {
        self.beta_z = positive("beta_z", v)?;
        Ok(self)
    }

    /// Phase decay `alpha_s > 0`: `s(tau) = exp(-alpha_s)`.
    pub fn with_alpha_s(mut self, v: f64) -> Result<Self> {
        self.alpha_s = positive("alpha_s", v)?;
        Ok(self)
    }

    /// Value in `(0, 1)` each Gaussian takes at its neighbour's centre (sets the widths
    /// `h_i = -ln(overlap) / (c_{i+1} - c_i)^2`, the last one copying its neighbour's).
    pub fn with_overlap(mut self, v: f64) -> Result<Self> {
        if !(v.is_finite() && v > 0.0 && v < 1.0) {
            return Err(LfdError::invalid(
                "overlap",
                format!("must lie strictly between 0 and 1, got {v}"),
            ));
        }
        self.overlap = v;
        Ok(self)
    }

    /// Explicit widths `h_i > 0` (one per basis function), or `None` for widths from `overlap`.
    pub fn with_widths(mut self, widths: Option<Vec<f64>>) -> Result<Self> {
        if let Some(w) = &widths {
            if w.len() != self.n_basis {
                return Err(LfdError::shape(
                    "widths",
                    format!("({},)", self.n_basis),
                    format!("({},)", w.len()),
                ));
            }
            if w.iter().any(|&h| !(h.is_finite() && h > 0.0)) {
                return Err(LfdError::invalid(
                    "widths",
                    "every width must be a finite number > 0",
                ));
            }
        }
        self.widths = widths;
        Ok(self)
    }

    /// The integration scheme.
    pub fn with_integrator(mut self, i: Integrator) -> Self {
        self.integrator = i;
        self
    }

    /// Minimum integration sub-steps per output step (>= 1; `euler` / `rk4` take more when the
    /// output step is coarse, see `Dmp::rollout`).
    pub fn with_substeps(mut self, n: usize) -> Result<Self> {
        crate::error::check_at_least("substeps", n, 1)?;
        self.substeps = n;
        Ok(self)
    }

    /// The regression method.
    pub fn with_regression(mut self, r: Regression) -> Self {
        self.regression = r;
        self
    }

    /// Ridge (Tikhonov) coefficient `>= 0`.
    pub fn with_ridge(mut self, v: f64) -> Result<Self> {
        if !(v.is_finite() && v >= 0.0) {
            return Err(LfdError::invalid(
                "ridge",
                format!("must be a finite number >= 0, got {v}"),
            ));
        }
        self.ridge = v;
        Ok(self)
    }

    /// Whether rollouts blend their end error out so that they end at the goal (see the module
    /// docs, "Reaching the goal").
    pub fn with_reach_goal(mut self, on: bool) -> Self {
        self.reach_goal = on;
        self
    }

    /// Whether [`Dmp::fit`] sets the final velocity and acceleration of the finite differences to
    /// zero (as movement_primitives and pydmps do) instead of keeping the one-sided differences:
    /// a demonstration that arrives moving (a GMR nominal path, LASA demos) is then fitted as if
    /// it stopped in its last sample, and the rollout lags it at the end.
    pub fn with_rest_at_end(mut self, on: bool) -> Self {
        self.rest_at_end = on;
        self
    }

    /// Re-checks every field (used after deserialisation).
    pub fn validate(&self) -> Result<()> {
        let p = DmpParams::default()
            .with_n_basis(self.n_basis)?
            .with_alpha_z(self.alpha_z)?
            .with_beta_z(self.beta_z)?
            .with_alpha_s(self.alpha_s)?
            .with_overlap(self.overlap)?
            .with_widths(self.widths.clone())?
            .with_substeps(self.substeps)?
            .with_ridge(self.ridge)?;
        let _ = p;
        Ok(())
    }

    /// Number of basis functions.
    pub fn n_basis(&self) -> usize {
        self.n_basis
    }
    /// The transformation system.
    pub fn formulation(&self) -> Formulation {
        self.formulation
    }
    /// Spring gain.
    pub fn alpha_z(&self) -> f64 {
        self.alpha_z
    }
    /// Damper gain.
    pub fn beta_z(&self) -> f64 {
        self.beta_z
    }
    /// Phase decay.
    pub fn alpha_s(&self) -> f64 {
        self.alpha_s
    }
    /// Neighbour overlap of the Gaussians.
    pub fn overlap(&self) -> f64 {
        self.overlap
    }
    /// Explicit widths, if any.
    pub fn widths(&self) -> Option<&[f64]> {
        self.widths.as_deref()
    }
    /// The integrator.
    pub fn integrator(&self) -> Integrator {
        self.integrator
    }
    /// Sub-steps per output step.
    pub fn substeps(&self) -> usize {
        self.substeps
    }
    /// The regression method.
    pub fn regression(&self) -> Regression {
        self.regression
    }
    /// Ridge coefficient.
    pub fn ridge(&self) -> f64 {
        self.ridge
    }
    /// Whether rollouts are corrected to end at the goal.
    pub fn reach_goal(&self) -> bool {
        self.reach_goal
    }
    /// Whether the fit zeroes the final velocity and acceleration.
    pub fn rest_at_end(&self) -> bool {
        self.rest_at_end
    }

    /// Basis centres `c_i = exp(-alpha_s i / (n - 1))` (`[1]` for one basis function).
    pub fn centers(&self) -> Vec<f64> {
        let n = self.n_basis;
        if n == 1 {
            return vec![1.0];
        }
        (0..n)
            .map(|i| (-self.alpha_s * i as f64 / (n - 1) as f64).exp())
            .collect()
    }

    /// Basis widths: the explicit ones, or from `overlap` (1 for a single basis function, whose
    /// normalised activation is 1 whatever its width).
    pub fn basis_widths(&self) -> Vec<f64> {
        if let Some(w) = &self.widths {
            return w.clone();
        }
        let c = self.centers();
        let n = c.len();
        if n == 1 {
            return vec![1.0];
        }
        let lo = -self.overlap.ln();
        let mut h: Vec<f64> = (0..n - 1).map(|i| lo / (c[i + 1] - c[i]).powi(2)).collect();
        h.push(h[n - 2]);
        h
    }
}

/// Gaussian basis functions in phase, evaluated normalised and truncated (see [`EXP_CUTOFF`]).
#[derive(Debug, Clone)]
struct Basis {
    c: Vec<f64>,
    h: Vec<f64>,
}

impl Basis {
    /// Writes `psi_i(s) / sum_j psi_j(s)` into `out[lo..hi]` and returns that index range, which
    /// holds every non-negligible activation (the rest of `out` is left as it was: callers read
    /// only `lo..hi`). Stable for any widths: the
    /// exponents are shifted by their minimum (log-sum-exp).
    #[allow(clippy::needless_range_loop)]
    fn normalised(&self, s: f64, e: &mut [f64], out: &mut [f64]) -> (usize, usize) {
        let n = self.c.len();
        // Exponents (a vectorisable loop), then their minimum.
        for ((ei, &c), &h) in e.iter_mut().zip(&self.c).zip(&self.h) {
            let d = s - c;
            *ei = h * d * d;
        }
        let emin = e[..n].iter().cloned().fold(f64::INFINITY, f64::min);
        if !emin.is_finite() {
            // s so far from every centre that every exponent overflows: the nearest basis
            // function (in h_i (s - c_i)^2, compared without squaring) takes all the weight.
            let near = (0..n)
                .map(|i| (i, self.h[i].sqrt() * (s - self.c[i]).abs()))
                .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a })
                .0;
            out[near] = 1.0;
            return (near, near + 1);
        }
        // The contiguous index range holding every activation within the cut-off.
        let lim = emin + EXP_CUTOFF;
        let lo = e[..n].iter().position(|&v| v <= lim).unwrap_or(0);
        let hi = n - e[..n].iter().rev().position(|&v| v <= lim).unwrap_or(0);
        // Inside the range a few activations may still lie beyond the cut-off (explicit
        // widths): they are set to zero like those outside it. No reduction in this loop, so
        // that it vectorises.
        for (o, &ei) in out[lo..hi].iter_mut().zip(&e[lo..hi]) {
            let x = ei - emin;
            *o = if x <= EXP_CUTOFF { exp_neg(x) } else { 0.0 };
        }
        let sum: f64 = out[lo..hi].iter().sum();
        let inv = 1.0 / sum;
        for v in &mut out[lo..hi] {
            *v *= inv;
        }
        (lo, hi)
    }
}

/// `exp(-x)` for `x >= 0` (NaN is not expected), branch-free and vectorisable: `x = k ln2 + r` with `|r| <= ln2 / 2`
/// (Cody-Waite split of ln 2), `exp(-r)` by its Taylor polynomial of degree 13 (truncation error
/// below `3e-18`), scaled by `2^-k` through the exponent bits. Relative error a few ulp;
/// arguments above 700 give 0 (the true value is below 1e-304).
#[inline(always)]
fn exp_neg(x: f64) -> f64 {
    // ln 2 split into a high part with a short mantissa (so that k * LN2_HI is exact) and the rest.
    let ln2_hi = f64::from_bits(0x3fe6_2e42_fee0_0000);
    let ln2_lo = f64::from_bits(0x3dea_39ef_3579_3c76);
    const INV_LN2: f64 = std::f64::consts::LOG2_E;
    // Round-to-nearest by the 1.5 * 2^52 trick (no libm call, vectorisable); the integer k
    // is read from the low bits of the shifted sum.
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    let big = x > 700.0;
    let x = if big { 700.0 } else { x };
    let shifted = x * INV_LN2 + MAGIC;
    let k = shifted - MAGIC;
    let k_int = shifted.to_bits().wrapping_sub(MAGIC.to_bits());
    let r = (x - k * ln2_hi) - k * ln2_lo; // |r| <= ~0.347
    let r = -r;
    // Horner form of sum_{j <= 13} r^j / j!
    let mut p = 1.0 / 6_227_020_800.0;
    p = p * r + 1.0 / 479_001_600.0;
    p = p * r + 1.0 / 39_916_800.0;
    p = p * r + 1.0 / 3_628_800.0;
    p = p * r + 1.0 / 362_880.0;
    p = p * r + 1.0 / 40_320.0;
    p = p * r + 1.0 / 5_040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    p = p * r + 1.0;
    p = p * r + 1.0;
    let scale = f64::from_bits(1023u64.wrapping_sub(k_int) << 52);
    if big {
        0.0
    } else {
        p * scale
    }
}

/// Rollouts poll their cancellation hook every this many output steps.
pub const CANCEL_STEPS: usize = 4096;

/// A fitted discrete DMP for any number of dimensions. Serialisable (serde): the task model
/// stores it as is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dmp {
    params: DmpParams,
    /// Weights, one row of `n_basis` per dimension.
    weights: Vec<Vec<f64>>,
    /// Demonstrated start `y0`.
    start: Vec<f64>,
    /// Demonstrated goal `g` (the last sample).
    goal: Vec<f64>,
    /// The demonstration's velocity at its first sample (finite differences or given).
    start_velocity: Vec<f64>,
    /// 2002 form: dimensions whose demonstrated amplitude `g - y0` is (near) zero.
    degenerate: Vec<bool>,
    /// Sample spacing of the demonstration.
    dt: f64,
    /// Number of demonstrated samples.
    n_samples: usize,
}

/// A rolled-out trajectory: `n_steps` samples of `dim` coordinates, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Number of samples.
    pub n_steps: usize,
    /// Number of dimensions.
    pub dim: usize,
    /// Sample times, `t_k = k * t_end / (n_steps - 1)`.
    pub t: Vec<f64>,
    /// Positions, `y[k * dim + d]`.
    pub y: Vec<f64>,
    /// Velocities.
    pub yd: Vec<f64>,
    /// Accelerations (the transformation system evaluated at each sample's state and time).
    pub ydd: Vec<f64>,
}

/// Where a rollout goes and for how long. `None` fields take the demonstration's values.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RolloutSpec {
    /// New start (default: the demonstrated start).
    pub start: Option<Vec<f64>>,
    /// New goal (default: the demonstrated goal).
    pub goal: Option<Vec<f64>>,
    /// Movement duration `tau` (default: the demonstration's, `(n_samples - 1) dt`).
    pub duration: Option<f64>,
    /// Number of output samples on `[0, t_end]` (default: the demonstration's sample spacing
    /// scaled by `duration / demo duration`, i.e. `n_samples` when `t_end == duration`).
    pub n_steps: Option<usize>,
    /// End of the integration (default: `duration`); later values let the system settle.
    pub t_end: Option<f64>,
    /// Initial velocity (default: zero, a movement from rest, unless `learnt_start_velocity`).
    pub start_velocity: Option<Vec<f64>>,
    /// Start with the demonstrated start velocity carried to the new start and goal
    /// ([`Dmp::transformed_start_velocity`]) instead of from rest; an error together with
    /// `start_velocity`.
    pub learnt_start_velocity: bool,
}

fn check_vec(name: &str, v: &[f64], dim: usize) -> Result<()> {
    if v.len() != dim {
        return Err(LfdError::shape(
            name,
            format!("({dim},)"),
            format!("({},)", v.len()),
        ));
    }
    crate::error::check_finite(name, v)
}

/// `numpy.gradient` of a column sampled at `dt`: central differences inside, first-order
/// one-sided differences at the two ends. `x` is row-major `(n, dim)`.
fn gradient(x: &[f64], n: usize, dim: usize, dt: f64) -> Vec<f64> {
    let mut g = vec![0.0; n * dim];
    for d in 0..dim {
        g[d] = (x[dim + d] - x[d]) / dt;
        g[(n - 1) * dim + d] = (x[(n - 1) * dim + d] - x[(n - 2) * dim + d]) / dt;
        for k in 1..n - 1 {
            g[k * dim + d] = (x[(k + 1) * dim + d] - x[(k - 1) * dim + d]) / 2.0 / dt;
        }
    }
    g
}

/// The time grid and forcing profile one rollout configuration needs, shared by every rollout
/// with the same duration and steps.
struct Profile {
    tau: f64,
    /// Output step and integration step.
    substeps: usize,
    n_steps: usize,
    h: f64,
    /// Number of grid points per integration step in `s` and `f` (2 for RK4: half steps).
    per: usize,
    /// Phase on the grid.
    s: Vec<f64>,
    /// Unscaled forcing `F_d(s)` on the grid, row-major `(grid, dim)`.
    f: Vec<f64>,
    t_end: f64,
    /// The integration step that ends at `t = tau`, when the grid holds it.
    tau_step: Option<usize>,
}

/// One rollout's start and goal.
type Item<'a> = (&'a [f64], &'a [f64]);

/// The linear map carrying a demonstration to a new start and goal (see `Dmp::frame_map`).
enum FrameMap {
    Identity,
    Diag(Vec<f64>),
    /// Row-major `dim x dim`.
    Full(Vec<f64>),
}

impl FrameMap {
    fn apply(&self, x: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; x.len()];
        self.apply_into(x, &mut out);
        out
    }

    fn apply_into(&self, x: &[f64], out: &mut [f64]) {
        let dim = x.len();
        match self {
            FrameMap::Identity => out.copy_from_slice(x),
            FrameMap::Diag(k) => {
                for d in 0..dim {
                    out[d] = k[d] * x[d];
                }
            }
            FrameMap::Full(m) => {
                for d in 0..dim {
                    out[d] = (0..dim).map(|e| m[d * dim + e] * x[e]).sum();
                }
            }
        }
    }
}

/// The similarity `A = s R` (row-major) with `A u = w`: `s = |w| / |u|` and `R` the minimal
/// rotation taking the direction of `u` to that of `w` (the rotation in the plane they span,
/// the identity on its orthogonal complement; for opposite directions a half turn in the plane of
/// `u` and the coordinate axis least aligned with it). In 1-D, `A = w / u`. `u` must be non-zero.
pub fn similarity(u: &[f64], w: &[f64]) -> Vec<f64> {
    let dim = u.len();
    if dim == 1 {
        return vec![w[0] / u[0]];
    }
    let norm = |x: &[f64]| x.iter().map(|v| v * v).sum::<f64>().sqrt();
    let (nu, nw) = (norm(u), norm(w));
    let scale = nw / nu;
    let mut m = vec![0.0; dim * dim];
    for d in 0..dim {
        m[d * dim + d] = scale;
    }
    if nw == 0.0 {
        return m;
    }
    let a: Vec<f64> = u.iter().map(|v| v / nu).collect();
    let b: Vec<f64> = w.iter().map(|v| v / nw).collect();
    let c: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
    let mut q: Vec<f64> = b.iter().zip(&a).map(|(y, x)| y - c * x).collect();
    let nq = norm(&q);
    let (cos, sin) = if nq > 1e-12 {
        q.iter_mut().for_each(|v| *v /= nq);
        (c, nq)
    } else if c > 0.0 {
        return m;
    } else {
        // Opposite directions: a half turn in the plane of `a` and the least aligned axis.
        let k = (0..dim)
            .min_by(|&i, &j| a[i].abs().total_cmp(&a[j].abs()))
            .unwrap_or(0);
        q = (0..dim).map(|i| f64::from(i == k) - a[k] * a[i]).collect();
        let nq = norm(&q);
        q.iter_mut().for_each(|v| *v /= nq);
        (-1.0, 0.0)
    };
    // R = I + (cos - 1)(a a^T + q q^T) + sin (q a^T - a q^T)
    for i in 0..dim {
        for j in 0..dim {
            let r = (cos - 1.0) * (a[i] * a[j] + q[i] * q[j]) + sin * (q[i] * a[j] - a[i] * q[j]);
            m[i * dim + j] += scale * r;
        }
    }
    m
}

/// Weights `(sigma, sigma', sigma'')` of the end error blended into a rollout at time `t`:
/// 0 in the first half of the movement, then the quintic `sigma = 10 x^3 - 15 x^4 + 6 x^5`,
/// `x = (t - tau / 2) / (tau / 2)`, up to `tau` (0 with zero slope and curvature at `tau / 2`,
/// 1 with zero slope and curvature at `tau`), then
/// `(1 + a x + a^2 x^2 / 2) exp(-a x)`, `x = (t - tau) / tau`, `a = alpha_z / 2` (1 with zero
/// slope and curvature at `tau`, decaying at the transformation system's own rate).
fn goal_blend(t: f64, tau: f64, alpha_z: f64) -> [f64; 3] {
    if t <= 0.5 * tau {
        [0.0; 3]
    } else if t <= tau {
        let w = 0.5 * tau;
        let x = (t - w) / w;
        let x2 = x * x;
        [
            x2 * x * (10.0 + x * (-15.0 + 6.0 * x)),
            30.0 * x2 * (1.0 + x * (-2.0 + x)) / w,
            60.0 * x * (1.0 + x * (-3.0 + 2.0 * x)) / (w * w),
        ]
    } else {
        let a = 0.5 * alpha_z;
        let x = (t - tau) / tau;
        let e = (-a * x).exp();
        [
            (1.0 + a * x + 0.5 * a * a * x * x) * e,
            -0.5 * a * a * a * x * x * e / tau,
            a * a * a * x * (0.5 * a * x - 1.0) * e / (tau * tau),
        ]
    }
}

impl Dmp {
    /// Learns a DMP from `path` (row-major `(n, dim)`, `n >= 2`) sampled every `dt`.
    /// `velocities` / `accelerations` (same shape) replace the finite differences.
    #[allow(clippy::needless_range_loop)]
    pub fn fit(
        params: &DmpParams,
        path: &[f64],
        n: usize,
        dim: usize,
        dt: f64,
        velocities: Option<&[f64]>,
        accelerations: Option<&[f64]>,
    ) -> Result<Dmp> {
        params.validate()?;
        if dim < 1 {
            return Err(LfdError::shape(
                "path",
                "(n, d) with d >= 1",
                format!("({n}, 0)"),
            ));
        }
        if n < 2 {
            return Err(LfdError::invalid(
                "path",
                format!("needs at least 2 samples, got {n}"),
            ));
        }
        if path.len() != n * dim {
            return Err(LfdError::shape(
                "path",
                format!("({n}, {dim})"),
                format!("{} values", path.len()),
            ));
        }
        crate::error::check_finite("path", path)?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(LfdError::invalid(
                "dt",
                format!("must be a finite number > 0, got {dt}"),
            ));
        }
        let tau = (n - 1) as f64 * dt;
        if !(tau.is_finite() && tau > 0.0) {
            return Err(LfdError::invalid(
                "dt",
                "the path's duration (n - 1) * dt overflows",
            ));
        }
        for (name, v) in [("velocities", velocities), ("accelerations", accelerations)] {
            if let Some(v) = v {
                if v.len() != n * dim {
                    return Err(LfdError::shape(
                        name,
                        format!("({n}, {dim})"),
                        format!("{} values", v.len()),
                    ));
                }
                crate::error::check_finite(name, v)?;
            }
        }
        let vel = match velocities {
            Some(v) => v.to_vec(),
            None => {
                let mut v = gradient(path, n, dim, dt);
                if params.rest_at_end {
                    v[(n - 1) * dim..].iter_mut().for_each(|x| *x = 0.0);
                }
                v
            }
        };
        let acc = match accelerations {
            Some(a) => a.to_vec(),
            None => {
                let mut a = gradient(&vel, n, dim, dt);
                if params.rest_at_end {
                    a[(n - 1) * dim..].iter_mut().for_each(|x| *x = 0.0);
                }
                a
            }
        };
        let start: Vec<f64> = path[..dim].to_vec();
        let goal: Vec<f64> = path[(n - 1) * dim..].to_vec();
        let extent = (0..dim)
            .map(|d| {
                let (lo, hi) = (0..n).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), k| {
                    let x = path[k * dim + d];
                    (lo.min(x), hi.max(x))
                });
                hi - lo
            })
            .fold(0.0, f64::max);
        let span = (0..dim)
            .map(|d| (goal[d] - start[d]).powi(2))
            .sum::<f64>()
            .sqrt();
        let degenerate: Vec<bool> = (0..dim)
            .map(|d| match params.formulation {
                Formulation::Ijspeert2002 => {
                    (goal[d] - start[d]).abs() <= DEGENERATE_AMPLITUDE * extent
                }
                Formulation::Invariant => span <= DEGENERATE_AMPLITUDE * extent,
                _ => false,
            })
            .collect();

        let (az, bz) = (params.alpha_z, params.beta_z);
        let phase: Vec<f64> = (0..n)
            .map(|k| exp_neg(params.alpha_s * k as f64 / (n - 1) as f64))
            .collect();
        // Target forcing, row-major (n, dim).
        let mut target = vec![0.0; n * dim];
        for k in 0..n {
            for d in 0..dim {
                let i = k * dim + d;
                let mut f = tau * tau * acc[i] - az * (bz * (goal[d] - path[i]) - tau * vel[i]);
                match params.formulation {
                    Formulation::Pastor2013 => f += az * bz * (goal[d] - start[d]) * phase[k],
                    Formulation::Ijspeert2002 if !degenerate[d] => f /= goal[d] - start[d],
                    _ => {}
                }
                target[i] = f;
            }
        }
        let basis = Basis {
            c: params.centers(),
            h: params.basis_widths(),
        };
        let weights = match params.regression {
            Regression::Lwr => lwr(&basis, &phase, &target, dim, params.ridge),
            Regression::LeastSquares => least_squares(&basis, &phase, &target, dim, params.ridge)?,
        };
        if weights.iter().flatten().any(|w| !w.is_finite()) {
            return Err(LfdError::linalg(
                "DMP weight regression",
                "the weights are not finite; set ridge > 0 or use fewer basis functions",
            ));
        }
        Ok(Dmp {
            params: params.clone(),
            weights,
            start_velocity: vel[..dim].to_vec(),
            start,
            goal,
            degenerate,
            dt,
            n_samples: n,
        })
    }

    /// The hyper-parameters.
    pub fn params(&self) -> &DmpParams {
        &self.params
    }
    /// Number of dimensions.
    pub fn dim(&self) -> usize {
        self.start.len()
    }
    /// Weights, one row per dimension.
    pub fn weights(&self) -> &[Vec<f64>] {
        &self.weights
    }
    /// Demonstrated start.
    pub fn start(&self) -> &[f64] {
        &self.start
    }
    /// Demonstrated goal.
    pub fn goal(&self) -> &[f64] {
        &self.goal
    }
    /// The demonstration's initial velocity.
    pub fn start_velocity(&self) -> &[f64] {
        &self.start_velocity
    }
    /// 2002 form: the dimensions whose forcing is applied unscaled (demonstrated `g == y0`).
    pub fn degenerate(&self) -> &[bool] {
        &self.degenerate
    }
    /// Sample spacing of the demonstration.
    pub fn dt(&self) -> f64 {
        self.dt
    }
    /// Number of demonstrated samples.
    pub fn n_samples(&self) -> usize {
        self.n_samples
    }
    /// The demonstration's duration `(n_samples - 1) dt`.
    pub fn duration(&self) -> f64 {
        (self.n_samples - 1) as f64 * self.dt
    }

    fn basis(&self) -> Basis {
        Basis {
            c: self.params.centers(),
            h: self.params.basis_widths(),
        }
    }

    /// Unscaled forcing `F_d(s) = s sum_i psi_i(s) w_di / sum_i psi_i(s)` at each phase in `s`,
    /// row-major `(len, dim)`.
    pub fn forcing(&self, s: &[f64]) -> Result<Vec<f64>> {
        crate::error::check_finite("s", s)?;
        let f = self.forcing_unchecked(&self.basis(), s, &crate::error::never)?;
        if f.iter().any(|v| !v.is_finite()) {
            return Err(LfdError::invalid(
                "s",
                "the forcing term overflows at this phase (|s| is far outside the movement's \
                 phase range (0, 1])",
            ));
        }
        Ok(f)
    }

    fn forcing_unchecked(
        &self,
        basis: &Basis,
        s: &[f64],
        cancel: crate::error::Cancel<'_>,
    ) -> Result<Vec<f64>> {
        let nb = basis.c.len();
        let dim = self.dim();
        let mut e = vec![0.0; nb];
        let mut psi = vec![0.0; nb];
        let len = crate::error::checked_len::<f64>("s", s.len(), dim)?;
        let mut out = crate::error::try_zeros("n_steps (the forcing grid)", len)?;
        for (j, &sj) in s.iter().enumerate() {
            if j.is_multiple_of(CANCEL_STEPS) {
                crate::error::poll(cancel)?;
            }
            let (lo, hi) = basis.normalised(sj, &mut e, &mut psi);
            for d in 0..dim {
                let w = &self.weights[d];
                let mut acc = 0.0;
                for i in lo..hi {
                    acc += psi[i] * w[i];
                }
                out[j * dim + d] = sj * acc;
            }
        }
        Ok(out)
    }

    fn profile(&self, spec: &RolloutSpec, cancel: crate::error::Cancel<'_>) -> Result<Profile> {
        let tau = match spec.duration {
            Some(t) => positive("duration", t)?,
            None => self.duration(),
        };
        let t_end = match spec.t_end {
            Some(t) => positive("t_end", t)?,
            None => tau,
        };
        let n_steps = match spec.n_steps {
            Some(n) if n < 2 => {
                return Err(LfdError::invalid(
                    "n_steps",
                    format!("must be at least 2, got {n}"),
                ))
            }
            Some(n) => n,
            None => {
                let steps = ((self.n_samples - 1) as f64 * t_end / tau).round();
                if !(steps.is_finite() && steps < MAX_TOTAL_SUBSTEPS as f64) {
                    return Err(LfdError::invalid(
                        "t_end",
                        "t_end / duration is too large for the default n_steps; give n_steps",
                    ));
                }
                (steps as usize).max(1) + 1
            }
        };
        let substeps = self.min_substeps(t_end / (n_steps - 1) as f64 / tau);
        let total = (n_steps - 1).checked_mul(substeps);
        let total = match total {
            Some(t) if t <= MAX_TOTAL_SUBSTEPS => t,
            _ => {
                return Err(LfdError::invalid(
                    "n_steps",
                    format!("(n_steps - 1) * substeps must be at most {MAX_TOTAL_SUBSTEPS}"),
                ))
            }
        };
        let h = t_end / (n_steps - 1) as f64 / substeps as f64;
        let (per, extra) = match self.params.integrator {
            Integrator::Euler => (1, 0),
            Integrator::Rk4 => (2, 0),
            Integrator::Rk4Mp => (2, 2),
        };
        let grid = total * per + 1 + extra;
        let a_s = self.params.alpha_s;
        // The phase and forcing grid and the output (y, yd, ydd, t) are sized by n_steps:
        // reserve them up front so that a request too large fails with LfdError::Memory.
        let dim = self.dim();
        let need = crate::error::checked_len::<f64>("n_steps", grid, 1 + dim)?.checked_add(
            crate::error::checked_len::<f64>("n_steps", n_steps, 3 * dim + 1)?,
        );
        let need = need.ok_or_else(|| LfdError::Memory {
            what: "n_steps".into(),
            bytes: usize::MAX,
        })?;
        crate::error::check_alloc("n_steps", need.saturating_mul(8))?;
        let mut s: Vec<f64> = Vec::new();
        crate::error::try_reserve_for(&mut s, "n_steps (the phase grid)", grid)?;
        for j0 in (0..grid).step_by(16 * CANCEL_STEPS) {
            crate::error::poll(cancel)?;
            s.extend((j0..(j0 + 16 * CANCEL_STEPS).min(grid)).map(|j| {
                let t = j as f64 * h / per as f64;
                exp_neg(a_s * t / tau)
            }));
        }
        let mut f = self.forcing_unchecked(&self.basis(), &s, cancel)?;
        if self.params.reach_goal {
            // Past tau the forcing is switched off smoothly (see "Reaching the goal").
            for j in 0..grid {
                let t = j as f64 * h / per as f64;
                if t > tau {
                    let gate = goal_blend(t, tau, self.params.alpha_z)[0];
                    f[j * dim..(j + 1) * dim]
                        .iter_mut()
                        .for_each(|v| *v *= gate);
                }
            }
        }
        let k = (tau / h).round();
        let tau_step = if k >= 1.0 && k <= total as f64 && (k * h - tau).abs() <= 1e-9 * tau {
            Some(k as usize)
        } else {
            None
        };
        Ok(Profile {
            tau,
            substeps,
            n_steps,
            h,
            per,
            s,
            f,
            t_end,
            tau_step,
        })
    }

    /// Sub-steps per output step for an output step of `ratio * tau`: at least `substeps`, and
    /// for `euler` / `rk4` enough that `h |lambda|_max <= 0.5`, where
    /// `|lambda|_max = max(alpha_z, sqrt(alpha_z beta_z)) / tau` bounds the transformation
    /// system's eigenvalues (`h <= tau / 50` with the default gains). `rk4-mp` keeps
    /// movement_primitives' single step.
    fn min_substeps(&self, ratio: f64) -> usize {
        let p = &self.params;
        if p.integrator == Integrator::Rk4Mp {
            return p.substeps;
        }
        let lam = p.alpha_z.max((p.alpha_z * p.beta_z).sqrt());
        let need = (ratio * lam / 0.5 - 1e-9).ceil(); // tolerate rounding at exact multiples
        if need.is_finite() && need > p.substeps as f64 {
            // Huge values are caught by the MAX_TOTAL_SUBSTEPS check of the caller.
            need.min(MAX_TOTAL_SUBSTEPS as f64 + 1.0) as usize
        } else {
            p.substeps
        }
    }

    fn resolve(&self, name: &str, v: &Option<Vec<f64>>, default: &[f64]) -> Result<Vec<f64>> {
        match v {
            Some(v) => {
                check_vec(name, v, self.dim())?;
                Ok(v.clone())
            }
            None => Ok(default.to_vec()),
        }
    }

    /// The map `A` that carries the demonstration to a new `start` and `goal`: a rollout there
    /// from the start velocity `A v0` is `start + A (y - y0)` for the learnt rollout `y`
    /// (exactly, up to rounding, for the `2002` and `invariant` forms; see the module docs).
    fn frame_map(&self, start: &[f64], goal: &[f64]) -> FrameMap {
        let dim = self.dim();
        match self.params.formulation {
            Formulation::Pastor2013 | Formulation::Plain => FrameMap::Identity,
            Formulation::Ijspeert2002 => FrameMap::Diag(
                (0..dim)
                    .map(|d| {
                        if self.degenerate[d] {
                            1.0
                        } else {
                            (goal[d] - start[d]) / (self.goal[d] - self.start[d])
                        }
                    })
                    .collect(),
            ),
            Formulation::Invariant => {
                if self.degenerate.iter().all(|&b| b) {
                    return FrameMap::Identity;
                }
                let u: Vec<f64> = (0..dim).map(|d| self.goal[d] - self.start[d]).collect();
                let w: Vec<f64> = (0..dim).map(|d| goal[d] - start[d]).collect();
                FrameMap::Full(similarity(&u, &w))
            }
        }
    }

    /// The demonstrated start velocity carried to a new `start` and `goal` (default: the
    /// demonstrated ones): `D v0` for the 2002 form (`D = diag((g' - y0') / (g - y0))`, 1 in
    /// degenerate dimensions), `s R v0` for the invariant form, `v0` itself for `2013` and `plain`
    /// (which move with a translation of start and goal but have no other exact image).
    pub fn transformed_start_velocity(
        &self,
        start: Option<&[f64]>,
        goal: Option<&[f64]>,
    ) -> Result<Vec<f64>> {
        let st = self.resolve("start", &start.map(|v| v.to_vec()), &self.start)?;
        let go = self.resolve("goal", &goal.map(|v| v.to_vec()), &self.goal)?;
        Ok(self.frame_map(&st, &go).apply(&self.start_velocity))
    }

    fn start_velocity_for(&self, spec: &RolloutSpec, st: &[f64], go: &[f64]) -> Result<Vec<f64>> {
        match (&spec.start_velocity, spec.learnt_start_velocity) {
            (Some(_), true) => Err(LfdError::invalid(
                "start_velocity",
                "give either a start velocity or learnt_start_velocity, not both",
            )),
            (_, true) => Ok(self.frame_map(st, go).apply(&self.start_velocity)),
            (v, false) => self.resolve("start_velocity", v, &vec![0.0; self.dim()]),
        }
    }

    /// The profile of a probe rollout that ends exactly at `t = tau` (for the goal correction
    /// of rollouts whose grid does not hold `tau`), or `None` when the grid does.
    fn probe_profile(
        &self,
        p: &Profile,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<Option<Profile>> {
        if !self.params.reach_goal || p.tau_step.is_some() {
            return Ok(None);
        }
        self.profile(
            &RolloutSpec {
                duration: Some(p.tau),
                ..RolloutSpec::default()
            },
            cancel,
        )
        .map(Some)
    }

    /// Rolls the DMP out to a new start, goal and duration (see [`RolloutSpec`]). `euler` and
    /// `rk4` take at least `substeps` sub-steps per output step, more when needed for
    /// `h max(alpha_z, sqrt(alpha_z beta_z)) / tau <= 0.5`; `rk4-mp` takes exactly `substeps`.
    pub fn rollout(&self, spec: &RolloutSpec) -> Result<Trajectory> {
        self.rollout_with_cancel(spec, &crate::error::never)
    }

    /// [`Dmp::rollout`] with a cancellation hook, polled every [`CANCEL_STEPS`] output steps.
    /// The buffers a rollout needs (forcing grid and output) are checked up front: a `n_steps`
    /// too large to allocate fails with [`LfdError::Memory`] before any work.
    pub fn rollout_with_cancel(
        &self,
        spec: &RolloutSpec,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<Trajectory> {
        let start = self.resolve("start", &spec.start, &self.start)?;
        let goal = self.resolve("goal", &spec.goal, &self.goal)?;
        let v0 = self.start_velocity_for(spec, &start, &goal)?;
        let prof = self.profile(spec, cancel)?;
        let probe = self.probe_profile(&prof, cancel)?;
        self.integrate_chunk(&prof, probe.as_ref(), &[(&start, &goal)], &v0, cancel)
            .pop()
            .unwrap_or_else(|| Err(LfdError::invalid("start", "no rollout was made")))
    }

    /// Rolls out one trajectory per row of `starts` / `goals` (row-major `(batch, dim)`), in
    /// parallel on `n_threads` threads (`None`: rayon's global pool). Every rollout shares the
    /// duration, steps and forcing profile; results are in input order and do not depend on the
    /// thread count. `spec.start` / `spec.goal` are ignored; `learnt_start_velocity` gives each
    /// rollout the learnt start velocity carried to its own start and goal.
    /// The work of one rollout of `spec`, in integration updates: output steps times sub-steps
    /// times coordinates (the bindings use it to decide whether a call is long enough to watch
    /// for Ctrl-C).
    pub fn rollout_work(&self, spec: &RolloutSpec) -> usize {
        spec.n_steps
            .unwrap_or(self.n_samples)
            .saturating_mul(self.params.substeps().max(1))
            .saturating_mul(self.dim())
    }

    pub fn rollout_batch(
        &self,
        starts: &[f64],
        goals: &[f64],
        batch: usize,
        spec: &RolloutSpec,
        n_threads: Option<usize>,
    ) -> Result<Vec<Trajectory>> {
        self.rollout_batch_with_cancel(starts, goals, batch, spec, n_threads, &crate::error::never)
    }

    /// [`Dmp::rollout_batch`] with a cancellation hook (polled by every rollout every
    /// [`CANCEL_STEPS`] output steps).
    pub fn rollout_batch_with_cancel(
        &self,
        starts: &[f64],
        goals: &[f64],
        batch: usize,
        spec: &RolloutSpec,
        n_threads: Option<usize>,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<Vec<Trajectory>> {
        let dim = self.dim();
        for (name, v) in [("starts", starts), ("goals", goals)] {
            if v.len() != batch * dim {
                return Err(LfdError::shape(
                    name,
                    format!("({batch}, {dim})"),
                    format!("{} values", v.len()),
                ));
            }
            crate::error::check_finite(name, v)?;
        }
        let mut v0 = Vec::with_capacity(batch * dim);
        for b in 0..batch {
            let r = b * dim..(b + 1) * dim;
            v0.extend(self.start_velocity_for(spec, &starts[r.clone()], &goals[r])?);
        }
        let prof = self.profile(spec, cancel)?;
        let probe = self.probe_profile(&prof, cancel)?;
        let items: Vec<(&[f64], &[f64])> = (0..batch)
            .map(|b| {
                (
                    &starts[b * dim..(b + 1) * dim],
                    &goals[b * dim..(b + 1) * dim],
                )
            })
            .collect();
        let chunks: Vec<(usize, &[Item])> = items
            .chunks(CHUNK)
            .enumerate()
            .map(|(i, c)| (i * CHUNK, c))
            .collect();
        let out: Vec<Vec<Result<Trajectory>>> = crate::linalg::with_threads(n_threads, || {
            chunks
                .par_iter()
                .map(|&(first, c)| {
                    let v = &v0[first * dim..(first + c.len()) * dim];
                    self.integrate_chunk(&prof, probe.as_ref(), c, v, cancel)
                })
                .collect()
        })?;
        let out: Vec<Result<Trajectory>> = out.into_iter().flatten().collect();
        out.into_iter().collect()
    }

    /// Integrates several rollouts at once: their (rollout, dimension) pairs are interleaved
    /// lanes of one loop, which hides the latency of each lane's dependent chain. Every lane does
    /// the same operations in the same order whatever its neighbours, so results do not depend
    /// on how rollouts are grouped. `v0` holds one start velocity per item. With `reach_goal`,
    /// the end error at `t = tau` (from this grid, or from the `probe` rollout when the grid does
    /// not hold `tau`) is blended out (see the module docs).
    #[allow(clippy::needless_range_loop)]
    fn integrate_chunk(
        &self,
        p: &Profile,
        probe: Option<&Profile>,
        items: &[(&[f64], &[f64])],
        v0: &[f64],
        cancel: crate::error::Cancel<'_>,
    ) -> Vec<Result<Trajectory>> {
        let dim = self.dim();
        let nl = items.len() * dim;
        let n = p.n_steps;
        let (az, bz, tau) = (self.params.alpha_z, self.params.beta_z, p.tau);
        let inv_tau2 = 1.0 / (tau * tau);
        // Per lane: goal, forcing scale k and goal-shift coefficient, h(s) = k F(s) - shift s,
        // and the lane's column in the forcing profile (of width `fw`).
        let mut g = vec![0.0; nl];
        let mut kf = vec![0.0; nl];
        let mut sh = vec![0.0; nl];
        let mut fl = vec![0usize; nl];
        let mut y = vec![0.0; nl];
        let mut v = vec![0.0; nl];
        let invariant = self.params.formulation == Formulation::Invariant;
        // The invariant form's forcing is `s R F(s)`, a profile of its own per rollout.
        let (fprof, fw): (std::borrow::Cow<[f64]>, usize) = if invariant {
            let grid = p.s.len();
            let maps: Vec<FrameMap> = items
                .iter()
                .map(|(st, go)| self.frame_map(st, go))
                .collect();
            let mut ft = vec![0.0; grid * nl];
            for j in 0..grid {
                let src = &p.f[j * dim..(j + 1) * dim];
                for (b, m) in maps.iter().enumerate() {
                    m.apply_into(src, &mut ft[j * nl + b * dim..j * nl + (b + 1) * dim]);
                }
            }
            (std::borrow::Cow::Owned(ft), nl)
        } else {
            (std::borrow::Cow::Borrowed(&p.f[..]), dim)
        };
        for (b, (st, go)) in items.iter().enumerate() {
            for d in 0..dim {
                let l = b * dim + d;
                g[l] = go[d];
                kf[l] = match self.params.formulation {
                    Formulation::Ijspeert2002 if !self.degenerate[d] => go[d] - st[d],
                    _ => 1.0,
                };
                sh[l] = match self.params.formulation {
                    Formulation::Pastor2013 => az * bz * (go[d] - st[d]),
                    _ => 0.0,
                };
                fl[l] = if invariant { l } else { d };
                y[l] = st[d];
                v[l] = v0[l];
            }
        }
        let acc = |l: usize, yy: f64, vv: f64, f: &[f64], s: f64| -> f64 {
            (az * (bz * (g[l] - yy) - tau * vv) + kf[l] * f[fl[l]] - sh[l] * s) * inv_tau2
        };
        let frow = |j: usize| &fprof[j * fw..(j + 1) * fw];
        let buffers = || -> Result<Vec<Vec<f64>>> {
            (0..items.len())
                .map(|_| crate::error::try_zeros("n_steps (the rollout)", n * dim))
                .collect()
        };
        let (mut out_y, mut out_yd, mut out_ydd) = match (buffers(), buffers(), buffers()) {
            (Ok(a), Ok(b), Ok(c)) => (a, b, c),
            (Err(e), _, _) | (_, Err(e), _) | (_, _, Err(e)) => return vec![Err(e)],
        };
        let record = |out: usize,
                      y: &[f64],
                      v: &[f64],
                      oy: &mut [Vec<f64>],
                      oyd: &mut [Vec<f64>],
                      oydd: &mut [Vec<f64>]| {
            let j = out * p.substeps * p.per;
            let (f, s) = (frow(j), p.s[j]);
            for b in 0..oy.len() {
                let o = out * dim;
                for d in 0..dim {
                    let l = b * dim + d;
                    oy[b][o + d] = y[l];
                    oyd[b][o + d] = v[l];
                    oydd[b][o + d] = acc(l, y[l], v[l], f, s);
                }
            }
        };
        record(0, &y, &v, &mut out_y, &mut out_yd, &mut out_ydd);
        let capture = if self.params.reach_goal {
            p.tau_step
        } else {
            None
        };
        let mut y_tau = Vec::new();
        let h = p.h;
        let hh = 0.5 * h;
        let h6 = h / 6.0;
        let off = match self.params.integrator {
            Integrator::Rk4Mp => 2,
            _ => 0,
        };
        for out in 1..n {
            if out.is_multiple_of(CANCEL_STEPS) && cancel() {
                return vec![Err(LfdError::Interrupted)];
            }
            for m in 0..p.substeps {
                let step = (out - 1) * p.substeps + m;
                match self.params.integrator {
                    Integrator::Euler => {
                        let (f, s) = (frow(step + 1), p.s[step + 1]);
                        for l in 0..nl {
                            let a = acc(l, y[l], v[l], f, s);
                            v[l] += h * a;
                            y[l] += h * v[l];
                        }
                    }
                    Integrator::Rk4 | Integrator::Rk4Mp => {
                        let j = 2 * step + off;
                        let (f0, s0) = (frow(j), p.s[j]);
                        let (f1, s1) = (frow(j + 1), p.s[j + 1]);
                        let (f2, s2) = (frow(j + 2), p.s[j + 2]);
                        for l in 0..nl {
                            let (yy, vv) = (y[l], v[l]);
                            let k0 = acc(l, yy, vv, f0, s0);
                            let c1 = vv + hh * k0;
                            let k1 = acc(l, yy + hh * vv, c1, f1, s1);
                            let c2 = vv + hh * k1;
                            let k2 = acc(l, yy + hh * c1, c2, f1, s1);
                            let c3 = vv + h * k2;
                            let k3 = acc(l, yy + h * c2, c3, f2, s2);
                            y[l] = yy + h * (vv + h6 * (k0 + k1 + k2));
                            v[l] = vv + h6 * (k0 + 2.0 * k1 + 2.0 * k2 + k3);
                        }
                    }
                }
                if capture == Some(step + 1) {
                    y_tau = y.clone();
                }
            }
            record(out, &y, &v, &mut out_y, &mut out_yd, &mut out_ydd);
        }
        let t: Vec<f64> = (0..n)
            .map(|k| k as f64 * p.t_end / (n - 1) as f64)
            .collect();
        if self.params.reach_goal {
            if y_tau.is_empty() {
                // tau is not on this grid (or beyond its end): a probe rollout ends exactly there.
                if let Some(pp) = probe {
                    let probe_items = self.integrate_chunk_raw(pp, items, v0, cancel);
                    for r in probe_items.iter() {
                        match r {
                            Ok(tr) => y_tau.extend_from_slice(&tr.y[(tr.n_steps - 1) * dim..]),
                            Err(_) => y_tau.extend(std::iter::repeat_n(f64::NAN, dim)),
                        }
                    }
                }
            }
            if y_tau.len() == nl {
                let blend: Vec<[f64; 3]> = t.iter().map(|&tk| goal_blend(tk, tau, az)).collect();
                for b in 0..items.len() {
                    for d in 0..dim {
                        let e = g[b * dim + d] - y_tau[b * dim + d];
                        for (k, w) in blend.iter().enumerate() {
                            let o = k * dim + d;
                            out_y[b][o] += w[0] * e;
                            out_yd[b][o] += w[1] * e;
                            out_ydd[b][o] += w[2] * e;
                        }
                    }
                }
            }
        }
        out_y
            .into_iter()
            .zip(out_yd)
            .zip(out_ydd)
            .map(|((y, yd), ydd)| {
                if y.iter().chain(&yd).chain(&ydd).any(|v| !v.is_finite()) {
                    return Err(LfdError::Convergence {
                        context: "DMP rollout".into(),
                        iterations: (n - 1) * p.substeps,
                        reason: "the integration diverged (non-finite state): the step is too \
                                 large for the duration; increase n_steps or substeps"
                            .into(),
                    });
                }
                Ok(Trajectory {
                    n_steps: n,
                    dim,
                    t: t.clone(),
                    y,
                    yd,
                    ydd,
                })
            })
            .collect()
    }

    /// [`Dmp::integrate_chunk`] without the goal correction (the probe rollout).
    fn integrate_chunk_raw(
        &self,
        p: &Profile,
        items: &[(&[f64], &[f64])],
        v0: &[f64],
        cancel: crate::error::Cancel<'_>,
    ) -> Vec<Result<Trajectory>> {
        let mut plain = self.clone();
        plain.params.reach_goal = false;
        plain.integrate_chunk(p, None, items, v0, cancel)
    }
    /// Serialises to the stable JSON form (`{"params": ..., "weights": ..., ...}`).
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string(self).map_err(|e| LfdError::Format(e.to_string()))
    }

    /// Reads the form written by [`Dmp::to_json`], checking every field.
    pub fn from_json(s: &str) -> Result<Dmp> {
        let m: Dmp = serde_json::from_str(s).map_err(|e| LfdError::Format(e.to_string()))?;
        m.validate()?;
        Ok(m)
    }

    /// Checks the consistency of a deserialised model.
    pub fn validate(&self) -> Result<()> {
        self.params
            .validate()
            .map_err(|e| LfdError::Format(format!("params: {e}")))?;
        let dim = self.start.len();
        let bad = |what: &str| Err(LfdError::Format(format!("DMP: {what}")));
        if dim == 0 {
            return bad("start must have at least one coordinate");
        }
        if self.goal.len() != dim
            || self.start_velocity.len() != dim
            || self.degenerate.len() != dim
        {
            return bad("start, goal, start_velocity and degenerate must have the same length");
        }
        if self.weights.len() != dim || self.weights.iter().any(|w| w.len() != self.params.n_basis)
        {
            return bad("weights must have one row of n_basis values per dimension");
        }
        let all = self
            .start
            .iter()
            .chain(&self.goal)
            .chain(&self.start_velocity)
            .chain(self.weights.iter().flatten());
        if all.into_iter().any(|v| !v.is_finite()) {
            return bad("values must be finite");
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return bad("dt must be > 0");
        }
        if self.n_samples < 2 {
            return bad("n_samples must be at least 2");
        }
        Ok(())
    }
}

/// Locally weighted regression, one independent weighted fit per basis function and dimension.
/// The activations of each basis are rescaled to peak 1 over the samples (which leaves the
/// weights unchanged for `ridge = 0` and keeps the denominator away from underflow).
#[allow(clippy::needless_range_loop)]
fn lwr(basis: &Basis, s: &[f64], target: &[f64], dim: usize, ridge: f64) -> Vec<Vec<f64>> {
    // The phases decrease strictly along the samples, so the samples near a centre are found by
    // binary search: the smallest exponent is at one of the two samples around the centre and
    // the samples within the cut-off form one contiguous range.
    let nb = basis.c.len();
    let mut w = vec![vec![0.0; nb]; dim];
    let mut num = vec![0.0; dim];
    let sq = |x: f64| x * x;
    for i in 0..nb {
        let (c, h) = (basis.c[i], basis.h[i]);
        let at = s.partition_point(|&v| v > c);
        let emin = [at.wrapping_sub(1), at]
            .iter()
            .filter_map(|&k| s.get(k))
            .map(|&sk| h * sq(sk - c))
            .fold(f64::INFINITY, f64::min);
        let r = ((EXP_CUTOFF + emin) / h).sqrt();
        let k_lo = s.partition_point(|&v| v > c + r);
        let k_hi = s.partition_point(|&v| v >= c - r);
        num.iter_mut().for_each(|x| *x = 0.0);
        let mut den = 0.0;
        for k in k_lo..k_hi {
            let sk = s[k];
            let x = h * sq(sk - c) - emin;
            if x > EXP_CUTOFF {
                continue;
            }
            let p = exp_neg(x) * sk;
            den += p * sk;
            for (nd, &t) in num.iter_mut().zip(&target[k * dim..(k + 1) * dim]) {
                *nd += p * t;
            }
        }
        for d in 0..dim {
            w[d][i] = num[d] / (den + ridge);
        }
    }
    w
}

/// Ridge least squares on the features `x_ki = s_k psi_i(s_k) / sum_j psi_j(s_k)`: Cholesky of
/// `X^T X + ridge I`, or its pseudo-inverse (singular values below `1e-15` of the largest
/// dropped, as `numpy.linalg.pinv`) when that is not positive definite.
fn least_squares(
    basis: &Basis,
    s: &[f64],
    target: &[f64],
    dim: usize,
    ridge: f64,
) -> Result<Vec<Vec<f64>>> {
    let nb = basis.c.len();
    // X^T X and X^T f accumulated over blocks of samples with dense matrix products
    // (matrixmultiply), each restricted to the window of basis indices active in the block.
    const BLOCK: usize = 64;
    // The Gram matrix, a copy for its Cholesky factor and (if that fails) the SVD's factors:
    // refuse a n_basis whose buffers cannot be allocated before any work.
    let what = "n_basis (the least-squares Gram matrix)";
    let nb2 = crate::error::checked_len::<f64>(what, nb, nb)?;
    crate::error::check_alloc(what, nb2.saturating_mul(8 * 4))?;
    let mut gram = nalgebra::DMatrix::from_vec(nb, nb, crate::error::try_zeros(what, nb2)?);
    let mut rhs = nalgebra::DMatrix::<f64>::zeros(nb, dim);
    let mut xt = nalgebra::DMatrix::<f64>::zeros(nb, BLOCK); // one column per sample
    let mut ft = nalgebra::DMatrix::<f64>::zeros(BLOCK, dim);
    let mut e = vec![0.0; nb];
    let mut psi = vec![0.0; nb];
    for k0 in (0..s.len()).step_by(BLOCK) {
        let k1 = (k0 + BLOCK).min(s.len());
        let bs = k1 - k0;
        let (mut wlo, mut whi) = (nb, 0);
        xt.fill(0.0);
        for k in k0..k1 {
            let sk = s[k];
            let (lo, hi) = basis.normalised(sk, &mut e, &mut psi);
            let mut col = xt.column_mut(k - k0);
            for i in lo..hi {
                col[i] = psi[i] * sk;
            }
            wlo = wlo.min(lo);
            whi = whi.max(hi);
            for d in 0..dim {
                ft[(k - k0, d)] = target[k * dim + d];
            }
        }
        if wlo >= whi {
            continue;
        }
        let m = whi - wlo;
        let xs = xt.view((wlo, 0), (m, bs));
        let xs_t = xs.transpose();
        gram.view_mut((wlo, wlo), (m, m)).gemm(1.0, &xs, &xs_t, 1.0);
        rhs.view_mut((wlo, 0), (m, dim))
            .gemm(1.0, &xs, &ft.view((0, 0), (bs, dim)), 1.0);
    }
    for a in 0..nb {
        gram[(a, a)] += ridge;
    }
    let sol = match gram.clone().cholesky() {
        Some(ch) => ch.solve(&rhs),
        None => {
            let svd = gram.svd(true, true);
            let smax = svd.singular_values.max();
            let pinv = svd
                .pseudo_inverse(1e-15 * smax)
                .map_err(|e| LfdError::linalg("DMP least squares", e.to_string()))?;
            pinv * rhs
        }
    };
    Ok((0..dim)
        .map(|d| (0..nb).map(|i| sol[(i, d)]).collect())
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path(n: usize) -> (Vec<f64>, f64) {
        let dt = 1.0 / (n - 1) as f64;
        let mut p = Vec::with_capacity(2 * n);
        for k in 0..n {
            let t = k as f64 * dt;
            // Starts at rest: the DMP starts from rest by default.
            p.push((std::f64::consts::PI * t).sin().powi(2) + t * t * (3.0 - 2.0 * t));
            p.push(t * t * (1.0 - t) * 4.0 - 0.3 * (5.0 * t * t).cos());
        }
        (p, dt)
    }

    #[test]
    fn params_validate_with_named_errors() {
        let e = DmpParams::new(0).unwrap_err();
        assert!(e.to_string().contains("`n_basis`"));
        for (name, r) in [
            ("alpha_z", DmpParams::default().with_alpha_z(-1.0).err()),
            ("beta_z", DmpParams::default().with_beta_z(f64::NAN).err()),
            ("alpha_s", DmpParams::default().with_alpha_s(0.0).err()),
            ("overlap", DmpParams::default().with_overlap(1.0).err()),
            ("ridge", DmpParams::default().with_ridge(-1e-3).err()),
            ("substeps", DmpParams::default().with_substeps(0).err()),
            (
                "widths",
                DmpParams::new(3)
                    .unwrap()
                    .with_widths(Some(vec![1.0]))
                    .err(),
            ),
        ] {
            assert!(
                r.expect(name).to_string().contains(&format!("`{name}`")),
                "{name}"
            );
        }
        assert!(Formulation::parse("1999").is_err());
        assert_eq!(Integrator::parse("rk4-mp").unwrap(), Integrator::Rk4Mp);
    }

    #[test]
    fn exp_neg_matches_std_exp() {
        assert_eq!(exp_neg(0.0), 1.0);
        let mut worst: f64 = 0.0;
        for i in 0..200_000 {
            let x = i as f64 * 700.0 / 200_000.0 + 1e-7 * (i % 7) as f64;
            let (a, b) = (exp_neg(x), (-x).exp());
            worst = worst.max(((a - b) / b).abs());
        }
        assert!(worst < 1e-15, "relative error {worst}");
        assert_eq!(exp_neg(800.0), 0.0);
    }

    #[test]
    fn basis_matches_the_overlap_definition() {
        let p = DmpParams::new(5).unwrap().with_overlap(0.8).unwrap();
        let (c, h) = (p.centers(), p.basis_widths());
        assert!((c[0] - 1.0).abs() < 1e-15 && (c[4] - 0.01).abs() < 1e-15);
        for i in 0..4 {
            let v = (-h[i] * (c[i + 1] - c[i]).powi(2)).exp();
            assert!((v - 0.8).abs() < 1e-12);
        }
        assert_eq!(h[4], h[3]);
        // Normalised activations sum to one, even far outside the centres with huge widths.
        let b = Basis {
            c: c.clone(),
            h: vec![1e12; 5],
        };
        let (mut e, mut out) = (vec![0.0; 5], vec![0.0; 5]);
        for s in [1.0, 0.5, 0.0, -3.0] {
            let (lo, hi) = b.normalised(s, &mut e, &mut out);
            assert!(lo < hi);
            assert!((out[lo..hi].iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn reproduces_a_smooth_path_and_reaches_the_goal() {
        let (p, dt) = path(501);
        // (regression, RMSE bound): least squares fits far closer than LWR's local averages.
        for (reg, bound) in [(Regression::Lwr, 1e-2), (Regression::LeastSquares, 1e-3)] {
            let params = DmpParams::new(60).unwrap().with_regression(reg);
            let m = Dmp::fit(&params, &p, 501, 2, dt, None, None).unwrap();
            let tr = m.rollout(&RolloutSpec::default()).unwrap();
            let rmse = (tr
                .y
                .iter()
                .zip(&p)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                / 501.0)
                .sqrt();
            assert!(rmse < bound, "{reg:?}: rmse {rmse}");
            let settle = m
                .rollout(&RolloutSpec {
                    t_end: Some(4.0),
                    ..Default::default()
                })
                .unwrap();
            let last = settle.n_steps - 1;
            for d in 0..2 {
                assert!((settle.y[last * 2 + d] - m.goal()[d]).abs() < 1e-3);
                assert!(settle.yd[last * 2 + d].abs() < 1e-2);
            }
        }
    }

    #[test]
    fn batch_equals_single_rollouts_for_any_thread_count() {
        let (p, dt) = path(201);
        let m = Dmp::fit(&DmpParams::new(30).unwrap(), &p, 201, 2, dt, None, None).unwrap();
        let starts = [0.0, 0.0, 1.0, -1.0, 2.0, 0.5];
        let goals = [1.0, 1.0, 0.0, 0.0, -1.0, 3.0];
        let spec = RolloutSpec::default();
        let one = m.rollout_batch(&starts, &goals, 3, &spec, Some(1)).unwrap();
        let two = m.rollout_batch(&starts, &goals, 3, &spec, Some(2)).unwrap();
        assert_eq!(one, two);
        for b in 0..3 {
            let single = m
                .rollout(&RolloutSpec {
                    start: Some(starts[2 * b..2 * b + 2].to_vec()),
                    goal: Some(goals[2 * b..2 * b + 2].to_vec()),
                    ..Default::default()
                })
                .unwrap();
            assert_eq!(single, one[b]);
        }
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let (p, dt) = path(50);
        let params = DmpParams::new(10).unwrap();
        let mut bad = p.clone();
        bad[7] = f64::NAN;
        assert!(matches!(
            Dmp::fit(&params, &bad, 50, 2, dt, None, None),
            Err(LfdError::NonFinite { .. })
        ));
        assert!(Dmp::fit(&params, &p[..2], 1, 2, dt, None, None).is_err());
        assert!(Dmp::fit(&params, &p, 50, 2, 0.0, None, None).is_err());
        let m = Dmp::fit(&params, &p, 50, 2, dt, None, None).unwrap();
        let e = m
            .rollout(&RolloutSpec {
                goal: Some(vec![1.0]),
                ..Default::default()
            })
            .unwrap_err();
        assert!(e.to_string().contains("`goal`"));
        let e = m
            .rollout(&RolloutSpec {
                duration: Some(-1.0),
                ..Default::default()
            })
            .unwrap_err();
        assert!(e.to_string().contains("`duration`"));
        // rk4 refines a coarse output step by itself ...
        let coarse = RolloutSpec {
            n_steps: Some(3),
            ..Default::default()
        };
        let fine = RolloutSpec {
            n_steps: Some(51), // h = tau / 50 without sub-steps, as the coarse grid's
            ..Default::default()
        };
        let (a, b) = (m.rollout(&coarse).unwrap(), m.rollout(&fine).unwrap());
        for d in 0..2 {
            assert!((a.y[2 * 2 + d] - b.y[50 * 2 + d]).abs() < 1e-12);
        }
        // ... rk4-mp does not: a far too coarse step diverges, a ConvergenceError, not inf/NaN.
        let mp = Dmp::fit(
            &params.clone().with_integrator(Integrator::Rk4Mp),
            &p,
            50,
            2,
            dt,
            None,
            None,
        )
        .unwrap();
        let e = mp
            .rollout(&RolloutSpec {
                n_steps: Some(200),
                t_end: Some(1e5),
                ..Default::default()
            })
            .unwrap_err();
        assert!(matches!(e, LfdError::Convergence { .. }));
    }

    #[test]
    fn json_round_trip_is_exact_and_checked() {
        let (p, dt) = path(80);
        let m = Dmp::fit(&DmpParams::new(12).unwrap(), &p, 80, 2, dt, None, None).unwrap();
        let s = m.to_json().unwrap();
        assert_eq!(Dmp::from_json(&s).unwrap(), m);
        let broken = s.replace("\"n_basis\":12", "\"n_basis\":13");
        assert!(matches!(Dmp::from_json(&broken), Err(LfdError::Format(_))));
        assert!(matches!(Dmp::from_json("{}"), Err(LfdError::Format(_))));
    }
}
