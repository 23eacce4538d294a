//! Bindings of lfd-core's `ioc`: the settings as `IocParams` (built and checked once, in the
//! core), the report as `IocReport` with its `IocIteration`s and `IocStart`s, the loss as
//! `IocEvaluation`.
//!
//! Demos arrive as `lfd._core.Demo`s, the nominal as a list of one array or one per demo, the MPC
//! settings inside `IocParams` as an `Mpc`.

use crate::convert::{matrix, to_array2, Int};
use crate::data::{demos_of, PyDemo};
use crate::error::{guard, run, run_raw};
use crate::mpc::{PyMpc, PyReward};
use lfd_core::ioc::{self, Evaluation, GradientMode, IocParams, IocReport, Iteration, StartReport};
use nalgebra::DMatrix;
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::conversion::FromPyObjectOwned;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyString};

fn nominals_from(nominals: &[PyReadonlyArray2<'_, f64>]) -> Vec<DMatrix<f64>> {
    nominals.iter().map(matrix).collect()
}

fn type_name(v: &Bound<'_, PyAny>) -> String {
    v.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// An integer argument: `TypeError` for a non-int (bools included, numpy's too), `ValueError`
/// naming it when out of `T`'s range.
fn int_arg<'py, T: FromPyObjectOwned<'py>>(v: &Bound<'py, PyAny>, name: &str) -> PyResult<T> {
    let not_int = || PyTypeError::new_err(format!("`{name}` must be an int, got {}", type_name(v)));
    let tname = type_name(v);
    if v.is_instance_of::<PyBool>() || tname == "bool" || tname == "bool_" {
        return Err(not_int());
    }
    v.extract::<Int<T>>().map_err(|_| not_int())?.get(name)
}

fn float_arg(v: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    if v.is_instance_of::<PyString>() {
        return Err(PyTypeError::new_err(format!(
            "`{name}` must be a real number, got str"
        )));
    }
    v.extract::<f64>().map_err(|_| {
        PyTypeError::new_err(format!(
            "`{name}` must be a real number, got {}",
            type_name(v)
        ))
    })
}

fn init_arg(v: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    v.extract().map_err(|_| {
        PyValueError::new_err("`init` must be an lfd.Reward or a 1-D array of log-parameters")
    })
}

/// The IOC settings (the core's `IocParams`): every argument checked once, by the core's
/// setters; `None` keeps the core's default.
#[pyclass(module = "lfd._core", name = "IocParams", frozen)]
pub struct PyIocParams {
    pub inner: IocParams,
}

inner_getters!(PyIocParams |p, py| {
    classes -> Vec<String> = p.classes().to_vec();
    n_starts -> usize = p.n_starts();
    seed -> u64 = p.seed();
    max_iter -> usize = p.max_iter();
    gradient -> &'static str = p.gradient().name();
    init -> Option<Bound<'py, PyArray1<f64>>> = p.init().map(|v| PyArray1::from_slice(py, v));
    n_threads -> Option<usize> = p.n_threads();
    first_step -> f64 = p.first_step();
    start_spread -> f64 = p.start_spread();
    fd_step -> f64 = p.fd_step();
    gtol -> f64 = p.gtol();
    identifiability_threshold -> f64 = p.identifiability_threshold();
    prior_weight -> f64 = p.prior_weight();
}
    #[new]
    #[pyo3(signature = (classes, mpc, *, n_starts=None, seed=None, max_iter=None, gradient=None,
        init=None, n_threads=None, first_step=None, start_spread=None, fd_step=None, gtol=None,
        identifiability_threshold=None, prior_weight=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        classes: &Bound<'_, PyAny>,
        mpc: PyRef<'_, PyMpc>,
        n_starts: Option<&Bound<'_, PyAny>>,
        seed: Option<&Bound<'_, PyAny>>,
        max_iter: Option<&Bound<'_, PyAny>>,
        gradient: Option<&Bound<'_, PyAny>>,
        init: Option<&Bound<'_, PyAny>>,
        n_threads: Option<&Bound<'_, PyAny>>,
        first_step: Option<&Bound<'_, PyAny>>,
        start_spread: Option<&Bound<'_, PyAny>>,
        fd_step: Option<&Bound<'_, PyAny>>,
        gtol: Option<&Bound<'_, PyAny>>,
        identifiability_threshold: Option<&Bound<'_, PyAny>>,
        prior_weight: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let bad_classes =
            || PyTypeError::new_err("`classes` must be a sequence of class names (str)");
        if classes.is_instance_of::<PyString>() {
            return Err(bad_classes());
        }
        let classes: Vec<String> = classes.extract().map_err(|_| bad_classes())?;
        let mut p = guard(|| IocParams::new(classes))?.with_mpc(mpc.inner.clone());
        if let Some(v) = n_starts {
            let a = int_arg(v, "n_starts")?;
            p = guard(|| p.with_n_starts(a))?;
        }
        if let Some(v) = seed {
            p = p.with_seed(int_arg(v, "seed")?);
        }
        if let Some(v) = max_iter {
            let a = int_arg(v, "max_iter")?;
            p = guard(|| p.with_max_iter(a))?;
        }
        if let Some(v) = gradient {
            let name: String = v.extract().map_err(|_| {
                PyTypeError::new_err(format!("`gradient` must be a str, got {}", type_name(v)))
            })?;
            p = p.with_gradient(guard(|| GradientMode::parse(&name))?);
        }
        if let Some(v) = init {
            let a = init_arg(v)?;
            p = guard(|| p.with_init(Some(a)))?;
        }
        if let Some(v) = n_threads {
            let a = int_arg(v, "n_threads")?;
            p = guard(|| p.with_n_threads(Some(a)))?;
        }
        if let Some(v) = first_step {
            let a = float_arg(v, "first_step")?;
            p = guard(|| p.with_first_step(a))?;
        }
        if let Some(v) = start_spread {
            let a = float_arg(v, "start_spread")?;
            p = guard(|| p.with_start_spread(a))?;
        }
        if let Some(v) = fd_step {
            let a = float_arg(v, "fd_step")?;
            p = guard(|| p.with_fd_step(a))?;
        }
        if let Some(v) = gtol {
            let a = float_arg(v, "gtol")?;
            p = guard(|| p.with_gtol(a))?;
        }
        if let Some(v) = identifiability_threshold {
            let t = float_arg(v, "identifiability_threshold")?;
            p = guard(|| p.with_identifiability_threshold(t))?;
        }
        if let Some(v) = prior_weight {
            let a = float_arg(v, "prior_weight")?;
            p = guard(|| p.with_prior_weight(a))?;
        }
        Ok(PyIocParams { inner: p })
    }

    /// The same settings with another gradient mode (`"exact"` or `"fd"`).
    fn with_gradient(&self, gradient: &str) -> PyResult<Self> {
        Ok(PyIocParams {
            inner: self
                .inner
                .clone()
                .with_gradient(guard(|| GradientMode::parse(gradient))?),
        })
    }

    /// The same settings starting from the log-parameters `init`.
    fn with_init(&self, init: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(PyIocParams {
            inner: {
                let a = init_arg(init)?;
                guard(|| self.inner.clone().with_init(Some(a)))?
            },
        })
    }
);

/// One L-BFGS iteration (the callback's argument, and `IocReport.iterations`).
#[pyclass(module = "lfd._core", name = "IocIteration", frozen)]
pub struct PyIocIteration {
    inner: Iteration,
}

inner_getters!(PyIocIteration |it, py| {
    start -> usize = it.start;
    iteration -> usize = it.iteration;
    loss -> f64 = it.loss;
    grad_norm -> f64 = it.grad_norm;
    n_forward -> usize = it.n_forward;
    elapsed -> f64 = it.elapsed;
    theta -> Bound<'py, PyArray1<f64>> = PyArray1::from_slice(py, &it.theta);
} fn __repr__(&self) -> String {
    format!(
        "IocIteration(start={}, iteration={}, loss={:.6e}, grad_norm={:.3e}, n_forward={})",
        self.inner.start,
        self.inner.iteration,
        self.inner.loss,
        self.inner.grad_norm,
        self.inner.n_forward
    )
});

/// How one start of the fit went (`IocReport.starts`).
#[pyclass(module = "lfd._core", name = "IocStart", frozen)]
pub struct PyIocStart {
    inner: StartReport,
}

inner_getters!(PyIocStart |st, py| {
    init -> Bound<'py, PyArray1<f64>> = PyArray1::from_slice(py, &st.init);
    theta -> Bound<'py, PyArray1<f64>> = PyArray1::from_slice(py, &st.theta);
    loss -> f64 = st.loss;
    iterations -> usize = st.iterations;
    n_forward -> usize = st.n_forward;
    termination -> String = st.termination.clone();
    status -> &'static str = st.status.name();
    restarts -> usize = st.restarts;
    wall_time -> f64 = st.wall_time;
} fn __repr__(&self) -> String {
    format!(
        "IocStart(loss={:.6e}, iterations={}, status={:?})",
        self.inner.loss,
        self.inner.iterations,
        self.inner.status.name()
    )
});

/// The core's `IocReport` (wrapped by `lfd.IOCReport`).
#[pyclass(module = "lfd._core", name = "IocReport", frozen)]
pub struct PyIocReport {
    pub(crate) inner: IocReport,
}

inner_getters!(PyIocReport |r, py| {
    components -> Vec<String> = r.components.clone();
    iterations -> Vec<PyIocIteration> =
        r.iterations.iter().map(|it| PyIocIteration { inner: it.clone() }).collect();
    loss_history -> Bound<'py, PyArray1<f64>> =
        PyArray1::from_iter(py, r.iterations.iter().map(|it| it.loss));
    starts -> Vec<PyIocStart> = r.starts.iter().map(|s| PyIocStart { inner: s.clone() }).collect();
    best_start -> usize = r.best_start;
    theta -> Bound<'py, PyArray1<f64>> = PyArray1::from_slice(py, &r.theta);
    loss -> f64 = r.loss;
    grad_norm -> f64 = r.grad_norm;
    n_forward -> usize = r.n_forward;
    termination -> String = r.termination.clone();
    status -> &'static str = r.status.name();
    failed -> bool = r.status.is_failure();
    prior_weight -> f64 = r.prior_weight;
    prior_lambda -> f64 = r.prior_lambda;
    prior_center -> Bound<'py, PyArray1<f64>> = PyArray1::from_slice(py, &r.prior_center);
    prior_loss -> f64 = r.prior_loss;
    prior_share -> Bound<'py, PyArray1<f64>> = PyArray1::from_slice(py, &r.prior_share);
    prior_dominated -> Bound<'py, PyArray1<bool>> = PyArray1::from_slice(py, &r.prior_dominated);
    wall_time -> f64 = r.wall_time;
    rms_residual -> f64 = r.rms_residual;
    gn_eigenvalues -> Bound<'py, PyArray1<f64>> = PyArray1::from_slice(py, &r.gn_eigenvalues);
    gn_eigenvectors -> Bound<'py, PyArray2<f64>> = to_array2(py, &r.gn_eigenvectors);
    sensitivity -> Bound<'py, PyArray1<f64>> = PyArray1::from_slice(py, &r.sensitivity);
    relative_sensitivity -> Bound<'py, PyArray1<f64>> =
        PyArray1::from_slice(py, &r.relative_sensitivity);
    std_error -> Bound<'py, PyArray1<f64>> = PyArray1::from_slice(py, &r.std_error);
    well_determined -> Bound<'py, PyArray1<bool>> = PyArray1::from_slice(py, &r.well_determined);
});

/// Loss, gradient and `J^T J` at one theta.
#[pyclass(module = "lfd._core", name = "IocEvaluation", frozen)]
pub struct PyIocEvaluation {
    inner: Evaluation,
}

inner_getters!(PyIocEvaluation |ev, py| {
    loss -> f64 = ev.loss;
    gradient -> Bound<'py, PyArray1<f64>> = PyArray1::from_slice(py, &ev.gradient);
    jtj -> Bound<'py, PyArray2<f64>> = to_array2(py, &ev.jtj);
    n_residuals -> usize = ev.n_residuals;
});

/// Fits the reward; returns the report (its `theta` is the fitted reward's). The callback (if
/// any) gets one `IocIteration` per iteration (see crate::progress: True stops, an exception or
/// Ctrl-C aborts and is raised).
#[pyfunction]
#[pyo3(signature = (demos, nominals, params, callback=None))]
fn ioc_fit<'py>(
    py: Python<'py>,
    demos: Vec<PyRef<'py, PyDemo>>,
    nominals: Vec<PyReadonlyArray2<'py, f64>>,
    params: &PyIocParams,
    callback: Option<Py<PyAny>>,
) -> PyResult<PyIocReport> {
    let demos = demos_of(&demos);
    let noms = nominals_from(&nominals);
    let params = params.inner.clone();
    let (progress, watch) = crate::progress::adapt(callback, |py, it: &Iteration| {
        (PyIocIteration { inner: it.clone() },).into_pyobject(py)
    });
    let result = run_raw(py, move || ioc::fit(&demos, &noms, &params, Some(progress)))?;
    let (_, report) = watch.finish(result)?;
    Ok(PyIocReport { inner: report })
}

