//! Bindings of lfd-core's `task`, `io`, `scores` and `trajectory`: the core object behind
//! `lfd.TaskModel`, section V's scores (`lfd.metrics`) and the timing of a planned path
//! (`lfd.task.timed`).
//!
//! Demos come as `lfd._core.Demo`s, the DMP settings as `DmpParams`, the MPC settings as `Mpc`;
//! plans go back as `Plan`s, the reward as `Reward`, the DMP as `DmpModel`, the IOC report as
//! `IocReport`.

use crate::convert::{matrix, opt_int, to_array2, Int};
use crate::data::{demos_of, PyDemo};
use crate::dmp::PyDmp;
use crate::error::{guard, run, run_interruptible, run_raw, run_sized, PyLfdError};
use crate::gmm::PyGaussianMixture;
use crate::ioc::PyIocReport;
use crate::mpc::{obstacles_from, PyMpc, PyPlan, PyReward};
use lfd_core::io;
use lfd_core::ioc::Iteration;
use lfd_core::reward::Obstacle;
use lfd_core::scores::{self, ScoreFrom, Scores};
use lfd_core::task::{TaskModel, TaskParams, Via};
use lfd_core::trajectory::{self, Trajectory};
use lfd_core::LfdError;
use numpy::{PyArray1, PyArray3, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

pub(crate) fn point(v: &Option<PyReadonlyArray1<'_, f64>>) -> Option<Vec<f64>> {
    v.as_ref().map(|a| a.as_array().iter().cloned().collect())
}

/// `T` covariances `p x p` as a `(T, p, p)` array.
fn covariances<'py>(
    py: Python<'py>,
    cov: &[nalgebra::DMatrix<f64>],
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let rows: Vec<Vec<Vec<f64>>> = cov
        .iter()
        .map(|m| m.row_iter().map(|r| r.iter().cloned().collect()).collect())
        .collect();
    Ok(PyArray3::from_vec3(py, &rows)?)
}

/// Via-points from their times `(k,)` and points `(k, p)` (None: none).
pub(crate) fn vias(
    times: &Option<PyReadonlyArray1<'_, f64>>,
    points: &Option<PyReadonlyArray2<'_, f64>>,
) -> PyResult<Vec<Via>> {
    let (Some(t), Some(x)) = (times, points) else {
        return Ok(Vec::new());
    };
    let (t, x) = (t.as_array(), x.as_array());
    if x.nrows() != t.len() {
        return Err(PyLfdError::from(LfdError::invalid(
            "via",
            format!(
                "give one point per time: {} times, {} points",
                t.len(),
                x.nrows()
            ),
        ))
        .into());
    }
    Ok(t.iter()
        .zip(x.rows())
        .map(|(&time, r)| Via {
            time,
            point: r.iter().cloned().collect(),
        })
        .collect())
}

/// The task's settings (the core's `TaskParams`), built once by the core's setters: an argument
/// left out (None) keeps the core's default, which the object built with no argument shows.
#[pyclass(module = "lfd._core", name = "TaskParams", frozen)]
pub struct PyTaskParams {
    pub(crate) inner: TaskParams,
}

