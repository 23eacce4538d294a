//! Bindings of lfd-core's mimic tier (`kmeans`, `gmm`, `gmr`, `nominal`, `select`).
//!
//! One pyclass per core type, each wrapping it (`PyGmmParams { inner: GmmParams }`,
//! `PyGaussianMixture { inner: GaussianMixture }`, ...). Settings are built and validated once,
//! by the core's `with_*` setters; here arrays are converted, the GIL is released around the
//! computation and core errors are mapped once. Python's `lfd/_check.py` checks the argument
//! *types* (TypeError) before the call.

use lfd_core::gmm::{
    CovarianceType, GaussianMixture, GmmFit, GmmParams, InitCovariances, InitMethod,
};
use lfd_core::gmr::{Conditional, Gmr};
use lfd_core::kmeans::{self as core_kmeans, KMeans, KMeansParams};
use lfd_core::nominal::{self, NominalParams, NominalPath};
use lfd_core::numeric::with_threads;
use lfd_core::select::{self, Selection};
use nalgebra::{DMatrix, DVector};
use numpy::ndarray::{Array2, Array3};
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2,
    PyReadonlyArray3, PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use std::sync::{Arc, Mutex};

use crate::convert::{matrix, matrix_from_rows, opt_int, vector, Int};
use crate::error::{guard, run, run_interruptible, run_sized};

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
pub struct PyGaussianMixture {
    pub inner: GaussianMixture,
    /// The last GMR preparation (the mixture is immutable, so it stays valid).
    gmr_cache: Mutex<Option<Arc<Gmr>>>,
}

impl PyGaussianMixture {
    pub fn new(inner: GaussianMixture) -> Self {
        PyGaussianMixture {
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

    /// `f(mixture, x)` on the rows of `x` with `n_threads` threads (None: all), the GIL released.
    fn on_rows<T: Send>(
        &self,
        py: Python<'_>,
        x: &PyReadonlyArray2<'_, f64>,
        n_threads: Option<Int<usize>>,
        f: impl FnOnce(&GaussianMixture, &DMatrix<f64>) -> lfd_core::Result<T> + Send,
    ) -> PyResult<T> {
        let x = matrix(x);
        let n_threads = opt_int(n_threads, "n_threads")?;
        run(py, || with_threads(n_threads, || f(&self.inner, &x))?)
    }
}

#[pymethods]
impl PyGaussianMixture {
    #[new]
    #[pyo3(signature = (weights, means, covariances, covariance_type = "full"))]
    fn py_new(
        weights: PyReadonlyArray1<'_, f64>,
        means: PyReadonlyArray2<'_, f64>,
        covariances: PyReadonlyArray3<'_, f64>,
        covariance_type: &str,
    ) -> PyResult<Self> {
        let t = guard(|| CovarianceType::parse(covariance_type))?;
        let inner = guard(|| {
            GaussianMixture::new(vector(&weights), matrix(&means), matrices(&covariances), t)
        })?;
        Ok(PyGaussianMixture::new(inner))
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
    fn precisions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let p = guard(|| Ok(self.inner.precisions()))?;
        Ok(array3(py, &p))
    }
    /// scikit-learn's `precisions_cholesky_`: upper triangular `U_k` with `P_k = U_k U_k^T`.
    #[getter]
    fn precisions_cholesky<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let u: Vec<DMatrix<f64>> = guard(|| {
            Ok((0..self.inner.n_components())
                .map(|c| self.inner.inv_chol(c).transpose())
                .collect())
        })?;
        Ok(array3(py, &u))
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
        let v = self.on_rows(py, &x, n_threads, |m, x| m.score_samples(x))?;
        Ok(PyArray1::from_slice(py, v.as_slice()))
    }

    #[pyo3(signature = (x, n_threads = None))]
    fn predict_proba<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f64>,
        n_threads: Option<Int<usize>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let r = self.on_rows(py, &x, n_threads, |m, x| m.predict_proba(x))?;
        Ok(array2(py, &r))
    }

