//! Bindings of lfd-core's `ioc`.
//!
//! Demos arrive as `(points (T, p), obstacle positions (n, p), obstacle classes)`, the nominal
//! as a list of one array or one per demo, the MPC settings as the dict of `lfd.MPC` and the IOC
//! settings as a dict built by `lfd.IOC`.

use crate::convert::{matrix, to_array2};
use crate::error::{run, run_raw, to_py, PyLfdError};
use crate::mpc::{mpc_from, obstacles_from};
use lfd_core::ioc::{
    self, Demo, GradientMode, IocParams, IocReport, Iteration, Progress, Termination,
};
use lfd_core::LfdError;
use nalgebra::DMatrix;
use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{PyKeyboardInterrupt, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::sync::{Arc, Mutex};

type PyDemo<'py> = (
    PyReadonlyArray2<'py, f64>,
    PyReadonlyArray2<'py, f64>,
    Vec<String>,
);

fn demos_from(demos: &[PyDemo<'_>]) -> PyResult<Vec<Demo>> {
    demos
        .iter()
        .map(|(pts, pos, cls)| Ok(Demo::new(matrix(pts), obstacles_from(pos, cls)?)))
        .collect()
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

/// Core IOC settings from the `lfd.IOC` dict.
fn params_from(
    classes: Vec<String>,
    mpc: &Bound<'_, PyDict>,
    s: &Bound<'_, PyDict>,
) -> PyResult<IocParams> {
    let mut p = to_py(IocParams::new(classes))?.with_mpc(mpc_from(mpc)?);
    if let Some(n) = get::<usize>(s, "n_starts")? {
        p = to_py(p.with_n_starts(n))?;
    }
    if let Some(seed) = get::<u64>(s, "seed")? {
        p = p.with_seed(seed);
    }
    if let Some(n) = get::<usize>(s, "max_iter")? {
        p = to_py(p.with_max_iter(n))?;
    }
    if let Some(g) = get::<String>(s, "gradient")? {
        p = p.with_gradient(match g.as_str() {
            "exact" => GradientMode::Exact,
            "fd" => GradientMode::FiniteDifference,
            other => {
                return Err(PyValueError::new_err(format!(
                    "invalid `gradient`: expected \"exact\" or \"fd\", got {other:?}"
                )))
            }
        });
    }
    p = to_py(p.with_init(get::<Vec<f64>>(s, "init")?))?;
    if let Some(v) = get::<f64>(s, "fd_step")? {
        p = to_py(p.with_fd_step(v))?;
    }
    if let Some(v) = get::<f64>(s, "first_step")? {
        p = to_py(p.with_first_step(v))?;
    }
    if let Some(v) = get::<f64>(s, "start_spread")? {
        p = to_py(p.with_start_spread(v))?;
    }
    if let Some(v) = get::<f64>(s, "gtol")? {
        p = to_py(p.with_gtol(v))?;
    }
    if let Some(v) = get::<f64>(s, "identifiability_threshold")? {
        p = to_py(p.with_identifiability_threshold(v))?;
    }
    if let Some(v) = get::<f64>(s, "prior_weight")? {
        p = to_py(p.with_prior_weight(v))?;
    }
    p = to_py(p.with_n_threads(get::<usize>(s, "n_threads")?))?;
    Ok(p)
}

fn iteration_dict<'py>(py: Python<'py>, it: &Iteration) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("start", it.start)?;
    d.set_item("iteration", it.iteration)?;
    d.set_item("loss", it.loss)?;
    d.set_item("grad_norm", it.grad_norm)?;
    d.set_item("n_forward", it.n_forward)?;
    d.set_item("elapsed", it.elapsed)?;
    d.set_item("theta", PyArray1::from_slice(py, &it.theta))?;
    Ok(d)
}

/// The status's name, as in the task model's JSON report.
fn status_name(t: Termination) -> &'static str {
    match t {
        Termination::Converged => "converged",
        Termination::MaxIterations => "max_iterations",
        Termination::Callback => "callback",
        Termination::ZeroGradient => "zero_gradient",
        Termination::LineSearchFailed => "line_search_failed",
        Termination::TrialPointFailed => "trial_point_failed",
    }
}

fn report_dict<'py>(py: Python<'py>, r: &IocReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("components", r.components.clone())?;
    let its = PyList::empty(py);
    for it in &r.iterations {
        its.append(iteration_dict(py, it)?)?;
    }
    d.set_item("iterations", its)?;
    let starts = PyList::empty(py);
    for s in &r.starts {
        let sd = PyDict::new(py);
        sd.set_item("init", PyArray1::from_slice(py, &s.init))?;
        sd.set_item("theta", PyArray1::from_slice(py, &s.theta))?;
        sd.set_item("loss", s.loss)?;
        sd.set_item("iterations", s.iterations)?;
        sd.set_item("n_forward", s.n_forward)?;
        sd.set_item("termination", s.termination.clone())?;
        sd.set_item("status", status_name(s.status))?;
        sd.set_item("restarts", s.restarts)?;
        sd.set_item("wall_time", s.wall_time)?;
        starts.append(sd)?;
    }
    d.set_item("starts", starts)?;
    d.set_item("best_start", r.best_start)?;
    d.set_item("theta", PyArray1::from_slice(py, &r.theta))?;
    d.set_item("loss", r.loss)?;
    d.set_item("grad_norm", r.grad_norm)?;
    d.set_item("n_forward", r.n_forward)?;
    d.set_item("termination", r.termination.clone())?;
    d.set_item("status", status_name(r.status))?;
    d.set_item("prior_weight", r.prior_weight)?;
    d.set_item("prior_lambda", r.prior_lambda)?;
    d.set_item("prior_center", PyArray1::from_slice(py, &r.prior_center))?;
    d.set_item("prior_loss", r.prior_loss)?;
    d.set_item("prior_share", PyArray1::from_slice(py, &r.prior_share))?;
    d.set_item(
        "prior_dominated",
        PyArray1::from_slice(py, &r.prior_dominated),
    )?;
    d.set_item("wall_time", r.wall_time)?;
    d.set_item("rms_residual", r.rms_residual)?;
    d.set_item(
        "gn_eigenvalues",
        PyArray1::from_slice(py, &r.gn_eigenvalues),
    )?;
    d.set_item("gn_eigenvectors", to_array2(py, &r.gn_eigenvectors))?;
    d.set_item("sensitivity", PyArray1::from_slice(py, &r.sensitivity))?;
    d.set_item(
        "relative_sensitivity",
        PyArray1::from_slice(py, &r.relative_sensitivity),
    )?;
    d.set_item("std_error", PyArray1::from_slice(py, &r.std_error))?;
    d.set_item(
        "well_determined",
        PyArray1::from_slice(py, &r.well_determined),
    )?;
    Ok(d)
}

