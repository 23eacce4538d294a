//! The imitate tier: a dynamic movement primitive that carries the (nominal) path to a new
//! start, goal and duration ([`dmp`]).

pub mod dmp;
