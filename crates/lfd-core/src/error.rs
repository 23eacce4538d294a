//! The one error type of lfd-core.
//!
//! The Python bindings map [`LfdError`] once: [`LfdError::InvalidParameter`],
//! [`LfdError::Shape`], [`LfdError::NonFinite`] and [`LfdError::Format`] become `ValueError`,
//! [`LfdError::LinAlg`] becomes `lfd.LinAlgError`, [`LfdError::Convergence`] becomes
//! `lfd.ConvergenceError`, [`LfdError::Memory`] becomes `MemoryError` and
//! [`LfdError::Interrupted`] becomes `KeyboardInterrupt`.
//!
//! Long computations take a [`Cancel`] hook that they poll between chunks of work (an EM
//! iteration, an MPC step, a block of samples or of integration steps); when it returns true
//! they stop with [`LfdError::Interrupted`]. The Python bindings set it from Ctrl-C.

use thiserror::Error;

/// Result alias used throughout lfd-core.
pub type Result<T, E = LfdError> = std::result::Result<T, E>;

/// Everything that can go wrong in lfd-core.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LfdError {
    /// A parameter or argument has a value outside its domain.
    #[error("invalid `{name}`: {reason}")]
    InvalidParameter {
        /// The argument's name as the user spells it (e.g. `n_components`).
        name: String,
        /// What is wrong and what to do.
        reason: String,
    },
    /// An array has the wrong shape.
    #[error("`{name}` has shape {got}, expected {expected}")]
    Shape {
        /// The argument's name.
        name: String,
        /// The expected shape, e.g. `(n, 3)`.
        expected: String,
        /// The shape that was given.
        got: String,
    },
    /// An array contains NaN or infinite values.
    #[error("`{name}` contains NaN or infinite values; clean or drop those samples first")]
    NonFinite {
        /// The argument's name.
        name: String,
    },
    /// A factorisation failed (a covariance is not positive definite, a system is singular).
    #[error("linear algebra failure in {context}: {reason}")]
    LinAlg {
        /// Where it happened, e.g. `gmm M-step, component 2`.
        context: String,
        /// What it means and what to do (e.g. increase `reg_covar`).
        reason: String,
    },
    /// An iterative method stopped without meeting its criterion, or produced non-finite values.
    #[error("{context} did not converge after {iterations} iterations: {reason}")]
    Convergence {
        /// The method, e.g. `MPC step 17`.
        context: String,
        /// Iterations performed.
        iterations: usize,
        /// Why it stopped and what to try.
        reason: String,
    },
    /// A model file or dictionary could not be read.
    #[error("model format: {0}")]
    Format(String),
    /// A buffer the request needs could not be allocated (or is larger than the address space).
    #[error("cannot allocate {bytes} bytes for {what}; ask for less")]
    Memory {
        /// What the buffer is for, naming the argument that sized it (e.g. `n_samples`).
        what: String,
        /// The size requested, in bytes (saturated at `usize::MAX`).
        bytes: usize,
    },
    /// The computation was cancelled by the caller (e.g. Ctrl-C from Python).
    #[error("interrupted by the caller")]
    Interrupted,
}

impl LfdError {
    /// Shorthand for [`LfdError::InvalidParameter`].
    pub fn invalid(name: impl Into<String>, reason: impl Into<String>) -> Self {
        LfdError::InvalidParameter {
            name: name.into(),
            reason: reason.into(),
        }
    }

    /// Shorthand for [`LfdError::Shape`].
    pub fn shape(
        name: impl Into<String>,
        expected: impl Into<String>,
        got: impl Into<String>,
    ) -> Self {
        LfdError::Shape {
            name: name.into(),
            expected: expected.into(),
            got: got.into(),
        }
    }

    /// Shorthand for [`LfdError::NonFinite`].
    pub(crate) fn non_finite(name: impl Into<String>) -> Self {
        LfdError::NonFinite { name: name.into() }
    }

    /// Shorthand for [`LfdError::LinAlg`].
    pub(crate) fn linalg(context: impl Into<String>, reason: impl Into<String>) -> Self {
        LfdError::LinAlg {
            context: context.into(),
            reason: reason.into(),
        }
    }
}

/// Fails with [`LfdError::NonFinite`] if any value is NaN or infinite.
pub(crate) fn check_finite<'a>(
    name: &str,
    values: impl IntoIterator<Item = &'a f64>,
) -> Result<()> {
    if values.into_iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(LfdError::non_finite(name))
    }
}

/// `v` if it is finite and `> 0`, else [`LfdError::InvalidParameter`] naming `name` (the
/// positive real settings of the validated parameter types).
pub(crate) fn check_positive(name: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(LfdError::invalid(
            name,
            format!("must be positive and finite, got {v}"),
        ))
    }
}

/// Fails with [`LfdError::InvalidParameter`] naming `name` unless `value >= min` (the count
/// checks of the validated parameter types).
pub(crate) fn check_at_least(name: &str, value: usize, min: usize) -> Result<()> {
    if value < min {
        return Err(LfdError::invalid(
            name,
            format!("must be at least {min}, got {value}"),
        ));
    }
    Ok(())
}

/// Fails with [`LfdError::InvalidParameter`] naming `name` unless `value <= max` (the bounded
/// counts of the validated parameter types).
pub(crate) fn check_at_most(name: &str, value: usize, max: usize) -> Result<()> {
    if value > max {
        return Err(LfdError::invalid(
            name,
            format!("must be at most {max}, got {value}"),
        ));
    }
    Ok(())
}

