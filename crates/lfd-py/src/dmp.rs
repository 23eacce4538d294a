//! Bindings of lfd-core's `dmp`: `_core.DmpParams(...)` holds the settings, `_core.dmp_fit(path,
//! dt, params)` returns a `_core.DmpModel`.

use lfd_core::dmp::{
    Dmp, DmpParams, FitData, ForcingRegression, Formulation, RolloutSpec, Trajectory,
};
use lfd_core::LfdError;
use numpy::ndarray::{Array2, Array3};
use numpy::PyUntypedArrayMethods;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::convert::{opt_int, Int};
use crate::error::{guard, run, run_interruptible, run_sized, PyLfdError};

fn count(name: &str, v: i64) -> Result<usize, LfdError> {
    usize::try_from(v).map_err(|_| LfdError::invalid(name, format!("must be at least 1, got {v}")))
}

/// DMP settings (`lfd._core.DmpParams`), built and checked once by the core's `with_*` setters
/// (ValueError naming the first bad argument). The defaults are the core's (`DmpParams::default`,
/// `beta_z = alpha_z / 4` and `alpha_s = -ln 0.01` when not given). `base` gives the fixed fields
/// (those of `movement_primitives_compatible` or of a model file); the arguments replace the rest.
#[pyclass(module = "lfd._core", name = "DmpParams", frozen)]
pub struct PyDmpParams {
    pub inner: DmpParams,
}

#[pymethods]
impl PyDmpParams {
    #[new]
    #[pyo3(signature = (*, n_basis=None, formulation=None, alpha_z=None, beta_z=None, alpha_s=None, regression=None, ridge=None, base=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        n_basis: Option<Int<i64>>,
        formulation: Option<&str>,
        alpha_z: Option<f64>,
        beta_z: Option<f64>,
        alpha_s: Option<f64>,
        regression: Option<&str>,
        ridge: Option<f64>,
        base: Option<PyRef<'_, PyDmpParams>>,
    ) -> PyResult<Self> {
        let n_basis = opt_int(n_basis, "n_basis")?;
        let base = base.map_or_else(DmpParams::default, |b| b.inner.clone());
        let inner = guard(|| {
            let d = DmpParams::default();
            let n_basis = n_basis.map_or(Ok(d.n_basis()), |n| count("n_basis", n))?;
            let formulation = formulation.map_or(Ok(d.formulation()), str::parse::<Formulation>)?;
            let regression =
                regression.map_or(Ok(d.regression()), str::parse::<ForcingRegression>)?;
            base.with_n_basis(n_basis)?
                .with_formulation(formulation)
                .with_gains(alpha_z.unwrap_or(d.alpha_z()), beta_z, alpha_s)?
                .with_regression(regression)
                .with_ridge(ridge.unwrap_or(d.ridge()))
        })?;
        Ok(PyDmpParams { inner })
    }

    /// movement_primitives' DMP (v0.9) with `n_basis` basis functions (`DmpParams::movement_primitives_compatible`).
    #[staticmethod]
    fn movement_primitives_compatible(n_basis: Int<i64>, smooth_scaling: bool) -> PyResult<Self> {
        let n = n_basis.get("n_basis")?;
        let inner = guard(|| {
            DmpParams::movement_primitives_compatible(count("n_basis", n)?, smooth_scaling)
        })?;
        Ok(PyDmpParams { inner })
    }

    /// Every field, as model files record them.
    fn to_json(&self) -> PyResult<String> {
        guard(|| self.inner.to_json())
    }

    /// Reads `to_json`'s form or that of an earlier file (ValueError when malformed).
    #[staticmethod]
    fn from_json(s: &str) -> PyResult<Self> {
        Ok(PyDmpParams {
            inner: guard(|| DmpParams::from_json(s))?,
        })
    }

    #[getter]
    fn n_basis(&self) -> usize {
        self.inner.n_basis()
    }
    #[getter]
    fn formulation(&self) -> String {
        self.inner.formulation().to_string()
    }
    #[getter]
    fn alpha_z(&self) -> f64 {
        self.inner.alpha_z()
    }
    #[getter]
    fn beta_z(&self) -> f64 {
        self.inner.beta_z()
    }
    #[getter]
    fn alpha_s(&self) -> f64 {
        self.inner.alpha_s()
    }
    #[getter]
    fn regression(&self) -> String {
        self.inner.regression().to_string()
    }
    #[getter]
    fn ridge(&self) -> f64 {
        self.inner.ridge()
    }
}

