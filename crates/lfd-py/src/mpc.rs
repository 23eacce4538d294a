//! Bindings of lfd-core's `reward`, `frame` and `mpc`: one pyclass per core type.
//!
//! - `Reward` ([`PyReward`]) wraps [`Reward`], built and checked once by the core; its
//!   evaluations and theta packing call the core.
//! - `Mpc` ([`PyMpc`]) wraps [`MpcParams`], built once through its `with_*` setters (each names
//!   its argument); the ioc and task bindings take the params out with [`PyMpc::params`].
//! - `Plan` ([`PyPlan`]) wraps [`Plan`], with array getters.
//!
//! Obstacles cross as `(positions (n, p), classes)`.

use crate::convert::{matrix, opt_int, to_array1, to_array2, Int};
use crate::error::{guard, run_interruptible, run_sized};
use lfd_core::frame::Frame;
use lfd_core::mpc::{self, MpcParams, Plan, StepSolver};
use lfd_core::reward::{self, Obstacle, Reward};
use nalgebra::DMatrix;
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArrayDyn,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

fn values(a: &PyReadonlyArrayDyn<'_, f64>) -> Vec<f64> {
    a.as_array().iter().cloned().collect()
}

/// Core obstacles from `(positions (n, p), classes)`.
pub fn obstacles_from(
    positions: &PyReadonlyArray2<'_, f64>,
    classes: &[String],
) -> PyResult<Vec<Obstacle>> {
    let pos = matrix(positions);
    if pos.nrows() != classes.len() {
        return Err(PyValueError::new_err(format!(
            "`obstacles`: {} positions for {} classes",
            pos.nrows(),
            classes.len()
        )));
    }
    guard(|| {
        Ok((0..pos.nrows())
            .map(|j| Obstacle::new(pos.row(j).iter().cloned().collect(), classes[j].clone()))
            .collect())
    })
}

/// The learnt reward of eq. (5), checked once by the core.
#[pyclass(module = "lfd._core", name = "Reward", frozen)]
pub struct PyReward {
    pub inner: Reward,
}

impl PyReward {
    /// The core reward.
    pub fn reward(&self) -> &Reward {
        &self.inner
    }

    /// `eval` (one of the core's evaluations) at `x` with its nominal point and obstacles.
    fn eval<T>(
        &self,
        x: &PyReadonlyArray1<'_, f64>,
        nominal_point: &PyReadonlyArray1<'_, f64>,
        obs_pos: &PyReadonlyArray2<'_, f64>,
        obs_cls: &[String],
        eval: impl FnOnce(&Reward, &[f64], &[f64], &[Obstacle]) -> lfd_core::Result<T>,
    ) -> PyResult<T> {
        let obs = obstacles_from(obs_pos, obs_cls)?;
        guard(|| eval(&self.inner, &point(x), &point(nominal_point), &obs))
    }
}

fn point(x: &PyReadonlyArray1<'_, f64>) -> Vec<f64> {
    x.as_array().iter().cloned().collect()
}

#[pymethods]
impl PyReward {
    /// A reward with `q` and one `r_inv` per class, each its diagonal (p,) or a diagonal
    /// (p, p) matrix; every check is the core's (`reward::diagonal`, `Reward::new`).
    #[new]
    fn new(
        q: PyReadonlyArrayDyn<'_, f64>,
        classes: Vec<String>,
        r_inv: Vec<PyReadonlyArrayDyn<'_, f64>>,
    ) -> PyResult<Self> {
        if r_inv.len() != classes.len() {
            return Err(PyValueError::new_err(format!(
                "`R_inv`: {} diagonals for {} classes",
                r_inv.len(),
                classes.len()
            )));
        }
        let inner = guard(|| {
            let q = reward::diagonal("Q", q.shape(), &values(&q))?;
            let cl = classes
                .iter()
                .zip(&r_inv)
                .map(|(c, r)| {
                    let d = reward::diagonal(&format!("R_inv[{c:?}]"), r.shape(), &values(r))?;
                    Ok((c.clone(), d))
                })
                .collect::<lfd_core::Result<Vec<_>>>()?;
            Reward::new(q, cl)
        })?;
        Ok(PyReward { inner })
    }