#[pymethods]
impl PyTaskParams {
    #[new]
    #[pyo3(signature = (*, n_components=None, exclude_radius=None, soft_exclusion=None, n_samples=None, seed=None, dmp=None, mpc=None, classes=None, n_starts=None, max_iter=None, n_threads=None, refine_rounds=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        n_components: Option<&Bound<'_, PyAny>>,
        exclude_radius: Option<f64>,
        soft_exclusion: Option<bool>,
        n_samples: Option<Int<usize>>,
        seed: Option<Int<u64>>,
        dmp: Option<PyRef<'_, crate::dmp::PyDmpParams>>,
        mpc: Option<PyRef<'_, PyMpc>>,
        classes: Option<Vec<String>>,
        n_starts: Option<Int<usize>>,
        max_iter: Option<Int<usize>>,
        n_threads: Option<Int<usize>>,
        refine_rounds: Option<Int<usize>>,
    ) -> PyResult<Self> {
        let auto = match n_components {
            Some(k) if k.is_instance_of::<pyo3::types::PyString>() => {
                if k.extract::<String>()? != "auto" {
                    return Err(PyLfdError(LfdError::invalid(
                        "n_components",
                        format!("must be a number >= 1 or \"auto\", got {k}"),
                    ))
                    .into());
                }
                true
            }
            _ => false,
        };
        let k = match n_components {
            Some(k) if !auto => Some(k.extract::<Int<usize>>()?.get("n_components")?),
            _ => None,
        };
        let (n_samples, n_threads) = (
            opt_int(n_samples, "n_samples")?,
            opt_int(n_threads, "n_threads")?,
        );
        let seed = opt_int(seed, "seed")?;
        let (n_starts, max_iter) = (
            opt_int(n_starts, "n_starts")?,
            opt_int(max_iter, "max_iter")?,
        );
        let refine_rounds = opt_int(refine_rounds, "refine_rounds")?;
        let (dmp, mpc) = (dmp.map(|d| d.inner.clone()), mpc.map(|m| m.inner.clone()));
        let inner = guard(|| {
            let mut p = TaskParams::default();
            if let Some(s) = seed {
                p = p.with_seed(s);
            }
            if let Some(k) = k {
                p = p.with_n_components(k)?;
            }
            if auto {
                p = p.with_auto_components();
            }
            if let Some(r) = exclude_radius {
                p = p.with_exclude_radius(r)?;
            }
            if let Some(s) = soft_exclusion {
                p = p.with_soft_exclusion(s);
            }
            if let Some(m) = mpc {
                p = p.with_mpc(m);
            }
            if let Some(n) = n_starts {
                p = p.with_n_starts(n)?;
            }
            if let Some(n) = max_iter {
                p = p.with_max_iter(n)?;
            }
            if let Some(n) = refine_rounds {
                p = p.with_refine_rounds(n)?;
            }
            p.with_n_samples(n_samples)?
                .with_dmp(dmp)?
                .with_classes(classes)?
                .with_n_threads(n_threads)
        })?;
        Ok(PyTaskParams { inner })
    }

    #[getter]
    fn exclude_radius(&self) -> f64 {
        self.inner.exclude_radius()
    }

    #[getter]
    fn soft_exclusion(&self) -> bool {
        self.inner.soft_exclusion()
    }

    #[getter]
    fn n_samples(&self) -> Option<usize> {
        self.inner.n_samples()
    }

    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed()
    }

    #[getter]
    fn classes(&self) -> Option<Vec<String>> {
        self.inner.classes().map(|c| c.to_vec())
    }

    #[getter]
    fn n_starts(&self) -> usize {
        self.inner.n_starts()
    }

    #[getter]
    fn max_iter(&self) -> usize {
        self.inner.max_iter()
    }

    #[getter]
    fn n_threads(&self) -> Option<usize> {
        self.inner.n_threads()
    }

    #[getter]
    fn refine_rounds(&self) -> usize {
        self.inner.refine_rounds()
    }

    /// The number of mixture components, or "auto" (chosen by BIC at fit time).
    #[getter]
    fn n_components<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        if self.inner.auto_components() {
            Ok("auto".into_pyobject(py)?.into_any())
        } else {
            Ok(self.inner.n_components().into_pyobject(py)?.into_any())
        }
    }

    /// The DMP settings given, or None (the form chosen from the demos).
    #[getter]
    fn dmp(&self) -> Option<crate::dmp::PyDmpParams> {
        self.inner
            .dmp()
            .map(|d| crate::dmp::PyDmpParams { inner: d.clone() })
    }

    /// The MPC settings.
    #[getter]
    fn mpc(&self) -> PyMpc {
        PyMpc {
            inner: self.inner.mpc().clone(),
        }
    }

    /// The MPC settings as `lfd.MPC`'s arguments (`A`, `B` with user dynamics, `lag` otherwise).
    fn mpc_args<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        mpc_args(py, self.inner.mpc())
    }
}

/// MPC settings as `lfd.MPC`'s arguments (`A`, `B` with user dynamics, `lag` otherwise).
fn mpc_args<'py>(
    py: Python<'py>,
    m: &lfd_core::mpc::MpcParams,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    use lfd_core::mpc::Dynamics;
    let d = pyo3::types::PyDict::new(py);
    d.set_item("horizon", m.horizon())?;
    match m.dynamics() {
        Dynamics::Lag(a) => d.set_item("lag", *a)?,
        Dynamics::Linear { k, a, b } => {
            let square = |v: &[f64]| nalgebra::DMatrix::from_row_slice(*k, *k, v);
            d.set_item("A", to_array2(py, &square(a)))?;
            d.set_item("B", to_array2(py, &square(b)))?;
        }
    }
    d.set_item("u_max", m.u_max())?;
    d.set_item(
        "d_bounds",
        m.d_bounds().map(|(lo, hi)| (lo.clone(), hi.clone())),
    )?;
    d.set_item("max_iter", m.max_iter())?;
    d.set_item("tol", m.tol())?;
    d.set_item("solver", m.solver().name())?;
    Ok(d)
}

