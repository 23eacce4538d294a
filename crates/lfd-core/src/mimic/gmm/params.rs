//! The validated settings of a Gaussian mixture fit.
//!
//! [`GmmParams`] holds `K` (`n_components >= 1`), the covariance shape ([`CovarianceType`]:
//! full `d x d` or diagonal), the stopping rule of EM (stop when the mean log-likelihood changes
//! by less than `tol >= 0`, or after `max_iter` iterations), the regularisation `reg_covar >= 0`
//! added to every covariance's diagonal, `n_init >= 1` initialisations (the one with the highest
//! final lower bound is kept), the initialisation ([`InitMethod`]: k-means labels or random
//! responsibilities, then one M-step; or user-given weights `pi` in `[0, 1]` with
//! `|sum pi - 1| <= 1e-8`, means and covariances or precisions, [`InitCovariances`]), the seed
//! of every random choice and the thread count. Every `with_*` setter checks its value once and
//! names the argument in its error; what needs the data (the dimension `d`, positive definiteness
//! of given covariances) is checked at fit.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::em::{fit, GmmFit};
use crate::{LfdError, Result};

/// Shape of the component covariances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CovarianceType {
    /// A full `d x d` covariance per component.
    Full,
    /// A diagonal covariance per component.
    Diag,
}

impl CovarianceType {
    /// `"full"` or `"diag"`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "full" => Ok(CovarianceType::Full),
            "diag" => Ok(CovarianceType::Diag),
            _ => Err(LfdError::invalid(
                "covariance_type",
                format!("must be \"full\" or \"diag\", got {s:?}"),
            )),
        }
    }
    /// The name used by [`CovarianceType::parse`].
    pub fn as_str(&self) -> &'static str {
        match self {
            CovarianceType::Full => "full",
            CovarianceType::Diag => "diag",
        }
    }
}

/// How the responsibilities of the first M-step are chosen (when not all of weights, means and
/// covariances are given).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InitMethod {
    /// Hard labels of k-means (k-means++ seeding, Lloyd iterations): the paper's initialisation.
    KMeans,
    /// Responsibilities drawn uniformly at random and normalised per sample.
    Random,
}

impl InitMethod {
    /// `"kmeans"` or `"random"`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "kmeans" => Ok(InitMethod::KMeans),
            "random" => Ok(InitMethod::Random),
            _ => Err(LfdError::invalid(
                "init_params",
                format!("must be \"kmeans\" or \"random\", got {s:?}"),
            )),
        }
    }
}

/// User-given initial covariances, either directly or as precisions (inverse covariances).
#[derive(Debug, Clone, PartialEq)]
pub enum InitCovariances {
    /// `K` covariance matrices `d x d`.
    Covariances(Vec<DMatrix<f64>>),
    /// `K` precision matrices `d x d` (scikit-learn's `precisions_init`).
    Precisions(Vec<DMatrix<f64>>),
}

/// Validated parameters of a Gaussian mixture fit.
///
/// Defaults (set in [`GmmParams::new`]): `covariance_type = Full`, `tol = 1e-3`,
/// `reg_covar = 1e-6`, `max_iter = 100`, `n_init = 1`, `init = KMeans`, no user-given initial
/// parameters, `seed = 0`, `n_threads = None` (rayon's global pool), `kmeans_max_iter = 300`.
#[derive(Debug, Clone, PartialEq)]
pub struct GmmParams {
    pub(super) n_components: usize,
    pub(super) covariance_type: CovarianceType,
    pub(super) tol: f64,
    pub(super) reg_covar: f64,
    pub(super) max_iter: usize,
    pub(super) n_init: usize,
    pub(super) init: InitMethod,
    pub(super) weights_init: Option<DVector<f64>>,
    pub(super) means_init: Option<DMatrix<f64>>,
    pub(super) covariances_init: Option<InitCovariances>,
    pub(super) seed: u64,
    pub(super) n_threads: Option<usize>,
    pub(super) kmeans_max_iter: usize,
}

/// The paper's mixture: `n_components = 4` (Sec. V-A) with the defaults above.
impl Default for GmmParams {
    fn default() -> Self {
        GmmParams::new(4).expect("4 components are valid")
    }
}

