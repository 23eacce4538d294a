//! `task`: the three tiers as one model.
//!
//! [`TaskModel::fit`] runs
//! 1. **mimic**: [`crate::nominal::nominal_path`] over all demos (resampled to a common length `T`,
//!    points near an obstacle of their demo left out or, with `soft_exclusion`, down-weighted),
//!    the GMR nominal path `xN` (`T x p`);
//! 2. **emulate**: inverse optimal control ([`crate::ioc`]) of the reward around `xN`, with the
//!    demos resampled to `T`;
//! 3. **refinement** (`refine_rounds` times, 2 by default; not in the paper): the demos' detours
//!    around their obstacles pull the GMR nominal towards them (a few millimetres on the built-in
//!    scenarios, more than the noise). The learnt model's plans `p_i` around `xN` in the demos'
//!    environments predict each demo's detour `p_i - xN`, and
//!
//!    ```text
//!    xN <- (1/N) sum_i (x_i - (p_i - xN))      (sample by sample)
//!    ```
//!
//!    is the mean of the demos with their detours taken out (a demo whose plan jumps, a side
//!    switch of the planner, [`REFINE_JUMP_RATIO`], is left out of it); the IOC is then fitted again
//!    around it, started from (and its prior centred at) the last reward. At a fixed point the
//!    model's plans in the demos' environments average to the demos' average. The mixture and
//!    the covariances `nominal_cov` stay the GMR's (the demos' spread, which the perturbation
//!    rule below uses). On seeds 0-7 of the built-in scenarios the nominal's rms distance to the
//!    true one falls from 1.6-2.7 mm to 0.8-1.0 mm and the test error to 1.1-1.2 times the noise
//!    floor (docs/accuracy.md);
//! 4. **imitate**: a [`Dmp`] learnt from `xN` sampled at `dt = 1 / (T - 1)` (duration 1);
//! 5. **conditioning** (not in the paper; [`crate::condition`]): each demo's deviation
//!    from `xN` with its detour around its own obstacles taken out, `D_i = x_i - p_i` (`p_i` the
//!    learnt model's plan around `xN` in demo `i`'s environment; a demo whose plan jumps is left
//!    out), smoothed; a new start, goal and via-points condition `xN` on them (the part of the
//!    offsets the demos explain, a deviation `D_s` along the whole path), and the DMP carries
//!    the rest ([`TaskModel::nominal_through`]);
//! 6. **the generalisation the demos support** (not in the paper): each candidate `c` — a DMP
//!    form (the one given, or [`CHOSEN_FORMS`]: hybrid, 2013, invariant) with a [`StartRule`]
//!    (perturbation or frame, below), and the conditioning's shrinkage chosen for it — predicts
//!    each demo left out from the others and its own first and last point, error `e_i(c)`
//!    ([`Conditioning::fit`]). The prior `c0` (the first form, perturbation rule) stays unless
//!
//!    ```text
//!    t(c) = mean(d) / (sd(d) / sqrt(N)) > 2   and   mean(e(c)) < 0.9 mean(e(c0)),   d_i = e_i(c0) - e_i(c)
//!    ```
//!
//!    and then the candidate of least `mean(e(c))` wins (`N < 3`: the prior, no conditioning).
//!    Demos that differ by noise only (the built-in scenarios) keep the prior;
//! 7. **the workspace**: the offset bound of every plan ([`WORKSPACE_FACTOR`]) and whether the
//!    learnt reward holds the path within it ([`HOLD_PROBES`]).
//!
//! With orientations (the `orientations` of [`TaskModel::fit`]), the orientation tier
//! [`crate::task_pose::PoseTier`] is fitted too (after step 1, from the nominal's `T`) and
//! [`TaskModel::reproduce_orientations`] carries its nominal orientation to a new start and goal
//! orientation, in step with the planned positions.
//!
//! [`TaskModel::reproduce`] conditions the nominal path on a new start and goal (and
//! [`TaskModel::reproduce_through`] on via-points; [`TaskModel::nominal_through`]) and plans
//! around new obstacles with the learnt reward
//! ([`crate::mpc::plan`]). [`crate::io`] reads and writes the model as versioned JSON.
//!
//! **A start near the demos' starts** ([`StartRule::Perturbation`]; [`StartRule::Frame`] takes
//! `w = 1` for every offset). A requested start `x0 = x0N + delta` whose offset from the
//! nominal's start lies within the demos' own spread there is a perturbation, not a new task: the
//! DMP's frame stays at the nominal's start and the offset decays as the transformation system
//! returns from it ([`crate::dmp::perturbation`]), while an offset beyond that spread moves the
//! frame, which carries the learnt shape to the new start:
//!
//! ```text
//! xN'(t) = DMP(x0N + w delta -> g)(t) + (1 - w) e(t) delta,
//! w = smoothstep((m - 3) / 3),   m = sqrt(delta^T S0^-1 delta)   (S0: the GMR covariance at t = 0)
//! ```
//!
//! (`e(t) = (1 + 12.5 t) exp(-12.5 t)` with the default gains, ended at zero). A user starting
//! the robot where it stands, a few millimetres from the nominal's start, then gets the learnt path
//! back within a tenth of the motion instead of the whole path shifted: on the built-in
//! scenarios (seeds 0-7) the test error from each demo's own first point falls to 0.88-1.09 times
//! that from the nominal's start (1.54 at worst before; docs/accuracy.md).
//!
//! **Warnings** ([`Plan::warnings`], which Python raises as `lfd.LfdWarning`): a reproduction
//! whose start (goal) lies farther from the demos' mean start (goal) than `COVERAGE_SPREAD = 3`
//! times their spread plus `COVERAGE_EXTENT = 0.25` times the nominal's extent extrapolates (the
//! three spreads hold the demos' own scatter, the share of the extent a single demo); a plan
//! whose last sample is farther from its goal than `GOAL_TOLERANCE = 1e-3` of the path's extent
//! misses it (the DMP reaches its goal exactly; the MPC's terminal cost keeps a plan near one).

use crate::condition::{bracket, clamped_spline, significant, Conditioning, Observation};
use crate::dmp::perturbation::offset_response;
use crate::dmp::{Dmp, DmpParams, FitData, Formulation, RolloutSpec};
use crate::error::{LfdError, Result};
use crate::gmm::GaussianMixture;
use crate::gmm::GmmParams;
use crate::ioc::{IocParams, IocReport, Iteration, Progress, Termination};
use crate::mpc::{MpcParams, Plan};
use crate::nominal::{nominal_path, resample, NominalParams};
use crate::online::OnlinePlanner;
use crate::reward::{Obstacle, Reward};
use crate::task_pose::PoseTier;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::sync::{Arc, Mutex};

/// One demonstration: `T x p` positions and the obstacles of its environment (the task model
/// resamples demos of other lengths to the nominal's `T`).
pub use crate::ioc::Demo;

/// Mahalanobis distances (under the GMR covariance at the nominal's first sample) of a start
/// offset below which it is a perturbation and above which it is a new start
/// ([`TaskModel::nominal_for`], the module docs).
const PERTURBATION_RADII: (f64, f64) = (3.0, 6.0);

/// The numbers of components `n_components = "auto"` chooses among by BIC
/// ([`TaskParams::with_auto_components`]): 1 to 10, twice the 5 that leave-one-out
/// cross-validation picks on the built-in scenarios (docs/model-selection.md).
const AUTO_CANDIDATES: std::ops::RangeInclusive<usize> = 1..=10;

/// Largest number of rounds of the nominal's refinement ([`TaskParams::with_refine_rounds`]).
const MAX_REFINE_ROUNDS: usize = 10;

/// The DMP forms [`TaskModel::fit`] chooses among when no DMP is given (step 5): the hybrid form
/// first (the prior, kept unless the demos show another generalising better), then the 2013 and
/// the invariant forms.
const CHOSEN_FORMS: [Formulation; 3] = [
    Formulation::Hybrid,
    Formulation::Pastor2013,
    Formulation::Invariant,
];

/// The offset bound of every plan ([`TaskModel::offset_bound`]) is this many times the largest
/// distance of a training demo from the nominal...
const WORKSPACE_FACTOR: f64 = 2.0;
/// ... plus this share of the nominal's extent (so that demos without detours, all within noise
/// of the nominal, still leave room to avoid an obstacle: a single corridor demo detours 17 mm
/// around a marker on its path, a quarter of its 260 mm extent is 65 mm; a reward that cannot
/// hold the path sends plans metres away).
const WORKSPACE_MARGIN: f64 = 0.25;
/// A requested start (goal) farther from the demos' mean start (goal) than this many times
/// their spread (their largest distance from that mean)...
const COVERAGE_SPREAD: f64 = 3.0;
/// ... plus this share of the nominal's extent (its largest coordinate range) is beyond what
/// the demos cover: [`TaskModel::reproduce`] warns that the reproduction extrapolates (three
/// spreads hold the demos' own scatter; the share of the extent leaves room for a single demo,
/// whose spread is 0).
const COVERAGE_EXTENT: f64 = 0.25;
/// A plan whose last sample is farther from its goal than this share of the path's extent
/// misses the goal ([`TaskModel::reproduce`] warns): a DMP reaches its goal exactly and the
/// MPC's terminal cost keeps a plan around an obstacle next to the goal within 1e-4 of it.
const GOAL_TOLERANCE: f64 = 1e-3;