/// Fits a task model (mimic, imitate, emulate) with `params`. `callback(iteration, loss)` is
/// called after each IOC iteration with the GIL held; returning True stops the fit (see
/// crate::progress).
#[pyfunction]
#[pyo3(signature = (demos, params, *, callback=None, orientations=None))]
fn task_fit(
    py: Python<'_>,
    demos: Vec<PyRef<'_, PyDemo>>,
    params: PyRef<'_, PyTaskParams>,
    callback: Option<Py<PyAny>>,
    orientations: Option<Vec<PyReadonlyArray2<'_, f64>>>,
) -> PyResult<PyTaskModel> {
    let orientations: Option<Vec<nalgebra::DMatrix<f64>>> =
        orientations.map(|o| o.iter().map(matrix).collect());
    let demos = demos_of(&demos);
    let params = params.inner.clone();
    // `callback(iteration, loss)`: True stops, an exception (Ctrl-C included) aborts and is
    // raised here (crate::progress).
    let (progress, watch) = crate::progress::adapt(callback, |py, it: &Iteration| {
        (it.iteration, it.loss).into_pyobject(py)
    });
    let result = run_raw(py, || {
        TaskModel::fit(&demos, orientations.as_deref(), &params, Some(progress))
    })?;
    Ok(PyTaskModel {
        inner: watch.finish(result)?,
    })
}

/// Two `(D, p)` arrays.
type Pair<'py> = (
    Bound<'py, numpy::PyArray2<f64>>,
    Bound<'py, numpy::PyArray2<f64>>,
);

/// A fitted task model (the core behind `lfd.TaskModel`).
#[pyclass(module = "lfd._core", name = "TaskModelCore", frozen)]
pub struct PyTaskModel {
    pub(crate) inner: TaskModel,
}

#[pymethods]
impl PyTaskModel {
    fn nominal<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray2<f64>> {
        to_array2(py, &self.inner.nominal)
    }

