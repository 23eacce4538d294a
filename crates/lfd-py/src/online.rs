//! Bindings of lfd-core's `online`: `OnlinePlanner` ([`PyOnlinePlanner`]) wraps
//! [`OnlinePlanner`]. One tick is one call: the arrays are read in place (float64, C order),
//! their shapes and values are checked by the core, the tick runs with the GIL released. With
//! limits, each tick's command goes through the core's [`RateLimiter`] (`lfd_core::limits`).

use crate::convert::{matrix, Int};
use crate::error::{guard, run};
use crate::limits::PyLimits;
use crate::mpc::{PyMpc, PyReward};
use crate::task::{point, vias, PyTaskModel};
use lfd_core::limits::RateLimiter;
use lfd_core::online::OnlinePlanner;
use numpy::{
    PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArrayDyn,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;

/// The planner stepped one control tick at a time (see `lfd.OnlinePlanner`).
#[pyclass(module = "lfd._core", name = "OnlinePlanner")]
pub struct PyOnlinePlanner {
    pub inner: OnlinePlanner,
    classes: Vec<usize>,
    /// The rate limiter on the commands (with limits).
    limiter: Option<RateLimiter>,
    /// Ticks since the start (or the last reset).
    ticks: usize,
}

fn array<'py>(name: &str, a: &Bound<'py, PyAny>) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    a.extract::<PyReadonlyArrayDyn<'py, f64>>()
        .map_err(|_| PyTypeError::new_err(format!("`{name}` must be a float64 numpy array")))
}

/// A contiguous copy of `a` when it is not C-contiguous.
fn values<'a>(a: &'a PyReadonlyArrayDyn<'_, f64>) -> std::borrow::Cow<'a, [f64]> {
    match a.as_slice() {
        Ok(s) => std::borrow::Cow::Borrowed(s),
        Err(_) => std::borrow::Cow::Owned(a.as_array().iter().cloned().collect()),
    }
}

