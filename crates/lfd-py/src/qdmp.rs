//! Bindings of lfd-core's `qdmp` (the quaternion DMP): `_core.qdmp_fit(orientations, dt, params)`
//! returns a `_core.QDmpModel`; `_core.PoseGmm` (the Riemannian mixture of `mimic::pose`).

use lfd_core::numeric::quat::Quat;
use lfd_core::pose::{PoseGmm, PosePath};
use lfd_core::qdmp::{QDmp, QRolloutSpec, QTrajectory};
use lfd_core::LfdError;
use numpy::ndarray::{Array2, Array3};
use numpy::PyUntypedArrayMethods;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::convert::{opt_int, Int};
use crate::dmp::PyDmpParams;
use crate::error::{guard, run, run_sized, PyLfdError};

fn arr2(py: Python<'_>, n: usize, d: usize, v: Vec<f64>) -> PyResult<Bound<'_, PyArray2<f64>>> {
    let a = Array2::from_shape_vec((n, d), v)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    Ok(a.into_pyarray(py))
}

/// A quaternion argument `(4,)`, or a shape error naming it.
pub(crate) fn quat(
    name: &str,
    a: Option<PyReadonlyArray1<'_, f64>>,
) -> Result<Option<Quat>, LfdError> {
    match a {
        None => Ok(None),
        Some(a) => {
            let v: Vec<f64> = a.as_array().iter().cloned().collect();
            <Quat>::try_from(v.as_slice())
                .map(Some)
                .map_err(|_| LfdError::shape(name, "(4,) (w, x, y, z)", format!("({},)", v.len())))
        }
    }
}

/// A rolled-out orientation path as arrays: (q (n, 4), omega (n, 3), t (n,)).
pub(crate) fn trajectory_arrays(py: Python<'_>, tr: QTrajectory) -> PyResult<QArrays<'_>> {
    let n = tr.n_steps;
    Ok((
        arr2(py, n, 4, tr.q)?,
        arr2(py, n, 3, tr.omega)?,
        PyArray1::from_vec(py, tr.t),
    ))
}

/// Learns a quaternion DMP from `orientations` (n, 4) sampled every `dt` with `params`.
#[pyfunction]
fn qdmp_fit(
    py: Python<'_>,
    orientations: PyReadonlyArray2<'_, f64>,
    dt: f64,
    params: PyRef<'_, PyDmpParams>,
) -> PyResult<PyQDmp> {
    let shape = orientations.shape().to_vec();
    if shape[1] != 4 {
        let e = LfdError::shape(
            "orientations",
            "(n, 4) quaternions (w, x, y, z)",
            format!("({}, {})", shape[0], shape[1]),
        );
        return Err(PyLfdError(e).into());
    }
    let q: Vec<f64> = orientations.as_array().iter().cloned().collect();
    let params = &params.inner;
    let inner = run(py, || QDmp::fit(params, &q, dt))?;
    Ok(PyQDmp { inner })
}

/// A rollout: quaternions (n, 4), angular velocities (n, 3), times (n,).
pub(crate) type QArrays<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
);

/// A fitted quaternion DMP (the orientation part of `lfd.CartesianDMP`).
#[pyclass(module = "lfd._core", name = "QDmpModel", frozen)]
pub struct PyQDmp {
    pub inner: QDmp,
}

#[pymethods]
impl PyQDmp {
    /// Rolls out to a new start / goal orientation and duration: (q (n, 4), omega (n, 3), t (n,)).
    #[pyo3(signature = (start=None, goal=None, duration=None, n_steps=None, substeps=None))]
    fn rollout<'py>(
        &self,
        py: Python<'py>,
        start: Option<PyReadonlyArray1<'py, f64>>,
        goal: Option<PyReadonlyArray1<'py, f64>>,
        duration: Option<f64>,
        n_steps: Option<Int<usize>>,
        substeps: Option<Int<usize>>,
    ) -> PyResult<QArrays<'py>> {
        let spec = QRolloutSpec {
            start: quat("start_orientation", start).map_err(PyLfdError)?,
            goal: quat("goal_orientation", goal).map_err(PyLfdError)?,
            duration,
            n_steps: opt_int(n_steps, "n_steps")?,
            substeps: opt_int(substeps, "substeps")?,
        };
        let work = guard(|| Ok(self.inner.rollout_work(&spec)))?;
        let tr: QTrajectory = run_sized(py, work, |cancel| self.inner.rollout(&spec, cancel))?;
        trajectory_arrays(py, tr)
    }

    /// Forcing weights (3, n_basis).
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let w = self.inner.weights();
        let nb = w.first().map_or(0, Vec::len);
        arr2(py, w.len(), nb, w.iter().flatten().cloned().collect())
    }
    #[getter]
    fn start<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = guard(|| Ok(self.inner.start()))?;
        Ok(PyArray1::from_slice(py, &q))
    }
    #[getter]
    fn goal<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = guard(|| Ok(self.inner.goal()))?;
        Ok(PyArray1::from_slice(py, &q))
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.dt()
    }
    #[getter]
    fn n_samples(&self) -> usize {
        self.inner.n_samples()
    }
    #[getter]
    fn duration(&self) -> f64 {
        self.inner.duration()
    }

    /// The stable JSON form of the model.
    fn to_json(&self) -> PyResult<String> {
        guard(|| serde_json::to_string(&self.inner).map_err(|e| LfdError::Format(e.to_string())))
    }

    /// Reads the form written by `to_json` (ValueError when malformed).
    #[staticmethod]
    fn from_json(s: &str) -> PyResult<PyQDmp> {
        let inner: QDmp = guard(|| {
            let inner: QDmp =
                serde_json::from_str(s).map_err(|e| LfdError::Format(e.to_string()))?;
            inner.validate()?;
            Ok(inner)
        })?;
        Ok(PyQDmp { inner })
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyQDmp>()?;
    m.add_function(wrap_pyfunction!(qdmp_fit, m)?)?;
    register_pose(m)
}

