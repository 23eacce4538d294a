//! Bindings of lfd-core's `kmeans`, `gmm` and `gmr` (the mimic tier).
//!
//! Argument checking of types and shapes happens in `python/lfd/gmm.py`; here arrays are
//! converted, the GIL is released around the computation and core errors are mapped once.

use lfd_core::gmm::{CovarianceType, GaussianMixture, GmmParams, InitCovariances, InitMethod};
use lfd_core::gmr::{self, Gmr, NominalParams};
use lfd_core::kmeans::{self as core_kmeans, KMeansParams};
use lfd_core::linalg::with_threads;
use nalgebra::{DMatrix, DVector};
use numpy::ndarray::{Array2, Array3};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2,
    PyReadonlyArray3, PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use std::sync::{Arc, Mutex};

use crate::convert::{matrix, opt_int, vector, Int};
use crate::error::{run, run_interruptible, to_py};

/// A `(n, d)` numpy array as an nalgebra matrix; one column (a common GMR query) is a copy.
fn matrix_q(a: &PyReadonlyArray2<'_, f64>) -> DMatrix<f64> {
    let s = a.shape();
    match a.as_slice() {
        Ok(v) if s[1] == 1 => DMatrix::from_column_slice(s[0], 1, v),
        _ => matrix(a),
    }
}

/// A `(K, d, d)` numpy array as `K` nalgebra matrices.
fn matrices(a: &PyReadonlyArray3<'_, f64>) -> Vec<DMatrix<f64>> {
    let v = a.as_array();
    let s = a.shape();
    (0..s[0])
        .map(|k| DMatrix::from_fn(s[1], s[2], |i, j| v[[k, i, j]]))
        .collect()
}

fn array2<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]).into_pyarray(py)
}

fn array3<'py>(py: Python<'py>, ms: &[DMatrix<f64>]) -> Bound<'py, PyArray3<f64>> {
    let (r, c) = ms.first().map_or((0, 0), |m| m.shape());
    Array3::from_shape_fn((ms.len(), r, c), |(k, i, j)| ms[k][(i, j)]).into_pyarray(py)
}

fn flat2<'py>(
    py: Python<'py>,
    v: Vec<f64>,
    r: usize,
    c: usize,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    Array2::from_shape_vec((r, c), v)
        .map(|a| a.into_pyarray(py))
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))
}

fn flat3<'py>(
    py: Python<'py>,
    v: Vec<f64>,
    n: usize,
    r: usize,
    c: usize,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    Array3::from_shape_vec((n, r, c), v)
        .map(|a| a.into_pyarray(py))
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))
}

/// A fitted Gaussian mixture (the core's `GaussianMixture`).
#[pyclass(module = "lfd._core", name = "Mixture", frozen)]
pub struct PyMixture {
    pub inner: GaussianMixture,
    /// The last GMR preparation (the mixture is immutable, so it stays valid).
    gmr_cache: Mutex<Option<Arc<Gmr>>>,
}

impl PyMixture {
    pub fn new(inner: GaussianMixture) -> Self {
        PyMixture {
            inner,
            gmr_cache: Mutex::new(None),
        }
    }

    fn gmr(&self, in_dims: &[usize]) -> lfd_core::Result<Arc<Gmr>> {
        let mut cache = self.gmr_cache.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(g) = cache.as_ref() {
            if g.in_dims() == in_dims {
                return Ok(g.clone());
            }
        }
        let g = Arc::new(Gmr::new(&self.inner, in_dims)?);
        *cache = Some(g.clone());
        Ok(g)
    }
}

#[pymethods]
impl PyMixture {
    #[new]
    #[pyo3(signature = (weights, means, covariances, covariance_type = "full"))]
    fn py_new(
        weights: PyReadonlyArray1<'_, f64>,
        means: PyReadonlyArray2<'_, f64>,
        covariances: PyReadonlyArray3<'_, f64>,
        covariance_type: &str,
    ) -> PyResult<Self> {
        let t = to_py(CovarianceType::parse(covariance_type))?;
        let inner = to_py(GaussianMixture::new(
            vector(&weights),
            matrix(&means),
            matrices(&covariances),
            t,
        ))?;
        Ok(PyMixture::new(inner))
    }

