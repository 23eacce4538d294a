//! IOC settings: [`IocParams`] and [`GradientMode`], checked once, here.
//!
//! Every setting goes through one `with_*` setter that checks it; [`IocParams::validate`] runs
//! the same checks over a whole value (e.g. one read from a file), so a value of this type is
//! always valid. The option string of the gradient (`"exact"`, `"fd"`) is parsed here too
//! ([`GradientMode::parse`]).
//!
//! ```text
//! F(theta) = L(theta) + lambda ||theta - theta_0||^2,   lambda = prior_weight * l^2
//! ```
//!
//! `n_starts` L-BFGS starts of at most `max_iter` iterations each; the first from `init` (or the
//! clearance-based start), the others perturbed in log space by `N(0, start_spread^2)` from a
//! [`crate::numeric::SplitMix64`] seeded by `seed`. The first step has length `first_step`, a
//! start converges when `|grad F| < gtol |grad F(theta_start)|`; `fd_step` is the step `h` of
//! the central differences `(L(theta + h e_k) - L(theta - h e_k)) / 2h`.

use crate::error::{check_at_least, check_finite, check_positive, LfdError, Result};
use crate::mpc::MpcParams;
use crate::numeric::check_threads;
use crate::reward::Reward;
use serde::{Deserialize, Serialize};

/// How the gradient of the loss is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum GradientMode {
    /// Implicit differentiation of the closed-loop MPC path (default).
    Exact,
    /// Central differences in log space (`2 n_theta` forward solves per demo).
    FiniteDifference,
}

impl GradientMode {
    /// The mode named `"exact"` or `"fd"` (the names of the Python API).
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "exact" => Ok(GradientMode::Exact),
            "fd" => Ok(GradientMode::FiniteDifference),
            other => Err(LfdError::invalid(
                "gradient",
                format!("expected \"exact\" or \"fd\", got {other:?}"),
            )),
        }
    }

    /// The name [`GradientMode::parse`] reads.
    pub fn name(self) -> &'static str {
        match self {
            GradientMode::Exact => "exact",
            GradientMode::FiniteDifference => "fd",
        }
    }
}

/// Validated IOC settings. Defaults (set in [`IocParams::new`]): default MPC, `n_starts = 1`,
/// `seed = 0`, `max_iter = 100`, exact gradient, `init = None` (from the clearances),
/// `fd_step = 1e-5`, `first_step = 0.3`, `start_spread = 0.5`, `gtol = 1e-9`,
/// `identifiability_threshold = 1e-2`, `prior_weight = 1e-6`, all threads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IocParams {
    pub(super) classes: Vec<String>,
    pub(super) mpc: MpcParams,
    pub(super) n_starts: usize,
    pub(super) seed: u64,
    pub(super) max_iter: usize,
    pub(super) gradient: GradientMode,
    pub(super) init: Option<Vec<f64>>,
    pub(super) fd_step: f64,
    pub(super) first_step: f64,
    pub(super) start_spread: f64,
    pub(super) gtol: f64,
    pub(super) identifiability_threshold: f64,
    #[serde(default = "default_prior_weight")]
    pub(super) prior_weight: f64,
    pub(super) n_threads: Option<usize>,
}

fn default_prior_weight() -> f64 {
    DEFAULT_PRIOR_WEIGHT
}

/// Default of [`IocParams::with_prior_weight`].
pub(crate) const DEFAULT_PRIOR_WEIGHT: f64 = 1e-6;

fn check_classes(classes: &[String]) -> Result<()> {
    for (i, c) in classes.iter().enumerate() {
        if c.is_empty() {
            return Err(LfdError::invalid(
                "classes",
                "class names must be non-empty",
            ));
        }
        if classes[..i].contains(c) {
            return Err(LfdError::invalid(
                "classes",
                format!("class {c:?} given twice"),
            ));
        }
    }
    Ok(())
}

fn check_init(init: &Option<Vec<f64>>) -> Result<()> {
    match init {
        Some(v) => check_finite("init", v),
        None => Ok(()),
    }
}

fn check_start_spread(s: f64) -> Result<f64> {
    if s.is_finite() && s >= 0.0 {
        Ok(s)
    } else {
        Err(LfdError::invalid(
            "start_spread",
            format!("must be >= 0, got {s}"),
        ))
    }
}

fn check_prior_weight(w: f64) -> Result<f64> {
    if w.is_finite() && w >= 0.0 {
        Ok(w)
    } else {
        Err(LfdError::invalid(
            "prior_weight",
            format!("must be >= 0 and finite, got {w}"),
        ))
    }
}

