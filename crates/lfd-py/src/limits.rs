//! Bindings of lfd-core's `limits`: `Limits` ([`PyLimits`]), the peaks of a path and of the
//! demos, and the duration a path needs to meet limits (`lfd.limits`).

use crate::convert::matrix;
use crate::error::{guard, run};
use lfd_core::limits::{self, Limits};
use numpy::PyReadonlyArray2;
use pyo3::prelude::*;

/// Speed and acceleration limits, checked once by the core (see `lfd.Limits`).
#[pyclass(module = "lfd._core", name = "Limits", frozen)]
pub struct PyLimits {
    pub inner: Limits,
}

#[pymethods]
impl PyLimits {
    /// Limits of `max_speed` (length / s) and `max_accel` (length / s^2), finite and > 0.
    #[new]
    fn new(max_speed: f64, max_accel: f64) -> PyResult<Self> {
        let inner = guard(|| Limits::new(max_speed, max_accel))?;
        Ok(PyLimits { inner })
    }

    /// The largest speed.
    #[getter]
    fn max_speed(&self) -> f64 {
        self.inner.max_speed()
    }

    /// The largest acceleration.
    #[getter]
    fn max_accel(&self) -> f64 {
        self.inner.max_accel()
    }

    /// Limits per unit duration run in `duration` seconds: (max_speed / D, max_accel / D^2).
    fn at_duration(&self, duration: f64) -> PyResult<PyLimits> {
        let inner = guard(|| self.inner.at_duration(duration))?;
        Ok(PyLimits { inner })
    }
}

/// The peaks (largest speed, largest acceleration) of a path run in `duration` seconds.
#[pyfunction]
fn path_peaks(py: Python<'_>, x: PyReadonlyArray2<'_, f64>, duration: f64) -> PyResult<(f64, f64)> {
    let x = matrix(&x);
    run(py, || limits::peaks(&x, duration))
}

/// The demos' peaks per unit duration (each demo's samples over t in [0, 1]).
#[pyfunction]
fn demo_peaks(py: Python<'_>, demos: Vec<PyReadonlyArray2<'_, f64>>) -> PyResult<(f64, f64)> {
    let demos: Vec<_> = demos.iter().map(matrix).collect();
    run(py, || limits::demo_peaks(&demos))
}

/// The smallest duration >= `duration` at which the path `x` meets `limits` (uniform scaling).
#[pyfunction]
fn limited_duration(
    py: Python<'_>,
    x: PyReadonlyArray2<'_, f64>,
    duration: f64,
    limits: PyRef<'_, PyLimits>,
) -> PyResult<f64> {
    let x = matrix(&x);
    let l = limits.inner;
    run(py, || limits::limited_duration(&x, duration, &l))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyLimits>()?;
    m.add_function(wrap_pyfunction!(path_peaks, m)?)?;
    m.add_function(wrap_pyfunction!(demo_peaks, m)?)?;
    m.add_function(wrap_pyfunction!(limited_duration, m)?)?;
    Ok(())
}
