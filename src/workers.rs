//! The worker threads of the reading pipeline ([`crate::pipeline`]): once a
//! frame's tags are known, its robots are independent, and each stage (the
//! search around each tracked tag, each tag's pose, each robot's wheels)
//! runs as one job per robot on a scoped rayon pool of its own. Results come
//! back in the jobs' order, and every job works on its own state and
//! buffers, so the output is the same for any number of threads (tested:
//! `tests/pipeline.rs`). Across frames, a file's next frame has its tags
//! searched beside the frame before's poses and wheels, a job of the same
//! pool ([`Workers::join`], [`crate::pipeline::Pipeline::process_ahead`]).

use crate::error::{Error, Result};

/// A pool of worker threads, or none (every job on the caller's thread).
pub struct Workers {
    pool: Option<rayon::ThreadPool>,
    threads: usize,
}

impl std::fmt::Debug for Workers {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Workers({})", self.threads)
    }
}

/// The most worker threads a pipeline starts: far past any machine's
/// cores, and far below the process ids a system runs out of.
pub const MAX_THREADS: usize = 256;

/// The threads `threads` stands for: itself, or with 0 one per core.
pub fn resolve_threads(threads: usize) -> usize {
    match threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    }
}

impl Workers {
    /// `threads` workers (0: one per core); with 1, none: jobs run in
    /// order on the caller's thread.
    ///
    /// # Errors
    /// When the threads cannot be started.
    pub fn new(threads: usize) -> Result<Self> {
        if threads > MAX_THREADS {
            return Err(Error::InvalidParameter(format!(
                "{threads} worker threads is more than the {MAX_THREADS} allowed (0: one per core, {} here)",
                resolve_threads(0)
            )));
        }
        let threads = resolve_threads(threads);
        let pool = match threads {
            1 => None,
            n => Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .thread_name(|i| format!("codewheel-worker-{i}"))
                    .build()
                    .map_err(|e| Error::Resources(format!("cannot start {n} worker threads: {e}")))?,
            ),
        };
        Ok(Workers { pool, threads })
    }

    /// The number of threads jobs run on (1: the caller's).
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// The worker running the current job, in `0..threads()` (0 on the
    /// caller's thread): an index into per-worker buffers.
    pub fn current(&self) -> usize {
        rayon::current_thread_index().unwrap_or(0) % self.threads.max(1)
    }

    /// `f` over `items`, the results in the items' order; on the pool when
    /// there is one and more than one item.
    pub fn map<T: Send, R: Send>(&self, items: Vec<T>, f: impl Fn(T) -> R + Sync + Send) -> Vec<R> {
        use rayon::prelude::*;
        match &self.pool {
            Some(pool) if items.len() > 1 => pool.install(|| items.into_par_iter().map(f).collect()),
            _ => items.into_iter().map(f).collect(),
        }
    }

    /// `first` and `beside` at once, `beside` on another worker when one is
    /// free (else on this thread, when `first` waits for its own jobs or
    /// is done): `first`'s result, and `beside`'s unless it panicked. With
    /// one thread, one after the other.
    pub fn join<A: Send, B: Send>(&self, first: impl FnOnce() -> A + Send, beside: impl FnOnce() -> B + Send) -> (A, Option<B>) {
        let beside = || std::panic::catch_unwind(std::panic::AssertUnwindSafe(beside)).ok();
        match &self.pool {
            Some(pool) => pool.install(|| rayon::join(first, beside)),
            None => {
                let a = first();
                (a, beside())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn more_threads_than_the_cap_are_refused_before_any_starts() {
        let e = Workers::new(100_000).unwrap_err().to_string();
        assert!(e.contains("100000") && e.contains("256"), "{e}");
        assert_eq!(Workers::new(MAX_THREADS).unwrap().threads(), MAX_THREADS);
    }

    #[test]
    fn results_come_in_order_on_any_number_of_threads() {
        let items: Vec<u64> = (0..200).collect();
        let want: Vec<u64> = items.iter().map(|i| i * i).collect();
        for threads in [1, 2, 5] {
            let w = Workers::new(threads).unwrap();
            assert_eq!(w.threads(), threads);
            let slots: Vec<usize> = w.map(items.clone(), |_| w.current());
            assert!(slots.iter().all(|&s| s < threads));
            assert_eq!(w.map(items.clone(), |i| i * i), want);
        }
        assert!(resolve_threads(0) >= 1);
    }

    #[test]
    fn a_job_beside_another_gives_its_result_or_none_when_it_panics() {
        for threads in [1, 2] {
            let w = Workers::new(threads).unwrap();
            let (a, b) = w.join(|| (0..1000u64).sum::<u64>(), || (0..10u64).product::<u64>());
            assert_eq!((a, b), (499_500, Some(0)));
            let (a, b): (u32, Option<u32>) = w.join(|| 7, || panic!("a failed search"));
            assert_eq!((a, b), (7, None), "{threads} threads");
        }
    }
}
