//! # lfd-core
//!
//! The pure-Rust core of **lfd**, an implementation of Ghalamzan, Paxton, Hager and Bascetta,
//! *An Incremental Approach to Learning Generalizable Robot Tasks from Human Demonstration*
//! (ICRA 2015): learning from demonstration in three tiers.
//!
//! ## The public surface
//! Every module below is reachable by this one path (the tier folders `mimic/`, `imitate/` and
//! `emulate/` are private; their modules are re-exported here):
//!
//! 1. **Mimic**: [`kmeans`] (weighted k-means, [`kmeans::KMeansParams`], [`kmeans::kmeans`]), [`gmm`]
//!    (a Gaussian mixture over (time, position) points of all demonstrations:
//!    [`gmm::GmmParams`], [`gmm::GaussianMixture`], [`gmm::fit`]), [`gmr`] (Gaussian mixture
//!    regression: [`gmr::Gmr`]), [`nominal`] (the noise-free nominal path:
//!    [`nominal::NominalParams`], [`nominal::nominal_path`], [`nominal::resample`]), [`select`]
//!    (its number of components by BIC) and [`pose`] (the mixture and regression over
//!    `(t, x, q)`).
//! 2. **Imitate**: [`dmp`] (a dynamic movement primitive that carries the nominal path to a new
//!    start, goal and duration) and [`qdmp`] (its orientation counterpart).
//! 3. **Emulate**: [`reward`] (the learnt reward, [`reward::Reward`], [`reward::Obstacle`]),
//!    [`frame`] (the normal bases along the nominal), [`ioc`] (inverse optimal control:
//!    [`ioc::IocParams`], [`ioc::fit`], [`ioc::Demo`]), [`mpc`] (the receding-horizon planner:
//!    [`mpc::MpcParams`], [`mpc::plan`], [`mpc::plan_batch`], [`mpc::Planner`]) and [`online`]
//!    (the allocation-free per-tick planner).
//!
//! [`task`] puts the three tiers together ([`task_pose`] adds orientations); [`io`] is the
//! versioned model format; [`scores`] are the paper's error measures, [`trajectory`] times a
//! planned path and [`limits`] bounds its speed and acceleration. [`numeric`] exports the
//! seedable generator [`numeric::SplitMix64`], the thread-count scope [`numeric::with_threads`]
//! and unit quaternions ([`numeric::quat`]).
//!
//! Every fallible function returns [`LfdError`]; nothing here panics on bad input. A long
//! operation takes a cancellation hook [`Cancel`] as its last argument, polled between passes
//! over the data (it fails with [`LfdError::Interrupted`] once the hook returns true); callers
//! with nothing to cancel pass [`never`].

mod data;
pub mod error;
pub mod numeric;

mod mimic;
pub(crate) use mimic::condition;
pub use mimic::{gmm, gmr, kmeans, nominal, pose, select};

pub mod imitate;
pub use imitate::dmp;
pub use imitate::qdmp;

mod emulate;
pub use emulate::{frame, ioc, mpc, online, reward};

pub mod io;
pub mod limits;
pub mod scores;
pub mod task;
pub mod task_pose;
pub mod trajectory;

pub use error::{never, Cancel, LfdError, Result};
