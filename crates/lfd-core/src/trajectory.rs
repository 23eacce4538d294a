//! `trajectory`: a timed path a robot can run (a planned path with times, velocities and
//! accelerations).
//!
//! A path `x_j` of `T >= 3` equally spaced samples run in a duration `D` has the sample times
//! `t_j = j dt`, `dt = D / (T - 1)` (the last exactly `D`), and by second-order finite
//! differences
//!
//! ```text
//! xd_j  = (x_{j+1} - x_{j-1}) / (2 dt)                      inside,
//! xd_0  = (-3 x_0 + 4 x_1 - x_2) / (2 dt),  xd_{T-1} = (3 x_{T-1} - 4 x_{T-2} + x_{T-3}) / (2 dt),
//! xdd_j = (x_{j+1} - 2 x_j + x_{j-1}) / dt^2                 inside,
//! xdd_0 = (2 x_0 - 5 x_1 + 4 x_2 - x_3) / dt^2               (and mirrored at the end),
//! ```
//!
//! the end stencils being the linear extrapolation of the inner ones (with `T = 3`, the one
//! second difference at every sample). The accelerations are exact for cubic paths, the
//! velocities for quadratic ones (errors `O(dt^2)` otherwise); velocities scale as `1/D`,
//! accelerations as `1/D^2`.

use crate::error::{LfdError, Result};
use nalgebra::{DMatrix, DVector};

/// A timed path: `t` (`T`), positions, velocities and accelerations (`T x p` each).
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Sample times, from 0 to the duration.
    pub t: DVector<f64>,
    /// Positions.
    pub x: DMatrix<f64>,
    /// Velocities.
    pub xd: DMatrix<f64>,
    /// Accelerations.
    pub xdd: DMatrix<f64>,
}

/// The [`Trajectory`] of `x` (`T >= 3` rows, equally spaced) run in `duration` seconds (finite,
/// `> 0`), see the module docs.
///
/// # Errors
/// [`LfdError::InvalidParameter`] for a bad duration, [`LfdError::Shape`] for fewer than 3 rows.
pub fn timed(x: &DMatrix<f64>, duration: f64) -> Result<Trajectory> {
    if !(duration.is_finite() && duration > 0.0) {
        return Err(LfdError::invalid(
            "duration",
            format!("must be finite and > 0, got {duration}"),
        ));
    }
    let (n, p) = x.shape();
    if n < 3 {
        return Err(LfdError::shape(
            "x",
            "a (T >= 3, p) path",
            format!("({n}, {p})"),
        ));
    }
    let dt = duration / (n - 1) as f64;
    let mut t = DVector::from_fn(n, |j, _| j as f64 * dt);
    t[n - 1] = duration;
    let dt2 = dt * dt;
    let mut xd = DMatrix::zeros(n, p);
    let mut xdd = DMatrix::zeros(n, p);
    for k in 0..p {
        let c = |j: usize| x[(j, k)];
        for j in 1..n - 1 {
            xd[(j, k)] = (c(j + 1) - c(j - 1)) / (2.0 * dt);
            xdd[(j, k)] = (c(j + 1) - 2.0 * c(j) + c(j - 1)) / dt2;
        }
        xd[(0, k)] = (-3.0 * c(0) + 4.0 * c(1) - c(2)) / (2.0 * dt);
        xd[(n - 1, k)] = (3.0 * c(n - 1) - 4.0 * c(n - 2) + c(n - 3)) / (2.0 * dt);
        if n == 3 {
            xdd[(0, k)] = xdd[(1, k)];
            xdd[(2, k)] = xdd[(1, k)];
        } else {
            xdd[(0, k)] = (2.0 * c(0) - 5.0 * c(1) + 4.0 * c(2) - c(3)) / dt2;
            xdd[(n - 1, k)] = (2.0 * c(n - 1) - 5.0 * c(n - 2) + 4.0 * c(n - 3) - c(n - 4)) / dt2;
        }
    }
    Ok(Trajectory {
        t,
        x: x.clone(),
        xd,
        xdd,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cubic_accelerations_and_quadratic_velocities_are_exact() {
        let n = 11;
        let d = 2.0;
        // x(t) = t^3 in one coordinate, t^2 in the other.
        let x = DMatrix::from_fn(n, 2, |j, k| {
            let t = j as f64 * d / (n - 1) as f64;
            if k == 0 {
                t * t * t
            } else {
                t * t
            }
        });
        let tr = timed(&x, d).unwrap();
        assert_eq!(tr.t[n - 1], d);
        for j in 0..n {
            let t = tr.t[j];
            assert!((tr.xdd[(j, 0)] - 6.0 * t).abs() < 1e-9, "xdd at {j}");
            assert!((tr.xd[(j, 1)] - 2.0 * t).abs() < 1e-10, "xd at {j}");
            assert!((tr.xdd[(j, 1)] - 2.0).abs() < 1e-9);
        }
        assert!(timed(&x, 0.0).is_err());
        assert!(timed(&x, f64::NAN).is_err());
        assert!(timed(&DMatrix::zeros(2, 2), 1.0).is_err());
    }
}
