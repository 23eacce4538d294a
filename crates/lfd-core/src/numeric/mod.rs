//! The shared numeric layer: small, generic numerical building blocks used by every tier.
//!
//! One concept per file:
//!
//! * [`exp`]: vectorisable `exp(x)` for `x <= 0` and `ln(s)` for `s > 0` (relative errors below
//!   `5e-16` and `4e-16`), and the optionally fused multiply-add they are built from.
//! * [`simd`]: blocks of [`simd::LANES`] samples inside chunks of [`simd::CHUNK`] (the layout of
//!   the hand-vectorised kernels) and the run-time choice of the widest kernels the CPU supports
//!   (AVX-512F, AVX2 + FMA or the baseline; [`simd::simd_kernels`]).
//! * [`lse`]: log-sum-exp, for one slice and for a chunk of samples at a time.
//! * [`rng`]: the seedable, platform-independent generator (SplitMix64) behind every random choice.
//! * [`chol`]: the Cholesky factor of a covariance with a relative pivot check.
//! * [`small`]: fixed-size small matrices (up to 3 x 3 blocks) and their Cholesky, the
//!   planner's per-stage linear algebra.
//! * [`quat`]: unit quaternions (w, x, y, z): product, conjugate, log / exp maps, sign
//!   continuity and the weighted Karcher mean (orientations of the pose tiers).
//! * [`pool`]: thread counts (`n_threads`), rayon pools and the fixed-chunk parallel map whose
//!   results do not depend on the number of threads.
//!
//! Nothing here knows about a tier; add here only what two or more tiers (or two concepts of one
//! tier) need.

pub(crate) mod chol;
pub(crate) mod exp;
pub(crate) mod lse;
pub(crate) mod pool;
pub mod quat;
pub(crate) mod rng;
pub(crate) mod simd;
pub(crate) mod small;

pub use pool::{with_threads, MAX_THREADS};
pub use rng::SplitMix64;
pub use simd::simd_kernels;

pub(crate) use chol::cholesky_checked;
pub(crate) use exp::{exp_neg, madd};
pub(crate) use lse::{log_sum_exp, normalise_chunk};
pub(crate) use pool::{build_pool, check_threads, per_chunk};
pub(crate) use simd::{lanes, store, sum_lanes, Lanes, CHUNK, LANES};