/// Fits the reward. Returns `(theta, report)`. The callback (if any) gets one dict per
/// iteration, on this thread with the GIL taken only for it; returning True stops the fit.
/// Ctrl-C is honoured between iterations (KeyboardInterrupt).
#[pyfunction]
#[pyo3(signature = (demos, nominals, classes, mpc, settings, callback=None))]
fn ioc_fit<'py>(
    py: Python<'py>,
    demos: Vec<PyDemo<'py>>,
    nominals: Vec<PyReadonlyArray2<'py, f64>>,
    classes: Vec<String>,
    mpc: &Bound<'py, PyDict>,
    settings: &Bound<'py, PyDict>,
    callback: Option<Bound<'py, PyAny>>,
) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyDict>)> {
    let params = params_from(classes, mpc, settings)?;
    let demos = demos_from(&demos)?;
    let noms: Vec<DMatrix<f64>> = nominals.iter().map(matrix).collect();
    let raised: Arc<Mutex<Option<PyErr>>> = Arc::new(Mutex::new(None));
    let slot = raised.clone();
    let cb: Option<Py<PyAny>> = callback.map(|c| c.unbind());
    let progress: Progress = Box::new(move |it: &Iteration| {
        Python::attach(|py| {
            let fail = |e: PyErr| {
                if let Ok(mut s) = slot.lock() {
                    *s = Some(e);
                }
                Err(LfdError::Interrupted)
            };
            if let Err(e) = py.check_signals() {
                return fail(e);
            }
            let Some(f) = cb.as_ref() else {
                return Ok(false);
            };
            let d = match iteration_dict(py, it) {
                Ok(d) => d,
                Err(e) => return fail(e),
            };
            match f.call1(py, (d,)).and_then(|v| v.bind(py).is_truthy()) {
                Ok(stop) => Ok(stop),
                Err(e) => fail(e),
            }
        })
    });
    let result = run_raw(py, move || ioc::fit(&demos, &noms, &params, Some(progress)))?;
    match result {
        Ok((reward, report)) => Ok((
            PyArray1::from_vec(py, reward.theta()),
            report_dict(py, &report)?,
        )),
        Err(LfdError::Interrupted) => {
            let e = raised.lock().ok().and_then(|mut s| s.take());
            Err(e.unwrap_or_else(|| PyKeyboardInterrupt::new_err("IOC fit interrupted")))
        }
        Err(e) => Err(PyLfdError(e).into()),
    }
}

/// Loss, gradient and `J^T J` at `theta`.
#[pyfunction]
fn ioc_evaluate<'py>(
    py: Python<'py>,
    theta: PyReadonlyArray1<'py, f64>,
    demos: Vec<PyDemo<'py>>,
    nominals: Vec<PyReadonlyArray2<'py, f64>>,
    classes: Vec<String>,
    mpc: &Bound<'py, PyDict>,
    settings: &Bound<'py, PyDict>,
) -> PyResult<(f64, Bound<'py, PyArray1<f64>>, Bound<'py, PyAny>)> {
    let params = params_from(classes, mpc, settings)?;
    let demos = demos_from(&demos)?;
    let noms: Vec<DMatrix<f64>> = nominals.iter().map(matrix).collect();
    let theta: Vec<f64> = theta.as_array().iter().cloned().collect();
    let ev = run(py, || ioc::evaluate(&theta, &demos, &noms, &params))?;
    Ok((
        ev.loss,
        PyArray1::from_vec(py, ev.gradient),
        to_array2(py, &ev.jtj).into_any(),
    ))
}

/// The clearance-based initial log-parameters.
#[pyfunction]
fn ioc_initial_theta<'py>(
    py: Python<'py>,
    demos: Vec<PyDemo<'py>>,
    nominals: Vec<PyReadonlyArray2<'py, f64>>,
    classes: Vec<String>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let demos = demos_from(&demos)?;
    let noms: Vec<DMatrix<f64>> = nominals.iter().map(matrix).collect();
    Ok(PyArray1::from_vec(
        py,
        to_py(ioc::initial_theta(&demos, &noms, &classes))?,
    ))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(ioc_fit, m)?)?;
    m.add_function(wrap_pyfunction!(ioc_evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(ioc_initial_theta, m)?)?;
    Ok(())
}