    /// The reward of log-parameters `theta` (p (1 + K),) for `classes` (the core's packing).
    #[staticmethod]
    fn from_theta(theta: PyReadonlyArray1<'_, f64>, classes: Vec<String>) -> PyResult<Self> {
        Ok(PyReward {
            inner: guard(|| Reward::unpack_theta(&point(&theta), &classes))?,
        })
    }

    /// `log([diag Q, diag R_inv[c] ...])`.
    #[getter]
    fn theta<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let theta = guard(|| Ok(self.inner.theta()))?;
        Ok(PyArray1::from_vec(py, theta))
    }

    /// Diagonal of Q (p,).
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.q())
    }

    /// Class names in order.
    #[getter]
    fn classes(&self) -> Vec<String> {
        self.inner.classes().to_vec()
    }

    /// Diagonals of R_inv, one row per class (K, p).
    #[getter]
    fn r_inv<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let (k, p) = (self.inner.classes().len(), self.inner.dim());
        to_array2(py, &DMatrix::from_fn(k, p, |c, i| self.inner.r_inv(c)[i]))
    }

    /// Spatial dimension p.
    #[getter]
    fn dim(&self) -> usize {
        self.inner.dim()
    }

    /// R(x).
    fn value(
        &self,
        x: PyReadonlyArray1<'_, f64>,
        nominal_point: PyReadonlyArray1<'_, f64>,
        obs_pos: PyReadonlyArray2<'_, f64>,
        obs_cls: Vec<String>,
    ) -> PyResult<f64> {
        self.eval(&x, &nominal_point, &obs_pos, &obs_cls, Reward::value)
    }

    /// grad_x R (p,).
    fn gradient<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        nominal_point: PyReadonlyArray1<'py, f64>,
        obs_pos: PyReadonlyArray2<'py, f64>,
        obs_cls: Vec<String>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let v = self.eval(&x, &nominal_point, &obs_pos, &obs_cls, Reward::gradient)?;
        Ok(to_array1(py, &v))
    }

    /// hess_x R (p, p).
    fn hessian<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        nominal_point: PyReadonlyArray1<'py, f64>,
        obs_pos: PyReadonlyArray2<'py, f64>,
        obs_cls: Vec<String>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let v = self.eval(&x, &nominal_point, &obs_pos, &obs_cls, Reward::hessian)?;
        Ok(to_array2(py, &v))
    }

    /// dR/dtheta (p (1 + K),).
    fn theta_gradient<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        nominal_point: PyReadonlyArray1<'py, f64>,
        obs_pos: PyReadonlyArray2<'py, f64>,
        obs_cls: Vec<String>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let v = self.eval(
            &x,
            &nominal_point,
            &obs_pos,
            &obs_cls,
            Reward::theta_gradient,
        )?;
        Ok(to_array1(py, &v))
    }

    /// d(grad_x R)/dtheta (p, p (1 + K)).
    fn mixed<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        nominal_point: PyReadonlyArray1<'py, f64>,
        obs_pos: PyReadonlyArray2<'py, f64>,
        obs_cls: Vec<String>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let v = self.eval(&x, &nominal_point, &obs_pos, &obs_cls, Reward::mixed)?;
        Ok(to_array2(py, &v))
    }
}

/// The MPC settings, built and checked once by the core's `with_*` setters.
#[pyclass(module = "lfd._core", name = "Mpc", frozen)]
pub struct PyMpc {
    pub inner: MpcParams,
}

impl PyMpc {
    /// The core settings (for the ioc and task bindings).
    pub fn params(&self) -> &MpcParams {
        &self.inner
    }
}

