//! `numeric`: the shared numerical building blocks of every tier.

pub mod small;
