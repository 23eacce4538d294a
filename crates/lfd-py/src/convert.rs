//! Array conversions between numpy (row-major) and nalgebra (column-major).
//! Shape checks that need the argument's name happen here so that errors say which argument.

use nalgebra::{DMatrix, DVector};
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::conversion::FromPyObjectOwned;
use pyo3::exceptions::{PyOverflowError, PyValueError};
use pyo3::prelude::*;

/// An integer argument (`usize`, `u64`, ...): like `T`, except that a Python int out of `T`'s
/// range (negative, or >= 2^64) is kept and reported by [`Int::get`] as a `ValueError` naming
/// the argument, where pyo3 would raise `OverflowError`. Non-integers still raise `TypeError`.
pub struct Int<T>(std::result::Result<T, String>);

impl<'a, 'py, T: FromPyObjectOwned<'py>> FromPyObject<'a, 'py> for Int<T> {
    type Error = PyErr;
    fn extract(obj: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        match obj.extract::<T>() {
            Ok(v) => Ok(Int(Ok(v))),
            Err(e) => {
                let e: PyErr = e.into();
                if e.is_instance_of::<PyOverflowError>(obj.py()) {
                    let repr = obj
                        .repr()
                        .map(|r| r.to_string())
                        .unwrap_or_else(|_| "?".into());
                    Ok(Int(Err(repr)))
                } else {
                    Err(e)
                }
            }
        }
    }
}

impl<T> Int<T> {
    /// A default value (for `#[pyo3(signature = ...)]`).
    pub const fn new(v: T) -> Self {
        Int(Ok(v))
    }

    /// The value, or `ValueError` naming `name` if it was out of range.
    pub fn get(self, name: &str) -> PyResult<T> {
        self.0.map_err(|v| {
            PyValueError::new_err(format!(
                "invalid `{name}`: {v} is out of range (give a non-negative integer below 2**64, \
                 within the documented limits)"
            ))
        })
    }
}

/// [`Int::get`] of an optional argument.
pub fn opt_int<T>(v: Option<Int<T>>, name: &str) -> PyResult<Option<T>> {
    v.map(|v| v.get(name)).transpose()
}

/// A (rows, cols) numpy array as an nalgebra matrix (copying, row-major to column-major).
pub fn matrix(a: &PyReadonlyArray2<'_, f64>) -> DMatrix<f64> {
    let shape = a.shape();
    let (r, c) = (shape[0], shape[1]);
    // `as_slice` also accepts Fortran-ordered arrays (column-major data): only a C-ordered
    // buffer is read as rows
    match a.as_slice() {
        Ok(s) if a.is_c_contiguous() => DMatrix::from_row_slice(r, c, s),
        _ => {
            let v = a.as_array();
            DMatrix::from_fn(r, c, |i, j| v[[i, j]])
        }
    }
}

/// A row-major `(rows, cols)` buffer as an nalgebra matrix (the bits of
/// `DMatrix::from_row_slice`), polling `cancel` every `POLL_ROWS` rows: for copies of millions of
/// rows made with the GIL released, inside an interruptible call.
pub fn matrix_from_rows(
    s: &[f64],
    rows: usize,
    cols: usize,
    cancel: lfd_core::error::Cancel<'_>,
) -> lfd_core::Result<DMatrix<f64>> {
    use lfd_core::error::{checked_len, poll, try_zeros, POLL_ROWS};
    let mut data = try_zeros("demos", checked_len::<f64>("demos", rows, cols)?)?;
    for r0 in (0..rows).step_by(POLL_ROWS) {
        poll(cancel)?;
        for i in r0..(r0 + POLL_ROWS).min(rows) {
            for j in 0..cols {
                data[j * rows + i] = s[i * cols + j];
            }
        }
    }
    Ok(DMatrix::from_vec(rows, cols, data))
}

/// A 1-D numpy array as an nalgebra vector.
pub fn vector(a: &PyReadonlyArray1<'_, f64>) -> DVector<f64> {
    let v = a.as_array();
    DVector::from_iterator(v.len(), v.iter().cloned())
}

/// An nalgebra matrix as a new (rows, cols) numpy array.
pub fn to_array2<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    let rows: Vec<Vec<f64>> = m.row_iter().map(|r| r.iter().cloned().collect()).collect();
    if rows.is_empty() {
        return PyArray2::zeros(py, [0, m.ncols()], false);
    }
    PyArray2::from_vec2(py, &rows).expect("rows of equal length")
}

/// A vector as a new 1-D array.
pub fn to_array1<'py>(py: Python<'py>, v: &DVector<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v.as_slice())
}