    #[getter]
    fn covariance_type(&self) -> &'static str {
        self.inner.covariance_type().as_str()
    }
    #[getter]
    fn n_components(&self) -> usize {
        self.inner.n_components()
    }
    #[getter]
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.weights().as_slice())
    }
    #[getter]
    fn means<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        array2(py, self.inner.means())
    }
    #[getter]
    fn covariances<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        array3(py, self.inner.covariances())
    }
    #[getter]
    fn precisions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        array3(py, &self.inner.precisions())
    }
    /// scikit-learn's `precisions_cholesky_`: upper triangular `U_k` with `P_k = U_k U_k^T`.
    #[getter]
    fn precisions_cholesky<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let u: Vec<DMatrix<f64>> = (0..self.inner.n_components())
            .map(|c| self.inner.inv_chol(c).transpose())
            .collect();
        array3(py, &u)
    }
    fn n_parameters(&self) -> usize {
        self.inner.n_parameters()
    }

    #[pyo3(signature = (x, n_threads = None))]
    fn score_samples<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f64>,
        n_threads: Option<Int<usize>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = matrix(&x);
        let n_threads = opt_int(n_threads, "n_threads")?;
        let r = run(py, || {
            with_threads(n_threads, || self.inner.score_samples(&x))?
        });
        let v = r?;
        Ok(PyArray1::from_slice(py, v.as_slice()))
    }

    #[pyo3(signature = (x, n_threads = None))]
    fn predict_proba<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f64>,
        n_threads: Option<Int<usize>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let x = matrix(&x);
        let n_threads = opt_int(n_threads, "n_threads")?;
        let r = run(py, || {
            with_threads(n_threads, || self.inner.predict_proba(&x))?
        });
        Ok(array2(py, &r?))
    }

    #[pyo3(signature = (x, n_threads = None))]
    fn weighted_log_prob<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f64>,
        n_threads: Option<Int<usize>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let x = matrix(&x);
        let n_threads = opt_int(n_threads, "n_threads")?;
        let r = run(py, || {
            with_threads(n_threads, || self.inner.weighted_log_prob(&x))?
        });
        Ok(array2(py, &r?))
    }

    /// GMR: `(mean (n, d_out), cov (n, d_out, d_out))` conditioned on `in_dims` at the rows
    /// of `x_in`.
    #[pyo3(signature = (x_in, in_dims, n_threads = None))]
    #[allow(clippy::type_complexity)]
    fn regress<'py>(
        &self,
        py: Python<'py>,
        x_in: PyReadonlyArray2<'py, f64>,
        in_dims: Vec<usize>,
        n_threads: Option<Int<usize>>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray3<f64>>)> {
        let x = matrix_q(&x_in);
        let n_threads = opt_int(n_threads, "n_threads")?;
        let r = run(py, || {
            let g = self.gmr(&in_dims)?;
            with_threads(n_threads, || g.predict(&x))?
        })?;
        let (n, o) = (r.n, r.d_out);
        Ok((flat2(py, r.mean, n, o)?, flat3(py, r.cov, n, o, o)?))
    }

    /// `(X (n, d), labels (n,))`, grouped by component.
    #[allow(clippy::type_complexity)]
    fn sample<'py>(
        &self,
        py: Python<'py>,
        n_samples: Int<usize>,
        seed: Int<u64>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<i64>>)> {
        let (n, seed) = (n_samples.get("n_samples")?, seed.get("seed")?);
        let d = self.inner.dim();
        // GIL released, Ctrl-C answered every SAMPLE_BLOCK samples, buffers reserved up front
        // (MemoryError naming n_samples); the row-major buffer becomes the array without a copy.
        let (x, labels) = run_interruptible(py, |cancel| self.inner.sample_rows(n, seed, cancel))?;
        let labels: Vec<i64> = labels.into_iter().map(|l| l as i64).collect();
        Ok((flat2(py, x, n, d)?, PyArray1::from_vec(py, labels)))
    }

    /// The mixture as JSON (`{covariance_type, weights, means, covariances}`).
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.inner)
            .map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))
    }

    /// A mixture from [`PyMixture::to_json`]'s output (validated).
    #[staticmethod]
    fn from_json(s: &str) -> PyResult<Self> {
        let inner: GaussianMixture = serde_json::from_str(s).map_err(|e| {
            pyo3::exceptions::PyValueError::new_err(format!("invalid mixture JSON: {e}"))
        })?;
        Ok(PyMixture::new(inner))
    }
}