#[pymethods]
impl PyOnlinePlanner {
    /// A planner along `nominal` (T, p) for up to `max_obstacles` obstacles per tick, `dt`
    /// the time between samples, `phase_gain` the phase-stopping gain, `limits` the speed and
    /// acceleration limits of the commands (None: the MPC's commands as they are).
    #[new]
    #[pyo3(signature = (nominal, reward, mpc, max_obstacles, dt, phase_gain=None, limits=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        nominal: PyReadonlyArray2<'_, f64>,
        reward: PyRef<'_, PyReward>,
        mpc: PyRef<'_, PyMpc>,
        max_obstacles: Int<usize>,
        dt: f64,
        phase_gain: Option<f64>,
        limits: Option<PyRef<'_, PyLimits>>,
    ) -> PyResult<Self> {
        let max_obstacles = max_obstacles.get("max_obstacles")?;
        let nom = matrix(&nominal);
        let (rw, p) = (reward.reward(), mpc.params());
        let lim = limits.map(|l| l.inner);
        let (inner, limiter) = run(py, || {
            // `None` keeps the core's default gain
            let mut op = OnlinePlanner::new(&nom, rw, p, max_obstacles, dt)?;
            if let Some(g) = phase_gain {
                op = op.with_phase_gain(g)?;
            }
            let rl = lim
                .map(|l| RateLimiter::new(&l, dt, op.dim(), op.position()))
                .transpose()?;
            Ok((op, rl))
        })?;
        Ok(PyOnlinePlanner {
            inner,
            classes: Vec::with_capacity(max_obstacles),
            limiter,
            ticks: 0,
        })
    }

    /// One tick: the commanded position (p,).
    #[pyo3(signature = (obstacles, velocities=None, actual=None, classes=None, trajectory=None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        obstacles: &Bound<'py, PyAny>,
        velocities: Option<&Bound<'py, PyAny>>,
        actual: Option<&Bound<'py, PyAny>>,
        classes: Option<Vec<String>>,
        trajectory: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let obs = array("obstacles", obstacles)?;
        guard(|| self.inner.check_shape("obstacles", obs.shape(), None))?;
        let vel = velocities.map(|v| array("velocities", v)).transpose()?;
        if let Some(v) = &vel {
            guard(|| {
                self.inner
                    .check_shape("velocities", v.shape(), Some(obs.shape()))
            })?;
        }
        let tr = trajectory.map(|t| array("trajectory", t)).transpose()?;
        if let Some(t) = &tr {
            guard(|| {
                self.inner
                    .check_shape("trajectory", t.shape(), Some(obs.shape()))
            })?;
        }
        let act = actual.map(|a| array("actual", a)).transpose()?;
        if let Some(a) = &act {
            guard(|| self.inner.check_shape("actual", a.shape(), None))?;
        }
        if let Some(c) = &classes {
            guard(|| self.inner.class_indices(c, &mut self.classes))?;
        }
        let (o, v, a) = (
            values(&obs),
            vel.as_ref().map(values),
            act.as_ref().map(values),
        );
        let cls = classes.is_some().then_some(&self.classes[..]);
        let inner = &mut self.inner;
        let t = tr.as_ref().map(values);
        let limiter = &mut self.limiter;
        let x = run(py, || {
            let s = inner.step_predicted(&o, cls, v.as_deref(), t.as_deref(), a.as_deref())?;
            let x = match limiter {
                Some(rl) => rl.follow(&s.position),
                None => s.position,
            };
            Ok(x[..inner.dim()].to_vec())
        })?;
        self.ticks += 1;
        Ok(PyArray1::from_vec(py, x))
    }

    /// Replaces the nominal's samples ahead of the current one with `nominal`'s (T, p) (the
    /// core's `set_nominal_ahead`).
    fn set_nominal(&mut self, py: Python<'_>, nominal: PyReadonlyArray2<'_, f64>) -> PyResult<()> {
        let nom = matrix(&nominal);
        let inner = &mut self.inner;
        run(py, || inner.set_nominal_ahead(&nom))
    }

    /// Re-conditions the motion ahead on `goal` and the via-points ahead with `model` (the
    /// core's `TaskModel::retarget`).
    #[pyo3(signature = (model, start=None, goal=None, via_times=None, via_points=None))]
    fn retarget(
        &mut self,
        py: Python<'_>,
        model: PyRef<'_, PyTaskModel>,
        start: Option<PyReadonlyArray1<'_, f64>>,
        goal: Option<PyReadonlyArray1<'_, f64>>,
        via_times: Option<PyReadonlyArray1<'_, f64>>,
        via_points: Option<PyReadonlyArray2<'_, f64>>,
    ) -> PyResult<()> {
        let (s, g) = (point(&start), point(&goal));
        let via = vias(&via_times, &via_points)?;
        let (task, inner) = (&model.inner, &mut self.inner);
        run(py, || {
            task.retarget(
                inner,
                s.as_deref(),
                g.as_deref(),
                &via,
                &lfd_core::error::never,
            )
        })
    }

    /// The nominal path (T, p), with the samples ahead as the last re-conditioning left them.
    #[getter]
    fn nominal<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        crate::convert::to_array2(py, &self.inner.nominal())
    }

    /// Back to the start.
    fn reset(&mut self) -> PyResult<()> {
        guard(|| {
            self.inner.reset();
            let start = self.inner.position();
            if let Some(rl) = &mut self.limiter {
                rl.reset(start);
            }
            self.ticks = 0;
            Ok(())
        })
    }

    /// Whether the last sample has been reached (with limits: and the command has settled on
    /// it, at rest).
    /// The phase-stopping gain (`alpha_err`).
    #[getter]
    fn phase_gain(&self) -> f64 {
        self.inner.phase_gain()
    }

    #[getter]
    fn done(&self) -> bool {
        self.inner.done() && self.limiter.as_ref().is_none_or(|rl| rl.settled())
    }

    /// Ticks since the start or the last reset (more than the samples when the limiter or
    /// phase stopping lags).
    #[getter]
    fn ticks(&self) -> usize {
        self.ticks
    }

    /// The limits' longest step and largest change of step per tick, `(v_max dt, a_max dt^2)`
    /// (None without limits).
    #[getter]
    fn step_limits(&self) -> Option<(f64, f64)> {
        self.limiter
            .as_ref()
            .map(|rl| (rl.step_max(), rl.change_max()))
    }

    /// The current sample index.
    #[getter]
    fn sample(&self) -> usize {
        self.inner.sample()
    }

    /// The phase in samples.
    #[getter]
    fn phase(&self) -> f64 {
        self.inner.phase()
    }

    /// The commanded position at the current sample (p,).
    #[getter]
    fn position<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = guard(|| {
            let x = match &self.limiter {
                Some(rl) => rl.position(),
                None => self.inner.position(),
            };
            Ok(x[..self.inner.dim()].to_vec())
        })?;
        Ok(PyArray1::from_vec(py, x))
    }

    /// Number of samples T.
    #[getter]
    fn n_samples(&self) -> usize {
        self.inner.len()
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyOnlinePlanner>()?;
    Ok(())
}
