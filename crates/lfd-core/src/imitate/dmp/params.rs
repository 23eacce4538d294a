//! The DMP's hyper-parameters: [`DmpParams`] and its option enums, each checked once.
//!
//! * [`Formulation`] (`"2002"`, `"2013"`, `"plain"`, `"invariant"`): the transformation system,
//!   see [`super::formulation`].
//! * [`Integrator`] (`"euler"`, `"rk4"`, `"rk4-mp"`): how a rollout is integrated, see
//!   [`super::rollout`].
//! * [`ForcingRegression`] (`"lwr"`, `"ls"`, `"rollout"`, `"rollout-learnt"`): how the forcing weights are learnt, see [`super::fit`].
//! * gains `alpha_z, beta_z > 0` of `tau dz/dt = alpha_z (beta_z (g - y) - z) + h(s)`
//!   (`beta_z = alpha_z / 4` is critically damped), phase decay `alpha_s > 0`
//!   (`s(tau) = exp(-alpha_s)`), basis `n_basis >= 1` with `overlap` in `(0, 1)` or explicit
//!   `widths > 0` (see [`super::basis`]), `substeps >= 1`, `ridge >= 0`, and the flags
//!   `reach_goal` and `rest_at_end`.
//!
//! Every `with_*` setter checks its value and names it in its error; [`DmpParams::validate`]
//! re-runs the same setters (after deserialisation), so there is one check per setting.

use crate::error::check_positive;
use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::{LfdError, Result};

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
    /// Per coordinate: the 2002 form's scaling `(g' - y0') / (g - y0)` where the demonstrated
    /// amplitude spans the coordinate's range, the invariant form's similarity where it does not
    /// (start and goal level), blended in between (see [`super::formulation`]).
    #[serde(rename = "hybrid")]
    Hybrid,
}

impl Formulation {
    /// Parses `"2002"`, `"2013"`, `"plain"`, `"invariant"` or `"hybrid"`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "2002" => Ok(Formulation::Ijspeert2002),
            "2013" => Ok(Formulation::Pastor2013),
            "plain" => Ok(Formulation::Plain),
            "invariant" => Ok(Formulation::Invariant),
            "hybrid" => Ok(Formulation::Hybrid),
            _ => Err(LfdError::invalid(
                "formulation",
                format!(
                    "must be \"2013\", \"2002\", \"plain\", \"invariant\" or \"hybrid\", got {s:?}"
                ),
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
            Formulation::Hybrid => "hybrid",
        }
    }

    /// Whether the forcing vector is transformed by a full matrix `A` per rollout (the
    /// invariant and hybrid forms; learnt unscaled).
    pub fn full_map(&self) -> bool {
        matches!(self, Formulation::Invariant | Formulation::Hybrid)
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
    /// The layout of the phase and forcing grid of a rollout: grid points per integration step
    /// (2 for RK4: half steps), extra points past the last step, and the offset of a step's first
    /// point (`rk4-mp` reads the forcing one step late).
    pub(super) fn grid_layout(self) -> (usize, usize, usize) {
        match self {
            Integrator::Euler => (1, 0, 0),
            Integrator::Rk4 => (2, 0, 0),
            Integrator::Rk4Mp => (2, 2, 2),
        }
    }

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

/// How the forcing weights are learnt (named apart from `gmr::Regression`, an unrelated type:
/// the fitted conditional of a mixture). Spelt `"lwr"` / `"ls"` / `"rollout"` / `"rollout-learnt"`
/// in files and in Python.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ForcingRegression {
    /// Locally weighted regression: each weight its own weighted fit,
    /// `w_i = sum_k psi_i s_k f_k / (sum_k psi_i s_k^2 + ridge)`.
    #[serde(rename = "lwr")]
    Lwr,
    /// Global ridge least squares on the normalised features:
    /// `w = (X^T X + ridge I)^-1 X^T f` (pseudo-inverse when singular).
    #[serde(rename = "ls")]
    LeastSquares,
    /// Rollout-matched ridge least squares: the weights that bring the default rollout from rest
    /// (the discrete one, with the model's integrator and goal correction) closest to the
    /// demonstration, `min ||S w - (y - y_free) / k||^2 + ridge tr(S^T S) / tr(X^T X) ||w||^2`
    /// (see `super::matched`).
    #[serde(rename = "rollout")]
    Rollout,
    /// As [`ForcingRegression::Rollout`], matched to the rollout started with the learnt start
    /// velocity (`RolloutSpec::learnt_start_velocity`) instead of from rest.
    #[serde(rename = "rollout-learnt")]
    RolloutLearnt,
}

impl ForcingRegression {
    /// Parses `"lwr"`, `"ls"`, `"rollout"` or `"rollout-learnt"`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "lwr" => Ok(ForcingRegression::Lwr),
            "ls" => Ok(ForcingRegression::LeastSquares),
            "rollout" => Ok(ForcingRegression::Rollout),
            "rollout-learnt" => Ok(ForcingRegression::RolloutLearnt),
            _ => Err(LfdError::invalid(
                "regression",
                format!("must be \"lwr\", \"ls\", \"rollout\" or \"rollout-learnt\", got {s:?}"),
            )),
        }
    }

    /// The name accepted by [`ForcingRegression::parse`].
    pub fn as_str(&self) -> &'static str {
        match self {
            ForcingRegression::Lwr => "lwr",
            ForcingRegression::LeastSquares => "ls",
            ForcingRegression::Rollout => "rollout",
            ForcingRegression::RolloutLearnt => "rollout-learnt",
        }
    }
}