/// A fitted Riemannian mixture over (t, x, q) (`lfd.nominal_pose` uses it).
#[pyclass(module = "lfd._core", name = "PoseGmm", frozen)]
pub struct PyPoseGmm {
    pub inner: PoseGmm,
}

#[pymethods]
impl PyPoseGmm {
    /// EM on the points (t (n,), x (n, p), orientations (n, 4)).
    #[staticmethod]
    #[pyo3(signature = (t, x, orientations, n_components, max_iter=Int::new(100), tol=1e-6, reg_covar=1e-6))]
    #[allow(clippy::too_many_arguments)]
    fn fit(
        py: Python<'_>,
        t: PyReadonlyArray1<'_, f64>,
        x: PyReadonlyArray2<'_, f64>,
        orientations: PyReadonlyArray2<'_, f64>,
        n_components: Int<usize>,
        max_iter: Int<usize>,
        tol: f64,
        reg_covar: f64,
    ) -> PyResult<PyPoseGmm> {
        let (k, it) = (n_components.get("n_components")?, max_iter.get("max_iter")?);
        let qs = orientations.shape().to_vec();
        if qs[1] != 4 {
            let e = LfdError::shape(
                "orientations",
                "(n, 4) quaternions (w, x, y, z)",
                format!("({}, {})", qs[0], qs[1]),
            );
            return Err(PyLfdError(e).into());
        }
        let p = x.shape()[1];
        let t: Vec<f64> = t.as_array().iter().cloned().collect();
        let x: Vec<f64> = x.as_array().iter().cloned().collect();
        let q: Vec<f64> = orientations.as_array().iter().cloned().collect();
        let inner = run(py, || PoseGmm::fit(&t, &x, p, &q, k, it, tol, reg_covar))?;
        Ok(PyPoseGmm { inner })
    }

    /// The nominal pose at the times `t`: (x (n, p), q (n, 4), x_cov (n, p, p), r_cov (n, 3, 3)).
    fn regress<'py>(
        &self,
        py: Python<'py>,
        t: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<PoseArrays<'py>> {
        let ts: Vec<f64> = t.as_array().iter().cloned().collect();
        let path: PosePath = run(py, || self.inner.regress(&ts))?;
        let (n, p) = (ts.len(), self.inner.p);
        let a3 = |v: Vec<f64>, d: usize| -> PyResult<Bound<'py, PyArray3<f64>>> {
            let a = Array3::from_shape_vec((n, d, d), v)
                .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
            Ok(a.into_pyarray(py))
        };
        Ok((
            arr2(py, n, p, path.x)?,
            arr2(py, n, 4, path.q)?,
            a3(path.x_cov, p)?,
            a3(path.r_cov, 3)?,
        ))
    }

    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.inner.weights)
    }
    #[getter]
    fn mean_orientations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let k = self.inner.mean_orientations.len();
        arr2(
            py,
            k,
            4,
            self.inner
                .mean_orientations
                .iter()
                .flatten()
                .cloned()
                .collect(),
        )
    }
    #[getter]
    fn log_likelihood(&self) -> f64 {
        self.inner.log_likelihood
    }
    #[getter]
    fn n_iter(&self) -> usize {
        self.inner.n_iter
    }
}

type PoseArrays<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray3<f64>>,
    Bound<'py, PyArray3<f64>>,
);

/// Checks `orientations` (n, 4) (finite unit quaternions, norm within 1e-6 of 1; ValueError
/// naming `name`) and returns them normalised and sign-continuous.
#[pyfunction]
#[pyo3(signature = (orientations, name="orientations"))]
fn unit_quaternions<'py>(
    py: Python<'py>,
    orientations: PyReadonlyArray2<'py, f64>,
    name: &str,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let shape = orientations.shape().to_vec();
    if shape[1] != 4 {
        let e = LfdError::shape(
            name,
            "(n, 4) quaternions (w, x, y, z)",
            format!("({}, {})", shape[0], shape[1]),
        );
        return Err(PyLfdError(e).into());
    }
    let mut q: Vec<f64> = orientations.as_array().iter().cloned().collect();
    guard(|| {
        lfd_core::numeric::quat::check_unit_rows(name, &mut q)?;
        lfd_core::numeric::quat::make_continuous(&mut q);
        Ok(())
    })?;
    arr2(py, shape[0], 4, q)
}

pub fn register_pose(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(unit_quaternions, m)?)?;
    m.add_class::<PyPoseGmm>()
}