/// Where [`TaskModel::fit`] places one obstacle of each learnt class on the nominal (normalised
/// times) to check that the learnt reward holds the plan within the offset bound.
const HOLD_PROBES: [f64; 3] = [0.25, 0.5, 0.75];

/// How [`TaskModel::nominal_for`] carries the nominal to a start away from its own (chosen at
/// fit time from the demos, [`TaskModel::fit`] step 5; model files written before the choice
/// existed load as [`StartRule::Perturbation`], their behaviour).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartRule {
    /// An offset within the demos' spread of the nominal's start is a perturbation that decays
    /// as the DMP returns from it; beyond that spread it moves the frame (module docs).
    #[default]
    Perturbation,
    /// Every start moves the DMP's frame: the learnt shape is carried to the new start and goal
    /// (the DMP's own generalisation, as in the paper).
    Frame,
}

impl StartRule {
    /// `"perturbation"` or `"frame"` (as serialised).
    pub fn name(self) -> &'static str {
        match self {
            StartRule::Perturbation => "perturbation",
            StartRule::Frame => "frame",
        }
    }
}

/// Validated settings of a [`TaskModel`]: the tiers' own params, each checked once by its own
/// setters, plus what only the task has (the IOC's classes, starts, iterations and threads are
/// turned into [`IocParams`] at fit time, when the classes are known).
///
/// Defaults (set in [`TaskParams::default`]): `n_components = 5` (the K that leave-one-out
/// cross-validation picks on the corridor, sweep and reach3d scenarios, docs/model-selection.md;
/// the paper used 4),
/// `exclude_radius = 0` (no point left out), `soft_exclusion = false` (points within
/// `exclude_radius` left out, not down-weighted), `n_samples = None` (the first demo's length),
/// `seed = 0`, `dmp = None` (the form the demos support best among [`CHOSEN_FORMS`], the hybrid
/// form [`Formulation::Hybrid`] unless the demos show another generalising better: step 5 of the
/// module docs; the hybrid form was chosen from `benches/accuracy.py`: the 2002 form alone blows
/// up when the demonstrated start and goal are level in a coordinate, the 2013 form distorts the sweep,
/// the invariant form does not stretch a coordinate to a moved goal), `refine_rounds = 2`, the
/// MPC defaults of [`MpcParams::default`], `classes = None` (every class seen in the demos,
/// sorted), IOC with `n_starts = 1`, `max_iter = 100` and the other defaults of
/// [`IocParams::new`], `n_threads = None` (all cores).
///
/// A model file's `params` is the flat form [`TaskParamsRepr`] (format version 1), read through
/// the same setters (and the nested DMP and MPC settings through theirs), so a file can hold
/// nothing a builder refuses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "TaskParamsRepr", into = "TaskParamsRepr")]
pub struct TaskParams {
    /// The mimic tier's settings (components, exclusion, common length, seed).
    nominal: NominalParams,
    /// `n_components = "auto"`: the K of [`AUTO_CANDIDATES`] of least BIC
    /// ([`crate::mimic::select`]), chosen at fit time.
    auto_components: bool,
    seed: u64,
    /// `None`: the form the demos support best ([`TaskModel::fit`], step 5).
    dmp: Option<DmpParams>,
    mpc: MpcParams,
    classes: Option<Vec<String>>,
    n_starts: usize,
    max_iter: usize,
    n_threads: Option<usize>,
    refine_rounds: usize,
}

/// The serialised form of [`TaskParams`] in model files (format version 1: flat fields),
/// checked by [`TaskParams::try_from`]. It stays so that version 1 files keep loading.
#[derive(Serialize, Deserialize)]
struct TaskParamsRepr {
    /// A number, or `"auto"`.
    n_components: ComponentsRepr,
    exclude_radius: f64,
    /// Absent from model files written before it existed: `false`, their behaviour.
    #[serde(default)]
    soft_exclusion: bool,
    n_samples: Option<usize>,
    seed: u64,
    /// `null`: chosen from the demos (files written before the choice hold the form they used).
    dmp: Option<DmpParams>,
    mpc: MpcParams,
    classes: Option<Vec<String>>,
    n_starts: usize,
    max_iter: usize,
    n_threads: Option<usize>,
    /// Absent from model files written before it existed: 0, their behaviour.
    #[serde(default)]
    refine_rounds: usize,
}

/// `n_components` in a model file: a number or `"auto"`.
#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum ComponentsRepr {
    K(usize),
    Named(AutoName),
}

#[derive(Serialize, Deserialize)]
enum AutoName {
    #[serde(rename = "auto")]
    Auto,
}

impl TryFrom<TaskParamsRepr> for TaskParams {
    type Error = LfdError;
    fn try_from(r: TaskParamsRepr) -> Result<Self> {
        let p = match r.n_components {
            ComponentsRepr::K(k) => TaskParams::default().with_n_components(k)?,
            ComponentsRepr::Named(AutoName::Auto) => TaskParams::default().with_auto_components(),
        };
        p.with_exclude_radius(r.exclude_radius)?
            .with_soft_exclusion(r.soft_exclusion)
            .with_n_samples(r.n_samples)?
            .with_seed(r.seed)
            .with_dmp(r.dmp)?
            .with_mpc(r.mpc)
            .with_classes(r.classes)?
            .with_n_starts(r.n_starts)?
            .with_max_iter(r.max_iter)?
            .with_n_threads(r.n_threads)?
            .with_refine_rounds(r.refine_rounds)
    }
}

impl From<TaskParams> for TaskParamsRepr {
    fn from(p: TaskParams) -> Self {
        TaskParamsRepr {
            n_components: if p.auto_components {
                ComponentsRepr::Named(AutoName::Auto)
            } else {
                ComponentsRepr::K(p.n_components())
            },
            exclude_radius: p.exclude_radius(),
            soft_exclusion: p.soft_exclusion(),
            n_samples: p.n_samples(),
            seed: p.seed,
            dmp: p.dmp,
            mpc: p.mpc,
            classes: p.classes,
            n_starts: p.n_starts,
            max_iter: p.max_iter,
            n_threads: p.n_threads,
            refine_rounds: p.refine_rounds,
        }
    }
}

impl Default for TaskParams {
    fn default() -> Self {
        TaskParams {
            nominal: NominalParams::new(5).expect("5 components are valid"),
            auto_components: false,
            seed: 0,
            dmp: None,
            mpc: MpcParams::default(),
            classes: None,
            n_starts: 1,
            max_iter: 100,
            n_threads: None,
            refine_rounds: 2,
        }
    }
}

