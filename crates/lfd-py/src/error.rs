//! The single mapping from [`LfdError`] to Python exceptions.

use lfd_core::LfdError;
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyKeyboardInterrupt, PyValueError};
use pyo3::prelude::*;

create_exception!(
    _core,
    LfdError_,
    PyException,
    "Base class of lfd's numerical errors."
);
create_exception!(
    _core,
    LinAlgError,
    LfdError_,
    "A factorisation failed: a covariance is not positive definite or a system is singular."
);
create_exception!(
    _core,
    ConvergenceError,
    LfdError_,
    "An iterative method did not converge or produced non-finite values."
);

/// Newtype so that `?` converts core errors into Python exceptions.
pub struct PyLfdError(pub LfdError);

impl From<LfdError> for PyLfdError {
    fn from(e: LfdError) -> Self {
        PyLfdError(e)
    }
}

impl From<PyLfdError> for PyErr {
    fn from(e: PyLfdError) -> PyErr {
        let msg = e.0.to_string();
        match e.0 {
            LfdError::InvalidParameter { .. }
            | LfdError::Shape { .. }
            | LfdError::NonFinite { .. }
            | LfdError::Format(_) => PyValueError::new_err(msg),
            LfdError::LinAlg { .. } => LinAlgError::new_err(msg),
            LfdError::Convergence { .. } => ConvergenceError::new_err(msg),
            LfdError::Interrupted => PyKeyboardInterrupt::new_err(msg),
        }
    }
}

/// Converts a core result into a Python result.
#[allow(dead_code)]
pub fn to_py<T>(r: lfd_core::Result<T>) -> PyResult<T> {
    r.map_err(|e| PyErr::from(PyLfdError(e)))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("LfdError", py.get_type::<LfdError_>())?;
    m.add("LinAlgError", py.get_type::<LinAlgError>())?;
    m.add("ConvergenceError", py.get_type::<ConvergenceError>())?;
    Ok(())
}