fn rows(a: &PyReadonlyArray2<'_, f64>) -> (Vec<f64>, usize, usize) {
    let shape = a.shape();
    let v: Vec<f64> = match a.as_slice() {
        // a Fortran-ordered buffer is column-major: read it element by element, in row order
        Ok(s) if a.is_c_contiguous() => s.to_vec(),
        _ => a.as_array().iter().cloned().collect(),
    };
    (v, shape[0], shape[1])
}

fn vec1(a: Option<PyReadonlyArray1<'_, f64>>) -> Option<Vec<f64>> {
    a.map(|a| a.as_array().iter().cloned().collect())
}

/// Learns a DMP from `path` (n, d) sampled every `dt` with the settings `params`.
#[pyfunction]
#[pyo3(signature = (path, dt, params, velocities=None, accelerations=None))]
fn dmp_fit(
    py: Python<'_>,
    path: PyReadonlyArray2<'_, f64>,
    dt: f64,
    params: PyRef<'_, PyDmpParams>,
    velocities: Option<PyReadonlyArray2<'_, f64>>,
    accelerations: Option<PyReadonlyArray2<'_, f64>>,
) -> PyResult<PyDmp> {
    let params = &params.inner;
    let (p, n, d) = rows(&path);
    let vel = velocities.as_ref().map(rows);
    let acc = accelerations.as_ref().map(rows);
    for (name, a) in [("velocities", &vel), ("accelerations", &acc)] {
        if let Some((_, r, c)) = a {
            if (*r, *c) != (n, d) {
                return Err(PyLfdError(LfdError::shape(
                    name,
                    format!("({n}, {d}) like path"),
                    format!("({r}, {c})"),
                ))
                .into());
            }
        }
    }
    let data = FitData {
        path: &p,
        n,
        dim: d,
        dt,
        velocities: vel.as_ref().map(|v| v.0.as_slice()),
        accelerations: acc.as_ref().map(|v| v.0.as_slice()),
    };
    let work = params.fit_work(n, d);
    let inner = run_sized(py, work, |cancel| Dmp::fit(params, data, cancel))?;
    Ok(PyDmp { inner })
}

/// A fitted DMP (the core model behind `lfd.DMP`).
#[pyclass(module = "lfd._core", name = "DmpModel", frozen)]
pub struct PyDmp {
    pub inner: Dmp,
}

type Arrays2<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
);
type Arrays3<'py> = (
    Bound<'py, PyArray3<f64>>,
    Bound<'py, PyArray3<f64>>,
    Bound<'py, PyArray3<f64>>,
    Bound<'py, PyArray1<f64>>,
);