    #[pyo3(signature = (x, n_threads = None))]
    fn weighted_log_prob<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f64>,
        n_threads: Option<Int<usize>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let r = self.on_rows(py, &x, n_threads, |m, x| m.weighted_log_prob(x))?;
        Ok(array2(py, &r))
    }

    /// GMR conditioned on `in_dims` at the rows of `x_in`: a [`PyConditional`].
    #[pyo3(signature = (x_in, in_dims, n_threads = None))]
    fn regress(
        &self,
        py: Python<'_>,
        x_in: PyReadonlyArray2<'_, f64>,
        in_dims: Vec<usize>,
        n_threads: Option<Int<usize>>,
    ) -> PyResult<PyConditional> {
        let x = matrix_q(&x_in);
        let n_threads = opt_int(n_threads, "n_threads")?;
        let inner = run(py, || {
            let g = self.gmr(&in_dims)?;
            with_threads(n_threads, || g.predict(&x))?
        })?;
        Ok(PyConditional { inner })
    }

    /// The most probable component of every row of `x`.
    #[pyo3(signature = (x, n_threads = None))]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f64>,
        n_threads: Option<Int<usize>>,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let r = self.on_rows(py, &x, n_threads, |m, x| m.predict(x))?;
        Ok(PyArray1::from_vec(
            py,
            r.into_iter().map(|l| l as i64).collect(),
        ))
    }

    /// Mean log-likelihood `sum_i w_i ln p(x_i) / sum_i w_i`.
    #[pyo3(signature = (x, sample_weight = None, n_threads = None))]
    fn score(
        &self,
        py: Python<'_>,
        x: PyReadonlyArray2<'_, f64>,
        sample_weight: Option<PyReadonlyArray1<'_, f64>>,
        n_threads: Option<Int<usize>>,
    ) -> PyResult<f64> {
        let w: Option<Vec<f64>> = sample_weight.map(|w| w.as_array().iter().cloned().collect());
        self.on_rows(py, &x, n_threads, |m, x| m.score(x, w.as_deref()))
    }

    /// Bayesian information criterion `-2 n L + p ln n` on the rows of `x`.
    #[pyo3(signature = (x, n_threads = None))]
    fn bic(
        &self,
        py: Python<'_>,
        x: PyReadonlyArray2<'_, f64>,
        n_threads: Option<Int<usize>>,
    ) -> PyResult<f64> {
        self.on_rows(py, &x, n_threads, |m, x| m.bic(x))
    }

    /// Akaike information criterion `-2 n L + 2 p` on the rows of `x`.
    #[pyo3(signature = (x, n_threads = None))]
    fn aic(
        &self,
        py: Python<'_>,
        x: PyReadonlyArray2<'_, f64>,
        n_threads: Option<Int<usize>>,
    ) -> PyResult<f64> {
        self.on_rows(py, &x, n_threads, |m, x| m.aic(x))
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
        let work = guard(|| Ok(self.inner.sample_work(n)))?;
        let (x, labels) = run_sized(py, work, |cancel| self.inner.sample_rows(n, seed, cancel))?;
        let labels: Vec<i64> = labels.into_iter().map(|l| l as i64).collect();
        Ok((flat2(py, x, n, d)?, PyArray1::from_vec(py, labels)))
    }

    /// The mixture as JSON (`{covariance_type, weights, means, covariances}`).
    fn to_json(&self) -> PyResult<String> {
        guard(|| Ok(serde_json::to_string(&self.inner)))?
            .map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))
    }

    /// A mixture from [`PyGaussianMixture::to_json`]'s output (validated).
    #[staticmethod]
    fn from_json(s: &str) -> PyResult<Self> {
        let parsed = guard(|| Ok(serde_json::from_str::<GaussianMixture>(s)))?;
        let inner: GaussianMixture = parsed.map_err(|e| {
            pyo3::exceptions::PyValueError::new_err(format!("invalid mixture JSON: {e}"))
        })?;
        Ok(PyGaussianMixture::new(inner))
    }
}