    fn nominal_cov<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let rows: Vec<Vec<Vec<f64>>> = self
            .inner
            .nominal_cov
            .iter()
            .map(|m| m.row_iter().map(|r| r.iter().cloned().collect()).collect())
            .collect();
        Ok(PyArray3::from_vec3(py, &rows)?)
    }

    fn start<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = guard(|| Ok(self.inner.start()))?;
        Ok(PyArray1::from_vec(py, x))
    }

    fn goal<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = guard(|| Ok(self.inner.goal()))?;
        Ok(PyArray1::from_vec(py, x))
    }

    fn dim(&self) -> usize {
        self.inner.dim()
    }

    fn n_samples(&self) -> usize {
        self.inner.n_samples()
    }

    /// Whether the model has the orientation tier (full pose).
    fn has_pose(&self) -> bool {
        self.inner.pose.is_some()
    }

    /// The MPC settings the model plans with (its own, the offsets bounded by `offset_bound`),
    /// as `lfd.MPC`'s arguments.
    fn planning_mpc_args<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let m = guard(|| self.inner.planning_mpc())?;
        mpc_args(py, &m)
    }

    /// The settings it was fitted with (or read from the model file).
    fn params(&self) -> PyTaskParams {
        PyTaskParams {
            inner: self.inner.params.clone(),
        }
    }

    /// `{K: BIC}` when `n_components` was "auto", else None.
    fn bic(&self) -> Option<std::collections::BTreeMap<usize, f64>> {
        self.inner.bic.as_ref().map(|b| b.iter().cloned().collect())
    }

    /// The demos' first and last points `(starts (D, p), goals (D, p))` (None: an older file).
    fn coverage<'py>(&self, py: Python<'py>) -> PyResult<Option<Pair<'py>>> {
        let Some(c) = &self.inner.coverage else {
            return Ok(None);
        };
        Ok(Some((
            numpy::PyArray2::from_vec2(py, &c.starts)?,
            numpy::PyArray2::from_vec2(py, &c.goals)?,
        )))
    }

    /// The demos' peak speed and acceleration per unit duration (None: demos that stand still,
    /// or an older file).
    fn peaks(&self) -> Option<(f64, f64)> {
        self.inner.peaks
    }

    /// The plans' offset bound (None: a model file written before it, unbounded).
    fn offset_bound(&self) -> Option<f64> {
        self.inner.offset_bound
    }

    /// Why the learnt reward cannot hold the path near the nominal, if it cannot.
    fn hold_failure(&self) -> Option<String> {
        self.inner.hold_failure.clone()
    }

    /// How a new start carries the nominal: "perturbation" or "frame" (chosen at fit time).
    fn start_rule(&self) -> &'static str {
        self.inner.start_rule.name()
    }

    /// The nominal orientation (T, 4), or None without the orientation tier.
    fn pose_nominal<'py>(&self, py: Python<'py>) -> Option<Bound<'py, numpy::PyArray2<f64>>> {
        self.inner.pose.as_ref().map(|p| to_array2(py, &p.nominal))
    }

    /// The nominal orientation's covariances (T, 3, 3), or None (no orientation tier, or a file
    /// of an older lfd that did not keep them).
    fn pose_nominal_cov<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<Option<Bound<'py, PyArray3<f64>>>> {
        let Some(cov) = self
            .inner
            .pose
            .as_ref()
            .and_then(|p| p.nominal_cov.as_ref())
        else {
            return Ok(None);
        };
        Ok(Some(covariances(py, cov)?))
    }

    /// The orientations in step with `reproduce`'s planned points run in `duration` seconds
    /// (default 1): (q (T, 4), omega (T, 3), t (T,)), as `QDmpModel.rollout` (see the core's
    /// `TaskModel::reproduce_orientation_path`).
    #[pyo3(signature = (start=None, goal=None, duration=None, via_times=None, via_orientations=None))]
    fn reproduce_orientations<'py>(
        &self,
        py: Python<'py>,
        start: Option<PyReadonlyArray1<'py, f64>>,
        goal: Option<PyReadonlyArray1<'py, f64>>,
        duration: Option<f64>,
        via_times: Option<PyReadonlyArray1<'py, f64>>,
        via_orientations: Option<PyReadonlyArray2<'py, f64>>,
    ) -> PyResult<crate::qdmp::QArrays<'py>> {
        let s = crate::qdmp::quat("start_orientation", start).map_err(PyLfdError)?;
        let g = crate::qdmp::quat("goal_orientation", goal).map_err(PyLfdError)?;
        let via: Vec<(f64, lfd_core::numeric::quat::Quat)> = vias(&via_times, &via_orientations)?
            .into_iter()
            .map(|v| {
                <lfd_core::numeric::quat::Quat>::try_from(v.point.as_slice())
                    .map(|q| (v.time, q))
                    .map_err(|_| {
                        PyLfdError(LfdError::shape(
                            "via_orientations",
                            "(k, 4) (w, x, y, z)",
                            format!("(k, {})", v.point.len()),
                        ))
                        .into()
                    })
            })
            .collect::<PyResult<_>>()?;
        let t = self.inner.n_samples();
        let work = guard(|| Ok(self.inner.pose.as_ref().map_or(0, |p| p.rollout_work(t))))?;
        let tr = run_sized(py, work, |cancel| {
            self.inner
                .reproduce_orientation_path(s, g, &via, duration, cancel)
        })?;
        crate::qdmp::trajectory_arrays(py, tr)
    }

    /// The learnt reward (classes in theta's order).
    fn reward(&self) -> PyReward {
        PyReward {
            inner: self.inner.reward.clone(),
        }
    }

    /// The mixture over `(t, x)` (the core object behind `lfd.GaussianMixture`).
    fn mixture(&self) -> PyGaussianMixture {
        PyGaussianMixture::new(self.inner.mixture.clone())
    }

    /// The DMP learnt from the nominal path.
    fn dmp(&self) -> PyDmp {
        PyDmp {
            inner: self.inner.dmp.clone(),
        }
    }

    /// The IOC report (of the fit, or as read from the model file).
    fn report(&self) -> PyIocReport {
        PyIocReport {
            inner: self.inner.report.clone(),
        }
    }

    #[pyo3(signature = (start=None, goal=None, via_times=None, via_points=None))]
    fn nominal_for<'py>(
        &self,
        py: Python<'py>,
        start: Option<PyReadonlyArray1<'py, f64>>,
        goal: Option<PyReadonlyArray1<'py, f64>>,
        via_times: Option<PyReadonlyArray1<'py, f64>>,
        via_points: Option<PyReadonlyArray2<'py, f64>>,
    ) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
        let (s, g) = (point(&start), point(&goal));
        let via = vias(&via_times, &via_points)?;
        let m = run(py, || {
            self.inner
                .nominal_through(s.as_deref(), g.as_deref(), &via, &lfd_core::error::never)
        })?;
        Ok(to_array2(py, &m))
    }

    /// The conditioned nominal's band (T, p, p) given observations at the start, the goal and
    /// `via_times`; None for a model without conditioning.
    #[pyo3(signature = (via_times=None))]
    fn nominal_band<'py>(
        &self,
        py: Python<'py>,
        via_times: Option<Vec<f64>>,
    ) -> PyResult<Option<Bound<'py, PyArray3<f64>>>> {
        let times = via_times.unwrap_or_default();
        let Some(cov) = run(py, || self.inner.nominal_band(&times))? else {
            return Ok(None);
        };
        Ok(Some(covariances(py, &cov)?))
    }

    /// The shrinkage of the demos' scatter chosen at fit time (None: no conditioning).
    fn shrinkage(&self) -> Option<f64> {
        self.inner.conditioning.as_ref().map(|c| c.shrinkage())
    }

    #[pyo3(signature = (start, goal, positions, classes, via_times=None, via_points=None))]
    #[allow(clippy::too_many_arguments)]
    fn reproduce<'py>(
        &self,
        py: Python<'py>,
        start: Option<PyReadonlyArray1<'py, f64>>,
        goal: Option<PyReadonlyArray1<'py, f64>>,
        positions: PyReadonlyArray2<'py, f64>,
        classes: Vec<String>,
        via_times: Option<PyReadonlyArray1<'py, f64>>,
        via_points: Option<PyReadonlyArray2<'py, f64>>,
    ) -> PyResult<PyPlan> {
        let obstacles = obstacles_from(&positions, &classes)?;
        let (s, g) = (point(&start), point(&goal));
        let via = vias(&via_times, &via_points)?;
        let plan = run_interruptible(py, |cancel| {
            self.inner
                .reproduce_through(s.as_deref(), g.as_deref(), &via, &obstacles, cancel)
        })?;
        Ok(PyPlan { inner: plan })
    }

    #[pyo3(signature = (starts, goals, environments, n_threads=None))]
    fn reproduce_batch<'py>(
        &self,
        py: Python<'py>,
        starts: PyReadonlyArray2<'py, f64>,
        goals: PyReadonlyArray2<'py, f64>,
        environments: Vec<(PyReadonlyArray2<'py, f64>, Vec<String>)>,
        n_threads: Option<Int<usize>>,
    ) -> PyResult<Vec<PyPlan>> {
        let n_threads = opt_int(n_threads, "n_threads")?;
        let rows = |a: &PyReadonlyArray2<'py, f64>| -> Vec<Vec<f64>> {
            matrix(a)
                .row_iter()
                .map(|r| r.iter().cloned().collect())
                .collect()
        };
        let (s, g) = (rows(&starts), rows(&goals));
        let envs: Vec<Vec<Obstacle>> = environments
            .iter()
            .map(|(p, c)| obstacles_from(p, c))
            .collect::<PyResult<_>>()?;
        let plans = run_interruptible(py, |cancel| {
            self.inner.reproduce_batch(&s, &g, &envs, n_threads, cancel)
        })?;
        Ok(plans.into_iter().map(|inner| PyPlan { inner }).collect())
    }

    /// Section V's scores per demo, from the nominal's start or each demo's own (`start`).
    #[pyo3(signature = (demos, goals=None, start="nominal"))]
    fn score<'py>(
        &self,
        py: Python<'py>,
        demos: Vec<PyRef<'py, PyDemo>>,
        goals: Option<PyReadonlyArray2<'py, f64>>,
        start: &str,
    ) -> PyResult<PyScores> {
        let from = ScoreFrom::try_from(start).map_err(PyLfdError)?;
        let demos = demos_of(&demos);
        let goals: Option<Vec<Vec<f64>>> = goals.map(|g| {
            matrix(&g)
                .row_iter()
                .map(|r| r.iter().cloned().collect())
                .collect()
        });
        let inner = run_interruptible(py, |cancel| {
            self.inner.score(&demos, goals.as_deref(), from, cancel)
        })?;
        Ok(PyScores { inner })
    }

    fn to_json(&self, py: Python<'_>) -> PyResult<String> {
        run(py, || io::to_json(&self.inner))
    }

    #[staticmethod]
    #[pyo3(signature = (s, expect_classes=None))]
    fn from_json(py: Python<'_>, s: &str, expect_classes: Option<Vec<String>>) -> PyResult<Self> {
        let m = run(py, || io::from_json(s, expect_classes.as_deref()))?;
        Ok(PyTaskModel { inner: m })
    }
}