impl GmmParams {
    /// Parameters for `n_components >= 1` components with the defaults above.
    pub fn new(n_components: usize) -> Result<Self> {
        if n_components < 1 {
            return Err(LfdError::invalid("n_components", "must be at least 1"));
        }
        Ok(GmmParams {
            n_components,
            covariance_type: CovarianceType::Full,
            tol: 1e-3,
            reg_covar: 1e-6,
            max_iter: 100,
            n_init: 1,
            init: InitMethod::KMeans,
            weights_init: None,
            means_init: None,
            covariances_init: None,
            seed: 0,
            n_threads: None,
            kmeans_max_iter: 300,
        })
    }

    /// The same settings for `n_components >= 1` components. Fails naming `n_components` when
    /// given initial weights, means or covariances (sized for the current `K`) would not fit.
    pub fn with_n_components(mut self, n_components: usize) -> Result<Self> {
        crate::error::check_at_least("n_components", n_components, 1)?;
        let given = self.weights_init.is_some()
            || self.means_init.is_some()
            || self.covariances_init.is_some();
        if given && n_components != self.n_components {
            return Err(LfdError::invalid(
                "n_components",
                format!(
                    "the initial parameters are given for {} components, not {n_components}",
                    self.n_components
                ),
            ));
        }
        self.n_components = n_components;
        Ok(self)
    }

    /// Full or diagonal covariances.
    pub fn with_covariance_type(mut self, t: CovarianceType) -> Self {
        self.covariance_type = t;
        self
    }

    /// Convergence threshold on the change of the mean log-likelihood (finite, `>= 0`; 0 runs
    /// all `max_iter` iterations unless the change is exactly 0).
    pub fn with_tol(mut self, tol: f64) -> Result<Self> {
        crate::error::check_non_negative("tol", tol)?;
        self.tol = tol;
        Ok(self)
    }

    /// Non-negative value added to the diagonal of every covariance (finite, `>= 0`).
    pub fn with_reg_covar(mut self, reg_covar: f64) -> Result<Self> {
        crate::error::check_non_negative("reg_covar", reg_covar)?;
        self.reg_covar = reg_covar;
        Ok(self)
    }

    /// Maximum number of EM iterations per initialisation (0 returns the initial parameters).
    pub fn with_max_iter(mut self, max_iter: usize) -> Self {
        self.max_iter = max_iter;
        self
    }

    /// Number of initialisations (`>= 1`); the fit with the highest final lower bound is kept.
    pub fn with_n_init(mut self, n_init: usize) -> Result<Self> {
        crate::error::check_at_least("n_init", n_init, 1)?;
        self.n_init = n_init;
        Ok(self)
    }

    /// Initialisation method of the responsibilities.
    pub fn with_init(mut self, init: InitMethod) -> Self {
        self.init = init;
        self
    }

    /// Initial mixture weights (`K`, in `[0, 1]`, summing to 1 within `1e-8`; checked at fit).
    pub fn with_weights_init(mut self, w: Option<DVector<f64>>) -> Result<Self> {
        if let Some(w) = &w {
            if w.len() != self.n_components {
                return Err(LfdError::shape(
                    "weights_init",
                    format!("({},)", self.n_components),
                    format!("({},)", w.len()),
                ));
            }
            crate::error::check_finite("weights_init", w.iter())?;
            if w.iter().any(|&v| !(0.0..=1.0).contains(&v)) {
                return Err(LfdError::invalid(
                    "weights_init",
                    "weights must lie in [0, 1]",
                ));
            }
            let s: f64 = w.iter().sum();
            if (s - 1.0).abs() > 1e-8 {
                return Err(LfdError::invalid(
                    "weights_init",
                    format!("weights must sum to 1, got {s}"),
                ));
            }
        }
        self.weights_init = w;
        Ok(self)
    }

    /// Initial means (`K x d`; the dimension is checked at fit).
    pub fn with_means_init(mut self, m: Option<DMatrix<f64>>) -> Result<Self> {
        if let Some(m) = &m {
            if m.nrows() != self.n_components {
                return Err(LfdError::shape(
                    "means_init",
                    format!("({}, d)", self.n_components),
                    format!("({}, {})", m.nrows(), m.ncols()),
                ));
            }
            crate::error::check_finite("means_init", m.iter())?;
        }
        self.means_init = m;
        Ok(self)
    }