/// GMR's conditional mean and covariance of a batch of queries (the core's `Conditional`).
#[pyclass(module = "lfd._core", name = "Conditional", frozen)]
pub struct PyConditional {
    inner: Conditional,
}

#[pymethods]
impl PyConditional {
    /// Means, `(n, d_out)`.
    #[getter]
    fn mean<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        flat2(py, self.inner.mean.clone(), self.inner.n, self.inner.d_out)
    }
    /// Covariances, `(n, d_out, d_out)`.
    #[getter]
    fn cov<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let (n, o) = (self.inner.n, self.inner.d_out);
        flat3(py, self.inner.cov.clone(), n, o, o)
    }
}

/// Validated settings of a mixture fit (the core's `GmmParams`), built once.
#[pyclass(module = "lfd._core", name = "GmmParams", frozen)]
pub struct PyGmmParams {
    inner: GmmParams,
}

inner_getters!(PyGmmParams |p, py| {
    n_components -> usize = p.n_components();
    covariance_type -> &'static str = p.covariance_type().as_str();
    tol -> f64 = p.tol();
    reg_covar -> f64 = p.reg_covar();
    max_iter -> usize = p.max_iter();
    n_init -> usize = p.n_init();
    init_params -> &'static str = match p.init() {
        InitMethod::KMeans => "kmeans",
        InitMethod::Random => "random",
    };
    seed -> u64 = p.seed();
    n_threads -> Option<usize> = p.n_threads();
}
    /// Settings from `lfd.GaussianMixture`'s arguments; `None` keeps the core's default
    /// (`GmmParams::default()`, read back by the getters).
    #[new]
    #[pyo3(signature = (
        n_components = None, *, covariance_type = None, tol = None, reg_covar = None,
        max_iter = None, n_init = None, init_params = None, weights_init = None, means_init = None,
        covariances_init = None, precisions_init = None, seed = None, n_threads = None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn py_new(
        n_components: Option<Int<usize>>,
        covariance_type: Option<&str>,
        tol: Option<f64>,
        reg_covar: Option<f64>,
        max_iter: Option<Int<usize>>,
        n_init: Option<Int<usize>>,
        init_params: Option<&str>,
        weights_init: Option<PyReadonlyArray1<'_, f64>>,
        means_init: Option<PyReadonlyArray2<'_, f64>>,
        covariances_init: Option<PyReadonlyArray3<'_, f64>>,
        precisions_init: Option<PyReadonlyArray3<'_, f64>>,
        seed: Option<Int<u64>>,
        n_threads: Option<Int<usize>>,
    ) -> PyResult<Self> {
        let n_components = opt_int(n_components, "n_components")?;
        let max_iter = opt_int(max_iter, "max_iter")?;
        let n_init = opt_int(n_init, "n_init")?;
        let seed = opt_int(seed, "seed")?;
        let n_threads = opt_int(n_threads, "n_threads")?;
        let cinit = match (covariances_init, precisions_init) {
            (Some(c), None) => Some(InitCovariances::Covariances(matrices(&c))),
            (None, Some(p)) => Some(InitCovariances::Precisions(matrices(&p))),
            (None, None) => None,
            (Some(_), Some(_)) => {
                return Err(pyo3::exceptions::PyValueError::new_err(
                    "give at most one of `precisions_init` and `covariances_init`",
                ))
            }
        };
        let inner = guard(|| {
            let mut p = GmmParams::default();
            if let Some(k) = n_components {
                p = p.with_n_components(k)?;
            }
            if let Some(t) = covariance_type {
                p = p.with_covariance_type(CovarianceType::parse(t)?);
            }
            if let Some(v) = tol {
                p = p.with_tol(v)?;
            }
            if let Some(v) = reg_covar {
                p = p.with_reg_covar(v)?;
            }
            if let Some(v) = max_iter {
                p = p.with_max_iter(v);
            }
            if let Some(v) = n_init {
                p = p.with_n_init(v)?;
            }
            if let Some(v) = init_params {
                p = p.with_init(InitMethod::parse(v)?);
            }
            if let Some(v) = seed {
                p = p.with_seed(v);
            }
            p.with_weights_init(weights_init.as_ref().map(vector))?
                .with_means_init(means_init.as_ref().map(matrix))?
                .with_covariances_init(cinit)?
                .with_n_threads(n_threads)
        })?;
        Ok(PyGmmParams { inner })
    }

    /// Fits a mixture to the rows of `x` (GIL released, Ctrl-C answered between iterations).
    #[pyo3(signature = (x, sample_weight = None))]
    fn fit(
        &self,
        py: Python<'_>,
        x: PyReadonlyArray2<'_, f64>,
        sample_weight: Option<PyReadonlyArray1<'_, f64>>,
    ) -> PyResult<PyGmmFit> {
        let x = matrix(&x);
        let w: Option<Vec<f64>> = sample_weight.map(|w| w.as_array().iter().cloned().collect());
        let work = guard(|| Ok(self.inner.fit_work(x.nrows(), x.ncols())))?;
        let inner = run_sized(py, work, |cancel| {
            self.inner.fit(&x, w.as_deref(), cancel)
        })?;
        Ok(PyGmmFit { inner })
    }
);

