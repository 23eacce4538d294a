//! The Cholesky factor of a covariance, with a relative pivot check.
//!
//! `Sigma = L L^T` with `L` lower triangular (nalgebra's Cholesky). Beyond nalgebra's check that
//! every pivot is positive, a pivot `L_jj^2 <= PIVOT_RTOL Sigma_jj` (`PIVOT_RTOL = 1e-14`) is
//! refused: such a covariance is singular to within double precision (its condition number
//! exceeds about `1e14`), and the log-densities computed from it would have no correct digits.
//! The refusal comes with the reason as text, for the caller to wrap in an error naming its
//! argument or component.

use nalgebra::DMatrix;

/// A Cholesky pivot `L_jj^2` at most this fraction of `Sigma_jj` is treated as singular.
pub(crate) const PIVOT_RTOL: f64 = 1e-14;

/// Cholesky factor of a covariance with a relative pivot check; `Err(reason)` when it is not
/// (numerically) positive definite or has non-finite entries.
pub(crate) fn cholesky_checked(cov: &DMatrix<f64>) -> std::result::Result<DMatrix<f64>, String> {
    if cov.iter().any(|v| !v.is_finite()) {
        return Err("the covariance has non-finite entries".into());
    }
    let chol = nalgebra::Cholesky::new(cov.clone())
        .ok_or_else(|| "the covariance is not positive definite".to_string())?;
    let l = chol.l();
    for j in 0..cov.nrows() {
        let piv = l[(j, j)] * l[(j, j)];
        if piv.is_nan() || piv <= PIVOT_RTOL * cov[(j, j)] {
            return Err(format!(
                "the covariance is numerically singular (pivot {j} is {piv:.3e} of a diagonal {:.3e})",
                cov[(j, j)]
            ));
        }
    }
    Ok(l)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn factors_and_refuses_near_singular() {
        let a = DMatrix::from_row_slice(2, 2, &[4.0, 2.0, 2.0, 3.0]);
        let l = cholesky_checked(&a).unwrap();
        assert!((&l * l.transpose() - &a).abs().max() < 1e-15);
        let s = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0 + 1e-15]);
        assert!(cholesky_checked(&s).unwrap_err().contains("singular"));
        let n = DMatrix::from_row_slice(1, 1, &[f64::NAN]);
        assert!(cholesky_checked(&n).is_err());
        let neg = DMatrix::from_row_slice(1, 1, &[-1.0]);
        assert!(cholesky_checked(&neg).is_err());
    }
}
