//! The worker pool of large batches: its size (`STIFFARM_THREADS`, [`set_threads`], or the
//! machine's parallelism), built on first use and again in a forked child.

use std::sync::{Arc, Mutex};

use rayon::ThreadPool;

use crate::error::{Error, Result};

/// The most worker threads (far beyond this library's use of them; thousands of threads only
/// take seconds to start and then fail).
pub const MAX_THREADS: usize = 256;

/// The worker pool of large batches: `(process id, threads, pool)`, built on first use with the
/// `STIFFARM_THREADS` environment variable or the machine's parallelism, rebuilt by
/// [`set_threads`] and in a forked child (whose copy of the parent's threads does not exist).
type Pool = (u32, usize, Option<Arc<ThreadPool>>);

static POOL: Mutex<Option<Pool>> = Mutex::new(None);

fn build_pool(threads: usize) -> Result<Pool> {
    let pid = std::process::id();
    if threads <= 1 {
        return Ok((pid, 1, None));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("stiffarm-{i}"))
        .build()
        .map(|pool| (pid, threads, Some(Arc::new(pool))))
        .map_err(|e| Error::Solver(format!("could not start {threads} threads: {e}")))
}

/// `STIFFARM_THREADS` as a thread count, `Ok(None)` when unset, or why it is unusable.
pub fn threads_from_environment() -> std::result::Result<Option<usize>, String> {
    match std::env::var("STIFFARM_THREADS") {
        Err(std::env::VarError::NotPresent) => Ok(None),
        Err(std::env::VarError::NotUnicode(_)) => Err("STIFFARM_THREADS is not text".into()),
        Ok(text) => match text.trim().parse::<usize>() {
            Ok(n) if (1..=MAX_THREADS).contains(&n) => Ok(Some(n)),
            _ => Err(format!(
                "STIFFARM_THREADS={text:?} is not an integer from 1 to {MAX_THREADS}; using the \
                 machine's parallelism instead"
            )),
        },
    }
}

pub(super) fn current_pool() -> Result<(usize, Option<Arc<ThreadPool>>)> {
    let mut guard = POOL.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    let forked = matches!(&*guard, Some((pid, _, _)) if *pid != std::process::id());
    if forked {
        // The parent's worker threads were not copied into this process: the pool would wait
        // for them forever. Leak it (its threads' state is the parent's) and start afresh.
        let (_, threads, pool) = guard.take().expect("checked");
        std::mem::forget(pool);
        *guard = Some(build_pool(threads)?);
    }
    if guard.is_none() {
        let threads = threads_from_environment()
            .ok()
            .flatten()
            .unwrap_or_else(|| {
                std::thread::available_parallelism()
                    .map_or(1, |n| n.get())
                    .min(MAX_THREADS)
            });
        *guard = Some(build_pool(threads)?);
    }
    let (_, threads, pool) = guard.clone().expect("set above");
    Ok((threads, pool))
}

/// Use `threads` worker threads for large batches (1: everything on the calling thread), at
/// most `MAX_THREADS`. Results do not depend on it: every configuration is computed alone,
/// bit for bit the same.
pub fn set_threads(threads: usize) -> Result<()> {
    if !(1..=MAX_THREADS).contains(&threads) {
        return Err(Error::invalid(
            "threads",
            "",
            threads as f64,
            format!("an integer from 1 to {MAX_THREADS}"),
        ));
    }
    let built = build_pool(threads)?;
    *POOL.lock().unwrap_or_else(|poisoned| poisoned.into_inner()) = Some(built);
    Ok(())
}

/// The number of worker threads large batches use.
pub fn threads() -> usize {
    current_pool().map_or(1, |(n, _)| n)
}