/// A fit's mixture and EM diagnostics (the core's `GmmFit`).
#[pyclass(module = "lfd._core", name = "GmmFit", frozen)]
pub struct PyGmmFit {
    inner: GmmFit,
}

inner_getters!(PyGmmFit |v, py| {
    mixture -> PyGaussianMixture = PyGaussianMixture::new(v.mixture.clone());
    converged -> bool = v.converged;
    n_iter -> usize = v.n_iter;
    lower_bound -> f64 = v.lower_bound;
    lower_bounds -> Bound<'py, PyArray1<f64>> = PyArray1::from_slice(py, &v.lower_bounds);
});

/// The result of k-means (the core's `KMeans`).
#[pyclass(module = "lfd._core", name = "KMeans", frozen)]
pub struct PyKMeans {
    inner: KMeans,
}

inner_getters!(PyKMeans |v, py| {
    centers -> Bound<'py, PyArray2<f64>> = array2(py, &v.centers);
    labels -> Bound<'py, PyArray1<i64>> =
        PyArray1::from_vec(py, v.labels.iter().map(|&l| l as i64).collect());
    inertia -> f64 = v.inertia;
    n_iter -> usize = v.n_iter;
    converged -> bool = v.converged;
});

/// Weighted k-means (k-means++ seeding, Lloyd iterations): a [`PyKMeans`].
#[pyfunction]
#[pyo3(signature = (x, n_clusters, sample_weight = None, seed = Int::new(0), max_iter = Int::new(300), tol = 1e-4))]
fn kmeans(
    py: Python<'_>,
    x: PyReadonlyArray2<'_, f64>,
    n_clusters: Int<usize>,
    sample_weight: Option<PyReadonlyArray1<'_, f64>>,
    seed: Int<u64>,
    max_iter: Int<usize>,
    tol: f64,
) -> PyResult<PyKMeans> {
    let (n_clusters, seed) = (n_clusters.get("n_clusters")?, seed.get("seed")?);
    let max_iter = max_iter.get("max_iter")?;
    let p = guard(|| {
        KMeansParams::new(n_clusters)
            .and_then(|p| p.with_max_iter(max_iter))
            .and_then(|p| p.with_tol(tol))
            .map(|p| p.with_seed(seed))
    })?;
    let x = matrix(&x);
    let w: Option<Vec<f64>> = sample_weight.map(|w| w.as_array().iter().cloned().collect());
    let inner = run_interruptible(py, |cancel| {
        core_kmeans::kmeans(&x, w.as_deref(), &p, cancel)
    })?;
    Ok(PyKMeans { inner })
}

/// Validated settings of the nominal path (the core's `NominalParams`), built once.
#[pyclass(module = "lfd._core", name = "NominalParams", frozen)]
pub struct PyNominalParams {
    inner: NominalParams,
}

