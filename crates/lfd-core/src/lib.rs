//! # lfd-core
//!
//! The pure-Rust core of **lfd**, an implementation of Ghalamzan, Paxton, Hager and Bascetta,
//! *An Incremental Approach to Learning Generalizable Robot Tasks from Human Demonstration*
//! (ICRA 2015): learning from demonstration in three tiers.
//!
//! 1. **Mimic** ([`mimic`]: [`gmm`], [`gmr`]): a Gaussian mixture over (time, position) points of all
//!    demonstrations, and Gaussian mixture regression for the noise-free nominal path.
//! 2. **Imitate** ([`imitate`], [`dmp`]): a dynamic movement primitive that carries the nominal path to a new
//!    start, goal and duration.
//! 3. **Emulate** ([`reward`], [`frame`], [`mpc`], [`ioc`]): a reward learnt by inverse optimal
//!    control and a receding-horizon MPC that plans with it around new obstacles.
//!
//! [`task`] puts the three tiers together; [`io`] is the versioned model format; [`scores`]
//! are the paper's error measures and [`trajectory`] times a planned path.
//! Every fallible function returns [`error::LfdError`]; nothing here panics on bad input.

pub mod data;
pub mod error;
pub mod numeric;

pub mod mimic;
pub use mimic::{gmm, gmr, kmeans};

pub mod imitate;
pub use imitate::dmp;
pub use imitate::qdmp;

pub mod emulate;
pub use emulate::online;
pub use emulate::{frame, ioc, mpc, reward};

pub mod io;
pub mod limits;
pub mod scores;
pub mod task;
pub mod task_pose;
pub mod trajectory;

pub use error::{LfdError, Result};
