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
//! * [`cancellable`] runs one long call that cannot poll (a dense factorisation inside nalgebra)
//!   on a helper thread while the caller polls its cancel hook.

use rayon::prelude::*;

use super::simd::CHUNK;
use crate::{LfdError, Result};

/// The largest thread count accepted anywhere (`n_threads`): more threads than this only cost
/// memory and scheduling on any machine lfd targets.
pub const MAX_THREADS: usize = 256;

/// Fails unless a thread count is `None` (all cores) or in `1 ..= MAX_THREADS` (256).
pub(crate) fn check_threads(n_threads: Option<usize>) -> Result<()> {
    match n_threads {
        Some(0) => Err(LfdError::invalid(
            "n_threads",
            "must be at least 1 (or None for all cores)",
        )),
        Some(n) => crate::error::check_at_most("n_threads", n, MAX_THREADS),
        None => Ok(()),
    }
}

/// A rayon pool of `n_threads` threads (`None`: no pool, use the global one). Checks the count.
pub(crate) fn build_pool(n_threads: Option<usize>) -> Result<Option<rayon::ThreadPool>> {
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
pub(crate) fn per_chunk<T: Send>(n: usize, f: impl Fn(usize, usize) -> T + Sync) -> Vec<T> {
    let n_chunks = n.div_ceil(CHUNK);
    let one = |c: usize| f(c * CHUNK, ((c + 1) * CHUNK).min(n));
    if n_chunks == 1 || rayon::current_num_threads() == 1 {
        // one thread: stay on the caller's thread (same chunks, same results, no hand-off)
        (0..n_chunks).map(one).collect()
    } else {
        (0..n_chunks).into_par_iter().map(one).collect()
    }
}

/// How often [`cancellable`] polls its cancel hook while the helper works.
const CANCELLABLE_POLL: std::time::Duration = std::time::Duration::from_millis(10);

/// `job()`, the same result, answering `cancel` while it runs: the job runs on a helper thread,
/// this thread polls every 10 ms and returns [`LfdError::Interrupted`] at once when asked to
/// (the helper, which cannot be stopped inside the job, finishes in the background and its
/// result is dropped). Without a thread to be had the job runs here, without polls. `what`
/// names the job in the error of a helper that panicked.
pub(crate) fn cancellable<T: Send + 'static>(
    what: &str,
    job: impl FnOnce() -> T + Send + 'static,
    cancel: crate::error::Cancel<'_>,
) -> Result<T> {
    crate::error::poll(cancel)?;
    let (tx, rx) = std::sync::mpsc::channel();
    let job = std::sync::Arc::new(std::sync::Mutex::new(Some(job)));
    let theirs = std::sync::Arc::clone(&job);
    let spawned = std::thread::Builder::new()
        .name("lfd-cancellable".into())
        .spawn(move || {
            let f = theirs.lock().ok().and_then(|mut g| g.take());
            if let Some(f) = f {
                let _ = tx.send(f());
            }
        });
    if spawned.is_err() {
        let f = job.lock().ok().and_then(|mut g| g.take());
        return match f {
            Some(f) => Ok(f()),
            None => Err(LfdError::linalg(what, "the helper thread failed")),
        };
    }
    loop {
        match rx.recv_timeout(CANCELLABLE_POLL) {
            Ok(v) => return Ok(v),
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => crate::error::poll(cancel)?,
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                return Err(LfdError::linalg(what, "the helper thread failed"))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cancellable_returns_the_job_or_stops_when_asked() {
        assert_eq!(
            cancellable("job", || 6 * 7, &crate::error::never).unwrap(),
            42
        );
        // asked to stop while the job still runs: Interrupted, without waiting for the job
        let (tx, rx) = std::sync::mpsc::channel::<()>();
        let stop = std::sync::atomic::AtomicBool::new(false);
        let polls = std::sync::atomic::AtomicUsize::new(0);
        let cancel = || {
            let k = polls.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            k >= 3 || stop.load(std::sync::atomic::Ordering::SeqCst)
        };
        let r = cancellable("job", move || rx.recv().is_ok(), &cancel);
        assert!(matches!(r, Err(LfdError::Interrupted)), "{r:?}");
        assert!(polls.load(std::sync::atomic::Ordering::SeqCst) >= 4);
        drop(tx); // lets the helper finish
    }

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