/// Fits a mixture; returns `(Mixture, converged, n_iter, lower_bound, lower_bounds)`.
#[pyfunction]
#[pyo3(signature = (
    x, sample_weight, n_components, covariance_type, tol, reg_covar, max_iter, n_init,
    init_params, weights_init, means_init, covariances_init, precisions_init, seed, n_threads
))]
#[allow(clippy::too_many_arguments)]
fn fit_gmm(
    py: Python<'_>,
    x: PyReadonlyArray2<'_, f64>,
    sample_weight: Option<PyReadonlyArray1<'_, f64>>,
    n_components: Int<usize>,
    covariance_type: &str,
    tol: f64,
    reg_covar: f64,
    max_iter: Int<usize>,
    n_init: Int<usize>,
    init_params: &str,
    weights_init: Option<PyReadonlyArray1<'_, f64>>,
    means_init: Option<PyReadonlyArray2<'_, f64>>,
    covariances_init: Option<PyReadonlyArray3<'_, f64>>,
    precisions_init: Option<PyReadonlyArray3<'_, f64>>,
    seed: Int<u64>,
    n_threads: Option<Int<usize>>,
) -> PyResult<(PyMixture, bool, usize, f64, Vec<f64>)> {
    let n_components = n_components.get("n_components")?;
    let max_iter = max_iter.get("max_iter")?;
    let n_init = n_init.get("n_init")?;
    let seed = seed.get("seed")?;
    let n_threads = opt_int(n_threads, "n_threads")?;
    let cinit = match (covariances_init, precisions_init) {
        (Some(c), None) => Some(InitCovariances::Covariances(matrices(&c))),
        (None, Some(p)) => Some(InitCovariances::Precisions(matrices(&p))),
        (None, None) => None,
        (Some(_), Some(_)) => {
            return Err(pyo3::exceptions::PyValueError::new_err(
                "give at most one of `covariances_init` and `precisions_init`",
            ))
        }
    };
    let params = to_py(
        GmmParams::new(n_components)
            .and_then(|p| Ok(p.with_covariance_type(CovarianceType::parse(covariance_type)?)))
            .and_then(|p| p.with_tol(tol))
            .and_then(|p| p.with_reg_covar(reg_covar))
            .map(|p| p.with_max_iter(max_iter))
            .and_then(|p| p.with_n_init(n_init))
            .and_then(|p| Ok(p.with_init(InitMethod::parse(init_params)?)))
            .and_then(|p| p.with_weights_init(weights_init.as_ref().map(vector)))
            .and_then(|p| p.with_means_init(means_init.as_ref().map(matrix)))
            .and_then(|p| p.with_covariances_init(cinit))
            .map(|p| p.with_seed(seed))
            .and_then(|p| p.with_n_threads(n_threads)),
    )?;
    let x = matrix(&x);
    let w: Option<Vec<f64>> = sample_weight.map(|w| w.as_array().iter().cloned().collect());
    let fit = run_interruptible(py, |cancel| {
        params.fit_with_cancel(&x, w.as_deref(), cancel)
    })?;
    Ok((
        PyMixture::new(fit.mixture),
        fit.converged,
        fit.n_iter,
        fit.lower_bound,
        fit.lower_bounds,
    ))
}

