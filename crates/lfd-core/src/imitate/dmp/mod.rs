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
//! One concept per file:
//!
//! * [`params`]: [`DmpParams`] and its option enums ([`Formulation`], [`Integrator`],
//!   [`ForcingRegression`]), checked once;
//! * [`basis`]: the phase `s(t)`, the centres `c_i` and widths `h_i`, and `F(s)`;
//! * [`formulation`]: the five forms of `h(s)` (2002, 2013, plain, invariant, hybrid), the
//!   [`similarity`] of the invariant form, the map of the hybrid one and the exact images of a learnt rollout;
//! * [`fit`]: the target forcing of a demonstration and its regression ([`Dmp::fit`]);
//! * [`compensation`]: the start compensation (a rollout from rest catches up with the
//!   demonstration over the first few percent of the movement);
//! * [`rollout`]: [`RolloutSpec`], the integration grid and the (batch) rollouts;
//! * [`integrate`]: the integration loop and the goal correction (`reach_goal`);
//! * [`perturbation`]: the return from an offset start (the homogeneous transformation system);
//! * the basis and the phase use the kernels' exponential, `crate::numeric::exp_neg`.
//!
//! This file holds the fitted model [`Dmp`], its accessors and its serde form, and
//! [`Trajectory`].

use serde::{Deserialize, Serialize};

use crate::{LfdError, Result};

mod basis;
mod compensation;
mod fit;
mod formulation;
pub(crate) mod integrate;
mod params;
pub(crate) mod perturbation;
mod rollout;

pub use fit::FitData;
use formulation::{hybrid_weights, DEGENERATE_AMPLITUDE};
pub(crate) use params::Integrator;
pub use params::{DmpParams, ForcingRegression, Formulation};
pub use rollout::RolloutSpec;
pub(crate) use rollout::MAX_TOTAL_SUBSTEPS;

/// Rollouts poll their cancellation hook every this many output steps.
pub const CANCEL_STEPS: usize = 4096;

/// A fitted discrete DMP for any number of dimensions. Serialisable (serde): the task model
/// stores it as is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dmp {
    pub(super) params: DmpParams,
    /// Weights, one row of `n_basis` per dimension.
    pub(super) weights: Vec<Vec<f64>>,
    /// Demonstrated start `y0`.
    pub(super) start: Vec<f64>,
    /// Demonstrated goal `g` (the last sample).
    pub(super) goal: Vec<f64>,
    /// The demonstration's velocity at its first sample (finite differences or given).
    pub(super) start_velocity: Vec<f64>,
    /// 2002 form: dimensions whose demonstrated amplitude `g - y0` is (near) zero.
    pub(super) degenerate: Vec<bool>,
    /// Sample spacing of the demonstration.
    pub(super) dt: f64,
    /// Number of demonstrated samples.
    pub(super) n_samples: usize,
    /// Hybrid form: each coordinate's weight of the 2002 scaling ([`formulation::hybrid_weights`];
    /// empty for the other forms).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub(super) scale_weights: Vec<f64>,
    /// The gains `k` of the start compensation ([`compensation`]), computed when first needed.
    #[serde(skip)]
    pub(super) compensation: compensation::GainsCache,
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

pub(super) fn check_vec(name: &str, v: &[f64], dim: usize) -> Result<()> {
    if v.len() != dim {
        return Err(LfdError::shape(
            name,
            format!("({dim},)"),
            format!("({},)", v.len()),
        ));
    }
    crate::error::check_finite(name, v)
}

impl Dmp {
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
    pub(crate) fn validate(&self) -> Result<()> {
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
        let hybrid = self.params.formulation == Formulation::Hybrid;
        if self.scale_weights.len() != if hybrid { dim } else { 0 }
            || self.scale_weights.iter().any(|w| !(0.0..=1.0).contains(w))
        {
            return bad("scale_weights must hold one weight in [0, 1] per dimension for the hybrid form, none otherwise");
        }
        for d in 0..dim {
            if hybrid && self.scale_weights[d] > 0.0 && self.goal[d] == self.start[d] {
                return bad("scale_weights must be 0 where the goal equals the start");
            }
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

/// A smooth 2-D test path of `n` samples on `[0, 1]` that starts at rest, and its spacing.
#[cfg(test)]
pub(crate) fn test_path(n: usize) -> (Vec<f64>, f64) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dmp::test_path as path;

    #[test]
    fn json_round_trip_is_exact_and_checked() {
        let (p, dt) = path(80);
        let m = Dmp::fit(
            &DmpParams::new(12).unwrap(),
            FitData::new(&p, 80, 2, dt),
            &crate::error::never,
        )
        .unwrap();
        let s = m.to_json().unwrap();
        assert_eq!(Dmp::from_json(&s).unwrap(), m);
        let broken = s.replace("\"n_basis\":12", "\"n_basis\":13");
        assert!(matches!(Dmp::from_json(&broken), Err(LfdError::Format(_))));
        assert!(matches!(Dmp::from_json("{}"), Err(LfdError::Format(_))));
    }

    #[test]
    fn loads_a_version_1_model_saved_by_an_earlier_lfd() {
        // `lfd.DMP(n_basis=12, formulation="2002", regression="lwr").fit(...).to_dict()`, written
        // by lfd before the split of dmp.rs and the rename of its `Regression` enum.
        let file: serde_json::Value = serde_json::from_str(include_str!(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../tests/data/dmp_v1_lwr.json"
        )))
        .unwrap();
        assert_eq!(file["version"], 1);
        let m = Dmp::from_json(&file["model"].to_string()).unwrap();
        assert_eq!(m.params().regression(), ForcingRegression::Lwr);
        assert_eq!(m.params().formulation(), Formulation::Ijspeert2002);
        assert_eq!((m.dim(), m.n_samples(), m.params().n_basis()), (2, 60, 12));
        // Written back with the same spelling.
        let again: serde_json::Value = serde_json::from_str(&m.to_json().unwrap()).unwrap();
        assert_eq!(again, file["model"]);
    }
}
