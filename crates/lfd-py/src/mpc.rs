//! Bindings of lfd-core's `reward`, `frame` and `mpc`.
//!
//! The Python wrappers (python/lfd/mpc.py) pass the reward as `(Q (p,), classes, R_inv (K, p))`,
//! obstacles as `(positions (n, p), classes)` and the MPC settings as a dict.

use crate::convert::{matrix, to_array2};
use crate::convert::{opt_int, Int};
use crate::error::{run_interruptible, run_sized, to_py};
use lfd_core::frame::Frame;
use lfd_core::mpc::{self, MpcParams, Plan, StepSolver};
use lfd_core::reward::{Obstacle, Reward};
use nalgebra::{DMatrix, DVector};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The core reward from its Python parts.
pub fn reward_from(
    q: &PyReadonlyArray1<'_, f64>,
    classes: &[String],
    r_inv: &PyReadonlyArray2<'_, f64>,
) -> PyResult<Reward> {
    let q: Vec<f64> = q.as_array().iter().cloned().collect();
    let r = matrix(r_inv);
    if r.nrows() != classes.len() {
        return Err(PyValueError::new_err(format!(
            "`R_inv` has {} rows for {} classes",
            r.nrows(),
            classes.len()
        )));
    }
    let cl = classes
        .iter()
        .enumerate()
        .map(|(c, name)| (name.clone(), r.row(c).iter().cloned().collect()))
        .collect();
    to_py(Reward::new(q, cl))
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
    Ok((0..pos.nrows())
        .map(|j| Obstacle::new(pos.row(j).iter().cloned().collect(), classes[j].clone()))
        .collect())
}

fn get<'py, T: FromPyObjectOwned<'py>>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<Option<T>> {
    match d.get_item(key)? {
        None => Ok(None),
        Some(v) if v.is_none() => Ok(None),
        Some(v) => v.extract::<T>().map(Some).map_err(|e| {
            let e: PyErr = e.into();
            if e.is_instance_of::<pyo3::exceptions::PyOverflowError>(v.py()) {
                // an int out of range (e.g. >= 2**64) is a bad value, not a bad type
                PyValueError::new_err(format!("invalid `{key}`: {e}"))
            } else {
                PyTypeError::new_err(format!("`{key}`: {e}"))
            }
        }),
    }
}

/// Core MPC settings from the dict built by `lfd.MPC`.
pub fn mpc_from(d: &Bound<'_, PyDict>) -> PyResult<MpcParams> {
    let mut p = MpcParams::default();
    if let Some(h) = get::<usize>(d, "horizon")? {
        p = to_py(p.with_horizon(h))?;
    }
    if let Some(lag) = get::<f64>(d, "lag")? {
        p = to_py(p.with_lag(lag))?;
    }
    let a = get::<PyReadonlyArray2<'_, f64>>(d, "A")?;
    let b = get::<PyReadonlyArray2<'_, f64>>(d, "B")?;
    match (a, b) {
        (Some(a), Some(b)) => p = to_py(p.with_linear(&matrix(&a), &matrix(&b)))?,
        (None, None) => {}
        (Some(_), None) => return Err(PyValueError::new_err("`B` is required when `A` is given")),
        (None, Some(_)) => return Err(PyValueError::new_err("`A` is required when `B` is given")),
    }
    p = to_py(p.with_u_max(get::<f64>(d, "u_max")?))?;
    let lo = get::<Vec<f64>>(d, "d_min")?;
    let hi = get::<Vec<f64>>(d, "d_max")?;
    match (lo, hi) {
        (Some(lo), Some(hi)) => p = to_py(p.with_d_bounds(Some((lo, hi))))?,
        (None, None) => {}
        _ => {
            return Err(PyValueError::new_err(
                "`d_bounds` needs both d_min and d_max",
            ))
        }
    }
    if let Some(m) = get::<usize>(d, "max_iter")? {
        p = to_py(p.with_max_iter(m))?;
    }
    if let Some(t) = get::<f64>(d, "tol")? {
        p = to_py(p.with_tol(t))?;
    }
    if let Some(s) = get::<String>(d, "solver")? {
        p = p.with_solver(match s.as_str() {
            "newton" => StepSolver::ProjectedNewton,
            "lbfgs" => StepSolver::Lbfgs,
            other => {
                return Err(PyValueError::new_err(format!(
                    "invalid `solver`: expected \"newton\" or \"lbfgs\", got {other:?}"
                )))
            }
        });
    }
    Ok(p)
}

pub fn plan_to_dict<'py>(py: Python<'py>, plan: &Plan) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("path", to_array2(py, &plan.path))?;
    d.set_item("offsets", to_array2(py, &plan.offsets))?;
    d.set_item("commands", to_array2(py, &plan.commands))?;
    let it: Vec<i64> = plan.iterations.iter().map(|&i| i as i64).collect();
    d.set_item("iterations", PyArray1::from_vec(py, it))?;
    d.set_item("converged", PyArray1::from_vec(py, plan.converged.clone()))?;
    Ok(d)
}

/// Validates a reward (raises ValueError naming `Q` or `R_inv[...]`).
#[pyfunction]
fn reward_check(
    q: PyReadonlyArray1<'_, f64>,
    classes: Vec<String>,
    r_inv: PyReadonlyArray2<'_, f64>,
) -> PyResult<()> {
    reward_from(&q, &classes, &r_inv).map(|_| ())
}