inner_getters!(PyNominalParams |p, py| {
    n_components -> usize = p.gmm().n_components();
    exclude_radius -> f64 = p.exclude_radius();
    soft_exclusion -> bool = p.soft_exclusion();
    n_samples -> Option<usize> = p.n_samples();
    seed -> u64 = p.gmm().seed();
    n_threads -> Option<usize> = p.gmm().n_threads();
}
    #[new]
    #[pyo3(signature = (
        n_components = None, *, exclude_radius = None, soft_exclusion = None, n_samples = None,
        seed = None, n_threads = None
    ))]
    fn py_new(
        n_components: Option<Int<usize>>,
        exclude_radius: Option<f64>,
        soft_exclusion: Option<bool>,
        n_samples: Option<Int<usize>>,
        seed: Option<Int<u64>>,
        n_threads: Option<Int<usize>>,
    ) -> PyResult<Self> {
        let n_components = opt_int(n_components, "n_components")?;
        let seed = opt_int(seed, "seed")?;
        let n_samples = opt_int(n_samples, "n_samples")?;
        let n_threads = opt_int(n_threads, "n_threads")?;
        // `None` keeps the core's default (`GmmParams::default()`, `NominalParams::new`)
        let inner = guard(|| {
            let mut gmm = GmmParams::default();
            if let Some(k) = n_components {
                gmm = gmm.with_n_components(k)?;
            }
            if let Some(s) = seed {
                gmm = gmm.with_seed(s);
            }
            let gmm = gmm.with_n_threads(n_threads)?;
            let mut p = NominalParams::new(gmm.n_components())?.with_gmm(gmm);
            if let Some(r) = exclude_radius {
                p = p.with_exclude_radius(r)?;
            }
            if let Some(soft) = soft_exclusion {
                p = p.with_soft_exclusion(soft);
            }
            p.with_n_samples(n_samples)
        })?;
        Ok(PyNominalParams { inner })
    }
);

/// The mimic tier's result (the core's `NominalPath`).
#[pyclass(module = "lfd._core", name = "NominalPath", frozen)]
pub struct PyNominalPath {
    inner: NominalPath,
}

inner_getters!(PyNominalPath |v, py| {
    times -> Bound<'py, PyArray1<f64>> = PyArray1::from_slice(py, v.times.as_slice());
    mean -> Bound<'py, PyArray2<f64>> = array2(py, &v.mean);
    cov -> Bound<'py, PyArray3<f64>> = array3(py, &v.cov);
    mixture -> PyGaussianMixture = PyGaussianMixture::new(v.mixture.clone());
    converged -> bool = v.converged;
    n_iter -> usize = v.n_iter;
    lower_bounds -> Bound<'py, PyArray1<f64>> = PyArray1::from_slice(py, &v.lower_bounds);
    n_excluded -> usize = v.n_excluded;
    n_points -> usize = v.n_points;
});