/// Weighted k-means: `(centers (K, d), labels (n,), inertia, n_iter)`.
#[pyfunction]
#[pyo3(signature = (x, n_clusters, sample_weight = None, seed = Int::new(0), max_iter = Int::new(300), tol = 1e-4))]
#[allow(clippy::type_complexity)]
fn kmeans<'py>(
    py: Python<'py>,
    x: PyReadonlyArray2<'py, f64>,
    n_clusters: Int<usize>,
    sample_weight: Option<PyReadonlyArray1<'py, f64>>,
    seed: Int<u64>,
    max_iter: Int<usize>,
    tol: f64,
) -> PyResult<(
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<i64>>,
    f64,
    usize,
)> {
    let (n_clusters, seed) = (n_clusters.get("n_clusters")?, seed.get("seed")?);
    let max_iter = max_iter.get("max_iter")?;
    let p = to_py(
        KMeansParams::new(n_clusters)
            .and_then(|p| p.with_max_iter(max_iter))
            .and_then(|p| p.with_tol(tol))
            .map(|p| p.with_seed(seed)),
    )?;
    let x = matrix(&x);
    let w: Option<Vec<f64>> = sample_weight.map(|w| w.as_array().iter().cloned().collect());
    let km = run_interruptible(py, |cancel| {
        core_kmeans::kmeans_with_cancel(&x, w.as_deref(), &p, cancel)
    })?;
    let labels: Vec<i64> = km.labels.iter().map(|&l| l as i64).collect();
    Ok((
        array2(py, &km.centers),
        PyArray1::from_vec(py, labels),
        km.inertia,
        km.n_iter,
    ))
}

/// The nominal path: `(times (T,), mean (T, p), cov (T, p, p), Mixture, converged, n_iter,
/// lower_bounds, n_excluded)`.
#[pyfunction]
#[pyo3(signature = (demos, obstacles, n_components, exclude_radius, seed, n_samples, n_threads))]
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
fn nominal_path<'py>(
    py: Python<'py>,
    demos: Vec<PyReadonlyArray2<'py, f64>>,
    obstacles: Vec<Vec<PyReadonlyArray1<'py, f64>>>,
    n_components: Int<usize>,
    exclude_radius: f64,
    seed: Int<u64>,
    n_samples: Option<Int<usize>>,
    n_threads: Option<Int<usize>>,
) -> PyResult<(
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray3<f64>>,
    PyMixture,
    bool,
    usize,
    Vec<f64>,
    usize,
)> {
    let (n_components, seed) = (n_components.get("n_components")?, seed.get("seed")?);
    let n_samples = opt_int(n_samples, "n_samples")?;
    let n_threads = opt_int(n_threads, "n_threads")?;
    let d: Vec<DMatrix<f64>> = demos.iter().map(matrix).collect();
    let o: Vec<Vec<DVector<f64>>> = obstacles
        .iter()
        .map(|l| l.iter().map(vector).collect())
        .collect();
    let gmm = to_py(
        GmmParams::new(n_components)
            .map(|p| p.with_seed(seed))
            .and_then(|p| p.with_n_threads(n_threads)),
    )?;
    let params = to_py(
        NominalParams::new(n_components)
            .map(|p| p.with_gmm(gmm))
            .and_then(|p| p.with_exclude_radius(exclude_radius))
            .and_then(|p| p.with_n_samples(n_samples)),
    )?;
    let np = run_interruptible(py, |cancel| {
        gmr::nominal_path_with_cancel(&d, &o, &params, cancel)
    })?;
    Ok((
        PyArray1::from_slice(py, np.times.as_slice()),
        array2(py, &np.mean),
        array3(py, &np.cov),
        PyMixture::new(np.mixture),
        np.converged,
        np.n_iter,
        np.lower_bounds,
        np.n_excluded,
    ))
}

/// The mixture kernels in use: `"avx512"`, `"avx2"` or `"baseline"` (capped by `LFD_SIMD`).
#[pyfunction]
fn simd_kernels() -> &'static str {
    lfd_core::gmm::simd_kernels()
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyMixture>()?;
    m.add_function(wrap_pyfunction!(simd_kernels, m)?)?;
    m.add_function(wrap_pyfunction!(fit_gmm, m)?)?;
    m.add_function(wrap_pyfunction!(kmeans, m)?)?;
    m.add_function(wrap_pyfunction!(nominal_path, m)?)?;
    Ok(())
}
