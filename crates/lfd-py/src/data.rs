//! Bindings of lfd-core's `data`: a demonstration as `lfd._core.Demo` ([`PyDemo`] wrapping
//! [`Demo`]), built once from `(points (T, p), obstacle positions (n, p), obstacle classes)` and
//! passed to the task bindings as is.

use crate::convert::{matrix, to_array2};
use crate::error::guard;
use crate::mpc::obstacles_from;
use lfd_core::ioc::Demo;
use numpy::{PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;

/// One demonstration (the core's `Demo`): points and the obstacles of its environment.
#[pyclass(module = "lfd._core", name = "Demo", frozen)]
pub struct PyDemo {
    pub inner: Demo,
}

#[pymethods]
impl PyDemo {
    /// A demo of `points` (T, p) with obstacles at the rows of `positions` (n, p) of `classes`.
    #[new]
    fn new(
        points: PyReadonlyArray2<'_, f64>,
        positions: PyReadonlyArray2<'_, f64>,
        classes: Vec<String>,
    ) -> PyResult<Self> {
        let obstacles = obstacles_from(&positions, &classes)?;
        Ok(PyDemo {
            inner: guard(|| Ok(Demo::new(matrix(&points), obstacles)))?,
        })
    }

    /// The points (T, p).
    #[getter]
    fn points<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_array2(py, &self.inner.points)
    }

    /// The number of obstacles.
    #[getter]
    fn n_obstacles(&self) -> usize {
        self.inner.obstacles.len()
    }
}

/// The core demos of a list of `Demo`s.
pub fn demos_of(demos: &[PyRef<'_, PyDemo>]) -> Vec<Demo> {
    demos.iter().map(|d| d.inner.clone()).collect()
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyDemo>()?;
    Ok(())
}
