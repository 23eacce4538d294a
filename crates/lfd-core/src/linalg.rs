//! Former home of the shared numerical helpers, now in [`crate::numeric`]: these re-exports keep
//! the `crate::linalg::...` paths working until every caller uses `crate::numeric` directly.

pub use crate::numeric::lse::log_sum_exp;
pub use crate::numeric::pool::with_threads;
pub use crate::numeric::rng::SplitMix64;
