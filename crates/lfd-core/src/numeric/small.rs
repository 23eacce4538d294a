//! `small`: a private small-matrix library for the planner's inner loops.
//!
//! Two kinds of matrix live here, both without allocation:
//!
//! - `m x m` blocks with `m <= 2`, stored row-major with stride 2 in a `[f64; 4]` (`a[i * 2 + j]`):
//!   the offset dynamics `A`, `B` and the per-step Hessian blocks of the receding-horizon MPC.
//!   [`mv`] is `A x`, [`mtv`] is `A^T x`, [`mm`] is `A B`, [`mtm`] is `A^T B`; only the leading
//!   `m x m` block is read or written.
//! - A dense symmetric `n x n` matrix, row-major in a slice (`a[i * n + j]`), factored in place
//!   by [`cholesky`] into its lower factor `L` (`A = L L^T`,
//!   `L_jj = sqrt(A_jj - sum_{k<j} L_jk^2)`, `L_ij = (A_ij - sum_{k<j} L_ik L_jk) / L_jj`) and
//!   solved by [`cholesky_solve`] (forward `L y = b`, backward `L^T x = y`). The factorisation is
//!   `n^3 / 6` multiply-adds; [`cholesky_with_cancel`] polls a cancellation hook every few
//!   columns, so that a factorisation of the largest step (`n = 2000`) answers Ctrl-C quickly.
//!
//! Dimensions are small and fixed, so plain index loops mirror the formulas.

// Index loops over small fixed-size arrays mirror the formulas in the module docs.
#![allow(clippy::needless_range_loop)]

use crate::error::{poll, Cancel, Result};

/// `A x` for the leading `m x m` block of `a` (stride 2).
#[inline]
pub(crate) fn mv(a: &[f64; 4], x: &[f64; 2], m: usize) -> [f64; 2] {
    let mut y = [0.0; 2];
    for i in 0..m {
        for j in 0..m {
            y[i] += a[i * 2 + j] * x[j];
        }
    }
    y
}

/// `A^T x` for the leading `m x m` block of `a` (stride 2).
#[inline]
pub(crate) fn mtv(a: &[f64; 4], x: &[f64; 2], m: usize) -> [f64; 2] {
    let mut y = [0.0; 2];
    for i in 0..m {
        for j in 0..m {
            y[j] += a[i * 2 + j] * x[i];
        }
    }
    y
}

/// `A B` for the leading `m x m` blocks (stride 2).
#[inline]
pub(crate) fn mm(a: &[f64; 4], b: &[f64; 4], m: usize) -> [f64; 4] {
    let mut c = [0.0; 4];
    for i in 0..m {
        for j in 0..m {
            for k in 0..m {
                c[i * 2 + j] += a[i * 2 + k] * b[k * 2 + j];
            }
        }
    }
    c
}

/// `A^T B` for the leading `m x m` blocks (stride 2).
#[inline]
pub(crate) fn mtm(a: &[f64; 4], b: &[f64; 4], m: usize) -> [f64; 4] {
    let mut c = [0.0; 4];
    for i in 0..m {
        for j in 0..m {
            for k in 0..m {
                c[i * 2 + j] += a[k * 2 + i] * b[k * 2 + j];
            }
        }
    }
    c
}

/// Columns factored between two polls of the cancellation hook in [`cholesky_with_cancel`]:
/// about `n^2 * 16 / 2` multiply-adds, a few milliseconds at the largest `n`.
const CANCEL_COLUMNS: usize = 16;

/// In-place Cholesky factorisation (lower, row-major `n x n`); false if not positive definite.
pub(crate) fn cholesky(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        if !cholesky_column(a, n, j) {
            return false;
        }
    }
    true
}

/// [`cholesky`] polling `cancel` every [`CANCEL_COLUMNS`] columns when `n` is large.
pub(crate) fn cholesky_with_cancel(a: &mut [f64], n: usize, cancel: Cancel<'_>) -> Result<bool> {
    for j in 0..n {
        if j % CANCEL_COLUMNS == 0 && n > 64 {
            poll(cancel)?;
        }
        if !cholesky_column(a, n, j) {
            return Ok(false);
        }
    }
    Ok(true)
}

/// Column `j` of the factor, given columns `0 .. j`; false if the pivot is not positive.
#[inline]
fn cholesky_column(a: &mut [f64], n: usize, j: usize) -> bool {
    let mut d = a[j * n + j];
    for k in 0..j {
        d -= a[j * n + k] * a[j * n + k];
    }
    if d.is_nan() || d <= 0.0 {
        return false;
    }
    let d = d.sqrt();
    a[j * n + j] = d;
    for i in j + 1..n {
        let mut s = a[i * n + j];
        for k in 0..j {
            s -= a[i * n + k] * a[j * n + k];
        }
        a[i * n + j] = s / d;
    }
    true
}

/// Solves `L L^T x = b` in place given the factor from [`cholesky`].
pub(crate) fn cholesky_solve(l: &[f64], n: usize, x: &mut [f64]) {
    for i in 0..n {
        let mut s = x[i];
        for k in 0..i {
            s -= l[i * n + k] * x[k];
        }
        x[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = x[i];
        for k in i + 1..n {
            s -= l[k * n + i] * x[k];
        }
        x[i] = s / l[i * n + i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_spd_system() {
        // A = M M^T + n I, x known: A x = b recovered to 1e-12.
        let n = 70;
        let m: Vec<f64> = (0..n * n)
            .map(|k| ((k * 37 % 101) as f64 / 101.0) - 0.5)
            .collect();
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = (0..n).map(|k| m[i * n + k] * m[j * n + k]).sum::<f64>()
                    + if i == j { n as f64 } else { 0.0 };
            }
        }
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.3).sin()).collect();
        let mut b: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| a[i * n + j] * x[j]).sum())
            .collect();
        let mut l = a.clone();
        assert!(cholesky_with_cancel(&mut l, n, &crate::error::never).unwrap());
        cholesky_solve(&l, n, &mut b);
        for i in 0..n {
            assert!((b[i] - x[i]).abs() < 1e-12, "{} vs {}", b[i], x[i]);
        }
        let mut l2 = a;
        assert!(cholesky(&mut l2, n));
        assert_eq!(l, l2);
        // cancelled before the first column
        let stop = || true;
        let mut l3 = vec![1.0; n * n];
        assert!(cholesky_with_cancel(&mut l3, n, &stop).is_err());
        // not positive definite
        let mut bad = vec![0.0; 4];
        bad[0] = 1.0;
        bad[3] = -1.0;
        assert!(!cholesky(&mut bad, 2));
    }
}
