//! Thread counts, rayon pools and the deterministic parallel map over fixed chunks.
//!
//! * [`check_threads`]: an `n_threads` is `None` (rayon's global pool: `RAYON_NUM_THREADS` or the
//!   number of cores) or in `1 ..= MAX_THREADS` (256).
//! * [`with_threads`] runs a closure on a pool of `n_threads` threads (built per call: building a
//!   pool costs ~50 us per thread, negligible beside the fits and batches that take a count);
//!   [`build_pool`] builds one to keep.
//! * [`per_chunk`] maps `f(start, end)` over the fixed chunks `[c CHUNK, (c + 1) CHUNK)` of `0..n`
//!   and returns the results in chunk order. Reducing them serially in that order makes every
//!   result independent of the number of threads (f64 addition is not associative; the chunks,
//!   not the threads, fix the order).

use rayon::prelude::*;

use super::simd::CHUNK;
use crate::{LfdError, Result};

/// The largest thread count accepted anywhere (`n_threads`): more threads than this only cost
/// memory and scheduling on any machine lfd targets.
pub const MAX_THREADS: usize = 256;

/// Fails unless a thread count is `None` (all cores) or in `1 ..= MAX_THREADS` (256).
pub fn check_threads(n_threads: Option<usize>) -> Result<()> {
    match n_threads {
        Some(0) => Err(LfdError::invalid(
            "n_threads",
            "must be at least 1 (or None for all cores)",
        )),
        Some(n) if n > MAX_THREADS => Err(LfdError::invalid(
            "n_threads",
            format!("must be at most {MAX_THREADS}, got {n}"),
        )),
        _ => Ok(()),
    }
}

/// A rayon pool of `n_threads` threads (`None`: no pool, use the global one). Checks the count.
pub fn build_pool(n_threads: Option<usize>) -> Result<Option<rayon::ThreadPool>> {
    check_threads(n_threads)?;
    n_threads
        .map(|n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| LfdError::invalid("n_threads", e.to_string()))
        })
        .transpose()
}

/// Runs `f` on a rayon pool of `n_threads` threads (`None`: the global pool, sized by
/// `RAYON_NUM_THREADS` or the number of cores). Results of lfd's parallel code do not depend on
/// the thread count: per-item results are collected in order and reduced serially.
pub fn with_threads<R: Send>(n_threads: Option<usize>, f: impl FnOnce() -> R + Send) -> Result<R> {
    match build_pool(n_threads)? {
        None => Ok(f()),
        Some(pool) => Ok(pool.install(f)),
    }
}

/// Runs `f(start, end)` on the fixed chunks of [`CHUNK`] items of `0..n` in parallel and returns
/// the results in chunk order (on the caller's thread when there is one chunk or one thread).
pub fn per_chunk<T: Send>(n: usize, f: impl Fn(usize, usize) -> T + Sync) -> Vec<T> {
    let n_chunks = n.div_ceil(CHUNK);
    let one = |c: usize| f(c * CHUNK, ((c + 1) * CHUNK).min(n));
    if n_chunks == 1 || rayon::current_num_threads() == 1 {
        // one thread: stay on the caller's thread (same chunks, same results, no hand-off)
        (0..n_chunks).map(one).collect()
    } else {
        (0..n_chunks).into_par_iter().map(one).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thread_counts_are_checked() {
        assert!(check_threads(Some(0)).is_err());
        assert!(check_threads(None).is_ok() && check_threads(Some(2)).is_ok());
        assert!(check_threads(Some(MAX_THREADS)).is_ok());
        assert!(check_threads(Some(MAX_THREADS + 1)).is_err());
        assert!(with_threads(Some(0), || 1).is_err());
        assert!(build_pool(None).unwrap().is_none());
    }

    #[test]
    fn per_chunk_is_ordered_and_thread_independent() {
        let n = 10 * CHUNK + 5;
        let f = |a: usize, b: usize| (a..b).map(|i| 1.0 / (1.0 + i as f64)).sum::<f64>();
        let one = with_threads(Some(1), || per_chunk(n, f)).unwrap();
        let two = with_threads(Some(2), || per_chunk(n, f)).unwrap();
        assert_eq!(one, two);
        assert_eq!(one.len(), 11);
        assert_eq!(one[10], f(10 * CHUNK, n));
        assert_eq!(
            with_threads(Some(2), rayon::current_num_threads).unwrap(),
            2
        );
    }
}