/// Reward value or derivative at `x`: `what` is value, gradient, hessian, theta_gradient or
/// mixed.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn reward_eval<'py>(
    py: Python<'py>,
    q: PyReadonlyArray1<'py, f64>,
    classes: Vec<String>,
    r_inv: PyReadonlyArray2<'py, f64>,
    x: PyReadonlyArray1<'py, f64>,
    nominal_point: PyReadonlyArray1<'py, f64>,
    obs_pos: PyReadonlyArray2<'py, f64>,
    obs_cls: Vec<String>,
    what: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let rw = reward_from(&q, &classes, &r_inv)?;
    let obs = obstacles_from(&obs_pos, &obs_cls)?;
    let x: Vec<f64> = x.as_array().iter().cloned().collect();
    let xn: Vec<f64> = nominal_point.as_array().iter().cloned().collect();
    let vec1 = |v: DVector<f64>| PyArray1::from_vec(py, v.as_slice().to_vec()).into_any();
    let mat = |m: DMatrix<f64>| to_array2(py, &m).into_any();
    Ok(match what {
        "value" => to_py(rw.value(&x, &xn, &obs))?
            .into_pyobject(py)?
            .into_any(),
        "gradient" => vec1(to_py(rw.gradient(&x, &xn, &obs))?),
        "hessian" => mat(to_py(rw.hessian(&x, &xn, &obs))?),
        "theta_gradient" => vec1(to_py(rw.theta_gradient(&x, &xn, &obs))?),
        "mixed" => mat(to_py(rw.mixed(&x, &xn, &obs))?),
        other => return Err(PyValueError::new_err(format!("unknown quantity {other:?}"))),
    })
}

/// Validates MPC settings.
#[pyfunction]
fn mpc_check(params: &Bound<'_, PyDict>) -> PyResult<()> {
    mpc_from(params).map(|_| ())
}

/// Normal bases along a path: array (T, p, m).
#[pyfunction]
fn path_normals<'py>(
    py: Python<'py>,
    nominal: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyAny>> {
    let nom = matrix(&nominal);
    let f = to_py(Frame::new(&nom))?;
    let (t_len, p, m) = (f.len(), f.dim(), f.normal_dim());
    let mut data = Vec::with_capacity(t_len * p * m);
    for t in 0..t_len {
        for i in 0..p {
            for k in 0..m {
                data.push(f.normal(t, k)[i]);
            }
        }
    }
    Ok(PyArray1::from_vec(py, data)
        .reshape([t_len, p, m])?
        .into_any())
}

/// One closed-loop plan (GIL released while planning).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn plan<'py>(
    py: Python<'py>,
    nominal: PyReadonlyArray2<'py, f64>,
    obs_pos: PyReadonlyArray2<'py, f64>,
    obs_cls: Vec<String>,
    q: PyReadonlyArray1<'py, f64>,
    classes: Vec<String>,
    r_inv: PyReadonlyArray2<'py, f64>,
    params: &Bound<'py, PyDict>,
) -> PyResult<Bound<'py, PyDict>> {
    let rw = reward_from(&q, &classes, &r_inv)?;
    let obs = obstacles_from(&obs_pos, &obs_cls)?;
    let p = mpc_from(params)?;
    let nom = matrix(&nominal);
    let work = mpc::plan_work(nom.nrows(), obs.len(), &p);
    let result = run_sized(py, work, |cancel| {
        mpc::plan_with_cancel(&nom, &obs, &rw, &p, cancel)
    })?;
    plan_to_dict(py, &result)
}

/// Plans for many environments in parallel (rayon, GIL released).
#[pyfunction]
#[pyo3(signature = (nominals, environments, q, classes, r_inv, params, n_threads=None))]
#[allow(clippy::too_many_arguments)]
fn plan_batch<'py>(
    py: Python<'py>,
    nominals: Vec<PyReadonlyArray2<'py, f64>>,
    environments: Vec<(PyReadonlyArray2<'py, f64>, Vec<String>)>,
    q: PyReadonlyArray1<'py, f64>,
    classes: Vec<String>,
    r_inv: PyReadonlyArray2<'py, f64>,
    params: &Bound<'py, PyDict>,
    n_threads: Option<Int<usize>>,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let n_threads = opt_int(n_threads, "n_threads")?;
    let rw = reward_from(&q, &classes, &r_inv)?;
    let p = mpc_from(params)?;
    let noms: Vec<DMatrix<f64>> = nominals.iter().map(matrix).collect();
    let envs = environments
        .iter()
        .map(|(pos, cls)| obstacles_from(pos, cls))
        .collect::<PyResult<Vec<_>>>()?;
    let result = run_interruptible(py, |cancel| {
        mpc::plan_batch_with_cancel(&noms, &envs, &rw, &p, n_threads, cancel)
    })?;
    result.iter().map(|pl| plan_to_dict(py, pl)).collect()
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(reward_check, m)?)?;
    m.add_function(wrap_pyfunction!(reward_eval, m)?)?;
    m.add_function(wrap_pyfunction!(mpc_check, m)?)?;
    m.add_function(wrap_pyfunction!(path_normals, m)?)?;
    m.add_function(wrap_pyfunction!(plan, m)?)?;
    m.add_function(wrap_pyfunction!(plan_batch, m)?)?;
    Ok(())
}