impl TaskParams {
    /// Number of GMM components (`>= 1`; [`NominalParams::new`]'s check).
    pub fn with_n_components(mut self, k: usize) -> Result<Self> {
        let gmm = GmmParams::new(k)?.with_seed(self.seed);
        self.nominal = self.nominal.with_gmm(gmm);
        self.auto_components = false;
        Ok(self)
    }
    /// `n_components = "auto"`: the K in [`AUTO_CANDIDATES`] of least BIC over the demos' points
    /// ([`crate::mimic::select`], with the mimic tier's other settings), chosen at fit time.
    pub fn with_auto_components(mut self) -> Self {
        self.auto_components = true;
        self
    }
    /// Radius around each obstacle within which demo points are left out of the GMM (finite,
    /// `>= 0`; [`NominalParams::with_exclude_radius`]'s check).
    pub fn with_exclude_radius(mut self, r: f64) -> Result<Self> {
        self.nominal = self.nominal.with_exclude_radius(r)?;
        Ok(self)
    }
    /// Down-weight demo points near obstacles smoothly (`w = 1 - exp(-d^2 / exclude_radius^2)`)
    /// instead of leaving out those within `exclude_radius`
    /// ([`NominalParams::with_soft_exclusion`]).
    pub fn with_soft_exclusion(mut self, soft: bool) -> Self {
        self.nominal = self.nominal.with_soft_exclusion(soft);
        self
    }
    /// Common length `T` of the resampled demos (`>= 3`: the task's DMP and timing need three
    /// samples; or `None`: the first demo's length).
    pub fn with_n_samples(mut self, n: Option<usize>) -> Result<Self> {
        if let Some(t) = n {
            if t < 3 {
                return Err(LfdError::invalid(
                    "n_samples",
                    format!("must be at least 3, got {t}"),
                ));
            }
        }
        self.nominal = self.nominal.with_n_samples(n)?;
        Ok(self)
    }
    /// Seed of every random choice (GMM initialisation, IOC starting points).
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self.nominal = self.nominal.with_seed(seed);
        self
    }
    /// DMP settings ([`DmpParams::validate`]), or `None` for the form the demos support best
    /// among [`CHOSEN_FORMS`] (with the DMP's other defaults; [`TaskModel::fit`], step 5).
    pub fn with_dmp(mut self, dmp: Option<DmpParams>) -> Result<Self> {
        if let Some(d) = &dmp {
            d.validate()?;
        }
        self.dmp = dmp;
        Ok(self)
    }
    /// MPC settings (built checked by [`MpcParams`]' own setters).
    pub fn with_mpc(mut self, mpc: MpcParams) -> Self {
        self.mpc = mpc;
        self
    }
    /// IOC starting points (`>= 1`).
    pub fn with_n_starts(mut self, n: usize) -> Result<Self> {
        crate::error::check_at_least("n_starts", n, 1)?;
        self.n_starts = n;
        Ok(self)
    }
    /// IOC iterations per start (`>= 1`).
    pub fn with_max_iter(mut self, n: usize) -> Result<Self> {
        crate::error::check_at_least("max_iter", n, 1)?;
        self.max_iter = n;
        Ok(self)
    }
    /// Threads of the parallel parts (`None`: all cores).
    pub fn with_n_threads(mut self, n: Option<usize>) -> Result<Self> {
        crate::numeric::check_threads(n)?;
        self.n_threads = n;
        Ok(self)
    }
    /// Rounds of the nominal's refinement after the first IOC fit (see the module docs; `0` is
    /// the paper's pipeline, at most [`MAX_REFINE_ROUNDS`]).
    pub fn with_refine_rounds(mut self, n: usize) -> Result<Self> {
        crate::error::check_at_most("refine_rounds", n, MAX_REFINE_ROUNDS)?;
        self.refine_rounds = n;
        Ok(self)
    }
    /// Classes to learn (non-empty names, no repeats: [`IocParams::new`]'s check), or `None` for
    /// every class in the demos.
    pub fn with_classes(mut self, classes: Option<Vec<String>>) -> Result<Self> {
        if let Some(c) = &classes {
            IocParams::new(c.clone())?;
        }
        self.classes = classes;
        Ok(self)
    }
    /// The mimic tier's settings.
    pub fn nominal(&self) -> &NominalParams {
        &self.nominal
    }
    /// Whether the number of components is chosen by BIC at fit time
    /// ([`TaskParams::with_auto_components`]).
    pub fn auto_components(&self) -> bool {
        self.auto_components
    }
    /// Number of GMM components (with `auto_components`, the default's until a fit chose one).
    pub fn n_components(&self) -> usize {
        self.nominal.gmm().n_components()
    }
    /// Exclusion radius of the mimic tier.
    pub fn exclude_radius(&self) -> f64 {
        self.nominal.exclude_radius()
    }
    /// Whether the mimic tier down-weights points near obstacles instead of leaving them out.
    pub fn soft_exclusion(&self) -> bool {
        self.nominal.soft_exclusion()
    }
    /// Common length of the resampled demos, if fixed.
    pub fn n_samples(&self) -> Option<usize> {
        self.nominal.n_samples()
    }
    /// Seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }
    /// DMP settings, if given (`None`: chosen from the demos).
    pub fn dmp(&self) -> Option<&DmpParams> {
        self.dmp.as_ref()
    }
    /// MPC settings.
    pub fn mpc(&self) -> &MpcParams {
        &self.mpc
    }
    /// Threads of the parallel parts.
    pub fn n_threads(&self) -> Option<usize> {
        self.n_threads
    }
    /// The IOC settings for `classes`.
    pub fn ioc(&self, classes: Vec<String>) -> Result<IocParams> {
        IocParams::new(classes)?
            .with_mpc(self.mpc.clone())
            .with_n_starts(self.n_starts)?
            .with_max_iter(self.max_iter)?
            .with_seed(self.seed)
            .with_n_threads(self.n_threads)
    }
    /// IOC starting points.
    pub fn n_starts(&self) -> usize {
        self.n_starts
    }
    /// IOC iterations per start.
    pub fn max_iter(&self) -> usize {
        self.max_iter
    }
    /// Classes to learn, if given.
    pub fn classes(&self) -> Option<&[String]> {
        self.classes.as_deref()
    }
    /// Rounds of the nominal's refinement.
    pub fn refine_rounds(&self) -> usize {
        self.refine_rounds
    }
}

/// Per-demo scores of section V of the paper (see [`crate::scores`]).
pub use crate::scores::{ScoreFrom, Scores};

/// A fitted task model: the nominal path and its mixture, the DMP and the learnt reward.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskModel {
    /// The settings it was fitted with.
    pub params: TaskParams,
    /// The GMM over `(t, x)`.
    pub mixture: GaussianMixture,
    /// The GMR nominal path, `T x p`.
    pub nominal: DMatrix<f64>,
    /// The GMR covariance at each sample.
    pub nominal_cov: Vec<DMatrix<f64>>,
    /// The DMP learnt from the nominal path.
    pub dmp: Dmp,
    /// The learnt reward (classes in theta's order).
    pub reward: Reward,
    /// The IOC report (the model file's `"report"`, older forms read by
    /// [`IocReport::from_stored`]).
    pub report: IocReport,
    /// The orientation tier (full pose), when fitted on demos with orientations.
    pub pose: Option<PoseTier>,
    /// How a new start carries the nominal ([`TaskModel::fit`], step 5).
    pub start_rule: StartRule,
    /// The largest offset of any plan from its nominal, per normal coordinate (`None`: model
    /// files written before it, unbounded): [`WORKSPACE_FACTOR`] times the largest distance of a
    /// training demo from the nominal plus [`WORKSPACE_MARGIN`] times the nominal's extent.
    pub offset_bound: Option<f64>,
    /// Why the learnt reward cannot hold the path near the nominal, if it cannot: an obstacle of
    /// a learnt class placed on the nominal ([`HOLD_PROBES`]) pushes the unbounded plan beyond
    /// `offset_bound` (the plans are then held at the bound; `lfd fit` refuses such a model
    /// unless forced).
    pub hold_failure: Option<String>,
    /// The demos' deviations from the nominal, on which a new start, goal and via-points
    /// condition it ([`crate::condition`]; None in files written before it: the DMP rule
    /// alone).
    pub conditioning: Option<Conditioning>,
    /// `BIC(K)` of every candidate tried when `n_components = "auto"` chose `K`
    /// ([`crate::mimic::select`]; None with a number of components given).
    pub bic: Option<Vec<(usize, f64)>>,
    /// The demos' first and last points, against which a requested start and goal are checked
    /// (None: a file written before them; the nominal's own start and goal stand in).
    pub coverage: Option<Coverage>,
    /// The demos' largest speed and acceleration over a unit duration
    /// ([`crate::limits::demo_peaks`]; None: demos that stand still, or a file written before
    /// them: the nominal's own peaks stand in).
    pub peaks: Option<(f64, f64)>,
}

/// The demos' first (`starts`) and last (`goals`) points, one row of `p` values per demo.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Coverage {
    pub starts: Vec<Vec<f64>>,
    pub goals: Vec<Vec<f64>>,
}

/// A via-point: the path passes through `point` at normalised time `time` in `(0, 1)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Via {
    pub time: f64,
    pub point: Vec<f64>,
}

/// Iterations of the via-point correction: the spline is exact at the via times, the path's
/// samples only interpolate it, so the correction is repeated on what the interpolation misses
/// (it shrinks by the interpolation's relative error each time).
const VIA_ITERATIONS: usize = 4;

/// Checks via times: finite, strictly inside `(0, 1)`, strictly increasing.
fn check_via_times(name: &str, times: &[f64]) -> Result<()> {
    for (k, &u) in times.iter().enumerate() {
        if !(u.is_finite() && u > 0.0 && u < 1.0) {
            return Err(LfdError::invalid(
                name,
                format!("via-point {k}: its time must lie strictly between 0 and 1, got {u}"),
            ));
        }
        if k > 0 && u <= times[k - 1] {
            return Err(LfdError::invalid(
                name,
                format!(
                    "via-point {k}: times must increase, got {u} after {}",
                    times[k - 1]
                ),
            ));
        }
    }
    Ok(())
}