/// Section V's scores of a task model ([`Scores`]): `mse_r`, `mse_av`, `pr` per demo.
#[pyclass(module = "lfd._core", name = "Scores", frozen)]
pub struct PyScores {
    inner: Scores,
}

inner_getters!(PyScores |v, py| {
    mse_r -> Bound<'py, PyArray1<f64>> = PyArray1::from_slice(py, &v.mse_r);
    mse_av -> Bound<'py, PyArray1<f64>> = PyArray1::from_slice(py, &v.mse_av);
    pr -> Bound<'py, PyArray1<f64>> = PyArray1::from_slice(py, &v.pr);
});

/// `MSE` of each path against its demo (`scores::mse`), shape `(D,)`.
#[pyfunction]
fn scores_mse<'py>(
    py: Python<'py>,
    paths: Vec<PyReadonlyArray2<'py, f64>>,
    demos: Vec<PyReadonlyArray2<'py, f64>>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    if paths.len() != demos.len() {
        return Err(PyLfdError(LfdError::invalid(
            "paths",
            format!("give one per demo ({}), got {}", demos.len(), paths.len()),
        ))
        .into());
    }
    let pairs: Vec<_> = paths
        .iter()
        .zip(&demos)
        .map(|(p, d)| (matrix(p), matrix(d)))
        .collect();
    let v = run(py, || {
        pairs
            .iter()
            .map(|(p, d)| scores::mse(p, d))
            .collect::<lfd_core::Result<Vec<f64>>>()
    })?;
    Ok(PyArray1::from_vec(py, v))
}