impl IocParams {
    /// Settings for learning one `Rinv` per class of `classes` (unique, non-empty names). With no
    /// class there is only `Q`, which demos without obstacles do not determine (the plans are the
    /// nominal path whatever `Q`): the fit ends at its start with [`super::Termination::ZeroGradient`]
    /// (see [`super::driver`]'s clearance-based start for the value of `Q`).
    pub fn new(classes: Vec<String>) -> Result<Self> {
        check_classes(&classes)?;
        Ok(IocParams {
            classes,
            mpc: MpcParams::default(),
            n_starts: 1,
            seed: 0,
            max_iter: 100,
            gradient: GradientMode::Exact,
            init: None,
            fd_step: 1e-5,
            first_step: 0.3,
            start_spread: 0.5,
            gtol: 1e-9,
            identifiability_threshold: 1e-2,
            prior_weight: DEFAULT_PRIOR_WEIGHT,
            n_threads: None,
        })
    }

    #[cfg(test)]
    /// Runs every setter's check over this value (for one that did not come through the setters,
    /// e.g. deserialised).
    pub(crate) fn validate(&self) -> Result<()> {
        check_classes(&self.classes)?;
        check_at_least("n_starts", self.n_starts, 1)?;
        check_at_least("max_iter", self.max_iter, 1)?;
        check_init(&self.init)?;
        check_positive("fd_step", self.fd_step)?;
        check_positive("first_step", self.first_step)?;
        check_start_spread(self.start_spread)?;
        check_positive("gtol", self.gtol)?;
        check_positive("identifiability_threshold", self.identifiability_threshold)?;
        check_prior_weight(self.prior_weight)?;
        check_threads(self.n_threads)
    }

    /// MPC settings of the forward solves.
    pub fn with_mpc(mut self, mpc: MpcParams) -> Self {
        self.mpc = mpc;
        self
    }
    /// Number of seeded starts (`>= 1`).
    pub fn with_n_starts(mut self, n: usize) -> Result<Self> {
        check_at_least("n_starts", n, 1)?;
        self.n_starts = n;
        Ok(self)
    }
    /// Seed of the start perturbations.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
    /// L-BFGS iteration cap per start (`>= 1`).
    pub fn with_max_iter(mut self, n: usize) -> Result<Self> {
        check_at_least("max_iter", n, 1)?;
        self.max_iter = n;
        Ok(self)
    }
    /// Gradient mode.
    pub fn with_gradient(mut self, g: GradientMode) -> Self {
        self.gradient = g;
        self
    }
    /// Initial log-parameters (`p (1 + K)` values), or `None` for the clearance-based start.
    /// Their number is checked against the demos' `p` by the fit.
    pub fn with_init(mut self, init: Option<Vec<f64>>) -> Result<Self> {
        check_init(&init)?;
        self.init = init;
        Ok(self)
    }
    /// Step of the central differences in log space (`> 0`).
    pub fn with_fd_step(mut self, h: f64) -> Result<Self> {
        self.fd_step = check_positive("fd_step", h)?;
        Ok(self)
    }
    /// Length of the first L-BFGS step in log space (`> 0`).
    pub fn with_first_step(mut self, s: f64) -> Result<Self> {
        self.first_step = check_positive("first_step", s)?;
        Ok(self)
    }
    /// Standard deviation of the start perturbations in log space (`>= 0`).
    pub fn with_start_spread(mut self, s: f64) -> Result<Self> {
        self.start_spread = check_start_spread(s)?;
        Ok(self)
    }
    /// Gradient tolerance relative to the first step's gradient (`> 0`).
    pub fn with_gtol(mut self, g: f64) -> Result<Self> {
        self.gtol = check_positive("gtol", g)?;
        Ok(self)
    }
    /// Relative profile sensitivity below which a component is flagged (`> 0`).
    pub fn with_identifiability_threshold(mut self, t: f64) -> Result<Self> {
        self.identifiability_threshold = check_positive("identifiability_threshold", t)?;
        Ok(self)
    }
    /// Weight `w` of the log-space prior (`>= 0`; 0 turns it off): the objective is
    /// `L(theta) + w l^2 ||theta - theta_0||^2`, `l` the largest coordinate range of the nominal
    /// path, `theta_0` the initial log-parameters (see the module docs of [`super`]).
    pub fn with_prior_weight(mut self, w: f64) -> Result<Self> {
        self.prior_weight = check_prior_weight(w)?;
        Ok(self)
    }
    /// Threads of the parallel forward solves (`None`: all cores).
    pub fn with_n_threads(mut self, n: Option<usize>) -> Result<Self> {
        check_threads(n)?;
        self.n_threads = n;
        Ok(self)
    }

