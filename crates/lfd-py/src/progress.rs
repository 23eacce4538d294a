//! The one adaptor from a Python progress callback to the core's [`Progress`] hook, shared by
//! the IOC and task fits.
//!
//! Its meaning (as `scipy.optimize.minimize`'s `callback`): the callback is called after every
//! iteration on the calling thread, with the GIL taken only for the call; a return value that
//! is true (`True`) stops the fit after that iteration (the core keeps the best point so far
//! and reports the status `"callback"`); `None`, `False` or any false value goes on. A Python
//! exception in the callback, and Ctrl-C between iterations (`KeyboardInterrupt`, seen by
//! `check_signals`), abort the fit; the exception is re-raised once the core has returned
//! ([`Watch::finish`]).

use crate::error::PyLfdError;
use lfd_core::ioc::{Iteration, Progress};
use lfd_core::LfdError;
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use std::sync::{Arc, Mutex};

/// Holds the Python exception that aborted a fit, to raise once the core returns.
pub struct Watch {
    raised: Arc<Mutex<Option<PyErr>>>,
}

/// The core hook for `callback` (or, without one, the Ctrl-C check alone) and its [`Watch`];
/// `args` builds the callback's arguments from one iteration.
pub fn adapt<A>(callback: Option<Py<PyAny>>, args: A) -> (Progress, Watch)
where
    A: for<'py> Fn(Python<'py>, &Iteration) -> PyResult<Bound<'py, PyTuple>> + Send + 'static,
{
    let raised: Arc<Mutex<Option<PyErr>>> = Arc::new(Mutex::new(None));
    let slot = Arc::clone(&raised);
    let progress: Progress = Box::new(move |it: &Iteration| {
        Python::attach(|py| {
            let verdict = py.check_signals().and_then(|()| match &callback {
                None => Ok(false),
                Some(f) => f.call1(py, args(py, it)?)?.bind(py).is_truthy(),
            });
            verdict.map_err(|e| {
                if let Ok(mut s) = slot.lock() {
                    *s = Some(e);
                }
                LfdError::Interrupted
            })
        })
    });
    (progress, Watch { raised })
}

impl Watch {
    /// The core's result, or the exception that aborted it.
    pub fn finish<T>(self, result: lfd_core::Result<T>) -> PyResult<T> {
        if let Some(e) = self.raised.lock().ok().and_then(|mut s| s.take()) {
            return Err(e);
        }
        result.map_err(|e| PyLfdError(e).into())
    }
}