fn arr2(py: Python<'_>, n: usize, d: usize, v: Vec<f64>) -> PyResult<Bound<'_, PyArray2<f64>>> {
    let a = Array2::from_shape_vec((n, d), v)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    Ok(a.into_pyarray(py))
}

impl PyDmp {
    fn spec(
        &self,
        duration: Option<f64>,
        n_steps: Option<i64>,
        t_end: Option<f64>,
        start_velocity: Option<Vec<f64>>,
        learnt_start_velocity: bool,
    ) -> Result<RolloutSpec, LfdError> {
        let n_steps = match n_steps {
            Some(n) => Some(usize::try_from(n).map_err(|_| {
                LfdError::invalid("n_steps", format!("must be at least 2, got {n}"))
            })?),
            None => None,
        };
        Ok(RolloutSpec {
            start: None,
            goal: None,
            duration,
            n_steps,
            t_end,
            start_velocity,
            learnt_start_velocity,
        })
    }
}

#[pymethods]
impl PyDmp {
    /// Rolls out to a new start / goal / duration: (y, yd, ydd, t).
    #[pyo3(signature = (start=None, goal=None, duration=None, n_steps=None, t_end=None, start_velocity=None, learnt_start_velocity=false))]
    #[allow(clippy::too_many_arguments)]
    fn rollout<'py>(
        &self,
        py: Python<'py>,
        start: Option<PyReadonlyArray1<'py, f64>>,
        goal: Option<PyReadonlyArray1<'py, f64>>,
        duration: Option<f64>,
        n_steps: Option<Int<i64>>,
        t_end: Option<f64>,
        start_velocity: Option<PyReadonlyArray1<'py, f64>>,
        learnt_start_velocity: bool,
    ) -> PyResult<Arrays2<'py>> {
        let n_steps = opt_int(n_steps, "n_steps")?;
        let mut spec = self
            .spec(
                duration,
                n_steps,
                t_end,
                vec1(start_velocity),
                learnt_start_velocity,
            )
            .map_err(PyLfdError)?;
        spec.start = vec1(start);
        spec.goal = vec1(goal);
        let work = guard(|| Ok(self.inner.rollout_work(&spec)))?;
        let tr: Trajectory = run_sized(py, work, |cancel| self.inner.rollout(&spec, cancel))?;
        let (n, d) = (tr.n_steps, tr.dim);
        Ok((
            arr2(py, n, d, tr.y)?,
            arr2(py, n, d, tr.yd)?,
            arr2(py, n, d, tr.ydd)?,
            PyArray1::from_vec(py, tr.t),
        ))
    }

    /// One rollout per row of `starts` / `goals` (batch, d), in parallel: (Y, YD, YDD, t).
    #[pyo3(signature = (starts, goals, duration=None, n_steps=None, t_end=None, start_velocity=None, n_threads=None, learnt_start_velocity=false))]
    #[allow(clippy::too_many_arguments)]
    fn rollout_batch<'py>(
        &self,
        py: Python<'py>,
        starts: PyReadonlyArray2<'py, f64>,
        goals: PyReadonlyArray2<'py, f64>,
        duration: Option<f64>,
        n_steps: Option<Int<i64>>,
        t_end: Option<f64>,
        start_velocity: Option<PyReadonlyArray1<'py, f64>>,
        n_threads: Option<Int<usize>>,
        learnt_start_velocity: bool,
    ) -> PyResult<Arrays3<'py>> {
        let n_steps = opt_int(n_steps, "n_steps")?;
        let n_threads = opt_int(n_threads, "n_threads")?;
        let spec = self
            .spec(
                duration,
                n_steps,
                t_end,
                vec1(start_velocity),
                learnt_start_velocity,
            )
            .map_err(PyLfdError)?;
        let (s, bs, ds) = rows(&starts);
        let (g, bg, dg) = rows(&goals);
        let dim = self.inner.dim();
        if ds != dim {
            let e = LfdError::shape("starts", format!("(batch, {dim})"), format!("({bs}, {ds})"));
            return Err(PyLfdError(e).into());
        }
        if (bg, dg) != (bs, ds) {
            let e = LfdError::shape(
                "goals",
                format!("({bs}, {dim}) like starts"),
                format!("({bg}, {dg})"),
            );
            return Err(PyLfdError(e).into());
        }
        let (trs, t) = run_interruptible(
            py,
            |cancel| -> Result<(Vec<Trajectory>, Vec<f64>), LfdError> {
                let trs = self
                    .inner
                    .rollout_batch(&s, &g, bs, &spec, n_threads, cancel)?;
                let t = match trs.first() {
                    Some(t) => t.t.clone(),
                    None => self.inner.rollout(&spec, cancel)?.t,
                };
                Ok((trs, t))
            },
        )?;
        let n = t.len();
        let len =
            guard(|| lfd_core::error::checked_len::<f64>("n_steps (the batch)", bs, n * dim))?;
        let buf = || -> PyResult<Vec<f64>> {
            let mut v = Vec::new();
            guard(|| lfd_core::error::try_reserve_for(&mut v, "n_steps (the batch)", len))?;
            Ok(v)
        };
        let (mut y, mut yd, mut ydd) = (buf()?, buf()?, buf()?);
        for tr in trs {
            y.extend_from_slice(&tr.y);
            yd.extend_from_slice(&tr.yd);
            ydd.extend_from_slice(&tr.ydd);
        }
        let a3 = |v: Vec<f64>| -> PyResult<Bound<'py, PyArray3<f64>>> {
            let a = Array3::from_shape_vec((bs, n, dim), v)
                .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
            Ok(a.into_pyarray(py))
        };
        Ok((a3(y)?, a3(yd)?, a3(ydd)?, PyArray1::from_vec(py, t)))
    }

    /// The demonstrated start velocity carried to a new start and goal: (d,).
    #[pyo3(signature = (start=None, goal=None))]
    fn transformed_start_velocity<'py>(
        &self,
        py: Python<'py>,
        start: Option<PyReadonlyArray1<'py, f64>>,
        goal: Option<PyReadonlyArray1<'py, f64>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (s, g) = (vec1(start), vec1(goal));
        let v = guard(|| {
            self.inner
                .transformed_start_velocity(s.as_deref(), g.as_deref())
        })?;
        Ok(PyArray1::from_vec(py, v))
    }

    /// Unscaled forcing F_d(s) at the phases `s`: (len(s), d).
    fn forcing<'py>(
        &self,
        py: Python<'py>,
        s: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let s: Vec<f64> = s.as_array().iter().cloned().collect();
        let f = run(py, || self.inner.forcing(&s))?;
        arr2(py, s.len(), self.inner.dim(), f)
    }

    /// Weights (d, n_basis).
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let w = self.inner.weights();
        let nb = self.inner.params().n_basis();
        arr2(py, w.len(), nb, w.iter().flatten().cloned().collect())
    }
    #[getter]
    fn centers<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let c = guard(|| Ok(self.inner.params().centers()))?;
        Ok(PyArray1::from_vec(py, c))
    }
    #[getter]
    fn widths<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let w = guard(|| Ok(self.inner.params().basis_widths()))?;
        Ok(PyArray1::from_vec(py, w))
    }
    #[getter]
    fn start<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.start())
    }
    #[getter]
    fn goal<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.goal())
    }
    #[getter]
    fn start_velocity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.start_velocity())
    }
    #[getter]
    fn degenerate(&self) -> Vec<bool> {
        self.inner.degenerate().to_vec()
    }
    #[getter]
    fn compensation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let k = guard(|| self.inner.compensation(&lfd_core::error::never))?;
        Ok(PyArray1::from_slice(py, k))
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
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    #[getter]
    fn duration(&self) -> f64 {
        self.inner.duration()
    }
    /// The phase `s(t) = exp(-alpha_s t / duration)` at the times `t` (`duration` defaults to the
    /// demonstration's; ValueError naming `t` / `duration` when it is not finite).
    #[pyo3(signature = (t, duration=None))]
    fn phase<'py>(
        &self,
        py: Python<'py>,
        t: PyReadonlyArray1<'py, f64>,
        duration: Option<f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let t: Vec<f64> = t.as_array().iter().cloned().collect();
        let s = guard(|| self.inner.phase(&t, duration))?;
        Ok(PyArray1::from_vec(py, s))
    }

    /// The settings it was fitted with.
    #[getter]
    fn params(&self) -> PyDmpParams {
        PyDmpParams {
            inner: self.inner.params().clone(),
        }
    }

    /// The stable JSON form of the model.
    fn to_json(&self) -> PyResult<String> {
        guard(|| self.inner.to_json())
    }

    /// Reads the form written by `to_json` (ValueError when malformed).
    #[staticmethod]
    fn from_json(s: &str) -> PyResult<PyDmp> {
        Ok(PyDmp {
            inner: guard(|| Dmp::from_json(s))?,
        })
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyDmp>()?;
    m.add_function(wrap_pyfunction!(dmp_fit, m)?)?;
    m.add_class::<PyDmpParams>()?;
    Ok(())
}