/// Fails with [`LfdError::InvalidParameter`] naming `name` unless `value` is finite and `>= 0`
/// (the tolerance and radius checks of the validated parameter types).
pub(crate) fn check_non_negative(name: &str, value: f64) -> Result<()> {
    if !(value.is_finite() && value >= 0.0) {
        return Err(LfdError::invalid(
            name,
            format!("must be finite and >= 0, got {value}"),
        ));
    }
    Ok(())
}

/// A zero-filled buffer of `n` values, or [`LfdError::Memory`] naming `what` if `n` values
/// cannot be allocated (size overflow or a failed allocation: never an abort). Like `vec![0.0;
/// n]` it asks the allocator for zeroed memory (`calloc`: large buffers come as fresh zero
/// pages, no fill pass).
pub fn try_zeros(what: &str, n: usize) -> Result<Vec<f64>> {
    let fail = || LfdError::Memory {
        what: what.to_string(),
        bytes: n.saturating_mul(std::mem::size_of::<f64>()),
    };
    if n == 0 {
        return Ok(Vec::new());
    }
    let layout = std::alloc::Layout::array::<f64>(n).map_err(|_| fail())?;
    // SAFETY: `layout` has a non-zero size; an all-zero bit pattern is 0.0 for f64; the
    // pointer, length and capacity given to `from_raw_parts` are those of this allocation,
    // made by the global allocator with the layout of `n` f64.
    unsafe {
        let ptr = std::alloc::alloc_zeroed(layout) as *mut f64;
        if ptr.is_null() {
            return Err(fail());
        }
        Ok(Vec::from_raw_parts(ptr, n, n))
    }
}

/// Fails with [`LfdError::Memory`] naming `what` if `bytes` cannot be reserved now (the
/// reservation is released at once and never touched: a cheap probe, before a computation
/// that will allocate that much in several buffers, so that it fails before any work).
pub(crate) fn check_alloc(what: &str, bytes: usize) -> Result<()> {
    let mut probe: Vec<u8> = Vec::new();
    try_reserve_for(&mut probe, what, bytes)
}

/// Reserves room for `n` more values in `v`, or [`LfdError::Memory`] naming `what`.
pub fn try_reserve_for<T>(v: &mut Vec<T>, what: &str, n: usize) -> Result<()> {
    v.try_reserve_exact(n).map_err(|_| LfdError::Memory {
        what: what.to_string(),
        bytes: n.saturating_mul(std::mem::size_of::<T>()),
    })
}

/// Fails with [`LfdError::Memory`] naming `what` unless `a * b` values of `T` fit in the address
/// space (the product is checked; use before sizing a buffer by a product of arguments).
pub fn checked_len<T>(what: &str, a: usize, b: usize) -> Result<usize> {
    a.checked_mul(b)
        .filter(|n| {
            n.checked_mul(std::mem::size_of::<T>())
                .is_some_and(|b| b <= isize::MAX as usize)
        })
        .ok_or_else(|| LfdError::Memory {
            what: what.to_string(),
            bytes: a.saturating_mul(b).saturating_mul(std::mem::size_of::<T>()),
        })
}

/// A cancellation hook: long computations call it between chunks of work and stop with
/// [`LfdError::Interrupted`] when it returns true. It must be cheap (an atomic load).
pub type Cancel<'a> = &'a (dyn Fn() -> bool + Sync);

/// The hook that never cancels.
pub fn never() -> bool {
    false
}

/// `Err(Interrupted)` if `cancel` asks to stop.
#[inline]
pub fn poll(cancel: Cancel<'_>) -> Result<()> {
    if cancel() {
        Err(LfdError::Interrupted)
    } else {
        Ok(())
    }
}

/// Rows (or values) handled between two polls by the passes over whole inputs that precede or
/// follow the iterative work (stacking, checks, copies, k-means assignments): tens of
/// microseconds to a millisecond of work, so that a pass over millions of points answers the
/// hook within milliseconds.
pub const POLL_ROWS: usize = 1 << 16;

/// [`check_finite`] of a slice, polling `cancel` every `16 * POLL_ROWS` values.
pub(crate) fn check_finite_polled(name: &str, values: &[f64], cancel: Cancel<'_>) -> Result<()> {
    for block in values.chunks(16 * POLL_ROWS) {
        poll(cancel)?;
        check_finite(name, block)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_argument() {
        let e = LfdError::invalid("n_components", "must be at least 1");
        assert_eq!(e.to_string(), "invalid `n_components`: must be at least 1");
        let e = LfdError::shape("X", "(n, 3)", "(10, 2)");
        assert!(e.to_string().contains("`X`"));
        assert!(check_finite("X", &[1.0, f64::NAN]).is_err());
        assert!(check_finite("X", &[1.0, 2.0]).is_ok());
        let e = check_at_least("horizon", 0, 1).unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid `horizon`: must be at least 1, got 0"
        );
        assert!(check_at_least("horizon", 1, 1).is_ok());
        assert!(matches!(
            try_zeros("n_samples", usize::MAX / 4),
            Err(LfdError::Memory { .. })
        ));
        assert_eq!(try_zeros("x", 3).unwrap(), vec![0.0; 3]);
        assert!(try_zeros("x", 0).unwrap().is_empty());
        assert!(matches!(
            try_zeros("x", 1 << 60),
            Err(LfdError::Memory { .. })
        ));
        assert!(checked_len::<f64>("x", usize::MAX, 2).is_err());
        assert!(poll(&never).is_ok() && poll(&|| true).is_err());
    }
}