/// `FromStr` and `Display` of the option enums, through their `parse` / `as_str` (the one
/// place where the option strings are read and written, for Rust and for the bindings).
macro_rules! option_strings {
    ($($t:ty),*) => {$(
        impl FromStr for $t {
            type Err = LfdError;
            fn from_str(s: &str) -> Result<Self> {
                <$t>::parse(s)
            }
        }
        impl fmt::Display for $t {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.as_str())
            }
        }
    )*};
}
option_strings!(Formulation, Integrator, ForcingRegression);

/// Validated DMP hyper-parameters. Build with [`DmpParams::default`] or [`DmpParams::new`] and
/// the `with_*` setters; every setter checks its value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DmpParams {
    pub(super) n_basis: usize,
    pub(super) formulation: Formulation,
    pub(super) alpha_z: f64,
    pub(super) beta_z: f64,
    pub(super) alpha_s: f64,
    pub(super) overlap: f64,
    pub(super) widths: Option<Vec<f64>>,
    pub(super) integrator: Integrator,
    pub(super) substeps: usize,
    pub(super) regression: ForcingRegression,
    pub(super) ridge: f64,
    /// Blend the end error of the integration out over the movement (see the module docs).
    /// Absent in files written before it existed: on.
    #[serde(default = "default_true")]
    pub(super) reach_goal: bool,
    /// Set the demonstration's final velocity and acceleration to zero when fitting.
    /// Absent in files written before it existed: on (those models were fitted so).
    #[serde(default = "default_true")]
    pub(super) rest_at_end: bool,
    /// Compensate a rollout's start velocity ([`super::compensation`]). Absent in files written
    /// before it existed: off (those models were rolled out without it).
    #[serde(default, skip_serializing_if = "is_false")]
    pub(super) start_compensation: bool,
}

fn is_false(v: &bool) -> bool {
    !*v
}

fn default_true() -> bool {
    true
}

impl Default for DmpParams {
    /// The defaults: `n_basis = 100`, `formulation = 2013`, `alpha_z = 25`,
    /// `beta_z = alpha_z / 4 = 6.25` (critically damped), `alpha_s = -ln(0.01)` (the phase falls to
    /// 0.01 at the end of the movement), `overlap = 0.5`, widths from the overlap,
    /// `integrator = rk4`, `substeps = 1`, `regression = ls`, `ridge = 1e-6`, `reach_goal = true`,
    /// `rest_at_end = false`, `start_compensation = true`.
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
            regression: ForcingRegression::LeastSquares,
            ridge: 1e-6,
            reach_goal: true,
            rest_at_end: false,
            start_compensation: true,
        }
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
        self.alpha_z = check_positive("alpha_z", v)?;
        Ok(self)
    }

    /// Damping ratio gain `beta_z > 0` (`alpha_z / 4` is critically damped).
    pub fn with_beta_z(mut self, v: f64) -> Result<Self> {
        self.beta_z = check_positive("beta_z", v)?;
        Ok(self)
    }

    /// Phase decay `alpha_s > 0`: `s(tau) = exp(-alpha_s)`.
    pub fn with_alpha_s(mut self, v: f64) -> Result<Self> {
        self.alpha_s = check_positive("alpha_s", v)?;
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
    pub fn with_regression(mut self, r: ForcingRegression) -> Self {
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

    /// Whether [`Dmp::fit`] learns the start compensation ([`super::compensation`]): a rollout
    /// started at another velocity than the one its weights were fitted for (from rest, for
    /// `"ls"`) catches up over the first few percent of the movement instead of lagging the demonstration.
    pub fn with_start_compensation(mut self, on: bool) -> Self {
        self.start_compensation = on;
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
    pub fn regression(&self) -> ForcingRegression {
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
    /// Whether rollouts compensate their start velocity.
    pub fn start_compensation(&self) -> bool {
        self.start_compensation
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn option_strings_round_trip_and_keep_their_file_spelling() {
        for r in [ForcingRegression::Lwr, ForcingRegression::LeastSquares] {
            assert_eq!(r.to_string().parse::<ForcingRegression>().unwrap(), r);
            // The model-file spelling (serde) is the option string.
            assert_eq!(serde_json::to_string(&r).unwrap(), format!("\"{r}\""));
        }
        assert_eq!(
            "ls".parse::<ForcingRegression>().unwrap(),
            ForcingRegression::LeastSquares
        );
        for f in ["2002", "2013", "plain", "invariant"] {
            assert_eq!(f.parse::<Formulation>().unwrap().to_string(), f);
        }
        for i in ["euler", "rk4", "rk4-mp"] {
            assert_eq!(i.parse::<Integrator>().unwrap().to_string(), i);
        }
        let e = "qr".parse::<ForcingRegression>().unwrap_err();
        assert!(e.to_string().contains("`regression`"), "{e}");
    }
}
