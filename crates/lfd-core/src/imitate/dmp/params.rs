//! The DMP's hyper-parameters: [`DmpParams`] and its option enums, each checked once.
//!
//! The settings (issue 25: the ones a benchmark, the task model or the paper needs):
//!
//! * [`Formulation`] (`"2013"`, `"2002"`, `"plain"`, `"invariant"`, `"hybrid"`): the
//!   transformation system, see [`super::formulation`];
//! * gains `alpha_z, beta_z > 0` of `tau dz/dt = alpha_z (beta_z (g - y) - z) + h(s)`
//!   (`beta_z = alpha_z / 4`, critically damped, unless given) and phase decay `alpha_s > 0`
//!   (`s(tau) = exp(-alpha_s)`; default `-ln 0.01`), [`DmpParams::with_gains`];
//! * `n_basis >= 1` Gaussians (see [`super::basis`]);
//! * [`ForcingRegression`] (`"ls"`, `"lwr"`) and its `ridge >= 0`, see [`super::fit`].
//!
//! The other fields are fixed: the basis `overlap` 0.5, the RK4 integrator with `substeps = 1`
//! (more where the output step is coarse), the goal correction `reach_goal` on, `rest_at_end`
//! off and the start compensation on. [`DmpParams::movement_primitives_compatible`] sets them
//! to movement_primitives' values (overlap 0.8, its late RK4 step `"rk4-mp"`, no goal
//! correction, the final velocity zeroed, no compensation), and model files keep whatever they
//! were fitted with (`widths`, `"euler"`, `substeps`: the serde form is unchanged, so every
//! file written before issue 25 loads and rolls out as it did). A file fitted with the removed
//! rollout-matched regression (`"rollout"`, `"rollout-learnt"`) fails to load with serde's
//! "unknown variant" error naming the value: its weights mean something no rollout of this
//! version reproduces.
//!
//! Every `with_*` setter checks its value and names it in its error; [`DmpParams::validate`]
//! re-runs the same checks (after deserialisation), so there is one check per setting.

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
    /// Parses `"2002"`, `"2013"`, `"plain"`, `"invariant"` or `"hybrid"` (through `FromStr`).
    fn parse(s: &str) -> Result<Self> {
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

    /// The name accepted by [`Formulation::parse`] (through `Display`).
    fn as_str(&self) -> &'static str {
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
    pub(crate) fn full_map(&self) -> bool {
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
}

/// How the forcing weights are learnt (named apart from `gmr::Regression`, an unrelated type:
/// the fitted conditional of a mixture). Spelt `"lwr"` / `"ls"` in files and in Python.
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
}

impl ForcingRegression {
    /// Parses `"lwr"` or `"ls"` (through `FromStr`).
    fn parse(s: &str) -> Result<Self> {
        match s {
            "lwr" => Ok(ForcingRegression::Lwr),
            "ls" => Ok(ForcingRegression::LeastSquares),
            _ => Err(LfdError::invalid(
                "regression",
                format!("must be \"ls\" or \"lwr\", got {s:?}"),
            )),
        }
    }

