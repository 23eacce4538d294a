//! The single mapping from [`LfdError`] to Python exceptions, and the one way the bindings call
//! the core: [`run`] (GIL released, panics caught) and [`run_interruptible`] (the same, plus
//! Ctrl-C: the computation runs on a worker thread while this thread polls for signals), and
//! [`guard`] for light calls (constructors, setters, small evaluations; GIL held).
//!
//! A panic in the core is a bug, but it must not reach Python as pyo3's `PanicException` (a
//! `BaseException` that `except Exception` misses): every helper turns it into `lfd.LfdError`
//! with the panic message, and every call of the bindings into the core goes through one.

use lfd_core::error::Cancel;
use lfd_core::LfdError;
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyKeyboardInterrupt, PyMemoryError, PyValueError};
use pyo3::prelude::*;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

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
            LfdError::Memory { .. } => PyMemoryError::new_err(msg),
            LfdError::Interrupted => PyKeyboardInterrupt::new_err(msg),
        }
    }
}

/// Converts a core result into a Python result.
#[allow(dead_code)]
pub fn to_py<T>(r: lfd_core::Result<T>) -> PyResult<T> {
    r.map_err(|e| PyErr::from(PyLfdError(e)))
}

/// `lfd.LfdError` carrying a caught panic's message.
fn panic_error(payload: Box<dyn std::any::Any + Send>) -> PyErr {
    let msg = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into());
    LfdError_::new_err(format!(
        "internal error in lfd's core (please report it): {msg}"
    ))
}

/// Runs a light core call (constructors, setters, small evaluations) on this thread with the
/// GIL held: a panic becomes `lfd.LfdError` (as in [`run`]), a core error its Python exception.
pub fn guard<T>(f: impl FnOnce() -> lfd_core::Result<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => to_py(r),
        Err(p) => Err(panic_error(p)),
    }
}

/// Runs a core call with the GIL released; a panic becomes `lfd.LfdError`, a core error its
/// Python exception.
pub fn run<T: Send>(py: Python<'_>, f: impl FnOnce() -> lfd_core::Result<T> + Send) -> PyResult<T> {
    match py.detach(|| catch_unwind(AssertUnwindSafe(f))) {
        Ok(r) => to_py(r),
        Err(p) => Err(panic_error(p)),
    }
}

/// Runs a core call with the GIL released and panics caught (as `lfd.LfdError`), returning the
/// core's own result for the caller to inspect (the IOC and task fits, whose progress
/// callbacks take the GIL and check for signals themselves).
pub fn run_raw<T: Send>(
    py: Python<'_>,
    f: impl FnOnce() -> lfd_core::Result<T> + Send,
) -> PyResult<lfd_core::Result<T>> {
    py.detach(|| catch_unwind(AssertUnwindSafe(f)))
        .map_err(panic_error)
}

/// How often [`run_interruptible`] looks for Ctrl-C while the core works.
const SIGNAL_POLL: Duration = Duration::from_millis(20);

/// Runs a long core call on a worker thread with the GIL released, while this thread checks
/// for signals every 20 ms (`py.check_signals`, which only sees Ctrl-C on Python's main
/// thread). On a signal the core's [`Cancel`] hook turns true, the core stops at its next poll
/// (between chunks of work) and the signal's exception (KeyboardInterrupt) is raised. A panic
/// becomes `lfd.LfdError`.
pub fn run_interruptible<T: Send>(
    py: Python<'_>,
    f: impl FnOnce(Cancel<'_>) -> lfd_core::Result<T> + Send,
) -> PyResult<T> {
    let stop = AtomicBool::new(false);
    let mut signal: Option<PyErr> = None;
    let out = py.detach(|| {
        std::thread::scope(|scope| {
            let (tx, rx) = mpsc::channel::<()>();
            let stop = &stop;
            let worker = scope.spawn(move || {
                let hook = || stop.load(Ordering::Relaxed);
                let r = catch_unwind(AssertUnwindSafe(|| f(&hook)));
                let _ = tx.send(());
                r
            });
            while let Err(mpsc::RecvTimeoutError::Timeout) = rx.recv_timeout(SIGNAL_POLL) {
                if signal.is_none() {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        signal = Some(e);
                        stop.store(true, Ordering::Relaxed);
                    }
                }
            }
            worker.join().unwrap_or_else(Err)
        })
    });
    match out {
        Err(p) => Err(panic_error(p)),
        Ok(Err(LfdError::Interrupted)) if signal.is_some() => Err(signal.take().unwrap()),
        Ok(r) => {
            // A signal that arrived as the core finished is still raised (as Python would).
            if let Some(e) = signal {
                return Err(e);
            }
            to_py(r)
        }
    }
}

/// Work (in the unit of the caller's estimate, about 0.1 us each) below which a call runs on
/// the calling thread with the GIL released but no Ctrl-C watcher: it ends in a few
/// milliseconds, far below the interrupt latency [`run_interruptible`] promises, and spawning
/// the worker would cost more than the call (tens of microseconds).
pub const SMALL_WORK: usize = 50_000;

/// [`run_interruptible`] for calls whose estimated `work` exceeds [`SMALL_WORK`], [`run`]
/// (with a cancel hook that never fires) for the others.
pub fn run_sized<T: Send>(
    py: Python<'_>,
    work: usize,
    f: impl FnOnce(Cancel<'_>) -> lfd_core::Result<T> + Send,
) -> PyResult<T> {
    if work <= SMALL_WORK {
        run(py, || f(&lfd_core::error::never))
    } else {
        run_interruptible(py, f)
    }
}

/// Test-only: panics inside [`guard`] (`kind="guard"`), [`run`] (`"run"`) or
/// [`run_interruptible`] (`"interruptible"`), so the tests can check that a panic reaches Python
/// as `lfd.LfdError` with its message (the core has no deliberate panic to reach).
#[pyfunction]
fn _panic_for_test(py: Python<'_>, kind: &str) -> PyResult<()> {
    let boom = |kind: &str| -> lfd_core::Result<()> { panic!("deliberate test panic in {kind}") };
    match kind {
        "guard" => guard(|| boom("guard")),
        "run" => run(py, || boom("run")),
        "interruptible" => run_interruptible(py, |_| boom("run_interruptible")),
        _ => Err(PyValueError::new_err(format!(
            "`kind` must be \"guard\", \"run\" or \"interruptible\", got {kind:?}"
        ))),
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(_panic_for_test, m)?)?;
    let py = m.py();
    m.add("LfdError", py.get_type::<LfdError_>())?;
    m.add("LinAlgError", py.get_type::<LinAlgError>())?;
    m.add("ConvergenceError", py.get_type::<ConvergenceError>())?;
    Ok(())
}