#[pymethods]
impl PyMpc {
    /// Settings from the arguments of `lfd.MPC` (d_bounds split into `d_min`, `d_max`); `None`
    /// keeps the core's default (`MpcParams::default()`, read back by the getters).
    #[new]
    #[pyo3(signature = (*, horizon=None, lag=None, u_max=None, d_min=None, d_max=None, a=None,
        b=None, max_iter=None, tol=None, solver=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        horizon: Option<Int<usize>>,
        lag: Option<f64>,
        u_max: Option<f64>,
        d_min: Option<Vec<f64>>,
        d_max: Option<Vec<f64>>,
        a: Option<PyReadonlyArrayDyn<'_, f64>>,
        b: Option<PyReadonlyArrayDyn<'_, f64>>,
        max_iter: Option<Int<usize>>,
        tol: Option<f64>,
        solver: Option<&str>,
    ) -> PyResult<Self> {
        let (horizon, max_iter) = (opt_int(horizon, "horizon")?, opt_int(max_iter, "max_iter")?);
        let linear = match (a, b) {
            (Some(a), Some(b)) => Some((square(&a, "A")?, square(&b, "B")?)),
            (None, None) => None,
            (Some(_), None) => {
                return Err(PyValueError::new_err("`B` is required when `A` is given"))
            }
            (None, Some(_)) => {
                return Err(PyValueError::new_err("`A` is required when `B` is given"))
            }
        };
        let bounds = match (d_min, d_max) {
            (Some(lo), Some(hi)) => Some((lo, hi)),
            (None, None) => None,
            _ => {
                return Err(PyValueError::new_err(
                    "`d_bounds` needs both d_min and d_max",
                ))
            }
        };
        let inner = guard(|| {
            let mut p = MpcParams::default();
            if let Some(h) = horizon {
                p = p.with_horizon(h)?;
            }
            if let Some(l) = lag {
                p = p.with_lag(l)?;
            }
            if let Some((a, b)) = &linear {
                p = p.with_linear(a, b)?;
            }
            p = p.with_u_max(u_max)?.with_d_bounds(bounds)?;
            if let Some(m) = max_iter {
                p = p.with_max_iter(m)?;
            }
            if let Some(t) = tol {
                p = p.with_tol(t)?;
            }
            if let Some(s) = solver {
                p = p.with_solver(StepSolver::from_name(s)?);
            }
            Ok(p)
        })?;
        Ok(PyMpc { inner })
    }

    /// Prediction horizon.
    #[getter]
    fn horizon(&self) -> usize {
        self.inner.horizon()
    }

    /// The lag `a` of the offsets (None with user dynamics `A`, `B`).
    #[getter]
    fn lag(&self) -> Option<f64> {
        match self.inner.dynamics() {
            mpc::Dynamics::Lag(a) => Some(*a),
            mpc::Dynamics::Linear { .. } => None,
        }
    }

    /// Command bound (None: unbounded).
    #[getter]
    fn u_max(&self) -> Option<f64> {
        self.inner.u_max()
    }

    /// Offset bounds `(d_min, d_max)` (None: unbounded).
    #[getter]
    fn d_bounds(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        self.inner.d_bounds().cloned()
    }

    /// Iteration cap per step.
    #[getter]
    fn max_iter(&self) -> usize {
        self.inner.max_iter()
    }

    /// Tolerance.
    #[getter]
    fn tol(&self) -> f64 {
        self.inner.tol()
    }

    /// Step solver, "newton" or "lbfgs".
    #[getter]
    fn solver(&self) -> &'static str {
        self.inner.solver().name()
    }
}

/// A user dynamics matrix (`A` or `B`) as an nalgebra matrix: a 2-D array, else `ValueError`
/// naming `name` and the shape (squareness and values are the core's to check).
fn square(a: &PyReadonlyArrayDyn<'_, f64>, name: &str) -> PyResult<DMatrix<f64>> {
    let shape = a.shape();
    if shape.len() != 2 {
        let dims: Vec<String> = shape.iter().map(|n| n.to_string()).collect();
        let comma = if dims.len() == 1 { "," } else { "" };
        return Err(PyValueError::new_err(format!(
            "`{name}` must be a 2-D (m, m) array, got ndim {} (shape ({}{comma}))",
            dims.len(),
            dims.join(", ")
        )));
    }
    let v = a.as_array();
    Ok(DMatrix::from_fn(shape[0], shape[1], |i, j| v[[i, j]]))
}

/// A closed-loop plan.
#[pyclass(module = "lfd._core", name = "Plan", frozen)]
pub struct PyPlan {
    pub inner: Plan,
}