/// `Pr` of each demo from its `MSE_R` and `MSE_av` (`scores::precision`), shape `(D,)`.
#[pyfunction]
fn scores_precision<'py>(
    py: Python<'py>,
    mse_r: PyReadonlyArray1<'py, f64>,
    mse_av: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (r, a) = (mse_r.as_array(), mse_av.as_array());
    if r.len() != a.len() {
        return Err(PyLfdError(LfdError::shape(
            "mse_av",
            format!("({},), as `mse_r`", r.len()),
            format!("({},)", a.len()),
        ))
        .into());
    }
    let v: Vec<f64> = guard(|| {
        Ok(r.iter()
            .zip(a.iter())
            .map(|(&r, &a)| scores::precision(r, a))
            .collect())
    })?;
    Ok(PyArray1::from_vec(py, v))
}

/// A timed path ([`Trajectory`]): `t (T,)`, `x`, `xd`, `xdd` (`T x p`).
#[pyclass(module = "lfd._core", name = "Trajectory", frozen)]
pub struct PyTrajectory {
    inner: Trajectory,
}

inner_getters!(PyTrajectory |v, py| {
    t -> Bound<'py, PyArray1<f64>> = PyArray1::from_slice(py, v.t.as_slice());
    x -> Bound<'py, numpy::PyArray2<f64>> = to_array2(py, &v.x);
    xd -> Bound<'py, numpy::PyArray2<f64>> = to_array2(py, &v.xd);
    xdd -> Bound<'py, numpy::PyArray2<f64>> = to_array2(py, &v.xdd);
});

/// The [`Trajectory`] of a path `x` (`T >= 3` equally spaced samples) run in `duration`.
#[pyfunction]
fn timed(py: Python<'_>, x: PyReadonlyArray2<'_, f64>, duration: f64) -> PyResult<PyTrajectory> {
    let x = matrix(&x);
    let inner = run(py, || trajectory::timed(&x, duration))?;
    Ok(PyTrajectory { inner })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(task_fit, m)?)?;
    m.add_function(wrap_pyfunction!(scores_mse, m)?)?;
    m.add_function(wrap_pyfunction!(scores_precision, m)?)?;
    m.add_function(wrap_pyfunction!(timed, m)?)?;
    m.add_class::<PyTaskParams>()?;
    m.add_class::<PyTaskModel>()?;
    m.add_class::<PyScores>()?;
    m.add_class::<PyTrajectory>()?;
    Ok(())
}
