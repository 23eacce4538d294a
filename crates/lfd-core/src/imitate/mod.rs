//! The imitate tier: a dynamic movement primitive that carries the (nominal) path to a new
//! start, goal and duration ([`dmp`]); [`qdmp`] does the same for orientations (unit quaternions) on the
//! same phase.

pub mod dmp;
pub mod qdmp;