/// Loss, gradient and `J^T J` at `theta`.
#[pyfunction]
fn ioc_evaluate<'py>(
    py: Python<'py>,
    theta: PyReadonlyArray1<'py, f64>,
    demos: Vec<PyRef<'py, PyDemo>>,
    nominals: Vec<PyReadonlyArray2<'py, f64>>,
    params: &PyIocParams,
) -> PyResult<PyIocEvaluation> {
    let demos = demos_of(&demos);
    let noms = nominals_from(&nominals);
    let theta: Vec<f64> = theta.as_array().iter().cloned().collect();
    let params = &params.inner;
    let ev = run(py, || ioc::evaluate(&theta, &demos, &noms, params))?;
    Ok(PyIocEvaluation { inner: ev })
}

/// The clearance-based initial log-parameters.
#[pyfunction]
fn ioc_initial_theta<'py>(
    py: Python<'py>,
    demos: Vec<PyRef<'py, PyDemo>>,
    nominals: Vec<PyReadonlyArray2<'py, f64>>,
    classes: Vec<String>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let demos = demos_of(&demos);
    let noms = nominals_from(&nominals);
    Ok(PyArray1::from_vec(
        py,
        guard(|| ioc::initial_theta(&demos, &noms, &classes))?,
    ))
}

/// The log-parameters of `reward` with the classes in the order of `classes` (errors name
/// `name`).
#[pyfunction]
fn reward_to_theta<'py>(
    py: Python<'py>,
    reward: PyRef<'py, PyReward>,
    classes: Vec<String>,
    name: &str,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    Ok(PyArray1::from_vec(
        py,
        guard(|| ioc::reward_theta(&reward.inner, &classes, name))?,
    ))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyIocParams>()?;
    m.add_class::<PyIocIteration>()?;
    m.add_class::<PyIocStart>()?;
    m.add_class::<PyIocReport>()?;
    m.add_class::<PyIocEvaluation>()?;
    m.add_function(wrap_pyfunction!(ioc_fit, m)?)?;
    m.add_function(wrap_pyfunction!(ioc_evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(ioc_initial_theta, m)?)?;
    m.add_function(wrap_pyfunction!(reward_to_theta, m)?)?;
    Ok(())
}
