//! The data every tier shares: a demonstration ([`Demo`]) and an obstacle ([`Obstacle`]).
//!
//! A demo is a `T x p` path (one row per sample, `p = 2` or `3` position coordinates) together
//! with the obstacles `O_j` of its environment; an obstacle is a position and a class name `c`
//! that selects the reward's `R_c` in
//! `R(x) = -(x - x_N)^T Q (x - x_N) - sum_j exp(-(x - O_j)^T R_c^-1 (x - O_j))`.
//! Mimic reads the points, emulate reads points and obstacles; the task model passes the same
//! values to both.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// An obstacle of a named class at a position (`p` coordinates).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Obstacle {
    /// Centre of the object.
    pub position: Vec<f64>,
    /// Its class; the reward must have an `Rinv` for it.
    pub class: String,
}

impl Obstacle {
    /// An obstacle of class `class` at `position`.
    pub fn new(position: Vec<f64>, class: impl Into<String>) -> Self {
        Obstacle {
            position,
            class: class.into(),
        }
    }
}

/// A demonstration: `T x p` points and the obstacles of its environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Demo {
    /// Sampled path, one row per sample (the nominal path's `T` samples).
    pub points: DMatrix<f64>,
    /// Obstacles present during the demonstration.
    pub obstacles: Vec<Obstacle>,
}

impl Demo {
    /// A demo of `points` in an environment with `obstacles`.
    pub fn new(points: DMatrix<f64>, obstacles: Vec<Obstacle>) -> Self {
        Demo { points, obstacles }
    }
}