    /// The classes learnt.
    pub fn classes(&self) -> &[String] {
        &self.classes
    }
    /// Number of starts.
    pub fn n_starts(&self) -> usize {
        self.n_starts
    }
    /// Seed of the start perturbations.
    pub fn seed(&self) -> u64 {
        self.seed
    }
    /// Iteration cap per start.
    pub fn max_iter(&self) -> usize {
        self.max_iter
    }
    /// Gradient mode.
    pub fn gradient(&self) -> GradientMode {
        self.gradient
    }
    /// Initial log-parameters, if given.
    pub fn init(&self) -> Option<&[f64]> {
        self.init.as_deref()
    }
    /// Step of the central differences.
    pub fn fd_step(&self) -> f64 {
        self.fd_step
    }
    /// Length of the first step.
    pub fn first_step(&self) -> f64 {
        self.first_step
    }
    /// Standard deviation of the start perturbations.
    pub fn start_spread(&self) -> f64 {
        self.start_spread
    }
    /// Relative gradient tolerance.
    pub fn gtol(&self) -> f64 {
        self.gtol
    }
    /// Flagging threshold of the relative profile sensitivity.
    pub fn identifiability_threshold(&self) -> f64 {
        self.identifiability_threshold
    }
    /// Weight of the log-space prior.
    pub fn prior_weight(&self) -> f64 {
        self.prior_weight
    }
    /// Threads of the forward solves (`None`: all cores).
    pub fn n_threads(&self) -> Option<usize> {
        self.n_threads
    }
}

/// The log-parameters `theta = log([diag Q, diag Rinv_c ...])` of `reward` with the classes in
/// the order of `classes` (the IOC's order), for an `init` (error named `name`) or a loss
/// evaluation. Every class of `classes` must have an `Rinv` in `reward`.
pub fn reward_theta(reward: &Reward, classes: &[String], name: &str) -> Result<Vec<f64>> {
    let missing: Vec<&String> = classes
        .iter()
        .filter(|c| !reward.classes().contains(c))
        .collect();
    if !missing.is_empty() {
        return Err(LfdError::invalid(
            name,
            format!("has no R_inv for the classes {missing:?}"),
        ));
    }
    let ordered = classes
        .iter()
        .map(|c| {
            let k = reward.classes().iter().position(|x| x == c).unwrap_or(0);
            (c.clone(), reward.r_inv(k).to_vec())
        })
        .collect();
    Ok(Reward::new(reward.q().to_vec(), ordered)?.theta())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn setters_check_and_validate_agrees() {
        let p = IocParams::new(vec!["a".into()]).unwrap();
        assert!(p.validate().is_ok());
        assert!(IocParams::new(vec![]).is_ok()); // only Q: demos without obstacles
        assert!(IocParams::new(vec!["".into()]).is_err());
        assert!(IocParams::new(vec!["a".into(), "a".into()]).is_err());
        assert!(p.clone().with_n_starts(0).is_err());
        assert!(p.clone().with_fd_step(0.0).is_err());
        assert!(p.clone().with_start_spread(-1.0).is_err());
        assert!(p.clone().with_prior_weight(f64::NAN).is_err());
        assert!(p.clone().with_init(Some(vec![f64::INFINITY])).is_err());
        let mut bad = p.clone();
        bad.gtol = -1.0;
        assert!(matches!(
            bad.validate(),
            Err(LfdError::InvalidParameter { name, .. }) if name == "gtol"
        ));
    }

    #[test]
    fn reward_theta_follows_the_given_class_order() {
        let r = Reward::new(
            vec![1.0, 2.0],
            vec![("a".into(), vec![3.0, 4.0]), ("b".into(), vec![5.0, 6.0])],
        )
        .unwrap();
        let th = reward_theta(&r, &["b".into(), "a".into()], "init").unwrap();
        let want: Vec<f64> = [1.0f64, 2.0, 5.0, 6.0, 3.0, 4.0]
            .iter()
            .map(|v| v.ln())
            .collect();
        assert_eq!(th, want);
        assert!(matches!(
            reward_theta(&r, &["c".into()], "init"),
            Err(LfdError::InvalidParameter { name, .. }) if name == "init"
        ));
    }

    #[test]
    fn gradient_names_round_trip() {
        for g in [GradientMode::Exact, GradientMode::FiniteDifference] {
            assert_eq!(GradientMode::parse(g.name()).unwrap(), g);
        }
        assert!(matches!(
            GradientMode::parse("newton"),
            Err(LfdError::InvalidParameter { name, .. }) if name == "gradient"
        ));
    }
}