fn demos_from(
    demos: &[PyReadonlyArray2<'_, f64>],
    obstacles: &[Vec<PyReadonlyArray1<'_, f64>>],
) -> (Vec<DMatrix<f64>>, Vec<Vec<DVector<f64>>>) {
    let d = demos.iter().map(matrix).collect();
    let o = obstacles
        .iter()
        .map(|l| l.iter().map(vector).collect())
        .collect();
    (d, o)
}

/// The nominal path of `demos` (`(T_d, p)` arrays) with one obstacle list per demo (or none).
#[pyfunction]
fn nominal_path(
    py: Python<'_>,
    demos: Vec<PyReadonlyArray2<'_, f64>>,
    obstacles: Vec<Vec<PyReadonlyArray1<'_, f64>>>,
    params: &PyNominalParams,
) -> PyResult<PyNominalPath> {
    // Contiguous demos (lfd.nominal_path passes them so) are copied inside the call, with the
    // GIL released and Ctrl-C polled: 20 demos of 200 000 rows take ~0.1 s to copy.
    let shapes: Vec<(usize, usize)> = demos.iter().map(|a| (a.shape()[0], a.shape()[1])).collect();
    let views: Vec<Option<&[f64]>> = demos
        .iter()
        .map(|a| a.as_slice().ok().filter(|_| a.is_c_contiguous()))
        .collect();
    let strided: Vec<Option<DMatrix<f64>>> = demos
        .iter()
        .zip(&views)
        .map(|(a, v)| v.is_none().then(|| matrix(a)))
        .collect();
    let o: Vec<Vec<DVector<f64>>> = obstacles
        .iter()
        .map(|l| l.iter().map(vector).collect())
        .collect();
    let lengths: Vec<usize> = shapes.iter().map(|s| s.0).collect();
    let work = guard(|| {
        Ok(params
            .inner
            .work(&lengths, shapes.first().map_or(0, |s| s.1)))
    })?;
    let inner = run_sized(py, work, |cancel| {
        let mut d = Vec::with_capacity(shapes.len());
        for ((v, &(r, c)), m) in views.iter().zip(&shapes).zip(strided) {
            d.push(match (m, v) {
                (Some(m), _) => m,
                (None, Some(s)) => matrix_from_rows(s, r, c, cancel)?,
                (None, None) => unreachable!("a demo is either contiguous or copied"),
            });
        }
        nominal::nominal_path(&d, &o, &params.inner, cancel)
    })?;
    Ok(PyNominalPath { inner })
}

/// `points` (`(T_d, p)`) linearly interpolated at `t` equally spaced normalised times (the
/// core's `mimic::nominal::resample`, as the task model resamples demos).
#[pyfunction]
fn resample<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'_, f64>,
    t: usize,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let x = matrix(&points);
    let out = run_interruptible(py, |cancel| nominal::resample(&x, t, cancel))?;
    Ok(crate::convert::to_array2(py, &out))
}

/// The number of components chosen by BIC (the core's `Selection`).
#[pyclass(module = "lfd._core", name = "Selection", frozen)]
pub struct PySelection {
    inner: Selection,
}

inner_getters!(PySelection |v, py| {
    /// The chosen number of components.
    n_components -> usize = v.n_components;
    /// The candidates tried (skipped ones left out).
    candidates -> Bound<'py, PyArray1<i64>> = PyArray1::from_vec(
        py,
        v.candidates.iter().map(|&k| k as i64).collect(),
    );
    /// `BIC(K)` of every tried candidate.
    bic -> Bound<'py, PyArray1<f64>> = PyArray1::from_slice(py, &v.bic);
});

/// The nominal path's number of components chosen by BIC among `candidates` (`params`'s own
/// number of components is replaced by each).
#[pyfunction]
fn select_n_components(
    py: Python<'_>,
    demos: Vec<PyReadonlyArray2<'_, f64>>,
    obstacles: Vec<Vec<PyReadonlyArray1<'_, f64>>>,
    params: &PyNominalParams,
    candidates: Vec<usize>,
) -> PyResult<PySelection> {
    let (d, o) = demos_from(&demos, &obstacles);
    let inner = run_interruptible(py, |cancel| {
        select::select_n_components(&d, &o, &params.inner, &candidates, cancel)
    })?;
    Ok(PySelection { inner })
}

/// The mixture kernels in use: `"avx512"`, `"avx2"` or `"baseline"` (capped by `LFD_SIMD`).
#[pyfunction]
fn simd_kernels() -> &'static str {
    lfd_core::numeric::simd_kernels()
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyGaussianMixture>()?;
    m.add_function(wrap_pyfunction!(simd_kernels, m)?)?;
    m.add_class::<PyConditional>()?;
    m.add_class::<PyGmmParams>()?;
    m.add_class::<PyGmmFit>()?;
    m.add_class::<PyKMeans>()?;
    m.add_class::<PyNominalParams>()?;
    m.add_class::<PyNominalPath>()?;
    m.add_class::<PySelection>()?;
    m.add_function(wrap_pyfunction!(kmeans, m)?)?;
    m.add_function(wrap_pyfunction!(nominal_path, m)?)?;
    m.add_function(wrap_pyfunction!(resample, m)?)?;
    m.add_function(wrap_pyfunction!(select_n_components, m)?)?;
    Ok(())
}