    /// Initial covariances or precisions (`K` symmetric positive definite `d x d` matrices;
    /// checked at fit).
    pub fn with_covariances_init(mut self, c: Option<InitCovariances>) -> Result<Self> {
        if let Some(c) = &c {
            let (name, mats) = init_cov_parts(c);
            if mats.len() != self.n_components {
                return Err(LfdError::shape(
                    name,
                    format!("({}, d, d)", self.n_components),
                    format!("({}, ...)", mats.len()),
                ));
            }
            for m in mats {
                crate::error::check_finite(name, m.iter())?;
            }
        }
        self.covariances_init = c;
        Ok(self)
    }

    /// Seed of every random choice of the fit (k-means++ seeding, random responsibilities).
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// Threads of the fit (`None`: rayon's global pool; `Some(0)` is rejected).
    pub fn with_n_threads(mut self, n_threads: Option<usize>) -> Result<Self> {
        crate::numeric::check_threads(n_threads)?;
        self.n_threads = n_threads;
        Ok(self)
    }

    /// Maximum Lloyd iterations of the k-means initialisation (`>= 1`).
    pub fn with_kmeans_max_iter(mut self, it: usize) -> Result<Self> {
        crate::error::check_at_least("kmeans_max_iter", it, 1)?;
        self.kmeans_max_iter = it;
        Ok(self)
    }

    /// Number of components `K`.
    pub fn n_components(&self) -> usize {
        self.n_components
    }
    /// Covariance type.
    pub fn covariance_type(&self) -> CovarianceType {
        self.covariance_type
    }
    /// Convergence tolerance on the mean log-likelihood.
    pub fn tol(&self) -> f64 {
        self.tol
    }
    /// Diagonal regularisation.
    pub fn reg_covar(&self) -> f64 {
        self.reg_covar
    }
    /// Maximum EM iterations.
    pub fn max_iter(&self) -> usize {
        self.max_iter
    }
    /// Number of initialisations.
    pub fn n_init(&self) -> usize {
        self.n_init
    }
    /// Initialisation method.
    pub fn init(&self) -> InitMethod {
        self.init
    }
    /// Seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }
    /// Threads.
    pub fn n_threads(&self) -> Option<usize> {
        self.n_threads
    }

    /// The worst-case work of a fit to `n` points of dimension `d`, in units of about 0.1 us:
    /// every k-means and EM iteration of every initialisation, each a pass costing about
    /// `(n + 10 (d + 1)) K (d + 1)^2 / 100` (an E-step or a Lloyd pass measures ~0.5 ns per
    /// point, component and `(d + 1)^2`; this counts twice that, plus the per-component
    /// factorisations). The bindings use it to decide whether a call is long enough to watch
    /// for Ctrl-C.
    pub fn fit_work(&self, n: usize, d: usize) -> usize {
        let d1 = d.saturating_add(1);
        let per_pass = n
            .saturating_add(d1.saturating_mul(10))
            .saturating_mul(self.n_components)
            .saturating_mul(d1.saturating_mul(d1))
            / 100;
        let passes = self
            .max_iter
            .saturating_add(self.kmeans_max_iter)
            .saturating_add(2)
            .saturating_mul(self.n_init);
        per_pass.saturating_add(10).saturating_mul(passes)
    }

    /// Fits a mixture to the rows of `x` (`n x d`) with optional sample weights, polling
    /// `cancel` once per EM iteration; see [`fit`].
    pub fn fit(
        &self,
        x: &DMatrix<f64>,
        sample_weight: Option<&[f64]>,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<GmmFit> {
        fit(x, sample_weight, self, cancel)
    }
}

pub(super) fn init_cov_parts(c: &InitCovariances) -> (&'static str, &Vec<DMatrix<f64>>) {
    match c {
        InitCovariances::Covariances(m) => ("covariances_init", m),
        InitCovariances::Precisions(m) => ("precisions_init", m),
    }
}