/// The largest coordinate range of a path (the unit of the warnings' relative tolerances).
fn extent(path: &DMatrix<f64>) -> f64 {
    (0..path.ncols())
        .map(|j| {
            let c = path.column(j);
            c.max() - c.min()
        })
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Euclidean distance of two points.
fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// `x` as Python's `format(x, f".{prec}g")` writes it (the warnings' texts are lfd's, in
/// Python and Rust alike).
fn fmt_g(x: f64, prec: usize) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    if x == 0.0 {
        return "0".into();
    }
    let sci = format!("{:.*e}", prec - 1, x);
    let (mantissa, exp) = sci.split_once('e').unwrap_or((&sci, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    let strip = |s: String| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if exp < -4 || exp >= prec as i32 {
        let sign = if exp < 0 { '-' } else { '+' };
        format!("{}e{sign}{:02}", strip(mantissa.to_string()), exp.abs())
    } else {
        let decimals = (prec as i32 - 1 - exp).max(0) as usize;
        strip(format!("{:.*}", decimals, x))
    }
}

/// `x` as Python's `repr(float)` writes it (shortest round trip).
fn py_repr(x: f64) -> String {
    let a = x.abs();
    if a != 0.0 && !(1e-4..1e16).contains(&a) {
        let s = format!("{x:e}");
        let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
        let e: i32 = e.parse().unwrap_or(0);
        let sign = if e < 0 { '-' } else { '+' };
        return format!("{m}e{sign}{:02}", e.abs());
    }
    let s = format!("{x}");
    if s.contains('.') || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

/// Row `k` of `m` as a vector.
fn row_vec(m: &DMatrix<f64>, k: usize) -> Vec<f64> {
    m.row(k).iter().cloned().collect()
}

/// Row `u` of `path` by linear interpolation between its samples (normalised time).
fn at_time(path: &DMatrix<f64>, u: f64) -> Vec<f64> {
    let (k0, k1, f) = bracket(u, path.nrows());
    (0..path.ncols())
        .map(|j| (1.0 - f) * path[(k0, j)] + f * path[(k1, j)])
        .collect()
}

/// Takes `path` through `via` with clamped splines of the residuals (start, goal and their
/// velocities unchanged), [`VIA_ITERATIONS`] times.
fn through_vias(path: &mut DMatrix<f64>, via: &[Via]) {
    if via.is_empty() {
        return;
    }
    let (t, p) = path.shape();
    for _ in 0..VIA_ITERATIONS {
        for j in 0..p {
            let knots: Vec<(f64, f64)> = via
                .iter()
                .map(|v| (v.time, v.point[j] - at_time(path, v.time)[j]))
                .collect();
            let s = clamped_spline(&knots, t);
            for k in 0..t {
                path[(k, j)] += s[k];
            }
        }
    }
}

/// The progress callback shared by the IOC fits of every round (`None` without one).
fn shared_progress(f: &Option<Arc<Mutex<Progress>>>) -> Option<Progress> {
    let f = f.as_ref()?.clone();
    Some(Box::new(move |it: &Iteration| {
        let mut g = f.lock().unwrap_or_else(|e| e.into_inner());
        (*g)(it)
    }))
}

/// A plan whose detour changes by more than this many times the demo's own largest step from the
/// nominal in one step has jumped (a side switch of the planner) and predicts no detour: its
/// demo is left out of the refinement's mean.
const REFINE_JUMP_RATIO: f64 = 4.0;

/// The largest step `max_t |(a - b)_{t+1} - (a - b)_t|` of the difference of two paths.
fn largest_step(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    let d = a - b;
    (1..d.nrows())
        .map(|t| (d.row(t) - d.row(t - 1)).norm())
        .fold(0.0, f64::max)
}

/// Each demo with the model's detour around its own obstacles taken out, `x_i - (p_i - xN)`
/// (`p_i` the plan around the nominal `xN` in demo `i`'s environment); None for a demo whose plan
/// jumps (a side switch of the planner, [`REFINE_JUMP_RATIO`]).
fn detour_free(
    demos: &[Demo],
    nominal: &DMatrix<f64>,
    reward: &Reward,
    params: &TaskParams,
) -> Result<Vec<Option<DMatrix<f64>>>> {
    let envs: Vec<Vec<Obstacle>> = demos.iter().map(|d| d.obstacles.clone()).collect();
    let plans = crate::mpc::plan_batch(
        std::slice::from_ref(nominal),
        &envs,
        reward,
        &params.mpc,
        params.n_threads,
        &crate::error::never,
    )?;
    Ok(demos
        .iter()
        .zip(&plans)
        .map(|(d, plan)| {
            let jumped = largest_step(&plan.path, nominal)
                > REFINE_JUMP_RATIO * largest_step(&d.points, nominal);
            (!jumped).then(|| &d.points - (&plan.path - nominal))
        })
        .collect())
}

/// One round of the nominal's refinement: the mean of the [`detour_free`] demos,
/// `(1/N) sum_i (x_i - (p_i - xN))` sample by sample, summed in the demos' order; None when
/// every plan jumped.
fn refined_nominal(
    demos: &[Demo],
    nominal: &DMatrix<f64>,
    reward: &Reward,
    params: &TaskParams,
) -> Result<Option<DMatrix<f64>>> {
    let kept: Vec<DMatrix<f64>> = detour_free(demos, nominal, reward, params)?
        .into_iter()
        .flatten()
        .collect();
    let n = kept.len();
    Ok((n > 0).then(|| {
        kept.into_iter()
            .fold(DMatrix::zeros(nominal.nrows(), nominal.ncols()), |a, b| {
                a + b
            })
            / n as f64
    }))
}

/// Checks that `demos` is non-empty, of one dimension `p = 2` or `3`, with obstacles of that
/// dimension; returns `p`.
fn check_demos(demos: &[Demo]) -> Result<usize> {
    let first = demos
        .first()
        .ok_or_else(|| LfdError::invalid("demos", "give at least one demonstration"))?;
    let p = first.points.ncols();
    if !(p == 2 || p == 3) {
        return Err(LfdError::shape(
            "demos",
            "(T, 2) or (T, 3) points",
            format!("(T, {p})"),
        ));
    }
    for (i, d) in demos.iter().enumerate() {
        if d.points.ncols() != p {
            return Err(LfdError::invalid(
                "demos",
                format!(
                    "demo {i} has dimension {}, demo 0 has {p}",
                    d.points.ncols()
                ),
            ));
        }
        if let Some(o) = d.obstacles.iter().find(|o| o.position.len() != p) {
            return Err(LfdError::invalid(
                "demos",
                format!(
                    "demo {i}: an obstacle of class {:?} has {} coordinates, the demo {p}",
                    o.class,
                    o.position.len()
                ),
            ));
        }
    }
    Ok(p)
}

/// The obstacle positions of a demo, as the mimic tier takes them.
fn obstacle_positions(d: &Demo) -> Vec<DVector<f64>> {
    d.obstacles
        .iter()
        .map(|o| DVector::from_column_slice(&o.position))
        .collect()
}

/// The classes that the demos show, sorted and unique.
fn classes_in(demos: &[Demo]) -> Vec<String> {
    let mut c: Vec<String> = demos
        .iter()
        .flat_map(|d| d.obstacles.iter().map(|o| o.class.clone()))
        .collect();
    c.sort();
    c.dedup();
    c
}

/// How much of a start offset `delta` moves the DMP's frame (1) rather than being a
/// perturbation the DMP returns from (0): `smoothstep((m - 3) / 3)` of the Mahalanobis distance
/// `m = sqrt(delta^T (S0 + eps I)^-1 delta)` under the GMR covariance at the first sample `S0`
/// (the demos' spread at the start, `cov[0]`), `eps = 1e-12 tr(S0) + 1e-300`. Within 3 standard
/// deviations of the demos' starts the offset is a perturbation, beyond 6 a new start; a model
/// learnt from one demo (or from demos with one start) has `S0 = 0`, so every offset moves the
/// frame.
fn perturbation_weight(cov: &[DMatrix<f64>], delta: &[f64]) -> f64 {
    let Some(s0) = cov.first() else {
        return 1.0;
    };
    let p = delta.len();
    if s0.nrows() != p || delta.iter().all(|d| *d == 0.0) {
        return if delta.iter().all(|d| *d == 0.0) {
            0.0
        } else {
            1.0
        };
    }
    let eps = 1e-12 * s0.trace().max(0.0) + 1e-300;
    let a = s0 + DMatrix::<f64>::identity(p, p) * eps;
    let d = DVector::from_column_slice(delta);
    let m2 = match a.cholesky() {
        Some(c) => d.dot(&c.solve(&d)),
        None => return 1.0,
    };
    if !m2.is_finite() {
        return 1.0;
    }
    let (lo, hi) = PERTURBATION_RADII;
    let u = ((m2.max(0.0).sqrt() - lo) / (hi - lo)).clamp(0.0, 1.0);
    u * u * (3.0 - 2.0 * u)
}

/// The share of a start offset that moves the frame under `rule` (module docs).
fn frame_weight(rule: StartRule, cov: &[DMatrix<f64>], delta: &[f64]) -> f64 {
    match rule {
        StartRule::Frame => 1.0,
        StartRule::Perturbation => perturbation_weight(cov, delta),
    }
}

/// The nominal `T x p` carried to `start` and `goal` by `dmp` under `rule` (see
/// [`TaskModel::nominal_for`]; the points are checked by the caller).
fn carried(
    dmp: &Dmp,
    rule: StartRule,
    nominal: &DMatrix<f64>,
    cov: &[DMatrix<f64>],
    start: Option<&[f64]>,
    goal: Option<&[f64]>,
    cancel: crate::error::Cancel<'_>,
) -> Result<DMatrix<f64>> {
    let t = nominal.nrows();
    let own_start: Vec<f64> = nominal.row(0).iter().cloned().collect();
    let own_goal: Vec<f64> = nominal.row(t - 1).iter().cloned().collect();
    let s = start.unwrap_or(&own_start);
    let g = goal.unwrap_or(&own_goal);
    let same = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-12);
    if same(s, &own_start) && same(g, &own_goal) {
        return Ok(nominal.clone());
    }
    // The start's offset: under the perturbation rule the part within the demos' spread is a
    // perturbation the DMP returns from, the rest moves the frame (module docs).
    let delta: Vec<f64> = s.iter().zip(&own_start).map(|(a, b)| a - b).collect();
    let w = frame_weight(rule, cov, &delta);
    let anchor: Vec<f64> = own_start
        .iter()
        .zip(&delta)
        .map(|(b, d)| b + w * d)
        .collect();
    let mut path = if same(&anchor, &own_start) && same(g, &own_goal) {
        nominal.clone()
    } else {
        let spec = RolloutSpec {
            start: Some(anchor),
            goal: Some(g.to_vec()),
            duration: Some(1.0),
            n_steps: Some(t),
            learnt_start_velocity: true,
            ..RolloutSpec::default()
        };
        let tr = dmp.rollout(&spec, cancel)?;
        DMatrix::from_row_slice(tr.n_steps, tr.dim, &tr.y)
    };
    if w < 1.0 {
        let t_last = (path.nrows() - 1) as f64;
        for k in 0..path.nrows() {
            let e = offset_response(dmp.params(), k as f64 / t_last, 1.0);
            for (j, d) in delta.iter().enumerate() {
                path[(k, j)] += (1.0 - w) * d * e;
            }
        }
        // the first sample is the requested start and the last the goal, to round-off
        path.row_mut(0).copy_from_slice(s);
    }
    Ok(path)
}

/// [`TaskModel::offset_bound`] of demos (resampled to the nominal's length) around `nominal`.
fn workspace_bound(demos: &[Demo], nominal: &DMatrix<f64>) -> f64 {
    let extent = (0..nominal.ncols())
        .map(|c| nominal.column(c).max() - nominal.column(c).min())
        .fold(0.0, f64::max);
    let dev = demos
        .iter()
        .flat_map(|d| (0..d.points.nrows()).map(move |t| (d.points.row(t) - nominal.row(t)).norm()))
        .fold(0.0, f64::max);
    WORKSPACE_FACTOR * dev + WORKSPACE_MARGIN * extent
}

/// `mpc` with its offset bounds intersected with `+-bound` in every normal coordinate (the lag
/// dynamics only: with user dynamics a boxed command does not box the offset, `mpc` as is).
fn bounded(mpc: &MpcParams, bound: Option<f64>) -> Result<MpcParams> {
    let Some(b) = bound else {
        return Ok(mpc.clone());
    };
    if !matches!(mpc.dynamics(), crate::mpc::Dynamics::Lag(_)) || b.is_nan() || b <= 0.0 {
        return Ok(mpc.clone());
    }
    let (lo, hi) = match mpc.d_bounds() {
        None => (vec![-b], vec![b]),
        Some((lo, hi)) => (
            lo.iter().map(|v| v.max(-b)).collect(),
            hi.iter().map(|v| v.min(b)).collect(),
        ),
    };
    mpc.clone().with_d_bounds(Some((lo, hi)))
}

/// Step 6 of [`TaskModel::fit`]: one obstacle of each learnt class on the nominal at each of
/// [`HOLD_PROBES`]; the message if an unbounded plan leaves `bound` of the nominal.
fn hold_check(
    nominal: &DMatrix<f64>,
    reward: &Reward,
    mpc: &MpcParams,
    bound: f64,
) -> Result<Option<String>> {
    let t = nominal.nrows();
    for class in reward.classes() {
        for s in HOLD_PROBES {
            let k = ((t - 1) as f64 * s).round() as usize;
            let o = Obstacle::new(nominal.row(k).iter().cloned().collect(), class.clone());
            let plan = crate::mpc::plan(nominal, &[o], reward, mpc, &crate::error::never)?;
            let worst = (0..t)
                .map(|i| (plan.path.row(i) - nominal.row(i)).norm())
                .fold(0.0, f64::max);
            if worst.is_nan() || worst > bound {
                return Ok(Some(format!(
                    "the learnt reward does not hold the path near the nominal: an obstacle of \
                     class {class:?} on the nominal at t = {s} pushes the plan {worst:.3e} from it, \
                     beyond the demos' workspace bound {bound:.3e} (plans are held at the bound; \
                     the reward's Q may be undetermined: more demos, or demos with obstacles of \
                     that class near the path)"
                )));
            }
        }
    }
    Ok(None)
}

/// Steps 5 and 6 of [`TaskModel::fit`]: the DMP of `nominal` (unit duration) in each candidate
/// form (the given one, or [`CHOSEN_FORMS`]), each with both start rules; each candidate's
/// conditioning on the demos' `deviations` ([`Conditioning::fit`], the candidate carrying the
/// residual) gives each demo's leave-one-out error `e_i(c)`. The prior, the first form with
/// [`StartRule::Perturbation`], stays unless a candidate has a paired t-statistic of
/// `e_i(prior) - e_i(c)` above [`crate::condition::CHOICE_T`] and a mean error below `1 - CHOICE_MARGIN` times the
/// prior's; of those, the one with the smallest mean wins (fewer than 3 demos: the prior, without
/// conditioning).
fn choose_generalisation(
    deviations: &[DMatrix<f64>],
    nominal: &DMatrix<f64>,
    cov: &[DMatrix<f64>],
    params: &TaskParams,
) -> Result<(Dmp, StartRule, Option<Conditioning>)> {
    let (t, p) = nominal.shape();
    let rows = nominal.transpose();
    let forms: Vec<DmpParams> = match params.dmp() {
        Some(d) => vec![d.clone()],
        None => CHOSEN_FORMS
            .iter()
            .map(|f| DmpParams::default().with_formulation(*f))
            .collect(),
    };
    let mut fitted: Vec<Dmp> = forms
        .iter()
        .map(|d| {
            Dmp::fit(
                d,
                FitData::new(rows.as_slice(), t, p, 1.0 / (t - 1) as f64),
                &crate::error::never,
            )
        })
        .collect::<Result<_>>()?;
    let (s0, g0) = (row_vec(nominal, 0), row_vec(nominal, t - 1));
    let condition = |dmp: &Dmp, rule: StartRule| -> Result<Option<(Conditioning, Vec<f64>)>> {
        if deviations.is_empty() {
            return Ok(None);
        }
        Conditioning::fit(deviations, |_, r0, r1| {
            let s: Vec<f64> = s0.iter().zip(r0).map(|(a, b)| a + b).collect();
            let g: Vec<f64> = g0.iter().zip(r1).map(|(a, b)| a + b).collect();
            let path = carried(
                dmp,
                rule,
                nominal,
                cov,
                Some(&s),
                Some(&g),
                &crate::error::never,
            )?;
            Ok(path - nominal)
        })
        .map(Some)
    };
    let prior = condition(&fitted[0], StartRule::Perturbation)?;
    let base: Vec<f64> = prior.as_ref().map(|c| c.1.clone()).unwrap_or_default();
    if base.len() < 3 {
        return Ok((
            fitted.swap_remove(0),
            StartRule::Perturbation,
            prior.map(|c| c.0),
        ));
    }
    let n = base.len() as f64;
    let mut best: (usize, StartRule, f64, Option<Conditioning>) = (
        0,
        StartRule::Perturbation,
        f64::INFINITY,
        prior.map(|c| c.0),
    );
    for (k, dmp) in fitted.iter().enumerate() {
        for rule in [StartRule::Perturbation, StartRule::Frame] {
            if k == 0 && rule == StartRule::Perturbation {
                continue;
            }
            let Some((c, e)) = condition(dmp, rule)? else {
                continue;
            };
            let mean_e = e.iter().sum::<f64>() / n;
            if significant(&base, &e) && mean_e < best.2 {
                best = (k, rule, mean_e, Some(c));
            }
        }
    }
    Ok((fitted.swap_remove(best.0), best.1, best.3))
}

impl TaskModel {
    /// Fits the three tiers to `demos` (see the module docs). `progress` is called after each
    /// IOC iteration (see [`crate::ioc::fit`]) of the first fit and of each refinement round's;
    /// asking to stop ends the fit after that round.
    ///
    /// With `orientations` (one `T_d x 4` matrix of unit quaternions `(w, x, y, z)` per demo,
    /// checked first) the model gains the orientation tier ([`PoseTier::fit`]).
    pub fn fit(
        demos: &[Demo],
        orientations: Option<&[DMatrix<f64>]>,
        params: &TaskParams,
        progress: Option<Progress>,
    ) -> Result<TaskModel> {
        check_demos(demos)?;
        if let Some(o) = orientations {
            crate::task_pose::check_orientations(demos, o)?;
        }
        let classes = match params.classes() {
            Some(c) => c.to_vec(),
            None => classes_in(demos),
        };

        // 1. Mimic (the number of components chosen by BIC first with `auto_components`).
        let points: Vec<DMatrix<f64>> = demos.iter().map(|d| d.points.clone()).collect();
        let obstacles: Vec<Vec<DVector<f64>>> = demos.iter().map(obstacle_positions).collect();
        let (params, bic) = &match params.auto_components {
            false => (params.clone(), None),
            true => {
                let candidates: Vec<usize> = AUTO_CANDIDATES.collect();
                let sel = crate::select::select_n_components(
                    &points,
                    &obstacles,
                    &params.nominal,
                    &candidates,
                    &crate::error::never,
                )?;
                let chosen = params
                    .clone()
                    .with_n_components(sel.n_components)?
                    .with_auto_components();
                (
                    chosen,
                    Some(sel.candidates.into_iter().zip(sel.bic).collect()),
                )
            }
        };
        let nominal = nominal_path(&points, &obstacles, &params.nominal, &crate::error::never)?;
        let t = nominal.mean.nrows();
        let pose = orientations
            .map(|o| PoseTier::fit(demos, o, params, t))
            .transpose()?;

        // 2. Emulate: IOC around the nominal path, with the demos at the nominal's length.
        let ioc_demos: Vec<Demo> = demos
            .iter()
            .map(|d| {
                Ok(Demo::new(
                    resample(&d.points, t, &crate::error::never)?,
                    d.obstacles.clone(),
                ))
            })
            .collect::<Result<_>>()?;
        let ioc = params.ioc(classes)?;
        let progress = progress.map(|f| Arc::new(Mutex::new(f)));
        let mut mean = nominal.mean;
        let (mut reward, mut report) = crate::ioc::fit(
            &ioc_demos,
            std::slice::from_ref(&mean),
            &ioc,
            shared_progress(&progress),
        )?;

        // 3. Refinement: the nominal from the demos minus the model's detours, the IOC again from
        //    the last reward (a callback's stop ends it; so does a round where every plan jumped).
        for _ in 0..params.refine_rounds {
            if report.status == Termination::Callback {
                break;
            }
            let Some(refined) = refined_nominal(&ioc_demos, &mean, &reward, params)? else {
                break;
            };
            mean = refined;
            let refit = ioc.clone().with_init(Some(reward.theta()))?;
            (reward, report) = crate::ioc::fit(
                &ioc_demos,
                std::slice::from_ref(&mean),
                &refit,
                shared_progress(&progress),
            )?;
        }

        // 4.-6. Imitate and condition: the demos' deviations from the (refined) nominal, their
        //    detours taken out; the DMP of the nominal over a unit duration in the form, with the
        //    start rule and the conditioning's shrinkage that predict a left-out demo best.
        let deviations: Vec<DMatrix<f64>> = detour_free(&ioc_demos, &mean, &reward, params)?
            .into_iter()
            .flatten()
            .map(|d| d - &mean)
            .collect();
        let (dmp, start_rule, conditioning) =
            choose_generalisation(&deviations, &mean, &nominal.cov, params)?;

        // 7. The workspace: the offset bound of every plan, and whether the reward holds within it.
        let offset_bound = workspace_bound(&ioc_demos, &mean);
        let hold_failure = hold_check(&mean, &reward, &params.mpc, offset_bound)?;
        Ok(TaskModel {
            params: params.clone(),
            mixture: nominal.mixture,
            nominal: mean,
            nominal_cov: nominal.cov,
            dmp,
            reward,
            report,
            pose,
            start_rule,
            offset_bound: Some(offset_bound),
            hold_failure,
            conditioning,
            bic: bic.clone(),
            coverage: Some(Coverage {
                starts: demos.iter().map(|d| row_vec(&d.points, 0)).collect(),
                goals: demos
                    .iter()
                    .map(|d| row_vec(&d.points, d.points.nrows() - 1))
                    .collect(),
            }),
            peaks: crate::limits::demo_peaks(&points).ok(),
        })
    }

    /// Spatial dimension `p`.
    pub fn dim(&self) -> usize {
        self.nominal.ncols()
    }

    /// Number of samples `T` of the nominal path (and of every reproduction).
    pub fn n_samples(&self) -> usize {
        self.nominal.nrows()
    }

    /// Start of the nominal path.
    pub fn start(&self) -> Vec<f64> {
        self.nominal.row(0).iter().cloned().collect()
    }

    /// Goal of the nominal path.
    pub fn goal(&self) -> Vec<f64> {
        self.nominal
            .row(self.n_samples() - 1)
            .iter()
            .cloned()
            .collect()
    }

    fn check_point(&self, name: &str, v: &[f64]) -> Result<()> {
        if v.len() != self.dim() {
            return Err(LfdError::shape(
                name,
                format!("({},)", self.dim()),
                format!("({},)", v.len()),
            ));
        }
        crate::error::check_finite(name, v)
    }

    /// The nominal path carried to `start` and `goal` by the DMP (`T x p`). With neither given,
    /// or both equal to the nominal's own (within `1e-12`), it is the GMR nominal path itself.
    /// The rollout starts with the nominal's start velocity carried to the new start and goal
    /// ([`RolloutSpec::learnt_start_velocity`]), not from rest, so that near the demonstrated
    /// start and goal it stays close to the nominal (within 0.2 mm rms on the scenarios). A start
    /// within the demos' spread of the nominal's is a perturbation the rollout returns from
    /// (module docs).
    pub fn nominal_for(&self, start: Option<&[f64]>, goal: Option<&[f64]>) -> Result<DMatrix<f64>> {
        self.nominal_for_with_cancel(start, goal, &crate::error::never)
    }

    fn nominal_for_with_cancel(
        &self,
        start: Option<&[f64]>,
        goal: Option<&[f64]>,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<DMatrix<f64>> {
        self.nominal_through(start, goal, &[], cancel)
    }

    /// Checks via-points: `p` finite coordinates each, times strictly inside `(0, 1)`, increasing.
    fn check_via(&self, name: &str, via: &[Via]) -> Result<()> {
        for (k, v) in via.iter().enumerate() {
            self.check_point(&format!("{name}[{k}]"), &v.point)?;
        }
        check_via_times(name, &via.iter().map(|v| v.time).collect::<Vec<_>>())
    }

    /// The nominal conditioned on `start`, `goal` (default: the nominal's own) and `via`
    /// ([`crate::condition`]): the demos' deviations explain what they can of the
    /// requested offsets (a smooth deviation `D_s` along the whole path), the DMP carries the
    /// nominal to the rest of the start's and goal's offsets ([`TaskModel::nominal_for`]'s rule),
    /// and a clamped cubic spline per coordinate takes the path through the rest of each
    /// via-point's (start, goal and their velocities unchanged):
    ///
    /// ```text
    /// xN' = DMP(xN -> s - D_s(0), g - D_s(1)) + D_s + spline(via residuals)
    /// ```
    ///
    /// A model without conditioning (files of older lfds) uses the DMP and the spline alone.
    pub fn nominal_through(
        &self,
        start: Option<&[f64]>,
        goal: Option<&[f64]>,
        via: &[Via],
        cancel: crate::error::Cancel<'_>,
    ) -> Result<DMatrix<f64>> {
        if let Some(s) = start {
            self.check_point("start", s)?;
        }
        if let Some(g) = goal {
            self.check_point("goal", g)?;
        }
        self.check_via("via", via)?;
        let t = self.n_samples();
        let (own_start, own_goal) = (self.start(), self.goal());
        let s = start.unwrap_or(&own_start);
        let g = goal.unwrap_or(&own_goal);
        let carry = |s: &[f64], g: &[f64]| {
            carried(
                &self.dmp,
                self.start_rule,
                &self.nominal,
                &self.nominal_cov,
                Some(s),
                Some(g),
                cancel,
            )
        };
        let Some(c) = &self.conditioning else {
            let mut path = carry(s, g)?;
            through_vias(&mut path, via);
            return Ok(path);
        };
        let diff =
            |a: &[f64], b: &[f64]| -> Vec<f64> { a.iter().zip(b).map(|(x, y)| x - y).collect() };
        let mut obs = vec![
            Observation {
                time: 0.0,
                value: diff(s, &own_start),
            },
            Observation {
                time: 1.0,
                value: diff(g, &own_goal),
            },
        ];
        obs.extend(via.iter().map(|v| Observation {
            time: v.time,
            value: diff(&v.point, &at_time(&self.nominal, v.time)),
        }));
        let dev = c.condition(&obs)?.deviation;
        let s2 = diff(s, &row_vec(&dev, 0));
        let g2 = diff(g, &row_vec(&dev, t - 1));
        let mut path = carry(&s2, &g2)? + dev;
        through_vias(&mut path, via);
        path.row_mut(0).copy_from_slice(s);
        Ok(path)
    }

    /// Re-conditions the motion ahead of an online planner made from this model's nominal
    /// ([`TaskModel::nominal_through`] resampled to the planner's samples) on a new `goal`
    /// (default: the model's own) and the via-points `via` still ahead, from the planner's
    /// present state, without a jump in the command.
    ///
    /// At sample `t` of `T` (normalised time `u_t = t / (T - 1)`) the present is an
    /// observation of the new path: it passes through the planner's nominal at `u_t` and at
    /// `u_t - delta` (`delta = max(1 / (T - 1), 1 / (T_m - 1))`, one sample of the coarser of
    /// the planner's and the model's; left out when `u_t - delta <= 0`, and both at `t = 0`),
    ///
    /// ```text
    /// xN' = nominal_through(start, goal', [(u_t - delta, xN(u_t - delta)), (u_t, xN_t)] + via)
    /// ```
    ///
    /// resampled to the `T` samples, and the planner's samples `t + 1 ..` are replaced with it
    /// ([`OnlinePlanner::set_nominal_ahead`]; sample, phase and offset continue). The pin at
    /// `u_t` keeps the position: the new sample `t + 1` continues from `xN_t`; the one a sample
    /// earlier keeps the velocity, `xN'_t - xN'_{t-1} = xN_t - xN_{t-1}` up to the
    /// interpolation. `start` is the motion's start (the past is conditioned on it as before).
    ///
    /// # Errors
    /// `ValueError`-class errors naming `goal` (shape, NaN, or the motion done: the planner at
    /// its last sample), `via[k]` (shape, NaN, a time not inside `(0, 1)`, not increasing, or
    /// passed: `time <= u_t`), `start`, or `planner` (of another dimension). After an error the
    /// planner is unchanged.
    pub fn retarget(
        &self,
        planner: &mut OnlinePlanner,
        start: Option<&[f64]>,
        goal: Option<&[f64]>,
        via: &[Via],
        cancel: crate::error::Cancel<'_>,
    ) -> Result<()> {
        let p = self.dim();
        if planner.dim() != p {
            return Err(LfdError::invalid(
                "planner",
                format!(
                    "plans in {} dimensions, the model's paths have {p}",
                    planner.dim()
                ),
            ));
        }
        if let Some(s) = start {
            self.check_point("start", s)?;
        }
        if let Some(g) = goal {
            self.check_point("goal", g)?;
        }
        self.check_via("via", via)?;
        let (t_len, t) = (planner.len(), planner.sample());
        if planner.done() {
            return Err(LfdError::invalid(
                "goal",
                format!(
                    "the motion is done (the planner is at its last sample, {}): nothing ahead \
                     to re-condition; reset() to start again",
                    t_len - 1
                ),
            ));
        }
        let now = t as f64 / (t_len - 1) as f64;
        for (k, v) in via.iter().enumerate() {
            if v.time <= now {
                return Err(LfdError::invalid(
                    format!("via[{k}]"),
                    format!(
                        "its time {} has passed: the planner is at normalised time {now} \
                         (sample {t} of {})",
                        v.time,
                        t_len - 1
                    ),
                ));
            }
        }
        let mut obs = Vec::with_capacity(via.len() + 2);
        if t > 0 {
            let delta = (1.0 / (t_len - 1) as f64).max(1.0 / (self.n_samples() - 1) as f64);
            for u in [now - delta, now] {
                if u > 0.0 {
                    obs.push(Via {
                        time: u,
                        point: planner.nominal_at(u)[..p].to_vec(),
                    });
                }
            }
        }
        obs.extend_from_slice(via);
        let path = self.nominal_through(start, goal, &obs, cancel)?;
        let path = crate::nominal::resample(&path, t_len, cancel)?;
        planner.set_nominal_ahead(&path)
    }

    /// The band of [`TaskModel::nominal_through`]'s conditioned deviation at each sample
    /// (`T` covariances `p x p`) given observations at the start, the goal and `via_times`
    /// (none for a model without conditioning).
    pub fn nominal_band(&self, via_times: &[f64]) -> Result<Option<Vec<DMatrix<f64>>>> {
        check_via_times("via_times", via_times)?;
        let mut times = vec![0.0, 1.0];
        times.extend_from_slice(via_times);
        Ok(self.conditioning.as_ref().map(|c| c.band(&times)))
    }

    /// [`TaskModel::reproduce`] through via-points: the plan around `obstacles` of
    /// [`TaskModel::nominal_through`].
    pub fn reproduce_through(
        &self,
        start: Option<&[f64]>,
        goal: Option<&[f64]>,
        via: &[Via],
        obstacles: &[Obstacle],
        cancel: crate::error::Cancel<'_>,
    ) -> Result<Plan> {
        self.plan_through(start, goal, via, obstacles, None, cancel)
    }

    /// [`TaskModel::reproduce_through`] with its warnings, `label` naming the request in a
    /// batch.
    fn plan_through(
        &self,
        start: Option<&[f64]>,
        goal: Option<&[f64]>,
        via: &[Via],
        obstacles: &[Obstacle],
        label: Option<usize>,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<Plan> {
        self.check_obstacles("obstacles", obstacles)?;
        let nominal = self.nominal_through(start, goal, via, cancel)?;
        let mpc = self.planning_mpc()?;
        let mut plan = crate::mpc::plan(&nominal, obstacles, &self.reward, &mpc, cancel)?;
        plan.warnings = self.request_warnings(start, goal, &plan.path, label);
        Ok(plan)
    }

    /// The warnings of a reproduction (see [`TaskModel::reproduce`]): a start or goal beyond
    /// the demos' coverage, a path missing its goal.
    fn request_warnings(
        &self,
        start: Option<&[f64]>,
        goal: Option<&[f64]>,
        path: &DMatrix<f64>,
        label: Option<usize>,
    ) -> Vec<String> {
        let where_ = label.map(|i| format!(" {i}")).unwrap_or_default();
        let mut out = Vec::new();
        let nominal_extent = extent(&self.nominal);
        let (starts, goals) = match &self.coverage {
            Some(c) => (c.starts.clone(), c.goals.clone()),
            None => (vec![self.start()], vec![self.goal()]),
        };
        for (what, v, reference) in [("start", start, starts), ("goal", goal, goals)] {
            let Some(v) = v else { continue };
            let n = reference.len() as f64;
            let centre: Vec<f64> = (0..v.len())
                .map(|j| reference.iter().map(|r| r[j]).sum::<f64>() / n)
                .collect();
            let spread = reference
                .iter()
                .map(|r| distance(r, &centre))
                .fold(0.0, f64::max);
            let limit = COVERAGE_SPREAD * spread + COVERAGE_EXTENT * nominal_extent;
            let dist = distance(v, &centre);
            if dist > limit {
                let point: Vec<String> = v
                    .iter()
                    .map(|x| py_repr((x * 1e6).round_ties_even() / 1e6))
                    .collect();
                out.push(format!(
                    "{what}{where_} [{}] is {} from the demos' mean {what}, beyond what they cover \
                     ({} x their spread {} + {} x the extent {} = {}); the reproduction is an \
                     extrapolation",
                    point.join(", "),
                    fmt_g(dist, 4),
                    fmt_g(COVERAGE_SPREAD, 6),
                    fmt_g(spread, 3),
                    fmt_g(COVERAGE_EXTENT, 6),
                    fmt_g(nominal_extent, 3),
                    fmt_g(limit, 4),
                ));
            }
        }
        let own_goal = self.goal();
        let g = goal.unwrap_or(&own_goal);
        let last = row_vec(path, path.nrows() - 1);
        let miss = distance(&last, g);
        let ext = extent(path);
        if miss > GOAL_TOLERANCE * ext {
            out.push(format!(
                "the planned path{where_} ends {} from its goal, more than {} of its extent {}",
                fmt_g(miss, 3),
                fmt_g(GOAL_TOLERANCE, 6),
                fmt_g(ext, 3),
            ));
        }
        out
    }

    /// The MPC settings the model plans with: its own, with the offsets bounded by
    /// [`TaskModel::offset_bound`] (intersected with the settings' own bounds; lag dynamics).
    pub fn planning_mpc(&self) -> Result<MpcParams> {
        bounded(&self.params.mpc, self.offset_bound)
    }

    /// Checks that every obstacle has a learnt class and the model's dimension.
    fn check_obstacles(&self, name: &str, obstacles: &[Obstacle]) -> Result<()> {
        for o in obstacles {
            if self.reward.class_index(&o.class).is_none() {
                return Err(LfdError::invalid(
                    name,
                    format!(
                        "the model has learnt no response to class {:?} (it knows {:?})",
                        o.class,
                        self.reward.classes()
                    ),
                ));
            }
            self.check_point(name, &o.position)?;
        }
        Ok(())
    }

    /// Plans the task from `start` to `goal` (default: the nominal's) around `obstacles`
    /// ([`TaskModel::reproduce_through`] without via-points; `cancel` polled once per MPC step).
    pub fn reproduce(
        &self,
        start: Option<&[f64]>,
        goal: Option<&[f64]>,
        obstacles: &[Obstacle],
        cancel: crate::error::Cancel<'_>,
    ) -> Result<Plan> {
        self.reproduce_through(start, goal, &[], obstacles, cancel)
    }

    /// The orientations in step with [`TaskModel::reproduce`]'s `T` planned points: the nominal
    /// orientation carried to `start` / `goal` (unit quaternions; default: the nominal's own) by
    /// the quaternion DMP, `T x 4`. A model without orientations
    /// refuses it.
    pub fn reproduce_orientations(
        &self,
        start: Option<crate::numeric::quat::Quat>,
        goal: Option<crate::numeric::quat::Quat>,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<DMatrix<f64>> {
        let tr = self.reproduce_orientation_path(start, goal, &[], None, cancel)?;
        Ok(DMatrix::from_row_slice(tr.n_steps, 4, &tr.q))
    }

    /// [`TaskModel::reproduce_orientations`] through the via orientations `via` (`(time, unit
    /// quaternion)`, conditioned as the positions are, [`PoseTier::rollout_through`]), run in
    /// `duration` seconds (default 1, the DMP's own): the quaternions with their times and
    /// angular velocities.
    pub fn reproduce_orientation_path(
        &self,
        start: Option<crate::numeric::quat::Quat>,
        goal: Option<crate::numeric::quat::Quat>,
        via: &[(f64, crate::numeric::quat::Quat)],
        duration: Option<f64>,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<crate::qdmp::QTrajectory> {
        let Some(pose) = &self.pose else {
            return Err(LfdError::invalid(
                "orientations",
                "this task model was fitted on demos without orientations: no pose to reproduce",
            ));
        };
        check_via_times(
            "via_orientations",
            &via.iter().map(|v| v.0).collect::<Vec<_>>(),
        )?;
        let checked = via
            .iter()
            .enumerate()
            .map(|(k, (u, q))| {
                Ok((
                    *u,
                    crate::qdmp::quat_arg(&format!("via_orientations[{k}]"), q)?,
                ))
            })
            .collect::<Result<Vec<_>>>()?;
        pose.rollout_through(start, goal, &checked, self.n_samples(), duration, cancel)
    }

    /// [`TaskModel::reproduce`] for many (start, goal, environment) triples in parallel
    /// (`n_threads = None`: rayon's global pool; `cancel` polled once per MPC step by every
    /// plan). Results are in input order.
    pub fn reproduce_batch(
        &self,
        starts: &[Vec<f64>],
        goals: &[Vec<f64>],
        environments: &[Vec<Obstacle>],
        n_threads: Option<usize>,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<Vec<Plan>> {
        use rayon::prelude::*;
        let n = environments.len();
        for (name, v) in [("starts", starts.len()), ("goals", goals.len())] {
            if v != n {
                return Err(LfdError::invalid(
                    name,
                    format!("give one per environment ({n}), got {v}"),
                ));
            }
        }
        for (i, env) in environments.iter().enumerate() {
            self.check_obstacles(&format!("environments[{i}]"), env)?;
            self.check_point(&format!("starts[{i}]"), &starts[i])?;
            self.check_point(&format!("goals[{i}]"), &goals[i])?;
        }
        let results: Vec<Result<Plan>> = crate::numeric::with_threads(n_threads, || {
            (0..n)
                .into_par_iter()
                .map(|i| {
                    let label = (n > 1).then_some(i);
                    let (s, g) = (Some(&starts[i][..]), Some(&goals[i][..]));
                    self.plan_through(s, g, &[], &environments[i], label, cancel)
                })
                .collect()
        })?;
        results.into_iter().collect()
    }

    /// Section V's scores of `demos` ([`crate::scores`]): each demo is reproduced in its own
    /// environment, from the nominal's start to `goals[i]` (default: the nominal's goal) with
    /// the demo resampled to `T` ([`ScoreFrom::Nominal`]), or from the demo's own first point to
    /// its own last point with the reproduction and the nominal conditioned on them resampled to
    /// the demo's own samples ([`ScoreFrom::Demo`]; no `goals` then). `MSE_av` is that of the
    /// nominal for the same start and goal. `Pr` is NaN for a demo without obstacles: it
    /// measures how much of the nominal's error the learnt obstacle response removes, and
    /// there is no response to measure. `cancel` is polled by every plan.
    pub fn score(
        &self,
        demos: &[Demo],
        goals: Option<&[Vec<f64>]>,
        from: ScoreFrom,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<Scores> {
        if demos.is_empty() {
            return Err(LfdError::invalid(
                "demos",
                "give at least one demonstration",
            ));
        }
        if let Some(g) = goals {
            if from == ScoreFrom::Demo {
                return Err(LfdError::invalid(
                    "goals",
                    "each demo's own last point is its goal with start='demo': give no goals",
                ));
            }
            if g.len() != demos.len() {
                return Err(LfdError::invalid(
                    "goals",
                    format!("give one goal per demo ({}), got {}", demos.len(), g.len()),
                ));
            }
        }
        for (i, d) in demos.iter().enumerate() {
            if d.points.ncols() != self.dim() {
                return Err(LfdError::invalid(
                    "demos",
                    format!(
                        "demo {i} has dimension {}, the model {}",
                        d.points.ncols(),
                        self.dim()
                    ),
                ));
            }
            if d.points.nrows() < 2 {
                return Err(LfdError::invalid(
                    "demos",
                    format!("demo {i} has {} samples, give at least 2", d.points.nrows()),
                ));
            }
        }
        let (starts, goal_list): (Vec<Vec<f64>>, Vec<Vec<f64>>) = match from {
            ScoreFrom::Nominal => (
                vec![self.start(); demos.len()],
                match goals {
                    Some(g) => g.to_vec(),
                    None => vec![self.goal(); demos.len()],
                },
            ),
            ScoreFrom::Demo => demos
                .iter()
                .map(|d| {
                    (
                        row_vec(&d.points, 0),
                        row_vec(&d.points, d.points.nrows() - 1),
                    )
                })
                .unzip(),
        };
        let envs: Vec<Vec<Obstacle>> = demos.iter().map(|d| d.obstacles.clone()).collect();
        let plans =
            self.reproduce_batch(&starts, &goal_list, &envs, self.params.n_threads, cancel)?;
        let mut scores = Scores {
            mse_r: Vec::with_capacity(demos.len()),
            mse_av: Vec::with_capacity(demos.len()),
            pr: Vec::with_capacity(demos.len()),
        };
        for (i, (d, pl)) in demos.iter().zip(&plans).enumerate() {
            let nominal = self.nominal_for(Some(&starts[i]), Some(&goal_list[i]))?;
            let (path, nominal, pts) = match from {
                ScoreFrom::Nominal => (
                    pl.path.clone(),
                    nominal,
                    resample(&d.points, self.n_samples(), cancel)?,
                ),
                ScoreFrom::Demo => {
                    let td = d.points.nrows();
                    (
                        resample(&pl.path, td, cancel)?,
                        resample(&nominal, td, cancel)?,
                        d.points.clone(),
                    )
                }
            };
            let r = crate::scores::mse(&path, &pts)?;
            let av = crate::scores::mse(&nominal, &pts)?;
            scores.mse_r.push(r);
            scores.mse_av.push(av);
            // Pr measures the obstacle response: undefined (NaN) for a demo without obstacles.
            scores.pr.push(if d.obstacles.is_empty() {
                f64::NAN
            } else {
                crate::scores::precision(r, av)
            });
        }
        Ok(scores)
    }
}

#[cfg(test)]
mod warning_tests {
    use super::*;

    /// Four demos along a wiggly arc (the integration tests' `wiggly_demos`), 40 samples.
    fn fitted() -> TaskModel {
        let demos: Vec<Demo> = (0..4)
            .map(|i| {
                let pts = DMatrix::from_fn(40, 2, |k, c| {
                    let s = k as f64 / 39.0;
                    let wiggle = 4e-4 * ((7.0 * s + i as f64) * 3.1).sin();
                    if c == 0 {
                        0.2 * s
                    } else {
                        0.015 * (std::f64::consts::PI * s).sin() + wiggle
                    }
                });
                Demo::new(pts, vec![])
            })
            .collect();
        let params = TaskParams::default().with_max_iter(2).unwrap();
        TaskModel::fit(&demos, None, &params, None).unwrap()
    }

    #[test]
    fn python_number_formats() {
        assert_eq!(fmt_g(3.0, 6), "3");
        assert_eq!(fmt_g(0.25, 6), "0.25");
        assert_eq!(fmt_g(1e-3, 6), "0.001");
        assert_eq!(fmt_g(1.23456e-5, 3), "1.23e-05");
        assert_eq!(fmt_g(0.0123456, 4), "0.01235");
        assert_eq!(fmt_g(123456.0, 4), "1.235e+05");
        assert_eq!(fmt_g(0.26, 3), "0.26");
        assert_eq!(py_repr(0.1), "0.1");
        assert_eq!(py_repr(-0.0), "-0.0");
        assert_eq!(py_repr(2.0), "2.0");
        assert_eq!(py_repr(1e-6), "1e-06");
        assert_eq!(py_repr(-1.5e-5), "-1.5e-05");
    }

    /// The goal-miss warning fires exactly above `GOAL_TOLERANCE` of the path's extent, with
    /// its text; the coverage warning exactly beyond its limit.
    #[test]
    fn warnings_fire_at_their_thresholds() {
        let m = fitted();
        let mut path = m.nominal.clone();
        let ext = extent(&path);
        let goal = row_vec(&path, path.nrows() - 1);
        assert!(m.request_warnings(None, None, &path, None).is_empty());
        let last = path.nrows() - 1;
        path[(last, 1)] += 0.999 * GOAL_TOLERANCE * ext;
        assert!(m
            .request_warnings(None, Some(&goal), &path, None)
            .is_empty());
        path[(last, 1)] += 0.002 * GOAL_TOLERANCE * ext;
        let miss = 1.001 * GOAL_TOLERANCE * ext;
        let w = m.request_warnings(None, Some(&goal), &path, Some(2));
        let ext2 = extent(&path);
        assert_eq!(
            w,
            [format!(
                "the planned path 2 ends {} from its goal, more than 0.001 of its extent {}",
                fmt_g(miss, 3),
                fmt_g(ext2, 3)
            )]
        );
        let cov = m.coverage.clone().unwrap();
        let n = cov.goals.len() as f64;
        let centre: Vec<f64> = (0..2)
            .map(|j| cov.goals.iter().map(|g| g[j]).sum::<f64>() / n)
            .collect();
        let spread = cov
            .goals
            .iter()
            .map(|g| distance(g, &centre))
            .fold(0.0, f64::max);
        let limit = COVERAGE_SPREAD * spread + COVERAGE_EXTENT * extent(&m.nominal);
        let plan = m.nominal.clone();
        for (f, fires) in [(0.99, false), (1.01, true)] {
            let g = [centre[0], centre[1] + f * limit];
            let w = m.request_warnings(None, Some(&g), &plan, None);
            let cover: Vec<_> = w
                .iter()
                .filter(|t| t.contains("beyond what they cover"))
                .collect();
            assert_eq!(cover.len(), fires as usize, "{w:?}");
            if fires {
                assert!(cover[0].starts_with("goal ["), "{}", cover[0]);
            }
        }
    }
}
