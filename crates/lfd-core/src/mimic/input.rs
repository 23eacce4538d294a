//! The input checks k-means and the mixture share: the points `X` (`n x d`, `n, d >= 1`,
//! finite) and their weights `w_i` (length `n`, finite, `>= 0`, not all 0; `None` is `w_i = 1`).

use nalgebra::DMatrix;

use crate::{LfdError, Result};

/// Fails with [`LfdError::Shape`] for an empty `x` and [`LfdError::NonFinite`] for NaN or
/// infinite entries, naming `X` (polling `cancel` between blocks of values).
pub(crate) fn check_points(x: &DMatrix<f64>, cancel: crate::error::Cancel<'_>) -> Result<()> {
    let (n, d) = x.shape();
    if n == 0 || d == 0 {
        return Err(LfdError::shape(
            "X",
            "(n >= 1, d >= 1)",
            format!("({n}, {d})"),
        ));
    }
    crate::error::check_finite_polled("X", x.as_slice(), cancel)
}

/// The weights of `n` points as given (`None` stays `None`), or an error naming
/// `sample_weight`: a wrong length, a non-finite or negative weight, or all weights 0 (polling
/// `cancel` between blocks of values).
pub(crate) fn check_weights(
    n: usize,
    w: Option<&[f64]>,
    cancel: crate::error::Cancel<'_>,
) -> Result<Option<Vec<f64>>> {
    let Some(w) = w else { return Ok(None) };
    if w.len() != n {
        return Err(LfdError::shape(
            "sample_weight",
            format!("({n},)"),
            format!("({},)", w.len()),
        ));
    }
    crate::error::check_finite_polled("sample_weight", w, cancel)?;
    if w.iter().any(|&v| v < 0.0) {
        return Err(LfdError::invalid("sample_weight", "weights must be >= 0"));
    }
    if w.iter().all(|&v| v == 0.0) {
        return Err(LfdError::invalid(
            "sample_weight",
            "all weights are 0; at least one must be positive",
        ));
    }
    Ok(Some(w.to_vec()))
}