    /// The name accepted by [`ForcingRegression::parse`] (through `Display`).
    fn as_str(&self) -> &'static str {
        match self {
            ForcingRegression::Lwr => "lwr",
            ForcingRegression::LeastSquares => "ls",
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
option_strings!(Formulation, ForcingRegression);

/// Validated DMP hyper-parameters. Build with [`DmpParams::default`] or [`DmpParams::new`] and
/// the `with_*` setters; every setter checks its value. The serde form holds every field (the
/// fixed ones too), as files have since version 1; an unknown field is an error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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
    pub(crate) fn new(n_basis: usize) -> Result<Self> {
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

    /// Spring gain `alpha_z > 0`, damper gain `beta_z > 0` (default `alpha_z / 4`: critically
    /// damped) and phase decay `alpha_s > 0` (default `-ln 0.01`: the phase is 0.01 at the end of
    /// the movement, `s(tau) = exp(-alpha_s)`).
    pub fn with_gains(
        mut self,
        alpha_z: f64,
        beta_z: Option<f64>,
        alpha_s: Option<f64>,
    ) -> Result<Self> {
        self.alpha_z = check_positive("alpha_z", alpha_z)?;
        self.beta_z = check_positive("beta_z", beta_z.unwrap_or(alpha_z / 4.0))?;
        self.alpha_s = check_positive("alpha_s", alpha_s.unwrap_or(-(0.01f64.ln())))?;
        Ok(self)
    }

    /// movement_primitives' DMP (v0.9) with its defaults and `n_basis` basis functions: the
    /// `"2013"` form with `smooth_scaling`, else `"plain"`; the default gains; overlap 0.8; ridge
    /// 0 (its least squares, pseudo-inverse); its RK4 step (`"rk4-mp"`, one step per sample); the
    /// final velocity and acceleration zeroed; no goal correction and no start compensation.
    /// A rollout equals its `open_loop()` after `imitate(T, Y)`.
    pub fn movement_primitives_compatible(n_basis: usize, smooth_scaling: bool) -> Result<Self> {
        let mut p = DmpParams::new(n_basis)?.with_formulation(match smooth_scaling {
            true => Formulation::Pastor2013,
            false => Formulation::Plain,
        });
        p.overlap = 0.8;
        p.integrator = Integrator::Rk4Mp;
        p.ridge = 0.0;
        p.reach_goal = false;
        p.rest_at_end = true;
        p.start_compensation = false;
        Ok(p)
    }

    /// Value in `(0, 1)` each Gaussian takes at its neighbour's centre (sets the widths
    /// `h_i = -ln(overlap) / (c_{i+1} - c_i)^2`, the last one copying its neighbour's).
    pub(crate) fn with_overlap(mut self, v: f64) -> Result<Self> {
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
    pub(crate) fn with_widths(mut self, widths: Option<Vec<f64>>) -> Result<Self> {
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

    #[cfg(test)]
    /// The integration scheme.
    pub(crate) fn with_integrator(mut self, i: Integrator) -> Self {
        self.integrator = i;
        self
    }

    /// Minimum integration sub-steps per output step (>= 1; `euler` / `rk4` take more when the
    /// output step is coarse, see `Dmp::rollout`).
    pub(crate) fn with_substeps(mut self, n: usize) -> Result<Self> {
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

    #[cfg(test)]
    /// Whether rollouts blend their end error out so that they end at the goal (see the module
    /// docs, "Reaching the goal").
    pub(crate) fn with_reach_goal(mut self, on: bool) -> Self {
        self.reach_goal = on;
        self
    }

    #[cfg(test)]
    /// Whether [`Dmp::fit`] learns the start compensation ([`super::compensation`]): a rollout
    /// started at another velocity than the one its weights were fitted for (from rest, for
    /// `"ls"`) catches up over the first few percent of the movement instead of lagging the demonstration.
    pub(crate) fn with_start_compensation(mut self, on: bool) -> Self {
        self.start_compensation = on;
        self
    }

    /// Serialises to the model files' form (every field).
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string(self).map_err(|e| LfdError::Format(e.to_string()))
    }

    /// Reads [`DmpParams::to_json`]'s form (and that of every earlier file: fields added later
    /// take the values those files were fitted with), checking every field.
    pub fn from_json(s: &str) -> Result<DmpParams> {
        let p: DmpParams = serde_json::from_str(s).map_err(|e| LfdError::Format(e.to_string()))?;
        p.validate()
            .map_err(|e| LfdError::Format(format!("params: {e}")))?;
        Ok(p)
    }

    /// Re-checks every field (used after deserialisation).
    pub(crate) fn validate(&self) -> Result<()> {
        let p = DmpParams::default()
            .with_n_basis(self.n_basis)?
            .with_gains(self.alpha_z, Some(self.beta_z), Some(self.alpha_s))?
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
    /// Sub-steps per output step.
    pub(crate) fn substeps(&self) -> usize {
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
    pub(crate) fn reach_goal(&self) -> bool {
        self.reach_goal
    }
    /// Whether the fit zeroes the final velocity and acceleration.
    pub(crate) fn rest_at_end(&self) -> bool {
        self.rest_at_end
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_validate_with_named_errors() {
        let e = DmpParams::new(0).unwrap_err();
        assert!(e.to_string().contains("`n_basis`"));
        let gains = |a, b, s| DmpParams::default().with_gains(a, b, s).err();
        for (name, r) in [
            ("alpha_z", gains(-1.0, None, None)),
            ("beta_z", gains(25.0, Some(f64::NAN), None)),
            ("alpha_s", gains(25.0, None, Some(0.0))),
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
        // The gains' defaults are the core's: critically damped, phase 0.01 at the end.
        let p = DmpParams::default().with_gains(40.0, None, None).unwrap();
        assert_eq!((p.beta_z(), p.alpha_s()), (10.0, -(0.01f64.ln())));
        assert_eq!(
            p,
            DmpParams::default()
                .with_gains(40.0, Some(10.0), None)
                .unwrap()
        );
    }

    #[test]
    fn option_strings_round_trip_and_keep_their_file_spelling() {
        for r in [ForcingRegression::Lwr, ForcingRegression::LeastSquares] {
            assert_eq!(r.to_string().parse::<ForcingRegression>().unwrap(), r);
            // The model-file spelling (serde) is the option string.
            assert_eq!(serde_json::to_string(&r).unwrap(), format!("\"{r}\""));
        }
        for f in ["2002", "2013", "plain", "invariant", "hybrid"] {
            assert_eq!(f.parse::<Formulation>().unwrap().to_string(), f);
        }
        for (i, s) in [
            (Integrator::Euler, "euler"),
            (Integrator::Rk4, "rk4"),
            (Integrator::Rk4Mp, "rk4-mp"),
        ] {
            assert_eq!(serde_json::to_string(&i).unwrap(), format!("\"{s}\""));
        }
        let e = "rollout".parse::<ForcingRegression>().unwrap_err();
        assert!(e.to_string().contains("`regression`"), "{e}");
    }

    #[test]
    fn files_keep_their_fields_and_removed_options_fail_clearly() {
        // Every field is written, the fixed ones too; a file of an earlier version (without the
        // later fields) loads with the values it was fitted with.
        let p = DmpParams::movement_primitives_compatible(7, false).unwrap();
        assert_eq!(DmpParams::from_json(&p.to_json().unwrap()).unwrap(), p);
        let mut v: serde_json::Value =
            serde_json::from_str(&DmpParams::default().to_json().unwrap()).unwrap();
        let m = v.as_object_mut().unwrap();
        for k in ["reach_goal", "rest_at_end", "start_compensation"] {
            m.remove(k);
        }
        let old = DmpParams::from_json(&v.to_string()).unwrap();
        assert!(old.reach_goal() && old.rest_at_end() && !old.start_compensation);
        v["regression"] = "rollout".into();
        let e = DmpParams::from_json(&v.to_string())
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown variant `rollout`"), "{e}");
        v["regression"] = "ls".into();
        v["integratr"] = "rk4".into();
        assert!(DmpParams::from_json(&v.to_string()).is_err());
    }
}
