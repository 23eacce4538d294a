//! `scores`: the error measures of the paper's section V.
//!
//! For a demonstration `x_i` (`T x p`, `i = 1..T`) and a path `y_i` of the same shape,
//!
//! ```text
//! MSE = 1/T sum_i |x_i - y_i|^2
//! ```
//!
//! is `MSE_R` when `y` is the reproduction (the MPC path with the learnt reward in the demo's
//! environment) and `MSE_av` when `y` is the average (GMR nominal) path. The precision of a
//! reproduction, `Pr = (MSE_av - MSE_R) / MSE_av * 100`, is the percentage of the nominal's
//! error that the learnt obstacle response removes (100: exact, 0: no better than the nominal,
//! negative: worse). [`crate::task::TaskModel::score`] and Python's `lfd.metrics` compute them
//! here.
//!
//! Where a demo's reproduction starts ([`ScoreFrom`]): from the nominal's start `x_1^av` to
//! the goal given (default the nominal's goal `x_T^av`), the demo resampled to the model's `T`
//! samples ([`ScoreFrom::Nominal`], the paper's setting: one start, many environments); or from
//! the demo's own first point `x_1` to its own last point `x_T` ([`ScoreFrom::Demo`], model
//! selection: a held-out demo with its own start and goal), the reproduction and the nominal
//! conditioned on that start and goal resampled to the demo's own `T` samples (linear in
//! normalised time).

use crate::error::{LfdError, Result};
use nalgebra::DMatrix;

/// Per-demo scores of section V of the paper.
#[derive(Debug, Clone, PartialEq)]
pub struct Scores {
    /// `MSE_R`: mean squared distance between the reproduction and the demo, per demo.
    pub mse_r: Vec<f64>,
    /// `MSE_av`: mean squared distance between the nominal path and the demo, per demo.
    pub mse_av: Vec<f64>,
    /// `Pr = (MSE_av - MSE_R) / MSE_av * 100`, per demo (NaN for a demo without obstacles,
    /// where it is undefined: [`crate::task::TaskModel::score`]).
    pub pr: Vec<f64>,
}

/// Where [`crate::task::TaskModel::score`] starts each demo's reproduction (see the module).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ScoreFrom {
    /// From the nominal's start to the goal given (default: the nominal's goal), on the model's
    /// `T` samples.
    #[default]
    Nominal,
    /// From the demo's own first point to its own last point, on the demo's own samples.
    Demo,
}

impl TryFrom<&str> for ScoreFrom {
    type Error = LfdError;

    /// `"nominal"` or `"demo"`; [`LfdError::Invalid`] (named `start`) otherwise.
    fn try_from(name: &str) -> Result<Self> {
        match name {
            "nominal" => Ok(ScoreFrom::Nominal),
            "demo" => Ok(ScoreFrom::Demo),
            _ => Err(LfdError::invalid(
                "start",
                format!("must be 'nominal' or 'demo', got {name:?}"),
            )),
        }
    }
}

/// `MSE = 1/T sum_i |x_i - y_i|^2` of two paths of the same shape (`T >= 1` rows).
///
/// # Errors
/// [`LfdError::Shape`] (named `path`) when the shapes differ or there is no row.
pub fn mse(path: &DMatrix<f64>, demo: &DMatrix<f64>) -> Result<f64> {
    if path.shape() != demo.shape() || path.nrows() == 0 {
        return Err(LfdError::shape(
            "path",
            format!("({}, {}), the demo's", demo.nrows(), demo.ncols()),
            format!("({}, {})", path.nrows(), path.ncols()),
        ));
    }
    Ok((path - demo).iter().map(|v| v * v).sum::<f64>() / path.nrows() as f64)
}

/// `Pr = (MSE_av - MSE_R) / MSE_av * 100`; `0` when `MSE_av = 0` (a demo that is the nominal
/// path itself leaves nothing to improve).
pub fn precision(mse_r: f64, mse_av: f64) -> f64 {
    if mse_av > 0.0 {
        (mse_av - mse_r) / mse_av * 100.0
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mse_is_the_mean_squared_row_distance() {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 1.0, 1.0]);
        let b = DMatrix::from_row_slice(2, 2, &[3.0, 4.0, 1.0, 2.0]);
        // (25 + 1) / 2
        assert_eq!(mse(&a, &b).unwrap(), 13.0);
        assert!(mse(&a, &DMatrix::zeros(3, 2)).is_err());
    }

    #[test]
    fn precision_closed_form() {
        assert_eq!(precision(1.0, 4.0), 75.0);
        assert_eq!(precision(0.0, 4.0), 100.0);
        assert_eq!(precision(8.0, 4.0), -100.0);
        assert_eq!(precision(1.0, 0.0), 0.0);
    }

    #[test]
    fn score_from_names() {
        assert_eq!(ScoreFrom::try_from("demo").unwrap(), ScoreFrom::Demo);
        assert_eq!(ScoreFrom::try_from("nominal").unwrap(), ScoreFrom::Nominal);
        let e = ScoreFrom::try_from("own").unwrap_err().to_string();
        assert!(e.contains("start") && e.contains("'demo'"), "{e}");
    }
}