inner_getters!(PyPlan |v, py| {
    /// Positions (T, p).
    path -> Bound<'py, PyArray2<f64>> = to_array2(py, &v.path);
    /// Normal offsets (T, m).
    offsets -> Bound<'py, PyArray2<f64>> = to_array2(py, &v.offsets);
    /// Applied commands (T - 1, m).
    commands -> Bound<'py, PyArray2<f64>> = to_array2(py, &v.commands);
    /// Solver iterations per step (T - 1,).
    iterations -> Bound<'py, PyArray1<i64>> = PyArray1::from_vec(
        py,
        v.iterations.iter().map(|&i| i as i64).collect(),
    );
    /// Whether each step converged (T - 1,).
    converged -> Bound<'py, PyArray1<bool>> = PyArray1::from_slice(py, &v.converged);
    /// What the task model's reproduction warns of (texts; empty from the MPC alone).
    warnings -> Vec<String> = v.warnings.clone();
});

/// Normal bases along a path: array (T, p, m).
#[pyfunction]
fn path_normals<'py>(
    py: Python<'py>,
    nominal: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let nom = matrix(&nominal);
    let (data, t_len, p, m) = guard(|| {
        let f = Frame::new(&nom)?;
        let (t_len, p, m) = (f.len(), f.dim(), f.normal_dim());
        let mut data = Vec::with_capacity(t_len * p * m);
        for t in 0..t_len {
            for i in 0..p {
                for k in 0..m {
                    data.push(f.normal(t, k)[i]);
                }
            }
        }
        Ok((data, t_len, p, m))
    })?;
    Ok(PyArray1::from_vec(py, data)
        .reshape([t_len, p, m])?
        .into_any())
}

/// One closed-loop plan (GIL released while planning).
#[pyfunction]
fn plan(
    py: Python<'_>,
    nominal: PyReadonlyArray2<'_, f64>,
    obs_pos: PyReadonlyArray2<'_, f64>,
    obs_cls: Vec<String>,
    reward: PyRef<'_, PyReward>,
    mpc: PyRef<'_, PyMpc>,
) -> PyResult<PyPlan> {
    let obs = obstacles_from(&obs_pos, &obs_cls)?;
    let nom = matrix(&nominal);
    let (rw, p) = (&reward.inner, &mpc.inner);
    let work = guard(|| Ok(mpc::plan_work(nom.nrows(), obs.len(), p)))?;
    let inner = run_sized(py, work, |cancel| mpc::plan(&nom, &obs, rw, p, cancel))?;
    Ok(PyPlan { inner })
}

/// Plans for many environments in parallel (rayon, GIL released).
#[pyfunction]
#[pyo3(signature = (nominals, environments, reward, mpc, n_threads=None))]
fn plan_batch<'py>(
    py: Python<'py>,
    nominals: Vec<PyReadonlyArray2<'py, f64>>,
    environments: Vec<(PyReadonlyArray2<'py, f64>, Vec<String>)>,
    reward: PyRef<'py, PyReward>,
    mpc: PyRef<'py, PyMpc>,
    n_threads: Option<Int<usize>>,
) -> PyResult<Vec<PyPlan>> {
    let n_threads = opt_int(n_threads, "n_threads")?;
    let noms: Vec<DMatrix<f64>> = nominals.iter().map(matrix).collect();
    let envs = environments
        .iter()
        .map(|(pos, cls)| obstacles_from(pos, cls))
        .collect::<PyResult<Vec<_>>>()?;
    let (rw, p) = (&reward.inner, &mpc.inner);
    let result = run_interruptible(py, |cancel| {
        mpc::plan_batch(&noms, &envs, rw, p, n_threads, cancel)
    })?;
    Ok(result.into_iter().map(|inner| PyPlan { inner }).collect())
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyReward>()?;
    m.add_class::<PyMpc>()?;
    m.add_class::<PyPlan>()?;
    m.add_function(wrap_pyfunction!(path_normals, m)?)?;
    m.add_function(wrap_pyfunction!(plan, m)?)?;
    m.add_function(wrap_pyfunction!(plan_batch, m)?)?;
    Ok(())
}
